"""The population input code (issue 15 variant 6): what the networks read of ξ."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from synthetic import SMALL_PONG as BASE
from synthetic import run

from biodream.core.config import ConfigError, resolve
from biodream.core.inputs import InputCode, centres, n_inputs, population
from biodream.run.training import build_system


def test_each_unit_peaks_at_its_centre():
    c = centres(5, torch.zeros(1, dtype=torch.float64))
    np.testing.assert_allclose(c.numpy(), [0, 0.25, 0.5, 0.75, 1.0])
    x = population(torch.tensor([[0.5, 1.0]], dtype=torch.float64), c, 0.25)
    assert x.shape == (1, 10)  # D·P, the P units of ξ_0 first
    np.testing.assert_allclose(x[0, :5].numpy(), np.exp(-np.array([4, 1, 0, 1, 4]) / 2))
    np.testing.assert_allclose(x[0, 5:].numpy(), np.exp(-np.array([16, 9, 4, 1, 0]) / 2))


def test_the_code_scales_first_then_tunes():
    off, scale = torch.tensor([10.0, 0.0]), torch.tensor([2.0, 4.0])
    xi = torch.tensor([[11.0, 4.0]])
    np.testing.assert_allclose(InputCode(off, scale)(xi).numpy(), [[0.5, 1.0]])
    pop = InputCode(off, scale, "population", units=3)  # width 1 / (P - 1) = 0.5
    np.testing.assert_allclose(
        pop(xi).numpy(), [np.exp(-np.array([0.5, 0, 0.5, 2, 0.5, 0]))], rtol=1e-6
    )
    assert n_inputs(2, "population", 3) == 6 and n_inputs(2) == 2


def test_population_code_widens_both_input_matrices_only():
    base = ["agent.N=30", "model.N=30"]
    plain = build_system(resolve("authors", base, world="pong-ram", realizations=2))
    pop = build_system(
        resolve("authors", [*base, "inputs.code=population", "inputs.units=7"], realizations=2)
    )
    D, K = plain.spec.dim, plain.spec.n_actions
    assert plain.agent.W_in.shape == (2, 30, D) and pop.agent.W_in.shape == (2, 30, 7 * D)
    assert pop.model.W_in.shape == (2, 30, K + 7 * D)
    assert pop.model.R_xi.shape == plain.model.R_xi.shape == (2, D, 30)  # still predicts Δξ
    xi = plain.tensor(np.stack([w.reset() for w in pop.worlds]))
    x = pop.xi_in(xi)
    assert x.shape == (2, 7 * D) and float(x.max()) <= 1.0 and float(x.min()) >= 0.0


def test_a_bad_code_is_refused():
    with pytest.raises(ConfigError):
        resolve("authors", ["inputs.code=spikes"])
    with pytest.raises(ConfigError):
        resolve("authors", ["inputs.units=1"])


def test_population_code_trains_and_dreams(tmp_path):
    d, recs = run(tmp_path, "pop", ["inputs.code=population", "inputs.units=5"])
    assert set(recs) == {"game_0", "game_1", "dream_0", "dream_1"}
    for rec in recs.values():
        assert np.isfinite(rec["model.W.end"]).all() and np.isfinite(rec["agent.W.end"]).all()
    D = recs["game_0"]["xi"].shape[-1]
    assert recs["game_0"]["agent.W_in.end"].shape[-1] == 5 * D
    assert recs["game_0"]["model.W_in.end"].shape[-1] == 5 * D + 3  # K = 3 Pong actions


def test_fixed_recurrent_weights_stay_fixed(tmp_path):
    """Readouts only: lr_W = 0 leaves W^A and W^M exactly as initialized, readouts learn."""
    d, recs = run(tmp_path, "fixed", ["agent.lr_W=0", "model.lr_W=0"])
    init = build_system(resolve("authors", BASE + ["agent.lr_W=0", "model.lr_W=0"],
                                world="pong-ram", realizations=2, dtype="float64"))  # fmt: skip
    end = recs["dream_1"]
    np.testing.assert_array_equal(end["agent.W.end"], init.agent.W.numpy())
    np.testing.assert_array_equal(end["model.W.end"], init.model.W.numpy())
    assert not np.array_equal(end["agent.R_pi.end"], init.agent.R_pi.numpy())
    assert not np.array_equal(end["model.R_xi.end"], init.model.R_xi.numpy())

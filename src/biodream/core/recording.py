"""Recording every internal variable of an episode (``--record``) into one ``.npz``.

Per-step arrays are (T, B, ...) over all steps of the episode, start-up or warm-up included;
``xi`` has T + 1 entries (before each step and after the last). Agent entries are NaN where
the agent network is not stepped (awake start-up); ``action`` is -1 where the agent did
not act (NOOP applied). Weights are saved at the start and, with suffix ``.end``, after the
end-of-episode update.
"""

from __future__ import annotations

import io
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch

from biodream.core.networks import STATE_TENSORS
from biodream.run.safe_io import write_bytes

AGENT_VARS = ("v", "s", "s_hat", "e", "s_bar")


def _np(t: torch.Tensor) -> np.ndarray:
    return t.detach().to("cpu", torch.float64).numpy().copy()


class NullRecorder:
    """The recorder protocol, every method doing nothing: an episode that is not recorded.

    ``active``: whether the episode should compute what only a record shows (the imagined
    trajectories of plans whose evidence is not used)."""

    active = False

    def weights(self, system, suffix: str = "") -> None:
        """The learned tensors at the start (suffix "") or end (".end") of the episode."""

    def step(self, system, xi, action, reward, pi, dxi_hat, r_hat, agent_stepped: bool) -> None:
        """One step: ξ before it, the action (None: agent did not act), and both modules."""

    def frame(self, world) -> None:
        """The real frame of realization 0 (games only)."""

    def final(self, system, xi) -> None:
        """The world state after the last step."""

    def set(self, name: str, value: np.ndarray) -> None:
        """An episode-level entry (``plan.t``, ``plan.xi``)."""


class Recorder(NullRecorder):
    """Collects one episode's variables; :meth:`save` writes them to ``.npz``."""

    active = True

    def __init__(self) -> None:
        self.steps: dict[str, list[np.ndarray]] = defaultdict(list)
        self.data: dict[str, np.ndarray] = {}

    def weights(self, system, suffix: str = "") -> None:
        for mod_name, names in STATE_TENSORS.items():
            mod = getattr(system, mod_name)
            for n in names:
                self.data[f"{mod_name}.{n}{suffix}"] = _np(getattr(mod, n))
        if not suffix:
            spec = system.spec
            D = spec.dim
            nan = np.full(D, np.nan)
            self.data["world.xi_offset"] = np.asarray(spec.xi_offset, float)
            self.data["world.xi_scale"] = np.asarray(spec.xi_scale, float)
            self.data["world.xi_low"] = nan if spec.xi_low is None else np.asarray(spec.xi_low)
            self.data["world.xi_high"] = nan if spec.xi_high is None else np.asarray(spec.xi_high)
            dc = system.delta_clip
            self.data["world.delta_clip"] = np.array(np.nan if dc is None else dc)

    def step(self, system, xi, action, reward, pi, dxi_hat, r_hat, agent_stepped: bool) -> None:
        a_st, m_st = system.agent.state, system.model.state
        for n in AGENT_VARS:
            val = _np(getattr(a_st, n))
            self.steps[f"agent.{n}"].append(val if agent_stepped else np.full_like(val, np.nan))
        K = system.spec.n_actions
        self.steps["agent.pi"].append(
            _np(pi) if agent_stepped and pi is not None else np.full((system.B, K), np.nan)
        )
        for n in AGENT_VARS:
            self.steps[f"model.{n}"].append(_np(getattr(m_st, n)))
        self.steps["model.dxi_hat"].append(_np(dxi_hat))
        self.steps["model.r_hat"].append(_np(r_hat))
        self.steps["xi"].append(_np(xi))
        act = np.full(system.B, -1, np.int64) if action is None else action.cpu().numpy()
        self.steps["action"].append(act.astype(np.int64))
        self.steps["reward"].append(_np(reward))

    def frame(self, world) -> None:
        """The real frame of realization 0 (games only): ``frame`` (T + 1, H, W[, 3]) uint8."""
        self.steps["frame"].append(np.asarray(world.frame(), np.uint8))

    def final(self, system, xi) -> None:
        """The world state after the last step (the T + 1-th ``xi``)."""
        self.steps["xi"].append(_np(xi))
        self.data["n_startup"] = np.array(system.cfg.phases.T_startup)

    def set(self, name: str, value: np.ndarray) -> None:
        self.data[name] = np.asarray(value)

    def save(self, path: Path, root: Path | None = None) -> None:
        """Write the record as ``path`` (npz), following no link
        (:func:`biodream.run.safe_io.write_bytes`, folders checked from ``root``)."""
        out = {k: np.stack(v) for k, v in self.steps.items()}
        out.update(self.data)
        buf = io.BytesIO()
        np.savez_compressed(buf, **out)  # type: ignore[arg-type]  # numpy's stub
        write_bytes(path, buf.getvalue(), root)

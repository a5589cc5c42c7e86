"""Worlds: specs, action mapping, determinism, exact state, drawing, encoders."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from biodream.worlds import WORLDS, WorldError, atari, make_world
from biodream.worlds.encoder_training import (
    TEST_SEED_OFFSET,
    VAL_SEED_OFFSET,
    EncoderRecipe,
    Fit,
    collect_frames,
    mean_frame,
    mean_frame_mse,
    train_autoencoder,
    train_encoder,
)
from biodream.worlds.encoders import (
    Autoencoder,
    AutoencoderEncoder,
    ConvAutoencoder,
    RandomProjection,
    load_encoder,
    save_encoder,
)


def _run(world, actions):
    out = []
    for a in actions:
        xi, r, done = world.step(int(a))
        out.append((xi, r, done))
        if done:
            world.reset()
    return out


def _same(a, b):
    assert len(a) == len(b)
    for (x1, r1, d1), (x2, r2, d2) in zip(a, b, strict=True):
        np.testing.assert_array_equal(x1, x2)
        assert r1 == r2 and d1 == d2


@pytest.fixture(scope="module")
def tiny_encoder(tmp_path_factory):
    """A small Boxing autoencoder (33600-8-4-8-33600), trained in about a second."""
    out = tmp_path_factory.mktemp("enc") / "boxing"
    recipe = EncoderRecipe(frames=64, epochs=1, seed=0, hidden=(8,), code=4, arch="paper")
    train_encoder(recipe, out, progress=False)
    return out


@pytest.fixture(scope="module")
def small_encoder(tmp_path_factory):
    """A 33600-16-4-16-33600 autoencoder on 160 frames, 2 epochs (a few seconds); metrics."""
    out = tmp_path_factory.mktemp("enc") / "small"
    recipe = EncoderRecipe(
        frames=160, epochs=2, seed=1, hidden=(16,), code=4, held_out=32, patience=2, arch="paper"
    )
    metrics = train_encoder(recipe, out, progress=False)
    return out, metrics


# --------------------------------------------------------------------------- specs


def test_world_list_names_every_kind():
    assert set(WORLDS) == {
        "pong-ram",
        "pong-pixels",
        "boxing-pixels",
        "gym:<EnvId>",
        "toy-bandit",
        "toy-track",
    }


@pytest.mark.parametrize(
    ("name", "options", "K", "D"),
    [
        ("pong-ram", {}, 3, 4),
        ("pong-pixels", {}, 3, 4),
        ("pong-pixels", {"dim": 6}, 3, 6),
        ("gym:CartPole-v1", {}, 2, 4),
        ("gym:CartPole-v1", {"encoder": "projection", "dim": 2}, 2, 2),
    ],
)
def test_spec_shapes(name, options, K, D):
    w = make_world(name, 0, **options)
    s = w.spec
    assert (s.n_actions, s.dim) == (K, D)
    assert s.action_names[0] in ("NOOP", "action0")
    for a in (s.xi_offset, s.xi_scale):
        assert a.shape == (D,) and a.dtype == np.float64
    assert np.all(s.xi_scale > 0)
    xi = w.reset()
    assert xi.shape == (D,) and xi.dtype == np.float64
    xi2, r, done = w.step(0)
    assert xi2.shape == (D,) and isinstance(r, float) and isinstance(done, bool)
    w.close()


def test_pong_ram_spec_values():
    s = make_world("pong-ram", 0).spec
    assert s.action_names == ("NOOP", "UP", "DOWN")
    assert s.xi_names == ("ball_x", "opponent_y", "player_y", "ball_y")
    np.testing.assert_array_equal(s.xi_scale, 255.0)
    np.testing.assert_array_equal(s.xi_offset, 0.0)
    assert s.delta_clip == 30.0


def test_pong_up_moves_our_paddle_up():
    """UP (ALE 'RIGHT') makes player_y (RAM 51) fall, i.e. the paddle rises on screen."""
    ys = {}
    for a in (1, 2):
        w = make_world("pong-ram", 0, sticky=0.0)
        w.reset()
        _run(w, [0] * 60)
        y0 = w.step(0)[0][2]
        y1 = _run(w, [a] * 5)[-1][0][2]
        ys[a] = y1 - y0
    assert ys[1] < -20 and ys[2] > 20


# --------------------------------------------------------------------------- seeds and state


@pytest.mark.parametrize(
    ("name", "options"), [("pong-ram", {}), ("pong-pixels", {}), ("gym:CartPole-v1", {})]
)
def test_same_seed_same_trajectory(name, options):
    actions = np.random.default_rng(1).integers(0, 2, 300)
    runs = []
    for _ in range(2):
        w = make_world(name, 3, **options)
        w.reset()
        runs.append(_run(w, actions))
    _same(*runs)


def test_seed_changes_sticky_actions():
    actions = np.random.default_rng(1).integers(0, 3, 300)
    a, b = (make_world("pong-ram", s) for s in (0, 1))
    a.reset(), b.reset()
    xa = np.array([x for x, _, _ in _run(a, actions)])
    xb = np.array([x for x, _, _ in _run(b, actions)])
    assert not np.array_equal(xa, xb)


@pytest.mark.parametrize("name", ["pong-ram", "pong-pixels", "gym:CartPole-v1"])
def test_state_round_trip_in_a_new_world(name):
    rng = np.random.default_rng(2)
    k = 2 if name.startswith("gym") else 3
    w = make_world(name, 0)
    w.reset()
    _run(w, rng.integers(0, k, 100))
    state = w.get_state()
    actions = rng.integers(0, k, 200)
    expected = _run(w, actions)
    w2 = make_world(name, 99)  # another seed: everything must come from the state
    w2.set_state(state)
    _same(_run(w2, actions), expected)


# --------------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    ("name", "options", "fragment"),
    [
        ("pong", {}, "valid: pong-ram, pong-pixels, boxing-pixels, gym:<EnvId>"),
        ("pong-ram", {"dim": 3}, "valid: sticky, frameskip"),
        ("pong-pixels", {"dims": 3}, "valid: dim, projection_seed, sticky, frameskip"),
        ("pong-pixels", {"dim": 0}, "outside 1.."),
        ("pong-pixels", {"dim": 2.5}, "must be int"),
        ("pong-ram", {"sticky": 2}, "outside 0.0..1.0"),
        ("gym:", {}, "gym:CartPole-v1"),
        ("gym:NoSuchEnv-v0", {}, "cannot make"),
        ("gym:Pendulum-v1", {}, "not Discrete"),
        ("gym:CartPole-v1", {"encoder": "/no/such/dir"}, "missing"),
        ("boxing-pixels", {"encoder": "/no/such/dir"}, "no such file"),
    ],
)
def test_bad_world_or_option_is_a_one_line_world_error(name, options, fragment):
    with pytest.raises(WorldError) as err:
        make_world(name, 0, **options)
    msg = str(err.value)
    assert fragment in msg and "\n" not in msg


# --------------------------------------------------------------------------- drawing


def _box(img, color):
    ys, xs = np.nonzero(np.all(img[34:194] == color, axis=-1))
    return None if len(ys) == 0 else (ys.min() + 34, ys.max() + 34, xs.min(), xs.max())


def test_pong_ram_draw_matches_the_real_frame():
    """draw(RAM ξ) puts paddles and ball within a pixel of where the real screen has them."""
    w = make_world("pong-ram", 0)
    w.reset()
    rng = np.random.default_rng(0)
    colors = {k: atari.PONG_COLORS[k] for k in ("player", "opponent", "ball")}
    checked = 0
    for _ in range(400):
        xi, _, _ = w.step(int(rng.integers(3)))
        real = w.frame()
        boxes = {k: _box(real, c) for k, c in colors.items()}
        if any(b is None for b in boxes.values()) or boxes["ball"][1] - boxes["ball"][0] != 3:
            continue  # ball hidden or clipped
        if any(
            not (b[1] - b[0] == 15 and 34 < b[0] and b[1] < 193)
            for b in boxes.values()
            if b is not boxes["ball"]
        ):
            continue  # a paddle clipped at a wall
        drawn = w.draw(xi)
        assert drawn.shape == real.shape == (210, 160, 3) and drawn.dtype == np.uint8
        for k, c in colors.items():
            r, d = boxes[k], _box(drawn, c)
            assert d is not None, k
            assert abs(r[0] - d[0]) <= 1 and r[1] - r[0] == d[1] - d[0], (k, r, d)
            assert (r[2], r[3]) == (d[2], d[3]), (k, r, d)
        checked += 1
    assert checked > 50


def test_pong_pixels_projection_and_draw():
    F = RandomProjection(33600, 4, seed=0).F
    assert F.shape == (4, 33600)
    assert abs(F.mean()) < 0.005 and abs(F.var() - 0.1) < 0.003
    assert not np.array_equal(F, RandomProjection(33600, 4, seed=1).F)
    w = make_world("pong-pixels", 5)
    np.testing.assert_array_equal(w.encoder.F, F)  # F does not depend on the env seed
    xi = w.reset()
    x = w.pixels()
    assert x.shape == (33600,) and x.dtype == bool and 3000 < x.sum() < 6000
    np.testing.assert_allclose(xi, F @ x)
    img = w.draw(xi)
    assert img.shape == (210, 160) and img.dtype == np.uint8
    assert set(np.unique(img)) <= {0, 255}
    proj = RandomProjection(33600, 4, seed=0)
    np.testing.assert_allclose(proj.encode(proj.decode(xi)), xi)


# --------------------------------------------------------------------------- encoders


def test_autoencoder_shape():
    m = Autoencoder(generator=torch.Generator().manual_seed(0))
    shapes = [tuple(p.shape) for n, p in m.named_parameters() if n.endswith("weight")]
    assert shapes == [(128, 33600), (64, 128), (36, 64), (64, 36), (128, 64), (33600, 128)]
    assert isinstance(m.encoder[-1], torch.nn.Linear)  # linear code: no unit can die
    m.input_mean.fill_(0.25)
    with torch.no_grad():
        y = m(torch.rand(2, 33600))
        code = m.encode(torch.rand(3, 33600))
        code0 = m.encoder(torch.rand(3, 33600) * 0)
        assert torch.allclose(m.encode(torch.full((1, 33600), 0.25)), code0[:1])  # centred
    assert y.shape == (2, 33600) and code.shape == (3, 36)
    old = Autoencoder(100, (8,), 3, code_activation="relu", output="sigmoid")
    assert isinstance(old.encoder[-1], torch.nn.ReLU)
    with torch.no_grad():
        y = old(torch.rand(2, 100))
    assert 0 < y.min().item() and y.max().item() < 1
    conv = ConvAutoencoder(generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        x = torch.rand(2, 33600)
        assert conv.encode(x).shape == (2, 36) and conv(x).shape == (2, 33600)
        assert conv.encode(x[0]).shape == (36,)
    again = ConvAutoencoder(generator=torch.Generator().manual_seed(0))
    for p, q in zip(conv.parameters(), again.parameters(), strict=True):
        torch.testing.assert_close(p, q, rtol=0, atol=0)


def test_frames_of_a_random_policy_with_action_repeats():
    a = collect_frames("boxing", 48, seed=0)
    assert a.shape == (48, 210, 160) and a.dtype == np.uint8
    np.testing.assert_array_equal(a, collect_frames("boxing", 48, seed=0))
    assert not np.array_equal(a, collect_frames("boxing", 48, seed=1))
    assert not np.array_equal(a, collect_frames("boxing", 48, seed=0, max_repeat=1))
    with pytest.raises(WorldError):
        collect_frames("boxing", 4, seed=0, max_repeat=0)


def test_tiny_train_save_load_round_trip(tmp_path):
    train, val = collect_frames("boxing", 48, seed=0), collect_frames("boxing", 16, seed=9)
    kw = dict(progress=False, hidden=(8,), code=3)
    model, history = train_autoencoder(train, val, "paper", Fit(2, batch_size=16), **kw)
    assert len(history["val_mse"]) <= 2 and all(0 < v < 1 for v in history["val_mse"])
    np.testing.assert_allclose(model.input_mean.numpy(), mean_frame(train), rtol=1e-6)
    save_encoder(tmp_path / "enc", model, {"note": "test"})
    loaded, meta = load_encoder(tmp_path / "enc")
    assert meta == {"note": "test"}
    np.testing.assert_array_equal(loaded.input_mean.numpy(), model.input_mean.numpy())
    x = train[:5].reshape(5, -1) / 255.0
    np.testing.assert_array_equal(
        AutoencoderEncoder(model).encode(x), AutoencoderEncoder(loaded).encode(x)
    )
    one = Fit(1, batch_size=16)
    a, _ = train_autoencoder(train[:16], val, "paper", one, **kw)  # same seed, same weights
    b, _ = train_autoencoder(train[:16], val, "paper", one, **kw)
    for p, q in zip(a.parameters(), b.parameters(), strict=True):
        torch.testing.assert_close(p, q, rtol=0, atol=0)


def test_encoder_train_saves_centring_scaling_provenance(small_encoder):
    out, metrics = small_encoder
    model, meta = load_encoder(out)
    # centring: the mean training frame, stored with the weights, equals the frames' mean
    train = collect_frames("boxing", 160, seed=1)
    np.testing.assert_allclose(model.input_mean.numpy(), mean_frame(train), rtol=1e-5, atol=1e-7)
    # held-out metrics on frames of other env seeds than training
    seeds = meta["env_seeds"]
    assert seeds == {"train": 1, "val": 1 + VAL_SEED_OFFSET, "test": 1 + TEST_SEED_OFFSET}
    test = collect_frames("boxing", 32, seed=seeds["test"])
    held = meta["held_out"]
    assert held["frames"] == 32 and held == metrics | {"val_mse": held["val_mse"]}
    assert held["mean_frame_mse"] == pytest.approx(mean_frame_mse(mean_frame(train), test))
    assert held["ratio"] == pytest.approx(held["mse"] / held["mean_frame_mse"])
    assert 0 <= held["n_dead"] <= 4 and len(held["code_std_over_range"]) == 4
    # ξ scaling: per-unit min/max over the training frames → ξ_in in [0, 1] on them
    w = make_world("boxing-pixels", 0, encoder=str(out))
    np.testing.assert_allclose(w.spec.xi_offset, meta["code_min"])
    np.testing.assert_allclose(w.spec.xi_scale, np.subtract(meta["code_max"], meta["code_min"]))
    xi = AutoencoderEncoder(model).encode(train.reshape(160, -1) / 255.0)
    xi_in = (xi - w.spec.xi_offset) / w.spec.xi_scale
    assert xi_in.min() > -1e-6 and xi_in.max() < 1 + 1e-6
    # provenance and the files beside the encoder
    for key in ("frames", "epochs_run", "arch", "policy", "history", "provenance"):
        assert key in meta, key
    assert meta["arch"] == "paper" and meta["frames"] == 160
    assert meta["provenance"]["biodream"] and "torch" in meta["provenance"]
    for f in ("metrics.json", "curve.png", "reconstructions.png"):
        assert (out / f).stat().st_size > 0, f
    assert w.encoder_arch == "paper"
    with pytest.raises(WorldError, match="encoder_arch asks 'conv'"):
        make_world("boxing-pixels", 0, encoder=str(out), encoder_arch="conv")


def test_a_boxing_run_records_which_encoder_it_used(small_encoder, tmp_path):
    """timing.json keeps the encoder's folder, arch and the SHA-256 of its weights file."""
    import hashlib
    import json

    from biodream.core.config import resolve
    from biodream.run.training import train

    out, _ = small_encoder
    cfg = resolve(
        "debug", [f"world_options.encoder={out}", "phases.T=5"], world="boxing-pixels", games=1
    )
    run = train(cfg, tmp_path / "run", progress=False)
    world = json.loads((run / "timing.json").read_text())["code"][0]["world"]
    digest = hashlib.sha256((out / "encoder.safetensors").read_bytes()).hexdigest()
    assert world == {
        "encoder": str(out.resolve()),
        "encoder_arch": "paper",
        "encoder_sha256": digest,
    }
    assert make_world("pong-ram", 0).sources() == {}


@pytest.mark.parametrize(
    ("kw", "fragment"),
    [
        ({"frames": 10}, "--frames 10: too few"),
        ({"arch": "vit"}, "unknown encoder arch 'vit' (valid: paper, conv)"),
        ({"code_activation": "gelu"}, "unknown code activation"),
        ({"world": "tetris"}, "no Atari game"),
    ],
)
def test_encoder_train_bad_input_is_one_line(tmp_path, kw, fragment):
    with pytest.raises(WorldError) as err:
        train_encoder(EncoderRecipe(**{"frames": 64, **kw}), tmp_path / "e", progress=False)
    assert fragment in str(err.value) and "\n" not in str(err.value)
    assert not (tmp_path / "e").exists()


def test_encoder_train_command_and_recipe_share_their_defaults():
    """One recipe: ``biodream encoder train``'s defaults are :class:`EncoderRecipe`'s and
    ``train_encoder``'s."""
    import dataclasses
    import inspect

    from biodream.cli import build_parser
    from biodream.cli.encoder import CONV_CHANNELS as CLI_CHANNELS
    from biodream.worlds.encoders import CONV_CHANNELS

    assert CLI_CHANNELS == CONV_CHANNELS
    a = vars(build_parser().parse_args(["encoder", "train"]))
    fields = {f.name: f.default for f in dataclasses.fields(EncoderRecipe)}
    shared = set(a) & set(fields)
    assert len(shared) >= 15, sorted(shared)
    assert {k: a[k] for k in shared} == {k: fields[k] for k in shared}
    params = inspect.signature(train_encoder).parameters
    assert a["device"] == params["device"].default
    assert a["no_progress"] is not params["progress"].default


def test_boxing_world_without_an_encoder_says_how_to_train_one(tmp_path, monkeypatch):
    monkeypatch.setenv("BIODREAM_CACHE", str(tmp_path))
    with pytest.raises(WorldError) as err:
        make_world("boxing-pixels", 0)
    assert "biodream encoder train" in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(WorldError, match="valid: paper, conv"):
        make_world("boxing-pixels", 0, encoder_arch="vit")


def test_truncated_encoder_file_is_a_world_error(tiny_encoder, tmp_path):
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(tiny_encoder, broken)
    w = broken / "encoder.safetensors"
    w.write_bytes(w.read_bytes()[: len(w.read_bytes()) // 2])
    for call in (
        lambda: load_encoder(broken),
        lambda: make_world("boxing-pixels", 0, encoder=broken),
    ):
        with pytest.raises(WorldError) as err:
            call()
        assert "broken" in str(err.value) and "\n" not in str(err.value)
    (broken / "encoder.json").write_text("{not json")
    with pytest.raises(WorldError):
        load_encoder(broken)


def test_boxing_pixels_world(tiny_encoder):
    w = make_world("boxing-pixels", 0, encoder=str(tiny_encoder))
    s = w.spec
    assert s.n_actions == 18 and s.action_names[0] == "NOOP" and s.dim == 4
    xi = w.reset()
    assert xi.shape == (4,) and np.all(np.isfinite(xi))
    assert w.draw(xi).shape == (210, 160) and w.draw(xi).dtype == np.uint8
    assert w.frame().shape == (210, 160, 3)
    actions = np.random.default_rng(0).integers(0, 18, 50)
    a = _run(w, actions)
    w2 = make_world("boxing-pixels", 0, encoder=str(tiny_encoder))
    w2.reset()
    _same(a, _run(w2, actions))


@pytest.fixture
def one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.mark.parametrize("pool", [1, 2])
def test_conv_encoder_codes_a_frame_alike_alone_or_among_others(one_thread, pool):
    """encode_rows: each frame's code bitwise equal to its code alone (the batched linear
    layer would differ: its max |Δ| is asserted > 0, so the check can fail), at pool 1 on
    the batched path and at pool 2 on the per-frame fallback."""
    model = ConvAutoencoder(pool=pool, generator=torch.Generator().manual_seed(0)).eval()
    assert model.batchable == (pool == 1)
    x = torch.rand(5, 210 * 160, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        alone = torch.cat([model.encode(x[i : i + 1]) for i in range(5)])
        assert torch.equal(model.encode_rows(x), alone)
        assert torch.equal(model.encode_rows(x[2:3]), alone[2:3])
        if pool == 1:
            assert (model.encode(x) - alone).abs().max() > 0


def test_boxing_worlds_stepped_together_match_each_alone(one_thread, tmp_path):
    """step_many (one encoder call for the frames of 3 Boxing worlds) gives each world the
    ξ, rewards and ends it has when stepped alone, and its episode flags."""
    model = ConvAutoencoder(generator=torch.Generator().manual_seed(0))
    enc = save_encoder(tmp_path / "conv", model, {"code_min": [-1.0] * 36, "code_max": [1.0] * 36})
    actions = np.random.default_rng(0).integers(0, 18, (40, 3))
    together = [make_world("boxing-pixels", s, encoder=str(enc)) for s in range(3)]
    alone = [make_world("boxing-pixels", s, encoder=str(enc)) for s in range(3)]
    assert together[0]._encoder.model is together[1]._encoder.model  # one shared encoder
    for w, v in zip(together, alone, strict=True):
        np.testing.assert_array_equal(w.reset(), v.reset())
    for a in actions:
        both = type(together[0]).step_many(together, a)
        for (x, r, d), v, ab in zip(both, alone, a, strict=True):
            y, s, e = v.step(int(ab))
            np.testing.assert_array_equal(x, y)
            assert (r, d) == (s, e)


# --------------------------------------------------------------------------- gym


def test_cartpole_runs_an_episode_to_its_end():
    w = make_world("gym:CartPole-v1", 0)
    xi = w.reset()
    total, done, steps = 0.0, False, 0
    while not done:
        xi, r, done = w.step(steps % 2)  # alternate: ends by termination or truncation
        total += r
        steps += 1
        assert steps <= 500
    assert total == steps
    for _ in range(3):  # stepping past the end does not crash
        xi2, r, d = w.step(1)
        np.testing.assert_array_equal(xi2, xi)
        assert r == 0.0 and d
    xi0 = w.reset()
    assert not np.array_equal(xi0, xi)
    assert w.step(0)[2] is False
    assert w.frame().dtype == np.uint8

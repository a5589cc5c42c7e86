"""The conv autoencoder learns (not the mean frame), keeps every code unit alive, round-trips."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from biodream.worlds.encoder_training import (
    Fit,
    centred_std,
    held_out_metrics,
    mean_frame,
    train_autoencoder,
)
from biodream.worlds.encoders import (
    CONFIG_FILE,
    AutoencoderEncoder,
    ConvAutoencoder,
    load_encoder,
    save_encoder,
)

SHAPE = (32, 32)


def blob_frames(n: int, seed: int) -> np.ndarray:
    """(n, 32, 32) uint8: a dark background with a bright 6×6 blob at a random place."""
    rng = np.random.default_rng(seed)
    out = np.full((n, *SHAPE), 20, np.uint8)
    for f, (r, c) in zip(out, rng.integers(0, 32 - 6, size=(n, 2)), strict=True):
        f[r : r + 6, c : c + 6] = 230
    return out


@pytest.fixture(scope="module")
def blob_conv():
    """A conv AE (channels 4-8-8-8, code 4) on 384 blob frames, 10 epochs (about 7 s)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny convolutions: more threads only contend
    train, val = blob_frames(384, 0), blob_frames(64, 1)
    fit = Fit(epochs=10, batch_size=16, lr=3e-3, seed=0, patience=10)
    model, history = train_autoencoder(
        train, val, "conv", fit, progress=False, code=4, channels=(4, 8, 8, 8)
    )
    torch.set_num_threads(threads)
    return model, history, train


def test_conv_learns_the_blob_not_the_mean_frame(blob_conv):
    model, history, train = blob_conv
    test = blob_frames(128, 2)
    m = held_out_metrics(model, train, test)
    # 0.34 here; the format-2 conv (ReLU, unscaled input) stays at the mean frame: 1.000
    assert m["ratio"] < 0.6, m["ratio"]
    assert m["n_dead"] == 0, m["dead_units"]
    assert min(m["code_std_over_range"]) > 0.02
    assert history["val_mse"][-1] < 0.7 * history["val_mse"][0]
    # standardised input: input_scale is the std of the centred training pixels
    mean = mean_frame(train)
    assert float(model.input_scale) == pytest.approx(centred_std(train, mean), rel=1e-5)
    np.testing.assert_allclose(model.input_mean.numpy(), mean, rtol=1e-6)


def test_conv_save_load_round_trip(blob_conv, tmp_path):
    model, _, train = blob_conv
    save_encoder(tmp_path / "enc", model, {"note": "blob"})
    loaded, meta = load_encoder(tmp_path / "enc")
    assert meta == {"note": "blob"} and isinstance(loaded, ConvAutoencoder)
    assert loaded.sizes() == model.sizes() and loaded.activation == "elu"
    assert float(loaded.input_scale) == float(model.input_scale) != 1.0
    x = train[:7].reshape(7, -1) / 255.0
    a, b = AutoencoderEncoder(model), AutoencoderEncoder(loaded)
    np.testing.assert_array_equal(a.encode(x), b.encode(x))
    np.testing.assert_array_equal(a.decode(a.encode(x)), b.decode(b.encode(x)))
    # warm start (train_encoder's init): the weights of ``loaded``, buffers from the frames
    again, _ = train_autoencoder(
        train[:32], train[32:48], "conv", Fit(epochs=1, lr=0.0), init=loaded, progress=False,
        code=4, channels=(4, 8, 8, 8),
    )  # fmt: skip
    for name, p in again.state_dict().items():
        if not name.startswith("input_"):
            torch.testing.assert_close(p, loaded.state_dict()[name], rtol=0, atol=0)
    np.testing.assert_allclose(again.input_mean.numpy(), mean_frame(train[:32]), rtol=1e-6)


def test_format_2_conv_file_loads_unscaled_with_relu(tmp_path):
    old = ConvAutoencoder(
        SHAPE, 3, (2, 2, 2, 2), torch.Generator().manual_seed(0), activation="relu"
    )
    save_encoder(tmp_path / "old", old, {})
    cfg_file = tmp_path / "old" / CONFIG_FILE
    cfg = json.loads(cfg_file.read_text())
    cfg["format"] = 2
    del cfg["sizes"]["activation"]
    cfg_file.write_text(json.dumps(cfg))
    from safetensors.torch import load_file, save_file

    w = tmp_path / "old" / "encoder.safetensors"
    state = load_file(str(w))
    del state["input_scale"]
    save_file(state, str(w))
    loaded, _ = load_encoder(tmp_path / "old")
    assert loaded.activation == "relu" and float(loaded.input_scale) == 1.0
    x = torch.rand(2, SHAPE[0] * SHAPE[1])
    with torch.no_grad():
        torch.testing.assert_close(loaded(x), old(x), rtol=0, atol=0)
    with pytest.raises(ValueError, match="activation"):
        ConvAutoencoder(SHAPE, 3, (2, 2, 2, 2), activation="tanh")


def test_a_pooled_conv_encoder_sees_only_block_means_and_decodes_at_full_size(tmp_path):
    """pool = 2: the encoder reads the frame averaged over 2 x 2 blocks (so two frames with
    the same block means get the same code), the decoder still returns a full (H, W) frame,
    and the pooling factor survives a save and load (files without it load unpooled)."""
    gen = torch.Generator().manual_seed(0)
    shape = (30, 20)  # not multiples of 32: padded, then pooled
    pooled = ConvAutoencoder(shape, 3, (2, 2, 2, 2), gen, pool=2)
    x = torch.rand(1, 30, 20)
    # same 2 x 2 block means on the padded 32 x 32 grid (padding: 1 row and 6 columns each side)
    y = x.clone()
    y[0, 1, 0], y[0, 2, 0] = x[0, 1, 0] + 0.1, x[0, 2, 0] - 0.1  # rows 2-3 of the grid: a block
    with torch.no_grad():
        zx, zy = pooled.encode(x.reshape(1, -1)), pooled.encode(y.reshape(1, -1))
        torch.testing.assert_close(zx, zy, rtol=0, atol=1e-6)
        unpooled = ConvAutoencoder(shape, 3, (2, 2, 2, 2), torch.Generator().manual_seed(0))
        assert (
            unpooled.encode(x.reshape(1, -1)) - unpooled.encode(y.reshape(1, -1))
        ).abs().max() > 1e-6
        assert pooled.decode(zx).shape == (1, 30 * 20)
    assert pooled.sizes()["pool"] == 2 and unpooled.sizes()["pool"] == 1
    save_encoder(tmp_path / "p", pooled, {})
    loaded, _ = load_encoder(tmp_path / "p")
    assert loaded.pool == 2
    with torch.no_grad():
        torch.testing.assert_close(loaded.encode(x.reshape(1, -1)), zx, rtol=0, atol=0)
    cfg_file = tmp_path / "p" / CONFIG_FILE
    cfg = json.loads(cfg_file.read_text())
    save_encoder(tmp_path / "u", unpooled, {})
    ucfg = json.loads((tmp_path / "u" / CONFIG_FILE).read_text())
    del ucfg["sizes"]["pool"]  # a file written before the option
    (tmp_path / "u" / CONFIG_FILE).write_text(json.dumps(ucfg))
    assert load_encoder(tmp_path / "u")[0].pool == 1 and cfg["sizes"]["pool"] == 2
    with pytest.raises(ValueError, match="pool"):
        ConvAutoencoder(shape, 3, (2, 2, 2, 2), pool=3)


def test_an_encoder_file_cannot_make_biodream_allocate_what_it_likes(tmp_path, blob_conv):
    """load_encoder sizes the model its config describes before building it, and reads the
    weights through safe_io: huge sizes or a FIFO for the weights are one-line WorldErrors."""
    import json
    import os

    from biodream.worlds.base import WorldError
    from biodream.worlds.encoders import CONFIG_FILE, WEIGHTS_FILE, load_encoder, save_encoder

    d = tmp_path / "enc"
    save_encoder(d, blob_conv[0], {})
    load_encoder(d)  # the saved one loads
    cfg = json.loads((d / CONFIG_FILE).read_text())
    big = dict(cfg, sizes={"arch": "paper", "n_in": 10**7, "hidden": [10**6], "code": 8})
    (d / CONFIG_FILE).write_text(json.dumps(big))
    with pytest.raises(WorldError, match="bytes \\(limit"):
        load_encoder(d)
    (d / CONFIG_FILE).write_text(json.dumps(cfg))
    (d / WEIGHTS_FILE).unlink()
    os.mkfifo(d / WEIGHTS_FILE)
    with pytest.raises(WorldError):
        load_encoder(d)  # refused at once, never waited on


def test_the_recipe_makes_the_same_encoder_twice(tmp_path):
    """Fig 4A's conditions run on different machines must see one encoder: the recipe
    (frames of seeded games, seeded init and batches) gives the same weights, byte for byte."""
    from biodream.worlds.encoder_training import EncoderRecipe, train_encoder

    recipe = EncoderRecipe(frames=40, epochs=1, patience=1, pool=2, batch_size=16)
    threads = torch.get_num_threads()
    torch.set_num_threads(2)  # as the committed encoder was trained (--threads 2)
    try:
        for name in ("a", "b"):
            train_encoder(recipe, tmp_path / name, progress=False)
    finally:
        torch.set_num_threads(threads)
    a, b = ((tmp_path / n / "encoder.safetensors").read_bytes() for n in ("a", "b"))
    assert len(a) > 1000 and a == b

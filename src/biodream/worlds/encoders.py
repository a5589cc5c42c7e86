"""Encoders: an observation vector x (RAM bytes, pixels, a Box observation) → world state ξ.

One interface serves every world (:class:`Encoder`): ``encode(x) -> ξ`` and, where it
exists, ``decode(ξ) -> x`` (only used to draw dreams). Three kinds:

- :class:`IdentityEncoder`: ξ = x (Pong RAM bytes, low-dimensional Gym observations);
- :class:`RandomProjection`: ξ = F x, F a fixed Gaussian matrix (Pong from pixels, paper
  §Pong from pixels: mean 0, variance 0.1);
- :class:`AutoencoderEncoder`: ξ = encoder part of a trained autoencoder (Boxing from
  pixels): :class:`Autoencoder`, the paper's fully connected 33600-128-64-36-64-128-33600
  (arch ``paper``), or :class:`ConvAutoencoder` (arch ``conv``), same 36-d code; both centre
  their input on the mean training frame they store.

This module only builds and *loads* autoencoders; frames are collected and autoencoders
trained in :mod:`biodream.worlds.encoder_training`.

Autoencoders are saved as ``encoder.safetensors`` (weights) + ``encoder.json`` (sizes,
code statistics, provenance) in one directory; no pickle.
"""

from __future__ import annotations

import json
import math
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from biodream.run.safe_io import (
    RunError,
    ensure_dir,
    memory_limit,
    read_bytes,
    read_text,
    write_bytes,
    write_text,
)
from biodream.worlds.base import WorldError

WEIGHTS_FILE = "encoder.safetensors"
CONFIG_FILE = "encoder.json"
FORMAT_VERSION = 3
"""3: the conv arch's ``input_scale`` buffer and ``activation``; 2: ``arch``, ``output`` and
the ``input_mean`` buffer (centring); 2 and 1 still load."""


# --------------------------------------------------------------------------- interface


class Encoder(ABC):
    """Maps an observation vector x (n_in,) to ξ (dim,) float64, deterministically."""

    n_in: int
    dim: int

    @abstractmethod
    def encode(self, x: np.ndarray) -> np.ndarray:
        """x (n_in,) or (n, n_in) → ξ (dim,) or (n, dim), float64."""

    def decode(self, xi: np.ndarray) -> np.ndarray | None:
        """An observation vector (n_in,) that encodes to about ξ; None where there is none."""
        return None


class IdentityEncoder(Encoder):
    """ξ = x (as float64)."""

    def __init__(self, n_in: int):
        self.n_in = self.dim = int(n_in)

    def encode(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, dtype=np.float64).copy()

    def decode(self, xi: np.ndarray) -> np.ndarray:
        return np.asarray(xi, dtype=np.float64).copy()


class RandomProjection(Encoder):
    """ξ = F x with F (dim, n_in) i.i.d. Gaussian, mean 0, variance ``variance``.

    F comes from its own ``seed`` (numpy PCG64), so every realization of a world shares it
    unless asked otherwise.
    """

    def __init__(self, n_in: int, dim: int, seed: int = 0, variance: float = 0.1):
        self.n_in, self.dim, self.seed, self.variance = int(n_in), int(dim), int(seed), variance
        need, limit = self.dim * (self.n_in + self.dim) * 8, memory_limit()
        if need > limit:
            raise WorldError(
                f"world_options.dim={self.dim}: the projection matrix needs about "
                f"{need / 2**30:.1f} GiB, over the limit of {limit / 2**30:.1f} GiB; lower it"
            )
        rng = np.random.default_rng(self.seed)
        self.F = rng.normal(0.0, math.sqrt(variance), size=(self.dim, self.n_in))

    def encode(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, dtype=np.float64) @ self.F.T

    def decode(self, xi: np.ndarray) -> np.ndarray:
        """The minimum-norm x with F x = ξ: x = Fᵀ (F Fᵀ)⁻¹ ξ."""
        return self.F.T @ np.linalg.solve(self.F @ self.F.T, np.asarray(xi, dtype=np.float64))


# --------------------------------------------------------------------------- autoencoder

CODE_ACTIVATIONS = ("linear", "tanh", "relu")
ARCHS = ("paper", "conv")
CONV_ACTIVATIONS = ("elu", "relu")
CONV_CHANNELS = (8, 16, 32, 32)
"""The conv arch's default channels (four stride-2 convolutions)."""
CONV_POOLS = (1, 2, 4)
"""The conv arch's input pooling factors (the encoder sees the frame averaged over p × p)."""


def _code_activation(name: str) -> list[nn.Module]:
    if name not in CODE_ACTIVATIONS:
        raise ValueError(f"code_activation {name!r} (valid: {', '.join(CODE_ACTIVATIONS)})")
    layers: dict[str, list[nn.Module]] = {"linear": [], "tanh": [nn.Tanh()], "relu": [nn.ReLU()]}
    return layers[name]


class _Centred(nn.Module):
    """What both architectures share: frame vectors x (…, n_in) with pixels in [0, 1].

    ``encode(x) = encoder(x - input_mean)`` and ``decode(ξ) = decoder(ξ) + input_mean``
    (``output="residual"``: a linear output that predicts x - mean) or ``sigmoid(decoder(ξ))``
    (``output="sigmoid"``: the format-1 files). ``input_mean`` is a buffer saved with the
    weights: the mean training frame (zero until a trainer sets it).
    """

    arch: str
    n_in: int
    code: int
    code_activation: str
    output: str
    encoder: nn.Module
    decoder: nn.Module
    input_mean: torch.Tensor  # a buffer (register_buffer in _init_centring)

    def _init_centring(self, n_in: int, output: str) -> None:
        if output not in ("residual", "sigmoid"):
            raise ValueError(f"output {output!r} (valid: residual, sigmoid)")
        self.output = output
        self.register_buffer("input_mean", torch.zeros(n_in))

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        return self.encoder(x - self.input_mean)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        y = self.decoder(z)
        return torch.sigmoid(y) if self.output == "sigmoid" else y + self.input_mean

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.decode(self.encode(x))

    def encode_rows(self, x: torch.Tensor) -> torch.Tensor:
        """``encode`` of the frames x (n, n_in), each with the numbers it has alone (n = 1).

        On CPU a linear layer takes a matrix-vector kernel for one row and a matrix-matrix
        kernel for more, which round differently; so here each row is encoded alone."""
        if x.shape[0] <= 1:
            return self.encode(x)
        return torch.cat([self.encode(x[i : i + 1]) for i in range(x.shape[0])])


class Autoencoder(_Centred):
    """The paper's fully connected autoencoder n_in-h1-h2-code-h2-h1-n_in (arch ``paper``).

    Defaults are the paper's 33600-128-64-36-64-128-33600 with ReLU hidden layers. The code
    layer is linear by default (``code_activation``: linear, tanh or relu; a ReLU code can
    die, i.e. stay 0 on every frame). Inputs are centred on ``input_mean``, the output is
    linear around it (``output="residual"``) or a sigmoid (``"sigmoid"``, format-1 files).
    Weights are drawn like ``nn.Linear``'s default, U(±1/sqrt(fan_in)), from ``generator``
    (no global seeding).
    """

    arch = "paper"

    def __init__(
        self,
        n_in: int = 33600,
        hidden: tuple[int, ...] = (128, 64),
        code: int = 36,
        generator: torch.Generator | None = None,
        code_activation: str = "linear",
        output: str = "residual",
    ):
        super().__init__()
        self.n_in, self.hidden, self.code = int(n_in), tuple(int(h) for h in hidden), int(code)
        self.code_activation = code_activation
        self._init_centring(self.n_in, output)
        sizes = [self.n_in, *self.hidden, self.code]
        enc: list[nn.Module] = []
        for a, b in zip(sizes[:-1], sizes[1:], strict=True):
            enc += [nn.Linear(a, b), nn.ReLU()]
        enc = enc[:-1] + _code_activation(code_activation)
        dec: list[nn.Module] = []
        rev = sizes[::-1]
        for a, b in zip(rev[:-1], rev[1:], strict=True):
            dec += [nn.Linear(a, b), nn.ReLU()]
        self.encoder = nn.Sequential(*enc)
        self.decoder = nn.Sequential(*dec[:-1])
        with torch.no_grad():
            for m in self.modules():
                if isinstance(m, nn.Linear):
                    bound = 1.0 / math.sqrt(m.in_features)
                    nn.init.uniform_(m.weight, -bound, bound, generator=generator)
                    nn.init.uniform_(m.bias, -bound, bound, generator=generator)

    def sizes(self) -> dict[str, Any]:
        return {
            "arch": self.arch,
            "n_in": self.n_in,
            "hidden": list(self.hidden),
            "code": self.code,
            "code_activation": self.code_activation,
            "output": self.output,
        }


class ConvAutoencoder(_Centred):
    """A convolutional autoencoder with the same code size (arch ``conv``).

    The (H, W) frame, zero-padded to multiples of 16 · ``pool``, is averaged over
    ``pool`` × ``pool`` blocks (``pool`` = 1: not at all; 2: a 4× cheaper encoder), goes
    through four 4×4 stride-2 convolutions (``activation``: ELU, or ReLU as in format-2
    files; ``channels``) and one linear layer to the code (``code_activation``); the decoder
    mirrors it at full resolution (a linear layer to (H/16, W/16) maps, four 4×4 stride-2
    transposed convolutions, the last linear) and crops back to (H, W). (The padding to
    multiples of 16 · ``pool`` also sizes the decoder: on 210 × 160 Boxing frames pool 1 and
    2 pad to 224 × 160, pool 4 to 256 × 192. Code older than the option reads a pooled
    file's weights as the wrong size and refuses it.)
    Inputs and outputs are flat (…, H·W) vectors, pixels in [0, 1], *standardised*:
    ``encode(x) = encoder((x - input_mean) / input_scale)`` and ``decode(ξ) = input_mean +
    input_scale · decoder(ξ)`` (``output`` is always ``residual``). ``input_scale`` (a
    buffer, saved with the weights; 1 until a trainer sets it) is the std of the centred
    training pixels. Without it (format 2: scale 1) centred Boxing pixels have std ≈ 0.07,
    the code of a default-initialised net is ~1e-3 and the decoder learns to output the
    mean frame and ignore it. Weights: PyTorch's default init, seeded from ``generator``
    inside ``torch.random.fork_rng`` (the global stream is left as it was).
    """

    arch = "conv"
    input_scale: torch.Tensor  # a buffer (register_buffer in __init__)

    def __init__(
        self,
        shape: tuple[int, int] = (210, 160),
        code: int = 36,
        channels: tuple[int, ...] = CONV_CHANNELS,
        generator: torch.Generator | None = None,
        code_activation: str = "linear",
        activation: str = "elu",
        pool: int = 1,
    ):
        super().__init__()
        if int(pool) not in CONV_POOLS:
            raise ValueError(f"pool {pool} (valid: {', '.join(map(str, CONV_POOLS))})")
        if len(channels) != 4:
            raise ValueError(f"channels {tuple(channels)}: four are needed")
        if activation not in CONV_ACTIVATIONS:
            raise ValueError(f"activation {activation!r} (valid: {', '.join(CONV_ACTIVATIONS)})")
        self.shape = (int(shape[0]), int(shape[1]))
        self.n_in, self.code = self.shape[0] * self.shape[1], int(code)
        self.channels = c = tuple(int(k) for k in channels)
        self.code_activation, self.activation, self.pool = code_activation, activation, int(pool)
        self._init_centring(self.n_in, "residual")
        self.register_buffer("input_scale", torch.ones(()))
        A = {"elu": nn.ELU, "relu": nn.ReLU}[activation]
        H, W = (16 * self.pool * math.ceil(s / (16 * self.pool)) for s in self.shape)
        top, left = (H - self.shape[0]) // 2, (W - self.shape[1]) // 2
        self._crop = (top, left)
        pad = (left, W - self.shape[1] - left, top, H - self.shape[0] - top)
        h, w = H // 16, W // 16  # the decoder's first maps
        he, we = h // self.pool, w // self.pool  # the encoder's last
        pooling = [nn.AvgPool2d(self.pool)] if self.pool > 1 else []
        # each image's feature maps fill whole SIMD vectors: elementwise ops then round an
        # image's entries alike whatever the batch (see encode_rows)
        self.batchable = all(
            (c[k] * (H // self.pool >> (k + 1)) * (W // self.pool >> (k + 1))) % 64 == 0
            for k in range(4)
        )
        seed = None if generator is None else int(torch.randint(2**62, (1,), generator=generator))
        with torch.random.fork_rng(devices=[]):
            if seed is not None:
                torch.manual_seed(seed)
            self.encoder = nn.Sequential(
                nn.Unflatten(-1, (1, *self.shape)), nn.ZeroPad2d(pad), *pooling,
                nn.Conv2d(1, c[0], 4, 2, 1), A(),
                nn.Conv2d(c[0], c[1], 4, 2, 1), A(),
                nn.Conv2d(c[1], c[2], 4, 2, 1), A(),
                nn.Conv2d(c[2], c[3], 4, 2, 1), A(),
                nn.Flatten(-3), nn.Linear(c[3] * he * we, self.code),
                *_code_activation(code_activation),
            )  # fmt: skip
            # encode_rows: the layers from here (the last linear and the code activation)
            self._head = max(i for i, m in enumerate(self.encoder) if isinstance(m, nn.Linear))
            self.decoder = nn.Sequential(
                nn.Linear(self.code, c[3] * h * w), A(), nn.Unflatten(-1, (c[3], h, w)),
                nn.ConvTranspose2d(c[3], c[2], 4, 2, 1), A(),
                nn.ConvTranspose2d(c[2], c[1], 4, 2, 1), A(),
                nn.ConvTranspose2d(c[1], c[0], 4, 2, 1), A(),
                nn.ConvTranspose2d(c[0], 1, 4, 2, 1),
            )  # fmt: skip

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        lead = x.shape[:-1]
        z = self.encoder(((x - self.input_mean) / self.input_scale).reshape(-1, self.n_in))
        return z.reshape(*lead, self.code)

    def encode_rows(self, x: torch.Tensor) -> torch.Tensor:
        """``encode`` of the frames x (n, n_in), each with the numbers it has alone, about 2×
        cheaper per frame than one call per frame at n = 10 (on one CPU thread).

        With one thread the convolutions and their activations compute each image alike
        whatever n is (checked in tests/worlds/test_worlds.py), so they run on the whole batch;
        the last linear layer (and the code activation) runs per frame, because one row takes
        a matrix-vector kernel that rounds differently from the batched one. With more
        threads the work split depends on n, and each frame is encoded alone (also when an
        image's feature maps are not whole multiples of 64 entries, where vectorised loops
        would leave a remainder at a place that depends on n)."""
        if x.shape[0] <= 1 or torch.get_num_threads() != 1 or not self.batchable:
            return super().encode_rows(x)
        layers = list(self.encoder.children())
        h = ((x - self.input_mean) / self.input_scale).reshape(-1, self.n_in)
        for m in layers[: self._head]:
            h = m(h)
        rows = []
        for i in range(h.shape[0]):
            z = h[i : i + 1]
            for m in layers[self._head :]:
                z = m(z)
            rows.append(z)
        return torch.cat(rows)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        lead = z.shape[:-1]
        y = self.decoder(z.reshape(-1, self.code))
        (top, left), (H, W) = self._crop, self.shape
        y = y[:, 0, top : top + H, left : left + W].reshape(*lead, self.n_in)
        return self.input_mean + self.input_scale * y

    def sizes(self) -> dict[str, Any]:
        return {
            "arch": self.arch,
            "shape": list(self.shape),
            "n_in": self.n_in,
            "channels": list(self.channels),
            "activation": self.activation,
            "code": self.code,
            "code_activation": self.code_activation,
            "output": self.output,
            "pool": self.pool,
        }


AnyAutoencoder = Autoencoder | ConvAutoencoder


def build_autoencoder(
    sizes: dict[str, Any], generator: torch.Generator | None = None
) -> AnyAutoencoder:
    """The untrained autoencoder that ``sizes`` (a model's ``sizes()``) describes.

    Format-1 files have no ``arch``/``output``: they are ``paper`` with a ReLU code and a
    sigmoid output (the defaults then). Format-2 conv files have no ``activation``: ReLU.
    """
    arch = sizes.get("arch", "paper")
    if arch == "paper":
        return Autoencoder(
            int(sizes["n_in"]),
            tuple(sizes["hidden"]),
            int(sizes["code"]),
            generator,
            code_activation=sizes.get("code_activation", "relu"),
            output=sizes.get("output", "sigmoid"),
        )
    if arch == "conv":
        return ConvAutoencoder(
            tuple(sizes["shape"]),
            int(sizes["code"]),
            tuple(sizes["channels"]),
            generator,
            code_activation=sizes.get("code_activation", "linear"),
            activation=sizes.get("activation", "relu"),
            pool=int(sizes.get("pool", 1)),
        )
    raise ValueError(f"arch {arch!r} (valid: {', '.join(ARCHS)})")


class AutoencoderEncoder(Encoder):
    """ξ = the encoder half of an autoencoder (centring included); decode = its decoder."""

    def __init__(self, model: AnyAutoencoder):
        self.model = model.eval().to("cpu", torch.float32)
        self.n_in, self.dim = model.n_in, model.code

    @staticmethod
    @torch.no_grad()
    def _apply(fn, x: np.ndarray) -> np.ndarray:
        a = np.asarray(x, dtype=np.float32)
        # a (1, n) batch: torch's 1-d matrix-vector path is ~10x slower on CPU
        out = fn(torch.as_tensor(a.reshape(-1, a.shape[-1]))).double().numpy()
        return out.reshape(*a.shape[:-1], out.shape[-1])

    def encode(self, x: np.ndarray) -> np.ndarray:
        """ξ (…, code) of the frames x (…, n_in); a frame's ξ is the same alone as among others
        (:meth:`ConvAutoencoder.encode_rows`), so worlds may encode their frames together."""
        return self._apply(self.model.encode_rows, x)

    def decode(self, xi: np.ndarray) -> np.ndarray:
        return self._apply(self.model.decode, xi)


# --------------------------------------------------------------------------- files


def save_encoder(path: str | Path, model: AnyAutoencoder, meta: dict[str, Any]) -> Path:
    """Write ``path/encoder.safetensors`` + ``path/encoder.json``; returns the directory.
    Through :mod:`biodream.run.safe_io`: each file replaced atomically, never written through a
    link planted in its place."""
    from safetensors.torch import save

    out = ensure_dir(Path(path))
    tensors = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    write_bytes(out / WEIGHTS_FILE, save(tensors), out)
    config = {"format": FORMAT_VERSION, "sizes": model.sizes(), "meta": meta}
    write_text(out / CONFIG_FILE, json.dumps(config, indent=2, sort_keys=True), out)
    return out


def load_encoder(path: str | Path) -> tuple[AnyAutoencoder, dict[str, Any]]:
    """Read an autoencoder saved by :func:`save_encoder` (its directory or either file).

    Raises :class:`WorldError` (one line) when files are missing, truncated or inconsistent.
    """
    from safetensors import SafetensorError
    from safetensors.torch import load as load_safetensors

    p = Path(path)
    d = p.parent if p.suffix in (".safetensors", ".json") else p
    wfile, cfile = d / WEIGHTS_FILE, d / CONFIG_FILE
    for f in (wfile, cfile):
        if not f.is_file():
            raise WorldError(
                f"encoder {path}: missing {f.name} (train one: biodream encoder train)"
            )
    limit = memory_limit()
    try:
        config = json.loads(read_text(cfile, 2**20))
        with torch.device("meta"):  # its size first, nothing allocated
            n_bytes = 4 * sum(
                t.numel() for t in build_autoencoder(config["sizes"]).state_dict().values()
            )
        if n_bytes > limit:
            raise WorldError(f"encoder {path}: its sizes need {n_bytes} bytes (limit {limit})")
        model = build_autoencoder(config["sizes"])
        state = load_safetensors(read_bytes(wfile, limit))
        if config.get("format", 1) < 2:  # format 1: no centring buffer
            state.setdefault("input_mean", torch.zeros(model.n_in))
        if isinstance(model, ConvAutoencoder) and config.get("format", 1) < 3:
            state.setdefault("input_scale", torch.ones(()))  # format 2: no scaling
        model.load_state_dict(state)
    except WorldError:
        raise
    except RunError as err:  # not a regular file, or larger than the limit
        raise WorldError(f"encoder {path}: {err}") from None
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, ValueError) as err:
        raise WorldError(f"encoder {path}: broken file ({type(err).__name__}: {err})") from None
    except (SafetensorError, RuntimeError, OSError) as err:
        msg = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise WorldError(f"encoder {path}: broken weights file ({msg})") from None

    return model.eval(), dict(config.get("meta", {}))

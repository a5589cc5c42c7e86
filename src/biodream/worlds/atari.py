"""Atari worlds (SPEC §7) on ``ale_py.AtariEnv`` directly (no gym wrappers: faster).

All share :class:`AtariWorld`: one ALE emulator with frameskip 4, sticky actions 0.25
(old gym ``*Deterministic-v0`` semantics: the ALE repeats the previous action with that
probability each frame), difficulty 0, the game's minimal action set, seeded once at
construction (``reset(seed=...)`` reloads the ROM, ~90 ms; a plain reset is ~3 ms). A world
only says which actions it offers, how ξ is read off the emulator and how ξ is drawn.

- ``pong-ram``: ξ = RAM bytes [49, 50, 51, 54] (ball x, opponent y, player y, ball y).
- ``pong-pixels``: ξ = F x, x the 33,600 black/white pixels, F Gaussian (mean 0, var 0.1).
- ``boxing-pixels``: ξ = autoencoder code (D = 36) of the gray frame / 255. The world only
  loads its encoder; :mod:`biodream.worlds.encoder_training` makes one.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
from abc import abstractmethod
from collections.abc import Sequence
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from biodream.worlds.base import CALIBRATION_SEED, World, WorldError, WorldSpec
from biodream.worlds.encoders import (
    ARCHS,
    WEIGHTS_FILE,
    AutoencoderEncoder,
    Encoder,
    IdentityEncoder,
    RandomProjection,
    load_encoder,
)

FRAMESKIP = 4
STICKY = 0.25
HEIGHT, WIDTH = 210, 160
N_PIXELS = HEIGHT * WIDTH

_GAMES = {"pong": "pong", "boxing": "boxing"}
PRIME_FRAMES = 12
"""Frames of the previous action applied to set the ALE's sticky action on a restore
(:meth:`AtariWorld.restore_state`): it stays unset with probability 0.25^12 ≈ 6e-8."""
_STATE_MAGIC = b"BDALE1"


def game_of(name: str) -> str:
    """The ALE game of a world or game name: ``pong-ram`` → ``pong``, ``boxing`` → ``boxing``."""
    game = name.split("-")[0]
    if game not in _GAMES:
        raise WorldError(f"no Atari game for {name!r} (valid: {', '.join(_GAMES)})")
    return _GAMES[game]


def make_ale(game: str, seed: int, sticky: float = STICKY):
    """An ``ale_py.AtariEnv`` (RAM observations, frameskip handled by us), seeded once."""
    from ale_py import AtariEnv

    env = AtariEnv(
        game=game,
        obs_type="ram",
        frameskip=FRAMESKIP,
        repeat_action_probability=sticky,
        difficulty=0,
        full_action_space=False,
    )
    env.reset(seed=int(seed))
    return env


def act_frames(ale, ale_action, frames: int = FRAMESKIP) -> float:
    """One agent step in the emulator: ``ale_action`` repeated for ``frames`` frames (the
    frameskip); returns the summed reward."""
    reward = 0.0
    for _ in range(frames):
        reward += ale.act(ale_action)
    return reward


class AtariWorld(World):
    """One ALE emulator; subclasses set the actions, read ξ (``_observe``) and ``draw``."""

    game: ClassVar[str]
    actions: ClassVar[tuple[tuple[str, int], ...]]
    """The agent's actions: (name, index into the game's ALE minimal action set)."""
    reset_noops: ClassVar[int] = 0
    """NOOP steps taken inside ``reset()`` before ξ_0 is read."""
    _encoder: Encoder
    """Set by each subclass: observation → ξ (:attr:`encoder`)."""

    def __init__(
        self, seed: int, spec: WorldSpec, sticky: float = STICKY, frameskip: int = FRAMESKIP
    ):
        self.spec = spec
        self._env = make_ale(self.game, seed, sticky)
        self._ale = self._env.ale
        minimal = self._ale.getMinimalActionSet()
        meanings = self._env.get_action_meanings()
        for name, i in self.actions:
            # our UP/DOWN names are measured, ALE's RIGHT/LEFT are the joystick's
            if name in meanings and meanings[i] != name:
                raise AssertionError(f"{self.game}: action {i} is {meanings[i]}, not {name}")
        self._ale_actions = [minimal[i] for _, i in self.actions]
        self._frameskip = int(frameskip)
        self._done = False
        self._last = self._ale_actions[0]  # the ALE action last applied (sticky actions)
        self._xi = self._after_reset()

    @abstractmethod
    def _observe(self) -> np.ndarray:
        """ξ (D,) float64 read off the emulator's current RAM / screen."""

    def _act(self, ale_action) -> float:
        self._last = ale_action
        return act_frames(self._ale, ale_action, self._frameskip)

    def _after_reset(self) -> np.ndarray:
        for _ in range(self.reset_noops):
            self._act(self._ale_actions[0])
        self._done = False
        return self._observe()

    def reset(self) -> np.ndarray:
        self._ale.reset_game()  # the ALE's previous (sticky) action is NOOP again
        self._last = self._ale_actions[0]
        self._xi = self._after_reset()
        return self._xi.copy()

    def step(self, action: int) -> tuple[np.ndarray, float, bool]:
        return self.step_many([self], [action])[0]

    @classmethod
    def step_many(
        cls, worlds: Sequence[World], actions: Sequence[int]
    ) -> list[tuple[np.ndarray, float, bool]]:
        """Each emulator steps in turn, then ξ of all that moved is read in one go
        (:meth:`_observe_many`); the same numbers as ``w.step(a)`` world by world."""
        ws = [w for w in worlds if isinstance(w, AtariWorld)]
        if len(ws) != len(worlds):
            return super().step_many(worlds, actions)
        rewards = [w._advance(int(a)) for w, a in zip(ws, actions, strict=True)]
        moved = [w for w, r in zip(ws, rewards, strict=True) if r is not None]
        for w, xi in zip(moved, cls._observe_many(moved), strict=True):
            w._xi = xi
        return [(w._xi.copy(), r or 0.0, w._done) for w, r in zip(ws, rewards, strict=True)]

    def _advance(self, action: int) -> float | None:
        """The emulator's step for agent action ``action``: its reward, None once over."""
        if not 0 <= action < len(self._ale_actions):
            raise ValueError(f"action {action} outside 0..{len(self._ale_actions) - 1}")
        if self._done:
            return None
        reward = self._act(self._ale_actions[action])
        self._done = bool(self._ale.game_over())
        return reward

    @classmethod
    def _observe_many(cls, worlds: Sequence[AtariWorld]) -> list[np.ndarray]:
        """ξ of each world (default: ``_observe`` one by one)."""
        return [w._observe() for w in worlds]

    @property
    def xi(self) -> np.ndarray:
        """ξ now (D,), a copy: what the last reset or step returned."""
        return self._xi.copy()

    @property
    def encoder(self) -> Encoder:
        """What turns the observation into ξ: the identity on Pong's RAM bytes, Pong's random
        projection of the pixels, Boxing's autoencoder code."""
        return self._encoder

    def ram(self) -> np.ndarray:
        """The console's 128 bytes of RAM now, a copy (uint8)."""
        return self._ale.getRAM().copy()

    def frame(self) -> np.ndarray:
        """The real screen, RGB (210, 160, 3) uint8."""
        return self._ale.getScreenRGB()

    def gray(self) -> np.ndarray:
        """The real screen in the ALE's grayscale palette, (210, 160) uint8."""
        return self._ale.getScreenGrayscale()

    def get_state(self) -> bytes:
        """ALE state with its random stream (sticky actions), plus our episode flags."""
        head = json.dumps({"done": self._done, "xi": self._xi.tolist()}).encode()
        ale = self._ale.cloneState(include_rng=True).serialize()
        return _STATE_MAGIC + len(head).to_bytes(4, "little") + head + ale

    def set_state(self, state: bytes) -> None:
        from ale_py import ALEState

        if not state.startswith(_STATE_MAGIC):
            raise ValueError("not an Atari world state")
        k = len(_STATE_MAGIC)
        n = int.from_bytes(state[k : k + 4], "little")
        head = json.loads(state[k + 4 : k + 4 + n])
        self._ale.restoreState(ALEState(state[k + 4 + n :]))
        self._done = bool(head["done"])
        self._xi = np.asarray(head["xi"], dtype=np.float64)

    def clone_state(self) -> tuple[Any, bool, np.ndarray, Any]:
        """The emulator's state with its random stream, our episode flags and the action
        last applied, in memory (about 55 µs for Pong).

        The ALE's state does not hold the previous action that sticky actions repeat (a
        frame repeats it with probability 0.25): :meth:`restore_state` puts it back by
        applying it for :data:`PRIME_FRAMES` frames and restoring the state again. The one
        kept is the action this world last applied; where all 4 frames of that step were
        sticky (p = 0.25^4 ≈ 0.4 %) the ALE still held the one before, and a restored
        branch can differ from the original run in its first sticky frame."""
        ale = self._ale.cloneState(include_rng=True)
        return ale, self._done, self._xi.copy(), self._last

    def restore_state(self, state: tuple[Any, bool, np.ndarray, Any]) -> None:
        ale, self._done, xi, last = state
        self._ale.restoreState(ale)
        if last != self._last:  # make the ALE's previous action the state's own
            for _ in range(PRIME_FRAMES):  # each frame sets it with probability 0.75
                self._ale.act(last)
            self._ale.restoreState(ale)
            self._last = last
        self._xi = xi.copy()

    def close(self) -> None:
        self._env.close()


# --------------------------------------------------------------------------- Pong

PONG_ACTIONS = (("NOOP", 0), ("UP", 2), ("DOWN", 3))
"""Minimal set of Pong: NOOP FIRE RIGHT LEFT RIGHTFIRE LEFTFIRE. Measured: ALE 'RIGHT' (2)
moves our (right, green) paddle up the screen (RAM 51 falls 109 → 39 in 5 steps), 'LEFT'
(3) moves it down (109 → 199)."""

PONG_RAM = (49, 50, 51, 54)

# Pong RAM → screen calibration. Measured on 3,000 frames of a random policy (seed 0, no
# sticky actions) by locating each object's pixels by colour in the RGB screen and
# comparing with the RAM byte on the same step; only unclipped objects (paddle fully
# 16 rows tall, ball 4 rows) were used:
#   ball:     left column = RAM49 - 49 exactly (2,002 frames); top row = RAM54 - 14
#             (1,848 frames, the others -15); hidden when RAM54 == 0.
#   opponent: top row = RAM50 - 15 (all 2,237 frames); columns 16..19.
#   player:   top row = RAM51 - 13 or - 14 (half and half); columns 140..143.
# Paddles are 16 rows × 4 columns, the ball 4 × 2; the field is rows 34..193, white walls
# rows 24..33 and 194..209.
PONG_BALL_DX, PONG_BALL_DY = -49, -14
PONG_OPPONENT_DY, PONG_PLAYER_DY = -15, -13
PONG_PLAYER_COLS, PONG_OPPONENT_COLS = (140, 144), (16, 20)
PONG_PADDLE_H, PONG_BALL_H, PONG_BALL_W = 16, 4, 2
PONG_FIELD = (34, 194)
PONG_WALLS = ((24, 34), (194, 210))
PONG_COLORS = {
    "background": (144, 72, 17),
    "wall": (236, 236, 236),
    "ball": (236, 236, 236),
    "player": (92, 186, 92),
    "opponent": (213, 130, 74),
}


def draw_pong(ball_x: float, opponent_y: float, player_y: float, ball_y: float) -> np.ndarray:
    """A Pong-like RGB (210, 160, 3) frame with the objects where these RAM values put them."""
    img = np.empty((HEIGHT, WIDTH, 3), np.uint8)
    img[:] = PONG_COLORS["background"]
    for r0, r1 in PONG_WALLS:
        img[r0:r1] = PONG_COLORS["wall"]
    lo, hi = PONG_FIELD

    def box(top: float, left: int, h: int, w: int, color: tuple[int, int, int]) -> None:
        t = int(round(top))
        r0, r1 = max(t, lo), min(t + h, hi)
        if r0 < r1:
            img[r0:r1, max(left, 0) : max(left + w, 0)] = color

    c0, c1 = PONG_OPPONENT_COLS
    box(opponent_y + PONG_OPPONENT_DY, c0, PONG_PADDLE_H, c1 - c0, PONG_COLORS["opponent"])
    c0, c1 = PONG_PLAYER_COLS
    box(player_y + PONG_PLAYER_DY, c0, PONG_PADDLE_H, c1 - c0, PONG_COLORS["player"])
    if ball_y >= 1:
        left = int(round(ball_x + PONG_BALL_DX))
        if 0 <= left <= WIDTH - PONG_BALL_W:
            box(ball_y + PONG_BALL_DY, left, PONG_BALL_H, PONG_BALL_W, PONG_COLORS["ball"])
    return img


class PongRam(AtariWorld):
    """Pong from RAM (Fig 2, 3): ξ = the four position bytes, in RAM units 0..255."""

    game = "pong"
    actions = PONG_ACTIONS

    def __init__(self, seed: int, sticky: float = STICKY, frameskip: int = FRAMESKIP):
        self._encoder = IdentityEncoder(len(PONG_RAM))
        D = len(PONG_RAM)
        spec = WorldSpec(
            name="pong-ram",
            action_names=tuple(n for n, _ in self.actions),
            xi_names=("ball_x", "opponent_y", "player_y", "ball_y"),
            xi_offset=np.zeros(D),
            xi_scale=np.full(D, 255.0),
            xi_low=np.zeros(D),
            xi_high=np.full(D, 255.0),
            delta_clip=30.0,
        )
        super().__init__(seed, spec, sticky, frameskip)

    def _observe(self) -> np.ndarray:
        return self._encoder.encode(self._ale.getRAM()[list(PONG_RAM)])

    def draw(self, xi: np.ndarray) -> np.ndarray:
        return draw_pong(*np.asarray(xi, dtype=np.float64)[:4])


PONG_THRESHOLD = 110
"""Gray level above which a Pong pixel is white. In-game the ALE gray palette has the
background at 87, both paddles at 147/148, ball, walls and score at 236 (HMOVE bars 0); the
first frame after a reset uses another palette (background 107, paddles 121/179, walls 74).
110 puts paddles and ball white and the background black in both; ``reset()`` takes one
NOOP step (the serve has not started yet) so ξ_0 is also read in the game palette."""


@functools.lru_cache(maxsize=8)
def _pong_pixel_calibration(dim: int, projection_seed: int, n_steps: int = 400, bank: int = 200):
    """(projection, offset, scale, bank bits, bank ξ) for pong-pixels, shared by realizations.

    ξ scaling: from ``n_steps`` steps of a uniformly random policy (env seed
    ``CALIBRATION_SEED``, fixed): offset = min, scale = max - min of each ξ_k, so ξ_in is in
    [0, 1] over that rollout. The draw bank is an evenly spaced subset of its frames.
    """
    proj = RandomProjection(N_PIXELS, dim, projection_seed)
    env = make_ale("pong", CALIBRATION_SEED)
    ale, minimal = env.ale, env.ale.getMinimalActionSet()
    rng = np.random.default_rng(CALIBRATION_SEED)
    gray = np.empty((HEIGHT, WIDTH), np.uint8)
    bits = np.empty((n_steps, N_PIXELS), bool)
    act_frames(ale, minimal[0])  # PongPixels.reset_noops
    for t in range(n_steps):
        act_frames(ale, minimal[PONG_ACTIONS[rng.integers(len(PONG_ACTIONS))][1]])
        ale.getScreenGrayscale(gray)
        bits[t] = gray.ravel() > PONG_THRESHOLD
    env.close()
    xi = proj.encode(bits)
    offset = xi.min(0)
    scale = np.where(xi.max(0) - offset > 0, xi.max(0) - offset, 1.0)
    pick = np.linspace(0, n_steps - 1, bank).round().astype(int)
    return proj, offset, scale, np.packbits(bits[pick], axis=1), (xi[pick] - offset) / scale


class PongPixels(AtariWorld):
    """Pong from pixels: black/white frame x ∈ {0,1}^33600, ξ = F x (D = ``dim``).

    F is drawn from ``projection_seed`` (not the env seed: all realizations share F).
    ``xi_low``/``xi_high`` are None (dreams use the range observed awake) and
    ``delta_clip`` is None: in pixel space a ball teleport moves ξ about as much as a fast
    paddle, so no threshold separates them.
    """

    game = "pong"
    actions = PONG_ACTIONS
    reset_noops = 1

    def __init__(
        self,
        seed: int,
        dim: int = 4,
        projection_seed: int = 0,
        sticky: float = STICKY,
        frameskip: int = FRAMESKIP,
    ):
        proj, offset, scale, self._bank_bits, self._bank_xi = _pong_pixel_calibration(
            int(dim), int(projection_seed)
        )
        self._encoder: Encoder = proj
        spec = WorldSpec(
            name="pong-pixels",
            action_names=tuple(n for n, _ in self.actions),
            xi_names=tuple(f"proj{k}" for k in range(dim)),
            xi_offset=offset.copy(),
            xi_scale=scale.copy(),
            xi_low=None,
            xi_high=None,
            delta_clip=None,
        )
        self._gray = np.empty((HEIGHT, WIDTH), np.uint8)
        super().__init__(seed, spec, sticky, frameskip)

    def pixels(self) -> np.ndarray:
        """The current black/white frame as a (33600,) bool vector."""
        self._ale.getScreenGrayscale(self._gray)
        return self._gray.ravel() > PONG_THRESHOLD

    def _observe(self) -> np.ndarray:
        return self._encoder.encode(self.pixels())

    def draw(self, xi: np.ndarray) -> np.ndarray:
        """The bank frame (collected at calibration) whose ξ_in is nearest: (210, 160) 0/255."""
        xi_in = (np.asarray(xi, dtype=np.float64) - self.spec.xi_offset) / self.spec.xi_scale
        k = int(np.argmin(((self._bank_xi - xi_in) ** 2).sum(1)))
        bits = np.unpackbits(self._bank_bits[k], count=N_PIXELS).astype(bool)
        return np.where(bits, 255, 0).astype(np.uint8).reshape(HEIGHT, WIDTH)


# --------------------------------------------------------------------------- Boxing

BOXING_ACTIONS = tuple(
    (name, i)
    for i, name in enumerate(
        "NOOP FIRE UP RIGHT LEFT DOWN UPRIGHT UPLEFT DOWNRIGHT DOWNLEFT UPFIRE RIGHTFIRE "
        "LEFTFIRE DOWNFIRE UPRIGHTFIRE UPLEFTFIRE DOWNRIGHTFIRE DOWNLEFTFIRE".split()
    )
)


BOXING_ENCODER_ARCH = "conv"
"""The Boxing world's default encoder architecture (world option ``encoder_arch``): the
convolutional autoencoder, the one that meets the held-out target of
docs/results/boxing-encoder/README.md; ``paper`` is the paper's fully connected one."""


def default_encoder_dir(arch: str = BOXING_ENCODER_ARCH) -> Path:
    """Where the Boxing world looks for its encoder when none is given: ``$BIODREAM_CACHE``
    (default ``~/.cache/biodream``) ``/encoders/boxing-<arch>``."""
    root = Path(os.environ.get("BIODREAM_CACHE", "~/.cache/biodream")).expanduser()
    return root / "encoders" / f"boxing-{arch}"


@functools.lru_cache(maxsize=4)
def _load_cached(path: str, mtimes: tuple[float, float]):
    return load_encoder(path)


@functools.lru_cache(maxsize=4)
def _sha256(path: str, mtime: float) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _boxing_encoder(encoder: str | None, arch: str | None):
    if arch is not None and arch not in ARCHS:
        raise WorldError(f"boxing-pixels: encoder_arch {arch!r} (valid: {', '.join(ARCHS)})")
    if encoder is None:
        d = default_encoder_dir(arch or BOXING_ENCODER_ARCH)
        if not (d / "encoder.json").is_file():
            raise WorldError(
                f"boxing-pixels: no encoder at {d} (train one: biodream encoder train "
                f"--world boxing --out {d}, or give world_options.encoder)"
            )
        encoder = str(d)
    p = Path(encoder).expanduser()
    if not p.exists():
        raise WorldError(f"encoder {encoder}: no such file or directory")
    cfg = (p if p.is_dir() else p.parent) / "encoder.json"
    weights = cfg.parent / WEIGHTS_FILE
    mtimes = tuple(f.stat().st_mtime if f.exists() else 0.0 for f in (cfg, weights))
    model, meta = _load_cached(str(p.resolve()), mtimes)
    if arch is not None and model.arch != arch:
        raise WorldError(f"encoder {encoder}: arch {model.arch!r}, encoder_arch asks {arch!r}")
    source = {
        "encoder": str(cfg.parent.resolve()),
        "encoder_arch": model.arch,
        "encoder_sha256": _sha256(str(weights.resolve()), weights.stat().st_mtime),
    }
    return model, meta, source


class BoxingPixels(AtariWorld):
    """Boxing from pixels (Fig 4): ξ = autoencoder code of the gray frame / 255.

    ``encoder``: a directory saved by ``biodream encoder train``
    (:mod:`~biodream.worlds.encoder_training`); when None, :func:`default_encoder_dir` of
    ``encoder_arch``. ``encoder_arch`` (``paper``: the fully connected 33600-128-64-36-…,
    ``conv``: convolutional, same 36-d code) names the architecture the world uses and is
    checked against the encoder's own (``self.encoder_arch`` after loading). ξ scaling from
    the code statistics stored with the encoder: offset = min, scale = max - min of each
    code unit over its training frames (1 for a unit that never varies), so ξ_in is in
    [0, 1] on those frames. ``xi_low``/``xi_high`` None (the range observed awake),
    ``delta_clip`` None.
    """

    game = "boxing"
    actions = BOXING_ACTIONS
    _encoder: AutoencoderEncoder

    def __init__(
        self,
        seed: int,
        encoder: str | None = None,
        encoder_arch: str | None = None,
        sticky: float = STICKY,
        frameskip: int = FRAMESKIP,
    ):
        model, meta, self._source = _boxing_encoder(encoder, encoder_arch)
        self.encoder_arch = model.arch
        if model.n_in != N_PIXELS:
            raise WorldError(f"encoder {encoder}: input size {model.n_in}, Boxing needs {N_PIXELS}")
        if "code_min" not in meta or len(meta["code_min"]) != model.code:
            raise WorldError(f"encoder {encoder}: no code statistics in encoder.json")
        self._encoder = AutoencoderEncoder(model)
        lo, hi = np.asarray(meta["code_min"], float), np.asarray(meta["code_max"], float)
        spec = WorldSpec(
            name="boxing-pixels",
            action_names=tuple(n for n, _ in self.actions),
            xi_names=tuple(f"code{k}" for k in range(model.code)),
            xi_offset=lo,
            xi_scale=np.where(hi - lo > 1e-6, hi - lo, 1.0),
            xi_low=None,
            xi_high=None,
            delta_clip=None,
        )
        self._gray = np.empty((HEIGHT, WIDTH), np.uint8)
        super().__init__(seed, spec, sticky, frameskip)

    def _observe(self) -> np.ndarray:
        return self._encoder.encode(self._screen())

    def _screen(self) -> np.ndarray:
        """The gray frame / 255, (N_PIXELS,) float64: the encoder's input."""
        self._ale.getScreenGrayscale(self._gray)
        return self._gray.ravel() / 255.0

    @classmethod
    def _observe_many(cls, worlds: Sequence[AtariWorld]) -> list[np.ndarray]:
        """One encoder call for the frames of the worlds that share an encoder (a frame's
        code is the same alone as among others: ``AutoencoderEncoder.encode``)."""
        boxes = [w for w in worlds if isinstance(w, BoxingPixels)]
        if len(worlds) < 2 or len(boxes) != len(worlds):
            return super()._observe_many(worlds)
        if any(w._encoder.model is not boxes[0]._encoder.model for w in boxes):
            return super()._observe_many(worlds)
        return list(boxes[0]._encoder.encode(np.stack([w._screen() for w in boxes])))

    def sources(self) -> dict[str, Any]:
        """The encoder's folder, architecture and the SHA-256 of its weights file."""
        return dict(self._source)

    def draw(self, xi: np.ndarray) -> np.ndarray:
        """decoder(ξ) as a gray (210, 160) uint8 frame."""
        x = self._encoder.decode(np.asarray(xi, dtype=np.float64))
        return (np.clip(x, 0, 1) * 255).round().astype(np.uint8).reshape(HEIGHT, WIDTH)

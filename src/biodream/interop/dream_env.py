"""The trained world model of a run as a ``gymnasium.Env``: an agent from any library can
learn inside biodream's dream.

One realization b of a run directory, its world model M frozen (it never learns here):

* ``reset(seed=)``: ξ_0 ~ U[ξ_min, ξ_max] per variable, the range observed awake (saved in
  ``weights.safetensors``), or a given start state (``options={"xi0": ...}`` or
  ``start_state=``); M is reset (v = V_0, s = ŝ = s̄ = e = 0) and warmed up for
  ``warmup`` (default T_warmup) steps on (NOOP, ξ_in_0), ξ kept at ξ_0 (SPEC §6, dreaming);
* ``step(a)``: Δξ̂, r̂ = M.predict(a, ξ_in) (SPEC §3: Δξ̂ = R^ξ s̄, r̂ = R^r s̄), then
  ξ ← clip(ξ + Δξ̂, low, high); reward r̂; truncated after ``max_steps`` (default T_dream);
  never terminated (the model has no end of game).

Observations are ξ in the world's units (float32, e.g. RAM bytes for Pong from RAM); the
networks read ξ_in = (ξ - xi_offset) / xi_scale (or its population code), available as
:meth:`DreamEnv.xi_in` (a float32 array) with its bounds :attr:`DreamEnv.xi_in_space`.
The bounds are the world's valid range (``xi_low``/``xi_high``) where it has one, else the
observed range, as dreams clip.

``render_mode="rgb_array"``: :meth:`DreamEnv.render` draws the dreamed ξ as ``biodream
dream`` does (the world's ``draw``: paddles and ball for Pong from RAM, the nearest real
frame for Pong from pixels, the decoder's image for Boxing), as (H, W, 3) uint8.

Registered with Gymnasium as ``biodream/Dream-v0`` when biodream is imported::

    import gymnasium as gym
    import biodream  # registers biodream/Dream-v0
    env = gym.make("biodream/Dream-v0", run_dir="runs/main", render_mode="rgb_array")
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from biodream.core.inputs import InputCode, n_inputs
from biodream.interop import InteropError, need

if TYPE_CHECKING:
    import gymnasium as gym
else:
    gym = need("gymnasium", None)


def load_world_model(run_dir: Path | str, realization: int = 0, device: str = "cpu"):
    """(cfg, spec, WorldModel with the trained weights of one realization, ξ_min, ξ_max)."""
    from biodream.core.networks import STATE_TENSORS, WorldModel
    from biodream.core.phases import INIT, Streams
    from biodream.run.trained_networks import trained_realization

    cfg, b, t, spec = trained_realization(run_dir, realization)
    path = Path(run_dir) / "weights.safetensors"
    mcfg = cfg.model.model_copy(update={"kernel": "torch"})  # no torch.compile: never learns
    dtype = getattr(torch, cfg.dtype)
    rngs = Streams(cfg.seed, [realization]).rngs(INIT, 1)
    n_in = n_inputs(spec.dim, cfg.inputs.code, cfg.inputs.units)
    model = WorldModel(
        mcfg, cfg.adam, spec.dim, spec.n_actions, rngs, torch.device(device), dtype, n_in=n_in
    )
    for n in STATE_TENSORS["model"]:
        getattr(model, n).copy_(t[f"model.{n}"][b : b + 1])
    xi_min = t["xi_min"][b].double().numpy()
    xi_max = t["xi_max"][b].double().numpy()
    if not (np.isfinite(xi_min).all() and np.isfinite(xi_max).all()):
        raise InteropError(f"{path}: no observed range of ξ saved (xi_min/xi_max)")
    return cfg, spec, model, xi_min, xi_max


class DreamEnv(gym.Env):
    """Realization ``realization`` of the run in ``run_dir`` as a Gymnasium environment."""

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 8}

    def __init__(
        self,
        run_dir: Path | str,
        realization: int = 0,
        max_steps: int | None = None,
        warmup: int | None = None,
        start_state=None,
        device: str = "cpu",
        render_mode: str | None = None,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise InteropError(f"render_mode {render_mode!r} (valid: None, 'rgb_array')")
        self.render_mode = render_mode
        self._world = None
        cfg, spec, model, xi_min, xi_max = load_world_model(run_dir, realization, device)
        self.cfg, self.world_spec, self.model = cfg, spec, model
        self.xi_min, self.xi_max = xi_min, xi_max
        self.max_steps = cfg.phases.T_dream if max_steps is None else int(max_steps)
        self.warmup = cfg.phases.T_warmup if warmup is None else int(warmup)
        if self.max_steps < 1 or self.warmup < 0:
            raise InteropError("max_steps must be >= 1 and warmup >= 0")
        if spec.xi_low is not None:
            low, high = np.asarray(spec.xi_low, float), np.asarray(spec.xi_high, float)
        else:
            low, high = xi_min, xi_max
        self.low, self.high = low.astype(np.float32), high.astype(np.float32)
        self.observation_space = gym.spaces.Box(self.low, self.high, dtype=np.float32)
        self.action_space = gym.spaces.Discrete(spec.n_actions)
        self.start_state = None if start_state is None else self._check_xi(start_state)
        self._dtype = model.dtype
        c = cfg.inputs
        self.input_code = InputCode.of_world(spec, c, model.dtype, model.device)
        if c.code == "population":
            k = n_inputs(spec.dim, c.code, c.units)
            lo_in, hi_in = np.zeros(k), np.ones(k)
        else:
            ends = np.stack([self.xi_in(self.low), self.xi_in(self.high)])
            lo_in, hi_in = ends.min(0), ends.max(0)
        self.xi_in_space = gym.spaces.Box(
            lo_in.astype(np.float32), hi_in.astype(np.float32), dtype=np.float32
        )
        """The bounds of :meth:`xi_in` over the observation space (a Box)."""
        self.xi = np.zeros(spec.dim, np.float32)
        self.t = 0
        if render_mode == "rgb_array":
            from biodream.worlds import make_world

            self._world = make_world(cfg.world, cfg.seed, **cfg.world_options)

    def _check_xi(self, xi) -> np.ndarray:
        xi = np.asarray(xi, np.float64).reshape(-1)
        if xi.shape != (self.world_spec.dim,) or not np.isfinite(xi).all():
            raise InteropError(f"a start state needs {self.world_spec.dim} finite values")
        return xi

    def _model_input(self, xi: np.ndarray) -> torch.Tensor:
        """What the model reads of ξ, as the run's networks read it (:mod:`biodream.core.inputs`),
        in the model's dtype: (1, n_in)."""
        x = torch.as_tensor(np.asarray(xi, np.float64)[None], dtype=self._dtype)
        return self.input_code(x.to(self.model.device))

    def xi_in(self, xi: np.ndarray) -> np.ndarray:
        """What the run's networks read of a state ξ, as float32 (n_in,): ξ_in or its code."""
        return self._model_input(xi)[0].cpu().numpy().astype(np.float32)

    def render(self):
        """The dreamed state ξ drawn as a frame, (H, W, 3) uint8 (``render_mode="rgb_array"``);
        None without a render mode."""
        if self._world is None:
            return None
        f = np.asarray(self._world.draw(self.xi))
        f = np.repeat(f[..., None], 3, -1) if f.ndim == 2 else f[..., :3]
        return np.ascontiguousarray(f, dtype=np.uint8)

    def close(self):
        if self._world is not None:
            self._world.close()
            self._world = None
        super().close()

    def _predict(self, action: int) -> tuple[np.ndarray, float]:
        a = torch.tensor([action], device=self.model.device)
        x = self._model_input(self.xi)
        u = None
        if self.model.c.stochastic:
            u = torch.as_tensor(self.np_random.random((1, self.model.N)), dtype=self._dtype)
        with torch.no_grad():
            dxi, r = self.model.predict(a, x, u)
        return dxi[0].double().cpu().numpy(), float(r[0])

    def _obs(self, xi: np.ndarray) -> np.ndarray:
        return np.clip(np.asarray(xi, np.float32), self.low, self.high)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        xi0 = (options or {}).get("xi0", self.start_state)
        if xi0 is None:
            xi0 = self.xi_min + self.np_random.random(self.world_spec.dim) * (
                self.xi_max - self.xi_min
            )
        self.xi = self._obs(self._check_xi(xi0))
        self.model.reset()
        for _ in range(self.warmup):
            self._predict(0)  # NOOP warm-up on ξ_0, ξ unchanged, nothing learns
        self.t = 0
        return self.xi.copy(), {}

    def step(self, action):
        if not self.action_space.contains(action):
            raise InteropError(f"action {action!r} not in {self.action_space}")
        dxi, r_hat = self._predict(int(action))
        self.xi = self._obs(self.xi.astype(np.float64) + dxi)
        self.t += 1
        truncated = self.t >= self.max_steps
        return self.xi.copy(), r_hat, False, truncated, {"dxi_hat": dxi.astype(np.float32)}

"""``gym:<EnvId>``: any Gymnasium env with a Discrete action space and a Box observation.

The flattened observation x goes through one of the shared encoders (identity, a random
projection, or a saved autoencoder) to give ξ. The agent's actions are the env's Discrete
actions in order; **action 0 is treated as the NOOP** (the start-up frames and dream
warm-ups apply it), whatever it means in the env (CartPole: push left).
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import os
import pickle
import sys
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

from biodream.worlds.base import (
    CALIBRATION_SEED,
    UntrustedState,
    World,
    WorldError,
    WorldSpec,
)
from biodream.worlds.encoders import (
    AutoencoderEncoder,
    Encoder,
    IdentityEncoder,
    RandomProjection,
    load_encoder,
)

CALIBRATION_STEPS = 1000
FINITE = 1e6
"""Box bounds with |bound| at or above this count as infinite (many envs put float32 max)."""

STATE_JSON, STATE_PICKLE = b"BDGYMJ1\n", b"BDGYMP1\n"
"""Tags of a saved env state: plain data (JSON), or a pickle (loaded only if trusted)."""
STATIC = frozenset(
    {"env", "_saved_kwargs", "_action_space", "_observation_space", "_metadata"}
    | {"_cached_spec", "action_space", "observation_space", "spec", "metadata"}
    | {"render_mode", "screen", "clock", "window", "viewer"}
)
"""Attributes of an env (or wrapper) that are set when it is made, or render caches."""
BIT_GENERATORS = ("PCG64", "PCG64DXSM", "MT19937", "Philox", "SFC64")


def _encode(v):
    """Plain data to JSON-able form; anything else raises TypeError (no pickle)."""
    if v is None or isinstance(v, bool | int | float | str):
        return v
    if isinstance(v, np.ndarray) and v.dtype.kind in "biuf":
        return {"__nd__": v.dtype.str, "shape": list(v.shape), "data": v.ravel().tolist()}
    if isinstance(v, np.generic) and v.dtype.kind in "biuf":
        return {"__np__": v.dtype.str, "v": v.item()}
    if isinstance(v, np.random.Generator):
        return {"__rng__": v.bit_generator.state}
    if isinstance(v, list | tuple):
        return {"__seq__": type(v).__name__, "items": [_encode(x) for x in v]}
    if isinstance(v, dict) and all(isinstance(k, str) for k in v):
        return {"__dict__": {k: _encode(x) for k, x in v.items()}}
    raise TypeError(f"{type(v).__name__} is not plain data")


def _decode(v):
    if not isinstance(v, dict):
        return v
    if "__nd__" in v:
        return np.array(v["data"], dtype=np.dtype(v["__nd__"])).reshape(v["shape"])
    if "__np__" in v:
        return np.dtype(v["__np__"]).type(v["v"])
    if "__rng__" in v:
        name = v["__rng__"]["bit_generator"]
        if name not in BIT_GENERATORS:
            raise ValueError(f"unknown bit generator {name!r}")
        rng = np.random.Generator(getattr(np.random, name)())
        rng.bit_generator.state = v["__rng__"]
        return rng
    if "__seq__" in v:
        items = [_decode(x) for x in v["items"]]
        return tuple(items) if v["__seq__"] == "tuple" else items
    return {k: _decode(x) for k, x in v["__dict__"].items()}


def _same_kind(name: str, key: str, old, new) -> None:
    """A saved attribute must be of the kind the fresh env holds: an array of the same
    shape and dtype, a number for a number, the same type otherwise (None: anything)."""
    if old is None or new is None:
        return
    if isinstance(old, np.ndarray):
        ok = isinstance(new, np.ndarray) and new.shape == old.shape and new.dtype == old.dtype
    elif isinstance(old, bool | np.bool_):
        ok = isinstance(new, bool | np.bool_)
    elif isinstance(old, int | float | np.number):
        ok = isinstance(new, int | float | np.number) and not isinstance(new, bool)
    elif isinstance(old, list | tuple):
        ok = isinstance(new, list | tuple) and len(new) == len(old)
    else:
        ok = type(new) is type(old)
    if not ok:
        raise ValueError(f"{name}: saved attribute {key!r} is not of the env's kind or shape")


def _layers(env) -> list:
    """The env's wrappers, outermost first, then the env itself."""
    out = [env]
    while hasattr(out[-1], "env") and out[-1] is not getattr(out[-1], "unwrapped", None):
        out.append(out[-1].env)
    return out


_USER_NAMED: list[str] = []
"""The modules of the ``gym:<module>:<EnvId>`` worlds that the user named in this process
(:func:`user_named`): these are imported as Python imports the user's own code."""


def _module_of(world: str | None) -> str | None:
    """``my_env`` of ``gym:my_env:MyEnv-v0`` (None for any other world)."""
    if not world or not world.startswith("gym:") or ":" not in world[4:]:
        return None
    return world[4:].partition(":")[0] or None


@contextmanager
def user_named(world: str | None) -> Iterator[None]:
    """While this runs, the module of ``world`` (``gym:my_env:MyEnv-v0``: ``my_env``) is
    the user's own: it is imported as Gymnasium's ``my_env:MyEnv-v0`` form imports it from
    the user's own command, from ``sys.path`` as the user's environment set it
    (``PYTHONPATH``) with the current folder first, as ``python -m`` puts it (the
    ``biodream`` script's own ``sys.path`` does not hold it).

    Why only then: a world's name also comes from run directories (``config.json`` of a
    run that ``--resume``, ``dream``, ``diagnose``, ``export`` read), and a run directory
    must never choose code to run by itself: a ``my_env.py`` planted beside a run folder
    that one ``cd``s into would otherwise run. So a module is searched in the current folder
    only where the user named the world themselves: ``biodream train --world
    gym:my_env:MyEnv-v0`` (a new run; on ``--resume`` only when ``--world`` names it again,
    the saved world checked to be that one), or :func:`biodream.api.train` of a new config
    (the caller's program made it). Everywhere else (None here) a module is imported only
    from ``sys.path`` without the current folder, ``''`` or its path, whatever
    ``PYTHONPATH`` says (an installed package, or a folder put on ``PYTHONPATH`` that is not
    the current one), or is one the caller's process has already imported."""
    module = _module_of(world)
    if module is None:
        yield
        return
    _USER_NAMED.append(module)
    try:
        yield
    finally:
        _USER_NAMED.remove(module)


@contextmanager
def _search_path(user: bool) -> Iterator[None]:
    """``sys.path`` while a gym id is made: ``user`` (a module the user named, see
    :func:`user_named`): the current folder first, then ``sys.path`` as it is; else
    ``sys.path`` without the current folder ('' or its path), so that a world id that a run
    directory's config.json names imports only modules found outside it."""
    here = os.path.realpath(os.getcwd())
    saved = list(sys.path)
    if user:
        sys.path[:] = [here, *saved]
    else:
        sys.path[:] = [p for p in saved if p and os.path.realpath(p) != here]
    try:
        yield
    finally:
        sys.path[:] = saved


def _import_env_module(env_id: str, user: bool) -> None:
    """Import the ``module`` of a ``module:EnvName`` id from the path :func:`_search_path`
    gives: with the current folder where the user named it, else refused unless it is
    found without the current folder (an installed module, or one on ``PYTHONPATH``)."""
    module, _, name = env_id.partition(":")
    if not module or not name or ":" in name:
        raise WorldError(f"gym:{env_id}: expected gym:<EnvId> or gym:<module>:<EnvId>")
    if not all(part.isidentifier() for part in module.split(".")):
        raise WorldError(f"gym:{env_id}: {module!r} is not a module name")
    if module in sys.modules:
        return
    try:
        spec = importlib.util.find_spec(module.split(".")[0])
    except (ImportError, ValueError):
        spec = None
    if spec is None and user:
        raise WorldError(
            f"gym:{env_id}: no module {module!r} in the current folder nor on sys.path (PYTHONPATH)"
        )
    if spec is None:
        raise WorldError(
            f"gym:{env_id}: no installed module {module!r} (a world that a run directory "
            "names is not imported from the current folder: install it, put its folder on "
            "PYTHONPATH, or name it again with --world)"
        )
    try:
        importlib.import_module(module)
    except Exception as err:  # noqa: BLE001 - any failing import: one line
        line = (str(err).splitlines() or [type(err).__name__])[0]
        raise WorldError(f"gym:{env_id}: cannot import {module!r} ({line})") from None


def _renders_rgb(env_id: str) -> bool:
    """Whether to ask the env for rgb_array frames: unless its class's metadata lists
    render modes without "rgb_array" (as Gymnasium's own ``metadata`` default, ``[]``, of
    an env that does not render)."""
    import gymnasium as gym

    try:
        entry = gym.spec(env_id.rpartition(":")[2]).entry_point  # the module is imported
        if entry is None:
            return True
        creator = entry if callable(entry) else gym.envs.registration.load_env_creator(entry)
        modes = getattr(creator, "metadata", {}).get("render_modes")
    except Exception:  # noqa: BLE001 - gym.make says what is wrong, in one line
        return True
    return not isinstance(modes, list | tuple) or "rgb_array" in modes


def _make_env(env_id: str):
    """The env, rendering rgb_array frames where its constructor takes ``render_mode``
    (an env without that argument is made without it; :meth:`GymWorld.frame` then draws
    ξ)."""
    import gymnasium as gym

    user = ":" in env_id and env_id.partition(":")[0] in _USER_NAMED
    with _search_path(user):
        if ":" in env_id:
            _import_env_module(env_id, user)
        try:
            if _renders_rgb(env_id):
                try:
                    return gym.make(env_id, render_mode="rgb_array")
                except TypeError as err:  # a constructor without render_mode
                    if "render_mode" not in str(err):
                        raise
            return gym.make(env_id)
        except (gym.error.Error, ImportError, ValueError, TypeError, AttributeError) as err:
            line = (str(err).splitlines() or [type(err).__name__])[0]
            raise WorldError(f"gym:{env_id}: cannot make this Gymnasium env ({line})") from None


def _make_encoder(env_id: str, encoder: str, n_in: int, dim: int, seed: int) -> Encoder:
    if encoder == "identity":
        return IdentityEncoder(n_in)
    if encoder == "projection":
        return RandomProjection(n_in, dim, seed)
    model, _ = load_encoder(encoder)
    if model.n_in != n_in:
        raise WorldError(f"encoder {encoder}: input size {model.n_in}, gym:{env_id} has {n_in}")
    return AutoencoderEncoder(model)


class GymWorld(World):
    """A Gymnasium env seeded once (``reset(seed=seed)`` at construction).

    ξ scaling, per component: identity encoder and finite Box bounds → offset = low,
    scale = high - low; otherwise min and max over ``CALIBRATION_STEPS`` steps of a
    uniformly random policy in a separate env seeded ``CALIBRATION_SEED`` (same for every
    realization). ``xi_low``/``xi_high`` are the Box bounds when all are finite and the
    encoder is the identity, else None. ``delta_clip`` None. An episode ends on termination
    or truncation; steps after the end return the last ξ, reward 0, done True.
    """

    def __init__(
        self,
        env_id: str,
        seed: int,
        encoder: str = "identity",
        dim: int = 4,
        projection_seed: int = 0,
    ):
        import gymnasium as gym

        env = _make_env(env_id)
        if not isinstance(env.action_space, gym.spaces.Discrete):
            env.close()
            raise WorldError(f"gym:{env_id}: action space {env.action_space} is not Discrete")
        if not isinstance(env.observation_space, gym.spaces.Box):
            env.close()
            raise WorldError(
                f"gym:{env_id}: observation space {env.observation_space} is not a Box"
            )
        self._env = env
        self._n = int(env.action_space.n)
        self._start = int(env.action_space.start)
        n_in = int(np.prod(env.observation_space.shape))
        self._encoder = _make_encoder(env_id, encoder, n_in, dim, projection_seed)
        offset, scale, low, high = self._scaling(env_id, encoder == "identity")
        try:
            names = tuple(env.unwrapped.get_action_meanings())
        except AttributeError:
            names = tuple(f"action{k}" for k in range(self._n))
        D = self._encoder.dim
        self.spec = WorldSpec(
            name=f"gym:{env_id}",
            action_names=names,
            xi_names=tuple(f"{'x' if encoder == 'identity' else 'z'}{k}" for k in range(D)),
            xi_offset=offset,
            xi_scale=scale,
            xi_low=low,
            xi_high=high,
            delta_clip=None,
        )
        obs, _ = env.reset(seed=int(seed))
        self._xi = self._encode(obs)
        self._done = False
        self._fresh = True

    def _encode(self, obs: np.ndarray) -> np.ndarray:
        return self._encoder.encode(np.asarray(obs, dtype=np.float64).ravel())

    def _scaling(self, env_id: str, identity: bool):
        box = self._env.observation_space
        lo, hi = box.low.astype(np.float64).ravel(), box.high.astype(np.float64).ravel()
        finite = identity & (np.abs(lo) < FINITE) & (np.abs(hi) < FINITE) & (hi > lo)
        if identity and finite.all():
            return lo, hi - lo, lo.copy(), hi.copy()
        env = _make_env(env_id)
        rng = np.random.default_rng(CALIBRATION_SEED)
        obs, _ = env.reset(seed=CALIBRATION_SEED)
        xs = [self._encode(obs)]
        for _ in range(CALIBRATION_STEPS):
            obs, _, term, trunc, _ = env.step(self._start + int(rng.integers(self._n)))
            xs.append(self._encode(obs))
            if term or trunc:
                obs, _ = env.reset()
                xs.append(self._encode(obs))
        env.close()
        X = np.array(xs)
        rmin, rmax = X.min(0), X.max(0)
        rscale = np.where(rmax - rmin > 0, rmax - rmin, 1.0)
        offset = np.where(finite, lo, rmin) if identity else rmin
        scale = np.where(finite, hi - lo, rscale) if identity else rscale
        return offset, scale, None, None

    def reset(self) -> np.ndarray:
        if not self._fresh:
            obs, _ = self._env.reset()
            self._xi = self._encode(obs)
        self._fresh = False
        self._done = False
        return self._xi.copy()

    def step(self, action: int) -> tuple[np.ndarray, float, bool]:
        if not 0 <= action < self._n:
            raise ValueError(f"action {action} outside 0..{self._n - 1}")
        self._fresh = False
        if self._done:
            return self._xi.copy(), 0.0, True
        obs, reward, term, trunc, _ = self._env.step(self._start + int(action))
        self._xi = self._encode(obs)
        self._done = bool(term or trunc)
        return self._xi.copy(), float(reward), self._done

    def frame(self) -> np.ndarray:
        """The env's rgb_array render; the default ξ bar chart where it cannot render."""
        try:
            img = self._env.render()
        except Exception:  # noqa: BLE001 - missing render dependencies (pygame) and the like
            img = None
        if isinstance(img, np.ndarray) and img.dtype == np.uint8 and img.ndim in (2, 3):
            return img
        return self.draw(self._xi)

    def draw_bounds(self, D: int) -> tuple[np.ndarray, np.ndarray]:
        """Bars over the calibrated range of ξ (offset .. offset + scale)."""
        return self.spec.xi_offset, self.spec.xi_offset + self.spec.xi_scale

    trust_pickle = False
    """Save (and load) the env pickled where plain data cannot hold it: trusted runs only."""

    def get_state(self) -> bytes:
        """The env's state as plain data (JSON: attributes of every wrapper and of the env,
        random streams included); an env that holds more is pickled only if
        ``trust_pickle``, else it cannot be checkpointed (resumes from its seed)."""
        try:
            layers = [
                {k: _encode(v) for k, v in vars(layer).items() if k not in STATIC}
                for layer in _layers(self._env)
            ]
            own = {"xi": _encode(self._xi), "done": self._done, "fresh": self._fresh}
            return STATE_JSON + json.dumps({"layers": layers, **own}).encode()
        except TypeError as err:
            if not self.trust_pickle:
                raise NotImplementedError(
                    f"{self.spec.name} holds state that only pickle could save ({err})"
                ) from None
        try:
            return STATE_PICKLE + pickle.dumps((self._env, self._xi, self._done, self._fresh))
        except Exception as err:  # noqa: BLE001
            raise NotImplementedError(f"{self.spec.name} cannot be checkpointed ({err})") from None

    def set_state(self, state: bytes) -> None:
        """Restore :meth:`get_state`; a pickled state raises :class:`UntrustedState` unless
        ``trust_pickle`` (a checkpoint must never run code)."""
        if state.startswith(STATE_JSON):
            d = json.loads(state[len(STATE_JSON) :])
            layers = _layers(self._env)
            if len(d["layers"]) != len(layers):
                raise ValueError(f"{self.spec.name}: saved state has other wrappers")
            for layer, attrs in zip(layers, d["layers"], strict=True):
                new = {}
                for k, v in attrs.items():
                    if k in STATIC or k.startswith("__") or not isinstance(k, str):
                        raise ValueError(f"{self.spec.name}: attribute {k!r} is not state")
                    if k not in vars(layer) and hasattr(type(layer), k):
                        # would shadow a method or property (step, reset, ...)
                        raise ValueError(f"{self.spec.name}: attribute {k!r} is not state")
                    new[k] = _decode(v)
                    if k in vars(layer):
                        _same_kind(self.spec.name, k, vars(layer)[k], new[k])
                vars(layer).update(new)  # data only, no property setter runs
            xi = np.asarray(_decode(d["xi"]), dtype=np.float64)
            if xi.shape != self._xi.shape or not np.isfinite(xi).all():
                raise ValueError(
                    f"{self.spec.name}: saved xi of shape {xi.shape}, expected {self._xi.shape}"
                )
            self._xi = xi
            self._done, self._fresh = bool(d["done"]), bool(d["fresh"])
            return
        if not self.trust_pickle:
            raise UntrustedState(
                f"{self.spec.name}: the saved env state is a pickle (it could run code); "
                "not loaded without --trust-pickle"
            )
        if state.startswith(STATE_PICKLE):
            state = state[len(STATE_PICKLE) :]
        self._env, self._xi, self._done, self._fresh = pickle.loads(state)  # noqa: S301

    def close(self) -> None:
        self._env.close()

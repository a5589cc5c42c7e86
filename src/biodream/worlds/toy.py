"""Small synthetic worlds with a known answer, for tests and for checking a new idea fast.

``toy-bandit``: ξ = (x, 1 - x) with x a slow drift; reward +1 whenever the agent picks
action 1 (``rewarded`` option), else 0. The optimal policy is "always action 1".

``toy-track``: a 1-D point moved by the agent (0: stay, 1: up, 2: down) in [0, 100]; reward
+1 while it sits within 10 of a target that jumps every episode. ξ = (position, target).
"""

from __future__ import annotations

import numpy as np

from biodream.worlds.base import World, WorldError, WorldSpec


class ToyBandit(World):
    def __init__(self, seed: int, rewarded: int = 1, n_actions: int = 3):
        if not 0 <= rewarded < n_actions:
            raise WorldError(f"toy-bandit: rewarded must be in 0..{n_actions - 1}")
        self.rewarded = rewarded
        self.rng = np.random.default_rng(seed)
        self.spec = WorldSpec(
            name="toy-bandit",
            action_names=tuple(f"a{k}" for k in range(n_actions)),
            xi_names=("x", "1-x"),
            xi_offset=np.zeros(2),
            xi_scale=np.ones(2),
            xi_low=np.zeros(2),
            xi_high=np.ones(2),
            delta_clip=None,
        )
        self.x = 0.5

    def reset(self) -> np.ndarray:
        self.x = float(self.rng.uniform(0.2, 0.8))
        return np.array([self.x, 1 - self.x])

    def step(self, action: int):
        self.x = float(np.clip(self.x + 0.01 * (action - 1), 0, 1))
        r = 1.0 if action == self.rewarded else 0.0
        return np.array([self.x, 1 - self.x]), r, False

    def frame(self) -> np.ndarray:
        return self.draw(np.array([self.x, 1 - self.x]))

    def get_state(self) -> bytes:
        import json

        return json.dumps({"x": self.x, "rng": self.rng.bit_generator.state}).encode()

    def set_state(self, state: bytes) -> None:
        import json

        d = json.loads(state.decode())
        self.x = d["x"]
        self.rng.bit_generator.state = d["rng"]


class ToyTrack(World):
    def __init__(self, seed: int):
        self.rng = np.random.default_rng(seed)
        self.spec = WorldSpec(
            name="toy-track",
            action_names=("stay", "up", "down"),
            xi_names=("position", "target"),
            xi_offset=np.zeros(2),
            xi_scale=np.full(2, 100.0),
            xi_low=np.zeros(2),
            xi_high=np.full(2, 100.0),
            delta_clip=30.0,
        )
        self.pos, self.target = 50.0, 50.0

    def _xi(self):
        return np.array([self.pos, self.target])

    def reset(self) -> np.ndarray:
        self.pos = 50.0
        self.target = float(self.rng.choice([20.0, 80.0]))
        return self._xi()

    def step(self, action: int):
        self.pos = float(np.clip(self.pos + {0: 0, 1: 3, 2: -3}[int(action)], 0, 100))
        r = 1.0 if abs(self.pos - self.target) < 10 else 0.0
        return self._xi(), r, False

    def frame(self) -> np.ndarray:
        return self.draw(self._xi())

    def get_state(self) -> bytes:
        import json

        return json.dumps(
            {"pos": self.pos, "target": self.target, "rng": self.rng.bit_generator.state}
        ).encode()

    def set_state(self, state: bytes) -> None:
        import json

        d = json.loads(state.decode())
        self.pos, self.target = d["pos"], d["target"]
        self.rng.bit_generator.state = d["rng"]

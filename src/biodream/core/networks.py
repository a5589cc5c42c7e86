"""The agent A and the world model M: thin batched modules over :mod:`neurons` and
:mod:`plasticity` (SPEC §2-5), learning by the Adam ascent of :mod:`optimizers`.

Every tensor carries the realization axis first: weights (B, N, N), states (B, N). Each
realization has its own weights *and its own Adam state*, so a realization can sit out an
update (an ended episode, a frozen model) without touching the others.
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import Enum
from typing import NamedTuple

import numpy as np
import torch

from biodream.core.config import AdamConfig, AgentConfig, ModelConfig, NeuronConfig
from biodream.core.neurons import (
    LIFParameters,
    LIFState,
    bmm,
    lif_init,
    lif_step,
    lif_window,
    pseudo_derivative,
    readout,
    recurrent_input,
)
from biodream.core.optimizers import (
    BatchedAdam,
    DenseModelAdam,
    ModelAdam,
    ReadoutAdam,
    compiled_model_adam,
    compiled_readout_adam,
)
from biodream.core.plasticity import (
    PolicyEvidence,
    model_errors,
    model_factors,
    model_targets,
    policy_factors,
    reward_trace,
)

# ----------------------------------------------------------------------------- helpers


def init_normal(
    rngs: Sequence[np.random.Generator], shape: tuple[int, ...], std: float, zero_diag=False
) -> np.ndarray:
    """(B, *shape) Gaussian draws, one realization per generator (independent of B)."""
    out = np.stack([g.normal(0.0, std, size=shape) for g in rngs])
    if zero_diag:
        idx = np.arange(shape[-1])
        out[:, idx, idx] = 0.0
    return out


def sparse_positive(
    rngs: Sequence[np.random.Generator], N: int, n_in: int, first: int, c: NeuronConfig
) -> np.ndarray:
    """(B, N, n_in) fixed positive sparse input weights (``in_conn=sparse_pos``, the DYNAP-SE
    follow-up's): per neuron, ``in_contacts`` contacts split into parts m ~ U{1..min(in_max_mult,
    left)}, each part on a distinct source drawn uniformly among inputs ``first..n_in-1``;
    W_in[i, j] = in_w · m_j (0 elsewhere)."""
    out = np.zeros((len(rngs), N, n_in))
    n_src = n_in - first
    for b, g in enumerate(rngs):
        for i in range(N):
            parts, left = [], c.in_contacts
            while left > 0:
                m = int(g.integers(1, min(c.in_max_mult, left) + 1))
                parts.append(m)
                left -= m
            if len(parts) > n_src:
                raise ValueError(
                    f"in_conn=sparse_pos: {len(parts)} sources for one neuron, only {n_src} inputs"
                )
            src = first + g.choice(n_src, size=len(parts), replace=False)
            out[b, i, src] = c.in_w * np.asarray(parts, dtype=np.float64)
    return out


class RecurrentInput(Enum):
    """How a module gets its recurrent input W ŝ (SPEC §2), chosen once at construction."""

    NONE = "none"
    """W = 0 at init and never learned: W ŝ = 0 exactly, the product is skipped."""
    DENSE = "dense"
    """The product W ŝ every step (:func:`biodream.core.neurons.lif_step`)."""
    SPARSE = "sparse"
    """The recursion of :func:`biodream.core.neurons.recurrent_input` (a gather of the spiking
    neurons' columns of W) while W is the one of the last step; else the product."""


def recurrent_strategy(c: NeuronConfig, kernel: str, device: torch.device) -> RecurrentInput:
    """NONE where w_std = lr_W = 0; SPARSE for ``kernel`` sparse, or auto on CPU at N >= 256
    (on CUDA the dense product stays: ``nonzero`` would synchronize the device every step);
    else DENSE."""
    if c.w_std == 0 and c.lr_W == 0:
        return RecurrentInput.NONE
    if kernel == "sparse" or (kernel == "auto" and device.type == "cpu" and c.N >= 256):
        return RecurrentInput.SPARSE
    return RecurrentInput.DENSE


class Transition(NamedTuple):
    """One real step of the B worlds (what the world model observes awake)."""

    xi: torch.Tensor
    """(B, D) ξ_t."""
    action: torch.Tensor
    """(B,) the action applied: NOOP where the episode had ended."""
    xi_next: torch.Tensor
    """(B, D) ξ_{t+1} (ξ_t where the episode had ended)."""
    r: torch.Tensor
    """(B,) reward of the step."""
    live: torch.Tensor
    """(B,) bool: the episode was running before the step."""
    learn: torch.Tensor
    """(B,) bool: the world model learns on this step (live, and not frozen)."""
    r_np: np.ndarray
    live_np: np.ndarray
    """Host copies of ``r`` (float64) and ``live``."""


class ModelStep(NamedTuple):
    """What the world model predicted on one real step and its errors, (B, D) or (B,)."""

    dxi_hat: torch.Tensor
    r_hat: torch.Tensor
    eps_xi: torch.Tensor
    eps_r: torch.Tensor


class SpikingModule:
    """Weights, state and dynamics of one recurrent LIF module (B realizations).

    What is cached from W (Wᵀ for the sparse recursion, and whether ``state.Ws_hat`` is
    W ŝ of today's W) is keyed by ``W._version`` alone. That suffices: W is bound once, here
    (the optimizers hold it), every in-place torch op on it bumps the counter, and every
    optimizer step bumps it too (:func:`biodream.core.optimizers.mark_written`), so no learning
    path has anything to remember."""

    opt: BatchedAdam | DenseModelAdam | ModelAdam | ReadoutAdam  # set by the subclass

    def __init__(
        self,
        c: NeuronConfig,
        n_in: int,
        rngs: Sequence[np.random.Generator],
        device: torch.device,
        dtype: torch.dtype,
        kernel: str,
        in_rngs: Sequence[np.random.Generator] | None = None,
        in_first: int = 0,
    ):
        """``kernel``: the config's choice of W ŝ (:func:`recurrent_strategy`); ``in_rngs``:
        the generators of W_in (``inputs.shared_W_in``: one draw for all realizations;
        default ``rngs``); ``in_first``: the first input a sparse W_in may contact (the
        model's action inputs come first and get none)."""
        self.c = c
        self.B, self.N = len(rngs), c.N
        self.device, self.dtype = device, dtype
        self.lif = LIFParameters.from_config(c)
        w_std = c.w_std if c.w_std is not None else 1.0 / np.sqrt(c.N)
        keep_diag = not getattr(c, "zero_diag", True)  # model.zero_diag (SPEC §6b.4)
        self.W = self._t(init_normal(rngs, (c.N, c.N), w_std, zero_diag=not keep_diag))
        in_rngs = rngs if in_rngs is None else in_rngs
        if c.in_conn == "sparse_pos":
            self.W_in = self._t(sparse_positive(in_rngs, c.N, n_in, in_first, c))
        else:
            self.W_in = self._t(init_normal(in_rngs, (c.N, n_in), c.sigma_in))
        self.window_count: torch.Tensor | None = None  # spikes of the last window (substeps)
        self.rec_input = recurrent_strategy(c, kernel, device)
        self.W_T: torch.Tensor | None = None  # Wᵀ contiguous for the sparse input; None until used
        self._W_T_of: int | None = None  # W._version when W_T was made
        self._Ws_hat_of: int | None = None  # W._version when state.Ws_hat was made
        self.state = self.reset()

    @property
    def no_rec(self) -> bool:
        """W = 0 at init and never learned (W ŝ = 0, the product skipped)."""
        return self.rec_input is RecurrentInput.NONE

    def _t(self, a: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(a, dtype=self.dtype).to(self.device).contiguous()

    def reset(self) -> LIFState:
        """v = V_0, s = ŝ = s̄ = e = 0 (start of every episode and dream)."""
        self._Ws_hat_of = None  # Ws_hat = W ŝ = 0 holds for every W
        self.state = lif_init(self.B, self.N, self.lif, device=self.device, dtype=self.dtype)
        return self.state

    def step(
        self, x: torch.Tensor, u: torch.Tensor | None = None, Ws_hat: torch.Tensor | None = None
    ) -> LIFState:
        """Advance Δt with input I = W_in x, x (B, n_in); ``Ws_hat``: W ŝ if already known.

        How W ŝ is found is ``rec_input``'s (:class:`RecurrentInput`)."""
        w = self.W._version
        if self.rec_input is RecurrentInput.NONE:
            Ws_hat = torch.zeros(self.B, self.N, device=self.device, dtype=self.dtype)
        elif self.rec_input is RecurrentInput.SPARSE and Ws_hat is None:
            Ws_hat = self._sparse_input(w)
        self._Ws_hat_of = w
        I = bmm(self.W_in, x.unsqueeze(-1)).squeeze(-1)
        if self.c.substeps > 1:
            return self._window(I, Ws_hat)
        self.state = lif_step(self.state, self.W, I, self.lif, u, Ws_hat)
        return self.state

    def _sparse_input(self, w: int) -> torch.Tensor | None:
        """W ŝ by the recursion of :func:`biodream.core.neurons.recurrent_input` if W (version w)
        is the one ``state.Ws_hat`` was made with, else None (the product). Wᵀ is copied
        once per new W, on its second step (a one-step W, as in short plans, takes the dense
        product instead of the copy)."""
        if self._Ws_hat_of not in (None, w):
            return None
        if self._W_T_of != w and self._Ws_hat_of == w:
            self.W_T = self.W.transpose(1, 2).contiguous()
            self._W_T_of = w
        if self._W_T_of == w and self.W_T is not None:
            return recurrent_input(self.state, self.W_T, self.lif)
        return None

    def _window(self, I: torch.Tensor, Ws_hat: torch.Tensor | None) -> LIFState:
        """K = ``substeps`` LIF steps on the held input I (deterministic spikes); the readout
        filtered once from the window's spike count n: s̄ ← d_ro s̄ + (1 - d_ro) n (without
        recurrence, in place: :func:`biodream.core.neurons.lif_window`)."""
        if self.no_rec:
            self.state, self.window_count = lif_window(self.state, I, self.lif, self.c.substeps)
            return self.state
        st, n = self.state, torch.zeros_like(self.state.s)
        for k in range(self.c.substeps):
            st = lif_step(st, self.W, I, self.lif, None, Ws_hat if k == 0 else None)
            n += st.s
        d = self.lif.d_ro
        self.state, self.window_count = st._replace(s_bar=d * self.state.s_bar + (1.0 - d) * n), n
        return self.state

    def rate(self) -> torch.Tensor:
        """Spikes per neuron and Δt of the last env step, (B,): the mean of s, or with
        ``substeps`` K > 1 the window's count over K."""
        if self.c.substeps > 1 and self.window_count is not None:
            return self.window_count.mean(-1) / self.c.substeps
        return self.state.s.mean(-1)

    def dynamics_key(self) -> tuple[int, ...]:
        """Changes whenever the weights that move the state (W, W_in) do: a state computed
        under one key is the state the module would compute again under it."""
        return (self.W._version, self.W_in._version)

    def set_state(self, state: LIFState) -> None:
        """Take ``state`` as the module's, one it computed under today's weights (its
        ``Ws_hat`` is W ŝ of the current W, so the sparse recursion may go on from it)."""
        self.state = state
        self._Ws_hat_of = self.W._version

    def snapshot(self) -> tuple:
        """The dynamic state, to :meth:`restore` after an imagined excursion (planning)."""
        return self.state, self._Ws_hat_of

    def restore(self, snap: tuple) -> None:
        self.state, self._Ws_hat_of = snap

    def p(self) -> torch.Tensor:
        """Pseudo-derivative at the current v, (B, N)."""
        return pseudo_derivative(self.state.v, self.lif)

    def state_tensors(self) -> dict[str, torch.Tensor]:
        """Optimizer state, for checkpoints."""
        return self.opt.state_tensors()

    def load_state_tensors(self, data: dict[str, torch.Tensor]) -> None:
        self.opt.load_state_tensors(data)

    def _zero_diag(self, G: torch.Tensor) -> None:
        G.diagonal(dim1=-2, dim2=-1).zero_()


class Agent(SpikingModule):
    """A: ξ_in → π = softmax(c_y R^π s̄); learns W^A and R^π by policy gradient (SPEC §3, §5)."""

    c: AgentConfig
    opt: BatchedAdam

    def __init__(
        self, c: AgentConfig, adam: AdamConfig, D: int, K: int, rngs, device, dtype, in_rngs=None
    ):
        super().__init__(c, D, rngs, device, dtype, c.kernel, in_rngs)
        self.K = K
        self.R_pi = self._t(init_normal(rngs, (K, c.N), c.R_pi_std))
        params = {"W": (self.W, c.lr_W), "R_pi": (self.R_pi, c.lr_R_pi)}
        self.opt = BatchedAdam(params, adam)
        self.pi = torch.full((self.B, K), 1.0 / K, device=device, dtype=dtype)

    def snapshot(self) -> tuple:
        return (*super().snapshot(), self.pi)

    def restore(self, snap: tuple) -> None:
        *base, self.pi = snap
        super().restore(tuple(base))

    def act(
        self, xi_in: torch.Tensor, u_action: torch.Tensor, u_spike: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Step on ξ_in and sample a ~ π by inverting the CDF with uniforms u_action (B,)."""
        self.step(xi_in, u_spike)
        self.pi = self.policy()
        cdf = torch.cumsum(self.pi, dim=-1)
        a = (cdf < u_action.unsqueeze(-1)).sum(-1).clamp_(max=self.K - 1)
        return a, self.pi

    def policy(self) -> torch.Tensor:
        """π = softmax(c_y R^π s̄), (B, K)."""
        y = self.c.c_y * readout(self.R_pi, self.state.s_bar)
        if self.c.logit_max is not None:
            y = y.clamp(max=self.c.logit_max)
        return torch.softmax(y, dim=-1)

    def accumulate(
        self, ev: PolicyEvidence, action: torch.Tensor, pi: torch.Tensor, r, live=None
    ) -> None:
        """Add this step to the evidence (SPEC §5): δ = onehot(a) - π, post = (R^πᵀ δ) ⊙ p,
        the traces e, s̄ and the reward r (B,); ``live`` (B,) bool: where False, δ = post = 0
        (the step adds nothing to F; a dream stopped for that realization)."""
        st = self.state
        delta, post = policy_factors(action, pi, self.p(), self.R_pi)
        if live is not None:
            m = live.to(delta.dtype).unsqueeze(-1)
            delta, post = delta * m, post * m
        ev.add(delta, post, st.e, st.s_bar, r)

    def update(
        self, G_rec: torch.Tensor, G_out: torch.Tensor, mask=None, opt: BatchedAdam | None = None
    ) -> None:
        """End of an episode: Adam ascent on W^A (G_rec) and R^π (G_out); R^π += α_rout G_out.
        ``opt``: the Adam state of the same W^A and R^π that this update steps (a variant's,
        hook ``optimizer``); None: the agent's own."""
        opt = self.opt if opt is None else opt
        opt.grads["W"].copy_(G_rec)
        self._zero_diag(opt.grads["W"])
        opt.grads["R_pi"].copy_(G_out)
        opt.step(mask)
        if self.c.alpha_rout:
            g = G_out if mask is None else G_out * mask.view(-1, 1, 1).to(G_out.dtype)
            self.R_pi.add_(g, alpha=self.c.alpha_rout)

    def update_on_nothing(self, mask=None, opt: BatchedAdam | None = None) -> None:
        """The update of an episode without evidence, G = 0 (``agent.update_every_episode``,
        SPEC §6b.1): Adam's t advances, m ← β1 m, v ← β2 v, and the weights move by
        lr·m̂/(√v̂+ε), the momentum of earlier updates; the α_rout step adds 0. ``opt`` as
        in :meth:`update`."""
        opt = self.opt if opt is None else opt
        opt.grads["W"].zero_()
        opt.grads["R_pi"].zero_()
        opt.step(mask)


class UpdateCapture:
    """An agent's updates collected in ``G`` (copies of (G_rec, G_out)), never applied: the
    agent's ``update`` and ``update_on_nothing`` are replaced on that one agent (``biodream
    diagnose``: the run's weights stay as they are)."""

    def __init__(self, agent: Agent):
        self.G: list[tuple[torch.Tensor, torch.Tensor]] = []
        setattr(agent, "update", self.update)  # noqa: B010
        setattr(agent, "update_on_nothing", self.update_on_nothing)  # noqa: B010

    def update(self, G_rec: torch.Tensor, G_out: torch.Tensor, mask=None, opt=None) -> None:
        self.G.append((G_rec.clone(), G_out.clone()))

    def update_on_nothing(self, mask=None, opt=None) -> None:
        pass


class WorldModel(SpikingModule):
    """M: (a, ξ_in) → (Δξ̂ = R^ξ s̄, r̂ = R^r s̄); learns W^M, R^ξ, R^r every awake step."""

    c: ModelConfig
    opt: DenseModelAdam | ModelAdam | ReadoutAdam  # the backend that applies the rule
    fused: ModelAdam | ReadoutAdam | None  # the compiled learning pass, else None
    r_star: torch.Tensor  # (B,) r*, the reward target of awake learning

    def __init__(
        self,
        c: ModelConfig,
        adam: AdamConfig,
        D: int,
        K: int,
        rngs,
        device,
        dtype,
        n_in: int | None = None,
        in_rngs=None,
    ):
        """D world variables to predict, K actions; ``n_in`` inputs of ξ (D unless the input
        code is a population code, :mod:`biodream.core.inputs`)."""
        n_xi = D if n_in is None else n_in
        super().__init__(c, K + n_xi, rngs, device, dtype, c.rec_kernel, in_rngs, in_first=K)
        self.K, self.D = K, D
        z = np.zeros((len(rngs), 1, c.N))
        self.R_xi = self._t(np.zeros((len(rngs), D, c.N)))
        self.R_r = self._t(z)
        self.opt = self._learner(adam)
        self.fused = None if isinstance(self.opt, DenseModelAdam) else self.opt
        self._Ws_hat_next: torch.Tensor | None = None
        self._eye = torch.eye(K, device=device, dtype=dtype) * c.c_a

    def _learner(self, adam: AdamConfig) -> DenseModelAdam | ModelAdam | ReadoutAdam:
        """The backend that applies the rule's factors, chosen once: the compiled pass
        (``model.kernel`` compiled, or auto at N >= 256, where torch.compile works) or
        torch.optim.Adam; the readouts' alone where W never learns (W's N x N pass
        skipped)."""
        c = self.c
        wants = c.kernel == "compiled" or (c.kernel == "auto" and c.N >= 256)
        make = compiled_readout_adam if self.no_rec else compiled_model_adam
        fn = make(self.device) if wants else None
        if fn is None and c.kernel == "compiled":
            raise RuntimeError("model.kernel=compiled: torch.compile does not work here")
        if fn is not None and self.no_rec:
            return ReadoutAdam(self.R_xi, self.R_r, c, adam, fn)
        if fn is not None:
            return ModelAdam(self.W, self.R_xi, self.R_r, c, adam, fn)
        params = {"R_xi": (self.R_xi, c.lr_R_xi), "R_r": (self.R_r, c.lr_R_r)}
        if not self.no_rec:
            params = {"W": (self.W, c.lr_W), **params}
        return DenseModelAdam(params, adam, c.zero_diag)

    def predict(
        self, action: torch.Tensor, xi_in: torch.Tensor, u_spike: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Step on [c_a onehot(a), ξ_in]; returns Δξ̂ (B, D) and r̂ (B,)."""
        x = torch.cat([self._eye[action], xi_in], dim=-1)
        Ws_hat, self._Ws_hat_next = self._Ws_hat_next, None
        s = self.step(x, u_spike, Ws_hat)
        dxi_hat = readout(self.R_xi, s.s_bar)
        r_hat = readout(self.R_r, s.s_bar).reshape(self.B)
        return dxi_hat, r_hat

    def observe(
        self,
        tr: Transition,
        xi_in: torch.Tensor,
        delta_clip: float | None,
        u_spike: torch.Tensor | None = None,
    ) -> ModelStep:
        """One real step (SPEC §4, §6): predict (Δξ̂, r̂) on (a, ξ_in); the targets
        Δξ* = ξ_{t+1} - ξ_t (0 where |Δξ*| > delta_clip) and r*_t = γ_r r*_{t-1} + r_t; the
        errors ε_ξ = Δξ* - Δξ̂, ε_r = r* - r̂; one learning step where ``tr.learn``."""
        dxi_hat, r_hat = self.predict(tr.action, xi_in, u_spike)
        self.r_star = reward_trace(self.r_star, tr.r, self.c.r_trace)
        target = model_targets(tr.xi, tr.xi_next, delta_clip)
        eps_xi, eps_r = model_errors(target, dxi_hat, self.r_star, r_hat)
        if bool(tr.learn.any()):
            self.learn(eps_xi, eps_r, tr.learn)
        return ModelStep(dxi_hat, r_hat, eps_xi, eps_r)

    def learn(self, eps_xi: torch.Tensor, eps_r: torch.Tensor, mask=None) -> None:
        """One Adam ascent step of the world-model rule (SPEC §4) with errors ε_ξ, ε_r: the
        factors of :func:`biodream.core.plasticity.model_factors`, applied by the backend chosen
        at construction (:meth:`_learner`; a compiled one also hands over the next W ŝ)."""
        st, c, lif = self.state, self.c, self.lif
        p = None if self.no_rec else self.p()
        f = model_factors(eps_xi, eps_r, p, st.e, st.s_bar, self.R_xi, self.R_r, c.c_rec_r)
        s_hat_next = lif.d_s * st.s_hat + (1.0 - lif.d_s) * st.s
        self._Ws_hat_next = self.opt.apply(f, s_hat_next, mask)

    def reset(self) -> LIFState:
        """As :meth:`SpikingModule.reset`, and r* = 0 (the reward trace of awake learning)."""
        self._Ws_hat_next = None
        self.r_star = torch.zeros(self.B, device=self.device, dtype=self.dtype)
        return super().reset()

    def snapshot(self) -> tuple:
        return (*super().snapshot(), self._Ws_hat_next)

    def restore(self, snap: tuple) -> None:
        *base, self._Ws_hat_next = snap
        super().restore(tuple(base))

    def set_state(self, state: LIFState) -> None:
        super().set_state(state)
        self._Ws_hat_next = None

    def restore_after_learning(self, snap: tuple, r_star: torch.Tensor) -> None:
        """:meth:`restore` the dynamic state (and r*) of a :meth:`snapshot` taken before W
        learned (a sleep replay): the W ŝ made from the old W is not reused."""
        self.restore(snap)
        self._Ws_hat_next = None
        self.r_star = r_star


STATE_TENSORS = {
    "agent": ("W", "W_in", "R_pi"),
    "model": ("W", "W_in", "R_xi", "R_r"),
}
"""The learned tensors of each module, by its name on the system: what checkpoints and
``weights.safetensors`` hold (``agent.W``, ...) and what ``--record`` saves per episode."""

"""Adam ascent on batched weights (B, ...), one optimizer state per realization (SPEC §4, §5).

Each realization has its own Adam moments and step count, so a realization can sit out an
update (an ended episode, a frozen model) without touching the others. Two forms with the
same numbers and the same checkpoint names (``<name>.adam.exp_avg``, ``.exp_avg_sq``,
``.step``): :class:`BatchedAdam` (torch.optim.Adam over per-realization views, the gradient
in a buffer the caller fills) and :class:`ModelAdam` (the world model's rank-1 gradients and
Adam in one compiled pass that never writes the gradient to memory).

The world model's three backends, :class:`DenseModelAdam`, :class:`ModelAdam` and
:class:`ReadoutAdam`, share one interface, ``apply(factors, s_hat_next, mask)``: each takes
the factors of :func:`biodream.core.plasticity.model_factors` and makes its gradients with
plasticity's own functions (the rule is written there only).

Every step marks its weights written (:func:`mark_written`): a module compares W's
``_version`` to know whether what it cached from W (Wᵀ, the recursion's W ŝ) is still W's.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from biodream.core.config import AdamConfig, ModelConfig
from biodream.core.plasticity import ModelFactors, readout_gradients, recurrent_gradient


def mark_written(tensors) -> None:
    """Bump torch's version counter of each tensor: its values changed in place.

    torch.optim's fused Adam writes its parameters in place without bumping it (torch 2.13:
    ``W._version`` stays); the compiled passes do bump it there, which is torch's choice,
    not a promise; any other in-place torch op (a checkpoint's ``copy_``) does. Called once
    per optimizer step, also by a step every realization sat out, so that ``W._version``
    alone says whether W may have changed."""
    for t in tensors:
        torch.autograd.graph.increment_version(t)


class AdamHyper(NamedTuple):
    """Adam's β1, β2 and ε (the learning rates are per parameter)."""

    b1: float
    b2: float
    eps: float


class AdamSlot(NamedTuple):
    """A batched parameter θ (B, ...) and its Adam moments m, v (same shape), updated in place."""

    theta: torch.Tensor
    m: torch.Tensor
    v: torch.Tensor


class AdamStep(NamedTuple):
    """This step's per-realization factors: lr/(1 - β1ᵗ) of each parameter (P, B, 1, 1),
    √(1 - β2ᵗ) (B, 1, 1) and ``active`` (B, 1, 1), False where a realization sits out."""

    lr_bc1: torch.Tensor
    bc2_sqrt: torch.Tensor
    active: torch.Tensor


class BatchedAdam:
    """Adam ascent with one parameter (and state) per realization and parameter group.

    ``params`` maps a name to a batched tensor (B, ...) and its learning rate; ``grads``
    holds the ascent direction in a same-shaped buffer that the caller fills in place.
    """

    def __init__(self, params: dict[str, tuple[torch.Tensor, float]], adam: AdamConfig):
        self.tensors = {k: t for k, (t, _) in params.items()}
        self.grads = {k: torch.zeros_like(t) for k, t in self.tensors.items()}
        self.views: dict[str, list[torch.Tensor]] = {}
        groups = []
        for k, (t, lr) in params.items():
            views = [t[b] for b in range(t.shape[0])]
            for b, v in enumerate(views):
                v.grad = self.grads[k][b]
            self.views[k] = views
            groups.append({"params": views, "lr": lr})
        self.lrs = [lr for _, lr in params.values()]
        self.drop, self.drop_every = adam.drop, adam.drop_every
        fused = self.tensors[next(iter(self.tensors))].dtype in (torch.float32, torch.float64)
        self.opt = torch.optim.Adam(
            groups,
            betas=(adam.beta1, adam.beta2),
            eps=adam.eps,
            maximize=True,
            fused=fused,
        )

    def step(self, mask: torch.Tensor | None = None) -> None:
        """One ascent step on the realizations where ``mask`` (B,) is True (all if None);
        with ``adam.drop`` < 1, step t of a realization uses lr·drop^⌊(t-1)/drop_every⌋
        (realizations at different factors step in separate calls)."""
        if self.drop == 1.0:
            self._step(mask)
        else:
            self._step_dropped(mask)
        mark_written(self.tensors.values())

    def _step_dropped(self, mask: torch.Tensor | None) -> None:
        """:meth:`step` with ``adam.drop`` < 1: one call per learning-rate factor."""
        views = next(iter(self.views.values()))
        t = np.array([int(self.opt.state.get(v, {}).get("step", 0)) + 1 for v in views])
        keep = np.ones(len(t), bool) if mask is None else mask.cpu().numpy().astype(bool)
        factor = self.drop ** ((t - 1) // self.drop_every)
        for f in np.unique(factor[keep]):
            for group, lr in zip(self.opt.param_groups, self.lrs, strict=True):
                group["lr"] = lr * float(f)
            self._step(torch.as_tensor(keep & (factor == f)))

    def _step(self, mask: torch.Tensor | None) -> None:
        if mask is None or bool(mask.all()):
            self.opt.step()
            return
        keep = mask.tolist()
        if not any(keep):
            return
        for views in self.views.values():
            for b, v in enumerate(views):
                if not keep[b]:
                    v.grad = None
        self.opt.step()
        for k, views in self.views.items():
            for b, v in enumerate(views):
                v.grad = self.grads[k][b]

    def state_tensors(self) -> dict[str, torch.Tensor]:
        """Adam's moments and step counts, stacked per parameter name (for checkpoints)."""
        out = {}
        for k, views in self.views.items():
            st = [self.opt.state.get(v, {}) for v in views]
            if not st[0]:
                continue
            for field in ("exp_avg", "exp_avg_sq", "step"):
                out[f"{k}.adam.{field}"] = torch.stack([s[field] for s in st])
        return out

    def load_state_tensors(self, data: dict[str, torch.Tensor]) -> None:
        for k, views in self.views.items():
            key = f"{k}.adam.step"
            if key not in data:
                continue
            for b, v in enumerate(views):
                self.opt.state[v] = {
                    f: data[f"{k}.adam.{f}"][b]
                    .clone()
                    .to(v.device, torch.float32 if f == "step" else v.dtype)
                    for f in ("exp_avg", "exp_avg_sq", "step")
                }


class DenseModelAdam(BatchedAdam):
    """The world model's rule (SPEC §4) by torch.optim.Adam: plasticity's G_rec, G_ξ, G_r of
    the factors written into the gradient buffers, G_rec's diagonal zeroed where
    ``zero_diag`` (SPEC §6b.4), one :meth:`BatchedAdam.step`. Without ``"W"`` in ``params``
    the readouts alone learn (W = 0, never learned)."""

    def __init__(
        self, params: dict[str, tuple[torch.Tensor, float]], adam: AdamConfig, zero_diag: bool
    ):
        super().__init__(params, adam)
        self.zero_diag = zero_diag

    def apply(self, f: ModelFactors, s_hat_next: torch.Tensor, mask=None) -> None:
        """One ascent step where ``mask`` is True; W ŝ is left to the module (None)."""
        g = self.grads
        if "W" in g:
            recurrent_gradient(f, out=g["W"])
            if self.zero_diag:
                g["W"].diagonal(dim1=-2, dim2=-1).zero_()
        readout_gradients(f, out=(g["R_xi"], g["R_r"]))
        self.step(mask)


def _adam_ascent(
    p: AdamSlot, g: torch.Tensor, lr_bc1: torch.Tensor, step: AdamStep, h: AdamHyper
) -> None:
    """torch.optim.Adam's update (maximize=True) on θ with ascent direction g, in place where
    ``step.active`` is True::

        m ← β1 m + (1 - β1) g;  v ← β2 v + (1 - β2) g²
        θ ← θ + lr/(1 - β1ᵗ) · m / (√v / √(1 - β2ᵗ) + ε)
    """
    g = -g
    m_new = h.b1 * p.m + (1 - h.b1) * g
    v_new = h.b2 * p.v + (1 - h.b2) * g * g
    W_new = p.theta - lr_bc1 * m_new / (v_new.sqrt() / step.bc2_sqrt + h.eps)
    p.m.copy_(torch.where(step.active, m_new, p.m))
    p.v.copy_(torch.where(step.active, v_new, p.v))
    p.theta.copy_(torch.where(step.active, W_new, p.theta))


def _model_adam_pass(
    W: AdamSlot,
    R_xi: AdamSlot,
    R_r: AdamSlot,
    f: ModelFactors,
    s_hat_next: torch.Tensor,
    offdiag: torch.Tensor,
    step: AdamStep,
    h: AdamHyper,
) -> torch.Tensor:
    """The world model's whole learning step in one call (SPEC §4): Adam ascent on R^ξ, R^r
    and W with plasticity's G_ξ, G_r (:func:`~biodream.core.plasticity.readout_gradients`) and
    G_rec ⊙ offdiag (:func:`~biodream.core.plasticity.recurrent_gradient`); returns the next
    W ŝ from the updated W.

    Compiled, each gradient is fused into its parameter's Adam pass: G_rec is never written
    to memory, and W, m, v are read and written once."""
    G_xi, G_r = readout_gradients(f)
    _adam_ascent(R_xi, G_xi, step.lr_bc1[1], step, h)
    _adam_ascent(R_r, G_r, step.lr_bc1[2], step, h)
    _adam_ascent(W, recurrent_gradient(f) * offdiag, step.lr_bc1[0], step, h)
    # compiled (dynamic=False), inductor gives each item the same numbers for every B, unlike
    # eager bmm (see biodream.core.neurons.bmm)
    return torch.bmm(W.theta, s_hat_next.unsqueeze(-1)).squeeze(-1)


def _readout_adam_pass(
    R_xi: AdamSlot, R_r: AdamSlot, f: ModelFactors, step: AdamStep, h: AdamHyper
) -> None:
    """The world model's learning step when only its readouts learn (W = 0, lr_W = 0, the
    DYNAP-SE follow-up's): Adam ascent on R^ξ and R^r with plasticity's G_ξ, G_r (SPEC §4),
    as :func:`_model_adam_pass` without W."""
    G_xi, G_r = readout_gradients(f)
    _adam_ascent(R_xi, G_xi, step.lr_bc1[0], step, h)
    _adam_ascent(R_r, G_r, step.lr_bc1[1], step, h)


_COMPILED: dict[tuple[str, str], object] = {}


def _compile(name: str, fn, *example):
    """``torch.compile(fn)`` (static shapes), tried once per device type on ``example``; None
    if torch.compile cannot build it there (no C++ compiler on CPU, no Triton on CUDA)."""
    key = (name, example[0].theta.device.type)
    if key not in _COMPILED:
        try:
            cfn = torch.compile(fn, dynamic=False)
            cfn(*example)
            _COMPILED[key] = cfn
        except Exception:  # noqa: BLE001 - any failure means: use torch.optim.Adam
            _COMPILED[key] = None
    return _COMPILED[key]


def compiled_model_adam(device: torch.device | str = "cpu"):
    """The compiled form of :func:`_model_adam_pass`, or None where torch.compile fails."""
    z = torch.zeros(1, 2, 2, device=device)
    one = z[:, :1, :1] + 1
    W, R_xi = (AdamSlot(z.clone(), z.clone(), z.clone()) for _ in range(2))
    R_r = AdamSlot(z[:, :1].clone(), z[:, :1].clone(), z[:, :1].clone())
    f = ModelFactors(z[:, 0], z[:, 0], z[:, 0], z[:, 0], z[:, 0, 0])
    step = AdamStep(torch.stack([one] * 3), one, one > 0)
    return _compile("model", _model_adam_pass, W, R_xi, R_r, f, z[:, 0], z[0], step,
                    AdamHyper(0.9, 0.999, 1e-5))  # fmt: skip


class _FusedAdam:
    """Adam state (m, v, per-realization step counts) of batched tensors that one compiled
    pass updates without writing the gradient to memory. Same numbers as
    :class:`BatchedAdam` (torch.optim.Adam, maximize=True), and the same checkpoint names."""

    def __init__(self, params: dict[str, tuple[torch.Tensor, float]], adam: AdamConfig, fn):
        self.params, self.fn = params, fn
        self.drop, self.drop_every = adam.drop, adam.drop_every
        self.hyper = AdamHyper(adam.beta1, adam.beta2, adam.eps)
        self.slots = {
            k: AdamSlot(t, torch.zeros_like(t), torch.zeros_like(t)) for k, (t, _) in params.items()
        }
        B = next(iter(params.values()))[0].shape[0]
        self.steps = np.zeros(B, np.int64)

    def _begin(self, mask) -> AdamStep:
        """Count the step; per-realization lr/(1 - β1ᵗ) of each parameter, √(1 - β2ᵗ), active."""
        keep = np.ones(len(self.steps), bool) if mask is None else mask.cpu().numpy()
        self.steps += keep
        t = np.maximum(self.steps, 1).astype(np.float64)
        W = next(iter(self.params.values()))[0]
        b1, b2 = self.hyper.b1, self.hyper.b2
        drop = self.drop ** ((np.maximum(self.steps, 1) - 1) // self.drop_every)  # adam.drop
        rows = [lr * drop / (1 - b1**t) for _, lr in self.params.values()]
        rows += [np.sqrt(1 - b2**t), keep]
        cols = torch.from_numpy(np.stack(rows)).to(W.device, W.dtype).view(len(rows), -1, 1, 1)
        return AdamStep(cols[:-2], cols[-2], cols[-1] > 0)

    def params_written(self) -> list[torch.Tensor]:
        """The parameters a step writes in place (θ of each slot)."""
        return [p.theta for p in self.slots.values()]

    def state_tensors(self) -> dict[str, torch.Tensor]:
        if not self.steps.any():
            return {}
        out = {}
        for k, p in self.slots.items():
            step = torch.as_tensor(self.steps, dtype=torch.float32)  # one per name: no sharing
            out.update(
                {f"{k}.adam.exp_avg": p.m, f"{k}.adam.exp_avg_sq": p.v, f"{k}.adam.step": step}
            )
        return out

    def load_state_tensors(self, data: dict[str, torch.Tensor]) -> None:
        for k, p in self.slots.items():
            if f"{k}.adam.step" not in data:
                return
            p.m.copy_(data[f"{k}.adam.exp_avg"])
            p.v.copy_(data[f"{k}.adam.exp_avg_sq"])
            self.steps = data[f"{k}.adam.step"].cpu().numpy().astype(np.int64).reshape(-1)


class ModelAdam(_FusedAdam):
    """Adam ascent on the world model's W (B, N, N), R^ξ (B, D, N) and R^r (B, 1, N), whose
    gradients are rank-1 outer products (SPEC §4), in one compiled call per step that also
    returns the next W ŝ. W, m and v are read and written once: 6 of the 9 bytes-per-weight
    passes of torch.optim.Adam, which also writes and reads the gradient."""

    def __init__(self, W, R_xi, R_r, c: ModelConfig, adam: AdamConfig, fn):
        params = {"W": (W, c.lr_W), "R_xi": (R_xi, c.lr_R_xi), "R_r": (R_r, c.lr_R_r)}
        super().__init__(params, adam, fn)
        N = W.shape[-1]
        eye = torch.eye(N, device=W.device, dtype=W.dtype)
        self.offdiag = 1.0 - eye if c.zero_diag else torch.ones_like(eye)  # SPEC §6b.4

    def apply(self, f: ModelFactors, s_hat_next: torch.Tensor, mask=None) -> torch.Tensor:
        """One ascent step on the realizations where ``mask`` is True; returns the next W ŝ."""
        p = self.slots
        Ws_hat_next = self.fn(
            p["W"], p["R_xi"], p["R_r"], f, s_hat_next, self.offdiag, self._begin(mask), self.hyper
        )
        mark_written(self.params_written())
        return Ws_hat_next


def compiled_readout_adam(device: torch.device | str = "cpu"):
    """The compiled form of :func:`_readout_adam_pass`, or None where torch.compile fails."""
    z = torch.zeros(1, 2, 2, device=device)
    one = z[:, :1, :1] + 1
    R_xi = AdamSlot(z.clone(), z.clone(), z.clone())
    R_r = AdamSlot(z[:, :1].clone(), z[:, :1].clone(), z[:, :1].clone())
    f = ModelFactors(None, z[:, 0], z[:, 0], z[:, 0], z[:, 0, 0])  # post: W does not learn
    step = AdamStep(torch.stack([one] * 2), one, one > 0)
    return _compile("readout", _readout_adam_pass, R_xi, R_r, f, step, AdamHyper(0.9, 0.999, 1e-5))


class ReadoutAdam(_FusedAdam):
    """Adam ascent on the world model's R^ξ and R^r alone (W = 0 and never learned), in one
    compiled call per step: :class:`ModelAdam` without W."""

    def __init__(self, R_xi, R_r, c: ModelConfig, adam: AdamConfig, fn):
        super().__init__({"R_xi": (R_xi, c.lr_R_xi), "R_r": (R_r, c.lr_R_r)}, adam, fn)

    def apply(self, f: ModelFactors, s_hat_next: torch.Tensor, mask=None) -> torch.Tensor:
        """One ascent step where ``mask`` is True; returns the next W ŝ (= 0)."""
        p = self.slots
        self.fn(p["R_xi"], p["R_r"], f, self._begin(mask), self.hyper)
        mark_written(self.params_written())
        return torch.zeros_like(s_hat_next)

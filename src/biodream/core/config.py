"""Typed, validated parameters of a run, the SPEC's named presets, and dotted overrides.

Every field name follows `shared/SPEC.md` §8. Times are in ms (Δt = 1 ms), potentials in
the model's arbitrary voltage units. A :class:`Config` is what a run directory saves as
``config.json``; it fully determines the run together with the code version.
"""

from __future__ import annotations

import json
from typing import Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)


class ConfigError(ValueError):
    """A configuration problem, with a one-line message meant for the user."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True, allow_inf_nan=False)

    @field_validator("*", mode="before")
    @classmethod
    def _no_bool_as_number(cls, value: Any, info: ValidationInfo) -> Any:
        """``--set model.lr_W=true`` is a mistake, not 1.0: true/false only for flags."""
        field = cls.model_fields.get(info.field_name or "")
        if isinstance(value, bool) and field is not None and field.annotation is not bool:
            raise ValueError("expected a number or a name, not true/false")
        return value


class NeuronConfig(_Strict):
    """LIF parameters of one module (SPEC §2)."""

    N: int = Field(500, ge=1, le=100_000, description="neurons in the module")
    dt: float = Field(1.0, gt=0, description="integration step Δt (ms)")
    tau_m: float = Field(6.0, gt=0, description="membrane time constant τ_m (ms)")
    tau_s: float = Field(4.0, gt=0, description="spike filter time constant τ_s (ms), for ŝ")
    tau_ro: float = Field(1.0, gt=0, description="readout filter τ_ro (ms), for s̄")
    v_th: float = Field(0.0, description="spike threshold v_th")
    V_0: float = Field(-4.0, description="membrane potential at the start of an episode")
    h: float = Field(-8.0, description="constant input current h (v_rest in the paper)")
    w_res: float = Field(100.0, ge=0, description="reset: subtracted from v after a spike")
    stochastic: bool = Field(False, description="Bernoulli spikes s ~ B(σ((v - v_th)/δv))")
    dv: float = Field(0.05, gt=0, description="spike width δv of the stochastic mode")
    dv_p: float = Field(1.0, gt=0, description="width δv_p of the pseudo-derivative σ'(v)")
    sigma_in: float = Field(10.0, ge=0, description="std of the fixed Gaussian input weights")
    w_std: float | None = Field(
        None, ge=0, description="std of the recurrent weights W at init (None: 1/sqrt(N))"
    )
    lr_W: float = Field(0.001, ge=0, description="Adam learning rate of the recurrent W")
    substeps: int = Field(
        1,
        ge=1,
        le=1000,
        description="LIF steps of Δt per env step, on the held input (the DYNAP-SE "
        "chip's read window); with K > 1 the readout s̄ is filtered once per env step from the "
        "window's spike count n, s̄ ← d_ro s̄ + (1 - d_ro) n (τ_ro then counts env steps), and "
        "v, ŝ, e are the last substep's",
    )
    in_conn: Literal["gaussian", "sparse_pos"] = Field(
        "gaussian",
        description="the fixed input weights W_in: gaussian (dense, N(0, σ_in²), SPEC §2) or "
        "sparse_pos (the dynapse preset's): each neuron has in_contacts "
        "contacts split into parts of 1..in_max_mult, each part on a distinct source drawn "
        "uniformly among ξ's inputs, W_in = in_w × multiplicity (positive, fixed)",
    )
    in_contacts: int = Field(8, ge=1, le=1000, description="sparse_pos: contacts per neuron")
    in_max_mult: int = Field(4, ge=1, le=1000, description="sparse_pos: most contacts per source")
    in_w: float = Field(1.0, gt=0, description="sparse_pos: weight of one contact")


class AdamConfig(_Strict):
    """Adam hyper-parameters shared by every optimizer (ascent: maximize=True)."""

    beta1: float = Field(
        0.9, ge=0, lt=1, description="Adam β1: decay of the running mean of the gradient"
    )
    beta2: float = Field(
        0.999, ge=0, lt=1, description="Adam β2: decay of the running mean of the squared gradient"
    )
    eps: float = Field(
        1e-5, gt=0, description="Adam ε, added to the root of the second moment in the denominator"
    )
    drop: float = Field(
        1.0,
        gt=0,
        le=1,
        description="lr × drop each time an optimizer's own step count reaches a multiple of "
        "drop_every: step t uses lr·drop^⌊(t-1)/drop_every⌋ (the dynapse preset: 0.99; the "
        "authors' code has it commented out, SPEC §6b; 1: no decay)",
    )
    drop_every: int = Field(10_000, ge=1, description="steps between two lr drops")


class InputConfig(_Strict):
    """What both networks read of ξ (:mod:`biodream.core.inputs`; docs/dreams-that-pay.md,
    variant 6)."""

    code: Literal["scaled", "population"] = Field(
        "scaled",
        description="scaled: ξ_in = (ξ - offset)/scale, one input per world variable (SPEC §7); "
        "population: each ξ_in,k read by `units` Gaussian tuning curves tiling [0, 1]",
    )
    units: int = Field(20, ge=2, description="population code: units per world variable")
    width: float | None = Field(
        None, gt=0, description="population code: tuning width σ in ξ_in units (None: 1/(units-1))"
    )
    centre_lo: float = Field(0.0, description="population code: the first unit's centre c_0")
    centre_hi: float = Field(1.0, description="population code: the last unit's centre c_P-1")
    gain: float = Field(1.0, gt=0, description="population code: a unit's peak value")
    quantum: float | None = Field(
        None,
        gt=0,
        description="population code: x ← q⌊x/q⌋ (the DYNAP-SE follow-up's spike generators "
        "fire ⌊x/33⌋ spikes per 1/33 s); None: no quantization",
    )
    shared_W_in: bool = Field(
        False,
        description="one draw of both modules' input weights W_in for all realizations of a "
        "condition (keyed by the seed alone; the DYNAP-SE follow-up's one chip configuration "
        "per condition); false: one draw per realization",
    )

    @model_validator(mode="after")
    def _centres(self) -> InputConfig:
        if self.centre_hi <= self.centre_lo:
            raise ValueError("inputs.centre_hi must be above inputs.centre_lo")
        return self


class AgentConfig(NeuronConfig):
    """The agent A: ξ → π, learning by policy gradient with eligibility traces (SPEC §3, §5)."""

    tau_ro: float = Field(1.0, gt=0, description="readout filter τ_ro (ms), for s̄")
    lr_R_pi: float = Field(0.001, ge=0, description="Adam learning rate of the readout R^π")
    alpha_rout: float = Field(0.001, ge=0, description="extra plain step α_rout·G_out on R^π")
    R_pi_std: float = Field(0.1, ge=0, description="std of R^π at init")
    c_y: float = Field(5.0, description="policy gain: y = c_y R^π s̄")
    logit_max: float | None = Field(
        None, description="y ← min(y, logit_max) before the softmax (the DYNAP-SE follow-up: 50)"
    )
    lam: float = Field(0.998, ge=0, le=1, description="decay λ of the policy-gradient trace F")
    start_learn: int = Field(50, ge=0, description="games before the agent starts learning")
    update_every_episode: bool = Field(
        False,
        description="SPEC §6b.1 (authors' code): the agent's update (Adam on W^A and R^π, then "
        "the α_rout step) is called after every awake game from game 1 on and after every dream "
        "(dreams run from game 0), also on an aggregate G = 0 (before start_learn; awake games "
        "without awake policy gradient): Adam's t advances and the weights move by its momentum "
        "lr·m̂/(√v̂+ε); false: an episode without evidence makes no update",
    )
    learn_awake: bool = Field(
        True,
        description="policy gradient from real games (false: only from dreams and planning, "
        "Fig 2D)",
    )
    learn_dream: bool = Field(
        True, description="policy gradient from dreams and planning (false: from real games only)"
    )
    kernel: Literal["auto", "dense", "sparse"] = Field(
        "auto",
        description="W ŝ each step: one dense product, or sparse: d_s (last W ŝ) + (1 - d_s) "
        "(columns of W of the neurons that spiked), the same sum re-ordered while W is fixed "
        "within an episode; auto: sparse on CPU when N >= 256, else dense",
    )
    dream_adam: bool = Field(
        False,
        description="dreams update W^A and R^π with an Adam state of their own (its moments "
        "and step count apart from the awake updates'); false: one Adam state for both",
    )
    critic: bool = Field(
        False,
        description="a value readout V = R^V s̄ learned by TD(λ_V) from real rewards; the "
        "policy gradient credits δ_t = r_t + V_{t+1} - V_t instead of r_t, awake and in dreams "
        "and plans (r̂ there)",
    )
    lr_V: float = Field(0.001, ge=0, description="critic: Adam learning rate of R^V")
    lam_V: float = Field(0.9, ge=0, le=1, description="critic: decay λ_V of the TD(λ) trace")


class ModelConfig(NeuronConfig):
    """The world model M: (a, ξ) → (Δξ̂, r̂), learning every awake step (SPEC §3, §4)."""

    tau_ro: float = Field(2.0, gt=0, description="readout filter τ_ro (ms), for s̄")
    lr_W: float = Field(0.004, ge=0, description="Adam learning rate of the recurrent W")
    lr_R_xi: float = Field(0.002, ge=0, description="Adam learning rate of R^ξ")
    lr_R_r: float = Field(0.0004, ge=0, description="Adam learning rate of R^r")
    c_rec_r: float = Field(0.5, ge=0, description="weight of the reward error in G_rec")
    c_a: float = Field(5.0, description="action input gain: I = W_in^a (c_a onehot(a)) + ...")
    r_trace: float = Field(0.5, ge=0, lt=1, description="reward target r*_t = r_trace r*_t-1 + r_t")
    delta_clip: float | None = Field(
        None, gt=0, description="|Δξ*| above this is set to 0 (None: the world's own value)"
    )
    kernel: Literal["auto", "torch", "compiled"] = Field(
        "auto",
        description="W's learning step: torch.optim.Adam, or one compiled pass fusing the "
        "rank-1 gradient, Adam and the next W ŝ (same maths); auto: compiled when N >= 256 "
        "and torch.compile works here",
    )
    rec_kernel: Literal["auto", "dense", "sparse"] = Field(
        "auto",
        description="W ŝ on the steps where the model does not learn (dreams, planning, the "
        "start of a game, a frozen model; when it learns, its learning pass gives W ŝ): as "
        "agent.kernel",
    )
    freeze_after: int | None = Field(
        None,
        ge=0,
        description="the model stops learning after this many interactions (Fig 2E; None: never)",
    )
    sleep_replay: int = Field(
        0,
        ge=0,
        description="after each real game, before its dreams: this many more passes of the "
        "model's own learning rule (SPEC §4, its Adam state) over the game's real transitions, "
        "the model reset before each (a sleep replay: more model updates per real step); "
        "its state after the game is kept for what follows; 0: none",
    )
    zero_diag: bool = Field(
        True,
        description="the recurrent W^M has no self-connections (zero diagonal at init and in "
        "every update, SPEC §2); false: W^M keeps its diagonal, drawn at init and learned, as "
        "the authors' code (SPEC §6b.4; the agent's W^A always has a zero diagonal)",
    )


class PhaseConfig(_Strict):
    """Awake, dreaming and planning (SPEC §6)."""

    T: int = Field(100, ge=1, description="agent steps per awake game")
    T_startup: int = Field(20, ge=0, description="NOOP start-up frames (model learns, no agent)")
    reset_noops: int | None = Field(
        None,
        ge=0,
        le=1000,
        description="NOOP env steps from a real game's reset to its first ξ, seen by neither "
        "network (None: the world's own: 0, Pong from pixels 1); the authors' code reads ξ "
        "after one (SPEC §6b.3); a world that needs more keeps its own",
    )
    dream_noops: int = Field(
        0,
        ge=0,
        le=1000,
        description="dream_init=real: NOOP env steps after the dream's reset that no network "
        "sees, before its T_warmup + 1 (the DYNAP-SE follow-up: reset + 18 NOOPs, no network "
        "stepped, is dream_noops=17 with T_warmup=0); counted in dream_env_steps",
    )
    n_dreams: int = Field(1, ge=0, description="dreams after each game (0: no dreaming)")
    T_dream: int = Field(50, ge=1, description="agent steps per dream")
    T_warmup: int = Field(20, ge=0, description="NOOP warm-up steps on ξ_0 before a dream")
    dream_init: Literal["random", "start", "real"] = Field(
        "random",
        description="ξ_0 of a dream: random (uniform in the range observed awake), start (the "
        "last game's ξ_0), real (the authors' code, SPEC §6a.1: the real env is reset and "
        "stepped T_warmup + 1 times with NOOP, the model steps on the first T_warmup of those "
        "real states, the agent is not stepped, ξ_0 = the last; these env steps are not agent "
        "interactions and are counted in metrics.csv's dream_env_steps)",
    )
    dream_reset_traces: bool = Field(
        True,
        description="F_rec, F_out ← 0 at the start of a dream (SPEC §5); false: the traces of "
        "the game just played (or of the previous dream) carry in (authors' code, SPEC §6a.2)",
    )
    dream_reset_eligibility: bool = Field(
        False,
        description="e ← 0 in both networks before every dream step, so e_t = (1 - d_m) ŝ_t "
        "(authors' code, SPEC §6a.3)",
    )
    dream_clip: bool = Field(
        True,
        description="keep dreamed ξ in the valid range: ξ ← clip(ξ + Δξ̂); false: ξ ← ξ + Δξ̂ "
        "(authors' code, SPEC §6a.4)",
    )
    n_fut: int = Field(0, ge=0, description="online planning horizon n_fut (0: no planning)")
    dream_baseline: float | None = Field(
        None,
        ge=0,
        lt=1,
        description="β_b of a reward baseline in dreams and plans: the evidence gets "
        "r̂_t - b instead of r̂_t, then b ← β_b b + (1 - β_b) r̂_t, one b per realization "
        "(starts at 0, carried across dreams and games); None: no baseline",
    )
    dream_baseline_scale: bool = Field(
        False,
        description="with dream_baseline: divide r̂_t - b by the running spread σ, "
        "σ² ← β_b σ² + (1 - β_b)(r̂_t - b)² (σ² starts at 1), i.e. (r̂_t - b)/(σ + 1e-8)",
    )
    dream_stop_out_of_play: bool = Field(
        False,
        description="a dream stops for a realization when its ball, having been in play, "
        "leaves play (Pong from RAM: ball_y <= 8 or ball_x <= 8 or >= 200); the stopped "
        "realization's later steps add no evidence (r̂ = 0, no new trace)",
    )
    dream_gate: bool = Field(
        False,
        description="a dream updates the agent only while the model's mean awake Δξ error of "
        "the last 10 games (metrics model_xi_error) is below its running median (the median "
        "of that mean over all games so far); per realization; the dream still runs",
    )
    dream_branch: int = Field(
        0,
        ge=0,
        description="short dreams branched from real states after each game: each "
        "starts at an agent step drawn uniformly among the game's, both networks replay the "
        "real inputs before it without learning, then T_branch imagined steps and an agent "
        "update (F starts at 0); 0: none",
    )
    T_branch: int = Field(15, ge=1, description="imagined agent steps of a branched dream")
    replay_updates: int = Field(
        0,
        ge=0,
        description="an equal-update control for dreaming: after each game's update (from "
        "start_learn on), this many extra agent updates, each from the game's own awake "
        "evidence G again (as a dream's update: on the dream Adam state with agent.dream_adam); "
        "no model use; 0: none",
    )
    branch_dynamics: Literal["model", "emulator"] = Field(
        "model",
        description="what moves ξ in a branched dream (the ceiling of dreaming): "
        "model (ξ ← ξ + Δξ̂, today's branch) or emulator (the real emulator restored to the "
        "game's state at the branch start and stepped on the agent's actions; a perfect "
        "model's dynamics); its steps are counted in metrics.csv's dream_sim_steps",
    )
    branch_reward: Literal["model", "emulator"] = Field(
        "model",
        description="the reward a branched dream credits: model (r̂ of the model, "
        "stepped on the branch's inputs) or emulator (the true reward as r̂ learns it: "
        "r*_t = r_trace r*_t-1 + r_t of the emulator's rewards on the same actions from the "
        "same state, r* carried from the real game at the branch start)",
    )


class Config(_Strict):
    """One condition of one experiment: B realizations of the same protocol."""

    preset: str = Field("authors", description="the preset this config started from")
    world: str = Field("pong-ram", description="world name (see `biodream worlds`)")
    world_options: dict[str, Any] = Field(default_factory=dict, description="world arguments")
    variants: dict[str, dict[str, Any]] = Field(
        default_factory=dict,
        description="variants of the user's own turned on, name -> options "
        "(biodream.register_variant; the file that registers them: --plugin FILE)",
    )
    realizations: int = Field(
        1, ge=1, le=4096, description="B: independent realizations, run as a batch"
    )
    realization_offset: int = Field(0, ge=0, le=2**31, description="index of the first realization")
    games: int = Field(2000, ge=0, description="awake games per realization")
    seed: int = Field(0, ge=0, description="root seed; streams derive from (seed, r, game)")
    device: str = Field("cpu", description="torch device: cpu, cuda, cuda:1, ...")
    dtype: Literal["float32", "float64"] = Field("float32", description="network precision")
    agent_fast: bool = Field(
        True,
        description="the agent's evidence as one matrix product per episode (an exact "
        "re-ordering); false: by the per-step online traces (slower, same numbers)",
    )
    flush_denormal: bool = Field(
        True,
        description="CPU: treat subnormal floats (< 1e-38 in float32) as 0; the Adam moments "
        "of silent synapses decay into them and slow every step ~1.6x",
    )
    record: list[int] = Field(
        default_factory=list,
        description="games whose every variable to record (with their first dream), in records/",
    )
    checkpoint_every: int = Field(50, ge=1, description="games between checkpoints")
    agent: AgentConfig = Field(default_factory=AgentConfig)
    model: ModelConfig = Field(default_factory=ModelConfig)
    adam: AdamConfig = Field(default_factory=AdamConfig)
    phases: PhaseConfig = Field(default_factory=PhaseConfig)
    inputs: InputConfig = Field(default_factory=InputConfig)

    @model_validator(mode="after")
    def _check(self) -> Config:
        if self.device.split(":")[0] not in ("cpu", "cuda", "mps"):
            raise ValueError(f"unknown device {self.device!r} (valid: cpu, cuda, cuda:N)")
        if self.agent.critic and not self.agent_fast:
            raise ValueError("agent.critic needs agent_fast=true (δ_t needs V_{t+1})")
        if self.phases.dream_noops and self.phases.dream_init != "real":
            raise ValueError("phases.dream_noops needs phases.dream_init=real")
        for name, c in (("agent", self.agent), ("model", self.model)):
            if c.substeps > 1 and c.stochastic:
                raise ValueError(f"{name}.substeps > 1 needs {name}.stochastic=false")
        return self

    def to_json(self) -> str:
        return json.dumps(self.model_dump(mode="json"), indent=2, sort_keys=True)


# --------------------------------------------------------------------------- presets

_AUTHORS: dict[str, Any] = {
    "agent": {"start_learn": 51, "update_every_episode": True},
    "model": {"zero_diag": False},
    "phases": {
        "reset_noops": 1,
        "dream_init": "real",
        "dream_reset_traces": False,
        "dream_reset_eligibility": True,
        "dream_clip": False,
    },
}
"""The authors' code column of SPEC §8 (the defaults of the classes above), their dream
procedure (SPEC §6a) and their optimizer bookkeeping (SPEC §6b: an update after every
episode, learning from the 52nd game, ξ read after one NOOP, W^M with its diagonal); the
class defaults keep the SPEC §6 dream and the bookkeeping of runs made before §6b."""

_PAPER: dict[str, Any] = {
    "agent": {"h": -4.0, "w_res": 20.0, "sigma_in": 5.0, "lam": 0.99, "alpha_rout": 0.0},
    "model": {
        "h": -4.0,
        "w_res": 20.0,
        "sigma_in": 5.0,
        "lr_W": 0.001,
        "lr_R_xi": 0.001,
        "lr_R_r": 0.001,
        "c_rec_r": 0.1,
        "r_trace": 0.0,
    },
    "adam": {"eps": 1e-8},
}
"""The paper's printed column of SPEC §8 (values it leaves out are the authors' code)."""

_CHIP_NEURON: dict[str, Any] = {
    "N": 510,
    "w_std": 0.0,
    "lr_W": 0.0,
    "in_conn": "sparse_pos",
    "in_contacts": 8,
    "in_max_mult": 4,
    "substeps": 18,
    "tau_m": 10.0,
    "tau_ro": 2.0,
}
_DYNAPSE: dict[str, Any] = {
    "agent": {
        **_CHIP_NEURON,
        "in_w": 0.02,
        "c_y": 5.0,
        "logit_max": 50.0,
        "lam": 0.998,
        "lr_R_pi": 0.004,
        "alpha_rout": 0.0,
        "R_pi_std": 0.1,
        "start_learn": 51,
        "update_every_episode": True,
        "dream_adam": False,
    },
    "model": {
        **_CHIP_NEURON,
        "in_w": 0.02,
        "c_a": 0.0,
        "lr_R_xi": 0.002,
        "lr_R_r": 0.0004,
        "r_trace": 0.5,
        "delta_clip": 30.0,
    },
    "adam": {"drop": 0.99, "drop_every": 10_000},
    "inputs": {
        "code": "population",
        "units": 10,
        "width": 20 / 255,
        "centre_lo": -10 / 255,
        "centre_hi": 229.4 / 255,
        "gain": 139.6,
        "quantum": 33.0,
        "shared_W_in": True,
    },
    "phases": {
        "T": 100,
        "T_startup": 0,
        "reset_noops": 18,
        "n_dreams": 1,
        "T_dream": 50,
        "dream_init": "real",
        "T_warmup": 0,
        "dream_noops": 17,
        "dream_reset_traces": True,
        "dream_clip": False,
    },
}
_DYNAPSE_NOTE = """
The DYNAP-SE follow-up's protocol (Blakowski et al. 2024; docs/anchors/dynapse-protocol.md),
off-chip: no recurrence, only the readouts R^π, R^ξ, R^r learn; 40 place cells
(10 per RAM variable, its centres and width on raw bytes, peak 139.6) quantized to its
generators' 33 Hz levels; fixed sparse positive input weights (8 contacts in parts of 1-4),
one draw per condition; 18 LIF steps per env step with the readout on the window's spike
counts (τ_ro = 2 env steps); an action-blind model; logits clipped at 50; the policy's Adam at
0.004, no α_rout step, every optimizer's lr × 0.99 per 10,000 of its steps; an update after
every game from game 1 on (the follow-up's from game 0: Adam's t one less) and after every
dream, evidence from the 52nd game; games and dreams from a reset + 18 NOOPs that no network
sees; one 50-step dream per game, traces reset, no clip. NOT reproduced: the chip's analog
neuron and synapse dynamics (a LIF stand-in, τ_m 10 ms, h -8, w_res 100, in_w 0.02 calibrated
so that the untrained policy's games 1-50 score as the follow-up's first block: -1.64 vs
-1.65; docs/results/dynapse/calibration), its device mismatch and noise, its generators'
regular spike trains (held analog input instead), the dreaming agent's longer count window,
and its connectivity draws."""
"""What ``dynapse`` follows and what it leaves out (``biodream presets``)."""

_DEBUG: dict[str, Any] = {
    "games": 4,
    "agent": {"N": 32, "start_learn": 1},
    "model": {"N": 32},
    "phases": {"T": 10, "T_startup": 4, "T_dream": 8, "T_warmup": 4},
}
"""Tiny networks and games for smoke tests."""

PRESETS: dict[str, dict[str, Any]] = {
    "authors": _AUTHORS,
    "paper": _PAPER,
    "dynapse": _DYNAPSE,
    "debug": _DEBUG,
}
DEFAULT_PRESET = "authors"
PRESET_NOTES: dict[str, str] = {
    "authors": "The values of the authors' code (SPEC §8), their dream (SPEC §6a) and their "
    "optimizer bookkeeping (SPEC §6b).",
    "paper": "The values printed in the paper, the rest from the authors' code, and the "
    "paper's dream (SPEC §6).",
    "dynapse": " ".join(_DYNAPSE_NOTE.split()),
    "debug": "Tiny networks and games, for smoke tests.",
}
"""One paragraph per preset (``biodream presets``)."""


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


MAIN_SETTING: dict[str, Any] = {
    "inputs": {"code": "population"},
    "agent": {"lr_W": 0.0, "start_learn": 50, "update_every_episode": False},
    "model": {"lr_W": 0.0, "zero_diag": True},
    "phases": {"n_dreams": 1, "reset_noops": 0},
}
"""The setting of the main run (``make run``; docs/results.md, panel dream-readouts): the
one that learns soonest on Pong from RAM. Population-coded inputs, fixed recurrent weights
(lr_W = 0 in both networks), one dream per game, with the optimizer bookkeeping of SPEC §6
under which it was measured (learning from game 50, an update only after an episode with
evidence, W^M without its diagonal, ξ read at the reset). Typed updates on the ``authors``
preset (``resolve("authors", updates=MAIN_SETTING)``), which is what the preset ``main``
is: the one place this setting is written (Makefile, examples/train_and_plot.py and
docs/api.md read it from here)."""

DERIVED_PRESETS: dict[str, tuple[str, dict[str, Any]]] = {"main": ("authors", MAIN_SETTING)}
"""Presets that are a setting on top of another (name → (base, updates)): a config made
from one is the base preset with the updates applied, identical to it, so it records the
base as its ``preset`` (``--preset main`` makes the config of ``--preset authors`` with
MAIN_SETTING's keys ``--set``)."""

for _name, (_base, _setting) in DERIVED_PRESETS.items():
    PRESETS[_name] = _merge(PRESETS[_base], _setting)
PRESET_NOTES["main"] = (
    "The main run's setting (make run): the authors' preset with population-coded inputs, "
    "fixed recurrent weights (agent.lr_W = model.lr_W = 0), one dream per game, "
    "agent.start_learn 50, agent.update_every_episode false, model.zero_diag true, "
    "phases.reset_noops 0 (biodream.core.config.MAIN_SETTING). Its config is the authors' "
    "preset with these keys set, and records preset authors."
)


def preset_base(name: str) -> str:
    """The preset a config made from preset ``name`` records: its base for a derived
    preset (``main``: authors), else ``name``."""
    return DERIVED_PRESETS[name][0] if name in DERIVED_PRESETS else name


def preset_updates(name: str | None) -> dict[str, Any]:
    """What derived preset ``name`` sets on its base (``{}`` for any other preset)."""
    return DERIVED_PRESETS[name][1] if name in DERIVED_PRESETS else {}


def _first_error(err: ValidationError) -> str:
    e = err.errors()[0]
    where = ".".join(str(p) for p in e["loc"]) or "config"
    msg = e["msg"]
    if e["type"] == "extra_forbidden":
        msg = "unknown parameter"
    return f"{where}: {msg} (got {e.get('input')!r})" if "input" in e else f"{where}: {msg}"


def build_config(data: dict[str, Any]) -> Config:
    """Validate a (possibly nested) dict into a :class:`Config`, raising :class:`ConfigError`."""
    try:
        return Config.model_validate(data)
    except ValidationError as err:
        raise ConfigError(_first_error(err)) from None


def parse_value(text: str) -> Any:
    """A ``--set`` value: JSON when it parses (numbers, true/false, null, lists), else a string."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _known_keys(model: type[BaseModel], prefix: str = "") -> list[str]:
    keys = []
    for name, field in model.model_fields.items():
        ann = field.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            keys += _known_keys(ann, prefix + name + ".")
        else:
            keys.append(prefix + name)
    return keys


def known_keys() -> list[str]:
    """Every dotted parameter name that ``--set`` accepts."""
    return _known_keys(Config)


def suggest_keys(key: str, valid: set[str] | list[str], n: int = 4) -> list[str]:
    """The known keys nearest to an unknown ``key``, case-insensitive, at most ``n``: the
    same key in other case (``model.lr_w``: model.lr_W), else the keys whose last part is
    the same (``lr_W``: agent.lr_W, model.lr_W), else the keys whose whole name or last
    part is near it (:func:`difflib.get_close_matches`; ``phases.n_dream``:
    phases.n_dreams), those of the key's own section first."""
    import difflib

    by_lower: dict[str, list[str]] = {}
    for k in sorted(valid):
        by_lower.setdefault(k.lower(), []).append(k)
    want = key.strip().lower()
    last = want.split(".")[-1]

    def ending(part: str) -> list[str]:
        return [k for k in sorted(valid) if k.split(".")[-1].lower() == part]

    found = by_lower.get(want, []) or ending(last)
    if not found:
        for low in difflib.get_close_matches(want, sorted(by_lower), n=n, cutoff=0.8):
            found += by_lower[low]
        parts = sorted({k.split(".")[-1].lower() for k in valid})
        for part in difflib.get_close_matches(last, parts, n=n, cutoff=0.8):
            found += ending(part)
    if "." in want:  # agent.lr_r_pi: agent's keys before the model's
        section = want.split(".")[0] + "."
        found.sort(key=lambda k: not k.lower().startswith(section))
    return list(dict.fromkeys(found))[:n]


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Apply ``key=value`` overrides with dotted keys (``model.lr_W=0.002``) to a dict."""
    data = json.loads(json.dumps(data))
    valid = set(known_keys())
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected key=value, e.g. model.lr_W=0.002")
        key, _, text = item.partition("=")
        key = key.strip()
        if key not in valid and not key.startswith(("world_options.", "variants.")):
            close = suggest_keys(key, valid)
            hint = f" (did you mean {', '.join(close)}?)" if close else " (see `biodream params`)"
            raise ConfigError(f"--set {key}: unknown parameter{hint}")
        node = data
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = parse_value(text)
    return data


def resolve(
    preset: str = DEFAULT_PRESET,
    overrides: list[str] | None = None,
    updates: dict[str, Any] | None = None,
    **fields: Any,
) -> Config:
    """Preset → explicit fields (None: not given) → ``updates`` → ``--set`` overrides,
    validated. The usual way to make a Config. ``updates``: typed values as nested dicts,
    ``{"phases": {"n_dreams": 1}}`` (what the command line's flags set), merged as they are,
    never parsed as text."""
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r} (valid: {', '.join(PRESETS)})")
    data = _merge(PRESETS[preset], {"preset": preset_base(preset)})
    cfg = _layered(data, overrides, updates, fields)
    from biodream.worlds import world_defaults  # the world registry knows which worlds are Atari

    own = {
        section: {k: v for k, v in keys.items() if not _sets_key(overrides, updates, section, k)}
        for section, keys in world_defaults(cfg.world).items()
    }
    if any(own.values()):
        cfg = _layered(_merge(data, own), overrides, updates, fields)
    return cfg


def _sets_key(
    overrides: list[str] | None, updates: dict[str, Any] | None, section: str, key: str
) -> bool:
    """Whether ``--set section.key=...`` or ``updates`` give ``section.key``."""
    if key in (updates or {}).get(section, {}):
        return True
    return any(o.partition("=")[0].strip() == f"{section}.{key}" for o in overrides or [])


def revise(
    cfg: Config,
    overrides: list[str] | None = None,
    updates: dict[str, Any] | None = None,
    **fields: Any,
) -> Config:
    """``cfg`` with fields, ``updates`` and overrides applied as :func:`resolve` applies them
    to a preset (``biodream train --resume`` checks that they change nothing)."""
    return _layered(cfg.model_dump(mode="json"), overrides, updates, fields)


def _layered(
    data: dict[str, Any],
    overrides: list[str] | None,
    updates: dict[str, Any] | None,
    fields: dict[str, Any],
) -> Config:
    data = _merge(data, {k: v for k, v in fields.items() if v is not None})
    data = _merge(data, updates or {})
    return build_config(apply_overrides(data, overrides or []))


def load_config(path: str) -> Config:
    """Read a saved ``config.json``; a broken file raises :class:`ConfigError`."""
    from biodream.run.safe_io import (  # a regular file of at most 1 MiB (no FIFO)
        RunError,
        read_text,
    )

    try:
        data = json.loads(read_text(path, 2**20))
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path}: not valid JSON ({err})") from None
    except RunError as err:
        raise ConfigError(str(err)) from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a JSON object")
    return build_config(data)

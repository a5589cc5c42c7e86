"""The paper's experiments as data: one :class:`Panel` per figure panel.

A panel names a world, its conditions (label → ``--set`` overrides on top of a preset),
how many realizations and games the paper used, which figure function draws it and what
the paper reports (``shared/EXPERIMENTS.md``). Running them is :mod:`biodream.experiments.runner`;
which trainings a run still needs is :mod:`biodream.experiments.scheduling`.

Curve panels (Fig 2C-E, 3C, 3D, Pong pixels, 4A) compare conditions over 10 realizations.
Inspection panels (Fig 1C, 1D, 2A, 2B, 3B, 4B) need one trained realization whose last
game (and the dream after it) is recorded (``record=[games-1]``); their figures read the
records.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Literal

from biodream.core.config import DEFAULT_PRESET, Config, resolve


class ExperimentError(ValueError):
    """A panel that cannot be run as asked (unknown name, a run directory in the way)."""


CURVE_PLOTS = ("curves", "final_vs_nfut", "study", "sweep")
"""Figure functions that compare conditions (these panels also get ``stats.csv``)."""
INSPECTION_PLOTS = ("perception", "dream_frames", "raster", "planning")
"""Figure functions that read the records of one trained run."""


@dataclass(frozen=True)
class PanelOptions:
    """A panel's figure and statistics options, each ``None`` (or its default) where unused.

    Read as attributes; ``options["control"]``, ``"from_run" in options`` and
    ``options.get(key, default)`` also work (a key that is ``None`` reads as absent)."""

    record: Literal["last"] | None = None
    """``"last"``: record the last game of every run (the inspection panels)."""
    ylim: tuple[float, float] | None = None
    threshold: float = 0.0
    """The reward of the interactions-to-threshold statistic (``stats.csv``)."""
    control: str | list[Any] | None = None
    """Also write ``contrasts.txt``: every condition against this label, or these
    (condition, control) pairs (:func:`biodream.experiments.curve_stats.contrasts`)."""
    first_game: int | None = None
    """The contrasts' AUC from this game (None: from the first block)."""
    secondary: list[tuple[str, str]] = field(default_factory=list)
    """(condition, control) pairs of a second, descriptive table (Holm over its own)."""
    grid: dict[str, list[Any]] | None = None
    """A sweep panel's cells: label → [row value, column value]."""
    grid_axes: list[str] | None = None
    """A sweep panel's axis names: [rows, columns]."""
    n_frames: int | None = None
    xi_index: int | None = None
    from_run: tuple[str, str] | None = None
    """(panel, condition): drawn from that finished run instead of trained (Fig 4B)."""

    @classmethod
    def of(cls, value: PanelOptions | Mapping[str, Any] | None) -> PanelOptions:
        """``value`` as options; a mapping's keys must be option names."""
        if value is None:
            return cls()
        if isinstance(value, PanelOptions):
            return value
        names = [f.name for f in fields(cls)]
        unknown = sorted(set(value) - set(names))
        if unknown:
            raise ExperimentError(
                f"unknown panel option {unknown[0]!r} (valid: {', '.join(names)})"
            )
        return cls(**value)

    def get(self, key: str, default: Any = None) -> Any:
        value = getattr(self, key) if key in self._names() else None
        return default if value is None else value

    def __getitem__(self, key: str) -> Any:
        if key not in self:
            raise KeyError(key)
        return getattr(self, key)

    def __contains__(self, key: object) -> bool:
        return key in self._names() and getattr(self, str(key)) is not None

    @classmethod
    def _names(cls) -> set[str]:
        return {f.name for f in fields(cls)}


@dataclass(frozen=True, kw_only=True)
class Panel:
    """One figure panel of the paper as an experiment."""

    name: str
    title: str
    world: str
    conditions: dict[str, list[str]]
    """Condition label → ``--set`` overrides (applied on top of the preset)."""
    realizations: int = 10
    games: int = 2000
    plot: str
    """The figure function that draws it (a key of ``biodream.experiments.figures.PLOTS``)."""
    reports: str
    """What the paper reports for this panel."""
    paper: bool = True
    """A panel of the paper (``reproduce all`` runs these); False: a study of this project."""
    preset: str | None = None
    """The preset its conditions start from when ``--preset`` is not given (None: the
    default preset, ``authors``)."""
    extra: PanelOptions = field(default_factory=PanelOptions)
    """Its figure and statistics options (a mapping of option names is taken too)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "extra", PanelOptions.of(self.extra))

    @property
    def inspection(self) -> bool:
        return self.plot in INSPECTION_PLOTS


_NO_DREAM = "phases.n_dreams=0"
_DREAM = "phases.n_dreams=1"
_PONG_Y = (-2.0, 1.0)
_INSPECT_GAMES = 300
"""Games of an inspection run: well past start_learn = 50, so dreams have happened."""


def _curves(name: str, title: str, world: str, reports: str, **fields: Any) -> Panel:
    extra = {"ylim": _PONG_Y if world.startswith("pong") else None, "threshold": 0.0}
    extra.update(fields.pop("extra", {}))
    options = PanelOptions.of(extra)
    return Panel(name=name, title=title, world=world, reports=reports, extra=options, **fields)


def _study(
    name: str,
    title: str,
    reports: str,
    conditions: dict[str, list[str]],
    control: Any = None,
    plot: str = "study",
    **extra: Any,
) -> Panel:
    """A screening study of this project: Pong from RAM, 10 x 1000 games, not a
    panel of the paper (``reproduce all`` leaves it out); its contrasts are against
    ``control`` (a label or (condition, control) pairs; default: the first condition)."""
    control = next(iter(conditions)) if control is None else control
    return _curves(
        name, title, "pong-ram", reports, conditions=conditions, games=1000, plot=plot,
        paper=False, extra={"control": control, "first_game": 50, **extra},
    )  # fmt: skip


def _inspect(name: str, title: str, world: str, plot: str, reports: str, **extra: Any) -> Panel:
    conditions = {
        "planning": {"planning": [_NO_DREAM, "phases.n_fut=4"]},
        "perception": {"awake": [_NO_DREAM]},
    }.get(plot, {"dreaming": [_DREAM]})
    return Panel(
        name=name,
        title=title,
        world=world,
        conditions=conditions,
        realizations=1,
        games=extra.pop("games", _INSPECT_GAMES),
        plot=plot,
        reports=reports,
        extra=PanelOptions.of({"record": "last", **extra}),
    )


_DREAMING_VS_NOT = {"no dreaming": [_NO_DREAM], "dreaming": [_DREAM]}
_DREAM_VARIANTS = {
    "no dreaming": [_NO_DREAM],
    "dreaming": [_DREAM],
    "reward baseline": [_DREAM, "phases.dream_baseline=0.99"],
    "reward baseline, scaled": [
        _DREAM,
        "phases.dream_baseline=0.99",
        "phases.dream_baseline_scale=true",
    ],
    **{
        f"{m} short dreams of {k}": [
            _NO_DREAM,
            f"phases.dream_branch={m}",
            f"phases.T_branch={k}",
        ]
        for m, k in ((10, 5), (3, 15))
    },
    "gated dreams": [_DREAM, "phases.dream_gate=true", "phases.dream_stop_out_of_play=true"],
    **{
        f"{n} dreams, own Adam": [f"phases.n_dreams={n}", "agent.dream_adam=true"]
        for n in (2, 4, 8)
    },
}
"""The screening of docs/dreams-that-pay.md: each variant implemented so far, the
no-dreaming control and the base learner's dream. Branched dreams: m x k = 50 or 45
imagined steps per game, about one dream's."""
_POPULATION = "inputs.code=population"
_FIXED_W = ["agent.lr_W=0", "model.lr_W=0"]
_READOUTS = {
    f"{name}{', ' if name else ''}{dreams}": [*sets, d]
    for name, sets in (
        ("", []),
        ("population code", [_POPULATION]),
        ("fixed W", _FIXED_W),
        ("population code, fixed W", [_POPULATION, *_FIXED_W]),
    )
    for dreams, d in (("no dreaming", _NO_DREAM), ("dreaming", _DREAM))
}
"""Variant 6 of docs/dreams-that-pay.md, the setting of the DYNAP-SE chip (fixed
recurrent weights, population-coded inputs, readouts learn) taken apart: each arm with and
without dreaming. The first two conditions are the screening's own controls."""
_CRITIC = "agent.critic=true"
_CRITIC_CONDITIONS = {
    "actor-critic, no dreaming": [_CRITIC, _NO_DREAM],
    "actor-critic, dreaming": [_CRITIC, _DREAM],
    "actor-critic, planning n_fut=4": [_CRITIC, _NO_DREAM, "phases.n_fut=4"],
}
"""Variant 4 of docs/dreams-that-pay.md: the critic's imagined advantages in dreams and plans,
against the same actor-critic with no model use."""
_DREAM_ONLY_PG = ["agent.learn_awake=false", _DREAM]

_BRANCHED = _DREAM_VARIANTS["10 short dreams of 5"]
_EMU_XI, _EMU_R = "phases.branch_dynamics=emulator", "phases.branch_reward=emulator"
CEILING_REFERENCE = "10 short dreams of 5"
"""The learned model's branched dreams: dynamics and reward of the model (the best of the
``dream-variants`` screening)."""
_CEILING = {
    "(a) no model use": [_NO_DREAM],
    "(b) 10 equal updates": [_NO_DREAM, "phases.replay_updates=10"],
    CEILING_REFERENCE: _BRANCHED,
    "ceiling: emulator dynamics, model reward": [*_BRANCHED, _EMU_XI],
    "ceiling: model dynamics, true reward": [*_BRANCHED, _EMU_R],
    "ceiling: emulator dynamics, true reward": [*_BRANCHED, _EMU_XI, _EMU_R],
}
"""The screening of the ceiling of dreaming (``ceiling-screening``): the branched dreams (10 of 5
steps) with dynamics {learned model, emulator} x reward {model's r̂, true r*}, the reference
(both of the model), (a) no model use and (b) 10 equal updates from the real game's evidence."""
_CEILING_PAIRS = [(c, "(a) no model use") for c in list(_CEILING)[1:]] + [
    (c, CEILING_REFERENCE) for c in _CEILING if c.startswith("ceiling")
]

LR_FACTORS = (0.5, 1.0, 2.0, 4.0)
"""The learner sweep (``learner-sweep``): the agent's Adam learning rates (lr_W and lr_R_pi
together) as multiples of the preset's."""
REPLAYS = (0, 1, 3, 10)
"""The learner sweep: extra updates per game from the real game's own evidence."""


_UNUSED_MODEL = "model.freeze_after=0"
"""A learner without a model use does not train the world model it never reads: the agent's
numbers are those of the same run with a learning model (tests/test_ceiling_panels.py), in
about half the time (docs/results/ceiling-confirm/PROTOCOL.md, "Changes")."""


def _lr_sets(factor: float) -> list[str]:
    """The agent's two Adam learning rates at ``factor`` × the authors preset's."""
    agent = resolve("authors").agent
    if factor == 1:
        return []
    return [f"agent.lr_W={agent.lr_W * factor!r}", f"agent.lr_R_pi={agent.lr_R_pi * factor!r}"]


def _learner(factor: float, replays: int) -> list[str]:
    """No model use at lr ``factor`` with ``replays`` extra updates per game."""
    replay = [f"phases.replay_updates={replays}"] if replays else []
    return [_NO_DREAM, *_lr_sets(factor), *replay, _UNUSED_MODEL]


_SWEEP_GRID = {f"lr x{f:g}, {n} replays": (f, n) for f in LR_FACTORS for n in REPLAYS}
_SWEEP = {label: _learner(f, n) for label, (f, n) in _SWEEP_GRID.items()}
"""The learner sweep, the best learner without a model: lr x {0.5, 1, 2, 4} x replay_updates
{0, 1, 3, 10}, no dreaming, the unused world model frozen; "lr x1, 0 replays" is (a), the
learner as it is."""

CONFIRM_OFFSET = 100
"""The first realization of the confirmation: 100-129 were never used in screening (0-9)."""


def confirmation(
    *variants: tuple[str, Sequence[str], int], control: Sequence[str] = (_NO_DREAM,)
) -> Panel:
    """The pre-registered confirmation of the screened variants (docs/dreams-that-pay.md):
    realizations 100-129 x 2000 games of each ``(label, sets, updates)`` against (a) the
    same learner without dreaming or planning (``control``: it must repeat the learner's own
    options, e.g. the critic or the population code) and (b) its equal-update control,
    ``control`` plus ``updates`` extra agent updates per game from the real game's evidence
    (``phases.replay_updates``; on the dream Adam state when the variant's dreams have one);
    contrasts on the AUC from game 50, one-sided, Holm over every (variant, control) pair.
    The controls are listed before their variant, (a) first."""
    if not variants:
        raise ValueError("confirmation: no variant to confirm")
    offset = f"realization_offset={CONFIRM_OFFSET}"
    a = "(a) no model use"
    conditions: dict[str, list[str]] = {a: [*control, offset]}
    pairs: list[tuple[str, str]] = []
    for variant, sets, updates in variants:
        b = f"(b) {updates} equal update{'s' if updates > 1 else ''}"
        if b in conditions:
            b = f"{b}, as {variant}"
        own_adam = [s for s in sets if s.startswith("agent.dream_adam=")]
        conditions[b] = [*control, *own_adam, f"phases.replay_updates={updates}", offset]
        conditions[variant] = [*sets, offset]
        pairs += [(variant, a), (variant, b)]
    names = " and ".join(v for v, _, _ in variants)
    return _curves(
        "dream-confirm",
        f"Dream confirmation: {names} vs no model use and equal updates "
        "(Pong RAM, realizations 100-129, 2000 games)",
        "pong-ram",
        "- (pre-registered: pays when the AUC shift >= 0.2, Holm p < 0.05 against (a) and (b))",
        conditions=conditions,
        realizations=30,
        plot="study",
        paper=False,
        extra={"control": pairs, "first_game": 50, "threshold": -0.5},
    )


_FIG4A_EQUAL = "no dreaming, 1 equal update"
_FIG4A_REGISTERED = ("dreaming", "planning n_fut=1", "planning n_fut=8")
"""Fig 4A's conditions contrasted with no dreaming in docs/results/fig4a/PROTOCOL.md."""

_SLOW_LR = "agent.lr_R_pi=0.002"
_DYNAPSE_CONDITIONS = {
    "no dreaming": [_NO_DREAM],
    "dreaming": [_DREAM],
    "no dreaming, 1 equal update": [_NO_DREAM, "phases.replay_updates=1"],
    "no dreaming, lr 0.002": [_NO_DREAM, _SLOW_LR],
    "dreaming, lr 0.002": [_DREAM, _SLOW_LR],
}
"""The DYNAP-SE follow-up's protocol (``--preset dynapse``, docs/results/dynapse/): its two
conditions at its committed policy lr 0.004, the equal-updates control it lacked (one extra
update per game from the real game's own evidence), and the lr-matched pair at the 0.002 its
config notes "for dreaming" (which lr its runs used cannot be told from its files)."""
_DYNAPSE_PAIRS = [
    ("dreaming", "no dreaming"),
    ("dreaming", "no dreaming, 1 equal update"),
    ("no dreaming, 1 equal update", "no dreaming"),
    ("dreaming, lr 0.002", "no dreaming, lr 0.002"),
    ("dreaming, lr 0.002", "no dreaming"),
]

DYNAPSE_OFFSET = 300
"""The first realization of ``dynapse-confirm``: 300-329, never used before."""
DYNAPSE_LRS = {"0.004": [], "0.002": [_SLOW_LR]}
"""The policy's Adam lr the DYNAP-SE confirmation may run at: the follow-up's committed 0.004,
or the 0.002 its config notes "for dreaming" (docs/results/dynapse-confirm/PROTOCOL.md says
which the screening picks)."""


DYNAPSE_LR = "0.002"
"""The policy lr the DYNAP-SE confirmation runs at, picked by the protocol's rule from the
screening (docs/results/dynapse/screening.txt): "dreaming, lr 0.002" averaged -0.411 over the
40 blocks, nearer the follow-up's dreaming (-0.145) than "dreaming" at 0.004 (-0.587)."""


def dynapse_confirmation(lr: str) -> Panel:
    """The DYNAP-SE protocol's pre-registered confirmation
    (docs/results/dynapse-confirm/PROTOCOL.md): ``--preset dynapse``, realizations 300-329 x
    2000 games, at the policy lr ``lr`` (a key of :data:`DYNAPSE_LRS`) for all three
    conditions: dreaming, no dreaming, and no dreaming with one equal update per game.
    Primary: dreaming against each of the other two (one-sided, Holm over the two)."""
    if lr not in DYNAPSE_LRS:
        raise ValueError(f"dynapse_confirmation: lr {lr!r} (valid: {', '.join(DYNAPSE_LRS)})")
    sets = [*DYNAPSE_LRS[lr], f"realization_offset={DYNAPSE_OFFSET}"]
    conditions = {
        "dreaming": [_DREAM, *sets],
        "no dreaming, 1 equal update": [_NO_DREAM, "phases.replay_updates=1", *sets],
        "no dreaming": [_NO_DREAM, *sets],
    }
    pairs = [("dreaming", "no dreaming, 1 equal update"), ("dreaming", "no dreaming")]
    return _curves(
        "dynapse-confirm",
        f"DYNAP-SE confirmation: the protocol's dreaming vs equal updates and no "
        f"dreaming (policy lr {lr}; Pong RAM, realizations 300-329, 2000 games)",
        "pong-ram",
        "- (pre-registered: dreaming pays when its AUC shift >= 0.2, Holm p < 0.05 against "
        "the equal-updates control)",
        conditions=conditions,
        realizations=30,
        plot="study",
        paper=False,
        preset="dynapse",
        extra={"control": pairs, "first_game": 50, "threshold": 0.0},
    )


CEILING_OFFSET = 200
"""The first realization of ``ceiling-confirm``: 200-229, never used before (screening
0-9, ``dream-confirm`` 100-129)."""
CEILING_BEST = "ceiling: emulator dynamics, true reward"
"""The screening's best ceiling condition (docs/results/ceiling-confirm/PROTOCOL.md,
"Chosen": AUC -0.788, the largest of the three that use the emulator)."""
LEARNER_BEST = "lr x4, 1 replays"
"""Control (c), the learner sweep's best cell (AUC -0.532 of 16;
docs/results/learner-sweep/choose_c.py)."""


def ceiling_confirmation(
    ceiling: tuple[str, Sequence[str]], learner: tuple[str, Sequence[str]]
) -> Panel:
    """The ceiling's pre-registered confirmation (docs/results/ceiling-confirm/PROTOCOL.md),
    once the screening has chosen: realizations 200-229 x 2000 games of the learned model's
    branched dreams (10 of 5), (b) 10 equal updates, (c) the best tuned learner without a
    model (``learner``: a label and sets of the ``learner-sweep`` panel) and the best
    ceiling condition (``ceiling``: a label and sets of ``ceiling-screening``). The primary
    contrasts are the ceiling against (b) and against (c) (one-sided, Holm over them); where
    (c) is (b) itself (the sweep's best is lr x1 with 10 replays) it runs once, as (b)."""
    offset = f"realization_offset={CEILING_OFFSET}"
    b = "(b) 10 equal updates"
    b_sets = [*_CEILING[b], _UNUSED_MODEL]  # no model use: its model frozen, as the sweep's
    conditions = {
        CEILING_REFERENCE: [*_BRANCHED, offset],
        b: [*b_sets, offset],
    }
    c = f"(c) best learner: {learner[0]}"
    same_as_b = resolve("authors", list(learner[1])) == resolve("authors", b_sets)
    if not same_as_b:
        conditions[c] = [*learner[1], offset]
    variant = ceiling[0]
    conditions[variant] = [*ceiling[1], offset]
    pairs = [(variant, b)] + ([] if same_as_b else [(variant, c)])
    return _curves(
        "ceiling-confirm",
        f"Ceiling confirmation: {variant} vs (b) and (c) (Pong RAM, realizations 200-229, "
        "2000 games)",
        "pong-ram",
        "- (pre-registered: the ceiling pays when its AUC shift >= 0.2, Holm p < 0.05 "
        "against (b) and (c))",
        conditions=conditions,
        realizations=30,
        plot="study",
        paper=False,
        extra={"control": pairs, "first_game": 50, "threshold": -0.5},
    )


FAIR_FAMILIES = ("no model", "learned dreams", "ceiling")
"""The fair screening's three families, each over the agent's Adam learning rate
(docs/results/fair-screening/PROTOCOL.md): no model use with replay updates, the learned
model's branched dreams (10 of 5), and the same dreams in the emulator with the true reward."""
FAIR_LRS = {
    "no model": (1.0, 2.0, 4.0, 8.0, 16.0),
    "learned dreams": (0.5, 1.0, 2.0, 4.0, 8.0),
    "ceiling": (0.5, 1.0, 2.0, 4.0, 8.0),
}
"""Each family's lr factors (× the preset's lr_W and lr_R_pi), the protocol's grid plus the
extensions its edge rule asked for (PROTOCOL.md, "Edges")."""
FAIR_REPLAYS = (0, 1, 3)
"""The no-model family's extra updates per game from the real game's own evidence."""


def _fair_cells() -> dict[str, tuple[list[str], list[Any]]]:
    """Label → (sets, [lr factor, grid column]) of every fair-screening cell."""
    cells: dict[str, tuple[list[str], list[Any]]] = {}
    for f in FAIR_LRS["no model"]:
        for n in FAIR_REPLAYS:
            column = f"no model, {n} replay{'' if n == 1 else 's'}"
            cells[f"no model: lr x{f:g}, {n} replays"] = (_learner(f, n), [f, column])
    dreams = {"learned dreams": _BRANCHED, "ceiling": [*_BRANCHED, _EMU_XI, _EMU_R]}
    for family, sets in dreams.items():
        for f in FAIR_LRS[family]:
            cells[f"{family}: lr x{f:g}"] = ([*sets, *_lr_sets(f)], [f, family])
    return cells


def fair_screening() -> Panel:
    """The fair screening (docs/results/fair-screening/PROTOCOL.md): realizations 0-9 x 1000
    games of the three families of :data:`FAIR_FAMILIES` over :data:`FAIR_LRS`; the
    figure is the grid of mean AUCs from game 50, the families side by side."""
    cells = _fair_cells()
    return _study(
        "fair-screening",
        "Fair screening: the agent's Adam lr tuned alike for no model use, the learned "
        "model's dreams and the ceiling (Pong RAM, 1000 games)",
        "- (this project: the best cell of each family is confirmed on fresh realizations)",
        {label: sets for label, (sets, _) in cells.items()},
        control="no model: lr x1, 0 replays",
        plot="sweep",
        grid={label: cell for label, (_, cell) in cells.items()},
        grid_axes=["agent Adam lr (x preset)", "family"],
    )


def dream_only(variant: str, sets: Sequence[str]) -> Panel:
    """Fig 2D with a confirmed variant (docs/dreams-that-pay.md, after the confirmation): the
    policy gradient only in dreams (awake, only the model learns), the variant's dreams
    against the paper's one dream; 10 realizations x 2000 games. Registered once a variant
    pays (name ``fig2d-variant``)."""
    return _curves(
        "fig2d-variant",
        f"Fig 2D with {variant}: policy gradient only during dreams",
        "pong-ram",
        "- (the paper: the agent still learns to win)",
        conditions={
            "dreaming, no awake policy gradient": _DREAM_ONLY_PG,
            f"{variant}, no awake policy gradient": [*sets, "agent.learn_awake=false"],
        },
        plot="curves",
        paper=False,
        extra={"control": "dreaming, no awake policy gradient", "first_game": 50},
    )


PANELS: dict[str, Panel] = {
    p.name: p
    for p in [
        _inspect(
            "fig1c",
            "Fig 1C: one frame of the world as the network perceives it",
            "pong-ram",
            "perception",
            "-",
            games=1,
        ),
        _inspect(
            "fig1d",
            "Fig 1D: a frame drawn from the model's predicted world state in a dream",
            "pong-ram",
            "dream_frames",
            "dreams look like imperfect Pong",
            n_frames=1,
        ),
        _inspect(
            "fig2a",
            "Fig 2A: three consecutive frames reconstructed during a dream",
            "pong-ram",
            "dream_frames",
            "dreams look like imperfect Pong",
            n_frames=3,
        ),
        _inspect(
            "fig2b",
            "Fig 2B: spikes of agent and model in one dream; policy and predicted paddle y",
            "pong-ram",
            "raster",
            "the predicted paddle y follows the policy (goes up when p(UP) is high)",
            xi_index=2,
        ),
        _curves(
            "fig2c",
            "Fig 2C: Pong (RAM), with vs without dreaming",
            "pong-ram",
            "dreaming learns markedly faster: fewer interactions to a good reward",
            conditions=_DREAMING_VS_NOT,
            plot="curves",
        ),
        _curves(
            "fig2d",
            "Fig 2D: policy gradient only during dreams (awake: only the model learns)",
            "pong-ram",
            "the agent still learns to win",
            conditions={"dreaming, no awake policy gradient": _DREAM_ONLY_PG},
            plot="curves",
        ),
        _curves(
            "fig2e",
            "Fig 2E: as 2D, the model stops learning after 40 x 5000 interactions",
            "pong-ram",
            "the policy stops improving after the freeze",
            conditions={
                "dreaming, no awake policy gradient, model frozen": [
                    *_DREAM_ONLY_PG,
                    "model.freeze_after=200000",
                ]
            },
            games=4000,
            plot="curves",
        ),
        _inspect(
            "fig3b",
            "Fig 3B: a real world variable and the n_fut-step predictions made along it",
            "pong-ram",
            "planning",
            "predictions track the real future",
        ),
        _curves(
            "fig3c",
            "Fig 3C: planning (n_fut = 1) vs no planning",
            "pong-ram",
            "planning learns faster",
            conditions={
                "no planning": [_NO_DREAM, "phases.n_fut=0"],
                "planning n_fut=1": [_NO_DREAM, "phases.n_fut=1"],
            },
            plot="curves",
        ),
        _curves(
            "fig3d",
            "Fig 3D: final reward vs planning horizon n_fut, dreaming as reference",
            "pong-ram",
            "planning and dreaming comparable",
            conditions={
                **{f"planning n_fut={n}": [_NO_DREAM, f"phases.n_fut={n}"] for n in (1, 2, 4, 8)},
                "dreaming": [_DREAM, "phases.n_fut=0"],
            },
            plot="final_vs_nfut",
        ),
        _curves(
            "pong-pixels",
            "Pong from pixels (random projection, D = 4), with vs without dreaming",
            "pong-pixels",
            "results comparable to Fig 2C",
            conditions=_DREAMING_VS_NOT,
            plot="curves",
        ),
        _curves(
            "fig4a",
            "Fig 4A: Boxing from pixels (autoencoder, D = 36): none vs dreaming vs planning",
            "boxing-pixels",
            "dreaming improves reward and sample efficiency",
            conditions={
                "no dreaming": [_NO_DREAM, "phases.n_fut=0"],
                "dreaming": [_DREAM, "phases.n_fut=0"],
                "planning n_fut=1": [_NO_DREAM, "phases.n_fut=1"],
                "planning n_fut=8": [_NO_DREAM, "phases.n_fut=8"],
                _FIG4A_EQUAL: [_NO_DREAM, "phases.n_fut=0", "phases.replay_updates=1"],
            },
            plot="curves",
            # the caption: "as a function of number of planning steps": the two ends of Fig
            # 3D's n_fut = 1, 2, 4, 8. Contrasts against no dreaming, pre-registered in
            # docs/results/fig4a/PROTOCOL.md (Holm over its three); the equal-updates
            # control (one extra update per game from the real game's evidence, as many as
            # one dream's) in a secondary, descriptive table
            extra={
                "control": [(c, "no dreaming") for c in _FIG4A_REGISTERED],
                "secondary": [("dreaming", _FIG4A_EQUAL), (_FIG4A_EQUAL, "no dreaming")],
                "first_game": 50,
            },
        ),
        _study(
            "dream-variants",
            "Dream screening: variants of dreaming vs no dreaming (Pong RAM, 1000 games)",
            "- (pre-registered: a variant is selected when its mean AUC shift over "
            "no dreaming is > 0.1)",
            _DREAM_VARIANTS,
        ),
        _study(
            "dream-readouts",
            "Dream readouts: population code and fixed W, with and without dreaming",
            "- (follow-up on DYNAP-SE: dreaming ahead with fixed W and population inputs)",
            _READOUTS,
            control=[(k, k.replace("dreaming", "no dreaming")) for k in _READOUTS if "no" not in k],
        ),
        _study(
            "dream-critic",
            "Dream critic: actor-critic with imagined advantages vs no model use",
            "- (pre-registered: docs/dreams-that-pay.md)",
            _CRITIC_CONDITIONS,
        ),
        _curves(
            "dynapse",
            "The DYNAP-SE follow-up's protocol off-chip, with its equal-updates "
            "control (Pong RAM, 2000 games)",
            "pong-ram",
            "- (the follow-up, on chip: dreaming AUC -0.15 +- 0.19 vs no dreaming -0.74 +- "
            "0.16 over its 40 blocks, p = 0.014; no equal-updates control)",
            conditions=_DYNAPSE_CONDITIONS,
            plot="study",
            paper=False,
            preset="dynapse",
            extra={"control": _DYNAPSE_PAIRS, "first_game": 50, "threshold": 0.0},
        ),
        _study(
            "ceiling-screening",
            "Ceiling screening: branched dreams in the learned model and in the emulator "
            "(Pong RAM, 1000 games)",
            "- (is the model the bottleneck? an instrument: the emulator's steps are "
            "counted in dream_sim_steps, they are not free)",
            _CEILING,
            control=_CEILING_PAIRS,
        ),
        _study(
            "learner-sweep",
            "Learner sweep: agent Adam lr x replay updates, no model use (Pong RAM, 1000 games)",
            "- (the best AUC is control (c) of the ceiling's confirmation)",
            _SWEEP,
            control="lr x1, 0 replays",
            plot="sweep",
            grid={label: list(v) for label, v in _SWEEP_GRID.items()},
            grid_axes=["agent Adam lr (x preset)", "replay updates per game"],
        ),
        fair_screening(),
        dynapse_confirmation(DYNAPSE_LR),  # docs/results/dynapse-confirm/PROTOCOL.md
        ceiling_confirmation(  # the screening's choices, docs/results/ceiling-confirm
            (CEILING_BEST, _CEILING[CEILING_BEST]), (LEARNER_BEST, _SWEEP[LEARNER_BEST])
        ),
        confirmation(  # the screening's selection, docs/dreams-that-pay.md
            ("10 short dreams of 5", _DREAM_VARIANTS["10 short dreams of 5"], 10),
            ("reward baseline", _DREAM_VARIANTS["reward baseline"], 1),
        ),
        _inspect(
            "fig4b",
            "Fig 4B: three real Boxing frames (top), three decoded from a dream (bottom)",
            "boxing-pixels",
            "dream_frames",
            "dreams resemble Boxing",
            n_frames=3,
            from_run=("fig4a", "dreaming"),  # drawn from its trained run where there is one
        ),
    ]
}
"""Every panel of ``shared/EXPERIMENTS.md``, by name."""

BUILTIN_PANELS = frozenset(PANELS)
"""The names of the panels biodream defines (a user's panel may not take one)."""


def get_panel(name: str) -> Panel:
    try:
        return PANELS[name]
    except KeyError:
        raise ExperimentError(
            f"unknown panel {name!r} (valid: {', '.join(PANELS)}; see `biodream list`)"
        ) from None


def select_conditions(
    panels: Sequence[Panel], only: Sequence[str] = (), skip: Sequence[str] = ()
) -> list[Panel]:
    """``panels`` with only the conditions named in ``only`` (all if empty), in the order
    ``only`` names them (so ``--order listed`` runs them so), and none of ``skip`` (labels
    or their slugs); a panel left without conditions is dropped. A name that matches no
    condition of any panel raises :class:`ExperimentError`."""
    known = {n for p in panels for label in p.conditions for n in (label, slug(label))}
    only, skip = _rejoin(only, known), _rejoin(skip, known)
    unknown = [n for n in [*only, *skip] if n not in known]
    if unknown:
        valid = ", ".join(dict.fromkeys(slug(lb) for p in panels for lb in p.conditions))
        raise ExperimentError(f"no condition {unknown[0]!r} in these panels (valid: {valid})")

    def keep(label: str) -> bool:
        names = {label, slug(label)}
        return (not only or bool(names & set(only))) and not names & set(skip)

    def rank(label: str) -> int:
        return min((i for i, n in enumerate(only) if n in (label, slug(label))), default=0)

    out = []
    for p in panels:
        kept = sorted((k for k in p.conditions if keep(k)), key=rank)  # stable: all if no only
        conditions = {k: p.conditions[k] for k in kept}
        if conditions:
            same = list(conditions) == list(p.conditions)  # order included
            out.append(p if same else replace(p, conditions=conditions))
    return out


def _rejoin(names: Sequence[str], known: set[str]) -> list[str]:
    """Names split at commas, put back together where a label has commas of its own
    (``"ceiling: emulator dynamics, true reward"``): the longest run of consecutive pieces
    that joins into a known label, else the piece alone."""
    out, i = [], 0
    while i < len(names):
        for j in range(len(names), i, -1):
            if ", ".join(names[i:j]) in known or j == i + 1:
                out.append(", ".join(names[i:j]))
                i = j
                break
    return out


def slug(label: str) -> str:
    """A condition label as a directory name: ``"planning n_fut=1"`` → ``planning-n-fut-1``."""
    return re.sub(r"[^a-z0-9]+", "-", label.lower()).strip("-") or "run"


def condition_dirs(panel: Panel, out: Path) -> dict[str, Path]:
    """Condition label → its run directory under ``out``."""
    return {label: Path(out) / slug(label) for label in panel.conditions}


def condition_config(
    panel: Panel,
    label: str,
    realizations: int | None = None,
    games: int | None = None,
    preset: str | None = None,
    extra_overrides: Sequence[str] = (),
    device: str = "cpu",
    updates: Mapping[str, Any] | None = None,
) -> Config:
    """The :class:`Config` one condition of a panel runs with (``preset`` None: the panel's,
    else the default preset): the preset, then ``updates`` (typed values as nested dicts,
    what ``reproduce --seed/--dtype`` set; no panel's own sets touch them), then the
    condition's sets, then ``extra_overrides`` (``--set``)."""
    preset = preset or panel.preset or DEFAULT_PRESET
    n_games = panel.games if games is None else games
    overrides = list(panel.conditions[label])
    if panel.extra.record == "last":
        overrides.append(f"record=[{max(n_games - 1, 0)}]")
    overrides += list(extra_overrides)
    return resolve(
        preset,
        overrides,
        updates=dict(updates) if updates else None,
        world=panel.world,
        realizations=panel.realizations if realizations is None else realizations,
        games=n_games,
        device=device,
    )


LIST_WIDTH = 100
"""Line width of ``biodream list``."""


def panels_data() -> list[dict[str, Any]]:
    """Every panel as plain data (``biodream list --json``)."""
    return [
        {
            "panel": p.name,
            "title": p.title,
            "world": p.world,
            "realizations": p.realizations,
            "games": p.games,
            "paper": p.paper,
            "conditions": {k: list(v) for k, v in p.conditions.items()},
            "reports": p.reports,
        }
        for p in PANELS.values()
    ]


def list_panels(width: int = LIST_WIDTH) -> str:
    """Every panel, for ``biodream list``: a header line (panel, world, runs), then its
    conditions and what the paper reports, wrapped to ``width`` characters."""
    import textwrap

    w = max(len(p.name) for p in PANELS.values())
    lines = []
    for p in PANELS.values():
        runs = f"{len(p.conditions)} x {p.realizations} x {p.games} games"
        lines.append(f"{p.name:{w}s}  {p.world}  {runs}")
        for what, text in (("conditions", " | ".join(p.conditions)), ("paper", p.reports)):
            lines += textwrap.wrap(
                text,
                width,
                initial_indent=f"{'':{w}s}  {what}: ",
                subsequent_indent=" " * (w + 4),
                break_on_hyphens=False,
            )
    return "\n".join(lines)

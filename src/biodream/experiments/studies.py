"""This project's studies, declared beside each other: the screenings, their picks, the
realization offsets of their confirmations (each confirmation uses realizations nothing else
used), and the panels they register. The data, the protocols and the report scripts are in
``docs/results/<study>/``; what they found is in ``docs/results.md``."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from biodream.core.config import resolve
from biodream.experiments.panels import (
    DREAM,
    DREAM_ONLY_PG,
    NO_DREAM,
    Panel,
    curves_panel,
    study_panel,
)

_DREAM_VARIANTS = {
    "no dreaming": [NO_DREAM],
    "dreaming": [DREAM],
    "reward baseline": [DREAM, "phases.dream_baseline=0.99"],
    "reward baseline, scaled": [
        DREAM,
        "phases.dream_baseline=0.99",
        "phases.dream_baseline_scale=true",
    ],
    **{
        f"{m} short dreams of {k}": [
            NO_DREAM,
            f"phases.dream_branch={m}",
            f"phases.T_branch={k}",
        ]
        for m, k in ((10, 5), (3, 15))
    },
    "gated dreams": [DREAM, "phases.dream_gate=true", "phases.dream_stop_out_of_play=true"],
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
    for dreams, d in (("no dreaming", NO_DREAM), ("dreaming", DREAM))
}
"""Variant 6 of docs/dreams-that-pay.md, the setting of the DYNAP-SE chip (fixed
recurrent weights, population-coded inputs, readouts learn) taken apart: each arm with and
without dreaming. The first two conditions are the screening's own controls."""
_CRITIC = "agent.critic=true"
_CRITIC_CONDITIONS = {
    "actor-critic, no dreaming": [_CRITIC, NO_DREAM],
    "actor-critic, dreaming": [_CRITIC, DREAM],
    "actor-critic, planning n_fut=4": [_CRITIC, NO_DREAM, "phases.n_fut=4"],
}
"""Variant 4 of docs/dreams-that-pay.md: the critic's imagined advantages in dreams and plans,
against the same actor-critic with no model use."""

_BRANCHED = _DREAM_VARIANTS["10 short dreams of 5"]
_EMU_XI, _EMU_R = "phases.branch_dynamics=emulator", "phases.branch_reward=emulator"
CEILING_REFERENCE = "10 short dreams of 5"
"""The learned model's branched dreams: dynamics and reward of the model (the best of the
``dream-variants`` screening)."""
_CEILING = {
    "(a) no model use": [NO_DREAM],
    "(b) 10 equal updates": [NO_DREAM, "phases.replay_updates=10"],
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
numbers are those of the same run with a learning model
(tests/experiments/test_ceiling_panels.py), in about half the time
(docs/results/ceiling-confirm/PROTOCOL.md, "Changes")."""


def _lr_sets(factor: float) -> list[str]:
    """The agent's two Adam learning rates at ``factor`` × the authors preset's."""
    agent = resolve("authors").agent
    if factor == 1:
        return []
    return [f"agent.lr_W={agent.lr_W * factor!r}", f"agent.lr_R_pi={agent.lr_R_pi * factor!r}"]


def _learner(factor: float, replays: int) -> list[str]:
    """No model use at lr ``factor`` with ``replays`` extra updates per game."""
    replay = [f"phases.replay_updates={replays}"] if replays else []
    return [NO_DREAM, *_lr_sets(factor), *replay, _UNUSED_MODEL]


_SWEEP_GRID = {f"lr x{f:g}, {n} replays": (f, n) for f in LR_FACTORS for n in REPLAYS}
_SWEEP = {label: _learner(f, n) for label, (f, n) in _SWEEP_GRID.items()}
"""The learner sweep, the best learner without a model: lr x {0.5, 1, 2, 4} x replay_updates
{0, 1, 3, 10}, no dreaming, the unused world model frozen; "lr x1, 0 replays" is (a), the
learner as it is."""

CONFIRM_OFFSET = 100
"""The first realization of the confirmation: 100-129 were never used in screening (0-9)."""


def confirmation(
    *variants: tuple[str, Sequence[str], int], control: Sequence[str] = (NO_DREAM,)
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
    return curves_panel(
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


_SLOW_LR = "agent.lr_R_pi=0.002"
_DYNAPSE_CONDITIONS = {
    "no dreaming": [NO_DREAM],
    "dreaming": [DREAM],
    "no dreaming, 1 equal update": [NO_DREAM, "phases.replay_updates=1"],
    "no dreaming, lr 0.002": [NO_DREAM, _SLOW_LR],
    "dreaming, lr 0.002": [DREAM, _SLOW_LR],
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
        "dreaming": [DREAM, *sets],
        "no dreaming, 1 equal update": [NO_DREAM, "phases.replay_updates=1", *sets],
        "no dreaming": [NO_DREAM, *sets],
    }
    pairs = [("dreaming", "no dreaming, 1 equal update"), ("dreaming", "no dreaming")]
    return curves_panel(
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
    return curves_panel(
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
    return study_panel(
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
    return curves_panel(
        "fig2d-variant",
        f"Fig 2D with {variant}: policy gradient only during dreams",
        "pong-ram",
        "- (the paper: the agent still learns to win)",
        conditions={
            "dreaming, no awake policy gradient": DREAM_ONLY_PG,
            f"{variant}, no awake policy gradient": [*sets, "agent.learn_awake=false"],
        },
        plot="curves",
        paper=False,
        extra={"control": "dreaming, no awake policy gradient", "first_game": 50},
    )


STUDIES: tuple[Panel, ...] = (
    study_panel(
        "dream-variants",
        "Dream screening: variants of dreaming vs no dreaming (Pong RAM, 1000 games)",
        "- (pre-registered: a variant is selected when its mean AUC shift over "
        "no dreaming is > 0.1)",
        _DREAM_VARIANTS,
    ),
    study_panel(
        "dream-readouts",
        "Dream readouts: population code and fixed W, with and without dreaming",
        "- (follow-up on DYNAP-SE: dreaming ahead with fixed W and population inputs)",
        _READOUTS,
        control=[(k, k.replace("dreaming", "no dreaming")) for k in _READOUTS if "no" not in k],
    ),
    study_panel(
        "dream-critic",
        "Dream critic: actor-critic with imagined advantages vs no model use",
        "- (pre-registered: docs/dreams-that-pay.md)",
        _CRITIC_CONDITIONS,
    ),
    curves_panel(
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
    study_panel(
        "ceiling-screening",
        "Ceiling screening: branched dreams in the learned model and in the emulator "
        "(Pong RAM, 1000 games)",
        "- (is the model the bottleneck? an instrument: the emulator's steps are "
        "counted in dream_sim_steps, they are not free)",
        _CEILING,
        control=_CEILING_PAIRS,
    ),
    study_panel(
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
)
"""This project's study panels (not in ``reproduce all``)."""

"""Panels as data: what a :class:`Panel` is, the builders the declarations use, and the
config of a condition.

A panel names a world, its conditions (label → ``--set`` overrides on top of a preset),
how many realizations and games it runs, which figure function draws it and what the paper
reports (``shared/EXPERIMENTS.md``). The paper's panels are declared in
:mod:`biodream.experiments.paper`, this project's studies in
:mod:`biodream.experiments.studies`, and every panel biodream knows is in
:mod:`biodream.experiments.registry`. Running them is :mod:`biodream.experiments.runner`;
which trainings a run still needs is :mod:`biodream.experiments.scheduling`.

Curve panels compare conditions over realizations. Inspection panels need one trained
realization whose last game (and the dream after it) is recorded (``record=[games-1]``);
their figures read the records.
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


NO_DREAM = "phases.n_dreams=0"
"""The override of a condition without dreams."""
DREAM = "phases.n_dreams=1"
"""The override of a condition with the paper's one dream per game."""
DREAMING_VS_NOT = {"no dreaming": [NO_DREAM], "dreaming": [DREAM]}
"""Fig 2C's two conditions (also Pong from pixels')."""
DREAM_ONLY_PG = ["agent.learn_awake=false", DREAM]
"""The policy gradient only in dreams: awake, only the world model learns (Fig 2D)."""
_PONG_Y = (-2.0, 1.0)
_INSPECT_GAMES = 300
"""Games of an inspection run: well past start_learn = 50, so dreams have happened."""


def curves_panel(name: str, title: str, world: str, reports: str, **fields: Any) -> Panel:
    extra = {"ylim": _PONG_Y if world.startswith("pong") else None, "threshold": 0.0}
    extra.update(fields.pop("extra", {}))
    options = PanelOptions.of(extra)
    return Panel(name=name, title=title, world=world, reports=reports, extra=options, **fields)


def study_panel(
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
    return curves_panel(
        name, title, "pong-ram", reports, conditions=conditions, games=1000, plot=plot,
        paper=False, extra={"control": control, "first_game": 50, **extra},
    )  # fmt: skip


def inspection_panel(
    name: str, title: str, world: str, plot: str, reports: str, **extra: Any
) -> Panel:
    conditions = {
        "planning": {"planning": [NO_DREAM, "phases.n_fut=4"]},
        "perception": {"awake": [NO_DREAM]},
    }.get(plot, {"dreaming": [DREAM]})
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

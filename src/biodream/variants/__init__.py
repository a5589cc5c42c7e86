"""Research variants beside the paper's phases (issues 15, 25): one module and one config key
each, behind the hooks of :mod:`biodream.hooks` that the phases call.

A new variant is one module here with a ``make(system)`` that returns its
:class:`~biodream.hooks.Variant` (None when its config key is off), and its name in
:data:`MODULES`; the order of :data:`MODULES` is the order in which hooks run.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..hooks import Variants
from . import baseline, branch, critic, dream_adam, emulator, gate, replay, sleep_replay, stop

if TYPE_CHECKING:
    from ..phases import System

MODULES = (replay, critic, dream_adam, gate, baseline, stop, branch, emulator, sleep_replay)
"""The variants, in the order their hooks run (an awake game's extra updates: replay, then
the critic, then the gate's note of the game; the model's sleep replay last, after the gate
has read the game's own model error)."""


def build(system: System) -> Variants:
    """The variants that ``system.cfg`` turns on."""
    return Variants([v for m in MODULES if (v := m.make(system)) is not None])

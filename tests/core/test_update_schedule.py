"""One update schedule (phases.update_schedule): what the agent's learning does around a
game, read by awake, dream, branched dreams and planning."""

from __future__ import annotations

from biodream.core.config import resolve
from biodream.core.phases import update_schedule


def test_before_and_after_start_learn():
    cfg = resolve("authors", ["phases.n_dreams=1", "phases.n_fut=2"])
    before, after = (
        update_schedule(cfg.agent.start_learn - 1, cfg),
        update_schedule(cfg.agent.start_learn, cfg),
    )
    assert not before.learning and not before.awake_pg and not before.dream_pg
    assert before.n_fut == 0 and after.n_fut == 2
    assert after.learning and after.awake_pg and after.dream_pg
    # the authors' bookkeeping (SPEC 6b.1): dreams from game 0, steps on G = 0
    assert before.dreams and before.empty_step


def test_switches_of_the_config():
    cfg = resolve("authors", ["agent.learn_awake=false", "agent.start_learn=0"])
    s = update_schedule(0, cfg)
    assert s.learning and not s.awake_pg and s.dream_pg
    cfg = resolve("authors", ["agent.learn_dream=false", "agent.start_learn=0"])
    s = update_schedule(0, cfg)
    assert s.awake_pg and not s.dream_pg and not s.plan_pg and not s.inherit
    cfg = resolve("paper", ["phases.n_dreams=0", "agent.update_every_episode=false"])
    s = update_schedule(0, cfg)
    assert not s.dreams and not s.empty_step

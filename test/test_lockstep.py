"""The lockstep protocol's decisions (core.lockstep), without ROS."""

from __future__ import annotations

from unicycle_tracking.core.lockstep import (
    Answer, PlantSteps, Resent, Tick, Watch, clock_tick, resent_answer)
from unicycle_tracking.core.sim.pure import step_time_ns

DT = 0.01


def plant(steps: int = 2, now: float = 0.0) -> PlantSteps:
    return PlantSteps(DT, steps, retry=0.5, watch_period=0.05, now=now)


def started(steps: int = 2) -> PlantSteps:
    p = plant(steps)
    assert p.watch(0.05, lambda: True) == Watch('start')
    p.sent(0.05)
    return p


def test_the_plant_starts_once_its_peers_are_ready() -> None:
    p = plant()
    asked: list[bool] = []

    def ready() -> bool:
        asked.append(True)
        return len(asked) > 1

    assert p.watch(0.05, ready) == Watch('wait') and not p.started
    assert p.watch(0.10, ready) == Watch('start') and p.started
    p.sent(0.10)
    assert p.watch(0.15, ready) == Watch('wait') and len(asked) == 2  # asked before start only


def test_an_unanswered_step_is_resent_after_the_retry() -> None:
    p = started()
    now = 0.05
    while now < 0.55:
        now += 0.05
        action = p.watch(now, lambda: True)
        if action.action == 'resend':
            break
        assert action == Watch('wait')
    assert action.action == 'resend' and action.waited > 0.5 and p.resent == 1
    p.sent(now)
    assert p.watch(now + 0.05, lambda: True) == Watch('wait')


def test_a_stalled_watch_resends_nothing() -> None:
    p = started()
    # 1 s since the last watch (> 4 periods): this process was stalled; wait one more call.
    assert p.watch(1.05, lambda: True) == Watch('wait') and p.resent == 0
    assert p.watch(1.10, lambda: True).action == 'resend' and p.resent == 1


def test_a_stalled_watch_still_starts_and_a_finished_plant_waits() -> None:
    p = plant()
    assert p.watch(10.0, lambda: True) == Watch('start')
    p.finished = True
    assert p.watch(20.0, lambda: True) == Watch('wait')


def test_answers_are_judged_by_their_stamp() -> None:
    p = plant()
    assert p.judge(0) is Answer.IGNORED  # not started
    p = started(steps=2)
    assert p.judge(step_time_ns(1, DT)) is Answer.REJECTED  # never sent
    assert p.judge(0) is Answer.STEP and p.advance() and p.k == 1
    assert p.stamp_ns == step_time_ns(1, DT) == 10_000_000
    assert p.judge(0) is Answer.LATE and p.late == 1  # the answer to a re-sent step 0
    assert p.judge(None) is Answer.STEP  # a plain Twist answers any step
    assert p.advance() and p.k == 2
    assert p.judge(step_time_ns(2, DT)) is Answer.STEP
    assert not p.advance() and p.finished and p.k == 2  # the last step's answer finishes
    assert p.judge(step_time_ns(2, DT)) is Answer.IGNORED


def test_the_controller_answers_a_resent_step_again() -> None:
    assert resent_answer(5, 5, active=True, stamped=True) is Resent.REPEAT
    assert resent_answer(5, 5, active=True, stamped=False) is Resent.NONE
    assert resent_answer(5, 4, active=True, stamped=True) is Resent.COMPUTE
    assert resent_answer(5, None, active=True, stamped=False) is Resent.COMPUTE
    assert resent_answer(5, 5, active=False, stamped=True) is Resent.NONE
    assert resent_answer(5, None, active=False, stamped=True) is Resent.NONE


def test_clock_ticks_answered_already_are_skipped() -> None:
    assert clock_tick(0, None) is Tick.NEW
    assert clock_tick(10, 0) is Tick.NEW
    assert clock_tick(10, 10) is Tick.REPEAT
    assert clock_tick(5, 10) is Tick.BACK

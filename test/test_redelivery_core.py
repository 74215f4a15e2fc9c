"""Re-delivered trajectories (core.trajectory.redelivery) without ROS.

test_redelivery.py tests the node.
"""

from __future__ import annotations

from unicycle_tracking.core.trajectory.redelivery import Redeliveries


def test_a_copy_within_the_window_is_a_redelivery_with_the_first_answer() -> None:
    copies: Redeliveries[str] = Redeliveries(10.0, keep=8)
    assert copies.repeat_of('k1', 100.0) is None  # the first copy: a new goal
    copies.begin(1, 'k1')
    assert copies.key(1) == 'k1' and copies.key(2) == ''
    assert copies.answer('k1') is None
    assert copies.repeat_of('k1', 102.5) == 2.5  # no answer yet: nothing to say again
    copies.answered(1, 'accepted')
    assert copies.answer('k1') == 'accepted'
    # The window runs from the last copy: 9 s after the second one still repeats.
    assert copies.repeat_of('k1', 111.5) == 9.0
    assert copies.repeat_of('k1', 121.5) is None  # 10 s after: a new goal
    copies.answered(7, 'unknown goal: kept nowhere')
    assert copies.answer('k1') == 'accepted'


def test_the_tables_keep_the_newest_entries() -> None:
    copies: Redeliveries[str] = Redeliveries(10.0, keep=2)
    for goal_id, key in enumerate(('a', 'b', 'c', 'd'), start=1):
        assert copies.repeat_of(key, float(goal_id)) is None
        copies.begin(goal_id, key)
        copies.answered(goal_id, key.upper())
    assert [copies.key(i) for i in range(1, 5)] == ['', '', 'c', 'd']
    # The copies are trimmed on a new goal, after it is noted: 'a' and 'b' are forgotten.
    assert copies.answer('a') is None and copies.answer('d') == 'D'
    assert copies.repeat_of('a', 5.0) is None

"""Which node `run`'s lockstep watchdog names, from what it has seen (unit test, no DDS).

core.run_diagnosis.stall_reason reads the last /clock stamp and the controller's last
/diagnostics (the stamps it has reached). Each case is one way a step can stall; the node
named is the one whose message is missing, decided by hand from the lockstep protocol
(the plant publishes /clock and odom, the generator answers /clock with the reference, the
controller answers with the command stamped like the odometry).
"""

from __future__ import annotations

from unicycle_tracking.core.run_diagnosis import DIAGNOSTICS_FRESH, ControllerStatus, stall_reason

STEP = 10_000_000  # 0.01 s


def controller(age: float = 0.0, **stamps: int | str) -> ControllerStatus:
    """Return the controller's status as the watcher keeps it: age, values, message."""
    values = {'active': 'True', 'odom_stamp': '-1', 'reference_stamp': '-1',
              'command_stamp': '-1'}
    values.update({k: str(v) for k, v in stamps.items()})
    return ControllerStatus(age, values, 'OK')


def reason(clock_ns: int | None, status: ControllerStatus | None) -> str:
    return stall_reason(clock_ns, 3.0, status)


def test_no_clock_ever_seen_names_the_plant() -> None:
    # The plant logged 'lockstep: starting' and stopped before its first /clock: the
    # controller has nothing, which must not be read as 'the generator did not answer'.
    assert 'kinematic_plant did not step on: it published no /clock' in reason(
        None, controller())


def test_an_answered_step_names_the_plant() -> None:
    text = reason(5 * STEP, controller(odom_stamp=5 * STEP, reference_stamp=5 * STEP,
                                       command_stamp=5 * STEP))
    assert 'kinematic_plant did not step on: the controller answered' in text
    assert 'lockstep stalled at t = 0.050 s' in text
    assert '(no new step for 3.0 s)' in text


def test_a_missing_reference_names_the_generator() -> None:
    text = reason(5 * STEP, controller(odom_stamp=5 * STEP, reference_stamp=4 * STEP,
                                       command_stamp=4 * STEP))
    assert 'reference_generator did not answer' in text


def test_missing_odometry_names_the_plant_and_a_deactivated_controller_itself() -> None:
    assert 'kinematic_plant did not step on: no odometry' in reason(
        5 * STEP, controller(odom_stamp=4 * STEP, reference_stamp=5 * STEP,
                             command_stamp=4 * STEP))
    assert 'tracking_controller did not answer: it is not active' in reason(
        5 * STEP, controller(odom_stamp=5 * STEP, reference_stamp=5 * STEP,
                             command_stamp=4 * STEP, active='False'))


def test_dropped_odometry_names_the_controller_with_its_drops() -> None:
    text = reason(5 * STEP, controller(odom_stamp=4 * STEP, reference_stamp=5 * STEP,
                                       command_stamp=4 * STEP, **{'dropped_odom:stale': 2,
                                                                  'dropped_reference:future': 0}))
    assert text.endswith('tracking_controller did not answer: it accepted no odometry for this '
                         'step (its status: OK; dropped: odom:stale 2)')


def test_a_silent_or_stale_controller_is_named() -> None:
    assert reason(5 * STEP, None).endswith(
        'tracking_controller did not answer and published no /diagnostics')
    assert 'not responding: no /diagnostics for 3.5 s' in reason(
        5 * STEP, controller(DIAGNOSTICS_FRESH + 1.0, odom_stamp=5 * STEP))
    # Everything in for this step and no command: the controller itself.
    assert reason(5 * STEP, controller(odom_stamp=5 * STEP, reference_stamp=5 * STEP,
                                       command_stamp=4 * STEP)).endswith(
        'tracking_controller did not answer (its status: OK)')

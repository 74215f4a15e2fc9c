"""Fault suite: lockstep through a paused peer. Re-sent steps are identical and counted.

A node stopped (SIGSTOP) for longer than `lockstep_retry` makes the plant re-send its step.
The run must still be the pure simulation step for step, every topic must hold each step
once plus exactly the re-sends its publisher reported, the reference generator must never
publish a sample twice, and the controller must not report the repeats as dropped input.

Two lengths of stop, because Fast DDS treats them differently. Its shared-memory transport
declares a port dead when the port's listener has not moved for about a second (the
watchdog of `healthy_check_timeout_ms`, 1000 ms, in every process that writes to it). The
messages queued in a dead port are lost, and the reliable protocol repairs them at the
writer's next periodic heartbeat. Measured here with two bare rclpy processes
(docs/time_and_alignment.md): after a stop of 1.5 s or 3 s the first delivery came
2.2-2.3 s after SIGCONT in 3 of 9 trials, and at once otherwise. A stop of 0.8 s stays
below the watchdog, so the re-sends, not the transport's repair, bring the run back. The
stop of 2 s proves that the stack survives the repair too, with a stall timeout above it.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
import re
import signal
import time

import numpy as np
import pytest

pytest.importorskip('rclpy')

from unicycle_tracking.core.params.scenario import load_scenario  # noqa: E402
from unicycle_tracking.core.sim.pure import simulate_sampled  # noqa: E402

from helpers.streams import check_stream, logged_count, step_stamps  # noqa: E402
from test_run import (  # noqa: E402,F401  (run_factory is a fixture)
    odom_content, read_bag, run_factory, stamp_ns, wait_for)

pytestmark = pytest.mark.ros

DURATION = 20.0
DT_NS = 10_000_000


def scenario(tmp_path: Path, retry: float = 0.1) -> Path:
    """straight_test1 with a short lockstep_retry, so that a pause forces several re-sends."""
    source = load_scenario('straight_test1').source
    text = Path(source).read_text()
    assert '    dt: 0.01\n' in text
    path = tmp_path / 'retry.yaml'
    path.write_text(text.replace('    dt: 0.01\n', f'    dt: 0.01\n    lockstep_retry: {retry}\n'))
    return path


# (stop s, lockstep_retry s): below the SHM watchdog, re-sent every 0.1 s; above it, with
# a stall timeout of 5 x 1.5 s = 7.5 s over the 3 s stop and the 2.3 s repair. The long
# stop is twice the retry: with 2 s, make stress saw no re-send in 2 runs of 6 (likely the
# stop began before the plant's first step went out; "lockstep: starting" comes before it).
SHORT, LONG = (0.8, 0.1), (3.0, 1.5)


@pytest.mark.parametrize('paused,cmd_type,stop', [
    ('tracking_controller', 'twist_stamped', SHORT),
    ('reference_generator', 'twist_stamped', SHORT),
    ('tracking_controller', 'twist', SHORT),
    ('reference_generator', 'twist_stamped', LONG),
], ids=['controller-stamped', 'generator-stamped', 'controller-twist', 'generator-long-stop'])
def test_a_paused_peer_forces_identical_resends_that_are_counted(
        run_factory: object,  # noqa: F811 (the fixture imported above)
        tmp_path: Path, paused: str, cmd_type: str, stop: tuple[float, float]) -> None:
    pause, retry = stop
    path = scenario(tmp_path, retry)
    run = run_factory(str(path), '--duration', str(DURATION),  # type: ignore[operator]
                      '--cmd-vel-type', cmd_type)
    assert wait_for(run.started, 60.0), run.output()
    pid = run.child(paused)
    os.kill(pid, signal.SIGSTOP)
    stopped_at = time.time()
    try:
        time.sleep(pause)  # the fault itself: the peer does not answer for pause seconds
    finally:
        os.kill(pid, signal.SIGCONT)
    assert run.proc.wait(timeout=120) == 0, run.output()
    text = run.output()
    # The stop must fall inside the stepping, or there is nothing to re-send: 2000 steps
    # take 1-8 s here, far longer than the test's poll of the plant's log.
    finished = re.search(r'\[(\d+\.\d+)\] \[kinematic_plant\]: lockstep: finished',
                         run.log('kinematic_plant').read_text())
    assert finished and float(finished.group(1)) > stopped_at + pause, (
        f'the run stepped to its end before the stop at {stopped_at:.3f}: {finished}')
    steps = round(DURATION / 0.01) + 1
    stamps = step_stamps(steps, DT_NS)
    resent = logged_count(run.log('kinematic_plant'),
                          rf'finished at step {steps - 1} \((\d+) re-sent')
    # The pause forces re-sends: pause / (retry + the plant's 0.05 s watch period) of them
    # on an idle machine, but how many fall inside it depends on when the plant's process
    # runs (its watch skips a period after its own stall, so as not to call a queued answer
    # missing); make stress once saw a single one. What is asserted below is what a re-send
    # must not do, however many there were.
    assert resent >= 1, resent
    answered = logged_count(run.log('tracking_controller'),
                            r'\((\d+) re-sent steps answered again\)')
    bag = read_bag(run.bag())
    check_stream('/clock', [(stamp_ns(m.clock), ()) for _, m in bag['/clock']], stamps, resent)
    check_stream('/odom', [(stamp_ns(m.header.stamp), odom_content(m)) for _, m in bag['/odom']],
                 stamps, resent)
    # The generator skipped every /clock stamp it had answered: no sample twice.
    for topic in ('/reference', '/reference/accel', '/tracking/error'):
        check_stream(topic, [(stamp_ns(m.header.stamp), repr(m)) for _, m in bag[topic]],
                     stamps, 0)
    cmds = [m for _, m in bag['/cmd_vel']]
    if cmd_type == 'twist_stamped':
        # The controller answered re-sent steps again with the command it had sent.
        assert answered <= resent
        check_stream('/cmd_vel', [(stamp_ns(m.header.stamp), (m.twist.linear.x,
                                                               m.twist.angular.z))
                                  for m in cmds[:-1]], stamps, answered)
    else:
        # A plain Twist cannot be told apart from the next step's answer: never sent twice.
        assert answered == 0
        assert len(cmds) == steps + 1
    # Re-sends are not dropped input: the controller reported none, and no WARN for it.
    for _, msg in bag['/diagnostics']:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if 'dropped' in values:
                assert values['dropped'] == '0', values
                assert 'dropped' not in status.message, status.message
    assert 'controller reported 0 dropped inputs' in text, text
    assert f'{steps} of {steps} steps recorded, 0 missed, {resent} re-sent' in text, text
    # And the run is still the pure sampled-data simulation, step for step.
    sc = load_scenario(path, duration=DURATION)
    pure = simulate_sampled(sc.profile, sc.gains, sc.start, dt=sc.dt, duration=sc.duration)
    by_stamp = {stamp_ns(m.header.stamp): m for _, m in bag['/odom']}
    x = np.array([by_stamp[k].pose.pose.position.x for k in sorted(by_stamp)])
    y = np.array([by_stamp[k].pose.pose.position.y for k in sorted(by_stamp)])
    assert np.max(np.hypot(x - pure.x, y - pure.y)) < 1e-9


def test_a_step_sent_before_activation_is_answered_on_activation() -> None:
    # In one process: the plant starts while the controller is still inactive, so step 0
    # waits. Activation answers it at once (lockstep_retry is far longer than the test),
    # and the run is the pure simulation with nothing dropped and nothing re-sent.
    from helpers.ros import scenario_args

    from unicycle_tracking.ros.runner import NodeStack, private_context

    from unicycle_tracking.nodes.kinematic_plant import KinematicPlant
    from unicycle_tracking.nodes.reference_generator import ReferenceGenerator
    from unicycle_tracking.nodes.tracking_controller import TrackingController

    args = scenario_args('straight_test1', 'duration:=1.0', 'lockstep_retry:=100.0')
    with private_context() as ctx:
        plant = KinematicPlant(context=ctx, cli_args=args)
        controller = TrackingController(context=ctx, cli_args=args)
        generator = ReferenceGenerator(context=ctx, cli_args=args)
        stack = NodeStack(ctx, [generator, controller, plant])
        try:
            assert stack.spin_until(lambda: plant.lockstep.started
                                    and controller.core.odom is not None
                                    and len(controller.core.references) == 1, 30.0)
            stack.spin_for(0.3)
            assert plant.lockstep.k == 0 and controller.commands == 0  # inactive: no answer yet
            controller.trigger_configure()
            controller.trigger_activate()
            assert stack.spin_until(lambda: plant.lockstep.finished, 30.0), plant.lockstep.k
            assert plant.lockstep.resent == 0 and controller.core.resent == 0
            assert controller.core.dropped_total == 0 and generator.resent == 0
            sc = load_scenario('straight_test1', duration=1.0)
            pure = simulate_sampled(sc.profile, sc.gains, sc.start, dt=sc.dt,
                                    duration=sc.duration)
            assert math.hypot(plant.x - pure.x[-1], plant.y - pure.y[-1]) < 1e-9
        finally:
            stack.close()


STALLS = {
    'reference_generator': 'reference_generator did not answer',
    'tracking_controller': 'tracking_controller did not answer (not responding',
    'kinematic_plant': 'kinematic_plant did not step on',
}


@pytest.mark.parametrize('hung', sorted(STALLS))
def test_a_hung_node_stops_the_run_naming_it(
        run_factory: object,  # noqa: F811 (the fixture imported above)
        tmp_path: Path, hung: str) -> None:
    # A node that stops answering (SIGSTOP: alive, silent) stalls sim time. Within the
    # watchdog's time (5 re-send periods, at least 3 s) plus the ordered stop, run exits 1
    # naming that node, stops every process (the stopped one too) and closes the bag.
    run = run_factory(str(scenario(tmp_path)), '--duration', '600')  # type: ignore[operator]
    assert wait_for(run.started, 60.0), run.output()
    os.kill(run.child(hung), signal.SIGSTOP)
    stopped_at = time.monotonic()
    assert run.proc.wait(timeout=60) == 1, run.output()
    elapsed = time.monotonic() - stopped_at
    text = run.output()
    assert 'error: lockstep stalled at t = ' in text, text
    assert STALLS[hung] in text, text
    # The watchdog counts from the last step, a few ms before the SIGSTOP at most.
    assert 2.5 <= elapsed < 3.0 + 30.0, elapsed
    assert (run.bag() / 'metadata.yaml').exists()  # the recorder closed the bag


def test_a_controller_that_never_answers_stops_the_run(
        run_factory: object,  # noqa: F811 (the fixture imported above)
        tmp_path: Path) -> None:
    # The controller is alive but deactivated mid-run (as `ros2 lifecycle set` would).
    from lifecycle_msgs.msg import State, Transition
    from lifecycle_msgs.srv import ChangeState, GetState
    import rclpy

    from unicycle_tracking.ros.runner import NodeStack, private_context

    run = run_factory(str(scenario(tmp_path)), '--duration', '600')  # type: ignore[operator]
    assert wait_for(run.started, 60.0), run.output()
    with private_context() as ctx:
        node = rclpy.create_node('lifecycle_client', context=ctx)
        stack = NodeStack(ctx, [node])
        try:
            change = node.create_client(ChangeState, '/tracking_controller/change_state')
            get = node.create_client(GetState, '/tracking_controller/get_state')
            assert stack.spin_until(lambda: change.service_is_ready()
                                    and get.service_is_ready(), 30.0)

            def call(client: object, request: object) -> object:
                # A response can be lost (see run.watch.activation): re-ask.
                future = client.call_async(request)  # type: ignore[attr-defined]
                if stack.spin_until(future.done, 3.0):
                    return future.result()
                client.remove_pending_request(future)  # type: ignore[attr-defined]
                return None

            deadline = time.monotonic() + 60.0
            while True:
                assert time.monotonic() < deadline, 'could not deactivate the controller'
                state = call(get, GetState.Request())
                if state is None:
                    continue
                if state.current_state.id != State.PRIMARY_STATE_ACTIVE:  # type: ignore
                    break
                call(change, ChangeState.Request(
                    transition=Transition(id=Transition.TRANSITION_DEACTIVATE)))
        finally:
            stack.close()
    assert run.proc.wait(timeout=60) == 1, run.output()
    text = run.output()
    assert 'tracking_controller did not answer: it is not active' in text, text

"""Fault suite: crashes. A bad lifecycle transition is refused; start-up errors are one line."""

from __future__ import annotations

from collections.abc import Iterator
import math
import os
from pathlib import Path
import signal
import subprocess
import time

import pytest

from helpers.runs import RunProcess, wait_for
from helpers.ros import collect, scenario_args

from geometry_msgs.msg import AccelStamped, TwistStamped  # noqa: E402
from lifecycle_msgs.msg import State, Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState, GetState  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
import rclpy  # noqa: E402

from unicycle_tracking.core.law.cascade import cascade_law, tracking_error  # noqa: E402
from unicycle_tracking.core.params.scenario import load_scenario  # noqa: E402
from unicycle_tracking.ros.conversions import ns_to_time, time_to_ns  # noqa: E402
from unicycle_tracking.ros.qos import control_qos  # noqa: E402
from unicycle_tracking.ros.runner import NodeStack, private_context  # noqa: E402
from unicycle_tracking.run.domain import DOMAIN_RANGE, LEASE_ENV, DomainLease  # noqa: E402
from unicycle_tracking.run.launch import LauncherError, find_executable  # noqa: E402

pytestmark = pytest.mark.ros


def executable(name: str) -> Path:
    try:
        return find_executable(name)
    except LauncherError as exc:
        pytest.fail(f'{exc} (run the tests through `make test`)')


@pytest.fixture
def controller(tmp_path: Path) -> Iterator[subprocess.Popen[bytes]]:
    log = (tmp_path / 'tracking_controller.log').open('wb')
    proc = subprocess.Popen(
        [str(executable('tracking_controller')), '--ros-args', *scenario_args('curvilinear')[1:]],
        stdout=log, stderr=subprocess.STDOUT, env=os.environ.copy(), start_new_session=True)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        log.close()


def _pose(msg: Odometry, stamp_ns: int, x: float, y: float, theta: float) -> Odometry:
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = 'odom'
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    msg.pose.pose.orientation.z = math.sin(theta / 2)
    msg.pose.pose.orientation.w = math.cos(theta / 2)
    return msg


def test_an_invalid_transition_is_refused_and_the_controller_keeps_controlling(
        controller: subprocess.Popen[bytes], tmp_path: Path) -> None:
    scenario = load_scenario('curvilinear')
    qos = control_qos('lockstep')
    with private_context() as ctx:
        node = rclpy.create_node('lifecycle_client', context=ctx)
        stack = NodeStack(ctx, [node])
        change = node.create_client(ChangeState, '/tracking_controller/change_state')
        get = node.create_client(GetState, '/tracking_controller/get_state')
        ref_pub = node.create_publisher(Odometry, 'reference', qos)
        accel_pub = node.create_publisher(AccelStamped, 'reference/accel', qos)
        odom_pub = node.create_publisher(Odometry, 'odom', qos)
        cmds: list[TwistStamped] = []
        collect(node, TwistStamped, 'cmd_vel', cmds)

        def call(client: object, request: object) -> object:
            future = client.call_async(request)  # type: ignore[attr-defined]
            assert stack.spin_until(future.done, 15.0), 'no answer from the controller'
            return future.result()

        def transition(tid: int) -> bool:
            request = ChangeState.Request(transition=Transition(id=tid))
            return bool(call(change, request).success)  # type: ignore[attr-defined]

        def state() -> int:
            # The first call can lose its response (the server answers only a client whose
            # response reader it has matched, which a stalled process may not have yet):
            # ask again. Transitions are not re-sent; a state() call comes before the first.
            deadline = time.monotonic() + 30.0
            while True:
                future = get.call_async(GetState.Request())
                if stack.spin_until(future.done, 2.0):
                    return int(future.result().current_state.id)  # type: ignore[union-attr]
                get.remove_pending_request(future)
                assert time.monotonic() < deadline, 'no answer from get_state in 30 s'


        def controls(k: int) -> TwistStamped:
            """Send the reference and the odometry of step k; return the command for it."""
            stamp = k * round(scenario.dt * 1e9)
            ref = scenario.profile.sample(k * scenario.dt)
            msg = _pose(Odometry(), stamp, ref.x, ref.y, ref.theta)
            msg.twist.twist.linear.x, msg.twist.twist.angular.z = ref.v, ref.omega
            accel = AccelStamped()
            accel.header.stamp = ns_to_time(stamp)
            accel.accel.linear.x, accel.accel.angular.z = ref.dv, ref.domega
            start = scenario.start
            ref_pub.publish(msg)
            accel_pub.publish(accel)
            odom_pub.publish(_pose(Odometry(), stamp, start.x, start.y, start.theta))
            assert stack.spin_until(
                lambda: any(time_to_ns(c.header.stamp) == stamp for c in cmds), 15.0), \
                f'no command for step {k}'
            cmd = next(c for c in cmds if time_to_ns(c.header.stamp) == stamp)
            # The law's own answer for that error (same odometry pose every step).
            e = tracking_error(start.x, start.y, start.theta, ref.x, ref.y, ref.theta)
            law = cascade_law(*e, ref.v, ref.omega, ref.dv, ref.domega,
                              scenario.gains.k_e, scenario.gains.k_mu)
            assert cmd.twist.linear.x == pytest.approx(law.v, abs=1e-12)
            assert cmd.twist.angular.z == pytest.approx(law.omega, abs=1e-12)
            return cmd

        try:
            assert stack.spin_until(lambda: change.service_is_ready() and get.service_is_ready()
                                    and odom_pub.get_subscription_count() > 0
                                    and ref_pub.get_subscription_count() > 0
                                    and accel_pub.get_subscription_count() > 0, 30.0)
            assert state() == State.PRIMARY_STATE_UNCONFIGURED
            assert transition(Transition.TRANSITION_ACTIVATE) is False  # still unconfigured
            assert controller.poll() is None and state() == State.PRIMARY_STATE_UNCONFIGURED
            assert transition(Transition.TRANSITION_CONFIGURE) is True
            assert transition(Transition.TRANSITION_ACTIVATE) is True
            assert state() == State.PRIMARY_STATE_ACTIVE
            controls(1)
            assert transition(Transition.TRANSITION_ACTIVATE) is False  # already active
            assert transition(Transition.TRANSITION_CONFIGURE) is False
            assert controller.poll() is None and state() == State.PRIMARY_STATE_ACTIVE
            controls(2)  # still alive and controlling
            stack.spin_for(0.5)
            assert controller.poll() is None
        finally:
            stack.close()
    log = (tmp_path / 'tracking_controller.log').read_text()
    assert 'refused lifecycle transition id 3 in state unconfigured' in log, log
    assert 'refused lifecycle transition id 3 in state active' in log, log
    assert 'Traceback' not in log, log


NODES = ('tracking_controller', 'reference_generator', 'kinematic_plant')


@pytest.mark.parametrize('override, nodes', [
    ('gains.k_e:=-1.0', ('tracking_controller',)),  # only the controller has gains
    ('dt:=0.0', NODES),
])
def test_a_bad_parameter_stops_a_node_with_one_line(override: str, nodes: tuple[str, ...]
                                                    ) -> None:
    name = override.partition(':=')[0]
    for exe in nodes:
        done = subprocess.run(
            [str(executable(exe)), *scenario_args('curvilinear', override)],
            capture_output=True, text=True, timeout=60, env=os.environ.copy(), check=False)
        assert done.returncode != 0, (exe, done.stdout, done.stderr)
        assert 'Traceback' not in done.stdout + done.stderr, (exe, done.stderr)
        errors = [line for line in done.stderr.splitlines() if line.strip()]
        assert len(errors) == 1, (exe, done.stderr)
        assert errors[0].startswith(f'error: node {exe}: {name}: '), (exe, errors[0])


def test_two_runs_on_one_exported_domain_the_second_is_refused_naming_the_first(
        tmp_path: Path) -> None:
    # A domain outside the leased range (so no automatic lease takes it), free right now.
    domain = next(d for d in range(233 - 1, DOMAIN_RANGE.stop, -1) if _free(d))
    env = {k: v for k, v in os.environ.items() if k != LEASE_ENV}
    env['ROS_DOMAIN_ID'] = str(domain)
    first = RunProcess(tmp_path / 'a.out', ['curvilinear', '--duration', '20',
                                            '--bag-dir', str(tmp_path / 'a')], env)
    try:
        assert wait_for(lambda: DomainLease.holder(domain).startswith(f'pid {first.proc.pid}:')
                        or first.proc.poll() is not None, 60.0), first.output()
        assert first.proc.poll() is None, first.output()
        second = RunProcess(tmp_path / 'b.out', ['curvilinear', '--duration', '1',
                                                 '--bag-dir', str(tmp_path / 'b')], env)
        try:
            assert second.proc.wait(timeout=60) == 2, second.output()
            lines = second.output().strip().splitlines()
            assert len(lines) == 1, lines
            assert lines[0].startswith(f'error: ROS_DOMAIN_ID={domain} is in use by another '
                                       f'run on this host (pid {first.proc.pid}: ')
            assert not (tmp_path / 'b').exists()  # it started nothing
        finally:
            second.close()
        assert first.proc.poll() is None, 'the first run ended before the second was refused'
        # The first run is unaffected: it completes, its bag summarised.
        assert first.proc.wait(timeout=180) == 0, first.output()
        text = first.output()
        assert 'summary of' in text and 'error:' not in text, text
        assert 'lockstep: 2001 of 2001 steps recorded' in text, text
    finally:
        first.close()


def _free(domain: int) -> bool:
    lease = DomainLease.try_take(domain)
    if lease is None:
        return False
    lease.release()
    return True

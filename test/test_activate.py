"""`unicycle-tracking activate` against a real tracking_controller process, and its errors."""

from __future__ import annotations

import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time
from typing import Any

import pytest

pytest.importorskip('rclpy')

from lifecycle_msgs.msg import State  # noqa: E402
from lifecycle_msgs.srv import GetState  # noqa: E402
import rclpy  # noqa: E402
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn  # noqa: E402

from unicycle_tracking.core.params.scenario import resolve_scenario_path  # noqa: E402
from unicycle_tracking.ros.runner import NodeStack, private_context  # noqa: E402
from unicycle_tracking.run.launch import LauncherError, find_executable  # noqa: E402

pytestmark = pytest.mark.ros


def command() -> list[str]:
    exe = shutil.which('unicycle-tracking')
    return [exe] if exe else [sys.executable, '-m', 'unicycle_tracking.cli']


def state_of(stack: NodeStack, client: Any) -> int:
    assert stack.spin_until(client.service_is_ready, 30.0)
    # A response can be lost: the server answers only a client whose response reader it has
    # matched (rmw_fastrtps), which a stalled server process may not have yet. Ask again.
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:
        future = client.call_async(GetState.Request())
        if stack.spin_until(future.done, 2.0):
            return int(future.result().current_state.id)
        client.remove_pending_request(future)
    raise AssertionError('no answer from get_state in 30 s')


def test_activate_a_real_controller_process(tmp_path: Path) -> None:
    try:
        exe = find_executable('tracking_controller')
    except LauncherError as exc:
        pytest.fail(f'{exc} (run the tests through `make test`)')
    log = (tmp_path / 'controller.log').open('wb')
    # Started at the same moment as activate: activate has to wait for it to appear.
    controller = subprocess.Popen(
        [str(exe), '--ros-args', '--params-file', str(resolve_scenario_path('real_base'))],
        stdout=log, stderr=subprocess.STDOUT, env=os.environ.copy(), start_new_session=True)
    try:
        started = time.monotonic()
        run = subprocess.run([*command(), 'activate', '--timeout', '60'], capture_output=True,
                             text=True, timeout=120)
        assert run.returncode == 0, run.stdout + run.stderr
        assert run.stdout.startswith('/tracking_controller: active (configured and activated'), \
            run.stdout
        print(f'activated in {time.monotonic() - started:.1f} s: {run.stdout.strip()}')
        with private_context() as ctx:
            node = rclpy.create_node('checker', context=ctx)
            stack = NodeStack(ctx, [node])
            try:
                client = node.create_client(GetState, '/tracking_controller/get_state')
                assert state_of(stack, client) == State.PRIMARY_STATE_ACTIVE
            finally:
                stack.close()
        again = subprocess.run([*command(), 'activate', '--node', '/tracking_controller'],
                               capture_output=True, text=True, timeout=120)
        assert again.returncode == 0 and again.stdout == \
            '/tracking_controller: active (already active)\n', again.stdout + again.stderr
    finally:
        controller.send_signal(signal.SIGINT)
        controller.wait(timeout=20)
        log.close()
    assert controller.returncode == 0
    assert b'activated: commanding motion' in (tmp_path / 'controller.log').read_bytes()


def test_activate_times_out_with_one_line() -> None:
    run = subprocess.run([*command(), 'activate', '--node', 'nobody_here', '--timeout', '2'],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2
    assert run.stderr.startswith('error: node /nobody_here not found: its lifecycle services '
                                 'did not appear within 2 s'), run.stderr
    assert len(run.stderr.strip().splitlines()) == 1 and run.stdout == ''


class Stubborn(LifecycleNode):
    """A lifecycle node that refuses to be configured."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('stubborn', **kwargs)

    def on_configure(self, state: Any) -> TransitionCallbackReturn:
        return TransitionCallbackReturn.FAILURE


def test_a_refused_transition_is_an_error() -> None:
    with private_context() as ctx:
        stack = NodeStack(ctx, [Stubborn(context=ctx)])
        try:
            proc = subprocess.Popen([*command(), 'activate', '--node', 'stubborn', '--timeout',
                                     '60'], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                    text=True)
            assert stack.spin_until(lambda: proc.poll() is not None, 90.0)
            err = proc.stderr.read() if proc.stderr else ''
            assert proc.returncode == 2
            assert err == 'error: node /stubborn refused to configure (it is unconfigured)\n'
        finally:
            stack.close()

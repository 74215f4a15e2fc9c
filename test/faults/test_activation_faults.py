"""Fault suite: run activates the controller even when a lifecycle response never comes.

A service answers a client only if its response writer has matched the client's reader
within 100 ms (rmw_fastrtps); on a loaded machine a response can be lost, and a client that
waits for it waits for ever. `run` (run.watch.activation) gives every call a deadline and
picks each step from the state `get_state` reports, so a transition is requested once, from
its own start state. Here a stand-in controller makes its first transition but never answers it.
"""

from __future__ import annotations

import os
from pathlib import Path
import threading
import time
from typing import Any

import pytest

pytest.importorskip('rclpy')

from lifecycle_msgs.msg import State, Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState, GetState  # noqa: E402
import rclpy  # noqa: E402
from rclpy.callback_groups import ReentrantCallbackGroup  # noqa: E402
from rclpy.executors import MultiThreadedExecutor  # noqa: E402

from unicycle_tracking.run.plan import RunPlan  # noqa: E402
from unicycle_tracking.run.watch import GraphWatcher  # noqa: E402
from unicycle_tracking.run.watch.node import READY_TIMEOUT  # noqa: E402

from unicycle_tracking.ros.runner import private_context  # noqa: E402

pytestmark = pytest.mark.ros

LABELS = {State.PRIMARY_STATE_UNCONFIGURED: 'unconfigured',
          State.PRIMARY_STATE_INACTIVE: 'inactive', State.PRIMARY_STATE_ACTIVE: 'active'}
MOVES = {(State.PRIMARY_STATE_UNCONFIGURED, Transition.TRANSITION_CONFIGURE):
         State.PRIMARY_STATE_INACTIVE,
         (State.PRIMARY_STATE_INACTIVE, Transition.TRANSITION_ACTIVATE):
         State.PRIMARY_STATE_ACTIVE}


class SilentController:
    """Lifecycle services of a stand-in tracking_controller; its first answer never comes.

    The services run on several threads, so that the first change_state can block until
    close() while later requests are answered.
    """

    def __init__(self, ctx: Any) -> None:
        self.node = rclpy.create_node('tracking_controller', context=ctx)
        self.state = State.PRIMARY_STATE_UNCONFIGURED
        self.requested: list[int] = []
        group = ReentrantCallbackGroup()
        self.node.create_service(GetState, '/tracking_controller/get_state', self._get,
                                 callback_group=group)
        self.node.create_service(ChangeState, '/tracking_controller/change_state', self._change,
                                 callback_group=group)
        self.executor = MultiThreadedExecutor(num_threads=3, context=ctx)
        self.executor.add_node(self.node)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while not self.stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def _get(self, request: Any, response: Any) -> Any:
        response.current_state = State(id=self.state, label=LABELS[self.state])
        return response

    def _change(self, request: Any, response: Any) -> Any:
        self.requested.append(request.transition.id)
        target = MOVES.get((self.state, request.transition.id))
        response.success = target is not None
        if target is not None:
            self.state = target
        if len(self.requested) == 1:
            self.stop.wait(120.0)  # the transition is made, but its answer is lost
        return response

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=10)
        self.executor.shutdown(timeout_sec=10)
        self.node.destroy_node()


def test_a_lost_lifecycle_answer_does_not_stall_activation(tmp_path: Path) -> None:
    plan = RunPlan(nodes=[], bag_path=None, log_dir=tmp_path, duration=1.0, realtime=False,
                   env={'ROS_DOMAIN_ID': os.environ['ROS_DOMAIN_ID'],
                        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
    with private_context() as ctx:
        controller = SilentController(ctx)
        watcher = GraphWatcher(plan)
        try:
            start = time.monotonic()
            watcher.activate_controller(lambda: None)
            elapsed = time.monotonic() - start
        finally:
            watcher.close()
            controller.close()
    # Configured once (its answer lost), then activated once: never a transition twice, and
    # active well within run's 60 s.
    assert controller.requested == [Transition.TRANSITION_CONFIGURE,
                                    Transition.TRANSITION_ACTIVATE]
    assert controller.state == State.PRIMARY_STATE_ACTIVE
    assert elapsed < READY_TIMEOUT, elapsed

"""`unicycle-tracking activate`: configure and activate a lifecycle node, robust to discovery.

`ros2 lifecycle set` often answers "Node not found" right after a node starts: the ros2
daemon has not discovered it yet. This waits instead, with one deadline for everything: for
the node's `get_state` and `change_state` services, then it reads the state and asks for the
next transition (configure from unconfigured, activate from inactive) until the node is
active. A request whose answer is lost (a service's reply path can match after its request
path) is not repeated blindly: the state is read again and the next step follows from it.
"""

from __future__ import annotations

import os
import time
from typing import Any

from . import ToolError

__all__ = ['activate_node']

CALL_TIMEOUT = 2.0  # s: one service call's answer, before the state is read again


def activate_node(name: str = 'tracking_controller', *, timeout: float = 30.0) -> str:
    """Bring the lifecycle node `name` to active; return a one-line report.

    Raises ToolError when the node does not appear, does not answer, refuses a transition,
    or is finalized, within `timeout` seconds.
    """
    import rclpy
    from lifecycle_msgs.msg import State, Transition
    from lifecycle_msgs.srv import ChangeState, GetState
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor

    node_name = '/' + name.strip('/')
    domain = os.environ.get('ROS_DOMAIN_ID', '0')
    start = time.monotonic()
    deadline = start + timeout
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(domain))
    try:
        node = rclpy.create_node('unicycle_tracking_activate', context=ctx)
        executor = EventsExecutor(context=ctx)
        executor.add_node(node)
        get_state = node.create_client(GetState, f'{node_name}/get_state')
        change_state = node.create_client(ChangeState, f'{node_name}/change_state')

        def spin_until(done: Any, limit: float) -> bool:
            end = min(deadline, time.monotonic() + limit)
            while not done():
                left = end - time.monotonic()
                if left <= 0:
                    return False
                executor.spin_once(timeout_sec=min(left, 0.05))
            return True

        def call(client: Any, request: Any) -> Any:
            future = client.call_async(request)
            if spin_until(future.done, CALL_TIMEOUT):
                return future.result()
            client.remove_pending_request(future)
            return None

        if not spin_until(lambda: get_state.service_is_ready()
                          and change_state.service_is_ready(), timeout):
            raise ToolError(f'node {node_name} not found: its lifecycle services did not appear '
                            f'within {timeout:g} s (is it running, with ROS_DOMAIN_ID={domain}?)')
        steps = {State.PRIMARY_STATE_UNCONFIGURED: (Transition.TRANSITION_CONFIGURE, 'configure'),
                 State.PRIMARY_STATE_INACTIVE: (Transition.TRANSITION_ACTIVATE, 'activate')}
        done: list[str] = []
        while time.monotonic() < deadline:
            answer = call(get_state, GetState.Request())
            if answer is None:
                continue  # lost or late: ask again
            state = answer.current_state
            if state.id == State.PRIMARY_STATE_ACTIVE:
                took = time.monotonic() - start
                what = ' and '.join(f'{w}d' for w in done) if done else 'already active'
                return f'{node_name}: active ({what}{f" in {took:.1f} s" if done else ""})'
            if state.id == State.PRIMARY_STATE_FINALIZED:
                raise ToolError(f'node {node_name} is finalized; restart it')
            if state.id not in steps:
                spin_until(lambda: False, 0.1)  # in a transition: look again shortly
                continue
            transition, word = steps[state.id]
            result = call(change_state, ChangeState.Request(transition=Transition(id=transition)))
            if result is None:
                continue  # the answer was lost: the next get_state tells what happened
            if not result.success:
                raise ToolError(f'node {node_name} refused to {word} (it is {state.label})')
            done.append(word)
        raise ToolError(f'node {node_name} did not become active within {timeout:g} s')
    finally:
        rclpy.try_shutdown(context=ctx)

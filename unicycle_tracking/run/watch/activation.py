"""Bringing the controller up: configure and activate it through its lifecycle services."""

from __future__ import annotations

import time
from typing import Any, Callable

from ..plan import RunError
from .node import READY_TIMEOUT, WatcherNode

__all__ = ['CALL_TIMEOUT', 'Activation']

# Seconds a service call may take before it is asked again (its response may be lost).
CALL_TIMEOUT = 3.0


class Activation(WatcherNode):
    """The watcher's lifecycle client of /tracking_controller."""

    def activate_controller(self, check: Callable[[], None]) -> None:
        """Configure and activate /tracking_controller through its lifecycle services.

        A service response can be lost: the server sends it only if its response writer has
        matched this client's reader within 100 ms (rmw_fastrtps), which a loaded machine
        can miss. So every call has a short deadline, and the next step is chosen from the
        controller's state as `get_state` reports it (asked again until it answers): a
        transition is requested only from the state it starts from, never twice.
        """
        from lifecycle_msgs.msg import State, Transition
        from lifecycle_msgs.srv import ChangeState, GetState

        steps = {State.PRIMARY_STATE_UNCONFIGURED: (Transition.TRANSITION_CONFIGURE,
                                                    'configure'),
                 State.PRIMARY_STATE_INACTIVE: (Transition.TRANSITION_ACTIVATE, 'activate')}
        deadline = time.monotonic() + READY_TIMEOUT
        while True:
            check()
            if time.monotonic() > deadline:
                raise RunError(f'tracking_controller: not active after {READY_TIMEOUT:g} s '
                               '(its lifecycle services did not answer)')
            if not (self.get_state.service_is_ready()
                    and self.change_state.service_is_ready()):
                self.spin(0.05)
                continue
            state = self._call(self.get_state, GetState.Request(), check)
            if state is None:
                continue  # no answer: ask again
            current = state.current_state
            if current.id == State.PRIMARY_STATE_ACTIVE:
                return
            if current.id not in steps:
                raise RunError(f'tracking_controller is {current.label or current.id}: '
                               'it cannot be activated')
            transition, label = steps[current.id]
            result = self._call(self.change_state,
                                ChangeState.Request(transition=Transition(id=transition)), check)
            if result is not None and not result.success:
                raise RunError(f'tracking_controller refused lifecycle transition {label}')

    def _call(self, client: Any, request: Any, check: Callable[[], None]) -> Any:
        """Call a service; return its response, or None if none came within CALL_TIMEOUT."""
        future = client.call_async(request)
        deadline = time.monotonic() + CALL_TIMEOUT
        while not future.done():
            check()
            if time.monotonic() > deadline:
                client.remove_pending_request(future)
                return None
            self.spin(0.05)
        return future.result()

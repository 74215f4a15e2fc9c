"""Fault suite: the realtime reference's start_with handshake beside other servers of its name.

In realtime the reference generator asks the controller named by `start_with` for its
lifecycle state (get_state) and starts the reference on an active answer. rmw_fastrtps's
`service_is_ready()` reports no server while the domain's numbers of get_state request
readers and response writers (or the client's matched ones) differ, which another node of
that name makes them do: one that is being discovered, one never spun (a controller left
alive by a test), one whose QoS matches only half of the client. The generator must not wait
for that report. And a destroyed controller, or one whose start-up failed, must leave the
graph at once: rclpy's LifecycleNode.destroy_node leaves its state machine, which owns the
lifecycle services, to the garbage collector.
"""

from __future__ import annotations

from typing import Any, Iterator

import pytest

pytest.importorskip('rclpy')

from lifecycle_msgs.srv import GetState  # noqa: E402
import rclpy  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile  # noqa: E402

from helpers.proc import wait_for  # noqa: E402
from helpers.ros import scenario_args  # noqa: E402
from unicycle_tracking.core.errors import ScenarioError  # noqa: E402
from unicycle_tracking.nodes import reference_generator  # noqa: E402
from unicycle_tracking.nodes.reference_generator import ReferenceGenerator  # noqa: E402
from unicycle_tracking.nodes.tracking_controller import TrackingController  # noqa: E402
from unicycle_tracking.ros.runner import NodeStack, private_context  # noqa: E402
from unicycle_tracking.run.domain import DomainLease  # noqa: E402

pytestmark = pytest.mark.ros

GET_STATE = '/tracking_controller/get_state'
REALTIME = ['mode:=realtime', 'duration:=30.0']


@pytest.fixture
def own_domain(monkeypatch: pytest.MonkeyPatch) -> Iterator[int]:
    """Give the test a ROS domain of its own: its same-named nodes meet no other test's."""
    lease = DomainLease.take(None)
    monkeypatch.setenv('ROS_DOMAIN_ID', str(lease.domain))
    try:
        yield lease.domain
    finally:
        lease.release()


def test_the_reference_starts_beside_a_server_the_client_never_reports_ready(
        own_domain: int) -> None:
    # A foreign get_state server with transient-local durability: the client's volatile
    # request writer cannot match its request reader, but its response writer matches the
    # client's reader, so the client counts one request match for two response matches and
    # service_is_ready() stays False for as long as that server lives. It never hears the
    # question, so it never answers; the real controller does.
    with private_context() as other:
        foreign = rclpy.create_node('tracking_controller', context=other)
        foreign.create_service(GetState, GET_STATE, lambda request, response: response,
                               qos_profile=QoSProfile(
                                   depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        try:
            with private_context() as ctx:
                controller = TrackingController(context=ctx, cli_args=scenario_args(
                    'straight_test1', *REALTIME, 'autostart:=true'))
                ref = ReferenceGenerator(context=ctx, cli_args=scenario_args(
                    'straight_test1', *REALTIME))
                stack = NodeStack(ctx, [ref, controller])
                try:
                    assert ref.state_client is not None
                    assert wait_for(lambda: ref.count_services(GET_STATE) == 2, 30.0), \
                        'the foreign server was never discovered'
                    assert not ref.state_client.service_is_ready()  # the trap is set
                    # One unanswered question at most, then an answered one.
                    assert stack.spin_until(lambda: ref.start_ns is not None,
                                            reference_generator.STATE_TIMEOUT + 5.0), \
                        'the reference never started'
                    assert not ref.state_client.service_is_ready()  # it started all the same
                finally:
                    stack.close()
        finally:
            foreign.destroy_node()


def get_state_servers(observer: Any) -> int:
    return int(observer.count_services(GET_STATE))


def test_a_destroyed_controller_leaves_the_graph_at_once(own_domain: int) -> None:
    with private_context() as watch, private_context() as ctx:
        observer = rclpy.create_node('observer', context=watch)
        try:
            controller = TrackingController(context=ctx, cli_args=scenario_args(
                'straight_test1', *REALTIME))
            assert wait_for(lambda: get_state_servers(observer) == 1, 30.0), \
                'the controller never appeared'
            controller.destroy_node()
            # `controller` is still referenced: only destroy_node can take its services away.
            assert wait_for(lambda: get_state_servers(observer) == 0, 30.0), \
                'the destroyed controller still serves get_state'
        finally:
            observer.destroy_node()


def node_names(observer: Any) -> set[str]:
    return {name for name, _ in observer.get_node_names_and_namespaces()}


def test_a_controller_whose_start_up_fails_leaves_the_graph(own_domain: int) -> None:
    with private_context() as watch, private_context() as ctx:
        observer = rclpy.create_node('observer', context=watch)
        before = rclpy.create_node('before', context=ctx)
        try:
            assert wait_for(lambda: 'before' in node_names(observer), 30.0), \
                'the context never appeared'
            with pytest.raises(ScenarioError, match='gains.k_mu') as failure:
                TrackingController(context=ctx, cli_args=scenario_args('curvilinear',
                                                                         'gains.k_mu:=-2.0'))
            # `failure` keeps the traceback, and so the half-built node, alive. A context
            # announces all its nodes in each update, in order: once the observer has the
            # one with `after`, it knows whether tracking_controller is still there.
            after = rclpy.create_node('after', context=ctx)
            assert wait_for(lambda: 'after' in node_names(observer), 30.0), \
                'the context never announced its new node'
            assert 'tracking_controller' not in node_names(observer), failure.value
            after.destroy_node()
        finally:
            before.destroy_node()
            observer.destroy_node()


def test_start_with_resolves_in_the_generators_namespace(own_domain: int) -> None:
    """A stack in /r1 starts on its own controller, with start_with left at its default."""
    ns = ['-r', '__ns:=/r1']
    with private_context() as ctx:
        controller = TrackingController(context=ctx, cli_args=[*scenario_args(
            'straight_test1', *REALTIME, 'autostart:=true'), *ns])
        ref = ReferenceGenerator(context=ctx, cli_args=[
            *scenario_args('straight_test1', *REALTIME), *ns])
        stack = NodeStack(ctx, [ref, controller])
        try:
            assert ref.start_with_node == '/r1/tracking_controller'
            assert ref.state_client is not None
            assert ref.state_client.service_name == '/r1/tracking_controller/get_state'
            assert stack.spin_until(lambda: ref.start_ns is not None, 20.0), \
                'the reference never started'
        finally:
            stack.close()


def test_a_start_with_that_nothing_serves_is_a_warning_naming_it(
        own_domain: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """The absolute /tracking_controller beside /r1's controller: a warning, not silence."""
    monkeypatch.setattr(reference_generator, 'MISSING_GRACE', 1.0)
    ns = ['-r', '__ns:=/r1']
    with private_context() as ctx:
        controller = TrackingController(context=ctx, cli_args=[*scenario_args(
            'straight_test1', *REALTIME, 'autostart:=true'), *ns])
        ref = ReferenceGenerator(context=ctx, cli_args=[*scenario_args(
            'straight_test1', *REALTIME, 'start_with:=/tracking_controller'), *ns])
        warned: list[str] = []
        logger = ref.get_logger()
        monkeypatch.setattr(logger, 'warning', lambda message, **_: warned.append(message))
        stack = NodeStack(ctx, [ref, controller])
        try:
            assert stack.spin_until(lambda: bool(warned), 10.0), 'no warning'
            assert warned[0].startswith('start_with names /tracking_controller, but no node '
                                        'serves /tracking_controller/get_state after ')
            assert "resolves in this node's namespace, /r1" in warned[0], warned[0]
            assert ref.start_ns is None  # it still waits: the node may yet come
        finally:
            stack.close()

"""Every listed parameter of every node answers get_parameters: what `ros2 param dump` needs.

In-process and launch-free (own Context, one EventsExecutor): a client node lists the node's
parameters over its parameter services, gets each name alone and all names in one request
(as `ros2 param dump` does: rclpy's service answers a request with no values at all if one
name has none), describes them all, and loads the dump back as a --params-file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import pytest

from helpers.ros import scenario_args

from rcl_interfaces.msg import ParameterType, ParameterValue  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import parameter_value_to_python  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rclpy.task import Future  # noqa: E402
import yaml  # noqa: E402

from unicycle_tracking.core.params.config import node_parameters  # noqa: E402
from unicycle_tracking.core.params.schema import PARAMETERS  # noqa: E402
from unicycle_tracking.nodes.diff_drive_base import DiffDriveBase  # noqa: E402
from unicycle_tracking.nodes.kinematic_plant import KinematicPlant  # noqa: E402
from unicycle_tracking.nodes.recorder import Recorder  # noqa: E402
from unicycle_tracking.nodes.reference_generator import ReferenceGenerator  # noqa: E402
from unicycle_tracking.nodes.tracking_controller import TrackingController  # noqa: E402
from unicycle_tracking.ros.runner import NodeStack, private_context  # noqa: E402

pytestmark = pytest.mark.ros

NODES: dict[str, Callable[..., Node]] = {
    'reference_generator': ReferenceGenerator,
    'kinematic_plant': KinematicPlant,
    'tracking_controller': TrackingController,
    'diff_drive_base': DiffDriveBase,
    'recorder': Recorder,
}
# The parameters rclpy declares on every node.
ROS_PARAMETERS = {'use_sim_time', 'start_type_description_service'}
# The curvilinear scenario gives sin_amplitude and sin_frequency of v_r and omega_r; every
# other term array (phases, rationals) and wait_for_nodes is left unset.
UNSET_ARRAYS = {'profile.v_r.sin_phase', 'profile.v_r.rational_a', 'profile.v_r.rational_b',
                'profile.v_r.rational_c', 'profile.omega_r.sin_phase',
                'profile.omega_r.rational_a', 'profile.omega_r.rational_b',
                'profile.omega_r.rational_c', 'wait_for_nodes'}


def node_args(name: str, tmp_path: Path, params_file: Path | None = None) -> list[str]:
    args = scenario_args('curvilinear', 'mode:=realtime' if name == 'diff_drive_base' else
                         'mode:=lockstep')
    if params_file is not None:
        args += ['--params-file', str(params_file)]
    if name == 'recorder':
        args += ['-p', f'bag_path:={tmp_path / "bag"}']
    return args


def wait(stack: NodeStack, future: Future) -> Any:
    assert stack.spin_until(future.done, timeout=20.0), 'the parameter service did not answer'
    return future.result()


def dump(stack: NodeStack, client: AsyncParameterClient) -> dict[str, ParameterValue]:
    """List, then get every name in one request, as `ros2 param dump` does."""
    names = list(wait(stack, client.list_parameters()).result.names)
    values = list(wait(stack, client.get_parameters(names)).values)
    assert len(values) == len(names), f'{len(names)} names listed, {len(values)} values'
    return dict(zip(names, values))


@pytest.mark.parametrize('name', sorted(NODES))
def test_every_listed_parameter_is_gettable(name: str, tmp_path: Path) -> None:
    with private_context() as ctx:
        node = NODES[name](context=ctx, cli_args=node_args(name, tmp_path))
        stack = NodeStack(ctx, [node])
        probe = stack.add(Node('probe', context=ctx))
        client = AsyncParameterClient(probe, name)
        try:
            assert client.wait_for_services(timeout_sec=20.0)
            values = dump(stack, client)
            assert len(values) >= 5
            # the node declares its schema entry, and rclpy its own two
            assert set(values) - ROS_PARAMETERS == set(node_parameters()[name])
            for key, value in values.items():
                assert value.type != ParameterType.PARAMETER_NOT_SET, key
                one = wait(stack, client.get_parameters([key])).values
                assert len(one) == 1 and one[0] == value, key
            described = wait(stack, client.describe_parameters(list(values))).descriptors
            assert [d.name for d in described] == list(values)
            for d in described:
                assert d.type == values[d.name].type, d.name
            unset = UNSET_ARRAYS & set(values)
            if name in ('reference_generator', 'tracking_controller', 'kinematic_plant'):
                assert unset, 'the node declares no array left unset'
            for key in unset:  # the empty array of the schema's type: "none"
                assert parameter_value_to_python(values[key]) in ([], ())
                assert values[key].type in (ParameterType.PARAMETER_DOUBLE_ARRAY,
                                            ParameterType.PARAMETER_STRING_ARRAY), key
                # read-only as the schema says (after the empty value was given)
                assert {d.name: d for d in described}[key].read_only == \
                    PARAMETERS[key].read_only, key
            if name == 'kinematic_plant':  # read-only stays read-only with its value
                from rclpy.parameter import Parameter

                refused = wait(stack, client.set_parameters(
                    [Parameter('wait_for_nodes', Parameter.Type.STRING_ARRAY, ['x'])]))
                assert not refused.results[0].successful
                assert list(node.get_parameter('wait_for_nodes').value) == []
        finally:
            stack.close()


def test_a_dump_loads_back_and_overrides_still_set_arrays(tmp_path: Path) -> None:
    """A dumped configuration restores the node; a --params-file still sets term arrays."""
    with private_context() as ctx:
        first = ReferenceGenerator(context=ctx, cli_args=node_args('reference_generator',
                                                                     tmp_path))
        stack = NodeStack(ctx, [first])
        probe = stack.add(Node('probe', context=ctx))
        client = AsyncParameterClient(probe, 'reference_generator')
        try:
            assert client.wait_for_services(timeout_sec=20.0)
            dumped = {k: parameter_value_to_python(v)
                      for k, v in dump(stack, client).items()}
        finally:
            stack.close()
    dumped = {k: list(v) if isinstance(v, tuple) else v for k, v in dumped.items()
              if k != 'start_type_description_service'}
    path = tmp_path / 'dump.yaml'
    path.write_text(yaml.safe_dump({'/reference_generator': {'ros__parameters': dumped}}),
                    encoding='utf-8')
    phases = tmp_path / 'phases.yaml'
    phases.write_text('/**:\n  ros__parameters:\n    profile:\n      v_r:\n'
                      '        sin_phase: [0.5]\n', encoding='utf-8')
    with private_context() as ctx:
        again = ReferenceGenerator(context=ctx, cli_args=['--ros-args', '--params-file',
                                                          str(path)])
        shifted = ReferenceGenerator(context=ctx, cli_args=node_args(
            'reference_generator', tmp_path, phases))
        try:
            for t in (0.0, 1.3, 7.0):
                a, b = first.profile.sample(t), again.profile.sample(t)
                assert a == b
            # v_r = 1.6 - 0.1 sin(t + 0.5) with the phase from the second file
            assert list(shifted.get_parameter('profile.v_r.sin_phase').value) == [0.5]
            assert shifted.profile.sample(0.0).v == pytest.approx(1.6 - 0.1 * 0.479425538604,
                                                                   abs=1e-12)
        finally:
            again.destroy_node()
            shifted.destroy_node()

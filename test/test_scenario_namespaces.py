"""Scenario sections for namespaced nodes, and the parameter file a namespaced run hands out."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from unicycle_tracking.core.errors import ScenarioError
from unicycle_tracking.core.params.scenario import (
    load_parameter_file, load_scenario, namespaced_parameter_tree, select_sections)
from unicycle_tracking.run.plan import RunOptions, plan_run

ROOT = Path(__file__).resolve().parents[1]
SECTIONS = '''
tracking_controller:
  ros__parameters:
    odom_timeout: 0.4
    anchor_to_robot: false
/r1/tracking_controller:
  ros__parameters:
    anchor_to_robot: true
/r2/tracking_controller:
  ros__parameters:
    odom_timeout: 0.9
/r2/kinematic_plant:
  ros__parameters:
    plant_rate: 50.0
'''


@pytest.fixture
def scenario_file(tmp_path: Path) -> Path:
    path = tmp_path / 'fleet.yaml'
    path.write_text((ROOT / 'config' / 'straight_test1.yaml').read_text() + SECTIONS)
    return path


def test_each_namespace_reads_its_own_sections_over_the_plain_ones(scenario_file: Path) -> None:
    sections = load_parameter_file(scenario_file)
    assert '/r1/tracking_controller' in sections and '/r2/kinematic_plant' in sections
    root = select_sections(sections)
    assert root['tracking_controller'] == {'odom_timeout': 0.4, 'anchor_to_robot': False}
    assert 'kinematic_plant' not in root
    r1 = select_sections(sections, '/r1')
    assert r1['tracking_controller'] == {'odom_timeout': 0.4, 'anchor_to_robot': True}
    r2 = select_sections(sections, '/r2')
    assert r2['tracking_controller'] == {'odom_timeout': 0.9, 'anchor_to_robot': False}
    assert r2['kinematic_plant'] == {'plant_rate': 50.0}
    assert load_scenario(scenario_file, namespace='/r2').params['plant_rate'] == 50.0
    assert 'plant_rate' not in load_scenario(scenario_file, namespace='/r1').params
    assert 'plant_rate' not in load_scenario(scenario_file).params


@pytest.mark.parametrize(('section', 'reason'), [
    ('/r1/planner', "unknown section '/r1/planner'"),
    ('/1r/tracking_controller', 'is not a ROS namespace'),
    ('/r1//tracking_controller', 'is not a ROS namespace'),
])
def test_a_bad_namespaced_section_is_one_line(tmp_path: Path, section: str, reason: str) -> None:
    path = tmp_path / 'bad.yaml'
    path.write_text((ROOT / 'config' / 'straight_test1.yaml').read_text()
                    + f'{section}:\n  ros__parameters:\n    odom_timeout: 0.4\n')
    with pytest.raises(ScenarioError, match=reason) as info:
        load_parameter_file(path)
    assert '\n' not in str(info.value)


def test_the_namespaced_tree_names_every_section_fully(scenario_file: Path) -> None:
    tree = namespaced_parameter_tree(load_parameter_file(scenario_file), '/r2')
    assert set(tree) == {'/**', '/r2/tracking_controller', '/r2/kinematic_plant'}
    params = tree['/**']['ros__parameters']
    gains = load_scenario(scenario_file).gains
    assert params['gains'] == {'k_e': gains.k_e, 'k_mu': gains.k_mu}
    assert tree['/r2/tracking_controller']['ros__parameters'] == {
        'odom_timeout': 0.9, 'anchor_to_robot': False}
    # Nested again: rcl reads the dotted names from the mapping levels.
    assert isinstance(params['profile'], dict) and 'type' in params['profile']


def test_a_namespaced_plan_remaps_every_node_and_resolves_the_topics(
        scenario_file: Path, tmp_path: Path) -> None:
    sc = load_scenario(scenario_file, namespace='/r2')
    params = tmp_path / 'parameters.yaml'
    options = RunOptions(scenario_path=scenario_file, scenario_name=sc.name, realtime=True,
                         record=False, namespace='/r2', odom_topic='base/odom')
    plan = plan_run(options, sc, domain_id=7, params_file=params)
    for node in plan.nodes:
        args = node.argv[node.argv.index('--ros-args') + 1:]
        assert args[:2] == ['-r', '__ns:=/r2'], node
        assert args[args.index('--params-file') + 1] == str(params.resolve())
    assert plan.namespace == '/r2'
    assert (plan.odom_topic, plan.cmd_vel_topic) == ('/r2/base/odom', '/r2/cmd_vel')


def test_rcl_gives_the_namespaced_nodes_their_sections(scenario_file: Path,
                                                       tmp_path: Path) -> None:
    """The file a namespaced run writes, read by rcl itself: each node gets its values."""
    rclpy = pytest.importorskip('rclpy')
    from rclpy.node import Node

    tree = namespaced_parameter_tree(load_parameter_file(scenario_file), '/r2')
    path = tmp_path / 'parameters.yaml'
    path.write_text(yaml.safe_dump(tree, sort_keys=False))
    context = rclpy.Context()
    rclpy.init(context=context, args=['--ros-args', '--params-file', str(path),
                                      '-r', '__ns:=/r2'])
    try:
        values = {}
        for name in ('tracking_controller', 'kinematic_plant'):
            node = Node(name, context=context,
                        automatically_declare_parameters_from_overrides=True)
            values[name] = {k: p.value for k, p in node._parameters.items()}
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    assert values['tracking_controller']['odom_timeout'] == 0.9
    assert values['tracking_controller']['gains.k_e'] == pytest.approx(
        load_scenario(scenario_file).gains.k_e)
    assert values['kinematic_plant']['plant_rate'] == 50.0
    assert 'plant_rate' not in values['tracking_controller']

"""Fleet files: what is read, what is refused, and the run each robot gets."""

from __future__ import annotations

from pathlib import Path

import pytest

from unicycle_tracking.cli import main
from unicycle_tracking.run.fleet import FleetError, fleet_from_tree, load_fleet, robot_command


@pytest.mark.parametrize(('tree', 'reason'), [
    ([], 'a fleet file is a mapping with a robots list'),
    ({'robot': []}, 'unknown key(s) robot; use bag_dir, duration, robots, scenario'),
    ({'robots': []}, 'robots must be a non-empty list'),
    ({'scenario': 'c', 'robots': [{'name': 'r1', 'colour': 'red'}]},
     'robots[0]: unknown key(s) colour'),
    ({'scenario': 'c', 'robots': [{'name': '1r'}]}, 'name must be a plain ROS name'),
    ({'scenario': 'c', 'robots': [{'name': 'r/1'}]}, 'name must be a plain ROS name'),
    ({'robots': [{'name': 'r1'}]}, 'no scenario: give one for the fleet or for the robot'),
    ({'scenario': 'c', 'robots': [{'name': 'r1'}, {'name': 'r1'}]},
     "robots[1]: the name 'r1' is given twice"),
    ({'scenario': 'c', 'robots': [{'name': 'r1', 'start': [1, 2]}]},
     'start must be [x, y, theta]'),
    ({'scenario': 'c', 'robots': [{'name': 'r1', 'plant': 'gazebo'}]}, 'plant must be'),
    ({'scenario': 'c', 'robots': [{'name': 'r1', 'odom_topic': 'a b'}]}, 'odom_topic must be'),
    ({'scenario': 'c', 'duration': -1, 'robots': [{'name': 'r1'}]},
     'duration must be a positive number'),
])
def test_a_malformed_fleet_is_one_line_naming_the_robot_and_key(tree: object, reason: str
                                                                 ) -> None:
    with pytest.raises(FleetError) as info:
        fleet_from_tree(tree, 'f.yaml')
    message = str(info.value)
    assert message.startswith('f.yaml: ') and reason in message and '\n' not in message


def test_each_robot_is_a_realtime_run_in_its_namespace(tmp_path: Path) -> None:
    path = tmp_path / 'fleet.yaml'
    path.write_text('scenario: curvilinear\nduration: 12\nbag_dir: out\nrobots:\n'
                    '  - name: r1\n'
                    '  - name: r2\n    scenario: mine.yaml\n    start: [3, -2, 1.5]\n'
                    '    plant: none\n    odom_topic: base/odom\n    record_topics: [/r1/odom]\n')
    plan = load_fleet(path)
    assert [r.namespace for r in plan.robots] == ['/r1', '/r2']
    one, two = (robot_command(plan, r) for r in plan.robots)
    assert one[one.index('run'):] == ['run', 'curvilinear', '--realtime', '--namespace', '/r1',
                                      '--bag-dir', 'out', '--duration', '12.0']
    assert two[two.index('run'):] == [
        'run', str(tmp_path / 'mine.yaml'), '--realtime', '--namespace', '/r2', '--bag-dir',
        'out', '--duration', '12.0', '--start', '3.0', '-2.0', '1.5', '--plant', 'none',
        '--odom-topic', 'base/odom', '--record-topic', '/r1/odom']


def test_the_cli_refuses_a_missing_fleet_file(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['fleet', str(tmp_path / 'none.yaml')]) == 2
    missing = tmp_path / 'none.yaml'
    assert capsys.readouterr().err.strip() == f'error: {missing}: no such fleet file'

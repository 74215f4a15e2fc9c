"""Recording what a robot owner needs: `run --record-topic T` and the recorder's schema keys."""

from __future__ import annotations

from pathlib import Path

import pytest

from unicycle_tracking.cli import main
from unicycle_tracking.core.params.scenario import load_parameter_file, load_scenario
from unicycle_tracking.run.plan import RunOptions, plan_run


def scenario_file(tmp_path: Path, recorder: str) -> Path:
    path = tmp_path / 's.yaml'
    path.write_text('/**:\n  ros__parameters:\n    duration: 1.0\n'
                    f'recorder:\n  ros__parameters:\n{recorder}')
    return path


def test_the_recorder_keys_are_accepted_in_a_scenario(tmp_path: Path) -> None:
    # Every recorder key in a scenario file (`topics` too) is a known key.
    path = scenario_file(tmp_path, "    topics: ['odom', '/base/ground_truth']\n"
                                   "    extra_topics: ['/tf']\n    flush_interval: 0.5\n")
    sections = load_parameter_file(path)
    assert sections['recorder'] == {'topics': ['odom', '/base/ground_truth'],
                                    'extra_topics': ['/tf'], 'flush_interval': 0.5}
    bad = scenario_file(tmp_path, '    extra_topics: /tf\n')
    with pytest.raises(Exception, match='extra_topics: expected a list of strings'):
        load_parameter_file(bad)


def test_record_topics_join_the_scenarios_extra_topics(tmp_path: Path) -> None:
    path = scenario_file(tmp_path, "    extra_topics: ['/tf', '/imu']\n")
    scenario = load_scenario(path)
    options = RunOptions(scenario_path=path, scenario_name=scenario.name, bag_dir=tmp_path,
                         record_topics=('/base/ground_truth', '/imu'))
    plan = plan_run(options, scenario, domain_id=7)
    recorder = next(n for n in plan.nodes if n.name == 'recorder')
    assert 'extra_topics:=[/tf,/imu,/base/ground_truth]' in recorder.argv
    for node in plan.nodes:  # only the recorder records
        if node.name != 'recorder':
            assert not any('extra_topics' in arg for arg in node.argv)


def test_a_bad_record_topic_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['run', 'curvilinear', '--record-topic', 'not a topic', '--no-record']) == 2
    assert capsys.readouterr().err == "error: --record-topic 'not a topic': not a valid ROS " \
        'topic name\n'


def test_the_recorder_records_extra_topics(tmp_path: Path) -> None:
    rclpy = pytest.importorskip('rclpy')
    from nav_msgs.msg import Odometry
    from rclpy.parameter import Parameter

    from unicycle_tracking.nodes.recorder import DEFAULT_TOPICS, Recorder
    from unicycle_tracking.ros.runner import NodeStack, private_context

    with private_context() as ctx:
        rec = Recorder(context=ctx, parameter_overrides=[
            Parameter('bag_path', value=str(tmp_path / 'bag')),
            Parameter('extra_topics', value=['/base/ground_truth', 'odom'])])
        talker = rclpy.create_node('talker', context=ctx)
        truth = talker.create_publisher(Odometry, '/base/ground_truth', 10)
        stack = NodeStack(ctx, [rec, talker])
        try:
            # The stack's topics stay, the extra one joins them (odom was already there).
            wanted = {rec.resolve_topic_name(t) for t in DEFAULT_TOPICS}
            assert set(rec.pending_topics) == wanted | {'/base/ground_truth'}
            assert stack.spin_until(lambda: '/base/ground_truth' in rec.subscribed_topics
                                    and truth.get_subscription_count() > 0, 10.0)
            for _ in range(5):
                truth.publish(Odometry())
            assert stack.spin_until(lambda: rec.counts.get('/base/ground_truth') == 5, 10.0)
        finally:
            stack.close()

"""`run --plant none` against a separate realistic base on diff_drive_controller's topics."""

from __future__ import annotations

import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip('rclpy')

from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from unicycle_tracking.analysis.inspection import inspect_bag  # noqa: E402
from unicycle_tracking.analysis.reader import TopicNames  # noqa: E402
from unicycle_tracking.core.params.scenario import resolve_scenario_path  # noqa: E402
from unicycle_tracking.run.launch import LauncherError, find_executable  # noqa: E402

from helpers.streams import first_reference_has_odometry  # noqa: E402

pytestmark = pytest.mark.ros

ODOM = '/diff_drive_controller/odom'
CMD = '/diff_drive_controller/cmd_vel'


def test_run_without_plant_drives_a_diff_drive_base(tmp_path: Path) -> None:
    try:
        base_exe = find_executable('diff_drive_base')
    except LauncherError as exc:
        pytest.fail(f'{exc} (run the tests through `make test`)')
    scenario = str(resolve_scenario_path('curvilinear'))
    base_log = (tmp_path / 'base.log').open('wb')
    base = subprocess.Popen(
        [str(base_exe), '--ros-args', '--params-file', scenario, '-p', 'mode:=realtime',
         '-r', f'odom:={ODOM}', '-r', f'cmd_vel:={CMD}'],
        stdout=base_log, stderr=subprocess.STDOUT, env=os.environ.copy(),
        start_new_session=True)
    cli = shutil.which('unicycle-tracking')
    command = [cli] if cli else [sys.executable, '-m', 'unicycle_tracking.cli']
    try:
        run = subprocess.run(
            [*command, 'run', 'curvilinear', '--plant', 'none', '--duration', '12',
             '--odom-topic', ODOM, '--cmd-vel-topic', CMD, '--bag-dir', str(tmp_path / 'bags'),
             '--record-topic', '/base/ground_truth'],
            capture_output=True, text=True, timeout=120)
        assert run.returncode == 0, run.stdout + run.stderr
        assert 'realtime' in run.stdout and 'kinematic_plant' not in run.stdout
        bag = next(p for p in (tmp_path / 'bags').iterdir() if not p.name.endswith(
            ('.logs', '.plots')))
        inspection = inspect_bag(bag, names=TopicNames(odom=ODOM, cmd_vel=CMD))
        r = inspection.run.result
        # Its own bag inspects without topic flags (they come from run.json), the base's
        # ground truth was recorded too, and the odometry from before activation is not
        # reported as missing its reference.
        plain = inspect_bag(bag).as_dict()
        assert plain['topics_source'] == 'run.json'
        assert plain['topics_used']['odom'] == ODOM and plain['topics_used']['cmd_vel'] == CMD
        assert plain['health']['topics']['/base/ground_truth']['count'] > 500
        assert plain['health']['missing_reference'] == 0, plain['warnings']
        assert plain['tracking'] == inspection.as_dict()['tracking']
        # The run stopped the base at the end of the reference.
        assert plain['end']['stop_t'] is not None, plain['end']
        assert 'summary of' in run.stdout and 'zero commanded' in run.stdout
        e = np.hypot(r.e_x, r.e_y)
        # The paper's 4.1 through a base with motor lag and 50 Hz encoder odometry, on
        # wall-clock time (t from the first tracked sample: the reference starts when the
        # controller is active): tracked to 5 cm after 10 s and from then on.
        late = r.t >= 10.0
        assert late.any() and e[late].max() < 0.05, e[late].max()
        assert r.t[-1] > 11.0
        # Commands stayed stamped TwistStamped and finite.
        assert np.all(np.isfinite(r.v)) and np.all(np.isfinite(r.omega))
        # run waited for the base's odometry before it activated the controller: odometry
        # flowed before the reference started and at its first sample (50 Hz odometry).
        stamps: dict[str, list[int]] = {ODOM: [], '/reference': []}
        with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            conns = [c for c in reader.connections if c.topic in stamps]
            for conn, _, raw in reader.messages(connections=conns):
                header = reader.deserialize(raw, conn.msgtype).header
                stamps[conn.topic].append(header.stamp.sec * 10**9 + header.stamp.nanosec)
        first_reference_has_odometry(stamps[ODOM], stamps['/reference'], 20_000_000)
    finally:
        base.send_signal(signal.SIGINT)
        base.wait(timeout=10)
        base_log.close()

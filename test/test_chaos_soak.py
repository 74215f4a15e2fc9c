"""`unicycle-tracking chaos`: one minute of the soak, seed 194, through the real stack.

Seed 194's plan holds eleven kinds of fault in 60 s (a killed and respawned base; SIGSTOPs of
the base, the controller, the generator and the recorder; odometry dropped, reordered,
stamped in the future and in the past, and NaN; a foreign cmd_vel publisher), two empty
trajectories among five sends. The independent observer judges every command; the
recorder is SIGKILLed at the end, and the bag must be repaired, read alike by rosbags and
mcap, and account in inspect's timeline for every fault window.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess
import sys

import pytest

from unicycle_tracking.chaos.schedule import make_plan

pytestmark = pytest.mark.ros

SEED = 194


def test_a_minute_of_chaos_breaks_no_invariant(tmp_path: Path) -> None:
    out = tmp_path / 'chaos'
    env = dict(os.environ)
    env.pop('ROS_DOMAIN_ID', None)
    proc = subprocess.run([sys.executable, '-m', 'unicycle_tracking.cli', 'chaos', '--minutes',
                           '1', '--seed', str(SEED), '--out', str(out)], env=env, text=True,
                          capture_output=True, timeout=300)
    report = json.loads((out / 'report.json').read_text())
    text = (out / 'report.md').read_text()
    assert proc.returncode == 0, text + proc.stdout + proc.stderr
    assert report['violations'] == []
    plan = make_plan(SEED, 60.0)
    assert len(report['faults']) == len(plan.faults) >= 10
    kinds = set(report['faults_by_kind'])
    assert {'kill_base', 'sigstop:tracking_controller', 'odom_future', 'odom_nan',
            'foreign_cmd_vel'} <= kinds
    # Each fault window is accounted for by inspect's timeline, or could not be seen.
    verdicts = [f['inspect'] for f in report['faults']]
    assert set(verdicts) <= {'seen', 'not expected', 'no input', 'idle'}
    assert verdicts.count('seen') >= len(verdicts) // 2  # the rest: idle, no input, too short
    for fault in plan.faults:
        assert f'| {fault.t:.1f} | {fault.describe()} |' in text
    figures = report['figures']
    assert figures['observer']['counts']['commands'] > 300   # the stack tracked
    assert figures['observer']['foreign'] > 0                # the foreign publisher ran
    assert figures['observer']['counts']['odometry_bad'] > 0  # the NaN reached the controller
    messages = figures['bag_messages']
    assert messages['rosbags'] == messages['mcap'] > 5000
    assert report['sends']['empty'] == 2

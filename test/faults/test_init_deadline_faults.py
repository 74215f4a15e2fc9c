"""A ROS initialisation that never returns (a stale Fast DDS shared-memory lock) ends `run`.

The hang is made real in the `run` process itself: rclpy's Node.__init__ is replaced by one
that blocks for ever, as node creation blocks inside rcl on a lock a killed process left
taken. `run` must exit 1 within its deadline, naming the cause and the fix, instead of
hanging in its watcher's Node.__init__.
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.ros

HANG = '''
import sys, threading
import rclpy.node
def hang(self, *args, **kwargs):
    threading.Event().wait()
rclpy.node.Node.__init__ = hang
from unicycle_tracking.cli import main
sys.exit(main(sys.argv[1:]))
'''


def test_run_exits_1_naming_the_stale_lock_when_ros_init_hangs(tmp_path: Path) -> None:
    env = dict(os.environ, UNICYCLE_TRACKING_INIT_TIMEOUT='2')
    env.pop('ROS_DOMAIN_ID', None)
    start = time.monotonic()
    proc = subprocess.run([sys.executable, '-c', HANG, 'run', 'curvilinear', '--duration', '1',
                           '--bag-dir', str(tmp_path)], env=env, capture_output=True,
                          text=True, timeout=60)
    took = time.monotonic() - start
    out = proc.stdout + proc.stderr
    assert proc.returncode == 1, out
    assert "creating the run's own ROS node did not finish within 2 s" in out
    assert 'stale Fast DDS shared-memory lock' in out and 'fastdds shm clean' in out
    assert took < 30.0, f'took {took:.1f} s'
    # Nothing was started: no node logs, no bag beside the deadline's exit.
    assert not list(tmp_path.glob('*/*.mcap'))

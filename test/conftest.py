"""Shared fixtures; every test process gets its own ROS domain, kept on this host.

The helpers the tests import are in test/helpers/ (see its docstring).
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import pytest

from unicycle_tracking.run.domain import DomainLease

if TYPE_CHECKING:
    from unicycle_tracking.core.sim.pure import SimResult

# Set before anything initialises rclpy: a domain leased like a run's (held for the whole
# test process, so no `unicycle-tracking run` or other test process here shares it) and DDS
# discovery on localhost only, so parallel runs never cross-talk and nothing reaches a robot.
# The `run`s a test starts inherit the lease through the environment. Each pytest-xdist
# worker imports this file itself, so each worker holds a domain of its own.
os.environ.pop('ROS_DOMAIN_ID', None)
_LEASE = DomainLease.take(None)
_LEASE.export(os.environ)
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_STATIC_PEERS', None)


@pytest.fixture(scope='module')
def sim(request: pytest.FixtureRequest) -> SimResult:
    """Return the sampled simulation of the module's SCENARIO for its DURATION s (read only)."""
    from helpers.sims import sampled

    return sampled(request.module.SCENARIO, request.module.DURATION)


# The ROS test files that take longest (most first), measured with --durations=0. make test
# runs the ROS tests with `--dist loadfile` (each file on one worker, so a module-scoped set-up
# is built once); starting the longest files first keeps the workers' ends close together.
LONGEST = ('test/test_reproduce.py', 'test/test_chaos_soak.py',
           'test/faults/test_lockstep_faults.py', 'test/test_run.py',
           'test/faults/test_bag_faults.py', 'test/test_send_trajectories.py',
           'test/test_compare.py', 'test/test_real_base.py', 'test/faults/test_cmd_vel_faults.py',
           'test/test_diff_drive_base.py')


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Collect the longest ROS test files first (the rest keep their order)."""
    rank = {path: i for i, path in enumerate(LONGEST)}
    items.sort(key=lambda item: rank.get(item.nodeid.split('::')[0], len(LONGEST)))

"""Shared fixtures: every test process gets its own ROS domain, kept on this host."""

from __future__ import annotations

import os

from unicycle_tracking.run.domain import DomainLease

# Set before anything initialises rclpy: a domain leased like a run's (held for the whole
# test process, so no `unicycle-tracking run` or other test process here shares it) and DDS
# discovery on localhost only, so parallel runs never cross-talk and nothing reaches a robot.
# The `run`s a test starts inherit the lease through the environment.
os.environ.pop('ROS_DOMAIN_ID', None)
_LEASE = DomainLease.take(None)
_LEASE.export(os.environ)
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_STATIC_PEERS', None)

"""Shared fixtures: every test process gets its own ROS domain, kept on this host."""

from __future__ import annotations

import os
import random

# Set before anything initialises rclpy: a domain of our own (1-100, never 0) and DDS
# discovery on localhost only, so parallel runs never cross-talk and nothing reaches a robot.
os.environ['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(1, 100))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_STATIC_PEERS', None)

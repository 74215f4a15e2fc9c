"""The QoS profiles of the stack's topics (one place, so nodes and the recorder agree)."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ['CONTROL_QOS', 'LATCHED_QOS', 'LOCKSTEP_QOS', 'STATE_QOS', 'control_qos']

# Realtime: reliable, keep-last 10. A real base's 50-100 Hz odometry never queues more, and
# a deeper queue would only deliver stale commands late.
_REALTIME = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                       history=HistoryPolicy.KEEP_LAST)
CONTROL_QOS = _REALTIME  # for realtime-only nodes (the diff-drive base)
# Lockstep: reliable, keep-last 1000, transient local. The control loop has one message in
# flight, but a reliable keep-last writer overwrites samples a slow reader (the recorder,
# during a VM stall of 150 ms at thousands of steps per second) has not acknowledged; 1000
# keeps them all. Transient local makes the start-up loss-free by construction: DDS matches
# the two ends of a link separately and asynchronously in each process, so a volatile reader
# can miss the first samples even when the writer already counts it as matched (step 0 lost,
# or heard by the controller but not by the recorder). A transient-local reader that matches
# late is sent the writer's history, so every reader of the lockstep QoS sees every step
# from step 0, whichever end matched first. (Volatile readers still match these writers.)
_LOCKSTEP = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                       history=HistoryPolicy.KEEP_LAST,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
LOCKSTEP_QOS = _LOCKSTEP  # for readers that must see every step from step 0 (tests, tools)
# The controller's state topics and /diagnostics: deep, so that a recorder loses nothing.
STATE_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                       history=HistoryPolicy.KEEP_LAST)


def control_qos(mode: str) -> QoSProfile:
    """Return the QoS of odom, reference, cmd_vel and /clock for a mode."""
    return _LOCKSTEP if mode == 'lockstep' else _REALTIME


# reference_path: latched (transient local), so that RViz, Foxglove and the controller get the
# current trajectory whenever they join.
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

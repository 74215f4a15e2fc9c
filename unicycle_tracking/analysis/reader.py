"""Reading a recorded run back from its bag, and recomputing the tracking errors with the core.

Only `odom`, `reference`, `reference/accel` and `cmd_vel` are needed: e, mu, alpha and D are
recomputed from the poses with the core's law, so a bag from a real robot (which has no
tracking/state) gives the same numbers as one recorded by this stack. A bag needs no ROS
install to read: rosbags carries the message definitions.
"""

from __future__ import annotations

import bisect
import contextlib
from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..core.alignment import ReferenceBuffer
from ..core.controller import quaternion_yaw
from ..core.errors import CoreError
from ..core.law import Gains, cascade_law, tracking_error
from ..core.profiles import ReferenceSample
from ..core.simulator import SimResult

__all__ = ['BagReadError', 'EndOfRun', 'RunData', 'TopicNames', 'end_of_run', 'load_run']


class BagReadError(CoreError):
    """A bag is missing, unreadable, or lacks the topics needed."""


@dataclass(frozen=True)
class TopicNames:
    """Where to find the four topics in a bag (absolute names)."""

    odom: str = '/odom'
    reference: str = '/reference'
    reference_accel: str = '/reference/accel'
    cmd_vel: str = '/cmd_vel'


@dataclass
class RunData:
    """A run as arrays (SimResult), plus what the bag says about the loop's health."""

    result: SimResult
    t0_ns: int
    topics: dict[str, dict[str, Any]] = field(default_factory=dict)
    latencies: np.ndarray = field(default_factory=lambda: np.zeros(0))
    missing_reference: int = 0  # odometry inside the reference's span without a sample
    before_reference: int = 0  # odometry before the first reference (before activation)
    after_reference: int = 0  # odometry after the reference ended
    dropped_reported: int = 0
    warnings: list[str] = field(default_factory=list)
    # The controller's time under an active command limit, as its diagnostics last said.
    saturated_time: float = 0.0
    end: EndOfRun | None = None


@dataclass(frozen=True)
class EndOfRun:
    """What happened after the last reference sample (the end of the trajectory).

    Stamps in ns. stop_ns: the first zero command stamped after the end (None: none was);
    driving: non-zero commands stamped after the first odometry past the end (the command
    answering the last odometry before the end may be stamped after the end);
    moved: odometry path length after the end (m), from the pose interpolated at the end.
    """

    reference_end_ns: int
    stop_ns: int | None
    driving: int
    moved: float
    odom_after: int


def end_of_run(odom: list[tuple[int, float, float, float, int]], reference_end_ns: int,
               cmds: list[tuple[int, float, float, int]]) -> EndOfRun:
    """Measure the stop after the end of the reference from odometry and commands (sorted)."""
    after = [c for c in cmds if c[0] > reference_end_ns]
    stop = next((c[0] for c in after if c[1] == 0.0 and c[2] == 0.0), None)
    first_odom = next((o[0] for o in odom if o[0] > reference_end_ns), None)
    driving = 0 if first_odom is None else sum(
        1 for c in after if c[0] > first_odom and (c[1], c[2]) != (0.0, 0.0))
    points: list[tuple[float, float]] = []
    count = 0
    previous = None
    for stamp, x, y, _, _ in odom:
        if not (math.isfinite(x) and math.isfinite(y)):
            continue
        if stamp > reference_end_ns:
            if not points and previous is not None:
                s = (reference_end_ns - previous[0]) / (stamp - previous[0])
                points.append((previous[1] + s * (x - previous[1]),
                               previous[2] + s * (y - previous[2])))
            points.append((x, y))
            count += 1
        else:
            previous = (stamp, x, y)
    moved = sum(math.dist(a, b) for a, b in zip(points, points[1:]))
    return EndOfRun(reference_end_ns, stop, driving, moved, count)


def _stamp(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def _yaw(q: Any) -> float:
    yaw = quaternion_yaw(q.x, q.y, q.z, q.w)
    return math.nan if yaw is None else yaw


def load_run(bag: str | Path, gains: Gains, *, names: TopicNames | None = None) -> RunData:
    """Read the four topics of a bag and recompute the run with `gains`.

    Raises BagReadError with a one-line message for a missing, empty or unreadable bag, or
    one without the needed topics.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import ReaderError
    from rosbags.typesys import Stores, get_typestore

    names = names or TopicNames()
    path = Path(bag)
    if not path.exists():
        raise BagReadError(f'{path}: no such bag')
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY))
        reader.open()
    except (ReaderError, Exception) as exc:  # rosbags raises several types for bad files
        hint = ''
        if path.is_dir() and any(path.glob('*.mcap')) and not (path / 'metadata.yaml').exists():
            hint = ' (no metadata.yaml: if the recorder was killed, run `unicycle-tracking ' \
                   'bag repair` first)'
        raise BagReadError(f'{path}: cannot read the bag: {exc}{hint}') from None
    try:
        return _read(reader, gains, names, path)
    finally:
        reader.close()


def _read(reader: Any, gains: Gains, names: TopicNames, path: Path) -> RunData:
    wanted = {names.odom, names.reference, names.reference_accel, names.cmd_vel,
              '/diagnostics'}
    present = {c.topic: c for c in reader.connections}
    missing = [t for t in (names.odom, names.reference) if t not in present]
    if missing:
        raise BagReadError(f'{path}: the bag has no {", ".join(missing)} topic '
                           f'(it has: {", ".join(sorted(present)) or "none"})')
    odom: list[tuple[int, float, float, float, int]] = []
    refs: dict[int, list[float]] = {}
    accels: dict[int, tuple[float, float]] = {}
    cmds: list[tuple[int, float, float, int]] = []
    receipts: dict[str, list[int]] = {}
    dropped = 0
    saturated = 0.0
    conns = [c for c in reader.connections if c.topic in wanted]
    for conn, log_ns, raw in reader.messages(connections=conns):
        receipts.setdefault(conn.topic, []).append(log_ns)
        msg = reader.deserialize(raw, conn.msgtype)
        if conn.topic == names.odom:
            p = msg.pose.pose
            odom.append((_stamp(msg), p.position.x, p.position.y, _yaw(p.orientation), log_ns))
        elif conn.topic == names.reference:
            p = msg.pose.pose
            refs[_stamp(msg)] = [p.position.x, p.position.y, _yaw(p.orientation),
                                 msg.twist.twist.linear.x, msg.twist.twist.angular.z]
        elif conn.topic == names.reference_accel:
            accels[_stamp(msg)] = (msg.accel.linear.x, msg.accel.angular.z)
        elif conn.topic == names.cmd_vel:
            twist = msg.twist if hasattr(msg, 'header') else msg
            stamp = _stamp(msg) if hasattr(msg, 'header') else log_ns
            cmds.append((stamp, twist.linear.x, twist.angular.z, log_ns))
        elif conn.topic == '/diagnostics':
            for status in msg.status:
                for kv in status.values:
                    if kv.key == 'dropped' and kv.value.isdigit():
                        dropped = max(dropped, int(kv.value))
                    elif kv.key == 'saturated_time':
                        with contextlib.suppress(ValueError):
                            saturated = max(saturated, float(kv.value))
    if not odom or not refs:
        raise BagReadError(f'{path}: {names.odom} or {names.reference} has no messages')
    odom.sort()
    buffer = ReferenceBuffer(capacity=len(refs) + 2)  # MAX_EXTRAPOLATION, as the controller
    for stamp in sorted(refs):
        x, y, th, v, w = refs[stamp]
        dv, dw = accels.get(stamp, (0.0, 0.0))
        buffer.add(stamp, ReferenceSample(stamp * 1e-9, x, y, th, v, w, dv, dw))
    # By stamp, then by receipt: of two commands with one stamp (the controller's last
    # command and the zero command it sends on exit) the first one received is the
    # law's; sorting whole tuples would pick the smaller v, i.e. the stop command.
    cmds.sort(key=lambda c: (c[0], c[3]))
    cmd_stamps = [c[0] for c in cmds]
    rows: list[tuple[float, float, float, float, ReferenceSample, Any]] = []
    latencies: list[int] = []
    missing_ref = before = after = 0
    first_ref, last_ref = min(refs), max(refs)
    last_stamp = None
    for stamp, x, y, th, log_ns in odom:
        if stamp == last_stamp or not (math.isfinite(x) and math.isfinite(y)
                                       and math.isfinite(th)):
            continue  # a re-sent lockstep step, or a pose the controller also dropped
        last_stamp = stamp
        # Past the last reference sample the trajectory has ended (the controller stops or
        # holds, core.ending): not tracked, so not extrapolated either.
        ref = buffer.at(stamp) if stamp <= last_ref else None
        if ref is None:
            if stamp < first_ref:
                before += 1
            elif stamp > last_ref:
                after += 1
            else:
                missing_ref += 1
            continue
        e_x, e_y, e_th = tracking_error(x, y, th, ref.x, ref.y, ref.theta)
        out = cascade_law(e_x, e_y, e_th, ref.v, ref.omega, ref.dv, ref.domega,
                          gains.k_e, gains.k_mu)
        i = bisect.bisect_left(cmd_stamps, stamp)
        if i < len(cmds):
            out = out._replace(v=cmds[i][1], omega=cmds[i][2])
            latencies.append(cmds[i][3] - log_ns)
        rows.append((stamp, x, y, th, ref, out))
    if not rows:
        raise BagReadError(f'{path}: no odometry sample has a reference at its stamp')
    topics = {}
    for topic, stamps in receipts.items():
        arr = np.asarray(stamps, dtype=np.int64)
        span = (arr[-1] - arr[0]) * 1e-9 if len(arr) > 1 else 0.0
        gaps = np.diff(arr) * 1e-9 if len(arr) > 1 else np.zeros(0)
        topics[topic] = {'count': int(len(arr)), 'rate_hz': (len(arr) - 1) / span if span else 0.0,
                         'max_gap_s': float(gaps.max()) if gaps.size else 0.0}
    # t = 0 at the first tracked sample (the first odometry with a reference at its stamp).
    t0 = rows[0][0]
    rows = [((stamp - t0) * 1e-9, *rest) for stamp, *rest in rows]
    return RunData(result=SimResult.from_rows(rows), t0_ns=t0, topics=topics,
                   latencies=np.asarray(latencies, dtype=float) * 1e-9,
                   missing_reference=missing_ref, before_reference=before,
                   after_reference=after, dropped_reported=dropped,
                   saturated_time=saturated, end=end_of_run(odom, max(refs), cmds))

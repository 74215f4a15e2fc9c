"""Reading a recorded run back from its bag, and recomputing the tracking errors with the core.

Only `odom`, `reference`, `reference/accel` and `cmd_vel` are needed: e, mu, alpha and D are
recomputed from the poses with the core's law, so a bag from a real robot (which has no
tracking/state) gives the same numbers as one recorded by this stack. A bag needs no ROS
install to read: rosbags carries the message definitions.

The bag is read once: the same pass collects what the loop-health report needs (receipt
statistics of every topic, odometry stamps, what the controller said it dropped) and the
goals the reference generator reported (analysis.goal_log; `read_goals` reads only those, for
a bag with nothing to track).
"""

from __future__ import annotations

import bisect
import contextlib
from dataclasses import dataclass, field
import math
from pathlib import Path
import re
from typing import Any, Sequence

import numpy as np

from ..core.controller.state_layout import state_fields
from ..core.controller.status_keys import DROPPED, DROPPED_PREFIX, parse_drop_key
from ..core.errors import CoreError
from ..core.geometry import anchored_pose, quaternion_yaw
from ..core.law.cascade import Gains, cascade_law, tracking_error
from ..core.naming import ROOT, resolve_name, strip_namespace
from ..core.reference.alignment import ReferenceBuffer
from ..core.reference.profile import ReferenceSample
from ..core.sim.pure import SimResult
from .goal_log import GoalLog, GoalRow, is_trajectory_status

__all__ = ['GAP_FACTOR', 'BagReadError', 'ControllerReport', 'EndOfRun', 'RunData', 'TopicNames',
           'TopicStats', 'end_of_run', 'load_run', 'read_goals']

# A receipt interval longer than this many times the topic's median interval is a gap.
GAP_FACTOR = 2.0
STATE_TOPIC = 'tracking/state'  # in the robot's namespace
DIAGNOSTICS_TOPIC = '/diagnostics'
# The generator's latched status (its namespace, if any, before it), and its type.
STATUS_SUFFIX = 'reference_trajectory/status'
STATUS_TYPE = 'diagnostic_msgs/msg/DiagnosticStatus'
DIAGNOSTICS_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'


class BagReadError(CoreError):
    """A bag is missing, unreadable, or lacks the topics needed."""


@dataclass(frozen=True)
class TopicNames:
    """Where to find the four topics in a bag (absolute names)."""

    odom: str = '/odom'
    reference: str = '/reference'
    reference_accel: str = '/reference/accel'
    cmd_vel: str = '/cmd_vel'
    # The robot's namespace: its tracking/state and status topics, and its statuses on the
    # shared /diagnostics (core.naming), are read; other robots' are left out.
    namespace: str = ROOT

    @property
    def state(self) -> str:
        """The controller's tracking/state topic in the robot's namespace."""
        return resolve_name(self.namespace, STATE_TOPIC)

    def owns_status_topic(self, topic: str) -> bool:
        """Whether a generator status topic is this robot's (in the root: any one)."""
        return self.namespace == ROOT or topic == resolve_name(self.namespace, STATUS_SUFFIX)


@dataclass(frozen=True)
class TopicStats:
    """Receipt statistics of one topic, from the recorder's log times (its clock).

    rate_hz is (count - 1) over the span of receipts and max_gap_s the longest interval
    (None below two messages); gaps counts the intervals longer than GAP_FACTOR times the
    median of the topic's non-zero intervals (0 below three messages).
    """

    type: str | None
    count: int
    rate_hz: float | None
    max_gap_s: float | None
    gaps: int

    @classmethod
    def from_receipts(cls, msgtype: str | None, log_ns: Sequence[int]) -> TopicStats:
        """Return the statistics of one topic's receipt times (ns, in the order received)."""
        arr = np.asarray(log_ns, dtype=np.int64)
        intervals = np.diff(arr) * 1e-9
        span = float(arr[-1] - arr[0]) * 1e-9 if len(arr) > 1 else 0.0
        gaps = 0
        positive = intervals[intervals > 0.0]  # messages received together count once
        if intervals.size >= 2 and positive.size:
            median = float(np.median(positive))
            gaps = int(np.count_nonzero(intervals > GAP_FACTOR * median))
        return cls(msgtype, int(len(arr)),
                   float((len(arr) - 1) / span) if span > 0.0 else None,
                   float(intervals.max()) if intervals.size else None, gaps)


@dataclass(frozen=True)
class ControllerReport:
    """What the controller said it dropped, on /tracking/state and /diagnostics.

    dropped is the largest count either reported (None if neither did); non_finite the sum
    of the per-reason counts ending in ':non_finite'; dropped_by_reason the largest count
    of each `dropped_<reason>` key of /diagnostics; source names the topics that reported.
    """

    dropped: int | None = None
    non_finite: int | None = None
    dropped_by_reason: dict[str, int] = field(default_factory=dict)
    source: str | None = None


@dataclass
class RunData:
    """A run as arrays (SimResult), plus what the bag says about the loop's health."""

    result: SimResult
    t0_ns: int
    # Receipt statistics of every topic of the bag (those without messages have count 0).
    topics: dict[str, TopicStats] = field(default_factory=dict)
    latencies: np.ndarray = field(default_factory=lambda: np.zeros(0))
    missing_reference: int = 0  # odometry inside the reference's span without a sample
    before_reference: int = 0  # odometry before the first reference (before activation)
    after_reference: int = 0  # odometry after the reference ended
    # Odometry messages with a finite pose, and how many distinct stamps they carry.
    odom_messages: int = 0
    distinct_odom_stamps: int = 0
    # Odometry poses with NaN/Inf (skipped).
    odom_non_finite: int = 0
    controller: ControllerReport = field(default_factory=ControllerReport)
    # The message of the last WARN or ERROR of each /diagnostics status other than the
    # controller's bound monitor (e.g. the plant naming a second cmd_vel publisher).
    node_warnings: dict[str, str] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    # The controller's time under an active command limit, as its diagnostics last said.
    saturated_time: float = 0.0
    end: EndOfRun | None = None
    # Messages skipped on the needed topics, by '<topic>: <reason>' (non-finite, undecodable,
    # not a unit quaternion, ...): each is a warning of inspect.
    skipped: dict[str, int] = field(default_factory=dict)
    # The first ERROR of each kind the controller's bound monitor reported on /diagnostics
    # (stamp ns, message): stale odometry (the robot stopped), D <= 0.
    controller_errors: list[tuple[int, str]] = field(default_factory=list)
    # The trajectories received, as goals with their outcomes (times from the bag's start).
    goals: list[GoalRow] = field(default_factory=list)


@dataclass(frozen=True)
class EndOfRun:
    """What happened after the last reference sample (the end of the trajectory).

    Stamps in ns. stop_ns: the first zero command stamped after the end (None: none was);
    driving: commands that move the robot, stamped after the first odometry past the end
    (the command answering the last odometry before the end may be stamped after the end),
    other than a stop within the rate limits (each slower than the one before) and a turn
    in place to the final heading (v = 0: `turning`, core.controller.ending);
    moved: odometry path length after the end (m), from the pose interpolated at the end.
    """

    reference_end_ns: int
    stop_ns: int | None
    driving: int
    moved: float
    odom_after: int
    # The run was stopped before the reference ended: the controller's last command, a zero
    # (its exit's), stamped before the end, and no command after it (None otherwise).
    stopped_before_end_ns: int | None = None
    turning: int = 0


def end_of_run(odom: list[tuple[int, float, float, float, int]], reference_end_ns: int,
               cmds: list[tuple[int, float, float, int]],
               last_sample_ns: int | None = None) -> EndOfRun:
    """Measure the stop after the end of the reference from odometry and commands (sorted).

    last_sample_ns: the last reference sample (default: the end). A last command that is a
    zero stamped before it means the run was stopped before the reference ended.
    """
    after = [c for c in cmds if c[0] > reference_end_ns]
    stop = next((c[0] for c in after if c[1] == 0.0 and c[2] == 0.0), None)
    first_odom = next((o[0] for o in odom if o[0] > reference_end_ns), None)
    driving = turning = 0
    previous_v: float | None = None
    for c in after:
        if first_odom is not None and c[0] > first_odom and (c[1], c[2]) != (0.0, 0.0):
            if c[1] == 0.0:
                turning += 1  # in place, to the final heading
            elif previous_v is None or abs(c[1]) >= abs(previous_v):
                driving += 1  # not slowing down
        previous_v = c[1]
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
    stopped_before = None
    last = reference_end_ns if last_sample_ns is None else last_sample_ns
    if not after and cmds and cmds[-1][1] == 0.0 and cmds[-1][2] == 0.0 \
            and cmds[-1][0] < last:  # at the last sample: the last step's exit zero
        stopped_before = cmds[-1][0]
    return EndOfRun(reference_end_ns, stop, driving, moved, count, stopped_before, turning)


def _stamp(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def load_run(bag: str | Path, gains: Gains, *, names: TopicNames | None = None) -> RunData:
    """Read the four topics of a bag and recompute the run with `gains`.

    Raises BagReadError with a one-line message for a missing, empty or unreadable bag, or
    one without the needed topics.
    """
    names = names or TopicNames()
    path = Path(bag)
    reader, notes = _open(path)
    try:
        run = _read(reader, gains, names, path)
    finally:
        reader.close()
    run.warnings[:0] = notes
    return run


def read_goals(bag: str | Path, namespace: str = ROOT) -> list[GoalRow]:
    """Return the goals the bag's trajectory statuses record (see analysis.goal_log).

    Reads only /diagnostics and the generator's status topic: for a bag without anything to
    track (a bring-up no trajectory reached), where load_run refuses. Only the statuses of
    the robot in `namespace` count. Raises BagReadError.
    """
    path = Path(bag)
    reader, _ = _open(path)
    names = TopicNames(namespace=namespace)
    try:
        log = GoalLog(namespace)
        wanted = [c for c in reader.connections if _is_status_topic(c.topic, c.msgtype)
                  and (c.topic == DIAGNOSTICS_TOPIC or names.owns_status_topic(c.topic))]
        for conn, log_ns, raw in reader.messages(connections=wanted) if wanted else ():
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception:  # noqa: BLE001 - rosbags raises several types for bad bytes
                continue
            _add_statuses(log, conn.msgtype, msg, log_ns)
        return log.rows(int(reader.start_time))
    finally:
        reader.close()


def _is_status_topic(topic: str, msgtype: str) -> bool:
    """Whether a topic carries trajectory statuses: /diagnostics, or the generator's own."""
    return (topic == DIAGNOSTICS_TOPIC and msgtype == DIAGNOSTICS_TYPE) \
        or (topic.endswith(STATUS_SUFFIX) and msgtype == STATUS_TYPE)


def _add_statuses(log: GoalLog, msgtype: str, msg: Any, log_ns: int) -> None:
    for status in (msg.status if msgtype == DIAGNOSTICS_TYPE else [msg]):
        name = strip_namespace(status.name, log.namespace)
        if name is not None:
            log.add(log_ns, name, status.hardware_id, status.message,
                    {kv.key: kv.value for kv in status.values})


def _own_statuses(msg: Any, namespace: str) -> list[tuple[str, Any]]:
    """Return (name in the root namespace, status) of the robot's statuses in a message."""
    owned = []
    for status in msg.status:
        name = strip_namespace(status.name, namespace)
        if name is not None:
            owned.append((name, status))
    return owned


def _open(path: Path) -> tuple[Any, list[str]]:
    """Open a bag; return the reader and notes for the warnings. Raises BagReadError."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import ReaderError
    from rosbags.typesys import Stores, get_typestore

    if not path.exists():
        raise BagReadError(f'{path}: no such bag')
    notes: list[str] = []
    reader: Any
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY))
        reader.open()
    except (ReaderError, Exception) as exc:  # rosbags raises several types for bad files
        # AnyReader builds its types from every definition in the bag: one topic of a type
        # it cannot build (a custom message whose definition does not parse, or whose hash
        # does not match it) refuses the whole bag. The topics read here are standard types.
        reader = _StandardTypesReader.open_or_none(path)
        if reader is None:
            hint = ''
            if path.is_dir() and any(path.glob('*.mcap')) \
                    and not (path / 'metadata.yaml').exists():
                hint = ' (no metadata.yaml: if the recorder was killed, run ' \
                       '`unicycle-tracking bag repair` first)'
            elif 'files are missing' in str(exc):
                hint = ' (metadata.yaml names other files than the folder has: ' \
                       '`unicycle-tracking bag repair` rewrites it)'
            encodings = _foreign_schema_encodings(path)
            if encodings:
                raise BagReadError(
                    f'{path}: cannot read the bag: {encodings}; a ROS 2 bag describes its '
                    f'types as {" or ".join(ROS2_SCHEMA_ENCODINGS)}') from None
            raise BagReadError(f'{path}: cannot read the bag: {exc}{hint}') from None
        error = ' '.join(str(exc).split()) or type(exc).__name__
        others = sorted(f'{c.topic} ({c.msgtype})' for c in reader.connections
                        if c.msgtype not in reader.typestore.fielddefs)
        notes.append(f'the message definitions in the bag could not all be used ({error}): '
                     'read with the standard ROS 2 Jazzy types'
                     + (f'; not read: {", ".join(others)}' if others else ''))
    return reader, notes


ROS2_SCHEMA_ENCODINGS = ('ros2msg', 'ros2idl')


def _foreign_schema_encodings(path: Path) -> str:
    """Name the topics whose MCAP schema encoding is not ROS 2's ('' if none or unreadable)."""
    from mcap.reader import make_reader

    files = sorted(path.glob('*.mcap')) if path.is_dir() else [path]
    found: list[str] = []
    for file in files:
        try:
            with file.open('rb') as stream:
                summary = make_reader(stream).get_summary()
        except Exception:  # noqa: BLE001 - a damaged file: the caller reports the first error
            continue
        if summary is None:
            continue
        for channel in summary.channels.values():
            schema = summary.schemas.get(channel.schema_id)
            if schema is not None and schema.encoding not in ROS2_SCHEMA_ENCODINGS:
                found.append(f'the schema of {channel.topic} ({schema.name}) is encoded as '
                             f'{schema.encoding!r}')
    return ', '.join(sorted(set(found)))


class _StandardTypesReader:
    """A rosbag2 bag read with the standard ROS 2 Jazzy types, not the bag's definitions.

    The interface of AnyReader that _read uses: connections, messages(), deserialize().
    """

    def __init__(self, reader: Any, typestore: Any) -> None:
        self._reader = reader
        self.typestore = typestore
        self.connections = list(reader.connections)

    @classmethod
    def open_or_none(cls, path: Path) -> _StandardTypesReader | None:
        """Return the bag opened, or None if it does not open this way either."""
        from rosbags.rosbag2 import Reader
        from rosbags.typesys import Stores, get_typestore

        try:
            reader = Reader(path)
            reader.open()
        except Exception:  # noqa: BLE001 - the caller reports AnyReader's error
            return None
        return cls(reader, get_typestore(Stores.ROS2_JAZZY))

    @property
    def start_time(self) -> int:
        return int(self._reader.start_time)

    def messages(self, connections: Any = ()) -> Any:
        return self._reader.messages(connections=connections)

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        return self.typestore.deserialize_cdr(raw, msgtype)

    def close(self) -> None:
        self._reader.close()


# The message types inspect reads on its four topics (a cmd_vel may be stamped or not).
NEEDED_TYPES = {
    'odom': ('nav_msgs/msg/Odometry',), 'reference': ('nav_msgs/msg/Odometry',),
    'reference_accel': ('geometry_msgs/msg/AccelStamped',),
    'cmd_vel': ('geometry_msgs/msg/TwistStamped', 'geometry_msgs/msg/Twist'),
}
_FLAGS = {'odom': '--odom-topic', 'reference': '--reference-topic',
          'reference_accel': '--reference-accel-topic', 'cmd_vel': '--cmd-vel-topic'}
# A reference gap longer than this (s), and than REFERENCE_GAP_FACTOR reference intervals, is
# a gap in the trajectory: the odometry inside it is not tracked (as the controller, which
# stops after reference_timeout, 0.5 s by default, without a sample), not interpolated across.
REFERENCE_GAP_MIN = 0.5
REFERENCE_GAP_FACTOR = 10.0


def _check_types(types: dict[str, str], names: TopicNames, path: Path) -> None:
    """Refuse a needed topic of another type, naming the type needed and the flag."""
    for role, needed in NEEDED_TYPES.items():
        topic = getattr(names, role)
        msgtype = types.get(topic)
        if msgtype is not None and msgtype not in needed:
            raise BagReadError(
                f'{path}: {topic} is {msgtype}; inspect needs {" or ".join(needed)} there '
                f'(choose another topic with {_FLAGS[role]})')


def _span(stamps: Sequence[int]) -> str:
    return f'{min(stamps) * 1e-9:.3f} to {max(stamps) * 1e-9:.3f} s' if stamps else 'none'


class _Skips:
    """Messages skipped while reading, by topic and reason (e.g. '/odom: non-finite pose')."""

    def __init__(self) -> None:
        self.counts: dict[str, int] = {}

    def add(self, topic: str, reason: str) -> None:
        key = f'{topic}: {reason}'
        self.counts[key] = self.counts.get(key, 0) + 1

    @staticmethod
    def warning(key: str, n: int) -> str:
        """Return e.g. '/odom: 3 messages skipped (undecodable)'."""
        topic, reason = key.split(': ', 1)
        return f'{topic}: {n} message{"s" if n > 1 else ""} skipped ({reason})'


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def _pose_of(msg: Any, topic: str, skips: _Skips, non_finite: str, *also: float
             ) -> tuple[float, float, float] | None:
    """Return (x, y, yaw) of an Odometry, or None with the reason counted in skips.

    `also` are values that must be finite too (the reference's twist); `non_finite` names
    the reason when one is not.
    """
    p = msg.pose.pose
    q = p.orientation
    if not _finite(p.position.x, p.position.y, q.x, q.y, q.z, q.w, *also):
        skips.add(topic, non_finite)
        return None
    yaw = quaternion_yaw(q.x, q.y, q.z, q.w)
    if yaw is None:
        skips.add(topic, 'orientation not a unit quaternion')
        return None
    return p.position.x, p.position.y, yaw


def _read(reader: Any, gains: Gains, names: TopicNames, path: Path) -> RunData:
    present = {c.topic: c for c in reader.connections}
    missing = [t for t in (names.odom, names.reference) if t not in present]
    if missing:
        flags = ' or '.join(_FLAGS[role] for role in ('odom', 'reference')
                            if getattr(names, role) in missing)
        raise BagReadError(f'{path}: the bag has no {", ".join(missing)} topic '
                           f'(it has: {", ".join(sorted(present)) or "none"}; '
                           f'name the topic with {flags})')
    types = {c.topic: c.msgtype for c in reader.connections}
    _check_types(types, names, path)
    skips = _Skips()
    odom: list[tuple[int, float, float, float, int]] = []
    odom_stamps: list[int] = []
    odom_all_stamps: list[int] = []
    refs: dict[int, list[float]] = {}
    ref_all_stamps: list[int] = []
    accels: dict[int, tuple[float, float]] = {}
    cmds: list[tuple[int, float, float, int]] = []
    unstamped_cmd = False
    last_odom: tuple[int, int] | None = None  # (receipt, stamp) of the latest odometry
    receipts: dict[str, list[int]] = {}
    state_dropped: int | None = None
    diag: dict[str, int] = {}
    saturated = 0.0
    node_warnings: dict[str, str] = {}
    anchors: dict[int, Anchor] = {}
    controller_errors: dict[str, tuple[int, str]] = {}  # the first of each kind, by stamp
    # The generator's latched nav_msgs/Path: its last pose is the end the controller stops at.
    path_topic = f'{names.reference}_path'
    announced_end: tuple[int, int] | None = None  # (receipt, end stamp) of the newest path
    needed = {names.odom, names.reference, names.reference_accel, names.cmd_vel}
    if types.get(path_topic) == 'nav_msgs/msg/Path':
        needed.add(path_topic)
    goals = GoalLog(names.namespace)
    status_topics = {t for t, m in types.items() if t != DIAGNOSTICS_TOPIC
                     and _is_status_topic(t, m) and names.owns_status_topic(t)}
    for conn, log_ns, raw in reader.messages():
        topic = conn.topic
        receipts.setdefault(topic, []).append(log_ns)
        if topic not in needed and topic not in (names.state, DIAGNOSTICS_TOPIC) \
                and topic not in status_topics:
            continue
        try:
            msg = reader.deserialize(raw, conn.msgtype)
        except Exception:  # noqa: BLE001 - rosbags raises several types for bad bytes
            skips.add(topic, 'undecodable')
            continue
        if topic == names.odom:
            stamp = _stamp(msg)
            odom_all_stamps.append(stamp)
            pose = _pose_of(msg, topic, skips, 'non-finite pose')
            if pose is None:
                continue
            odom_stamps.append(stamp)
            odom.append((stamp, *pose, log_ns))
            last_odom = (log_ns, stamp)
        elif topic == names.reference:
            stamp = _stamp(msg)
            ref_all_stamps.append(stamp)
            twist = msg.twist.twist
            pose = _pose_of(msg, topic, skips, 'non-finite sample',
                            twist.linear.x, twist.angular.z)
            if pose is not None:
                refs[stamp] = [*pose, twist.linear.x, twist.angular.z]
        elif topic == names.reference_accel:
            if not _finite(msg.accel.linear.x, msg.accel.angular.z):
                skips.add(topic, 'non-finite sample')
                continue
            accels[_stamp(msg)] = (msg.accel.linear.x, msg.accel.angular.z)
        elif topic == names.cmd_vel:
            stamped = hasattr(msg, 'header')
            twist = msg.twist if stamped else msg
            if not _finite(twist.linear.x, twist.angular.z):
                skips.add(topic, 'non-finite command')
                continue
            if stamped:
                stamp = _stamp(msg)
            elif last_odom is not None:
                # A Twist has no stamp: it answers the latest odometry received before it,
                # and takes that odometry's stamp (the recorder's clock and the stamps may
                # differ: sim-time stamps and wall-clock receipts, say).
                unstamped_cmd = True
                stamp = last_odom[1]
            else:
                skips.add(topic, 'unstamped command before any odometry')
                continue
            cmds.append((stamp, twist.linear.x, twist.angular.z, log_ns))
        elif topic == path_topic:
            if msg.poses and (announced_end is None or log_ns >= announced_end[0]):
                announced_end = (log_ns, _stamp(msg.poses[-1]))
        elif topic == names.state and conn.msgtype == 'std_msgs/msg/Float64MultiArray':
            fields = state_fields(msg.layout.dim[0].label if msg.layout.dim else '')
            index = fields.index('dropped') if 'dropped' in fields else None
            if index is not None and index < len(msg.data) and math.isfinite(msg.data[index]):
                state_dropped = max(state_dropped or 0, int(msg.data[index]))
        elif topic in status_topics:
            _add_statuses(goals, conn.msgtype, msg, log_ns)
        elif topic == DIAGNOSTICS_TOPIC and conn.msgtype == DIAGNOSTICS_TYPE:
            _add_statuses(goals, conn.msgtype, msg, log_ns)
            for name, status in _own_statuses(msg, names.namespace):
                for kv in status.values:
                    if (kv.key == DROPPED or parse_drop_key(kv.key) is not None) \
                            and kv.value.isdigit():
                        diag[kv.key] = max(diag.get(kv.key, 0), int(kv.value))
                    elif kv.key == 'saturated_time':
                        with contextlib.suppress(ValueError):
                            saturated = max(saturated, float(kv.value))
                if name.endswith('bound monitor'):
                    anchor = _anchor_of({kv.key: kv.value for kv in status.values})
                    if anchor is not None:
                        anchors[anchor[0]] = anchor
                    if _level(status.level) >= 2:  # ERROR: stale odometry, D <= 0, ...
                        # One per kind: the message without its numbers.
                        kind = re.sub(r'[-+]?\d[\d.e+-]*', '#', status.message)
                        controller_errors.setdefault(kind, (_stamp(msg), status.message))
                elif _level(status.level) >= 1 and not _goal_reported(status):
                    node_warnings[name] = status.message
    odom_non_finite = skips.counts.get(f'{names.odom}: non-finite pose', 0)
    _check_usable(path, names, odom, odom_all_stamps, refs, ref_all_stamps, skips)
    unanchored = 0
    if anchors:
        # The controller anchors the first sample it handles once active; samples before it
        # (published while it was not yet handling them) were never tracked: not ours either.
        first_anchor = min(anchors)
        unanchored = sum(1 for stamp in refs if stamp < first_anchor)
        refs = _anchored({s: r for s, r in refs.items() if s >= first_anchor}, anchors)
        if not refs:
            raise BagReadError(f'{path}: no {names.reference} sample at or after the anchor '
                               'the controller reported: nothing was tracked')
    odom.sort()
    buffer = ReferenceBuffer(capacity=len(refs) + 2)  # MAX_EXTRAPOLATION, as the controller
    ref_stamps = sorted(refs)
    for stamp in ref_stamps:
        x, y, th, v, w = refs[stamp]
        dv, dw = accels.get(stamp, (0.0, 0.0))
        buffer.add(stamp, ReferenceSample(stamp * 1e-9, x, y, th, v, w, dv, dw))
    gap_ns = _reference_gap_ns(ref_stamps)
    # By stamp, then by receipt: of two commands with one stamp (the controller's last
    # command and the zero command it sends on exit) the first one received is the
    # law's; sorting whole tuples would pick the smaller v, i.e. the stop command.
    cmds.sort(key=lambda c: (c[0], c[3]))
    cmd_stamps = [c[0] for c in cmds]
    rows: list[tuple[float, float, float, float, ReferenceSample, Any]] = []
    latencies: list[int] = []
    missing_ref = before = after = 0
    first_ref, last_ref = ref_stamps[0], ref_stamps[-1]
    last_stamp = None
    for stamp, x, y, th, log_ns in odom:
        if stamp == last_stamp:
            continue  # a re-sent lockstep step (or a repeated stamp: counted by inspect)
        last_stamp = stamp
        # Past the last reference sample the trajectory has ended (the controller stops or
        # holds, core.controller.ending): not tracked, so not extrapolated either.
        ref = buffer.at(stamp) if first_ref <= stamp <= last_ref else None
        if ref is not None and _in_gap(ref_stamps, stamp, gap_ns):
            ref = None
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
        raise BagReadError(
            f'{path}: no odometry sample has a reference at its stamp (odometry stamped '
            f'{_span(odom_stamps)}, the reference {_span(ref_stamps)}: '
            'are both stamped on the same clock?)')
    warnings = [skips.warning(key, n) for key, n in skips.counts.items()
                if not key.endswith(': non-finite pose')]  # inspect reports those itself
    if anchors:
        warnings.append(f'the reference was anchored to the robot ({len(anchors)} '
                        f'anchor{"s" if len(anchors) > 1 else ""} on {DIAGNOSTICS_TOPIC}): the '
                        'errors are against the anchored reference, as the controller tracked '
                        f'it; {names.reference} in the bag is the unanchored one'
                        + (f'; {unanchored} sample(s) before the anchor are not tracked'
                           if unanchored else ''))
    if unstamped_cmd:
        warnings.append(f'{names.cmd_vel} is an unstamped Twist: each command is taken as '
                        'the answer to the latest odometry received before it')
    topics = {topic: TopicStats.from_receipts(types.get(topic), receipts[topic])
              for topic in sorted(receipts)}
    for topic, msgtype in types.items():
        topics.setdefault(topic, TopicStats(msgtype, 0, None, None, 0))
    # t = 0 at the first tracked sample (the first odometry with a reference at its stamp).
    t0 = rows[0][0]
    rows = [((stamp - t0) * 1e-9, *rest) for stamp, *rest in rows]
    return RunData(result=SimResult.from_rows(rows), t0_ns=t0, topics=topics,
                   latencies=np.asarray(latencies, dtype=float) * 1e-9,
                   missing_reference=missing_ref, before_reference=before,
                   after_reference=after, odom_messages=len(odom_stamps),
                   distinct_odom_stamps=len(set(odom_stamps)),
                   odom_non_finite=odom_non_finite,
                   controller=_controller_report(state_dropped, diag, names.state),
                   node_warnings=node_warnings, warnings=warnings, saturated_time=saturated,
                   end=end_of_run(odom, _end_of_reference(last_ref, announced_end), cmds,
                                  last_ref),
                   skipped=dict(skips.counts),
                   controller_errors=sorted(controller_errors.values()),
                   goals=goals.rows(int(reader.start_time)))


def _goal_reported(status: Any) -> bool:
    """Whether a WARN status is a goal's outcome, which the goal table reports instead.

    A goal missed, replaced, stopped or refused; an accepted one with a warning (a start
    outside the admissible region) stays a warning.
    """
    if not is_trajectory_status(status.name, status.hardware_id):
        return False
    event = next((kv.value for kv in status.values if kv.key == 'goal_event'), None)
    return event is not None and event != 'accepted'


# (anchor_stamp, until or None, (turn, x0, y0, robot_x, robot_y)): see TrackingCore.status.
Anchor = tuple[int, int | None, tuple[float, float, float, float, float]]


def _anchor_of(values: dict[str, str]) -> Anchor | None:
    """Return the anchor a controller status reports, or None (none, or malformed)."""
    try:
        turn, x0, y0, robot_x, robot_y = (float(v) for v in values['anchor'].split())
        stamp, until = int(values['anchor_stamp']), int(values['anchor_until'])
    except (KeyError, ValueError):
        return None
    if not _finite(turn, x0, y0, robot_x, robot_y):
        return None
    return stamp, None if until < 0 else until, (turn, x0, y0, robot_x, robot_y)


def _anchored(refs: dict[int, list[float]], anchors: dict[int, Anchor]
              ) -> dict[int, list[float]]:
    """Map each reference sample as the controller did: by the newest anchor before it."""
    starts = sorted(anchors)
    out = {}
    for stamp, (x, y, theta, v, w) in refs.items():
        i = bisect.bisect_right(starts, stamp) - 1
        if i >= 0:
            _, until, anchor = anchors[starts[i]]
            if until is None or stamp < until:
                x, y, theta = anchored_pose(anchor, x, y, theta)
        out[stamp] = [x, y, theta, v, w]
    return out


def _check_usable(path: Path, names: TopicNames, odom: list[Any], odom_stamps: list[int],
                  refs: dict[int, Any], ref_stamps: list[int], skips: _Skips) -> None:
    """Refuse a bag whose odometry or reference gives nothing to track, saying why."""
    for topic, usable, stamps in ((names.odom, odom, odom_stamps),
                                  (names.reference, refs, ref_stamps)):
        if len(stamps) > 1 and len(set(stamps)) == 1:
            raise BagReadError(
                f'{path}: the {len(stamps)} messages on {topic} all carry the stamp '
                f'{stamps[0] * 1e-9:.9g} s: their header stamps are not set (inspect needs '
                'stamped messages); or, in lockstep, the plant re-sent its first step '
                'all along: was the controller ever activated?')
        if not usable:
            why = [f'{n} {key.split(": ", 1)[1]}' for key, n in skips.counts.items()
                   if key.startswith(f'{topic}: ')]
            raise BagReadError(
                f'{path}: {topic} has no usable messages'
                + (f' ({len(stamps)} received: {", ".join(why)})' if why else ''))


def _end_of_reference(last_sample_ns: int, announced: tuple[int, int] | None) -> int:
    """Return where the trajectory ended, as the controller saw it.

    That is the announced end (the last pose of reference_path, where the controller stops)
    if it lies within a second after the last sample; else the last sample (a bag without
    the path, or a run stopped before the end).
    """
    if announced is not None and last_sample_ns <= announced[1] <= last_sample_ns + 10 ** 9:
        return announced[1]
    return last_sample_ns


def _reference_gap_ns(ref_stamps: list[int]) -> int:
    """Return the interval (ns) beyond which two reference samples bound a gap."""
    if len(ref_stamps) < 3:
        return 2 ** 62
    median = float(np.median(np.diff(np.asarray(ref_stamps, dtype=np.int64))))
    return round(max(REFERENCE_GAP_MIN * 1e9, REFERENCE_GAP_FACTOR * median))


def _in_gap(ref_stamps: list[int], stamp: int, gap_ns: int) -> bool:
    """Whether stamp lies strictly between two reference samples more than gap_ns apart."""
    i = bisect.bisect_left(ref_stamps, stamp)
    if i == 0 or i == len(ref_stamps) or ref_stamps[i] == stamp:
        return False
    return ref_stamps[i] - ref_stamps[i - 1] > gap_ns


def _level(level: Any) -> int:
    """Return a DiagnosticStatus level as an int (rosbags gives bytes or an int)."""
    if isinstance(level, (bytes, bytearray)):
        return level[0] if level else 0
    return int(level)


def _controller_report(state_dropped: int | None, diag: dict[str, int], state_topic: str
                       ) -> ControllerReport:
    by_reason = {k[len(DROPPED_PREFIX):]: v for k, v in sorted(diag.items())
                 if parse_drop_key(k) is not None}
    reported = [v for v in (state_dropped, diag.get(DROPPED)) if v is not None]
    return ControllerReport(
        dropped=max(reported) if reported else None,
        non_finite=sum(v for k, v in by_reason.items() if k.endswith(':non_finite'))
        if by_reason or reported else None,
        dropped_by_reason=by_reason,
        source=', '.join(t for t, v in ((state_topic, state_dropped),
                                        (DIAGNOSTICS_TOPIC, diag or None)) if v is not None)
        or None)

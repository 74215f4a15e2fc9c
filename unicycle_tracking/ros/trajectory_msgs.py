"""Messages of trajectories: the inputs (MultiDOFJointTrajectory, Path) and reference_path.

Conversions only: core.trajectory.timeline decides what is accepted. A MultiDOFJointTrajectory's
points carry one transform each (the base: translation x, y and the yaw of its rotation),
optionally one velocity (linear.x = v, angular.z = omega, in the body frame) and one
acceleration (linear.x = v', angular.z = omega'; used only where an end is at rest, as the
spline's end condition), and time_from_start; header.stamp is the start (zero: now). A Path
gives stamped poses (all stamps equal, as Nav2's planners stamp them, or zero: untimed).
"""

from __future__ import annotations

import math
from typing import Sequence

from builtin_interfaces.msg import Duration
from geometry_msgs.msg import PoseStamped, Transform, Twist
from nav_msgs.msg import Path
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from ..core.geometry import quaternion_yaw, yaw_quaternion
from ..core.trajectory.timeline import PathPose, TrajectoryError, TrajectoryInput
from .cdr import CdrError, CdrReader
from .conversions import ns_to_time, time_to_ns

__all__ = ['decode_multidof', 'decode_path', 'multidof_input', 'multidof_message', 'path_input',
           'path_message', 'point_count']

def _yaw(q: object, what: str) -> float:
    x, y, z, w = (float(getattr(q, k)) for k in ('x', 'y', 'z', 'w'))
    return _yaw_of(x, y, z, w, what)


def multidof_input(msg: MultiDOFJointTrajectory) -> TrajectoryInput:
    """Return what a MultiDOFJointTrajectory says; TrajectoryError for a malformed one."""
    xs: list[float] = []
    ys: list[float] = []
    thetas: list[float] = []
    times: list[float] = []
    vs: list[float] = []
    ws: list[float] = []
    dvs: list[float] = []
    dws: list[float] = []
    for i, point in enumerate(msg.points):
        if len(point.transforms) != 1:
            raise TrajectoryError(f'point {i} has {len(point.transforms)} transforms; one '
                                  '(the base) is expected')
        if len(point.velocities) > 1 or len(point.accelerations) > 1:
            raise TrajectoryError(f'point {i} has more than one velocity or acceleration')
        tr = point.transforms[0]
        xs.append(float(tr.translation.x))
        ys.append(float(tr.translation.y))
        thetas.append(_yaw(tr.rotation, f'point {i}'))
        times.append(point.time_from_start.sec + point.time_from_start.nanosec * 1e-9)
        if point.velocities:
            vs.append(float(point.velocities[0].linear.x))
            ws.append(float(point.velocities[0].angular.z))
        if point.accelerations:
            dvs.append(float(point.accelerations[0].linear.x))
            dws.append(float(point.accelerations[0].angular.z))
    with_twist = len(vs) == len(xs) and bool(xs)
    if vs and not with_twist:
        raise TrajectoryError(f'{len(vs)} of {len(xs)} points have a velocity; give all or none')
    with_accel = with_twist and len(dvs) == len(xs)
    return TrajectoryInput(
        frame_ids=(msg.header.frame_id,), stamp_ns=time_to_ns(msg.header.stamp),
        x=tuple(xs), y=tuple(ys), theta=tuple(thetas), time_from_start=tuple(times),
        v=tuple(vs) if with_twist else None, omega=tuple(ws) if with_twist else None,
        dv=tuple(dvs) if with_accel else None, domega=tuple(dws) if with_accel else None,
        kind='MultiDOFJointTrajectory')


def path_input(msg: Path) -> TrajectoryInput:
    """Return what a nav_msgs/Path says (poses, stamps, frames)."""
    frames = [msg.header.frame_id] + sorted({p.header.frame_id for p in msg.poses
                                              if p.header.frame_id})
    poses = msg.poses
    return TrajectoryInput(
        frame_ids=tuple(dict.fromkeys(frames)), stamp_ns=time_to_ns(msg.header.stamp),
        x=tuple(float(p.pose.position.x) for p in poses),
        y=tuple(float(p.pose.position.y) for p in poses),
        theta=tuple(_yaw(p.pose.orientation, f'pose {i}') for i, p in enumerate(poses)),
        pose_stamps_ns=tuple(time_to_ns(p.header.stamp) for p in poses), use_heading=False,
        kind='Path')


def path_message(frame_id: str, stamp_ns: int, poses: Sequence[PathPose]) -> Path:
    """Return nav_msgs/Path with each pose stamped (stamp_ns, x, y, theta) in frame_id.

    A stamp of 0 for a pose leaves its header stamp zero (an untimed path).
    """
    msg = Path()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    out = []
    for stamp, x, y, theta in poses:
        pose = PoseStamped()
        pose.header.stamp = ns_to_time(stamp)
        pose.header.frame_id = frame_id
        pose.pose.position.x = x
        pose.pose.position.y = y
        q = pose.pose.orientation
        q.x, q.y, q.z, q.w = yaw_quaternion(theta)
        out.append(pose)
    msg.poses = out
    return msg


def multidof_message(frame_id: str, stamp_ns: int, t: Sequence[float], x: Sequence[float],
                     y: Sequence[float], theta: Sequence[float],
                     v: Sequence[float] | None = None, omega: Sequence[float] | None = None,
                     dv: Sequence[float] | None = None, domega: Sequence[float] | None = None,
                     joint: str = 'base_link') -> MultiDOFJointTrajectory:
    """Return a MultiDOFJointTrajectory of one joint (the base) through the given samples."""
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.joint_names = [joint]
    points = []
    for i, ti in enumerate(t):
        point = MultiDOFJointTrajectoryPoint()
        tr = Transform()
        tr.translation.x, tr.translation.y = float(x[i]), float(y[i])
        q = tr.rotation
        q.x, q.y, q.z, q.w = yaw_quaternion(float(theta[i]))
        point.transforms = [tr]
        if v is not None and omega is not None:
            twist = Twist()
            twist.linear.x, twist.angular.z = float(v[i]), float(omega[i])
            point.velocities = [twist]
        if dv is not None and domega is not None:
            accel = Twist()
            accel.linear.x, accel.angular.z = float(dv[i]), float(domega[i])
            point.accelerations = [accel]
        ns = round(ti * 1e9)
        point.time_from_start = Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        points.append(point)
    msg.points = points
    return msg


# Received trajectories as raw bytes: decoded on the generator's planning worker, not in the
# executor (rclpy takes ~50 ms to build the objects of a 2000-point trajectory, and the
# reference would pause for that long). The same TrajectoryInput as multidof_input and
# path_input; a test checks both against rclpy's own deserialisation.

def _yaw_of(x: float, y: float, z: float, w: float, what: str) -> float:
    """Return the yaw of a unit quaternion; NaN if not finite (the core reports it)."""
    if not all(math.isfinite(c) for c in (x, y, z, w)):
        return math.nan
    yaw = quaternion_yaw(x, y, z, w)
    if yaw is None:
        raise TrajectoryError(f'{what}: the rotation is not a unit quaternion (norm '
                              f'{math.sqrt(x * x + y * y + z * z + w * w):.4g})')
    return yaw


def decode_multidof(data: bytes) -> TrajectoryInput:
    """Return what a serialized MultiDOFJointTrajectory says (TrajectoryError if malformed)."""
    try:
        r = CdrReader(data, 'trajectory_msgs/MultiDOFJointTrajectory')
        stamp = r.time()
        frame = r.string()
        for _ in range(r.count(4)):  # joint_names
            r.string()
        n = r.count(16)
        xs, ys, thetas, times, vs, ws, dvs, dws = ([] for _ in range(8))
        for i in range(n):
            transforms = r.count(56)
            if transforms != 1:
                raise TrajectoryError(f'point {i} has {transforms} transforms; one (the base) '
                                      'is expected')
            x, y, _, qx, qy, qz, qw = r.doubles(7)
            velocities = r.count(48)
            twist = [r.doubles(6) for _ in range(velocities)]
            accelerations = r.count(48)
            accel = [r.doubles(6) for _ in range(accelerations)]
            if velocities > 1 or accelerations > 1:
                raise TrajectoryError(f'point {i} has more than one velocity or acceleration')
            ns = r.time()  # as sec + nanosec * 1e-9, the way multidof_input reads it
            times.append(ns // 1_000_000_000 + (ns % 1_000_000_000) * 1e-9)
            xs.append(x)
            ys.append(y)
            thetas.append(_yaw_of(qx, qy, qz, qw, f'point {i}'))
            if twist:
                vs.append(twist[0][0])
                ws.append(twist[0][5])
            if accel:
                dvs.append(accel[0][0])
                dws.append(accel[0][5])
    except CdrError as exc:
        raise TrajectoryError(f'malformed MultiDOFJointTrajectory: {exc}') from None
    with_twist = len(vs) == n and n > 0
    if vs and not with_twist:
        raise TrajectoryError(f'{len(vs)} of {n} points have a velocity; give all or none')
    with_accel = with_twist and len(dvs) == n
    return TrajectoryInput(
        frame_ids=(frame,), stamp_ns=stamp, x=tuple(xs), y=tuple(ys), theta=tuple(thetas),
        time_from_start=tuple(times), v=tuple(vs) if with_twist else None,
        omega=tuple(ws) if with_twist else None, dv=tuple(dvs) if with_accel else None,
        domega=tuple(dws) if with_accel else None, kind='MultiDOFJointTrajectory')


def decode_path(data: bytes) -> TrajectoryInput:
    """Return what a serialized nav_msgs/Path says (TrajectoryError if malformed)."""
    try:
        r = CdrReader(data, 'nav_msgs/Path')
        stamp = r.time()
        frames = [r.string()]
        xs, ys, thetas, stamps = [], [], [], []
        for i in range(r.count(64)):
            stamps.append(r.time())
            frame = r.string()
            if frame:
                frames.append(frame)
            x, y, _, qx, qy, qz, qw = r.doubles(7)
            xs.append(x)
            ys.append(y)
            thetas.append(_yaw_of(qx, qy, qz, qw, f'pose {i}'))
    except CdrError as exc:
        raise TrajectoryError(f'malformed Path: {exc}') from None
    return TrajectoryInput(
        frame_ids=tuple(dict.fromkeys([frames[0]] + sorted(set(frames[1:])))), stamp_ns=stamp,
        x=tuple(xs), y=tuple(ys), theta=tuple(thetas), pose_stamps_ns=tuple(stamps),
        use_heading=False, kind='Path')


def point_count(data: bytes, kind: str) -> int:
    """Return how many points (MultiDOFJointTrajectory) or poses (Path) the bytes hold.

    Cheap (the header only), for the executor; -1 for bytes it cannot read.
    """
    try:
        r = CdrReader(data, kind)
        r.time()
        r.string()
        if kind == 'MultiDOFJointTrajectory':
            for _ in range(r.count(4)):
                r.string()
            return r.count(16)
        return r.count(64)
    except CdrError:
        return -1

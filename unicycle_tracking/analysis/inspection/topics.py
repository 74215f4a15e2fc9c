"""Topic discovery: which topics of the bag are the odometry, reference, accelerations, cmd_vel.

From run.json, a namespace, the types in the bag (a bag without run.json), or the defaults;
flags replace single roles.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

from ...core.naming import ROOT, resolve_name
from ..reader import TopicNames
from .errors import InspectError, SeveralRobotsError
from .run_info import load_run_json, recorded_namespace, run_info_path

__all__ = ['ROLES', 'find_topics', 'names_in', 'normal_topic', 'recorded_names', 'topic_names']


ROLES = ('odom', 'reference', 'reference_accel', 'cmd_vel')


ODOMETRY = 'nav_msgs/msg/Odometry'


TWISTS = ('geometry_msgs/msg/Twist', 'geometry_msgs/msg/TwistStamped')


ACCEL = 'geometry_msgs/msg/AccelStamped'


def normal_topic(topic: str) -> str:
    """Return a topic name with its leading '/'."""
    return topic if topic.startswith('/') else '/' + topic


def recorded_names(bag: Path) -> TopicNames | None:
    """Return the topic names a `run` wrote into its run.json (remapped odom/cmd_vel)."""
    path = run_info_path(bag)
    if not path.is_file():
        return None
    try:
        topics = load_run_json(path).get('topics')
    except (InspectError, AttributeError):
        return None  # read_run_info says what is wrong with it
    if not isinstance(topics, dict):
        return None
    default = TopicNames()
    return TopicNames(**{k: str(topics.get(k, getattr(default, k)))
                         for k in ('odom', 'reference', 'reference_accel', 'cmd_vel')},
                      namespace=recorded_namespace(bag))


def names_in(namespace: str) -> TopicNames:
    """Return the stack's topic names in `namespace` (run's, unremapped)."""
    return TopicNames(resolve_name(namespace, 'odom'), resolve_name(namespace, 'reference'),
                      resolve_name(namespace, 'reference/accel'),
                      resolve_name(namespace, 'cmd_vel'), namespace=namespace)


def topic_names(folder: Path, state: str, names: TopicNames | None,
                 overrides: Mapping[str, str], namespace: str | None = None
                 ) -> tuple[TopicNames, str]:
    """Return the topics to read and where they came from (see inspect_bag)."""
    unknown = sorted(set(overrides) - set(ROLES))
    if unknown:
        raise InspectError(f'unknown topic role(s) {", ".join(unknown)}')
    if names is not None:
        source = 'arguments'
    else:
        recorded = recorded_names(folder)
        if recorded is not None and namespace in (None, recorded.namespace):
            names, source = recorded, 'run.json'
        elif namespace is not None:
            names, source = names_in(namespace), f'namespace {namespace}'
        else:
            found = find_topics(folder, overrides) if state == 'ok' else None
            names, source = (found, 'by type') if found is not None else \
                (TopicNames(), 'defaults')
    if overrides:
        names = TopicNames(**{**{r: getattr(names, r) for r in ROLES}, **overrides},
                           namespace=names.namespace)
        source += ' + command line'
    return TopicNames(*(normal_topic(getattr(names, r)) for r in ROLES),
                      namespace=names.namespace), source


def find_topics(folder: Path, given: Mapping[str, str] | None = None) -> TopicNames | None:
    """Find the four topics of a bag by their types (a bag without run.json).

    Roles in `given` ({role: name}, from flags) are taken as they are.
    The reference is /reference (else the one Odometry topic ending in /reference), the
    odometry the one other Odometry topic (or /odom among several), the command the one
    Twist or TwistStamped topic (or /cmd_vel among several), the accelerations /reference/accel
    or the one AccelStamped topic. Returns None for a bag that cannot be read here (the
    reader reports it). Raises InspectError when a choice is ambiguous, naming the flag.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    try:
        with AnyReader([folder], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            types = {c.topic: c.msgtype for c in reader.connections}
    except Exception:  # rosbags raises several types; load_run reports them
        return None
    default = TopicNames()
    given = {role: normal_topic(name) for role, name in (given or {}).items()}

    def pick(role: str, candidates: list[str], what: str) -> str:
        if role in given:
            return given[role]
        preferred = getattr(default, role)
        if len(candidates) == 1:
            return candidates[0]
        if preferred in candidates or not candidates:
            return preferred
        raise InspectError(f'{folder}: the bag has several {what} topics '
                           f'({", ".join(sorted(candidates))}) and no run.json: choose one '
                           f'with --{role.replace("_", "-")}-topic')

    odometry = sorted(t for t, m in types.items() if m == ODOMETRY)
    robots = sorted({t.rpartition('/')[0] or ROOT for t in odometry if t.endswith('/reference')})
    if len(robots) > 1 and 'reference' not in given:
        raise SeveralRobotsError(folder, robots)
    if len(robots) == 1 and robots[0] != ROOT and not given:
        return names_in(robots[0])  # one robot, in a namespace
    reference = pick('reference', [t for t in odometry if t.endswith('/reference')],
                     'reference')
    odom = pick('odom', [t for t in odometry if t != reference], 'odometry')
    cmd = pick('cmd_vel', sorted(t for t, m in types.items() if m in TWISTS), 'command')
    accel = pick('reference_accel', sorted(t for t, m in types.items() if m == ACCEL),
                 'reference acceleration')
    return TopicNames(odom, reference, accel, cmd)

"""Message schemas, QoS profiles and YAML text in the exact formats ROS 2 Jazzy rosbag2 writes."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
import json
import re
from typing import Any

from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore
import yaml

from .errors import InvalidQosError, UnknownMessageTypeError

__all__ = [
    'INFINITE_NS',
    'MessageSchema',
    'dump_qos_profiles',
    'dump_yaml',
    'jazzy_typestore',
    'normalize_msgtype',
    'normalize_qos_profiles',
    'qos_profile',
    'schema_for',
]

# RMW_DURATION_INFINITE in nanoseconds: written as ``sec: 9223372036, nsec: 854775807``.
INFINITE_NS = 2 ** 63 - 1

# The rmw_qos_*_policy_t enumerators in order, so that version 8 integers can be read too;
# the strings are those of rmw's qos_string_conversions, which metadata version 9 uses.
_POLICIES: dict[str, tuple[str, ...]] = {
    'history': ('system_default', 'keep_last', 'keep_all', 'unknown'),
    'reliability': ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available'),
    'durability': ('system_default', 'transient_local', 'volatile', 'unknown', 'best_available'),
    'liveliness': ('system_default', 'automatic', 'manual_by_node', 'manual_by_topic', 'unknown',
                   'best_available'),
}
_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')
_QOS_KEYS = ('history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
             'liveliness', 'liveliness_lease_duration', 'avoid_ros_namespace_conventions')


@dataclass(frozen=True)
class MessageSchema:
    """A message type as rosbag2 stores it in an MCAP schema record."""

    # Type name, for example ``nav_msgs/msg/Odometry``.
    msgtype: str
    # Schema encoding: ``ros2msg``.
    encoding: str
    # Complete definition: the type's .msg text, then each dependency after a delimiter.
    text: str
    # REP 2011 type hash, ``RIHS01_<sha256 hex>``.
    type_hash: str


@lru_cache(maxsize=1)
def jazzy_typestore() -> Typestore:
    """Return the (cached) rosbags type store with every ROS 2 Jazzy message definition."""
    return get_typestore(Stores.ROS2_JAZZY)


def normalize_msgtype(msgtype: str) -> str:
    """Return ``pkg/msg/Type`` for ``pkg/msg/Type`` or ``pkg/Type``; raise on other forms."""
    parts = msgtype.split('/')
    if len(parts) == 2 and all(parts):
        return f'{parts[0]}/msg/{parts[1]}'
    if len(parts) == 3 and all(parts) and parts[1] in ('msg', 'srv', 'action'):
        return msgtype
    raise UnknownMessageTypeError(
        f'malformed message type {msgtype!r}: expected "package/msg/Type"')


def schema_for(msgtype: str, *, typestore: Typestore | None = None) -> MessageSchema:
    """Return the complete ``ros2msg`` definition and type hash of ``msgtype``.

    The text is generated from the type store (Jazzy's by default), so no ROS installation is
    needed; it has the layout rosbag2 writes: the type's own fields first, then for every
    nested type a line of 80 ``=``, a line ``MSG: pkg/Type`` and that type's fields.
    """
    store = jazzy_typestore() if typestore is None else typestore
    name = normalize_msgtype(msgtype)
    if name not in store.fielddefs:
        raise UnknownMessageTypeError(
            f'unknown message type {msgtype!r}: not in the ROS 2 Jazzy type store')
    text, _ = store.generate_msgdef(name, ros_version=2)
    return MessageSchema(name, 'ros2msg', text, store.hash_rihs01(name))


def qos_profile(*, history: str = 'unknown', depth: int = 0, reliability: str = 'reliable',
                durability: str = 'volatile', deadline_ns: int = INFINITE_NS,
                lifespan_ns: int = INFINITE_NS, liveliness: str = 'automatic',
                liveliness_lease_duration_ns: int = INFINITE_NS,
                avoid_ros_namespace_conventions: bool = False) -> dict[str, Any]:
    """Return one offered QoS profile as rosbag2 (metadata version 9) serialises it.

    The defaults are what a Jazzy publisher's discovered profile usually looks like: history
    and depth are not sent by DDS discovery, so they read ``unknown`` and 0.
    """
    profile = {
        'history': history, 'depth': depth, 'reliability': reliability,
        'durability': durability, 'deadline': deadline_ns, 'lifespan': lifespan_ns,
        'liveliness': liveliness, 'liveliness_lease_duration': liveliness_lease_duration_ns,
        'avoid_ros_namespace_conventions': avoid_ros_namespace_conventions,
    }
    return _check_profile(profile, 0)


def normalize_qos_profiles(
        profiles: str | Sequence[Mapping[str, Any]] | None) -> list[dict[str, Any]]:
    """Return validated version-9 profile dicts from YAML text or a sequence of mappings.

    Accepts what rosbag2 wrote in any version: a YAML string (the MCAP channel metadata, and
    metadata.yaml before version 9) with policy names or version-8 integers, or a list. An
    empty string or None means no profiles.
    """
    if profiles is None:
        return []
    if isinstance(profiles, str):
        if not profiles.strip():
            return []
        try:
            loaded = yaml.safe_load(profiles)
        except yaml.YAMLError as exc:
            raise InvalidQosError(f'offered_qos_profiles is not valid YAML: {exc}') from None
        if loaded is None:
            return []
        profiles = loaded
    if isinstance(profiles, Mapping) or not isinstance(profiles, Sequence):
        raise InvalidQosError(
            f'offered_qos_profiles must be a list of profiles, got {type(profiles).__name__}')
    return [_check_profile(item, index) for index, item in enumerate(profiles)]


def _check_profile(item: Any, index: int) -> dict[str, Any]:
    where = f'offered_qos_profiles[{index}]'
    if not isinstance(item, Mapping):
        raise InvalidQosError(f'{where} must be a mapping, got {type(item).__name__}')
    missing = [key for key in _QOS_KEYS if key not in item]
    if missing:
        raise InvalidQosError(f'{where} lacks {", ".join(missing)}')
    out: dict[str, Any] = {}
    for key in _QOS_KEYS:
        value = item[key]
        if key in _POLICIES:
            out[key] = _policy(key, value, where)
        elif key in _DURATIONS:
            out[key] = _duration(key, value, where)
        elif key == 'depth':
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise InvalidQosError(f'{where}.depth must be an integer >= 0, got {value!r}')
            out[key] = value
        else:
            if not isinstance(value, bool):
                raise InvalidQosError(f'{where}.{key} must be true or false, got {value!r}')
            out[key] = value
    return out


def _policy(key: str, value: Any, where: str) -> str:
    names = _POLICIES[key]
    if isinstance(value, int) and not isinstance(value, bool) and 0 <= value < len(names):
        return names[value]
    if isinstance(value, str) and value.lower() in names:
        return value.lower()
    raise InvalidQosError(f'{where}.{key}: unknown policy {value!r} (one of: {", ".join(names)})')


def _duration(key: str, value: Any, where: str) -> dict[str, int]:
    if isinstance(value, int) and not isinstance(value, bool) and value >= 0:
        return {'sec': value // 1_000_000_000, 'nsec': value % 1_000_000_000}
    if isinstance(value, Mapping) and set(value) == {'sec', 'nsec'} and all(
            isinstance(value[k], int) and not isinstance(value[k], bool) and value[k] >= 0
            for k in ('sec', 'nsec')):
        return {'sec': value['sec'], 'nsec': value['nsec']}
    raise InvalidQosError(
        f'{where}.{key} must be nanoseconds >= 0 or {{sec, nsec}}, got {value!r}')


def dump_qos_profiles(profiles: str | Sequence[Mapping[str, Any]] | None) -> str:
    """Return profiles as YAML text as in rosbag2's MCAP channel metadata (``[]``: none)."""
    return dump_yaml(normalize_qos_profiles(profiles))


# --- A YAML emitter with yaml-cpp's block layout, so files match what rosbag2 writes. ---

_PLAIN = re.compile(r'[A-Za-z_/][A-Za-z0-9_/.+\-]*\Z')
_RESERVED = {'true', 'false', 'yes', 'no', 'on', 'off', 'y', 'n', 'null', '~'}


def _scalar(value: Any) -> str:
    if value is None:
        return '~'
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        if _PLAIN.match(value) and value.lower() not in _RESERVED:
            return value
        return json.dumps(value, ensure_ascii=False)
    raise TypeError(f'cannot write {type(value).__name__} to YAML')


def _is_block(value: Any) -> bool:
    return isinstance(value, (Mapping, list, tuple)) and len(value) > 0


def _empty(value: Any) -> str:
    if isinstance(value, Mapping):
        return '{}'
    if isinstance(value, (list, tuple)):
        return '[]'
    return _scalar(value)


def _lines(value: Any, indent: int) -> list[str]:
    pad = ' ' * indent
    out: list[str] = []
    if isinstance(value, Mapping):
        for key, item in value.items():
            if _is_block(item):
                out.append(f'{pad}{_scalar(str(key))}:')
                out.extend(_lines(item, indent + 2))
            else:
                out.append(f'{pad}{_scalar(str(key))}: {_empty(item)}')
    else:
        for item in value:
            if isinstance(item, Mapping) and item:
                inner = _lines(item, indent + 2)
                out.append(f'{pad}- {inner[0][indent + 2:]}')
                out.extend(inner[1:])
            elif _is_block(item):
                inner = _lines(item, indent + 2)
                out.append(f'{pad}- {inner[0][indent + 2:]}')
                out.extend(inner[1:])
            else:
                out.append(f'{pad}- {_empty(item)}')
    return out


def dump_yaml(value: Any) -> str:
    """Return ``value`` as block YAML laid out as yaml-cpp emits it, without a final newline.

    Mappings nest by two spaces, sequences are indented under their key (``  - item``),
    empty strings are ``""``, None is ``~`` and empty collections are ``[]`` or ``{}``.
    """
    if not _is_block(value):
        return _empty(value)
    return '\n'.join(_lines(value, 0))

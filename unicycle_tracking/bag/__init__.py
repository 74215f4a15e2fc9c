"""Recording to rosbag2-layout MCAP bags (ROS 2 Jazzy) and repairing killed recordings."""

from __future__ import annotations

from .errors import (
    BagError,
    BagExistsError,
    BagLockedError,
    BagNotFoundError,
    BagRepairError,
    BagWriterClosedError,
    DuplicateTopicError,
    EmptyBagError,
    InvalidQosError,
    InvalidTopicError,
    NotAnMcapError,
    UnknownMessageTypeError,
    UnknownTopicError,
)
from .repair import FileRepair, RepairReport, repair_bag
from .schemas import MessageSchema, dump_qos_profiles, qos_profile, schema_for
from .writer import (
    DEFAULT_CHUNK_SIZE,
    DEFAULT_FLUSH_INTERVAL,
    BagWriter,
    FileInfo,
    TopicInfo,
    read_counts,
    read_metadata,
    render_metadata,
)

__all__ = [
    'DEFAULT_CHUNK_SIZE',
    'DEFAULT_FLUSH_INTERVAL',
    'BagError',
    'BagExistsError',
    'BagLockedError',
    'BagNotFoundError',
    'BagRepairError',
    'BagWriter',
    'BagWriterClosedError',
    'DuplicateTopicError',
    'EmptyBagError',
    'FileInfo',
    'FileRepair',
    'InvalidQosError',
    'InvalidTopicError',
    'MessageSchema',
    'NotAnMcapError',
    'RepairReport',
    'TopicInfo',
    'UnknownMessageTypeError',
    'UnknownTopicError',
    'dump_qos_profiles',
    'qos_profile',
    'read_counts',
    'read_metadata',
    'render_metadata',
    'repair_bag',
    'schema_for',
]

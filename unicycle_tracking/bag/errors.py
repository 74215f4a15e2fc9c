"""Error types of the bag package: one class per way a bag operation can fail."""

from __future__ import annotations

__all__ = [
    'BagError',
    'BagExistsError',
    'BagLockedError',
    'BagNotFoundError',
    'BagRepairError',
    'BagWriterClosedError',
    'DuplicateTopicError',
    'EmptyBagError',
    'InvalidQosError',
    'InvalidTopicError',
    'NotAnMcapError',
    'UnknownMessageTypeError',
    'UnknownTopicError',
]


class BagError(Exception):
    """Base class of every error raised by :mod:`unicycle_tracking.bag`."""


class BagExistsError(BagError, FileExistsError):
    """The target bag directory exists and is not empty (bags are never overwritten)."""


class BagWriterClosedError(BagError, ValueError):
    """An operation was attempted on a writer that is already closed."""


class UnknownTopicError(BagError, LookupError):
    """A message was written to a topic that was never added to the bag."""


class UnknownMessageTypeError(BagError, LookupError):
    """A message type has no definition in the type store."""


class DuplicateTopicError(BagError, ValueError):
    """A topic was added twice with a different message type."""


class InvalidTopicError(BagError, ValueError):
    """A topic name is not a fully qualified ROS name (bags store names like ``/odom``)."""


class InvalidQosError(BagError, ValueError):
    """A QoS profile has an unknown policy value or a malformed field."""


class BagLockedError(BagError):
    """The bag is still being written: its writer holds a lock on the file."""


class BagNotFoundError(BagError, FileNotFoundError):
    """The bag path does not exist."""


class EmptyBagError(BagError):
    """The bag directory holds no MCAP file, or the MCAP file is empty."""


class NotAnMcapError(BagError):
    """The file is not an MCAP file (its first bytes are not the MCAP magic)."""


class BagRepairError(BagError):
    """The bag could not be repaired (for example, the bag directory is not writable)."""

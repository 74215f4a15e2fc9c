"""Error types of the ROS-free core."""

from __future__ import annotations

__all__ = ['ConfigError', 'CoreError', 'ProfileError', 'ScenarioError']


class CoreError(Exception):
    """Base class of every error that the core raises on bad input."""


class ConfigError(CoreError, ValueError):
    """A gain, an envelope or another configuration value is invalid."""


class ProfileError(CoreError, ValueError):
    """A reference profile is invalid (for example v_r is not positive)."""


class ScenarioError(CoreError, ValueError):
    """A scenario file is malformed; the message names the file, the key and the problem."""

"""Commands that talk to a running stack: `send` (a trajectory) and `activate` (lifecycle)."""

from __future__ import annotations

__all__ = ['ToolError']


class ToolError(Exception):
    """A tool could not do its job (timeout, refusal, bad input); the message is one line."""

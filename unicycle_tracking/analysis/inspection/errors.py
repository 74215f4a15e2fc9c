"""The errors of an inspection: one line each, naming what to do."""

from __future__ import annotations

from pathlib import Path

from ...core.errors import CoreError

__all__ = ['REPAIR_HINT', 'InspectError', 'SeveralRobotsError']

REPAIR_HINT = 'run `unicycle-tracking bag repair {bag}` (or inspect it with --salvage)'


class InspectError(CoreError):
    """A bag or its gains cannot be inspected; the message is one line."""


class SeveralRobotsError(InspectError):
    """The bag holds several robots' stacks (namespaces) and none was chosen."""

    def __init__(self, folder: Path, namespaces: list[str]) -> None:
        super().__init__(f'{folder}: the bag holds {len(namespaces)} robots '
                         f'({", ".join(namespaces)}) and no run.json: choose one with '
                         '--namespace')
        self.namespaces = namespaces

"""Names that become parts of file paths: a scenario's name names its CSVs and bags.

A plain file name is one path component: not empty, not `.` or `..`, no `/`, no NUL and no
control character (a newline would split a log line and a listing), at most 255 bytes in
UTF-8 (the limit of Linux file systems). Anything else could write outside the output
folder, or over a file that is not the tool's.
"""

from __future__ import annotations

__all__ = ['MAX_NAME_BYTES', 'plain_name_problem']

MAX_NAME_BYTES = 255


def plain_name_problem(name: str) -> str | None:
    """Return why `name` is not a plain file name, or None if it is one."""
    if not name:
        return 'is empty'
    if name in ('.', '..'):
        return f'{name!r} is not a file name'
    if '/' in name:
        return f'{name!r} contains "/"'
    bad = next((c for c in name if ord(c) < 0x20 or ord(c) == 0x7f), None)
    if bad is not None:
        return f'{name!r} contains the control character {bad!r}'
    if len(name.encode('utf-8', 'surrogateescape')) > MAX_NAME_BYTES:
        return f'is longer than {MAX_NAME_BYTES} bytes'
    return None

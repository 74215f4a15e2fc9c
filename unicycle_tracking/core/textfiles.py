"""Reading the package's input files with bounds: regular files only, and a size cap.

A path that names a device (/dev/zero), a FIFO or a folder is refused before anything is
read: /dev/zero never ends and a FIFO blocks until a writer comes. A regular file larger than
the cap is refused from its size, so a mistaken path costs nothing. The caps are far above
any real input: a scenario file is a few kB, a trajectory CSV of 10^5 rows about 5 MB.
"""

from __future__ import annotations

import os
import stat

__all__ = ['SCENARIO_FILE_LIMIT', 'TRAJECTORY_FILE_LIMIT', 'read_bounded']

SCENARIO_FILE_LIMIT = 1 << 20  # 1 MiB
TRAJECTORY_FILE_LIMIT = 64 << 20  # 64 MiB

_KINDS = ((stat.S_ISDIR, 'a folder'), (stat.S_ISFIFO, 'a FIFO'), (stat.S_ISCHR, 'a device'),
          (stat.S_ISBLK, 'a block device'), (stat.S_ISSOCK, 'a socket'))


def read_bounded(path: str | os.PathLike[str], *, limit: int, what: str,
                 error: type[Exception]) -> bytes:
    """Return the bytes of a regular file of at most `limit` bytes; else raise `error`.

    The file is opened without blocking (a FIFO would wait for a writer) and checked with
    fstat before it is read. OSError becomes `error` too, naming the path and the reason.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as exc:
        raise error(f'{path}: cannot read the {what}: {exc.strerror}') from None
    try:
        status = os.fstat(fd)
        if not stat.S_ISREG(status.st_mode):
            kind = next((name for test, name in _KINDS if test(status.st_mode)),
                        'not a regular file')
            raise error(f'{path}: is {kind}, not a file; give the {what} as a regular file')
    except BaseException:
        os.close(fd)
        raise
    with os.fdopen(fd, 'rb') as stream:
        size = status.st_size
        if size > limit:
            raise error(f'{path}: the {what} is {_size(size)}, more than the {_size(limit)} '
                        'a file may have')
        try:
            data = stream.read(limit + 1)
        except OSError as exc:
            raise error(f'{path}: cannot read the {what}: {exc.strerror}') from None
    if len(data) > limit:  # it grew while we read it
        raise error(f'{path}: the {what} is more than the {_size(limit)} a file may have')
    return data


def _size(count: int) -> str:
    for unit, scale in (('GiB', 1 << 30), ('MiB', 1 << 20), ('kiB', 1 << 10)):
        if count >= scale:
            return f'{count / scale:.3g} {unit}'
    return f'{count} bytes'

"""Numeric CSV tables with a header row: the one reader of the package's trajectory files.

Used by the `profile.type: file` trajectory (core.reference.spline.TrajectoryFile) and by the files
`unicycle-tracking send` takes (core.trajectory.files). Blank lines and lines starting with
`#` are skipped; line numbers in errors are the file's own. A UTF-8 byte-order mark (as
spreadsheet programs write) is allowed; Windows line endings too (the csv module reads them).
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

from .textfiles import TRAJECTORY_FILE_LIMIT, read_bounded

__all__ = ['read_csv_columns']


def read_csv_columns(path: str | Path, error: type[Exception], *, what: str = 'file'
                     ) -> dict[str, list[float]]:
    """Return {column name: values} of a CSV file whose first row names its columns.

    Every problem raises `error` with a message that names the file (and the line): the file
    cannot be read, is not a regular file or is larger than 64 MiB (core.textfiles), is not
    UTF-8, is empty, names a column twice or not at all, has a row with
    the wrong number of fields, or a field that is not a number. `what` names the file in
    those messages ('file', 'trajectory file').
    """
    data = read_bounded(path, limit=TRAJECTORY_FILE_LIMIT, what=what, error=error)
    try:
        stream = io.StringIO(data.decode('utf-8-sig'), newline='')
    except UnicodeDecodeError as exc:
        raise error(f'{path}: not a UTF-8 text file ({exc.reason})') from None
    # Keep each row's line number in the file (comment and blank lines are skipped).
    rows = [(number, next(csv.reader([line]), []))
            for number, line in enumerate(stream, start=1)
            if line.strip() and not line.lstrip().startswith('#')]
    if not rows:
        raise error(f'{path}: the {what} is empty')
    number, names = rows[0]
    header = [name.strip() for name in names]
    if ';' in ''.join(header) and len(header) == 1:
        raise error(f'{path}:{number}: the header {names[0].strip()!r} has one column; '
                    'the separator must be a comma')
    unnamed = [i + 1 for i, name in enumerate(header) if not name]
    if unnamed:
        raise error(f'{path}:{number}: column {unnamed[0]} of the header has no name')
    twice = sorted({name for name in header if header.count(name) > 1})
    if twice:
        raise error(f'{path}:{number}: the header names {", ".join(twice)} more than once')
    columns: dict[str, list[float]] = {name: [] for name in header}
    for number, row in rows[1:]:
        if len(row) != len(header):
            raise error(f'{path}:{number}: expected {len(header)} fields, got {len(row)}')
        for name, text in zip(header, row):
            try:
                columns[name].append(float(text))
            except ValueError:
                raise error(f'{path}:{number}: {name} = {text.strip()!r} is not a number'
                            ) from None
    return columns

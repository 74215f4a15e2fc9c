"""core.csv_columns: the one CSV reader of the trajectory files (no ROS)."""

from __future__ import annotations

from pathlib import Path

import pytest

from unicycle_tracking.core.csv_columns import read_csv_columns
from unicycle_tracking.core.errors import ProfileError
from unicycle_tracking.core.reference.spline import TrajectoryFile
from unicycle_tracking.core.trajectory.files import TrajectoryFileError, load_samples


class Bad(ValueError):
    pass


def write(tmp_path: Path, data: bytes, name: str = 'a.csv') -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


def test_columns_in_header_order_with_comments_blank_lines_crlf_and_a_bom(tmp_path: Path
                                                                          ) -> None:
    path = write(tmp_path, b'\xef\xbb\xbf# made by a spreadsheet\r\n t , x\r\n\r\n'
                           b'0, 1.5\r\n  # a note\r\n1e-1,-2\r\n')
    columns = read_csv_columns(path, Bad)
    assert list(columns) == ['t', 'x']
    assert columns == {'t': [0.0, 0.1], 'x': [1.5, -2.0]}


@pytest.mark.parametrize('data, message', [
    (b'', 'a.csv: the file is empty'),
    (b'# only a comment\n\n', 'a.csv: the file is empty'),
    (b't,x,t\n0,1,2\n', 'a.csv:1: the header names t more than once'),
    (b't,,x\n0,1,2\n', 'a.csv:1: column 2 of the header has no name'),
    (b't;x;y;theta\n0;0;0;0\n', "a.csv:1: the header 't;x;y;theta' has one column; "
                                'the separator must be a comma'),
    # the comment line counts: the short row is line 4 of the file
    (b't,x\n# c\n0,1\n2\n', 'a.csv:4: expected 2 fields, got 1'),
    (b't,x\n0,\n', "a.csv:2: x = '' is not a number"),
    (b't,x\n\xff\xfe,1\n', 'a.csv: not a UTF-8 text file'),
])
def test_a_bad_table_names_the_file_the_line_and_the_problem(tmp_path: Path, data: bytes,
                                                             message: str) -> None:
    with pytest.raises(Bad) as info:
        read_csv_columns(write(tmp_path, data), Bad)
    assert message in str(info.value)


def test_a_missing_file_names_what_it_is(tmp_path: Path) -> None:
    with pytest.raises(Bad, match='nothing.csv: cannot read the trajectory file: '):
        read_csv_columns(tmp_path / 'nothing.csv', Bad, what='trajectory file')


def straight_line(rows: int = 8) -> str:
    """Return a straight line along x at 0.5 m/s, as a profile CSV."""
    return 't,x,y,theta\n' + ''.join(f'{0.1 * k:g},{0.05 * k:g},0,0\n' for k in range(rows))


def test_both_trajectory_readers_take_a_spreadsheet_csv(tmp_path: Path) -> None:
    text = straight_line().replace('\n', '\r\n')
    path = write(tmp_path, b'\xef\xbb\xbf' + text.encode())
    profile = TrajectoryFile.from_csv(str(path))
    sample = profile.sample(0.35)
    assert (sample.x, sample.y, sample.theta, sample.v) == pytest.approx(
        (0.175, 0.0, 0.0, 0.5), abs=1e-9)
    samples = load_samples(path)
    assert samples.t == pytest.approx([0.1 * k for k in range(8)])
    assert samples.x[3] == pytest.approx(0.15)


def test_both_trajectory_readers_refuse_a_column_named_twice(tmp_path: Path) -> None:
    path = write(tmp_path, straight_line().replace('theta', 'x', 1).encode())
    with pytest.raises(ProfileError, match='the header names x more than once'):
        TrajectoryFile.from_csv(str(path))
    with pytest.raises(TrajectoryFileError, match='the header names x more than once'):
        load_samples(path)

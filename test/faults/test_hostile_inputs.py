"""Fault suite: hostile offline inputs to the CLI, each refused with one line and exit 2.

Every case runs the command in this process (cli.main) and checks three things: the exit
code, that stderr is one `error:` line naming the problem, and that nothing was written where
it must not be.
"""

from __future__ import annotations

from pathlib import Path
import re

import pytest

from unicycle_tracking.cli import main
from unicycle_tracking.core.filenames import plain_name_problem

CONFIG = Path(__file__).resolve().parents[2] / 'config'


def scenario_file(tmp_path: Path, replace: dict[str, str] | None = None,
                  base: str = 'straight_test1', name: str = 'hostile.yaml') -> Path:
    """Write a copy of a shipped scenario with `key: value` lines replaced (by key)."""
    lines = (CONFIG / f'{base}.yaml').read_text(encoding='utf-8').splitlines()
    replace = dict(replace or {})
    out = []
    for line in lines:
        key = line.strip().split(':', 1)[0]
        if key in replace and ':' in line:
            indent = line[:len(line) - len(line.lstrip())]
            out.append(f'{indent}{key}: {replace.pop(key)}')
        else:
            out.append(line)
    assert not replace, f'keys not in {base}.yaml: {replace}'
    path = tmp_path / name
    path.write_text('\n'.join(out) + '\n', encoding='utf-8')
    return path


def refused(capsys: pytest.CaptureFixture[str], argv: list[str], *needles: str) -> str:
    """Run the CLI; assert exit 2 and one error line holding every needle; return it."""
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('error: '), err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


# ---------------------------------------------------------------------------------------
# Names that become paths.

@pytest.mark.parametrize('name, problem', [
    ('', 'is empty'), ('.', 'not a file name'), ('..', 'not a file name'),
    ('a/b', 'contains "/"'), ('/abs/important', 'contains "/"'),
    ('../../escaped', 'contains "/"'), ('two\nlines', 'control character'),
    ('nul\0byte', 'control character'), ('x' * 256, 'longer than 255 bytes'),
])
def test_plain_name_problem_refuses_what_is_not_one_component(name: str, problem: str) -> None:
    found = plain_name_problem(name)
    assert found is not None and problem in found


@pytest.mark.parametrize('name', ['straight_test1', 'a.b-c_d', 'x' * 255, 'été', '...'])
def test_plain_name_problem_accepts_one_component(name: str) -> None:
    assert plain_name_problem(name) is None
    assert Path(name).name == name  # what the property means: one path component


@pytest.mark.parametrize('yaml_name', ['"/tmp/abs/important"', '"../../escaped"',
                                       '"two\\nlines"', '".."', '""'])
def test_compare_csv_refuses_a_scenario_name_that_is_a_path(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], yaml_name: str) -> None:
    work = tmp_path / 'work'
    out = work / 'out'
    out.mkdir(parents=True)
    path = scenario_file(work, {'scenario': yaml_name})
    refused(capsys, ['compare', str(path), '--duration', '0.5', '--csv', str(out)],
            'scenario:', 'plain file name')
    # Nothing written anywhere under tmp_path but the scenario file itself.
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob('*') if p.is_file()) == [
        Path('work/hostile.yaml')]


def test_compare_csv_writes_only_inside_the_folder(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'out'
    path = scenario_file(tmp_path, {'scenario': 'plain'})
    assert main(['compare', str(path), '--duration', '0.5', '--csv', str(out),
                 '--laws', 'cascade']) == 0
    assert [p.name for p in out.iterdir()] == ['plain-cascade.csv']
    assert re.search(r'csv: \S*out/plain-cascade\.csv', capsys.readouterr().out)

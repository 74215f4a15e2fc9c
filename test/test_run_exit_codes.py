"""run's exit statuses and its last line: what each status means, from the CLI's own code."""

from __future__ import annotations

from pathlib import Path

import pytest

from unicycle_tracking import run as run_package
from unicycle_tracking.cli import main
from unicycle_tracking.run import (
    EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_NODE_FAILED, EXIT_NOT_TRACKED, EXIT_OK,
    RUN_EXIT_CODES, RunOutcome, RunPlan)


def test_the_statuses_are_documented_and_distinct() -> None:
    assert (EXIT_OK, EXIT_NODE_FAILED, EXIT_BAD_INPUT, EXIT_NOT_TRACKED, EXIT_INTERRUPTED) == (
        0, 1, 2, 3, 130)
    assert RUN_EXIT_CODES[EXIT_NOT_TRACKED] == 'nothing tracked, or a goal missed'
    readme = (Path(__file__).resolve().parents[1] / 'docs' / 'orchestration.md').read_text()
    for status, meaning in RUN_EXIT_CODES.items():
        assert f'| {status} | {meaning} |' in readme, (status, meaning)


def fake_run(monkeypatch: pytest.MonkeyPatch, bag: Path | None, status: int) -> None:
    """Replace the node stack (unit test of the CLI): the run 'recorded' `bag`."""
    def run_scenario(options: object, scenario: object, **_: object) -> RunOutcome:
        plan = RunPlan(nodes=[], bag_path=bag, log_dir=None, duration=1.0, realtime=False,
                       env={'ROS_DOMAIN_ID': '1'})
        return RunOutcome(plan, status)

    monkeypatch.setattr(run_package, 'run_scenario', run_scenario)


def test_a_run_that_tracked_nothing_exits_3_and_says_why(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / 'empty-bag'
    bag.mkdir()  # the recorder wrote nothing (no metadata.yaml, no MCAP file)
    fake_run(monkeypatch, bag, 0)
    assert main(['run', 'straight_test1']) == EXIT_NOT_TRACKED
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[-2].startswith('summary of empty-bag: nothing tracked: ')
    assert lines[-1] == 'run: exit 3: nothing tracked, or a goal missed (nothing tracked)'


@pytest.mark.parametrize(('status', 'line'), [
    (EXIT_NODE_FAILED, 'run: exit 1: a node failed'),
    (EXIT_INTERRUPTED, 'run: exit 130: interrupted'),
])
def test_a_failed_or_interrupted_run_keeps_its_status(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        status: int, line: str) -> None:
    fake_run(monkeypatch, tmp_path / 'bag', status)
    assert main(['run', 'straight_test1']) == status
    assert capsys.readouterr().out.strip().splitlines()[-1] == line


def test_an_unrecorded_run_says_there_is_no_summary(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    fake_run(monkeypatch, None, 0)
    assert main(['run', 'straight_test1', '--no-record']) == EXIT_OK
    assert capsys.readouterr().out.strip().splitlines()[-1] == (
        'run: exit 0: tracked to the end (not recorded, so not checked)')

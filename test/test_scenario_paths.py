"""A trajectory-file scenario as `run` hands it to the nodes, and its span (no processes)."""

from __future__ import annotations

from pathlib import Path

import pytest

from unicycle_tracking.core.errors import ScenarioError
from unicycle_tracking.core.params.scenario import load_scenario
from unicycle_tracking.run.plan import RunOptions, plan_run

LINE = 't,x,y,theta\n' + ''.join(f'{0.5 * k:g},{0.5 * k:g},0,0\n' for k in range(21))  # 10 s


def file_scenario(folder: Path, extra: str = '') -> Path:
    (folder / 'data').mkdir(exist_ok=True)
    (folder / 'data' / 'line.csv').write_text(LINE)
    path = folder / 'line.yaml'
    path.write_text('/**:\n  ros__parameters:\n    scenario: line\n    dt: 0.01\n'
                    '    duration: 5.0\n    profile: {type: file, path: data/line.csv}\n'
                    + extra)
    return path


def test_run_hands_every_node_the_trajectory_file_the_scenario_means(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The offline tools read profile.path from the scenario's folder; so do run's nodes."""
    path = file_scenario(tmp_path)
    elsewhere = tmp_path / 'elsewhere'
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # where a node would look for data/line.csv itself
    scenario = load_scenario(path)
    plan = plan_run(RunOptions(scenario_path=path, scenario_name=scenario.name,
                               bag_dir=tmp_path), scenario, domain_id=7)
    wanted = f'profile.path:={(tmp_path / "data" / "line.csv").resolve()}'
    for node in plan.nodes:
        assert wanted in node.argv, node.name
        # after the params file, so that it replaces the file's relative path
        assert node.argv.index(wanted) > node.argv.index('--params-file')


def test_an_absolute_trajectory_path_is_left_as_it_is(tmp_path: Path) -> None:
    path = file_scenario(tmp_path)
    absolute = (tmp_path / 'data' / 'line.csv').resolve()
    path.write_text(path.read_text().replace('data/line.csv', str(absolute)))
    scenario = load_scenario(path)
    plan = plan_run(RunOptions(scenario_path=path, scenario_name=scenario.name,
                               bag_dir=tmp_path), scenario, domain_id=7)
    assert not any(arg.startswith('profile.path:=') for node in plan.nodes
                   for arg in node.argv)


def test_a_duration_past_the_files_end_is_refused_with_a_given_envelope(tmp_path: Path
                                                                        ) -> None:
    """With the envelope given, not taken from the file, the file still ends at 10 s."""
    path = file_scenario(tmp_path, '    envelope: {from_profile: false, v_r_min: 0.9, '
                                   'v_r_max: 1.1, omega_r_max: 0.1}\n')
    assert load_scenario(path).duration == 5.0
    path.write_text(path.read_text().replace('duration: 5.0', 'duration: 20.0'))
    with pytest.raises(ScenarioError, match=r'duration \(20.0 s\) is longer than the '
                                            r'trajectory file \(10 s\)'):
        load_scenario(path)

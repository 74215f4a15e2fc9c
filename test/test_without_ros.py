"""The bag and analysis commands work on a machine without ROS, after `pip install .` alone.

The package is pip-installed (a wheel built from a copy of the sources, as a user would)
into a fresh venv that has no ROS wheels. Its other dependencies come from where this
interpreter has them (the test venv, and the base interpreter's site-packages when the venv
sees the system's) through path entries, and so would the ROS wheels: the child's import
system therefore refuses every ROS module (rclpy, the rcl/rmw/rosidl layers, every message
package, ament_index_python). It runs outside the source tree with a bare environment (no
PYTHONPATH, no AMENT_PREFIX_PATH), so the shipped scenarios must come from the install.
The expectations are those of the same commands with ROS, in this process.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys
from typing import Any, Iterable

import numpy as np
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
import pytest

from helpers import rosnames
from test_inspect import write_run_info, write_sim_bag
from unicycle_tracking.cli import main
from unicycle_tracking.core.params.scenario import load_scenario
from unicycle_tracking.core.sim.pure import simulate_sampled

ROOT = Path(__file__).resolve().parents[1]

# Installed first in the child: a meta-path finder that raises ImportError for ROS modules.
BLOCKER = Path(rosnames.__file__).read_text() + r'''
import importlib.abc, sys


class NoRos(importlib.abc.MetaPathFinder):
    attempts = []

    def find_spec(self, name, path=None, target=None):
        if is_ros(name):
            NoRos.attempts.append(name)
            raise ImportError(f'{name}: blocked, this test runs without ROS')
        return None


# What the interpreter loaded before us (the ROS wheels' .pth start-up hook) is not ours.
PRELOADED = set(sys.modules)
sys.meta_path.insert(0, NoRos())
'''

# Then the command, and a check that no ROS module was loaded or even asked for.
RUN = BLOCKER + r'''
import atexit, json, os

def _report():
    loaded = sorted(m for m in sys.modules if is_ros(m) and m not in PRELOADED)
    with open(os.environ['NO_ROS_REPORT'], 'w') as f:
        json.dump({'attempts': NoRos.attempts, 'loaded': loaded}, f)

atexit.register(_report)
import unicycle_tracking
from unicycle_tracking.cli import main
assert unicycle_tracking.__file__.startswith(sys.prefix), unicycle_tracking.__file__
sys.exit(main(sys.argv[1:]))
'''
SOURCES = ('setup.py', 'setup.cfg', 'package.xml', 'resource', 'config', 'unicycle_tracking')


# Then a check that each runtime requirement of the package imports (its top-level modules).
PROBE = BLOCKER + r'''
import importlib, json

failed = []
for name in json.loads(sys.argv[1]):
    try:
        importlib.import_module(name)
    except Exception as exc:
        failed.append(f'{name}: {type(exc).__name__}: {exc}')
if failed:
    print('\n'.join(failed))
    print('sys.path of the child:', *sys.path, sep='\n  ')
    sys.exit(1)
'''
# The build (pip's setuptools backend, --no-build-isolation) runs in the child too.
BUILD_REQUIREMENTS = ('setuptools', 'wheel')


def bare_environment() -> dict[str, str]:
    """Return the environment of the child's commands: no PYTHONPATH, no ROS variables."""
    return {k: os.environ[k] for k in ('PATH', 'HOME', 'LANG', 'TMPDIR') if k in os.environ}


def dependency_dirs(requirements: Iterable[str]) -> list[str]:
    """Return the directories this interpreter imports `requirements` from, transitively.

    Each distribution is found where this interpreter has it (importlib.metadata), not in
    one assumed directory: a venv made with --system-site-packages (the Makefile's choice with
    a sourced ROS 2) takes what the base interpreter already has (numpy,
    typing_extensions...) from the base's site-packages, and pip installs only the rest
    into the venv. In this interpreter's sys.path order, so the child sees the same versions.
    """
    pending = [(Requirement(text), frozenset({''})) for text in requirements]
    seen: set[str] = set()
    dirs: set[Path] = set()
    while pending:
        req, extras = pending.pop()
        if req.marker is not None and not any(req.marker.evaluate({'extra': extra})
                                              for extra in extras):
            continue
        name = canonicalize_name(req.name)
        if name in seen:
            continue
        seen.add(name)
        try:
            dist = importlib.metadata.distribution(req.name)
        except importlib.metadata.PackageNotFoundError:
            pytest.fail(f'{req.name} (a requirement of the package or of its build) is not '
                        f'installed for {sys.executable}', pytrace=False)
        where = Path(str(dist.locate_file(''))).resolve()
        if not where.is_dir():
            pytest.fail(f'{req.name}: its directory {where} does not exist', pytrace=False)
        dirs.add(where)
        pending.extend((Requirement(text), frozenset({'', *req.extras}))
                       for text in dist.requires or [])
    order = [Path(entry or '.').resolve() for entry in sys.path]
    return [str(d) for d in sorted(dirs, key=lambda d: order.index(d) if d in order
                                   else len(order))]


def top_level_modules(requirements: Iterable[str]) -> list[str]:
    """Return the public top-level modules of the distributions `requirements` name."""
    wanted = {canonicalize_name(Requirement(text).name) for text in requirements}
    return sorted(module for module, dists in importlib.metadata.packages_distributions().items()
                  if module.isidentifier() and not module.startswith('_')
                  and wanted & {canonicalize_name(d) for d in dists})


@pytest.fixture(scope='module')
def venv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Return the python of a fresh venv into which this package alone was pip-installed."""
    work = tmp_path_factory.mktemp('no-ros')
    src = work / 'src'
    src.mkdir()
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name,
                            ignore=shutil.ignore_patterns('__pycache__', '*.pyc'))
        else:
            shutil.copy2(ROOT / name, src / name)
    env_dir = work / 'venv'
    subprocess.run([sys.executable, '-m', 'venv', '--without-pip', str(env_dir)], check=True,
                   timeout=120)
    python = env_dir / 'bin' / 'python'
    purelib = subprocess.run([str(python), '-c', 'import sysconfig; print(sysconfig.get_paths()'
                              '["purelib"])'], check=True, capture_output=True, text=True,
                             timeout=60).stdout.strip()
    pth = Path(purelib, 'test-deps.pth')
    build = [name for name in BUILD_REQUIREMENTS
             if importlib.util.find_spec(name) is not None]
    pth.write_text(''.join(f'{d}\n' for d in dependency_dirs(build)))
    subprocess.run([sys.executable, '-m', 'pip', '--python', str(python), 'install', '-q',
                    '--disable-pip-version-check', '--no-deps', '--no-build-isolation',
                    '--no-index', str(src)], check=True, timeout=300, cwd=work)
    # Then what the wheel just built requires, numpy, rosbags, mcap, matplotlib... (the ROS
    # wheels beside them are blocked).
    built = importlib.metadata.Distribution.at(
        next(Path(purelib).glob('unicycle_tracking-*.dist-info')))
    requires = built.requires or []
    pth.write_text(''.join(f'{d}\n' for d in dependency_dirs(requires)))
    probe = subprocess.run([str(python), '-c', PROBE, json.dumps(top_level_modules(requires))],
                           cwd=work, env=bare_environment(), capture_output=True, text=True,
                           timeout=120)
    if probe.returncode != 0:
        pytest.fail(f'the dependencies do not import in the child venv:\n'
                    f'{probe.stdout}{probe.stderr}\n{pth} holds:\n{pth.read_text()}',
                    pytrace=False)
    return python


def no_ros(venv: Path, args: list[str],
           tmp_path: Path) -> tuple[subprocess.CompletedProcess[str], dict[str, Any]]:
    """Run `unicycle-tracking ARGS` from the venv, ROS blocked; return the process, report."""
    report = tmp_path / f'report-{len(list(tmp_path.glob("report-*")))}.json'
    env = {**bare_environment(), 'NO_ROS_REPORT': str(report)}
    proc = subprocess.run([str(venv), '-c', RUN, *args], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)
    assert report.exists(), proc.stderr
    return proc, json.loads(report.read_text())


def test_the_blocker_blocks(venv: Path, tmp_path: Path) -> None:
    # Without this the other tests could pass because nothing was blocked.
    code = BLOCKER + (
        'for name in ("rclpy", "nav_msgs.msg", "rosidl_runtime_py", "ament_index_python",'
        ' "rcl_interfaces.msg", "lifecycle_msgs.srv"):\n'
        '    try:\n'
        '        __import__(name)\n'
        '    except ImportError:\n'
        '        continue\n'
        '    raise SystemExit(f"{name} imported")\n'
        'import rosbags.highlevel, mcap.reader, numpy, yaml, matplotlib\n')
    subprocess.run([str(venv), '-c', code], check=True, cwd=tmp_path, timeout=60)


def with_ros(args: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """Run `unicycle-tracking ARGS` in this process (ROS importable); return its stdout."""
    assert main(args) == 0
    return capsys.readouterr().out


def test_simulate_and_bounds_without_ros(venv: Path, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'sim.csv'
    proc, report = no_ros(venv, ['simulate', 'curvilinear', '--duration', '2', '--out',
                                 str(out)], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert report == {'attempts': [], 'loaded': []}
    sc = load_scenario('curvilinear', duration=2.0)
    sim = simulate_sampled(sc.profile, sc.gains, sc.start, dt=sc.dt, duration=sc.duration)
    rows = np.loadtxt(out, delimiter=',', skiprows=1)
    assert rows.shape[0] == len(sim.t)
    assert np.allclose(rows[:, 1], sim.x, atol=1e-12)

    proc, report = no_ros(venv, ['bounds', 'curvilinear', '--json'], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert report == {'attempts': [], 'loaded': []}
    without, with_ = json.loads(proc.stdout), json.loads(
        with_ros(['bounds', 'curvilinear', '--json'], capsys))
    # The shipped scenario, from the venv's share/ (setup.py's data_files), not the sources.
    assert Path(without.pop('source')).is_relative_to(venv.parents[1] / 'share')
    with_.pop('source')
    assert without == with_


def test_inspect_and_repair_a_stack_bag_without_ros(
        venv: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    sc = load_scenario('curvilinear', duration=4.0)
    sim = simulate_sampled(sc.profile, sc.gains, sc.start, dt=sc.dt, duration=sc.duration)
    bag = write_sim_bag(tmp_path / 'run', sim)  # with /tracking/state rows, as the stack's
    write_run_info(bag)
    proc, report = no_ros(venv, ['inspect', str(bag), '--json'], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert report == {'attempts': [], 'loaded': []}
    data = json.loads(proc.stdout)
    assert data == json.loads(with_ros(['inspect', str(bag), '--json'], capsys))
    assert data['tracking']['samples'] == len(sim.t)
    assert data['tracking']['max_e'] == pytest.approx(
        float(np.max(np.hypot(sim.e_x, sim.e_y))), abs=1e-9)
    assert data['health']['controller']['source'] == '/tracking/state'

    # A bag whose recorder was killed: the metadata is gone, repair rebuilds it.
    broken = tmp_path / 'broken'
    shutil.copytree(bag, broken)
    (broken / 'metadata.yaml').unlink()
    proc, report = no_ros(venv, ['bag', 'repair', str(broken)], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert report == {'attempts': [], 'loaded': []}
    assert (broken / 'metadata.yaml').is_file()
    proc, report = no_ros(venv, ['inspect', str(broken), '--k-e', '0.5', '--k-mu', '3.3',
                                 '--json'], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)['tracking']['samples'] == len(sim.t)

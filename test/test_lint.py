"""Lint (ruff with ament's flake8/pep257 settings) and strict mypy on the core."""

from __future__ import annotations

from pathlib import Path
import shutil
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run(*command: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(command, cwd=ROOT, capture_output=True, text=True)


def test_ruff() -> None:
    ruff = shutil.which('ruff')
    if ruff is None:
        pytest.fail('ruff is not installed: make test installs it from requirements-test.txt')
    result = run(ruff, 'check', '--no-cache', '.')
    assert result.returncode == 0, result.stdout + result.stderr


def test_mypy_strict_on_core() -> None:
    result = run(sys.executable, '-m', 'mypy', '--no-incremental', 'unicycle_tracking/core')
    assert result.returncode == 0, result.stdout + result.stderr

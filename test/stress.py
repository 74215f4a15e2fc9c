"""`make stress`: the multi-process tests N times in a row, every other run beside a CPU hog.

Some flakes show only on an idle machine, others only under load, so the runs alternate:
odd runs as they are, even runs with one busy-looping Python process beside them (it is
started and killed here, dies with this process, and ends by itself after an hour at the
latest). Every run must pass. Each run's pytest output and temporary files (bags, node
logs) are kept in a temporary directory, whose path is printed with a one-line result per
run.

Usage: python test/stress.py [--runs N] [pytest arguments and test paths ...]
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
import contextlib
import functools
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import tempfile
import time

from helpers.proc import die_with_parent

HOG = 'import time\nend = time.monotonic() + 3600.0\nwhile time.monotonic() < end:\n    pass\n'
DEFAULT_TESTS = ['test/test_run.py', 'test/test_nodes_multiprocess.py', 'test/test_real_base.py',
                 'test/faults']


@contextlib.contextmanager
def cpu_hog(enabled: bool) -> Iterator[subprocess.Popen[bytes] | None]:
    """Run one busy-looping process for the duration (nothing if not enabled)."""
    if not enabled:
        yield None
        return
    hog = subprocess.Popen([sys.executable, '-c', HOG], stdin=subprocess.DEVNULL,
                           preexec_fn=functools.partial(die_with_parent, signal.SIGKILL))
    try:
        yield hog
    finally:
        hog.kill()
        hog.wait(timeout=10)


def summary_of(log: str) -> str:
    """Return pytest's final summary line (e.g. '3 failed, 40 passed in 400.1s')."""
    lines = [line.strip('= ') for line in log.splitlines() if re.search(
        r'\d+ (passed|failed|error)', line) and ' in ' in line]
    return lines[-1] if lines else 'no pytest summary'


def main(argv: list[str] | None = None) -> int:
    """Run the tests --runs times; return 0 only if every run passed."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=8)
    args, pytest_args = parser.parse_known_args(argv)
    if args.runs < 1:
        parser.error('--runs must be >= 1')
    paths = [a for a in pytest_args if not a.startswith('-')]
    options = [a for a in pytest_args if a.startswith('-')]
    command = [sys.executable, '-m', 'pytest', '-q', '-rfE', '-p', 'no:cacheprovider',
               *options, *(paths or DEFAULT_TESTS)]
    logs = Path(tempfile.mkdtemp(prefix='unicycle-stress-'))
    print(f'stress: {args.runs} runs of: {" ".join(command[1:])}', flush=True)
    print(f'stress: logs in {logs}', flush=True)
    failed = []
    for run in range(1, args.runs + 1):
        hog = run % 2 == 0
        log = logs / f'run-{run}{"-hog" if hog else ""}.log'
        start = time.monotonic()
        # Each run's temporary files (bags, node logs) are kept beside its log.
        basetemp = logs / f'run-{run}-tmp'
        with cpu_hog(hog), log.open('w') as out:
            status = subprocess.call([*command, f'--basetemp={basetemp}'], stdout=out,
                                     stderr=subprocess.STDOUT, env=os.environ.copy())
        text = log.read_text(errors='replace')
        result = 'ok' if status == 0 else f'FAILED (exit {status})'
        print(f'stress: run {run}/{args.runs} {"with" if hog else "without"} CPU hog: '
              f'{result}: {summary_of(text)} [{time.monotonic() - start:.0f} s wall]',
              flush=True)
        if status != 0:
            failed.append(run)
            for line in text.splitlines():
                if line.startswith(('FAILED ', 'ERROR ')):
                    print(f'    {line}', flush=True)
    print(f'stress: {args.runs - len(failed)}/{args.runs} runs passed'
          + (f'; failed: {", ".join(map(str, failed))}' if failed else ''), flush=True)
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())

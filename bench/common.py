"""Shared helpers of the benchmark suite: statistics, the machine, ROS environments, processes.

Nothing here imports rclpy: the driver (bench/run.py) never initialises ROS itself; every
ROS measurement runs in child processes with a ROS domain of its own (150-230; the tests use
1-100).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
import json
import os
from pathlib import Path
import platform
import random
import re
import signal
import subprocess
import sys
import time
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = 'unicycle_tracking'
DOMAINS = range(150, 231)
_used_domains: set[int] = set()
CLK_TCK = os.sysconf('SC_CLK_TCK')
# rcutils' default console format, spelled out: the driver parses the {time} field.
LOG_FORMAT = '[{severity}] [{time}] [{name}]: {message}'


# The driver's deadline (monotonic s): optional evidence is skipped when time runs short.
DEADLINE = [float('inf')]


def time_left() -> float:
    """Return the seconds left before the suite's deadline."""
    return DEADLINE[0] - time.monotonic()


# --- statistics ---------------------------------------------------------------------------

def percentile(values: Sequence[float], q: float) -> float:
    """Return the q-th percentile (0-100) by linear interpolation; NaN for no values."""
    data = sorted(values)
    if not data:
        return float('nan')
    pos = (len(data) - 1) * q / 100.0
    lo = int(pos)
    hi = min(lo + 1, len(data) - 1)
    return data[lo] + (data[hi] - data[lo]) * (pos - lo)


# A repetition outside [1/MODE_FACTOR, MODE_FACTOR] x the median of its series is from
# another mode (a 3 s stall in a 1.3 s run, one run in four), not noise: the series is
# flagged bimodal, whatever its median says.
MODE_FACTOR = 2.0


def spread(values: Iterable[float]) -> dict[str, Any]:
    """Return {median, min, max, n, values, outliers, bimodal} of repeated measurements.

    `outliers` are the repetitions outside [1/MODE_FACTOR, MODE_FACTOR] x the median, and
    `bimodal` says whether there are any.
    """
    data = [float(v) for v in values]
    median = percentile(data, 50)
    outliers = [v for v in data if not median / MODE_FACTOR <= v <= median * MODE_FACTOR]
    return {'median': median, 'min': min(data, default=float('nan')),
            'max': max(data, default=float('nan')), 'n': len(data), 'values': data,
            'outliers': outliers, 'bimodal': bool(outliers)}


def fmt(value: float, digits: int = 3) -> str:
    """Format a number with `digits` significant digits, k/M suffixes for large ones."""
    if value != value:  # NaN
        return 'n/a'
    size = abs(value)
    for limit, scale, suffix in ((1e9, 1e9, 'G'), (1e6, 1e6, 'M'), (1e3, 1e3, 'k')):
        if size >= limit:
            return f'{value / scale:.{digits}g}{suffix}'
    return f'{value:.{digits}g}'


def fmt_spread(stats: dict[str, Any], digits: int = 3, unit: str = '') -> str:
    """Format 'median (min-max)' of a spread(), or just the value for one repetition."""
    unit = f' {unit}' if unit else ''
    if stats['n'] <= 1:
        return f'{fmt(stats["median"], digits)}{unit}'
    text = (f'{fmt(stats["median"], digits)}{unit} '
            f'({fmt(stats["min"], digits)}–{fmt(stats["max"], digits)})')
    outliers = stats.get('outliers') or []
    if outliers:
        text += f' BIMODAL: {len(outliers)} of {stats["n"]} beyond {MODE_FACTOR:g}x the median'
    return text


# --- the machine --------------------------------------------------------------------------

def _dist_version(*names: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    for name in names:
        try:
            return version(name)
        except PackageNotFoundError:
            continue
    return None


def machine() -> dict[str, Any]:
    """Describe this machine and the software versions the figures depend on."""
    cpu = platform.processor() or 'unknown'
    flags: list[str] = []
    try:
        text = Path('/proc/cpuinfo').read_text()
        found = re.search(r'^model name\s*:\s*(.+)$', text, re.M)
        if found:
            cpu = found.group(1).strip()
        found = re.search(r'^flags\s*:\s*(.+)$', text, re.M)
        if found:
            flags = [f for f in found.group(1).split() if f in ('avx2', 'avx512f', 'fma')]
    except OSError:
        pass
    memory = None
    try:
        found = re.search(r'^MemTotal:\s*(\d+) kB', Path('/proc/meminfo').read_text(), re.M)
        if found:
            memory = round(int(found.group(1)) / 1024 ** 2, 1)
    except OSError:
        pass
    import numpy

    return {
        'cpu_model': cpu,
        'cpu_flags': flags,
        'cores': os.cpu_count(),
        'memory_gib': memory,
        'kernel': platform.release(),
        'python': platform.python_version(),
        'numpy': numpy.__version__,
        'scipy': _dist_version('scipy'),
        'rclpy': _dist_version('ros-jazzy-rclpy', 'ros-rclpy', 'rclpy'),
        'rmw': os.environ.get('RMW_IMPLEMENTATION') or 'rmw_fastrtps_cpp (default)',
        'fastrtps': _dist_version('ros-fastrtps'),
        'rmw_fastrtps_cpp': _dist_version('ros-rmw-fastrtps-cpp'),
        'mcap': _dist_version('mcap'),
        'rosbags': _dist_version('rosbags'),
        'ros_distro': 'jazzy',
        'load_average_at_start': list(os.getloadavg()),
    }


def cpu_counters() -> tuple[int, int, int]:
    """Return machine-wide (busy, steal, total) jiffies from /proc/stat."""
    fields = [int(x) for x in Path('/proc/stat').read_text().split('\n', 1)[0].split()[1:]]
    user, nice, system, idle, iowait, irq, softirq, steal = (fields + [0] * 8)[:8]
    return user + nice + system + irq + softirq, steal, sum(fields[:8])


def cpu_share(before: tuple[int, int, int], after: tuple[int, int, int]) -> dict[str, float]:
    """Return the machine's busy and steal shares (% of all cores) between two readings."""
    total = max(1, after[2] - before[2])
    return {'busy_percent': round(100.0 * (after[0] - before[0]) / total, 1),
            'steal_percent': round(100.0 * (after[1] - before[1]) / total, 1)}


def calibration_us() -> float:
    """Time a fixed pure-Python workload (best of 5, µs): how fast the host runs just now.

    On this VM the same code runs up to 1.6x slower at times while the VM is otherwise idle
    (no steal): the host's doing. Each section records this before it starts.
    """
    import math
    import timeit

    def work() -> float:
        total = 0.0
        for i in range(1000):
            total += math.sin(i * 0.001) * 1.0001
        return total

    return min(timeit.repeat(work, number=20, repeat=5)) / 20 * 1e6


# --- ROS environments and child processes ---------------------------------------------------

def new_domain() -> int:
    """Return a ROS domain in 150-230 not used yet by this run."""
    free = [d for d in DOMAINS if d not in _used_domains]
    if not free:
        _used_domains.clear()
        free = list(DOMAINS)
    domain = random.SystemRandom().choice(free)
    _used_domains.add(domain)
    return domain


def ros_env(domain: int) -> dict[str, str]:
    """Return an environment for ROS children: this domain, localhost, the overlay found."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_STATIC_PEERS', None)
    env['RCUTILS_CONSOLE_OUTPUT_FORMAT'] = LOG_FORMAT
    env['PYTHONUNBUFFERED'] = '1'
    prefixes = [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    overlay = ROOT / 'install' / PACKAGE
    if str(overlay) not in prefixes and overlay.is_dir():
        prefixes.insert(0, str(overlay))
    share = Path(sys.prefix) / 'share'
    if str(Path(sys.prefix)) not in prefixes and share.is_dir():
        prefixes.append(str(Path(sys.prefix)))
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(prefixes)
    paths = [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p]
    if str(ROOT) not in paths:
        paths.insert(0, str(ROOT))
    env['PYTHONPATH'] = os.pathsep.join(paths)
    return env


def executable(name: str) -> Path:
    """Return an installed node executable, found as `ros2 run` finds it."""
    path = ROOT / 'install' / PACKAGE / 'lib' / PACKAGE / name
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        candidate = Path(prefix) / 'lib' / PACKAGE / name
        if prefix and candidate.is_file():
            path = candidate
            break
    if not path.is_file():
        raise SystemExit(f'bench: no executable {name} (looked for {path}); run `make bench`, '
                         'which builds the package first')
    return path


def scenario_file(name: str) -> Path:
    """Return the shipped scenario file of that name."""
    return ROOT / 'config' / f'{name}.yaml'


class Proc:
    """A child process in a session of its own, with its output in a log file."""

    def __init__(self, argv: Sequence[str], env: dict[str, str], log: Path) -> None:
        self.argv = list(argv)
        self.log = log
        self._stream = log.open('wb')
        self.popen = subprocess.Popen(self.argv, stdout=self._stream, stderr=subprocess.STDOUT,
                                      env=env, cwd=ROOT, start_new_session=True)
        self.pid = self.popen.pid

    def text(self) -> str:
        """Return the output so far."""
        return self.log.read_text(errors='replace')

    def cpu_seconds(self) -> float:
        """Return this process's user + system CPU time so far (s), from /proc/<pid>/stat."""
        return cpu_seconds(self.pid)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
        """Send sig (if running), wait; SIGKILL the whole session if it does not exit."""
        if self.popen.poll() is None:
            try:
                self.popen.send_signal(sig)
            except ProcessLookupError:
                pass
        try:
            self.popen.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            try:
                os.killpg(self.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.popen.wait()
        self._stream.close()
        return self.popen.returncode

    def kill(self) -> None:
        """SIGKILL this process (only it, by its pid) and reap it."""
        if self.popen.poll() is None:
            os.kill(self.pid, signal.SIGKILL)
        self.popen.wait()
        self._stream.close()


def cpu_seconds(pid: int) -> float:
    """Return user + system CPU seconds of a process from /proc/<pid>/stat (fields 14, 15)."""
    text = Path(f'/proc/{pid}/stat').read_text()
    fields = text[text.rindex(')') + 2:].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def wait_for(predicate: Any, timeout: float, period: float = 0.02) -> bool:
    """Poll predicate() until it is true or timeout (s) passes; return its last value."""
    deadline = time.monotonic() + timeout
    while True:
        if predicate():
            return True
        if time.monotonic() >= deadline:
            return bool(predicate())
        time.sleep(period)


_LOG_LINE = re.compile(r'^\[(\w+)\] \[(\d+\.\d+)\] \[([^\]]+)\]: (.*)$', re.M)


def log_times(text: str, pattern: str) -> list[tuple[float, str]]:
    """Return (wall time, message) of the log lines whose message matches pattern."""
    regex = re.compile(pattern)
    return [(float(m.group(2)), m.group(4)) for m in _LOG_LINE.finditer(text)
            if regex.search(m.group(4))]


def run_child(module: str, args: Sequence[str], *, env: dict[str, str], log: Path,
              timeout: float) -> dict[str, Any]:
    """Run `python -m bench.<module> args`; return the JSON object it prints last."""
    argv = [sys.executable, '-m', f'bench.{module}', *args]
    with log.open('wb') as stream:
        try:
            done = subprocess.run(argv, stdout=subprocess.PIPE, stderr=stream, env=env,
                                  cwd=ROOT, timeout=timeout, start_new_session=True)
        except subprocess.TimeoutExpired:
            raise RuntimeError(f'{module} {" ".join(args)}: timed out after {timeout:g} s '
                               f'(log {log})') from None
    lines = [line for line in done.stdout.decode(errors='replace').splitlines()
             if line.startswith('{')]
    if done.returncode != 0 or not lines:
        tail = log.read_text(errors='replace')[-1500:]
        raise RuntimeError(f'{module} {" ".join(args)} failed (exit {done.returncode}):\n{tail}')
    result: dict[str, Any] = json.loads(lines[-1])
    return result


def emit(result: dict[str, Any]) -> None:
    """Print a child's result as one JSON line on stdout (the driver reads the last one)."""
    sys.stdout.write(json.dumps(result) + '\n')
    sys.stdout.flush()

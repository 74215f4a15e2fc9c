"""The sweep backends: a real Dask LocalCluster against the local pool, lost workers, Ctrl-C.

The same chunks must give the same bytes on every backend (the results are reassembled in
chunk order), a worker killed mid-sweep must give the right result or name the lost chunks,
an interrupted sweep exits 130 with nothing written, and a run without --scheduler never
imports dask.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time
from typing import Any, Iterator

import pytest

from unicycle_tracking.analysis.backend import Backend, BackendError, run_chunks
from unicycle_tracking.cli import main

distributed = pytest.importorskip('distributed')

ROOT = Path(__file__).resolve().parents[1]
ROA = ['roa', 'straight_test1', '--grid', '12,12,4', '--inside', '200', '--chunk', '64',
       '--rays', '2', '--horizon', '10', '--json', '--quiet']
TUNE = ['tune', 'straight_test1', '--k-e', '0.3:0.9:3', '--k-mu', '1:4:3', '--starts', '2500',
        '--duration', '4', '--json', '--quiet']


@pytest.fixture(scope='module')
def cluster() -> Iterator[Any]:
    """Yield a LocalCluster of 2 worker processes, one thread each (no mocks)."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=':0') as local:
        yield local


def _json(args: list[str], capsys: pytest.CaptureFixture[str]) -> dict[str, Any]:
    assert main(args) == 0
    data: dict[str, Any] = json.loads(capsys.readouterr().out)
    data.pop('timing')  # where and how fast: the only part that may differ
    return data


@pytest.mark.parametrize('command', [ROA, TUNE], ids=['roa', 'tune'])
def test_dask_gives_the_local_pool_bytes(command: list[str], cluster: Any,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    """On 2 Dask workers, roa and tune equal one process and a pool of 2, bit for bit."""
    alone = _json([*command, '--workers', '1'], capsys)
    pool = _json([*command, '--workers', '2'], capsys)
    dask = _json([*command, '--scheduler', cluster.scheduler_address], capsys)
    assert json.dumps(alone) == json.dumps(pool) == json.dumps(dask)
    chunks = alone['chunks'] if command is ROA else alone['grid']['chunks']
    assert chunks >= 2  # several chunks, so their order could differ


def _dies_on_three(spec: int, index: int) -> int:
    """Return spec + index, except that chunk 3 kills its process."""
    if index == 3:
        os._exit(1)
    time.sleep(0.05)
    return spec + index


def test_a_dead_pool_process_names_the_lost_chunks() -> None:
    with pytest.raises(BackendError, match=r'chunk\(s\) lost \(a worker process died\)') \
            as info:
        run_chunks(_dies_on_three, 100, 8, Backend(workers=2, progress=False))
    lost = info.value.args[0].split(': ')[1].split(';')[0]
    assert '3' in [item.strip() for item in lost.split(',')]
    assert run_chunks(_square, 2, 5,
                      Backend(workers=2, progress=False)) == [0, 2, 4, 6, 8]


def _square(spec: int, index: int) -> int:
    time.sleep(0.01 * (5 - index))  # later chunks finish first
    return spec * index


def _cli(args: list[str], **options: Any) -> subprocess.Popen[str]:
    env = {**os.environ, 'PYTHONPATH': str(ROOT)}
    return subprocess.Popen([sys.executable, '-m', 'unicycle_tracking.cli', *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            **options)


def test_a_default_run_does_not_import_dask(tmp_path: Path) -> None:
    code = ('import sys\nfrom unicycle_tracking.cli import main\n'
            f'assert main({ROA!r} + ["--workers", "2"]) == 0\n'
            f'assert main({TUNE[:-2]!r} + ["--quiet", "--starts", "5"]) == 0\n'
            'print(sorted(m for m in sys.modules if m.split(".")[0] in '
            '("dask", "distributed")), file=sys.stderr)\n')
    done = subprocess.run([sys.executable, '-c', code], env={**os.environ,
                                                              'PYTHONPATH': str(ROOT)},
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stderr.strip().splitlines()[-1] == '[]'


@pytest.mark.parametrize('backend', [['--workers', '1'], ['--workers', '2'],
                                     ['--scheduler', 'local', '--workers', '2']],
                         ids=['process', 'pool', 'dask'])
def test_ctrl_c_exits_130_and_writes_nothing(backend: list[str], tmp_path: Path) -> None:
    out = tmp_path / 'figures'
    proc = _cli(['roa', 'straight_test1', *backend, '--plots', str(out), '--grid', '48,48,32',
                 '--chunk', '2048'])
    assert proc.stderr is not None
    seen = ''
    while 'roa:' not in seen:  # the progress bar: connected, the sweep (20 CPU-s) under way
        char = proc.stderr.read(1)
        assert char, f'the command ended before its sweep: {seen}'
        seen += char
    time.sleep(0.5)
    assert proc.poll() is None
    proc.send_signal(signal.SIGINT)
    stdout, rest = proc.communicate(timeout=60)
    stderr = seen + rest
    assert proc.returncode == 130, stderr
    assert stdout == '' and stderr.rstrip().endswith('interrupted')
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize('args, message', [
    (['roa', 'straight_test1', '--horizon', '1e9'],
     'error: roa: 1e+11 steps per run is more than 2e+06'),
    (['roa', 'straight_test1', '--grid', '100000,100000,100000'],
     'error: roa: 1e+15 starts x 2e+03 steps = 2e+18 start-steps is more than 1e+12'),
    (['roa', 'straight_test1', '--workers', '10000'], 'error: --workers 10000: more than'),
    (['tune', 'straight_test1', '--k-e', '0.1:1:1000', '--k-mu', '0.1:1:1000',
      '--starts', '1000'],
     'error: tune: 1e+09 starts x 2e+03 steps = 2e+12 start-steps is more than 1e+12'),
    (['tune', 'straight_test1', '--scheduler', 'tcp://127.0.0.1:9'],
     'error: --scheduler tcp://127.0.0.1:9: cannot reach the Dask scheduler within 3 s'),
    (['roa', 'straight_test1', '--scheduler', ' '], 'error: --scheduler needs an address'),
])
def test_sizes_and_schedulers_refused_in_one_line(args: list[str], message: str,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    started = time.perf_counter()
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith(message) and err.count('\n') == 1, err
    assert time.perf_counter() - started < 10.0  # refused before any work


def test_compare_on_dask_equals_the_local_runs(cluster: Any,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    args = ['compare', 'curvilinear', '--duration', '5', '--json']
    assert main(args) == 0
    local = capsys.readouterr().out
    assert main([*args, '--scheduler', cluster.scheduler_address]) == 0
    assert capsys.readouterr().out == local


def test_a_worker_killed_mid_sweep_is_retried_or_named(cluster: Any) -> None:
    """SIGKILL one of two workers while chunks run: the right result, or the lost chunks.

    Last in the module: its nanny restarts the killed worker, the cluster is then torn down.
    """
    from unicycle_tracking.analysis.roa import run_roa
    from unicycle_tracking.core.params.scenario import load_scenario

    sc = load_scenario('straight_test1')
    options = dict(shape=(16, 16, 8), inside=0, duration=10.0, chunk_size=64, directions=1)
    expected = run_roa(sc, sc.gains, **options).data  # type: ignore[arg-type]
    with distributed.Client(cluster) as client:
        victim, pid = next(iter(client.run(os.getpid).items()))
    outcome: dict[str, Any] = {}

    def sweep() -> None:
        try:
            outcome['data'] = run_roa(sc, sc.gains, backend=Backend(
                scheduler=cluster.scheduler_address, progress=False),
                **options).data  # type: ignore[arg-type]
        except BackendError as exc:
            outcome['error'] = str(exc)

    thread = threading.Thread(target=sweep)
    with distributed.Client(cluster) as watcher:
        thread.start()
        # Kill once the victim runs chunks (32 of about 0.05 s): not after a fixed sleep,
        # which on an idle host can outlast the sweep and on a loaded one the connection.
        deadline = time.monotonic() + 60.0
        while not watcher.processing().get(victim):
            assert thread.is_alive(), 'the sweep ended before a worker could be killed'
            assert time.monotonic() < deadline, 'the victim ran no chunk within 60 s'
            time.sleep(0.005)
    os.kill(pid, signal.SIGKILL)
    thread.join(timeout=120)
    assert not thread.is_alive()
    if 'error' in outcome:
        print(f'killed worker: {outcome["error"]}')
        assert 'chunk(s) lost' in outcome['error']
        return
    print('killed worker: its chunks were retried')
    for data in (expected, outcome['data']):
        data.pop('timing')
    assert json.dumps(outcome['data']) == json.dumps(expected)


def test_a_chunk_whose_worker_always_dies_is_named_after_the_retries(tmp_path: Path) -> None:
    """Chunk 3 kills every worker that runs it: after Dask's retries, the error names it."""
    import cloudpickle
    import dask

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers cannot import us
    try:
        # One death per try (not the default 3) keeps the retries to seconds.
        with dask.config.set({'distributed.scheduler.allowed-failures': 0}), \
                distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                         dashboard_address=':0') as local:
            with pytest.raises(BackendError, match=r'^\d chunk\(s\) lost \(after 2 retries, '
                                                   r'KilledWorker: [^)]*\): [\d, ]+; nothing '
                                                   'was written') as info:
                run_chunks(_dies_on_three, 100, 6,
                           Backend(scheduler=local.scheduler_address, progress=False))
        # 3, and any chunk that ran beside it on a dying worker once its tries ran out.
        lost = info.value.args[0].split('): ')[1].split(';')[0].split(', ')
        assert '3' in lost and set(lost) <= {str(i) for i in range(6)}
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])

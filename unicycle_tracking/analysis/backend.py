"""Where a sweep's chunks run: in this process, on a local process pool, or on Dask.

A sweep (roa, tune, compare) is a list of independent chunk jobs: `function(spec, i)` for
i = 0..count-1, a pure function of a picklable spec and an index. run_chunks maps it on one
of three executors and returns the results in index order, whatever order they finish in,
so the result is bit for bit the same on every backend:

- Backend(workers=1): in this process, one chunk after the other;
- Backend(workers=N): a ProcessPoolExecutor of N processes (at most one per chunk);
- Backend(scheduler=ADDRESS): a Dask distributed cluster, `distributed.Client(ADDRESS)`
  (`local` starts a LocalCluster of `workers` processes on this machine). The spec is
  scattered to every worker once; each chunk is a future with Dask's own retries, so a
  chunk whose worker dies is recomputed elsewhere. A chunk that still fails is named by
  its index in the error.

dask and distributed are imported only on the Dask path (they are the optional extra
`distributed`). A tqdm bar on stderr shows the chunks done and the ETA. Ctrl-C cancels
what has not run (the pool's queue, the Dask futures) and raises KeyboardInterrupt, which
the command turns into exit 130; outputs are written only after the sweep, each through
write_atomic.

check_size refuses sizes that cannot finish (a reference of billions of samples, more
start-steps than days of CPU) before anything is allocated.
"""

from __future__ import annotations

from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
import os
from pathlib import Path
import sys
import tempfile
from typing import Any, Callable, Generator, Sequence, TypeVar

from ..core.errors import CoreError

__all__ = ['Backend', 'BackendError', 'CONNECT_TIMEOUT_S', 'MAX_STEPS', 'MAX_WORK',
           'MAX_WORKERS', 'RETRIES', 'check_size', 'run_chunks', 'write_atomic']

T = TypeVar('T')
ChunkFunction = Callable[[Any, int], T]
Stream = Generator[tuple[int, T], None, None]

# The scheduler must answer within this long (s): an unreachable address is an error, fast.
CONNECT_TIMEOUT_S = 3.0
# Dask re-runs a chunk whose worker died (or that raised) this many times before giving up.
RETRIES = 2
# The largest reference (samples per run) and the largest sweep (start-steps) accepted:
# 2e6 steps is a 20000 s horizon at dt = 0.01 (a 144 MB reference); 1e12 start-steps is
# about 17 CPU-hours at the batch loop's 1.6e7 steps/s per core.
MAX_STEPS = 2_000_000
MAX_WORK = 10 ** 12
# Local processes: more than this many is a typo, not a machine.
MAX_WORKERS = max(64, 8 * (os.cpu_count() or 1))


class BackendError(CoreError):
    """A sweep cannot start (bad size, unreachable scheduler) or lost chunks."""


def check_size(steps: int, starts: int, *, what: str) -> None:
    """Refuse a sweep of `starts` runs of `steps` steps that cannot finish; name its size."""
    if steps > MAX_STEPS:
        raise BackendError(f'{what}: {steps:.3g} steps per run is more than {MAX_STEPS:.0e} '
                           f'(a reference of {9 * 8 * (steps + 1) / 1e9:.3g} GB); shorten '
                           'the horizon or raise dt')
    work = steps * starts
    if work > MAX_WORK:
        raise BackendError(f'{what}: {starts:.3g} starts x {steps:.3g} steps = {work:.3g} '
                           f'start-steps is more than {MAX_WORK:.0e} (about '
                           f'{work / 1.6e7 / 3600:.3g} CPU-hours); use fewer starts or steps')


@dataclass(frozen=True)
class Backend:
    """How to run chunks: `workers` local processes, or the Dask `scheduler` address."""

    workers: int = 1
    scheduler: str | None = None
    progress: bool = True
    label: str = 'chunks'

    def __post_init__(self) -> None:
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) \
                or self.workers < 1:
            raise BackendError(f'--workers must be >= 1, got {self.workers}')
        if self.workers > MAX_WORKERS:
            raise BackendError(f'--workers {self.workers}: more than {MAX_WORKERS} processes '
                               f'on a machine of {os.cpu_count()} CPUs; for more, use '
                               '--scheduler with a cluster')
        if self.scheduler is not None and not self.scheduler.strip():
            raise BackendError('--scheduler needs an address (tcp://host:8786) or local')

    def describe(self, chunks: int) -> str:
        """Return where the chunks run, for the report."""
        if self.scheduler == 'local':
            return f'Dask LocalCluster of {max(1, min(self.workers, chunks))} worker(s)'
        if self.scheduler is not None:
            return f'Dask scheduler {self.scheduler}'
        return f'{max(1, min(self.workers, chunks))} local process(es)'


def run_chunks(function: ChunkFunction[T], spec: Any, count: int, backend: Backend
               ) -> list[T]:
    """Return [function(spec, i) for i in range(count)], computed on the backend."""
    if count < 0:
        raise BackendError(f'a sweep needs a chunk count >= 0, got {count}')
    results: list[Any] = [None] * count
    connection = _connect(backend, count) if backend.scheduler is not None and count else None
    stream: Stream[T]
    with _bar(count, backend) as bar:
        if connection is not None:
            stream = _dask(function, spec, count, connection)
        elif backend.workers <= 1 or count <= 1:
            stream = _serial(function, spec, count)
        else:
            stream = _pool(function, spec, count, min(backend.workers, count))
        try:
            for index, result in stream:
                results[index] = result
                bar.update(1)
        finally:
            stream.close()  # now, not when the traceback lets go: cancel, shut down
    return results


def _serial(function: ChunkFunction[T], spec: Any, count: int) -> Stream[T]:
    """Yield (index, result) computed here, in order."""
    for i in range(count):
        yield i, function(spec, i)


def _bar(count: int, backend: Backend) -> Any:
    from tqdm import tqdm

    return tqdm(total=count, unit='chunk', desc=backend.label, file=sys.stderr,
                disable=not backend.progress, dynamic_ncols=True, leave=False)


def _pool(function: ChunkFunction[T], spec: Any, count: int, workers: int
          ) -> Stream[T]:
    """Yield (index, result) from a process pool, as the chunks finish."""
    pool = ProcessPoolExecutor(max_workers=workers)
    pending: dict[Future[T], int] = {}
    try:
        pending = {pool.submit(function, spec, i): i for i in range(count)}
        lost: list[int] = []
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                index = pending.pop(future)
                try:
                    yield index, future.result()
                except BrokenProcessPool:
                    lost.append(index)
        if lost:
            raise BackendError(_lost_message(sorted(lost), 'a worker process died'))
    finally:
        for future in pending:
            future.cancel()
        pool.shutdown(wait=True, cancel_futures=True)


def _lost_message(lost: Sequence[int], why: str) -> str:
    shown = ', '.join(str(i) for i in lost[:20]) + (', ...' if len(lost) > 20 else '')
    return (f'{len(lost)} chunk(s) lost ({why}): {shown}; nothing was written, run the '
            'sweep again')


def _connect(backend: Backend, count: int) -> tuple[Any, Any]:
    """Return (client, cluster or None) for the backend's scheduler (count: the chunks)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise BackendError('--scheduler needs dask and distributed: pip install '
                           "'unicycle_tracking[distributed]'") from None
    if backend.scheduler == 'local':
        cluster = LocalCluster(n_workers=min(backend.workers, count), threads_per_worker=1,
                               processes=True, dashboard_address=':0')
        return Client(cluster), cluster
    try:
        client = Client(backend.scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        detail = (str(exc).splitlines() or [''])[0]
        raise BackendError(f'--scheduler {backend.scheduler}: cannot reach the Dask '
                           f'scheduler within {CONNECT_TIMEOUT_S:g} s '
                           f'({type(exc).__name__}: {detail})') from None
    return client, None


def _dask(function: ChunkFunction[T], spec: Any, count: int, connection: tuple[Any, Any]
          ) -> Stream[T]:
    """Yield (index, result) from Dask futures, as the chunks finish; then disconnect."""
    client, cluster = connection
    futures: list[Any] = []
    try:
        from distributed import as_completed

        spec_future = client.scatter(spec, broadcast=True, hash=False)
        futures = [client.submit(function, spec_future, i, retries=RETRIES, pure=False)
                   for i in range(count)]
        index_of = {future.key: i for i, future in enumerate(futures)}
        lost: list[int] = []
        why = ''
        for future in as_completed(futures):
            index = index_of[future.key]
            if future.status == 'finished':
                yield index, future.result()
            else:
                lost.append(index)
                error = future.exception()
                # The first sentence: KilledWorker's goes on about logs and a web page.
                why = f'{type(error).__name__}: {error}'.splitlines()[0].split('. ')[0]
        if lost:
            raise BackendError(_lost_message(sorted(lost), f'after {RETRIES} retries, {why}'))
    finally:
        if futures:
            client.cancel(futures)
        client.close()
        if cluster is not None:
            cluster.close()


def write_atomic(path: str | Path, write: Callable[[Path], None]) -> Path:
    """Write `path` through write(temporary path) and a rename: never half a file."""
    path = Path(path)
    fd, name = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=path.parent)
    os.close(fd)
    tmp = Path(name)
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path

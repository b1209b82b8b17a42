"""Where the points of a sweep run: in-process, a local process pool, or a Dask cluster.

Each backend takes the tasks (point, recording file or ``None``, engine) and yields, as the tasks finish,
``(index, row)`` — or ``(index, exception)`` for a task the backend lost (a worker that died):
that point gets no row, so the next run of the sweep runs it again.

- ``inline``: one after the other in this process (for debugging: breakpoints, tracebacks).
- ``process`` (default): a :class:`concurrent.futures.ProcessPoolExecutor` with one worker per
  core, started with ``spawn`` (the same on Linux, macOS and Windows).
- ``dask``: Dask ``distributed`` (the optional extra ``zdpin[cluster]``, imported only here).
  ``address`` connects to a running scheduler (``tcp://host:8786``); without one a
  ``LocalCluster`` of one single-threaded worker process per core is started on 127.0.0.1.

Why Dask rather than Ray: the points are independent CPU-bound runs with small inputs and
outputs, so a task scheduler is all that is needed, not Ray's actors and object store. Dask's
``distributed`` is pure Python (wheels for every platform, no daemon to install),
``Client(address)`` reaches any scheduler (``dask-scheduler``/``dask-worker`` over SSH,
Kubernetes, and the SLURM, PBS, SGE and LSF clusters of universities through ``dask-jobqueue``),
and a ``LocalCluster`` starts in about a second, so the test suite runs the real engine.
Workers need zdpin installed; recordings and URDF paths must be on a file system they share.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any

from zdpin.control.options import Engine
from zdpin.errors import ConfigError
from zdpin.sweep.worker import run_point

BACKENDS = ("inline", "process", "dask")
Task = tuple[dict[str, Any], "str | None", Engine]  # the point, its recording file or None, the engine
Outcome = tuple[int, "dict[str, Any] | BaseException"]


def check_backend(backend: str, address: str | None, workers: int | None) -> None:
    """Fail early on a backend that does not exist or options that do not go with it."""
    if backend not in BACKENDS:
        raise ConfigError(f"unknown sweep backend {backend!r}; choose one of: {', '.join(BACKENDS)}")
    if address is not None and backend != "dask":
        raise ConfigError(f"an address is for --backend dask, got backend {backend!r}")
    if workers is not None and not (isinstance(workers, int) and workers >= 1):
        raise ConfigError(f"workers must be an integer >= 1, got {workers!r}")
    if workers is not None and address is not None:
        raise ConfigError("workers sets the size of a local cluster; a cluster at an address has its own")
    if backend == "dask":
        _distributed()


def execute(
    tasks: Sequence[Task],
    backend: str = "process",
    address: str | None = None,
    workers: int | None = None,
) -> Iterator[Outcome]:
    """Run ``tasks`` on ``backend``; yield ``(index, row or exception)`` as they finish."""
    check_backend(backend, address, workers)
    if not tasks:
        return iter(())
    n = min(workers or os.cpu_count() or 1, len(tasks))
    if backend == "inline":
        return ((i, run_point(*t)) for i, t in enumerate(tasks))
    if backend == "process":
        return _process(tasks, n)
    return _dask(tasks, address, n)


#: Set in the pool workers' environment unless already set: the parallelism is over points, and
#: a BLAS thread pool per worker would only compete for the cores (Dask's nanny does the same).
SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@contextlib.contextmanager
def _worker_environment() -> Iterator[None]:
    """:data:`SINGLE_THREAD_ENV` in ``os.environ`` while workers are spawned (they inherit it)."""
    added = {k: v for k, v in SINGLE_THREAD_ENV.items() if k not in os.environ}
    os.environ.update(added)
    try:
        yield
    finally:
        for k in added:
            os.environ.pop(k, None)


def _process(tasks: Sequence[Task], n: int) -> Iterator[Outcome]:
    pool = ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"))
    try:
        with _worker_environment():  # all workers start during the submissions
            index: dict[Future[Any], int] = {pool.submit(run_point, *t): i for i, t in enumerate(tasks)}
        pending = set(index)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                exc = fut.exception()
                yield index[fut], exc if exc is not None else fut.result()
    except BaseException:  # interrupted, terminated, or the caller stopped: do not wait for the points
        stop_workers(pool)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def stop_workers(pool: ProcessPoolExecutor, timeout: float = 5.0) -> None:
    """Terminate the worker processes of ``pool`` (SIGTERM, then SIGKILL after ``timeout`` s).

    An interrupted sweep stops its points at once: their rows are lost and run next time.
    """
    procs = list((getattr(pool, "_processes", None) or {}).values())  # no public API before Python 3.14
    for proc in procs:
        with contextlib.suppress(Exception):
            proc.terminate()
    for proc in procs:
        with contextlib.suppress(Exception):
            proc.join(timeout)
            if proc.is_alive():
                proc.kill()
                proc.join(timeout)


def _distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise ConfigError(
            "the dask backend needs Dask distributed: pip install 'zdpin[cluster]' (or distributed)"
        ) from None
    return distributed


def _dask(tasks: Sequence[Task], address: str | None, n: int) -> Iterator[Outcome]:
    distributed = _distributed()
    cluster = None
    if address is None:
        cluster = distributed.LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )
        client = distributed.Client(cluster)
    else:
        try:
            client = distributed.Client(address, timeout="20s")
        except OSError as exc:
            raise ConfigError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
    try:
        futures = client.map(run_point, *zip(*tasks, strict=True), pure=False)
        index = {fut.key: i for i, fut in enumerate(futures)}
        for fut in distributed.as_completed(futures):
            if fut.status == "finished":
                yield index[fut.key], fut.result()
            else:  # a worker died, or the task was cancelled
                try:
                    lost: BaseException = fut.exception()
                except BaseException as exc:
                    lost = exc
                yield index[fut.key], lost
            fut.release()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()

"""Where a sweep's chunks run: in this process, in worker processes on this machine, or on a
Dask cluster (dask.distributed). A chunk's result depends only on its arguments (its seed,
index and first run), so every executor gives the same runs; results come back in chunk order.

On a cluster each worker imports this repository's modules and reads the generated
controller from the same path as the client: start the workers from the same checkout (or an
identical one at the same path) and virtual environment."""

from __future__ import annotations

from collections.abc import Callable, Sequence

from derive.errors import ToolchainMissing, UserError


def map_chunks(fn: Callable[..., dict], jobs: Sequence[tuple], workers: int = 1,
               scheduler: str | None = None, progress: Callable[[str], None] | None = None,
               labels: Sequence[str] = ()) -> list[dict]:
    """fn(*job) for every job, in job order; `labels[i]` goes to `progress` as job i's result
    is awaited."""
    if workers < 1:
        raise UserError(f"--workers {workers}: must be at least 1")
    if scheduler is not None:
        return _dask(fn, jobs, scheduler, progress, labels)
    if workers == 1 or len(jobs) == 1:
        out = []
        for i, job in enumerate(jobs):
            _report(progress, i, labels)
            out.append(fn(*job))
        return out
    return _processes(fn, jobs, workers, progress, labels)


def one_blas_thread() -> None:
    """For a process that shares the cores with others (a sweep's or a study's workers, the
    report's, the test workers): BLAS's own threads, and the compiled hold's
    (sim/loop/hold.py threads reads OMP_NUM_THREADS), on top of them only spin and contend;
    bench/identify_threads.py measures one identification both ways, alone and two at once.
    The environment sets the libraries loaded later (scipy brings its own OpenBLAS),
    threadpoolctl the ones already loaded."""
    import os

    from threadpoolctl import threadpool_limits

    os.environ["OPENBLAS_NUM_THREADS"] = os.environ["OMP_NUM_THREADS"] = "1"
    threadpool_limits(1)


def _report(progress: Callable[[str], None] | None, i: int, labels: Sequence[str]) -> None:
    if progress and i < len(labels):
        progress(labels[i])


def _processes(fn: Callable[..., dict], jobs: Sequence[tuple], workers: int,
               progress: Callable[[str], None] | None, labels: Sequence[str]) -> list[dict]:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    # spawn: a fresh interpreter per worker, as a cluster's workers are (no forked BLAS threads)
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                             initializer=one_blas_thread) as pool:
        futures = [pool.submit(fn, *job) for job in jobs]
        out = []
        for i, future in enumerate(futures):
            _report(progress, i, labels)
            out.append(future.result())
    return out


def _dask(fn: Callable[..., dict], jobs: Sequence[tuple], scheduler: str,
          progress: Callable[[str], None] | None, labels: Sequence[str]) -> list[dict]:
    try:
        from distributed import Client
    except ImportError:
        raise ToolchainMissing("--scheduler needs dask.distributed: pip install 'dask[distributed]' "
                          "(the [cluster] extra)") from None
    try:
        client = Client(scheduler, timeout="10s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise UserError(f"--scheduler {scheduler}: no Dask scheduler answers there ({exc})") from None
    with client:
        futures = [client.submit(fn, *job, pure=False) for job in jobs]
        out = []
        for i, future in enumerate(futures):
            _report(progress, i, labels)
            out.append(future.result())
    return out

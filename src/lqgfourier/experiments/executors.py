"""Where a sweep's runs execute: a local process pool or a Dask cluster.

Each executor is a generator of result rows (None for a run whose worker died), so that
the sweep writes every row as it arrives and closing the generator (Ctrl-C, SIGTERM)
cancels what has not run and ends the workers.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Generator, Sequence
from typing import Any

from ..io.atomic import _pid_alive
from .run import run_one, simulate_truth
from .spec import RunSpec

__all__ = ["dask_rows", "process_pool_rows"]


def _warm(spec: RunSpec, cache: bool) -> None:
    """Simulate a run's atmosphere into the cache, so that its runs do not race to."""
    try:
        simulate_truth(spec, cache=cache)
    except Exception:  # the run itself records the error
        return


def _unique_atmospheres(specs: Sequence[RunSpec]) -> list[RunSpec]:
    seen: dict[tuple[Any, ...], RunSpec] = {}
    for spec in specs:
        seen.setdefault(spec.simulation_key(), spec)
    return list(seen.values())


def process_pool_rows(
    todo: Sequence[RunSpec], n_workers: int, cache: bool
) -> Generator[dict[str, Any] | None, None, None]:
    """Run ``todo`` in a local process pool and yield each result row as it finishes.

    Parameters
    ----------
    todo : sequence of RunSpec
        The runs.
    n_workers : int
        Worker processes.
    cache : bool
        Whether the runs use the screen cache (their atmospheres are simulated into it
        first, one worker per atmosphere).

    Yields
    ------
    dict or None
        A result row, or None for a run whose worker died (killed, out of memory).
    """
    from concurrent.futures import ProcessPoolExecutor, as_completed, wait
    from concurrent.futures.process import BrokenProcessPool

    pool = ProcessPoolExecutor(
        max_workers=n_workers, initializer=_worker_setup, initargs=(os.getpid(),)
    )
    try:
        if cache:
            wait([pool.submit(_busy, _warm, s, cache) for s in _unique_atmospheres(todo)])
        futures = [pool.submit(_busy, run_one, spec, cache=cache) for spec in todo]
        for future in as_completed(futures):
            try:
                yield future.result()
            except BrokenProcessPool:
                yield None  # the worker died (killed, out of memory): no row, rerun later
    except BaseException:
        # Ctrl-C, SIGTERM (the CLI turns it into an exception) or an error here: cancel
        # what has not started and end the running workers; the rows written stay.
        _end_pool(pool)
        raise
    pool.shutdown(wait=True)


# How often a pool worker checks that the sweep that started it is still there, and how
# long it gives its run to clean up (temporary files) once told to stop.
_PARENT_POLL_S = 0.5
_GRACE_S = 2.0


def _worker_setup(parent_pid: int) -> None:
    """Initialise a pool worker: leave Ctrl-C to the parent, die with the parent.

    SIGTERM (sent by the parent as it ends the pool) and the parent's death (even by
    SIGKILL, which leaves it no say) both raise ``KeyboardInterrupt`` in the worker's
    run, so that its ``finally`` blocks remove the temporary files it was writing; the
    worker process exits a moment later whatever the run does.
    """
    import _thread
    import signal
    import threading
    import time

    # Ctrl-C reaches the whole process group; the parent cancels the runs and ends the
    # workers, which must not print a traceback each.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    stopping = threading.Event()

    def on_term(signum: int, frame: Any) -> None:
        if stopping.is_set():
            return
        stopping.set()
        if not _BUSY:
            os._exit(128 + signum)  # waiting for work: nothing to clean up, no traceback
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_term)
    first_parent = os.getppid()

    def watch() -> None:
        while not stopping.wait(_PARENT_POLL_S):
            if os.getppid() != first_parent or not _pid_alive(parent_pid):
                _thread.interrupt_main(signal.SIGTERM)  # runs on_term in the main thread
                break
        time.sleep(_GRACE_S)
        os._exit(128 + signal.SIGTERM)

    threading.Thread(target=watch, name="lqgfourier-parent-watch", daemon=True).start()


_BUSY = False  # in a pool worker: whether a run is in progress


def _busy(function: Any, *args: Any, **kwargs: Any) -> Any:
    """Call ``function`` in a pool worker, marked busy (see :func:`_worker_setup`)."""
    global _BUSY
    _BUSY = True
    try:
        return function(*args, **kwargs)
    finally:
        _BUSY = False


def _end_pool(pool: Any) -> None:
    """Cancel the pending runs of a process pool and end its running workers now."""
    workers = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for worker in workers:
        with contextlib.suppress(Exception):
            worker.terminate()
    for worker in workers:
        with contextlib.suppress(Exception):
            worker.join(timeout=5)
            if worker.is_alive():
                worker.kill()


def dask_rows(
    todo: Sequence[RunSpec], scheduler: str | None, dask_local: int | None, cache: bool
) -> Generator[dict[str, Any] | None, None, None]:
    """Run ``todo`` on a Dask cluster and yield each result row as it finishes.

    Parameters
    ----------
    todo : sequence of RunSpec
        The runs.
    scheduler : str or None
        Address of a running scheduler; None starts a local cluster.
    dask_local : int or None
        Workers of the local cluster (one thread each).
    cache : bool
        Whether the runs use the screen cache.

    Yields
    ------
    dict or None
        A result row, or None for a run whose worker died or was cancelled.

    Raises
    ------
    ImportError
        Without ``distributed`` installed.
    """
    try:
        from distributed import Client, LocalCluster, as_completed, wait
    except ImportError:
        raise ImportError(
            "the Dask executor needs dask.distributed: pip install 'lqgfourier[dask]' "
            "(or run the sweep on the local process pool)"
        ) from None
    import logging

    scratch = None
    cluster = None
    if scheduler is not None:
        client = Client(scheduler)
    else:
        import dask

        scratch = tempfile.TemporaryDirectory(prefix="lqgfourier-dask-")
        # Dask writes dask-scratch-space under the working folder by default (workers
        # and scheduler alike): keep it in a temporary folder.
        with dask.config.set({"temporary-directory": scratch.name}):
            cluster = LocalCluster(
                n_workers=int(dask_local or 1),
                threads_per_worker=1,
                processes=True,
                local_directory=scratch.name,
                dashboard_address=None,
                # A run's errors reach us through its future; the workers' own ERROR logs
                # are shutdown races (a heartbeat to a scheduler that has just gone)
                # that would print tracebacks after a clean SIGTERM.
                silence_logs=logging.CRITICAL,
            )
        client = Client(cluster)
    futures = []
    try:
        if cache:
            warm = [client.submit(_warm, s, cache, pure=False) for s in _unique_atmospheres(todo)]
            wait(warm)
        futures = [client.submit(run_one, spec, cache=cache, pure=False) for spec in todo]
        for future in as_completed(futures):
            if future.status == "finished":
                yield future.result()
            else:  # the worker died or the task was cancelled: no row, rerun later
                yield None
    except BaseException:
        client.cancel(futures)
        raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
        if scratch is not None:
            scratch.cleanup()

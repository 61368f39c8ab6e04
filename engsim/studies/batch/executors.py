"""Where a batch's cases run: :class:`Executor`, a local process pool or a Dask cluster.

The batch is written once against :class:`Executor`; :class:`LocalExecutor` (a process pool, or
in-process with one worker) and :class:`DaskExecutor` (``dask.distributed``, optional extra) are its
two implementations, and :func:`make_executor` picks one from a scheduler address.
"""

from __future__ import annotations

import os
import re
import time

__all__ = ["Executor", "LocalExecutor", "DaskExecutor", "make_executor", "MAX_LOCAL_WORKERS"]


class Executor:
    """Runs ``fn`` over items; yields results as they complete (any order)."""

    workers: int = 1

    def map_unordered(self, fn, items):
        raise NotImplementedError

    def close(self):
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


#: Most processes of a local pool: beyond a few per core they only compete (and each holds its own engsim
#: and MuJoCo, ~150 MB); a request for 100,000 forked until the machine stalled.
MAX_LOCAL_WORKERS = 256


class LocalExecutor(Executor):
    """A local process pool with ``workers`` processes (default: all cores); one worker runs in-process."""

    def __init__(self, workers: int | None = None):
        if workers is not None and not (isinstance(workers, int) and not isinstance(workers, bool)
                                        and 1 <= workers <= MAX_LOCAL_WORKERS):
            from engsim.errors import OptionError
            raise OptionError(f"workers={workers!r}: expected an integer in 1..{MAX_LOCAL_WORKERS} "
                              f"(engsim.studies.batch.MAX_LOCAL_WORKERS)")
        self.workers = max(1, workers or os.cpu_count() or 1)
        self._pool = None
        if self.workers > 1:
            import concurrent.futures
            import multiprocessing
            self._pool = concurrent.futures.ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("fork"),
                                                                initializer=_die_with_parent)

    def map_unordered(self, fn, items):
        if self._pool is None:
            for item in items:
                yield fn(item)
            return
        import concurrent.futures
        pending = set()
        it = iter(items)
        for item in it:  # keep the pool busy without submitting everything at once
            pending.add(self._pool.submit(fn, item))
            if len(pending) >= 4 * self.workers:
                done, pending = concurrent.futures.wait(pending, return_when=concurrent.futures.FIRST_COMPLETED)
                for f in done:
                    yield f.result()
        for f in concurrent.futures.as_completed(pending):
            yield f.result()

    def close(self):
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor(Executor):
    """``dask.distributed``: ``tcp://HOST:PORT`` connects to a scheduler,
    ``local:N`` starts a LocalCluster of N single-threaded worker processes."""

    def __init__(self, scheduler: str):
        from engsim.errors import OptionError
        n = None
        if scheduler.startswith("local:"):  # checked before dask is imported or anything started
            text = scheduler.split(":", 1)[1]
            if not (text.isdigit() and 1 <= int(text) <= MAX_LOCAL_WORKERS):
                raise OptionError(f"scheduler=\"local:N\" needs N workers in 1..{MAX_LOCAL_WORKERS} "
                                  f"(engsim.studies.batch.MAX_LOCAL_WORKERS), got {scheduler!r}")
            n = int(text)
        elif not re.fullmatch(r"tcp://[^\s:/]+:\d{1,5}", scheduler):
            raise OptionError(f"scheduler={scheduler!r}: expected tcp://HOST:PORT (a running dask scheduler) "
                              "or local:N")
        try:
            import distributed
        except ImportError:
            raise OptionError(f"scheduler={scheduler!r} needs dask.distributed: pip install 'engsim[dask]'") from None
        self._cluster = None
        if n is not None:
            self._cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                                     dashboard_address=None, silence_logs=40)
            self.client = distributed.Client(self._cluster)
        else:
            try:
                self.client = distributed.Client(scheduler, timeout=30)
            except (OSError, TimeoutError, ValueError) as exc:
                from engsim.errors import SimulationError
                raise SimulationError(f"the batch could not be completed: no dask scheduler at {scheduler} "
                                      f"({' '.join(str(exc).split())[:200]})") from None
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))
        self._distributed = distributed

    def map_unordered(self, fn, items):
        futures = [self.client.submit(fn, item, pure=False) for item in items]
        for fut in self._distributed.as_completed(futures):
            yield fut.result()

    def close(self):
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(scheduler: str | None = None, workers: int | None = None) -> Executor:
    """``None`` -> local pool; ``tcp://...`` or ``local:N`` -> Dask."""
    if scheduler:
        if not (scheduler.startswith("tcp://") or scheduler.startswith("local:")):
            from engsim.errors import OptionError
            raise OptionError(f"scheduler={scheduler!r}: expected tcp://HOST:PORT or local:N")
        return DaskExecutor(scheduler)
    return LocalExecutor(workers)
def _die_with_parent():
    """Worker initializer: the worker is killed when the batch process dies (even by SIGKILL)."""
    import signal
    try:
        import ctypes
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: poll the parent instead
        import threading
        parent = os.getppid()

        def watch():
            while os.getppid() == parent:
                time.sleep(0.5)
            os._exit(1)
        threading.Thread(target=watch, daemon=True).start()

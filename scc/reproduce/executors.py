"""Where units run. Every executor has ``submit(fn, *args) -> concurrent.futures.Future`` and
``close()``, so the runner has one code path for:

- :class:`LocalPool` an embedded process pool (default: one worker per core);
- :class:`DaskPool` a Dask distributed cluster (``--cluster ADDRESS``); its futures are bridged
  to ``concurrent.futures.Future`` so that ``concurrent.futures.wait`` sees them all;
- a one-process :class:`LocalPool` for the SIL runs (they start their own OS processes and
  must run on this machine, whatever the cluster). Running the SIL launcher in the main thread
  of its own process lets its supervisor stop the SIL processes on SIGINT/SIGTERM.
"""
from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import time
from typing import Any, Callable, Protocol


class Executor(Protocol):
    """What the runner needs of a pool."""

    workers: int

    def submit(self, fn: Callable[..., Any], *args: Any) -> cf.Future: ...

    def close(self, cancel: bool = False) -> None: ...


class LocalPool:
    """An embedded ``ProcessPoolExecutor`` (spawned workers: no fork of a threaded parent)."""

    def __init__(self, workers: int | None = None) -> None:
        self.workers = max(1, workers or os.cpu_count() or 1)
        self._pool = cf.ProcessPoolExecutor(max_workers=self.workers,
                                            mp_context=multiprocessing.get_context("spawn"))

    def submit(self, fn: Callable[..., Any], *args: Any) -> cf.Future:
        return self._pool.submit(fn, *args)

    def close(self, cancel: bool = False, grace_s: float = 8.0) -> None:
        """Wait for the workers. With `cancel`: drop queued units, give running ones `grace_s`
        to end (a terminal's Ctrl-C reaches them too), then SIGTERM, then SIGKILL."""
        if not cancel:
            self._pool.shutdown(wait=True)
            return
        workers = list(getattr(self._pool, "_processes", {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        deadline = time.monotonic() + grace_s
        for proc in workers:
            proc.join(timeout=max(0.0, deadline - time.monotonic()))
        for proc in workers:
            if proc.is_alive():
                proc.terminate()
                proc.join(timeout=grace_s)
            if proc.is_alive():
                proc.kill()


class DaskPool:
    """Units on a Dask distributed scheduler at `address` (e.g. ``tcp://10.0.0.5:8786``)."""

    def __init__(self, address: str) -> None:
        from dask.distributed import Client
        self._client = Client(address)
        self._live: dict[int, Any] = {}            # keep Dask futures referenced until done
        self.workers = max(1, len(self._client.scheduler_info().get("workers", {})))

    def submit(self, fn: Callable[..., Any], *args: Any) -> cf.Future:
        bridge: cf.Future = cf.Future()
        bridge.set_running_or_notify_cancel()
        fut = self._client.submit(fn, *args, pure=False)
        key = id(fut)
        self._live[key] = fut

        def done(f: Any) -> None:
            self._live.pop(key, None)
            try:
                bridge.set_result(f.result())
            except BaseException as err:           # the unit's own exception, or cancellation
                bridge.set_exception(err)
        fut.add_done_callback(done)
        return bridge

    def close(self, cancel: bool = False) -> None:
        if cancel:
            for fut in list(self._live.values()):
                fut.cancel()
        self._live.clear()
        self._client.close()


def make_pool(workers: int | None, cluster: str | None) -> Executor:
    """The Dask pool when a cluster address is given, else the embedded process pool."""
    if cluster:
        return DaskPool(cluster)
    return LocalPool(workers)

"""The Dask runner: forecast tasks on a ``dask.distributed`` cluster.

``WHEELPOLY_DASK_SCHEDULER=tcp://host:8786`` makes the service submit each job's per-bogie
tasks (:func:`app.jobs.tasks.forecast_group`, plain data in and out) to that scheduler with
``pure=False``; the coordinator stays in the service process and writes every result to the
database as its future completes (``distributed.as_completed``), so a lost worker costs only
its tasks in flight: Dask re-runs them on the remaining workers, and a task that keeps killing
workers ends as ``KilledWorker`` — its wheels are failed with that reason. Futures are kept
(``self.futures``) until the coordinator has taken their result (``forget``): a task's
result then leaves the worker's memory (they were all kept until the service stopped —
≈ 30 kB per wheel, 2 GB per 64 000-wheel job). Workers need the project importable (``wheelpoly
worker`` starts one with the engine's kernels compiled and cached).

The scheduler (issue 16, item 14): the client is made on first use, not at start-up (a wrong
address used to stop the service after 30 s, blaming the database), and made again when the
scheduler went away and came back (every job used to fail with "Client is closed" until the
service restarted). While the scheduler cannot be reached, queued jobs stay queued, a job
whose tasks were lost to the outage goes back to the queue with its finished wheels kept
(:class:`SchedulerUnavailable`, handled by the runner), and ``/readyz`` answers 503 naming
the scheduler. A reconnection is tried at most every ``dask_connect_timeout_s``.
"""

from __future__ import annotations

import threading
import time

from app.jobs.runner import SMALL_JOB_PRIORITY, ExecutorUnavailable, InlineRunner, PriorityView

__all__ = [
    "WORKER_CONFIG",
    "WORKER_MALLOC",
    "DaskExecutor",
    "DaskRunner",
    "SchedulerUnavailable",
    "worker_environ",
]

#: Dask settings of the workers ``wheelpoly worker`` starts (each a default: a value set in
#: the environment wins). A forecast task runs seconds of numpy on the worker's one thread;
#: the worker's event loop meanwhile sampled that thread's stack every 10 ms (the
#: statistical profiler, for the dashboard) and read /proc through psutil every 500 ms (the
#: system monitor, disk counters included) — time-based work that also takes the GIL from
#: the task at each /proc read; measured in docs/decisions/fleet.md ("Results encoded on
#: the workers"). The memory monitors (the worker's: spilling, pausing; the nanny's: the
#: restart at 95 % of the limit) read the process's RSS through psutil every second instead
#: of every 100 ms: at 100 ms they were ≈ 2 % of a worker's CPU and ≈ 2 % of a core in the
#: coordinator's process, which hosts a local cluster's nannies (py-spy of a 64 000-wheel
#: job); a worker's memory limit is GiBs, and its tasks allocate MBs per second.
#:
#: The worker processes' glibc allocator: Dask's nanny starts each worker with
#: ``MALLOC_TRIM_THRESHOLD_=65536`` (``distributed.nanny.pre-spawn-environ``), so that freed
#: memory goes back to the system at once. Setting it also freezes glibc's mmap threshold at
#: 128 kB (``mallopt(3)``: any of these settings disables the dynamic threshold), so every
#: array above 128 kB — a forecast's order × angle matrices are 0.9 MB — was a fresh
#: ``mmap``, zero-filled page by page and unmapped when freed: ≈ 220 page faults and ≈ 0.7 ms
#: of kernel CPU per wheel (docs/decisions/fleet.md, "The workers' allocator"). The workers
#: now keep blocks under 32 MiB in the heap (glibc's own dynamic ceiling on 64-bit) and give
#: back a free heap top above 64 MiB (twice it, as the dynamic rule does).
WORKER_MALLOC = {
    "MALLOC_MMAP_THRESHOLD_": 32 * 2**20,
    "MALLOC_TRIM_THRESHOLD_": 64 * 2**20,
}
_PRE_SPAWN = "distributed.nanny.pre-spawn-environ."

WORKER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.admin.system-monitor.disk": False,
    "distributed.worker.memory.monitor-interval": "1s",
    **{_PRE_SPAWN + name: value for name, value in WORKER_MALLOC.items()},
}


def worker_environ(environ) -> dict[str, str]:
    """*environ* with :data:`WORKER_CONFIG` as ``DASK_…`` variables where not set (dask's
    names: ``DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED``)."""
    out = dict(environ)
    for key, value in WORKER_CONFIG.items():
        if key.startswith(_PRE_SPAWN):  # the worker's own variables (dask's environ names
            out.setdefault(key[len(_PRE_SPAWN) :], str(value))  # would lose their case)
            continue
        name = "DASK_" + "__".join(k.upper().replace("-", "_") for k in key.split("."))
        out.setdefault(name, str(value))
    return out


class SchedulerUnavailable(ExecutorUnavailable):
    """The Dask scheduler cannot be reached, or was lost while a job ran."""


def _lost_scheduler(exc: BaseException) -> bool:
    """True for the errors of a client that lost its scheduler (rather than a task's own)."""
    import asyncio
    import concurrent.futures

    names = {type(e).__name__ for e in (exc, exc.__cause__, exc.__context__) if e is not None}
    if names & {"FutureCancelledError", "CommClosedError", "StreamClosedError"}:
        return True
    if isinstance(exc, asyncio.CancelledError | concurrent.futures.CancelledError):
        return True
    text = str(exc).lower()
    return "client is closed" in text or "not connected" in text


class DaskExecutor:
    """``submit``/``as_completed`` on a ``distributed.Client``, (re)connected on demand."""

    local = False

    def __init__(self, client=None, *, address: str | None = None, connect_timeout_s=5.0):
        if client is None and not address:
            raise ValueError("DaskExecutor: give a client or a scheduler address")
        self.client = client
        self.address = address or getattr(getattr(client, "scheduler", None), "address", None)
        self.connect_timeout_s = float(connect_timeout_s)
        self.futures: set = set()  # submitted, their result not yet taken
        self.n_submitted = 0
        self._lock = threading.Lock()
        self._last_failure: tuple[float, str] | None = None

    def _unavailable(self, cause: str) -> SchedulerUnavailable:
        return SchedulerUnavailable(
            f"Dask scheduler {self.address} unreachable: {cause} (WHEELPOLY_DASK_SCHEDULER)"
        )

    def connected(self):
        """The client, connected; made again when the scheduler was lost. Raises
        :class:`SchedulerUnavailable` (a new attempt at most every connect timeout)."""
        with self._lock:
            c = self.client
            if c is not None and c.status == "running":
                return c
            if c is not None and c.status in ("connecting", "newly-created"):
                raise self._unavailable("reconnecting")
            last = self._last_failure
            if last is not None and time.monotonic() - last[0] < self.connect_timeout_s:
                raise self._unavailable(last[1])
            if c is not None:
                try:
                    c.close(timeout=1)
                except Exception:  # a dead client closes as it can
                    pass
                self.client = None
            try:
                from distributed import Client

                self.client = Client(
                    self.address, timeout=self.connect_timeout_s, set_as_default=False
                )
            except Exception as exc:
                cause = " ".join(f"{type(exc).__name__}: {exc}".split())[:300]
                self._last_failure = (time.monotonic(), cause)
                raise self._unavailable(cause) from None
            self._last_failure = None
            return self.client

    def readiness(self) -> str | None:
        """None when the scheduler answers, else the reason (for ``/readyz``)."""
        try:
            self.connected()
        except SchedulerUnavailable as exc:
            return str(exc)
        return None

    def lost(self, exc: BaseException) -> bool:
        """True when *exc* (a task's failure) comes from the lost scheduler."""
        c = self.client
        return c is None or c.status != "running" or _lost_scheduler(exc)

    def submit(self, fn, *args, priority: int = 0):
        f = self.connected().submit(fn, *args, pure=False, priority=priority)
        self.futures.add(f)
        self.n_submitted += 1
        return f

    def slots(self) -> int:
        """Tasks that run at once: the cluster's worker threads now (1 when unknown)."""
        try:
            return max(1, sum(self.connected().nthreads().values()))
        except Exception:  # unreachable: the job's first submit reports it
            return 1

    def forget(self, f) -> None:
        """The coordinator is done with *f* (its result taken, or the task abandoned): the
        cluster may drop the task and its result."""
        self.futures.discard(f)
        try:
            f.release()
        except Exception:  # a lost scheduler has dropped it already
            pass

    def share(self, obj):
        """*obj* on every worker once (a future the tasks take as an argument): the job's
        pooled held-out records, which every forecast task reads, are not sent per task."""
        return self.connected().scatter(obj, broadcast=True, hash=False)

    def as_completed(self, futures, timeout: float):
        from distributed import as_completed

        try:
            yield from as_completed(futures, timeout=timeout, loop=self.connected().loop)
        except SchedulerUnavailable:
            raise
        except Exception as exc:  # distributed raises its own TimeoutError
            if self.lost(exc):
                raise self._unavailable(f"lost while the job ran ({type(exc).__name__})") from exc
            if "timeout" in type(exc).__name__.lower() or "timed out" in str(exc).lower():
                raise TimeoutError(str(exc)) from exc
            raise

    def running(self, futures) -> list:
        """The futures whose task a worker is processing now (the scheduler's view; a task
        still waiting for a worker is not running, so its timeout has not started)."""
        try:
            client = self.client
            processing = {k for keys in client.processing().values() for k in keys}
        except Exception:  # the scheduler is unreachable: no task is seen to run (a lost
            return []  # scheduler ends the job through ``lost``, not through timeouts)
        return [f for f in futures if f.key in processing]

    def shutdown(self) -> None:
        self.futures.clear()
        if self.client is not None:
            self.client.close()


class DaskRunner(InlineRunner):
    """Coordinators in the service's threads, tasks on the Dask cluster at
    ``settings.dask_scheduler`` (or on *client* when given)."""

    name = "dask"

    def __init__(self, session_factory, settings=None, client=None, workers: int = 2):
        self._client = client
        super().__init__(session_factory, settings=settings, workers=workers)

    def _make_executor(self):
        return DaskExecutor(
            self._client,
            address=self.settings.dask_scheduler,
            connect_timeout_s=self.settings.dask_connect_timeout_s,
        )

    def _make_small_executor(self):
        """The small lane shares the cluster; its tasks go first (higher priority)."""
        return PriorityView(self._executor, SMALL_JOB_PRIORITY)

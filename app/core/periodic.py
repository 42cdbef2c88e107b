"""A background task that runs every so often in a daemon thread of the service (the orphan
sample collector, the fleet's shape choice): started at start-up, stopped at shutdown, never
killed by its own failure (logged; the next run tries again)."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

__all__ = ["PeriodicTask"]


class PeriodicTask:
    """Runs ``run_once()`` every ``interval_s`` in a daemon thread named *name*, the first
    time ``first_s`` after :meth:`start` (default one interval); an interval ≤ 0 never
    starts. Subclasses define :meth:`run_once` and :meth:`interval_s`."""

    name = "periodic"
    failure = "periodic task failed"

    def __init__(self, log: logging.Logger | None = None):
        self._log = log or logging.getLogger(__name__)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def interval_s(self) -> float:  # pragma: no cover - every subclass defines it
        raise NotImplementedError

    def first_s(self) -> float:
        return self.interval_s()

    def run_once(self):  # pragma: no cover - every subclass defines it
        raise NotImplementedError

    def start(self) -> None:
        if self.interval_s() <= 0 or self._thread is not None:
            return
        self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
        self._thread.start()

    def _run(self, wait: Callable[[float], bool] | None = None) -> None:
        wait = wait or self._stop.wait
        delay = self.first_s()
        while not wait(delay):
            delay = self.interval_s()
            try:
                self.run_once()
            except Exception:  # never kill the thread; the next run tries again
                self._log.exception(self.failure)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)

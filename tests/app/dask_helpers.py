"""Task wrappers for the Dask tests (importable by the workers)."""

from __future__ import annotations

import time

from app.jobs.tasks import forecast_group


def slow_group(items, limits, options, *rest, delay_s=0.4):
    """:func:`forecast_group` after a pause, so a test can act while a job is in flight."""
    time.sleep(delay_s)
    return forecast_group(items, limits, options, *rest)


class SlowExecutor:
    """Wraps an executor: every submitted forecast task runs :func:`slow_group` instead (the
    held-out-records tasks before them run as they are)."""

    def __init__(self, inner):
        self.inner = inner
        self.local = inner.local

    def submit(self, fn, *args):
        return self.inner.submit(slow_group if fn is forecast_group else fn, *args)

    def as_completed(self, futures, timeout):
        return self.inner.as_completed(futures, timeout)

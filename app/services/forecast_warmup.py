"""The upload-time forecast's caches, filled when a process starts (issue 17, "uploads at
speed"; docs/decisions/fleet.md, "Cold workers").

A profile upload's forecast refresh needs the growth rates of the wheel's radius
(:func:`app.services.forecasts.growth_rates`): the first call of a process builds the
screening model's H(f) table (≈ 1.4 s of CPU), and every radius not seen yet by the process
costs one evaluation of the coupled growth-rate matrix (≈ 3.5 ms; cached per 0.1 mm). Left
to the first uploads, that is a 1.4 s stall of the first upload of every worker after a
start (with 4 workers, most of a campaign's p99 and a fifth of the CPU of its first
300 uploads) and a few ms more for each new radius. So a process that refreshes forecasts
(``forecast_on_upload`` on) builds the table in its start-up, before it takes requests
(:func:`build_table`), and then, on a daemon thread, the rates of the radii of the fleet's
most recent profiles (:func:`recent_radius_keys`, :class:`RateWarmer`). Uploads meanwhile
are served: each radius is computed under the rates' lock, so an upload waits at most one
radius (≈ 3.5 ms) for the thread; an upload whose radius the thread has not reached yet
computes it itself, as before. Setting ``forecast_warm_up`` (default true) turns both off.

The rates are the same numbers either way (the cache holds what the first call computed).
"""

from __future__ import annotations

import logging
import threading
import time

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from app.core.config import Settings
from app.db.models import Profile
from app.services import forecasts

log = logging.getLogger("wheelpoly")

#: Most recent profiles whose radii are warmed (their distinct 0.1 mm keys: a fleet's wheels
#: wear slowly, so its current radii are those of its latest profiles; one index scan).
RECENT_PROFILES = 4096
#: 0.1 mm steps below each recent radius also warmed (the radius wears down between two
#: measurements of a wheel; a new profile usually lands on its key or the next ones down).
WEAR_STEPS = 2


def enabled(s: Settings) -> bool:
    """Whether a process with settings *s* warms the forecast caches at start-up."""
    return bool(s.forecast_on_upload) and s.forecast_warm_up


def build_table(s: Settings) -> float:
    """Build the growth table of the upload configuration (the first call of
    :func:`forecasts.growth_rates`) now; returns the seconds it took (≈ 0 when built
    already in this process)."""
    t0 = time.perf_counter()
    forecasts.growth_rates(forecasts.upload_config(s), s.default_radius_m)
    took = time.perf_counter() - t0
    if took > 0.05:
        log.info("forecast growth table built in %.1f s", took)
    return took


def radius_keys(radii, wear_steps: int = WEAR_STEPS) -> list[float]:
    """The cache keys of *radii* [m] (rounded to 0.1 mm, as :func:`forecasts.growth_rates`
    rounds) and of the *wear_steps* keys below each, largest first, once each."""
    keys: set[float] = set()
    for r in radii:
        if r is None or not (0.2 <= float(r) <= 0.7):  # the screening model's range
            continue
        k = round(float(r), 4)
        keys.update(round(k - 1e-4 * i, 4) for i in range(wear_steps + 1))
    return sorted(keys, reverse=True)


def recent_radius_keys(session: Session, limit: int = RECENT_PROFILES) -> list[float]:
    """:func:`radius_keys` of the radii of the *limit* most recent profiles (by id)."""
    rows = session.scalars(select(Profile.radius_m).order_by(Profile.id.desc()).limit(limit))
    return radius_keys(rows)


class RateWarmer:
    """Computes the growth rates of *keys* on a daemon thread (each one under the rates'
    lock, as an upload would); :meth:`stop` ends it after the radius in hand."""

    def __init__(self, s: Settings, keys: list[float]):
        self.config = forecasts.upload_config(s)
        self.keys = list(keys)
        self.done = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        if self.keys and self._thread is None:
            self._thread = threading.Thread(target=self.run, name="rate-warmer", daemon=True)
            self._thread.start()

    def run(self) -> None:
        t0 = time.perf_counter()
        try:
            for k in self.keys:
                if self._stop.is_set():
                    break
                forecasts.growth_rates(self.config, k)
                self.done += 1
                time.sleep(0)  # let a request thread take the GIL between two radii
        except Exception:  # a radius the model refuses: the upload will say so itself
            log.exception("warming the forecast growth rates failed")
        log.info("forecast growth rates of %d radii warmed in %.1f s", self.done,
                 time.perf_counter() - t0)  # fmt: skip

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)


def warm_up(factory: sessionmaker[Session], s: Settings) -> RateWarmer | None:
    """A process's start-up warm-up: the table now, the fleet's recent radii on a thread
    (returned, started; None when warming is off)."""
    if not enabled(s):
        return None
    try:  # a warm-up that fails leaves the work to the first uploads, as before it existed
        build_table(s)
        with factory() as session:
            keys = recent_radius_keys(session)
    except Exception as exc:
        log.warning("forecast warm-up skipped: %s: %s", type(exc).__name__, exc)
        return None
    warmer = RateWarmer(s, keys)
    warmer.start()
    return warmer

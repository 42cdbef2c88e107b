"""Dask worker preload (``dask worker ADDRESS --preload app.jobs.preload``, or ``wheelpoly
worker``): imports the forecast code and runs one small forecast (which compiles, or loads
from ``NUMBA_CACHE_DIR``, the numba kernel of the forecast's OOR extremes), and one short
wear-loop iteration so the engine's numba kernels are compiled (or loaded) before the first
``full`` task; ``WHEELPOLY_WORKER_WARM_ENGINE=0`` skips the latter."""

from __future__ import annotations

import logging
import os

log = logging.getLogger("wheelpoly.worker")


def warm_up() -> None:
    """One forecast of a synthetic one-order profile (a few milliseconds once imported)."""
    import numpy as np

    from wheelpoly_core.analysis import analyze_profile
    from wheelpoly_core.profiles import RoughnessProfile
    from wheelpoly_core.prognosis import forecast_profile, start_profile

    c_mm = 2 * np.pi * 430.0
    x = np.arange(1024) * c_mm / 1024
    r = 10.0 * np.sin(2 * np.pi * 20 * x / c_mm)
    prof = RoughnessProfile(position_mm=x, radius_deviation_um=r, spacing_mm=c_mm / 1024)
    start = start_profile(analyze_profile(prof, radius_m=0.43))
    forecast_profile(start, np.full(len(start.order), 0.1), speed_kmh=300.0, radius_m=0.43)


def warm_engine() -> None:
    """One wear-loop iteration of 2 revolutions on round wheels (compiles the kernels)."""
    import dataclasses

    from wheelpoly_core.wear import iteration as it
    from wheelpoly_core.wear.initial import initial_profiles

    cfg = dataclasses.replace(it.WearLoopConfig(), n_iterations=1, revolutions=2)
    it.wear_iterate(initial_profiles({}), config=cfg)


def dask_setup(worker=None) -> None:  # the name Dask's preload mechanism calls
    import app.jobs.tasks  # noqa: F401  (the task functions the service submits)

    warm_up()
    if os.environ.get("WHEELPOLY_WORKER_WARM_ENGINE", "1") not in ("0", "false", "no"):
        try:
            warm_engine()
        except Exception:  # a worker without the engine still runs screening tasks
            log.exception("engine warm-up failed")
    log.info("wheelpoly worker ready")

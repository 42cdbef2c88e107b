"""The step control's bisection for the incoherent rail wear (``_bounded_distance``) against
its formulation before 2026-12-21, kept here: the removed step shifted by its minimum and
the profile's bound recomputed at every halving.  The distances must be equal bitwise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wheelpoly_core.wear.iteration import WearLoopConfig, _bounded_distance


def _reference(profile, removed_at, config, d, d_req):
    def ratio(removed):
        amp = np.maximum(np.ptp(profile, axis=1), config.amplitude_floor_um * 1e-6)
        step = np.ptp(removed, axis=1)
        with np.errstate(divide="ignore"):
            return float(np.min(np.where(step > 0, config.max_step_fraction * amp / step, np.inf)))

    d_min = min(config.min_distance_km * 1e3, d_req)
    lo, hi = max(d * 1e-3, d_min), d_req
    if ratio(removed_at(lo)) < 1.0:
        return lo
    for _ in range(60):
        mid = math.sqrt(lo * hi)
        if ratio(removed_at(mid)) >= 1.0:
            lo = mid
        else:
            hi = mid
    return lo


@pytest.mark.parametrize("seed", range(6))
def test_bounded_distance_equals_the_formulation_before_bitwise(seed):
    rng = np.random.default_rng(seed)
    profile = rng.normal(0, 1e-6 * rng.uniform(0.5, 20), (8, 3600))
    wear_per_m = np.abs(rng.normal(0, 1e-12, (8, 3600))) + 4e-13
    rail = rng.normal(0, 1e-9 * rng.uniform(0.1, 10), (8, 3600))
    rail[rng.integers(8)] = 0.0  # a wheel without rail-driven wear
    length = 10 * 2 * np.pi * 0.43
    cfg = WearLoopConfig(max_step_fraction=float(rng.uniform(0.02, 0.3)))

    def removed_at(dist):
        w = wear_per_m * dist + rail * math.sqrt(dist / length)
        return w - w.min(axis=1, keepdims=True)

    d_req = 550e3
    for d in (d_req * rng.uniform(0.01, 1.0), 1.0, d_req):
        got = _bounded_distance(profile, wear_per_m, rail, length, cfg, d, d_req)
        assert got == _reference(profile, removed_at, cfg, d, d_req)

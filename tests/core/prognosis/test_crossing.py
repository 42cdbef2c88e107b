"""Threshold crossings of a forecast (issue 10, upload-time cost): the safeguarded regula
falsi of ``prognosis.limits.first_crossing`` against analytic roots and against plain bisection
to the same 1 m tolerance, and the predicted-profile tables against the direct formula."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from wheelpoly_core import prognosis as fc
from wheelpoly_core.prognosis import forecast as forecast_module
from wheelpoly_core.prognosis import limits, trajectory

GRID = np.linspace(0.0, 200_000.0, 41)  # the service's trajectory grid [km]
TOL = limits.CROSSING_TOL_KM


def _bisect(fun, limit, grid):
    """Reference: the grid search then plain bisection to 1 m (the former implementation)."""
    v = fun(grid)
    i = int(np.nonzero(v >= limit)[0][0])
    lo, hi = float(grid[i - 1]), float(grid[i])
    while hi - lo >= TOL:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if fun(np.array([mid]))[0] >= limit else (mid, hi)
    return hi


class Counted:
    def __init__(self, f):
        self.f, self.calls = f, 0

    def __call__(self, d):
        self.calls += 1
        return self.f(np.asarray(d, dtype=float))


CASES = [
    # (function of d [km], limit, analytic root [km])
    (lambda d: 0.5e-3 * d, 30.0, 60_000.0),  # linear: level growing 0.5 dB per 1 000 km
    (lambda d: 8.0 * 10 ** (1.5e-3 * d / 20), 0.08e3, 20 * math.log10(10.0) / 1.5e-3),  # exp
    (lambda d: np.sqrt(d), 123.4, 123.4**2),  # concave: one-sided regula falsi stalls
    (lambda d: (d / 1e5) ** 8, 0.3, 1e5 * 0.3 ** (1 / 8)),  # flat then steep (convex)
    (lambda d: np.maximum(2e-4 * d, 1e-3 * d - 90.0), 40.0, 130_000.0),  # kink (like max/min)
]


@pytest.mark.parametrize("fun,limit,root", CASES)
def test_crossing_is_the_analytic_root_within_one_metre(fun, limit, root):
    f = Counted(fun)
    d = limits.first_crossing(f, limit, GRID)
    assert root <= d + 1e-9 and d - root < TOL  # the first point at or above the limit
    assert fun(np.array([d]))[0] >= limit
    assert abs(d - _bisect(fun, limit, GRID)) < TOL
    assert f.calls <= 1 + 2 * limits._BISECTIONS  # and it terminates (bisection fallback)


def test_crossing_calls_far_fewer_than_bisection_for_smooth_growth():
    f = Counted(CASES[1][0])
    limits.first_crossing(f, CASES[1][1], GRID)
    assert f.calls <= 12  # bisection of a 5 000 km interval to 1 m takes 1 + 23 calls


def test_no_crossing_and_already_crossed():
    assert limits.first_crossing(lambda d: 0 * d, 1.0, GRID) is None
    assert limits.first_crossing(lambda d: 0 * d + 2.0, 1.0, GRID) == 0.0


@pytest.mark.parametrize("n_angles", [2792, 9000])  # every angle; every 3rd (> 4 096)
def test_oor_basis_rows_are_each_orders_inverse_dft(n_angles):
    """Row n of the basis is irfft of the spectrum with only order n kept (at the kept
    angles), and p0 is the whole inverse DFT: the identity the predicted profile rests on."""
    rng = np.random.default_rng(n_angles)
    x = rng.normal(size=(2, n_angles // 2 + 1)) + 1j * rng.normal(size=(2, n_angles // 2 + 1))
    x[:, 0] = x[:, 0].real
    start = SimpleNamespace(order=np.arange(1, 41), track_spectra=x, n_angles=n_angles)
    ob = trajectory.oor_basis(start)
    stride = -(-n_angles // trajectory._MAX_OOR_ANGLES)
    ref_p0 = np.fft.irfft(x, n=n_angles, axis=-1)[:, ::stride]
    np.testing.assert_allclose(ob.p0, ref_p0.reshape(-1), rtol=0, atol=1e-12)
    for n in (1, 20, 40):
        only = np.zeros_like(x)
        only[:, n] = x[:, n]
        ref = np.fft.irfft(only, n=n_angles, axis=-1)[:, ::stride].reshape(-1)
        np.testing.assert_allclose(ob.basis[n - 1], ref, rtol=0, atol=1e-12)
    assert ob.n_tracks == 2 and ob.n_kept == ref_p0.shape[1]


@pytest.mark.parametrize("p", [1, 2, 41, 101])
def test_unthreaded_matmul_is_the_matrix_product(p):
    rng = np.random.default_rng(p)
    a, b = rng.normal(size=(p, 40)), rng.normal(size=(40, 2792))
    np.testing.assert_allclose(trajectory._unthreaded_matmul(a, b), a @ b, rtol=1e-12, atol=1e-12)


def test_demo_fleet_crossings_match_the_bisection_within_one_metre(monkeypatch):
    """The demo fleet's latest profiles forecast with the service's grid and screening-like
    growth: every crossing (mid and band ends) within 1 m of the former bisection's."""
    from app import demo
    from wheelpoly_core.analysis import analyze_profile
    from wheelpoly_core.profiles import RoughnessProfile

    model = demo.fleet_model()
    j = len(model.mileages_km) - 1
    kw = dict(speed_kmh=300.0, horizon_km=200_000.0, n_points=41, km_per_day=1500.0)
    n_cmp = 0
    for sp in model.wheels[:6]:
        x, r = demo.profile_samples(model, sp, j)
        prof = RoughnessProfile(position_mm=x, radius_deviation_um=r, spacing_mm=x[1] - x[0])
        start = fc.start_profile(analyze_profile(prof, radius_m=sp.radius_m))
        growth = 0.4 + 0.05 * np.arange(1, 41)  # dB per 1 000 km, rising with the order
        fast = fc.forecast_profile(start, growth, **kw)
        with monkeypatch.context() as m:
            m.setattr(forecast_module, "first_crossings", _bisect_each)
            ref = fc.forecast_profile(start, growth, **kw)
        for a, b in zip(fast.thresholds, ref.thresholds, strict=True):
            for u, v in [(a.distance_km, b.distance_km), *zip(a.band_km, b.band_km, strict=True)]:
                assert (u is None) == (v is None)
                if u is not None:
                    assert abs(u - v) <= TOL, (sp, a.name)
                    n_cmp += 1
    assert n_cmp >= 6 * 3  # the crossings exist (within the horizon)


def _bisect_each(searches, grid, evaluate=None):
    return [_bisect_or_none(fun, limit, grid) for fun, limit in searches]


def _bisect_or_none(fun, limit, grid):
    v = fun(grid)
    hit = np.nonzero(v >= limit)[0]
    if hit.size == 0:
        return None
    return 0.0 if hit[0] == 0 else _bisect(fun, limit, grid)


def test_lockstep_searches_are_the_searches_one_by_one():
    """first_crossings runs the searches' steps together: the same crossings as
    first_crossing search by search (every case above, one that never crosses, one crossed
    at 0), and each round asks every unfinished search's points in one call."""
    searches = [(f, limit) for f, limit, _ in CASES]
    searches += [(lambda d: 0 * d, 1.0), (lambda d: 0 * d + 2.0, 1.0)]
    rounds = []

    def evaluate(reqs):
        rounds.append([i for i, _ in reqs])
        return [searches[i][0](np.asarray(d, dtype=float)) for i, d in reqs]

    got = limits.first_crossings(searches, GRID, evaluate)
    assert got == [limits.first_crossing(f, limit, GRID) for f, limit in searches]
    assert got[-2:] == [None, 0.0]
    assert rounds[0] == list(range(len(searches)))  # every grid in the first round
    assert len(rounds) < sum(len(r) for r in rounds) / 2  # probes shared rounds
    assert limits.first_crossings(searches, GRID) == got  # the default: each fun on its own

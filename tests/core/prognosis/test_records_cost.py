"""The held-out records' CPU cut (issue 17, helper core17) changes no number:
``model_choice.skill_records`` evaluates every origin's shapes in one pass per shape
(``_origin_errors``: each row with its origin's fitted parameters, ``ShapeFits.params``)
instead of one ``shape_deltas(...).stacked`` per origin, and fits the shapes on the
prefix's rows of the wheel's levels instead of the levels of the prefix's amplitudes. The
records equal, float for float, the formulation before, kept here verbatim, on the seeded
synthetic fleet's histories and on the corner cases (orders in the background at some
origins only, one order, 3–5 profiles, repeat measurements, one distance, clipped
extrapolations), with and without a fleet prior and the per-order model error."""

from __future__ import annotations

import numpy as np
import pytest

from tests.core.prognosis import references as ref
from wheelpoly_core.prognosis import calibration as cb
from wheelpoly_core.prognosis import model_choice as mc
from wheelpoly_core.prognosis import prefix_fits as pf
from wheelpoly_core.prognosis import shapes as shp
from wheelpoly_core.prognosis import synthetic as syn


def _before_skill_records(*args, **kw):
    """model_choice.skill_records before (one shape_deltas and one stacked per origin)."""
    return ref.records_per_origin(*args, values="stacked", **kw)


@pytest.fixture(scope="module")
def histories():
    return ref.synthetic_histories()


def _band(histories):
    return ref.band_cases(histories)


def _corner_cases():
    """(distance_km, amplitude_um) of histories the synthetic fleet may not have."""
    rng = np.random.default_rng(1717)
    out = []
    a8 = np.abs(rng.normal(2.0, 0.3, (8, 6))) * np.linspace(1, 30, 8)[:, None]
    d8 = np.array([1e3, 9e3, 21e3, 30e3, 30_050.0, 44e3, 51e3, 70e3])  # a repeat
    late = a8.copy()
    late[:5, [1, 3]] = 0.05  # in the background until the later profiles: the early
    late[5:, [1, 3]] = 80.0  # origins set their physics columns, the later ones do not
    quiet = np.full((8, 6), 0.2)  # no order above the background: physics only
    out += [(d8, a8), (d8, late), (d8, a8[:, :1]), (d8, late[:, 1:2]), (d8, quiet)]
    out.append((np.array([0.0, 20e3, 40e3, 40_020.0, 40_099.0]), a8[:5]))  # last group of 3
    out.append((np.array([5e3, 5_040.0, 5_080.0, 5_090.0]), a8[:4]))  # one group: no recent
    out.append((np.array([3e3, 3e3, 3e3, 3e3]), a8[:4]))  # one distance: not increasing
    for k in (3, 4, 5):  # the exact quadratic and polyfit's at different origins
        out.append((np.linspace(0.0, 60e3, k), a8[:k]))
    # a fast decay and a fast growth: the laws clip and linear_um floors
    out.append((np.array([0.0, 1e4, 2e4, 3e4, 4e4, 5e4]), np.array([[30.0, 0.2], [10.0, 2.0],
                [3.0, 20.0], [1.0, 200.0], [0.3, 2000.0], [0.1, 2e4]])))  # fmt: skip
    return out


def _same(new, old):
    assert new.error_db.shape == old.error_db.shape
    assert np.array_equal(new.horizon_km, old.horizon_km)
    assert np.array_equal(new.error_db, old.error_db, equal_nan=True)
    assert np.array_equal(np.signbit(new.error_db), np.signbit(old.error_db))


def test_held_out_records_equal_the_formulation_before(histories):
    g = np.linspace(0.02, 0.2, 21)
    prior = cb.fleet_prior(
        [cb.fit_wheel(d, a, g) for d, a in _band(histories) if d.size >= cb.MIN_PROFILES]
    )
    n = shapes_nan = 0
    for d, a in _band(histories) + _corner_cases():
        gj = g[: a.shape[1]]
        for kw in ({}, {"prior": prior}, {"max_origins": 2}, {"max_origins": 40},
                   {"prior": prior, "order_error": True}):  # fmt: skip
            for k in range(3, d.size + 1):  # every length of the history
                cb._FIT_CACHE.clear()
                new = mc.skill_records(d[:k], a[:k], gj, **kw)
                cb._FIT_CACHE.clear()
                _same(new, _before_skill_records(d[:k], a[:k], gj, **kw))
                n += new.n
                shapes_nan += int(np.isnan(new.error_db[:, 1:]).any())
    assert n > 2000
    assert shapes_nan > 50  # shapes missing at some origins (the quadratic, recent, quiet)


def test_the_fleet_tasks_records_equal_the_formulation_before():
    """The records of a fleet job's wheels: the demo trainset's histories (K = 7, J = 21)."""
    from wheelpoly_core.prognosis.synthetic import synthetic_wheels

    rng = np.random.default_rng(64)
    checked = 0
    for w in synthetic_wheels(3, seed=17):
        h = syn.history_of(w)
        from wheelpoly_core.prognosis.history import band_amplitudes

        a = band_amplitudes(h, (10, 30))
        g = rng.normal(0.1, 0.05, a.shape[1])
        cb._FIT_CACHE.clear()
        new = mc.skill_records(h.mileage_km, a, g)
        cb._FIT_CACHE.clear()
        _same(new, _before_skill_records(h.mileage_km, a, g))
        checked += new.n
    assert checked > 100


def test_shape_fits_params_are_the_laws():
    """``ShapeFits.params``: law(uu, *parameters) is ``laws[s](uu)``; with each parameter
    repeated per row ((P, J) arrays, (P, 1) floats) the same numbers."""
    d, a = _corner_cases()[0]
    fits = shp.fit_order_shapes(d, mc._levels(a))
    assert set(fits.params) == set(shp.FITTED_SHAPES) == set(fits)
    uu = np.array([0.0, 0.001, 0.85, 12.3456, 1e3, 1e6])[:, None]
    for s, (law, params) in fits.params.items():
        want = fits.laws[s](uu)
        assert np.array_equal(law(uu, *params), want)
        rows = [np.broadcast_to(p, (uu.shape[0], np.size(p))) if np.ndim(p)
                else np.full((uu.shape[0], 1), p) for p in params]  # fmt: skip
        assert np.array_equal(law(uu, *rows), want)
        assert np.array_equal(shp._clip_delta(law(uu, *params)), fits[s](uu[:, 0] * 1e3))


def _designs():
    """Weighted NNLS designs as ``_fit_wheel``'s FGLS builds them: [1, q]·w, e²·w."""
    rng = np.random.default_rng(7)
    for n in (2, 3, 12, 63, 147, 400):
        q = (8.686 / rng.lognormal(0.0, 1.2, n)) ** 2
        e2 = rng.gamma(0.7, 1.0, n) * (0.3 + 0.02 * q)
        for var_r, var_a in ((0.0, 1.0), (0.2, 0.05), (1e-4, 3.0)):
            w = 1.0 / (var_r + var_a * q)
            yield np.column_stack([np.ones(n), q]) * w[:, None], e2 * w
    yield np.array([[1.0, 2.0], [1.0, 4.0]]), np.array([-1.0, -2.0])  # both at the bound
    yield np.array([[1.0, 0.0], [1.0, 0.0]]), np.array([1.0, 3.0])  # a zero column


def test_nnls_is_scipys():
    from scipy.optimize import nnls

    for x, y in _designs():
        assert np.array_equal(cb._nnls(x, y), nnls(x, y)[0])
    x, y = next(_designs())
    assert np.array_equal(cb._nnls(np.asfortranarray(x), y), nnls(x, y)[0])  # via nnls
    big = np.array([[1e308, 1.0], [1e308, 2.0]])  # large, finite: directly, the same
    assert np.array_equal(cb._nnls(big, np.array([1.0, 2.0])), nnls(big, [1.0, 2.0])[0])
    for bad in (np.nan, np.inf):  # nnls's own error
        with pytest.raises(ValueError):
            cb._nnls(x, np.where(np.arange(y.size) == 1, bad, y))


def test_wheel_fits_equal_those_of_scipys_nnls(histories, monkeypatch):
    """Every field of the fits of the histories' prefixes, the solver called directly and
    through ``scipy.optimize.nnls`` (the formulation before)."""
    g = np.linspace(0.02, 0.2, 21)
    cases = [(d[:k], a[:k]) for d, a in _band(histories) for k in range(3, d.size + 1)]
    new = [cb._fit_wheel(d, a, g[: a.shape[1]], 3, 1.0, 3.0) for d, a in cases]
    monkeypatch.setattr(cb, "_nnls_solver", lambda: None)
    old = [cb._fit_wheel(d, a, g[: a.shape[1]], 3, 1.0, 3.0) for d, a in cases]
    assert len(new) > 50
    assert new == old
    assert len({f.noise_db for f in new}) > 20  # the NNLS decided them


def _fit_or_none(d, a, g):
    from wheelpoly_core.errors import WheelpolyError

    try:
        return cb._fit_wheel(d, a, g, cb.MIN_PROFILES, 1.0, 3.0)
    except (WheelpolyError, ValueError):
        return None


def test_prefix_fits_equal_fit_wheel_prefix_by_prefix(histories):
    """``fit_prefixes`` (every prefix's sums in one (T, K, J) array) against ``_fit_wheel``
    of each prefix: every field equal, None where the fit raises."""
    rng = np.random.default_rng(5)
    cases = _band(histories) + _corner_cases()
    n_fits = n_none = 0
    for d, a in cases:
        for g in (
            np.linspace(0.02, 0.2, a.shape[1]),
            rng.normal(0.1, 0.1, a.shape[1]),
            np.where(np.arange(a.shape[1]) % 3 == 0, 0.0, 0.1),  # orders without growth
            np.zeros(a.shape[1]),  # no growth at all: every fit fails
        ):
            ts = list(range(2, d.size + 1))
            cb._FIT_CACHE.clear()
            got = pf.fit_prefixes(d, a, g, ts)
            want = [_fit_or_none(d[:t], a[:t], g) for t in ts]
            assert got == want
            n_fits += sum(f is not None for f in got)
            n_none += sum(f is None for f in got)
    assert n_fits > 200
    assert n_none > 40


def test_prefix_fits_share_fit_wheels_cache(histories):
    d, a = _band(histories)[0]
    g = np.linspace(0.02, 0.2, 21)
    cb._FIT_CACHE.clear()
    first = cb.fit_wheel(d[:4], a[:4], g)
    got = pf.fit_prefixes(d, a, g, [3, 4, 5])
    assert got[1] is first  # served from the cache
    assert cb.fit_wheel(d[:5], a[:5], g) is got[2]  # and kept for fit_wheel
    assert got[0] == _fit_or_none(d[:3], a[:3], g)


def _same_fits(got, want):
    assert list(got) == list(want)
    assert list(got.params) == list(want.params)
    for s, (law, params) in want.params.items():
        glaw, gparams = got.params[s]
        assert glaw is law
        assert len(gparams) == len(params)
        for p, q in zip(gparams, params, strict=True):
            assert np.array_equal(p, q)
            assert np.array_equal(np.signbit(p), np.signbit(q))


def test_prefix_shapes_equal_fit_order_shapes_prefix_by_prefix(histories):
    """``fit_prefix_shapes`` (the lines of every prefix in one (T, K, 3J) array) against
    ``fit_order_shapes`` of each prefix: the same shapes, laws and parameters."""
    n = 0
    for d, a in _band(histories) + _corner_cases():
        lv = mc._levels(a)
        ts = list(range(2, d.size + 1))
        got = shp.fit_prefix_shapes(d, lv, ts)
        for t, fits in zip(ts, got, strict=True):
            _same_fits(fits, shp.fit_order_shapes(d[:t], lv[:t]))
            n += len(fits)
        for sub in ([3], ts[-2:], [d.size]):  # any set of lengths
            for t, fits in zip(sub, shp.fit_prefix_shapes(d, lv, sub), strict=True):
                _same_fits(fits, shp.fit_order_shapes(d[:t], lv[:t]))
    assert n > 500
    d, a = _corner_cases()[0]
    lv = mc._levels(a)
    for shapes in (["rate", "recent"], ["rm_law"]):  # (prefix by prefix)
        for t, fits in zip([2, 5], shp.fit_prefix_shapes(d, lv, [2, 5], shapes), strict=True):
            _same_fits(fits, shp.fit_order_shapes(d[:t], lv[:t], shapes))
    bad = lv.copy()
    bad[-1, 0] = np.nan  # the prefixes before it fit, the whole one raises, as before
    _same_fits(shp.fit_prefix_shapes(d, bad, [4])[0], shp.fit_order_shapes(d[:4], lv[:4]))
    with pytest.raises(shp.InsufficientData):
        shp.fit_prefix_shapes(d, bad, [4, d.size])

"""The shape mixture's CPU cut (issue 17, helper shapes17) changes no number: the fitted
shapes (``shapes.fit_order_shapes``: the quadratic's least squares without np.polyfit's
wrapper, the repeat groups of ``recent`` on Python floats, the laws clipped by their
caller), ``ShapeDeltas.stacked`` (every shape's values in one array, one clip and one
assignment of the background orders' physics columns for all) and the held-out records
built on them equal, float for float, the formulation before, kept here verbatim, on the
seeded synthetic fleet's histories and on the corner cases (repeat measurements, one order,
orders in the background, 2–4 profiles, one distance, clipped extrapolations)."""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
import pytest

from tests.core.prognosis import references as ref
from wheelpoly_core.prognosis import calibration as cb
from wheelpoly_core.prognosis import model_choice as mc
from wheelpoly_core.prognosis import shapes as shp


def _before_fit_order_shapes(distance_km, level_db, shapes=shp.FITTED_SHAPES):
    """shapes.fit_order_shapes before (np.polyfit, np.ptp, np.diff's groups, one clip per
    shape inside each law)."""
    x = np.asarray(distance_km, dtype=float) / 1e3
    y = np.asarray(level_db, dtype=float)
    k = x.size
    if y.ndim != 2 or y.shape[0] != k or not np.all(np.isfinite(y)):
        raise shp.InsufficientData("levels must be finite, (K, J)", field="level_db")
    xk = float(x[-1])
    out = _BeforeShapeFits()
    clip = shp._clip_delta
    flat = np.ptp(x) == 0  # one distance: no shape
    fit = [s for s in ("rm_law", "linear_um") if s in shapes and k >= shp._MIN_POINTS[s]]
    lines = shp._shape_lines(x, y, [] if flat else fit)
    rate = lines["rate"][1]
    for name in shapes:
        if k < shp._MIN_POINTS[name] or flat:
            continue
        if name == "rate":
            out.add(name, lambda uu, r=rate: clip(uu * r))
        elif name == "quadratic":
            c2, c1, _ = np.polyfit(x - xk, y, 2) if k > 3 else shp._exact_quadratic(x - xk, y)
            vertex = np.where(c2 < 0, -c1 / np.where(c2 < 0, 2 * c2, 1.0), np.inf)
            vertex = np.where(vertex > 0, vertex, np.inf)

            def quad(uu, c1=c1, c2=c2, vertex=vertex):
                uu = np.minimum(uu, vertex)
                return clip(c1 * uu + c2 * uu**2)

            out.add(name, quad)
        elif name == "rm_law":
            ok = np.all(y > shp._MIN_RM_LEVEL_DB, axis=0)
            ln_a, ln_b = lines["rm_law"]
            cap = math.log(shp._MAX_DELTA_DB)
            now = np.exp(np.minimum(ln_a + ln_b * xk, cap))

            def rm(uu, ok=ok, ln_a=ln_a, ln_b=ln_b, now=now, rate=rate, cap=cap):
                law = np.exp(np.minimum(ln_a + ln_b * (xk + uu), cap)) - now
                return clip(np.where(ok, law, rate * uu))

            out.add(name, rm)
        elif name == "linear_um":
            a0, v = lines["linear_um"]
            now = np.maximum(a0 + v * xk, shp._MIN_AMPLITUDE_UM)

            def lin(uu, a0=a0, v=v, now=now):
                a = np.maximum(a0 + v * (xk + uu), shp._MIN_AMPLITUDE_UM)
                return clip(20.0 * np.log10(a / now))

            out.add(name, lin)
        elif name == "recent":
            last2 = _before_last_two_groups(x)
            if last2 is None:
                continue
            r_last = shp._line(x[last2], y[last2])[1]
            out.add(name, lambda uu, r=r_last: clip(uu * r))
    return out


class _BeforeShapeFits(dict):
    """shapes.ShapeFits before (the laws clip their own values)."""

    def __init__(self):
        super().__init__()
        self.laws: dict[str, Any] = {}

    def add(self, name: str, law) -> None:
        self.laws[name] = law
        self[name] = lambda u, law=law: law(shp._column_mm(u))

    def at(self, u_km, names) -> list[np.ndarray]:
        """[Δ_s(u) for s in names], each a fresh array."""
        uu = shp._column_mm(u_km)
        return [self.laws[s](uu) for s in names]


def _before_last_two_groups(x_mm: np.ndarray) -> np.ndarray | None:
    """shapes._last_two_groups before (numpy's diff)."""
    new_group = np.diff(x_mm) * 1e3 >= shp.REPEAT_KM
    starts = np.flatnonzero(new_group) + 1  # first profile of every group but the first
    if starts.size == 0:
        return None
    first = 0 if starts.size == 1 else int(starts[-2])
    return np.arange(first, x_mm.size)


class _BeforeShapeDeltas(mc.ShapeDeltas):
    """model_choice.ShapeDeltas before: each shape's values clipped and its background
    columns set on their own, the physics columns cut from the full outer product."""

    def at(self, u_km, names) -> list[np.ndarray]:
        fitted = [s for s in names if s != "physics"]
        vs = dict(zip(fitted, self.fits.at(u_km, fitted), strict=True)) if fitted else {}
        if "physics" in names or (fitted and self.rest.size):
            phys = self.physics(u_km)
            if fitted and self.rest.size:
                cols = phys[:, self.rest]
                for v in vs.values():
                    v[:, self.rest] = cols
        return [phys.copy() if s == "physics" else vs[s] for s in names]


def _before_shape_deltas(distance_km, amplitude_um, physics_rate, shapes=mc.SHAPES):
    """model_choice.shape_deltas before (on the fits and the ``at`` before)."""
    import functools

    rate = np.asarray(physics_rate, dtype=float)
    sig = mc.signal_orders(amplitude_um)
    fits = {}
    if sig.any():
        fits = _before_fit_order_shapes(
            distance_km, mc._levels(amplitude_um), [s for s in shapes if s != "physics"]
        )
    out = _BeforeShapeDeltas(rate, fits, np.flatnonzero(~sig))
    if "physics" in shapes:
        out["physics"] = out.physics
    for name in fits:
        out[name] = functools.partial(out._shaped, name)
    return out


def _before_skill_records(*args, **kw):
    """model_choice.skill_records before (the shapes' values stacked from ``at``)."""
    return ref.records_per_origin(*args, deltas_of=_before_shape_deltas, values="at", **kw)


@pytest.fixture(scope="module")
def histories():
    return ref.synthetic_histories()


def _band(histories):
    return ref.band_cases(histories)


#: Distances beyond the last profile [km]: 0, the crossing searches' range, and far enough
#: that the ±400 dB clip acts on the fast shapes.
_U = np.array([0.0, 1.0, 850.0, 12_345.6, 1e5, 4e5, 3e6, 1e9])


def _corner_cases():
    """(distance_km, amplitude_um) of histories the synthetic fleet may not have."""
    rng = np.random.default_rng(17)
    out = []
    a6 = np.abs(rng.normal(2.0, 0.3, (6, 6))) * np.linspace(1, 30, 6)[:, None]
    a6b = a6.copy()
    a6b[:, [2, 4]] = 0.05  # two orders in the background: their physics columns
    d6 = np.array([1_000.0, 9_000.0, 21_000.0, 30_000.0, 30_050.0, 44_000.0])  # a repeat
    out += [(d6, a6), (d6, a6b), (d6, a6[:, :1]), (d6, a6b[:, 2:3]), (d6, a6[:, 3:5])]
    # repeats at the end (the last group of 3) and in both last groups
    out.append((np.array([0.0, 20_000.0, 40_000.0, 40_020.0, 40_099.0]), a6[:5]))
    out.append((np.array([0.0, 20_000.0, 20_050.0, 40_000.0, 40_020.0]), a6[:5]))
    out.append((np.array([5_000.0, 5_040.0, 5_080.0]), a6[:3]))  # one group: no ``recent``
    out.append((np.array([3_000.0, 3_000.0, 3_000.0, 3_000.0]), a6[:4]))  # one distance
    for k in (2, 3, 4):  # the exact quadratic (3), polyfit's (4)
        out.append((np.linspace(0.0, 60_000.0, k), a6[:k]))
    # a fast decay and a fast growth: the laws clip and linear_um floors
    out.append((np.array([0.0, 1e4, 2e4, 3e4, 4e4]), np.array([[30.0, 0.2], [10.0, 2.0],
                [3.0, 20.0], [1.0, 200.0], [0.3, 2000.0]])))  # fmt: skip
    return out


def _levels_cases(histories):
    return [(d, mc._levels(a)) for d, a in _band(histories) + _corner_cases()]


def test_fitted_shapes_equal_the_formulation_before(histories):
    n_shapes = clipped = 0
    for d, lv in _levels_cases(histories):
        for k in range(2, d.size + 1):
            new, old = shp.fit_order_shapes(d[:k], lv[:k]), _before_fit_order_shapes(d[:k], lv[:k])
            assert list(new) == list(old)
            names = list(new)
            n_shapes += len(names)
            for s in names:
                assert np.array_equal(new[s](_U), old[s](_U), equal_nan=True), (s, k)
            for got, want in zip(new.at(_U, names), old.at(_U, names), strict=True):
                assert np.array_equal(got, want, equal_nan=True)
            clipped += sum(int((np.abs(v) == 400.0).any()) for v in old.at(_U, names))
    assert n_shapes > 500
    assert clipped > 50  # the ±400 dB clip acted on many of them


@pytest.mark.parametrize(
    "names",
    [list(mc.SHAPES), ["rate", "quadratic", "rm_law", "linear_um", "recent"], ["physics"],
     ["recent", "physics", "rate"], ["linear_um", "rate"], ["quadratic"]],
)  # fmt: skip
def test_stacked_shape_deltas_equal_the_formulation_before(histories, names):
    rates = np.linspace(-0.3, 1.2, 21)
    checked = 0
    for d, a in _band(histories) + _corner_cases():
        r = rates[: a.shape[1]]
        for k in range(2, d.size + 1):
            new, old = mc.shape_deltas(d[:k], a[:k], r), _before_shape_deltas(d[:k], a[:k], r)
            assert list(new) == list(old)
            ns = [s for s in names if s in new]
            if not ns:
                continue
            got, want = new.stacked(_U, ns), np.stack(old.at(_U, ns))
            assert got.shape == want.shape == (len(ns), _U.size, a.shape[1])
            assert np.array_equal(got, want, equal_nan=True)
            assert np.array_equal(np.signbit(got), np.signbit(want))
            for g, w in zip(new.at(_U, ns), old.at(_U, ns), strict=True):
                assert np.array_equal(g, w, equal_nan=True)
            for s in ns:
                assert np.array_equal(new[s](_U), old[s](_U), equal_nan=True)
            checked += 1
    assert checked > 20
    assert new.at(_U, []) == []


def test_held_out_records_equal_the_formulation_before(histories):
    g = np.full(21, 0.05)
    prior = cb.fleet_prior(
        [cb.fit_wheel(d, a, g) for d, a in _band(histories) if d.size >= cb.MIN_PROFILES]
    )
    n = 0
    for d, a in _band(histories) + _corner_cases()[:2]:
        for p in (None, prior):
            new = mc.skill_records(d, a, g[: a.shape[1]], prior=p)
            old = _before_skill_records(d, a, g[: a.shape[1]], prior=p)
            assert np.array_equal(new.horizon_km, old.horizon_km)
            assert np.array_equal(new.error_db, old.error_db, equal_nan=True)
            n += new.n
    assert n > 100


def test_quadratic_least_squares_is_np_polyfit():
    rng = np.random.default_rng(3)
    for k, j in ((4, 1), (5, 21), (7, 21), (40, 3)):
        x = np.sort(rng.uniform(-80.0, 0.0, k))
        x[-1] = 0.0
        for y in (rng.normal(20.0, 5.0, (k, j)), np.zeros((k, j)), -np.zeros((k, j))):
            assert np.array_equal(shp._polyfit2(x, y), np.polyfit(x, y, 2))
    # rank-deficient (two distinct distances): the same minimum-norm solution, no warning
    x = np.array([-20.0, -20.0, 0.0, 0.0])
    y = rng.normal(size=(4, 3))
    with pytest.warns(np.exceptions.RankWarning):
        want = np.polyfit(x, y, 2)
    assert np.array_equal(shp._polyfit2(x, y), want)


def test_repeat_groups_equal_numpy_diff():
    rng = np.random.default_rng(5)
    for _ in range(300):
        k = int(rng.integers(1, 12))
        x = np.cumsum(rng.choice([0.0, 0.02, 0.0999, 0.1, 0.10001, 7.0], size=k))
        got, want = shp._last_two_groups(x), _before_last_two_groups(x)
        assert (got is None) == (want is None)
        if got is not None:
            assert np.array_equal(got, want)
    # 0.1 Mm apart is a new group (≥ 100 km), 0.0999 is not
    assert np.array_equal(shp._last_two_groups(np.array([0.0, 0.1, 0.1999])), [0, 1, 2])
    assert shp._last_two_groups(np.array([0.0, 0.0999])) is None


def _list_batch(plan, names, physics):
    """forecast._mixture's batch before: the components as a list (``at``)."""
    fitted = [s for s in names if s != "physics"]

    def batch(u):
        vs = iter(plan.deltas.at(u, fitted))
        return [physics(u) if s == "physics" else next(vs) for s in names]

    return batch


@pytest.mark.parametrize("conformal", [True, False])
def test_mixture_of_the_stacked_components_equals_the_sums_of_the_list(histories, conformal):
    """MixtureLevelModel's mixture Σ w_s Δ_s and spread Σ w_s (Δ_s − Δ̄)² of the stacked
    components (one reduction from 0.0 over the components in order) against the sums of
    the list before, and every scenario's offsets: bit for bit, the sign of zeros included
    (Δ = −0 at u = 0 for a decaying order), for every wheel of the synthetic fleet, with the
    conformal band and with the model's (the spread), at one probe, at two, on a grid."""
    import dataclasses

    from wheelpoly_core.prognosis import forecast as fmod
    from wheelpoly_core.prognosis import trajectory as tr

    b = np.arange(9, 30)
    rng = np.random.default_rng(11)
    ds = (np.array([0.0]), np.array([0.0, 1.5]), np.array([2_499.9995, 2_500.0005]),
          np.linspace(0.0, 400_000.0, 41))  # fmt: skip
    n_mixed = n_conformal = 0
    band = _band(histories)
    g = rng.normal(0.05, 0.1, 21)  # decaying orders too
    records = [mc.skill_records(d_km, a, g) for d_km, a in band]
    for i, (d_km, a) in enumerate(band):
        fleet = mc.SkillRecords.concat(records[:i] + records[i + 1 :])
        plan = mc.plan_shapes(d_km, a, g, 1.3, own=records[i], fleet=fleet)
        base = tr.LevelModel(rng.normal(10, 3, 40), rng.normal(0.3, 0.4, 40),
                             np.abs(rng.normal(0.1, 0.05, 40)),
                             np.abs(rng.normal(0.1, 0.05, 40)),
                             np.abs(rng.normal(1.0, 0.3, 40)))  # fmt: skip
        new, _ = fmod._mixture(base, b, plan, 0.1)
        if not conformal:
            new = dataclasses.replace(new, conformal=None, _memo={})
        names = [s for s, w in plan.weights.weights.items()
                 if w > 0 and (s == "physics" or s in plan.deltas)]  # fmt: skip
        phys = next((f for _, f in new.components if not isinstance(f, functools.partial)), None)
        if new.batch is None or phys is None or len(names) < 2:
            continue
        old = dataclasses.replace(new, batch=_list_batch(plan, names, phys), _memo={})
        n_mixed += 1
        n_conformal += new.conformal is not None
        for d in ds:
            (m1, s1), (m0, s0) = new._mix(d), old._mix(d)
            assert isinstance(new.batch(d), np.ndarray)
            assert np.array_equal(m1, m0) and np.array_equal(np.signbit(m1), np.signbit(m0))
            if new.conformal is not None:
                assert s1 is None and s0 is None
            else:
                assert np.array_equal(s1, s0) and np.array_equal(np.signbit(s1), np.signbit(s0))
            got, want = new.offsets_all(d), old.offsets_all(d)
            for w in want:
                assert np.array_equal(got[w], want[w]), w
    assert n_mixed >= 6
    assert n_conformal == (n_mixed if conformal else 0)


def test_mixture_of_stacked_zeros_keeps_the_sums_sign():
    """Σ w_s Δ_s from 0.0 as the list's sum: components all −0 (every shape decaying, at
    u = 0) give +0 as ``sum`` does (0 + −0); the spread likewise."""
    from wheelpoly_core.prognosis import trajectory as tr

    base = tr.LevelModel(np.zeros(3), -np.ones(3), np.ones(3), np.ones(3), np.ones(3))
    vals = np.full((3, 2, 2), -0.0)
    vals[1, 1, 1] = 2.5
    comps = tuple((w, None) for w in (0.5, 0.25, 0.25))
    mix = tr.MixtureLevelModel(base, np.array([1, 2]), comps, 0.5, None, lambda d: vals.copy())
    want = sum(w * v for (w, _), v in zip(comps, vals, strict=True))
    got, spread2 = mix._mix(np.array([0.0, 0.0]))
    assert np.array_equal(got, want) and np.array_equal(np.signbit(got), np.signbit(want))
    assert not np.signbit(got).any() and got[1, 1] == 0.625
    want2 = sum(w * (v - want) ** 2 for (w, _), v in zip(comps, vals, strict=True))
    assert np.array_equal(spread2, want2)

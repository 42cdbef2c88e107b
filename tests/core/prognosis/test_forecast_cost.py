"""The forecast's CPU cuts (issue 17, a 64 000-wheel plan in 10 minutes) change no number:
every forecast of a seeded synthetic fleet (all growth families, all shapes, the EN 15313
crossing searched) and every held-out record equal, float for float, those of the
formulation before the cuts, kept here as reference functions and patched back in; the OOR
basis by a recurrence instead of cosines agrees to rounding (1e-12 relative over a whole
forecast, tested separately), and so do the OOR's extremes by the compiled kernel instead
of the matrix product (the kernel itself exactly the profile at every angle)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import pytest

from tests.core.prognosis import references as ref
from wheelpoly_core import prognosis as fc
from wheelpoly_core.prognosis import calibration as cb
from wheelpoly_core.prognosis import forecast as fmod
from wheelpoly_core.prognosis import limits as lim
from wheelpoly_core.prognosis import model_choice as mc
from wheelpoly_core.prognosis import shapes as shp
from wheelpoly_core.prognosis import synthetic as syn
from wheelpoly_core.prognosis import trajectory as tr


class _OneByOne(dict):
    """Shape callables evaluated one by one (``at`` as the loops before the batch)."""

    def at(self, u, names):
        return [self[s](u) for s in names]


def _old_shape_deltas(distance_km, amplitude_um, physics_rate, shapes=mc.SHAPES):
    """model_choice.shape_deltas before the cuts: each shape its own callable of u (u/10³
    formed in each), the physics columns of the orders below the background cut out of
    the full outer product at every call."""
    rate = np.asarray(physics_rate, dtype=float)

    def physics(u):
        return np.multiply.outer(np.asarray(u, dtype=float) / 1e3, rate)

    out = _OneByOne({"physics": physics} if "physics" in shapes else {})
    sig = mc.signal_orders(amplitude_um)
    if not sig.any():
        return out
    fitted = _old_fit_order_shapes(
        distance_km, mc._levels(amplitude_um), [s for s in shapes if s != "physics"]
    )
    for name, f in fitted.items():

        def shaped(u, f=f):
            v = f(u)
            v[:, ~sig] = physics(u)[:, ~sig]
            return v

        out[name] = shaped
    return out


def _old_fit_order_shapes(distance_km, level_db, shapes=shp.FITTED_SHAPES):
    """shapes.fit_order_shapes before the cuts (each law a function of u itself, np.clip)."""
    x = np.asarray(distance_km, dtype=float) / 1e3
    y = np.asarray(level_db, dtype=float)
    k = x.size
    xk = float(x[-1])
    out = {}

    def clip(v):
        return np.clip(v, -shp._MAX_DELTA_DB, shp._MAX_DELTA_DB)

    rate = shp._line(x, y)[1]
    for name in shapes:
        if k < shp._MIN_POINTS[name] or np.ptp(x) == 0:
            continue
        if name == "rate":
            out[name] = lambda u, r=rate: clip(np.multiply.outer(np.asarray(u) / 1e3, r))
        elif name == "quadratic":
            c2, c1, _ = np.polyfit(x - xk, y, 2) if k > 3 else shp._exact_quadratic(x - xk, y)
            vertex = np.where(c2 < 0, -c1 / np.where(c2 < 0, 2 * c2, 1.0), np.inf)
            vertex = np.where(vertex > 0, vertex, np.inf)

            def quad(u, c1=c1, c2=c2, vertex=vertex):
                uu = np.minimum(np.asarray(u, dtype=float)[:, None] / 1e3, vertex)
                return clip(c1 * uu + c2 * uu**2)

            out[name] = quad
        elif name == "rm_law":
            ok = np.all(y > shp._MIN_RM_LEVEL_DB, axis=0)
            ln_a, ln_b = shp._line(x, np.log(np.maximum(y, shp._MIN_RM_LEVEL_DB)), y**2)
            cap = math.log(shp._MAX_DELTA_DB)
            now = np.exp(np.minimum(ln_a + ln_b * xk, cap))

            def rm(u, ok=ok, ln_a=ln_a, ln_b=ln_b, now=now, rate=rate, cap=cap):
                uu = np.asarray(u, dtype=float)[:, None] / 1e3
                law = np.exp(np.minimum(ln_a + ln_b * (xk + uu), cap)) - now
                return clip(np.where(ok, law, rate * uu))

            out[name] = rm
        elif name == "linear_um":
            amp = 10.0 ** (np.minimum(y, shp._MAX_DELTA_DB) / 20.0)
            a0, v = shp._line(x, amp)
            now = np.maximum(a0 + v * xk, shp._MIN_AMPLITUDE_UM)

            def lin(u, a0=a0, v=v, now=now):
                uu = np.asarray(u, dtype=float)[:, None] / 1e3
                a = np.maximum(a0 + v * (xk + uu), shp._MIN_AMPLITUDE_UM)
                return clip(20.0 * np.log10(a / now))

            out[name] = lin
        elif name == "recent":
            last2 = shp._last_two_groups(x)
            if last2 is None:
                continue
            r_last = shp._line(x[last2], y[last2])[1]
            out[name] = lambda u, r=r_last: clip(np.multiply.outer(np.asarray(u) / 1e3, r))
    return out


class _OldGridOffsets:
    """No offsets kept: every caller computes them anew (the formulation before), the
    grid's OOR too."""

    def __init__(self, lm, grid):
        self.lm, self.grid, self.level0 = lm, grid, lm.level0

    def offsets(self, d_km, which):
        return self.lm.offsets(d_km, which)

    def grid_oor(self, ob, which):
        return fmod.oor_of_offsets(ob, self.level0, self.offsets(self.grid, which))


def _old_oor_basis(start):
    """trajectory.oor_basis before the cut (three temporaries of (J, T, N'))."""
    n_max = int(start.order[-1])
    x0 = start.track_spectra
    n_full = start.n_angles
    stride = -(-n_full // tr._MAX_OOR_ANGLES)
    p0 = np.fft.irfft(x0, n=n_full, axis=-1)[:, ::stride]
    theta = 2.0 * np.pi * np.arange(0, n_full, stride) / n_full
    xs = x0[:, 1 : n_max + 1].T
    basis = np.multiply.outer(np.arange(1, n_max + 1, dtype=float), theta)[:, None, :]
    basis = basis + np.angle(xs)[:, :, None]
    np.cos(basis, out=basis)
    basis *= (2.0 / n_full) * np.abs(xs)[:, :, None]
    return tr.OorBasis(p0.reshape(-1), basis.reshape(n_max, -1), x0.shape[0], p0.shape[-1])


def _old_first_crossings(searches, grid, evaluate=None):
    """The crossing searches before the lockstep: one after the other, each probe its own
    call of its function (the level model and the OOR product once per probe)."""
    return [lim.first_crossing(fun, limit, grid) for fun, limit in searches]


def _old_fit_wheel(
    mileage_km: np.ndarray,
    amplitude_um: np.ndarray,
    g: np.ndarray,
    min_profiles: int,
    min_signal_um: float,
    signal_ratio: float,
    order_error: bool = False,
):
    """calibration._fit_wheel before the cuts (np.median; the FGLS design rebuilt at each
    iteration), kept as the reference."""
    d = mileage_km / 1e3
    a = amplitude_um
    if a.ndim != 2 or a.shape[0] != d.shape[0] or a.shape[1] != g.shape[0]:
        raise cb.InvalidParameter(
            f"amplitude_um has shape {a.shape}; expected ({d.shape[0]}, {g.shape[0]})",
            field="amplitude_um",
        )
    k, j = a.shape
    if k < min_profiles:
        raise cb.InsufficientData(
            f"{k} profile(s) since re-profiling; an own fit needs at least {min_profiles}",
            field="profiles",
        )
    if not (np.all(np.isfinite(d)) and np.all(np.diff(d) > 0)):
        raise cb.InvalidParameter("mileages must be finite and increasing", field="mileage_km")
    if not (np.all(np.isfinite(a)) and np.all(a >= 0) and np.all(np.isfinite(g))):
        raise cb.InvalidParameter("amplitudes and growth rates must be finite",
                                  field="amplitude_um")  # fmt: skip
    a = np.maximum(a, 1e-6)
    peak = a.max(axis=0)
    keep = peak >= max(min_signal_um, signal_ratio * float(np.median(a)))
    keep &= g != 0.0
    if not keep.any():
        keep = np.zeros(j, dtype=bool)
        keep[int(np.argmax(np.where(g != 0.0, peak, -1.0)))] = True
    lv = cb.DB_PER_NEPER_AMPLITUDE * np.log(a / math.sqrt(2.0))
    q = (cb.DB_PER_NEPER_AMPLITUDE / a) ** 2  # (8.686/a)²: level variance per µm² of σ_a²
    dof = k * j - j - 1
    if dof < 1:
        raise cb.InsufficientData("too few profiles for the number of orders", field="profiles")
    # m̂ with the additive-noise weights (a/8.686)²: the large, recent amplitudes of a growing
    # order lead, where the exponential law holds best (the background floor bends the early
    # levels); its variance by the sandwich formula with the two estimated components
    w0 = 1.0 / q
    m, s0, e = cb._wls_multiplier(d, lv, g, w0)
    for _ in range(2):
        # weights from the fitted amplitudes, not the measured ones: a measured amplitude's
        # own noise would otherwise raise its weight with it (and bias m̂)
        # (the smaller of fitted and measured: an order the growth source gets wrong must not
        # gain weight from its own misfit)
        fitted = np.minimum(lv - e, lv)
        dbn = cb.DB_PER_NEPER_AMPLITUDE
        w0 = (np.sqrt(2.0) * np.exp(fitted / dbn) / dbn) ** 2
        m, s0, e = cb._wls_multiplier(d, lv, g, w0)
    var_r, var_a = 0.0, 1.0
    # leverage h of each point (per-order intercept + the common m): residuals of high-leverage
    # points understate their errors, e²/(1 − h)² restores them (jackknife-like, "HC3")
    sw = w0.sum(axis=0)
    dd = d[:, None] - (w0 * d[:, None]).sum(axis=0) / sw
    h = w0 / sw + w0 * g**2 * dd**2 / s0
    e2 = e**2 / np.clip(1.0 - h, 1e-3, None) ** 2
    for _ in range(cb._FGLS_ITERATIONS):
        var_r, var_a = cb._variance_components(
            e2[:, keep], q[:, keep], 1.0 / (var_r + var_a * q[:, keep])
        )
    var_m = float((g**2 * (w0**2 * dd**2 * (var_r + var_a * q)).sum(axis=0)).sum()) / s0**2
    fit = cb.WheelFit(m, math.sqrt(var_m), math.sqrt(var_a), math.sqrt(var_r), k, j, dof)
    if not order_error:
        return fit
    # the per-order model error (order_error): with τ_o² > 0 the random-effects m; with
    # τ_o² = 0 the one-multiplier fit as it is
    om = cb.order_model(d, lv, a, g, math.sqrt(var_r), math.sqrt(var_a))
    m_cal, se = (om.multiplier, om.stderr) if om.tau2 > 0 else (m, math.sqrt(var_m))
    return cb.WheelFit(
        multiplier=m_cal,
        stderr=se,
        noise_um=math.sqrt(var_a),
        noise_db=math.sqrt(var_r),
        n_profiles=k,
        n_orders=j,
        dof=dof,
        order_tau=math.sqrt(om.tau2),
        order_slope=tuple(float(x) for x in om.slope),
        order_var=tuple(float(x) for x in om.var),
        common_multiplier=m,
    )


def _old_skill_records(*args, **kw):
    """model_choice.skill_records before the cuts (each shape's values on its own; the
    shape deltas those of ``mc.shape_deltas`` as :func:`_old` patches it)."""
    return ref.records_per_origin(*args, values="at", **kw)


def _old_choose_weights(
    own: mc.SkillRecords | None,
    fleet: mc.SkillRecords | None = None,
    *,
    available: Sequence[str] = mc.SHAPES,
    prior: dict[str, float] | None = None,
):
    """model_choice.choose_weights before the cuts (the horizons' scale per shape)."""
    prior = prior or mc.PRIOR
    own = own if own is not None else mc.SkillRecords.empty()
    fleet = fleet if fleet is not None else mc.SkillRecords.empty()
    logw, mse, ns = {}, {}, {}
    n_own_all = n_fleet_all = 0
    for i, s in enumerate(mc.SHAPES):
        if s not in available:
            continue
        uo = own.error_db[:, i] / mc.scale(own.horizon_km) if own.n else np.zeros(0)
        uf = fleet.error_db[:, i] / mc.scale(fleet.horizon_km) if fleet.n else np.zeros(0)
        uo, uf = uo[np.isfinite(uo)], uf[np.isfinite(uf)]
        n0 = min(mc._FLEET_PSEUDO_RECORDS, uf.size)
        n = uo.size + n0
        n_own_all, n_fleet_all = max(n_own_all, uo.size), max(n_fleet_all, uf.size)
        if n == 0:
            continue
        m2 = (float((uo**2).sum()) + (n0 * float((uf**2).mean()) if n0 else 0.0)) / n
        mse[s], ns[s] = m2, n
    if not mse or set(mse) == {"physics"}:
        return mc.physics_only(n_own_all, n_fleet_all)
    n_eff = min(ns.values())
    for s, m2 in mse.items():
        logw[s] = math.log(prior[s]) - 0.5 * n_eff * math.log(m2 + mc._EPS_DB2)
    top = max(logw.values())
    w = {s: math.exp(v - top) for s, v in logw.items()}
    tot = sum(w.values())
    w = {s: v / tot for s, v in w.items()}
    src = "wheel+fleet" if n_own_all and n_fleet_all else ("wheel" if n_own_all else "fleet")
    full_mse: dict[str, float | None] = {s: mse.get(s) for s in mc.SHAPES if s in available}
    return mc.ShapeWeights(w, full_mse, n_own_all, n_fleet_all, src, dict(prior))


def _old_signal_orders(amplitude_um):
    a = np.asarray(amplitude_um, dtype=float)
    return a.max(axis=0) >= max(mc._MIN_SIGNAL_UM, mc._SIGNAL_RATIO * float(np.median(a)))


def _old(monkeypatch, *, basis: bool = False):
    """The exact cuts undone (and, with *basis*, the OOR basis by cosines again)."""
    monkeypatch.setattr(mc, "shape_deltas", _old_shape_deltas)
    monkeypatch.setattr(fmod, "_GridOffsets", _OldGridOffsets)
    monkeypatch.setattr(fmod, "first_crossings", _old_first_crossings)
    monkeypatch.setattr(cb, "_fit_wheel", _old_fit_wheel)
    monkeypatch.setattr(mc, "signal_orders", _old_signal_orders)
    monkeypatch.setattr(mc, "skill_records", _old_skill_records)
    monkeypatch.setattr(mc, "choose_weights", _old_choose_weights)
    cb._FIT_CACHE.clear()  # the fits of the new formulation are not served to the old
    if basis:
        monkeypatch.setattr(fmod, "oor_basis", _old_oor_basis)


@pytest.fixture(scope="module")
def histories():
    return ref.synthetic_histories()


def _fleet(histories, **kw):
    growth = np.full(40, 0.05)
    return fc.forecast_fleet(
        histories, growth, speed_kmh=300.0, horizon_km=400_000.0, n_points=41, **kw
    )[0]


def _same(a, b, path="", rel=0.0):
    """Equal float for float (NaN equal to NaN), recursively; with *rel*, floats (and
    float arrays) to that relative tolerance."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            _same(a[k], b[k], f"{path}.{k}", rel)
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{path}[{i}]", rel)
    elif isinstance(a, np.ndarray):
        if rel and a.dtype.kind == "f":
            np.testing.assert_allclose(a, b, rtol=rel, atol=0, equal_nan=True, err_msg=path)
        else:
            assert np.array_equal(a, b, equal_nan=True), path
    elif isinstance(a, float) and a != a:
        assert b != b, path
    elif rel and isinstance(a, float):
        assert a == pytest.approx(b, rel=rel, abs=0), path
    else:
        assert a == b, path


def _raw(f):
    """Everything a stored forecast is made of, unrounded."""
    t = f.trajectory
    return {
        "doc": f.to_dict(),
        "thresholds": [dataclasses.asdict(th) for th in f.thresholds],
        "trajectory": {k.name: getattr(t, k.name) for k in dataclasses.fields(t)},
    }


@pytest.mark.parametrize("shapes", [True, False, ["recent", "rm_law"]])
def test_fleet_forecasts_equal_the_formulation_before(histories, monkeypatch, shapes):
    new = _fleet(histories, shapes=shapes)
    with monkeypatch.context() as m:
        _old(m)
        old = _fleet(histories, shapes=shapes)
    assert new.keys() == old.keys() and len(new) == 12
    crossed = 0
    for key in new:
        _same(_raw(new[key]), _raw(old[key]), key)
        crossed += new[key].thresholds[-1].distance_km is not None
    assert crossed >= 3  # the OOR crossing search ran to a crossing on several wheels


def test_held_out_records_equal_the_formulation_before(histories, monkeypatch):
    from wheelpoly_core.prognosis.history import band_amplitudes

    g = np.full(21, 0.05)
    args = [(h.mileage_km, band_amplitudes(h, (10, 30))) for h in histories]
    new = [mc.skill_records(d, a, g) for d, a in args]
    with monkeypatch.context() as m:
        _old(m)
        old = [mc.skill_records(d, a, g) for d, a in args]
    for r, s in zip(new, old, strict=True):
        assert np.array_equal(r.horizon_km, s.horizon_km)
        assert np.array_equal(r.error_db, s.error_db, equal_nan=True)


def test_shape_deltas_equal_the_formulation_before_with_background_orders():
    # orders 3 and 5 stay in the background (below 3 × the median): the physics columns
    rng = np.random.default_rng(7)
    d = np.array([1_000.0, 9_000.0, 21_000.0, 30_000.0, 30_050.0, 44_000.0])
    a = np.abs(rng.normal(2.0, 0.3, (6, 6))) * np.linspace(1, 30, 6)[:, None]
    a[:, [2, 4]] = 0.05
    rate = np.array([0.1, -0.2, 0.3, 0.0, 1e3, 0.05])
    u = np.array([0.0, 10.0, 5e3, 1e5, 3e6])
    new, old = mc.shape_deltas(d, a, rate), _old_shape_deltas(d, a, rate)
    assert new.keys() == old.keys() and set(new) == set(mc.SHAPES)
    assert not mc.signal_orders(a)[[2, 4]].any()
    for s in new:
        assert np.array_equal(new[s](u), old[s](u)), s
    names = list(mc.SHAPES)
    for got, want in zip(new.at(u, names), old.at(u, names), strict=True):
        assert np.array_equal(got, want)
    fits, old_fits = shp.fit_order_shapes(d, mc._levels(a)), _old_fit_order_shapes(d, mc._levels(a))
    assert fits.keys() == old_fits.keys()
    for s in fits:
        assert np.array_equal(fits[s](u), old_fits[s](u), equal_nan=True), s
    at = fits.at(u, list(fits))
    for s, v in zip(fits, at, strict=True):
        assert np.array_equal(v, old_fits[s](u), equal_nan=True), s


def test_clip_is_np_clip_nan_and_infinities_included():
    v = np.array([-np.inf, -1e9, -400.0, -3.5, 0.0, -0.0, 399.9, 400.0, 1e300, np.inf, np.nan])
    want = np.clip(v, -400.0, 400.0)
    got = shp._clip_delta(v.copy())
    assert np.array_equal(got, want, equal_nan=True)
    assert np.array_equal(np.signbit(got), np.signbit(want))


def test_oor_basis_equals_the_cosines_to_rounding():
    """c_n(θ) by the recurrence of e^{inθ} against (2/N)|X_n| cos(nθ + arg X_n): equal to
    ≈ 1e-14 of the largest |c_n| (the cosines' own argument nθ is rounded to ≈ n·2π·ε); p₀
    the same array. Cases: one track of a device profile, 3 tracks and 60 orders, a long
    profile kept at every 3rd angle (stride) with 100 orders (six re-seeds)."""
    for t, n, j in ((1, 2792, 40), (3, 2700, 60), (2, 9001, 100)):
        x0 = np.fft.rfft(np.random.default_rng(t).normal(size=(t, n)) * 10.0)
        start = tr.StartProfile(np.arange(1, j + 1), np.ones(j), np.ones(j), x0, n, 0.45)
        new, old = tr.oor_basis(start), _old_oor_basis(start)
        assert np.array_equal(new.p0, old.p0)
        assert (new.n_tracks, new.n_kept) == (old.n_tracks, old.n_kept)
        assert new.basis.shape == old.basis.shape
        assert np.abs(new.basis - old.basis).max() <= 2e-13 * np.abs(old.basis).max()


def _fleets_agree(new, old, *, crossings_km=None) -> int:
    """Every forecast of *new* equals *old*'s within 1e-12 relative with every level equal
    (and, with *crossings_km*, every threshold crossed in both or neither, within it);
    returns how many wheels cross their last threshold."""
    crossed = 0
    for key in new:
        _same(_raw(new[key]), _raw(old[key]), key, rel=1e-12)
        t_new, t_old = new[key].trajectory, old[key].trajectory
        assert np.array_equal(t_new.level_db, t_old.level_db)
        if crossings_km is not None:
            for a, b in zip(new[key].thresholds, old[key].thresholds, strict=True):
                assert (a.distance_km is None) == (b.distance_km is None)
                if a.distance_km is not None:
                    assert abs(a.distance_km - b.distance_km) <= crossings_km
        crossed += new[key].thresholds[-1].distance_km is not None
    return crossed


def test_fleet_forecasts_with_the_cosine_basis_agree_to_1e_12(histories, monkeypatch):
    """The whole forecast with the OOR basis by cosines (as before): every number within
    1e-12 relative (the EN 15313 crossings, the OOR trajectory), every level equal."""
    new = _fleet(histories, shapes=True)
    with monkeypatch.context() as m:
        _old(m, basis=True)
        old = _fleet(histories, shapes=True)
    assert _fleets_agree(new, old) >= 3


@pytest.mark.parametrize("tracks", [1, 3])
def test_start_without_third_octave_bands_is_the_same_start(tracks):
    """The worker analyses the latest profile without its third-octave bands (the forecast
    never reads them): the start — orders, levels, the tracks' spectra, angles, radius — is
    the one of the full analysis, array for array."""
    from wheelpoly_core.analysis import analyze_profile
    from wheelpoly_core.profiles import make_profile

    w = syn.synthetic_wheels(1, seed=11, families=("rm_law",))[0]
    x, r = syn.profile_samples(w, len(w.mileage_km) - 1)
    rng = np.random.default_rng(3)
    rr = np.stack([r + rng.normal(0, 0.3, r.size) for _ in range(tracks)]) if tracks > 1 else r
    kw = {"track_mm": np.arange(tracks) * 10.0} if tracks > 1 else {}
    p = make_profile(x, rr, **kw)
    full = tr.start_profile(analyze_profile(p, radius_m=w.radius_m))
    lean = tr.start_profile(analyze_profile(p, radius_m=w.radius_m, third_octave=False))
    leaner = tr.start_profile(
        analyze_profile(p, radius_m=w.radius_m, third_octave=False, flats=False)
    )
    for f in dataclasses.fields(full):
        assert np.array_equal(getattr(full, f.name), getattr(lean, f.name)), f.name
        assert np.array_equal(getattr(full, f.name), getattr(leaner, f.name)), f.name


def test_start_without_the_flat_search_on_a_wheel_with_a_flat():
    """``flats=False`` (the worker's start): on the sample device export with a tread flat,
    the full analysis finds it, the lean one searches nothing — and the start is the same,
    array for array (the forecast never reads the flats)."""
    from pathlib import Path

    from wheelpoly_core.analysis import analyze_profile
    from wheelpoly_core.formats import read_profile

    path = Path(__file__).parents[3] / "sample_data" / "examples" / "profile_flat.dat"
    r = read_profile(path.read_bytes())
    prof = getattr(r, "profile", r)
    full = analyze_profile(prof, radius_m=0.43)
    lean = analyze_profile(prof, radius_m=0.43, third_octave=False, flats=False)
    assert len(full.flats) >= 1 and lean.flats == []
    a, b = tr.start_profile(full), tr.start_profile(lean)
    for f in dataclasses.fields(a):
        assert np.array_equal(getattr(a, f.name), getattr(b, f.name)), f.name


@pytest.mark.parametrize("conformal", [True, False])
def test_offsets_of_all_scenarios_equal_each_scenarios_offsets(histories, conformal):
    """LevelModel / MixtureLevelModel.offsets_all (the crossing searches' probes, every
    scenario at once) against offsets(d, which) one scenario at a time: bit for bit, with
    the conformal band and with the model's own (the shapes' spread), and each a fresh array
    (a caller writing into one changes no other)."""
    h = histories[0]
    from wheelpoly_core.prognosis.history import band_amplitudes

    band = (10, 30)
    b = np.arange(band[0] - 1, band[1])
    g = np.full(21, 0.05)
    plan = mc.plan_shapes(h.mileage_km, band_amplitudes(h, band), g, 1.3)
    rng = np.random.default_rng(5)
    base = tr.LevelModel(rng.normal(10, 3, 40), rng.normal(0.5, 0.2, 40),
                         np.abs(rng.normal(0.1, 0.05, 40)), np.abs(rng.normal(0.1, 0.05, 40)),
                         np.abs(rng.normal(1.0, 0.3, 40)))  # fmt: skip
    lm, _ = fmod._mixture(base, b, plan, 0.1)
    if not conformal:
        lm = dataclasses.replace(lm, conformal=None, _memo={})
    assert (lm.conformal is not None) == conformal
    d = np.array([0.0, 1.5, 2_499.9995, 2_500.0005, 71_000.0, 399_999.0])
    for model in (base, lm):
        for whiches in (tr.SCENARIOS, ("high",), ("low", "mid")):
            got = model.offsets_all(d, whiches)
            assert list(got) == [w for w in ("high", "low", "mid") if w in whiches]
            for w in whiches:
                assert np.array_equal(got[w], model.offsets(d, w)), w
            ids = {id(v) for v in got.values()}
            assert len(ids) == len(got)


def test_median_of_is_np_median():
    from wheelpoly_core.statistics import median_of

    rng = np.random.default_rng(3)
    cases = [rng.normal(size=n) for n in (1, 2, 3, 4, 7, 8, 21, 147)]
    cases += [rng.normal(size=(6, 21)), np.array([3, 1, 2]), np.array([-0.0, 0.0]),
              np.array([1.0, np.nan, 2.0]), np.array([np.inf, 1.0, -np.inf, 2.0]),
              np.full(10, 2.5), np.abs(rng.normal(size=(4, 21))) * 1e-6]  # fmt: skip
    for a in cases:
        want, got = float(np.median(a)), median_of(a)
        assert (got == want) or (math.isnan(got) and math.isnan(want)), a


def test_wheel_fits_equal_the_formulation_before(histories):
    """calibration._fit_wheel (the FGLS design built once, the median by one partition)
    against the reference above, field for field, on every prefix of every synthetic
    history (the fits a wheel's held-out records make), with the per-order model error too."""
    from wheelpoly_core.prognosis.history import band_amplitudes

    g = np.linspace(0.02, 0.3, 21)
    n = 0
    for h in histories:
        d, a = np.asarray(h.mileage_km, dtype=float), band_amplitudes(h, (10, 30))
        for t in range(cb.MIN_PROFILES, d.size + 1):
            for oe in (False, True):
                args = (d[:t], np.asarray(a[:t], dtype=float), g, cb.MIN_PROFILES, 1.0, 3.0, oe)
                try:
                    want = _old_fit_wheel(*args)
                except Exception as exc:
                    with pytest.raises(type(exc)):
                        cb._fit_wheel(*args)
                    continue
                assert cb._fit_wheel(*args) == want
                n += 1
    assert n >= 40


@pytest.mark.parametrize("j", [1, 2, 21])
def test_shape_lines_side_by_side_equal_the_lines_one_by_one(j):
    """fit_order_shapes' lines of the levels, ln L and the amplitudes in one _line of their
    columns side by side (two or more orders) or one by one (one order): every shape equal,
    bit for bit, to the formulation before, with 3, 4 and 7 profiles (repeat visits too)."""
    rng = np.random.default_rng(j)
    u = np.array([0.0, 10.0, 5e3, 1e5, 3e6])
    for d in ([1e3, 9e3, 21e3], [1e3, 9e3, 21e3, 30e3],
              [1e3, 9e3, 21e3, 30e3, 30.05e3, 44e3, 52e3]):  # fmt: skip
        d = np.array(d)
        y = rng.normal(8.0, 6.0, (d.size, j)) + np.linspace(0, 5, d.size)[:, None]
        new, old = shp.fit_order_shapes(d, y), _old_fit_order_shapes(d, y)
        assert new.keys() == old.keys() and len(new) == 5
        for s in new:
            assert np.array_equal(new[s](u), old[s](u), equal_nan=True), (s, d.size)


# --- the OOR's extremes by the compiled kernel (cut a third time, 2026-12-21) -------------


def _old_unthreaded_matmul(a, b, chunk=262_144):
    """trajectory._unthreaded_matmul before the kernel: a @ b in column blocks of at most
    *chunk* multiply-adds (each one single-threaded BLAS call)."""
    p, j = a.shape
    m = b.shape[1]
    if p * j * m <= chunk:
        return a @ b
    cols = max(16, chunk // max(1, p * j))
    out = np.empty((p, m), dtype=np.result_type(a, b))
    for c in range(0, m, cols):
        np.matmul(a, b[:, c : c + cols], out=out[:, c : c + cols])
    return out


def _old_oor_of_offsets(ob, level0, offsets):
    """trajectory.oor_of_offsets before the kernel: every predicted sample by the matrix
    product (blocks of ≤ 2¹⁷ samples), then max − min over the angles, max over the tracks."""
    basis_jm, p0_flat, n_tracks, n = ob.basis, ob.p0, ob.n_tracks, ob.n_kept
    block = max(1, (1 << 17) // max(1, basis_jm.shape[1]))
    off = np.minimum(offsets, tr.MAX_LEVEL_DB - level0)
    fac = 10.0 ** (off / 20.0) - 1.0
    out = np.empty(fac.shape[0])
    for i in range(0, fac.shape[0], block):
        fb = fac[i : i + block]
        p = _old_unthreaded_matmul(fb, basis_jm)
        p += p0_flat
        p = p.reshape(fb.shape[0], n_tracks, n)
        out[i : i + block] = (p.max(axis=-1) - p.min(axis=-1)).max(axis=-1) / 1e3
    return out


def _every_angle_in_order(ob, level0, offsets):
    """The kernel's formulation in numpy: every angle, the sum over the orders in order
    (one rounding per product and per addition), then max − min and max over the tracks."""
    off = np.minimum(offsets, tr.MAX_LEVEL_DB - level0)
    fac = 10.0 ** (off / 20.0) - 1.0
    basis = ob.basis
    acc = np.zeros((fac.shape[0], basis.shape[1]))
    for k in range(basis.shape[0]):
        acc += fac[:, k : k + 1] * basis[k]
    p = (acc + ob.p0).reshape(fac.shape[0], ob.n_tracks, ob.n_kept)
    out = (p.max(axis=-1) - p.min(axis=-1)).max(axis=-1) / 1e3
    out[~np.isfinite(fac).all(axis=1)] = np.nan
    return out


def _oor_cases():
    """Starts and level offsets: one dominant order (its n lobes of equal height: the hard
    case for skipping angles), a mixture, white spectra, 3 tracks, a long profile kept at
    every 3rd angle; rows with no change (d = 0), large growth, levels at the 200 dB cap,
    −∞ offsets (an order removed) and a NaN row."""
    rng = np.random.default_rng(2026)
    for t, n, j, kind in ((1, 2792, 40, "polygon"), (1, 2700, 40, "mixture"),
                          (3, 2858, 40, "white"), (2, 9001, 60, "mixture"),
                          (1, 2611, 40, "white")):  # fmt: skip
        x = (rng.normal(size=(t, n // 2 + 1)) + 1j * rng.normal(size=(t, n // 2 + 1))) * 5.0
        if kind == "polygon":
            x[:, 20] *= 400.0
        elif kind == "mixture":
            x[:, 3:25] *= rng.uniform(1, 60, 22)
        x[:, 0] = x[:, 0].real
        start = tr.StartProfile(np.arange(1, j + 1), np.ones(j), np.zeros(j), x, n, 0.45)
        level0 = rng.normal(60.0, 10.0, j)
        offsets = np.concatenate([
            np.zeros((1, j)),
            rng.normal(0.0, 3.0, (6, j)),
            np.linspace(0, 40, 8)[:, None] * rng.uniform(0, 1, j),
            np.full((1, j), 500.0),  # capped at 200 dB
        ])  # fmt: skip
        offsets[3, 5] = -np.inf
        yield start, level0, offsets


def test_oor_kernel_is_the_profile_at_every_angle_and_the_product_to_rounding():
    """The kernel skips the angles that cannot hold an extreme (bounded by the Taylor series
    of the trigonometric sum): its peak-to-peak is the one of the profile evaluated at every
    angle, bit for bit (numpy, the same sums in the same order), whatever rows are asked
    together, on a basis made lazily or given whole; and the matrix product's before to
    1e-13 relative (its sums are blocked differently: ≤ 1e-15 measured)."""
    for start, level0, offsets in _oor_cases():
        ob = tr.oor_basis(start)
        got = tr.oor_of_offsets(ob, level0, offsets)
        rows = np.concatenate([tr.oor_of_offsets(ob, level0, o[None]) for o in offsets])
        whole = tr.OorBasis(ob.p0, ob.basis, ob.n_tracks, ob.n_kept)
        ref = _every_angle_in_order(whole, level0, offsets)
        assert np.array_equal(got, ref) and np.array_equal(rows, ref)
        assert np.array_equal(tr.oor_of_offsets(whole, level0, offsets), ref)
        old = _old_oor_of_offsets(whole, level0, offsets)
        np.testing.assert_allclose(got, old, rtol=1e-13, atol=0)
        bad = offsets.copy()
        bad[0, 0] = np.nan
        assert np.isnan(tr.oor_of_offsets(ob, level0, bad)[0])
        assert np.isnan(_old_oor_of_offsets(whole, level0, bad)[0])


def _numpy_basis(start):
    """trajectory.oor_basis before the kernel: the recurrence in numpy (np.exp seeds every
    16 orders, complex products), every angle at once."""
    n_max, x0, n = int(start.order[-1]), start.track_spectra, start.n_angles
    stride = -(-n // tr._MAX_OOR_ANGLES)
    p0 = np.fft.irfft(x0, n=n, axis=-1)[:, ::stride]
    theta = 2.0 * np.pi * np.arange(0, n, stride) / n
    xs = (2.0 / n) * x0[:, 1 : n_max + 1].T
    basis = np.empty((n_max, x0.shape[0], theta.size))
    e1 = np.exp(1j * theta)
    e = e1
    for k in range(n_max):
        e = (e1 if k == 0 else np.exp(1j * ((k + 1) * theta))) if k % 16 == 0 else e * e1
        basis[k] = np.multiply.outer(xs[k].real, e.real) - np.multiply.outer(xs[k].imag, e.imag)
    return tr.OorBasis(p0.reshape(-1), basis.reshape(n_max, -1), x0.shape[0], theta.size)


def test_oor_basis_made_lazily_is_the_recurrence_at_every_angle():
    """The kernel makes the basis only where it evaluates (the centres, then the segments it
    cannot skip); filled whole, it is the recurrence's basis: equal to numpy's (np.exp seeds,
    complex products) to 1e-15 of the largest |c_n| and to the cosines to 2e-13."""
    for start, level0, offsets in _oor_cases():
        ob = tr.oor_basis(start)
        tr.oor_of_offsets(ob, level0, offsets)
        done = ob.kernel_args()[2]
        assert 0 < done.sum() < done.size  # partly made
        want = _numpy_basis(start).basis
        scale = np.abs(want).max()
        assert np.abs(ob.basis - want).max() <= 1e-15 * scale
        assert np.abs(ob.basis - _old_oor_basis(start).basis).max() <= 2e-13 * scale


def test_fleet_forecasts_with_the_product_before_agree_to_rounding(histories, monkeypatch):
    """The whole forecast with the OOR by the matrix product and numpy's basis (as before the
    kernel): every number within 1e-12 relative (the EN 15313 crossings, the OOR trajectory
    and what is taken from them), the crossings within 1 m, every level equal."""
    new = _fleet(histories, shapes=True)

    with monkeypatch.context() as m:
        m.setattr(tr, "oor_of_offsets", _old_oor_of_offsets)
        m.setattr(fmod, "oor_of_offsets", _old_oor_of_offsets)
        m.setattr(fmod, "oor_basis", _numpy_basis)
        old = _fleet(histories, shapes=True)
    assert _fleets_agree(new, old, crossings_km=1e-3) >= 3  # crossings within 1 m


@pytest.mark.parametrize("tracks", [1, 3])
def test_start_profiles_are_the_inverse_dft_of_its_spectra_to_rounding(tracks):
    """p₀ of the OOR basis is the start's own profiles (no inverse DFT of N ≈ 2 800):
    irfft(track_spectra) to 1e-14 of max |p₀| (the rfft–irfft round trip's rounding), and
    the start's other arrays are those made before (rfft of each track's profile)."""
    from wheelpoly_core.analysis import analyze_profile
    from wheelpoly_core.profiles import make_profile

    w = syn.synthetic_wheels(1, seed=12, families=("rm_law",))[0]
    x, r = syn.profile_samples(w, len(w.mileage_km) - 1)
    rng = np.random.default_rng(4)
    rr = np.stack([r + rng.normal(0, 0.3, r.size) for _ in range(tracks)]) if tracks > 1 else r
    kw = {"track_mm": np.arange(tracks) * 10.0} if tracks > 1 else {}
    a = analyze_profile(make_profile(x, rr, **kw), radius_m=w.radius_m, flats=False)
    start = tr.start_profile(a)
    want = np.stack([np.fft.rfft(t.profile_um) for t in a.tracks])
    assert np.array_equal(start.track_spectra, want)
    ob = tr.oor_basis(start)
    inv = np.fft.irfft(start.track_spectra, n=start.n_angles, axis=-1).reshape(-1)
    scale = np.abs(inv).max()
    assert 0 < np.abs(ob.p0 - inv).max() <= 1e-14 * scale or np.array_equal(ob.p0, inv)
    bare = dataclasses.replace(start, track_profiles_um=None)
    assert np.array_equal(tr.oor_basis(bare).p0, inv)

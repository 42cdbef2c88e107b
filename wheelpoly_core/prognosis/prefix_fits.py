"""The held-out origins' refits of one history together (``model_choice.skill_records``).

:func:`fit_prefixes` gives ``calibration.fit_wheel(d[:t], a[:t], g)`` for every prefix
length t of one history, through ``fit_wheel``'s cache, computing the fits not kept in one
pass: the levels and weights of the whole history once, and every elementwise operation and
sum of ``calibration._fit_wheel`` before and after its FGLS for all prefixes in one
(T, K, J) array, the rows beyond a prefix weighted 0. A prefix's sums over the profiles then
add ±0.0 after its own rows, in the same order, so the fits are the same numbers bit for bit
(tests/core/prognosis/test_records_cost.py); the FGLS (NNLS) and the medians stay prefix by
prefix. Moved out of ``calibration`` (which stays under the package's module size).
"""

from __future__ import annotations

import math

import numpy as np

from wheelpoly_core.prognosis import calibration as cb
from wheelpoly_core.statistics import median_of

#: 20/ln 10: dB per unit of ln(amplitude) (calibration.DB_PER_NEPER_AMPLITUDE)
DB = cb.DB_PER_NEPER_AMPLITUDE

__all__ = ["fit_prefixes"]


def fit_prefixes(mileage_km, amplitude_um, growth_db_per_1000km, lengths) -> list:
    """The fits ``calibration.fit_wheel(d[:t], a[:t], g)`` of the prefixes of lengths t in *lengths*
    (increasing) of one history (mileage [km] (K,), amplitudes [µm] (K, J), growth
    [dB per 1 000 km] (J,)), None where that fit raises (a WheelpolyError or ValueError):
    the held-out origins' refits of ``model_choice.skill_records``, through the same cache.
    The fits not kept are computed together: the levels and weights of the whole history
    once, and every elementwise operation and sum of :func:`_fit_wheel` before and after
    the FGLS for all prefixes in one (T, K, J) array, the rows beyond a prefix weighted 0
    (its sums over the profiles add ±0.0 after its own rows, in the same order: the same
    numbers); the FGLS (NNLS) and the medians prefix by prefix. A history of one order, or
    not valid as a whole, is fitted prefix by prefix."""
    from wheelpoly_core.errors import WheelpolyError

    d = np.asarray(mileage_km, dtype=float)
    a = np.asarray(amplitude_um, dtype=float)
    g = np.asarray(growth_db_per_1000km, dtype=float)
    params = (cb.MIN_PROFILES, 1.0, 3.0, False)
    out: list = [None] * len(lengths)
    keys, todo = {}, []
    for i, t in enumerate(lengths):
        keys[i] = key = cb._fit_key(d[:t], a[:t], g, params)
        with cb._fit_lock:
            hit = cb._FIT_CACHE.get(key)
            if hit is not None:
                cb._FIT_CACHE.move_to_end(key)
        if hit is None:
            todo.append(i)
        out[i] = hit
    if not todo:
        return out
    whole = (
        a.ndim == 2
        and a.shape[0] == d.shape[0]
        and g.ndim == 1
        and a.shape[1] == g.shape[0] >= 2
        and bool(np.all(np.isfinite(d)) and np.all(np.diff(d) > 0))
        and bool(np.all(np.isfinite(a)) and np.all(a >= 0) and np.all(np.isfinite(g)))
    )
    if not whole:
        for i in todo:
            try:
                out[i] = cb.fit_wheel(d[: lengths[i]], a[: lengths[i]], g)
            except (WheelpolyError, ValueError):
                out[i] = None
        return out
    fits = _fit_prefixes(d, a, g, [lengths[i] for i in todo])
    with cb._fit_lock:
        for i, fit in zip(todo, fits, strict=True):
            out[i] = fit
            if fit is not None:
                cb._FIT_CACHE[keys[i]] = fit
                if len(cb._FIT_CACHE) > cb._FIT_CACHE_SIZE:
                    cb._FIT_CACHE.popitem(last=False)
    return out


def _fit_prefixes(mileage_km, a, g, ts) -> list:
    """:func:`_fit_wheel` (defaults, no per-order error) of the prefixes of lengths *ts* of
    one valid history of J ≥ 2 orders, None where it would raise (:func:`fit_prefixes`)."""
    d = mileage_km / 1e3
    k, j = a.shape
    n = len(ts)
    tt = np.asarray(ts)
    real = (np.arange(k)[None, :] < tt[:, None])[:, :, None]  # (T, K, 1): a prefix's rows
    a = np.maximum(a, 1e-6)
    lv = DB * np.log(a / math.sqrt(2.0))
    q = (DB / a) ** 2
    ok = np.array([t >= cb.MIN_PROFILES and t * j - j - 1 >= 1 for t in ts])
    keeps = []
    for t in ts:
        at = a[:t]
        peak = at.max(axis=0)
        keep = peak >= max(1.0, 3.0 * median_of(at))
        keep &= g != 0.0
        if not keep.any():
            keep = np.zeros(j, dtype=bool)
            keep[int(np.argmax(np.where(g != 0.0, peak, -1.0)))] = True
        keeps.append(keep)
    w0 = np.where(real, 1.0 / q, 0.0)
    m, s0, e, good = _wls_prefixes(d, lv, g, w0)
    ok &= good
    for _ in range(2):
        fitted = np.minimum(lv - e, lv)
        w0 = (np.sqrt(2.0) * np.exp(fitted / DB) / DB) ** 2
        w0 = np.where(real, w0, 0.0)
        m, s0, e, good = _wls_prefixes(d, lv, g, w0)
        ok &= good
    s0 = np.where(ok, s0, 1.0)
    sw = w0.sum(axis=1)[:, None, :]
    dd = d[:, None] - (w0 * d[:, None]).sum(axis=1)[:, None, :] / sw
    h = w0 / sw + w0 * g**2 * dd**2 / s0[:, None, None]
    e2 = e**2 / np.clip(1.0 - h, 1e-3, None) ** 2
    var_r = np.zeros(n)
    var_a = np.ones(n)
    for i, (t, keep) in enumerate(zip(ts, keeps, strict=True)):
        if not ok[i]:
            continue
        e2k, qk = e2[i, :t][:, keep], q[:t][:, keep]
        design = np.column_stack([np.ones(e2k.size), qk.ravel()])
        e2f = e2k.ravel()
        vr, va = 0.0, 1.0
        for _ in range(cb._FGLS_ITERATIONS):
            wf = (1.0 / (vr + va * qk)).ravel()
            vr, va = cb._nnls_components(design * wf[:, None], e2f * wf)
        var_r[i], var_a[i] = vr, va
    vr3, va3 = var_r[:, None, None], var_a[:, None, None]
    num = (g**2 * (w0**2 * dd**2 * (vr3 + va3 * q)).sum(axis=1)).sum(axis=1)
    out = []
    for i, t in enumerate(ts):
        if not ok[i]:
            out.append(None)
            continue
        s0i = float(s0[i])
        var_m = float(num[i]) / s0i**2  # (Python floats, as _fit_wheel's)
        out.append(cb.WheelFit(float(m[i]), math.sqrt(var_m), math.sqrt(float(var_a[i])),
                            math.sqrt(float(var_r[i])), t, j, t * j - j - 1))  # fmt: skip
    return out


def _wls_prefixes(d, lv, g, w):
    """:func:`_wls_multiplier` of every prefix at once: *w* (T, K, J), 0 beyond each prefix;
    (m̂ (T,), S (T,), the residuals (T, K, J), S > 0 (T,))."""
    sw = w.sum(axis=1)
    dbar = (w * d[:, None]).sum(axis=1) / sw
    lbar = ((w * lv).sum(axis=1) / sw)[:, None, :]
    dd = d[:, None] - dbar[:, None, :]
    s = (g**2 * (w * dd**2).sum(axis=1)).sum(axis=1)
    good = s > 0
    m = (g * (w * dd * (lv - lbar)).sum(axis=1)).sum(axis=1) / np.where(good, s, 1.0)
    return m, s, lv - lbar - m[:, None, None] * g * dd, good

"""Reference formulations the cost tests compare the cut code with (not collected: no test
here). ``records_per_origin`` is ``model_choice.skill_records`` as it was before its cuts: one
wheel fit, one set of shape deltas and one error row per held-out origin; the stages kept by
the cost tests differ only in how an origin's deltas and shape values are made."""

from __future__ import annotations

import numpy as np

from wheelpoly_core.prognosis import calibration as cb
from wheelpoly_core.prognosis import model_choice as mc
from wheelpoly_core.prognosis import synthetic as syn


def synthetic_histories():
    """Two wheels of every family of the seeded synthetic fleet, their profiles analysed as
    uploads are."""
    return [syn.history_of(w) for w in syn.synthetic_wheels(2, seed=2031)]


def band_cases(histories):
    """(distance_km, band amplitudes (10–30) [µm]) of each history."""
    from wheelpoly_core.prognosis.history import band_amplitudes

    return [(np.asarray(h.mileage_km, float), band_amplitudes(h, (10, 30))) for h in histories]


def records_per_origin(
    mileage_km, amplitude_um, growth_db_per_1000km, *, prior=None,
    max_origins: int = mc.MAX_ORIGINS, order_error: bool = False, deltas_of=None,
    values: str = "stacked",
):  # fmt: skip
    """The held-out records origin by origin. *deltas_of*: the shape deltas' function
    (default ``mc.shape_deltas`` as it is at the call, so a test that patches it back to an
    older formulation is followed); *values*: ``"stacked"`` (one ``ShapeDeltas.stacked``
    per origin) or ``"at"`` (``ShapeDeltas.at``, a list of each shape's values)."""
    from wheelpoly_core.errors import WheelpolyError

    d = np.asarray(mileage_km, dtype=float)
    a = np.asarray(amplitude_um, dtype=float)
    g = np.asarray(growth_db_per_1000km, dtype=float)
    k = d.size
    if k < 3:
        return mc.SkillRecords.empty()
    lv = mc._levels(a)
    bmax = lv.max(axis=1)
    hs, es = [], []
    for t in range(max(2, k - int(max_origins)), k):
        own = None
        if t >= cb.MIN_PROFILES:
            try:
                own = cb.fit_wheel(d[:t], a[:t], g, order_error=order_error)
            except (WheelpolyError, ValueError, FloatingPointError):
                own = None
        rates = cb.calibrate(own, prior).order_rates(g)[0]
        deltas = (deltas_of or mc.shape_deltas)(d[:t], a[:t], rates)
        u = d[t:] - d[t - 1]
        row = np.full((u.size, len(mc.SHAPES)), np.nan)
        cols = [i for i, s in enumerate(mc.SHAPES) if s in deltas and t >= mc.min_points(s)]
        if cols:  # every shape's predicted band maximum (row by row the same as one by one)
            names = [mc.SHAPES[i] for i in cols]
            v = deltas.stacked(u, names) if values == "stacked" else np.stack(deltas.at(u, names))
            row[:, cols] = (bmax[t:] - (lv[t - 1] + v).max(axis=2)).T  # (S, P, J) → (P, S)
        hs.append(u)
        es.append(row)
    # at the precision they are stored with (0.1 km, 10⁻⁴ dB): records computed now and
    # records read back from a stored forecast give the same weights and band
    h = np.round(np.concatenate(hs)[-mc.MAX_RECORDS :], 1)
    e = np.round(np.vstack(es)[-mc.MAX_RECORDS :], 4)
    return mc.SkillRecords(h, e)

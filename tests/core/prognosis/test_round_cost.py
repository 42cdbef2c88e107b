"""The forecast's repeated work cut (issue 17, "uploads at speed", helper fc18) changes no
number: the grid's offsets of the three scenarios made in one ``offsets_all`` (the base's
central curve, the mixture and the conformal half-width once, not once per scenario) and
its OOR of the three scenarios in one ``oor_of_offsets`` call; the mixture's constants
(weights, the band's ends and noise², the band as a slice) and the level model's noise²
made once per model; the factors 10^(ΔL/20) − 1 in place. Every forecast of the seeded
synthetic fleet (all shapes, physics only, a subset, an axle-box correlation, the model's
band and a band of non-contiguous orders) equals, float for float, the one with the
formulation before, kept here verbatim and patched back in."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tests.core.prognosis import references as ref
from tests.core.prognosis.test_forecast_cost import _raw
from wheelpoly_core import prognosis as fc
from wheelpoly_core.prognosis import forecast as fmod
from wheelpoly_core.prognosis import model_choice as mc
from wheelpoly_core.prognosis import trajectory as tr
from wheelpoly_core.prognosis.limits import AxleboxModel, Limits


def _before_level_offsets_all(self, d_km, whiches=tr.SCENARIOS):
    """LevelModel.offsets_all before (noise² at every call)."""
    d = np.asarray(d_km, dtype=float)[:, None] / 1e3
    mid = self.rate * d
    out = {}
    if "high" in whiches:
        out["high"] = mid + np.sqrt((self.up * d) ** 2 + self.noise**2)
    if "low" in whiches:
        out["low"] = mid - np.sqrt((self.down * d) ** 2 + self.noise**2)
    if "mid" in whiches:
        out["mid"] = mid
    return out


def _before_mix(self, d):
    """MixtureLevelModel._mix before (the weights' array at every call)."""
    key = d.tobytes()
    hit = self._memo.get(key)
    if hit is None:
        vals = None if self.batch is None else self.batch(d)
        spread2 = None
        if isinstance(vals, np.ndarray):
            w = np.array([w for w, _ in self.components])[:, None, None]
            mix = np.add.reduce(w * vals, axis=0, initial=0.0)
            if self.conformal is None:
                spread2 = np.add.reduce(w * (vals - mix) ** 2, axis=0, initial=0.0)
        else:
            if vals is None:
                parts = [(w, f(d)) for w, f in self.components]
            else:
                parts = list(zip((w for w, _ in self.components), vals, strict=True))
            mix = sum(w * v for w, v in parts)
            if self.conformal is None:
                spread2 = sum(w * (v - mix) ** 2 for w, v in parts)
        if len(self._memo) >= 8:
            self._memo.pop(next(iter(self._memo)))
        hit = self._memo[key] = (mix, spread2)
    return hit


def _before_mixture_offsets_all(self, d_km, whiches=tr.SCENARIOS):
    """MixtureLevelModel.offsets_all before (the band by its index array, the ends and the
    noise² indexed at every call)."""
    d = np.asarray(d_km, dtype=float)
    outs = self.base.offsets_all(d, whiches)
    mix, spread2 = self._mix(d)
    b = self.band_idx
    conf_hw = None
    for which, out in outs.items():
        if which == "mid":
            out[:, b] = mix
            continue
        if self.conformal is not None:
            if conf_hw is None:
                conf_hw = self.conformal.half_width(d)[:, None]
            hw = conf_hw
        else:
            ends = self.base.up if which == "high" else self.base.down
            mult = np.multiply.outer(d / 1e3, ends[b]) ** 2 * self.physics_weight
            hw = np.sqrt(mult + spread2 + self.base.noise[b] ** 2)
        out[:, b] = mix + hw if which == "high" else mix - hw
    return outs


def _before_oor_of_offsets(ob, level0, offsets):
    """trajectory.oor_of_offsets before (the factors in fresh arrays)."""
    from wheelpoly_core.prognosis._oor_kernel import peak_to_peak

    off = np.minimum(offsets, tr.MAX_LEVEL_DB - level0)
    fac = np.ascontiguousarray(10.0 ** (off / 20.0) - 1.0, dtype=float)
    if fac.shape[0] == 0:
        return np.empty(0)
    args = ob.kernel_args()
    qd = tr._unthreaded_matmul(fac, args[0])
    return peak_to_peak(fac, qd, *args[1:]) / 1e3


class _BeforeGridOffsets(fmod._GridOffsets):
    """The grid's offsets kept scenario by scenario (each its own offsets call) and its OOR
    one scenario at a time, as before."""

    def offsets(self, d_km, which):
        if d_km is not self.grid:
            return self.lm.offsets(d_km, which)
        hit = self._kept.get(which)
        if hit is None:
            hit = self._kept[which] = self.lm.offsets(self.grid, which)
            hit.flags.writeable = False
        return hit

    def grid_oor(self, ob, which):
        if which not in self._oor:
            self._oor[which] = fmod.oor_of_offsets(ob, self.level0, self.offsets(self.grid, which))
        return self._oor[which]


def _before(m):
    m.setattr(tr.LevelModel, "offsets_all", _before_level_offsets_all)
    m.setattr(tr.MixtureLevelModel, "_mix", _before_mix)
    m.setattr(tr.MixtureLevelModel, "offsets_all", _before_mixture_offsets_all)
    m.setattr(tr, "oor_of_offsets", _before_oor_of_offsets)
    m.setattr(fmod, "oor_of_offsets", _before_oor_of_offsets)
    m.setattr(fmod, "_GridOffsets", _BeforeGridOffsets)


@pytest.fixture(scope="module")
def histories():
    return ref.synthetic_histories()


def _same(a, b, path=""):
    """Equal float for float, the sign of zeros and NaN included, recursively."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            _same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{path}[{i}]")
    elif isinstance(a, np.ndarray):
        assert a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes(), path
    elif isinstance(a, float):
        assert (a != a and b != b) or (a == b and np.signbit(a) == np.signbit(b)), path
    else:
        assert a == b, path


_CASES = [
    {"shapes": True},
    {"shapes": False},
    {"shapes": ["recent", "rm_law"], "n_points": 101},
    {"shapes": True, "axlebox": AxleboxModel(0.9, -5.0, 10, 0.8), "risk": 0.2},
    {"shapes": True, "limits": Limits(band=(5, 35), order_level_alarm_db=26.0)},
]


@pytest.mark.parametrize("kw", _CASES)
def test_fleet_forecasts_equal_the_formulation_before(histories, monkeypatch, kw):
    kw = {"n_points": 41, **kw}

    def fleet():
        return fc.forecast_fleet(histories, np.full(40, 0.05), speed_kmh=300.0,
                                 horizon_km=400_000.0, **kw)[0]  # fmt: skip

    new = fleet()
    with monkeypatch.context() as m:
        _before(m)
        old = fleet()
    assert new.keys() == old.keys() and len(new) == 12
    for key in new:
        _same(_raw(new[key]), _raw(old[key]), key)
    assert sum(f.thresholds[2].distance_km is not None for f in new.values()) >= 3  # EN 15313


@pytest.mark.parametrize("conformal", [True, False])
@pytest.mark.parametrize("band_idx", [np.arange(9, 30), np.array([9, 10, 12, 13, 20])])
def test_mixture_offsets_equal_the_formulation_before(histories, conformal, band_idx):
    """MixtureLevelModel.offsets_all with its constants made once (the band a slice when
    contiguous, the index array otherwise) against the formulation before, bit for bit;
    a ``dataclasses.replace`` of another base makes its own constants."""
    from wheelpoly_core.prognosis.history import band_amplitudes

    h = histories[1]
    b = band_idx
    g = np.full(21, 0.05)
    plan = mc.plan_shapes(h.mileage_km, band_amplitudes(h, (10, 30)), g, 1.3)
    rng = np.random.default_rng(9)

    def base():
        return tr.LevelModel(rng.normal(10, 3, 40), rng.normal(0.5, 0.2, 40),
                             np.abs(rng.normal(0.1, 0.05, 40)),
                             np.abs(rng.normal(0.1, 0.05, 40)),
                             np.abs(rng.normal(1.0, 0.3, 40)))  # fmt: skip

    comps = tuple((w, (lambda u, k=k: np.multiply.outer(u / 1e3, np.full(b.size, 0.1 * k))))
                  for k, w in enumerate((0.5, 0.3, 0.2)))  # fmt: skip
    lm = tr.MixtureLevelModel(base(), b, comps, 0.5, plan.conformal(0.1) if conformal else None)
    d = np.array([0.0, 1.5, 2_499.9995, 2_500.0005, 71_000.0, 399_999.0])
    for model in (lm, dataclasses.replace(lm, base=base(), _memo={})):
        got = model.offsets_all(d)
        want = _before_mixture_offsets_all(dataclasses.replace(model, _memo={}), d)
        assert got.keys() == want.keys()
        for w in got:
            assert got[w].tobytes() == want[w].tobytes(), w
        ref = _before_level_offsets_all(model.base, d)
        for w in got:  # the orders outside the band: the base's, bit for bit
            out = np.setdiff1d(np.arange(40), b)
            assert got[w][:, out].tobytes() == ref[w][:, out].tobytes(), w


def _levels_cases():
    """Levels (K, J) whose window sums meet zeros: constant orders (every deviation 0),
    levels of exactly 0.0 and −0.0, negative levels, repeat visits (windows of 3 and 4 rows),
    one group only at the early prefixes."""
    rng = np.random.default_rng(18)
    d = np.array([0.0, 20.0, 9e3, 21e3, 30e3, 30_050.0, 30_080.0, 44e3, 51e3, 51_010.0])
    y = rng.normal(5.0, 8.0, (d.size, 6))
    y[:, 0] = 7.25  # constant
    y[:, 1] = 0.0
    y[::2, 2] = -0.0
    y[:, 3] = -np.linspace(1.0, 9.0, d.size)
    yield d, y
    yield d[:6], y[:6, :2]  # two orders
    yield d + 1e5, np.round(y, 1)


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")  # (rm_law of a 0 dB order)
def test_recent_lines_of_the_prefixes_together_equal_them_one_by_one():
    """fit_prefix_shapes' ``recent`` slopes of every prefix's last two groups in one
    (T, K, J) pass (the rows outside a window summed as −0.0) against fit_order_shapes of
    each prefix (_line of the window's rows): equal, float for float and in the sign of
    zeros, with every other shape's parameters."""
    from wheelpoly_core.prognosis import shapes as shp

    n = 0
    for d, y in _levels_cases():
        ts = list(range(2, d.size + 1))
        for t, got in zip(ts, shp.fit_prefix_shapes(d, y, ts), strict=True):
            want = shp.fit_order_shapes(d[:t], y[:t])
            assert got.keys() == want.keys(), t
            for s in want:
                for a, b in zip(got.params[s][1], want.params[s][1], strict=True):
                    a, b = np.asarray(a), np.asarray(b)
                    assert a.tobytes() == b.tobytes(), (s, t)
            n += "recent" in want
    assert n >= 12

"""Correlation statistics equal scipy.stats; pairing rule; left vs right."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from scipy import stats

from wheelpoly_core.errors import InsufficientData, InvalidParameter
from wheelpoly_core.statistics import correlate, fisher_ci, left_right, pair_by_mileage


def sample(n=25, seed=0):
    rng = np.random.default_rng(seed)
    level_db = rng.uniform(5, 35, n)
    peak_rms_g = 0.8 * level_db + rng.normal(0, 4, n)
    return level_db, peak_rms_g


@pytest.mark.parametrize("n", [3, 4, 10, 60])
def test_correlation_equals_scipy(n):
    x, y = sample(n, seed=n)
    c = correlate(x, y)
    pr = stats.pearsonr(x, y)
    lr = stats.linregress(x, y)
    sr = stats.spearmanr(x, y)
    assert c.n == n
    assert c.pearson_r == pytest.approx(pr.statistic, rel=1e-12, abs=1e-15)
    assert c.r_squared == pytest.approx(lr.rvalue**2, rel=1e-12, abs=1e-15)
    assert c.slope == pytest.approx(lr.slope, rel=1e-12)
    assert c.intercept == pytest.approx(lr.intercept, rel=1e-12, abs=1e-12)
    assert c.p_value == pytest.approx(pr.pvalue, rel=1e-9)
    assert c.p_value == pytest.approx(lr.pvalue, rel=1e-9)
    assert c.spearman_rho == pytest.approx(sr.statistic, rel=1e-12, abs=1e-15)
    assert c.spearman_p == pytest.approx(sr.pvalue, rel=1e-9)
    assert c.slope_stderr == pytest.approx(lr.stderr, rel=1e-12)
    assert c.method == "fisher_z" and c.ci_level == 0.95
    if n > 3:
        ci = pr.confidence_interval(0.95)  # scipy's Fisher-z interval
        assert c.ci_low == pytest.approx(ci.low, rel=1e-12)
        assert c.ci_high == pytest.approx(ci.high, rel=1e-12)
    else:
        assert (c.ci_low, c.ci_high) == (-1.0, 1.0)
    d = c.to_dict()
    assert set(d) >= {
        "n", "pearson_r", "r_squared", "slope", "intercept", "p_value", "ci_low", "ci_high",
        "ci_level", "method", "spearman_rho", "spearman_p",
    }  # fmt: skip


def test_fisher_interval_by_hand():
    # r = 0.5, n = 28: z = artanh 0.5 = 0.549306, se = 1/5, z₀.₉₇₅ = 1.959964
    lo, hi = fisher_ci(0.5, 28, 0.95)
    assert lo == pytest.approx(math.tanh(0.5493061443 - 0.3919928), rel=1e-7)
    assert hi == pytest.approx(math.tanh(0.5493061443 + 0.3919928), rel=1e-7)
    assert lo == pytest.approx(0.1560, abs=1e-4) and hi == pytest.approx(0.7358, abs=1e-4)
    lo90, hi90 = fisher_ci(0.5, 28, 0.90)
    assert lo < lo90 < 0.5 < hi90 < hi


def test_perfect_line():
    x = np.arange(6.0)
    c = correlate(x, 2 * x + 1)
    assert c.pearson_r == pytest.approx(1.0)
    assert c.slope == pytest.approx(2.0) and c.intercept == pytest.approx(1.0)
    assert c.ci_low == pytest.approx(1.0) and c.ci_high == pytest.approx(1.0)


def test_fewer_than_three_pairs_are_refused():
    with pytest.raises(InsufficientData, match="at least 3") as exc:
        correlate([1.0, 2.0], [3.0, 5.0])
    assert exc.value.field == "pairs"
    # non-finite pairs do not count
    with pytest.raises(InsufficientData, match="2 valid pair"):
        correlate([1.0, 2.0, np.nan], [3.0, 5.0, 7.0])
    with pytest.raises(InsufficientData, match="equal") as exc:
        correlate([1.0, 1.0, 1.0], [3.0, 5.0, 7.0])
    assert exc.value.field == "x"
    with pytest.raises(InvalidParameter):
        correlate([1.0, 2.0, 3.0], [1.0, 2.0])
    with pytest.raises(InvalidParameter):
        correlate([1.0, 2.0, 3.0], [1.0, 2.0, 4.0], ci_level=1.5)


@dataclass
class Rec:
    trainset: str
    car: int
    axle: int
    side: str
    mileage_since_reprofiling_km: float
    name: str = ""


def test_pairing_same_wheel_nearest_mileage_within_tolerance():
    recs = [
        Rec("T1", 1, 1, "L", 10_000, "r1"),
        Rec("T1", 1, 1, "R", 10_000, "r2"),  # only a far profile on this wheel
        {"wheel": {"trainset": "T1", "car": 1, "axle": 1, "side": "l"},
         "mileage_since_reprofiling_km": 30_500, "name": "r3"},
        Rec("T2", 1, 1, "L", 10_000, "r4"),  # no profile for this trainset
    ]  # fmt: skip
    profs = [
        {"trainset": "T1", "car": 1, "axle": 1, "side": "L",
         "mileage_since_reprofiling_km": 9_000, "name": "p1"},
        {"trainset": "T1", "car": 1, "axle": 1, "side": "L",
         "mileage_since_reprofiling_km": 10_600, "name": "p2"},
        {"trainset": "T1", "car": 1, "axle": 1, "side": "L",
         "mileage_since_reprofiling_km": 31_000, "name": "p3"},
        {"trainset": "T1", "car": 1, "axle": 1, "side": "R",
         "mileage_since_reprofiling_km": 14_000, "name": "p4"},
    ]  # fmt: skip
    pairs = pair_by_mileage(recs, profs, tolerance_km=2000)
    got = [(p.recording["name"] if isinstance(p.recording, dict) else p.recording.name,
            p.profile["name"], p.delta_km) for p in pairs]  # fmt: skip
    assert got == [("r1", "p2", 600.0), ("r3", "p3", 500.0)]
    assert pairs[1].wheel == ("T1", "1", "1", "L")
    # a wider tolerance lets r2 pair with its far profile
    assert len(pair_by_mileage(recs, profs, tolerance_km=5000)) == 3


def test_pairing_tie_takes_the_earlier_profile_and_respects_reprofiling_interval():
    base = {"trainset": "T", "car": 1, "axle": 1, "side": "L"}
    rec = {**base, "mileage_since_reprofiling_km": 1000, "reprofiling_id": 2}
    profs = [
        {**base, "mileage_since_reprofiling_km": 1500, "reprofiling_id": 2, "name": "later"},
        {**base, "mileage_since_reprofiling_km": 500, "reprofiling_id": 2, "name": "earlier"},
        {**base, "mileage_since_reprofiling_km": 1000, "reprofiling_id": 1, "name": "other"},
    ]
    (pair,) = pair_by_mileage([rec], profs, tolerance_km=600)
    assert pair.profile["name"] == "earlier" and pair.delta_km == -500.0


def test_pairing_reads_wheel_position_from_metadata_and_refuses_missing_fields():
    rec = {"metadata": {"trainset": "A", "car": 2, "axle": 3, "side": "R", "mileage_km": 10.0}}
    prof = {"trainset": "A", "car": 2.0, "axle": 3, "side": "r", "mileage_km": 12.0}
    (pair,) = pair_by_mileage([rec], [prof])
    assert pair.delta_km == 2.0
    with pytest.raises(InvalidParameter) as exc:
        pair_by_mileage([{"trainset": "A", "car": 2, "axle": 3, "mileage_km": 1}], [prof])
    assert exc.value.field == "side"
    with pytest.raises(InvalidParameter) as exc:
        pair_by_mileage([{**prof, "mileage_km": None}], [prof])
    assert exc.value.field == "mileage_since_reprofiling_km"
    with pytest.raises(InvalidParameter):
        pair_by_mileage([rec], [prof], tolerance_km=-1)


def test_left_right_correlation_per_order():
    rng = np.random.default_rng(3)
    levels = {}
    truth = {}
    for axle in range(1, 9):
        common = {18: rng.uniform(10, 30), 19: rng.uniform(5, 25)}
        truth[axle] = common
        levels[("T1", 1, axle, "L")] = {n: v + rng.normal(0, 1) for n, v in common.items()}
        levels[("T1", 1, axle, "R")] = {n: v + rng.normal(0, 1) for n, v in common.items()}
    levels[("T1", 2, 1, "L")] = {18: 20.0}  # no right partner: ignored
    res = left_right(levels)
    assert set(res) == {18, 19}
    for n in (18, 19):
        xs = [levels[("T1", 1, a, "L")][n] for a in range(1, 9)]
        ys = [levels[("T1", 1, a, "R")][n] for a in range(1, 9)]
        assert res[n].n == 8
        assert res[n].pearson_r == pytest.approx(stats.pearsonr(xs, ys).statistic, rel=1e-12)
        assert res[n].pearson_r > 0.9  # alike wheels polygonize alike
    with pytest.raises(InsufficientData):
        left_right({("T", 1, 1, "L"): {5: 1.0}, ("T", 1, 1, "R"): {5: 2.0}}, orders=[5])
    with pytest.raises(InvalidParameter):
        left_right({("T", 1, 1, "X"): {5: 1.0}})


def test_pairing_refuses_a_profile_from_another_reprofiling_interval():
    base = {"trainset": "T", "car": 1, "axle": 1, "side": "L"}
    # recording 1 000 km after the 2nd turning (total 51 000 km); the only profile with the
    # same mileage since re-profiling is from the 1st interval (total 1 000 km)
    rec = {**base, "mileage_since_reprofiling_km": 1000, "mileage_km": 51_000}
    old = {**base, "mileage_since_reprofiling_km": 1000, "mileage_km": 1_000, "name": "old"}
    new = {**base, "mileage_since_reprofiling_km": 2500, "mileage_km": 52_500, "name": "new"}
    assert pair_by_mileage([rec], [old], tolerance_km=2000) == []
    (pair,) = pair_by_mileage([rec], [old, new], tolerance_km=2000)
    assert pair.profile["name"] == "new" and pair.delta_km == 1500.0
    # without mileage since re-profiling on one side, the total mileage is compared
    (pair,) = pair_by_mileage([{**base, "mileage_km": 52_000}], [old, new], tolerance_km=600)
    assert pair.profile["name"] == "new" and pair.delta_km == 500.0


def test_bootstrap_interval_agrees_with_fisher_for_a_normal_sample():
    rng = np.random.default_rng(21)
    cov = [[1.0, 0.6], [0.6, 1.0]]
    x, y = rng.multivariate_normal([0, 0], cov, size=80).T
    fz = correlate(x, y)
    bs = correlate(x, y, ci_method="bootstrap", random_state=1, n_resamples=4999)
    assert bs.method == "bootstrap_bca"
    assert bs.pearson_r == fz.pearson_r
    # for bivariate normal data both intervals estimate the same thing: endpoints within 0.06
    assert bs.ci_low == pytest.approx(fz.ci_low, abs=0.06)
    assert bs.ci_high == pytest.approx(fz.ci_high, abs=0.06)
    assert bs.ci_low < bs.pearson_r < bs.ci_high
    # the same resamples through scipy.stats.bootstrap with an independently written
    # statistic (np.corrcoef per resample, not vectorised): the same BCa interval (rel 1e-9)
    ref = stats.bootstrap(
        (x, y), lambda a, b: np.corrcoef(a, b)[0, 1], paired=True, vectorized=False,
        n_resamples=4999, method="BCa", random_state=1, confidence_level=0.95,
    ).confidence_interval  # fmt: skip
    assert bs.ci_low == pytest.approx(ref.low, rel=1e-9)
    assert bs.ci_high == pytest.approx(ref.high, rel=1e-9)
    # reproducible with a seed
    again = correlate(x, y, ci_method="bootstrap", random_state=1, n_resamples=4999)
    assert (again.ci_low, again.ci_high) == (bs.ci_low, bs.ci_high)
    with pytest.raises(InvalidParameter) as exc:
        correlate(x, y, ci_method="jackknife")
    assert exc.value.field == "ci_method"


def test_bootstrap_refuses_tiny_samples():
    with pytest.raises(InsufficientData, match="too few for a bootstrap"):
        correlate([1, 2, 3], [1, 3, 2], ci_method="bootstrap", random_state=0)

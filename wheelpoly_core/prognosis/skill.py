"""Backtest of the distance to the alarm on any wheel histories, beside naive baselines.

The operator's question is "how far until this wheel reaches the order-level alarm, and can I
trust the answer?"; this module answers the second half on a fleet's own data (issue 15).

Procedure
---------
1. **Split** every wheel's history at its *forecast start*: the first profiles are shown, the
   later ones hidden — ``hide_last=N`` (the last N), ``keep_first=k`` (the first k) or
   ``hide_after_km=D`` (profiles after mileage D since re-profiling).  Wheels with fewer than
   ``min_shown`` (2) shown profiles are skipped, and so are wheels whose latest shown profile
   is already at or over the alarm (nothing to forecast) — both listed with the reason.
2. **Forecast** from the shown profiles only: the product as the service runs it
   (:func:`~wheelpoly_core.prognosis.forecast.forecast_fleet`: the wheels of the folder or the
   trainset are one fleet, calibrated together, each forecast from its latest shown profile,
   the order-level alarm's central crossing, its (r, 1 − r) band at the risk level r and the
   recommended re-profiling, the band's early end), and
   each baseline of :mod:`~wheelpoly_core.prognosis.baselines` on the shown band-maximum levels.
   Every answer is a distance P [km] from the forecast start, or None ("not within the
   horizon" H).
3. **Truth** (:class:`Truth`), from the hidden profiles (``"hidden"``): the band-maximum level
   L_k [dB] of each hidden profile is computed as for the shown ones; the true crossing is the
   first hidden profile k with L_k ≥ T, interpolated linearly in dB between it and the profile
   before it (possibly the forecast start, whose level is < T):

   .. math:: D = d_{k-1} + \\frac{T - L_{k-1}}{L_k - L_{k-1}}\\,(d_k - d_{k-1}) - d_s

   (d_s the start's mileage).  When no hidden profile reaches T, the truth is only "beyond
   d_N − d_s" (censored).  The dominant order is the band order with the highest level at
   profile k (or at the last hidden profile).  With a known law (``"law"``, e.g.
   :mod:`~wheelpoly_core.prognosis.synthetic`), the truth is the law's noise-free crossing
   mileage minus d_s instead — exact, never censored, and available with nothing hidden.
4. **Score** each answer (:class:`Answer`) against the truth:

   - truth within H: ``hit`` when P is a distance (error e = P − D, late > 0, and 100·e/D % of
     the remaining distance), ``missed`` when P is None (e = H − D, a lower bound, kept in the
     error figures so that answering "not within the horizon" is not a way to escape them);
   - truth beyond H: ``beyond`` when P is None (correct), ``false_alarm`` otherwise;
   - censored truth (beyond d_N − d_s < H): ``early`` when P < d_N − d_s (wrong, left out of
     the error figures), ``unverifiable`` otherwise;
   - band coverage (the product's band of the alarm crossing, early end … late end, None = the
     horizon): the true D inside it; a truth beyond H is covered when the late end is open;
   - dominant order: the answer's order equals the truth's.

   The product's *recommendation* is scored against the distance it speaks for: a null
   recommendation says "no alarm within d_none" (``no_alarm_within_km`` ≤ H, the band's
   verified reach, :mod:`~wheelpoly_core.prognosis.recommendation`), so H is d_none for that
   answer — right when the truth lies beyond d_none, missed (e = d_none − D) otherwise.

Summaries (:func:`summarise`) per forecaster: median and 90th percentile of |e| [km], median
signed e, median |e| in %, the share late by more than 20 % of the remaining distance (of the
wheels whose truth crosses within H, misses included), band coverage, the share of "not within
the horizon" answers that are right, and dominant-order hits.  Nothing is tuned on the result.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from wheelpoly_core.errors import InsufficientData, InvalidParameter
from wheelpoly_core.prognosis import baselines as bl
from wheelpoly_core.prognosis.calibration import DEFAULT_BAND
from wheelpoly_core.prognosis.history import WheelHistory, band_levels
from wheelpoly_core.prognosis.limits import Limits

__all__ = [
    "LATE_PCT",
    "PRODUCT",
    "PRODUCT_RECOMMENDED",
    "Answer",
    "ForecasterSkill",
    "HistoryBacktest",
    "LawCrossing",
    "Truth",
    "WheelSkill",
    "backtest_histories",
    "compare_shapes",
    "hidden_truth",
    "law_truth",
    "n_shown",
    "score",
    "summarise",
]

#: "Late" means later than the truth by more than this share of the remaining distance [%].
LATE_PCT = 20.0
#: Names of the product's answers: the alarm's central crossing, and the recommendation.
PRODUCT = "wheelpoly"
PRODUCT_RECOMMENDED = "wheelpoly_recommended"


@dataclass(frozen=True)
class Truth:
    """The true first crossing of the alarm after the forecast start (distances [km])."""

    distance_km: float | None  # None: not crossed up to known_to_km
    known_to_km: float | None  # censored: no crossing up to this distance
    dominant_order: int | None
    source: str  # "hidden" or "law"


@dataclass(frozen=True)
class LawCrossing:
    """A known law's crossing of the alarm: mileage since re-profiling [km] (None: never
    within the law's reach) and the dominant order there."""

    mileage_km: float | None
    dominant_order: int | None = None


@dataclass(frozen=True)
class Answer:
    """One forecaster's answer for one wheel and its score (module docstring)."""

    distance_km: float | None
    band_km: tuple[float | None, float | None] | None
    dominant_order: int | None
    outcome: str
    error_km: float | None
    error_pct: float | None
    inside_band: bool | None
    dominant_hit: bool | None
    #: the distance the answer was judged against [km]: H, or the product's d_none
    horizon_km: float | None = None


@dataclass(frozen=True)
class WheelSkill:
    """One wheel of the backtest: its split, its truth and every forecaster's answer."""

    key: str
    n_profiles: int
    n_shown: int
    start_mileage_km: float
    start_level_db: float
    truth: Truth
    answers: dict[str, Answer]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class ForecasterSkill:
    """Summary of one forecaster over wheels (module docstring; km, %, shares 0 … 1)."""

    name: str
    n_wheels: int
    n_hit: int
    n_missed: int
    n_false_alarm: int
    n_beyond: int
    n_early: int
    n_unverifiable: int
    median_abs_error_km: float | None
    p90_abs_error_km: float | None
    median_error_km: float | None
    median_abs_error_pct: float | None
    late_share: float | None
    beyond_correct_share: float | None
    coverage: float | None
    dominant_hit_share: float | None
    n_closer_than_last_two_points: int | None
    n_compared_with_last_two_points: int | None = None


@dataclass(frozen=True)
class HistoryBacktest:
    """A backtest over histories: the summaries per forecaster and the per-wheel rows."""

    threshold_db: float
    horizon_km: float
    band: tuple[float, float]
    split: dict[str, Any]
    truth_source: str
    forecasters: dict[str, ForecasterSkill]
    wheels: tuple[WheelSkill, ...]
    skipped: tuple[tuple[str, str], ...] = field(default_factory=tuple)

    def to_dict(self, *, wheels: bool = True) -> dict[str, Any]:
        d = {
            "threshold_db": self.threshold_db,
            "horizon_km": self.horizon_km,
            "band": list(self.band),
            "split": dict(self.split),
            "truth_source": self.truth_source,
            "n_wheels": len(self.wheels),
            "forecasters": {k: asdict(v) for k, v in self.forecasters.items()},
            "skipped": [{"key": k, "reason": r} for k, r in self.skipped],
        }
        if wheels:
            d["wheels"] = [w.to_dict() for w in self.wheels]
        return d


def n_shown(history: WheelHistory, *, hide_last: int | None = None,
            keep_first: int | None = None, hide_after_km: float | None = None) -> int:  # fmt: skip
    """Number of profiles shown to the forecasters (exactly one rule given)."""
    given = [v is not None for v in (hide_last, keep_first, hide_after_km)]
    if sum(given) != 1:
        raise InvalidParameter("give exactly one of hide_last, keep_first, hide_after_km",
                               field="split")  # fmt: skip
    k = history.n_profiles
    if hide_last is not None:
        if int(hide_last) < 0:
            raise InvalidParameter("must be ≥ 0", field="hide_last")
        return max(k - int(hide_last), 0)
    if keep_first is not None:
        if int(keep_first) < 1:
            raise InvalidParameter("must be ≥ 1", field="keep_first")
        return min(int(keep_first), k)
    if not (math.isfinite(hide_after_km) and hide_after_km >= 0):
        raise InvalidParameter("must be a finite mileage ≥ 0 [km]", field="hide_after_km")
    return int(np.sum(np.asarray(history.mileage_km) <= hide_after_km))


def hidden_truth(mileage_km: Sequence[float], band_max_db: Sequence[float],
                 dominant: Sequence[int], shown: int, threshold_db: float) -> Truth:  # fmt: skip
    """The truth from the hidden profiles (module docstring, step 3): profiles ``shown`` … end
    are hidden, profile ``shown − 1`` is the forecast start (its level below *threshold_db*)."""
    d = np.asarray(mileage_km, dtype=float)
    lv = np.asarray(band_max_db, dtype=float)
    s = int(shown) - 1
    if not 0 <= s < d.size - 1:
        raise InvalidParameter("no hidden profile after the forecast start", field="split")
    for k in range(s + 1, d.size):
        if lv[k] >= threshold_db:
            frac = (threshold_db - lv[k - 1]) / (lv[k] - lv[k - 1])
            dist = d[k - 1] + frac * (d[k] - d[k - 1]) - d[s]
            return Truth(float(dist), None, int(dominant[k]), "hidden")
    return Truth(None, float(d[-1] - d[s]), int(dominant[-1]), "hidden")


def law_truth(law: LawCrossing, start_mileage_km: float) -> Truth:
    """The truth from a known law (module docstring, step 3)."""
    if law.mileage_km is None:
        return Truth(None, math.inf, law.dominant_order, "law")
    return Truth(max(float(law.mileage_km) - float(start_mileage_km), 0.0), None,
                 law.dominant_order, "law")  # fmt: skip


def score(distance_km: float | None, truth: Truth, horizon_km: float, *,
          band_km=None, dominant_order: int | None = None) -> Answer:  # fmt: skip
    """Score one answer against the truth (module docstring, step 4)."""
    h = float(horizon_km)
    p = None if distance_km is None or distance_km > h else float(distance_km)
    d, known = truth.distance_km, truth.known_to_km
    err = pct = inside = None
    if d is not None and d <= h:  # truth within the horizon
        outcome = "hit" if p is not None else "missed"
        err = (p if p is not None else h) - d
        pct = 100.0 * err / d if d > 0 else None
        if band_km is not None:
            e, late = band_km
            inside = e is not None and e <= d and (late is None or d <= late)
    elif d is not None or known >= h:  # truth beyond the horizon
        outcome = "beyond" if p is None else "false_alarm"
        if band_km is not None:
            inside = band_km[1] is None
    else:  # censored before the horizon
        outcome = "early" if p is not None and p < known else "unverifiable"
        if band_km is not None and band_km[1] is not None and band_km[1] < known:
            inside = False
    hit_dom = None
    if dominant_order is not None and truth.dominant_order is not None:
        hit_dom = int(dominant_order) == int(truth.dominant_order)
    band = None if band_km is None else tuple(band_km)
    return Answer(p, band, dominant_order, outcome, err, pct, inside, hit_dom, h)


def _share(flags) -> float | None:
    v = [bool(f) for f in flags if f is not None]
    return float(np.mean(v)) if v else None


def summarise(wheels: Sequence[WheelSkill], names: Sequence[str] | None = None
              ) -> dict[str, ForecasterSkill]:  # fmt: skip
    """Summaries per forecaster over *wheels* (e.g. a subset: one family)."""
    names = list(names or (wheels[0].answers if wheels else ()))
    out = {}
    for n in names:
        ans = [w.answers[n] for w in wheels if n in w.answers]
        cnt = {o: sum(a.outcome == o for a in ans) for o in
               ("hit", "missed", "false_alarm", "beyond", "early", "unverifiable")}  # fmt: skip
        err = np.array([a.error_km for a in ans if a.error_km is not None])
        pct = np.array([a.error_pct for a in ans if a.error_pct is not None])
        closer = compared = None
        if n != "last_two_points" and all("last_two_points" in w.answers for w in wheels):
            pairs = [(w.answers[n].error_km, w.answers["last_two_points"].error_km)
                     for w in wheels if n in w.answers]  # fmt: skip
            pairs = [(a, b) for a, b in pairs if a is not None and b is not None]
            closer, compared = sum(abs(a) < abs(b) for a, b in pairs), len(pairs)
        said_beyond = cnt["beyond"] + cnt["missed"]
        out[n] = ForecasterSkill(
            name=n,
            n_wheels=len(ans),
            n_hit=cnt["hit"],
            n_missed=cnt["missed"],
            n_false_alarm=cnt["false_alarm"],
            n_beyond=cnt["beyond"],
            n_early=cnt["early"],
            n_unverifiable=cnt["unverifiable"],
            median_abs_error_km=float(np.median(np.abs(err))) if err.size else None,
            p90_abs_error_km=float(np.percentile(np.abs(err), 90)) if err.size else None,
            median_error_km=float(np.median(err)) if err.size else None,
            median_abs_error_pct=float(np.median(np.abs(pct))) if pct.size else None,
            late_share=float(np.mean(pct > LATE_PCT)) if pct.size else None,
            beyond_correct_share=cnt["beyond"] / said_beyond if said_beyond else None,
            coverage=_share(a.inside_band for a in ans),
            dominant_hit_share=_share(a.dominant_hit for a in ans),
            n_closer_than_last_two_points=closer,
            n_compared_with_last_two_points=compared,
        )
    return out


def _reach(fc, horizon_km: float) -> float:
    """The distance a forecast's recommendation speaks for [km]: its ``no_alarm_within_km``
    when the recommendation is null (at most H), else H."""
    d = getattr(fc, "no_alarm_within_km", None)
    return float(horizon_km) if d is None else min(float(d), float(horizon_km))


def _product(trains, growth, limits, horizon_km, quantiles, shapes=True):
    from wheelpoly_core.prognosis.forecast import forecast_fleet

    fcs, _ = forecast_fleet(trains, growth, limits=limits, quantiles=quantiles,
                            horizon_km=horizon_km, risk=quantiles[0], shapes=shapes)  # fmt: skip
    return fcs


def backtest_histories(
    histories: Sequence[WheelHistory],
    growth,
    *,
    hide_last: int | None = None,
    keep_first: int | None = None,
    hide_after_km: float | None = None,
    truth: Mapping[str, LawCrossing] | None = None,
    limits: Limits | None = None,
    horizon_km: float = 200_000.0,
    quantiles: tuple[float, float] = DEFAULT_BAND,
    risk: float | None = None,
    shapes=True,
    min_shown: int = 2,
    forecaster: Callable | None = None,
) -> HistoryBacktest:
    """Backtest the distance to the order-level alarm on *histories* (module docstring).

    Parameters
    ----------
    histories : sequence of WheelHistory
        One fleet (calibrated together).
    growth : ndarray or GrowthSource
        The product's growth source, as for the forecast.
    hide_last, keep_first, hide_after_km
        The split (exactly one): hide the last N profiles, show the first k, or hide the
        profiles after a mileage since re-profiling [km].
    truth : mapping key → LawCrossing, optional
        Known laws: the truth of those wheels comes from them (else from the hidden profiles).
    limits : Limits, optional
        The alarm level T (``order_level_alarm_db``) and the order band.
    horizon_km : float
        H [km] of every forecaster.
    quantiles : (float, float)
        The product's band (its lower quantile is the risk level of the recommendation).
    risk : float, optional
        The risk level r of the product's band and recommendation: the band is then the
        (r, 1 − r) quantiles (e.g. the service's ``forecast_risk``, 10 %).
    shapes : bool
        The product with its growth shapes and model choice (default), or the calibrated
        physics rate alone (``False``: ``forecast --physics-only``).
    min_shown : int
        Fewest shown profiles of a scored wheel (≥ 2: a line needs two points).
    forecaster : callable, optional
        ``(shown histories, growth, limits, horizon_km, quantiles) -> {key: Forecast}``
        (default: :func:`~wheelpoly_core.prognosis.forecast.forecast_fleet`).

    Raises
    ------
    InsufficientData
        No wheel can be scored.
    """
    limits = limits or Limits()
    band = (int(limits.band[0]), int(limits.band[1]))
    t = float(limits.order_level_alarm_db)
    if risk is not None:
        if not (math.isfinite(risk) and 0 < risk < 0.5):
            raise InvalidParameter(f"{risk!r} must be within (0, 0.5)", field="risk")
        quantiles = (float(risk), 1.0 - float(risk))
    if not (math.isfinite(horizon_km) and 0 < horizon_km <= 2e6):
        raise InvalidParameter(f"{horizon_km!r} km must be in (0, 2 000 000]", field="horizon_km")
    min_shown = max(int(min_shown), 2)
    truth = truth or {}
    skipped, plan = [], []
    for h in histories:
        k = n_shown(h, hide_last=hide_last, keep_first=keep_first, hide_after_km=hide_after_km)
        lv = band_levels(h, band)
        bmax = lv.max(axis=1)
        dom = band[0] + np.argmax(lv, axis=1)
        if k < min_shown:
            skipped.append((h.key, f"{k} profile(s) shown; at least {min_shown} needed"))
        elif bmax[k - 1] >= t:
            skipped.append((h.key, f"already at {bmax[k - 1]:.1f} dB ≥ {t:g} dB at the "
                                   "forecast start: nothing to forecast"))  # fmt: skip
        elif h.key not in truth and k >= h.n_profiles:
            skipped.append((h.key, "nothing hidden and no known law"))
        else:
            plan.append((h, k, bmax, dom))
    if not plan:
        reasons = "; ".join(f"{k}: {r}" for k, r in skipped[:3])
        raise InsufficientData(f"no wheel can be backtested ({reasons})", field="histories")
    trains = [h.head(k) for h, k, _, _ in plan]
    if forecaster is None:
        fcs = _product(trains, growth, limits, float(horizon_km), quantiles, shapes)
    else:
        fcs = forecaster(trains, growth, limits, float(horizon_km), quantiles)
    rows = []
    for (h, k, bmax, dom), train in zip(plan, trains, strict=True):
        start = float(h.mileage_km[k - 1])
        if h.key in truth:
            tr = law_truth(truth[h.key], start)
        else:
            tr = hidden_truth(h.mileage_km, bmax, dom, k, t)
        fc = fcs[h.key]
        th = fc.threshold("order_level_alarm")
        answers = {
            PRODUCT: score(th.distance_km, tr, horizon_km, band_km=th.band_km,
                           dominant_order=fc.dominant_order),
            # a null recommendation says "no alarm within d_none" (no_alarm_within_km, the
            # band's verified reach): judged against the distance it states
            PRODUCT_RECOMMENDED: score(fc.recommended_reprofiling_distance_km, tr,
                                       _reach(fc, horizon_km), dominant_order=fc.dominant_order),
        }  # fmt: skip
        persist = int(dom[k - 1])
        for name, f in bl.BASELINES.items():
            p = f(train.mileage_km, bmax[:k], t, horizon_km)
            answers[name] = score(p, tr, horizon_km, dominant_order=persist)
        rows.append(WheelSkill(h.key, h.n_profiles, k, start, float(bmax[k - 1]), tr, answers))
    sources = sorted({r.truth.source for r in rows})
    split = {"hide_last": hide_last, "keep_first": keep_first, "hide_after_km": hide_after_km}
    return HistoryBacktest(
        threshold_db=t,
        horizon_km=float(horizon_km),
        band=(float(quantiles[0]), float(quantiles[1])),
        split={k: v for k, v in split.items() if v is not None},
        truth_source=sources[0] if len(sources) == 1 else "mixed",
        forecasters=summarise(rows, [PRODUCT, PRODUCT_RECOMMENDED, *bl.BASELINES]),
        wheels=tuple(rows),
        skipped=tuple(skipped),
    )


def compare_shapes(histories: Sequence[WheelHistory], growth, *, candidates=None, **kwargs):
    """Backtest the product once per candidate shape set (every shape together, then each
    shape alone, unless *candidates* names the sets) on the same split: the evidence for
    choosing a fleet's ``--shapes`` / ``WHEELPOLY_FORECAST_SHAPES``. Other keywords as
    :func:`backtest_histories`.

    Returns
    -------
    list of dict
        Per set, in order: ``shapes`` and, of the central crossing, ``median_abs_error_km``,
        ``p90_abs_error_km``, ``late_share`` and ``coverage``; of the recommendation
        ``recommended_late_share``; ``n_scored`` the wheels whose truth crosses within the
        horizon (hits + misses: what the errors are over); ``best`` is True on the set with
        the lowest median |error| of the central crossing (the first of equals) — the issue's
        main target; coverage and lateness stand beside it for the operator to weigh
        (:func:`~wheelpoly_core.prognosis.shape_choice.choose_shape_set` weighs them).
    """
    from wheelpoly_core.prognosis.model_choice import SHAPES, shape_set

    sets = [SHAPES, *((s,) for s in SHAPES)] if candidates is None else candidates
    out = []
    for spec in sets:
        shapes = shape_set(spec)
        run = backtest_histories(histories, growth, shapes=shapes, **kwargs).forecasters
        c, r = run[PRODUCT], run[PRODUCT_RECOMMENDED]
        out.append({
            "shapes": list(shapes),
            "median_abs_error_km": c.median_abs_error_km,
            "p90_abs_error_km": c.p90_abs_error_km,
            "late_share": c.late_share,
            "coverage": c.coverage,
            "recommended_late_share": r.late_share,
            "n_scored": c.n_hit + c.n_missed,
            "best": False,
        })  # fmt: skip
    scored = [i for i, row in enumerate(out) if row["median_abs_error_km"] is not None]
    if scored:
        out[min(scored, key=lambda i: out[i]["median_abs_error_km"])]["best"] = True
    return out

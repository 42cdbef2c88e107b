"""Correlation statistics: acceleration vs roughness, left vs right wheels, pairing rules.

Pearson r and r², slope and intercept of the least-squares line, n, a p-value and a
confidence interval; Spearman ρ as a robustness check; fewer than 3 pairs are refused
(``docs/decisions/axlebox.md``, "Correlation statistics").  The numbers are those of
:mod:`scipy.stats` (``pearsonr``, ``linregress``, ``spearmanr``); the confidence interval
of r is Fisher's z:

.. math:: z = \\operatorname{artanh} r, \\quad
          r_{lo,hi} = \\tanh\\left(z \\mp \\frac{z_{1-\\alpha/2}}{\\sqrt{n-3}}\\right)

(Fisher 1921; the interval scipy's ``PearsonRResult.confidence_interval`` gives).  With
n = 3 the standard error is unbounded and the interval is [−1, 1].

References
----------
.. [1] Fisher, R. A. (1921). On the "probable error" of a coefficient of correlation deduced
   from a small sample. Metron 1, 3-32.
.. [2] Spearman, C. (1904). The proof and measurement of association between two things.
   Amer. J. Psychol. 15, 72-101.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from wheelpoly_core.errors import InsufficientData, InvalidParameter

__all__ = [
    "DEFAULT_TOLERANCE_KM",
    "MIN_PAIRS",
    "WHEEL_KEYS",
    "Correlation",
    "Pair",
    "bootstrap_ci",
    "correlate",
    "fisher_ci",
    "left_right",
    "median_of",
    "pair_by_mileage",
    "wheel_key",
]

MIN_PAIRS = 3
"""Fewest pairs for which a correlation is reported."""
DEFAULT_TOLERANCE_KM = 2000.0
"""Pairing tolerance on mileage since re-profiling [km]: polygon amplitudes grow by
~0.2–0.5 µm per 1 000 km, so 2 000 km changes a profile by ≲ 1 µm."""
WHEEL_KEYS = ("trainset", "car", "axle", "side")


def median_of(values) -> float:
    """``float(np.median(values))`` of all the values (flattened), the same number (the
    middle order statistic, or the mean (a + b)/2 of the middle two; NaN when any value is
    NaN) from one partition, without np.median's generic machinery: the held-out records
    of a fleet job take ~9 medians of small arrays per wheel (issue 17)."""
    v = np.asarray(values, dtype=float).ravel()
    n = v.size
    if n == 0:
        return float(np.median(v))  # NaN, with numpy's warning
    h = n // 2
    part = np.partition(v, [h - 1, h, n - 1] if n % 2 == 0 else [h, n - 1])
    if math.isnan(part[-1]):  # NaNs sort last
        return math.nan
    return float((part[h - 1] + part[h]) / 2.0) if n % 2 == 0 else float(part[h])


@dataclass(frozen=True)
class Correlation:
    """Pearson/least-squares/Spearman statistics of y against x (see module docstring)."""

    n: int
    pearson_r: float
    r_squared: float
    slope: float
    intercept: float
    p_value: float
    ci_low: float
    ci_high: float
    ci_level: float
    method: str
    spearman_rho: float
    spearman_p: float
    slope_stderr: float
    intercept_stderr: float

    def to_dict(self) -> dict:
        return {
            "n": self.n,
            "pearson_r": self.pearson_r,
            "r_squared": self.r_squared,
            "slope": self.slope,
            "intercept": self.intercept,
            "p_value": self.p_value,
            "ci_low": self.ci_low,
            "ci_high": self.ci_high,
            "ci_level": self.ci_level,
            "method": self.method,
            "spearman_rho": self.spearman_rho,
            "spearman_p": self.spearman_p,
            "slope_stderr": self.slope_stderr,
            "intercept_stderr": self.intercept_stderr,
        }


def fisher_ci(r: float, n: int, level: float = 0.95) -> tuple[float, float]:
    """Fisher-z confidence interval of a Pearson r from n pairs (module docstring)."""
    from scipy.stats import norm

    if n <= 3:
        return -1.0, 1.0
    if abs(r) >= 1.0:
        return float(r), float(r)
    z = math.atanh(r)
    half = norm.ppf(0.5 + level / 2) / math.sqrt(n - 3)
    return math.tanh(z - half), math.tanh(z + half)


def _pearson_axis(a, b, axis=-1):
    a = a - a.mean(axis=axis, keepdims=True)
    b = b - b.mean(axis=axis, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (a * b).sum(axis=axis) / np.sqrt((a * a).sum(axis=axis) * (b * b).sum(axis=axis))


def bootstrap_ci(
    x, y, level: float = 0.95, *, n_resamples: int = 9999, random_state=None
) -> tuple[float, float, str]:
    """Bootstrap interval of Pearson r over resampled pairs (:func:`scipy.stats.bootstrap`,
    paired, BCa; the percentile method where BCa is undefined, e.g. resamples with a constant
    variable).  Returns (low, high, method name)."""
    import warnings

    from scipy import stats

    for method in ("BCa", "percentile"):
        with warnings.catch_warnings():  # a degenerate BCa is handled below
            warnings.simplefilter("ignore", stats.DegenerateDataWarning)
            res = stats.bootstrap(
                (np.asarray(x, float), np.asarray(y, float)), _pearson_axis, paired=True,
                vectorized=True, confidence_level=level, n_resamples=n_resamples,
                method=method, random_state=random_state,
            )  # fmt: skip
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if math.isfinite(lo) and math.isfinite(hi):
            return lo, hi, f"bootstrap_{method.lower()}"
    raise InsufficientData(
        f"{len(x)} pairs are too few for a bootstrap interval (resamples with a constant "
        "variable leave r undefined); use the Fisher interval",
        field="pairs",
    )


def correlate(
    x: Sequence[float], y: Sequence[float], *, ci_level: float = 0.95,
    ci_method: str = "fisher_z", n_resamples: int = 9999, random_state=None,
) -> Correlation:  # fmt: skip
    """Correlate y with x: Pearson r, r², least-squares line y = slope·x + intercept,
    two-sided p-value of r (t test, as scipy), a confidence interval of r (Fisher z, or a
    paired bootstrap with ``ci_method="bootstrap"``), Spearman ρ and its p.

    Parameters
    ----------
    x, y : sequences of float
        Paired values (e.g. order level [dB] and peak RMS acceleration [g]).
    ci_level : float
        Confidence level of the interval, in (0, 1).
    ci_method : {"fisher_z", "bootstrap"}
        Interval of r: Fisher's z (module docstring) or :func:`bootstrap_ci` (*n_resamples*,
        *random_state* for reproducibility); the method used is reported in ``method``.

    Raises
    ------
    InsufficientData
        Fewer than 3 finite pairs, or x or y constant (r undefined).
    InvalidParameter
        Unequal lengths or a *ci_level* outside (0, 1).
    """
    from scipy import stats

    if not (0 < ci_level < 1):
        raise InvalidParameter(f"must be in (0, 1), got {ci_level!r}", field="ci_level")
    if ci_method not in ("fisher_z", "bootstrap"):
        raise InvalidParameter(
            f"unknown interval method {ci_method!r}; use 'fisher_z' or 'bootstrap'",
            field="ci_method",
        )
    xa = np.asarray(x, dtype=np.float64).ravel()
    ya = np.asarray(y, dtype=np.float64).ravel()
    if xa.size != ya.size:
        raise InvalidParameter(f"x has {xa.size} values, y has {ya.size}", field="y")
    ok = np.isfinite(xa) & np.isfinite(ya)
    xa, ya = xa[ok], ya[ok]
    n = int(xa.size)
    if n < MIN_PAIRS:
        raise InsufficientData(
            f"{n} valid pair(s); a correlation needs at least {MIN_PAIRS}", field="pairs"
        )
    for name, arr in (("x", xa), ("y", ya)):
        if np.ptp(arr) == 0:
            raise InsufficientData(f"all {n} values are equal: r is undefined", field=name)
    pr = stats.pearsonr(xa, ya)
    lr = stats.linregress(xa, ya)
    sr = stats.spearmanr(xa, ya)
    r = float(pr.statistic)
    if ci_method == "bootstrap":
        lo, hi, method = bootstrap_ci(
            xa, ya, ci_level, n_resamples=n_resamples, random_state=random_state
        )
    else:
        (lo, hi), method = fisher_ci(r, n, ci_level), "fisher_z"
    return Correlation(
        n=n,
        pearson_r=r,
        r_squared=r * r,
        slope=float(lr.slope),
        intercept=float(lr.intercept),
        p_value=float(pr.pvalue),
        ci_low=float(lo),
        ci_high=float(hi),
        ci_level=float(ci_level),
        method=method,
        spearman_rho=float(sr.statistic),
        spearman_p=float(sr.pvalue),
        slope_stderr=float(lr.stderr),
        intercept_stderr=float(lr.intercept_stderr),
    )


# --------------------------------------------------------------------------------------------
# Pairing
# --------------------------------------------------------------------------------------------


def _get(item: Any, key: str, default=None):
    if isinstance(item, Mapping):
        return item.get(key, default)
    return getattr(item, key, default)


def wheel_key(item: Any) -> tuple:
    """The wheel position ``(trainset, car, axle, side)`` of a record.

    Read from a ``wheel`` mapping/object if present, else from the record itself (keys or
    attributes ``trainset``, ``car``, ``axle``, ``side``), else from its ``metadata``.
    Values are compared as stripped strings; side is upper-cased (``l`` = ``L``).
    """
    src = _get(item, "wheel")
    if src is None:
        src = item if _get(item, "trainset") is not None else _get(item, "metadata", {})
    vals = []
    for k in WHEEL_KEYS:
        v = _get(src, k)
        if v is None:
            raise InvalidParameter(f"record has no wheel position '{k}'", field=k)
        s = str(v).strip()
        if isinstance(v, float) and v.is_integer():
            s = str(int(v))
        vals.append(s.upper() if k == "side" else s)
    return tuple(vals)


def _number(item: Any, key: str) -> float | None:
    v = _get(item, key)
    if v is None:
        v = _get(_get(item, "metadata", {}) or {}, key)
    if v is None:
        return None
    v = float(v)
    if not math.isfinite(v):
        raise InvalidParameter("mileage is not finite", field=key)
    return v


def _mileages(item: Any) -> tuple[float | None, float | None]:
    """(mileage since re-profiling, total mileage) [km]; at least one must be given."""
    since = _number(item, "mileage_since_reprofiling_km")
    total = _number(item, "mileage_km")
    if since is None and total is None:
        raise InvalidParameter(
            "record has no 'mileage_since_reprofiling_km' (or 'mileage_km')",
            field="mileage_since_reprofiling_km",
        )
    return since, total


def _interval(item: Any):
    v = _get(item, "reprofiling_id")
    if v is None:
        v = _get(_get(item, "metadata", {}) or {}, "reprofiling_id")
    return v


@dataclass(frozen=True)
class Pair:
    """A recording paired with a profile of the same wheel; ``delta_km`` = profile mileage −
    recording mileage (since re-profiling) [km]."""

    recording: Any
    profile: Any
    wheel: tuple
    delta_km: float

    def to_dict(self) -> dict:
        """The wheel (``trainset``, ``car``, ``axle``, ``side``) and ``delta_km``; the two
        partners are the caller's own objects and are left out."""
        return {"wheel": dict(zip(WHEEL_KEYS, self.wheel, strict=True)), "delta_km": self.delta_km}


def pair_by_mileage(
    recordings: Iterable[Any], profiles: Iterable[Any], tolerance_km: float = DEFAULT_TOLERANCE_KM
) -> list[Pair]:
    """Pair each recording with the profile of the same wheel nearest in mileage.

    Rule:

    1. same wheel position (:func:`wheel_key`);
    2. same re-profiling interval: equal ``reprofiling_id`` when both carry one; and when
       both carry the total ``mileage_km`` as well as ``mileage_since_reprofiling_km``, the two
       differences must agree within *tolerance_km* (a profile 1 000 km after the previous
       turning is not a partner of a recording 1 000 km after the next one);
    3. Δ = profile − recording mileage since re-profiling (the total mileage when either
       lacks it), |Δ| ≤ *tolerance_km*;
    4. the smallest |Δ| wins; a tie goes to the profile measured earlier (smaller mileage).

    A profile may serve several recordings (one depot measurement, many runs); recordings
    without a partner are left out.

    Parameters
    ----------
    recordings, profiles : iterables of dicts or objects
        Plain records with the wheel position, ``mileage_since_reprofiling_km`` and/or
        ``mileage_km`` (keys, attributes or a ``metadata`` mapping), optional
        ``reprofiling_id``; no database.
    tolerance_km : float
        Largest mileage difference accepted [km] (default 2 000 km).

    Returns
    -------
    list of Pair, in the order of *recordings*.
    """
    if not (math.isfinite(tolerance_km) and tolerance_km >= 0):
        raise InvalidParameter("must be a non-negative distance", field="tolerance_km")
    by_wheel: dict[tuple, list[tuple[tuple, Any, Any]]] = {}
    for p in profiles:
        by_wheel.setdefault(wheel_key(p), []).append((_mileages(p), _interval(p), p))
    out = []
    for rec in recordings:
        key = wheel_key(rec)
        r_since, r_total = _mileages(rec)
        iv = _interval(rec)
        best = None
        for (p_since, p_total), piv, p in by_wheel.get(key, ()):
            if iv is not None and piv is not None and iv != piv:
                continue
            if r_since is not None and p_since is not None:
                d = p_since - r_since
                if r_total is not None and p_total is not None:
                    if abs((p_total - r_total) - d) > tolerance_km:
                        continue  # another re-profiling interval
                pm = p_since
            elif r_total is not None and p_total is not None:
                d = p_total - r_total
                pm = p_total
            else:
                continue  # no common mileage measure
            if abs(d) > tolerance_km:
                continue
            if best is None or (abs(d), pm) < (abs(best[0]), best[1]):
                best = (d, pm, p)
        if best is not None:
            out.append(Pair(recording=rec, profile=best[2], wheel=key, delta_km=float(best[0])))
    return out


def left_right(
    levels: Mapping[tuple, Mapping[int, float]], *, orders: Iterable[int] | None = None,
    ci_level: float = 0.95,
) -> dict[int, Correlation]:  # fmt: skip
    """Left-vs-right correlation of order levels across wheelsets.

    Parameters
    ----------
    levels : mapping
        ``{(trainset, car, axle, side): {order: level_db}}`` (side ``L``/``R``).
    orders : iterable of int, optional
        Orders to correlate (default: every order present on both wheels of ≥ 3 axles).

    Returns
    -------
    dict
        ``{order: Correlation}`` with x = left level, y = right level over the axles that
        have both; orders with fewer than 3 axles are left out unless asked for explicitly
        (then :class:`InsufficientData` is raised).
    """
    sides: dict[tuple, dict[str, Mapping[int, float]]] = {}
    for key, lv in levels.items():
        if len(key) != 4:
            raise InvalidParameter(
                f"wheel key {key!r} is not (trainset, car, axle, side)", field="levels"
            )
        side = str(key[3]).strip().upper()
        if side not in ("L", "R"):
            raise InvalidParameter(f"side {key[3]!r} is not L or R", field="side")
        sides.setdefault(tuple(str(k) for k in key[:3]), {})[side] = lv
    both = [d for d in sides.values() if "L" in d and "R" in d]
    explicit = orders is not None
    if orders is None:
        found: set[int] = set()
        for d in both:
            found |= set(d["L"]) & set(d["R"])
        orders = sorted(found)
    out = {}
    for n in orders:
        xs = [d["L"][n] for d in both if n in d["L"] and n in d["R"]]
        ys = [d["R"][n] for d in both if n in d["L"] and n in d["R"]]
        if len(xs) < MIN_PAIRS and not explicit:
            continue
        out[int(n)] = correlate(xs, ys, ci_level=ci_level)
    return out

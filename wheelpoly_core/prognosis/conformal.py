"""Conformal band of a forecast: the quantiles of held-out forecast errors, per horizon.

Nonconformity score (docs/decisions/prognosis_shapes.md)
--------------------------------------------------------
A held-out forecast (:func:`~wheelpoly_core.prognosis.model_choice.skill_records`: the shapes
fitted on a wheel's first profiles, the band maximum predicted at a later profile h km ahead)
has the error e = L_measured − L_predicted [dB].  Its score is the error scaled by the horizon,

.. math:: s = \\frac{|e|}{1 + h/H_0}, \\qquad H_0 = 10\\,000\\ \\text{km}

(locally weighted split conformal prediction, Lei et al. 2018: the measurement noise dominates
at short horizons, the growth-rate error grows with h).  For a two-sided band of nominal
coverage 1 − 2r (r the risk level) the half-width at distance d is

.. math:: w(d) = \\hat q_b\\,(1 + d/H_0), \\qquad
          \\hat q_b = s_{(\\lceil (n_b+1)(1-2r) \\rceil)}

the ⌈(n+1)(1 − 2r)⌉-th smallest of the n_b scores of horizon bucket b ∋ d (buckets 0–20 000,
20 000–50 000, 50 000–100 000 km and beyond), the finite-sample conformal quantile [1].  A
bucket with fewer than :data:`MIN_BUCKET_SCORES` scores uses the quantile of all scores; the
half-width is made non-decreasing over the buckets, and beyond the longest horizon held out it
is extrapolated by the same (1 + d/H₀) — an assumption, not a measurement.  The band's
**verified distance** D_v is where that assumption begins: the distance out to which at least
:data:`MIN_BUCKET_SCORES` held-out forecasts were scored (the 20th longest held-out horizon;
the shortest of them with fewer), so that a statement resting on the band beyond D_v — "no
alarm within the horizon" above all — is an extrapolation, and the forecast says so
(:mod:`~wheelpoly_core.prognosis.recommendation`).  With fewer scores
than the quantile needs (n < (1 − 2r)/(2r), 9 for a 90 % band) there is no conformal band and
the forecast keeps its model band (and says so); fewer than :data:`MIN_SCORES` (10) never make
one, so that the band's source does not change with the risk level.

Exchangeability of the scores across a fleet's wheels is the assumption that makes the
coverage hold; held-out forecasts of one wheel at several origins are not independent, so the
guarantee is approximate (measured by the backtest, not assumed).

.. [1] Lei J., G'Sell M., Rinaldo A., Tibshirani R. J., Wasserman L. (2018), Distribution-free
   predictive inference for regression. J. Amer. Statist. Assoc. 113, 1094–1111.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "BUCKET_EDGES_KM",
    "HORIZON_SCALE_KM",
    "MIN_BUCKET_SCORES",
    "MIN_SCORES",
    "ConformalBand",
    "conformal_band",
    "conformal_quantile",
    "scale",
    "verified_distance_km",
]

#: H₀ of the score's horizon scaling [km].
HORIZON_SCALE_KM = 10_000.0
#: Upper edges of the horizon buckets [km] (the last bucket is open).
BUCKET_EDGES_KM = (20_000.0, 50_000.0, 100_000.0)
#: Fewest scores of a bucket for its own quantile (else the quantile of all scores).
MIN_BUCKET_SCORES = 20
#: Fewest scores for any conformal band (whatever the coverage, so that the band's source
#: does not change with the risk level; a 90 % band needs 9).
MIN_SCORES = 10


def scale(h_km) -> np.ndarray:
    """1 + h/H₀."""
    return 1.0 + np.asarray(h_km, dtype=float) / HORIZON_SCALE_KM


def conformal_quantile(scores, coverage: float) -> float | None:
    """The ⌈(n+1)·coverage⌉-th smallest score (None when that exceeds n)."""
    s = np.sort(np.asarray(scores, dtype=float)[np.isfinite(scores)])
    k = math.ceil((s.size + 1) * coverage - 1e-12)
    if s.size == 0 or k > s.size:
        return None
    return float(s[max(k, 1) - 1])


@dataclass(frozen=True)
class ConformalBand:
    """Per-bucket score quantiles of one coverage (module docstring)."""

    coverage: float
    quantile: tuple[float, ...]  # per bucket, non-decreasing
    n_scores: tuple[int, ...]  # per bucket
    source: str  # "wheel", "wheel+fleet" or "fleet"
    verified_km: float | None = None  # D_v [km] (module docstring)

    def half_width(self, d_km) -> np.ndarray:
        """w(d) [dB] at distances d [km] from the forecast start."""
        d = np.asarray(d_km, dtype=float)
        b = np.searchsorted(np.asarray(BUCKET_EDGES_KM), d, side="left")
        return np.asarray(self.quantile)[b] * scale(d)

    def to_dict(self) -> dict[str, Any]:
        return {
            "coverage": self.coverage,
            "bucket_upper_km": [*BUCKET_EDGES_KM, None],
            "score_quantile": list(self.quantile),
            "n_scores": list(self.n_scores),
            "source": self.source,
            "verified_km": self.verified_km,
            "score": "|e| / (1 + h / 10000 km), e = measured - predicted band maximum [dB]",
        }


def conformal_band(horizon_km, error_db, coverage: float, *, source: str = "wheel"):
    """The :class:`ConformalBand` of held-out errors *error_db* [dB] at horizons *horizon_km*
    [km] for a two-sided *coverage* (None with too few scores)."""
    h = np.asarray(horizon_km, dtype=float)
    e = np.asarray(error_db, dtype=float)
    ok = np.isfinite(h) & np.isfinite(e) & (h > 0)
    h, e = h[ok], e[ok]
    s = np.abs(e) / scale(h)
    pooled = conformal_quantile(s, coverage) if s.size >= MIN_SCORES else None
    if pooled is None:
        return None
    bucket = np.searchsorted(np.asarray(BUCKET_EDGES_KM), h, side="left")
    qs, ns = [], []
    for b in range(len(BUCKET_EDGES_KM) + 1):
        sb = s[bucket == b]
        q = conformal_quantile(sb, coverage) if sb.size >= MIN_BUCKET_SCORES else None
        qs.append(pooled if q is None else q)
        ns.append(int(sb.size))
    qs = np.maximum.accumulate(np.asarray(qs))
    return ConformalBand(float(coverage), tuple(float(v) for v in qs), tuple(ns), source,
                         verified_distance_km(h))  # fmt: skip


def verified_distance_km(horizon_km) -> float | None:
    """D_v [km]: the :data:`MIN_BUCKET_SCORES`-th longest of the held-out horizons
    *horizon_km* (the shortest when there are fewer; None when there are none)."""
    h = np.sort(np.asarray(horizon_km, dtype=float))[::-1]
    if h.size == 0:
        return None
    return float(h[min(MIN_BUCKET_SCORES, h.size) - 1])

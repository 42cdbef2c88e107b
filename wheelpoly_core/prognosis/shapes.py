"""Growth shapes fitted to a measured level history (one quantity versus distance).

- :func:`fit_empirical_law`: the source study's law RM_dB(d) = α·β^d (d in Mm), non-linear
  least squares on RM_dB started from the log-linear fit, with r² = 1 − SS_res/SS_tot on
  RM_dB.  The source study reports α = 0.312, β = 1.167, r² ≈ 0.99 for its simulated
  rear-left wheel.
- :func:`fit_order_shapes`: per-order growth shapes of a band of orders, each fitted by least
  squares to the levels L_kj [dB re 1 µm] at the distances x_k [Mm] of a history and returned
  as the level change Δ_j(u) from the last fitted profile (u = x − x_K ≥ 0, in Mm), the form
  the forecast adds to the latest measured level (docs/decisions/prognosis_shapes.md):

  ========== ======================================= ====================================
  shape      law of order j                          Δ_j(u)
  ========== ======================================= ====================================
  rate       L = c + r·x (own rate per order)        r·u
  quadratic  L = c₀ + c₁X + c₂X², X = x − x_K        c₁u + c₂u², held at the vertex
             (≥ 3 profiles)                          −c₁/(2c₂) when c₂ < 0 (saturation)
  rm_law     L = α·β^x (the study's law per order;   α β^{x_K}(β^u − 1); orders with a level
             ln L = ln α + x ln β, weights L²)       ≤ 1 dB fall back to ``rate``
  linear_um  A = a + v·x, A = 10^{L/20} [µm rms]     20 log₁₀(A(x_K+u)/A(x_K)), A floored at
                                                     10⁻³ µm (decay flattens in dB)
  recent     the line through the last two profiles  r_K·u, r_K = (L_K − L_{K−1}) /
             (the depot's spreadsheet, per order;    (x_K − x_{K−1}); the earlier ones
             profiles < 100 km apart are one         do not count (a group: the least-
             group of repeat measurements)           squares line of the last two groups)
  ========== ======================================= ====================================

  Every exponent is capped so that no Δ overflows (levels are capped at 200 dB later).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from wheelpoly_core.errors import InsufficientData

__all__ = [
    "FITTED_SHAPES",
    "EmpiricalLaw",
    "ShapeFits",
    "fit_empirical_law",
    "fit_order_shapes",
    "fit_prefix_shapes",
    "min_points",
]

#: The fitted per-order shapes of :func:`fit_order_shapes` (the physics shape is the
#: calibration's, :mod:`wheelpoly_core.prognosis.model_choice`).
FITTED_SHAPES = ("rate", "quadratic", "rm_law", "linear_um", "recent")
_MIN_POINTS = {"rate": 2, "quadratic": 3, "rm_law": 2, "linear_um": 2, "recent": 2}
#: Largest level change any fitted shape predicts [dB] (keeps absurd extrapolations finite).
_MAX_DELTA_DB = 400.0
_MIN_RM_LEVEL_DB = 1.0
_MIN_AMPLITUDE_UM = 1e-3
#: Profiles closer than this [km] are repeat measurements of one state for the ``recent``
#: shape (one depot visit: a wheel measured again before it left; a high-speed set runs
#: ~1 000–1 500 km a day, measuring intervals are 10 000–20 000 km).
REPEAT_KM = 100.0


@dataclass(frozen=True)
class EmpiricalLaw:
    """RM_dB(d) = α·β^d, d in Mm (10³ km); ``r_squared`` on RM_dB."""

    alpha: float
    beta: float
    r_squared: float
    n: int
    alpha_stderr: float
    beta_stderr: float

    def predict(self, distance_mm) -> np.ndarray:
        """RM_dB at distances [Mm]."""
        return self.alpha * self.beta ** np.asarray(distance_mm, dtype=float)

    def to_dict(self) -> dict[str, Any]:
        return {
            "alpha": self.alpha,
            "beta": self.beta,
            "r_squared": self.r_squared,
            "n": self.n,
            "alpha_stderr": self.alpha_stderr,
            "beta_stderr": self.beta_stderr,
            "law": "RM_dB(d) = alpha * beta**d, d in Mm",
        }


def fit_empirical_law(distance_mm: Sequence[float], rm_db: Sequence[float]) -> EmpiricalLaw:
    """Fit RM_dB(d) = α·β^d to a growth history (module docstring).

    Parameters
    ----------
    distance_mm : sequence of float
        Distance [Mm = 10³ km] (since re-profiling, or simulated).
    rm_db : sequence of float
        The roughness measure [dB] at those distances (e.g. the dominant order's level).

    Raises
    ------
    InsufficientData
        Fewer than 3 points, or fewer than 2 positive values to start from.
    """
    from scipy.optimize import curve_fit

    d = np.asarray(distance_mm, dtype=float)
    y = np.asarray(rm_db, dtype=float)
    ok = np.isfinite(d) & np.isfinite(y)
    d, y = d[ok], y[ok]
    if d.size < 3:
        raise InsufficientData(f"{d.size} point(s); the law needs at least 3", field="rm_db")
    pos = y > 0
    if pos.sum() < 2 or np.ptp(d[pos]) == 0:
        raise InsufficientData("fewer than 2 positive values at distinct distances", field="rm_db")
    slope, icpt = np.polyfit(d[pos], np.log(y[pos]), 1)
    p0 = (math.exp(icpt), math.exp(slope))
    try:
        popt, pcov = curve_fit(
            lambda x, a, b: a * np.power(b, x), d, y, p0=p0, bounds=([-np.inf, 1e-9], np.inf),
            maxfev=20_000,
        )  # fmt: skip
    except RuntimeError as exc:  # no convergence
        raise InsufficientData(f"the law did not converge: {exc}", field="rm_db") from None
    a, b = (float(v) for v in popt)
    res = y - a * b**d
    ss_tot = float(((y - y.mean()) ** 2).sum())
    r2 = 1.0 - float((res**2).sum()) / ss_tot if ss_tot > 0 else float("nan")
    err = np.sqrt(np.clip(np.diag(pcov), 0, np.inf)) if np.all(np.isfinite(pcov)) else [np.nan] * 2
    return EmpiricalLaw(a, b, r2, int(d.size), float(err[0]), float(err[1]))


def min_points(shape: str) -> int:
    """Fewest profiles a shape needs (physics 1, the quadratic 3, the others 2)."""
    return _MIN_POINTS.get(shape, 1)


def _line(x: np.ndarray, y: np.ndarray, w: np.ndarray | None = None):
    """Per-column weighted least-squares line y = c + s·x: (c, s), each (J,); x (K,), y (K, J)."""
    w = np.ones_like(y) if w is None else w
    sw = w.sum(axis=0)
    xm = (w * x[:, None]).sum(axis=0) / sw
    ym = (w * y).sum(axis=0) / sw
    dx = x[:, None] - xm
    sxx = (w * dx**2).sum(axis=0)
    slope = np.where(sxx > 0, (w * dx * (y - ym)).sum(axis=0) / np.where(sxx > 0, sxx, 1), 0.0)
    return ym - slope * xm, slope


def _shape_lines(x: np.ndarray, y: np.ndarray, names) -> dict[str, tuple]:
    """The least-squares lines of :func:`fit_order_shapes`: ``rate`` (the levels), and of
    *names*, ``rm_law`` (ln L weighted by L²) and ``linear_um`` (the amplitudes, no
    overflow), each (c, s) of (J,). With two or more orders in one :func:`_line` of their
    columns side by side (the unweighted ones weighted by ones: the same sums, column by
    column); a single order's lines one by one (a one-column sum is reduced in another
    order by numpy, so stacking would change its last bits)."""
    cols: dict[str, tuple] = {"rate": (y, None)}
    if "rm_law" in names:
        cols["rm_law"] = (np.log(np.maximum(y, _MIN_RM_LEVEL_DB)), y**2)
    if "linear_um" in names:
        cols["linear_um"] = (10.0 ** (np.minimum(y, _MAX_DELTA_DB) / 20.0), None)  # no overflow
    j = y.shape[1]
    if j < 2 or len(cols) == 1:
        return {s: _line(x, v, w) for s, (v, w) in cols.items()}
    ones = np.ones_like(y)
    c, sl = _line(x, np.hstack([v for v, _ in cols.values()]),
                  np.hstack([ones if w is None else w for _, w in cols.values()]))  # fmt: skip
    return {s: (c[i * j : (i + 1) * j], sl[i * j : (i + 1) * j]) for i, s in enumerate(cols)}


def fit_order_shapes(distance_km, level_db, shapes=FITTED_SHAPES):
    """Fit each shape of *shapes* to every order's levels (module docstring).

    Parameters
    ----------
    distance_km : sequence of float, (K,)
        Mileage since re-profiling of each profile [km], increasing.
    level_db : ndarray, (K, J)
        Level of each order [dB re 1 µm] (finite).
    shapes : sequence of str
        Some of :data:`FITTED_SHAPES`; a shape needing more profiles than K is left out.

    Returns
    -------
    dict shape → callable u_km (P,) → Δ (P, J) [dB]
        The level change from the last profile at u_km ≥ 0 km beyond it.
    """
    x = np.asarray(distance_km, dtype=float) / 1e3
    y = np.asarray(level_db, dtype=float)
    k = x.size
    if y.ndim != 2 or y.shape[0] != k or not np.isfinite(y).all():
        raise InsufficientData("levels must be finite, (K, J)", field="level_db")
    flat = bool(x.max() - x.min() == 0)  # one distance: no shape (np.ptp's number)
    lines = _shape_lines(x, y, [s for s in ("rm_law", "linear_um")
                                if s in shapes and k >= _MIN_POINTS[s] and not flat])  # fmt: skip
    return _fit_shapes(x, y, shapes, lines, flat)


def fit_prefix_shapes(distance_km, level_db, lengths, shapes=FITTED_SHAPES) -> list:
    """``[fit_order_shapes(distance_km[:t], level_db[:t], shapes) for t in lengths]`` (the
    held-out origins of ``model_choice.skill_records``; t ≥ 2), the least-squares lines of
    :func:`_shape_lines` of every prefix in one (T, K, 3J) pass: the columns (levels,
    ln L, amplitudes) and weights of the whole history once, the rows beyond a prefix
    weighted 0 (its sums over the profiles add ±0.0 after its own rows, in the same order:
    the same lines); the rest of each fit prefix by prefix. Anything else (one order, not
    both ``rm_law`` and ``linear_um``, a non-finite level, a prefix of one profile) prefix
    by prefix through :func:`fit_order_shapes`."""
    x = np.asarray(distance_km, dtype=float) / 1e3
    y = np.asarray(level_db, dtype=float)
    lengths = [int(t) for t in lengths]
    if (
        y.ndim != 2
        or y.shape[0] != x.size
        or y.shape[1] < 2
        or not ("rm_law" in shapes and "linear_um" in shapes)
        or not lengths
        or min(lengths) < 2
        or not np.isfinite(y).all()
    ):
        d = np.asarray(distance_km, dtype=float)
        return [fit_order_shapes(d[:t], y[:t], shapes) for t in lengths]
    k, j = y.shape
    ones = np.ones_like(y)  # _shape_lines' columns and weights, side by side
    v = np.hstack([y, np.log(np.maximum(y, _MIN_RM_LEVEL_DB)),
                   10.0 ** (np.minimum(y, _MAX_DELTA_DB) / 20.0)])  # fmt: skip
    real = (np.arange(k)[None, :] < np.asarray(lengths)[:, None])[:, :, None]
    w = np.where(real, np.hstack([ones, y**2, ones]), 0.0)  # (T, K, 3J)
    # _line's sums, every prefix at once
    sw = w.sum(axis=1)
    xm = (w * x[:, None]).sum(axis=1) / sw
    ym = (w * v).sum(axis=1) / sw
    dx = x[:, None] - xm[:, None, :]
    sxx = (w * dx**2).sum(axis=1)
    num = (w * dx * (v - ym[:, None, :])).sum(axis=1)
    slope = np.where(sxx > 0, num / np.where(sxx > 0, sxx, 1), 0.0)
    icpt = ym - slope * xm
    recent = _recent_slopes(x, y, lengths) if "recent" in shapes else [None] * len(lengths)
    out = []
    for i, t in enumerate(lengths):
        xt = x[:t]
        flat = bool(xt.max() - xt.min() == 0)
        lines = {s: (icpt[i, m * j : (m + 1) * j], slope[i, m * j : (m + 1) * j])
                 for m, s in enumerate(("rate", "rm_law", "linear_um"))}  # fmt: skip
        lines["recent"] = recent[i]
        out.append(_fit_shapes(xt, y[:t], shapes, lines, flat))
    return out


def _recent_slopes(x: np.ndarray, y: np.ndarray, lengths) -> list:
    """``_line(x[w], y[w])[1]`` of each prefix's last two groups w (:func:`_last_two_groups`;
    None where it has one group), every prefix in one (T, K, J) pass: each sum's terms of
    the rows outside a prefix's window are −0.0, the identity of IEEE addition (v + −0.0 =
    v for every v, +0.0 included), added in the rows' order: the same sums (_line's weights
    are ones: w·v is v)."""
    wins = [_last_two_groups(x[:t]) for t in lengths]
    if all(w is None for w in wins):
        return [None] * len(lengths)
    k = x.size
    first = np.array([k if w is None else int(w[0]) for w in wins])
    last = np.array([0 if w is None else int(w[-1]) + 1 for w in wins])
    rows = np.arange(k)[None, :]
    win = ((rows >= first[:, None]) & (rows < last[:, None]))[:, :, None]  # (T, K, 1)
    yy = np.broadcast_to(y, (len(lengths), *y.shape))
    xx = np.broadcast_to(x[None, :, None], yy.shape)
    with np.errstate(invalid="ignore", divide="ignore"):  # (the prefixes of one group)
        sw = np.where(win, 1.0, -0.0).sum(axis=1)
        xm = np.where(win, xx, -0.0).sum(axis=1) / sw
        ym = np.where(win, yy, -0.0).sum(axis=1) / sw
        dx = x[None, :, None] - xm[:, None, :]
        sxx = np.where(win, dx**2, -0.0).sum(axis=1)
        num = np.where(win, dx * (yy - ym[:, None, :]), -0.0).sum(axis=1)
        slope = np.where(sxx > 0, num / np.where(sxx > 0, sxx, 1), 0.0)
    return [None if w is None else slope[i] for i, w in enumerate(wins)]


def _fit_shapes(x, y, shapes, lines, flat: bool):
    """:func:`fit_order_shapes` from its lines (x [Mm] (K,), levels (K, J))."""
    k = x.size
    xk = float(x[-1])
    out = ShapeFits()
    rate = lines["rate"][1]
    # each shape a law of uu = u/10³ as a column (P, 1) [Mm], clipped by ShapeFits (its
    # callables, :meth:`ShapeFits.at`) or by its caller (:meth:`ShapeFits.raw`): several at
    # one u with uu computed once and one clip for all (a crossing search evaluates all at
    # each probe)
    for name in shapes:
        if k < _MIN_POINTS[name] or flat:
            continue
        if name == "rate":
            out.add(name, _law_rate, rate)
        elif name == "quadratic":
            c2, c1, _ = _polyfit2(x - xk, y) if k > 3 else _exact_quadratic(x - xk, y)
            vertex = np.where(c2 < 0, -c1 / np.where(c2 < 0, 2 * c2, 1.0), np.inf)
            vertex = np.where(vertex > 0, vertex, np.inf)
            out.add(name, _law_quadratic, c1, c2, vertex)
        elif name == "rm_law":
            ok = np.all(y > _MIN_RM_LEVEL_DB, axis=0)
            ln_a, ln_b = lines["rm_law"]
            now = np.exp(np.minimum(ln_a + ln_b * xk, _LN_MAX_DELTA))
            out.add(name, _law_rm, ok, ln_a, ln_b, now, rate, xk)
        elif name == "linear_um":
            a0, v = lines["linear_um"]
            now = np.maximum(a0 + v * xk, _MIN_AMPLITUDE_UM)
            out.add(name, _law_linear_um, a0, v, now, xk)
        elif name == "recent":
            if "recent" in lines:  # (fit_prefix_shapes': every prefix's together)
                r_last = lines["recent"]
                if r_last is None:
                    continue
            else:
                last2 = _last_two_groups(x)
                if last2 is None:
                    continue
                r_last = _line(x[last2], y[last2])[1]
            out.add(name, _law_rate, r_last)
    return out


_LN_MAX_DELTA = math.log(_MAX_DELTA_DB)


# The laws of :func:`fit_order_shapes` (module docstring), Δ before the clip to ±400 dB, of
# uu = u/10³ [Mm] as a column (P, 1) and the fitted parameters: arrays (J,) and the last
# fitted distance x_K [Mm] as a float — or, all of them, arrays (P, J) and (P, 1) of each
# row's own (:meth:`ShapeFits.params`: the held-out origins of ``model_choice.skill_records``
# evaluated in one pass). Elementwise, so the same numbers either way.


def _law_rate(uu, r):
    """r·u (``rate``, ``recent``)."""
    return uu * r


def _law_quadratic(uu, c1, c2, vertex):
    """c₁u + c₂u², u held at the vertex."""
    uu = np.minimum(uu, vertex)
    return c1 * uu + c2 * uu**2


def _law_rm(uu, ok, ln_a, ln_b, now, rate, xk):
    """α β^{x_K}(β^u − 1) = exp(ln α + (x_K + u) ln β) − now (exponent capped at ln 400),
    ``rate``·u where not ``ok`` (a level ≤ 1 dB)."""
    law = np.exp(np.minimum(ln_a + ln_b * (xk + uu), _LN_MAX_DELTA)) - now
    return np.where(ok, law, rate * uu)


def _law_linear_um(uu, a0, v, now, xk):
    """20 log₁₀(A(x_K + u)/A(x_K)), A = a₀ + v·x floored at 10⁻³ µm."""
    a = np.maximum(a0 + v * (xk + uu), _MIN_AMPLITUDE_UM)
    return 20.0 * np.log10(a / now)


def _column_mm(u_km) -> np.ndarray:
    """u [km] (P,) as the column uu = u/10³ (P, 1) [Mm] the shape laws are written in (the
    same quotients as ``np.multiply.outer(u / 1e3, r)`` forms)."""
    return np.asarray(u_km, dtype=float)[:, None] / 1e3


class ShapeFits(dict):
    """dict shape → callable u_km (P,) → Δ (P, J) [dB] (what :func:`fit_order_shapes`
    returns), and :meth:`at`: several shapes at one u, its column uu computed once.

    ``laws``: each shape's law of the column uu = u/10³ (P, 1) [Mm], *before* the clip to
    ±400 dB (a fresh array); the callables and :meth:`at` clip it (:func:`_clip_delta`),
    :meth:`raw` leaves it to the caller, which clips several shapes' values at once
    (``model_choice.ShapeDeltas.stacked``: the same values, one clip instead of one per
    shape)."""

    def __init__(self):
        super().__init__()
        self.laws: dict[str, Any] = {}
        #: shape → (law, its parameters): ``laws[s](uu)`` is ``law(uu, *parameters)``
        self.params: dict[str, tuple] = {}

    def add(self, name: str, law, *params) -> None:
        self.params[name] = (law, params)
        self.laws[name] = fn = lambda uu, law=law, params=params: law(uu, *params)
        self[name] = lambda u, fn=fn: _clip_delta(fn(_column_mm(u)))

    def at(self, u_km, names) -> list[np.ndarray]:
        """[Δ_s(u) for s in names], each a fresh array."""
        uu = _column_mm(u_km)
        return [_clip_delta(self.laws[s](uu)) for s in names]

    def raw(self, uu: np.ndarray, names) -> list[np.ndarray]:
        """The laws of *names* at the column *uu* (:func:`_column_mm`), not clipped."""
        return [self.laws[s](uu) for s in names]


def _clip_delta(v: np.ndarray) -> np.ndarray:
    """``np.clip(v, −400, 400)`` [dB] in place on the fresh float array *v* (the same values,
    NaN kept), without np.clip's dispatch: the shapes are evaluated at every probe of a
    forecast's crossing searches."""
    np.maximum(v, -_MAX_DELTA_DB, out=v)
    return np.minimum(v, _MAX_DELTA_DB, out=v)


def _last_two_groups(x_mm: np.ndarray) -> np.ndarray | None:
    """Indices of the profiles of the last two measurement groups, or None when there is
    one group. A group is a run of profiles less than :data:`REPEAT_KM` apart: repeat
    measurements of one state (a re-measured wheel the same day), whose level difference is
    measurement noise, not growth — the line through two profiles 1 km apart would turn
    0.5 dB of repeatability into 500 dB per 1 000 km."""
    # the same differences and products as ``np.diff(x_mm) * 1e3 >= REPEAT_KM``, on Python
    # floats (a history has a few dozen profiles: numpy's per-call cost was most of it)
    xs = x_mm.tolist()
    starts = [i + 1 for i in range(len(xs) - 1) if (xs[i + 1] - xs[i]) * 1e3 >= REPEAT_KM]
    if not starts:  # (first profile of every group but the first)
        return None
    first = 0 if len(starts) == 1 else starts[-2]
    return np.arange(first, len(xs))


def _polyfit2(x: np.ndarray, y: np.ndarray):
    """``np.polyfit(x, y, 2)`` of the columns of *y* (K > 3): the same scaled Vandermonde
    least squares (columns scaled to unit norm, ``lstsq`` with rcond = K·ε, the scale
    divided out), so the same numbers, without polyfit's argument checks and its rank
    warning (a degenerate quadratic is not an error: the fit is used as it comes)."""
    lhs = np.vander(x, 3)
    scale = np.sqrt((lhs * lhs).sum(axis=0))
    lhs /= scale
    c = np.linalg.lstsq(lhs, y + 0.0, x.size * _EPS)[0]  # (+ 0.0: polyfit's −0 → +0)
    return (c.T / scale).T


_EPS = float(np.finfo(float).eps)


def _exact_quadratic(x: np.ndarray, y: np.ndarray):
    """(c₂, c₁, c₀) of the parabola through three points per column (polyfit without the
    rank warning of an exactly determined fit)."""
    v = np.vander(x, 3)
    return np.linalg.solve(v, y)

"""A per-order model error in the growth calibration (issue 14, item 7).

The calibration (:mod:`wheelpoly_core.prognosis.calibration`) fits one growth multiplier m
per wheel, L_j(d) = c_j + m·g_j·d over the band orders j.  Where the growth source gets the
*shape* of the spectrum wrong (e.g. a trailer car's duty-cycle screening, ≈ 0 with changing
sign, −0.005 dB per 1 000 km exactly at the order that grows), the one order that carries the
weight sets m (m ≈ −41) and every other order is forecast at m times its modelled rate.  Here
each order's rate has its own error about the model (a random-effects meta-regression through
the origin across the orders of one wheel [1]–[3]):

.. math:: b_j = r_j + \\varepsilon_j,\\quad r_j = m\\,g_j + \\delta_j,\\quad
          \\delta_j \\sim N(0, \\tau_o^2),\\ \\varepsilon_j \\sim N(0, v_j)

b_j [dB per 1 000 km] the order's own weighted least-squares slope of level on distance
(weights the additive-noise weights of the fit with the measured amplitudes, w = (a/8.686)²,
so it does not depend on m), v_j its variance by the sandwich formula with the wheel's noise
components, each level's variance capped at the variance of the level of an order that is
background noise alone (Rayleigh amplitude: var ln a = π²/24, i.e. (8.686·π/√24)² =
(5.57 dB)²; the additive-noise term 8.686·σ_a/a diverges there, and the level of such an
order cannot scatter more than that):

.. math:: v_j = \\frac{\\sum_k w_{kj}^2 (d_k-\\bar d_j)^2
                \\min(\\sigma_r^2 + (8.686\\,\\sigma_a/a_{kj})^2,\\ 8.686^2\\pi^2/24)}
               {\\left(\\sum_k w_{kj}(d_k-\\bar d_j)^2\\right)^2}

τ_o² by the DerSimonian–Laird moment estimator of a meta-regression with the one covariate g
and no intercept [2], [3] (p = 1 coefficient, u_j = 1/v_j):

.. math:: \\hat m_{FE} = \\frac{\\sum u_j g_j b_j}{\\sum u_j g_j^2},\\quad
          Q = \\sum u_j (b_j - \\hat m_{FE} g_j)^2,\\quad
          \\tau_o^2 = \\max\\!\\left(0,\\ \\frac{Q - (J - 1)}
          {\\sum u_j - \\sum u_j^2 g_j^2 / \\sum u_j g_j^2}\\right)

(for g_j ≡ 1 this is the DerSimonian–Laird estimator of the fleet prior).  With τ_o² > 0 the
multiplier is the random-effects estimate and each order's forecast rate the best linear
unbiased predictor (BLUP) of r_j [4]:

.. math:: m = \\frac{\\sum g_j b_j/(v_j+\\tau_o^2)}{\\sum g_j^2/(v_j+\\tau_o^2)},\\quad
          \\mathrm{var}\\,m = \\Big(\\sum \\frac{g_j^2}{v_j+\\tau_o^2}\\Big)^{-1},\\quad
          r_j = m g_j + \\lambda_j (b_j - m g_j),\\ \\lambda_j = \\frac{\\tau_o^2}{\\tau_o^2+v_j}

so an order the model gets wrong follows its own measured slope (λ_j → 1 where v_j ≪ τ_o²)
and cannot set m for the others, and the orders the history does not resolve (v_j ≫ τ_o²)
keep the model's rate m·g_j.  The variance of r_j (for the forecast band), m and δ_j
independent given the data: var r_j = (1 − λ_j)² g_j² var m + λ_j v_j.

τ_o² = 0 (Q ≤ J − 1: the orders agree with the model within their own scatter) leaves the
calibration as it was before this model, bit for bit: the one-multiplier fit's m̂ and its
sandwich standard error, every order at m̂·g_j (λ_j = 0).  τ_o² is estimated per wheel,
across its J band orders, not pooled over the fleet: which order the model gets wrong is a
property of the wheel's own polygon (the order that grows), and a wheel without a fleet (the
CLI) needs it too; J = 21 orders give 20 degrees of freedom.

Opt-in (``calibration.fit_wheel(order_error=True)``, ``wheelpoly forecast --order-error``):
on ``benchmarks/forecast_targets.py`` with the generic screening source it made the central
forecast and the recommendations later (late by > 20 %: 50 → 59 % central, 15 → 21 % at the
default risk, k = 3; docs/decisions/growth.md §5.1), so it is not the default.

References
----------
.. [1] DerSimonian R., Laird N. (1986), Meta-analysis in clinical trials. Controlled Clinical
   Trials 7, 177–188.
.. [2] Thompson S.G., Sharp S.J. (1999), Explaining heterogeneity in meta-analysis: a
   comparison of methods. Statistics in Medicine 18, 2693–2708 (the moment estimator of
   τ² in a meta-regression).
.. [3] Raudenbush S.W. (2009), Analyzing effect sizes: random-effects models. In Cooper H.,
   Hedges L.V., Valentine J.C. (eds.), The Handbook of Research Synthesis and Meta-Analysis,
   2nd ed., Russell Sage, 295–315 (τ² = (Q − (k − p)) / (tr W − tr[(X'WX)⁻¹X'W²X])).
.. [4] Robinson G.K. (1991), That BLUP is a good thing: the estimation of random effects.
   Statistical Science 6, 15–32.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "BACKGROUND_LEVEL_VAR_DB2",
    "OrderModel",
    "blup_rates",
    "dl_tau2",
    "fit_order_rates",
    "forecast_rates",
    "order_error_note",
    "order_model",
    "order_slopes",
    "random_effects_multiplier",
]

#: Variance [dB²] of the level of an order that is background noise alone: a Rayleigh
#: amplitude has var ln a = π²/24, times (20/ln 10)² (module docstring).
BACKGROUND_LEVEL_VAR_DB2 = (20.0 / math.log(10.0)) ** 2 * math.pi**2 / 24.0


def order_slopes(
    d_kkm: np.ndarray, level_db: np.ndarray, weight: np.ndarray, level_var_db2: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Each order's own weighted slope b_j and its sandwich variance v_j (module docstring).

    Parameters
    ----------
    d_kkm : ndarray, shape (K,)
        Distance of each profile [1 000 km].
    level_db : ndarray, shape (K, J)
        Measured levels [dB].
    weight : ndarray, shape (K, J)
        Working weights w_kj (> 0).
    level_var_db2 : ndarray, shape (K, J)
        Variance of each level [dB²].

    Returns
    -------
    (b, v) : ndarrays, shape (J,)
        [dB per 1 000 km] and [(dB per 1 000 km)²].
    """
    w = np.asarray(weight, dtype=float)
    d = np.asarray(d_kkm, dtype=float)[:, None]
    sw = w.sum(axis=0)
    dd = d - (w * d).sum(axis=0) / sw
    lbar = (w * level_db).sum(axis=0) / sw
    s = (w * dd**2).sum(axis=0)
    b = (w * dd * (level_db - lbar)).sum(axis=0) / s
    v = (w**2 * dd**2 * level_var_db2).sum(axis=0) / s**2
    return b, v


def dl_tau2(b, v, g) -> tuple[float, float, int, float]:
    """DerSimonian–Laird τ² of the meta-regression b_j = m g_j + δ_j + ε_j (no intercept).

    Returns
    -------
    (tau2, Q, df, m_fe)
        τ² [(dB per 1 000 km)²], Cochran's Q about the fixed-effect fit, its degrees of
        freedom J − 1, and the fixed-effect m̂_FE. Orders with v_j ≤ 0 or non-finite are
        left out; with fewer than 2 orders or no g_j ≠ 0, τ² = 0.
    """
    b, v, g = (np.asarray(x, dtype=float) for x in (b, v, g))
    ok = np.isfinite(b) & np.isfinite(v) & (v > 0) & np.isfinite(g)
    b, v, g = b[ok], v[ok], g[ok]
    u = 1.0 / v
    sgg = float((u * g * g).sum())
    if b.size < 2 or not sgg > 0:
        return 0.0, 0.0, max(int(b.size) - 1, 0), float("nan")
    m_fe = float((u * g * b).sum()) / sgg
    q = float((u * (b - m_fe * g) ** 2).sum())
    df = int(b.size) - 1
    c = float(u.sum()) - float((u * u * g * g).sum()) / sgg
    tau2 = max(0.0, (q - df) / c) if c > 0 else 0.0
    return tau2, q, df, m_fe


def random_effects_multiplier(b, v, g, tau2: float) -> tuple[float, float]:
    """(m, s.e. of m) of the random-effects meta-regression with τ² (module docstring)."""
    b, v, g = (np.asarray(x, dtype=float) for x in (b, v, g))
    w = 1.0 / (v + float(tau2))
    sgg = float((w * g * g).sum())
    return float((w * g * b).sum()) / sgg, math.sqrt(1.0 / sgg)


def blup_rates(m: float, g, b, v, tau2: float) -> tuple[np.ndarray, np.ndarray]:
    """(r_j, λ_j): each order's predicted rate m g_j + λ_j (b_j − m g_j) and its weight
    λ_j = τ²/(τ² + v_j) on the order's own slope (0 where τ² = 0: r_j = m g_j)."""
    g, b, v = (np.asarray(x, dtype=float) for x in (g, b, v))
    if tau2 <= 0.0:
        return m * g, np.zeros_like(g)
    lam = tau2 / (tau2 + v)
    return m * g + lam * (b - m * g), lam


@dataclass(frozen=True)
class OrderModel:
    """The per-order model error of one wheel (module docstring).

    Attributes
    ----------
    tau2 : float
        τ_o² [(dB per 1 000 km)²].
    q : float
        Cochran's Q of the fixed-effect fit; ``df`` its degrees of freedom.
    df : int
    multiplier, stderr : float
        Random-effects m and its standard error (meaningful where τ_o² > 0).
    slope, var : ndarray, shape (J,)
        b_j [dB per 1 000 km] and v_j.
    """

    tau2: float
    q: float
    df: int
    multiplier: float
    stderr: float
    slope: np.ndarray
    var: np.ndarray


def order_model(d_kkm, level_db, amplitude_um, g, noise_db: float, noise_um: float) -> OrderModel:
    """The :class:`OrderModel` of one wheel's history: own slopes with the measured-amplitude
    weights (a/8.686)², level variances σ_r² + (8.686 σ_a/a)² capped at
    :data:`BACKGROUND_LEVEL_VAR_DB2`, τ_o² by :func:`dl_tau2`, m by
    :func:`random_effects_multiplier` (module docstring)."""
    k = 20.0 / math.log(10.0)
    a = np.maximum(np.asarray(amplitude_um, dtype=float), 1e-6)
    q = (k / a) ** 2
    var = np.minimum(noise_db**2 + noise_um**2 * q, BACKGROUND_LEVEL_VAR_DB2)
    b, v = order_slopes(d_kkm, level_db, 1.0 / q, var)
    tau2, qs, df, m_fe = dl_tau2(b, v, g)
    m, se = random_effects_multiplier(b, v, g, tau2) if tau2 > 0 else (m_fe, float("nan"))
    return OrderModel(tau2, qs, df, m, se, b, v)


def fit_order_rates(fit, multiplier: float, g) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(r_j, λ_j, v_j) of the band orders of a ``WheelFit`` *fit* (or None) at the calibrated
    *multiplier* (the wheel's m, pooled with its fleet or not) and growth rates *g* (J,): the
    BLUP of :func:`blup_rates`; r = m·g and λ = v = 0 where τ_o = 0.

    Raises
    ------
    InvalidParameter
        *g* has not as many orders as the fit.
    """
    from wheelpoly_core.errors import InvalidParameter

    g = np.asarray(g, dtype=float)
    if fit is None or fit.order_tau <= 0.0 or fit.order_slope is None or fit.order_var is None:
        return multiplier * g, np.zeros_like(g), np.zeros_like(g)
    if len(fit.order_slope) != g.size:
        raise InvalidParameter(
            f"{g.size} growth rates for a fit of {len(fit.order_slope)} orders", field="band"
        )
    v = np.asarray(fit.order_var, dtype=float)
    r, lam = blup_rates(multiplier, g, fit.order_slope, v, fit.order_tau**2)
    return r, lam, v


def forecast_rates(calibration, g, band_idx, m_band, z: float):
    """(rate, up, down) of the forecast's orders 1 … n_max [dB per 1 000 km]: m·g_n and the
    multiplier's band (m^± − m)·g_n, *m_band* = (m_low, m, m_high); with a per-order model
    error (τ_o > 0) the band orders *band_idx* at their BLUP rates r_j
    (``Calibration.order_rates``), their band from var r_j = (1 − λ_j)² g_j² var m + λ_j v_j:
    √(((m^± − m)(1 − λ_j) g_j)² + z² λ_j v_j) (*z* the band's normal quantile)."""
    m_low, m, m_high = m_band
    rate, up, down = m * g, (m_high - m) * g, (m - m_low) * g
    r, lam, v = calibration.order_rates(g[band_idx])
    if np.any(lam > 0):
        gb = g[band_idx]
        own = z**2 * lam * v
        rate[band_idx] = r
        up[band_idx] = np.sqrt(((m_high - m) * (1.0 - lam) * gb) ** 2 + own)
        down[band_idx] = np.sqrt(((m - m_low) * (1.0 - lam) * gb) ** 2 + own)
    return rate, up, down


def order_error_note(calibration, first_order: int) -> list[str]:
    """The forecast's note on a per-order model error (none where τ_o = 0): τ_o and the band
    orders (numbered from *first_order*) that follow mostly their own slope (λ_j > 0.5)."""
    own = calibration.own
    if own is None or own.order_tau <= 0.0 or own.order_var is None:
        return []
    lam = own.order_tau**2 / (own.order_tau**2 + np.asarray(own.order_var, dtype=float))
    own_orders = [str(first_order + i) for i in np.flatnonzero(lam > 0.5)]
    return [
        f"the growth model's spectrum disagrees with this wheel's history order by order "
        f"(per-order model error τ_o = {own.order_tau:.3g} dB per 1000 km; one-multiplier fit "
        f"{own.common_multiplier:.3g}, random-effects {own.multiplier:.3g}): "
        f"{'order' if len(own_orders) == 1 else 'orders'} {', '.join(own_orders) or 'none'} "
        f"follow mostly their own measured slopes"
    ]

"""Calibration of polygon growth from measured histories, pooled over a fleet.

The growth model (docs/decisions/forecast.md): each order n of the radius deviation grows or decays
exponentially with distance, at the rate the growth source predicts (screening: the
linearised wear model, in dB per 1 000 km) times one **growth multiplier m** per wheel, the
factor the uncertain wear coefficient and everything else the model does not know scale it by:

.. math:: L_n(d) = c_n + m \\, g_n \\, d   \\quad \\text{(dB re 1 µm; d in 1 000 km)}

Own fit of one wheel (profiles k = 1 … K since its last re-profiling, band orders j)
-----------------------------------------------------------------------------------
Weighted least squares with a free intercept c_j per order and the common m.  The level of
a measured order scatters from profile to profile by two independent effects: an additive
amplitude noise of rms σ_a [µm] (background roughness, device noise), which gives
8.686·σ_a/a dB (first order, 20/ln 10 = 8.686), and a multiplicative repeatability σ_r [dB]
(where on the circle and on the tread the device ran):

.. math:: \\sigma_{L,kj}^2 = \\sigma_r^2 + (8.686\\,\\sigma_a / a_{kj})^2

Large (polygon) orders dominate the fit, orders at the noise floor hardly count.  With the
order-wise weighted means d̄_j, L̄_j:

.. math:: \\hat m = \\frac{\\sum_j g_j \\sum_k w_{kj}(d_k-\\bar d_j)(L_{kj}-\\bar L_j)}
                        {S},\\quad S = \\sum_j g_j^2 \\sum_k w_{kj}(d_k-\\bar d_j)^2

with the additive-noise weights w⁰ = (a/8.686)² (the large, recent amplitudes of a growing
order lead: the background floor bends the early levels of an order away from the exponential
law), a taken as the smaller of the fitted and the measured amplitude after a first pass with
the measured ones (twice), so neither a measured amplitude's own noise nor an order the growth
source gets wrong gains weight.  σ_r and σ_a are then estimated, from the orders that rise
above the background only (:func:`fit_wheel`), from the residuals e: e²/(1 − h)², h the
leverage of the point (w⁰/Σ_k w⁰ + w⁰ g² (d − d̄)²/S), is regressed on (1, (8.686/a)²) with
non-negative coefficients and weights 1/σ⁴ (var e² = 2σ⁴), iterated four times from σ_r = 0,
σ_a = 1 µm; and var(m̂) by the sandwich formula Σ_j g_j² Σ_k (w⁰_kj)² (d_k − d̄_j)² σ²_L,kj / S².
Misfit of the model (a growth that is not exponential, a background under the polygon) ends up
in σ_r and σ_a, so it widens the band instead of hiding.

Per-order model error (``order_error=True``, :mod:`~wheelpoly_core.prognosis.order_error`;
not the default, growth.md §5.1): each order's rate may
differ from m·g_j by δ_j ~ N(0, τ_o²), τ_o² by a DerSimonian–Laird moment estimator across the
wheel's band orders; where τ_o² > 0, ``multiplier`` is the random-effects m (weights
1/(v_j + τ_o²)) and each order is forecast at its BLUP rate (:meth:`Calibration.order_rates`), so
an order the growth source gets wrong follows its own slope and does not set m for the
others; where τ_o² = 0 the fit above is returned unchanged.

Fleet prior and pooling (empirical Bayes, stated)
-------------------------------------------------
The wheels of one fleet (trainset type) are exchangeable: m_i ~ N(μ, τ²).  From the own fits
(m̂_i, s_i²) of the wheels with ≥ 3 profiles, τ² by the DerSimonian–Laird moment estimator
and μ as the random-effects mean [1]:

.. math:: \\tau^2 = \\max\\!\\left(0, \\frac{Q-(k-1)}{\\sum w_i - \\sum w_i^2/\\sum w_i}\\right),
          \\ w_i = s_i^{-2},\\ Q = \\sum w_i(\\hat m_i-\\hat m_{FE})^2,\\quad
          \\mu = \\frac{\\sum \\hat m_i/(s_i^2+\\tau^2)}{\\sum 1/(s_i^2+\\tau^2)}

A wheel's calibrated multiplier is the normal posterior (shrinkage, [2]) with the prior
variance v = τ² + var(μ):

.. math:: m = (1-B)\\,\\hat m_i + B\\,\\mu,\\quad B = \\frac{s_i^2}{s_i^2+v},\\quad
          \\mathrm{var}\\,m = \\left(s_i^{-2}+v^{-1}\\right)^{-1}

so a wheel with few or noisy profiles (large s_i) leans on its fleet, a wheel with a long clear
history on its own (B → 0).  ``source`` says which: ``wheel`` (own history, pooled with the fleet
when there is one), ``fleet`` (fewer than 3 profiles: the prior alone) or ``default`` (no
history and no fleet: m = 1 with log10 m ~ N(0, 0.608²), i.e. a tenth to ten times the model at
5–95 % — "uncertain by an order of magnitude").

References
----------
.. [1] DerSimonian R., Laird N. (1986), Meta-analysis in clinical trials. Controlled Clinical
   Trials 7, 177–188.
.. [2] Efron B., Morris C. (1975), Data analysis using Stein's estimator and its
   generalizations. J. Amer. Statist. Assoc. 70, 311–319.
"""

from __future__ import annotations

import functools
import hashlib
import math
import threading
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from wheelpoly_core.errors import InsufficientData, InvalidParameter
from wheelpoly_core.prognosis.fleet_prior import FleetPrior, fleet_prior
from wheelpoly_core.prognosis.growth import growth_for
from wheelpoly_core.prognosis.history import WheelHistory, band_amplitudes
from wheelpoly_core.prognosis.order_error import order_model
from wheelpoly_core.statistics import median_of

__all__ = [
    "DB_PER_NEPER_AMPLITUDE",
    "DEFAULT_BAND",
    "DEFAULT_LOG10_SD",
    "DEFAULT_NOISE_DB",
    "DEFAULT_NOISE_UM",
    "MIN_PROFILES",
    "Calibration",
    "FleetPrior",
    "WheelFit",
    "calibrate",
    "calibrate_fleet",
    "default_calibration",
    "fit_history",
    "fit_wheel",
    "fleet_prior",
    "quantile_z",
]

#: 20/ln 10: dB per unit of ln(amplitude).
DB_PER_NEPER_AMPLITUDE = 20.0 / math.log(10.0)
#: Fewest profiles since re-profiling for an own fit.
MIN_PROFILES = 3
#: Default band (lower and upper quantile) of calibrations and forecasts.
DEFAULT_BAND = (0.05, 0.95)
#: log10 sd of the default multiplier: 10^(±1.645·0.608) = 0.1 … 10 at 5–95 %.
DEFAULT_LOG10_SD = 1.0 / 1.6448536269514722
#: Amplitude noise [µm] assumed without a history (profile-to-profile scatter of an order).
DEFAULT_NOISE_UM = 0.5
#: Repeatability [dB] assumed without a history (≈ 6 % in amplitude).
DEFAULT_NOISE_DB = 0.5
_FGLS_ITERATIONS = 4


def quantile_z(p: float) -> float:
    """Standard normal quantile Φ⁻¹(p) (cached: a forecast asks for the same few bands)."""
    return _quantile_z(float(p))


@functools.lru_cache(maxsize=256)
def _quantile_z(p: float) -> float:
    from scipy.stats import norm

    return float(norm.ppf(p))


def _check_band(band: tuple[float, float]) -> tuple[float, float]:
    lo, hi = float(band[0]), float(band[1])
    if not (0.0 < lo < 0.5 < hi < 1.0 and abs(lo + hi - 1.0) < 1e-9):
        raise InvalidParameter(
            f"band {band} must be symmetric quantiles (p, 1 − p) with 0 < p < 0.5", field="band"
        )
    return lo, hi


@dataclass(frozen=True)
class WheelFit:
    """Own fit of one wheel's growth multiplier (module docstring).

    Attributes
    ----------
    multiplier : float
        m̂ (dimensionless; 1 = the growth source as it is).
    stderr : float
        Standard error of m̂.
    noise_um : float
        σ_a, the additive amplitude scatter of an order about the fitted growth [µm].
    noise_db : float
        σ_r, the multiplicative (repeatability) scatter of a level [dB].
    n_profiles, n_orders, dof : int
    order_tau, order_slope, order_var, common_multiplier :
        With ``fit_wheel(order_error=True)``: τ_o [dB per 1 000 km] (0: ``multiplier`` and
        ``stderr`` the one-multiplier fit's; > 0: the random-effects m), each band order's b_j
        and v_j, and the one-multiplier m̂ (``order_error`` module); else 0 / None.
    """

    multiplier: float
    stderr: float
    noise_um: float
    noise_db: float
    n_profiles: int
    n_orders: int
    dof: int
    order_tau: float = 0.0
    order_slope: tuple[float, ...] | None = None
    order_var: tuple[float, ...] | None = None
    common_multiplier: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "multiplier": self.multiplier,
            "stderr": self.stderr,
            "noise_um": self.noise_um,
            "noise_db": self.noise_db,
            "n_profiles": self.n_profiles,
            "n_orders": self.n_orders,
            "dof": self.dof,
            "order_tau": self.order_tau,
            "order_slope": None if self.order_slope is None else list(self.order_slope),
            "order_var": None if self.order_var is None else list(self.order_var),
            "common_multiplier": self.common_multiplier,
        }


#: Fits by a digest of their inputs (:func:`fit_wheel` is pure): a wheel's held-out records
#: refit the prefixes of its history at every refresh (``model_choice.skill_records``), the
#: same prefixes its previous refresh fitted. Bounded (≈ 0.4 kB an entry), per process.
_FIT_CACHE: OrderedDict[bytes, WheelFit] = OrderedDict()
_FIT_CACHE_SIZE = 32_768
_fit_lock = threading.Lock()


def _fit_key(d: np.ndarray, a: np.ndarray, g: np.ndarray, params: tuple) -> bytes:
    h = hashlib.blake2b(digest_size=20)
    for x in (d, a, g):
        h.update(repr(x.shape).encode())
        h.update(np.ascontiguousarray(x).tobytes())
    h.update(repr(params).encode())
    return h.digest()


def fit_wheel(
    mileage_km: Sequence[float],
    amplitude_um: np.ndarray,
    growth_db_per_1000km: Sequence[float],
    *,
    min_profiles: int = MIN_PROFILES,
    min_signal_um: float = 1.0,
    signal_ratio: float = 3.0,
    order_error: bool = False,
) -> WheelFit:
    """Weighted least-squares growth multiplier of one wheel (module docstring); the fit of
    the same inputs is kept (a digest of the arrays' bytes and the parameters; failures are
    not kept) and returned again.

    Parameters
    ----------
    mileage_km : sequence of float, shape (K,)
        Mileage of each profile since the last re-profiling [km], increasing.
    amplitude_um : ndarray, shape (K, J)
        0-peak amplitude a_kj of each fitted order (the band orders) [µm].
    growth_db_per_1000km : sequence of float, shape (J,)
        Growth rate g_j of the same orders predicted by the growth source at m = 1
        [dB per 1 000 km].
    min_signal_um, signal_ratio : float
        Only orders that rise above the background somewhere in the history enter the
        estimate of the noise components: largest amplitude ≥ max(min_signal_um,
        signal_ratio × the median amplitude of all fitted orders and profiles) [µm] (at least
        the one largest order).  The level of an order that stays in the background roughness
        is log-Rayleigh distributed (down to −40 dB and below), which the level-noise model
        does not describe; such orders still enter m̂, with their small weights.
    order_error : bool
        Also fit the per-order model error (:mod:`~wheelpoly_core.prognosis.order_error`;
        off by default: measured worse on ``benchmarks/forecast_targets.py``, growth.md §5.1).

    Raises
    ------
    InsufficientData
        Fewer than *min_profiles* profiles, or no order with a predicted growth.
    InvalidParameter
        Shapes disagree, mileages not increasing, non-finite or negative values.
    """
    d = np.asarray(mileage_km, dtype=float)
    a = np.asarray(amplitude_um, dtype=float)
    g = np.asarray(growth_db_per_1000km, dtype=float)
    params = (int(min_profiles), float(min_signal_um), float(signal_ratio), bool(order_error))
    key = _fit_key(d, a, g, params)
    with _fit_lock:
        hit = _FIT_CACHE.get(key)
        if hit is not None:
            _FIT_CACHE.move_to_end(key)
            return hit
    fit = _fit_wheel(d, a, g, *params)
    with _fit_lock:
        _FIT_CACHE[key] = fit
        if len(_FIT_CACHE) > _FIT_CACHE_SIZE:
            _FIT_CACHE.popitem(last=False)
    return fit


def _fit_wheel(
    mileage_km: np.ndarray,
    amplitude_um: np.ndarray,
    g: np.ndarray,
    min_profiles: int,
    min_signal_um: float,
    signal_ratio: float,
    order_error: bool = False,
) -> WheelFit:
    """:func:`fit_wheel`, computed."""
    d = mileage_km / 1e3
    a = amplitude_um
    if a.ndim != 2 or a.shape[0] != d.shape[0] or a.shape[1] != g.shape[0]:
        raise InvalidParameter(
            f"amplitude_um has shape {a.shape}; expected ({d.shape[0]}, {g.shape[0]})",
            field="amplitude_um",
        )
    k, j = a.shape
    if k < min_profiles:
        raise InsufficientData(
            f"{k} profile(s) since re-profiling; an own fit needs at least {min_profiles}",
            field="profiles",
        )
    if not (np.all(np.isfinite(d)) and np.all(np.diff(d) > 0)):
        raise InvalidParameter("mileages must be finite and increasing", field="mileage_km")
    if not (np.all(np.isfinite(a)) and np.all(a >= 0) and np.all(np.isfinite(g))):
        raise InvalidParameter("amplitudes and growth rates must be finite", field="amplitude_um")
    a = np.maximum(a, 1e-6)
    peak = a.max(axis=0)
    keep = peak >= max(min_signal_um, signal_ratio * median_of(a))
    keep &= g != 0.0
    if not keep.any():
        keep = np.zeros(j, dtype=bool)
        keep[int(np.argmax(np.where(g != 0.0, peak, -1.0)))] = True
    lv = DB_PER_NEPER_AMPLITUDE * np.log(a / math.sqrt(2.0))
    q = (DB_PER_NEPER_AMPLITUDE / a) ** 2  # (8.686/a)²: level variance per µm² of σ_a²
    dof = k * j - j - 1
    if dof < 1:
        raise InsufficientData("too few profiles for the number of orders", field="profiles")
    # m̂ with the additive-noise weights (a/8.686)²: the large, recent amplitudes of a growing
    # order lead, where the exponential law holds best (the background floor bends the early
    # levels); its variance by the sandwich formula with the two estimated components
    w0 = 1.0 / q
    m, s0, e = _wls_multiplier(d, lv, g, w0)
    for _ in range(2):
        # weights from the fitted amplitudes, not the measured ones: a measured amplitude's
        # own noise would otherwise raise its weight with it (and bias m̂)
        # (the smaller of fitted and measured: an order the growth source gets wrong must not
        # gain weight from its own misfit)
        fitted = np.minimum(lv - e, lv)
        w0 = (np.sqrt(2.0) * np.exp(fitted / DB_PER_NEPER_AMPLITUDE) / DB_PER_NEPER_AMPLITUDE) ** 2
        m, s0, e = _wls_multiplier(d, lv, g, w0)
    var_r, var_a = 0.0, 1.0
    # leverage h of each point (per-order intercept + the common m): residuals of high-leverage
    # points understate their errors, e²/(1 − h)² restores them (jackknife-like, "HC3")
    sw = w0.sum(axis=0)
    dd = d[:, None] - (w0 * d[:, None]).sum(axis=0) / sw
    h = w0 / sw + w0 * g**2 * dd**2 / s0
    e2 = e**2 / np.clip(1.0 - h, 1e-3, None) ** 2
    # the design [1, q] of the kept orders' rows built once, reweighted at each iteration
    # (_variance_components' numbers: the same products and the same NNLS)
    e2k, qk = e2[:, keep], q[:, keep]
    design = np.column_stack([np.ones(e2k.size), qk.ravel()])
    e2f = e2k.ravel()
    for _ in range(_FGLS_ITERATIONS):
        wf = (1.0 / (var_r + var_a * qk)).ravel()
        var_r, var_a = _nnls_components(design * wf[:, None], e2f * wf)
    var_m = float((g**2 * (w0**2 * dd**2 * (var_r + var_a * q)).sum(axis=0)).sum()) / s0**2
    fit = WheelFit(m, math.sqrt(var_m), math.sqrt(var_a), math.sqrt(var_r), k, j, dof)
    if not order_error:
        return fit
    # the per-order model error (order_error): with τ_o² > 0 the random-effects m; with
    # τ_o² = 0 the one-multiplier fit as it is
    om = order_model(d, lv, a, g, math.sqrt(var_r), math.sqrt(var_a))
    m_cal, se = (om.multiplier, om.stderr) if om.tau2 > 0 else (m, math.sqrt(var_m))
    return WheelFit(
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


def _wls_multiplier(d, lv, g, w):
    """m̂, S and the residuals of the weighted fit with per-order intercepts (docstring)."""
    sw = w.sum(axis=0)
    dbar = (w * d[:, None]).sum(axis=0) / sw
    lbar = (w * lv).sum(axis=0) / sw
    dd = d[:, None] - dbar
    s = float((g**2 * (w * dd**2).sum(axis=0)).sum())
    if not s > 0:
        raise InsufficientData("no fitted order has a predicted growth", field="growth")
    m = float((g * (w * dd * (lv - lbar)).sum(axis=0)).sum()) / s
    return m, s, lv - lbar - m * g * dd


def _variance_components(e2, q, w) -> tuple[float, float]:
    """(σ_r², σ_a²) ≥ 0 from e² ≈ σ_r² + σ_a²·q, rows weighted by w (NNLS), with floors
    (0.01 dB)² and (0.01 µm)² so that no weight is infinite."""
    x = np.column_stack([np.ones(e2.size), q.ravel()]) * w.ravel()[:, None]
    return _nnls_components(x, e2.ravel() * w.ravel())


def _nnls_components(x, y) -> tuple[float, float]:
    """:func:`_variance_components` of its weighted design *x* and right-hand side *y*."""
    coef = _nnls(x, y)
    return max(float(coef[0]), 1e-4), max(float(coef[1]), 1e-4)


def _nnls(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``scipy.optimize.nnls(x, y)[0]`` (Lawson–Hanson), the same solver called on the same
    arrays without the wrapper's argument handling when *x* is a C-ordered, finite float
    (n, 2) design and *y* a finite float (n,) vector (anything else goes through ``nnls``,
    which raises its ValueError for a non-finite value): each held-out origin's fit solves
    four of them (the wrapper was half of each)."""
    solver = _nnls_solver()
    if (
        solver is not None
        and x.dtype == np.float64
        and y.dtype == np.float64
        and x.ndim == 2
        and x.flags.c_contiguous
        and y.ndim == 1
        and x.shape[0] == y.shape[0]
        and np.isfinite(x).all()
        and np.isfinite(y).all()
    ):
        coef, _, info = solver(x, y, 3 * x.shape[1])  # nnls's default maxiter
        if info != 3:  # (3: nnls's "Maximum number of iterations reached.")
            return coef
    from scipy.optimize import nnls

    return nnls(x, y)[0]


@functools.cache
def _nnls_solver():
    """The compiled solver ``scipy.optimize.nnls`` calls (imported on first use, as scipy's
    optimize was), or None (another scipy: ``nnls`` itself)."""
    try:
        from scipy.optimize._slsqplib import nnls
    except ImportError:  # pragma: no cover - another scipy
        return None
    return nnls


@dataclass(frozen=True)
class Calibration:
    """The calibrated growth multiplier of one wheel and its band.

    Attributes
    ----------
    multiplier : float
        Central value m.
    low, high : float
        Band of m at the quantiles ``band`` (default 5 % and 95 %).
    sd : float or None
        Standard deviation of a normal posterior (None for the log-normal default).
    n_profiles : int
        Profiles of the wheel that entered its own fit (0 for ``fleet``/``default``).
    source : str
        ``wheel``, ``fleet`` or ``default`` (module docstring).
    noise_um, noise_db : float
        Amplitude noise σ_a [µm] and repeatability σ_r [dB] of a measured level, used for the
        starting level and the future measurement in a forecast band.
    own : WheelFit or None
    prior : FleetPrior or None
    shrinkage : float or None
        B, the weight of the fleet mean in a pooled ``wheel`` value (0 = own history only).
    band : (float, float)
    """

    multiplier: float
    low: float
    high: float
    sd: float | None
    n_profiles: int
    source: str
    noise_um: float
    noise_db: float = DEFAULT_NOISE_DB
    own: WheelFit | None = None
    prior: FleetPrior | None = None
    shrinkage: float | None = None
    band: tuple[float, float] = DEFAULT_BAND

    def order_rates(self, g) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(r_j, λ_j, v_j) of the band orders with growth rates *g* (J,) at m = ``multiplier``
        (``order_error.fit_order_rates``: m·g, λ = 0 without a per-order model error)."""
        from wheelpoly_core.prognosis.order_error import fit_order_rates

        return fit_order_rates(self.own, self.multiplier, g)

    def to_dict(self) -> dict[str, Any]:
        return {
            "multiplier": self.multiplier,
            "low": self.low,
            "high": self.high,
            "sd": self.sd,
            "n_profiles": self.n_profiles,
            "source": self.source,
            "noise_um": self.noise_um,
            "noise_db": self.noise_db,
            "shrinkage": self.shrinkage,
            "band": list(self.band),
            "own": self.own.to_dict() if self.own else None,
            "prior": self.prior.to_dict() if self.prior else None,
        }


def default_calibration(
    *,
    band: tuple[float, float] = DEFAULT_BAND,
    noise_um: float = DEFAULT_NOISE_UM,
    noise_db: float = DEFAULT_NOISE_DB,
) -> Calibration:
    """m = 1 (the growth source as it is), log10 m ~ N(0, 0.608²): 0.1 … 10 at 5–95 %."""
    lo, hi = _check_band(band)
    z = quantile_z(hi)
    return Calibration(
        multiplier=1.0,
        low=10.0 ** (-z * DEFAULT_LOG10_SD),
        high=10.0 ** (z * DEFAULT_LOG10_SD),
        sd=None,
        n_profiles=0,
        source="default",
        noise_um=float(noise_um),
        noise_db=float(noise_db),
        band=(lo, hi),
    )


def calibrate(
    own: WheelFit | None,
    prior: FleetPrior | None = None,
    *,
    band: tuple[float, float] = DEFAULT_BAND,
) -> Calibration:
    """A wheel's calibration from its own fit and/or its fleet prior (module docstring).

    Parameters
    ----------
    own : WheelFit or None
        The wheel's own fit (:func:`fit_wheel`), None when it has fewer than 3 profiles.
    prior : FleetPrior or None
        The fleet's prior (:func:`fleet_prior`), None without a fleet.
    band : (float, float)
        Quantiles of the band (default 5 %, 95 %).
    """
    lo_q, hi_q = _check_band(band)
    z = quantile_z(hi_q)
    if own is None and prior is None:
        return default_calibration(band=band)
    if own is None:
        m, sd, b, n = prior.mean, prior.sd, None, 0
        source, noise = "fleet", (prior.noise_um, prior.noise_db)
    elif prior is None:
        m, sd, b, n = own.multiplier, own.stderr, 0.0, own.n_profiles
        source, noise = "wheel", (own.noise_um, own.noise_db)
    else:
        v = prior.sd**2
        s2 = own.stderr**2
        if v == 0.0:
            b = 1.0
            m, sd = prior.mean, 0.0
        else:
            b = s2 / (s2 + v)
            m = (1.0 - b) * own.multiplier + b * prior.mean
            sd = math.sqrt(1.0 / (1.0 / s2 + 1.0 / v))
        n, source, noise = own.n_profiles, "wheel", (own.noise_um, own.noise_db)
    return Calibration(
        multiplier=float(m),
        low=float(m - z * sd),
        high=float(m + z * sd),
        sd=float(sd),
        n_profiles=int(n),
        source=source,
        noise_um=float(noise[0]),
        noise_db=float(noise[1]),
        own=own,
        prior=prior,
        shrinkage=None if b is None else float(b),
        band=(lo_q, hi_q),
    )


def fit_history(history: WheelHistory, growth, *, band=(10, 30), order_error=False) -> WheelFit:
    """:func:`fit_wheel` of a history's band orders; *growth* as in
    :func:`wheelpoly_core.prognosis.growth.growth_for` (an array by order or a callable)."""
    orders = np.arange(int(band[0]), int(band[1]) + 1)
    g = growth_for(growth, orders, history.radius_m)
    a = band_amplitudes(history, band)
    return fit_wheel(history.mileage_km, a, g, order_error=order_error)


def calibrate_fleet(
    histories: Sequence[WheelHistory] | Mapping[str, WheelHistory],
    growth,
    *,
    band: tuple[int, int] = (10, 30),
    quantiles: tuple[float, float] = DEFAULT_BAND,
    order_error: bool = False,
) -> tuple[dict[str, Calibration], FleetPrior | None]:
    """Calibrate every wheel of one fleet: own fits, the fleet prior from them, pooling.

    Parameters
    ----------
    histories : sequence (or mapping by key) of WheelHistory
        All wheels of one trainset type.
    growth : ndarray or callable
        Growth source (per order, multiplier 1); a callable is evaluated at each wheel's radius.
    band : (int, int)
        Orders fitted (the operator band).
    quantiles : (float, float)
        Band of the calibrations.
    order_error : bool
        Fit the per-order model error (:func:`fit_wheel`).

    Returns
    -------
    (dict key → Calibration, FleetPrior or None)
        Wheels with ≥ 3 profiles get ``source="wheel"`` (pooled when the fleet has ≥ 2 fitted
        wheels), the others ``fleet`` (or ``default`` without a fleet prior).
    """
    hs = list(histories.values()) if isinstance(histories, Mapping) else list(histories)
    fits: dict[str, WheelFit | None] = {}
    for h in hs:
        fit = None
        if h.n_profiles >= MIN_PROFILES:
            try:
                fit = fit_history(h, growth, band=band, order_error=order_error)
            except InsufficientData:
                fit = None
        fits[h.key] = fit
    usable = [f for f in fits.values() if f is not None]
    prior = fleet_prior(usable) if len(usable) >= 2 else None
    return {k: calibrate(f, prior, band=quantiles) for k, f in fits.items()}, prior

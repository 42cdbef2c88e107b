"""Flats and out-of-roundness measures of a wheel roughness profile.

Flat geometry (R: wheel radius):

- rounded (haversine) flat of length L_f and depth D_f:
  r(x) = −(D_f/2)·(1 − cos(2πx/L_f)) for 0 ≤ x ≤ L_f, and D_f = L_f²/(16R);
- fresh (chord) flat of chord length L and depth d:  d = R − √(R² − L²/4) ≈ L²/(8R).

Detection (:func:`detect_flats`) works on the order-1-removed, closure-corrected profile:

1. a smooth baseline — the least-squares Fourier series up to ``baseline_order`` (default 20,
   wavelengths ≥ C/20 ≈ 144 mm) — is fitted to the samples *outside* candidate dips
   (each run below −threshold/2 that reaches −threshold, widened by half its length + 3
   samples on each side), iterating three times (the first pass uses all samples);
2. the residual r − baseline has a dip where it falls below −threshold, with
   threshold = max(``min_depth_um`` (50 µm), ``k_sigma``·σ_robust), σ_robust = 1.4826·MAD
   of the first (unmasked) residual;
3. per dip: depth D = −min(residual); the width w_f where the residual is below −f·D
   (f = ``depth_fraction``, default 0.5; crossings linearly interpolated); the length is the
   haversine-equivalent L_f = w_f / (1 − arccos(1 − 2f)/π)  (= 2·w_0.5 for f = ½);
   the position is the midpoint of the two crossings.

Smooth harmonics up to ``baseline_order`` lie entirely in the baseline and harmonics of higher
order stay below the 50 µm threshold unless their amplitude exceeds it, so smooth polygonal
profiles give no flats.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np

#: Largest Shannon number 2·K·g/N (order K, gap g samples of N) of the masked baseline fit;
#: at 2.8 a gap multiplies the noise by at most ~3 in the baseline across it.
GAP_SHANNON = 2.8


@dataclass(frozen=True)
class Flat:
    """A detected flat (local dip).

    Attributes
    ----------
    position_mm : float
        Centre of the dip (midpoint of the two depth-fraction crossings) [mm].
    depth_mm : float
        Depth below the smooth baseline [mm].
    length_mm : float
        Haversine-equivalent length L_f [mm] from the width at ``depth_fraction``.
    width_at_fraction_mm : float
        Width where the dip is deeper than depth_fraction·depth [mm].
    depth_fraction : float
    deepest_position_mm : float
    length_from_depth_haversine_mm : float or None
        √(16·R·D) [mm] (a rounded flat of this depth), when R is known.
    length_from_depth_chord_mm : float or None
        √(8·R·D) [mm] (a fresh chord flat of this depth), when R is known.
    convention : str
        ``"haversine"``: length_mm assumes the rounded-flat shape.
    """

    position_mm: float
    depth_mm: float
    length_mm: float
    width_at_fraction_mm: float
    depth_fraction: float
    deepest_position_mm: float
    length_from_depth_haversine_mm: float | None
    length_from_depth_chord_mm: float | None
    convention: str = "haversine"
    track_mm: float | None = None

    def to_dict(self) -> dict:
        d = asdict(self)
        if self.track_mm is None:
            d.pop("track_mm")
        return d


def haversine_flat(x_mm, length_mm: float, depth_mm: float, start_mm: float = 0.0) -> np.ndarray:
    """Radius deviation [µm] of a rounded flat: −(D/2)(1 − cos(2π(x−x₀)/L)) on [x₀, x₀+L]."""
    u = np.asarray(x_mm, dtype=float) - start_mm
    inside = (u >= 0) & (u <= length_mm)
    return np.where(inside, -500.0 * depth_mm * (1.0 - np.cos(2 * np.pi * u / length_mm)), 0.0)


def haversine_depth_mm(length_mm: float, radius_mm: float) -> float:
    """Depth of a rounded flat of length L [mm] on a wheel of radius R [mm]: D = L²/(16R)."""
    return length_mm**2 / (16.0 * radius_mm)


def chord_depth_mm(length_mm: float, radius_mm: float) -> float:
    """Depth of a fresh chord flat: d = R − √(R² − L²/4) ≈ L²/(8R) [mm]."""
    return radius_mm - np.sqrt(radius_mm**2 - length_mm**2 / 4.0)


@lru_cache(maxsize=8)
def _design(n: int, order: int) -> np.ndarray:
    theta = 2 * np.pi * np.arange(n) / n
    k = np.arange(1, order + 1)
    a = np.empty((n, 2 * order + 1))
    a[:, 0] = 1.0
    a[:, 1 : order + 1] = np.cos(np.outer(theta, k))
    a[:, order + 1 :] = np.sin(np.outer(theta, k))
    a.setflags(write=False)
    return a


@lru_cache(maxsize=8)
def _gram(n: int, order: int) -> np.ndarray:
    g = np.diag(np.concatenate(([float(n)], np.full(2 * order, n / 2.0))))
    g.setflags(write=False)
    return g


def _masked_fit(
    r: np.ndarray,
    mask: np.ndarray,
    order: int,
    spec: np.ndarray | None = None,
    penalty: np.ndarray | None = None,
    design_order: int | None = None,
) -> np.ndarray:
    """Fourier series (orders 0..order) fitted to the samples outside *mask*.

    Normal equations (AᵀA − A_mᵀA_m + diag(penalty)) c = Aᵀr − A_mᵀr_m (AᵀA is diagonal for
    the full circle), so the cost is O(order²·|mask|) instead of a full lstsq.  ``penalty``
    (one value per coefficient of ``design_order``, default none) is the σ²/P_k of a Gaussian
    prior (see :func:`_prior_penalty`).  ``design_order`` (≥ order, default order) names the
    cached design matrix whose first columns are used.
    """
    n = r.shape[0]
    big = order if design_order is None else design_order
    cols = np.r_[0 : order + 1, big + 1 : big + 1 + order]
    a = _design(n, big)[:, cols]
    spec = (np.fft.rfft(r) if spec is None else spec)[: order + 1]
    atr = np.concatenate((spec.real, -spec.imag[1:]))
    am = a[mask]
    g = -(am.T @ am)
    diag = np.diag(_gram(n, order))
    g[np.diag_indices_from(g)] += diag if penalty is None else diag + penalty[cols]
    coef = np.linalg.solve(g, atr - am.T @ r[mask])
    return a @ coef


def _prior_penalty(
    spec: np.ndarray, n: int, order: int, sigma_um: float, dip_um: float
) -> np.ndarray:
    """σ²/P_k per coefficient: P_k = (a_k + b)²/2, a_k = 2|X_k|/N the full-circle amplitudes.

    b = (2/N)·Σ|dips| bounds the amplitude any order can owe to the dips (the baseline under a
    dip differs from the full-circle spectrum by at most that).

    The baseline is the posterior mean of a Gaussian model whose coefficient variances are the
    profile's own order spectrum (the flats inflate it, so it is a conservative prior) and
    whose noise is the robust σ: orders that carry a polygon are fitted freely, orders at the
    noise floor are held near zero, which bounds the error of the baseline across a wide gap.
    """
    amp = 2.0 * np.abs(spec[1 : order + 1]) / n
    pen = max(sigma_um, 1e-3) ** 2 / np.maximum((amp + dip_um) ** 2 / 2.0, 1e-12)
    return np.concatenate(([0.0], pen, pen))


def _lowpass(spec: np.ndarray, n: int, order: int) -> np.ndarray:
    low = np.zeros_like(spec)
    low[: order + 1] = spec[: order + 1]
    return np.fft.irfft(low, n)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Circular runs of True as (start, length)."""
    n = mask.shape[0]
    if mask.all():
        return [(0, n)]
    if not mask.any():
        return []
    shift = int(np.flatnonzero(~mask)[0])
    m = np.roll(mask, -shift)
    d = np.diff(np.concatenate(([0], m.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return [((s + shift) % n, e - s) for s, e in zip(starts, ends, strict=True)]


def _dip_mask(resid: np.ndarray, thr: float) -> np.ndarray | None:
    """Samples to leave out of the baseline fit: the support of every candidate dip.

    A candidate is a run below −thr/2 that reaches −thr.  Its support extends outwards to the
    first sample at or above zero on each side (where a dip on the baseline ends), widened by
    3 samples + 10 % of the support.  None when there is no candidate.
    """
    core = resid < -thr
    if not core.any():
        return None
    n = resid.shape[0]
    mask = np.zeros(n, dtype=bool)
    for s, ln in _runs(resid < -0.5 * thr):
        if not core[np.arange(s, s + ln) % n].any():
            continue
        cap = ln // 2 + 3
        left = 0
        while left < cap and resid[(s - left - 1) % n] < 0.0:
            left += 1
        right = 0
        while right < cap and resid[(s + ln + right) % n] < 0.0:
            right += 1
        grow = 3 + (ln + left + right) // 10
        left, right = min(left + grow, cap), min(right + grow, cap)
        mask[np.arange(s - left, s + ln + right) % n] = True
    return mask


def detect_flats(
    r_um: np.ndarray,
    spacing_mm: float,
    *,
    radius_mm: float | None = None,
    start_mm: float = 0.0,
    baseline_order: int = 40,
    min_depth_um: float = 50.0,
    k_sigma: float = 5.0,
    depth_fraction: float = 0.5,
    iterations: int = 8,
) -> tuple[list[Flat], np.ndarray]:
    """Find flats in a periodic (closure-corrected, order-1-removed) profile.

    Parameters
    ----------
    r_um : ndarray, shape (N,)
        One revolution at equal spacing [µm].
    spacing_mm : float
        Δx [mm].
    radius_mm : float, optional
        Wheel radius [mm] for the depth→length conventions.
    start_mm : float
        Position of sample 0 [mm].
    baseline_order, min_depth_um, k_sigma, depth_fraction, iterations
        See the module docstring.

    Returns
    -------
    flats : list of Flat, deepest first
    residual_um : ndarray
        r − baseline [µm].
    """
    r = np.asarray(r_um, dtype=float)
    n = r.shape[0]
    order = int(min(baseline_order, n // 4))
    spec = np.fft.rfft(r)
    resid = r - _lowpass(spec, n, order)
    # robust noise scale of the first residual (MAD; the dips are too short to move it)
    med = np.median(resid)
    sigma = 1.4826 * float(np.median(np.abs(resid - med)))
    thr = max(min_depth_um, k_sigma * sigma)
    previous = None
    for _ in range(iterations):
        mask = _dip_mask(resid, thr)
        if mask is None:
            break
        # prior from the current residual: noise scale outside the dips, dip amplitude bound
        out = resid[~mask]
        s_out = 1.4826 * float(np.median(np.abs(out - np.median(out))))
        dip = 2.0 / n * float(np.sum(np.abs(resid[mask])))
        penalty = _prior_penalty(spec, n, order, s_out, dip)
        if previous is not None and np.array_equal(mask, previous):
            break  # converged
        previous = mask
        # a Fourier series of order K is determined across a gap of g samples only while the
        # Shannon number 2Kg/N stays small: the longest gap sets the usable order
        gap = max(ln for _, ln in _runs(mask))
        k = int(min(order, max(1, GAP_SHANNON * n // (2 * gap))))
        resid = r - _masked_fit(r, mask, k, spec, penalty, design_order=order)
    flats = []
    f = float(depth_fraction)
    shape = 1.0 - np.arccos(1.0 - 2.0 * f) / np.pi
    for s, ln in _runs(resid < -thr):
        idx = np.arange(s, s + ln) % n
        i_min = int(idx[np.argmin(resid[idx])])
        depth = -float(resid[i_min])
        level = -f * depth
        # walk outwards to the crossings of the depth-fraction level
        left = i_min
        for _ in range(n):
            if resid[(left - 1) % n] >= level:
                break
            left -= 1
        right = i_min
        for _ in range(n):
            if resid[(right + 1) % n] >= level:
                break
            right += 1
        a0, a1 = resid[(left - 1) % n], resid[left % n]
        x_left = left - (a1 - level) / (a1 - a0) if a1 != a0 else float(left)
        b0, b1 = resid[right % n], resid[(right + 1) % n]
        x_right = right + (b0 - level) / (b0 - b1) if b0 != b1 else float(right)
        width = (x_right - x_left) * spacing_mm
        centre = ((x_left + x_right) / 2.0) % n * spacing_mm + start_mm
        d_mm = depth / 1000.0
        flats.append(
            Flat(
                position_mm=float(centre),
                depth_mm=d_mm,
                length_mm=float(width / shape),
                width_at_fraction_mm=float(width),
                depth_fraction=f,
                deepest_position_mm=float(i_min * spacing_mm + start_mm),
                length_from_depth_haversine_mm=(
                    float(np.sqrt(16 * radius_mm * d_mm)) if radius_mm else None
                ),
                length_from_depth_chord_mm=float(np.sqrt(8 * radius_mm * d_mm))
                if radius_mm
                else None,
            )
        )
    # the same dip found twice (run split by noise at the threshold) is merged: keep deepest
    flats.sort(key=lambda fl: -fl.depth_mm)
    merged: list[Flat] = []
    for fl in flats:
        if all(
            min(
                abs(fl.position_mm - m.position_mm),
                n * spacing_mm - abs(fl.position_mm - m.position_mm),
            )
            > 0.5 * (fl.length_mm + m.length_mm) / 2
            for m in merged
        ):
            merged.append(fl)
    return merged, resid


def peak_to_peak_um(r_um: np.ndarray) -> float:
    """Peak-to-peak radius deviation max(r) − min(r) [µm]."""
    r = np.asarray(r_um, dtype=float)
    return float(r.max() - r.min())


def max_deviation_from_mean_um(r_um: np.ndarray) -> float:
    """Largest |r − mean(r)| [µm] (deviation from the mean circle; ≤ peak-to-peak)."""
    r = np.asarray(r_um, dtype=float)
    return float(np.max(np.abs(r - r.mean())))

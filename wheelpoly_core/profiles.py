"""Wheel roughness profiles: the container, validation, revolution check, closure, resampling.

A roughness profile is the radius deviation r(x) [µm] of one rolling circle, sampled at
positions x [mm] along the circumference at a uniform spacing Δx [mm].  Conventions (stated
once, used everywhere):

- samples are at x_k = x_0 + k·Δx, k = 0 … N−1, and a complete revolution has its *measured*
  circumference C = N·Δx (sample N would coincide with sample 0);
- several lateral tracks share one position grid: ``radius_deviation_um`` then has the shape
  ``(n_tracks, N)`` (samples last) and ``track_mm`` holds one lateral position per track.

References
----------
.. [1] EN 15610:2019, Railway applications — Acoustics — Rail and wheel roughness measurement
   related to noise generation.
.. [2] ``docs/decisions/profiles.md`` (full vs partial revolution, closure).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from wheelpoly_core import _dips
from wheelpoly_core.defects import LineSearch, UnmaskedBaseline, unmasked_baseline
from wheelpoly_core.defects import polygon_lines as _polygon_lines
from wheelpoly_core.errors import InvalidProfile, PartialRevolution

__all__ = [
    "MAX_ABS_DEVIATION_UM",
    "MIN_SAMPLES",
    "REVOLUTION_TOLERANCE",
    "SPACING_JITTER",
    "SPACING_RANGE_MM",
    "ClosureResult",
    "RevolutionCheck",
    "RobustClosureOptions",
    "RoughnessProfile",
    "closure_drift",
    "closure_profile",
    "curvature_process",
    "dip_support",
    "fit_closure",
    "make_profile",
    "masked_ramp_fit",
    "ramp_response",
    "remove_closure",
    "remove_spikes",
    "require_full_revolution",
    "resample_periodic",
    "revolution_coverage",
    "robust_closure_drift",
]

#: Largest plausible |radius deviation| [µm]: 10 mm is far beyond any wheel in service
#: (EN 15313 OOR limits are ≤ 1.5 mm); bigger values are a unit or export error.
MAX_ABS_DEVIATION_UM = 10_000.0
#: Plausible sample spacing [mm] (devices sample at 0.1–5 mm; a rolling circle is ~2–4 m).
SPACING_RANGE_MM = (0.01, 50.0)
#: Allowed jitter of the position steps, as a fraction of the median spacing.
SPACING_JITTER = 0.05
#: Default tolerance on the revolution coverage N·Δx / (2πR) (see :func:`revolution_coverage`).
REVOLUTION_TOLERANCE = 0.05
#: Minimum number of samples of a usable profile.
MIN_SAMPLES = 16


@dataclass(frozen=True)
class RoughnessProfile:
    """A measured wheel roughness profile (one or several lateral tracks).

    Attributes
    ----------
    position_mm : ndarray, shape (N,)
        Position along the rolling circle [mm], strictly increasing, uniform spacing.
    radius_deviation_um : ndarray, shape (N,) or (n_tracks, N)
        Radius deviation [µm] (positive = larger radius).
    spacing_mm : float
        Sample spacing Δx [mm].
    metadata : dict
        Header data: ``vehicle``, ``wheelset``, ``measured_at`` (ISO 8601), ``base_distance_mm``,
        ``trace_offset_mm``, ``declared_points``, ``device``, ... (plain JSON types).
    track_mm : ndarray, shape (n_tracks,), optional
        Lateral position of each track [mm]; None for a single unnamed track.
    """

    position_mm: np.ndarray
    radius_deviation_um: np.ndarray
    spacing_mm: float
    metadata: dict[str, Any] = field(default_factory=dict)
    track_mm: np.ndarray | None = None

    @property
    def n_samples(self) -> int:
        """Number of samples N per track."""
        return int(self.position_mm.shape[0])

    @property
    def n_tracks(self) -> int:
        """Number of lateral tracks (1 for a 1-D profile)."""
        r = self.radius_deviation_um
        return 1 if r.ndim == 1 else int(r.shape[0])

    @property
    def circumference_mm(self) -> float:
        """Measured circumference C = N·Δx [mm] (assuming the record is one revolution)."""
        return self.n_samples * self.spacing_mm

    def tracks(self) -> list[np.ndarray]:
        """The radius deviation of each track as a list of 1-D arrays [µm]."""
        r = self.radius_deviation_um
        return [r] if r.ndim == 1 else [r[i] for i in range(r.shape[0])]


def make_profile(
    position_mm,
    radius_deviation_um,
    *,
    metadata: dict[str, Any] | None = None,
    track_mm=None,
    lines=None,
    max_abs_um: float = MAX_ABS_DEVIATION_UM,
) -> RoughnessProfile:
    """Validate arrays and build a :class:`RoughnessProfile`.

    Checks, each raising :class:`~wheelpoly_core.errors.InvalidProfile` that names the field
    and, when *lines* is given, the 1-based source line:

    - at least :data:`MIN_SAMPLES` samples, matching lengths;
    - finite positions and values;
    - strictly increasing positions with uniform spacing (each step within
      :data:`SPACING_JITTER` of the median step Δx), Δx within :data:`SPACING_RANGE_MM`;
    - |r| ≤ *max_abs_um* [µm] (absurd magnitudes are unit or export errors).

    Parameters
    ----------
    position_mm : array_like, shape (N,)
        Positions [mm].
    radius_deviation_um : array_like, shape (N,) or (n_tracks, N)
        Radius deviation [µm].
    metadata : dict, optional
        Header data, stored as given.
    track_mm : array_like, shape (n_tracks,), optional
        Lateral track positions [mm].
    lines : array_like of int, shape (N,), optional
        Source line of each sample (for error messages).
    max_abs_um : float
        Plausibility limit on |r| [µm].
    """
    x = np.asarray(position_mm, dtype=float)
    r = np.asarray(radius_deviation_um, dtype=float)
    lines = None if lines is None else np.asarray(lines)

    def where(i: int) -> int | None:
        return None if lines is None else int(lines[i])

    if x.ndim != 1:
        raise InvalidProfile("positions must be a 1-D sequence", field="position_mm")
    if r.ndim not in (1, 2) or r.shape[-1] != x.shape[0]:
        raise InvalidProfile(
            f"{r.shape[-1] if r.ndim else 0} values for {x.shape[0]} positions",
            field="radius_deviation_um",
        )
    n = x.shape[0]
    if n < MIN_SAMPLES:
        raise InvalidProfile(
            f"only {n} samples; at least {MIN_SAMPLES} are needed", field="radius_deviation_um"
        )
    bad = np.flatnonzero(~np.isfinite(x))
    if bad.size:
        raise InvalidProfile(
            f"position is not a finite number (sample {bad[0]})",
            field="position_mm",
            line=where(bad[0]),
        )
    bad = np.flatnonzero(~np.isfinite(r).reshape(-1, n).all(axis=0))
    if bad.size:
        raise InvalidProfile(
            f"value is not a finite number (sample {bad[0]}, position {x[bad[0]]:g} mm)",
            field="radius_deviation_um",
            line=where(bad[0]),
        )
    steps = np.diff(x)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        i = bad[0] + 1
        raise InvalidProfile(
            f"positions must increase strictly: {x[i]:g} mm follows {x[i - 1]:g} mm",
            field="position_mm",
            line=where(i),
        )
    dx = float(np.median(steps))
    if not SPACING_RANGE_MM[0] <= dx <= SPACING_RANGE_MM[1]:
        raise InvalidProfile(
            f"sample spacing {dx:g} mm outside the plausible range "
            f"{SPACING_RANGE_MM[0]:g}–{SPACING_RANGE_MM[1]:g} mm",
            field="position_mm",
        )
    bad = np.flatnonzero(np.abs(steps - dx) > SPACING_JITTER * dx)
    if bad.size:
        i = bad[0] + 1
        raise InvalidProfile(
            f"non-uniform spacing: step {steps[bad[0]]:g} mm to {x[i]:g} mm, expected {dx:g} mm",
            field="position_mm",
            line=where(i),
        )
    big = np.abs(r).reshape(-1, n).max(axis=0) > max_abs_um
    bad = np.flatnonzero(big)
    if bad.size:
        v = r.reshape(-1, n)[:, bad[0]]
        raise InvalidProfile(
            f"implausible radius deviation {v[np.argmax(np.abs(v))]:g} µm at {x[bad[0]]:g} mm "
            f"(limit ±{max_abs_um:g} µm; wrong unit?)",
            field="radius_deviation_um",
            line=where(bad[0]),
        )
    t = None
    if track_mm is not None:
        t = np.atleast_1d(np.asarray(track_mm, dtype=float))
        if t.shape[0] != (1 if r.ndim == 1 else r.shape[0]) or not np.isfinite(t).all():
            raise InvalidProfile("one finite lateral position per track needed", field="track_mm")
    x.setflags(write=False)
    r.setflags(write=False)
    return RoughnessProfile(
        position_mm=x,
        radius_deviation_um=r,
        spacing_mm=dx,
        metadata=dict(metadata or {}),
        track_mm=t,
    )


@dataclass(frozen=True)
class RevolutionCheck:
    """Outcome of :func:`revolution_coverage`.

    Attributes
    ----------
    status : str
        ``"full"``, ``"partial"`` (shorter than one circumference), ``"over"`` (longer) or
        ``"unverified"`` (no reference radius: the record is taken as one revolution).
    coverage : float or None
        N·Δx / (2πR); None when unverified.
    reference_circumference_mm : float or None
        2πR [mm] of the reference radius.
    measured_circumference_mm : float
        N·Δx [mm].
    """

    status: str
    coverage: float | None
    reference_circumference_mm: float | None
    measured_circumference_mm: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "status": self.status,
            "coverage": self.coverage,
            "reference_circumference_mm": self.reference_circumference_mm,
            "measured_circumference_mm": self.measured_circumference_mm,
        }


def revolution_coverage(
    profile: RoughnessProfile,
    radius_m: float | None = None,
    *,
    tolerance: float = REVOLUTION_TOLERANCE,
) -> RevolutionCheck:
    """Decide whether a record covers one full revolution.

    coverage = N·Δx / (2π·R·1000); the record is ``"full"`` when |coverage − 1| ≤ tolerance,
    ``"partial"`` below, ``"over"`` above.  R is *radius_m* or, failing that,
    ``metadata["nominal_radius_m"]``; without either the check is ``"unverified"``.

    The device export carries no wheel radius and its declared point count (H11) equals the
    number of rows even for a partial record, and the base distance (H09) is the device's
    chord base, not a circumference: only a reference radius can tell a partial record
    (see ``docs/decisions/profiles.md``).  The default tolerance of 5 % accepts a worn wheel
    (≈ 20 mm below a 460 mm nominal radius) and refuses a record missing ≥ 5 % of the circle.

    Parameters
    ----------
    profile : RoughnessProfile
    radius_m : float, optional
        Wheel rolling radius [m] (measured or nominal).
    tolerance : float
        Relative tolerance on the coverage [-].
    """
    c_meas = profile.circumference_mm
    if radius_m is None:
        radius_m = profile.metadata.get("nominal_radius_m")
    if radius_m is None:
        return RevolutionCheck("unverified", None, None, c_meas)
    radius_m = float(radius_m)
    if not (np.isfinite(radius_m) and 0.1 <= radius_m <= 1.0):
        from wheelpoly_core.errors import InvalidParameter

        raise InvalidParameter(
            f"wheel radius {radius_m:g} m outside 0.1–1.0 m (radius, not diameter?)",
            field="radius_m",
        )
    c_ref = 2e3 * np.pi * radius_m
    cov = c_meas / c_ref
    if cov < 1 - tolerance:
        status = "partial"
    elif cov > 1 + tolerance:
        status = "over"
    else:
        status = "full"
    return RevolutionCheck(status, float(cov), float(c_ref), float(c_meas))


def require_full_revolution(check: RevolutionCheck) -> None:
    """Raise :class:`PartialRevolution` unless *check* is full (or unverified)."""
    if check.status in ("partial", "over"):
        word = "less" if check.status == "partial" else "more"
        raise PartialRevolution(
            f"record covers {check.measured_circumference_mm:g} mm = {100 * check.coverage:.1f} % "
            f"of the circumference 2πR = {check.reference_circumference_mm:.1f} mm "
            f"({word} than one revolution); allow partial records (allow_partial, "
            "CLI --allow-partial) to analyse it anyway",
            field="position_mm",
        )


@lru_cache(maxsize=512)
def ramp_response(n_samples: int) -> np.ndarray:
    """One-sided DFT of the unit closure ramp u_k = k/N, k = 0 … N−1 (orders 0 … N//2).

    U_n = Σ_k (k/N)·e^{−2πikn/N} = −1/(1 − e^{−2πin/N}) for n ≠ 0, U_0 = (N−1)/2.

    Cached for 512 lengths (≈ 23 kB each at N ≈ 2 900, ≤ 12 MB): a fleet's wheels have a few
    hundred distinct N (radii 0.41–0.46 m at 1 mm), and a forecast worker analyses one profile
    of each wheel, so a cache of 16 missed on nearly every wheel (≈ 40–70 µs each).
    """
    n = np.arange(n_samples // 2 + 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = -1.0 / (1.0 - np.exp(-2j * np.pi * n / n_samples))
    u[0] = (n_samples - 1) / 2
    u.setflags(write=False)
    return u


def closure_drift(spectrum: np.ndarray, n_samples: int, *, from_order: int) -> float:
    """Estimate the closure drift δ [µm] of a record from its DFT above *from_order*.

    Model: r_k = p_k + δ·k/N with p periodic over the N samples.  The ramp's DFT is
    δ·U_n (:func:`ramp_response`, decaying as 1/n); the periodic part is assumed to carry
    no systematic ramp-shaped content above *from_order*, so δ is the least-squares fit of
    X_n ≈ δ·U_n over orders n > from_order:  δ = Σ Re(conj(U_n)·X_n) / Σ |U_n|².
    Exact for a band-limited profile; see ``docs/decisions/profiles.md``.

    Parameters
    ----------
    spectrum : ndarray
        ``numpy.fft.rfft`` of the record (length N//2 + 1).
    n_samples : int
        N.
    from_order : int
        Orders above this identify the drift.
    """
    u = ramp_response(n_samples)
    sel = slice(from_order + 1, n_samples // 2 + (n_samples % 2))  # exclude the Nyquist bin
    us, xs = u[sel], spectrum[sel]
    den = float(np.sum(np.abs(us) ** 2))
    if den == 0.0:
        return 0.0
    return float(np.sum((np.conj(us) * xs).real) / den)


@lru_cache(maxsize=16)
def _unit_ramp(n_samples: int) -> np.ndarray:
    """k/N, k = 0 … N−1."""
    t = np.arange(n_samples) / n_samples
    t.setflags(write=False)
    return t


@lru_cache(maxsize=16)
def _unit_circle_conj(n_samples: int) -> np.ndarray:
    """e^{−2πij/N}, j = 0 … N−1 (a table: indexing is cheaper than exp)."""
    t = np.exp((-2j * np.pi / n_samples) * np.arange(n_samples))
    t.setflags(write=False)
    return t


@lru_cache(maxsize=16)
def _closure_kernel(n_samples: int, from_order: int) -> np.ndarray:
    """Weights w with :func:`closure_drift` (rfft(x), N, from_order) = w·x for any record x.

    w_k = Σ_{n in band} Re(U_n e^{2πikn/N}) / Σ|U_n|² = (N/2)·irfft(U·[n in band])_k / Σ|U_n|²
    (the band excludes orders 0 and N/2, so irfft's weights are 2/N for every term).
    """
    u = ramp_response(n_samples)
    sel = slice(from_order + 1, n_samples // 2 + (n_samples % 2))
    y = np.zeros_like(u)
    y[sel] = u[sel]
    den = float(np.sum(np.abs(u[sel]) ** 2))
    w = np.zeros(n_samples) if den == 0.0 else np.fft.irfft(y, n_samples) * (n_samples / 2) / den
    w.setflags(write=False)
    return w


def masked_ramp_fit(
    r_um: np.ndarray, spectrum: np.ndarray, orders: np.ndarray, mask: np.ndarray
) -> tuple[float, np.ndarray]:
    """Least-squares fit of δ·k/N + a Fourier series of *orders* to the samples outside *mask*.

    Model r_k = c_0 + Σ_n (a_n cos nθ_k + b_n sin nθ_k) + δ·k/N, θ_k = 2πk/N, fitted to the
    samples k ∉ mask (weights w_k = 1 outside, 0 inside).  The normal equations G c = b are
    built from FFTs, without a design matrix: with W_j = Σ w_k e^{−ijθ_k}, C_j = Re W_j,
    S_j = −Im W_j (C_{−j} = C_j, S_{−j} = −S_j),

        Σ w cos aθ cos bθ = ½(C_{a−b} + C_{a+b}),   Σ w sin aθ sin bθ = ½(C_{a−b} − C_{a+b}),
        Σ w cos aθ sin bθ = ½(S_{a+b} − S_{a−b}),

    and the ramp's products U_j − Σ_mask (k/N) e^{−ijθ_k}; each sum over the samples outside is
    the closed-form or FFT sum over all samples minus a direct sum over the (short) mask, and
    b likewise from the record's spectrum.  G is solved by Cholesky.  No matrix product or LU
    of the threaded BLAS: on a busy machine those took up to 30 ms for this 42 × 42 system.

    Parameters
    ----------
    r_um : ndarray, shape (N,)
        The record (drift still in) [µm].
    spectrum : ndarray
        ``numpy.fft.rfft(r_um)``.
    orders : ndarray of int
        Fourier orders of the periodic part (1 ≤ n, 2n ≤ N/2; the mean is always included).
    mask : ndarray of bool, shape (N,)
        Samples left out (the dips).

    Returns
    -------
    drift_um : float
        δ [µm].
    periodic_spectrum : ndarray
        rfft of the fitted Fourier series (orders 0 and *orders*, zero elsewhere) [µm].

    Raises
    ------
    numpy.linalg.LinAlgError
        When the samples outside the mask leave the model undetermined.
    """
    from scipy.linalg import cho_factor, cho_solve

    r = np.asarray(r_um, dtype=float)
    n = r.shape[0]
    k = orders.shape[0]
    o = np.asarray(orders, dtype=int)
    km = np.flatnonzero(mask)
    tm, rm = km / n, r[km]
    # sums over the samples outside = over all (closed forms, the FFT) − over the mask
    # (direct: the mask is short); e^{−ijθ_k} for the masked k and j = 0 … 2·max order
    jmax = 2 * int(o.max()) if k else 0
    e = _unit_circle_conj(n)[np.outer(km, np.arange(jmax + 1)) % n]
    wf = -e.sum(axis=0)
    wf[0] += n  # Σ_all e^{−ijθ_k} = N for j = 0, 0 for 0 < j < N
    cj, sj = wf.real, -wf.imag  # C_j, S_j
    vf = ramp_response(n)[: jmax + 1] - (e * tm[:, None]).sum(axis=0)  # Σ w (k/N) e^{−ijθ}
    ramp = _unit_ramp(n)
    dif = o[:, None] - o[None, :]
    add = o[:, None] + o[None, :]
    ad = np.abs(dif)
    c_dif, s_dif = cj[ad], np.sign(dif) * sj[ad]
    c_add, s_add = cj[add], sj[add]
    g = np.empty((2 * k + 2, 2 * k + 2))
    cs = slice(1, k + 1)
    ss = slice(k + 1, 2 * k + 1)
    g[0, 0] = cj[0]
    g[0, cs] = g[cs, 0] = cj[o]
    g[0, ss] = g[ss, 0] = sj[o]
    g[cs, cs] = 0.5 * (c_dif + c_add)
    g[ss, ss] = 0.5 * (c_dif - c_add)
    g[cs, ss] = 0.5 * (s_add - s_dif)  # row a (cos), column b (sin)
    g[ss, cs] = g[cs, ss].T
    # ramp column: Σ w (k/N)·1, Σ w (k/N) cos, Σ w (k/N) sin, Σ w (k/N)²
    ramp_row = np.concatenate(([vf[0].real], vf[o].real, -vf[o].imag))
    g[-1, :-1] = ramp_row
    g[:-1, -1] = ramp_row
    g[-1, -1] = (n - 1) * (2 * n - 1) / (6.0 * n) - float(tm @ tm)  # Σ_all (k/N)² − masked
    rf0 = spectrum[0].real - rm.sum()
    rfo = spectrum[o] - (e[:, o] * rm[:, None]).sum(axis=0)  # Σ w r e^{−inθ}
    b = np.concatenate(([rf0], rfo.real, -rfo.imag, [float(ramp @ r - tm @ rm)]))
    c = cho_solve(cho_factor(g, check_finite=False), b, check_finite=False)
    out = np.zeros(n // 2 + 1, dtype=complex)
    out[0] = n * c[0]
    out[o] = (n / 2.0) * (c[cs] - 1j * c[ss])
    return float(c[-1]), out


def dip_support(
    resid_um: np.ndarray, threshold_um: float, *, spare: float = 0.05, spare_samples: float = 3.0
) -> np.ndarray | None:
    """Samples covered by the dips of a residual (the closure fit leaves them out).

    Each circular run below −threshold, of depth D, is covered over its haversine-equivalent
    length from its width w_¼ below −D/4, L = w_¼/(1 − arccos(½)/π) = 1.5·w_¼, i.e. over
    its centre ± ((½ + *spare*)·L + *spare_samples*) samples: by default 5 % of L + 3 samples
    to spare on each side (the rule of :func:`wheelpoly_core.defects.detect_flats`).  A run
    whose minimum lies inside a deeper dip's cover is part of that dip (split by noise at the
    threshold).  None when no sample is below −threshold.
    """
    return _dips.dip_support(
        resid_um, threshold_um, spare=spare, spare_samples=spare_samples, merge_split=True
    )


@dataclass(frozen=True)
class RobustClosureOptions:
    """Options of the robust closure fit (:func:`robust_closure_drift`), and the one place of
    their defaults.

    Attributes
    ----------
    low_order : int
        Orders of the smooth baseline used to find the dips.
    min_depth_um, k_sigma : float
        Dip threshold max(min_depth_um, k_sigma·σ) [µm] (as for flats).
    iterations : int
        At most this many masked fits.
    tol_um : float
        Stop when δ changes by less than this between two fits [µm].
    first_pass : float
        The first search for dips uses this fraction of the threshold.
    join_window : float
        Re-fit only when a dip lies within this fraction of the circumference of the join.
    """

    low_order: int = 20
    min_depth_um: float = 50.0
    k_sigma: float = 5.0
    iterations: int = 6
    tol_um: float = 0.05
    first_pass: float = 0.5
    join_window: float = 0.1

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True, eq=False)
class ClosureResult:
    """Result of :func:`fit_closure`: the periodic profile and how its drift was found.

    Attributes
    ----------
    profile_um : ndarray, shape (N,)
        p_k = r_k − δ·k/N − mean [µm].
    spectrum : ndarray, shape (N//2 + 1,)
        ``numpy.fft.rfft`` of p (order 0 is zero).
    drift_um : float
        δ [µm]: the end-minus-start mismatch over one circumference.
    plain_drift_um : float
        δ₀ [µm], the plain spectral fit (:func:`closure_drift`); equal to δ unless a dip (a
        flat) near the join made the robust fit re-estimate it.
    from_order : int
        Orders above this (≤ N/4) identified the drift.
    robust : bool
        Whether the robust fit (:func:`robust_closure_drift`) was used.
    dip_mask : ndarray of bool or None
        The samples left out of the final masked fit (None: no masked fit, δ = δ₀).
    flat_first_pass : UnmaskedBaseline or None
        The robust fit's unmasked flat search (:func:`wheelpoly_core.defects.
        unmasked_baseline` on r − δ₀·k/N), when δ = δ₀: the first pass of
        :func:`wheelpoly_core.defects.detect_flats` on p without order 1.  None otherwise.
    """

    profile_um: np.ndarray
    spectrum: np.ndarray
    drift_um: float
    plain_drift_um: float
    from_order: int
    robust: bool
    dip_mask: np.ndarray | None
    flat_first_pass: UnmaskedBaseline | None

    def to_dict(self) -> dict[str, Any]:
        return {
            "drift_um": self.drift_um,
            "plain_drift_um": self.plain_drift_um,
            "from_order": self.from_order,
            "robust": self.robust,
            "masked_samples": 0 if self.dip_mask is None else int(self.dip_mask.sum()),
        }


@dataclass(frozen=True, eq=False)
class _RobustDrift:
    """What :func:`_robust_drift` found (see :class:`ClosureResult`)."""

    drift_um: float
    plain_drift_um: float
    mask: np.ndarray | None
    first_pass: UnmaskedBaseline | None


def robust_closure_drift(
    r_um: np.ndarray,
    spectrum: np.ndarray | None = None,
    *,
    from_order: int = 60,
    low_order: int = RobustClosureOptions.low_order,
    min_depth_um: float = RobustClosureOptions.min_depth_um,
    k_sigma: float = RobustClosureOptions.k_sigma,
    iterations: int = RobustClosureOptions.iterations,
    tol_um: float = RobustClosureOptions.tol_um,
    first_pass: float = RobustClosureOptions.first_pass,
    join_window: float = RobustClosureOptions.join_window,
) -> tuple[float, np.ndarray | None]:
    """Closure drift δ [µm] that a flat (a deep local dip) does not bias.

    A flat is broadband: its continuum reaches the orders above *from_order* that
    :func:`closure_drift` uses, and takes part of it for drift (0.58 mm of false drift for a
    0.92 mm × 40 mm flat centred 7 mm from the start; 14 µm for the same flat mid-record).
    So:

    1. δ₀ = :func:`closure_drift` (exact for a band-limited profile);
    2. residual e = (r − δ·k/N) − its orders 0 … *low_order* and its polygon lines
       (:func:`wheelpoly_core.defects.unmasked_baseline`, orders up to *from_order*); dips
       are the runs of e below −max(*min_depth_um*, *k_sigma*·σ), σ = 1.4826·MAD of e,
       covered as in :func:`dip_support` (the first search at *first_pass* times that
       threshold).  No dip, or dips only farther than *join_window*·N from the join: δ₀ is
       returned unchanged.  The plain fit's bias falls with the dip's distance from the join
       (a 0.92 mm × 40 mm flat: 0.58 mm at 7 mm, 96 µm at 100 mm, ≤ 14 µm, 1.5 % of its
       depth, beyond 288 mm); the re-fit (≈ the cost of the rest of the analysis) is spent
       where it matters;
    3. the dips are left out of a least-squares fit of δ·k/N plus orders 0 … *low_order* and
       the polygon lines (:func:`masked_ramp_fit`).  If a dip covers the record's join, the
       jump that identifies δ is hidden, and this fit's δ is used: the linear trend of the
       rest of the record identifies it (a series up to order 60 could mimic a step inside a
       gap of ≈ 50 mm and leave δ undetermined; a series up to order 20 cannot).  Otherwise
       δ is the spectral fit of step 1 on the spectrum without the dips (the fit's residual
       inside the mask is their estimate), i.e. δ₀ − w·dips with w the spectral fit's
       time-domain weights: the model of step 1 (orders ≤ *from_order* free) is kept;
    4. steps 2–3 are repeated on the new residual (σ re-estimated outside the dips) until the
       dips stop changing or δ moves by less than *tol_um*, at most *iterations* times.

    Parameters
    ----------
    r_um : ndarray, shape (N,)
        One revolution with its drift [µm].
    spectrum : ndarray, optional
        ``numpy.fft.rfft(r_um)`` if already computed.
    from_order : int
        Orders above this identify the drift in step 1; also the highest polygon line.
    low_order, min_depth_um, k_sigma, iterations, tol_um, first_pass, join_window
        See :class:`RobustClosureOptions` (defaults there).  *first_pass*: candidates of the
        first search (δ₀'s error can hide part of a shallow flat at the join) not confirmed
        at the full threshold after one fit are dropped and δ₀ is returned.

    Returns
    -------
    drift_um : float
        δ [µm].
    mask : ndarray of bool or None
        The samples left out of the final fit (None: no dip, δ = δ₀).
    """
    options = RobustClosureOptions(
        low_order=low_order,
        min_depth_um=min_depth_um,
        k_sigma=k_sigma,
        iterations=iterations,
        tol_um=tol_um,
        first_pass=first_pass,
        join_window=join_window,
    )
    fit = _robust_drift(r_um, spectrum, from_order, options)
    return fit.drift_um, fit.mask


def _robust_drift(
    r_um: np.ndarray, spectrum: np.ndarray | None, from_order: int, opt: RobustClosureOptions
) -> _RobustDrift:
    """Steps 1–4 of :func:`robust_closure_drift`.  When δ = δ₀ (no masked fit) the residual
    e of step 2 is the one :func:`~wheelpoly_core.defects.detect_flats` starts from on the
    closure-corrected profile (orders 0 … low_order and the same lines removed; the ramp
    δ₀·k/N is the one removed), and it is handed on as ``first_pass``."""
    r = np.asarray(r_um, dtype=float)
    n = r.shape[0]
    spec = np.fft.rfft(r) if spectrum is None else spectrum
    u = ramp_response(n)
    top = min(from_order, max(n // 4, 1))
    d0 = d = closure_drift(spec, n, from_order=top)
    first = unmasked_baseline(
        spec - d * u, n, baseline_order=min(opt.low_order, top), line_search=LineSearch(top)
    )
    smooth = first.orders
    resid = first.residual_um
    thr = max(opt.min_depth_um, opt.k_sigma * first.sigma_um)
    used = None
    d_prev = d
    near = max(1, min(n // 2, int(np.ceil(opt.join_window * n))))
    for i in range(opt.iterations):
        # first pass at half the threshold: δ₀'s error is a step at the join that can lift a
        # shallow flat there above −thr (a 60 µm flat 7 mm from the start: δ₀ 50 µm off)
        mask = dip_support(resid, thr if i else opt.first_pass * thr)
        if mask is None and i == 1:
            # the candidates of the first pass were not dips
            return _RobustDrift(float(d0), float(d0), None, first)
        if mask is None or 2 * int(mask.sum()) > n:
            break  # no dip left (or dips over half the circle: nothing to fit outside)
        if i == 0 and not (mask[:near].any() or mask[n - near :].any()):
            # dips only far from the join: δ₀'s bias is small there
            return _RobustDrift(float(d0), float(d0), None, first)
        if used is not None and np.array_equal(mask, used):
            break  # converged
        try:
            d_low, periodic = masked_ramp_fit(r, spec, smooth, mask)
        except np.linalg.LinAlgError:
            break  # keep the previous estimate
        resid = np.fft.irfft(spec - d_low * u - periodic, n)
        used = mask
        if mask[0] or mask[-1]:
            d = d_low  # a dip covers the join: the jump is hidden, the trend identifies δ
        else:
            # the jump at the join is in view: the spectral fit of step 1 on the spectrum
            # without the dips (the residual inside the mask is the dips' estimate)
            # (linear in the record: = δ₀ − w·dips, with w the weights of closure_drift)
            km = np.flatnonzero(mask)
            d = d0 - float(_closure_kernel(n, top)[km] @ resid[km])
        if i > 0 and abs(d - d_prev) <= opt.tol_um:
            break  # δ settled: a sample more or less in the mask no longer moves it
        d_prev = d
        if i == 0:
            thr = max(opt.min_depth_um, opt.k_sigma * _dips.robust_sigma(resid[~mask]))
    return _RobustDrift(float(d), float(d0), used, first if used is None else None)


def fit_closure(
    r_um: np.ndarray,
    *,
    from_order: int = 60,
    robust: bool = True,
    options: RobustClosureOptions | None = None,
) -> ClosureResult:
    """Remove the closure drift and the mean of a one-revolution record.

    The record is modelled as r_k = p_k + δ·k/N (p periodic over the N samples); δ is
    :func:`robust_closure_drift` (default), or the plain spectral fit :func:`closure_drift`
    with ``robust=False``; the two agree unless the record has a dip (a flat).  The result
    holds the periodic profile p (mean removed), its rfft, δ and how it was found.

    Parameters
    ----------
    r_um : ndarray, shape (N,)
        One revolution with its drift [µm].
    from_order : int
        Orders above this (capped at N/4) identify the drift.
    robust : bool
        Re-fit δ with the dips left out.
    options : RobustClosureOptions, optional
        Options of the robust fit (defaults: :class:`RobustClosureOptions`).
    """
    r = np.asarray(r_um, dtype=float)
    n = r.shape[0]
    spec = np.fft.rfft(r)
    top = min(from_order, max(n // 4, 1))
    if robust:
        fit = _robust_drift(r, spec, top, options or RobustClosureOptions())
        d, d0, mask, first = fit.drift_um, fit.plain_drift_um, fit.mask, fit.first_pass
    else:
        d = d0 = closure_drift(spec, n, from_order=top)
        mask = first = None
    spec = spec - d * ramp_response(n)
    spec[0] = 0.0
    p = np.fft.irfft(spec, n)
    return ClosureResult(
        profile_um=p,
        spectrum=spec,
        drift_um=d,
        plain_drift_um=d0,
        from_order=int(top),
        robust=bool(robust),
        dip_mask=mask,
        flat_first_pass=first,
    )


#: Points of the grid on which :func:`_first_pass_clear` evaluates the baseline (a power of
#: two: a fast inverse FFT; its bound's term max|B′|·π/M is ≈ 1 µm for the fleet's wheels).
_FINE_GRID = 2048


def _first_pass_clear(
    r: np.ndarray, spec: np.ndarray, d0: float, top: int, opt: RobustClosureOptions
) -> bool:
    """True when :func:`_robust_drift`'s first dip search provably finds nothing, so its δ is
    δ₀ (:func:`closure_drift`) — decided without the inverse FFT of its residual.

    That search looks for samples of e = (r − δ₀·k/N) − B below −``first_pass``·thr, with B the
    orders 0 … L = min(low_order, top, N/4) and the polygon lines of rfft(r) − δ₀·U
    (:func:`~wheelpoly_core.defects.unmasked_baseline`) and thr = max(min_depth, k_sigma·σ) ≥
    min_depth: with e ≥ −first_pass·min_depth everywhere it finds none, whatever σ.  In exact
    arithmetic e_k = r_k − δ₀·k/N − B(θ_k) (U is the DFT of k/N), and B, a trigonometric
    polynomial of degree ≤ 60, is evaluated on the grid φ_j = 2πj/M (M = :data:`_FINE_GRID`, a
    power of two: a fast inverse FFT) at the φ_j nearest θ_k: |B(θ_k) − B(φ_j)| ≤ max|B′|·π/M with
    max|B′| ≤ Σ_n n·2|X_n|/N (Bernstein), plus a round-off allowance (10⁻⁶ of the magnitudes:
    the FFTs' is ~10⁻¹³).  A wheel without a dip deeper than ~20 µm passes (its e is a few µm);
    otherwise the caller runs the full fit, so δ is δ₀ bit for bit either way.
    """
    lower = opt.first_pass * opt.min_depth_um
    if not lower > 0.0:
        return False
    n = r.shape[0]
    x = spec - d0 * ramp_response(n)
    low = int(min(opt.low_order, top, n // 4))
    search = LineSearch(top).for_record(n)
    lines = _polygon_lines(x, n, low_order=low, **search.to_dict())
    orders = np.concatenate((np.arange(1, low + 1), lines)).astype(int)
    m = max(_FINE_GRID, 1 << int(2 * orders.max(initial=0) + 1).bit_length())
    z = np.zeros(m // 2 + 1, dtype=complex)
    z[0] = x[0] * (m / n)
    z[orders] = x[orders] * (m / n)
    b_fine = np.fft.irfft(z, m)
    nearest = (2 * m * np.arange(n) + n) // (2 * n)  # ⌊k·M/N + ½⌋: |θ_k − φ_j| ≤ π/M
    if nearest[-1] == m:  # (N > 2M) φ_M is φ_0
        nearest[nearest == m] = 0
    e = r - d0 * _unit_ramp(n) - b_fine[nearest]
    amp = 2.0 * np.abs(x[orders]) / n
    slope = float(orders @ amp)  # ≥ max|B′| [µm/rad]
    size = float(np.abs(r).max()) + abs(d0) + abs(x[0].real) / n + float(amp.sum())
    allowance = slope * np.pi / m + 1e-6 * size
    return bool(float(e.min()) - allowance >= -lower)


def closure_profile(
    r_um: np.ndarray, *, from_order: int = 60, options: RobustClosureOptions | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The periodic profile p and its rfft of the robust :func:`fit_closure`, bit for bit,
    for a caller that needs nothing else (a forecast's start).

    δ is δ₀ when :func:`_first_pass_clear` proves that the robust fit's first dip search is
    empty (the common wheel, without a flat): neither the residual's inverse FFT nor its noise
    scale is computed; else :func:`_robust_drift` as :func:`fit_closure` runs it.
    """
    r = np.asarray(r_um, dtype=float)
    n = r.shape[0]
    spec = np.fft.rfft(r)
    top = min(from_order, max(n // 4, 1))
    opt = options or RobustClosureOptions()
    d = closure_drift(spec, n, from_order=top)
    if not _first_pass_clear(r, spec, d, top, opt):
        d = _robust_drift(r, spec, top, opt).drift_um
    spec = spec - d * ramp_response(n)
    spec[0] = 0.0
    return np.fft.irfft(spec, n), spec


def remove_closure(
    r_um: np.ndarray, *, from_order: int = 60, robust: bool = True
) -> tuple[np.ndarray, float, np.ndarray]:
    """The periodic profile p, the drift δ [µm] and p's rfft of :func:`fit_closure`."""
    c = fit_closure(r_um, from_order=from_order, robust=robust)
    return c.profile_um, c.drift_um, c.spectrum


def resample_periodic(
    position_mm: np.ndarray, r_um: np.ndarray, circumference_mm: float, n_angles: int
) -> np.ndarray:
    """Resample a profile to *n_angles* equally spaced angles over exactly one circumference.

    Angles θ_j = 2πj/n_angles at x_j = x_0 + j·C/n_angles; the samples inside [x_0, x_0 + C)
    are interpolated by a periodic cubic spline (:class:`scipy.interpolate.CubicSpline`,
    ``bc_type="periodic"``) closed by the first sample repeated at x_0 + C.  Samples beyond
    one circumference are discarded.  Use this when C/Δx is not an integer.

    Parameters
    ----------
    position_mm : ndarray, shape (N,)
    r_um : ndarray, shape (N,)
        Closure-corrected (periodic) radius deviation [µm].
    circumference_mm : float
        The circumference C [mm]; must not exceed the record by more than one spacing.
    n_angles : int
    """
    from scipy.interpolate import CubicSpline

    x = np.asarray(position_mm, dtype=float) - position_mm[0]
    keep = x < circumference_mm - 1e-9 * circumference_mm
    xs = np.append(x[keep], circumference_mm)
    ys = np.append(np.asarray(r_um, dtype=float)[keep], r_um[0])
    spline = CubicSpline(xs, ys, bc_type="periodic")
    return spline(np.arange(n_angles) * (circumference_mm / n_angles))


def remove_spikes(
    r_um: np.ndarray, *, threshold_um: float = 20.0, window: int = 5
) -> tuple[np.ndarray, int]:
    """Replace isolated spikes by the local median (optional pre-processing).

    A sample is a spike when it differs from the median of the *window* samples centred on it
    (circularly) by more than *threshold_um* [µm]; such samples are replaced by that median.
    Default parameters: window 5 samples, threshold 20 µm.  Returns the cleaned profile and
    the number of samples replaced.
    """
    from scipy.ndimage import median_filter

    r = np.asarray(r_um, dtype=float)
    med = median_filter(r, size=window, mode="wrap")
    spikes = np.abs(r - med) > threshold_um
    out = np.where(spikes, med, r)
    return out, int(spikes.sum())


def curvature_process(r_um: np.ndarray, spacing_mm: float, radius_mm: float) -> np.ndarray:
    """Curvature processing: the profile seen by a cylinder of radius *radius_mm* [mm].

    As in EN 15610 [1]_, dips narrower than the contact partner's curvature allows are bridged:
    a morphological closing (dilation then erosion) of r(x) by the circular arc
    h(u) = ρ − √(ρ² − u²) [mm] (converted to µm), applied circularly.  The result is ≥ r
    everywhere and equals r where the profile's curvature is below 1/ρ.  Typical ρ: the wheel
    radius (a straight rail against the curved wheel has the same relative curvature).
    """
    r = np.asarray(r_um, dtype=float)
    n = r.shape[0]
    span_um = float(r.max() - r.min())
    # the arc rises above the profile's span beyond u_max: no need to look further
    u_max = min(np.sqrt(2 * radius_mm * span_um / 1000.0 + (span_um / 1000.0) ** 2), radius_mm)
    w = max(int(np.ceil(u_max / spacing_mm)), 1)
    w = min(w, n // 2)
    u = np.arange(-w, w + 1) * spacing_mm
    h_um = 1000.0 * (radius_mm - np.sqrt(np.maximum(radius_mm**2 - u**2, 0.0)))
    idx = (np.arange(n)[:, None] + np.arange(-w, w + 1)[None, :]) % n
    lowest = np.max(r[idx] - h_um[None, :], axis=1)  # disc bottom height at each centre
    return np.min(lowest[idx] + h_um[None, :], axis=1)

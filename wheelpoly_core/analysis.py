"""End-to-end analysis of a wheel roughness profile (the numbers the CLI and the API report).

Pipeline (each step in its own module):

1. revolution check (:func:`wheelpoly_core.profiles.revolution_coverage`): a partial (or
   longer than one) revolution raises :class:`~wheelpoly_core.errors.PartialRevolution` unless
   ``allow_partial``;
2. optional spike removal (:func:`~wheelpoly_core.profiles.remove_spikes`);
3. one revolution at N equally spaced angles: the samples as they are when C = N·Δx, else a
   cubic-spline resampling over exactly C (``circumference_mm`` given, or a longer record
   trimmed to 2πR);
4. closure: the linear drift δ·k/N and the mean are removed
   (:func:`~wheelpoly_core.profiles.remove_closure`; δ is re-fitted with the dips left out,
   so a flat is not taken for drift);
5. order spectrum, order 1 apart, dominant order in ``band``, peak-to-peak with and without
   order 1, flats on the order-1-removed profile, one-third-octave spectrum (optionally after
   curvature processing), and ``oor_mm`` = peak-to-peak radius deviation [mm] (order 1
   included) — the measure checked against EN 15313.

A partial record (``allow_partial``) is analysed on its arc: linear detrend, Hann window,
zero-padded DFT over 2πR (orders refer to the true circumference; exact for a pure tone,
approximate otherwise: Parseval does not hold and the result is marked ``partial``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from wheelpoly_core import defects, profiles, spectra
from wheelpoly_core.errors import InvalidParameter
from wheelpoly_core.profiles import RoughnessProfile

__all__ = [
    "JOIN_EXCLUSION_MM",
    "OOR_DEFINITION",
    "ProfileAnalysis",
    "StartAnalysis",
    "TrackAnalysis",
    "analyze_profile",
    "analyze_start",
]

#: The EN 15313 OOR measure reported as ``oor_mm``.
OOR_DEFINITION = (
    "peak-to-peak radius deviation (max - min of the closure-corrected profile over one "
    "revolution, order 1 included) [mm]"
)


#: On a partial arc, flats closer than this to either end are not reported [mm].
JOIN_EXCLUSION_MM = 100.0

#: The per-track entries of ``ProfileAnalysis.to_dict()["tracks"]`` (several tracks only).
_TRACK_KEYS = ("track_mm", "orders", "peak_to_peak_um", "flats")


@dataclass(frozen=True)
class TrackAnalysis:
    """Analysis of one lateral track (arrays kept for plots; see :class:`ProfileAnalysis`)."""

    track_mm: float | None
    orders: spectra.ProfileOrderSpectrum
    third_octave: spectra.ThirdOctaveSpectrum | None
    profile_um: np.ndarray  # closure-corrected, mean-removed, N angles
    closure_drift_um: float
    peak_to_peak_um: float
    peak_to_peak_without_order1_um: float
    max_deviation_from_mean_um: float
    flats: list[defects.Flat]
    mean_squares_um2: np.ndarray | None  # all orders 0..N//2 (None for a partial arc)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the track, its order rows, peak-to-peak (with and without order 1),
        maximum deviation from the mean, closure drift and flats."""
        return {
            "track_mm": self.track_mm,
            "orders": self.orders.rows(),
            "peak_to_peak_um": self.peak_to_peak_um,
            "flats": [f.to_dict() for f in self.flats],
            "peak_to_peak_without_order1_um": self.peak_to_peak_without_order1_um,
            "max_deviation_from_mean_um": self.max_deviation_from_mean_um,
            "closure_drift_um": self.closure_drift_um,
        }

    def to_pandas(self):
        """The track's order spectrum (:meth:`ProfileOrderSpectrum.to_pandas
        <wheelpoly_core.spectra.ProfileOrderSpectrum.to_pandas>`)."""
        return self.orders.to_pandas()


@dataclass(frozen=True)
class ProfileAnalysis:
    """Result of :func:`analyze_profile`; ``to_dict()`` is the CLI/API JSON."""

    n_samples: int
    n_angles: int
    circumference_mm: float
    mean_radius_m: float
    radius_source: str
    orders: spectra.ProfileOrderSpectrum
    band: tuple[int, int]
    dominant_order: int | None
    peak_to_peak_um: float
    peak_to_peak_without_order1_um: float
    oor_mm: float
    flats: list[defects.Flat]
    third_octave: spectra.ThirdOctaveSpectrum | None
    partial: bool
    revolution: profiles.RevolutionCheck
    tracks: list[TrackAnalysis]
    processing: dict[str, Any]
    warnings: list[str] = field(default_factory=list)

    def reconstruct(self, orders, n_angles: int | None = None) -> np.ndarray:
        """Profile [µm] from the chosen orders of the first track (for plots)."""
        return spectra.reconstruct(self.tracks[0].orders, orders, n_angles or self.n_angles)

    def to_dict(self) -> dict[str, Any]:
        rows = self.orders.rows()
        o1 = rows[0] if rows else None
        d: dict[str, Any] = {
            "n_samples": self.n_samples,
            "n_angles": self.n_angles,
            "circumference_mm": self.circumference_mm,
            "mean_radius_m": self.mean_radius_m,
            "radius_source": self.radius_source,
            "orders": rows,
            "band": list(self.band),
            "dominant_order": self.dominant_order,
            "order1": o1,
            "peak_to_peak_um": self.peak_to_peak_um,
            "peak_to_peak_without_order1_um": self.peak_to_peak_without_order1_um,
            "oor_mm": self.oor_mm,
            "oor_definition": OOR_DEFINITION,
            "flats": [f.to_dict() for f in self.flats],
            "third_octave": self.third_octave.rows() if self.third_octave is not None else [],
            "partial": self.partial,
            "revolution": self.revolution.to_dict(),
            "closure_drift_um": [t.closure_drift_um for t in self.tracks],
            "processing": self.processing,
            "warnings": list(self.warnings),
        }
        if len(self.tracks) > 1:
            d["tracks"] = [
                {k: v for k, v in t.to_dict().items() if k in _TRACK_KEYS} for t in self.tracks
            ]
        return d

    def to_pandas(self):
        """The order spectrum (energetic mean over the tracks): a DataFrame indexed by
        ``order`` (:meth:`ProfileOrderSpectrum.to_pandas
        <wheelpoly_core.spectra.ProfileOrderSpectrum.to_pandas>`)."""
        return self.orders.to_pandas()


def _resample(x, r, c_mm: float, m: int) -> np.ndarray:
    """Cubic spline (not periodic: the drift is still in) at x_j = x_0 + j·C/m, j < m."""
    from scipy.interpolate import CubicSpline

    return CubicSpline(x - x[0], r, bc_type="not-a-knot", extrapolate=True)(
        np.arange(m) * (c_mm / m)
    )


def _arc_fit(x_mm, r, c_mm: float, max_order: int, dx: float):
    """Order estimate from a partial arc: linear detrend, Hann window, zero-padded DFT over C.

    The arc (length L < C) is detrended (line through its end means), multiplied by a periodic Hann
    window w, padded with zeros to m = round(C/Δx) samples and transformed; a_n = 2|X_n|/Σw.
    A pure tone of integer order n is recovered exactly; neighbouring orders leak into each
    other over about ±2·C/L orders (the window's main lobe), so orders are approximate.
    """
    from scipy.signal import get_window

    t = x_mm - x_mm[0]
    # the line through the means of the first and last 5 samples: the detrended arc's ends
    # meet, so the circular flat detection sees no step at the join
    k = min(5, max(1, r.shape[0] // 10))
    t0, t1 = t[:k].mean(), t[-k:].mean()
    slope = (r[-k:].mean() - r[:k].mean()) / (t1 - t0)
    icpt = r[:k].mean() - slope * t0
    det = r - (icpt + slope * t)
    w = get_window("hann", r.shape[0])
    m = round(c_mm / dx)
    buf = np.zeros(max(m, r.shape[0]))
    buf[: r.shape[0]] = det * w
    x = np.fft.rfft(buf)[1 : max_order + 1]
    k = np.arange(1, max_order + 1)
    amp = 2.0 * np.abs(x) / w.sum()
    rms = amp / np.sqrt(2)
    spec = spectra.ProfileOrderSpectrum(
        order=k,
        amplitude_um=amp,
        rms_um=rms,
        level_db=spectra.level_db(rms),
        phase_rad=np.angle(x),
        wavelength_mm=c_mm / k,
        circumference_mm=float(c_mm),
    )
    return spec, det, float(slope * c_mm)


@dataclass(frozen=True)
class _Settings:
    """The processing options of one :func:`analyze_profile` call (checked by
    :func:`_check_settings`)."""

    max_order: int
    band: tuple[int, int] | None
    closure_from_order: int
    spikes: bool
    spike_threshold_um: float
    spike_window: int
    curvature_radius_mm: float | None
    third_octave: bool
    flat_options: dict[str, Any]
    flats: bool = True


@dataclass(frozen=True)
class _Circle:
    """The revolution the tracks are analysed over (from :func:`_choose_circle`)."""

    circumference_mm: float
    source: str
    partial: bool
    resample: bool
    n_angles: int
    radius_for_flats_mm: float


def _check_settings(
    profile: RoughnessProfile, s: _Settings, circumference_mm: float | None
) -> _Settings:
    """Refuse options that cannot apply to *profile* (InvalidParameter naming the field);
    the settings with ``max_order`` an int and ``band`` filled in (default (2, max_order))."""
    max_order = int(s.max_order)
    if max_order < 1:
        raise InvalidParameter("must be ≥ 1", field="max_order")
    if max_order > profile.n_samples // 4:
        raise InvalidParameter(
            f"{max_order} exceeds N/4 = {profile.n_samples // 4} for {profile.n_samples} samples",
            field="max_order",
        )
    crv = s.curvature_radius_mm
    if crv is not None and not (np.isfinite(crv) and 10.0 <= crv <= 10_000.0):
        raise InvalidParameter(f"{crv:g} mm outside 10–10 000 mm", field="curvature_radius_mm")
    if s.spikes and not (s.spike_threshold_um > 0 and s.spike_window >= 3):
        raise InvalidParameter(
            "spike threshold must be > 0 µm and the window ≥ 3 samples", field="spike_threshold_um"
        )
    band = tuple(s.band) if s.band is not None else (min(2, max_order), max_order)
    if len(band) != 2 or not 1 <= band[0] <= band[1] <= max_order:
        raise InvalidParameter(f"band {band} must satisfy 1 ≤ low ≤ high ≤ max_order", field="band")
    if circumference_mm is not None:
        c = float(circumference_mm)
        span = (profile.n_samples + 1) * profile.spacing_mm
        if not np.isfinite(c) or c <= 0 or c > span:
            raise InvalidParameter(
                f"{c:g} mm must be positive and ≤ the record length + Δx ({span:g} mm)",
                field="circumference_mm",
            )
    return replace(s, max_order=max_order, band=(int(band[0]), int(band[1])))


def _check_revolution(
    profile: RoughnessProfile,
    radius_m: float | None,
    circumference_mm: float | None,
    tolerance: float,
    allow_partial: bool,
    warnings: list[str],
) -> profiles.RevolutionCheck:
    """Step 1: the revolution check against the given radius (or the given circumference);
    raise PartialRevolution unless *allow_partial*; warn when unverified."""
    ref_radius = radius_m
    if ref_radius is None and circumference_mm is not None:
        ref_radius = float(circumference_mm) / (2e3 * np.pi)  # the given C is the reference
    check = profiles.revolution_coverage(profile, ref_radius, tolerance=tolerance)
    if check.status in ("partial", "over") and not allow_partial:
        profiles.require_full_revolution(check)
    if check.status == "unverified":
        warnings.append(
            "revolution completeness not verified: no wheel radius given "
            f"(record length {check.measured_circumference_mm:g} mm taken as one circumference)"
        )
    return check


def _choose_circle(
    profile: RoughnessProfile,
    check: profiles.RevolutionCheck,
    circumference_mm: float | None,
    warnings: list[str],
) -> _Circle:
    """Step 3: the circumference C analysed (given, 2πR for an over-long or partial record,
    else N·Δx), whether the record is resampled to round(C/Δx) angles, and the radius for
    the flat conventions (the reference radius, else C/2π)."""
    dx = profile.spacing_mm
    partial = check.status == "partial"
    if circumference_mm is not None:
        c = float(circumference_mm)
        source = "circumference_mm"
    elif check.status == "over":
        c = check.reference_circumference_mm
        source = "radius_m"
        warnings.append(
            f"record is {100 * check.coverage:.1f} % of 2πR: trimmed to one circumference"
        )
    elif partial:
        c = check.reference_circumference_mm
        source = "radius_m"
        warnings.append(
            f"partial revolution ({100 * check.coverage:.1f} % of 2πR = {c:.1f} mm): orders "
            "estimated from the Hann-windowed arc zero-padded to 2πR (approximate, ±2 orders "
            "of leakage); peak-to-peak and flats cover the arc only (no flats reported within "
            f"{JOIN_EXCLUSION_MM:g} mm of its ends)"
        )
    else:
        c = profile.circumference_mm
        source = "measured_circumference"
    resample = (not partial) and (abs(c - profile.n_samples * dx) > 1e-9 * c)
    radius_ref_m = (
        None
        if check.reference_circumference_mm is None
        else (check.reference_circumference_mm / (2e3 * np.pi))
    )
    return _Circle(
        circumference_mm=c,
        source=source,
        partial=partial,
        resample=resample,
        n_angles=round(c / dx) if resample else profile.n_samples,
        radius_for_flats_mm=1000.0 * (radius_ref_m if radius_ref_m else c / (2e3 * np.pi)),
    )


def _processing_record(s: _Settings, circle: _Circle) -> dict[str, Any]:
    """What was applied, with its parameters (``ProfileAnalysis.processing``)."""
    return {
        "closure": {
            "method": "ramp fitted to orders above, re-fitted without the dips",
            "from_order": max(s.closure_from_order, s.max_order),
        },
        "resampled": bool(circle.resample),
        "spike_removal": (
            {"threshold_um": s.spike_threshold_um, "window_samples": s.spike_window}
            if s.spikes
            else None
        ),
        "curvature_processing": (
            {"radius_mm": s.curvature_radius_mm} if s.curvature_radius_mm else None
        ),
    }


@dataclass(frozen=True, eq=False)
class _Revolution:
    """One track over one revolution, before the flats: its order spectrum, the periodic
    profile p, p without order 1, the drift, p's rfft (None for an arc), the mean squares
    of all orders (None for an arc) and the options for the flat search."""

    orders: spectra.ProfileOrderSpectrum
    profile_um: np.ndarray
    without_order1_um: np.ndarray
    drift_um: float
    spectrum: np.ndarray | None
    mean_squares_um2: np.ndarray | None
    flat_options: dict[str, Any]


def _arc_revolution(x: np.ndarray, r: np.ndarray, s: _Settings, c: float, dx: float):
    """Step 4 for a partial arc: the windowed, zero-padded order estimate (:func:`_arc_fit`)."""
    spec, p, drift = _arc_fit(x, r, c, s.max_order, dx)
    o1 = spec.amplitude_um[0] * np.cos(2 * np.pi * (x - x[0]) / c + spec.phase_rad[0])
    p = p - np.mean(p)
    return _Revolution(spec, p, p - o1, drift, None, None, s.flat_options)


def _full_revolution(x: np.ndarray, r: np.ndarray, s: _Settings, circle: _Circle):
    """Steps 3–5 for a full revolution: resample if needed, closure, order spectrum; the
    flat search is handed p's spectrum without order 1 and the closure fit's first pass."""
    c, m = circle.circumference_mm, circle.n_angles
    rr = _resample(x, r, c, m) if circle.resample else r
    closure = profiles.fit_closure(rr, from_order=max(s.closure_from_order, s.max_order))
    p, fft_p = closure.profile_um, closure.spectrum
    spec = spectra.order_spectrum(fft_p, m, c, max_order=s.max_order)
    # p_wo1's spectrum is p's without order 1; the closure fit's first pass is the flat
    # search's when it kept δ₀ (detect_flats checks the orders and options)
    fft_wo1 = fft_p.copy()
    fft_wo1[1] = 0.0
    return _Revolution(
        orders=spec,
        profile_um=p,
        without_order1_um=p - spectra.reconstruct(spec, [1], m),
        drift_um=closure.drift_um,
        spectrum=fft_p,
        mean_squares_um2=spectra.mean_squares(fft_p, m),
        flat_options={"spectrum": fft_wo1, "first_pass": closure.flat_first_pass, **s.flat_options},
    )


def _track_flats(
    rev: _Revolution, x: np.ndarray, circle: _Circle, dx: float, track_mm: float | None
) -> list[defects.Flat]:
    """Step 5: flats on the order-1-removed profile (on an arc, none within
    :data:`JOIN_EXCLUSION_MM` of its ends), tagged with the track."""
    flats, _ = defects.detect_flats(
        rev.without_order1_um,
        dx if circle.partial else circle.circumference_mm / circle.n_angles,
        radius_mm=circle.radius_for_flats_mm,
        start_mm=float(x[0]),
        **rev.flat_options,
    )
    if circle.partial:
        # the arc is searched as if closed: its join is not a measured surface, so dips
        # within JOIN_EXCLUSION_MM of either end are not reported
        lo, hi = x[0] + JOIN_EXCLUSION_MM, x[-1] - JOIN_EXCLUSION_MM
        flats = [f for f in flats if lo <= f.position_mm <= hi]
    if track_mm is not None:
        flats = [defects.Flat(**{**f.to_dict(), "track_mm": track_mm}) for f in flats]
    return flats


def _track_third_octave(
    rev: _Revolution, s: _Settings, circle: _Circle, processing: dict[str, Any]
) -> spectra.ThirdOctaveSpectrum | None:
    """Step 5: the one-third-octave spectrum (after curvature processing if asked; none for
    an arc)."""
    if not s.third_octave or rev.spectrum is None:
        return None
    c, m = circle.circumference_mm, circle.n_angles
    f3 = rev.spectrum
    if s.curvature_radius_mm:
        f3 = np.fft.rfft(profiles.curvature_process(rev.profile_um, c / m, s.curvature_radius_mm))
        f3[0] = 0.0
    return spectra.third_octave(f3, m, c, processing=processing)


def _analyze_track(
    track_mm: float | None,
    r: np.ndarray,
    x: np.ndarray,
    dx: float,
    s: _Settings,
    circle: _Circle,
    processing: dict[str, Any],
    warnings: list[str],
) -> TrackAnalysis:
    """Steps 2–5 for one lateral track."""
    if s.spikes:
        r, n_spikes = profiles.remove_spikes(
            r, threshold_um=s.spike_threshold_um, window=s.spike_window
        )
        if n_spikes:
            warnings.append(f"{n_spikes} spike sample(s) replaced by the local median")
    if circle.partial:
        rev = _arc_revolution(x, r, s, circle.circumference_mm, dx)
    else:
        rev = _full_revolution(x, r, s, circle)
    p = rev.profile_um
    return TrackAnalysis(
        track_mm=track_mm,
        orders=rev.orders,
        third_octave=_track_third_octave(rev, s, circle, processing),
        profile_um=p,
        closure_drift_um=float(rev.drift_um),
        peak_to_peak_um=defects.peak_to_peak_um(p),
        peak_to_peak_without_order1_um=defects.peak_to_peak_um(rev.without_order1_um),
        max_deviation_from_mean_um=defects.max_deviation_from_mean_um(p),
        flats=_track_flats(rev, x, circle, dx, track_mm) if s.flats else [],
        mean_squares_um2=rev.mean_squares_um2,
    )


def _combine_tracks(
    tracks: list[TrackAnalysis], processing: dict[str, Any]
) -> tuple[spectra.ProfileOrderSpectrum, spectra.ThirdOctaveSpectrum | None]:
    """The profile's order and third-octave spectra: the one track's, or the energetic mean
    over the tracks (mean of the mean squares)."""
    if len(tracks) == 1:
        return tracks[0].orders, tracks[0].third_octave
    orders = spectra.energetic_mean([t.orders for t in tracks])
    tos = [t.third_octave for t in tracks if t.third_octave is not None]
    to = None
    if tos:
        ms = np.mean([t.mean_square_um2 for t in tos], axis=0)
        with np.errstate(divide="ignore"):
            to = spectra.ThirdOctaveSpectrum(
                tos[0].wavelength_mm, tos[0].centre_mm, 10 * np.log10(ms), ms, processing
            )
    return orders, to


def _dominant_order(orders: spectra.ProfileOrderSpectrum, band: tuple[int, int]) -> int | None:
    """The order of the highest level within *band* (inclusive); None if all are −inf."""
    sel = slice(band[0] - 1, band[1])
    lv = orders.level_db[sel]
    return int(orders.order[sel][int(np.argmax(lv))]) if np.isfinite(lv).any() else None


def analyze_profile(
    profile: RoughnessProfile,
    *,
    radius_m: float | None = None,
    max_order: int = 40,
    band: tuple[int, int] | None = None,
    allow_partial: bool = False,
    circumference_mm: float | None = None,
    revolution_tolerance: float = profiles.REVOLUTION_TOLERANCE,
    closure_from_order: int = 60,
    spikes: bool = False,
    spike_threshold_um: float = 20.0,
    spike_window: int = 5,
    curvature_radius_mm: float | None = None,
    third_octave: bool = True,
    flat_options: dict[str, Any] | None = None,
    flats: bool = True,
) -> ProfileAnalysis:
    """Analyse a roughness profile: order spectrum, peak-to-peak, flats, third-octave bands.

    The steps of the module docstring, each a function: :func:`_check_settings`,
    :func:`_check_revolution` (1), :func:`_choose_circle` (3), per track
    :func:`_analyze_track` (2–5: :func:`_full_revolution` or :func:`_arc_revolution`,
    :func:`_track_flats`, :func:`_track_third_octave`), then :func:`_combine_tracks` and
    :func:`_dominant_order`.

    Parameters
    ----------
    profile : RoughnessProfile
    radius_m : float, optional
        Wheel rolling radius [m] (measured or nominal): checks that the record is one
        revolution (coverage N·Δx/2πR within ``revolution_tolerance``) and gives the radius
        for the flat conventions.  Without it (and without ``metadata["nominal_radius_m"]``)
        completeness is *unverified* and a warning says so.
    max_order : int
        Highest order reported (default 40).
    band : (int, int), optional
        Orders searched for the dominant polygon order, inclusive (default (2, max_order)).
    allow_partial : bool
        Analyse a partial (or over-long) record instead of raising PartialRevolution.
    circumference_mm : float, optional
        Exact circumference C [mm] when C/Δx is not an integer (e.g. from a measured radius);
        default C = N·Δx.  The record is resampled to round(C/Δx) angles over exactly C.
    revolution_tolerance : float
        See :func:`wheelpoly_core.profiles.revolution_coverage`.
    closure_from_order : int
        Orders above max(this, max_order) identify the closure drift.
    spikes, spike_threshold_um, spike_window
        Optional spike removal before everything else (default off; 20 µm, 5 samples).
    curvature_radius_mm : float, optional
        Curvature processing radius [mm] for the third-octave spectrum only (default off).
    third_octave : bool
        Compute the one-third-octave spectrum.
    flat_options : dict, optional
        Keyword arguments for :func:`wheelpoly_core.defects.detect_flats`.
    flats : bool
        Search for flats (default).  ``False`` skips the search (``flats`` is then empty,
        not "none found"): for a caller that reads only the orders and the tracks' profiles,
        e.g. a forecast's start, where the search is ~60 % of the analysis.
    """
    settings = _Settings(
        max_order=max_order,
        band=band,
        closure_from_order=closure_from_order,
        spikes=spikes,
        spike_threshold_um=spike_threshold_um,
        spike_window=spike_window,
        curvature_radius_mm=curvature_radius_mm,
        third_octave=third_octave,
        flat_options=dict(flat_options or {}),
        flats=bool(flats),
    )
    s = _check_settings(profile, settings, circumference_mm)
    warnings: list[str] = []
    check = _check_revolution(
        profile, radius_m, circumference_mm, revolution_tolerance, allow_partial, warnings
    )
    circle = _choose_circle(profile, check, circumference_mm, warnings)
    processing = _processing_record(s, circle)
    track_ids = (
        [None] * profile.n_tracks
        if profile.track_mm is None
        else [float(t) for t in profile.track_mm]
    )
    x, dx = profile.position_mm, profile.spacing_mm
    results = [
        _analyze_track(tid, r, x, dx, s, circle, processing, warnings)
        for tid, r in zip(track_ids, profile.tracks(), strict=True)
    ]
    orders, to = _combine_tracks(results, processing)
    c = circle.circumference_mm
    p2p = max(t.peak_to_peak_um for t in results)
    return ProfileAnalysis(
        n_samples=profile.n_samples,
        n_angles=circle.n_angles,
        circumference_mm=float(c),
        mean_radius_m=float(c / (2e3 * np.pi)),
        radius_source=circle.source,
        orders=orders,
        band=s.band,
        dominant_order=_dominant_order(orders, s.band),
        peak_to_peak_um=p2p,
        peak_to_peak_without_order1_um=max(t.peak_to_peak_without_order1_um for t in results),
        oor_mm=p2p / 1000.0,
        flats=sorted((f for t in results for f in t.flats), key=lambda f: -f.depth_mm),
        third_octave=to,
        partial=bool(circle.partial),
        revolution=check,
        tracks=results,
        processing=processing,
        warnings=warnings,
    )


@dataclass(frozen=True, eq=False)
class _StartTrack:
    """A track of a :class:`StartAnalysis`: its closure-corrected profile."""

    profile_um: np.ndarray


@dataclass(frozen=True, eq=False)
class StartAnalysis:
    """What :func:`wheelpoly_core.prognosis.trajectory.start_profile` reads of a
    :class:`ProfileAnalysis` (from :func:`analyze_start`): the order spectrum, each track's
    closure-corrected profile, N angles and the mean radius; never partial."""

    orders: spectra.ProfileOrderSpectrum
    tracks: list[_StartTrack]
    n_angles: int
    mean_radius_m: float
    partial: bool = False

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: N angles, the mean radius [m], the order rows and each track's
        profile [µm] (for inspection; a forecast reads the object)."""
        return {
            "n_angles": self.n_angles,
            "mean_radius_m": self.mean_radius_m,
            "orders": self.orders.rows(),
            "partial": self.partial,
            "tracks": [{"profile_um": np.asarray(t.profile_um, float).tolist()}
                       for t in self.tracks],
        }  # fmt: skip


def analyze_start(
    profile: RoughnessProfile,
    *,
    radius_m: float | None = None,
    max_order: int = 40,
    band: tuple[int, int] | None = None,
    circumference_mm: float | None = None,
    revolution_tolerance: float = profiles.REVOLUTION_TOLERANCE,
    closure_from_order: int = 60,
) -> StartAnalysis:
    """The part of :func:`analyze_profile` (``allow_partial=False``, no spikes, no
    third-octave bands, no flats) that a forecast's start reads, bit for bit:
    ``start_profile(analyze_start(p, **kw))`` equals ``start_profile(analyze_profile(p,
    third_octave=False, flats=False, **kw))`` array for array, and the same errors are raised
    (the same checks, :func:`_check_settings`, :func:`_check_revolution`, run first).

    Left out: the peak-to-peak values, the profile without order 1, the mean squares, the
    processing record and the warnings; the closure is :func:`wheelpoly_core.profiles.
    closure_profile` (the robust fit's δ without its first-pass residual when that provably
    holds no dip, see :func:`wheelpoly_core.profiles._first_pass_clear`).
    """
    settings = _Settings(
        max_order=max_order,
        band=band,
        closure_from_order=closure_from_order,
        spikes=False,
        spike_threshold_um=20.0,
        spike_window=5,
        curvature_radius_mm=None,
        third_octave=False,
        flat_options={},
        flats=False,
    )
    s = _check_settings(profile, settings, circumference_mm)
    warnings: list[str] = []
    check = _check_revolution(
        profile, radius_m, circumference_mm, revolution_tolerance, False, warnings
    )
    circle = _choose_circle(profile, check, circumference_mm, warnings)
    c, m = circle.circumference_mm, circle.n_angles
    x = profile.position_mm
    from_order = max(s.closure_from_order, s.max_order)
    tracks, orders = [], []
    for r in profile.tracks():
        rr = _resample(x, r, c, m) if circle.resample else r
        p, fft_p = profiles.closure_profile(rr, from_order=from_order)
        tracks.append(_StartTrack(p))
        orders.append(spectra.order_spectrum(fft_p, m, c, max_order=s.max_order))
    return StartAnalysis(
        orders=orders[0] if len(orders) == 1 else spectra.energetic_mean(orders),
        tracks=tracks,
        n_angles=m,
        mean_radius_m=float(c / (2e3 * np.pi)),
    )

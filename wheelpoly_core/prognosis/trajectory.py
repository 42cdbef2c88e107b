"""The trajectory of a forecast: the starting profile, the per-order level model versus
distance and the predicted profile's out-of-round value.

- :class:`StartProfile` / :func:`start_profile`: the latest profile's orders and spectrum
  (d = 0 of a forecast).
- :class:`LevelModel`: the level change of every order at distance d, in three scenarios
  (``mid``, ``low``, ``high``: the band's central curve and its two ends).
- :func:`oor_function`: the predicted profile's peak-to-peak [mm] at distances d, i.e. the
  latest profile with each order's complex amplitude scaled by 10^(ΔL_n(d)/20)
  (p(θ, d) = p₀(θ) + Σ_n (f_n(d) − 1)·c_n(θ), c_n the order-n part of p₀: the same numbers as
  the inverse DFT of the scaled spectrum; its extremes by the compiled kernel of
  :mod:`._oor_kernel`, which evaluates only the angles that may hold them).
- :class:`Trajectory`: the predicted levels, band maximum and OOR on the forecast's grid.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wheelpoly_core.errors import InvalidParameter

__all__ = [
    "MAX_LEVEL_DB",
    "LevelModel",
    "MixtureLevelModel",
    "OorBasis",
    "StartProfile",
    "Trajectory",
    "oor_basis",
    "oor_function",
    "oor_of_offsets",
    "start_profile",
]

#: Highest level a predicted order may reach [dB re 1 µm] (200 dB = 10 km rms: every limit is
#: crossed long before; it only keeps absurd extrapolations finite).
MAX_LEVEL_DB = 200.0
#: The scenarios of a level model: the central curve and the band's two ends.
SCENARIOS = ("mid", "low", "high")


@dataclass(frozen=True)
class StartProfile:
    """The starting state of a forecast: the latest profile's orders and its spectrum.

    Attributes
    ----------
    order : ndarray of int, (J,)
        1 … n_max.
    amplitude_um : ndarray, (J,)
        0-peak amplitude of each order [µm] (energetic mean over tracks).
    level_db : ndarray, (J,)
    track_spectra : ndarray, complex, (n_tracks, N//2 + 1)
        ``rfft`` of each track's closure-corrected profile (N angles).
    n_angles : int
    radius_m : float
        Mean rolling radius of the profile [m].
    track_profiles_um : ndarray, (n_tracks, N), optional
        Each track's closure-corrected profile (the inverse DFT of the closure fit's
        spectrum, of which ``track_spectra`` is the DFT): p₀ of :func:`oor_basis` without
        an inverse DFT (None: ``irfft(track_spectra)``, equal to rounding).
    """

    order: np.ndarray
    amplitude_um: np.ndarray
    level_db: np.ndarray
    track_spectra: np.ndarray
    n_angles: int
    radius_m: float
    track_profiles_um: np.ndarray | None = field(default=None, repr=False, compare=False)


def start_profile(analysis) -> StartProfile:
    """The :class:`StartProfile` of a :class:`wheelpoly_core.analysis.ProfileAnalysis`."""
    if analysis.partial:
        raise InvalidParameter(
            "a partial revolution cannot start a forecast (its profile is not periodic)",
            field="profile",
        )
    profiles = np.stack([np.asarray(t.profile_um, dtype=float) for t in analysis.tracks])
    return StartProfile(
        order=np.asarray(analysis.orders.order, dtype=int),
        amplitude_um=np.asarray(analysis.orders.amplitude_um, dtype=float),
        level_db=np.asarray(analysis.orders.level_db, dtype=float),
        track_spectra=np.stack([np.fft.rfft(p) for p in profiles]),
        n_angles=int(analysis.n_angles),
        radius_m=float(analysis.mean_radius_m),
        track_profiles_um=profiles,
    )


@dataclass(frozen=True)
class Trajectory:
    """Predicted levels versus distance (grid of ``n_points`` over the horizon).

    Arrays: ``distance_km`` (P,); ``level_db``, ``level_low_db``, ``level_high_db`` (P, J) for
    the band ``orders`` (J,); ``band_max_db`` and its band (P,); ``oor_mm`` and its band (P,).
    """

    distance_km: np.ndarray
    mileage_km: np.ndarray
    orders: np.ndarray
    level_db: np.ndarray
    level_low_db: np.ndarray
    level_high_db: np.ndarray
    band_max_db: np.ndarray
    band_max_low_db: np.ndarray
    band_max_high_db: np.ndarray
    oor_mm: np.ndarray
    oor_low_mm: np.ndarray
    oor_high_mm: np.ndarray

    def to_pandas(self):
        """One row per distance: mileage, band maximum and its band, OOR and its band."""
        import pandas as pd

        return pd.DataFrame(
            {
                "distance_km": self.distance_km,
                "mileage_km": self.mileage_km,
                "band_max_db": self.band_max_db,
                "band_max_low_db": self.band_max_low_db,
                "band_max_high_db": self.band_max_high_db,
                "oor_mm": self.oor_mm,
                "oor_low_mm": self.oor_low_mm,
                "oor_high_mm": self.oor_high_mm,
            }
        )

    def to_dict(self) -> dict[str, Any]:
        def r(a, nd=4):
            return np.round(np.asarray(a, dtype=float), nd).tolist()

        return {
            "distance_km": r(self.distance_km, 1),
            "mileage_km": r(self.mileage_km, 1),
            "orders": [int(o) for o in self.orders],
            "level_db": r(self.level_db),
            "level_low_db": r(self.level_low_db),
            "level_high_db": r(self.level_high_db),
            "band_max_db": r(self.band_max_db),
            "band_max_low_db": r(self.band_max_low_db),
            "band_max_high_db": r(self.band_max_high_db),
            "oor_mm": r(self.oor_mm, 6),
            "oor_low_mm": r(self.oor_low_mm, 6),
            "oor_high_mm": r(self.oor_high_mm, 6),
        }


@dataclass(frozen=True)
class LevelModel:
    """Per-order level model of the module docstring (all orders 1 … n_max)."""

    level0: np.ndarray  # L_n(0) [dB]
    rate: np.ndarray  # m·g_n [dB per 10³ km]
    up: np.ndarray  # (m_high − m)·g_n
    down: np.ndarray  # (m − m_low)·g_n
    noise: np.ndarray  # z·σ_n [dB]

    def offsets(self, d_km: np.ndarray, which: str) -> np.ndarray:
        """Level change [dB] of every order at distances d (P,) → (P, J)."""
        return self.offsets_all(d_km, (which,))[which]

    def offsets_all(self, d_km: np.ndarray, whiches=SCENARIOS) -> dict[str, np.ndarray]:
        """{which: :meth:`offsets` (d, which)} of the scenarios *whiches*, the central curve
        computed once (the same values, each a fresh array)."""
        d = np.asarray(d_km, dtype=float)[:, None] / 1e3
        mid = self.rate * d
        out = {}
        n2 = self.__dict__.get("_noise2")  # noise², once per model (not a field)
        if n2 is None and whiches != ("mid",):
            n2 = self.noise**2
            object.__setattr__(self, "_noise2", n2)
        if "high" in whiches:
            out["high"] = mid + np.sqrt((self.up * d) ** 2 + n2)
        if "low" in whiches:
            out["low"] = mid - np.sqrt((self.down * d) ** 2 + n2)
        if "mid" in whiches:
            out["mid"] = mid
        return out


@dataclass(frozen=True)
class MixtureLevelModel:
    """Per-order level model of a shape mixture (:mod:`wheelpoly_core.prognosis.model_choice`):
    the band orders follow Σ_s w_s Δ_s(d), the others the physics ``base``; the band is the
    conformal half-width w(d) of the band maximum on every band order when there is one
    (``conformal``), else the model's: √(w_phys·(Δm g d)² + Σ_s w_s (Δ_s − Δ̄)² + (zσ)²)
    (the multiplier's, the shapes' spread and the measurement noise)."""

    base: LevelModel
    band_idx: np.ndarray
    components: tuple  # ((weight, Δ callable u_km → (P, J)), ...)
    physics_weight: float
    conformal: Any = None
    #: optional u → [Δ of each component] in one pass (the components' own values), a list
    #: or the (S, P, J) array of them stacked in the order of ``components``
    batch: Callable[[np.ndarray], Any] | None = field(default=None, repr=False, compare=False)
    _memo: dict = field(default_factory=dict, repr=False, compare=False)
    #: :meth:`_fixed`'s (not an argument: a ``dataclasses.replace`` starts with its own)
    _const: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def level0(self) -> np.ndarray:
        return self.base.level0

    def _mix(self, d: np.ndarray):
        """(Σ w Δ, Σ w (Δ − Δ̄)²) of the band orders at d; the distances of the last few
        calls are kept (the trajectory grid is asked for by every scenario and threshold)."""
        key = d.tobytes()
        hit = self._memo.get(key)
        if hit is None:
            vals = None if self.batch is None else self.batch(d)
            spread2 = None
            if isinstance(vals, np.ndarray):  # stacked (S, P, J): the sums below in one
                # reduction each, over the components in order from 0.0 (initial): the
                # same additions of the same products as the sums of the list
                w = self._fixed()["w"]
                mix = np.add.reduce(w * vals, axis=0, initial=0.0)
                if self.conformal is None:
                    spread2 = np.add.reduce(w * (vals - mix) ** 2, axis=0, initial=0.0)
            else:
                if vals is None:
                    parts = [(w, f(d)) for w, f in self.components]
                else:
                    parts = list(zip((w for w, _ in self.components), vals, strict=True))
                mix = sum(w * v for w, v in parts)
                if self.conformal is None:
                    spread2 = sum(w * (v - mix) ** 2 for w, v in parts)
            if len(self._memo) >= 8:
                self._memo.pop(next(iter(self._memo)))
            hit = self._memo[key] = (mix, spread2)
        return hit

    def _fixed(self) -> dict:
        """What every call uses, made on the first: the components' weights (S, 1, 1), the
        band as a slice when its orders are contiguous (the same elements as the index
        array), the base's ends and noise² on the band."""
        f = self._const
        if not f:
            b = np.asarray(self.band_idx)
            if b.ndim == 1 and b.size and np.array_equal(b, np.arange(b[0], b[0] + b.size)):
                f["band"] = slice(int(b[0]), int(b[0]) + b.size)
            else:
                f["band"] = self.band_idx
            f["w"] = np.array([w for w, _ in self.components])[:, None, None]
            f["high"], f["low"] = self.base.up[self.band_idx], self.base.down[self.band_idx]
            f["noise2"] = self.base.noise[self.band_idx] ** 2
        return f

    def offsets(self, d_km: np.ndarray, which: str) -> np.ndarray:
        """Level change [dB] of every order at distances d (P,) → (P, J) of one scenario."""
        return self.offsets_all(d_km, (which,))[which]

    def offsets_all(self, d_km: np.ndarray, whiches=SCENARIOS) -> dict[str, np.ndarray]:
        """{which: :meth:`offsets` (d, which)} of the scenarios *whiches*: the mixture, the
        base's central curve and the conformal half-width computed once (the same values;
        a forecast's crossing searches ask every scenario at each round's probes)."""
        d = np.asarray(d_km, dtype=float)
        outs = self.base.offsets_all(d, whiches)  # high and low made before mid is written
        mix, spread2 = self._mix(d)
        f = self._fixed()
        b = f["band"]
        conf_hw = None
        for which, out in outs.items():
            if which == "mid":
                out[:, b] = mix
                continue
            if self.conformal is not None:
                if conf_hw is None:
                    conf_hw = self.conformal.half_width(d)[:, None]
                hw = conf_hw
            else:
                mult = np.multiply.outer(d / 1e3, f[which]) ** 2 * self.physics_weight
                hw = np.sqrt(mult + spread2 + f["noise2"])
            out[:, b] = mix + hw if which == "high" else mix - hw
        return outs


#: Largest m·n·k of one matrix product kept below OpenBLAS's threading threshold (65 536 ×
#: GEMM_MULTITHREAD_THRESHOLD 4): a forecast's products are small, and on a busy 2-core
#: server the BLAS threads cost several times what they save (decision note forecast_jobs.md).
_MATMUL_CHUNK_MNK = 262_144


def _unthreaded_matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b for (P, J) @ (J, M), in column blocks of at most :data:`_MATMUL_CHUNK_MNK`
    multiply-adds each (each block is one single-threaded BLAS call)."""
    p, j = a.shape
    m = b.shape[1]
    if p * j * m <= _MATMUL_CHUNK_MNK:
        return a @ b
    cols = max(16, _MATMUL_CHUNK_MNK // max(1, p * j))
    out = np.empty((p, m), dtype=np.result_type(a, b))
    for c in range(0, m, cols):
        np.matmul(a, b[:, c : c + cols], out=out[:, c : c + cols])
    return out


#: Most angles at which a predicted profile's peak-to-peak is evaluated: a profile with more
#: samples is evaluated at every ``ceil(N / _MAX_OOR_ANGLES)``-th of them (device profiles
#: at ≈ 1 mm spacing, N ≈ 2 700, are evaluated at every sample). Bounds the forecast's memory
#: to a few MB whatever the upload's sample count (an upload's peak memory must stay a small
#: multiple of its body); the missed peak between kept samples of a spacing Δθ is at most
#: 1 − cos(nΔθ/2) of an order-n amplitude (< 0.4 % for n ≤ 60 at 4 096 angles).
_MAX_OOR_ANGLES = 4096
#: Orders of :func:`oor_basis`'s recurrence between two direct evaluations of e^{inθ}.
_OOR_RESEED = 16


class OorBasis:
    """The pieces of a start profile that every scenario's predicted profile is built from.

    ``p0`` is the latest profile (T·N' kept angles, flattened) and ``basis`` its orders
    1 … J as (J, T·N') rows, c_n(θ) = (2/N)·|X_n|·cos(nθ + arg X_n) (n < N/2), so that
    p(θ, d) = p₀(θ) + Σ_n (f_n(d) − 1)·c_n(θ) — the inverse DFT of the scaled spectrum.
    One per forecast: the scenarios share it (three copies were the largest allocation of
    an upload: 40 orders × 4 096 angles × 8 B = 1.3 MB each). Made by :func:`oor_basis`,
    the basis is kept segment by segment and made where :func:`oor_of_offsets` needs it
    (``basis`` makes the rest); given whole (``OorBasis(p0, basis, n_tracks, n_kept)``),
    it is used as it is (every angle evaluated).
    """

    __slots__ = ("_args", "n_kept", "n_tracks", "p0")

    def __init__(self, p0, basis, n_tracks, n_kept, args=None):
        self.p0, self.n_tracks, self.n_kept = p0, n_tracks, n_kept
        if args is None:  # given whole: one segment per track, always evaluated
            j, t, n = basis.shape[0], n_tracks, n_kept
            blocks = np.ascontiguousarray(basis.reshape(j, t, n).transpose(1, 0, 2))
            z = np.zeros((j, t))
            c = np.array([n // 2])
            lazy = (blocks, np.ones(1, np.uint8), np.zeros(n), z, z, _OOR_RESEED)
            bcd = np.hstack([basis[:, np.arange(t) * n + n // 2], z])
            args = (bcd, *lazy, *_segments(p0, t, n, np.array([0]), np.array([n]), c, z, 0.0))
        self._args = args

    @property
    def basis(self) -> np.ndarray:
        """The whole (J, T·N') basis (the segments not yet made made first)."""
        from wheelpoly_core.prognosis._oor_kernel import fill_segment

        _, blocks, done, theta, xr, xi, reseed, _, t, g_n, _, starts, ends = self._args[:13]
        for g in np.flatnonzero(done == 0):
            fill_segment(blocks, g, g_n, starts, ends, theta, xr, xi, reseed)
        done[:] = 1
        j, s = blocks.shape[1], blocks.shape[2]
        whole = blocks.reshape(t, g_n, j, s).transpose(2, 0, 1, 3).reshape(j, t, g_n * s)
        return np.ascontiguousarray(whole[:, :, : self.n_kept]).reshape(j, -1)

    def kernel_args(self) -> tuple:
        """(the centres' basis and derivative rows side by side (J, 2·T·n_seg), then the
        arguments of :func:`._oor_kernel.peak_to_peak` after the factors and q)."""
        return self._args


def oor_basis(start: StartProfile) -> OorBasis:
    """:class:`OorBasis` of *start* (angles kept: every ``ceil(N / _MAX_OOR_ANGLES)``-th).

    c_n(θ) = Re((2/N) X_n e^{inθ}) = (2/N)|X_n| cos(nθ + arg X_n), the factors e^{inθ} by
    the recurrence e^{i(n+1)θ} = e^{inθ}·e^{iθ}, re-seeded by cos and sin of (n+1)θ every
    :data:`_OOR_RESEED` orders (one complex product per value instead of a cosine; equal to
    the cosines of nθ + φ_n to ≈ 1e-14 of the largest |c_n|, the rounding of nθ itself);
    made segment by segment where the kernel of :func:`oor_of_offsets` needs them.
    """
    from wheelpoly_core.prognosis._oor_kernel import centre_rows

    n_max = int(start.order[-1])
    x0 = start.track_spectra
    n_full = start.n_angles
    stride = -(-n_full // _MAX_OOR_ANGLES)  # every sample up to 4 096 angles
    # p₀ = irfft(X): the start's profiles themselves when it has them (X is their DFT: the
    # same to rounding, ≤ 1e-15 of max |p₀|, without a transform of N ≈ 2 800 — a length
    # with a large prime factor, ≈ 0.2 ms)
    p0 = getattr(start, "track_profiles_um", None)
    if p0 is None or np.shape(p0) != (x0.shape[0], n_full):
        p0 = np.fft.irfft(x0, n=n_full, axis=-1)
    p0 = p0[:, ::stride]  # (T, N')
    theta = 2.0 * np.pi * np.arange(0, n_full, stride) / n_full  # (N',)
    xs = (2.0 / n_full) * x0[:, 1 : n_max + 1].T  # (J, T): (2/N) X_n
    n_tracks, n_kept = x0.shape[0], theta.size
    xr, xi = np.ascontiguousarray(xs.real), np.ascontiguousarray(xs.imag)
    starts = np.arange(0, n_kept, _OOR_SEGMENT)
    ends = np.minimum(starts + _OOR_SEGMENT, n_kept)
    centres = starts + (ends - starts) // 2
    p0f = np.ascontiguousarray(p0.reshape(-1))
    blocks = np.empty((n_tracks * starts.size, n_max, _OOR_SEGMENT))  # made where needed
    done = np.zeros(starts.size, np.uint8)
    lazy = (blocks, done, theta, xr, xi, _OOR_RESEED)
    segs = _segments(p0f, n_tracks, n_kept, starts, ends, centres, np.abs(xs),
                     2.0 * np.pi * stride / n_full)  # fmt: skip
    args = (centre_rows(centres, theta, xr, xi, _OOR_RESEED), *lazy, *segs)
    return OorBasis(p0f, None, n_tracks, n_kept, args)


#: Kept angles per segment of :mod:`._oor_kernel` (each segment's centre bounds it; its
#: angles are evaluated only where it may hold the profile's maximum or minimum).
_OOR_SEGMENT = 8


def _segments(p0, n_tracks, n_kept, starts, ends, centres, amp, dtheta):
    """:func:`._oor_kernel.peak_to_peak`'s arguments from p₀ on: the segments (local angles),
    their half-widths, p₀'s extremes per segment and track, the orders' amplitudes a_n
    (J, T), a_n·n², their largest per track and max |p₀|."""
    st = ((np.arange(n_tracks) * n_kept)[:, None] + starts).reshape(-1)
    half = np.maximum(centres - starts, ends - 1 - centres) * dtheta
    order2 = (np.arange(1, amp.shape[0] + 1) ** 2.0)[:, None]
    return (
        p0, n_tracks, starts.size, centres, starts, ends, half, 0.5 * half**2,
        np.maximum.reduceat(p0, st), np.minimum.reduceat(p0, st),
        np.ascontiguousarray(amp), np.ascontiguousarray(amp * order2), amp.max(axis=0),
        float(np.abs(p0).max()),
    )  # fmt: skip


def oor_of_offsets(ob: OorBasis, level0: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Peak-to-peak [mm] (P,) of the predicted profiles whose orders' level changes are the
    rows of *offsets* (P, J) [dB] from the levels *level0* (J,) (largest over the tracks;
    levels capped at :data:`MAX_LEVEL_DB`): :func:`oor_function`'s values, row by row the
    same whatever rows are asked together (a forecast's crossing searches ask their probes
    of every scenario in one call)."""
    # the predicted profile of each track: p(θ, d) = p₀(θ) + Σ_n (f_n(d) − 1)·c_n(θ) (see
    # OorBasis): the same numbers as the inverse DFT of the scaled spectrum; its extremes
    # by the compiled kernel of ._oor_kernel, which evaluates only the angles that may hold
    # them (the sum over n in order at each: the peak-to-peak of the profile at every
    # angle exactly; ≤ 1e-15 relative from the matrix product's before, decision in
    # docs/decisions/fleet.md "The tasks' CPU, cut a third time")
    from wheelpoly_core.prognosis._oor_kernel import peak_to_peak

    # levels capped at MAX_LEVEL_DB (no overflow for absurd extrapolations); 10^(off/20) − 1
    # in place on the fresh array (the same operations as 10.0 ** (off / 20.0) - 1.0)
    fac = np.minimum(offsets, MAX_LEVEL_DB - level0, dtype=float)
    np.divide(fac, 20.0, out=fac)
    np.power(10.0, fac, out=fac)
    np.subtract(fac, 1.0, out=fac)
    fac = np.ascontiguousarray(fac)  # (P, J)
    if fac.shape[0] == 0:
        return np.empty(0)
    args = ob.kernel_args()
    qd = _unthreaded_matmul(fac, args[0])  # q and q' at the segments' centres (bounds only)
    return peak_to_peak(fac, qd, *args[1:]) / 1e3


_LevelModel = LevelModel


def oor_function(
    start: StartProfile,
    lm: LevelModel,
    which: str,
    grid: np.ndarray | None = None,
    basis: OorBasis | None = None,
) -> Callable[[np.ndarray], np.ndarray]:
    """d [km] (P,) → peak-to-peak [mm] (P,) of the predicted profile in scenario *which*
    (largest over the tracks; levels capped at :data:`MAX_LEVEL_DB`). Evaluations at the
    array *grid* itself are computed once and kept. *basis*: :func:`oor_basis` of *start*
    when the caller evaluates several scenarios (computed here otherwise)."""
    ob = oor_basis(start) if basis is None else basis  # oor_of_offsets: the formula
    kept: dict[str, np.ndarray] = {}

    def f(d):
        return oor_of_offsets(ob, lm.level0, lm.offsets(d, which))

    def on_grid(d):  # the trajectory grid is evaluated once per scenario
        if grid is not None and d is grid:
            if "grid" not in kept:
                kept["grid"] = f(grid)
            return kept["grid"]
        return f(d)

    return on_grid

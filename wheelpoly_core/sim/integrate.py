"""Public driver of the time-domain engine: validation, static equilibrium, kernel call.

:func:`simulate` builds the coupled system (track matrices, vehicle matrices, Hertz constant,
roughness), solves the static equilibrium of the whole system (Newton on the nonlinear
Hertz springs, at the wheels' start positions and angles), starts from that state with the
quasi-static velocity of the moving vehicle (the static solution convected at speed v, by a
central difference over ±Δt), so no start-up transient pollutes the results, and advances
the compiled kernel of :mod:`wheelpoly_core.sim._kernels`.

:func:`run_numpy` is a plain-numpy transcription of the same step used as the test
reference (also runs with ``NUMBA_DISABLE_JIT=1``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from wheelpoly_core.errors import InvalidParameter
from wheelpoly_core.sim import _kernels
from wheelpoly_core.sim._kernels import N_RES
from wheelpoly_core.sim.contact import hertz_constant, hertz_force
from wheelpoly_core.sim.lateral import LateralModel, lateral_model
from wheelpoly_core.sim.roughness import RailIrregularity, WheelRoughness
from wheelpoly_core.sim.scenario import Scenario
from wheelpoly_core.sim.track import (
    TrackMatrices,
    aligned_pad_count,
    pad_harmonic_fold,
    track_matrices,
)
from wheelpoly_core.sim.vehicle import VehicleMatrices, vehicle_matrices

__all__ = [
    "CoupledSystem",
    "build_system",
    "run_numpy",
    "simulate",
    "start_position_bounds",
    "static_equilibrium",
]

MODEL_VERSION = "wheelpoly-sim 1.0 (Timoshenko modal rails, discrete pads, modal slab on CAM, "
MODEL_VERSION += "10-body vertical vehicle, FE wheelset modes, Hertz, Zhai explicit)"
LATERAL_MODEL_VERSION = "+ lateral 1.0 (S1002/60E1-type profile tables, wheelset lateral/yaw, "
LATERAL_MODEL_VERSION += "bogie and body lateral/yaw with Maxwell yaw dampers, rail lateral "
LATERAL_MODEL_VERSION += "bending and torsion on fastenings, FASTSIM in the tilted plane)"

#: Rows of the lateral output histories (``outs["lat_hist"]``), see ``_kernels``.
LATERAL_HISTORIES = (
    "creepage_x",
    "creepage_y",
    "spin",
    "creep_force_x",
    "creep_force_y",
    "creep_moment",
    "lateral_contact_force",
    "wheelset_lateral_displacement",
    "wheelset_yaw",
    "relative_lateral_displacement",
    "contact_angle",
)

STABILITY_MARGIN = 0.95  # ω_max Δt must stay below 0.95 · 2 (Zhai ψ = φ = 1/2 limit is 2)


@dataclass
class CoupledSystem:
    """Everything the kernel needs, plus the pieces it was built from."""

    scenario: Scenario
    track: TrackMatrices
    vehicle: VehicleMatrices
    c_h: float
    speed: float  # signed velocity of the car along x [m/s]: direction · v
    wheel_x0: np.ndarray  # (8,)
    roughness: WheelRoughness
    irregularity: RailIrregularity
    n_steps: int
    direction: int = 1
    start_position: float = 0.0  # x of the leading wheelset at t = 0 [m]
    lateral: LateralModel | None = None
    lateral_irregularity: RailIrregularity | None = None
    traction_creepage: np.ndarray | None = None  # (8,) steady ξx of traction/braking

    @property
    def lateral_size(self) -> int:
        """Entries of the lateral block appended to the kernel's state (0: vertical model)."""
        return 0 if self.lateral is None else self.lateral.size

    @property
    def kernel_size(self) -> int:
        return self.size + self.lateral_size

    @property
    def n_rail_modes(self) -> int:
        return self.track.n_modes

    @property
    def n_track(self) -> int:
        return self.track.size

    @property
    def size(self) -> int:
        return self.track.size + self.vehicle.size

    @property
    def n_slab_modes(self) -> int:
        return 0 if self.track.slab is None else self.track.slab.n_modes

    @property
    def n_segments(self) -> int:
        return 0 if self.track.slab is None else self.track.slab.n_segments

    def wheel_positions(self, t: float) -> np.ndarray:
        return self.wheel_x0 + self.speed * t

    @property
    def aligned_pads(self) -> int | None:
        """N when the pads lie on the rail's half-bay grid (L = N·d, x₀ = d/2), else None:
        the kernel then uses the exact pad-harmonic fold (``_kernels._pads_folded``)."""
        n = aligned_pad_count(self.scenario.track)
        return n if n is not None and n == self.track.pad_x.size else None

    def kernel_arrays(self, fold: bool = True) -> dict:
        """Arrays and scalars of the compiled kernel; ``fold=False`` forces the general
        pad-shape matrix even on an aligned pad grid (for tests)."""
        tr, ve = self.track, self.vehicle
        rail = tr.rail
        wb = np.sqrt(np.maximum(rail._eig()[0], 0.0))
        slab = tr.slab
        arrays = {
            "K": rail.n_modes,
            "kqq": np.ascontiguousarray(rail.k_qq),
            "kww": np.ascontiguousarray(rail.k_ww),
            "kqw": np.ascontiguousarray(rail.k_qw),
            "cq": np.ascontiguousarray(2 * rail.damping_ratio * wb),
            "shape_scale": rail.shape_scale,
            "a1": math.pi / rail.length,
            "zp": tr.pad_rail_shapes,
            "php": tr.pad_slab_shapes if slab is not None else np.zeros((tr.pad_x.size, 0)),
            "pseg": np.ascontiguousarray(tr.pad_segment, dtype=np.int64),
            "kp": tr.pad_stiffness,
            "cp": tr.pad_damping,
            "n_seg": self.n_segments,
            "ns": self.n_slab_modes,
            "slab_w2": slab.omega2 if slab is not None else np.zeros(0),
            "slab_c": slab.damping if slab is not None else np.zeros(0),
            "nv": ve.size,
            "inv_mass": 1.0 / ve.mass,
            "kv": np.ascontiguousarray(ve.K),
            "cv": np.ascontiguousarray(ve.C),
            "kc": np.hstack([ve.K, ve.C]),  # dense [K C] of the vehicle
            "fg": ve.gravity_force,
            "bc": np.ascontiguousarray(ve.B_contact),
            "bb": np.ascontiguousarray(ve.B_box),
            "br": np.ascontiguousarray(ve.B_rotation),
            "c_h": self.c_h,
            "wheel_x0": np.ascontiguousarray(self.wheel_x0),
            "speed": self.speed,
            "radius": self.scenario.wheelset.wheel_radius,
            "rough": self.roughness.radius_deviation,
            "theta0": self.roughness.initial_angle,
            "irr": self.irregularity.height,
            "irr_dx": self.irregularity.dx,
            "rot_scale": rail.rotation_scale,
            **self._fold_arrays(fold),
            **self._lateral_arrays(),
        }
        # one set of argument types for the compiled kernel (no re-specialisation for a
        # read-only view or an int parameter): writable C-contiguous float64/int64, floats
        for key, val in arrays.items():
            if isinstance(val, np.ndarray):
                dtype = np.int64 if val.dtype.kind in "iu" else np.float64
                arrays[key] = np.require(val, dtype=dtype, requirements=["C", "W"])
            elif key in ("K", "n_seg", "ns", "nv", "n_fold", "lat_on"):
                arrays[key] = int(val)
            else:
                arrays[key] = float(val)
        return arrays

    def _lateral_arrays(self) -> dict:
        """Arrays of the lateral model (:mod:`wheelpoly_core.sim._kernels`); small
        dummies with ``lat_on = 0`` for the vertical model."""
        from wheelpoly_core.wear.fastsim import unit_grid

        lm = self.lateral
        if lm is None:
            z2 = np.zeros((1, 1))
            return {
                "lat_on": 0, "li": np.zeros(4, dtype=np.int64), "lf": np.zeros(15),
                "k_lat_arr": np.zeros(1), "k_tor_arr": np.zeros(1),
                "tab": np.zeros((13, 2, 2)), "xi_st": np.zeros(8), "lat_irr": np.zeros((2, 2)),
                "ug_y": np.zeros(1), "ug_x": z2, "ug_xm": z2, "ug_step": z2, "ug_shape": z2,
                "ug_area": np.zeros(1), "vl_minv": np.zeros(14), "vl_k": np.zeros((14, 14)),
                "vl_c": np.zeros((14, 14)),
            }  # fmt: skip
        ug = unit_grid(lm.creep_grid)
        irr = self.lateral_irregularity or RailIrregularity.none()
        has_yd = lm.yaw_damper_c > 0
        lf = np.array([
            lm.pad_k_lat, lm.pad_c_lat, lm.pad_k_tor, lm.pad_c_tor, lm.mu_t, lm.head_height,
            lm.table_y0, 1.0 / lm.table_dy, lm.friction, lm.reference_load,
            ug.pressure_scale, lm.yaw_damper_k, lm.yaw_damper_c if has_yd else 1.0, irr.dx,
            self.scenario.numerics.dt,
        ])  # fmt: skip
        xi = np.zeros(8) if self.traction_creepage is None else self.traction_creepage
        return {
            "lat_on": 1,
            "li": np.array([lm.n_lat, lm.n_tor, self.size, int(has_yd)], dtype=np.int64),
            "lf": lf,
            "k_lat_arr": lm.k_lat,
            "k_tor_arr": lm.k_tor,
            "tab": np.ascontiguousarray(lm.table),
            "xi_st": np.asarray(xi, dtype=float),
            "lat_irr": irr.height,
            "ug_y": ug.y,
            "ug_x": ug.x,
            "ug_xm": ug.x_mid,
            "ug_step": ug.step,
            "ug_shape": ug.pressure_shape,
            "ug_area": ug.cell_area,
            "vl_minv": 1.0 / lm.vehicle_mass,
            "vl_k": lm.vehicle_k,
            "vl_c": lm.vehicle_c,
        }

    def _fold_arrays(self, fold: bool) -> dict:
        """Arrays of the pad-harmonic fold (see ``_kernels._pads_folded``)."""
        k = self.n_rail_modes
        n = self.aligned_pads if fold else None
        if n is None:
            return {
                "n_fold": 0,
                "fdiag": np.zeros(0),
                "fold_j": np.zeros(k, dtype=np.int64),
                "fold_sign": np.zeros(k),
                "t_odd": np.zeros((0, 0)),
                "t_even": np.zeros((0, 0)),
            }
        j, sign = pad_harmonic_fold(k, n)
        m = min(k, n)  # harmonics that occur
        c = self.track.rail.shape_scale
        fdiag = np.full(m, c * c * n / 2)
        if m == n:
            fdiag[-1] = c * c * n  # T_{s,N} = c (−1)^s
        # rows s < ⌈N/2⌉ of T_{sj} = c sin(jπ(s + ½)/N), odd and even j apart (the kernel
        # applies the mirror T_{N−1−s, j} = (−1)^{j+1} T_{sj})
        theta = np.pi * (np.arange((n + 1) // 2) + 0.5) / n
        return {
            "n_fold": n,
            "fdiag": fdiag,
            "fold_j": j,
            "fold_sign": sign,
            "t_odd": c * np.sin(np.outer(theta, np.arange(1, m + 1, 2))),
            "t_even": c * np.sin(np.outer(theta, np.arange(2, m + 1, 2))),
        }

    # --- linear algebra shared by statics and the stability check -------------------------
    def stiffness(self) -> np.ndarray:
        n, nt = self.size, self.n_track
        k = np.zeros((n, n))
        k[:nt, :nt] = self.track.K
        k[nt:, nt:] = self.vehicle.K
        return k

    def mass(self) -> np.ndarray:
        return np.concatenate([np.ones(self.n_track), self.vehicle.mass])

    def contact_matrix(self, t: float) -> np.ndarray:
        """G (8, N): δ = G u + r + h."""
        g = np.zeros((8, self.size))
        x = self.wheel_positions(t)
        for j in range(8):
            g[j, : self.n_track] = -self.track.contact_row(x[j], j % 2)
        g[:, self.n_track :] = self.vehicle.B_contact
        return g

    def forcing(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Gravity load vector f (N,) and the geometric offset c = r + h of each wheel (8,)."""
        f = np.zeros(self.size)
        f[self.n_track :] = self.vehicle.gravity_force
        rough = self.roughness
        n = rough.n_points
        ang = rough.initial_angle + self.speed * t / self.scenario.wheelset.wheel_radius
        c = np.empty(8)
        grid = 2 * np.pi * np.arange(n) / n
        x = self.wheel_positions(t)
        irr = self.irregularity
        xi = irr.dx * np.arange(irr.height.shape[1])
        for j in range(8):
            r = np.interp(
                np.mod(ang[j], 2 * np.pi), grid, rough.radius_deviation[j], period=2 * np.pi
            )
            h = np.interp(x[j], xi, irr.height[j % 2], left=0.0, right=0.0)
            c[j] = r + h
        return f, c


def start_position_bounds(
    scenario: Scenario, *, speed_kmh: float, revolutions: float, direction: int = 1
) -> tuple[float, float]:
    """Allowed range [lo, hi] of ``numerics.start_position`` [m], the x of the **leading**
    wheelset at t = 0 (wheelset 1 for ``direction = +1``, wheelset 4 for ``-1``), such that
    every wheel stays ``numerics.end_margin`` from both rail ends over the whole run.

    The default (``start_position = None``) is the end of the range that puts the rear
    wheelset at the margin from the rail end the car starts next to: ``lo`` for +1, ``hi``
    for −1.  ``lo > hi`` means the rail is too short (:func:`build_system` then raises).
    """
    _check_direction(direction)
    v = speed_kmh / 3.6
    dt = scenario.numerics.dt
    n_steps = round(revolutions * 2 * math.pi * scenario.wheelset.wheel_radius / v / dt)
    travel = v * n_steps * dt
    span = scenario.vehicle.bogie_centre_distance + scenario.vehicle.bogie_wheelbase
    margin = scenario.numerics.end_margin
    length = scenario.track.effective_rail_length
    if direction == 1:
        return margin + span, length - margin - travel
    return margin + travel, length - margin - span


def _check_direction(direction) -> None:
    if isinstance(direction, bool) or direction not in (1, -1):
        raise InvalidParameter(f"must be +1 or -1, got {direction!r}", field="direction")


def build_system(
    scenario: Scenario,
    *,
    speed_kmh: float,
    revolutions: float,
    roughness: WheelRoughness | None = None,
    rail_irregularity: RailIrregularity | None = None,
    n_rail_modes: int | None = None,
    direction: int = 1,
    initial_angle=None,
    lateral_irregularity: RailIrregularity | None = None,
    traction_creepage=None,
) -> CoupledSystem:
    """Validate the inputs and assemble the coupled system.

    ``direction`` +1: the car runs towards +x with wheelset 1 leading; −1: it runs towards
    −x with wheelset 4 leading, every wheel turning the other way (θ decreasing).  Wheel
    indices, sides and rails keep the car's own numbering in both cases (the car runs
    backwards; its left wheels stay on rail 0).  ``initial_angle`` (8,) [rad]: each wheel's
    angle at the contact at t = 0, replacing ``roughness.initial_angle``.
    ``scenario.numerics.start_position`` is the x of the leading wheelset at t = 0 (see
    :func:`start_position_bounds`).

    With ``scenario.model.lateral`` the lateral model is added (``docs/decisions/
    lateral.md``): ``lateral_irregularity`` is each rail's lateral alignment [m, positive to
    the right], ``traction_creepage`` (8,) the steady longitudinal creepage of traction or
    braking per wheel in the travel frame (default 0: coasting).
    """
    if not isinstance(scenario, Scenario):
        raise InvalidParameter("expected a Scenario", field="scenario")
    if not (isinstance(speed_kmh, int | float) and math.isfinite(speed_kmh) and speed_kmh > 0):
        raise InvalidParameter(f"must be a finite number > 0, got {speed_kmh!r}", field="speed_kmh")
    if not (math.isfinite(revolutions) and revolutions > 0):
        raise InvalidParameter(f"must be > 0, got {revolutions!r}", field="revolutions")
    _check_direction(direction)
    roughness = WheelRoughness.smooth() if roughness is None else roughness
    if not isinstance(roughness, WheelRoughness):
        raise InvalidParameter("expected a WheelRoughness", field="roughness")
    if initial_angle is not None:
        ang = np.asarray(initial_angle, dtype=float)
        if ang.shape not in ((), (8,)) or not np.all(np.isfinite(ang)):
            raise InvalidParameter("must be 8 finite angles [rad]", field="initial_angle")
        roughness = WheelRoughness(roughness.radius_deviation, np.broadcast_to(ang, (8,)))
    irr = RailIrregularity.none() if rail_irregularity is None else rail_irregularity
    if not isinstance(irr, RailIrregularity):
        raise InvalidParameter("expected a RailIrregularity", field="rail_irregularity")
    s = scenario
    v = speed_kmh / 3.6
    dt = s.numerics.dt
    radius = s.wheelset.wheel_radius
    duration = revolutions * 2 * math.pi * radius / v
    n_steps = round(duration / dt)
    if n_steps < 1:
        raise InvalidParameter("shorter than one time step", field="revolutions")
    tm = track_matrices(s.track, n_rail_modes)
    vm = vehicle_matrices(s.vehicle, s.wheelset)
    c_h = hertz_constant(radius, s.contact)
    lat = None
    xi_st = None
    if s.model.lateral:
        lat = lateral_model(s, tm.n_modes, float(vm.static_wheel_loads[0]))
        mid = lat.table.shape[1] // 2
        if s.contact.hertz_constant is None:  # the profiles' Hertz contact at y = 0
            c_h = float(lat.table[11, mid, 0])
        if traction_creepage is None:
            xi_st = np.zeros(8)
        else:
            xi_st = np.asarray(traction_creepage, dtype=float)
            if xi_st.shape != (8,) or not np.all(np.isfinite(xi_st)):
                raise InvalidParameter("must be 8 finite creepages", field="traction_creepage")
        lat_irr = RailIrregularity.none() if lateral_irregularity is None else lateral_irregularity
        if not isinstance(lat_irr, RailIrregularity):
            raise InvalidParameter("expected a RailIrregularity", field="lateral_irregularity")
        lateral_irregularity = lat_irr
    elif lateral_irregularity is not None or traction_creepage is not None:
        raise InvalidParameter(
            "needs the lateral model (--set model.lateral=true)",
            field="lateral_irregularity" if lateral_irregularity is not None
            else "traction_creepage",
        )  # fmt: skip
    span = float(vm.wheel_x_offsets[-1])
    margin = s.numerics.end_margin
    lo, hi = start_position_bounds(
        s, speed_kmh=speed_kmh, revolutions=revolutions, direction=direction
    )
    if s.numerics.start_position is not None:
        lead0 = float(s.numerics.start_position)
    else:
        lead0 = lo if direction == 1 else hi
    travel = v * n_steps * dt
    needed = span + travel + 2 * margin
    if lead0 < lo - 1e-9 or lead0 > hi + 1e-9:
        raise InvalidParameter(
            f"the wheels must stay {margin:g} m from the rail ends over the run: with the vehicle "
            f"span {span:g} m and {travel:.2f} m of travel the rail must be at least "
            f"{needed:.2f} m long (got {s.track.effective_rail_length:g} m; start position "
            f"{lead0:.2f} m of the leading wheelset, allowed {lo:.2f}..{hi:.2f} m)",
            field="track.rail_length",
        )
    # x of wheelset 1 at t = 0: the leader itself, or span ahead of the leading wheelset 4
    x_ws1 = lead0 if direction == 1 else lead0 + span
    x0 = np.repeat(x_ws1 - vm.wheel_x_offsets, 2)
    system = CoupledSystem(
        s, tm, vm, c_h, direction * v, x0, roughness, irr, n_steps, direction, lead0,
        lat, lateral_irregularity, xi_st,
    )  # fmt: skip
    _check_stability(system)
    if lat is not None:
        _check_creep_stability(system)
    return system


def _check_creep_stability(system: CoupledSystem) -> None:
    """The lateral creep force acts like a damper f22/V between the wheel and the rail head,
    whose effective lateral mass is 1/Σ_k (Z_k² + e² Z_k²/μ_t) over the retained modes; the
    explicit scheme needs Δt·(f22/V)/m_eff well below 2 (refused above 1.5)."""
    from wheelpoly_core.wear.kalker import kalker_coefficients

    lm = system.lateral
    sc = system.scenario
    mid = lm.table.shape[1] // 2
    a, b = float(lm.table[6, mid, 0]), float(lm.table[7, mid, 0])
    g = sc.contact.youngs_modulus / (2 * (1 + sc.contact.poisson_ratio))
    f22 = g * a * b * kalker_coefficients(min(max(a / b, 0.1), 10.0), sc.contact.poisson_ratio).c22
    c2 = system.track.rail.shape_scale**2
    inv_m = 0.5 * c2 * (lm.n_lat + lm.head_height**2 * lm.n_tor / lm.mu_t)
    ratio = sc.numerics.dt * f22 / abs(system.speed) * inv_m
    if ratio > 1.5:
        v_min = abs(system.speed) * ratio / 1.5 * 3.6
        raise InvalidParameter(
            f"the lateral creep coupling needs speed >= {v_min:.0f} km/h at dt = "
            f"{sc.numerics.dt:g} s (or a smaller numerics.dt)",
            field="speed_kmh",
        )


def _check_stability(system: CoupledSystem) -> None:
    """ω_max Δt ≤ 2·margin, ω_max from a power iteration on M⁻¹K (track, vehicle and the
    contact springs at three times the static load)."""
    k = system.stiffness()
    g = system.contact_matrix(0.0)
    p_ref = 3.0 * system.vehicle.static_wheel_loads[0]
    kh = 1.5 * system.c_h ** (2 / 3) * p_ref ** (1 / 3)
    k += kh * g.T @ g
    minv_sqrt = 1 / np.sqrt(system.mass())
    a = minv_sqrt[:, None] * k * minv_sqrt[None, :]
    x = np.random.default_rng(0).standard_normal(a.shape[0])
    lam = 0.0
    for _ in range(60):
        y = a @ x
        lam = float(np.linalg.norm(y) / np.linalg.norm(x))
        x = y / np.linalg.norm(y)
    w_max = math.sqrt(lam) * 1.02
    dt = system.scenario.numerics.dt
    if w_max * dt > 2 * STABILITY_MARGIN:
        raise InvalidParameter(
            f"explicit scheme unstable: highest frequency {w_max / 2 / math.pi:.0f} Hz needs "
            f"dt <= {2 * STABILITY_MARGIN / w_max:.3g} s",
            field="numerics.dt",
        )


def static_equilibrium(system: CoupledSystem, t: float = 0.0, u0: np.ndarray | None = None):
    """Static state u (N,) and contact forces P (8,) at time t (wheel positions and angles
    of t): K u = f − Gᵀ P(G u + c).

    Newton's method on the 8 Hertz springs with one Cholesky factorisation of
    A = K + Gᵀ k₀ G (k₀: contact stiffness at the nominal wheel load); the Newton matrix
    A + Gᵀ D G, D = diag(k_t − k₀), is inverted by the push-through (Woodbury) identity
    (A + GᵀDG)⁻¹ = A⁻¹ − A⁻¹Gᵀ (I + D G A⁻¹ Gᵀ)⁻¹ D G A⁻¹.
    """
    return _static_solve(system, t, u0)[:2]


_TRACK_FACTORS: dict[int, tuple] = {}  # id(TrackMatrices) → (its K's solver,)


class _TrackSolver:
    """K_t x = y and K_t u for the track's stiffness by its blocks: the two rails' blocks are
    the same R (2K × 2K: modal stiffness + pads), uncoupled from each other, each coupled to
    the slab (η) by the same B; so with the slab's Schur complement S = K_ηη − 2 Bᵀ R⁻¹ B

        x_η = S⁻¹ (y_η − Bᵀ R⁻¹ (y₀ + y₁)),   x_r = R⁻¹ y_r − F x_η,   F = R⁻¹ B

    — one Cholesky factor of R (the rails' two right-hand sides in one triangular solve) and
    one of S, instead of the dense N × N factor (at the study's N = 1 364: a 15 MB factor
    streamed twice per solve, against 2.8 MB here).  The same numbers to rounding (the dense
    factorisation's own error, tested).  ``None`` (:meth:`build`) when K_t has not this
    structure (a rigid slab: no slab block) or a block is not positive definite."""

    def __init__(self, kt: np.ndarray, n_modes: int, r_fac, s_fac, f: np.ndarray):
        self.kt, self.k2, self.r_fac, self.s_fac, self.f = kt, 2 * n_modes, r_fac, s_fac, f
        self.r = np.ascontiguousarray(kt[: self.k2, : self.k2])
        self.b = np.ascontiguousarray(kt[: self.k2, 2 * self.k2 :])
        self.s0 = np.ascontiguousarray(kt[2 * self.k2 :, 2 * self.k2 :])

    @classmethod
    def build(cls, track: TrackMatrices):
        import scipy.linalg

        kt, k2 = track.K, 2 * track.n_modes
        r0, r1, sl = slice(0, k2), slice(k2, 2 * k2), slice(2 * k2, None)
        if kt.shape[0] == 2 * k2 or not (
            np.array_equal(kt[r0, r0], kt[r1, r1])
            and not np.any(kt[r0, r1])
            and not np.any(kt[r1, r0])
            and np.array_equal(kt[r0, sl], kt[r1, sl])
        ):
            return None
        try:
            r_fac = scipy.linalg.cho_factor(kt[r0, r0])
            f = scipy.linalg.cho_solve(r_fac, kt[r0, sl])
            s_fac = scipy.linalg.cho_factor(kt[sl, sl] - 2.0 * kt[r0, sl].T @ f)
        except np.linalg.LinAlgError:
            return None
        return cls(kt, track.n_modes, r_fac, s_fac, f)

    def solve(self, y: np.ndarray) -> np.ndarray:
        """x = K_t⁻¹ y for y (n,) or (n, m)."""
        import scipy.linalg

        k2 = self.k2
        y = np.asarray(y, dtype=float)
        shape = y.shape
        y2 = y.reshape(shape[0], -1)
        m = y2.shape[1]
        z = scipy.linalg.cho_solve(
            self.r_fac, np.concatenate([y2[:k2], y2[k2 : 2 * k2]], axis=1), check_finite=False
        )  # R⁻¹ [y₀ y₁]
        z0, z1 = z[:, :m], z[:, m:]
        xs = scipy.linalg.cho_solve(
            self.s_fac, y2[2 * k2 :] - self.b.T @ (z0 + z1), check_finite=False
        )
        fx = self.f @ xs
        return np.concatenate([z0 - fx, z1 - fx, xs], axis=0).reshape(shape)

    def __matmul__(self, u: np.ndarray) -> np.ndarray:
        """K_t u (u (n,)) by the blocks."""
        k2 = self.k2
        us = u[2 * k2 :]
        ru = self.r @ np.stack([u[:k2], u[k2 : 2 * k2]], axis=1)
        bu = self.b @ us
        return np.concatenate(
            [ru[:, 0] + bu, ru[:, 1] + bu, self.b.T @ (u[:k2] + u[k2 : 2 * k2]) + self.s0 @ us]
        )


def _track_factor(track: TrackMatrices):
    """Solver of the track's stiffness K_t (positive definite: the rails rest on the pads, the
    slab on its foundation), once per ``TrackMatrices`` object (forgotten with it):
    :class:`_TrackSolver` by its blocks, else (another structure) a dense Cholesky factor
    behind the same ``solve`` / ``@``; None when K_t is not positive definite."""
    import weakref

    import scipy.linalg

    key = id(track)
    hit = _TRACK_FACTORS.get(key)
    if hit is None:
        solver = _TrackSolver.build(track)
        if solver is None:
            try:
                solver = _DenseTrackSolver(track.K, scipy.linalg.cho_factor(track.K))
            except np.linalg.LinAlgError:
                solver = None
        hit = (solver,)
        _TRACK_FACTORS[key] = hit
        weakref.finalize(track, _TRACK_FACTORS.pop, key, None)
    return hit[0]


class _DenseTrackSolver:
    """K_t x = y by a dense Cholesky factor, K_t u dense (any structure of K_t)."""

    def __init__(self, kt: np.ndarray, fac):
        self.kt, self.fac = kt, fac

    def solve(self, y: np.ndarray) -> np.ndarray:
        import scipy.linalg

        return scipy.linalg.cho_solve(self.fac, y, check_finite=False)

    def __matmul__(self, u: np.ndarray) -> np.ndarray:
        return self.kt @ u


class _StaticSolver:
    """Solves A x = r for A = K + Gᵀ k₀ G, K = diag(K_t, K_v) (track, vehicle), with the
    track's own factor (shared by every run on that track) and 8 × 8 and n_v × n_v dense
    systems, by block elimination of the vehicle and the push-through identity:

    A_tt⁻¹ y = K_t⁻¹y − C M⁻¹ Cᵀy,  C = K_t⁻¹G_tᵀ, M = k₀⁻¹ + G_t C,  E = A_tt⁻¹G_tᵀ = C M⁻¹ k₀⁻¹,
    S = K_v + G_vᵀ (k₀ − k₀ G_t E k₀) G_v (the vehicle's Schur complement),
    x_v = S⁻¹(r_v − G_vᵀ k₀ G_t A_tt⁻¹ r_t),  x_t = A_tt⁻¹ r_t − E k₀ G_v x_v.

    The same numbers as a Cholesky factorisation of A (to rounding), without its N³/3
    (1 421³/3 ≈ 10⁹ multiply-adds per factorisation at the default N)."""

    def __init__(self, system: CoupledSystem, g: np.ndarray, k0: np.ndarray, kt_factor):
        import scipy.linalg

        nt = system.n_track
        self.nt, self.kt = nt, kt_factor
        self.gt, self.gv = g[:, :nt], g[:, nt:]
        self.k0 = k0
        c = kt_factor.solve(self.gt.T)  # (nt, 8)
        m = np.diag(1.0 / k0) + self.gt @ c
        self.c, self.m_fac = c, scipy.linalg.lu_factor(m)
        self.e = scipy.linalg.lu_solve(self.m_fac, np.diag(1.0 / k0), trans=0)
        self.e = c @ self.e  # E = C M⁻¹ k₀⁻¹ (nt, 8)
        inner = np.diag(k0) - k0[:, None] * (self.gt @ self.e) * k0[None, :]
        sv = system.vehicle.K + self.gv.T @ inner @ self.gv
        self.s_fac = scipy.linalg.lu_factor(sv)

    def _att_solve(self, y):
        import scipy.linalg

        z = self.kt.solve(y)
        return z - self.c @ scipy.linalg.lu_solve(self.m_fac, self.c.T @ y, check_finite=False)

    def solve(self, r):
        """x = A⁻¹ r for r (N,) or (N, m)."""
        import scipy.linalg

        r = np.asarray(r, dtype=float)
        rt, rv = r[: self.nt], r[self.nt :]
        zt = self._att_solve(rt)
        k_gz = (self.k0 * (self.gt @ zt).T).T  # k₀ G_t z_t, (8,) or (8, m)
        xv = scipy.linalg.lu_solve(self.s_fac, rv - self.gv.T @ k_gz, check_finite=False)
        xt = zt - self.e @ (self.k0 * (self.gv @ xv).T).T
        return np.concatenate([xt, xv], axis=0)


class _BlockDiagonal:
    """``k @ u`` for k = diag(K_t, K_v) (the track's and the vehicle's stiffness; ``kt`` a
    matrix or the track's solver, whose ``@`` uses its blocks)."""

    def __init__(self, kt, kv: np.ndarray):
        self.kt, self.kv = kt, kv
        self.nt = (kt.kt if isinstance(kt, (_TrackSolver, _DenseTrackSolver)) else kt).shape[0]

    def __matmul__(self, u: np.ndarray) -> np.ndarray:
        return np.concatenate([self.kt @ u[: self.nt], self.kv @ u[self.nt :]])


def _static_factor(system: CoupledSystem, g: np.ndarray):
    """(solver of A = K + Gᵀ k₀ G, A⁻¹Gᵀ, G A⁻¹Gᵀ, G, K, k₀) for the contact matrix *g*:
    :class:`_StaticSolver` when the track's K is positive definite, else a Cholesky
    factorisation of A."""
    import scipy.linalg

    d0 = (system.vehicle.static_wheel_loads / system.c_h) ** (2 / 3)
    k0 = 1.5 * system.c_h * np.sqrt(d0)
    kt = _track_factor(system.track)
    if kt is not None:
        solve = _StaticSolver(system, g, k0, kt).solve
        k = _BlockDiagonal(kt, system.vehicle.K)  # K u by blocks, without the dense N × N
    else:
        k = system.stiffness()
        fac = scipy.linalg.cho_factor(k + g.T @ (k0[:, None] * g))

        def solve(r):
            return scipy.linalg.cho_solve(fac, r)

    w = solve(g.T)  # A⁻¹ Gᵀ (N, 8)
    return solve, w, g @ w, g, k, k0


def _static_solve(system: CoupledSystem, t: float, u0: np.ndarray | None, factor=None):
    """:func:`static_equilibrium` returning also the factor it used. With *factor* (that of
    a nearby time, :func:`_static_factor`), its A and G stand in for the Newton matrix's
    while the residual uses the exact G of t: the iteration then converges linearly, at the
    rate of the Jacobian's relative change (≈ v·Δt·|Z'|/|Z| ≈ 1e-3 for Δt one time step),
    to the same root to the same step tolerance — one factorisation for the three solves of
    :func:`initial_state` instead of three."""

    g = system.contact_matrix(t)
    if factor is None:
        factor = _static_factor(system, g)
    solve, w, s, g_j, k, k0 = factor
    f, c = system.forcing(t)
    c_h = system.c_h
    p0 = system.vehicle.static_wheel_loads
    d0 = (p0 / c_h) ** (2 / 3)
    if u0 is None:
        u = solve(f - g.T @ (p0 - k0 * d0 + k0 * c))
    else:
        u = u0.copy()
    eye = np.eye(8)
    exact = g_j is g
    res = None  # the residual at u: that of the accepted line-search point after step 1
    for _ in range(60 if exact else 40):
        d = g @ u + c
        if res is None:
            res = k @ u - f + g.T @ hertz_force(d, c_h)
        kt = 1.5 * c_h * np.sqrt(np.maximum(d, 0.0))
        dd = kt - k0
        y = solve(-res)
        du = y - w @ np.linalg.solve(eye + dd[:, None] * s, dd * (g_j @ y))
        step = 1.0
        norm0 = np.linalg.norm(res)
        for _ in range(30):
            un = u + step * du
            rn = k @ un - f + g.T @ hertz_force(g @ un + c, c_h)
            if np.linalg.norm(rn) <= norm0 or step < 1e-6:
                break
            step *= 0.5
        u, res = un, rn  # rn is k u − f + Gᵀ P(u) at the new u, the same expression
        if np.max(np.abs(step * du)) < 1e-15 + 1e-12 * np.max(np.abs(u)):
            break
    else:
        if not exact:  # too far from the factor's time: solve with its own factor
            return _static_solve(system, t, u0)
    return u, hertz_force(g @ u + c, c_h), factor


def initial_state(system: CoupledSystem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(X0, V0, P0): static equilibrium at t = 0 and its convected (quasi-static) velocity.

    With the lateral model the lateral block is appended: the rails' lateral and torsional
    static deflection under the static loads of the contacts (:func:`lateral_static`), the
    car centred; the convected velocity likewise by central differences."""
    dt = system.scenario.numerics.dt
    u, p, factor = _static_solve(system, 0.0, None)
    up, pp, _ = _static_solve(system, dt, u, factor)  # the factor of t = 0 (one step away)
    um, pm, _ = _static_solve(system, -dt, u, factor)
    vel = (up - um) / (2 * dt)
    if system.lateral is not None:
        ul = lateral_static(system, 0.0, p)
        vl = (lateral_static(system, dt, pp) - lateral_static(system, -dt, pm)) / (2 * dt)
        u, vel = np.concatenate([u, ul]), np.concatenate([vel, vl])
    return _to_kernel_order(system, u), _to_kernel_order(system, vel), p


def table_at(lateral: LateralModel, yrel, side: int) -> dict[str, np.ndarray]:
    """The lateral model's contact-table columns of ``side`` (0 left, 1 right) linearly
    interpolated at relative displacements ``yrel`` [m] (clamped to the table)."""
    from wheelpoly_core.sim.lateral import TABLE_COLUMNS

    tab = lateral.table
    y = lateral.table_y0 + lateral.table_dy * np.arange(tab.shape[1])
    yr = np.clip(np.asarray(yrel, dtype=float), y[0], y[-1])
    return {name: np.interp(yr, y, tab[c, :, side]) for c, name in enumerate(TABLE_COLUMNS)}


def lateral_static(system: CoupledSystem, t: float, p: np.ndarray) -> np.ndarray:
    """Lateral block of the quasi-static state at time t under the vertical contact forces
    ``p`` (8,): each rail's lateral and torsional deflection solving
    (diag(EI_z a⁴/m) + k_py ZᵀZ) y = −Σ F_lat Z(x_j) and likewise in torsion, with the
    contact forces of FASTSIM at the steady creepages (traction, rolling radius of the
    roughness, kinematic spin; no lateral creepage) at the car's centred position."""
    from wheelpoly_core.wear.fastsim import fastsim

    lm = system.lateral
    sc = system.scenario
    tr = system.track
    out = np.zeros(lm.size)
    x = system.wheel_positions(t)
    v = system.speed
    vabs, d = abs(v), (1.0 if v >= 0 else -1.0)
    radius = sc.wheelset.wheel_radius
    irr = system.lateral_irregularity or RailIrregularity.none()
    xi_irr = irr.dx * np.arange(irr.height.shape[1])
    rough = system.roughness
    n_r = rough.n_points
    ang = rough.initial_angle + v * t / radius
    grid = 2 * np.pi * np.arange(n_r) / n_r
    g_mod = sc.contact.youngs_modulus / (2 * (1 + sc.contact.poisson_ratio))
    zs = rail_shapes_at(system, x)
    flat = np.zeros(8)
    torque = np.zeros(8)
    for j in range(8):
        r, s = j % 2, (-1.0 if j % 2 == 0 else 1.0)
        a_irr = np.interp(x[j], xi_irr, irr.height[r], left=0.0, right=0.0)
        geo = {k: float(val) for k, val in table_at(lm, -a_irr, r).items()}
        if not p[j] > 0:
            continue
        rdev = np.interp(np.mod(ang[j], 2 * np.pi), grid, rough.radius_deviation[j],
                         period=2 * np.pi)  # fmt: skip
        cdl, sdl = math.cos(geo["delta"]), math.sin(geo["delta"])
        cx = d * (-v * (geo["rr"] + rdev) / radius) / vabs + system.traction_creepage[j]
        sp = -s * d * geo["sin_dw"] / radius
        nf = p[j] / cdl
        scale = (nf / lm.reference_load) ** (1 / 3)
        res = fastsim(geo["a"] * scale, geo["b"] * scale, nf, cx, 0.0, sp, mu=lm.friction,
                      shear_modulus=g_mod, poisson=sc.contact.poisson_ratio,
                      grid=lm.creep_grid)  # fmt: skip
        fc = d * res.fy
        flat[j] = fc * cdl - s * p[j] * sdl / cdl
        fup = p[j] + s * fc * sdl
        torque[j] = geo["rail_offset"] * fup - lm.head_height * flat[j]
    zp = tr.pad_rail_shapes
    off = 0
    for r in range(2):
        wheels = np.arange(r, 8, 2)
        kl = np.diag(lm.k_lat) + lm.pad_k_lat * zp[:, : lm.n_lat].T @ zp[:, : lm.n_lat]
        f = -zs[wheels, : lm.n_lat].T @ flat[wheels]
        out[off : off + lm.n_lat] = np.linalg.solve(kl, f)
        off += lm.n_lat
        kt = np.diag(lm.k_tor) + lm.pad_k_tor * zp[:, : lm.n_tor].T @ zp[:, : lm.n_tor]
        f = zs[wheels, : lm.n_tor].T @ torque[wheels]
        out[off : off + lm.n_tor] = np.linalg.solve(kt, f)
        off += lm.n_tor
    return out


def rail_shapes_at(system: CoupledSystem, x) -> np.ndarray:
    """Z_k(x) = sqrt(2/(mL)) sin(a_k x) at the positions x (n,) → (n, K)."""
    rail = system.track.rail
    return rail.shape_scale * np.sin(np.outer(np.asarray(x, dtype=float), rail.a))


def _to_kernel_order(system: CoupledSystem, u: np.ndarray) -> np.ndarray:
    # The global order of statics equals the kernel order: [track (rails, slab), vehicle].
    return np.ascontiguousarray(u, dtype=float)


HISTORIES = (
    "out_force",
    "out_box",
    "out_angle",
    "out_rail",
    "out_relvel",
    "out_rot",
    "out_rotrate",
    "out_rough",
    "out_irr",
    "out_psi",
    "out_psirate",
)  # (n_out, 8) output histories of the kernel, in its argument order


def _output_arrays(system: CoupledSystem, n_steps: int | None = None):
    decim = system.scenario.numerics.decimation
    n_out = (system.n_steps if n_steps is None else n_steps) // decim + 1
    n_lat_rows = len(LATERAL_HISTORIES) if system.lateral is not None else 0
    return {
        **{key: np.zeros((n_out, 8)) for key in HISTORIES},
        "lat_hist": np.zeros((n_lat_rows, n_out if n_lat_rows else 0, 8)),
        "p_max": np.full(8, -np.inf),
        "p_min": np.full(8, np.inf),
        "loss_steps": np.zeros(8, dtype=np.int64),
        "loss_events": np.zeros(8, dtype=np.int64),
    }


def run_compiled(
    system: CoupledSystem,
    X: np.ndarray,
    V: np.ndarray,
    n_steps: int | None = None,
    *,
    fold: bool = True,
):
    """Advance the compiled kernel; returns (outputs dict, wall time [s] of the kernel call).
    The kernel is compiled (or loaded from cache) by a one-step warm-up first.  ``fold``:
    use the pad-harmonic fold when the pad grid is aligned (``False`` forces the general
    pad-shape matrix; same results to round-off)."""
    ka = system.kernel_arrays(fold)
    num = system.scenario.numerics
    n_steps = system.n_steps if n_steps is None else n_steps
    order = [
        "K", "kqq", "kww", "kqw", "cq", "shape_scale", "a1",
        "zp", "php", "pseg", "kp", "cp", "n_seg", "ns", "slab_w2", "slab_c",
        "n_fold", "fdiag", "fold_j", "fold_sign", "t_odd", "t_even",
        "nv", "inv_mass", "kc", "fg", "bc", "bb", "br",
        "c_h", "wheel_x0", "speed", "radius", "rough", "theta0", "irr", "irr_dx", "rot_scale",
    ]  # fmt: skip
    lat_order = [
        "lat_on", "li", "lf", "k_lat_arr", "k_tor_arr", "tab", "xi_st", "lat_irr", "ug_y",
        "ug_x", "ug_xm", "ug_step", "ug_shape", "ug_area", "vl_minv", "vl_k", "vl_c",
    ]  # fmt: skip
    args = [ka[k] for k in order]
    lat_args = [ka[k] for k in lat_order]
    outs_order = [*HISTORIES, "p_max", "p_min", "loss_steps", "loss_events"]
    warm = _output_arrays(system, 1)
    _kernels.run(
        X.copy(),
        V.copy(),
        1,
        float(num.dt),
        float(num.psi),
        float(num.phi),
        num.decimation,
        *args,
        *[warm[k] for k in outs_order],
        *lat_args,
        warm["lat_hist"],
    )
    outs = _output_arrays(system, n_steps)
    t0 = time.perf_counter()
    _kernels.run(
        X,
        V,
        int(n_steps),
        float(num.dt),
        float(num.psi),
        float(num.phi),
        num.decimation,
        *args,
        *[outs[k] for k in outs_order],
        *lat_args,
        outs["lat_hist"],
    )
    wall = time.perf_counter() - t0
    return outs, wall


# --------------------------------------------------------------------------------------
# plain-numpy reference of the same step
# --------------------------------------------------------------------------------------
def fastsim_forces_numpy(a, b, nf, cx, cy, sp, l1, l2, l3, mu, grid: int):
    """(Fx, Fy, Mz) of FASTSIM with given flexibilities, in numpy over the strips (reference
    of ``_kernels.creep_forces``; the discretisation of
    :func:`wheelpoly_core.wear.fastsim.fastsim`, which computes its own L1..3)."""
    from wheelpoly_core.wear.fastsim import unit_grid

    ug = unit_grid(grid)
    g = mu * nf / (a * b) * ug.pressure_scale * ug.pressure_shape  # (strip, cell) bound
    px = np.zeros(grid)
    py = np.zeros(grid)
    tx = np.zeros((grid, grid))
    ty = np.zeros((grid, grid))
    for i in range(grid):
        h = a * ug.step[:, i]
        hx = px - (cx / l1 - sp * b * ug.y / l3) * h
        hy = py - (cy / l2 + sp * a * ug.x_mid[:, i] / l3) * h
        mag = np.hypot(hx, hy)
        ratio = np.where(mag > g[:, i], g[:, i] / np.maximum(mag, 1e-300), 1.0)
        px, py = hx * ratio, hy * ratio
        tx[:, i], ty[:, i] = px, py
    area = (a * b * ug.cell_area)[:, None]
    x, y = a * ug.x, (b * ug.y)[:, None]
    return (
        float(np.sum(tx * area)),
        float(np.sum(ty * area)),
        float(np.sum((x * ty - y * tx) * area)),
    )


def _lateral_numpy(system, X, V, t, ka, zw, zr, rdev, h, dhist):
    """The lateral model's contact and lateral accelerations in plain numpy (reference of
    ``_kernels``, with FASTSIM from :func:`wheelpoly_core.wear.fastsim.fastsim`):
    returns P (8,), the vertical forces on the wheels Fz (8,), the extra loads on the
    vertical vehicle DOFs (nv,), the lateral block of A and the per-wheel results (N_RES, 8)."""
    lm = system.lateral
    sc = system.scenario
    K, nv = ka["K"], ka["nv"]
    v0 = 4 * K + ka["ns"] * ka["n_seg"]
    lat0 = system.size
    kl, kt = lm.n_lat, lm.n_tor
    e, mu_t, radius = lm.head_height, lm.mu_t, ka["radius"]
    v = ka["speed"]
    vabs, dsg = abs(v), (1.0 if v >= 0 else -1.0)
    x = ka["wheel_x0"] + v * t
    lat_irr, ldx = ka["lat_irr"], ka["lf"][13]
    dt = sc.numerics.dt
    xv, vv = X[v0 : v0 + nv], V[v0 : v0 + nv]
    z_w = ka["bc"] @ xv
    beta_d = ka["br"] @ vv
    vl0 = lat0 + 2 * (kl + kt)
    xl, vlat = X[vl0 : vl0 + 14], V[vl0 : vl0 + 14]
    a_lat = np.zeros(lm.size)
    P, Fz, res = np.zeros(8), np.zeros(8), np.zeros((N_RES, 8))
    fv = np.zeros(nv)
    fl = np.zeros(14)
    flat, torque = np.zeros(8), np.zeros(8)
    ax = x / ldx
    ok = (ax >= 0) & (ax < lat_irr.shape[1] - 1)
    a_irr = np.zeros(8)
    a0 = ax[ok].astype(np.int64)
    sides = np.arange(8) % 2
    a_irr[ok] = lat_irr[sides[ok], a0] * (1 - (ax[ok] - a0)) + lat_irr[sides[ok], a0 + 1] * (
        ax[ok] - a0
    )
    for j in range(8):
        r, w, s = j % 2, j // 2, (-1.0 if j % 2 == 0 else 1.0)
        rl = lat0 + r * (kl + kt)
        rt = rl + kl
        yr, ydr = zw[j, :kl] @ X[rl : rl + kl], zw[j, :kl] @ V[rl : rl + kl]
        th, thd = zw[j, :kt] @ X[rt : rt + kt], zw[j, :kt] @ V[rt : rt + kt]
        yws, yaw, ydot, yawd = xl[2 * w], xl[2 * w + 1], vlat[2 * w], vlat[2 * w + 1]
        yrel = yws - (yr + e * th + a_irr[j])
        geo = {k: float(val) for k, val in table_at(lm, yrel, r).items()}
        pen = z_w[j] - (zr[j] + geo["rail_offset"] * th) + rdev[j] + h[j] - geo["zgeo"]
        p = geo["c_h"] * pen**1.5 if pen > 0 else 0.0
        ar = 0.0 if dhist[2, j] == 0 else (3 * pen - 4 * dhist[0, j] + dhist[1, j]) / (2 * dt)
        cdl, sdl = math.cos(geo["delta"]), math.sin(geo["delta"])
        dvx = -v * (geo["rr"] + rdev[j]) / radius - geo["arm"] * yawd
        dvy = ydot - v * yaw - radius * beta_d[j] - (ydr + e * thd)
        zg_slope = geo["zgeo_slope"]
        a_slope = 0.0
        if ok[j]:
            node = np.gradient(lat_irr[r], ldx)  # central differences (one-sided at the ends)
            a0j = int(ax[j])
            fa = ax[j] - a0j
            a_slope = node[a0j] * (1 - fa) + node[a0j + 1] * fa
        yrel_dot = ydot - (ydr + e * thd + v * a_slope)
        dvt = dvy * cdl - s * (ar + zg_slope * yrel_dot) * sdl
        cx = dsg * dvx / vabs + ka["xi_st"][j]
        cy = dsg * dvt / vabs
        sp = yawd * cdl / vabs - s * dsg * geo["sin_dw"] / radius
        fxt = fyt = mz = 0.0
        if p > 0:
            nf = p / cdl
            sc3 = (nf / lm.reference_load) ** (1 / 3)
            fxt, fyt, mz = fastsim_forces_numpy(
                geo["a"] * sc3, geo["b"] * sc3, nf, cx, cy, sp, geo["l1"] * sc3,
                geo["l2"] * sc3, geo["l3"] * sc3, lm.friction, lm.creep_grid,
            )  # fmt: skip
        fx, fc = dsg * fxt, dsg * fyt
        flat[j] = fc * cdl - s * p * sdl / cdl
        fup = p + s * fc * sdl
        P[j], Fz[j] = p, fup
        fv -= ka["bc"][j] * fup + radius * flat[j] * ka["br"][j]
        fl[2 * w] += flat[j]
        fl[2 * w + 1] += -geo["arm"] * fx + mz * cdl
        torque[j] = geo["rail_offset"] * fup - e * flat[j]
        res[:, j] = (cx, cy, sp, fxt, fyt, mz, flat[j], yws, yaw, yrel, geo["delta"], pen)
    zp = ka["zp"]
    for r in range(2):
        wheels = np.arange(r, 8, 2)
        o = r * (kl + kt)
        y, yd = X[lat0 + o : lat0 + o + kl], V[lat0 + o : lat0 + o + kl]
        f_pad = zp[:, :kl] @ (lm.pad_k_lat * y + lm.pad_c_lat * yd)
        a_lat[o : o + kl] = -lm.k_lat * y - zp[:, :kl].T @ f_pad - zw[wheels, :kl].T @ flat[wheels]
        o2 = o + kl
        th, thd = X[lat0 + o2 : lat0 + o2 + kt], V[lat0 + o2 : lat0 + o2 + kt]
        f_pad = zp[:, :kt] @ (lm.pad_k_tor * th + lm.pad_c_tor * thd)
        a_lat[o2 : o2 + kt] = (
            -lm.k_tor * th - zp[:, :kt].T @ f_pad + zw[wheels, :kt].T @ torque[wheels]
        ) / mu_t
    o = 2 * (kl + kt)
    st = X[vl0 + 14 : vl0 + 16]
    rates = np.zeros(2)
    if lm.yaw_damper_c > 0:
        for b in range(2):
            mom = lm.yaw_damper_k * (xl[9 + 2 * b] - xl[13] - st[b])
            fl[9 + 2 * b] -= mom
            fl[13] += mom
            rates[b] = mom / lm.yaw_damper_c
    a_lat[o : o + 14] = (fl - lm.vehicle_k @ xl - lm.vehicle_c @ vlat) / lm.vehicle_mass
    return P, Fz, fv, a_lat, res, rates


def accelerations_numpy(
    system: CoupledSystem, X: np.ndarray, V: np.ndarray, t: float, ka: dict | None = None,
    dhist: np.ndarray | None = None,
):  # fmt: skip
    """A, P, zr, extra of the state (X, V) at time t, written with numpy array operations
    (``ka``: the system's :meth:`~CoupledSystem.kernel_arrays`, built once by the caller);
    ``extra``: r(θ) ``rdev`` (8,), h(x) ``h`` (8,) and the rail shapes at the wheels ``zw``
    (8, K); with the lateral model also ``lat`` (N_RES, 8), the per-wheel results, and
    ``stroke_rate`` (2,) (``dhist``: the penetration history, see ``_kernels``)."""
    ka = system.kernel_arrays() if ka is None else ka
    K = ka["K"]
    ns, n_seg = ka["ns"], ka["n_seg"]
    s0 = 4 * K
    v0 = s0 + ns * n_seg
    A = np.zeros_like(X)
    ve = slice(v0, v0 + ka["nv"])
    fv = ka["fg"] - ka["kv"] @ X[ve] - ka["cv"] @ V[ve]
    eta, etad = X[s0:v0].reshape(n_seg, ns), V[s0:v0].reshape(n_seg, ns)
    a_slab = -ka["slab_w2"] * eta - ka["slab_c"] * etad
    zp, php, pseg = ka["zp"], ka["php"], ka["pseg"]
    x = ka["wheel_x0"] + ka["speed"] * t
    zw = ka["shape_scale"] * np.sin(np.outer(x, ka["a1"] * np.arange(1, K + 1)))
    psw = ka["rot_scale"] * np.cos(np.outer(x, ka["a1"] * np.arange(1, K + 1)))
    zv = ka["bc"] @ X[ve]
    rough = ka["rough"]
    n_r = rough.shape[1]
    pos = np.mod((ka["theta0"] + ka["speed"] * t / ka["radius"]) / (2 * np.pi) * n_r, n_r)
    i0 = np.minimum(pos.astype(np.int64), n_r - 1)
    fr = pos - i0
    i1 = (i0 + 1) % n_r
    rdev = rough[np.arange(8), i0] * (1 - fr) + rough[np.arange(8), i1] * fr
    irr, dx = ka["irr"], ka["irr_dx"]
    hx = x / dx
    h = np.zeros(8)
    ok = (hx >= 0) & (hx < irr.shape[1] - 1)
    h0 = hx[ok].astype(np.int64)
    fh = hx[ok] - h0
    sides = np.arange(8) % 2
    h[ok] = irr[sides[ok], h0] * (1 - fh) + irr[sides[ok], h0 + 1] * fh
    zr = np.empty(8)
    P = np.empty(8)
    lat = system.lateral is not None
    nv = ka["nv"]
    if lat:
        for r in range(2):
            wheels = np.arange(r, 8, 2)
            zr[wheels] = zw[wheels] @ X[2 * K * r : 2 * K * r + K]
        dh = np.zeros((3, 8)) if dhist is None else dhist
        P, Fz, fv_lat, a_lat, res, rates = _lateral_numpy(system, X, V, t, ka, zw, zr, rdev, h,
                                                          dh)  # fmt: skip
        fv += fv_lat
    for r in range(2):
        q = X[2 * K * r : 2 * K * r + K]
        w = X[2 * K * r + K : 2 * K * (r + 1)]
        qd = V[2 * K * r : 2 * K * r + K]
        aq = -ka["kqq"] * q + ka["kqw"] * w - ka["cq"] * qd
        aw = -ka["kww"] * w + ka["kqw"] * q
        f = zp @ (ka["kp"] * q + ka["cp"] * qd)
        if ns:
            f -= np.einsum("sn,sn->s", php, ka["kp"] * eta[pseg] + ka["cp"] * etad[pseg])
            np.add.at(a_slab, pseg, f[:, None] * php)
        aq -= zp.T @ f
        wheels = np.arange(r, 8, 2)
        if lat:
            aq += zw[wheels].T @ Fz[wheels]
        else:
            zr[wheels] = zw[wheels] @ q
            d = zv[wheels] - zr[wheels] + rdev[wheels] + h[wheels]
            P[wheels] = np.where(d > 0, ka["c_h"] * np.abs(d) ** 1.5, 0.0)
            aq += zw[wheels].T @ P[wheels]
        A[2 * K * r : 2 * K * r + K] = aq
        A[2 * K * r + K : 2 * K * (r + 1)] = aw
    if not lat:
        fv -= ka["bc"].T @ P
    A[s0:v0] = a_slab.ravel()
    A[v0 : v0 + nv] = fv * ka["inv_mass"]
    extra = {"rdev": rdev, "h": h, "zw": zw, "psw": psw}
    if lat:
        A[v0 + nv :] = a_lat
        extra["lat"] = res
        extra["stroke_rate"] = rates
    return A, P, zr, extra


def run_numpy(system: CoupledSystem, X: np.ndarray, V: np.ndarray, n_steps: int):
    """The kernel's time loop in plain numpy (reference); returns the same outputs dict."""
    num = system.scenario.numerics
    dt, psi, phi, decim = float(num.dt), float(num.psi), float(num.phi), num.decimation
    ka = system.kernel_arrays()
    v0 = 4 * ka["K"] + ka["ns"] * ka["n_seg"]
    n_out = n_steps // decim + 1
    outs = _output_arrays(system, n_steps)
    X, V = X.copy(), V.copy()
    lat = system.lateral is not None
    dhist = np.zeros((3, 8))
    st0 = system.kernel_size - 2  # the yaw dampers' strokes (first-order states)
    A, P, zr, extra = accelerations_numpy(system, X, V, 0.0, ka, dhist)
    if lat:
        V[st0:] = extra["stroke_rate"]
        dhist[0] = dhist[1] = extra["lat"][-1]
        dhist[2] = 1.0
    rail_q = [np.arange(2 * ka["K"] * (j % 2), 2 * ka["K"] * (j % 2) + ka["K"]) for j in range(8)]
    A_prev = np.zeros_like(A)
    in_loss = np.zeros(8, dtype=bool)
    i_out = 0
    for step in range(n_steps + 1):
        outs["p_max"] = np.maximum(outs["p_max"], P)
        outs["p_min"] = np.minimum(outs["p_min"], P)
        lost = P == 0.0
        outs["loss_steps"] += lost
        outs["loss_events"] += lost & ~in_loss
        in_loss = lost
        if step % decim == 0 and i_out < n_out:
            t = step * dt
            outs["out_force"][i_out] = P
            outs["out_rail"][i_out] = zr
            outs["out_angle"][i_out] = ka["theta0"] + ka["speed"] * t / ka["radius"]
            outs["out_box"][i_out] = ka["bb"] @ A[v0 : v0 + ka["nv"]]
            z_rail_dot = np.array([extra["zw"][j] @ V[rail_q[j]] for j in range(8)])
            ve = slice(v0, v0 + ka["nv"])
            outs["out_relvel"][i_out] = ka["bc"] @ V[ve] - z_rail_dot
            outs["out_rot"][i_out] = ka["br"] @ X[ve]
            outs["out_rotrate"][i_out] = ka["br"] @ V[ve]
            outs["out_rough"][i_out] = extra["rdev"]
            outs["out_irr"][i_out] = extra["h"]
            rail_w = [rail_q[j] + ka["K"] for j in range(8)]
            outs["out_psi"][i_out] = [extra["psw"][j] @ X[rail_w[j]] for j in range(8)]
            outs["out_psirate"][i_out] = [extra["psw"][j] @ V[rail_w[j]] for j in range(8)]
            if lat:
                outs["lat_hist"][:, i_out] = extra["lat"][: len(LATERAL_HISTORIES)]
            i_out += 1
        if step == n_steps:
            break
        if step == 0:
            cx1, cx2, cv1, cv2 = 0.5 * dt * dt, 0.0, dt, 0.0
        else:
            cx1, cx2 = (0.5 + psi) * dt * dt, psi * dt * dt
            cv1, cv2 = (1 + phi) * dt, phi * dt
        X = X + V * dt + cx1 * A - cx2 * A_prev
        V = V + cv1 * A - cv2 * A_prev
        A_prev = A
        A, P, zr, extra = accelerations_numpy(system, X, V, (step + 1) * dt, ka, dhist)
        if lat:
            V[st0:] = extra["stroke_rate"]
            dhist[1] = dhist[0]
            dhist[0] = extra["lat"][-1]
    return outs, X, V


def simulate(
    scenario: Scenario | None = None,
    roughness: WheelRoughness | None = None,
    *,
    speed_kmh: float = 300.0,
    revolutions: float = 15.0,
    rail_irregularity: RailIrregularity | None = None,
    n_rail_modes: int | None = None,
    kernel: str = "numba",
    direction: int = 1,
    initial_angle=None,
    lateral_irregularity: RailIrregularity | None = None,
    traction_creepage=None,
):
    """Simulate the vehicle running over the track at constant speed.

    Parameters
    ----------
    scenario : Scenario, optional
        Model parameters (default :class:`Scenario()`).
    roughness : WheelRoughness, optional
        Radius deviation of each wheel (default: smooth wheels).
    speed_kmh : float
        Running speed [km/h].
    revolutions : float
        Simulated distance in wheel revolutions (duration = revolutions·2πR/v).
    rail_irregularity : RailIrregularity, optional
    n_rail_modes : int, optional
        Override the mode-count rule (for convergence studies).
    kernel : {"numba", "numpy"}
        ``"numpy"`` runs the plain-numpy reference (slow; for tests).
    direction : {+1, -1}
        Running direction.  +1: towards +x, wheelset 1 leads.  −1: towards −x, wheelset 4
        leads and every wheel turns the other way (its contact angle θ decreases).  The
        result's columns always name the same physical wheels (1L … 4R in the car's own
        numbering) and left/right stay on the same rails.
    initial_angle : array-like (8,) or float, optional
        Angle θ_j0 [rad] of each wheel's own roughness grid at the contact at t = 0
        (default: ``roughness.initial_angle``).  The position relative to the sleepers is
        ``scenario.numerics.start_position`` (x of the leading wheelset at t = 0).
    lateral_irregularity : RailIrregularity, optional
        With ``scenario.model.lateral``: each rail's lateral alignment [m, positive to the
        right] (default none).
    traction_creepage : array-like (8,), optional
        With ``scenario.model.lateral``: the steady longitudinal creepage of traction or
        braking per wheel (travel frame; default 0, coasting).

    Returns
    -------
    SimulationResult
    """
    from wheelpoly_core.sim.results import SimulationResult

    scenario = Scenario() if scenario is None else scenario
    system = build_system(
        scenario,
        speed_kmh=speed_kmh,
        revolutions=revolutions,
        roughness=roughness,
        rail_irregularity=rail_irregularity,
        n_rail_modes=n_rail_modes,
        direction=direction,
        initial_angle=initial_angle,
        lateral_irregularity=lateral_irregularity,
        traction_creepage=traction_creepage,
    )
    X, V, p_static = initial_state(system)
    if kernel == "numba":
        outs, wall = run_compiled(system, X, V)
    elif kernel == "numpy":
        t0 = time.perf_counter()
        outs, X, V = run_numpy(system, X, V, system.n_steps)
        wall = time.perf_counter() - t0
    else:
        raise InvalidParameter("must be 'numba' or 'numpy'", field="kernel")
    return SimulationResult.from_run(system, outs, wall, p_static, kernel, speed_kmh, revolutions)

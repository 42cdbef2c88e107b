"""Frequency-domain growth screening of wheel polygons (docs/decisions/screening.md).

The coupled vehicle/track model is linearised about its static state
(:func:`~wheelpoly_core.sim.frequency.contact_force_frf`: the bay-averaged contact force per
unit roughness, with the coupling of the wheelsets of a bogie through the rail) and the wear
law is linearised about the steady rolling state by the same FASTSIM/Archard code the
time-domain wear loop runs (:func:`wheelpoly_core.wear.wear_sensitivity`).  Every polygon
order then gets a growth rate per distance.

Conventions
-----------
- r(θ) = Re[r_N e^{iNθ}] is the radius deviation of the wheel, positive outward, θ the
  material angle; the contact sees θ(t) = θ₀ + v t / R, i.e. the frequency
  f_N = N v / (2πR) with the time factor e^{iωt} of :mod:`~wheelpoly_core.sim.frequency`.
- P_N = H(f_N) r_N is the contact force fluctuation (compression positive; H > 0 at low
  frequency: a bump pushes harder).  For a roughness *pattern* r over the 8 wheels (this
  wheel 1, the others as chosen) H_j = (T r)_j, T = (α_W + α_C I + α_R)⁻¹.
- ξ_N = Ξ(f_N) r_N are the creepage fluctuations (longitudinal ξx, lateral ξy) from the same
  kinematics as the time domain (see :func:`creepage_response`).
- W(P, ξ) is the wear depth that one passage of a material point through a steady contact
  removes [m] (Archard, lateral mean of the strip sums).  It does not depend on the speed: the slip
  velocity is ∝ v and the passage time ∝ 1/v.

One revolution maps  r_N → r_N − w_N,  w_N = (∂W/∂P) P_N + Σ_c (∂W/∂ξ_c) ξ_c,N
(wear removes material, so a wear fluctuation in phase with the roughness flattens it):

    r_N → r_N · [1 − c_N],   c_N = (∂W/∂P)·H·F + Σ_c (∂W/∂ξ_c)·Ξ_c·F,

with F the contact-patch filter (below).  The amplitude changes per distance s by
|1 − c_N|^{s/2πR}; c_N ~ 1e-9 per revolution, so

    g_N = −Re(c_N) / (2πR)  [1/m],    growth = 20·log10(e)·g_N·1e6  [dB per 1000 km]

(positive grows).  Im(c_N) is a drift of the polygon's phase and does not change its
amplitude.  A running direction reversal conjugates H (t → −t), which leaves Re(c_N) —
and the growth — unchanged for the same H; with moving contacts (``speed_kmh`` in
``contact_force_frf``) the reversed run sees the mirrored wheel's H instead, which
``direction="alternating"`` averages in.

Patch filter
------------
The patch of length 2a averages the roughness it rolls over and a material point collects
its wear over the same length; both are a mean over ±a, i.e. F = [sin(ka)/(ka)]² with
k = N/R (``patch_filter="both"``), or one factor (``"input"``), or none (``"none"``,
point contact as the time-domain engine's roughness input).  The default follows what the
time-domain wear loop does (see ``DEFAULT_PATCH_FILTER``).  At order 20, R = 0.43 m,
a ≈ 6 mm: ka ≈ 0.28, F ≈ 0.97 per factor.

References
----------
.. [1] Meinke, P., Meinke, S. (1999). Polygonalization of wheel treads caused by static and
   dynamic imbalances. J. Sound Vib. 227, 979-986 (growth of wheel out-of-roundness as an
   instability of the wear feedback loop).
.. [2] Nielsen, J. C. O., Lundén, R., Johansson, A., Vernersson, T. (2003). Train-track
   interaction and mechanisms of irregular wear on wheel and rail surfaces. Vehicle System
   Dynamics 40, 3-54 (linear feedback-loop model: roughness → force → wear, growth per
   revolution, contact filter).
.. [3] Remington, P. J. (1987). Wheel/rail rolling noise, I: Theoretical analysis. J. Acoust.
   Soc. Am. 81, 1805-1823 (contact-patch filter of roughness).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from wheelpoly_core.errors import InvalidParameter
from wheelpoly_core.sim.scenario import Scenario

__all__ = [
    "DB_PER_NEPER",
    "GrowthMap",
    "GrowthMatrix",
    "GrowthSpectrum",
    "ScreeningModel",
    "SpeedBand",
    "WearLinearisation",
    "creepage_response",
    "growth_map",
    "growth_matrix",
    "growth_rates",
    "growth_rates_distribution",
    "growth_rates_mixture",
    "linearise_wear",
    "patch_filter",
    "screening_model",
]

#: 20·log10(e): dB per neper (amplitude ratio).
DB_PER_NEPER = 20.0 / math.log(10.0)
#: Speeds the screening accepts [km/h] (the smeared-track moving-load correction assumes
#: far below the track's critical speed; the H table covers these with orders ≤ 60).
SPEED_RANGE_KMH = (1.0, 500.0)
#: Fixed roughness patterns (``pattern=``) and the coupled ones (eigenvectors of the wheels'
#: growth-rate matrix): ``"coupled"`` = the two wheels of each wheelset (phase-locked by
#: the solid axle; the default), ``"bogie-coupled"`` = the four wheels of a bogie with
#: locked phases between its wheelsets (docs/decisions/growth.md: they are not locked).
FIXED_PATTERNS = ("wheel", "wheelset", "bogie")
COUPLED_PATTERNS = ("coupled", "bogie-coupled")
PATTERNS = FIXED_PATTERNS + COUPLED_PATTERNS
DEFAULT_PATTERN = "coupled"
PATCH_FILTERS = ("none", "input", "both")
DEFAULT_PATCH_FILTER = "none"
DIRECTIONS = ("forward", "alternating")


# ---------------------------------------------------------------------------------------
# linearised wear law
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class WearLinearisation:
    """Wear depth per passage of a material point and its derivatives at the steady state.

    Attributes
    ----------
    wear_m : float
        W₀, wear depth of one passage through the steady contact [m].
    d_wear_d_load : float
        ∂W/∂P [m/N] at constant creepage.
    d_wear_d_creepage_x, d_wear_d_creepage_y : float
        ∂W/∂ξx, ∂W/∂ξy [m per unit creepage] at constant load.
    semi_axis_a_m : float
        Contact semi-axis in the rolling direction at the static load [m] (patch filter).
    load_n : float
        Static wheel load P₀ [N] the linearisation is about.
    contact_angle_rad : float
        γ₀, the contact angle of the vertical-velocity creepage term [rad].
    side_sign : float
        +1 for a wheel on the left of the travel direction, −1 on the right: the sign of
        the vertical-velocity term Δξy = ±Δż sin γ₀ / v (:func:`wheelpoly_core.wear.
        dynamic_creepages`).
    source : str
        Where the numbers come from (``"fastsim"`` or ``"given"``).
    operating_point : dict
        P, ξx, ξy, φ of the linearisation (``"fastsim"``).
    d_wear_d_spin : float
        ∂W/∂φ [m²] (used with the lateral model, whose spin fluctuates; 0 otherwise).
    """

    wear_m: float
    d_wear_d_load: float
    d_wear_d_creepage_x: float
    d_wear_d_creepage_y: float
    semi_axis_a_m: float
    load_n: float
    contact_angle_rad: float = 0.0
    side_sign: float = 1.0
    source: str = "given"
    operating_point: dict = field(default_factory=dict)
    d_wear_d_spin: float = 0.0

    def to_dict(self) -> dict:
        return {
            "side_sign": self.side_sign,
            "operating_point": dict(self.operating_point),
            "wear_m": self.wear_m,
            "d_wear_d_load_m_per_n": self.d_wear_d_load,
            "d_wear_d_creepage_x_m": self.d_wear_d_creepage_x,
            "d_wear_d_creepage_y_m": self.d_wear_d_creepage_y,
            "d_wear_d_spin_m2": self.d_wear_d_spin,
            "semi_axis_a_m": self.semi_axis_a_m,
            "load_n": self.load_n,
            "contact_angle_rad": self.contact_angle_rad,
            "source": self.source,
        }


def patch_filter(k_per_m, semi_axis_m: float, mode: str = DEFAULT_PATCH_FILTER) -> np.ndarray:
    """Contact-patch filter F(k) for wavenumber k = N/R [1/m] and semi-axis a [m].

    The mean over ±a of e^{ikx} is sin(ka)/(ka); ``"input"`` applies it once (the patch
    averages the roughness), ``"both"`` twice (also the wear a point collects along the
    patch), ``"none"`` returns 1 [Remington 1987].
    """
    if mode not in PATCH_FILTERS:
        raise InvalidParameter(f"must be one of {', '.join(PATCH_FILTERS)}", field="patch_filter")
    k = np.asarray(k_per_m, dtype=float)
    one = np.sinc(k * semi_axis_m / np.pi)  # numpy sinc(x) = sin(πx)/(πx)
    return {"none": np.ones_like(one), "input": one, "both": one**2}[mode]


_patch_values = patch_filter  # (the growth functions' argument of that name shadows it)


def creepage_response(
    h,
    orders,
    radius_m: float,
    contact_stiffness: float,
    contact_angle_rad: float,
    *,
    side_sign: float = 1.0,
    seat_rotation=None,
) -> tuple[np.ndarray, np.ndarray]:
    """Creepage fluctuation per unit roughness, Ξx and Ξy, of order N [1/m].

    The terms of the time-domain creepages (:func:`wheelpoly_core.wear.dynamic_creepages`),
    each written for r = r_N e^{iωt}, ω = N v / R (so d/dt = iω and ω/v = N/R):

    - **rolling radius** (longitudinal): the wheel turns at Ω = v/R; where its radius is
      R + r the contact point moves at v − Ω(R + r), so ξx = −r/R and Ξx = −1/R.
    - **vertical relative velocity** (lateral, through the contact angle):
      ξy = ±u_z·sin γ₀ / v (+ on the left of the travel direction), u_z the relative
      vertical velocity of the wheel and rail *material* at the contact point, which is the
      Hertz approach rate dδ/dt (:func:`wheelpoly_core.wear.creepage.approach_rate`: a
      wheel rolling over its own polygon without compressing the contact does not slip).
      Linearised, δ = P/k_H, so per unit roughness u_z = iω H/k_H and
      Ξy = ±i (N/R) (H/k_H) sin γ₀ — independent of the speed except through H.  It
      vanishes for a round wheel (r = 0).  (The axle's own velocity, ż_w − ż_r =
      iω (H/k_H − 1), would add ∓i (N/R) sin γ₀, which is imaginary and so changes only the
      polygon's phase drift, not its growth, for a real ∂W/∂ξy.)
    - **wheel-seat rotation** (lateral): ξy = −R β̇ / v with β the rotation of the wheel
      seat about x (rigid roll + the FE modes' seat rotations); with β = B per unit
      roughness (``seat_rotation``, from the vehicle's response to the contact forces),
      Ξy = −R·iω·B / v = −i N B.

    Parameters
    ----------
    h : array_like complex
        H of the wheel at the orders' frequencies [N/m].
    orders : array_like
    radius_m, contact_stiffness, contact_angle_rad : float
        R [m], k_H [N/m], γ₀ [rad].
    side_sign : float
        +1 left of the travel direction, −1 right.
    seat_rotation : array_like complex, optional
        B, wheel-seat rotation per unit roughness [rad/m] (None: term omitted).
    """
    h = np.asarray(h, dtype=complex)
    n = np.asarray(orders, dtype=float)
    xi_x = np.full(h.shape, -1.0 / radius_m, dtype=complex)
    xi_y = side_sign * 1j * (n / radius_m) * (h / contact_stiffness) * math.sin(contact_angle_rad)
    if seat_rotation is not None:
        xi_y = xi_y - 1j * n * np.asarray(seat_rotation, dtype=complex)
    return xi_x, xi_y


# ---------------------------------------------------------------------------------------
# the model: H(f) table of one configuration + the wear linearisation
# ---------------------------------------------------------------------------------------


def _pattern(pattern: str, wheel: int) -> np.ndarray:
    if pattern not in PATTERNS:
        raise InvalidParameter(f"must be one of {', '.join(PATTERNS)}", field="pattern")
    if not (isinstance(wheel, int | np.integer) and 0 <= wheel < 8):
        raise InvalidParameter("must be a wheel index 0-7 (2·(wheelset−1) + side)", field="wheel")
    r = np.zeros(8, dtype=complex)
    if pattern in COUPLED_PATTERNS:  # the group whose phases are locked (eigenvector)
        pattern = "wheelset" if pattern == "coupled" else "bogie"
    if pattern == "wheel":
        r[wheel] = 1
    elif pattern == "wheelset":
        r[2 * (wheel // 2) : 2 * (wheel // 2) + 2] = 1
    else:
        r[4 * (wheel // 4) : 4 * (wheel // 4) + 4] = 1
    return r


def _mirror(wheel: int) -> int:
    """The wheel in the same place after the car's running direction is reversed (wheelset
    w ↔ 5 − w, same side)."""
    return 2 * (3 - wheel // 2) + wheel % 2


@dataclass(frozen=True)
class ScreeningModel:
    """H(f) table of one configuration and the linearised wear law (reused across wheels,
    radii and speeds).

    Attributes
    ----------
    frequencies_hz : ndarray (n_f,)
        Table frequencies [Hz] (ascending).
    transfer : ndarray (n_f, 8, 8) complex
        T = (α_W + α_C I + α_R)⁻¹ [N/m] (``ContactForceFRF.transfer``).
    contact_stiffness : float
        k_H [N/m].
    nominal_radius_m : float
        Radius the table was built for [m].
    wear : WearLinearisation
    speed_kmh : float or None
        Speed of the moving-contact correction (None: contacts at rest, speed-independent).
    wheelbase_m : float
    rotation : ndarray (n_f, 8, 8) complex or None
        Wheel-seat rotation per unit roughness, β = G r [rad/m] (None: the seat-rotation
        creepage term is omitted).  Used only when ``seat_rotation_force`` is None.
    compliance : ndarray (n_f, 8, 8) complex or None
        α_W + α_C I + α_R at rest [m/N] (T = compliance⁻¹): with it the moving-load
        correction of the rail receptances is applied per speed (``moving_contacts``).
    rail : ndarray (n_f, 8, 8) complex or None
        α_R at rest [m/N] (the discrete/smeared scale of the moving-load correction).
    rail_rotation, rail_rotation_slope : ndarray (n_f, 8, 8) complex or None
        Rail cross-section rotation ψ [rad/N] and ∂ψ/∂x [rad/(m N)] under contact i per
        contact force j (:class:`~wheelpoly_core.sim.frequency.ContactForceFRF`); None: the
        rail-rotation creepage term is omitted.
    seat_rotation_force : ndarray (n_f, 8, 8) complex or None
        Wheel-seat rotation per contact force, S = −B_rot (K − ω²M + iωC)⁻¹ B_cᵀ [rad/N]
        (β = S T r for any T, so the seat term follows the moving-load T).
    rail_head_height : float
        e [m] of the rail-rotation term (``track.rail_head_height``).
    track : Track or None
        The track (smeared moving-load correction).
    lateral : LateralTables or None
        With the lateral model (``model.lateral``): the tables of its linearisation
        (:mod:`wheelpoly_core.wear.lateral_screening`); the growth matrix then comes from the
        coupled vertical/lateral contact solve.
    lateral_states : tuple of LateralState
        Running states of the wheelsets the lateral linearisation is averaged over with their
        weights (default: centred, unyawed; :func:`~wheelpoly_core.wear.lateral_screening.
        states_from_run` takes them from a run with a lateral irregularity).
    """

    frequencies_hz: np.ndarray
    transfer: np.ndarray
    contact_stiffness: float
    nominal_radius_m: float
    wear: WearLinearisation
    speed_kmh: float | None = None
    wheelbase_m: float = 2.5
    rotation: np.ndarray | None = None
    compliance: np.ndarray | None = None
    rail: np.ndarray | None = None
    rail_rotation: np.ndarray | None = None
    rail_rotation_slope: np.ndarray | None = None
    seat_rotation_force: np.ndarray | None = None
    rail_head_height: float = 0.0
    track: object = None
    lateral: object = None
    lateral_states: tuple = ()

    def transfer_at(self, frequencies_hz, table: np.ndarray | None = None) -> np.ndarray:
        """T (or another (n_f, 8, 8) ``table`` of the model) at arbitrary frequencies by
        linear interpolation of the table (n, 8, 8)."""
        values = self.transfer if table is None else table
        f = np.atleast_1d(np.asarray(frequencies_hz, dtype=float))
        tab = self.frequencies_hz
        if f.size and (f.min() < tab[0] - 1e-9 or f.max() > tab[-1] + 1e-9):
            # below the table: the speed is too low for the lowest order (raise it); above:
            # too high for the highest order (lower it, or the highest order)
            advice = (
                "raise the speed or the lowest order"
                if f.min() < tab[0] - 1e-9
                else "lower the speed or the highest order"
            )
            raise InvalidParameter(
                f"order frequencies {f.min():.3g}-{f.max():.0f} Hz outside the model's "
                f"{tab[0]:g}-{tab[-1]:g} Hz ({advice})",
                field="speed_kmh",
            )
        if tab.size == f.size and np.array_equal(tab, f):
            return values
        i = np.clip(np.searchsorted(tab, f) - 1, 0, tab.size - 2)
        w = ((f - tab[i]) / (tab[i + 1] - tab[i]))[:, None, None]
        return (1 - w) * values[i] + w * values[i + 1]

    def h(self, frequencies_hz, wheel: int = 0, pattern: str = "wheelset") -> np.ndarray:
        """H of ``wheel`` for the roughness ``pattern`` at the frequencies (n,) [N/m]
        (contacts at rest; a coupled pattern: all wheels of its group in phase)."""
        r = _pattern(pattern, wheel)
        return self.transfer_at(frequencies_hz)[:, wheel, :] @ r


def _rotation_transfer(scenario: Scenario, f: np.ndarray, transfer: np.ndarray) -> np.ndarray:
    """G(f) = −B_rot (K − ω² M + iω C)⁻¹ B_cᵀ T: wheel-seat rotation about x per unit
    roughness [rad/m] (the vehicle loaded by the contact forces P = T r, which act on it as
    −B_cᵀ P, :mod:`wheelpoly_core.sim.frequency`)."""
    return _seat_rotation_per_force(scenario, f) @ transfer


def _seat_rotation_per_force(scenario: Scenario, f: np.ndarray) -> np.ndarray:
    """S(f) = −B_rot (K − ω² M + iω C)⁻¹ B_cᵀ: wheel-seat rotation about x per contact
    force [rad/N]."""
    from wheelpoly_core.sim.vehicle import vehicle_matrices

    vm = vehicle_matrices(scenario.vehicle, scenario.wheelset)
    b, br = vm.B_contact, vm.B_rotation
    m = np.diag(vm.mass)
    out = np.empty((f.size, 8, 8), dtype=complex)
    for lo in range(0, f.size, 256):
        w = 2 * np.pi * f[lo : lo + 256]
        dyn = vm.K[None] - (w**2)[:, None, None] * m[None] + 1j * w[:, None, None] * vm.C[None]
        x = np.linalg.solve(dyn, np.broadcast_to(b.T, (w.size, *b.T.shape)))
        out[lo : lo + w.size] = -(br[None] @ x)
    return out


def linearise_wear(
    scenario: Scenario | None = None,
    condition=None,
    *,
    wheel: int = 0,
    speed_kmh: float = 300.0,
    grid: int | None = None,
    wear_coefficient: float | None = None,
    hardness: float | None = None,
) -> WearLinearisation:
    """∂W/∂P and ∂W/∂ξ of the steady wear of one wheel, from
    :func:`wheelpoly_core.wear.wear_sensitivity` (the FASTSIM/Archard kernel of the
    time-domain loop, central differences) at its steady creepages
    (:func:`wheelpoly_core.wear.steady_creepages`, running forward) and the static wheel
    load with its Hertz ellipse.  ``speed_kmh`` matters only with a wear map (W per passage
    does not depend on v otherwise).  None: the wear package's defaults."""
    from wheelpoly_core.sim.contact import hertz_contact
    from wheelpoly_core.sim.vehicle import vehicle_matrices
    from wheelpoly_core.wear import archard
    from wheelpoly_core.wear.creepage import OperatingCondition, steady_creepages
    from wheelpoly_core.wear.fastsim import DEFAULT_GRID
    from wheelpoly_core.wear.sensitivity import wear_sensitivity

    sc = Scenario() if scenario is None else scenario
    cond = OperatingCondition() if condition is None else condition
    _pattern("wheel", wheel)
    radius = sc.wheelset.wheel_radius
    p0 = float(vehicle_matrices(sc.vehicle, sc.wheelset).static_wheel_loads[wheel])
    g = DEFAULT_GRID if grid is None else grid
    k_w = archard.DEFAULT_WEAR_COEFFICIENT if wear_coefficient is None else wear_coefficient
    h_w = archard.DEFAULT_HARDNESS if hardness is None else hardness
    contact_angle = float(cond.contact_angle)
    if sc.model.lateral:
        # the loop's wear with the lateral model (wear.run): the profiles' ellipse at the
        # centred position, the condition's traction (centred, unyawed), the kernel's steady
        # creepages at the running state (rolling radii of the rails' static spread, spin)
        import dataclasses as _dc

        from wheelpoly_core.wear.lateral_screening import contact_point
        from wheelpoly_core.wear.run import contact_ellipse

        a0, b0 = contact_ellipse(sc, p0)
        centred = _dc.replace(cond, yaw_angle=0.0, lateral_offset=0.0)
        steady = steady_creepages(centred, wheel_radius=radius, normal_force=p0, a=a0, b=b0,
                                  grid=g)  # fmt: skip
        pt = contact_point(sc)
        traction = float(steady.traction_x[wheel])
        load = float(pt.p0[wheel])
        cx = traction + float(pt.creepage[wheel, 0])
        cy, phi = float(pt.creepage[wheel, 1]), float(pt.creepage[wheel, 2])
        contact_angle = float(pt.geo["delta"][wheel])
    else:
        hz = hertz_contact(p0, radius, sc.contact)
        a0, b0 = hz.a, hz.b
        steady = steady_creepages(cond, wheel_radius=radius, normal_force=p0, a=a0, b=b0,
                                  grid=g)  # fmt: skip
        traction, load = None, p0
        cx, cy = float(steady.creepage_x[wheel]), float(steady.creepage_y[wheel])
        phi = float(steady.spin[wheel])
    sens = wear_sensitivity(
        load,
        cx,
        cy,
        phi,
        speed=_speed(speed_kmh) / 3.6,
        a0=a0,
        b0=b0,
        p0_force=p0,
        mu=cond.mu,
        grid=g,
        wear_coefficient=k_w,
        hardness=h_w,
    )
    point = {
        "normal_force_n": load,
        "creepage_x": sens.creepage_x,
        "creepage_y": sens.creepage_y,
        "spin_per_m": sens.spin,
        "slip_area_fraction": sens.slip_area_fraction,
        "mu": cond.mu,
        "grid": g,
    }
    if traction is not None:
        point.update(traction_creepage_x=traction, wear_coefficient=k_w, hardness=h_w,
                     semi_axis_b_m=b0, static_load_n=p0, speed_kmh=float(speed_kmh))  # fmt: skip
    return WearLinearisation(
        wear_m=sens.wear_per_revolution,
        d_wear_d_load=sens.dw_dforce,
        d_wear_d_creepage_x=sens.dw_dcreepage_x,
        d_wear_d_creepage_y=sens.dw_dcreepage_y,
        semi_axis_a_m=a0,
        load_n=load,
        contact_angle_rad=contact_angle,
        side_sign=1.0 if wheel % 2 == 0 else -1.0,
        source="fastsim",
        operating_point=point,
        d_wear_d_spin=sens.dw_dspin if traction is not None else 0.0,
    )


def screening_model(
    scenario: Scenario | None = None,
    condition=None,
    *,
    frequencies_hz=None,
    f_max_hz: float = 2500.0,
    step_hz: float = 1.0,
    speed_kmh: float | None = None,
    wheel: int = 0,
    wear: WearLinearisation | None = None,
    frf=None,
    seat_rotation: bool = True,
) -> ScreeningModel:
    """Build the H(f) table and the wear linearisation of one configuration.

    Parameters
    ----------
    scenario : Scenario, optional
        Vehicle/track/contact parameters (default ``Scenario()``).
    condition : OperatingCondition, optional
        Steady creepages (yaw, conicity, traction ...; default
        ``wheelpoly_core.wear.OperatingCondition()``).
    frequencies_hz : array_like, optional
        Table frequencies [Hz] (> 0, ascending); default ``step_hz``..``f_max_hz``.
    speed_kmh : float, optional
        Moving-contact correction of the rail receptances at this speed (None: at rest, one
        table for every speed).
    wheel : int
        Wheel whose operating condition is linearised (0-7).
    wear : WearLinearisation, optional
        Use these derivatives instead of FASTSIM's (studies, tests).
    frf : ContactForceFRF, optional
        An H(f) already computed for this scenario (its frequencies become the table).
    seat_rotation : bool
        Include the wheel-seat rotation creepage term (default True, as the time domain).

    Cost: one :func:`contact_force_frf` (≈ 0.4 ms per frequency) and one
    :func:`wear_sensitivity` (a few FASTSIM calls).
    """
    from wheelpoly_core.sim.frequency import contact_force_frf

    sc = Scenario() if scenario is None else scenario
    if frf is None:
        if frequencies_hz is None:
            if not (f_max_hz > step_hz > 0):
                raise InvalidParameter("need f_max_hz > step_hz > 0", field="f_max_hz")
            n = math.floor(f_max_hz / step_hz + 1e-9)
            frequencies_hz = step_hz * np.arange(1, n + 1)
        f = np.asarray(frequencies_hz, dtype=float)
        if f.ndim != 1 or f.size < 2 or np.any(np.diff(f) <= 0) or f[0] <= 0:
            raise InvalidParameter("must be >= 2 ascending frequencies > 0", field="frequencies_hz")
        frf = contact_force_frf(sc, f, speed_kmh=speed_kmh)
    if wear is None:
        wear = linearise_wear(sc, condition, wheel=wheel)
    f_tab = np.asarray(frf.frequencies_hz, dtype=float)
    s_rot = _seat_rotation_per_force(sc, f_tab) if seat_rotation else None
    at_rest = frf.speed_kmh is None
    lat_tables = None
    if sc.model.lateral:
        from wheelpoly_core.wear.lateral_screening import CENTRED, lateral_tables_for

        lat_tables = lateral_tables_for(sc, f_tab, frf.wheel)
    return ScreeningModel(
        frequencies_hz=np.asarray(frf.frequencies_hz, dtype=float),
        transfer=frf.transfer,
        contact_stiffness=1.0 / frf.contact_receptance,
        nominal_radius_m=sc.wheelset.wheel_radius,
        wear=wear,
        speed_kmh=frf.speed_kmh,
        wheelbase_m=frf.wheelbase_m,
        rotation=None if s_rot is None else s_rot @ frf.transfer,
        # the per-speed moving-load correction needs the table at rest
        compliance=frf.wheel + frf.rail + frf.contact_receptance * np.eye(8)[None]
        if at_rest
        else None,
        rail=frf.rail if at_rest else None,
        rail_rotation=frf.rail_rotation,
        rail_rotation_slope=frf.rail_rotation_slope,
        seat_rotation_force=s_rot,
        rail_head_height=float(sc.track.rail_head_height),
        track=sc.track,
        lateral=lat_tables,
        lateral_states=CENTRED if lat_tables is not None else (),
    )


# ---------------------------------------------------------------------------------------
# growth rates
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GrowthSpectrum:
    """Growth rate of every order of one wheel at one speed (or a speed distribution).

    Attributes
    ----------
    orders : ndarray (n,) int
    frequencies_hz : ndarray (n,)
        f_N = N v/(2πR) [Hz] (at the distance-weighted mean speed for a distribution).
    growth_db_per_1000km : ndarray (n,)
        20·log10(e)·g_N·1e6, positive grows.
    growth_per_m : ndarray (n,)
        g_N [1/m].
    h : ndarray (n,) complex
        H of the wheel at f_N [N/m] (NaN for a distribution).
    load_term, creepage_term : ndarray (n,)
        The shares of −Re(c_N)/(2πR) from the force and the creepage terms [1/m].
    speed_kmh : float or None
        The speed (None for a distribution).
    radius_m : float
    band : tuple (low, high)
    most_unstable_order : int
        Largest growth within the band.
    wheel : int
    pattern, patch_filter, direction : str
    speed_bands : tuple of SpeedBand
        The distribution (empty for one speed).
    pattern_vectors : ndarray (n, k) complex or None
        For a coupled pattern: per order the most unstable eigenvector over the wheels
        ``pattern_wheels`` (amplitude relative to the largest, phase relative to it).
    pattern_wheels : tuple of int
    """

    orders: np.ndarray
    frequencies_hz: np.ndarray
    growth_db_per_1000km: np.ndarray
    growth_per_m: np.ndarray
    h: np.ndarray
    load_term: np.ndarray
    creepage_term: np.ndarray
    speed_kmh: float | None
    radius_m: float
    band: tuple[int, int]
    most_unstable_order: int
    wheel: int
    pattern: str
    patch_filter: str
    direction: str
    speed_bands: tuple = field(default=())
    pattern_vectors: np.ndarray | None = None
    pattern_wheels: tuple = ()

    def growth_of(self, order: int) -> float:
        """Growth of one order [dB per 1000 km]."""
        i = np.flatnonzero(self.orders == order)
        if i.size == 0:
            raise InvalidParameter(f"order {order} not screened", field="order")
        return float(self.growth_db_per_1000km[i[0]])

    def to_dict(self) -> dict:
        return {
            "speed_kmh": self.speed_kmh,
            "radius_m": self.radius_m,
            "wheel": self.wheel,
            "wheel_label": f"{self.wheel // 2 + 1}{'LR'[self.wheel % 2]}",
            "pattern": self.pattern,
            "patch_filter": self.patch_filter,
            "direction": self.direction,
            "band": list(self.band),
            "most_unstable_order": self.most_unstable_order,
            "most_unstable_growth_db_per_1000km": self.growth_of(self.most_unstable_order),
            "speed_distribution": [b.to_dict() for b in self.speed_bands],
            "orders": [
                {
                    "order": int(n),
                    "frequency_hz": float(f),
                    "growth_db_per_1000km": float(g),
                    **({} if self.pattern_vectors is None else {"pattern": self._vector(i)}),
                }
                for i, (n, f, g) in enumerate(
                    zip(self.orders, self.frequencies_hz, self.growth_db_per_1000km, strict=True)
                )
            ],
        }

    def _vector(self, i: int) -> dict:
        """The eigenvector of order row ``i``: wheel labels, relative amplitude, phase."""
        v = self.pattern_vectors[i]
        return {
            "wheels": [f"{j // 2 + 1}{'LR'[j % 2]}" for j in self.pattern_wheels],
            "amplitude": np.round(np.abs(v), 6).tolist(),
            "phase_deg": np.round(np.degrees(np.angle(v)), 3).tolist(),
        }

    def to_pandas(self):
        import pandas as pd

        return pd.DataFrame(
            {
                "order": self.orders,
                "frequency_hz": self.frequencies_hz,
                "growth_db_per_1000km": self.growth_db_per_1000km,
                "growth_per_m": self.growth_per_m,
                "load_term_per_m": self.load_term,
                "creepage_term_per_m": self.creepage_term,
                "h_magnitude_kn_per_mm": np.abs(self.h) * 1e-6,
                "h_phase_deg": np.degrees(np.angle(self.h)),
            }
        )


@dataclass(frozen=True)
class SpeedBand:
    """A speed band of a distribution: evaluated at ``n_points`` speeds evenly spread over
    [low, high] (one point if low == high), weighted by its share of the distance."""

    low_kmh: float
    high_kmh: float
    weight: float

    def speeds(self, n_points: int = 5) -> np.ndarray:
        if self.high_kmh == self.low_kmh:
            return np.array([self.low_kmh])
        return self.low_kmh + (self.high_kmh - self.low_kmh) * (np.arange(n_points) + 0.5) / (
            n_points
        )

    def to_dict(self) -> dict:
        return {"low_kmh": self.low_kmh, "high_kmh": self.high_kmh, "weight": self.weight}


def _orders(orders) -> np.ndarray:
    n = np.atleast_1d(np.asarray(orders))
    if n.ndim != 1 or n.size == 0:
        raise InvalidParameter("must be a non-empty list of orders", field="orders")
    if not np.all(np.isfinite(n.astype(float))) or np.any(n != np.round(n)) or np.any(n < 1):
        raise InvalidParameter("must be whole numbers >= 1", field="orders")
    return n.astype(int)


def _speed(v) -> float:
    v = float(v)
    lo, hi = SPEED_RANGE_KMH
    if not (math.isfinite(v) and lo <= v <= hi):
        raise InvalidParameter(f"must be within {lo:g}-{hi:g} km/h, got {v:g}", field="speed_kmh")
    return v


def _band(band, orders: np.ndarray) -> tuple[int, int]:
    lo, hi = (int(band[0]), int(band[1]))
    if not (1 <= lo <= hi):
        raise InvalidParameter("must be two orders 1 <= low <= high", field="band")
    if not np.any((orders >= lo) & (orders <= hi)):
        raise InvalidParameter("no screened order lies in the band", field="band")
    return lo, hi


def _frequencies_hz(orders: np.ndarray, speeds_kmh, radius_m: float) -> np.ndarray:
    """Passing frequency f = N v / (2πR) [Hz] of each (speed, order), (n_speeds, n_orders);
    ``speeds_kmh`` [km/h] a scalar or 1-D, ``radius_m`` [m]."""
    v = np.atleast_1d(np.asarray(speeds_kmh, dtype=float))
    return orders[None, :] * (v[:, None] / 3.6) / (2 * math.pi * radius_m)


def _setup(scenario, radius_m, model, band, orders: np.ndarray):
    """(scenario, validated radius [m], validated band) shared by the growth functions."""
    sc = Scenario() if scenario is None else scenario
    return sc, _radius(radius_m, model, sc), _band(band, orders)


# ---------------------------------------------------------------------------------------
# the wheels' growth-rate matrix
# ---------------------------------------------------------------------------------------

#: |g| cap of the discrete/smeared scale of the moving-load correction (as
#: :func:`~wheelpoly_core.sim.frequency.contact_force_frf`)
_SCALE_CAP = 2.0


def _same_rail_pairs():
    """(i, j, column) of the same-rail entries the moving-load correction changes: the
    point receptances (ξ = 0) and the transfers between the wheelsets of a bogie, the
    leading wheel observed ahead of the trailing load (ξ = +W, column 1) and the trailing
    one behind the leading load (ξ = −W, column 2)."""
    out = []
    for bogie in (0, 1):
        for side in (0, 1):
            lead, trail = 4 * bogie + side, 4 * bogie + 2 + side
            out += [(lead, lead, 0), (trail, trail, 0), (lead, trail, 1), (trail, lead, 2)]
    return tuple(out)


def _capped(g: np.ndarray) -> np.ndarray:
    mag = np.abs(g)
    return np.where(mag > _SCALE_CAP, _SCALE_CAP * g / np.where(mag > 0, mag, 1.0), g)


def _coupling(model: ScreeningModel, f: np.ndarray, v: np.ndarray, moving: bool):
    """T (m, 8, 8) [N/m], the rail's rotation rate per contact force ρ (m, 8, 8) [rad/(s N)]
    or None, and the seat rotation per unit roughness G (m, 8, 8) [rad/m] or None, at the
    frequencies ``f`` (m,) [Hz] and speeds ``v`` (m,) [m/s].

    ρ is the *material* rate ∂ψ/∂t at fixed x under the (moving) contact: with the contacts
    at rest iωψ − v ∂ψ/∂x (the field convected past the contact), and with ``moving`` the
    change that motion causes on the smeared track (Doppler: the transfer between the
    wheelsets changes phase by ~(v/c)·k·W) scaled by discrete/smeared, exactly as the
    deflection receptances α_R of T (same-rail point and wheelbase entries).  Without a
    compliance table (synthetic models) T is the model's table and nothing is corrected.
    """
    tables = (model.transfer, model.compliance, model.rail, model.rail_rotation,
              model.rail_rotation_slope, model.seat_rotation_force, model.rotation,
              model.track)  # fmt: skip
    key = (*map(id, tables), float(model.rail_head_height), float(model.wheelbase_m),
           bool(moving), f.tobytes(), np.asarray(v, dtype=float).tobytes())  # fmt: skip
    hit = _COUPLINGS.get(key)
    # the tables themselves are held with the result (no id can be reused meanwhile) and
    # checked by identity
    if hit is not None and all(a is b for a, b in zip(hit[0], tables, strict=True)):
        return hit[1]
    out = _coupling_uncached(model, f, v, moving)
    if len(_COUPLINGS) >= 8:
        _COUPLINGS.pop(next(iter(_COUPLINGS)))
    _COUPLINGS[key] = (tables, out)
    return out


#: the last few couplings: the modes of a duty cycle share one table and differ only in
#: their wear linearisation, so their growth matrices reuse T, ρ and G
_COUPLINGS: dict = {}


def _coupling_uncached(model: ScreeningModel, f: np.ndarray, v: np.ndarray, moving: bool):
    from wheelpoly_core.sim.frequency import smeared_rail_receptance

    comp = None if model.compliance is None else model.transfer_at(f, model.compliance).copy()
    w = 2 * np.pi * f
    rate = None
    if model.rail_rotation is not None and model.rail_head_height > 0:
        rot = model.transfer_at(f, model.rail_rotation)
        slope = model.transfer_at(f, model.rail_rotation_slope)
        rate = 1j * w[:, None, None] * rot - v[:, None, None] * slope
    if moving and comp is not None and model.track is not None and model.rail is not None:
        rail = model.transfer_at(f, model.rail)
        rate0 = None if rate is None else rate.copy()
        wb = model.wheelbase_m
        xi = [0.0, wb, -wb]
        # vectorised (each frequency with its own speed), one root-finding per speed set
        mov = smeared_rail_receptance(model.track, v, f, xi, ("z", "psi_rate"))
        rest = smeared_rail_receptance(model.track, 0.0, f, xi, ("z", "psi", "psi_x"))
        z_mov, z_rest = mov["z"], rest["z"]
        if rate is not None:
            r_mov = mov["psi_rate"]
            r_rest = 1j * w[:, None] * rest["psi"] - v[:, None] * rest["psi_x"]
        for i, j, col in _same_rail_pairs():
            g = _capped(rail[:, i, j] / z_rest[:, col])
            comp[:, i, j] += (z_mov[:, col] - z_rest[:, col]) * g
            if rate is not None:
                g = _capped(rate0[:, i, j] / r_rest[:, col])
                rate[:, i, j] += (r_mov[:, col] - r_rest[:, col]) * g
    t = model.transfer_at(f) if comp is None else np.linalg.inv(comp)
    if model.seat_rotation_force is not None:
        g_seat = model.transfer_at(f, model.seat_rotation_force) @ t
    elif model.rotation is not None:
        g_seat = model.transfer_at(f, model.rotation)
    else:
        g_seat = None
    return t, rate, g_seat


@dataclass(frozen=True)
class GrowthMatrix:
    """Wear per revolution of each wheel per unit roughness of each wheel, forward running.

    One revolution maps the order-N roughness vector r (8,) to r − C r, C = ``load`` +
    ``creepage`` [–], C_ij = F·[(∂W/∂P) T_ij + (∂W/∂ξx)(Ξx)_ij + (∂W/∂ξy)_i (Ξy)_ij]:
    row i the worn wheel, column j the rough one (through the cross-receptances of the
    rail, the car and the contact), F the patch filter.  ``transfer`` T (…, 8, 8) [N/m] is
    the one used (moving-load corrected with ``moving``), ``rail_creepage_x`` the rail
    rotation's part of Ξx per unit roughness [1/m] (zeros without it).  Shapes
    (n_speeds, n_orders, 8, 8).
    """

    orders: np.ndarray
    speeds_kmh: np.ndarray
    frequencies_hz: np.ndarray
    load: np.ndarray
    creepage: np.ndarray
    transfer: np.ndarray
    radius_m: float
    rail_creepage_x: np.ndarray | None = None

    @property
    def total(self) -> np.ndarray:
        return self.load + self.creepage

    def alternating(self) -> GrowthMatrix:
        """The mean of forward and reversed running: reversed, the car is the mirror image
        (wheelset w ↔ 5 − w, same side) running forward, and the wheel turns the other way,
        which conjugates the order's complex amplitude: C_b = P C̄_f P, P the mirror
        permutation.  The wear per revolution is first order, so alternating iterations
        grow as exp(−(C_f + C_b)/2 per revolution)."""
        m = [_mirror(j) for j in range(8)]

        def avg(c):
            return 0.5 * (c + np.conj(c[..., m, :][..., :, m]))

        return dataclasses.replace(
            self, load=avg(self.load), creepage=avg(self.creepage), rail_creepage_x=None
        )

    def weighted(self, weights: np.ndarray) -> GrowthMatrix:
        """Distance-weighted mean over the speeds (weights sum to 1): one speed row."""
        w = np.asarray(weights, dtype=float)[:, None, None, None]

        def avg(c):
            return np.sum(w * c, axis=0, keepdims=True)

        return dataclasses.replace(
            self,
            load=avg(self.load),
            creepage=avg(self.creepage),
            transfer=np.full_like(self.transfer[:1], np.nan),
            rail_creepage_x=None,
        )


def growth_matrix(
    model: ScreeningModel,
    orders,
    speeds_kmh,
    *,
    radius_m: float | None = None,
    patch_filter: str = DEFAULT_PATCH_FILTER,
    moving_contacts: bool = True,
) -> GrowthMatrix:
    """The wheels' growth-rate matrix C per order and speed, forward running (see
    :class:`GrowthMatrix`; ``.alternating()`` for both directions).

    The creepage terms are those of :func:`creepage_response` per wheel pair: Ξx = −δ_ij/R
    (rolling radius) − (e/v) Σ_k ρ_ik T_kj (the rail head's fore-aft velocity e·∂ψ/∂t at the
    contact from the rail's rotation, ρ of :func:`_coupling`), Ξy = ±i(N/R) T_ij/k_H sin γ₀
    (approach rate) − iN G_ij (wheel-seat rotation).  The wheels share the model's wear
    linearisation, ∂W/∂ξy mirrored on the other side.
    """
    n = _orders(orders)
    speeds = np.atleast_1d(np.asarray(speeds_kmh, dtype=float))
    r = model.nominal_radius_m if radius_m is None else float(radius_m)
    f = _frequencies_hz(n, speeds, r)  # (n_s, n_o)
    v = np.broadcast_to((speeds / 3.6)[:, None], f.shape)
    t, rate, g_seat = _coupling(model, f.ravel(), v.ravel(), moving_contacts)
    lin = model.wear
    if model.lateral is not None:
        return _lateral_growth_matrix(model, n, speeds, f, v, r, t, rate, patch_filter)
    nn = np.broadcast_to(n[None, :], f.shape).ravel()[:, None, None].astype(float)
    side = np.where(np.arange(8) % 2 == 0, 1.0, -1.0)
    d_y = lin.d_wear_d_creepage_y * np.where(side == lin.side_sign, 1.0, -1.0)
    eye = np.eye(8)[None]
    rail_x = (
        np.zeros_like(t)
        if rate is None
        else -(model.rail_head_height / v.ravel()[:, None, None]) * (rate @ t)
    )
    xi_x = -eye / r + rail_x
    xi_y = side[None, :, None] * 1j * (nn / r) * t / model.contact_stiffness
    xi_y = xi_y * math.sin(lin.contact_angle_rad)
    if g_seat is not None:
        xi_y = xi_y - 1j * nn * g_seat
    filt = _patch_values(n / r, lin.semi_axis_a_m, patch_filter)
    filt = np.broadcast_to(filt[None, :], f.shape).ravel()[:, None, None]
    load = lin.d_wear_d_load * t * filt
    creep = (lin.d_wear_d_creepage_x * xi_x + d_y[None, :, None] * xi_y) * filt
    return _growth_matrix(n, speeds, f, r, load, creep, t, rail_x)


def _growth_matrix(n, speeds, f, r, load, creep, transfer, rail_x) -> GrowthMatrix:
    """The :class:`GrowthMatrix` of the flat (speed × order, 8, 8) arrays, shaped
    (*f.shape, 8, 8) as the frequencies (speeds × orders)."""
    shape = (*f.shape, 8, 8)
    return GrowthMatrix(
        orders=n,
        speeds_kmh=speeds,
        frequencies_hz=f,
        load=load.reshape(shape),
        creepage=creep.reshape(shape),
        transfer=transfer.reshape(shape),
        radius_m=r,
        rail_creepage_x=rail_x.reshape(shape),
    )


def _lateral_wear(model: ScreeningModel, point) -> np.ndarray:
    """(8, 4) ∂W/∂(P, ξx, ξy, φ) of every wheel at a lateral running state: the model's
    linearisation (mirrored to the right wheels) at the centred state, else FASTSIM/Archard
    at the state's steady creepages (plus the condition's traction) with the same wear law,
    ellipse and loads."""
    lin = model.wear
    side = np.where(np.arange(8) % 2 == 0, 1.0, -1.0)
    mirror = np.where(side == lin.side_sign, 1.0, -1.0)
    base = np.array([lin.d_wear_d_load, lin.d_wear_d_creepage_x, lin.d_wear_d_creepage_y,
                     lin.d_wear_d_spin])  # fmt: skip
    out = np.tile(base, (8, 1))
    out[:, 2:] *= mirror[:, None]
    if point.state.y_m == 0.0 and point.state.yaw_rad == 0.0:
        return out
    op = lin.operating_point
    if "traction_creepage_x" not in op:
        raise InvalidParameter(
            "a lateral state needs the FASTSIM linearisation of linearise_wear (its wear law)",
            field="lateral_states",
        )
    from wheelpoly_core.wear.sensitivity import wear_sensitivity

    for j in range(8):
        cx, cy, phi = point.creepage[j]
        key = (float(point.p0[j]), float(cx + op["traction_creepage_x"]), float(cy), float(phi),
               tuple(sorted((k, v) for k, v in op.items() if not isinstance(v, list))),
               lin.semi_axis_a_m)  # fmt: skip
        d = _STATE_WEAR.get(key)
        if d is None:
            sens = wear_sensitivity(
                key[0], key[1], key[2], key[3], speed=op["speed_kmh"] / 3.6,
                a0=lin.semi_axis_a_m, b0=op["semi_axis_b_m"], p0_force=op["static_load_n"],
                mu=op["mu"], grid=op["grid"], wear_coefficient=op["wear_coefficient"],
                hardness=op["hardness"],
            )  # fmt: skip
            d = np.array([sens.dw_dforce, sens.dw_dcreepage_x, sens.dw_dcreepage_y,
                          sens.dw_dspin])  # fmt: skip
            if len(_STATE_WEAR) >= 256:
                _STATE_WEAR.pop(next(iter(_STATE_WEAR)))
            _STATE_WEAR[key] = d
        out[j] = d
    return out


_STATE_WEAR: dict = {}


def _lateral_growth_matrix(model, n, speeds, f, v, r, t, rate, patch_filter) -> GrowthMatrix:
    """The growth matrix with the lateral model: per running state (``model.lateral_states``)
    the coupled vertical/lateral contact solve of :func:`~wheelpoly_core.wear.
    lateral_screening.lateral_responses` gives Δp, Δξx, Δξy, Δφ per unit roughness; the
    rail rotation's fore-aft creepage −(e/v)·ρ·ΔF_up is added as in the vertical model; the
    wear of each wheel's row uses its own derivatives; the states' matrices are averaged
    with their weights."""
    from wheelpoly_core.wear.lateral_screening import CENTRED, contact_point, lateral_responses

    tab = model.lateral
    states = tuple(model.lateral_states) or CENTRED
    weights = np.array([st.weight for st in states], dtype=float)
    if not weights.sum() > 0:
        raise InvalidParameter("the states' weights must sum to > 0", field="lateral_states")
    weights = weights / weights.sum()
    fr, vr = f.ravel(), v.ravel()
    comp = np.linalg.inv(t)
    filt = _patch_values(n / r, model.wear.semi_axis_a_m, patch_filter)
    filt = np.broadcast_to(filt[None, :], f.shape).ravel()[:, None, None]
    load = np.zeros_like(t)
    creep = np.zeros_like(t)
    p_mean = np.zeros_like(t)
    rail_x_mean = np.zeros_like(t)
    for st, w in zip(states, weights, strict=True):
        pt = contact_point(tab.scenario, st, rail_y_static=tab.rail_y_static,
                           rail_theta_static=tab.rail_theta_static)  # fmt: skip
        res = lateral_responses(tab, pt, fr, vr, comp, model.transfer_at,
                                1.0 / model.contact_stiffness)  # fmt: skip
        rail_x = (
            np.zeros_like(t)
            if rate is None
            else -(model.rail_head_height / vr[:, None, None]) * (rate @ res["fup"])
        )
        dw = _lateral_wear(model, pt)
        load += w * dw[None, :, 0:1] * res["p"] * filt
        creep += w * (dw[None, :, 1:2] * (res["xi_x"] + rail_x) + dw[None, :, 2:3] * res["xi_y"]
                      + dw[None, :, 3:4] * res["spin"]) * filt  # fmt: skip
        p_mean += w * res["p"]
        rail_x_mean += w * rail_x
    return _growth_matrix(n, speeds, f, r, load, creep, p_mean, rail_x_mean)


def _group(pattern: str, wheel: int) -> list[int]:
    """Wheels whose roughness phases are locked together with ``wheel``'s."""
    if pattern == "coupled":
        return [2 * (wheel // 2), 2 * (wheel // 2) + 1]
    return list(range(4 * (wheel // 4), 4 * (wheel // 4) + 4))


def _pattern_rates(gm: GrowthMatrix, wheel: int, pattern: str):
    """(g, load, creep, h, vectors, group) of ``wheel`` from a growth matrix: per row
    (…, n_o) [1/m] and, for a coupled pattern, the most unstable eigenvector (…, n_o, k)
    normalised to 1 at its largest entry (phase 0 there)."""
    two_pi_r = 2 * math.pi * gm.radius_m
    if pattern in FIXED_PATTERNS:
        r = _pattern(pattern, wheel)
        cl = gm.load[..., wheel, :] @ r
        cc = gm.creepage[..., wheel, :] @ r
        h = gm.transfer[..., wheel, :] @ r
        g = -(cl + cc).real / two_pi_r
        return g, -cl.real / two_pi_r, -cc.real / two_pi_r, h, None, None
    grp = _group(pattern, wheel)
    c = gm.total[..., grp, :][..., :, grp]
    lam, vec = np.linalg.eig(c)
    best = np.argmin(lam.real, axis=-1)  # most unstable: largest −Re λ
    lam_b = np.take_along_axis(lam, best[..., None], axis=-1)[..., 0]
    v_b = np.take_along_axis(vec, best[..., None, None], axis=-1)[..., 0]
    # the exact split of λ into the force and creepage parts: λ = uᴴ C v / uᴴ v with the left
    # eigenvector u (a row of V⁻¹), linear in C
    u_b = np.take_along_axis(np.linalg.inv(vec), best[..., None, None], axis=-2)[..., 0, :]
    cl = gm.load[..., grp, :][..., :, grp]
    lam_l = np.einsum("...i,...ij,...j->...", u_b, cl, v_b) / np.einsum("...i,...i->...", u_b, v_b)
    top = np.argmax(np.abs(v_b), axis=-1)
    ref = np.take_along_axis(v_b, top[..., None], axis=-1)
    v_b = v_b / ref
    r8 = np.zeros((*v_b.shape[:-1], 8), dtype=complex)
    r8[..., grp] = v_b
    k = grp.index(wheel)
    t = gm.transfer
    h = np.einsum("...j,...j->...", t[..., wheel, :], r8)
    with np.errstate(invalid="ignore", divide="ignore"):
        h = h / v_b[..., k]
    g = -lam_b.real / two_pi_r
    return g, -lam_l.real / two_pi_r, -(lam_b - lam_l).real / two_pi_r, h, v_b, grp


def _rates(
    model: ScreeningModel,
    orders: np.ndarray,
    speeds_kmh: np.ndarray,
    radius_m: float,
    wheel: int,
    pattern: str,
    patch: str,
    direction: str,
    moving: bool = True,
    weights: np.ndarray | None = None,
    mixture: Sequence[tuple[ScreeningModel, float]] | None = None,
):
    """(frequencies, H, g, load term, creepage term, pattern vectors, group), each
    (n_speeds, n_orders) (one row with ``weights``: the distance-weighted matrix).
    ``mixture``: (model, share) pairs whose growth matrices are averaged with the shares
    (a duty cycle's modes; ``model`` is then ignored)."""
    if direction not in DIRECTIONS:
        raise InvalidParameter(f"must be one of {', '.join(DIRECTIONS)}", field="direction")
    _pattern(pattern, wheel)  # validates both
    parts = [(model, 1.0)] if mixture is None else list(mixture)
    total = sum(float(w) for _, w in parts)
    if not total > 0:
        raise InvalidParameter("the shares must sum to > 0", field="shares")
    gm = None
    for m, w in parts:
        one = growth_matrix(
            m, orders, speeds_kmh, radius_m=radius_m, patch_filter=patch, moving_contacts=moving
        )
        scale = float(w) / total
        gm = (
            dataclasses.replace(one, load=scale * one.load, creepage=scale * one.creepage)
            if gm is None
            else dataclasses.replace(
                gm, load=gm.load + scale * one.load, creepage=gm.creepage + scale * one.creepage
            )
        )
    f = gm.frequencies_hz
    h_fwd = None
    if pattern in FIXED_PATTERNS:
        h_fwd = gm.transfer[..., wheel, :] @ _pattern(pattern, wheel)
    if direction == "alternating":
        gm = gm.alternating()
    if weights is not None:
        gm = gm.weighted(weights)
    g, load, creep, h, vec, grp = _pattern_rates(gm, wheel, pattern)
    if h_fwd is not None and weights is None:
        h = h_fwd
    return f, h, g, load, creep, vec, grp


def _model_for(model, scenario, condition, wheel, wear, speed_kmh, f_needed):
    if model is not None:
        return model
    return screening_model(
        scenario,
        condition,
        frequencies_hz=np.unique(np.concatenate([[1.0], np.asarray(f_needed).ravel()])),
        wheel=wheel,
        wear=wear,
        speed_kmh=speed_kmh,
    )


def growth_rates(
    orders: Sequence[int] | np.ndarray,
    speed_kmh: float,
    *,
    radius_m: float | None = None,
    scenario: Scenario | None = None,
    condition=None,
    wheel: int = 0,
    band: tuple[int, int] = (10, 30),
    pattern: str = DEFAULT_PATTERN,
    patch_filter: str = DEFAULT_PATCH_FILTER,
    direction: str = "alternating",
    moving_contacts: bool = True,
    model: ScreeningModel | None = None,
    wear: WearLinearisation | None = None,
) -> GrowthSpectrum:
    """Growth rate of each polygon order of one wheel at one speed [dB per 1000 km].

    Parameters
    ----------
    orders : sequence of int
        Polygon orders N ≥ 1.
    speed_kmh : float
        Running speed [km/h], 1-500.
    radius_m : float, optional
        Wheel radius R [m] (default: the scenario's / the model's nominal radius).  Only the
        mapping f = N v/(2πR), the wavenumber and the distance per revolution use it; H and
        the wear law stay those of the model's configuration.
    scenario, condition :
        Configuration and operating condition (ignored when ``model`` is given).
    wheel : int
        0-7, j = 2·(wheelset − 1) + side (0 = wheelset 1, left).
    band : (low, high)
        Orders searched for ``most_unstable_order`` (default 10-30).
    pattern : {"coupled", "bogie-coupled", "wheelset", "wheel", "bogie"}
        ``"coupled"`` (default): the most unstable eigenvector of the growth-rate matrix of
        the two wheels of this wheelset (their phases are locked by the axle; those of
        different wheelsets drift apart, docs/decisions/growth.md), averaged over the
        directions as the matrix; ``"bogie-coupled"``: the same over the four wheels of
        the bogie as if their phases were locked.  Fixed patterns, in phase: ``"wheelset"``
        (both wheels of this wheelset), ``"wheel"`` (this wheel alone), ``"bogie"`` (its
        four wheels).
    patch_filter : {"none", "input", "both"}
        See :func:`patch_filter`.
    direction : {"alternating", "forward"}
        ``"alternating"`` (default) averages the growth over both running directions, as the
        wear loop (which reverses every iteration) and a train in service do: reversed,
        the wheel runs where the mirrored wheel (wheelset 5 − w, same side) ran, and the
        reversal conjugates H, which leaves Re(c_N) unchanged.  ``"forward"``: wheelset 1
        leads.
    moving_contacts : bool
        Correct the rail receptances (deflection and rotation rate) for the motion of the
        contacts at this speed (default True; cheap: the smeared-track change per speed on
        the model's table at rest).  False: contacts at rest (the rail's rotation rate is
        then iωψ − v∂ψ/∂x).
    model : ScreeningModel, optional
        A prebuilt configuration (H table + wear law): reused across wheels, radii, speeds.
    wear : WearLinearisation, optional
        Override the FASTSIM linearisation.

    Returns
    -------
    GrowthSpectrum
    """
    n = _orders(orders)
    v = _speed(speed_kmh)
    sc, r, lo_hi = _setup(scenario, radius_m, model, band, n)
    f_needed = _frequencies_hz(n, v, r)[0]
    if model is None or (moving_contacts and model.compliance is None and model.speed_kmh != v
                         and model.track is not None):  # fmt: skip
        model = screening_model(
            sc,
            condition,
            frequencies_hz=np.unique(np.concatenate([[1.0], f_needed])),
            wheel=wheel,
            wear=wear if model is None else model.wear,
        )
    f, h, g, load, creep, vec, grp = _rates(
        model, n, np.array([v]), r, wheel, pattern, patch_filter, direction, moving_contacts
    )
    return _spectrum(
        n,
        f[0],
        h[0],
        g[0],
        load[0],
        creep[0],
        v,
        r,
        lo_hi,
        wheel,
        pattern,
        patch_filter,
        direction,
        (),
        None if vec is None else vec[0],
        grp,
    )


def _radius(radius_m, model, sc) -> float:
    r = (
        (model.nominal_radius_m if model is not None else sc.wheelset.wheel_radius)
        if (radius_m is None)
        else float(radius_m)
    )
    if not (math.isfinite(r) and 0.2 <= r <= 0.7):
        raise InvalidParameter(f"must be within 0.2-0.7 m, got {r:g}", field="radius_m")
    return r


def _spectrum(n, f, h, g, load, creep, v, r, band, wheel, pattern, patch, direction, bands,
              vectors=None, group=None):  # fmt: skip
    inside = (n >= band[0]) & (n <= band[1])
    gi = np.where(inside, g, -np.inf)
    return GrowthSpectrum(
        orders=n,
        frequencies_hz=f,
        growth_db_per_1000km=g * DB_PER_NEPER * 1e6,
        growth_per_m=g,
        h=h,
        load_term=load,
        creepage_term=creep,
        speed_kmh=v,
        radius_m=r,
        band=band,
        most_unstable_order=int(n[int(np.argmax(gi))]),
        wheel=wheel,
        pattern=pattern,
        patch_filter=patch,
        direction=direction,
        speed_bands=bands,
        pattern_vectors=vectors,
        pattern_wheels=() if group is None else tuple(group),
    )


def _bands(speed_distribution) -> tuple[SpeedBand, ...]:
    out = []
    for i, item in enumerate(speed_distribution):
        if isinstance(item, SpeedBand):
            b = item
        elif len(item) == 2:
            b = SpeedBand(float(item[0]), float(item[0]), float(item[1]))
        elif len(item) == 3:
            b = SpeedBand(float(item[0]), float(item[1]), float(item[2]))
        else:
            raise InvalidParameter(
                f"entry {i + 1}: expected (speed, weight) or (low, high, weight)",
                field="speed_distribution",
            )
        if not (math.isfinite(b.weight) and b.weight >= 0):
            raise InvalidParameter(f"entry {i + 1}: weight must be >= 0", field="weight")
        if b.high_kmh < b.low_kmh:
            raise InvalidParameter(f"entry {i + 1}: high speed below low", field="speed_kmh")
        _speed(b.low_kmh)
        _speed(b.high_kmh)
        out.append(b)
    if not out or sum(b.weight for b in out) <= 0:
        raise InvalidParameter("needs at least one band with weight > 0", field="weight")
    return tuple(out)


def growth_rates_distribution(
    orders: Sequence[int] | np.ndarray,
    speed_distribution,
    *,
    radius_m: float | None = None,
    scenario: Scenario | None = None,
    condition=None,
    wheel: int = 0,
    band: tuple[int, int] = (10, 30),
    pattern: str = DEFAULT_PATTERN,
    patch_filter: str = DEFAULT_PATCH_FILTER,
    direction: str = "alternating",
    model: ScreeningModel | None = None,
    wear: WearLinearisation | None = None,
    points_per_band: int = 5,
    moving_contacts: bool = True,
) -> GrowthSpectrum:
    """Distance-weighted growth over a speed distribution [dB per 1000 km].

    ``speed_distribution``: (speed_kmh, weight) pairs, (low_kmh, high_kmh, weight) bands or
    :class:`SpeedBand` s; weights are shares of the distance run (normalised here).  A band
    is evaluated at ``points_per_band`` evenly spread speeds.  The growth per distance is
    linear in the share of distance at each speed: the growth-rate matrix is averaged,
    C = Σ_i w_i C(v_i) / Σ_i w_i, and a coupled pattern is its eigenvector (for a fixed
    pattern that is g = Σ_i w_i g(v_i) / Σ_i w_i).  Other parameters as :func:`growth_rates`;
    ``frequencies_hz`` are those at the distance-weighted mean speed, ``h`` is NaN.
    """
    n = _orders(orders)
    bands = _bands(speed_distribution)
    sc, r, lo_hi = _setup(scenario, radius_m, model, band, n)
    speeds, weights = [], []
    for b in bands:
        s = b.speeds(points_per_band)
        speeds.extend(s)
        weights.extend([b.weight / s.size] * s.size)
    speeds = np.asarray(speeds)
    weights = np.asarray(weights) / np.sum(weights)
    model = _model_for(
        model,
        sc,
        condition,
        wheel,
        wear,
        None,
        _frequencies_hz(n, speeds, r),
    )
    _, _, g, load, creep, vec, grp = _rates(
        model, n, speeds, r, wheel, pattern, patch_filter, direction, moving_contacts, weights
    )
    v_mean = float(np.sum(weights * speeds))
    f_mean = _frequencies_hz(n, v_mean, r)[0]
    nan = np.full(n.size, np.nan + 0j)
    return _spectrum(
        n,
        f_mean,
        nan,
        g[0],
        load[0],
        creep[0],
        None,
        r,
        lo_hi,
        wheel,
        pattern,
        patch_filter,
        direction,
        bands,
        None if vec is None else vec[0],
        grp,
    )


def growth_rates_mixture(
    orders: Sequence[int] | np.ndarray,
    models: Sequence[ScreeningModel],
    shares,
    *,
    speed_kmh: float | None = None,
    speed_distribution=None,
    radius_m: float | None = None,
    wheel: int = 0,
    band: tuple[int, int] = (10, 30),
    pattern: str = DEFAULT_PATTERN,
    patch_filter: str = DEFAULT_PATCH_FILTER,
    direction: str = "alternating",
    moving_contacts: bool = True,
    points_per_band: int = 5,
    scenario: Scenario | None = None,
) -> GrowthSpectrum:
    """Growth over a mixture of operating conditions (a duty cycle's modes): the wheels'
    growth-rate matrices of the ``models`` (one per mode, their own wear linearisations)
    averaged with the distance ``shares``, then the pattern — for a coupled one the
    eigenvector of the mean matrix, since what wears per distance adds up and the
    eigenvalues of a mean are not the mean of the eigenvalues (for a fixed pattern the same
    as the weighted mean of each model's rates).  One speed or a speed distribution (as
    :func:`growth_rates` / :func:`growth_rates_distribution`; ``h`` is NaN)."""
    n = _orders(orders)
    if not models or len(models) != len(shares):
        raise InvalidParameter("one share per model", field="shares")
    _, r, lo_hi = _setup(scenario, radius_m, models[0], band, n)
    if (speed_kmh is None) == (speed_distribution is None):
        raise InvalidParameter("give either speed_kmh or speed_distribution", field="speed_kmh")
    if speed_kmh is not None:
        speeds, weights, bands = np.array([_speed(speed_kmh)]), np.ones(1), ()
    else:
        bands = _bands(speed_distribution)
        sp, wt = [], []
        for b in bands:
            s_b = b.speeds(points_per_band)
            sp.extend(s_b)
            wt.extend([b.weight / s_b.size] * s_b.size)
        speeds, weights = np.asarray(sp), np.asarray(wt) / np.sum(wt)
    _, _, g, load, creep, vec, grp = _rates(
        models[0], n, speeds, r, wheel, pattern, patch_filter, direction, moving_contacts,
        weights, mixture=list(zip(models, shares, strict=True)),
    )  # fmt: skip
    v_mean = float(np.sum(weights * speeds))
    return _spectrum(
        n, _frequencies_hz(n, v_mean, r)[0], np.full(n.size, np.nan + 0j), g[0], load[0],
        creep[0], speed_kmh, r, lo_hi, wheel, pattern, patch_filter, direction, bands,
        None if vec is None else vec[0], grp,
    )  # fmt: skip


@dataclass(frozen=True)
class GrowthMap:
    """Growth over speed × order of one wheel.

    Attributes
    ----------
    speeds_kmh : ndarray (n_v,)
    orders : ndarray (n_o,)
    growth_db_per_1000km : ndarray (n_v, n_o)
    frequencies_hz : ndarray (n_v, n_o)
    most_unstable_order : ndarray (n_v,) int
        Per speed, within ``band``.
    radius_m : float
    band : (low, high)
    wheel : int
    pattern, patch_filter : str
    """

    speeds_kmh: np.ndarray
    orders: np.ndarray
    growth_db_per_1000km: np.ndarray
    frequencies_hz: np.ndarray
    most_unstable_order: np.ndarray
    radius_m: float
    band: tuple[int, int]
    wheel: int
    pattern: str
    patch_filter: str

    def to_dict(self) -> dict:
        return {
            "speeds_kmh": self.speeds_kmh.tolist(),
            "orders": self.orders.tolist(),
            "growth_db_per_1000km": self.growth_db_per_1000km.tolist(),
            "most_unstable_order": self.most_unstable_order.tolist(),
            "radius_m": self.radius_m,
            "band": list(self.band),
            "wheel": self.wheel,
            "wheel_label": f"{self.wheel // 2 + 1}{'LR'[self.wheel % 2]}",
            "pattern": self.pattern,
            "patch_filter": self.patch_filter,
        }

    def to_pandas(self):
        """Long table: one row per (speed, order)."""
        import pandas as pd

        v, n = np.meshgrid(self.speeds_kmh, self.orders, indexing="ij")
        return pd.DataFrame(
            {
                "speed_kmh": v.ravel(),
                "order": n.ravel(),
                "frequency_hz": self.frequencies_hz.ravel(),
                "growth_db_per_1000km": self.growth_db_per_1000km.ravel(),
            }
        )


def growth_map(
    orders: Sequence[int] | np.ndarray,
    speeds_kmh: Sequence[float] | np.ndarray,
    *,
    radius_m: float | None = None,
    scenario: Scenario | None = None,
    condition=None,
    wheel: int = 0,
    band: tuple[int, int] = (10, 30),
    pattern: str = DEFAULT_PATTERN,
    patch_filter: str = DEFAULT_PATCH_FILTER,
    direction: str = "alternating",
    model: ScreeningModel | None = None,
    wear: WearLinearisation | None = None,
    moving_contacts: bool = True,
) -> GrowthMap:
    """Growth [dB per 1000 km] over speed × order (one H table at rest, the moving-load
    correction per speed). Parameters as :func:`growth_rates`."""
    n = _orders(orders)
    v = np.atleast_1d(np.asarray(speeds_kmh, dtype=float))
    if v.ndim != 1 or v.size == 0:
        raise InvalidParameter("must be a non-empty list of speeds", field="speeds_kmh")
    for s in v:
        _speed(s)
    sc, r, lo_hi = _setup(scenario, radius_m, model, band, n)
    model = _model_for(model, sc, condition, wheel, wear, None, _frequencies_hz(n, v, r))
    f, _, g, _, _, _, _ = _rates(
        model, n, v, r, wheel, pattern, patch_filter, direction, moving_contacts
    )
    inside = (n >= lo_hi[0]) & (n <= lo_hi[1])
    best = n[np.argmax(np.where(inside[None, :], g, -np.inf), axis=1)]
    return GrowthMap(
        speeds_kmh=v,
        orders=n,
        growth_db_per_1000km=g * DB_PER_NEPER * 1e6,
        frequencies_hz=f,
        most_unstable_order=best.astype(int),
        radius_m=r,
        band=lo_hi,
        wheel=wheel,
        pattern=pattern,
        patch_filter=patch_filter,
    )

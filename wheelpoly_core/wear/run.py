"""Wear of one simulation run on all eight wheels (the unit step of the wear loop).

:func:`simulate_run` runs the engine for one iteration of the loop (direction, start offset
relative to the sleepers, wheel angles); :func:`run_wear` turns its output histories into
wear on each wheel's 3600-point circumferential grid:

    creepages per output sample (steady operating condition + dynamic parts,
    :mod:`wheelpoly_core.wear.creepage`) → FASTSIM + Archard per sample, wear distributed
    conservatively onto the grid (:func:`wheelpoly_core.wear.archard.wear_from_history`).

**Sub-rate**: the wear is evaluated at the simulation's output rate
(``numerics.output_rate_hz``, default 10 kHz = every 5th time step; one sample rolls
8.3 mm at 300 km/h, ≈ 1.4 contact lengths 2a, so no part of the tread is skipped, and the
distribution onto the grid spreads each sample's wear over the arc it rolled).
``tests/core/wear/test_run.py`` shows that raising the rate to 25 and 50 kHz changes the
wear pattern (minimum removed) by less than the stated tolerance.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from wheelpoly_core.sim.roughness import RailIrregularity, WheelRoughness
from wheelpoly_core.sim.scenario import Scenario

__all__ = [
    "EXTRA_REVOLUTIONS",
    "RunWear",
    "contact_ellipse",
    "operating_condition",
    "run_creepages",
    "run_wear",
    "simulate_run",
    "start_position",
    "steady_load",
]

#: Revolutions simulated beyond those worn (the cut at whole revolutions needs a sample after
#: it: 1 % of a revolution is 27 mm, > 3 output intervals at 300 km/h and 10 kHz).
EXTRA_REVOLUTIONS = 0.01


def start_position(
    scenario: Scenario,
    *,
    speed_kmh: float,
    revolutions: float,
    direction: int,
    offset_m: float,
) -> float:
    """x of the leading wheelset at t = 0 [m]: the default start of the engine
    (rear wheelset at the end margin from the rail end the car starts next to), moved
    ``offset_m`` in the running direction.  Raises ``InvalidParameter(field=
    "track.rail_length")`` when the rail has no room for the offset."""
    from wheelpoly_core.errors import InvalidParameter
    from wheelpoly_core.sim.integrate import start_position_bounds

    lo, hi = start_position_bounds(
        scenario, speed_kmh=speed_kmh, revolutions=revolutions, direction=direction
    )
    x = lo + offset_m if direction == 1 else hi - offset_m
    if not lo - 1e-9 <= x <= hi + 1e-9:
        raise InvalidParameter(
            f"the rail leaves {max(hi - lo, 0.0):.2f} m for the start position of the car "
            f"but the start offset is {offset_m:.2f} m: lengthen the rail by at least "
            f"{offset_m - (hi - lo):.2f} m",
            field="track.rail_length",
        )
    return float(x)


def simulate_run(
    scenario: Scenario,
    roughness: WheelRoughness,
    *,
    speed_kmh: float,
    revolutions: float,
    direction: int = 1,
    start_offset_m: float = 0.0,
    rail_irregularity: RailIrregularity | None = None,
):
    """One engine run of the loop: :func:`wheelpoly_core.sim.simulate` with the running
    ``direction`` (±1), the car's start moved ``start_offset_m`` from its default (see
    :func:`start_position`) and the wheel angles of ``roughness.initial_angle``.  It runs
    ``revolutions`` + :data:`EXTRA_REVOLUTIONS` so that :func:`run_wear` can cut the
    histories at exactly the whole revolutions.

    The assembled system (track and vehicle matrices, Hertz constant, the explicit-stability
    check) depends on neither the wheel profiles nor the start position, so it is built
    once per scenario, speed, length, direction and rail irregularity and reused with the
    new wheels, angles and positions (the statics and the run are redone): the same result
    as :func:`~wheelpoly_core.sim.simulate`, bitwise (tested), 0.07 s less per run."""
    from wheelpoly_core.sim.integrate import initial_state, run_compiled
    from wheelpoly_core.sim.results import SimulationResult

    revolutions = float(revolutions) + EXTRA_REVOLUTIONS
    x0 = start_position(
        scenario,
        speed_kmh=speed_kmh,
        revolutions=revolutions,
        direction=direction,
        offset_m=start_offset_m,
    )
    sc = scenario.with_overrides({"numerics.start_position": x0})
    irr = RailIrregularity.none() if rail_irregularity is None else rail_irregularity
    system = _system(sc, roughness, speed_kmh, revolutions, direction, irr)
    X, V, p_static = initial_state(system)
    outs, wall = run_compiled(system, X, V)
    return SimulationResult.from_run(system, outs, wall, p_static, "numba", speed_kmh, revolutions)


_SYSTEMS: dict = {}  # (scenario without start, speed, revolutions, direction, rail) -> system
_MAX_SYSTEMS = 4


def _system(sc: Scenario, roughness: WheelRoughness, speed_kmh, revolutions, direction, irr):
    """The coupled system of one run, from the cache when only the wheels, their angles, the
    rail irregularity and the start position differ (:func:`wheelpoly_core.sim.integrate.
    build_system` else; none of them enters the matrices or the stability check)."""
    import dataclasses

    from wheelpoly_core.sim.integrate import build_system

    base_sc = dataclasses.replace(
        sc, numerics=dataclasses.replace(sc.numerics, start_position=None)
    )
    key = (base_sc.to_json(None), float(speed_kmh), float(revolutions), int(direction))
    base = _SYSTEMS.get(key)
    if base is None:
        system = build_system(
            sc,
            speed_kmh=speed_kmh,
            revolutions=revolutions,
            roughness=roughness,
            rail_irregularity=irr,
            direction=direction,
        )
        if len(_SYSTEMS) >= _MAX_SYSTEMS:
            _SYSTEMS.clear()
        _SYSTEMS[key] = system
        return system
    # the wheel positions as build_system places them: the leading wheelset at the start
    # position (wheelset 1 forwards, wheelset 4 backwards), the others behind it
    lead0 = float(sc.numerics.start_position)
    offsets = base.vehicle.wheel_x_offsets
    x_ws1 = lead0 if direction == 1 else lead0 + float(offsets[-1])
    return dataclasses.replace(
        base,
        scenario=sc,
        wheel_x0=np.repeat(x_ws1 - offsets, 2),
        roughness=roughness,
        irregularity=irr,
        start_position=lead0,
    )


@dataclass(frozen=True)
class RunWear:
    """Wear of one run.

    Attributes
    ----------
    depth : ndarray (8, 3600)
        Wear depth of each wheel over the run [m] on its circumferential grid.
    distance_m : float
        Distance rolled in the run, revolutions·2πR [m].
    creepage_rms, creepage_peak : ndarray (8, 3)
        RMS and peak |value| over the run of the longitudinal and lateral creepage [–] and
        the spin [1/m].
    slip_area_fraction : ndarray (8,)
        Mean over the samples of the slip-area fraction of the contact patch.
    term_shares : dict
        Share of each creepage term (from :mod:`wheelpoly_core.wear.creepage`).
    max_contact_force, min_contact_force : ndarray (8,)
        Extremes of the sampled contact force over the worn window (after the run-in) [N].
    """

    depth: np.ndarray
    distance_m: float
    creepage_rms: np.ndarray
    creepage_peak: np.ndarray
    slip_area_fraction: np.ndarray
    term_shares: dict
    max_contact_force: np.ndarray
    min_contact_force: np.ndarray

    def to_dict(self) -> dict:
        return {
            "distance_m": self.distance_m,
            "wear_depth_mean_um": (self.depth.mean(axis=1) * 1e6).tolist(),
            "wear_depth_ptp_um": (np.ptp(self.depth, axis=1) * 1e6).tolist(),
            "creepage_rms": self.creepage_rms.tolist(),
            "creepage_peak": self.creepage_peak.tolist(),
            "slip_area_fraction": self.slip_area_fraction.tolist(),
            "term_shares": self.term_shares,
            "max_contact_force_kn": (self.max_contact_force / 1e3).tolist(),
            "min_contact_force_kn": (self.min_contact_force / 1e3).tolist(),
        }


def _window(time_s, t0: float, t1: float, *series):
    """The (n, 8) ``series`` between the times ``t0`` and ``t1`` [s], the first and last
    rows interpolated linearly at ``t0`` and ``t1`` (which must lie within the record)."""
    from wheelpoly_core.errors import InvalidParameter

    t = np.asarray(time_s, dtype=float)
    if not (t[0] - 1e-12 <= t0 < t1 <= t[-1] * (1 + 1e-12)):
        raise InvalidParameter(
            f"the wear window {t0:.6f}-{t1:.6f} s is not inside the run (0-{t[-1]:.6f} s)",
            field="revolutions",
        )
    k0 = min(int(np.searchsorted(t, t0, side="right")) - 1, t.size - 2)  # t[k0] <= t0
    k1 = min(int(np.searchsorted(t, t1, side="right")) - 1, t.size - 2)  # t[k1] <= t1
    w0 = (t0 - t[k0]) / (t[k0 + 1] - t[k0])
    w1 = (t1 - t[k1]) / (t[k1 + 1] - t[k1])
    out = []
    for arr in series:
        a = np.asarray(arr, dtype=float)
        first = a[k0] + w0 * (a[k0 + 1] - a[k0])
        last = a[k1] + w1 * (a[k1 + 1] - a[k1])
        out.append(np.ascontiguousarray(np.vstack([first[None], a[k0 + 1 : k1 + 1], last[None]])))
    return out


def operating_condition(operating=None):
    """An :class:`~wheelpoly_core.wear.creepage.OperatingCondition` from None (defaults),
    itself, or a dict of its fields (lists become tuples)."""
    from wheelpoly_core.wear.creepage import OperatingCondition

    if operating is None:
        return OperatingCondition()
    if isinstance(operating, OperatingCondition):
        return operating
    if not isinstance(operating, dict):
        from wheelpoly_core.errors import InvalidParameter

        raise InvalidParameter("expected a dict of OperatingCondition fields", field="operating")
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in operating.items()}
    return OperatingCondition(**kw)


def steady_load(static_contact_force) -> float:
    """The wheel load [N] of the steady creepages: the mean static contact force of a run,
    to 12 significant digits.  The eight static forces sum to the car's weight, so their mean
    is the same in every run to round-off (it varies in the 15th digit with the wheels'
    profiles and start); rounded, it is the same number in every run of a loop and the
    traction inversion (a brentq on FASTSIM per axle, its own tolerance 1e-12 relative) is
    computed once per condition and direction instead of once per run (half the CPU of a
    motor car's duty-cycle loop); the creepages change by < 1e-12 relative."""
    return float(f"{float(np.mean(static_contact_force)):.12g}")


@lru_cache(maxsize=32)
def _steady(cond_json: str, direction: int, radius: float, p0: float, a: float, b: float):
    from wheelpoly_core.wear.creepage import steady_creepages

    cond = operating_condition(json.loads(cond_json))
    return steady_creepages(
        cond, wheel_radius=radius, normal_force=p0, a=a, b=b, direction=direction
    )


def run_creepages(result, scenario: Scenario, operating=None):
    """Creepage histories (n_out, 8) ξx, ξy, φ of a run and the term shares.

    Steady part: :func:`wheelpoly_core.wear.creepage.steady_creepages` of the operating
    condition for the run's direction (traction inverted by FASTSIM at the mean static wheel
    load (:func:`steady_load`) and its Hertz semi-axes; cached, it is the same in every
    iteration of a loop).
    Dynamic parts: :func:`~wheelpoly_core.wear.creepage.dynamic_creepages` from the run's
    ``roughness_at_contact`` (rolling radius), the Hertz approach rate dδ/dt of its contact
    force (:func:`~wheelpoly_core.wear.creepage.approach_rate`: vertical velocity through the
    contact angle) and ``direction × wheel_seat_rotation_rate`` (flexible modes, turned into
    the travel frame) and ``direction × rail_rotation_rate`` with the scenario's
    ``track.rail_head_height`` (longitudinal creepage of the rail head's fore-aft motion).
    """
    from wheelpoly_core.sim.contact import hertz_contact
    from wheelpoly_core.wear.creepage import approach_rate, dynamic_creepages

    cond = operating_condition(operating)
    radius = float(scenario.wheelset.wheel_radius)
    speed = float(result.metadata["speed_kmh"]) / 3.6
    p0 = steady_load(result.static_contact_force)
    direction = int(result.metadata.get("direction", 1))
    if getattr(result, "lateral", None) is not None:
        return _lateral_run_creepages(result, scenario, cond, radius, speed, p0, direction)
    hz = hertz_contact(p0, radius, scenario.contact)
    steady = _steady(json.dumps(cond.to_dict(), sort_keys=True), direction, radius, p0, hz.a, hz.b)
    dyn = dynamic_creepages(
        steady,
        speed=speed,
        wheel_radius=radius,
        contact_angle=cond.contact_angle,
        roughness_at_contact=result.roughness_at_contact,
        approach_rate=approach_rate(
            result.contact_force,
            c_h=float(result.metadata["hertz_constant"]),
            sample_rate=result.sample_rate_hz,
        ),
        # the engine's seat-rotation rate is in the car's frame; the creepage wants it about
        # the travel direction (the car's −x when reversed)
        wheel_seat_rotation_rate=direction * result.wheel_seat_rotation_rate,
        # the rail's rotation rate is in the track's x; the creepage wants it along travel
        rail_rotation_rate=direction * result.rail_rotation_rate,
        rail_head_height=float(scenario.track.rail_head_height),
    )
    return dyn.creepage_x, dyn.creepage_y, dyn.spin, dyn.shares()


def contact_ellipse(scenario: Scenario, load: float) -> tuple[float, float]:
    """Hertz semi-axes (a, b) [m] of the run's contact at ``load`` [N]: the profiles' at the
    centred position with the lateral model, else the vertical model's (R300 crown, straight
    tread)."""
    if scenario.model.lateral:
        from wheelpoly_core.sim.lateral import lateral_tables

        tab, _, _ = lateral_tables(scenario, float(load))
        mid = tab.shape[1] // 2
        return float(tab[6, mid, 0]), float(tab[7, mid, 0])
    from wheelpoly_core.sim.contact import hertz_contact

    hz = hertz_contact(float(load), float(scenario.wheelset.wheel_radius), scenario.contact)
    return hz.a, hz.b


def _lateral_run_creepages(result, scenario, cond, radius, speed, p0, direction):
    """The lateral model's creepages: the kernel's ξx, ξy, φ (coasting dynamics, travel
    frame: rolling radii and spin of the profiles, yaw, the wheelset's and the rails' lateral
    and torsional motion, the vertical motion in the tilted plane) plus the condition's
    traction creepage (the common δ of each axle, :func:`steady_creepages` at the centred,
    unyawed position with the profiles' contact ellipse: the traction's effect on the lateral
    dynamics is left out, second order at the running resistance) and the rail head's
    fore-aft motion −e(ψ̇ − ⟨ψ̇⟩)/v. The condition's yaw angle, lateral offset, conicity and
    contact angle are the dynamics' now and are not used."""
    import dataclasses

    from wheelpoly_core.wear.creepage import creepage_term_shares

    centred = dataclasses.replace(cond, yaw_angle=0.0, lateral_offset=0.0)
    a, b = contact_ellipse(scenario, p0)
    steady = _steady(json.dumps(centred.to_dict(), sort_keys=True), direction, radius, p0, a, b)
    lat = result.lateral
    psi_rate = direction * result.rail_rotation_rate
    e = float(scenario.track.rail_head_height)
    terms = {
        "dynamics_x": lat["creepage_x"],
        "traction_x": np.zeros_like(lat["creepage_x"]) + np.asarray(steady.traction_x),
        "rail_rotation_x": -e * (psi_rate - psi_rate.mean(axis=0)) / speed,
    }
    cx = terms["dynamics_x"] + terms["traction_x"] + terms["rail_rotation_x"]
    shares = {
        "x": creepage_term_shares(terms),
        "y": creepage_term_shares({"dynamics_y": lat["creepage_y"]}),
    }
    return cx, np.array(lat["creepage_y"], dtype=float), np.array(lat["spin"], dtype=float), shares


def _creepages(result, scenario: Scenario, operating):
    return run_creepages(result, scenario, operating)


def run_wear(
    result,
    scenario: Scenario,
    *,
    operating=None,
    mu: float | None = None,
    grid: int | None = None,
    wear_coefficient: float | None = None,
    hardness: float | None = None,
    revolutions: int | None = None,
    run_in_revolutions: float = 0.0,
) -> RunWear:
    """Wear of every wheel in one :class:`~wheelpoly_core.sim.SimulationResult`.

    Per wheel j: creepages ξx, ξy, φ at every output sample (steady operating condition +
    dynamic parts), then :func:`wheelpoly_core.wear.history.wear_from_history` (FASTSIM on the
    Hertz ellipse following the load, a, b ∝ P^{1/3} from the Hertz solution at the static
    load of that wheel; Archard; conservative distribution onto the 3600-point grid).

    Parameters
    ----------
    result : SimulationResult
    scenario : Scenario
        The scenario of the run (wheel radius, Hertz contact).
    operating : dict or OperatingCondition, optional
        Operating condition of :mod:`wheelpoly_core.wear.creepage` (default: its defaults);
        a dict of its fields keeps the loop's configuration JSON-serialisable.
    mu, grid, wear_coefficient, hardness : optional
        FASTSIM/Archard settings (defaults of :func:`wear_from_history`: 0.3, 30, 1e-4,
        3.2 GPa).
    revolutions : int, optional
        Whole revolutions n over which the wear is taken (default: the whole part of the
        run's ``revolutions`` minus the run-in). The histories are cut to the window
        t₀ = n_in·2πR/v … t₀ + n·2πR/v exactly, the end samples interpolated linearly, so
        that every point of the circumference passes through the contact exactly n times:
        a window short by one sample interval (8.3 mm at 300 km/h and 10 kHz) would give
        those 11 grid points one passage fewer, a false step of 1/n of the mean wear.
        :func:`simulate_run` runs 1 % of a revolution more than asked for this cut.
    run_in_revolutions : float
        Revolutions at the start of the run that are not worn (the start transient of the
        engine: the static state it starts from is not the moving steady state; ±500 N at
        300 km/h, decaying over ~1 revolution on the default track).
    """
    from wheelpoly_core.wear.history import wear_from_history

    radius = float(scenario.wheelset.wheel_radius)
    speed = float(result.metadata["speed_kmh"]) / 3.6
    cx, cy, spin, shares = _creepages(result, scenario, operating)
    run_in = float(run_in_revolutions)
    if revolutions is None:
        n_rev = int(np.floor(float(result.metadata["revolutions"]) - run_in + 1e-9))
    else:
        n_rev = int(revolutions)
    if n_rev < 1 or run_in < 0:
        from wheelpoly_core.errors import InvalidParameter

        raise InvalidParameter("need >= 1 whole revolution after the run-in", field="revolutions")
    rev_t = 2 * np.pi * radius / speed  # duration of one revolution [s]
    angle, force, cx, cy, spin = _window(
        result.time,
        run_in * rev_t,
        (run_in + n_rev) * rev_t,
        result.wheel_angle,
        result.contact_force,
        cx,
        cy,
        spin,
    )
    kw = {
        k: v
        for k, v in {
            "mu": mu,
            "grid": grid,
            "wear_coefficient": wear_coefficient,
            "hardness": hardness,
        }.items()
        if v is not None
    }
    n_wheels = result.contact_force.shape[1]
    depth = np.zeros((n_wheels, 3600))
    slip = np.zeros(n_wheels)
    for j in range(n_wheels):
        p0 = float(result.static_contact_force[j])
        a0, b0 = contact_ellipse(scenario, p0)
        wr = wear_from_history(
            angle[:, j],
            force[:, j],
            cx[:, j],
            cy[:, j],
            spin[:, j],
            speed=speed,
            radius=radius,
            a0=a0,
            b0=b0,
            p0_force=p0,
            out=depth[j],
            **kw,
        )
        slip[j] = float(np.mean(wr.slip_area_fraction))
    stack = np.stack([cx, cy, spin], axis=-1)  # (n, 8, 3)
    rms = np.sqrt(np.mean(stack**2, axis=0))
    peak = np.max(np.abs(stack), axis=0)
    return RunWear(
        depth,
        n_rev * 2 * np.pi * radius,
        rms,
        peak,
        slip,
        shares,
        force.max(axis=0),
        force.min(axis=0),
    )

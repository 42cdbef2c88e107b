"""Long-term wear iteration of the eight wheels of the car (docs/decisions/wear.md).

One **iteration** i = 1, 2, …:

1. simulate ``run_in_revolutions`` (default 1) + ``revolutions`` (default 10) wheel
   revolutions of the coupled vehicle/track model (:func:`wheelpoly_core.sim.simulate`) with
   the current wheel profiles r_j(θ), the running direction s_i, a start position of the car
   relative to the sleepers and wheel angles drawn for this iteration;
2. wear of the last ``revolutions`` whole revolutions on each wheel's 3600-point grid,
   w_j(θ) [m] (:func:`wheelpoly_core.wear.run.run_wear`: creepages → FASTSIM → Archard);
3. scale it to the iteration distance D_i (``rail_wear="incoherent"``, the default): the
   wheel-driven part (the run minus the same run with round wheels) and the mean wear
   coherently, W = (w − w₀ + ⟨w₀⟩)·D_i/L, the rail-driven part (the round-wheel run's
   pattern w₀ − ⟨w₀⟩) incoherently, × sqrt(D_i/L), L = revolutions·2πR (see **Rail
   wear** below); ``"coherent"`` (before issue 14): W_j = w_j · D_i / L;
4. subtract each wheel's minimum, W_j ← W_j − min W_j, and remove it from the profile,
   r_j ← r_j − W_j; the profile is then re-centred on its mean (the nominal rolling radius is
   the mean radius; the vertical model is insensitive to a common radius change of 10⁻⁵ R),
   and the mean radius loss is recorded (``wear_depth_mean_um``);
5. next iteration with the direction reversed (s_{i+1} = −s_i) and new random draws.

**Random draws** of iteration i come from ``numpy.random.default_rng([seed, i])`` (not from a
running generator), so any iteration can be re-run or resumed from a saved state exactly:

- start offset u_i ~ U[0, position_spread) [m] (default one sleeper bay d) added to the
  default start of the car (``Numerics.start_position``), i.e. a new position of every wheel
  relative to the sleepers;
- wheel angles (``redraw_angles``, default on): one angle per **wheelset** ~ U[0, 2π), shared
  by its two wheels (they sit on one rigid axle, so their relative phase never changes); the
  four wheelsets are independent (550 km is not a whole number of revolutions to within a
  fraction of one, and the wheelsets have slightly different radii in service).

**Rail wear** (``rail_wear="incoherent"``): the rail a wheel meets in 550 km is new on
every revolution, so the wear its irregularity (and the sleeper passing) imprints on a
wheel adds up with random phases, ∝ sqrt(distance), while the wear fed back by the wheel's
own polygon adds up coherently, ∝ distance.  Per running direction the loop precomputes
``rail_library`` round-wheel runs (once per configuration; the wheels' angles do not
change a round wheel's dynamics, only where its wear lands), each on its own rail
realisation — a window of the given rail irregularity from a seeded position anywhere
along it — and its own start offset relative to the sleepers.  Each iteration draws one
of them; its run of the current wheels uses that rail and offset, and the library's
round-wheel wear, turned to the iteration's wheel angles (exact Fourier shift), is the
w₀ of the same draws.  The rail-driven pattern then has a uniformly random phase per order
(the angle draw), and its size the statistics of the library's realisations.  The
per-iteration records of forces, creepages and slip are those of the wheels' own run (smooth,
sleepered rail); ``rail_wear_ptp_um`` records the rail-driven pattern.  One engine
run per iteration, as before (a second, round-wheel run per iteration would double the
cost); docs/decisions/growth.md states the equivalence tolerance.

**Step control**: a wear step may not exceed ``max_step_fraction`` (default 0.2) of the
current polygon amplitude: with W_j the step of wheel j over the requested distance D,
the distance is shortened to

    D_i = min(D, min_j f · max(ptp(r_j), a_floor) · D / ptp(W_j)),   D_i ≥ D_min,

a_floor = ``amplitude_floor_um`` (default 2 µm, so a round wheel is not frozen), D_min =
``min_distance_km`` (1 km); every shortening is recorded (``adjustments``, and
``step_limited`` / ``requested_distance_km`` in the history). The number of iterations
stays ``n_iterations``; the total distance is the sum of the D_i.

**Record** (after each iteration, per wheel; :attr:`WearLoopState.history`): order spectrum of
the new profile (orders 1…40: amplitude [µm], phase [rad], level [dB re 1 µm], the definition
of :mod:`wheelpoly_core.spectra` used by the profile analytics), dominant order in 10–30,
peak-to-peak [µm], max/min sampled contact force over the worn revolutions [kN], RMS and
peak creepages (longitudinal, lateral [–], spin [1/m]), mean slip-area fraction, mean and
peak-to-peak wear depth of the iteration [µm]; per iteration: distance, cumulative
distance, direction, start offset, wheel angles, step limitation, wall time.

**Save/resume**: :func:`state_to_bytes` / :func:`state_from_bytes` (npz, pure functions); the
loop resumed from a saved state gives bitwise the same result as the uninterrupted loop.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from wheelpoly_core.errors import InvalidParameter
from wheelpoly_core.sim.roughness import N_POINTS, RailIrregularity, WheelRoughness
from wheelpoly_core.sim.scenario import Scenario
from wheelpoly_core.spectra import order_spectrum

__all__ = [
    "DOMINANT_BAND",
    "MAX_ORDER",
    "LoopProgress",
    "WearLoopConfig",
    "WearLoopState",
    "advance",
    "fit_exponential_growth",
    "fitted_rail",
    "iteration_draws",
    "profile_spectrum",
    "rail_library_entry",
    "rail_stock_length",
    "round_wheel_wear",
    "run_iteration",
    "start_wear_loop",
    "state_from_bytes",
    "state_to_bytes",
    "step_distance",
    "turned",
    "wear_iterate",
]

WEAR_OPTIONS = {"operating", "mu", "grid", "wear_coefficient", "hardness"}  # of run_wear
MAX_ORDER = 40  # orders recorded (the profile analytics' default max_order)
DOMINANT_BAND = (10, 30)  # dominant order searched in this band (issue 8 item 4)
FORMAT_VERSION = 2  # of the saved state (1: before issue 14, coherent rail wear)
RAIL_WEAR = ("incoherent", "coherent")

WHEEL_LABELS = tuple(f"{j // 2 + 1}{'LR'[j % 2]}" for j in range(8))

# per-iteration arrays of the history: name -> shape after the iteration axis
_PER_ITERATION = (
    "iteration",
    "distance_km",
    "requested_distance_km",
    "cumulative_distance_km",
    "direction",
    "start_offset_m",
    "step_limited",
    "wall_time_s",
)
_PER_WHEEL = (
    "dominant_order",
    "peak_to_peak_um",
    "max_contact_force_kn",
    "min_contact_force_kn",
    "creepage_x_rms",
    "creepage_x_peak",
    "creepage_y_rms",
    "creepage_y_peak",
    "spin_rms_per_m",
    "spin_peak_per_m",
    "slip_area_fraction",
    "wear_depth_mean_um",
    "wear_depth_ptp_um",
    "rail_wear_ptp_um",
)
_PER_ORDER = ("amplitude_um", "phase_rad", "level_db")


@dataclass(frozen=True)
class WearLoopConfig:
    """Settings of the wear loop (defaults: docs/decisions/wear.md).

    Attributes
    ----------
    speed_kmh : float
        Running speed [km/h] (300).
    n_iterations : int
        Iterations in total (50, i.e. 27 500 km at the default distance).
    distance_km : float
        Requested distance per iteration D [km] (550).
    revolutions : float
        Worn wheel revolutions per iteration (10; a whole number, so that every point
        of the circumference is rolled over equally often).  15 before 2026-12-21: the
        loop's outputs at 10 differ from those at 15 and 30 by less than the stated
        tolerances (docs/decisions/wear.md, "Revolutions per iteration"; tested), at ~0.6×
        the CPU; ``revolutions=15`` (CLI ``--revolutions 15``) gives the old loop.
    run_in_revolutions : float
        Revolutions simulated before the worn ones (1.0): the engine starts from the static
        state, not the moving steady state, and its start transient (±500 N at 300 km/h on
        the default track) has decayed after about one revolution.
    seed : int
        Seed of every random draw (start offset, wheel angles).
    reverse : bool
        Reverse the running direction every iteration (True; iteration 1 runs forward).
    redraw_angles : bool
        Draw new wheel(set) angles each iteration (True; False keeps angle 0).
    position_spread_m : float or None
        Start offsets are drawn from U[0, spread) [m]; None = one sleeper bay.
    fit_rail_length : bool
        Replace ``track.rail_length`` by the shortest whole number of sleeper bays that holds
        one run (:func:`fitted_rail`; default True: 71.19 m = 113 bays for 1 + 10
        revolutions, a one-bay start offset and 10 m end margins, the engine's fold path;
        85.05 m = 135 bays for 1 + 15).
        False keeps the scenario's rail.
    max_step_fraction : float
        Step control fraction f (0.2).
    amplitude_floor_um : float
        Smallest polygon amplitude (peak-to-peak) the step bound refers to [µm] (2.0, about
        the out-of-roundness of a freshly turned wheel).
    min_distance_km : float
        Shortest iteration distance the step control may choose [km] (1.0).
    wear : dict
        Keyword options of :func:`wheelpoly_core.wear.run.run_wear` (plain JSON values:
        wear coefficient, hardness, friction, grid, operating condition …); empty = defaults.
    duty_cycle : dict or None
        A duty cycle run over every iteration (:func:`wheelpoly_core.wear.duty_loop.
        loop_duty_cycle`): each iteration's distance is split over its modes, the wear the
        distance-weighted mean of the modes' wear of the same run
        (:func:`~wheelpoly_core.wear.duty_loop.duty_cycle_wear`).  None (default): one
        operating condition, ``wear["operating"]`` (not both).
    rail_wear : {"incoherent", "coherent"}
        How the rail-driven wear is scaled to the iteration distance (module docstring):
        ``"incoherent"`` (default) by sqrt(D/L) from a library of round-wheel runs on
        independent rail realisations, ``"coherent"`` the whole run's wear by D/L (before
        issue 14; ≈ 41 dB too strong for the rail-driven part at 550 km).
    rail_library : int
        Round-wheel runs (rail realisation + start offset) per running direction of the
        incoherent rail wear (3).
    """

    speed_kmh: float = 300.0
    n_iterations: int = 50
    distance_km: float = 550.0
    revolutions: float = 10.0
    run_in_revolutions: float = 1.0
    seed: int = 0
    reverse: bool = True
    redraw_angles: bool = True
    position_spread_m: float | None = None
    fit_rail_length: bool = True
    max_step_fraction: float = 0.2
    amplitude_floor_um: float = 2.0
    min_distance_km: float = 1.0
    wear: dict = field(default_factory=dict)
    duty_cycle: dict | None = None
    rail_wear: str = "incoherent"
    rail_library: int = 3

    def __post_init__(self) -> None:
        for name in ("speed_kmh", "distance_km", "revolutions", "max_step_fraction",
                     "amplitude_floor_um", "min_distance_km"):  # fmt: skip
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise InvalidParameter(f"must be a finite number, got {v!r}", field=name)
            if v <= 0:
                raise InvalidParameter(f"must be > 0, got {v!r}", field=name)
        if isinstance(self.n_iterations, bool) or int(self.n_iterations) != self.n_iterations:
            raise InvalidParameter("must be a whole number", field="n_iterations")
        if self.n_iterations < 0:
            raise InvalidParameter("must be >= 0", field="n_iterations")
        if not (math.isfinite(self.run_in_revolutions) and self.run_in_revolutions >= 0):
            raise InvalidParameter("must be a finite number >= 0", field="run_in_revolutions")
        if self.revolutions != round(self.revolutions):
            # wear of a partial revolution covers part of the grid once more than the rest
            raise InvalidParameter("must be a whole number of revolutions", field="revolutions")
        if int(self.seed) != self.seed or self.seed < 0:
            raise InvalidParameter("must be a whole number >= 0", field="seed")
        if self.position_spread_m is not None and not (
            math.isfinite(self.position_spread_m) and self.position_spread_m >= 0
        ):
            raise InvalidParameter("must be a finite number >= 0", field="position_spread_m")
        if self.rail_wear not in RAIL_WEAR:
            raise InvalidParameter(f"must be one of {', '.join(RAIL_WEAR)}", field="rail_wear")
        if isinstance(self.rail_library, bool) or int(self.rail_library) != self.rail_library:
            raise InvalidParameter("must be a whole number", field="rail_library")
        if not 1 <= self.rail_library <= 64:
            raise InvalidParameter("must be 1-64", field="rail_library")
        object.__setattr__(self, "rail_library", int(self.rail_library))
        if self.min_distance_km > self.distance_km:
            raise InvalidParameter("must not exceed distance_km", field="min_distance_km")
        object.__setattr__(self, "n_iterations", int(self.n_iterations))
        object.__setattr__(self, "seed", int(self.seed))
        if not isinstance(self.wear, dict):
            raise InvalidParameter("expected a dict of run_wear options", field="wear")
        unknown = set(self.wear) - WEAR_OPTIONS
        if unknown:
            raise InvalidParameter(
                f"unknown option(s) {sorted(unknown)} (known: {', '.join(sorted(WEAR_OPTIONS))})",
                field="wear",
            )
        if "operating" in self.wear:
            from wheelpoly_core.wear.run import operating_condition

            operating_condition(self.wear["operating"])  # validates, naming the field
        object.__setattr__(self, "wear", json.loads(json.dumps(dict(self.wear))))
        if self.duty_cycle is not None:
            from wheelpoly_core.wear.duty_loop import validate_loop_duty_cycle

            if "operating" in self.wear:
                raise InvalidParameter(
                    "give one operating condition (wear['operating']) or a duty cycle, not both",
                    field="duty_cycle",
                )
            object.__setattr__(self, "duty_cycle", validate_loop_duty_cycle(self.duty_cycle))

    def to_dict(self) -> dict:
        return json.loads(json.dumps(dataclasses.asdict(self)))


@dataclass(frozen=True)
class LoopProgress:
    """What the progress callback receives after each iteration."""

    iteration: int
    n_iterations: int
    distance_km: float  # cumulative
    elapsed_s: float  # since this call of advance()
    eta_s: float  # remaining, at the mean rate of this call


@dataclass(frozen=True)
class WearLoopState:
    """State of the wear loop after ``iteration`` iterations (0 = the initial profiles).

    Attributes
    ----------
    scenario : Scenario
    config : WearLoopConfig
    rail_irregularity : RailIrregularity
    initial_profile, profile : ndarray (8, 3600)
        Initial and current radius deviation of each wheel [m] (row j = 2·(wheelset−1)+side).
    iteration : int
    cumulative_distance_m : float
    history : dict of ndarray
        One row per iteration 1…iteration: per iteration (n,) ``iteration``, ``distance_km``,
        ``requested_distance_km``, ``cumulative_distance_km``, ``direction`` (+1/−1),
        ``start_offset_m``, ``step_limited`` (0/1), ``wall_time_s``; ``wheel_angle_rad``
        (n, 8); per wheel (n, 8) ``dominant_order`` (0 = none), ``peak_to_peak_um``,
        ``max_contact_force_kn``, ``min_contact_force_kn``, ``creepage_x_rms``,
        ``creepage_x_peak``, ``creepage_y_rms``, ``creepage_y_peak``, ``spin_rms_per_m``,
        ``spin_peak_per_m``, ``slip_area_fraction``, ``wear_depth_mean_um``,
        ``wear_depth_ptp_um``; per order (n, 8, 40) ``amplitude_um``, ``phase_rad``,
        ``level_db``; ``last_wear_um`` (8, 3600): the wear removed in the last iteration.
    adjustments : tuple of dict
        Every step-control shortening: ``{iteration, requested_km, distance_km, wheel,
        step_um, amplitude_um}``.
    """

    scenario: Scenario
    config: WearLoopConfig
    rail_irregularity: RailIrregularity
    initial_profile: np.ndarray
    profile: np.ndarray
    iteration: int = 0
    cumulative_distance_m: float = 0.0
    history: dict = field(default_factory=dict)
    adjustments: tuple = ()
    last_wear: np.ndarray | None = None

    # --- derived --------------------------------------------------------------------------
    @property
    def radius(self) -> float:
        return float(self.scenario.wheelset.wheel_radius)

    def level_history(self, order: int, wheel) -> tuple[np.ndarray, np.ndarray]:
        """(distance_km, level_db) of one order of one wheel (label ``"2L"`` or index),
        the initial profile at distance 0 first, then one value per iteration."""
        from wheelpoly_core.wear.initial import parse_wheel

        j = parse_wheel(wheel)
        if not 1 <= int(order) <= MAX_ORDER:
            raise InvalidParameter(f"must be 1…{MAX_ORDER}", field="order")
        d = np.concatenate([[0.0], self.history["cumulative_distance_km"]])
        lv0 = self.initial_spectrum()["level_db"][j, int(order) - 1]
        return d, np.concatenate([[lv0], self.history["level_db"][:, j, int(order) - 1]])

    def initial_spectrum(self) -> dict:
        """Order spectrum of the initial profiles: amplitude_um, phase_rad, level_db (8, 40)."""
        return profile_spectrum(self.initial_profile, self.radius)

    def wheels(self, i: int) -> list[dict]:
        """Per-wheel record of history row ``i`` (0-based) in the CLI's JSON shape."""
        h = self.history
        out = []
        for j in range(8):
            lv = h["level_db"][i, j]
            dom = int(h["dominant_order"][i, j])
            out.append(
                {
                    "wheelset": j // 2 + 1,
                    "side": "LR"[j % 2],
                    "dominant_order": dom if dom > 0 else None,
                    "peak_to_peak_um": float(h["peak_to_peak_um"][i, j]),
                    "orders": [
                        {"order": n + 1, "level_db": float(v) if np.isfinite(v) else None}
                        for n, v in enumerate(lv)
                    ],
                    "max_contact_force_kn": float(h["max_contact_force_kn"][i, j]),
                    "min_contact_force_kn": float(h["min_contact_force_kn"][i, j]),
                    "creepage_x_rms": float(h["creepage_x_rms"][i, j]),
                    "creepage_x_peak": float(h["creepage_x_peak"][i, j]),
                    "creepage_y_rms": float(h["creepage_y_rms"][i, j]),
                    "creepage_y_peak": float(h["creepage_y_peak"][i, j]),
                    "spin_rms_per_m": float(h["spin_rms_per_m"][i, j]),
                    "spin_peak_per_m": float(h["spin_peak_per_m"][i, j]),
                    "slip_area_fraction": float(h["slip_area_fraction"][i, j]),
                    "wear_depth_mean_um": float(h["wear_depth_mean_um"][i, j]),
                    "wear_depth_ptp_um": float(h["wear_depth_ptp_um"][i, j]),
                    "rail_wear_ptp_um": float(h["rail_wear_ptp_um"][i, j]),
                }
            )
        return out

    def to_dict(self) -> dict:
        """JSON-ready: ``iterations`` (one entry per iteration with ``wheels``), ``initial``,
        ``adjustments``, ``configuration``, ``seed``."""
        h = self.history
        iterations = []
        for i in range(self.iteration):
            iterations.append(
                {
                    "iteration": int(h["iteration"][i]),
                    "distance_km": float(h["cumulative_distance_km"][i]),
                    "step_distance_km": float(h["distance_km"][i]),
                    "requested_distance_km": float(h["requested_distance_km"][i]),
                    "step_limited": bool(h["step_limited"][i]),
                    "direction": int(h["direction"][i]),
                    "start_offset_m": float(h["start_offset_m"][i]),
                    "wheels": self.wheels(i),
                }
            )
        init = self.initial_spectrum()
        initial = []
        for j in range(8):
            initial.append(
                {
                    "wheelset": j // 2 + 1,
                    "side": "LR"[j % 2],
                    "dominant_order": _dominant(init["level_db"][j]),
                    "peak_to_peak_um": float(np.ptp(self.initial_profile[j]) * 1e6),
                    "orders": [
                        {"order": n + 1, "level_db": float(v) if np.isfinite(v) else None}
                        for n, v in enumerate(init["level_db"][j])
                    ],
                }
            )
        return {
            "iterations": iterations,
            "initial": {"distance_km": 0.0, "wheels": initial},
            "adjustments": [dict(a) for a in self.adjustments],
            "configuration": {
                **self.config.to_dict(),
                "scenario": self.scenario.to_dict(),
            },
            "seed": self.config.seed,
        }

    def to_pandas(self):
        """Long table: one row per (iteration, wheel), the per-wheel records plus the
        iteration's distances and one column ``level_db_<N>`` per order."""
        import pandas as pd

        h = self.history
        rows: dict[str, list] = {"iteration": [], "wheel": [], "wheelset": [], "side": []}
        for name in ("distance_km", "cumulative_distance_km", "direction", "step_limited"):
            rows[name] = []
        for name in _PER_WHEEL:
            rows[name] = []
        for n in range(MAX_ORDER):
            rows[f"level_db_{n + 1}"] = []
        for i in range(self.iteration):
            for j in range(8):
                rows["iteration"].append(int(h["iteration"][i]))
                rows["wheel"].append(WHEEL_LABELS[j])
                rows["wheelset"].append(j // 2 + 1)
                rows["side"].append("LR"[j % 2])
                for name in ("distance_km", "cumulative_distance_km", "direction"):
                    rows[name].append(float(h[name][i]))
                rows["step_limited"].append(bool(h["step_limited"][i]))
                for name in _PER_WHEEL:
                    rows[name].append(float(h[name][i, j]))
                for n in range(MAX_ORDER):
                    rows[f"level_db_{n + 1}"].append(float(h["level_db"][i, j, n]))
        df = pd.DataFrame(rows)
        df["dominant_order"] = df["dominant_order"].astype("int64")
        df["direction"] = df["direction"].astype("int64")
        return df


# -----------------------------------------------------------------------------------------
# spectra
# -----------------------------------------------------------------------------------------


def profile_spectrum(profile: np.ndarray, radius: float, max_order: int = MAX_ORDER) -> dict:
    """Order spectrum of each row of ``profile`` (k, n) [m]: ``amplitude_um``, ``phase_rad``,
    ``level_db`` (k, max_order), by :func:`wheelpoly_core.spectra.order_spectrum` of
    ``rfft(r [µm])`` over the n uniform angles (the profile analytics' definition)."""
    p = np.atleast_2d(np.asarray(profile, dtype=float)) * 1e6
    n = p.shape[1]
    c_mm = 2 * math.pi * radius * 1e3
    fft = np.fft.rfft(p, axis=1)
    amp, ph, lv = [], [], []
    for row in fft:
        s = order_spectrum(row, n, c_mm, max_order=max_order)
        amp.append(s.amplitude_um)
        ph.append(s.phase_rad)
        lv.append(s.level_db)
    return {"amplitude_um": np.array(amp), "phase_rad": np.array(ph), "level_db": np.array(lv)}


def _dominant(level_db: np.ndarray, band: tuple[int, int] = DOMINANT_BAND) -> int | None:
    sel = np.asarray(level_db)[band[0] - 1 : band[1]]
    if not np.isfinite(sel).any():
        return None
    return int(band[0] + int(np.nanargmax(np.where(np.isfinite(sel), sel, -np.inf))))


def fit_exponential_growth(distance_km, level_db) -> dict:
    """Fit RM_dB(d) = α·β^d (d in Mm = 1000 km; docs/decisions/forecast.md) by least squares on
    ln RM_dB = ln α + d ln β (levels must be > 0 dB). Returns ``alpha_db``, ``beta_per_mm``,
    ``growth_db_per_1000km`` (the slope dRM/dd at d = 0, α ln β) and ``r2`` of the log fit."""
    d = np.asarray(distance_km, dtype=float) / 1000.0
    y = np.asarray(level_db, dtype=float)
    ok = np.isfinite(y) & (y > 0) & np.isfinite(d)
    if ok.sum() < 2:
        raise InvalidParameter("needs at least two levels > 0 dB", field="level_db")
    a = np.vstack([np.ones(ok.sum()), d[ok]]).T
    ly = np.log(y[ok])
    coef, *_ = np.linalg.lstsq(a, ly, rcond=None)
    pred = a @ coef
    ss = float(np.sum((ly - ly.mean()) ** 2))
    r2 = 1.0 - float(np.sum((ly - pred) ** 2)) / ss if ss > 0 else 1.0
    alpha, beta = math.exp(coef[0]), math.exp(coef[1])
    return {
        "alpha_db": alpha,
        "beta_per_mm": beta,
        "growth_db_per_1000km": alpha * math.log(beta),
        "r2": r2,
    }


# -----------------------------------------------------------------------------------------
# the loop
# -----------------------------------------------------------------------------------------


def start_wear_loop(
    initial_profile,
    *,
    scenario: Scenario | None = None,
    config: WearLoopConfig | None = None,
    rail_irregularity: RailIrregularity | None = None,
) -> WearLoopState:
    """The state before the first iteration.

    Parameters
    ----------
    initial_profile : array_like (8, 3600)
        Radius deviation of each wheel [m] (:func:`wheelpoly_core.wear.initial.initial_profiles`).
    scenario : Scenario, optional
    config : WearLoopConfig, optional
    rail_irregularity : RailIrregularity, optional
        Rail-top irregularity of both rails, the same for every iteration (default none;
        ``wheelpoly wear-iterate`` uses the engine's ISO 3095 shape,
        :func:`wheelpoly_core.sim.roughness.rail_irregularity`). It must cover the fitted
        rail (:func:`fitted_rail`).
    """
    scenario = Scenario() if scenario is None else scenario
    config = WearLoopConfig() if config is None else config
    if not isinstance(scenario, Scenario):
        raise InvalidParameter("expected a Scenario", field="scenario")
    if not isinstance(config, WearLoopConfig):
        raise InvalidParameter("expected a WearLoopConfig", field="config")
    irr = RailIrregularity.none() if rail_irregularity is None else rail_irregularity
    if not isinstance(irr, RailIrregularity):
        raise InvalidParameter("expected a RailIrregularity", field="rail_irregularity")
    r = np.array(initial_profile, dtype=float)
    if r.shape != (8, N_POINTS) or not np.all(np.isfinite(r)):
        raise InvalidParameter(
            f"must be finite with shape (8, {N_POINTS})", field="initial_profile"
        )
    r = r - r.mean(axis=1, keepdims=True)
    if config.fit_rail_length:
        scenario = fitted_rail(scenario, config)
    return WearLoopState(scenario, config, irr, r.copy(), r.copy(), history=_empty_history())


def fitted_rail(scenario: Scenario, config: WearLoopConfig) -> Scenario:
    """The scenario with ``track.rail_length`` = the shortest whole number N of sleeper bays
    (N·d, pads at (s + ½)d: the engine's exact pad-harmonic fold) that holds one run of the
    loop in either direction with its largest start offset and the end margins.  Unchanged
    when ``track.first_pad_position`` is set (the fold needs the half-bay grid)."""
    from wheelpoly_core.sim.integrate import start_position_bounds
    from wheelpoly_core.wear.run import EXTRA_REVOLUTIONS

    tr = scenario.track
    if tr.first_pad_position is not None:
        return scenario
    d = tr.sleeper_spacing
    spread = d if config.position_spread_m is None else config.position_spread_m
    revs = config.revolutions + config.run_in_revolutions + EXTRA_REVOLUTIONS
    lo, hi = start_position_bounds(scenario, speed_kmh=config.speed_kmh, revolutions=revs)
    length = float(getattr(tr, "effective_rail_length", tr.rail_length))
    needed = length - (hi - lo) + spread  # rail length minus its slack, plus the spread
    n = math.ceil(needed / d * (1 + 1e-12)) + 1  # one bay of safety for the rounding
    return scenario.with_overrides({"track.rail_length": n * d})


def _empty_history() -> dict:
    h: dict[str, np.ndarray] = {}
    for name in _PER_ITERATION:
        h[name] = np.zeros(0)
    h["wheel_angle_rad"] = np.zeros((0, 8))
    for name in _PER_WHEEL:
        h[name] = np.zeros((0, 8))
    for name in _PER_ORDER:
        h[name] = np.zeros((0, 8, MAX_ORDER))
    return h


def iteration_draws(config: WearLoopConfig, scenario: Scenario, iteration: int) -> dict:
    """Direction, start offset [m] and wheel angles [rad] (8,) of ``iteration`` (1-based),
    from ``default_rng([seed, iteration])``."""
    rng = np.random.default_rng([config.seed, iteration])
    spread = (
        scenario.track.sleeper_spacing
        if config.position_spread_m is None
        else config.position_spread_m
    )
    offset = float(rng.uniform(0.0, 1.0)) * spread
    per_set = rng.uniform(0.0, 2 * np.pi, size=4)
    angles = np.repeat(per_set, 2) if config.redraw_angles else np.zeros(8)
    direction = -1 if (config.reverse and iteration % 2 == 0) else 1
    out = {"direction": direction, "start_offset_m": offset, "wheel_angle_rad": angles}
    if config.rail_wear == "incoherent":
        # drawn after the others, so the coherent loop's draws are those of before; the
        # wheels run on the smooth (sleepered) rail at the direction's offset of the
        # library's smooth reference, the rail-driven wear is entry k's
        k = int(rng.integers(config.rail_library))
        smooth = rail_library_entry(config, scenario, direction, None)
        out.update(rail_entry=k, start_offset_m=smooth["start_offset_m"])
    return out


def rail_library_entry(config: WearLoopConfig, scenario: Scenario, direction: int, k):
    """Entry ``k`` of the incoherent rail wear's library for a running ``direction``
    (``k = None``: the smooth-rail reference): the start offset [m] relative to the sleepers
    and the window start (a fraction of the slack) along the given rail irregularity, from
    ``default_rng([seed, 7919, direction > 0, k + 1])`` (independent of the iterations')."""
    rng = np.random.default_rng([config.seed, 7919, int(direction > 0), 0 if k is None else k + 1])
    spread = (
        scenario.track.sleeper_spacing
        if config.position_spread_m is None
        else config.position_spread_m
    )
    return {"start_offset_m": float(rng.uniform(0.0, 1.0)) * spread,
            "window": None if k is None else float(rng.uniform(0.0, 1.0))}  # fmt: skip


def rail_stock_length(scenario: Scenario, config: WearLoopConfig) -> float:
    """Length [m] of rail irregularity that gives the incoherent rail wear's library
    independent realisations: (2·``rail_library`` + 1) engine rails (the fitted one when
    ``fit_rail_length``), so that the windows of the 2·rail_library entries (both
    directions) rarely overlap; one engine rail for the coherent loop."""
    sc = fitted_rail(scenario, config) if config.fit_rail_length else scenario
    length = max(float(sc.track.effective_rail_length), float(sc.track.rail_length))
    return length * (1 if config.rail_wear == "coherent" else 2 * config.rail_library + 1)


def _rail_window(irr: RailIrregularity, length: float, u: float) -> RailIrregularity:
    """The part of ``irr`` that starts at the fraction ``u`` of its slack beyond ``length``
    [m] (the whole of it when it is not longer): a rail realisation for the engine's rail."""
    n = irr.height.shape[1]
    need = math.ceil(length / irr.dx) + 2
    if n <= need:
        return irr
    i0 = int(u * (n - need))
    return RailIrregularity(irr.dx, irr.height[:, i0 : i0 + need].copy())


_LIBRARY: dict = {}  # (configuration, direction, rail window, offset) -> wear (8, 3600)
_MAX_LIBRARY = 64


def round_wheel_wear(
    state: WearLoopState, direction: int, window: float | None, offset_m: float
) -> np.ndarray:
    """Wear (8, 3600) [m] of one run of round wheels at angle 0 — the same run as an
    iteration's (run-in, revolutions, direction, start offset ``offset_m``) on the window
    ``window`` of the rail irregularity (None: the smooth rail) — cached per configuration."""
    import hashlib

    from wheelpoly_core.wear.run import simulate_run

    cfg = state.config
    irr = state.rail_irregularity
    digest = (
        None
        if window is None
        else hashlib.sha1(np.ascontiguousarray(irr.height).tobytes()).hexdigest()
    )
    settings = {kk: v for kk, v in cfg.to_dict().items() if kk != "n_iterations"}
    key = (state.scenario.to_json(None), json.dumps(settings, sort_keys=True),
           None if window is None else float(irr.dx), digest, int(direction), window,
           float(offset_m))  # fmt: skip
    hit = _LIBRARY.get(key)
    if hit is not None:
        return hit
    rail = (
        RailIrregularity.none()
        if window is None
        else _rail_window(irr, state.scenario.track.effective_rail_length, window)
    )
    result = simulate_run(
        state.scenario,
        WheelRoughness.smooth(),
        speed_kmh=cfg.speed_kmh,
        revolutions=cfg.revolutions + cfg.run_in_revolutions,
        direction=direction,
        start_offset_m=offset_m,
        rail_irregularity=rail,
    )
    rw = _run_wear(result, state.scenario, cfg)  # the same wear law (duty cycle) as the loop's
    if len(_LIBRARY) >= _MAX_LIBRARY:
        _LIBRARY.clear()
    _LIBRARY[key] = rw.depth
    return rw.depth


def turned(depth: np.ndarray, angles) -> np.ndarray:
    """Each row of ``depth`` (8, n) [m] on the wheel's own grid as it lands when the wheel
    starts at ``angles`` (8,) [rad] instead of 0: depth(θ − θ₀), by the exact Fourier shift
    of the grid's trigonometric interpolant (a round wheel's run does not depend on its
    angle; only where its wear lands does)."""
    d = np.asarray(depth, dtype=float)
    n = d.shape[1]
    c = np.fft.rfft(d, axis=1)
    orders = np.arange(c.shape[1])
    c = c * np.exp(-1j * orders[None, :] * np.asarray(angles, dtype=float)[:, None])
    if n % 2 == 0:  # the Nyquist bin of a real signal stays real
        c[:, -1] = c[:, -1].real * np.cos(orders[-1] * np.asarray(angles, dtype=float))
    return np.fft.irfft(c, n=n, axis=1)


def _simulate(state: WearLoopState, draws: dict):
    """One run of the engine for this iteration (see :mod:`wheelpoly_core.wear.run`)."""
    from wheelpoly_core.wear.run import simulate_run

    rough = WheelRoughness(state.profile, draws["wheel_angle_rad"])
    # incoherent rail wear: the wheels' own (coherent) wear from a run on the smooth rail;
    # the rail-driven part comes from the library (module docstring)
    irr = state.rail_irregularity if state.config.rail_wear == "coherent" else None
    return simulate_run(
        state.scenario,
        rough,
        speed_kmh=state.config.speed_kmh,
        revolutions=state.config.revolutions + state.config.run_in_revolutions,
        direction=draws["direction"],
        start_offset_m=draws["start_offset_m"],
        rail_irregularity=irr,
    )


def step_distance(
    profile: np.ndarray,
    wear_per_m: np.ndarray,
    config: WearLoopConfig,
    requested_m: float | None = None,
) -> tuple[float, int | None, float, float]:
    """Iteration distance [m] after step control, the limiting wheel (or None), its step
    peak-to-peak at the requested distance [µm] and its profile peak-to-peak [µm].

    ``wear_per_m`` (8, n): wear per metre rolled, minimum already subtracted;
    ``requested_m``: the requested distance (default ``config.distance_km``)."""
    d_req = config.distance_km * 1e3 if requested_m is None else float(requested_m)
    step_ptp = np.ptp(wear_per_m, axis=1) * d_req  # [m] at the requested distance
    amp = np.maximum(np.ptp(profile, axis=1), config.amplitude_floor_um * 1e-6)
    allowed = config.max_step_fraction * amp
    ratio = np.where(step_ptp > 0, allowed / np.where(step_ptp > 0, step_ptp, 1.0), np.inf)
    j = int(np.argmin(ratio))
    if ratio[j] >= 1.0:
        return d_req, None, float(step_ptp[j] * 1e6), float(amp[j] * 1e6)
    d = max(d_req * float(ratio[j]), min(config.min_distance_km * 1e3, d_req))
    return d, j, float(step_ptp[j] * 1e6), float(amp[j] * 1e6)


def _bounded_distance(
    profile, wear_per_m, rail_pattern, length_m: float, config: WearLoopConfig, d: float,
    d_req: float,
):  # fmt: skip
    """The distance at which the most limited wheel's step is exactly its bound when the
    wear is a·D + b·sqrt(D/L) (incoherent rail wear; a = ``wear_per_m``, b = ``rail_pattern``,
    L = ``length_m``): bisection in log D between the linear estimate ``d`` and ``d_req``
    (the bound holds at neither end exactly), 60 halvings.

    The bound at D is min_j f·max(ptp r_j, a_floor) / ptp(W_j(D)) ≥ 1; the peak-to-peak of
    the removed step W − min W equals that of W bitwise (x ↦ fl(x − m) is monotonic and
    fl(m − m) = 0), so W is not shifted, and the profile's term is formed once (the same
    operations as before: tests/core/wear/test_step_bound.py keeps that formulation)."""
    allowed = config.max_step_fraction * np.maximum(
        np.ptp(profile, axis=1), config.amplitude_floor_um * 1e-6
    )
    buf = np.empty_like(wear_per_m)
    tmp = np.empty_like(wear_per_m)

    def within(dist: float) -> bool:
        np.multiply(wear_per_m, dist, out=buf)
        np.multiply(rail_pattern, math.sqrt(dist / length_m), out=tmp)
        np.add(buf, tmp, out=buf)
        step = np.max(buf, axis=1) - np.min(buf, axis=1)
        with np.errstate(divide="ignore"):
            return float(np.min(np.where(step > 0, allowed / step, np.inf))) >= 1.0

    d_min = min(config.min_distance_km * 1e3, d_req)
    lo, hi = max(d * 1e-3, d_min), d_req
    if not within(lo):
        return lo
    for _ in range(60):
        mid = math.sqrt(lo * hi)
        if within(mid):
            lo = mid
        else:
            hi = mid
    return lo


def run_iteration(state: WearLoopState, draws: dict | None = None) -> WearLoopState:
    """One iteration (number ``state.iteration + 1``) with the seeded draws of
    :func:`iteration_draws`, or with explicit ``draws`` (``direction``, ``start_offset_m``,
    ``wheel_angle_rad``; for symmetry studies). Returns the new state."""
    return _one_iteration(state, state.iteration + 1, draws)


def _run_wear(result, scenario: Scenario, cfg: WearLoopConfig):
    """Wear of one run of the loop: :func:`~wheelpoly_core.wear.run.run_wear` with the
    configuration's options, or over its duty cycle
    (:func:`~wheelpoly_core.wear.duty_loop.duty_cycle_wear`)."""
    kw = {"revolutions": round(cfg.revolutions), "run_in_revolutions": cfg.run_in_revolutions}
    if cfg.duty_cycle is not None:
        from wheelpoly_core.wear.duty_loop import duty_cycle_wear

        return duty_cycle_wear(result, scenario, cfg.duty_cycle, **kw, **cfg.wear)
    from wheelpoly_core.wear.run import run_wear

    return run_wear(result, scenario, **kw, **cfg.wear)


def _one_iteration(
    state: WearLoopState, iteration: int, draws: dict | None = None, cap_m: float | None = None
):
    t0 = time.perf_counter()
    cfg = state.config
    if draws is None:
        draws = iteration_draws(cfg, state.scenario, iteration)
    else:
        explicit = draws
        draws = {
            "direction": int(draws["direction"]),
            "start_offset_m": float(draws["start_offset_m"]),
            "wheel_angle_rad": np.broadcast_to(
                np.asarray(draws["wheel_angle_rad"], dtype=float), (8,)
            ).copy(),
        }
        k = explicit.get("rail_entry")  # None: no rail-driven part (symmetry studies)
        if k is not None:
            k = int(k)
            if not 0 <= k < cfg.rail_library:
                raise InvalidParameter(f"must be 0-{cfg.rail_library - 1}", field="rail_entry")
        draws["rail_entry"] = k
    result = _simulate(state, draws)
    rw = _run_wear(result, state.scenario, cfg)
    d_req = cfg.distance_km * 1e3 if cap_m is None else min(cfg.distance_km * 1e3, cap_m)
    wear_per_m = rw.depth / rw.distance_m  # (8, n) [m/m]
    mean_per_m = wear_per_m.mean(axis=1)
    rail_pattern = np.zeros_like(rw.depth)  # rail-driven pattern of one run [m]
    if cfg.rail_wear == "incoherent":
        ang, s_dir = draws["wheel_angle_rad"], draws["direction"]
        # the wheels' own wear: this run minus the same run (smooth rail, offset) of round
        # wheels, which the library holds at angle 0 (turned: exact for a round wheel)
        w_smooth = turned(round_wheel_wear(state, s_dir, None, draws["start_offset_m"]), ang)
        own = rw.depth - w_smooth
        mean = rw.depth.mean(axis=1, keepdims=True)
        if draws["rail_entry"] is not None:
            entry = rail_library_entry(cfg, state.scenario, s_dir, draws["rail_entry"])
            w_rail = turned(
                round_wheel_wear(state, s_dir, entry["window"], entry["start_offset_m"]), ang
            )
            rail_pattern = w_rail - w_rail.mean(axis=1, keepdims=True)
            extra = w_rail.mean(axis=1, keepdims=True) - w_smooth.mean(axis=1, keepdims=True)
            mean = mean + extra  # the rail's share of the mean wear
        wear_per_m = (own - own.mean(axis=1, keepdims=True) + mean) / rw.distance_m

    def removed_at(dist: float) -> np.ndarray:
        w = wear_per_m * dist + rail_pattern * math.sqrt(dist / rw.distance_m)
        return w - w.min(axis=1, keepdims=True)

    # step control on the wear at the requested distance, linearised there (exact for the
    # coherent scaling; the sqrt part shrinks more slowly, so one correction follows)
    d, limiting, step_um, amp_um = step_distance(
        state.profile, removed_at(d_req) / d_req, cfg, d_req
    )
    if limiting is not None and np.any(rail_pattern):
        d = _bounded_distance(state.profile, wear_per_m, rail_pattern, rw.distance_m, cfg, d, d_req)
    removed = removed_at(d)
    new = state.profile - removed
    new = new - new.mean(axis=1, keepdims=True)
    spec = profile_spectrum(new, state.radius)
    adjustments = state.adjustments
    if limiting is not None:
        adjustments = (
            *adjustments,
            {
                "iteration": iteration,
                "requested_km": d_req / 1e3,
                "distance_km": d / 1000.0,
                "wheel": WHEEL_LABELS[limiting],
                "step_um": step_um,
                "amplitude_um": amp_um,
            },
        )
    cum = state.cumulative_distance_m + d
    row = {
        "iteration": float(iteration),
        "distance_km": d / 1e3,
        "requested_distance_km": d_req / 1e3,
        "cumulative_distance_km": cum / 1e3,
        "direction": float(draws["direction"]),
        "start_offset_m": draws["start_offset_m"],
        "step_limited": float(limiting is not None),
        "wall_time_s": time.perf_counter() - t0,
        "wheel_angle_rad": draws["wheel_angle_rad"],
        "dominant_order": np.array([_dominant(lv) or 0 for lv in spec["level_db"]], float),
        "peak_to_peak_um": np.ptp(new, axis=1) * 1e6,
        "max_contact_force_kn": rw.max_contact_force / 1e3,
        "min_contact_force_kn": rw.min_contact_force / 1e3,
        "creepage_x_rms": rw.creepage_rms[:, 0],
        "creepage_x_peak": rw.creepage_peak[:, 0],
        "creepage_y_rms": rw.creepage_rms[:, 1],
        "creepage_y_peak": rw.creepage_peak[:, 1],
        "spin_rms_per_m": rw.creepage_rms[:, 2],
        "spin_peak_per_m": rw.creepage_peak[:, 2],
        "slip_area_fraction": rw.slip_area_fraction,
        "wear_depth_mean_um": mean_per_m * d * 1e6,
        "wear_depth_ptp_um": np.ptp(removed, axis=1) * 1e6,
        "rail_wear_ptp_um": np.ptp(rail_pattern, axis=1) * math.sqrt(d / rw.distance_m) * 1e6,
        **spec,
    }
    history = {k: np.concatenate([v, np.asarray(row[k])[None]]) for k, v in state.history.items()}
    return dataclasses.replace(
        state,
        profile=new,
        iteration=iteration,
        cumulative_distance_m=cum,
        history=history,
        adjustments=adjustments,
        last_wear=removed,
    )


def advance(
    state: WearLoopState,
    n_iterations: int | None = None,
    *,
    until_km: float | None = None,
    progress: Callable[[LoopProgress], None] | None = None,
) -> WearLoopState:
    """Run ``n_iterations`` more iterations (default: up to ``config.n_iterations`` in
    total) and return the new state; ``progress`` is called after each iteration.

    ``until_km``: stop instead once the cumulative distance reaches this value [km] (the
    last iteration's requested distance is shortened to land on it exactly; with
    ``n_iterations`` given, whichever comes first). The result depends only on the state and
    these arguments, so a loop cut into pieces and resumed gives the same result."""
    if not isinstance(state, WearLoopState):
        raise InvalidParameter("expected a WearLoopState", field="state")
    if until_km is not None and not (math.isfinite(until_km) and until_km > 0):
        raise InvalidParameter("must be a finite number > 0", field="until_km")
    if until_km is not None and n_iterations is None:
        n = 10**9  # bounded by the distance (each iteration rolls >= min_distance_km)
    else:
        total = state.config.n_iterations
        n = total - state.iteration if n_iterations is None else int(n_iterations)
    if n < 0:
        raise InvalidParameter("must be >= 0", field="n_iterations")
    target = state.iteration + n
    t0 = time.perf_counter()
    done = 0
    while state.iteration < target:
        cap = None
        if until_km is not None:
            cap = until_km * 1e3 - state.cumulative_distance_m
            if cap <= 1e-6:  # reached (to a µm)
                break
        state = _one_iteration(state, state.iteration + 1, cap_m=cap)
        done += 1
        if progress is not None:
            el = time.perf_counter() - t0
            progress(
                LoopProgress(
                    iteration=state.iteration,
                    n_iterations=_total(done, state, target, until_km),
                    distance_km=state.cumulative_distance_m / 1e3,
                    elapsed_s=el,
                    eta_s=_eta(el, done, state, target, until_km),
                )
            )
    return state


def _total(done: int, state: WearLoopState, target: int, until_km) -> int:
    """Iterations in total: the target, or (``until_km``) an estimate at the mean step."""
    if until_km is None:
        return target
    km_done = sum(float(x) for x in state.history["distance_km"][-done:])
    left = max(until_km - state.cumulative_distance_m / 1e3, 0.0)
    return state.iteration + (math.ceil(left / (km_done / done) - 1e-9) if km_done > 0 else 0)


def _eta(elapsed: float, done: int, state: WearLoopState, target: int, until_km) -> float:
    if until_km is None:
        return elapsed / done * (target - state.iteration)
    km_done = sum(float(x) for x in state.history["distance_km"][-done:])
    left = until_km - state.cumulative_distance_m / 1e3
    return elapsed / km_done * max(left, 0.0) if km_done > 0 else 0.0


def wear_iterate(
    initial_profile,
    *,
    scenario: Scenario | None = None,
    config: WearLoopConfig | None = None,
    rail_irregularity: RailIrregularity | None = None,
    progress: Callable[[LoopProgress], None] | None = None,
) -> WearLoopState:
    """The whole loop: :func:`start_wear_loop` then :func:`advance` to
    ``config.n_iterations``."""
    state = start_wear_loop(
        initial_profile, scenario=scenario, config=config, rail_irregularity=rail_irregularity
    )
    return advance(state, progress=progress)


# -----------------------------------------------------------------------------------------
# save / resume (pure: bytes in, bytes out)
# -----------------------------------------------------------------------------------------


def state_to_bytes(state: WearLoopState) -> bytes:
    """The state as ``.npz`` bytes (arrays stored exactly; settings as JSON text)."""
    meta = {
        "format_version": FORMAT_VERSION,
        "scenario": state.scenario.to_dict(),
        "config": state.config.to_dict(),
        "iteration": state.iteration,
        "cumulative_distance_m": state.cumulative_distance_m,
        "adjustments": list(state.adjustments),
        "rail_dx": state.rail_irregularity.dx,
    }
    arrays = {
        "meta": np.frombuffer(json.dumps(meta).encode("utf-8"), dtype=np.uint8),
        "initial_profile": state.initial_profile,
        "profile": state.profile,
        "rail_height": state.rail_irregularity.height,
    }
    if state.last_wear is not None:
        arrays["last_wear"] = state.last_wear
    for k, v in state.history.items():
        arrays[f"history__{k}"] = v
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def state_from_bytes(data: bytes) -> WearLoopState:
    """Inverse of :func:`state_to_bytes`."""
    try:
        z = np.load(io.BytesIO(data), allow_pickle=False)
        meta = json.loads(bytes(z["meta"]).decode("utf-8"))
    except Exception as exc:
        raise InvalidParameter(f"not a saved wear-loop state ({exc})", field="state") from None
    version = meta.get("format_version")
    if version not in (1, FORMAT_VERSION):
        raise InvalidParameter(
            f"state format {version} (expected {FORMAT_VERSION})",
            field="state",
        )
    history = {k[len("history__") :]: z[k] for k in z.files if k.startswith("history__")}
    if version == 1:  # before issue 14: the rail wear was scaled coherently
        meta["config"].setdefault("rail_wear", "coherent")
        history.setdefault("rail_wear_ptp_um", np.zeros_like(history["wear_depth_ptp_um"]))
    return WearLoopState(
        scenario=Scenario.from_dict(meta["scenario"]),
        config=WearLoopConfig(**meta["config"]),
        rail_irregularity=RailIrregularity(meta["rail_dx"], z["rail_height"]),
        initial_profile=z["initial_profile"],
        profile=z["profile"],
        iteration=int(meta["iteration"]),
        cumulative_distance_m=float(meta["cumulative_distance_m"]),
        history=history,
        adjustments=tuple(meta["adjustments"]),
        last_wear=z["last_wear"] if "last_wear" in z.files else None,
    )

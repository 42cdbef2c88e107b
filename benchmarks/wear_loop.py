"""Benchmark of the wear loop (issue 8).

1. One 15-revolution run at 300 km/h of the default scenario (all eight wheels, order-20
   roughness of 0 dB on wheelset 1) with and without the wear of that run
   (:func:`wheelpoly_core.wear.run.run_wear`: creepages → FASTSIM → Archard on the 3600-point
   grids), same configuration, same process, interleaved repeats; the ratio is
   (run + wear) / run.  Target: wear adds ≤ 50 %.
2. One 50-iteration loop of the car (550 km per iteration, 27 500 km): wall and CPU time
   (time.process_time), each also per iteration. Target ≤ 30 s CPU on one core. The loop
   starts from a seeded random roughness of +3 dB in every order 1-40 on all eight wheels and
   runs on the default (ISO 3095 shaped) rail irregularity where the engine provides it; it
   prints the dominant order of each wheel at the end and the fit RM_dB(d) = α·β^d of the
   growth of each wheel's dominant order over the loop (physics.md §6). Twice: with the
   default operating condition (1 kN traction per wheel) and coasting (no traction).

With ``--car motor|trailer`` (issue 14): only the loop of that car type (its scenario) over its
default duty cycle at 300 km/h (each iteration's distance split over the modes), beside the
same car's loop with one coasting condition, so the duty cycle's extra cost shows as a ratio.

With ``--old-vs-new PAIRS``: the study's loop (``--rail-seeds 1``) with the revolutions per
iteration before 2026-12-21 (``--old-revolutions``, 15) and with today's default (10),
alternately PAIRS times in one process, each loop's CPU and the pairwise ratio new/old
(docs/decisions/wear.md, "Revolutions per iteration").

Run:  python benchmarks/wear_loop.py [--iterations 50] [--rail iso3095|none] [--loop-only]
      [--car motor|trailer] [--old-vs-new 2]
"""

from __future__ import annotations

import argparse
import os
import time

for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core

import numpy as np  # noqa: E402

from wheelpoly_core.sim import RailIrregularity, Scenario, WheelRoughness  # noqa: E402
from wheelpoly_core.wear.initial import harmonic_profile, initial_profiles, random_profile  # noqa: E402
from wheelpoly_core.wear.iteration import (  # noqa: E402
    WearLoopConfig,
    advance,
    fit_exponential_growth,
    fitted_rail,
    rail_stock_length,
    start_wear_loop,
)
from wheelpoly_core.wear.run import run_wear, simulate_run  # noqa: E402

REPEATS = 3
LEVEL0_DB = 3.0  # initial level of every order 1-40 [dB re 1 µm], random phases


RAIL = "iso3095"  # set by --rail
RAIL_WEAR = "incoherent"  # set by --rail-wear


RAIL_SEED = 0  # set by --rail-seeds


def _rail(scenario: Scenario, config: WearLoopConfig | None = None) -> tuple[RailIrregularity, str]:
    if RAIL == "none":
        return RailIrregularity.none(), "none"
    length = rail_stock_length(scenario, config or WearLoopConfig())
    return RailIrregularity.iso3095(length, seed=RAIL_SEED), f"iso3095 (seed {RAIL_SEED})"


def bench_run(scenario: Scenario) -> None:
    prof = initial_profiles({"1L": harmonic_profile(20, level_db=0.0)})
    prof[1] = prof[0]
    rough = WheelRoughness(prof, np.zeros(8))
    kw = {"speed_kmh": 300.0, "revolutions": 16}
    wkw = {"revolutions": 15, "run_in_revolutions": 1.0}
    result = simulate_run(scenario, rough, **kw)  # compile / warm caches
    run_wear(result, scenario, **wkw)
    t_sim, t_wear, c_sim, c_wear = [], [], [], []
    for _ in range(REPEATS):  # interleaved: the machine is shared
        t0, c0 = time.perf_counter(), time.process_time()
        result = simulate_run(scenario, rough, **kw)
        t_sim.append(time.perf_counter() - t0)
        c_sim.append(time.process_time() - c0)
        t0, c0 = time.perf_counter(), time.process_time()
        run_wear(result, scenario, **wkw)
        t_wear.append(time.perf_counter() - t0)
        c_wear.append(time.process_time() - c0)
    s, w = min(t_sim), min(t_wear)
    cs, cw = min(c_sim), min(c_wear)
    print(
        f"1 + 15-revolution run (rail {scenario.track.rail_length:g} m, fold "
        f"{result.metadata['pad_fold']}, {result.time.size} output samples): simulate "
        f"{s:.3f} s wall / {cs:.3f} s CPU (kernel {result.metadata['wall_time_s']:.3f} s), "
        f"wear of 8 wheels {w:.3f} s / {cw:.3f} s -> wear adds {100 * w / s:.0f} % wall, "
        f"{100 * cw / cs:.0f} % CPU (target <= 50 %)"
    )


def bench_loop(
    scenario: Scenario,
    n_iterations: int,
    label: str,
    wear: dict,
    wheels=range(8),
    level0=None,
    duty_cycle=None,
    **config,
) -> tuple[float, object]:
    level0 = LEVEL0_DB if level0 is None else level0
    per_wheel = {
        j: random_profile([level0] * 40, orders=range(1, 41), seed=100 + j) for j in wheels
    }
    prof = initial_profiles(per_wheel)
    cfg = WearLoopConfig(n_iterations=n_iterations, seed=1, wear=wear, duty_cycle=duty_cycle,
                         rail_wear=RAIL_WEAR, **config)  # fmt: skip
    rail, rail_name = _rail(scenario, cfg)
    state = start_wear_loop(prof, scenario=scenario, config=cfg, rail_irregularity=rail)
    t0 = time.perf_counter()
    c0 = time.process_time()
    state = advance(state)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    h = state.history
    print(
        f"[{label}] {n_iterations}-iteration loop, {cfg.run_in_revolutions:g} + "
        f"{cfg.revolutions:g} revolutions (rail irregularity {rail_name}, rail "
        f"{state.scenario.track.rail_length:g} m): wall {wall:.1f} s, "
        f"CPU {cpu:.1f} s, {wall / n_iterations:.3f} s/iteration wall, "
        f"{cpu / n_iterations:.3f} s/iteration CPU (target: 50 iterations <= 30 s CPU), "
        f"{state.cumulative_distance_m / 1e3:.0f} km, "
        f"{len(state.adjustments)} step adjustment(s), rail wear {cfg.rail_wear} "
        f"(library {cfg.rail_library} per direction; load average "
        f"{os.getloadavg()[0]:.1f})"
    )
    d = h["cumulative_distance_km"]
    print("wheel  dominant  level dB (start -> end)  ptp µm  alpha dB  beta /Mm  r2")
    for j in wheels:
        n = int(h["dominant_order"][-1, j])
        if n == 0:
            continue
        lv0 = state.initial_spectrum()["level_db"][j, n - 1]
        lv = h["level_db"][:, j, n - 1]
        try:
            fit = fit_exponential_growth(np.r_[0.0, d], np.r_[lv0, lv])
            fit_txt = f"{fit['alpha_db']:8.2f}  {fit['beta_per_mm']:8.3f}  {fit['r2']:.3f}"
        except ValueError:
            fit_txt = "(levels <= 0 dB: no fit)"
        print(
            f"{j // 2 + 1}{'LR'[j % 2]}     {n:4d}      {lv0:6.2f} -> {lv[-1]:6.2f}       "
            f"{h['peak_to_peak_um'][-1, j]:6.2f}  {fit_txt}"
        )
    print("mean wear depth per iteration [µm]:", np.round(h["wear_depth_mean_um"].mean(0), 3))
    # growth rate of each order 10-30: slope of its level over distance (all 8 wheels, least
    # squares over the loop), against the sign the phase of H(f) predicts for a wheel whose
    # own roughness drives its force (roughness on that wheel only, physics.md §5)
    from wheelpoly_core.sim.frequency import contact_force_frf

    orders = np.arange(10, 31)
    f = orders * cfg.speed_kmh / 3.6 / (2 * np.pi * scenario.wheelset.wheel_radius)
    pattern = np.zeros(8)
    pattern[0] = 1.0
    phase = np.angle(contact_force_frf(state.scenario, f, roughness=pattern,
                                       speed_kmh=cfg.speed_kmh).H[:, 0])  # fmt: skip
    dist = np.r_[0.0, d] / 1000.0  # [1000 km]
    lv_all = np.concatenate([state.initial_spectrum()["level_db"][None], h["level_db"]])
    slopes = []
    rough = list(wheels)  # the wheels that start rough
    for n in orders:
        y = lv_all[:, :, n - 1]  # (n_it + 1, 8)
        slopes.append(np.mean([np.polyfit(dist, y[:, j], 1)[0] for j in rough]))
    slopes = np.array(slopes)
    agree = np.sum(np.sign(slopes) == np.sign(-np.cos(phase)))
    print(f"order  phase of H  predicted  loop dB/1000 km (mean of wheels {rough})")
    for n, ph, sl in zip(orders, np.degrees(phase), slopes, strict=True):
        pred = "grow" if np.cos(np.radians(ph)) < 0 else "decay"
        print(f"{n:5d}  {ph:8.1f}°   {pred:>6}     {sl:+.3f}")
    print(f"sign agreement with the force-term prediction: {agree}/{orders.size} orders")
    return cpu, state


def old_vs_new(n_iterations: int, pairs: int, old_revolutions: float) -> None:
    """The study's loop (as ``--rail-seeds 1``) with the old revolutions per iteration and
    with the default, alternately in this process (old, new, old, new, …): each loop's CPU
    and the pairwise ratio new/old (the machine is shared: only the ratios in one run compare
    the two), then the largest level difference of the rough wheels."""
    from wheelpoly_core.trainset import car_type

    global RAIL_SEED
    RAIL_SEED = 1
    car = car_type("trailer")
    coast = {"operating": {"traction_per_motored_wheel": 0.0, "motored_axles": []}}
    new_rev = WearLoopConfig().revolutions
    cpu = {"old": [], "new": []}
    states = {}
    for _ in range(pairs):
        for name, rev in (("old", old_revolutions), ("new", new_rev)):
            c, st = bench_loop(car.scenario(), n_iterations, f"{name}: {rev:g} revolutions",
                               coast, [0, 1], 0.0, revolutions=rev)  # fmt: skip
            cpu[name].append(c)
            states[name] = st
    print(f"\nold ({old_revolutions:g} revolutions) vs new ({new_rev:g}, the default), "
          f"{n_iterations} iterations, alternating in one process:")  # fmt: skip
    for i, (a, b) in enumerate(zip(cpu["old"], cpu["new"], strict=True)):
        print(f"  pair {i + 1}: old {a:.1f} s CPU, new {b:.1f} s CPU, new/old {b / a:.3f}")
    print(f"  median new/old {np.median(np.array(cpu['new']) / np.array(cpu['old'])):.3f}")
    lo, ln = states["old"].history["level_db"], states["new"].history["level_db"]
    for at in sorted({min(10, n_iterations), n_iterations}):
        d = np.abs(ln[at - 1, :2] - lo[at - 1, :2])
        print(f"  after {at} iterations: max |level new - old| of 1L, 1R over orders 1-40 "
              f"{d.max():.3f} dB (10-30: {d[:, 9:30].max():.3f} dB)")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--iterations", type=int, default=50)
    ap.add_argument("--loop-only", action="store_true", help="only the single-wheel loop")
    ap.add_argument("--rail", choices=("iso3095", "none"), default="iso3095")
    ap.add_argument("--car", choices=("motor", "trailer"), default=None)
    ap.add_argument("--rail-wear", choices=("incoherent", "coherent"), default="incoherent")
    ap.add_argument(
        "--rail-seeds",
        default=None,
        help="e.g. 1,2,3: the study's loop (coasting trailer, wheelset 1 at 0 dB) once per "
        "rail seed; prints each wheel's dominant order (issue 14: they must not depend on it)",
    )
    ap.add_argument(
        "--old-vs-new",
        type=int,
        default=0,
        metavar="PAIRS",
        help="the study's loop (as --rail-seeds 1) with --old-revolutions and with the "
        "default revolutions, alternately PAIRS times: CPU of each and the ratio",
    )
    ap.add_argument("--old-revolutions", type=float, default=15.0)
    args = ap.parse_args()
    global RAIL, RAIL_WEAR, RAIL_SEED
    RAIL, RAIL_WEAR = args.rail, args.rail_wear
    if args.old_vs_new:
        old_vs_new(args.iterations, args.old_vs_new, args.old_revolutions)
        return
    if args.rail_seeds:
        from wheelpoly_core.trainset import car_type

        car = car_type("trailer")
        coast = {"operating": {"traction_per_motored_wheel": 0.0, "motored_axles": []}}
        for s in [int(x) for x in args.rail_seeds.split(",")]:
            RAIL_SEED = s
            bench_loop(car.scenario(), args.iterations, f"trailer coasting, rail seed {s}",
                       coast, [0, 1], 0.0)  # fmt: skip
        return
    if args.car is not None:
        from wheelpoly_core.duty import default_duty_cycle
        from wheelpoly_core.trainset import car_type
        from wheelpoly_core.wear.duty_loop import loop_duty_cycle

        car = car_type(args.car)
        dc = loop_duty_cycle(default_duty_cycle(car, 300.0), car)
        modes = ", ".join(
            f"{m['mode']} {m['share']:.3f} @ {m['force_kn']:+.2f} kN" for m in dc["modes"]
        )
        sc = car.scenario()
        bench_loop(sc, args.iterations, f"{car.name}, default duty cycle: {modes}", {},
                   duty_cycle=dc)  # fmt: skip
        coast = {"operating": {"traction_per_motored_wheel": 0.0, "motored_axles": []}}
        bench_loop(sc, args.iterations, f"{car.name}, coasting (one condition)", coast)
        return
    scenario = Scenario()
    fitted = fitted_rail(scenario, WearLoopConfig())
    print(
        f"default rail {scenario.track.rail_length:g} m; the loop fits "
        f"{fitted.track.rail_length:g} m"
    )
    coasting = {"operating": {"traction_per_motored_wheel": 0.0}}
    if not args.loop_only:
        bench_run(fitted)
        bench_loop(scenario, args.iterations, "default: 1 kN traction per wheel", {})
        bench_loop(scenario, args.iterations, "coasting", coasting)
    # the linear regime of the screening: small random roughness on wheel 1L only
    bench_loop(scenario, args.iterations, "coasting, 1L only, 0 dB", coasting, [0], 0.0)


if __name__ == "__main__":
    main()

"""Convergence of the wear loop's numerics (issue 14, the loop's CPU; docs/decisions/wear.md).

The study's loop (``benchmarks/wear_loop.py --rail-seeds 1``: trailer car coasting at
300 km/h, wheelset 1 with a random 0 dB polygon in orders 1-40, ISO 3095 rail of seed 1,
incoherent rail wear) once per value of ONE numerical setting, all else equal (same seeds,
same draws), and the loop's outputs compared with those of the reference value:

- levels [dB re 1 µm] of every order 1-40 on the rough wheels 1L, 1R after 10 and after the
  last iteration (max |Δ| over the orders; also over orders 10-30 and over all 8 wheels);
- per-order growth rate of orders 10-30 (least-squares slope of the level over distance,
  mean of 1L and 1R, dB per 1000 km — the benchmark's table): max |Δ| and max |Δ| relative
  to the largest |rate|;
- the dominant orders of every wheel at the end and the distance covered;
- the loop's process CPU (time.process_time of ``advance``).

Settings: ``revolutions`` and ``run_in_revolutions`` (WearLoopConfig), ``grid`` (FASTSIM
cells per semi-axis, a ``run_wear`` option), ``output_rate_hz`` (the engine's output rate =
the wear's sample rate).

``--rail none`` removes the rail irregularity (the wheels' own wear only), ``--rail-length``
runs every value on the same rail (the loop fits a longer rail for more revolutions, which
draws other rail windows for the rail-driven part).

Run:  python benchmarks/wear_loop_convergence.py --vary revolutions=8,10,15,30 [--ref 30]
      [--iterations 50] [--rail 1|none] [--rail-length 125.37] [--out results.npz]
"""

from __future__ import annotations

import argparse
import os
import time

for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core

import numpy as np  # noqa: E402

from wheelpoly_core.sim import RailIrregularity  # noqa: E402
from wheelpoly_core.trainset import car_type  # noqa: E402
from wheelpoly_core.wear.initial import initial_profiles, random_profile  # noqa: E402
from wheelpoly_core.wear.iteration import (  # noqa: E402
    WearLoopConfig,
    advance,
    rail_stock_length,
    start_wear_loop,
)

COAST = {"operating": {"traction_per_motored_wheel": 0.0, "motored_axles": []}}
ORDERS = np.arange(10, 31)


def study_loop(
    n_iterations: int, *, rail_seed: int | None = 1, rail_length: float | None = None, **setting
) -> dict:
    """The study's loop with one setting changed; returns its history and CPU.
    ``rail_seed=None``: no rail irregularity; ``rail_length``: this rail for every setting
    instead of the loop's fitted one (which grows with the revolutions)."""
    car = car_type("trailer")
    sc = car.scenario()
    if rail_length is not None:
        sc = sc.with_overrides({"track.rail_length": float(rail_length)})
        setting.setdefault("fit_rail_length", False)
    wear = dict(COAST)
    cfg_kw = {}
    for k, v in setting.items():
        if k in ("revolutions", "run_in_revolutions"):
            cfg_kw[k] = float(v)
        elif k == "grid":
            wear["grid"] = int(v)
        elif k == "fit_rail_length":
            cfg_kw[k] = bool(v)
        elif k == "output_rate_hz":
            sc = sc.with_overrides({"numerics.output_rate_hz": float(v)})
        else:
            raise SystemExit(f"unknown setting {k}")
    prof = initial_profiles(
        {j: random_profile([0.0] * 40, orders=range(1, 41), seed=100 + j) for j in (0, 1)}
    )
    cfg = WearLoopConfig(n_iterations=n_iterations, seed=1, wear=wear, **cfg_kw)
    rail = (
        RailIrregularity.none()
        if rail_seed is None
        else RailIrregularity.iso3095(rail_stock_length(sc, cfg), seed=rail_seed)
    )
    state = start_wear_loop(prof, scenario=sc, config=cfg, rail_irregularity=rail)
    c0 = time.process_time()
    state = advance(state)
    cpu = time.process_time() - c0
    h = state.history
    lv0 = state.initial_spectrum()["level_db"]
    return {
        "cpu": cpu,
        "level_db": np.concatenate([lv0[None], h["level_db"]]),  # (n + 1, 8, 40)
        "distance_km": np.r_[0.0, h["cumulative_distance_km"]],
        "dominant": h["dominant_order"][-1].astype(int),
        "rail_length": state.scenario.track.rail_length,
    }


def growth_rates(res: dict, upto: int | None = None) -> np.ndarray:
    """Per-order slope [dB/1000 km] of orders 10-30, mean of wheels 1L and 1R, over the
    first ``upto`` iterations (all by default)."""
    n = res["level_db"].shape[0] if upto is None else upto + 1
    d = res["distance_km"][:n] / 1e3
    lv = res["level_db"][:n]
    return np.array(
        [np.mean([np.polyfit(d, lv[:, j, o - 1], 1)[0] for j in (0, 1)]) for o in ORDERS]
    )


def compare(res: dict, ref: dict, at: int) -> dict:
    """Differences of ``res`` from ``ref`` after ``at`` iterations."""
    a, b = res["level_db"][at], ref["level_db"][at]
    ga, gb = growth_rates(res, at), growth_rates(ref, at)
    return {
        "dlevel_rough": float(np.max(np.abs(a[:2] - b[:2]))),
        "dlevel_rough_10_30": float(np.max(np.abs(a[:2, 9:30] - b[:2, 9:30]))),
        "dlevel_all": float(np.max(np.abs(a - b))),
        "dgrowth": float(np.max(np.abs(ga - gb))),
        "dgrowth_rel": float(np.max(np.abs(ga - gb)) / np.max(np.abs(gb))),
        "growth_max": float(np.max(np.abs(gb))),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--vary", required=True, help="setting=v1,v2,... (e.g. revolutions=8,15,30)")
    ap.add_argument("--ref", default=None, help="reference value (default: the last)")
    ap.add_argument("--iterations", type=int, default=50)
    ap.add_argument("--out", default=None, help="save every loop's history to this .npz")
    ap.add_argument("--rail", default="1", help="ISO 3095 rail seed, or 'none'")
    ap.add_argument(
        "--rail-length",
        type=float,
        default=None,
        help="one rail [m] for every value (default: the loop's fitted rail)",
    )
    args = ap.parse_args()
    name, values = args.vary.split("=")
    values = values.split(",")
    ref_v = args.ref or values[-1]
    results = {}
    for v in values:
        rail_seed = None if args.rail == "none" else int(args.rail)
        results[v] = study_loop(
            args.iterations, rail_seed=rail_seed, rail_length=args.rail_length, **{name: v}
        )
        r = results[v]
        print(
            f"{name}={v}: CPU {r['cpu']:.1f} s ({args.iterations} iterations, rail "
            f"{r['rail_length']:g} m, load {os.getloadavg()[0]:.1f}), "
            f"{r['distance_km'][-1]:.0f} km, dominant {r['dominant'].tolist()}",
            flush=True,
        )
    ref = results[ref_v]
    marks = sorted({min(10, args.iterations), args.iterations})
    print(f"\nagainst {name}={ref_v}:")
    print("value   after  |dL| 1L/1R [dB]  (orders 10-30)  all wheels  |d growth| [dB/Mm]  "
          "rel. to max |growth|")  # fmt: skip
    for v in values:
        for at in marks:
            c = compare(results[v], ref, at)
            print(
                f"{v:>6}  {at:5d}  {c['dlevel_rough']:14.4f}  {c['dlevel_rough_10_30']:14.4f}"
                f"  {c['dlevel_all']:10.4f}  {c['dgrowth']:18.4f}  {c['dgrowth_rel']:8.1%}"
                f" (max {c['growth_max']:.3f})"
            )
    print("\nper-order growth [dB/1000 km] over the whole loop, mean of 1L and 1R:")
    print("order " + " ".join(f"{v:>8}" for v in values))
    g = {v: growth_rates(results[v]) for v in values}
    for i, o in enumerate(ORDERS):
        print(f"{o:5d} " + " ".join(f"{g[v][i]:+8.3f}" for v in values))
    if args.out:
        np.savez(
            args.out,
            **{f"{v}__{k}": np.asarray(x) for v, r in results.items() for k, x in r.items()},
        )


if __name__ == "__main__":
    main()

"""Benchmark: the Targets of issue 15 — the forecast's skill at the distance to the 30 dB
order-level alarm against naive baselines, on synthetic histories it has never seen, and its
speed.

Measured in one run (docs/decisions/prognosis_backtest.md):

1. **histories** — ``--per-family`` (20) wheels of each of the six growth families of
   :mod:`wheelpoly_core.prognosis.synthetic` (seeded; not the demo's law), written as history
   CSVs with their ``truth.json`` (``wheelpoly synthetic-histories``) and read back as
   ``wheelpoly backtest --histories`` reads them.
2. **backtest** — :func:`wheelpoly_core.prognosis.skill.backtest_histories` with the
   screening growth source at 300 km/h, the truth from the generating law: once with the first
   3 profiles shown (``--keep-first 3``), once with all of them (``--hide-last 0``).
3. **table** — per forecaster (the product's central crossing and its recommendation, the
   same without its growth shapes (``--physics-only``: the forecast before issue 15, items
   2–3), the line through the last two points, the least-squares line in dB, the exponential in µm):
   median / 90th percentile |error| [km], share late by > 20 % of the remaining distance,
   band coverage (nominal 90 %), share of "not within the horizon" answers that are right,
   wheels closer than the last-two-points line (a null recommendation is judged against the
   distance it states, ``no_alarm_within_km``; the targets' lines also print the judgement
   against the whole horizon); then per family the median signed error
   [% of the remaining distance]; then the targets, met or not.
4. **speed** — one wheel's forecast (``forecast_fleet`` of one history: calibration and
   forecast) warm, best of ``--repeats``, and a fleet of 64 wheels; wall and CPU time (the
   machine is shared: CPU is the steadier figure).
5. **the fleet's own choice** — the service's rule (``POST /fleet/shape-choice``,
   :func:`~wheelpoly_core.prognosis.shape_choice.choose_shape_set`) applied to a *past*
   fleet (other wheels of the same families, seed ``--choice-seed``, measured until one
   profile past the alarm, the truth read from the hidden profiles as the service reads it,
   the first 3 profiles shown); the set it chooses is then scored on the main fleet above —
   out of sample, as an operator would use it on the wheels that come next.
6. with ``--truth-check``: the same wheels measured on until one profile past the alarm, the
   truth read from the hidden profiles (``hidden_truth``: linear interpolation in dB) beside the
   law's: how far the operator's truth is from the exact one.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/forecast_targets.py [--per-family 20]
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from app.cli.backtest import read_truth, write_synthetic_histories  # noqa: E402
from app.cli.forecast import limits_from_settings, read_history  # noqa: E402
from wheelpoly_core import prognosis as fc  # noqa: E402
from wheelpoly_core.prognosis import skill  # noqa: E402
from wheelpoly_core.prognosis import synthetic as sy  # noqa: E402
from wheelpoly_core.prognosis.shape_choice import choose_shape_set  # noqa: E402

#: The risk level of the main table: a 5–95 % band, the nominal 90 % of the target.
RISK = 0.05
#: The service's default risk level (WHEELPOLY_FORECAST_RISK): the recommendation's extra row.
SERVICE_RISK = 0.10
#: Candidates measured alone as well (``--shapes NAME``, ``WHEELPOLY_FORECAST_SHAPES``): the
#: evidence an operator's own backtest gives for choosing the shapes (the default weighs all).
ONE_SHAPE = ("recent", "rm_law")
#: "No worse than" compares medians to this [km]: the resolution at which mileages are
#: recorded and these figures are printed (the `recent` shape and the last-two-points line
#: are the same line on a wheel with one signal order; their medians differ by < 1 m of
#: floating-point rounding, which is a tie, not a loss)
TIE_KM = 1.0
NAMES = {
    "wheelpoly": "`wheelpoly` forecast (central crossing)",
    "wheelpoly_recommended": "`wheelpoly` recommended re-profiling (r = 5 %)",
    "service_recommended": "`wheelpoly` recommended re-profiling (r = 10 %, the default)",
    "physics_central": "`wheelpoly --physics-only` (no growth shapes), central crossing",
    "physics_recommended": "`wheelpoly --physics-only` recommended re-profiling (r = 5 %)",
    "recent_central": "`wheelpoly --shapes recent` (the last two profiles per order), central",
    "recent_recommended": "`wheelpoly --shapes recent` recommended re-profiling (r = 5 %)",
    "rm_law_central": "`wheelpoly --shapes rm_law` (the study's law per order), central",
    "auto_central": "`wheelpoly` with the fleet's own choice (`auto`), central crossing",
    "auto_recommended": "`wheelpoly` with the fleet's own choice, recommendation (r = 5 %)",
    "auto_service_recommended": "`wheelpoly` with the fleet's own choice, recommendation "
    "(r = 10 %, the default)",
    "last_two_points": "line through the last two points",
    "least_squares_db": "least-squares line of the band maximum (dB vs km)",
    "exponential_um": "exponential fit of the amplitude (µm)",
}


def _km(v):
    return "—" if v is None else f"{v:,.0f}".replace(",", " ")


def _pct(v):
    return "—" if v is None else f"{100 * v:.0f} %"


def _folder(tmp: Path, per_family: int, seed: int, past_alarm: bool):
    out = tmp / ("past" if past_alarm else "h")
    wheels = sy.synthetic_wheels(per_family, seed, past_alarm=past_alarm)
    write_synthetic_histories(out, wheels)
    hs = [read_history(p, None) for p in sorted(out.glob("*.csv"))]
    return hs, out / "truth.json"


def _full_horizon(run) -> str:
    """The recommendation's null answers of a backtest *run* judged against its whole horizon
    H rather than the distance each states (``no_alarm_within_km``): how many are right by H,
    and the median distance stated."""
    null = [w for w in run.wheels if w.answers["wheelpoly_recommended"].distance_km is None]
    right = sum(w.truth.distance_km is None or w.truth.distance_km > run.horizon_km
                for w in null)  # fmt: skip
    reach = [w.answers["wheelpoly_recommended"].horizon_km for w in null]
    said = f", each stated to {_km(float(np.median(reach)))} km (median)" if reach else ""
    return f"{right} of {len(null)}{said}"


def _timed(fn, repeats):
    best_w, best_c, out = np.inf, np.inf, None
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        best_w = min(best_w, time.perf_counter() - w0)
        best_c = min(best_c, time.process_time() - c0)
    return best_w, best_c, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--per-family", type=int, default=20)
    ap.add_argument("--seed", type=int, default=20261220)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--speed-kmh", type=float, default=300.0)
    ap.add_argument("--truth-check", action="store_true")
    ap.add_argument(
        "--choice-seed",
        type=int,
        default=None,
        help="seed of the past fleet the shape choice is made on (default seed+1)",
    )
    ap.add_argument("--json", type=Path, help="also write the figures as JSON here")
    ap.add_argument(
        "--growth-csv",
        type=Path,
        help="growth rates order,growth_db_per_1000km (e.g. a car type's `wheelpoly screen "
        "--car trailer` rates) instead of the screening source at --speed-kmh",
    )
    args = ap.parse_args()

    limits = limits_from_settings()
    t0 = time.perf_counter()
    if args.growth_csv is not None:
        from app.cli.forecast import read_growth_csv

        growth = read_growth_csv(args.growth_csv)
    else:
        growth = fc.screening_growth(args.speed_kmh)
        growth(np.arange(1, 41), 0.43)  # the H(f) table, built once
    t_growth = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        hs, truth_path = _folder(Path(tmp), args.per_family, args.seed, False)
        t_hist = time.perf_counter() - t0
        truth = read_truth(truth_path, limits.order_level_alarm_db)
        # the fleet's own choice, made on a past fleet's histories as the service makes it
        t0 = time.perf_counter()
        choice_seed = args.seed + 1 if args.choice_seed is None else args.choice_seed
        past_dir = Path(tmp) / "choice"
        past_dir.mkdir()
        past, _ = _folder(past_dir, args.per_family, choice_seed, True)
        comparison = skill.compare_shapes(past, growth, limits=limits, risk=RISK, keep_first=3)
        choice = choose_shape_set(comparison)
        t_choice = time.perf_counter() - t0
        runs = {}
        for label, split in (("k3", {"keep_first": 3}), ("all", {"hide_last": 0})):
            t0 = time.perf_counter()
            runs[label] = skill.backtest_histories(hs, growth, truth=truth, limits=limits,
                                                   risk=RISK, **split)  # fmt: skip
            runs[label + "_s"] = time.perf_counter() - t0
            runs[label + "_service"] = skill.backtest_histories(
                hs, growth, truth=truth, limits=limits, risk=SERVICE_RISK, **split
            )
            runs[label + "_physics"] = skill.backtest_histories(
                hs, growth, truth=truth, limits=limits, risk=RISK, shapes=False, **split
            )
            for shape in ONE_SHAPE:  # each candidate alone (--shapes NAME)
                runs[f"{label}_{shape}"] = skill.backtest_histories(
                    hs, growth, truth=truth, limits=limits, risk=RISK, shapes=(shape,), **split
                )
            runs[f"{label}_auto"] = skill.backtest_histories(
                hs, growth, truth=truth, limits=limits, risk=RISK, shapes=choice.shapes, **split
            )
            runs[f"{label}_auto_service"] = skill.backtest_histories(
                hs, growth, truth=truth, limits=limits, risk=SERVICE_RISK,
                shapes=choice.shapes, **split,
            )  # fmt: skip
        check = None
        if args.truth_check:
            past, past_truth = _folder(Path(tmp), args.per_family, args.seed, True)
            law = skill.backtest_histories(past, growth, keep_first=3, limits=limits,
                                           truth=read_truth(past_truth, 30.0))  # fmt: skip
            hid = skill.backtest_histories(past, growth, keep_first=3, limits=limits)
            diff = [
                (b.truth.distance_km - a.truth.distance_km) / a.truth.distance_km
                for a, b in zip(law.wheels, hid.wheels, strict=True)
                if a.truth.distance_km and b.truth.distance_km is not None
            ]
            check = {"n": len(diff), "median_abs_pct": 100 * float(np.median(np.abs(diff))),
                     "p90_abs_pct": 100 * float(np.percentile(np.abs(diff), 90)),
                     "median_pct": 100 * float(np.median(diff))}  # fmt: skip

    # speed: one wheel warm, and 64 wheels, from all their profiles
    one = hs[0]
    fc.forecast_fleet([one], growth, limits=limits)  # warm
    w1, c1, _ = _timed(lambda: fc.forecast_fleet([one], growth, limits=limits), args.repeats)
    fleet64 = (hs * (64 // len(hs) + 1))[:64] if len(hs) < 64 else hs[:64]
    fleet64 = [
        fc.WheelHistory(f"{h.key}#{i}", h.mileage_km, h.analyses, h.radius_m, h.measured_at)
        for i, h in enumerate(fleet64)
    ]
    w64, c64, _ = _timed(lambda: fc.forecast_fleet(fleet64, growth, limits=limits),
                         max(1, args.repeats - 1))  # fmt: skip

    k3, al = runs["k3"], runs["all"]
    for run, lbl in ((k3, "k3"), (al, "all")):
        run.forecasters["service_recommended"] = runs[lbl + "_service"].forecasters[
            "wheelpoly_recommended"
        ]
        run.forecasters["physics_central"] = runs[lbl + "_physics"].forecasters["wheelpoly"]
        run.forecasters["physics_recommended"] = runs[lbl + "_physics"].forecasters[
            "wheelpoly_recommended"
        ]
        run.forecasters["auto_service_recommended"] = runs[lbl + "_auto_service"].forecasters[
            "wheelpoly_recommended"
        ]
        for shape in (*ONE_SHAPE, "auto"):
            one_run = runs[f"{lbl}_{shape}"].forecasters
            run.forecasters[f"{shape}_central"] = one_run["wheelpoly"]
            run.forecasters[f"{shape}_recommended"] = one_run["wheelpoly_recommended"]
    n = len(hs)
    print(f"# forecast targets: {n} synthetic histories ({args.per_family} per family, seed "
          f"{args.seed}), alarm {limits.order_level_alarm_db:g} dB, horizon "
          f"{k3.horizon_km:,.0f} km, "
          + (f"growth {args.growth_csv.name}" if args.growth_csv is not None
             else f"screening growth at {args.speed_kmh:g} km/h"))  # fmt: skip
    print(f"# inputs: screening table {t_growth:.1f} s, histories written and read back "
          f"{t_hist:.1f} s; backtests {runs['k3_s']:.1f} s (k = 3) and {runs['all_s']:.1f} s "
          "(all profiles)")  # fmt: skip
    print(f"# the fleet's own choice (the service's rule on {len(past)} past histories, seed "
          f"{choice_seed}, first 3 profiles shown, {t_choice:.0f} s): {choice.spec} — "
          f"{choice.reason}")  # fmt: skip
    print(
        f"# scored: k = 3: {len(k3.wheels)} wheels ({len(k3.skipped)} skipped), all: "
        f"{len(al.wheels)} ({len(al.skipped)} skipped); truth: the generating law\n"
    )
    print(
        "| forecaster | k = 3: median / 90th pct abs error | all profiles | late by > 20 % "
        "(k = 3 / all) | band coverage, nominal 90 % | 'not within the horizon' right | "
        "closer than the last two points | missed / false alarms (k = 3; all) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for key, label in NAMES.items():
        a, b = k3.forecasters[key], al.forecasters[key]
        ca, cb = a.n_compared_with_last_two_points, b.n_compared_with_last_two_points
        closer = ("—" if a.n_closer_than_last_two_points is None else
                  f"{a.n_closer_than_last_two_points} / {b.n_closer_than_last_two_points} of "
                  f"{ca} / {cb}")  # fmt: skip
        cov = "—" if a.coverage is None else f"{_pct(a.coverage)} / {_pct(b.coverage)}"
        print(f"| {label} | {_km(a.median_abs_error_km)} / {_km(a.p90_abs_error_km)} km | "
              f"{_km(b.median_abs_error_km)} / {_km(b.p90_abs_error_km)} km | "
              f"{_pct(a.late_share)} / {_pct(b.late_share)} | {cov} | "
              f"{_pct(a.beyond_correct_share)} / {_pct(b.beyond_correct_share)} "
              f"({a.n_beyond + a.n_missed} / {b.n_beyond + b.n_missed} answers) | {closer} | "
              f"{a.n_missed} / {a.n_false_alarm}; {b.n_missed} / {b.n_false_alarm} |")  # fmt: skip

    print(
        "\ndominant order at the crossing right (k = 3 / all): "
        + ", ".join(
            f"{key} {_pct(k3.forecasters[key].dominant_hit_share)} / "
            f"{_pct(al.forecasters[key].dominant_hit_share)}"
            for key in ("wheelpoly", "last_two_points")
        )
        + " (the baselines: the latest profile's order)"
    )
    print("\nmedian signed error [% of the remaining distance, late > 0], k = 3 / all profiles:")
    print("| family | " + " | ".join(NAMES[k].split(" (")[0] for k in
                                      ("wheelpoly", "last_two_points", "least_squares_db",
                                       "exponential_um")) + " |")  # fmt: skip
    print("|---|---|---|---|---|")
    fam_rows = {}
    for fam in sy.FAMILIES:
        cells = []
        for key in ("wheelpoly", "last_two_points", "least_squares_db", "exponential_um"):
            vals = []
            for run in (k3, al):
                e = [w.answers[key].error_pct for w in run.wheels
                     if w.key.startswith(fam) and w.answers[key].error_pct is not None]  # fmt: skip
                vals.append(None if not e else float(np.median(e)))
            fam_rows.setdefault(fam, {})[key] = vals
            cells.append(" / ".join("—" if v is None else f"{v:+.0f} %" for v in vals))
        print(f"| {fam} | " + " | ".join(cells) + " |")

    p3, l3 = k3.forecasters["wheelpoly"], k3.forecasters["last_two_points"]
    pa, la = al.forecasters["wheelpoly"], al.forecasters["last_two_points"]
    r3, ra = k3.forecasters["wheelpoly_recommended"], al.forecasters["wheelpoly_recommended"]
    s3, sa = k3.forecasters["service_recommended"], al.forecasters["service_recommended"]

    def ok(flag):
        return "met" if flag else "NOT met"

    print("\ntargets:")
    print(
        f"- median |error| with all profiles no worse than the last two points: "
        f"{_km(pa.median_abs_error_km)} vs {_km(la.median_abs_error_km)} km — "
        f"{ok(pa.median_abs_error_km <= la.median_abs_error_km + TIE_KM)}"
    )
    print(
        f"- median |error| with 3 profiles better than the last two points: "
        f"{_km(p3.median_abs_error_km)} vs {_km(l3.median_abs_error_km)} km — "
        f"{ok(p3.median_abs_error_km < l3.median_abs_error_km)}"
    )
    for lbl, x3, xa in (("recommendation, r = 5 %", r3, ra), ("recommendation, r = 10 %", s3, sa),
                        ("central crossing", p3, pa)):  # fmt: skip
        print(
            f"- late by > 20 % on ≤ 10 % of wheels ({lbl}): {_pct(x3.late_share)} (k = 3), "
            f"{_pct(xa.late_share)} (all) — {ok(max(x3.late_share, xa.late_share) <= 0.10)}"
        )
    print(
        f"- band coverage ≥ 80 % (5–95 % band): {_pct(p3.coverage)} (k = 3), "
        f"{_pct(pa.coverage)} (all) — "
        f"{ok(min(p3.coverage, pa.coverage) >= 0.80)}"
    )
    # the product says "no alarm within the horizon" (health reason, plan, CLI) only when its
    # recommendation is null, i.e. when the band's early end is beyond the horizon too; a
    # central estimate beyond the horizon with a finite early end is said as "may be reached
    # from <early end>" (app/services/health.py), so the statement is the recommendation's
    for key, lbl in (("wheelpoly_recommended", "default shapes, r = 5 %"),
                     ("service_recommended", "default shapes, r = 10 %"),
                     ("auto_recommended", "the fleet's own choice, r = 5 %"),
                     ("auto_service_recommended", "the fleet's own choice, r = 10 %"),
                     ("wheelpoly", "default shapes, central crossing (not a statement the "
                                   "product makes; for reference)")):  # fmt: skip
        x3, xa = k3.forecasters[key], al.forecasters[key]
        b3, ba = x3.beyond_correct_share, xa.beyond_correct_share
        suffix = {"service_recommended": "_service", "auto_recommended": "_auto",
                  "auto_service_recommended": "_auto_service"}.get(key, "")  # fmt: skip
        full = "; ".join(_full_horizon(runs[lbl_ + suffix]) for lbl_ in ("k3", "all"))
        print(
            f"- 'not within the horizon' right in ≥ 90 % of such answers ({lbl}): "
            f"{x3.n_beyond} of {x3.n_beyond + x3.n_missed} (k = 3), {xa.n_beyond} of "
            f"{xa.n_beyond + xa.n_missed} (all) — "
            f"{ok(all(v is None or v >= 0.9 for v in (b3, ba)))}"
            + ("" if key == "wheelpoly" else f" [judged against the whole horizon instead: {full}]")
        )
    for shape in (*ONE_SHAPE, "auto"):  # the same targets for a candidate alone
        c3, ca = k3.forecasters[f"{shape}_central"], al.forecasters[f"{shape}_central"]
        q3, qa = k3.forecasters[f"{shape}_recommended"], al.forecasters[f"{shape}_recommended"]
        what = (f"the fleet's own choice ({choice.spec})" if shape == "auto"
                else f"--shapes {shape}")  # fmt: skip
        print(
            f"- with {what}: median |error| {_km(c3.median_abs_error_km)} (k = 3, "
            f"{ok(c3.median_abs_error_km < l3.median_abs_error_km)}) / "
            f"{_km(ca.median_abs_error_km)} km (all, "
            f"{ok(ca.median_abs_error_km <= la.median_abs_error_km + TIE_KM)}); late > 20 % "
            f"(r = 5 %) {_pct(q3.late_share)} / {_pct(qa.late_share)} "
            f"({ok(max(q3.late_share, qa.late_share) <= 0.10)}); coverage {_pct(c3.coverage)} / "
            f"{_pct(ca.coverage)} ({ok(min(c3.coverage, ca.coverage) >= 0.80)})"
        )
    print(f"- one wheel's forecast warm ≤ 0.5 s: {w1:.3f} s wall, {c1:.3f} s CPU — {ok(c1 <= 0.5)}")
    print(f"- a fleet of 64 wheels ≤ 5 s: {w64:.2f} s wall, {c64:.2f} s CPU — {ok(c64 <= 5.0)}")
    if check:
        print(
            f"\ntruth check ({check['n']} wheels measured on past the alarm, k = 3): the "
            f"hidden profiles' interpolated crossing differs from the law's by "
            f"{check['median_abs_pct']:.1f} % of the remaining distance (median |.|; 90th "
            f"pct {check['p90_abs_pct']:.1f} %, median signed {check['median_pct']:+.1f} %)"
        )
    if args.json:
        doc = {"k3": k3.to_dict(wheels=False), "all": al.to_dict(wheels=False),
               "families": fam_rows, "speed": {"one_wall_s": w1, "one_cpu_s": c1,
               "fleet64_wall_s": w64, "fleet64_cpu_s": c64}, "truth_check": check,
               "shape_choice": choice.to_dict()}  # fmt: skip
        args.json.write_text(json.dumps(doc, indent=1))


if __name__ == "__main__":
    main()

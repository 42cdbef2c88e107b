"""Benchmark: analysis of one ~2 880-point wheel profile, against a bare rfft of the same data.

Run:  .venv/bin/python benchmarks/profile_analysis.py [--repeat 200] [--batch 500]

Prints the median time per profile of
- ``numpy.fft.rfft`` of the samples (the floor),
- ``analyze_profile`` (closure, order spectrum, third-octave bands, flat detection),
- ``read_profile`` + ``analyze_profile`` from the device-format bytes (end to end),
and the throughput of a batch of distinct profiles (profiles per second, one core).
Target: ≤ 2 ms per profile for the full analysis.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from wheelpoly_core.analysis import analyze_profile
from wheelpoly_core.defects import haversine_depth_mm, haversine_flat
from wheelpoly_core.formats import read_profile, write_profile_dat
from wheelpoly_core.profiles import make_profile

N = 2880
R_M = N / (2000 * np.pi)


def synthetic(seed: int):
    rng = np.random.default_rng(seed)
    x = np.arange(N, dtype=float)
    th = 2 * np.pi * x / N
    r = 15 * np.cos(th + 0.3) + 47 * np.cos(20 * th + rng.uniform(-3, 3))
    r = r + haversine_flat(x, 50.0, haversine_depth_mm(50.0, 458.4), rng.uniform(0, 2800))
    r = r + rng.normal(0, 1.0, N) + 20.0 * x / N  # closure drift
    return make_profile(x, np.round(r, 1))


def timeit(fn, repeat: int) -> float:
    fn()  # warm-up (imports, caches)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=200)
    ap.add_argument("--batch", type=int, default=500)
    args = ap.parse_args()
    prof = synthetic(0)
    raw = write_profile_dat(prof)
    r = prof.radius_deviation_um
    t_fft = timeit(lambda: np.fft.rfft(r), args.repeat)
    t_ana = timeit(lambda: analyze_profile(prof, radius_m=R_M), args.repeat)
    t_e2e = timeit(lambda: analyze_profile(read_profile(raw), radius_m=R_M), args.repeat)
    batch = [synthetic(s) for s in range(args.batch)]
    each = []
    t0 = time.perf_counter()
    for p in batch:
        t1 = time.perf_counter()
        analyze_profile(p, radius_m=R_M)
        each.append(time.perf_counter() - t1)
    t_batch = time.perf_counter() - t0
    print(f"profile: {N} points at 1 mm, one 50 mm flat, order-20 polygon, closure drift")
    print(f"numpy.fft.rfft (floor)        {t_fft * 1e6:9.1f} µs")
    print(f"analyze_profile               {t_ana * 1e3:9.3f} ms  ({t_ana / t_fft:6.0f} x rfft)")
    print(f"read_profile + analyze (.dat) {t_e2e * 1e3:9.3f} ms  ({t_e2e / t_fft:6.0f} x rfft)")
    print(
        f"batch of {args.batch} distinct profiles: {args.batch / t_batch:8.0f} profiles/s "
        f"(mean {t_batch / args.batch * 1e3:.3f} ms, median {statistics.median(each) * 1e3:.3f} ms,"
        f" 90th percentile {np.percentile(each, 90) * 1e3:.3f} ms)"
    )
    print(f"load average while measuring: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print(f"target ≤ 2 ms per profile (analysis): {'met' if t_ana <= 2e-3 else 'NOT met'}")


if __name__ == "__main__":
    main()

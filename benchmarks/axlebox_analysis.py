"""Benchmark: full axle-box analysis of a 200 s record at 5 kHz against scipy.signal.welch alone.

Prints the minimum and median wall time of each over interleaved repeats, measured in the
same run on the same record (1 000 000 samples, 300 km/h constant speed given as a speed
channel, polygon orders 1, 20 and 40 plus noise), and their ratio.  Target: full analysis
≤ 3 × welch.  ``--ramp`` uses a 200 → 300 km/h ramp instead.

    .venv/bin/python benchmarks/axlebox_analysis.py [--repeats 15] [--ramp]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from scipy import signal

from wheelpoly_core.axlebox import AxleboxRecording, analyze_recording

FS = 5000.0
DURATION_S = 200.0
RADIUS_M = 0.43


def make_record(ramp: bool) -> AxleboxRecording:
    n = int(DURATION_S * FS)
    t = np.arange(n) / FS
    v = np.linspace(200.0, 300.0, n) if ramp else np.full(n, 300.0)
    s = np.cumsum(v / 3.6) / FS
    theta = s / (2 * math.pi * RADIUS_M)
    rng = np.random.default_rng(0)
    a_g = (
        0.5 * np.sin(2 * np.pi * theta)
        + 8.0 * np.sin(2 * np.pi * 20 * theta)
        + 2.0 * np.sin(2 * np.pi * 40 * theta)
        + rng.normal(0, 3.0, n)
    )
    return AxleboxRecording(a_g * 9.80665, FS, speed_kmh=v, unit="g", time_s=t)


def interleaved_times(fns, repeats: int) -> list[np.ndarray]:
    """Wall times of each function, run alternately so that load from other processes on a
    shared machine hits both alike."""
    times = [[] for _ in fns]
    for _ in range(repeats):
        for k, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t0)
    return [np.asarray(t) for t in times]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--ramp", action="store_true", help="speed ramp 200→300 km/h")
    args = ap.parse_args()
    rec = make_record(args.ramp)
    x = rec.in_unit("g")
    nperseg = int(2.0 * FS)

    def welch_only():
        signal.welch(x, FS, window="hann", nperseg=nperseg, noverlap=nperseg // 2)

    def full():
        analyze_recording(rec, radius_m=RADIUS_M, window_s=2.0)

    welch_only()
    full()  # warm-up (imports, FFT plans)
    tw, tf = interleaved_times([welch_only, full], args.repeats)
    d = analyze_recording(rec, radius_m=RADIUS_M).to_dict()
    print(f"record: {rec.n_samples} samples, {DURATION_S:g} s at {FS:g} Hz, "
          f"{'ramp 200→300' if args.ramp else 'constant 300'} km/h")  # fmt: skip
    print(f"{'':25s}   min [ms]  median [ms]  (of {args.repeats}, interleaved)")
    print(f"scipy.signal.welch alone : {tw.min() * 1e3:8.1f}  {np.median(tw) * 1e3:10.1f}")
    print(f"full analyze_recording   : {tf.min() * 1e3:8.1f}  {np.median(tf) * 1e3:10.1f}")
    r_min, r_med = tf.min() / tw.min(), np.median(tf) / np.median(tw)
    print(f"ratio full / welch       : {r_min:8.2f}  {r_med:10.2f}   (target ≤ 3)")
    top = d["order_peaks"][0] if d["order_peaks"] else None
    print(f"check: moving-RMS mean {d['moving_rms']['mean']:.3f} g, "
          f"top order peak {top['order']:.3f} at {top['level']:.3f} g" if top else "")  # fmt: skip


if __name__ == "__main__":
    main()

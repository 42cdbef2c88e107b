"""Regenerate the synthetic profile fixtures of this folder (run from the repository root):

    .venv/bin/python tests/data/profiles/make_fixtures.py

Every fixture is synthetic (no measured data): known harmonics, a haversine flat of known
length and depth, and a little seeded noise, written with wheelpoly's own writers in the
device format (and CSV/JSON).  The tests read the numbers below from ``FIXTURES`` rather than
from the files, so the files can be regenerated at any time.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wheelpoly_core.defects import haversine_depth_mm, haversine_flat
from wheelpoly_core.formats import write_profile_csv, write_profile_dat, write_profile_json
from wheelpoly_core.profiles import make_profile

HERE = Path(__file__).resolve().parent
RADIUS_MM = 458.4
N = 2880  # 1 mm spacing: C = 2880 mm ≈ 2π·458.4 mm

#: name -> (harmonics {order: (amplitude µm, phase rad)}, flat (start mm, length mm) or None,
#:          number of samples, noise rms µm)
FIXTURES = {
    "polygon_o20_flat": ({1: (15.0, 0.4), 3: (6.0, 1.0), 20: (47.0, -0.7)}, (1200.0, 50.0), N, 0.3),
    "smooth_reprofiled": ({1: (8.0, 0.1), 3: (4.0, 2.0), 7: (1.5, 0.5)}, None, N, 0.3),
    "partial_80pct": ({1: (15.0, 0.4), 20: (30.0, 0.0)}, None, 2304, 0.3),
}


def synth(name: str) -> tuple[np.ndarray, np.ndarray]:
    """Positions [mm] and radius deviation [µm] of fixture *name* (before rounding)."""
    harmonics, flat, n, noise = FIXTURES[name]
    x = np.arange(n, dtype=float)
    theta = 2 * np.pi * x / N
    r = sum(a * np.cos(k * theta + ph) for k, (a, ph) in harmonics.items())
    if flat is not None:
        start, length = flat
        r = r + haversine_flat(x, length, haversine_depth_mm(length, RADIUS_MM), start)
    r = r + np.random.default_rng(7).normal(0.0, noise, n)
    return x, r


def main() -> None:
    meta = {
        "vehicle": "SYN-01",
        "wheelset": "2",
        "measured_at": "2026-12-01T08:30:00",
        "base_distance_mm": 70.0,
        "trace_offset_mm": 0.0,
        "project_comment": "synthetic fixture",
    }
    for name in FIXTURES:
        x, r = synth(name)
        prof = make_profile(x, np.round(r, 1), metadata=meta)
        (HERE / f"{name}.dat").write_bytes(write_profile_dat(prof))
    # CSV and JSON at 4 mm spacing (720 points) to keep them small
    x, r = synth("smooth_reprofiled")
    x, r = x[::4], np.round(r[::4], 1)
    two = make_profile(x, np.vstack([r, 2.0 * r]), metadata=meta, track_mm=[-10.0, 10.0])
    (HERE / "two_tracks.csv").write_bytes(write_profile_csv(two))
    (HERE / "smooth_reprofiled.json").write_bytes(
        write_profile_json(make_profile(x, r, metadata=meta))
    )


if __name__ == "__main__":
    main()

"""Benchmark: H(f) over 1-2000 Hz at 1 Hz (2000 frequencies) with the frequency model, beside a
naive dense solve of the same linearised vehicle/track system.

Fast path: :func:`wheelpoly_core.sim.frequency.contact_force_frf` (32.5 m rail section, pad
forces eliminated from the modal rail, bay average over 8 contact positions, complex modes
of the vehicle).  Baseline, measured in the same run: the time-domain engine's dense
100 m track matrices (both rails, pads, slab; ~1500 DOF) coupled to the vehicle matrices by
the 8 linearised Hertz springs, one dense complex solve per frequency for ONE contact
position, timed on a few frequencies and extrapolated to 2000 (the bay average would
multiply it by 8).  Prints wall and CPU time (the machine is shared; CPU time is the
steadier figure), best of ``--repeats``.  Target: fast path ≤ 1 s.

    .venv/bin/python benchmarks/sim_frequency.py [--repeats 5] [--dense-frequencies 4]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from wheelpoly_core.sim import Scenario
from wheelpoly_core.sim.contact import hertz_constant, hertz_stiffness
from wheelpoly_core.sim.frequency import contact_force_frf, frequency_grid
from wheelpoly_core.sim.track import track_matrices
from wheelpoly_core.sim.vehicle import vehicle_matrices


def dense_system(sc: Scenario):
    """Dense K, C, M of track + vehicle + contact springs, and the roughness load vectors."""
    tm = track_matrices(sc.track)
    vm = vehicle_matrices(sc.vehicle, sc.wheelset)
    p0 = float(vm.static_wheel_loads[0])
    kh = hertz_stiffness(p0, hertz_constant(sc.wheelset.wheel_radius, sc.contact))
    nt, nv = tm.size, vm.size
    x_lead = 0.5 * sc.track.rail_length
    g = np.array(
        [tm.contact_row(x_lead + vm.wheel_x_offsets[j // 2], j % 2) for j in range(8)]
    )  # (8, nt) rail deflection under wheel j
    b = vm.B_contact  # (8, nv)
    n = nt + nv
    k = np.zeros((n, n))
    c = np.zeros((n, n))
    m = np.zeros(n)
    k[:nt, :nt], c[:nt, :nt], m[:nt] = tm.K, tm.C, 1.0
    k[nt:, nt:], c[nt:, nt:], m[nt:] = vm.K, vm.C, vm.mass
    # contact springs: P = k_H (B x − G u + r); wheel gets −Bᵀ P, rail gets +Gᵀ P
    e = np.hstack([-g, b])  # (8, n): e @ [u; x] = Bx − Gu
    # moving k_H (e y + r) to the left: K += k_H eᵀe, generalised load −k_H eᵀ r
    k += kh * e.T @ e
    return k, c, m, e, kh, -kh * e.T


def dense_frf(sc: Scenario, f: np.ndarray) -> np.ndarray:
    k, c, m, e, kh, load = dense_system(sc)
    r = np.array([1, 1, 1, 1, 0, 0, 0, 0], dtype=float)
    out = np.empty(f.size, dtype=complex)
    for i, fi in enumerate(f):
        w = 2 * np.pi * fi
        dyn = k - w**2 * np.diag(m) + 1j * w * c
        z = np.linalg.solve(dyn, load @ r)
        out[i] = kh * (e[0] @ z + r[0])
    return out


def best(fn, repeats: int) -> tuple[float, float, object]:
    walls, cpus, res = [], [], None
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        res = fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return min(walls), min(cpus), res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--dense-frequencies", type=int, default=4)
    args = ap.parse_args()
    sc = Scenario()
    f = frequency_grid(1.0, 2000.0, 1.0)
    contact_force_frf(sc, f[:10])  # warm caches / imports
    wall, cpu, frf = best(lambda: contact_force_frf(sc, f), args.repeats)
    print(f"fast H(f), {f.size} frequencies, 8-position bay average:")
    print(f"  wall {wall:.3f} s   cpu {cpu:.3f} s   (target <= 1 s)")
    print(f"  rail section {frf.rail_length_m:g} m, {frf.n_rail_modes} rail modes, "
          f"{frf.n_wheelset_modes} wheelset modes per wheelset")  # fmt: skip
    print("  peaks of |H| (leading wheel): " + ", ".join(
        f"{p['frequency_hz']:.0f} Hz {p['magnitude_kn_per_mm']:.0f} kN/mm" for p in frf.peaks()
    ))  # fmt: skip

    mwall, mcpu, _ = best(lambda: contact_force_frf(sc, f, speed_kmh=300.0), args.repeats)
    print(f"  with the 300 km/h moving-load correction: wall {mwall:.3f} s   cpu {mcpu:.3f} s")

    t0 = time.perf_counter()
    k, *_ = dense_system(sc)
    build = time.perf_counter() - t0
    fd = np.linspace(100.0, 1900.0, args.dense_frequencies)
    dwall, dcpu, hd = best(lambda: dense_frf(sc, fd), 1)
    per_w, per_c = dwall / fd.size, dcpu / fd.size
    print(f"naive dense solve, 100 m rails, {k.shape[0]} DOF, one contact position:")
    print(f"  build {build:.2f} s; {per_w * 1e3:.0f} ms wall / {per_c * 1e3:.0f} ms cpu per "
          f"frequency -> {per_w * f.size:.0f} s wall / {per_c * f.size:.0f} s cpu for "
          f"{f.size} (x8 = {8 * per_w * f.size:.0f} s wall for the bay average)")  # fmt: skip
    print(f"  speed-up (one position, wall): {per_w * f.size / wall:.0f}x; "
          f"vs the 8-position dense equivalent: {8 * per_w * f.size / wall:.0f}x")  # fmt: skip
    fast_at = np.abs(frf.H[np.searchsorted(f, fd), 0]) * 1e-6
    print("  |H| dense (one position, 100 m) vs fast (bay average) [kN/mm]: " + ", ".join(
        f"{a:.0f}/{b:.0f} @ {x:.0f} Hz" for a, b, x in zip(np.abs(hd) * 1e-6, fast_at, fd,
                                                            strict=True)
    ))  # fmt: skip


if __name__ == "__main__":
    main()

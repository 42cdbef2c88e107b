"""Benchmark of the time-domain engine (issue 5).

One 15-revolution run at 300 km/h: both rails 70 m (≥ 60 m; the car spans 20 m and rolls
40.5 m, with 4 m end margins), rail modes by the 3 kHz rule, four flexible wheelsets, slab
on CAM, Δt = 2e-5 s, order-20 roughness of 0.05 mm on the leading wheelset.  Prints the
wall time of the compiled kernel (compilation and statics excluded, reported separately),
simulated seconds per wall second, and the plain-numpy kernel on the same configuration in
the same run: the numpy kernel runs only ``NUMPY_STEPS`` steps and its time is extrapolated
linearly to the full step count (the per-step cost is constant).

Run:  python benchmarks/sim_engine.py   (targets: ≤ 1.0 s per run, ≥ 20x numpy)
"""

from __future__ import annotations

import os
import time

for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core for the numpy reference too

import numpy as np  # noqa: E402

from wheelpoly_core.sim import Scenario, harmonic, wheel_roughness  # noqa: E402
from wheelpoly_core.sim.integrate import (  # noqa: E402
    build_system,
    initial_state,
    run_compiled,
    run_numpy,
)

NUMPY_STEPS = 1500
REPEATS = 3


def main() -> None:
    scenario = Scenario().with_overrides({"track.rail_length": 70.0})
    r = harmonic(20, 5e-5)
    rough = wheel_roughness({"1L": r, "1R": r})
    t0 = time.perf_counter()
    system = build_system(scenario, speed_kmh=300.0, revolutions=15, roughness=rough)
    x0, v0, _ = initial_state(system)
    t_setup = time.perf_counter() - t0
    t0 = time.perf_counter()
    run_compiled(system, x0.copy(), v0.copy(), n_steps=1)  # compile or load from cache
    t_compile = time.perf_counter() - t0
    walls, cpus = [], []
    for _ in range(REPEATS):
        c0 = time.process_time()
        outs, wall = run_compiled(system, x0.copy(), v0.copy())
        cpus.append(time.process_time() - c0)
        walls.append(wall)
    wall = min(walls)
    sim_t = system.n_steps * scenario.numerics.dt
    t0, c0 = time.perf_counter(), time.process_time()
    run_numpy(system, x0.copy(), v0.copy(), NUMPY_STEPS)
    t_np = (time.perf_counter() - t0) * system.n_steps / NUMPY_STEPS
    c_np = (time.process_time() - c0) * system.n_steps / NUMPY_STEPS
    tr = system.track
    print("time-domain engine benchmark (one core, no parallel kernels)")
    print(
        f"  configuration: rail {scenario.track.rail_length:g} m x 2, {tr.n_modes} modes/rail "
        f"(highest bending {tr.rail.bending_frequencies_hz[-1]:.1f} Hz), {tr.pad_x.size} pads/rail,"
        f" {tr.slab.n_segments} slabs x {tr.slab.n_modes} modes, "
        f"{system.vehicle.n_wheelset_modes} bending modes/wheelset, {system.size} DOFs"
    )
    print(f"  steps: {system.n_steps} x dt {scenario.numerics.dt:g} s = {sim_t:.4f} s simulated")
    print(f"  setup (matrices + statics): {t_setup:.2f} s; compile/cache load: {t_compile:.2f} s")
    print(
        f"  numba kernel: {wall:.3f} s per 15-revolution run (best of {REPEATS}: "
        + ", ".join(f"{w:.3f}" for w in walls)
        + f"), {sim_t / wall:.3f} simulated s per wall s"
    )
    print(
        f"  numpy kernel: {t_np:.2f} s per run (extrapolated from {NUMPY_STEPS} steps), "
        f"{sim_t / t_np:.4f} simulated s per wall s"
    )
    print(
        f"  CPU time (process_time; the machine is shared): numba {min(cpus):.3f} s, "
        f"numpy {c_np:.2f} s"
    )
    print(
        f"  speed-up numba/numpy: {t_np / wall:.1f}x wall, {c_np / min(cpus):.1f}x CPU   "
        "(targets: <= 1.0 s, >= 20x)"
    )
    print(f"  load average at the end: {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    print(f"  peak contact force 1L: {np.max(outs['p_max']) / 1e3:.1f} kN")


if __name__ == "__main__":
    main()

"""Incoherent rail-driven wear in the loop (issue 14, item 5; docs/decisions/growth.md).

The wear a rail irregularity imprints on a wheel is scaled by sqrt(D/L), the wheel-driven
part by D/L; the round-wheel reference of an iteration comes from a library of round-wheel
runs turned to the iteration's wheel angles.
"""

from __future__ import annotations

import numpy as np
import pytest

from wheelpoly_core.sim import RailIrregularity, Scenario, WheelRoughness
from wheelpoly_core.wear.initial import initial_profiles, random_profile
from wheelpoly_core.wear.iteration import (
    WearLoopConfig,
    _rail_window,
    advance,
    fitted_rail,
    profile_spectrum,
    rail_library_entry,
    round_wheel_wear,
    start_wear_loop,
    state_from_bytes,
    state_to_bytes,
    turned,
)
from wheelpoly_core.wear.run import run_wear, simulate_run

COAST = {"operating": {"traction_per_motored_wheel": 0.0}}


def _rail(seed: int, config: WearLoopConfig) -> RailIrregularity:
    length = fitted_rail(Scenario(), config).track.effective_rail_length
    return RailIrregularity.iso3095(4 * length, seed=seed)


def test_turned_is_an_exact_shift():
    # a pattern of whole orders turned by θ₀ equals the pattern evaluated at θ − θ₀
    theta = 2 * np.pi * np.arange(3600) / 3600
    d = np.vstack([np.cos(5 * theta + 0.3) + 0.2 * np.sin(17 * theta)] * 8)
    ang = np.linspace(0.1, 6.0, 8)
    got = turned(d, ang)
    ref = np.vstack([np.cos(5 * (theta - a) + 0.3) + 0.2 * np.sin(17 * (theta - a)) for a in ang])
    np.testing.assert_allclose(got, ref, atol=1e-12)


@pytest.mark.slow
def test_library_round_wheel_wear_turned_equals_the_direct_run():
    # A round wheel's dynamics does not depend on its angle: the library run at angle 0,
    # turned to the iteration's angles, is the round-wheel run of the iteration's draws.
    # Measured: orders 1-40 differ by 5e-5 of the largest order amplitude of the pattern
    # (the grid distribution is not exactly shift-invariant); tolerance 1e-3.
    cfg = WearLoopConfig(n_iterations=1, rail_library=2)
    st = start_wear_loop(np.zeros((8, 3600)), config=cfg, rail_irregularity=_rail(3, cfg))
    entry = rail_library_entry(cfg, st.scenario, 1, 1)
    w0 = round_wheel_wear(st, 1, entry["window"], entry["start_offset_m"])
    ang = np.repeat([0.3, 2.0, 4.1, 5.5], 2)
    irr = _rail_window(
        st.rail_irregularity, st.scenario.track.effective_rail_length, entry["window"]
    )
    res = simulate_run(st.scenario, WheelRoughness(np.zeros((8, 3600)), ang), speed_kmh=300.0,
                       revolutions=cfg.revolutions + cfg.run_in_revolutions,
                       start_offset_m=entry["start_offset_m"],
                       rail_irregularity=irr)  # fmt: skip
    direct = run_wear(res, st.scenario, revolutions=round(cfg.revolutions),
                      run_in_revolutions=cfg.run_in_revolutions).depth  # fmt: skip
    r = st.radius
    pattern = profile_spectrum(direct - direct.mean(axis=1, keepdims=True), r)["amplitude_um"]
    diff = profile_spectrum(direct - turned(w0, ang), r)["amplitude_um"]
    assert pattern.max() > 0
    assert diff.max() < 1e-3 * pattern.max()


@pytest.mark.slow
def test_the_rail_seed_does_not_decide_the_loop():
    # Wheelset 1 with a seeded random polygon (0 dB in orders 1-40), coasting, ISO 3095 rail
    # from three seeds, two iterations.  Incoherent: the levels of the rough wheels differ
    # between the seeds by < 0.05 dB in every order 10-30 (measured 2.7e-3 dB; coherent, as
    # before issue 14: 0.17 dB) and their dominant orders are the same (coherent: 24/23/28
    # and 28/18/10).  The round wheels of bogie 2 wear a rail-driven pattern ~sqrt(13 600) ≈
    # 117x smaller (41 dB) than the coherent loop's: measured 0.0097 against 0.43 µm
    # peak-to-peak, asserted ≥ 30x.  (Wheelset 2 carries ~0.5 µm in both modes: the polygon
    # of wheelset 1 imprinted through the rail — the inter-wheelset coupling, applied
    # coherently within an iteration; docs/decisions/growth.md, section 2.)
    orders = np.arange(1, 41)
    prof = initial_profiles(
        {
            "1L": random_profile(np.zeros(40), orders=orders, seed=4),
            "1R": random_profile(np.zeros(40), orders=orders, seed=5),
        }
    )
    levels, dominant, round_ptp = [], [], {}
    for mode in ("incoherent", "coherent"):
        for seed in (1, 2, 3) if mode == "incoherent" else (1,):
            cfg = WearLoopConfig(n_iterations=2, rail_library=1, wear=COAST, rail_wear=mode)
            st = advance(start_wear_loop(prof, config=cfg, rail_irregularity=_rail(seed, cfg)))
            if mode == "incoherent":
                levels.append(st.history["level_db"][-1, :2, 9:30])
                dominant.append(st.history["dominant_order"][-1, :2].tolist())
            round_ptp.setdefault(mode, []).append(st.history["peak_to_peak_um"][-1, 4:].max())
            if mode == "incoherent" and seed == 1:
                # save/resume of the incoherent loop is bitwise
                half = advance(
                    start_wear_loop(prof, config=cfg, rail_irregularity=_rail(seed, cfg)), 1
                )
                again = advance(state_from_bytes(state_to_bytes(half)))
                np.testing.assert_array_equal(again.profile, st.profile)
                assert np.all(st.history["rail_wear_ptp_um"] > 0)
    spread = np.ptp(np.array(levels), axis=0)
    assert spread.max() < 0.05, spread.max()
    assert dominant[0] == dominant[1] == dominant[2]
    assert round_ptp["coherent"][0] > 30 * max(round_ptp["incoherent"])

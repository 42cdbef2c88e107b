"""Slow, obvious reference computations for the simulation tests (independent of the
engine's modal formulation)."""

from __future__ import annotations

import itertools
import math

import numpy as np


def ss_timoshenko_frequencies_hz(k: int, track) -> tuple[float, float]:
    """Both frequencies of the k-th mode of a simply supported Timoshenko beam: the roots
    of det([[κGA a² − mω², −κGA a], [−κGA a, κGA + EI a² − ρIω²]]) = 0 found with
    numpy.roots on the quadratic in ω²."""
    t = track
    a = k * math.pi / t.rail_length
    kga = t.rail_shear_coefficient * t.rail_shear_modulus * t.rail_area
    ei = t.rail_youngs_modulus * t.rail_inertia
    m, ri = t.rail_mass_per_length, t.rail_density * t.rail_inertia
    # (kga a² − m λ)(kga + ei a² − ri λ) − (kga a)² = 0
    c2 = m * ri
    c1 = -(kga * a**2 * ri + m * (kga + ei * a**2))
    c0 = kga * a**2 * (kga + ei * a**2) - (kga * a) ** 2
    lam = np.sort(np.roots([c2, c1, c0]).real)
    return tuple(float(math.sqrt(v) / (2 * math.pi)) for v in lam)


def timoshenko_static_fe(track, loads: dict[float, float], n_per_bay: int = 8):
    """Static deflection of the simply supported Timoshenko rail on discrete pad springs
    (rigid slab) under point loads {x: P}, by exact two-node Timoshenko beam elements
    (Przemieniecki's stiffness with Φ = 12EI/(κGA h²)), pads and loads on nodes.

    Returns (x_nodes, w_nodes)."""
    t = track
    d = t.sleeper_spacing
    h_target = d / n_per_bay
    stations = {0.0, t.rail_length}
    x0 = t.pad_x0
    pads = []
    x = x0
    while x < t.rail_length - 1e-9:
        pads.append(x)
        x += d
    stations.update(pads)
    stations.update(loads)
    st = np.array(sorted(stations))
    nodes = [st[0]]
    for a, b in itertools.pairwise(st):
        n = max(1, math.ceil((b - a) / h_target - 1e-9))
        nodes.extend(a + (b - a) * np.arange(1, n + 1) / n)
    xn = np.array(nodes)
    nn = xn.size
    kg = np.zeros((2 * nn, 2 * nn))
    ei = t.rail_youngs_modulus * t.rail_inertia
    kga = t.rail_shear_coefficient * t.rail_shear_modulus * t.rail_area
    for e in range(nn - 1):
        h = xn[e + 1] - xn[e]
        phi = 12 * ei / (kga * h * h)
        c = ei / (h**3 * (1 + phi))
        ke = c * np.array(
            [
                [12, 6 * h, -12, 6 * h],
                [6 * h, (4 + phi) * h * h, -6 * h, (2 - phi) * h * h],
                [-12, -6 * h, 12, -6 * h],
                [6 * h, (2 - phi) * h * h, -6 * h, (4 + phi) * h * h],
            ]
        )
        idx = [2 * e, 2 * e + 1, 2 * e + 2, 2 * e + 3]
        kg[np.ix_(idx, idx)] += ke
    f = np.zeros(2 * nn)
    for xp in pads:
        i = int(np.argmin(np.abs(xn - xp)))
        kg[2 * i, 2 * i] += t.pad_stiffness
    for xl, p in loads.items():
        i = int(np.argmin(np.abs(xn - xl)))
        f[2 * i] += p
    free = [i for i in range(2 * nn) if i not in (0, 2 * (nn - 1))]  # w = 0 at both ends
    w = np.zeros(2 * nn)
    w[free] = np.linalg.solve(kg[np.ix_(free, free)], f[free])
    return xn, w[0::2]


def free_free_first_bending_hz(length, width, thickness, youngs, density) -> float:
    """f₁ = (4.730²/(2π ℓ²))·sqrt(EI/(ρA)) of a free-free uniform beam."""
    ei = youngs * width * thickness**3 / 12
    rho_a = density * width * thickness
    return 4.730040744862704**2 / (2 * math.pi * length**2) * math.sqrt(ei / rho_a)


def two_mass_p2_hz(unsprung_mass, track, contact_stiffness) -> float:
    """P2 estimate: unsprung mass plus the Rayleigh-equivalent rail mass 3m/(2β) of the
    Winkler static shape, on the Winkler track stiffness 2k/β in series with the contact."""
    k = track.pad_stiffness / track.sleeper_spacing
    beta = (k / (4 * track.rail_youngs_modulus * track.rail_inertia)) ** 0.25
    k_track = 2 * k / beta
    k_eff = 1 / (1 / k_track + 1 / contact_stiffness)
    m_rail = 3 * track.rail_mass_per_length / (2 * beta)
    return math.sqrt(k_eff / (unsprung_mass + m_rail)) / (2 * math.pi)

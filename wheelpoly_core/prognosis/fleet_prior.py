"""The fleet prior of the growth multiplier: the random-effects distribution of the wheels' own
multipliers, N(μ, τ² + var μ), by the DerSimonian–Laird moment estimator.

The pooling it serves (a wheel's multiplier as the normal posterior with this prior) is stated
in :mod:`~wheelpoly_core.prognosis.calibration` ("Fleet prior and pooling"), which re-exports
both names; kept apart so that the calibration module stays one concern.

.. [1] DerSimonian R., Laird N. (1986), Meta-analysis in clinical trials. Controlled Clinical
   Trials 7, 177–188.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from wheelpoly_core.errors import InsufficientData

__all__ = ["FleetPrior", "fleet_prior"]


@dataclass(frozen=True)
class FleetPrior:
    """Random-effects distribution of the multiplier over a fleet (module docstring).

    Attributes
    ----------
    mean : float
        μ.
    mean_stderr : float
        √var(μ).
    tau : float
        Between-wheel standard deviation τ.
    n_wheels : int
        Wheels with an own fit that entered.
    noise_um, noise_db : float
        Median σ_a [µm] and σ_r [dB] of those wheels.
    """

    mean: float
    mean_stderr: float
    tau: float
    n_wheels: int
    noise_um: float
    noise_db: float

    @property
    def sd(self) -> float:
        """Prior standard deviation √(τ² + var μ) of a new wheel's multiplier."""
        return math.sqrt(self.tau**2 + self.mean_stderr**2)

    def to_dict(self) -> dict[str, Any]:
        return {
            "mean": self.mean,
            "mean_stderr": self.mean_stderr,
            "tau": self.tau,
            "sd": self.sd,
            "n_wheels": self.n_wheels,
            "noise_um": self.noise_um,
            "noise_db": self.noise_db,
            "method": "DerSimonian-Laird random effects",
        }


def fleet_prior(fits: Sequence[Any]) -> FleetPrior:
    """Fleet prior N(μ, τ² + var μ) from the own fits of ≥ 2 wheels (DerSimonian–Laird):
    *fits* the wheels' :class:`~wheelpoly_core.prognosis.calibration.WheelFit` (their
    ``multiplier``, ``stderr``, ``noise_um`` and ``noise_db``).

    Raises
    ------
    InsufficientData
        Fewer than 2 usable fits.
    """
    fits = [f for f in fits if math.isfinite(f.multiplier) and f.stderr > 0]
    if len(fits) < 2:
        raise InsufficientData(
            f"{len(fits)} wheel fit(s); a fleet prior needs at least 2", field="fleet"
        )
    m = np.array([f.multiplier for f in fits])
    s2 = np.array([f.stderr for f in fits]) ** 2
    w = 1.0 / s2
    m_fe = float((w * m).sum() / w.sum())
    q = float((w * (m - m_fe) ** 2).sum())
    c = float(w.sum() - (w**2).sum() / w.sum())
    tau2 = max(0.0, (q - (len(fits) - 1)) / c) if c > 0 else 0.0
    wr = 1.0 / (s2 + tau2)
    mu = float((wr * m).sum() / wr.sum())
    return FleetPrior(
        mean=mu,
        mean_stderr=math.sqrt(1.0 / wr.sum()),
        tau=math.sqrt(tau2),
        n_wheels=len(fits),
        noise_um=float(np.median([f.noise_um for f in fits])),
        noise_db=float(np.median([f.noise_db for f in fits])),
    )

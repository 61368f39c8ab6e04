"""How robust a design is to mount-rate tolerances: the share of rate corners and samples meeting the constraints.

:func:`robustness` evaluates a design with every mount rate off by +- a
percentage, over the corners (all 2^n for few rates, else a seeded sample)
and a seeded Monte Carlo sample, each batch one kernel call.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from engsim.errors import OptionError
from engsim.model.arrays import SystemArrays
from engsim.model.system import EngineSystem
from engsim.parameters.variables import is_number
from engsim.studies.optimize.problem import DesignProblem, rate_corners
from engsim.studies.optimize.spec import MAX_ALL_CORNERS_RATES

__all__ = ["Robustness", "robustness", "TOLERANCE_CORNER_SAMPLE", "TOLERANCE_MONTE_CARLO"]

#: Rate corners drawn by a rate tolerance beyond MAX_ALL_CORNERS_RATES rates, and its Monte Carlo sample.
TOLERANCE_CORNER_SAMPLE = 4096
TOLERANCE_MONTE_CARLO = 1000


@dataclass(frozen=True)
class Robustness:
    """Share of the rate-tolerance corners and of a Monte Carlo sample that meet every constraint."""

    tolerance_percent: float
    corners: int
    all_corners: bool
    corners_meeting: int
    monte_carlo: int
    monte_carlo_meeting: int

    @property
    def corner_share(self) -> float:
        return self.corners_meeting / self.corners if self.corners else float("nan")

    @property
    def monte_carlo_share(self) -> float:
        return self.monte_carlo_meeting / self.monte_carlo if self.monte_carlo else float("nan")

    def to_dict(self) -> dict:
        return {"tolerance_percent": self.tolerance_percent, "corners": self.corners,
                "all_corners": self.all_corners, "corners_meeting_constraints": self.corners_meeting,
                "corner_share": self.corner_share, "monte_carlo": self.monte_carlo,
                "monte_carlo_meeting_constraints": self.monte_carlo_meeting,
                "monte_carlo_share": self.monte_carlo_share}


def robustness(system: EngineSystem, spec, design: EngineSystem, tolerance_percent: float, *,
               seed: int = 0, samples: int = TOLERANCE_MONTE_CARLO) -> Robustness:
    """Evaluate ``design`` with every mount rate off by +-``tolerance_percent``: over the corners
    (all 2^n for n <= MAX_ALL_CORNERS_RATES rates, else a seeded sample of TOLERANCE_CORNER_SAMPLE)
    and a seeded uniform Monte Carlo sample of ``samples``; the share meeting every constraint."""
    if not (is_number(tolerance_percent) and 0 < tolerance_percent < 100):
        raise OptionError(f"rate tolerance must be a percentage in (0, 100), got {tolerance_percent!r}")
    if not (isinstance(samples, int) and not isinstance(samples, bool) and samples >= 0):
        raise OptionError(f"samples must be an integer >= 0, got {samples!r}")
    problem = DesignProblem(system, spec)
    m = len(design.mounts)
    every = 3 * m <= MAX_ALL_CORNERS_RATES
    corners = rate_corners(m, tolerance_percent, "all" if every else TOLERANCE_CORNER_SAMPLE, seed=seed)[1:]
    rng = np.random.default_rng(seed)
    mc = 1 + tolerance_percent / 100.0 * rng.uniform(-1.0, 1.0, size=(samples, m, 3))
    base = SystemArrays.from_system(design)
    counts = []
    for factors in (corners, mc):
        if not len(factors):
            counts.append(0)
            continue
        arr = base.take(np.zeros(len(factors), dtype=int))
        arr.rates = arr.rates * factors
        b = problem.evaluate_arrays(arr, extras=False, base_system=design)
        counts.append(int(np.sum(b.ok & problem.feasible(problem.row_values(b)))))
    return Robustness(tolerance_percent=float(tolerance_percent), corners=len(corners), all_corners=every,
                      corners_meeting=counts[0], monte_carlo=len(mc), monte_carlo_meeting=counts[1])

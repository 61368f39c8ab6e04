"""One call that runs every analytic output of ENGSIM for a system."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from engsim.analysis import linear
from engsim.analysis import properties
from engsim.model.system import DOF_NAMES, EngineSystem

__all__ = ["Solution", "solve", "DEFAULT_STATIC_RATIO"]

#: ENGSIM asked for it; the Appendix A run answered 1.4.
DEFAULT_STATIC_RATIO = 1.4


@dataclass(frozen=True)
class Solution:
    """Every analytic result for one system (SI units, DOF order x y z rx ry rz).

    Attributes
    ----------
    system : EngineSystem
    mass_matrix, stiffness_matrix, viscous_matrix, structural_matrix : (6, 6) float
    modes : linear.Modes
        Undamped modes, mass-normalized columns.
    kinetic_energy_percent : (6 modes, 6 DOF) float
    elastic : properties.ElasticAxes
    torque_axis : (3,) float, unit
    crank_axis : (3,) float, unit
    static : properties.StaticDeflection
    mount_forces : (6 modes, n mounts, 4) float
    """

    system: EngineSystem
    mass_matrix: np.ndarray
    stiffness_matrix: np.ndarray
    viscous_matrix: np.ndarray
    structural_matrix: np.ndarray
    modes: linear.Modes
    kinetic_energy_percent: np.ndarray
    elastic: properties.ElasticAxes
    torque_axis: np.ndarray
    crank_axis: np.ndarray
    static: properties.StaticDeflection
    mount_forces: np.ndarray

    @property
    def frequencies_hz(self) -> np.ndarray:
        return self.modes.frequencies_hz

    def shapes(self, normalization: str = "largest") -> np.ndarray:
        """(6 DOF, 6 modes) mode shapes in the named normalization."""
        return linear.normalize(self.modes.vectors, normalization,
                                m=self.mass_matrix, k=self.stiffness_matrix)

    @property
    def dominant_dof(self) -> list:
        """Per mode: (DOF name, percent of kinetic energy) of the largest share."""
        idx = np.argmax(self.kinetic_energy_percent, axis=1)
        return [(DOF_NAMES[j], float(self.kinetic_energy_percent[i, j])) for i, j in enumerate(idx)]


def solve(system: EngineSystem, *, ratio: float = DEFAULT_STATIC_RATIO,
          crank_axis=(0.0, 1.0, 0.0)) -> Solution:
    """Run the whole linear analysis.

    Parameters
    ----------
    system : EngineSystem
    ratio : float
        Dynamic / static stiffness ratio for the static deflection.
    crank_axis : (3,) float
        Axis of the torque that defines the torque roll axis (Y by default).

    Raises
    ------
    ModelError
        When K is singular (mounts leave a rigid-body mode free).
    """
    m = linear.mass_matrix(system)
    k = linear.stiffness_matrix(system)
    md = linear.modes(m, k)
    crank = np.asarray(crank_axis, float)
    crank = crank / np.linalg.norm(crank)
    largest = linear.normalize(md.vectors, "largest")
    return Solution(
        system=system,
        mass_matrix=m,
        stiffness_matrix=k,
        viscous_matrix=linear.viscous_damping_matrix(system),
        structural_matrix=linear.structural_damping_matrix(system),
        modes=md,
        kinetic_energy_percent=properties.kinetic_energy_percent(m, md.vectors),
        elastic=properties.elastic_axes(k),
        torque_axis=properties.torque_roll_axis(system.body.inertia_array, crank),
        crank_axis=crank,
        static=properties.static_deflection(system, ratio=ratio),
        mount_forces=properties.mount_forces(system, largest),
    )

"""One call that runs every analytic output of ENGSIM for a system: the
batched kernel (:mod:`engsim.analysis.kernel`) with N = 1, plus what belongs
to one system only (damping matrices, elastic and torque roll axes)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from engsim.analysis import kernel, linear, properties
from engsim.errors import ModelError
from engsim.model.system import DOF_NAMES, EngineSystem

__all__ = ["Solution", "solve", "DEFAULT_STATIC_RATIO"]

#: ENGSIM asked for it; the Appendix A run answered 1.4.
DEFAULT_STATIC_RATIO = 1.4


@dataclass(frozen=True)
class Solution:
    """Every analytic result for one system (SI units; DOF body after body, x y z rx ry rz each).

    Attributes
    ----------
    system : EngineSystem
    mass_matrix, stiffness_matrix, viscous_matrix, structural_matrix : (6n, 6n) float
    modes : linear.Modes
        Undamped modes, mass-normalized columns.
    kinetic_energy_percent : (6n modes, 6n DOF) float
    elastic : properties.ElasticAxes
        Of the engine, from its own mounts with their other ends held fixed
        (for the engine alone on ground: all mounts).
    torque_axis : (3,) float, unit
        Of the engine (its inertia alone).
    crank_axis : (3,) float, unit
    static : properties.StaticDeflection
    mount_forces : (6n modes, m mounts, 4) float
    etra : properties.ElasticTorqueRollAxis
        The engine's elastic torque roll axis (same clamping as ``elastic``).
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
    etra: properties.ElasticTorqueRollAxis

    @property
    def tra_etra_angle_deg(self) -> float:
        """Angle between the torque roll axis and the elastic torque roll axis (decoupling target: <= 1 degree)."""
        return properties.axis_angle_deg(self.torque_axis, self.etra.direction)

    @property
    def torque_axis_frame(self) -> np.ndarray:
        """(3, 3) rows: the TRA, its upward normal in the plane of the TRA and Z, their cross product."""
        return properties.axis_frame(self.torque_axis)

    def kinetic_energy(self, convention: str = "full") -> np.ndarray:
        """(6n modes, 6n DOF) percent: ``"full"`` (the default table) or ``"diagonal"`` (diagonal of M only)."""
        if convention == "full":
            return self.kinetic_energy_percent
        return properties.kinetic_energy_percent(self.mass_matrix, self.modes.vectors, mass=convention)

    @property
    def frequencies_hz(self) -> np.ndarray:
        return self.modes.frequencies_hz

    @property
    def dof_names(self) -> tuple:
        """(6n,) ``engine.X ... cradle.THETAZ``."""
        return self.system.dof_names

    def shapes(self, normalization: str = "largest") -> np.ndarray:
        """(6n DOF, 6n modes) mode shapes in the named normalization."""
        return linear.normalize(self.modes.vectors, normalization,
                                m=self.mass_matrix, k=self.stiffness_matrix)

    @property
    def body_kinetic_energy_percent(self) -> np.ndarray:
        """(6n modes, n bodies) float: each body's share of each mode's kinetic energy."""
        ke = self.kinetic_energy_percent
        return ke.reshape(ke.shape[0], -1, 6).sum(axis=-1)

    @property
    def dominant_dof(self) -> list:
        """Per mode: (DOF name, percent of kinetic energy) of the largest share.

        For the engine alone the six names of :data:`DOF_NAMES`; with several
        bodies ``body.DOF`` names.
        """
        names = DOF_NAMES if self.system.n_bodies == 1 else self.dof_names
        idx = np.argmax(self.kinetic_energy_percent, axis=1)
        return [(names[j], float(self.kinetic_energy_percent[i, j])) for i, j in enumerate(idx)]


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
        When K is singular (mounts leave a rigid-body mode free), or an option is invalid.
    """
    crank = np.asarray(crank_axis, float)
    if crank.shape != (3,) or not np.all(np.isfinite(crank)) or np.linalg.norm(crank) == 0:
        raise ModelError(f"crank axis must be a non-zero 3-vector, got {crank_axis!r}", field="crank_axis")
    crank = crank / np.linalg.norm(crank)
    arrays = kernel.SystemArrays.from_system(system)
    bs = kernel.solve_batch(arrays, ratio=ratio, forces=True, keep_matrices=True)
    if not bs.ok[0]:
        raise ModelError(bs.error[0], field="mounts", hint=linear.SINGULAR_HINT)
    m, k = bs.mass[0], bs.stiffness[0]
    md = linear.Modes(omega2=bs.omega2[0], vectors=bs.vectors[0])
    return Solution(
        system=system,
        mass_matrix=m,
        stiffness_matrix=k,
        viscous_matrix=kernel.assemble(arrays, "viscous")[0],
        structural_matrix=kernel.assemble(arrays, "structural")[0],
        modes=md,
        kinetic_energy_percent=bs.kinetic_energy_percent[0],
        elastic=properties.elastic_axes(k[:6, :6]),
        torque_axis=properties.torque_roll_axis(system.body.inertia_array, crank),
        crank_axis=crank,
        static=properties.StaticDeflection(ratio=float(ratio), x=bs.static[0], mounts=bs.static_mounts[0]),
        mount_forces=bs.mount_forces[0],
        etra=properties.elastic_torque_roll_axis(k[:6, :6], crank),
    )

"""One call that runs every analytic output of ENGSIM for a system: the
batched kernel (:mod:`engsim.analysis.kernel`) with N = 1, plus what belongs
to one system only (damping matrices, elastic and torque roll axes)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from engsim.analysis import kernel, linear, properties
from engsim.errors import ModelError
from engsim.model.system import EngineSystem

__all__ = ["Solution", "solve", "DEFAULT_STATIC_RATIO"]

#: ENGSIM asked for it; the Appendix A run answered 1.4.
DEFAULT_STATIC_RATIO = 1.4


class _OnFirstRead:
    """A dataclass field computed when first read unless it was given (then kept): ``compute(solution)``."""

    def __init__(self, compute):
        self.compute = compute

    def __set_name__(self, owner, name):
        self.name = name

    def __get__(self, obj, owner=None):
        if obj is None:
            return None  # the field's default: computed on first read
        value = obj.__dict__.get(self.name)
        if value is None:
            value = obj.__dict__[self.name] = self.compute(obj)
        return value

    def __set__(self, obj, value):
        obj.__dict__[self.name] = value


def _mount_forces(res) -> np.ndarray:
    return res.mount_forces() if isinstance(res, kernel.SmallSolution) else res.mount_forces[0]


def _mount_moments(res) -> np.ndarray:
    return res.mount_moments() if isinstance(res, kernel.SmallSolution) else res.mount_moments[0]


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
    mount_moments : (6n modes, m mounts, 4) float
        Each mount's moment from its rotational rates (MX, MY, MZ, resultant; reference axes), per mode
        divided by the mode's largest resultant moment; zeros where no mount has rotational rates.
    etra : properties.ElasticTorqueRollAxis
        The engine's elastic torque roll axis (same clamping as ``elastic``).

    Notes
    -----
    ``viscous_matrix``, ``structural_matrix``, ``elastic``, ``torque_axis``, ``mount_forces`` and ``etra`` are
    computed when first read (then kept): a loop that reads the modes alone does not pay for them.
    """

    system: EngineSystem
    mass_matrix: np.ndarray
    stiffness_matrix: np.ndarray
    modes: linear.Modes
    kinetic_energy_percent: np.ndarray
    crank_axis: np.ndarray
    static: properties.StaticDeflection
    viscous_matrix: np.ndarray = _OnFirstRead(
        lambda s: kernel.reduce(s.kernel_arrays.layout, kernel.assemble(s.kernel_arrays, "viscous")[0]))
    structural_matrix: np.ndarray = _OnFirstRead(
        lambda s: kernel.reduce(s.kernel_arrays.layout, kernel.assemble(s.kernel_arrays, "structural")[0]))
    elastic: properties.ElasticAxes = _OnFirstRead(lambda s: properties.elastic_axes(s.axes_stiffness))
    torque_axis: np.ndarray = _OnFirstRead(
        lambda s: properties.torque_roll_axis(s.system.body.inertia_array, s.crank_axis))
    mount_forces: np.ndarray = _OnFirstRead(lambda s: _mount_forces(s.kernel_result))
    mount_moments: np.ndarray = _OnFirstRead(lambda s: _mount_moments(s.kernel_result))
    etra: properties.ElasticTorqueRollAxis = _OnFirstRead(
        lambda s: properties.elastic_torque_roll_axis(s.axes_stiffness, s.crank_axis))
    #: the kernel's result (:class:`kernel.SmallSolution` or :class:`kernel.BatchSolution`) that the outputs
    #: computed on first read come from
    kernel_result: object = field(default=None, repr=False, compare=False)

    @cached_property
    def kernel_arrays(self) -> kernel.SystemArrays:
        """The system as the kernel's arrays (N = 1)."""
        return kernel.SystemArrays.from_system(self.system)

    @cached_property
    def axes_stiffness(self) -> np.ndarray:
        """(6, 6): the engine's block of K, that the elastic axes and the eTRA come from (K's symmetric part at
        an operating point, where K is non-symmetric)."""
        k = self.stiffness_matrix
        if self.system.preload_stiffness is not None:
            k = 0.5 * (k + k.T)
        return k[:6, :6]

    @property
    def tra_etra_angle_deg(self) -> float:
        """Angle between the torque roll axis and the elastic torque roll axis (decoupling target: <= 1 degree)."""
        return properties.axis_angle_deg(self.torque_axis, self.etra.direction)

    @property
    def torque_axis_frame(self) -> np.ndarray:
        """(3, 3) rows: the TRA, its upward normal in the plane of the TRA and ``up``, their cross product."""
        return properties.axis_frame(self.torque_axis, self.system.up)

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
        """(nf modes, n bodies) float: each body's share of each mode's kinetic energy."""
        ke = self.system.expand(self.kinetic_energy_percent)
        return ke.reshape(ke.shape[0], -1, 6).sum(axis=-1)

    @property
    def engine_reduced_reason(self) -> str | None:
        """Why the TRA, eTRA and elastic axes are not reported (the engine has fewer than six DOF), else None."""
        b = self.system.body
        if not b.is_reduced:
            return None
        return (f"the engine has {len(b.dofs)} DOF ({', '.join(b.dofs)}), not six: no torque roll axis, "
                "eTRA or elastic axes")

    @property
    def cg_displacements(self) -> np.ndarray:
        """(nf modes, n bodies, 6): each mode's shape as per-body 6-vectors (held entries 0)."""
        v = self.system.expand(self.modes.vectors.T)
        return v.reshape(v.shape[0], -1, 6)

    @property
    def dominant_dof(self) -> list:
        """Per mode: (DOF name, percent of kinetic energy) of the largest share.

        For the engine alone the six names of :data:`DOF_NAMES`; with several
        bodies ``body.DOF`` names.
        """
        names = self.system.body.dofs if self.system.n_bodies == 1 else self.dof_names
        idx = np.argmax(self.kinetic_energy_percent, axis=1)
        return [(names[j], float(self.kinetic_energy_percent[i, j])) for i, j in enumerate(idx)]


def solve(system: EngineSystem, *, ratio: float | None = None, crank_axis=None) -> Solution:
    """Run the whole linear analysis, in the system's own coordinates (every result is in them).

    Parameters
    ----------
    system : EngineSystem
    ratio : float, optional
        Dynamic / static stiffness ratio for the static deflection (a command's
        ``--ratio``): replaces the file's ``static_ratio`` but not a mount's
        own (:meth:`EngineSystem.static_ratios`); None: the file's, else 1.4.
    crank_axis : (3,) float, optional
        Axis of the torque that defines the torque roll axis and the eTRA
        (a command's ``--crank-axis``); None: ``system.crank_axis`` (Y by default).

    Notes
    -----
    A system with a ``preload_stiffness`` (a model at an operating point) has it in K: modes of the general
    eigenproblem, the static deflection of the static tangent ``(K_mounts / ratio + K_preload)^-1 F``, the
    elastic axes and the eTRA from K's symmetric part, mount forces from the mounts' rates.

    Raises
    ------
    ModelError
        When K is singular (mounts leave a rigid-body mode free), or an option is invalid.
    """
    if crank_axis is None:  # the system's: a unit 3-vector already (EngineSystem checks it)
        crank = np.array(system.crank_axis, dtype=float)
    else:
        crank = np.asarray(crank_axis, float)
        if crank.shape != (3,) or not np.all(np.isfinite(crank)) or np.linalg.norm(crank) == 0:
            raise ModelError(f"crank axis must be a non-zero 3-vector, got {crank_axis!r}", field="crank_axis")
    crank = crank / math.sqrt(crank @ crank)  # np.linalg.norm's arithmetic (sqrt of the dot product)
    if ratio is not None and not (np.isfinite(ratio) and ratio > 0):
        raise ModelError(f"dynamic/static stiffness ratio must be positive, got {ratio!r}", field="ratio")
    ratios = system.static_ratios(override=ratio)
    common = float(ratio) if ratio is not None else (
        system.static_ratio if system.static_ratio is not None else DEFAULT_STATIC_RATIO)
    small = kernel.solve_small(system, ratios)
    if small is not None:
        ok, error, res = small.ok, small.error, small
        w, v, ke, x, xm, m, k = (small.omega2, small.vectors, small.kinetic_energy_percent, small.static,
                                 small.static_mounts, small.mass, small.stiffness)
    else:  # a preload stiffness (general eigenproblem): the batched kernel with N = 1
        res = kernel.solve_batch(kernel.SystemArrays.from_system(system), ratio=ratios, forces=True,
                                 keep_matrices=True)
        ok, error = bool(res.ok[0]), res.error[0]
        w, v, ke, x, xm, m, k = (res.omega2[0], res.vectors[0], res.kinetic_energy_percent[0], res.static[0],
                                 res.static_mounts[0], res.mass[0], res.stiffness[0])
    if not ok:
        raise ModelError(error, field="mounts", hint=linear.SINGULAR_HINT)
    return Solution(system=system, mass_matrix=m, stiffness_matrix=k, modes=linear.Modes(omega2=w, vectors=v),
                    kinetic_energy_percent=ke, crank_axis=crank,
                    static=properties.StaticDeflection(ratio=common, x=x, mounts=xm,
                                                       mount_ratios=tuple(ratios.tolist())),
                    kernel_result=res)

"""Linear model of one system: M, K, C, D matrices and their eigen-solutions.

Coordinates are the DOF of :mod:`engsim.model`, body after body (6n for n
bodies): ``x y z rx ry rz`` at each body's C.G., reference axes.  A point at
offset ``p`` from a body's C.G. moves by ``u = t + theta x p = T(p) @ x``
with ``T(p) = [I, -skew(p)]``; a mount adds ``G^T k G`` to K, where ``G``
maps the DOF to its relative deflection (thesis Eq. 30 and chapter 5,
"mount forces", for the body on ground); a mount's rotational rates add ``Q diag(k_rot) Q^T`` to the
rotation blocks (plus on its two bodies, minus between them).  The assembly is the batched
kernel's (:mod:`engsim.analysis.kernel`) with N = 1.

Mode-shape matrices follow the thesis: ``vectors[:, j]`` (columns) is mode j.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from engsim.analysis import kernel
from engsim.analysis.kernel import RIGID_BODY_MODE_RTOL
from engsim.errors import ModelError, OptionError
from engsim.model.orientation import skew
from engsim.model.system import ENGINE, EngineSystem, dof_names

__all__ = [
    "mass_matrix", "stiffness_matrix", "viscous_damping_matrix", "structural_damping_matrix",
    "point_transform", "mount_transform", "mount_stiffness_matrix", "Modes", "modes", "normalize",
    "NORMALIZATIONS", "ComplexModes", "complex_modes", "RIGID_BODY_MODE_RTOL", "SINGULAR_HINT", "SYMMETRIC_RTOL",
    "is_symmetric", "check_modes", "check_system", "damped_matrices", "DAMPING_MODELS",
]

NORMALIZATIONS = ("largest", "mass", "stiffness")

#: How to fix a singular stiffness (the hint of its ModelError).
SINGULAR_HINT = "add mounts, or stiffness in that direction, so that every DOF (of every body) is restrained"


def _arrays(system: EngineSystem) -> kernel.SystemArrays:
    return kernel.SystemArrays.from_system(system)


def _reduce(system: EngineSystem, arrays: kernel.SystemArrays, mat: np.ndarray) -> np.ndarray:
    return kernel.reduce(arrays.layout, mat) if system.is_reduced else mat


def mass_matrix(system: EngineSystem) -> np.ndarray:
    """(nf, nf) float, kg and kg*m^2: block diagonal, diag(m, m, m) and the inertia tensor of each body, on the
    free DOF (6n x 6n when every body has six; held DOF's rows and columns deleted)."""
    arr = _arrays(system)
    return _reduce(system, arr, kernel.assemble_mass(arr)[0])


def point_transform(offset) -> np.ndarray:
    """(..., 3, 6): maps a body's 6 DOF to the translation of a point at ``offset`` from its C.G."""
    offset = np.asarray(offset, dtype=float)
    eye = np.broadcast_to(np.eye(3), offset.shape[:-1] + (3, 3))
    return np.concatenate([eye, -skew(offset)], axis=-1)


def mount_transform(system: EngineSystem) -> np.ndarray:
    """(m, 3, nf): maps the free DOF to each mount's relative deflection (carried side minus base side)."""
    g = kernel.mount_transform(_arrays(system))[0]
    return g if not system.is_reduced else g[..., system.free_index]


def stiffness_matrix(system: EngineSystem, *, ratio: float = 1.0) -> np.ndarray:
    """(6n, 6n) float, N/m, N/rad, N*m/rad: the mounts' stiffness.

    ``ratio`` divides every rate (ENGSIM's dynamic/static stiffness ratio).  A system with a
    ``preload_stiffness`` (a model at an operating point) has it added, not divided by ``ratio``
    (the preload's geometric stiffness is the same static and dynamic); K is then non-symmetric in general.
    """
    arr = _arrays(system)
    return _reduce(system, arr, kernel.assemble(arr, scale=1.0 / ratio)[0])


def viscous_damping_matrix(system: EngineSystem) -> np.ndarray:
    """(6n, 6n) float, N*s/m and consistent units: [C]."""
    arr = _arrays(system)
    return _reduce(system, arr, kernel.assemble(arr, "viscous")[0])


def structural_damping_matrix(system: EngineSystem) -> np.ndarray:
    """(6n, 6n) float, N/m and consistent units: [D] (complex stiffness K + i D / pi)."""
    arr = _arrays(system)
    return _reduce(system, arr, kernel.assemble(arr, "structural")[0])


def mount_stiffness_matrix(system: EngineSystem, index: int, *, ratio: float = 1.0) -> np.ndarray:
    """(nf, nf): the stiffness matrix built from mount ``index`` alone (thesis Eq. 37), with its rotational
    rates where it has them (free DOF)."""
    g = mount_transform(system)[index]
    mount = system.mounts[index]
    out = g.T @ (mount.stiffness_tensor / ratio) @ g
    if any(mount.rotational_rates):
        top = _topology(system)[index:index + 1]
        full = kernel.rotational_stiffness(mount.rotational_tensor[None] / ratio, top, system.n_coordinates)
        free = system.free_index
        out = out + full[np.ix_(free, free)]
    return out


def _topology(system: EngineSystem) -> tuple:
    """((base, carried) body indices of each mount, -1: ground)."""
    lay = kernel.Layout.of(system)
    return tuple(zip(lay.base, lay.carried))


@dataclass(frozen=True)
class Modes:
    """Undamped modes of ``K a = lambda M a``.

    Attributes
    ----------
    omega2 : (6n,) float, rad^2/s^2, ascending
    vectors : (6n, 6n) float
        Columns are mode shapes, mass-normalized (``V.T M V = I``), each signed
        so that its largest-magnitude DOF is positive.
    """

    omega2: np.ndarray
    vectors: np.ndarray

    @property
    def omega(self) -> np.ndarray:
        return np.sqrt(self.omega2)

    @property
    def frequencies_hz(self) -> np.ndarray:
        return np.sqrt(self.omega2) / (2 * np.pi)


def _dof_names(n):
    """Names of the n DOF of matrices that came without them: one body is the engine, several are body1 ..."""
    return dof_names((ENGINE,) if n == 6 else tuple(f"body{b + 1}" for b in range(n // 6)))


def _check_rigid_modes(omega2, vectors, dof_names=None):
    ok, errors = kernel.rigid_mode_rejections(omega2[None], vectors[None], dof_names or _dof_names(len(omega2)))
    if not ok[0]:
        raise ModelError(errors[0], field="mounts", hint=SINGULAR_HINT)


#: A stiffness matrix counts as symmetric (solved with ``eigh``) when its antisymmetric part is below this
#: fraction of its largest entry: the assembly's round-off only (as
#: :data:`engsim.analysis.operating_point.SYMMETRIC_RTOL`).
SYMMETRIC_RTOL = 1e-14


def is_symmetric(k) -> bool:
    """True when ``k`` is symmetric to :data:`SYMMETRIC_RTOL` of its largest entry."""
    k = np.asarray(k)
    return bool(np.abs(k - k.T).max() <= SYMMETRIC_RTOL * np.abs(k).max())


def modes(m: np.ndarray, k: np.ndarray, *, dof_names=None) -> Modes:
    """Undamped natural frequencies and mass-normalized mode shapes (any size).

    A K that is not symmetric (beyond :data:`SYMMETRIC_RTOL` of its largest entry: a model at an operating
    point with its preload's geometric stiffness, :attr:`EngineSystem.preload_stiffness`) is solved as the
    general eigenproblem (:func:`engsim.analysis.kernel.general_modes`: real parts, ascending, each column
    with ``v^T M v = 1``; the columns are then M-orthogonal only to the order of K's antisymmetric part).

    Raises
    ------
    ModelError
        If K is singular or indefinite (a zero-frequency rigid-body mode).
    """
    k = np.asarray(k, float)
    if np.all(np.isfinite(k)) and not is_symmetric(k):
        omega2, vectors = (a[0] for a in kernel.general_modes(np.asarray(m, float)[None], k[None]))
        _check_rigid_modes(omega2, vectors, dof_names)
        return Modes(omega2=omega2, vectors=vectors)
    # M = L L^T: the symmetric standard problem L^-1 K L^-T, as the batched kernel solves it (numpy only)
    l_inv = np.linalg.inv(np.linalg.cholesky(np.asarray(m, float)))
    a = l_inv @ k @ l_inv.T
    a = 0.5 * (a + a.T)
    omega2, y = np.linalg.eigh(a)
    omega2, y = (r[0] for r in kernel.refine_soft_modes(a[None], omega2[None], y[None]))
    vectors = l_inv.T @ y
    _check_rigid_modes(omega2, vectors, dof_names)
    return Modes(omega2=omega2, vectors=kernel.sign_largest_positive(vectors))


def check_modes(m: np.ndarray, k: np.ndarray, *, dof_names=None) -> None:
    """Raise ModelError where :func:`modes` would (a rigid-body mode left free), numpy only.

    The readers check every model this way; numpy's ``eigh`` of ``L^-1 K L^-T`` (the batched
    kernel's test, :func:`engsim.analysis.kernel.rigid_mode_rejections`) spares a command that never needs
    scipy its import (0.15 s, most of ``import engsim``).
    """
    m, k = np.asarray(m, float), np.asarray(k, float)
    if not (np.all(np.isfinite(k)) and is_symmetric(k)):
        modes(m, k, dof_names=dof_names)
        return
    l_inv = np.linalg.inv(np.linalg.cholesky(m))
    a = l_inv @ k @ l_inv.T
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        omega2, y = np.linalg.eigh(0.5 * (a + a.T))
    _check_rigid_modes(omega2, l_inv.T @ y, dof_names)


#: The damping a damped computation includes: viscous and structural (``"both"``), one of them, or none.
DAMPING_MODELS = ("both", "viscous", "structural", "none")


def damped_matrices(system: EngineSystem, damping: str = "both", *, stiffness_of=None) -> tuple:
    """``(M, C, K, D)`` of ``system``: mass, viscous damping, stiffness and structural damping (D: the
    loss stiffness, ``K* = K + iD``), the dampings not in ``damping`` (one of :data:`DAMPING_MODELS`) zero.
    K is that of ``stiffness_of`` when given (the frequency-independent part of a system with dynamic
    mounts)."""
    if damping not in DAMPING_MODELS:
        raise OptionError(f"damping must be one of {DAMPING_MODELS}, got {damping!r}")
    m = mass_matrix(system)
    k = stiffness_matrix(system if stiffness_of is None else stiffness_of)
    zero = np.zeros_like(k)
    c = viscous_damping_matrix(system) if damping in ("both", "viscous") else zero
    d = structural_damping_matrix(system) if damping in ("both", "structural") else zero
    return m, c, k, d


def check_system(system: EngineSystem, *, spread_rtol: float | None = None) -> None:
    """Raise :class:`~engsim.errors.ModelError` when ``system``'s mounts leave a rigid-body mode free
    (singular stiffness), numpy only (:func:`check_modes` of its matrices).

    The check every command runs after reading an input file: the readers of :mod:`engsim.io` take it as
    their ``check`` (``engsim.read_input`` passes it) and locate its message at the file's mounts.
    ``spread_rtol``: also refuse a lowest omega^2 below this fraction of the largest (the readers pass
    :data:`engsim.io.validate.SCALE_SPREAD_RTOL` when the model's scale looks wrong: a unit slip's signature).
    """
    m, k = mass_matrix(system), stiffness_matrix(system)
    check_modes(m, k, dof_names=system.dof_names)
    if spread_rtol is not None and is_symmetric(k):
        l_inv = np.linalg.inv(np.linalg.cholesky(m))
        a = l_inv @ k @ l_inv.T
        w, y = np.linalg.eigh(0.5 * (a + a.T))
        if w[0] < spread_rtol * w[-1]:
            v = l_inv.T @ y[:, 0]
            names = system.dof_names
            dof = names[int(np.argmax(np.abs(v)))]
            raise ModelError(f"the lowest natural frequency is {math.sqrt(w[-1] / max(w[0], 0.0)) if w[0] > 0 else math.inf:.3g} "
                             f"times below the highest (mostly {dof.split('.', 1)[-1] if system.n_bodies == 1 else dof})",
                             field="mounts", hint=SINGULAR_HINT)


def normalize(vectors: np.ndarray, method: str, *, m=None, k=None) -> np.ndarray:
    """Rescale mode-shape columns (thesis chapter 3).

    ``"largest"``: largest-magnitude DOF = +1 (translations in m and rotations
    in rad compared directly, as ENGSIM did); ``"mass"``: ``V.T M V = I``;
    ``"stiffness"``: ``V.T K V = I``.  Signs keep the largest DOF positive.
    Works on a batch ``(..., 6n, 6n)`` too.
    """
    v = kernel.sign_largest_positive(np.asarray(vectors, dtype=float))
    if method == "largest":
        lead = np.take_along_axis(v, kernel.largest_entry_index(v)[..., None, :], axis=-2)
        return v / lead
    if method in ("mass", "stiffness"):
        mat = m if method == "mass" else k
        if mat is None:
            raise OptionError(f"normalize(method={method!r}) needs the {method} matrix")
        g = np.einsum("...ia,...ij,...ja->...a", v, mat, v)
        return v / np.sqrt(g)[..., None, :]
    raise OptionError(f"unknown normalization {method!r}; choose one of {NORMALIZATIONS}")


class EigenvalueFrequencies:
    """The frequencies and damping ratios of ``self.eigenvalues`` (complex roots ``-zeta w +- i w sqrt(1-zeta^2)``),
    for the complex-mode results (:class:`ComplexModes`, the enlarged system's modes of issue 12)."""

    @property
    def damped_frequencies_hz(self) -> np.ndarray:
        return self.eigenvalues.imag / (2 * np.pi)

    @property
    def natural_frequencies_hz(self) -> np.ndarray:
        return np.abs(self.eigenvalues) / (2 * np.pi)

    @property
    def damping_ratios(self) -> np.ndarray:
        return -self.eigenvalues.real / np.abs(self.eigenvalues)


@dataclass(frozen=True)
class ComplexModes(EigenvalueFrequencies):
    """Damped (complex) modes of the first-order 12x12 problem (thesis Eq. 13-16).

    Attributes
    ----------
    eigenvalues : (6n,) complex, 1/s
        The 6n roots with positive imaginary part, ascending by it.
    vectors : (6n, 6n) complex
        Displacement part of each first-order eigenvector (columns), each
        scaled so its largest DOF is real and +1.
    """

    eigenvalues: np.ndarray
    vectors: np.ndarray


def complex_modes(m, c, k, d=None) -> ComplexModes:
    """Complex modes with viscous damping ``c`` and structural damping ``d``.

    State ``z = {dx/dt, x}``; ``[[0, M], [M, C]] dz/dt + [[-M, 0], [0, K + i D/pi]] z = 0``
    (thesis Eq. 13).  Structural damping enters as the complex stiffness
    ``K + i D / pi``; in the modern loss-factor convention ``K (1 + i eta)`` a
    mount direction has ``eta = d / (pi k)``.
    """
    m = np.asarray(m, float)
    kc = np.asarray(k, complex) + (0 if d is None else 1j * np.asarray(d, float) / np.pi)
    n = m.shape[0]
    z = np.zeros((n, n))
    bmat = np.block([[z, m], [m, np.asarray(c, float)]])
    amat = -np.block([[-m, z], [z, kc]])
    # B is invertible (M positive definite): the standard problem B^-1 A, numpy's LAPACK, no scipy import
    lam, vec = np.linalg.eig(np.linalg.solve(bmat.astype(complex), amat))
    keep = np.where(lam.imag > 0)[0]
    if keep.size != n:
        raise ModelError(f"expected {n} oscillatory damped modes, found {keep.size} (overdamped system?)",
                         field="mounts.viscous", hint="reduce the damping")
    keep = keep[np.argsort(lam.imag[keep])]
    lam, x = lam[keep], vec[n:, keep]
    lead = x[np.argmax(np.abs(x), axis=0), np.arange(n)]
    return ComplexModes(eigenvalues=lam, vectors=x / lead)

"""Intrinsic properties of inertia and stiffness (thesis chapter 5), plus the
kinetic-energy distribution that modern mount-design tools report.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from engsim.analysis.linear import mount_stiffness_matrix, point_transform, stiffness_matrix
from engsim.model.system import EngineSystem
from engsim.model.orientation import skew

__all__ = [
    "kinetic_energy_percent", "ElasticAxes", "elastic_axes", "torque_roll_axis",
    "StaticDeflection", "static_deflection", "mount_forces", "principal_axes",
    "principal_axes_mismatch_deg",
]


def _best_assignment(score) -> list:
    """Permutation p of 0..2 maximizing sum(score[i, p[i]])."""
    return list(max(itertools.permutations(range(3)), key=lambda p: sum(score[i, p[i]] for i in range(3))))


def kinetic_energy_percent(m: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Percent of each mode's kinetic energy in each DOF.

    Term ``(i, j)`` of the result is ``100 * a_j (M a)_j / (a^T M a)`` for mode
    ``a = vectors[:, i]``: the full mass matrix is used, so with products of
    inertia a term can be slightly negative; each row sums to 100.

    Returns
    -------
    (..., 6 modes, 6 DOF) float, percent
    """
    v = np.asarray(vectors, float)
    mv = np.asarray(m, float) @ v
    num = v * mv  # (..., dof, mode)
    return 100.0 * np.swapaxes(num / num.sum(axis=-2, keepdims=True), -1, -2)


@dataclass(frozen=True)
class ElasticAxes:
    """Center of elasticity and elastic axes (thesis chapter 5, diagonalization method).

    Attributes
    ----------
    point : (3,) float, m
        Center of elasticity, measured from the C.G. in reference axes.
    axes : (3, 3) float
        Rows are the elastic axes in reference coordinates (ENGSIM's "ELASTIC
        CENTER ROTATION MATRIX"), ordered and signed to be closest to X, Y, Z.
    coupling : (3,) float, rad/N
        Diagonal of the force-to-rotation flexibility block in those axes.
    """

    point: np.ndarray
    axes: np.ndarray
    coupling: np.ndarray


def _unskew(w):
    return np.array([w[2, 1], w[0, 2], w[1, 0]])


def elastic_axes(k: np.ndarray) -> ElasticAxes:
    """Find the point and axes where the flexibility coupling block is diagonal.

    With flexibility ``A = K^-1`` and a force ``F`` applied at a point ``c``
    (moment ``c x F`` at the C.G.), the rotation is ``B(c) F`` with
    ``B(c) = A_rt + A_rr skew(c)``.  ``c`` is chosen to make ``B`` symmetric
    (3 equations, linear in ``c`` because
    ``A S(c) + S(c) A = S((tr A I - A) c)`` for symmetric ``A``), and the
    eigenvectors of the symmetric ``B`` are the elastic axes: a force along one
    of them produces rotation about that axis only.
    """
    a = np.linalg.inv(np.asarray(k, float))
    a_rt, a_rr = a[3:, :3], a[3:, 3:]
    w = _unskew(a_rt - a_rt.T)
    c = -np.linalg.solve(np.trace(a_rr) * np.eye(3) - a_rr, w)
    b = a_rt + a_rr @ skew(c)
    vals, vecs = np.linalg.eigh(0.5 * (b + b.T))
    rows = vecs.T
    best = _best_assignment(np.abs(rows).T)  # reference axis i -> the row closest to it
    rows = rows[best]
    vals = vals[best]
    rows = rows * np.sign(np.where(np.diag(rows) == 0, 1.0, np.diag(rows)))[:, None]
    return ElasticAxes(point=c, axes=rows, coupling=vals)


def torque_roll_axis(inertia: np.ndarray, axis=(0.0, 1.0, 0.0)) -> np.ndarray:
    """Direction about which the free engine starts to rotate under a torque.

    A torque ``T`` about ``axis`` gives the angular acceleration
    ``I^-1 T``: a property of the inertia alone (no stiffness), through the
    C.G. (thesis chapter 5, "torque axis").  Returns a unit (3,) vector, signed
    so that its component along ``axis`` is positive.
    """
    axis = np.asarray(axis, float)
    if axis.shape != (3,) or not np.all(np.isfinite(axis)) or np.linalg.norm(axis) == 0:
        raise ValueError(f"torque axis must be a non-zero 3-vector, got {axis!r}")
    d = np.linalg.solve(np.asarray(inertia, float), axis / np.linalg.norm(axis))
    d /= np.linalg.norm(d)
    return d if d @ axis >= 0 else -d


@dataclass(frozen=True)
class StaticDeflection:
    """Static deflection under the engine weight (thesis Eq. 36).

    Attributes
    ----------
    ratio : float
        Dynamic / static stiffness ratio used.
    cg : (6,) float, m and rad
    mounts : (n, 3) float, m, reference axes
    """

    ratio: float
    cg: np.ndarray
    mounts: np.ndarray


#: Fixed-point iterations of the preload correction; the correction is ~3 %
#: of the rotation for the bundled example and converges by a factor ~30 per
#: iteration, so 8 iterations reach round-off.
_PRELOAD_ITERATIONS = 8


def static_deflection(system: EngineSystem, *, ratio: float = 1.4,
                      preload_stiffness: bool = False) -> StaticDeflection:
    """Deflection of the C.G. and mounts under the weight, with static rates = dynamic / ratio.

    ENGSIM's (thesis Eq. 36) is the default: ``x = K_static^-1 F``.  With
    ``preload_stiffness=True`` the geometric stiffness of the mount preload
    is added: the forces ``F_i`` that the mounts carry act at points that
    rotate with the engine, so their moment changes by ``S(F_i) S(p_i) theta``
    (the "pendulum" effect of a weight carried below or above the C.G.).
    ENGSIM's linear model ignores it; a nonlinear simulation under gravity
    (MuJoCo) includes it.  Solved by fixed-point iteration on ``F_i(x)``.
    """
    if not (np.isfinite(ratio) and ratio > 0):
        raise ValueError(f"dynamic/static stiffness ratio must be positive, got {ratio!r}")
    k_static = stiffness_matrix(system, ratio=ratio)
    load = np.zeros(6)
    load[2] = -system.weight
    x = np.linalg.solve(k_static, load)
    offsets = system.mount_offsets()
    t = point_transform(offsets)
    if preload_stiffness:
        tensors = np.array([m.stiffness_tensor for m in system.mounts]) / ratio
        for _ in range(_PRELOAD_ITERATIONS):
            forces = -np.einsum("nij,nj->ni", tensors, t @ x)  # on the engine
            k_geo = np.zeros((6, 6))
            k_geo[3:, 3:] = -np.einsum("nij,njk->ik", skew(forces), skew(offsets))
            x = np.linalg.solve(k_static + k_geo, load)
    return StaticDeflection(ratio=float(ratio), cg=x, mounts=t @ x)


def mount_forces(system: EngineSystem, vectors: np.ndarray) -> np.ndarray:
    """Normalized forces that each mode's motion sends through each mount.

    For mode shape ``x`` the force on mount i is ``K_i x`` (thesis Eq. 37,
    translational part).  For each mode all components and resultants are
    divided by the largest resultant, keeping signs: use largest-DOF
    normalized shapes to get ENGSIM's signs.

    Returns
    -------
    (6 modes, n mounts, 4) float: FX, FY, FZ, resultant
    """
    out = np.empty((vectors.shape[1], system.n_mounts, 4))
    for i in range(system.n_mounts):
        f = (mount_stiffness_matrix(system, i) @ vectors)[:3].T  # (mode, 3)
        out[:, i, :3] = f
        out[:, i, 3] = np.linalg.norm(f, axis=1)
    out /= out[:, :, 3].max(axis=1)[:, None, None]
    return out


def principal_axes(inertia: np.ndarray):
    """Principal moments (ascending) and axes (rows, unit) of an inertia tensor."""
    vals, vecs = np.linalg.eigh(np.asarray(inertia, float))
    return vals, vecs.T


def principal_axes_mismatch_deg(inertia: np.ndarray, angles_deg: np.ndarray) -> float:
    """Largest angle (degrees) between ENGSIM's given principal axes and those of ``inertia``.

    ``angles_deg`` row i holds the angles from principal axis i to X, Y, Z; its
    cosines are the axis' direction cosines.  Each given axis is paired with
    the computed axis closest to it (sign-free).
    """
    given = np.cos(np.radians(np.asarray(angles_deg, float)))
    given /= np.linalg.norm(given, axis=1, keepdims=True)
    _, axes = principal_axes(inertia)
    cos = np.abs(given @ axes.T)
    best = _best_assignment(cos)
    return float(max(np.degrees(np.arccos(np.clip(cos[i, best[i]], -1, 1))) for i in range(3)))

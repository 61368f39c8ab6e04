"""Linear 6-DOF model: M, K, C, D matrices and their eigen-solutions.

Coordinates are the DOF of :mod:`engsim.model.system` (``x y z rx ry rz`` at the C.G.,
reference axes).  A point at offset ``p`` from the C.G. moves by
``u = t + theta x p = T(p) @ x`` with ``T(p) = [I, -skew(p)]``; a mount of
translational stiffness ``k`` (3x3, reference axes) adds ``T^T k T`` to K
(thesis Eq. 30 and chapter 5, "mount forces").

Mode-shape matrices follow the thesis: ``vectors[:, j]`` (columns) is mode j.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from engsim.errors import ModelError
from engsim.model.system import DOF_NAMES, EngineSystem
from engsim.model.orientation import mount_rotation, skew

__all__ = [
    "mass_matrix", "stiffness_matrix", "viscous_damping_matrix", "structural_damping_matrix",
    "point_transform", "mount_stiffness_matrix", "Modes", "modes", "normalize",
    "NORMALIZATIONS", "ComplexModes", "complex_modes", "batch_stiffness", "batch_modes",
    "RIGID_BODY_MODE_RTOL",
]

#: A mode whose omega^2 is below this fraction of the largest one is treated
#: as a zero-frequency rigid-body mode (K singular).  1e-10 is far below any
#: physical mount layout (the bundled example's ratio is 0.07) and far above
#: double-precision round-off of K (~1e-16 relative).
RIGID_BODY_MODE_RTOL = 1e-10

NORMALIZATIONS = ("largest", "mass", "stiffness")


def mass_matrix(system: EngineSystem) -> np.ndarray:
    """(6, 6) float, kg and kg*m^2: diag(m, m, m) and the inertia tensor."""
    m = np.zeros((6, 6))
    m[:3, :3] = system.body.mass * np.eye(3)
    m[3:, 3:] = system.body.inertia_array
    return m


def point_transform(offset) -> np.ndarray:
    """(..., 3, 6): maps the 6 DOF to the translation of a point at ``offset``."""
    offset = np.asarray(offset, dtype=float)
    eye = np.broadcast_to(np.eye(3), offset.shape[:-1] + (3, 3))
    return np.concatenate([eye, -skew(offset)], axis=-1)


def _assemble(offsets, tensors) -> np.ndarray:
    t = point_transform(offsets)  # (n, 3, 6)
    return np.einsum("nia,nij,njb->ab", t, tensors, t)


def _tensors(system, attr, scale=1.0):
    return np.array([getattr(m, attr) for m in system.mounts]) * scale


def stiffness_matrix(system: EngineSystem, *, ratio: float = 1.0) -> np.ndarray:
    """(6, 6) float, N/m, N/rad, N*m/rad: the mounts' stiffness at the C.G.

    ``ratio`` divides every rate (ENGSIM's dynamic/static stiffness ratio).
    """
    return _assemble(system.mount_offsets(), _tensors(system, "stiffness_tensor", 1.0 / ratio))


def viscous_damping_matrix(system: EngineSystem) -> np.ndarray:
    """(6, 6) float, N*s/m and consistent units: [C]."""
    return _assemble(system.mount_offsets(), _tensors(system, "viscous_tensor"))


def structural_damping_matrix(system: EngineSystem) -> np.ndarray:
    """(6, 6) float, N/m and consistent units: [D] (complex stiffness K + i D / pi)."""
    return _assemble(system.mount_offsets(), _tensors(system, "structural_tensor"))


def mount_stiffness_matrix(system: EngineSystem, index: int, *, ratio: float = 1.0) -> np.ndarray:
    """(6, 6): the stiffness matrix built from mount ``index`` alone (thesis Eq. 37)."""
    offs = system.mount_offsets()[index:index + 1]
    return _assemble(offs, system.mounts[index].stiffness_tensor[None] / ratio)


@dataclass(frozen=True)
class Modes:
    """Undamped modes of ``K a = lambda M a``.

    Attributes
    ----------
    omega2 : (6,) float, rad^2/s^2, ascending
    vectors : (6, 6) float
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


def _largest_index(vectors):
    return np.argmax(np.abs(vectors), axis=-2)


def _sign_largest_positive(vectors):
    idx = _largest_index(vectors)
    lead = np.take_along_axis(vectors, idx[..., None, :], axis=-2)
    return vectors * np.where(lead < 0, -1.0, 1.0)


def _check_rigid_modes(omega2, vectors):
    top = np.max(np.abs(omega2))
    low = omega2[0]
    if not np.isfinite(top) or top <= 0 or low <= RIGID_BODY_MODE_RTOL * top:
        dof = DOF_NAMES[int(np.argmax(np.abs(vectors[:, 0])))] if np.all(np.isfinite(vectors)) else "?"
        raise ModelError(
            f"stiffness matrix is singular: the mounts leave a zero-frequency rigid-body mode free (mostly {dof})",
            field="mounts", hint="add mounts, or stiffness in that direction, so that every DOF is restrained")


def modes(m: np.ndarray, k: np.ndarray) -> Modes:
    """Undamped natural frequencies and mass-normalized mode shapes.

    Raises
    ------
    ModelError
        If K is singular or indefinite (a zero-frequency rigid-body mode).
    """
    omega2, vectors = scipy.linalg.eigh(k, m)
    _check_rigid_modes(omega2, vectors)
    return Modes(omega2=omega2, vectors=_sign_largest_positive(vectors))


def normalize(vectors: np.ndarray, method: str, *, m=None, k=None) -> np.ndarray:
    """Rescale mode-shape columns (thesis chapter 3).

    ``"largest"``: largest-magnitude DOF = +1 (translations in m and rotations
    in rad compared directly, as ENGSIM did); ``"mass"``: ``V.T M V = I``;
    ``"stiffness"``: ``V.T K V = I``.  Signs keep the largest DOF positive.
    Works on a batch ``(..., 6, 6)`` too.
    """
    v = _sign_largest_positive(np.asarray(vectors, dtype=float))
    if method == "largest":
        lead = np.take_along_axis(v, _largest_index(v)[..., None, :], axis=-2)
        return v / lead
    if method in ("mass", "stiffness"):
        mat = m if method == "mass" else k
        if mat is None:
            raise ValueError(f"normalize(method={method!r}) needs the {method} matrix")
        g = np.einsum("...ia,...ij,...ja->...a", v, mat, v)
        return v / np.sqrt(g)[..., None, :]
    raise ValueError(f"unknown normalization {method!r}; choose one of {NORMALIZATIONS}")


@dataclass(frozen=True)
class ComplexModes:
    """Damped (complex) modes of the first-order 12x12 problem (thesis Eq. 13-16).

    Attributes
    ----------
    eigenvalues : (6,) complex, 1/s
        The six roots with positive imaginary part, ascending by it.
    vectors : (6, 6) complex
        Displacement part of each first-order eigenvector (columns), each
        scaled so its largest DOF is real and +1.
    """

    eigenvalues: np.ndarray
    vectors: np.ndarray

    @property
    def damped_frequencies_hz(self) -> np.ndarray:
        return self.eigenvalues.imag / (2 * np.pi)

    @property
    def natural_frequencies_hz(self) -> np.ndarray:
        return np.abs(self.eigenvalues) / (2 * np.pi)

    @property
    def damping_ratios(self) -> np.ndarray:
        return -self.eigenvalues.real / np.abs(self.eigenvalues)


def complex_modes(m, c, k, d=None) -> ComplexModes:
    """Complex modes with viscous damping ``c`` and structural damping ``d``.

    State ``z = {dx/dt, x}``; ``[[0, M], [M, C]] dz/dt + [[-M, 0], [0, K + i D/pi]] z = 0``
    (thesis Eq. 13).  Structural damping enters as the complex stiffness
    ``K + i D / pi``; in the modern loss-factor convention ``K (1 + i eta)`` a
    mount direction has ``eta = d / (pi k)``.
    """
    m = np.asarray(m, float)
    kc = np.asarray(k, complex) + (0 if d is None else 1j * np.asarray(d, float) / np.pi)
    z = np.zeros((6, 6))
    bmat = np.block([[z, m], [m, np.asarray(c, float)]])
    amat = -np.block([[-m, z], [z, kc]])
    lam, vec = scipy.linalg.eig(amat, bmat)
    keep = np.where(lam.imag > 0)[0]
    if keep.size != 6:
        raise ModelError(f"expected 6 oscillatory damped modes, found {keep.size} (overdamped system?)",
                         field="mounts.viscous", hint="reduce the damping")
    keep = keep[np.argsort(lam.imag[keep])]
    lam, x = lam[keep], vec[6:, keep]
    lead = x[np.argmax(np.abs(x), axis=0), np.arange(6)]
    return ComplexModes(eigenvalues=lam, vectors=x / lead)


def batch_stiffness(offsets, rates, angles_deg) -> np.ndarray:
    """Stiffness matrices of many systems at once.

    Parameters
    ----------
    offsets : (N, n, 3) float, m
        Mount positions relative to each system's C.G.
    rates : (N, n, 3) float, N/m
    angles_deg : (N, n, 3) or (n, 3) float, degrees

    Returns
    -------
    (N, 6, 6) float
    """
    rot = mount_rotation(angles_deg)
    rates = np.asarray(rates, float)
    tensors = (rot * rates[..., None, :]) @ np.swapaxes(rot, -1, -2)  # Q diag(k) Q^T
    offsets = np.asarray(offsets, float)
    tensors = np.broadcast_to(tensors, offsets.shape[:-1] + (3, 3))
    # T = [I, -S(p)]:  T^T k T = [[k, -k S], [S k, -S k S]]  (S^T = -S)
    s = skew(offsets)
    ks = tensors @ s
    out = np.empty(offsets.shape[:-2] + (6, 6))
    out[..., :3, :3] = tensors.sum(axis=-3)
    out[..., :3, 3:] = -ks.sum(axis=-3)
    out[..., 3:, :3] = np.swapaxes(out[..., :3, 3:], -1, -2)
    out[..., 3:, 3:] = -(s @ ks).sum(axis=-3)
    return out


def batch_modes(m, k):
    """Undamped modes of many systems with one vectorized solve.

    Parameters
    ----------
    m, k : (N, 6, 6) float (``m`` may also be (6, 6), shared)

    Returns
    -------
    frequencies_hz : (N, 6) float, ascending
    vectors : (N, 6, 6) float, mass-normalized columns, largest DOF positive
    """
    m = np.asarray(m, float)
    k = np.asarray(k, float)
    l_inv = np.linalg.inv(np.linalg.cholesky(m))
    a = l_inv @ k @ np.swapaxes(l_inv, -1, -2)
    a = 0.5 * (a + np.swapaxes(a, -1, -2))
    w, y = np.linalg.eigh(a)
    v = np.swapaxes(l_inv, -1, -2) @ y
    freq = np.sqrt(np.clip(w, 0, None)) / (2 * np.pi)
    return freq, _sign_largest_positive(v)

"""Mount orientation: three rotations about the FIXED reference axes.

ENGSIM (thesis chapter 4) orients a mount by rotating its local axes
P (compression), Q (lateral), R (fore/aft), initially aligned with X, Y, Z,
first about X by ``theta_x``, then about the fixed Y by ``theta_y``, then about
the fixed Z by ``theta_z``, each by the right-hand rule.

In active form this is ``Q = Rz(theta_z) @ Ry(theta_y) @ Rx(theta_x)`` with the
usual right-handed matrices; the columns of ``Q`` are the P, Q, R axes written
in reference coordinates and a mount's stiffness in reference axes is
``Q @ diag(kp, kq, kr) @ Q.T``.  The matrices printed in chapter 4 are the
transposes (passive forms) of these, so the thesis's Eq. 29 ``[R]=[Rz][Ry][Rx]``
used literally in Eq. 30 gives a different (wrong) stiffness matrix; the
printed Appendix A stiffness matrix is reproduced by
``K = ([Rx][Ry][Rz])^T diag ([Rx][Ry][Rz])`` with the printed matrices, which is
the same thing as above.
"""

from __future__ import annotations

import itertools

import numpy as np

__all__ = ["rot_x", "rot_y", "rot_z", "mount_rotation", "angles_from_rotation", "skew", "principal_axes",
           "principal_axes_mismatch_deg", "best_axis_assignment"]


def rot_x(a):
    """Active right-hand rotation by ``a`` rad about X, shape (..., 3, 3)."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def rot_y(a):
    """Active right-hand rotation by ``a`` rad about Y, shape (..., 3, 3)."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def rot_z(a):
    """Active right-hand rotation by ``a`` rad about Z, shape (..., 3, 3)."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def mount_rotation(angles_deg):
    """Rotation whose columns are a mount's P, Q, R axes in reference coordinates.

    Parameters
    ----------
    angles_deg : (..., 3) float, degrees
        ``theta_x, theta_y, theta_z``, applied about the fixed X, then Y, then Z.

    Returns
    -------
    (..., 3, 3) float
    """
    a = np.radians(np.asarray(angles_deg, dtype=float))
    return rot_z(a[..., 2]) @ rot_y(a[..., 1]) @ rot_x(a[..., 0])


def skew(r):
    """Cross-product matrix: ``skew(r) @ v == np.cross(r, v)``; shape (..., 3, 3)."""
    r = np.asarray(r, dtype=float)
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    o = np.zeros_like(x)
    return np.stack([np.stack([o, -z, y], -1), np.stack([z, o, -x], -1), np.stack([-y, x, o], -1)], -2)


def angles_from_rotation(rotation) -> np.ndarray:
    """Inverse of :func:`mount_rotation`: angles (deg) about fixed X, Y, Z.

    ``theta_y`` is returned in [-90, 90]; at +-90 (gimbal lock) ``theta_x`` is 0.
    """
    r = np.asarray(rotation, float)
    b = -np.arcsin(np.clip(r[..., 2, 0], -1.0, 1.0))
    a = np.arctan2(r[..., 2, 1], r[..., 2, 2])
    c = np.arctan2(r[..., 1, 0], r[..., 0, 0])
    lock = np.isclose(np.abs(r[..., 2, 0]), 1.0, atol=1e-12)
    a = np.where(lock, 0.0, a)
    c = np.where(lock, np.arctan2(-r[..., 0, 1], r[..., 1, 1]), c)
    return np.degrees(np.stack([a, b, c], -1))


def best_axis_assignment(score) -> list:
    """Permutation p of 0..2 maximizing sum(score[i, p[i]])."""
    return list(max(itertools.permutations(range(3)), key=lambda p: sum(score[i, p[i]] for i in range(3))))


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
    best = best_axis_assignment(cos)
    return float(max(np.degrees(np.arccos(np.clip(cos[i, best[i]], -1, 1))) for i in range(3)))

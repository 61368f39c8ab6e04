"""Intrinsic properties of inertia and stiffness (thesis chapter 5), plus the
kinetic-energy distribution that modern mount-design tools report.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from engsim.analysis import kernel
from engsim.errors import ModelError
from engsim.model.system import DEFAULT_STATIC_RATIO, EngineSystem
from engsim.model.orientation import best_axis_assignment, principal_axes, principal_axes_mismatch_deg, skew

__all__ = [
    "kinetic_energy_percent", "KE_CONVENTIONS", "ElasticTorqueRollAxis", "elastic_torque_roll_axis",
    "axis_angle_deg", "projected_angles_deg", "axis_frame", "ElasticAxes", "elastic_axes", "torque_roll_axis",
    "StaticDeflection", "static_deflection", "mount_forces", "mount_moments", "principal_axes",
    "principal_axes_mismatch_deg",
]


#: The two kinetic-energy conventions: the full mass matrix (ENGSIM's successors' default;
#: with products of inertia a share can be slightly negative) or its diagonal only
#: (shares never negative; what some tools report).
KE_CONVENTIONS = ("full", "diagonal")


def kinetic_energy_percent(m: np.ndarray, vectors: np.ndarray, *, mass: str = "full") -> np.ndarray:
    """Percent of each mode's kinetic energy in each DOF.

    Term ``(i, j)`` of the result is ``100 * a_j (M a)_j / (a^T M a)`` for mode
    ``a = vectors[:, i]``: the full mass matrix is used, so with products of
    inertia a term can be slightly negative; each row sums to 100.  With
    ``mass="diagonal"`` only the diagonal of M is used: ``m_jj a_j^2 / sum``.

    Returns
    -------
    (..., 6n modes, 6n DOF) float, percent
    """
    if mass not in KE_CONVENTIONS:
        raise ModelError(f"unknown kinetic-energy convention {mass!r}", field="ke_mass",
                         hint=f"use {' or '.join(KE_CONVENTIONS)}")
    v = np.asarray(vectors, float)
    m = np.asarray(m, float)
    if mass == "diagonal":
        m = np.diagonal(m, axis1=-2, axis2=-1)[..., None] * np.eye(m.shape[-1])
    mv = m @ v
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
    best = best_axis_assignment(np.abs(rows).T)  # reference axis i -> the row closest to it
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
        raise ModelError(f"torque axis must be a non-zero 3-vector, got {axis!r}", field="crank_axis")
    d = np.linalg.solve(np.asarray(inertia, float), axis / np.linalg.norm(axis))
    d /= np.linalg.norm(d)
    return d if d @ axis >= 0 else -d


@dataclass(frozen=True)
class ElasticTorqueRollAxis:
    """The axis about which the engine turns statically under a torque about the crank axis (eTRA).

    Attributes
    ----------
    direction : (3,) float, unit
        Of the rotation ``K^-1 T`` for a unit torque ``T`` about the crank axis,
        signed along the crank axis.
    point : (3,) float, m
        The point of the axis nearest the C.G., measured from the C.G.
    cg_distance : float, m
        Distance of the C.G. from the axis (``|point|``).
    """

    direction: np.ndarray
    point: np.ndarray
    cg_distance: float


def elastic_torque_roll_axis(k: np.ndarray, crank_axis=(0.0, 1.0, 0.0)) -> ElasticTorqueRollAxis:
    """eTRA from the (6, 6) stiffness ``k`` at the C.G.

    The static motion under a unit torque about ``crank_axis`` is
    ``x = k^-1 [0, T]``: rotation ``theta``, translation ``t``.  Points
    ``p`` (from the C.G.) with ``t + theta x p`` along ``theta`` lie on the
    axis; the nearest to the C.G. is ``p = theta x t / |theta|^2``.
    """
    axis = np.asarray(crank_axis, float)
    axis = axis / np.linalg.norm(axis)
    x = np.linalg.solve(np.asarray(k, float), np.concatenate([np.zeros(3), axis]))
    t, theta = x[:3], x[3:]
    n2 = theta @ theta
    p = np.cross(theta, t) / n2
    d = theta / np.sqrt(n2)
    return ElasticTorqueRollAxis(direction=d if d @ axis >= 0 else -d, point=p, cg_distance=float(np.linalg.norm(p)))


def axis_angle_deg(a, b) -> float:
    """Angle (degrees, 0..90) between two axis directions (sign-free)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    c = abs(a @ b) / (np.linalg.norm(a) * np.linalg.norm(b))
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def projected_angles_deg(a, b) -> dict:
    """Angles between the projections of two axes on the XY, YZ and ZX planes (degrees, 0..90)."""
    out = {}
    for name, (i, j) in (("xy", (0, 1)), ("yz", (1, 2)), ("zx", (2, 0))):
        pa, pb = np.array([a[i], a[j]]), np.array([b[i], b[j]])
        if np.linalg.norm(pa) < 1e-12 or np.linalg.norm(pb) < 1e-12:
            out[name] = None  # an axis normal to the plane has no projected direction
        else:
            out[name] = axis_angle_deg(pa, pb)
    return out


def axis_frame(direction, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """(3, 3) rows: the axis; the unit normal to it in the plane of the axis and ``up``, pointing up; their
    cross product.  ``up``: the file's upward direction (default Z, ENGSIM's)."""
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    z = np.asarray(up, float)
    z = z / np.linalg.norm(z)
    n = z - (z @ d) * d
    if np.linalg.norm(n) < 1e-12:  # the axis is vertical: the plane is undefined; use the reference axis
        e = np.eye(3)[int(np.argmin(np.abs(d)))]  # least along it (X for a Z axis, as ENGSIM's frame had)
        n = e - (e @ d) * d
    n = n / np.linalg.norm(n)
    return np.array([d, n, np.cross(d, n)])


@dataclass(frozen=True)
class StaticDeflection:
    """Static deflection under the weight of every body (thesis Eq. 36).

    Attributes
    ----------
    ratio : float
        Dynamic / static stiffness ratio used (of every mount without its own).
    x : (6n,) float, m and rad
        Every body's C.G. deflection, body after body, under gravity along ``-up``.
    mounts : (m, 3) float, m, reference axes
        Each mount's relative deflection (carried side minus base side).
    mount_ratios : (m,) float, optional
        Each mount's ratio (:meth:`EngineSystem.static_ratios`); empty: ``ratio`` for all.
    """

    ratio: float
    x: np.ndarray
    mounts: np.ndarray
    mount_ratios: tuple = ()

    @property
    def uniform(self) -> bool:
        """True when every mount has the ratio ``ratio``."""
        return all(r == self.ratio for r in self.mount_ratios)

    @property
    def cg(self) -> np.ndarray:
        """(6,) m and rad: the engine's C.G. deflection."""
        return self.x[:6]

    @property
    def bodies(self) -> np.ndarray:
        """(n, 6) m and rad: each body's C.G. deflection."""
        return self.x.reshape(-1, 6)


#: Fixed-point iterations of the preload correction; the correction is ~3 %
#: of the rotation for the bundled example and converges by a factor ~30 per
#: iteration, so 8 iterations reach round-off.
_PRELOAD_ITERATIONS = 8


def preload_stiffness_matrix(system: EngineSystem, x: np.ndarray, *, ratio=1.0) -> np.ndarray:
    """(6n, 6n): geometric stiffness of the mount forces in the deflected state ``x``.

    Each mount's force ``F = -k u`` on its carried body (``u`` its relative
    deflection at ``x``; ``-F`` on the base) acts along a line through the
    carried-side attachment point and rotates with the base's axes (how
    MuJoCo's tendon mounts act).  To first order in the motion:

    - the carried body's lever arm ``p_c`` rotates: moment ``S(F) S(p_c) theta_c``;
    - the base's lever arm to that point moves: moment ``S(F) (t_c - t_b - S(p_c) theta_c)``;
    - the force turns with the base: ``dF = -(S(F) + k S(u)) theta_b`` on the
      carried body at ``p_c`` and its negative on the base at ``p_b``.

    For a body on ground only the first term is left (ENGSIM's engine):
    the "pendulum" effect of a weight carried below or above the C.G.
    ``ratio``: one for every mount or (m,) one per mount (static rates = rates / ratio).
    """
    ratios = np.broadcast_to(np.asarray(ratio, float), (system.n_mounts,))
    arr = kernel.SystemArrays.from_system(system)
    lay = arr.layout
    nd = lay.n_coordinates
    u = kernel.relative_deflection(arr, np.asarray(x, float)[None, :, None])[0, :, :, 0]  # (m, 3)
    kg = np.zeros((nd, nd))
    for j, mount in enumerate(system.mounts):
        k = mount.stiffness_tensor / ratios[j]
        f = -k @ u[j]
        sf = skew(f)
        b, c = lay.base[j], lay.carried[j]
        pos = np.array(mount.position)
        sp_c = skew(pos - np.array(system.all_bodies[c].cg))
        ct, cr = slice(6 * c, 6 * c + 3), slice(6 * c + 3, 6 * c + 6)
        kg[cr, cr] -= sf @ sp_c
        if b < 0:
            continue
        sp_b = skew(pos - np.array(system.all_bodies[b].cg))
        bt, br = slice(6 * b, 6 * b + 3), slice(6 * b + 3, 6 * b + 6)
        # base moment arm to the carried-side point: dM_b = S(F)(t_c - t_b) - S(F) S(p_c) theta_c
        kg[br, ct] -= sf
        kg[br, bt] += sf
        kg[br, cr] += sf @ sp_c
        # the force turns with the base: dF = A theta_b
        a = -(sf + k @ skew(u[j]))
        kg[ct, br] -= a
        kg[cr, br] -= sp_c @ a
        kg[bt, br] += a
        kg[br, br] += sp_b @ a
    return kg


def gravity_load(system: EngineSystem) -> np.ndarray:
    """(6n,) N: every body's weight at its C.G., along ``-system.up`` (ENGSIM: -Z)."""
    return kernel.gravity_load(kernel.SystemArrays.from_system(system))[0]


def static_deflection(system: EngineSystem, *, ratio: float | None = None,
                      preload_stiffness: bool = False) -> StaticDeflection:
    """Deflection of every body and mount under gravity (along ``-system.up``), with static rates =
    dynamic / ratio, each mount's ratio from :meth:`EngineSystem.static_ratios` (``ratio``, a command's
    ``--ratio``, overrides the file's default but not a mount's own; None: the file's, else 1.4).

    ENGSIM's (thesis Eq. 36) is the default: ``x = K_static^-1 F`` (the batched
    kernel's, N = 1).  With ``preload_stiffness=True`` the geometric stiffness
    of the mount forces is added (:func:`preload_stiffness_matrix`): the
    forces act at points that rotate with the bodies, which ENGSIM's linear
    model ignores and a nonlinear simulation under gravity (MuJoCo) includes.
    Solved by fixed-point iteration on the forces.
    """
    if ratio is not None and not (np.isfinite(ratio) and ratio > 0):
        raise ModelError(f"dynamic/static stiffness ratio must be positive, got {ratio!r}", field="ratio")
    ratios = system.static_ratios(override=ratio)
    common = float(ratio) if ratio is not None else (
        system.static_ratio if system.static_ratio is not None else DEFAULT_STATIC_RATIO)
    arr = kernel.SystemArrays.from_system(system)
    sol = kernel.solve_batch(arr, ratio=ratios, keep_matrices=preload_stiffness)
    if not sol.ok[0]:
        from engsim.analysis.linear import SINGULAR_HINT
        raise ModelError(sol.error[0], field="mounts", hint=SINGULAR_HINT)
    x = sol.static[0]
    if preload_stiffness:
        from engsim.model.system import require_full
        require_full(system, "the static deflection with the preload's geometric stiffness")
        if np.all(ratios == ratios[0]):
            k_static = sol.stiffness[0] / ratios[0]  # the K the kernel assembled, not a second assembly
        else:
            soft = arr.copy()
            soft.rates = arr.rates / ratios[None, :, None]
            k_static = kernel.assemble(soft)[0]
        load = gravity_load(system)
        for _ in range(_PRELOAD_ITERATIONS):
            x = np.linalg.solve(k_static + preload_stiffness_matrix(system, x, ratio=ratios), load)
    u = kernel.relative_deflection(arr, x[None, :, None])[0, :, :, 0]
    return StaticDeflection(ratio=common, x=x, mounts=u, mount_ratios=tuple(float(r) for r in ratios))


def preload_turn(system: EngineSystem, motion: np.ndarray) -> np.ndarray | None:
    """(m, 3, k) N: how the motions ``motion`` (6n, k) of the system's DOF turn each mount's preload with its
    base body (:attr:`EngineSystem.preload_forces`, global axes): ``dphi_base x F0``, zero for mounts on
    ground; None when the system carries no preload forces.  Real or complex (a forced response)."""
    if system.preload_forces is None:
        return None
    f0 = np.asarray(system.preload_forces, float)
    x = np.asarray(motion)
    out = np.zeros((system.n_mounts, 3, x.shape[1]), dtype=np.result_type(x, float))
    for j, (b, _) in enumerate(system.topology):
        if b >= 0:
            out[j] = np.cross(x[6 * b + 3:6 * b + 6].T, f0[j]).T
    return out


def mount_forces(system: EngineSystem, vectors: np.ndarray) -> np.ndarray:
    """Normalized forces that each mode's motion sends through each mount.

    For mode shape ``x`` the force through mount i is ``k_i u_i(x)``, its
    stiffness times its relative deflection (thesis Eq. 37, translational
    part); at an operating point (a tangent system with ``preload_forces``)
    plus the preload turned with a mount's base body (:func:`preload_turn`),
    which makes it the derivative of the mount's global force.  For each mode
    all components and resultants are divided by the largest resultant,
    keeping signs: use largest-DOF normalized shapes to get ENGSIM's signs.

    Returns
    -------
    (6n modes, m mounts, 4) float: FX, FY, FZ, resultant
    """
    arr = kernel.SystemArrays.from_system(system)
    v = kernel.expand_rows(arr.layout, np.asarray(vectors, float))  # free-DOF shapes on the 6n coordinates
    tens = kernel.mount_stiffness_tensors(arr.rates, arr.angles)[0]  # (m, 3, 3)
    f = tens @ kernel.relative_deflection(arr, v[None])[0]  # (m, 3, modes)
    turn = preload_turn(system, v)
    if turn is not None:
        f = f + turn
    out = np.empty((v.shape[1], system.n_mounts, 4))
    out[..., :3] = np.transpose(f, (2, 0, 1))
    out[..., 3] = np.linalg.norm(out[..., :3], axis=-1)
    top = out[:, :, 3].max(axis=1)
    out /= np.where(top > 0, top, 1.0)[:, None, None]  # a mode no mount's translation carries: zeros
    return out


def mount_moments(system: EngineSystem, vectors: np.ndarray) -> np.ndarray:
    """Normalized moments that each mode's motion sends through each mount's rotational rates:
    ``Q diag(k_r) Q^T (theta_carried - theta_base)`` per mode, divided by the mode's largest resultant moment
    (zeros where no mount has rotational rates).

    Returns
    -------
    (6n modes, m mounts, 4) float: MX, MY, MZ, resultant
    """
    arr = kernel.SystemArrays.from_system(system)
    v = np.asarray(vectors, float)
    if not arr.has_rotational():
        return np.zeros((v.shape[1], system.n_mounts, 4))
    tens = kernel.mount_stiffness_tensors(arr.rotational_rates, arr.angles)[0]
    if getattr(system, "is_reduced", False):  # bodies with held DOF: per-body 6-vectors, held entries 0
        v = np.swapaxes(system.expand(v.T), 0, 1)
    return kernel.mount_moments(tens, kernel.relative_rotation(v, tuple(zip(arr.layout.base, arr.layout.carried))))



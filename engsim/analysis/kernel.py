"""The batched analytic kernel: N systems of n rigid bodies joined by m mounts.

Every analytic output that a batch needs (mass and stiffness assembly, the
undamped modes, the singular-stiffness test, the kinetic-energy table, the
static deflection and the normalized mount forces) is computed here, on
arrays with a leading batch axis; design studies call it with N in the tens of
thousands.  :func:`engsim.solve` runs its small-system path,
:func:`solve_small`: the same formulas on one system without the batch axis
(index arrays precomputed per layout), identical to :func:`solve_batch` with
N = 1 to round-off (tested to 1e-12), a few times faster for one system.

Coordinates: body after body, the six DOF ``x y z rx ry rz`` of each body
at its C.G. in reference axes (:data:`engsim.model.DOF_NAMES`), so a system
has 6n DOF.  A mount at ``p`` between base ``b`` and carried body ``c`` has
the relative deflection ``u = T(p - cg_c) x_c - T(p - cg_b) x_b`` (the motion
of the carried-side attachment point relative to the base side; ground does
not move), with ``T(r) = [I, -skew(r)]``, and adds ``G^T k G`` to K.  A mount's rotational rates
(``SystemArrays.rotational_rates``, about its P, Q, R axes) add ``k_r = Q diag(k_rot) Q^T`` to the rotation
blocks of its two bodies and ``-k_r`` between them (:func:`rotational_stiffness`), in K, C and D alike; its
moments per mode are :func:`mount_moments`.

Bodies with fewer than six DOF (:attr:`Layout.free`): M, K (and the damping matrices) are assembled on the 6n
coordinates and the held DOF's rows and columns deleted (:func:`reduce`); modes, KE tables and the static
solve are on the free DOF, the static deflection and the mount motions from the expanded shapes (held
entries 0).  The singular-stiffness test is a rank test with a round-off tolerance (:data:`SINGULAR_RTOL`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
from dataclasses import dataclass

import numpy as np

from engsim.model.arrays import ROTATIONAL_OF, Layout, SystemArrays, check_ratio
from engsim.model.orientation import mount_rotation, skew
from engsim.model.system import DEFAULT_STATIC_RATIO  # noqa: F401  (the ratio solve_batch defaults to)
from engsim.model.system import GROUND, dof_names

#: Layout and SystemArrays (the batched model, no solving) live in engsim.model.arrays and are re-exported here.
__all__ = ["Layout", "SystemArrays", "BatchSolution", "assemble_mass", "assemble", "mount_transform",
           "solve_batch", "point_motion", "relative_deflection", "RIGID_BODY_MODE_RTOL", "SINGULAR_MESSAGE",
           "general_modes", "rigid_mode_rejections", "mount_stiffness_tensors", "sign_largest_positive",
           "largest_entry_index", "SmallSolution", "solve_small", "SINGULAR_RTOL", "GRADED_RTOL",
           "refine_soft_modes", "reduce", "expand_rows", "rotational_stiffness", "relative_rotation",
           "mount_moments"]

#: The rank test of the mass-normalized stiffness A = L^-1 K L^-T on the free DOF (K singular: a free
#: rigid-body mode): A is symmetric, so its eigenvalues (omega^2) are its singular values up to sign, and
#: ``eigh`` finds them with an absolute error of about c(n) * eps * ||A|| (backward stable; c(n) a small
#: multiple of n), on top of the assembly's round-off of the same order.  An omega^2 at or below
#: ``SINGULAR_RTOL * max |omega^2|`` cannot be told from zero (or is negative: K indefinite); 1e-13 is
#: 450 eps, above that round-off for systems up to ~50 DOF with a margin of ~8, so a K that is singular in
#: exact arithmetic (a free direction) is always refused, while a positive-definite K with stiff and soft
#: directions 1e12 apart (a guide spring, a tyre against a bushing) solves.
SINGULAR_RTOL = 1e-13

#: The name the singularity tolerance had (then a spread test at 1e-10); kept for the importers.
RIGID_BODY_MODE_RTOL = SINGULAR_RTOL

#: Modes whose omega^2 is below this fraction of the largest are taken from the flexibility form A^-1
#: (:func:`refine_soft_modes`): eigh's absolute error eps * ||A|| is then more than 2e-10 of their
#: omega^2 (at 1e-11, as for a 0.2 Hz mode beside a 50 kHz one, ~2e-5); above it eigh's values stand
#: as they are, so no ordinary system (the bundled examples' spread is 0.07) changes by a bit.
GRADED_RTOL = 1e-6

#: The text of the singular-stiffness rejection (single and batched paths).
SINGULAR_MESSAGE = "stiffness matrix is singular: the mounts leave a zero-frequency rigid-body mode free"


def mount_stiffness_tensors(rates, angles):
    """(N, m, 3, 3): Q diag(rates) Q^T in reference axes."""
    rot = mount_rotation(angles)
    return (rot * np.asarray(rates, float)[..., None, :]) @ np.swapaxes(rot, -1, -2)


def _offsets(arrays: SystemArrays, side) -> np.ndarray:
    """(N, m, 3): mount positions relative to the C.G. of each mount's ``side`` body (0 for ground)."""
    idx = np.asarray(side)
    cg = arrays.cg[:, np.maximum(idx, 0), :]
    return np.where((idx >= 0)[None, :, None], arrays.positions - cg, 0.0)


def assemble_mass(arrays: SystemArrays) -> np.ndarray:
    """(N, 6n, 6n) float: block diagonal, diag(m, m, m) and the inertia tensor of each body."""
    n_sys, nb = arrays.mass.shape
    m = np.zeros((n_sys, 6 * nb, 6 * nb))
    for b in range(nb):
        o = 6 * b
        for i in range(3):
            m[:, o + i, o + i] = arrays.mass[:, b]
        m[:, o + 3:o + 6, o + 3:o + 6] = arrays.inertia[:, b]
    return m


def _block(k, s1, s2):
    """(..., 6, 6): T(s1)^T k T(s2) with T = [I, -S], written out (S^T = -S)."""
    ks2 = k @ s2
    out = np.empty(k.shape[:-2] + (6, 6))
    out[..., :3, :3] = k
    out[..., :3, 3:] = -ks2
    out[..., 3:, :3] = s1 @ k
    out[..., 3:, 3:] = -(s1 @ ks2)
    return out


def assemble(arrays: SystemArrays, what: str = "rates", *, scale: float = 1.0) -> np.ndarray:
    """(N, 6n, 6n) float: the stiffness (``what="rates"``) or a damping matrix
    (``"viscous"``, ``"structural"``) of every system, each entry times ``scale``.

    The stiffness includes ``arrays.preload`` where there is one (not times ``scale``: the preload's
    geometric stiffness is the same static and dynamic).
    """
    if what == "rates" and arrays.preload is not None:
        plain = dataclasses.replace(arrays, preload=None)
        return assemble(plain, what, scale=scale) + arrays.preload[None]
    lay = arrays.layout
    values = getattr(arrays, what)
    if len(arrays) > 1 and _fixed_geometry(arrays):
        # K is linear in the values for fixed positions, angles and C.G.s:
        # one (N x 3m) by (3m x (6n)^2) product (no small-matrix loops)
        basis = _unit_basis(arrays)
        nd = lay.n_coordinates  # assembled on the 6n coordinates (reduce() deletes held DOF)
        out = (values.reshape(len(arrays), -1) @ basis).reshape(-1, nd, nd) * scale
    else:
        out = _assemble_general(arrays, values, scale)
    return _with_rotational(out, arrays, what, scale)


def _with_rotational(out, arrays: SystemArrays, what: str = "rates", scale: float = 1.0):
    """``out`` plus the mounts' rotational rates (or dampings, ``what``) times ``scale``, where there are any."""
    if not arrays.has_rotational(what):
        return out
    rot = getattr(arrays, ROTATIONAL_OF[what])
    return out + rotational_stiffness(mount_stiffness_tensors(rot if scale == 1.0 else rot * scale, arrays.angles),
                                      tuple(zip(arrays.layout.base, arrays.layout.carried)), out.shape[-1])


def rotational_stiffness(tensors, topology, n_dof) -> np.ndarray:
    """(..., 6n, 6n): the mounts' rotational stiffness (or damping) matrix from their (..., m, 3, 3) tensors
    ``Q diag(k_rot) Q^T`` (reference axes) and ``topology`` ((base, carried) body indices, -1: ground).

    A mount's moment on its carried body is ``-k (theta_c - theta_b)`` (small rotations; ``theta_b`` = 0 on
    ground), equal and opposite on its base: ``+k`` in the two rotational diagonal blocks, ``-k`` in the two
    blocks between them.
    """
    tensors = np.asarray(tensors, float)
    out = np.zeros(tensors.shape[:-3] + (n_dof, n_dof))
    for j, (b, c) in enumerate(topology):
        rc = slice(6 * c + 3, 6 * c + 6)
        t = tensors[..., j, :, :]
        out[..., rc, rc] += t
        if b >= 0:
            rb = slice(6 * b + 3, 6 * b + 6)
            out[..., rb, rb] += t
            out[..., rc, rb] -= t
            out[..., rb, rc] -= t
    return out


def relative_rotation(x, topology) -> np.ndarray:
    """(..., m, 3, K): each mount's carried-body rotation minus its base body's (0 on ground), reference axes,
    for motions ``x`` (..., 6n, K)."""
    xb = x.reshape(x.shape[:-2] + (-1, 6, x.shape[-1]))
    carried = np.array([c for _, c in topology], dtype=np.intp)
    base = np.array([b for b, _ in topology], dtype=np.intp)
    th = xb[..., carried, 3:, :] - np.where((base >= 0)[:, None, None], xb[..., np.maximum(base, 0), 3:, :], 0.0)
    return th


def _nonzero(top):
    """The per-mode largest resultants to divide by, 1 where a mode sends nothing through any mount (a mode
    that only turns a body on purely rotational mounts, or only translates it on purely rotational ones): its
    normalized forces (or moments) are then zeros, not NaN."""
    return np.where(top > 0, top, 1.0)


def mount_moments(tensors, theta) -> np.ndarray:
    """(..., modes, m, 4): each mount's moment ``Q diag(k_rot) Q^T (theta_c - theta_b)`` (reference axes MX,
    MY, MZ, and the resultant) for each mode, from (..., m, 3, 3) rotational tensors and (..., m, 3, modes)
    relative rotations, each mode divided by its largest resultant (as the mount forces, thesis Eq. 37);
    a mode whose mounts carry no moment has zeros."""
    mom = tensors @ theta  # (..., m, 3, modes)
    res = np.linalg.norm(mom, axis=-2)
    out = np.swapaxes(np.concatenate([np.swapaxes(mom, -1, -2), res[..., None]], axis=-1), -3, -2)
    top = out[..., 3].max(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return out / np.where(top > 0, top, 1.0)[..., None, None]


def _assemble_general(arrays, values, scale=1.0):
    lay = arrays.layout
    tens = mount_stiffness_tensors(values, arrays.angles)
    if scale != 1.0:
        tens = tens * scale
    n_sys, nb = arrays.mass.shape
    base = np.asarray(lay.base)
    carried = np.asarray(lay.carried)
    s_c = skew(_offsets(arrays, carried))
    s_b = skew(_offsets(arrays, base))
    out = np.zeros((n_sys, 6 * nb, 6 * nb))
    for b in range(nb):
        o = slice(6 * b, 6 * b + 6)
        on_c = np.flatnonzero(carried == b)
        on_b = np.flatnonzero(base == b)
        if on_c.size:
            out[:, o, o] += _block_sum(tens[:, on_c], s_c[:, on_c], s_c[:, on_c])
        if on_b.size:
            out[:, o, o] += _block_sum(tens[:, on_b], s_b[:, on_b], s_b[:, on_b])
    for j, (b, c) in enumerate(zip(lay.base, lay.carried)):
        if b < 0:
            continue
        blk = -_block(tens[:, j], s_c[:, j], s_b[:, j])  # (c, b): -T_c^T k T_b
        out[:, 6 * c:6 * c + 6, 6 * b:6 * b + 6] += blk
        out[:, 6 * b:6 * b + 6, 6 * c:6 * c + 6] += np.swapaxes(blk, -1, -2)
    return out


def _fixed_geometry(arrays: SystemArrays) -> bool:
    """True when positions, angles and C.G.s are the same in every case of the batch."""
    return all(bool(np.all(a == a[:1])) for a in (arrays.positions, arrays.angles, arrays.cg))


def _unit_basis(arrays: SystemArrays) -> np.ndarray:
    """(3m, (6n)^2): the matrix of each (mount, axis) with unit value, geometry of case 0."""
    m = arrays.layout.n_mounts
    one = arrays.take([0] * (3 * m))
    one.rates = np.zeros_like(one.rates)
    one.rates.reshape(3 * m, -1)[np.arange(3 * m), np.arange(3 * m)] = 1.0
    return _assemble_general(one, one.rates).reshape(3 * m, -1)


def _block_sum(k, s1, s2):
    """Sum over the mount axis (axis 1) of T(s1)^T k T(s2): (N, m, 3, 3) -> (N, 6, 6)."""
    ks2 = k @ s2
    out = np.empty(k.shape[:1] + (6, 6))
    out[:, :3, :3] = k.sum(axis=1)
    out[:, :3, 3:] = -ks2.sum(axis=1)
    out[:, 3:, :3] = (s1 @ k).sum(axis=1)
    out[:, 3:, 3:] = -(s1 @ ks2).sum(axis=1)
    return out


def mount_transform(arrays: SystemArrays) -> np.ndarray:
    """(N, m, 3, 6n): maps the DOF to each mount's relative deflection (reference axes)."""
    lay = arrays.layout
    n_sys, nb = arrays.mass.shape
    g = np.zeros((n_sys, lay.n_mounts, 3, 6 * nb))
    eye = np.eye(3)
    for side, sign in ((lay.carried, 1.0), (lay.base, -1.0)):
        s = skew(_offsets(arrays, side))
        for j, b in enumerate(side):
            if b < 0:
                continue
            g[:, j, :, 6 * b:6 * b + 3] += sign * eye
            g[:, j, :, 6 * b + 3:6 * b + 6] += -sign * s[:, j]
    return g


def largest_entry_index(vectors):
    """Row of each column's largest-magnitude entry (``(..., n, k)`` -> ``(..., k)``)."""
    return np.argmax(np.abs(vectors), axis=-2)


def sign_largest_positive(vectors):
    """The columns of ``vectors`` signed so that each one's largest-magnitude entry is positive."""
    idx = largest_entry_index(vectors)
    lead = np.take_along_axis(vectors, idx[..., None, :], axis=-2)
    return vectors * np.where(lead < 0, -1.0, 1.0)


def _chol_inverse(arrays: SystemArrays) -> np.ndarray:
    """(N, 6n, 6n): L^-1 of the block-diagonal mass matrix M = L L^T, blockwise."""
    n_sys, nb = arrays.mass.shape
    out = np.zeros((n_sys, 6 * nb, 6 * nb))
    l_rot = np.linalg.inv(np.linalg.cholesky(arrays.inertia))  # (N, n, 3, 3)
    inv_sqrt_m = 1.0 / np.sqrt(arrays.mass)
    for b in range(nb):
        o = 6 * b
        for i in range(3):
            out[:, o + i, o + i] = inv_sqrt_m[:, b]
        out[:, o + 3:o + 6, o + 3:o + 6] = l_rot[:, b]
    return out


@dataclass(frozen=True)
class BatchSolution:
    """The kernel's outputs for N systems of one layout (SI, DOF body after body).

    Attributes
    ----------
    layout : Layout
    ok : (N,) bool
        False where the system is rejected (singular or indefinite K; see ``error``).
    error : list of str
        Per system: ``""`` or why it was rejected.
    omega2 : (N, 6n) float, rad^2/s^2, ascending
    vectors : (N, 6n, 6n) float
        Mode shapes (columns), mass-normalized, largest DOF positive.
    kinetic_energy_percent : (N, 6n modes, 6n DOF) float
    static : (N, 6n) float, m and rad
        Static deflection of every body under gravity, static rates = rates / ratio.
    static_mounts : (N, m, 3) float, m
        Each mount's relative deflection in the static state (reference axes).
    mount_forces : (N, 6n modes, m, 4) float
        Per mode, each mount's force (FX, FY, FZ, resultant), divided by the
        mode's largest resultant (thesis Eq. 37).  Only with ``forces=True``.
    """

    layout: Layout
    ok: np.ndarray
    error: list
    omega2: np.ndarray
    vectors: np.ndarray
    kinetic_energy_percent: np.ndarray
    static: np.ndarray
    static_mounts: np.ndarray
    mount_forces: np.ndarray | None = None
    mass: np.ndarray | None = None
    stiffness: np.ndarray | None = None
    #: (N, 6n modes, m, 4): per mode, each mount's moment (MX, MY, MZ, resultant; reference axes) from its
    #: rotational rates, divided by the mode's largest resultant moment (zeros where no mount has
    #: rotational rates).  Only with ``forces=True``.
    mount_moments: np.ndarray | None = None

    @property
    def frequencies_hz(self) -> np.ndarray:
        return np.sqrt(np.clip(self.omega2, 0, None)) / (2 * np.pi)


def rigid_mode_rejections(omega2, vectors, dof_names):
    """The rank test (:data:`SINGULAR_RTOL`) of N systems' omega^2 (N, nf) and mode shapes (N, nf, nf):
    (ok (N,) bool, message per system naming the free direction, the lowest mode's largest DOF)."""
    top = np.max(np.abs(omega2), axis=-1)
    low = omega2[..., 0]
    with np.errstate(invalid="ignore"):
        bad = ~(np.isfinite(top) & (top > 0) & (low > SINGULAR_RTOL * top)) | ~np.all(np.isfinite(vectors),
                                                                                      axis=(-1, -2))
    errors = [""] * len(top)
    for i in np.flatnonzero(bad):
        v = vectors[i, :, 0]
        dof = dof_names[int(np.argmax(np.abs(v)))] if np.all(np.isfinite(v)) else "?"
        if dof != "?" and len({d.split(".", 1)[0] for d in dof_names}) == 1:  # one body: the bare DOF name
            dof = dof.split(".", 1)[-1]
        errors[i] = f"{SINGULAR_MESSAGE} (mostly {dof})"
    return ~bad, errors


def refine_soft_modes(a, w, y):
    """eigh's ``(w, y)`` of the symmetric (N, n, n) ``a`` with its soft modes (omega^2 below
    :data:`GRADED_RTOL` of the largest) taken from the flexibility form ``a^-1`` (its largest eigenvalues, which
    eigh finds to eps of ``||a^-1|| = 1 / omega^2_min``: relative accuracy for the soft modes, where ``a``'s own
    have eps * ||a|| absolute); the stiff modes' vectors are made orthogonal to them.  Cases without soft
    modes, or singular ones (the rank test refuses them), are returned as given."""
    top = np.max(np.abs(w), axis=-1)
    with np.errstate(invalid="ignore"):
        graded = np.isfinite(top) & (w[..., 0] > SINGULAR_RTOL * top) & (w[..., 0] < GRADED_RTOL * top)
    if not np.any(graded):
        return w, y
    w, y = w.copy(), y.copy()
    for i in np.flatnonzero(graded):
        soft = int(np.count_nonzero(w[i] < GRADED_RTOL * top[i]))
        try:
            c_inv = np.linalg.inv(np.linalg.cholesky(a[i]))
        except np.linalg.LinAlgError:
            continue
        f = c_inv.T @ c_inv
        mu, z = np.linalg.eigh(0.5 * (f + f.T))
        ys = z[:, ::-1][:, :soft]  # the largest flexibilities: the softest modes, ascending omega^2
        yk = y[i][:, soft:]
        yk = yk - ys @ (ys.T @ yk)
        yk = yk / np.linalg.norm(yk, axis=0)
        w[i, :soft] = 1.0 / mu[::-1][:soft]
        y[i] = np.concatenate([ys, yk], axis=1)
    return w, y


def reduce(layout: Layout, mat: np.ndarray) -> np.ndarray:
    """(..., 6n, 6n) -> (..., nf, nf): the held DOF's rows and columns deleted (as given without held DOF)."""
    if layout.free is None:
        return mat
    f = np.asarray(layout.free)
    return mat[..., f[:, None], f]


def expand_rows(layout: Layout, x: np.ndarray) -> np.ndarray:
    """(..., nf, K) -> (..., 6n, K): free-DOF columns in the coordinate layout, the held rows exactly 0."""
    if layout.free is None:
        return x
    out = np.zeros(x.shape[:-2] + (layout.n_coordinates, x.shape[-1]), dtype=x.dtype)
    out[..., np.asarray(layout.free), :] = x
    return out


#: Systems per chunk of a large batch; chunks run on a thread pool (numpy's
#: LAPACK and matmul loops release the GIL: 1.8x on 2 cores).
CHUNK = 8192


def point_motion(arrays: SystemArrays, x: np.ndarray, side) -> np.ndarray:
    """(N, m, 3, K): translation of each mount point as a point of its ``side`` body
    (``layout.base`` or ``layout.carried``; zero for ground) for motions ``x`` (N, 6n, K)."""
    idx = np.asarray(side)
    n_sys = x.shape[0]
    xb = x.reshape(n_sys, -1, 6, x.shape[-1])[:, np.maximum(idx, 0)]  # (N, m, 6, K)
    off = _offsets(arrays, idx)[..., None]  # (N, m, 3, 1)
    u = xb[:, :, :3] + np.cross(xb[:, :, 3:], off, axisa=-2, axisb=-2, axisc=-2)
    return np.where((idx >= 0)[None, :, None, None], u, 0.0)


def relative_deflection(arrays: SystemArrays, x: np.ndarray) -> np.ndarray:
    """(N, m, 3, K): each mount's carried-side motion relative to its base side, for ``x`` (N, 6n, K)."""
    lay = arrays.layout
    return point_motion(arrays, x, lay.carried) - point_motion(arrays, x, lay.base)


def solve_batch(arrays: SystemArrays, *, ratio=None, forces: bool = False,
                keep_matrices: bool = False, threads: int | None = None) -> BatchSolution:
    """Modes, KE table, static deflection (and mount forces) of N systems with one vectorized solve.

    Parameters
    ----------
    arrays : SystemArrays
    ratio : None, float or (m,) float
        Dynamic / static stiffness ratio for the static deflection (static
        rates = rates / ratio).  None: the arrays' own
        (:meth:`SystemArrays.static_ratios`: each mount's, else the file's,
        else 1.4); a float: a command's ``--ratio``, which replaces the file's
        but not a mount's own (the precedence of
        :meth:`EngineSystem.static_ratios`, so ``solve_batch`` and ``solve``
        agree); (m,): exactly these, one per mount.  Gravity acts along
        ``-arrays.up``.
    forces : bool
        Also compute the normalized mount forces of every mode.
    keep_matrices : bool
        Keep M and K (N, 6n, 6n) in the result.
    threads : int, optional
        Threads for batches over :data:`CHUNK` systems (default: all cores).

    Notes
    -----
    Rejected systems (``ok`` False) have their numbers computed anyway (they
    may be NaN or meaningless); the single-system path raises instead.
    """
    if ratio is None or np.ndim(ratio) == 0:
        ratio = arrays.static_ratios(override=ratio)
    ratio = check_ratio(ratio, arrays.layout.n_mounts)
    n = len(arrays)
    workers = threads or os.cpu_count() or 1
    if n <= CHUNK or workers == 1:
        return _solve_chunk(arrays, ratio, forces, keep_matrices,
                            _shared(arrays) if n > 1 and not arrays.layout.is_reduced else None)
    from concurrent.futures import ThreadPoolExecutor
    from engsim.util.blas import one_blas_thread
    shared = _shared(arrays) if not arrays.layout.is_reduced else None
    chunks = [np.arange(s, min(s + CHUNK, n)) for s in range(0, n, CHUNK)]
    # the chunks' products are small (8192 x 3m by 3m x 36): OpenBLAS threads of their own only contend
    # with the pool's (2 cores: 0.50 s -> 0.32 s for 100,000 systems)
    with one_blas_thread(), ThreadPoolExecutor(workers) as pool:
        parts = list(pool.map(lambda idx: _solve_chunk(arrays.take(idx), ratio, forces, keep_matrices, shared),
                              chunks))
    cat = lambda name: (None if getattr(parts[0], name) is None  # noqa: E731
                        else np.concatenate([getattr(p, name) for p in parts]))
    return BatchSolution(layout=arrays.layout, ok=cat("ok"), error=[e for p in parts for e in p.error],
                         omega2=cat("omega2"), vectors=cat("vectors"),
                         kinetic_energy_percent=cat("kinetic_energy_percent"), static=cat("static"),
                         static_mounts=cat("static_mounts"), mount_forces=cat("mount_forces"), mass=cat("mass"),
                         stiffness=cat("stiffness"), mount_moments=cat("mount_moments"))


def gravity_load(arrays: SystemArrays) -> np.ndarray:
    """(N, 6n) N: every body's weight at its C.G., along ``-up``."""
    n_sys, nb = arrays.mass.shape
    load = np.zeros((n_sys, 6 * nb))
    up = np.asarray(arrays.up, float)
    for a in range(3):
        if up[a] != 0.0:
            load[:, a::6] = -arrays.mass * arrays.gravity * up[a]
    return load


@dataclass(frozen=True)
class _Shared:
    """What every case of a batch shares, computed once: the unit-rate basis of K
    (fixed geometry), L^-1 of M (fixed masses), and L^-1 K_j L^-T of each basis matrix (both)."""

    basis: np.ndarray | None
    l_inv: np.ndarray | None
    a_basis: np.ndarray | None
    g: np.ndarray | None = None  # (3m, 6n) mount transform (fixed geometry)


def _shared(arrays: SystemArrays) -> _Shared:
    basis = _unit_basis(arrays) if _fixed_geometry(arrays) else None
    fixed_mass = bool(np.all(arrays.mass == arrays.mass[:1])) and bool(np.all(arrays.inertia == arrays.inertia[:1]))
    l_inv = _chol_inverse(arrays.take([0]))[0] if fixed_mass else None
    a_basis = None
    if basis is not None and l_inv is not None:
        nd = arrays.layout.n_dof
        b = basis.reshape(-1, nd, nd)
        a_basis = (l_inv @ b @ l_inv.T).reshape(b.shape[0], -1)
    g = mount_transform(arrays.take([0]))[0].reshape(-1, arrays.layout.n_dof) if basis is not None else None
    return _Shared(basis=basis, l_inv=l_inv, a_basis=a_basis, g=g)


def _ke_percent(arrays, v) -> np.ndarray:
    """(N, modes, 6n) each mode's kinetic energy by DOF, percent: M is block diagonal, so (M v) per body
    without forming M."""
    n_sys, nb = arrays.mass.shape
    nd = 6 * nb
    vb = v.reshape(n_sys, nb, 6, -1)
    mv = np.empty_like(vb)
    mv[:, :, :3] = arrays.mass[:, :, None, None] * vb[:, :, :3]
    mv[:, :, 3:] = arrays.inertia @ vb[:, :, 3:]
    num = (vb * mv).reshape(n_sys, nd, -1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return 100.0 * np.swapaxes(num / num.sum(axis=-2, keepdims=True), -1, -2)


def _solve_chunk_reduced(arrays, ratio, forces, keep_matrices) -> BatchSolution:
    """:func:`_solve_chunk` for a layout with held DOF: M, K (and the preload) assembled on the 6n
    coordinates, the held rows and columns deleted, the modes, KE table and static deflection on the free
    DOF; the static deflection (N, 6n) and the mount motions from the expanded shapes (held entries 0)."""
    lay = arrays.layout
    n_sys = len(arrays)
    nd = lay.n_coordinates
    free = np.asarray(lay.free)
    mass = reduce(lay, assemble_mass(arrays))
    k = reduce(lay, assemble(arrays))
    if arrays.preload is not None:
        w, v = general_modes(mass, k)
    else:
        l_inv = np.linalg.inv(np.linalg.cholesky(mass))
        w, v = _normalized_modes(l_inv @ k @ np.swapaxes(l_inv, -1, -2), l_inv)
    ok, errors = rigid_mode_rejections(w, v, lay.dof_names)
    num = v * (mass @ v)
    with np.errstate(invalid="ignore", divide="ignore"):
        ke = 100.0 * np.swapaxes(num / num.sum(axis=-2, keepdims=True), -1, -2)
    soft = arrays.copy()  # the static rates: every rate, translational and rotational, over its ratio
    div = np.asarray(ratio, float)[None, :, None] if np.ndim(ratio) else ratio
    soft.rates = arrays.rates / div
    soft.rotational_rates = arrays.rotational_rates / div
    k_static = reduce(lay, assemble(soft))
    static = np.full((n_sys, nd), np.nan)
    good = ok & np.all(np.isfinite(k_static), axis=(-1, -2))
    if np.any(good):
        static[good] = 0.0
        static[np.ix_(np.flatnonzero(good), free)] = np.linalg.solve(
            k_static[good], gravity_load(arrays)[good][:, free][..., None])[..., 0]
    static_mounts = relative_deflection(arrays, static[..., None])[..., 0]
    mf = mm = None
    if forces:
        f = mount_stiffness_tensors(arrays.rates, arrays.angles) @ relative_deflection(arrays, expand_rows(lay, v))
        res = np.linalg.norm(f, axis=-2)
        mf = np.swapaxes(np.concatenate([np.swapaxes(f, -1, -2), res[..., None]], axis=-1), 1, 2)
        with np.errstate(invalid="ignore", divide="ignore"):
            mf = mf / _nonzero(mf[..., 3].max(axis=-1))[..., None, None]
        mm = _batch_moments(arrays, expand_rows(lay, v))
    return BatchSolution(layout=lay, ok=ok, error=errors, omega2=w, vectors=v, kinetic_energy_percent=ke,
                         static=static, static_mounts=static_mounts, mount_forces=mf, mount_moments=mm,
                         mass=mass if keep_matrices else None, stiffness=k if keep_matrices else None)


def _solve_chunk(arrays, ratio, forces, keep_matrices, shared=None) -> BatchSolution:
    if arrays.layout.free is not None:
        return _solve_chunk_reduced(arrays, ratio, forces, keep_matrices)
    if arrays.preload is not None:
        return _solve_chunk_preloaded(arrays, ratio, forces, keep_matrices)
    lay = arrays.layout
    n_sys, nb = arrays.mass.shape
    nd = 6 * nb
    rates = arrays.rates.reshape(n_sys, -1)
    k = None
    rotational = arrays.has_rotational()
    if shared is not None and shared.a_basis is not None and not rotational:
        a = (rates @ shared.a_basis).reshape(-1, nd, nd)  # L^-1 K L^-T directly, one GEMM
        l_inv = shared.l_inv
    else:
        k = _with_rotational((rates @ shared.basis).reshape(-1, nd, nd), arrays) \
            if shared is not None and shared.basis is not None else assemble(arrays)
        l_inv = shared.l_inv if shared is not None and shared.l_inv is not None else _chol_inverse(arrays)
        a = l_inv @ k @ np.swapaxes(l_inv, -1, -2)
    w, v = _normalized_modes(a, l_inv)
    ok, errors = rigid_mode_rejections(w, v, lay.dof_names)
    ke = _ke_percent(arrays, v)
    # static: K_static^-1 F = ratio * V diag(1/omega^2) V^T F (V mass-normalized), gravity along -up
    load = gravity_load(arrays)
    if np.ndim(ratio) == 0:
        with np.errstate(invalid="ignore", divide="ignore"):
            q = np.einsum("sia,si->sa", v, load) / w
            static = ratio * np.einsum("sia,sa->si", v, q)
    else:  # per-mount ratios: K_static = sum of (rates / ratio) terms, solved directly
        soft = arrays.copy()
        soft.rates = arrays.rates / ratio[None, :, None]
        soft.rotational_rates = arrays.rotational_rates / ratio[None, :, None]
        k_static = _with_rotational((soft.rates.reshape(n_sys, -1) @ shared.basis).reshape(-1, nd, nd), soft) \
            if shared is not None and shared.basis is not None else assemble(soft)
        static = np.full((n_sys, nd), np.nan)
        good = ok & np.all(np.isfinite(k_static), axis=(-1, -2))
        if np.any(good):
            static[good] = np.linalg.solve(k_static[good], load[good][..., None])[..., 0]
    static[~ok] = np.nan
    if shared is not None and shared.g is not None:
        static_mounts = (static @ shared.g.T).reshape(n_sys, -1, 3)
    else:
        static_mounts = relative_deflection(arrays, static[..., None])[..., 0]
    mf = mm = None
    if forces:
        tens = mount_stiffness_tensors(arrays.rates, arrays.angles)
        f = tens @ relative_deflection(arrays, v)  # (N, m, 3, modes)
        res = np.linalg.norm(f, axis=-2)  # (N, m, modes)
        mf = np.concatenate([np.swapaxes(f, -1, -2), res[..., None]], axis=-1)  # (N, m, modes, 4)
        mf = np.swapaxes(mf, 1, 2)  # (N, modes, m, 4)
        with np.errstate(invalid="ignore", divide="ignore"):
            mf = mf / _nonzero(mf[..., 3].max(axis=-1))[..., None, None]
        mm = _batch_moments(arrays, v)
    return BatchSolution(layout=lay, ok=ok, error=errors, omega2=w, vectors=v, kinetic_energy_percent=ke,
                         static=static, static_mounts=static_mounts, mount_forces=mf, mount_moments=mm,
                         mass=assemble_mass(arrays) if keep_matrices else None,
                         stiffness=(k if k is not None else assemble(arrays)) if keep_matrices else None)


def _batch_moments(arrays: SystemArrays, v) -> np.ndarray:
    """(N, modes, m, 4): :func:`mount_moments` of every mode of every system (zeros without rotational rates)."""
    lay = arrays.layout
    if not arrays.has_rotational():
        return np.zeros((v.shape[0], v.shape[-1], lay.n_mounts, 4))
    topology = tuple(zip(lay.base, lay.carried))
    return mount_moments(mount_stiffness_tensors(arrays.rotational_rates, arrays.angles),
                         relative_rotation(v, topology))


def _normalized_modes(a, l_inv):
    """omega^2 (N, nd) and the mode shapes (N, nd, nd), largest entry positive, of the mass-normalized
    stiffness ``a = L^-1 K L^-T`` (symmetrized here; soft modes refined, :func:`refine_soft_modes`)."""
    a = 0.5 * (a + np.swapaxes(a, -1, -2))
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        w, y = np.linalg.eigh(a)
    w, y = refine_soft_modes(a, w, y)
    return w, sign_largest_positive(np.swapaxes(l_inv, -1, -2) @ y)


def general_modes(m, k):
    """Modes of ``K v = lambda M v`` with a possibly non-symmetric K, batched: (omega2 (N, 6n), vectors (N, 6n, 6n)).

    The general eigenproblem of ``L^-1 K L^-T`` (``M = L L^T``), eigenvalues ascending by their real part
    (their real parts returned); each vector turned so that its largest entry is real, its real part kept,
    mass-normalized (``v^T M v = 1``) and signed so that its largest DOF is positive (as
    :func:`engsim.analysis.operating_point.tangent_modes`).  For a real eigenvalue the eigenvector is real
    up to that phase, so nothing is lost; a complex pair (an eigenvalue's imaginary part is of the order of
    K's antisymmetric part, far below its real part for a mount system under drive torque) keeps its real
    parts.
    """
    low = np.linalg.cholesky(m)
    l_inv = np.linalg.inv(low)
    a = l_inv @ k @ np.swapaxes(l_inv, -1, -2)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        lam, y = np.linalg.eig(a)
    order = np.argsort(lam.real, axis=-1)
    lam = np.take_along_axis(lam, order, axis=-1)
    y = np.take_along_axis(y, order[..., None, :], axis=-1)
    vec = np.swapaxes(l_inv, -1, -2) @ y
    lead = np.take_along_axis(vec, np.argmax(np.abs(vec), axis=-2)[..., None, :], axis=-2)
    with np.errstate(invalid="ignore", divide="ignore"):
        v = (vec * (np.abs(lead) / lead)).real
        v = v / np.sqrt(np.einsum("...ia,...ij,...ja->...a", v, m, v))[..., None, :]
    return lam.real, sign_largest_positive(v)


def _solve_chunk_preloaded(arrays, ratio, forces, keep_matrices) -> BatchSolution:
    """:func:`_solve_chunk` with ``arrays.preload``: K = the mounts' K + the preload (non-symmetric in general).

    Modes from the general eigenproblem (:func:`general_modes`); the static deflection is that of the
    static tangent, ``(K_mounts / ratio + K_preload)^-1 F`` (the preload's geometric stiffness is the same
    static and dynamic), solved directly; mount forces as without a preload (the mounts' rates only).
    """
    lay = arrays.layout
    n_sys, nb = arrays.mass.shape
    nd = 6 * nb
    mass = assemble_mass(arrays)
    k = assemble(arrays)
    w, v = general_modes(mass, k)
    ok, errors = rigid_mode_rejections(w, v, lay.dof_names)
    ke = _ke_percent(arrays, v)
    soft = arrays.copy()
    div = np.asarray(ratio, float)[None, :, None] if np.ndim(ratio) else ratio
    soft.rates = arrays.rates / div
    soft.rotational_rates = arrays.rotational_rates / div
    k_static = assemble(soft)
    static = np.full((n_sys, nd), np.nan)
    good = ok & np.all(np.isfinite(k_static), axis=(-1, -2))
    if np.any(good):
        static[good] = np.linalg.solve(k_static[good], gravity_load(arrays)[good][..., None])[..., 0]
    static_mounts = relative_deflection(arrays, static[..., None])[..., 0]
    mf = mm = None
    if forces:
        f = mount_stiffness_tensors(arrays.rates, arrays.angles) @ relative_deflection(arrays, v)
        res = np.linalg.norm(f, axis=-2)
        mf = np.swapaxes(np.concatenate([np.swapaxes(f, -1, -2), res[..., None]], axis=-1), 1, 2)
        with np.errstate(invalid="ignore", divide="ignore"):
            mf = mf / _nonzero(mf[..., 3].max(axis=-1))[..., None, None]
        mm = _batch_moments(arrays, v)
    return BatchSolution(layout=lay, ok=ok, error=errors, omega2=w, vectors=v, kinetic_energy_percent=ke,
                         static=static, static_mounts=static_mounts, mount_forces=mf, mount_moments=mm,
                         mass=mass if keep_matrices else None, stiffness=k if keep_matrices else None)


def check_physical(arrays: SystemArrays) -> tuple:
    """Which cases are physical models, vectorized: (ok (N,) bool, reason per case).

    The checks of the model's dataclasses (finite values; mass > 0; inertia
    positive definite with principal moments meeting A + B >= C; rates and
    damping >= 0) on every case, so a
    batch never holds a model that :class:`EngineSystem` would refuse.
    """
    n = len(arrays)
    reasons = [""] * n
    ok = np.ones(n, dtype=bool)
    lay = arrays.layout

    def flag(mask, text):
        for i in np.flatnonzero(mask & ok):
            reasons[i] = text(i)
        ok[mask] = False

    finite = np.ones(n, dtype=bool)
    for f in SystemArrays._FIELDS:
        finite &= np.all(np.isfinite(getattr(arrays, f).reshape(n, -1)), axis=1)
    flag(~finite, lambda i: "a value is not finite")
    bad_mass = np.any(~(arrays.mass > 0), axis=1)
    flag(bad_mass, lambda i: f"{lay.body_names[int(np.argmin(arrays.mass[i]))]}.mass must be > 0")
    inertia = np.where(np.isfinite(arrays.inertia), arrays.inertia, 0.0)
    partial = np.zeros(lay.n_bodies, dtype=bool)  # bodies with a held rotation: only the free block is checked
    if lay.free is not None:
        held_rot = ~np.isin(np.arange(lay.n_coordinates), lay.free).reshape(lay.n_bodies, 6)[:, 3:]
        partial = held_rot.any(axis=1)
        if partial.any():
            inertia = inertia.copy()
            for b in np.flatnonzero(partial):
                for r in np.flatnonzero(held_rot[b]):
                    inertia[:, b, r, :] = inertia[:, b, :, r] = 0.0
                    inertia[:, b, r, r] = 1.0  # the free block's eigenvalues and 1
    with np.errstate(invalid="ignore"):
        if n > 1 and np.array_equal(inertia, np.broadcast_to(inertia[:1], inertia.shape)):
            eig = np.broadcast_to(np.linalg.eigvalsh(inertia[:1]), inertia.shape[:-1])  # one inertia (a rate study)
        else:
            eig = np.linalg.eigvalsh(inertia)
    flag(np.any(eig[..., 0] <= 0, axis=1),
         lambda i: f"{lay.body_names[int(np.argmin(eig[i, :, 0]))]}.inertia is not positive definite")
    from engsim.model.system import TRIANGLE_RTOL
    gap = np.where(partial, -np.inf, eig[..., 2] - eig[..., 0] - eig[..., 1] - TRIANGLE_RTOL * eig[..., 2])
    flag(np.any(gap > 0, axis=1),
         lambda i: f"{lay.body_names[int(np.argmax(gap[i]))]}.inertia: principal moments break A + B >= C")
    for f, what in (("rates", "rates"), ("viscous", "viscous"), ("structural", "structural"),
                    *((r, r) for r in ROTATIONAL_OF.values())):
        vals = getattr(arrays, f)
        flag(np.any(vals < 0, axis=(1, 2)),
             lambda i, vals=vals, what=what: f"{lay.mount_names[int(np.argmin(vals[i].min(axis=1)))]}.{what} "
                                             "has a negative entry")
    return ok, reasons


# ---------------------------------------------------------------------------------------------------------
# The small-system path: one system, no batch axis (engsim.solve).  The same operations as _solve_chunk with
# N = 1 (tested identical to 1e-12), on arrays without the batch axis, with index arrays precomputed per
# layout and no np.stack, moveaxis or cross: one 6-DOF system costs tens of array operations, not hundreds.

@dataclass(frozen=True)
class _SmallIndex:
    """One layout's index arrays (built once per layout): where M's and L^-1's entries go, which mounts each
    body carries and rests on."""

    carried: np.ndarray  # (m,) body carried by each mount
    base: np.ndarray  # (m,) its base body, 0 for ground (masked by on_ground)
    on_ground: np.ndarray  # (m,) bool
    on_c: tuple  # per body: the mounts that carry it
    on_b: tuple  # per body: the mounts that rest on it
    between: tuple  # (j, base, carried) of each mount between two bodies, in mount order
    mass_idx: np.ndarray  # (3n,) flat (6n, 6n) indices of the translational diagonal, body after body
    inertia_idx: np.ndarray  # (9n,) flat indices of the 3x3 rotational blocks
    columns: np.ndarray  # arange(6n)


_SMALL_INDEX_CACHE: dict = {}


def _small_index(n_bodies: int, topology: tuple) -> _SmallIndex:
    key = (n_bodies, topology)
    hit = _SMALL_INDEX_CACHE.get(key)
    if hit is not None:
        return hit
    nd = 6 * n_bodies
    base = np.array([b for b, _ in topology], dtype=np.intp)
    carried = np.array([c for _, c in topology], dtype=np.intp)
    out = _SmallIndex(
        carried=carried, base=np.maximum(base, 0), on_ground=base < 0,
        on_c=tuple(np.flatnonzero(carried == b) for b in range(n_bodies)),
        on_b=tuple(np.flatnonzero(base == b) for b in range(n_bodies)),
        between=tuple((j, b, c) for j, (b, c) in enumerate(topology) if b >= 0),
        mass_idx=np.array([(6 * b + i) * (nd + 1) for b in range(n_bodies) for i in range(3)], dtype=np.intp),
        inertia_idx=np.array([(6 * b + 3 + i) * nd + 6 * b + 3 + j for b in range(n_bodies)
                              for i in range(3) for j in range(3)], dtype=np.intp),
        columns=np.arange(nd))
    if len(_SMALL_INDEX_CACHE) > 256:
        _SMALL_INDEX_CACHE.clear()
    _SMALL_INDEX_CACHE[key] = out
    return out


_ROT_ONES = {}


def _rotations(angles_deg: np.ndarray) -> np.ndarray:
    """(m, 3, 3): :func:`engsim.model.orientation.mount_rotation` of (m, 3) angles, the same numbers (the same
    elementary rotations and products) without its 12 ``np.stack`` calls."""
    a = np.radians(angles_deg)
    m = a.shape[0]
    ones = _ROT_ONES.get(m)
    if ones is None:
        ones = np.zeros((3, m, 3, 3))
        ones[0, :, 0, 0] = ones[1, :, 1, 1] = ones[2, :, 2, 2] = 1.0
        _ROT_ONES[m] = ones
    r = ones.copy()
    c, s = np.cos(a[:, 0]), np.sin(a[:, 0])
    r[0, :, 1, 1] = r[0, :, 2, 2] = c
    r[0, :, 1, 2], r[0, :, 2, 1] = -s, s
    c, s = np.cos(a[:, 1]), np.sin(a[:, 1])
    r[1, :, 0, 0] = r[1, :, 2, 2] = c
    r[1, :, 0, 2], r[1, :, 2, 0] = s, -s
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    r[2, :, 0, 0] = r[2, :, 1, 1] = c
    r[2, :, 0, 1], r[2, :, 1, 0] = -s, s
    return r[2] @ r[1] @ r[0]


def _skews(r: np.ndarray) -> np.ndarray:
    """(m, 3, 3): :func:`engsim.model.orientation.skew` of (m, 3) vectors."""
    out = np.zeros((r.shape[0], 3, 3))
    x, y, z = r[:, 0], r[:, 1], r[:, 2]
    out[:, 0, 1], out[:, 0, 2] = -z, y
    out[:, 1, 0], out[:, 1, 2] = z, -x
    out[:, 2, 0], out[:, 2, 1] = -y, x
    return out


def _small_stiffness(ix: _SmallIndex, tens, s_c, s_b, nd) -> np.ndarray:
    """(6n, 6n): :func:`_assemble_general` of one system, term for term and in its order (the same numbers)."""
    out = np.zeros((nd, nd))
    kc, ksc = tens, tens @ s_c  # the carried side's T_c^T k T_c for every mount at once
    sck, scksc = s_c @ kc, s_c @ ksc
    for b, (on_c, on_b) in enumerate(zip(ix.on_c, ix.on_b)):
        o = slice(6 * b, 6 * b + 6)
        for on, k_, ks, sk, sks in ((on_c, kc, ksc, sck, scksc), (on_b, None, None, None, None)):
            if not on.size:
                continue
            if k_ is None:  # the mounts resting on b: T_b^T k T_b
                k_ = tens[on]
                ks = k_ @ s_b[on]
                sk, sks = s_b[on] @ k_, s_b[on] @ ks
            else:
                k_, ks, sk, sks = k_[on], ks[on], sk[on], sks[on]
            blk = np.empty((6, 6))
            blk[:3, :3] = k_.sum(axis=0)
            blk[:3, 3:] = -ks.sum(axis=0)
            blk[3:, :3] = sk.sum(axis=0)
            blk[3:, 3:] = -sks.sum(axis=0)
            out[o, o] += blk
    for j, b, c in ix.between:
        blk = -_block(tens[j], s_c[j], s_b[j])  # (c, b): -T_c^T k T_b
        out[6 * c:6 * c + 6, 6 * b:6 * b + 6] += blk
        out[6 * b:6 * b + 6, 6 * c:6 * c + 6] += blk.T
    return out


@dataclass(frozen=True)
class SmallSolution:
    """:func:`solve_small`'s outputs for one system (the N = 1 slice of a :class:`BatchSolution`, no batch axis),
    with what the mount forces need kept for later (:meth:`mount_forces`).

    Attributes
    ----------
    ok : bool
    error : str
        ``""`` or why the system is rejected (as :attr:`BatchSolution.error`).
    omega2 : (6n,) float
    vectors : (6n, 6n) float
    kinetic_energy_percent : (6n modes, 6n DOF) float
    static : (6n,) float
    static_mounts : (m, 3) float
    mass, stiffness : (6n, 6n) float
    tensors : (m, 3, 3) float
        Each mount's stiffness tensor in reference axes.
    arms : (m, 3, 3) float, (m, 3, 3) float, (m,) bool
        ``skew`` of each mount's position from its carried body's C.G. and from its base body's (0 on
        ground), and which mounts rest on ground.
    topology : (m,) int, (m,) int
        Each mount's carried body and base body (0 where the base is ground).
    """

    ok: bool
    error: str
    omega2: np.ndarray
    vectors: np.ndarray
    kinetic_energy_percent: np.ndarray
    static: np.ndarray
    static_mounts: np.ndarray
    mass: np.ndarray
    stiffness: np.ndarray
    tensors: np.ndarray
    arms: tuple
    topology: tuple
    #: (m, 3, 3) N*m/rad: each mount's rotational stiffness tensor in reference axes (None: no rotational rates)
    rotational_tensors: np.ndarray | None = None

    def mount_moments(self) -> np.ndarray:
        """(6n modes, m, 4): :attr:`BatchSolution.mount_moments` of this system."""
        nm, nd = self.tensors.shape[0], self.vectors.shape[0]
        if self.rotational_tensors is None:
            return np.zeros((nd, nm, 4))
        carried, base = self.topology
        topology = tuple((-1 if g else int(b), int(c)) for b, c, g in zip(base, carried, self.arms[2]))
        return mount_moments(self.rotational_tensors, relative_rotation(self.vectors, topology))

    def deflections(self, x: np.ndarray) -> np.ndarray:
        """(m, 3, K): each mount's relative deflection (:func:`relative_deflection`) for motions ``x`` (6n, K)."""
        return _small_deflections(self.arms, self.topology, x)

    def mount_forces(self) -> np.ndarray:
        """(6n modes, m, 4): :attr:`BatchSolution.mount_forces` of this system."""
        f = self.tensors @ self.deflections(self.vectors)  # (m, 3, modes)
        res = np.linalg.norm(f, axis=-2)
        mf = np.concatenate([np.swapaxes(f, -1, -2), res[..., None]], axis=-1).swapaxes(0, 1)  # (modes, m, 4)
        with np.errstate(invalid="ignore", divide="ignore"):
            return mf / _nonzero(mf[..., 3].max(axis=-1))[:, None, None]


def _small_deflections(arms, topology, x):
    s_c, s_b, on_ground = arms
    carried, base = topology
    xb = x.reshape(-1, 6, x.shape[-1])  # (n, 6, K)
    u = xb[carried, :3] - s_c @ xb[carried, 3:]  # t + theta x r = t - skew(r) theta
    ub = xb[base, :3] - s_b @ xb[base, 3:]
    ub[on_ground] = 0.0
    return u - ub


def solve_small(system, ratio) -> SmallSolution | None:
    """What :func:`solve_batch` gives for ``SystemArrays.from_system(system)`` (``forces`` aside: see
    :meth:`SmallSolution.mount_forces`), on one system without a batch axis.

    Parameters
    ----------
    system : EngineSystem
    ratio : float or (m,) float
        As :func:`solve_batch`'s ``ratio``, resolved (:meth:`EngineSystem.static_ratios`).

    Returns
    -------
    SmallSolution, or None for a system with a preload stiffness (general eigenproblem: use
    :func:`solve_batch`).

    Notes
    -----
    M, L^-1, K, the modes and the KE table are the batched kernel's numbers exactly (the same elementary
    operations in the same order: an ill-conditioned K's small modes follow K's round-off); the static
    deflection and the mount deflections agree with it to round-off.
    """
    if system.preload_stiffness is not None or system.is_reduced:
        return None
    bodies = system.all_bodies
    mounts = system.mounts
    nb, nm = len(bodies), len(mounts)
    nd = 6 * nb
    index = {b.name: i for i, b in enumerate(bodies)}
    index[GROUND] = -1
    ix = _small_index(nb, tuple((index[mt.between[0]], index[mt.between[1]]) for mt in mounts))
    ratio = _small_ratio(ratio, nm)
    mass = np.array([b.mass for b in bodies])
    inertia = np.array([b.inertia for b in bodies])  # (n, 3, 3)
    cg = np.array([b.cg for b in bodies])
    md = np.array([mt.position + mt.rates + mt.angles_deg for mt in mounts]).reshape(nm, 3, 3)
    pos, rates, angles = md[:, 0], md[:, 1], md[:, 2]
    # M and L^-1 (M = L L^T, blockwise)
    m_mat = np.zeros(nd * nd)
    m_mat[ix.mass_idx] = np.repeat(mass, 3)
    m_mat[ix.inertia_idx] = inertia.ravel()
    l_inv = np.zeros(nd * nd)
    l_inv[ix.mass_idx] = np.repeat(1.0 / np.sqrt(mass), 3)
    l_inv[ix.inertia_idx] = np.linalg.inv(np.linalg.cholesky(inertia)).ravel()
    m_mat, l_inv = m_mat.reshape(nd, nd), l_inv.reshape(nd, nd)
    # K as _assemble_general builds it (the same numbers: an ill-conditioned K's small modes and static
    # deflection follow the round-off of K)
    s_c = _skews(pos - cg[ix.carried])
    s_b = _skews(np.where(ix.on_ground[:, None], 0.0, pos - cg[ix.base]))
    rot = _rotations(angles)
    tens = (rot * rates[:, None, :]) @ np.swapaxes(rot, -1, -2)
    k = _small_stiffness(ix, tens, s_c, s_b, nd)
    rtens, rot_rates = None, None
    if system.has_rotational:  # the batched kernel's _with_rotational: Q diag(k_rot) Q^T added blockwise
        topology = tuple(zip(np.where(ix.on_ground, -1, ix.base).tolist(), ix.carried.tolist()))
        rot_rates = np.array([mt.rotational_rates for mt in mounts])
        if rot_rates.any():
            rtens = (rot * rot_rates[:, None, :]) @ np.swapaxes(rot, -1, -2)
            k = k + rotational_stiffness(rtens, topology, nd)
    a = l_inv @ k @ l_inv.T
    a = 0.5 * (a + a.T)
    w, y = np.linalg.eigh(a)
    if w[0] < GRADED_RTOL * w[-1]:
        w, y = (r[0] for r in refine_soft_modes(a[None], w[None], y[None]))
    v = l_inv.T @ y
    lead = v[np.argmax(np.abs(v), axis=0), ix.columns]
    v = v * np.where(lead < 0, -1.0, 1.0)  # sign_largest_positive
    top = max(-w[0], w[-1])
    ok = bool(math.isfinite(top) and top > 0 and w[0] > SINGULAR_RTOL * top and np.isfinite(v).all())
    with np.errstate(invalid="ignore", divide="ignore") if not ok else contextlib.nullcontext():
        # KE shares: (M v) per body without the zeros of M
        vb = v.reshape(nb, 6, nd)
        mv = np.empty_like(vb)
        mv[:, :3] = mass[:, None, None] * vb[:, :3]
        mv[:, 3:] = inertia @ vb[:, 3:]
        num = (vb * mv).reshape(nd, nd)
        ke = 100.0 * (num / num.sum(axis=0)).T
    # static deflection under gravity along -up: ratio * V diag(1/omega^2) V^T F, or K_static^-1 F per mount
    if not ok:
        error = rigid_mode_rejections(w[None], v[None], dof_names(system.body_names))[1][0]
        static = np.full(nd, np.nan)
    else:
        error = ""
        load = np.zeros((nb, 6))
        load[:, :3] = (mass * -system.gravity)[:, None] * system.up
        load = load.reshape(nd)
        if isinstance(ratio, float):
            static = ratio * (v @ ((load @ v) / w))
        else:
            soft = (rot * (rates / ratio[:, None])[:, None, :]) @ np.swapaxes(rot, -1, -2)
            k_static = _small_stiffness(ix, soft, s_c, s_b, nd)
            if rtens is not None:
                soft_rot = (rot * (rot_rates / ratio[:, None])[:, None, :]) @ np.swapaxes(rot, -1, -2)
                k_static = k_static + rotational_stiffness(soft_rot, topology, nd)
            static = np.linalg.solve(k_static, load)
    arms = (s_c, s_b, ix.on_ground)
    return SmallSolution(ok=ok, error=error, omega2=w, vectors=v, kinetic_energy_percent=ke, static=static,
                         static_mounts=_small_deflections(arms, (ix.carried, ix.base), static[:, None])[..., 0],
                         mass=m_mat,
                         stiffness=k, tensors=tens, arms=arms, topology=(ix.carried, ix.base),
                         rotational_tensors=rtens)


def _small_ratio(ratio, n_mounts):
    """:func:`check_ratio` of a resolved ratio (float or (m,) float), without its array operations where the
    values are plain: a float, or (m,) array."""
    if isinstance(ratio, np.ndarray) and ratio.shape == (n_mounts,):
        vals = ratio.tolist()
        if all(isinstance(r, float) and math.isfinite(r) and r > 0 for r in vals):
            return vals[0] if min(vals) == max(vals) else ratio.astype(float)
    return check_ratio(ratio, n_mounts)

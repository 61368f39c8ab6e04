"""The batched analytic kernel: N systems of n rigid bodies joined by m mounts.

Every analytic output that a batch needs (mass and stiffness assembly, the
undamped modes, the singular-stiffness test, the kinetic-energy table, the
static deflection and the normalized mount forces) is computed here, on
arrays with a leading batch axis.  :func:`engsim.solve` is this kernel with
N = 1; design studies call it with N in the tens of thousands.  There is no
second implementation.

Coordinates: body after body, the six DOF ``x y z rx ry rz`` of each body
at its C.G. in reference axes (:data:`engsim.model.DOF_NAMES`), so a system
has 6n DOF.  A mount at ``p`` between base ``b`` and carried body ``c`` has
the relative deflection ``u = T(p - cg_c) x_c - T(p - cg_b) x_b`` (the motion
of the carried-side attachment point relative to the base side; ground does
not move), with ``T(r) = [I, -skew(r)]``, and adds ``G^T k G`` to K.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass

import numpy as np

from engsim.model.arrays import Layout, SystemArrays, check_ratio
from engsim.model.orientation import mount_rotation, skew
from engsim.model.system import DEFAULT_STATIC_RATIO  # noqa: F401  (the ratio solve_batch defaults to)

#: Layout and SystemArrays (the batched model, no solving) live in engsim.model.arrays and are re-exported here.
__all__ = ["Layout", "SystemArrays", "BatchSolution", "assemble_mass", "assemble", "mount_transform",
           "solve_batch", "point_motion", "relative_deflection", "RIGID_BODY_MODE_RTOL", "SINGULAR_MESSAGE",
           "general_modes", "rigid_mode_rejections", "mount_stiffness_tensors", "sign_largest_positive",
           "largest_entry_index"]

#: A mode whose omega^2 is below this fraction of the largest one is treated
#: as a zero-frequency rigid-body mode (K singular).  1e-10 is far below any
#: physical mount layout (the bundled example's ratio is 0.07) and far above
#: double-precision round-off of K (~1e-16 relative).
RIGID_BODY_MODE_RTOL = 1e-10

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
        nd = lay.n_dof
        return (values.reshape(len(arrays), -1) @ basis).reshape(-1, nd, nd) * scale
    return _assemble_general(arrays, values, scale)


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

    @property
    def frequencies_hz(self) -> np.ndarray:
        return np.sqrt(np.clip(self.omega2, 0, None)) / (2 * np.pi)


def rigid_mode_rejections(omega2, vectors, dof_names):
    top = np.max(np.abs(omega2), axis=-1)
    low = omega2[..., 0]
    with np.errstate(invalid="ignore"):
        bad = ~(np.isfinite(top) & (top > 0) & (low > RIGID_BODY_MODE_RTOL * top)) | ~np.all(np.isfinite(vectors),
                                                                                             axis=(-1, -2))
    errors = [""] * len(top)
    for i in np.flatnonzero(bad):
        v = vectors[i, :, 0]
        dof = dof_names[int(np.argmax(np.abs(v)))] if np.all(np.isfinite(v)) else "?"
        if len(dof_names) == 6:
            dof = dof.split(".", 1)[1]
        errors[i] = f"{SINGULAR_MESSAGE} (mostly {dof})"
    return ~bad, errors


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
        return _solve_chunk(arrays, ratio, forces, keep_matrices, _shared(arrays) if n > 1 else None)
    from concurrent.futures import ThreadPoolExecutor
    from engsim.util.blas import one_blas_thread
    shared = _shared(arrays)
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
                         stiffness=cat("stiffness"))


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


def _solve_chunk(arrays, ratio, forces, keep_matrices, shared=None) -> BatchSolution:
    if arrays.preload is not None:
        return _solve_chunk_preloaded(arrays, ratio, forces, keep_matrices)
    lay = arrays.layout
    n_sys, nb = arrays.mass.shape
    nd = 6 * nb
    rates = arrays.rates.reshape(n_sys, -1)
    k = None
    if shared is not None and shared.a_basis is not None:
        a = (rates @ shared.a_basis).reshape(-1, nd, nd)  # L^-1 K L^-T directly, one GEMM
        l_inv = shared.l_inv
    else:
        k = (rates @ shared.basis).reshape(-1, nd, nd) if shared is not None and shared.basis is not None \
            else assemble(arrays)
        l_inv = shared.l_inv if shared is not None and shared.l_inv is not None else _chol_inverse(arrays)
        a = l_inv @ k @ np.swapaxes(l_inv, -1, -2)
    a = 0.5 * (a + np.swapaxes(a, -1, -2))
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        w, y = np.linalg.eigh(a)
    v = sign_largest_positive(np.swapaxes(l_inv, -1, -2) @ y)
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
        k_static = (soft.rates.reshape(n_sys, -1) @ shared.basis).reshape(-1, nd, nd) \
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
    mf = None
    if forces:
        tens = mount_stiffness_tensors(arrays.rates, arrays.angles)
        f = tens @ relative_deflection(arrays, v)  # (N, m, 3, modes)
        res = np.linalg.norm(f, axis=-2)  # (N, m, modes)
        mf = np.concatenate([np.swapaxes(f, -1, -2), res[..., None]], axis=-1)  # (N, m, modes, 4)
        mf = np.swapaxes(mf, 1, 2)  # (N, modes, m, 4)
        with np.errstate(invalid="ignore", divide="ignore"):
            mf = mf / mf[..., 3].max(axis=-1)[..., None, None]
    return BatchSolution(layout=lay, ok=ok, error=errors, omega2=w, vectors=v, kinetic_energy_percent=ke,
                         static=static, static_mounts=static_mounts, mount_forces=mf,
                         mass=assemble_mass(arrays) if keep_matrices else None,
                         stiffness=(k if k is not None else assemble(arrays)) if keep_matrices else None)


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
    soft.rates = arrays.rates / (np.asarray(ratio, float)[None, :, None] if np.ndim(ratio) else ratio)
    k_static = assemble(soft)
    static = np.full((n_sys, nd), np.nan)
    good = ok & np.all(np.isfinite(k_static), axis=(-1, -2))
    if np.any(good):
        static[good] = np.linalg.solve(k_static[good], gravity_load(arrays)[good][..., None])[..., 0]
    static_mounts = relative_deflection(arrays, static[..., None])[..., 0]
    mf = None
    if forces:
        f = mount_stiffness_tensors(arrays.rates, arrays.angles) @ relative_deflection(arrays, v)
        res = np.linalg.norm(f, axis=-2)
        mf = np.swapaxes(np.concatenate([np.swapaxes(f, -1, -2), res[..., None]], axis=-1), 1, 2)
        with np.errstate(invalid="ignore", divide="ignore"):
            mf = mf / mf[..., 3].max(axis=-1)[..., None, None]
    return BatchSolution(layout=lay, ok=ok, error=errors, omega2=w, vectors=v, kinetic_energy_percent=ke,
                         static=static, static_mounts=static_mounts, mount_forces=mf,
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
    with np.errstate(invalid="ignore"):
        if n > 1 and np.array_equal(inertia, np.broadcast_to(inertia[:1], inertia.shape)):
            eig = np.broadcast_to(np.linalg.eigvalsh(inertia[:1]), inertia.shape[:-1])  # one inertia (a rate study)
        else:
            eig = np.linalg.eigvalsh(inertia)
    flag(np.any(eig[..., 0] <= 0, axis=1),
         lambda i: f"{lay.body_names[int(np.argmin(eig[i, :, 0]))]}.inertia is not positive definite")
    from engsim.model.system import TRIANGLE_RTOL
    gap = eig[..., 2] - eig[..., 0] - eig[..., 1] - TRIANGLE_RTOL * eig[..., 2]
    flag(np.any(gap > 0, axis=1),
         lambda i: f"{lay.body_names[int(np.argmax(gap[i]))]}.inertia: principal moments break A + B >= C")
    for f, what in (("rates", "rates"), ("viscous", "viscous"), ("structural", "structural")):
        vals = getattr(arrays, f)
        flag(np.any(vals < 0, axis=(1, 2)),
             lambda i, vals=vals, what=what: f"{lay.mount_names[int(np.argmin(vals[i].min(axis=1)))]}.{what} "
                                             "has a negative entry")
    return ok, reasons

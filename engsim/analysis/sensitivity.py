"""Analytic sensitivities: derivatives of the modes, kinetic-energy shares and
static deflection with respect to the parameters of a :class:`~engsim.parameters.ParameterSet`.

Everything is differentiated exactly, in closed form, batched over the p
parameters (one tangent per parameter, carried through the model as arrays
with a leading parameter axis; the products run on whole (p, 6n, 6n) stacks,
with Python loops only over mounts and bodies where the tangents are set up,
none over modes):

- the model's tangents: one unit of each parameter, in the parameter set's
  units (1 mm in a mm file, 1 degree for ``angles_deg``), with the links'
  chain rule (an ``equal`` follower moves with its leader, a ``mirror``
  follower with sign -1 on the mirrored axis);
- the matrices' tangents (:func:`matrix_derivatives`): ``K = sum_j G_j^T k_j G_j``
  with ``k_j = Q_j diag(r_j) Q_j^T`` and ``Q = Rz Ry Rx``, so
  ``dK = sum_j (dG^T k G + G^T k dG + G^T dk G)``,
  ``dk = dQ diag(r) Q^T + Q diag(r) dQ^T + Q diag(dr) Q^T``,
  ``dQ/dtheta_x = Rz Ry Rx S_x``, ``dQ/dtheta_y = Rz Ry S_y Rx``,
  ``dQ/dtheta_z = S_z Rz Ry Rx`` (``S_a = skew(e_a)``, times pi/180 per degree);
  ``G``'s rotation block of a body is ``-skew(p - cg)`` (carried side) or
  ``+skew(p - cg)`` (base side), so a mount position moves it by
  ``-+skew(e_a)`` and a body's C.G. moves the blocks of every mount attached
  to it by ``+-skew(e_a)``; M is linear in the masses and inertia entries;
  C and D like K with the viscous and structural values; the gravity load
  ``F_z = -m g`` of each body moves with its mass;
- eigenvalues: ``d lambda_i = phi_i^T (dK - lambda_i dM) phi_i`` (mass-normalized phi),
  ``d f_i = d lambda_i / (8 pi^2 f_i)``; a model at an operating point (a
  ``preload_stiffness``: K non-symmetric, the preload held fixed) projects onto
  the left eigenvectors ``psi^T = phi^-1 M^-1`` instead (``psi^T M phi = I``),
  in the eigenvalue, eigenvector and damped-mode derivatives alike, and its
  static deflection is the static tangent's ``(K_mounts / ratio + K_p)^-1 F``;
- eigenvectors: the expansion over all 6n modes, which for the complete
  modal basis is exact (it is Nelson's result written in the modal basis):
  ``d phi_i = sum_k c_ki phi_k``, ``c_ki = phi_k^T (dK - lambda_i dM) phi_i / (lambda_i - lambda_k)``,
  ``c_ii = -phi_i^T dM phi_i / 2``;
- kinetic-energy shares (full mass matrix, as the kernel):
  ``KE_ij = 100 a_j (M a)_j / (a^T M a)`` differentiated through ``a`` and ``M``;
- static deflection ``x = K_s^-1 F`` with ``K_s = K / ratio``:
  ``dx = K_s^-1 (dF - dK_s x)``;
- damped modes (``damped=True``): the quadratic problem
  ``(lambda^2 M + lambda C + K + i D/pi) x = 0`` is complex symmetric, so
  its left eigenvector is ``x`` itself and
  ``d lambda = -x^T (lambda^2 dM + lambda dC + dK + i dD/pi) x / x^T (2 lambda M + C) x``.

**Close and repeated frequencies.**  Two neighbouring modes closer than
:data:`CLOSE_RTOL` (relative) are a *close pair* (``close_pairs``; chains
of pairs form a cluster): their single derivatives are exact, but hold only
for parameter changes far below the gap (the frequencies veer, the mode
shapes turn into each other: the eigenvector and KE derivatives carry the
factor ``1 / (lambda_i - lambda_k)``), so the report flags them.  Below
:data:`REPEATED_RTOL` the pair is *repeated* (``repeated_pairs``): the
sorted frequencies of a crossing have a kink, the solver's basis of the
shared subspace is arbitrary, and the single derivatives are not defined.
What is defined either way is the derivative of the cluster's sum, the trace
of ``Phi_S^T (dK - lambda dM) Phi_S`` whatever basis the solver picked: each
mode of a repeated cluster gets the cluster's mean (``domega2``,
``dfrequency``, so ``normalized``), so sums over it are exact and nothing
depends on the solver's basis; inside it the eigenvector coefficients
``1 / (lambda_i - lambda_k)`` are dropped and ``c_ki = -phi_k^T dM phi_i / 2``
keeps the basis mass-normalized.  Exact for every cluster, close or
repeated: the derivative of the sum of its frequencies, of its subspace (the
M-orthogonal projector ``Phi_S Phi_S^T M``, whose derivative does not depend
on the rotation inside the cluster) and of the sum of its kinetic-energy
shares per DOF (the projector's diagonal times 100); for a repeated cluster
``dvectors`` and ``dkinetic_energy`` of its single modes describe the
solver's basis only.  Damped modes: ``damped_close_pairs`` likewise; a
repeated damped cluster gets the mean of the basis-invariant derivative of
the sum of its complex eigenvalues (see ``_damped``), so the sum of its
damped frequencies is exact; its damping ratios have no derivative (not an
analytic function of the eigenvalue, the damping ratio has a kink where two
eigenvalues cross).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from engsim.analysis import kernel
from engsim.analysis.linear import SINGULAR_HINT
from engsim.errors import ModelError, OptionError
from engsim.model.arrays import ROTATIONAL, ROTATIONAL_OF
from engsim.model.orientation import mount_rotation, skew
from engsim.model.system import AXIS_NAMES, EngineSystem

__all__ = ["Sensitivities", "MatrixDerivatives", "sensitivities", "sensitivities_from_solution", "matrix_derivatives",
           "derivatives_of_solutions", "CaseDerivatives",
           "vocabulary", "select_parameters", "parallel_angles", "warn_parallel_angles", "DEFAULT_PATTERNS", "CLOSE_RTOL",
           "REPEATED_RTOL", "NO_NORMALIZED_FIELDS", "PARALLEL_ANGLES_RTOL"]

#: Neighbouring modes whose frequencies differ by less than this fraction of
#: the lower one are a close pair (the issue's threshold): their single
#: derivatives hold only for parameter changes too small to matter (the modes
#: veer), or not at all (repeated frequencies, :data:`REPEATED_RTOL`).
CLOSE_RTOL = 1e-3

#: Neighbouring modes closer than this are *repeated*: the solver's eigenvectors of
#: such a pair are mixed by round-off of relative size ~1e-16 / gap (above 1e-8
#: here, and arbitrary at an exact repetition), so only their sum has a derivative
#: worth giving.  Above it the single derivatives are exact to ~1e-16 / gap.
REPEATED_RTOL = 1e-8

#: Fields whose percent change has no meaning (a coordinate or an angle, whose
#: zero is arbitrary): their normalized sensitivity is NaN.
NO_NORMALIZED_FIELDS = ("positions", "angles", "cg")

#: The default selection of :func:`select_parameters`: every mount rate,
#: position and angle, and every body's mass and inertia.
DEFAULT_PATTERNS = ("*.rates.*", "*.position.*", "*.angles_deg.*", "{body}.mass", "{body}.inertia.*")

#: Two angle parameters turn the mounts about one axis (a gimbal lock) when the sine of the angle
#: between their derivatives of the mounts' rotations is below this.  At an exact lock (90 degrees
#: about y, through the radians' round-off) the sine is ~1e-16, and ~1e-8 where the angles were derived
#: from axes vectors (the arcsine near 1 loses half the digits: sqrt(eps)); an angle typed 1e-4 degree
#: off the lock is 1.7e-6 off parallel, ill-conditioned but not degenerate.
PARALLEL_ANGLES_RTOL = 1e-6

_FIELDS = ("mass", "inertia", "cg", "positions", "rates", "angles", "viscous", "structural") + ROTATIONAL
_AXES = ("x", "y", "z")
_DEG = np.pi / 180.0


@dataclass(frozen=True, eq=False)
class MatrixDerivatives:
    """Derivatives of the model's matrices with respect to each parameter (SI per unit of the parameter).

    Attributes
    ----------
    mass, stiffness, viscous, structural : (p, 6n, 6n) float
        dM, dK (dynamic rates), dC, dD per unit of each parameter (from
        :func:`matrix_derivatives` always all four).
    load : (p, 6n) float
        d of the gravity load (the body weights at their C.G.s).
    """

    mass: np.ndarray
    stiffness: np.ndarray
    viscous: np.ndarray
    structural: np.ndarray
    load: np.ndarray


@dataclass(frozen=True, eq=False)
class Sensitivities:
    """Modes, KE table and static deflection of one system and their derivatives.

    Every ``d...`` array has the parameters on its last axis; a derivative is
    per unit of the parameter in the parameter set's units (per N/m, m, kg,
    kg*m^2, N*s/m, degree; in a mm set per N/mm, mm, kg*mm^2, N*s/mm).  The
    outputs themselves are SI (Hz, rad^2/s^2, percent, m and rad).

    Attributes
    ----------
    names : (p,) str
        Scalar parameter names (``ParameterSet.names``).
    values : (p,) float
        The parameters' values at the evaluation point (set's units).
    units : str
        ``"SI"`` or ``"mm"``.
    dof_names : (6n,) str
    ratio : float
        Dynamic / static stiffness ratio of the static deflection (of the
        mounts without their own, :meth:`EngineSystem.static_ratios`).
    frequencies_hz, omega2 : (6n,) float, ascending
    vectors : (6n, 6n) float
        Mass-normalized mode shapes (columns, largest DOF positive), as the kernel.
    kinetic_energy_percent : (6n modes, 6n DOF) float
    static : (6n,) float, m and rad
        Static deflection under gravity with rates / ratio.
    domega2, dfrequency : (6n, p) float
        rad^2/s^2 and Hz per unit.
    normalized : (6n, p) float
        ``(p / f_i) d f_i / d p``: percent change of f_i per percent change of
        p; NaN for positions, angles and C.G. entries.
    dvectors : (6n, 6n, p) float or None
        Derivatives of ``vectors`` (None with ``eigenvectors=False``).
    dkinetic_energy : (6n modes, 6n DOF, p) float or None
        Percent per unit.
    dstatic : (6n, p) float
        m and rad per unit.
    close_pairs : tuple of (int, int)
        0-based neighbouring modes closer than :data:`CLOSE_RTOL`: their single
        derivatives hold only for parameter changes far below the gap (the
        module docstring says what is exact for them).
    damped_frequencies_hz, damping_ratios : (6n,) float or None
        Complex modes with viscous C and structural D (``K + i D/pi``), with ``damped=True``.
    ddamped_frequency, ddamping_ratio : (6n, p) float or None
        Hz and 1 per unit.
    damped_close_pairs : tuple of (int, int)
        Close pairs of the damped frequencies (with ``damped=True``).
    repeated_pairs : tuple of (int, int)
        The close pairs that are repeated (gap below :data:`REPEATED_RTOL`): each of
        their modes has the mean derivative of its cluster.
    mount_ratios : (m,) float
        Each mount's dynamic/static ratio of ``static`` and ``dstatic``.

    With bodies of fewer than six DOF, "6n" above reads nf (the free DOF, ``dof_names``) for the modes, the
    KE table and their derivatives, while ``static`` and ``dstatic`` stay on the 6n coordinates (held
    entries exactly 0), like every per-body 6-vector.
    """

    names: tuple
    values: np.ndarray
    units: str
    dof_names: tuple
    ratio: float
    frequencies_hz: np.ndarray
    omega2: np.ndarray
    vectors: np.ndarray
    kinetic_energy_percent: np.ndarray
    static: np.ndarray
    domega2: np.ndarray
    dfrequency: np.ndarray
    normalized: np.ndarray
    dvectors: np.ndarray | None
    dkinetic_energy: np.ndarray | None
    dstatic: np.ndarray
    close_pairs: tuple
    damped_frequencies_hz: np.ndarray | None = None
    damping_ratios: np.ndarray | None = None
    ddamped_frequency: np.ndarray | None = None
    ddamping_ratio: np.ndarray | None = None
    damped_close_pairs: tuple = ()
    repeated_pairs: tuple = ()
    mount_ratios: tuple = ()

    @property
    def clusters(self) -> tuple:
        """Groups of 0-based mode indices joined by close pairs (each of two or more modes)."""
        return _clusters(self.close_pairs)

    @property
    def damped_clusters(self) -> tuple:
        """The same for the damped frequencies (empty without damped modes)."""
        return _clusters(self.damped_close_pairs)


# --------------------------------------------------------------------------- which parameters
def vocabulary(system: EngineSystem) -> tuple:
    """Every scalar parameter name of ``system``, in the vocabulary's order: each body's
    mass, C.G. and inertia entries, then each mount's position, rates, angles, viscous and
    structural entries, then the parameters of the mounts' dynamic models (``<mount>.dynamic.<axis>.<p>``,
    only where a mount has one on that axis; their modal derivatives are zero)."""
    from engsim.parameters import scalar_names
    from engsim.parameters.vocabulary import dynamic_names
    lay = kernel.Layout.of(system)
    names = []
    for b in lay.body_names:
        for q in ("mass", "cg", "inertia"):
            names += scalar_names(f"{b}.{q}", lay)
    for m, mount in zip(lay.mount_names, system.mounts):
        for q in ("position", "rates", "angles_deg", "viscous", "structural"):
            names += scalar_names(f"{m}.{q}", lay)
        if mount.has_rotational:  # only where the mount has them: other files' lists as before
            for q in ROTATIONAL:  # the vocabulary's quantities of the same names
                names += scalar_names(f"{m}.{q}", lay)
    return tuple(names) + dynamic_names(system)


def select_parameters(system: EngineSystem, patterns=None) -> tuple:
    """Scalar names matching any of the fnmatch ``patterns`` (case-sensitive), in vocabulary order.

    A pattern matches a scalar name, or a vector name standing for its entries
    (``mount1.rates`` is ``mount1.rates.*``).  Default: :data:`DEFAULT_PATTERNS`, less the inertia entries
    of a body with held rotations that do not enter the equations (about a held axis).
    Raises OptionError naming a pattern that matches nothing.
    """
    from fnmatch import fnmatchcase
    names = vocabulary(system)
    if patterns is None:
        patterns = [p for p in DEFAULT_PATTERNS if "{body}" not in p]
        patterns += [p.format(body=b) for p in DEFAULT_PATTERNS if "{body}" in p for b in system.body_names]
        # the rotational rates where they are non-zero (a file without them: the list as before)
        patterns += [f"{m.name}.rotational_rates.{ax}" for m in system.mounts
                     for ax, v in zip(AXIS_NAMES, m.rotational_rates) if v != 0.0]
        if system.is_reduced:  # only the inertia entries that enter the equations (both rotations free)
            skip = set(_held_inertia_entries(system))
            return tuple(n for n in select_parameters(system, patterns) if n not in skip)
    patterns = list(patterns)
    hits = []
    for pat in patterns:
        if not isinstance(pat, str) or not pat:
            raise OptionError(f"a parameter pattern must be a non-empty string, got {pat!r}")
        hit = {n for n in names if fnmatchcase(n, pat) or fnmatchcase(n, pat + ".*")}
        if not hit:
            raise OptionError(f"parameter pattern {pat!r} matches no parameter of this model; names look like "
                              f"{names[0]}, {system.mounts[0].name}.rates.compression, "
                              f"{system.mounts[0].name}.angles_deg.y (globs: *.rates.*, mount1.*)")
        hits.append(hit)
    chosen = set().union(*hits)
    return tuple(n for n in names if n in chosen)


def _held_inertia_entries(system: EngineSystem) -> tuple:
    """Names ``BODY.inertia.ab`` of the inertia entries of bodies with held rotations that do not enter the
    equations (rotation a or b held): the default parameter selection leaves them out (their derivatives are 0)."""
    out = []
    for body in system.all_bodies:
        rot = body.free_mask[3:]
        for entry in ("xx", "yy", "zz", "xy", "xz", "yz"):
            a, b = ("xyz".index(entry[0]), "xyz".index(entry[1]))
            if not (rot[a] and rot[b]):
                out.append(f"{body.name}.inertia.{entry}")
    return tuple(out)


# --------------------------------------------------------------------------- the model's tangents
def _evaluation_arrays(system: EngineSystem, parameters) -> kernel.SystemArrays:
    """The system as kernel arrays (N = 1) with the parameter set's links applied."""
    from engsim.parameters import ParameterSet
    if not isinstance(parameters, ParameterSet):
        raise OptionError("sensitivities need an engsim.parameters.ParameterSet")
    if isinstance(system, kernel.SystemArrays):
        if len(system) != 1:
            raise ModelError(f"sensitivities take one system: the arrays hold {len(system)}", field="system",
                             hint="pass arrays.take([i]) for case i")
        ok, why = kernel.check_physical(system)
        if not ok[0]:
            raise ModelError(f"not a physical model: {why[0]}", field="system")
        arrays = system.copy()
    elif isinstance(system, EngineSystem):
        arrays = kernel.SystemArrays.from_system(system)
    else:
        raise ModelError("sensitivities need an EngineSystem (or kernel arrays of one system)", field="system")
    if arrays.layout != parameters.layout:
        raise ModelError("system has another layout (bodies, mounts or between) than the parameter set's",
                         field="system", hint="build the ParameterSet on a system of this layout")
    return parameters.apply_links(arrays)


def _slot_view(t: dict, slot):
    return t[slot.field][(slice(None), slot.owner) + slot.index]


def _slot_set(t: dict, slot, values):
    a = t[slot.field]
    a[(slice(None), slot.owner) + slot.index] = values
    if slot.field == "inertia" and slot.index[0] != slot.index[1]:  # the tensor stays symmetric
        a[:, slot.owner, slot.index[1], slot.index[0]] = values


def _tangents(parameters, arrays) -> dict:
    """{field: (p, ...)}: the SI change of every array per unit of each parameter, links chain-ruled."""
    p = len(parameters)
    t = {f: np.zeros((p,) + getattr(arrays, f).shape[1:]) for f in _FIELDS}
    for j, slot in enumerate(parameters.slots):
        if slot.field == "dynamic":  # a dynamic model's parameter: does not move the matrices (zero tangent)
            continue
        col = np.zeros(p)
        col[j] = parameters.unit_factor(j)
        _slot_set(t, slot, col)
    # followers are overwritten from their leaders (ParameterSet.apply_links), in link order
    for link, lead, foll in parameters.link_pairs:
        for a, b in zip(lead, foll):
            val = _slot_view(t, a).copy()
            if link.kind == "mirror" and a.index == (_AXES.index(link.axis),):
                val = -val  # 2 offset - y
            _slot_set(t, b, val)
    return t


_S = skew(np.eye(3))  # S_x, S_y, S_z


def _rotation_tangents(angles_deg, q=None) -> np.ndarray:
    """(m, 3, 3, 3): dQ / d theta_a (per degree) for a = x, y, z, Q = Rz Ry Rx.

    ``dQ/dtheta_x = Q S_x``, ``dQ/dtheta_z = S_z Q`` and, since Ry commutes with S_y,
    ``dQ/dtheta_y = Rz S_y Ry Rx = skew(Rz e_y) Q`` with ``Rz e_y = (-sin z, cos z, 0)``:
    three products of Q (``q``, default ``mount_rotation(angles_deg)``).
    """
    a = np.asarray(angles_deg, float)
    if q is None:
        q = mount_rotation(a)
    z = np.radians(a[..., 2])
    axis_y = np.zeros(a.shape)
    axis_y[..., 0], axis_y[..., 1] = -np.sin(z), np.cos(z)
    out = np.empty(q.shape[:-2] + (3, 3, 3))
    out[..., 0, :, :] = q @ _S[0]
    out[..., 1, :, :] = skew(axis_y) @ q
    out[..., 2, :, :] = _S[2] @ q
    return out * _DEG


def _mount_transform_tangent(arrays, t) -> np.ndarray:
    """(p, m, 3, 6n): dG for the position and C.G. tangents (on the 6n coordinates, held DOF included)."""
    lay = arrays.layout
    p = t["positions"].shape[0]
    dg = np.zeros((p, lay.n_mounts, 3, lay.n_coordinates))
    for side, sign in ((np.asarray(lay.carried), -1.0), (np.asarray(lay.base), 1.0)):
        # rotation block of G: -skew(offset) on the carried side, +skew(offset) on the base side
        shift = skew(t["positions"] - t["cg"][:, np.maximum(side, 0)])  # (p, m, 3, 3)
        for b in range(lay.n_bodies):
            on = np.flatnonzero(side == b)
            dg[:, on, :, 6 * b + 3:6 * b + 6] += sign * shift[:, on]
    return dg


def parallel_angles(system, parameters, *, rtol: float = PARALLEL_ANGLES_RTOL) -> tuple:
    """The pairs of angle parameters that turn the mounts about one axis at ``system`` (a gimbal lock:
    ``angles_deg = [0, -90, 0]`` makes ``.angles_deg.x`` and ``.angles_deg.z`` one rotation), so that the
    sensitivities of the two are identical and optimizing both is degenerate.

    Parameters
    ----------
    system : EngineSystem or kernel.SystemArrays
        The evaluation point (as :func:`sensitivities`).
    parameters : engsim.parameters.ParameterSet
        The parameters; only their angles count.
    rtol : float
        The largest sine of the angle between two parameters' rotations that counts as parallel.

    Returns
    -------
    tuple
        ``((mount, name_a, name_b), ...)``: the (first) mount both turn and the two parameter names.

    Notes
    -----
    Found from the derivative of every mount's rotation ``Q`` by each parameter (links chain-ruled):
    its angular velocity ``w`` (``dQ Q^T = skew(w)``), over all the mounts, is parallel for the two
    (the sine of the angle between them below ``rtol``).
    """
    arrays = _evaluation_arrays(system, parameters)
    angles = [j for j, s in enumerate(parameters.slots) if s.field == "angles"]
    if len(angles) < 2:
        return ()
    t = _tangents(parameters, arrays)["angles"][angles]  # (a, m, 3): degrees per unit of each parameter
    q = mount_rotation(arrays.angles[0])  # (m, 3, 3)
    dq = np.einsum("jmk,mkrc->jmrc", t, _rotation_tangents(arrays.angles[0], q))  # (a, m, 3, 3)
    w_skew = dq @ np.swapaxes(q, -1, -2)[None]
    w = np.stack([w_skew[..., 2, 1], w_skew[..., 0, 2], w_skew[..., 1, 0]], axis=-1)  # (a, m, 3)
    flat = w.reshape(len(angles), -1)
    norm = np.linalg.norm(flat, axis=1)
    names, mounts = parameters.names, arrays.layout.mount_names
    out = []
    for i in range(len(angles)):
        for k in range(i + 1, len(angles)):
            if not (norm[i] > 0 and norm[k] > 0):
                continue
            a, b = flat[i] / norm[i], flat[k] / norm[k]
            if np.linalg.norm(a - (a @ b) * b) < rtol:  # the sine of the angle between them
                both = np.flatnonzero((np.abs(w[i]).sum(axis=1) > 0) & (np.abs(w[k]).sum(axis=1) > 0))
                out.append((mounts[both[0]] if both.size else mounts[0], names[angles[i]], names[angles[k]]))
    return tuple(out)


def warn_parallel_angles(system, parameters, *, stacklevel: int = 3) -> tuple:
    """An :class:`~engsim.errors.InputWarning` for each pair of :func:`parallel_angles`; returns the pairs."""
    import warnings

    from engsim.errors import InputWarning
    pairs = parallel_angles(system, parameters)
    for mount, a, b in pairs:
        warnings.warn(f"{mount}: {a} and {b} turn the mount about the same axis here (a gimbal lock of its "
                      "angles_deg: their derivatives of the mount's rotation are parallel), so their sensitivities "
                      "are identical and optimizing both is degenerate; vary only one of them, and give such a "
                      "mount's orientation by its axes vectors rather than angles (axes = { compression = [...], "
                      "lateral = [...] } in the input, Mount(axes=...) in Python)",
                      InputWarning, stacklevel=stacklevel)
    return pairs


def _mass_tangent(lay, t) -> np.ndarray:
    """(p, 6n, 6n): dM per unit of each parameter on the 6n coordinates, from the mass and inertia tangents."""
    nd = lay.n_coordinates
    dm = np.zeros((t["mass"].shape[0], nd, nd))
    for b in range(lay.n_bodies):
        o = 6 * b
        dm[:, o:o + 3, o:o + 3] = t["mass"][:, b, None, None] * np.eye(3)
        dm[:, o + 3:o + 6, o + 3:o + 6] = t["inertia"][:, b]
    return dm


def _derivatives_from_tangents(arrays, t, fields=("rates", "viscous", "structural")) -> MatrixDerivatives:
    """The derivatives on the free DOF: assembled on the 6n coordinates, the held DOF's rows and columns
    deleted (a held DOF does not move, so it adds nothing: S^T dK S)."""
    lay = arrays.layout
    nd, nm = lay.n_coordinates, lay.n_mounts
    p = t["mass"].shape[0]
    dm = _mass_tangent(lay, t)
    g = kernel.mount_transform(arrays)[0]  # (m, 3, 6n)
    dg_flat = _mount_transform_tangent(arrays, t).reshape(p, -1, nd)  # (p, 3m, 6n)
    # sum_j G_j^T dk_j G_j = dk (p, 9m) @ W, W[(j, a, b), (r, c)] = G_j[a, r] G_j[b, c]: one GEMM
    w = (g[:, :, None, :, None] * g[:, None, :, None, :]).reshape(9 * nm, nd * nd)
    q = mount_rotation(arrays.angles[0])  # (m, 3, 3)
    qt = np.swapaxes(q, -1, -2)
    dq = _rotation_tangents(arrays.angles[0], q)  # (m, 3 angles, 3, 3)
    rank1 = q.transpose(0, 2, 1)[..., :, None] * q.transpose(0, 2, 1)[..., None, :]  # (m, 3 axes, 3, 3): q_a q_a^T
    tang = np.swapaxes(t["angles"], 0, 1)  # (m, p, 3)
    out = {}

    def tensor_tangent(vals, dvals):
        """(p, m, 9): d(Q diag(vals) Q^T) of every mount per unit of each parameter (angles and values)."""
        half = (dq * vals[:, None, None, :]) @ qt[:, None]  # dQ_a diag(r) Q^T
        per_unit = np.concatenate([half + np.swapaxes(half, -1, -2), rank1], axis=1).reshape(nm, 6, 9)
        # dk of every mount and parameter: (m, p, 6) @ (m, 6, 9), the angle and value tangents together
        return np.swapaxes(np.concatenate([tang, np.swapaxes(dvals, 0, 1)], axis=-1) @ per_unit, 0, 1)

    topology = tuple(zip(lay.base, lay.carried))
    for what in fields:
        vals, dvals = getattr(arrays, what)[0], t[what]
        k = (q * vals[:, None, :]) @ qt  # (m, 3, 3)
        dk = tensor_tangent(vals, dvals)  # (p, m, 9)
        geo = np.swapaxes(dg_flat, -1, -2) @ (k @ g).reshape(-1, nd)  # dG^T k G
        out[what] = geo + np.swapaxes(geo, -1, -2) + (dk.reshape(p, -1) @ w).reshape(p, nd, nd)
        rname = ROTATIONAL_OF[what]
        rvals, drvals = getattr(arrays, rname)[0], t[rname]
        if np.any(rvals) or np.any(drvals):  # the rotational rates: d(Q diag(k_r) Q^T) in the rotation blocks
            drk = tensor_tangent(rvals, drvals).reshape(p, nm, 3, 3)
            out[what] = out[what] + kernel.rotational_stiffness(drk, topology, nd)
    load = np.zeros((p, nd))
    up = np.asarray(arrays.up, float)  # the weight acts along -up (issue 17); ENGSIM's -Z when up = Z
    for a in range(3):
        if up[a] != 0.0:
            load[:, a::6] = -t["mass"] * arrays.gravity * up[a]
    if lay.is_reduced:
        free = np.asarray(lay.free)
        dm, load = kernel.reduce(lay, dm), load[:, free]
        out = {k: kernel.reduce(lay, v) for k, v in out.items()}
    return MatrixDerivatives(mass=dm, stiffness=out["rates"], viscous=out.get("viscous"),
                             structural=out.get("structural"), load=load)


def matrix_derivatives(system: EngineSystem, parameters, *, gravity: float | None = None) -> MatrixDerivatives:
    """dM, dK, dC, dD and the gravity load's derivative per unit of each parameter.

    Evaluated at ``system`` with the parameter set's links applied; ``gravity``
    overrides the system's (m/s^2).
    """
    arrays = _evaluation_arrays(system, parameters)
    if isinstance(system, EngineSystem):  # a user's model (kernel arrays: the optimizer's and calibration's calls)
        warn_parallel_angles(arrays, parameters)
    if gravity is not None:
        arrays.gravity = _gravity(gravity)
    return _derivatives_from_tangents(arrays, _tangents(parameters, arrays))


def _gravity(value) -> float:
    try:
        g = float(value)
    except (TypeError, ValueError):
        g = np.nan
    if not np.isfinite(g):
        raise OptionError(f"gravity must be a finite number, got {value!r}")
    return g


# --------------------------------------------------------------------------- modes
def _close_pairs(freqs, rtol=CLOSE_RTOL) -> tuple:
    f = np.asarray(freqs, float)
    gap = np.diff(f) / np.abs(f[:-1])
    return tuple((int(i), int(i) + 1) for i in np.flatnonzero(gap < rtol))


def _clusters(pairs) -> tuple:
    groups = []
    for i, j in pairs:
        if groups and groups[-1][-1] == i:
            groups[-1].append(j)
        else:
            groups.append([i, j])
    return tuple(tuple(g) for g in groups)


def _cluster_mask(n, pairs) -> np.ndarray:
    """(n, n) bool: True where modes k != i belong to one cluster."""
    label = np.arange(n)
    for i, j in pairs:
        label[j] = label[i]
    same = label[:, None] == label[None, :]
    np.fill_diagonal(same, False)
    return same


def _damped(m, c, k, d, dm, dc, dk, dd):
    """Complex eigenvalues (6n,) with positive imaginary part, their derivatives (6n, p), close pairs.

    A simple eigenvalue: ``d lambda = -x^T dQ x / x^T Q' x``.  A cluster S of close damped
    frequencies: the basis-invariant sum ``-trace(G^-1 B)`` with
    ``G_ab = x_a^T ((lambda_a + lambda_b) M + C) x_b`` (diagonal for distinct eigenvalues,
    the orthogonality of the quadratic problem's eigenvectors; ``x_S^T Q' x_S`` for a repeated
    one, whatever basis the solver returned) and
    ``B_ab = x_a^T (lambda_a lambda_b dM + (lambda_a + lambda_b)/2 dC + dK + i dD/pi) x_b``,
    shared out equally among the cluster's modes; used for repeated clusters (gap below
    :data:`REPEATED_RTOL`), where the single formula depends on the solver's basis.
    """
    from engsim.analysis.linear import complex_modes, is_symmetric
    cm = complex_modes(m, c, k, d)
    lam, x = cm.eigenvalues, cm.vectors  # (n,), (n, n) columns
    dkc = dk + 1j * dd / np.pi
    # the left eigenvectors: x itself for a symmetric K; with a preload's non-symmetric K those of K^T
    # (the same eigenvalues, in the same order: both ascending by their imaginary part)
    y = x if is_symmetric(k) else complex_modes(m, c, k.T, d).vectors

    def quad(a):  # (p, modes): y_i^T a x_i for each mode i (transpose, not conjugate)
        return np.sum(y * (a @ x), axis=-2)

    num = lam ** 2 * quad(dm) + lam * quad(dc) + quad(dkc)
    den = np.sum(y * ((2 * m) @ x), axis=0) * lam + np.sum(y * (c @ x), axis=0)
    deig = -(num / den).T
    pairs = _close_pairs(lam.imag)
    for cluster in _clusters(_close_pairs(lam.imag, REPEATED_RTOL)):  # a loop over repeated clusters only
        sel = list(cluster)
        xs, ys, ls = x[:, sel], y[:, sel], lam[sel]
        lsum, lprod = ls[:, None] + ls[None, :], ls[:, None] * ls[None, :]
        g = lsum * (ys.T @ m @ xs) + ys.T @ c @ xs
        b = lprod * (ys.T @ dm @ xs) + 0.5 * lsum * (ys.T @ dc @ xs) + ys.T @ dkc @ xs  # (p, s, s)
        total = -np.trace(np.linalg.solve(g, b), axis1=-2, axis2=-1)  # (p,)
        deig[sel] = total / len(sel)
    return lam, deig, pairs


def sensitivities(system: EngineSystem, parameters, *, ratio: float | None = None, damped: bool = False,
                  eigenvectors: bool = True, gravity: float | None = None) -> Sensitivities:
    """Frequencies, mode shapes, KE shares, static deflection (and damped modes) and their derivatives.

    Parameters
    ----------
    system : EngineSystem or kernel.SystemArrays
        The evaluation point; the parameter set's links are applied to it
        (the model ``parameters.with_vector(parameters.as_vector(system))``).
        Kernel arrays of one case (``parameters.to_arrays(vector)``) are the
        same point without building the model's objects (what the optimizer
        passes); they are checked like a model (finite, positive mass, a
        physical inertia, rates >= 0).
    parameters : engsim.parameters.ParameterSet
        What to differentiate by (its names, units and links); any system of
        the same layout can be evaluated with one set.
    ratio : float or (m,) float, optional
        Dynamic / static stiffness ratio of the static deflection (a command's
        ``--ratio``): replaces the file's ``static_ratio`` but not a mount's own,
        as :func:`engsim.solve`; None: the file's, else 1.4; (m,): exactly
        these, one per mount.
    damped : bool
        Also the complex modes (viscous and structural damping) and their derivatives.
    eigenvectors : bool
        Also ``dvectors`` and ``dkinetic_energy`` (cheap; False skips them).
    gravity : float, optional
        Gravity of the static load (m/s^2), default the system's.

    Raises
    ------
    ModelError
        A singular stiffness (a rigid-body mode), an overdamped system
        (``damped=True``), or a system of another layout than the set's.

    Warns
    -----
    InputWarning
        Given an :class:`EngineSystem`: two angle parameters of a mount that turn it about one axis
        there (a gimbal lock, :func:`parallel_angles`), whose sensitivities are therefore identical.
    """
    exact = ratio is not None and np.ndim(ratio) == 1  # (m,): exactly these ratios (what the optimizer passes)
    if ratio is not None:
        try:
            r = np.asarray(ratio, dtype=float)
            good = bool(r.ndim <= 1 and r.size and np.all(np.isfinite(r)) and np.all(r > 0))
        except (TypeError, ValueError):
            good = False
        if not good:
            raise OptionError(f"dynamic/static stiffness ratio must be a positive number, got {ratio!r}")
        ratio = r if exact else float(r)
    arrays = _evaluation_arrays(system, parameters)
    if isinstance(system, EngineSystem):  # a user's model (kernel arrays: the optimizer's and calibration's calls)
        warn_parallel_angles(arrays, parameters)
    if gravity is not None:
        arrays.gravity = _gravity(gravity)
    if exact and ratio.shape != (arrays.layout.n_mounts,):
        raise OptionError(f"expected one dynamic/static stiffness ratio or one per mount "
                          f"({arrays.layout.n_mounts}), got {ratio.size}")
    # each mount's ratio as engsim solve takes it: its own, else ratio (--ratio), else the file's, else 1.4
    ratios = ratio if exact else arrays.static_ratios(override=ratio)
    common = None if exact else ratio if ratio is not None else (
        arrays.static_ratio if arrays.static_ratio is not None else kernel.DEFAULT_STATIC_RATIO)
    sol = kernel.solve_batch(arrays, ratio=ratios, keep_matrices=True)
    if not sol.ok[0]:
        raise ModelError(sol.error[0], field="mounts", hint=SINGULAR_HINT)
    return sensitivities_from_solution(arrays, parameters, sol, ratio=ratios, damped=damped,
                                       eigenvectors=eigenvectors, common=common)


def sensitivities_from_solution(arrays, parameters, sol, *, ratio, damped: bool = False,
                                eigenvectors: bool = True, common: float | None = None) -> Sensitivities:
    """:func:`sensitivities` of one case of kernel arrays (links applied, physical) whose kernel
    solution ``sol`` (``solve_batch(arrays, ratio=ratio, keep_matrices=True)``, ``ok``) is at hand:
    what the optimizer calls at a design it has just solved, so the solve is not repeated.

    ``ratio``: the static ratio of every mount (float) or of each (m,), as the kernel used it;
    ``common``: the one reported as ``Sensitivities.ratio`` (default: ``ratio``'s first)."""
    ratios = np.broadcast_to(np.asarray(ratio, float), (arrays.layout.n_mounts,))
    per_mount = not bool(np.all(ratios == ratios[0]))
    ratio = float(ratios[0])  # every mount's when not per_mount
    lam, phi = sol.omega2[0], sol.vectors[0]
    m, k = sol.mass[0], sol.stiffness[0]
    t = _tangents(parameters, arrays)
    der = _derivatives_from_tangents(arrays, t, ("rates", "viscous", "structural") if damped else ("rates",))
    n = lam.size
    # modal projections of dK and dM: (p, modes, modes); with a preload (K non-symmetric) onto the left
    # eigenvectors psi^T = phi^-1 M^-1 (psi^T M phi = I: the bi-orthogonal set; psi = phi when K is symmetric)
    preloaded = arrays.preload is not None
    psi_t = np.linalg.solve(phi, np.linalg.inv(m)) if preloaded else phi.T
    a_k = psi_t @ der.stiffness @ phi
    a_m = psi_t @ der.mass @ phi
    diag = np.arange(n)
    domega2 = (a_k[:, diag, diag] - lam[None] * a_m[:, diag, diag]).T  # (modes, p)
    freqs = np.sqrt(lam) / (2 * np.pi)
    dfreq = domega2 / (8 * np.pi ** 2 * freqs[:, None])
    pairs = _close_pairs(freqs)
    repeated = _close_pairs(freqs, REPEATED_RTOL)
    for cluster in _clusters(repeated):  # only the cluster's sum is defined: each mode gets the mean
        sel = list(cluster)
        domega2[sel] = domega2[sel].mean(axis=0)
        dfreq[sel] = dfreq[sel].mean(axis=0)
    values = parameters.from_arrays(arrays)[0]
    fields = np.array([s.field for s in parameters.slots], dtype=object)
    meaningless = np.isin(fields, NO_NORMALIZED_FIELDS) if fields.size else np.zeros(0, bool)
    with np.errstate(invalid="ignore"):
        normalized = dfreq * values[None] / freqs[:, None]
    normalized[:, meaningless] = np.nan
    # static: x = K_s^-1 F, K_s = K / ratio: dx = K_s^-1 (dF - dK_s x) = K^-1 (ratio dF - dK x); on the free
    # DOF (x is on the 6n coordinates, held entries 0; dstatic is returned on them too, held rows 0)
    lay = arrays.layout
    x_full = sol.static[0]
    x = x_full if not lay.is_reduced else x_full[np.asarray(lay.free)]
    if per_mount:  # K_s = sum of the mounts' K at rates / ratio_j (+ K_preload): dx = K_s^-1 (dF - dK_s x)
        soft = arrays.copy()
        soft.rates = arrays.rates / ratios[None, :, None]
        soft.rotational_rates = arrays.rotational_rates / ratios[None, :, None]
        t_soft = dict(t, rates=t["rates"] / ratios[None, :, None],
                      rotational_rates=t["rotational_rates"] / ratios[None, :, None])
        dk_s = _derivatives_from_tangents(soft, t_soft, ("rates",)).stiffness
        rhs = der.load.T - (dk_s @ x).T
        dstatic = np.linalg.solve(kernel.reduce(lay, kernel.assemble(soft)[0]), rhs) if rhs.size \
            else np.zeros((n, 0))
    elif preloaded:  # K_s = K_mounts / ratio + K_preload (the preload is the same static and dynamic)
        rhs = der.load.T - (der.stiffness @ x).T / ratio
        dstatic = np.linalg.solve(kernel.reduce(lay, kernel.assemble(arrays, scale=1.0 / ratio)[0]), rhs) \
            if rhs.size else np.zeros((n, 0))
    else:
        rhs = ratio * der.load.T - (der.stiffness @ x).T
        dstatic = np.linalg.solve(k, rhs) if rhs.size else np.zeros((n, 0))
    dstatic = kernel.expand_rows(lay, dstatic)
    dvec = dke = None
    if eigenvectors:
        # c[p, k, i]: coefficient of phi_k in d phi_i
        with np.errstate(divide="ignore", invalid="ignore"):
            coef = (a_k - lam[None, None, :] * a_m) / (lam[None, None, :] - lam[None, :, None])
        intra = _cluster_mask(n, repeated)
        coef = np.where(intra[None], -0.5 * a_m, coef)
        coef[:, diag, diag] = -0.5 * a_m[:, diag, diag]
        if preloaded:  # phi_i^T M phi_i = 1 holds; the columns are M-orthogonal only nearly (G = phi^T M phi)
            gram = phi.T @ m @ phi
            coef[:, diag, diag] = 0.0
            coef[:, diag, diag] = -(0.5 * np.einsum("ji,pjk,ki->pi", phi, der.mass, phi)
                                    + np.einsum("ik,pki->pi", gram, coef))
        dvec = np.moveaxis(phi @ coef, 0, -1)  # (DOF, modes, p)
        mphi = m @ phi  # (DOF, modes)
        dmphi = np.moveaxis(der.mass @ phi, 0, -1) + np.tensordot(m, dvec, axes=(1, 0))
        num = phi * mphi  # (DOF, modes)
        den = num.sum(axis=0)  # phi^T M phi per mode
        dnum = dvec * mphi[..., None] + phi[..., None] * dmphi
        dden = dnum.sum(axis=0)  # (modes, p)
        dke_dm = 100.0 * (dnum / den[None, :, None] - num[..., None] * dden[None] / den[None, :, None] ** 2)
        dke = np.swapaxes(dke_dm, 0, 1)  # (modes, DOF, p)
    out = dict(names=tuple(parameters.names), values=values, units=parameters.units,
               dof_names=tuple(arrays.layout.dof_names), ratio=float(ratio if common is None else common),
               mount_ratios=tuple(float(r) for r in ratios), frequencies_hz=freqs, omega2=lam,
               vectors=phi, kinetic_energy_percent=sol.kinetic_energy_percent[0], static=x_full, domega2=domega2,
               dfrequency=dfreq, normalized=normalized, dvectors=dvec, dkinetic_energy=dke, dstatic=dstatic,
               close_pairs=pairs, repeated_pairs=repeated)
    if damped:
        c = kernel.reduce(lay, kernel.assemble(arrays, "viscous")[0])
        d = kernel.reduce(lay, kernel.assemble(arrays, "structural")[0])
        eig, deig, dpairs = _damped(m, c, k, d, der.mass, der.viscous, der.stiffness, der.structural)
        r = np.abs(eig)
        dr = (eig.real[:, None] * deig.real + eig.imag[:, None] * deig.imag) / r[:, None]
        out.update(damped_frequencies_hz=eig.imag / (2 * np.pi), damping_ratios=-eig.real / r,
                   damped_close_pairs=dpairs, ddamped_frequency=deig.imag / (2 * np.pi),
                   ddamping_ratio=-(deig.real * r[:, None] - eig.real[:, None] * dr) / r[:, None] ** 2)
    return Sensitivities(**out)


class CaseDerivatives(NamedTuple):
    """One case's derivatives from :func:`derivatives_of_solutions`, named as :class:`Sensitivities`' fields."""

    dfrequency: np.ndarray
    dstatic: np.ndarray
    dkinetic_energy: np.ndarray


def derivatives_of_solutions(arrays, parameters, sol, *, ratio: float) -> list:
    """The derivatives of :func:`sensitivities_from_solution` for N cases at once (the optimizer's
    polishes in step): per case a :class:`CaseDerivatives` ``(dfrequency (6n, p), dstatic (6n, p),
    dkinetic_energy (modes, DOF, p))``, each equal to that function's to round-off, or None for a case it leaves to that function.

    ``arrays``: N physical cases of one layout (links applied) whose kernel solution ``sol``
    (``solve_batch(arrays, ratio=ratio, keep_matrices=True)``) is at hand, ``ratio`` one for every
    mount.  Every case is None for a layout with held DOF, a preload or rotational mount rates (their
    tangents included); a case is None where the kernel rejected it or two of its frequencies are
    repeated (:data:`REPEATED_RTOL`: only their cluster's sum is defined)."""
    n_cases = len(sol.ok)
    lay = arrays.layout
    t = _tangents(parameters, arrays)  # per unit of each parameter: the same for every case
    rot = [ROTATIONAL_OF["rates"]]
    if (lay.is_reduced or arrays.preload is not None or sol.mass is None
            or any(np.any(getattr(arrays, r)) or np.any(t[r]) for r in rot)):
        return [None] * n_cases
    nd, nm = lay.n_coordinates, lay.n_mounts
    p = t["mass"].shape[0]
    dm = _mass_tangent(lay, t)
    g = kernel.mount_transform(arrays)  # (N, m, 3, 6n)
    dg_flat = _mount_transform_tangent(arrays, t).reshape(p, -1, nd)  # (p, 3m, 6n): the same for every case
    w = (g[:, :, :, None, :, None] * g[:, :, None, :, None, :]).reshape(n_cases, 9 * nm, nd * nd)
    q = mount_rotation(arrays.angles)  # (N, m, 3, 3)
    qt = np.swapaxes(q, -1, -2)
    dq = _rotation_tangents(arrays.angles, q)  # (N, m, 3 angles, 3, 3)
    rank1 = qt[..., :, None] * qt[..., None, :]  # (N, m, 3 axes, 3, 3): q_a q_a^T
    vals = arrays.rates  # (N, m, 3)
    half = (dq * vals[:, :, None, None, :]) @ qt[:, :, None]
    per_unit = np.concatenate([half + np.swapaxes(half, -1, -2), rank1], axis=2).reshape(n_cases, nm, 6, 9)
    tang = np.concatenate([np.swapaxes(t["angles"], 0, 1), np.swapaxes(t["rates"], 0, 1)], axis=-1)  # (m, p, 6)
    dk = np.swapaxes(tang[None] @ per_unit, 1, 2)  # (N, p, m, 9)
    k_m = (q * vals[:, :, None, :]) @ qt  # (N, m, 3, 3)
    geo = np.swapaxes(dg_flat, -1, -2)[None] @ (k_m @ g).reshape(n_cases, 1, -1, nd)  # (N, p, 6n, 6n)
    d_k = geo + np.swapaxes(geo, -1, -2) + (dk.reshape(n_cases, p, -1) @ w).reshape(n_cases, p, nd, nd)
    load = np.zeros((p, nd))
    up = np.asarray(arrays.up, float)
    for a in range(3):
        if up[a] != 0.0:
            load[:, a::6] = -t["mass"] * arrays.gravity * up[a]
    lam, phi, m, k = sol.omega2, sol.vectors, sol.mass, sol.stiffness
    n = lam.shape[1]
    diag = np.arange(n)
    phi_t = np.swapaxes(phi, -1, -2)[:, None]
    a_k = phi_t @ d_k @ phi[:, None]  # (N, p, modes, modes)
    a_m = phi_t @ dm[None] @ phi[:, None]
    domega2 = np.swapaxes(a_k[..., diag, diag] - lam[:, None, :] * a_m[..., diag, diag], 1, 2)  # (N, modes, p)
    freqs = np.sqrt(lam) / (2 * np.pi)
    dfreq = domega2 / (8 * np.pi ** 2 * freqs[..., None])
    rhs = ratio * load.T[None] - np.swapaxes(d_k @ sol.static[:, None, :, None], 1, 2)[..., 0]  # (N, 6n, p)
    dstatic = np.linalg.solve(k, rhs)
    with np.errstate(divide="ignore", invalid="ignore"):
        coef = (a_k - lam[:, None, None, :] * a_m) / (lam[:, None, None, :] - lam[:, None, :, None])
    coef[..., diag, diag] = -0.5 * a_m[..., diag, diag]
    dvec = np.moveaxis(phi[:, None] @ coef, 1, -1)  # (N, DOF, modes, p)
    mphi = m @ phi
    dmphi = np.moveaxis(dm[None] @ phi[:, None], 1, -1) + np.einsum("nij,njlp->nilp", m, dvec)
    num = phi * mphi
    den = num.sum(axis=1)  # (N, modes)
    dnum = dvec * mphi[..., None] + phi[..., None] * dmphi
    dden = dnum.sum(axis=1)  # (N, modes, p)
    den4 = den[:, None, :, None]
    dke = np.swapaxes(100.0 * (dnum / den4 - num[..., None] * dden[:, None] / den4 ** 2), 1, 2)  # (N, modes, DOF, p)
    out = []
    for c in range(n_cases):
        usable = bool(sol.ok[c]) and not _close_pairs(freqs[c], REPEATED_RTOL) and bool(np.all(np.isfinite(dke[c])))
        out.append(CaseDerivatives(dfreq[c], dstatic[c], dke[c]) if usable else None)
    return out

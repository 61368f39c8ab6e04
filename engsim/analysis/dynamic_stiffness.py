"""Frequency-dependent and hydraulic mounts (issue 12): forced response with ``K*(w)``, the lumped
models' enlarged system (internal DOF, state-space form, complex modes), effective natural
frequencies, and least-squares fits of lumped models to measured tables.  numpy/scipy only.

The models (:mod:`engsim.model.system`) and their closed forms, ``w = 2 pi f``:

- table: ``k*(f) = |k*(f)| exp(i delta(f))``, ``|k*|`` and ``delta`` linear in f, or (the storage/damping
  form) ``k*(f) = K(f) + i w B(f)``, ``K`` and ``B`` linear in f; constant beyond the ends;
- hydraulic (``k_r || c_r`` between base and carried side; carried side -> ``k_f`` -> fluid mass
  ``m_f`` -> ``c_f || k_b`` -> base): carried side ``k*(w) = k_r + i w c_r + k_f (k_b - m_f w^2 + i w c_f) / D``,
  base side (the transmitted force) ``k_base(w) = k_r + i w c_r + k_f (k_b + i w c_f) / D``,
  ``D = k_f + k_b - m_f w^2 + i w c_f`` (``k_b``, the bellows stiffness, 0 unless given);
- maxwell (``k0 || (k1 in series with c1)``): ``k*(w) = k0 + k1 i w c1 / (k1 + i w c1)``.

Forced response (:func:`direct_response`, used by :func:`engsim.analysis.frf.frequency_response`
whenever a mount has a dynamic model): at every frequency the dynamic stiffness is assembled as
``K + i D/pi + i w C - w^2 M`` of the frequency-independent axes plus, for each modelled axis with
unit direction ``a`` (the mount's local axis), ``gC = G_C^T a`` and ``gB = G_B^T a`` (the carried and
base attachment points' motion along ``a``), the exact two-port of the model::

    k11 gC gC^T + k12 (gC gB^T + gB gC^T) + k22 gB gB^T

A table or a Maxwell element (massless node): ``k11 = k22 = -k12 = k*``.  The hydraulic mount with
the fluid mass condensed out (its absolute motion ``q``:
``m_f q'' = k_f (s_C - q) - c_f (q' - s_B') - k_b (q - s_B)``), with ``beta = k_b + i w c_f``:
``k11 = k*``, ``k12 = -(k_r + i w c_r) - beta k_f / D``,
``k22 = k_r + i w c_r + beta (k_f - m_f w^2) / D``; on a ground base only ``k11`` remains.
The force a mount transmits to its base (``FrequencyResponse.mount_forces``) is, along a modelled
axis, the force ON THE BASE ``-(k12 s_C + k22 s_B)`` (= ``k_base u`` on ground), which differs from the
force on the carried side by the fluid mass's inertia.  The modelled axes take their whole complex
stiffness from the model whatever the ``damping`` option (which selects the viscous/structural
damping of the other axes).

The complex-mode superposition (``method="modal"``) needs frequency-independent
matrices: it is refused for these models.  The LUMPED models (no tables) have a time-domain form
instead: :func:`enlarged_system` adds one DOF per hydraulic axis (the fluid mass, absolute motion
along the mount axis) and one massless node per Maxwell axis (a first-order state), giving
symmetric ``M_e, C_e, K_e`` (and ``D_e``); :func:`state_space` its descriptor form
``E s' = A s + B F`` with ``s = (x_massive, z_nodes, v_massive)``; :func:`enlarged_modes` its
complex modes, and :func:`enlarged_response` the forced response by their superposition, which
agrees with :func:`direct_response` to round-off (1e-9 is tested).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from engsim.analysis import linear
from engsim.errors import ModelError, OptionError
from engsim.model.system import (AXIS_NAMES, GROUND, EngineSystem, HydraulicMount, MaxwellMount,
                                 StiffnessTable)

__all__ = ["DynamicAxis", "dynamic_axes", "two_port", "dynamic_stiffness_matrices", "direct_response",
           "EnlargedSystem", "enlarged_system", "state_space", "EnlargedModes", "enlarged_modes",
           "enlarged_response", "EffectiveFrequencies", "effective_frequencies", "StiffnessCurve",
           "stiffness_curve", "MountFit", "fit_mount", "FIT_MODELS", "modal_refusal", "find_axis",
           "loss_peak_hz", "EFFECTIVE_RTOL", "fit_tables", "with_bellows", "base_motion_terms"]

#: Fixed-point tolerance of the effective natural frequencies (relative): round-off of an eigen-solve
#: is ~1e-13, so 1e-10 is converged for any report (frequencies print to 1e-3 Hz).
EFFECTIVE_RTOL = 1e-10
#: Iterations of the plain fixed point before the secant fallback, and of the secant.
_MAX_FIXED_POINT = 100
_MAX_SECANT = 60
#: The lumped models ``engsim fit-mount`` fits.
FIT_MODELS = {"maxwell": MaxwellMount, "hydraulic": HydraulicMount}


# ---- which axes ------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class DynamicAxis:
    """One mount axis with a dynamic model: ``mount`` and ``axis`` indices, the ``model``, its ``label``."""

    mount: int
    axis: int
    model: object
    label: str


def dynamic_axes(system: EngineSystem) -> tuple:
    """Every (mount, axis) with a dynamic model, in mount order then axis order."""
    return tuple(DynamicAxis(j, i, d, f"{m.name}.{AXIS_NAMES[i]}")
                 for j, m in enumerate(system.mounts) for i, d in enumerate(m.dynamic) if d is not None)


def find_axis(system: EngineSystem, mount: str, axis: str | None = None) -> DynamicAxis:
    """The :class:`DynamicAxis` of ``mount`` (its name) and ``axis`` (None: the mount's only modelled axis,
    or compression when it has several); OptionError naming what exists otherwise."""
    names = [m.name for m in system.mounts]
    if mount not in names:
        raise OptionError(f"mount={mount!r}: unknown mount; mounts are {', '.join(names)}")
    j = names.index(mount)
    have = [i for i, d in enumerate(system.mounts[j].dynamic) if d is not None]
    if not have:
        dyn = [a.label for a in dynamic_axes(system)]
        raise OptionError(f"mount={mount!r}: no axis of this mount has a dynamic stiffness ([mounts.dynamic.AXIS]); "
                          + (f"modelled axes: {', '.join(dyn)}" if dyn else "this input has none"))
    if axis is None:
        i = have[0]
    else:
        if axis not in AXIS_NAMES:
            raise OptionError(f"axis={axis!r}: the axes are {', '.join(AXIS_NAMES)}")
        i = AXIS_NAMES.index(axis)
        if i not in have:
            raise OptionError(f"axis={axis!r}: mount {mount} has no dynamic stiffness on this axis; its modelled "
                              f"axes: {', '.join(AXIS_NAMES[k] for k in have)}")
    return DynamicAxis(j, i, system.mounts[j].dynamic[i], f"{mount}.{AXIS_NAMES[i]}")


def modal_refusal(system: EngineSystem) -> str:
    labels = [f"{a.label} ({a.model.kind})" for a in dynamic_axes(system)]
    return ("method='modal' (complex-mode superposition) applies only to frequency-independent mounts; "
            f"this model has frequency-dependent ones: {', '.join(labels)}; use method='direct' (the default), "
            "which assembles K*(w) at every frequency")


# ---- the two-port of each model -------------------------------------------------------------------------

def two_port(model, f_hz):
    """``(k11, k12, k22)`` complex N/m of one modelled axis at ``f_hz`` (module docstring): the forces along
    the axis on the carried side ``-(k11 s_C + k12 s_B)`` and on the base ``-(k12 s_C + k22 s_B)``."""
    f = np.asarray(f_hz, dtype=float)
    if isinstance(model, HydraulicMount) and model.has_decoupler:
        return _decoupled_two_port(model, f)
    if isinstance(model, HydraulicMount):
        w = 2 * np.pi * f
        d = model.k_f + model.k_b - model.m_f * w ** 2 + 1j * w * model.c_f
        rubber = model.k_r + 1j * w * model.c_r
        beta = model.k_b + 1j * w * model.c_f  # the track damping and the bellows, fluid mass to base
        k11 = model.complex_stiffness(f)
        k12 = -rubber - beta * model.k_f / d
        k22 = rubber + beta * (model.k_f - model.m_f * w ** 2) / d
        return k11, k12, k22
    k = model.complex_stiffness(f)
    return k, -k, k


def _decoupler_elements(model: HydraulicMount):
    """The elements of a hydraulic axis with a decoupler, free within its gap, over the local coordinates
    ``(s_C, s_B, q_i, q_d)`` (the carried and base points along the axis, the track's and the decoupler's absolute
    motion): ``(mass diagonal, [(stiffness, damping, vector)])``.  From the energies of the class docstring's
    equations with ``y_i = q_i - s_B``, ``y_d = q_d - s_B``: ``k_f`` on ``x - y = s_C + s_B - q_i - q_d``, ``k_b`` on
    ``y = q_i + q_d - 2 s_B``, ``c_f`` on ``y_i``, ``c_d`` on ``y_d``; ``k_r``, ``c_r`` on ``s_C - s_B``."""
    mass = np.array([0.0, 0.0, model.m_f, model.decoupler_mass])
    elements = [(model.k_r, model.c_r, np.array([1.0, -1.0, 0.0, 0.0])),
                (model.k_f, 0.0, np.array([1.0, 1.0, -1.0, -1.0])),
                (model.k_b, 0.0, np.array([0.0, -2.0, 1.0, 1.0])),
                (0.0, model.c_f, np.array([0.0, -1.0, 1.0, 0.0])),
                (0.0, model.decoupler_damping, np.array([0.0, -1.0, 0.0, 1.0]))]
    return mass, elements


def _decoupled_two_port(model: HydraulicMount, f):
    """``(k11, k12, k22)`` of a hydraulic axis with a free decoupler: the internal ``(q_i, q_d)`` condensed out of
    the local dynamic stiffness of :func:`_decoupler_elements` at each frequency (a 2x2 solve)."""
    w = 2 * np.pi * np.atleast_1d(f)
    mass, elements = _decoupler_elements(model)
    z = -(w ** 2)[:, None, None] * np.diag(mass)[None].astype(complex)
    for k, c, v in elements:
        z = z + (k + 1j * w * c)[:, None, None] * np.outer(v, v)[None]
    ext, inn = z[:, :2, :2], z[:, 2:, 2:]
    cond = ext - z[:, :2, 2:] @ np.linalg.solve(inn, z[:, 2:, :2])
    shape = np.shape(f)
    return (cond[:, 0, 0].reshape(shape), cond[:, 0, 1].reshape(shape), cond[:, 1, 1].reshape(shape))


def _axis_vectors(system: EngineSystem, axes):
    """(gC, gB) each (na, nf): the carried / base attachment points' motion along each modelled axis, per free
    DOF (built on the 6n coordinates, body after body; the held DOF's entries deleted: ``system.restrict``)."""
    nd = system.n_coordinates
    gc, gb = np.zeros((len(axes), nd)), np.zeros((len(axes), nd))
    for r, ax in enumerate(axes):
        m = system.mounts[ax.mount]
        a = m.rotation[:, ax.axis]
        for side, out in ((m.carried, gc), (m.base, gb)):
            if side == GROUND:
                continue
            b = system.body_index(side)
            t = linear.point_transform(np.array(m.position) - np.array(system.all_bodies[b].cg))
            out[r, 6 * b:6 * b + 6] = a @ t
    return system.restrict(gc), system.restrict(gb)


def _zeroed(system: EngineSystem) -> EngineSystem:
    """The system with every modelled axis's reference rate set to 0: its frequency-independent part."""
    mounts = []
    for m in system.mounts:
        if m.has_dynamic:
            rates = tuple(0.0 if d is not None else r for r, d in zip(m.rates, m.dynamic))
            m = dataclasses.replace(m, rates=rates)
        mounts.append(m)
    return dataclasses.replace(system, mounts=tuple(mounts))


def _independent(system: EngineSystem, damping: str):
    """(M, C, K, D) of the frequency-independent axes (modelled axes' rates removed; their viscous and
    structural dampings are 0 by the model's rule)."""
    return linear.damped_matrices(system, damping, stiffness_of=_zeroed(system))


def dynamic_stiffness_matrices(system: EngineSystem, f_hz, damping: str = "both") -> np.ndarray:
    """(nf, 6n, 6n) complex: ``K + i D/pi + i w C`` of the frequency-independent axes plus every modelled
    axis's two-port at each frequency (without ``-w^2 M``)."""
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    m, c, k, d = _independent(system, damping)
    w = 2 * np.pi * f
    z = (k + 1j * d / np.pi)[None] + 1j * w[:, None, None] * c[None]
    axes = dynamic_axes(system)
    gc, gb = _axis_vectors(system, axes)
    for r, ax in enumerate(axes):
        k11, k12, k22 = two_port(ax.model, f)
        cc = np.outer(gc[r], gc[r])
        z += k11[:, None, None] * cc[None]
        if np.any(gb[r]):
            cb = np.outer(gc[r], gb[r])
            z += k12[:, None, None] * (cb + cb.T)[None] + k22[:, None, None] * np.outer(gb[r], gb[r])[None]
    return z


def _mount_forces(system: EngineSystem, x, f, damping):
    """(nf, m, 3) complex, N: each mount's force on its base side, reference axes (the base-side force along
    modelled axes)."""
    w = 2 * np.pi * f
    g = linear.mount_transform(system)  # (m, 3, 6n)
    u = np.einsum("nia,fa->fni", g, x)  # relative deflection, reference axes
    rot = np.array([m.rotation for m in system.mounts])  # (m, 3, 3), columns P Q R
    u_loc = np.einsum("nji,fnj->fni", rot, u)
    kl = np.array([m.rates for m in system.mounts], dtype=complex)[None].repeat(len(f), axis=0)
    if damping in ("both", "structural"):
        kl = kl + 1j * np.array([m.structural for m in system.mounts])[None] / np.pi
    if damping in ("both", "viscous"):
        kl = kl + 1j * w[:, None, None] * np.array([m.viscous for m in system.mounts])[None]
    f_loc = kl * u_loc
    axes = dynamic_axes(system)
    gc, gb = _axis_vectors(system, axes)
    for r, ax in enumerate(axes):
        _, k12, k22 = two_port(ax.model, f)
        f_loc[:, ax.mount, ax.axis] = -(k12 * (x @ gc[r]) + k22 * (x @ gb[r]))
    return np.einsum("nij,fnj->fni", rot, f_loc)


def base_motion_terms(system: EngineSystem, base, f_hz, damping: str = "both"):
    """``(load (nf, 6n), forces (nf, m, 3))`` of prescribed motions ``base`` (nf, m, 3), complex, reference axes, of
    the mounts' base attachment points (ground-based mounts; a row of zeros for the others): the load they put
    on the system, ``G^T k* b`` on the frequency-independent axes and ``-k12 s_B gC`` on a modelled axis
    (``s_B = a . b``), and what they add to each mount's force on its base, ``-k* b`` and ``-k22 s_B a``
    (:func:`engsim.analysis.frf.frequency_response`'s base inputs)."""
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    w = 2 * np.pi * f
    b = np.asarray(base, complex)
    indep = _zeroed(system)
    rot = np.array([m.rotation for m in system.mounts])  # (m, 3, 3), columns P Q R
    kl = np.array([m.rates for m in indep.mounts], dtype=complex)[None].repeat(len(f), axis=0)
    if damping in ("both", "structural"):
        kl = kl + 1j * np.array([m.structural for m in indep.mounts])[None] / np.pi
    if damping in ("both", "viscous"):
        kl = kl + 1j * w[:, None, None] * np.array([m.viscous for m in indep.mounts])[None]
    kb = np.einsum("nij,fnj->fni", rot, kl * np.einsum("nji,fnj->fni", rot, b))  # k* b
    load = np.einsum("nia,fni->fa", linear.mount_transform(system), kb)
    forces = -kb
    axes = dynamic_axes(system)
    gc, _ = _axis_vectors(system, axes)
    for r, ax in enumerate(axes):
        if system.mounts[ax.mount].base != GROUND:
            continue
        a = rot[ax.mount][:, ax.axis]
        s_b = b[:, ax.mount] @ a
        _, k12, k22 = two_port(ax.model, f)
        load = load - (k12 * s_b)[:, None] * gc[r][None]
        forces[:, ax.mount] -= (k22 * s_b)[:, None] * a[None]
    return load, forces


def direct_response(system: EngineSystem, load, f_hz, damping: str = "both"):
    """``(x, forces)``: the C.G. response (nf, 6n) to the generalized force ``load`` (6n,) and each mount's
    force on its base side (nf, m, 3), by a direct complex solve of ``K*(w) - w^2 M`` per frequency."""
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    w = 2 * np.pi * f
    z = dynamic_stiffness_matrices(system, f, damping) - (w ** 2)[:, None, None] * linear.mass_matrix(system)[None]
    rhs = np.broadcast_to(np.asarray(load, complex), (len(f), system.n_dof))[..., None]
    try:
        x = np.linalg.solve(z, rhs)[..., 0]
    except np.linalg.LinAlgError:
        raise ModelError("the dynamic stiffness K*(w) - w^2 M is singular at a requested frequency", field="mounts",
                         hint="add damping, move the frequency, or " + linear.SINGULAR_HINT) from None
    return x, _mount_forces(system, x, f, damping)


# ---- the enlarged system of the lumped models -------------------------------------------------------------

@dataclass(frozen=True)
class EnlargedSystem:
    """The body DOF (6n) and the lumped models' internal DOF, as one second-order system
    ``M x'' + C x' + (K + i D/pi) x = F``.

    Attributes
    ----------
    mass, damping, stiffness, structural : (N, N) float
        ``M_e`` (zero rows/columns on the massless Maxwell nodes), ``C_e``, ``K_e``, ``D_e``; symmetric
        (``K_e`` not where the system has a non-symmetric preload stiffness).
    n_body_dof : int
        6n: the first DOF are the bodies'.
    labels : tuple of str
        Every DOF: ``engine.X ...``, then ``MOUNT.AXIS.fluid`` (hydraulic: the fluid mass's absolute
        displacement along the mount axis, m) or ``MOUNT.AXIS.node`` (maxwell: the series node's, m).
    massless : (N,) bool
        The Maxwell nodes.
    axes : tuple of DynamicAxis
        The modelled axes, in the order of the internal DOF.
    """

    mass: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray
    structural: np.ndarray
    n_body_dof: int
    labels: tuple
    massless: np.ndarray
    axes: tuple

    @property
    def n_dof(self) -> int:
        return len(self.labels)


def enlarged_system(system: EngineSystem, damping: str = "both") -> EnlargedSystem:
    """The :class:`EnlargedSystem` of a system whose modelled axes are all lumped (hydraulic or maxwell).

    Raises ModelError for a tabled axis: a table is not a time-domain model (``engsim fit-mount`` fits one).
    """
    axes = dynamic_axes(system)
    tables = [a.label for a in axes if isinstance(a.model, StiffnessTable)]
    if tables:
        raise ModelError(f"{', '.join(tables)}: a measured table is not a time-domain model (no internal states)",
                         field="mounts.dynamic",
                         hint="fit a lumped model to it (engsim.analysis.dynamic_stiffness.fit_mount with model='maxwell' or 'hydraulic') and use "
                              "that model")
    m, c, k, d = _independent(system, damping)
    nb, ni = system.n_dof, len(axes)
    decoupled = [r for r, ax in enumerate(axes) if isinstance(ax.model, HydraulicMount) and ax.model.has_decoupler]
    n = nb + ni + len(decoupled)  # the decoupler DOF after every axis's own internal DOF
    me, ce, ke, de = (np.zeros((n, n)) for _ in range(4))
    me[:nb, :nb], ce[:nb, :nb], ke[:nb, :nb], de[:nb, :nb] = m, c, k, d
    gc, gb = _axis_vectors(system, axes)
    massless = np.zeros(n, bool)
    labels = list(system.dof_names)

    def add(mat, coef, vec):
        mat += coef * np.outer(vec, vec)

    for r, ax in enumerate(axes):
        p = nb + r
        vc, vb, e = np.zeros(n), np.zeros(n), np.zeros(n)
        vc[:nb], vb[:nb], e[p] = gc[r], gb[r], 1.0
        mod = ax.model
        if isinstance(mod, HydraulicMount) and mod.has_decoupler:  # the free decoupler (small-amplitude limit)
            q = nb + ni + decoupled.index(r)
            ed = np.zeros(n)
            ed[q] = 1.0
            local = np.stack([vc, vb, e, ed])  # (s_C, s_B, q_i, q_d) -> the DOF
            _, elements = _decoupler_elements(mod)
            me[p, p], me[q, q] = mod.m_f, mod.decoupler_mass
            for kk, cc, v in elements:
                add(ke, kk, v @ local)
                add(ce, cc, v @ local)
            labels.append(f"{ax.label}.fluid")
        elif isinstance(mod, HydraulicMount):
            add(ke, mod.k_r, vc - vb)
            add(ce, mod.c_r, vc - vb)
            me[p, p] = mod.m_f
            add(ke, mod.k_f, vc - e)  # carried side -> k_f -> fluid mass
            add(ce, mod.c_f, e - vb)  # fluid mass -> c_f -> base
            add(ke, mod.k_b, e - vb)  # fluid mass -> k_b (bellows) -> base, beside c_f
            labels.append(f"{ax.label}.fluid")
        else:  # MaxwellMount
            add(ke, mod.k0, vc - vb)
            add(ke, mod.k1, vc - e)   # carried side -> k1 -> node
            add(ce, mod.c1, e - vb)   # node -> c1 -> base
            massless[p] = True
            labels.append(f"{ax.label}.node")
    labels += [f"{axes[r].label}.decoupler" for r in decoupled]
    return EnlargedSystem(mass=me, damping=ce, stiffness=ke, structural=de, n_body_dof=nb, labels=tuple(labels),
                          massless=massless, axes=axes)


def state_space(es: EnlargedSystem):
    """``(E, A, B, order)``: the descriptor form ``E s' = A s + B F`` (F the (6n,) load on the bodies).

    States ``s = (x_a, z_b, v_a)``: ``a`` the DOF with mass (bodies, fluid masses), ``b`` the massless
    nodes (their velocities are not states: first order), ``v_a = x_a'``; ``order`` (index arrays a, b).
    Rows: ``x_a' = v_a``; ``M_aa v_a' + C_ab z_b' = -K_aa x_a - K_ab z_b - C_aa v_a + F``;
    ``C_bb z_b' = -K_ba x_a - K_bb z_b - C_ba v_a``; ``K`` includes ``i D/pi`` (A is complex then).
    E is invertible (``M_aa`` and ``C_bb`` are).
    """
    a = np.flatnonzero(~es.massless)
    b = np.flatnonzero(es.massless)
    na, nb_ = len(a), len(b)
    kc = es.stiffness + 1j * es.structural / np.pi
    m, c = es.mass, es.damping
    n = 2 * na + nb_
    e = np.zeros((n, n))
    amat = np.zeros((n, n), complex)
    ia, ib, iv = slice(0, na), slice(na, na + nb_), slice(na + nb_, n)
    e[ia, ia] = np.eye(na)
    e[iv, ib] = c[np.ix_(a, b)]
    e[iv, iv] = m[np.ix_(a, a)]
    e[ib, ib] = c[np.ix_(b, b)]
    e[ib, iv] = 0.0
    amat[ia, iv] = np.eye(na)
    amat[iv, ia] = -kc[np.ix_(a, a)]
    amat[iv, ib] = -kc[np.ix_(a, b)]
    amat[iv, iv] = -c[np.ix_(a, a)]
    amat[ib, ia] = -kc[np.ix_(b, a)]
    amat[ib, ib] = -kc[np.ix_(b, b)]
    amat[ib, iv] = -c[np.ix_(b, a)]
    # rows of the massless nodes: C_bb z_b' + C_ba v_a = ...  -> the C_ba v_a term is a state term (above);
    # rows of v_a: M_aa v_a' + C_ab z_b' (E) = ...
    bmat = np.zeros((n, es.n_body_dof))
    body = a[a < es.n_body_dof]
    bmat[na + nb_ + np.searchsorted(a, body), body] = 1.0
    return e, amat, bmat, (a, b)


@dataclass(frozen=True)
class EnlargedModes(linear.EigenvalueFrequencies):
    """Complex modes of the enlarged system (:func:`enlarged_modes`).

    ``eigenvalues`` (n_osc,) the oscillatory roots with positive imaginary part, ascending by it;
    ``vectors`` (N, n_osc) their displacement part over every DOF (bodies then internal), largest = +1;
    ``relaxation_rates`` (1/s, ascending): the real roots (Maxwell nodes, overdamped fluid masses);
    ``labels``: the N DOF names.  Properties as :class:`engsim.analysis.linear.ComplexModes`.
    """

    eigenvalues: np.ndarray
    vectors: np.ndarray
    relaxation_rates: np.ndarray
    labels: tuple
    n_body_dof: int

    @property
    def overdamped_rates(self) -> np.ndarray:
        """The relaxation rates (the name :func:`engsim.report.frf.format_text` reads), two per 'mode'."""
        return self.relaxation_rates


def _scaled(es: EnlargedSystem):
    """The state-space form in scaled coordinates (better conditioned): DOF ``x = S y`` with ``S`` the inverse
    square root of the diagonal mass (of ``C_ii / w0`` on the massless nodes) and time ``w0 t``.  Returns
    ``(E, A, B, (a, b), S, w0)`` of the scaled system."""
    diag_m = np.diag(es.mass).copy()
    diag_k = np.abs(np.diag(es.stiffness))
    heavy = ~es.massless
    w0 = float(np.sqrt(np.mean(diag_k[heavy] / diag_m[heavy])))
    s = np.where(heavy, 1.0 / np.sqrt(np.where(heavy, diag_m, 1.0)),
                 np.sqrt(w0 / np.maximum(np.diag(es.damping), 1e-300)))
    sm = np.diag(s)
    scaled = EnlargedSystem(mass=sm @ es.mass @ sm, damping=sm @ es.damping @ sm / w0,
                            stiffness=sm @ es.stiffness @ sm / w0 ** 2, structural=sm @ es.structural @ sm / w0 ** 2,
                            n_body_dof=es.n_body_dof, labels=es.labels, massless=es.massless, axes=es.axes)
    e, amat, bmat, order = state_space(scaled)
    return e, amat, bmat * s[:es.n_body_dof][None, :] / w0 ** 2, order, s, w0


def _eig(es):
    e, amat, bmat, (a, b), s, w0 = _scaled(es)
    lam, left, right = scipy.linalg.eig(amat, e, left=True, right=True)  # A v = lam E v; u^H A = lam u^H E
    if not np.all(np.isfinite(lam)):
        raise ModelError("the enlarged system's modes are degenerate (an infinite eigenvalue)", field="mounts",
                         hint=linear.SINGULAR_HINT)
    left = left.conj()  # u^T A = lam u^T E
    for i in range(len(lam)):  # one two-sided inverse-iteration step per mode (as engsim.analysis.frf)
        shifted = amat - lam[i] * e
        try:
            v = np.linalg.solve(shifted, e @ right[:, i])
            u = np.linalg.solve(shifted.T, e.T @ left[:, i])
        except np.linalg.LinAlgError:
            continue
        v /= np.linalg.norm(v)
        u /= np.linalg.norm(u)
        lam[i], left[:, i], right[:, i] = (u @ amat @ v) / (u @ e @ v), u, v
    return lam, left, right, e, bmat, (a, b), s, w0


def enlarged_modes(system: EngineSystem, damping: str = "both") -> EnlargedModes:
    """The complex modes of the lumped models' enlarged system (see :func:`state_space`)."""
    es = enlarged_system(system, damping)
    lam, _, right, _, _, (a, b), s, w0 = _eig(es)
    lam = lam * w0
    # how many oscillate: count on the viscous-only problem (structural damping tilts real roots off the axis)
    if np.any(es.structural):
        es0 = dataclasses.replace(es, structural=np.zeros_like(es.structural))
        lam0 = _eig(es0)[0] * w0
    else:
        lam0 = lam
    n_osc = int(np.sum(lam0.imag > 1e-9 * np.abs(lam0)))
    up = np.flatnonzero(lam.imag > 0)
    keep = up[np.argsort(-lam.imag[up] / np.abs(lam[up]))][:n_osc]
    keep = keep[np.argsort(lam.imag[keep])]
    rest = np.setdiff1d(np.arange(len(lam)), np.concatenate([keep, np.flatnonzero(lam.imag < 0)[:n_osc]]))
    lam_real = lam0[np.abs(lam0.imag) <= 1e-9 * np.abs(lam0)]
    rates = np.sort(-lam_real.real) if not np.any(es.structural) else np.sort(-lam[rest].real)[:len(lam_real)]
    na = len(a)
    disp = np.zeros((es.n_dof, len(keep)), complex)
    disp[a] = right[:na, keep]
    disp[b] = right[na:na + len(b), keep]
    disp *= s[:, None]
    lead = disp[np.argmax(np.abs(disp[:es.n_body_dof]), axis=0), np.arange(len(keep))] if len(keep) else np.ones(0)
    return EnlargedModes(eigenvalues=lam[keep], vectors=disp / lead, relaxation_rates=rates, labels=es.labels,
                         n_body_dof=es.n_body_dof)


def enlarged_response(system: EngineSystem, load, f_hz, damping: str = "both", *, method: str = "modal"):
    """``(x, internal, forces)``: the response of the enlarged system to the (6n,) ``load`` at ``f_hz``:
    body DOF (nf, 6n), internal DOF (nf, n_internal), each mount's force on its base (nf, m, 3).

    ``method="modal"``: superposition of the state-space modes with their left eigenvectors,
    ``s(w) = sum_i v_i (u_i^T B F) / ((i w - lambda_i) u_i^T E v_i)``; ``"direct"``: one solve of
    ``(K_e + i D_e/pi + i w C_e - w^2 M_e) x = F`` per frequency.
    """
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    w = 2 * np.pi * f
    es = enlarged_system(system, damping)
    nb, n = es.n_body_dof, es.n_dof
    fe = np.zeros(n, complex)
    fe[:nb] = np.asarray(load, complex)
    if method == "direct":
        z = ((es.stiffness + 1j * es.structural / np.pi)[None] + 1j * w[:, None, None] * es.damping[None]
             - (w ** 2)[:, None, None] * es.mass[None])
        xe = np.linalg.solve(z, np.broadcast_to(fe, (len(f), n))[..., None])[..., 0]
    elif method == "modal":
        lam, left, right, e, bmat, (a, b), s, w0 = _eig(es)
        mi = np.einsum("ai,ab,bi->i", left, e, right)
        proj = (left.T @ (bmat @ np.asarray(load, complex))) / mi
        states = (proj[None, :] / (1j * w[:, None] / w0 - lam[None, :])) @ right.T
        na = len(a)
        xe = np.zeros((len(f), n), complex)
        xe[:, a] = states[:, :na]
        xe[:, b] = states[:, na:na + len(b)]
        xe *= s[None, :]
    else:
        raise OptionError(f"method must be 'modal' or 'direct', got {method!r}")
    x = xe[:, :nb]
    forces = _mount_forces(_zeroed_forces_system(system), x, f, damping)
    gc, gb = _axis_vectors(system, es.axes)
    for r, ax in enumerate(es.axes):
        mod, q = ax.model, xe[:, nb + r]
        s_c, s_b = x @ gc[r], x @ gb[r]
        if isinstance(mod, HydraulicMount):
            fb = (mod.k_r + 1j * w * mod.c_r) * (s_c - s_b) + (mod.k_b + 1j * w * mod.c_f) * (q - s_b)
        else:
            fb = mod.k0 * (s_c - s_b) + mod.k1 * (s_c - q)
        a_vec = system.mounts[ax.mount].rotation[:, ax.axis]
        forces[:, ax.mount] += fb[:, None] * a_vec[None, :]
    return x, xe[:, nb:], forces


def _zeroed_forces_system(system):
    """The system with the modelled axes removed from the mounts (rates 0, no models): the ordinary axes'
    forces alone (the modelled axes' are added by the caller)."""
    mounts = []
    for m in _zeroed(system).mounts:
        mounts.append(dataclasses.replace(m, dynamic=(None, None, None)) if m.has_dynamic else m)
    return dataclasses.replace(system, mounts=tuple(mounts))


# ---- effective natural frequencies ---------------------------------------------------------------------

@dataclass(frozen=True)
class EffectiveFrequencies:
    """Natural frequencies with each modelled axis at its storage stiffness ``k'(f) = Re k*(f)`` at the
    mode's own frequency: for mode j, ``f`` with ``f = f_j(K(k'(f)))`` (a fixed point per mode).

    ``reference_hz`` (6n,): the reference-rate ones (``rates``); ``effective_hz`` (6n,); ``iterations``
    (6n,); ``converged`` (6n,) bool (False: the last iterate is reported and the flag says so);
    ``storage`` (6n, n_axes) N/m: each modelled axis's ``k'`` at the mode's effective frequency;
    ``axis_labels``.
    """

    reference_hz: np.ndarray
    effective_hz: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    storage: np.ndarray
    axis_labels: tuple


def _mode_at(system_k0, gcb, models, m, f, ref_shape):
    """(frequency Hz, shape) of the mode of K(k'(f)) closest (MAC, mass-weighted) to ``ref_shape``."""
    k = system_k0.copy()
    for g, mod in zip(gcb, models):
        k += float(np.real(mod.complex_stiffness(f))) * np.outer(g, g)
    if linear.is_symmetric(k):
        om2, v = scipy.linalg.eigh(k, m)
    else:  # a model at an operating point (preload stiffness): the general problem, real parts
        om2, v = scipy.linalg.eig(k, m)
        om2, v = om2.real, v.real
        v = v / np.sqrt(np.abs(np.einsum("ij,ik,kj->j", v, m, v)))[None, :]
    mac = (v.T @ m @ ref_shape) ** 2
    j = int(np.argmax(mac))
    return float(np.sqrt(max(om2[j], 0.0)) / (2 * np.pi)), v[:, j]


def effective_frequencies(system: EngineSystem, *, rtol: float = EFFECTIVE_RTOL) -> EffectiveFrequencies:
    """The :class:`EffectiveFrequencies` of ``system`` (undamped; the modelled axes at ``k'(f)``; on a body base
    the deflection's ``k'`` acts on the relative motion, the fluid mass's inertia left out)."""
    axes = dynamic_axes(system)
    m = linear.mass_matrix(system)
    ref = linear.modes(m, linear.stiffness_matrix(system), dof_names=system.dof_names)
    k0 = linear.stiffness_matrix(_zeroed(system))
    gc, gb = _axis_vectors(system, axes)
    gcb = gc - gb
    models = [a.model for a in axes]
    nd = system.n_dof
    eff, its, ok = np.zeros(nd), np.zeros(nd, int), np.zeros(nd, bool)
    for j in range(nd):
        f_ref = float(ref.frequencies_hz[j])
        shape = ref.vectors[:, j]
        f, n_it, done = f_ref, 0, False

        def g(x):
            return _mode_at(k0, gcb, models, m, x, shape)[0]

        for n_it in range(1, _MAX_FIXED_POINT + 1):
            f_new = g(f)
            if abs(f_new - f) <= rtol * max(f_new, 1e-300):
                f, done = f_new, True
                break
            f = f_new
        if not done:  # secant on h(f) = g(f) - f from the reference
            x0, x1 = f_ref, g(f_ref)
            h0, h1 = g(x0) - x0, g(x1) - x1
            for k in range(_MAX_SECANT):
                if h1 == h0:
                    break
                x2 = max(x1 - h1 * (x1 - x0) / (h1 - h0), 1e-6 * f_ref)
                x0, h0, x1 = x1, h1, x2
                h1 = g(x1) - x1
                n_it += 1
                if abs(h1) <= rtol * x1:
                    f, done = x1, True
                    break
            if not done:
                f = x1 if math.isfinite(x1) else f_ref
        eff[j], its[j], ok[j] = f, n_it, done
    storage = np.array([[float(np.real(mod.complex_stiffness(fe))) for mod in models] for fe in eff]).reshape(nd, -1)
    return EffectiveFrequencies(reference_hz=np.asarray(ref.frequencies_hz), effective_hz=eff, iterations=its,
                                converged=ok, storage=storage, axis_labels=tuple(a.label for a in axes))


# ---- one axis's curve ------------------------------------------------------------------------------------

def loss_peak_hz(model, fmin: float, fmax: float) -> float | None:
    """Hz: the frequency of the largest loss angle of a lumped model in [fmin, fmax] (a dense scan refined by a
    bounded scalar search to 1e-9 Hz), or None for a table (its peak is a row) / no interior peak."""
    if isinstance(model, StiffnessTable):
        return None
    from scipy.optimize import minimize_scalar
    f = np.geomspace(max(fmin, 1e-6), fmax, 2001)
    delta = np.angle(model.complex_stiffness(f))
    i = int(np.argmax(delta))
    if i in (0, len(f) - 1):
        return None
    res = minimize_scalar(lambda x: -float(np.angle(model.complex_stiffness(x))), bounds=(f[i - 1], f[i + 1]),
                          method="bounded", options={"xatol": 1e-9})
    return float(res.x)


@dataclass(frozen=True)
class StiffnessCurve:
    """One modelled axis against frequency (``engsim dynamic-stiffness``).

    ``frequencies_hz`` (nf,); ``stiffness`` (nf,) complex N/m, the carried-side ``k*(f)``;
    ``base_stiffness`` (nf,) complex, the transmitted (base-side) one; ``magnitude``, ``loss_angle_deg``,
    ``storage``, ``loss`` properties; ``table`` the StiffnessTable (its rows are the data points) or None;
    ``model`` the model; ``label`` ``MOUNT.AXIS``; ``reference_rate`` N/m; ``peak_hz`` the loss-angle
    peak of a lumped model (None for a table or none inside the band).
    """

    frequencies_hz: np.ndarray
    stiffness: np.ndarray
    base_stiffness: np.ndarray
    model: object
    label: str
    reference_rate: float
    peak_hz: float | None = None
    table: StiffnessTable | None = None

    @property
    def magnitude(self) -> np.ndarray:
        return np.abs(self.stiffness)

    @property
    def loss_angle_deg(self) -> np.ndarray:
        return np.degrees(np.angle(self.stiffness))

    @property
    def storage(self) -> np.ndarray:
        return self.stiffness.real

    @property
    def loss(self) -> np.ndarray:
        return self.stiffness.imag


def stiffness_curve(system: EngineSystem, mount: str, axis: str | None, f_hz) -> StiffnessCurve:
    """The :class:`StiffnessCurve` of ``mount``'s modelled ``axis`` at ``f_hz``."""
    ax = find_axis(system, mount, axis)
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    mod = ax.model
    return StiffnessCurve(frequencies_hz=f, stiffness=np.asarray(mod.complex_stiffness(f), complex),
                          base_stiffness=np.asarray(mod.base_stiffness(f), complex), model=mod, label=ax.label,
                          reference_rate=float(system.mounts[ax.mount].rates[ax.axis]),
                          peak_hz=loss_peak_hz(mod, float(f.min()), float(f.max())),
                          table=mod if isinstance(mod, StiffnessTable) else None)


# ---- fitting a lumped model to a table ------------------------------------------------------------------

@dataclass(frozen=True)
class MountFit:
    """A lumped model fitted to a table (``engsim fit-mount``).

    ``model`` (HydraulicMount or MaxwellMount); ``residual_rms``: the RMS over the rows of
    ``|k_model(f) - k_table(f)| / |k_table(f)|`` (relative, complex plane); ``residual_max`` its largest;
    ``residuals`` (rows,) the relative complex residual of each row; ``cost`` least_squares' cost;
    ``nfev``; ``success``; ``message``; ``starts`` how many starting points were tried; ``at_bound``: the
    parameters that ended at a bound of the range an input file may hold (:data:`FIT_RANGE`): the table does
    not determine them, and the model does not describe the table there (a hydraulic fit of plain rubber
    data drives the fluid mass to zero).
    """

    model: object
    residual_rms: float
    residual_max: float
    residuals: np.ndarray
    cost: float
    nfev: int
    success: bool
    message: str
    starts: int
    table: StiffnessTable = field(repr=False, default=None)
    at_bound: tuple = ()


def _starts(kind, f, k):
    """Starting parameter vectors (SI) for a fit, from the table's shape."""
    w = 2 * np.pi * f
    kr0 = max(float(k[0].real), 1e-6 * float(np.abs(k).max()))
    k_hi = max(float(k[-1].real), kr0 * 1.01)
    i_pk = int(np.argmax(np.angle(k)))
    w_pk = float(w[i_pk]) if w[i_pk] > 0 else float(w[w > 0].min() if np.any(w > 0) else 1.0)
    out = []
    if kind == "maxwell":
        k1 = max(k_hi - kr0, 0.05 * kr0)
        for s1 in (0.3, 1.0, 3.0):
            for s2 in (0.3, 1.0, 3.0):
                c1 = k1 * s1 * math.sqrt(1 + k1 * s1 / kr0) / w_pk * s2
                out.append((kr0, k1 * s1, c1))
        return out
    # hydraulic: k(inf) = k_r + k_f; the loss peak near the track resonance
    kf = max(k_hi - kr0, 0.2 * kr0)
    cr = max(float(k[-1].imag - np.abs(k[-1]) * 0) / max(float(w[-1]), 1.0) * 0.05, 1e-6 * kr0 / max(w_pk, 1.0))
    for s1 in (0.5, 1.0, 2.0):
        for zeta in (0.1, 0.3, 1.0):
            mf = kf * s1 / w_pk ** 2
            out.append((kr0, cr, mf, 2 * zeta * math.sqrt(kf * s1 * mf), kf * s1))
    return out


#: The range of a fitted parameter (SI): what an input file may hold (engsim.io.limits' MAGNITUDE_MIN/MAX), so that a
#: fit can be written into a model file and read back.
FIT_RANGE = (1e-20, 1e20)


def with_bellows(model: HydraulicMount, k_b: float) -> HydraulicMount:
    """The hydraulic model with bellows stiffness ``k_b`` whose carried-side ``k*(w)`` equals ``model``'s.

    The carried-side stiffness does not determine ``k_b``: with ``K = k_f + k_b``,
    ``k*(w) = k_r + k_f + i w c_r - k_f^2 / (K - m_f w^2 + i w c_f)`` is the same function for every model with
    the same ``c_r``, ``k_r + k_f``, ``k_f^2 / K``, ``m_f / k_f^2`` and ``c_f / k_f^2``.  So a model (``model.k_b``
    may be any value, 0 included) maps to one with a given ``k_b``: ``k_f`` the positive root of
    ``k_f^2 = k_f' (k_f + k_b)`` (``k_f'`` the given model's ``k_f^2 / K``), then ``m_f``, ``c_f`` and ``k_r``
    from the invariants.  The base-side (transmitted) stiffness differs between them: at high frequency it
    tends to ``k_r``, which changes.  ModelError when ``k_b`` leaves no positive ``k_r``.
    """
    k_b = float(k_b)
    bulge = model.k_f ** 2 / (model.k_f + model.k_b)  # the invariants k_f^2 / K, m_f / k_f^2, c_f / k_f^2
    mass, track = model.m_f / model.k_f ** 2, model.c_f / model.k_f ** 2
    k_f = 0.5 * (bulge + math.sqrt(bulge ** 2 + 4 * bulge * k_b))
    k_r = model.k_r + model.k_f - k_f
    if not k_r > 0:
        raise ModelError(f"a bellows stiffness of {k_b:g} N/m leaves no positive main-rubber stiffness for this "
                         f"table (k_r would be {k_r:g} N/m)", field="k_b",
                         hint="the bellows takes stiffness from the main rubber: give a smaller k_b")
    return HydraulicMount(k_r=k_r, c_r=model.c_r, m_f=mass * k_f ** 2, c_f=track * k_f ** 2, k_f=k_f, k_b=k_b)


def fit_mount(table: StiffnessTable, model: str, *, x0=None, k_b: float | None = None) -> MountFit:
    """Fit a lumped ``model`` ("maxwell" or "hydraulic") to ``table`` by least squares in the complex plane.

    Residual of row i: ``(k_model(f_i) - k_i) / |k_i|`` split into real and imaginary parts (rows of zero
    stiffness weighted by the table's largest instead); parameters as logarithms (positive), solved with
    :func:`scipy.optimize.least_squares` (trust-region, tolerances at round-off) from several starts derived
    from the table's shape (or ``x0``, SI parameters in the model's order, without ``k_b``), the best kept.
    The table may be in either form (its ``k*(f)`` at the rows is fitted).

    A table of the carried-side ``k*(f)`` does not determine the bellows stiffness ``k_b`` (every ``k_b`` has
    a model with the same ``k*(f)``: :func:`with_bellows`), so a hydraulic fit is of the five parameters with
    ``k_b = 0``; ``k_b`` (N/m, known from elsewhere, e.g. the lower chamber's compliance) gives the model
    with that bellows stiffness and the same ``k*(f)``, by :func:`with_bellows` of the fit.
    """
    from scipy.optimize import least_squares
    if model not in FIT_MODELS:
        raise OptionError(f"model={model!r}: must be one of {', '.join(FIT_MODELS)}")
    cls = FIT_MODELS[model]
    if k_b is not None and model != "hydraulic":
        raise OptionError(f"k_b={k_b!r}: only the hydraulic model has a bellows stiffness, not {model!r}")
    names = tuple(p for p in cls.PARAMS if p not in getattr(cls, "DEFAULTS", {}))  # k_b: not fitted
    f = np.asarray(table.frequency_hz, float)
    k = np.asarray(table.complex_stiffness(f), complex)
    if len(f) < len(names):
        raise OptionError(f"{table.source or 'the table'}: {len(f)} rows; a {model} model has {len(names)} parameters: give at "
                          f"least {len(names)} rows")
    scale = np.maximum(np.abs(k), 1e-12 * float(np.abs(k).max() or 1.0))

    def resid(theta):
        with np.errstate(over="ignore", invalid="ignore", divide="ignore", under="ignore"):
            r = (_eval(cls, np.exp(theta), f) - k) / scale
        r = np.concatenate([r.real, r.imag])
        return np.where(np.isfinite(r), r, 1e10)

    starts = [tuple(x0)] if x0 is not None else _starts(model, f, k)
    if any(len(s) != len(names) for s in starts):
        raise OptionError(f"x0 must give {len(names)} parameters ({', '.join(names)}), got {len(starts[0])}")
    lo, hi = np.log(FIT_RANGE[0]), np.log(FIT_RANGE[1])
    best = None
    for s in starts:
        th = np.clip(np.log(np.maximum(np.asarray(s, float), 1e-300)), lo * (1 - 1e-9), hi * (1 - 1e-9))
        res = least_squares(resid, th, method="trf", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=4000,
                            bounds=(lo, hi))
        if best is None or res.cost < best.cost:
            best = res
    p = np.exp(best.x)
    at_bound = tuple(name for name, t in zip(names, best.x) if min(t - lo, hi - t) < 1e-6 * (hi - lo))
    try:
        fitted = cls(*p.tolist())
    except ModelError as exc:  # pragma: no cover - exp() is positive and finite here
        raise ModelError(f"the fit left the model's range: {exc.message}", field="fit-mount") from None
    if k_b is not None:
        fitted = with_bellows(fitted, k_b)
    rel = np.abs(fitted.complex_stiffness(f) - k) / scale
    return MountFit(model=fitted, residual_rms=float(np.sqrt(np.mean(rel ** 2))), residual_max=float(rel.max()),
                    residuals=rel, cost=float(best.cost), nfev=int(best.nfev), success=bool(best.success),
                    message=str(best.message), starts=len(starts), table=table, at_bound=at_bound)


def fit_tables(system: EngineSystem, model: str = "maxwell"):
    """``(system, fits)``: ``system`` with every tabled axis replaced by the lumped ``model`` fitted to its table
    (:func:`fit_mount`), so that it has a time-domain form; ``fits`` maps ``MOUNT.AXIS`` to its :class:`MountFit`.
    (What ``verify`` checks on a tabled mount when the user asks for a fit.)"""
    fits, mounts = {}, list(system.mounts)
    for ax in dynamic_axes(system):
        if isinstance(ax.model, StiffnessTable):
            fit = fit_mount(ax.model, model)
            fits[ax.label] = fit
            m = mounts[ax.mount]
            dyn = list(m.dynamic)
            dyn[ax.axis] = fit.model
            mounts[ax.mount] = dataclasses.replace(m, dynamic=tuple(dyn))
    return dataclasses.replace(system, mounts=tuple(mounts)), fits


def _eval(cls, p, f):
    w = 2 * np.pi * f
    if cls is MaxwellMount:
        k0, k1, c1 = p
        return k0 + k1 * 1j * w * c1 / (k1 + 1j * w * c1)
    k_r, c_r, m_f, c_f, k_f = p[:5]
    k_b = p[5] if len(p) > 5 else 0.0
    return k_r + 1j * w * c_r + k_f * (k_b - m_f * w ** 2 + 1j * w * c_f) / (k_f + k_b - m_f * w ** 2 + 1j * w * c_f)

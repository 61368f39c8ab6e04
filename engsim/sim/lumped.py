"""Frequency-dependent mounts in MuJoCo (issue 12): the lumped models, built exactly, element by element.

The lumped models in MuJoCo
---------------------------
A mount axis ``d`` (its P, Q or R direction, fixed to the mount's base) with a lumped model is built by
:func:`add_lumped_axis` as the pinned topology, element by element:

``hydraulic`` (:class:`~engsim.model.system.HydraulicMount`)
    * the main rubber ``k_r``, ``c_r``: the axis's usual spring-damper tendon ``<mount>_<axis>`` (rest length
      :data:`~engsim.sim.elements.ANCHOR_LENGTH`, from an anchor on the base ``L`` behind the mount point to the
      carried body's site), with ``k_r`` and ``c_r`` instead of the reference rate and ``viscous``;
    * the effective fluid mass ``m_f``: a body ``<mount>_<axis>_fluid`` at the mount point on ONE slide joint
      ``<mount>_<axis>_fluid_slide`` along ``d``: it moves only along the axis.  Its coordinate is the fluid
      mass's ABSOLUTE motion along the axis, as the analytic enlarged system has it
      (:func:`engsim.analysis.dynamic_stiffness.enlarged_system`:
      ``m_f q'' = k_f (s_C - q) - c_f (q' - s_B') - k_b (q - s_B)``),
      so the body is a child of the world, at rest with the base at the reference pose (for a mount on ground
      the joint is fixed to the base).  It carries no weight (``gravcomp = 1``: the area-ratio amplified mass
      is not a mass that sits on the base);
    * the inertia-track damping ``c_f`` between the fluid mass and the base: on ground the slide joint's own
      damping, which acts on the joint velocity, i.e. exactly on the fluid's velocity relative to the base,
      its reaction on the base; on a moving base a damper tendon ``<mount>_<axis>_track`` from an anchor on the
      base ``L`` behind the mount point to the fluid body (length rate ``q' - s_B'`` to first order);
    * the bellows stiffness ``k_b`` (when it is not 0) between the fluid mass and the base, beside ``c_f``: the
      fluid body's tendon to the base ``<mount>_<axis>_bellows``, from an anchor on the base (the world on
      ground) ``L`` behind the mount point to the fluid body, rest length ``L``: its length is
      ``L + q - s_B`` to first order (exactly, on ground: the body slides along the tendon), its tension
      ``k_b (q - s_B)`` pulls the fluid mass back and the base forward;
    * the bulge stiffness ``k_f`` between the carried attachment point and the fluid mass: a tendon
      ``<mount>_<axis>_bulge`` from an anchor on the fluid body ``L`` behind it along ``d`` to the carried site,
      rest length ``L``: its length is ``L + d . u - y`` to first order (``u`` the carried point's motion
      relative to the base, ``y`` the slide coordinate), so its linearization is exactly ``k_f (x - y)`` with
      ``x = d . u``, the same first-order exactness (and ``|u_perp|^2 / 2L`` nonlinearity) as the main tendon.

``maxwell`` (:class:`~engsim.model.system.MaxwellMount`)
    ``k0`` as the axis's tendon (no damper), and the series ``k1`` - ``c1`` branch through an internal node
    ``<mount>_<axis>_node`` on a slide joint (``c1`` the joint damping, ``k1`` the tendon
    ``<mount>_<axis>_spring``).  The analytic node is massless; MuJoCo needs a mass, so the node gets the
    largest mass whose effect on ``k*(f)`` (carried and base side) stays below :data:`MAXWELL_NODE_EFFECT`
    over the band (:func:`maxwell_node_mass`, closed form): its own dynamics (the pole near ``-c1 / m``, its
    resonance with ``k1`` at ``sqrt(k1 / m)``) then lie far above the band.  That pole is beyond the explicit
    integrators' stability limit at any practical step (about 1e6 1/s for the bundled example's fitted rubber),
    so the dwell of a model with a Maxwell node runs on MuJoCo's ``implicitfast`` integrator (damping implicit)
    at a step sized from its first-order phase lag (:data:`engsim.sim.hydro.IMPLICIT_PHASE_SHARE`).

The harmonic laws the elements realize (the analytic model's, :mod:`engsim.model.system`)::

    y = k_f x / (k_f + k_b - m_f w^2 + i w c_f)
    carried side  k*(w)      = k_r + i w c_r + k_f (x - y) / x
    base side     k_base*(w) = k_r + i w c_r + (k_b + i w c_f) y / x        (the transmitted force)

:func:`mount_forces` reads both from MuJoCo's own tendon lengths and velocities and joint velocities.

Tables (:class:`~engsim.model.system.StiffnessTable`) have no time-domain model: :func:`lumped_axes` names them
and :func:`engsim.sim.hydro.dwell_check` refuses them unless the caller fits a lumped model first.

This module builds and reads the elements (it runs nothing): :func:`add_lumped_axis` for the generated model
(:func:`engsim.sim.spec.build_spec` with ``dynamic=True``), the enlarged model's layout, its linearization
and its matrices as MuJoCo builds them, and :func:`mount_forces`.  The sine-dwell check that runs them is
:mod:`engsim.sim.hydro`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import mujoco

from engsim.errors import SimulationError, ModelError
from engsim.model.system import (AXIS_NAMES as MODEL_AXIS_NAMES, HydraulicMount, MaxwellMount, StiffnessTable,
                                 EngineSystem)
from engsim.sim import rollout as simulate
from engsim.sim.elements import AXIS_TAGS

__all__ = ["LumpedAxis", "lumped_axes", "table_axes", "maxwell_node_mass", "node_effect", "add_lumped_axis",
           "EnlargedLayout", "internal_dofs", "linearize_enlarged", "internal_masses", "enlarged_matrices",
           "lumped_eigenvalues", "ForceIndex", "mount_forces", "MAXWELL_NODE_EFFECT", "BAND_HZ", "TAGS"]

#: Element-name tags of the three local axes (the tendon backend's: :data:`engsim.sim.elements.AXIS_TAGS`).
TAGS = AXIS_TAGS
#: Largest relative effect of a Maxwell node's mass on the axis's k*(f) (carried and base side) over the band:
#: half the 1e-4 that the issue allows, so that the shown effect has margin (a smaller mass costs timestep:
#: the node's fast pole, about c1 / m, bounds the explicit integrators' step).
MAXWELL_NODE_EFFECT = 5e-5
#: The band of the node criterion in a generated model (engsim mjcf), Hz: ten times the highest rigid-body mode
#: of any engine on rubber mounts (about 20 Hz), above every firing order of a 4-cylinder engine at idle.
BAND_HZ = 200.0


@dataclass(frozen=True)
class LumpedAxis:
    """One mount axis with a lumped model: ``mount`` index, ``axis`` index (P, Q, R), its ``model`` and names."""

    mount: int
    axis: int
    model: object
    mount_name: str
    body: str  # the internal body's name
    joint: str  # its slide joint
    spring: str  # the series tendon (bulge k_f, or maxwell k1)
    main: str  # the axis's main tendon

    @property
    def track(self) -> str:
        """The internal damper's tendon (a mount on a moving base; on ground the slide joint's damping)."""
        return f"{self.main}_track"

    @property
    def bellows(self) -> str:
        """The bellows tendon from the fluid body to the base (a hydraulic axis with ``k_b > 0``)."""
        return f"{self.main}_bellows"

    @property
    def has_bellows(self) -> bool:
        return isinstance(self.model, HydraulicMount) and self.model.k_b > 0

    @property
    def kind(self) -> str:
        return self.model.kind

    @property
    def label(self) -> str:
        return f"{self.mount_name}.{MODEL_AXIS_NAMES[self.axis]}"


def lumped_axes(system: EngineSystem) -> tuple:
    """The mount axes with a hydraulic or Maxwell model, mount by mount, P, Q, R (the internal DOFs' order)."""
    out = []
    for i, m in enumerate(system.mounts):
        for j, dyn in enumerate(m.dynamic):
            if isinstance(dyn, HydraulicMount) and dyn.has_decoupler:
                # a valid model the cross-validation cannot simulate yet: a check that could not be completed
                raise SimulationError(f"{m.name}.{MODEL_AXIS_NAMES[j]}: a hydraulic mount with a decoupler has no "
                                      "MuJoCo model in the whole system yet (its stop is amplitude-dependent); check "
                                      "it on the one-mount rig of the dynamic stiffness at an amplitude, or verify a "
                                      "copy without the decoupler keys")
            if isinstance(dyn, (HydraulicMount, MaxwellMount)):
                base = f"{m.name}_{AXIS_TAGS[j]}"
                body = f"{base}_fluid" if isinstance(dyn, HydraulicMount) else f"{base}_node"
                out.append(LumpedAxis(mount=i, axis=j, model=dyn, mount_name=m.name, body=body,
                                      joint=f"{body}_slide",
                                      spring=f"{base}_bulge" if isinstance(dyn, HydraulicMount) else f"{base}_spring",
                                      main=base))
    return tuple(out)


def table_axes(system: EngineSystem) -> tuple:
    """``(mount name, axis name)`` of every axis with a measured table."""
    return tuple((m.name, MODEL_AXIS_NAMES[j]) for m in system.mounts for j, d in enumerate(m.dynamic)
                 if isinstance(d, StiffnessTable))


def _maxwell_with_node(model: MaxwellMount, mass: float, f_hz):
    """(carried, base) complex stiffness of a Maxwell axis whose series node has ``mass`` kg."""
    w = 2 * np.pi * np.asarray(f_hz, float)
    y = model.k1 / (model.k1 + 1j * w * model.c1 - mass * w ** 2)  # node motion per unit deflection
    carried = model.k0 + model.k1 * (1 - y)
    base = model.k0 + 1j * w * model.c1 * y
    return carried, base


def node_effect(model: MaxwellMount, mass: float, band_hz: float = BAND_HZ) -> float:
    """Largest relative change of the Maxwell axis's k*(f), carried or base side, over (0, band_hz] when its
    series node has ``mass`` kg instead of none (closed form on 2000 points, the end included)."""
    f = np.linspace(band_hz / 2000, band_hz, 2000)
    ref = model.complex_stiffness(f)
    carried, base = _maxwell_with_node(model, mass, f)
    return float(max(np.max(np.abs(carried - ref) / np.abs(ref)), np.max(np.abs(base - ref) / np.abs(ref))))


def maxwell_node_mass(model: MaxwellMount, band_hz: float = BAND_HZ, effect: float = MAXWELL_NODE_EFFECT) -> float:
    """kg: the node mass whose :func:`node_effect` is ``effect`` / 1.25 or just below (the effect grows like the
    mass for small masses; found by scaling a trial mass, then halving until it holds)."""
    w = 2 * np.pi * band_hz
    m = 1e-3 * model.k1 / w ** 2
    e = node_effect(model, m, band_hz)
    if e > 0:
        m *= effect / (1.25 * e)
    for _ in range(60):
        if node_effect(model, m, band_hz) <= effect:
            return float(m)
        m /= 2
    raise ModelError("no node mass keeps the Maxwell element's band within its tolerance", field="maxwell")


def _axis_params(ax: LumpedAxis, mass_scale: float, band_hz: float):
    """(main k, main c, internal mass, series spring, internal damping) of a lumped axis (``mass_scale``
    multiplies a fluid mass, not a Maxwell node's)."""
    mdl = ax.model
    if isinstance(mdl, HydraulicMount):
        return mdl.k_r, mdl.c_r, mdl.m_f * mass_scale, mdl.k_f, mdl.c_f
    return mdl.k0, 0.0, maxwell_node_mass(mdl, band_hz), mdl.k1, mdl.c1


def add_lumped_axis(spec, base, ax: LumpedAxis, point, direction, carried_site: str, *, global_point=None,
                    length: float, damping: bool = True, mass_scale: float = 1.0, band_hz: float = BAND_HZ,
                    visual: bool = False, width: float = 0.002):
    """Add one lumped axis to ``spec`` (see the module docstring): the main tendon (anchor on ``base``, ``point``
    in its frame), the internal body on its slide joint along ``direction`` (a child of the world at
    ``global_point``, default ``point``), the series tendon, and the internal damper: the slide joint's damping
    when ``base`` is the world, else a damper tendon ``<mount>_<axis>_track`` from an anchor on the base."""
    k_main, c_main, mass, k_series, c_int = _axis_params(ax, mass_scale, band_hz)
    point = np.asarray(point, float)
    gpoint = point if global_point is None else np.asarray(global_point, float)
    d = np.asarray(direction, float)
    on_ground = base is spec.worldbody
    anchor = f"{ax.main}_anchor"
    base.add_site(name=anchor, pos=(point - length * d).tolist())
    t = spec.add_tendon(name=ax.main, stiffness=[k_main, 0, 0], damping=[c_main if damping else 0.0, 0, 0],
                        springlength=[length, length], width=width, rgba=[0.8, 0.5, 0.1, 1])
    t.wrap_site(anchor)
    t.wrap_site(carried_site)
    body = spec.worldbody.add_body(name=ax.body, pos=gpoint.tolist())
    body.explicitinertial = True
    body.mass = float(mass)
    body.ipos = [0.0, 0.0, 0.0]
    body.iquat = [1.0, 0.0, 0.0, 0.0]
    small = float(mass) * 1e-4  # rotational inertia: irrelevant on a slide joint, positive for the compiler
    body.fullinertia = [small, small, small, 0.0, 0.0, 0.0]  # (to_xml writes fullinertia)
    body.gravcomp = 1.0
    body.add_joint(name=ax.joint, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=d.tolist(),
                   damping=float(c_int) if (damping and on_ground) else 0.0)
    body.add_site(name=f"{ax.spring}_anchor", pos=(-length * d).tolist())
    if not on_ground:  # the damper between the internal mass and a moving base: a tendon along the axis
        body.add_site(name=f"{ax.track}_site", pos=[0.0, 0.0, 0.0])
        base.add_site(name=f"{ax.track}_anchor", pos=(point - length * d).tolist())
        tr = spec.add_tendon(name=ax.track, stiffness=[0.0, 0, 0], damping=[float(c_int) if damping else 0.0, 0, 0],
                             springlength=[length, length], width=width, rgba=[0.1, 0.4, 0.8, 1])
        tr.wrap_site(f"{ax.track}_anchor")
        tr.wrap_site(f"{ax.track}_site")
    if ax.has_bellows:  # the fluid mass's tendon to the base (the world on ground), beside the track's damper
        body.add_site(name=f"{ax.bellows}_site", pos=[0.0, 0.0, 0.0])
        base.add_site(name=f"{ax.bellows}_anchor", pos=(point - length * d).tolist())
        bt = spec.add_tendon(name=ax.bellows, stiffness=[float(ax.model.k_b), 0, 0], damping=[0.0, 0, 0],
                             springlength=[length, length], width=width, rgba=[0.1, 0.6, 0.6, 1])
        bt.wrap_site(f"{ax.bellows}_anchor")
        bt.wrap_site(f"{ax.bellows}_site")
    if visual:
        body.add_geom(name=f"{ax.body}_geom", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[2.5 * width, 0, 0],
                      rgba=[0.1, 0.4, 0.8, 1], group=1)
    s = spec.add_tendon(name=ax.spring, stiffness=[k_series, 0, 0], damping=[0.0, 0, 0],
                        springlength=[length, length], width=width, rgba=[0.1, 0.4, 0.8, 1])
    s.wrap_site(f"{ax.spring}_anchor")
    s.wrap_site(carried_site)


# ---- state layout of an enlarged model ------------------------------------------------------------------

class EnlargedLayout:
    """Addresses of an enlarged model: the bodies' free joints and the internal slide joints."""

    def __init__(self, model, system: EngineSystem):
        self.system = system
        self.axes = lumped_axes(system)
        self.nb = system.n_bodies
        self.ni = len(self.axes)
        self.nd = 6 * self.nb + self.ni
        jid = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{b.name}_free") for b in system.all_bodies]
        sid = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, a.joint) for a in self.axes]
        if min(jid + sid, default=0) < 0 or model.nv != self.nd:
            raise ModelError(f"the MuJoCo model is not the enlarged model of this system (nv = {model.nv}, expected "
                             f"{self.nd}); build it with build_spec(system, dynamic=True)", field="mjcf")
        self.free_q = np.array([model.jnt_qposadr[j] for j in jid], int)
        self.free_v = np.array([model.jnt_dofadr[j] for j in jid], int)
        self.slide_q = np.array([model.jnt_qposadr[j] for j in sid], int)
        self.slide_v = np.array([model.jnt_dofadr[j] for j in sid], int)
        self.cg = np.array([b.cg for b in system.all_bodies], float)
        # analytic index -> MuJoCo dof index (at the reference pose the velocity map is this permutation)
        perm = [int(self.free_v[i]) + k for i in range(self.nb) for k in range(6)] + [int(v) for v in self.slide_v]
        self.perm = np.array(perm, int)

    def qpos_qvel(self, x, v):
        """MuJoCo ``(qpos, qvel)`` (..., nq), (..., nv) of analytic ``x``, ``v`` (..., nd)."""
        x = np.asarray(x, float)
        v = np.asarray(v, float)
        lead = x.shape[:-1]
        qpos = np.zeros(lead + (7 * self.nb + self.ni,))
        qvel = np.zeros(lead + (self.nd,))
        for i in range(self.nb):
            t, th = x[..., 6 * i:6 * i + 3], x[..., 6 * i + 3:6 * i + 6]
            q = simulate.quat_from_rotvec(th)
            a = self.free_q[i]
            qpos[..., a:a + 3] = self.cg[i] + t
            qpos[..., a + 3:a + 7] = q
            b = self.free_v[i]
            qvel[..., b:b + 3] = v[..., 6 * i:6 * i + 3]
            qvel[..., b + 3:b + 6] = np.einsum("...ji,...j->...i", simulate.quat_to_matrix(q), v[..., 6 * i + 3:6 * i + 6])
        qpos[..., self.slide_q] = x[..., 6 * self.nb:]
        qvel[..., self.slide_v] = v[..., 6 * self.nb:]
        return qpos, qvel

    def velocity_map(self, qpos):
        """``E`` (nd, nd) with ``v_analytic = E qvel`` at ``qpos`` (rows: analytic index)."""
        e = np.zeros((self.nd, self.nd))
        for i in range(self.nb):
            a, b = self.free_q[i], self.free_v[i]
            r = simulate.quat_to_matrix(qpos[a + 3:a + 7])
            e[6 * i:6 * i + 3, b:b + 3] = np.eye(3)
            e[6 * i + 3:6 * i + 6, b + 3:b + 6] = r
        for k, dv in enumerate(self.slide_v):
            e[6 * self.nb + k, dv] = 1.0
        return e


def internal_dofs(model, system: EngineSystem) -> dict:
    """Name of each internal slide joint -> its analytic DOF index (6n + k, mount by mount, P, Q, R)."""
    lay = EnlargedLayout(model, system)
    return {a.joint: 6 * lay.nb + k for k, a in enumerate(lay.axes)}


def linearize_enlarged(model, system: EngineSystem, *, eps: float = 1e-6):
    """MuJoCo's own ``(M, C, K)`` of the enlarged model about the reference pose, in the analytic DOFs: the 6n
    body DOFs (as :func:`engsim.sim.verify.linearize`) then one per lumped axis (its slide coordinate, m).

    ``M`` from ``mj_fullM`` (``E^-T M_q E^-1``); ``K`` and ``C`` central differences of ``qfrc_passive +
    qfrc_constraint + qfrc_gravcomp``-free passive forces in analytic generalized forces ``E^-T qfrc``, w.r.t.
    the analytic displacements and velocities."""
    lay = EnlargedLayout(model, system)
    nd = lay.nd
    data = mujoco.MjData(model)

    def set_state(x, v):
        qpos, qvel = lay.qpos_qvel(x, v)
        mujoco.mj_resetData(model, data)
        data.qpos[:] = qpos
        data.qvel[:] = qvel
        mujoco.mj_forward(model, data)
        e_inv = np.linalg.inv(lay.velocity_map(data.qpos))
        return e_inv

    zero = np.zeros(nd)
    e_inv = set_state(zero, zero)
    mq = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mq)
    m = e_inv.T @ mq @ e_inv

    def force(x, v):
        e_inv = set_state(x, v)
        # gravity compensation is a passive force in MuJoCo 4 (qfrc_gravcomp, included in qfrc_passive); with
        # gravity off it is zero, so qfrc_passive is the mounts' forces alone
        return e_inv.T @ (data.qfrc_passive + data.qfrc_constraint)

    k = np.zeros((nd, nd))
    c = np.zeros((nd, nd))
    for j in range(nd):
        dx = np.zeros(nd)
        dx[j] = eps
        k[:, j] = -(force(dx, zero) - force(-dx, zero)) / (2 * eps)
        c[:, j] = -(force(zero, dx) - force(zero, -dx)) / (2 * eps)
    return m, c, k


# ---- the enlarged model's matrices as MuJoCo builds it ---------------------------------------------------

def internal_masses(system, mass_scale=1.0, band_hz=BAND_HZ):
    """(n_lumped,) kg: the internal masses MuJoCo builds (fluid masses, Maxwell node masses) times ``mass_scale``."""
    return np.array([_axis_params(a, mass_scale, band_hz)[2] for a in lumped_axes(system)], float)


def enlarged_matrices(system, *, mass_scale=1.0, band_hz=BAND_HZ):
    """(M, C, K) of the enlarged system as MuJoCo builds it: the analytic enlarged system
    (:func:`engsim.analysis.dynamic_stiffness.enlarged_system`, viscous damping; internal DOFs the absolute
    motion of each fluid mass / node along its axis) with MuJoCo's internal masses on the internal DOFs (a
    Maxwell node's mass instead of none)."""
    from engsim.analysis import dynamic_stiffness as ds
    es = ds.enlarged_system(system, "viscous")
    m = es.mass.copy()
    nb = es.n_body_dof
    idx = nb + np.arange(es.n_dof - nb)
    m[idx, idx] = internal_masses(system, mass_scale, band_hz)
    return m, es.damping, es.stiffness


def lumped_eigenvalues(system: EngineSystem, *, mass_scale: float = 1.0, band_hz: float = BAND_HZ):
    """Eigenvalues (1/s) of the enlarged model as MuJoCo builds it (every lumped axis with its internal mass; the
    Maxwell nodes with :func:`maxwell_node_mass`), from the analytic matrices: the transient basis of the dwell
    fits and the timestep's stability bound."""
    m, c, k = enlarged_matrices(system, mass_scale=mass_scale, band_hz=band_hz)
    n = len(m)
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(m, k), -np.linalg.solve(m, c)]])
    return np.linalg.eigvals(a)


# ---- MuJoCo forces ---------------------------------------------------------------------------------------

class ForceIndex:
    """Tendon and joint indices of :func:`mount_forces`, looked up once per model."""

    def __init__(self, model, system):
        ten = mujoco.mjtObj.mjOBJ_TENDON
        self.main = np.full((system.n_mounts, 3), -1, int)
        for i, m in enumerate(system.mounts):
            for j, tag in enumerate(AXIS_TAGS):
                self.main[i, j] = mujoco.mj_name2id(model, ten, f"{m.name}_{tag}")
        self.axes = lumped_axes(system)
        self.lumped_main = np.array([mujoco.mj_name2id(model, ten, a.main) for a in self.axes], int)
        self.spring = np.array([mujoco.mj_name2id(model, ten, a.spring) for a in self.axes], int)
        self.dof = np.array([model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, a.joint)]
                             for a in self.axes], int)
        self.track = np.array([mujoco.mj_name2id(model, ten, a.track) for a in self.axes], int)
        self.bellows = np.array([mujoco.mj_name2id(model, ten, a.bellows) if a.has_bellows else -1
                                 for a in self.axes], int)
        self.where = np.array([(a.mount, a.axis) for a in self.axes], int).reshape(-1, 2)
        self.k = np.array(model.tendon_stiffness)
        self.c = np.array(model.tendon_damping)
        self.rest = np.array(model.tendon_lengthspring[:, 0])
        self.dof_damping = np.array(model.dof_damping)


def mount_forces(model, data, system: EngineSystem, *, index=None):
    """MuJoCo's forces at ``data``'s state (positions and velocities computed), from its own tendon lengths and
    velocities, stiffnesses, damping and joint velocities: ``(base (m, 3), deflection (n_lumped,), carried
    (n_lumped,))``: each mount's force on its base along its local axes (N, the transmitted force), each lumped
    axis's deflection (main tendon length - rest length) and the force on its carried side."""
    ix = ForceIndex(model, system) if index is None else index
    length, vel = np.asarray(data.ten_length), np.asarray(data.ten_velocity)
    tension = ix.k * (length - ix.rest) + ix.c * vel
    out = np.where(ix.main >= 0, tension[np.maximum(ix.main, 0)], 0.0)
    if len(ix.axes):
        qv = np.asarray(data.qvel)
        # the internal damper's reaction on the base: the slide joint's damping (ground), or the track tendon
        track = np.where(ix.track >= 0, tension[np.maximum(ix.track, 0)], ix.dof_damping[ix.dof] * qv[ix.dof])
        np.add.at(out, (ix.where[:, 0], ix.where[:, 1]), track)
        bellows = np.where(ix.bellows >= 0, tension[np.maximum(ix.bellows, 0)], 0.0)  # k_b's pull on the base
        np.add.at(out, (ix.where[:, 0], ix.where[:, 1]), bellows)
        defl = length[ix.lumped_main] - ix.rest[ix.lumped_main]
        carried = tension[ix.lumped_main] + tension[ix.spring]
    else:
        defl = carried = np.zeros(0)
    return out, defl, carried



"""Frequency-dependent mounts in MuJoCo (issue 12): the lumped models, built exactly, and the sine-dwell check.

The lumped models in MuJoCo
---------------------------
A mount axis ``d`` (its P, Q or R direction, fixed to the mount's base) with a lumped model is built by
:func:`add_lumped_axis` as the pinned topology, element by element:

``hydraulic`` (:class:`~engsim.model.system.HydraulicMount`)
    * the main rubber ``k_r``, ``c_r``: the axis's usual spring-damper tendon ``<mount>_<axis>`` (rest length
      :data:`~engsim.sim.spec.ANCHOR_LENGTH`, from an anchor on the base ``L`` behind the mount point to the
      carried body's site), with ``k_r`` and ``c_r`` instead of the reference rate and ``viscous``;
    * the effective fluid mass ``m_f``: a body ``<mount>_<axis>_fluid`` at the mount point on ONE slide joint
      ``<mount>_<axis>_fluid_slide`` along ``d``: it moves only along the axis.  Its coordinate is the fluid
      mass's ABSOLUTE motion along the axis, as the analytic enlarged system has it
      (:func:`engsim.analysis.dynamic_stiffness.enlarged_system`: ``m_f q'' = k_f (s_C - q) - c_f (q' - s_B')``),
      so the body is a child of the world, at rest with the base at the reference pose (for a mount on ground
      the joint is fixed to the base).  It carries no weight (``gravcomp = 1``: the area-ratio amplified mass
      is not a mass that sits on the base);
    * the inertia-track damping ``c_f`` between the fluid mass and the base: on ground the slide joint's own
      damping, which acts on the joint velocity, i.e. exactly on the fluid's velocity relative to the base,
      its reaction on the base; on a moving base a damper tendon ``<mount>_<axis>_track`` from an anchor on the
      base ``L`` behind the mount point to the fluid body (length rate ``q' - s_B'`` to first order);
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
    at a step sized from its first-order phase lag (:data:`IMPLICIT_PHASE_SHARE`).

The harmonic laws the elements realize (the analytic model's, :mod:`engsim.model.system`)::

    y = k_f x / (k_f - m_f w^2 + i w c_f)
    carried side  k*(w)      = k_r + i w c_r + k_f (x - y) / x
    base side     k_base*(w) = k_r + i w c_r + i w c_f y / x        (the transmitted force)

:func:`mount_forces` reads both from MuJoCo's own tendon lengths and velocities and joint velocities.

Tables (:class:`~engsim.model.system.StiffnessTable`) have no time-domain model: :func:`lumped_axes` names them
and :func:`dwell_check` refuses them unless the caller fits a lumped model first (``fit``).

The sine dwell (``engsim verify --frf`` on a model with lumped axes)
--------------------------------------------------------------------
:func:`dwell_check`: at :data:`DWELL_POINTS` frequencies log-spaced over [1/:data:`DWELL_SPAN`,
:data:`DWELL_SPAN`] times the loss-angle peak(s) of the lumped axes, the engine is loaded with
``A F cos(w t)`` (``--excite``), every run starting on the analytic steady state of the enlarged system
(bodies and internal DOFs).  The complex amplitude at ``w`` of each mount's force on the base (each local
component) and of each lumped axis's deflection and carried-side force is fitted together with every damped
free mode of the enlarged system (any transient).  Each mount's transmitted force must match the analytic
``k*(f)`` response within :data:`DWELL_AMPLITUDE_RTOL` and :data:`DWELL_PHASE_TOL_DEG`; each lumped axis's
loss-angle peak frequency, from a rational fit (of the model's order) through the dwell points' measured
``k*``, within :data:`PEAK_RTOL` of the analytic one.  An axis on a mount whose base is a body is built and
run alike; its internal mass follows the absolute motion, so its force over its deflection is not ``k*(f)``:
its peak is reported unjudged, and its transmitted forces are judged like every mount's (the analytic side's
two-port handles the moving base exactly).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

import mujoco
from mujoco import rollout as _rollout

from engsim.analysis import linear
from engsim.errors import ModelError, OptionError, SimulationError
from engsim.model.system import (AXIS_NAMES as MODEL_AXIS_NAMES, HydraulicMount, MaxwellMount, StiffnessTable,
                                 EngineSystem)
from engsim.sim import rollout as simulate

__all__ = ["LumpedAxis", "lumped_axes", "table_axes", "maxwell_node_mass", "node_effect", "add_lumped_axis",
           "internal_dofs", "linearize_enlarged", "enlarged_reference", "mount_forces", "DwellPoint", "PeakFit",
           "DwellCheck", "dwell_check", "dwell_frequencies", "loss_angle_peak", "fit_rational", "rational_peak",
           "MAXWELL_NODE_EFFECT", "BAND_HZ", "DWELL_POINTS", "DWELL_SPAN", "DWELL_AMPLITUDE_RTOL",
           "DWELL_PHASE_TOL_DEG", "PEAK_RTOL", "DWELL_CYCLES", "DWELL_MIN_S", "DWELL_MAX_S", "SAMPLES_PER_PERIOD",
           "FORCE_FLOOR", "TAGS"]

#: Element-name tags of the three local axes (the tendon backend's).
TAGS = ("compression", "lateral", "foreaft")
#: Largest relative effect of a Maxwell node's mass on the axis's k*(f) (carried and base side) over the band:
#: half the 1e-4 that the issue allows, so that the shown effect has margin (a smaller mass costs timestep:
#: the node's fast pole, about c1 / m, bounds the explicit integrators' step).
MAXWELL_NODE_EFFECT = 5e-5
#: The band of the node criterion in a generated model (engsim mjcf), Hz: ten times the highest rigid-body mode
#: of any engine on rubber mounts (about 20 Hz), above every firing order of a 4-cylinder engine at idle.
BAND_HZ = 200.0
#: The dwell builds its Maxwell nodes for the band it checks: up to this factor times its highest frequency.
DWELL_BAND_FACTOR = 1.25
#: Number of dwell frequencies (the issue asks at least 10).
DWELL_POINTS = 12
#: The dwell frequencies span [f_peak / DWELL_SPAN, f_peak * DWELL_SPAN] around the loss-angle peaks: the
#: rise to and fall from the peak (the loss angle of the bundled hydromount falls to half its peak within it).
DWELL_SPAN = 2.0
#: Transmitted force: amplitude within 1 percent and phase within 1 degree of the analytic k*(f) response.
DWELL_AMPLITUDE_RTOL = 1e-2
DWELL_PHASE_TOL_DEG = 1.0
#: Loss-angle peak frequency from the fit through the dwell points within 1 percent of the analytic one.
PEAK_RTOL = 1e-2
#: A force component is judged when its amplitude is at least this fraction of the largest transmitted force
#: component at that frequency (a component 1000 times smaller carries no information on the mount model:
#: its relative error is that of the kinematics' second-order terms); smaller ones are reported only.
FORCE_FLOOR = 1e-3
#: Dwell length: at least DWELL_CYCLES periods of the load and DWELL_MIN_S, continued (doubling) while the
#: fitted amplitudes' error bound exceeds a tenth of the tolerance, up to DWELL_MAX_S.
DWELL_CYCLES = 6.0
DWELL_MIN_S = 0.5
DWELL_MAX_S = 8.0
#: Share of the tolerance the fit's own error bound may take (as verify's MEASUREMENT_SHARE).
MEASUREMENT_SHARE = 0.1
#: MuJoCo's implicit integrators (which a stiff Maxwell node needs) are first order: the steady state lags by
#: about w h / 2 (measured on the bundled example's fitted Maxwell node: 0.34 deg at 37.6 Hz and 50 us, against
#: w h / 2 = 0.34 deg); the dwell step is sized so that this lag is a quarter of the phase tolerance.
IMPLICIT_PHASE_SHARE = 0.25
#: Samples kept per period of the highest frequency the fit resolves.
SAMPLES_PER_PERIOD = 24
#: RK4 / Euler stability limits of omega * h (verify's).
_STABILITY = {"RK4": 2.78, "Euler": 2.0}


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
            if isinstance(dyn, (HydraulicMount, MaxwellMount)):
                base = f"{m.name}_{TAGS[j]}"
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
    if visual:
        body.add_geom(name=f"{ax.body}_geom", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[2.5 * width, 0, 0],
                      rgba=[0.1, 0.4, 0.8, 1], group=1)
    s = spec.add_tendon(name=ax.spring, stiffness=[k_series, 0, 0], damping=[0.0, 0, 0],
                        springlength=[length, length], width=width, rgba=[0.1, 0.4, 0.8, 1])
    s.wrap_site(f"{ax.spring}_anchor")
    s.wrap_site(carried_site)


# ---- state layout of an enlarged model ------------------------------------------------------------------

class _Layout:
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
    lay = _Layout(model, system)
    return {a.joint: 6 * lay.nb + k for k, a in enumerate(lay.axes)}


def linearize_enlarged(model, system: EngineSystem, *, eps: float = 1e-6):
    """MuJoCo's own ``(M, C, K)`` of the enlarged model about the reference pose, in the analytic DOFs: the 6n
    body DOFs (as :func:`engsim.sim.verify.linearize`) then one per lumped axis (its slide coordinate, m).

    ``M`` from ``mj_fullM`` (``E^-T M_q E^-1``); ``K`` and ``C`` central differences of ``qfrc_passive +
    qfrc_constraint + qfrc_gravcomp``-free passive forces in analytic generalized forces ``E^-T qfrc``, w.r.t.
    the analytic displacements and velocities."""
    lay = _Layout(model, system)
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


# ---- analytic reference ---------------------------------------------------------------------------------

def _internal_masses(system, mass_scale=1.0, band_hz=BAND_HZ):
    """(n_lumped,) kg: the internal masses MuJoCo builds (fluid masses, Maxwell node masses) times ``mass_scale``."""
    return np.array([_axis_params(a, mass_scale, band_hz)[2] for a in lumped_axes(system)], float)


def _enlarged_matrices(system, *, mass_scale=1.0, band_hz=BAND_HZ):
    """(M, C, K) of the enlarged system as MuJoCo builds it: the analytic enlarged system
    (:func:`engsim.analysis.dynamic_stiffness.enlarged_system`, viscous damping; internal DOFs the absolute
    motion of each fluid mass / node along its axis) with MuJoCo's internal masses on the internal DOFs (a
    Maxwell node's mass instead of none)."""
    from engsim.analysis import dynamic_stiffness as ds
    es = ds.enlarged_system(system, "viscous")
    m = es.mass.copy()
    nb = es.n_body_dof
    idx = nb + np.arange(es.n_dof - nb)
    m[idx, idx] = _internal_masses(system, mass_scale, band_hz)
    return m, es.damping, es.stiffness


def enlarged_reference(system: EngineSystem, load, f_hz, *, band_hz: float = BAND_HZ):
    """The analytic response to ``load`` (6n,) at ``f_hz`` (nf,), and MuJoCo's start states.

    Returns ``(start, forces, deflection, carried)``: ``start`` (nf, 6n + n_lumped) complex, the steady state
    of the enlarged system as MuJoCo builds it (:func:`_enlarged_matrices`: with its Maxwell node masses), to
    start the runs on; ``forces`` (nf, m, 3) complex, each mount's force on its base in its local axes, from the
    analytic forced response with every axis's ``k*(f)``
    (:func:`engsim.analysis.dynamic_stiffness.direct_response`, viscous damping on the other axes): the
    reference of the check; ``deflection`` and ``carried`` (nf, n_lumped): each lumped axis's deflection and
    the force on its carried side, ``k*(f)`` times it (a mount on ground)."""
    from engsim.analysis import dynamic_stiffness as ds
    f = np.atleast_1d(np.asarray(f_hz, float))
    load = np.asarray(load, float)
    x, forces = ds.direct_response(system, load, f, "viscous")
    rot = np.array([m.rotation for m in system.mounts])  # columns P, Q, R
    f_loc = np.einsum("nji,fnj->fni", rot, forces)
    local = np.einsum("mji,mjk->mik", rot, linear.mount_transform(system))  # DOF -> local deflections
    u = np.einsum("mia,fa->fmi", local, x)
    axes = lumped_axes(system)
    defl = np.stack([u[:, a.mount, a.axis] for a in axes], axis=1) if axes else np.zeros((len(f), 0))
    carried = np.stack([a.model.complex_stiffness(f) * defl[:, q] for q, a in enumerate(axes)], axis=1) \
        if axes else np.zeros((len(f), 0))
    m, c, k = _enlarged_matrices(system, band_hz=band_hz)
    rhs = np.zeros(len(m), complex)
    rhs[:len(load)] = load
    start = np.array([np.linalg.solve(k + 2j * np.pi * fi * c - (2 * np.pi * fi) ** 2 * m, rhs) for fi in f])
    return start, f_loc, defl, carried


def loss_angle_peak(stiffness: Callable, f_lo: float, f_hi: float) -> float:
    """Hz: the loss-angle peak of ``stiffness(f)`` on [f_lo, f_hi]: the largest interior local maximum of
    ``arg k*(f)`` (a log grid, then a bounded refinement), so that the rise towards 90 degrees of a main rubber
    damper ``i w c_r`` at very high frequency is not taken for the peak; an end when there is no interior one."""
    from scipy.optimize import minimize_scalar
    grid = np.geomspace(f_lo, f_hi, 4001)
    ang = np.angle(stiffness(grid))
    inner = np.flatnonzero((ang[1:-1] > ang[:-2]) & (ang[1:-1] >= ang[2:])) + 1  # interior local maxima
    if inner.size == 0:  # monotonic: the largest lies at an end
        return float(grid[int(np.argmax(ang))])
    i = int(inner[np.argmax(ang[inner])])
    res = minimize_scalar(lambda lf: -float(np.angle(stiffness(np.exp(lf)))),
                          bounds=(np.log(grid[i - 1]), np.log(grid[i + 1])), method="bounded",
                          options={"xatol": 1e-12})
    return float(np.exp(res.x))


def fit_rational(f_hz, k, order: int):
    """Least-squares rational fit ``k(s) = N(s) / D(s)``, ``D`` monic of degree ``order``, ``N`` of degree
    ``order + 1``, ``s = i w / w0`` (``w0`` the points' geometric-mean angular frequency), to the complex
    points ``k`` (n,) at ``f_hz``: Levy's linearized problem, then three Sanathanan-Koerner reweightings (the
    true model is a rational function of this order, so exact data are fitted exactly).  Returns
    ``(numerator, denominator, w0)``, coefficients lowest power first."""
    f = np.asarray(f_hz, float)
    k = np.asarray(k, complex)
    w0 = float(np.exp(np.mean(np.log(2 * np.pi * f))))
    s = 1j * 2 * np.pi * f / w0
    scale = float(np.max(np.abs(k)))
    kk = k / scale
    nb, na = order + 2, order
    weight = np.ones(len(f))
    for _ in range(4):
        # N(s) - k (a_0 + ... + a_{p-1} s^{p-1}) = k s^p
        a = np.column_stack([s ** i for i in range(nb)] + [-kk * s ** i for i in range(na)]) / weight[:, None]
        rhs = kk * s ** na / weight
        ar = np.concatenate([a.real, a.imag])
        br = np.concatenate([rhs.real, rhs.imag])
        coef, *_ = np.linalg.lstsq(ar, br, rcond=None)
        den = np.concatenate([coef[nb:], [1.0]])
        weight = np.abs(np.polyval(den[::-1], s))
    return coef[:nb] * scale, den, w0


def rational_peak(fit, f_lo: float, f_hi: float) -> float:
    """Hz: the loss-angle peak of a :func:`fit_rational` result on [f_lo, f_hi] (:func:`loss_angle_peak`)."""
    num, den, w0 = fit

    def k(f):
        s = 1j * 2 * np.pi * np.asarray(f, float) / w0
        return np.polyval(num[::-1], s) / np.polyval(den[::-1], s)

    return loss_angle_peak(k, f_lo, f_hi)


def dwell_frequencies(system: EngineSystem, n: int = DWELL_POINTS) -> tuple:
    """``(frequencies (n,), peaks (n_lumped,))`` Hz: the dwell points, log-spaced over the loss-angle peaks of the
    lumped axes widened by :data:`DWELL_SPAN`, and each axis's analytic peak."""
    axes = lumped_axes(system)
    if not axes:
        raise OptionError("the system has no hydraulic or Maxwell mount axis to dwell on")
    from engsim.analysis.dynamic_stiffness import loss_peak_hz
    peaks = []
    for a in axes:  # the interior local maximum (not a main rubber damper's rise at high frequency) ...
        coarse = loss_angle_peak(a.model.complex_stiffness, 0.01, 1e4)
        fine = loss_peak_hz(a.model, coarse / 1.2, coarse * 1.2)  # ... refined by the analytic side's search
        peaks.append(coarse if fine is None else fine)
    peaks = np.array(peaks)
    lo, hi = float(peaks.min()) / DWELL_SPAN, float(peaks.max()) * DWELL_SPAN
    return np.geomspace(lo, hi, n), peaks


# ---- MuJoCo forces ---------------------------------------------------------------------------------------

class _ForceIndex:
    """Tendon and joint indices of :func:`mount_forces`, looked up once per model."""

    def __init__(self, model, system):
        ten = mujoco.mjtObj.mjOBJ_TENDON
        self.main = np.full((system.n_mounts, 3), -1, int)
        for i, m in enumerate(system.mounts):
            for j, tag in enumerate(TAGS):
                self.main[i, j] = mujoco.mj_name2id(model, ten, f"{m.name}_{tag}")
        self.axes = lumped_axes(system)
        self.lumped_main = np.array([mujoco.mj_name2id(model, ten, a.main) for a in self.axes], int)
        self.spring = np.array([mujoco.mj_name2id(model, ten, a.spring) for a in self.axes], int)
        self.dof = np.array([model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, a.joint)]
                             for a in self.axes], int)
        self.track = np.array([mujoco.mj_name2id(model, ten, a.track) for a in self.axes], int)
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
    ix = _ForceIndex(model, system) if index is None else index
    length, vel = np.asarray(data.ten_length), np.asarray(data.ten_velocity)
    tension = ix.k * (length - ix.rest) + ix.c * vel
    out = np.where(ix.main >= 0, tension[np.maximum(ix.main, 0)], 0.0)
    if len(ix.axes):
        qv = np.asarray(data.qvel)
        # the internal damper's reaction on the base: the slide joint's damping (ground), or the track tendon
        track = np.where(ix.track >= 0, tension[np.maximum(ix.track, 0)], ix.dof_damping[ix.dof] * qv[ix.dof])
        np.add.at(out, (ix.where[:, 0], ix.where[:, 1]), track)
        defl = length[ix.lumped_main] - ix.rest[ix.lumped_main]
        carried = tension[ix.lumped_main] + tension[ix.spring]
    else:
        defl = carried = np.zeros(0)
    return out, defl, carried


# ---- results ----------------------------------------------------------------------------------------------

def _finite(v):
    v = float(v)
    return v if math.isfinite(v) else None


@dataclass(frozen=True)
class DwellPoint:
    """One mount's transmitted force (one local component) at one dwell frequency."""

    frequency_hz: float
    mount: str
    axis: str
    analytic_amplitude: float  # N
    mujoco_amplitude: float
    amplitude_rel_error: float
    analytic_phase_deg: float
    mujoco_phase_deg: float
    phase_error_deg: float
    judged: bool  # False: below FORCE_FLOOR of the largest component (reported only)
    passed: bool

    def to_dict(self) -> dict:
        return {f: (_finite(getattr(self, f)) if isinstance(getattr(self, f), float) else getattr(self, f))
                for f in self.__dataclass_fields__}


@dataclass(frozen=True)
class PeakFit:
    """One lumped axis: its loss-angle peak frequency, analytic and from the fit through MuJoCo's dwell points."""

    mount: str
    axis: str
    model: str
    analytic_peak_hz: float
    mujoco_peak_hz: float
    rel_error: float
    analytic_peak_loss_angle_deg: float
    mujoco_loss_angle_deg: tuple  # at each dwell frequency
    analytic_loss_angle_deg: tuple
    mujoco_stiffness_n_per_m: tuple  # |k*| at each dwell frequency
    analytic_stiffness_n_per_m: tuple
    passed: bool
    judged: bool = True  # False: a mount on a moving base, where F/x is not k*(f) (reported only)

    def to_dict(self) -> dict:
        out = {}
        for f in self.__dataclass_fields__:
            v = getattr(self, f)
            out[f] = [_finite(x) for x in v] if isinstance(v, tuple) else (_finite(v) if isinstance(v, float) else v)
        return out


@dataclass(frozen=True)
class DwellCheck:
    """``verify --frf`` on a model with lumped mount axes: the sine-dwell check."""

    excitation: str
    frequencies_hz: tuple
    points: tuple  # DwellPoint, frequency by frequency, mount by mount, P Q R
    peaks: tuple  # PeakFit per lumped axis
    worst_amplitude_rel_error: float
    worst_phase_error_deg: float
    worst_peak_rel_error: float
    run_seconds: float  # simulated seconds per dwell
    steps: int  # integration steps, all runs
    timestep: float
    integrator: str
    fitted: tuple = ()  # ("mount.axis", model kind, fit residual) for tables replaced by a fitted lumped model
    notes: tuple = ()
    passed: bool = False

    kind = "dwell"

    def to_dict(self) -> dict:
        return {"kind": self.kind, "excitation": self.excitation, "frequencies_hz": list(self.frequencies_hz),
                "points": [p.to_dict() for p in self.points], "peaks": [p.to_dict() for p in self.peaks],
                "worst_amplitude_rel_error": _finite(self.worst_amplitude_rel_error),
                "worst_phase_error_deg": _finite(self.worst_phase_error_deg),
                "worst_peak_rel_error": _finite(self.worst_peak_rel_error),
                "run_seconds": self.run_seconds, "steps": self.steps, "timestep": self.timestep,
                "integrator": self.integrator,
                "fitted_tables": [{"axis": a, "model": k, "residual": _finite(r)} for a, k, r in self.fitted],
                "notes": list(self.notes), "passed": self.passed,
                "tolerances": {"amplitude_rel": DWELL_AMPLITUDE_RTOL, "phase_deg": DWELL_PHASE_TOL_DEG,
                               "peak_rel": PEAK_RTOL, "force_floor": FORCE_FLOOR}}


# ---- the dwell ----------------------------------------------------------------------------------------------

def lumped_eigenvalues(system: EngineSystem, *, mass_scale: float = 1.0, band_hz: float = BAND_HZ):
    """Eigenvalues (1/s) of the enlarged model as MuJoCo builds it (every lumped axis with its internal mass; the
    Maxwell nodes with :func:`maxwell_node_mass`), from the analytic matrices: the transient basis of the dwell
    fits and the timestep's stability bound."""
    m, c, k = _enlarged_matrices(system, mass_scale=mass_scale, band_hz=band_hz)
    n = len(m)
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(m, k), -np.linalg.solve(m, c)]])
    return np.linalg.eigvals(a)


def _fit_tables(system, kind):
    """The system with every tabled axis replaced by its fitted ``kind`` model, and (axis, kind, residual)."""
    import dataclasses
    try:
        from engsim.analysis.dynamic_stiffness import fit_mount  # engsim fit-mount's fit
    except ImportError:  # pragma: no cover - shipped together
        raise OptionError("--fit-tables needs engsim fit-mount's fit, which this installation lacks") from None
    mounts, fitted = [], []
    for m in system.mounts:
        dyn = list(m.dynamic)
        for j, d in enumerate(dyn):
            if isinstance(d, StiffnessTable):
                fit = fit_mount(d, kind)
                dyn[j] = fit.model
                fitted.append((f"{m.name}.{MODEL_AXIS_NAMES[j]}", kind, float(fit.residual_rms)))
        mounts.append(dataclasses.replace(m, dynamic=tuple(dyn)))
    return dataclasses.replace(system, mounts=tuple(mounts)), tuple(fitted)


def check_dwell_possible(system: EngineSystem, fit_tables: Optional[str] = None) -> None:
    """SimulationError (a check that cannot be completed) for a tabled axis without ``fit_tables``; OptionError
    for an unknown ``fit_tables`` (before any run)."""
    tables = table_axes(system)
    if tables and fit_tables is None:
        names = ", ".join(f"{m}.{a}" for m, a in tables)
        raise SimulationError(
            f"the forced-response check could not be completed: {names} {'has' if len(tables) == 1 else 'have'} a "
            "measured dynamic-stiffness table, and tables are not time-domain models (MuJoCo cannot run them); "
            "add --fit-tables hydraulic or --fit-tables maxwell to check the nearest fitted lumped model instead "
            "(engsim fit-mount shows the fit and its residual)")
    if fit_tables is not None and fit_tables not in ("maxwell", "hydraulic"):
        raise OptionError(f"--fit-tables must be maxwell or hydraulic, got {fit_tables!r}")


def dwell_check(system: EngineSystem, *, excitation: str = "torque:crank", timestep: float = 1e-3,
                integrator: str = "RK4", amplitude: float = 1e-4, n_points: int = DWELL_POINTS,
                threads: Optional[int] = None, fit_tables: Optional[str] = None, mass_scale: float = 1.0,
                band_hz: Optional[float] = None, progress: Optional[Callable[[int, int], None]] = None) -> DwellCheck:
    """The sine-dwell check of the module docstring.

    ``fit_tables`` ("maxwell" or "hydraulic"): replace every tabled axis by the nearest fitted lumped model
    (``engsim fit-mount``'s fit) and check that; without it a tabled axis is a SimulationError (tables are not
    time-domain models).  ``mass_scale`` multiplies the fluid masses of the MuJoCo model ONLY (the analytic
    reference keeps the model's): a way to show that the check fails for a wrong MuJoCo model.
    ``progress(done, total)``: steps done.

    Raises
    ------
    OptionError
        For bad options, a timestep beyond the integrator's stability limit for the enlarged model's fastest
        pole (a Maxwell node), or runs beyond the step limit.
    SimulationError
        A tabled axis without ``fit_tables``, a run that diverges.
    """
    from engsim.analysis import frf as frf_mod
    from engsim.sim import spec as mjcf
    if n_points < 10:
        raise OptionError(f"the dwell needs at least 10 frequencies, got {n_points}")
    fitted = ()
    check_dwell_possible(system, fit_tables)
    if table_axes(system):
        system, fitted = _fit_tables(system, fit_tables)
    axes = lumped_axes(system)
    if not axes:
        raise OptionError("the dwell check needs a hydraulic or Maxwell mount axis")
    exc = frf_mod.parse_excitation(excitation, system)
    nd = system.n_dof
    load = np.zeros(nd)
    v = np.asarray(exc.vector, float)
    load[:v.size] = v
    freqs, peaks = dwell_frequencies(system, n_points)
    omega = 2 * np.pi * freqs
    if band_hz is None:
        band_hz = DWELL_BAND_FACTOR * float(freqs.max())
    lam = lumped_eigenvalues(system, band_hz=band_hz)
    lam_mj = lumped_eigenvalues(system, mass_scale=mass_scale, band_hz=band_hz)
    limit = _STABILITY.get(integrator)
    fastest = float(np.max(np.abs(lam_mj)))
    sub = 1
    given_integrator, given_timestep = integrator, timestep
    if limit is not None and fastest * timestep > 0.9 * limit:  # a stiff internal node (a Maxwell element's)
        integrator = "implicitfast"  # damping implicit: the node's fast pole (about -c1 / m) is stable
    if integrator in ("implicit", "implicitfast"):  # first order: size the step from its phase lag w h / 2
        h_acc = 2 * IMPLICIT_PHASE_SHARE * math.radians(DWELL_PHASE_TOL_DEG) / float(omega.max())
        sub = max(1, int(np.ceil(timestep / h_acc)))
    timestep = timestep / sub
    x_ref, f_ref, d_ref, c_ref = enlarged_reference(system, load, freqs, band_hz=band_hz)
    xb_ref = x_ref[:, :nd]
    scale = amplitude / np.abs(xb_ref).max(axis=1)  # largest body DOF = amplitude
    # the zero-order hold of xfrc_applied (sampled at each step's midpoint) passes the fundamental times
    # sinc(w h / 2): the load is divided by it, so that the applied fundamental is the intended one
    hold = np.sinc(omega * timestep / (2 * np.pi))
    model = mjcf.build_model(system, dynamic=True, damping=True, timestep=timestep, integrator=integrator,
                             visual=False, internal_mass_scale=mass_scale, band_hz=band_hz)
    lay = _Layout(model, system)
    # the transient basis: every free mode of the enlarged model that survives one sample
    osc = lam[lam.imag >= 0]
    fmax = max(float(freqs.max()), float(np.abs(osc.imag).max()) / (2 * np.pi))
    decimate = max(1, int(1.0 / (SAMPLES_PER_PERIOD * fmax * timestep)))
    dt = decimate * timestep
    basis_lam = osc[-osc.real * dt < 30]
    seconds = max(DWELL_MIN_S, DWELL_CYCLES / float(freqs.min()))
    nstep = int(np.ceil(seconds / dt)) * decimate
    from engsim.sim.verify import MAX_VERIFY_STEPS
    if nstep * len(freqs) > MAX_VERIFY_STEPS:
        raise OptionError(f"--frf: the dwell would take {len(freqs)} x {nstep:,} steps at {timestep:.3g} s (the "
                          f"fastest internal pole, |lambda| = {fastest:.3g} 1/s, bounds the {integrator} step), more "
                          f"than MAX_VERIFY_STEPS = {MAX_VERIFY_STEPS:,}")
    x0 = (scale[:, None] * x_ref).real
    v0 = (scale[:, None] * 1j * omega[:, None] * x_ref).real
    qpos0, qvel0 = lay.qpos_qvel(x0, v0)
    data = mujoco.MjData(model)
    spec_ = mujoco.mjtState.mjSTATE_FULLPHYSICS
    template = np.empty(mujoco.mj_stateSize(model, spec_))
    mujoco.mj_resetData(model, data)
    mujoco.mj_getState(model, data, template, spec_)
    t_size = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_TIME)
    iq, iv = t_size, t_size + model.nq
    state0 = np.repeat(template[None], len(freqs), axis=0)
    state0[:, iq:iq + model.nq] = qpos0
    state0[:, iv:iv + model.nv] = qvel0
    engine_body = int(model.jnt_bodyid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{system.body.name}_free")])
    nb_all = model.nbody
    total_steps = 0
    samples = []
    max_steps = int(np.ceil(DWELL_MAX_S / dt)) * decimate
    done_steps = 0
    runner = _rollout.Rollout(nthread=min(threads or os.cpu_count() or 1, len(freqs)))
    datas = [mujoco.MjData(model) for _ in range(runner.nthread)]
    warnings_seen = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(warnings_seen.append)
    try:
        target = nstep
        while True:
            while done_steps < target:
                n = min(simulate.CHUNK_STEPS - simulate.CHUNK_STEPS % decimate, target - done_steps)
                t_mid = (done_steps + np.arange(n) + 0.5) * timestep
                control = np.zeros((len(freqs), n, 6 * nb_all))
                amp = (scale / hold)[:, None, None] * np.cos(omega[:, None] * t_mid[None, :])[..., None]
                control[:, :, 6 * engine_body:6 * engine_body + 6] = amp * load[None, None, :6]
                for b in range(1, system.n_bodies):  # a load on another body (force:z@cradle:...)
                    if np.any(load[6 * b:6 * b + 6]):
                        bid = int(model.jnt_bodyid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT,
                                                                     f"{system.all_bodies[b].name}_free")])
                        control[:, :, 6 * bid:6 * bid + 6] = amp * load[None, None, 6 * b:6 * b + 6]
                state, _ = runner.rollout(model, datas, state0, control,
                                          control_spec=mujoco.mjtState.mjSTATE_XFRC_APPLIED, nstep=n)
                if not np.all(np.isfinite(state)) or np.any(np.diff(state[..., 0], axis=1) <= 0):
                    raise SimulationError(
                        f"the MuJoCo dwell diverged at timestep {timestep:g} s"
                        + (f" (MuJoCo: {warnings_seen[0].strip()})" if warnings_seen else "")
                        + f"; use a smaller timestep (try {timestep / 4:g} s)")
                offset = (decimate - 1 - done_steps) % decimate
                samples.append(state[:, offset::decimate, :iv + model.nv].copy())
                state0 = state[:, -1]
                done_steps += n
                total_steps += n * len(freqs)
                if progress is not None:
                    progress(done_steps, target)
            result = _fit_dwell(model, system, lay, np.concatenate(samples, axis=1), freqs, basis_lam, dt, iq, iv,
                                scale, f_ref, d_ref, c_ref, peaks, axes, exc.label, timestep, integrator, fitted,
                                total_steps)
            grow = result[1]
            if grow <= 1 or done_steps >= max_steps:
                break
            target = min(max_steps, 2 * done_steps)
    finally:
        mujoco.set_mju_user_warning(previous)
        runner.close()
    check = result[0]
    notes = list(check.notes)
    if mass_scale != 1.0:
        notes.append(f"the MuJoCo model's fluid masses are {mass_scale:g} times the model's (a deliberate error)")
    notes.append("the other axes are Kelvin-Voigt (rate + viscous); structural damping is not represented in "
                 "the time domain")
    if any(isinstance(a.model, MaxwellMount) for a in axes):
        notes.append(f"Maxwell nodes carry the mass that keeps their effect on k*(f) below {MAXWELL_NODE_EFFECT:g} "
                     f"up to {band_hz:.4g} Hz")
    if integrator != given_integrator:
        notes.append(f"the enlarged model's fastest pole (|lambda| = {fastest:.3g} 1/s, a Maxwell node's) is beyond "
                     f"{given_integrator}'s stability limit at {given_timestep:g} s: the dwell ran on MuJoCo's "
                     f"{integrator} integrator (damping implicit)")
    if sub > 1:
        notes.append(f"the dwell ran at {timestep:.3g} s ({given_timestep:g} s / {sub}): {integrator} is first order, "
                     f"its phase lag w h / 2 is sized to {IMPLICIT_PHASE_SHARE:g} of the phase tolerance at the "
                     "highest dwell frequency")
    import dataclasses
    return dataclasses.replace(check, run_seconds=float(done_steps * timestep), notes=tuple(notes))


def _fit_dwell(model, system, lay, states, freqs, basis_lam, dt, iq, iv, scale, f_ref, d_ref, c_ref, peaks,
               axes, label, timestep, integrator, fitted, total_steps):
    """Fit every run's forces; (DwellCheck, growth factor the error bound asks of the run length)."""
    nf, nt = states.shape[:2]
    data = mujoco.MjData(model)
    nm = system.n_mounts
    forces = np.empty((nf, nt, nm * 3))
    defl = np.empty((nf, nt, len(axes)))
    carried = np.empty_like(defl)
    index = _ForceIndex(model, system)
    for i in range(nf):
        for n in range(nt):
            data.qpos[:] = states[i, n, iq:iq + model.nq]
            data.qvel[:] = states[i, n, iv:iv + model.nv]
            mujoco.mj_fwdPosition(model, data)
            mujoco.mj_fwdVelocity(model, data)
            fb, dx, cf = mount_forces(model, data, system, index=index)
            forces[i, n] = fb.ravel()
            defl[i, n] = dx
            carried[i, n] = cf
    t = (np.arange(nt) + 1) * dt
    points = []
    grow = 0.0
    worst_amp = worst_ph = 0.0
    k_mj = np.empty((nf, len(axes)), complex)
    for i, f in enumerate(freqs):
        w = 2 * np.pi * f
        cols = [np.cos(w * t), np.sin(w * t)]
        for lam in basis_lam:
            e = np.exp(lam.real * t)
            if abs(lam.imag) > 0:
                cols += [e * np.cos(lam.imag * t), e * np.sin(lam.imag * t)]
            else:
                cols.append(e)
        basis = np.column_stack(cols)
        ys = np.concatenate([forces[i], defl[i], carried[i]], axis=1)
        coef, *_ = np.linalg.lstsq(basis, ys, rcond=None)
        resid = ys - basis @ coef
        dof = max(nt - basis.shape[1], 1)
        sigma = np.sqrt(np.sum(resid ** 2, axis=0) / dof)
        cov = np.linalg.pinv(basis.T @ basis)
        se = sigma * np.sqrt(max(cov[0, 0], cov[1, 1]))  # standard error of each harmonic coefficient
        amp = coef[0] - 1j * coef[1]  # y = Re(Y e^{iwt})
        fm = amp[:nm * 3].reshape(nm, 3)
        k_mj[i] = amp[nm * 3 + len(axes):] / amp[nm * 3:nm * 3 + len(axes)]
        expected = scale[i] * f_ref[i]
        big = float(np.abs(expected).max())
        for m in range(nm):
            for j in range(3):
                e = expected[m, j]
                y = fm[m, j]
                judged = bool(abs(e) >= FORCE_FLOOR * big)
                a_err = float(abs(y) / abs(e) - 1) if abs(e) > 0 else float("inf")
                p_err = float(np.degrees(np.angle(y / e))) if abs(e) > 0 and abs(y) > 0 else 180.0
                ok = (not judged) or (abs(a_err) <= DWELL_AMPLITUDE_RTOL and abs(p_err) <= DWELL_PHASE_TOL_DEG)
                if judged:
                    worst_amp = max(worst_amp, abs(a_err))
                    worst_ph = max(worst_ph, abs(p_err))
                    bound = float(se[m * 3 + j]) / abs(e)
                    grow = max(grow, bound / (MEASUREMENT_SHARE * DWELL_AMPLITUDE_RTOL),
                               np.degrees(bound) / (MEASUREMENT_SHARE * DWELL_PHASE_TOL_DEG))
                points.append(DwellPoint(frequency_hz=float(f), mount=system.mounts[m].name, axis=MODEL_AXIS_NAMES[j],
                                         analytic_amplitude=float(abs(e)), mujoco_amplitude=float(abs(y)),
                                         amplitude_rel_error=a_err,
                                         analytic_phase_deg=float(np.degrees(np.angle(e))),
                                         mujoco_phase_deg=float(np.degrees(np.angle(y))), phase_error_deg=p_err,
                                         judged=judged, passed=bool(ok)))
    peak_fits = []
    worst_peak = 0.0
    notes = []
    from engsim.model.system import GROUND
    for q, ax in enumerate(axes):
        order = 2 if isinstance(ax.model, HydraulicMount) else 1
        fit = fit_rational(freqs, k_mj[:, q], order)
        f_mj = rational_peak(fit, float(freqs.min()), float(freqs.max()))
        edge = f_mj <= freqs.min() * (1 + 1e-9) or f_mj >= freqs.max() * (1 - 1e-9)
        rel = float(f_mj / peaks[q] - 1)
        base = system.mounts[ax.mount].base
        judged = base == GROUND
        if not judged:
            notes.append(f"{ax.label} sits on the moving base {base!r}: its internal mass follows the absolute "
                         "motion, so the force over the deflection there is not k*(f) and its loss-angle peak is "
                         "not judged; its transmitted forces are (against the analytic two-port)")
        elif edge:
            notes.append(f"{ax.label}: the fitted loss angle peaks at an end of the dwell range")
        if judged:
            worst_peak = max(worst_peak, abs(rel))
        k_an = ax.model.complex_stiffness(freqs)
        peak_fits.append(PeakFit(
            mount=ax.mount_name, axis=MODEL_AXIS_NAMES[ax.axis], model=ax.kind, analytic_peak_hz=float(peaks[q]),
            mujoco_peak_hz=float(f_mj), rel_error=rel,
            analytic_peak_loss_angle_deg=float(np.degrees(np.angle(ax.model.complex_stiffness(peaks[q])))),
            mujoco_loss_angle_deg=tuple(float(v) for v in np.degrees(np.angle(k_mj[:, q]))),
            analytic_loss_angle_deg=tuple(float(v) for v in np.degrees(np.angle(k_an))),
            mujoco_stiffness_n_per_m=tuple(float(v) for v in np.abs(k_mj[:, q])),
            analytic_stiffness_n_per_m=tuple(float(v) for v in np.abs(k_an)),
            passed=bool(not judged or (abs(rel) <= PEAK_RTOL and not edge)), judged=judged))
    passed = all(p.passed for p in points) and all(p.passed for p in peak_fits)
    check = DwellCheck(excitation=label, frequencies_hz=tuple(float(f) for f in freqs), points=tuple(points),
                       peaks=tuple(peak_fits), worst_amplitude_rel_error=worst_amp, worst_phase_error_deg=worst_ph,
                       worst_peak_rel_error=worst_peak, run_seconds=float(nt * dt), steps=int(total_steps),
                       timestep=float(timestep), integrator=integrator, fitted=fitted, notes=tuple(notes),
                       passed=bool(passed))
    return check, grow

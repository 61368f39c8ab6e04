"""The crank train built mechanically in MuJoCo, inside the body it sits in (``engsim mjcf --crank-train``).

The mechanism (element names in brackets), added to the MjSpec of :func:`engsim.sim.spec.build_spec`:

- The crankshaft ``crankshaft`` on a hinge ``crankshaft_hinge`` about the crank axis through
  ``crank_centre``, a child of the crank train's body.  Its inertia about the crank axis is
  ``rotating_inertia`` in all (the point masses it carries included): the throws' rotating masses at crank
  radius along each throw, the counterweights (at crank radius, ``mass_radius / r`` kg), and an axisymmetric
  remainder ``J - sum m rho^2`` (a disk: half of it about the transverse axes) on the axis.
- Each piston ``piston<i>`` (``reciprocating_mass``) on a slide ``piston<i>_slide`` along its cylinder axis.
- Each connecting rod as its two-mass equivalent, with the SAME masses as the analytic side: the small
  end's share is in ``reciprocating_mass`` (the piston), the big end's in the throw's rotating mass; the
  rod itself is massless.  It is a spatial tendon ``rod<i>`` from the crank pin (site ``crankpin<i>`` on
  the crankshaft) to the piston pin (site ``pin<i>``) whose length is held at ``con_rod`` by a tendon
  equality ``rod<i>_length``.  Why a tendon: a massless rod between two pins is a two-force member, and a
  tendon's force acts along the line between its sites on both bodies, which is exactly that member; a
  rod *body* would need a mass (MuJoCo refuses massless moving bodies), whose inertia the analytic side does
  not have, and a ``connect`` closing its loop adds three rows and a badly conditioned light body.  The
  equality is a soft constraint (MuJoCo's only kind), critically damped at the natural frequency
  ``CONSTRAINT_RATE / timestep`` (direct ``solref``), nearly hard (``solimp`` 0.9999, MuJoCo's largest).
  MuJoCo's constraint acts on ``J qacc`` and leaves out ``dJ/dt qdot`` (the crank pin's centripetal
  acceleration): alone, the rods would run stretched by ``(dJ/dt qdot) / K`` and the pistons off the rigid
  crank-slider by ``(w_k dt / CONSTRAINT_RATE)^2`` of their motion.  :class:`ExactRods`, installed as
  MuJoCo's control callback while the checks step, puts that term back into each rod's reference
  acceleration at every RK4 stage (measured on the inline four at 3000 rpm, 800 steps a turn: the rod
  length's error 1.5e-8 m instead of 1.4e-5 m), and asks for it so that the constraint's impedance (0.9999,
  not 1: a rod would give under the gas force by about ``1e-4 (p A / m) / K``) is taken out too.  What is
  left: RK4 on the stiff constraint leaves the pistons a velocity error linear in the step (3.8e-5 of ``r w``
  at 1600 steps a cycle); :mod:`engsim.sim.verify_orders` therefore stabilizes the rods held fixed at a
  frequency of its own (``rod_frequency``), not ``CONSTRAINT_RATE / timestep``.
- Each balance shaft ``balance_shaft<j>`` on its own hinge about its ``direction`` through its ``position``,
  its unbalance a point mass at :data:`SHAFT_RADIUS` (``mass_radius / SHAFT_RADIUS`` kg), turning at
  ``sense * order`` times crank speed.
- The drive (``drive="servo"``, the default and what ``engsim mjcf --crank-train`` writes): a torque motor
  ``crankshaft_drive`` (and ``balance_shaft<j>_drive``) on a site transmission, i.e. a torque from the world
  on the shaft (its ``ctrl``, N*m), whose reaction does NOT act on the engine body: the analytic model sends
  the crankshaft torque to the driveline and lets the body take only the reaction of the crank mechanism
  (``-T`` about the crank axis, from the pistons' side thrust).  :func:`servo_torque` sets it each step to
  hold the speed relative to the body.  Holding the speed relative to the body, that torque also gives the
  shaft the acceleration ``J (a . alpha)`` with which it follows the body's own angular acceleration
  ``alpha`` about its axis ``a``; in the analytic model the body carries that (``J`` is part of its
  measured inertia, and the gyroscopic ``J w`` couples its rotations).  So the body's inertia is given the
  shafts' spin inertias ``J a a^T`` once more (:data:`GHOST_INERTIA`): the body's roll inertia is then the
  measured one, exactly, and the shafts' transverse reactions (the gyroscopic moment) reach the body through
  their hinges.  (Without it: a rotating unbalance alone on the V-6 at 3000 rpm, the first order's mount
  forces off by 9.8e-3 of the largest with ``rotating_inertia`` 0.35 kg*m^2, 7.5e-5 with 0.002; with it,
  3.5e-5 and 3.4e-5.)  With ``drive="flywheel"`` (the held-fixed check's earlier drive) there is no
  actuator: the shafts' inertia about their axes is multiplied by :data:`FLYWHEEL_SCALE`, so that the crank
  torque changes the speed by about 1e-8 of itself (no gyroscopic effect: the body is held).  With ``drive="torque"`` (what the held-fixed check uses) there
  is no actuator and no flywheel: the run holds the speed by a torque on the hinge, :class:`ExactRods`'
  ``hold``.
- The gas force is not in the MJCF (it depends on the crank angle): :func:`gas_wrenches` gives it as equal
  and opposite ``xfrc_applied`` on each piston and on the body at the cylinder head, from the pressure curve
  at the cylinder's crank angle.

The body's own mass properties are reduced by the mechanism's MEAN mass distribution over the cycle
(:func:`mean_mass`) so that the total is the model's measured body; what is left out is the parametric
variation of the mechanism's inertia over the cycle (the pistons' travel), which
:attr:`MeanMass.inertia_variation` states relative to the body's inertia (1.2e-3 for the inline four, 1.6e-3
for the V-6).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import mujoco

from engsim.analysis.excitation import piston_motion
from engsim.errors import ModelError, OptionError
from engsim.model.crank_train import CrankTrain, perpendicular_unit

__all__ = ["ExactRods", "add_crank_train", "build_crank_train_spec", "mean_mass", "gas_wrenches", "pressures", "MeanMass",
           "Mechanism", "SHAFT_RADIUS", "FLYWHEEL_SCALE", "CONSTRAINT_RATE", "SERVO_ANGLE_GAIN", "POINT_INERTIA", "GHOST_INERTIA", "servo_torque", "DRIVES"]

#: m: radius of a balance shaft's unbalance point mass (its spin inertia is ``mass_radius * SHAFT_RADIUS``,
#: 7e-5 kg*m^2 for the inline four's shafts, against 0.15 kg*m^2 of the crank: the gyroscopic effect the
#: analytic model does not have; a Lanchester pair's cancel).
SHAFT_RADIUS = 0.02
#: The held-fixed check's shafts: their inertia about their axes times this (a flywheel that holds the speed).
FLYWHEEL_SCALE = 1e7
#: The rods' length constraints: natural frequency ``CONSTRAINT_RATE / timestep`` (critically damped), well
#: inside RK4's stability limit (2.8).  With :class:`ExactRods` a stiffer one is not more exact: the pistons'
#: velocity error RK4 leaves grows as about its cube (measured: 7.9e-6, 7.6e-5, 8.4e-4 of ``r w`` at 0.25,
#: 0.5, 1.0) and a softer one gives more under the gas force (the impedance's 1e-4 over ``K``).
CONSTRAINT_RATE = 0.5
#: :func:`servo_torque`'s angle correction, per step (a time constant of 50 steps).
SERVO_ANGLE_GAIN = 0.02
#: kg*m^2: the rotational inertia given to a point mass (a piston, a shaft's unbalance): MuJoCo needs some.
POINT_INERTIA = 1e-9
#: Give the body the servo-driven shafts' spin inertias once more (module docstring, the drive).
GHOST_INERTIA = True
#: The drives :func:`add_crank_train` builds.
DRIVES = ("servo", "flywheel", "torque")


def _rot(axis, angle_rad, v):
    """Rodrigues: ``v`` turned by ``angle_rad`` about the unit ``axis``."""
    a = np.asarray(axis, float)
    v = np.asarray(v, float)
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return v * c + np.cross(a, v) * s + a * (a @ v) * (1 - c)


@dataclass(frozen=True)
class Mechanism:
    """The element names of the mechanism :func:`add_crank_train` built, and its constants.

    Attributes
    ----------
    body : str
        The body it sits in.
    crank_joint : str
    pistons, piston_joints, rods : tuple of str
        Per cylinder.
    shafts, shaft_joints : tuple of str
        Per balance shaft.
    actuators : tuple of str
        The drives (crank first), empty with ``drive="flywheel"``.
    spin_inertia : float, kg*m^2
        The crankshaft's inertia about its axis as built (``rotating_inertia``, or more when its point masses
        alone exceed it; times :data:`FLYWHEEL_SCALE` with the flywheel drive).
    """

    body: str
    crank_joint: str
    pistons: tuple
    piston_joints: tuple
    rods: tuple
    shafts: tuple
    shaft_joints: tuple
    actuators: tuple
    spin_inertia: float


def _crank_points(ct: CrankTrain):
    """(masses (n,), points (n, 3) in the crank's frame at crank angle 0, from crank_centre): the throws'
    rotating masses and the counterweights."""
    a, r = ct.crank_axis_array, ct.radius
    masses, points = [], []
    for c in ct.cylinders:
        if c.rotating_mass > 0:
            masses.append(c.rotating_mass)
            points.append(c.offset * a + r * _rot(a, -np.deg2rad(c.tdc_deg), c.axis_array))
    e0 = ct.reference_direction
    for w in ct.counterweights:
        if w.mass_radius > 0:
            masses.append(w.mass_radius / r)
            points.append(w.offset * a + r * _rot(a, np.deg2rad(w.angle_deg), e0))
    return np.array(masses), np.array(points).reshape(-1, 3)


def _point_inertia(m, p):
    """(3, 3) kg*m^2: point masses ``m`` (n,) at ``p`` (n, 3) about the origin."""
    p = np.atleast_2d(p)
    return sum(mi * (pi @ pi * np.eye(3) - np.outer(pi, pi)) for mi, pi in zip(m, p)) if len(m) else np.zeros((3, 3))


def _crank_inertial(ct: CrankTrain, scale=1.0):
    """The crankshaft's (mass, com (3,), inertia about com (3, 3)) in its frame at crank angle 0, and its spin
    inertia about the axis."""
    a = ct.crank_axis_array
    m, p = _crank_points(ct)
    spin_points = float(sum(mi * (pi @ pi - (pi @ a) ** 2) for mi, pi in zip(m, p)))
    base_j = max(ct.rotating_inertia - spin_points, 1e-6)
    base_j = base_j * scale + (scale - 1.0) * spin_points  # the flywheel: the whole spin inertia times scale
    base_m = 1e-3
    inertia = base_j * np.outer(a, a) + (base_j / 2 + 1e-6) * (np.eye(3) - np.outer(a, a))
    mass = base_m + float(m.sum())
    com = (p.T @ m) / mass if len(m) else np.zeros(3)
    about_origin = inertia + _point_inertia(m, p)
    about_com = about_origin - mass * (com @ com * np.eye(3) - np.outer(com, com))
    return mass, com, about_com, base_j + spin_points


def _shaft_mass(shaft, up, scale=1.0):
    """(mass, its point at crank angle 0 from the shaft's position (3,), spin inertia about its axis) of a
    balance shaft: its unbalance points along ``up`` (made perpendicular to its axis) turned by ``phase_deg``."""
    b = np.array(shaft.direction)
    e = perpendicular_unit(up, b)
    m = max(shaft.mass_radius / SHAFT_RADIUS, 1e-6)
    vec = SHAFT_RADIUS * _rot(b, np.deg2rad(shaft.phase_deg), e)
    return m, vec, m * SHAFT_RADIUS ** 2 * scale


@dataclass(frozen=True)
class MeanMass:
    """The mechanism's mass distribution averaged over the cycle, about the body's C.G. (global axes).

    Attributes
    ----------
    mass : float, kg
    first_moment : (3,) float, kg*m
        ``sum m (p - cg)`` averaged.
    inertia : (3, 3) float, kg*m^2
        About the body's C.G., averaged.
    inertia_variation : float
        The largest deviation of the mechanism's inertia from its mean over the cycle (spectral norm), as a
        fraction of the smallest principal moment of the body's: the parametric variation the rigid model
        leaves out.
    """

    mass: float
    first_moment: np.ndarray
    inertia: np.ndarray
    inertia_variation: float


def _mechanism_samples(system, ct: CrankTrain, n=720):
    """Per crank-angle sample over the cycle: (mass, first moments (n, 3), inertias (n, 3, 3)) about the C.G."""
    cg = system.get_body(ct.body).cg_array
    a = ct.crank_axis_array
    phi = np.arange(n) * (np.deg2rad(ct.cycle_deg) / n)
    mc, com, icom, _ = _crank_inertial(ct)
    base = ct.crank_centre_array - cg
    first = np.zeros((n, 3))
    inert = np.zeros((n, 3, 3))
    mass = mc
    for k, f in enumerate(phi):
        p = base + _rot(a, f, com)
        rot = np.array([_rot(a, f, e) for e in np.eye(3)]).T
        first[k] += mc * p
        inert[k] += rot @ icom @ rot.T + _point_inertia([mc], [p])
    m = ct.reciprocating_mass
    if m > 0:
        for c in ct.cylinders:
            s, _, _ = piston_motion(phi - np.deg2rad(c.tdc_deg), ct.lam)
            pts = (ct.point(c.offset) - cg)[None] + (ct.radius * s)[:, None] * c.axis_array[None]
            first += m * pts
            inert += m * (np.einsum("ni,ni->n", pts, pts)[:, None, None] * np.eye(3) - np.einsum("ni,nj->nij", pts, pts))
            inert += POINT_INERTIA * np.eye(3)
            mass += m
    up = np.array(ct.up)
    for sh in ct.balance_shafts:
        ms, vec, _ = _shaft_mass(sh, up)
        b = np.array(sh.direction)
        for k, f in enumerate(phi):
            p = np.array(sh.position) - cg + _rot(b, sh.sense * sh.order * f, vec)
            first[k] += ms * p
            inert[k] += _point_inertia([ms], [p]) + POINT_INERTIA * np.eye(3)
        mass += ms
    return mass, first, inert


def mean_mass(system, crank_train: CrankTrain) -> MeanMass:
    """The mechanism's mean mass distribution over the cycle (what the body's own is reduced by).

    Parameters
    ----------
    system : EngineSystem
    crank_train : CrankTrain

    Returns
    -------
    MeanMass
    """
    mass, first, inert = _mechanism_samples(system, crank_train)
    mean_i = inert.mean(axis=0)
    dev = max(float(np.linalg.norm(i - mean_i, 2)) for i in inert)
    body_i = system.get_body(crank_train.body).inertia_array
    return MeanMass(mass=float(mass), first_moment=first.mean(axis=0), inertia=mean_i,
                    inertia_variation=dev / float(np.linalg.eigvalsh(body_i).min()))


def _reduce_body(mbody, system, ct: CrankTrain) -> MeanMass:
    """Set the MjSpec body's mass, C.G. and inertia to the measured body's less the mechanism's mean."""
    body = system.get_body(ct.body)
    mm = mean_mass(system, ct)
    rest = body.mass - mm.mass
    if not rest > 0:
        raise ModelError(f"the crank train's moving masses ({mm.mass:.6g} kg) are not less than the body's mass "
                         f"({body.mass:.6g} kg)", field="crank_train.reciprocating_mass",
                         hint="check the masses: the pistons and the balance shafts are part of the body's mass")
    c = -mm.first_moment / rest  # the rest's C.G. from the measured one (the total's is at the origin)
    i_origin = body.inertia_array - mm.inertia
    i_com = i_origin - rest * (c @ c * np.eye(3) - np.outer(c, c))
    ev = np.linalg.eigvalsh(i_com)
    if not (ev[0] > 0 and ev[0] + ev[1] >= ev[2]):
        raise ModelError("the body's inertia less the crank train's mean inertia is not that of a rigid body "
                         f"(principal moments {', '.join(f'{e:.4g}' for e in ev)} kg*m^2)", field=f"{ct.body}.inertia",
                         hint="check the body's inertia and the crank train's masses and rotating_inertia")
    mbody.explicitinertial = True
    mbody.mass = float(rest)
    mbody.ipos = c.tolist()
    mbody.iquat = [1.0, 0.0, 0.0, 0.0]
    mbody.fullinertia = [i_com[0, 0], i_com[1, 1], i_com[2, 2], i_com[0, 1], i_com[0, 2], i_com[1, 2]]
    return mm


def _set_inertial(mbody, mass, com, inertia):
    mbody.explicitinertial = True
    mbody.mass = float(mass)
    mbody.ipos = np.asarray(com, float).tolist()
    mbody.iquat = [1.0, 0.0, 0.0, 0.0]
    i = np.asarray(inertia, float)
    mbody.fullinertia = [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]


def _add_drive(spec, name, site, axis):
    """A torque motor ``name`` on a site transmission: ``ctrl`` N*m from the world about ``axis`` on the site's
    body (its reaction on nothing: the driveline's)."""
    act = spec.add_actuator(name=name, trntype=mujoco.mjtTrn.mjTRN_SITE, target=site)
    act.gear = [0.0, 0.0, 0.0, *np.asarray(axis, float).tolist()]
    act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
    act.biastype = mujoco.mjtBias.mjBIAS_NONE
    act.dyntype = mujoco.mjtDyn.mjDYN_NONE
    act.gainprm[0] = 1.0
    act.ctrllimited = False


def servo_torque(spin_inertia: float, timestep: float, speed: float, target: float, angle_error: float = 0.0) -> float:
    """N*m: the drive's torque for the coming step, a deadbeat speed servo relative to the body.

    ``J / dt (target - speed + SERVO_ANGLE_GAIN / dt * angle_error)``: it removes the speed error in one step
    (explicit, once a step: a velocity feedback inside MuJoCo would act on the absolute speed, the body's
    turning included, at every RK4 stage, and damp the body's roll through the shaft), and slowly the angle
    error (``target * t - angle``).  The speed then gives way by ``T dt / J`` to a torque ``T``.
    """
    return spin_inertia / timestep * (target - speed + SERVO_ANGLE_GAIN / timestep * angle_error)


def add_crank_train(spec, system, crank_train: CrankTrain, *, drive: str = "servo", timestep: float | None = None,
                    reduce_body: bool = True, rod_frequency: float | None = None) -> Mechanism:
    """Add the mechanism (module docstring) to ``spec``, inside the crank train's body.

    Parameters
    ----------
    spec : mujoco.MjSpec
        Built by :func:`engsim.sim.spec.build_spec` (or one with a body of the crank train's body's name whose
        frame is at that body's C.G., parallel to the global axes).
    system : EngineSystem
    crank_train : CrankTrain
    drive : {"servo", "flywheel", "torque"}
    timestep : float, optional
        s; default the spec's: sets the rods' constraint stiffness.
    reduce_body : bool
        Reduce the body's mass properties by the mechanism's mean (:func:`mean_mass`).
    rod_frequency : float, optional
        rad/s: the rods' constraint frequency; default ``CONSTRAINT_RATE / timestep``.

    Returns
    -------
    Mechanism

    Raises
    ------
    OptionError
        An unknown drive.
    ModelError
        The body is not in the spec, or too light for the mechanism.
    """
    if drive not in DRIVES:
        raise OptionError(f"unknown drive {drive!r}; choose one of {DRIVES}")
    ct = crank_train
    dt = float(timestep or spec.option.timestep)
    mbody = spec.body(ct.body)
    if mbody is None:
        raise ModelError(f"the crank train's body {ct.body!r} is not in the MuJoCo model", field="crank_train.body")
    if reduce_body:
        _reduce_body(mbody, system, ct)
    cg = system.get_body(ct.body).cg_array
    a = ct.crank_axis_array
    scale = FLYWHEEL_SCALE if drive == "flywheel" else 1.0
    crank = mbody.add_body(name="crankshaft", pos=(ct.crank_centre_array - cg).tolist())
    mc, com, icom, spin = _crank_inertial(ct, scale)
    _set_inertial(crank, mc, com, icom)
    crank.add_joint(name="crankshaft_hinge", type=mujoco.mjtJoint.mjJNT_HINGE, axis=a.tolist(), pos=[0, 0, 0])
    crank.add_site(name="crankshaft_axis", pos=[0, 0, 0], group=3)
    k = (CONSTRAINT_RATE / dt) ** 2 if rod_frequency is None else float(rod_frequency) ** 2
    pistons, joints, rods = [], [], []
    m_rec = max(ct.reciprocating_mass, 1e-6)
    for i, c in enumerate(ct.cylinders):
        u = c.axis_array
        th = -np.deg2rad(c.tdc_deg)
        s, _, _ = piston_motion(th, ct.lam)
        crank.add_site(name=f"crankpin{i}", pos=(c.offset * a + ct.radius * _rot(a, th, u)).tolist(), group=3)
        piston = mbody.add_body(name=f"piston{i}", pos=(ct.point(c.offset) - cg + ct.radius * float(s) * u).tolist())
        _set_inertial(piston, m_rec, np.zeros(3), POINT_INERTIA * np.eye(3))
        piston.add_joint(name=f"piston{i}_slide", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=u.tolist(), pos=[0, 0, 0])
        piston.add_site(name=f"pin{i}", pos=[0, 0, 0], group=3)
        rod = spec.add_tendon(name=f"rod{i}", width=0.002, group=3)
        rod.wrap_site(f"crankpin{i}")
        rod.wrap_site(f"pin{i}")
        eq = spec.add_equality(name=f"rod{i}_length", type=mujoco.mjtEq.mjEQ_TENDON,
                               objtype=mujoco.mjtObj.mjOBJ_TENDON, name1=f"rod{i}")
        eq.solref = [-k, -2.0 * np.sqrt(k)]
        eq.solimp = [0.9999, 0.9999, 0.001, 0.5, 2.0]
        pistons.append(f"piston{i}")
        joints.append(f"piston{i}_slide")
        rods.append(f"rod{i}")
    shafts, shaft_joints, actuators = [], [], []
    up = np.array(ct.up)
    ghost = np.zeros((3, 3))  # the servos' spin inertias, carried by the body too (module docstring)
    if drive == "servo":
        _add_drive(spec, "crankshaft_drive", "crankshaft_axis", a)
        actuators.append("crankshaft_drive")
        ghost += spin * np.outer(a, a)
    for j, sh in enumerate(ct.balance_shafts):
        b = np.array(sh.direction)
        ms, vec, sj = _shaft_mass(sh, up, scale)
        body = mbody.add_body(name=f"balance_shaft{j}", pos=(np.array(sh.position) - cg).tolist())
        # its unbalance at ``vec``; the flywheel's extra spin inertia as a disk on the axis
        extra = sj - ms * SHAFT_RADIUS ** 2
        own = POINT_INERTIA * np.eye(3) + extra * np.outer(b, b) + extra / 2 * (np.eye(3) - np.outer(b, b))
        _set_inertial(body, ms, vec, own)
        body.add_joint(name=f"balance_shaft{j}_hinge", type=mujoco.mjtJoint.mjJNT_HINGE, axis=b.tolist(),
                       pos=[0, 0, 0])
        body.add_site(name=f"balance_shaft{j}_axis", pos=[0, 0, 0], group=3)
        if drive == "servo":
            _add_drive(spec, f"balance_shaft{j}_drive", f"balance_shaft{j}_axis", b)
            actuators.append(f"balance_shaft{j}_drive")
            ghost += sj * np.outer(b, b)
        shafts.append(f"balance_shaft{j}")
        shaft_joints.append(f"balance_shaft{j}_hinge")
    if ghost.any() and reduce_body and GHOST_INERTIA:
        fi = list(mbody.fullinertia)
        mbody.fullinertia = [fi[0] + ghost[0, 0], fi[1] + ghost[1, 1], fi[2] + ghost[2, 2], fi[3] + ghost[0, 1],
                             fi[4] + ghost[0, 2], fi[5] + ghost[1, 2]]
    return Mechanism(body=ct.body, crank_joint="crankshaft_hinge", pistons=tuple(pistons),
                     piston_joints=tuple(joints), rods=tuple(rods), shafts=tuple(shafts),
                     shaft_joints=tuple(shaft_joints), actuators=tuple(actuators), spin_inertia=float(spin))


def build_crank_train_spec(system, crank_train: CrankTrain, *, held_fixed: bool = False, drive: str | None = None,
                           timestep: float = 1e-4, integrator: str = "RK4", visual: bool = False,
                           damping: bool = True, rod_frequency: float | None = None):
    """The MjSpec of ``system`` (tendon mounts, :func:`engsim.sim.spec.build_spec`) with the crank train's
    mechanism in its body.

    Parameters
    ----------
    system : EngineSystem
    crank_train : CrankTrain
    held_fixed : bool
        The crank train's body fixed to the world (its free joint removed), as the held-fixed check has it.
    drive : {"servo", "flywheel"}, optional
        Default: ``"flywheel"`` when held fixed, else ``"servo"``.
    timestep : float, s
    integrator : str
    visual : bool
    damping : bool
        The mounts' viscous damping.
    rod_frequency : float, optional
        rad/s (:func:`add_crank_train`).

    Returns
    -------
    (mujoco.MjSpec, Mechanism)
    """
    from engsim.sim.spec import build_spec
    spec = build_spec(system, timestep=timestep, integrator=integrator, visual=visual, damping=damping)
    spec.option.tolerance = 1e-13
    spec.option.iterations = 50
    if held_fixed:
        spec.delete(spec.joint(f"{crank_train.body}_free"))
    mech = add_crank_train(spec, system, crank_train, drive=drive or ("flywheel" if held_fixed else "servo"),
                           timestep=timestep, reduce_body=not held_fixed, rod_frequency=rod_frequency)
    return spec, mech


def pressures(crank_train: CrankTrain, rpm: float, phi) -> np.ndarray:
    """Pa, (n_cyl,): each cylinder's gas pressure at crank angle ``phi`` (rad) and ``rpm`` (zero without gas).

    Called at every integrator stage of a run (tens of thousands of times at one rpm), so the curves' weighted
    sum at ``rpm`` is tabulated once (:func:`_pressure_table`) and interpolated in one call: each curve is
    linear between its rows, so their sum is linear between the union of the rows and equals
    ``sum_j w_j curve_j.at(angle)`` to round-off."""
    ct = crank_train
    if ct.gas is None:
        return np.zeros(len(ct.cylinders))
    x, p, tdc = _pressure_table(ct, float(rpm))
    return np.interp(np.mod(np.rad2deg(float(phi)) - tdc, ct.cycle_deg), x, p)


def _cross(a, b) -> np.ndarray:
    """``np.cross(a, b)`` for vectors on the last axis (length 3), written out: called at every integrator
    stage, where np.cross's generality costs more than the product."""
    a, b = np.asarray(a), np.asarray(b)
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1], a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


#: (crank train, rpm) -> its pressure table (angles, Pa, each cylinder's TDC); the last few runs' only.
_TABLES: dict = {}


def _pressure_table(ct: CrankTrain, rpm: float) -> tuple:
    """The gas curves' weighted sum at ``rpm`` on the union of their rows within one cycle, closed by the
    cycle's end (the angles, the pressures), and each cylinder's firing TDC angle (degrees)."""
    key = (id(ct), rpm)
    hit = _TABLES.get(key)
    if hit is not None and hit[0] is ct:
        return hit[1]
    w = ct.gas.weights([rpm])[0]
    x = np.unique(np.concatenate([np.asarray(c.crank_angle_deg, float) for c in ct.gas.curves]))
    x = x[x < ct.cycle_deg]  # a row at the cycle's end is the same point as 0
    p = sum(wj * curve.at(x, ct.cycle_deg) for wj, curve in zip(w, ct.gas.curves))
    p = np.asarray(p, float)
    # closed at the cycle's end (its value the start's) so that angles reduced mod the cycle need no period
    table = (np.append(x, ct.cycle_deg), np.append(p, p[0]), np.array([c.tdc_deg for c in ct.cylinders], float))
    if len(_TABLES) >= 8:
        _TABLES.clear()
    _TABLES[key] = (ct, table)  # holding ct keeps its id from being reused while the entry lives
    return table


def gas_wrenches(model, data, system, crank_train: CrankTrain, mech: Mechanism, rpm: float, phi: float,
                 *, apply: bool = True) -> np.ndarray:
    """Set the gas forces as ``xfrc_applied``: ``-p A u`` on each piston, ``+p A u`` on the body at the head.

    Parameters
    ----------
    model, data : MjModel, MjData
        Kinematics computed (``xpos``, ``xmat``, ``xipos``).
    system : EngineSystem
    crank_train : CrankTrain
    mech : Mechanism
    rpm : float
    phi : float, rad
        The crank angle the pressure is taken at.
    apply : bool
        Write ``xfrc_applied`` (else only return the head's share).

    Returns
    -------
    (6,) float
        The head forces' total force and moment about the body's frame origin (its measured C.G.), world axes.
    """
    ct = crank_train
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, ct.body)
    rot = data.xmat[bid].reshape(3, 3)
    origin = data.xpos[bid]
    cg = system.get_body(ct.body).cg_array
    p = pressures(ct, rpm, phi) * ct.piston_area
    total = np.zeros(6)
    head_force = np.zeros(3)
    head_torque = np.zeros(3)
    for i, c in enumerate(ct.cylinders):
        u = rot @ c.axis_array
        f = p[i] * u
        head = origin + rot @ (ct.point(c.offset) - cg + (ct.radius + ct.con_rod) * c.axis_array)
        total[:3] += f
        total[3:] += np.cross(head - origin, f)
        head_force += f
        head_torque += np.cross(head - data.xipos[bid], f)
        if apply:
            pid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, mech.pistons[i])
            data.xfrc_applied[pid, :3] = -f
            data.xfrc_applied[pid, 3:] = 0.0
    if apply:
        data.xfrc_applied[bid, :3] = head_force
        data.xfrc_applied[bid, 3:] = head_torque
    return total




class ExactRods:
    """The rods' length constraints made exact: MuJoCo's reference acceleration completed with ``dJ/dt qdot``.

    MuJoCo's constraints ask for ``J qacc = aref`` (``aref = -b J qdot - k r``, the stabilization) and leave
    out ``dJ/dt qdot``, the rod length's second derivative at ``qacc = 0`` (the crank pin's centripetal
    acceleration and the rod's turning): a rod of constraint stiffness ``k`` then runs stretched by
    ``(dJ/dt qdot) / k``, and the pistons off the rigid crank-slider by ``(w_k dt / CONSTRAINT_RATE)^2`` of
    their motion.  Installed as MuJoCo's control callback (:meth:`installed`), which MuJoCo calls at every
    evaluation (each RK4 stage) after the constraints' ``aref`` and before the constraint solver, this
    subtracts ``dJ/dt qdot`` from each rod row's ``efc_aref``, so that the solver asks for the exact
    ``d^2 L / dt^2 = -b dL/dt - k (L - l)`` (measured on the inline four at 3000 rpm, 800 steps a turn: the
    length's error 1.5e-8 m, against 1.4e-5 m without it), and then completes it for the soft constraint's
    impedance (the solver gives ``J qacc = aref + R (A + R)^-1 (J a0 - aref)``; it is asked for
    ``aref + R A^-1 (aref - J a0)``, which gives ``aref``), with the unconstrained acceleration ``a0`` from
    the passive, bias and applied forces (not the actuators': used where there are none, held fixed).  The
    V-6 held fixed at 750 rpm (on the earlier flywheel): 7.7e-3 of its largest free force without this second
    term, 9.4e-6 with it.
    ``dJ/dt qdot`` is taken with the crankshaft turning about its axis and the piston pins at rest relative
    to their slides' frame: exact with the body held; free, the body's own turning (~1e-5 of the crank speed)
    would be left out.
    """

    def __init__(self, model, mech: Mechanism, before=None, hold=None):
        """``before(model, data)``: called first at every evaluation; ``hold = (dof, w, rate)``: the
        crankshaft's dof held at speed ``w`` (rad/s) by a torque on it (the driveline's), whose value at every
        evaluation is appended to :attr:`torques`; ``rate`` (1/s) pulls a speed error back."""
        self.before = before  # called first at every evaluation, e.g. to set the stage's gas forces
        # (crank dof, speed rad/s, rate 1/s): hold the crank at that speed by a torque (the driveline's)
        self.hold = hold
        self.torques = []
        n = len(mech.rods)
        self.eq = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_EQUALITY, f"{r}_length") for r in mech.rods],
                           dtype=int)
        self.pins = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"crankpin{i}") for i in range(n)],
                             dtype=int)
        self.piston_pins = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"pin{i}") for i in range(n)],
                                    dtype=int)
        self.crank = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "crankshaft")
        self.pistons = model.site_bodyid[self.piston_pins]
        self.model = model
        self._rows = None

    def rows(self, data) -> np.ndarray:
        """The constraint rows of the rods' equalities, in their order (after ``mj_forward``)."""
        rows = np.flatnonzero(data.efc_type[:data.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY)
        order = {int(e): int(r) for e, r in zip(data.efc_id[rows], rows)}
        return np.array([order[int(e)] for e in self.eq], dtype=int)

    def jdot_qdot(self, data) -> np.ndarray:
        """(n_rods,) m/s^2: each rod length's second derivative at ``qacc = 0``."""
        m = self.model
        root = m.body_rootid[self.crank]
        ref = data.subtree_com[root]
        wc = data.cvel[self.crank, :3]
        p1 = data.site_xpos[self.pins]
        p2 = data.site_xpos[self.piston_pins]
        cv = data.cvel[self.pistons]
        v1 = data.cvel[self.crank, 3:] + _cross(wc, p1 - ref)
        v2 = cv[:, 3:] + _cross(cv[:, :3], p2 - ref)
        d = p2 - p1
        length = np.linalg.norm(d, axis=1)
        n = d / length[:, None]
        dv = v2 - v1
        a1 = _cross(wc, _cross(wc, p1 - data.xpos[self.crank]))
        return -np.einsum("ij,ij->i", n, a1) + (np.einsum("ij,ij->i", dv, dv) - np.einsum("ij,ij->i", n, dv) ** 2) / length

    def _jacobian(self, model, data, rows) -> np.ndarray:
        """(n_rods, nv): the rods' constraint rows of ``efc_J``, dense."""
        nv = model.nv
        if not mujoco.mj_isSparse(model):
            return data.efc_J.reshape(data.nefc, nv)[rows]
        out = np.zeros((len(rows), nv))
        for i, r in enumerate(rows):
            adr, nnz = data.efc_J_rowadr[r], data.efc_J_rownnz[r]
            out[i, data.efc_J_colind[adr:adr + nnz]] = data.efc_J[adr:adr + nnz]
        return out

    def __call__(self, model, data):
        if self.before is not None:
            self.before(model, data)
        if not len(self.eq):
            return
        rows = self._rows
        if rows is None or data.nefc <= rows.max() or np.any(data.efc_id[rows] != self.eq):
            rows = self._rows = self.rows(data)
        target = data.efc_aref[rows] - self.jdot_qdot(data)
        # the impedance: MuJoCo's soft solution is J qacc = aref + R (A + R)^-1 (J a0 - aref), with a0 the
        # unconstrained acceleration, A = J M^-1 J^T and R the rows' regularization; asked for
        # aref' = target + R A^-1 (target - J a0) it gives J qacc = target.  a0 from the forces known at this
        # point of the evaluation: passive, bias, applied (actuator forces are not: the held-fixed run has none)
        jac = self._jacobian(model, data, rows)
        if self.hold is not None:
            data.qfrc_applied[self.hold[0]] = 0.0
        qfrc = data.qfrc_passive - data.qfrc_bias + data.qfrc_applied
        for b in np.flatnonzero(np.abs(data.xfrc_applied).sum(axis=1)):
            mujoco.mj_applyFT(model, data, data.xfrc_applied[b, :3].copy(), data.xfrc_applied[b, 3:].copy(),
                              data.xipos[b].copy(), int(b), qfrc)
        a0 = np.zeros((1, model.nv))
        mujoco.mj_solveM(model, data, a0, qfrc.reshape(1, -1))
        mj = np.zeros_like(jac)
        mujoco.mj_solveM(model, data, mj, np.ascontiguousarray(jac))
        a = jac @ mj.T
        if self.hold is not None:
            a0[0] += self._hold_torque(model, data, a0[0], jac, mj, a, target)
        data.efc_aref[rows] = target + data.efc_R[rows] * np.linalg.solve(a, target - jac @ a0[0])

    def _hold_torque(self, model, data, a0, jac, mj, a, target):
        """The driveline's torque on the crank dof that gives it the acceleration ``-rate (speed - w)`` once
        the rods' constraint forces act (set in ``qfrc_applied``, recorded in :attr:`torques`); returns the
        unconstrained acceleration it adds."""
        dof, w, rate = self.hold
        e = np.zeros((1, model.nv))
        e[0, dof] = 1.0
        me = np.zeros((1, model.nv))
        mujoco.mj_solveM(model, data, me, e)
        q0 = a0 + mj.T @ np.linalg.solve(a, target - jac @ a0)
        g = me[0] - mj.T @ np.linalg.solve(a, jac @ me[0])
        tau = (-rate * (float(data.qvel[dof]) - w) - q0[dof]) / g[dof]
        data.qfrc_applied[dof] = tau
        self.torques.append(float(tau))
        return me[0] * tau

    def installed(self):
        """A context manager: this as MuJoCo's control callback while it is open (the previous one restored)."""
        import contextlib

        @contextlib.contextmanager
        def scope():
            previous = mujoco.get_mjcb_control()
            mujoco.set_mjcb_control(self)
            try:
                yield self
            finally:
                mujoco.set_mjcb_control(previous)
        return scope()

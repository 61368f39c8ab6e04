"""Generated MuJoCo model (MjSpec) of a system of rigid bodies on mounts.

One free body per rigid body, named after it (``engine``, ``cradle``, ...,
free joints ``<body>_free``), with the measured mass and the full inertia
tensor about its C.G. (``fullinertia``, products included, ``ipos`` set to
zero so the body frame origin IS the C.G.), placed at the C.G.'s global
coordinates with its frame parallel to the reference axes.  A body with fewer
than six DOF (``dofs``) has instead one slide ``<body>_X`` ... and one hinge
``<body>_THETAX`` ... (through its C.G.) per free DOF, in DOF_NAMES order, and
the :func:`completed_inertia` (stated in the file's comment, :func:`model_notes`).
Rotational mount rates are site actuators between the two bodies
(:func:`_add_rotational`: MuJoCo evaluates the moment; the weld backend refuses them).  The GEOENG
wireframe (or a box spanning the engine's mounts) is drawn on the engine;
every other body gets a box spanning its mounts, in another colour.  Every
mount has a site ``<mount>_site`` on the body it carries, at the mount point.
Mount backends:

``tendon`` (default, exact to first order)
    Each mount is three spatial tendons, ``<mount>_compression``,
    ``<mount>_lateral``, ``<mount>_foreaft``, from the mount's site to an
    anchor ``<mount>_<axis>_anchor`` :data:`ANCHOR_LENGTH` away along the
    mount's P, Q or R axis, on the mount's BASE: the world for a mount on
    ground, else the base body (so that the axes turn with the base, as the
    analytic model has them).  Tendon stiffness = the mount rate, damping =
    the mount's viscous coefficient, rest length = the anchor length, so that
    the start pose is the equilibrium with gravity off.  A tendon's length
    changes by ``d . u + |u_perp|^2 / (2 L)`` (``u`` the carried point's
    motion relative to the base's copy of it; the anchor's own motion
    ``L theta_b x d`` is perpendicular to ``d``): its linearization is exactly
    ``k d d^T`` in the relative deflection (no tension at equilibrium, hence
    no geometric stiffness), and the only nonlinearity besides the rigid-body
    kinematics is of relative size ``|u| / L``.  The force on the base acts
    along the same line as the force on the carried body, so its moment is
    that of the force at the mount point.  With ``gravity=True`` the rest
    lengths are pre-stretched by the analytic static mount forces so that the
    start pose is the static equilibrium under gravity (the tension then adds
    a geometric stiffness of ``T / L``, about 1e-5 of the rates for the
    bundled example).

:func:`to_xml` writes the MJCF: ``MjSpec.to_xml`` rounds numbers to 6
significant digits (5e-5 m on a 100 m anchor, i.e. a 10 N spurious tendon
force), so the positions, rest lengths, rates and the inertia it writes are
rewritten at full precision (the inertia as ``fullinertia``).

``weld`` (approximate)
    Each mount is a soft ``connect`` equality constraint ``<mount>_connect``
    (3 rows, world axes) between its site and a site on the base at the same
    point (``<mount>_ground`` on the world, ``<mount>_base`` on a base body),
    with a constant impedance ``d`` (:data:`WELD_IMPEDANCE`) and MuJoCo's direct form
    ``solref = (-k_acc, -b_acc)``.  MuJoCo computes ``K = k_acc / d^2``,
    ``B = b_acc / d``, ``aref = -B v - K d r``, the regularizer
    ``R = (1 - d) / d * A_hat`` (``A_hat`` = ``efc_diagA``, its diagonal
    approximation of the row's inverse inertia, ``1/m`` for a connect on the
    free engine) and the force ``f = (A + R)^-1 (aref - a0)``.  When the true
    ``A`` equals ``A_hat`` this is ``f = -(k_acc / A_hat) r - (b_acc / A_hat) v``:
    a spring-damper of rate ``k_acc / A_hat``.  The mapping is therefore
    ``k_acc = k A_hat``, ``b_acc = c A_hat``.  Assumptions and their cost:
    (1) one solref per constraint, so a mount's three rows share one rate, the
    mean of its three rates: orthotropic mounts become ISOTROPIC, which is the
    dominant error for the bundled example; (2) ``A != A_hat`` away from the
    C.G. (the rotational inertia couples the rows), an error of relative size
    about ``d``, hence the small ``d``.  ``engsim verify --mounts weld``
    reports the distance from the analytic model.
"""

from __future__ import annotations

import numpy as np

import mujoco

from engsim.analysis import properties
from engsim.errors import ModelError, OptionError, SimulationError
from engsim.io.geoeng import Geometry, box_geometry
from engsim.model.system import DOF_NAMES, GROUND, EngineSystem, MountCurve, require_full
from engsim.sim import curves as _curves
from engsim.sim.defaults import DEFAULT_INTEGRATOR, DEFAULT_TIMESTEP, MOUNT_BACKENDS
from engsim.sim.elements import ANCHOR_LENGTH, AXIS_TAGS
from engsim.sim.lumped import BAND_HZ, add_lumped_axis, lumped_axes

__all__ = ["build_spec", "build_model", "to_xml", "mount_axes", "ANCHOR_LENGTH", "MOUNT_BACKENDS",
           "AXIS_NAMES", "WELD_IMPEDANCE", "DEFAULT_TIMESTEP", "DEFAULT_INTEGRATOR",
           "geometry_or_box", "body_box", "body_geometries", "reference_positions", "matrix_quat", "up_rotation",
           "ENGINE_RGBA", "BODY_RGBA",
           "BODY_FACE_RGBA", "refuse_rotational", "completed_inertia", "joint_names", "model_notes",
           "POINT_MASS_RADIUS"]

#: The element-name tags of the local axes (``<mount>_foreaft``: :data:`engsim.sim.elements.MJCF_AXIS_TAG`).
AXIS_NAMES = AXIS_TAGS

#: Constant impedance of the weld backend's constraints: MuJoCo's minimum
#: (mjMINIMP, it clamps smaller values). Small d makes the regularizer R
#: dominate, so each row acts as an independent spring; the neglected coupling
#: is about d * A/A_hat, with A/A_hat = 1 + m |p|^2 / I ~ 5-10 for engine mounts
#: (measured on the bundled example: 7.8e-4 in K, 8.5e-4 in frequency).
WELD_IMPEDANCE = 1e-4


# visual groups: 0 engine, 1 mounts drawn as blocks, 3 physics helpers (hidden by default in the viewer)
_GROUP_ENGINE, _GROUP_MOUNT, _GROUP_HELPER = 0, 1, 3


def mount_axes(system: EngineSystem) -> np.ndarray:
    """(m, 3, 3): per mount, rows are the P, Q, R directions in reference axes."""
    return np.array([m.rotation.T for m in system.mounts])


def geometry_or_box(system: EngineSystem, geometry: Geometry | None) -> Geometry:
    """The engine's wireframe: the given one, or a box spanning the engine's mount points."""
    if geometry is not None:
        return geometry
    engine = system.body.name
    offs = np.array([m.position for m in system.mounts if engine in m.between]) - system.body.cg_array
    half = np.maximum(np.abs(offs).max(axis=0), 0.05)
    return box_geometry(half)


#: Smallest half-size of a body's box, as a fraction of the engine's size
#: (a body whose mounts lie in a plane still gets a visible slab).
_MIN_BOX_FRACTION = 0.04


def body_box(system: EngineSystem, index: int, size: float) -> tuple:
    """``(center, half)`` (3,), (3,) m in body ``index``'s frame: the box spanning the
    points of the mounts that touch it (its visual when it has no wireframe)."""
    b = system.all_bodies[index]
    pts = np.array([m.position for m in system.mounts if b.name in m.between]) - b.cg_array
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    half = np.maximum((hi - lo) / 2, _MIN_BOX_FRACTION * size)
    return (hi + lo) / 2, half


def body_geometries(system: EngineSystem, geometry: Geometry | None) -> tuple:
    """One wireframe per body (its frame, from its C.G.): the engine's
    :func:`geometry_or_box`, then each further body's :func:`body_box` edges."""
    wire = geometry_or_box(system, geometry)
    size = max(wire.extent, 0.2)
    out = [wire]
    for i in range(1, system.n_bodies):
        center, half = body_box(system, i, size)
        box = box_geometry(half)
        out.append(Geometry(points=box.points + center, segments=box.segments))
    return tuple(out)


def reference_positions(system: EngineSystem) -> np.ndarray:
    """(n, 3) m: every body's C.G., the origin of its MuJoCo body frame in the reference pose."""
    return np.array([b.cg for b in system.all_bodies])


#: Colours: the engine's wireframe, and the further bodies' boxes (edges, faces).
ENGINE_RGBA = (0.15, 0.25, 0.45, 1.0)
BODY_RGBA = (0.30, 0.42, 0.12, 1.0)
BODY_FACE_RGBA = (0.45, 0.58, 0.22, 0.30)


def _check_triangle(body):
    """MuJoCo refuses principal moments that break ``A + B >= C`` (no real body
    does: for a thin plate ``A + B = C``, anything thicker has more)."""
    a, b, c = np.linalg.eigvalsh(body.inertia_array)
    if a + b < c:
        raise ModelError(f"principal moments of inertia {a:.6g}, {b:.6g}, {c:.6g} kg*m^2 break A + B >= C "
                         f"(by {c - a - b:.3g} kg*m^2), which no rigid body can have and MuJoCo refuses",
                         field=f"{body.name}.inertia",
                         hint="check the moments and products of inertia; a flat frame's thickness adds to A + B")


#: The inertia radius of a body whose joints are all slides (a point mass): MuJoCo needs a positive inertia,
#: which no free DOF feels; ``mass * POINT_MASS_RADIUS^2`` about every axis (m).
POINT_MASS_RADIUS = 1e-3


def completed_inertia(body) -> tuple:
    """``(tensor (3, 3) kg*m^2, note)``: the inertia MuJoCo gets for ``body``.  Six DOF, or all three rotations
    free: the measured tensor.  No free rotation: isotropic ``mass * POINT_MASS_RADIUS^2``.  Some rotations
    held: the free rotations' block as measured, the products with a held axis 0 and each held moment the
    largest principal moment of the free block, so that every triangle rule ``A + B >= C`` holds (the held
    axes' velocities are 0: their moments and products never enter the dynamics)."""
    free = np.asarray(body.free_mask[3:], bool)
    i = np.array(body.inertia_array, float)
    if free.all():
        return i, ""
    if not free.any():
        r = body.mass * POINT_MASS_RADIUS ** 2
        return np.eye(3) * r, (f"body {body.name!r}: no free rotation, inertia diag({r:.6g}, {r:.6g}, {r:.6g}) "
                               f"kg*m^2 = mass * ({POINT_MASS_RADIUS * 1e3:g} mm)^2 (it does not enter the dynamics)")
    f = np.flatnonzero(free)
    held = np.flatnonzero(~free)
    top = float(np.linalg.eigvalsh(i[np.ix_(f, f)]).max())
    out = np.zeros((3, 3))
    out[np.ix_(f, f)] = i[np.ix_(f, f)]
    out[held, held] = top
    axes = ", ".join("XYZ"[k] for k in held)
    return out, (f"body {body.name!r}: rotations about {axes} held, inertia completed to "
                 f"[{', '.join(_g(v) for v in out.ravel())}] kg*m^2 (held moments = the free block's largest "
                 "principal moment, their products 0, so that A + B >= C; they do not enter the dynamics)")


def _g(v) -> str:
    return f"{float(v):.9g}"


def joint_names(body) -> tuple:
    """The MuJoCo joints of ``body`` in qpos/qvel order: ``(<body>_free,)`` for six DOF, else one slide
    ``<body>_X`` ... then one hinge ``<body>_THETAX`` ... per free DOF, in DOF_NAMES order."""
    if not body.is_reduced:
        return (f"{body.name}_free",)
    return tuple(f"{body.name}_{d}" for d in body.dofs)


def _add_body(spec, body, name):
    """A body at the C.G. with the measured inertia (``ipos`` explicit: see the GUIDE's pitfalls): a free joint
    for six DOF, else a slide along each free translation's reference axis and a hinge through the C.G. about
    each free rotation's, in DOF_NAMES order (MuJoCo composes a body's hinges in that order, so its orientation
    is ``R_X(a) R_Y(b) R_Z(c)``: the same as the rotation vector to first order), and the
    :func:`completed_inertia`."""
    mb = spec.worldbody.add_body(name=name, pos=list(body.cg))
    if body.is_reduced:
        for d in body.dofs:
            k = list(DOF_NAMES).index(d)
            axis = [0.0, 0.0, 0.0]
            axis[k % 3] = 1.0
            mb.add_joint(name=f"{name}_{d}", type=mujoco.mjtJoint.mjJNT_SLIDE if k < 3 else mujoco.mjtJoint.mjJNT_HINGE,
                         axis=axis, pos=[0.0, 0.0, 0.0])
        i, _ = completed_inertia(body)
    else:
        _check_triangle(body)
        mb.add_freejoint(name=f"{name}_free")
        i = body.inertia_array
    mb.explicitinertial = True
    mb.mass = body.mass
    mb.ipos = [0.0, 0.0, 0.0]
    mb.iquat = [1.0, 0.0, 0.0, 0.0]
    mb.fullinertia = [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]
    return mb


def model_notes(system: EngineSystem) -> str:
    """The generated file's comment for reduced bodies and rotational rates (empty when there is none)."""
    lines = []
    for b in system.all_bodies:
        if b.is_reduced:
            hinges = [d for d in b.dofs if d.startswith("THETA")]
            how = ("slides along the reference axes" if len(hinges) < len(b.dofs) else "") + (
                (", " if len(hinges) < len(b.dofs) else "") + "hinges through the C.G. composed in this order, R = "
                + " ".join(f"R_{h[-1]}" for h in hinges) if hinges else "")
            lines.append(f"body {b.name!r}: dofs {list(b.dofs)} as joints {list(joint_names(b))} ({how})")
            note = completed_inertia(b)[1]
            if note:
                lines.append(note)
    if any(m.has_rotational for m in system.mounts):
        lines.append("rotational mount rates: per mount axis a site actuator <mount>_<axis>_rot between the site "
                     "<mount>_rot (carried body) and the refsite <mount>_rot_ref (base), both in the mount's P, Q, R "
                     "axes, gear (0, 0, 0, axis), gainprm 0, biastype affine, biasprm (0, -k, -c): the moment "
                     "-k theta - c theta_dot about the axis, theta the relative rotation vector in the mount axes")
    return "\n".join(lines)


def up_rotation(up) -> np.ndarray:
    """(3, 3) the smallest rotation that turns +Z into ``up`` (a half turn about X for -Z)."""
    u = np.asarray(up, float)
    u = u / np.linalg.norm(u)
    z = np.array([0.0, 0.0, 1.0])
    c = float(z @ u)
    if c > 1 - 1e-15:
        return np.eye(3)
    if c < -1 + 1e-15:
        return np.diag([1.0, -1.0, -1.0])
    k = np.cross(z, u)
    s = float(np.linalg.norm(k))
    k = k / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * kx + (1 - c) * kx @ kx


def matrix_quat(r) -> np.ndarray:
    """MuJoCo ``w x y z`` quaternion of a rotation matrix (the mount blocks, the turned floor, the cameras)."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r, float).ravel())
    return q


def build_spec(system: EngineSystem, *, mounts: str = "tendon", gravity: bool = False,
               rate_scale: float = 1.0, damping: bool = True, preload: bool | None = None, geometry: Geometry | None = None,
               timestep: float = DEFAULT_TIMESTEP, integrator: str = DEFAULT_INTEGRATOR,
               visual: bool = True, curves: bool = False, ratio: float | None = None, dynamic: bool = False,
               internal_mass_scale: float = 1.0, band_hz: float | None = None,
               base_inputs: tuple = ()) -> mujoco.MjSpec:
    """Build the MjSpec of ``system``.

    ``base_inputs``: ``((mount index, direction (3,), mass kg), ...)``: each such ground mount's base side is
    a body ``<mount>_input`` at the mount point on a slide joint ``<mount>_input`` along ``direction`` (world
    axes), of ``mass`` (and an isotropic inertia of ``mass * (0.1 m)^2``), added after every system body (its
    coordinate follows the free joints'); the transient run drives it (:mod:`engsim.sim.stages`).

    Parameters
    ----------
    system : EngineSystem
    mounts : {"tendon", "weld"}
    gravity : bool
        Gravity on (``system.gravity`` along ``-system.up``). With the tendon backend the
        rest lengths are pre-stretched so that the start pose is the static
        equilibrium.
    rate_scale : float
        Multiplies every mount rate (e.g. ``1 / ratio`` for static rates).
    damping : bool
        Include the mounts' viscous damping.
    preload : bool, optional
        Tendon backend: pre-stretch the rest lengths by the analytic static
        mount forces so the start pose is the static equilibrium under
        gravity. Default: ``gravity``. ``False`` with gravity on starts the
        bodies undeflected, so that they sag to their static deflection.
    geometry : Geometry, optional
        The engine's wireframe for the visual (GEOENG); a box hull when omitted.
    timestep : float, s
    integrator : str
        MuJoCo integrator name ("RK4", "Euler", "implicit", "implicitfast").
    visual : bool
        Include what is only drawn (wireframes, boxes, mount blocks, floor,
        light, C.G. markers).  ``False`` builds the physics alone, with
        contacts disabled (no geom collides anyway): the same dynamics (every
        geom is massless, the inertia explicit) in about 60 percent of the
        step time, for runs that are never drawn.
    curves : bool
        Tendon backend: build every mount axis from its STATIC force-deflection
        curve, exactly, as a pair of tendon stacks (:mod:`engsim.sim.curves`):
        the mount's curve where it has one, else the straight line of its
        static rate (rate / static ratio); ``rate_scale`` then multiplies the
        curves' forces and ``preload`` does not apply (the curves start
        undeflected).  The system's load cases are applied by the caller
        (``xfrc_applied``, :mod:`engsim.sim.transient`).
    ratio : float, optional
        With ``curves``: the static ratio of the mounts without their own
        (default: the system's, else 1.4).
    dynamic : bool
        Tendon backend: build every axis with a hydraulic or Maxwell model as
        that lumped model, exactly (:mod:`engsim.sim.lumped`: its main tendon,
        an internal body on a slide joint, the series tendon and the joint's
        damping) instead of its reference rate; the other axes as usual (a
        tabled axis too, at its reference rate: a table is not a time-domain
        model; :func:`engsim.sim.lumped.table_axes` names them).
    internal_mass_scale : float
        With ``dynamic``: multiplies every fluid mass (not a Maxwell node's), a
        deliberate MuJoCo-side error for tests of the checks.
    band_hz : float, optional
        With ``dynamic``: the band in which a Maxwell node's mass must not
        change k*(f) (default :data:`engsim.sim.lumped.BAND_HZ`).

    Raises
    ------
    OptionError
        For an unknown backend or integrator, or a non-positive timestep.
    """
    _check_build_options(system, mounts, gravity, rate_scale, preload, timestep, curves, dynamic)
    spec = _new_spec(system, timestep, integrator, gravity)
    notes = model_notes(system)
    if notes:
        spec.comment = notes
    wires = body_geometries(system, geometry)
    size = max(wires[0].extent, 0.2)
    spec.stat.center = np.array(system.body.cg).tolist()
    spec.stat.extent = float(2 * size)
    spec.visual.global_.offwidth = 1920
    spec.visual.global_.offheight = 1080
    if not visual:
        spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    else:
        _add_scene(spec, system, size)
    mbodies = _add_bodies(spec, system, wires, size, visual)
    preload = gravity if preload is None else preload
    tension = _static_tensions(system, rate_scale) if (preload and mounts == "tendon" and not curves) else None
    moments = _static_moments(system, rate_scale) if tension is not None else None
    static_curves = _curves.axis_curves(system, ratio) if curves else None
    rot_ratios = (system.static_ratios(override=ratio) if ratio is not None else system.static_ratios()) \
        if curves else None
    lumped = {(a.mount, a.axis): a for a in lumped_axes(system)} if dynamic else {}
    for mi, (mount, ax) in enumerate(zip(system.mounts, mount_axes(system))):
        name = mount.name
        pos = np.array(mount.position)
        body = mbodies[mount.carried]
        off = pos - system.get_body(mount.carried).cg_array
        moving = {int(k): (d, ms) for k, d, ms in base_inputs}
        if mount.base == GROUND and mi in moving:
            direction, mass = moving[mi]
            base = spec.worldbody.add_body(name=f"{name}_input", pos=pos.tolist())
            base.add_joint(name=f"{name}_input", type=mujoco.mjtJoint.mjJNT_SLIDE,
                           axis=[float(v) for v in direction])
            base.explicitinertial = True
            base.mass = float(mass)
            base.ipos = [0.0, 0.0, 0.0]
            base.inertia = [float(mass) * 0.01] * 3
            base_origin = pos.copy()
        elif mount.base == GROUND:
            base, base_origin = spec.worldbody, np.zeros(3)
        else:
            base, base_origin = mbodies[mount.base], system.get_body(mount.base).cg_array
        body.add_site(name=f"{name}_site", pos=off.tolist())
        # visual mount block at the mount point, along its compression axis
        if visual:
            body.add_geom(name=f"{name}_block", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.03 * size, 0.02 * size, 0.02 * size],
                          pos=off.tolist(), quat=matrix_quat(ax.T).tolist(), rgba=[0.2, 0.2, 0.2, 1],
                          group=_GROUP_MOUNT)
        if mount.has_rotational:  # with the curves, the static rotational rates: rotational_rates / ratio
            scale = rate_scale / (rot_ratios[mi] if curves else 1.0)
            _add_rotational(spec, body, base, mount, off, pos - base_origin, ax, scale, damping,
                            None if tension is None else moments[mi])
        if mounts == "tendon" and curves:
            _add_curve_axes(spec, base, mount, pos - base_origin, ax, static_curves[mi], rate_scale, damping, size)
        elif mounts == "tendon":
            for j in range(3):
                if (mi, j) in lumped:
                    add_lumped_axis(spec, base, lumped[mi, j], pos - base_origin, ax[j], f"{name}_site",
                                    global_point=pos, length=ANCHOR_LENGTH, damping=damping,
                                    mass_scale=internal_mass_scale, band_hz=band_hz or BAND_HZ, visual=visual,
                                    width=0.002 * size)
                else:
                    _add_axis_tendon(spec, base, mount, j, pos, base_origin, ax[j], rate_scale, damping,
                                     None if tension is None else tension[mi, j], size)
        else:
            other = f"{name}_ground" if mount.base == GROUND else f"{name}_base"
            base.add_site(name=other, pos=(pos - base_origin).tolist())
            eq = spec.add_equality(name=f"{name}_connect", type=mujoco.mjtEq.mjEQ_CONNECT,
                                   objtype=mujoco.mjtObj.mjOBJ_SITE, name1=f"{name}_site", name2=other)
            eq.solimp = [WELD_IMPEDANCE, WELD_IMPEDANCE, 0.001, 0.5, 2]
            eq.solref = [-1.0, -0.0]  # set by _map_weld once A_hat is known
    if mounts == "weld":
        _map_weld(spec, system, rate_scale, damping)
    return spec


def _add_rotational(spec, body, base, mount, off, base_point, ax, rate_scale, damping, preload=None):
    """A mount's rotational rates as site actuators (one per axis with a rate or a viscous coefficient):
    the site ``<mount>_rot`` on the carried body and the refsite ``<mount>_rot_ref`` on the base, both at the
    mount point with the mount's P, Q, R axes; ``gear (0, 0, 0, e_j)`` makes the actuator's length the relative
    rotation vector's component about axis j in the refsite's frame, and the affine bias
    ``(0, -k, -c)`` (gain 0) its force: the moment ``-k theta - c theta_dot`` (MuJoCo evaluates it; its
    derivative is in every linearization of ``qfrc_actuator``).  ``preload`` (3,) N*m: the static moments
    about P, Q, R at the reference pose of a gravity-preloaded model (the bias's constant term)."""
    from engsim.versions import ROTATIONAL_MUJOCO, older_than
    if older_than("mujoco", ROTATIONAL_MUJOCO):
        raise SimulationError(f"{mount.name}: rotational mount rates in MuJoCo need mujoco >= {ROTATIONAL_MUJOCO} "
                              f"(this is {mujoco.__version__}, whose site actuators with a refsite apply the moment "
                              f"about another axis); install a newer mujoco, or check the model without them")
    quat = matrix_quat(ax.T).tolist()
    name = mount.name
    body.add_site(name=f"{name}_rot", pos=list(map(float, off)), quat=quat)
    base.add_site(name=f"{name}_rot_ref", pos=list(map(float, base_point)), quat=quat)
    for j, tag in enumerate(AXIS_TAGS):
        k = float(mount.rotational_rates[j]) * rate_scale
        c = float(mount.rotational_viscous[j]) if damping else 0.0
        if k == 0.0 and float(mount.rotational_viscous[j]) == 0.0:
            continue
        gear = [0.0] * 6
        gear[3 + j] = 1.0
        act = spec.add_actuator(name=f"{name}_{tag}_rot", trntype=mujoco.mjtTrn.mjTRN_SITE, target=f"{name}_rot",
                                refsite=f"{name}_rot_ref", gear=gear)
        act.gainprm[0] = 0.0
        act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        act.biasprm[:3] = [0.0 if preload is None else float(preload[j]), -k, -c]


def refuse_rotational(system: EngineSystem, what: str = "this MuJoCo model") -> None:
    """ModelError (one line) when a mount of ``system`` has rotational rates or damping, which ``what`` does
    not build (the weld backend's connect constraints carry forces only)."""
    for m in system.mounts:
        if getattr(m, "has_rotational", False):
            raise ModelError(f"mount {m.name!r} has rotational rates or damping, which {what} does not build",
                             field=f"{m.name}.rotational_rates",
                             hint="use the tendon backend (mounts = tendon), or set the rotational rates to 0")


def _check_build_options(system, mounts, gravity, rate_scale, preload, timestep, curves, dynamic):
    """OptionError for a combination :func:`build_spec` cannot build, before anything is built (and ModelError
    for a model it cannot build yet: rotational mount rates)."""
    if mounts not in MOUNT_BACKENDS:
        raise OptionError(f"unknown mount backend {mounts!r}; choose one of {MOUNT_BACKENDS}")
    if mounts == "weld":  # its rows' rates come from a free body's diagonal inverse inertia (_map_weld)
        refuse_rotational(system, "the weld backend")
        require_full(system, "the weld backend")
    if curves and mounts != "tendon":
        raise OptionError('mount curves are built with the tendon backend; drop mounts="weld"')
    if dynamic and system.is_reduced:
        require_full(system, "the lumped dynamic-stiffness models in MuJoCo")
    if dynamic and (mounts != "tendon" or curves or (gravity if preload is None else preload)):
        raise OptionError("the lumped dynamic-stiffness models are built with the tendon backend about the unloaded "
                          'design position; drop mounts="weld", the curves and the gravity preload')
    if not (isinstance(timestep, (int, float)) and timestep > 0 and np.isfinite(timestep)):
        raise OptionError(f"timestep must be positive, got {timestep!r}")
    if not (isinstance(rate_scale, (int, float)) and rate_scale > 0 and np.isfinite(rate_scale)):
        raise OptionError(f"rate_scale must be positive, got {rate_scale!r}")


def _new_spec(system, timestep, integrator, gravity) -> mujoco.MjSpec:
    """An empty MjSpec with the run's options (step, integrator, gravity along ``-up``) and the defaults every
    element shares (massless geoms that collide with nothing, helper sites and tendons in a hidden group)."""
    spec = mujoco.MjSpec()
    spec.modelname = _model_name(system.title)
    spec.option.timestep = float(timestep)
    try:
        spec.option.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{str(integrator).upper()}")
    except AttributeError:
        raise OptionError(f"unknown integrator {integrator!r}; choose RK4, Euler, implicit or implicitfast") from None
    up = np.array(system.up)
    # gravity along -up (the file's frame); [0, 0, -g] exactly for ENGSIM's Z-up
    spec.option.gravity = ([0.0, 0.0, -system.gravity if gravity else 0.0] if system.up == (0.0, 0.0, 1.0)
                           else (-system.gravity * up if gravity else np.zeros(3)).tolist())
    spec.compiler.degree = False
    main = spec.default
    main.geom.contype = 0
    main.geom.conaffinity = 0
    main.geom.density = 0.0
    main.geom.mass = 0.0
    main.site.group = _GROUP_HELPER
    main.site.size = [0.005, 0.005, 0.005]
    main.tendon.group = _GROUP_HELPER
    return spec


def _add_scene(spec, system, size):
    """The light and the floor below the mounts (turned with ``up`` so that ENGSIM's Z is the file's up)."""
    cg = np.array(system.body.cg)
    up = np.array(system.up)
    if system.up == (0.0, 0.0, 1.0):
        spec.worldbody.add_light(name="key", pos=(cg + [2 * size, -2 * size, 4 * size]).tolist(),
                                 dir=[-0.4, 0.4, -0.8], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
        spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3 * size, 3 * size, 0.01],
                                pos=[cg[0], cg[1],
                                     float(min(np.array([m.position for m in system.mounts])[:, 2]) - 0.05 * size)],
                                rgba=[0.92, 0.92, 0.9, 1], group=2)
    else:  # the same scene turned so that ENGSIM's Z is the file's up: light above, floor below the mounts
        turn = up_rotation(system.up)
        low = float(min(np.array([m.position for m in system.mounts]) @ up) - 0.05 * size)
        spec.worldbody.add_light(name="key", pos=(cg + turn @ [2 * size, -2 * size, 4 * size]).tolist(),
                                 dir=(turn @ [-0.4, 0.4, -0.8]).tolist(),
                                 type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
        spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3 * size, 3 * size, 0.01],
                                pos=(cg - (cg @ up - low) * up).tolist(), quat=matrix_quat(turn).tolist(),
                                rgba=[0.92, 0.92, 0.9, 1], group=2)


def _add_bodies(spec, system, wires, size, visual) -> dict:
    """One free body per rigid body (name -> spec body), with its visual when ``visual``: the engine's
    wireframe and C.G. marker, every other body's box and edges."""
    wire = wires[0]
    radius = 0.004 * size
    mbodies = {}
    for bi, rb in enumerate(system.all_bodies):
        mb = _add_body(spec, rb, rb.name)
        mbodies[rb.name] = mb
        if not visual:
            continue
        if bi == 0:  # the engine: its wireframe (the element names of one-body models are kept)
            for k, (a, b) in enumerate(wire.segments):
                mb.add_geom(name=f"wire{k}", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[radius, 0, 0],
                            fromto=np.concatenate([wire.points[a], wire.points[b]]).tolist(),
                            rgba=list(ENGINE_RGBA), group=_GROUP_ENGINE)
            mb.add_site(name="cg", pos=[0, 0, 0], size=[0.02 * size] * 3, rgba=[0.9, 0.1, 0.1, 1],
                        group=_GROUP_ENGINE, type=mujoco.mjtGeom.mjGEOM_SPHERE)
            continue
        center, half = body_box(system, bi, size)
        mb.add_geom(name=f"{rb.name}_box", type=mujoco.mjtGeom.mjGEOM_BOX, size=half.tolist(), pos=center.tolist(),
                    rgba=list(BODY_FACE_RGBA), group=_GROUP_ENGINE)
        w = wires[bi]
        for k, (a, b) in enumerate(w.segments):
            mb.add_geom(name=f"{rb.name}_wire{k}", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[1.5 * radius, 0, 0],
                        fromto=np.concatenate([w.points[a], w.points[b]]).tolist(),
                        rgba=list(BODY_RGBA), group=_GROUP_ENGINE)
        mb.add_site(name=f"{rb.name}_cg", pos=[0, 0, 0], size=[0.015 * size] * 3, rgba=[0.9, 0.1, 0.1, 1],
                    group=_GROUP_ENGINE, type=mujoco.mjtGeom.mjGEOM_SPHERE)
    return mbodies


def _add_curve_axes(spec, base, mount, point, axes, curves, rate_scale, damping, size):
    """A mount's three axes as tendon pairs of their static curves (:func:`engsim.sim.curves.add_axis_pair`)."""
    for j, tag in enumerate(AXIS_TAGS):
        curve = curves[j]
        if curve is not None:
            if rate_scale != 1.0:
                curve = MountCurve(deflection=curve.deflection, force=tuple(np.multiply(curve.force, rate_scale)))
            _curves.add_axis_pair(spec, base, f"{mount.name}_site", point, axes[j], f"{mount.name}_{tag}",
                                  curve, mount.viscous[j] if damping else 0.0, width=0.002 * size)


def _add_axis_tendon(spec, base, mount, j, pos, base_origin, direction, rate_scale, damping, tension, size):
    """Axis ``j`` of ``mount`` as one spring-damper tendon ``<mount>_<axis>`` from its anchor on ``base``
    (:data:`ANCHOR_LENGTH` behind the mount point ``pos`` along ``direction``; ``base_origin`` the base's frame
    origin, global) to the mount's site, its rest length shortened by the static ``tension`` (N) when the
    model is preloaded."""
    tag = AXIS_TAGS[j]
    name = mount.name
    anchor = pos - ANCHOR_LENGTH * direction - base_origin
    base.add_site(name=f"{name}_{tag}_anchor", pos=anchor.tolist())
    k = mount.rates[j] * rate_scale
    rest = ANCHOR_LENGTH
    if tension is not None and k > 0:
        rest = ANCHOR_LENGTH - tension / k
    t = spec.add_tendon(name=f"{name}_{tag}", stiffness=[k, 0, 0],
                        damping=[mount.viscous[j] if damping else 0.0, 0, 0],
                        springlength=[rest, rest], width=0.002 * size, rgba=[0.8, 0.5, 0.1, 1])
    t.wrap_site(f"{name}_{tag}_anchor")
    t.wrap_site(f"{name}_site")


def _map_weld(spec, system, rate_scale, damping):
    """Set each connect's solref from its rate and MuJoCo's diagonal A_hat."""
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    if data.nefc != 3 * system.n_mounts:
        raise ModelError(f"expected {3 * system.n_mounts} weld constraint rows, MuJoCo made {data.nefc}",
                         field="mounts")
    for mi, mount in enumerate(system.mounts):
        a_hat = float(np.mean(data.efc_diagA[3 * mi:3 * mi + 3]))
        k = float(np.mean(mount.rates)) * rate_scale
        c = float(np.mean(mount.viscous)) if damping else 0.0
        eq = spec.equality(f"{mount.name}_connect")
        # direct solref: MuJoCo uses K = -solref[0] / d^2, B = -solref[1] / d and
        # aref = -B v - K d r; with R = (1-d)/d A_hat and A ~ A_hat the row force
        # (A + R)^-1 aref = (d / A_hat) aref = -(solref[0]/A_hat) r - (solref[1]/A_hat) v.
        eq.solref = [-k * a_hat, -c * a_hat]


def _static_tensions(system, rate_scale):
    """(m, 3) N: the P, Q, R force components each mount carries in static
    equilibrium under gravity (model rates), as tendon tensions."""
    ratio = 1.0 / rate_scale
    if any(m.static_ratio is not None for m in system.mounts):  # the model's rates are rates * rate_scale, all
        import dataclasses
        system = dataclasses.replace(system, mounts=tuple(dataclasses.replace(m, static_ratio=None)
                                                          for m in system.mounts))
    st = properties.static_deflection(system, ratio=ratio)
    out = np.empty((system.n_mounts, 3))
    for i, m in enumerate(system.mounts):
        k3 = m.stiffness_tensor * rate_scale
        f = -k3 @ st.mounts[i]  # force on the carried body
        # the tendon from the anchor (at -L d) pulls the carried body toward -d when
        # stretched: force = -T d, so T = -(d . f)
        out[i] = -(m.rotation.T @ f)
    return out


def _static_moments(system, rate_scale):
    """(m, 3) N*m: the actuator force of each mount's rotational rates in the static equilibrium under gravity
    (model rates, as :func:`_static_tensions`): ``-k_r psi``, psi the relative rotation in the mount axes."""
    if not any(m.has_rotational for m in system.mounts):
        return np.zeros((system.n_mounts, 3))
    import dataclasses
    plain = dataclasses.replace(system, mounts=tuple(dataclasses.replace(m, static_ratio=None) for m in system.mounts))
    x = np.asarray(properties.static_deflection(plain, ratio=1.0 / rate_scale).x, float)
    x = np.reshape(x if x.size == plain.n_coordinates else plain.expand(x), (-1, 6))
    names = list(system.body_names)
    out = np.zeros((system.n_mounts, 3))
    for i, m in enumerate(system.mounts):
        rel = x[names.index(m.carried), 3:] - (0.0 if m.base == GROUND else x[names.index(m.base), 3:])
        out[i] = -np.asarray(m.rotational_rates, float) * rate_scale * (m.rotation.T @ rel)
    return out


def _num(values) -> str:
    return " ".join(repr(float(v)) for v in np.atleast_1d(values))


def to_xml(spec: mujoco.MjSpec) -> str:
    """MJCF text of ``spec`` with full-precision numbers where engsim set them."""
    import xml.etree.ElementTree as ET
    root = ET.fromstring(spec.to_xml())
    sites = {si.name: si for si in spec.sites}
    bodies = {b.name: b for b in spec.bodies}
    tendons = {t.name: t for t in spec.tendons}
    actuators = {a.name: a for a in spec.actuators}
    for el in root.iter():
        name = el.get("name")
        if el.tag == "site" and name in sites:
            el.set("pos", _num(sites[name].pos))
        elif el.tag == "body" and name in bodies:
            b = bodies[name]
            el.set("pos", _num(b.pos))
            if "quat" in el.attrib:  # a start pose turned by engine (a settled model)
                el.set("quat", _num(b.quat))
            inertial = el.find("inertial")
            if inertial is not None and b.explicitinertial:
                for key in ("quat", "diaginertia"):
                    inertial.attrib.pop(key, None)
                inertial.set("pos", _num(b.ipos))
                inertial.set("mass", _num(b.mass))
                inertial.set("fullinertia", _num(b.fullinertia))
        elif el.tag == "spatial" and name in tendons:
            t = tendons[name]
            el.set("springlength", _num(t.springlength))
            el.set("stiffness", _num(t.stiffness[0]))
            el.set("damping", _num(t.damping[0]))
        elif el.tag == "joint" and name and el.get("type") == "slide":  # a lumped mount's internal slide
            j = spec.joint(name)
            el.set("axis", _num(j.axis))
            el.set("damping", _num(np.atleast_1d(j.damping)[0]))
        elif el.tag == "general" and name in actuators:  # a rotational mount rate
            a = actuators[name]
            el.set("gear", _num(a.gear))
            el.set("biasprm", _num(a.biasprm[:3]))
        elif el.tag == "connect" and name:
            eq = spec.equality(name)
            el.set("solref", _num(eq.solref))
            el.set("solimp", _num(eq.solimp))
    if spec.comment:  # ElementTree drops comments: the notes on reduced bodies and rotational rates
        root.insert(0, ET.Comment(" " + spec.comment.replace("--", "- -").replace("\n", "\n  ") + " "))
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


def _model_name(title: str) -> str:
    import re
    keep = "".join(c if c.isalnum() or c in "-_." else "_" for c in (title or "engine"))
    return "engsim_" + re.sub("__+", "_", keep).strip("_")


def build_model(system: EngineSystem, *, extra_damping=None, **kwargs) -> mujoco.MjModel:
    """Compile :func:`build_spec`; a compile error names the mount element.

    ``extra_damping`` (nv,), N*s/m and N*m*s/rad, body after body, is set as
    the joints' per-DOF damping (a free joint's linear in world axes, angular in body
    axes); it settles static runs quickly without changing the equilibrium.
    """
    spec = build_spec(system, **kwargs)
    try:
        model = spec.compile()
    except Exception as exc:  # mujoco raises ValueError with the element name
        raise ModelError(f"MuJoCo could not compile the model: {exc}", field="mjcf") from None
    if extra_damping is not None:
        extra = np.asarray(extra_damping, float).ravel()
        if extra.shape != (model.nv,):
            raise OptionError(f"extra_damping must have {model.nv} values (one per free DOF), got {extra.size}")
        model.dof_damping[:] = extra
    return model

"""Generated MuJoCo model (MjSpec) of an engine system.

One free body ``engine`` with the measured mass and the full inertia tensor
about the C.G. (``fullinertia``, products included, ``ipos`` set to zero so the
body frame origin IS the C.G.), placed at the C.G.'s global coordinates with
its frame parallel to the reference axes.  Mount backends:

``tendon`` (default, exact to first order)
    Each mount is three spatial tendons, ``<mount>_compression``,
    ``<mount>_lateral``, ``<mount>_foreaft``, from a site on the engine at the
    mount point to a ground anchor :data:`ANCHOR_LENGTH` away along the
    mount's P, Q or R axis.  Tendon stiffness = the mount rate, damping = the
    mount's viscous coefficient, rest length = the anchor length, so that the
    start pose is the equilibrium with gravity off.  A tendon's length changes
    by ``d . u + |u_perp|^2 / (2 L)``: its linearization is exactly
    ``k d d^T`` (no tension at equilibrium, hence no geometric stiffness) and
    the only nonlinearity besides the rigid-body kinematics is of relative
    size ``|u| / L``.  With ``gravity=True`` the rest lengths are pre-stretched
    by the analytic static mount forces so that the start pose is the static
    equilibrium under gravity (the tension then adds a geometric stiffness of
    ``T / L``, about 1e-5 of the rates for the bundled example).

:func:`to_xml` writes the MJCF: ``MjSpec.to_xml`` rounds numbers to 6
significant digits (5e-5 m on a 100 m anchor, i.e. a 10 N spurious tendon
force), so the positions, rest lengths, rates and the inertia it writes are
rewritten at full precision (the inertia as ``fullinertia``).

``weld`` (approximate)
    Each mount is a soft ``connect`` equality constraint (3 rows, world axes)
    between the engine and the world at the mount point, with a constant
    impedance ``d`` (:data:`WELD_IMPEDANCE`) and MuJoCo's direct form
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
from engsim.errors import ModelError
from engsim.io.geoeng import Geometry, box_geometry
from engsim.model.system import EngineSystem
from engsim.sim.defaults import DEFAULT_INTEGRATOR, DEFAULT_TIMESTEP, MOUNT_BACKENDS

__all__ = ["build_spec", "build_model", "to_xml", "SHIPPED_MODELS", "shipped_model_xml", "mount_axes", "ANCHOR_LENGTH", "MOUNT_BACKENDS",
           "AXIS_NAMES", "WELD_IMPEDANCE", "DEFAULT_TIMESTEP", "DEFAULT_INTEGRATOR",
           "geometry_or_box"]

#: Distance from a mount point to its tendons' ground anchors, m. The tendon
#: nonlinearity is of relative size |u|/L (1e-6 for 0.1 mm of motion) and the
#: geometric stiffness under gravity preload T/L about 1e-5 of the rates.
ANCHOR_LENGTH = 100.0
AXIS_NAMES = ("compression", "lateral", "foreaft")

#: Constant impedance of the weld backend's constraints: MuJoCo's minimum
#: (mjMINIMP, it clamps smaller values). Small d makes the regularizer R
#: dominate, so each row acts as an independent spring; the neglected coupling
#: is about d * A/A_hat, with A/A_hat = 1 + m |p|^2 / I ~ 5-10 for engine mounts
#: (measured on the bundled example: 7.8e-4 in K, 8.5e-4 in frequency).
WELD_IMPEDANCE = 1e-4


# visual groups: 0 engine, 1 mounts drawn as blocks, 3 physics helpers (hidden by default in the viewer)
_GROUP_ENGINE, _GROUP_MOUNT, _GROUP_HELPER = 0, 1, 3


def mount_axes(system: EngineSystem) -> np.ndarray:
    """(n, 3, 3): per mount, rows are the P, Q, R directions in reference axes."""
    return np.array([m.rotation.T for m in system.mounts])


def geometry_or_box(system: EngineSystem, geometry: Geometry | None) -> Geometry:
    """The given wireframe, or a box spanning the mount points."""
    if geometry is not None:
        return geometry
    offs = system.mount_offsets()
    half = np.maximum(np.abs(offs).max(axis=0), 0.05)
    return box_geometry(half)


def _quat_from_matrix(r):
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r, dtype=float).ravel())
    return q


def build_spec(system: EngineSystem, *, mounts: str = "tendon", gravity: bool = False,
               rate_scale: float = 1.0, damping: bool = True, preload: bool | None = None, geometry: Geometry | None = None,
               timestep: float = DEFAULT_TIMESTEP, integrator: str = DEFAULT_INTEGRATOR) -> mujoco.MjSpec:
    """Build the MjSpec of ``system``.

    Parameters
    ----------
    system : EngineSystem
    mounts : {"tendon", "weld"}
    gravity : bool
        Gravity on (``-system.gravity`` along Z). With the tendon backend the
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
        engine undeflected, so that it sags to its static deflection.
    geometry : Geometry, optional
        Wireframe for the visual (GEOENG); a box hull when omitted.
    timestep : float, s
    integrator : str
        MuJoCo integrator name ("RK4", "Euler", "implicit", "implicitfast").
    """
    if mounts not in MOUNT_BACKENDS:
        raise ValueError(f"unknown mount backend {mounts!r}; choose one of {MOUNT_BACKENDS}")
    if not (timestep > 0 and np.isfinite(timestep)):
        raise ValueError(f"timestep must be positive, got {timestep!r}")
    spec = mujoco.MjSpec()
    spec.modelname = _model_name(system.title)
    spec.option.timestep = float(timestep)
    try:
        spec.option.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
    except AttributeError:
        raise ValueError(f"unknown integrator {integrator!r}") from None
    spec.option.gravity = [0.0, 0.0, -system.gravity if gravity else 0.0]
    spec.compiler.degree = False
    cg = np.array(system.body.cg)

    main = spec.default
    main.geom.contype = 0
    main.geom.conaffinity = 0
    main.geom.density = 0.0
    main.geom.mass = 0.0
    main.site.group = _GROUP_HELPER
    main.site.size = [0.005, 0.005, 0.005]
    main.tendon.group = _GROUP_HELPER

    wire = geometry_or_box(system, geometry)
    size = max(wire.extent, 0.2)
    spec.stat.center = cg.tolist()
    spec.stat.extent = float(2 * size)
    spec.visual.global_.offwidth = 1920
    spec.visual.global_.offheight = 1080

    spec.worldbody.add_light(name="key", pos=(cg + [2 * size, -2 * size, 4 * size]).tolist(),
                             dir=[-0.4, 0.4, -0.8], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3 * size, 3 * size, 0.01],
                            pos=[cg[0], cg[1], float(min(np.array([m.position for m in system.mounts])[:, 2]) - 0.05 * size)],
                            rgba=[0.92, 0.92, 0.9, 1], group=2)

    body = spec.worldbody.add_body(name="engine", pos=cg.tolist())
    body.add_freejoint(name="engine_free")
    i = system.body.inertia_array
    body.explicitinertial = True
    body.mass = system.body.mass
    body.ipos = [0.0, 0.0, 0.0]
    body.iquat = [1.0, 0.0, 0.0, 0.0]
    body.fullinertia = [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]

    radius = 0.004 * size
    for k, (a, b) in enumerate(wire.segments):
        body.add_geom(name=f"wire{k}", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[radius, 0, 0],
                      fromto=np.concatenate([wire.points[a], wire.points[b]]).tolist(),
                      rgba=[0.15, 0.25, 0.45, 1], group=_GROUP_ENGINE)
    body.add_site(name="cg", pos=[0, 0, 0], size=[0.02 * size] * 3, rgba=[0.9, 0.1, 0.1, 1],
                  group=_GROUP_ENGINE, type=mujoco.mjtGeom.mjGEOM_SPHERE)

    axes = mount_axes(system)
    offsets = system.mount_offsets()
    preload = gravity if preload is None else preload
    tension = _static_tensions(system, rate_scale) if (preload and mounts == "tendon") else None
    for mi, (mount, off, ax) in enumerate(zip(system.mounts, offsets, axes)):
        name = mount.name
        body.add_site(name=f"{name}_site", pos=off.tolist())
        # visual mount block at the mount point, along its compression axis
        body.add_geom(name=f"{name}_block", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.03 * size, 0.02 * size, 0.02 * size],
                      pos=off.tolist(), quat=_quat_from_matrix(ax.T).tolist(), rgba=[0.2, 0.2, 0.2, 1],
                      group=_GROUP_MOUNT)
        if mounts == "tendon":
            for j, axis_name in enumerate(AXIS_NAMES):
                anchor = np.array(mount.position) - ANCHOR_LENGTH * ax[j]
                spec.worldbody.add_site(name=f"{name}_{axis_name}_anchor", pos=anchor.tolist())
                k = mount.rates[j] * rate_scale
                rest = ANCHOR_LENGTH
                if tension is not None and k > 0:
                    rest = ANCHOR_LENGTH - tension[mi, j] / k
                t = spec.add_tendon(name=f"{name}_{axis_name}", stiffness=[k, 0, 0],
                                    damping=[mount.viscous[j] if damping else 0.0, 0, 0],
                                    springlength=[rest, rest], width=0.002 * size, rgba=[0.8, 0.5, 0.1, 1])
                t.wrap_site(f"{name}_{axis_name}_anchor")
                t.wrap_site(f"{name}_site")
        else:
            spec.worldbody.add_site(name=f"{name}_ground", pos=list(mount.position))
            eq = spec.add_equality(name=f"{name}_connect", type=mujoco.mjtEq.mjEQ_CONNECT,
                                   objtype=mujoco.mjtObj.mjOBJ_SITE, name1=f"{name}_site", name2=f"{name}_ground")
            eq.solimp = [WELD_IMPEDANCE, WELD_IMPEDANCE, 0.001, 0.5, 2]
            eq.solref = [-1.0, -0.0]  # set by _map_weld once A_hat is known
    if mounts == "weld":
        _map_weld(spec, system, rate_scale, damping)
    return spec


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
    """(n, 3) N: the P, Q, R force components each mount carries in static
    equilibrium under gravity (model rates), as tendon tensions."""
    ratio = 1.0 / rate_scale
    st = properties.static_deflection(system, ratio=ratio)
    out = np.empty((system.n_mounts, 3))
    for i, m in enumerate(system.mounts):
        k3 = m.stiffness_tensor * rate_scale
        f = -k3 @ st.mounts[i]  # force on the engine
        # the tendon from the anchor (at -L d) pulls the engine toward -d when
        # stretched: force = -T d, so T = -(d . f)
        out[i] = -(m.rotation.T @ f)
    return out


#: The generated models kept in the repository's mjcf/ folder: file -> options.
SHIPPED_MODELS = {
    "v6-diesel-tendon.xml": {"mounts": "tendon"},
    "v6-diesel-tendon-gravity.xml": {"mounts": "tendon", "gravity": True},
    "v6-diesel-weld.xml": {"mounts": "weld"},
}


def shipped_model_xml(filename: str) -> str:
    """MJCF text of one of :data:`SHIPPED_MODELS` (the bundled V-6 example)."""
    from engsim.examples import example_path
    from engsim.io import read_geoeng, read_input
    system = read_input(example_path("v6-diesel"))
    spec = build_spec(system, geometry=read_geoeng(example_path("v6-diesel", "geometry")),
                      **SHIPPED_MODELS[filename])
    return to_xml(spec)


def _num(values) -> str:
    return " ".join(repr(float(v)) for v in np.atleast_1d(values))


def to_xml(spec: mujoco.MjSpec) -> str:
    """MJCF text of ``spec`` with full-precision numbers where engsim set them."""
    import xml.etree.ElementTree as ET
    root = ET.fromstring(spec.to_xml())
    sites = {si.name: si for si in spec.sites}
    bodies = {b.name: b for b in spec.bodies}
    tendons = {t.name: t for t in spec.tendons}
    for el in root.iter():
        name = el.get("name")
        if el.tag == "site" and name in sites:
            el.set("pos", _num(sites[name].pos))
        elif el.tag == "body" and name in bodies:
            b = bodies[name]
            el.set("pos", _num(b.pos))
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
        elif el.tag == "connect" and name:
            eq = spec.equality(name)
            el.set("solref", _num(eq.solref))
            el.set("solimp", _num(eq.solimp))
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


def _model_name(title: str) -> str:
    keep = "".join(c if c.isalnum() or c in "-_." else "_" for c in (title or "engine"))
    return f"engsim_{keep}"


def build_model(system: EngineSystem, *, extra_damping=None, **kwargs) -> mujoco.MjModel:
    """Compile :func:`build_spec`; a compile error names the mount element.

    ``extra_damping`` (6,), N*s/m and N*m*s/rad, is set as the free joint's
    per-DOF damping (linear in world axes, angular in body axes); it settles
    static runs quickly without changing the equilibrium.
    """
    spec = build_spec(system, **kwargs)
    try:
        model = spec.compile()
    except Exception as exc:  # mujoco raises ValueError with the element name
        raise ModelError(f"MuJoCo could not compile the model: {exc}", field="mjcf") from None
    if extra_damping is not None:
        model.dof_damping[:6] = np.asarray(extra_damping, float)
    return model

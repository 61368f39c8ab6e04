"""An existing MJCF file checked as it is: ``engsim verify INPUT --mjcf FILE``.

Users embed the engine in larger scenes and edit exported files; this tells them whether the file still
is the model.  The file must hold what ``engsim mjcf`` writes for the input (tendon backend), under its
names: one free body per rigid body (``<body>``, free joint ``<body>_free``), per mount ``M`` the site
``M_site`` on the carried body, and per mount axis with a rate the tendon ``M_compression`` /
``M_lateral`` / ``M_foreaft`` from its anchor ``M_<axis>_anchor``.  One missing is bad input (one line,
exit 2).  Anything else in the file (a floor, a car body, lights, another tendon or equality) is allowed,
listed in the report, and takes part in the dynamics, so a scene that changes the engine's dynamics fails,
which is the point; a scene element with degrees of freedom of its own cannot be compared with the
model's 6n and is bad input too.

How the checks use the file (:class:`FileModel`):

- the free-vibration, blind and damping runs and the linearization run on the file as it is, with its
  gravity switched off and the mount tendons' spring lengths set to their lengths at the reference pose
  (a file written with ``--gravity`` has them pre-stretched by the static mount forces, which only the
  statics check needs); the per-mode runs take the mount tendons' damping out, as engsim's own do;
- the statics check runs the file as it is, gravity included: its mounts are pre-stretched so that the
  reference pose (every body at its C.G.) is the static equilibrium, and MuJoCo's own equilibrium
  (settled, polished by Newton) must lie there.  A file without gravity has no statics to check: the
  check is listed as not verified, not failed;
- the file's timestep and integrator are used unless given (``timestep``, ``integrator``).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from engsim.errors import ModelError, OptionError
from engsim.model.system import EngineSystem
from engsim.sim.elements import AXIS_TAGS
from engsim.sim.spec import build_spec

__all__ = ["FileModel", "load_file_model", "INTEGRATOR_NAMES"]

#: MuJoCo's integrators by the names engsim's options use.
INTEGRATOR_NAMES = {
    int(mujoco.mjtIntegrator.mjINT_RK4): "RK4",
    int(mujoco.mjtIntegrator.mjINT_EULER): "Euler",
    int(mujoco.mjtIntegrator.mjINT_IMPLICIT): "implicit",
    int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST): "implicitfast",
}
_INTEGRATOR_ENUMS = {v: k for k, v in INTEGRATOR_NAMES.items()}

_OBJECTS = (("body", mujoco.mjtObj.mjOBJ_BODY, "nbody"), ("joint", mujoco.mjtObj.mjOBJ_JOINT, "njnt"),
            ("site", mujoco.mjtObj.mjOBJ_SITE, "nsite"), ("tendon", mujoco.mjtObj.mjOBJ_TENDON, "ntendon"),
            ("equality", mujoco.mjtObj.mjOBJ_EQUALITY, "neq"), ("actuator", mujoco.mjtObj.mjOBJ_ACTUATOR, "nu"),
            ("geom", mujoco.mjtObj.mjOBJ_GEOM, "ngeom"))


@dataclass(frozen=True)
class FileModel:
    """The file's model, compiled by the installed MuJoCo, in the forms the checks run.

    ``dynamic``: gravity off, mount spring lengths at the reference pose (the damped runs, the
    linearization); ``undamped``: the same without the mount tendons' damping (the per-mode runs);
    ``statics``: the file as it is (None when the file has no gravity).  ``extras``: the elements the
    generated model does not have, as ``"kind 'name'"`` (unnamed ones counted; geoms that collide with
    nothing only draw, and are left out).
    """

    path: str
    dynamic: object
    undamped: object
    statics: object
    timestep: float
    integrator: str
    gravity: tuple
    extras: tuple


def _names(model, obj, count) -> list:
    return [mujoco.mj_id2name(model, obj, i) for i in range(getattr(model, count))]


def required_names(system: EngineSystem) -> list:
    """``(kind, name, what)`` of every element ``engsim mjcf`` writes that the checks rely on."""
    out = []
    for b in system.all_bodies:
        out.append(("body", b.name, "one free body per rigid body, at its C.G."))
        out.append(("joint", f"{b.name}_free", "its free joint"))
    for m in system.mounts:
        out.append(("site", f"{m.name}_site", "the mount point on the body it carries"))
        for j, tag in enumerate(AXIS_TAGS):
            if m.rates[j] > 0:
                out.append(("tendon", f"{m.name}_{tag}", "one spring-damper tendon per mount axis"))
                out.append(("site", f"{m.name}_{tag}_anchor", "its anchor on the mount's base"))
    return out


def _compile(path: Path):
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except Exception as exc:  # mujoco raises ValueError with the element and line
        raise ModelError(f"{path}: MuJoCo could not compile it: {' '.join(str(exc).split())}", field="mjcf",
                         hint="give a file engsim mjcf wrote (or one that includes it)") from None


def load_file_model(system: EngineSystem, path, *, timestep: float | None = None,
                    integrator: str | None = None) -> FileModel:
    """Read and check ``path`` against ``system`` (module docstring).

    Raises
    ------
    ModelError
        The file is missing, does not compile, lacks an element engsim's checks rely on (naming it), or adds
        degrees of freedom of its own.
    """
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"{path}: no such MJCF file", field="mjcf", hint="give the path of the file to check")
    model = _compile(path)
    present = {kind: set(_names(model, obj, count)) for kind, obj, count in _OBJECTS}
    for kind, name, what in required_names(system):
        if name not in present[kind]:
            raise ModelError(f"{path}: no {kind} {name!r} ({what}, as engsim mjcf writes it)", field="mjcf",
                             hint="restore it, or write the file again with engsim mjcf")
    curve_pairs = [n for n in present["tendon"] if any(n.startswith(f"{m.name}_{t}_a") for m in system.mounts
                                                       for t in AXIS_TAGS)]
    if curve_pairs:
        raise ModelError(f"{path}: tendon {sorted(curve_pairs)[0]!r} is part of a curve model (tendon pairs); "
                         "an MJCF file is checked against the spring-damper tendons engsim mjcf writes without curves",
                         field="mjcf")
    for b in system.all_bodies:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{b.name}_free")
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b.name)
        if int(model.jnt_type[jid]) != int(mujoco.mjtJoint.mjJNT_FREE) or int(model.jnt_bodyid[jid]) != bid:
            raise ModelError(f"{path}: joint {b.name}_free must be the free joint of body {b.name!r}", field="mjcf")
    nb = system.n_bodies
    if model.njnt != nb or model.nv != 6 * nb:
        others = [n or f"#{i}" for i, n in enumerate(_names(model, mujoco.mjtObj.mjOBJ_JOINT, "njnt"))
                  if n not in {f"{b.name}_free" for b in system.all_bodies}]
        raise ModelError(f"{path}: the scene adds degrees of freedom of its own (joint {others[0]!r}; {model.nv} "
                         f"in all, the model has {6 * nb}): they cannot be compared with the model's", field="mjcf",
                         hint="check the engine's file alone, or fix the scene's other bodies to the world")
    joint_order = [f"{b.name}_free" for b in system.all_bodies]
    if _names(model, mujoco.mjtObj.mjOBJ_JOINT, "njnt") != joint_order:
        raise ModelError(f"{path}: the free joints must come in the model's body order ({', '.join(joint_order)})",
                         field="mjcf")

    # what the generated model has, and so what the file adds
    generated = build_spec(system, mounts="tendon", visual=True).compile()
    extras = []
    for kind, obj, count in _OBJECTS:
        mine = set(_names(generated, obj, count))
        names = _names(model, obj, count)
        if kind == "geom":  # a geom that collides with nothing only draws (every geom here is massless)
            keep = [i for i in range(model.ngeom) if model.geom_contype[i] or model.geom_conaffinity[i]]
            names = [names[i] for i in keep]
            mine = {n for i, n in enumerate(_names(generated, obj, count))
                    if generated.geom_contype[i] or generated.geom_conaffinity[i]}
        extras += [f"{kind} {n!r}" for n in names if n and n not in mine]
        unnamed = sum(1 for i, n in enumerate(names) if not n and not (kind == "body" and i == 0))
        mine_unnamed = 0 if kind == "geom" else sum(1 for i, n in enumerate(_names(generated, obj, count)) if not n
                                                    and not (kind == "body" and i == 0))
        if unnamed > mine_unnamed:
            extras.append(f"{unnamed - mine_unnamed} unnamed {kind}{'s' if unnamed - mine_unnamed > 1 else ''}")

    if integrator is not None and integrator not in _INTEGRATOR_ENUMS:
        raise OptionError(f"unknown integrator {integrator!r}; choose one of {', '.join(_INTEGRATOR_ENUMS)}")
    h = float(model.opt.timestep) if timestep is None else float(timestep)
    name = INTEGRATOR_NAMES.get(int(model.opt.integrator), None) if integrator is None else integrator
    if name is None:
        raise ModelError(f"{path}: its integrator ({int(model.opt.integrator)}) is not one engsim runs; give "
                         f"integrator=\"RK4\" (or one of {', '.join(list(_INTEGRATOR_ENUMS)[1:])})", field="mjcf")
    gravity = tuple(float(g) for g in model.opt.gravity)

    def variant(*, dynamics: bool, damping: bool):
        m = copy.deepcopy(model)
        m.opt.timestep = h
        m.opt.integrator = _INTEGRATOR_ENUMS[name]
        if dynamics:
            m.opt.gravity[:] = 0.0
            d = mujoco.MjData(m)
            for i, b in enumerate(system.all_bodies):  # the reference pose: every body at its C.G., unturned
                adr = int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{b.name}_free")])
                d.qpos[adr:adr + 7] = [*b.cg, 1.0, 0.0, 0.0, 0.0]
            mujoco.mj_forward(m, d)
            for kind, tname, _ in required_names(system):
                if kind == "tendon":
                    tid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, tname)
                    m.tendon_lengthspring[tid] = d.ten_length[tid]
                    if not damping:
                        m.tendon_damping[tid] = 0.0
            for mt in system.mounts:  # the rotational rates' site actuators (engsim.sim.spec): no preload about
                for tag in AXIS_TAGS:  # the reference pose, and no viscous term in the undamped runs
                    aid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{mt.name}_{tag}_rot")
                    if aid >= 0:
                        m.actuator_biasprm[aid, 0] = 0.0
                        if not damping:
                            m.actuator_biasprm[aid, 2] = 0.0
        return m

    statics = variant(dynamics=False, damping=True) if np.any(model.opt.gravity) else None
    return FileModel(path=str(path), dynamic=variant(dynamics=True, damping=True),
                     undamped=variant(dynamics=True, damping=False), statics=statics, timestep=h, integrator=name,
                     gravity=gravity, extras=tuple(extras))

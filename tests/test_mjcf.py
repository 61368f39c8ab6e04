"""The generated MuJoCo model: structure, mass/inertia, names, exported MJCF."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
from systems import SYSTEMS

from engsim.analysis import linear
from engsim.sim import spec as mjcf
from engsim.sim import rollout as simulate
from engsim.cli import main
from engsim.model.system import EngineSystem, Mount, RigidBody
from engsim.sim.verify import linearize

ROOT = Path(__file__).resolve().parents[1]


def _step_without_warnings(model, nstep=200):
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    for _ in range(nstep):
        mujoco.mj_step(model, data)
    counts = [int(w.number) for w in data.warning]
    assert not any(counts), counts
    return data


def _shipped():
    """The repository's generator script mjcf/generate.py, imported from its path (it is not a package)."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("mjcf_generate", ROOT / "mjcf" / "generate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


SHIPPED = _shipped()

#: Relative agreement of a shipped file with the model built from its example.  The file holds every number
#: engsim sets as repr (round-trip exact), so the two compile to the same doubles; 1e-12 leaves room only for
#: the last digits of the settled pose, which a MuJoCo release's solver may move by an ulp or two.
SHIPPED_RTOL = 1e-12

#: What a model means for engsim's checks: per object type the compiled arrays compared, by element name.
MODEL_FIELDS = {
    mujoco.mjtObj.mjOBJ_BODY: ("body_parentid", "body_mass", "body_inertia", "body_pos", "body_quat", "body_ipos",
                               "body_iquat"),
    mujoco.mjtObj.mjOBJ_JOINT: ("jnt_type", "jnt_bodyid", "jnt_pos", "jnt_axis", "jnt_stiffness"),
    mujoco.mjtObj.mjOBJ_SITE: ("site_bodyid", "site_pos", "site_quat"),
    mujoco.mjtObj.mjOBJ_TENDON: ("tendon_stiffness", "tendon_lengthspring", "tendon_damping", "tendon_num"),
    mujoco.mjtObj.mjOBJ_EQUALITY: ("eq_type", "eq_obj1id", "eq_obj2id", "eq_data", "eq_solref", "eq_solimp",
                                   "eq_active0"),
}
MODEL_OPTIONS = ("timestep", "gravity", "integrator", "density", "viscosity", "wind", "magnetic")


def _names(model, obj, n):
    return [mujoco.mj_id2name(model, obj, i) for i in range(n)]


def assert_same_model(got, want, rtol=SHIPPED_RTOL):
    """``got`` means the same model as ``want``: the same named bodies, joints, sites, tendons and equalities
    with the same compiled numbers (relative to each array's largest entry), the same DOF damping, the same
    tendon paths and the same physics options."""
    counts = {mujoco.mjtObj.mjOBJ_BODY: "nbody", mujoco.mjtObj.mjOBJ_JOINT: "njnt", mujoco.mjtObj.mjOBJ_SITE: "nsite",
              mujoco.mjtObj.mjOBJ_TENDON: "ntendon", mujoco.mjtObj.mjOBJ_EQUALITY: "neq"}

    def close(name, a, b):
        a, b = np.asarray(a, float), np.asarray(b, float)
        assert a.shape == b.shape, (name, a.shape, b.shape)
        scale = max(float(np.abs(b).max(initial=0.0)), 1e-300)
        err = float(np.abs(a - b).max(initial=0.0)) / scale
        assert err <= rtol, f"{name}: relative difference {err:.3e} > {rtol:g}"

    for obj, fields in MODEL_FIELDS.items():
        n = getattr(want, counts[obj])
        assert getattr(got, counts[obj]) == n, (counts[obj], getattr(got, counts[obj]), n)
        assert _names(got, obj, n) == _names(want, obj, n), obj
        for field in fields:
            close(field, getattr(got, field), getattr(want, field))
    close("dof_damping", got.dof_damping, want.dof_damping)
    close("qpos0", got.qpos0, want.qpos0)
    assert list(got.wrap_type) == list(want.wrap_type) and list(got.wrap_objid) == list(want.wrap_objid)
    for option in MODEL_OPTIONS:
        close(f"opt.{option}", getattr(got.opt, option), getattr(want.opt, option))
    assert got.opt.disableflags == want.opt.disableflags and got.opt.enableflags == want.opt.enableflags
    assert (got.nu, got.ngeom) == (want.nu, want.ngeom)


@pytest.mark.parametrize("filename", sorted(SHIPPED.SHIPPED_MODELS))
def test_shipped_models_are_their_examples_and_clean(filename):
    """Each file of mjcf/, compiled by the installed MuJoCo, is the model engsim builds from its example (by
    meaning: no comparison of XML text, which each MuJoCo release writes a little differently)."""
    path = ROOT / "mjcf" / filename
    model = mujoco.MjModel.from_xml_path(str(path))
    assert_same_model(model, SHIPPED.shipped_model_spec(filename).compile())  # stale: run `make mjcf-models`
    data = _step_without_warnings(model)
    # the start pose is an equilibrium (gravity off, or pre-stretched with gravity)
    assert np.abs(data.qvel).max() < 1e-9


def test_the_model_comparison_sees_each_kind_of_edit():
    """assert_same_model is not blind: a stiffness, a mass, a site, an inertia product, a damping, the timestep,
    each changed a little in a copy of a shipped model, is reported."""
    base = SHIPPED.shipped_model_spec("v6-diesel-tendon.xml").compile()
    edits = {
        "tendon_stiffness": lambda m: m.tendon_stiffness.__setitem__(0, m.tendon_stiffness[0] * (1 + 1e-9)),
        "body_mass": lambda m: m.body_mass.__setitem__(1, m.body_mass[1] * 1.01),
        "site_pos": lambda m: m.site_pos.__setitem__((1, 0), m.site_pos[1, 0] + 0.005),
        "body_iquat": lambda m: m.body_iquat.__setitem__((1, 1), -m.body_iquat[1, 1]),
        "tendon_damping": lambda m: m.tendon_damping.__setitem__(2, m.tendon_damping[2] * 1.1),
        "opt.timestep": lambda m: setattr(m.opt, "timestep", m.opt.timestep * 2),
    }
    for field, edit in edits.items():
        edited = SHIPPED.shipped_model_spec("v6-diesel-tendon.xml").compile()
        edit(edited)
        with pytest.raises(AssertionError, match=field.replace(".", r"\.")):
            assert_same_model(edited, base)
    assert_same_model(SHIPPED.shipped_model_spec("v6-diesel-tendon.xml").compile(), base)


def test_generator_script_writes_what_it_names(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(SHIPPED, "HERE", tmp_path)
    assert SHIPPED.main(["v6-diesel-weld.xml"]) == 0
    assert capsys.readouterr().out == "wrote mjcf/v6-diesel-weld.xml\n"
    assert_same_model(mujoco.MjModel.from_xml_path(str(tmp_path / "v6-diesel-weld.xml")),
                      SHIPPED.shipped_model_spec("v6-diesel-weld.xml").compile())
    assert SHIPPED.main(["nope.xml"]) == 2 and "unknown model 'nope.xml'" in capsys.readouterr().err


@pytest.mark.parametrize("name", sorted(SYSTEMS))
@pytest.mark.parametrize("mounts", mjcf.MOUNT_BACKENDS)
def test_every_system_compiles_and_steps(name, mounts):
    _step_without_warnings(mjcf.build_model(SYSTEMS[name](), mounts=mounts))


def test_mass_matrix_is_the_analytic_one(v6):
    # guards the fullinertia/ipos pitfall: the inertial frame must sit at the body origin (the C.G.)
    model = mjcf.build_model(v6)
    np.testing.assert_allclose(model.body_ipos[1], 0, atol=0)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    mq = np.zeros((6, 6))
    mujoco.mj_fullM(model, data, mq)
    np.testing.assert_allclose(mq, linear.mass_matrix(v6), rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(data.xipos[1], v6.body.cg, atol=1e-15)


def test_elements_are_named_after_mounts(v6):
    model = mjcf.build_model(v6)
    names = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_TENDON, i) for i in range(model.ntendon)}
    assert names == {f"mount{i}_{a}" for i in range(1, 5) for a in ("compression", "lateral", "foreaft")}
    weld = mjcf.build_model(v6, mounts="weld")
    assert {mujoco.mj_id2name(weld, mujoco.mjtObj.mjOBJ_EQUALITY, i) for i in range(weld.neq)} == {
        f"mount{i}_connect" for i in range(1, 5)}


def test_tendon_directions_are_the_mount_axes(v6):
    model = mjcf.build_model(v6)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    base = data.ten_length.copy()
    eps = 1e-7
    grad = np.empty((3, model.ntendon))
    for a in range(3):  # tendon length derivative w.r.t. the C.G. translation
        mujoco.mj_resetData(model, data)
        data.qpos[a] += eps
        mujoco.mj_forward(model, data)
        grad[a] = (data.ten_length - base) / eps
    for i, m in enumerate(v6.mounts):
        for j in range(3):  # the unit axis, anchor -> mount
            np.testing.assert_allclose(grad[:, 3 * i + j], m.rotation[:, j], atol=1e-6)


def test_exported_xml_equals_in_memory(v6, tmp_path):
    for mounts in mjcf.MOUNT_BACKENDS:
        out = tmp_path / f"{mounts}.xml"
        assert main(["mjcf", "--example", "v6-diesel", "-o", str(out), "--mounts", mounts]) == 0
        loaded = mujoco.MjModel.from_xml_path(str(out))
        m1, k1 = linearize(loaded, v6.body.cg)
        m0, k0 = linearize(mjcf.build_model(v6, mounts=mounts), v6.body.cg)
        np.testing.assert_allclose(m1, m0, rtol=0, atol=1e-12)
        np.testing.assert_allclose(k1, k0, rtol=1e-12, atol=1e-6)


def test_gravity_model_starts_in_static_equilibrium(v6):
    model = mjcf.build_model(v6, gravity=True)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert np.abs(data.qacc).max() < 1e-8  # vs g = 9.8 m/s^2


def test_weld_single_connect_at_cg_is_the_rate():
    """Closed form for the weld mapping: one isotropic mount at the C.G. of a
    body is a spring of the mount's rate: f = sqrt(k/m)/2pi for translation."""
    k, m = 2.0e5, 150.0
    s = EngineSystem(body=RigidBody(mass=m, inertia=np.diag([5.0, 6.0, 7.0])),
                     mounts=(Mount(position=(0, 0, 0), rates=(k, k, k)),))
    model = mjcf.build_model(s, mounts="weld")
    data = mujoco.MjData(model)
    x = np.zeros((1, 6))
    x[0, 0] = 1e-5
    mujoco.mj_setState(model, data, simulate.initial_states(model, (0, 0, 0), x)[0], simulate.STATE_SPEC)
    mujoco.mj_forward(model, data)
    assert data.qfrc_constraint[0] == pytest.approx(-k * 1e-5, rel=1e-9)


def test_bad_input_writes_no_model(tmp_path, capsys):
    bad = tmp_path / "BAD.2"
    bad.write_text((ROOT / "engsim/examples/v6-diesel/INPUT.2").read_text().replace("2711.66", "-5"))
    out = tmp_path / "m.xml"
    assert main(["mjcf", str(bad), "-o", str(out)]) == 2
    assert not out.exists()
    assert "weight must be positive" in capsys.readouterr().err


def test_rotation_conversions_round_trip():
    rng = np.random.default_rng(2)
    th = rng.normal(size=(20, 3))
    th *= rng.uniform(1e-9, 3.0, (20, 1)) / np.linalg.norm(th, axis=1, keepdims=True)  # |theta| < pi
    np.testing.assert_allclose(simulate.rotvec_from_quat(simulate.quat_from_rotvec(th)), th, atol=1e-14)
    r = simulate.quat_to_matrix(simulate.quat_from_rotvec(th))
    np.testing.assert_allclose(r @ th[..., None], th[..., None], atol=1e-13)  # the axis is fixed


def test_free_joint_angular_velocity_is_converted_from_body_axes(v6):
    model = mjcf.build_model(v6, damping=False)
    x0 = np.array([[0, 0, 0, 0.3, -0.2, 0.5]])  # a large rotation, so body != world axes
    w_world = np.array([[0, 0, 0, 0.01, 0.02, -0.03]])
    state = simulate.initial_states(model, v6.body.cg, x0, w_world)[0]
    qvel_body = state[8:14][3:]
    r = simulate.quat_to_matrix(state[4:8])
    np.testing.assert_allclose(r @ qvel_body, w_world[0, 3:], atol=1e-15)
    assert not np.allclose(qvel_body, w_world[0, 3:])
    np.testing.assert_allclose(simulate.dof_jacobian(state[4:8])[3:, 3:] @ qvel_body, w_world[0, 3:], atol=1e-15)


def test_shipped_cradle_model_is_the_analytic_two_body_system():
    import engsim
    system = engsim.read_input(engsim.example_path("v6-diesel-cradle"))
    model = mujoco.MjModel.from_xml_path(str(ROOT / "mjcf" / "v6-diesel-cradle-tendon.xml"))
    assert model.nbody == 3 and model.njnt == 2 and model.ntendon == 3 * system.n_mounts
    m, k = linearize(model, mjcf.reference_positions(system))
    np.testing.assert_allclose(m, linear.mass_matrix(system), rtol=0, atol=1e-12)
    k0 = linear.stiffness_matrix(system)
    assert np.linalg.norm(k - k0) / np.linalg.norm(k0) < 1e-8  # the full-precision export keeps K


def test_cli_mjcf_of_two_bodies_names_the_file(tmp_path, capsys):
    out = tmp_path / "cradle-weld.xml"
    assert main(["mjcf", "--example", "v6-diesel-cradle", "--mounts", "weld", "-o", str(out)]) == 0
    assert capsys.readouterr().err == f"wrote {out}\n"
    model = mujoco.MjModel.from_xml_path(str(out))
    assert model.neq == 10
    _step_without_warnings(model)


def test_impossible_inertia_is_a_model_error_naming_the_body():
    """MuJoCo refuses principal moments with A + B < C; engsim refuses them already in the model,
    saying which body and why (so no such model reaches build_spec)."""
    from engsim.errors import ModelError
    with pytest.raises(ModelError, match=r"body.inertia: principal moments .* break A \+ B >= C"):
        RigidBody(mass=10.0, inertia=np.diag([1.0, 1.0, 2.5]), name="engine")
    with pytest.raises(ModelError, match=r"cradle.inertia: principal moments .* break A \+ B >= C"):
        RigidBody(mass=10.0, inertia=np.diag([1.0, 1.0, 2.5]), name="cradle")

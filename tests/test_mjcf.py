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


@pytest.mark.parametrize("filename", sorted(mjcf.SHIPPED_MODELS))
def test_shipped_models_up_to_date_and_clean(filename):
    path = ROOT / "mjcf" / filename
    assert path.read_text() == mjcf.shipped_model_xml(filename), "stale: run `make mjcf-models`"
    model = mujoco.MjModel.from_xml_path(str(path))
    data = _step_without_warnings(model)
    # the start pose is an equilibrium (gravity off, or pre-stretched with gravity)
    assert np.abs(data.qvel).max() < 1e-9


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

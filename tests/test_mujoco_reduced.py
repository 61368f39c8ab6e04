"""MuJoCo cross-validation of bodies with fewer than six DOF and of rotational mount rates.

A reduced body is a MuJoCo body with slides and hinges (engsim.sim.spec.joint_names) and a completed inertia;
rotational rates are site actuators with a refsite (engsim.sim.spec._add_rotational).  Expected values come
from closed forms written here (the rotation block's sqrt(k_i / I_i) / (2 pi), the bushing's 6 x 6 stiffness,
the bounce-only body's sqrt(4 k / m) / (2 pi)) or from MuJoCo's own evaluation compared with a closed form.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from engsim.errors import ModelError  # noqa: E402
from engsim.model.system import EngineSystem, Mount, RigidBody  # noqa: E402
from engsim.sim import rollout  # noqa: E402
from engsim.sim import spec as mjcf  # noqa: E402
from engsim.sim.verify import linearize, verify  # noqa: E402
from engsim.versions import ROTATIONAL_MUJOCO, older_than  # noqa: E402

#: Rotational rates are site actuators with a refsite, which MuJoCo before 3.15 applies about another axis
#: (engsim.versions.ROTATIONAL_MUJOCO); there the MuJoCo side refuses them (tested below) and these are skipped.
NEEDS_ROTATIONAL_MUJOCO = pytest.mark.skipif(older_than("mujoco", ROTATIONAL_MUJOCO),
                                             reason=f"rotational rates in MuJoCo need mujoco >= {ROTATIONAL_MUJOCO}")


ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"

#: Compression along +Z, lateral along +Y (fore_aft = P x Q = -X).
AXES_Z = ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0))
#: MuJoCo's linearization (central differences, 1e-6 steps on 100 m tendons) against a closed form: the
#: verifier's own LINEAR_RTOL.
LINEAR_RTOL = 1e-6
#: A site actuator's force against the closed form at an exactly representable rotation: round-off only.
ACTUATOR_RTOL = 1e-12


def rot_block():
    """Translations held, three rotations free, principal axes along X, Y, Z; one mount at the C.G."""
    body = RigidBody(mass=20.0, inertia=np.diag([0.8, 1.1, 1.5]), cg=(0.1, 0.0, 0.4),
                     dofs=("THETAX", "THETAY", "THETAZ"))
    m = Mount(name="pivot", position=(0.1, 0.0, 0.4), rates=(1e5, 1e5, 1e5), axes=AXES_Z,
              rotational_rates=(400.0, 600.0, 900.0), rotational_viscous=(0.4, 0.5, 0.6))
    return EngineSystem(body=body, mounts=(m,))


def bushing():
    """Six DOF on one bushing off the C.G., translational and rotational rates, turned axes."""
    body = RigidBody(mass=15.0, inertia=((0.5, 0.02, 0.0), (0.02, 0.7, 0.01), (0.0, 0.01, 0.9)),
                     cg=(0.0, 0.0, 0.3))
    p = np.array([0.0, math.sin(0.3), math.cos(0.3)])
    q = np.array([math.cos(0.2), math.sin(0.2) * math.cos(0.3), -math.sin(0.2) * math.sin(0.3)])
    m = Mount(name="bush", position=(0.05, -0.03, 0.1), rates=(2e5, 1.2e5, 1.5e5), axes=(tuple(p), tuple(q)),
              viscous=(60.0, 40.0, 50.0), rotational_rates=(800.0, 1200.0, 1000.0),
              rotational_viscous=(0.5, 0.8, 0.6))
    return EngineSystem(body=body, mounts=(m,))


def bounce(m=400.0, k=30000.0, c=300.0):
    """A bounce-only body (a point mass: no inertia) on four identical corners."""
    body = RigidBody(mass=m, cg=(0.0, 0.0, 0.3), dofs=("Z",))
    mounts = [Mount(name=f"w{i}", position=(x, y, 0.0), rates=(k, 0.0, 0.0), viscous=(c, 0.0, 0.0), axes=AXES_Z)
              for i, (x, y) in enumerate([(1.3, 0.75), (1.3, -0.75), (-1.4, 0.75), (-1.4, -0.75)])]
    return EngineSystem(body=body, mounts=mounts)


def sprung(engine=False):
    """A 3-DOF sprung body (bounce, roll, pitch) on four 1-DOF wheels with tyre springs to ground; with
    ``engine``, a six-DOF engine on three mounts on it (one with rotational rates): 13 DOF."""
    corners = [(1.3, 0.75), (1.3, -0.75), (-1.4, 0.78), (-1.4, -0.78)]
    name = "body" if engine else "engine"
    body = RigidBody(mass=1100.0, inertia=np.diag([450.0, 1800.0, 0.0]), cg=(0.0, 0.0, 0.55),
                     dofs=("Z", "THETAX", "THETAY"), name=name)
    wheels = tuple(RigidBody(mass=40.0 + 3 * i, cg=(x, y, 0.3), dofs=("Z",), name=f"wheel{i}")
                   for i, (x, y) in enumerate(corners))
    mounts = []
    for i, (x, y) in enumerate(corners):
        mounts.append(Mount(name=f"susp{i}", position=(x, y, 0.45), rates=(2.5e4 + 1e3 * i, 0.0, 0.0),
                            viscous=(1500.0, 0.0, 0.0), axes=AXES_Z, between=(f"wheel{i}", name)))
        mounts.append(Mount(name=f"tyre{i}", position=(x, y, 0.0), rates=(2.0e5, 0.0, 0.0),
                            viscous=(100.0, 0.0, 0.0), axes=AXES_Z, between=("ground", f"wheel{i}")))
    if not engine:
        return EngineSystem(body=body, mounts=tuple(mounts), bodies=wheels)
    eng = RigidBody(mass=200.0, inertia=((8.0, 0.3, 0.5), (0.3, 10.0, 0.2), (0.5, 0.2, 7.0)), cg=(1.2, 0.0, 0.7))
    mounts += [Mount(name="em1", position=(1.4, 0.35, 0.6), rates=(2e5, 1e5, 1e5), viscous=(150.0, 80.0, 80.0),
                     angles_deg=(0.0, 20.0, 0.0), between=(name, "engine"), rotational_rates=(300.0, 200.0, 100.0),
                     rotational_viscous=(0.3, 0.2, 0.1)),
               Mount(name="em2", position=(1.4, -0.35, 0.6), rates=(2.2e5, 1e5, 1.1e5), viscous=(150.0, 80.0, 80.0),
                     between=(name, "engine")),
               Mount(name="em3", position=(0.9, 0.0, 0.5), rates=(1.5e5, 0.8e5, 1.2e5), viscous=(100.0, 60.0, 60.0),
                     between=(name, "engine"))]
    return EngineSystem(body=eng, mounts=tuple(mounts), bodies=(body,) + wheels)


def _skew(r):
    return np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])


def _mount_axes(p, q):
    p, q = np.asarray(p, float), np.asarray(q, float)
    return np.column_stack([p, q, np.cross(p, q)])


def _assert_passed(result):
    assert result.passed, result.failures
    assert result.linear.passed and result.blind.passed and result.static.passed and result.damping.passed


@NEEDS_ROTATIONAL_MUJOCO
def test_rotation_block_frequencies_and_verify():
    """dofs = the three rotations on one mount at the C.G.: f_i = sqrt(k_i / I_i) / (2 pi) about each axis (the
    mount's compression axis is Z, lateral Y, fore_aft -X), analytic and MuJoCo; verify passes."""
    system = rot_block()
    k_about_xyz = np.array([900.0, 600.0, 400.0])  # fore_aft (-X), lateral (Y), compression (Z)
    f = np.sort(np.sqrt(k_about_xyz / np.array([0.8, 1.1, 1.5])) / (2 * math.pi))
    result = verify(system)
    _assert_passed(result)
    analytic = np.array([m.analytic_hz for m in result.modes])
    assert np.all(np.abs(analytic / f - 1) < 1e-12)  # a diagonal 3 x 3 eigenproblem: round-off
    assert np.all(np.abs([m.continuous_rel_error for m in result.modes]) < 1e-6)
    model = mjcf.build_model(system, damping=False, visual=False)
    assert model.nv == 3 and [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(3)] == [
        "engine_THETAX", "engine_THETAY", "engine_THETAZ"]


@NEEDS_ROTATIONAL_MUJOCO
def test_bushing_off_the_cg_matches_its_closed_form_and_verifies():
    """The 6 x 6 stiffness of one bushing at r from the C.G., axes A = [P Q R]: K_t = A k A^T on the translation
    of the mount point (u = t + theta x r) and A k_r A^T on the rotation; MuJoCo's linearization equals it,
    and verify passes (with --frf's torque and a base input of the bushing)."""
    system = bushing()
    mount = system.mounts[0]
    a = _mount_axes(*mount.axes[:2])
    kt = a @ np.diag(mount.rates) @ a.T
    kr = a @ np.diag(mount.rotational_rates) @ a.T
    r = np.array(mount.position) - np.array(system.body.cg)
    t = np.hstack([np.eye(3), -_skew(r)])  # u = t - [r]x theta
    k = t.T @ kt @ t
    k[3:, 3:] += kr
    model = mjcf.build_model(system, damping=False, visual=False)
    _, k_mj = linearize(model, mjcf.reference_positions(system))
    assert np.linalg.norm(k_mj - k) / np.linalg.norm(k) < LINEAR_RTOL
    _assert_passed(verify(system, frf=True))
    result = verify(system, frf=True, frf_excitation="base:bush:lateral")
    _assert_passed(result)
    assert result.frf.passed and "base" in result.frf.excitation


def test_bounce_only_body_on_four_corners_verifies():
    """A point mass on four corners: one DOF at sqrt(4 k / m) / (2 pi); verify with a base input passes."""
    m, k = 400.0, 30000.0
    system = bounce(m, k)
    result = verify(system, frf=True, frf_excitation="base:w0")
    _assert_passed(result)
    assert len(result.modes) == 1
    assert abs(result.modes[0].analytic_hz / (math.sqrt(4 * k / m) / (2 * math.pi)) - 1) < 1e-12
    assert result.frf.passed


def test_sprung_body_on_four_wheels_verifies_with_a_road_input():
    """Seven DOF in MuJoCo's nv (3 + 4 x 1), mapped to the analytic order; every check, --frf with a road
    input under one tyre."""
    system = sprung()
    model = mjcf.build_model(system, damping=False, visual=False)
    assert model.nv == system.n_dof == 7
    assert [b.dofs for b in rollout.layout(model)] == [(2, 3, 4)] + [(2,)] * 4
    result = verify(system, frf=True, frf_excitation="base:tyre2")
    _assert_passed(result)
    assert result.frf.passed


def test_the_vehicle_example_verifies_with_a_road_input():
    """The bundled v6-diesel-vehicle (13 DOF; its wheel-hop pairs within the verifier's clusters): every check,
    --frf with a road input under the front-left tyre."""
    import engsim
    system = engsim.read_input(engsim.example_path("v6-diesel-vehicle"))
    assert system.n_dof == 13
    result = verify(system, frf=True, frf_excitation="base:tyre_fl")
    _assert_passed(result)
    assert result.frf.passed and len(result.clusters) >= 1


@pytest.mark.slow
def test_the_vehicle_example_verifies_with_the_idle_torque():
    import engsim
    _assert_passed(verify(engsim.read_input(engsim.example_path("v6-diesel-vehicle")), frf=True))


@NEEDS_ROTATIONAL_MUJOCO
@pytest.mark.slow
def test_engine_on_a_sprung_body_on_wheels_verifies():
    """13 DOF: a free engine (rotational rates on one mount) on a 3-DOF body on four 1-DOF wheels."""
    system = sprung(engine=True)
    assert system.n_dof == 13
    for excite in ("torque:crank", "base:tyre0"):
        _assert_passed(verify(system, frf=True, frf_excitation=excite))


@NEEDS_ROTATIONAL_MUJOCO
def test_site_actuator_moment_is_minus_k_theta_minus_c_theta_dot():
    """MuJoCo evaluates each rotational rate: at an imposed rotation theta about the body's X hinge (an exact
    rotation vector (theta, 0, 0)) the actuator forces are -k_j (A^T theta)_j, the hinge's generalized force
    x . A f; at the reference pose with a rotation rate w they are -c_j (A^T w)_j."""
    system = rot_block()
    mount = system.mounts[0]
    a = _mount_axes(*mount.axes[:2])
    kr, cr = np.array(mount.rotational_rates), np.array(mount.rotational_viscous)
    model = mjcf.build_model(system, damping=True, visual=False)
    data = mujoco.MjData(model)
    theta = np.array([0.02, 0.0, 0.0])
    data.qpos[:] = theta
    mujoco.mj_forward(model, data)
    f = -kr * (a.T @ theta)
    scale = np.abs(f).max()
    assert np.abs(data.actuator_force - f).max() < ACTUATOR_RTOL * scale
    assert abs(data.qfrc_actuator[0] - (a @ f)[0]) < ACTUATOR_RTOL * scale
    w = np.array([0.3, -0.2, 0.5])
    data.qpos[:] = 0
    data.qvel[:] = w
    mujoco.mj_forward(model, data)
    fd = -cr * (a.T @ w)
    assert np.abs(data.actuator_force - fd).max() < ACTUATOR_RTOL * np.abs(fd).max()
    assert np.abs(data.qfrc_actuator - a @ fd).max() < ACTUATOR_RTOL * np.abs(fd).max()


def test_generated_file_states_joints_and_completed_inertia(tmp_path):
    """engsim mjcf on a bounce-roll-pitch block: the comment names the joints and their order and the completed
    inertia (held moment = the free block's largest principal moment, 3 kg*m^2); MuJoCo compiles it with that
    inertia.  A point mass gets mass * (1 mm)^2."""
    out = tmp_path / "rb.xml"
    run = subprocess.run([sys.executable, "-m", "engsim", "mjcf", str(DATA / "reduced_block.toml"), "-o", str(out)],
                         capture_output=True, text=True, cwd=ROOT)
    assert run.returncode == 0, run.stderr
    text = out.read_text()
    assert "['engine_Z', 'engine_THETAX', 'engine_THETAY']" in text and "R = R_X R_Y" in text
    assert "inertia completed to [2, 0, 0, 0, 3, 0, 0, 0, 3] kg*m^2" in text
    model = mujoco.MjModel.from_xml_path(str(out))
    assert model.nv == 3
    assert sorted(model.body_inertia[1]) == pytest.approx([2.0, 3.0, 3.0], rel=1e-15)
    point = bounce()
    xml = mjcf.to_xml(mjcf.build_spec(point, visual=False))
    r = 400.0 * 1e-6
    assert f"diag({r:.6g}, {r:.6g}, {r:.6g}) kg*m^2 = mass * (1 mm)^2" in xml
    assert mujoco.MjModel.from_xml_string(xml).body_inertia[1] == pytest.approx([r] * 3, rel=1e-15)


def test_weld_backend_refuses_rotational_rates():
    with pytest.raises(ModelError) as err:
        mjcf.build_spec(bushing(), mounts="weld")
    assert "rotational rates" in str(err.value) and "weld" in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(ModelError):
        verify(bushing(), mounts="weld")


#: A transient run settled to velocities of 2e-10 against its equilibrium: the residual of the balance
#: (measured 5e-10 of the couple; the remaining motion's damper moments and the settling's tail).
SETTLED_RTOL = 1e-6


@NEEDS_ROTATIONAL_MUJOCO
def test_transient_reports_rotational_moments_that_balance_the_couple():
    """A couple T ramped onto the bushing and held (gravity off, heavy damping): at rest the mount transmits no
    force and its moment in the mount axes A balances the couple, A M = T; the peaks and the history CSV carry
    each axis's rotation and moment."""
    import dataclasses
    from engsim.model.event import Event, TimeTable
    from engsim.model.system import LoadCase
    from engsim.report.transient import history_csv
    from engsim.sim.transient import run_event
    b = bushing()
    m = dataclasses.replace(b.mounts[0], viscous=(3000.0, 2000.0, 2500.0), rotational_viscous=(30.0, 40.0, 30.0))
    system = dataclasses.replace(b, mounts=(m,), load_cases=(LoadCase(name="rest", gravity=False),))
    couple = np.array([3.0, -5.0, 4.0])
    torque = TimeTable(time=(0.0, 0.05, 0.1), value=((0, 0, 0), (0, 0, 0), tuple(couple)))
    r = run_event(system, Event(name="ramp", duration=2.0, timestep=1e-3, torque=torque, start_case="rest"))
    a = _mount_axes(*m.axes[:2])
    assert np.abs(a @ r.moment[-1, 0] - couple).max() < SETTLED_RTOL * np.abs(couple).max()
    assert np.abs(r.force[-1, 0]).max() < SETTLED_RTOL * np.abs(couple).max() / 0.1
    quantities = {p.quantity for p in r.peaks if p.name == "bush"}
    assert {"moment.compression", "moment.lateral", "moment.fore_aft", "rotation.fore_aft"} <= quantities
    header = history_csv(r).splitlines()[0].split(",")
    assert "bush.moment.lateral" in header and "bush.rotation.compression" in header
    import json
    from jsonschema import Draft202012Validator
    schema = json.loads((ROOT / "docs" / "schemas" / "transient.schema.json").read_text(encoding="utf-8"))
    doc = json.loads(json.dumps(r.to_dict()))
    peaks_schema = {**schema, "required": []}  # the peaks' items (the command adds the run's files)
    assert not list(Draft202012Validator(peaks_schema).iter_errors(doc))


#: RK4 at 1 ms against the quarter car integrated by scipy to 1e-11, through a bump: the stage runs evaluate
#: the base motion at every stage and split the steps at the bump's ends (engsim.sim.stages), so the error is
#: RK4's fourth-order one, about (w_n h)^4 / 120 ~ 4e-10 of the response at w_n = 15 rad/s (measured 3e-9,
#: with MuJoCo's geometric nonlinearity of the 10 mm bump on 100 m tendons); 1e-7 leaves a margin.
QUARTER_CAR_TRANSIENT_RTOL = 1e-7


def test_transient_bounce_only_body_over_a_bump_is_the_quarter_car():
    """The same bump under every corner of a bounce-only body: (m / 4) z'' = -k_s (z - u) - c (z' - u'), with the
    static rate k_s = k / ratio of the curve model, integrated here by scipy; and the held DOF stay 0."""
    import dataclasses
    from scipy.integrate import solve_ivp
    from engsim.model.event import BaseInput, Event, TimeTable
    from engsim.model.system import LoadCase
    from engsim.sim.transient import run_event
    m, k, c = 400.0, 30000.0, 300.0
    system = dataclasses.replace(bounce(m, k, c), load_cases=(LoadCase(name="rest", gravity=False),))
    ks = k / float(system.static_ratios()[0])
    height, length, speed, ts = 0.01, 2.0, 10.0, 0.05
    inputs = tuple(BaseInput(mount=mt.name, axis=0, height=height, length=length, speed=speed, start_time=ts)
                   for mt in system.mounts)
    zero = TimeTable(time=(0.0,), value=((0.0, 0.0, 0.0),))
    r = run_event(system, Event(name="bump", duration=0.6, timestep=1e-3, torque=zero, start_case="rest",
                                base_inputs=inputs))
    w = 2 * math.pi * speed / length
    t1 = ts + length / speed

    def road(t):
        on = ts <= t <= t1
        return (0.5 * height * (1 - math.cos(w * (t - ts))) if on else 0.0,
                0.5 * height * w * math.sin(w * (t - ts)) if on else 0.0)

    def rhs(t, y):
        u, du = road(t)
        return [y[1], (-ks * (y[0] - u) - c * (y[1] - du)) / (m / 4)]
    sol = solve_ivp(rhs, (0.0, r.time[-1]), [0.0, 0.0], t_eval=r.time, rtol=1e-11, atol=1e-14,
                    max_step=1e-3, method="DOP853")
    z = r.displacement[:, 2]
    assert np.abs(z - sol.y[0]).max() < QUARTER_CAR_TRANSIENT_RTOL * np.abs(sol.y[0]).max()
    assert np.all(r.displacement[:, [0, 1, 3, 4, 5]] == 0)


@NEEDS_ROTATIONAL_MUJOCO
def test_a_written_file_with_rotational_rates_verifies_as_a_file(tmp_path):
    """mjcf --gravity preloads the site actuators with the static moments (the reference pose is the file's
    equilibrium); verify --mjcf takes their preload and, in the per-mode runs, their damping out."""
    system = bushing()
    path = tmp_path / "bush.xml"
    path.write_text(mjcf.to_xml(mjcf.build_spec(system, gravity=True)))
    result = verify(system, mjcf=str(path))
    _assert_passed(result)
    assert result.static.verified


def test_weld_backend_refuses_reduced_bodies():
    """The weld rows' rates come from a free body's diagonal inverse inertia: a reduced body is refused."""
    with pytest.raises(ModelError) as err:
        verify(bounce(), mounts="weld")
    assert "fewer than six DOF" in str(err.value) and "weld" in str(err.value)


@pytest.mark.skipif(not older_than("mujoco", ROTATIONAL_MUJOCO), reason="runs on a mujoco older than the floor only")
def test_an_older_mujoco_refuses_rotational_rates_in_one_line():
    from engsim.errors import SimulationError
    with pytest.raises(SimulationError) as err:
        verify(rot_block())
    text = str(err.value)
    assert "rotational mount rates" in text and ROTATIONAL_MUJOCO in text and "\n" not in text

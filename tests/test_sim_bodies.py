"""The MuJoCo side for n rigid bodies: model structure, mass and stiffness,
statics, the full check on two bodies and on the cradle example."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

import engsim
from engsim.analysis import linear, properties
from engsim.model.orientation import mount_rotation
from engsim.model.system import EngineSystem, Mount, RigidBody
from engsim.sim import rollout as simulate
from engsim.sim import spec as mjcf
from engsim.sim import statics
from engsim.sim import verify as verify_mod
from engsim.sim.verify import LINEAR_RTOL, STATIC_RTOL, WELD_LINEAR_RTOL, VerifyOptions, linearize, verify


def _inertia(moments, angles_deg):
    r = mount_rotation(angles_deg)
    return r @ np.diag(moments) @ r.T


def two_body_system():
    """An engine on three inclined mounts on a cradle (skewed inertia both), the
    cradle on four inclined, damped mounts on ground."""
    engine = RigidBody(mass=180.0, inertia=_inertia([6.0, 9.0, 11.0], [25.0, -15.0, 40.0]), cg=(0.2, -0.1, 0.5))
    cradle = RigidBody(mass=45.0, inertia=_inertia([2.5, 4.0, 5.5], [5.0, 12.0, -20.0]), cg=(0.15, 0.0, 0.2),
                       name="cradle")
    on_cradle = ("cradle", "engine")
    on_ground = ("ground", "cradle")
    mounts = (
        Mount(position=(0.45, -0.35, 0.40), rates=(2.5e5, 8.0e4, 6.0e4), angles_deg=(0, -60, 0), viscous=(80, 60, 60),
              name="right", between=on_cradle),
        Mount(position=(0.00, 0.30, 0.45), rates=(1.8e5, 1.2e5, 5.0e4), angles_deg=(10, -50, 30), viscous=(60, 60, 40),
              name="left", between=on_cradle),
        Mount(position=(-0.25, -0.05, 0.30), rates=(3.0e5, 1.5e5, 1.0e5), angles_deg=(0, 20, 90),
              viscous=(120, 90, 90), name="rod", between=on_cradle),
        Mount(position=(0.55, -0.4, 0.15), rates=(4.0e5, 2.0e5, 3.0e5), angles_deg=(15, 0, 0), viscous=(150, 100, 100),
              name="c1", between=on_ground),
        Mount(position=(0.55, 0.4, 0.15), rates=(4.0e5, 2.0e5, 3.0e5), angles_deg=(-15, 0, 0), viscous=(150, 100, 100),
              name="c2", between=on_ground),
        Mount(position=(-0.3, -0.35, 0.25), rates=(3.0e5, 2.5e5, 2.0e5), angles_deg=(0, -20, 10),
              viscous=(150, 100, 100), name="c3", between=on_ground),
        Mount(position=(-0.3, 0.35, 0.25), rates=(3.0e5, 2.5e5, 2.0e5), angles_deg=(0, -20, -10),
              viscous=(150, 100, 100), name="c4", between=on_ground),
    )
    return EngineSystem(body=engine, bodies=(cradle,), mounts=mounts, title="two bodies")


def three_body_system():
    """The two-body system plus a bracket carried by the ENGINE (a base body that
    comes before its carried body) on three mounts, two of them rotated."""
    s = two_body_system()
    bracket = RigidBody(mass=6.0, inertia=_inertia([0.05, 0.08, 0.1], [30.0, 10.0, 0.0]), cg=(0.5, 0.1, 0.75),
                        name="bracket")
    extra = (Mount(position=(0.45, 0.05, 0.7), rates=(6e4, 3e4, 4e4), angles_deg=(0, 30, 45), name="b1",
                   between=("engine", "bracket")),
             Mount(position=(0.55, 0.15, 0.78), rates=(5e4, 5e4, 2e4), angles_deg=(20, 0, -30), name="b2",
                   between=("engine", "bracket")),
             Mount(position=(0.5, 0.2, 0.68), rates=(4e4, 4e4, 4e4), name="b3", between=("engine", "bracket")))
    return dataclasses.replace(s, bodies=s.bodies + (bracket,), mounts=s.mounts + extra, title="three bodies")


@pytest.fixture(scope="module")
def two():
    return two_body_system()


def _names(model, obj, n):
    return [mujoco.mj_id2name(model, obj, i) for i in range(n)]


def test_compiled_mass_matrix_is_the_analytic_12x12(two):
    model = mjcf.build_model(two)
    assert _names(model, mujoco.mjtObj.mjOBJ_BODY, model.nbody) == ["world", "engine", "cradle"]
    assert _names(model, mujoco.mjtObj.mjOBJ_JOINT, model.njnt) == ["engine_free", "cradle_free"]
    np.testing.assert_allclose(model.body_ipos[1:], 0, atol=0)  # the ipos pitfall, for every body
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.xipos[1:], [b.cg for b in two.all_bodies], atol=1e-15)
    mq = np.zeros((12, 12))
    mujoco.mj_fullM(model, data, mq)
    expected = np.zeros((12, 12))  # block diagonal, built here from the bodies (not by engsim)
    for i, b in enumerate(two.all_bodies):
        expected[6 * i:6 * i + 3, 6 * i:6 * i + 3] = b.mass * np.eye(3)
        expected[6 * i + 3:6 * i + 6, 6 * i + 3:6 * i + 6] = b.inertia_array
    np.testing.assert_allclose(mq, expected, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(linear.mass_matrix(two), expected, rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize("make", [two_body_system, three_body_system], ids=["two", "three"])
@pytest.mark.parametrize("mounts", mjcf.MOUNT_BACKENDS)
@pytest.mark.parametrize("gravity", [False, True])
def test_models_of_several_bodies_step_without_warnings(make, mounts, gravity):
    model = mjcf.build_model(make(), mounts=mounts, gravity=gravity)
    data = mujoco.MjData(model)
    for _ in range(200):
        mujoco.mj_step(model, data)
    assert not any(int(w.number) for w in data.warning)
    assert np.all(np.isfinite(data.qpos))


def test_sites_and_anchors_sit_on_the_right_bodies(two):
    model = mjcf.build_model(two)
    body_of_site = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SITE, i):
                    mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, model.site_bodyid[i]) for i in range(model.nsite)}
    for m in two.mounts:
        assert body_of_site[f"{m.name}_site"] == m.carried
        for axis in mjcf.AXIS_NAMES:
            assert body_of_site[f"{m.name}_{axis}_anchor"] == ("world" if m.base == "ground" else m.base)
    geoms = set(_names(model, mujoco.mjtObj.mjOBJ_GEOM, model.ngeom))
    assert {"cradle_box", "cradle_wire0", "wire0"} <= geoms  # the engine keeps its wireframe names
    tendons = set(_names(model, mujoco.mjtObj.mjOBJ_TENDON, model.ntendon))
    assert tendons == {f"{m.name}_{a}" for m in two.mounts for a in mjcf.AXIS_NAMES}
    weld = mjcf.build_model(two, mounts="weld")
    assert set(_names(weld, mujoco.mjtObj.mjOBJ_EQUALITY, weld.neq)) == {f"{m.name}_connect" for m in two.mounts}
    weld_sites = set(_names(weld, mujoco.mjtObj.mjOBJ_SITE, weld.nsite))
    assert {"left_base", "c1_ground"} <= weld_sites


def test_tendon_length_gradients_are_the_axes_of_the_relative_motion(two):
    """A tendon's length changes by d . u: +d for the carried body's translation,
    -d for the base body's, and nothing for a base rotation about the mount point."""
    model = mjcf.build_model(two)
    data = mujoco.MjData(model)
    cg = mjcf.reference_positions(two)

    def lengths(x):
        mujoco.mj_setState(model, data, simulate.initial_states(model, cg, x[None])[0], simulate.STATE_SPEC)
        mujoco.mj_forward(model, data)
        return data.ten_length.copy()

    eps = 1e-7
    base = lengths(np.zeros(12))
    for a in range(3):
        for body in (0, 1):
            x = np.zeros(12)
            x[6 * body + a] = eps
            grad = (lengths(x) - base) / eps
            for i, m in enumerate(two.mounts):
                sign = 1.0 if two.body_index(m.carried) == body else (-1.0 if two.body_index(m.base) == body else 0.0)
                np.testing.assert_allclose(grad[3 * i:3 * i + 3], sign * m.rotation[a, :], atol=1e-6)


def test_tendon_anchors_turn_with_the_base_body(two):
    model = mjcf.build_model(two)
    data = mujoco.MjData(model)
    cg = mjcf.reference_positions(two)
    theta = np.array([0.02, -0.01, 0.03])
    x = np.zeros(12)
    x[9:12] = theta  # rotate the cradle
    mujoco.mj_setState(model, data, simulate.initial_states(model, cg, x[None])[0], simulate.STATE_SPEC)
    mujoco.mj_kinematics(model, data)
    r = simulate.quat_to_matrix(simulate.quat_from_rotvec(theta))
    for m in two.mounts:
        ref = np.zeros(3) if m.base == "ground" else np.array(two.get_body(m.base).cg)
        rb = r if m.base == "cradle" else np.eye(3)
        for j, axis in enumerate(mjcf.AXIS_NAMES):
            sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{m.name}_{axis}_anchor")
            local = np.array(m.position) - mjcf.ANCHOR_LENGTH * m.rotation[:, j] - ref
            np.testing.assert_allclose(data.site_xpos[sid], ref + rb @ local, atol=1e-12)


@pytest.mark.parametrize("make", [two_body_system, three_body_system], ids=["two", "three"])
def test_linearized_stiffness_equals_analytic(make):
    s = make()
    m_mj, k_mj = linearize(mjcf.build_model(s, damping=False), mjcf.reference_positions(s))
    k = linear.stiffness_matrix(s)
    assert k_mj.shape == (s.n_dof, s.n_dof)
    assert np.linalg.norm(m_mj - linear.mass_matrix(s)) / np.linalg.norm(linear.mass_matrix(s)) <= LINEAR_RTOL
    assert np.linalg.norm(k_mj - k) / np.linalg.norm(k) <= LINEAR_RTOL
    # the coupling blocks between bodies are there and right (not a block-diagonal accident)
    assert np.abs(k[:6, 6:12]).max() > 1e4
    np.testing.assert_allclose(k_mj[:6, 6:12], k[:6, 6:12], atol=LINEAR_RTOL * np.abs(k).max())


def test_weld_backend_two_bodies_is_its_isotropic_reference(two):
    m_mj, k_mj = linearize(mjcf.build_model(two, mounts="weld", damping=False), mjcf.reference_positions(two))
    k_iso = linear.stiffness_matrix(verify_mod.isotropic_equivalent(two))
    assert np.linalg.norm(k_mj - k_iso) / np.linalg.norm(k_iso) <= WELD_LINEAR_RTOL


def test_gravity_model_starts_in_static_equilibrium(two):
    model = mjcf.build_model(two, gravity=True)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert np.abs(data.qacc).max() < 1e-7  # vs g = 9.8 m/s^2


def test_rollout_state_conversions_per_body(two):
    """Analytic DOF -> qpos/qvel -> analytic DOF for each body, with body-axes angular velocity."""
    model = mjcf.build_model(two, damping=False)
    cg = mjcf.reference_positions(two)
    rng = np.random.default_rng(4)
    x = rng.normal(size=(3, 12)) * 0.2
    v = rng.normal(size=(3, 12))
    state = simulate.initial_states(model, cg, x, v)
    _, iq, iv = 0, 1, 1 + model.nq
    qpos, qvel = state[:, iq:iq + model.nq], state[:, iv:iv + model.nv]
    for b in range(2):  # the cradle's angular velocity is stored in ITS body axes
        r = simulate.quat_to_matrix(qpos[:, 7 * b + 3:7 * b + 7])
        np.testing.assert_allclose(np.einsum("bij,bj->bi", r, qvel[:, 6 * b + 3:6 * b + 6]), v[:, 6 * b + 3:6 * b + 6],
                                   atol=1e-14)
    x2, v2 = simulate.analytic_state(model, cg, qpos, qvel)
    np.testing.assert_allclose(x2, x, atol=1e-14)
    np.testing.assert_allclose(v2, v, atol=1e-14)
    with pytest.raises(engsim.errors.OptionError, match="12 DOF"):
        simulate.initial_states(model, cg, np.zeros((1, 6)))


def _exact_static(system, ratio):
    """Exact equilibrium of the analytic mount model under gravity, in Python
    (no MuJoCo, no truncation): each mount's force ``-R_b K R_b^T Delta`` acts on
    the carried body at its attachment point and back on the base along the
    same line (``Delta``: the carried point's position minus the base's copy of
    it).  Quasi-Newton with the linear stiffness as the Jacobian."""
    from scipy.spatial.transform import Rotation
    bodies = system.all_bodies
    cg = np.array([b.cg for b in bodies])

    def residual(x):
        x = x.reshape(-1, 6)
        rot = [Rotation.from_rotvec(xi[3:]).as_matrix() for xi in x]
        q = np.zeros_like(x)
        q[:, 2] = [-b.mass * system.gravity for b in bodies]
        for m in system.mounts:
            bi, ci = system.body_index(m.base), system.body_index(m.carried)
            p = np.array(m.position)
            s = cg[ci] + x[ci, :3] + rot[ci] @ (p - cg[ci])
            a, rb = (p, np.eye(3)) if bi < 0 else (cg[bi] + x[bi, :3] + rot[bi] @ (p - cg[bi]), rot[bi])
            f = -rb @ (m.stiffness_tensor / ratio) @ rb.T @ (s - a)
            q[ci, :3] += f
            q[ci, 3:] += np.cross(s - cg[ci] - x[ci, :3], f)
            if bi >= 0:
                q[bi, :3] -= f
                q[bi, 3:] -= np.cross(s - cg[bi] - x[bi, :3], f)
        return q.ravel()

    k = linear.stiffness_matrix(system, ratio=ratio)
    x = np.zeros(system.n_dof)
    for _ in range(60):
        x = x + np.linalg.solve(k, residual(x))
    assert np.abs(residual(x)).max() < 1e-9 * system.total_mass * system.gravity
    return x


#: The statics check's analytic reference (engsim static's Newton solver) against the exact equilibrium
#: written here independently: both solve the same equations to round-off (measured 2e-14).
NEWTON_MATCH = 1e-12


def _errors(a, b):
    a, b = np.reshape(a, (-1, 6)), np.reshape(b, (-1, 6))
    return np.array([[np.linalg.norm(p[:3] - q[:3]) / np.linalg.norm(q[:3]),
                      np.linalg.norm(p[3:] - q[3:]) / np.linalg.norm(q[3:])] for p, q in zip(a, b)])


def test_statics_of_both_bodies_against_an_exact_nonlinear_solution(two):
    ratio = 1.4
    res = statics.static_check(two, engsim.solve(two, ratio=ratio), ratio,
                               dict(mounts="tendon", timestep=1e-3, integrator="RK4", geometry=None), None)
    assert res.passed and [b.name for b in res.bodies] == ["engine", "cradle"]
    exact = _exact_static(two, ratio)
    # the check's reference is the exact finite-rotation equilibrium, for both bodies
    assert _errors(np.concatenate([b.analytic for b in res.bodies]), exact).max() <= NEWTON_MATCH
    # MuJoCo's polished equilibrium is within the check's tolerance of it (measured 8e-9)
    assert _errors(np.concatenate([b.mujoco for b in res.bodies]), exact).max() <= STATIC_RTOL
    assert max(max(b.translation_rel_error, b.rotation_rel_error) for b in res.bodies) <= STATIC_RTOL
    # ENGSIM's linear deflection (reported, not judged) is far from it: the preload's geometric stiffness and
    # the finite rotation it leaves out
    lin = properties.static_deflection(two, ratio=ratio).x
    assert _errors(lin, exact).max() > 1e3 * STATIC_RTOL
    assert np.allclose(np.concatenate([b.linear for b in res.bodies]), lin, rtol=0, atol=1e-15)


def _rk4_frequency_error(f_hz, h):
    """RK4's relative frequency error on an undamped mode: one step turns the
    phase by arg R(i y), R(q) = 1 + q + q^2/2 + q^3/6 + q^4/24, y = omega h
    (about -y^4 / 120)."""
    y = 2 * np.pi * f_hz * h
    return float(np.angle(1 + 1j * y - y ** 2 / 2 - 1j * y ** 3 / 6 + y ** 4 / 24) / y - 1)


#: The per-mode runs' frequency error is RK4's own (closed form above) within
#: the sine fit and the 0.1 mm/mrad runs' nonlinearity (measured <= 2e-7).
RK4_MATCH = 2e-6


@pytest.fixture(scope="module")
def two_verified(two):
    # fixed 2 s runs (the runs are otherwise sized for the 1e-3 tolerance, their fits bounded at 1e-4): the
    # fits then resolve RK4's own frequency error to RK4_MATCH
    return verify(two, duration=2.0)


@pytest.mark.slow  # the fixture's fixed 2 s runs: about 12 s on the 2-core machine
def test_verify_passes_for_two_bodies(two, two_verified):
    r = two_verified
    assert r.passed, r.failures
    assert len(r.modes) == 12 and r.dof_names == two.dof_names
    assert r.linear.stiffness_rel_error <= LINEAR_RTOL
    for m in r.modes:
        # the simulated frequency is the analytic one up to RK4's own error (closed form), for all 12 modes
        # against the continuous-time frequency the error is RK4's own (closed form here); the judged error, against
        # the analytic mode as RK4 makes it, is what is left
        assert abs(m.continuous_rel_error - _rk4_frequency_error(m.analytic_hz, 1e-3)) <= RK4_MATCH, m
        assert abs(m.rel_error) <= RK4_MATCH, m
        assert abs(m.blind_rel_error) <= 1e-4 and m.mac >= 0.999
    assert {m.dominant_dof.split(".")[0] for m in r.modes} == {"engine", "cradle"}
    d = r.to_dict()
    assert set(d["static"]["bodies"]) == {"engine", "cradle"} and d["dof_names"][6] == "cradle.X"
    assert len(d["damping"]["integrator_zeta"]) == 12 and d["modes"][11]["dominant_dof"].startswith("cradle.")
    assert max(r.damping.integrator_rel_error) <= 1e-4


@pytest.mark.slow  # shares the slow fixture above
def test_table_of_two_bodies(two_verified):
    from engsim.report.verify import format_table
    text = format_table(two_verified)
    assert "2 bodies (engine, cradle), 12 DOF" in text and "largest KE share" in text
    rows = [line for line in text.splitlines() if line[:4].strip().isdigit() and "pass" in line and "cradle." in line]
    assert len(rows) >= 5  # the cradle's modes are in the table, named by their dominant DOF
    assert "[cradle]" in text and text.rstrip().endswith("PASSED")


def test_a_5_percent_stiffer_mount_between_bodies_fails(two, monkeypatch):
    """The check can fail: MuJoCo is given a model whose mount 'left' (engine on
    cradle) is 5 % stiffer than the analytic system's."""
    wrong = dataclasses.replace(two, mounts=tuple(
        dataclasses.replace(m, rates=tuple(1.05 * r for r in m.rates)) if m.name == "left" else m for m in two.mounts))
    build = mjcf.build_model
    monkeypatch.setattr(verify_mod.mjcf, "build_model", lambda system, **kw: build(wrong, **kw))
    r = verify(two)
    assert not r.passed
    assert r.linear.stiffness_rel_error > 100 * LINEAR_RTOL
    assert "linearized M/K differ from the analytic model" in r.failures
    assert any(f.startswith("mode") for f in r.failures)
    assert not r.static.passed


def test_forced_response_check_for_two_bodies(two):
    """Harmonic MuJoCo runs of the two-body system (torque on the engine) vs the analytic FRF."""
    r = verify_mod.frf_check(two)
    assert r.passed, r
    assert len(r.points) == 3 and all(p.dof.startswith(("engine.", "cradle.")) for p in r.points)
    for p in r.points:
        assert abs(p.amplitude_rel_error) <= verify_mod.FRF_AMPLITUDE_RTOL
        assert abs(p.phase_error_deg) <= verify_mod.FRF_PHASE_TOL_DEG
    assert r.to_dict()["points"][0]["frequency_hz"] == r.points[0].frequency_hz


def test_verify_options_are_a_frozen_validated_dataclass(two):
    opt = VerifyOptions(mounts="weld", rtol=2e-3)
    with pytest.raises(dataclasses.FrozenInstanceError):
        opt.rtol = 1.0
    assert VerifyOptions.of(opt, timestep=5e-4) == VerifyOptions(mounts="weld", rtol=2e-3, timestep=5e-4)
    for kw, pattern in [(dict(mounts="rubber"), "unknown mount backend"), (dict(rtol=0), "rtol"),
                        (dict(integrator="leapfrog"), "unknown integrator"), (dict(threads=1.5), "threads"),
                        (dict(frf=True, mounts="weld"), "tendon backend")]:
        with pytest.raises(engsim.errors.OptionError, match=pattern):
            VerifyOptions(**kw)
    with pytest.raises(engsim.errors.OptionError, match="unknown verify option colour"):
        verify(two, colour="red")


def test_verify_reports_progress(monkeypatch):
    calls = []
    s = engsim.read_input(engsim.example_path("v6-diesel"))
    r = verify(s, progress=lambda done, total, stage: calls.append((done, total, stage)))
    assert r.passed
    # linearized model, the runs of each of the 6 modes, the blind run and statics, the fits, done
    assert [c[0] for c in calls] == list(range(10)) and calls[-1] == (9, 9, "done")
    assert calls[0][2] == "linearized model" and calls[1][2] == "mode 1 of 6: free vibration, sweep and damping runs"
    assert calls[7][2] == "blind run and statics" and calls[8][2] == "fits"


def test_cradle_example_verifies():
    from engsim.testing import assert_cross_validated
    r = assert_cross_validated(engsim.example_path("v6-diesel-cradle"))  # a path, as users call it
    assert len(r.modes) == 12 and r.static.bodies[1].name == "cradle"
    for m in r.modes:  # the runs are sized so that the fits' error is within MEASUREMENT_SHARE of rtol
        assert abs(m.continuous_rel_error - _rk4_frequency_error(m.analytic_hz, 1e-3)) <= \
            verify_mod.MEASUREMENT_SHARE * 1e-3, m
        assert abs(m.integrator_hz / m.analytic_hz - 1 - _rk4_frequency_error(m.analytic_hz, 1e-3)) <= 1e-12, m
    assert max(b.translation_rel_error for b in r.static.bodies) <= STATIC_RTOL


def test_verify_passes_for_three_bodies():
    """18 DOF, and a mount whose base (the engine) comes before the body it carries (the bracket)."""
    r = verify(three_body_system())
    assert r.passed, r.failures
    assert len(r.modes) == 18 and [b.name for b in r.static.bodies] == ["engine", "cradle", "bracket"]
    for m in r.modes:  # RK4's own error, within what the runs are sized to resolve at rtol = 1e-3
        assert abs(m.continuous_rel_error - _rk4_frequency_error(m.analytic_hz, 1e-3)) <= \
            verify_mod.MEASUREMENT_SHARE * 1e-3, m
        assert abs(m.integrator_hz / m.analytic_hz - 1 - _rk4_frequency_error(m.analytic_hz, 1e-3)) <= 1e-12, m

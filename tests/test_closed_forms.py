"""Closed-form and invariance checks that do not come from the thesis."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import symmetric_system

import engsim
from systems import random_inertia
from engsim.analysis import kernel, linear
from engsim.errors import ModelError
from engsim.model.system import EngineSystem, Mount, RigidBody
from engsim.model.orientation import angles_from_rotation, mount_rotation
from engsim.analysis.properties import kinetic_energy_percent, torque_roll_axis

#: double-precision eigen-solutions of well-conditioned 6x6 problems agree
#: with closed forms to ~1e-13 relative; 1e-10 leaves room for conditioning.
EIG_RTOL = 1e-10


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q @ np.diag(np.sign(np.diag(r)))
    return q if np.linalg.det(q) > 0 else -q


def random_system(rng, n=5):
    inertia = random_inertia(rng, 5.0)
    mounts = [Mount(position=rng.uniform(-0.4, 0.4, 3) + (1.0, 0.0, 0.5), rates=rng.uniform(5e4, 4e5, 3),
                    angles_deg=rng.uniform(-180, 180, 3), viscous=rng.uniform(0, 200, 3),
                    structural=rng.uniform(0, 3e4, 3), name=f"m{i}") for i in range(n)]
    return EngineSystem(body=RigidBody(mass=rng.uniform(100, 300), inertia=inertia, cg=(1.0, 0.0, 0.5)),
                        mounts=tuple(mounts))


def test_single_mount_at_cg_translational_frequencies():
    k = np.array([3.0e5, 1.0e5, 2.0e5])
    m = 150.0
    s = EngineSystem(body=RigidBody(mass=m, inertia=np.diag([5.0, 6.0, 7.0])),
                     mounts=(Mount(position=(0, 0, 0), rates=k, angles_deg=(10, -30, 50)),))
    batch = kernel.solve_batch(kernel.SystemArrays.from_system(s))
    freq = batch.frequencies_hz
    assert not batch.ok[0] and "singular" in batch.error[0]
    # three rotations are free (zero frequency); the translations give sqrt(k/m)/2pi
    np.testing.assert_allclose(freq[0, :3], 0, atol=1e-6)
    np.testing.assert_allclose(freq[0, 3:], np.sort(np.sqrt(k / m) / (2 * np.pi)), rtol=EIG_RTOL)
    with pytest.raises(ModelError, match="singular"):
        engsim.solve(s)


def test_symmetric_body_decouples_bounce_and_yaw():
    kp, kq, kr = 2.0e5, 5.0e4, 6.0e4
    hx, hy, m, izz = 0.3, 0.2, 200.0, 12.0
    # compression along Z: rotate P (X) onto Z by -90 deg about Y
    s = symmetric_system(k=(kp, kq, kr), half=(hx, hy), mass=m, inertia=(10.0, 8.0, izz), angles=(0, -90, 0))
    sol = engsim.solve(s)
    f_bounce = np.sqrt(4 * kp / m) / (2 * np.pi)
    # Q stays along Y, R = P x Q ends up along X after the rotation
    kx, ky = kr, kq
    f_yaw = np.sqrt(4 * (kx * hy ** 2 + ky * hx ** 2) / izz) / (2 * np.pi)
    shapes = sol.shapes("largest")
    for f, dof in ((f_bounce, 2), (f_yaw, 5)):
        j = int(np.argmin(np.abs(sol.frequencies_hz - f)))
        assert sol.frequencies_hz[j] == pytest.approx(f, rel=EIG_RTOL)
        expected = np.zeros(6)
        expected[dof] = 1
        np.testing.assert_allclose(shapes[:, j], expected, atol=1e-12)


def test_ke_fractions_sum_to_100(v6_solution):
    np.testing.assert_allclose(v6_solution.kinetic_energy_percent.sum(axis=1), 100, rtol=1e-12)
    rng = np.random.default_rng(1)
    for _ in range(5):
        sol = engsim.solve(random_system(rng))
        np.testing.assert_allclose(sol.kinetic_energy_percent.sum(axis=1), 100, rtol=1e-12)


def test_ke_of_pure_dof_mode_is_100_percent():
    sol = engsim.solve(symmetric_system(angles=(0, -90, 0)))
    j = int(np.argmax(np.abs(sol.shapes("largest")[2])))  # bounce mode
    assert sol.kinetic_energy_percent[j, 2] == pytest.approx(100, abs=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rigid_rotation_and_translation_leave_frequencies_unchanged(seed):
    rng = np.random.default_rng(seed)
    s = random_system(rng)
    q = random_rotation(rng)
    shift = rng.normal(size=3)
    cg = np.array(s.body.cg)

    def move(p):
        return q @ (np.asarray(p) - cg) + cg + shift

    mounts = tuple(Mount(position=move(m.position), rates=m.rates,
                         angles_deg=angles_from_rotation(q @ m.rotation), name=m.name) for m in s.mounts)
    body = RigidBody(mass=s.body.mass, inertia=q @ s.body.inertia_array @ q.T, cg=cg + shift)
    moved = EngineSystem(body=body, mounts=mounts)
    np.testing.assert_allclose(engsim.solve(moved).frequencies_hz, engsim.solve(s).frequencies_hz, rtol=EIG_RTOL)


def test_angles_from_rotation_inverts_mount_rotation():
    rng = np.random.default_rng(3)
    ang = np.column_stack([rng.uniform(-180, 180, 50), rng.uniform(-89, 89, 50), rng.uniform(-180, 180, 50)])
    np.testing.assert_allclose(angles_from_rotation(mount_rotation(ang)), ang, atol=1e-9)


@pytest.mark.parametrize("a", [0.25, 2.0, 9.0])
def test_scaling_rates_scales_frequencies_by_sqrt(v6, v6_solution, a):
    scaled = EngineSystem(body=v6.body, mounts=tuple(
        Mount(position=m.position, rates=np.array(m.rates) * a, angles_deg=m.angles_deg, name=m.name)
        for m in v6.mounts))
    np.testing.assert_allclose(engsim.solve(scaled).frequencies_hz, np.sqrt(a) * v6_solution.frequencies_hz,
                               rtol=EIG_RTOL)


def test_permuting_mounts_changes_nothing(v6, v6_solution):
    perm = [2, 0, 3, 1]
    s = EngineSystem(body=v6.body, mounts=tuple(v6.mounts[i] for i in perm))
    sol = engsim.solve(s)
    np.testing.assert_allclose(sol.frequencies_hz, v6_solution.frequencies_hz, rtol=EIG_RTOL)
    np.testing.assert_allclose(sol.stiffness_matrix, v6_solution.stiffness_matrix, rtol=1e-13, atol=1e-8)
    np.testing.assert_allclose(sol.shapes(), v6_solution.shapes(), atol=1e-10)
    np.testing.assert_allclose(sol.static.mounts, v6_solution.static.mounts[perm], atol=1e-15)
    np.testing.assert_allclose(sol.mount_forces, v6_solution.mount_forces[:, perm], atol=1e-10)


def test_static_deflection_closed_form():
    kp, m, ratio = 2.0e5, 200.0, 1.4
    s = symmetric_system(k=(kp, 5e4, 5e4), mass=m, angles=(0, -90, 0))
    st = engsim.solve(s, ratio=ratio).static
    expected = -m * s.gravity / (4 * kp / ratio)
    np.testing.assert_allclose(st.cg, [0, 0, expected, 0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(st.mounts[:, 2], expected, rtol=1e-12)


def test_torque_roll_axis_closed_forms():
    np.testing.assert_allclose(torque_roll_axis(np.diag([3.0, 5.0, 7.0])), [0, 1, 0], atol=1e-15)
    # product of inertia Ixy tilts the axis toward X: I^-1 e_y by hand
    i = np.array([[4.0, -1.0, 0.0], [-1.0, 2.0, 0.0], [0.0, 0.0, 3.0]])
    d = np.array([1.0, 4.0, 0.0]) / 7.0  # inverse's second column: (1, 4, 0)/det
    np.testing.assert_allclose(torque_roll_axis(i), d / np.linalg.norm(d), atol=1e-15)


def test_complex_modes_undamped_and_proportional():
    rng = np.random.default_rng(5)
    s = random_system(rng)
    m, k = linear.mass_matrix(s), linear.stiffness_matrix(s)
    und = linear.modes(m, k)
    cm = linear.complex_modes(m, np.zeros((6, 6)), k)
    np.testing.assert_allclose(cm.damped_frequencies_hz, und.frequencies_hz, rtol=1e-9)
    np.testing.assert_allclose(cm.damping_ratios, 0, atol=1e-9)
    beta = 1e-3  # C = beta K gives zeta_i = beta omega_i / 2
    cm = linear.complex_modes(m, beta * k, k)
    np.testing.assert_allclose(cm.damping_ratios, beta * und.omega / 2, rtol=1e-8)
    np.testing.assert_allclose(cm.natural_frequencies_hz, und.frequencies_hz, rtol=1e-9)
    # structural only, D = eta pi K: lambda = i omega sqrt(1 + i eta)
    eta = 0.1
    cm = linear.complex_modes(m, np.zeros((6, 6)), k, eta * np.pi * k)
    np.testing.assert_allclose(cm.eigenvalues, 1j * und.omega * np.sqrt(1 + 1j * eta), rtol=1e-9)


def test_batch_modes_equal_per_system(v6):
    rng = np.random.default_rng(7)
    n = 50
    arrays = kernel.SystemArrays.from_system(v6, n)
    arrays.rates = arrays.rates * rng.uniform(0.85, 1.15, (n, 4, 3))
    rates = arrays.rates
    batch = kernel.solve_batch(arrays, keep_matrices=True)
    kb, freq, vec = batch.stiffness, batch.frequencies_hz, batch.vectors
    m = linear.mass_matrix(v6)
    for i in range(0, n, 7):
        s = EngineSystem(body=v6.body, mounts=tuple(
            Mount(position=mm.position, rates=rates[i, j], angles_deg=mm.angles_deg, name=mm.name)
            for j, mm in enumerate(v6.mounts)))
        np.testing.assert_allclose(kb[i], linear.stiffness_matrix(s), rtol=1e-13, atol=1e-7)
        ref = linear.modes(m, kb[i])
        np.testing.assert_allclose(freq[i], ref.frequencies_hz, rtol=1e-10)
        np.testing.assert_allclose(np.abs(vec[i]), np.abs(ref.vectors), atol=1e-8)
    np.testing.assert_allclose(kinetic_energy_percent(m, vec).sum(-1), 100, rtol=1e-12)


def test_damping_matrices_assembled_like_stiffness(v6, v6_solution):
    # rotation-invariant traces: the translational block sums the mount coefficients
    assert np.trace(v6_solution.viscous_matrix[:3, :3]) == pytest.approx(sum(sum(m.viscous) for m in v6.mounts), rel=1e-14)
    assert np.trace(v6_solution.structural_matrix[:3, :3]) == pytest.approx(
        sum(sum(m.structural) for m in v6.mounts), rel=1e-14)
    # with damping coefficients proportional to the rates, C is proportional to K
    prop = EngineSystem(body=v6.body, mounts=tuple(
        Mount(position=m.position, rates=m.rates, angles_deg=m.angles_deg, viscous=np.array(m.rates) * 1e-3,
              structural=np.array(m.rates) * 0.2, name=m.name) for m in v6.mounts))
    np.testing.assert_allclose(linear.viscous_damping_matrix(prop), 1e-3 * v6_solution.stiffness_matrix, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(linear.structural_damping_matrix(prop), 0.2 * v6_solution.stiffness_matrix, rtol=1e-12, atol=1e-6)


def test_analytic_side_never_imports_mujoco():
    import subprocess
    import sys
    code = ("import sys, engsim, engsim.analysis.linear, engsim.analysis.properties, engsim.analysis.frf, "
            "engsim.analysis.kernel, engsim.parameters, engsim.sim.identify, engsim.studies.design, "
            "engsim.studies.batch, engsim.report.text, engsim.report, engsim.render, engsim.render.gl, engsim.sim; "
            "s = engsim.solve(engsim.read_input(engsim.example_path('v6-diesel-cradle'))); "
            "assert 'mujoco' not in sys.modules, 'mujoco imported'")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


def test_elastic_torque_roll_axis_of_a_symmetric_layout():
    # four equal mounts at (+-a, +-b, -h) from the C.G., rates along X, Y, Z: K is decoupled at (0, 0, -h),
    # so a torque about Y turns the engine about the Y axis through that point
    a, b, h = 0.3, 0.2, 0.15
    mounts = tuple(Mount(position=(sx * a, sy * b, -h), rates=(2e5, 1e5, 3e5), name=f"m{i}")
                   for i, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)]))
    s = EngineSystem(body=RigidBody(mass=150.0, inertia=np.diag([5.0, 7.0, 9.0])), mounts=mounts)
    sol = engsim.solve(s)
    np.testing.assert_allclose(sol.etra.direction, [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(sol.etra.point, [0, 0, -h], atol=1e-12)
    assert sol.etra.cg_distance == pytest.approx(h, rel=1e-12)
    assert sol.tra_etra_angle_deg == pytest.approx(0.0, abs=1e-9)  # diagonal inertia: the TRA is Y too


def test_elastic_torque_roll_axis_is_the_static_rotation_axis(v6, v6_solution):
    # independent: the static motion under a unit Y torque moves the axis points only along the axis
    k = np.asarray(v6_solution.stiffness_matrix)
    x = np.linalg.solve(k, [0, 0, 0, 0, 1, 0])
    t, theta = x[:3], x[3:]
    e = v6_solution.etra
    np.testing.assert_allclose(np.cross(theta / np.linalg.norm(theta), e.direction), 0, atol=1e-12)
    motion = t + np.cross(theta, e.point)  # of the axis point
    np.testing.assert_allclose(np.cross(motion, e.direction), 0, atol=1e-12 * np.linalg.norm(t))
    for q in (e.point + 0.1 * np.array([1.0, 0.0, 0.0]),):  # a point off the axis moves across it
        assert np.linalg.norm(np.cross(t + np.cross(theta, q), e.direction)) > 1e-3 * np.linalg.norm(theta)
    assert e.point @ e.direction == pytest.approx(0.0, abs=1e-12)  # nearest to the C.G.
    frame = v6_solution.torque_axis_frame
    np.testing.assert_allclose(frame @ frame.T, np.eye(3), atol=1e-12)
    assert frame[1, 2] > 0 and abs(np.linalg.det(np.array([frame[0], frame[1], [0, 0, 1]]))) < 1e-12
    tra, etra = v6_solution.torque_axis, e.direction
    angle = np.degrees(np.arccos(abs(tra @ etra)))
    assert v6_solution.tra_etra_angle_deg == pytest.approx(angle, rel=1e-12)


def test_kinetic_energy_diagonal_convention(v6, v6_solution):
    ke = v6_solution.kinetic_energy("diagonal")
    np.testing.assert_allclose(ke.sum(axis=1), 100, rtol=1e-12)
    assert ke.min() >= 0
    v = v6_solution.modes.vectors
    md = np.diag(v6_solution.mass_matrix)
    expected = 100 * (md[:, None] * v ** 2 / (md[:, None] * v ** 2).sum(axis=0)).T
    np.testing.assert_allclose(ke, expected, rtol=1e-12, atol=1e-12)
    with pytest.raises(engsim.ModelError, match="convention"):
        v6_solution.kinetic_energy("lumped")

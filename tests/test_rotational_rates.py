"""Rotational rates on mounts (``rotational_rates``, ``rotational_viscous``, ``rotational_structural``).

Expected values come from closed forms written here (the decoupled bushing at the C.G., the 6 x 6 stiffness of
an offset bushing, the moments ``Q diag(k_r) Q^T (theta_c - theta_b)``), from central differences, and from the
equilibrium of loads; never from the code under test.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

import engsim
from engsim.analysis import frf, kernel, linear, sensitivity
from engsim.analysis import operating_point as op
from engsim.cli import main
from engsim.errors import ModelError
from engsim.io import parse_toml
from engsim.io.legacy import format_legacy
from engsim.io.toml_input import format_toml
from engsim.model.orientation import mount_rotation
from engsim.model.system import EngineSystem, LoadCase, Mount, RigidBody
from engsim.parameters import ParameterSet

#: Frequencies of a decoupled closed form: eigh of a 6 x 6 matrix built from exact entries is good to a few
#: ulps of the largest eigenvalue; 1e-12 relative leaves room for the Cholesky transform.
FREQ_RTOL = 1e-12
#: Matrix entries assembled from products of a rotation, a diagonal and skews: round-off of a few ulps of the
#: largest entry.
MATRIX_RTOL = 1e-13
#: Central differences with a relative step of 1e-4: truncation ~ (h/k)^2 (1e-8 of the derivative) and the
#: eigenvalues' round-off (~1e-15 of the largest frequency, 100 Hz here) over 2h, ~1e-9 of the derivative's
#: scale (1e-4 Hz per N*m/rad); 1e-6 keeps a margin and still fails on any missing term (those are O(1)).
FD_RTOL = 1e-6


def skew_(v):
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def block(mass=12.0, inertia=(0.4, 0.7, 0.9), angles=(0.0, 0.0, 0.0)):
    q = mount_rotation(angles)
    return RigidBody(mass=mass, inertia=q @ np.diag(inertia) @ q.T, cg=(0.1, -0.2, 0.3))


def test_bushing_at_cg_gives_six_decoupled_frequencies():
    """One bushing at the C.G., its axes along the principal axes: sqrt(k_t,i / m) and sqrt(k_r,i / I_i)."""
    kt, kr, inertia, mass = (3.0e4, 5.0e4, 8.0e4), (700.0, 1100.0, 2300.0), (0.4, 0.7, 0.9), 12.0
    for angles in ((0.0, 0.0, 0.0), (20.0, -35.0, 50.0)):
        body = block(mass, inertia, angles)
        mount = Mount(position=body.cg, rates=kt, rotational_rates=kr, angles_deg=angles, name="bush")
        sol = engsim.solve(EngineSystem(body=body, mounts=(mount,)))
        expected = np.sort(np.concatenate([np.sqrt(np.array(kt) / mass), np.sqrt(np.array(kr) / inertia)]))
        np.testing.assert_allclose(2 * np.pi * sol.frequencies_hz, expected, rtol=FREQ_RTOL)


def test_offset_bushing_matches_its_closed_form():
    """K = [[k, -k S], [S k, k_r - S k S]] (S = skew(offset), k and k_r = Q diag Q^T) for rotated axes, and
    the small path equals the batched kernel."""
    kt, kr = np.array([2.0e5, 6.0e4, 9.0e4]), np.array([800.0, 1500.0, 400.0])
    for angles in ((0.0, 0.0, 0.0), (15.0, 40.0, -70.0)):
        body = block()
        offset = np.array([0.25, -0.1, -0.15])
        mount = Mount(position=np.array(body.cg) + offset, rates=kt, rotational_rates=kr, angles_deg=angles)
        system = EngineSystem(body=body, mounts=(mount,))
        q = mount_rotation(angles)
        k, k_r, s = q @ np.diag(kt) @ q.T, q @ np.diag(kr) @ q.T, skew_(offset)
        expected = np.block([[k, -k @ s], [s @ k, k_r - s @ k @ s]])
        got = linear.stiffness_matrix(system)
        assert np.abs(got - expected).max() <= MATRIX_RTOL * np.linalg.norm(expected)
        batch = kernel.solve_batch(kernel.SystemArrays.from_system(system), keep_matrices=True, forces=True)
        small = kernel.solve_small(system, system.static_ratios())
        assert np.abs(batch.stiffness[0] - small.stiffness).max() <= 1e-12 * np.abs(expected).max()
        np.testing.assert_allclose(small.omega2, batch.omega2[0], rtol=1e-12)
        np.testing.assert_allclose(small.mount_moments(), batch.mount_moments[0], atol=1e-12)
        # the batched basis path (fixed geometry, several cases) adds them too
        many = kernel.solve_batch(kernel.SystemArrays.from_system(system, 3), keep_matrices=True)
        assert np.abs(many.stiffness - expected).max() <= MATRIX_RTOL * np.linalg.norm(expected)


def test_damping_matrices_hold_the_rotational_dampings():
    cr, dr = np.array([3.0, 5.0, 7.0]), np.array([11.0, 13.0, 17.0])
    angles = (10.0, 20.0, 30.0)
    body = block()
    mount = Mount(position=body.cg, rates=(1e4, 1e4, 1e4), angles_deg=angles, rotational_viscous=cr,
                  rotational_structural=dr)
    system = EngineSystem(body=body, mounts=(mount,))
    q = mount_rotation(angles)
    c = linear.viscous_damping_matrix(system)
    d = linear.structural_damping_matrix(system)
    np.testing.assert_allclose(c[3:, 3:], q @ np.diag(cr) @ q.T, rtol=0, atol=1e-13 * cr.max())
    np.testing.assert_allclose(d[3:, 3:], q @ np.diag(dr) @ q.T, rtol=0, atol=1e-13 * dr.max())


def two_bodies():
    engine = RigidBody(mass=150.0, inertia=np.diag([6.0, 9.0, 8.0]), cg=(0.0, 0.0, 0.2))
    sub = RigidBody(mass=40.0, inertia=np.diag([2.0, 3.0, 2.5]), cg=(0.1, 0.0, -0.1), name="cradle")
    mounts = (
        Mount(name="m1", position=(0.3, 0.2, 0.1), rates=(2e5, 1e5, 1e5), rotational_rates=(300.0, 500.0, 200.0),
              angles_deg=(5.0, 10.0, 30.0), between=("cradle", "engine"), rotational_viscous=(1.0, 2.0, 3.0)),
        Mount(name="m2", position=(-0.3, -0.2, 0.1), rates=(2e5, 1e5, 1e5), between=("cradle", "engine")),
        Mount(name="m3", position=(-0.2, 0.25, 0.15), rates=(1.5e5, 1e5, 1e5), between=("cradle", "engine")),
        Mount(name="c1", position=(0.4, 0.3, -0.1), rates=(5e5, 3e5, 3e5), rotational_rates=(900.0, 0.0, 400.0),
              angles_deg=(0.0, -20.0, 0.0), between=("ground", "cradle")),
        Mount(name="c2", position=(-0.4, -0.3, -0.1), rates=(5e5, 3e5, 3e5), between=("ground", "cradle")),
        Mount(name="c3", position=(0.4, -0.3, -0.1), rates=(5e5, 3e5, 3e5), between=("ground", "cradle")),
    )
    return EngineSystem(body=engine, bodies=(sub,), mounts=mounts)


def test_between_bodies_equal_and_opposite():
    """A mount between two bodies adds +k_r to both rotation blocks and -k_r between them."""
    system = two_bodies()
    plain = dataclasses.replace(system, mounts=tuple(dataclasses.replace(m, rotational_rates=(0.0, 0.0, 0.0))
                                                     for m in system.mounts))
    diff = linear.stiffness_matrix(system) - linear.stiffness_matrix(plain)
    q1, q4 = mount_rotation((5.0, 10.0, 30.0)), mount_rotation((0.0, -20.0, 0.0))
    k1 = q1 @ np.diag([300.0, 500.0, 200.0]) @ q1.T
    k4 = q4 @ np.diag([900.0, 0.0, 400.0]) @ q4.T
    expected = np.zeros((12, 12))
    expected[3:6, 3:6] += k1
    expected[9:12, 9:12] += k1 + k4
    expected[3:6, 9:12] -= k1
    expected[9:12, 3:6] -= k1
    np.testing.assert_allclose(diff, expected, rtol=0, atol=1e-9)  # differences of ~1e5 entries: 1e-14 of them
    # each mount's own matrix (thesis Eq. 37) holds its rotational rates: they add up to K
    k = linear.stiffness_matrix(system)
    total = sum(linear.mount_stiffness_matrix(system, i) for i in range(len(system.mounts)))
    assert np.abs(total - k).max() <= MATRIX_RTOL * np.abs(k).max()


def test_mount_moments_of_a_mode():
    """solve's mount_moments: Q diag(k_r) Q^T (theta_carried - theta_base) per mode, divided by the mode's largest
    resultant moment; mounts without rotational rates carry none."""
    system = two_bodies()
    sol = engsim.solve(system)
    v = sol.modes.vectors
    q1, q4 = mount_rotation((5.0, 10.0, 30.0)), mount_rotation((0.0, -20.0, 0.0))
    k1 = q1 @ np.diag([300.0, 500.0, 200.0]) @ q1.T
    k4 = q4 @ np.diag([900.0, 0.0, 400.0]) @ q4.T
    for i in range(12):
        m1 = k1 @ (v[3:6, i] - v[9:12, i])  # engine carried, cradle base
        m4 = k4 @ v[9:12, i]  # cradle on ground
        top = max(np.linalg.norm(m1), np.linalg.norm(m4))
        got = sol.mount_moments[i]
        np.testing.assert_allclose(got[0, :3], m1 / top, atol=1e-12)
        np.testing.assert_allclose(got[3, :3], m4 / top, atol=1e-12)
        np.testing.assert_allclose(got[0, 3], np.linalg.norm(m1) / top, atol=1e-12)
        assert np.all(got[[1, 2, 4, 5]] == 0.0)
    # in the mount's own axes (Q^T) the moment is k_r times the relative rotation about each axis
    i = 7
    local = q4.T @ sol.mount_moments[i][3, :3]
    theta = q4.T @ v[9:12, i]
    top = max(np.linalg.norm(k1 @ (v[3:6, i] - v[9:12, i])), np.linalg.norm(k4 @ v[9:12, i]))
    np.testing.assert_allclose(local * top, np.array([900.0, 0.0, 400.0]) * theta, atol=1e-12 * top)


def test_sensitivity_closed_form_and_central_differences():
    """d f / d k_r: 1 / (4 pi sqrt(k_r I)) for the decoupled bushing; central differences off the C.G."""
    kt, kr, inertia, mass = (3.0e4, 5.0e4, 8.0e4), (700.0, 1100.0, 2300.0), (0.4, 0.7, 0.9), 12.0
    body = block(mass, inertia)
    mount = Mount(position=body.cg, rates=kt, rotational_rates=kr, name="bush")
    system = EngineSystem(body=body, mounts=(mount,))
    names = ["bush.rotational_rates.compression", "bush.rotational_rates.lateral", "bush.rotational_rates.fore_aft"]
    res = sensitivity.sensitivities(system, ParameterSet(system, names))
    freqs = res.frequencies_hz
    for a in range(3):
        f_a = math.sqrt(kr[a] / inertia[a]) / (2 * np.pi)
        mode = int(np.argmin(np.abs(freqs - f_a)))
        assert res.dfrequency[mode, a] == pytest.approx(1.0 / (4 * np.pi * math.sqrt(kr[a] * inertia[a])),
                                                        rel=1e-10)
    # off the C.G., two bodies: every frequency's derivative against central differences of the kernel
    system = two_bodies()
    names = ["m1.rotational_rates.compression", "m1.rotational_rates.fore_aft", "c1.rotational_rates.fore_aft",
             "m1.angles_deg.y"]
    pset = ParameterSet(system, names)
    res = sensitivity.sensitivities(system, pset)
    arr = kernel.SystemArrays.from_system(system)
    for j, slot in enumerate(pset.slots):
        idx = (0, slot.owner) + slot.index
        h = 1e-4 * max(1.0, abs(getattr(arr, slot.field)[idx]))
        f = []
        for sign in (1.0, -1.0):
            a2 = arr.copy()
            getattr(a2, slot.field)[idx] += sign * h
            f.append(kernel.solve_batch(a2).frequencies_hz[0])
        fd = (f[0] - f[1]) / (2 * h)
        assert np.abs(fd - res.dfrequency[:, j]).max() <= FD_RTOL * np.abs(res.dfrequency[:, j]).max()


def test_default_parameters_only_where_non_zero(v6):
    assert not [n for n in sensitivity.select_parameters(v6) if "rotational" in n]
    assert not [n for n in sensitivity.vocabulary(v6) if "rotational" in n]
    system = dataclasses.replace(v6, mounts=(dataclasses.replace(v6.mounts[0], rotational_rates=(50.0, 0.0, 0.0)),)
                                 + v6.mounts[1:])
    rot = [n for n in sensitivity.select_parameters(system) if "rotational" in n]
    assert rot == [f"{v6.mounts[0].name}.rotational_rates.compression"]


BUSH = """title = "bushing"
{units}
[engine]
mass = 12.0
cg = [0.0, 0.0, 0.0]
inertia = [[{i1}, 0, 0], [0, {i2}, 0], [0, 0, {i3}]]
[[mounts]]
name = "b1"
position = [{x}, 0.0, 0.0]
rates = [{k}, {k}, {k}]
rotational_rates = {kr}
rotational_viscous = [0.5, 0.25, 0.125]
rotational_structural = [3.0, 0.0, 1.0]
angles_deg = [0, 30, 0]
"""


def bush_text(kr="[700.0, 1100.0, 2300.0]", mm=False):
    if mm:
        return BUSH.format(units='units = "mm"', i1=4e5, i2=7e5, i3=9e5, x=100.0, k=30.0, kr=kr)
    return BUSH.format(units="", i1=0.4, i2=0.7, i3=0.9, x=0.1, k=3.0e4, kr=kr)


def test_mm_file_reads_n_mm_per_rad():
    si = parse_toml(bush_text())
    mm = parse_toml(bush_text("[700000.0, 1100000.0, 2300000.0]", mm=True))
    assert mm.mounts[0].rotational_rates == pytest.approx(si.mounts[0].rotational_rates, rel=1e-15)
    # rotational viscous and structural in N*mm*s/rad and N*mm/rad: the mm file's 0.5 is 5e-4 SI
    assert mm.mounts[0].rotational_viscous == pytest.approx(tuple(1e-3 * v for v in si.mounts[0].rotational_viscous))


def test_convert_round_trip_keeps_them():
    system = parse_toml(bush_text())
    for units in ("SI", "mm"):
        back = parse_toml(format_toml(system, units=units))
        for f in ("rotational_rates", "rotational_viscous", "rotational_structural"):
            assert getattr(back.mounts[0], f) == getattr(system.mounts[0], f)
    plain = dataclasses.replace(system, mounts=(dataclasses.replace(
        system.mounts[0], rotational_rates=(0.0,) * 3, rotational_viscous=(0.0,) * 3,
        rotational_structural=(0.0,) * 3),))
    assert "rotational" not in format_toml(plain)  # written only where non-zero


def test_legacy_writer_refuses_them():
    system = parse_toml(bush_text())
    system = dataclasses.replace(system, mounts=(dataclasses.replace(system.mounts[0], angles_deg=(0.0, 30.0, 0.0)),))
    with pytest.raises(ModelError, match="the legacy format holds translational rates only"):
        format_legacy(system)


def run_cli(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("value, what", [("[-700.0, 1100.0, 2300.0]", "negative"), ("[nan, 1100.0, 2300.0]", "finite"),
                                         ("[inf, 1100.0, 2300.0]", "finite")])
def test_bad_values_exit_2_one_line(tmp_path, capsys, value, what):
    path = tmp_path / "bad.toml"
    path.write_text(bush_text(value))
    code, out, err = run_cli(["solve", path], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "rotational_rates[0]" in lines[0] and what in lines[0]
    assert f"{path}:11" in lines[0]  # the line of rotational_rates


def test_bad_values_in_python():
    with pytest.raises(ModelError, match="negative"):
        Mount(position=(0, 0, 0), rates=(1, 1, 1), rotational_viscous=(0.0, -1.0, 0.0))
    with pytest.raises(ModelError, match="not finite"):
        Mount(position=(0, 0, 0), rates=(1, 1, 1), rotational_structural=(0.0, float("inf"), 0.0))


def test_solve_json_and_text(tmp_path, capsys):
    path = tmp_path / "b.toml"
    path.write_text(bush_text())
    code, out, _ = run_cli(["solve", path, "--json"], capsys)
    assert code == 0
    doc = json.loads(out)
    keys = list(doc)
    assert keys.index("mount_moments") == keys.index("mount_forces") + 1
    sol = engsim.solve(parse_toml(bush_text()))
    np.testing.assert_allclose(doc["mount_moments"], sol.mount_moments, atol=1e-15)
    code, out, _ = run_cli(["solve", path], capsys)
    assert "NORMALIZED MOUNT MOMENTS" in out


def test_existing_files_keep_their_keys(v6):
    from engsim.report.text import to_dict
    assert "mount_moments" not in to_dict(engsim.solve(v6))
    resp = frf.frequency_response(v6, frf.parse_excitation("torque:y", v6), [5.0, 10.0])
    assert resp.mount_moments is None


def test_frf_moments_and_the_static_balance():
    """frf's mount_moments are (Q diag(k_r + i d_r/pi + i w c_r) Q^T) (theta_c - theta_b); at 0 Hz the mounts'
    moments plus their forces' moments about the C.G. hold the applied couple."""
    system = parse_toml(bush_text())
    resp = frf.frequency_response(system, frf.parse_excitation("torque:y", system), [0.0, 3.0])
    q = mount_rotation((0.0, 30.0, 0.0))
    m = system.mounts[0]
    for i, f in enumerate((0.0, 3.0)):
        w = 2 * np.pi * f
        kc = np.array(m.rotational_rates) + 1j * np.array(m.rotational_structural) / np.pi \
            + 1j * w * np.array(m.rotational_viscous)
        expected = q @ np.diag(kc) @ q.T @ resp.cg[i, 3:]
        np.testing.assert_allclose(resp.mount_moments[i, 0], expected, rtol=1e-13, atol=1e-16)
    # the moment on the engine is minus that on the base; about the C.G.: -(M + r x F) = -applied
    r = np.array(m.position) - np.array(system.body.cg)
    total = resp.mount_moments[0, 0] + np.cross(r, resp.mount_forces[0, 0])
    np.testing.assert_allclose(total.real, [0.0, 1.0, 0.0], atol=1e-12)


def test_idle_shake_moments():
    system = parse_toml(bush_text())
    idle = frf.idle_shake(system, rpm=800.0, cylinders=4, amplitude=[10.0, 5.0], harmonics=2)
    resp = frf.frequency_response(system, frf.parse_excitation("torque:crank", system), idle.harmonics_hz)
    np.testing.assert_allclose(idle.mount_moments, resp.mount_moments * np.array([10.0, 5.0])[:, None, None],
                               rtol=1e-14)


# ---- the finite-rotation statics ------------------------------------------------------------------------------

def test_static_small_rotation_limit_is_the_linear_k():
    system = two_bodies()
    for kind, scale in (("dynamic", 1.0), ("static", 1.0 / 1.4)):
        tangent = -op.jacobian(system, kind=kind)
        k = linear.stiffness_matrix(system, ratio=1.0 / scale)
        assert np.abs(tangent - k).max() <= MATRIX_RTOL * np.abs(k).max()


def test_static_finite_rotation_about_a_mount_axis_gives_k_angle():
    """A couple T about the compression axis of a bushing at the C.G.: the body turns by T ratio / k_r about
    that axis, however large (here 0.6 and 1.7 rad), and the mount's moment is k_r / ratio times the angle."""
    angles = (0.0, 30.0, 20.0)
    p = mount_rotation(angles)[:, 0]
    kr = 500.0
    for angle in (0.6, 1.7):
        torque = angle * kr / 1.4
        body = block()
        mount = Mount(position=body.cg, rates=(1e5, 1e5, 1e5), rotational_rates=(kr, 900.0, 1200.0),
                      angles_deg=angles, name="bush")
        system = EngineSystem(body=body, mounts=(mount,))
        res = op.equilibrium(system, LoadCase(name="t", gravity=False, torque=tuple(torque * p)))
        assert res.converged
        np.testing.assert_allclose(res.rotation_vectors[0], angle * p, rtol=0, atol=1e-12)
        np.testing.assert_allclose(res.translations[0], 0.0, atol=1e-15)
        np.testing.assert_allclose(res.mounts[0].rotation, [angle, 0.0, 0.0], atol=1e-12)
        np.testing.assert_allclose(res.mounts[0].moment, [torque, 0.0, 0.0], rtol=1e-12, atol=1e-10)


def test_static_jacobian_against_central_differences():
    system = dataclasses.replace(two_bodies(), load_cases=(LoadCase(name="d", torque=(100.0, 300.0, -50.0)),))
    rng = np.random.default_rng(3)
    t = rng.normal(size=(2, 3)) * 0.01
    q = op._quat_from_rotvec(rng.normal(size=(2, 3)) * 0.3)
    jac = op.jacobian(system, t, q)
    case = system.load_cases[0]
    eps = 1e-6
    fd = np.zeros_like(jac)
    for k in range(12):
        d = np.zeros((2, 6))
        d.reshape(-1)[k] = eps
        r = [op.residual(system, case, t + s * d[:, :3], op._quat_mul(op._quat_from_rotvec(s * d[:, 3:]), q))
             for s in (1.0, -1.0)]
        fd[:, k] = (r[0] - r[1]) / (2 * eps)
    assert np.abs(fd - jac).max() <= 1e-8 * np.abs(jac).max()


def test_static_reports_moment_beside_force(tmp_path, capsys):
    path = tmp_path / "b.toml"
    path.write_text(bush_text() + '\n[[load_cases]]\nname = "drive"\ngravity = true\ntorque = [0.0, 20.0, 0.0]\n')
    code, out, _ = run_cli(["static", path, "--json"], capsys)
    assert code == 0
    mount = json.loads(out)["cases"][0]["mounts"][0]
    keys = list(mount)
    assert keys[keys.index("force") + 1:keys.index("force") + 3] == ["rotation", "moment"]
    np.testing.assert_allclose(mount["moment"], np.array([700.0, 1100.0, 2300.0]) / 1.4 * np.array(mount["rotation"]),
                               rtol=1e-14)
    code, out, _ = run_cli(["frf", path, "--case", "drive", "--json"], capsys)
    assert code == 0 and "mount_moments" in json.loads(out)


def test_mujoco_commands_refuse_them(tmp_path, capsys):
    pytest.importorskip("mujoco")
    path = tmp_path / "b.toml"
    path.write_text(bush_text())
    for argv in (["mjcf", path, "-o", tmp_path / "m.xml"], ["verify", path]):
        code, _, err = run_cli(argv, capsys)
        assert code == 2
        assert len(err.strip().splitlines()) == 1 and "rotational rates" in err
    assert not (tmp_path / "m.xml").exists()


def test_arrays_carry_them_and_refuse_negative():
    system = two_bodies()
    arr = kernel.SystemArrays.from_system(system, 2)
    assert arr.rotational_rates.shape == (2, 6, 3)
    back = arr.system(1, system)
    assert [m.rotational_rates for m in back.mounts] == [m.rotational_rates for m in system.mounts]
    arr.rotational_rates[1, 0, 2] = -1.0
    ok, why = kernel.check_physical(arr)
    assert ok.tolist() == [True, False] and "m1.rotational_rates" in why[1]


def test_outputs_validate_against_their_schemas(tmp_path, capsys):
    """The new keys (solve's and frf's mount_moments, the idle shake's, static's rotation and moment) are in the
    published schemas (closed objects: an undeclared key fails)."""
    from pathlib import Path

    from jsonschema import Draft202012Validator
    schemas = Path(__file__).resolve().parents[1] / "docs" / "schemas"
    path = tmp_path / "b.toml"
    path.write_text(bush_text() + '\n[[load_cases]]\nname = "drive"\ngravity = true\ntorque = [0.0, 20.0, 0.0]\n')
    for schema, argv, key in (("solve", ["solve", path, "--json"], "mount_moments"),
                              ("frf", ["frf", path, "--n", "20", "--idle-rpm", "800", "--json"], "mount_moments"),
                              ("static", ["static", path, "--json"], "cases")):
        code, out, _ = run_cli(argv, capsys)
        assert code == 0
        doc = json.loads(out)
        assert key in doc
        Draft202012Validator(json.loads((schemas / f"{schema}.schema.json").read_text())).validate(doc)


def test_on_a_frequency_dependent_mount():
    """A hydraulic mount takes rotational rates too: K*(w) holds them beside its two-port, and the moments are
    those of the law above."""
    hydro = engsim.read_input(engsim.example_path("v6-diesel-hydro"))
    j = next(i for i, m in enumerate(hydro.mounts) if m.has_dynamic)
    kr = (2.0e3, 4.0e3, 1.0e3)
    system = dataclasses.replace(hydro, mounts=tuple(dataclasses.replace(m, rotational_rates=kr) if i == j else m
                                                      for i, m in enumerate(hydro.mounts)))
    from engsim.analysis import dynamic_stiffness
    z0 = dynamic_stiffness.dynamic_stiffness_matrices(hydro, [7.0])[0]
    z1 = dynamic_stiffness.dynamic_stiffness_matrices(system, [7.0])[0]
    q = system.mounts[j].rotation
    np.testing.assert_allclose((z1 - z0)[3:6, 3:6], q @ np.diag(kr) @ q.T, rtol=0, atol=1e-9 * max(kr))
    assert np.abs((z1 - z0)[:3]).max() == 0.0 and np.abs((z1 - z0)[:, :3]).max() == 0.0
    resp = frf.frequency_response(system, frf.parse_excitation("torque:y", system), [7.0])
    np.testing.assert_allclose(resp.mount_moments[0, j], q @ np.diag(kr) @ q.T @ resp.cg[0, 3:6], rtol=1e-13)

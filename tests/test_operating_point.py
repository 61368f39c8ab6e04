"""Operating points (issue 11): mount curves, load cases, the finite-rotation equilibrium and its tangent modes.

Expected numbers come from closed forms (a bilinear mount pair, the antisymmetric part of the tangent under a
global couple), from the existing linear model (``linear.stiffness_matrix``, ``solve``: code independent of
the Newton solver), from finite differences of the residual, and from global force balance.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from engsim.analysis import linear, properties
from engsim.analysis import operating_point as opm
from engsim.analysis.solution import solve
from engsim.cli import main
from engsim.errors import ModelError
from engsim.examples import example_path
from engsim.io import read_input
from engsim.io.toml_input import format_toml, parse_toml
from engsim.model.orientation import skew
from engsim.model.system import EngineSystem, LoadCase, Mount, MountCurve, RigidBody

RATIO = 1.4


@pytest.fixture(scope="module")
def v6():
    return read_input(example_path("v6-diesel"))


@pytest.fixture(scope="module")
def loaded():
    return read_input(example_path("v6-diesel-loaded"))


def _with_linear_curves(system, ratio=RATIO):
    """Every axis a straight curve of slope rate / ratio (what a mount without curves means)."""
    mounts = tuple(dataclasses.replace(m, curves=tuple(MountCurve.linear(r / ratio, 0.01) for r in m.rates))
                   for m in system.mounts)
    return dataclasses.replace(system, mounts=mounts)


# ---- the curve -------------------------------------------------------------------------------------------------

def test_curve_interpolation_and_slope_convention():
    c = MountCurve(deflection=(-0.012, -0.006, 0.0, 0.006, 0.010), force=(-9000, -1600, 0, 1600, 6000))
    s = np.array([7400 / 0.006, 1600 / 0.006, 1600 / 0.006, 4400 / 0.004])  # segment slopes by hand
    x = np.array([-0.02, -0.012, -0.009, -0.006, -0.003, 0.0, 0.003, 0.006, 0.008, 0.010, 0.02])
    # beyond both ends the end segment continues; inside, linear interpolation
    want_f = [-9000 - 0.008 * s[0], -9000, -9000 + 0.003 * s[0], -1600, -800, 0, 800, 1600, 1600 + 0.002 * s[3],
              6000, 6000 + 0.01 * s[3]]
    np.testing.assert_allclose(c.force_at(x), want_f, rtol=1e-13, atol=1e-9)
    # at a breakpoint the slope of the segment away from zero; at zero the mean of its neighbours (equal here)
    want_s = [s[0], s[0], s[0], s[0], s[1], s[1], s[2], s[3], s[3], s[3], s[3]]
    np.testing.assert_allclose(c.slope_at(x), want_s, rtol=1e-13)
    kinked = MountCurve(deflection=(-0.01, 0.0, 0.01), force=(-1000, 0, 3000))
    assert kinked.slope_at(0.0) == pytest.approx(2e5, rel=1e-14)
    assert c.force_at(np.zeros((2, 3))).shape == (2, 3)


@pytest.mark.parametrize("deflection, force, what", [
    ((-0.01, 0.0, 0.01), (-100, 5, 100), "through (0, 0)"),
    ((-0.01, 0.01, 0.0), (-100, 100, 0), "strictly increasing"),
    ((-0.01, 0.0, 0.01), (100, 0, 100), "slope"),
    ((-0.01, 0.0, 0.01), (-100, 0, float("nan")), "not finite"),
    ((0.0,), (0.0,), "at least 2"),
])
def test_bad_curves_are_model_errors(deflection, force, what):
    with pytest.raises(ModelError, match=what.replace("(", r"\(").replace(")", r"\)")):
        MountCurve(deflection=deflection, force=force)


def test_models_stay_hashable_and_comparable():
    c = MountCurve(deflection=(-0.01, 0.0, 0.01), force=(-100, 0, 100))
    m1 = Mount(position=(0, 0, 0), rates=(1, 2, 3), curves=(c, None, None), limits=((-0.02, 0.02), None, None))
    m2 = Mount(position=(0, 0, 0), rates=(1, 2, 3), curves=(MountCurve((-0.01, 0.0, 0.01), (-100, 0, 100)), None, None),
               limits=((-0.02, 0.02), None, None))
    assert m1 == m2 and hash(m1) == hash(m2)
    assert LoadCase("a", torque=(0, 1, 0)) == LoadCase("a", torque=[0, 1.0, 0])


# ---- TOML ------------------------------------------------------------------------------------------------------

def test_toml_round_trip_of_curves_limits_and_cases(loaded):
    for units in ("SI", "mm"):
        assert parse_toml(format_toml(loaded, units=units)) == loaded
    assert loaded.load_case_names == ("wot-first-gear", "wot-reverse")
    assert loaded.mounts[0].limits[0] == (-0.015, 0.015)


_BASE = """title = "t"
[engine]
mass = 100.0
cg = [0, 0, 0]
inertia = [[5, 0, 0], [0, 5, 0], [0, 0, 5]]
[[mounts]]
position = [0.3, 0.2, -0.1]
rates = [200000, 100000, 100000]
[mounts.curves]
compression = { deflection = [-0.012, -0.006, 0.0, 0.006, 0.010], force = [-9000, -1600, 0, 1600, 6000] }
[[mounts]]
position = [-0.3, 0.2, -0.1]
rates = [200000, 100000, 100000]
[[mounts]]
position = [0, -0.3, -0.1]
rates = [200000, 100000, 100000]
[[load_cases]]
name = "a"
torque = [0, 100, 0]
"""


@pytest.mark.parametrize("old, new, field", [
    ("force = [-9000, -1600, 0,", "force = [-9000, -1600, 10,", "mounts[0].curves.compression"),
    ("-0.006, 0.0, 0.006", "0.007, 0.0, 0.006", "mounts[0].curves.compression.deflection[2]"),
    ("1600, 6000]", "1600, 1000]", "mounts[0].curves.compression.force[4]"),
    ("1600, 6000]", "1600, nan]", "mounts[0].curves.compression.force[4]"),
    ("1600, 6000]", '1600, "x"]', "mounts[0].curves.compression.force[4]"),
    ("1600, 6000]", "1600]", "mounts[0].curves.compression.force"),
    ("compression = {", "compresion = {", "mounts[0].curves.compresion"),
    ('torque = [0, 100, 0]', 'torque = [0, 100]', "load_cases[0].torque"),
])
def test_bad_curves_exit_2_one_line(tmp_path, capsys, old, new, field):
    assert old in _BASE
    p = tmp_path / "bad.toml"
    p.write_text(_BASE.replace(old, new, 1))
    assert main(["static", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err
    assert f"{p}:" in err and f" {field}:" in err  # file, line, field
    line = int(err.split(f"{p}:")[1].split(":")[0])
    assert 1 <= line <= _BASE.count("\n")


def test_unknown_case_exits_2_listing_the_known_ones(capsys):
    for argv in (["static", "--example", "v6-diesel-loaded", "--case", "nope"],
                 ["solve", "--example", "v6-diesel-loaded", "--case", "nope"],
                 ["frf", "--example", "v6-diesel-loaded", "--case", "nope", "--excite", "torque:y"]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and "nope" in err and "wot-first-gear, wot-reverse" in err


# ---- equilibrium -----------------------------------------------------------------------------------------------

def test_linear_curves_small_load_equal_k_inverse_f(v6):
    """With straight curves (rate/ratio) and a tiny load the finite-rotation equilibrium is K_static^-1 F.

    The loads move the C.G. by ~1e-11 m and turn it by ~1e-11 rad, so what finite rotations and the preload add
    (relative size ~ the rotation, 1e-11) is far below 1e-9, and so is Newton's residual (RESIDUAL_RTOL 1e-11
    relative, then a polishing step); the small rotations keep their relative precision because the state is
    a quaternion and R - I is formed from it directly.
    """
    system = _with_linear_curves(v6)
    case = LoadCase("tiny", gravity=False, torque=(1e-6, 2e-6, -1e-6), force=(2e-6, -1e-6, 3e-6))
    op = opm.equilibrium(system, case)
    assert op.converged
    k = linear.stiffness_matrix(v6, ratio=RATIO)
    x = np.linalg.solve(k, np.concatenate([case.force_array, case.torque_array]))
    np.testing.assert_allclose(op.cg_displacement, x, rtol=1e-9, atol=1e-9 * np.abs(x).max())
    # the same with no curves at all (linear static rates = rates / ratio)
    op2 = opm.equilibrium(v6, case)
    np.testing.assert_allclose(op2.cg_displacement, x, rtol=1e-9, atol=1e-9 * np.abs(x).max())


def test_rest_modes_equal_solve_exactly(v6):
    """Linear curves built as rate/ratio, no load: the dynamic tangent is today's K, the modes today's (1e-12:
    slope x ratio differs from the rate by an ulp; both solve eigh on matrices assembled in different order)."""
    system = _with_linear_curves(v6)
    sol = solve(v6)
    op = opm.equilibrium(system, opm.rest_case())
    assert op.converged and op.iterations == 0
    np.testing.assert_allclose(op.frequencies_hz, sol.frequencies_hz, rtol=1e-12)
    np.testing.assert_allclose(op.dynamic_stiffness, sol.stiffness_matrix, rtol=0,
                               atol=1e-12 * np.abs(sol.stiffness_matrix).max())
    np.testing.assert_allclose(op.mass_matrix, sol.mass_matrix, rtol=0, atol=1e-14 * np.abs(sol.mass_matrix).max())
    np.testing.assert_allclose(op.kinetic_energy_percent, sol.kinetic_energy_percent, atol=1e-8)


def _fd_jacobian(system, case, t, q, eps):
    n6 = 6 * system.n_bodies
    out = np.zeros((n6, n6))
    for k in range(n6):
        step = np.zeros((system.n_bodies, 6))
        step.flat[k] = eps

        def at(sign):
            qq = opm._quat_mul(opm._quat_from_rotvec(sign * step[:, 3:]), q)
            return opm.residual(system, case, t + sign * step[:, :3], qq)
        out[:, k] = (at(1) - at(-1)) / (2 * eps)
    return out


def _cradle_with_curves():
    s = read_input(example_path("v6-diesel-cradle"))
    mounts = []
    for m in s.mounts:
        k0 = np.asarray(m.rates) / RATIO
        far = 0.003 + 3 * 0.005  # slope k to 3 mm, then 3 k to 8 mm
        curves = tuple(MountCurve(deflection=(-0.008, -0.003, 0.0, 0.003, 0.008),
                                  force=(-k * far, -k * 0.003, 0.0, k * 0.003, k * far)) for k in k0)
        mounts.append(dataclasses.replace(m, curves=curves))
    case = LoadCase("launch", torque=(0.0, 900.0, 0.0), acceleration_g=(-0.3, 0.0, 0.0), force=(50.0, 0.0, 0.0))
    return dataclasses.replace(s, mounts=tuple(mounts), load_cases=(case,)), case


def test_jacobian_matches_finite_differences():
    """The exact Jacobian (static slopes + preload) against central differences of the residual, on the
    two-body cradle example (mounts between bodies: the base-side rotation terms) at a loaded state.

    eps = 1e-7 m / rad stays on one segment of every curve (checked), so the residual is smooth there;
    central differences then err by ~eps^2 * |r'''| and round-off ~1e-16 |r| / eps: both below 1e-7 of |J|.
    """
    system, case = _cradle_with_curves()
    op = opm.equilibrium(system, case)
    assert op.converged
    rng = np.random.default_rng(1)
    t = op.translations + 2e-4 * rng.standard_normal(op.translations.shape)
    q = opm._quat_mul(opm._quat_from_rotvec(1e-3 * rng.standard_normal((system.n_bodies, 3))), op.quaternions)
    jac = opm.jacobian(system, t, q)
    fd = _fd_jacobian(system, case, t, q, 1e-7)
    assert np.abs(jac - fd).max() <= 1e-7 * np.abs(jac).max()
    # and the split: static = material + geometric, dynamic = ratio x material + geometric
    mat, geo = opm.jacobian(system, t, q, kind="material"), opm.jacobian(system, t, q, kind="geometric")
    np.testing.assert_allclose(jac, mat + geo, atol=1e-9 * np.abs(jac).max())
    np.testing.assert_allclose(opm.jacobian(system, t, q, kind="dynamic"), RATIO * mat + geo,
                               atol=1e-9 * np.abs(jac).max())


def test_bilinear_mount_pairs_closed_form():
    """A body on four vertical mounts at (+-a, +-b) level with its C.G., a bilinear compression curve (slope k1 to
    d1, then k2), under its weight: each mount carries W/4, so its compression is d1 + (W/4 - k1 d1) / k2 (by
    hand); no rotation, no sideways motion.  The static tangent there: vertical 4 k2, pitch 4 k2 a^2, roll
    4 k2 b^2 (the preload adds nothing: the forces are vertical, the levers horizontal).  1e-12: exact
    arithmetic up to round-off."""
    m, g, a, b = 120.0, 9.8, 0.25, 0.15
    k1, k2, d1 = 1.5e5, 6.0e5, 0.001
    curve = MountCurve(deflection=(-0.02, -d1, 0.0, d1, 0.02), force=(-k1 * d1 - k2 * (0.02 - d1), -k1 * d1, 0.0,
                                                                     k1 * d1, k1 * d1 + k2 * (0.02 - d1)))
    body = RigidBody(mass=m, inertia=np.diag([4.0, 5.0, 6.0]), cg=(0.0, 0.0, 0.5))
    mounts = tuple(Mount(position=(x, y, 0.5), rates=(2e5, 1e5, 1e5), angles_deg=(0.0, -90.0, 0.0), name=f"m{i}",
                         curves=(curve, None, None))
                   for i, (x, y) in enumerate(((a, b), (a, -b), (-a, b), (-a, -b))))
    assert np.allclose(mounts[0].rotation[:, 0], (0, 0, 1))  # P along +Z
    system = EngineSystem(body=body, mounts=mounts, gravity=g, load_cases=(LoadCase("w"),))
    op = opm.equilibrium(system, "w")
    w4 = m * g / 4
    assert w4 > k1 * d1  # on the second segment
    d = d1 + (w4 - k1 * d1) / k2
    assert op.converged
    np.testing.assert_allclose(op.cg_displacement, [0, 0, -d, 0, 0, 0], atol=1e-12 * d)
    for ms in op.mounts:
        assert ms.deflection[0] == pytest.approx(-d, rel=1e-12)
        assert ms.force[0] == pytest.approx(-w4, rel=1e-12)
        assert ms.tangent_rates[0] == pytest.approx(k2, rel=1e-12)
    k = op.static_stiffness
    assert k[2, 2] == pytest.approx(4 * k2, rel=1e-12)
    assert k[4, 4] == pytest.approx(4 * k2 * a ** 2, rel=1e-12)
    assert k[3, 3] == pytest.approx(4 * k2 * b ** 2, rel=1e-12)
    np.testing.assert_allclose(op.dynamic_stiffness[2, 2], 4 * k2 * RATIO, rtol=1e-12)


def test_couple_makes_tangent_antisymmetric_by_half_the_couple(loaded):
    """For a body on ground, the couple fixed in global axes leaves K - K^T = -[T]x in the rotation block and
    nothing elsewhere (the mounts are conservative; only the couple is not): checked to 1e-12 of |T|."""
    for case in loaded.load_cases:
        op = opm.equilibrium(loaded, case)
        k = op.static_stiffness
        anti = 0.5 * (k - k.T)
        t = np.linalg.norm(case.torque_array)
        np.testing.assert_allclose(anti[3:, 3:], -0.5 * skew(case.torque_array), atol=1e-12 * t)
        assert np.abs(anti[:3]).max() <= 1e-12 * np.abs(k).max()
        assert not op.modes.symmetric and not op.modes.complex


def _rotated(system, rot):
    bodies = [RigidBody(mass=b.mass, inertia=rot @ b.inertia_array @ rot.T, cg=rot @ b.cg_array, name=b.name)
              for b in system.all_bodies]
    mounts = tuple(Mount(position=rot @ np.asarray(m.position), rates=m.rates, viscous=m.viscous,
                         structural=m.structural, name=m.name, between=m.between, curves=m.curves, limits=m.limits,
                         axes=tuple(tuple(rot @ m.rotation[:, j]) for j in range(3)))
                   for m in system.mounts)
    cases = tuple(LoadCase(c.name, c.gravity, rot @ c.torque_array, rot @ c.force_array, rot @ c.acceleration_array)
                  for c in system.load_cases)
    return EngineSystem(body=bodies[0], bodies=tuple(bodies[1:]), mounts=mounts, gravity=system.gravity,
                        load_cases=cases, up=tuple(rot @ np.array([0.0, 0.0, 1.0])))


def test_rotating_the_whole_system_changes_nothing(loaded):
    """Bodies, mounts, axes, loads and gravity turned together: same deflections, forces and frequencies
    (1e-9: the equilibrium is met to RESIDUAL_RTOL and the rotation's round-off is 1e-16)."""
    from scipy.spatial.transform import Rotation
    rot = Rotation.from_rotvec([0.3, -0.5, 0.8]).as_matrix()
    turned = _rotated(loaded, rot)
    for case in loaded.load_case_names:
        a, b = opm.equilibrium(loaded, case), opm.equilibrium(turned, case)
        assert a.converged and b.converged
        np.testing.assert_allclose(b.frequencies_hz, a.frequencies_hz, rtol=1e-9)
        np.testing.assert_allclose(b.cg_displacement[:3], rot @ a.cg_displacement[:3], atol=1e-9 * 0.01)
        for ma, mb in zip(a.mounts, b.mounts):
            np.testing.assert_allclose(mb.deflection, ma.deflection, atol=1e-12)
            np.testing.assert_allclose(mb.force, ma.force, atol=1e-8 * a.max_mount_force)


def test_n_body_case_converges_and_balances():
    """The cradle example with curves under torque, force and acceleration: converged, and the ground mounts'
    forces balance every external load (global equilibrium: an independent sum, 1e-9 of the loads)."""
    system, case = _cradle_with_curves()
    op = opm.equilibrium(system, case)
    assert op.converged and op.iterations < 100
    total = sum(b.mass for b in system.all_bodies)
    ext = case.force_array - total * system.gravity * (case.acceleration_array + np.array([0, 0, 1.0]))
    ground = np.zeros(3)
    for m, ms, a in zip(system.mounts, op.mounts, opm._kinematics(
            opm._geometry(system, op.ratios), op.translations, op.quaternions).a):
        if m.base == "ground":
            ground += -a @ np.asarray(ms.force)  # the force the mount puts on what it carries
    np.testing.assert_allclose(ground, -ext, atol=1e-9 * np.abs(ext).max())
    assert op.modes is not None and np.all(op.frequencies_hz > 0)


def test_a_hard_stop_needs_load_stepping_and_converges(loaded):
    """A couple far beyond the stops (3x first gear) still converges, deep on the end segments."""
    case = LoadCase("abuse", torque=(0.0, 3 * 1807.0, 0.0))
    op = opm.equilibrium(loaded, case)
    assert op.converged
    assert any(any(ms.on_stop) for ms in op.mounts)
    r = opm.residual(loaded, case, op.translations, op.quaternions)
    assert np.abs(r[:3]).max() <= 1e-9 * 3 * 1807.0


# ---- the CLI ---------------------------------------------------------------------------------------------------

def test_static_json_pinned_keys(capsys):
    assert main(["static", "--example", "v6-diesel-loaded", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [c["name"] for c in out["cases"]] == ["wot-first-gear", "wot-reverse"]
    for c in out["cases"]:
        for key in ("name", "converged", "iterations", "cg_displacement", "bodies", "mounts", "frequencies_hz",
                    "mode_shapes", "kinetic_energy_percent"):
            assert key in c
        assert c["converged"] and len(c["cg_displacement"]) == 6 and len(c["frequencies_hz"]) == 6
        assert len(c["mode_shapes"]) == 6 and len(c["kinetic_energy_percent"]) == 6
        for m in c["mounts"]:
            assert len(m["deflection"]) == len(m["force"]) == len(m["tangent_rates"]) == len(m["limit_used"]) == 3
        assert c["bodies"][0]["displacement"] == c["cg_displacement"]
    # first gear rolls the engine about +Y, reverse about -Y
    assert out["cases"][0]["cg_displacement"][4] > 0 > out["cases"][1]["cg_displacement"][4]


def test_solve_case_gives_the_operating_point_modes(capsys, loaded):
    assert main(["solve", "--example", "v6-diesel-loaded", "--case", "wot-reverse", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    op = opm.equilibrium(loaded, "wot-reverse")
    np.testing.assert_allclose(out["frequencies_hz"], op.frequencies_hz, rtol=1e-10)


def test_vectorized_curve_evaluation_matches_the_curve(loaded):
    """The solver's vectorized curve evaluation against MountCurve.force_at / slope_at (the model's own,
    element by element), on random deflections and on every breakpoint: identical arithmetic, so 0 ulp."""
    geo = opm._geometry(loaded, loaded.static_ratios())
    rng = np.random.default_rng(3)
    samples = [rng.uniform(-0.02, 0.02, (len(loaded.mounts), 3)), np.zeros((len(loaded.mounts), 3))]
    k = len(loaded.mounts[0].curves[0].deflection)
    samples += [np.array([[m.curves[a].deflection[i] for a in range(3)] for m in loaded.mounts]) for i in range(k)]
    for d in samples:
        f, s, seg = opm._curve_eval(geo, d)
        for j, m in enumerate(loaded.mounts):
            for a, c in enumerate(m.curves):
                assert f[j, a] == c.force_at(d[j, a]) and s[j, a] == c.slope_at(d[j, a])
                assert seg[j, a] == c.segment(d[j, a])


def test_mount_forces_at_an_operating_point_are_the_derivative_of_the_transmitted_force():
    """solve --case's per-mode mount forces against central differences of each mount's exact global force
    A(q) f(d(q)) along each mode, on the loaded two-body cradle example (the engine's mounts sit on the
    cradle: a mode that turns the cradle turns their preload too).  Ratio 1, so that the table's dynamic
    rates are the curves' slopes; eps = 1e-7 stays on one curve segment: differences good to ~1e-8."""
    system, case = _cradle_with_curves()
    sol, op = opm.solve_at(system, case.name, ratio=1.0)
    assert np.allclose(op.ratios, 1.0)
    geo = opm._geometry(system, op.ratios)

    def forces(t, q):
        kin = opm._kinematics(geo, t, q)
        f, _, _ = opm._curve_eval(geo, kin.d)
        return np.einsum("mij,mj->mi", kin.a, f)  # (m, 3) global

    eps, n = 1e-7, system.n_bodies
    got = sol.mount_forces  # (modes, m, 4), normalized per mode
    between = [j for j, m in enumerate(system.mounts) if m.base != "ground"]
    assert between
    turned = 0.0
    for a in range(op.modes.vectors.shape[1]):
        v = op.modes.vectors[:, a].reshape(n, 6)
        plus = forces(op.translations + eps * v[:, :3], opm._quat_mul(opm._quat_from_rotvec(eps * v[:, 3:]),
                                                                       op.quaternions))
        minus = forces(op.translations - eps * v[:, :3], opm._quat_mul(opm._quat_from_rotvec(-eps * v[:, 3:]),
                                                                        op.quaternions))
        df = (plus - minus) / (2 * eps)
        res = np.linalg.norm(df, axis=1)
        np.testing.assert_allclose(got[a, :, :3], df / res.max(), atol=1e-6)
        np.testing.assert_allclose(got[a, :, 3], res / res.max(), atol=1e-6)
        turned = max(turned, np.abs(properties.preload_turn(sol.system, op.modes.vectors[:, [a]])[between]).max() / res.max())
    assert turned > 1e-3  # the preload's turn is a visible part of the table here (the test can fail without it)


def test_forced_response_mount_forces_at_an_operating_point_include_the_preload_turn():
    """frf at an operating point (the tangent system, damping none, ratio 1): each mount's transmitted force is
    the exact force's Jacobian (central differences of A(q) f(d(q)), eps = 1e-7) times the response, for the
    engine's mounts on the cradle too (whose preload turns with the cradle)."""
    from engsim.analysis import frf
    system, case = _cradle_with_curves()
    op = opm.equilibrium(system, case, ratio=1.0)
    ts = opm.tangent_system(op)
    geo = opm._geometry(system, op.ratios)

    def forces(t, q):
        kin = opm._kinematics(geo, t, q)
        f, _, _ = opm._curve_eval(geo, kin.d)
        return np.einsum("mij,mj->mi", kin.a, f).ravel()

    eps, n = 1e-7, system.n_bodies
    jac = np.empty((3 * system.n_mounts, 6 * n))
    for k in range(6 * n):
        e = np.zeros((n, 6))
        e.flat[k] = eps
        plus = forces(op.translations + e[:, :3], opm._quat_mul(opm._quat_from_rotvec(e[:, 3:]), op.quaternions))
        minus = forces(op.translations - e[:, :3], opm._quat_mul(opm._quat_from_rotvec(-e[:, 3:]), op.quaternions))
        jac[:, k] = (plus - minus) / (2 * eps)
    resp = frf.frequency_response(ts, frf.parse_excitation("torque:crank", ts), [3.0, 11.0], damping="none")
    for i in range(2):
        want = (jac @ resp.cg[i]).reshape(-1, 3)
        scale = np.abs(want).max()
        np.testing.assert_allclose(resp.mount_forces[i], want, rtol=0, atol=1e-6 * scale)
    # without the turn the engine mounts' forces would be off by more than that (the test can fail)
    turn = properties.preload_turn(ts, resp.cg.T)
    assert np.abs(turn).max() > 1e-4 * np.abs(resp.mount_forces).max()

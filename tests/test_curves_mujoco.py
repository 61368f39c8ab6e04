"""Mount curves in MuJoCo (engsim.sim.curves) and verify --case (engsim.sim.case_check).

Expected numbers come from closed forms inside the tests: the piecewise-linear interpolation of a
table with its end slopes continued (written here independently of MountCurve), and MuJoCo's own
passive forces read from qfrc_passive.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

import engsim
from engsim.cli import main
from engsim.model.system import EngineSystem, LoadCase, Mount, MountCurve, RigidBody
from engsim.sim import curves, operating
from engsim.sim import spec as mjcf
from engsim.sim.rollout import quat_from_rotvec
from engsim.sim.verify import VerifyOptions, linearize, verify

L = curves.ANCHOR_LENGTH
DATA = Path(__file__).parent / "data"


def table_force(x, d, f):
    """Independent reference: linear interpolation of (d, f) with the end slopes continued."""
    x = np.asarray(x, float)
    out = np.interp(x, d, f)
    lo = x < d[0]
    hi = x > d[-1]
    out[lo] = f[0] + (x[lo] - d[0]) * (f[1] - f[0]) / (d[1] - d[0])
    out[hi] = f[-1] + (x[hi] - d[-1]) * (f[-1] - f[-2]) / (d[-1] - d[-2])
    return out


def random_curve(rng, n_left, n_right, softening=True):
    """A valid curve: increasing deflections through 0, positive slopes (some decreasing: softening kinks)."""
    left = -np.cumsum(rng.uniform(0.002, 0.006, n_left))[::-1]
    right = np.cumsum(rng.uniform(0.002, 0.006, n_right))
    d = np.concatenate([left, [0.0], right])
    slopes = rng.uniform(1e4, 1e6, d.size - 1)
    if not softening:
        slopes = np.sort(slopes)
    f = np.concatenate([[0.0], np.cumsum(slopes * np.diff(d))])
    f -= f[n_left]
    return d, f


@pytest.mark.parametrize("seed", range(8))
def test_hinge_terms_equal_the_table_everywhere(seed):
    rng = np.random.default_rng(seed)
    d, f = random_curve(rng, int(rng.integers(0, 4)), int(rng.integers(1, 4)))
    if d[0] == 0.0:  # no point left of zero: give one so that the table has a left segment
        d, f = np.concatenate([[-0.004], d]), np.concatenate([[-0.004 * 3e5], f])
    terms = curves.hinge_terms(d, f)
    x = np.concatenate([np.linspace(d[0] - 0.02, d[-1] + 0.02, 2001), d])  # beyond both ends, the breakpoints
    expected = table_force(x, d, f)
    # sums of a few exact products: round-off of the largest force only
    assert np.max(np.abs(curves.stack_force(terms, x) - expected)) <= 1e-9 * np.abs(expected).max()
    # one term per slope change (the ends continue: no term), two at 0 only when the slopes differ there
    s = np.diff(f) / np.diff(d)
    changes = int(np.sum(s[1:] != s[:-1]))
    # (a kink at zero splits the centre term in two and counts as one of the changes)
    assert len(terms) == changes + 1


def test_pair_terms_carry_half_the_curve_each_way():
    c = MountCurve(deflection=(-0.012, -0.006, 0.0, 0.006, 0.010), force=(-9000, -1600, 0, 1600, 6000))
    a, b = curves.pair_terms(c)
    x = np.linspace(-0.03, 0.03, 301)
    ref = table_force(x, np.array(c.deflection), np.array(c.force))
    # stack A at extension x carries F(x)/2, stack B at extension -x carries -F(x)/2: A - B = F
    assert np.allclose(curves.stack_force(a, x) - curves.stack_force(b, -x), ref, rtol=0, atol=1e-9)


def one_mount_system(curve_axes, angles=(10.0, 20.0, 30.0), rates=(2e5, 1e5, 8e4)):
    return EngineSystem(body=RigidBody(mass=100.0, inertia=np.diag([5.0, 6.0, 7.0]), cg=(0.3, -0.1, 0.5)),
                        mounts=(Mount(position=(0.3, -0.1, 0.5), rates=rates, angles_deg=angles,
                                      curves=curve_axes, name="m1"),))


CURVE = MountCurve(deflection=(-0.012, -0.006, 0.0, 0.006, 0.010), force=(-9000, -1600, 0, 1600, 6000))
SOFT = MountCurve(deflection=(-0.01, 0.0, 0.004, 0.01), force=(-900, 0, 1200, 1500))  # softening at +4 mm


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_mujoco_force_equals_the_table_along_each_axis(axis):
    """Move the mount point along one local axis (both signs, beyond both ends): MuJoCo's passive force
    along that axis equals the table interpolation, and engsim's reading of MuJoCo's tendons too."""
    row = [None, None, None]
    row[axis] = CURVE if axis != 1 else SOFT
    c = row[axis]
    system = one_mount_system(tuple(row))
    model = mjcf.build_model(system, curves=True, visual=False, damping=False)
    data = mujoco.MjData(model)
    ax = mjcf.mount_axes(system)[0]
    slopes = [float(np.max(r.slopes)) if r is not None else system.mounts[0].rates[j] / 1.4
              for j, r in enumerate(system.mounts[0].curves)]
    xs = np.concatenate([np.linspace(c.deflection[0] - 0.02, c.deflection[-1] + 0.02, 81), c.deflection])
    expected = table_force(xs, np.array(c.deflection), np.array(c.force))
    for x, want in zip(xs, expected):
        data.qpos[:3] = system.body.cg_array + x * ax[axis]
        data.qpos[3:7] = [1, 0, 0, 0]
        mujoco.mj_forward(model, data)
        got = -data.qfrc_passive[:3]
        # the other axes' pairs, moved across by |x|, push back at third order: slope * |x|^3 / (2 L^2)
        # (curves module docstring); plus the round-off of 100 m lengths (1e-14 m times the slope)
        tol = max(slopes) * (abs(x) ** 3 / L ** 2 + 1e-13) + 1e-9 * abs(want)
        assert abs(got @ ax[axis] - want) <= tol, (x, got @ ax[axis], want)
        assert np.linalg.norm(got - (got @ ax[axis]) * ax[axis]) <= tol
        read = curves.mount_local_forces(model, data, system)[0]
        assert abs(read[axis] - want) <= tol


def test_no_band_end_is_zero_and_each_tendon_obeys_the_dead_band_law():
    """The band end standing for minus infinity is a positive length (MuJoCo 4.1 and later give a tendon of
    negative stiffness whose band starts at 0 no force at all: the softening terms vanished), and MuJoCo's
    tension of every curve tendon, at lengths below, inside and above its band, is k * dead(len; lo, hi)."""
    system = one_mount_system((SOFT, CURVE, SOFT))
    model = mjcf.build_model(system, curves=True, visual=False, damping=False)
    bands = np.asarray(model.tendon_lengthspring)
    assert bands.min() > 0 and np.all(bands[:, 1] >= bands[:, 0])
    assert np.any(model.tendon_stiffness < 0)  # the softening kinks are there
    # one tendon at a time on a bare slide: MuJoCo's own force at lengths below, in and above each band
    xml = """<mujoco><option gravity="0 0 0"/><worldbody><site name="a"/>
      <body name="b" pos="{x} 0 0"><joint type="slide" axis="1 0 0"/><geom size=".1" mass="1"/><site name="s"/></body>
      </worldbody><tendon><spatial stiffness="{k!r}" springlength="{lo!r} {hi!r}"><site site="a"/><site site="s"/>
      </spatial></tendon></mujoco>"""
    for k, (lo, hi) in zip(model.tendon_stiffness, bands):
        for x in (lo - 0.004, (lo + hi) / 2, hi + 0.004):
            m = mujoco.MjModel.from_xml_string(xml.format(x=x, k=float(k), lo=float(lo), hi=float(hi)))
            d = mujoco.MjData(m)
            mujoco.mj_forward(m, d)
            want = -k * (max(x - hi, 0.0) + min(x - lo, 0.0))  # the force on the slide: minus the tension
            assert abs(d.qfrc_passive[0] - want) <= 1e-9 * abs(k) * max(1.0, abs(x)), (k, lo, hi, x)


def test_softening_front_mounts_verify_at_the_lifted_case(capsys):
    """Four mounts, the two front ones softening past 4 mm, a 3600 N lift that takes them into the softening
    segment: Newton's equilibrium, MuJoCo's settled one and the tangent frequencies agree (verify --case)."""
    path = DATA / "curves" / "softening-front.toml"
    assert main(["verify", str(path), "--case", "lift", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["passed"] is True
    forces = np.asarray(doc["equilibrium"]["mujoco_forces"])  # (mount, P Q R) N, MuJoCo's own tendons
    # the compression axes are vertical: together they carry the lift less the weight, 3600 - 100 * 9.8 N
    assert abs(forces[:, 0].sum() - (3600.0 - 100.0 * 9.8)) <= 1e-6 * 2620.0
    # the front mounts sit on the softening segment of their table (800 N at 4 mm to 1000 N at 10 mm)
    assert np.all((forces[:2, 0] > 800.0) & (forces[:2, 0] < 1000.0))


def test_the_pair_follows_the_pinned_model_off_axis():
    """Deflection = the point's motion in the mount's axes: with a motion across the axis too, the force along
    the axis is still F(delta) (the pair's second-order terms cancel) away from the kinks."""
    system = one_mount_system((CURVE, None, None))
    model = mjcf.build_model(system, curves=True, visual=False, damping=False)
    data = mujoco.MjData(model)
    ax = mjcf.mount_axes(system)[0]
    across = 0.008 * ax[1] - 0.005 * ax[2]
    e = float(np.linalg.norm(across)) ** 2 / (2 * L)  # the second-order length change, 4.5e-7 m
    for delta in (-0.02, -0.009, -0.003, 0.002, 0.008, 0.02):  # >= 1 mm from every kink (e << 1 mm)
        data.qpos[:3] = system.body.cg_array + delta * ax[0] + across
        mujoco.mj_forward(model, data)
        f = -data.qfrc_passive[:3] @ ax[0]
        want = float(CURVE.force_at(delta))
        # third order: slopes * |u|^3 / L^2 (1e6 * 1e-5 / 1e4 = 1e-3 N at most here)
        assert abs(f - want) <= 1.2e6 * (np.linalg.norm(across) + abs(delta)) ** 3 / L ** 2 + 1e-6, (delta, f, want)
        assert e < 1e-6


def test_linear_curves_give_todays_model(v6):
    """No curves (every axis the line of rate / 1.4) against today's tendon model at static rates: the same
    linearization at rest (to central-difference round-off), the same small free vibration."""
    today = mjcf.build_model(v6, rate_scale=1 / 1.4, damping=False, visual=False)
    paired = mjcf.build_model(v6, curves=True, damping=False, visual=False)
    cg = mjcf.reference_positions(v6)
    m1, k1 = linearize(today, cg)
    m2, k2 = linearize(paired, cg)
    assert np.array_equal(m1, m2)
    # central differences with eps = 1e-6 of 100 m tendon lengths (ulp 1.4e-14 m): 1.4e-8 relative at worst
    assert np.linalg.norm(k1 - k2) <= 1.4e-8 * np.linalg.norm(k1)
    # the same curves given explicitly as straight lines build the same tendons
    explicit = dataclasses.replace(v6, mounts=tuple(dataclasses.replace(
        m, curves=tuple(MountCurve.linear(r / 1.4) for r in m.rates)) for m in v6.mounts))
    m3 = mjcf.build_model(explicit, curves=True, damping=False, visual=False)
    assert np.allclose(m3.tendon_stiffness, paired.tendon_stiffness, rtol=1e-15, atol=0)
    assert np.array_equal(m3.tendon_lengthspring, paired.tendon_lengthspring)
    from engsim.sim import rollout as simulate
    x0 = np.array([[1e-4, -5e-5, 8e-5, 1e-4, -1e-4, 5e-5]])
    a = simulate.run(today, cg, x0, nstep=300)
    b = simulate.run(paired, cg, x0, nstep=300)
    # the single tendon's second-order terms are of relative size |u| / L = 1e-6 of the motion
    assert np.abs(a.x - b.x).max() <= 3e-6 * np.abs(a.x).max()


def test_generated_mjcf_carries_the_curves(tmp_path):
    """engsim mjcf of the loaded example: plain MuJoCo reading the file gives the curves' forces."""
    path = tmp_path / "loaded.xml"
    assert main(["mjcf", "--example", "v6-diesel-loaded", "-o", str(path)]) == 0
    system = engsim.read_input(engsim.example_path("v6-diesel-loaded"))
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, "mount1_compression_a0") >= 0
    # the file keeps engsim's numbers at full precision: the same tendons as the model built in memory
    direct = mjcf.build_model(system, curves=True, visual=False)
    assert np.array_equal(model.tendon_lengthspring, direct.tendon_lengthspring)
    assert np.array_equal(model.tendon_stiffness, direct.tendon_stiffness)
    assert np.array_equal(model.tendon_damping, direct.tendon_damping)
    rng = np.random.default_rng(3)
    cg = mjcf.reference_positions(system)
    for _ in range(5):
        x = rng.normal(size=6) * np.array([0.01, 0.01, 0.01, 0.02, 0.02, 0.02])
        data.qpos[:3] = cg[0] + x[:3]
        data.qpos[3:7] = quat_from_rotvec(x[3:])
        mujoco.mj_forward(model, data)
        got = curves.mount_local_forces(model, data, system)
        defl = operating.mount_kinematics(system, np.array(data.qpos)).deflection
        want = np.array([[m.curves[j].force_at(defl[i, j]) for j in range(3)] for i, m in enumerate(system.mounts)])
        # the pair's error, |slope change| * |u|^2 / (2 L) within that of a kink, else third order
        assert np.abs(got - want).max() <= 1e-3 * np.abs(want).max() + 1.0


def test_operating_point_in_mujoco_matches_newton(v6):
    """A torque case on the linear V-6: MuJoCo's own equilibrium (Newton on its forces) and the analytic
    Newton solution agree; MuJoCo's spatial linearization there is the analytic static tangent."""
    from engsim.analysis.operating_point import equilibrium
    case = LoadCase(name="t", torque=(0.0, 1500.0, 0.0), force=(200.0, 0.0, 0.0), acceleration_g=(0.2, 0.0, 0.0))
    system = dataclasses.replace(v6, load_cases=(case,))
    op = equilibrium(system, case)
    model = operating.case_model(system, gravity=True)
    wrench = operating.case_wrench(system, case)
    q, _, res = operating.solve_equilibrium(model, system, wrench)
    assert res <= 1e-11
    # tendon pairs: relative errors |u|^2 / L^2 ~ 1e-7 (3 cm deflections on 100 m anchors)
    assert np.abs(operating.spatial_difference(q, model.qpos0, 1) - op.displacement).max() <= 1e-7
    m, k = operating.linearize_at(model, q, wrench)
    assert np.linalg.norm(m - op.mass_matrix) <= 1e-9 * np.linalg.norm(op.mass_matrix)
    assert np.linalg.norm(k - op.static_stiffness) <= 1e-6 * np.linalg.norm(op.static_stiffness)
    assert np.linalg.norm(k - k.T) > 1e-4 * np.linalg.norm(k)  # the global-axes couple: not symmetric


def test_verify_case_in_process(v6):
    case = LoadCase(name="wot", torque=(0.0, 1800.0, 0.0))
    system = dataclasses.replace(v6, load_cases=(case,))
    r = verify(system, VerifyOptions(case="wot"))
    assert r.passed, r.failures
    assert r.equilibrium.rel_error <= 1e-3 and r.linear.stiffness_rel_error <= 1e-6
    assert all(abs(m.rel_error) <= 1e-4 for m in r.modes) and len(r.modes) == 6
    json.dumps(r.to_dict(), allow_nan=False)


def test_verify_unknown_case_is_bad_input(capsys):
    assert main(["verify", "--example", "v6-diesel-loaded", "--case", "nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nope" in err[0] and "wot-first-gear" in err[0]


@pytest.mark.slow
def test_verify_case_on_the_bundled_example(capsys):
    assert main(["verify", "--example", "v6-diesel-loaded", "--case", "wot-first-gear", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["passed"] and out["case"] == "wot-first-gear"
    assert out["equilibrium"]["rel_error"] <= 1e-3
    assert out["linearized"]["stiffness_rel_error"] <= 1e-6 and out["linearized"]["freq_rel_error"] <= 1e-4
    assert len(out["dynamic_tangent_hz"]) == 6
    assert main(["verify", "--example", "v6-diesel-loaded", "--case", "wot-reverse"]) == 0
    assert "PASSED" in capsys.readouterr().out


def test_mounts_between_bodies_read_the_same_in_mujoco_and_in_the_kinematics():
    """The cradle example (mounts engine-on-cradle and cradle-on-ground) at its weight's equilibrium: the
    forces read from MuJoCo's tendons equal the curves at the pinned deflections (axes turned with the base)."""
    system = engsim.read_input(engsim.example_path("v6-diesel-cradle"))
    model = operating.case_model(system, gravity=True)
    q, _, res = operating.solve_equilibrium(model, system, np.zeros((2, 6)))
    assert res <= operating.EQUILIBRIUM_RTOL
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    got = curves.mount_local_forces(model, data, system)
    defl = operating.mount_kinematics(system, q).deflection
    want = np.array([[c.force_at(defl[i, j]) if c is not None else 0.0 for j, c in enumerate(row)]
                     for i, row in enumerate(curves.axis_curves(system))])
    # the tendon pairs' relative error |u|^2 / L^2 (1e-8 for 10 mm) of forces up to ~1 kN
    assert np.abs(got - want).max() <= 1e-8 * np.abs(want).max() + 1e-6


@pytest.mark.slow
def test_verify_case_two_bodies():
    """12 DOF: the engine on its cradle under a drive torque and a vehicle acceleration."""
    system = engsim.read_input(engsim.example_path("v6-diesel-cradle"))
    system = dataclasses.replace(system, load_cases=(LoadCase(name="t", torque=(0.0, 900.0, 0.0),
                                                              acceleration_g=(0.3, 0.0, 0.0)),))
    r = verify(system, VerifyOptions(case="t"))
    assert r.passed, r.failures
    assert len(r.modes) == 12
    # RK4 at 1 ms shortens the 61 Hz period by (omega h)^4 / 120 = 1.8e-4: reported, and the pass test is
    # against the RK4-integrated mode (within 1e-7 here)
    assert r.modes[-1].rel_error < -1e-4 and abs(r.modes[-1].integrator_rel_error) <= 1e-6

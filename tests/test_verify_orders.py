"""The crank train built mechanically in MuJoCo (engsim.sim.crank_train) and its checks
(engsim.sim.verify_orders, ``engsim verify --orders``, ``engsim mjcf --crank-train``).

The expected values come from the analytic side (engsim.analysis.excitation, engsim.analysis.orders), which
these MuJoCo models do not use: MuJoCo computes the motion of the mechanism from its bodies, joints and
constraints, and the load from its momentum.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import mujoco
import numpy as np
import pytest
from scipy.integrate import quad

from engsim.analysis.excitation import excitation
from engsim.examples import example_path
from engsim.io.crank_train import read_crank_train
from engsim.sim.crank_train import SHAFT_RADIUS, ExactRods, build_crank_train_spec, mean_mass
from engsim.sim.verify_orders import (EXCITATION_RTOL, MOUNT_RTOL, VerifyOrdersOptions, free_mount_forces,
                                      held_fixed_loads, scaled_excitation, verify_orders)
from engsim.workflows.inputs import read_input

ENGSIM = [sys.executable, "-m", "engsim"]


@pytest.fixture(scope="module")
def i4():
    path = example_path("i4-lanchester")
    system = read_input(path)
    return system, read_crank_train(path, system)


@pytest.fixture(scope="module")
def one_cylinder(i4):
    """The inline four's first cylinder alone, with its gas (a fast held-fixed run)."""
    system, ct = i4
    return system, dataclasses.replace(ct, cylinders=ct.cylinders[:1], balance_shafts=())


ORDERS = (0.5, 1.0, 1.5, 2.0)


@pytest.fixture(scope="module")
def held(one_cylinder):
    system, ct = one_cylinder
    loads, info = held_fixed_loads(system, ct, 3000.0, ORDERS, steps_per_period=50)
    return loads, info


def test_mean_mass_is_the_pistons_and_shafts(i4):
    """The mechanism's mean mass and first moment, against sums and a quadrature done here: each piston at
    its mean distance ``r <s/r>`` along its axis, ``<s/r> = (1/2pi) int cos + sqrt(1/lam^2 - sin^2)``; each
    balance shaft's unbalance at its axis on average."""
    system, ct = i4
    mm = mean_mass(system, ct)
    n = len(ct.cylinders)
    shafts = sum(s.mass_radius / SHAFT_RADIUS for s in ct.balance_shafts)
    crank_base = 1e-3  # the crankshaft's nominal mass on its axis (module constant, documented there)
    assert mm.mass == pytest.approx(n * ct.reciprocating_mass + shafts + crank_base, rel=1e-12)
    lam = ct.lam
    mean_s = quad(lambda t: np.cos(t) + np.sqrt(1 / lam ** 2 - np.sin(t) ** 2), 0, 2 * np.pi)[0] / (2 * np.pi)
    cg = system.body.cg_array
    first = sum(ct.reciprocating_mass * (ct.point(c.offset) - cg + ct.radius * mean_s * c.axis_array)
                for c in ct.cylinders)
    first = first + sum(s.mass_radius / SHAFT_RADIUS * (np.array(s.position) - cg) for s in ct.balance_shafts)
    first = first + crank_base * (ct.crank_centre_array - cg)
    # 720 samples a cycle of a smooth periodic function: the mean is exact to round-off
    np.testing.assert_allclose(mm.first_moment, first, rtol=0, atol=1e-12)


def test_free_model_keeps_the_measured_mass(i4):
    """The body's own mass plus the mechanism's is the measured mass, and the model's total C.G. at its mean
    is the measured C.G. (the reduction's purpose)."""
    system, ct = i4
    spec, mech = build_crank_train_spec(system, ct)
    model = spec.compile()
    body = model.body(ct.body).id
    assert model.body_subtreemass[body] == pytest.approx(system.body.mass, rel=1e-12)
    assert len(mech.pistons) == 4 and len(mech.shafts) == 2 and len(mech.actuators) == 3
    # the rods start at their length: each tendon's length at qpos0 is con_rod
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    lengths = [data.ten_length[model.tendon(r).id] for r in mech.rods]
    np.testing.assert_allclose(lengths, ct.con_rod, rtol=1e-12)


# One cylinder, unbalanced (its largest order is its own inertia and gas load): at 720 steps a cycle (50 per
# period of order 2, rounded up to the pressure curve's rows) measured 2.2e-10 (forces) and 3.6e-9 (moments)
# of the largest order (the earlier flywheel and three-step extrapolation: 8.7e-7 and 2.3e-6); 1e-7 leaves
# margin for another platform's round-off, and a 1 percent error in the physics (below) is 1e-2.
HELD_RTOL = 1e-7


def test_held_fixed_reaction_equals_the_excitation(one_cylinder, held):
    system, ct = one_cylinder
    loads, info = held
    analytic = np.array([o.load for o in excitation(system, ct, 3000.0, ORDERS).orders])
    f_ref = np.abs(analytic[:, :3]).max()
    m_ref = np.abs(analytic[:, 3:]).max()
    assert np.abs(loads[:, :3] - analytic[:, :3]).max() <= HELD_RTOL * f_ref
    assert np.abs(loads[:, 3:] - analytic[:, 3:]).max() <= HELD_RTOL * m_ref
    # the driveline's torque holds the speed exactly (to round-off)
    assert info["speed_deviation"] < 1e-12


def test_held_fixed_check_fails_a_wrong_reciprocating_mass(one_cylinder, held):
    """The same MuJoCo loads against the excitation of a piston 1 percent too heavy: the check can fail."""
    system, ct = one_cylinder
    loads, _ = held
    wrong = dataclasses.replace(ct, reciprocating_mass=1.01 * ct.reciprocating_mass)
    analytic = np.array([o.load for o in excitation(system, wrong, 3000.0, ORDERS).orders])
    f_ref = np.abs(analytic[:, :3]).max()
    assert np.abs(loads[:, :3] - analytic[:, :3]).max() > HELD_RTOL * f_ref


def _rod_length_error(system, ct, rpm, steps_per_turn, exact):
    """The rods' largest length error (m) over the second half of a held-fixed turn, from exact kinematics."""
    from engsim.sim.verify_orders import start_mechanism
    w = 2 * np.pi * rpm / 60.0
    dt = 2 * np.pi / w / steps_per_turn
    spec, mech = build_crank_train_spec(system, ct, held_fixed=True, timestep=dt)
    model = spec.compile()
    data = mujoco.MjData(model)
    start_mechanism(model, data, ct, mech, w, exact_rods=exact)
    tendons = [model.tendon(r).id for r in mech.rods]
    worst = 0.0
    rods = ExactRods(model, mech)
    with rods.installed() if exact else _nothing():
        for step in range(steps_per_turn):
            mujoco.mj_step(model, data)
            if step >= steps_per_turn // 2:
                mujoco.mj_fwdPosition(model, data)
                worst = max(worst, float(np.abs(data.ten_length[tendons] - ct.con_rod).max()))
    return worst


class _nothing:
    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False


def test_exact_rods_keep_the_rods_at_their_length(i4):
    """MuJoCo's soft rod constraints alone run stretched by their centripetal term over their stiffness,
    ``r w^2 (1 + lam) / K`` at top dead centre with ``K = (CONSTRAINT_RATE / dt)^2``: about 1.4e-5 m for the
    inline four at 3000 rpm and 800 steps a turn.  With ExactRods the rods keep ``con_rod`` (measured 1.5e-8 m;
    bound 2e-7 m, 2e-6 of the stroke: ten times the measured, and 70 times under the error without it)."""
    system, ct = i4
    from engsim.sim.crank_train import CONSTRAINT_RATE
    w = 2 * np.pi * 3000.0 / 60.0
    k = (CONSTRAINT_RATE * 800 / (2 * np.pi / w)) ** 2
    soft = ct.radius * w ** 2 * (1 + ct.lam) / k  # the stretch at top dead centre, closed form
    without = _rod_length_error(system, ct, 3000.0, 800, exact=False)
    # 5 percent: quasi-static (the turn moves 0.008 rad a step against the constraint's 0.5), the rest the soft
    # constraint's impedance
    assert without == pytest.approx(soft, rel=0.05)
    assert _rod_length_error(system, ct, 3000.0, 800, exact=True) < 2e-7


def test_free_check_keeps_the_crank_inertia_in_the_body():
    """A rotating unbalance alone (0.5 kg at crank radius on the first throw) with a heavy crankshaft
    (``rotating_inertia`` 0.35 kg*m^2): each mount's first-order force free on the mounts equals the analytic
    order response, in which ``J`` is part of the body's roll inertia and ``J w`` couples it gyroscopically.
    The drive holds the crank's speed relative to the body, so it also turns the crank with the body's roll;
    without the body's copy of ``J`` (GHOST_INERTIA) the body's roll inertia is short by ``J`` and this
    measured 9.8e-3 on the V-6 at 3000 rpm; with it 3.5e-5.  Bound 1e-3 (the free check's own target)."""
    path = example_path("v6-diesel-crank")
    system = read_input(path)
    ct = read_crank_train(path, system)
    cylinders = tuple(dataclasses.replace(c, rotating_mass=0.5 if i == 0 else 0.0) for i, c in enumerate(ct.cylinders))
    ct = dataclasses.replace(ct, cylinders=cylinders, reciprocating_mass=0.0, gas=None, balance_shafts=(),
                             counterweights=(), rotating_inertia=0.35)
    forces, analytic, _ = free_mount_forces(system, ct, 3000.0, (1.0,), cycles=2)
    ref = np.abs(analytic.mount_forces[0]).max()
    assert np.abs(forces - analytic.mount_forces[0]).max() <= 1e-3 * ref


def test_options_are_checked():
    with pytest.raises(Exception, match="mount_rtol"):
        VerifyOrdersOptions(mount_rtol=0.0)
    with pytest.raises(Exception, match="steps_per_period"):
        VerifyOrdersOptions(steps_per_period=0)
    with pytest.raises(Exception, match="free_amplitudes"):
        VerifyOrdersOptions(free_amplitudes=(1.0, 1.0))
    with pytest.raises(Exception, match="free_amplitudes"):
        VerifyOrdersOptions(free_amplitudes=(1.0, -0.5))


def test_scaled_excitation_scales_every_order(i4):
    """The free check's half-amplitude run: every source of the excitation times the scale, so the analytic
    excitation (linear in the masses and the pressure) is exactly that times the full one, part by part;
    ``rotating_inertia`` (the linear system's) is left as it is."""
    system, ct = i4
    half = scaled_excitation(ct, 0.5)
    assert half.rotating_inertia == ct.rotating_inertia
    full = excitation(system, ct, 1800.0, ORDERS)
    scaled = excitation(system, half, 1800.0, ORDERS)
    for a, b in zip(full.orders, scaled.orders):
        np.testing.assert_allclose(b.load, 0.5 * a.load, rtol=0, atol=1e-12 * np.abs(a.load).max())
    assert scaled_excitation(ct, 1.0) is ct


def _cli(*args, cwd=None):
    return subprocess.run([*ENGSIM, *args], capture_output=True, text=True, cwd=cwd, timeout=300)


def test_verify_orders_without_crank_train_is_bad_input():
    r = _cli("verify", "--example", "v6-diesel", "--orders", "800")
    assert r.returncode == 2
    assert r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "crank_train" in lines[0] and "Traceback" not in r.stderr


def test_verify_orders_rejects_a_bad_rpm():
    r = _cli("verify", "--example", "i4-lanchester", "--orders", "-5")
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "--orders" in r.stderr


def test_mjcf_crank_train_writes_the_mechanism(tmp_path):
    out = tmp_path / "i4.xml"
    r = _cli("mjcf", "--example", "i4-lanchester", "--crank-train", "-o", str(out))
    assert r.returncode == 0, r.stderr
    assert str(out) in r.stderr  # it names what it wrote
    model = mujoco.MjModel.from_xml_path(str(out))
    assert model.body("crankshaft").id > 0 and model.neq == 4 and model.nu == 3
    r = _cli("mjcf", "--example", "v6-diesel", "--crank-train", "-o", str(tmp_path / "v6.xml"))
    assert r.returncode == 2 and not (tmp_path / "v6.xml").exists()
    assert len(r.stderr.strip().splitlines()) == 1


@pytest.mark.slow
# The cradle example at 3000 rpm only: its crank train is the V-6's (checked at both speeds above), and 3000 rpm
# is where its free check measured worst before the zero-amplitude extrapolation (5.6e-3); the suite's time
# budget keeps the idle case (2.7e-6 measured) to the docs' table.
@pytest.mark.parametrize("name, rpm", [("i4-lanchester", 800.0), ("i4-lanchester", 3000.0),
                                       ("v6-diesel-crank", 750.0), ("v6-diesel-crank", 3000.0),
                                       ("v6-diesel-cradle-crank", 3000.0)])
def test_verify_orders_on_the_examples(name, rpm):
    """Both checks at their tolerances (EXCITATION_RTOL, MOUNT_RTOL: the measured floors they rest on are in
    engsim.sim.verify_orders) on the examples at idle and 3000 rpm."""
    path = example_path(name)
    system = read_input(path)
    result = verify_orders(system, read_crank_train(path, system), rpm)
    assert result.held_fixed.tolerance == EXCITATION_RTOL and result.free.tolerance == MOUNT_RTOL
    assert result.passed


def test_cycle_steps_fall_on_the_pressure_curves_rows(i4):
    """The held-fixed run's steps per cycle: a whole multiple of the pressure curve's rows (1 degree over a
    720-degree cycle: 720), at least the minimum asked; without gas, the minimum itself."""
    from engsim.sim.verify_orders import _cycle_steps
    _, ct = i4
    assert _cycle_steps(ct, 400) == 720
    assert _cycle_steps(ct, 721) == 1440
    assert _cycle_steps(dataclasses.replace(ct, gas=None), 401) == 401


# RK4 is of fourth order: halving the step divides its error by 16 (measured on the V-6 at 3000 rpm, its
# third order force: 4.87e-6 N at 811 steps, 3.03e-7 N at 1621, a ratio of 16.1; its sixth, 16.1).  The
# earlier rods, stabilized at 0.5 / dt, halved it (ratio 2: 1.0e-2, 5.0e-3, 2.5e-3 of the inline four's
# largest order at 400, 800, 1600 steps).  Bounds 12 to 20: fourth order, not third (8) or fifth (32).
RK4_RATIO = (12.0, 20.0)


@pytest.mark.slow
def test_held_fixed_error_falls_as_rk4_in_the_step():
    path = example_path("v6-diesel-crank")
    system = read_input(path)
    ct = read_crank_train(path, system)
    orders = (3.0, 6.0)
    analytic = np.array([o.load for o in excitation(system, ct, 3000.0, orders).orders])
    coarse, info = held_fixed_loads(system, ct, 3000.0, orders, steps_per_period=50)
    fine, info2 = held_fixed_loads(system, ct, 3000.0, orders, steps_per_period=100)
    assert info2["timestep"] == pytest.approx(info["timestep"] / 2, rel=1e-12)
    ratio = np.abs(coarse[:, :3] - analytic[:, :3]).max(axis=1) / np.abs(fine[:, :3] - analytic[:, :3]).max(axis=1)
    assert np.all((ratio > RK4_RATIO[0]) & (ratio < RK4_RATIO[1])), ratio
    # and at the check's own step (100 per period) within its tolerance, of the largest order force
    assert np.abs(fine[:, :3] - analytic[:, :3]).max() <= EXCITATION_RTOL * np.abs(analytic[:, :3]).max()
    assert info2["speed_deviation"] < 1e-12  # the driveline's torque holds the speed exactly


@pytest.mark.parametrize("name", ["i4-lanchester", "v6-diesel-crank"])
def test_the_stage_pressures_equal_the_curves_weighted_sum(name):
    """The per-stage gas pressure (one interpolation of the curves' sum tabulated at the run's rpm) equals the
    definition, each curve interpolated periodically and weighted by rpm, at any angle (several cycles, both
    signs) and rpm (on and between the curves'): round-off (1e-14 of the largest pressure)."""
    from engsim.sim.crank_train import pressures
    path = example_path(name)
    ct = read_crank_train(path, read_input(path))
    tdc = np.array([c.tdc_deg for c in ct.cylinders])
    for rpm in (*ct.gas.rpm, 1234.5, 50.0, 9000.0):
        w = ct.gas.weights([rpm])[0]
        for phi in np.linspace(-30.0, 45.0, 501):
            want = sum(wj * c.at(np.rad2deg(phi) - tdc, ct.cycle_deg) for wj, c in zip(w, ct.gas.curves))
            np.testing.assert_allclose(pressures(ct, rpm, phi), want, rtol=0, atol=1e-14 * np.abs(want).max())

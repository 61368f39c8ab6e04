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
from engsim.sim.crank_train import SHAFT_RADIUS, build_crank_train_spec, mean_mass
from engsim.sim.verify_orders import EXCITATION_RTOL, MOUNT_RTOL, VerifyOrdersOptions, held_fixed_loads, verify_orders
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
    loads, info = held_fixed_loads(system, ct, 3000.0, ORDERS, steps_per_period=200)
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


# The rods' soft constraints move the pistons off the rigid crank-slider by ~(w_k dt / 0.5)^2; after the
# Richardson extrapolation over dt and dt/2 the error measured at 200 steps per period of order 2 is about
# 4e-5 of the largest order: 1e-3 leaves margin and still fails a 1 percent error in the physics (below).
HELD_RTOL = 1e-3


def test_held_fixed_reaction_equals_the_excitation(one_cylinder, held):
    system, ct = one_cylinder
    loads, info = held
    analytic = np.array([o.load for o in excitation(system, ct, 3000.0, ORDERS).orders])
    f_ref = np.abs(analytic[:, :3]).max()
    m_ref = np.abs(analytic[:, 3:]).max()
    assert np.abs(loads[:, :3] - analytic[:, :3]).max() <= HELD_RTOL * f_ref
    assert np.abs(loads[:, 3:] - analytic[:, 3:]).max() <= HELD_RTOL * m_ref
    # the flywheel holds the speed: the crank torque changes it by T / (J k w^2) ~ 1e-9
    assert info["speed_deviation"] < 1e-6


def test_held_fixed_check_fails_a_wrong_reciprocating_mass(one_cylinder, held):
    """The same MuJoCo loads against the excitation of a piston 1 percent too heavy: the check can fail."""
    system, ct = one_cylinder
    loads, _ = held
    wrong = dataclasses.replace(ct, reciprocating_mass=1.01 * ct.reciprocating_mass)
    analytic = np.array([o.load for o in excitation(system, wrong, 3000.0, ORDERS).orders])
    f_ref = np.abs(analytic[:, :3]).max()
    assert np.abs(loads[:, :3] - analytic[:, :3]).max() > HELD_RTOL * f_ref


def test_options_are_checked():
    with pytest.raises(Exception, match="mount_rtol"):
        VerifyOrdersOptions(mount_rtol=0.0)
    with pytest.raises(Exception, match="steps_per_period"):
        VerifyOrdersOptions(steps_per_period=0)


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
@pytest.mark.parametrize("name, rpm", [("i4-lanchester", 800.0), ("i4-lanchester", 3000.0),
                                       ("v6-diesel-crank", 750.0), ("v6-diesel-crank", 3000.0)])
@pytest.mark.xfail(strict=True, reason="not yet at the pinned tolerances (measured): held fixed, the rods' soft "
                                       "constraints leave ~2e-5 of a piston order, 4e-4 to 1.3e-3 of these "
                                       "balanced engines' largest free force; free, 3e-3 to 5e-2 of the largest "
                                       "order force (that error, the start transient at orders near a mode, and "
                                       "a 1e-2 difference at order 1 with the rotating inertia, unresolved)")
def test_verify_orders_on_the_examples(name, rpm):
    """Both checks at the pinned tolerances (EXCITATION_RTOL, MOUNT_RTOL) on the examples at idle and 3000."""
    path = example_path(name)
    system = read_input(path)
    result = verify_orders(system, read_crank_train(path, system), rpm)
    assert result.held_fixed.tolerance == EXCITATION_RTOL and result.free.tolerance == MOUNT_RTOL
    assert result.passed

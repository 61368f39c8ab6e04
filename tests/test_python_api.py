"""The Python API without files (the pinned example): a system built in code, optimized, verified and
calibrated through the top-level names, each result checked against an independent computation."""

from __future__ import annotations

import sys

import numpy as np
import pytest

import engsim

#: The mass-normalized modes of the system in code are recomputed here from M and K with scipy's
#: generalized symmetric solver: agreement to round-off of a 6 x 6 problem whose entries span 1e0..1e6.
EIGEN_RTOL = 1e-9


def _system() -> engsim.EngineSystem:
    """A 150 kg engine on four mounts, built in code (SI): two vertical front mounts, two inclined rear."""
    body = engsim.RigidBody(mass=150.0, cg=(0.0, 0.0, 0.30),
                            inertia=np.array([[6.0, 0.0, -0.4], [0.0, 8.0, 0.0], [-0.4, 0.0, 5.0]]))
    mounts = (
        engsim.Mount(name="mount1", position=(0.35, 0.25, 0.10), rates=(2.0e5, 1.0e5, 1.0e5)),
        engsim.Mount(name="mount2", position=(0.35, -0.25, 0.10), rates=(2.0e5, 1.0e5, 1.0e5)),
        engsim.Mount(name="mount3", position=(-0.30, 0.20, 0.15), rates=(1.5e5, 0.8e5, 0.8e5),
                     angles_deg=(0.0, 30.0, 0.0)),
        engsim.Mount(name="mount4", position=(-0.30, -0.20, 0.15), rates=(1.5e5, 0.8e5, 0.8e5),
                     angles_deg=(0.0, 30.0, 0.0)),
    )
    return engsim.EngineSystem(body=body, mounts=mounts, gravity=9.81)


def test_import_engsim_loads_neither_mujoco_nor_scipy():
    import subprocess
    code = ("import sys, engsim; s = engsim.solve(engsim.read_input(engsim.example_path('v6-diesel'))); "
            "print('mujoco' in sys.modules, 'scipy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]


def test_a_system_in_code_solves_to_the_independent_eigenproblem():
    import scipy.linalg
    from engsim.analysis import linear
    system = _system()
    sol = engsim.solve(system)
    m, k = linear.mass_matrix(system), linear.stiffness_matrix(system)
    w2 = scipy.linalg.eigh(k, m, eigvals_only=True)
    np.testing.assert_allclose(sol.frequencies_hz, np.sqrt(w2) / (2 * np.pi), rtol=EIGEN_RTOL)


def test_static_under_gravity_is_the_linear_deflection_of_linear_mounts():
    """Linear mounts: the equilibrium's C.G. motion is K_static^-1 (weight), K_static = K / 1.4 (DOF at the
    C.G., so the weight is a pure force).  The exact equilibrium turns the mounts with the body: it differs
    from the linear one at second order, (rotation ~ 1e-3 rad) x (deflection): ``GEOMETRIC_RTOL``."""
    from engsim.analysis import linear
    GEOMETRIC_RTOL = 1e-2
    system = _system()
    op = engsim.static(system)
    assert op.converged
    k_static = linear.stiffness_matrix(system) / 1.4
    load = np.zeros(6)
    load[2] = -system.body.mass * system.gravity
    x = np.linalg.solve(k_static, load)
    w, v = op.quaternions[0][0], np.asarray(op.quaternions[0][1:])
    rotation = 2 * np.arctan2(np.linalg.norm(v), w) * v / max(np.linalg.norm(v), 1e-300)
    got = np.concatenate([op.translations[0], rotation])
    scale = np.abs(x).max()
    np.testing.assert_allclose(got[:3], x[:3], rtol=GEOMETRIC_RTOL, atol=GEOMETRIC_RTOL * np.abs(x[:3]).max())
    np.testing.assert_allclose(got[3:], x[3:], rtol=GEOMETRIC_RTOL, atol=GEOMETRIC_RTOL * np.abs(x[3:]).max())
    assert scale > 1e-4  # a real deflection (mm), not a trivially zero one


def _dominant_ke(system) -> np.ndarray:
    """Each mode's largest kinetic-energy share (percent), from the solution's KE table."""
    ke = np.asarray(engsim.solve(system).kinetic_energy_percent)
    return ke.max(axis=1) if ke.shape[0] == 6 else ke.max(axis=0)


def test_the_pinned_example_optimize_verify_calibrate_without_a_file():
    """The issue's example, top-level names only: a system built in code, its mount layout optimized, the
    optimum verified in MuJoCo, then calibrated to the modes of a copy with a stiffer lateral rate."""
    system = _system()
    start_ke = float(_dominant_ke(system).min())
    spec = engsim.DesignSpec(
        variables=[engsim.Variable("mount1.rates", min=[1.0e5, 0.5e5, 0.5e5], max=[4.0e5, 2.0e5, 2.0e5]),
                   engsim.Variable("mount2.rates", same_as="mount1.rates"),
                   engsim.Variable("mount2.position", mirror_of="mount1.position", plane="xz")],
        constraints=[engsim.Constraint("frequency_hz", by="dominant_dof", min=[2.0] * 6, max=[40.0] * 6),
                     engsim.Constraint("dominant_kinetic_energy_percent", min=0.8 * start_ke)],
        objective=engsim.Objective(maximize="min_dominant_kinetic_energy_percent"))
    result = engsim.optimize(system, spec, seed=1)
    assert result.feasible
    # the optimum's objective, recomputed from its own solution (not from the optimizer's bookkeeping)
    got = float(_dominant_ke(result.system).min())
    assert got == pytest.approx(result.objective, rel=1e-9)
    assert got > start_ke + 1.0  # a real improvement (percentage points) over the start layout
    m1, m2 = (next(m for m in result.system.mounts if m.name == n) for n in ("mount1", "mount2"))
    np.testing.assert_array_equal(m1.rates, m2.rates)                      # same_as
    assert m2.position[1] == pytest.approx(2 * system.body.cg[1] - m1.position[1])  # mirrored through the C.G.

    check = engsim.verify(result.system)
    assert check.passed, check.failures
    import json
    assert json.loads(json.dumps(check.to_dict(), allow_nan=False))["passed"] is True

    # calibration: the modes of a copy whose mount1 and mount2 lateral rates are 1.25 times the start's
    truth = engsim.EngineSystem(
        body=system.body, gravity=system.gravity,
        mounts=tuple(engsim.Mount(name=m.name, position=m.position, angles_deg=m.angles_deg,
                                  rates=(m.rates[0], 1.25 * m.rates[1], m.rates[2])) if m.name in ("mount1", "mount2")
                     else m for m in system.mounts))
    freqs = engsim.solve(truth).frequencies_hz
    start = float(system.mounts[0].rates[1])
    cal = engsim.calibrate(system,
                           modes=[engsim.MeasuredMode(frequency_hz=float(f), sigma_hz=0.01 * float(f)) for f in freqs],
                           parameters=[engsim.CalibrationParameter("mount1.rates.lateral", min=0.2 * start, max=5 * start),
                                       engsim.CalibrationParameter("mount2.rates.lateral",
                                                                   same_as="mount1.rates.lateral")])
    # noise-free data and no prior: the truth comes back to the fit's tolerance
    assert cal.parameters[0].value == pytest.approx(1.25 * start, rel=1e-6)

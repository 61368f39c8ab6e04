"""The three-way cross-validation on the bundled example and on systems of our own."""

from __future__ import annotations

import json

import numpy as np
import pytest
from systems import SYSTEMS

from engsim.sim import spec as mjcf
from engsim.sim import rollout as simulate
from engsim.cli import main
from engsim.errors import SimulationError
from engsim.testing import assert_cross_validated
from engsim.sim.verify import (DAMPING_RTOL, LINEAR_RTOL, MAC_MIN, MAC_OFFDIAG_MAX, STATIC_RTOL, WELD_LINEAR_RTOL,
                           verify)

#: Targets of the issue for the tendon backend on the bundled example.
TENDON_FREQ_RTOL = 1e-4


@pytest.fixture(scope="module")
def v6_tendon(v6):
    return verify(v6, mounts="tendon", rtol=TENDON_FREQ_RTOL)


def test_tendon_linearization_equals_analytic(v6_tendon):
    assert v6_tendon.linear["mass_rel_error"] <= LINEAR_RTOL
    assert v6_tendon.linear["stiffness_rel_error"] <= LINEAR_RTOL


def test_tendon_time_domain_frequencies_and_shapes(v6_tendon, expected):
    for m in v6_tendon.modes:
        assert abs(m.rel_error) <= TENDON_FREQ_RTOL, m
        assert abs(m.blind_rel_error) <= TENDON_FREQ_RTOL, m
        assert m.mac >= MAC_MIN, m
        assert m.leakage <= 1e-3, m
    assert v6_tendon.blind["max_offdiag_mac"] <= MAC_OFFDIAG_MAX
    # and the simulated frequencies are the thesis's to its printed digit
    np.testing.assert_allclose([m.mujoco_hz for m in v6_tendon.modes], expected["natural_frequencies_hz"], atol=0.005)


def test_tendon_statics_and_damping(v6_tendon, v6_solution):
    st = v6_tendon.static
    assert st["translation_rel_error"] <= STATIC_RTOL and st["rotation_rel_error"] <= STATIC_RTOL
    # the preload correction is a second-order effect: the nonlinear run is
    # still within a few percent of ENGSIM's linear deflection
    assert st["linear_translation_rel_error"] < 0.01 and st["linear_rotation_rel_error"] < 0.05
    np.testing.assert_allclose(st["linear_cg"], v6_solution.static.cg, rtol=1e-12)
    assert max(v6_tendon.damping["rel_error"]) <= DAMPING_RTOL
    assert v6_tendon.passed, v6_tendon.failures


def test_linearity_sweep(v6_tendon):
    for row in v6_tendon.linearity["modes"]:
        dev = np.array(row["deviation"])
        assert dev[0] == 0 and dev[1] < 1e-4  # 0.1 mm/mrad and 0.3 mm/mrad: linear
        if row["0.1%"] and row["1%"]:
            assert row["0.1%"]["rotation_mrad"] < row["1%"]["rotation_mrad"]
        assert row["0.1%"] is None or row["0.1%"]["translation_mm"] > 1.0  # far beyond real idle-shake motion


def test_weld_backend_within_its_documented_tolerance(v6):
    r = verify(v6, mounts="weld", rtol=WELD_LINEAR_RTOL)
    assert r.passed, r.failures
    assert r.linear["stiffness_rel_error"] <= WELD_LINEAR_RTOL
    # the isotropic approximation is what moves the frequencies: reported, and large for this orthotropic case
    shifts = np.abs(r.backend_model_error["frequency_rel_shift"])
    assert shifts.max() > 0.05


@pytest.mark.parametrize("name", sorted(SYSTEMS))
def test_other_systems_tendon(name):
    r = verify(SYSTEMS[name](), mounts="tendon", rtol=TENDON_FREQ_RTOL)
    assert r.passed, r.format_table()
    assert r.linear["stiffness_rel_error"] <= LINEAR_RTOL


@pytest.mark.parametrize("name", sorted(SYSTEMS))
def test_other_systems_weld(name):
    r = verify(SYSTEMS[name](), mounts="weld", rtol=WELD_LINEAR_RTOL)
    assert r.passed, r.format_table()


def test_verify_cli_pass_fail_and_json(capsys):
    assert main(["verify", "--example", "v6-diesel"]) == 0
    out = capsys.readouterr().out
    assert "PASSED" in out and "analytic Hz" in out
    # an impossible tolerance fails with exit code 1 and a readable table
    assert main(["verify", "--example", "v6-diesel", "--rtol", "1e-12", "--json"]) == 1
    d = json.loads(capsys.readouterr().out)
    assert d["passed"] is False and len(d["modes"]) == 6
    for key in ("mode", "analytic_hz", "mujoco_hz", "rel_error", "mac", "passed"):
        assert key in d["modes"][0]
    assert {"static", "damping"} <= set(d)


def test_verify_cli_too_large_timestep_is_reported(capsys):
    assert main(["verify", "--example", "v6-diesel", "--timestep", "0.05"]) == 2
    err = capsys.readouterr().err
    assert "timestep 0.05 s is too large" in err and "use at most" in err and err.count("\n") == 1


def test_divergence_is_caught_with_a_suggestion(v6, capfd):
    model = mjcf.build_model(v6, timestep=0.05, integrator="Euler")
    with pytest.raises(SimulationError, match=r"diverged .*MuJoCo: Nan, Inf or huge value.* use a smaller timestep"):
        simulate.run(model, v6.body.cg, np.full((1, 6), 1e-3), duration=20.0)
    assert capfd.readouterr().err == ""  # the library does not print MuJoCo's warning


def test_assert_cross_validated(v6):
    assert assert_cross_validated(v6, rtol=1e-3).passed
    with pytest.raises(AssertionError, match="analytic Hz"):
        assert_cross_validated(v6, rtol=1e-12)

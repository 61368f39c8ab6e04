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
from engsim.report.verify import format_table
from engsim.testing import assert_cross_validated
from engsim.sim.verify import (DAMPING_RTOL, LINEAR_RTOL, MAC_MIN, MAC_OFFDIAG_MAX, STATIC_RTOL, WELD_LINEAR_RTOL,
                               integrator_eigenvalues, verify)

#: Targets of the issue for the tendon backend on the bundled example.
TENDON_FREQ_RTOL = 1e-4


@pytest.fixture(scope="module")
def v6_tendon(v6):
    return verify(v6, mounts="tendon", rtol=TENDON_FREQ_RTOL)


def test_tendon_linearization_equals_analytic(v6_tendon):
    assert v6_tendon.linear.mass_rel_error <= LINEAR_RTOL
    assert v6_tendon.linear.stiffness_rel_error <= LINEAR_RTOL


def test_tendon_time_domain_frequencies_and_shapes(v6_tendon, expected):
    for m in v6_tendon.modes:
        assert abs(m.rel_error) <= TENDON_FREQ_RTOL, m
        assert abs(m.blind_rel_error) <= TENDON_FREQ_RTOL, m
        assert m.mac >= MAC_MIN, m
        assert m.leakage <= 1e-3, m
    assert v6_tendon.blind.max_offdiag_mac <= MAC_OFFDIAG_MAX
    # and the simulated frequencies are the thesis's to its printed digit
    np.testing.assert_allclose([m.mujoco_hz for m in v6_tendon.modes], expected["natural_frequencies_hz"], atol=0.005)


def test_tendon_statics_and_damping(v6_tendon, v6_solution):
    st = v6_tendon.static
    assert st.translation_rel_error <= STATIC_RTOL and st.rotation_rel_error <= STATIC_RTOL
    # the preload correction is a second-order effect: the nonlinear run is
    # still within a few percent of ENGSIM's linear deflection
    assert st.linear_translation_rel_error < 0.01 and st.linear_rotation_rel_error < 0.05
    np.testing.assert_allclose(st.linear_cg, v6_solution.static.cg, rtol=1e-12)
    assert max(v6_tendon.damping.rel_error) <= DAMPING_RTOL
    assert max(v6_tendon.damping.integrator_rel_error) <= DAMPING_RTOL
    assert v6_tendon.passed, v6_tendon.failures


def test_json_keeps_the_documented_keys(v6_tendon):
    """One body: exactly the keys of README "Cross-validation with MuJoCo" (no n-body keys)."""
    d = v6_tendon.to_dict()
    assert list(d) == ["passed", "failures", "mounts", "integrator", "timestep", "rtol", "modes", "linearized",
                       "blind", "static", "damping", "linearity_limit", "backend_model_error"]
    assert list(d["modes"][0]) == ["mode", "analytic_hz", "mujoco_hz", "rel_error", "leakage", "blind_hz",
                                   "blind_rel_error", "mac", "mac_unweighted", "passed"]
    assert list(d["static"]) == ["ratio", "analytic_cg", "linear_cg", "mujoco_cg", "translation_rel_error",
                                 "rotation_rel_error", "linear_translation_rel_error", "linear_rotation_rel_error",
                                 "final_speed", "reference", "passed"]
    assert list(d["damping"]) == ["analytic_zeta", "mujoco_zeta", "rel_error", "analytic_damped_hz",
                                  "integrator_zeta", "integrator_rel_error", "passed"]
    assert list(d["linearized"]) == ["mass_rel_error", "stiffness_rel_error", "tolerance", "passed"]
    assert list(d["blind"]) == ["frequencies_hz", "mac", "max_offdiag_mac", "damping_ratio", "passed"]
    assert list(d["linearity_limit"]["modes"][0]) == ["max_tested", "0.1%", "1%", "deviation", "amplitudes"]
    assert d["backend_model_error"] == {}
    json.dumps(d)  # plain types only


def test_rk4_damping_prediction_is_the_discrete_map():
    """RK4's numerical dissipation in damping ratio is (omega h)^5 / 144 to leading order (closed form)."""
    lam = np.array([2j * np.pi * 70.0])  # undamped 70 Hz
    h = 1e-3
    z = integrator_eigenvalues(lam, h, "RK4")
    zeta = -z.real / np.abs(z)
    y = 2 * np.pi * 70.0 * h
    assert zeta[0] == pytest.approx(y ** 5 / 144, rel=0.05)
    assert integrator_eigenvalues(lam, h, "Euler")[0] == lam[0]


def test_linearity_sweep(v6_tendon):
    for row in v6_tendon.linearity.modes:
        dev = np.array(row.deviation)
        assert dev[0] == 0 and dev[1] < 1e-4  # 0.1 mm/mrad and 0.3 mm/mrad: linear
        if row.limit_0p1 and row.limit_1:
            assert row.limit_0p1.rotation_mrad < row.limit_1.rotation_mrad
        assert row.limit_0p1 is None or row.limit_0p1.translation_mm > 1.0  # far beyond real idle-shake motion


def test_weld_backend_within_its_documented_tolerance(v6):
    r = verify(v6, mounts="weld", rtol=WELD_LINEAR_RTOL)
    assert r.passed, r.failures
    assert r.linear.stiffness_rel_error <= WELD_LINEAR_RTOL
    # the isotropic approximation is what moves the frequencies: reported, and large for this orthotropic case
    shifts = np.abs(r.backend_model_error.frequency_rel_shift)
    assert shifts.max() > 0.05


@pytest.mark.parametrize("name", sorted(SYSTEMS))
def test_other_systems_tendon(name):
    r = verify(SYSTEMS[name](), mounts="tendon", rtol=TENDON_FREQ_RTOL)
    assert r.passed, format_table(r)
    assert r.linear.stiffness_rel_error <= LINEAR_RTOL


@pytest.mark.parametrize("name", sorted(SYSTEMS))
def test_other_systems_weld(name):
    r = verify(SYSTEMS[name](), mounts="weld", rtol=WELD_LINEAR_RTOL)
    assert r.passed, format_table(r)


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


def test_verify_cli_cradle_example_json_and_progress(capsys, monkeypatch):
    """The two-body example passes on the tendon backend; a long run reports its stages on stderr."""
    from engsim import cli
    monkeypatch.setattr(cli._Progress, "DELAY_S", 0.0)  # it now takes less than the 2 s a run stays quiet for
    assert main(["verify", "--example", "v6-diesel-cradle", "--json"]) == 0
    out, err = capsys.readouterr()
    d = json.loads(out)
    assert d["passed"] and len(d["modes"]) == 12 and d["body_names"] == ["engine", "cradle"]
    assert d["dof_names"][:2] == ["engine.X", "engine.Y"] and set(d["static"]["bodies"]) == {"engine", "cradle"}
    lines = err.splitlines()  # one line per stage (stderr is not a terminal here)
    assert lines[0].startswith("verify: 0/15 linearized model") and lines[-1].startswith("verify: 15/15 done")
    assert "verify: 12/15 mode 12 of 12: free vibration, sweep and damping runs" in err and "blind run and statics" in err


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


def test_cli_progress_is_a_bar_on_a_terminal_and_lines_otherwise(monkeypatch):
    import io

    from engsim import cli

    class Tty(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.setattr(cli._Progress, "DELAY_S", 0.0)
    tty, pipe = Tty(), io.StringIO()
    for stream in (tty, pipe):
        p = cli._Progress("verify", stream)
        for i, stage in enumerate(["linearized model", "free vibration runs", "statics", "statics", "done"]):
            p(i, 4, stage)
        p.close()
    assert tty.getvalue().count("\r") >= 2 and "[" in tty.getvalue() and tty.getvalue().endswith("\n")
    lines = pipe.getvalue().splitlines()
    assert len(lines) == 4 and lines[0].startswith("verify: 0/4 linearized model") and "\r" not in pipe.getvalue()
    quiet = io.StringIO()
    monkeypatch.setattr(cli._Progress, "DELAY_S", 60.0)
    p = cli._Progress("verify", quiet)
    p(0, 4, "linearized model")
    p.close()
    assert quiet.getvalue() == ""  # a quick command stays quiet

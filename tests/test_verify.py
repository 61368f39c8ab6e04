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
                       "blind", "static", "damping", "linearity_limit", "backend_model_error", "versions",
                       "clusters", "cluster_rtol", "not_verified"]
    assert list(d["modes"][0]) == ["mode", "analytic_hz", "mujoco_hz", "rel_error", "leakage", "blind_hz",
                                   "blind_rel_error", "mac", "mac_unweighted", "passed", "cluster", "integrator_hz",
                                   "continuous_rel_error"]
    assert list(d["static"]) == ["ratio", "analytic_cg", "linear_cg", "mujoco_cg", "translation_rel_error",
                                 "rotation_rel_error", "linear_translation_rel_error", "linear_rotation_rel_error",
                                 "final_speed", "reference", "passed", "mount_ratios", "tolerance",
                                 "settle_rel_error", "settle_tolerance", "verified"]
    assert list(d["damping"]) == ["analytic_zeta", "mujoco_zeta", "rel_error", "analytic_damped_hz",
                                  "integrator_zeta", "integrator_rel_error", "passed"]
    assert list(d["linearized"]) == ["mass_rel_error", "stiffness_rel_error", "tolerance", "passed"]
    assert list(d["blind"]) == ["frequencies_hz", "mac", "max_offdiag_mac", "damping_ratio", "passed", "runs",
                                "clusters"]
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


def test_cli_progress_lines_keep_coming_within_a_long_stage(monkeypatch):
    """Off a terminal a long stage (an event's video: 600 frames) repeats its line every LINE_EVERY_S."""
    import io

    from engsim import cli
    monkeypatch.setattr(cli._Progress, "DELAY_S", 0.0)
    pipe = io.StringIO()
    p = cli._Progress("transient", pipe)
    for i in range(3):
        p(i, 600, "video")  # instant calls: one line for the stage
    assert pipe.getvalue().count("\n") == 1
    monkeypatch.setattr(cli._Progress, "LINE_EVERY_S", 0.0)
    for i in range(3, 6):
        p(i, 600, "video")  # the interval elapsed at every call: a line each
    lines = pipe.getvalue().splitlines()
    assert len(lines) == 4 and lines[-1].startswith("transient: 5/600 video")


# ---- runs sized from the tolerance, exit codes, limits (issue 14) ----------------------------------

def _scaled_damping(system, factor):
    import dataclasses
    return dataclasses.replace(system, mounts=tuple(
        dataclasses.replace(m, viscous=tuple(factor * v for v in m.viscous),
                            structural=tuple(factor * v for v in m.structural)) for m in system.mounts))


def test_sized_runs_agree_with_the_former_fixed_2_s_runs(v6):
    """The runs sized from rtol = 1e-3 measure what the 2 s runs measured, within the share of the
    tolerance they are sized for (MEASUREMENT_SHARE), mode by mode and for the damping ratios."""
    from engsim.sim.verify import MEASUREMENT_SHARE
    short, long = verify(v6), verify(v6, duration=2.0)
    assert short.passed and long.passed
    for a, b in zip(short.modes, long.modes):
        assert abs(a.mujoco_hz / b.mujoco_hz - 1) <= MEASUREMENT_SHARE * 1e-3
        assert abs(a.blind_hz / b.blind_hz - 1) <= 1e-3 and a.mac >= MAC_MIN
    za, zb = np.array(short.damping.mujoco_zeta), np.array(long.damping.mujoco_zeta)
    assert np.all(np.abs(za / zb - 1) <= MEASUREMENT_SHARE * DAMPING_RTOL)
    np.testing.assert_allclose(short.static.mujoco_cg, long.static.mujoco_cg, rtol=1e-4, atol=1e-9)
    # the linearity limits at 0.1 %, where the frequency shift still grows as the square of the amplitude
    for a, b in zip(short.linearity.modes, long.linearity.modes):
        if a.limit_0p1 and b.limit_0p1:
            assert a.limit_0p1.rotation_mrad == pytest.approx(b.limit_0p1.rotation_mrad, rel=0.15)


def test_sine_fit_bounds_its_own_error():
    """The bound the runs are sized with: a sinusoid contaminated by other modes' sinusoids."""
    from engsim.sim.identify import fit_damped_sine
    t = np.arange(0, 3 / 4.47, 6e-3)
    rng = np.random.default_rng(3)
    for _ in range(20):
        eps = 10 ** rng.uniform(-5, -2)
        f_other = rng.uniform(5, 17, 3)
        y = np.cos(2 * np.pi * 4.47 * t + 0.3) + eps * sum(np.cos(2 * np.pi * f * t + rng.uniform(0, 6))
                                                         for f in f_other)
        fit = fit_damped_sine(t, y, f0=4.47, damped=False)
        assert abs(fit.freq_hz / 4.47 - 1) <= fit.freq_rel_error, (eps, fit)
        assert fit.freq_rel_error < 2 * eps  # and it is not vacuous: of the size of the contamination


def test_zero_damping_is_a_valid_model_and_passes(v6):
    """Zero damping: the damping ratios are compared absolutely below ZETA_FLOOR (not relative to 0)."""
    from engsim.sim.verify import ZETA_FLOOR
    r = verify(_scaled_damping(v6, 0.0))
    assert r.passed, r.failures
    assert max(abs(z) for z in r.damping.analytic_zeta) < 1e-12
    assert max(abs(z) for z in r.damping.mujoco_zeta) <= DAMPING_RTOL * ZETA_FLOOR


def test_overdamped_model_cannot_be_cross_validated_exit_1(v6, tmp_path, capsys):
    """An overdamped model is valid (frf exits 0 and names the overdamped modes); verify cannot fit a decay
    to them: exit 1 with the reason, the same modes named."""
    from engsim.io.toml_input import write_toml
    path = tmp_path / "heavy.toml"
    write_toml(_scaled_damping(v6, 100.0), path)
    assert main(["frf", str(path), "--json", "--n", "20"]) == 0
    out = json.loads(capsys.readouterr().out)
    n_over = out["complex_modes"]["overdamped"]
    assert n_over >= 1 and len(out["complex_modes"]["damped_hz"]) == 6 - n_over
    assert main(["verify", str(path)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "could not be completed" in err and f"{n_over} of the 6 modes are overdamped" in err


def test_blind_identification_short_of_modes_exits_1(monkeypatch, capsys):
    """ERA finding 5 modes instead of 6 is a check that could not be completed (exit 1), after the blind
    run has been continued BLIND_RETRIES times."""
    from engsim.sim import identify
    from engsim.sim import verify as verify_mod
    calls = []
    era = identify.era

    def short(y, dt, n_modes, **kw):
        calls.append(np.shape(y)[-2])  # samples per run
        r = era(y, dt, n_modes, **kw)
        return dataclasses_replace(r, freq_hz=r.freq_hz[1:], damping_ratio=r.damping_ratio[1:], shapes=r.shapes[:, 1:])

    monkeypatch.setattr(identify, "era", short)
    assert main(["verify", "--example", "v6-diesel"]) == 1
    err = capsys.readouterr().err
    assert "blind identification could not be completed: ERA found 5 modes instead of 6" in err and err.count("\n") == 1
    assert len(calls) == verify_mod.BLIND_RETRIES + 1 and calls[1] == 2 * calls[0]  # the record doubled


def dataclasses_replace(obj, **kw):
    import dataclasses
    return dataclasses.replace(obj, **kw)


def test_divergence_near_the_stability_limit_exits_1_without_suggesting_rk4_again(monkeypatch, capsys):
    """A run that diverges is a check that could not be completed (exit 1); with RK4 in use the message
    suggests a smaller timestep only.  (The timestep pre-check is lifted so that the run itself diverges.)"""
    from engsim.sim import verify as verify_mod
    monkeypatch.setitem(verify_mod.STABILITY_LIMIT, "RK4", 100.0)
    assert main(["verify", "--example", "v6-diesel", "--timestep", "0.04"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "could not be completed" in err and "diverged" in err
    assert "try 0.01 s" in err and "RK4 integrator" not in err


def test_timestep_beyond_the_step_limit_is_refused_before_any_run(capsys):
    """verify --timestep 3e-6: refused (exit 2) with the limit on integration steps and a timestep that fits."""
    import time
    from engsim.sim.verify import MAX_VERIFY_STEPS
    t0 = time.perf_counter()
    assert main(["verify", "--example", "v6-diesel", "--timestep", "3e-6"]) == 2
    assert time.perf_counter() - t0 < 10
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--timestep 3e-06" in err and f"{MAX_VERIFY_STEPS:,}" in err
    assert "use --timestep" in err


def test_forced_response_runs_beyond_the_limits_are_refused_before_allocating(v6):
    from engsim.errors import OptionError
    from engsim.sim import verify as verify_mod
    with pytest.raises(OptionError, match=r"frf=True: .* steps .* GiB.*MAX_VERIFY_STEPS"):
        verify_mod.frf_check(v6, timestep=1e-6)  # 8 cycles at 3.1 Hz: 7.7 million steps


def test_forced_response_check_of_an_undamped_model_could_not_be_completed(v6):
    from engsim.sim import verify as verify_mod
    with pytest.raises(SimulationError, match="forced-response check could not be completed: it needs viscous damping"):
        verify_mod.frf_check(_scaled_damping(v6, 0.0))


def test_long_runs_continue_exactly_across_pieces(v6, monkeypatch):
    """A run cut into pieces of CHUNK_STEPS continues from the exact full-physics state: the same
    trajectory, decimation included, with progress after each piece."""
    model = mjcf.build_model(v6, visual=False)
    x0 = np.full((3, 6), 1e-4)
    whole = simulate.run(model, None, x0, nstep=999, decimate=3)
    monkeypatch.setattr(simulate, "CHUNK_STEPS", 100)
    seen = []
    pieces = simulate.run(model, None, x0, nstep=999, decimate=3, progress=lambda d, t: seen.append((d, t)))
    np.testing.assert_array_equal(whole.x, pieces.x)
    np.testing.assert_array_equal(whole.time, pieces.time)
    assert whole.x.shape == (3, 333, 6) and seen[0] == (100, 999) and seen[-1] == (999, 999)


def test_physics_only_model_steps_like_the_drawn_one(v6):
    x0 = np.random.default_rng(0).normal(size=(2, 6)) * 1e-3
    a = simulate.run(mjcf.build_model(v6), None, x0, nstep=300)
    b = simulate.run(mjcf.build_model(v6, visual=False), None, x0, nstep=300)
    np.testing.assert_array_equal(a.x, b.x)


def test_trajectory_memory_is_checked_before_allocating(v6):
    from engsim.errors import OptionError
    model = mjcf.build_model(v6, visual=False)
    with pytest.raises(OptionError, match="GiB of trajectory, more than the limit"):
        simulate.run(model, None, np.zeros((50, 6)), nstep=10 ** 9)


def test_verify_runs_its_linear_algebra_on_one_blas_thread_and_restores_the_count():
    from engsim.util.blas import one_blas_thread
    from engsim.util.blas import openblas_controls as _controls
    before = [get() for get, _ in _controls()]
    with one_blas_thread():
        assert all(get() == 1 for get, _ in _controls())
    assert [get() for get, _ in _controls()] == before

"""Dynamic-mount parameters in the vocabulary and the forced-response quantities that move with them."""

import math

import numpy as np
import pytest

from engsim.analysis.frf import frequency_response, parse_excitation
from engsim.analysis.sensitivity import select_parameters, sensitivities
from engsim.errors import ModelError
from engsim.examples import example_path
from engsim.io import read_input
from engsim.io.toml_input import write_toml
from engsim.model.system import MaxwellMount
from engsim.parameters import Parameter, ParameterSet
from engsim.studies.optimize.forced import (ForcedQuantity, evaluate, forced_sensitivities, loss_peak_hz,
                                            minimize_forced)

HYDRO = read_input(example_path("v6-diesel-hydro"))
M_F = "mount1.dynamic.compression.m_f"


def _ellipse(f):
    """Largest force over a cycle of the complex amplitude f (3,): max over a dense phase grid of |Re(F e^{it})|."""
    t = np.linspace(0, 2 * np.pi, 20001)
    return np.max(np.linalg.norm(np.real(f[None, :] * np.exp(1j * t)[:, None]), axis=1))


def test_dynamic_names_bind_and_round_trip_in_mm_units(tmp_path):
    path = tmp_path / "hydro-mm.toml"
    write_toml(HYDRO, path, units="mm")
    mm = read_input(path)
    ps = ParameterSet(mm, ["mount1.dynamic.compression"], units="mm")
    assert ps.names == tuple(f"mount1.dynamic.compression.{p}" for p in ("k_r", "c_r", "m_f", "c_f", "k_f", "k_b"))
    h = HYDRO.mounts[0].dynamic[0]
    # the file's units: N/mm, N*s/mm, kg (exact conversions by 1e-3; rtol 1e-12 for the file's decimal round trip)
    expected = [h.k_r * 1e-3, h.c_r * 1e-3, h.m_f, h.c_f * 1e-3, h.k_f * 1e-3, h.k_b * 1e-3]
    np.testing.assert_allclose(ps.as_vector(), expected, rtol=1e-12)
    v = ps.as_vector()
    v[2], v[0] = 75.0, 200.0  # m_f 75 kg, k_r 200 N/mm
    moved = ps.with_vector(v)
    assert moved.mounts[0].dynamic[0].m_f == 75.0
    assert moved.mounts[0].dynamic[0].k_r == pytest.approx(200e3, rel=1e-15)  # one multiplication
    np.testing.assert_allclose(ps.as_vector(moved), v, rtol=1e-15)
    # the modes do not move: the reference rates are the same
    assert np.array_equal(moved.mounts[0].rates, mm.mounts[0].rates)


def test_dynamic_names_only_where_a_model_is():
    with pytest.raises(ModelError, match="no dynamic model on its compression axis"):
        ParameterSet(HYDRO, ["mount2.dynamic.compression.m_f"])
    with pytest.raises(ModelError, match="has k_r, c_r, m_f"):
        ParameterSet(HYDRO, ["mount1.dynamic.compression.k0"])
    with pytest.raises(ModelError, match="m_f"):
        ParameterSet(HYDRO, [M_F]).with_vector([-1.0])
    # never in the default parameter lists (which stay as they were)
    assert not any(".dynamic." in n for n in select_parameters(HYDRO))
    assert M_F in select_parameters(HYDRO, ["mount1.dynamic.*"])


def test_modal_sensitivities_of_a_dynamic_parameter_are_zero():
    ps = ParameterSet(HYDRO, [M_F, "mount1.rates.compression"])
    s = sensitivities(HYDRO, ps)
    assert np.all(s.dfrequency[:, 0] == 0)  # exactly: the tangent is zero
    assert np.any(s.dfrequency[:, 1] != 0)


def test_transmitted_force_against_frf():
    q = ForcedQuantity("transmitted_force_n", mount="mount1", frequencies_hz=[6.0, 7.5, 12.0], excite="torque:y")
    r = frequency_response(HYDRO, parse_excitation("torque:y", HYDRO), [6.0, 7.5, 12.0])
    ref = max(_ellipse(r.mount_forces[i, 0]) for i in range(3))
    # the phase grid of 20001 points resolves the maximum to ~(pi/20000)^2/2 ~ 1.2e-8 relative
    assert evaluate(HYDRO, q) == pytest.approx(ref, rel=1e-7)


def test_loss_peak_against_dense_scan_and_closed_form():
    q = ForcedQuantity("loss_peak_hz", mount="mount1", axis="compression")
    f = np.linspace(5.0, 10.0, 500001)  # step 1e-5 Hz
    d = np.angle(HYDRO.mounts[0].dynamic[0].complex_stiffness(f))
    assert evaluate(HYDRO, q) == pytest.approx(f[np.argmax(d)], abs=2e-5)  # within two scan steps
    mx = MaxwellMount(k0=2e5, k1=3e5, c1=800.0)
    closed = (3e5 / 800.0) / math.sqrt(1 + 3e5 / 2e5) / (2 * math.pi)  # the class docstring's peak
    assert loss_peak_hz(mx) == pytest.approx(closed, rel=1e-8)  # bounded search to 1e-12 in log f


def test_order_force_against_order_response():
    from engsim.analysis.orders import order_response, rpm_range
    from engsim.io.crank_train import read_crank_train
    path = example_path("v6-diesel-crank")
    system = read_input(path)
    ct = read_crank_train(path, system)
    q = ForcedQuantity("max_order_mount_force_n", orders=[1.5, 3.0], rpm=[700, 1500, 100])
    r = order_response(system, ct, rpm_range(700, 1500, 100), [1.5, 3.0])
    ref = max(_ellipse(r.mount_forces_global[i, k, j]) for i in range(len(r.rpm)) for k in range(2)
              for j in range(len(system.mounts)))
    assert evaluate(system, q, crank_train=ct) == pytest.approx(ref, rel=1e-7)  # the phase grid, as above


def test_sensitivity_of_transmitted_force_by_m_f_against_central_differences():
    q = ForcedQuantity("transmitted_force_n", mount="mount1", frequencies_hz=[9.0], excite="force:z")
    ps = ParameterSet(HYDRO, [M_F])
    s = forced_sensitivities(ps, [q])
    assert s.method == "by differences"
    h = 0.5  # kg, a step far from the code's (1e-4 relative of 60 kg)
    vals = [evaluate(ps.with_vector([60.0 + k * h]), q) for k in (-2, -1, 1, 2)]
    ref = (vals[0] - 8 * vals[1] + 8 * vals[2] - vals[3]) / (12 * h)  # fourth order: error ~h^4 f^(5)
    assert s.derivatives[0, 0] == pytest.approx(ref, rel=1e-4)  # both truncation errors well below 1e-4


# lower the force at 12 Hz while the loss-angle peak stays at or above 6 Hz: a heavier fluid mass lowers both, so
# the optimum sits on the constraint, inside the bounds [20, 150] kg
FORCE_12 = ForcedQuantity("transmitted_force_n", mount="mount1", frequencies_hz=[12.0], excite="force:z")
PEAK = ForcedQuantity("loss_peak_hz", mount="mount1", axis="compression")


@pytest.fixture(scope="module")
def scan_optimum():
    """(m_f, force) of the best feasible point of a scan of m_f, step 0.5 kg."""
    ps = ParameterSet(HYDRO, [Parameter(M_F, 20.0, 150.0)])
    grid = np.linspace(20.0, 150.0, 261)
    models = [ps.with_vector([m]) for m in grid]
    scan = [evaluate(s, FORCE_12) if evaluate(s, PEAK) >= 6.0 else np.inf for s in models]
    k = int(np.argmin(scan))
    assert 0 < k < len(grid) - 1  # an interior optimum, so the tests below can fail
    return grid[k], scan[k]


def test_optimization_moves_m_f_to_lower_transmitted_force(scan_optimum):
    ps = ParameterSet(HYDRO, [Parameter(M_F, 20.0, 150.0)])
    opt = minimize_forced(ps, FORCE_12, constraints=[(PEAK, 6.0, None)], starts=2)
    best, force = scan_optimum
    assert opt.feasible and opt.constraints[0] >= 6.0 * (1 - 1e-6)  # the optimizer's feasibility tolerance
    assert abs(opt.vector[0] - best) <= 0.5  # within a scan step
    assert opt.objective <= force * (1 + 1e-6)  # as good as the scan's best feasible point (same tolerance)
    assert opt.objective < evaluate(HYDRO, FORCE_12)


DESIGN = """
[[variables]]
name = "mount1.dynamic.compression.m_f"
min = 20.0
max = 150.0

[[constraints]]
quantity = "loss_peak_hz"
mount = "mount1"
axis = "compression"
min = 6.0

[objective]
minimize = "transmitted_force_n"
mount = "mount1"
frequencies_hz = [12.0]
excite = "force:z"

[optimizer]
effort = "quick"
"""


def test_design_file_optimization_of_m_f(tmp_path, scan_optimum):
    from engsim.studies.optimize import optimize, read_design
    path = tmp_path / "design.toml"
    path.write_text(DESIGN)
    result = optimize(HYDRO, read_design(path, HYDRO))
    best, force = scan_optimum
    assert result.feasible
    assert abs(result.system.mounts[0].dynamic[0].m_f - best) <= 0.5  # within a scan step
    assert result.objective <= force * (1 + 1e-6)  # the feasibility tolerance (FEASIBILITY_RTOL)
    assert "by differences for loss_peak_hz and transmitted_force_n" in result.gradients


def test_design_file_refusals(tmp_path):
    from engsim.errors import InputError
    from engsim.studies.optimize import read_design
    path = tmp_path / "design.toml"
    path.write_text(DESIGN.replace('axis = "compression"', 'axis = "lateral"'))
    with pytest.raises(InputError, match="no dynamic model on its lateral axis") as e:
        read_design(path, HYDRO)
    assert e.value.line == 10  # the line of axis (the text starts with an empty line)
    path.write_text(DESIGN.replace('minimize = "transmitted_force_n"', 'minimize = "max_order_mount_force_n"')
                    .replace('frequencies_hz = [12.0]\nexcite = "force:z"', 'rpm = [700, 900, 100]'))
    with pytest.raises(InputError, match=r"needs the input's \[crank_train\]"):
        read_design(path, HYDRO)


def test_sensitivity_command_reports_forced_quantities_by_differences(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    from jsonschema import Draft202012Validator
    cmd = [sys.executable, "-m", "engsim", "sensitivity", "--example", "v6-diesel-hydro", "--parameters", M_F,
           "--quantity", "transmitted_force_n mount=mount1 frequencies_hz=9 excite=force:z", "--json"]
    run = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    schema = json.loads((Path(__file__).parents[1] / "docs/schemas/sensitivity.schema.json").read_text())
    Draft202012Validator(schema).validate(out)
    forced = out["forced"]
    assert forced["method"] == "by differences"
    q = ForcedQuantity("transmitted_force_n", mount="mount1", frequencies_hz=[9.0], excite="force:z")
    h = 0.5  # kg; the fourth-order difference of the test above
    ps = ParameterSet(HYDRO, [M_F])
    vals = [evaluate(ps.with_vector([60.0 + k * h]), q) for k in (-2, -1, 1, 2)]
    ref = (vals[0] - 8 * vals[1] + 8 * vals[2] - vals[3]) / (12 * h)
    assert forced["quantities"][0]["derivatives"][0] == pytest.approx(ref, rel=1e-4)  # as above
    assert out["dfrequency_dparameter"] == [[0.0]] * 6  # the modes do not move
    bad = subprocess.run(cmd[:-3] + ["--quantity", "loss_peak_hz mount=mount2 axis=compression"],
                         capture_output=True, text=True, cwd=tmp_path)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert "mount2 has no dynamic model on its compression axis" in bad.stderr


def test_monte_carlo_of_m_f_reports_the_quantity():
    from engsim.studies.optimize.forced import forced_monte_carlo
    q = ForcedQuantity("transmitted_force_n", mount="mount1", frequencies_hz=[9.0], excite="force:z")
    ps = ParameterSet(HYDRO, [M_F])
    mc = forced_monte_carlo(ps, [q], 15.0, samples=40, seed=3, distribution="uniform")
    assert mc.values.shape == (40, 1) and mc.samples.shape == (40, 1)
    assert np.all(np.abs(mc.samples[:, 0] / 60.0 - 1) <= 0.15)  # uniform within +-15 %
    assert np.ptp(mc.samples[:, 0]) > 0.15 * 60.0  # the sample spreads over the tolerance band
    # each case's value is the quantity of its own model (an independent evaluation here)
    for x, v in zip(mc.samples[:5, 0], mc.values[:5, 0]):
        assert v == pytest.approx(evaluate(ps.with_vector([x]), q), rel=1e-13)  # the same solve: round-off only
    assert mc.nominal[0] == pytest.approx(evaluate(HYDRO, q), rel=1e-13)
    assert np.ptp(mc.values[:, 0]) > 0  # m_f moves the transmitted force
    assert mc.share_within(0, hi=mc.nominal[0]) == pytest.approx(np.mean(mc.values[:, 0] <= mc.nominal[0]))


def test_a_study_moving_a_dynamic_parameter_is_refused_not_silently_constant(tmp_path):
    # m_f does not move the modes: a study varying it without a forced-response quantity ([[quantities]]) would
    # report identical cases, so it is refused in one line (exit 2), and nothing is written (with [[quantities]]
    # it runs case by case: tests/test_batch_dynamic.py)
    import subprocess
    import sys
    study = tmp_path / "study.toml"
    study.write_text('example = "v6-diesel-hydro"\nname = "m_f"\n[monte_carlo]\nsamples = 4\nseed = 1\n'
                     f'[[monte_carlo.parameters]]\nname = "{M_F}"\ntolerance_percent = 10\n')
    run = subprocess.run([sys.executable, "-m", "engsim", "batch", "--study", str(study), "-o", str(tmp_path / "o")],
                         capture_output=True, text=True, cwd=tmp_path)
    assert run.returncode == 2 and "Traceback" not in run.stderr
    assert "dynamic model" in run.stderr and len(run.stderr.strip().splitlines()) == 1
    assert "[[quantities]]" in run.stderr
    assert not (tmp_path / "o").exists()
    ps = ParameterSet(HYDRO, [M_F])
    with pytest.raises(ModelError, match="do not hold"):
        ps.to_arrays([[61.0]])
    assert ps.to_arrays([[60.0]]).layout == ps.layout  # the base value is no change: accepted


def test_design_file_objective_max_order_mount_force(tmp_path):
    from engsim.io.crank_train import read_crank_train
    from engsim.studies.optimize import optimize, read_design
    path = example_path("v6-diesel-crank")
    system = read_input(path)
    ct = read_crank_train(path, system)
    design = tmp_path / "design.toml"
    design.write_text('[[variables]]\nname = "mount1.rates.compression"\nmin = 150.0\nmax = 300.0\n\n'
                      '[objective]\nminimize = "max_order_mount_force_n"\norders = [1.5, 3.0]\nrpm = [700, 1500, 100]\n'
                      '\n[optimizer]\neffort = "quick"\n')
    result = optimize(system, read_design(design, system, units="mm", crank_train=ct))
    q = ForcedQuantity("max_order_mount_force_n", orders=[1.5, 3.0], rpm=[700, 1500, 100])
    ps = ParameterSet(system, ["mount1.rates.compression"], units="mm")
    scan = [evaluate(ps.with_vector([r]), q, crank_train=ct) for r in np.linspace(150.0, 300.0, 31)]
    assert result.objective <= min(scan) * (1 + 1e-6)  # at least the scan's best (step 5 N/mm)
    assert result.objective == pytest.approx(evaluate(result.system, q, crank_train=ct), rel=1e-12)  # same solve
    assert result.objective < evaluate(system, q, crank_train=ct)

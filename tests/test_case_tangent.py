"""frf --case and optimize --case on the whole dynamic tangent (issue 11): the linear model at an operating point
carries the preload's geometric stiffness (``EngineSystem.preload_stiffness``), so that its K is the tangent of
``engsim static`` and not only the mount rates at the deflected geometry.

Expected numbers are independent of the code under test: ``engsim static --json`` (Newton and the tangent's own
general eigen-solve, engsim/analysis/operating_point.py), a direct complex solve written out here with
K = -``operating_point.jacobian(kind="dynamic")``, M = R I R^T and C assembled by hand from the mounts at the
deflected geometry, central (Richardson) differences, and a brute-force mode/DOF pairing of static's KE table.
"""

from __future__ import annotations

import dataclasses
import itertools
import json

import numpy as np
import pytest

from engsim.analysis import frf, kernel, linear
from engsim.analysis import operating_point as opm
from engsim.analysis.sensitivity import sensitivities
from engsim.analysis.solution import solve
from engsim.cli import main
from engsim.errors import ModelError, OptionError
from engsim.examples import example_path
from engsim.io import read_input
from engsim.model.orientation import skew
from engsim.model.system import LoadCase
from engsim.parameters import ParameterSet
from engsim.studies import optimize as opt

CASES = ("wot-first-gear", "wot-reverse")

#: Frequencies of two eigen-solvers of one 6x6 pencil (scipy's eig on (K, M) in static, numpy's batched eig of
#: L^-1 K L^-T in the kernel, the 12x12 first-order problem in frf): each is accurate to ~1e-14 relative.
FREQ_RTOL = 1e-9
#: Two direct complex 6x6 solves of the same well-conditioned dynamic stiffness (away from the lightly damped
#: resonances' peaks by less than 1e-3 of condition loss): ~1e-13 apart; the modal superposition with the left
#: eigenvectors adds its eigen-solve's round-off (~1e-14).
RESPONSE_RTOL = 1e-9
#: Kernel KE shares vs static's (vectors from two eigen-solvers, normalized differently): ~1e-12 percent.
KE_ATOL = 1e-9
#: Analytic derivatives vs a Richardson central difference (steps 1e-4 and 5e-5 of each scaled variable):
#: truncation ~h^4 and round-off ~1e-14 / h, far below 1e-6 of each row's largest derivative.
JACOBIAN_RTOL = 1e-6


@pytest.fixture(scope="module")
def loaded():
    return read_input(example_path("v6-diesel-loaded"))


@pytest.fixture(scope="module")
def ops(loaded):
    return {c: opm.equilibrium(loaded, c) for c in CASES}


@pytest.fixture(scope="module")
def static_json():
    import contextlib
    import io
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["static", "--example", "v6-diesel-loaded", "--json"]) == 0
    return {c["name"]: c for c in json.loads(buf.getvalue())["cases"]}


def _run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _by_hand_viscous(op):
    """C at the operating point from the mounts alone: every mount on ground, its axes fixed (A0), its
    carried point p_C = c + t + R (p0 - c), G = [I, -skew(p_C - (c + t))], C = sum G^T A0 diag(c) A0^T G."""
    system = op.system
    assert all(m.base == "ground" for m in system.mounts)
    rot, c0 = op.rotations[0], system.body.cg_array
    out = np.zeros((6, 6))
    for m in system.mounts:
        r = rot @ (np.array(m.position) - c0)
        g = np.hstack([np.eye(3), -skew(r)])
        a0 = m.rotation
        out += g.T @ (a0 @ np.diag(m.viscous) @ a0.T) @ g
    return out


# ---- the model carries the whole tangent ----------------------------------------------------------------------

@pytest.mark.parametrize("case", CASES)
def test_tangent_system_stiffness_is_the_dynamic_tangent(loaded, ops, case):
    op = ops[case]
    ts = opm.tangent_system(op)
    k = linear.stiffness_matrix(ts)
    scale = np.abs(op.dynamic_stiffness).max()
    # K = the whole dynamic tangent (from the residual's Jacobian, engsim static's matrix)
    k_dyn = -opm.jacobian(loaded, op.translations, op.quaternions, kind="dynamic")
    assert np.abs(k - k_dyn).max() <= 1e-12 * scale
    # on ground mounts the extra stiffness is exactly the preload's geometric part, and it is non-symmetric
    assert np.abs(ts.preload_stiffness_array - op.geometric_stiffness).max() <= 1e-12 * scale
    assert not linear.is_symmetric(k)
    np.testing.assert_array_equal(linear.mass_matrix(ts), op.mass_matrix)


def test_between_mounts_carry_the_base_rotation_term_too():
    """A cradle (mounts between engine and cradle): the tangent system's K is still the dynamic tangent, the extra
    matrix now holding more than the geometric part (the base side's axes turn with the deflection)."""
    cradle = read_input(example_path("v6-diesel-cradle"))
    system = dataclasses.replace(cradle, load_cases=(LoadCase("drive", torque=(0.0, 900.0, 0.0)),))
    op = opm.equilibrium(system, "drive")
    assert op.converged
    ts = opm.tangent_system(op)
    scale = np.abs(op.dynamic_stiffness).max()
    assert np.abs(linear.stiffness_matrix(ts) - op.dynamic_stiffness).max() <= 1e-12 * scale
    np.testing.assert_allclose(solve(ts).frequencies_hz, op.frequencies_hz, rtol=FREQ_RTOL)
    dm = frf.damped_modes(ts, "none")
    np.testing.assert_allclose(dm.natural_frequencies_hz, op.frequencies_hz, rtol=FREQ_RTOL)


def test_preload_stiffness_is_validated(loaded):
    with pytest.raises(ModelError, match="6 x 6"):
        dataclasses.replace(loaded, preload_stiffness=np.zeros((5, 6)))
    with pytest.raises(ModelError, match="finite"):
        dataclasses.replace(loaded, preload_stiffness=np.full((6, 6), np.nan))
    s = dataclasses.replace(loaded, preload_stiffness=np.eye(6))
    assert hash(s) == hash(dataclasses.replace(loaded, preload_stiffness=np.eye(6)))
    np.testing.assert_array_equal(s.preload_stiffness_array, np.eye(6))


# ---- frf --case -------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("case", CASES)
def test_frf_case_modes_are_static_frequencies(capsys, static_json, case):
    want = np.array(static_json[case]["frequencies_hz"])
    code, out, _ = _run(capsys, "frf", "--example", "v6-diesel-loaded", "--case", case, "--damping", "none",
                        "--fmin", "1", "--fmax", "40", "--n", "20", "--idle-rpm", "750", "--cylinders", "6",
                        "--json")
    assert code == 0
    d = json.loads(out)
    # undamped: the damped and natural frequencies of the complex modes are the tangent's
    np.testing.assert_allclose(d["complex_modes"]["natural_hz"], want, rtol=FREQ_RTOL)
    np.testing.assert_allclose(d["complex_modes"]["damped_hz"], want, rtol=FREQ_RTOL)
    np.testing.assert_allclose(d["idle_shake"]["natural_hz"], want, rtol=FREQ_RTOL)
    # damped modes: the same K (their natural frequencies move by the damping only, not by ~0.8 % of K_g)
    code, out, _ = _run(capsys, "frf", "--example", "v6-diesel-loaded", "--case", case, "--json",
                        "--fmin", "1", "--fmax", "40", "--n", "20")
    assert code == 0
    loaded = read_input(example_path("v6-diesel-loaded"))
    ts = opm.case_system(loaded, case)
    op = opm.equilibrium(loaded, case)
    cm = linear.complex_modes(op.mass_matrix, linear.viscous_damping_matrix(ts), op.dynamic_stiffness,
                              linear.structural_damping_matrix(ts))
    np.testing.assert_allclose(json.loads(out)["complex_modes"]["damped_hz"], cm.damped_frequencies_hz,
                               rtol=FREQ_RTOL)


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("method", ["direct", "modal"])
@pytest.mark.parametrize("excite", ["torque:y", "force:z"])
def test_forced_response_at_the_operating_point_is_the_direct_solve(loaded, ops, case, method, excite):
    op = ops[case]
    ts = opm.case_system(loaded, case)
    freqs = np.linspace(0.5, 45.0, 90)
    resp = frf.frequency_response(ts, frf.parse_excitation(excite, ts), freqs, method=method, damping="viscous")
    # independent: K from the residual's Jacobian, M = R I R^T, C by hand, F a unit torque / force at the C.G.
    k = -opm.jacobian(loaded, op.translations, op.quaternions, kind="dynamic")
    m, c = op.mass_matrix, _by_hand_viscous(op)
    f = np.zeros(6)
    f[4 if excite == "torque:y" else 2] = 1.0
    w = 2 * np.pi * freqs
    want = np.array([np.linalg.solve(k - wi ** 2 * m + 1j * wi * c, f) for wi in w])
    scale = np.abs(want).max(axis=0)
    assert np.all(np.abs(resp.cg - want) <= RESPONSE_RTOL * scale)
    # the plain tangent's mount rates alone (without K_g) would be off far beyond that: the check can fail
    k_mounts = k - op.geometric_stiffness
    without = np.array([np.linalg.solve(k_mounts - wi ** 2 * m + 1j * wi * c, f) for wi in w])
    assert np.abs(without - want).max() > 1e3 * RESPONSE_RTOL * scale.max()


# ---- optimize --case --------------------------------------------------------------------------------------------

def _static_constraint(system, ratio):
    bound = [0.05, 0.05, 0.05, 0.1, 0.1, 0.1] * system.n_bodies
    return f'[[constraints]]\nquantity = "static_deflection"\nratio = {ratio}\nmax = {bound}\n'


def _design(system, polish=0):
    out = []
    for mt in system.mounts[:2]:
        out.append(f'[[variables]]\nname = "{mt.name}.rates"\nmin = {[r * 0.7 for r in mt.rates]}\n'
                   f'max = {[r * 1.3 for r in mt.rates]}\n')
    out.append(f'[[variables]]\nname = "{system.mounts[2].name}.position"\n'
               f'min = {[x - 0.02 for x in system.mounts[2].position]}\n'
               f'max = {[x + 0.02 for x in system.mounts[2].position]}\n')
    out.append('[[constraints]]\nquantity = "frequency_hz"\nby = "mode"\nmin = 3.0\nmax = 40.0\n')
    out.append(_static_constraint(system, 1.4))
    out.append('[objective]\nmaximize = "min_dominant_kinetic_energy_percent"\n')
    out.append(f'[optimizer]\ngenerations = 2\npopulation = 5\npolish_iterations = {polish}\n')
    return "\n".join(out)


def _paired_min(ke):
    """Brute force over the 720 pairings: min over modes of the share in the DOF that maximizes the sum."""
    n = ke.shape[0]
    best = max(itertools.permutations(range(n)), key=lambda p: sum(ke[i, p[i]] for i in range(n)))
    return min(ke[i, best[i]] for i in range(n))


@pytest.mark.parametrize("case", CASES)
def test_optimize_case_start_is_the_static_tangent(tmp_path, capsys, static_json, case):
    ts = opm.case_system(read_input(example_path("v6-diesel-loaded")), case)
    design = tmp_path / "d.toml"
    design.write_text(_design(ts))
    out = tmp_path / "o.toml"
    code, text, err = _run(capsys, "optimize", "--example", "v6-diesel-loaded", "--case", case, "--design", design,
                           "--method", "local", "-o", out, "--json")
    assert code in (0, 1)
    d = json.loads(text)
    want = static_json[case]
    # no polish: the result is the start, at engsim static's tangent
    np.testing.assert_allclose(d["frequencies_hz"], want["frequencies_hz"], rtol=FREQ_RTOL)
    np.testing.assert_allclose(d["constraints"][0]["values"], want["frequencies_hz"], rtol=FREQ_RTOL)
    np.testing.assert_allclose(d["kinetic_energy_percent"], want["kinetic_energy_percent"], atol=KE_ATOL)
    ke = np.array(want["kinetic_energy_percent"])
    assert d["start"]["objective"] == pytest.approx(_paired_min(ke), abs=KE_ATOL)
    # the stderr line says what the gradient holds fixed
    assert "equilibrium (not re-solved) and the preload stiffness" in err
    assert "cannot carry the preload stiffness" in err


def test_optimize_case_gradient_matches_a_finite_difference(loaded):
    """The polish's analytic gradient (sensitivities with left eigenvectors) on the fixed-preload model, against a
    Richardson central difference of the same model's rows and objective pieces."""
    ts = opm.case_system(loaded, "wot-first-gear")
    import tempfile
    from pathlib import Path
    with tempfile.TemporaryDirectory() as tmp:
        design = Path(tmp) / "d.toml"
        design.write_text(_design(ts))
        problem = opt._Problem(ts, opt.read_design(design, ts))
    u = problem.to_u(problem.ps.as_vector()) * 0.9 + 0.05
    b0 = problem.evaluate(u[None])
    an = problem.base_jacobian(u, b0, analytic=True)
    _, _, dke = problem.objective_parts(b0, an)
    got = np.vstack([problem.row_jacobian(b0, an), dke])

    def rows(U):
        b = problem.evaluate(U)
        return np.concatenate([problem.row_values(b), problem.dominant_ke(b)], axis=1)

    def central(h):
        eye = np.eye(len(u))
        return ((rows(u + h * eye) - rows(u - h * eye)) / (2 * h)).T

    d1, d2 = central(1e-4), central(5e-5)
    rich = (4 * d2 - d1) / 3
    scale = np.max(np.abs(rich), axis=1, keepdims=True)
    np.testing.assert_allclose(got / scale, rich / scale, atol=JACOBIAN_RTOL)


def test_sensitivities_at_the_operating_point_match_finite_differences(loaded):
    """sensitivities() on the tangent system (K non-symmetric): frequencies, KE, static deflection (of the static
    tangent K_mounts / ratio + K_p) and damped frequencies against central differences of the kernel."""
    ts = opm.case_system(loaded, "wot-reverse")
    ps = ParameterSet(ts, ["mount1.rates", "mount2.position", "engine.mass"])
    se = sensitivities(ts, ps, ratio=1.4, damped=True)
    v0 = ps.as_vector()

    def values(v):
        arr = ps.to_arrays(v[None])
        b = kernel.solve_batch(arr, ratio=1.4, keep_matrices=True)
        cm = linear.complex_modes(b.mass[0], kernel.assemble(arr, "viscous")[0], b.stiffness[0],
                                  kernel.assemble(arr, "structural")[0])
        return b.frequencies_hz[0], b.kinetic_energy_percent[0], b.static[0], cm.damped_frequencies_hz

    analytic = (se.dfrequency, se.dkinetic_energy, se.dstatic, se.ddamped_frequency)
    for j in range(len(v0)):
        steps = []
        for h in (1e-4, 5e-5):
            hj = h * max(abs(v0[j]), 1e-2)
            vp, vm = v0.copy(), v0.copy()
            vp[j] += hj
            vm[j] -= hj
            steps.append([(a - b) / (2 * hj) for a, b in zip(values(vp), values(vm))])
        for a, d1, d2 in zip(analytic, *steps):
            rich = (4 * d2 - d1) / 3
            scale = np.abs(rich).max()
            np.testing.assert_allclose(a[..., j] / scale, rich / scale, atol=JACOBIAN_RTOL)


def test_static_deflection_constraints_must_share_a_ratio_at_an_operating_point(tmp_path, loaded):
    ts = opm.case_system(loaded, "wot-reverse")
    design = tmp_path / "d.toml"
    design.write_text(_design(ts) + "\n" + _static_constraint(ts, 2.0))
    spec = opt.read_design(design, ts)
    with pytest.raises(OptionError, match="share one ratio"):
        opt.optimize(ts, spec, method="local")
    # the static deflection of the model is the static tangent's: (K_mounts / ratio + K_p)^-1 W
    sol = solve(ts, ratio=1.4)
    k_s = linear.stiffness_matrix(dataclasses.replace(ts, preload_stiffness=None), ratio=1.4) \
        + ts.preload_stiffness_array
    w = np.zeros(6)
    w[2] = -ts.body.mass * ts.gravity
    np.testing.assert_allclose(sol.static.x, np.linalg.solve(k_s, w), rtol=1e-12)


# ---- no preload: today's paths, untouched -----------------------------------------------------------------------

def test_without_a_preload_the_symmetric_fast_paths_run(tmp_path, monkeypatch):
    """No preload_stiffness: the general eigen-solvers are never called, so solve, frf (both methods),
    idle shake, sensitivities and the optimizer run exactly the code of before (bit for bit)."""
    def refuse(*a, **k):
        raise AssertionError("a general (non-symmetric) path ran without a preload")

    monkeypatch.setattr(kernel, "general_modes", refuse)
    monkeypatch.setattr(kernel, "_solve_chunk_preloaded", refuse)
    monkeypatch.setattr(frf, "_modal_general", refuse)
    for name in ("v6-diesel", "v6-diesel-cradle"):
        system = read_input(example_path(name))
        assert system.preload_stiffness is None
        solve(system)
        exc = frf.parse_excitation("torque:y", system)
        for method in ("direct", "modal"):
            frf.frequency_response(system, exc, [5.0, 10.0], method=method)
        frf.idle_shake(system, rpm=750, cylinders=6, amplitude=100.0)
        ps = ParameterSet(system, [f"{system.mounts[0].name}.rates"])
        sensitivities(system, ps, damped=True)
        design = tmp_path / f"{name}.toml"
        design.write_text(_design(system, polish=2))
        opt.optimize(system, opt.read_design(design, system), method="local")


def test_no_load_gives_the_linear_model(loaded):
    """A load case of no load: the tangent system's preload stiffness vanishes (to round-off) and frf / solve give
    the linear model's results."""
    system = dataclasses.replace(loaded, load_cases=(opm.rest_case(),))
    ts = opm.case_system(system, "rest")
    plain = linear.stiffness_matrix(loaded)
    assert np.abs(ts.preload_stiffness_array).max() <= 1e-12 * np.abs(plain).max()
    np.testing.assert_allclose(solve(ts).frequencies_hz, solve(loaded).frequencies_hz, rtol=1e-12)
    exc = frf.parse_excitation("torque:y", loaded)
    a = frf.frequency_response(loaded, exc, [3.0, 8.0, 20.0])
    b = frf.frequency_response(ts, frf.parse_excitation("torque:y", ts), [3.0, 8.0, 20.0])
    np.testing.assert_allclose(b.cg, a.cg, rtol=1e-10, atol=1e-12 * np.abs(a.cg).max())

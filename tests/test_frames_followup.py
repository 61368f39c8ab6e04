"""Issue 17 follow-up: per-mount static ratios in every command, the crank axis in frf/optimize, legacy refusals.

Expected numbers come from an independent assembly inside the test (static deflection), from the physics of a
rigid rotation of the whole problem (FRF, idle shake, TRA objective), from central differences (the static
derivative), or from the arithmetic of before (files without per-mount ratios stay bit-identical).
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from engsim.analysis import frf, kernel
from engsim.analysis.sensitivity import sensitivities
from engsim.analysis.solution import solve
from engsim.cli import main
from engsim.errors import ModelError, OptionError
from engsim.examples import example_path
from engsim.io import read_input
from engsim.io.legacy import LEGACY_AXES_TOL, format_legacy, parse_legacy, write_legacy
from engsim.io.toml_input import format_toml
from engsim.model.orientation import mount_rotation, skew
from engsim.model.system import RigidBody
from engsim.parameters import ParameterSet

#: Two engsim paths that solve the same 6x6 static problem (kernel, batch, sensitivities, optimizer) agree
#: to round-off of a solve of condition ~1e4: 1e-12 relative to the largest entry (the brief's figure).
PATH_TOL = 1e-12
#: The independent assembly (a Python loop over mounts) against the kernel: the same matrix summed in another
#: order, solved with condition ~1e4: ~1e-12; 1e-10 leaves margin.
INDEPENDENT_TOL = 1e-10
#: A rigid rotation of the problem: the complex FRF solve (condition ~1e4) agrees to ~1e-12; 1e-9 as issue 17.
ROTATION_TOL = 1e-9
#: Central differences with a relative step 1e-6: truncation ~1e-12, round-off ~1e-16 / 1e-6 = 1e-10 of the
#: largest entry; 1e-6 leaves margin.
FD_TOL = 1e-6

OWN = {"mount1": 1.25, "mount3": 1.8}  # mounts' own ratios; the others take the file's
FILE_RATIO = 1.6


def _ratioed(system=None):
    """The bundled example with per-mount ratios (mount1, mount3) and a file ratio for the others."""
    s = system or read_input(example_path("v6-diesel"))
    mounts = tuple(dataclasses.replace(m, static_ratio=OWN.get(m.name)) for m in s.mounts)
    return dataclasses.replace(s, mounts=mounts, static_ratio=FILE_RATIO)


def _expected_ratios(system, override=None):
    r = FILE_RATIO if override is None else override
    return [OWN.get(m.name, r) for m in system.mounts]


def _independent_static(system, ratios) -> np.ndarray:
    """K_s = sum_j T_j^T Q_j diag(rates_j / r_j) Q_j^T T_j, T = [I, -skew(p - cg)]; x = K_s^-1 (weight along -up)."""
    cg = system.body.cg_array
    k = np.zeros((6, 6))
    for m, r in zip(system.mounts, ratios):
        q = mount_rotation(m.angles_deg)
        km = q @ np.diag(np.array(m.rates) / r) @ q.T
        t = np.hstack([np.eye(3), -skew(np.array(m.position) - cg)])
        k += t.T @ km @ t
    f = np.zeros(6)
    f[:3] = -system.body.mass * system.gravity * system.up_array
    return np.linalg.solve(k, f)


def _close(a, b, tol):
    a, b = np.asarray(a), np.asarray(b)
    scale = max(np.abs(b).max(), 1e-300)
    assert np.abs(a - b).max() <= tol * scale, (np.abs(a - b).max() / scale, a, b)


@pytest.fixture(scope="module")
def ratioed_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("ratioed") / "ratioed.toml"
    path.write_text(format_toml(_ratioed()))
    return path


# --------------------------------------------------------------------------- per-mount ratios everywhere
def test_the_file_keeps_the_ratios_and_solve_uses_them(ratioed_file):
    s = read_input(ratioed_file)
    assert [m.static_ratio for m in s.mounts] == [OWN.get(m.name) for m in s.mounts] and s.static_ratio == FILE_RATIO
    _close(solve(s).static.x, _independent_static(s, _expected_ratios(s)), INDEPENDENT_TOL)
    # --ratio replaces the file's, never a mount's own
    _close(solve(s, ratio=2.0).static.x, _independent_static(s, _expected_ratios(s, 2.0)), INDEPENDENT_TOL)


def test_kernel_arrays_carry_the_ratios(ratioed_file):
    s = read_input(ratioed_file)
    arr = kernel.SystemArrays.from_system(s, n=3)
    assert list(arr.static_ratios()) == _expected_ratios(s)
    assert list(arr.take([1]).static_ratios(override=2.0)) == _expected_ratios(s, 2.0)
    assert list(arr.copy().static_ratios()) == _expected_ratios(s)
    assert list(kernel.SystemArrays.stack([s, s]).static_ratios()) == _expected_ratios(s)
    with pytest.raises(ModelError, match="static ratios"):
        kernel.SystemArrays.stack([s, read_input(example_path("v6-diesel"))])
    x = solve(s).static.x
    _close(kernel.solve_batch(arr).static, np.tile(x, (3, 1)), PATH_TOL)
    _close(kernel.solve_batch(arr, ratio=2.0).static[0], solve(s, ratio=2.0).static.x, PATH_TOL)
    # a case turned back into a model keeps its mounts' ratios
    assert [m.static_ratio for m in arr.system(2, s).mounts] == [m.static_ratio for m in s.mounts]


def _study(tmp_path, base):
    s = read_input(base)
    value = s.mounts[0].rates[0]
    study = tmp_path / "one.study.toml"
    study.write_text(f'base = "{base}"\n[doe]\ntype = "full-factorial"\n[[doe.parameters]]\n'
                     f'name = "mount1.rates.compression"\nvalues = [{value!r}]\n')
    return study


def _records(folder):
    return [json.loads(line) for line in (folder / "results.jsonl").read_text().splitlines()]


def test_batch_files_and_a_one_case_study_give_solves_static_deflection(ratioed_file, tmp_path, capsys):
    x = solve(read_input(ratioed_file)).static.x
    out = tmp_path / "out"
    assert main(["batch", str(ratioed_file), "--study", str(_study(tmp_path, ratioed_file)), "-o", str(out),
                 "--workers", "1"]) == 0
    capsys.readouterr()
    recs = _records(out)
    assert len(recs) == 2 and all(r["status"] == "ok" for r in recs)
    for r in recs:  # the files case (solve) and the vectorized study case (the kernel)
        _close(r["static_cg"], x, PATH_TOL)
    out2 = tmp_path / "out2"
    assert main(["batch", str(ratioed_file), "-o", str(out2), "--ratio", "2.0", "--workers", "1"]) == 0
    capsys.readouterr()
    _close(_records(out2)[0]["static_cg"], solve(read_input(ratioed_file), ratio=2.0).static.x, PATH_TOL)


def test_sensitivity_base_values_and_static_derivative_use_each_mounts_ratio(ratioed_file):
    s = read_input(ratioed_file)
    names = ["mount1.rates.compression", "mount2.rates.lateral", "mount3.position.x", "engine.mass",
             "mount4.angles_deg.y"]
    ps = ParameterSet(s, names)
    sens = sensitivities(s, ps)
    _close(sens.static, solve(s).static.x, PATH_TOL)
    assert list(sens.mount_ratios) == _expected_ratios(s) and sens.ratio == FILE_RATIO
    _close(sensitivities(s, ps, ratio=2.0).static, solve(s, ratio=2.0).static.x, PATH_TOL)
    v0 = ps.as_vector()
    for j in range(len(names)):
        h = 1e-6 * max(abs(v0[j]), 1.0)
        plus, minus = v0.copy(), v0.copy()
        plus[j] += h
        minus[j] -= h
        fd = (solve(ps.with_vector(plus)).static.x - solve(ps.with_vector(minus)).static.x) / (2 * h)
        _close(sens.dstatic[:, j], fd, FD_TOL)


_DESIGN = """
[[variables]]
name = "mount1.rates"
min = {lo}
max = {hi}

[[constraints]]
quantity = "static_deflection"
{ratio}max = [1, 1, 1, 1, 1, 1]

[objective]
{objective}
"""


def _design(tmp_path, system, *, ratio=None, objective='maximize = "min_dominant_kinetic_energy_percent"',
            extra=""):
    from engsim.studies.optimize import read_design
    r = np.array(system.mounts[0].rates)
    text = _DESIGN.format(lo=[float(v) for v in 0.7 * r], hi=[float(v) for v in 1.3 * r], ratio="" if ratio is None else f"ratio = {ratio}\n",
                          objective=objective) + extra
    path = tmp_path / f"design{abs(hash(text))}.toml"
    path.write_text(text)
    return read_design(path, system)


def test_optimize_start_static_uses_each_mounts_ratio(ratioed_file, tmp_path):
    from engsim.studies.optimize import evaluate
    s = read_input(ratioed_file)
    for ratio, x in ((None, solve(s).static.x), (2.0, solve(s, ratio=2.0).static.x)):
        ev = evaluate(s, _design(tmp_path, s, ratio=ratio))
        static = next(c for c in ev.constraints if c.quantity == "static_deflection")
        _close(static.values, np.abs(x), PATH_TOL)
    # two constraints whose per-mount ratios are not one set times a number: refused, not guessed
    two = '\n[[constraints]]\nquantity = "static_deflection"\nratio = 2.0\nmax = [1, 1, 1, 1, 1, 1]\n'
    with pytest.raises(OptionError, match="static_deflection constraints"):
        evaluate(s, _design(tmp_path, s, extra=two))


def test_optimize_analytic_static_gradient_with_per_mount_ratios(ratioed_file, tmp_path):
    from engsim.studies.optimize import _Problem
    s = read_input(ratioed_file)
    p = _Problem(s, _design(tmp_path, s))
    u = p.to_u(p.ps.as_vector())
    b0 = p.evaluate(u[None])
    analytic = p.base_jacobian(u, b0, analytic=True)["static"]
    numeric = p.base_jacobian(u, b0, analytic=False)["static"]
    # FD_STEP 1e-6 on [0, 1]-scaled variables: central differences to ~1e-8 relative
    _close(analytic, numeric, 1e-5)


def test_files_without_per_mount_ratios_are_bit_identical():
    from engsim.studies.optimize import REFERENCE_RATIO, _static_ratios, read_design
    v6 = read_input(example_path("v6-diesel"))
    arr = kernel.SystemArrays.from_system(v6, n=2)
    assert np.array_equal(kernel.solve_batch(arr).static, kernel.solve_batch(arr, ratio=1.4).static)
    ps = ParameterSet(v6, ["mount1.rates", "mount2.position", "engine.mass"])
    a, b = sensitivities(v6, ps), sensitivities(v6, ps, ratio=1.4)
    assert np.array_equal(a.static, b.static) and np.array_equal(a.dstatic, b.dstatic)
    spec = read_design(example_path("v6-diesel", "design"), v6)
    ratios, scale = _static_ratios(v6, spec)
    assert np.all(ratios == REFERENCE_RATIO)
    for ci, c in enumerate(spec.constraints):
        if c.quantity == "static_deflection":
            assert scale[ci] == (REFERENCE_RATIO if c.ratio is None else c.ratio) / REFERENCE_RATIO


# --------------------------------------------------------------------------- the crank axis
#: Turns ENGSIM's frame so that the crank (Y) lies along X: new = R @ old (a proper rotation about Z).
TURN_Y_TO_X = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def _turned(system, r):
    b = system.body
    body = RigidBody(mass=b.mass, inertia=r @ b.inertia_array @ r.T, cg=r @ b.cg_array, name=b.name)
    mounts = tuple(dataclasses.replace(m, position=r @ np.array(m.position), angles_deg=(0.0, 0.0, 0.0),
                                       axes=tuple((r @ m.rotation)[:, j] for j in range(3)))
                   for m in system.mounts)
    return dataclasses.replace(system, body=body, mounts=mounts, up=r @ system.up_array,
                               crank_axis=r @ system.crank_axis_array)


def _block(r):
    out = np.zeros((6, 6))
    out[:3, :3] = out[3:, 3:] = r
    return out


@pytest.fixture(scope="module")
def frames():
    v6 = read_input(example_path("v6-diesel"))
    sae = read_input(example_path("v6-diesel-sae"))
    crank_x = _turned(v6, TURN_Y_TO_X)
    assert np.allclose(crank_x.crank_axis, (1, 0, 0), atol=1e-15)
    return v6, sae, crank_x


def test_frf_default_excitation_is_the_crank_torque_in_any_frame(frames):
    v6, sae, crank_x = frames
    freqs = np.linspace(2.0, 30.0, 15)
    base = frf.frequency_response(v6, frf.parse_excitation("torque:y", v6), freqs).cg
    # SAE J670: ENGSIM's turned 180 degrees about Y (x -> -x, z -> -z)
    for system, r in ((sae, np.diag([-1.0, 1.0, -1.0])), (crank_x, TURN_Y_TO_X)):
        resp = frf.frequency_response(system, frf.parse_excitation("torque:crank", system), freqs).cg
        _close(resp, base @ _block(r).T, ROTATION_TOL)
        _close(np.abs(resp), np.abs(base @ _block(r).T), ROTATION_TOL)
    assert frf.parse_excitation("torque:crank", crank_x).label.endswith("about x")
    assert frf.parse_excitation("torque:crank", v6).label == frf.parse_excitation("torque:y", v6).label


def test_frf_cli_default_and_crank_axis_option(frames, tmp_path, capsys):
    v6, _, crank_x = frames
    path = tmp_path / "crank-x.toml"
    path.write_text(format_toml(crank_x))
    grid = ["--fmin", "2", "--fmax", "30", "--n", "15", "--json"]

    def run(*args):
        assert main(["frf", *args, *grid]) == 0
        return json.loads(capsys.readouterr().out)

    turned = np.array(run(str(path))["cg_displacement"]["magnitude"])
    base = np.array(run("--example", "v6-diesel")["cg_displacement"]["magnitude"])
    # the turn maps x' = y, y' = -x, z' = z (translations and rotations alike): magnitudes permute
    _close(turned, base[:, [1, 0, 2, 4, 3, 5]], ROTATION_TOL)
    by_option = run("--example", "v6-diesel", "--crank-axis", "x")
    assert by_option["cg_displacement"] == run("--example", "v6-diesel", "--excite", "torque:x")["cg_displacement"]


def test_idle_shake_follows_the_crank_axis(frames):
    v6, _, crank_x = frames
    kw = dict(rpm=750, cylinders=6, amplitude=100.0, harmonics=2)
    a, b = frf.idle_shake(v6, **kw), frf.idle_shake(crank_x, **kw)
    # mount force resultants do not depend on the frame
    _close(np.linalg.norm(b.mount_forces, axis=-1), np.linalg.norm(a.mount_forces, axis=-1), ROTATION_TOL)


def test_tra_objective_follows_the_files_crank_axis(frames, tmp_path):
    from engsim.studies.optimize import evaluate
    v6, sae, crank_x = frames
    tra = 'minimize = "torque_roll_axis_misalignment_deg"'
    ref = evaluate(v6, _design(tmp_path, v6, objective=tra)).objective
    for system in (sae, crank_x):
        assert abs(evaluate(system, _design(tmp_path, system, objective=tra)).objective - ref) < 1e-9
    # the old default (crank along y, given explicitly) is another axis in the turned frame
    wrong = evaluate(crank_x, _design(tmp_path, crank_x, objective=tra + '\ncrank_axis = "y"')).objective
    assert abs(wrong - ref) > 1.0


# --------------------------------------------------------------------------- legacy refusals
def _refused(system, fld):
    with pytest.raises(ModelError) as info:
        format_legacy(system)
    exc = info.value
    assert exc.field == fld and exc.hint and "\n" not in str(exc), str(exc)
    return exc


def test_write_legacy_refuses_what_the_format_cannot_hold(tmp_path):
    v6 = read_input(example_path("v6-diesel"))
    loaded = read_input(example_path("v6-diesel-loaded"))
    ms = v6.mounts
    _refused(dataclasses.replace(v6, up=(0.0, 0.0, -1.0)), "up")
    _refused(dataclasses.replace(v6, crank_axis=(1.0, 0.0, 0.0)), "crank_axis")
    _refused(dataclasses.replace(v6, gravity=9.81), "gravity")
    _refused(dataclasses.replace(v6, static_ratio=1.3), "static_ratio")
    # a mount's own ratio, even 1.4: --ratio would replace it once the file is legacy
    _refused(dataclasses.replace(v6, mounts=(dataclasses.replace(ms[0], static_ratio=1.4),) + ms[1:]),
             "mount1.static_ratio")
    _refused(loaded, f"{next(m.name for m in loaded.mounts if any(c is not None for c in m.curves))}.curves")
    plain = tuple(dataclasses.replace(m, curves=(None, None, None), limits=(None, None, None)) for m in loaded.mounts)
    _refused(dataclasses.replace(loaded, mounts=plain), "load_cases")
    limited = (dataclasses.replace(ms[0], limits=((-0.01, 0.01), None, None)),) + ms[1:]
    _refused(dataclasses.replace(v6, mounts=limited), "mount1.limits")
    q = mount_rotation([10.0, 90.0 - 1e-4, 20.0])  # near gimbal lock: three angles hold it only to ~3e-7
    gimbal = (dataclasses.replace(ms[0], angles_deg=(0.0, 0.0, 0.0), axes=(q[:, 0], q[:, 1])),) + ms[1:]
    exc = _refused(dataclasses.replace(v6, mounts=gimbal), "mount1.axes")
    assert f"{LEGACY_AXES_TOL:g}" in str(exc)
    out = tmp_path / "x.legacy"
    with pytest.raises(ModelError):
        write_legacy(dataclasses.replace(v6, up=(0.0, 0.0, -1.0)), out)
    assert not out.exists()


def test_legacy_accepts_axes_that_angles_hold_and_the_default_ratio():
    v6 = read_input(example_path("v6-diesel"))
    as_axes = tuple(dataclasses.replace(m, axes=tuple(mount_rotation(m.angles_deg)[:, j] for j in range(2)))
                    for m in v6.mounts)
    s = dataclasses.replace(v6, mounts=as_axes, static_ratio=1.4)
    back = parse_legacy(format_legacy(s))
    a, b = solve(s), solve(back)
    _close(b.frequencies_hz, a.frequencies_hz, PATH_TOL)
    _close(b.static.x, a.static.x, PATH_TOL)


def test_convert_to_legacy_names_the_output_and_exits_2(ratioed_file, tmp_path, capsys):
    out = tmp_path / "r.legacy"
    assert main(["convert", str(ratioed_file), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(out) in err and "static_ratio" in err and not out.exists()


def test_static_mount_loads_use_each_mounts_ratio_and_carry_the_weight(ratioed_file):
    from engsim.report.text import format_static_loads, static_mount_loads
    s = read_input(ratioed_file)
    sol = solve(s)
    _, f_xyz, _ = static_mount_loads(sol)
    # the engine alone on ground mounts: the static mount forces on it balance its weight (along -up)
    _close(f_xyz.sum(axis=0), s.body.mass * s.gravity * s.up_array, PATH_TOL)
    assert "EACH MOUNT'S RATIO" in format_static_loads(sol)

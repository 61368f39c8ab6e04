"""engsim optimize: the design file, the optimizer, its reports and its command line.

Expected numbers come from closed forms (a symmetric body) or are recomputed
independently from the written optimized.toml with engsim.solve, frf.idle_shake
and the properties module; mode/DOF pairings in the checks are brute force
over all permutations (not the optimizer's assignment solver)."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import subprocess
import sys

import numpy as np
import pytest

import engsim
from engsim.analysis import frf, properties
from engsim.cli import main
from engsim.errors import InputError, OptionError
from engsim.io import write_toml
from engsim.model.system import EngineSystem, Mount, RigidBody
from engsim.studies import optimize as opt

#: SLSQP meets an active equality constraint to ~1e-10 of its scale; the rate
#: that sets a frequency is (2 pi f)^2 m / n, so its error is twice that.
EQUALITY_RTOL = 1e-7
#: Numbers recomputed from the written file: the writer is exact to 17 digits,
#: the two eigen-solves (optimizer's batch, solve's single) agree to ~1e-13.
RECOMPUTED_RTOL = 1e-9
#: The KE deficit of the symmetric body grows as z^2 near its optimum z = 0
#: (~40 %/m^2 here), so SLSQP's objective tolerance (1e-10 relative) leaves
#: |z| ~ 1e-5 m; 1e-3 m is far from any other candidate.
Z_OPTIMUM_ATOL = 1e-3
#: Chain rule of the rows checked against a Richardson central difference of
#: the rows themselves: both are accurate to ~1e-8 (eigen-solver round-off over the step).
JACOBIAN_RTOL = 1e-5

PINNED = """\
# design.toml: what may change, what must hold, what to optimize
[[variables]]
name = "mount1.position"
min = [1.25, -0.30, 0.40]
max = [1.40, -0.20, 0.50]

[[variables]]
name = "mount1.angles_deg"
min = [-180, -180, -180]
max = [ 180,  180,  180]

[[variables]]
name = "mount3.rates"
same_as = "mount2.rates"

[[variables]]
name = "mount4.position"
mirror_of = "mount1.position"
plane = "xz"

[[constraints]]
quantity = "frequency_hz"
by = "dominant_dof"
min = [7, 7, 9, 11, 11, 0]
max = [100, 100, 11, 14, 14, 18]

[[constraints]]
quantity = "dominant_kinetic_energy_percent"
min = 95

[[constraints]]
quantity = "static_deflection"
ratio = 1.5
gravity = 9.81
max = [0.025, 0.010, 0.015, 0.02618, 0.06981, 0.02618]

[objective]
maximize = "min_dominant_kinetic_energy_percent"
"""


def v6():
    return engsim.read_input(engsim.example_path("v6-diesel"))


def v6_rates_design(generations=30, constraints=True):
    """The bundled V-6: every rate within +-30 %, every angle within +-15 degrees, positions fixed."""
    out = []
    for m in v6().mounts:
        out.append(f'[[variables]]\nname = "{m.name}.rates"\nmin = {[r * 0.7 for r in m.rates]}\n'
                   f'max = {[r * 1.3 for r in m.rates]}\n')
        out.append(f'[[variables]]\nname = "{m.name}.angles_deg"\nmin = {[a - 15 for a in m.angles_deg]}\n'
                   f'max = {[a + 15 for a in m.angles_deg]}\n')
    if constraints:
        out.append('[[constraints]]\nquantity = "frequency_hz"\nby = "mode"\nmin = 4.0\nmax = 20.0\n')
        out.append('[[constraints]]\nquantity = "static_deflection"\nratio = 1.4\n'
                   'max = [0.005, 0.005, 0.015, 0.02, 0.02, 0.02]\n')
    out.append('[objective]\nmaximize = "min_dominant_kinetic_energy_percent"\n')
    out.append(f'[optimizer]\ngenerations = {generations}\n')
    return "\n".join(out)


def symmetric(z=-0.2, cg=(0.0, 0.0, 0.0), mass=200.0, rates=(2.0e5, 5.0e4, 8.0e4)):
    """A body with two planes of symmetry on four identical mounts whose compression axis is Z
    (angles (0, -90, 0): P = Z, Q = Y, R = -X), at (+-0.3, +-0.2, z) from the C.G."""
    c = np.array(cg)
    mounts = tuple(Mount(position=c + (sx * 0.3, sy * 0.2, z), rates=rates, angles_deg=(0.0, -90.0, 0.0),
                         name=f"m{i}")
                   for i, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)]))
    return EngineSystem(body=RigidBody(mass=mass, inertia=np.diag([10.0, 8.0, 12.0]), cg=c), mounts=mounts,
                        title="symmetric body")


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def best_pairing(ke):
    """Brute force: the permutation p (mode i -> DOF p[i]) maximizing sum ke[i, p[i]]."""
    n = ke.shape[0]
    return max(itertools.permutations(range(n)), key=lambda p: sum(ke[i, p[i]] for i in range(n)))


# ----------------------------------------------------------------------------- closed forms
def test_frequency_equality_sets_the_rate_in_closed_form(tmp_path, capsys):
    """Four linked compression rates, the bounce frequency pinned: 4 k / m = (2 pi f)^2."""
    system = symmetric()
    target = 9.0
    design = tmp_path / "d.toml"
    links = "".join(f'[[variables]]\nname = "m{i}.rates.compression"\nsame_as = "m0.rates.compression"\n\n'
                    for i in (1, 2, 3))
    design.write_text(f"""
[[variables]]
name = "m0.rates.compression"
min = 2e4
max = 2e6

{links}
[[constraints]]
quantity = "frequency_hz"
by = "dominant_dof"
min = [0, 0, {target}, 0, 0, 0]
max = [inf, inf, {target}, inf, inf, inf]

[objective]
maximize = "min_dominant_kinetic_energy_percent"

[optimizer]
generations = 15
""")
    inp = tmp_path / "sym.toml"
    write_toml(system, inp)
    out = tmp_path / "out.toml"
    code, text, err = run(capsys, "optimize", inp, "--design", design, "-o", out, "--json")
    assert code == 0, err
    expected = (2 * np.pi * target) ** 2 * system.body.mass / 4
    got = engsim.read_input(out)
    for m in got.mounts:
        assert m.rates[0] == pytest.approx(expected, rel=EQUALITY_RTOL)
        assert m.rates[0] == got.mounts[0].rates[0]  # same_as: the same number, exactly
    sol = engsim.solve(got)
    z_mode = int(np.argmax(sol.kinetic_energy_percent[:, 2]))
    assert sol.frequencies_hz[z_mode] == pytest.approx(target, rel=EQUALITY_RTOL)
    d = json.loads(text)
    assert d["feasible"] and d["constraints"][0]["satisfied"]
    assert d["constraints"][0]["values"][2] == pytest.approx(target, rel=EQUALITY_RTOL)
    # the local polish alone finds it too, from the input's rate
    spec = opt.read_design(design, system)
    r = opt.optimize(system, spec, method="local")
    assert r.feasible and r.variables["m0.rates.compression"] == pytest.approx(expected, rel=EQUALITY_RTOL)


def test_max_min_kinetic_energy_optimum_in_closed_form(tmp_path):
    """Mounts at the C.G. height decouple the symmetric body completely (every coupling term of K
    cancels by symmetry or vanishes with z): min dominant KE = 100 % exactly at z = cg.z, below
    it anywhere else (X-THETAY and Y-THETAX couple in proportion to z)."""
    cg_z = 0.05
    system = symmetric(z=-0.2, cg=(0.0, 0.0, cg_z))
    design = tmp_path / "d.toml"
    links = "".join(f'[[variables]]\nname = "m{i}.position.z"\nsame_as = "m0.position.z"\n\n' for i in (1, 2, 3))
    design.write_text(f"""
[[variables]]
name = "m0.position.z"
min = -0.3
max = 0.2
{links}
[objective]
maximize = "min_dominant_kinetic_energy_percent"

[optimizer]
generations = 10
""")
    spec = opt.read_design(design, system)
    r = opt.optimize(system, spec, seed=1)
    assert r.feasible
    assert r.variables["m0.position.z"] == pytest.approx(cg_z, abs=Z_OPTIMUM_ATOL)
    assert r.objective == pytest.approx(100.0, abs=1e-6)
    assert r.start.objective < 99.0  # the start (z 0.25 m below the C.G.) is coupled
    zs = {m.position[2] for m in r.system.mounts}
    assert len(zs) == 1  # linked: one value
    # independent: the written design's modes are all pure
    sol = engsim.solve(r.system)
    assert np.min(np.max(sol.kinetic_energy_percent, axis=1)) == pytest.approx(100.0, abs=1e-6)


# ----------------------------------------------------------------------------- links, units, projection
def test_links_and_projection_in_a_mm_file(tmp_path, capsys):
    cg = (0.10, 0.05, 0.30)
    system = symmetric(cg=cg)
    inp = tmp_path / "mm.toml"
    write_toml(system, inp, units="mm")
    # m0 sits at x = 400 mm, y = 250 mm: its box excludes x, so the start is its projection
    design = tmp_path / "d.toml"
    design.write_text("""
[[variables]]
name = "m0.position"
min = [300, 200, 50]
max = [380, 300, 150]

[[variables]]
name = "m1.position"
mirror_of = "m0.position"
plane = "xz"

[[variables]]
name = "m0.rates"
min = [1.5e2, 4e1, 6e1]
max = [2.5e2, 6e1, 1e2]

[[variables]]
name = "m3.rates"
same_as = "m0.rates"

[objective]
maximize = "min_dominant_kinetic_energy_percent"

[optimizer]
generations = 8
""")
    out = tmp_path / "out.toml"
    code, text, err = run(capsys, "optimize", inp, "--design", design, "-o", out)
    assert code == 0, err
    assert "m0.position.x: 400 -> 380" in text  # the projection is reported
    assert 'units = "mm"' in out.read_text()
    got = engsim.read_input(out)
    m = {mt.name: mt for mt in got.mounts}
    p0, p1 = np.array(m["m0"].position), np.array(m["m1"].position)
    assert p1[0] == pytest.approx(p0[0], abs=1e-15) and p1[2] == pytest.approx(p0[2], abs=1e-15)
    assert p1[1] == pytest.approx(2 * cg[1] - p0[1], abs=1e-12)  # through the C.G. plane, not y = 0
    assert tuple(m["m3"].rates) == tuple(m["m0"].rates)
    assert 0.300 <= p0[0] <= 0.380 and 0.200 <= p0[1] <= 0.300
    # untouched entries keep their input values
    assert tuple(m["m2"].position) == pytest.approx(tuple(system.mounts[2].position), abs=1e-15)
    spec = opt.read_design(design, system, units="mm")
    ev = opt.evaluate(system, spec)
    assert ev.variables["m0.position"][0] == pytest.approx(380.0)


# ----------------------------------------------------------------------------- the pinned example
def _independent(out_path):
    """Every quantity of the pinned design, recomputed from the written file."""
    system = engsim.read_input(out_path)
    sol = engsim.solve(system)
    ke = sol.kinetic_energy_percent
    pair = best_pairing(ke)
    mode_of = {d: i for i, d in enumerate(pair)}
    freq_by_dof = [sol.frequencies_hz[mode_of[j]] for j in range(6)]
    dominant = [ke[i, pair[i]] for i in range(6)]
    g = engsim.solve(dataclasses.replace(system, gravity=9.81), ratio=1.5)
    static = np.abs(g.static.x)
    return system, freq_by_dof, dominant, static


def test_pinned_example_on_the_thesis_case(tmp_path, capsys):
    design = tmp_path / "design.toml"
    design.write_text(PINNED)
    out = tmp_path / "optimized.toml"
    code, text, err = run(capsys, "optimize", "--example", "v6-diesel", "--design", design, "-o", out, "--json")
    assert code in (0, 1), err
    assert err.strip().splitlines()[-1] == f"wrote {out}"
    d = json.loads(text)
    assert out.exists()  # written also when infeasible
    system, freq, dominant, static = _independent(out)
    values = {c["quantity"]: c for c in d["constraints"]}
    np.testing.assert_allclose(values["frequency_hz"]["values"], freq, rtol=RECOMPUTED_RTOL)
    np.testing.assert_allclose(values["dominant_kinetic_energy_percent"]["values"], dominant, rtol=RECOMPUTED_RTOL)
    np.testing.assert_allclose(values["static_deflection"]["values"], static, rtol=RECOMPUTED_RTOL)
    assert d["objective"] == pytest.approx(min(dominant), rel=RECOMPUTED_RTOL)
    # satisfied flags agree with the independent numbers and the pinned bounds
    f_ok = all(lo <= f <= hi for f, lo, hi in zip(freq, [7, 7, 9, 11, 11, 0], [100, 100, 11, 14, 14, 18]))
    ke_ok = min(dominant) >= 95
    s_ok = all(s <= m for s, m in zip(static, [0.025, 0.010, 0.015, 0.02618, 0.06981, 0.02618]))
    assert [values[q]["satisfied"] for q in ("frequency_hz", "dominant_kinetic_energy_percent",
                                             "static_deflection")] == [f_ok, ke_ok, s_ok]
    assert d["feasible"] == (f_ok and ke_ok and s_ok) == (code == 0)
    # the links hold in the written file
    m = {mt.name: mt for mt in system.mounts}
    assert tuple(m["mount3"].rates) == tuple(m["mount2"].rates)
    p1, p4 = np.array(m["mount1"].position), np.array(m["mount4"].position)
    assert p4[1] == pytest.approx(2 * 0.0693 - p1[1], abs=1e-12) and p4[0] == p1[0] and p4[2] == p1[2]
    assert 1.25 <= p1[0] <= 1.40 and -0.30 <= p1[1] <= -0.20 and 0.40 <= p1[2] <= 0.50
    if code == 1:  # the text report names every miss with its amount
        code2, text2, _ = run(capsys, "optimize", "--example", "v6-diesel", "--design", design, "-o", out)
        assert code2 == 1 and "NO FEASIBLE DESIGN FOUND" in text2
        for j, (f, lo, hi) in enumerate(zip(freq, [7, 7, 9, 11, 11, 0], [100, 100, 11, 14, 14, 18])):
            if f < lo:
                dof = engsim.DOF_NAMES[j]
                assert f"frequency_hz [{dof}]: {f:.6g} Hz, below min {lo:g} by {lo - f:.6g} Hz" in text2


def test_feasible_optimum_recomputed_from_the_written_file(tmp_path, capsys):
    design = tmp_path / "design.toml"
    design.write_text(v6_rates_design(generations=25))
    out = tmp_path / "optimized.toml"
    plot = tmp_path / "conv.png"
    code, text, err = run(capsys, "optimize", "--example", "v6-diesel", "--design", design, "-o", out, "--json",
                          "--plot", plot)
    assert code == 0, err
    d = json.loads(text)
    assert list(d) == list(opt_report().JSON_KEYS)
    assert d["feasible"] is True
    assert set(d["start"]) == {"objective", "feasible"}
    assert all(set(c) == {"quantity", "values", "min", "max", "satisfied"} for c in d["constraints"])
    assert np.shape(d["frequencies_hz"]) == (6,) and np.shape(d["kinetic_energy_percent"]) == (6, 6)
    assert d["evaluations"] > 0 and d["seconds"] > 0
    assert set(d["variables"]) == {f"mount{i}.{q}" for i in range(1, 5) for q in ("rates", "angles_deg")}
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert err.strip().splitlines()[-1] == f"wrote 2 files in {tmp_path}/: optimized.toml, conv.png"
    # independent recomputation from the written file
    system = engsim.read_input(out)
    sol = engsim.solve(system, ratio=1.4)
    assert np.all((sol.frequencies_hz >= 4.0) & (sol.frequencies_hz <= 20.0))
    assert np.all(np.abs(sol.static.x) <= np.array([0.005, 0.005, 0.015, 0.02, 0.02, 0.02]) * (1 + 1e-6))
    ke = sol.kinetic_energy_percent
    pair = best_pairing(ke)
    assert d["objective"] == pytest.approx(min(ke[i, pair[i]] for i in range(6)), rel=RECOMPUTED_RTOL)
    np.testing.assert_allclose(d["frequencies_hz"], sol.frequencies_hz, rtol=RECOMPUTED_RTOL)
    start = engsim.solve(v6())
    sp = best_pairing(start.kinetic_energy_percent)
    assert d["start"]["objective"] == pytest.approx(min(start.kinetic_energy_percent[i, sp[i]] for i in range(6)),
                                                    rel=1e-12)
    assert d["objective"] > d["start"]["objective"] + 5  # a real improvement (38.97 -> ~69 %)
    for m0, m in zip(v6().mounts, system.mounts):  # within the bounds
        assert np.all(np.array(m.rates) >= np.array(m0.rates) * 0.7 * (1 - 1e-12))
        assert np.all(np.array(m.rates) <= np.array(m0.rates) * 1.3 * (1 + 1e-12))
        assert np.all(np.abs(np.array(m.angles_deg) - m0.angles_deg) <= 15 + 1e-9)


def test_bundled_v6_design_file_optimizes_to_a_feasible_design(tmp_path, capsys):
    """engsim/examples/v6-diesel/design.toml: what it promises about its variables, and an optimum whose
    every constraint holds when recomputed from the written optimized.toml with engsim.solve."""
    import tomllib
    path = engsim.example_path("v6-diesel", "design")
    doc = tomllib.loads(path.read_text(encoding="utf-8"))
    thesis = v6()
    # four mounts, rates +-30 % and angles +-15 degrees of INPUT.2's, nothing else free (positions fixed)
    bounds = {v["name"]: (np.array(v["min"], float), np.array(v["max"], float)) for v in doc["variables"]}
    assert set(bounds) == {f"mount{i}.{q}" for i in range(1, 5) for q in ("rates", "angles_deg")}
    for m in thesis.mounts:
        lo, hi = bounds[f"{m.name}.rates"]
        np.testing.assert_allclose(lo, 0.7 * np.array(m.rates), rtol=1e-12)
        np.testing.assert_allclose(hi, 1.3 * np.array(m.rates), rtol=1e-12)
        lo, hi = bounds[f"{m.name}.angles_deg"]
        np.testing.assert_array_equal(lo, np.array(m.angles_deg) - 15)
        np.testing.assert_array_equal(hi, np.array(m.angles_deg) + 15)
    cons = {c["quantity"]: c for c in doc["constraints"]}
    out = tmp_path / "optimized.toml"
    code, text, err = run(capsys, "optimize", "--example", "v6-diesel", "--design", path, "-o", out, "--json")
    assert code == 0, err
    d = json.loads(text)
    assert d["feasible"] is True and d["start"]["feasible"] is False  # INPUT.2 misses the KE floor
    system = engsim.read_input(out)
    for m0, m in zip(thesis.mounts, system.mounts):
        assert tuple(m.position) == tuple(m0.position)
        lo, hi = bounds[f"{m.name}.rates"]
        assert np.all(np.array(m.rates) >= lo * (1 - 1e-12)) and np.all(np.array(m.rates) <= hi * (1 + 1e-12))
        lo, hi = bounds[f"{m.name}.angles_deg"]
        assert np.all(np.array(m.angles_deg) >= lo - 1e-9) and np.all(np.array(m.angles_deg) <= hi + 1e-9)
    # every constraint of the file, recomputed (SI; pairing by brute force)
    tol = 1e-6
    sol = engsim.solve(system)
    f, ke = sol.frequencies_hz, sol.kinetic_energy_percent
    pair = best_pairing(ke)
    mode_of = {dof: i for i, dof in enumerate(pair)}
    c = cons["frequency_hz"]
    assert c["by"] == "dominant_dof"
    f_dof = np.array([f[mode_of[j]] for j in range(6)])
    assert np.all(f_dof >= np.array(c["min"]) * (1 - tol)) and np.all(f_dof <= np.array(c["max"]) * (1 + tol))
    dominant = np.array([ke[i, pair[i]] for i in range(6)])
    assert np.all(dominant >= cons["dominant_kinetic_energy_percent"]["min"] * (1 - tol))
    c = cons["static_deflection"]
    static = np.abs(engsim.solve(dataclasses.replace(system, gravity=c["gravity"]), ratio=c["ratio"]).static.x)
    assert np.all(static <= np.array(c["max"]) * (1 + tol))
    assert np.all(np.diff(f) >= cons["frequency_gap_hz"]["min"] * (1 - tol))
    c = cons["idle_isolation_margin"]
    firing = c["idle_rpm"] / 60.0 * c["cylinders"] / 2.0  # four-stroke: cylinders / 2 firings per turn
    assert firing / (math.sqrt(2.0) * f[-1]) >= c["min"] * (1 - tol)
    # the objective, recomputed, and a real improvement over INPUT.2
    assert doc["objective"] == {"maximize": "min_dominant_kinetic_energy_percent"}
    assert d["objective"] == pytest.approx(dominant.min(), rel=RECOMPUTED_RTOL)
    start = engsim.solve(thesis).kinetic_energy_percent
    sp = best_pairing(start)
    start_dominant = min(start[i, sp[i]] for i in range(6))
    assert start_dominant < cons["dominant_kinetic_energy_percent"]["min"]
    assert d["start"]["objective"] == pytest.approx(start_dominant, rel=1e-12)
    assert d["objective"] > start_dominant + 20  # 39 % -> 69 %


def test_blas_threads_limited_while_optimizing_and_restored(tmp_path, monkeypatch):
    """Every OpenBLAS loaded (numpy's and scipy's wheels ship one each on Linux) runs one thread inside
    optimize and gets its own count back afterwards, also when the block raises."""
    import scipy.optimize  # noqa: F401  (loads scipy's OpenBLAS)
    controls = opt._openblas_controls()
    maps = open("/proc/self/maps").read() if sys.platform.startswith("linux") else ""
    if "openblas" not in maps.lower():
        pytest.skip("no OpenBLAS loaded in this process")
    assert controls, "an OpenBLAS is loaded but its thread control was not found"
    before = [get() for get, _ in controls]
    for _, set_ in controls:
        set_(2)
    try:
        if [get() for get, _ in controls] != [2] * len(controls):
            pytest.skip("OpenBLAS refuses 2 threads here (one core)")
        seen = []
        real = opt._Problem.evaluate

        def spy(self, U, **kw):
            seen.append([get() for get, _ in controls])
            return real(self, U, **kw)

        monkeypatch.setattr(opt._Problem, "evaluate", spy)
        design = tmp_path / "design.toml"
        design.write_text(v6_rates_design(generations=2))
        opt.optimize(v6(), opt.read_design(design, v6()), seed=1)
        assert seen and all(s == [1] * len(controls) for s in seen)
        assert [get() for get, _ in controls] == [2] * len(controls)
        with pytest.raises(RuntimeError):
            with opt.limited_blas_threads(1):
                assert [get() for get, _ in controls] == [1] * len(controls)
                raise RuntimeError
        assert [get() for get, _ in controls] == [2] * len(controls)
    finally:
        for (_, set_), k in zip(controls, before):
            set_(k)


def test_example_path_of_the_design_file():
    assert engsim.example_path("v6-diesel", "design").name == "design.toml"
    with pytest.raises(OptionError, match="no design file"):
        engsim.example_path("v6-diesel-cradle", "design")
    with pytest.raises(OptionError, match="unknown example file"):
        engsim.example_path("v6-diesel", "drawing")


@pytest.mark.slow  # engsim verify of the bundled example: 2-20 s on the shared 2-core machine
def test_verify_on_the_optimum_passes(tmp_path, capsys):
    design = tmp_path / "design.toml"
    design.write_text(v6_rates_design(generations=10))
    out = tmp_path / "optimized.toml"
    code, text, err = run(capsys, "optimize", "--example", "v6-diesel", "--design", design, "-o", out, "--json",
                          "--verify")
    assert code == 0, err
    d = json.loads(text)
    assert list(d) == list(opt_report().JSON_KEYS) + ["verified"]
    assert d["verified"] is True and d["feasible"] is True


def opt_report():
    from engsim.report import optimize as report
    return report


def test_reproducible_with_a_seed(tmp_path):
    design = tmp_path / "design.toml"
    design.write_text(v6_rates_design(generations=8))
    spec = opt.read_design(design, v6())
    a = opt.optimize(v6(), spec, seed=7, method="global")
    b = opt.optimize(v6(), spec, seed=7, method="global")
    assert a.objective == b.objective and a.evaluations == b.evaluations
    assert json.dumps(a.variables) == json.dumps(b.variables)
    assert [h.objective for h in a.history] == [h.objective for h in b.history]
    c = opt.optimize(v6(), spec, seed=8, method="global")
    assert json.dumps(c.variables) != json.dumps(a.variables)  # the seed matters
    # one progress call for the start and one per generation
    calls = []
    opt.optimize(v6(), spec, seed=7, method="global", progress=lambda *a: calls.append(a))
    assert [c[0] for c in calls] == list(range(spec.settings.generations + 1))
    assert calls[3][2].startswith("generation 3: objective ")


# ----------------------------------------------------------------------------- other quantities
def test_other_quantities_match_independent_computations(tmp_path):
    system = v6()
    design = tmp_path / "d.toml"
    design.write_text("""
ke_mass = "diagonal"

[[variables]]
name = "mount1.rates"
min = 4e4
max = 3e5

[[constraints]]
quantity = "frequency_gap_hz"
min = 0.5

[[constraints]]
quantity = "idle_isolation_margin"
idle_rpm = 750
cylinders = 6
min = 1.0

[[constraints]]
quantity = "dominant_kinetic_energy_percent"
by = "dominant_dof"
min = [50, 50, 50, 50, 50, 50]

[objective]
minimize = "sum_squared_kinetic_energy_deficit"
""")
    spec = opt.read_design(design, system)
    ev = opt.evaluate(system, spec, system)
    sol = engsim.solve(system)
    m_diag = np.diag(sol.mass_matrix)
    v = sol.modes.vectors
    ke = 100 * (v ** 2 * m_diag[:, None]).T / np.sum(v ** 2 * m_diag[:, None], axis=0)[:, None]
    np.testing.assert_allclose(ev.kinetic_energy_percent, ke, rtol=1e-12, atol=1e-12)
    assert np.all(ev.kinetic_energy_percent >= 0)
    pair = best_pairing(ke)
    deficit = sum((100 - ke[i, pair[i]]) ** 2 for i in range(6))
    assert ev.objective == pytest.approx(deficit, rel=1e-12)
    c = {x.quantity: x for x in ev.constraints}
    np.testing.assert_allclose(c["frequency_gap_hz"].values, np.diff(sol.frequencies_hz), rtol=1e-12)
    idle = frf.idle_shake(system, rpm=750, cylinders=6, amplitude=1.0)
    assert c["idle_isolation_margin"].values[0] == pytest.approx(idle.margin, rel=1e-12)
    assert c["idle_isolation_margin"].satisfied == (idle.margin >= 1.0)
    mode_of = {d: i for i, d in enumerate(pair)}
    np.testing.assert_allclose(c["dominant_kinetic_energy_percent"].values, [ke[mode_of[j], j] for j in range(6)],
                               rtol=1e-12)
    r = opt.optimize(system, spec, method="local")
    assert r.objective <= ev.objective


def test_torque_roll_axis_and_idle_force_objectives(tmp_path):
    system = v6()
    base = '[[variables]]\nname = "mount3.angles_deg"\nmin = [-15, -90, -15]\nmax = [15, -60, 15]\n\n'
    d1 = tmp_path / "tra.toml"
    d1.write_text(base + '[objective]\nminimize = "torque_roll_axis_misalignment_deg"\n'
                  '[optimizer]\npolish_iterations = 15\n')
    spec = opt.read_design(d1, system)
    ev = opt.evaluate(system, spec)
    sol = engsim.solve(system)
    axes = properties.elastic_axes(sol.stiffness_matrix).axes
    tra = properties.torque_roll_axis(system.body.inertia_array, (0, 1, 0))
    angle = min(math.degrees(math.acos(min(1.0, abs(float(a @ tra))))) for a in axes)
    assert ev.objective == pytest.approx(angle, rel=1e-9)
    r = opt.optimize(system, spec, method="local")
    assert r.objective < ev.objective
    sol_r = engsim.solve(r.system)
    axes_r = properties.elastic_axes(sol_r.stiffness_matrix).axes
    assert r.objective == pytest.approx(min(math.degrees(math.acos(min(1.0, abs(float(a @ tra))))) for a in axes_r),
                                        rel=1e-9)
    d2 = tmp_path / "idle.toml"
    d2.write_text(base + '[objective]\nminimize = "idle_mount_force"\nidle_rpm = 750\ncylinders = 6\n'
                  'torque_amplitude = [100, 30, 10]\n[optimizer]\npolish_iterations = 10\n')
    spec = opt.read_design(d2, system)
    ev = opt.evaluate(system, spec)
    idle = frf.idle_shake(system, rpm=750, cylinders=6, amplitude=[100, 30, 10])
    assert ev.objective == pytest.approx(np.max(np.linalg.norm(np.abs(idle.mount_forces), axis=-1)), rel=1e-12)
    r = opt.optimize(system, spec, method="local")
    assert r.objective <= ev.objective
    idle_r = frf.idle_shake(r.system, rpm=750, cylinders=6, amplitude=[100, 30, 10])
    assert r.objective == pytest.approx(np.max(np.linalg.norm(np.abs(idle_r.mount_forces), axis=-1)), rel=1e-9)


def test_several_bodies_by_dominant_dof(tmp_path):
    system = engsim.read_input(engsim.example_path("v6-diesel-cradle"))
    design = tmp_path / "d.toml"
    design.write_text("""
[[variables]]
name = "mount1.rates.compression"
min = 1.5e5
max = 3e5

[[constraints]]
quantity = "frequency_hz"
by = "dominant_dof"
min = 0.0
max = 100.0

[objective]
maximize = "min_dominant_kinetic_energy_percent"

[optimizer]
generations = 3
polish_iterations = 3
""")
    spec = opt.read_design(design, system)
    r = opt.optimize(system, spec)
    assert len(r.frequencies_hz) == 12 and np.shape(r.kinetic_energy_percent) == (12, 12)
    assert r.constraints[0].labels == system.dof_names and len(r.constraints[0].values) == 12
    sol = engsim.solve(r.system)
    np.testing.assert_allclose(sorted(r.constraints[0].values), sol.frequencies_hz, rtol=RECOMPUTED_RTOL)
    bad = tmp_path / "bad.toml"
    bad.write_text(design.read_text().replace("min = 0.0", "min = [0, 0, 0, 0, 0, 0]"))
    with pytest.raises(InputError, match="expected 12"):
        opt.read_design(bad, system)


# ----------------------------------------------------------------------------- gradients
def _rows_and_objective(problem, U):
    b = problem.evaluate(U)
    return np.concatenate([problem.row_values(b), problem.dominant_ke(b)], axis=1)


def test_row_jacobian_matches_a_richardson_difference(tmp_path):
    design = tmp_path / "d.toml"
    design.write_text(v6_rates_design())
    system = v6()
    problem = opt._Problem(system, opt.read_design(design, system))
    u = problem.to_u(problem.ps.as_vector()) * 0.9 + 0.05  # inside the box, away from the bounds
    b0 = problem.evaluate(u[None])
    jac = problem.base_jacobian(u, b0, analytic=False)
    rows = problem.row_jacobian(b0, jac)
    _, _, dke = problem.objective_parts(b0, jac)
    got = np.vstack([rows, dke])

    def central(h):
        plus = u + h * np.eye(len(u))
        minus = u - h * np.eye(len(u))
        return ((_rows_and_objective(problem, plus) - _rows_and_objective(problem, minus)) / (2 * h)).T

    d1, d2 = central(1e-4), central(5e-5)
    richardson = (4 * d2 - d1) / 3
    scale = np.max(np.abs(richardson), axis=1, keepdims=True)
    np.testing.assert_allclose(got / scale, richardson / scale, atol=JACOBIAN_RTOL)


@pytest.mark.parametrize("design_text, system_of", [
    (v6_rates_design(), v6),      # rates and angles, every mount
    (PINNED, v6),                 # positions and angles, same_as and mirror links (chain rule of the links)
])
def test_analytic_gradient_of_objective_and_constraints_matches_a_finite_difference(tmp_path, design_text,
                                                                                     system_of):
    """The polish's gradient (analytic sensitivities through the rows' chain rule) against an
    independent Richardson central difference of the rows and objective pieces themselves."""
    design = tmp_path / "d.toml"
    design.write_text(design_text)
    system = system_of()
    problem = opt._Problem(system, opt.read_design(design, system))
    u = problem.to_u(problem.ps.as_vector()) * 0.9 + 0.05
    b0 = problem.evaluate(u[None])
    an = problem.base_jacobian(u, b0, analytic=True)
    _, _, dke = problem.objective_parts(b0, an)
    got = np.vstack([problem.row_jacobian(b0, an), dke])

    def central(h):
        plus = u + h * np.eye(len(u))
        minus = u - h * np.eye(len(u))
        return ((_rows_and_objective(problem, plus) - _rows_and_objective(problem, minus)) / (2 * h)).T

    d1, d2 = central(1e-4), central(5e-5)
    richardson = (4 * d2 - d1) / 3
    scale = np.max(np.abs(richardson), axis=1, keepdims=True)
    np.testing.assert_allclose(got / scale, richardson / scale, atol=JACOBIAN_RTOL)
    fd = problem.base_jacobian(u, b0, analytic=False)  # and the optimizer's own finite differences agree
    for key in ("freq", "static", "ke"):
        s = np.max(np.abs(fd[key]))
        np.testing.assert_allclose(an[key] / s, fd[key] / s, atol=JACOBIAN_RTOL)


# ----------------------------------------------------------------------------- bad input
GOOD = '[[variables]]\nname = "mount1.rates"\nmin = 1e5\nmax = 3e5\n\n[objective]\nmaximize = ' \
       '"min_dominant_kinetic_energy_percent"\n'

BAD = {  # case: (design text, the text of the line the error must name (None: no line), field, fragment)
    "unknown parameter": (GOOD.replace("mount1.rates", "mount9.rates"), 'name = "mount9', "variables[0].name",
                          "mount9"),
    "renamed parameter": (GOOD.replace("mount1.rates", "mount1.rate.compression"), "name =", "variables[0].name",
                          "renamed: use mount1.rates.compression"),
    "inverted bound": (GOOD.replace("min = 1e5\nmax = 3e5", "min = 3e5\nmax = 1e5"), "min = 3e5",
                       "variables[0].min", "inverted bound"),
    "link to a missing entry": (GOOD + '[[variables]]\nname = "mount2.rates"\nsame_as = "mount7.rates"\n',
                                "same_as", "variables[1].same_as", "missing entry"),
    "link of unlike quantities": (GOOD + '[[variables]]\nname = "mount2.rates"\nsame_as = "mount1.position"\n',
                                  "same_as", "variables[1].same_as", "different quantities"),
    "chained link": (GOOD + '[[variables]]\nname = "mount2.rates"\nsame_as = "mount1.rates"\n'
                     '[[variables]]\nname = "mount3.rates"\nsame_as = "mount2.rates"\n', 'same_as = "mount2',
                     "variables[2].same_as", "itself linked"),
    "mirror of rates": (GOOD + '[[variables]]\nname = "mount2.rates"\nmirror_of = "mount1.rates"\nplane = "xz"\n',
                        "mirror_of", "variables[1].mirror_of", "only positions"),
    "mirror without plane": (GOOD + '[[variables]]\nname = "mount4.position"\nmirror_of = "mount1.position"\n',
                             "mirror_of", "variables[1].plane", "mirror plane"),
    "entry named twice": (GOOD + '[[variables]]\nname = "mount1.rates.lateral"\nmin = 1\nmax = 2\n',
                          "mount1.rates.lateral", "variables[1].name", "already set"),
    "free variable without max": (GOOD.replace("max = 3e5\n", ""), "[[variables]]", "variables[0].max",
                                  "missing max"),
    "wrong length": (GOOD.replace("min = 1e5", "min = [1e5, 2e5]"), "min =", "variables[0].min", "expected 3"),
    "unknown quantity": (GOOD + '[[constraints]]\nquantity = "frequency"\nmin = 1\n', "quantity",
                         "constraints[0].quantity", "unknown quantity"),
    "constraint wrong length": (GOOD + '[[constraints]]\nquantity = "frequency_hz"\nmin = [1, 2]\n', "min = [1, 2]",
                                "constraints[0].min", "expected 6"),
    "static needs a vector": (GOOD + '[[constraints]]\nquantity = "static_deflection"\nmax = 0.01\n', "max = 0.01",
                              "constraints[0].max", "expected 6"),
    "inverted constraint": (GOOD + '[[constraints]]\nquantity = "frequency_gap_hz"\nmin = 2\nmax = 1\n', "min = 2",
                            "constraints[0].min", "inverted bound"),
    "unknown by": (GOOD + '[[constraints]]\nquantity = "frequency_hz"\nby = "dof"\nmin = 1\n', "by =",
                   "constraints[0].by", "dominant_dof"),
    "unknown constraint key": (GOOD + '[[constraints]]\nquantity = "frequency_hz"\nratio = 2\nmin = 1\n', "ratio",
                               "constraints[0].ratio", "unknown key"),
    "unknown objective": (GOOD.replace("min_dominant", "max_dominant"), "maximize", "objective.maximize",
                          "unknown objective"),
    "wrong sense": (GOOD.replace("maximize", "minimize"), "minimize", "objective.minimize", "is maximized"),
    "missing objective": (GOOD.split("[objective]")[0], None, "objective", "missing [objective]"),
    "idle force without rpm": (GOOD.replace('maximize = "min_dominant_kinetic_energy_percent"',
                                            'minimize = "idle_mount_force"\ncylinders = 6\ntorque_amplitude = 100'),
                               "[objective]", "objective.idle_rpm", "missing idle_rpm"),
    "unknown top-level key": ("tolerance = 1\n" + GOOD, "tolerance", "tolerance", "unknown key"),
    "toml syntax": (GOOD + "[[constraints]\n", "[[constraints]", "", "TOML syntax error"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_design_exits_2_with_one_located_line(tmp_path, capsys, case):
    text, marker, fld, fragment = BAD[case]
    line = None if marker is None else next(i + 1 for i, ln in enumerate(text.splitlines()) if marker in ln)
    design = tmp_path / "design.toml"
    design.write_text(text)
    out = tmp_path / "out.toml"
    code, stdout, err = run(capsys, "optimize", "--example", "v6-diesel", "--design", design, "-o", out)
    assert code == 2
    assert stdout == "" and len(err.strip().splitlines()) == 1, err
    where = f"{design}:{line}: " if line else f"{design}: "
    assert err.startswith(f"error: {where}"), err
    assert fld in err and fragment in err, err
    assert not out.exists()


@pytest.mark.parametrize("argv, fragment", [
    (["--method", "newton"], "invalid choice"),
    (["--seed", "-1"], "--seed"),
    (["--plot", "c.pdf"], ".png or .svg"),
    (["-o", "out.txt"], "*.toml"),
])
def test_bad_options_exit_2(tmp_path, capsys, argv, fragment):
    design = tmp_path / "design.toml"
    design.write_text(GOOD)
    args = ["optimize", "--example", "v6-diesel", "--design", design, "-o", tmp_path / "out.toml"] + argv
    code, stdout, err = run(capsys, *args)
    assert code == 2 and len(err.strip().splitlines()) == 1 and fragment in err, err


def test_library_errors_are_engsim_errors():
    system = v6()
    with pytest.raises(InputError, match="cannot read design file"):
        opt.read_design("/nonexistent/design.toml", system)


def test_optimize_refuses_bad_method_and_seed(tmp_path):
    design = tmp_path / "design.toml"
    design.write_text(GOOD)
    spec = opt.read_design(design, v6())
    with pytest.raises(OptionError, match="unknown method"):
        opt.optimize(v6(), spec, method="newton")
    with pytest.raises(OptionError, match="seed"):
        opt.optimize(v6(), spec, seed=-1)


def test_analytic_side_never_imports_mujoco(tmp_path):
    design = tmp_path / "design.toml"
    design.write_text(GOOD + "[optimizer]\ngenerations = 2\npolish_iterations = 2\n")
    code = ("import sys, engsim; from engsim.studies import optimize as o; from engsim.report import optimize as r; "
            f"s = engsim.read_input(engsim.example_path('v6-diesel')); res = o.optimize(s, o.read_design({str(design)!r}, s)); "
            "r.format_text(res); r.to_dict(res); "
            "assert 'mujoco' not in sys.modules, 'mujoco imported'")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


# ----------------------------------------------------------------------------- robustness
def three_mounts():
    import systems  # tests/systems.py
    return systems.three_mount_skewed()


def test_rate_corners_are_every_sign_combination():
    f = opt.rate_corners(3, 10.0, "all")
    assert f.shape == (1 + 2 ** 9, 3, 3)
    assert np.all(f[0] == 1.0)
    rows = {tuple(np.round(x.ravel(), 12)) for x in f[1:]}
    assert len(rows) == 2 ** 9 and all(set(r) <= {0.9, 1.1} for r in rows)
    s = opt.rate_corners(3, 10.0, 16, seed=5)
    assert s.shape == (17, 3, 3) and np.array_equal(s, opt.rate_corners(3, 10.0, 16, seed=5))


def test_tolerance_share_counted_independently(tmp_path, capsys):
    system = three_mounts()
    f0 = engsim.solve(system).frequencies_hz
    design = tmp_path / "d.toml"
    # a band that the nominal design meets and some +-10 % corners leave
    design.write_text(f"""
[[variables]]
name = "right.rates.compression"
min = 1e5
max = 4e5

[[constraints]]
quantity = "frequency_hz"
by = "mode"
max = [{f0[0] * 1.02}, inf, inf, inf, inf, {f0[5] * 1.03}]

[objective]
maximize = "min_dominant_kinetic_energy_percent"
""")
    spec = opt.read_design(design, system)
    rb = opt.robustness(system, spec, system, 10.0, samples=50)
    assert rb.all_corners and rb.corners == 2 ** 9 and rb.monte_carlo == 50
    meets = 0
    for f in opt.rate_corners(3, 10.0, "all")[1:]:
        mounts = tuple(dataclasses.replace(m, rates=tuple(np.array(m.rates) * k)) for m, k in zip(system.mounts, f))
        fr = engsim.solve(dataclasses.replace(system, mounts=mounts)).frequencies_hz
        slack = 1 + opt.FEASIBILITY_RTOL  # an entry within this fraction of its bound counts as met
        meets += bool(fr[0] <= f0[0] * 1.02 * slack and fr[5] <= f0[5] * 1.03 * slack)
    assert rb.corners_meeting == meets and 0 < meets < 2 ** 9
    inp = tmp_path / "three.toml"
    write_toml(system, inp)
    code, text, err = run(capsys, "optimize", inp, "--design", design, "-o", tmp_path / "o.toml", "--json",
                          "--method", "local", "--tolerance", "rates=10%")
    d = json.loads(text)
    assert list(d) == list(opt_report().JSON_KEYS) + ["robustness"]
    assert d["robustness"]["corners"] == 512 and d["robustness"]["tolerance_percent"] == 10.0
    assert 0 <= d["robustness"]["corner_share"] <= 1 and d["robustness"]["monte_carlo"] == opt.TOLERANCE_MONTE_CARLO


def test_robust_objective_is_the_worst_corner(tmp_path):
    system = three_mounts()
    design = tmp_path / "d.toml"
    design.write_text("""
[[variables]]
name = "left.rates"
min = 5e4
max = 3e5

[objective]
maximize = "robust_min_dominant_kinetic_energy_percent"
rate_tolerance_percent = 15
corners = "all"

[optimizer]
generations = 2
polish_iterations = 2
""")
    spec = opt.read_design(design, system)
    ev = opt.evaluate(system, spec)
    worst = math.inf
    for f in opt.rate_corners(3, 15.0, "all"):
        mounts = tuple(dataclasses.replace(m, rates=tuple(np.array(m.rates) * k)) for m, k in zip(system.mounts, f))
        ke = engsim.solve(dataclasses.replace(system, mounts=mounts)).kinetic_energy_percent
        p = best_pairing(ke)
        worst = min(worst, min(ke[i, p[i]] for i in range(6)))
    assert ev.objective == pytest.approx(worst, rel=1e-10)
    nominal = engsim.solve(system).kinetic_energy_percent
    p = best_pairing(nominal)
    assert ev.objective < min(nominal[i, p[i]] for i in range(6))  # the corners are worse than nominal


def test_failed_verification_exits_1(tmp_path, capsys, monkeypatch):
    import engsim.sim.verify as verify_module

    class Failed:
        passed = False

        def to_dict(self):
            return {"passed": False, "failures": ["mode 1: frequency off by 2e-3"]}

    monkeypatch.setattr(verify_module, "verify", lambda system, **kw: Failed())
    design = tmp_path / "design.toml"
    design.write_text(GOOD + "[optimizer]\ngenerations = 2\npolish_iterations = 2\n")
    args = ["optimize", "--example", "v6-diesel", "--design", design, "-o", tmp_path / "o.toml", "--verify"]
    code, text, err = run(capsys, *args)
    assert code == 1 and "FAILED: mode 1: frequency off by 2e-3" in text
    code, text, err = run(capsys, *args, "--json")
    assert code == 1 and json.loads(text)["verified"] is False and json.loads(text)["feasible"] is True


@pytest.mark.parametrize("key, value", [("population", 10 ** 9), ("generations", 10 ** 8),
                                        ("polish_iterations", 10 ** 7), ("polish_starts", 1000)])
def test_optimizer_settings_beyond_their_limits_are_located_errors(tmp_path, key, value):
    """A population of 1e9 used to reach numpy's allocation (4 TiB) and a MemoryError traceback: every
    [optimizer] setting has an upper limit (OPTIMIZER_LIMITS), refused with the file's line."""
    def with_setting(v):  # the design's [optimizer] holds generations = 30 already
        base = v6_rates_design()
        return base.replace("generations = 30\n", f"generations = {v}\n") if key == "generations" else \
            base.replace("[optimizer]\n", f"[optimizer]\n{key} = {v}\n")

    text = with_setting(value)
    design = tmp_path / "d.toml"
    design.write_text(text)
    with pytest.raises(engsim.InputError) as info:
        opt.read_design(design, v6())
    line = text.split("\n").index(f"{key} = {value}") + 1
    assert info.value.field == f"optimizer.{key}" and info.value.line == line
    assert f"{opt.OPTIMIZER_LIMITS[key]:,}" in str(info.value) and "OPTIMIZER_LIMITS" in str(info.value)
    design.write_text(with_setting(opt.OPTIMIZER_LIMITS[key]))
    assert opt.read_design(design, v6()).settings.__dict__[key] == opt.OPTIMIZER_LIMITS[key]  # the limit itself is allowed

"""``engsim interactive``: ENGSIM's dialogue (thesis Appendix A), piped, in-process and on a real terminal.

Expected numbers come from the thesis printout (tests/data/appendix-a-expected.json), from closed forms
(the static mount forces carry the weight; mass-normalized shapes have V^T M V = I) or from an independent
computation in the test (``engsim solve`` on a file edited as text).
"""

from __future__ import annotations

import io
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pexpect
import pytest

import engsim
from engsim import interactive
from engsim.cli import main
from engsim.io import read_input, read_legacy
from engsim.report import text

ROOT = Path(__file__).resolve().parents[1]

#: Two roundings of one value to the same d decimals (the thesis's and engsim's) differ by 0 or one unit of
#: the last place, both being on that grid: one unit plus a guard for binary round-off at the tie.
ROUND_GUARD = 1e-9


def one_unit(decimals: int) -> float:
    return 10.0 ** (-decimals) + ROUND_GUARD


def half_unit(decimals: int) -> float:
    return 0.5 * 10.0 ** (-decimals) + ROUND_GUARD


#: ENGSIM's single precision (tests/test_appendix_a.py, FLOAT32_ACCUMULATION and ELASTIC_AXES_FLOAT32): K entries
#: to 1e-6 of the largest, elastic-axis components to 1e-6, on top of the printed digit.
FLOAT32_K = 1e-6
FLOAT32_AXES = 1e-6

_ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]|[\x01\x02]")
_FLOAT = re.compile(r"^[+-]?(\d+\.\d*|\.\d+|\d+)([eE][+-]?\d+)?$")

#: Appendix A's answers: the file, no changes, level 1, ratio 1.4, largest-DOF normalization, MF, QU.
APPENDIX_A_ANSWERS = ["INPUT.2", "N", "1", "1.4", "LD", "MF", "QU"]


def plain(s: str) -> str:
    return _ANSI.sub("", s).replace("\r\n", "\n")


def numbers(line: str) -> list:
    return [float(t) for t in line.split() if _FLOAT.match(t)]


def table(out: str, header: str, nrows: int, *, skip: int = 0) -> np.ndarray:
    """The numbers of the ``nrows`` lines after the first line that starts with ``header`` (after ``skip``
    lines of column titles)."""
    lines = out.splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.strip().startswith(header))
    rows = [numbers(r) for r in lines[i + 1 + skip:i + 1 + skip + nrows]]
    return np.array(rows) if len({len(r) for r in rows}) == 1 else [np.array(r) for r in rows]


def dialogue(answers, path=None, **kw):
    """Run the dialogue in-process on string streams: (exit code, output)."""
    out = io.StringIO()
    code = interactive.run(path, stdin=io.StringIO("".join(a + "\n" for a in answers)), stdout=out, **kw)
    return code, out.getvalue()


@pytest.fixture()
def workdir(tmp_path, monkeypatch):
    for name in ("INPUT.2", "GEOENG"):
        shutil.copy(engsim.example_path("v6-diesel", "input" if name == "INPUT.2" else "geometry"), tmp_path / name)
    monkeypatch.chdir(tmp_path)
    return tmp_path


# ---- Appendix A, replayed through piped standard input ------------------------------------------------------

def test_appendix_a_dialogue_replayed_through_a_pipe(workdir, expected):
    env = dict(os.environ, NO_COLOR="", TERM="xterm")  # colour would be allowed: a pipe must still get none
    res = subprocess.run([sys.executable, "-m", "engsim", "interactive", "--transcript", "dialogue.txt"],
                         input="".join(a + "\n" for a in APPENDIX_A_ANSWERS), capture_output=True, text=True,
                         cwd=workdir, env=env, timeout=120)
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert res.stderr == "" and "\x1b" not in out
    assert (workdir / "dialogue.txt").read_text() == out  # the transcript is the whole dialogue
    assert sorted(p.name for p in workdir.iterdir()) == ["GEOENG", "INPUT.2", "dialogue.txt"]

    # the prompts in Appendix A's order, each followed by its answer
    prompts = ["ENTER NAME OF FILE WITH MOUNT GEOMETRY, STIFFNESSES, and DAMPING",
               "DO YOU WANT TO CHANGE ANY OF THESE VALUES ENTER Y OR N",
               "ENTER COMPREHENSIVE LEVEL OF OUTPUT (MINIMUM= 1 MAXIMUM= 4)",
               "ENTER VALUE FOR (DYNAMIC/STATIC) STIFFNESS", "LARGEST DOF--(LD)", "OPTION", "OPTION"]
    at = 0
    for prompt, answer in zip(prompts, APPENDIX_A_ANSWERS):
        at = out.index(prompt, at)
        line = out[at:out.index("\n", at)]
        assert line.endswith(" " + answer), line
        at += len(line)
    assert out.index("MASS MATRIX EQUALS") < out.index("TORQUE ROLL AXIS") < out.index("STATIC DEFLECTIONS") \
        < out.index("THE MODE SHAPES") < out.index("NATURAL FREQUENCIES") < out.index("NORMALIZED MOUNT FORCES")
    # level 1 is Appendix A's: none of the higher levels' tables
    for more in ("VISCOUS DAMPING MATRIX", "KINETIC ENERGY DISTRIBUTION", "ELASTIC TORQUE ROLL AXIS",
                 "STATIC MOUNT LOADS", "COMPLEX (DAMPED) MODES"):
        assert more not in out

    # every printed table against the printout
    w = re.search(r"WEIGHT \(NEWTONS\)\s+(\S+)\s+MASS \(KILOGRAMS\)\s+(\S+)", out)
    assert float(w.group(1)) == pytest.approx(expected["weight_n"], abs=one_unit(2))
    assert float(w.group(2)) == pytest.approx(expected["mass_kg"], abs=one_unit(2))
    coords = table(out, "COORDINATES (METERS)", 5, skip=1)
    np.testing.assert_allclose(coords[0, :3], expected["cg_global_m"], atol=one_unit(4))
    np.testing.assert_allclose(coords[1:, 3:], expected["mount_local_m"], atol=one_unit(4))
    np.testing.assert_allclose(table(out, "MASS MATRIX EQUALS", 6), expected["mass_matrix"], atol=one_unit(2))
    k_exp = np.array(expected["stiffness_matrix"])
    np.testing.assert_allclose(table(out, "STIFFNESS MATRIX EQUALS", 6), k_exp,
                               atol=max(one_unit(2), FLOAT32_K * np.abs(k_exp).max() + half_unit(2)))
    np.testing.assert_allclose(table(out, "CENTER OF ELASTICITY", 1, skip=1)[0], expected["center_of_elasticity_m"],
                               atol=one_unit(6))
    axes = table(out, "ELASTIC CENTER ROTATION MATRIX", 3)
    for got, exp in zip(axes, np.array(expected["elastic_center_rotation_matrix"])):  # rows up to sign
        np.testing.assert_allclose(np.sign(got @ exp) * got, exp, atol=FLOAT32_AXES + half_unit(6))
    # the torque axis: engsim prints its direction; the thesis a point on it at an undefined scale
    d = table(out, "TORQUE ROLL AXIS DIRECTION", 1)[0]
    point = np.array(expected["torque_axis_point_from_cg"])
    assert np.linalg.norm(d) == pytest.approx(1, abs=3 * half_unit(4))
    scaled = d * point[1] / d[1]
    # the point's own rounding (+-0.005 of 5.25) and the direction's (+-5e-5 of ~1) scaled by 5.25/0.98
    tol = half_unit(2) + half_unit(2) * np.abs(point) / abs(point[1]) + half_unit(4) * abs(point[1] / d[1]) * 2
    assert np.all(np.abs(scaled - point) <= tol), (scaled, point)
    static = table(out, "STATIC DEFLECTIONS ARE", 5, skip=1)
    assert "DYNAMIC/STATIC STIFFNESS = 1.4" in out
    np.testing.assert_allclose(static[0], expected["static_deflection_cg"], atol=one_unit(5))
    np.testing.assert_allclose(np.stack(static[1:]), expected["static_deflection_mounts_m"], atol=one_unit(5))
    assert "normalized to largest DOF" in out
    np.testing.assert_allclose(table(out, "THE MODE SHAPES ARE", 6, skip=1),
                               expected["mode_shapes_largest_dof_columns_are_modes"], atol=one_unit(3))
    np.testing.assert_allclose(table(out, "NATURAL FREQUENCIES", 1)[0], expected["natural_frequencies_hz"],
                               atol=one_unit(2))
    forces = table(out, "NORMALIZED MOUNT FORCES ARE", 24, skip=1)[:, -4:]  # after MODE i and the mount's name
    np.testing.assert_allclose(forces.reshape(6, 4, 4), expected["normalized_mount_forces"]["by_mode_then_mount"],
                               atol=one_unit(2))
    assert out.rstrip().endswith("ENGSIM ENDS")


# ---- a real terminal ------------------------------------------------------------------------------------------

def _spawn(workdir, *args):
    env = dict(os.environ, TERM="xterm")
    env.pop("NO_COLOR", None)
    return pexpect.spawn(sys.executable, ["-m", "engsim", "interactive", *args], cwd=str(workdir), env=env,
                         encoding="utf-8", timeout=120, dimensions=(60, 220))


def _reask(child, garbage, reason):
    child.sendline(garbage)
    child.expect_exact(reason)


def _png_size(path: Path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    import imageio.v3 as iio
    img = iio.imread(path)
    assert img.ndim == 3 and img.std() > 5, "blank picture"
    return img.shape


def test_terminal_session_change_pictures_new_input_garbage_and_ctrl_c(workdir, capsys):
    child = _spawn(workdir, "INPUT.2")
    log = io.StringIO()
    child.logfile_read = log
    child.expect_exact("DO YOU WANT TO CHANGE ANY OF THESE VALUES ENTER Y OR N")
    _reask(child, "perhaps", "is not an answer to a yes-or-no question")
    child.sendline("y")
    child.expect_exact("WHAT DO YOU WANT TO CHANGE?")
    _reask(child, "QX", "is not something that can be changed")
    _reask(child, "mount9.rates", "is neither a body nor a mount")
    child.sendline("RA")
    child.expect_exact("ENTER THE MOUNT NUMBER (1-4) OR NAME")
    _reask(child, "5", "is not a mount here")
    child.sendline("1")
    child.expect_exact("COMPRESSION 223667 LATERAL 44733 FORE/AFT 44733")  # the current value
    _reask(child, "abc", "expected 3 numbers, got 1")
    _reask(child, "1e5 abc 1", "'abc' is not a number")
    _reask(child, "-5 * *", "negative rate")
    child.sendline("300000 * *")
    child.expect_exact("CHANGED MOUNT 1 (mount1) RATES (N/M): COMPRESSION 300000 LATERAL 44733 FORE/AFT 44733")
    child.expect(r"mount1\s+300000\s+44733\s+44733")  # the changed table
    child.expect_exact("DO YOU WANT TO CHANGE ANY OF THESE VALUES ENTER Y OR N")
    child.sendline("N")
    child.expect_exact("ENTER COMPREHENSIVE LEVEL OF OUTPUT")
    _reask(child, "5", "5 is outside 1..4")
    _reask(child, "one", "is not a whole number")
    child.sendline("1")
    child.expect_exact("ENTER VALUE FOR (DYNAMIC/STATIC) STIFFNESS")
    _reask(child, "x1.4", "is not a number")
    _reask(child, "0", "must be between")
    child.sendline("1.4")
    child.expect_exact("LARGEST DOF--(LD)")
    _reask(child, "LX", "is not a normalization")
    child.sendline("ld")
    child.expect(r"NATURAL FREQUENCIES \(CYCLES/SEC\)[^\n]*\n([^\r\n]+)\r?\n")
    printed = plain(child.match.group(1)).split()

    # independently: engsim solve on INPUT.2 with mount 1's compression rate edited as text
    src = (workdir / "INPUT.2").read_text()
    assert src.count("223667.") == 1
    (workdir / "changed.2").write_text(src.replace("223667.", "300000."))
    assert main(["solve", str(workdir / "changed.2"), "--json"]) == 0
    solved = json.loads(capsys.readouterr().out)["frequencies_hz"]
    assert printed == [f"{f:.2f}" for f in solved]
    assert printed != ["4.47", "5.97", "7.48", "9.87", "12.26", "16.46"]  # the change changed them

    child.expect_exact("OPTION")
    _reask(child, "ZZ", "is not an option")
    child.sendline("ms")
    child.expect_exact("ENTER THE MODE NUMBER TO BE SHOWN (1-6)")
    _reask(child, "7", "7 is outside 1..6")
    child.sendline("6")
    child.expect_exact("ENTER VIEWPOINT")
    _reask(child, "10 10", "expected 3 numbers, got 2")
    _reask(child, "0 0 0", "the eye point 0 0 0 is the C.G. itself")
    child.sendline("10 10 3")
    child.expect_exact("ENTER THE PLOT FILE NAME")
    _reask(child, ".", "is a folder")
    _reask(child, "mode6.jpg", "needs one of the extensions .png")
    child.sendline("")
    child.expect_exact("ENTER THE PLOT TITLE")
    child.sendline("")
    child.expect_exact("DRAW IN THE MOUNTS")
    child.sendline("")
    child.expect_exact("ENTER THE GEOMETRY DISPLAY FILE")
    _reask(child, "nowhere/GEOENG", "cannot read file")
    child.sendline("")
    child.expect_exact("WROTE mode6.png")
    child.expect_exact("ALSO WRITE THE ANIMATION (MP4)")
    child.sendline("n")
    child.expect_exact("DO ANOTHER MODE")
    child.sendline("n")
    child.expect_exact("OPTION")
    child.sendline("EA")
    child.expect_exact("ELASTIC CENTER ROTATION MATRIX")
    child.expect_exact("ENTER VIEWPOINT")
    child.sendline("10 12 5")
    child.expect_exact("ENTER THE PLOT FILE NAME")
    child.sendline("axes.png")
    child.expect_exact("ENTER THE PLOT TITLE")
    child.sendline("ELASTIC and TORQUE AXIS")
    child.expect_exact("DRAW IN THE MOUNTS")
    child.sendline("Y")
    child.expect_exact("WROTE axes.png")
    for name in ("new.toml", "new.dat"):
        child.expect_exact("OPTION")
        child.sendline("IN")
        child.expect_exact("ENTER THE NAME OF THE NEW INPUT FILE")
        if name == "new.toml":
            _reask(child, "", "AN ANSWER IS NEEDED HERE")
            child.sendline("INPUT.2")
            child.expect_exact("is the input file in use")
        child.sendline(name)
        child.expect_exact(f"WROTE {name}")
    child.expect_exact("OPTION")
    child.sendintr()  # Ctrl-C
    child.expect_exact("INTERRUPTED (CTRL-C): LEAVING ENGSIM")
    child.expect(pexpect.EOF)
    child.close()
    assert child.exitstatus == 130

    session = log.getvalue()
    assert "\x1b[" in session  # a terminal gets colour (a pipe does not: the Appendix A test)
    assert "Traceback" not in session
    assert _png_size(workdir / "mode6.png")[:2] == (720, 1280)
    assert _png_size(workdir / "axes.png")[:2] == (720, 1280)
    # IN wrote the changed data, and both files read back to the same model as the file edited as text
    edited = read_legacy(workdir / "changed.2")
    for name in ("new.toml", "new.dat"):
        back = read_input(workdir / name)
        assert back.mounts[0].rates == (300000.0, 44733.0, 44733.0)
        assert back.body == edited.body and [m.rates for m in back.mounts] == [m.rates for m in edited.mounts]
        assert [m.position for m in back.mounts] == [m.position for m in edited.mounts]
    assert (workdir / "INPUT.2").read_text() == src  # the input file is never touched
    assert not [p for p in workdir.iterdir() if p.name.startswith(".")]  # no temporary file left


def test_terminal_file_prompt_garbage_then_ctrl_d(workdir):
    child = _spawn(workdir)
    child.expect_exact("ENTER NAME OF FILE WITH MOUNT GEOMETRY, STIFFNESSES, and DAMPING")
    _reask(child, "no-such-file.2", "cannot read file (No such file or directory)")
    _reask(child, ".", "is a folder")
    child.expect_exact("ENTER NAME OF FILE")
    child.sendeof()  # Ctrl-D
    child.expect_exact("END OF INPUT: LEAVING ENGSIM")
    child.expect(pexpect.EOF)
    child.close()
    assert child.exitstatus == 0


# ---- in-process --------------------------------------------------------------------------------------------

def test_levels_add_their_tables_and_the_static_loads_carry_the_weight(workdir, v6):
    head = ["N"]
    _, out1 = dialogue(head + ["1", "1.4", "LD", "QU"], "INPUT.2")
    _, out2 = dialogue(head + ["2", "1.4", "LD", "QU"], "INPUT.2")
    _, out3 = dialogue(head + ["3", "2.8", "LD", "QU"], "INPUT.2")
    code, out4 = dialogue(head + ["4", "1.4", "LD", "QU"], "INPUT.2")
    assert code == 0
    level2 = ("VISCOUS DAMPING MATRIX", "STRUCTURAL DAMPING MATRIX", "KINETIC ENERGY DISTRIBUTION")
    level3 = ("ELASTIC TORQUE ROLL AXIS", "STATIC MOUNT LOADS")
    level4 = ("COMPLEX (DAMPED) MODES", "COMPLEX MODE SHAPES")
    for out, level in ((out1, 1), (out2, 2), (out3, 3), (out4, 4)):
        for k, names in enumerate((level2, level3, level4), start=2):
            for name in names:
                assert (name in out) == (level >= k), (level, name)
    # static equilibrium (closed form): the mounts' static forces on the engine add up to its weight, 0 in X, Y,
    # whatever the ratio; each printed to 0.1 N, so the sum is within 4 * 0.05 N
    loads = table(out3, "STATIC MOUNT LOADS", 4, skip=2)
    assert "STATIC RATES = DYNAMIC / 2.8" in out3
    np.testing.assert_allclose(loads[:, 3:6].sum(axis=0), [0, 0, v6.weight], atol=4 * half_unit(1))
    # ... and each mount's P Q R force is its static rate times its P Q R deflection (printed to 1e-5 m)
    rates = np.array([m.rates for m in v6.mounts]) / 2.8
    np.testing.assert_allclose(loads[:, 6:9], -rates * loads[:, 0:3], atol=rates.max() * half_unit(5) + half_unit(1))
    # the damped modes: damping ratios between 0 and 1, damped below natural frequency
    cm = table(out4, "COMPLEX (DAMPED) MODES", 6)[:, 1:4]  # after MODE's number: natural, damped Hz, zeta
    assert np.all((cm[:, 2] > 0) & (cm[:, 2] < 1)) and np.all(cm[:, 1] <= cm[:, 0])
    # damped = natural * sqrt(1 - zeta^2) by the definitions; each printed to 1e-3 Hz (zeta's 5e-5: < 1e-4 Hz)
    np.testing.assert_allclose(cm[:, 1], cm[:, 0] * np.sqrt(1 - cm[:, 2] ** 2), atol=2 * half_unit(3) + 1e-4)


def test_normalization_menu_and_the_options_that_only_print(workdir, v6):
    code, out = dialogue(["N", "1", "1.4", "LD", "NO", "MA", "KE", "HE", "MF", "QU"], "INPUT.2")
    assert code == 0
    assert "normalized to mass matrix" in out
    shapes = table(out[out.rindex("THE MODE SHAPES ARE"):], "THE MODE SHAPES ARE", 6, skip=1)
    m = np.zeros((6, 6))  # from the input: diag(mass) and the inertia tensor about the C.G.
    m[:3, :3] = np.eye(3) * v6.body.mass
    m[3:, 3:] = v6.body.inertia_array
    # V^T M V = I (closed form of the mass normalization), to the printed digits' bound |V|^T |M| |dV| * 2
    dv = half_unit(3)
    bound = 2 * np.abs(shapes).T @ np.abs(m) @ np.full((6, 6), dv) + 1e-12
    assert np.all(np.abs(shapes.T @ m @ shapes - np.eye(6)) <= bound)
    ke = table(out, "KINETIC ENERGY DISTRIBUTION", 6, skip=1)
    np.testing.assert_allclose(ke[:, 2:8].sum(axis=1), 100, atol=6 * half_unit(1))  # shares of each mode
    for code_ in interactive.MENU:
        assert f"   {code_}  " in out  # HE names every option
    assert out.count("NORMALIZED MOUNT FORCES ARE") == 1


def test_every_edit_goes_through_the_readers_rules(workdir, v6, tmp_path):
    # the same value in a file: the legacy reader's message and hint
    bad = (workdir / "INPUT.2").read_text().replace("223667.", "-5.")
    (tmp_path / "bad.2").write_text(bad)
    with pytest.raises(engsim.InputError) as err:
        read_legacy(tmp_path / "bad.2")
    answers = ["Y", "RA", "mount1", "-5 * *", "1e30 * *", "300000 * *",  # sign, then the readers' range
               "Y", "WE", "0", "2940", "Y", "IN", "1 1 5 0 0 0", "15 12 16 0 0 0",  # A + B >= C broken first
               "Y", "engine.cg.z", "0.7", "Y", "mount2.angles_deg", "10 20 30", "Y", "engine.inertia.xy", "0.9",
               "N", "1", "", "LD", "QU"]
    code, out = dialogue(answers, "INPUT.2")
    assert code == 0
    assert f"negative rate -5.0; {err.value.hint}" in out
    assert "is outside the range engsim computes reliably" in out  # 1e30 N/m: the readers' range
    assert "weight must be positive, got 0.0" in out
    assert "break A + B >= C" in out
    assert "ENGINE WEIGHT (N): WEIGHT 2940" in out and re.search(r"MASS \(KILOGRAMS\)\s+300\.00", out)
    assert "CHANGED ENGINE CG (M, GLOBAL): Z 0.7" in out
    assert "CHANGED MOUNT 2 (mount2) ANGLES (DEGREES): THETAX 10 THETAY 20 THETAZ 30" in out
    assert "INERTIA TENSOR OF ENGINE" in out and "XY 0.9" in out
    assert "ENTER VALUE FOR (DYNAMIC/STATIC) STIFFNESS [1.4]" in out and "DYNAMIC/STATIC STIFFNESS = 1.4" in out
    # the printed K and M are the changed model's (built here from the answers)
    k = table(out, "STIFFNESS MATRIX EQUALS", 6)
    import dataclasses
    s = v6
    m1 = dataclasses.replace(s.mounts[0], rates=(300000.0, 44733.0, 44733.0))
    m2 = dataclasses.replace(s.mounts[1], angles_deg=(10.0, 20.0, 30.0))
    t = np.diag([15.0, 12.0, 16.0])
    t[0, 1] = t[1, 0] = 0.9
    body = dataclasses.replace(s.body, mass=2940 / 9.8, cg=(s.body.cg[0], s.body.cg[1], 0.7), inertia=t,
                               principal_angles_deg=None)
    want = engsim.solve(dataclasses.replace(s, body=body, mounts=(m1, m2) + s.mounts[2:]))
    np.testing.assert_allclose(k, want.stiffness_matrix, atol=half_unit(2))
    np.testing.assert_allclose(table(out, "MASS MATRIX EQUALS", 6), want.mass_matrix, atol=half_unit(2))


def test_an_edit_that_frees_a_rigid_body_mode_is_refused(workdir):
    # three point mounts hold a rigid body; two leave the rotation about the line through them free
    answers = ["Y", "RA", "1", "0 0 0", "Y", "RA", "2", "0 0 0", "", "N", "1", "1.4", "LD", "QU"]
    code, out = dialogue(answers, "INPUT.2")
    assert code == 0
    refusal = next(ln for ln in out.splitlines() if ln.startswith(" ?? mounts: "))
    assert "singular" in refusal.lower() or "free" in refusal.lower(), refusal  # the readers' check_system
    assert out.count("CHANGED MOUNT") == 1 and "NOTHING CHANGED" in out
    assert "NATURAL FREQUENCIES" in out


def test_end_of_input_at_every_prompt_leaves_with_0(workdir):
    full = ["N", "1", "1.4", "LD", "MS", "6", "10 10 3", "x.png", "", "N"]
    for k in range(len(full)):
        code, out = dialogue(full[:k], "INPUT.2", geometry="GEOENG")
        assert code == interactive.EXIT_OK and out.rstrip().endswith("END OF INPUT: LEAVING ENGSIM"), k
    assert not (workdir / "x.png").exists()


def test_overwrite_and_title_prompts(workdir):
    (workdir / "x.png").write_bytes(b"keep")
    answers = ["N", "1", "1.4", "LD", "MS", "6", "", "x.png", "maybe", "N",  # not overwritten
               "Y", "5", "", "y.png", "\x07 bell", "x" * (interactive.MAX_TEXT + 1)]  # then the end of input
    code, out = dialogue(answers, "INPUT.2", geometry="GEOENG")
    assert code == 0 and (workdir / "x.png").read_bytes() == b"keep" and not (workdir / "y.png").exists()
    assert "x.png EXISTS. OVERWRITE IT YES OR NO ?" in out and "is not an answer to a yes-or-no question" in out
    assert "the title holds control characters" in out and f"longer than {interactive.MAX_TEXT}" in out
    assert "ENTER THE PLOT TITLE [MODE 5 12.26 HZ]" in out  # the default title names the mode and its frequency


def test_a_closed_output_pipe_ends_quietly(workdir):
    proc = subprocess.Popen([sys.executable, "-m", "engsim", "interactive", "INPUT.2"], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=workdir)
    proc.stdout.read(100)
    proc.stdout.close()  # like '| head -c 100'
    _, err = proc.communicate(b"N\n1\n1.4\nLD\n" + b"HE\n" * 2000, timeout=120)  # ~4 MB of help: EPIPE
    assert proc.returncode == 0 and b"Traceback" not in err, err


def test_ctrl_c_exits_130_and_the_transcript_is_complete(workdir):
    class Interrupting(io.StringIO):
        def readline(self, *a):
            line = super().readline(*a)
            if line.strip() == "STOP":
                raise KeyboardInterrupt
            return line
    out = io.StringIO()
    code = interactive.run("INPUT.2", stdin=Interrupting("N\n1\nSTOP\n"), stdout=out, transcript="t.txt")
    assert code == interactive.EXIT_INTERRUPTED == 130
    assert (workdir / "t.txt").read_text() == out.getvalue()
    assert "INTERRUPTED (CTRL-C)" in out.getvalue()


def test_restart_new_file_new_input_and_frequency_response(workdir):
    cradle = engsim.example_path("v6-diesel-cradle")
    answers = ["N", "1", "1.4", "LD",
               "RS", "Y", "RA", "1", "250000 * *", "N", "1", "1.4", "LD",
               "NU", str(cradle), "N", "2", "1.4", "LD",
               "IN", "two.dat", "IN", "two.toml",
               "FR", "torque:y@nobody", "torque:y", "10 5", "1 30", "some", "viscous", "fr.svg",
               "QU"]
    code, out = dialogue(answers, "INPUT.2")
    assert code == 0
    assert "write it as TOML instead" in out  # a cradle system does not fit the legacy layout: refused, re-asked
    assert not (workdir / "two.dat").exists()
    back = read_input(workdir / "two.toml")
    assert back == read_input(cradle)  # NU read the new file: its data, not the first file's with the change
    assert out.count("CHANGED MOUNT 1") == 1
    assert "is not a damping model" in out and "fmin (10 Hz) must be below fmax (5 Hz)" in out
    assert "FREQUENCY RESPONSE: unit torque about y" in out and "PEAK C.G. RESPONSE" in out
    for name in ("fr.svg", "fr-mount-forces.svg"):
        assert (workdir / name).read_text().lstrip().startswith(("<?xml", "<svg"))
    # the 12-DOF system's tables at level 2
    assert table(out[out.index(str(cradle)):], "NATURAL FREQUENCIES", 1).shape == (1, 12)


def test_section_helpers_are_the_report_sections(v6):
    """The dialogue prints report.text's sections; each is verbatim a part of engsim solve's report."""
    for system in (v6, read_input(engsim.example_path("v6-diesel-cradle"))):
        sol = engsim.solve(system)
        for norm in ("largest", "mass"):
            full = text.format_text(sol, normalization=norm)
            for name in text.RESULT_SECTIONS:
                assert text.format_section(sol, name, normalization=norm) in full, name
        assert text.format_input_tables(system) in full
    with pytest.raises(ValueError):
        text.format_section(sol, "nonsense")


def test_cli_bad_input_is_one_line_exit_2(tmp_path, capsys):
    (tmp_path / "bad.2").write_text("nonsense\n")
    assert main(["interactive", str(tmp_path / "bad.2")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.2" in err
    assert main(["interactive", "--example", "v6-diesel", "--transcript", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert main(["interactive", "--example", "v6-diesel", "INPUT.2"]) == 2


def test_no_colour_unless_the_output_is_a_terminal():
    assert not interactive.Console(io.StringIO(), io.StringIO()).color
    painted = interactive.Console(io.StringIO("x\n"), io.StringIO(), color=True)
    painted.read(" Q")
    assert "\x1b[" in painted.stdout.getvalue() and "\x1b" not in "".join(painted.record)


@pytest.mark.slow  # MuJoCo verification and an MP4: ~10 s
def test_verify_and_the_animation(workdir):
    answers = ["N", "1", "1.4", "LD", "VE", "MS", "1", "", "", "", "", "Y", "", "N", "QU"]
    code, out = dialogue(answers, "INPUT.2", geometry="GEOENG")
    assert code == 0
    assert "engsim verify" in out and re.search(r"mode\s+analytic Hz\s+MuJoCo Hz", out)
    assert "WROTE mode1.png" in out and "WROTE mode1.mp4" in out
    import imageio.v3 as iio
    frames = iio.imread(workdir / "mode1.mp4")
    assert frames.shape[0] >= 30 and frames.std() > 5

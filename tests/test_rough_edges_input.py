"""A newcomer's rough edges in the input and the reports: a C.G. in mm in an SI file diagnosed as a units
problem at its line; the default ``between`` following the engine's name; every unknown key at its line with a
close match; the inertia's short forms; mount axes from CAD (four digits) orthonormalized with a warning that
names the correction in degrees; ``convert`` naming what it wrote; matrix round-off shown as 0; the gravity
stated in every report; a top-level ``[crank_train]`` table accepted; the model's docstrings parsed cleanly.

Every expected number is typed in or computed here from the file's own numbers (closed forms), never taken
from the code under test.
"""

from __future__ import annotations

import json
import logging
import math
import re
import warnings

import numpy as np
import pytest

from engsim.cli import main
from engsim.errors import InputError, InputWarning
from engsim.io import parse_toml
from engsim.io.toml_input import format_toml
from engsim.model.system import EngineSystem, Mount, RigidBody

#: A plain SI engine on three mounts (numbers typed in; the C.G. is 0.05 m from the mounts' plane centre).
BASE = """title = "I4 test"

[engine]
mass = 180.0
cg = [0.05, 0.0, 0.3]
inertia = [[8.0, 0.0, 0.0], [0.0, 10.0, 0.0], [0.0, 0.0, 9.0]]

[[mounts]]
name = "front_left"
position = [0.4, 0.3, 0.1]
rates = [2.0e5, 1.0e5, 1.0e5]

[[mounts]]
name = "front_right"
position = [0.4, -0.3, 0.1]
rates = [2.0e5, 1.0e5, 1.0e5]

[[mounts]]
name = "rear"
position = [-0.4, 0.0, 0.1]
rates = [2.0e5, 1.0e5, 1.0e5]
"""


def line_of(text: str, start: str, nth: int = 0) -> int:
    """1-based number of the ``nth`` line of ``text`` that starts with ``start``."""
    return [i + 1 for i, ln in enumerate(text.splitlines()) if ln.startswith(start)][nth]


def run_cli(argv, capsys):
    """(exit code, stdout, stderr) of ``engsim ARGV``."""
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def write(tmp_path, text, name="in.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def parse_quiet(text, path="in.toml"):
    """``parse_toml`` with any warning an error (the base model must read without one)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return parse_toml(text, path=path)


def test_base_model_reads_without_warnings():
    parse_quiet(BASE)


# ---- 1. a C.G. in mm in an SI file --------------------------------------------------------------------------

def test_cg_in_mm_in_an_si_file_is_a_units_error_at_the_cg_line(tmp_path, capsys):
    text = BASE.replace("cg = [0.05, 0.0, 0.3]", "cg = [50, 0, 300]")
    p = write(tmp_path, text)
    code, out, err = run_cli(["solve", p], capsys)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "Traceback" not in err  # one line
    assert err.startswith(f"error: {p}:{line_of(text, 'cg =')}: engine.cg: ")
    assert "check the units" in err and 'units = "mm"' in err
    # the distance it names: |(0.05 m, 0, 0.3 m) * 1000 - centroid of the mounts (0.4/3, 0, 0.1)|
    d = math.dist((50, 0, 300), (0.4 / 3, 0.0, 0.1))
    assert f"{d:.4g} m" in err


def test_cg_in_mm_in_a_legacy_file_is_a_units_error_at_the_cg_line(tmp_path, capsys):
    from engsim import example_path
    legacy = example_path("v6-diesel").read_text()
    cg_si = "1.5366 0.0693 0.6610"  # the thesis engine's C.G., metres
    assert legacy.count(cg_si) == 1
    text = legacy.replace(cg_si, "1536.6 69.3 661.0")
    p = write(tmp_path, text, "INPUT.2")
    code, out, err = run_cli(["solve", p], capsys)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith(f"error: {p}:{line_of(text, '1536.6')}: C.G.: ") and "check the units" in err


def test_mass_of_180000_kg_warns_at_the_mass_line():
    text = BASE.replace("mass = 180.0", "mass = 180000.0")
    with pytest.warns(InputWarning) as rec:
        parse_toml(text, path="in.toml")
    msgs = [str(w.message) for w in rec if "engine.mass" in str(w.message)]
    assert len(msgs) == 1 and msgs[0].startswith(f"in.toml:{line_of(text, 'mass =')}: engine.mass: ")
    assert "180000 kg" in msgs[0] and "kg" in msgs[0]


def test_inertia_in_kg_mm2_in_an_si_file_warns_at_the_inertia_line():
    # kg*mm^2 read as kg*m^2: a radius of gyration sqrt(10e6 / 180) = 236 m instead of 0.236 m
    text = BASE.replace("inertia = [[8.0, 0.0, 0.0], [0.0, 10.0, 0.0], [0.0, 0.0, 9.0]]",
                        "inertia = [[8.0e6, 0.0, 0.0], [0.0, 10.0e6, 0.0], [0.0, 0.0, 9.0e6]]")
    with pytest.warns(InputWarning) as rec:
        parse_toml(text, path="in.toml")
    msgs = [str(w.message) for w in rec if "engine.inertia" in str(w.message)]
    assert len(msgs) == 1 and msgs[0].startswith(f"in.toml:{line_of(text, 'inertia =')}: engine.inertia: ")
    rho = math.sqrt(10.0e6 / 180.0)
    assert f"{rho:.3g} m" in msgs[0] and "check the units" in msgs[0]


# ---- 2. the default between follows the engine's name ------------------------------------------------------

def test_renamed_engine_keeps_its_mounts(tmp_path, capsys):
    text = BASE.replace("[engine]\n", '[engine]\nname = "I4"\n')
    s = parse_quiet(text)
    assert s.body.name == "I4"
    assert [m.between for m in s.mounts] == [("ground", "I4")] * 3
    # the same physics as the engine called "engine": the renaming changes no number
    code1, out1, _ = run_cli(["solve", write(tmp_path, text, "a.toml"), "--json"], capsys)
    code2, out2, _ = run_cli(["solve", write(tmp_path, BASE, "b.toml"), "--json"], capsys)
    assert code1 == code2 == 0
    assert json.loads(out1)["frequencies_hz"] == json.loads(out2)["frequencies_hz"]
    # written back without between (the default), and read back to the same model
    t = format_toml(s)
    assert "between" not in t and parse_quiet(t) == s


def test_renamed_engine_in_the_model_api():
    body = RigidBody(mass=180.0, inertia=np.diag([8.0, 10.0, 9.0]), cg=(0.05, 0.0, 0.3), name="I4")
    mounts = [Mount(name=n, position=p, rates=(2e5, 1e5, 1e5))
              for n, p in (("a", (0.4, 0.3, 0.1)), ("b", (0.4, -0.3, 0.1)), ("c", (-0.4, 0.0, 0.1)))]
    s = EngineSystem(body=body, mounts=mounts)
    assert [m.between for m in s.mounts] == [("ground", "I4")] * 3


# ---- 3. unknown keys at their line, with a close match ----------------------------------------------------

UNKNOWN = [  # (edit of BASE, the line's start, field, close match or None)
    (("[[mounts]]\nname = \"rear\"", "[[mount]]\nname = \"rear\""), "[[mount]]", "mount", "mounts"),
    (("[engine]", "[engin]"), "[engin]", "engin", "engine"),
    (('title = "I4 test"', 'title = "I4 test"\ngravty = 9.81'), "gravty", "gravty", "gravity"),
    (("mass = 180.0", "mas = 180.0"), "mas =", "engine.mas", "mass"),
    (('name = "rear"', 'name = "rear"\nangle_deg = [0, 0, 0]'), "angle_deg", "mounts[2].angle_deg", "angles_deg"),
    (('rates = [2.0e5, 1.0e5, 1.0e5]\n\n[[mounts]]\nname = "front_right"',
      'rates = [2.0e5, 1.0e5, 1.0e5]\n[mounts.foo]\nx = 1\n\n[[mounts]]\nname = "front_right"'),
     "[mounts.foo]", "mounts[0].foo", None),
    (('title = "I4 test"', 'title = "I4 test"\n[engine.extra]\na = 1'), "[engine.extra]", "engine.extra", None),
]


@pytest.mark.parametrize("edit, start, field, close", UNKNOWN, ids=[u[2] for u in UNKNOWN])
def test_unknown_key_names_its_line(edit, start, field, close, tmp_path, capsys):
    assert BASE.count(edit[0]) >= 1
    text = BASE.replace(edit[0], edit[1], 1)
    p = write(tmp_path, text)
    code, out, err = run_cli(["solve", p], capsys)
    assert code == 2 and err.count("\n") == 1
    assert err.startswith(f"error: {p}:{line_of(text, start)}: {field}: unknown key ")
    if close is not None:
        assert f"did you mean {close!r}?" in err
    else:
        assert "did you mean" not in err


@pytest.mark.parametrize("edit, start, field, close", [
    (("rates = [2.0e5, 1.0e5, 1.0e5]\n", "rates = [2.0e5, 1.0e5, 1.0e5]\n"
      "axes = { compresion = [0, 0, 1], lateral = [0, 1, 0] }\n"), "axes =", "mounts[0].axes.compresion",
     "compression"),
    (("name = \"rear\"\nposition = [-0.4, 0.0, 0.1]\nrates = [2.0e5, 1.0e5, 1.0e5]\n",
      "name = \"rear\"\nposition = [-0.4, 0.0, 0.1]\nrates = [2.0e5, 1.0e5, 1.0e5]\n[mounts.limits]\n"
      "compresion = [-0.01, 0.01]\n"), "compresion", "mounts[2].limits.compresion", "compression"),
])
def test_unknown_axis_names_its_line_and_the_close_match(edit, start, field, close, tmp_path, capsys):
    assert BASE.count(edit[0]) >= 1
    text = BASE.replace(edit[0], edit[1], 1)
    p = write(tmp_path, text)
    code, _, err = run_cli(["solve", p], capsys)
    assert code == 2 and err.count("\n") == 1
    assert err.startswith(f"error: {p}:{line_of(text, start)}: {field}: unknown axis ")
    assert f"did you mean {close!r}?" in err


# ---- 4. the inertia's forms ---------------------------------------------------------------------------------

# moments and products (ENGSIM's sign: the tensor's off-diagonals are -P), typed in
IXX, IYY, IZZ, PXY, PXZ, PYZ = 7.5, 11.25, 9.75, 0.3, -0.6, 0.45
#: the tensor written out by hand from those numbers
TENSOR = "[[7.5, -0.3, 0.6], [-0.3, 11.25, -0.45], [0.6, -0.45, 9.75]]"
INERTIA_LINE = "inertia = [[8.0, 0.0, 0.0], [0.0, 10.0, 0.0], [0.0, 0.0, 9.0]]"

FORMS = {
    "moments and products": f"moments_of_inertia = [{IXX}, {IYY}, {IZZ}]\n"
                            f"products_of_inertia = [{PXY}, {PXZ}, {PYZ}]",
    "six components": "inertia = [7.5, 11.25, 9.75, -0.3, 0.6, -0.45]",
    "ENGSIM's 3 x 3": "products_of_inertia = [[7.5, 0.3, -0.6], [0.3, 11.25, 0.45], [-0.6, 0.45, 9.75]]",
}


@pytest.mark.parametrize("units", ["SI", "mm"])
@pytest.mark.parametrize("form", list(FORMS))
def test_inertia_forms_give_the_tensor_written_out(form, units):
    base = BASE if units == "SI" else BASE.replace('title = "I4 test"', 'title = "I4 test"\nunits = "mm"').replace(
        "cg = [0.05, 0.0, 0.3]", "cg = [50.0, 0.0, 300.0]").replace("position = [0.4, 0.3, 0.1]", "position = "
        "[400.0, 300.0, 100.0]").replace("position = [0.4, -0.3, 0.1]", "position = [400.0, -300.0, 100.0]").replace(
        "position = [-0.4, 0.0, 0.1]", "position = [-400.0, 0.0, 100.0]").replace("rates = [2.0e5, 1.0e5, 1.0e5]",
                                                                                    "rates = [200.0, 100.0, 100.0]")
    form_text = FORMS[form]
    if units == "mm":  # the same numbers in kg*mm^2 (times 1e6, as the file's unit system reads them)
        form_text = re.sub(r"(-?\d+\.\d+)", lambda m: f"{m.group(1)}e6", form_text)
    written_out = f"inertia = {TENSOR}" if units == "SI" else \
        "inertia = " + re.sub(r"(-?\d+\.\d+)", lambda m: f"{m.group(1)}e6", TENSOR)
    got = parse_quiet(base.replace(INERTIA_LINE, form_text))
    want = parse_quiet(base.replace(INERTIA_LINE, written_out))
    assert got.body.inertia == want.body.inertia  # exactly: the same numbers placed, and negated
    assert got == want
    # and the values typed above, in SI (kg*mm^2 read by an exact decimal shift): Ixy of the tensor is -Pxy,
    # Ixz -Pxz, Iyz -Pyz, the moments on the diagonal (to the last bit: placing and negating numbers)
    assert np.array_equal(np.asarray(got.body.inertia),
                          [[IXX, -PXY, -PXZ], [-PXY, IYY, -PYZ], [-PXZ, -PYZ, IZZ]])


def test_moments_without_products_have_zero_products():
    got = parse_quiet(BASE.replace(INERTIA_LINE, "moments_of_inertia = [8.0, 10.0, 9.0]"))
    assert got == parse_quiet(BASE)


@pytest.mark.parametrize("form, key", [
    ("products_of_inertia = [0, 0.6, 0]", "products_of_inertia"),
    ("inertia = [8.0, 10.0, 9.0]", "inertia"),
    ("moments_of_inertia = [8.0, 10.0]", "moments_of_inertia"),
    ("moments_of_inertia = [8.0, 10.0, 9.0]\nproducts_of_inertia = [0, 0.6]", "products_of_inertia"),
    ("moments_of_inertia = [8.0, 10.0, 9.0]\nproducts_of_inertia = [[8, 0, 0], [0, 10, 0], [0, 0, 9]]",
     "products_of_inertia"),
    ('inertia = "8, 10, 9"', "inertia"),
    (f"{INERTIA_LINE}\nproducts_of_inertia = [0, 0.6, 0]", "products_of_inertia"),
])
def test_a_wrong_inertia_shape_lists_the_accepted_forms(form, key, tmp_path, capsys):
    text = BASE.replace(INERTIA_LINE, form)
    p = write(tmp_path, text)
    code, _, err = run_cli(["solve", p], capsys)
    assert code == 2 and err.count("\n") == 1
    assert err.startswith(f"error: {p}:{line_of(text, key)}: engine.{key}: ")
    for accepted in ("inertia = [[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]]",
                     "inertia = [Ixx, Iyy, Izz, Ixy, Ixz, Iyz]",
                     "moments_of_inertia = [Ixx, Iyy, Izz] with products_of_inertia = [Pxy, Pxz, Pyz]"):
        assert accepted in err


@pytest.mark.parametrize("out", ["round.toml", "round.2"])
def test_convert_round_trips_a_short_inertia_form(out, tmp_path, capsys):
    src = write(tmp_path, BASE.replace(INERTIA_LINE, FORMS["moments and products"]))
    code, _, err = run_cli(["convert", src, "-o", tmp_path / out], capsys)
    assert code == 0 and err == f"wrote {tmp_path / out}\n"
    from engsim import read_input
    back = read_input(tmp_path / out)
    assert np.array_equal(np.asarray(back.body.inertia), np.asarray(parse_quiet(
        BASE.replace(INERTIA_LINE, f"inertia = {TENSOR}")).body.inertia))


# ---- 5. mount axes from CAD ---------------------------------------------------------------------------------

def axes_file(compression, lateral, fore_aft=None):
    """BASE with the first mount oriented by axis vectors (written as given)."""
    fa = "" if fore_aft is None else f", fore_aft = {fore_aft}"
    return BASE.replace("rates = [2.0e5, 1.0e5, 1.0e5]\n",
                        f"rates = [2.0e5, 1.0e5, 1.0e5]\naxes = {{ compression = {compression}, lateral = {lateral}"
                        f"{fa} }}\n", 1)


def axes_warnings(text):
    with pytest.warns(InputWarning) as rec:
        s = parse_toml(text, path="in.toml")
    msgs = [str(w.message) for w in rec if "axes" in str(w.message)]
    return s, msgs


def turned(msg, axis):
    """The angle the warning says ``axis`` turned, degrees."""
    return float(re.search(rf"{axis}[^;]*? turned ([0-9.e+-]+) degrees", msg).group(1))


#: The warning prints 3 significant digits: its angle agrees with an exact one within half a unit of the third.
PRINTED_REL = 5e-3


def test_four_digit_axes_are_orthonormalized_with_the_correction_in_degrees():
    p, q = [0.5, 0.0, 0.866], [-0.866, 0.0, 0.501]  # lengths 0.99998 and 1.0005, |cos| 8.7e-4
    text = axes_file(p, q)
    s, msgs = axes_warnings(text)
    assert len(msgs) == 1
    assert msgs[0].startswith(f"in.toml:{line_of(text, 'axes =')}: mounts[0].axes: ")
    # independently: the lateral axis turns by the angle between it and the plane perpendicular to P,
    # asin(|p.q| / (|p| |q|))
    dot = sum(a * b for a, b in zip(p, q))
    want = math.degrees(math.asin(abs(dot) / (math.hypot(*p) * math.hypot(*q))))
    assert turned(msgs[0], "lateral") == pytest.approx(want, rel=PRINTED_REL)
    # the model's axes: compression kept (normalized), an orthonormal right-handed set
    P, Q, R = (np.array(v) for v in s.mounts[0].axes)
    np.testing.assert_allclose(P, np.array(p) / math.hypot(*p), rtol=0, atol=1e-15)  # round-off of a division
    ORTHO_TOL = 1e-15  # a few ulps of 1: Gram-Schmidt and a cross product in double precision
    assert abs(P @ Q) < ORTHO_TOL and abs(P @ P - 1) < ORTHO_TOL and abs(Q @ Q - 1) < ORTHO_TOL
    np.testing.assert_allclose(R, np.cross(P, Q), rtol=0, atol=ORTHO_TOL)


def test_a_given_fore_aft_is_corrected_and_its_turn_reported():
    p, q, r = [0.5, 0.0, 0.866], [0.0, 1.0, 0.0], [-0.866, 0.0, 0.5004]
    s, msgs = axes_warnings(axes_file(p, q, r))
    assert len(msgs) == 1
    # fore_aft becomes P x Q = (p/|p|) x (0, 1, 0) = (-p_z, 0, p_x) / |p|
    n = math.hypot(*p)
    rr = (-p[2] / n, 0.0, p[0] / n)
    cos = sum(a * b for a, b in zip(r, rr)) / math.hypot(*r)
    want = math.degrees(math.acos(min(1.0, cos)))
    assert turned(msgs[0], "fore_aft") == pytest.approx(want, rel=PRINTED_REL)
    np.testing.assert_allclose(s.mounts[0].axes[2], rr, rtol=0, atol=1e-15)


def test_seven_digit_axes_need_no_warning():
    parse_quiet(axes_file([0.7071068, 0.0, 0.7071068], [0.0, 1.0, 0.0]))


@pytest.mark.parametrize("p, q, fore_aft, what", [
    ([0.5, 0.0, 0.87], [0.0, 1.0, 0.0], None, "length"),  # length 1.0034
    ([0.5, 0.0, 0.8660254], [-0.8660254, 0.0, 0.5017], None, "degrees apart"),  # |cos| 1.5e-3 (|q| - 1 < 1e-3)
    ([0.5, 0.0, 0.8660254], [0.0, 1.0, 0.0], [-0.8660254, 0.0, 0.52], "fore_aft"),  # 1.1 degrees off
])
def test_axes_beyond_the_tolerance_are_refused_saying_it(p, q, fore_aft, what, tmp_path, capsys):
    text = axes_file(p, q, fore_aft)
    path = write(tmp_path, text)
    code, _, err = run_cli(["solve", path], capsys)
    assert code == 2 and err.count("\n") == 1
    assert f"{path}:{line_of(text, 'axes =')}:" in err and what in err and "0.001" in err


# ---- 6. convert names what it wrote -------------------------------------------------------------------------

@pytest.mark.parametrize("out", ["v6.toml", "INPUT.2"])
def test_convert_names_the_file_it_wrote(out, tmp_path, capsys):
    code, stdout, err = run_cli(["convert", "--example", "v6-diesel", "-o", tmp_path / out], capsys)
    assert code == 0 and stdout == "" and err == f"wrote {tmp_path / out}\n"
    assert (tmp_path / out).is_file()


# ---- 7. round-off shown as 0 ----------------------------------------------------------------------------------

def roundoff_system():
    """Three mounts turned 90 degrees about Y: exactly, a rotation of the axes onto each other, so the
    stiffness matrix has K_XZ = 0; cos(90 deg) in double precision is 6.1e-17, which leaves round-off there."""
    body = RigidBody(mass=150.0, inertia=np.diag([8.0, 10.0, 9.0]), cg=(0.0, 0.0, 0.0))
    mounts = [Mount(name=n, position=p, rates=(2e5, 1e5, 5e4), angles_deg=(0.0, 90.0, 0.0))
              for n, p in (("l", (0.3, 0.25, -0.1)), ("r", (0.3, -0.25, -0.1)), ("b", (-0.4, 0.0, -0.1)))]
    return EngineSystem(body=body, mounts=mounts)


def exact_translational_k():
    """The translational block by hand: the turn of +90 degrees about Y takes the mount's P (2e5 N/m) from
    X to -Z and its R (5e4) from Z to X, Q (1e5) stays along Y; each axis sums three equal mounts."""
    return np.diag([3 * 5e4, 3 * 1e5, 3 * 2e5])


def test_roundoff_is_shown_as_zero_in_text_and_html():
    from engsim.analysis.solution import solve
    from engsim.report.html.inputs import matrices_html
    from engsim.report.text import format_text, to_dict
    s = roundoff_system()
    sol = solve(s)
    K = np.asarray(sol.stiffness_matrix)
    # the translational block is the hand one, up to the round-off that the reports must hide
    ROUNDOFF = 1e-15  # relative: the double-precision cos(90 deg) = 6.1e-17 times sums of a few terms
    np.testing.assert_allclose(K[:3, :3], exact_translational_k(), rtol=0, atol=ROUNDOFF * np.abs(K).max())
    assert K[0, 2] != 0.0  # the model does have pure round-off in that entry (the case this test is about)
    # JSON keeps the exact numbers
    assert to_dict(sol)["stiffness_matrix"][0][2] == K[0, 2]
    text = format_text(sol)
    block = text.split(" STIFFNESS MATRIX EQUALS...", 1)[1].split("\n")[1:7]
    rows = [[float(x) for x in ln.split()] for ln in block]
    assert rows[0][2] == 0.0 and "-0.00" not in "\n".join(block)
    np.testing.assert_allclose(np.array(rows)[:3, :3], exact_translational_k(), rtol=0, atol=0.005)  # 2 decimals
    # the mode shapes: the model is mirror-symmetric about the XZ plane, so its modes split into (X, Z, THETAY)
    # and (Y, THETAX, THETAZ) motions and the cross entries are 0 exactly; their round-off must not print as
    # "-0.000" (the other entries of this model are 0.016 or more in size, which print with a digit)
    shapes = text.split(" THE MODE SHAPES ARE", 1)[1].split("\n\n", 1)[0]
    assert not re.search(r"-0\.000(\s|$)", shapes)
    html = matrices_html(s, sol)
    table = html.split('id=stiffness-matrix', 1)[1].split("</table>", 1)[0] if 'id=stiffness-matrix' in html else \
        html.split('id="stiffness-matrix"', 1)[1].split("</table>", 1)[0]
    assert not re.search(r"\de-1\d", table)  # no 2.7e-11 in a table of 1e5 entries
    from engsim.report.html.modes import modes_html
    shapes_table = modes_html(s, sol, None).split('id="mode-shapes"', 1)[1]
    assert not re.search(r">-0\.0000<", shapes_table)  # as in the text report (entries of 0.016 or more else)


# ---- 8. the gravity in every report ----------------------------------------------------------------------------

LOADED = BASE + """
[[load_cases]]
name = "weight"
gravity = true
"""


@pytest.mark.parametrize("gravity", [None, 9.81])
def test_gravity_is_stated_in_every_report(gravity, tmp_path, capsys):
    text = LOADED if gravity is None else LOADED.replace('title = "I4 test"', f'title = "I4 test"\ngravity = {gravity}')
    g = 9.8 if gravity is None else gravity  # ENGSIM's 9.8 without the key
    p = write(tmp_path, text)
    for cmd in (["solve", p], ["static", p], ["frf", p, "--n", "20"]):
        code, out, _ = run_cli(cmd, capsys)
        assert code == 0
        assert any(re.fullmatch(rf" GRAVITY \(M/S\^2\)  {g:g}(  .*)?", ln) for ln in out.splitlines()[:6]), cmd
        code, out, _ = run_cli(cmd + ["--json"], capsys)
        assert code == 0 and json.loads(out)["gravity_m_s2"] == g, cmd


def test_gravity_in_the_html_report_header():
    from engsim.report.html.options import ReportOptions
    from engsim.workflows.report import build_report
    s = parse_quiet(BASE.replace('title = "I4 test"', 'title = "I4 test"\ngravity = 9.81'))
    html, _ = build_report(s, options=ReportOptions(picture=False, n_frequencies=5))
    header = html.split("<h1>", 1)[1].split("</h1>", 1)[1][:400]
    assert "gravity 9.81 m/s^2" in header


# ---- 9. [crank_train] is the excitation's table --------------------------------------------------------------

def test_a_crank_train_table_is_accepted_and_ignored_by_the_system_reader():
    text = BASE + '\n[crank_train]\ncylinders = 4\nlayout = "inline"\n'
    assert parse_quiet(text) == parse_quiet(BASE)


# ---- 10. the model's docstrings as the API reference reads them ------------------------------------------------

def test_system_docstrings_parse_without_warnings(caplog):
    griffe = pytest.importorskip("griffe")
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    mod = griffe.load("engsim.model.system", search_paths=[str(root)], docstring_parser="numpy")

    def walk(obj):
        for member in obj.members.values():
            if member.is_alias:
                continue
            if member.docstring:
                member.docstring.parsed  # noqa: B018 - parsing logs its warnings
            if member.is_class:
                walk(member)

    with caplog.at_level(logging.WARNING, logger="griffe"):
        walk(mod)
    assert [r.getMessage() for r in caplog.records if "system.py" in r.getMessage()] == []

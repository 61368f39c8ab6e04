"""The ``[crank_train]`` reader: each short-form layout equals its explicit listing (written out here by
hand from the documented conventions), units, pressure tables, and every bad input one located line
(exit 2 through the command line)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engsim.cli import main
from engsim.errors import InputError, ModelError
from engsim.examples import example_path
from engsim.io import read_input
from engsim.io.crank_train import read_crank_train
from engsim.model.crank_train import CrankTrain, Cylinder

SYSTEM = """title = "crank train reader test"
{units}
[engine]
mass = 150.0
cg = [0.0, 0.1, 0.3]
inertia = [[8.0, 0.0, 0.0], [0.0, 5.0, 0.0], [0.0, 0.0, 7.0]]

[[mounts]]
name = "m1"
position = [0.3, 0.0, 0.0]
rates = [200000.0, 100000.0, 100000.0]

[[mounts]]
name = "m2"
position = [-0.3, 0.4, 0.0]
rates = [200000.0, 100000.0, 100000.0]

[[mounts]]
name = "m3"
position = [0.0, 0.2, 0.6]
rates = [200000.0, 100000.0, 100000.0]
"""

HEAD = """
[crank_train]
strokes = 4
stroke = 0.086
con_rod = 0.152
bore = 0.0955
reciprocating_mass = 0.95
crank_centre = [0.0, 0.0, 0.3]
"""

#: Offsets written as decimals vs the reader's (j - 1) * pitch: equal to round-off of one product.
OFFSET_ATOL = 1e-15

#: Axis components written as cos/sin of 45 degrees to 17 digits vs the reader's: round-off.
AXIS_ATOL = 1e-15


def write(tmp_path, crank_train, *, units="", name="in.toml"):
    path = tmp_path / name
    path.write_text(SYSTEM.format(units=units) + HEAD + crank_train, encoding="utf-8")
    return path


def read(path):
    return read_crank_train(path, read_input(path))


def cylinders_toml(rows):
    """``[[crank_train.cylinders]]`` tables of ``(offset, axis, tdc, rotating_mass)`` rows."""
    out = []
    for offset, axis, tdc, mass in rows:
        out.append(f"[[crank_train.cylinders]]\noffset = {offset!r}\naxis = [{', '.join(map(repr, axis))}]\n"
                   f"tdc_deg = {tdc!r}\nrotating_mass = {mass!r}\n")
    return "\n".join(out)


def same_cylinders(a: CrankTrain, b: CrankTrain):
    assert len(a.cylinders) == len(b.cylinders)
    for i, (x, y) in enumerate(zip(a.cylinders, b.cylinders)):
        assert abs(x.offset - y.offset) <= OFFSET_ATOL, i
        assert np.allclose(x.axis, y.axis, rtol=0, atol=AXIS_ATOL), i
        assert x.tdc_deg == y.tdc_deg, i
        assert x.rotating_mass == y.rotating_mass, i


def tdc_by_cylinder(firing_order, interval):
    """The even-firing TDC of each cylinder 1..n (listed by cylinder) from the firing order."""
    tdc = [0.0] * len(firing_order)
    for i, c in enumerate(firing_order):
        tdc[c - 1] = interval * i
    return tdc


def about_y(deg):
    """Up (+Z) turned ``deg`` about the crank axis +Y: ``(sin, 0, cos)``."""
    t = math.radians(deg)
    return (math.sin(t), 0.0, math.cos(t))


def test_no_crank_train_is_none_and_legacy_files_have_none(tmp_path):
    path = tmp_path / "plain.toml"
    path.write_text(SYSTEM.format(units=""), encoding="utf-8")
    assert read(path) is None
    legacy = example_path("v6-diesel")
    assert read_crank_train(legacy, read_input(legacy)) is None


def test_explicit_form_reads_every_table(tmp_path):
    text = cylinders_toml([(0.0, (0, 0, 1), 0.0, 0.1), (0.09, (0, 0, 1), 360.0, 0.1)]) + """
[[crank_train.counterweights]]
offset = 0.045
mass_radius = 0.012
angle_deg = 180.0

[[crank_train.balance_shafts]]
order = 2
sense = -1
mass_radius = 0.0059
phase_deg = 90.0
position = [0.0, 0.05, 0.1]
"""
    ct = read(write(tmp_path, text))
    assert ct.strokes == 4 and ct.radius == 0.043 and ct.con_rod == 0.152 and ct.bore == 0.0955
    assert [c.tdc_deg for c in ct.cylinders] == [0.0, 360.0]
    assert ct.counterweights[0].mass_radius == 0.012 and ct.counterweights[0].angle_deg == 180.0
    shaft = ct.balance_shafts[0]
    assert (shaft.order, shaft.sense, shaft.phase_deg) == (2.0, -1, 90.0)
    assert shaft.direction == (0.0, 1.0, 0.0)  # the crank axis by default
    assert ct.crank_axis == (0.0, 1.0, 0.0) and ct.up == (0.0, 0.0, 1.0) and ct.body == "engine"


def test_millimetre_files_convert_lengths(tmp_path):
    text = """
[[crank_train.cylinders]]
offset = 90.0
axis = [0, 0, 1]
[[crank_train.counterweights]]
offset = 0.0
mass_radius = 12.0
"""
    path = tmp_path / "mm.toml"
    si = SYSTEM.format(units='units = "mm"')
    # the system's numbers in mm too: lengths x 1000, rates / 1000, inertia x 1e6
    si = (si.replace("cg = [0.0, 0.1, 0.3]", "cg = [0.0, 100.0, 300.0]")
          .replace("[[8.0, 0.0, 0.0], [0.0, 5.0, 0.0], [0.0, 0.0, 7.0]]", "[[8.0e6, 0.0, 0.0], [0.0, 5.0e6, 0.0], [0.0, 0.0, 7.0e6]]")
          .replace("[200000.0, 100000.0, 100000.0]", "[200.0, 100.0, 100.0]")
          .replace("[0.3, 0.0, 0.0]", "[300.0, 0.0, 0.0]").replace("[-0.3, 0.4, 0.0]", "[-300.0, 400.0, 0.0]")
          .replace("[0.0, 0.2, 0.6]", "[0.0, 200.0, 600.0]"))
    head = HEAD.replace("0.086", "86.0").replace("0.152", "152.0").replace("0.0955", "95.5").replace(
        "[0.0, 0.0, 0.3]", "[0.0, 0.0, 300.0]") + "rotating_inertia = 250000.0\n"
    path.write_text(si + head + text, encoding="utf-8")
    ct = read(path)
    assert ct.stroke == 0.086 and ct.con_rod == 0.152 and ct.bore == 0.0955
    assert ct.crank_centre == (0.0, 0.0, 0.3) and ct.cylinders[0].offset == 0.09
    assert ct.counterweights[0].mass_radius == 0.012  # kg*mm -> kg*m
    assert ct.rotating_inertia == 0.25  # kg*mm^2 -> kg*m^2


def test_inline_four_short_form_is_its_listing(tmp_path):
    short = read(write(tmp_path, 'layout = "inline"\ncylinders = 4\ncylinder_pitch = 0.09\nrotating_mass = 0.2\n',
                       name="short.toml"))
    # 1-3-4-2 at 180 degrees: cylinder 1 at 0, 3 at 180, 4 at 360, 2 at 540
    rows = [(0.0, (0, 0, 1), 0.0, 0.2), (0.09, (0, 0, 1), 540.0, 0.2), (0.18, (0, 0, 1), 180.0, 0.2),
            (0.27, (0, 0, 1), 360.0, 0.2)]
    same_cylinders(short, read(write(tmp_path, cylinders_toml(rows), name="long.toml")))


def test_inline_six_short_form_is_its_listing(tmp_path):
    short = read(write(tmp_path, 'layout = "inline"\ncylinders = 6\ncylinder_pitch = 0.1\n'
                                 'firing_order = [1, 5, 3, 6, 2, 4]\n', name="short.toml"))
    tdc = tdc_by_cylinder([1, 5, 3, 6, 2, 4], 120.0)
    assert tdc == [0.0, 480.0, 240.0, 600.0, 120.0, 360.0]
    rows = [(0.1 * j, (0, 0, 1), tdc[j], 0.0) for j in range(6)]
    same_cylinders(short, read(write(tmp_path, cylinders_toml(rows), name="long.toml")))


def test_cross_plane_v8_short_form_is_its_listing(tmp_path):
    short = read(write(tmp_path, 'layout = "V"\ncylinders = 8\nbank_angle_deg = 90.0\ncylinder_pitch = 0.11\n'
                                 'rotating_mass = 1.0\ncrank = "cross"\n', name="short.toml"))
    # odd cylinders on bank A at +45 degrees about +Y from up, even on bank B at -45; cylinders 2k-1, 2k share
    # throw k; the default cross-plane order 1-8-4-3-6-5-7-2 at 90 degrees
    tdc = tdc_by_cylinder([1, 8, 4, 3, 6, 5, 7, 2], 90.0)
    rows = [(0.11 * ((j - 1) // 2), about_y(45.0 if j % 2 else -45.0), tdc[j - 1], 0.5) for j in range(1, 9)]
    same_cylinders(short, read(write(tmp_path, cylinders_toml(rows), name="long.toml")))
    # the throws (alpha - tdc) of each pair coincide, and relative to the first they are 0, 90, 270, 180
    throws = [((45.0 if j % 2 else -45.0) - tdc[j - 1]) % 360 for j in range(1, 9)]
    assert all(throws[2 * k] == throws[2 * k + 1] for k in range(4))
    assert [(t - throws[0]) % 360 for t in throws[::2]] == [0.0, 90.0, 270.0, 180.0]


def test_flat_plane_v8_and_a_firing_order_that_contradicts_the_crank(tmp_path):
    flat = read(write(tmp_path, 'layout = "V"\ncylinders = 8\nbank_angle_deg = 90.0\ncylinder_pitch = 0.11\n'
                                'crank = "flat"\n', name="flat.toml"))
    throws = [((45.0 if j % 2 else -45.0) - c.tdc_deg) % 360 for j, c in enumerate(flat.cylinders, start=1)]
    assert {round((t - throws[0]) % 360, 9) for t in throws} <= {0.0, 180.0}
    path = write(tmp_path, 'layout = "V"\ncylinders = 8\nbank_angle_deg = 90.0\ncylinder_pitch = 0.11\n'
                           'crank = "flat"\nfiring_order = [1, 8, 4, 3, 6, 5, 7, 2]\n', name="bad.toml")
    with pytest.raises(InputError, match="implies a cross-plane crank"):
        read(path)


@pytest.mark.parametrize("bank, split", [(60.0, 60.0), (90.0, 30.0)])
def test_v6_short_form_is_its_listing_on_split_pins(tmp_path, bank, split):
    short = read(write(tmp_path, f'layout = "V"\ncylinders = 6\nbank_angle_deg = {bank}\ncylinder_pitch = 0.1\n'
                                 'bank_stagger = 0.02\n', name="short.toml"))
    tdc = tdc_by_cylinder([1, 6, 5, 4, 3, 2], 120.0)  # the default firing order
    half = bank / 2
    rows = [(0.1 * ((j - 1) // 2) + (0.0 if j % 2 else 0.02), about_y(half if j % 2 else -half), tdc[j - 1], 0.0)
            for j in range(1, 7)]
    same_cylinders(short, read(write(tmp_path, cylinders_toml(rows), name="long.toml")))
    # each pair's pins (alpha - tdc) are `split` degrees apart: the classic even-firing V6 cranks
    throws = [((half if j % 2 else -half) - tdc[j - 1]) % 360 for j in range(1, 7)]
    assert all(abs((throws[2 * k + 1] - throws[2 * k] + 180) % 360 - 180) == split for k in range(3))


def test_boxer_four_short_form_is_its_listing(tmp_path):
    short = read(write(tmp_path, 'layout = "boxer"\ncylinders = 4\ncylinder_pitch = 0.1\n', name="short.toml"))
    # odd cylinders along up turned +90 about +Y (= +X), even ones -X; 1-3-2-4 at 180
    tdc = tdc_by_cylinder([1, 3, 2, 4], 180.0)
    rows = [(0.1 * (j - 1), (1.0, 0.0, 0.0) if j % 2 else (-1.0, 0.0, 0.0), tdc[j - 1], 0.0) for j in range(1, 5)]
    same_cylinders(short, read(write(tmp_path, cylinders_toml(rows), name="long.toml")))


def test_pressure_tables_relative_to_the_input_and_by_rpm(tmp_path):
    rows = "\n".join(f"{a},{10.0 if a < 180 else 0.5}" for a in range(0, 720, 10))
    (tmp_path / "p1.csv").write_text("# a test table\ncrank_angle_deg,pressure_bar\n" + rows + "\n", encoding="utf-8")
    sub = tmp_path / "curves"
    sub.mkdir()
    (sub / "p2.csv").write_text("crank_angle_deg,pressure_bar\n0,1\n360,2\n720,1\n", encoding="utf-8")
    one = read(write(tmp_path, cylinders_toml([(0.0, (0, 0, 1), 0.0, 0.0)]) + '[crank_train.gas]\npressure = "p1.csv"\n',
                     name="one.toml"))
    curve = one.gas.curves[0]
    assert curve.crank_angle_deg[:3] == (0.0, 10.0, 20.0) and curve.pressure[0] == 10.0e5  # bar -> Pa
    many = read(write(tmp_path, cylinders_toml([(0.0, (0, 0, 1), 0.0, 0.0)]) + """
[[crank_train.gas.curves]]
rpm = 800
pressure = "p1.csv"
[[crank_train.gas.curves]]
rpm = 3000
pressure = "curves/p2.csv"
""", name="many.toml"))
    assert many.gas.rpm == (800.0, 3000.0) and many.gas.curves[1].pressure == (1e5, 2e5, 1e5)


def test_the_bundled_examples_read():
    path = example_path("i4-lanchester")
    ct = read_crank_train(path, read_input(path))
    assert len(ct.cylinders) == 4 and len(ct.balance_shafts) == 2 and len(ct.gas.curves) == 2
    assert [c.tdc_deg for c in ct.cylinders] == tdc_by_cylinder([1, 3, 4, 2], 180.0)
    path = example_path("v6-diesel-crank")  # in mm: the reader gives SI
    ct = read_crank_train(path, read_input(path))
    assert ct.stroke == 0.08598 and ct.bore == 0.10305 and ct.rotating_inertia == 0.35
    assert ct.crank_centre == (1.5366, -0.0482, 0.56) and ct.gas.rpm == (750.0, 3000.0)
    assert [c.offset for c in ct.cylinders] == pytest.approx([0, 0, 0.1175, 0.1175, 0.235, 0.235], abs=OFFSET_ATOL)
    throws = [((45.0 if j % 2 else -45.0) - c.tdc_deg) % 360 for j, c in enumerate(ct.cylinders, start=1)]
    assert all(abs((throws[2 * k + 1] - throws[2 * k] + 180) % 360 - 180) == 30.0 for k in range(3))


BAD = [
    # (crank train text after HEAD or a replacement of HEAD's line, the field, a piece of the fix)
    ('layout = "inline"\ncylinders = 4\ncylinder_pitch = 0.09\nfiring_order = [1, 2, 2, 4]\n',
     "crank_train.firing_order", "once"),
    (cylinders_toml([(0.0, (0, 0.1, 0.995), 0.0, 0.0)]), "crank_train.cylinders[0].axis", "perpendicular"),
    (cylinders_toml([(0.0, (0, 0, 1), 720.0, 0.0)]), "crank_train.cylinders[0].tdc_deg", "tdc_deg < 720"),
    (cylinders_toml([(0.0, (0, 0, 1), 0.0, -0.1)]), "crank_train.cylinders[0].rotating_mass", ">= 0"),
    ('layout = "inline"\ncylinders = 4\ncylinder_pitch = 0.09\nlayuot = 1\n', "crank_train.layuot", "layout"),
    ('layout = "W"\ncylinders = 4\n', "crank_train.layout", "boxer"),
    ('layout = "V"\ncylinders = 5\nbank_angle_deg = 90\ncylinder_pitch = 0.1\n', "crank_train.cylinders", "even"),
    (cylinders_toml([(0.0, (0, 0, 1), 0.0, 0.0)]) + "[[crank_train.balance_shafts]]\norder = 2\nsense = 0\n"
     "mass_radius = 0.01\nposition = [0, 0, 0]\n", "crank_train.balance_shafts[0].sense", "1"),
    (cylinders_toml([(0.0, (0, 0, 1), 0.0, 0.0)]) + '[crank_train.gas]\npressure = "short.csv"\n',
     "crank_angle_deg", "720"),
    (cylinders_toml([(0.0, (0, 0, 1), 0.0, 0.0)]) + '[crank_train.gas]\npressure = "header.csv"\n',
     "header", "crank_angle_deg,pressure_bar"),
    (cylinders_toml([(0.0, (0, 0, 1), 0.0, 0.0)]) + '[crank_train.gas]\npressure = "nope.csv"\n',
     "crank_train.gas.pressure", "relative to the input file"),
    (cylinders_toml([(0.0, (0, 0, 1), 0.0, 0.0)]) + '[crank_train.gas]\npressure = "row.csv"\n',
     "row", "crank angle (degrees), pressure (bar)"),
    (cylinders_toml([(0.0, (0, 0, 1), 0.0, 0.0)]) + "[[crank_train.balance_shafts]]\norder = 0.3\nsense = 1\n"
     "mass_radius = 0.01\nposition = [0, 0, 0]\n", "crank_train.balance_shafts[0].order", "multiple of 0.5"),
    ('body = "cradle"\n' + cylinders_toml([(0.0, (0, 0, 1), 0.0, 0.0)]), "crank_train.body", "bodies are engine"),
]


def _bad_files(tmp_path):
    # a two-stroke's table (0..350 every 10 degrees) in a four-stroke: 370 degrees of the cycle missing
    rows = "".join(f"{a},1\n" for a in range(0, 360, 10))
    (tmp_path / "short.csv").write_text("crank_angle_deg,pressure_bar\n" + rows, encoding="utf-8")
    (tmp_path / "header.csv").write_text("angle,p\n0,1\n720,1\n", encoding="utf-8")
    (tmp_path / "row.csv").write_text("crank_angle_deg,pressure_bar\n0,1\nabc,2\n720,1\n", encoding="utf-8")


@pytest.mark.parametrize("text, field, fix", BAD, ids=[b[1] for b in BAD])
def test_bad_input_is_one_located_line_and_exit_2(tmp_path, capsys, text, field, fix):
    _bad_files(tmp_path)
    path = write(tmp_path, text)
    with pytest.raises(InputError) as err:
        read(path)
    msg = str(err.value)
    assert "\n" not in msg and field in msg and fix in msg
    assert err.value.line is not None and err.value.path.endswith((".toml", ".csv"))
    code = main(["excitation", str(path), "--rpm", "3000"])
    out = capsys.readouterr()
    assert code == 2 and out.out == ""
    assert out.err.strip().count("\n") == 0 and field in out.err and "Traceback" not in out.err


@pytest.mark.parametrize("old, new, field", [
    ("con_rod = 0.152", "con_rod = 0.04", "crank_train.con_rod"),
    ("reciprocating_mass = 0.95", "reciprocating_mass = -0.95", "crank_train.reciprocating_mass"),
    ("strokes = 4", "strokes = 3", "crank_train.strokes"),
])
def test_bad_head_values_are_located(tmp_path, old, new, field):
    path = write(tmp_path, cylinders_toml([(0.0, (0, 0, 1), 0.0, 0.0)]))
    path.write_text(path.read_text(encoding="utf-8").replace(old, new), encoding="utf-8")
    with pytest.raises(InputError) as err:
        read(path)
    lines = path.read_text(encoding="utf-8").split("\n")
    assert field in str(err.value) and lines[err.value.line - 1].startswith(new.split(" =")[0])


def test_the_model_refuses_what_the_reader_would():
    base = dict(strokes=4, stroke=0.086, con_rod=0.152, bore=0.0955, reciprocating_mass=0.95,
                crank_centre=(0, 0, 0), cylinders=(Cylinder(offset=0.0, axis=(0, 0, 1)),))
    for change, field in ((dict(con_rod=0.043), "con_rod"), (dict(strokes=6), "strokes"),
                          (dict(reciprocating_mass=-1.0), "reciprocating_mass"),
                          (dict(cylinders=(Cylinder(offset=0.0, axis=(0, 0.01, 1)),)), "cylinders[0].axis"),
                          (dict(cylinders=(Cylinder(offset=0.0, axis=(0, 0, 1), tdc_deg=-1.0),)), "cylinders[0].tdc_deg")):
        with pytest.raises(ModelError) as err:
            CrankTrain(**{**base, **change})
        assert err.value.field == field and err.value.hint

"""Named points (``[[points]]``, :class:`engsim.model.system.NamedPoint`): read, written, refused where bad,
and reported by ``frf`` (exactly the response of the same position given as a POINT), ``transient`` (the
rigid-body transform of the C.G. motion, computed here with scipy's rotations) and the HTML report.

Expected values are independent computations in the tests: the same position given as coordinates (the
forced response is the same linear map of the same numbers, so the comparison is exact), and the finite
rigid-body motion ``u + (R - I) r``, ``v + omega x R r`` of :mod:`scipy.spatial.transform`.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from jsonschema import Draft202012Validator
from scipy.spatial.transform import Rotation

import engsim
from engsim.analysis import frf
from engsim.cli import main
from engsim.errors import InputError, ModelError
from engsim.io.toml_input import format_toml, parse_toml
from engsim.model.event import Event, TimeTable, shape_table, TorqueShape
from engsim.model.system import NamedPoint

SCHEMAS = Path(__file__).resolve().parents[1] / "docs" / "schemas"

#: A seat-rail point on the engine and a point on the cradle, in the file's mm (the v6 example's frame).
POINTS_MM = """
[[points]]
name = "seat_rail"
body = "engine"
position = [1800.0, -300.0, 600.0]

[[points]]
name = "steering.column"
position = [1200.5, 250.0, 900.0]
"""


@pytest.fixture(scope="module")
def v6_text():
    return format_toml(engsim.read_input(engsim.example_path("v6-diesel")), units="mm")


@pytest.fixture(scope="module")
def v6_points(v6_text):
    return parse_toml(v6_text + POINTS_MM, path="v6.toml")


def _file(tmp_path, text, name="v6.toml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def _validate(schema, data):
    errors = list(Draft202012Validator(json.loads((SCHEMAS / f"{schema}.schema.json").read_text()))
                  .iter_errors(data))
    assert not errors, errors[0].message


# ---- reading, writing, refusing ----------------------------------------------------------------------------

def test_points_read_in_the_files_units(v6_points):
    seat, column = v6_points.points
    assert seat == NamedPoint("seat_rail", "engine", (1.8, -0.3, 0.6))
    # no body: the engine; mm to m by the reader's decimal shift (exactly the double nearest 1.2005)
    assert column.body == "engine" and column.position == (1.2005, 0.25, 0.9)


@pytest.mark.parametrize("units", ["SI", "mm"])
def test_toml_round_trip_keeps_the_points(v6_points, units):
    back = parse_toml(format_toml(v6_points, units=units))
    assert back.points == v6_points.points and back == v6_points


def test_convert_round_trip_keeps_points_and_legacy_refuses_them(tmp_path, v6_text, capsys):
    src = _file(tmp_path, v6_text + POINTS_MM)
    out = tmp_path / "back.toml"
    assert main(["convert", src, "-o", str(out), "--units", "mm"]) == 0
    assert "[[points]]" in out.read_text()
    assert engsim.read_input(out).points == engsim.read_input(src).points
    capsys.readouterr()
    assert main(["convert", src, "-o", str(tmp_path / "INPUT.2"), "--to", "legacy"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the legacy format holds no named points" in err[0]
    assert not (tmp_path / "INPUT.2").exists()


@pytest.mark.parametrize("edit, says", [
    (('name = "seat_rail"', 'name = "mount2"'), "is also a mount name"),
    (('name = "seat_rail"', 'name = "engine"'), "is also a body name"),
    (('name = "seat_rail"', 'name = "CG"'), "reserved"),
    (('name = "seat_rail"', 'name = "cg"'), "reserved"),
    (('name = "seat_rail"', 'name = "seat:rail"'), "contains ':'"),
    (('name = "seat_rail"', 'name = "seat,rail"'), "contains ','"),
    (('name = "seat_rail"', 'name = "seat@rail"'), "contains '@'"),
    (('name = "steering.column"', 'name = "seat_rail"'), "duplicate point name 'seat_rail'"),
    (('body = "engine"', 'body = "cradle"'), "unknown body 'cradle'"),
    (("position = [1800.0, -300.0, 600.0]", "position = [nan, -300.0, 600.0]"), "not a finite number"),
    (("position = [1800.0, -300.0, 600.0]", "position = [inf, -300.0, 600.0]"), "not a finite number"),
    (('body = "engine"', 'body = "engine"\ncolour = "red"'), "unknown key 'colour'"),
])
def test_bad_points_are_one_located_line(tmp_path, v6_text, capsys, edit, says):
    text = v6_text + POINTS_MM.replace(*edit, 1)
    with pytest.raises(InputError) as exc:
        parse_toml(text, path="v6.toml")
    assert says in str(exc.value) and "v6.toml:" in str(exc.value) and "points[" in str(exc.value)
    assert main(["solve", _file(tmp_path, text)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0] and err[0].startswith("error: ")


@pytest.mark.parametrize("point, says", [
    (NamedPoint("mount1", "engine", (0, 0, 0)), "is also a mount name"),
    (NamedPoint("engine", "engine", (0, 0, 0)), "is also a body name"),
    (NamedPoint("p", "subframe", (0, 0, 0)), "unknown body 'subframe'"),
])
def test_the_model_refuses_bad_points(v6, point, says):
    with pytest.raises(ModelError, match=says):
        dataclasses.replace(v6, points=(point,))
    with pytest.raises(ModelError, match="duplicate point name"):
        dataclasses.replace(v6, points=(NamedPoint("p", "engine", (0, 0, 0)),) * 2)


@pytest.mark.parametrize("name, position, says", [
    ("Cg", (0, 0, 0), "reserved"), ("a@b", (0, 0, 0), "'@'"), ("", (0, 0, 0), "non-empty"),
    ("p", (0, np.nan, 0), "3 finite numbers"), ("p", (0, 0), "3 finite numbers"),
])
def test_named_point_checks_itself(name, position, says):
    with pytest.raises(ModelError, match=says):
        NamedPoint(name, "engine", position)


# ---- the forced response ------------------------------------------------------------------------------------

def test_frf_reports_every_named_point_exactly_as_its_coordinates(tmp_path, v6_text, capsys):
    src = _file(tmp_path, v6_text + POINTS_MM)
    assert main(["frf", src, "--n", "30", "--point", "1.8,-0.3,0.6", "--point", "seat_rail", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    _validate("frf", data)
    # each named point once (``--point seat_rail`` names it again), then the --point labels
    assert list(data["points"]) == ["seat_rail", "steering.column", "1.8,-0.3,0.6"]
    named, given = data["points"]["seat_rail"], data["points"]["1.8,-0.3,0.6"]
    assert named == given  # the same position on the same body: the same numbers, exactly
    assert set(named) == {"body", "displacement", "velocity", "acceleration"} and named["body"] == "engine"


def test_force_at_a_named_point_equals_the_coordinates_form(v6_points):
    freqs = np.linspace(1.0, 40.0, 25)
    by_name = frf.parse_excitation("force:z@seat_rail", v6_points)
    by_xyz = frf.parse_excitation("force:z@1.8,-0.3,0.6", v6_points)
    assert np.array_equal(by_name.vector, by_xyz.vector) and by_name.body == by_xyz.body
    a = frf.frequency_response(v6_points, by_name, freqs, points=frf.named_points(v6_points))
    b = frf.frequency_response(v6_points, by_xyz, freqs, points=frf.named_points(v6_points))
    assert np.array_equal(a.cg, b.cg) and np.array_equal(a.points, b.points)
    assert np.array_equal(a.mount_forces, b.mount_forces)
    assert "seat_rail" in a.excitation.label


def test_a_named_point_parses_as_a_point(v6_points):
    p = frf.parse_point("steering.column", v6_points)
    assert p.label == "steering.column" and p.body == "engine"
    assert np.array_equal(p.position, [1.2005, 0.25, 0.9])
    with pytest.raises(Exception, match="seat_rail"):  # an unknown point lists the names
        frf.parse_point("seat", v6_points)


def test_named_point_on_a_second_body(tmp_path, capsys):
    text = format_toml(engsim.read_input(engsim.example_path("v6-diesel-cradle")))
    cradle = engsim.read_input(engsim.example_path("v6-diesel-cradle")).get_body("cradle")
    x, y, z = (float(v) + d for v, d in zip(cradle.cg, (0.1, -0.2, 0.05)))
    text += f'\n[[points]]\nname = "rail"\nbody = "cradle"\nposition = [{x!r}, {y!r}, {z!r}]\n'
    src = _file(tmp_path, text)
    assert main(["frf", src, "--n", "20", "--point", f"cradle:{x!r},{y!r},{z!r}", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    _validate("frf", data)
    assert data["points"]["rail"]["body"] == "cradle"
    assert data["points"]["rail"] == data["points"][f"cradle:{x!r},{y!r},{z!r}"]


def test_html_report_lists_the_named_points(v6_points):
    from engsim.report.html import response
    from engsim.report.html.options import ReportOptions
    resp = frf.frequency_response(v6_points, frf.parse_excitation("torque:y", v6_points), np.linspace(1, 40, 30),
                                  points=frf.named_points(v6_points))

    class _NoPlots:  # the table alone: the figures are other tests' business
        def figure(self, *args, **kwargs):
            return ""
    html = response.frf_html(v6_points, engsim.solve(v6_points), (resp,), ReportOptions(), _NoPlots())
    assert 'id="frf-points-1"' in html and "seat_rail" in html and "steering.column" in html
    mag = np.linalg.norm(np.abs(resp.point_acceleration()[:, 0]), axis=1).max()
    assert f"{mag:.4e}" in html


# ---- the transient ------------------------------------------------------------------------------------------

def _rigid(disp, vel, r):
    """(displacement, velocity) of a point at ``r`` from its body's C.G., from the body's (nt, 6) motion:
    ``u + (R - I) r`` and ``v + omega x R r`` with scipy's rotation of the rotation vector."""
    turned = Rotation.from_rotvec(disp[:, 3:]).apply(r)
    return disp[:, :3] + turned - r, vel[:, :3] + np.cross(vel[:, 3:], turned)


@pytest.fixture(scope="module")
def loaded_points():
    system = engsim.read_input(engsim.example_path("v6-diesel-loaded"))
    return dataclasses.replace(system, points=(NamedPoint("seat_rail", system.body.name, (1.8, -0.3, 0.6)),
                                               NamedPoint("far", system.body.name, (0.5, 0.9, 1.1))))


#: Both sides are the same rigid-body formula in double precision through different rotation code, on
#: positions of ~1 m and velocities of ~2 m/s: 1e-12 is round-off (measured: 2e-16 m, 4e-16 m/s).  The run's
#: rotations reach 60 mrad, where the small-angle transform u + phi x r is off by ~2 mm: the check tells
#: the finite transform from the linear one.
RIGID_TOL = 1e-12


def test_transient_point_histories_are_the_rigid_body_transform(loaded_points):
    from engsim.sim.transient import run_event
    shape = TorqueShape(shape="tip-in", peak=(0.0, 1807.0, 0.0), rise_time=0.05, start_time=0.01)
    ev = Event(name="tip", duration=0.15, timestep=1e-3, torque=shape_table(shape, 0.15),
               base=TimeTable(time=(0.0, 0.02, 0.06), value=((0, 0, 0), (0, 0, 0), (0, 0, 0.004))))
    r = run_event(loaded_points, ev)
    assert r.point_displacement.shape == (len(r.time), 2, 3)
    cg = np.array(loaded_points.body.cg)
    for k, p in enumerate(loaded_points.points):
        d, v = _rigid(r.displacement[:, :6], r.velocity[:, :6], np.array(p.position) - cg)
        assert np.abs(r.point_displacement[:, k] - d).max() <= RIGID_TOL
        assert np.abs(r.point_velocity[:, k] - v).max() <= RIGID_TOL
        small = r.displacement[:, :3] + np.cross(r.displacement[:, 3:6], np.array(p.position) - cg)
        assert np.abs(small - d).max() > 1e-4  # the rotations are finite: the test can tell
    # the velocity is the absolute one: the ground's rate is in it (the C.G.'s Z velocity on the ramp)
    assert np.abs(r.velocity[:, 2]).max() > 0.5 * 0.004 / 0.04
    # the acceleration: a_cg + alpha x Rr + omega x (omega x Rr), a_cg and alpha the C.G.'s velocity
    # differentiated here; away from the ground's velocity jumps (t = 0.02, 0.06 s) both are central
    # differences of smooth histories, equal to O(h^2) of the third derivative: 1e-3 of the peak
    rr = Rotation.from_rotvec(r.displacement[:, 3:6]).apply(np.array(loaded_points.points[1].position) - cg)
    acc = np.gradient(r.velocity[:, :6], r.time, axis=0, edge_order=2)
    w = r.velocity[:, 3:6]
    expected = acc[:, :3] + np.cross(acc[:, 3:], rr) + np.cross(w, np.cross(w, rr))
    smooth = np.all(np.abs(r.time[:, None] - np.array([0.0, 0.02, 0.06, 0.15])) > 3.5e-3, axis=1)
    peak = np.abs(expected[smooth]).max()
    assert np.abs(r.point_acceleration[smooth, 1] - expected[smooth]).max() <= 1e-3 * peak
    # the peaks hold the points' histories
    pk = {(p.name, p.quantity): p for p in r.peaks}
    j = int(np.argmax(np.abs(r.point_velocity[:, 0, 2])))
    assert pk[("seat_rail", "velocity.z")].value == r.point_velocity[j, 0, 2]


def test_transient_cli_writes_point_columns_and_valid_json(tmp_path, capsys):
    text = format_toml(engsim.read_input(engsim.example_path("v6-diesel-loaded"))) + \
        '\n[[points]]\nname = "seat_rail"\nposition = [1.8, -0.3, 0.6]\n'
    src = _file(tmp_path, text, "loaded.toml")
    ev = _file(tmp_path, '[event]\nname = "short"\nduration = 0.05\n[event.torque]\nshape = "tip-in"\n'
                         'peak = [0, 1807, 0]\nrise_time = 0.02\n', "short.toml")
    out = tmp_path / "out"
    assert main(["transient", src, "--event", ev, "-o", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    _validate("transient", data)
    assert data["points"] == [{"name": "seat_rail", "body": "engine", "position": [1.8, -0.3, 0.6]}]
    quantities = {p["quantity"] for p in data["peaks"] if p["name"] == "seat_rail"}
    assert quantities == {f"{q}.{a}" for q in ("displacement", "velocity", "acceleration") for a in "xyz"}
    rows = (out / "short-history.csv").read_text().splitlines()
    header = rows[0].split(",")
    cols = [f"seat_rail.{q}.{a}" for q in ("displacement", "velocity", "acceleration") for a in "xyz"]
    assert header[-9:] == cols
    table = np.loadtxt(out / "short-history.csv", delimiter=",", skiprows=1)
    peak = next(p for p in data["peaks"] if p["name"] == "seat_rail" and p["quantity"] == "displacement.x")
    col = table[:, header.index("seat_rail.displacement.x")]
    assert abs(col).max() == pytest.approx(abs(peak["value"]), rel=1e-8)


def test_named_points_move_with_their_body_at_an_operating_point(loaded_points):
    from engsim.analysis.operating_point import equilibrium, tangent_system
    op = equilibrium(loaded_points, loaded_points.load_case("wot-first-gear"))
    moved = tangent_system(op)
    cg = np.array(loaded_points.body.cg)
    for p, q in zip(loaded_points.points, moved.points):
        r = np.array(p.position) - cg
        expected = cg + op.translations[0] + op.rotations[0] @ r
        assert q.name == p.name and q.body == p.body
        assert np.abs(np.array(q.position) - expected).max() <= 1e-15 * 4  # a few ulps of ~1 m
        assert np.abs(np.array(q.position) - np.array(p.position)).max() > 1e-4  # it did move


def test_solve_lists_the_named_points_in_the_files_units(tmp_path, v6_text, capsys):
    src = _file(tmp_path, v6_text + POINTS_MM)
    assert main(["solve", src, "--units", "mm"]) == 0
    lines = capsys.readouterr().out.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith(" NAMED POINTS"))
    seat = lines[i + 1].split()
    # global (mm) and from the engine's C.G. (1536.6, 69.3, 661.0 mm in the example), to the printed 0.1 mm
    assert seat[0] == "seat_rail" and [float(v) for v in seat[1:]] == [1800.0, -300.0, 600.0, 263.4, -369.3, -61.0]
    assert lines[i + 2].split()[0] == "steering.column"
    # a file without points prints no such table
    assert main(["solve", _file(tmp_path, v6_text, "plain.toml")]) == 0
    assert "NAMED POINTS" not in capsys.readouterr().out

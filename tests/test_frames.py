"""Issue 17: any coordinate frame (up, crank_axis), mount axes as vectors, per-mount static rates,
mount tables from spreadsheets, --units mm.

Expected numbers come from the thesis (Appendix A frequencies, tests/data/appendix-a-expected.json),
from the physics of a rigid rotation of the whole problem, or from closed forms computed here.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from engsim.analysis.properties import static_deflection
from engsim.analysis.solution import solve
from engsim.errors import InputError
from engsim.examples import example_path
from engsim.io import read_input
from engsim.io.toml_input import format_toml, parse_toml
from engsim.model.system import EngineSystem, Mount, RigidBody

from systems import random_inertia

DATA = Path(__file__).parent / "data"
TABLES = DATA / "mount-tables"

#: A rigid rotation of the whole problem changes nothing physical; the eigenproblem is solved in
#: double precision on matrices of condition ~1e3..1e5, so frequencies and KE sums agree to ~1e-12
#: relative; 1e-9 (the issue's figure) leaves three orders of margin.
INVARIANCE_TOL = 1e-9


def _rotation(rng) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def _random_system(rng, n_mounts=4) -> EngineSystem:
    body = RigidBody(mass=rng.uniform(80, 300), inertia=random_inertia(rng, 10.0), cg=rng.uniform(-0.5, 0.5, 3))
    mounts = []
    for i in range(n_mounts):
        q = _rotation(rng)
        mounts.append(Mount(position=body.cg + rng.uniform(-0.4, 0.4, 3), rates=rng.uniform(5e4, 5e5, 3),
                            axes=(q[:, 0], q[:, 1]), viscous=rng.uniform(10, 200, 3),
                            static_ratio=float(rng.uniform(1.1, 2.0)) if i % 2 else None, name=f"m{i + 1}"))
    return EngineSystem(body=body, mounts=tuple(mounts), static_ratio=1.3)


def _rotated(system: EngineSystem, r: np.ndarray) -> EngineSystem:
    """The same physical system written in axes turned by ``r`` (new coordinates = r @ old)."""
    b = system.body
    body = RigidBody(mass=b.mass, inertia=r @ b.inertia_array @ r.T, cg=r @ b.cg_array, name=b.name)
    mounts = tuple(Mount(position=r @ np.array(m.position), rates=m.rates, axes=((r @ m.rotation)[:, 0],
                                                                                 (r @ m.rotation)[:, 1]),
                         viscous=m.viscous, structural=m.structural, static_ratio=m.static_ratio, name=m.name)
                   for m in system.mounts)
    return EngineSystem(body=body, mounts=mounts, gravity=system.gravity, static_ratio=system.static_ratio,
                        up=tuple(r @ system.up_array), crank_axis=tuple(r @ system.crank_axis_array))


@pytest.mark.parametrize("seed", range(6))
def test_rotated_frame_gives_the_same_physics(seed):
    rng = np.random.default_rng(1700 + seed)
    a = _random_system(rng)
    r = _rotation(rng)
    b = _rotated(a, r)
    sa, sb = solve(a), solve(b)
    np.testing.assert_allclose(sb.frequencies_hz, sa.frequencies_hz, rtol=INVARIANCE_TOL, atol=0)
    # KE per mode, summed over the translations and over the rotations (each part rotates with the frame)
    for part in (slice(0, 3), slice(3, 6)):
        np.testing.assert_allclose(sb.kinetic_energy_percent[:, part].sum(axis=1),
                                   sa.kinetic_energy_percent[:, part].sum(axis=1), rtol=0,
                                   atol=100 * INVARIANCE_TOL)
    scale = np.abs(sa.static.cg).max()
    np.testing.assert_allclose(sb.static.cg[:3], r @ sa.static.cg[:3], rtol=0, atol=INVARIANCE_TOL * scale)
    np.testing.assert_allclose(sb.static.cg[3:], r @ sa.static.cg[3:], rtol=0, atol=INVARIANCE_TOL * scale)
    np.testing.assert_allclose(sb.static.mounts, sa.static.mounts @ r.T, rtol=0, atol=INVARIANCE_TOL * scale)
    np.testing.assert_allclose(sb.torque_axis, r @ sa.torque_axis, rtol=0, atol=INVARIANCE_TOL)
    np.testing.assert_allclose(sb.etra.direction, r @ sa.etra.direction, rtol=0, atol=INVARIANCE_TOL)
    # mode shapes: translations and rotations of each mode rotate (up to the mode's sign)
    for k in range(6):
        va, vb = sa.modes.vectors[:, k], sb.modes.vectors[:, k]
        mapped = np.concatenate([r @ va[:3], r @ va[3:]])
        sign = np.sign(mapped @ vb)
        np.testing.assert_allclose(vb, sign * mapped, rtol=0, atol=1e-7 * np.abs(vb).max())


def test_gravity_acts_along_minus_up_closed_form():
    """One mount under the C.G., rates kp along up: the static drop is m g ratio / kp along -up."""
    up = np.array([1.0, 2.0, -2.0]) / 3.0
    lat = np.array([2.0, 1.0, 2.0]) / 3.0  # perpendicular to up
    body = RigidBody(mass=100.0, inertia=np.diag([5.0, 6.0, 7.0]))
    ms = tuple(Mount(position=p, rates=(2e5, 1e5, 1e5), axes=(up, lat), name=f"m{i}")
               for i, p in enumerate([up * -0.2 + lat * 0.3, up * -0.2 - lat * 0.3,
                                      up * -0.2 + np.cross(up, lat) * 0.3, up * -0.2 - np.cross(up, lat) * 0.3]))
    s = EngineSystem(body=body, mounts=ms, up=tuple(up), static_ratio=1.5)
    st = static_deflection(s)
    # symmetric layout: pure translation along -up; four mounts in parallel along P = up
    np.testing.assert_allclose(st.cg[:3], -up * 100.0 * 9.8 * 1.5 / (4 * 2e5), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(st.cg[3:], 0.0, atol=1e-15)


def test_per_mount_ratio_precedence():
    s = _random_system(np.random.default_rng(3))
    own = [m.static_ratio for m in s.mounts]
    assert list(s.static_ratios()) == [1.3 if r is None else r for r in own]
    assert list(s.static_ratios(override=2.0)) == [2.0 if r is None else r for r in own]
    # the static deflection uses K_static = sum of rates / ratio_i: compare with an independent solve
    from engsim.analysis.linear import stiffness_matrix
    import dataclasses
    ratios = s.static_ratios()
    soft = dataclasses.replace(s, mounts=tuple(dataclasses.replace(m, rates=tuple(np.array(m.rates) / r),
                                                                   static_ratio=None)
                                                for m, r in zip(s.mounts, ratios)))
    k = stiffness_matrix(soft)
    load = np.zeros(6)
    load[:3] = -s.body.mass * s.gravity * s.up_array
    np.testing.assert_allclose(solve(s).static.cg, np.linalg.solve(k, load), rtol=1e-10)


def test_sae_example_gives_the_thesis_frequencies():
    expected = json.loads((DATA / "appendix-a-expected.json").read_text())
    hz = solve(read_input(example_path("v6-diesel-sae"))).frequencies_hz
    # printed with 2 decimals: half a unit of the last digit
    np.testing.assert_allclose(hz, expected["natural_frequencies_hz"], rtol=0, atol=0.005 + 1e-9)


def test_sae_example_is_the_bundled_example_rotated():
    e = solve(read_input(example_path("v6-diesel")))
    s = solve(read_input(example_path("v6-diesel-sae")))
    r = np.diag([-1.0, 1.0, -1.0])  # ENGSIM (X rear, Y right, Z up) -> SAE J670 (X forward, Y right, Z down)
    np.testing.assert_allclose(s.frequencies_hz, e.frequencies_hz, rtol=1e-12)
    np.testing.assert_allclose(s.static.cg[:3], r @ e.static.cg[:3], rtol=0, atol=1e-15)
    np.testing.assert_allclose(s.static.cg[3:], r @ e.static.cg[3:], rtol=0, atol=1e-15)
    np.testing.assert_allclose(s.torque_axis, r @ e.torque_axis * np.sign((r @ e.torque_axis) @ s.torque_axis),
                               atol=1e-12)


@pytest.mark.parametrize("table, extra", [("v6-diesel-mounts.csv", ()), ("v6-diesel-mounts.xlsx", ("--units", "SI"))])
def test_mount_tables_convert_to_the_bundled_example(tmp_path, table, extra):
    pytest.importorskip("openpyxl")
    out = tmp_path / "v6.toml"
    from engsim.cli import main
    assert main(["convert", str(TABLES / table), "--engine", str(TABLES / "v6-diesel-engine.toml"),
                 "-o", str(out), *extra]) == 0
    a, b = solve(read_input(example_path("v6-diesel"))), solve(read_input(out))
    np.testing.assert_allclose(b.frequencies_hz, a.frequencies_hz, rtol=1e-12)
    np.testing.assert_allclose(b.stiffness_matrix, a.stiffness_matrix, rtol=0, atol=1e-9 * 1e6)
    np.testing.assert_allclose(b.viscous_matrix, a.viscous_matrix, rtol=0, atol=1e-9 * 1e3)
    np.testing.assert_allclose(b.static.cg, a.static.cg, rtol=0, atol=1e-15)


def test_toml_round_trip_of_the_new_fields():
    s = _random_system(np.random.default_rng(5))
    s = EngineSystem(body=s.body, mounts=s.mounts, static_ratio=1.25, up=(0.0, 0.0, -1.0), crank_axis=(1.0, 0.0, 0.0))
    for units in ("SI", "mm"):
        t = parse_toml(format_toml(s, units=units))
        assert (t.up, t.crank_axis, t.static_ratio) == (s.up, s.crank_axis, s.static_ratio)
        for m, n in zip(s.mounts, t.mounts):
            assert n.static_ratio == m.static_ratio and n.rates == m.rates
            np.testing.assert_allclose(n.rotation, m.rotation, rtol=0, atol=1e-15)
        assert parse_toml(format_toml(t, units=units)) == t  # written once, then bit for bit


_BASE = """title = "t"
{top}
[engine]
mass = 100.0
cg = [0, 0, 0]
inertia = [[5, 0, 0], [0, 6, 0], [0, 0, 7]]
[[mounts]]
name = "a"
position = [0.3, 0.3, -0.2]
{mount}
[[mounts]]
name = "b"
position = [-0.3, 0.3, -0.2]
rates = [1e5, 1e5, 1e5]
[[mounts]]
name = "c"
position = [0.0, -0.3, -0.2]
rates = [1e5, 1e5, 1e5]
"""


def _parse(top="", mount="rates = [1e5, 1e5, 1e5]"):
    return parse_toml(_BASE.format(top=top, mount=mount), path="f.toml")


def test_static_rates_and_ratio_read():
    s = _parse(top="static_ratio = 1.5", mount="static_rates = [1e5, 2e4, 2e4]")
    assert s.mounts[0].rates == pytest.approx((1.5e5, 3e4, 3e4), rel=1e-15) and s.mounts[0].static_ratio == 1.5
    s = _parse(mount="static_rates = [1e5, 2e4, 2e4]\nstatic_ratio = 2.0")
    assert s.mounts[0].rates == (2e5, 4e4, 4e4) and s.static_ratios(override=1.1)[0] == 2.0
    s = _parse(mount="static_rates = [1e5, 2e4, 2e4]")  # no ratio anywhere: ENGSIM's 1.4, pinned
    assert s.mounts[0].static_ratio == 1.4


def test_near_unit_vectors_are_normalized():
    s = _parse(top="up = [0, 0, 1.0000004]", mount="rates = [1e5, 1e5, 1e5]\naxes = { compression = [0, 0, 0.9999995],"
                                                    " lateral = [1e-7, 1, 0] }")
    assert s.up == (0.0, 0.0, 1.0)
    q = s.mounts[0].rotation
    np.testing.assert_allclose(q.T @ q, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(q[:, 2], np.cross(q[:, 0], q[:, 1]), atol=1e-15)


@pytest.mark.parametrize("top, mount, line, words", [
    ("up = [0, 0, 2]", "rates = [1e5, 1e5, 1e5]", 2, ["up", "length 2"]),
    ("crank_axis = [0, 0.99, 0]", "rates = [1e5, 1e5, 1e5]", 2, ["crank_axis", "length 0.99"]),
    ("up = [0, 0]", "rates = [1e5, 1e5, 1e5]", 2, ["up"]),
    ("static_ratio = 0", "rates = [1e5, 1e5, 1e5]", 2, ["static_ratio"]),
    ("", "rates = [1e5, 1e5, 1e5]\nstatic_ratio = -1", 11, ["static_ratio"]),
    ("", "rates = [1e5, 1e5, 1e5]\naxes = { compression = [0, 0, 1], lateral = [0, 0.6, 0.8] }", 11,
     ["'a'", "36.8699", "degrees"]),
    ("", "rates = [1e5, 1e5, 1e5]\naxes = { compression = [0, 0, 1.01], lateral = [0, 1, 0] }", 11,
     ["compression", "length 1.01"]),
    ("", "rates = [1e5, 1e5, 1e5]\naxes = { compression = [0, 0, 1] }", 11, ["lateral"]),
    ("", "rates = [1e5, 1e5, 1e5]\naxes = { compression = [0, 0, 1], lateral = [0, 1, 0], up = [1, 0, 0] }",
     11, ["unknown axis"]),
    ("", "rates = [1e5, 1e5, 1e5]\naxes = { compression = [0, 0, 1], lateral = [0, 1, 0], fore_aft = [1, 0, 0] }",
     11, ["fore_aft"]),
    ("", "rates = [1e5, 1e5, 1e5]\naxes = [0, 0, 1]", 11, ["axes"]),
    ("", "rates = [1e5, 1e5, 1e5]\nangles_deg = [0, 0, 0]\naxes = { compression = [0, 0, 1], lateral = [0, 1, 0] }",
     12, ["both", "angles_deg", "axes"]),
    ("", "rates = [1e5, 1e5, 1e5]\nstatic_rates = [1e5, 1e5, 1e5]", 11, ["both", "rates", "static_rates"]),
    ("", "viscous = [1, 1, 1]", 7, ["missing", "rates"]),
])
def test_bad_frame_and_axes_input(top, mount, line, words):
    with pytest.raises(InputError) as ei:
        _parse(top=top, mount=mount)
    text = str(ei.value)
    assert text.startswith(f"f.toml:{line}:"), text
    for w in words:
        assert w in text, text
    assert "\n" not in text


def _table(tmp_path, text, name="t.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


_HEAD = "name,x,y,z,compression,lateral,fore_aft\n"


@pytest.mark.parametrize("body, row, col, words", [
    ("a,1,2,3,4,5,six\n", 2, "G", ["fore_aft", "'six' is not a number"]),
    ("a,1,2,3,4,5,-6\n", 2, "G", ["fore_aft"]),
    ("a,1,2,3,4,5,6\na,1,2,3,4,5,6\n", 3, "A", ["duplicate"]),
    ("a,1,2,,4,5,6\n", 2, "D", ["empty cell"]),
    ("a,1,2,3,4,5,6,7\n", 2, "H", ["beyond the last named column"]),
    ("units,mm,mm,mm,N/mm,N/mm,kg\na,1,2,3,4,5,6\n", 2, "G", ["unit 'kg'"]),
])
def test_bad_cells_are_located(tmp_path, body, row, col, words):
    from engsim.io.spreadsheet import read_mount_table
    with pytest.raises(InputError) as ei:
        read_mount_table(_table(tmp_path, _HEAD + body))
    text = str(ei.value)
    assert f":{row}: row {row}, column {col}" in text, text
    for w in words:
        assert w in text, text


@pytest.mark.parametrize("head, words", [
    ("name,x,y,z,compression,lateral,fore_aft,colour\n", ["unknown column", "colour"]),
    ("name,x,y,compression,lateral,fore_aft\n", ["missing column 'z'"]),
    ("name,x,y,z,compression,lateral\n", ["fore_aft"]),
    ("name,x,y,z,compression,lateral,fore_aft,theta_x,theta_y,theta_z,compression_x,compression_y,compression_z,"
     "lateral_x,lateral_y,lateral_z\n", ["both"]),
])
def test_bad_headers(tmp_path, head, words):
    from engsim.io.spreadsheet import read_mount_table
    with pytest.raises(InputError) as ei:
        read_mount_table(_table(tmp_path, head + "a" + ",1" * (head.count(",")) + "\n"))
    for w in words:
        assert w in str(ei.value), str(ei.value)


def test_table_axes_not_orthogonal(tmp_path):
    from engsim.io.spreadsheet import read_mount_table
    head = "name,x,y,z,compression,lateral,fore_aft,compression_x,compression_y,compression_z,lateral_x,lateral_y,lateral_z\n"
    with pytest.raises(InputError) as ei:
        read_mount_table(_table(tmp_path, head + "m9,0,0,0,1,1,1,0,0,1,0,0.6,0.8\n"))
    assert "'m9'" in str(ei.value) and "36.8699" in str(ei.value) and ":2: row 2, column H" in str(ei.value)


def test_xlsx_bad_cell_names_the_sheet(tmp_path):
    openpyxl = pytest.importorskip("openpyxl")
    wb = openpyxl.Workbook()
    ws = wb.active
    ws.title = "Mounts"
    ws.append(["name", "x", "y", "z", "compression", "lateral", "fore_aft"])
    ws.append(["a", 1, 2, 3, 4, "oops", 6])
    p = tmp_path / "t.xlsx"
    wb.save(p)
    from engsim.io.spreadsheet import read_mount_table
    with pytest.raises(InputError) as ei:
        read_mount_table(p)
    assert "sheet 'Mounts', row 2, column F (lateral)" in str(ei.value)


def test_cli_convert_table_errors_are_one_line_exit_2(tmp_path):
    bad = _table(tmp_path, _HEAD + "a,1,2,3,4,5,x\n")
    out = tmp_path / "o.toml"
    for args in (["convert", str(bad), "--engine", str(TABLES / "v6-diesel-engine.toml"), "-o", str(out)],
                 ["convert", str(bad), "-o", str(out)]):
        r = subprocess.run([sys.executable, "-m", "engsim", *args], capture_output=True, text=True)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and not out.exists(), r.stderr
    # an engine file that has mounts is refused (the table gives them)
    r = subprocess.run([sys.executable, "-m", "engsim", "convert", str(TABLES / "v6-diesel-mounts.csv"), "--engine",
                        str(example_path("v6-diesel-sae")), "-o", str(out)], capture_output=True, text=True)
    assert r.returncode == 2 and "[[mounts]]" in r.stderr and not out.exists()


def test_units_mm_text_report():
    from engsim.report.text import format_text
    sol = solve(read_input(example_path("v6-diesel")))
    si, mm = format_text(sol), format_text(sol, units="mm")
    assert " COORDINATES (MM)" in mm and "N/MM" in mm and "KG*MM^2" in mm and "N*MM/RAD" in mm
    # mount1's compression rate: 223667 N/m = 223.7 N/mm; its position 1.312 m = 1312.0 mm
    line = next(x for x in mm.splitlines() if x.startswith(" mount1") and "223.7" in x)
    assert "223.7" in line
    assert any(x.startswith(" mount1") and "1312.0" in x for x in mm.splitlines())
    # the same frequencies either way
    assert si.split("NATURAL FREQUENCIES")[1].splitlines()[1] == mm.split("NATURAL FREQUENCIES")[1].splitlines()[1]


def test_crank_axis_override_and_file_value():
    s = _parse(top="crank_axis = [1, 0, 0]")
    assert np.allclose(solve(s).crank_axis, [1, 0, 0])
    assert np.allclose(solve(s, crank_axis=(0, 0, 1)).crank_axis, [0, 0, 1])


def test_mujoco_gravity_follows_up():
    pytest.importorskip("mujoco")
    from engsim.sim.spec import build_spec
    s = read_input(example_path("v6-diesel-sae"))
    m = build_spec(s, gravity=True).compile()
    np.testing.assert_allclose(m.opt.gravity, [0.0, 0.0, 9.8], atol=1e-15)  # up = -Z: gravity along +Z


def test_mujoco_preloaded_start_is_at_rest_under_gravity_along_minus_up():
    """The tendon mounts are pre-stretched by the analytic static forces (gravity along -up); MuJoCo's
    gravity (along -up too) must then leave the engine at rest: a mismatch of direction would start a
    motion of the static deflection's size (~6 mm) within a few steps."""
    mujoco = pytest.importorskip("mujoco")
    from engsim.sim.spec import build_spec
    s = read_input(example_path("v6-diesel-sae"))
    m = build_spec(s, gravity=True).compile()
    d = mujoco.MjData(m)
    for _ in range(500):
        mujoco.mj_step(m, d)
    # 1 ms steps, 0.5 s: a 6 mm static deflection released would move the C.G. by millimetres
    assert np.abs(d.qpos[:3] - s.body.cg_array).max() < 1e-9
    assert np.abs(d.qvel).max() < 1e-9


def test_legacy_output_refuses_a_turned_frame(tmp_path):
    out = tmp_path / "x.legacy"
    r = subprocess.run([sys.executable, "-m", "engsim", "convert", "--example", "v6-diesel-sae", "-o", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "up = [0.0, 0.0, -1.0]" in r.stderr and not out.exists()


def test_frf_csv_in_mm_is_the_si_csv_scaled():
    from engsim.analysis import frf
    from engsim.report.frf import to_csv
    s = read_input(example_path("v6-diesel"))
    resp = frf.frequency_response(s, frf.parse_excitation("torque:y", s), np.linspace(2, 20, 7))
    si = [ln.split(",") for ln in to_csv(resp).splitlines()]
    mm = [ln.split(",") for ln in to_csv(resp, units="mm").splitlines()]
    assert mm[0][1] == "cg_x_mag_mm" and mm[0][7] == "cg_rx_mag" and si[0][1] == "cg_x_mag"
    a, b = np.array(si[1:], float), np.array(mm[1:], float)
    scale = np.ones(a.shape[1])
    scale[[1, 3, 5]] = 1e3  # the three translation magnitudes; phases, rotations and forces unchanged
    np.testing.assert_allclose(b, a * scale, rtol=1e-15, atol=0)


@pytest.mark.slow
def test_picture_of_the_sae_file_is_the_picture_of_the_engsim_file(tmp_path):
    """The same physical scene from the same physical viewpoint: ENGSIM's view (10, 10, 3) is SAE's
    (-10, 10, -3); with the camera's up following ``up`` the two stills agree.  Measured on this
    machine: 6 % of the pixels differ by more than 30/255 (floor grid and backdrop shading), against
    19 % for the ENGSIM file seen from another side (10, -10, 3) and 86 % for the still upside down;
    12 % separates them."""
    pytest.importorskip("mujoco")
    imageio = pytest.importorskip("imageio.v2")
    from engsim.io import read_geoeng
    from engsim.render.video import RenderOptions, picture_mode
    shots = []
    for name, view in (("v6-diesel", (10.0, 10.0, 3.0)), ("v6-diesel-sae", (-10.0, 10.0, -3.0))):
        path = tmp_path / f"{name}.png"
        picture_mode(read_input(example_path(name)), 3, path, geometry=read_geoeng(example_path(name, "geometry")),
                     options=RenderOptions(view=view, width=320, height=240))
        shots.append(imageio.imread(path).astype(float))
    differing = (np.abs(shots[0] - shots[1]).max(axis=2) > 30).mean()
    assert differing < 0.12, differing


@pytest.mark.slow
@pytest.mark.parametrize("ratio_line", ["", "static_ratio = 2.0\n"])
def test_verify_passes_in_the_sae_frame(tmp_path, ratio_line):
    """MuJoCo against the analysis with the file's own frame (gravity along +Z for SAE), also with a
    mount that has its own static ratio (the statics check then uses its --ratio for every mount)."""
    pytest.importorskip("mujoco")
    text = example_path("v6-diesel-sae").read_text().replace('name = "mount1"\n', 'name = "mount1"\n' + ratio_line)
    path = tmp_path / "sae.toml"
    path.write_text(text)
    r = subprocess.run([sys.executable, "-m", "engsim", "verify", str(path)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]


def test_static_deflection_sensitivity_follows_up():
    """d(static deflection)/d(mass) is the static deflection per kg (linear in the weight): in the SAE
    file it is ENGSIM's turned by x -> -x, z -> -z, and it equals static / mass in both."""
    from engsim.analysis.sensitivity import sensitivities
    from engsim.parameters import ParameterSet
    r = np.diag([-1.0, 1.0, -1.0])
    out = []
    for name in ("v6-diesel", "v6-diesel-sae"):
        s = read_input(example_path(name))
        sens = sensitivities(s, ParameterSet(s, ["engine.mass"]))
        d = np.asarray(sens.dstatic)[:, 0]
        np.testing.assert_allclose(d, np.asarray(sens.static) / s.body.mass, rtol=1e-9, atol=1e-15)
        out.append(d)
    np.testing.assert_allclose(out[1][:3], r @ out[0][:3], atol=1e-15)
    np.testing.assert_allclose(out[1][3:], r @ out[0][3:], atol=1e-15)


def test_semicolon_csv_with_decimal_commas(tmp_path):
    from engsim.io.spreadsheet import read_mount_table
    p = _table(tmp_path, "name;x;y;z;compression;lateral;fore_aft\nunits;mm;mm;mm;N/mm;N/mm;N/mm\n"
                         "a;1312;-240;462,5;223,667;44,733;44,733\n")
    (row, m), = read_mount_table(p)
    assert row == 3 and [float(v) for v in m["position"]] == [1.312, -0.24, 0.4625]
    assert [float(v) for v in m["rates"]] == [223667.0, 44733.0, 44733.0]


def test_xlsx_without_openpyxl_names_the_extra(tmp_path, monkeypatch):
    from engsim.io.spreadsheet import read_mount_table
    monkeypatch.setitem(sys.modules, "openpyxl", None)  # import openpyxl -> ImportError
    with pytest.raises(InputError, match=r"engsim\[xlsx\]"):
        read_mount_table(TABLES / "v6-diesel-mounts.xlsx")


@pytest.mark.parametrize("name", ["v6-diesel-cradle", "v6-diesel-sae"])
def test_units_mm_report_of_other_examples(name):
    from engsim.report.text import format_text
    sol = solve(read_input(example_path(name)))
    text = format_text(sol, units="mm", normalization="mass")
    import re
    assert not re.search(r"\b(nan|inf)\b", text.lower()) and " COORDINATES (MM)" in text
    if name == "v6-diesel-sae":
        assert "MOUNT AXES (UNIT VECTORS IN THE FILE'S COORDINATES)" in text and "UP = [0, 0, -1]" in text


def test_unknown_sheet_and_json_stays_si(tmp_path, capsys):
    pytest.importorskip("openpyxl")
    from engsim.cli import main
    out = tmp_path / "o.toml"
    assert main(["convert", str(TABLES / "v6-diesel-mounts.xlsx"), "--engine", str(TABLES / "v6-diesel-engine.toml"),
                 "--sheet", "Nope", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "no sheet 'Nope'" in err and "Mounts, Notes" in err and not out.exists()
    assert main(["solve", "--example", "v6-diesel", "--json"]) == 0
    si = capsys.readouterr().out
    assert main(["solve", "--example", "v6-diesel", "--json", "--units", "mm"]) == 0
    assert capsys.readouterr().out == si


def _cradle_parts(tmp_path, *, between=True):
    """The cradle example split into an engine file (its bodies, no mounts) and a CSV of its ten mounts."""
    import re
    s = read_input(example_path("v6-diesel-cradle"))
    text = example_path("v6-diesel-cradle").read_text()
    engine = re.split(r"\n\[\[mounts\]\]", text, maxsplit=1)[0] + "\n"
    (tmp_path / "engine.toml").write_text(engine)
    head = "name,x,y,z,compression,lateral,fore_aft,theta_x,theta_y,theta_z," \
           "viscous_compression,viscous_lateral,viscous_fore_aft," \
           "structural_compression,structural_lateral,structural_fore_aft" + (",base,body" if between else "")
    rows = [head]
    for m in s.mounts:
        cells = [m.name, *map(repr, m.position), *map(repr, m.rates), *map(repr, m.angles_deg),
                 *map(repr, m.viscous), *map(repr, m.structural)]
        if between:  # the default pair left empty, as a user may
            cells += ["" if m.base == "ground" else m.base, "" if m.carried == "engine" else m.carried]
        rows.append(",".join(cells))
    (tmp_path / "mounts.csv").write_text("\n".join(rows) + "\n")
    return s


def test_a_mount_table_with_base_and_body_columns_makes_the_cradle_example(tmp_path):
    from engsim.cli import main
    s = _cradle_parts(tmp_path)
    out = tmp_path / "cradle.toml"
    assert main(["convert", str(tmp_path / "mounts.csv"), "--engine", str(tmp_path / "engine.toml"),
                 "-o", str(out)]) == 0
    t = read_input(out)
    assert [m.between for m in t.mounts] == [m.between for m in s.mounts]
    assert t.mounts == s.mounts and t.bodies == s.bodies
    np.testing.assert_allclose(solve(t).frequencies_hz, solve(s).frequencies_hz, rtol=1e-12)


def test_a_mount_table_for_bodies_needs_base_and_body_and_known_names(tmp_path, capsys):
    from engsim.cli import main
    _cradle_parts(tmp_path, between=False)
    args = ["convert", str(tmp_path / "mounts.csv"), "--engine", str(tmp_path / "engine.toml"),
            "-o", str(tmp_path / "x.toml")]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "engine.toml" in err[0] and "base and body columns" in err[0]
    _cradle_parts(tmp_path)
    csv = (tmp_path / "mounts.csv").read_text().replace(",cradle,", ",cradel,", 1)
    (tmp_path / "mounts.csv").write_text(csv)
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "mounts.csv:2" in err[0] and "unknown body 'cradel'" in err[0]
    assert not (tmp_path / "x.toml").exists()

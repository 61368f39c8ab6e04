"""Dynamic stiffness tables in the storage/damping form an FE deck gives: ``k*(f) = K(f) + i 2 pi f B(f)``.

Expected values: the linear interpolation of each column computed here by hand (the segment and its weight,
not numpy's interp), the constant ends, a constant table against the frequency-independent Kelvin-Voigt axis
(its rate and viscous damping, the issue-5 path), a table sampled from a Maxwell model at its rows against the
model's parameters (fit), and the pinned file rules.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from engsim.analysis import dynamic_stiffness as ds
from engsim.analysis import frf
from engsim.cli import main
from engsim.errors import ModelError
from engsim.examples import example_path
from engsim.io import read_input
from engsim.io.stiffness_table import format_stiffness_table, parse_stiffness_table, read_stiffness_table
from engsim.io.toml_input import format_toml, parse_toml
from engsim.model.system import MaxwellMount, StiffnessTable

#: The pinned agreement between rows (the issue: 1e-12); both sides are a few operations of round-off apart.
BETWEEN_ROWS = 1e-12
#: Parameter recovery of a fit to exact data (the issue-12 fit tolerance).
FIT_RTOL = 1e-6

ROWS_F = [1.0, 5.0, 12.0, 30.0, 60.0]
ROWS_K = [200e3, 215e3, 240e3, 236e3, 260e3]
ROWS_B = [2600.0, 1900.0, 700.0, 350.0, 420.0]
CSV = "# an FE deck's bushing\nfrequency_hz,storage_n_per_m,damping_n_s_per_m\n" + "".join(
    f"{f},{k},{b}\n" for f, k, b in zip(ROWS_F, ROWS_K, ROWS_B))


def _by_hand(f, xs, ys):
    """Linear interpolation of (xs, ys) at f, constant beyond the ends, by its segment and weight."""
    if f <= xs[0]:
        return ys[0]
    if f >= xs[-1]:
        return ys[-1]
    i = max(j for j in range(len(xs) - 1) if xs[j] <= f)
    t = (f - xs[i]) / (xs[i + 1] - xs[i])
    return ys[i] + t * (ys[i + 1] - ys[i])


def _expected(f):
    return np.array([_by_hand(x, ROWS_F, ROWS_K) + 1j * 2 * math.pi * x * _by_hand(x, ROWS_F, ROWS_B)
                     for x in np.atleast_1d(f)])


def test_between_rows_k_is_k_plus_i_w_b_each_linear():
    t = parse_stiffness_table(CSV, path="deck.csv")
    assert t.form == "storage" and t.columns == ("frequency_hz", "storage_n_per_m", "damping_n_s_per_m")
    f = np.linspace(1.0, 60.0, 2001)
    got = t.complex_stiffness(f)
    assert np.max(np.abs(got - _expected(f)) / np.abs(_expected(f))) <= BETWEEN_ROWS
    # the magnitude and loss angle the reports show are those of K + i w B
    np.testing.assert_allclose(t.magnitude(f), np.abs(_expected(f)), rtol=BETWEEN_ROWS)
    np.testing.assert_allclose(t.loss_angle(f), np.degrees(np.angle(_expected(f))), rtol=BETWEEN_ROWS)


def test_beyond_the_ends_k_and_b_are_constant():
    t = parse_stiffness_table(CSV)
    for f in (0.0, 0.3, 0.999):  # below: K(f) = K_0 and B(f) = B_0, so k* = K_0 + i w B_0 (the loss grows with w)
        assert complex(t.complex_stiffness(f)) == pytest.approx(ROWS_K[0] + 2j * math.pi * f * ROWS_B[0], rel=1e-15)
    for f in (60.0, 75.0, 500.0):
        assert complex(t.complex_stiffness(f)) == pytest.approx(ROWS_K[-1] + 2j * math.pi * f * ROWS_B[-1], rel=1e-15)
    assert t.static_stiffness() == ROWS_K[0]


@pytest.mark.parametrize("seed", range(5))
def test_property_random_tables_between_rows(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 12))
    f = np.cumsum(rng.uniform(0.1, 20.0, n))
    k, b = rng.uniform(0, 1e6, n), rng.uniform(0, 1e4, n)
    t = StiffnessTable(f, storage_n_per_m=k, damping_n_s_per_m=b)
    q = rng.uniform(0, f[-1] * 1.3, 300)
    want = np.array([_by_hand(x, list(f), list(k)) + 2j * math.pi * x * _by_hand(x, list(f), list(b)) for x in q])
    scale = np.maximum(np.abs(want), 1e-300)
    # relative to the larger of |k*| and the columns' scale: K or B may be 0 at a row
    assert np.max(np.abs(t.complex_stiffness(q) - want) / np.maximum(scale, 1e-12 * k.max())) <= BETWEEN_ROWS


def test_a_constant_table_is_the_kelvin_voigt_axis():
    # K and B constant: k*(f) = K + i w B, the frequency-independent rate K with viscous damping B (issue 5)
    v6 = read_input(example_path("v6-diesel"))
    m = v6.mounts[2]
    k, b = m.rates[0], 900.0
    ref_mount = dataclasses.replace(m, viscous=(b,) + m.viscous[1:], structural=(0.0,) + m.structural[1:])
    ref = dataclasses.replace(v6, mounts=v6.mounts[:2] + (ref_mount,) + v6.mounts[3:])
    table = StiffnessTable([1.0, 100.0], storage_n_per_m=[k, k], damping_n_s_per_m=[b, b])
    dyn_mount = dataclasses.replace(ref_mount, viscous=(0.0,) + m.viscous[1:], dynamic=(table, None, None))
    dyn = dataclasses.replace(v6, mounts=v6.mounts[:2] + (dyn_mount,) + v6.mounts[3:])
    f = np.linspace(0.5, 40, 80)
    exc = frf.parse_excitation("force:z@mount3", v6)
    a, c = frf.frequency_response(ref, exc, f), frf.frequency_response(dyn, exc, f)
    # two assemblies of one linear model: round-off apart (the constant |k*| table test's 1e-12)
    assert np.abs(c.cg - a.cg).max() < 1e-12 * np.abs(a.cg).max()
    assert np.abs(c.mount_forces - a.mount_forces).max() < 1e-12 * np.abs(a.mount_forces).max()


def test_csv_and_toml_round_trip_exactly(tmp_path):
    t = parse_stiffness_table(CSV, path="deck.csv")
    back = parse_stiffness_table(format_stiffness_table(t, comment="written"))
    assert back == t and back.form == "storage"
    # in a TOML file: the CSV by name and the same columns inline (SI) read to the same model; the writer's
    # inline table reads back in both unit systems
    v6 = format_toml(read_input(example_path("v6-diesel")))
    (tmp_path / "deck.csv").write_text(CSV)
    block_file = '[mounts.dynamic.compression]\ntable = "deck.csv"\n'
    block_inline = ("[mounts.dynamic.compression]\n" + f"frequency_hz = {ROWS_F}\nstorage_n_per_m = {ROWS_K}\n"
                    f"damping_n_s_per_m = {ROWS_B}\n")
    systems = []
    for name, block in (("file", block_file), ("inline", block_inline)):
        p = tmp_path / f"{name}.toml"
        p.write_text(_with_block(v6, block))
        systems.append(read_input(p))
    assert systems[0].mounts[0].dynamic[0] == systems[1].mounts[0].dynamic[0] == t
    for units in ("SI", "mm"):
        text = format_toml(systems[0], units=units)
        assert "storage_n_per_m = " in text and "loss_angle_deg" not in text
        assert parse_toml(text) == systems[0]
    out = tmp_path / "converted.toml"  # engsim convert: the same model
    r = subprocess.run([sys.executable, "-m", "engsim", "convert", str(tmp_path / "file.toml"), "-o", str(out),
                        "--units", "mm"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert read_input(out) == systems[0]


def _with_block(v6_text, block):
    first = v6_text.index("[[mounts]]")
    second = v6_text.index("[[mounts]]", first + 1)
    mount = v6_text[first:second].rstrip("\n")
    for key in ("viscous", "structural"):  # the modelled axis holds the whole complex stiffness
        i = mount.index(f"{key} = [")
        j = mount.index(",", i)
        mount = mount[:i] + f"{key} = [0.0" + mount[j:]
    return v6_text[:first] + mount + "\n" + block + "\n" + v6_text[second:]


def test_dynamic_stiffness_command_on_a_storage_table(tmp_path, capsys):
    (tmp_path / "deck.csv").write_text(CSV)
    p = tmp_path / "in.toml"
    p.write_text(_with_block(format_toml(read_input(example_path("v6-diesel"))),
                             '[mounts.dynamic.compression]\ntable = "deck.csv"\n'))
    assert main(["dynamic-stiffness", str(p), "--mount", "mount1", "--fmin", "0.5", "--fmax", "80", "--n", "60",
                 "--json", "--csv", str(tmp_path / "curve.csv")]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["model"]["form"] == "storage" and d["model"]["storage_n_per_m"] == ROWS_K
    want = _expected(d["frequencies_hz"])
    np.testing.assert_allclose(d["storage_n_per_m"], want.real, rtol=BETWEEN_ROWS)
    np.testing.assert_allclose(d["loss_n_per_m"], want.imag, rtol=BETWEEN_ROWS)
    assert main(["dynamic-stiffness", str(p), "--mount", "mount1", "--n", "20", "-o", str(tmp_path / "c.png")]) == 0
    assert "table of 5 rows, storage and damping" in capsys.readouterr().out
    assert (tmp_path / "c.png").stat().st_size > 0


def test_fit_mount_on_a_storage_table_recovers_the_generating_model(tmp_path, capsys):
    model = MaxwellMount(k0=160e3, k1=60e3, c1=400.0)
    f = np.geomspace(0.5, 80, 20)
    k = model.complex_stiffness(f)
    csv = tmp_path / "deck.csv"
    csv.write_text("frequency_hz,storage_n_per_m,damping_n_s_per_m\n"
                   + "".join(f"{float(a)!r},{float(z.real)!r},{float(z.imag / (2 * math.pi * a))!r}\n"
                             for a, z in zip(f, k)))
    assert main(["fit-mount", str(csv), "--model", "maxwell", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose([out["model"][p] for p in model.PARAMS], model.params, rtol=FIT_RTOL)
    assert out["rows"] == 20
    # verify's fit of a tabled axis (fit_tables) takes the same k*(f): the time-domain model is the generator
    s = read_input(example_path("v6-diesel"))
    ms = list(s.mounts)
    ms[0] = dataclasses.replace(ms[0], viscous=(0.0,) + ms[0].viscous[1:], structural=(0.0,) + ms[0].structural[1:],
                                dynamic=(read_stiffness_table(csv), None, None))
    fitted, fits = ds.fit_tables(dataclasses.replace(s, mounts=tuple(ms)), "maxwell")
    np.testing.assert_allclose(fitted.mounts[0].dynamic[0].params, model.params, rtol=FIT_RTOL)


_GOOD = "frequency_hz,storage_n_per_m,damping_n_s_per_m\n1,100000,500\n10,150000,400\n30,180000,300\n"


@pytest.mark.parametrize("text, where", [
    (_GOOD.replace("150000", "-150000"), "row 2, column storage_n_per_m"),
    (_GOOD.replace(",300\n", ",-3\n"), "row 3, column damping_n_s_per_m"),
    (_GOOD.replace("10,150000", "0.5,150000"), "row 2, column frequency_hz"),
    (_GOOD.replace("10,150000", "1,150000"), "row 2, column frequency_hz"),
    (_GOOD.replace("damping_n_s_per_m", "damping_n_per_m"), "header"),
    (_GOOD.replace("frequency_hz,storage_n_per_m", "frequency_hz,stiffness_n_per_m"), "header"),
    (_GOOD.replace("30,180000,300", "30,180000"), "row 3"),
])
def test_bad_storage_tables_exit_2_one_line(tmp_path, capsys, text, where):
    (tmp_path / "t.csv").write_text(text)
    assert main(["fit-mount", str(tmp_path / "t.csv"), "--model", "maxwell"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "t.csv:" in err and where in err and "Traceback" not in err
    # the same table named by a TOML file: the CSV's line
    p = tmp_path / "in.toml"
    p.write_text(_with_block(format_toml(read_input(example_path("v6-diesel"))),
                             '[mounts.dynamic.compression]\ntable = "t.csv"\n'))
    assert main(["frf", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "t.csv:" in err and where in err


@pytest.mark.parametrize("block, needle", [
    ("frequency_hz = [1, 10]\nstorage_n_per_m = [1e5, -1]\ndamping_n_s_per_m = [5, 5]", "storage_n_per_m[1]"),
    ("frequency_hz = [1, 10]\nstorage_n_per_m = [1e5, 1e5]\ndamping_n_s_per_m = [5, -5]", "damping_n_s_per_m[1]"),
    ("frequency_hz = [10, 1]\nstorage_n_per_m = [1e5, 1e5]\ndamping_n_s_per_m = [5, 5]", "frequency_hz[1]"),
    ("frequency_hz = [1, 10]\nstorage_n_per_m = [1e5, 1e5]", "missing key 'damping_n_s_per_m'"),
    ("frequency_hz = [1, 10]\nstorage_n_per_m = [1e5, 1e5]\nloss_angle_deg = [5, 5]", "unknown key 'loss_angle_deg'"),
])
def test_bad_inline_storage_tables_exit_2_one_line(tmp_path, capsys, block, needle):
    p = tmp_path / "in.toml"
    p.write_text(_with_block(format_toml(read_input(example_path("v6-diesel"))),
                             "[mounts.dynamic.compression]\n" + block + "\n"))
    assert main(["frf", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "in.toml:" in err and needle in err and "Traceback" not in err


def test_model_rules():
    with pytest.raises(ModelError, match="one pair of columns"):
        StiffnessTable([1, 2], [1, 1], [1, 1], storage_n_per_m=[1, 1], damping_n_s_per_m=[1, 1])
    with pytest.raises(ModelError, match="missing column damping_n_s_per_m"):
        StiffnessTable([1, 2], storage_n_per_m=[1, 1])
    with pytest.raises(ModelError, match="negative damping"):
        StiffnessTable([1, 2], storage_n_per_m=[1, 1], damping_n_s_per_m=[1, -1])
    # the magnitude form is unchanged: positional, as before
    t = StiffnessTable([2.0, 10.0], [100e3, 180e3], [4.0, 12.0])
    assert t.form == "magnitude" and t.storage_n_per_m is None

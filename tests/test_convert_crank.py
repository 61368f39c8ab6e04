"""Loose ends of the input files: ``engsim convert`` keeps a [crank_train] in TOML (its lengths in the output's
units, its pressure tables found from the output's folder) and warns that the legacy format drops it; the
legacy refusal's hint in library terms; the written header and the examples point at the input page; the
top-level ``format`` key is unknown; the ratio messages say the range in words; the guided run's frequency
response states the gravity."""

from __future__ import annotations

import dataclasses
import io
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

import engsim
from engsim.cli import main
from engsim.errors import InputError, ModelError
from engsim.examples import example_path
from engsim.io.crank_train import read_crank_train
from engsim.workflows.inputs import read_input

ROOT = Path(__file__).resolve().parents[1]
#: A length written in mm and read back is the decimal shift of the shortest repr: the doubles agree to a
#: few ulp, and the excitation (a smooth function of them) to 1e-12 of its largest order.
RTOL = 1e-12


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _excitation(path):
    system = read_input(path)
    ct = read_crank_train(path, system)
    assert ct is not None
    exc = engsim.excitation(system, ct, 2000.0)
    return np.array([ol.load for ol in exc.orders]), ct


@pytest.mark.parametrize("units", ["SI", "mm"])
def test_convert_to_toml_keeps_the_crank_train(tmp_path, capsys, units):
    out = tmp_path / "elsewhere" / "deeper" / "i4.toml"
    out.parent.mkdir(parents=True)
    code, _, err = _run(capsys, "convert", "--example", "i4-lanchester", "-o", str(out), "--units", units)
    assert code == 0, err
    text = out.read_text()
    assert "[crank_train]" in text and text.count("[[crank_train.balance_shafts]]") == 2
    # the pressure tables are named relative to the output and exist there
    for rel in re.findall(r'pressure = "([^"]+)"', text):
        assert not Path(rel).is_absolute() and (out.parent / rel).is_file()
    want, ct_in = _excitation(example_path("i4-lanchester"))
    got, ct_out = _excitation(out)
    np.testing.assert_allclose(got, want, rtol=0, atol=RTOL * np.abs(want).max())
    assert ct_out.stroke == pytest.approx(ct_in.stroke, rel=1e-15)
    assert ct_out.rotating_inertia == pytest.approx(ct_in.rotating_inertia, rel=1e-15)
    if units == "mm":
        assert re.search(r"^stroke = 86(\.0)?$", text, re.M)  # 0.086 m written in mm


def test_convert_to_legacy_warns_once_that_the_crank_train_is_dropped(tmp_path, capsys):
    out = tmp_path / "v6.dat"
    code, _, err = _run(capsys, "convert", "--example", "v6-diesel-crank", "-o", str(out))
    assert code == 0, err
    warnings = [line for line in err.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and "crank train" in warnings[0] and "not kept" in warnings[0]
    # the rest round-trips (the legacy format keeps no title)
    assert read_input(out) == dataclasses.replace(read_input(example_path("v6-diesel-crank")), title="v6.dat")


def test_convert_without_a_crank_train_writes_none(tmp_path, capsys):
    out = tmp_path / "v6.toml"
    code, _, err = _run(capsys, "convert", "--example", "v6-diesel", "-o", str(out))
    assert code == 0 and "warning" not in err
    assert "crank_train" not in out.read_text()


def test_legacy_refusal_names_the_python_call_and_the_cli_its_option(tmp_path, capsys):
    from engsim.io.legacy import check_legacy
    system = read_input(example_path("i4-lanchester"))  # gravity 9.81: not the legacy format's 9.8
    with pytest.raises(ModelError) as info:
        check_legacy(system)
    text = str(info.value)
    assert "engsim.write_input(system, 'OUT.toml')" in text and "--" not in text and "engsim convert" not in text
    code, _, err = _run(capsys, "convert", "--example", "i4-lanchester", "-o", str(tmp_path / "a.dat"))
    assert code == 2 and "write it as TOML instead (-o OUT.toml)" in err and "write_input" not in err
    assert len(err.strip().splitlines()) == 1


def _page_headings(page: Path) -> set:
    return {line.lstrip("#").strip() for line in page.read_text().splitlines() if line.startswith("#")}


def test_written_header_and_examples_point_at_pages_that_exist(tmp_path):
    from engsim.io.toml_input import format_toml
    headers = [format_toml(read_input(example_path("v6-diesel"))).splitlines()[0]]
    headers += [p.read_text().splitlines()[0] for p in (ROOT / "engsim" / "examples").glob("*/*.toml")]
    for line in headers:
        assert "README" not in line, line
        for page, title in re.findall(r'(docs/[\w-]+\.md), "([^"]+)"', line):
            assert title in _page_headings(ROOT / page), (line, page, title)
    assert 'docs/input.md, "Input files and conventions"' in headers[0]


def test_top_level_format_key_is_unknown(tmp_path):
    text = example_path("v6-diesel-loaded").read_text()
    path = tmp_path / "with-format.toml"
    path.write_text('format = "engsim-1"\n' + text)
    with pytest.raises(InputError) as info:
        read_input(path)
    assert info.value.line == 1 and "format" in str(info.value)


@pytest.mark.parametrize("command", ["solve", "static"])
def test_ratio_message_says_the_range_in_words(capsys, command):
    example = "v6-diesel" if command == "solve" else "v6-diesel-loaded"
    code, _, err = _run(capsys, command, "--example", example, "--ratio", "1e-308")
    assert code == 2 and "1 to 3 for real mounts" in err
    assert "RATIO_MIN" not in err and "engsim.io.limits" not in err


def test_guided_ratio_message_and_frequency_response_gravity(tmp_path, monkeypatch):
    from engsim import interactive
    shutil.copy(example_path("v6-diesel", "input"), tmp_path / "INPUT.2")
    shutil.copy(example_path("v6-diesel", "geometry"), tmp_path / "GEOENG")
    monkeypatch.chdir(tmp_path)
    answers = ["N", "1", "1.4", "LD", "FR", "torque:y", "1 30", "viscous", "fr.svg", "QU"]
    out = io.StringIO()
    code = interactive.run("INPUT.2", stdin=io.StringIO("".join(a + "\n" for a in answers)), stdout=out)
    text = out.getvalue()
    assert code == 0
    frf_part = text[text.index("FREQUENCY RESPONSE:"):]
    assert re.search(r"GRAVITY \(M/S\^2\)\s+9\.8\b", frf_part)  # the legacy file's 9.8
    answers = ["N", "1", "0", "1.4", "LD", "QU"]
    out = io.StringIO()
    interactive.run("INPUT.2", stdin=io.StringIO("".join(a + "\n" for a in answers)), stdout=out)
    assert "1 to 3 for real mounts" in out.getvalue() and "RATIO_MIN" not in out.getvalue()


def test_guided_run_says_the_toml_hint_its_way(tmp_path, monkeypatch):
    from engsim import interactive
    monkeypatch.chdir(tmp_path)
    answers = ["N", "1", "1.4", "LD", "IN", "x.dat", "QU"]
    out = io.StringIO()
    interactive.run(str(example_path("i4-lanchester")), stdin=io.StringIO("".join(a + "\n" for a in answers)),
                    stdout=out)
    text = out.getvalue()
    assert "write it as TOML instead (a *.toml name)" in text and "write_input" not in text
    assert not (tmp_path / "x.dat").exists()

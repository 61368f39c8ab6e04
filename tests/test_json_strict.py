"""Every command's --json output is RFC 8259 JSON: no NaN, no Infinity (strict parsers in users' pipelines
reject the whole document), and the one writer (engsim.report.jsonout) writes a value that does not exist as
null with its reason beside it."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from engsim import example_path
from engsim.cli import main
from engsim.report.jsonout import NULL_REASON_SUFFIX, strict, to_json

EX = str(example_path("v6-diesel"))


def _refuse(constant):
    raise AssertionError(f"not JSON: {constant}")


def _strict_json(text):
    return json.loads(text, parse_constant=_refuse)


#: One run of each command that has --json (the bundled examples; the shortest options that reach the output).
COMMANDS = {
    "solve": ["solve", "--example", "v6-diesel", "--json"],
    "static": ["static", "--example", "v6-diesel-loaded", "--json"],
    "verify": ["verify", "--example", "v6-diesel", "--json"],
    "verify --case": ["verify", "--example", "v6-diesel-loaded", "--case", "wot-first-gear", "--json"],
    "frf": ["frf", "--example", "v6-diesel", "--fmin", "2", "--fmax", "30", "--json"],
    "dynamic-stiffness": ["dynamic-stiffness", "--example", "v6-diesel-hydro", "--mount", "mount1", "--json"],
    "fit-mount": ["fit-mount", str(example_path("v6-diesel-hydro").parent / "mount2-compression.csv"),
                  "--model", "hydraulic", "--json"],
    "sensitivity": ["sensitivity", "--example", "v6-diesel", "--json"],
    "optimize": ["optimize", "--example", "v6-diesel", "--design", str(example_path("v6-diesel").parent / "design.toml"),
                 "-o", "{tmp}/opt.toml", "--json"],
    "transient": ["transient", "--example", "v6-diesel-loaded", "--event",
                  str(example_path("v6-diesel-loaded").parent / "tip-in.toml"), "-o", "{tmp}/tip-in", "--json"],
    "calibrate": ["calibrate", "--example", "v6-diesel", "--measured",
                  str(example_path("v6-diesel").parent / "measured.toml"), "-o", "{tmp}/cal.toml", "--json"],
}


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_json_output_is_strict_json(name, capsys, tmp_path):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in COMMANDS[name]]
    code = main(argv)
    out = capsys.readouterr().out
    assert code == 0, (name, code)
    doc = _strict_json(out)
    assert isinstance(doc, dict) and doc


def test_the_symmetric_block_that_wrote_infinity_is_strict_now(capsys, tmp_path):
    """A symmetric layout's statics once had a zero rotation as a denominator ("rotation_rel_error": Infinity)."""
    text = "\n".join([
        'title = "symmetric block"', 'units = "SI"', "gravity = 9.81", "static_ratio = 1.0",
        "[engine]", "mass = 100.0", "cg = [0.0, 0.0, 0.0]",
        "inertia = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]"]
        + sum((["[[mounts]]", f'name = "m{i}"', f"position = [{x}, {y}, 0.0]", "rates = [1e5, 1e4, 1e4]",
                "axes = { compression = [0, 0, 1], lateral = [0, 1, 0] }"]
               for i, (x, y) in enumerate([(0.2, 0.2), (-0.2, 0.2), (0.2, -0.2), (-0.2, -0.2)], 1)), []))
    path = tmp_path / "block.toml"
    path.write_text(text + "\n")
    assert main(["verify", str(path), "--json"]) == 0
    captured = capsys.readouterr()
    doc = _strict_json(captured.out)
    assert doc["passed"] is True and doc["clusters"] == [[1, 2], [5, 6]]
    assert doc["static"]["mount_ratios"] == [1.0] * 4  # the file's static_ratio, not 1.4
    assert "RuntimeWarning" not in captured.err and "divide" not in captured.err


def test_the_writer_puts_null_and_a_reason_for_what_does_not_exist():
    doc = {"a": float("nan"), "b": [1.0, float("inf")], "c": {"d": -math.inf, "e": np.float64(2.5)},
           "f": np.array([1.0, np.nan]), "g": np.float64("nan")}
    out = _strict_json(to_json(doc))
    assert out == {"a": None, f"a{NULL_REASON_SUFFIX}": "not a number", "b": [1.0, None],
                   "c": {"d": None, f"d{NULL_REASON_SUFFIX}": "-infinite", "e": 2.5}, "f": [1.0, None],
                   "g": None, f"g{NULL_REASON_SUFFIX}": "not a number"}
    assert strict({"x": 1, "y": "text", "z": None, "t": True}) == {"x": 1, "y": "text", "z": None, "t": True}

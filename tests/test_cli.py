"""The command line, end to end (in-process for speed, one real subprocess)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from engsim.cli import main

ROOT = Path(__file__).resolve().parents[1]
REF = ROOT / "engsim" / "examples" / "v6-diesel" / "INPUT.2"


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_solve_text_report(capsys, expected):
    code, out, err = run(capsys, "solve", "--example", "v6-diesel")
    assert code == 0 and err == ""
    assert "NATURAL FREQUENCIES (CYCLES/SEC)" in out
    assert " ".join(f"{f:.2f}" for f in expected["natural_frequencies_hz"]) in " ".join(out.split())
    assert "0.034135   -0.023090   -0.182742" in out
    assert "MODE 6  mount4        -0.07    0.98    0.17      1.00" in out


def test_solve_json_keys_and_shapes(capsys, expected):
    code, out, _ = run(capsys, "solve", str(REF), "--json")
    assert code == 0
    d = json.loads(out)
    assert np.shape(d["frequencies_hz"]) == (6,) and d["frequencies_hz"] == sorted(d["frequencies_hz"])
    assert np.shape(d["mode_shapes"]) == (6, 6) and np.shape(d["mass_matrix"]) == (6, 6)
    assert np.shape(d["stiffness_matrix"]) == (6, 6) and np.shape(d["kinetic_energy_percent"]) == (6, 6)
    assert d["static_deflection"]["ratio"] == 1.4
    assert np.shape(d["static_deflection"]["cg"]) == (6,) and np.shape(d["static_deflection"]["mounts"]) == (4, 3)
    assert np.shape(d["elastic_center"]["point"]) == (3,) and np.shape(d["elastic_center"]["axes"]) == (3, 3)
    assert np.linalg.norm(d["torque_roll_axis"]["direction"]) == pytest.approx(1, abs=1e-12)
    assert np.shape(d["mount_forces"]) == (6, 4, 4)
    # one entry per mode: the transpose of the printout's columns, largest DOF +1
    np.testing.assert_allclose(np.array(d["mode_shapes"]).T, expected["mode_shapes_largest_dof_columns_are_modes"],
                               atol=5e-4 + 1e-9)
    assert max(np.max(np.abs(s)) for s in d["mode_shapes"]) == 1.0


def test_solve_options(capsys):
    _, out, _ = run(capsys, "solve", "--example", "v6-diesel", "--json", "--ratio", "2.8",
                    "--normalization", "mass", "--crank-axis", "x")
    d = json.loads(out)
    _, out1, _ = run(capsys, "solve", "--example", "v6-diesel", "--json")
    d1 = json.loads(out1)
    np.testing.assert_allclose(d["static_deflection"]["cg"], 2 * np.array(d1["static_deflection"]["cg"]), rtol=1e-12)
    v = np.array(d["mode_shapes_normalized"]).T
    np.testing.assert_allclose(v.T @ np.array(d["mass_matrix"]) @ v, np.eye(6), atol=1e-10)
    assert d["torque_roll_axis"]["torque_axis"] == [1.0, 0.0, 0.0]


def test_convert_round_trip_via_cli(capsys, tmp_path):
    toml = tmp_path / "e.toml"
    legacy = tmp_path / "E.2"
    assert run(capsys, "convert", str(REF), "-o", str(toml), "--units", "mm")[0] == 0
    assert run(capsys, "convert", str(toml), "-o", str(legacy))[0] == 0
    _, a, _ = run(capsys, "solve", str(REF), "--json")
    _, b, _ = run(capsys, "solve", str(legacy), "--json")
    np.testing.assert_allclose(json.loads(a)["frequencies_hz"], json.loads(b)["frequencies_hz"], rtol=1e-13)


@pytest.mark.parametrize("argv, pattern", [
    (["solve", "nonexistent.2"], "nonexistent.2: cannot read file"),
    (["solve"], "no input"),
    (["solve", "--example", "v8"], "unknown example"),
    (["solve", "--example", "v6-diesel", "--ratio", "0"], "--ratio must be positive"),
    (["solve", "--example", "v6-diesel", "--crank-axis", "q"], "--crank-axis"),
    (["solve", "--bogus"], "unrecognized arguments"),
])
def test_usage_errors_exit_2_one_line(capsys, argv, pattern):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and pattern in err and "Traceback" not in err


def test_bad_input_leaves_no_output_file(capsys, tmp_path):
    bad = tmp_path / "BAD.2"
    bad.write_text(REF.read_text().replace("217167. 434334.", "217167. abc"))
    out = tmp_path / "out.toml"
    code, _, err = run(capsys, "convert", str(bad), "-o", str(out))
    assert code == 2 and f"{bad}:17: mount 3 lateral rate" in err
    assert not out.exists() and list(tmp_path.iterdir()) == [bad]


def test_warning_goes_to_stderr(capsys, tmp_path):
    tilted = tmp_path / "T.2"
    tilted.write_text(REF.read_text().replace("17.87 73.91 82.43", "19.87 71.91 82.43"))
    code, out, err = run(capsys, "solve", str(tilted), "--json")
    assert code == 0 and json.loads(out)
    assert err.startswith("warning:") and "principal inertia axes" in err


def test_console_script_subprocess(tmp_path):
    exe = Path(sys.executable).with_name("engsim")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "engsim"]
    res = subprocess.run(cmd + ["solve", "--example", "v6-diesel", "--json"], capture_output=True, text=True,
                         cwd=tmp_path, env={**os.environ}, timeout=120)
    assert res.returncode == 0, res.stderr
    assert len(json.loads(res.stdout)["frequencies_hz"]) == 6
    res = subprocess.run(cmd + ["solve", str(tmp_path / "missing")], capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 2 and res.stderr.count("\n") == 1


def test_a_check_that_could_not_be_completed_exits_1_and_bad_usage_2(capsys, monkeypatch):
    """Exit codes mean one thing: 1 for a check that failed or could not be completed (a SimulationError:
    a diverged run, ...), 2 for bad input or usage only."""
    from engsim.errors import SimulationError
    from engsim.sim import verify as verify_mod

    def diverging(*args, **kwargs):
        raise SimulationError("the MuJoCo simulation diverged (NaN or automatic reset) in 1 of 7 runs")

    monkeypatch.setattr(verify_mod, "verify", diverging)
    code, out, err = run(capsys, "verify", "--example", "v6-diesel")
    assert code == 1 and out == "" and err.count("\n") == 1
    assert err.startswith("error: verify could not be completed: the MuJoCo simulation diverged")
    code, out, err = run(capsys, "verify", "--example", "v6-diesel", "--rtol", "0")
    assert code == 2 and "--rtol must be positive" in err


def test_solve_names_its_output_file_and_shows_its_stages_when_slow(capsys, tmp_path, monkeypatch):
    from engsim.cli.progress import Progress
    out = tmp_path / "report.txt"
    code, stdout, err = run(capsys, "solve", str(REF), "-o", str(out))
    assert code == 0 and stdout == "" and err.strip() == f"wrote {out}"  # quick: no progress, the file named
    assert "NATURAL FREQUENCIES" in out.read_text().upper()
    monkeypatch.setattr(Progress, "DELAY_S", 0.0)  # as a file of many thousand mounts would be
    code, _, err = run(capsys, "solve", str(REF), "--json", "-o", str(tmp_path / "r.json"))
    lines = err.strip().splitlines()
    assert code == 0 and [ln.split(" (")[0] for ln in lines[:-1]] == ["solve: 1/3 solving", "solve: 2/3 the report",
                                                                      "solve: 3/3 done"]
    assert lines[-1] == f"wrote {tmp_path / 'r.json'}" and "\r" not in err


def test_frf_names_every_file_and_options_are_not_abbreviated(capsys, tmp_path):
    """frf's plot, plot folder and CSV are named on stderr; an abbreviated option (--plot for --plots, which
    once made a folder called f.png) is an unknown option: exit 2, one line, nothing written."""
    code, _, err = run(capsys, "frf", str(REF), "-o", str(tmp_path / "f.png"), "--csv", str(tmp_path / "f.csv"))
    assert code == 0 and err.strip().splitlines()[-1] == f"wrote 2 files in {tmp_path}/: f.png, f.csv"
    code, _, err = run(capsys, "frf", str(REF), "--plot", str(tmp_path / "g.png"))
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--plot" in err
    assert not (tmp_path / "g.png").exists()


@pytest.mark.parametrize("exc, code, text", [(MemoryError, 1, "solve could not be completed: it ran out of memory"),
                                             (KeyboardInterrupt, 130, "solve interrupted")])
def test_out_of_memory_and_ctrl_c_are_one_line_not_a_traceback(capsys, monkeypatch, exc, code, text):
    from engsim.cli import solve

    def boom(args):
        raise exc()

    monkeypatch.setattr(solve, "run", boom)  # the parser is built at each call and binds the module's run
    got, _, err = run(capsys, "solve", str(REF))
    assert got == code and err.strip() == f"error: {text}" + (
        "; ask for less (a smaller study, frequency count, population or run), or use a larger machine"
        if exc is MemoryError else "")

"""The rough edges a newcomer met in the studies' commands: a gimbal-locked mount's angle variables,
calibrate's headline, optimize's progress, the sensitivity table's header, the axes picture's labels, a
full disk during a batch, a second batch into a folder of results, and the docstrings griffe reads.

Expected numbers come from engsim.solve by central differences (the gimbal lock, the calibration's
data Jacobian), from counting (cases, lines, measured frequencies) or from the pinned wording."""

from __future__ import annotations

import dataclasses
import errno
import json
import logging
import re
import warnings

import numpy as np
import pytest

import engsim
from engsim.cli import main
from engsim.errors import InputError, InputWarning, OptionError
from engsim.io import write_toml
from engsim.parameters import ParameterSet

#: Central differences of the frequencies by an angle (step 1e-3 degree): truncation ~h^2 f''' ~ 1e-9 Hz/deg
#: relative to derivatives ~1e-3..1e-2 Hz/deg, round-off ~1e-16 * 10 Hz / 1e-3 deg ~ 1e-12: 1e-6 relative is
#: far above both and far below the difference between two unrelated angles' derivatives.
FD_RTOL = 1e-6
#: The analytic derivatives against those differences: the differences' ~1e-9 relative error, with room.
FD_CHECK_RTOL = 1e-5
#: A label's anchor and its axis end's projected point: the same projection of the same point, so only
#: floating-point round-off separates them; "within a few pixels" is the requirement.
LABEL_PX = 2.0


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def with_mount1(system, *, angles, rates=(223667.0, 44733.0, 90000.0)):
    """The bundled V-6 with mount1 at ``angles`` (lateral and fore/aft rates made unequal, so that turning
    the mount about its compression axis changes the stiffness: the derivatives are not all zero)."""
    mounts = list(system.mounts)
    mounts[0] = dataclasses.replace(mounts[0], angles_deg=tuple(float(a) for a in angles), rates=rates)
    return dataclasses.replace(system, mounts=tuple(mounts))


def frequency_derivative(system, axis, *, h=1e-3):
    """d f / d angles_deg[axis] of mount1 by a central difference of engsim.solve."""
    a = np.array(system.mounts[0].angles_deg, float)
    e = np.zeros(3)
    e[axis] = h
    plus = engsim.solve(with_mount1(system, angles=a + e, rates=system.mounts[0].rates)).frequencies_hz
    minus = engsim.solve(with_mount1(system, angles=a - e, rates=system.mounts[0].rates)).frequencies_hz
    return (plus - minus) / (2 * h)


def gimbal_warnings(caught):
    return [w for w in caught if issubclass(w.category, InputWarning) and "same axis" in str(w.message)]


# ----------------------------------------------------------------------------- 1. the gimbal lock


def test_a_vertical_mount_by_angles_is_a_gimbal_lock_and_warns(v6):
    vertical = with_mount1(v6, angles=(0, -90, 0))
    # independently: at 90 degrees about y the x and z angles turn the mount about one axis, so the
    # frequencies' derivatives by the two are identical (and not zero: the test is not vacuous)
    dx, dz = frequency_derivative(vertical, 0), frequency_derivative(vertical, 2)
    assert np.max(np.abs(dx)) > 1e-4
    np.testing.assert_allclose(dx, dz, rtol=FD_RTOL, atol=FD_RTOL * np.max(np.abs(dx)))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sens = engsim.sensitivities(vertical, ParameterSet(vertical, ["mount1.angles_deg"]))
    found = gimbal_warnings(caught)
    assert len(found) == 1
    text = str(found[0].message)
    assert "mount1.angles_deg.x" in text and "mount1.angles_deg.z" in text and "mount1.angles_deg.y" not in text
    # the analytic sensitivities say the same as the differences
    names = list(sens.names)
    d = np.asarray(sens.dfrequency)
    np.testing.assert_allclose(d[:, names.index("mount1.angles_deg.x")], dx, rtol=FD_CHECK_RTOL,
                               atol=FD_CHECK_RTOL * np.max(np.abs(dx)))
    np.testing.assert_allclose(d[:, names.index("mount1.angles_deg.z")], dz, rtol=FD_CHECK_RTOL,
                               atol=FD_CHECK_RTOL * np.max(np.abs(dx)))


@pytest.mark.parametrize("angles", [(0, -45, 0), (10, -45, 20), (0, -89.9, 0), (30, 60, -15)])
def test_a_generic_orientation_does_not_warn(v6, angles):
    system = with_mount1(v6, angles=angles)
    # independently: the two derivatives differ here (0.1 degree off the lock is ill-conditioned, not degenerate)
    assert not np.allclose(frequency_derivative(system, 0), frequency_derivative(system, 2), rtol=1e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("error", InputWarning)
        engsim.sensitivities(system, ParameterSet(system, ["mount1.angles_deg", "mount2.angles_deg"]))


DESIGN = """\
[[variables]]
name = "mount1.angles_deg"
min = [-15, -100, -15]
max = [15, -80, 15]

[[variables]]
name = "mount1.rates"
min = [156566.9, 31313.1, 31313.1]
max = [290767.1, 58152.9, 58152.9]

[objective]
maximize = "min_dominant_kinetic_energy_percent"

[optimizer]
generations = {generations}
"""


def test_optimize_warns_of_a_gimbal_lock_at_the_start_point_python_and_cli(v6, tmp_path, capsys):
    from engsim.studies.optimize import read_design
    design = tmp_path / "design.toml"
    design.write_text(DESIGN.format(generations=3))
    vertical = with_mount1(v6, angles=(0, -90, 0))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        engsim.optimize(vertical, read_design(design, vertical), seed=1)
    assert len(gimbal_warnings(caught)) == 1
    # the command line: one stderr line
    src = tmp_path / "vertical.toml"
    write_toml(vertical, src)
    code, _, err = run(capsys, "optimize", src, "--design", design, "-o", tmp_path / "opt.toml")
    lines = [ln for ln in err.splitlines() if ln.startswith("warning:")]
    assert code == 0 and len(lines) == 1
    assert "mount1.angles_deg.x and mount1.angles_deg.z" in lines[0]
    # a generic orientation: no warning (the start point is projected into the bounds: -80 degrees about y)
    generic = with_mount1(v6, angles=(5, -85, 5))
    with warnings.catch_warnings():
        warnings.simplefilter("error", InputWarning)
        engsim.optimize(generic, read_design(design, generic), seed=1)


def test_sensitivity_command_warns_in_one_line(v6, tmp_path, capsys):
    src = tmp_path / "vertical.toml"
    write_toml(with_mount1(v6, angles=(0, -90, 0)), src)
    code, _, err = run(capsys, "sensitivity", src, "--parameters", "mount1.angles_deg.*")
    assert code == 0
    assert [ln for ln in err.splitlines() if "same axis" in ln] == [ln for ln in err.splitlines()
                                                                    if ln.startswith("warning:")]
    assert len(err.splitlines()) == 1 and "mount1.angles_deg.x and mount1.angles_deg.z" in err
    write_toml(v6, tmp_path / "generic.toml")
    code, _, err = run(capsys, "sensitivity", tmp_path / "generic.toml", "--parameters", "mount1.angles_deg.*")
    assert code == 0 and "warning" not in err


# ----------------------------------------------------------------------------- 2. calibrate's headline


def test_calibrate_headline_when_the_priors_alone_set_some_combinations(tmp_path, capsys):
    measured = engsim.example_path("v6-diesel", "input").parent / "measured.toml"
    text = measured.read_text()
    n_params = text.count("[[calibration.parameters]]")
    n_modes = text.count("[[modes]]")
    code, out, err = run(capsys, "calibrate", "--example", "v6-diesel", "--measured", measured, "-o",
                         tmp_path / "c.toml", "--json")
    d = json.loads(out)
    assert code == 0
    # n_modes frequencies have at most n_modes non-zero singular values: at least n_params - n_modes
    # combinations are not determined by the data; a combination is determined when its 1-sigma 1/s < 10 %
    by_data = sum(s >= 10 for s in d["singular_values"])
    assert n_params == 8 and n_modes == 5 and by_data <= n_modes
    assert d["determined_by_data"] == by_data and d["set_by_priors"] == n_params - by_data
    assert len(d["unidentified"]) == n_params - by_data
    code, out, err = run(capsys, "calibrate", "--example", "v6-diesel", "--measured", measured, "-o",
                         tmp_path / "c.toml")
    headline = [ln for ln in out.splitlines() if ln.startswith("RESULT:")]
    assert code == 0 and len(headline) == 1
    left = n_params - by_data
    assert headline[0].startswith(f"RESULT: converged; the data determine {by_data} of {n_params} parameter "
                                  f"combinations; {left} are set by the priors (the data's 1-sigma there above 10 %")
    assert "every parameter" not in headline[0] and "NOT determined by the data" in out


def test_calibrate_headline_when_the_data_determine_every_combination(v6, tmp_path, capsys):
    f = engsim.solve(v6).frequencies_hz
    text = "".join(f"[[modes]]\nfrequency_hz = {0.98 * float(x)!r}\nsigma_hz = {0.01 * float(x)!r}\n\n" for x in f)
    text += ('[[calibration.parameters]]\nname = "engine.mass"\nmin = 50\nmax = 500\n\n'
             '[[calibration.parameters]]\nname = "mount1.rates.compression"\nmin = 50000\nmax = 900000\n')
    measured = tmp_path / "measured.toml"
    measured.write_text(text)
    out_file = tmp_path / "calibrated.toml"
    code, out, _ = run(capsys, "calibrate", "--example", "v6-diesel", "--measured", measured, "-o", out_file,
                       "--json")
    d = json.loads(out)
    assert code == 0
    # independently: the weighted data Jacobian per relative change at the calibrated model, by central
    # differences of engsim.solve (the modes pair in frequency order here: 2 % off, far apart)
    cal = engsim.read_input(out_file)
    sigma = 0.01 * f

    def freqs(mass_factor, rate_factor):
        m0 = cal.mounts[0]
        mounts = (dataclasses.replace(m0, rates=(m0.rates[0] * rate_factor,) + tuple(m0.rates[1:])),) + cal.mounts[1:]
        body = dataclasses.replace(cal.body, mass=cal.body.mass * mass_factor)
        return engsim.solve(dataclasses.replace(cal, body=body, mounts=mounts)).frequencies_hz

    h = 1e-5
    jac = np.column_stack([(freqs(1 + h, 1) - freqs(1 - h, 1)) / (2 * h),
                           (freqs(1, 1 + h) - freqs(1, 1 - h)) / (2 * h)]) / sigma[:, None]
    s = np.linalg.svd(jac, compute_uv=False)
    # the smallest is ~12: well clear of the 10 % line (1/s = 0.1) for the differences' ~1e-8 error
    assert s.min() > 11
    assert d["determined_by_data"] == 2 and d["set_by_priors"] == 0 and d["unidentified"] == []
    code, out, _ = run(capsys, "calibrate", "--example", "v6-diesel", "--measured", measured, "-o", out_file)
    headline = [ln for ln in out.splitlines() if ln.startswith("RESULT:")]
    assert headline == ["RESULT: converged; the data determine every parameter (all 2 combinations to better than "
                        "10 %) (unique at this solution: a local answer, other minima are not excluded)"]
    assert "NOT determined" not in out


# ----------------------------------------------------------------------------- 3. optimize's progress


def test_optimize_progress_is_a_line_per_stage_when_stderr_is_not_a_terminal(v6, tmp_path, capsys, monkeypatch):
    from engsim.cli.progress import Progress
    monkeypatch.setattr(Progress, "DELAY_S", 0.0)  # shown from the start (the run here is short)
    monkeypatch.setattr(Progress, "LINE_EVERY_S", 1e9)  # no line within a stage by the clock: lines are counted
    design = tmp_path / "design.toml"
    design.write_text(DESIGN.format(generations=20))
    write_toml(v6, tmp_path / "v6.toml")
    code, _, err = run(capsys, "optimize", tmp_path / "v6.toml", "--design", design, "-o", tmp_path / "o.toml")
    assert code == 0
    lines = [ln for ln in err.splitlines() if ln.startswith("optimize:")]
    stages = [re.match(r"optimize: \d+/\d+ (start|global search|polish) ", ln) for ln in lines]
    assert all(stages), lines
    names = [m.group(1) for m in stages]
    assert names[0] == "start" and {"global search", "polish"} <= set(names)
    # a line when each stage begins, and the last step of a stage: at most 2 per stage (20 generations and
    # every polish iteration were a line each)
    assert all(names.count(n) <= 2 for n in set(names)) and len(lines) <= 6
    assert names == sorted(names, key=["start", "global search", "polish"].index)  # stages in order


def test_progress_lines_within_a_stage_at_most_every_5_s(monkeypatch):
    """The display on a fake clock: 10 s of calls every 0.1 s in one stage, then a second stage."""
    import io
    from engsim.cli import progress as module
    clock = [100.0]
    monkeypatch.setattr(module.time, "perf_counter", lambda: clock[0])
    stream = io.StringIO()  # not a terminal
    p = module.Progress("optimize", stream=stream)
    clock[0] += 2.5  # past the quiet start
    for i in range(100):
        p(i + 1, 1000, "global search", f"- step {i}")
        clock[0] += 0.1
    for i in range(10):
        p(i + 1, 1000, "polish")
        clock[0] += 0.1
    lines = stream.getvalue().splitlines()
    # global search: at 0 s, 5 s (and not again before 10 s); polish: at its start (within 1 s: no more)
    assert [ln.split()[2] for ln in lines] == ["global", "global", "polish"]
    assert len(lines) == 3


# ----------------------------------------------------------------------------- 4. the sensitivity header


def test_sensitivity_table_headers_are_separated_and_aligned_with_the_values(capsys):
    code, out, _ = run(capsys, "sensitivity", "--example", "v6-diesel")
    assert code == 0
    lines = out.splitlines()
    tables = [i for i, ln in enumerate(lines) if ln.startswith("parameter ")]
    assert len(tables) >= 3
    for i in tables:
        rows = []
        for ln in lines[i + 2:]:
            if not ln.strip():
                break
            rows.append(ln)
        assert rows
        # the unit column: from "unit" in the header, as wide as its widest entry
        unit_at = lines[i].index("unit")
        start = unit_at + max([4] + [len(r[unit_at:].split()[0]) for r in rows])
        # the value columns: the right edges of the first row's cells past the unit column
        first = rows[0]
        cells = [m for m in re.finditer(r"\S+", first) if m.start() >= start]
        edges = [m.end() for m in cells][-6:]
        assert len(edges) == 6
        for ln in [lines[i], lines[i + 1]] + rows:
            bounds = [start] + edges
            for a, b in zip(bounds, bounds[1:]):
                seg = ln[a:b]
                assert len(seg) == b - a, (ln, a, b)
                # separated: a space opens every column; aligned: its text ends at the column's right edge
                assert seg[0] == " " and seg[-1] != " ", (ln, seg)
                assert ln[b:b + 1] in ("", " "), (ln, b)
            assert ln[edges[-1]:].strip() == ""
        heads = [lines[i][a:b].strip() for a, b in zip([start] + edges, edges)]
        assert heads == [f"mode {k}" for k in range(1, 7)]
        subs = [lines[i + 1][a:b].strip() for a, b in zip([start] + edges, edges)]
        assert all(re.fullmatch(r"\d+\.\d{3} Hz|[A-Z]+ \d+\.\d%|[A-Z]+", s) for s in subs), subs


# ----------------------------------------------------------------------------- 5. the axes picture


def test_axes_picture_labels_every_axis_and_the_torque_roll_axis_at_its_end(v6):
    from engsim.io import read_geoeng
    from engsim.render import video as render
    opts = render.RenderOptions(width=320, height=240)
    stage = render.Stage(v6, read_geoeng(engsim.example_path("v6-diesel", "geometry")), opts)
    try:
        sol = engsim.solve(v6)
        lines = render.axes_lines(stage, sol)
        stage.frame(np.zeros(v6.n_dof), lines=[(ln.start, ln.end, ln.rgba, ln.width) for ln in lines])
        labels = {lab.text: lab for lab in render.axes_labels(stage, lines)}
        by_name = {ln.name: ln for ln in lines}
        assert set(by_name) == {"E1", "E2", "E3", "TRA"} and set(labels) == {"E1", "E2", "E3", "TRA", "CE"}
        # the lines are the solved axes (independently: the solution's elastic axes through the center of
        # elasticity, the torque roll axis through the C.G.)
        center = stage.cg + sol.elastic.point
        for k in range(3):
            ln = by_name[f"E{k + 1}"]
            u = (ln.end - ln.start) / np.linalg.norm(ln.end - ln.start)
            assert abs(abs(u @ sol.elastic.axes[k]) - 1) < 1e-12
            np.testing.assert_allclose(0.5 * (ln.start + ln.end), center, atol=1e-12)
        tra = by_name["TRA"]
        u = (tra.end - tra.start) / np.linalg.norm(tra.end - tra.start)
        assert abs(abs(u @ sol.torque_axis) - 1) < 1e-12
        np.testing.assert_allclose(0.5 * (tra.start + tra.end), stage.cg, atol=1e-12)
        # every label is anchored at one end of its axis, in the picture's own projection, inside the picture
        for name, ln in by_name.items():
            ends = stage.project(np.array([ln.start, ln.end]))
            anchor = np.array([labels[name].col, labels[name].row])
            assert np.min(np.linalg.norm(ends - anchor, axis=1)) < LABEL_PX, name
            assert 0 <= anchor[0] < opts.width and 0 <= anchor[1] < opts.height, name
            # the text lies beyond the end, away from the axis (not over the line)
            tip = ends[np.argmin(np.linalg.norm(ends - anchor, axis=1))]
            other = ends[np.argmax(np.linalg.norm(ends - anchor, axis=1))]
            if abs(tip[0] - other[0]) > abs(tip[1] - other[1]):
                assert labels[name].ha == ("left" if tip[0] > other[0] else "right")
        np.testing.assert_allclose([labels["CE"].col, labels["CE"].row], stage.project(np.array([center]))[0],
                                   atol=LABEL_PX)
    finally:
        stage.close()


# ----------------------------------------------------------------------------- 6. a full disk during a batch


def cases(tmp_path, v6, n=5):
    """``n`` input files of distinct systems (distinct keys)."""
    paths = []
    for i in range(n):
        p = tmp_path / f"case{i}.toml"
        write_toml(dataclasses.replace(v6, body=dataclasses.replace(v6.body, mass=v6.body.mass * (1 + 0.01 * i))), p)
        paths.append(p)
    return paths


def keys_of(results):
    return [json.loads(line)["key"] for line in results.read_text().splitlines()]


def test_a_full_disk_during_a_batch_is_exit_1_naming_the_file_and_resume_completes_it(v6, tmp_path, capsys,
                                                                                     monkeypatch):
    from engsim.studies.batch import results as store
    files = cases(tmp_path, v6)
    out = tmp_path / "out"
    write_now = store.ResultsFile._write_now
    calls = [0]

    def full(self, data, lines):  # the third write of results.jsonl finds the disk full (as a write says it)
        calls[0] += 1
        if calls[0] == 3:
            raise OSError(errno.ENOSPC, "No space left on device", str(self.path))
        return write_now(self, data, lines)

    monkeypatch.setattr(store.ResultsFile, "_write_now", full)
    code, _, err = run(capsys, "batch", *files, "-o", out, "--workers", "1")
    assert code == 1
    (line,) = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert str(out / "results.jsonl") in line and "No space left on device" in line and "--resume" in line
    assert "Traceback" not in err and "resume=True" not in line
    kept = keys_of(out / "results.jsonl")
    assert len(kept) == 2  # the two cases written before the disk filled are kept
    monkeypatch.setattr(store.ResultsFile, "_write_now", write_now)
    code, _, err = run(capsys, "batch", *files, "-o", out, "--workers", "1", "--resume")
    assert code == 0
    keys = keys_of(out / "results.jsonl")
    assert len(keys) == len(files) and len(set(keys)) == len(files)  # every case exactly once
    assert keys[:2] == kept
    sources = sorted(json.loads(line)["source"] for line in (out / "results.jsonl").read_text().splitlines())
    assert sources == sorted(p.name for p in files) or sources == sorted(str(p) for p in files)


def test_a_full_disk_through_the_python_api_is_an_os_error_naming_the_file(v6, tmp_path, monkeypatch):
    from engsim.studies.batch import BatchWriteError
    from engsim.studies.batch import results as store
    files = cases(tmp_path, v6, n=2)

    def full(self, data, lines):
        raise OSError(errno.ENOSPC, "No space left on device", str(self.path))

    monkeypatch.setattr(store.ResultsFile, "_write_now", full)
    with pytest.raises(OSError) as info:
        engsim.run_batch(tmp_path / "out", files=files)
    assert isinstance(info.value, BatchWriteError) and info.value.errno == errno.ENOSPC
    assert info.value.filename == str(tmp_path / "out" / "results.jsonl")
    assert "resume=True" in str(info.value) and "--" not in str(info.value)  # the library names no flag


# ----------------------------------------------------------------------------- 7. a folder that holds results


def test_a_second_batch_into_a_folder_of_results_is_refused_without_resume_or_overwrite(v6, tmp_path, capsys):
    files = cases(tmp_path, v6, n=3)
    out = tmp_path / "out"
    assert run(capsys, "batch", *files, "-o", out, "--workers", "1")[0] == 0
    before = (out / "results.jsonl").read_bytes()
    code, stdout, err = run(capsys, "batch", *files[:2], "-o", out, "--workers", "1")
    assert code == 2 and stdout == ""
    (line,) = err.splitlines()
    assert line.startswith(f"error: {out}: ") and "3 results" in line
    assert "--resume" in line and "--overwrite" in line and "resume=True" not in line
    assert (out / "results.jsonl").read_bytes() == before  # nothing replaced
    # --resume and --overwrite together: a usage error
    code, _, err = run(capsys, "batch", *files, "-o", out, "--resume", "--overwrite")
    assert code == 2 and "--resume" in err and "--overwrite" in err
    assert (out / "results.jsonl").read_bytes() == before
    # --overwrite replaces them
    code, _, err = run(capsys, "batch", *files[:2], "-o", out, "--workers", "1", "--overwrite")
    assert code == 0 and len(keys_of(out / "results.jsonl")) == 2
    # --resume adds to them
    code, _, err = run(capsys, "batch", *files, "-o", out, "--workers", "1", "--resume")
    assert code == 0 and len(set(keys_of(out / "results.jsonl"))) == 3 == len(keys_of(out / "results.jsonl"))


def test_run_batch_refuses_a_folder_of_results_with_an_input_error(v6, tmp_path):
    files = cases(tmp_path, v6, n=2)
    out = tmp_path / "out"
    engsim.run_batch(out, files=files)
    with pytest.raises(InputError) as info:
        engsim.run_batch(out, files=files)  # overwrite=False is the default
    assert info.value.path == str(out) and "2 results" in str(info.value)
    assert "resume=True" in str(info.value) and "overwrite=True" in str(info.value)
    with pytest.raises(InputError):
        engsim.run_batch(out, files=files, overwrite=False)
    with pytest.raises(OptionError):
        engsim.run_batch(out, files=files, resume=True, overwrite=True)
    summary = engsim.run_batch(out, files=files[:1], overwrite=True)
    assert summary.done == 1 and len(keys_of(out / "results.jsonl")) == 1


def test_the_check_is_made_under_the_folder_lock(v6, tmp_path):
    """Two batches a moment apart: while the first holds the folder the second is refused; once the first
    has finished, its results are there and the second is refused for them."""
    from engsim.studies.batch import ResultsFile
    files = cases(tmp_path, v6, n=1)
    out = tmp_path / "out"
    first = ResultsFile(out / "results.jsonl", resume=False)  # the first batch, running
    try:
        with pytest.raises(OptionError, match="in use by another engsim batch"):
            engsim.run_batch(out, files=files)
        first.append({"key": "0" * 24, "status": "ok"})  # it finishes a case
    finally:
        first.close()
    with pytest.raises(InputError, match="already holds 1 result "):
        engsim.run_batch(out, files=files)
    assert keys_of(out / "results.jsonl") == ["0" * 24]


# ----------------------------------------------------------------------------- 8. docstrings griffe reads


#: The modules whose docstrings griffe warned about, and those this work changed.
GRIFFE_MODULES = ("parameters.parameter_set", "parameters.variables", "studies.design", "studies.optimize.spec",
                  "studies.optimize.drivers", "analysis.sensitivity", "studies.batch.runner",
                  "studies.batch.results", "workflows.batch", "render.video", "report.calibrate")


def griffe_warnings(module, caplog) -> list:
    """The warnings griffe logs parsing every docstring of a loaded module (numpy style), its submodules not
    included."""
    def walk(obj):
        yield obj
        for member in obj.members.values():
            if not member.is_alias and not member.is_module:
                yield from walk(member)

    caplog.clear()
    with caplog.at_level(logging.WARNING):
        for obj in walk(module):
            if obj.docstring:
                obj.docstring.parse("numpy")
    return [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]


@pytest.mark.slow  # griffe reads the whole package (~5 s)
def test_numpy_docstrings_parse_without_griffe_warnings(tmp_path, caplog):
    griffe = pytest.importorskip("griffe")
    from pathlib import Path
    # the check itself: "Raises" written as prose after a section is what griffe warns about
    (tmp_path / "prose.py").write_text('def f(x):\n    """Doc.\n\n    Parameters\n    ----------\n    x : int\n'
                                       '        An x.\n\n    Raises ModelError for a bad x.\n    """\n')
    assert griffe_warnings(griffe.load("prose", search_paths=[str(tmp_path)], docstring_parser="numpy"), caplog)
    package = griffe.load("engsim", search_paths=[str(Path(engsim.__file__).parent.parent)],
                          docstring_parser="numpy")
    for name in GRIFFE_MODULES:
        assert griffe_warnings(package[name], caplog) == [], name

"""Batch studies that move the mounts' dynamic-model parameters and report forced-response quantities.

Expected values are independent: the model built here with the case's values and its frequency response,
the closed form of the hydromount's loss-angle peak, and ``engsim orders`` run on a file of the case.
"""

import csv
import dataclasses
import json
import math
import shutil
import subprocess
import sys

import numpy as np
import pytest

from engsim.analysis.frf import frequency_response, parse_excitation
from engsim.examples import example_path
from engsim.io import read_input

HYDRO = read_input(example_path("v6-diesel-hydro"))
M_F = "mount1.dynamic.compression.m_f"
M_F_LEVELS = [30.0, 60.0, 100.0]
FREQS = [6.0, 7.5, 12.0]

#: Relative agreement of the batch's numbers with the same quantity computed here: the same floating-point
#: operations on the same model (the JSON lines keep every digit), so only round-off of the order of a few
#: ulps can differ (a different BLAS kernel between processes): 1e-12.
SAME_COMPUTATION = 1e-12

GRID_STUDY = f"""
example = "v6-diesel-hydro"
name = "fluid mass sweep"

[doe]
type = "full-factorial"
[[doe.parameters]]
name = "{M_F}"
values = {M_F_LEVELS}
[[doe.parameters]]
name = "mount1.dynamic.compression.c_r"
values = [0.0]            # no rubber damping: the loss-angle peak then has a closed form

[[quantities]]
quantity = "transmitted_force_n"
mount = "mount1"
frequencies_hz = {FREQS}
excite = "torque:y"

[[quantities]]
quantity = "loss_peak_hz"
mount = "mount1"
axis = "compression"
"""


def _engsim(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "engsim", *args], capture_output=True, text=True, cwd=cwd)


def _records(out):
    return [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]


def _semi_major(f):
    """N: the largest |Re(F e^{i t})| over a cycle of the complex amplitude f (3,): the semi-major axis of the
    force ellipse, sqrt((|F|^2 + |F . F|) / 2) (max over t of |Re F|^2 cos^2 + |Im F|^2 sin^2 - ...)."""
    return math.sqrt(0.5 * (np.sum(np.abs(f) ** 2) + abs(np.sum(f * f))))


def _with_mount1(**values):
    """HYDRO with mount1's compression hydromount rebuilt with ``values`` (SI), independently of the studies."""
    m = HYDRO.mounts[0]
    dyn = (dataclasses.replace(m.dynamic[0], **values),) + tuple(m.dynamic[1:])
    return dataclasses.replace(HYDRO, mounts=(dataclasses.replace(m, dynamic=dyn),) + tuple(HYDRO.mounts[1:]))


def _loss_peak_closed_form(h):
    """Hz: the loss-angle peak of a hydromount with c_r = 0 and k_b = 0.  With a = k_f, m = m_f, c = c_f and
    x = w^2: k* = k_r + a N / (a + N), N = -m x + i w c, so tan(delta) = a^2 c w / P(x) with
    P(x) = k_r a^2 + x ((k_r + a) c^2 - a m (2 k_r + a)) + x^2 m^2 (k_r + a) (> 0 here: delta < 90 deg).
    delta is largest where P(x) / sqrt(x) is smallest: -A + B x + 3 C x^2 = 0."""
    assert h.c_r == 0 and h.k_b == 0
    a, m, c, kr = h.k_f, h.m_f, h.c_f, h.k_r
    A, B, C = kr * a * a, (kr + a) * c * c - a * m * (2 * kr + a), m * m * (kr + a)
    x = (-B + math.sqrt(B * B + 12 * A * C)) / (6 * C)
    assert A + B * x + C * x * x > 0
    return math.sqrt(x) / (2 * math.pi)


@pytest.fixture(scope="module")
def grid(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("grid")
    (tmp / "grid.study.toml").write_text(GRID_STUDY)
    r = _engsim("batch", "--study", "grid.study.toml", "-o", "out", "--workers", "1", cwd=tmp)
    assert r.returncode == 0, r.stderr
    return tmp, r


def test_grid_over_m_f_transmitted_force_equals_an_independent_frequency_response(grid):
    tmp, _ = grid
    recs = _records(tmp / "out")
    assert len(recs) == 3 and all(r["status"] == "ok" for r in recs)
    seen = []
    for rec in recs:
        m_f = float(rec["label"].split(f"{M_F}=")[1].split(",")[0])
        seen.append(m_f)
        system = _with_mount1(m_f=m_f, c_r=0.0)
        ex = parse_excitation("torque:y", system)
        r = frequency_response(system, ex, np.array(FREQS))
        expected = max(_semi_major(r.mount_forces[i, 0]) for i in range(len(FREQS)))
        assert rec["quantities"]["transmitted_force_n"] == pytest.approx(expected, rel=SAME_COMPUTATION)
    assert sorted(seen) == M_F_LEVELS
    # the fluid mass moves the force: three different values (the batch did not run the base model thrice)
    forces = [r["quantities"]["transmitted_force_n"] for r in recs]
    assert len({round(f, 9) for f in forces}) == 3


def test_grid_over_m_f_loss_peak_against_its_closed_form(grid):
    tmp, _ = grid
    for rec in _records(tmp / "out"):
        m_f = float(rec["label"].split(f"{M_F}=")[1].split(",")[0])
        expected = _loss_peak_closed_form(_with_mount1(m_f=m_f, c_r=0.0).mounts[0].dynamic[0])
        # the peak of a smooth maximum is found from function values: to ~sqrt(machine eps) ~ 1.5e-8 of f
        assert rec["quantities"]["loss_peak_hz"] == pytest.approx(expected, rel=1e-7)
    # a heavier fluid mass lowers the track resonance, and so the peak (sqrt(k_f / m_f) ~ m_f^-1/2)
    peaks = {float(r["label"].split("=")[1].split(",")[0]): r["quantities"]["loss_peak_hz"]
             for r in _records(tmp / "out")}
    assert peaks[30.0] > peaks[60.0] > peaks[100.0]


def test_grid_summary_columns_and_quantiles(grid):
    tmp, r = grid
    recs = {rec["key"]: rec for rec in _records(tmp / "out")}
    with open(tmp / "out" / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 3
    for row in rows:  # the CSV's columns hold the JSON lines' values, every digit
        q = recs[row["key"]]["quantities"]
        assert float(row["transmitted_force_n"]) == q["transmitted_force_n"]
        assert float(row["loss_peak_hz"]) == q["loss_peak_hz"]
    summary = json.loads((tmp / "out" / "summary.json").read_text())
    forces = np.array([rec["quantities"]["transmitted_force_n"] for rec in recs.values()])
    st = summary["quantity_stats"]["transmitted_force_n"]
    assert st["min"] == forces.min() and st["max"] == forces.max() and st["median"] == np.median(forces)
    assert st["p5"] == pytest.approx(np.percentile(forces, 5), rel=1e-15)
    assert "loss_peak_hz" in summary["quantity_stats"]
    assert "transmitted_force_n" in r.stdout and "loss_peak_hz" in r.stdout  # the closing table
    pq = pytest.importorskip("pyarrow.parquet")
    table = pq.read_table(tmp / "out" / "summary.parquet")
    assert table.column("transmitted_force_n").to_pylist() == [float(row["transmitted_force_n"]) for row in rows]


def test_monte_carlo_of_dynamic_parameters_in_python():
    """A Monte Carlo of m_f and c_f on top of a DOE of m_f, built in code: each case's model holds the
    case's values (within the uniform tolerance of its DOE level) and its force is that model's."""
    from engsim.studies.design import (DesignOfExperiments, LevelParameter, MonteCarlo, ToleranceParameter,
                                       build_study)
    from engsim.studies.optimize.forced import ForcedQuantity
    q = ForcedQuantity("transmitted_force_n", mount="mount1", frequencies_hz=[12.0], excite="force:z")
    study = build_study(HYDRO, doe=DesignOfExperiments([LevelParameter(M_F, values=[40.0, 90.0])]),
                        monte_carlo=MonteCarlo(samples=3, seed=7, distribution="uniform",
                                               parameters=[ToleranceParameter(M_F, 10.0),
                                                           ToleranceParameter("mount1.dynamic.compression.c_f", 20.0)]),
                        quantities=[q])
    assert study.per_case and study.dynamic_names == (M_F, "mount1.dynamic.compression.c_f")
    vals = study.dynamic_values
    assert vals.shape == (6, 2)
    levels = np.repeat([40.0, 90.0], 3)
    assert np.all(np.abs(vals[:, 0] / levels - 1) <= 0.10) and np.all(np.abs(vals[:, 1] / 3000.0 - 1) <= 0.20)
    assert len(set(vals[:, 0].tolist())) == 6  # every case draws its own
    import tempfile

    from engsim.studies.batch import run_batch
    with tempfile.TemporaryDirectory() as out:
        summary = run_batch(out, studies=[study])
        recs = {r["label"]: r for r in map(json.loads, open(f"{out}/results.jsonl"))}
    assert summary.total == 6 and summary.failed == 0
    forces = []
    for i, label in enumerate(study.arrays.labels):
        system = _with_mount1(m_f=vals[i, 0], c_f=vals[i, 1])
        assert study.system(i).mounts[0].dynamic[0] == system.mounts[0].dynamic[0]
        r = frequency_response(system, parse_excitation("force:z", system), np.array([12.0]))
        forces.append(_semi_major(r.mount_forces[0, 0]))
        assert recs[label]["quantities"]["transmitted_force_n"] == pytest.approx(forces[-1], rel=SAME_COMPUTATION)
    assert summary.quantities["transmitted_force_n"]["max"] == pytest.approx(max(forces), rel=SAME_COMPUTATION)


def test_max_order_mount_force_equals_engsim_orders_for_each_case(tmp_path):
    src = example_path("v6-diesel-crank").parent
    shutil.copytree(src, tmp_path / "crank")
    base = tmp_path / "crank" / "v6-diesel-crank.toml"
    text = base.read_text()
    assert text.count("rates = [223.667, 44.733, 44.733]") == 1  # mount1's, N/mm
    # the second case as a file of its own: mount1's compression rate 300 N/mm
    (tmp_path / "crank" / "case300.toml").write_text(text.replace("rates = [223.667,", "rates = [300.0,"))
    (tmp_path / "orders.study.toml").write_text(
        'base = "crank/v6-diesel-crank.toml"\n[doe]\n[[doe.parameters]]\nname = "mount1.rates.compression"\n'
        'values = [223.667, 300.0]\n[[quantities]]\nquantity = "max_order_mount_force_n"\norders = [1.5, 3.0]\n'
        'rpm = [700, 1500, 100]\n')
    r = _engsim("batch", "--study", "orders.study.toml", "-o", "out", "--workers", "1", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    got = {float(rec["label"].split("=")[1]): rec["quantities"]["max_order_mount_force_n"]
           for rec in _records(tmp_path / "out")}
    for rate, path in ((223.667, base), (300.0, tmp_path / "crank" / "case300.toml")):
        o = _engsim("orders", str(path), "--rpm", "700:1500:100", "--orders", "1.5,3", "--json")
        assert o.returncode == 0, o.stderr
        expected = max(p["force_n"] for p in json.loads(o.stdout)["peak_mount_force"])
        assert got[rate] == pytest.approx(expected, rel=SAME_COMPUTATION)
    assert got[300.0] != got[223.667]


@pytest.mark.parametrize("edit, message", [
    (lambda s: s.replace('excite = "torque:y"\n', ""), "transmitted_force_n: missing excite"),
    (lambda s: s.replace('frequencies_hz = [6.0, 7.5, 12.0]\n', ""), "transmitted_force_n: missing frequencies_hz"),
    (lambda s: s.replace(f'name = "{M_F}"', 'name = "mount2.dynamic.compression.m_f"'),
     "mount2 has no dynamic model on its compression axis"),
    (lambda s: s.replace('mount = "mount1"\naxis', 'mount = "mount2"\naxis'),
     "quantities[1].axis: mount2 has no dynamic model"),
    (lambda s: s.replace("[30.0, 60.0, 100.0]", "[-5.0, 60.0]"), "m_f: must be a positive finite number"),
    (lambda s: s + '[[quantities]]\nquantity = "max_order_mount_force_n"\nrpm = [700, 1500, 100]\n',
     "max_order_mount_force_n needs the base input's [crank_train]"),
    (lambda s: s.split("[[quantities]]")[0], "reports no forced-response quantity"),
    (lambda s: s + '[[quantities]]\nquantity = "loss_peak_hz"\nmount = "mount1"\nexcite = "force:z"\n',
     "unknown key 'excite' for loss_peak_hz"),
])
def test_bad_studies_are_one_line_and_exit_2(tmp_path, edit, message):
    (tmp_path / "bad.study.toml").write_text(edit(GRID_STUDY))
    r = _engsim("batch", "--study", "bad.study.toml", "-o", "out", cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: bad.study.toml:") and message in lines[0], lines
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_a_study_of_static_parameters_alone_is_unchanged(tmp_path):
    """Without dynamic parameters or [[quantities]], a study stays on the vectorized path: no quantities."""
    from engsim.studies.design import DesignOfExperiments, LevelParameter, build_study
    from engsim.studies.batch import run_batch
    study = build_study(HYDRO, doe=DesignOfExperiments([LevelParameter("mount1.rates.compression",
                                                                       scale=[0.9, 1.1])]))
    assert not study.per_case and study.dynamic_names == ()
    summary = run_batch(tmp_path / "out", studies=[study])
    assert summary.quantities == {}
    assert "quantity_stats" not in json.loads((tmp_path / "out" / "summary.json").read_text())
    assert "quantities" not in json.loads((tmp_path / "out" / "results.jsonl").read_text().splitlines()[0])


def test_the_outputs_validate_against_the_batch_schemas(grid):
    """results.jsonl's ``quantities`` and summary.json's ``quantity_stats`` are in the batch schemas (the
    validators of tests/test_json_schemas.py); a wrong column name or a non-number is refused."""
    from test_json_schemas import assert_valid, validator
    tmp, _ = grid
    summary = json.loads((tmp / "out" / "summary.json").read_text())
    assert_valid("batch-summary", summary)
    recs = _records(tmp / "out")
    for rec in recs:
        assert_valid("batch-results", rec, rec["label"])
    rec = recs[0]
    assert not validator("batch-results").is_valid({**rec, "quantities": {"force": 1.0}})
    assert not validator("batch-results").is_valid({**rec, "quantities": {"loss_peak_hz": "7.5"}})
    assert validator("batch-results").is_valid({**rec, "quantities": {"q2_loss_peak_hz": 7.5}})
    stats = summary["quantity_stats"]
    assert not validator("batch-summary").is_valid({**summary, "quantity_stats": {"mode1_hz": stats["loss_peak_hz"]}})


def test_the_report_ranks_the_cases_by_a_quantity_column(grid):
    """``--report-sort transmitted_force_n``: the largest force is the worst by default (a force)."""
    from engsim.report import html
    tmp, _ = grid
    shutil.copytree(tmp / "out", tmp / "ranked")
    r = _engsim("batch", "--study", "grid.study.toml", "-o", "ranked", "--resume", "--report", "--report-sort",
                "transmitted_force_n", cwd=tmp)
    assert r.returncode == 0, r.stderr
    assert "ranked by transmitted_force_n (highest worst)" in r.stderr
    recs = _records(tmp / "ranked")
    worst = max(recs, key=lambda rec: rec["quantities"]["transmitted_force_n"])
    assert html.ranked_keys(tmp / "ranked", sort="transmitted_force_n", worst="high")[0] == worst["key"]
    assert "m_f=30" in worst["label"]  # the lightest fluid mass passes the most force at these frequencies

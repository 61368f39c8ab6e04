"""Batches and design studies: vectorized analytic runs, executors (local, Dask), failures, resume."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import engsim
from engsim.studies import batch
from engsim.studies.batch import summaries, tasks, vectorized
from engsim.workflows import batch as workflow
from engsim.cli import main
from engsim.errors import InputError
from engsim.io import format_toml, limits
from engsim.studies.design import read_study

ROOT = Path(__file__).resolve().parents[1]


def write_study(tmp_path, body, name="s.study.toml"):
    p = tmp_path / name
    p.write_text(body)
    return p


MC = """example = "v6-diesel"
[monte_carlo]
samples = {n}
seed = 7
distribution = "{dist}"
rate_tolerance_percent = 15
[targets]
min_dominant_ke_percent = 50
frequency_band_hz = [4.0, 20.0]
"""


def read_results(outdir):
    return [json.loads(line) for line in (Path(outdir) / "results.jsonl").read_text().splitlines()]


def test_monte_carlo_vectorized_equals_per_case_solve(tmp_path):
    study = read_study(write_study(tmp_path, MC.format(n=200, dist="uniform")))
    assert len(study) == 200
    factors = study.arrays.rates / study.arrays.rates[0:1].mean(axis=0, keepdims=True)
    base = np.array([m.rates for m in study.base.mounts])
    ratio = study.arrays.rates / base
    assert ratio.min() >= 0.85 - 1e-12 and ratio.max() <= 1.15 + 1e-12 and factors.std() > 0.05
    summary = batch.run_batch(tmp_path / "out", studies=[study])
    assert summary.total == 200 and summary.failed == 0
    recs = read_results(tmp_path / "out")
    assert len(recs) == 200 and len({r["key"] for r in recs}) == 200
    for i in (0, 57, 199):
        sol = engsim.solve(study.system(i))
        rec = next(r for r in recs if r["label"] == study.arrays.labels[i])
        np.testing.assert_allclose(rec["frequencies_hz"], sol.frequencies_hz, rtol=1e-10)
        np.testing.assert_allclose(rec["static_cg"], sol.static.cg, rtol=1e-9, atol=1e-15)
        assert rec["dominant_dof"] == [d for d, _ in sol.dominant_dof]
    # summary statistics and targets from the per-case records, independently
    f = np.array([r["frequencies_hz"] for r in recs])
    st = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert st["frequency_stats"]["mode1_hz"]["median"] == pytest.approx(np.median(f[:, 0]))
    ke = np.array([r["dominant_ke_percent"] for r in recs])
    assert st["targets"]["dominant_ke_ge_50_percent"]["all_modes"] == pytest.approx(np.mean(np.all(ke >= 50, axis=1)))
    assert (tmp_path / "out" / "summary.csv").read_text().count("\n") == 201


def test_normal_distribution_sigma(tmp_path):
    study = read_study(write_study(tmp_path, MC.format(n=20000, dist="normal")))
    base = np.array([m.rates for m in study.base.mounts])
    rel = study.arrays.rates / base - 1
    assert rel.std() == pytest.approx(0.05, rel=0.03)  # 15 % at 3 sigma


def test_full_factorial_and_latin_hypercube(tmp_path):
    ff = read_study(write_study(tmp_path, """example = "v6-diesel"
[doe]
type = "full-factorial"
[[doe.parameters]]
name = "mount1.rates.compression"
values = [150000.0, 223667.0, 300000.0]
[[doe.parameters]]
name = "mount3.position.z"
values = [0.40, 0.432]
[[doe.parameters]]
name = "engine.mass"
scale = [0.9, 1.1]
""", "ff.toml"))
    assert len(ff) == 12
    assert sorted(set(ff.arrays.rates[:, 0, 0])) == [150000.0, 223667.0, 300000.0]
    assert sorted(set(ff.arrays.positions[:, 2, 2])) == [0.40, 0.432]
    np.testing.assert_allclose(sorted(set(ff.arrays.mass[:, 0])), [0.9 * 276.7, 1.1 * 276.7])
    lhs = read_study(write_study(tmp_path, """example = "v6-diesel"
[doe]
type = "latin-hypercube"
samples = 40
seed = 3
[[doe.parameters]]
name = "mount2.angles_deg.y"
range = [-45.0, -30.0]
[[doe.parameters]]
name = "mount4.rates"
scale = [0.8, 1.2]
""", "lhs.toml"))
    assert len(lhs) == 40
    a = lhs.arrays.angles[:, 1, 1]
    # one sample in each of the 40 strata
    assert sorted(np.floor((a + 45.0) / 15.0 * 40).astype(int)) == list(range(40))
    r = lhs.arrays.rates[:, 3] / np.array(lhs.base.mounts[3].rates)
    np.testing.assert_allclose(r[:, 0], r[:, 2])  # all three rates scaled together


@pytest.mark.parametrize("body, pattern", [
    ('example = "v6-diesel"\n[doe]\n[[doe.parameters]]\nname = "mount9.rates.lateral"\nvalues = [1.0]\n',
     "'mount9' is neither a body nor a mount"),
    ('example = "v6-diesel"\n[doe]\n[[doe.parameters]]\nname = "engine.mass.x"\nvalues = [1.0]\n', "mass is a scalar"),
    # names of the former study vocabulary are refused, naming the new one
    ('example = "v6-diesel"\n[doe]\n[[doe.parameters]]\nname = "mass"\nvalues = [1.0]\n', "use engine.mass"),
    ('example = "v6-diesel"\n[doe]\n[[doe.parameters]]\nname = "mount1.rate.compression"\nvalues = [1.0]\n',
     "use mount1.rates.compression"),
    ('example = "v6-diesel"\n[doe]\n[[doe.parameters]]\nname = "mount2.angle.y"\nvalues = [1.0]\n',
     "use mount2.angles_deg.y"),
    ('example = "v6-diesel"\n[doe]\n[[doe.parameters]]\nname = "inertia.xy"\nvalues = [1.0]\n',
     "use engine.inertia.xy"),
    ('example = "v6-diesel"\n[monte_carlo]\nsamples = 0\n', "samples = N"),
    ('example = "v6-diesel"\nbase = "x.toml"\n', "exactly one of 'base'"),
    ('example = "v6-diesel"\n[doe]\n[[doe.parameters]]\nname = "mount1.rates.compression"\nvalues = [-1.0]\n', "not physical"),
])
def test_bad_study(tmp_path, body, pattern):
    with pytest.raises(InputError, match=pattern):
        read_study(write_study(tmp_path, body))


def test_file_batch_with_a_failing_case(tmp_path, v6, capsys):
    good = tmp_path / "a.toml"
    good.write_text(format_toml(v6))
    bad = tmp_path / "b.toml"
    bad.write_text(format_toml(v6).replace("mass = 276.7", "mass = -1.0"))
    legacy = ROOT / "engsim" / "examples" / "v6-diesel" / "INPUT.2"
    code = main(["batch", str(tmp_path / "*.toml"), str(legacy), "-o", str(tmp_path / "out"), "--workers", "2"])
    out, err = capsys.readouterr()
    assert code == 1 and "1 failed" in out and "\r" not in err  # off a terminal: lines, never \r
    assert all(line.startswith("batch: ") for line in err.splitlines())  # (none when it ends within 2 s)
    recs = {Path(r["source"]).name: r for r in read_results(tmp_path / "out")}
    assert recs["b.toml"]["status"] == "failed" and "mass must be positive" in recs["b.toml"]["error"]
    assert recs["a.toml"]["status"] == "ok" and recs["INPUT.2"]["status"] == "ok"
    np.testing.assert_allclose(recs["a.toml"]["frequencies_hz"], recs["INPUT.2"]["frequencies_hz"], rtol=1e-12)


@pytest.mark.slow  # over ~10 s on the 2-core machine; runs in make test
def test_dask_local_cluster_equals_local_pool(tmp_path, v6):
    pytest.importorskip("distributed")
    study = read_study(write_study(tmp_path, MC.format(n=4, dist="uniform")))
    local = workflow.run_batch(tmp_path / "local", studies=[study], verify=True, executor=batch.LocalExecutor(2))
    with batch.make_executor("local:2") as ex:
        assert isinstance(ex, batch.DaskExecutor) and ex.workers == 2
        dask = workflow.run_batch(tmp_path / "dask", studies=[study], verify=True, executor=ex)
    assert local.failed == dask.failed == 0
    a = {r["key"]: r for r in read_results(tmp_path / "local")}
    b = {r["key"]: r for r in read_results(tmp_path / "dask")}
    assert a.keys() == b.keys() and len(a) == 4
    for k in a:
        # the same eigensolver in other processes: equal to a few ulps.  Bit for bit on the locked versions; on
        # the lowest (numpy 1.24's OpenBLAS, distributed 2023.1, whose nanny gives its workers one BLAS thread)
        # the summation order differs: 9e-16 relative measured
        np.testing.assert_allclose(a[k]["frequencies_hz"], b[k]["frequencies_hz"], rtol=1e-14, atol=0)
        va, vb = a[k]["verify"], b[k]["verify"]
        assert va["passed"] and vb["passed"] and va["failures"] == vb["failures"]
        for name in ("max_rel_error", "max_blind_rel_error", "min_mac", "static_rel_error", "damping_rel_error"):
            # same computation in other processes: equal up to BLAS summation order in ERA's SVD
            assert va[name] == pytest.approx(vb[name], rel=1e-6, abs=1e-12)


def test_resume_after_sigkill(tmp_path):
    study = write_study(tmp_path, MC.format(n=6, dist="uniform"))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "engsim", "batch", "--study", str(study), "-o", str(out), "--verify", "--workers", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    results = out / "results.jsonl"
    deadline = time.time() + 120
    while time.time() < deadline and (not results.exists() or results.read_text().count("\n") < 2):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    partial = read_results(out)
    assert 2 <= len(partial) < 6, "the batch should have been killed midway"
    res = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert f"{len(partial)} already done" in res.stdout
    final = read_results(out)
    assert len(final) == 6 and len({r["key"] for r in final}) == 6
    assert [r["key"] for r in final[:len(partial)]] == [r["key"] for r in partial]  # nothing lost or rewritten


def test_resume_drops_a_cut_line(tmp_path):
    study = read_study(write_study(tmp_path, MC.format(n=10, dist="uniform")))
    batch.run_batch(tmp_path / "out", studies=[study])
    path = tmp_path / "out" / "results.jsonl"
    text = path.read_text()
    cut = text[: text.index("\n", len(text) // 2) + 40]  # a crash in the middle of a line
    path.write_text(cut)
    whole = cut.count("\n")
    s = batch.run_batch(tmp_path / "out", studies=[study], resume=True)
    recs = read_results(tmp_path / "out")
    assert len(recs) == 10 and len({r["key"] for r in recs}) == 10
    assert s.skipped == whole and s.done == 10 - whole


def test_bad_scheduler(capsys, tmp_path):
    assert main(["batch", "--example-free", "-o", str(tmp_path)]) == 2
    capsys.readouterr()
    study = write_study(tmp_path, MC.format(n=2, dist="uniform"))
    assert main(["batch", "--study", str(study), "-o", str(tmp_path / "o"), "--scheduler", "ftp://x"]) == 2
    assert "expected tcp://HOST:PORT or local:N" in capsys.readouterr().err
    assert main(["batch", str(tmp_path / "*.nothing"), "-o", str(tmp_path / "o")]) == 2
    capsys.readouterr()
    # a worker count that is no number (a ValueError traceback before) or that would start 100,000 processes
    for bad in ("local:abc", "local:0", "local:100000", "tcp://", "tcp://host"):
        assert main(["batch", "--study", str(study), "-o", str(tmp_path / "o"), "--scheduler", bad]) == 2, bad
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--scheduler" in err[0], (bad, err)
    assert not (tmp_path / "o").exists()


def test_batch_animate_writes_videos(tmp_path, v6):
    import imageio.v3 as iio
    f = tmp_path / "e.toml"
    f.write_text(format_toml(v6))
    s = workflow.run_batch(tmp_path / "out", files=[f], animate=True, executor=batch.LocalExecutor(1))
    assert s.failed == 0
    rec = read_results(tmp_path / "out")[0]
    videos = sorted(Path(rec["videos"]).iterdir())
    assert [v.name for v in videos] == [f"mode{i}.mp4" for i in range(1, 7)]
    assert iio.imread(videos[0]).shape == (48, 360, 640, 3)


def test_summary_csv_same_after_resume(tmp_path):
    """The vectorized path formats its CSV rows itself; a resumed run formats them
    from the stored records: both must give the same file."""
    study = read_study(write_study(tmp_path, MC.format(n=30, dist="uniform")))
    batch.run_batch(tmp_path / "out", studies=[study])
    first = (tmp_path / "out" / "summary.csv").read_text()
    s = batch.run_batch(tmp_path / "out", studies=[study], resume=True)
    assert s.skipped == 30 and s.done == 0
    assert (tmp_path / "out" / "summary.csv").read_text() == first
    import csv
    rows = list(csv.DictReader(first.splitlines()))
    rec = read_results(tmp_path / "out")[3]
    row = next(r for r in rows if r["key"] == rec["key"])
    assert float(row["f4_hz"]) == rec["frequencies_hz"][3] and row["mode2_dominant"] == rec["dominant_dof"][1]


def test_nearly_free_case_is_rejected_by_the_vectorized_path_and_by_solve(tmp_path, capsys):
    # the case: mounts 2-4 scaled by 1e-13 leave one mount: a rigid-body mode is free
    body = 'example = "v6-diesel"\n[doe]\n' + "".join(
        f'[[doe.parameters]]\nname = "mount{i}.rates"\nscale = [1.0, 1e-13]\n' for i in (2, 3, 4))
    study = read_study(write_study(tmp_path, body))
    assert len(study) == 8
    s = batch.run_batch(tmp_path / "vec", studies=[study])
    vec = {r["label"]: r for r in read_results(tmp_path / "vec")}
    # the per-case path (what --verify and --animate cases run first): engsim.solve on each system
    one = {r["label"]: r for r in map(batch.run_case, batch.study_tasks(study, batch.BatchOptions()))}
    # one mount left, or two (free to turn about the line through them): singular; three or four: fine
    bad = [lab for lab in vec if lab.count("x1e-13") >= 2]
    assert len(bad) == 4 and s.failed == 4
    for lab in vec:
        assert vec[lab]["status"] == one[lab]["status"]
        assert vec[lab].get("error") == one[lab].get("error")
    assert all("singular" in vec[lab]["error"] for lab in bad)
    with pytest.raises(engsim.ModelError, match="singular"):
        engsim.solve(study.system(study.arrays.labels.index(bad[0])))
    from engsim.cli import main
    assert main(["batch", "--study", str(tmp_path / "s.study.toml"), "-o", str(tmp_path / "cli")]) == 1
    assert "4 failed" in capsys.readouterr().out


def test_cradle_study_vectorized_equals_per_case_solve(tmp_path):
    study = read_study(write_study(tmp_path, """example = "v6-diesel-cradle"
[doe]
type = "latin-hypercube"
samples = 12
seed = 5
[[doe.parameters]]
name = "cradle.mass"
range = [25.0, 60.0]
[[doe.parameters]]
name = "cradle3.rates"
scale = [0.5, 2.0]
[[doe.parameters]]
name = "mount2.position.z"
range = [0.38, 0.44]
[monte_carlo]
samples = 3
seed = 1
[[monte_carlo.parameters]]
name = "engine.mass"
tolerance_percent = 5
"""))
    assert len(study) == 36 and study.arrays.layout.n_bodies == 2
    assert study.parameters.names[:2] == ("cradle.mass", "cradle3.rates.compression")
    s = batch.run_batch(tmp_path / "out", studies=[study])
    assert s.failed == 0
    recs = {r["label"]: r for r in read_results(tmp_path / "out")}
    for i in (0, 17, 35):
        sol = engsim.solve(study.system(i))
        rec = recs[study.arrays.labels[i]]
        assert len(rec["frequencies_hz"]) == 12 and len(rec["static"]) == 12
        np.testing.assert_allclose(rec["frequencies_hz"], sol.frequencies_hz, rtol=1e-10)
        np.testing.assert_allclose(rec["static"], sol.static.x, rtol=1e-9, atol=1e-15)
        assert rec["dominant_dof"] == [d for d, _ in sol.dominant_dof]
    masses = study.arrays.mass[:, 0] / study.base.body.mass
    assert 0.8 < masses.min() and masses.max() < 1.2 and masses.std() > 0.005
    header = (tmp_path / "out" / "summary.csv").read_text().splitlines()[0].split(",")
    assert "f12_hz" in header and "mode12_dominant" in header


# ---- a batch never loses or duplicates a result ---------------------------------------------------------------


def test_second_run_on_a_busy_folder_is_refused(tmp_path, capsys, v6):
    from engsim.cli import main
    f = tmp_path / "e.toml"
    f.write_text(format_toml(v6))
    holder = batch.ResultsFile(tmp_path / "out" / "results.jsonl", resume=False)  # a run in progress
    holder.append({"key": "k1", "status": "ok"})
    try:
        code = main(["batch", str(f), "-o", str(tmp_path / "out")])
        err = capsys.readouterr().err
        assert code == 2 and f"in use by another engsim batch (pid {os.getpid()})" in err
        assert err.count("\n") == 1 and "Traceback" not in err
        with pytest.raises(engsim.OptionError):
            batch.ResultsFile(tmp_path / "out" / "results.jsonl", resume=True)  # an exclusive run: no sharing
    finally:
        holder.close()
    assert (tmp_path / "out" / "results.jsonl").read_text() == '{"key": "k1", "status": "ok"}\n'  # not deleted


def _claim_in_child(path, keys, ready, release):
    rf = batch.ResultsFile(path, resume=True)
    rf.claim(keys)
    ready.set()
    release.wait(30)
    os._exit(0)  # dies without appending: its claims are void


def test_resume_runs_share_the_work_and_dead_claims_are_void(tmp_path):
    import multiprocessing
    ctx = multiprocessing.get_context("fork")
    path = tmp_path / "out" / "results.jsonl"
    keys = [f"k{i}" for i in range(10)]
    ready, release = ctx.Event(), ctx.Event()
    child = ctx.Process(target=_claim_in_child, args=(path, keys[:4], ready, release))
    child.start()
    assert ready.wait(30)
    mine = batch.ResultsFile(path, resume=True)  # shared with the child: both --resume
    assert mine.claim(keys) == keys[4:]  # the child's four are taken while it lives
    mine.append_lines([{"key": k} for k in keys[4:]], [json.dumps({"key": k}) for k in keys[4:]])
    release.set()
    child.join(30)
    assert mine.claim(keys) == keys[:4]  # the child died without results: its claims are void
    mine.close()


def test_two_resume_batches_at_once_give_every_case_once(tmp_path):
    import subprocess
    import sys
    study = write_study(tmp_path, MC.format(n=300, dist="uniform"))
    cmd = [sys.executable, "-m", "engsim", "batch", "--study", str(study), "-o", str(tmp_path / "out"), "--resume"]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE) for _ in range(2)]
    outs = [p.communicate(timeout=120) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    keys = [r["key"] for r in read_results(tmp_path / "out")]
    assert len(keys) == len(set(keys)) == 300
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["cases"] == 300
    data = (tmp_path / "out" / "results.jsonl").read_bytes()
    import hashlib
    assert summary["summarizes"]["results.jsonl"] == {"lines": 300, "sha256": hashlib.sha256(data).hexdigest()}
    csv = (tmp_path / "out" / "summary.csv").read_bytes()
    assert summary["summarizes"]["files"]["summary.csv"] == hashlib.sha256(csv).hexdigest()


def test_resume_keeps_every_intact_line_around_a_corrupt_one(tmp_path):
    study = read_study(write_study(tmp_path, MC.format(n=20, dist="uniform")))
    batch.run_batch(tmp_path / "out", studies=[study])
    path = tmp_path / "out" / "results.jsonl"
    lines = path.read_bytes().splitlines(keepends=True)
    lines[5] = b'{"key": "garbage, cut\n'
    path.write_bytes(b"".join(lines) + b'{"key": "cut by a cra')
    s = batch.run_batch(tmp_path / "out", studies=[study], resume=True)
    assert s.skipped == 19 and s.done == 1  # only the corrupt line's case runs again
    keys = [json.loads(ln)["key"] for ln in path.read_bytes().splitlines() if ln != lines[5].rstrip()]
    assert len(keys) == len(set(keys)) == 20


def test_workers_die_with_the_batch_process(tmp_path):
    import signal
    import subprocess
    import sys
    import time as _time
    study = write_study(tmp_path, MC.format(n=40, dist="uniform"))
    proc = subprocess.Popen([sys.executable, "-m", "engsim", "batch", "--study", str(study), "-o",
                             str(tmp_path / "out"), "--verify", "--workers", "2"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def children():
        out = []
        for d in Path("/proc").iterdir():
            if d.name.isdigit():
                try:
                    if int((d / "stat").read_text().rsplit(")", 1)[1].split()[1]) == proc.pid:
                        out.append(int(d.name))
                except (OSError, IndexError, ValueError):
                    pass
        return out

    deadline = _time.time() + 60
    kids = []
    while len(kids) < 2 and _time.time() < deadline:
        _time.sleep(0.2)
        kids = children()
    assert len(kids) >= 2, "the pool did not start"
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    _time.sleep(1.0)
    alive = [k for k in kids if Path(f"/proc/{k}").exists() and "Z" not in
             (Path(f"/proc/{k}/stat").read_text().rsplit(")", 1)[1].split()[0] if Path(f"/proc/{k}/stat").exists() else "Z")]
    assert alive == []


FREE_DOE = 'example = "v6-diesel"\n[doe]\n' + "".join(
    f'[[doe.parameters]]\nname = "mount{i}.rates"\nscale = [1.0, 1e-13]\n' for i in (2, 3, 4))


def _csv_rows(path):
    import csv
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _assert_parquet_is_the_csv(outdir):
    """summary.parquet holds summary.csv's rows: text the same (empty = null), numbers the same doubles
    (the CSV's shortest round-trip text reads back exactly), verify columns typed."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    table = pq.read_table(outdir / "summary.parquet")
    rows = _csv_rows(outdir / "summary.csv")
    assert table.column_names == list(rows[0])
    assert table.num_rows == len(rows)
    cols = table.to_pydict()
    for name, values in cols.items():
        typ = table.schema.field(name).type
        for row, v in zip(rows, values):
            text = row[name]
            if typ == pa.float64():
                assert (v is None and text == "") or float(text) == v, (name, text, v)
            elif typ == pa.bool_():
                assert v is None and text == ""  # no case ran a verification
            else:
                assert typ == pa.string() and (v or "") == text, (name, text, v)
    return table


def test_summaries_written_as_the_run_goes_equal_those_written_from_the_table(tmp_path, monkeypatch):
    """A fresh one-study run writes summary.csv and summary.parquet chunk by chunk (the streamed path);
    a resumed run writes them from the stored records: the same CSV bytes, the same Parquet table,
    each holding the CSV's values, failed cases included; summary.json vouches for the files as written."""
    import hashlib
    monkeypatch.setattr(vectorized, "ANALYTIC_CHUNK", 3)  # chunks of three: failed and good cases mixed
    study = read_study(write_study(tmp_path, FREE_DOE))
    out = tmp_path / "out"
    s = batch.run_batch(out, studies=[study])
    assert s.failed == 4 and s.done == 8
    first_csv = (out / "summary.csv").read_bytes()
    streamed = _assert_parquet_is_the_csv(out)
    assert sorted(p.name for p in out.iterdir()) == [".batch.lock", "results.jsonl", "summary.csv", "summary.json",
                                                   "summary.parquet"]  # no temporary file left
    import pyarrow.parquet as pq
    assert pq.ParquetFile(out / "summary.parquet").num_row_groups == 3  # one per chunk: it was streamed
    summary = json.loads((out / "summary.json").read_text())
    data = (out / "results.jsonl").read_bytes()
    assert summary["summarizes"]["results.jsonl"] == {"lines": 8, "sha256": hashlib.sha256(data).hexdigest()}
    assert summary["summarizes"]["files"] == {
        name: hashlib.sha256((out / name).read_bytes()).hexdigest() for name in ("summary.csv", "summary.parquet")}
    failed = [r for r in _csv_rows(out / "summary.csv") if r["status"] == "failed"]
    assert len(failed) == 4 and all("singular" in r["error"] and r["f1_hz"] == "" for r in failed)

    s = batch.run_batch(out, studies=[study], resume=True)  # every case done: summaries from the records
    assert s.skipped == 8 and s.done == 0
    assert (out / "summary.csv").read_bytes() == first_csv
    resumed = _assert_parquet_is_the_csv(out)
    assert pq.ParquetFile(out / "summary.parquet").num_row_groups == 1
    assert resumed.schema == streamed.schema and resumed.equals(streamed)


def test_a_full_disk_while_streaming_summaries_names_the_file_and_leaves_no_summary(tmp_path, monkeypatch):
    import errno
    monkeypatch.setattr(vectorized, "ANALYTIC_CHUNK", 3)
    study = read_study(write_study(tmp_path, MC.format(n=12, dist="uniform")))
    out = tmp_path / "out"
    batch.run_batch(out, studies=[study])  # a previous run's summaries in the folder
    (out / ".summary.csv.stale.tmp.csv").write_text("left by a run killed while writing")
    calls = []
    real = summaries.SummaryStream._csv_write

    class FullDisk:  # the file object once the disk is full
        def __init__(self, fh):
            self.fh = fh

        def write(self, data):
            raise OSError(errno.ENOSPC, "No space left on device")

        def __getattr__(self, name):
            return getattr(self.fh, name)

    def full(self, data):
        calls.append(len(data))
        if len(calls) == 3:  # the header, the first chunk, then the disk is full
            self._csv_fh = FullDisk(self._csv_fh)
        real(self, data)

    monkeypatch.setattr(summaries.SummaryStream, "_csv_write", full)
    with pytest.raises(OSError) as info:
        batch.run_batch(out, studies=[study], overwrite=True)  # the previous run's results replaced
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(out / "summary.csv")
    # the new run's results stay; no summary of the previous run beside them, no temporary file
    assert sorted(p.name for p in out.iterdir()) == [".batch.lock", "results.jsonl"]


def test_batch_progress_off_a_terminal_is_lines_and_the_end_names_every_file(tmp_path, monkeypatch, capsys):
    from engsim import cli
    monkeypatch.setattr(cli._Progress, "DELAY_S", 0.0)
    monkeypatch.setattr(vectorized, "ANALYTIC_CHUNK", 8)
    study = write_study(tmp_path, MC.format(n=40, dist="uniform"))
    assert main(["batch", "--study", str(study), "-o", str(tmp_path / "out")]) == 0
    io = capsys.readouterr()
    assert "\r" not in io.err
    lines = io.err.splitlines()
    assert lines[0].startswith("batch: 8/40 cases (0 failed,") and lines[-1].startswith("batch: 40/40 cases")
    assert len(lines) == 2  # one line for the stage, one at its end (the calls came faster than LINE_EVERY_S)
    assert ("results.jsonl, summary.csv, summary.parquet, summary.json" in io.out.splitlines()[0])


def test_without_pyarrow_the_summaries_are_the_csv_and_json(tmp_path, monkeypatch):
    monkeypatch.setattr(summaries, "pyarrow_modules", lambda: None)
    monkeypatch.setattr(vectorized, "ANALYTIC_CHUNK", 4)
    study = read_study(write_study(tmp_path, MC.format(n=10, dist="uniform")))
    out = tmp_path / "out"
    for resume in (False, True):  # streamed, then from the records
        batch.run_batch(out, studies=[study], resume=resume)
        assert sorted(p.name for p in out.iterdir()) == [".batch.lock", "results.jsonl", "summary.csv", "summary.json"]
        summary = json.loads((out / "summary.json").read_text())
        assert list(summary["summarizes"]["files"]) == ["summary.csv"]
        assert len(_csv_rows(out / "summary.csv")) == 10


def test_after_a_write_error_results_jsonl_holds_a_prefix_of_the_run(tmp_path, monkeypatch):
    """A write error on the background writer (the second chunk's, while later chunks queue behind a slow
    first one) stops every write after it: the file holds the first chunk only, never later chunks
    after a gap; the run raises the error naming the file."""
    import errno
    monkeypatch.setattr(vectorized, "ANALYTIC_CHUNK", 4)
    study = read_study(write_study(tmp_path, MC.format(n=40, dist="uniform")))
    real, calls = batch.ResultsFile._write_now, []

    def flaky(self, data, lines):
        calls.append(lines)
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device", str(self.path))
        time.sleep(0.3 if len(calls) == 1 else 0)  # the next chunks queue up meanwhile
        real(self, data, lines)

    monkeypatch.setattr(batch.ResultsFile, "_write_now", flaky)
    with pytest.raises(OSError) as info:
        batch.run_batch(tmp_path / "out", studies=[study])
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(tmp_path / "out" / "results.jsonl")
    labels = [r["label"] for r in read_results(tmp_path / "out")]
    assert labels == [f"{study.arrays.labels[i]}" for i in range(4)]  # the first chunk, nothing after the gap
    assert len(calls) == 2  # no write ran after the failed one
    assert not (tmp_path / "out" / "summary.csv").exists()


def test_a_summary_stream_that_cannot_start_names_the_error_and_cleans_up(tmp_path, monkeypatch):
    """The streamed summaries' temporary file cannot be made (a full disk): the run raises that error
    (naming summary.csv), closes results.jsonl (the folder can be used again at once) and leaves the
    garbage collector on."""
    import errno
    import gc
    from engsim.io import atomic
    study = read_study(write_study(tmp_path, MC.format(n=10, dist="uniform")))

    def full(self):
        raise OSError(errno.ENOSPC, "No space left on device", str(self.path))

    monkeypatch.setattr(atomic.atomic_path, "__enter__", full)
    with pytest.raises(OSError) as info:
        batch.run_batch(tmp_path / "out", studies=[study])
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(tmp_path / "out" / "summary.csv")
    assert gc.isenabled()
    monkeypatch.undo()
    s = batch.run_batch(tmp_path / "out", studies=[study])  # the lock was given back
    assert s.done == 10 and s.failed == 0


def test_the_background_writer_keeps_its_first_error_and_runs_nothing_after_it():
    """Background's contract, deterministically (the integration test above depends on thread timing):
    once a job failed, every later submit and join raises that error and no job runs again."""
    from engsim.util.background import Background
    bg = Background()
    ran = []
    bg.submit(lambda: ran.append(1))
    bg.submit(lambda: 1 / 0)
    deadline = time.monotonic() + 10
    while bg.error is None and time.monotonic() < deadline:
        time.sleep(0.001)
    for _ in range(2):
        with pytest.raises(ZeroDivisionError):
            bg.submit(lambda: ran.append(2))
    with pytest.raises(ZeroDivisionError):
        bg.join()
    with pytest.raises(ZeroDivisionError):
        bg.join()
    assert ran == [1]


def test_a_resumed_run_removes_what_a_killed_runs_summary_stream_left(tmp_path):
    """Temporary files of a summary stream are named by their process: --resume (which may run beside other
    live --resume runs) removes those of a dead process only."""
    study = read_study(write_study(tmp_path, MC.format(n=10, dist="uniform")))
    out = tmp_path / "out"
    batch.run_batch(out, studies=[study])
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()  # a pid that is gone
    dead = out / f".summary.csv.stream-{child.pid}.x1y2.tmp.csv"
    live = out / f".summary.parquet.stream-{os.getppid()}.z3.tmp.parquet"  # a live process (pytest's parent)
    dead.write_text("partial")
    live.write_text("partial")
    batch.run_batch(out, studies=[study], resume=True)
    assert not dead.exists() and live.exists()


@pytest.mark.parametrize("body, field, line", [
    ('example = "v6-diesel"\n[monte_carlo]\nsamples = 1000000000\n', "monte_carlo.samples", 3),
    ('example = "v6-diesel"\n[doe]\ntype = "latin-hypercube"\nsamples = 100000001\n[[doe.parameters]]\n'
     'name = "mount1.rates"\nscale = [0.9, 1.1]\n', "doe.samples", 4),
    ('example = "v6-diesel"\n[doe]\n' + "".join(f'[[doe.parameters]]\nname = "mount{i}.rates"\nscale = [{", ".join(["1.0"] * 101)}]\n'
                                                for i in (1, 2, 3, 4)), "doe.parameters", 3),  # 101^4 = 1.04e8
    ('example = "v6-diesel"\n[doe]\n[[doe.parameters]]\nname = "mount1.rates"\nscale = [0.9, 1.0, 1.1]\n'
     '[monte_carlo]\nsamples = 40000000\n', "monte_carlo.samples", 7),  # 3 DOE cases x 40,000,000
])
def test_a_study_of_too_many_cases_is_refused_before_any_is_made(tmp_path, capsys, body, field, line):
    """MAX_STUDY_CASES (engsim.io.limits), checked from the counts before anything is allocated (a
    billion-sample study used to run out of memory): one located line, exit 2, no output folder."""
    study = write_study(tmp_path, body)
    t0 = time.perf_counter()
    with pytest.raises(InputError) as info:
        read_study(study)
    assert time.perf_counter() - t0 < 5  # refused from the counts, not after building them
    assert info.value.field == field and info.value.line == line and "more than the limit" in str(info.value)
    assert main(["batch", "--study", str(study), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"more than the limit of {limits.MAX_STUDY_CASES:,}" in err[0]
    assert not (tmp_path / "out").exists()


def test_per_case_study_tasks_make_their_systems_when_drawn(tmp_path):
    """A study run case by case (--verify, --animate, --case) holds keys until the executor draws a case:
    the lazy tasks carry no system; each one drawn is the study's own system of that case."""
    study = read_study(write_study(tmp_path, MC.format(n=5, dist="uniform")))
    makers = {}
    lazy = tasks.lazy_study_tasks(study, batch.BatchOptions(), makers)
    eager = batch.study_tasks(study, batch.BatchOptions())
    assert [t.key for t in lazy] == [t.key for t in eager] and all(t.system is None for t in lazy)
    assert [makers[t.key][0].system(makers[t.key][1]) for t in lazy] == [t.system for t in eager]


@pytest.mark.parametrize("workers", ["0", "-3", "100000"])
def test_a_pool_size_out_of_range_is_refused(tmp_path, capsys, workers):
    """--workers 100000 forked until the machine stalled: the pool size is 1..MAX_LOCAL_WORKERS."""
    code = main(["batch", str(ROOT / "engsim" / "examples" / "v6-diesel" / "INPUT.2"), "-o", str(tmp_path / "out"),
                 "--workers", workers])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and f"1..{batch.MAX_LOCAL_WORKERS}" in err[0]
    assert not (tmp_path / "out").exists()

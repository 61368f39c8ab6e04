"""Large studies: the streamed batch (cases generated, solved and written chunk by chunk) and
``results="summary"`` (summary.json alone): the same summary whatever is written and however the cases
are chunked, quantiles exact against numpy on the whole column, nothing held per case."""

from __future__ import annotations

import errno
import json
from pathlib import Path

import numpy as np
import pytest

from engsim.analysis import kernel
from engsim.cli import main
from engsim.errors import InputError, OptionError
from engsim.studies import batch
from engsim.studies.batch import vectorized
from engsim.studies.design import Study, read_study

#: The rates of every mount scaled: a Monte Carlo on the bundled example, with both kinds of target.
MC = """example = "v6-diesel"
[monte_carlo]
samples = {n}
seed = 11
distribution = "normal"
rate_tolerance_percent = 30
[targets]
min_dominant_ke_percent = 60
frequency_band_hz = [5.0, 15.0]
"""

#: A DOE whose second level makes three mounts (almost) rate-free: a singular stiffness, failed cases
#: among good ones; a Monte Carlo of named parameters on top of each point.
FAILING = ('example = "v6-diesel"\n[doe]\n'
           + "".join(f'[[doe.parameters]]\nname = "mount{i}.rates"\nscale = [1.0, 1e-13]\n' for i in (2, 3, 4))
           + '[monte_carlo]\nsamples = 5\nseed = 3\ndistribution = "uniform"\n'
           + '[[monte_carlo.parameters]]\nname = "engine.mass"\ntolerance_percent = 5\n'
           + '[targets]\nmin_dominant_ke_percent = 60\n')

#: Relative difference allowed between the numbers of one case solved in chunks of different sizes: the
#: matrix products' rounding depends on how many rows a product has (BLAS blocking), a few ulp of values
#: of order 1-100; 1e-12 is a thousand times that and far below any printed digit.
CHUNK_RTOL = 1e-12


def study_file(tmp_path, text, name="s.study.toml"):
    p = Path(tmp_path) / name
    p.write_text(text)
    return p


def lines(outdir):
    return [json.loads(x) for x in (Path(outdir) / "results.jsonl").read_text().splitlines()]


def summary(outdir):
    return json.loads((Path(outdir) / "summary.json").read_text())


@pytest.mark.parametrize("text", [MC.format(n=61), FAILING], ids=["rates", "failing-doe-and-parameters"])
def test_summary_alone_is_the_full_runs_summary_exactly(tmp_path, monkeypatch, text):
    monkeypatch.setattr(vectorized, "ANALYTIC_CHUNK", 7)  # several chunks, the last one short
    study = read_study(study_file(tmp_path, text))
    full = batch.run_batch(tmp_path / "full", studies=[study])
    alone = batch.run_batch(tmp_path / "alone", studies=[study], results="summary")
    assert sorted(p.name for p in (tmp_path / "alone").iterdir()) == [".batch.lock", "summary.json"]
    a, b = summary(tmp_path / "full"), summary(tmp_path / "alone")
    assert "summarizes" in a and "summarizes" not in b
    a.pop("summarizes")
    assert a == b  # the same numbers, bit for bit (JSON keeps a float's shortest round-trip text)
    assert (full.total, full.failed, full.stats, full.targets) == (alone.total, alone.failed, alone.stats,
                                                                  alone.targets)
    assert alone.done == len(study) and alone.skipped == 0


def test_quantiles_and_target_shares_are_numpys_on_the_whole_columns(tmp_path, monkeypatch):
    """summary.json's statistics against numpy on every case's column at once (read back from
    results.jsonl, the numbers as written), the target shares counted here."""
    monkeypatch.setattr(vectorized, "ANALYTIC_CHUNK", 9)
    study = read_study(study_file(tmp_path, FAILING))
    batch.run_batch(tmp_path / "out", studies=[study])
    recs = lines(tmp_path / "out")
    ok = [r for r in recs if r["status"] == "ok"]
    assert 0 < len(ok) < len(recs)  # failed cases among them
    freq = np.array([r["frequencies_hz"] for r in ok])
    s = summary(tmp_path / "out")
    assert s["cases"] == len(recs) and s["failed"] == len(recs) - len(ok)
    for j in range(6):
        col = freq[:, j]
        assert s["frequency_stats"][f"mode{j + 1}_hz"] == {
            "min": col.min(), "p5": np.percentile(col, 5), "median": np.median(col), "p95": np.percentile(col, 95),
            "max": col.max()}
    ke = np.array([r["dominant_ke_percent"] for r in ok])
    share = s["targets"]["dominant_ke_ge_60_percent"]
    assert share["all_modes"] == sum(bool(all(row >= 60)) for row in ke) / len(ok)
    assert share["per_mode"] == [sum(bool(v >= 60) for v in ke[:, j]) / len(ok) for j in range(6)]


def test_quantiles_of_a_study_of_several_chunks_equal_numpys_of_the_whole_column(tmp_path):
    """The column spilled chunk by chunk and read back: np.percentile / np.median of the whole column
    (linear interpolation), exactly, on an even and an odd number of values."""
    from engsim.studies.batch.stream import SummaryColumns
    rng = np.random.default_rng(5)
    for n in (1000, 1001):
        freq = rng.lognormal(2.0, 0.5, (n, 6))
        ok = rng.random(n) > 0.1
        cols = SummaryColumns(tmp_path, 6, {})
        for start in range(0, n, 97):
            cols.add(ok[start:start + 97], freq[start:start + 97], freq[start:start + 97])
        stats, _ = cols.finish()
        assert not list(Path(tmp_path).glob(".summary.*"))  # the temporary columns removed
        for j in range(6):
            col = freq[ok, j]
            assert stats[f"mode{j + 1}_hz"] == {"min": col.min(), "p5": np.percentile(col, 5),
                                                "median": np.median(col), "p95": np.percentile(col, 95),
                                                "max": col.max()}


@pytest.mark.parametrize("text", [MC.format(n=45), FAILING], ids=["rates", "failing-doe-and-parameters"])
def test_a_studys_chunks_are_its_cases_whatever_their_size(tmp_path, text):
    """The Monte Carlo's random draws are made row after row: chunks of any size are the cases of the
    whole study, exactly (values and labels)."""
    whole = read_study(study_file(tmp_path, text)).arrays
    for size in (1, 4, 45, 1000):
        parts = list(read_study(study_file(tmp_path, text)).chunks(size))
        assert [start for start, _ in parts] == list(range(0, len(whole), size))
        assert [lab for _, a in parts for lab in a.labels] == whole.labels
        for f in ("mass", "inertia", "cg", "positions", "rates", "angles", "viscous", "structural"):
            assert np.array_equal(np.concatenate([getattr(a, f) for _, a in parts]), getattr(whole, f)), f


def test_chunked_and_unchunked_runs_give_the_same_results(tmp_path, monkeypatch):
    study = read_study(study_file(tmp_path, FAILING))
    runs = {}
    for cap in (4, vectorized.ANALYTIC_CHUNK):
        monkeypatch.setattr(vectorized, "ANALYTIC_CHUNK", cap)
        batch.run_batch(tmp_path / f"c{cap}", studies=[study])
        runs[cap] = lines(tmp_path / f"c{cap}")
    a, b = runs.values()
    assert [(r["key"], r["label"], r["status"]) for r in a] == [(r["key"], r["label"], r["status"]) for r in b]
    for r, s in zip(a, b):
        for k in ("frequencies_hz", "dominant_ke_percent", "static_cg"):
            if r["status"] == "ok":
                np.testing.assert_allclose(r[k], s[k], rtol=CHUNK_RTOL, atol=0)
        assert r.get("dominant_dof") == s.get("dominant_dof")
    sa, sb = summary(tmp_path / "c4"), summary(tmp_path / f"c{vectorized.ANALYTIC_CHUNK}")
    assert (sa["cases"], sa["failed"], sa["targets"]) == (sb["cases"], sb["failed"], sb["targets"])
    for mode, st in sa["frequency_stats"].items():
        for q, v in st.items():
            assert v == pytest.approx(sb["frequency_stats"][mode][q], rel=CHUNK_RTOL, abs=0)


@pytest.mark.parametrize("results", ["full", "summary"])
def test_a_streamed_run_holds_a_chunk_at_a_time_and_never_the_whole_study(tmp_path, monkeypatch, results):
    """The memory bound as a property of the code: the kernel is handed chunks of at most the chunk size
    (chosen from the system's size, the same for 40 or 400 cases), the study is never made whole, and
    no case is kept as a record."""
    monkeypatch.setattr(vectorized, "ANALYTIC_CHUNK", 16)
    monkeypatch.setattr(Study, "arrays", property(lambda self: pytest.fail("the whole study was made")))
    sizes, real = [], kernel.solve_batch

    def spy(arrays, **kw):
        sizes.append(len(arrays))
        return real(arrays, **kw)

    monkeypatch.setattr(kernel, "solve_batch", spy)
    marked = []
    real_append = batch.ResultsFile.append_text
    monkeypatch.setattr(batch.ResultsFile, "append_text",
                        lambda self, text, *, keys, mark=True: (marked.append(mark), real_append(self, text, keys=keys,
                                                                                                   mark=mark))[1])
    for n in (40, 400):
        sizes.clear()
        study = read_study(study_file(tmp_path, MC.format(n=n)))
        s = batch.run_batch(tmp_path / f"{results}{n}", studies=[study], results=results)
        assert s.done == n and sum(sizes) == n
        assert max(sizes) == vectorized.chunk_cases(study.layout) == 16
    assert not any(marked)  # appended lines, never kept per case (results="summary": nothing appended)
    assert vectorized.chunk_cases.__code__.co_varnames[:2] == ("layout", "memory")  # no case count to depend on


def test_chunk_size_is_chosen_from_memory(monkeypatch):
    """More memory per case (a larger system) -> fewer cases per chunk; never more than the cap, never
    fewer than 64; the chunk's estimated memory within the budget whenever above the floor."""
    from engsim.model.arrays import SystemArrays
    import engsim
    small = SystemArrays.from_system(engsim.read_input(engsim.example_path("v6-diesel"))).layout
    for memory in (1, 2**20, 8 * 2**20, 48 * 2**20, 2**40):
        n = vectorized.chunk_cases(small, memory)
        assert 64 <= n <= vectorized.ANALYTIC_CHUNK
        assert n == 64 or n == vectorized.ANALYTIC_CHUNK or n * vectorized.case_bytes(small) <= memory


def test_summary_alone_refuses_what_it_cannot_do_and_replaces_only_when_told(tmp_path):
    study = read_study(study_file(tmp_path, MC.format(n=10)))
    with pytest.raises(OptionError, match="resume"):
        batch.run_batch(tmp_path / "a", studies=[study], results="summary", resume=True)
    with pytest.raises(OptionError, match="input files"):
        batch.run_batch(tmp_path / "a", studies=[study], files=[tmp_path / "x.toml"], results="summary")
    with pytest.raises(OptionError, match="results='all'"):
        batch.run_batch(tmp_path / "a", studies=[study], results="all")
    batch.run_batch(tmp_path / "b", studies=[study])  # an earlier run's per-case results
    with pytest.raises(InputError, match="10 results"):
        batch.run_batch(tmp_path / "b", studies=[study], results="summary")
    assert (tmp_path / "b" / "results.jsonl").is_file()  # refused: nothing touched
    batch.run_batch(tmp_path / "b", studies=[study], results="summary", overwrite=True)
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == [".batch.lock", "summary.json"]


def test_a_full_disk_while_spilling_the_columns_names_the_file_and_leaves_no_temporary(tmp_path, monkeypatch):
    from engsim.studies.batch import stream
    monkeypatch.setattr(vectorized, "ANALYTIC_CHUNK", 8)
    study = read_study(study_file(tmp_path, MC.format(n=40)))
    real, calls = stream.SummaryColumns.add, []

    def full(self, *a):
        calls.append(1)
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device", str(self.paths[0]))
        real(self, *a)

    monkeypatch.setattr(stream.SummaryColumns, "add", full)
    with pytest.raises(batch.BatchWriteError) as info:
        batch.run_batch(tmp_path / "out", studies=[study], results="summary")
    assert info.value.errno == errno.ENOSPC and Path(info.value.filename).parent == tmp_path / "out"
    assert "resume=True" not in str(info.value) and "free space on its disk, then run it again" in str(info.value)
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [".batch.lock"]


def test_cli_results_summary_writes_and_names_summary_json_alone(tmp_path, capsys):
    study = study_file(tmp_path, MC.format(n=12))
    assert main(["batch", "--study", str(study), "-o", str(tmp_path / "out"), "--results", "summary"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first.endswith(f"-> {tmp_path / 'out'}/summary.json") and "results.jsonl" not in first
    assert summary(tmp_path / "out")["cases"] == 12
    assert main(["batch", "--study", str(study), "-o", str(tmp_path / "r"), "--results", "summary",
                 "--report"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--report" in err[0] and "--results summary" in err[0]
    assert not (tmp_path / "r").exists()


def test_the_columns_of_a_killed_run_are_removed_by_the_next_run(tmp_path):
    """A run killed while streaming leaves its temporary columns (named by its pid): a fresh run on the
    folder removes them, a resumed one removes those of a process that is gone and keeps a live one's."""
    import os
    import subprocess
    import sys
    study = read_study(study_file(tmp_path, MC.format(n=6)))
    out = tmp_path / "out"
    batch.run_batch(out, studies=[study])
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()  # a pid that has exited
    gone = out / f".summary.json.stream-{dead}.tmp.f1"
    live = out / f".summary.json.stream-{os.getppid()}.tmp.f1"  # the parent process lives
    for p in (gone, live):
        p.write_bytes(b"\0" * 8)
    batch.run_batch(out, studies=[study], resume=True)
    assert not gone.exists() and live.exists()
    batch.run_batch(out, studies=[study], overwrite=True)
    assert not live.exists() and not list(out.glob(".summary.*"))


def test_only_the_streamed_run_takes_more_cases_than_memory_holds(tmp_path, monkeypatch):
    """A run that holds every case (several studies, a resumed run) is refused beyond MAX_HELD_CASES, before
    anything is written; the same study alone in a fresh folder is streamed and runs."""
    from engsim.io import limits
    monkeypatch.setattr(limits, "MAX_HELD_CASES", 15)
    study = read_study(study_file(tmp_path, MC.format(n=10)))
    with pytest.raises(OptionError, match="holds every case in memory.*20 cases, more than 15"):
        batch.run_batch(tmp_path / "two", studies=[study, study])
    assert not (tmp_path / "two" / "results.jsonl").exists()
    monkeypatch.setattr(limits, "MAX_HELD_CASES", 5)
    with pytest.raises(OptionError, match="holds every case in memory.*10 cases, more than 5"):
        batch.run_batch(tmp_path / "resumed", studies=[study], resume=True)
    batch.run_batch(tmp_path / "fresh", studies=[study])  # streamed: the held limit does not apply
    assert len(lines(tmp_path / "fresh")) == 10

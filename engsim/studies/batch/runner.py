"""A batch run: its cases through the vectorized path or an executor, into the results store, then summarized.

:func:`run_batch` runs files and studies alike: analytic-only studies through the vectorized path
(:mod:`engsim.studies.batch.vectorized`), every other case (files; studies verified, animated or at a
load case) one by one on an :class:`~engsim.studies.batch.executors.Executor`; each line goes to
``results.jsonl`` (:class:`~engsim.studies.batch.results.ResultsFile`), then the summaries are written
(:mod:`engsim.studies.batch.summaries`).  A verification or videos need their callables handed in
(``verifier=``, ``renderer=``): :func:`engsim.workflows.batch.run_batch` hands in MuJoCo's.
"""

from __future__ import annotations

import dataclasses
import gc
import time
from dataclasses import dataclass, field
from pathlib import Path

from engsim.studies.batch.executors import Executor, LocalExecutor
from engsim.studies.batch.results import ResultsFile
from engsim.studies.batch.stream import RESULTS_MODES, stream_study
from engsim.studies.batch.summaries import remove_dead_streams, remove_summaries, write_summaries
from engsim.studies.batch.table import ResultTable, quantity_stats, summarize
from engsim.studies.batch.tasks import (BatchOptions, check_callables, file_tasks, lazy_study_tasks, run_case,
                                        study_keys)
from engsim.studies.batch.vectorized import analytic_study

__all__ = ["BatchSummary", "BatchWriteError", "run_batch", "case_systems"]


@dataclass
class BatchSummary:
    """What a batch did: cases in all, run, failed, skipped (done before, or by another resumed run), the
    seconds it took, and the summary's frequency statistics and target shares (:func:`summarize`);
    ``quantities``: the statistics of a study's forced-response quantities by column (:func:`quantity_stats`;
    empty without ``[[quantities]]``)."""

    total: int
    done: int
    failed: int
    skipped: int
    seconds: float
    stats: dict = field(default_factory=dict)
    targets: dict = field(default_factory=dict)
    quantities: dict = field(default_factory=dict)


def _run_options(outdir, options, verify, animate, ratio, verifier, renderer) -> BatchOptions:
    """The options of every case: ``options``, else those of ``verify``/``animate``/``ratio``; the callables
    handed in; refused when a verification or videos lack theirs (before anything is written)."""
    from engsim.errors import OptionError
    if options is None:
        if verify:
            raise OptionError("verify=True: a batch's verification is MuJoCo's; use engsim.workflows.batch.run_batch, "
                              "or pass options=BatchOptions(verify=...) with verifier=")
        options = BatchOptions(ratio=ratio, animate=animate)
    if verifier is not None or renderer is not None:
        options = dataclasses.replace(options, verifier=verifier if verifier is not None else options.verifier,
                                      renderer=renderer if renderer is not None else options.renderer)
    check_callables(options)
    if options.animate:
        options = dataclasses.replace(options, outdir=str(outdir))
    return options


class BatchWriteError(OSError):
    """A batch stopped by a file it could not write (a full disk): ``errno``, ``strerror`` and ``filename`` are
    the write's (``filename``: the file, or the results folder where the error named none); the results
    finished before it are kept in ``outdir``'s ``results.jsonl``, and a run with ``resume=True`` continues
    where it stopped (:attr:`hint` says so)."""

    def __init__(self, code, strerror, filename, outdir, resumable=True):
        super().__init__(code, strerror, filename)
        import errno
        self.outdir, self.resumable = Path(outdir), resumable
        first = "free space on its disk, then " if code == errno.ENOSPC else ""
        if resumable:
            self.hint = (f"the results it finished are kept in {self.outdir / 'results.jsonl'}: "
                         f"{first}run it again with resume=True to continue where it stopped")
        else:  # results="summary": no per-case results were kept
            self.hint = f"{first}run it again (results=\"summary\" keeps no per-case results to resume from)"

    def __str__(self):
        return f"{self.filename}: {self.strerror}; {self.hint}"

    def __reduce__(self):  # pickles (through a Dask client, a process pool) with the arguments of __init__
        return type(self), (self.errno, self.strerror, self.filename, self.outdir, self.resumable)


def _stopped(exc: OSError, outdir, resumable=True) -> BatchWriteError:
    """``exc``, raised while the batch ran, as the :class:`BatchWriteError` that says how to go on."""
    if isinstance(exc, BatchWriteError):
        return exc
    return BatchWriteError(exc.errno, exc.strerror or str(exc), exc.filename or str(outdir), outdir, resumable)


def _open_results(outdir, resume, background, overwrite=False, keep=True) -> ResultsFile:
    """results.jsonl locked for this run, and the summaries a new run must not leave beside it removed
    (``keep`` False: the folder locked, results.jsonl not written)."""
    results = ResultsFile(outdir / "results.jsonl", resume=resume, background=background, overwrite=overwrite,
                          store=keep)
    try:
        if not resume:  # a new run (the folder locked for it alone): no summary of the previous run stays
            remove_summaries(outdir, stale=True)
        else:  # beside other resumed runs: only what a killed run's summary stream left
            remove_dead_streams(outdir)
    except BaseException:
        results.close()
        raise
    return results


def _summarize_run(outdir, studies, all_keys, results, chunks) -> tuple:
    """The summary files of the finished run (what other resumed runs appended included); closes ``results``.
    Returns ``(table, stats, met)``."""
    try:
        results.refresh()  # what other resumed runs on the folder appended
        table = ResultTable.build(all_keys, results.records, chunks)
        targets = {}
        for s in studies:
            targets.update(s.targets)
        stats, met = summarize(table, targets)
        write_summaries(outdir, table, stats, met, results=results.digest())
    finally:
        results.close()
    return table, stats, met


def run_batch(outdir, *, files=(), studies=(), options: BatchOptions | None = None, verify: bool = False,
              animate: bool = False, mounts: str = "tendon", ratio: "float | None" = None, rtol: float = 1e-3,
              executor: Executor | None = None, resume: bool = False, overwrite: bool = False, progress=None,
              verifier=None, renderer=None, results: str = "full") -> BatchSummary:
    """Run a batch and write ``results.jsonl``, ``summary.csv`` (+ ``summary.parquet``
    with pyarrow) and ``summary.json`` into ``outdir``.

    A fresh run of one analytic study (the usual Monte Carlo) is streamed
    (:mod:`engsim.studies.batch.stream`): its cases are generated, solved and written chunk by chunk,
    and its memory does not grow with the number of cases.

    Parameters
    ----------
    results : ``"full"`` or ``"summary"``
        What the batch writes: ``"full"`` (default) every output above; ``"summary"`` ``summary.json``
        alone (the same statistics; no per-case results, so nothing to resume): for a fresh run of one
        analytic study (not with files, a verification, videos, a load case or ``resume``).
    options : BatchOptions, optional
        What each case runs; without it, ``animate`` and ``ratio`` build one (``verify=True`` needs
        the verification's options: :func:`engsim.workflows.batch.run_batch` builds MuJoCo's from
        ``verify``/``mounts``/``rtol``).
    verifier, renderer : callable, optional
        The per-case verification and videos (see :class:`BatchOptions`); they replace those of ``options``.
    resume : bool
        Keep the results already in ``outdir`` and run only the cases not among them (beside other
        resumed runs on the folder, sharing the work).
    overwrite : bool
        Replace the results already in ``outdir``.  Without ``resume`` or ``overwrite``, a folder that
        holds results is refused (checked once this run holds the folder's lock).
    progress : callable, optional
        ``progress(done, failed, total, rate)``, called as cases finish.

    Raises
    ------
    OptionError
        A verification without a verifier, videos without a renderer, the folder in use by another run,
        both ``resume`` and ``overwrite``.
    InputError
        The folder already holds results and neither ``resume`` nor ``overwrite`` was given (it names the
        folder and how many results it holds).
    BatchWriteError
        A file could not be written while the batch ran (a full disk): an ``OSError`` naming the file;
        what finished is kept, and ``resume=True`` continues.
    """
    outdir = Path(outdir)
    run = _run_options(outdir, options, verify, animate, ratio, verifier, renderer)
    verify, animate = run.verify is not None, run.animate
    options = run.record()
    # a run of analytic studies alone writes its lines from a background thread (they trail the formatting
    # by a few chunks); a run with cases of files, verified or animated writes each line as its case ends
    per_case = any(s.per_case for s in studies)  # dynamic parameters or forced quantities: case by case
    vector_only = bool(studies) and not files and not (verify or animate or run.case is not None or per_case)
    streamed = vector_only and len(studies) == 1 and not resume
    _check_results_mode(results, streamed)
    _check_held_cases(studies, streamed)
    store = _open_results(outdir, resume, vector_only, overwrite, keep=results == "full")
    try:
        if streamed:
            return _run_streamed(outdir, studies[0], options, store, progress, full=results == "full")
        return _run(outdir, files, studies, run, options, executor, store, progress, verify, animate)
    except BatchWriteError:
        raise
    except OSError as exc:
        if not _written_by_the_batch(exc, outdir):  # not one of its outputs (an input file): as it is
            raise
        raise _stopped(exc, outdir, resumable=results == "full") from None


def _check_held_cases(studies, streamed):
    """Refuse a run that holds every case in memory (not streamed) with more cases than it can hold."""
    from engsim.errors import OptionError
    from engsim.io.limits import MAX_HELD_CASES
    held = 0 if streamed else sum(len(s) for s in studies)
    if held > MAX_HELD_CASES:
        raise OptionError(f"this run holds every case in memory (a resumed run, several studies, or cases verified, "
                          f"animated, at a load case or beside input files: about 2 KB a case) and its studies make "
                          f"{held:,} cases, more than {MAX_HELD_CASES:,}; run one analytic study alone in a fresh "
                          f"folder (it is streamed, a chunk at a time), or split the study into several files "
                          f"(other seeds) and batches")


def _check_results_mode(results, streamed):
    """Refuse an unknown ``results``, and ``"summary"`` for a run that is not a fresh one of one analytic
    study."""
    from engsim.errors import OptionError
    if results not in RESULTS_MODES:
        raise OptionError(f"results={results!r}: expected \"full\" or \"summary\"")
    if results == "summary" and not streamed:
        raise OptionError('results="summary" writes summary.json alone, for a fresh run of one analytic study: '
                          "not with input files, verify=True, animate=True, a load case, several studies, "
                          "dynamic-model parameters or [[quantities]] (run case by case) or "
                          "resume=True (no per-case results to resume from)")


def _run_streamed(outdir, study, options, results, progress, *, full) -> BatchSummary:
    """A fresh run of one analytic study, chunk by chunk (:func:`engsim.studies.batch.stream.stream_study`);
    closes ``results``."""
    t0 = time.perf_counter()
    counters = {"done": 0, "failed": 0, "skipped": 0, "total": len(study)}
    gc_enabled = gc.isenabled()
    gc.disable()  # the chunks' many small objects are acyclic: the cyclic GC would only rescan them
    try:
        cases, failed, stats, met = stream_study(study, outdir, options, results, full=full, progress=progress,
                                                 t0=t0, counters=counters)
    finally:
        if gc_enabled:
            gc.enable()
        results.close()
    return BatchSummary(total=cases, done=counters["done"], failed=failed, skipped=0,
                        seconds=time.perf_counter() - t0, stats=stats, targets=met)


def _written_by_the_batch(exc: OSError, outdir) -> bool:
    """Whether ``exc`` is about a file the batch writes: one in ``outdir`` (or a write that named none)."""
    if isinstance(exc, BatchWriteError) or exc.filename is None:
        return True
    try:
        return Path(exc.filename).resolve().is_relative_to(Path(outdir).resolve())
    except (OSError, ValueError, TypeError):
        return False


def _run(outdir, files, studies, run, options, executor, results, progress, verify, animate) -> BatchSummary:
    """The batch of :func:`run_batch` on its open ``results`` (closed at the end, whatever happens)."""
    t0 = time.perf_counter()
    tasks = file_tasks(files, run)
    vectorized = [s for s in studies if not (verify or animate or run.case is not None or s.per_case)]
    makers = {}  # the per-case study tasks' systems, made as the executor draws them
    for s in studies:
        if s not in vectorized:
            tasks += lazy_study_tasks(s, run, makers)
    total = len(tasks) + sum(len(s) for s in vectorized)
    counters = {"done": 0, "failed": 0, "skipped": 0, "total": total}
    own = executor is None
    keys_of = {id(s): study_keys(s, options) for s in vectorized}
    chunks = []  # the vectorized studies' results, in columns
    gc_enabled = gc.isenabled()
    gc.disable()  # 1e5 acyclic result records: the cyclic GC would rescan them again and again
    state = {"first": True}

    def claimed(items):  # claimed one by one as the executor draws them (shared resumed runs)
        for t in items:
            if results.claim([t.key]):
                if t.system is None and t.path is None:  # a study's case: its system made now
                    study, i = makers[t.key]
                    t = dataclasses.replace(t, system=study.system(i))
                yield t
            elif state["first"]:
                counters["skipped"] += 1  # computed by another run (a later pass takes it if that run dies)

    all_keys = [t.key for t in tasks]
    for s in vectorized:
        all_keys += keys_of[id(s)]
    try:  # (a fresh run of one study alone is streamed, _run_streamed: here the summaries come last)
        first = state["first"]
        while True:  # passes: another resumed run may hold claims; wait for them, redo those of runs that died
            for s in vectorized:
                analytic_study(s, keys_of[id(s)], options, results, progress, t0, counters, chunks,
                               count_skipped=first)
            todo = [t for t in tasks if not results.done(t.key)]
            if first:
                counters["skipped"] += len(tasks) - len(todo)
            if todo:
                executor = executor or LocalExecutor()
                for rec in executor.map_unordered(run_case, claimed(todo)):
                    results.append(rec)
                    counters["done"] += 1
                    counters["skipped"] -= 0 if first else 1
                    counters["failed"] += rec["status"] != "ok"
                    if progress:
                        progress(counters["done"] + counters["skipped"], counters["failed"], total,
                                 counters["done"] / max(time.perf_counter() - t0, 1e-9))
            first = state["first"] = False
            if not results.resume or all(results.done(k) for k in all_keys):
                break
            if results.pending(all_keys):
                time.sleep(0.2)
    except BaseException:
        results.close()
        raise
    finally:
        if gc_enabled:
            gc.enable()
        if own and executor is not None:
            executor.close()
    table, stats, met = _summarize_run(outdir, studies, all_keys, results, chunks)
    failed = int(len(table) - table.ok.sum())
    return BatchSummary(total=total, done=counters["done"], failed=failed, skipped=counters["skipped"],
                        seconds=time.perf_counter() - t0, stats=stats, targets=met, quantities=quantity_stats(table))


def case_systems(outdir, *, files=(), studies=(), options: BatchOptions | None = None) -> dict:
    """The cases of a batch by key (the keys :func:`run_batch` gives them for the same
    ``outdir``, files, studies and options): key -> ``(load, source, label)``, where
    ``load()`` returns the case's :class:`~engsim.model.system.EngineSystem` (read or built
    only when called; for a batch report's per-case reports)."""
    options = options or BatchOptions()
    if options.animate:
        options = dataclasses.replace(options, outdir=str(outdir))
    out = {}
    for t in file_tasks(files, options):
        def load(path=t.path):
            from engsim.analysis.linear import check_system
            from engsim.io import read_input
            return read_input(path, check=check_system)
        out[t.key] = (load, t.source, t.label)
    record = options.record()
    for s in studies:
        labels = s.arrays.labels
        for i, key in enumerate(study_keys(s, record)):
            out[key] = (lambda s=s, i=i: s.system(i), s.path, labels[i])
    return out

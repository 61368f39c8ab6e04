"""Batch runs: many cases (input files, design studies), on one machine or a Dask cluster.

The batch is written once against :class:`Executor`; :class:`LocalExecutor`
(a process pool, or in-process with one worker) and :class:`DaskExecutor`
(``dask.distributed``, optional extra) are its two implementations.

Results stream to ``results.jsonl`` (one whole JSON line per case, appended
and flushed as each finishes, fsync'ed at the end) keyed by a hash of the
case's content and options, so ``resume=True`` skips what is done and a
killed batch loses nothing but the cases in flight.  Analytic-only studies
skip the executor: their cases are assembled and solved in numpy batches,
formatted in whole columns, and (in a run that holds its folder alone)
written, hashed and summarized chunk by chunk on background threads.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from engsim.analysis import kernel
from engsim.analysis.linear import SINGULAR_HINT
from engsim.model.system import DOF_NAMES
from engsim.util.background import Background
from engsim.studies.numtext import float_rows, float_text

__all__ = ["BatchOptions", "CaseTask", "run_case", "Executor", "LocalExecutor", "DaskExecutor", "make_executor",
           "ResultsFile", "file_tasks", "study_tasks", "run_batch", "summarize",
           "BatchSummary", "ANALYTIC_CHUNK", "case_systems"]

#: Cases per numpy batch in analytic-only studies (memory ~ 10 kB per case); two of the kernel's
#: thread chunks (kernel.CHUNK), so that each call splits evenly over two cores.
ANALYTIC_CHUNK = 16_384


@dataclass(frozen=True)
class BatchOptions:
    """What every case of a batch runs.

    Attributes
    ----------
    ratio : float or None
        Dynamic / static stiffness ratio of the static deflection: a command's
        ``--ratio``, which replaces the file's ``static_ratio`` but not a mount's
        own (:meth:`EngineSystem.static_ratios`, as ``engsim solve``); None: each
        file's, else 1.4.
    verify : engsim.sim.verify.VerifyOptions or None
        Run the MuJoCo cross-validation per case with these options (every
        option of ``engsim verify``: backend, tolerance, timestep, integrator, ...);
        ``None``: the analytic solve only.
    animate : bool
        Also write the mode videos of each case under ``<outdir>/videos/<key>/``.
    outdir : str
        The results folder (where ``animate`` writes).
    case : str or None
        Run every case at the operating point of this load case (``engsim batch --case``, issue 11): the
        frequencies and KE of the whole dynamic tangent there (:func:`engsim.analysis.operating_point.solve_at`);
        verify and animate work on the tangent system.  Studies then run case by case (not vectorized).
    """

    ratio: "float | None" = None
    verify: object = None
    animate: bool = False
    outdir: str = ""
    case: "str | None" = None

    def __post_init__(self):
        if self.ratio is None:
            return
        if not (isinstance(self.ratio, (int, float)) and np.isfinite(self.ratio) and self.ratio > 0):
            from engsim.errors import OptionError
            raise OptionError(f"ratio must be a positive number, got {self.ratio!r}")
        object.__setattr__(self, "ratio", float(self.ratio))

    def record(self) -> dict:
        """The options as JSON (part of every case key and record)."""
        out = {"verify": self.verify is not None, "animate": bool(self.animate), "ratio": self.ratio}
        if self.verify is not None:
            import dataclasses
            for f in dataclasses.fields(self.verify):
                if f.name not in ("geometry", "threads"):  # visuals and threads do not change a result
                    out[f.name if f.name not in ("ratio",) else "verify_ratio"] = getattr(self.verify, f.name)
        if self.animate:
            out["outdir"] = self.outdir
        if self.case is not None:
            out["case"] = self.case
        return out


@dataclass(frozen=True)
class CaseTask:
    """One case: where it comes from and what to run. ``system`` or ``path``.

    ``options`` is the JSON record of ``run`` (:meth:`BatchOptions.record`).
    """

    key: str
    source: str
    label: str
    options: dict
    system: object = None
    path: str | None = None
    run: BatchOptions = BatchOptions()


def _options_digest(options: dict) -> bytes:
    return hashlib.sha256(json.dumps(options, sort_keys=True).encode()).digest()


def _key(content: bytes, options: dict, digest: bytes | None = None) -> str:
    h = hashlib.sha256(content)
    h.update(digest or _options_digest(options))
    return h.hexdigest()[:24]


def _study_keys(study, options) -> list:
    """Case i of a study: the study's digest (its file, base file and seed, which fix every case) and
    the options, then i; 24 hex digits like a file case's key (no per-case hashing of 1e5 rows)."""
    from engsim.util.version import ENGSIM_VERSION as __version__
    h = hashlib.sha256(study.digest.encode() + _options_digest(options) + __version__.encode()).hexdigest()[:16]
    return [f"{h}{i:08x}" for i in range(len(study))]


def _dof_labels(layout) -> tuple:
    """DOF names of records: ``X ... THETAZ`` for one body, ``engine.X ...`` for several."""
    return DOF_NAMES if layout.n_bodies == 1 else layout.dof_names


def _summary_fields(freq, ke, static, layout):
    dom = np.argmax(ke, axis=-1)
    names = _dof_labels(layout)
    rec = {"frequencies_hz": [float(f) for f in freq],
           "dominant_dof": [names[j] for j in dom],
           "dominant_ke_percent": [float(ke[i, j]) for i, j in enumerate(dom)],
           "static_cg": [float(v) for v in static[:6]]}
    if layout.n_bodies > 1:
        rec["static"] = [float(v) for v in static]
    return rec


def run_case(task: CaseTask) -> dict:
    """Run one case; never raises: failures are returned with their error."""
    t0 = time.perf_counter()
    rec = {"key": task.key, "source": task.source, "label": task.label, "options": task.options}
    try:
        from engsim.io import read_input
        from engsim.analysis.solution import solve
        system = task.system if task.system is not None else read_input(task.path)
        if task.run.case is not None:
            from engsim.analysis.operating_point import solve_at
            sol, _ = solve_at(system, task.run.case, ratio=task.run.ratio)
            system = sol.system  # the tangent system, for verify and animate
        else:
            sol = solve(system, ratio=task.run.ratio)
        rec.update(_summary_fields(sol.frequencies_hz, sol.kinetic_energy_percent, sol.static.x,
                                   kernel.Layout.of(system)))
        if task.run.verify is not None:
            import dataclasses
            from engsim.sim.verify import verify
            # within a batch the cases run in parallel: one rollout thread each
            res = verify(system, dataclasses.replace(task.run.verify, threads=1))
            d = res.to_dict()
            rec["verify"] = {"passed": res.passed, "failures": res.failures,
                             "max_rel_error": max(abs(m["rel_error"]) for m in d["modes"]),
                             "max_blind_rel_error": max(abs(m["blind_rel_error"]) for m in d["modes"]),
                             "min_mac": min(m["mac"] for m in d["modes"]),
                             "static_rel_error": max(d["static"]["translation_rel_error"],
                                                     d["static"]["rotation_rel_error"]),
                             "damping_rel_error": max(d["damping"]["rel_error"])}
        if task.run.animate:
            from engsim.render import video as render
            outdir = Path(task.run.outdir) / "videos" / task.key
            render.animate_all(system, outdir, options=render.RenderOptions(width=640, height=360, fps=24, cycles=2),
                               combined=False)
            rec["videos"] = str(outdir)
        rec["status"] = "ok"
    except Exception as exc:  # a failing case is a result, not the end of the batch
        rec["status"] = "failed"
        rec["error"] = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
    rec["seconds"] = time.perf_counter() - t0
    return rec


class Executor:
    """Runs ``fn`` over items; yields results as they complete (any order)."""

    workers: int = 1

    def map_unordered(self, fn, items):
        raise NotImplementedError

    def close(self):
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


#: Most processes of a local pool: beyond a few per core they only compete (and each holds its own engsim
#: and MuJoCo, ~150 MB); a request for 100,000 forked until the machine stalled.
MAX_LOCAL_WORKERS = 256


class LocalExecutor(Executor):
    """A local process pool with ``workers`` processes (default: all cores); one worker runs in-process."""

    def __init__(self, workers: int | None = None):
        if workers is not None and not (isinstance(workers, int) and not isinstance(workers, bool)
                                        and 1 <= workers <= MAX_LOCAL_WORKERS):
            from engsim.errors import OptionError
            raise OptionError(f"--workers must be an integer in 1..{MAX_LOCAL_WORKERS} "
                              f"(engsim.studies.batch.MAX_LOCAL_WORKERS), got {workers!r}")
        self.workers = max(1, workers or os.cpu_count() or 1)
        self._pool = None
        if self.workers > 1:
            import concurrent.futures
            import multiprocessing
            self._pool = concurrent.futures.ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("fork"),
                                                                initializer=_die_with_parent)

    def map_unordered(self, fn, items):
        if self._pool is None:
            for item in items:
                yield fn(item)
            return
        import concurrent.futures
        pending = set()
        it = iter(items)
        for item in it:  # keep the pool busy without submitting everything at once
            pending.add(self._pool.submit(fn, item))
            if len(pending) >= 4 * self.workers:
                done, pending = concurrent.futures.wait(pending, return_when=concurrent.futures.FIRST_COMPLETED)
                for f in done:
                    yield f.result()
        for f in concurrent.futures.as_completed(pending):
            yield f.result()

    def close(self):
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor(Executor):
    """``dask.distributed``: ``tcp://HOST:PORT`` connects to a scheduler,
    ``local:N`` starts a LocalCluster of N single-threaded worker processes."""

    def __init__(self, scheduler: str):
        from engsim.errors import OptionError
        n = None
        if scheduler.startswith("local:"):  # checked before dask is imported or anything started
            text = scheduler.split(":", 1)[1]
            if not (text.isdigit() and 1 <= int(text) <= MAX_LOCAL_WORKERS):
                raise OptionError(f"--scheduler local:N needs N workers in 1..{MAX_LOCAL_WORKERS} "
                                  f"(engsim.studies.batch.MAX_LOCAL_WORKERS), got {scheduler!r}")
            n = int(text)
        elif not re.fullmatch(r"tcp://[^\s:/]+:\d{1,5}", scheduler):
            raise OptionError(f"--scheduler: expected tcp://HOST:PORT (a running dask scheduler) or local:N, got "
                              f"{scheduler!r}")
        try:
            import distributed
        except ImportError:
            raise OptionError("--scheduler needs dask.distributed: pip install 'engsim[dask]'") from None
        self._cluster = None
        if n is not None:
            self._cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                                     dashboard_address=None, silence_logs=40)
            self.client = distributed.Client(self._cluster)
        else:
            try:
                self.client = distributed.Client(scheduler, timeout=30)
            except (OSError, TimeoutError, ValueError) as exc:
                from engsim.errors import SimulationError
                raise SimulationError(f"the batch could not be completed: no dask scheduler at {scheduler} "
                                      f"({' '.join(str(exc).split())[:200]})") from None
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))
        self._distributed = distributed

    def map_unordered(self, fn, items):
        futures = [self.client.submit(fn, item, pure=False) for item in items]
        for fut in self._distributed.as_completed(futures):
            yield fut.result()

    def close(self):
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(scheduler: str | None = None, workers: int | None = None) -> Executor:
    """``None`` -> local pool; ``tcp://...`` or ``local:N`` -> Dask."""
    if scheduler:
        if not (scheduler.startswith("tcp://") or scheduler.startswith("local:")):
            from engsim.errors import OptionError
            raise OptionError(f"--scheduler: expected tcp://HOST:PORT or local:N, got {scheduler!r}")
        return DaskExecutor(scheduler)
    return LocalExecutor(workers)


class ResultsFile:
    """``results.jsonl`` in a results folder that one batch owns, or several ``--resume`` runs share.

    - The folder is locked (``.batch.lock``): a run without ``resume`` holds
      it exclusively, so a second run on the same folder is refused
      (:class:`~engsim.errors.OptionError`, naming the process that holds it)
      instead of deleting the first one's results; runs with ``resume`` hold
      it shared and split the remaining work between them: each case (or
      chunk of cases) is claimed in ``.claims`` before it runs, under a lock
      on ``results.jsonl``, and skipped by the others (a claim of a process
      that died is void), so no case runs twice.
    - Lines are appended whole under that lock and flushed; on resume every
      intact line is kept wherever a corrupt one sits (corrupt lines are
      skipped), and a line cut by a crash at the end is removed before the
      first append.
    - With ``background`` (and without ``resume``) the appends are written by
      a thread: they reach the file a few chunks after the call returns (a
      killed run loses those, as it loses the cases in flight; ``--resume``
      computes them again), and :meth:`refresh`, :meth:`digest` and
      :meth:`close` wait for them.  After a write error nothing more is
      written and every later call raises it.
    - A write error (disk full) is an ``OSError`` naming the file.
    """

    LOCK = ".batch.lock"
    CLAIMS = ".claims"

    def __init__(self, path, *, resume: bool, background: bool = False):
        import fcntl
        self.path = Path(path)
        self.resume = resume
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fcntl = fcntl
        self._lock_fh = open(self.path.parent / self.LOCK, "a+")
        try:
            fcntl.flock(self._lock_fh, (fcntl.LOCK_SH if resume else fcntl.LOCK_EX) | fcntl.LOCK_NB)
        except BlockingIOError:
            self._lock_fh.seek(0)
            holder = self._lock_fh.read().strip() or "?"
            self._lock_fh.close()
            from engsim.errors import OptionError
            raise OptionError(f"results folder {self.path.parent} is in use by another engsim batch (pid {holder}); "
                              "wait for it, use another -o folder, or run both with --resume to share the work") from None
        if not resume:
            self._lock_fh.seek(0)
            self._lock_fh.truncate()
        self._lock_fh.write(f"{os.getpid()}\n")
        self._lock_fh.flush()
        self.records = {}
        self._offset = 0
        self._claims = self.path.parent / self.CLAIMS
        if not resume:
            for p in (self.path, self._claims):
                if p.exists():
                    p.unlink()
        self._fh = self._open(self.path, "ab")
        with self._locked():
            self._tidy_tail()
            self._refresh()
        # a run of its own (the folder locked exclusively, results.jsonl started empty): every line of the
        # file passes through this object, so the digest is kept as the lines are written; with
        # ``background`` the writes (and their hashing) run on a thread beside the formatting
        self._bg = self._digest = None
        if not resume:
            self._digest = [0, hashlib.sha256()]
            if background:
                self._bg = Background()

    def _open(self, path, mode):
        try:
            return open(path, mode)
        except OSError as exc:
            raise OSError(exc.errno, exc.strerror, str(path)) from None

    def _locked(self):
        """Context: the exclusive lock on results.jsonl (appends, claims, refreshes)."""
        import contextlib
        fcntl, fh = self._fcntl, self._fh

        @contextlib.contextmanager
        def cm():
            fcntl.flock(fh, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(fh, fcntl.LOCK_UN)
        return cm()

    def _tidy_tail(self):
        """Remove a last line cut by a crash (no newline): the next append would glue onto it."""
        size = self.path.stat().st_size
        if not size:
            return
        with open(self.path, "rb") as fh:
            fh.seek(max(0, size - 65536))
            tail = fh.read()
        if tail.endswith(b"\n"):
            return
        cut = tail.rfind(b"\n")
        keep = size - len(tail) + cut + 1 if cut >= 0 else (0 if size <= 65536 else None)
        if keep is None:  # a cut line longer than the window: find its start from the beginning
            with open(self.path, "rb") as fh:
                data = fh.read()
            keep = data.rfind(b"\n") + 1
        os.truncate(self.path, keep)

    def _refresh(self):
        """Read the lines appended since the last read (by this run or another): intact lines only."""
        with open(self.path, "rb") as fh:
            fh.seek(self._offset)
            data = fh.read()
        end = data.rfind(b"\n") + 1
        for line in data[:end].splitlines():
            try:
                rec = json.loads(line)
                key = rec["key"]
            except (ValueError, KeyError, TypeError):
                continue  # a corrupt line: skipped, the lines after it are kept
            self.records[key] = rec
        self._offset += end

    def done(self, key) -> bool:
        return key in self.records

    def pending(self, keys) -> int:
        """How many of ``keys`` are not done but claimed by another live run (still being computed)."""
        if not self.resume:
            return 0
        with self._locked():
            self._refresh()
            taken = self._taken()
        return sum(1 for k in keys if k not in self.records and k in taken)

    def _taken(self) -> set:
        taken = set()
        if self._claims.exists():
            for line in self._claims.read_text().splitlines():
                key, _, pid = line.partition(" ")
                if pid.isdigit() and int(pid) != os.getpid() and _alive(int(pid)):
                    taken.add(key)
        return taken

    def claim(self, keys) -> list:
        """The keys of ``keys`` this run may compute: not done and not claimed by another live run."""
        keys = list(keys)
        if not self.resume:
            return [k for k in keys if k not in self.records]
        with self._locked():
            self._refresh()
            taken = self._taken()
            mine = [k for k in keys if k not in self.records and k not in taken]
            if mine:
                try:
                    with open(self._claims, "a") as fh:
                        fh.write("".join(f"{k} {os.getpid()}\n" for k in mine))
                except OSError as exc:
                    raise OSError(exc.errno, exc.strerror, str(self._claims)) from None
        return mine

    def append(self, rec: dict):
        self.append_line(rec, json.dumps(rec))

    def append_line(self, rec: dict, line: str):
        """Append the JSON text ``line`` of ``rec`` as one whole line, flushed."""
        self.append_lines([rec], [line])

    def _write(self, data: bytes, lines: int):
        """Append ``data`` (``lines`` whole lines) under the lock, flushed; on the background thread when there
        is one."""
        if self._bg is not None:
            self._bg.submit(lambda: self._write_now(data, lines))
        else:
            self._write_now(data, lines)

    def _write_now(self, data: bytes, lines: int):
        with self._locked():
            try:
                self._fh.write(data)
                self._fh.flush()
            except OSError as exc:
                raise OSError(exc.errno, exc.strerror, str(self.path)) from None
            self._offset = self._fh.tell()
        if self._digest is not None:
            self._digest[0] += lines
            self._digest[1].update(data)

    def _wait(self):
        """Every queued write done (its error raised here)."""
        if self._bg is not None:
            bg, self._bg = self._bg, None
            bg.join()

    def append_text(self, text: str, *, keys):
        """Append ``text`` (whole lines, each ending in a newline) of the vectorized cases ``keys``."""
        self._write(text.encode(), len(keys))
        for key in keys:
            self.records[key] = _DONE

    def append_lines(self, recs, lines, *, keys=None):
        """Append whole lines in one write, then flush (a chunk of finished cases).

        ``recs`` are kept as the records of their keys; or give ``keys`` alone
        (the vectorized path keeps its results in columns: the keys are marked done).
        """
        self._write(("\n".join(lines) + "\n").encode(), len(lines))
        if recs is not None:
            for rec in recs:
                self.records[rec["key"]] = rec
        for key in keys or ():
            self.records[key] = _DONE

    def refresh(self):
        """Read what other runs on the folder have appended."""
        self._wait()
        with self._locked():
            self._refresh()

    def digest(self) -> tuple:
        """(lines, sha256) of results.jsonl as it is now: what a summary summarizes."""
        self._wait()
        if self._digest is not None:
            return self._digest[0], self._digest[1].hexdigest()
        h = hashlib.sha256()
        lines = 0
        with open(self.path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
                lines += block.count(b"\n")
        return lines, h.hexdigest()

    def close(self):
        try:
            self._wait()
            self._fh.flush()
            os.fsync(self._fh.fileno())
        except OSError as exc:
            raise OSError(exc.errno, exc.strerror, str(self.path)) from None
        finally:
            self._fh.close()
            self._lock_fh.close()


#: The record of a case whose results live in the vectorized columns of this run.
_DONE = "done"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _die_with_parent():
    """Worker initializer: the worker is killed when the batch process dies (even by SIGKILL)."""
    import signal
    try:
        import ctypes
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: poll the parent instead
        import threading
        parent = os.getppid()

        def watch():
            while os.getppid() == parent:
                time.sleep(0.5)
            os._exit(1)
        threading.Thread(target=watch, daemon=True).start()


def file_tasks(paths, run: BatchOptions) -> list:
    options = run.record()
    tasks = []
    for p in paths:
        p = Path(p)
        try:
            content = p.read_bytes()
        except OSError:
            content = b""
        tasks.append(CaseTask(key=_key(p.name.encode() + b"\0" + content, options), source=str(p), label=p.name,
                              options=options, path=str(p), run=run))
    return tasks


def study_tasks(study, run: BatchOptions) -> list:
    """A CaseTask per case of ``study``, each with its system made (see :func:`run_batch` for the lazy form)."""
    options = run.record()
    out = []
    for i, key in enumerate(_study_keys(study, options)):
        out.append(CaseTask(key=key, source=study.path, label=study.arrays.labels[i], options=options,
                            system=study.system(i), run=run))
    return out


def _lazy_study_tasks(study, run: BatchOptions, makers: dict) -> list:
    """:func:`study_tasks` without the systems: each is made when its case is handed to the executor
    (``makers``: key -> (study, index)); a study of many cases run one by one (``--verify``) holds keys,
    not 6 KB models, and starts at once."""
    options = run.record()
    out = []
    for i, key in enumerate(_study_keys(study, options)):
        out.append(CaseTask(key=key, source=study.path, label=study.arrays.labels[i], options=options, run=run))
        makers[key] = (study, i)
    return out


@dataclass
class BatchSummary:
    total: int
    done: int
    failed: int
    skipped: int
    seconds: float
    stats: dict = field(default_factory=dict)
    targets: dict = field(default_factory=dict)


#: Text that JSON writes as it is between quotes (json.dumps escapes ", \\, control and non-ASCII characters).
_PLAIN_JSON = re.compile(r'[ !#-\[\]-~]*')
#: Text that a CSV field holds without quotes (no comma, quote or line break).
_PLAIN_CSV = re.compile(r'[^,"\r\n]*')


def _analytic_study(study, keys, options, results, progress, t0, counters, chunks, *, count_skipped=True,
                    stream=None):
    """Solve a study's cases with the batched kernel, chunk by chunk; append their lines; keep their columns."""
    arrays = study.arrays
    todo = (np.arange(len(keys)) if not results.records  # a fresh folder: every case
            else np.array([i for i, key in enumerate(keys) if not results.done(key)], dtype=int))
    if count_skipped:
        counters["skipped"] += len(arrays) - len(todo)
    elif not len(todo):
        return
    ratio = options["ratio"]
    head_opts = json.dumps(options, sort_keys=True)
    src = json.dumps(study.path)
    names = np.array(_dof_labels(arrays.layout))
    multi = arrays.layout.n_bodies > 1

    def claimed():  # the chunks of cases this run computes (another --resume run on the folder may have some)
        for start in range(0, len(todo), ANALYTIC_CHUNK):
            idx = todo[start:start + ANALYTIC_CHUNK]
            if not results.resume:  # the folder is this run's alone: todo is what it computes
                yield idx
                continue
            mine = set(results.claim(keys[i] for i in idx))
            if len(mine) != len(idx):
                if count_skipped:
                    counters["skipped"] += len(idx) - len(mine)
                idx = np.array([i for i in idx if keys[i] in mine], dtype=int)
                if not len(idx):
                    continue
            yield idx

    def solve(idx):  # the one kernel: solve() is this with N = 1 (ratio None: the study file's and mounts' own)
        return kernel.solve_batch(arrays.take(idx), ratio=ratio)

    # the kernel of the next chunk runs (mostly in LAPACK, without the GIL) while this one is formatted
    from concurrent.futures import ThreadPoolExecutor
    chunk_iter = claimed()  # claimed one chunk ahead, not all at once: shared --resume runs split the work
    with ThreadPoolExecutor(1) as ahead:
        pending = None
        while True:
            nxt = next(chunk_iter, None)
            if nxt is not None:
                nxt_fut = ahead.submit(solve, nxt)
            elif pending is None:
                break
            if pending is not None:
                idx, fut = pending
                _format_chunk(study, keys, idx, fut.result(), names, multi, head_opts, src, results, chunks)
                if stream is not None:
                    stream.add(chunks[-1])
                counters["done"] += len(idx)
                if not count_skipped:
                    counters["skipped"] -= len(idx)  # counted as skipped (claimed elsewhere) in the first pass
                counters["failed"] += int(np.sum(~chunks[-1]["ok"]))
                if progress:
                    progress(counters["done"] + counters["skipped"], counters["failed"], counters["total"],
                             counters["done"] / max(time.perf_counter() - t0, 1e-9))
            pending = (nxt, nxt_fut) if nxt is not None else None


def _dom_strings(dom, names, *seps) -> list:
    """Each row of DOF indices ``dom`` (n, k) as its names joined by each of ``seps``: one list per
    separator (rows share few patterns: each pattern is joined once)."""
    if not dom.size:
        return [[""] * dom.shape[0] for _ in seps]
    k = dom.shape[1]
    rows = np.ascontiguousarray(dom, dtype=np.int16).view(np.dtype((np.void, 2 * k))).ravel()  # a row as one key
    pattern, inverse = np.unique(rows, return_inverse=True)  # 1-D: ~50x faster than np.unique(axis=0)
    pattern = [names[row] for row in pattern.view(np.int16).reshape(-1, k)]
    inverse = inverse.reshape(-1)
    return [np.array([sep.join(p) for p in pattern], dtype=object)[inverse].tolist() for sep in seps]


def _format_chunk(study, keys, idx, sol, names, multi, head_opts, src, results, chunks):
    """Append a solved chunk's lines to results.jsonl; keep its columns (and CSV text) for the summaries.

    Each float becomes text once (one call per column block, see numtext), for the JSON
    line and the CSV row.  When every case of the chunk succeeded, the lines are one
    ``str.join`` over the interleaved columns (no Python-level work per case).
    """
    from itertools import chain, repeat
    arrays = study.arrays
    freq, ke, static, ok = sol.frequencies_hz, sol.kinetic_energy_percent, sol.static, sol.ok
    dom = np.argmax(ke, axis=-1)
    dom_ke = np.take_along_axis(ke, dom[..., None], axis=-1)[..., 0]
    if len(idx) and idx[-1] - idx[0] == len(idx) - 1:  # consecutive cases (a fresh run): slices
        ckeys, labels = keys[idx[0]:idx[-1] + 1], arrays.labels[idx[0]:idx[-1] + 1]
    else:
        ckeys, labels = [keys[i] for i in idx], [arrays.labels[i] for i in idx]
    fs_l, ks_l, st_l = float_rows(freq), float_rows(dom_ke), float_rows(static[:, :6])
    full_l = float_rows(static) if multi else None
    nf, n = freq.shape[1], len(ckeys)
    json_plain = _PLAIN_JSON.fullmatch("".join(labels)) is not None  # then a label is its own JSON text
    lab_json = labels if json_plain else [json.dumps(lab)[1:-1] for lab in labels]
    src_csv = _csv_field(study.path)
    lab_csv = labels if _PLAIN_CSV.fullmatch("".join(labels)) is not None else [_csv_field(lab) for lab in labels]
    dom_json, dom_csv = _dom_strings(dom, names, '", "', ",")
    csv_text, csv, errors = None, None, [None] * n
    # one template for a successful case's line: pre, key, mid0, label, mid1, frequencies, ..., the line's end
    pre = '{"key": "'
    mid = [f'", "source": {src}, "label": "', f'", "options": {head_opts}, "frequencies_hz": [',
           '], "dominant_dof": ["', '"], "dominant_ke_percent": [', '], "static_cg": [']
    cols = [ckeys, lab_json, fs_l, dom_json, ks_l, st_l]
    if multi:
        mid.append('], "static": [')
        cols.append(full_l)
    ends = mid + ['], "status": "ok"}\n']
    if ok.all():
        seq = [repeat(pre, n)]
        for c, m in zip(cols, ends):
            seq += [c, repeat(m, n)]
        text = "".join(chain.from_iterable(zip(*seq)))
        seq = [ckeys, repeat(f",{src_csv},", n), lab_csv, repeat(",ok,", n), fs_l, repeat(",", n), dom_csv,
               repeat(",", n), ks_l, repeat(",", n), st_l, repeat(",,,\n", n)]
        csv_text = "".join(chain.from_iterable(zip(*seq)))
    else:
        lines, csv = [], []
        for j, (key, lab, o) in enumerate(zip(ckeys, lab_json, ok.tolist())):
            if o:
                lines.append(pre + "".join(c[j] + m for c, m in zip(cols, ends)))
                csv.append((nf, fs_l[j], dom_csv[j], ks_l[j], st_l[j]))
            else:
                # the same text as solve()'s ModelError, so both paths reject alike
                err = f"ModelError: mounts: {sol.error[j]}; {SINGULAR_HINT}"
                lines.append(f'{{"key": "{key}", "source": {src}, "label": "{lab}", "options": {head_opts}, '
                             f'"status": "failed", "error": {json.dumps(err)}}}\n')
                csv.append(None)
                errors[j] = err
        text = "".join(lines)
    results.append_text(text, keys=ckeys)
    chunks.append({"keys": ckeys, "source": study.path, "labels": labels, "ok": ok.copy(),
                   "freq": np.where(ok[:, None], freq, np.nan), "dom_ke": np.where(ok[:, None], dom_ke, np.nan),
                   "static_cg": static[:, :6], "dom_idx": np.where(ok[:, None], dom, -1), "dom_names": names,
                   "errors": errors, "csv": csv, "csv_text": csv_text})


def run_batch(outdir, *, files=(), studies=(), options: BatchOptions | None = None, verify: bool = False,
              animate: bool = False, mounts: str = "tendon", ratio: "float | None" = None, rtol: float = 1e-3,
              executor: Executor | None = None, resume: bool = False, progress=None) -> BatchSummary:
    """Run a batch and write ``results.jsonl``, ``summary.csv`` (+ ``summary.parquet``
    with pyarrow) and ``summary.json`` into ``outdir``.

    ``options`` says what each case runs; without it, ``verify``/``mounts``/``rtol``
    (the MuJoCo check with those options), ``animate`` and ``ratio`` build one.
    ``progress(done, failed, total, rate)`` is called as cases finish.
    """
    import dataclasses
    outdir = Path(outdir)
    if options is None:
        vopts = None
        if verify:
            from engsim.sim.verify import VerifyOptions
            vopts = VerifyOptions(mounts=mounts, rtol=float(rtol), ratio=None if ratio is None else float(ratio))
        options = BatchOptions(ratio=ratio, verify=vopts, animate=animate)
    if options.animate:
        options = dataclasses.replace(options, outdir=str(outdir))
    run = options
    verify, animate = run.verify is not None, run.animate
    options = run.record()
    # a run of analytic studies alone writes its lines from a background thread (they trail the formatting
    # by a few chunks); a run with cases of files, --verify or --animate writes each line as its case ends
    vector_only = bool(studies) and not files and not (verify or animate or run.case is not None)
    results = ResultsFile(outdir / "results.jsonl", resume=resume, background=vector_only)
    try:
        if not resume:  # a new run (the folder locked for it alone): no summary of the previous run stays
            _remove_summaries(outdir, stale=True)
        else:  # beside other --resume runs: only what a killed run's summary stream left
            _remove_dead_streams(outdir)
    except BaseException:
        results.close()
        raise
    t0 = time.perf_counter()
    tasks = file_tasks(files, run)
    vectorized = [s for s in studies if not (verify or animate or run.case is not None)]
    makers = {}  # the per-case study tasks' systems, made as the executor draws them
    for s in studies:
        if s not in vectorized:
            tasks += _lazy_study_tasks(s, run, makers)
    total = len(tasks) + sum(len(s) for s in vectorized)
    counters = {"done": 0, "failed": 0, "skipped": 0, "total": total}
    own = executor is None
    study_keys = {id(s): _study_keys(s, options) for s in vectorized}
    chunks = []  # the vectorized studies' results, in columns
    import gc
    gc_enabled = gc.isenabled()
    gc.disable()  # 1e5 acyclic result records: the cyclic GC would rescan them again and again
    state = {"first": True}

    def claimed(items):  # claimed one by one as the executor draws them (shared --resume runs)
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
        all_keys += study_keys[id(s)]
    stream = None
    try:
        if not results.resume and not tasks and len(vectorized) == 1 and len(studies) == 1 and len(vectorized[0]):
            # a fresh run of one study (the folder is this run's alone): its summaries are written as it goes
            stream = _SummaryStream(outdir, vectorized[0].arrays.layout.n_dof)
        first = state["first"]
        while True:  # passes: another --resume run may hold claims; wait for them, redo those of runs that died
            for s in vectorized:
                _analytic_study(s, study_keys[id(s)], options, results, progress, t0, counters, chunks,
                                count_skipped=first, stream=stream)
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
        if stream is not None:
            stream.abort()
        results.close()
        raise
    finally:
        if gc_enabled:
            gc.enable()
        if own and executor is not None:
            executor.close()
    try:
        results.refresh()  # what other --resume runs on the folder appended
        table = _Table.build(all_keys, results.records, chunks)
        if stream is not None and table.keys != [k for c in chunks for k in c["keys"]]:
            stream.abort()  # not this run's chunks in order after all: written from the table instead
            stream = None
        targets = {}
        for s in studies:
            targets.update(s.targets)
        stats, met = summarize(table, targets)
        _write_summaries(outdir, table, stats, met, results=results.digest(), stream=stream)
    except BaseException:
        if stream is not None:
            stream.abort()
        raise
    finally:
        results.close()
    failed = int(len(table) - table.ok.sum())
    return BatchSummary(total=total, done=counters["done"], failed=failed, skipped=counters["skipped"],
                        seconds=time.perf_counter() - t0, stats=stats, targets=met)


@dataclass
class _Table:
    """Results in columns, for the summaries: dict records (files, --verify cases, resumed lines)
    and the vectorized studies' arrays side by side, in key order."""

    keys: list
    sources: list
    labels: list
    ok: np.ndarray          # (N,) bool
    freq: np.ndarray        # (N, widest) float, NaN-padded
    dom: list | None        # (N,) lists of DOF names (empty when failed); None: see dom_idx
    dom_ke: np.ndarray      # (N, widest) float, NaN-padded
    static_cg: np.ndarray   # (N, 6) float
    verify: list            # (N,) dict or None
    errors: list            # (N,) str or None
    csv: list               # (N,) preformatted CSV body or None
    dom_idx: np.ndarray | None = None   # (N, widest) indices into dom_names (-1: none), when all rows are columns
    dom_names: np.ndarray | None = None
    csv_texts: list | None = None       # the CSV body, chunk by chunk, when every chunk preformatted it

    def dom_of(self, i) -> list:
        """The dominant DOF names of row ``i``."""
        if self.dom is not None:
            return self.dom[i]
        return [str(self.dom_names[k]) for k in self.dom_idx[i] if k >= 0]

    @classmethod
    def build(cls, keys, records, chunks):
        """``records`` key -> dict; ``chunks``: the vectorized studies' column blocks."""
        if chunks and all(c["freq"].shape[1] == chunks[0]["freq"].shape[1] for c in chunks):
            order = [k for c in chunks for k in c["keys"]]
            if order == keys:  # a study alone (the usual Monte Carlo): its columns, concatenated
                return cls._from_chunks(order, chunks)
        where = {}
        for c in chunks:
            for j, k in enumerate(c["keys"]):
                where[k] = (c, j)
        rows = [k for k in keys if k in where or isinstance(records.get(k), dict)]
        n = len(rows)
        widths = [len(records[k]["frequencies_hz"]) for k in rows if k not in where and records[k]["status"] == "ok"]
        widths += [c["freq"].shape[1] for c in chunks]
        width = max(widths + [6])
        t = cls(keys=rows, sources=[None] * n, labels=[None] * n, ok=np.zeros(n, bool),
                freq=np.full((n, width), np.nan), dom=[[]] * n, dom_ke=np.full((n, width), np.nan),
                static_cg=np.full((n, 6), np.nan), verify=[None] * n, errors=[None] * n, csv=[None] * n)
        vec_pos, vec_src = {}, {}
        for i, k in enumerate(rows):
            if k in where:
                c, j = where[k]
                vec_pos.setdefault(id(c), ([], []))
                vec_pos[id(c)][0].append(i)
                vec_pos[id(c)][1].append(j)
                vec_src[id(c)] = c
                continue
            r = records[k]
            t.sources[i], t.labels[i], t.ok[i] = r["source"], r["label"], r["status"] == "ok"
            t.verify[i], t.errors[i] = r.get("verify"), r.get("error")
            if t.ok[i]:
                nf = len(r["frequencies_hz"])
                t.freq[i, :nf] = r["frequencies_hz"]
                t.dom_ke[i, :nf] = r["dominant_ke_percent"]
                t.static_cg[i] = r["static_cg"]
                t.dom[i] = r["dominant_dof"]
        for cid, (pos, idx) in vec_pos.items():
            c = vec_src[cid]
            pos, idx = np.array(pos), np.array(idx)
            nf = c["freq"].shape[1]
            t.ok[pos] = c["ok"][idx]
            t.freq[pos, :nf] = c["freq"][idx]
            t.dom_ke[pos, :nf] = c["dom_ke"][idx]
            t.static_cg[pos] = c["static_cg"][idx]
            for p, j in zip(pos.tolist(), idx.tolist()):
                t.sources[p] = c["source"]
                t.labels[p] = c["labels"][j]
                t.dom[p] = [str(c["dom_names"][k]) for k in c["dom_idx"][j] if k >= 0]
                t.errors[p] = c["errors"][j]
                t.csv[p] = c["csv"][j] if c["csv"] is not None else None  # None: written from the columns
        return t

    @classmethod
    def _from_chunks(cls, rows, chunks):
        n = len(rows)
        cat = lambda name: [x for c in chunks for x in c[name]]  # noqa: E731
        return cls(keys=rows, sources=[c["source"] for c in chunks for _ in c["keys"]], labels=cat("labels"),
                   ok=np.concatenate([c["ok"] for c in chunks]), freq=np.concatenate([c["freq"] for c in chunks]),
                   dom=None, dom_ke=np.concatenate([c["dom_ke"] for c in chunks]),
                   static_cg=np.concatenate([c["static_cg"] for c in chunks]), verify=[None] * n,
                   errors=cat("errors"), csv=[x for c in chunks for x in (c["csv"] or [None] * len(c["keys"]))],
                   csv_texts=[c["csv_text"] for c in chunks] if all(c["csv_text"] is not None for c in chunks)
                   else None, dom_idx=np.concatenate([c["dom_idx"] for c in chunks]),
                   dom_names=chunks[0]["dom_names"] if all(np.array_equal(c["dom_names"], chunks[0]["dom_names"])
                                                           for c in chunks) else None)

    def __len__(self):
        return len(self.keys)


def summarize(table: _Table, targets) -> tuple:
    """Per-frequency statistics over the successful cases, and the share meeting ``targets``.

    With systems of several sizes in one batch, mode j's statistics are over
    the cases that have a mode j; a target counts every mode of each case.
    """
    stats, met = {}, {}
    if not table.ok.any():
        return stats, met
    f = table.freq[table.ok]
    for j in range(f.shape[1]):
        col = f[:, j][np.isfinite(f[:, j])]
        if not col.size:
            continue
        stats[f"mode{j + 1}_hz"] = {"min": float(col.min()), "p5": float(np.percentile(col, 5)),
                                    "median": float(np.median(col)), "p95": float(np.percentile(col, 95)),
                                    "max": float(col.max())}
    if "min_dominant_ke_percent" in targets:
        lim = targets["min_dominant_ke_percent"]
        ke = table.dom_ke[table.ok]
        hit = (ke >= lim) | np.isnan(ke)
        met["dominant_ke_ge_%g_percent" % lim] = {"all_modes": float(np.mean(np.all(hit, axis=1))),
                                                  "per_mode": [float(np.mean(ke[np.isfinite(ke[:, j]), j] >= lim))
                                                               for j in range(ke.shape[1])
                                                               if np.isfinite(ke[:, j]).any()]}
    if "frequency_band_hz" in targets:
        lo, hi = targets["frequency_band_hz"]
        inside = ((f >= lo) & (f <= hi)) | np.isnan(f)
        met[f"frequencies_in_{lo:g}_{hi:g}_hz"] = float(np.mean(np.all(inside, axis=1)))
    return stats, met


def _csv_field(v) -> str:
    v = "" if v is None else str(v)
    return '"' + v.replace('"', '""') + '"' if any(c in v for c in ',"\r\n') else v


def _numbers(values) -> str:
    return float_text(values)  # the same text as the vectorized rows (so a resumed run's CSV is identical)


#: The summary files, written after the results they summarize; summary.json last, with the
#: digest of results.jsonl and of each summary file it vouches for.
SUMMARY_FILES = ("summary.csv", "summary.parquet", "summary.json")


def _stream_tag() -> str:
    """The tag of a summary stream's temporary files: ``stream-PID`` (a later run removes those of a dead one)."""
    return f"stream-{os.getpid()}"


_STREAM_TEMP = re.compile(r"\.summary\.(?:csv|parquet)\.stream-(\d+)\..*\.tmp\.(?:csv|parquet)")


def _remove_dead_streams(outdir):
    """Delete the temporary files of summary streams whose process is gone (a run killed while streaming):
    safe beside live ``--resume`` runs, whose files carry their own live pid."""
    for tmp in Path(outdir).glob(".summary.*.stream-*.tmp*"):
        m = _STREAM_TEMP.fullmatch(tmp.name)
        if m and int(m.group(1)) != os.getpid() and not _alive(int(m.group(1))):
            tmp.unlink(missing_ok=True)


def _remove_summaries(outdir, *, stale: bool = False):
    """Delete the summary files; ``stale``: also the temporary files of a run killed while writing them
    (only a run that holds the folder alone may: a ``--resume`` run beside it may be writing its own)."""
    outdir = Path(outdir)
    for name in SUMMARY_FILES:
        try:
            (outdir / name).unlink()
        except FileNotFoundError:
            pass
        except OSError as exc:
            raise OSError(exc.errno, exc.strerror, str(outdir / name)) from None
        if stale:
            for tmp in outdir.glob(f".{name}.*.tmp*"):
                tmp.unlink(missing_ok=True)


def _summary_cols(nm: int) -> list:
    """The summary table's columns for systems of up to ``nm`` DOF (shorter rows padded)."""
    return (["key", "source", "label", "status"] + [f"f{j}_hz" for j in range(1, nm + 1)]
            + [f"mode{j}_dominant" for j in range(1, nm + 1)]
            + [f"mode{j}_dominant_ke_percent" for j in range(1, nm + 1)]
            + [f"static_{d.lower()}" for d in DOF_NAMES] + ["verify_passed", "verify_max_rel_error", "error"])


def _write_summaries(outdir, table: _Table, stats, met, results=None, stream=None):
    """summary.csv, summary.parquet (with pyarrow), then summary.json.

    ``stream``: a :class:`_SummaryStream` that already wrote the CSV and Parquet files of this table
    chunk by chunk; they are published instead of written again.
    """
    from engsim.io.atomic import write_text_atomic
    outdir = Path(outdir)
    _remove_summaries(outdir)  # never leave a previous run's summary beside these results
    nm = table.freq.shape[1]  # as many mode columns as the largest system has DOF; shorter rows padded
    cols = _summary_cols(nm)
    if stream is not None:
        digests = stream.publish()
    else:
        import threading
        pq_result = {}

        # summary.parquet is written by pyarrow (mostly without the GIL) while the CSV text is built here
        def parquet():
            try:
                pq_result["digest"] = _write_parquet(outdir, table, cols)
            except BaseException as exc:  # raised below, in this thread
                pq_result["error"] = exc

        pq_thread = threading.Thread(target=parquet)
        pq_thread.start()
        try:
            csv_text = ",".join(cols) + "\n" + _csv_body(table, nm)
            write_text_atomic(outdir / "summary.csv", csv_text)
        finally:
            pq_thread.join()
        digests = {"summary.csv": hashlib.sha256(csv_text.encode()).hexdigest()}
        if "error" in pq_result:
            raise pq_result["error"]
        if pq_result.get("digest"):
            digests["summary.parquet"] = pq_result["digest"]
    summary = {"cases": len(table), "failed": int(len(table) - table.ok.sum()), "frequency_stats": stats,
               "targets": met}
    if results is not None:
        summary["summarizes"] = {"results.jsonl": {"lines": results[0], "sha256": results[1]}, "files": digests}
    write_text_atomic(outdir / "summary.json", json.dumps(summary, indent=1) + "\n")


def _csv_body(table: _Table, nm) -> str:
    """The rows of summary.csv (after its header line), each ending in a line break."""
    if table.csv_texts is not None:  # one study's columns, preformatted chunk by chunk
        return "".join(table.csv_texts)
    lines = []
    failed_body = "," * (3 * nm + 5)
    src_cache = {}
    plain = _PLAIN_CSV.fullmatch("".join(table.labels)) is not None  # no label needs quoting
    for i, key in enumerate(table.keys):
        src = table.sources[i]
        if src not in src_cache:
            src_cache[src] = _csv_field(src)
        lab = table.labels[i]
        if not plain:
            lab = _csv_field(lab) if ('"' in lab or "," in lab or "\n" in lab or "\r" in lab) else lab
        pre = table.csv[i]
        if pre is not None:
            n, fs, d, ks, sts = pre
            if n == nm:
                lines.append(f"{key},{src_cache[src]},{lab},ok,{fs},{d},{ks},{sts},,,")
            else:
                pad = "," * (nm - n)
                lines.append(f"{key},{src_cache[src]},{lab},ok,{fs}{pad},{d}{pad},{ks}{pad},{sts},,,")
            continue
        status = "ok" if table.ok[i] else "failed"
        v = table.verify[i] or {}
        if table.ok[i]:
            n = int(np.isfinite(table.freq[i]).sum())
            pad = "," * (nm - n)
            body = ",".join((_numbers(table.freq[i, :n].tolist()) + pad, ",".join(table.dom_of(i)) + pad,
                             _numbers(table.dom_ke[i, :n].tolist()) + pad, _numbers(table.static_cg[i].tolist())))
        else:
            body = failed_body
        tail = ",".join((_csv_field(v.get("passed", "")), _csv_field(v.get("max_rel_error", "")),
                         _csv_field(table.errors[i] or "")))
        lines.append(f"{key},{src_cache[src]},{lab},{status},{body},{tail}")
    return "".join(line + "\n" for line in lines)


def _pyarrow():
    """(pyarrow, pyarrow.parquet), or None without pyarrow (no summary.parquet then)."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    return pa, pq


def _arrow_table(pa, table: _Table, cols):
    """The CSV's columns as a typed arrow table: text columns ``string``, numbers ``double``,
    ``verify_passed`` ``bool``, whatever rows hold; null where the CSV's field is empty (a failed case's
    numbers, the modes a smaller system lacks, the verification of a case that ran none)."""
    nm = table.freq.shape[1]
    num = lambda a: pa.array(a, from_pandas=True)  # noqa: E731 - NaN (no value: a failed case, a shorter row) -> null
    n = len(table)
    one_source = n and table.sources.count(table.sources[0]) == n  # a study: one source (no list to convert)
    data = {"key": table.keys, "source": pa.repeat(pa.scalar(table.sources[0], pa.string()), n) if one_source
            else table.sources, "label": table.labels,
            "status": pa.DictionaryArray.from_arrays(pa.array((~table.ok).astype(np.int8)),
                                                     pa.array(["ok", "failed"])).cast(pa.string())}
    for j in range(nm):
        data[f"f{j + 1}_hz"] = num(table.freq[:, j])
    if table.dom_idx is not None and table.dom_names is not None:  # decoded from indices in C
        names = pa.array([str(x) for x in table.dom_names])
        for j in range(nm):
            idx = table.dom_idx[:, j]
            data[f"mode{j + 1}_dominant"] = pa.DictionaryArray.from_arrays(
                pa.array(np.maximum(idx, 0), mask=idx < 0), names).cast(pa.string())
    else:
        for j in range(nm):
            data[f"mode{j + 1}_dominant"] = [d[j] if j < len(d) else None for d in table.dom]  # dom set: not from chunks
    for j in range(nm):
        data[f"mode{j + 1}_dominant_ke_percent"] = num(table.dom_ke[:, j])
    static = np.where(table.ok[:, None], table.static_cg, np.nan)  # a failed case has none (as in the CSV)
    for j, d in enumerate(DOF_NAMES):
        data[f"static_{d.lower()}"] = num(static[:, j])
    if any(v is not None for v in table.verify):
        data["verify_passed"] = [(v or {}).get("passed") for v in table.verify]
        data["verify_max_rel_error"] = [(v or {}).get("max_rel_error") for v in table.verify]
    else:  # no case ran a verification (the usual study): null columns without a Python list
        data["verify_passed"] = pa.nulls(n, pa.bool_())
        data["verify_max_rel_error"] = pa.nulls(n, pa.float64())
    data["error"] = table.errors
    return pa.table({c: data[c] for c in cols}, schema=_arrow_schema(pa, cols))


def _arrow_schema(pa, cols):
    """The summary columns' arrow types: text ``string``, ``verify_passed`` ``bool``, numbers ``double``."""
    text = {"key", "source", "label", "status", "error"}
    return pa.schema([(c, pa.string() if c in text or c.endswith("_dominant") else
                       pa.bool_() if c == "verify_passed" else pa.float64()) for c in cols])


def _parquet_dictionary(cols) -> list:
    """The Parquet columns worth dictionary encoding: those of few distinct values (keys and labels are
    unique: trying a dictionary on them cost 0.08 s of 0.13 s for 100,000 rows, and 4 MB)."""
    return [c for c in cols if c in ("source", "status", "verify_passed") or c.endswith("_dominant")]


def _write_parquet(outdir, table: _Table, cols):
    """summary.parquet (the CSV's columns, typed) when pyarrow is installed; returns its sha256 (or None)."""
    arrow = _pyarrow()
    if arrow is None:
        return None
    pa, pq = arrow
    tbl = _arrow_table(pa, table, cols)
    from engsim.io.atomic import atomic_path
    with atomic_path(Path(outdir) / "summary.parquet") as tmp:
        pq.write_table(tbl, tmp, use_dictionary=_parquet_dictionary(cols))
    return hashlib.sha256((Path(outdir) / "summary.parquet").read_bytes()).hexdigest()


class _SummaryStream:
    """summary.csv and summary.parquet of a fresh run of one vectorized study (the usual Monte Carlo),
    written chunk by chunk on a background thread while the next chunks are solved and formatted.

    Both go to temporary files beside their targets (:class:`engsim.io.atomic.atomic_path`), renamed
    into place by :meth:`publish` after the whole run: the same CSV bytes and the same Parquet table
    as :func:`_write_summaries` writes from the finished table (one Parquet row group per chunk).
    """

    def __init__(self, outdir, nm: int):
        from engsim.io.atomic import atomic_path
        self.outdir, self.nm, self.cols = Path(outdir), nm, _summary_cols(nm)
        self._files = {}
        self._bg = Background()
        self._csv_fh = None
        self._pq = None  # (pyarrow, writer); opened with the first chunk, on the thread (its import: 0.1 s)
        try:
            self._open("summary.csv", atomic_path(self.outdir / "summary.csv", tag=_stream_tag()))
            self._csv_fh = open(self._files["summary.csv"][1], "wb")
            self._csv_hash = hashlib.sha256()
            self._csv_write(",".join(self.cols).encode() + b"\n")
        except BaseException:
            self.abort()
            raise

    def _open(self, name, ctx):
        self._files[name] = (ctx, ctx.__enter__())

    def _csv_write(self, data: bytes):
        try:
            self._csv_fh.write(data)
        except OSError as exc:
            from engsim.io.atomic import named_os_error
            raise named_os_error(exc, self.outdir / "summary.csv") from None
        self._csv_hash.update(data)

    def add(self, chunk: dict):
        """Queue a finished chunk (a dict of :func:`_format_chunk`)."""
        self._bg.submit(lambda: self._write(chunk))

    def _write(self, chunk):
        table = _Table._from_chunks(chunk["keys"], [chunk])
        text = chunk["csv_text"] if chunk["csv_text"] is not None else _csv_body(table, self.nm)
        self._csv_write(text.encode())
        if self._pq is None:  # the first chunk: open the writer (False: no pyarrow, no Parquet file)
            arrow = _pyarrow()
            self._pq = False
            if arrow is not None:
                from engsim.io.atomic import atomic_path
                pa, pq = arrow
                self._open("summary.parquet", atomic_path(self.outdir / "summary.parquet", tag=_stream_tag()))
                self._pq = (pa, pq.ParquetWriter(self._files["summary.parquet"][1], _arrow_schema(pa, self.cols),
                                                 use_dictionary=_parquet_dictionary(self.cols)))
        if self._pq:
            pa, writer = self._pq
            writer.write_table(_arrow_table(pa, table, self.cols))

    def publish(self) -> dict:
        """Finish both files and rename them into place; their sha256 by name."""
        from engsim.io.atomic import named_os_error
        try:
            self._bg.join()
            try:
                self._csv_fh.flush()
                os.fsync(self._csv_fh.fileno())
            except OSError as exc:
                raise named_os_error(exc, self.outdir / "summary.csv") from None
            self._csv_fh.close()
            digests = {"summary.csv": self._csv_hash.hexdigest()}
            if self._pq:
                self._pq[1].close()
                digests["summary.parquet"] = hashlib.sha256(
                    self._files["summary.parquet"][1].read_bytes()).hexdigest()
        except BaseException:
            self.abort()
            raise
        for name in ("summary.csv", "summary.parquet"):
            if name in self._files:
                ctx, _ = self._files.pop(name)
                ctx.__exit__(None, None, None)
        return digests

    def abort(self):
        """Remove the temporary files (an error, or the run turned out not to be streamable)."""
        try:
            self._bg.join()
        except BaseException:
            pass
        if self._csv_fh is not None:
            self._csv_fh.close()
        if self._pq:
            try:
                self._pq[1].close()
            except Exception:
                pass
        for ctx, tmp in self._files.values():
            Path(tmp).unlink(missing_ok=True)
        self._files.clear()


def case_systems(outdir, *, files=(), studies=(), options: BatchOptions | None = None) -> dict:
    """The cases of a batch by key (the keys :func:`run_batch` gives them for the same
    ``outdir``, files, studies and options): key -> ``(load, source, label)``, where
    ``load()`` returns the case's :class:`~engsim.model.system.EngineSystem` (read or built
    only when called; for ``engsim batch --report``'s per-case reports)."""
    import dataclasses
    options = options or BatchOptions()
    if options.animate:
        options = dataclasses.replace(options, outdir=str(outdir))
    out = {}
    for t in file_tasks(files, options):
        def load(path=t.path):
            from engsim.io import read_input
            return read_input(path)
        out[t.key] = (load, t.source, t.label)
    record = options.record()
    for s in studies:
        labels = s.arrays.labels
        for i, key in enumerate(_study_keys(s, record)):
            out[key] = (lambda s=s, i=i: s.system(i), s.path, labels[i])
    return out

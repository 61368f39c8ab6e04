"""A fresh run of one analytic study, streamed: memory of a few chunks, whatever the number of cases.

The study's cases are generated chunk by chunk (:meth:`engsim.studies.design.Study.chunks`), solved one
chunk ahead of their formatting, and every output streams: ``results.jsonl`` and the CSV and Parquet
summaries are appended chunk by chunk (``results="full"``), or not written at all (``results="summary"``:
``summary.json`` alone).  Nothing is kept per case but each mode's frequencies, written to a temporary
file beside the results (:class:`SummaryColumns`, 8 bytes per case and mode), from which the summary's
quantiles are computed exactly at the end, one mode at a time (numpy's own percentiles of the whole
column: the same numbers as a run that kept every case); the target shares are counts.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from engsim.analysis import kernel
from engsim.studies.batch.summaries import SummaryStream, column_file, write_summary_json
from engsim.studies.batch.table import band_target, column_stats, ke_target
from engsim.studies.batch.tasks import record_labels, study_key_prefix
from engsim.studies.batch.vectorized import chunk_cases, format_chunk

__all__ = ["SummaryColumns", "stream_study", "RESULTS_MODES"]

#: What a batch writes: ``"full"`` (results.jsonl, summary.csv, summary.parquet, summary.json) or
#: ``"summary"`` (summary.json alone).
RESULTS_MODES = ("full", "summary")


class SummaryColumns:
    """What a streamed study keeps for its summary: counts for the targets, and each mode's frequencies
    of the successful cases in a temporary file (:func:`engsim.studies.batch.summaries.column_file`).

    :meth:`finish` gives the statistics and target shares of :func:`engsim.studies.batch.table.summarize`
    over the same cases, exactly (the same expressions on the same values), reading one mode's column at a
    time: at the end, memory of one column (8 bytes per case), while the run goes, of nothing per case.
    """

    def __init__(self, outdir, nm: int, targets: dict):
        from engsim.io.atomic import named_os_error
        self.paths = [column_file(outdir, j + 1) for j in range(nm)]
        self.targets = targets
        self.cases = self.ok = 0
        self.ke_all = self.band = 0
        self.ke_hit = np.zeros(nm, dtype=np.int64)
        self.ke_n = np.zeros(nm, dtype=np.int64)
        self.counts = np.zeros(nm, dtype=np.int64)
        self._fh = []
        try:
            for p in self.paths:
                self._fh.append(open(p, "wb"))
        except OSError as exc:
            self.abort()
            raise named_os_error(exc, p) from None

    def add(self, ok, freq, dom_ke):
        """A chunk's cases: ``ok`` (n,), their frequencies and dominant KE shares (n, nm) (any value where
        not ok)."""
        from engsim.io.atomic import named_os_error
        self.cases += len(ok)
        f, ke = freq[ok], dom_ke[ok]
        self.ok += len(f)
        for j, fh in enumerate(self._fh):
            col = f[:, j][np.isfinite(f[:, j])]
            self.counts[j] += col.size
            try:
                fh.write(np.ascontiguousarray(col, dtype="<f8").tobytes())
            except OSError as exc:
                raise named_os_error(exc, self.paths[j]) from None
        if "min_dominant_ke_percent" in self.targets:
            lim = self.targets["min_dominant_ke_percent"]
            self.ke_all += int(np.sum(np.all((ke >= lim) | np.isnan(ke), axis=1)))
            fin = np.isfinite(ke)
            self.ke_n += fin.sum(axis=0)
            self.ke_hit += ((ke >= lim) & fin).sum(axis=0)
        if "frequency_band_hz" in self.targets:
            lo, hi = self.targets["frequency_band_hz"]
            self.band += int(np.sum(np.all(((f >= lo) & (f <= hi)) | np.isnan(f), axis=1)))

    def finish(self) -> tuple:
        """``(stats, met)`` as :func:`engsim.studies.batch.table.summarize` gives them; the files removed."""
        from engsim.io.atomic import named_os_error
        stats, met = {}, {}
        try:
            for j, fh in enumerate(self._fh):
                try:
                    fh.close()
                except OSError as exc:
                    raise named_os_error(exc, self.paths[j]) from None
            if not self.ok:
                return stats, met
            for j, p in enumerate(self.paths):
                if self.counts[j]:
                    col = np.fromfile(p, dtype="<f8")
                    stats[f"mode{j + 1}_hz"] = column_stats(col)
                    del col
                p.unlink(missing_ok=True)
        finally:
            self.abort()
        # np.mean of a boolean array is its count over its length, in float64: the same number
        if "min_dominant_ke_percent" in self.targets:
            lim = self.targets["min_dominant_ke_percent"]
            met[ke_target(lim)] = {"all_modes": self.ke_all / self.ok,
                                   "per_mode": [int(h) / int(n) for h, n in zip(self.ke_hit, self.ke_n) if n]}
        if "frequency_band_hz" in self.targets:
            lo, hi = self.targets["frequency_band_hz"]
            met[band_target(lo, hi)] = self.band / self.ok
        return stats, met

    def abort(self):
        """Close and remove the temporary files."""
        for fh in self._fh:
            try:
                fh.close()
            except OSError:
                pass
        self._fh = []
        for p in self.paths:
            Path(p).unlink(missing_ok=True)


def stream_study(study, outdir, options, results, *, full: bool, progress, t0, counters, chunk=None) -> tuple:
    """Run every case of ``study`` in chunks into ``results`` (with ``full``: results.jsonl and the CSV
    and Parquet summaries, streamed) and write summary.json.  Returns ``(cases, failed, stats, met)``.

    ``chunk``: cases per chunk (default :func:`engsim.studies.batch.vectorized.chunk_cases`, from the
    system's size and a memory budget; the results do not depend on it).
    """
    layout = study.layout
    nm = layout.n_dof
    size = int(chunk or chunk_cases(layout))
    prefix = study_key_prefix(study, options)
    ratio = options["ratio"]
    head_opts, src = json.dumps(options, sort_keys=True), json.dumps(study.path)
    names = np.array(record_labels(layout))
    multi = layout.n_bodies > 1
    columns = SummaryColumns(outdir, nm, study.targets)
    stream = None
    try:
        if full:
            stream = SummaryStream(outdir, nm)
        for start, labels, sol in _solved_ahead(study.chunks(size), ratio):
            n = len(sol.ok)
            if full:
                kept = []
                format_chunk(study.path, [f"{prefix}{i:08x}" for i in range(start, start + n)], labels, sol,
                             names, multi, head_opts, src, results, kept, mark=False)
                stream.add(kept[0])
                columns.add(kept[0]["ok"], kept[0]["freq"], kept[0]["dom_ke"])
                failed = int(np.sum(~kept[0]["ok"]))
                del kept
            else:
                ke = sol.kinetic_energy_percent
                dom_ke = np.take_along_axis(ke, np.argmax(ke, axis=-1)[..., None], axis=-1)[..., 0]
                columns.add(sol.ok, sol.frequencies_hz, dom_ke)
                failed = int(np.sum(~sol.ok))
            counters["done"] += n
            counters["failed"] += failed
            if progress:
                progress(counters["done"], counters["failed"], counters["total"],
                         counters["done"] / max(time.perf_counter() - t0, 1e-9))
        stats, met = columns.finish()
        cases, failed = columns.cases, columns.cases - columns.ok
        if full:
            digests = stream.publish()
            stream = None
            write_summary_json(outdir, cases, failed, stats, met, results=results.digest(), digests=digests)
        else:
            write_summary_json(outdir, cases, failed, stats, met)
    except BaseException:
        columns.abort()
        if stream is not None:
            stream.abort()
        raise
    return cases, failed, stats, met


def _solved_ahead(chunks, ratio):
    """``(start, labels, solution)`` of each chunk in order.  The chunks are generated here and solved on
    a pool of threads, one per core (mostly in LAPACK, without the GIL), a chunk ahead of each: while the
    caller formats this chunk, the next ones are being solved; at most one chunk more than the pool's
    threads is alive beside the caller's."""
    import os
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor

    from engsim.util.blas import one_blas_thread
    workers = os.cpu_count() or 1
    pending = deque()
    # each product is small (a chunk's rates by the unit basis): OpenBLAS threads of their own only contend
    with one_blas_thread(), ThreadPoolExecutor(workers) as pool:
        try:
            for start, arrays in chunks:
                pending.append((start, arrays.labels,
                                pool.submit(kernel.solve_batch, arrays, ratio=ratio, threads=1)))
                if len(pending) > workers:
                    start, labels, fut = pending.popleft()
                    yield start, labels, fut.result()
            while pending:
                start, labels, fut = pending.popleft()
                yield start, labels, fut.result()
        finally:
            for _, _, fut in pending:
                fut.cancel()

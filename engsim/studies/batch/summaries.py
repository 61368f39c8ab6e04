"""The summary files of a batch: ``summary.csv``, ``summary.parquet`` (with pyarrow), ``summary.json``.

They are written after the results they summarize, from a :class:`~engsim.studies.batch.table.ResultTable`;
``summary.json`` last, with the digest of ``results.jsonl`` and of each summary file it vouches for.  A
fresh run of one vectorized study streams the CSV and Parquet files chunk by chunk on a background
thread (:class:`SummaryStream`): the same bytes as when written from the finished table.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from pathlib import Path

import numpy as np

from engsim.model.system import DOF_NAMES
from engsim.studies.batch.results import process_alive
from engsim.studies.batch.table import ResultTable
from engsim.studies.numtext import float_text
from engsim.util.background import Background

__all__ = ["SUMMARY_FILES", "write_summaries", "remove_summaries", "remove_dead_streams", "summary_cols",
           "csv_body", "csv_field", "PLAIN_CSV", "pyarrow_modules", "SummaryStream", "write_summary_json",
           "column_file", "file_sha256"]

#: Text that a CSV field holds without quotes (no comma, quote or line break).
PLAIN_CSV = re.compile(r'[^,"\r\n]*')


def csv_field(v) -> str:
    """``v`` as a CSV field: quoted (quotes doubled) when it holds a comma, a quote or a line break."""
    v = "" if v is None else str(v)
    return '"' + v.replace('"', '""') + '"' if any(c in v for c in ',"\r\n') else v


def _numbers(values) -> str:
    return float_text(values)  # the same text as the vectorized rows (so a resumed run's CSV is identical)


#: The summary files, written after the results they summarize; summary.json last, with the
#: digest of results.jsonl and of each summary file it vouches for.
SUMMARY_FILES = ("summary.csv", "summary.parquet", "summary.json")


def file_sha256(path) -> str:
    """The sha256 of a file, read a block at a time (a large study's summary.parquet is not held whole)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _stream_tag() -> str:
    """The tag of a summary stream's temporary files: ``stream-PID`` (a later run removes those of a dead one)."""
    return f"stream-{os.getpid()}"


_STREAM_TEMP = re.compile(r"\.summary\.(?:csv|parquet)\.stream-(\d+)\..*\.tmp\.(?:csv|parquet)"
                          r"|\.summary\.json\.stream-(\d+)\.tmp\.f\d+")


def column_file(outdir, j: int) -> Path:
    """The temporary file that holds mode ``j``'s frequencies (from 1) while a streamed study runs
    (:class:`engsim.studies.batch.stream.SummaryColumns`); removed at its end, or by a later run."""
    return Path(outdir) / f".summary.json.{_stream_tag()}.tmp.f{j}"


def remove_dead_streams(outdir):
    """Delete the temporary files of summary streams whose process is gone (a run killed while streaming):
    safe beside live resumed runs, whose files carry their own live pid."""
    for tmp in Path(outdir).glob(".summary.*.stream-*.tmp*"):
        m = _STREAM_TEMP.fullmatch(tmp.name)
        pid = m and int(m.group(1) or m.group(2))
        if m and pid != os.getpid() and not process_alive(pid):
            tmp.unlink(missing_ok=True)


def remove_summaries(outdir, *, stale: bool = False):
    """Delete the summary files; ``stale``: also the temporary files of a run killed while writing them
    (only a run that holds the folder alone may: a resumed run beside it may be writing its own)."""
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


def summary_cols(nm: int, quantities=()) -> list:
    """The summary table's columns for systems of up to ``nm`` DOF (shorter rows padded), then those of a
    study's forced-response ``quantities`` (their column names; N or Hz), when it has any."""
    return (["key", "source", "label", "status"] + [f"f{j}_hz" for j in range(1, nm + 1)]
            + [f"mode{j}_dominant" for j in range(1, nm + 1)]
            + [f"mode{j}_dominant_ke_percent" for j in range(1, nm + 1)]
            + [f"static_{d.lower()}" for d in DOF_NAMES] + ["verify_passed", "verify_max_rel_error", "error"]
            + list(quantities))


def write_summaries(outdir, table: ResultTable, stats, met, results=None, stream=None):
    """summary.csv, summary.parquet (with pyarrow), then summary.json.

    ``stream``: a :class:`SummaryStream` that already wrote the CSV and Parquet files of this table
    chunk by chunk; they are published instead of written again.
    """
    from engsim.io.atomic import write_text_atomic
    outdir = Path(outdir)
    remove_summaries(outdir)  # never leave a previous run's summary beside these results
    nm = table.freq.shape[1]  # as many mode columns as the largest system has DOF; shorter rows padded
    cols = summary_cols(nm, table.quantities or ())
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
            csv_text = ",".join(cols) + "\n" + csv_body(table, nm)
            write_text_atomic(outdir / "summary.csv", csv_text)
        finally:
            pq_thread.join()
        digests = {"summary.csv": hashlib.sha256(csv_text.encode()).hexdigest()}
        if "error" in pq_result:
            raise pq_result["error"]
        if pq_result.get("digest"):
            digests["summary.parquet"] = pq_result["digest"]
    from engsim.studies.batch.table import quantity_stats
    write_summary_json(outdir, len(table), int(len(table) - table.ok.sum()), stats, met, results=results,
                       digests=digests, quantities=quantity_stats(table))


def write_summary_json(outdir, cases: int, failed: int, stats, met, *, results=None, digests=None,
                       quantities=None):
    """summary.json: the counts, the statistics and targets; with ``results`` ``(lines, sha256)`` of
    results.jsonl, what it summarizes (and ``digests``, the summary files' sha256 by name); ``quantities``:
    the statistics of a study's forced-response quantities by column (``quantity_stats``, only when given)."""
    from engsim.io.atomic import write_text_atomic
    summary = {"cases": cases, "failed": failed, "frequency_stats": stats, "targets": met}
    if quantities:
        summary["quantity_stats"] = quantities
    if results is not None:
        summary["summarizes"] = {"results.jsonl": {"lines": results[0], "sha256": results[1]},
                                 "files": digests or {}}
    write_text_atomic(Path(outdir) / "summary.json", json.dumps(summary, indent=1) + "\n")


def csv_body(table: ResultTable, nm) -> str:
    """The rows of summary.csv (after its header line), each ending in a line break."""
    if table.csv_texts is not None:  # one study's columns, preformatted chunk by chunk
        return "".join(table.csv_texts)
    qcols = list(table.quantities or ())
    qtail = [""] * len(table) if not qcols else [
        "," + ",".join("" if not np.isfinite(v) else _numbers([v]) for v in row)
        for row in np.column_stack([table.quantities[c] for c in qcols]).tolist()]
    lines = []
    failed_body = "," * (3 * nm + 5)
    src_cache = {}
    plain = PLAIN_CSV.fullmatch("".join(table.labels)) is not None  # no label needs quoting
    for i, key in enumerate(table.keys):
        src = table.sources[i]
        if src not in src_cache:
            src_cache[src] = csv_field(src)
        lab = table.labels[i]
        if not plain:
            lab = csv_field(lab) if ('"' in lab or "," in lab or "\n" in lab or "\r" in lab) else lab
        pre = table.csv[i]
        if pre is not None:
            n, fs, d, ks, sts = pre
            if n == nm:
                lines.append(f"{key},{src_cache[src]},{lab},ok,{fs},{d},{ks},{sts},,,{qtail[i]}")
            else:
                pad = "," * (nm - n)
                lines.append(f"{key},{src_cache[src]},{lab},ok,{fs}{pad},{d}{pad},{ks}{pad},{sts},,,{qtail[i]}")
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
        tail = ",".join((csv_field(v.get("passed", "")), csv_field(v.get("max_rel_error", "")),
                         csv_field(table.errors[i] or "")))
        lines.append(f"{key},{src_cache[src]},{lab},{status},{body},{tail}{qtail[i]}")
    return "".join(line + "\n" for line in lines)


def pyarrow_modules():
    """(pyarrow, pyarrow.parquet), or None without pyarrow (no summary.parquet then)."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    return pa, pq


def _arrow_table(pa, table: ResultTable, cols):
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
    for c, col in (table.quantities or {}).items():
        data[c] = num(col)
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


def _write_parquet(outdir, table: ResultTable, cols):
    """summary.parquet (the CSV's columns, typed) when pyarrow is installed; returns its sha256 (or None)."""
    arrow = pyarrow_modules()
    if arrow is None:
        return None
    pa, pq = arrow
    tbl = _arrow_table(pa, table, cols)
    from engsim.io.atomic import atomic_path
    with atomic_path(Path(outdir) / "summary.parquet") as tmp:
        pq.write_table(tbl, tmp, use_dictionary=_parquet_dictionary(cols))
    return file_sha256(Path(outdir) / "summary.parquet")


class SummaryStream:
    """summary.csv and summary.parquet of a fresh run of one vectorized study (the usual Monte Carlo),
    written chunk by chunk on a background thread while the next chunks are solved and formatted.

    Both go to temporary files beside their targets (:class:`engsim.io.atomic.atomic_path`), renamed
    into place by :meth:`publish` after the whole run: the same CSV bytes and the same Parquet table
    as :func:`write_summaries` writes from the finished table (one Parquet row group per chunk).
    """

    def __init__(self, outdir, nm: int):
        from engsim.io.atomic import atomic_path
        self.outdir, self.nm, self.cols = Path(outdir), nm, summary_cols(nm)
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
        """Queue a finished chunk (a dict of :func:`engsim.studies.batch.vectorized.format_chunk`)."""
        self._bg.submit(lambda: self._write(chunk))

    def _write(self, chunk):
        table = ResultTable.from_chunks(chunk["keys"], [chunk])
        text = chunk["csv_text"] if chunk["csv_text"] is not None else csv_body(table, self.nm)
        self._csv_write(text.encode())
        from engsim.io.atomic import named_os_error
        try:
            if self._pq is None:  # the first chunk: open the writer (False: no pyarrow, no Parquet file)
                arrow = pyarrow_modules()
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
        except OSError as exc:  # pyarrow's names no file (a full disk)
            raise named_os_error(exc, self.outdir / "summary.parquet") from None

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
                try:
                    self._pq[1].close()
                except OSError as exc:
                    raise named_os_error(exc, self.outdir / "summary.parquet") from None
                digests["summary.parquet"] = file_sha256(self._files["summary.parquet"][1])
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


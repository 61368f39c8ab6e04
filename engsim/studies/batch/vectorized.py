"""The vectorized path of analytic-only studies: cases assembled and solved in numpy batches.

A study's cases are solved chunk by chunk with the batched kernel (:func:`engsim.analysis.kernel.solve_batch`,
the one kernel: :func:`engsim.analysis.solution.solve` is it with N = 1), the next chunk's solve running
beside this one's formatting; each chunk's floats become text once, for the JSON lines and the CSV rows
alike.  :func:`analytic_study` (a resumed run, several studies) keeps each chunk's results in columns for
the summaries; a fresh run of one study is streamed instead (:mod:`engsim.studies.batch.stream`), in chunks
of :func:`chunk_cases`, and keeps none.
"""

from __future__ import annotations

import json
import re
import time

import numpy as np

from engsim.analysis import kernel
from engsim.analysis.linear import SINGULAR_HINT
from engsim.studies.batch.summaries import PLAIN_CSV, csv_field
from engsim.studies.batch.tasks import record_labels
from engsim.studies.numtext import float_rows

__all__ = ["ANALYTIC_CHUNK", "CHUNK_MEMORY", "analytic_study", "format_chunk", "dom_strings", "PLAIN_JSON",
           "case_bytes", "chunk_cases"]

#: Most cases per numpy batch in analytic-only studies; two of the kernel's thread chunks (kernel.CHUNK),
#: so that each call splits evenly over two cores.  :func:`chunk_cases` may choose fewer (larger systems).
ANALYTIC_CHUNK = 16_384

#: Memory a chunk of cases may take while it is solved and formatted, bytes; about three chunks are
#: alive at once (one solved ahead, one formatted, one being written), whatever the study's size.
CHUNK_MEMORY = 48 * 2**20


def case_bytes(layout) -> int:
    """The memory one case takes while its chunk is solved and formatted, bytes (an upper estimate from the
    system's size: the kernel's n x n matrices and modes, a case's text and its Python strings)."""
    n, m = layout.n_dof, layout.n_mounts
    return 8 * (12 * n * n + 40 * m) + 2_000 + 120 * n


def chunk_cases(layout, memory: int = CHUNK_MEMORY) -> int:
    """Cases per chunk: as many as ``memory`` holds (:func:`case_bytes`; at least 64), at most
    :data:`ANALYTIC_CHUNK`; chosen from the system's size, never from the number of cases."""
    return int(min(ANALYTIC_CHUNK, max(64, memory // case_bytes(layout))))

#: Text that JSON writes as it is between quotes (json.dumps escapes ", \\, control and non-ASCII characters).
PLAIN_JSON = re.compile(r'[ !#-\[\]-~]*')


def analytic_study(study, keys, options, results, progress, t0, counters, chunks, *, count_skipped=True):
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
    names = np.array(record_labels(arrays.layout))
    multi = arrays.layout.n_bodies > 1

    def claimed():  # the chunks of cases this run computes (another resumed run on the folder may have some)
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
    chunk_iter = claimed()  # claimed one chunk ahead, not all at once: shared resumed runs split the work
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
                if idx[-1] - idx[0] == len(idx) - 1:  # consecutive cases (a fresh run): slices
                    ckeys, labels = keys[idx[0]:idx[-1] + 1], arrays.labels[idx[0]:idx[-1] + 1]
                else:
                    ckeys, labels = [keys[i] for i in idx], [arrays.labels[i] for i in idx]
                format_chunk(study.path, ckeys, labels, fut.result(), names, multi, head_opts, src, results, chunks)
                counters["done"] += len(idx)
                if not count_skipped:
                    counters["skipped"] -= len(idx)  # counted as skipped (claimed elsewhere) in the first pass
                counters["failed"] += int(np.sum(~chunks[-1]["ok"]))
                if progress:
                    progress(counters["done"] + counters["skipped"], counters["failed"], counters["total"],
                             counters["done"] / max(time.perf_counter() - t0, 1e-9))
            pending = (nxt, nxt_fut) if nxt is not None else None


def dom_strings(dom, names, *seps) -> list:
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


def format_chunk(source, ckeys, labels, sol, names, multi, head_opts, src, results, chunks, *, mark=True):
    """Append a solved chunk's lines to results.jsonl; keep its columns (and CSV text) for the summaries.

    ``source``: the study's path; ``ckeys``, ``labels``: the chunk's cases; ``mark``: the keys are marked done
    in ``results`` (a streamed run, which keeps no record per case, does not).

    Each float becomes text once (one call per column block, see numtext), for the JSON
    line and the CSV row.  When every case of the chunk succeeded, the lines are one
    ``str.join`` over the interleaved columns (no Python-level work per case).
    """
    from itertools import chain, repeat
    freq, ke, static, ok = sol.frequencies_hz, sol.kinetic_energy_percent, sol.static, sol.ok
    dom = np.argmax(ke, axis=-1)
    dom_ke = np.take_along_axis(ke, dom[..., None], axis=-1)[..., 0]
    fs_l, ks_l, st_l = float_rows(freq), float_rows(dom_ke), float_rows(static[:, :6])
    full_l = float_rows(static) if multi else None
    nf, n = freq.shape[1], len(ckeys)
    json_plain = PLAIN_JSON.fullmatch("".join(labels)) is not None  # then a label is its own JSON text
    lab_json = labels if json_plain else [json.dumps(lab)[1:-1] for lab in labels]
    src_csv = csv_field(source)
    lab_csv = labels if PLAIN_CSV.fullmatch("".join(labels)) is not None else [csv_field(lab) for lab in labels]
    dom_json, dom_csv = dom_strings(dom, names, '", "', ",")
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
    results.append_text(text, keys=ckeys, mark=mark)
    chunks.append({"keys": ckeys, "source": source, "labels": labels, "ok": ok.copy(),
                   "freq": np.where(ok[:, None], freq, np.nan), "dom_ke": np.where(ok[:, None], dom_ke, np.nan),
                   "static_cg": static[:, :6], "dom_idx": np.where(ok[:, None], dom, -1), "dom_names": names,
                   "errors": errors, "csv": csv, "csv_text": csv_text})


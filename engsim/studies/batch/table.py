"""A batch's results in columns, and their statistics: what the summary files are written from.

:class:`ResultTable` puts the dict records (files, verified cases, resumed lines) and the vectorized
studies' column blocks side by side, in key order; :func:`summarize` computes the per-mode frequency
statistics and the share of cases meeting a study's targets, :func:`quantity_stats` those of a study's
forced-response quantities.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ResultTable", "summarize", "quantity_stats", "column_stats", "ke_target", "band_target"]


@dataclass
class ResultTable:
    """Results in columns, for the summaries: dict records (files, verified cases, resumed lines)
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
    quantities: dict | None = None      # forced-response quantity column -> (N,) float (NaN: failed, or none)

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
                return cls.from_chunks(order, chunks)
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
                for c, v in (r.get("quantities") or {}).items():
                    if t.quantities is None:
                        t.quantities = {}
                    t.quantities.setdefault(c, np.full(n, np.nan))[i] = v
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
    def from_chunks(cls, rows, chunks):
        """The table of vectorized column blocks alone (``rows``: their keys, in order)."""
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


def column_stats(col) -> dict:
    """min, p5, median, p95 and max of a frequency column (its finite values; numpy's percentiles, linear
    interpolation: they depend on the values alone, not on their order).  ``col`` may be reordered."""
    return {"min": float(col.min()), "p5": float(np.percentile(col, 5, overwrite_input=True)),
            "median": float(np.median(col, overwrite_input=True)),
            "p95": float(np.percentile(col, 95, overwrite_input=True)), "max": float(col.max())}


def ke_target(lim) -> str:
    """The name of a ``min_dominant_ke_percent`` target's share."""
    return "dominant_ke_ge_%g_percent" % lim


def band_target(lo, hi) -> str:
    """The name of a ``frequency_band_hz`` target's share."""
    return f"frequencies_in_{lo:g}_{hi:g}_hz"


def quantity_stats(table: ResultTable) -> dict:
    """:func:`column_stats` of each forced-response quantity column over the cases that have it (N or Hz);
    empty without quantities."""
    out = {}
    for c, col in (table.quantities or {}).items():
        col = col[np.isfinite(col)]
        if col.size:
            out[c] = column_stats(col.copy())
    return out


def summarize(table: ResultTable, targets) -> tuple:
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
        stats[f"mode{j + 1}_hz"] = column_stats(col)
    if "min_dominant_ke_percent" in targets:
        lim = targets["min_dominant_ke_percent"]
        ke = table.dom_ke[table.ok]
        hit = (ke >= lim) | np.isnan(ke)
        met[ke_target(lim)] = {"all_modes": float(np.mean(np.all(hit, axis=1))),
                               "per_mode": [float(np.mean(ke[np.isfinite(ke[:, j]), j] >= lim))
                                            for j in range(ke.shape[1]) if np.isfinite(ke[:, j]).any()]}
    if "frequency_band_hz" in targets:
        lo, hi = targets["frequency_band_hz"]
        inside = ((f >= lo) & (f <= hi)) | np.isnan(f)
        met[band_target(lo, hi)] = float(np.mean(np.all(inside, axis=1)))
    return stats, met

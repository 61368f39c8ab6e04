"""The index page over a batch (``engsim batch --report``): its summary statistics, links to the design reports
of its worst cases, and every case ranked by a column of ``summary.csv``, worst first.

- :func:`build_batch_index` -> ``(html, BatchIndexResult)``; :func:`write_batch_index` writes it atomically
- :func:`ranked_keys` -- the successful cases' keys, worst first
- :data:`DEFAULT_SORT`, :data:`MAX_INDEX_ROWS`, :data:`INDEX_TAIL_ROWS`, :data:`VISIBLE_INDEX_ROWS`
"""

from __future__ import annotations

import csv as _csv
import dataclasses
import datetime as _dt
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from engsim.errors import OptionError
from engsim.report.html.page import FREQUENCY_DECIMALS, escape, fmt, page, paragraph, section, table

__all__ = ["BatchIndexResult", "build_batch_index", "write_batch_index", "ranked_keys", "DEFAULT_SORT",
           "MAX_INDEX_ROWS", "INDEX_TAIL_ROWS", "VISIBLE_INDEX_ROWS"]

#: The batch index lists every case up to this many rows ...
MAX_INDEX_ROWS = 10_000
#: ... otherwise the best and the worst this many by the chosen column.
INDEX_TAIL_ROWS = 1_000
#: Rows of the index shown (laid out) at first and after each sort; the rest are in the page, hidden until
#: "show all" (10,000 rows of 33 cells took Chromium 12 s to lay out and 9 to 13 s per sort; 500, under 1 s).
VISIBLE_INDEX_ROWS = 500

#: The index's default ranking: the smallest dominant kinetic-energy share over a case's modes
#: (the worst decoupled mode; low is worse).
DEFAULT_SORT = "min_dominant_ke_percent"

#: Columns of ``summary.csv`` that hold text, not numbers.
_TEXT_COLUMNS = ("key", "source", "label", "status", "error")


@dataclass(frozen=True)
class BatchIndexResult:
    """The index page: ``rows`` shown of ``cases``, ``worst`` the keys of the worst cases by the
    sort column (worst first; the per-case reports are made for the first N of them)."""

    cases: int
    rows: int
    sort_column: str
    worst: tuple
    failed: int
    bytes: int = 0
    path: Path | None = None
    case_reports: tuple = field(default=())


def _read_summary(outdir):
    """``(header, rows, summary)`` of ``outdir``'s summary.csv and summary.json."""
    outdir = Path(outdir)
    with open(outdir / "summary.csv", newline="", encoding="utf-8") as fh:
        rows = list(_csv.reader(fh))
    summary = json.loads((outdir / "summary.json").read_text(encoding="utf-8"))
    return rows[0], rows[1:], summary


def _as_float(s):
    """``s`` as a finite float, or None."""
    try:
        v = float(s)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _with_worst_mode(header, rows):
    """``(header, records)``: the summary's columns and rows with the derived :data:`DEFAULT_SORT` column
    (the worst-decoupled mode of each case) after the first four."""
    nm = sum(1 for c in header if re.fullmatch(r"f\d+_hz", c))
    ke_cols = [header.index(f"mode{j}_dominant_ke_percent") for j in range(1, nm + 1)]
    records = []
    for r in rows:
        ke = [v for v in (_as_float(r[j]) for j in ke_cols) if v is not None]
        records.append(r[:4] + [repr(min(ke)) if ke else ""] + r[4:])
    return header[:4] + [DEFAULT_SORT] + header[4:], records


def _rank(header, records, sort, worst):
    """``(ranked, failed)``: the successful cases with a number in column ``sort``, worst first, and the failed.

    Raises
    ------
    OptionError
        For an unknown column, a ``worst`` other than low/high, or a column without numbers.
    """
    if sort not in header:
        numeric = [c for c in header if c not in _TEXT_COLUMNS and not c.endswith("_dominant") and c != "verify_passed"]
        raise OptionError(f"report_sort={sort!r}: not a summary column; use one of {', '.join(numeric)}")
    if worst not in ("low", "high"):
        raise OptionError(f"report_worst={worst!r}: must be low or high")
    col = header.index(sort)
    ok = [r for r in records if r[3] == "ok" and _as_float(r[col]) is not None]
    if records and not ok and any(r[3] == "ok" for r in records):
        raise OptionError(f"report_sort={sort!r}: the column has no numbers in this batch")
    failed = [r for r in records if r[3] != "ok"]
    return sorted(ok, key=lambda r: _as_float(r[col]), reverse=(worst == "high")), failed


def _shown(ranked, failed, n, sort):
    """``(rows, note)``: every case up to :data:`MAX_INDEX_ROWS`, else the worst and the best
    :data:`INDEX_TAIL_ROWS` (and as many failed), and the caption that says which."""
    if n <= MAX_INDEX_ROWS:
        return ranked + failed, f"all {n} cases, worst first by {sort}"
    tail = INDEX_TAIL_ROWS
    shown = ranked[:tail] + (ranked[-tail:] if len(ranked) > tail else []) + failed[:tail]
    note = (f"{n} cases: the worst {min(tail, len(ranked))} and the best {min(tail, max(len(ranked) - tail, 0))} "
            f"by {sort}" + (f", and {min(tail, len(failed))} of the {len(failed)} failed cases" if failed else ""))
    return shown, note


def _case_row(r, header, rank, links, num_cols, err_col) -> str:
    """One case's cells: its rank (a dash when failed), every column (the key linked to its report), the error."""
    cells = [f"<td class=n>{rank[id(r)]}</td>" if id(r) in rank else "<td class=t>\u2013</td>"]
    for i, h in enumerate(header):
        if i == err_col:
            continue
        v = r[i] if i < len(r) else ""
        if i == 0 and v in links:
            cells.append(f'<td class=t><a href="{escape(links[v])}"><code>{escape(v)}</code></a></td>')
        elif i in num_cols and _as_float(v) is not None:
            x = _as_float(v)
            spec = f".{FREQUENCY_DECIMALS}f" if h.endswith("_hz") else (".1f" if "ke_percent" in h else ".4g")
            cells.append(f"<td class=n>{fmt(x, spec)}</td>")  # no data-v: 10,000 rows stay light
        elif h == "status":
            cells.append("<td class=t>" + ("ok" if v == "ok" else "<span class=fail>failed</span>") + "</td>")
        else:
            cells.append(f"<td class=t>{escape(v)}</td>")
    cells.append(f"<td class=t>{escape(r[err_col] if err_col < len(r) else '')}</td>")
    return "".join(cells)


def _cases_table(header, shown, ranked, note, links) -> str:
    """The sortable table of the cases ``shown``; beyond :data:`VISIBLE_INDEX_ROWS` rows hidden until "show all"."""
    out_head = ["rank"] + [h for h in header if h != "error"] + ["error"]
    err_col = header.index("error")
    num_cols = {i for i, h in enumerate(header) if h not in _TEXT_COLUMNS and not h.endswith("_dominant")}
    rank = {id(r): i + 1 for i, r in enumerate(ranked)}
    body = []
    for r in shown:
        # beyond the first VISIBLE_INDEX_ROWS the rows are in the page but hidden (not laid out)
        body.append(("<tr>" if len(body) < VISIBLE_INDEX_ROWS else "<tr hidden>")
                    + _case_row(r, header, rank, links, num_cols, err_col) + "</tr>")
    units = {h: (" (Hz)" if h.endswith("_hz") else " (%)" if "ke_percent" in h else
                 " (m or rad)" if h.startswith("static_") else "") for h in out_head}
    more = len(body) > VISIBLE_INDEX_ROWS
    show = (f"; the first {VISIBLE_INDEX_ROWS} of {len(body)} rows are shown (a sort ranks all of them) "
            f"<button type=button data-all=cases>show all {len(body)} rows</button>" if more else "")
    return ("<div class=scroll><table id=\"cases\" class=\"sortable\""
            + (f" data-rows={VISIBLE_INDEX_ROWS}" if more else "") + f"><caption>{escape(note)}; click a header to sort"
            + show + "</caption><thead><tr>" + "".join(f"<th>{escape(h + units.get(h, ''))}</th>" for h in out_head)
            + "</tr></thead><tbody>\n" + "\n".join(body) + "\n</tbody></table></div>")


def _summary_html(summary, sort, worst, n, n_failed) -> str:
    """The glance (cases, failed, the ranking), the frequency statistics and the targets met of ``summary.json``."""
    stats = summary.get("frequency_stats") or {}
    srows = [[name.replace("_hz", ""), st.get("min"), st.get("p5"), st.get("median"), st.get("p95"), st.get("max")]
             for name, st in stats.items()]
    o = [f"<div class=glance><div>cases<b>{summary.get('cases', n)}</b></div><div>failed<b>"
         f"{summary.get('failed', n_failed)}</b></div><div>ranked by<b>{escape(sort)}</b></div><div>worse end<b>"
         f"{'lowest' if worst == 'low' else 'highest'}</b></div></div>"]
    if srows:
        o.append(table(["mode", "min (Hz)", "p5 (Hz)", "median (Hz)", "p95 (Hz)", "max (Hz)"], srows,
                       formats=[None] + [f".{FREQUENCY_DECIMALS}f"] * 5, tid="frequency-stats",
                       caption="Natural frequencies over the successful cases"))
    targets = summary.get("targets") or {}
    if targets:
        trows = []
        for name, share in targets.items():
            val = share.get("all_modes") if isinstance(share, dict) else share
            trows.append([name, None if val is None else 100 * val])
        o.append(table(["target", "cases meeting it (%)"], trows, formats=[None, ".1f"], tid="targets"))
    o.append(paragraph("Statistics from summary.json; every number of the table from summary.csv (the whole batch "
                       "is in results.jsonl and summary.csv)."))
    return "\n".join(o)


def _index_header(page_title, outdir, command) -> str:
    """The title and the facts of the index: the version, the results folder, the date (now, UTC), the command."""
    from engsim.util.version import ENGSIM_VERSION as __version__
    prov_html = (f"<dl class=meta><dt>engsim</dt><dd>{escape(__version__)}</dd><dt>results</dt><dd><code>"
                 f"{escape(str(outdir))}</code></dd><dt>date</dt><dd>"
                 f"{escape(_dt.datetime.now(_dt.timezone.utc).strftime('%Y-%m-%d %H:%M:%S UTC'))}</dd>"
                 + (f"<dt>command</dt><dd><code id=command>{escape(command)}</code></dd>" if command else "") + "</dl>")
    return f"<h1>{escape(page_title)}</h1><div class=muted>engsim batch index</div>{prov_html}"


def build_batch_index(outdir, *, sort: str = DEFAULT_SORT, worst: str = "low", case_reports=(),
                      title: str = "", command: str = "") -> tuple:
    """The index page over a batch's ``summary.csv`` / ``summary.json`` in ``outdir``.

    ``sort``: a summary column (``f1_hz``, ``mode3_dominant_ke_percent``, ``verify_max_rel_error``,
    ...) or :data:`DEFAULT_SORT`; ``worst``: ``"low"`` or ``"high"`` (which end is worse).
    ``case_reports``: [(key, relative href)] of per-case reports to link.
    Returns ``(html, BatchIndexResult)``.

    Raises
    ------
    OptionError
        For an unknown or non-numeric sort column (named ``report_sort``, as ``engsim batch`` calls it), or a
        ``worst`` other than low or high (``report_worst``).
    """
    header, rows, summary = _read_summary(outdir)
    header, records = _with_worst_mode(header, rows)
    ranked, failed = _rank(header, records, sort, worst)
    n = len(records)
    shown, note = _shown(ranked, failed, n, sort)
    sections = [section("summary", "Summary statistics", _summary_html(summary, sort, worst, n, len(failed)))]
    if case_reports:
        label = {r[0]: r[2] for r in records}
        items = "".join(f'<li><a href="{escape(h)}"><code>{escape(k)}</code></a> {escape(label.get(k, ""))}</li>'
                        for k, h in case_reports)
        sections.append(section("reports", f"Design reports of the {len(case_reports)} worst cases",
                                f"<ol>{items}</ol>"))
    sections.append(section("cases", "Cases", _cases_table(header, shown, ranked, note, dict(case_reports))))
    toc = [("summary", "Summary statistics")] + ([("reports", "Case reports")] if case_reports else []) + \
        [("cases", "Cases")]
    page_title = title or "engsim batch"
    text = page(page_title, _index_header(page_title, outdir, command), toc, "\n".join(sections))
    worst_keys = tuple(r[0] for r in ranked)
    return text, BatchIndexResult(cases=n, rows=len(shown), sort_column=sort, worst=worst_keys, failed=len(failed),
                                  bytes=len(text.encode("utf-8")))


def ranked_keys(outdir, *, sort: str = DEFAULT_SORT, worst: str = "low") -> tuple:
    """The keys of a batch's successful cases, worst first by ``sort`` (see :func:`build_batch_index`)."""
    return build_batch_index(outdir, sort=sort, worst=worst)[1].worst


def write_batch_index(outdir, path=None, **kwargs) -> BatchIndexResult:
    """:func:`build_batch_index`, written atomically to ``path`` (default ``outdir/index.html``)."""
    from engsim.io.atomic import write_text_atomic
    path = Path(path) if path is not None else Path(outdir) / "index.html"
    text, result = build_batch_index(outdir, **kwargs)
    write_text_atomic(path, text)
    return dataclasses.replace(result, path=path)

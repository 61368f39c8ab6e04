"""The page: markup, style sheet, script and escaping shared by every HTML page of engsim.

Everything here formats: a number in a format spec (``-`` for None, NaN and infinity), a table cell
(numbers right-aligned with the full value in ``data-v`` for sorting, text left), a table, a section, a
verdict, a kinetic-energy heat map, matplotlib's SVG made inline (every id prefixed), and the page's
skeleton.  No framework, no CDN, no external request of any kind.

Public names: :data:`CSS`, :data:`SORT_JS`, :data:`FREQUENCY_DECIMALS`, :class:`Raw`, :func:`escape`,
:func:`finite`, :func:`fmt`, :func:`cell`, :func:`table`, :func:`verdict`, :func:`section`,
:func:`paragraph`, :func:`heat_table`, :func:`inline_svg`, :class:`SvgPlots`, :func:`page`.
"""

from __future__ import annotations

import html as _html
import math
import re
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["CSS", "SORT_JS", "FREQUENCY_DECIMALS", "Raw", "escape", "finite", "fmt", "cell", "table", "verdict",
           "section", "paragraph", "heat_table", "inline_svg", "SvgPlots", "page", "free_dof_labels"]

#: Decimals of a natural frequency in the report (0.001 Hz: well below any test's or
#: tolerance's resolution on 1-50 Hz modes, and what ``engsim frf`` prints).
FREQUENCY_DECIMALS = 3


#: The whole style sheet (print-friendly; no web fonts).
CSS = """
:root{--fg:#1b1f24;--muted:#5b6470;--line:#d0d7de;--head:#f3f5f8;--ok:#1a7f37;--bad:#cf222e;--accent:#0b5cad}
*{box-sizing:border-box}
body{font:14px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,"DejaVu Sans",Arial,sans-serif;color:var(--fg);
margin:0 auto;max-width:1240px;padding:16px 24px 48px}
h1{font-size:24px;margin:8px 0 4px}h2{font-size:19px;margin:32px 0 8px;border-bottom:2px solid var(--line);
padding-bottom:4px}h3{font-size:15px;margin:18px 0 6px}
p.note,.muted{color:var(--muted)}
header .meta{display:grid;grid-template-columns:max-content 1fr;gap:2px 14px;font-size:13px;margin:8px 0}
header .meta dt{color:var(--muted)}header .meta dd{margin:0;word-break:break-all}
code,.mono{font-family:"DejaVu Sans Mono",Menlo,Consolas,monospace;font-size:12.5px}
nav.toc{font-size:13px;margin:10px 0 0}nav.toc a{margin-right:12px;color:var(--accent);text-decoration:none}
table{border-collapse:collapse;margin:6px 0 12px;font-size:13px}
caption{caption-side:top;text-align:left;font-weight:600;padding:2px 0 4px}
th,td{border:1px solid var(--line);padding:3px 8px}
th{background:var(--head);font-weight:600;text-align:center;white-space:nowrap}
td.n{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
td.t{text-align:left}
table.sortable th{cursor:pointer}table.sortable th:hover{background:#e6ebf1}
th.asc::after{content:" \\25B2"}th.desc::after{content:" \\25BC"}
.pass{color:var(--ok);font-weight:600}.fail{color:var(--bad);font-weight:700}
.verdict{display:inline-block;padding:3px 10px;border-radius:4px;font-weight:700;color:#fff}
.verdict.pass{background:var(--ok)}.verdict.fail{background:var(--bad)}
.glance{display:flex;flex-wrap:wrap;gap:10px;margin:10px 0}
.glance div{border:1px solid var(--line);border-radius:6px;padding:6px 12px;background:#fafbfc}
.glance b{display:block;font-size:17px}
figure{margin:8px 0 16px}figure svg,figure img{max-width:100%;height:auto;display:block}
figcaption{color:var(--muted);font-size:12.5px}
video{max-width:100%;background:#000}
.videos{display:grid;grid-template-columns:repeat(auto-fill,minmax(380px,1fr));gap:14px}
details{margin:6px 0 12px}summary{cursor:pointer;color:var(--accent)}
.scroll{overflow-x:auto}
@media print{nav.toc,video{display:none}h2{break-after:avoid}table,figure{break-inside:avoid}}
"""


#: The page's only script: click a header of a ``table.sortable`` to sort by that column
#: (numbers by value, text alphabetically; a second click reverses).
SORT_JS = """
document.querySelectorAll("table.sortable").forEach(function(t){
 var lim=+t.getAttribute("data-rows")||0;
 t.querySelectorAll("thead th").forEach(function(th,i){th.addEventListener("click",function(){
  var b=t.tBodies[0],asc=!th.classList.contains("asc"),s=asc?1:-1;
  var r=Array.prototype.map.call(b.rows,function(x){var c=x.cells[i],v=c?c.getAttribute("data-v"):"";
   if(v===null)v=c.textContent;var n=parseFloat(v);
   return /^\\s*[-+]?(\\d|\\.\\d)/.test(v)&&!isNaN(n)?[0,n,x]:[1,v.toLowerCase(),x]});
  r.sort(function(p,q){return p[0]-q[0]||(p[1]<q[1]?-s:p[1]>q[1]?s:0)});
  var f=document.createDocumentFragment();r.forEach(function(x,k){x[2].hidden=lim>0&&k>=lim;f.appendChild(x[2])});
  b.appendChild(f);
  t.querySelectorAll("thead th").forEach(function(h){h.classList.remove("asc","desc")});
  th.classList.add(asc?"asc":"desc")})});
 var all=document.querySelector("button[data-all='"+t.id+"']");
 if(all)all.addEventListener("click",function(){lim=0;t.removeAttribute("data-rows");
  Array.prototype.forEach.call(t.tBodies[0].rows,function(x){x.hidden=false});all.remove()})});
"""


class Raw(str):
    """Text that is already HTML."""


def escape(text) -> str:
    """``text`` escaped for HTML (quotes too), unless it is :class:`Raw` (already HTML)."""
    return text if isinstance(text, Raw) else _html.escape(str(text), quote=True)


def finite(v) -> bool:
    """Whether ``v`` is a finite real number (not a bool, not None, not NaN or infinity)."""
    return isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) and math.isfinite(v)


def fmt(v, spec: str) -> str:
    """A number in ``spec`` ('.3f', '.4g', ...); '-' for None, NaN and infinity (never 'nan')."""
    if v is None or not finite(v):
        return "\u2013"
    text = format(float(v), spec)
    return "0" + text[2:] if text.startswith("-0") and float(text) == 0 else text


def cell(v, spec=None):
    """One <td>: numbers right-aligned with the full value in data-v (for sorting), text left."""
    if isinstance(v, Raw):
        return f"<td class=t>{v}</td>"
    if isinstance(v, (bool, np.bool_)):
        return f"<td class=t>{'yes' if v else 'no'}</td>"
    if finite(v) or (isinstance(v, float) and not math.isfinite(v)):
        shown = fmt(v, spec or ".6g")
        data = f' data-v="{float(v)!r}"' if finite(v) else ""
        return f"<td class=n{data}>{shown}</td>"
    if v is None:
        return "<td class=t>\u2013</td>"
    return f"<td class=t>{escape(v)}</td>"


def table(head, rows, *, formats=None, caption=None, tid=None, sortable=False, cls="") -> str:
    """An HTML table; ``formats`` one format spec per column (None: text / .6g)."""
    formats = list(formats or [])
    klass = " ".join(c for c in (cls, "sortable" if sortable else "") if c)
    attrs = (f' id="{tid}"' if tid else "") + (f' class="{klass}"' if klass else "")
    o = [f"<div class=scroll><table{attrs}>"]
    if caption:
        o.append(f"<caption>{escape(caption)}</caption>")
    o.append("<thead><tr>" + "".join(f"<th>{escape(h)}</th>" for h in head) + "</tr></thead><tbody>")
    for row in rows:
        o.append("<tr>" + "".join(cell(v, formats[j] if j < len(formats) else None) for j, v in enumerate(row))
                 + "</tr>")
    o.append("</tbody></table></div>")
    return "\n".join(o)


def verdict(ok) -> Raw:
    """``pass`` / ``FAIL`` (coloured), or a dash for None (not judged)."""
    if ok is None:
        return Raw("<span class=muted>\u2013</span>")
    return Raw("<span class=pass>pass</span>" if ok else "<span class=fail>FAIL</span>")


def section(sid, title, body) -> str:
    """One ``<section>`` with its id (the table of contents links it) and heading."""
    return f'<section id="{sid}"><h2>{escape(title)}</h2>\n{body}\n</section>'


def paragraph(text, cls="note") -> str:
    """One ``<p>`` of class ``cls`` (``note``: muted; ``fail``: red)."""
    return f"<p class={cls}>{escape(text)}</p>"


def heat_table(ke, row_labels, col_names, tid, *, caption):
    """The kinetic-energy distribution as a table whose cells are shaded by their share (a heat
    map that pastes into a spreadsheet as numbers); the dominant cell outlined."""
    o = [f"<div class=scroll><table id=\"{tid}\" class=\"heat\"><caption>{escape(caption)}</caption>"
         "<thead><tr><th>mode</th>"
         + "".join(f"<th>{escape(c)} (%)</th>" for c in col_names) + "</tr></thead><tbody>"]
    for i, row in enumerate(ke):
        dom = int(np.argmax(row))
        cells = []
        for j, v in enumerate(row):
            a = min(max(float(v), 0.0), 100.0) / 100.0
            bg = f"rgba(11,92,173,{0.08 + 0.85 * a:.3f})" if a > 0.005 else "transparent"
            fg = "#fff" if a > 0.55 else "inherit"
            ring = ";outline:2px solid #cf222e;outline-offset:-2px" if j == dom else ""
            cells.append(f'<td class=n data-v="{float(v)!r}" style="background:{bg};color:{fg}{ring}">'
                         f"{fmt(v, '.1f')}</td>")
        o.append(f"<tr><td class=t>{escape(row_labels[i])}</td>" + "".join(cells) + "</tr>")
    o.append("</tbody></table></div>")
    return "\n".join(o)


def inline_svg(svg_text: str, prefix: str) -> str:
    """matplotlib's SVG without its XML prolog, every id prefixed (several SVGs on one page
    must not share an id: a clip path of one plot would clip another)."""
    s = re.sub(r"^\s*<\?xml[^>]*\?>\s*", "", svg_text)
    s = re.sub(r"<!DOCTYPE[^>]*>\s*", "", s)
    s = re.sub(r"<!--.*?-->\s*", "", s, flags=re.S)
    s = re.sub(r"<metadata>.*?</metadata>\s*", "", s, flags=re.S)  # RDF with namespace URLs; nothing to show
    ids = set(re.findall(r'\bid="([^"]+)"', s))
    if ids:
        s = re.sub(r'\bid="([^"]+)"', lambda m: f'id="{prefix}-{m.group(1)}"', s)
        s = re.sub(r'url\(#([^)]+)\)', lambda m: f"url(#{prefix}-{m.group(1)})" if m.group(1) in ids else m.group(0), s)
        s = re.sub(r'href="#([^"]+)"', lambda m: f'href="#{prefix}-{m.group(1)}"' if m.group(1) in ids
                   else m.group(0), s)
    return s


class SvgPlots:
    """Runs a :mod:`engsim.report.plots` function (or any ``fn(..., path)`` that saves a figure) into a
    temporary SVG and returns it inline; :meth:`close` removes the temporary folder."""

    def __init__(self):
        self.n = 0
        self.tmp = tempfile.TemporaryDirectory(prefix="engsim-report-")

    def svg(self, fn, *args, **kwargs) -> str:
        """``fn(*args, path, **kwargs)`` into a temporary SVG, returned inline (ids prefixed)."""
        import matplotlib
        self.n += 1
        path = Path(self.tmp.name) / f"plot{self.n}.svg"
        # real text in the SVG (selectable, smaller); a fixed hash salt: the same input gives the same page
        with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": "engsim"}):
            fn(*args, path, **kwargs)
        return inline_svg(path.read_text(encoding="utf-8"), f"fig{self.n}")

    def figure(self, fn, *args, caption="", **kwargs) -> str:
        """:meth:`svg` in a ``<figure>`` with its caption."""
        return f"<figure>{self.svg(fn, *args, **kwargs)}<figcaption>{escape(caption)}</figcaption></figure>"

    def close(self):
        """Remove the temporary folder."""
        self.tmp.cleanup()


def page(title, header, toc, body) -> str:
    """The whole page: ``header`` (HTML) and a table of contents of ``toc`` [(section id, title)] above
    ``body`` (HTML), the style sheet and the sort script inline."""
    nav = "".join(f'<a href="#{sid}">{escape(t)}</a>' for sid, t in toc)
    return ("<!DOCTYPE html>\n<html lang=en>\n<head>\n<meta charset=utf-8>\n"
            '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
            f"<meta name=generator content=engsim>\n<title>{escape(title)}</title>\n"
            # a data: favicon: no request for /favicon.ico (a failed request on file://)
            '<link rel=icon href="data:,">\n'
            f"<style>{CSS}</style>\n</head>\n<body>\n<header>{header}<nav class=toc>{nav}</nav></header>\n<main>\n"
            f"{body}\n</main>\n<script>{SORT_JS}</script>\n</body>\n</html>\n")


def free_dof_labels(system) -> list:
    """The labels of the system's free DOF, as the matrices and the modes hold them (every DOF when each body
    has six; the engine's bare ``X`` ... ``THETAZ`` for one body)."""
    from engsim.model.system import dof_names
    names = list(dof_names(system.body_names, bare_single_body=True))
    return names if not system.is_reduced else [names[i] for i in system.free_index]

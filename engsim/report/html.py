"""The design report: one self-contained HTML page per design (``engsim report``),
and an index page over a batch (``engsim batch --report``).

The page opens from disk in any current browser with no network access: plain
HTML and CSS, every picture inline (SVG plots from :mod:`engsim.report.plots`,
the axes picture as a PNG data URI, mode videos as base64 MP4 and optionally
WebM/VP9), and a few lines of script that sort a table when its header is
clicked.  No framework, no CDN, no external request of any kind.  Tables are
real HTML tables (they paste into a spreadsheet as cells), each number with its
unit in the column header.

Public names:

- :class:`ReportOptions` -- what the page holds and how the analyses run
- :class:`Provenance` -- version, input name and SHA-256, date, command line
- :func:`provenance` -- a :class:`Provenance` for an input file and a command line
- :func:`read_include` / :func:`include_kind` -- JSON of ``optimize``, ``static``,
  ``calibrate``, ``transient`` (or ``verify``, or anything else) for ``--include``
- :func:`build_report` -> ``(html, ReportResult)``; :func:`write_report` writes it atomically
- :func:`build_batch_index` / :func:`write_batch_index` -- the batch's index page
- :data:`CSS`, :data:`SORT_JS` -- the page's whole style sheet and script

MuJoCo is imported only inside the functions that need it (the axes picture,
``verify``, the videos), never at import.
"""

from __future__ import annotations

import base64
import csv as _csv
import datetime as _dt
import hashlib
import html as _html
import json
import math
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from engsim.errors import InputError, OptionError

__all__ = ["ReportOptions", "Provenance", "provenance", "ReportResult", "Include", "read_include", "include_kind",
           "INCLUDE_KINDS", "build_report", "write_report", "build_batch_index", "write_batch_index",
           "BatchIndexResult", "ranked_keys", "DEFAULT_SORT", "CSS", "SORT_JS", "FREQUENCY_DECIMALS", "MAX_INDEX_ROWS", "INDEX_TAIL_ROWS"]

#: Decimals of a natural frequency in the report (0.001 Hz: well below any test's or
#: tolerance's resolution on 1-50 Hz modes, and what ``engsim frf`` prints).
FREQUENCY_DECIMALS = 3

#: The batch index lists every case up to this many rows ...
MAX_INDEX_ROWS = 10_000
#: ... otherwise the best and the worst this many by the chosen column.
INDEX_TAIL_ROWS = 1_000
#: Rows of the index shown (laid out) at first and after each sort; the rest are in the page, hidden until
#: "show all" (10,000 rows of 33 cells took Chromium 12 s to lay out and 9 to 13 s per sort; 500, under 1 s).
VISIBLE_INDEX_ROWS = 500

#: Kinds of ``--include`` JSON recognised by their keys (anything else: a key/value table).
INCLUDE_KINDS = ("optimize", "static", "calibrate", "transient", "verify", "generic")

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


# --------------------------------------------------------------------------- small HTML pieces
class _Raw(str):
    """Text that is already HTML."""


def _e(text) -> str:
    return text if isinstance(text, _Raw) else _html.escape(str(text), quote=True)


def _finite(v) -> bool:
    return isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) and math.isfinite(v)


def _fmt(v, spec: str) -> str:
    """A number in ``spec`` ('.3f', '.4g', ...); '-' for None, NaN and infinity (never 'nan')."""
    if v is None or not _finite(v):
        return "\u2013"
    text = format(float(v), spec)
    return "0" + text[2:] if text.startswith("-0") and float(text) == 0 else text


def _cell(v, spec=None):
    """One <td>: numbers right-aligned with the full value in data-v (for sorting), text left."""
    if isinstance(v, _Raw):
        return f"<td class=t>{v}</td>"
    if isinstance(v, (bool, np.bool_)):
        return f"<td class=t>{'yes' if v else 'no'}</td>"
    if _finite(v) or (isinstance(v, float) and not math.isfinite(v)):
        shown = _fmt(v, spec or ".6g")
        data = f' data-v="{float(v)!r}"' if _finite(v) else ""
        return f"<td class=n{data}>{shown}</td>"
    if v is None:
        return "<td class=t>\u2013</td>"
    return f"<td class=t>{_e(v)}</td>"


def _table(head, rows, *, formats=None, caption=None, tid=None, sortable=False, cls="") -> str:
    """An HTML table; ``formats`` one format spec per column (None: text / .6g)."""
    formats = list(formats or [])
    klass = " ".join(c for c in (cls, "sortable" if sortable else "") if c)
    attrs = (f' id="{tid}"' if tid else "") + (f' class="{klass}"' if klass else "")
    o = [f"<div class=scroll><table{attrs}>"]
    if caption:
        o.append(f"<caption>{_e(caption)}</caption>")
    o.append("<thead><tr>" + "".join(f"<th>{_e(h)}</th>" for h in head) + "</tr></thead><tbody>")
    for row in rows:
        o.append("<tr>" + "".join(_cell(v, formats[j] if j < len(formats) else None) for j, v in enumerate(row))
                 + "</tr>")
    o.append("</tbody></table></div>")
    return "\n".join(o)


def _verdict(ok) -> _Raw:
    if ok is None:
        return _Raw("<span class=muted>\u2013</span>")
    return _Raw("<span class=pass>pass</span>" if ok else "<span class=fail>FAIL</span>")


def _section(sid, title, body) -> str:
    return f'<section id="{sid}"><h2>{_e(title)}</h2>\n{body}\n</section>'


def _p(text, cls="note") -> str:
    return f"<p class={cls}>{_e(text)}</p>"


def _inline_svg(svg_text: str, prefix: str) -> str:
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


class _Plots:
    """Runs a :mod:`engsim.report.plots` function into a temporary SVG and returns it inline."""

    def __init__(self):
        self.n = 0
        self.tmp = tempfile.TemporaryDirectory(prefix="engsim-report-")

    def svg(self, fn, *args, **kwargs) -> str:
        import matplotlib
        self.n += 1
        path = Path(self.tmp.name) / f"plot{self.n}.svg"
        # real text in the SVG (selectable, smaller); a fixed hash salt: the same input gives the same page
        with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": "engsim"}):
            fn(*args, path, **kwargs)
        return _inline_svg(path.read_text(encoding="utf-8"), f"fig{self.n}")

    def figure(self, fn, *args, caption="", **kwargs) -> str:
        return f"<figure>{self.svg(fn, *args, **kwargs)}<figcaption>{_e(caption)}</figcaption></figure>"

    def close(self):
        self.tmp.cleanup()


# --------------------------------------------------------------------------- options and provenance
@dataclass(frozen=True)
class ReportOptions:
    """What ``engsim report`` puts on the page.

    Attributes
    ----------
    ratio : float or None -- dynamic / static stiffness ratio of the static deflection (None: the file's)
    excitations : tuple of str -- unit loads of the FRF sections (``engsim frf --excite`` syntax)
    fmin, fmax : float, Hz -- FRF range
    n_frequencies : int or None -- FRF points (default: ``engsim frf``'s grid)
    damping : str -- ``both``, ``viscous``, ``structural``, ``none``
    idle_rpm : float or None -- idle speed of the idle-shake table (None: no table)
    cylinders, harmonics : int; torque_amplitude : tuple of float, N*m
    picture : bool -- the torque roll axis / elastic axes picture (MuJoCo offscreen rendering)
    verify : engsim.sim.verify.VerifyOptions or None -- run the MuJoCo cross-validation
    videos : bool -- embed one MP4 per mode; ``webm``: also WebM/VP9 (for browsers without H.264)
    video_width, video_height, video_fps, video_cycles -- the embedded videos
    geometry : engsim.render.video.Geometry or None -- wireframe of the picture and videos
    design : engsim.studies.optimize.DesignSpec or None -- the design file's targets evaluated here
    case : str or None -- a load case: the page describes that operating point (``solve --case``'s
        tangent model; the FRF, idle shake, picture and videos on the same tangent, as ``frf --case``)
    """

    ratio: float | None = None
    excitations: tuple = ("torque:crank",)
    fmin: float = 1.0
    fmax: float = 50.0
    n_frequencies: int | None = None
    damping: str = "both"
    idle_rpm: float | None = None
    cylinders: int = 6
    harmonics: int = 3
    torque_amplitude: tuple = (100.0,)
    picture: bool = True
    verify: object = None
    videos: bool = False
    webm: bool = False
    video_width: int = 640
    video_height: int = 360
    video_fps: int = 24
    video_cycles: float = 2.0
    geometry: object = None
    design: object = None
    case: str | None = None

    def __post_init__(self):
        if self.ratio is not None and not (_finite(self.ratio) and self.ratio > 0):
            raise OptionError(f"ratio must be a positive number, got {self.ratio!r}")
        if isinstance(self.excitations, str):
            object.__setattr__(self, "excitations", (self.excitations,))
        object.__setattr__(self, "excitations", tuple(self.excitations))
        if not self.excitations:
            raise OptionError("give at least one excitation (e.g. torque:y)")
        if not (_finite(self.fmin) and _finite(self.fmax) and 0 < self.fmin < self.fmax):
            raise OptionError(f"the FRF range needs 0 < fmin < fmax, got {self.fmin!r} .. {self.fmax!r}")
        amps = self.torque_amplitude
        object.__setattr__(self, "torque_amplitude", tuple(float(a) for a in np.atleast_1d(amps)))


@dataclass(frozen=True)
class Provenance:
    """The header's facts, so that a reader can reproduce the page."""

    version: str
    input_name: str
    input_sha256: str
    date: str
    command: str


def provenance(input_path, command: str, *, date: str | None = None) -> Provenance:
    """The :class:`Provenance` of a report of ``input_path`` made by ``command`` (now, UTC)."""
    from engsim.util.version import ENGSIM_VERSION as __version__
    p = Path(input_path)
    digest = hashlib.sha256(p.read_bytes()).hexdigest()
    when = date or _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")
    return Provenance(version=__version__, input_name=p.name, input_sha256=digest, date=when, command=command)


@dataclass(frozen=True)
class ReportResult:
    """What a report holds: ``sections`` (ids), ``verified`` (None without ``--verify``),
    ``video_bytes`` (the embedded videos' encoded size), ``bytes`` (the page)."""

    sections: tuple
    verified: bool | None
    video_bytes: int
    bytes: int
    path: Path | None = None
    includes: tuple = ()


# --------------------------------------------------------------------------- --include
@dataclass(frozen=True)
class Include:
    """One ``--include`` file: its name, the JSON, and the kind recognised by its keys."""

    name: str
    kind: str
    data: object


def include_kind(data) -> str:
    """The command whose ``--json`` ``data`` is, recognised by the pinned keys:
    ``optimize`` (feasible, objective, variables, constraints), ``static`` (``cases`` of
    {converged, cg_displacement, ...}), ``calibrate`` (measured_hz, singular_values,
    pairing), ``transient`` (peaks, time_on_stops_s, limit_used_max), ``verify``
    (linearized, blind, modes); else ``generic``."""
    if not isinstance(data, dict):
        return "generic"
    keys = set(data)
    if {"feasible", "objective", "variables", "constraints"} <= keys:
        return "optimize"
    cases = data.get("cases")
    if (isinstance(cases, list) and cases and all(isinstance(c, dict) for c in cases)
            and all({"converged", "cg_displacement"} & set(c) for c in cases)):
        return "static"
    if len({"measured_hz", "singular_values", "pairing", "unidentified", "residual_percent"} & keys) >= 2:
        return "calibrate"
    if len({"peaks", "time_on_stops_s", "limit_used_max"} & keys) >= 2:
        return "transient"
    if {"linearized", "blind", "modes", "passed"} <= keys or {"case", "equilibrium", "linearized", "passed"} <= keys:
        return "verify"
    return "generic"


def read_include(path) -> Include:
    """Read an ``--include`` JSON file (the checks of every input: regular file, size, UTF-8).

    Raises
    ------
    InputError
        Naming the file and line when it is not JSON.
    """
    from engsim.io.validate import read_input_text
    text = read_input_text(path, utf8=True, what="JSON file written by engsim optimize/static/calibrate/transient")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"not JSON: {exc.msg} (column {exc.colno})", path=str(path), line=exc.lineno,
                         field="--include",
                         hint="give the JSON that engsim optimize/static/calibrate/transient --json wrote") from None
    return Include(name=Path(path).name, kind=include_kind(data), data=data)


# --------------------------------------------------------------------------- the design report
_DOF_UNITS = ("m", "m", "m", "rad", "rad", "rad")


def _dof_names(system):
    from engsim.model.system import DOF_NAMES
    return list(DOF_NAMES) if system.n_bodies == 1 else list(system.dof_names)


def _matrix_table(mat, names, unit_note, tid, spec=".6g"):
    rows = [[n] + list(map(float, r)) for n, r in zip(names, mat)]
    return _p(unit_note) + _table([""] + list(names), rows, formats=[None] + [spec] * len(names), tid=tid)


def _ke_heat_table(ke, row_labels, col_names, tid, *, caption):
    """The kinetic-energy distribution as a table whose cells are shaded by their share (a heat
    map that pastes into a spreadsheet as numbers); the dominant cell outlined."""
    o = [f"<div class=scroll><table id=\"{tid}\" class=\"heat\"><caption>{_e(caption)}</caption><thead><tr><th>mode</th>"
         + "".join(f"<th>{_e(c)} (%)</th>" for c in col_names) + "</tr></thead><tbody>"]
    for i, row in enumerate(ke):
        dom = int(np.argmax(row))
        cells = []
        for j, v in enumerate(row):
            a = min(max(float(v), 0.0), 100.0) / 100.0
            bg = f"rgba(11,92,173,{0.08 + 0.85 * a:.3f})" if a > 0.005 else "transparent"
            fg = "#fff" if a > 0.55 else "inherit"
            ring = ";outline:2px solid #cf222e;outline-offset:-2px" if j == dom else ""
            cells.append(f'<td class=n data-v="{float(v)!r}" style="background:{bg};color:{fg}{ring}">'
                         f"{_fmt(v, '.1f')}</td>")
        o.append(f"<tr><td class=t>{_e(row_labels[i])}</td>" + "".join(cells) + "</tr>")
    o.append("</tbody></table></div>")
    return "\n".join(o)


def _input_section(system, sol):
    from engsim.model.system import AXIS_NAMES
    o = []
    rows = []
    for b in system.all_bodies:
        inn = np.asarray(b.inertia)
        rows.append([b.name, b.mass, *b.cg, inn[0, 0], inn[1, 1], inn[2, 2], inn[0, 1], inn[0, 2], inn[1, 2]])
    o.append(_table(["body", "mass (kg)", "C.G. X (m)", "C.G. Y (m)", "C.G. Z (m)", "Ixx (kg m^2)", "Iyy (kg m^2)",
                     "Izz (kg m^2)", "Ixy (kg m^2)", "Ixz (kg m^2)", "Iyz (kg m^2)"], rows,
                    formats=[None, ".2f"] + [".4f"] * 3 + [".4f"] * 6, tid="bodies",
                    caption="Bodies (inertia tensor about the C.G. in reference axes; off-diagonals are the "
                            "negatives of the products of inertia)"))
    o.append(_p(f"Weight of the engine {system.weight:.1f} N (gravity {system.gravity:g} m/s^2); "
                f"{system.n_mounts} mounts; DOF order X Y Z THETAX THETAY THETAZ at each C.G."))
    axes = [a.replace("_", "/") for a in AXIS_NAMES]
    rows = [[m.name, f"{m.base} \u2192 {m.carried}", *m.position, *m.rates, *m.angles_deg] for m in system.mounts]
    head = (["mount", "between (base \u2192 carried)", "X (m)", "Y (m)", "Z (m)"]
            + [f"k {a} (N/m)" for a in axes] + ["\u03b8x (deg)", "\u03b8y (deg)", "\u03b8z (deg)"])
    o.append(_table(head, rows, formats=[None, None] + [".4f"] * 3 + [".0f"] * 3 + [".1f"] * 3, tid="mounts",
                    caption="Mounts: positions (global), dynamic rates along compression P, lateral Q, fore/aft R, "
                            "orientation angles"))
    rows = [[m.name, *m.viscous, *m.structural] for m in system.mounts]
    head = ["mount"] + [f"c {a} (N s/m)" for a in axes] + [f"d {a} (N/m)" for a in axes]
    o.append(_table(head, rows, formats=[None] + [".1f"] * 6, tid="mount-damping",
                    caption="Mount damping: viscous c and structural d (complex stiffness k + i d/\u03c0)"))
    return "\n".join(o)


def _dynamic_section(system) -> str:
    """The mount axes with a frequency-dependent stiffness (tables, hydraulic and Maxwell models: issue 12),
    their loss-angle peaks, and the effective natural frequencies beside the reference-rate ones."""
    from engsim.analysis import dynamic_stiffness as ds
    rows = []
    for ax in ds.dynamic_axes(system):
        mdl = ax.model
        if mdl.kind == "table":
            what = (f"table of {len(mdl.frequency_hz)} rows, {mdl.frequency_hz[0]:g} to {mdl.frequency_hz[-1]:g} Hz"
                    + (f" ({Path(mdl.source).name})" if mdl.source else ""))
            peak = None
        else:
            what = ", ".join(f"{f} = {getattr(mdl, f):.6g}" for f in mdl.PARAMS) + " (SI)"
            peak = ds.loss_peak_hz(mdl, 0.1, 200.0)
        peak_deg = None if peak is None else float(np.degrees(np.angle(mdl.complex_stiffness(peak))))
        rows.append([ax.label, mdl.kind, what, peak, peak_deg])
    o = [_table(["mount axis", "model", "parameters", "loss-angle peak (Hz)", "peak loss angle (deg)"], rows,
                formats=[None, None, None, ".3f", ".2f"], tid="dynamic-axes",
                caption="Mount axes with a frequency-dependent complex stiffness k*(f) = k'(f) (1 + i tan delta(f)); "
                        "the forced response on this page uses k*(f) at every frequency")]
    eff = ds.effective_frequencies(system)
    rows = [[j + 1, float(r), float(e), bool(c)] for j, (r, e, c) in
            enumerate(zip(eff.reference_hz, eff.effective_hz, eff.converged))]
    o.append(_table(["mode", "reference rates (Hz)", "effective (Hz)", "converged"], rows,
                    formats=[".0f", f".{FREQUENCY_DECIMALS}f", f".{FREQUENCY_DECIMALS}f", None], tid="effective",
                    caption="Effective natural frequencies: each modelled axis at its storage stiffness k'(f) at the "
                            "mode's own frequency (a fixed point per mode), beside the reference-rate ones"))
    o.append(_p("Damped (complex) modes need frequency-independent mounts, so the frequency table above has no "
                "damped columns for this design; engsim dynamic-stiffness plots each axis's |k*| and loss angle."))
    return "\n".join(o)


def _modes_section(system, sol, cm):
    names = _dof_names(system)
    dom = sol.dominant_dof
    multi = system.n_bodies > 1
    head = ["mode", "frequency (Hz)", "dominant DOF", "KE purity (%)"]
    if cm is not None:
        head += ["damped frequency (Hz)", "damping ratio"]
    if multi:
        head += [f"{b} KE (%)" for b in system.body_names]
    rows = []
    damped = {}
    if cm is not None:
        nat = np.asarray(cm.natural_frequencies_hz)
        for i, f in enumerate(sol.frequencies_hz):  # pair the damped modes with the undamped by frequency
            if len(nat):
                j = int(np.argmin(np.abs(nat - f)))
                if abs(nat[j] - f) <= 0.05 * f:
                    damped[i] = (float(cm.damped_frequencies_hz[j]), float(cm.damping_ratios[j]))
    for i, (f, (d, pct)) in enumerate(zip(sol.frequencies_hz, dom)):
        row = [i + 1, float(f), d, pct]
        if cm is not None:
            row += list(damped.get(i, (None, None)))
        if multi:
            row += list(map(float, sol.body_kinetic_energy_percent[i]))
        rows.append(row)
    fmts = [".0f", f".{FREQUENCY_DECIMALS}f", None, ".1f"] + ([f".{FREQUENCY_DECIMALS}f", ".4f"] if cm else [])
    fmts += [".1f"] * (system.n_bodies if multi else 0)
    o = [_table(head, rows, formats=fmts, tid="frequencies", sortable=True,
                caption="Natural frequencies (undamped), dominant DOF and its share of the mode's kinetic energy "
                        "(KE purity; full mass matrix)" + ("; damped modes with the mounts' damping" if cm else ""))]
    if cm is not None and len(getattr(cm, "overdamped_rates", ())):
        o.append(_p(f"{len(cm.overdamped_rates) // 2} overdamped mode(s): no oscillation, decay rates "
                    + ", ".join(f"{r:.4g}" for r in cm.overdamped_rates) + " 1/s."))
    shapes = sol.shapes("largest")
    rows = [[n] + list(map(float, shapes[i])) for i, n in enumerate(names)]
    o.append("<details><summary>Mode shapes (columns are modes; largest DOF = +1; m and rad)</summary>"
             + _table(["DOF"] + [f"mode {j + 1}" for j in range(system.n_dof)], rows,
                      formats=[None] + [".4f"] * system.n_dof, tid="mode-shapes") + "</details>")
    return "\n".join(o)


def _axes_section(system, sol, picture_png):
    from engsim.analysis import properties
    o = []
    if picture_png is not None:
        uri = "data:image/png;base64," + base64.b64encode(picture_png).decode("ascii")
        o.append(f'<figure><img id=axes-picture src="{uri}" alt="elastic axes and torque roll axis" width=960>'
                 "<figcaption>The engine at rest: elastic axes E1 E2 E3 at the center of elasticity (CE) and the "
                 "torque roll axis (TRA) through the C.G. (engsim picture --axes)</figcaption></figure>")
    rows = [["center of elasticity (from the C.G.)", *map(float, sol.elastic.point), "m"]]
    for i, a in enumerate(sol.elastic.axes):
        rows.append([f"elastic axis E{i + 1}", *map(float, a), "unit"])
    rows.append([f"torque roll axis (torque about {_axis_label(sol.crank_axis)})", *map(float, sol.torque_axis),
                 "unit"])
    rows.append(["elastic torque roll axis", *map(float, sol.etra.direction), "unit"])
    rows.append(["eTRA point nearest the C.G. (from the C.G.)", *map(float, sol.etra.point), "m"])
    o.append(_table(["", "X", "Y", "Z", "unit"], rows, formats=[None, ".5f", ".5f", ".5f", None], tid="axes-table",
                    caption="Center of elasticity, elastic axes, torque roll axis (TRA) and elastic TRA"
                            + (" (the engine's, other bodies clamped)" if system.n_bodies > 1 else "")))
    proj = properties.projected_angles_deg(sol.torque_axis, sol.etra.direction)
    o.append(_p(f"Angle between the TRA and the elastic TRA: {sol.tra_etra_angle_deg:.2f} deg (projected: "
                + ", ".join(f"{k.upper()} {'-' if v is None else f'{v:.2f}'} deg" for k, v in proj.items())
                + f"); eTRA distance from the C.G. {sol.etra.cg_distance * 1000:.1f} mm."))
    return "\n".join(o)


def _axis_label(axis):
    for i, n in enumerate("XYZ"):
        if np.allclose(axis, np.eye(3)[i]):
            return n
    return "(" + ", ".join(f"{v:.3f}" for v in axis) + ")"


def _static_ratios(system, sol, ratio):
    """(n_mounts,) each mount's dynamic/static ratio (a mount may have its own)."""
    per_mount = getattr(system, "static_ratios", None)
    if callable(per_mount):
        return np.asarray(per_mount(override=ratio), float)
    return np.full(system.n_mounts, sol.static.ratio)


def _statics_section(system, sol, ratio=None):
    from engsim.model.system import GROUND
    o = []
    ratios = _static_ratios(system, sol, ratio)
    rows = []
    for b, x in zip(system.all_bodies, sol.static.bodies):
        rows.append([b.name, *(1000 * x[:3]), *(1000 * x[3:])])
    o.append(_table(["body", "X (mm)", "Y (mm)", "Z (mm)", "\u03b8x (mrad)", "\u03b8y (mrad)", "\u03b8z (mrad)"],
                    rows, formats=[None] + [".3f"] * 6, tid="static-cg",
                    caption="Static deflection of each C.G. under gravity (static rates = dynamic rates / "
                            + (f"{ratios[0]:g}" if np.all(ratios == ratios[0]) else "each mount's ratio") + ")"))
    rows = []
    ground = np.zeros(3)
    for m, d, r in zip(system.mounts, sol.static.mounts, ratios):
        f = (m.stiffness_tensor / r) @ np.asarray(d)  # the force the carried side pushes into the mount
        local = m.rotation.T @ np.asarray(d)
        if m.base == GROUND:
            ground += f
        rows.append([m.name, *(1000 * np.asarray(d)), *(1000 * local), *f, float(np.linalg.norm(f))])
    o.append(_table(["mount", "\u0394X (mm)", "\u0394Y (mm)", "\u0394Z (mm)", "\u0394P compr. (mm)",
                     "\u0394Q lat. (mm)", "\u0394R f/a (mm)", "FX (N)", "FY (N)", "FZ (N)", "|F| (N)"], rows,
                    formats=[None] + [".3f"] * 6 + [".1f"] * 4, tid="static-mounts",
                    caption="Static mount deflection (carried side relative to base side; global and the mount's own "
                            "P, Q, R axes) and the static mount force (static rates times the deflection, the force "
                            "the carried side pushes into the mount)"))
    total_w = system.total_mass * system.gravity
    o.append(_p(f"The mounts on ground carry FZ = {-ground[2]:.1f} N in sum (the weight of all bodies: "
                f"{total_w:.1f} N)."))
    nd = system.n_dof
    rows = []
    for i in range(nd):
        for m, f in zip(system.mounts, sol.mount_forces[i]):
            rows.append([i + 1, m.name, *map(float, f)])
    o.append("<details><summary>Normalized mount forces of every mode (ENGSIM's table)</summary>"
             + _table(["mode", "mount", "FX", "FY", "FZ", "F resultant"], rows,
                      formats=[".0f", None, ".2f", ".2f", ".2f", ".2f"], tid="mode-mount-forces", sortable=True)
             + "</details>")
    return "\n".join(o)


def _frf_section(system, sol, options, plots, progress_step):
    from engsim.analysis import frf
    from engsim.model.system import GROUND
    from engsim.report import plots as P
    o = []
    for k, text in enumerate(options.excitations):
        exc = frf.parse_excitation(text, system)
        freqs = frf.frequency_grid(options.fmin, options.fmax, n=options.n_frequencies, system=system)
        resp = frf.frequency_response(system, exc, freqs, damping=options.damping)
        names = _dof_names(system)
        unit_per = "N*m" if not np.any(exc.wrench[:3]) else "N"
        units = [u + "/" + unit_per for u in _DOF_UNITS * system.n_bodies]
        peak = np.argmax(np.abs(resp.cg), axis=0)
        rows = [[n, float(abs(resp.cg[peak[j], j])), float(freqs[peak[j]]), units[j]] for j, n in enumerate(names)]
        o.append(f"<h3>{_e(exc.label)} ({options.damping} damping, {options.fmin:g}\u2013{options.fmax:g} Hz, "
                 f"{len(freqs)} frequencies)</h3>")
        o.append(_table(["DOF", "peak |x|", "at (Hz)", "unit"], rows, formats=[None, ".4e", ".3f", None],
                        tid=f"frf-peaks-{k + 1}", caption="Peak C.G. response per unit excitation"))
        gpk = np.argmax(np.abs(resp.ground_force), axis=0)
        ground = ", ".join(n for n, b in zip(resp.mount_names, resp.mount_bases) if b == GROUND)
        rows = [[ax, float(abs(resp.ground_force[gpk[j], j])), float(freqs[gpk[j]]), f"N/{unit_per}"]
                for j, ax in enumerate(("FX", "FY", "FZ"))]
        mf = np.linalg.norm(np.abs(resp.mount_forces), axis=2)
        mpk = np.argmax(mf, axis=0)
        rows += [[f"{n} resultant", float(mf[mpk[i], i]), float(freqs[mpk[i]]), f"N/{unit_per}"]
                 for i, n in enumerate(resp.mount_names)]
        o.append(_table(["force", "peak", "at (Hz)", "unit"], rows, formats=[None, ".4e", ".3f", None],
                        tid=f"frf-forces-{k + 1}",
                        caption=f"Peak transmitted force per unit excitation (into the ground: sum over {ground})"))
        for b in system.body_names:
            o.append(plots.figure(P.plot_frf, resp, sol.frequencies_hz, body=b,
                                  caption=f"Frequency response of the {b} C.G. (magnitude and phase; natural "
                                          "frequencies dashed)"))
        o.append(plots.figure(P.plot_mount_forces, resp, None, sol.frequencies_hz,
                              caption="Force each mount transmits to its base side, and the sum into the ground"))
        progress_step(f"forced response {k + 1}/{len(options.excitations)}")
    return "\n".join(o)


def _idle_section(system, sol, options, plots):
    from engsim.analysis import frf
    from engsim.report import plots as P
    if options.idle_rpm is None:
        return None
    amps = options.torque_amplitude
    idle = frf.idle_shake(system, rpm=options.idle_rpm, cylinders=options.cylinders,
                          amplitude=amps[0] if len(amps) == 1 else list(amps), harmonics=options.harmonics,
                          damping=options.damping)
    o = [_p(f"{idle.cylinders} cylinders at {idle.rpm:g} rpm: firing frequency {idle.firing_hz:.2f} Hz; isolation "
            f"margin {idle.margin:.2f} (firing / natural over \u221a2; above 1 every mode is isolated): "
            + ("all modes isolated." if idle.isolated.all() else "NOT all modes isolated."),
            "note" if idle.isolated.all() else "fail")]
    rows = [[i + 1, float(f), float(r), bool(s)] for i, (f, r, s) in
            enumerate(zip(idle.natural_hz, idle.ratio, idle.isolated))]
    o.append(_table(["mode", "natural (Hz)", "firing / natural", "isolated (> \u221a2)"], rows,
                    formats=[".0f", f".{FREQUENCY_DECIMALS}f", ".3f", None], tid="idle-modes",
                    caption="Isolation of every mode from the firing frequency"))
    head = ["harmonic", "frequency (Hz)", "torque (N m)"] + [f"{n} |F| (N)" for n in idle.mount_names] + \
        ["into ground |F| (N)"]
    rows = []
    for h, hz in enumerate(idle.harmonics_hz):
        rows.append([h + 1, float(hz), float(idle.amplitudes[h])]
                    + [float(np.linalg.norm(np.abs(fv))) for fv in idle.mount_forces[h]]
                    + [float(np.linalg.norm(np.abs(idle.ground_force[h])))])
    o.append(_table(head, rows, formats=[".0f", ".2f", ".4g"] + [".2f"] * (len(idle.mount_names) + 1),
                    tid="idle-shake", caption="Idle shake: mount force resultants per firing harmonic"))
    cg = idle.cg[:, :6]
    rows = [[h + 1, float(hz)] + [float(abs(v)) * 1000 for v in cg[h]] for h, hz in enumerate(idle.harmonics_hz)]
    o.append(_table(["harmonic", "frequency (Hz)", "X (mm)", "Y (mm)", "Z (mm)", "\u03b8x (mrad)", "\u03b8y (mrad)",
                     "\u03b8z (mrad)"], rows, formats=[".0f", ".2f"] + [".4f"] * 6, tid="idle-motion",
                    caption="Idle shake: engine C.G. motion amplitude per harmonic"))
    o.append(plots.figure(P.plot_frequency_map, sol, firing_hz=idle.firing_hz,
                          caption="Natural frequencies against the idle firing frequency and its isolation limit"))
    return "\n".join(o)


def _verify_html(d: dict) -> str:
    """The MuJoCo cross-validation table from ``engsim verify --json``'s dict (also ``--include verify.json``)."""
    ok = bool(d.get("passed"))
    how = ", ".join(t for t in (f"mounts={d['mounts']}" if "mounts" in d else "",
                                f"{d.get('integrator', '')} dt={d['timestep']:g} s" if _finite(d.get("timestep"))
                                else "", f"rtol={d['rtol']:g}" if _finite(d.get("rtol")) else "") if t)
    o = [f"<p><span class=\"verdict {'pass' if ok else 'fail'}\">{'PASSED' if ok else 'FAILED'}</span> "
         f"<span class=muted>{_e(how)}</span></p>"]
    if d.get("failures"):
        o.append("<ul>" + "".join(f"<li class=fail>{_e(f)}</li>" for f in d["failures"]) + "</ul>")
    if "equilibrium" in d:
        return "\n".join(o) + _verify_case_html(d)
    lin = d.get("linearized") or {}
    checks = []
    if lin:
        checks.append(["linearized MuJoCo M and K vs analytic",
                       f"M {_fmt(lin.get('mass_rel_error'), '.2e')}, K {_fmt(lin.get('stiffness_rel_error'), '.2e')}",
                       _fmt(lin.get("tolerance"), ".0e"), _verdict(lin.get("passed"))])
    bl = d.get("blind") or {}
    if bl:
        checks.append(["blind identification (ERA): max off-diagonal MAC", _fmt(bl.get("max_offdiag_mac"), ".2e"),
                       "", _verdict(bl.get("passed"))])
    st = d.get("static") or {}
    if st:
        checks.append([f"statics (gravity on, ratio {st.get('ratio', '?')}, settled)",
                       f"translation {_fmt(st.get('translation_rel_error'), '.2e')}, rotation "
                       f"{_fmt(st.get('rotation_rel_error'), '.2e')}", "", _verdict(st.get("passed"))])
    dm = d.get("damping") or {}
    if dm:
        err = [abs(x) for x in dm.get("rel_error", []) if _finite(x)]
        checks.append(["damping ratios (viscous)", _fmt(max(err) if err else None, ".2e"), "",
                       _verdict(dm.get("passed"))])
    fr = d.get("frf")
    if fr:
        checks.append([f"forced response ({fr.get('excitation', '')}, around mode {fr.get('resonance_mode', '?')})",
                       f"{len(fr.get('points', []))} harmonic runs", "", _verdict(fr.get("passed"))])
    if checks:
        o.append(_table(["check", "error", "tolerance", "result"], checks, tid="verify-checks",
                        caption="MuJoCo cross-validation checks"))
    modes = d.get("modes") or []
    if modes:
        many = "dominant_dof" in modes[0]
        head = ["mode", "analytic (Hz)", "MuJoCo (Hz)", "rel. error", "leakage", "blind ERA (Hz)", "MAC (M)", "result"]
        rows = []
        for m in modes:
            row = [m.get("mode"), m.get("analytic_hz"), m.get("mujoco_hz"), m.get("rel_error"), m.get("leakage"),
                   m.get("blind_hz"), m.get("mac"), _verdict(m.get("passed"))]
            if many:
                row.append(f"{m.get('dominant_dof', '')} {_fmt(m.get('dominant_ke_percent'), '.0f')}%")
            rows.append(row)
        o.append(_table(head + (["largest KE share"] if many else []), rows,
                        formats=[".0f", ".6f", ".6f", ".2e", ".1e", ".5f", ".5f", None, None], tid="verify-modes",
                        caption="Every mode: analytic vs MuJoCo (linearized) and blind identification"))
    if fr and fr.get("points"):
        rows = [[p.get("frequency_hz"), p.get("dof"), p.get("analytic_amplitude"), p.get("mujoco_amplitude"),
                 p.get("amplitude_rel_error"), p.get("phase_error_deg"), _verdict(p.get("passed"))]
                for p in fr["points"]]
        o.append(_table(["Hz", "DOF", "analytic", "MuJoCo", "amplitude error", "phase error (deg)", "result"], rows,
                        formats=[".3f", None, ".4e", ".4e", ".1e", ".3f", None], tid="verify-frf",
                        caption="Forced response: harmonic MuJoCo runs vs the analytic FRF"))
    return "\n".join(o)


def _verify_case_html(d: dict) -> str:
    """``engsim verify --case``'s checks: MuJoCo settled vs the Newton equilibrium, MuJoCo linearized
    there vs the static tangent, free vibration about the loaded state."""
    eq, lin = d.get("equilibrium") or {}, d.get("linearized") or {}
    o = [_p(f"load case {d.get('case', '?')}: MuJoCo with the static curves, settled under the load")]
    checks = [["settled MuJoCo vs Newton equilibrium (largest mount force error / largest force)",
               _fmt(eq.get("rel_error"), ".2e"), _fmt(eq.get("tolerance"), ".0e"), _verdict(eq.get("passed"))],
              ["MuJoCo linearized vs analytic static tangent (M, K)",
               f"M {_fmt(lin.get('mass_rel_error'), '.2e')}, K {_fmt(lin.get('stiffness_rel_error'), '.2e')}",
               _fmt(lin.get("tolerance"), ".0e"), _verdict(lin.get("passed"))],
              ["static-tangent frequencies (linearized)", _fmt(lin.get("freq_rel_error"), ".2e"),
               _fmt(lin.get("freq_tolerance"), ".0e"), ""]]
    o.append(_table(["check", "error", "tolerance", "result"], checks, tid="verify-checks",
                    caption="MuJoCo cross-validation at the operating point"))
    rows = [[m.get("mode"), m.get("analytic_hz"), m.get("mujoco_hz"), m.get("rel_error"), m.get("fit_bound"),
             _verdict(m.get("passed"))] for m in d.get("modes") or []]
    if rows:
        o.append(_table(["mode", "static tangent (Hz)", "MuJoCo free vibration (Hz)", "rel. error", "fit bound",
                         "result"], rows, formats=[".0f", ".6f", ".6f", ".2e", ".1e", None], tid="verify-modes",
                        caption="Free vibration about the loaded state (small amplitude)"))
    if d.get("notes"):
        o.append("".join(_p(n) for n in d["notes"]))
    return "\n".join(o)


def _videos_section(system, options, progress_step):
    """Render every mode's MP4 (H.264) and, with ``webm``, transcode it to WebM/VP9; embed as base64."""
    import subprocess

    import imageio_ffmpeg

    from engsim.render import video as render
    ro = render.RenderOptions(width=options.video_width, height=options.video_height, fps=options.video_fps,
                              cycles=options.video_cycles)
    o = []
    total = 0
    with tempfile.TemporaryDirectory(prefix="engsim-report-videos-") as tmp:
        paths = render.animate_all(system, tmp, geometry=options.geometry, options=ro, combined=False)
        progress_step("mode videos")
        items = []
        for mode, p in enumerate(paths, start=1):
            sources = [("video/mp4", p.read_bytes())]
            if options.webm:
                webm = Path(tmp) / f"mode{mode}.webm"
                res = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-v", "error", "-i", str(p),
                                      "-c:v", "libvpx-vp9", "-b:v", "0", "-crf", "40", "-deadline", "realtime",
                                      "-cpu-used", "8", "-row-mt", "1", "-an", str(webm)],
                                     capture_output=True, text=True)
                if res.returncode != 0:
                    from engsim.errors import SimulationError
                    raise SimulationError(f"the WebM of mode {mode} could not be completed: ffmpeg (libvpx-vp9) "
                                          f"said {res.stderr.strip()[-300:]!r}")
                sources.append(("video/webm", webm.read_bytes()))
            size = sum(len(b) for _, b in sources)
            total += size
            items.append((mode, sources, size))
        if options.webm:
            progress_step("WebM/VP9 copies")
    for mode, sources, size in items:
        src = "".join(f'<source type="{t}" src="data:{t};base64,{base64.b64encode(b).decode("ascii")}">'
                      for t, b in sources)
        kinds = " + ".join(("MP4/H.264" if t == "video/mp4" else "WebM/VP9") + f" {len(b) / 1024:.0f} KiB"
                           for t, b in sources)
        o.append(f"<figure><video id=mode-video-{mode} controls autoplay muted loop playsinline preload=auto "
                 f"width={options.video_width} height={options.video_height}>{src}</video>"
                 f"<figcaption>Mode {mode} ({kinds})</figcaption></figure>")
    head = _p(f"{len(items)} mode videos, {options.video_width}x{options.video_height} at {options.video_fps} fps, "
              f"{options.video_cycles:g} cycles each, embedded in this file: {total / 2**20:.2f} MiB of video "
              f"({total * 4 / 3 / 2**20:.2f} MiB as base64)"
              + (", each as MP4/H.264 and WebM/VP9 (the browser plays the first it can)." if options.webm else
                 " (MP4/H.264; a browser without H.264 needs engsim report --webm)."))
    return head + "<div class=videos>" + "\n".join(o) + "</div>", total


def _design_section(system, spec):
    from engsim.studies.optimize import evaluate
    ev = evaluate(system, spec)
    o = [_p(f"Design file {spec.path}: objective {spec.objective.sense} {spec.objective.name} = "
            f"{_fmt(ev.objective, '.6g')}; this design is "
            + ("feasible (every constraint met)." if ev.feasible else "NOT feasible (a constraint is missed)."),
            "note" if ev.feasible else "fail"),
         _p("Values outside a variable's bounds are evaluated at their projection into the bounds, as "
            "engsim optimize starts from them.")]
    rows = []
    for c in ev.constraints:
        missed = {m[0] for m in c.misses}
        for j, label in enumerate(c.labels):
            lo, hi = c.min[j], c.max[j]
            if not math.isfinite(lo) and not math.isfinite(hi):
                continue
            rows.append([c.quantity + (f" by {c.by}" if c.by else ""), label, float(c.values[j]),
                         lo if math.isfinite(lo) else None, hi if math.isfinite(hi) else None,
                         _verdict(label not in missed)])
    o.append(_table(["constraint", "entry", "value (SI)", "min", "max", "met"], rows,
                    formats=[None, None, ".6g", ".6g", ".6g", None], tid="design-constraints",
                    caption="The design file's constraints at this design"))
    return "\n".join(o)


# --------------------------------------------------------------------------- includes
def _get(d, key, default=None):
    return d.get(key, default) if isinstance(d, dict) else default


def _flatten(value, prefix="", out=None, limit=2000):
    out = [] if out is None else out
    if len(out) >= limit:
        return out
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(v, f"{prefix}.{k}" if prefix else str(k), out, limit)
    elif isinstance(value, list) and value and all(_finite(x) or x is None for x in value):
        shown = ", ".join(_fmt(x, ".6g") for x in value[:60]) + (f", ... ({len(value)} values)" if len(value) > 60
                                                                 else "")
        out.append((prefix, _Raw(f"<span class=mono>[{_e(shown)}]</span>")))
    elif isinstance(value, list):
        if not value:
            out.append((prefix, "[]"))
        for i, v in enumerate(value):
            _flatten(v, f"{prefix}[{i}]", out, limit)
    else:
        out.append((prefix, value if not isinstance(value, float) else float(value)))
    return out


def _generic_table(data, tid):
    rows = _flatten(data)
    note = _p("(first 2000 entries)") if len(rows) >= 2000 else ""
    return _table(["key", "value"], [list(r) for r in rows], formats=[None, ".6g"], tid=tid) + note


def _vec(v, n=None):
    v = v if isinstance(v, list) else []
    return [x if _finite(x) else None for x in (v if n is None else (v + [None] * n)[:n])]


def _ke_rows(ke):
    return [[i + 1] + _vec(r) for i, r in enumerate(ke or []) if isinstance(r, list)]


def _include_optimize(d, tid, plots):
    o = [_p(f"objective {_fmt(_get(d, 'objective'), '.6g')} (start {_fmt(_get(_get(d, 'start'), 'objective'), '.6g')}"
            f"); {'feasible' if d.get('feasible') else 'NO feasible design found'}; "
            f"{d.get('evaluations', '?')} designs evaluated in {_fmt(d.get('seconds'), '.2f')} s"
            + (f"; MuJoCo verification {'passed' if d['verified'] else 'FAILED'}" if "verified" in d else ""),
            "note" if d.get("feasible") else "fail")]
    rows = []
    for k, v in (d.get("variables") or {}).items():
        vals = v if isinstance(v, list) else [v]
        rows.append([k, _Raw("<span class=mono>" + _e(", ".join(_fmt(x, ".6g") for x in vals)) + "</span>")])
    o.append(_table(["variable", "optimum (input file units)"], rows, tid=f"{tid}-variables", caption="Variables"))
    rows = []
    for c in d.get("constraints") or []:
        vals, lo, hi = _vec(c.get("values")), _vec(c.get("min")), _vec(c.get("max"))
        for j, v in enumerate(vals):
            lo_j = lo[j] if j < len(lo) else None
            hi_j = hi[j] if j < len(hi) else None
            if lo_j is None and hi_j is None:
                continue
            met = (v is not None and (lo_j is None or v >= lo_j - 1e-9 * abs(lo_j))
                   and (hi_j is None or v <= hi_j + 1e-9 * abs(hi_j)))
            rows.append([c.get("quantity", ""), j + 1, v, lo_j, hi_j, _verdict(met)])
    if rows:
        o.append(_table(["constraint", "entry", "value", "min", "max", "met"], rows,
                        formats=[None, ".0f", ".6g", ".6g", ".6g", None], tid=f"{tid}-constraints",
                        caption="Constraints at the optimum (SI; met within 1e-9 of the bound)"))
    f = _vec(d.get("frequencies_hz"))
    ke = d.get("kinetic_energy_percent") or []
    rows = []
    for i, fi in enumerate(f):
        row = ke[i] if i < len(ke) and isinstance(ke[i], list) else []
        vals = [x for x in row if _finite(x)]
        rows.append([i + 1, fi, max(vals) if vals else None])
    o.append(_table(["mode", "frequency (Hz)", "largest KE share (%)"], rows,
                    formats=[".0f", f".{FREQUENCY_DECIMALS}f", ".1f"], tid=f"{tid}-modes",
                    caption="Modes of the optimum"))
    if ke and all(isinstance(r, list) for r in ke):
        n = len(ke[0])
        names = _std_dof(n)
        o.append(_ke_heat_table(np.array([[x if _finite(x) else np.nan for x in r] for r in ke], float),
                                [f"mode {i + 1}" for i in range(len(ke))], names, f"{tid}-ke",
                                caption="Kinetic energy distribution of the optimum (%)"))
    if "robustness" in d:
        o.append(_generic_table(d["robustness"], f"{tid}-robustness"))
    return "\n".join(o)


def _std_dof(n):
    from engsim.model.system import DOF_NAMES
    if n == 6:
        return list(DOF_NAMES)
    return [f"b{i // 6 + 1}.{DOF_NAMES[i % 6]}" for i in range(n)]


def _include_static(d, tid, plots):
    o = []
    cases = d.get("cases") or []
    rows = []
    for c in cases:
        x = _vec(c.get("cg_displacement"), 6)
        load = _get(c, "load") or {}
        torque = _vec(_get(load, "torque"), 3) if isinstance(load, dict) and "torque" in load else [None] * 3
        rows.append([c.get("name", ""), _verdict(c.get("converged")), c.get("iterations"),
                     _Raw("<span class=mono>" + _e(", ".join(_fmt(t, ".6g") for t in torque)) + "</span>")
                     if any(t is not None for t in torque) else None]
                    + [None if v is None else 1000 * v for v in x])
    o.append(_table(["load case", "converged", "iterations", "torque (N m)", "X (mm)", "Y (mm)", "Z (mm)", "\u03b8x (mrad)",
                     "\u03b8y (mrad)", "\u03b8z (mrad)"], rows, formats=[None, None, ".0f", None] + [".3f"] * 6,
                    tid=f"{tid}-cases", caption="Static equilibrium of each load case: engine C.G. translation and "
                                                "rotation vector (global axes)"))
    for k, c in enumerate(cases):
        name = c.get("name", f"case {k + 1}")
        o.append(f"<h3>Load case {_e(name)}</h3>")
        rows = []
        for m in c.get("mounts") or []:
            dfl = _vec(m.get("deflection"), 3)
            rows.append([m.get("name", "")] + [None if v is None else 1000 * v for v in dfl]
                        + _vec(m.get("force"), 3) + _vec(m.get("tangent_rates"), 3)
                        + [None if v is None else 100 * v for v in _vec(m.get("limit_used"), 3)])
        if rows:
            o.append(_table(["mount", "\u0394P (mm)", "\u0394Q (mm)", "\u0394R (mm)", "FP (N)", "FQ (N)", "FR (N)",
                             "kP (N/m)", "kQ (N/m)", "kR (N/m)", "limit P (%)", "limit Q (%)", "limit R (%)"], rows,
                            formats=[None] + [".3f"] * 3 + [".1f"] * 3 + [".0f"] * 3 + [".1f"] * 3,
                            tid=f"{tid}-mounts-{k + 1}",
                            caption="Mounts at the operating point (local axes): deflection, restoring force, static "
                                    "tangent rates, share of the nearer deflection limit"))
        bodies = c.get("bodies") or []
        if len(bodies) > 1:
            rows = [[b.get("name", "")] + [None if v is None else 1000 * v for v in _vec(b.get("displacement"), 6)]
                    for b in bodies]
            o.append(_table(["body", "X (mm)", "Y (mm)", "Z (mm)", "\u03b8x (mrad)", "\u03b8y (mrad)",
                             "\u03b8z (mrad)"], rows, formats=[None] + [".3f"] * 6, tid=f"{tid}-bodies-{k + 1}"))
        f = _vec(c.get("frequencies_hz"))
        ke = c.get("kinetic_energy_percent") or []
        if f:
            if ke and all(isinstance(r, list) for r in ke) and len(ke) == len(f):
                dn = d.get("dof_names")
                names = list(dn) if isinstance(dn, list) and len(dn) == len(ke[0]) else _std_dof(len(ke[0]))
                if len(names) == 6:
                    names = [n.split(".")[-1] for n in names]
                rows = []
                for i, fi in enumerate(f):
                    r = [x if _finite(x) else -1 for x in ke[i]]
                    j = int(np.argmax(r))
                    rows.append([i + 1, fi, names[j], ke[i][j]])
                o.append(_table(["mode", "frequency (Hz)", "dominant DOF", "KE purity (%)"], rows,
                                formats=[".0f", f".{FREQUENCY_DECIMALS}f", None, ".1f"], tid=f"{tid}-modes-{k + 1}",
                                caption="Tangent modes at the operating point"))
            else:
                o.append(_table(["mode", "frequency (Hz)"], [[i + 1, fi] for i, fi in enumerate(f)],
                                formats=[".0f", f".{FREQUENCY_DECIMALS}f"], tid=f"{tid}-modes-{k + 1}"))
    freq_cases = [(c.get("name", f"case {k + 1}"), _vec(c.get("frequencies_hz"))) for k, c in enumerate(cases)]
    freq_cases = [(n, [x for x in f if x is not None]) for n, f in freq_cases]
    if any(f for _, f in freq_cases):
        o.append(plots.figure(_plot_case_frequencies, freq_cases,
                              caption="Tangent natural frequencies of each load case"))
    return "\n".join(o)


def _plot_case_frequencies(cases, path):
    from engsim.report.plots import _figure, save
    fig = _figure(10, 1.2 + 0.6 * max(len(cases), 2))
    ax = fig.subplots()
    for i, (name, f) in enumerate(cases):
        ax.plot(f, [i] * len(f), "o", ms=7)
        for j, x in enumerate(f):
            ax.annotate(str(j + 1), (x, i), textcoords="offset points", xytext=(0, 7), ha="center", fontsize=8)
    ax.set_yticks(range(len(cases)), [n for n, _ in cases])
    ax.set_ylim(-0.7, len(cases) - 0.3)
    ax.set_xlabel("frequency (Hz)")
    ax.grid(True, axis="x", alpha=0.3)
    ax.set_title("Natural frequencies at each operating point")
    return save(fig, path)


def _include_calibrate(d, tid, plots):
    flags = [f"converged: {'yes' if d.get('converged') else 'NO'}"]
    if "underdetermined" in d:
        flags.append("UNDERDETERMINED (more parameters than the data and priors fix; the result is not unique)"
                     if d.get("underdetermined") else "determined by the data")
    if d.get("pairing_rule"):
        flags.append(f"pairing: {d['pairing_rule']}")
    o = [_p("; ".join(flags), "fail" if d.get("underdetermined") or not d.get("converged") else "note")]
    meas, model, res = _vec(d.get("measured_hz")), _vec(d.get("frequencies_hz")), _vec(d.get("residual_percent"))
    pairing = d.get("pairing") or []
    n = max(len(meas), len(model))
    rows = []
    for i in range(n):
        pair = pairing[i] if i < len(pairing) and isinstance(pairing[i], list) else [None, None]
        rows.append([i + 1, meas[i] if i < len(meas) else None, model[i] if i < len(model) else None,
                     res[i] if i < len(res) else None, None if len(pair) < 2 or pair[1] is None else pair[1]])
    o.append(_table(["measured mode", "measured (Hz)", "calibrated (Hz)", "residual (%)", "paired model mode"],
                    rows, formats=[".0f", f".{FREQUENCY_DECIMALS}f", f".{FREQUENCY_DECIMALS}f", ".3f", ".0f"],
                    tid=f"{tid}-modes", caption="Measured against calibrated frequencies"))
    rows = []
    for name, p in (d.get("parameters") or {}).items():
        rows.append([name, _get(p, "start"), _get(p, "value"), _get(p, "sigma"),
                     (100 * (_get(p, "value") / _get(p, "start") - 1)
                      if _finite(_get(p, "value")) and _finite(_get(p, "start")) and _get(p, "start") else None)])
    if rows:
        o.append(_table(["parameter", "start", "calibrated", "\u03c3 (posterior)", "change (%)"], rows,
                        formats=[None, ".6g", ".6g", ".3g", ".2f"], tid=f"{tid}-parameters",
                        caption="Parameters (input file units)"))
    sv = _vec(d.get("singular_values"))
    if sv:
        o.append(_table(["#", "singular value"], [[i + 1, s] for i, s in enumerate(sv)], formats=[".0f", ".4g"],
                        tid=f"{tid}-singular", caption="Singular values of the weighted Jacobian at the solution"))
    un = d.get("unidentified") or []
    if un:
        rows = []
        for u in un:
            direction = _get(u, "direction") or {}
            rows.append([_get(u, "singular_value"), ", ".join(f"{k} {_fmt(v, '+.3f')}" for k, v in direction.items())])
        o.append(_table(["singular value", "direction (parameter weights)"], rows, formats=[".3g", None],
                        tid=f"{tid}-unidentified", caption="Parameter combinations the data do not determine"))
    else:
        o.append(_p("Every parameter combination is determined by the data (no unidentified direction)."))
    if meas and model:
        pairs = [(a, b) for a, b in zip(meas, model) if a is not None and b is not None]
        if pairs:
            o.append(plots.figure(_plot_calibration, pairs, caption="Measured against calibrated frequencies"))
    return "\n".join(o)


def _plot_calibration(pairs, path):
    from engsim.report.plots import _figure, save
    fig = _figure(7, 5)
    ax = fig.subplots()
    m, c = np.array(pairs, float).T
    lim = [0, 1.1 * max(m.max(), c.max())]
    ax.plot(lim, lim, color="0.6", lw=1, ls="--", label="calibrated = measured")
    ax.plot(m, c, "o", ms=7, label="modes")
    for i, (a, b) in enumerate(zip(m, c)):
        ax.annotate(str(i + 1), (a, b), textcoords="offset points", xytext=(6, -10), fontsize=8)
    ax.set_xlim(lim)
    ax.set_ylim(lim)
    ax.set_xlabel("measured (Hz)")
    ax.set_ylabel("calibrated model (Hz)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return save(fig, path)


def _include_transient(d, tid, plots):
    o = []
    peaks = d.get("peaks") or []
    if peaks:
        rows = [[_get(p, "name"), _get(p, "quantity"), _get(p, "value"), _get(p, "time_s")] for p in peaks]
        o.append(_table(["name", "quantity", "peak value (SI)", "at (s)"], rows, formats=[None, None, ".5g", ".4f"],
                        tid=f"{tid}-peaks", sortable=True, caption="Peak values and when they occur"))
    for key, caption, scale, unit in (("time_on_stops_s", "Time beyond each curve's outermost breakpoints (on the "
                                       "stops)", 1.0, "s"),
                                      ("time_beyond_limits_s", "Time beyond each deflection limit", 1.0, "s"),
                                      ("limit_used_max", "Largest share of each deflection limit used", 100.0, "%")):
        table = d.get(key) or {}
        if table:
            rows = [[name] + [None if v is None else scale * v for v in _vec(vals, 3)] for name, vals in table.items()]
            o.append(_table(["mount", f"P ({unit})", f"Q ({unit})", f"R ({unit})"], rows,
                            formats=[None] + [".4f" if unit == "s" else ".1f"] * 3, tid=f"{tid}-{key}",
                            caption=caption))
    if d.get("event") is not None:
        o.insert(0, _p(f"event {d.get('event')}" + (f" from load case {d['start_case']}" if d.get("start_case") else "")
                       + (f"; {_fmt(d.get('duration_s'), '.3g')} s at {_fmt(d.get('timestep_s'), '.3g')} s steps"
                          if "duration_s" in d else "")
                       + (f" ({d.get('integrator')})" if d.get("integrator") else "")))
    worst = [(name, max(x for x in _vec(vals, 3) if x is not None)) for name, vals in
             (d.get("limit_used_max") or {}).items() if any(x is not None for x in _vec(vals, 3))]
    if worst:
        name, share = max(worst, key=lambda t: t[1])
        o.append(_p(f"Worst against the limits: {name}, {100 * share:.1f} % of its limit.",
                    "fail" if share > 1 else "note"))
    return "\n".join(o)


_INCLUDE_TITLE = {"optimize": "engsim optimize", "static": "engsim static (operating points)",
                  "calibrate": "engsim calibrate (model updating)", "transient": "engsim transient (event)",
                  "verify": "engsim verify (MuJoCo cross-validation)", "generic": "included JSON"}


def _include_html(inc: Include, k: int, plots) -> str:
    tid = f"include-{k}"
    d = inc.data
    render = {"optimize": _include_optimize, "static": _include_static, "calibrate": _include_calibrate,
              "transient": _include_transient}.get(inc.kind)
    o = [f"<h3>{_e(_INCLUDE_TITLE[inc.kind])}: <code>{_e(inc.name)}</code></h3>"]
    if render is not None:
        o.append(render(d, tid, plots))
    elif inc.kind == "verify":
        o.append(_verify_html(d))
    else:
        o.append(_generic_table(d, tid))
    pinned = {"optimize": {"feasible", "objective", "start", "variables", "constraints", "frequencies_hz",
                           "kinetic_energy_percent", "evaluations", "seconds", "verified", "robustness"},
              "static": {"cases", "dof_names"},
              "calibrate": {"frequencies_hz", "measured_hz", "residual_percent", "parameters", "singular_values",
                            "unidentified", "pairing", "converged", "underdetermined", "pairing_rule"},
              "transient": {"peaks", "time_on_stops_s", "limit_used_max", "time_beyond_limits_s", "event",
                            "start_case", "duration_s", "timestep_s", "integrator"}}.get(inc.kind)
    if pinned is not None and isinstance(d, dict):
        rest = {key: v for key, v in d.items() if key not in pinned}
        if rest:
            o.append("<details><summary>Further keys of this file</summary>" + _generic_table(rest, f"{tid}-rest")
                     + "</details>")
    return "\n".join(o)


# --------------------------------------------------------------------------- the page
def _page(title, header, toc, body) -> str:
    nav = "".join(f'<a href="#{sid}">{_e(t)}</a>' for sid, t in toc)
    return ("<!DOCTYPE html>\n<html lang=en>\n<head>\n<meta charset=utf-8>\n"
            '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
            f"<meta name=generator content=engsim>\n<title>{_e(title)}</title>\n"
            # a data: favicon: no request for /favicon.ico (a failed request on file://)
            '<link rel=icon href="data:,">\n'
            f"<style>{CSS}</style>\n</head>\n<body>\n<header>{header}<nav class=toc>{nav}</nav></header>\n<main>\n"
            f"{body}\n</main>\n<script>{SORT_JS}</script>\n</body>\n</html>\n")


def _header(title, prov: Provenance | None, subtitle) -> str:
    o = [f"<h1>{_e(title)}</h1>", f"<div class=muted>{_e(subtitle)}</div>"]
    if prov is not None:
        o.append("<dl class=meta>"
                 f"<dt>engsim</dt><dd>{_e(prov.version)}</dd>"
                 f"<dt>input</dt><dd><code>{_e(prov.input_name)}</code></dd>"
                 f"<dt>SHA-256</dt><dd><code id=input-sha256>{_e(prov.input_sha256)}</code></dd>"
                 f"<dt>date</dt><dd>{_e(prov.date)}</dd>"
                 f"<dt>command</dt><dd><code id=command>{_e(prov.command)}</code></dd></dl>")
    return "\n".join(o)


def build_report(system, *, options: ReportOptions = ReportOptions(), prov: Provenance | None = None,
                 includes=(), progress=None, picture_png: bytes | None = None) -> tuple:
    """The design report of ``system`` as one HTML string, and its :class:`ReportResult`.

    ``picture_png``: the axes picture (PNG bytes) if already rendered; otherwise, with
    ``options.picture``, it is rendered here (MuJoCo offscreen: choose the GL backend with
    :func:`engsim.render.gl.select_gl` first).  ``progress(done, total, stage)``, optional.
    """
    from engsim.analysis import frf
    from engsim.analysis.solution import solve
    from engsim.report.text import notes
    stages = (4 + len(options.excitations) + bool(options.idle_rpm is not None) + bool(options.verify is not None)
              + (1 + options.webm if options.videos else 0) + bool(options.picture and picture_png is None))
    state = {"done": 0}

    def step(stage):
        state["done"] += 1
        if progress is not None:
            progress(state["done"], stages, stage)

    op, given = None, system
    if options.case:  # the operating point: solve --case's model, and its tangent system for the rest
        from engsim.analysis.operating_point import solve_at, tangent_system
        sol, op = solve_at(system, options.case, ratio=options.ratio)
        system = tangent_system(op)
    else:
        sol = solve(system) if options.ratio is None else solve(system, ratio=options.ratio)
    # complex (damped) modes need frequency-independent mounts (issue 12): with k*(f) axes the page shows the
    # effective natural frequencies instead, and the forced response below uses k*(f) at every frequency
    cm = None if system.has_dynamic else frf.damped_modes(system, options.damping)
    step("solve")
    plots = _Plots()
    sections, toc = [], []

    def add(sid, title, body):
        if body is None:
            return
        sections.append(_section(sid, title, body))
        toc.append((sid, title))

    verified, video_bytes = None, 0
    try:
        dom = sol.dominant_dof
        glance = [("modes", f"{system.n_dof}"),
                  ("frequency range", f"{sol.frequencies_hz[0]:.2f}\u2013{sol.frequencies_hz[-1]:.2f} Hz"),
                  ("lowest KE purity", f"{min(p for _, p in dom):.1f} %"),
                  ("TRA \u2013 eTRA angle", f"{sol.tra_etra_angle_deg:.2f} deg"),
                  ("engine static Z", f"{1000 * sol.static.cg[2]:.2f} mm")]
        verify_body = None
        if options.verify is not None:
            from engsim.sim.verify import verify
            res = verify(given, options.verify)  # with options.verify.case: MuJoCo at the operating point
            verified = bool(res.passed)
            verify_body = _verify_html(res.to_dict())
            glance.append(("MuJoCo verification", "PASSED" if verified else "FAILED"))
            step("verify (MuJoCo)")
        remarks = notes(sol)
        intro = "".join(_p(n) for n in remarks)
        intro += ("<div class=glance>" + "".join(f"<div>{_e(k)}<b>{_e(v)}</b></div>" for k, v in glance)
                  + "</div>")
        add("input", "Input", intro + _input_section(given, sol))
        if op is not None:
            from engsim.report.static import to_dict as static_dict
            add("operating-point", f"Operating point: {op.case.name}",
                _p("Every table and plot below is at this operating point: mass and stiffness matrices, modes and "
                   "axes of the dynamic tangent (curve slopes times the static ratio, plus the preload's geometric "
                   "stiffness, as engsim solve --case); the damped modes, forced response and idle shake of the "
                   "same tangent (the deflected geometry with the tangent rates and the preload's stiffness, as "
                   "engsim frf --case), whose modes the picture and videos show.")
                + _include_static(static_dict([op]), "operating-point", plots))
        add("matrices", "Mass and stiffness matrices",
            _matrix_table(sol.mass_matrix, _dof_names(system), "kg, kg m, kg m^2 (rows and columns in DOF order)",
                          "mass-matrix", ".4f")
            + _matrix_table(sol.stiffness_matrix, _dof_names(system), "N/m, N/rad, N m/rad", "stiffness-matrix", ".6g")
            + "<details><summary>Viscous and structural damping matrices</summary>"
            + _matrix_table(sol.viscous_matrix, _dof_names(system), "viscous: N s/m, N s/rad, N m s/rad",
                            "viscous-matrix", ".6g")
            + _matrix_table(sol.structural_matrix, _dof_names(system), "structural: N/m (complex stiffness K + i D/pi)",
                            "structural-matrix", ".6g") + "</details>")
        add("modes", "Natural frequencies and modes", _modes_section(system, sol, cm))
        if system.has_dynamic:
            add("dynamic-mounts", "Frequency-dependent mounts", _dynamic_section(system))
        ke_names = _dof_names(system)
        body = _ke_heat_table(sol.kinetic_energy_percent, [f"{i + 1}: {f:.2f} Hz" for i, f in
                                                           enumerate(sol.frequencies_hz)], ke_names, "ke",
                              caption="Share of each mode's kinetic energy by DOF (%; dominant outlined)")
        if system.n_bodies > 1:
            body += _ke_heat_table(sol.body_kinetic_energy_percent, [f"{i + 1}" for i in range(system.n_dof)],
                                   list(system.body_names), "ke-bodies", caption="Share of each mode's kinetic energy "
                                                                                 "by body (%)")
        add("kinetic-energy", "Kinetic energy distribution", body)
        step("tables")
        if options.picture and picture_png is None:
            from engsim.render import video as render
            with tempfile.TemporaryDirectory(prefix="engsim-report-") as tmp:
                p = render.picture_axes(system, Path(tmp) / "axes.png", geometry=options.geometry,
                                        options=render.RenderOptions(width=1280, height=720))
                picture_png = p.read_bytes()
            step("axes picture")
        add("axes", "Torque roll axis and elastic axes", _axes_section(system, sol, picture_png))
        add("statics", "Static deflection and mount forces", _statics_section(system, sol, options.ratio))
        step("statics")
        add("frf", "Forced response and transmitted forces", _frf_section(system, sol, options, plots, step))
        idle = _idle_section(system, sol, options, plots)
        if idle is None:
            idle = _p("Not computed: give --idle-rpm RPM (and --cylinders N) for the idle-shake table.")
        else:
            step("idle shake")
        add("idle", "Idle shake", idle)
        if options.design is not None:
            add("design", "Design targets", _design_section(system, options.design))
        if verify_body is not None:
            add("verify", "MuJoCo verification", verify_body)
        if options.videos:
            body, video_bytes = _videos_section(system, options, step)
            add("videos", "Mode videos", body)
        for k, inc in enumerate(includes, start=1):
            add(f"included-{k}", f"Included: {inc.name}", _include_html(inc, k, plots))
        step("page")
    finally:
        plots.close()
    title = system.title or "engsim design report"
    sub = (f"engsim design report: {system.n_bodies} bod{'y' if system.n_bodies == 1 else 'ies'}, "
           f"{system.n_mounts} mounts, {system.n_dof} DOF; SI units unless a column says otherwise")
    text = _page(title, _header(title, prov, sub), toc, "\n".join(sections))
    result = ReportResult(sections=tuple(s for s, _ in toc), verified=verified, video_bytes=video_bytes,
                          bytes=len(text.encode("utf-8")), includes=tuple(i.kind for i in includes))
    return text, result


def write_report(system, path, **kwargs) -> ReportResult:
    """:func:`build_report`, written atomically to ``path``."""
    import dataclasses

    from engsim.io.atomic import write_text_atomic
    text, result = build_report(system, **kwargs)
    write_text_atomic(path, text)
    return dataclasses.replace(result, path=Path(path))


# --------------------------------------------------------------------------- the batch index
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


#: The index's default ranking: the smallest dominant kinetic-energy share over a case's modes
#: (the worst decoupled mode; low is worse).
DEFAULT_SORT = "min_dominant_ke_percent"


def _read_summary(outdir):
    outdir = Path(outdir)
    with open(outdir / "summary.csv", newline="", encoding="utf-8") as fh:
        rows = list(_csv.reader(fh))
    summary = json.loads((outdir / "summary.json").read_text(encoding="utf-8"))
    return rows[0], rows[1:], summary


def _as_float(s):
    try:
        v = float(s)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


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
        For an unknown or non-numeric sort column.
    """
    header, rows, summary = _read_summary(outdir)
    nm = sum(1 for c in header if re.fullmatch(r"f\d+_hz", c))
    ke_cols = [header.index(f"mode{j}_dominant_ke_percent") for j in range(1, nm + 1)]
    # the derived column: the worst-decoupled mode of each case
    header = header[:4] + [DEFAULT_SORT] + header[4:]
    table = []
    for r in rows:
        ke = [v for v in (_as_float(r[j]) for j in ke_cols) if v is not None]
        table.append(r[:4] + [repr(min(ke)) if ke else ""] + r[4:])
    if sort not in header:
        numeric = [c for c in header if c not in ("key", "source", "label", "status", "error")
                   and not c.endswith("_dominant") and c != "verify_passed"]
        raise OptionError(f"--report-sort {sort!r}: not a summary column; use one of {', '.join(numeric)}")
    if worst not in ("low", "high"):
        raise OptionError(f"--report-worst must be low or high, got {worst!r}")
    col = header.index(sort)
    ok = [r for r in table if r[3] == "ok" and _as_float(r[col]) is not None]
    if rows and not ok and any(r[3] == "ok" for r in table):
        raise OptionError(f"--report-sort {sort!r}: the column has no numbers in this batch")
    failed = [r for r in table if r[3] != "ok"]
    ranked = sorted(ok, key=lambda r: _as_float(r[col]), reverse=(worst == "high"))  # worst first
    n = len(table)
    if n <= MAX_INDEX_ROWS:
        shown, note = ranked + failed, f"all {n} cases, worst first by {sort}"
    else:
        tail = INDEX_TAIL_ROWS
        shown = ranked[:tail] + (ranked[-tail:] if len(ranked) > tail else []) + failed[:tail]
        note = (f"{n} cases: the worst {min(tail, len(ranked))} and the best {min(tail, max(len(ranked) - tail, 0))} "
                f"by {sort}" + (f", and {min(tail, len(failed))} of the {len(failed)} failed cases" if failed else ""))
    links = dict(case_reports)
    out_head = ["rank"] + [h for h in header if h != "error"] + ["error"]
    err_col = header.index("error")
    body = []
    num_cols = {i for i, h in enumerate(header) if h not in ("key", "source", "label", "status", "error")
                and not h.endswith("_dominant")}
    rank = {id(r): i + 1 for i, r in enumerate(ranked)}
    for r in shown:
        cells = [f"<td class=n>{rank[id(r)]}</td>" if id(r) in rank else "<td class=t>\u2013</td>"]
        for i, h in enumerate(header):
            if i == err_col:
                continue
            v = r[i] if i < len(r) else ""
            if i == 0 and v in links:
                cells.append(f'<td class=t><a href="{_e(links[v])}"><code>{_e(v)}</code></a></td>')
            elif i in num_cols and _as_float(v) is not None:
                x = _as_float(v)
                spec = f".{FREQUENCY_DECIMALS}f" if h.endswith("_hz") else (".1f" if "ke_percent" in h else ".4g")
                cells.append(f"<td class=n>{_fmt(x, spec)}</td>")  # no data-v: 10,000 rows stay light
            elif h == "status":
                cells.append("<td class=t>" + ("ok" if v == "ok" else "<span class=fail>failed</span>") + "</td>")
            else:
                cells.append(f"<td class=t>{_e(v)}</td>")
        cells.append(f"<td class=t>{_e(r[err_col] if err_col < len(r) else '')}</td>")
        # beyond the first VISIBLE_INDEX_ROWS the rows are in the page but hidden (not laid out)
        body.append(("<tr>" if len(body) < VISIBLE_INDEX_ROWS else "<tr hidden>") + "".join(cells) + "</tr>")
    units = {h: (" (Hz)" if h.endswith("_hz") else " (%)" if "ke_percent" in h else
                 " (m or rad)" if h.startswith("static_") else "") for h in out_head}
    more = len(body) > VISIBLE_INDEX_ROWS
    show = (f"; the first {VISIBLE_INDEX_ROWS} of {len(body)} rows are shown (a sort ranks all of them) "
            f"<button type=button data-all=cases>show all {len(body)} rows</button>" if more else "")
    tbl = (f"<div class=scroll><table id=\"cases\" class=\"sortable\""
           + (f" data-rows={VISIBLE_INDEX_ROWS}" if more else "") + f"><caption>{_e(note)}; click a header to sort"
           + show + "</caption><thead><tr>" + "".join(f"<th>{_e(h + units.get(h, ''))}</th>" for h in out_head)
           + "</tr></thead><tbody>\n" + "\n".join(body) + "\n</tbody></table></div>")
    stats = summary.get("frequency_stats") or {}
    srows = [[name.replace("_hz", ""), st.get("min"), st.get("p5"), st.get("median"), st.get("p95"), st.get("max")]
             for name, st in stats.items()]
    o = [f"<div class=glance><div>cases<b>{summary.get('cases', n)}</b></div><div>failed<b>{summary.get('failed', len(failed))}"
         f"</b></div><div>ranked by<b>{_e(sort)}</b></div><div>worse end<b>{'lowest' if worst == 'low' else 'highest'}"
         "</b></div></div>"]
    if srows:
        o.append(_table(["mode", "min (Hz)", "p5 (Hz)", "median (Hz)", "p95 (Hz)", "max (Hz)"], srows,
                        formats=[None] + [f".{FREQUENCY_DECIMALS}f"] * 5, tid="frequency-stats",
                        caption="Natural frequencies over the successful cases"))
    targets = summary.get("targets") or {}
    if targets:
        trows = []
        for name, share in targets.items():
            val = share.get("all_modes") if isinstance(share, dict) else share
            trows.append([name, None if val is None else 100 * val])
        o.append(_table(["target", "cases meeting it (%)"], trows, formats=[None, ".1f"], tid="targets"))
    o.append(_p("Statistics from summary.json; every number of the table from summary.csv (the whole batch is in "
                "results.jsonl and summary.csv)."))
    sections = [_section("summary", "Summary statistics", "\n".join(o))]
    if case_reports:
        label = {r[0]: r[2] for r in table}
        items = "".join(f'<li><a href="{_e(h)}"><code>{_e(k)}</code></a> {_e(label.get(k, ""))}</li>'
                        for k, h in case_reports)
        sections.append(_section("reports", f"Design reports of the {len(case_reports)} worst cases",
                                 f"<ol>{items}</ol>"))
    sections.append(_section("cases", "Cases", tbl))
    toc = [("summary", "Summary statistics")] + ([("reports", "Case reports")] if case_reports else []) + \
        [("cases", "Cases")]
    from engsim.util.version import ENGSIM_VERSION as __version__
    prov_html = (f"<dl class=meta><dt>engsim</dt><dd>{_e(__version__)}</dd><dt>results</dt><dd><code>"
                 f"{_e(str(outdir))}</code></dd><dt>date</dt><dd>"
                 f"{_e(_dt.datetime.now(_dt.timezone.utc).strftime('%Y-%m-%d %H:%M:%S UTC'))}</dd>"
                 + (f"<dt>command</dt><dd><code id=command>{_e(command)}</code></dd>" if command else "") + "</dl>")
    page_title = title or "engsim batch"
    header_html = f"<h1>{_e(page_title)}</h1><div class=muted>engsim batch index</div>{prov_html}"
    text = _page(page_title, header_html, toc, "\n".join(sections))
    worst_keys = tuple(r[0] for r in ranked)
    return text, BatchIndexResult(cases=n, rows=len(shown), sort_column=sort, worst=worst_keys, failed=len(failed),
                                  bytes=len(text.encode("utf-8")))


def ranked_keys(outdir, *, sort: str = DEFAULT_SORT, worst: str = "low") -> tuple:
    """The keys of a batch's successful cases, worst first by ``sort`` (see :func:`build_batch_index`)."""
    return build_batch_index(outdir, sort=sort, worst=worst)[1].worst


def write_batch_index(outdir, path=None, **kwargs) -> BatchIndexResult:
    """:func:`build_batch_index`, written atomically to ``path`` (default ``outdir/index.html``)."""
    import dataclasses

    from engsim.io.atomic import write_text_atomic
    path = Path(path) if path is not None else Path(outdir) / "index.html"
    text, result = build_batch_index(outdir, **kwargs)
    write_text_atomic(path, text)
    return dataclasses.replace(result, path=path)

"""engsim report (one self-contained HTML page per design) and engsim batch --report,
checked in a real headless Chromium (Debian's ``chromium`` driven by ``playwright``).

Where the browser or playwright is missing the browser tests FAIL with the install
command (they are not skipped: a CI without the browser must not pass silently).
Expected numbers come from ``engsim solve --json`` (the frequency table), closed forms
(the mount forces balance the weight), hashlib (the header's SHA-256), the synthetic
summaries these tests write, and the files' own bytes (the stated video sizes).
"""

from __future__ import annotations

import base64
import csv
import hashlib
import html.parser
import io
import json
import os
import re
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from engsim.cli import main
from engsim.examples import example_path
from engsim.model.system import DOF_NAMES

CHROMIUM = "/usr/bin/chromium"
INSTALL = ("the browser tests need Debian's chromium and Python's playwright: "
           "apt-get install chromium && .venv/bin/pip install playwright "
           "(make test installs both: the Makefile's system-deps and the [test] extra)")
#: Launch flags that work headless as root on a machine without a GPU or network.
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--autoplay-policy=no-user-gesture-required"]
#: A screenshot is "not blank" when its grey levels spread: a blank (one-colour) page has a
#: standard deviation of 0; black text and tables on white give tens of grey levels.
MIN_SCREENSHOT_STD = 10.0
#: ... and when enough of it is not the background (a page of real tables is well above 2 %).
MIN_INK_FRACTION = 0.02
#: The printed precision of the frequency table (engsim.report.html.FREQUENCY_DECIMALS; written
#: here again so that the test does not take it from the code under test).
FREQ_DECIMALS = 3


# --------------------------------------------------------------------------- fixtures
def _run(argv):
    code = main([str(a) for a in argv])
    return code


@pytest.fixture(scope="module")
def work():
    d = Path(tempfile.mkdtemp(prefix="engsim-html-test-"))
    yield d
    shutil.rmtree(d, ignore_errors=True)


# the JSON that engsim static / calibrate / transient --json write, by the keys pinned in issues 11 and 13
STATIC_JSON = {"cases": [
    {"name": "wot-first-gear", "converged": True, "iterations": 7,
     "cg_displacement": [0.0012, -0.0004, -0.0071, 0.0213, -0.0105, 0.0021],
     "bodies": [{"name": "engine", "displacement": [0.0012, -0.0004, -0.0071, 0.0213, -0.0105, 0.0021]}],
     "mounts": [{"name": "mount1", "deflection": [-0.0061, 0.0004, 0.0002], "force": [-1650.0, 18.0, 9.0],
                 "tangent_rates": [160000.0, 32000.0, 32000.0], "limit_used": [0.41, None, None]}],
     "frequencies_hz": [4.61, 6.02, 7.55, 10.1, 12.6, 17.3],
     "mode_shapes": [[1, 0, 0, 0, 0, 0]] * 6,
     "kinetic_energy_percent": [[60, 10, 10, 10, 5, 5], [10, 70, 5, 5, 5, 5], [5, 5, 80, 5, 3, 2],
                                [5, 5, 5, 70, 10, 5], [5, 5, 5, 10, 50, 25], [5, 5, 5, 10, 20, 55]]}]}
CALIBRATE_JSON = {"frequencies_hz": [4.2, 5.61, 6.5, 8.7, 12.5], "measured_hz": [4.17, 5.66, 6.47, 8.76, 12.47],
                  "residual_percent": [0.72, -0.88, 0.46, -0.68, 0.24],
                  "parameters": {"mount1.rates.lateral": {"start": 44733.0, "value": 52000.0, "sigma": 3100.0}},
                  "singular_values": [12.5, 3.1, 0.002],
                  "unidentified": [{"singular_value": 0.002,
                                    "direction": {"mount1.rates.lateral": 0.7, "mount2.rates.lateral": -0.7}}],
                  "pairing": [[0, 0], [1, 1], [2, 2], [3, 3], [4, 4]], "converged": True}
TRANSIENT_JSON = {"peaks": [{"name": "mount1", "quantity": "force_p", "value": -5230.0, "time_s": 0.214}],
                  "time_on_stops_s": {"mount1": [0.031, 0.0, 0.0]},
                  "limit_used_max": {"mount1": [0.93, 0.12, 0.05]}}
OTHER_JSON = {"what": "something else", "values": [1.5, 2.5], "nested": {"a": 3}}


@pytest.fixture(scope="module")
def report(work):
    """The bundled example's report with the idle-shake table and four includes; its solve --json."""
    inc = {}
    for name, data in (("static", STATIC_JSON), ("calibrate", CALIBRATE_JSON), ("transient", TRANSIENT_JSON),
                       ("other", OTHER_JSON)):
        inc[name] = work / f"{name}.json"
        inc[name].write_text(json.dumps(data) + "\n")
    out = work / "design.html"
    argv = ["report", "--example", "v6-diesel", "-o", out, "--idle-rpm", "750"]
    for name in inc:
        argv += ["--include", inc[name]]
    assert _run(argv) == 0
    sj = work / "solve.json"
    assert _run(["solve", "--example", "v6-diesel", "--json", "-o", sj]) == 0
    return {"path": out, "text": out.read_text(encoding="utf-8"), "solve": json.loads(sj.read_text()),
            "argv": argv}


@pytest.fixture(scope="module")
def browser(work):
    """A headless Chromium (the system's) through playwright; FAILS with the install command when missing."""
    if not os.path.exists(CHROMIUM):
        pytest.fail(f"{CHROMIUM} not found: {INSTALL}")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.fail(f"playwright is not installed: {INSTALL}")
    with sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(str(work / "chromium-profile"), executable_path=CHROMIUM,
                                                   headless=True, args=CHROMIUM_ARGS,
                                                   viewport={"width": 1280, "height": 800})
        try:
            yield ctx
        finally:
            ctx.close()


class _Loaded:
    def __init__(self, page, errors, failed, requests):
        self.page, self.errors, self.failed, self.requests = page, errors, failed, requests


def _open(browser, path) -> _Loaded:
    page = browser.new_page()
    errors, failed, requests = [], [], []
    page.on("console", lambda m: errors.append(f"console {m.type}: {m.text}") if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(f"page error: {e}"))
    page.on("requestfailed", lambda r: failed.append(f"{r.url[:120]}: {r.failure}"))
    page.on("request", lambda r: requests.append(r.url))
    page.goto(Path(path).resolve().as_uri())
    page.wait_for_load_state("load")
    return _Loaded(page, errors, failed, requests)


def _cells(page, table_id):
    return page.evaluate(f"""Array.from(document.querySelectorAll('#{table_id} tbody tr')).map(
        r => Array.from(r.cells).map(c => c.textContent.trim()))""")


def _screenshot_ok(png: bytes):
    import imageio.v3 as iio
    img = iio.imread(io.BytesIO(png)).astype(float)
    grey = img[..., :3].mean(axis=2)
    background = np.median(grey)
    return grey.shape, float(grey.std()), float(np.mean(np.abs(grey - background) > 30))


# --------------------------------------------------------------------------- in the browser
def test_page_loads_offline_without_errors(report, browser):
    """file:// load: no console error, no failed request, nothing but the page itself and data:
    URIs requested, every image decoded, every plot drawn, a 1280x800 screenshot that is not blank."""
    got = _open(browser, report["path"])
    try:
        page = got.page
        assert got.errors == []
        assert got.failed == []
        page_url = Path(report["path"]).resolve().as_uri()
        assert [u for u in got.requests if u != page_url and not u.startswith("data:")] == []
        images = page.evaluate("Array.from(document.images).map(i => [i.id, i.complete, i.naturalWidth, "
                               "i.naturalHeight])")
        assert any(i[0] == "axes-picture" for i in images)
        for ident, complete, w, h in images:
            assert complete and w > 0 and h > 0, ident
        boxes = page.evaluate("Array.from(document.querySelectorAll('figure svg')).map(s => "
                              "[s.getBoundingClientRect().width, s.getBoundingClientRect().height])")
        assert len(boxes) >= 3  # the FRF, the transmitted forces, the frequency map (+ the include plots)
        assert all(w > 100 and h > 100 for w, h in boxes)
        shape, std, ink = _screenshot_ok(page.screenshot())
        assert shape == (800, 1280)
        assert std > MIN_SCREENSHOT_STD and ink > MIN_INK_FRACTION
    finally:
        got.page.close()


def test_frequency_table_equals_solve_json(report, browser):
    """Each cell of the frequency table is solve --json's number at the printed precision; the
    dominant DOF and its KE share are the largest entry of solve --json's KE row."""
    got = _open(browser, report["path"])
    try:
        rows = _cells(got.page, "frequencies")
    finally:
        got.page.close()
    sj = report["solve"]
    f = sj["frequencies_hz"]
    ke = np.array(sj["kinetic_energy_percent"])
    assert len(rows) == len(f) == 6
    for i, row in enumerate(rows):
        assert row[0] == str(i + 1)
        assert row[1] == f"{f[i]:.{FREQ_DECIMALS}f}"
        j = int(np.argmax(ke[i]))
        assert row[2] == DOF_NAMES[j]
        assert row[3] == f"{ke[i, j]:.1f}"
    # the KE heat map holds the whole table, to 0.1 %
    got = _open(browser, report["path"])
    try:
        heat = _cells(got.page, "ke")
    finally:
        got.page.close()
    assert [[float(c) for c in r[1:]] for r in heat] == [[round(v, 1) for v in r] for r in ke.tolist()]


def test_sorting_a_table_by_its_header(report, browser):
    """The page's few lines of script: a click on a header sorts by it, a second click reverses."""
    got = _open(browser, report["path"])
    try:
        page = got.page
        header = page.locator("#frequencies thead th", has_text="frequency (Hz)").first
        header.click()
        asc = [float(r[1]) for r in _cells(page, "frequencies")]
        header.click()
        desc = [float(r[1]) for r in _cells(page, "frequencies")]
        purity = page.locator("#frequencies thead th", has_text="KE purity").first
        purity.click()
        by_purity = [float(r[3]) for r in _cells(page, "frequencies")]
        assert got.errors == []
    finally:
        got.page.close()
    assert asc == sorted(asc) and desc == sorted(asc, reverse=True)
    assert by_purity == sorted(by_purity)


@pytest.mark.slow
def test_videos_play_in_the_browser(work, browser):
    """--videos --webm: every video reaches readyState >= 2 and plays (currentTime advances), and
    each of its sources (MP4/H.264 and WebM/VP9) plays on its own; the stated sizes are the
    embedded files' sizes."""
    out = work / "videos.html"
    assert _run(["report", "--example", "v6-diesel", "-o", out, "--videos", "--webm", "--no-picture"]) == 0
    text = out.read_text(encoding="utf-8")
    got = _open(browser, out)
    try:
        page = got.page
        n = page.evaluate("document.querySelectorAll('video').length")
        assert n == 6
        page.wait_for_function("Array.from(document.querySelectorAll('video')).every(v => v.readyState >= 2)",
                               timeout=20000)
        t0 = page.evaluate("Array.from(document.querySelectorAll('video')).map(v => v.currentTime)")
        page.wait_for_timeout(1200)
        t1 = page.evaluate("Array.from(document.querySelectorAll('video')).map(v => v.currentTime)")
        # playing: the time moved (the videos loop, so a short one may have wrapped round past its end)
        assert all(b != a for a, b in zip(t0, t1)), (t0, t1)
        # each source alone, in a fresh element
        played = page.evaluate("""async () => {
          const out = [];
          for (const s of document.querySelectorAll('video source')) {
            const v = document.createElement('video'); v.muted = true; v.src = s.src; document.body.appendChild(v);
            await v.play();
            const t0 = v.currentTime;
            await new Promise(r => setTimeout(r, 400));
            out.push([s.type, v.readyState, v.currentTime > t0, v.error ? v.error.code : 0]);
            v.remove();
          }
          return out; }""")
        assert got.errors == [] and got.failed == []
    finally:
        got.page.close()
    assert sorted({p[0] for p in played}) == ["video/mp4", "video/webm"]
    assert len(played) == 12
    assert all(state >= 2 and moved and err == 0 for _, state, moved, err in played), played
    # the captions state each file's size: decode the embedded data and compare (KiB, rounded)
    for mode in range(1, 7):
        block = re.search(rf"<video id=mode-video-{mode}.*?</figure>", text, flags=re.S).group(0)
        sizes = [len(base64.b64decode(b)) for b in re.findall(r'src="data:video/[a-z0-9]+;base64,([^"]+)"', block)]
        caption = re.search(r"<figcaption>(.*?)</figcaption>", block).group(1)
        assert caption == (f"Mode {mode} (MP4/H.264 {sizes[0] / 1024:.0f} KiB + WebM/VP9 "
                           f"{sizes[1] / 1024:.0f} KiB)")


def test_batch_index_and_case_reports(work, browser):
    """batch --report: index.html lists every case ranked by the chosen column (worst first), the
    per-case report of the N (here 1) worst exists, is linked, and opens without errors."""
    study = work / "rates.study.toml"
    study.write_text('example = "v6-diesel"\n[doe]\ntype = "full-factorial"\n[[doe.parameters]]\n'
                     'name = "mount1.rates.compression"\nvalues = [150000.0, 223667.0, 300000.0]\n'
                     '[[doe.parameters]]\nname = "mount4.rates"\nscale = [0.8, 1.2]\n')
    out = work / "batch"
    assert _run(["batch", "--study", study, "-o", out, "--report", "--report-cases", "1",
                 "--report-sort", "f1_hz"]) == 0
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 6
    order = [r["key"] for r in sorted(rows, key=lambda r: float(r["f1_hz"]))]  # lowest f1 = worst by default
    got = _open(browser, out / "index.html")
    try:
        page = got.page
        cells = _cells(page, "cases")
        links = page.evaluate("Array.from(document.querySelectorAll('#reports a')).map(a => a.getAttribute('href'))")
        assert got.errors == [] and got.failed == []
    finally:
        got.page.close()
    got_keys = [r[1] for r in cells]
    assert got_keys == order
    assert links == [f"reports/{k}.html" for k in order[:1]]
    f1 = {r["key"]: float(r["f1_hz"]) for r in rows}
    for key in order[:1]:
        page_path = out / "reports" / f"{key}.html"
        got = _open(browser, page_path)
        try:
            freq = _cells(got.page, "frequencies")
            assert got.errors == [] and got.failed == []
        finally:
            got.page.close()
        assert freq[0][1] == f"{f1[key]:.{FREQ_DECIMALS}f}"
    assert not (out / "reports" / f"{order[1]}.html").exists()


def _synthetic_summary(d, n, seed=3, failed=()):
    """A results folder's summary.csv / summary.json of n cases (f1 uniform in 3..6 Hz)."""
    rng = np.random.default_rng(seed)
    f1 = rng.uniform(3.0, 6.0, n)
    cols = (["key", "source", "label", "status"] + [f"f{j}_hz" for j in range(1, 7)]
            + [f"mode{j}_dominant" for j in range(1, 7)] + [f"mode{j}_dominant_ke_percent" for j in range(1, 7)]
            + [f"static_{x.lower()}" for x in DOF_NAMES] + ["verify_passed", "verify_max_rel_error", "error"])
    lines = [",".join(cols)]
    for i in range(n):
        if i in failed:
            lines.append(f"k{i:05d},s.toml,case {i},failed," + "," * (3 * 6 + 5) + "ModelError: singular")
            continue
        fs = [float(f1[i]) + j for j in range(6)]
        lines.append(",".join([f"k{i:05d}", "s.toml", f"case {i}", "ok"] + [repr(v) for v in fs] + ["X"] * 6
                              + ["80.0"] * 6 + ["0.0"] * 6 + ["", "", ""]))
    d.mkdir(exist_ok=True)
    (d / "summary.csv").write_text("\n".join(lines) + "\n")
    (d / "summary.json").write_text(json.dumps({"cases": n, "failed": len(failed), "frequency_stats": {},
                                                "targets": {}}))
    return f1


def test_a_long_index_shows_its_first_rows_sorts_all_and_shows_all_on_request(work, browser):
    """Over VISIBLE_INDEX_ROWS rows the index lays out only the first ones (10,000 rows: 12 s to load and
    9 to 13 s per sort in Chromium here; so, about 1 s and 0.5 s): a sort ranks every row and shows the
    first of the new order; the button shows them all."""
    from engsim.report.html import VISIBLE_INDEX_ROWS, build_batch_index
    n = VISIBLE_INDEX_ROWS + 700
    d = work / "long"
    f1 = _synthetic_summary(d, n)
    text, res = build_batch_index(d, sort="f1_hz", worst="high")
    assert res.rows == n
    (d / "index.html").write_text(text)
    got = _open(browser, d / "index.html")
    try:
        page = got.page
        visible = "Array.from(document.querySelectorAll('#cases tbody tr')).filter(r => !r.hidden).map(r => r.cells[1].textContent)"
        first = page.evaluate(visible)
        col = page.evaluate("Array.from(document.querySelectorAll('#cases thead th')).findIndex(h => h.textContent.startsWith('f1_hz'))")
        page.evaluate(f"document.querySelectorAll('#cases thead th')[{col}].click()")  # ascending f1
        after = page.evaluate(visible)
        page.evaluate("document.querySelector(\"button[data-all='cases']\").click()")
        every = page.evaluate(visible)
        button = page.evaluate("document.querySelectorAll(\"button[data-all]\").length")
        assert got.errors == [] and got.failed == []
    finally:
        got.page.close()
    desc = [f"k{i:05d}" for i in np.argsort(f1)[::-1]]
    assert first == desc[:VISIBLE_INDEX_ROWS]  # worst (highest) first, as written
    # the script sorts by the printed value (FREQ_DECIMALS), stably: ties keep the order they had
    shown = {k: float(f"{f1[int(k[1:])]:.{FREQ_DECIMALS}f}") for k in desc}
    asc = sorted(desc, key=shown.get)
    assert after == asc[:VISIBLE_INDEX_ROWS]  # the lowest of all the rows, not of the shown ones
    assert every == asc and button == 0


# --------------------------------------------------------------------------- without the browser
class _Refs(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs, self.tags, self.scripts = [], [], []
        self._in_script = False

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        a = dict(attrs)
        for k in ("src", "href", "poster", "data", "srcset"):
            if k in a:
                self.refs.append((tag, k, a[k]))
        if tag == "script":
            assert "src" not in a
            self._in_script = True
            self.scripts.append("")

    def handle_endtag(self, tag):
        if tag == "script":
            self._in_script = False

    def handle_data(self, data):
        if self._in_script:
            self.scripts[-1] += data


def test_the_page_is_self_contained(report):
    """Every reference is a data: URI or an in-page anchor; one short inline script, no external
    style sheet, frame or object; no URL but the SVG namespaces (which are never fetched)."""
    text = report["text"]
    p = _Refs()
    p.feed(text)
    for tag, attr, value in p.refs:
        assert value.startswith(("data:", "#")), (tag, attr, value[:80])
    assert not {"iframe", "object", "embed", "base"} & set(p.tags)
    assert len(p.scripts) == 1 and len(p.scripts[0]) < 2000
    assert set(re.findall(r"https?://[^\"'\s<>)]+", text)) <= {"http://www.w3.org/2000/svg",
                                                               "http://www.w3.org/1999/xlink"}
    ids = re.findall(r'\bid="?([A-Za-z0-9_.:-]+)', text)
    assert len(ids) == len(set(ids))  # several inline SVGs: no id twice


def test_header_names_version_input_hash_and_command(report):
    from engsim import __version__
    text = report["text"]
    digest = hashlib.sha256(example_path("v6-diesel").read_bytes()).hexdigest()
    assert f"<code id=input-sha256>{digest}</code>" in text
    assert f"<dd>{__version__}</dd>" in text and "<code>INPUT.2</code>" in text
    cmd = re.search(r"<code id=command>(.*?)</code>", text).group(1)
    assert html.unescape(cmd) == "engsim " + " ".join(str(a) for a in report["argv"])
    assert re.search(r"<dt>date</dt><dd>\d{4}-\d\d-\d\d \d\d:\d\d:\d\d UTC</dd>", text)


def _table_rows(text, table_id):
    block = re.search(rf'<table id=["\']{table_id}["\'].*?</table>', text, flags=re.S).group(0)
    rows = re.findall(r"<tr(?: hidden)?>(.*?)</tr>", block.split("<tbody>")[1], flags=re.S)
    return [[html.unescape(re.sub(r"<[^>]+>", "", c)).strip() for c in re.findall(r"<td[^>]*>(.*?)</td>", r)]
            for r in rows]


def test_static_mount_forces_balance_the_weight(report):
    """Equilibrium (closed form): the static forces of the mounts on ground add up to the weight,
    to the printed 0.1 N per mount (4 mounts: 0.2 N)."""
    sj = report["solve"]
    rows = _table_rows(report["text"], "static-mounts")
    fz = sum(float(r[9]) for r in rows)
    assert len(rows) == 4
    assert abs(-fz - sj["mass_kg"] * sj["gravity_m_s2"]) <= 0.2
    # the deflections are solve --json's, in mm to 0.001
    for r, d in zip(rows, sj["static_deflection"]["mounts"]):
        assert [float(x) for x in r[1:4]] == [round(1000 * v, 3) + 0.0 for v in d]


def test_includes_rendered_from_their_pinned_keys(report):
    text = report["text"]
    # static: the case's C.G. translation in mm and rotation in mrad; the mount's limit share in %
    case = _table_rows(text, "include-1-cases")[0]
    assert case[0] == "wot-first-gear" and case[1] == "pass" and case[2] == "7"
    assert [float(x) for x in case[4:]] == [1.2, -0.4, -7.1, 21.3, -10.5, 2.1]
    mount = _table_rows(text, "include-1-mounts-1")[0]
    assert mount[0] == "mount1" and float(mount[1]) == -6.1 and float(mount[10]) == 41.0 and mount[11] == "\u2013"
    modes = _table_rows(text, "include-1-modes-1")
    assert [r[2] for r in modes] == ["X", "Y", "Z", "THETAX", "THETAY", "THETAZ"]
    # calibrate: measured and calibrated side by side, the unidentified direction named
    cal = _table_rows(text, "include-2-modes")
    assert [(float(r[1]), float(r[2])) for r in cal] == list(zip(CALIBRATE_JSON["measured_hz"],
                                                                 CALIBRATE_JSON["frequencies_hz"]))
    assert "mount1.rates.lateral +0.700, mount2.rates.lateral -0.700" in text
    # transient: peaks, time on stops, the worst limit share
    assert _table_rows(text, "include-3-peaks")[0] == ["mount1", "force_p", "-5230", "0.2140"]
    assert "Worst against the limits: mount1, 93.0 % of its limit." in text
    # anything else: a key/value table
    other = _table_rows(text, "include-4")
    assert ["what", "something else"] in other and ["nested.a", "3"] in other
    assert "engsim static (operating points)" in text and "engsim calibrate (model updating)" in text


def test_include_kinds_by_keys():
    from engsim.report.html import include_kind
    assert include_kind(STATIC_JSON) == "static"
    assert include_kind(CALIBRATE_JSON) == "calibrate"
    assert include_kind(TRANSIENT_JSON) == "transient"
    assert include_kind({"feasible": True, "objective": 1.0, "start": {}, "variables": {}, "constraints": [],
                         "frequencies_hz": [], "kinetic_energy_percent": [], "evaluations": 1,
                         "seconds": 0.1}) == "optimize"
    assert include_kind({"passed": True, "modes": [], "linearized": {}, "blind": {}}) == "verify"
    assert include_kind(OTHER_JSON) == "generic" and include_kind([1, 2]) == "generic"


def test_bad_requests_are_one_line_and_write_nothing(work, capsys):
    bad = work / "bad.json"
    bad.write_text('{"cases": [\n  {"name": 1,,}\n]}\n')
    out = work / "never.html"
    assert _run(["report", "--example", "v6-diesel", "-o", out, "--include", bad, "--no-picture"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{bad}:2:" in err[0] and "--include" in err[0] and "Traceback" not in err[0]
    assert _run(["report", "--example", "v6-diesel", "-o", work / "r.txt"]) == 2
    assert "*.html" in capsys.readouterr().err
    assert _run(["report", "--example", "v6-diesel", "-o", out, "--frf", "torque:w", "--no-picture"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--frf" in err[0]
    assert _run(["report", "--example", "v6-diesel", "-o", out, "--idle-rpm", "-5", "--no-picture"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert _run(["batch", str(example_path("v6-diesel")), "-o", work / "b", "--report", "--report-sort", "nope"]) == 2
    assert "--report-sort" in capsys.readouterr().err
    assert not out.exists() and not (work / "b").exists()
    assert not [p for p in work.iterdir() if p.name.startswith(".never.html")]


def test_batch_index_over_10000_cases_keeps_best_and_worst_1000(work):
    """Over 10,000 cases the index holds the worst and the best 1,000 by the column (and the failed),
    worst first; the synthetic summary's own sort is the expectation."""
    from engsim.report.html import build_batch_index
    d = work / "big"
    n = 10_050
    f1 = _synthetic_summary(d, n, failed={17})
    t0 = time.perf_counter()
    text, res = build_batch_index(d, sort="f1_hz", worst="high")
    assert time.perf_counter() - t0 < 20  # generous: ~1 s here; only guards against something quadratic
    keys = [r[1] for r in _table_rows(text, "cases")]
    ok = [i for i in range(n) if i != 17]
    by_f1 = sorted(ok, key=lambda i: f1[i], reverse=True)  # high = worse: the highest first
    expected = [f"k{i:05d}" for i in by_f1[:1000] + by_f1[-1000:]] + ["k00017"]
    assert keys == expected and res.rows == 2001 and res.cases == n and res.failed == 1


@pytest.mark.slow
def test_verify_design_and_optimize_sections(work, report, capsys):
    """--verify adds the MuJoCo table (every mode's analytic frequency is solve --json's, to the
    printed 1e-6 Hz), --design the design file's constraints, --include of a real optimize --json
    its tables (the optimum's frequencies to the printed 0.001 Hz)."""
    design = example_path("v6-diesel", "design")
    opt = work / "opt.json"
    assert _run(["optimize", "--example", "v6-diesel", "--design", design, "-o", work / "opt.toml", "--json",
                 "--method", "local"]) == 0
    opt.write_text(capsys.readouterr().out)
    out = work / "verified.html"
    assert _run(["report", "--example", "v6-diesel", "-o", out, "--verify", "--design", design, "--include", opt,
                 "--no-picture"]) == 0
    assert "MuJoCo verification passed" in capsys.readouterr().err
    text = out.read_text(encoding="utf-8")
    assert '<span class="verdict pass">PASSED</span>' in text
    modes = _table_rows(text, "verify-modes")
    f = report["solve"]["frequencies_hz"]
    assert [r[1] for r in modes] == [f"{x:.6f}" for x in f] and all(r[7] == "pass" for r in modes)
    optimum = json.loads(opt.read_text())
    rows = _table_rows(text, "include-1-modes")
    assert [r[1] for r in rows] == [f"{x:.{FREQ_DECIMALS}f}" for x in optimum["frequencies_hz"]]
    constraints = _table_rows(text, "design-constraints")
    assert len(constraints) > 0 and {r[5] for r in constraints} <= {"pass", "FAIL"}
    # the start design misses the KE targets (engsim optimize says so: start infeasible)
    assert ("FAIL" in {r[5] for r in constraints}) == (not optimum["start"]["feasible"])


def test_report_at_an_operating_point(work):
    """--case NAME: the page is solve --case's operating point (its frequency table equals solve
    --case --json to the printed precision) and shows the equilibrium (engsim static's numbers)."""
    out, sj, st = work / "case.html", work / "case-solve.json", work / "case-static.json"
    args = ["--example", "v6-diesel-loaded", "--case", "wot-first-gear"]
    assert _run(["report", *args, "-o", out, "--no-picture"]) == 0
    assert _run(["solve", *args, "--json", "-o", sj]) == 0
    text = out.read_text(encoding="utf-8")
    f = json.loads(sj.read_text())["frequencies_hz"]
    assert [r[1] for r in _table_rows(text, "frequencies")] == [f"{x:.{FREQ_DECIMALS}f}" for x in f]
    assert "Operating point: wot-first-gear" in text
    rows = _table_rows(text, "operating-point-mounts-1")
    assert [r[0] for r in rows] == ["mount1", "mount2", "mount3", "mount4"]
    assert _run(["report", "--example", "v6-diesel-loaded", "--case", "no-such-case", "-o", out]) == 2

"""engsim serve's page in a real headless Chromium (Debian's ``chromium`` driven by ``playwright``),
against the real server: ``engsim serve --example v6-diesel-cradle --no-browser --port 0`` started as a
subprocess, its address read from its first stdout line.

Where the browser or playwright is missing these tests FAIL with the install command (as the HTML
report's browser tests do). WebGL runs on SwiftShader (Chromium's CPU rasterizer), so the 3D view is
drawn without a GPU.

Expected numbers come from ``engsim solve --json`` of the file the page saved (a separate process), the
file reader's own message for a file holding the same bad value, and the canvas's own pixels.
"""

from __future__ import annotations

import io
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import tomllib
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

import numpy as np
import pytest

CHROMIUM = "/usr/bin/chromium"
INSTALL = ("the browser tests need Debian's chromium and Python's playwright: "
           "apt-get install chromium && .venv/bin/pip install playwright "
           "(make test installs both: the Makefile's system-deps and the [test] extra)")
#: Headless as root without a GPU or network; WebGL through SwiftShader (ANGLE's CPU backend).
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                 "--disable-quic", "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]
#: The pinned precision of the frequency table: at least 7 significant digits, so two readings agree to
#: half a unit in the 7th digit.
REL_7_DIGITS = 5e-7
#: A drawn canvas is "not blank" when its grey levels spread: a one-colour canvas has a standard
#: deviation of 0; dark lines and shaded boxes on the light background give tens of grey levels.
MIN_CANVAS_STD = 10.0
#: ... and when enough of it differs from the background (the bodies and mounts cover well over 1 %).
MIN_INK_FRACTION = 0.01
#: Two frames of an animated mode differ in more than this share of the pixels (the bodies move by a
#: good part of their size at full amplification); a still view differs in none.
MIN_MOVING_FRACTION = 0.002
#: A grey-level step that counts as a changed pixel (well above anti-aliasing noise, which is 0 here).
PIXEL_STEP = 30
#: The server's first line must come within this (it imports the package and solves the example once).
START_S = 60
#: The rate changed by the tests: cradle1's compression rate, 144000 N/m in the example.
RATE = "cradle1.rates.compression"


# --------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def work():
    d = Path(tempfile.mkdtemp(prefix="engsim-serve-test-"))
    yield d
    shutil.rmtree(d, ignore_errors=True)


def _first_line(proc, timeout):
    """The server's first stdout line, or a failure naming what it wrote on stderr."""
    box = []
    reader = threading.Thread(target=lambda: box.append(proc.stdout.readline()), daemon=True)
    reader.start()
    reader.join(timeout)
    if not box or not box[0]:
        proc.kill()
        pytest.fail(f"engsim serve printed no address in {timeout} s; stderr: {proc.stderr.read()[-2000:]}")
    return box[0].strip()


@pytest.fixture(scope="module")
def server(work):
    """The real server on a free port, its working folder ``work``; yields ``(base URL, token, process)``."""
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1", PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "engsim", "serve", "--example", "v6-diesel-cradle",
                             "--no-browser", "--port", "0"], cwd=work, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        line = _first_line(proc, START_S)
        m = re.fullmatch(r"engsim serve: (http://127\.0\.0\.1:\d+)/\?token=(\S+)", line)
        assert m, f"the first line is not the pinned address line: {line!r}"
        yield m.group(1), m.group(2), proc
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()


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
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


class _Page:
    """One page of the app (a new tab of the server's model) and the errors its console reported."""

    def __init__(self, browser, server):
        base, token, _ = server
        self.page = browser.new_page(viewport={"width": 1400, "height": 1000})
        self.errors, self.requests = [], []
        self.page.on("request", lambda r: self.requests.append(r.url))
        self.page.on("pageerror", lambda e: self.errors.append(f"page error: {e}"))
        self.page.on("console", lambda m: self.errors.append(f"console: {m.text}")
                     if m.type == "error" and "status of 400" not in m.text else None)
        self.page.goto(f"{base}/?token={token}")
        self.page.wait_for_selector("body[data-ready='1']", timeout=30_000)

    def answers(self) -> int:
        return int(self.page.evaluate("Number(document.body.dataset.answers || 0)"))

    def type(self, name, text):
        """Types ``text`` into the field ``name``; returns the answer count before it."""
        n = self.answers()
        self.page.fill(f'input[name="{name}"]', text)
        return n

    def wait_answer(self, before):
        self.page.wait_for_function(f"Number(document.body.dataset.answers || 0) > {before}", timeout=30_000)

    def edit(self, name, text):
        self.wait_answer(self.type(name, text))

    def frequencies(self):
        rows = self.page.evaluate("""Array.from(document.querySelectorAll('#frequencies tbody tr')).map(
            r => [r.dataset.mode, Array.from(r.cells).map(c => c.dataset.mode),
                  r.querySelector('td.frequency').textContent.trim()])""")
        for i, (mode, cells, _) in enumerate(rows):
            assert mode == str(i + 1) and all(c == str(i + 1) for c in cells), f"row {i}: data-mode {mode} {cells}"
        return [text for *_, text in rows]

    def save(self, name):
        self.page.fill("#file-name", name)
        self.page.click("#save")
        self.page.wait_for_function(f"document.querySelector('#file-message').textContent.includes({name!r})",
                                    timeout=30_000)

    def close(self):
        self.page.close()


def _solve_json(work, name):
    out = subprocess.run([sys.executable, "-m", "engsim", "solve", name, "--json"], cwd=work, text=True,
                         capture_output=True, env=dict(os.environ, PYTHONDONTWRITEBYTECODE="1"))
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def _significant(text) -> int:
    digits = re.sub(r"[^0-9]", "", text.split("e")[0].split("E")[0]).lstrip("0")
    return len(digits)


def _assert_table_is(shown, expected_hz):
    assert len(shown) == len(expected_hz)
    for text, f in zip(shown, expected_hz):
        assert _significant(text) >= 7, f"{text!r} has fewer than 7 significant digits"
        assert abs(float(text) - f) <= REL_7_DIGITS * abs(f), (text, f)


def _rate_of(toml_path, mount, k):
    doc = tomllib.loads(Path(toml_path).read_text())
    return next(m for m in doc["mounts"] if m["name"] == mount)["rates"][k]


# --------------------------------------------------------------------------- in the browser
def test_rate_edit_updates_the_table_to_solve_json_of_the_saved_file(server, browser, work):
    """Typing a rate re-solves; the table equals ``engsim solve --json`` of the file the page saves."""
    p = _Page(browser, server)
    try:
        before = p.frequencies()
        p.edit(RATE, "190000")
        after = p.frequencies()
        # the edit moved the cradle's modes (a table that does not follow the edit fails here)
        assert any(abs(float(a) - float(b)) > REL_7_DIGITS * float(b) for a, b in zip(after, before))
        p.save("edited.toml")
        assert _rate_of(work / "edited.toml", "cradle1", 0) == 190000
        _assert_table_is(after, _solve_json(work, "edited.toml")["frequencies_hz"])
        assert p.errors == []
        # offline: every script, style and call went to the server itself (data: URIs aside)
        base = server[0]
        assert [u for u in p.requests if not (u.startswith(base + "/") or u.startswith("data:"))] == []
    finally:
        p.close()


def _canvas(page):
    import imageio.v3 as iio
    png = page.locator("#view").screenshot()
    return iio.imread(io.BytesIO(png)).astype(float)[..., :3].mean(axis=2)


def _changed(a, b) -> float:
    return float(np.mean(np.abs(a - b) > PIXEL_STEP))


def test_canvas_is_drawn_and_changes_while_a_mode_animates(server, browser):
    p = _Page(browser, server)
    try:
        page = p.page
        page.click('#frequencies tbody tr[data-mode="3"]')
        page.evaluate("document.querySelector('#amplification').value = 100")
        page.wait_for_timeout(300)
        frames = []
        for pause in (0, 230, 370, 290):  # unequal steps: two frames cannot all meet at mirrored phases
            page.wait_for_timeout(pause)
            frames.append(_canvas(page))
        grey = frames[0]
        assert grey.std() > MIN_CANVAS_STD, f"a blank canvas (grey std {grey.std():.1f})"
        assert np.mean(np.abs(grey - np.median(grey)) > PIXEL_STEP) > MIN_INK_FRACTION
        moving = max(_changed(a, b) for a in frames for b in frames)
        assert moving > MIN_MOVING_FRACTION, f"the animated view did not change ({moving:.4f} of the pixels)"
        # the change is the animation's: stopped, two frames are the same
        page.uncheck("#animate")
        page.wait_for_timeout(300)
        first = _canvas(page)
        page.wait_for_timeout(250)
        still = _changed(first, _canvas(page))
        assert still < MIN_MOVING_FRACTION, f"a still view changed ({still:.4f} of the pixels)"
        assert p.errors == []
    finally:
        p.close()


def test_the_engine_in_the_vehicle_loads_and_its_modes_animate(server, browser, work):
    """A model with bodies of fewer than six DOF (the car body, the wheels) loaded into a page: its 13 modes in
    the table, as ``engsim solve --json`` of the file, and a wheel-hop mode animates (the held DOF stay 0)."""
    from engsim.examples import example_path
    (work / "car.toml").write_text(example_path("v6-diesel-vehicle").read_text(encoding="utf-8"), encoding="utf-8")
    p = _Page(browser, server)
    try:
        page = p.page
        n = p.answers()
        page.fill("#file-name", "car.toml")
        page.click("#load")
        p.wait_answer(n)
        page.wait_for_function("document.querySelectorAll('#frequencies tbody tr').length === 13", timeout=30_000)
        _assert_table_is(p.frequencies(), _solve_json(work, "car.toml")["frequencies_hz"])
        page.click('#frequencies tbody tr[data-mode="8"]')
        page.evaluate("document.querySelector('#amplification').value = 100")
        page.wait_for_timeout(300)
        frames = []
        for pause in (0, 230, 370, 290):
            page.wait_for_timeout(pause)
            frames.append(_canvas(page))
        assert frames[0].std() > MIN_CANVAS_STD, f"a blank canvas (grey std {frames[0].std():.1f})"
        moving = max(_changed(a, b) for a in frames for b in frames)
        assert moving > MIN_MOVING_FRACTION, f"the animated view did not change ({moving:.4f} of the pixels)"
        assert p.errors == []
    finally:
        p.close()


def test_verify_job_streams_progress_and_shows_passed(server, browser):
    p = _Page(browser, server)
    try:
        page = p.page
        page.click('button.job[data-kind="verify"]')
        page.wait_for_selector('.job-box[data-kind="verify"] .verdict', timeout=180_000)
        box = page.locator('.job-box[data-kind="verify"]').first
        assert box.locator(".verdict").inner_text().strip() == "PASSED"
        assert int(box.get_attribute("data-events") or 0) >= 1, "no progress event reached the page"
        # the result is shown (verify's JSON) and downloadable with the token the link carries
        assert box.locator("pre.job-result").inner_text().lstrip().startswith("{")
        href = box.locator("a.download").get_attribute("href")
        assert "token=" in href and href.startswith("/api/jobs/")
        result = json.loads(page.evaluate("async (h) => (await fetch(h)).text()", href))
        assert result["passed"] is True
        assert p.errors == []
    finally:
        p.close()


def test_bad_value_shows_the_readers_message_at_its_field_and_the_server_stays_up(server, browser, work):
    base, token, proc = server
    p = _Page(browser, server)
    try:
        page = p.page
        # one valid edit first: the tab's text is then the file as the server writes it back, the text the
        # bad value's line number refers to
        p.edit("mount1.rates.compression", "223667.0")
        text = page.evaluate("""async () => (await fetch('/api/model?tab=' + new URLSearchParams(location.search)
            .get('tab'), {headers: {Authorization: 'Bearer ' + document.querySelector('meta[name=engsim-token]')
            .content}})).text()""")
        errors = int(page.evaluate("Number(document.body.dataset.errors || 0)"))
        p.type("mount1.rates.compression", "abc")
        page.wait_for_function(f"Number(document.body.dataset.errors || 0) > {errors}", timeout=30_000)
        shown = page.locator('.field-error[data-field="mount1.rates.compression"]').inner_text().strip()
        field = page.locator('input[name="mount1.rates.compression"]')
        assert field.input_value() == "abc", "the typed text was not kept"
        assert "invalid" in (field.get_attribute("class") or "")
        # the file reader's message for a file holding the same text with the bad value
        at = text.index('name = "mount1"')
        tail, n = re.subn(r"rates = \[\s*[^,\]\s]+", 'rates = ["abc"', text[at:], count=1)
        assert n == 1
        bad = text[:at] + tail
        (work / "bad.toml").write_text(bad)
        out = subprocess.run([sys.executable, "-m", "engsim", "solve", "bad.toml"], cwd=work, text=True,
                             capture_output=True, env=dict(os.environ, PYTHONDONTWRITEBYTECODE="1"))
        assert out.returncode == 2
        reader = out.stderr.strip().splitlines()[-1]
        located = re.compile(r"^.*?\.toml:(\d+): (.*)$")
        assert located.match(shown) and located.match(reader), (shown, reader)
        assert located.match(shown).groups() == located.match(reader).groups()
        # the server is up, its model unchanged: a good value is solved and kept
        assert proc.poll() is None
        p.edit("mount1.rates.compression", "223667")
        assert page.locator('.field-error[data-field="mount1.rates.compression"]').inner_text().strip() == ""
        assert p.errors == []
    finally:
        p.close()


#: The static mount forces are the static rates times the solved deflections; their sums meet the weights
#: to the linear solve's rounding (about 1e-12 relative); 1e-6 leaves room for the printed digits.
REL_FORCE = 1e-6


def test_static_mount_forces_carry_the_weights(server, browser):
    """Closed form: the engine's mounts (to the cradle) carry the engine's weight, the cradle's mounts
    (to the ground) the weight of both; no horizontal force is left (gravity is vertical)."""
    from engsim.examples import example_path
    doc = tomllib.loads(Path(example_path("v6-diesel-cradle")).read_text())
    engine_n = doc["engine"]["weight"]
    cradle = next(b for b in doc["bodies"] if b["name"] == "cradle")
    total_n = engine_n + cradle["mass"] * doc["gravity"]
    base = {m["name"]: m["between"][0] for m in doc["mounts"]}
    p = _Page(browser, server)
    try:
        rows = p.page.evaluate("""Array.from(document.querySelectorAll('#mount-forces tbody tr')).map(r =>
            [r.dataset.mount, Array.from(r.querySelectorAll('td.force')).map(c => Number(c.dataset.v))])""")
        assert sorted(m for m, _ in rows) == sorted(base)
        on = {b: np.sum([f for m, f in rows if base[m] == b], axis=0) for b in ("cradle", "ground")}
        for b, weight in (("cradle", engine_n), ("ground", total_n)):
            assert abs(abs(on[b][2]) - weight) <= REL_FORCE * weight, (b, on[b], weight)
            assert np.all(np.abs(on[b][:2]) <= REL_FORCE * weight), (b, on[b])
    finally:
        p.close()


def _pages_editing(browser, server, work, seconds):
    """Three pages, each its own tab, editing the same field to different values in turn for about
    ``seconds``; each page's table must equal ``solve --json`` of the file it saves, holding its own value."""
    pages = [_Page(browser, server) for _ in range(3)]
    try:
        tabs = [parse_qs(urlsplit(p.page.url).query)["tab"][0] for p in pages]
        assert len(set(tabs)) == 3, f"the pages share a tab: {tabs}"
        end, step = time.monotonic() + seconds, 0
        while True:
            step += 1
            values = [str(150000 + 7000 * step + 1000 * k) for k in range(3)]
            before = [p.type(RATE, v) for p, v in zip(pages, values)]  # all three typed before any answer
            for p, n in zip(pages, before):
                p.wait_answer(n)
            if time.monotonic() > end:
                break
        for k, (p, v) in enumerate(zip(pages, values)):
            p.page.wait_for_timeout(200)
            name = f"page{k}.toml"
            p.save(name)
            assert _rate_of(work / name, "cradle1", 0) == float(v)
            _assert_table_is(p.frequencies(), _solve_json(work, name)["frequencies_hz"])
            assert p.errors == []
    finally:
        for p in pages:
            p.close()


def test_three_pages_edit_at_once_each_its_own_model(server, browser, work):
    _pages_editing(browser, server, work, seconds=0)


@pytest.mark.slow
def test_three_pages_edit_at_once_for_20_s(server, browser, work):
    _pages_editing(browser, server, work, seconds=20)

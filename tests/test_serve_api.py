"""``engsim serve``'s HTTP API: the Starlette app through its TestClient, and the command itself on loopback.

Every expected number comes from an independent path: the model's TOML text edited by the test (a regex
on the example's text, never engsim.web's editor), read by :func:`engsim.read_input` or ``engsim solve
--json`` in a subprocess and solved by :func:`engsim.solve`; a duplicated mount is checked against the
closed form (two equal mounts at one place are one mount of twice the rates and damping).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from jsonschema import Draft202012Validator

pytest.importorskip("starlette")
from starlette.testclient import TestClient  # noqa: E402

import engsim  # noqa: E402
from engsim.examples import example_path  # noqa: E402
from engsim.web.server import ServeOptions, create_app  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TOKEN = "test-token"
PORT = 8765
BASE = f"http://127.0.0.1:{PORT}"
#: the same model read from the same numbers, solved by the same code: only BLAS's summation order may differ
SAME_RTOL = 1e-9
#: the closed form of a duplicated mount: a different assembly of the same stiffness sum, round-off only
CLOSED_RTOL = 1e-9
FIRST_LINE = re.compile(r"engsim serve: http://127\.0\.0\.1:(\d+)/\?token=([A-Za-z0-9_-]{16,})")


def _example_text(name="v6-diesel-sae") -> str:
    return example_path(name).read_text(encoding="utf-8")


def _with_rate(text: str, value: float) -> str:
    """The example's text with mount1's compression rate replaced (the first ``rates = [`` line)."""
    new, n = re.subn(r"^(rates\s*=\s*\[)\s*[^,\]]+", lambda m: f"{m.group(1)}{value!r}", text, count=1, flags=re.M)
    assert n == 1
    return new


def _frequencies(text: str, folder: Path, name="check.toml") -> np.ndarray:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return engsim.solve(engsim.read_input(path)).frequencies_hz


@pytest.fixture
def served(tmp_path):
    """``(client, app, tab id)`` of a server of the v6-diesel example working in ``tmp_path``."""
    app = create_app(ServeOptions(example="v6-diesel-sae", workdir=tmp_path, token=TOKEN, port=PORT))
    client = TestClient(app, base_url=BASE)
    page = client.get(f"/?token={TOKEN}")
    assert page.status_code == 200
    return client, app, page.headers["x-engsim-tab"]


def _api(client, method, path, tab, **kw):
    sep = "&" if "?" in path else "?"
    return client.request(method, f"{path}{sep}tab={tab}&token={TOKEN}", **kw)


def test_page_fills_token_and_tab(served):
    client, _, tab = served
    page = client.get(f"/?token={TOKEN}&tab={tab}")
    assert page.status_code == 200 and "{{TOKEN}}" not in page.text and "{{TAB}}" not in page.text
    assert tab in page.text and page.headers["x-engsim-tab"] == tab


def test_token_required_query_or_bearer(served):
    client, _, tab = served
    assert client.get(f"/api/model?tab={tab}").status_code == 403
    assert client.get(f"/api/model?tab={tab}&token=wrong").status_code == 403
    assert client.get("/?token=").status_code == 403
    ok = client.get(f"/api/model?tab={tab}", headers={"Authorization": f"Bearer {TOKEN}"})
    assert ok.status_code == 200 and ok.headers["content-type"].startswith("text/plain")


def test_host_header_checked(served):
    client, _, tab = served
    for host in ("evil.example:8765", "127.0.0.1:9999", "localhost", "127.0.0.1.nip.io:8765"):
        r = client.get(f"/api/model?tab={tab}&token={TOKEN}", headers={"Host": host})
        assert r.status_code == 403, host
    assert client.get(f"/api/model?tab={tab}&token={TOKEN}", headers={"Host": f"localhost:{PORT}"}).status_code == 200


def test_cross_origin_write_refused(served):
    client, _, tab = served
    body = {"name": "mount1.rates.compression", "value": "2e5"}
    r = _api(client, "POST", "/api/edit", tab, json=body, headers={"Origin": "http://evil.example"})
    assert r.status_code == 403
    r = _api(client, "POST", "/api/edit", tab, json=body, headers={"Origin": f"http://127.0.0.1:{PORT}"})
    assert r.status_code == 200


def test_workdir_confinement(served, tmp_path):
    client, _, tab = served
    outside = tmp_path.parent / f"{tmp_path.name}-outside"
    outside.mkdir()
    (outside / "m.toml").write_text(_example_text(), encoding="utf-8")
    (tmp_path / "link").symlink_to(outside, target_is_directory=True)
    for name in ("../m.toml", f"../{outside.name}/m.toml", str(outside / "m.toml"), "link/m.toml", ""):
        for route in ("/api/save", "/api/load"):
            r = _api(client, "POST", f"{route}?name={name}", tab)
            assert r.status_code in (400, 403), (route, name)
            assert "error" in r.json()
        assert _api(client, "POST", f"/api/solve?name={name}", tab, content=_example_text()).status_code in (400, 403)
    assert sorted(p.name for p in outside.iterdir()) == ["m.toml"]
    saved = _api(client, "POST", "/api/save?name=sub.toml", tab)
    assert saved.status_code == 200 and (tmp_path / "sub.toml").read_text(encoding="utf-8") == _example_text()


def test_body_size_capped(tmp_path):
    app = create_app(ServeOptions(example="v6-diesel-sae", workdir=tmp_path, token=TOKEN, port=PORT, 
                                  max_body_bytes=1000))
    client = TestClient(app, base_url=BASE)
    r = client.post(f"/api/solve?name=a.toml&token={TOKEN}", content=_example_text())
    assert len(_example_text().encode()) > 1000 and r.status_code == 413
    assert client.post(f"/api/solve?name=a.toml&token={TOKEN}", content="x = 1\n").status_code == 400


def test_bad_value_reader_message_and_server_stays_up(served, tmp_path):
    client, _, tab = served
    good = _api(client, "POST", "/api/edit", tab, json={"name": "mount1.rates.compression", "value": "2e5"})
    assert good.status_code == 200
    before = _api(client, "GET", "/api/model", tab).text
    for typed in ("abc", "-5", "1e400", "[1, 2]", "", "2e5 # x\n[x]"):
        r = _api(client, "POST", "/api/edit", tab, json={"name": "mount1.rates.compression", "value": typed})
        assert r.status_code == 400 and r.json()["field"] == "mount1.rates.compression", typed
        assert "\n" not in r.json()["error"]
    # the reader's own message for the same file: the saved text with that value, read by engsim solve
    r = _api(client, "POST", "/api/edit", tab, json={"name": "mount1.rates.compression", "value": "abc"})
    bad = re.sub(r"^(rates = \[)[^,]+", r'\1"abc"', before, count=1, flags=re.M)
    (tmp_path / "v6-diesel-sae.toml").write_text(bad, encoding="utf-8")
    run = subprocess.run([sys.executable, "-m", "engsim", "solve", "v6-diesel-sae.toml"], cwd=tmp_path,
                         capture_output=True, text=True)
    assert run.returncode == 2
    message = run.stderr.strip().removeprefix("error: ")
    assert r.json()["error"] == message.replace("v6-diesel-sae.toml", str(tmp_path / "v6-diesel-sae.toml"), 1)
    assert _api(client, "GET", "/api/model", tab).text == before  # the model never changed
    for junk in (b"\xff\xfe", b"{", b"[]", b'{"name": 5, "value": 1}'):
        assert _api(client, "POST", "/api/edit", tab, content=junk).status_code == 400
    assert _api(client, "POST", "/api/mount", tab, json={"action": "explode", "mount": "mount1"}).status_code == 400
    assert _api(client, "POST", "/api/edit", tab, json={"name": "nosuch.field", "value": "1"}).status_code == 400
    assert _api(client, "GET", "/api/model", tab).text == before


#: Two processes may sum in different orders (the BLAS's kernels and threads are chosen at run time, and the
#: command line pins them: engsim.util.blas), so the server's numbers and the command's agree to round-off: a few
#: ulp of the largest value of each array (seen: 1.3e-15 on a KE share of 7e-4 % in a row whose shares sum to
#: 100); 1e-12 of the array's largest magnitude is far above that and far below any printed digit.
SAME_RTOL = 1e-12


def _numbers(x):
    """The leaves of a nested list when they are all numbers (not bools), else None."""
    if isinstance(x, list):
        out = []
        for v in x:
            got = _numbers(v)
            if got is None:
                return None
            out += got
        return out
    return [x] if isinstance(x, (int, float)) and not isinstance(x, bool) else None


def _same_document(a, b, path="") -> None:
    """``a`` and ``b`` the same JSON document: the same keys, lists, strings, bools and integers exactly; the
    floating-point numbers of an array to SAME_RTOL of that array's largest magnitude."""
    na, nb = _numbers(a), _numbers(b)
    if na is not None and nb is not None and (isinstance(a, list) or isinstance(a, float) or isinstance(b, float)):
        assert len(na) == len(nb), path
        scale = max([abs(v) for v in na + nb] + [1e-300])
        for i, (x, y) in enumerate(zip(na, nb)):
            assert abs(x - y) <= SAME_RTOL * scale, (f"{path}[{i}]", x, y)
        return
    assert type(a) is type(b), path
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            _same_document(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _same_document(x, y, f"{path}[{i}]")
    else:
        assert a == b, (path, a, b)


def test_solve_equals_solve_json_of_the_saved_file(served, tmp_path):
    client, _, tab = served
    text = re.sub(r"^title\s*=.*$", "", _example_text(), count=1, flags=re.M)  # the title defaults to the file's
    r = client.post(f"/api/solve?name=mine.toml&token={TOKEN}", content=text)
    assert r.status_code == 200
    (tmp_path / "mine.toml").write_text(text, encoding="utf-8")
    run = subprocess.run([sys.executable, "-m", "engsim", "solve", "mine.toml", "--json"], cwd=tmp_path,
                         capture_output=True, text=True, check=True)
    _same_document(r.json(), json.loads(run.stdout))
    schema = json.loads((ROOT / "docs" / "schemas" / "solve.schema.json").read_text(encoding="utf-8"))
    Draft202012Validator(schema).validate(r.json())
    bad = client.post(f"/api/solve?name=mine.toml&token={TOKEN}", content=_with_rate(text, -1.0))
    assert bad.status_code == 400 and bad.json()["error"].startswith(str(tmp_path / "mine.toml") + ":")


def test_edit_undo_and_model_round_trip(served, tmp_path):
    client, _, tab = served
    start = _api(client, "GET", "/api/model", tab).text
    assert start == _example_text()
    names = {f["name"] for f in _api(client, "GET", "/api/fields", tab).json()["fields"]}
    assert {"mount1.rates.compression", "mount2.position.x", "engine.cg.z", "mount1.name"} <= names
    r = _api(client, "POST", "/api/edit", tab, json={"name": "mount1.rates.compression", "value": "3.1e5"})
    assert r.status_code == 200 and r.json()["ok"] is True
    expected = _frequencies(_with_rate(_example_text(), 3.1e5), tmp_path)
    np.testing.assert_allclose(r.json()["solution"]["frequencies_hz"], expected, rtol=SAME_RTOL)
    shown = [m["frequency_hz"] for m in r.json()["scene"]["modes"]]
    np.testing.assert_allclose(shown, expected, rtol=SAME_RTOL)
    model = _api(client, "GET", "/api/model", tab).text
    again = client.post(f"/api/solve?name=v6-diesel-sae.toml&token={TOKEN}", content=model).json()
    np.testing.assert_allclose(again["frequencies_hz"], expected, rtol=SAME_RTOL)
    back = _api(client, "POST", "/api/undo", tab)
    np.testing.assert_allclose(back.json()["solution"]["frequencies_hz"],
                               _frequencies(_example_text(), tmp_path), rtol=SAME_RTOL)
    assert _api(client, "GET", "/api/model", tab).text == start
    assert _api(client, "POST", "/api/save?name=saved.toml", tab).status_code == 200
    _api(client, "POST", "/api/edit", tab, json={"name": "mount1.rates.compression", "value": "1e5"})
    loaded = _api(client, "POST", "/api/load?name=saved.toml", tab)
    assert loaded.status_code == 200 and _api(client, "GET", "/api/model", tab).text == start


def test_tabs_are_kept_apart(served):
    client, _, tab = served
    other = client.get(f"/?token={TOKEN}").headers["x-engsim-tab"]
    assert other != tab
    _api(client, "POST", "/api/edit", tab, json={"name": "mount1.rates.compression", "value": "1e5"})
    assert _api(client, "GET", "/api/model", other).text == _example_text()
    assert _api(client, "GET", "/api/model", "nosuch").status_code == 404


def _doubled(text: str, mount: str) -> str:
    """The example's text with mount ``mount``'s rates, viscous and structural doubled."""
    blocks = re.split(r"(?=^\[\[mounts\]\])", text, flags=re.M)
    out = []
    for block in blocks:
        if re.search(rf'^name\s*=\s*"{mount}"', block, flags=re.M):
            for key in ("rates", "viscous", "structural"):
                block = re.sub(rf"^({key}\s*=\s*)\[([^\]]*)\]",
                               lambda m: m.group(1) + repr([2 * float(v) for v in m.group(2).split(",")]),
                               block, count=1, flags=re.M)
        out.append(block)
    return "".join(out)


def test_duplicate_add_remove_mount(served, tmp_path):
    client, _, tab = served
    dup = _api(client, "POST", "/api/mount", tab, json={"action": "duplicate", "mount": "mount2"})
    assert dup.status_code == 200
    mounts = _api(client, "GET", "/api/fields", tab).json()["mounts"]
    assert len(mounts) == 5 and mounts.count("mount2") == 1
    expected = _frequencies(_doubled(_example_text(), "mount2"), tmp_path)
    np.testing.assert_allclose(dup.json()["solution"]["frequencies_hz"], expected, rtol=CLOSED_RTOL)
    new = (set(mounts) - {"mount1", "mount2", "mount3", "mount4"}).pop()
    removed = _api(client, "POST", "/api/mount", tab, json={"action": "remove", "mount": new})
    np.testing.assert_allclose(removed.json()["solution"]["frequencies_hz"], _frequencies(_example_text(), tmp_path),
                               rtol=SAME_RTOL)
    added = _api(client, "POST", "/api/mount", tab, json={"action": "add", "mount": "mount2"})
    assert added.status_code == 200
    m2 = re.search(r'name = "mount2"\n(?:.*\n)*?position = (\[[^\]]*\]).*\nrates = (\[[^\]]*\])',
                   _example_text()).groups()
    extra = f'\n[[mounts]]\nname = "extra"\nposition = {m2[0]}\nrates = {m2[1]}\nangles_deg = [0.0, 0.0, 0.0]\n'
    np.testing.assert_allclose(added.json()["solution"]["frequencies_hz"],
                               _frequencies(_example_text() + extra, tmp_path), rtol=SAME_RTOL)
    undone = _api(client, "POST", "/api/undo", tab)  # back to the model without the added mount
    np.testing.assert_allclose(undone.json()["solution"]["frequencies_hz"], _frequencies(_example_text(), tmp_path),
                               rtol=SAME_RTOL)
    assert len(_api(client, "GET", "/api/fields", tab).json()["mounts"]) == 4


def test_scene_and_frf(served):
    client, _, tab = served
    scene = _api(client, "GET", "/api/scene", tab).json()
    system = engsim.read_input(example_path("v6-diesel-sae"))
    assert [m["name"] for m in scene["mounts"]] == [m.name for m in system.mounts]
    for m in scene["mounts"]:  # P, Q, R: orthonormal rows
        np.testing.assert_allclose(np.array(m["axes"]) @ np.array(m["axes"]).T, np.eye(3), atol=1e-12)
    assert len(scene["modes"]) == 6 and scene["up"] == [0.0, 0.0, -1.0] and scene["size"] > 0
    assert scene["bodies"][0]["wireframe"] or scene["bodies"][0]["box"]
    frf = _api(client, "GET", "/api/frf", tab).json()
    f = np.array(frf["frequencies_hz"])
    top = max(m["frequency_hz"] for m in scene["modes"])
    assert f[0] == 1.0 and f[-1] == pytest.approx(1.5 * top, rel=1e-12)
    assert len(frf["series"]) == 6 and all(len(s["values"]) == len(f) for s in frf["series"])


def _events(client, job) -> list:
    with client.stream("GET", f"/api/jobs/{job}/events?token={TOKEN}") as r:
        assert r.headers["content-type"].startswith("text/event-stream")
        return [json.loads(line[5:]) for line in r.iter_lines() if line.startswith("data:")]


def test_verify_job_streams_progress_and_passes_job_cap(tmp_path):
    app = create_app(ServeOptions(example="v6-diesel-sae", workdir=tmp_path, token=TOKEN, port=PORT, max_jobs=1))
    client = TestClient(app, base_url=BASE)
    tab = client.get(f"/?token={TOKEN}").headers["x-engsim-tab"]
    job = _api(client, "POST", "/api/jobs", tab, json={"kind": "verify"})
    assert job.status_code == 200
    assert _api(client, "POST", "/api/jobs", tab, json={"kind": "verify"}).status_code == 429
    assert _api(client, "POST", "/api/jobs", tab, json={"kind": "nosuch"}).status_code == 400
    events = _events(client, job.json()["id"])
    progress, final = events[:-1], events[-1]
    assert progress and all({"done", "total", "stage"} <= set(e) for e in progress)
    assert final["state"] == "passed", final
    result = client.get(final["result"] + f"?token={TOKEN}")
    assert result.status_code == 200 and json.loads(result.text)["passed"] is True
    assert "attachment" in result.headers["content-disposition"]


def _serve(tmp_path, *extra):
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "engsim", "serve", "--example", "v6-diesel-sae", "--port", "0",
                             "--no-browser", "--workdir", str(tmp_path), *extra], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    return proc, proc.stdout.readline()


def test_cli_first_line_token_host_on_loopback(tmp_path):
    import httpx
    proc, line = _serve(tmp_path)
    try:
        m = FIRST_LINE.fullmatch(line.strip())
        assert m, line
        port, token = m.groups()
        base = f"http://127.0.0.1:{port}"
        for _ in range(100):  # the socket listens before the line is printed; the app answers right after
            try:
                page = httpx.get(f"{base}/?token={token}", timeout=5)
                break
            except httpx.ConnectError:
                time.sleep(0.05)
        assert page.status_code == 200 and token in page.text
        assert httpx.get(f"{base}/").status_code == 403
        assert httpx.get(f"{base}/?token={token}", headers={"Host": f"evil.example:{port}"}).status_code == 403
        tab = page.headers["x-engsim-tab"]
        r = httpx.post(f"{base}/api/edit?tab={tab}&token={token}", json={"name": "engine.cg.z", "value": "x"})
        assert r.status_code == 400 and r.json()["field"] == "engine.cg.z"
        assert httpx.get(f"{base}/api/model?tab={tab}&token={token}").status_code == 200
        again, second = _serve(tmp_path)
        again.terminate()
        again.wait(10)
        assert FIRST_LINE.fullmatch(second.strip()).group(2) != token  # a new token at every start
    finally:
        proc.terminate()
        proc.wait(10)


def test_cli_bad_input_exits_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(_with_rate(_example_text(), -1.0), encoding="utf-8")
    run = subprocess.run([sys.executable, "-m", "engsim", "serve", str(bad), "--no-browser", "--port", "0"],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 2 and run.stdout == ""
    assert run.stderr.startswith(f"error: {bad}:") and "Traceback" not in run.stderr


class _Loopback:
    """A real uvicorn server of ``app`` on a free loopback port, in a thread."""

    def __init__(self, make_app):
        import socket

        import uvicorn
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]  # the app's Host check names the port: bound first
        self.app = make_app(self.port)
        self.server = uvicorn.Server(uvicorn.Config(self.app, log_level="warning", lifespan="off"))
        self.thread = threading.Thread(target=self.server.run, kwargs={"sockets": [self.sock]}, daemon=True)

    def __enter__(self):
        self.thread.start()
        while not self.server.started:
            time.sleep(0.01)
        return self

    def __exit__(self, *exc):
        self.server.should_exit = True
        self.thread.join(10)
        self.sock.close()


def _clients(tmp_path, seconds: float, n: int = 50):
    """``n`` concurrent HTTP clients, each on its own tab, editing mount1's rate and solving for ``seconds``;
    every answer checked against engsim.solve of the test's own text of that rate."""
    import httpx
    rates = [150.0 + 20.0 * k for k in range(6)]  # N/mm, the file's units
    expected = {r: _frequencies(_with_rate(_example_text(), r), tmp_path, f"r{i}.toml") for i, r in enumerate(rates)}
    probe = _Loopback(lambda port: create_app(ServeOptions(example="v6-diesel-sae", workdir=tmp_path, token=TOKEN,
                                                             port=port)))
    wrong, answers, errors = [], [0], []

    def client(k):
        try:
            with httpx.Client(base_url=f"http://127.0.0.1:{probe.port}", timeout=60) as c:
                tab = c.get(f"/?token={TOKEN}").headers["x-engsim-tab"]
                end, i = time.monotonic() + seconds, k
                while time.monotonic() < end:
                    rate = rates[i % len(rates)]
                    i += 1
                    if i % 2:
                        r = c.post(f"/api/edit?tab={tab}&token={TOKEN}",
                                   json={"name": "mount1.rates.compression", "value": repr(rate)})
                    else:
                        r = c.post(f"/api/solve?name=c{k}.toml&token={TOKEN}",
                                   content=_with_rate(_example_text(), rate))
                    got = r.json()["solution"]["frequencies_hz"] if i % 2 else r.json()["frequencies_hz"]
                    if not np.allclose(got, expected[rate], rtol=SAME_RTOL, atol=0):
                        wrong.append((k, rate, got))
                    answers[0] += 1
        except Exception as exc:  # noqa: BLE001 - any failure of a client is the test's failure
            errors.append(repr(exc))

    with probe:
        threads = [threading.Thread(target=client, args=(k,)) for k in range(n)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(seconds + 120)
    assert not errors and not wrong and answers[0] >= n


def test_concurrent_clients_every_answer_right(tmp_path):
    _clients(tmp_path, seconds=1.0, n=12)  # the quick run: a dozen clients; 50 in the slow ones


@pytest.mark.slow
def test_50_concurrent_clients_3_s(tmp_path):
    _clients(tmp_path, seconds=3.0)


@pytest.mark.slow
def test_50_concurrent_clients_20_s(tmp_path):
    _clients(tmp_path, seconds=20.0)


def test_legacy_start_model_served_as_its_toml_form(tmp_path):
    app = create_app(ServeOptions(example="v6-diesel", workdir=tmp_path, token=TOKEN, port=PORT))
    client = TestClient(app, base_url=BASE)
    tab = client.get(f"/?token={TOKEN}").headers["x-engsim-tab"]
    text = _api(client, "GET", "/api/model", tab).text
    legacy = engsim.solve(engsim.read_input(example_path("v6-diesel"))).frequencies_hz
    np.testing.assert_allclose(_frequencies(text, tmp_path), legacy, rtol=SAME_RTOL)


@pytest.mark.slow
def test_optimize_and_report_jobs(tmp_path):
    (tmp_path / "design.toml").write_text(example_path("v6-diesel", "design").read_text(encoding="utf-8"),
                                          encoding="utf-8")
    app = create_app(ServeOptions(example="v6-diesel", workdir=tmp_path, token=TOKEN, port=PORT))
    client = TestClient(app, base_url=BASE)
    tab = client.get(f"/?token={TOKEN}").headers["x-engsim-tab"]
    assert _api(client, "POST", "/api/jobs", tab, json={"kind": "optimize"}).status_code == 400
    assert _api(client, "POST", "/api/jobs", tab, json={"kind": "optimize", "design": "../d.toml"}).status_code == 403
    job = _api(client, "POST", "/api/jobs", tab, json={"kind": "optimize", "design": "design.toml"}).json()["id"]
    final = _events(client, job)[-1]
    assert final["state"] == "done", final
    optimized = client.get(final["result"] + f"?token={TOKEN}").text
    (tmp_path / "optimized.toml").write_text(optimized, encoding="utf-8")
    assert len(engsim.solve(engsim.read_input(tmp_path / "optimized.toml")).frequencies_hz) == 6
    job = _api(client, "POST", "/api/jobs", tab, json={"kind": "report"}).json()["id"]
    final = _events(client, job)[-1]
    assert final["state"] == "done", final
    page = client.get(final["result"] + f"?token={TOKEN}")
    assert page.headers["content-type"].startswith("text/html") and page.text.lstrip().startswith("<!DOCTYPE html>")


@pytest.mark.parametrize("example", ["v6-diesel-sae", "v6-diesel-cradle"])
def test_field_names_are_the_vocabulary_s(tmp_path, example):
    """Every field of a quantity the parameter vocabulary names resolves there to exactly one scalar, and every
    mount and body of the model has its position or C.G. fields."""
    from engsim.model.arrays import Layout
    from engsim.parameters.vocabulary import resolve
    app = create_app(ServeOptions(example=example, workdir=tmp_path, token=TOKEN, port=PORT))
    client = TestClient(app, base_url=BASE)
    tab = client.get(f"/?token={TOKEN}").headers["x-engsim-tab"]
    fields = _api(client, "GET", "/api/fields", tab).json()
    system = engsim.read_input(example_path(example))
    layout = Layout.of(system)
    vocabulary = {"mass", "cg", "inertia", "position", "rates", "angles_deg", "viscous", "structural"}
    named = [f["name"] for f in fields["fields"] if f["item"] and f["name"].split(".")[1] in vocabulary]
    assert named and all(len(resolve(n, layout)) == 1 for n in named)
    assert fields["mounts"] == [m.name for m in system.mounts]
    assert fields["bodies"] == list(system.body_names)
    names = {f["name"] for f in fields["fields"]}
    assert all(f"{m.name}.position.{a}" in names for m in system.mounts for a in "xyz")
    assert all(f"{b}.cg.{a}" in names for b in system.body_names for a in "xyz")


def _served_model(tmp_path, **options):
    app = create_app(ServeOptions(workdir=tmp_path, token=TOKEN, port=PORT, **options))
    client = TestClient(app, base_url=BASE)
    page = client.get(f"/?token={TOKEN}")
    assert page.status_code == 200
    return client, page.headers["x-engsim-tab"]


#: The vehicle's mode shapes in two processes: its wheel-hop modes come in near-repeated left-right pairs, whose
#: shapes amplify the processes' round-off by about the inverse of the pair's relative gap (seen: 1.8e-12 on the
#: largest-entry-normalized shapes with numpy 1.24); 1e-9 is far above that and far below any printed digit.
SHAPE_ATOL = 1e-9


def test_the_engine_in_the_vehicle_is_served_with_per_body_shapes(tmp_path):
    """Bodies with fewer than six DOF: the scene's shapes are six numbers per body, the held ones 0 and the free
    ones the solve JSON's (of the file, in a subprocess) in the largest-entry normalization; editing ``dofs``
    solves the new model (its text edited here by a regex, solved by engsim.solve)."""
    client, tab = _served_model(tmp_path, example="v6-diesel-vehicle")
    text = _api(client, "GET", "/api/model", tab).text
    scene = _api(client, "GET", "/api/scene", tab).json()
    (tmp_path / "car.toml").write_text(text, encoding="utf-8")
    run = subprocess.run([sys.executable, "-m", "engsim", "solve", "car.toml", "--json"], cwd=tmp_path,
                         capture_output=True, text=True, check=True)
    ref = json.loads(run.stdout)
    names = [b["name"] for b in scene["bodies"]]
    coordinates = [f"{b}.{d}" for b in names for d in ("X", "Y", "Z", "THETAX", "THETAY", "THETAZ")]
    free = [coordinates.index(d) for d in ref["dof_names"]]
    held = sorted(set(range(len(coordinates))) - set(free))
    assert len(free) == 13 and len(scene["modes"]) == 13
    vectors = np.array(ref["mode_shapes"], float).T  # the JSON holds one row per mode: (13 DOF, 13 modes)
    for j, mode in enumerate(scene["modes"]):
        shape = np.array(mode["shape"], float)
        assert shape.shape == (len(names), 6)
        flat = shape.reshape(-1)
        assert np.all(flat[held] == 0.0)
        v = vectors[:, j] / vectors[np.argmax(np.abs(vectors[:, j])), j]  # largest entry 1, as the scene's
        np.testing.assert_allclose(flat[free], v, rtol=0, atol=SHAPE_ATOL)
    np.testing.assert_allclose([m["frequency_hz"] for m in scene["modes"]], ref["frequencies_hz"], rtol=SAME_RTOL)
    assert scene["tra"] is not None and scene["elastic"] is not None  # the engine itself has six DOF
    assert _api(client, "GET", "/api/frf", tab).status_code == 200
    r = _api(client, "POST", "/api/edit", tab, json={"name": "body.dofs", "value": "Z, THETAX"})
    assert r.status_code == 200, r.text
    edited, n = re.subn(r'^dofs\s*=\s*\["Z", "THETAX", "THETAY"\].*$', 'dofs = ["Z", "THETAX"]', text, count=1,
                        flags=re.M)
    assert n == 1
    expected = _frequencies(edited, tmp_path, "edited.toml")
    assert len(expected) == 12
    np.testing.assert_allclose(r.json()["solution"]["frequencies_hz"], expected, rtol=SAME_RTOL)
    np.testing.assert_allclose([m["frequency_hz"] for m in r.json()["scene"]["modes"]], expected, rtol=SAME_RTOL)


def test_an_engine_with_fewer_than_six_dof_has_no_axes_in_the_scene(tmp_path):
    block = ROOT / "tests" / "data" / "reduced_block.toml"
    (tmp_path / "block.toml").write_text(block.read_text(encoding="utf-8"), encoding="utf-8")
    client, tab = _served_model(tmp_path, input=str(tmp_path / "block.toml"))
    scene = _api(client, "GET", "/api/scene", tab).json()
    assert scene["tra"] is None and scene["elastic"] is None
    expected = engsim.solve(engsim.read_input(block)).frequencies_hz
    assert len(scene["modes"]) == 3
    np.testing.assert_allclose([m["frequency_hz"] for m in scene["modes"]], expected, rtol=SAME_RTOL)
    for mode in scene["modes"]:
        shape = np.array(mode["shape"], float)
        assert shape.shape == (1, 6) and np.all(shape[0, [0, 1, 5]] == 0.0)

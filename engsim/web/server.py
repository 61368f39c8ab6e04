"""The Starlette app of ``engsim serve``: the page, its static files and the HTTP API over
:class:`engsim.web.session.Sessions`, behind the safety checks (token, Host, Origin of writes, body size).

The API (JSON unless said; every request carries the token as ``?token=`` or ``Authorization: Bearer``):
``GET /`` (the page), ``GET /static/PATH``, ``GET /api/model`` (TOML text), ``POST /api/solve?name=``,
``GET /api/fields``, ``POST /api/edit``, ``POST /api/mount``, ``POST /api/undo``, ``POST /api/save``,
``POST /api/load``, ``GET /api/scene``, ``GET /api/frf``, ``POST /api/jobs``, ``GET /api/jobs/JOB/events``
(server-sent events), ``GET /api/jobs/JOB/result``.  A bad request is 400 ``{"error", "field"}``.
"""

from __future__ import annotations

import asyncio
import hmac
import json
import secrets
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlsplit

from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.requests import Request
from starlette.responses import FileResponse, HTMLResponse, JSONResponse, PlainTextResponse, Response, StreamingResponse
from starlette.routing import Route

from engsim.errors import EngsimError, InputError
from engsim.web import document
from engsim.web.session import Sessions, TooManyJobs, frf_curve, read_model, scene, solve_json

__all__ = ["ServeOptions", "create_app", "STATIC", "MAX_BODY_BYTES", "MAX_JOBS"]

#: the page's files (index.html, app.js, ...)
STATIC = Path(__file__).resolve().parent / "static"
#: the largest request body accepted (bytes): a model of many thousand mounts
MAX_BODY_BYTES = 8 * 1024 * 1024
#: background jobs running at once
MAX_JOBS = 2
_LOOPBACK = ("127.0.0.1", "localhost")


@dataclass(frozen=True)
class ServeOptions:
    """What :func:`create_app` serves.

    Parameters
    ----------
    input : str or Path or None
        The start model's file (TOML or legacy), or None with ``example``.
    example : str or None
        A bundled example's name (engsim.examples), when no ``input``.
    host, port : str, int
        The address served (the Host header must name it, or 127.0.0.1/localhost at that port).
    workdir : str or Path or None
        The working folder (files are read and written inside it only); None: the input's folder, else
        the current folder.
    token : str or None
        The token every request carries; None: a new random one.
    max_jobs : int
        Background jobs running at once (more: 429).
    max_body_bytes : int
        The largest request body (more: 413).
    """

    input: str | Path | None = None
    example: str | None = None
    host: str = "127.0.0.1"
    port: int = 8765
    workdir: str | Path | None = None
    token: str | None = None
    max_jobs: int = MAX_JOBS
    max_body_bytes: int = MAX_BODY_BYTES


class _Refused(Exception):
    def __init__(self, status: int, message: str, field=None):
        super().__init__(message)
        self.status, self.message, self.field = status, message, field


def _start(options: ServeOptions) -> tuple:
    """``(TOML text, file name, wireframe, working folder, file)`` of the start model."""
    from engsim.examples import example_path
    from engsim.io import read_geoeng
    from engsim.io.toml_input import format_toml
    from engsim.io.validate import read_input_text
    from engsim.workflows.inputs import read_input
    geometry = None
    if options.input is not None:
        path = Path(options.input)
        folder = path.resolve().parent
    else:
        path = example_path(options.example or "v6-diesel")
        folder = Path.cwd()
        try:
            geometry = read_geoeng(example_path(options.example or "v6-diesel", "geometry"))
        except (EngsimError, OSError):
            geometry = None
    system = read_input(path)  # bad input stops the command before a server starts
    if path.suffix.lower() == ".toml":
        text, name = read_input_text(path, utf8=True), path.name
    else:  # a legacy file: its TOML form
        text, name = format_toml(system), (options.example or path.stem) + ".toml"
    workdir = Path(options.workdir).resolve() if options.workdir is not None else folder
    if not workdir.is_dir():
        raise InputError(f"{workdir}: the working folder is no folder; give an existing one")
    return text, name, geometry, workdir, path.resolve()


def create_app(options: ServeOptions) -> Starlette:
    """The Starlette app serving ``options``'s model (its token: ``app.state.token``; the tabs and jobs:
    ``app.state.sessions``).

    Raises
    ------
    InputError
        For a bad start model or working folder (before anything is served).
    """
    text, name, geometry, workdir, path = _start(options)
    # a file is read where it is (its relative table paths resolve there); an example as if in the working
    # folder (its messages name the file the page saves), unless it has tables beside it
    own = path.suffix.lower() == ".toml" and (options.input is not None or any(path.parent.glob("*.csv")))
    sessions = Sessions(workdir, text, name, geometry, max_jobs=options.max_jobs, start_path=path if own else None)
    token = options.token or secrets.token_urlsafe(24)
    hosts = {f"[{h}]:{options.port}" if ":" in h else f"{h}:{options.port}" for h in _LOOPBACK + (options.host,)}
    api = _Api(sessions, token, hosts, options)
    routes = [Route("/", api.page), Route("/static/{path:path}", api.static),
              Route("/api/model", api.model), Route("/api/solve", api.solve, methods=["POST"]),
              Route("/api/fields", api.fields), Route("/api/edit", api.edit, methods=["POST"]),
              Route("/api/mount", api.mount, methods=["POST"]), Route("/api/undo", api.undo, methods=["POST"]),
              Route("/api/save", api.save, methods=["POST"]), Route("/api/load", api.load, methods=["POST"]),
              Route("/api/scene", api.scene), Route("/api/frf", api.frf),
              Route("/api/jobs", api.start_job, methods=["POST"]),
              Route("/api/jobs/{job}/events", api.events), Route("/api/jobs/{job}/result", api.result)]
    app = Starlette(routes=routes)
    app.state.token, app.state.sessions, app.state.options = token, sessions, options
    return app


def _error(status: int, message: str, field=None) -> JSONResponse:
    return JSONResponse({"error": " ".join(str(message).split()), "field": field}, status_code=status)


def _guarded(handler):
    """The checks of every request, then the handler; any refusal or bad input is a JSON error."""
    async def run(self, request: Request):
        try:
            self.check(request)
            return await handler(self, request)
        except _Refused as exc:
            return _error(exc.status, exc.message, exc.field)
        except TooManyJobs as exc:
            return _error(429, str(exc))
        except PermissionError as exc:
            return _error(403, str(exc))
        except InputError as exc:
            return _error(400, str(exc), exc.field if isinstance(exc.field, str) else None)
        except (EngsimError, OSError, ValueError, TypeError) as exc:
            return _error(400, str(exc) or type(exc).__name__)
        except Exception as exc:  # noqa: BLE001 - a request never stops the server; say what went wrong
            return _error(500, f"{request.url.path} could not be completed: {type(exc).__name__}: {exc}")
    run.__doc__ = handler.__doc__
    return run


class _Api:
    """The routes' handlers (each behind :func:`_guarded`)."""

    def __init__(self, sessions: Sessions, token: str, hosts: set, options: ServeOptions):
        self.sessions, self.token, self.hosts, self.options = sessions, token, hosts, options

    def check(self, request: Request):
        host = request.headers.get("host", "")
        if host not in self.hosts:
            raise _Refused(403, f"Host {host!r} is not this server's (DNS rebinding guard): use "
                                f"http://127.0.0.1:{self.options.port}/")
        given = request.query_params.get("token")
        auth = request.headers.get("authorization", "")
        if given is None and auth.lower().startswith("bearer "):
            given = auth[7:].strip()
        if not given or not hmac.compare_digest(given.encode(), self.token.encode()):
            raise _Refused(403, "missing or wrong token: open the address engsim serve printed")
        origin = request.headers.get("origin")
        if request.method not in ("GET", "HEAD") and origin is not None:
            parts = urlsplit(origin)
            if parts.netloc not in self.hosts or parts.scheme != "http":
                raise _Refused(403, f"cross-origin write from {origin!r} refused")
        size = request.headers.get("content-length")
        if size is not None and (not size.isdigit() or int(size) > self.options.max_body_bytes):
            raise _Refused(413, f"request body over {self.options.max_body_bytes} bytes")

    async def body(self, request: Request) -> bytes:
        chunks, total = [], 0
        async for chunk in request.stream():
            total += len(chunk)
            if total > self.options.max_body_bytes:
                raise _Refused(413, f"request body over {self.options.max_body_bytes} bytes")
            chunks.append(chunk)
        return b"".join(chunks)

    async def json_body(self, request: Request) -> dict:
        try:
            doc = json.loads((await self.body(request)).decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise _Refused(400, f"the request body is no JSON object: {exc}") from None
        if not isinstance(doc, dict):
            raise _Refused(400, "the request body is no JSON object")
        return doc

    def tab(self, request: Request):
        tab_id = request.query_params.get("tab")
        try:
            return self.sessions.tab(tab_id)
        except KeyError:
            raise _Refused(404, f"no tab {tab_id!r}: open the page again for a new one", "tab") from None

    @_guarded
    async def page(self, request: Request):
        """The page, its template's ``{{TOKEN}}`` and ``{{TAB}}`` filled in (a new tab unless ``tab`` names one;
        its id also in the ``X-Engsim-Tab`` header, for scripts)."""
        tab_id = request.query_params.get("tab")
        tab = self.tab(request) if tab_id else self.sessions.new_tab()
        index = STATIC / "index.html"
        if index.is_file():
            html = index.read_text(encoding="utf-8")
        else:  # the page's files are not installed: the API alone
            html = ("<!doctype html><html><head><meta charset='utf-8'><title>engsim serve</title></head><body>"
                    "<p>engsim serve: the page's files are not installed; the API answers at /api/model?tab={{TAB}}"
                    "</p></body></html>")
        html = html.replace("{{TOKEN}}", self.token).replace("{{TAB}}", tab.id)
        return HTMLResponse(html, headers={"Cache-Control": "no-store", "Referrer-Policy": "no-referrer",
                                           "X-Engsim-Tab": tab.id})

    @_guarded
    async def static(self, request: Request):
        """A file of the page (inside the static folder only)."""
        root = STATIC.resolve()
        path = (root / request.path_params["path"]).resolve()
        if not path.is_relative_to(root) or not path.is_file():
            raise _Refused(404, "no such file")
        return FileResponse(path)

    @_guarded
    async def model(self, request: Request):
        """The tab's model as TOML text."""
        tab = self.tab(request)
        with tab.lock:
            text = tab.text
        return PlainTextResponse(text, media_type="text/plain; charset=utf-8")

    @_guarded
    async def solve(self, request: Request):
        """``engsim solve --json``'s object for the body read as the working folder's file ``name``."""
        name = request.query_params.get("name", "input.toml")
        path = self.sessions.inside(name)
        raw = await self.body(request)
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError:
            raise InputError(f"{name}: not UTF-8 text; save the file as UTF-8", path=name) from None

        def work():
            return solve_json(read_model(text, path))[0]
        return Response(await run_in_threadpool(work), media_type="application/json")

    @_guarded
    async def fields(self, request: Request):
        """Every editable field of the tab's model, its bodies and mounts."""
        tab = self.tab(request)
        with tab.lock:
            doc, name = document.loads(tab.text), tab.name
        return JSONResponse({"file": name, "fields": [f.to_dict() for f in document.fields(doc)],
                             "bodies": [n for n, _ in document.body_tables(doc)],
                             "mounts": document.mount_names(doc)})

    @_guarded
    async def edit(self, request: Request):
        """One field set to the typed value."""
        tab, doc = self.tab(request), await self.json_body(request)
        name, value = doc.get("name"), doc.get("value")
        if not isinstance(name, str) or not isinstance(value, str):
            raise _Refused(400, 'give {"name": FIELD, "value": TEXT} (the value as typed, a string)', name
                           if isinstance(name, str) else None)
        try:
            return JSONResponse(await run_in_threadpool(tab.edit, name, value))
        except InputError as exc:
            return _error(400, str(exc), name)

    @_guarded
    async def mount(self, request: Request):
        """A mount added, removed or duplicated."""
        tab, doc = self.tab(request), await self.json_body(request)
        return JSONResponse(await run_in_threadpool(tab.mount, str(doc.get("action")), str(doc.get("mount"))))

    @_guarded
    async def undo(self, request: Request):
        """The model before the last change."""
        return JSONResponse(await run_in_threadpool(self.tab(request).back))

    @_guarded
    async def save(self, request: Request):
        """The tab's model written to ``name`` in the working folder."""
        tab = self.tab(request)
        path = await run_in_threadpool(self.sessions.save, tab, request.query_params.get("name", ""))
        return JSONResponse({"ok": True, "saved": path.relative_to(self.sessions.workdir).as_posix()})

    @_guarded
    async def load(self, request: Request):
        """The working folder's file ``name`` read into the tab."""
        tab = self.tab(request)
        return JSONResponse(await run_in_threadpool(self.sessions.load, tab, request.query_params.get("name", "")))

    @_guarded
    async def scene(self, request: Request):
        """The 3D scene of the tab's model."""
        tab = self.tab(request)

        with tab.lock:
            text, path = tab.text, tab.path

        def work():
            system = read_model(text, path)
            return scene(system, solve_json(system)[1], tab.geometry)
        return JSONResponse(await run_in_threadpool(work))

    @_guarded
    async def frf(self, request: Request):
        """The forced-response curve of the tab's model."""
        tab = self.tab(request)

        with tab.lock:
            text, path = tab.text, tab.path

        def work():
            system = read_model(text, path)
            return frf_curve(system, solve_json(system)[1])
        return JSONResponse(await run_in_threadpool(work))

    @_guarded
    async def start_job(self, request: Request):
        """A background job (verify, optimize with a design file, report) on the tab's model."""
        tab, doc = self.tab(request), await self.json_body(request)
        design = doc.get("design")
        job = await run_in_threadpool(self.sessions.start_job, tab, str(doc.get("kind")),
                                      design if isinstance(design, str) else None)
        return JSONResponse({"id": job.id})

    def job(self, request: Request):
        try:
            return self.sessions.job(request.path_params["job"])
        except KeyError:
            raise _Refused(404, "no such job", "job") from None

    @_guarded
    async def events(self, request: Request):
        """The job's progress as server-sent events, then its end."""
        job = self.job(request)

        async def stream():
            seen, ended = 0, False
            while not ended:
                new, ended = await run_in_threadpool(self.sessions.wait, job, seen, 1.0)
                seen += len(new)
                for event in new:
                    yield f"data: {json.dumps(event)}\n\n"
                if not new and not ended:
                    yield ": waiting\n\n"
                    await asyncio.sleep(0)
            yield f"data: {json.dumps(job.final())}\n\n"
        return StreamingResponse(stream(), media_type="text/event-stream", headers={"Cache-Control": "no-store"})

    @_guarded
    async def result(self, request: Request):
        """The job's output as a download (404 before the job ended)."""
        job = self.job(request)
        if job.state is None:
            raise _Refused(404, "the job is still running")
        return Response(job.result, media_type=job.media_type,
                        headers={"Content-Disposition": f'attachment; filename="{job.filename}"'})

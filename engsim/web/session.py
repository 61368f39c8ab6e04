"""The server's state: the tabs (each a model as TOML text, its file name and undo stack), reading and
solving a model as ``engsim solve --json`` does, the 3D scene and forced-response curve of a model, and the
background jobs (verify, optimize, report) with their progress events.

Every change of a tab is read by the file reader first: a tab only ever holds a model the reader accepts.
Each tab has its own lock; two tabs never share a model.
"""

from __future__ import annotations

import json
import secrets
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from engsim.errors import EngsimError, InputError
from engsim.web import document

__all__ = ["Tab", "Sessions", "Job", "read_model", "solve_object", "solve_json", "scene", "frf_curve",
           "JOB_KINDS", "UNDO_DEPTH", "TooManyJobs"]

#: the kinds of background job
JOB_KINDS = ("verify", "optimize", "report")
#: the changes a tab can undo
UNDO_DEPTH = 200
#: points of the forced-response curve
FRF_POINTS = 400


class TooManyJobs(EngsimError):
    """As many jobs run as the server allows."""


def read_model(text: str, path):
    """The checked :class:`~engsim.model.system.EngineSystem` of TOML ``text`` as if read from ``path``
    (the reader's and :func:`engsim.workflows.inputs.check_system`'s checks, located in that file).

    Raises
    ------
    InputError
        The reader's one-line message.
    """
    from engsim.io.toml_input import parse_toml
    from engsim.workflows.inputs import check_system
    return parse_toml(text, path=str(path), check=check_system)


def solve_object(system) -> tuple:
    """``(object, Solution)``: ``engsim solve --json``'s object of ``system`` -- :func:`engsim.report.text.to_dict`
    (largest-DOF normalization, full kinetic-energy mass) with ``modal_participation`` -- and the solution."""
    from engsim.analysis.solution import solve
    from engsim.report.text import participation_to_dict, to_dict
    sol = solve(system)
    report = to_dict(sol, normalization="largest", ke_mass="full")
    report["modal_participation"] = participation_to_dict(sol)
    return report, sol


def solve_json(system) -> tuple:
    """``(JSON text, Solution)`` of :func:`solve_object` (refused, as ``solve`` refuses it, when a number
    is not finite).

    Raises
    ------
    InputError
        For a result that is not a finite number.
    """
    report, sol = solve_object(system)
    try:
        return json.dumps(report, allow_nan=False), sol
    except ValueError:
        raise InputError("a result is not a finite number: the model is beyond what double precision resolves "
                         "(ranges: engsim.io.limits); check the input's magnitudes") from None


def _box(system, body) -> dict:
    pts = np.array([m.position for m in system.mounts if body.name in m.between])
    cg = np.asarray(body.cg_array, float)
    half = np.maximum(np.abs(pts - cg).max(axis=0), 0.05) if len(pts) else np.full(3, 0.1)
    return {"center": cg.tolist(), "half": half.tolist()}


def scene(system, sol, geometry=None) -> dict:
    """The page's 3D scene of a solved model (SI, reference axes): bodies (C.G., box or the engine's
    GEOENG wireframe), mounts (position, P/Q/R axes as rows, carried body and base), the elastic axes
    and torque roll axis of the engine (None when the engine has fewer than six DOF), each mode's frequency
    and shape (six numbers per body, a held DOF's 0, largest DOF = 1), the model's ``up`` and a size ``L`` (the largest extent of the mounts and C.G.s)."""
    bodies = []
    for i, body in enumerate(system.all_bodies):
        cg = np.asarray(body.cg_array, float)
        wire = None
        if i == 0 and geometry is not None:
            p = np.asarray(geometry.points, float) + cg
            wire = [[p[a].tolist(), p[b].tolist()] for a, b in np.asarray(geometry.segments, int)]
        bodies.append({"name": body.name, "cg": cg.tolist(), "box": None if wire else _box(system, body),
                       "wireframe": wire})
    mounts = [{"name": m.name, "position": np.asarray(m.position, float).tolist(),
               "axes": np.asarray(m.rotation, float).T.tolist(), "base": m.between[0], "body": m.between[1]}
              for m in system.mounts]
    engine_cg = np.asarray(system.body.cg_array, float)
    n = len(system.all_bodies)
    shapes = system.expand(sol.shapes("largest").T).reshape(-1, n, 6)  # per-body 6-vectors, held DOF 0
    modes = [{"frequency_hz": float(f), "shape": shapes[j].tolist()} for j, f in enumerate(sol.frequencies_hz)]
    pts = np.array([m["position"] for m in mounts] + [b["cg"] for b in bodies])
    size = float(np.ptp(pts, axis=0).max()) if len(pts) > 1 else 1.0
    finite = sol.engine_reduced_reason is None and bool(np.all(np.isfinite(sol.elastic.point))
                                                        and np.all(np.isfinite(sol.torque_axis)))
    return {"bodies": bodies, "mounts": mounts,
            "elastic": {"point": (engine_cg + sol.elastic.point).tolist(), "axes": sol.elastic.axes.tolist()}
            if finite else None,
            "tra": {"point": engine_cg.tolist(), "direction": np.asarray(sol.torque_axis, float).tolist()}
            if finite else None,
            "modes": modes, "size": size if size > 0 else 1.0, "up": np.asarray(system.up, float).tolist()}


def frf_curve(system, sol) -> dict:
    """The engine C.G.'s response to a unit torque about the crank axis (as ``engsim frf``'s default
    ``--excite torque:crank``), magnitude of each rotation and translation, over 1 Hz to 1.5 times the
    highest natural frequency."""
    from engsim.analysis import frf
    exc = frf.parse_excitation("torque:crank", system)
    top = max(1.5 * float(np.max(sol.frequencies_hz)), 2.0)
    freqs = np.linspace(1.0, top, FRF_POINTS)
    resp = frf.frequency_response(system, exc, freqs)
    cg = np.abs(resp.body_displacement(0))
    labels = [f"{d} ({u})" for d, u in zip(("X", "Y", "Z", "RX", "RY", "RZ"), ("m/(N*m)",) * 3 + ("rad/(N*m)",) * 3)]
    return {"frequencies_hz": freqs.tolist(),
            "series": [{"label": lab, "values": cg[:, k].tolist()} for k, lab in enumerate(labels)]}


@dataclass
class Tab:
    """One tab: its ``id``, file ``name`` (in the working folder), model ``text``, undo stack, the GEOENG
    wireframe of its engine (an example's), and its lock."""

    id: str
    name: str
    text: str
    path: Path
    geometry: object = None
    undo: list = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def change(self, text: str) -> dict:
        """Set the model to ``text`` when the reader accepts it; the solved answer (``ok``, ``solution``,
        ``scene``).

        Raises
        ------
        InputError
            The reader's message; the tab is unchanged.
        """
        with self.lock:
            answer = answer_of(text, self.path, self.geometry)
            if text != self.text:
                self.undo = (self.undo + [self.text])[-UNDO_DEPTH:]
                self.text = text
            return answer

    def edit(self, name: str, value) -> dict:
        """Field ``name`` set to the typed ``value`` (see :func:`engsim.web.document.apply_edit`)."""
        with self.lock:
            text = self.text
        return self.change(document.dumps(document.apply_edit(document.loads(text), name, value)))

    def mount(self, action: str, mount: str) -> dict:
        """A mount added, removed or duplicated (:func:`engsim.web.document.mount_action`)."""
        with self.lock:
            text = self.text
        return self.change(document.dumps(document.mount_action(document.loads(text), action, mount)))

    def back(self) -> dict:
        """The model before the last change (the present one when there is nothing to undo)."""
        with self.lock:
            if self.undo:
                self.text = self.undo.pop()
            return answer_of(self.text, self.path, self.geometry)


def answer_of(text: str, path, geometry=None) -> dict:
    """``{"ok": true, "solution": <solve --json object>, "scene": <scene>}`` of a model's text."""
    system = read_model(text, path)
    body, sol = solve_json(system)
    return {"ok": True, "solution": json.loads(body), "scene": scene(system, sol, geometry)}


@dataclass
class Job:
    """A background job: its ``id``, ``kind``, progress ``events`` (dicts), final ``state`` and
    ``summary``, and its ``result`` (bytes, media type and download name)."""

    id: str
    kind: str
    events: list = field(default_factory=list)
    state: str | None = None
    summary: str = ""
    result: bytes = b""
    media_type: str = "application/json"
    filename: str = "result"
    changed: threading.Condition = field(default_factory=threading.Condition)

    def progress(self, done, total, stage="", *_):
        """Record one progress event (the library's ``progress(done, total, stage)``)."""
        with self.changed:
            self.events.append({"done": int(done), "total": int(total), "stage": str(stage)})
            self.changed.notify_all()

    def finish(self, state: str, summary: str, result: bytes = b"", media_type: str = "application/json",
               filename: str = "result"):
        """The job's end: ``state`` (passed, failed, error, done) and summary."""
        with self.changed:
            self.result, self.media_type, self.filename = result, media_type, filename
            self.state, self.summary = state, " ".join(str(summary).split())
            self.changed.notify_all()

    def final(self) -> dict:
        """The job's last event (its state, summary and result's address)."""
        return {"state": self.state, "summary": self.summary, "result": f"/api/jobs/{self.id}/result"}


def _run_verify(job: Job, system, stem: str):
    from engsim.report.jsonout import to_json
    from engsim.sim.verify import verify
    result = verify(system, progress=job.progress)
    job.finish("passed" if result.passed else "failed",
               "PASSED: every check passed" if result.passed else "FAILED: a check failed (see the result)",
               to_json(result.to_dict()).encode(), "application/json", f"{stem}-verify.json")


def _run_optimize(job: Job, system, stem: str, design: Path, units: str):
    from engsim.io.toml_input import format_toml
    from engsim.studies.optimize import optimize, read_design
    spec = read_design(design, system, units=units)
    result = optimize(system, spec, progress=job.progress)
    job.finish("done", ("feasible" if result.feasible else "infeasible: the best design found") +
               f" ({design.name})", format_toml(result.system, units=units).encode(), "application/toml",
               f"{stem}-optimized.toml")


def _run_report(job: Job, system, stem: str):
    from engsim.report.html import ReportOptions
    from engsim.workflows.report import build_report
    text, _ = build_report(system, options=ReportOptions(picture=False, videos=False), progress=job.progress)
    job.finish("done", f"the design report of {stem}", text.encode(), "text/html", f"{stem}-report.html")


class Sessions:
    """The tabs and jobs of one server: ``workdir`` (files are read and written inside it only),
    the start model (``start_text`` named ``start_name``, read as if at ``start_path`` -- default: that name in
    the working folder -- so that its relative table paths resolve, with its engine's ``geometry``),
    ``max_jobs``."""

    def __init__(self, workdir: Path, start_text: str, start_name: str, geometry=None, max_jobs: int = 2,
                 start_path: Path | None = None):
        self.workdir = Path(workdir).resolve()
        self.start_text, self.start_name, self.geometry = start_text, start_name, geometry
        self.start_path = Path(start_path) if start_path is not None else self.workdir / start_name
        self.max_jobs = max_jobs
        self.tabs: dict = {}
        self.jobs: dict = {}
        self.lock = threading.Lock()

    def inside(self, name: str, toml: bool = False) -> Path:
        """The path of file ``name`` inside the working folder (``toml``: a ``*.toml`` name only).

        Raises
        ------
        PermissionError
            For a name that leaves it (``..``, an absolute path, a link out of it).
        InputError
            With ``toml``, for a name that does not end in ``.toml``.
        """
        if not isinstance(name, str) or not name or "\x00" in name:
            raise PermissionError(f"{name!r}: give a file name inside the working folder")
        path = (self.workdir / name).resolve()
        if Path(name).is_absolute() or not path.is_relative_to(self.workdir) or path == self.workdir:
            raise PermissionError(f"{name}: outside the working folder {self.workdir}; give a name inside it")
        if toml and path.suffix.lower() != ".toml":
            raise InputError(f"{name}: the page saves and loads TOML files only; give a name ending in .toml",
                             field="name")
        return path

    def new_tab(self) -> Tab:
        """A new tab holding the start model."""
        tab = Tab(secrets.token_urlsafe(9), self.start_name, self.start_text, self.start_path,
                  self.geometry)
        with self.lock:
            self.tabs[tab.id] = tab
        return tab

    def tab(self, tab_id) -> Tab:
        """The tab of ``tab_id``.

        Raises
        ------
        KeyError
            For an unknown tab.
        """
        with self.lock:
            return self.tabs[tab_id]

    def save(self, tab: Tab, name: str) -> Path:
        """Write the tab's model to ``name`` in the working folder (atomically); the tab takes that name."""
        from engsim.io.atomic import write_text_atomic
        path = self.inside(name, toml=True)
        with tab.lock:
            write_text_atomic(path, tab.text)
            tab.name, tab.path = path.relative_to(self.workdir).as_posix(), path
        return path

    def load(self, tab: Tab, name: str) -> dict:
        """Read ``name`` from the working folder into the tab (undoable), when the reader accepts it."""
        from engsim.io.validate import read_input_text
        path = self.inside(name, toml=True)
        text = read_input_text(path, utf8=True)
        with tab.lock:
            answer = answer_of(text, path, None)
            tab.undo = (tab.undo + [tab.text])[-UNDO_DEPTH:]
            tab.text, tab.name, tab.path, tab.geometry = text, path.relative_to(self.workdir).as_posix(), path, None
        return answer

    def start_job(self, tab: Tab, kind: str, design: str | None = None) -> Job:
        """A background job of ``kind`` on the tab's present model.

        Raises
        ------
        InputError
            For an unknown kind, a missing design file (optimize) or a bad design.
        TooManyJobs
            When ``max_jobs`` jobs are running.
        """
        if kind not in JOB_KINDS:
            raise InputError(f"unknown job kind {kind!r}: {', '.join(JOB_KINDS)}", field="kind")
        with tab.lock:
            text, path = tab.text, tab.path
        system = read_model(text, path)
        stem = Path(tab.name).stem
        target, args = {"verify": (_run_verify, ()), "report": (_run_report, ())}.get(kind, (None, ()))
        if kind == "optimize":
            if not design:
                raise InputError("optimize needs a design file: name one inside the working folder", field="design")
            target, args = _run_optimize, (self.inside(design), document.loads(text).get("units", "SI"))
        with self.lock:
            running = sum(1 for j in self.jobs.values() if j.state is None)
            if running >= self.max_jobs:
                raise TooManyJobs(f"{running} jobs are running, the most this server runs at once; wait for one "
                                  "to end")
            job = Job(secrets.token_urlsafe(9), kind)
            self.jobs[job.id] = job

        def work():
            try:
                target(job, system, stem, *args)
            except EngsimError as exc:
                job.finish("error", str(exc))
            except Exception as exc:  # noqa: BLE001 - a job's failure is its event, never the server's
                job.finish("error", f"{kind} could not be completed: {type(exc).__name__}: {exc}")
        threading.Thread(target=work, name=f"engsim-{kind}-{job.id}", daemon=True).start()
        return job

    def job(self, job_id) -> Job:
        """The job of ``job_id`` (KeyError for an unknown one)."""
        with self.lock:
            return self.jobs[job_id]

    def wait(self, job: Job, seen: int, timeout: float = 1.0) -> tuple:
        """``(new events, ended)`` after the first ``seen`` events (waiting up to ``timeout`` s)."""
        deadline = time.monotonic() + timeout
        with job.changed:
            while len(job.events) <= seen and job.state is None and time.monotonic() < deadline:
                job.changed.wait(max(deadline - time.monotonic(), 0.0))
            return list(job.events[seen:]), job.state is not None

"""The HTML design report: every result computed first (the analysis, the MuJoCo verification, the renderer's
picture and videos), then rendered by :mod:`engsim.report.html`, which only formats.

- :func:`compute_results` -- a design's :class:`~engsim.report.html.results.DesignResults`
- :func:`build_report` -> ``(html, ReportResult)``: computed, then rendered
- :func:`write_report` -- :func:`build_report`, written atomically
"""

from __future__ import annotations

import dataclasses
import sys
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from engsim.report.html.design import render_report
from engsim.report.html.options import Provenance, ReportOptions, ReportResult
from engsim.report.html.results import DesignResults, DesignTargets, DynamicAxisPeak, DynamicMounts, ModeVideo

__all__ = ["compute_results", "build_report", "write_report"]

#: The band (Hz) searched for each frequency-dependent axis's loss-angle peak.
LOSS_PEAK_BAND_HZ = (0.1, 200.0)


def _stages(options: ReportOptions, picture_png, crank_train=None) -> int:
    """How many progress stages a report has: solve, tables, statics, page, and one per optional step."""
    return (4 + len(options.excitations) + bool(options.idle_rpm is not None) + bool(options.verify is not None)
            + (1 + options.webm if options.videos else 0) + bool(options.picture and picture_png is None)
            + (crank_train is not None))


def _static_ratios(system, sol, ratio) -> np.ndarray:
    """(n_mounts,) each mount's dynamic/static ratio (a mount may have its own)."""
    per_mount = getattr(system, "static_ratios", None)
    if callable(per_mount):
        return np.asarray(per_mount(override=ratio), float)
    return np.full(system.n_mounts, sol.static.ratio)


def _dynamic_mounts(system) -> DynamicMounts:
    """Each frequency-dependent axis with its loss-angle peak (none for a table), and the effective natural
    frequencies (each axis at its storage stiffness at the mode's own frequency)."""
    from engsim.analysis import dynamic_stiffness as ds
    axes = []
    for ax in ds.dynamic_axes(system):
        peak = None if ax.model.kind == "table" else ds.loss_peak_hz(ax.model, *LOSS_PEAK_BAND_HZ)
        peak_deg = None if peak is None else float(np.degrees(np.angle(ax.model.complex_stiffness(peak))))
        axes.append(DynamicAxisPeak(axis=ax, peak_hz=peak, peak_loss_deg=peak_deg))
    return DynamicMounts(axes=tuple(axes), effective=ds.effective_frequencies(system))


def _picture(system, options: ReportOptions) -> bytes:
    """The axes picture (PNG bytes), rendered offscreen by MuJoCo; the rest pose alone for an engine with fewer
    than six DOF (which has no elastic or torque roll axes)."""
    from engsim.render import video as render
    with tempfile.TemporaryDirectory(prefix="engsim-report-") as tmp:
        p = render.picture_axes(system, Path(tmp) / "axes.png", geometry=options.geometry,
                                options=render.RenderOptions(width=1280, height=720),
                                axes=not system.body.is_reduced)
        return p.read_bytes()


def _webm(mp4: Path, webm: Path, mode: int) -> bytes:
    """``mp4`` transcoded to WebM/VP9 at ``webm`` by ffmpeg (libvpx-vp9); its bytes.

    Raises
    ------
    SimulationError
        When ffmpeg fails, with what it said.
    """
    import imageio_ffmpeg
    res = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-v", "error", "-i", str(mp4),
                          "-c:v", "libvpx-vp9", "-b:v", "0", "-crf", "40", "-deadline", "realtime",
                          "-cpu-used", "8", "-row-mt", "1", "-an", str(webm)],
                         capture_output=True, text=True)
    if res.returncode != 0:
        from engsim.errors import SimulationError
        raise SimulationError(f"the WebM of mode {mode} could not be completed: ffmpeg (libvpx-vp9) "
                              f"said {res.stderr.strip()[-300:]!r}")
    return webm.read_bytes()


def _videos(system, options: ReportOptions, step) -> tuple:
    """Every mode's MP4 (H.264) and, with ``options.webm``, its WebM/VP9 copy: a :class:`ModeVideo` per mode."""
    from engsim.render import video as render
    ro = render.RenderOptions(width=options.video_width, height=options.video_height, fps=options.video_fps,
                              cycles=options.video_cycles)
    out = []
    with tempfile.TemporaryDirectory(prefix="engsim-report-videos-") as tmp:
        paths = render.animate_all(system, tmp, geometry=options.geometry, options=ro, combined=False)
        step("mode videos")
        for mode, p in enumerate(paths, start=1):
            sources = [("video/mp4", p.read_bytes())]
            if options.webm:
                sources.append(("video/webm", _webm(p, Path(tmp) / f"mode{mode}.webm", mode)))
            out.append(ModeVideo(mode=mode, sources=tuple(sources)))
        if options.webm:
            step("WebM/VP9 copies")
    return tuple(out)


def _solved(system, options: ReportOptions) -> tuple:
    """``(solution, operating point or None, the system the page describes)``: with ``options.case`` the
    tangent model at the load case's operating point (``solve --case``), else the system itself."""
    if options.case:
        from engsim.analysis.operating_point import solve_at, tangent_system
        sol, op = solve_at(system, options.case, ratio=options.ratio)
        return sol, op, tangent_system(op)
    from engsim.analysis.solution import solve
    return (solve(system) if options.ratio is None else solve(system, ratio=options.ratio)), None, system


def _responses(system, options: ReportOptions, step) -> tuple:
    """The forced response to each of ``options.excitations`` on ``options``' frequency grid."""
    from engsim.analysis import frf
    out = []
    for k, text in enumerate(options.excitations):
        exc = frf.parse_excitation(text, system)
        freqs = frf.frequency_grid(options.fmin, options.fmax, n=options.n_frequencies, system=system)
        out.append(frf.frequency_response(system, exc, freqs, points=frf.named_points(system),
                                          damping=options.damping))
        step(f"forced response {k + 1}/{len(options.excitations)}")
    return tuple(out)


def _idle(system, options: ReportOptions, crank_train=None):
    """The idle shake at ``options.idle_rpm`` (None without it): the crank train's load at the firing orders
    where there is one, else the cylinder-count approximation."""
    if options.idle_rpm is None:
        return None
    if crank_train is not None:
        from engsim.analysis.crank_idle import crank_train_idle_shake
        return crank_train_idle_shake(system, crank_train, rpm=options.idle_rpm, harmonics=options.harmonics,
                                      damping=options.damping)
    from engsim.analysis import frf
    amps = options.torque_amplitude
    return frf.idle_shake(system, rpm=options.idle_rpm, cylinders=options.cylinders,
                          amplitude=amps[0] if len(amps) == 1 else list(amps), harmonics=options.harmonics,
                          damping=options.damping)


def _crank_train_results(system, options: ReportOptions, crank_train) -> tuple:
    """``(excitation, order response)`` of the crank train (``(None, None)`` without one): its load by order
    at ``options.excitation_speed`` and the response by order over ``options.orders_rpm``."""
    if crank_train is None:
        return None, None
    from engsim.analysis.excitation import excitation
    from engsim.analysis.orders import order_response, rpm_range
    exc = excitation(system, crank_train, options.excitation_speed, options.orders)
    resp = order_response(system, crank_train, rpm_range(*options.orders_rpm), options.orders,
                          damping=options.damping)
    return exc, resp


def compute_results(system, options: ReportOptions = ReportOptions(), *, picture_png: bytes | None = None,
                    progress_step=None, crank_train=None) -> DesignResults:
    """Every result of ``system``'s design report, in the order the page shows them.

    The solution (at ``options.case``'s operating point: the tangent model there), the damped modes (none
    with frequency-dependent mounts: their axes' loss-angle peaks and the effective frequencies instead), the
    MuJoCo verification of the system as given (``options.verify``), the axes picture (``options.picture``,
    unless ``picture_png`` is given; MuJoCo offscreen: choose the GL backend with
    :func:`engsim.render.gl.select_gl` first), the forced responses, the idle shake, the design file's targets
    and the mode videos.  ``progress_step(stage)``, optional, is called after each stage.

    ``crank_train`` (:class:`engsim.model.crank_train.CrankTrain`, from
    :func:`engsim.io.crank_train.read_crank_train`), optional, adds its excitation by order, the Campbell
    diagram and the mount forces by order, and makes the idle shake its load at the firing orders.
    """
    from engsim.analysis.participation import unit_load_participation
    from engsim.analysis import frf
    step = progress_step or (lambda stage: None)
    given = system
    sol, op, system = _solved(given, options)
    # complex (damped) modes need frequency-independent mounts (issue 12): with k*(f) axes the page shows the
    # effective natural frequencies instead, and the forced response uses k*(f) at every frequency
    cm = None if system.has_dynamic else frf.damped_modes(system, options.damping)
    step("solve")
    verification = verified = None
    if options.verify is not None:
        from engsim.sim.verify import verify
        res = verify(given, options.verify)  # with options.verify.case: MuJoCo at the operating point
        verification, verified = res.to_dict(), bool(res.passed)
        step("verify (MuJoCo)")
    dynamic = _dynamic_mounts(system) if system.has_dynamic else None
    if options.picture and picture_png is None:
        picture_png = _picture(system, options)
        step("axes picture")
    ratios = _static_ratios(system, sol, options.ratio)
    responses = _responses(system, options, step)
    idle = _idle(system, options, crank_train)
    if idle is not None:
        step("idle shake")
    exc, orders = _crank_train_results(system, options, crank_train)
    if crank_train is not None:
        step("orders")
    design = None
    if options.design is not None:
        from engsim.studies.optimize import evaluate
        design = DesignTargets(spec=options.design, evaluation=evaluate(system, options.design))
    videos = _videos(system, options, step) if options.videos else None
    return DesignResults(given=given, system=system, solution=sol, options=options, static_ratios=ratios,
                         operating_point=op, damped_modes=cm, dynamic=dynamic, responses=responses, idle=idle,
                         design=design, verification=verification, verified=verified, picture_png=picture_png,
                         videos=videos, participation=unit_load_participation(sol), excitation=exc, orders=orders)


def build_report(system, *, options: ReportOptions = ReportOptions(), prov: Provenance | None = None,
                 includes=(), progress=None, picture_png: bytes | None = None, crank_train=None) -> tuple:
    """The design report of ``system`` as one HTML string, and its :class:`ReportResult`.

    ``picture_png``: the axes picture (PNG bytes) if already rendered; otherwise, with
    ``options.picture``, it is rendered here (MuJoCo offscreen: the GL backend is chosen here by
    :func:`engsim.render.gl.select_gl` when MuJoCo is not imported yet; choose it yourself first to pick one).  ``progress(done, total, stage)``, optional.
    ``crank_train``: as :func:`compute_results`'s.
    Every result is computed first (:func:`compute_results`), then the page is rendered
    (:func:`engsim.report.html.design.render_report`).
    """
    if (options.videos or (options.picture and picture_png is None)) and "mujoco" not in sys.modules:
        from engsim.render.gl import select_gl
        select_gl("auto")  # MuJoCo reads MUJOCO_GL once, when imported: choose the backend before it is
    total, state = _stages(options, picture_png, crank_train), {"done": 0}

    def step(stage):
        state["done"] += 1
        if progress is not None:
            progress(state["done"], total, stage)

    results = compute_results(system, options, picture_png=picture_png, progress_step=step, crank_train=crank_train)
    return render_report(results, prov=prov, includes=includes, progress_step=step)


def write_report(system, path, **kwargs) -> ReportResult:
    """:func:`build_report`, written atomically to ``path``."""
    from engsim.io.atomic import write_text_atomic
    text, result = build_report(system, **kwargs)
    write_text_atomic(path, text)
    return dataclasses.replace(result, path=Path(path))

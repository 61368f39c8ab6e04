"""``engsim transient``: a time-domain event in MuJoCo (tip-in, tip-out, step, start, shift, road input, a
run-up driven by the crank train) on the nonlinear mount curves: histories, peaks, stops and limits, a
run-up's order tracks, and optionally the video."""

from __future__ import annotations

import math
import sys
from pathlib import Path

from engsim.cli.common import INTEGRATORS, UsageError, add_gl, add_input, add_json, geometry, load, wrote
from engsim.cli.rendering import MEDIA_SUFFIXES, resolution

__all__ = ["register", "run"]


def register(subparsers):
    """Add ``transient`` and its options to the top parser's ``subparsers``."""
    p = subparsers.add_parser("transient", help="time-domain event in MuJoCo (tip-in, tip-out, step, start, shift, "
                                                "road input) on the nonlinear mount curves: histories, peaks, "
                                                "stops, limits")
    add_input(p)
    p.add_argument("--event", required=True, help="event file (TOML: [event], [event.torque], optional [event.base])")
    p.add_argument("-o", "--output", required=True, help="output folder (CSV history, JSON summary, plots, MP4)")
    add_json(p, help="print the JSON summary instead of the text report")
    p.add_argument("--video", action="store_true", help="also write EVENT.mp4: the motion in slow motion, the "
                                                         "engine C.G.'s path drawn")
    p.add_argument("--timestep", type=float, help="s (default: the event file's, else 0.001)")
    p.add_argument("--integrator", default="RK4", choices=INTEGRATORS, help="MuJoCo integrator (default RK4)")
    p.add_argument("--ratio", type=float, help="static ratio of the mounts without their own (default: the "
                                               "file's, else 1.4): axes without a curve run at rate / ratio")
    p.add_argument("--slow-motion", type=float, default=10.0, help="video: times slower than real time (default 10)")
    p.add_argument("--exaggeration", type=float, default=1.0, help="video: motion multiplied by (default 1, true scale)")
    p.add_argument("--fps", type=int, default=30, help="video frames per second (default 30)")
    p.add_argument("--width", type=int, default=1280, help="video pixels (default 1280)")
    p.add_argument("--height", type=int, default=720, help="video pixels (default 720)")
    p.add_argument("--resolution", help="WIDTHxHEIGHT, instead of --width/--height")
    p.add_argument("--view", type=float, nargs=3, default=(10.0, 10.0, 3.0), metavar=("X", "Y", "Z"),
                   help="direction from which the camera looks at the C.G. (default 10 10 3)")
    add_gl(p)
    p.add_argument("--geometry", help="GEOENG wireframe for the video (default: the example's, else a box)")
    p.set_defaults(func=run)


def _check(args):
    """The output folder and the video's factors, checked before any run."""
    out = Path(args.output)
    if (out.exists() and not out.is_dir()) or out.suffix.lower() in MEDIA_SUFFIXES + (".csv", ".json"):
        raise UsageError(f"-o {args.output}: transient writes a CSV, a JSON summary, plots (and --video an MP4), so it "
                         f"needs a folder (e.g. -o {out.with_suffix('')}/)")
    for name, value in (("--slow-motion", args.slow_motion), ("--exaggeration", args.exaggeration)):
        if not (math.isfinite(value) and value > 0):
            raise UsageError(f"{name} must be positive, got {value}")
    return out


def _video_options(args):
    """``--video``'s :class:`~engsim.render.video.RenderOptions`, the GL backend chosen before mujoco is
    imported (None without ``--video``)."""
    if not args.video:
        return None
    from engsim.render.gl import select_gl
    select_gl(args.gl)
    from engsim.render.video import RenderOptions
    width, height = resolution(args)
    return RenderOptions(width=width, height=height, fps=args.fps, view=tuple(args.view))


def run(args) -> int:
    """Run the event (every option and cost check first), write its files and print its report."""
    from engsim.cli.progress import Progress
    from engsim.io.event import read_event
    from engsim.cli.common import input_path
    from engsim.io.crank_train import read_crank_train
    system = load(args)
    crank_train = read_crank_train(input_path(args), system)
    event = read_event(args.event, case_names=system.load_case_names, has_crank_train=crank_train is not None,
                       mount_bases={m.name: m.base for m in system.mounts})
    out = _check(args)
    render_options = _video_options(args)
    from engsim.report import transient as report
    from engsim.sim.transient import TransientOptions, prepare_event, run_prepared
    options = TransientOptions(timestep=args.timestep, integrator=args.integrator, ratio=args.ratio)
    progress = Progress("transient")
    try:
        prep = prepare_event(system, event, options, crank_train=crank_train, progress=progress)  # checks first
        result = run_prepared(prep, progress)
        written = report.write_outputs(result, out)
        if args.video:
            from engsim.render.transient import animate_transient
            written.append(animate_transient(result, out / f"{event.name}.mp4", geometry=geometry(args),
                                             options=render_options, slow_motion=args.slow_motion,
                                             exaggeration=args.exaggeration, progress=progress))
    finally:
        progress.close()
    sys.stdout.write(report.to_json(result) if args.json else report.format_text(result))
    wrote(written)
    return 0

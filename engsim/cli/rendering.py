"""What the rendering commands share (``animate``, ``picture``; ``transient --video`` for the size):
their options, the video settings built from them, the mode number, and the GL backend chosen
before MuJoCo is imported."""

from __future__ import annotations

from engsim.cli.common import UsageError, add_gl, geometry, load

__all__ = ["MEDIA_SUFFIXES", "add_render_options", "resolution", "render_options", "prepare_render", "mode_number"]

#: File extensions that name a picture or a video, not the folder ``animate --mode all`` needs.
MEDIA_SUFFIXES = (".mp4", ".mov", ".mkv", ".avi", ".webm", ".gif", ".png", ".jpg", ".jpeg")


def add_render_options(p, *, video):
    """The options of ``animate`` (``video``) and ``picture``: output, camera, size, timing."""
    p.add_argument("-o", "--output", required=True,
                   help="output file (.mp4 / .png); with --mode all, a folder" if video else "output PNG file")
    add_gl(p, help="offscreen OpenGL backend (default: auto, the first that works)")
    p.add_argument("--view", type=float, nargs=3, default=(10.0, 10.0, 3.0), metavar=("X", "Y", "Z"),
                   help="direction from which the camera looks at the C.G., like ENGSIM's VIEWPOINT (default 10 10 3)")
    p.add_argument("--no-mounts", action="store_true", help="do not draw the mounts")
    p.add_argument("--title", help="title line in the banner")
    p.add_argument("--geometry", help="GEOENG wireframe (default: the example's, else a box)")
    p.add_argument("--width", type=int, default=1280, help="pixels (default 1280)")
    p.add_argument("--height", type=int, default=720, help="pixels (default 720)")
    p.add_argument("--resolution", help="WIDTHxHEIGHT, instead of --width/--height")
    p.add_argument("--exaggeration", type=float, default=0.05,
                   help="largest point displacement as a fraction of the engine size (default 0.05)")
    p.add_argument("--fps", type=int, default=30, help="frames per second (default 30)")
    p.add_argument("--cycles", type=float, default=3.0, help="video length in mode cycles (default 3)")
    p.add_argument("--seconds-per-cycle", type=float, default=1.0, help="slow motion: video seconds per cycle (default 1)")
    p.add_argument("--preset", default="ultrafast", help="libx264 preset (default ultrafast)")
    if video:
        p.add_argument("--duration", type=float, help="video length in seconds (instead of --cycles)")
        p.add_argument("--simulated", action="store_true",
                       help="overlay the MuJoCo free vibration of the same mode as a translucent second engine")
        from engsim.sim.defaults import DEFAULT_TIMESTEP
        p.add_argument("--timestep", type=float,
                       help=f"MuJoCo timestep of the --simulated run, s (default {DEFAULT_TIMESTEP}, RK4)")


def resolution(args) -> tuple:
    """``(width, height)``: ``--resolution WIDTHxHEIGHT``, else ``--width``/``--height``."""
    if not args.resolution:
        return args.width, args.height
    try:
        width, height = (int(v) for v in args.resolution.lower().split("x"))
    except ValueError:
        raise UsageError(f"--resolution: expected WIDTHxHEIGHT such as 1280x720, got {args.resolution!r}") from None
    return width, height


def render_options(args):
    """The :class:`~engsim.render.video.RenderOptions` of ``animate``'s or ``picture``'s options."""
    from engsim.render.video import RenderOptions
    width, height = resolution(args)
    cycles = args.cycles
    if getattr(args, "duration", None) is not None:
        if not args.duration > 0:
            raise UsageError(f"--duration must be positive, got {args.duration}")
        cycles = args.duration / args.seconds_per_cycle
    extra = {"timestep": args.timestep} if getattr(args, "timestep", None) is not None else {}
    return RenderOptions(width=width, height=height, fps=args.fps, cycles=cycles,
                         seconds_per_cycle=args.seconds_per_cycle, view=tuple(args.view),
                         draw_mounts=not args.no_mounts, title=args.title, exaggeration=args.exaggeration,
                         simulated=getattr(args, "simulated", False), preset=args.preset, **extra)


def prepare_render(args, check=None):
    """Load the input (``check(system)`` validates options against it) and
    choose the GL backend BEFORE mujoco is imported: ``(system, geometry, options)``."""
    from engsim.render.gl import select_gl
    system = load(args)
    if check is not None:
        check(system)
    wireframe = geometry(args)
    select_gl(args.gl)
    options = render_options(args)
    return system, wireframe, options


def mode_number(text, system, *, allow_all):
    """1-based mode number of ``--mode`` (1..6n), or "all"."""
    n = system.n_dof
    expected = f"1..{n}" + (" or all" if allow_all else "")
    if allow_all and str(text) == "all":
        return "all"
    try:
        mode = int(text)
    except ValueError:
        raise UsageError(f"--mode: expected {expected}, got {text!r}") from None
    if not 1 <= mode <= n:
        raise UsageError(f"--mode: expected {expected}, got {mode}")
    return mode

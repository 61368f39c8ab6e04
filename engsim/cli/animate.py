"""``engsim animate``: an MP4 animation of a mode (or of all 6n), rendered offscreen."""

from __future__ import annotations

from pathlib import Path

from engsim.cli.common import UsageError, add_input, wrote
from engsim.cli.rendering import MEDIA_SUFFIXES, add_render_options, mode_number, prepare_render

__all__ = ["register", "run"]


def register(subparsers):
    """Add ``animate`` and its options to the top parser's ``subparsers``."""
    p = subparsers.add_parser("animate", help="MP4 animation of a mode (or all 6n), rendered offscreen")
    add_input(p)
    p.add_argument("--mode", default="all",
                   help="1..6n for n bodies, or all (default all: mode1.mp4 ... + all-modes.mp4 in a folder)")
    add_render_options(p, video=True)
    p.set_defaults(func=run)


def run(args) -> int:
    """Render ``--mode`` N to ``-o``, or every mode and all-modes.mp4 into the folder ``-o``."""
    from engsim.cli.progress import Progress
    picked = {}

    def check(system):
        picked["mode"] = mode = mode_number(args.mode, system, allow_all=True)
        out = Path(args.output)
        if mode != "all" and out.is_dir():
            raise UsageError(f"-o {args.output} is a folder; give a file name such as mode{mode}.mp4")
        if mode == "all" and ((out.exists() and not out.is_dir()) or out.suffix.lower() in MEDIA_SUFFIXES):
            raise UsageError(f"-o {args.output}: --mode all writes one video per mode and all-modes.mp4, so it needs "
                             f"a folder (e.g. -o {out.with_suffix('')}/); for one mode give --mode N")

    system, geometry, options = prepare_render(args, check)
    from engsim.render import video as render
    progress = Progress("animate")
    try:
        if picked["mode"] == "all":
            paths = render.animate_all(system, args.output, geometry=geometry, options=options, progress=progress)
        else:
            paths = [render.animate_mode(system, picked["mode"], args.output, geometry=geometry, options=options,
                                         progress=progress)]
    finally:
        progress.close()
    wrote(paths)
    return 0

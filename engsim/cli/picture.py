"""``engsim picture``: a PNG still of the elastic and torque axes (``--axes``) or of a mode's extreme
poses (``--mode N``)."""

from __future__ import annotations

from engsim.cli.common import UsageError, add_input, wrote
from engsim.cli.rendering import add_render_options, mode_number, prepare_render

__all__ = ["register", "run"]


def register(subparsers):
    """Add ``picture`` and its options to the top parser's ``subparsers``."""
    p = subparsers.add_parser("picture", help="PNG still: elastic and torque axes (--axes) or a mode's extreme "
                                              "poses (--mode N)")
    add_input(p)
    p.add_argument("--axes", action="store_true", help="draw the elastic axes and the torque roll axis")
    p.add_argument("--mode", type=int, help="draw mode N's two extreme poses over the rest pose")
    add_render_options(p, video=False)
    p.set_defaults(func=run)


def run(args) -> int:
    """Render the axes picture or mode N's poses to ``-o``."""
    if (args.mode is None) == (not args.axes):
        raise UsageError("give either --axes or --mode N")

    def check(system):
        if args.mode is not None:
            mode_number(args.mode, system, allow_all=False)

    system, geometry, options = prepare_render(args, check)
    from engsim.render import video as render
    if args.axes:
        path = render.picture_axes(system, args.output, geometry=geometry, options=options)
    else:
        path = render.picture_mode(system, args.mode, args.output, geometry=geometry, options=options)
    wrote([path])
    return 0

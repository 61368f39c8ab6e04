"""``engsim interactive``: ENGSIM's guided run in the terminal (:mod:`engsim.interactive`)."""

from __future__ import annotations

import warnings
from pathlib import Path

from engsim.cli.common import UsageError, add_input, input_path, load

__all__ = ["register", "run"]


def register(subparsers):
    """Add ``interactive`` and its options to the top parser's ``subparsers``."""
    p = subparsers.add_parser("interactive", help="ENGSIM's guided run in the terminal: the input tables, changing "
                                                  "values, the level of output and the two-letter menu (thesis "
                                                  "Appendix A)")
    add_input(p)
    p.add_argument("--transcript", metavar="FILE", help="write the whole dialogue (prompts, answers, output) to FILE")
    p.add_argument("--geometry", help="GEOENG wireframe of the pictures (default: a GEOENG beside the input, else a box)")
    p.set_defaults(func=run)


def run(args) -> int:
    """ENGSIM's dialogue (engsim.interactive): exit 0 after QU or the end of input, 130 after Ctrl-C."""
    from engsim import interactive
    path = None
    if args.input or args.example:
        path = input_path(args)
        with warnings.catch_warnings():  # read once to fail at once (exit 2); the dialogue shows the warnings
            warnings.simplefilter("ignore")
            from engsim.model.system import require_full
            require_full(load(args), "engsim interactive")
    if args.transcript and Path(args.transcript).is_dir():
        raise UsageError(f"--transcript {args.transcript} is a folder; give a file name")
    geometry = args.geometry
    if geometry is None and args.example:
        from engsim.examples import example_path
        geometry = example_path(args.example, "geometry")
    if geometry is not None:
        from engsim.io import read_geoeng
        read_geoeng(geometry)  # a bad wireframe is bad input: exit 2 before the dialogue starts
    return interactive.run(path, transcript=args.transcript, geometry=geometry)

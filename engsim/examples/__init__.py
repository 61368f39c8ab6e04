"""Bundled examples (package data)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["example_path", "EXAMPLES"]

_HERE = Path(__file__).parent

#: name -> (input file, geometry file)
EXAMPLES = {
    # the thesis sample run (Appendix A): the engine on four mounts on ground
    "v6-diesel": ("v6-diesel/INPUT.2", "v6-diesel/GEOENG"),
    # the same engine on its cradle, the cradle on its six mounts; cradle mass properties assumed
    "v6-diesel-cradle": ("v6-diesel-cradle/v6-diesel-cradle.toml", "v6-diesel-cradle/GEOENG"),
}


def example_path(name: str = "v6-diesel", what: str = "input") -> Path:
    """Path of a bundled example's ``"input"`` or ``"geometry"`` file.

    Raises OptionError (a ValueError) for an unknown name.
    """
    if name not in EXAMPLES:
        from engsim.errors import OptionError
        raise OptionError(f"unknown example {name!r}; available: {', '.join(EXAMPLES)}")
    return _HERE / EXAMPLES[name][0 if what == "input" else 1]

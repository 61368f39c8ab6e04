"""Input and output formats.

- :func:`read_input` -- any supported input file, chosen by content/extension
- :mod:`engsim.io.legacy` -- ENGSIM's INPUT.2 layout (read/write)
- :mod:`engsim.io.geoeng` -- ENGSIM's GEOENG wireframe
- :mod:`engsim.io.toml_input` -- the modern TOML input (read/write)
- :mod:`engsim.io.limits` -- what an input may hold and cost (sizes, counts, value ranges)
- :mod:`engsim.io.event` -- transient event files (``engsim transient``)
- :mod:`engsim.io.measured` -- measured modal data (TOML, universal files) for calibration
- :mod:`engsim.io.spreadsheet` -- mount tables from CSV or XLSX, with an engine file
- :mod:`engsim.io.stiffness_table` -- measured dynamic stiffness tables (frequency, stiffness, loss angle)
- :mod:`engsim.io.crank_train` -- the input's ``[crank_train]`` (explicit and short forms, pressure tables)
- :mod:`engsim.io.validate` -- the one validation layer of every reader (numbers, ranges, located errors)
- :mod:`engsim.io.locate` -- the line of a key in a TOML text, for every TOML reader's messages
- :mod:`engsim.io.atomic` -- atomic file writes (a failed write leaves no half-written file)

Every reader goes through one validation layer (:mod:`engsim.io.validate`):
regular files within a size limit, exact line numbers, real finite numbers in
range, and one-line located :class:`~engsim.errors.InputError` messages.
"""

from __future__ import annotations

from pathlib import Path

#: the readers and writers, each loaded on first use (reading a TOML file loads neither the legacy
#: reader nor the GEOENG one): name -> module
_LAZY = {"read_geoeng": "engsim.io.geoeng", "Geometry": "engsim.io.geoeng",
         **{name: "engsim.io.legacy" for name in ("format_legacy", "parse_legacy", "read_legacy", "write_legacy")},
         **{name: "engsim.io.toml_input" for name in ("format_toml", "parse_toml", "read_toml", "write_toml")}}

__all__ = ["read_input", "write_input", "read_legacy", "parse_legacy", "write_legacy", "format_legacy",
           "read_toml", "parse_toml", "write_toml", "format_toml", "read_geoeng", "Geometry",
           "input_format", "input_units"]


def input_format(path) -> str:
    """``"toml"`` for ``*.toml`` files, otherwise ``"legacy"``."""
    return "toml" if Path(path).suffix.lower() == ".toml" else "legacy"


def input_units(path) -> str:
    """The unit system of an input file's numbers: a TOML file's ``units`` (default ``"SI"``); legacy files are SI.

    Raises
    ------
    InputError
        When the TOML file cannot be read (the checks of :func:`read_input`).
    """
    if input_format(path) != "toml":
        return "SI"
    from engsim.io.validate import read_input_text
    from engsim.io.toml_input import load_toml_text
    units = load_toml_text(read_input_text(path, utf8=True), str(path)).get("units", "SI")
    return units if isinstance(units, str) else "SI"


def read_input(path, *, check=None):
    """Read a legacy or TOML input file into an :class:`~engsim.model.system.EngineSystem`.

    ``check(system)``: a model check that needs the analysis, run after reading and located at the file's
    mounts (``engsim.read_input`` hands :func:`engsim.analysis.linear.check_system`, the singular stiffness
    test; the readers themselves never import the analysis).  None: the file is parsed and the model
    built and validated (every value, every body), without that check.
    """
    if input_format(path) == "toml":
        from engsim.io.toml_input import read_toml
        return read_toml(path, check=check)
    from engsim.io.legacy import read_legacy
    return read_legacy(path, check=check)


def write_input(system, path, fmt: str | None = None) -> None:
    """Write ``system`` in ``fmt`` (``"toml"``/``"legacy"``, default from the extension)."""
    fmt = fmt or input_format(path)
    if fmt == "toml":
        from engsim.io.toml_input import write_toml
        write_toml(system, path)
    else:
        from engsim.io.legacy import write_legacy
        write_legacy(system, path)


def __getattr__(name):
    if name in _LAZY:
        import importlib
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value  # once
        return value
    raise AttributeError(f"module 'engsim.io' has no attribute {name!r}")

"""``engsim convert``: ENGSIM legacy input <-> engsim TOML, and a mount table (.csv, .xlsx) with its
engine file to engsim TOML."""

from __future__ import annotations

from pathlib import Path

from engsim.cli.common import UsageError, add_input, add_output, add_units, load, wrote

__all__ = ["register", "run"]


def register(subparsers):
    """Add ``convert`` and its options to the top parser's ``subparsers``."""
    p = subparsers.add_parser("convert", help="convert between ENGSIM legacy input and engsim TOML; a mount table "
                                              "(.csv, .xlsx) with --engine to engsim TOML")
    add_input(p)
    add_output(p, "output file (*.toml for TOML, anything else legacy)", required=True)
    p.add_argument("--to", choices=("toml", "legacy"), help="output format (default: from the extension)")
    add_units(p, default=None, help="unit system of TOML output (default SI); for a mount table also the table's "
                                    "units when it has no units row (default: the units row's, else SI)")
    p.add_argument("--engine", metavar="ENGINE.toml",
                   help="with a mount table (.csv, .xlsx): the engine file ([engine], up, crank_axis, ...; "
                        "no [[mounts]])")
    p.add_argument("--sheet", help="with an .xlsx mount table: the sheet (default: the first)")
    p.set_defaults(func=run)


def run(args) -> int:
    """Read the input (or the mount table and its engine file) and write it in the other format."""
    from engsim.io import input_format, write_input
    from engsim.analysis.linear import check_system
    from engsim.io.spreadsheet import TABLE_SUFFIXES, system_from_table
    from engsim.io.toml_input import write_toml
    table = args.input and not args.example and Path(args.input).suffix.lower() in TABLE_SUFFIXES
    if table:  # a mount table (CSV, XLSX) + the engine file -> engsim TOML
        if not args.engine:
            raise UsageError(f"convert {args.input}: a mount table needs --engine ENGINE.toml (the [engine] "
                             "table and top-level keys, without [[mounts]])")
        system, units = system_from_table(args.input, args.engine, units=args.units, sheet=args.sheet,
                                          check=check_system)
    else:
        if args.engine or args.sheet:
            raise UsageError("--engine and --sheet go with a mount table (.csv or .xlsx) input")
        system, units = load(args), args.units or "SI"
    fmt = args.to or input_format(args.output)
    if fmt != "toml":  # what the legacy format cannot hold is refused (exit 2), never dropped
        from engsim.errors import ModelError, OptionError
        from engsim.io.legacy import TOML_HINT, check_legacy
        try:
            check_legacy(system)
        except (ModelError, OptionError) as exc:
            text = " ".join(str(exc).split()).replace(TOML_HINT, "write it as TOML instead (-o OUT.toml)")
            raise UsageError(f"convert -o {args.output}: {text}") from None
    crank = None if table else _crank_table(args)
    if fmt == "toml":
        if crank is None:
            write_toml(system, args.output, units=units)
        else:
            from engsim.io.atomic import write_text_atomic
            from engsim.io.toml_input import format_toml
            write_text_atomic(args.output, format_toml(system, units=units) + _crank_text(crank, args, units))
    else:
        if crank is not None:
            import warnings

            from engsim.errors import InputWarning
            warnings.warn(f"{args.output}: the legacy format has no crank train: the input's [crank_train] is not "
                          "kept (write TOML to keep it)", InputWarning, stacklevel=2)
        write_input(system, args.output, "legacy")
    wrote([args.output])  # like every command that writes a file, it names what it wrote
    return 0


#: Keys of [crank_train] (and its tables) that carry a length: their power of the length unit.
_LENGTH_POWER = {"stroke": 1, "con_rod": 1, "bore": 1, "crank_centre": 1, "cylinder_pitch": 1, "bank_stagger": 1,
                 "offset": 1, "position": 1, "mass_radius": 1, "rotating_inertia": 2}


def _crank_table(args):
    """``(table, input folder, input units)`` of the input's [crank_train] (None: a legacy input or none)."""
    import tomllib

    from engsim.cli.common import input_path
    from engsim.io import input_format
    path = input_path(args)
    if input_format(path) != "toml":
        return None
    doc = tomllib.loads(path.read_text(encoding="utf-8"))
    table = doc.get("crank_train")
    return None if table is None else (table, path.resolve().parent, doc.get("units", "SI"))


def _scaled(key, value, factor):
    """``value`` in the output's length unit (``factor`` = output units per input unit)."""
    power = _LENGTH_POWER.get(key)
    if power is None or isinstance(value, bool):
        return value
    if factor == 1.0:
        return value
    if isinstance(value, list):
        return [v * factor ** power if isinstance(v, (int, float)) else v for v in value]
    return value * factor ** power if isinstance(value, (int, float)) else value


def _toml_value(value) -> str:
    from engsim.io.toml_input import toml_string
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return toml_string(value)
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + " }"
    return "[" + ", ".join(_toml_value(v) for v in value) + "]"


def _table_lines(name, table, array, factor, where) -> list:
    """The TOML lines of ``table`` (``[name]`` or ``[[name]]``), its sub-tables after its keys; a ``pressure``
    path rewritten by ``where``, lengths scaled by ``factor``."""
    out = ["", f"[[{name}]]" if array else f"[{name}]"]
    subs = []
    for key, value in table.items():
        if isinstance(value, dict):
            subs.append((key, value, False))
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            subs += [(key, v, True) for v in value]
        elif key == "pressure" and isinstance(value, str):
            out.append(f"pressure = {_toml_value(where(value))}")
        else:
            out.append(f"{key} = {_toml_value(_scaled(key, value, factor))}")
    for key, value, arr in subs:
        out += _table_lines(f"{name}.{key}", value, arr, factor, where)
    return out


def _crank_text(crank, args, units) -> str:
    """The input's [crank_train] as TOML for the output: in its unit system, pressure paths relative to it."""
    import os

    from engsim.model import units as units_table
    table, folder, in_units = crank
    e_in = units_table.EXPONENTS.get(in_units, units_table.EXPONENTS["SI"])["length"]
    e_out = units_table.EXPONENTS[units]["length"]
    factor = float(f"1e{e_in - e_out}")  # a file value times 10^e is SI
    out_dir = Path(args.output).resolve().parent

    def where(value):
        source = Path(value) if Path(value).is_absolute() else folder / value
        try:
            return Path(os.path.relpath(source, out_dir)).as_posix()
        except ValueError:  # another drive: the absolute path
            return source.as_posix()

    lines = _table_lines("crank_train", table, False, factor, where)
    lines[1] += "  # copied from the input: its lengths in this file's units, pressure tables relative to it"
    return "\n".join(lines) + "\n"

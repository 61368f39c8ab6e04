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
        from engsim.io.legacy import check_legacy
        try:
            check_legacy(system)
        except (ModelError, OptionError) as exc:
            raise UsageError(f"convert -o {args.output}: {' '.join(str(exc).split())}") from None
    if fmt == "toml":
        write_toml(system, args.output, units=units)
    else:
        write_input(system, args.output, "legacy")
    wrote([args.output])  # like every command that writes a file, it names what it wrote
    return 0

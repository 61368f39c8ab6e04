"""``engsim calibrate``: fit mount rates, inertia, ... to measured modes (exit 0 converged, unique and
explaining the data; 1 not, or ``--verify`` failed; 2 bad input)."""

from __future__ import annotations

import sys
from pathlib import Path

from engsim.cli.common import UsageError, add_input, add_json, input_path, load, verify_written, wrote

__all__ = ["register", "run"]


def register(subparsers):
    """Add ``calibrate`` and its options to the top parser's ``subparsers``."""
    p = subparsers.add_parser("calibrate", help="fit mount rates, inertia, ... to measured modes (exit 0 converged, "
                                                "unique and explaining the data; 1 not converged, underdetermined, "
                                                "chi^2 test failed or --verify failed; 2 bad input)")
    add_input(p)
    p.add_argument("--measured", required=True,
                   help="measured-data file (TOML): [[modes]], [points], [[calibration.parameters]]")
    p.add_argument("-o", "--output", required=True,
                   help="calibrated model, an ordinary engsim TOML input in the input's units (*.toml)")
    add_json(p, help="print one JSON object instead of the report")
    p.add_argument("--plot", metavar="FILE", help="measured/start/calibrated frequencies and singular values (.png or .svg)")
    p.add_argument("--verify", action="store_true",
                   help="run the calibrated model through engsim verify (MuJoCo); exit 1 if it fails")
    p.set_defaults(func=run)


def run(args) -> int:
    """Calibrate, write the model (also when not converged or not unique: the report says so), report."""
    from engsim.cli.progress import Progress
    from engsim.io import input_units
    from engsim.io.measured import read_measured
    from engsim.io.toml_input import write_toml
    from engsim.report import calibrate as report
    from engsim.report.jsonout import to_json
    from engsim.studies.calibrate import calibrate
    if Path(args.output).suffix.lower() != ".toml":
        raise UsageError(f"-o {args.output}: the calibrated model is an engsim TOML input; name it *.toml")
    if args.plot and Path(args.plot).suffix.lower() not in report.PLOT_FORMATS:
        raise UsageError(f"--plot {args.plot}: use a .png or .svg extension")
    path = input_path(args)
    system = load(args)
    units = input_units(path)
    measured = read_measured(args.measured, system, units=units)  # every check before any work
    progress = Progress("calibrate")
    try:
        result = calibrate(system, measured, progress=progress)
    finally:
        progress.close()
    write_toml(result.system, args.output, units=units)
    written = [args.output]
    if args.plot:
        written.append(report.plot_calibration(result, args.plot))
    verified, failures = verify_written(result.system) if args.verify else (None, ())
    if args.json:
        sys.stdout.write(to_json(report.to_dict(result, verified=verified)))
    else:
        sys.stdout.write(report.format_text(result, verified=verified, verify_failures=failures))
    wrote(written)
    return 0 if (result.converged and result.consistent and not result.underdetermined
                 and verified is not False) else 1

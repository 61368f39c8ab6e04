"""``engsim batch``: many inputs and design studies, locally or on a Dask cluster (exit 1 if a case failed),
and ``--report``: index.html over the batch and the worst cases' design reports."""

from __future__ import annotations

import re
import sys
import time
from pathlib import Path

from engsim.cli.common import Parser, UsageError, add_case, add_gl, add_sim_options, command_line, wrote
from engsim.cli.flags import translate

__all__ = ["register", "run"]

#: Summary columns ``--report-sort`` can rank by (f1_hz, mode3_dominant_ke_percent, static_z, ...).
REPORT_SORT = re.compile(r"min_dominant_ke_percent|f\d+_hz|mode\d+_dominant_ke_percent|"
                         r"static_(x|y|z|thetax|thetay|thetaz)|verify_max_rel_error|"
                         r"(q\d+_)?(transmitted_force_n|loss_peak_hz|max_order_mount_force_n)")


def register(subparsers):
    """Add ``batch`` and its options to the top parser's ``subparsers``."""
    from engsim.model.system import DEFAULT_STATIC_RATIO
    p = subparsers.add_parser("batch", help="many inputs and design studies, locally or on a Dask cluster (exit 1 "
                                            "if a case failed)")
    p.add_argument("inputs", nargs="*", help="input files or globs (legacy and TOML mixed)")
    p.add_argument("--study", action="append", help="design-study TOML file (DOE / Monte Carlo); repeatable")
    p.add_argument("-o", "--output", required=True, help="results folder")
    p.add_argument("--verify", action="store_true", help="also run the MuJoCo cross-validation per case")
    p.add_argument("--frf", action="store_true", help="with --verify: also the forced-response check per case")
    p.add_argument("--animate", action="store_true", help="also write the mode videos per case")
    add_sim_options(p, verifying=True)
    p.add_argument("--rtol", type=float, default=1e-3, help="with --verify: pass threshold (default 1e-3)")
    p.add_argument("--ratio", type=float, default=None,
                   help="dynamic/static stiffness ratio of the static deflection: replaces each file's static_ratio, "
                        f"not a mount's own (default: the file's, else {DEFAULT_STATIC_RATIO}), as engsim solve")
    p.add_argument("--resume", action="store_true", help="skip the cases already in results.jsonl")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the results already in the folder (without --resume or --overwrite, a folder "
                        "that holds results is refused)")
    p.add_argument("--results", choices=("full", "summary"), default="full",
                   help="what the batch writes: full (default: results.jsonl, summary.csv, summary.parquet, "
                        "summary.json) or summary (summary.json alone: the statistics of a fresh run of one "
                        "--study, in memory that does not grow with its cases)")
    p.add_argument("--scheduler", help="tcp://HOST:8786 (a Dask scheduler) or local:N (a local Dask cluster)")
    p.add_argument("--workers", type=int, help="local process pool size (default: all cores)")
    add_gl(p, help="GL backend for --animate")
    p.add_argument("--report", action="store_true",
                   help="also write index.html over the batch (summary statistics, a sortable table of the cases)")
    p.add_argument("--report-cases", type=int, metavar="N",
                   help="with --report: a design report (reports/KEY.html) for each of the N worst cases")
    p.add_argument("--report-sort", metavar="COLUMN",
                   help="with --report: the summary column that ranks the cases (default min_dominant_ke_percent, "
                        "the worst-decoupled mode; or f1_hz, mode3_dominant_ke_percent, static_z, a study's "
                        "[[quantities]] column such as transmitted_force_n, ...)")
    p.add_argument("--report-worst", choices=("low", "high"),
                   help="with --report: which end of --report-sort is worse (default: low; high for static_*, "
                        "verify_max_rel_error and the forces *_force_n)")
    add_case(p)
    p.set_defaults(func=run)


def _flags() -> dict:
    """The batch command's flags by ``dest`` (to say the library's ``resume=True`` as ``--resume``)."""
    sub = Parser(prog="engsim").add_subparsers(parser_class=Parser)
    register(sub)
    return sub.choices["batch"].flags


def _files(args) -> list:
    """The input files of the globs (a plain name that does not exist: recorded as a failed case)."""
    import glob
    files = []
    for pattern in args.inputs or []:
        matches = sorted(glob.glob(pattern, recursive=True))
        if not matches and not any(c in pattern for c in "*?["):
            matches = [pattern]
        if not matches:
            raise UsageError(f"no file matches {pattern!r}")
        files += matches
    return files


def _check_report(args):
    """``--report``'s options, checked before the batch runs."""
    if not args.report and (args.report_cases or args.report_sort or args.report_worst):
        raise UsageError("--report-cases, --report-sort and --report-worst need --report")
    if args.report_sort and not REPORT_SORT.fullmatch(args.report_sort):
        raise UsageError(f"--report-sort {args.report_sort!r}: expected a numeric summary column: "
                         "min_dominant_ke_percent (default), f<N>_hz, mode<N>_dominant_ke_percent, "
                         "static_x .. static_thetaz, verify_max_rel_error or a study's [[quantities]] column "
                         "(transmitted_force_n, loss_peak_hz, max_order_mount_force_n)")
    if args.report_cases is not None and args.report_cases < 0:
        raise UsageError(f"--report-cases must be >= 0, got {args.report_cases}")
    if args.report_cases:
        from engsim.cli.report import select_report_gl
        select_report_gl(args)  # the case reports' axes picture


def _options(args, files, studies):
    """The :class:`~engsim.studies.batch.BatchOptions` of the flags; an unknown ``--case`` is bad usage."""
    from engsim.studies import batch
    vopts = None
    if args.verify:
        from engsim.sim.verify import VerifyOptions
        vopts = VerifyOptions(mounts=args.mounts, rtol=args.rtol, timestep=args.timestep, integrator=args.integrator,
                              ratio=args.ratio,  # as verify's: None is each file's own
                              frf=args.frf, frf_excitation="torque:crank")  # about each file's crank_axis
    options = batch.BatchOptions(ratio=args.ratio, verify=vopts, animate=args.animate, case=args.case)
    if args.case:  # checked on the studies' systems and the first file
        from engsim.workflows.inputs import read_input
        systems = [st.system(0) for st in studies]
        systems += [read_input(files[0])] if files and Path(files[0]).is_file() else []
        for system in systems:
            system.load_case(args.case)
    return options


def _summary_text(summary, output, results="full") -> str:
    """The closing summary on stdout: counts, the files written, the frequency statistics and targets."""
    files = ("" if results == "summary" else "results.jsonl, summary.csv, "
             + ("summary.parquet, " if (Path(output) / "summary.parquet").is_file() else ""))
    o = [f"batch: {summary.total} cases, {summary.done} run, {summary.skipped} already done, {summary.failed} failed, "
         f"{summary.seconds:.1f} s -> {output}/{files}summary.json", ""]
    if summary.stats:
        o.append(f"{'mode':>6} {'min Hz':>9} {'p5':>9} {'median':>9} {'p95':>9} {'max Hz':>9}")
        for name, st in summary.stats.items():
            o.append(f"{name[4:-3]:>6} {st['min']:9.3f} {st['p5']:9.3f} {st['median']:9.3f} {st['p95']:9.3f} {st['max']:9.3f}")
    if summary.quantities:
        o.append(f"{'quantity':<28} {'min':>11} {'p5':>11} {'median':>11} {'p95':>11} {'max':>11}")
        for name, st in summary.quantities.items():
            o.append(f"{name:<28} " + " ".join(f"{st[k]:11.5g}" for k in ("min", "p5", "median", "p95", "max")))
    for name, share in summary.targets.items():
        val = share["all_modes"] if isinstance(share, dict) else share
        o.append(f"target {name}: {val * 100:.1f} % of cases")
    return "\n".join(o) + "\n"


def run(args) -> int:
    """Run the batch (every check first), print its summary and write ``--report``'s pages."""
    from engsim.cli.malloc import keep_freed_memory
    from engsim.cli.progress import Progress
    from engsim.studies import batch
    keep_freed_memory()  # the command's process: a library call leaves malloc as it is
    from engsim.studies.design import read_study
    if args.resume and args.overwrite:
        raise UsageError("--resume and --overwrite exclude each other: --resume adds to the results in the folder, "
                         "--overwrite replaces them")
    files = _files(args)
    studies = [read_study(p) for p in args.study or []]
    if not files and not studies:
        raise UsageError("nothing to run: give input files/globs and/or --study FILE")
    _check_report(args)
    if args.results == "summary" and args.report:
        raise UsageError("--report needs the per-case results: run it without --results summary")
    if args.animate:
        from engsim.render.gl import select_gl
        select_gl(args.gl)
    executor = batch.make_executor(args.scheduler, args.workers)
    bar = Progress("batch")

    def progress(done, failed, total, rate):
        bar(done, total, "cases", f"({failed} failed, {rate:.3g} cases/s)")

    options = _options(args, files, studies)
    from engsim.workflows.batch import run_batch  # after select_gl: it may bring MuJoCo in
    try:
        summary = run_batch(args.output, files=files, studies=studies, options=options, executor=executor,
                            resume=args.resume, overwrite=args.overwrite, progress=progress, results=args.results)
    except batch.BatchWriteError as exc:  # could not be completed (exit 1), not bad input
        bar.close()
        sys.stderr.write(f"error: batch could not be completed: {translate(str(exc), _flags())}\n")
        return 1
    finally:
        executor.close()
        bar.close()
    sys.stdout.write(_summary_text(summary, args.output, args.results))
    if args.report:
        _report(args, files, studies, options)
    return 1 if summary.failed else 0


def _case_reports(args, out, keys, files, studies, options) -> tuple:
    """The design report of each case in ``keys`` (reports/KEY.html): ``(paths, index links)``."""
    import hashlib

    from engsim.cli.progress import Progress
    from engsim.io.atomic import write_text_atomic
    from engsim.report import html
    from engsim.studies import batch
    from engsim.util.version import ENGSIM_VERSION
    from engsim.workflows.report import build_report
    written, links = [], []
    cases = batch.case_systems(out, files=files, studies=studies, options=options)
    ropts = html.ReportOptions(ratio=args.ratio, verify=options.verify, case=getattr(options, "case", None),
                               excitations=("torque:crank",))  # about each file's crank_axis
    progress = Progress("report")
    try:
        for i, key in enumerate(keys):
            load, source, label = cases[key]
            progress(i, len(keys), label)
            src = Path(source)
            digest = hashlib.sha256(src.read_bytes()).hexdigest() if src.is_file() else ""
            name = src.name if label == src.name else f"{src.name}, case {label}"
            prov = html.Provenance(version=ENGSIM_VERSION, input_name=name, input_sha256=digest,
                                   date=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
                                   command=command_line(args))
            path = out / "reports" / f"{key}.html"
            text, _ = build_report(load(), options=ropts, prov=prov)
            write_text_atomic(path, text)
            written.append(path)
            links.append((key, f"reports/{key}.html"))
        progress(len(keys), len(keys), "done")
    finally:
        progress.close()
    return written, links


def _report(args, files, studies, options):
    """``engsim batch --report``: index.html over the batch, and the N worst cases' design reports."""
    from engsim.report import html
    out = Path(args.output)
    sort = args.report_sort or html.DEFAULT_SORT
    worst = args.report_worst or ("high" if sort.startswith(("verify_", "static_")) or sort.endswith("_force_n")
                                  else "low")
    written, links = [], []
    n = args.report_cases or 0
    if n:
        keys = html.ranked_keys(out, sort=sort, worst=worst)[:n]
        written, links = _case_reports(args, out, keys, files, studies, options)
    index = html.write_batch_index(out, sort=sort, worst=worst, case_reports=links, command=command_line(args),
                                   title=f"engsim batch: {out.name}")
    written.append(index.path)
    sys.stderr.write(f"batch report: {index.rows} of {index.cases} cases in the index, ranked by {sort} "
                     f"({'highest' if worst == 'high' else 'lowest'} worst); {len(links)} case reports\n")
    wrote(written)


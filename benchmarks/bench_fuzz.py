"""Fuzz at scale: the generator of tests/test_fuzz.py on 20,000 (or more) hostile inputs.

Prints the counts the issue asks for: tracebacks, hangs, invalid inputs
accepted, NaN/Infinity in successful output, plus messages that do not name
file, line, field and fix, errors on the wrong line, meaning-preserving edits
that changed the result, and CLI runs that disagree with the in-process ones.
A case is a hang when it runs longer than ``--hang`` seconds (it is stopped
by an alarm).  Not a test: ``python benchmarks/bench_fuzz.py [N] [--seed S] [--bulk-from 1]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import signal
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import test_fuzz as fuzz  # noqa: E402


class _Hang(BaseException):
    """Raised by the alarm inside a case that runs too long (not an Exception: the runner must not catch it)."""


def _alarm(signum, frame):
    raise _Hang()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("n", nargs="?", type=int, default=20_000, help="cases (default 20000)")
    p.add_argument("--seed", type=int, default=fuzz.SEED + 1, help="generator seed (default: not the suite's)")
    p.add_argument("--hang", type=float, default=fuzz.HANG_S, help="seconds after which a case is a hang")
    p.add_argument("--cli-every", type=int, default=fuzz.CLI_EVERY, help="every k-th case also through the CLI")
    p.add_argument("--bulk-from", type=int, default=None,
                   help="[[mounts]] count from which the TOML reader's bulk paths read a file (default: the "
                        "reader's, 256; 1: every fuzz file, whose few mounts otherwise take the general reader)")
    args = p.parse_args(argv)
    if args.bulk_from is not None:
        from engsim.io import toml_input
        toml_input._SCAN_MIN_MOUNTS = args.bulk_from

    signal.signal(signal.SIGALRM, _alarm)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        runner, report = fuzz.Runner(Path(folder)), fuzz.Report()
        for k, case in enumerate(fuzz.generate(args.n, args.seed)):
            signal.setitimer(signal.ITIMER_REAL, args.hang)
            try:
                runner.run(case, report, cli=args.cli_every > 0 and k % args.cli_every == 0)
            except _Hang:
                report.fail("hang", case, f"over {args.hang} s")
            finally:
                signal.setitimer(signal.ITIMER_REAL, 0)
    wall = time.perf_counter() - t0

    print(f"machine: {platform.machine()}, {os.cpu_count()} CPUs, {platform.platform()}, "
          f"Python {platform.python_version()}")
    print(f"{report.n} hostile inputs (seed {args.seed}) in {wall:.1f} s "
          f"({1e3 * wall / max(report.n, 1):.1f} ms per case, slowest {report.slowest_s:.3f} s)")
    print("expected:  " + ", ".join(f"{k} {v}" for k, v in sorted(report.counts.items())))
    print("outcomes:  " + ", ".join(f"{k} {v}" for k, v in sorted(report.outcomes.items())))
    for kind in fuzz.FAILURE_KINDS:
        items = report.failures.get(kind, [])
        print(f"{kind:>26}: {len(items)}")
        for d in items[:3]:
            print(f"{'':>28}{d[:160]}")
    return 1 if report.failures else 0


if __name__ == "__main__":
    sys.exit(main())

"""Batch memory: peak resident memory and time per case of large Monte Carlo studies, whole process.

Runs ``engsim batch --study`` on the bundled example's rates (+-15 %, normal) with ``--results summary``
for 1,000,000 and 10,000,000 cases (and ``--results full`` for 1,000,000 cases; ``--full-10m`` also for
10,000,000: about 12 GB of output), each in a process of its own, and prints each one's peak resident
memory (the kernel's ``ru_maxrss`` of that process) and time per case, with the ratio of 10M's time per
case to 1M's.  Goals: peak RSS <= 300 MB with ``--results summary`` and <= 500 MB with ``--results full``,
the same for 10M; 10M's time per case within 1.2x of 1M's.

A study of more than ``engsim.io.limits.MAX_STUDY_CASES`` cases is refused by ``read_study``: the
benchmark's processes raise that limit for the run (the cases are generated chunk by chunk).
Not a test: ``python benchmarks/bench_batch_memory.py [--quick] [--full-10m]`` (``--quick``: 100,000
and 1,000,000 cases).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

STUDY = """example = "v6-diesel"
[monte_carlo]
samples = {n}
seed = 42
distribution = "normal"
rate_tolerance_percent = 15
"""

#: The command line, in a process whose study limit admits the run's size.
RUN = ("import sys, engsim.io.limits as L; L.MAX_STUDY_CASES = max(L.MAX_STUDY_CASES, {n}); "
       "from engsim.cli import main; sys.exit(main(sys.argv[1:]))")


def run(n, results, tmp) -> tuple:
    """``(seconds, peak RSS bytes)`` of one whole ``engsim batch --study`` process of ``n`` cases."""
    study = Path(tmp) / f"mc{n}.toml"
    study.write_text(STUDY.format(n=n))
    out = Path(tmp) / f"out-{results}-{n}"
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", RUN.format(n=n), "batch", "--study", str(study), "-o", str(out),
                             "--results", results], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    err = proc.stderr.read()
    _, status, usage = os.wait4(proc.pid, 0)
    seconds = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"batch of {n} cases failed (exit {proc.returncode}): {err.decode()[-2000:]}")
    shutil.rmtree(out, ignore_errors=True)  # 10M full outputs would fill the disk of the next runs
    return seconds, usage.ru_maxrss * 1024  # ru_maxrss is in KiB on Linux


def main(argv):
    quick = "--quick" in argv
    small, large = (100_000, 1_000_000) if quick else (1_000_000, 10_000_000)
    plan = [(small, "summary"), (large, "summary"), (small, "full")]
    if "--full-10m" in argv:
        plan.append((large, "full"))
    print(f"{os.cpu_count()} cores; load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}; "
          f"free disk {shutil.disk_usage(tempfile.gettempdir()).free / 1e9:.0f} GB")
    per_case = {}
    with tempfile.TemporaryDirectory() as tmp:
        for n, results in plan:
            seconds, rss = run(n, results, tmp)
            per_case[(n, results)] = seconds / n
            goal = 300 if results == "summary" else 500
            print(f"{n:>11,} cases --results {results:<7}: {seconds:7.1f} s, {seconds / n * 1e6:6.2f} us per case, "
                  f"peak RSS {rss / 1e6:6.0f} MB (goal <= {goal} MB)")
    ratio = per_case[(large, "summary")] / per_case[(small, "summary")]
    print(f"time per case, {large:,} / {small:,} cases (--results summary): {ratio:.2f} (goal <= 1.2)")


if __name__ == "__main__":
    main(sys.argv[1:])

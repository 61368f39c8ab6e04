"""Whole-process speed of `engsim verify` on the bundled examples, against the same process's imports and
against the verifier before the CI-gate work (commit e9ccc5a, exported from git), in the same run.

Prints the median of N runs (default 9) of: `engsim verify --example v6-diesel`, the same for
`v6-diesel-cradle`, a process that only imports what the command imports (the difference is what the
checks themselves cost), and both commands at the baseline commit with their ratio.  Targets: v6-diesel at
most 0.7 s, the cradle at most 1.5 s (median, whole process).  Not a test:
`python benchmarks/bench_verify_speed.py [N]`.

The processes run as an installed engsim does: with its bytecode cached (pip compiles it at install).  A
PYTHONDONTWRITEBYTECODE in the environment (set on some development machines) is removed for them, and one
warm-up run of each command, not counted, writes the cache: without it every run compiles engsim's ~30
modules from source, 0.1 s here.
"""

from __future__ import annotations

import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time

from _baseline import export  # benchmarks/ is the script folder

#: The verifier before the CI-gate work (clusters, exact statics, --mjcf).
BASELINE = "e9ccc5a"

IMPORTS = "import engsim.cli, engsim.sim.verify, engsim.report.verify, engsim.analysis.operating_point, mujoco"


def _env(extra=None):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env.update(extra or {})
    return env


def _median(argv, n, env=None):
    env = _env() if env is None else env
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd="/", env=env)  # warm-up
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd="/", env=env)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), min(times), max(times)


def main(argv):
    import mujoco
    import numpy
    import scipy
    n = int(argv[0]) if argv else 9
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"mujoco {mujoco.__version__}, numpy {numpy.__version__}, scipy {scipy.__version__}")
    cli = [sys.executable, "-m", "engsim", "verify", "--example"]
    imports = _median([sys.executable, "-c", IMPORTS], n)
    with tempfile.TemporaryDirectory() as old:
        have_old = export(BASELINE, old)
        env_old = _env({"PYTHONPATH": old})
        for example, target in (("v6-diesel", 0.7), ("v6-diesel-cradle", 1.5)):
            whole = _median(cli + [example], n)
            print(f"engsim verify --example {example}: median {whole[0]:.2f} s (min {whole[1]:.2f}, max {whole[2]:.2f};"
                  f" target {target} s); imports alone median {imports[0]:.2f} s; the checks {whole[0] - imports[0]:.2f} s")
            if have_old:
                base = _median(cli + [example], n, env_old)
                print(f"  baseline {BASELINE}: median {base[0]:.2f} s; now / baseline {whole[0] / base[0]:.2f}")


if __name__ == "__main__":
    main(sys.argv[1:])

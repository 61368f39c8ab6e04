"""Batch speed: a 100,000-sample Monte Carlo (analytic only) and a verification batch.

1. Monte Carlo of the bundled example's rates (+-15 %, normal, 100,000 samples):
   the vectorized solve alone (assembly, eigen-solution, KE table, static
   deflection, statistics) and the whole `run_batch` (plus streaming 100,000
   JSON lines, the CSV/JSON summaries).
2. A 200-case Monte Carlo batch with `--verify` (the MuJoCo cross-validation
   per case): local process pool on all cores vs one process, cases per
   second, and the parallel efficiency (speed-up / cores).
Not a test: `python benchmarks/bench_batch.py [N_VERIFY]`.
"""

from __future__ import annotations

import os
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


def main(n_verify=200):
    from engsim.analysis import kernel
    from engsim.studies import batch
    from engsim.studies.design import read_study
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "mc.toml").write_text(STUDY.format(n=100_000))
        t0 = time.perf_counter()
        study = read_study(tmp / "mc.toml")
        t_gen = time.perf_counter() - t0
        t0 = time.perf_counter()
        kernel.solve_batch(study.arrays)
        t_solve = time.perf_counter() - t0
        t0 = time.perf_counter()
        summary = batch.run_batch(tmp / "mc", studies=[study])
        t_batch = time.perf_counter() - t0
        print(f"{os.cpu_count()} cores")
        print(f"Monte Carlo 100,000 samples: generate {t_gen:.2f} s; vectorized solve {t_solve:.2f} s; "
              f"whole run_batch with results.jsonl + summaries {t_batch:.2f} s (failed {summary.failed})")

        (tmp / "v.toml").write_text(STUDY.format(n=n_verify))
        study = read_study(tmp / "v.toml")
        times = {}
        for workers in (1, os.cpu_count() or 1):
            t0 = time.perf_counter()
            with batch.LocalExecutor(workers) as ex:
                s = batch.run_batch(tmp / f"v{workers}", studies=[study], verify=True, executor=ex)
            times[workers] = time.perf_counter() - t0
            print(f"{n_verify} cases with --verify, {workers} process(es): {times[workers]:.1f} s, "
                  f"{n_verify / times[workers]:.2f} cases/s (failed {s.failed})")
        w = max(times)
        print(f"parallel speed-up {times[1] / times[w]:.2f} on {w} cores, efficiency {times[1] / times[w] / w * 100:.0f} %")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 200)

"""Batch speed against the bare numpy reference: a 100,000-sample Monte Carlo, whole process.

The reference (:func:`bench_batch.baseline`, written independently of engsim's kernel: the
stiffness matrices as one matrix product, ``np.linalg.eigh`` of the Cholesky-transformed matrices,
the KE shares) and the whole ``engsim batch --study`` process (imports, study, solve, outputs) with
``--results full`` (results.jsonl, summary.csv, summary.parquet, summary.json) and with
``--results summary`` (summary.json alone), each the best of three runs in this process; both ratios
printed (targets: full <= 2.5, summary <= 1.6).
Not a test: ``python benchmarks/bench_batch_scale.py [SAMPLES]``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_batch import STUDY, baseline  # noqa: E402


def whole_process(study, out, results) -> float:
    """Seconds of one ``engsim batch --study`` process writing ``results`` into ``out``."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "engsim", "batch", "--study", str(study), "-o", str(out),
                    "--results", results], check=True, capture_output=True)
    return time.perf_counter() - t0


def main(n=100_000, repeat=3):
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "mc.toml").write_text(STUDY.format(n=n))
        times = {"reference": [], "full": [], "summary": []}
        for i in range(repeat):  # interleaved: a change in the machine's load falls on every side alike
            times["reference"].append(baseline(n))
            for mode in ("full", "summary"):
                times[mode].append(whole_process(tmp / "mc.toml", tmp / f"{mode}{i}", mode))
        best = {k: min(v) for k, v in times.items()}
        print(f"{os.cpu_count()} cores; load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        print(f"Monte Carlo {n:,} samples, best of {repeat}:")
        print(f"  bare numpy reference (GEMM assembly, eigh, KE):  {best['reference']:.3f} s")
        for mode, target in (("full", 2.5), ("summary", 1.6)):
            print(f"  engsim batch --study --results {mode:<7} (whole process): {best[mode]:.3f} s = "
                  f"{best[mode] / best['reference']:.2f} x the reference (target <= {target})")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 100_000)

"""Batch speed: a 100,000-sample Monte Carlo (analytic only) and a verification batch.

1. Monte Carlo of the bundled example's rates (+-15 %, normal, 100,000 samples):
   the pinned baseline (a bare numpy computation of the same frequencies and
   KE shares: stiffness matrices as one matrix product, ``np.linalg.eigh`` of
   the Cholesky-transformed matrices, the KE shares, in one process), the
   kernel alone, the whole ``run_batch``, and the whole ``engsim batch --study``
   process (imports, study, 100,000 JSON lines, CSV, Parquet, JSON summary),
   with its ratio to the baseline (target: 3 or less).
2. A 200-case Monte Carlo batch with `--verify` (the MuJoCo cross-validation
   per case): local process pool on all cores vs one process, cases per
   second, and the parallel efficiency (speed-up / cores).
Not a test: `python benchmarks/bench_batch.py [N_VERIFY]` (0: the Monte Carlo only).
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


def baseline(n=100_000, seed=42):
    """The pinned bare-numpy computation: frequencies and KE shares of n rate variants."""
    import numpy as np
    import engsim
    from engsim.analysis import linear
    from engsim.model.orientation import mount_rotation
    s = engsim.read_input(engsim.example_path("v6-diesel"))
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    rates0 = np.array([m.rates for m in s.mounts])
    nm = len(s.mounts)
    rates = rates0 * np.clip(1 + rng.normal(0, 0.05, (n, nm, 3)), 1e-6, None)
    basis = np.zeros((nm * 3, 36))
    for j, mt in enumerate(s.mounts):
        q = mount_rotation(mt.angles_deg)
        t = linear.point_transform(np.array(mt.position) - s.body.cg_array)
        for a in range(3):
            basis[3 * j + a] = (t.T @ np.outer(q[:, a], q[:, a]) @ t).ravel()
    k = (rates.reshape(n, -1) @ basis).reshape(n, 6, 6)
    m = linear.mass_matrix(s)
    li = np.linalg.inv(np.linalg.cholesky(m))
    w, y = np.linalg.eigh(li @ k @ li.T)
    v = li.T @ y
    num = v * (m @ v)
    ke = 100 * num / num.sum(axis=-2, keepdims=True)
    freq = np.sqrt(w) / (2 * np.pi)
    assert np.isfinite(freq).all() and np.isfinite(ke).all()
    return time.perf_counter() - t0


def main(n_verify=200):
    import subprocess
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
        t_base = min(baseline() for _ in range(3))
        t_cli = []
        for i in range(3):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "engsim", "batch", "--study", str(tmp / "mc.toml"), "-o",
                            str(tmp / f"cli{i}")], check=True, capture_output=True)
            t_cli.append(time.perf_counter() - t0)
        print(f"{os.cpu_count()} cores")
        print(f"Monte Carlo 100,000 samples: generate {t_gen:.2f} s; kernel {t_solve:.2f} s; "
              f"whole run_batch with results.jsonl + summaries {t_batch:.2f} s (failed {summary.failed})")
        print(f"baseline (bare numpy frequencies + KE, best of 3): {t_base:.2f} s")
        print(f"whole `engsim batch --study` process (best of 3): {min(t_cli):.2f} s = "
              f"{min(t_cli) / t_base:.1f} x the baseline (target <= 3)")

        if not n_verify:  # `bench_batch.py 0`: the Monte Carlo only
            return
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

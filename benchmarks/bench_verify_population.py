"""The verifier's pass rate on generated correct models (tests/population.py), and the slowest case.

Every model is correct by construction (MuJoCo is built from the same system), so the pass rate must be
100 %: a verifier that gates CI may give no false FAIL.  Prints one line per failure, the pass rate per
kind and in all, and the slowest case.  Not a test:

    python benchmarks/bench_verify_population.py [N] [SEED]     # default 320 models (40 of each kind), seed 2027
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from population import KIND_OPTIONS, population  # noqa: E402

from engsim.sim.verify import verify  # noqa: E402


def main(argv) -> int:
    n = int(argv[0]) if argv else 320
    seed = int(argv[1]) if len(argv) > 1 else 2027
    passed, total, slowest = Counter(), Counter(), (0.0, "")
    t_all = time.perf_counter()
    for kind, i, system in population(n, seed=seed):
        t0 = time.perf_counter()
        try:
            r = verify(system, **KIND_OPTIONS.get(kind, {}))
            ok, why = r.passed, "; ".join(r.failures)
        except Exception as exc:  # a check that could not be completed counts as a failure here
            ok, why = False, f"{type(exc).__name__}: {exc}"
        dt = time.perf_counter() - t0
        total[kind] += 1
        passed[kind] += ok
        if dt > slowest[0]:
            slowest = (dt, f"{kind} #{i} ({system.n_dof} DOF)")
        if not ok:
            print(f"FAIL {kind} #{i}: {why}", flush=True)
    for kind in total:
        print(f"{kind:10s} {passed[kind]}/{total[kind]}")
    print(f"passed {sum(passed.values())}/{sum(total.values())} in {time.perf_counter() - t_all:.0f} s; "
          f"slowest {slowest[1]}: {slowest[0]:.1f} s")
    return 0 if sum(passed.values()) == sum(total.values()) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

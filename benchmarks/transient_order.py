"""The order of ``engsim transient``'s RK4 runs against the exact solution of the linear model.

Three events on the bundled v6-diesel stiffened (every rate times 25, every viscous coefficient times 5: the
modes 5 times faster, 19-70 Hz, so that the step error stands above the floor below; linear mounts at their
static rates rate / 1.4, gravity off so that the rest pose is the start equilibrium; the loads times 25 too),
each at timesteps 2, 1 and 0.5 ms:

* a ramped couple (a tip-in: 0 to 2.5e-2 N*m about Y over 37.3 ms from 21.7 ms: corners off the step grid);
* a bump under one mount (``[[event.base_inputs]]``, mount1, compression, height 2.5e-6 m, length 0.3 m at
  10 m/s from 12.3 ms);
* a ground velocity jump (``[event.base]``: Z ramps 2.5e-6 m from 20.3 to 70.7 ms, jumps off the step grid).

The exact solution: ``z' = A z + G s, s' = W s`` (the inputs as solutions of a linear ODE: a ramp's
``(1, t)``, the bump's ``(1, cos, sin)``) advanced piece by piece with ``scipy.linalg.expm`` of the augmented
matrix, the velocity jumps added at their times; written here from M, C, K and each mount's transform
``A^T [I, -[r]x]``, not from engsim's transient code.  Amplitudes are small so that MuJoCo's geometric
nonlinearity (relative size ~ the rotation, ~1e-7) stays below the step error.  The error is the largest
difference over the run over the exact response's peak (translations and rotations each against their own).

Run: ``PYTHONPATH=. python benchmarks/transient_order.py`` (about 20 s).
"""

from __future__ import annotations

import sys
from pathlib import Path

# The exact solution and the three events are the test's (tests/test_transient_base_inputs.py), one home
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_transient_base_inputs import case_bump, case_jump, case_ramp, relative_error, rest_system  # noqa: E402


CASES = {"ramped couple": case_ramp, "bump under mount1": case_bump, "ground velocity jump": case_jump}


def main() -> int:
    system = rest_system()
    steps = (2e-3, 1e-3, 5e-4)
    print("| event | " + " | ".join(f"h = {h * 1e3:g} ms" for h in steps) + " | ratios |")
    print("| --- | " + " | ".join("---" for _ in steps) + " | --- |")
    for name, fn in CASES.items():
        errs = [relative_error(*fn(system, h)) for h in steps]
        ratios = ", ".join(f"{errs[i] / errs[i + 1]:.1f}" for i in range(len(errs) - 1))
        print(f"| {name} | " + " | ".join(f"{e:.2e}" for e in errs) + f" | {ratios} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

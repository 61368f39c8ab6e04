"""Static operating point speed (issue 11): one Newton equilibrium with mount curves, against the linear solve.

For each load case of the bundled ``v6-diesel-loaded`` example (progressive curves with stops, WOT first gear
and reverse) and the two-body cradle example with curves:

- ``equilibrium(..., modes=False)``: Newton alone (finite rotations, exact Jacobian, load stepping);
- ``equilibrium(...)``: Newton plus the static and dynamic tangents and their modes (general eigenproblem);
- the baseline, in the same process: ``engsim.solve`` of the same system (the whole linear analysis: modes,
  KE, axes, static deflection, mount forces), the cost of today's answer at rest.

Printed: best-of times and their ratio to the baseline.  Not a test: ``python benchmarks/bench_static.py``.
"""

from __future__ import annotations

import dataclasses
import os
import platform

import numpy as np

import engsim
from engsim.analysis import operating_point as opm
from engsim.model.system import LoadCase, MountCurve

from _timing import best_of  # benchmarks/ is the script folder


def cradle_with_curves():
    s = engsim.read_input(engsim.example_path("v6-diesel-cradle"))
    mounts = []
    for m in s.mounts:
        k0 = np.asarray(m.rates) / 1.4
        mounts.append(dataclasses.replace(m, curves=tuple(
            MountCurve(deflection=(-0.008, -0.003, 0.0, 0.003, 0.008),
                       force=(-k * 0.018, -k * 0.003, 0.0, k * 0.003, k * 0.018)) for k in k0)))
    case = LoadCase("launch", torque=(0.0, 1800.0, 0.0), acceleration_g=(-0.3, 0.0, 0.0))
    return dataclasses.replace(s, mounts=tuple(mounts), load_cases=(case,))


def main():
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
          f"numpy {np.__version__}")
    rows = []
    for label, system in (("v6-diesel-loaded", engsim.read_input(engsim.example_path("v6-diesel-loaded"))),
                          ("cradle + curves", cradle_with_curves())):
        base = best_of(lambda: engsim.solve(system), 30)
        for case in system.load_cases:
            op = opm.equilibrium(system, case)
            t_newton = best_of(lambda: opm.equilibrium(system, case, modes=False), 30)
            t_all = best_of(lambda: opm.equilibrium(system, case), 30)
            rows.append((label, case.name, op.iterations, t_newton, t_all, base))
    print(f"{'system':<18} {'case':<16} {'iter':>4} {'Newton ms':>10} {'+ modes ms':>11} {'solve ms':>9} "
          f"{'ratio':>6} {'ratio+modes':>12}")
    for label, name, it, tn, ta, b in rows:
        print(f"{label:<18} {name:<16} {it:4d} {1e3 * tn:10.2f} {1e3 * ta:11.2f} {1e3 * b:9.2f} {tn / b:6.2f} "
              f"{ta / b:12.2f}")


if __name__ == "__main__":
    main()

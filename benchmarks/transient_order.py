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

import dataclasses
import sys

import numpy as np
import scipy.linalg

import engsim
from engsim.analysis import linear
from engsim.model.event import BaseInput, Event, TimeTable
from engsim.model.system import LoadCase
from engsim.sim.transient import run_event

RATIO = 1.4  # the example's static ratio (its mounts give none)


def state_matrix(system):
    m, c, k = linear.mass_matrix(system), linear.viscous_damping_matrix(system), linear.stiffness_matrix(system) / RATIO
    n = len(m)
    minv = np.linalg.inv(m)
    return np.block([[np.zeros((n, n)), np.eye(n)], [-minv @ k, -minv @ c]]), minv


def mount_row(system, index, axis):
    """(6,) the mount's local deflection along ``axis`` per DOF of the (one) body: A^T [I, -[r]x]."""
    mt = system.mounts[index]
    a = np.asarray(mt.rotation, float)
    r = np.asarray(mt.position) - system.all_bodies[0].cg_array
    rx = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
    return np.concatenate([a.T, -a.T @ rx], axis=1)[axis]


def exact(a, pieces, jumps, times):
    """z (nt, n) at ``times`` for ``z' = a z + g s``, ``s' = w s`` on each piece ``(start, g, w, s_start)``
    (sorted; None g: free), and ``jumps`` {time: dz} added at their times; z(0) = 0."""
    n = len(a)
    marks = sorted(set([p[0] for p in pieces] + list(jumps)))
    z = np.zeros(n)
    out = np.zeros((len(times), n))
    t = 0.0
    piece, s = None, None

    def advance(z, s, tau):
        if tau <= 0:
            return z, s
        if piece is None or piece[1] is None:
            return scipy.linalg.expm(a * tau) @ z, s
        g, w = piece[1], piece[2]
        ns = len(s)
        big = np.zeros((n + ns, n + ns))
        big[:n, :n], big[:n, n:], big[n:, n:] = a, g, w
        e = scipy.linalg.expm(big * tau) @ np.concatenate([z, s])
        return e[:n], e[n:]

    for i, tn in enumerate(times):
        for tm in marks:
            if t < tm <= tn or (tm == 0 and t == 0 and i == 0):
                z, s = advance(z, s, tm - t)
                t = tm
                for p in pieces:
                    if p[0] == tm:
                        piece, s = p, (None if p[1] is None else np.array(p[3], float))
                if tm in jumps:
                    z = z + jumps[tm]
        z, s = advance(z, s, tn - t)
        t = tn
        out[i] = z
    return out


#: The rate and damping factors of the stiffened example.
STIFFEN = (25.0, 5.0)


def rest_system(stiffen=STIFFEN):
    v6 = engsim.read_input(engsim.example_path("v6-diesel"))
    mounts = tuple(dataclasses.replace(m, rates=tuple(stiffen[0] * np.array(m.rates)),
                                       viscous=tuple(stiffen[1] * np.array(m.viscous))) for m in v6.mounts)
    return dataclasses.replace(v6, mounts=mounts, load_cases=(LoadCase(name="rest", gravity=False),))


def case_ramp(system, h):
    t0, rise, peak = 0.0217, 0.0373, np.array([0.0, 2.5e-2, 0.0])
    torque = TimeTable(time=(0.0, t0, t0 + rise), value=((0, 0, 0), (0, 0, 0), tuple(peak)))
    r = run_event(system, Event(name="ramp", duration=0.3, timestep=h, torque=torque, start_case="rest"))
    a, minv = state_matrix(system)
    f = minv @ np.concatenate([np.zeros(3), peak])
    g_ramp = np.zeros((12, 2))
    g_ramp[6:, 1] = f / rise
    g_hold = np.zeros((12, 1))
    g_hold[6:, 0] = f
    pieces = [(0.0, None, None, None), (t0, g_ramp, np.array([[0.0, 0.0], [1.0, 0.0]]), (1.0, 0.0)),
              (t0 + rise, g_hold, np.zeros((1, 1)), (1.0,))]
    want = exact(a, pieces, {}, r.time)[:, :6]
    return r.displacement - r.displacement[0], want


def case_bump(system, h):
    height, length, speed, ts = 2.5e-6, 0.3, 10.0, 0.0123
    inp = BaseInput(mount="mount1", axis=0, height=height, length=length, speed=speed, start_time=ts)
    zero = TimeTable(time=(0.0,), value=((0.0, 0.0, 0.0),))
    r = run_event(system, Event(name="bump", duration=0.3, timestep=h, torque=zero, start_case="rest",
                                base_inputs=(inp,)))
    a, minv = state_matrix(system)
    mt = system.mounts[0]
    k, c = mt.rates[0] / RATIO, mt.viscous[0]
    w = 2 * np.pi * speed / length
    row = minv @ mount_row(system, 0, 0)
    g = np.zeros((12, 3))
    g[6:] = np.outer(row, 0.5 * height * np.array([k, -k, c * w]))
    wm = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -w], [0.0, w, 0.0]])
    pieces = [(0.0, None, None, None), (ts, g, wm, (1.0, 1.0, 0.0)), (ts + length / speed, None, None, None)]
    want = exact(a, pieces, {}, r.time)[:, :6]
    return r.displacement - r.displacement[0], want


def case_jump(system, h):
    t1, t2, rise = 0.0203, 0.0707, 2.5e-6
    base = TimeTable(time=(0.0, t1, t2), value=((0, 0, 0), (0, 0, 0), (0, 0, rise)))
    zero = TimeTable(time=(0.0,), value=((0.0, 0.0, 0.0),))
    r = run_event(system, Event(name="jump", duration=0.3, timestep=h, torque=zero, base=base, start_case="rest"))
    a, _ = state_matrix(system)
    dv = rise / (t2 - t1)
    j1, j2 = np.zeros(12), np.zeros(12)
    j1[8], j2[8] = -dv, dv  # relative velocity jumps along Z when the ground's velocity jumps by +-dv
    want = exact(a, [(0.0, None, None, None)], {t1: j1, t2: j2}, r.time)[:, :6]
    return r.displacement - r.ground @ np.hstack([np.eye(3), np.zeros((3, 3))]), want


def relative_error(got, want) -> float:
    """The largest error over the exact peak, translations and rotations each against their own (the worse)."""
    errs = []
    for cols in (slice(0, 3), slice(3, 6)):
        scale = np.abs(want[:, cols]).max()
        errs.append(np.abs(got[:, cols] - want[:, cols]).max() / scale)
    return max(errs)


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

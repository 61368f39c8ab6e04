"""Speed of `engsim verify` on the bundled examples (the engine alone, 6 DOF;
the engine on its cradle, 12 DOF) vs a naive alternative.

The naive alternative reaches the same 1e-4 frequency resolution with a plain
FFT: one Python `mj_step` loop from a generic initial state, long enough that
the FFT bin (1/T) is 1e-4 of the lowest frequency (T = 1 / (1e-4 * 4.47 Hz),
about 2240 s of simulated time, 2.2 million RK4 steps at 1 ms), then peak
picking on the six DOF spectra. Both run in this process; the ratio is printed.
Not a test: `python benchmarks/bench_verify.py [--skip-naive]`.
"""

from __future__ import annotations

import os
import platform
import sys
import time

import numpy as np


def main(skip_naive=False):
    t_import = time.perf_counter()
    import mujoco

    import engsim
    from engsim.sim import spec as mjcf
    from engsim.sim import rollout as simulate
    from engsim.sim import verify
    t_import = time.perf_counter() - t_import

    system = engsim.read_input(engsim.example_path("v6-diesel"))
    t0 = time.perf_counter()
    result = verify.verify(system)
    t_first = time.perf_counter() - t0
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        verify.verify(system)
        times.append(time.perf_counter() - t0)
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"mujoco {mujoco.__version__}")
    print(f"imports: {t_import:.2f} s")
    print(f"engsim verify (all checks), first call: {t_first:.2f} s; best of 3 more: {min(times):.2f} s; "
          f"passed={result.passed}")
    err = max(abs(m.rel_error) for m in result.modes)
    print(f"  worst per-mode frequency error {err:.1e}, worst blind error "
          f"{max(abs(m.blind_rel_error) for m in result.modes):.1e}")
    cradle = engsim.read_input(engsim.example_path("v6-diesel-cradle"))
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        res2 = verify.verify(cradle)
        times.append(time.perf_counter() - t0)
    print(f"engsim verify of the engine on its cradle ({cradle.n_dof} DOF), best of 3: {min(times):.2f} s; "
          f"passed={res2.passed}; worst per-mode error {max(abs(m.rel_error) for m in res2.modes):.1e}, "
          f"statics {res2.static.max_rel_error:.1e}")
    if skip_naive:
        return
    sol = engsim.solve(system)
    f_min = sol.frequencies_hz[0]
    duration = 1.0 / (1e-4 * f_min)
    model = mjcf.build_model(system, damping=False)
    data = mujoco.MjData(model)
    x0 = np.random.default_rng(0).normal(size=(1, 6)) * 1e-4
    mujoco.mj_setState(model, data, simulate.initial_states(model, system.body.cg, x0)[0], simulate.STATE_SPEC)
    nstep = int(duration / model.opt.timestep)
    rec = np.empty((nstep, 6))
    t0 = time.perf_counter()
    for i in range(nstep):
        mujoco.mj_step(model, data)
        rec[i, :3] = data.qpos[:3]
        rec[i, 3:] = data.qpos[4:7]
    spec = np.abs(np.fft.rfft(rec - rec.mean(axis=0), axis=0)).sum(axis=1)
    freqs = np.fft.rfftfreq(nstep, model.opt.timestep)
    peaks = [i for i in range(1, len(spec) - 1) if spec[i] > spec[i - 1] and spec[i] > spec[i + 1]]
    top = sorted(sorted(peaks, key=lambda i: spec[i])[-6:])
    t_naive = time.perf_counter() - t0
    naive_err = np.max(np.abs(freqs[top] / sol.frequencies_hz - 1))
    print(f"naive Python mj_step loop + FFT: {nstep} steps ({duration:.0f} s simulated) in {t_naive:.1f} s; "
          f"worst frequency error {naive_err:.1e}")
    print(f"speed-up of engsim verify (all checks) over the naive frequency check alone: {t_naive / min(times):.1f} x")


if __name__ == "__main__":
    main(skip_naive="--skip-naive" in sys.argv)

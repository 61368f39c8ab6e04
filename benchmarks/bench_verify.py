"""Speed of `engsim verify` on the bundled examples (the engine alone, 6 DOF;
the engine on its cradle, 12 DOF), against baselines timed in the same run.

1. `engsim verify --example v6-diesel` as a whole process, minus a process
   that only imports what it imports (the target: at most 0.5 s beyond the
   imports), and `verify()` in-process (best of 3 after a first call).
2. Baseline: the verification as of commit 422fd42 (every free-vibration
   run 2 s, statics and damping 4 s, an 8-amplitude sweep, runs sized for
   1e-6 accuracy whatever the tolerance), exported from git into a temporary
   folder and timed the same way in the same run; the ratio is printed.
   Skipped when git or that commit is not available.
3. The naive alternative (`--naive`): the same 1e-4 frequency resolution with
   a plain FFT, one Python `mj_step` loop long enough that the FFT bin (1/T) is
   1e-4 of the lowest frequency (about 2240 s of simulated time).

Timings are best of 3; the machine's load is printed (the 2-core development
machine is shared).  Not a test: `python benchmarks/bench_verify.py [--naive]`.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

from _baseline import BASELINE_COMMIT  # benchmarks/ is the script folder
from _baseline import export as _export
IMPORTS = "import engsim, engsim.cli, engsim.sim.verify, engsim.report.verify, engsim.io"


def _wall(argv, env=None, repeat=3) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(argv, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd="/")
        best = min(best, time.perf_counter() - t0)
    return best


def _process_times(env=None):
    """(whole `engsim verify` process, imports-only process) wall times, best of 3 each."""
    cli = [sys.executable, "-c", "import sys; from engsim.cli import main; sys.exit(main(sys.argv[1:]))",
           "verify", "--example", "v6-diesel"]
    return _wall(cli, env), _wall([sys.executable, "-c", IMPORTS], env)


def main(naive=False):
    import mujoco

    import engsim
    from engsim.sim import verify

    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"mujoco {mujoco.__version__}; load average {os.getloadavg()[0]:.1f} (1 min)")
    system = engsim.read_input(engsim.example_path("v6-diesel"))
    t0 = time.perf_counter()
    result = verify.verify(system)
    t_first = time.perf_counter() - t0
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        verify.verify(system)
        times.append(time.perf_counter() - t0)
    best = min(times)
    print(f"verify() in-process, first call: {t_first:.2f} s; best of 3 more: {best:.2f} s; passed={result.passed}")
    print(f"  worst per-mode frequency error {max(abs(m.rel_error) for m in result.modes):.1e}, worst blind error "
          f"{max(abs(m.blind_rel_error) for m in result.modes):.1e}")
    whole, imports = _process_times()
    print(f"engsim verify --example v6-diesel: {whole:.2f} s, imports alone {imports:.2f} s: "
          f"{whole - imports:.2f} s beyond the imports (target 0.5 s)")
    with tempfile.TemporaryDirectory() as tmp:
        if _export(BASELINE_COMMIT, tmp):
            env = dict(os.environ, PYTHONPATH=tmp)
            old_whole, old_imports = _process_times(env)
            print(f"baseline {BASELINE_COMMIT} (runs sized for 1e-6): {old_whole:.2f} s, imports {old_imports:.2f} s: "
                  f"{old_whole - old_imports:.2f} s beyond the imports; speed-up "
                  f"{(old_whole - old_imports) / (whole - imports):.1f}x")
        else:
            print(f"baseline {BASELINE_COMMIT} not available (no git history): skipped")
    cradle = engsim.read_input(engsim.example_path("v6-diesel-cradle"))
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        res2 = verify.verify(cradle)
        times.append(time.perf_counter() - t0)
    print(f"verify() of the engine on its cradle ({cradle.n_dof} DOF), best of 3: {min(times):.2f} s; "
          f"passed={res2.passed}; worst per-mode error {max(abs(m.rel_error) for m in res2.modes):.1e}, "
          f"statics {res2.static.max_rel_error:.1e}")
    if not naive:
        return
    from engsim.sim import rollout as simulate
    from engsim.sim import spec as mjcf
    sol = engsim.solve(system)
    duration = 1.0 / (1e-4 * sol.frequencies_hz[0])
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
    print(f"naive Python mj_step loop + FFT: {nstep} steps ({duration:.0f} s simulated) in {t_naive:.1f} s; "
          f"worst frequency error {np.max(np.abs(freqs[top] / sol.frequencies_hz - 1)):.1e}; "
          f"engsim verify (all checks) is {t_naive / best:.0f}x faster than this frequency check alone")


if __name__ == "__main__":
    main(naive="--naive" in sys.argv)

"""Transient speed: the bundled 2 s tip-in at 1 ms (RK4) on the loaded V-6 (72 curve tendons).

Measured in one process, best of 5:

1. ``engsim.sim.transient.run_event``: everything (the start equilibrium, the per-step loads, the run,
   the mount kinematics, peaks, stops, limits), and its MuJoCo run alone (``result.wall_s``), as steps/s;
2. baseline A, the same model and the same 2,000 steps in one bare ``mujoco.rollout`` call without any
   control (no event machinery): what the C step loop costs;
3. baseline B, a Python ``mj_step`` loop setting ``xfrc_applied`` every step (the obvious way to drive a
   time-varying couple, with Python in the step loop);
4. one static solve with curves (``engsim.analysis.operating_point.equilibrium`` of "wot-first-gear") and
   MuJoCo's own Newton equilibrium of the same case (``engsim.sim.operating.solve_equilibrium``).

Not a test: ``python benchmarks/bench_transient.py``.
"""

from __future__ import annotations

import os
import platform

import numpy as np

import mujoco
from mujoco import rollout

import engsim
from engsim.io.event import read_event
from engsim.sim import operating
from engsim.sim import rollout as simulate
from engsim.sim.transient import prepare_event, run_event

from _timing import best_of_with_result as best_of  # benchmarks/ is the script folder


def main():
    path = engsim.example_path("v6-diesel-loaded")
    system = engsim.read_input(path)
    event = read_event(path.parent / "tip-in.toml")
    prep = prepare_event(system, event)
    model, nstep = prep.model, prep.nstep
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, mujoco {mujoco.__version__}, "
          f"load average {os.getloadavg()[0]:.1f}")
    print(f"event {event.name!r}: {event.duration:g} s at {prep.timestep:g} s = {nstep} steps, {model.ntendon} tendons, "
          f"RK4")

    t_all, result = best_of(lambda: run_event(system, event))
    runs = [run_event(system, event).wall_s for _ in range(5)]
    t_run = min(runs)

    cg = engsim.sim.spec.reference_positions(system)
    x0, _ = simulate.analytic_state(model, cg, prep.qpos0, np.zeros(6))
    state0 = simulate.initial_states(model, cg, x0[None], prep.v0[None])
    data = mujoco.MjData(model)
    with rollout.Rollout(nthread=1) as r:
        t_bare, _ = best_of(lambda: r.rollout(model, [data], state0, nstep=nstep))

    def python_loop():
        d = mujoco.MjData(model)
        mujoco.mj_setState(model, d, state0[0], simulate.STATE_SPEC)
        w = prep.wrench
        for k in range(nstep):
            d.xfrc_applied[1] = w[k]
            mujoco.mj_step(model, d)
        return d
    t_loop, _ = best_of(python_loop)

    case = system.load_case("wot-first-gear")
    from engsim.analysis.operating_point import equilibrium
    t_static, op = best_of(lambda: equilibrium(system, case), 20)
    m_static = operating.case_model(system, gravity=True)
    wrench = operating.case_wrench(system, case)
    t_mj, _ = best_of(lambda: operating.solve_equilibrium(m_static, system, wrench), 5)

    print()
    print(f"{'what':<62} {'time':>9} {'steps/s':>10}")
    print(f"{'run_event, everything (equilibrium, loads, run, outputs)':<62} {t_all * 1e3:8.1f}ms "
          f"{nstep / t_all:10,.0f}")
    print(f"{'run_event, its MuJoCo run alone (rollout with per-step xfrc)':<62} {t_run * 1e3:8.1f}ms "
          f"{nstep / t_run:10,.0f}")
    print(f"{'baseline A: bare rollout, same model and steps, no control':<62} {t_bare * 1e3:8.1f}ms "
          f"{nstep / t_bare:10,.0f}")
    print(f"{'baseline B: Python mj_step loop setting xfrc_applied':<62} {t_loop * 1e3:8.1f}ms "
          f"{nstep / t_loop:10,.0f}")
    print(f"{'static solve with curves (analytic Newton, wot-first-gear)':<62} {t_static * 1e3:8.2f}ms "
          f"({op.iterations} iterations)")
    print(f"{'MuJoCo Newton equilibrium of the same case':<62} {t_mj * 1e3:8.2f}ms")
    print()
    print(f"ratios: event run / bare rollout {t_run / t_bare:.2f}x (the cost of the per-step loads); "
          f"Python loop / event run {t_loop / t_run:.2f}x; everything / bare rollout {t_all / t_bare:.2f}x")


if __name__ == "__main__":
    main()

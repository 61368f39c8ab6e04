"""The optimizer's search: the multi-start local phase, the restoration phase, the effort setting, and
one design whatever the number of BLAS threads.

The two-basin problem (``two_basin``): a body of diagonal inertia at the origin on four identical
axis-aligned mounts in the C.G.'s plane (z = 0), two at x = -A, y = +-B (fixed) and two at x = s,
y = +-B (the one variable, ``mount1.position.x``, mount2's linked).  Every coupling term of K is then
a first moment of the mount rates: ``x-THETAZ`` and ``z-THETAX`` vanish by the +-B symmetry, and the
remaining ``y-THETAZ`` and ``z-THETAY`` terms are ``k_y (2 s - 2 A)`` and ``k_z (2 s - 2 A)``, so at
``s = A`` the stiffness matrix is diagonal, every mode is one DOF, and the worst dominant
kinetic-energy share is 100 % (its largest possible value): the optimum in closed form.  Far from
A the couplings grow like ``|s|`` and the rotational stiffnesses like ``s^2``, so the shares rise
again towards the lower bound s = -5: a second basin, whose best (the bound, 99.15 %) is below 100 %.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import engsim
from engsim.model.system import EngineSystem, Mount, RigidBody
from engsim.studies.optimize import (EFFORTS, Constraint, DesignSpec, Objective, OptimizerSettings, Variable,
                                     optimize, read_design)
from engsim.util.blas import openblas_controls

A, B = 0.5, 0.35
RATES = (1e5, 3e5, 2e5)
LOWER, UPPER = -5.0, 1.0
#: The polish stops on SLSQP's ftol (1e-10 of the objective's scale): the share's deficit from 100 % is
#: quadratic in s - A, so the objective is within far less than 1e-6 points of 100 and s within 1e-4 m
#: of A (observed ~3e-6 m); 1e-4 m is 1e-4 of the 1 m-scale layout, far from the other basin.
S_ATOL = 1e-4
OBJ_ATOL = 1e-6
#: The lower bound is an exact end of the box (the scaled variable clipped to 0 gives the bound exactly).
BOUND_ATOL = 1e-9
PYTHON = sys.executable


def two_basin(s: float = -2.0) -> EngineSystem:
    body = RigidBody(mass=100.0, inertia=np.diag([12.0, 8.0, 18.0]), cg=np.zeros(3))
    positions = [(s, B, 0.0), (s, -B, 0.0), (-A, B, 0.0), (-A, -B, 0.0)]
    mounts = tuple(Mount(position=p, rates=RATES, angles_deg=(0, 0, 0), name=f"mount{i + 1}")
                   for i, p in enumerate(positions))
    return EngineSystem(body=body, mounts=mounts, title="two basins")


def two_basin_spec(constraints=(), **settings) -> DesignSpec:
    return DesignSpec(variables=[Variable("mount1.position.x", min=LOWER, max=UPPER),
                                 Variable("mount2.position.x", same_as="mount1.position.x")],
                      constraints=constraints, objective=Objective(maximize="min_dominant_kinetic_energy_percent"),
                      settings=OptimizerSettings(**settings))


def worst_share(system: EngineSystem) -> float:
    """The worst dominant KE share by engsim.solve and the one-to-one pairing (independent of the optimizer)."""
    from scipy.optimize import linear_sum_assignment
    ke = np.asarray(engsim.solve(system).kinetic_energy_percent)
    return float(ke[np.arange(len(ke)), linear_sum_assignment(ke, maximize=True)[1]].min())


def test_the_closed_form_optimum_is_decoupled():
    """At s = A the stiffness matrix is diagonal (every mode one DOF, 100 %); the lower bound is below."""
    k = np.asarray(engsim.solve(two_basin(A)).stiffness_matrix)
    assert np.max(np.abs(k - np.diag(np.diag(k)))) <= 1e-9 * np.max(np.abs(k))  # round-off of the sums
    assert worst_share(two_basin(A)) == pytest.approx(100.0, abs=1e-9)
    assert worst_share(two_basin(LOWER)) < 99.5


def test_multistart_finds_the_basin_one_polish_from_the_global_best_misses():
    settings = dict(generations=1, population=10)
    seed = 1
    glob = optimize(two_basin(), two_basin_spec(**settings), method="global", seed=seed)
    assert glob.variables["mount1.position.x"] < -A  # the global phase's best lies in the worse basin
    one = optimize(two_basin(), two_basin_spec(polish_starts=1, **settings), seed=seed)
    assert one.variables["mount1.position.x"] == pytest.approx(LOWER, abs=BOUND_ATOL)  # climbs to the bound
    assert one.objective == pytest.approx(worst_share(two_basin(LOWER)), abs=OBJ_ATOL)
    many = optimize(two_basin(), two_basin_spec(polish_starts=10, **settings), seed=seed)
    assert many.variables["mount1.position.x"] == pytest.approx(A, abs=S_ATOL)
    assert many.objective == pytest.approx(100.0, abs=OBJ_ATOL)
    assert worst_share(many.system) == pytest.approx(100.0, abs=OBJ_ATOL)
    # the default effort finds it too
    assert optimize(two_basin(), two_basin_spec(), seed=seed).objective == pytest.approx(100.0, abs=OBJ_ATOL)


#: A 0.2 Hz window of the highest natural frequency (25 Hz at s = A, 179 Hz at the lower bound):
#: hit only in two short stretches of s, which a five-member global phase misses.
WINDOW = (30.0, 30.2)


def test_restoration_reaches_a_feasible_design_from_an_infeasible_global_phase():
    spec = two_basin_spec([Constraint("frequency_hz", min=[0, 0, 0, 0, 0, WINDOW[0]], max=[1e3] * 5 + [WINDOW[1]])],
                          generations=1, population=5)
    seed = 0
    glob = optimize(two_basin(), spec, method="global", seed=seed)
    assert not glob.feasible  # the precondition: the global phase ends infeasible
    texts = []
    res = optimize(two_basin(), spec, seed=seed, progress=lambda step, total, text: texts.append(text))
    assert any(t.startswith("restoration iteration") for t in texts)
    assert res.feasible
    f = np.asarray(engsim.solve(res.system).frequencies_hz)  # independent check of the window
    assert WINDOW[0] - 1e-6 * WINDOW[0] <= f[-1] <= WINDOW[1] + 1e-6 * WINDOW[1]  # FEASIBILITY_RTOL of the bound


def test_same_design_whatever_the_number_of_blas_threads():
    controls = openblas_controls()
    if not controls:
        pytest.skip("no OpenBLAS found in this process")
    before = [int(g()) for g, _ in controls]
    results, counts = [], []
    try:
        for n in (1, 2):
            for _, s in controls:
                s(n)
            counts.append(int(controls[0][0]()))
            results.append(optimize(two_basin(), two_basin_spec(effort="quick"), seed=3))
    finally:
        for (_, s), k in zip(controls, before):
            s(k)
    if counts != [1, 2]:
        pytest.skip(f"OpenBLAS here runs at most {max(counts)} thread")
    a, b = results
    assert np.array_equal(a.optimum.vector, b.optimum.vector)
    assert a.objective == b.objective and a.evaluations == b.evaluations


# --------------------------------------------------------------------------- the effort setting
def test_effort_presets_and_explicit_settings():
    quick = OptimizerSettings(effort="quick")
    assert (quick.generations, quick.population, quick.polish_starts) == tuple(
        EFFORTS["quick"][k] for k in ("generations", "population", "polish_starts"))
    mixed = OptimizerSettings(effort="quick", generations=7)
    assert mixed.generations == 7 and mixed.population == EFFORTS["quick"]["population"]
    moved = mixed.with_effort("thorough")
    assert moved.generations == 7 and moved.population == EFFORTS["thorough"]["population"]
    assert OptimizerSettings().effort == "normal"
    with pytest.raises(engsim.errors.ModelError, match="effort"):
        OptimizerSettings(effort="fast")
    with pytest.raises(engsim.errors.OptionError, match="effort"):
        optimize(two_basin(), two_basin_spec(), effort="fast")


DESIGN = """[[variables]]
name = "mount1.rates.compression"
min = 150000
max = 300000

[objective]
maximize = "min_dominant_kinetic_energy_percent"

[optimizer]
effort = {effort}
"""


def test_effort_read_from_the_design_file(tmp_path):
    system = engsim.read_input(engsim.example_path("v6-diesel"))
    path = tmp_path / "design.toml"
    path.write_text(DESIGN.format(effort='"thorough"'))
    settings = read_design(path, system).settings
    assert settings.effort == "thorough" and settings.generations == EFFORTS["thorough"]["generations"]
    path.write_text(DESIGN.format(effort='"fast"'))
    with pytest.raises(engsim.errors.InputError) as err:
        read_design(path, system)
    assert err.value.line == 10 and "effort" in str(err.value)


def _cli(*args, cwd):
    return subprocess.run([PYTHON, "-m", "engsim", "optimize", "--example", "v6-diesel", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


def test_effort_on_the_command_line(tmp_path):
    path = tmp_path / "design.toml"
    path.write_text(DESIGN.format(effort='"thorough"'))
    r = _cli("--design", str(path), "-o", "out.toml", "--json", "--effort", "quick", "--seed", "2", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    system = engsim.read_input(engsim.example_path("v6-diesel"))
    ref = optimize(system, read_design(path, system), effort="quick", seed=2)  # the flag wins over the file
    assert got["evaluations"] == ref.evaluations and got["objective"] == pytest.approx(ref.objective, abs=1e-9)


@pytest.mark.parametrize("where", ["file", "flag"])
def test_bad_effort_is_one_line_exit_2(tmp_path, where):
    path = tmp_path / "design.toml"
    path.write_text(DESIGN.format(effort='"fast"' if where == "file" else '"quick"'))
    extra = ("--effort", "fast") if where == "flag" else ()
    r = _cli("--design", str(path), "-o", "out.toml", *extra, cwd=tmp_path)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "effort" in lines[0] and "Traceback" not in r.stderr
    if where == "file":
        assert "design.toml" in lines[0] and ":10" in lines[0]
    assert not (tmp_path / "out.toml").exists()


def test_effort_of_the_design_spec():
    spec = two_basin_spec(effort="quick")  # settings=OptimizerSettings(effort="quick")
    short = DesignSpec(variables=spec.variables, objective=spec.objective, effort="quick")
    assert short.settings == spec.settings
    kept = DesignSpec(variables=spec.variables, objective=spec.objective,
                      settings=OptimizerSettings(generations=3), effort="thorough")
    assert kept.settings.generations == 3 and kept.settings.population == EFFORTS["thorough"]["population"]
    # optimize's effort= wins over the spec's
    a = optimize(two_basin(), short, effort="normal", seed=1)
    b = optimize(two_basin(), two_basin_spec(), seed=1)
    assert a.evaluations == b.evaluations and np.array_equal(a.optimum.vector, b.optimum.vector)
    with pytest.raises(engsim.errors.ModelError, match="effort"):
        DesignSpec(variables=spec.variables, objective=spec.objective, effort=3)


# --------------------------------------------------------------------------- the choice of the starts
def test_polish_starts_take_the_pairings_members_in_rounds():
    """The best, then the pairings' members in rounds: every pairing's best (pairings in the order of
    their best members), then every pairing's second best, and so on; members within
    POLISH_START_DISTANCE of a start skipped."""
    from engsim.studies.optimize.drivers import POLISH_START_DISTANCE, _distinct_starts
    # (energy: lower is better, pairing) of seven feasible members on a line 0.2 apart, and an eighth
    # beside member 1 (closer than POLISH_START_DISTANCE)
    members = [(-10, "A"), (-9, "A"), (-8, "A"), (-7, "B"), (-6, "A"), (-5, "C"), (-4, "B"), (-8.5, "A")]
    pop = np.array([[0.2 * i, 0.5] for i in range(7)] + [[0.2 + 0.5 * POLISH_START_DISTANCE, 0.5]])
    energies = np.array([e for e, _ in members], float)
    pairings = [p.encode() for _, p in members]

    def chosen(k):
        starts = _distinct_starts(pop[0], pop, energies, np.zeros(len(pop)), pairings, k)
        return [int(np.flatnonzero(np.all(pop == s, axis=1))[0]) for s in starts]

    # by hand: the pairings by their best: A (0, 1, 7, 2, 4 by value), B (3, 6), C (5); rounds: 0, 3, 5 |
    # 1, 6 | 7 | 2 | 4; the best 0 is the first start, 7 lies beside 1
    assert chosen(8) == chosen(7) == [0, 3, 5, 1, 6, 2, 4]
    assert chosen(4) == [0, 3, 5, 1]  # every pairing's best before any pairing's second
    assert chosen(1) == [0]
    # infeasible members come after every feasible one, by their total miss (the feasibility rules)
    misses = np.array([0, 0, 0, 0, 0, 0.5, 0.2, 0])
    starts = _distinct_starts(pop[0], pop, energies, misses, pairings, 8)
    got = [int(np.flatnonzero(np.all(pop == s, axis=1))[0]) for s in starts]
    # A (0, 1, 7, 2, 4), B (3, then the infeasible 6), C (the infeasible 5): rounds 0, 3, 5 | 1, 6 | ...
    assert got == [0, 3, 5, 1, 6, 2, 4]


#: The polishes in step solve their designs in one kernel call and take their derivatives from one
#: batched computation, equal to a design solved alone to round-off (1e-16 relative, a few ulp); the
#: two-basin objective is smooth near every start, so over a ten-iteration polish that round-off stays
#: far below 1e-9 of the variable's scaled range.  (Where SLSQP's first quadratic subproblem is degenerate,
#: as from some starts of 18-variable problems, a difference of one ulp can send a polish elsewhere.)
STEP_ATOL = 1e-9


def test_polishes_in_step_end_where_each_ends_alone():
    """Six ten-iteration polishes of the two-basin problem run in step (their designs solved together)
    end where each ends run alone through scipy.optimize.minimize, after as many iterations."""
    import scipy.optimize  # noqa: F401
    from engsim.studies.optimize import DesignProblem
    from engsim.studies.optimize.drivers import _polish_steps, _polishes, _reverse_slsqp, _run_polishes, _Tracker
    if _reverse_slsqp() is None:
        pytest.skip("this scipy has no SLSQP in reverse communication (scipy < 1.16): every polish runs alone")
    problem = DesignProblem(two_basin(), two_basin_spec())
    starts = np.linspace(0.05, 0.95, 6)[:, None]  # s from -4.7 to 0.7: both basins
    together, alone = _Tracker(problem, None), _Tracker(problem, None)
    ends = _polishes(problem, starts, together, True, 10)
    for u, (end, (key, best), done) in zip(starts, ends):
        ref_end, (ref_key, ref_best), ref_done = _run_polishes(
            problem, [_polish_steps(problem, u, alone, True, 10, stepwise=False)])[0]
        assert end is not None and ref_end is not None and done == ref_done
        assert np.max(np.abs(end - ref_end)) <= STEP_ATOL and np.max(np.abs(best - ref_best)) <= STEP_ATOL
        assert key[0] == ref_key[0] == 0 and key[1] == pytest.approx(ref_key[1], abs=OBJ_ATOL)
    assert together.local_step == alone.local_step  # the same iterations in all
    # one polish stepped on its own (its designs solved one at a time) is minimize's, to the last bit
    for u in starts:
        own = _run_polishes(problem, [_polish_steps(problem, u, _Tracker(problem, None), True, 10, stepwise=True)])[0]
        ref = _run_polishes(problem, [_polish_steps(problem, u, _Tracker(problem, None), True, 10, stepwise=False)])[0]
        assert np.array_equal(own[0], ref[0]) and np.array_equal(own[1][1], ref[1][1]) and own[2] == ref[2]
    # the ends lie in both basins: the test covers both
    assert min(e[0][0] for e in ends) < 0.1 and max(e[0][0] for e in ends) > 0.9


"""The design problem without files: DesignSpec, Variable, Constraint, Objective and optimize.

The pinned example runs on the bundled V-6, is feasible, improves on its start and equals the run of the
equivalent design file; every rule of the constructors raises ModelError with the design file's message and
the key as its field, and what needs the model is checked when a system is given.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

import engsim
from engsim.errors import InputError, ModelError
from engsim.studies.optimize import (Constraint, DesignSpec, Objective, OptimizerSettings, Variable, evaluate,
                                     optimize, read_design)

#: INPUT.2's mount1 rates (223667, 44733, 44733 N/m) -50 % / +50 %, shared by mount2 (same_as); mount2 sits
#: at mount1's position mirrored through the engine's C.G. (xz plane).  The frequency windows hold at the
#: start (3.30 5.77 7.36 11.38 12.28 15.15 Hz, dominant Y X Z THETAY THETAZ THETAX) and bound the search;
#: the start's worst dominant kinetic energy is 31.6 %, the floor of 30 % keeps every design near it.
RATES_MIN = [1.12e5, 2.24e4, 2.24e4]
RATES_MAX = [3.36e5, 6.71e4, 6.71e4]
FREQ_MIN = [3.0, 2.5, 4.0, 8.0, 6.0, 6.0]
FREQ_MAX = [9.0, 8.0, 12.0, 20.0, 16.0, 18.0]
KE_MIN = 30
#: A short run (the problem has three free rates): enough for the DE and the polish to leave the start.
SETTINGS = dict(generations=30, polish_iterations=50)

DESIGN_TOML = f"""
[[variables]]
name = "mount1.rates"
min = {RATES_MIN}
max = {RATES_MAX}

[[variables]]
name = "mount2.rates"
same_as = "mount1.rates"

[[variables]]
name = "mount2.position"
mirror_of = "mount1.position"
plane = "xz"

[[constraints]]
quantity = "frequency_hz"
by = "dominant_dof"
min = {FREQ_MIN}
max = {FREQ_MAX}

[[constraints]]
quantity = "dominant_kinetic_energy_percent"
min = {KE_MIN}

[objective]
maximize = "min_dominant_kinetic_energy_percent"

[optimizer]
generations = {SETTINGS["generations"]}
polish_iterations = {SETTINGS["polish_iterations"]}
"""


@pytest.fixture(scope="module")
def v6():
    return engsim.read_input(engsim.example_path("v6-diesel"))


def pinned_spec() -> DesignSpec:
    return DesignSpec(
        variables=[Variable("mount1.rates", min=RATES_MIN, max=RATES_MAX),
                   Variable("mount2.rates", same_as="mount1.rates"),
                   Variable("mount2.position", mirror_of="mount1.position", plane="xz")],
        constraints=[Constraint("frequency_hz", by="dominant_dof", min=FREQ_MIN, max=FREQ_MAX),
                     Constraint("dominant_kinetic_energy_percent", min=KE_MIN)],
        objective=Objective(maximize="min_dominant_kinetic_energy_percent"),
        settings=OptimizerSettings(**SETTINGS))


def worst_dominant_ke(system) -> float:
    """The objective recomputed from engsim.solve: each mode's share in its paired DOF (best pairing), the least."""
    ke = engsim.solve(system).kinetic_energy_percent
    pair = linear_sum_assignment(ke, maximize=True)[1]
    return float(min(ke[i, pair[i]] for i in range(len(pair))))


def test_the_pinned_example_runs_is_feasible_and_improves(v6):
    result = optimize(v6, pinned_spec(), seed=1)
    assert result.feasible
    assert result.objective > result.start.objective + 1.0  # 31.6 % -> 39 %
    optimized = result.system
    assert isinstance(optimized, engsim.EngineSystem)
    m1, m2 = optimized.mounts[0], optimized.mounts[1]
    assert m2.rates == m1.rates  # same_as
    cg_y = v6.body.cg[1]
    np.testing.assert_allclose(m2.position, [m1.position[0], 2 * cg_y - m1.position[1], m1.position[2]], rtol=1e-12)
    assert worst_dominant_ke(optimized) == pytest.approx(result.objective, rel=1e-9)
    freqs = engsim.solve(optimized).frequencies_hz
    assert np.all(freqs >= min(FREQ_MIN) - 1e-9) and np.all(freqs <= max(FREQ_MAX) + 1e-9)
    assert all(lo - 1e-6 <= r <= hi + 1e-6 for r, lo, hi in zip(m1.rates, RATES_MIN, RATES_MAX))


def test_the_python_spec_equals_the_design_file_and_gives_the_same_run(tmp_path, v6):
    path = tmp_path / "design.toml"
    path.write_text(DESIGN_TOML)
    from_file = read_design(path, v6)
    spec = pinned_spec()
    assert from_file == spec  # the reader builds the same objects (the path is not part of the value)
    a, b = optimize(v6, spec, seed=1), optimize(v6, from_file, seed=1)
    assert a.objective == b.objective and a.feasible == b.feasible and a.evaluations == b.evaluations
    assert json.dumps(a.variables) == json.dumps(b.variables)
    assert [h.objective for h in a.history] == [h.objective for h in b.history]
    assert evaluate(v6, spec).objective == evaluate(v6, from_file).objective


def test_keywords_after_the_first_are_keyword_only():
    with pytest.raises(TypeError):
        Variable("mount1.rates", 1e5, 2e5)
    with pytest.raises(TypeError):
        Constraint("frequency_hz", "mode", 1.0)
    with pytest.raises(TypeError):
        Objective("min_dominant_kinetic_energy_percent")
    with pytest.raises(AttributeError):  # frozen
        pinned_spec().objective.maximize = "x"


FREE = dict(min=1e5, max=2e5)
MAXIMIZE = dict(maximize="min_dominant_kinetic_energy_percent")

CONSTRUCTOR_RULES = {  # case: (make the object, message fragment, field)
    "name not a string": (lambda: Variable(3, **FREE), "a parameter name must be a non-empty string", "name"),
    "both links": (lambda: Variable("mount2.rates", same_as="mount1.rates", mirror_of="mount1.rates"),
                   "give same_as or mirror_of, not both", "mirror_of"),
    "linked with a bound": (lambda: Variable("mount2.rates", same_as="mount1.rates", min=1.0),
                            "mount2.rates is linked (same_as) and takes its value from 'mount1.rates': it has no min",
                            "min"),
    "leader not a name": (lambda: Variable("mount2.rates", same_as=3), "same_as must be a parameter name", "same_as"),
    "mirror without plane": (lambda: Variable("mount2.position", mirror_of="mount1.position"),
                             "mirror plane must be \"xz\", \"xy\" or \"yz\", got None", "plane"),
    "unknown plane": (lambda: Variable("mount2.position", mirror_of="mount1.position", plane="zx"),
                      "got 'zx'", "plane"),
    "plane without mirror": (lambda: Variable("mount1.rates", plane="xz", **FREE), "plane belongs to mirror_of",
                             "plane"),
    "free without max": (lambda: Variable("mount1.rates", min=1.0), "mount1.rates: missing max", "max"),
    "bound not a number": (lambda: Variable("mount1.rates", min="soft", max=2.0),
                           "mount1.rates: min must be finite numbers, got 'soft'", "min"),
    "bound of the wrong length": (lambda: Variable("mount1.rates", min=[1.0, 2.0], max=3.0),
                                  "mount1.rates: min has 2 numbers, expected 3", "min"),
    "inverted variable": (lambda: Variable("mount1.rates", min=3e5, max=1e5),
                          "inverted bound for mount1.rates.compression: min 300000 > max 100000", "min"),
    "unknown quantity": (lambda: Constraint("frequency", min=1.0), "unknown quantity 'frequency'", "quantity"),
    "key of another quantity": (lambda: Constraint("frequency_hz", ratio=2.0, min=1.0),
                                "unknown key 'ratio' for frequency_hz", "ratio"),
    "no bound": (lambda: Constraint("frequency_gap_hz"), "frequency_gap_hz: give min and/or max", "min"),
    "unknown by": (lambda: Constraint("frequency_hz", by="dof", min=1.0),
                   "by must be \"mode\" or \"dominant_dof\", got 'dof'", "by"),
    "constraint bound not a number": (lambda: Constraint("frequency_hz", max=[1.0, "x"]),
                                      "frequency_hz: max must be numbers", "max"),
    "inverted constraint": (lambda: Constraint("frequency_gap_hz", min=2.0, max=1.0),
                            "inverted bound for frequency_gap_hz modes 1-2: min 2 > max 1", "min"),
    "negative deflection": (lambda: Constraint("static_deflection", max=[-0.01] * 6),
                            "static_deflection bounds the magnitude |x|: min and max must be >= 0", "max"),
    "ratio not positive": (lambda: Constraint("static_deflection", ratio=0, max=[0.01] * 6),
                           "ratio must be a positive number, got 0", "ratio"),
    "gravity not positive": (lambda: Constraint("static_deflection", gravity=-9.81, max=[0.01] * 6),
                             "gravity must be a positive number (m/s^2), got -9.81", "gravity"),
    "margin without idle_rpm": (lambda: Constraint("idle_isolation_margin", cylinders=6, min=1.0),
                                "missing idle_rpm", "idle_rpm"),
    "margin with bad cylinders": (lambda: Constraint("idle_isolation_margin", idle_rpm=750, cylinders=6.5, min=1.0),
                                  "cylinders must be a positive integer, got 6.5", "cylinders"),
    "no sense": (lambda: Objective(), "give exactly one of maximize or minimize", None),
    "two senses": (lambda: Objective(maximize="min_dominant_kinetic_energy_percent",
                                     minimize="idle_mount_force"), "give exactly one of maximize or minimize", None),
    "unknown objective": (lambda: Objective(maximize="max_dominant_kinetic_energy_percent"),
                          "unknown objective 'max_dominant_kinetic_energy_percent'", "maximize"),
    "wrong sense": (lambda: Objective(minimize="min_dominant_kinetic_energy_percent"),
                    "min_dominant_kinetic_energy_percent is maximized, not minimized", "minimize"),
    "key of another objective": (lambda: Objective(idle_rpm=750, **MAXIMIZE),
                                 "unknown key 'idle_rpm' for min_dominant_kinetic_energy_percent", "idle_rpm"),
    "idle force without torque": (lambda: Objective(minimize="idle_mount_force", idle_rpm=750, cylinders=6),
                                  "idle_mount_force needs torque_amplitude", "torque_amplitude"),
    "torques for other harmonics": (lambda: Objective(minimize="idle_mount_force", idle_rpm=750, cylinders=6,
                                                      torque_amplitude=[100.0, 50.0], harmonics=3),
                                    "torque_amplitude has 2 values for 3 harmonics", "torque_amplitude"),
    "unknown damping": (lambda: Objective(minimize="idle_mount_force", idle_rpm=750, cylinders=6,
                                          torque_amplitude=100.0, damping="foam"), "unknown damping 'foam'", "damping"),
    "crank axis not text": (lambda: Objective(minimize="torque_roll_axis_misalignment_deg", crank_axis=1),
                            "crank_axis must be text such as \"y\", got 1", "crank_axis"),
    "tolerance out of range": (lambda: Objective(maximize="robust_min_dominant_kinetic_energy_percent",
                                                 rate_tolerance_percent=150),
                               "rate_tolerance_percent must be a percentage in (0, 100), got 150",
                               "rate_tolerance_percent"),
    "corners not a count": (lambda: Objective(maximize="robust_min_dominant_kinetic_energy_percent",
                                              rate_tolerance_percent=10, corners=0),
                            "corners must be \"all\" or a positive integer, got 0", "corners"),
    "population beyond the limit": (lambda: OptimizerSettings(population=10 ** 9),
                                    "population must be an integer from 5 to 1,000", "population"),
    "no variables": (lambda: DesignSpec(variables=[], objective=Objective(**MAXIMIZE)),
                     "no [[variables]]: nothing may change", "variables"),
    "not a variable": (lambda: DesignSpec(variables=["mount1.rates"], objective=Objective(**MAXIMIZE)),
                       "expected a Variable, got str", "variables[0]"),
    "every variable linked": (lambda: DesignSpec(variables=[Variable("mount2.rates", same_as="mount1.rates")],
                                                 objective=Objective(**MAXIMIZE)),
                              "every variable is linked: nothing is free to change", "variables"),
    "unknown ke_mass": (lambda: DesignSpec(variables=[Variable("mount1.rates", **FREE)],
                                           objective=Objective(**MAXIMIZE), ke_mass="half"),
                        "ke_mass must be \"full\" or \"diagonal\", got 'half'", "ke_mass"),
    "unknown units": (lambda: DesignSpec(variables=[Variable("mount1.rates", **FREE)],
                                         objective=Objective(**MAXIMIZE), units="inch"),
                      "unknown unit system 'inch'", "units"),
}


@pytest.mark.parametrize("case", sorted(CONSTRUCTOR_RULES))
def test_each_constructor_rule_raises_the_files_message_with_the_field(case):
    make, fragment, fld = CONSTRUCTOR_RULES[case]
    with pytest.raises(ModelError) as info:
        make()
    assert fragment in info.value.message, info.value.message
    assert info.value.field == fld


def _spec(*variables, constraints=(), objective=None):
    return DesignSpec(variables=list(variables) or [Variable("mount1.rates", **FREE)], constraints=list(constraints),
                      objective=objective or Objective(**MAXIMIZE))


LAYOUT_RULES = {  # case: (spec, message fragment, field): checked when the system is given
    "unknown parameter": (lambda: _spec(Variable("mount9.rates", **FREE)),
                          "'mount9' is neither a body nor a mount", "variables[0].name"),
    "link to a missing entry": (lambda: _spec(Variable("mount1.rates", **FREE),
                                              Variable("mount2.rates", same_as="mount7.rates")),
                                "same_as names a missing entry", "variables[1].same_as"),
    "link of unlike quantities": (lambda: _spec(Variable("mount1.rates", **FREE),
                                                Variable("mount2.rates", same_as="mount1.position")),
                                  "mount2.rates and mount1.position address different quantities",
                                  "variables[1].same_as"),
    "mirror of rates": (lambda: _spec(Variable("mount1.rates", **FREE),
                                      Variable("mount2.rates", mirror_of="mount1.rates", plane="xz")),
                        "only positions and C.G.s can be mirrored", "variables[1].mirror_of"),
    "chained link": (lambda: _spec(Variable("mount1.rates", **FREE), Variable("mount2.rates", same_as="mount1.rates"),
                                   Variable("mount3.rates", same_as="mount2.rates")),
                     "same_as names mount2.rates, which is itself linked", "variables[2].same_as"),
    "entry named twice": (lambda: _spec(Variable("mount1.rates", **FREE),
                                        Variable("mount1.rates.lateral", min=1.0, max=2.0)),
                          "mount1.rates.lateral is already set by variables[0]", "variables[1].name"),
    "constraint of the wrong length": (lambda: _spec(constraints=[Constraint("frequency_hz", min=[1.0, 2.0])]),
                                       "frequency_hz: min has 2 numbers, expected 6", "constraints[0].min"),
    "static deflection needs a vector": (lambda: _spec(constraints=[Constraint("static_deflection", max=0.01)]),
                                         "static_deflection: max has 1 number, expected 6", "constraints[0].max"),
    "inverted per-DOF bound": (lambda: _spec(constraints=[Constraint("frequency_hz", by="dominant_dof", min=5.0,
                                                                     max=[9, 9, 9, 9, 9, 4])]),
                               "inverted bound for frequency_hz THETAZ: min 5 > max 4", "constraints[0].min"),
}


@pytest.mark.parametrize("case", sorted(LAYOUT_RULES))
def test_what_needs_the_model_is_checked_when_the_system_is_given(v6, case):
    make, fragment, fld = LAYOUT_RULES[case]
    spec = make()  # builds: nothing here needs the model
    for run in (lambda: evaluate(v6, spec), lambda: optimize(v6, spec)):
        with pytest.raises(ModelError) as info:
            run()
        assert fragment in info.value.message, info.value.message
        assert info.value.field == fld


def test_all_corners_are_refused_beyond_twelve_rates(v6):
    """corners = "all" depends on the mounts: the V-6's 12 rates are allowed, the cradle's 30 are not."""
    spec = _spec(objective=Objective(maximize="robust_min_dominant_kinetic_energy_percent", rate_tolerance_percent=10,
                                     corners="all"))
    assert evaluate(v6, spec).feasible in (True, False)
    cradle = engsim.read_input(engsim.example_path("v6-diesel-cradle"))
    with pytest.raises(ModelError) as info:
        evaluate(cradle, spec)
    assert "corners = \"all\" is 2^30 designs for 30 rates" in info.value.message
    assert info.value.field == "objective.corners"


def test_the_file_reader_locates_a_constructor_refusal(tmp_path, v6):
    """The object's ModelError becomes the file's located InputError (line of the key, field under its table)."""
    path = tmp_path / "design.toml"
    path.write_text(DESIGN_TOML.replace('plane = "xz"', 'plane = "zx"'))
    with pytest.raises(InputError) as info:
        read_design(path, v6)
    err = info.value
    line = next(i + 1 for i, t in enumerate(DESIGN_TOML.splitlines()) if t.startswith("plane ="))
    assert err.line == line and err.field == "variables[2].plane" and "got 'zx'" in err.message

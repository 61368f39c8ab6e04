"""The parameter layer: names of the pinned vocabulary, vectors, bounds, links, units."""

from __future__ import annotations

import numpy as np
import pytest

import engsim
from engsim import ModelError
from engsim.analysis import kernel
from engsim.io import format_toml, parse_toml
from engsim.parameters import Link, Parameter, ParameterSet, old_name_hint, resolve, scalar_names


@pytest.fixture(scope="module")
def cradle():
    return engsim.read_input(engsim.example_path("v6-diesel-cradle"))


def test_vocabulary_addresses_the_model(v6, cradle):
    ps = ParameterSet(v6, ["engine.mass", "engine.inertia.xy", "mount1.rates.compression", "mount3.position.z",
                           "mount2.angles_deg.y", "mount4.viscous.fore_aft", "mount4.structural.lateral",
                           "engine.cg.x"])
    v = ps.as_vector()
    b, m1, m2, m3, m4 = v6.body, *v6.mounts
    assert v.tolist() == [b.mass, b.inertia[0][1], m1.rates[0], m3.position[2], m2.angles_deg[1], m4.viscous[2],
                          m4.structural[1], b.cg[0]]
    # a vector name stands for all its entries, in the documented order
    assert scalar_names("mount1.rates", ps.layout) == ["mount1.rates.compression", "mount1.rates.lateral",
                                                       "mount1.rates.fore_aft"]
    assert scalar_names("engine.inertia", ps.layout) == [f"engine.inertia.{e}" for e in
                                                         ("xx", "yy", "zz", "xy", "xz", "yz")]
    two = ParameterSet(cradle, ["cradle.mass", "cradle.cg", "cradle1.rates"])
    assert len(two) == 7 and two.as_vector()[0] == cradle.bodies[0].mass


def test_with_vector_builds_a_new_model_and_round_trips(v6):
    ps = ParameterSet(v6, ["engine.inertia.xz", "mount2.rates", "mount1.angles_deg.z"])
    v = ps.as_vector()
    new = ps.with_vector(v * np.array([0.5, 1.1, 1.2, 0.9, 1.0]) + np.array([0, 0, 0, 0, 7.0]))
    assert new is not v6 and v6.mounts[1].rates == engsim.read_input(engsim.example_path()).mounts[1].rates
    assert new.body.inertia[0][2] == new.body.inertia[2][0] == 0.5 * v6.body.inertia[0][2]  # the tensor stays symmetric
    np.testing.assert_allclose(new.mounts[1].rates, np.array(v6.mounts[1].rates) * [1.1, 1.2, 0.9], rtol=1e-15)
    assert new.mounts[0].angles_deg[2] == v6.mounts[0].angles_deg[2] + 7.0
    np.testing.assert_array_equal(ps.as_vector(ps.with_vector(ps.as_vector(new))), ps.as_vector(new))
    assert ps.with_vector(v) == v6  # the unchanged vector gives back the very model
    # to_arrays is with_vector for many vectors at once
    many = np.outer([0.9, 1.0, 1.1], v)
    arr = ps.to_arrays(many)
    for i in range(3):
        assert arr.system(i, v6, title=v6.title) == ps.with_vector(many[i])


def test_units_of_the_input_file(v6):
    mm = parse_toml(format_toml(v6, units="mm"))
    ps = ParameterSet(mm, ["mount1.position.z", "mount1.rates.compression", "engine.inertia.xx", "engine.mass",
                           "mount1.viscous.compression", "mount1.angles_deg.y"], units="mm")
    v = ps.as_vector()
    m1 = v6.mounts[0]
    np.testing.assert_allclose(v, [m1.position[2] * 1e3, m1.rates[0] * 1e-3, v6.body.inertia[0][0] * 1e6,
                                   v6.body.mass, m1.viscous[0] * 1e-3, m1.angles_deg[1]], rtol=1e-14)
    new = ps.with_vector(v + [10.0, 1.0, 0, 0, 0, 0])  # +10 mm, +1 N/mm
    assert new.mounts[0].position[2] == pytest.approx(m1.position[2] + 0.010, rel=1e-14)
    assert new.mounts[0].rates[0] == pytest.approx(m1.rates[0] + 1000.0, rel=1e-14)


def test_links_equal_and_mirror(v6):
    ps = ParameterSet(v6, ["mount1.position", "mount1.rates"],
                      links=[Link.mirror("mount1.position", "mount3.position", axis="y", offset=0.05),
                             Link.equal("mount1.rates", "mount3.rates")])
    assert len(ps) == 6  # followers are not entries
    v = ps.as_vector()
    v[:3] = [1.30, -0.25, 0.45]
    new = ps.with_vector(v)
    np.testing.assert_allclose(new.mounts[2].position, [1.30, 2 * 0.05 + 0.25, 0.45], rtol=1e-15)
    assert new.mounts[2].rates == new.mounts[0].rates
    with pytest.raises(ModelError, match="different quantities"):
        ParameterSet(v6, ["mount1.rates"], links=[Link.equal("mount1.rates", "mount2.position")])
    with pytest.raises(ModelError, match="both a parameter and a link follower"):
        ParameterSet(v6, ["mount1.rates", "mount2.rates"], links=[Link.equal("mount1.rates", "mount2.rates")])


def test_bounds_and_bad_values(v6):
    ps = ParameterSet(v6, [Parameter("mount1.rates", lower=1e4, upper=1e6), "engine.mass"])
    lo, hi = ps.bounds()
    assert lo.tolist() == [1e4] * 3 + [-np.inf] and hi.tolist() == [1e6] * 3 + [np.inf]
    assert ps.within_bounds([[2e5, 2e5, 2e5, 300.0], [2e6, 2e5, 2e5, 300]]).tolist() == [True, False]
    with pytest.raises(ModelError, match="lower bound"):
        Parameter("engine.mass", lower=2.0, upper=1.0)
    v = ps.as_vector()
    v[0] = -5.0
    with pytest.raises(ModelError, match=r"mount1\.rates\[0\]"):
        ps.with_vector(v)
    v[0] = np.nan
    with pytest.raises(ModelError, match="non-finite"):
        ps.with_vector(v)
    with pytest.raises(ModelError, match="expected a vector of 4"):
        ps.with_vector([1.0, 2.0])


@pytest.mark.parametrize("name, pattern", [
    ("mount9.rates", "neither a body nor a mount"),
    ("engine.weight", "a body has mass, cg, inertia"),
    ("mount1.rates.foreaft", "entries of rates are compression, lateral, fore_aft"),
    ("engine.inertia.yx", "entries of inertia are"),
    ("", "non-empty"),
])
def test_unknown_names_are_refused(v6, name, pattern):
    with pytest.raises(ModelError, match=pattern):
        ParameterSet(v6, [name])


def test_former_study_names_point_to_the_new_ones(v6):
    lay = kernel.Layout.of(v6)
    assert old_name_hint("mass", lay) == "renamed: use engine.mass"
    assert old_name_hint("inertia.xy", lay) == "renamed: use engine.inertia.xy"
    assert old_name_hint("mount1.rate.foreaft", lay) == "renamed: use mount1.rates.fore_aft"
    assert old_name_hint("mount2.angle.y", lay) == "renamed: use mount2.angles_deg.y"
    assert old_name_hint("mount2.rates.compression", lay) == ""
    with pytest.raises(ModelError) as exc:
        resolve("mount1.rate.compression", lay)
    assert exc.value.hint == "renamed: use mount1.rates.compression"


# --------------------------------------------------------------------------- the layer below the analysis
def test_the_parameter_layer_needs_no_analysis():
    """engsim.parameters imports only engsim.model and engsim.errors (function-level imports included): it builds
    kernel arrays from engsim.model.arrays, which engsim.analysis.kernel re-exports."""
    import ast
    from pathlib import Path
    import engsim.parameters as p
    used = set()
    for path in Path(p.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("engsim"):
                used.add(".".join(node.module.split(".")[:2]))
            elif isinstance(node, ast.Import):
                used.update(".".join(a.name.split(".")[:2]) for a in node.names if a.name.startswith("engsim"))
    assert used <= {"engsim.model", "engsim.errors", "engsim.parameters"}, used
    from engsim.analysis import kernel
    from engsim.model import arrays
    assert kernel.SystemArrays is arrays.SystemArrays and kernel.Layout is arrays.Layout
    assert arrays.Layout.of(engsim.read_input(engsim.example_path("v6-diesel-cradle"))).dof_names[6] == "cradle.X"


def test_the_variable_reader_lives_in_the_parameter_layer():
    import engsim.parameters as p
    from engsim.studies import optimize
    assert optimize.read_variables is p.read_variables and optimize.VariableSpec is p.VariableSpec
    assert optimize.variables_parameter_set is p.variables_parameter_set and optimize.Variable is p.Variable


def test_entry_names_need_no_layout():
    from engsim.parameters import entry_names, scalar_names
    from engsim.model.arrays import Layout
    layout = Layout.of(engsim.read_input(engsim.example_path("v6-diesel")))
    for name in ("mount1.rates", "mount2.position.z", "engine.inertia", "engine.mass", "mount3.angles_deg"):
        assert list(entry_names(name)) == scalar_names(name, layout)
    for name in ("mount1.rate", "engine.mass.x", "mount1.rates.up", "mount1", 3):
        assert entry_names(name) is None

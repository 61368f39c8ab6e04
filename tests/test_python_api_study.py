"""A study built in code, without files: the study file's tables as objects, the same cases as the file."""

from __future__ import annotations

import json

import numpy as np
import pytest

from engsim.errors import ModelError
from engsim.examples import example_path
from engsim.io import read_input
from engsim.studies import batch
from engsim.studies.design import (DesignOfExperiments, LevelParameter, MonteCarlo, Targets, ToleranceParameter,
                                   build_study, read_study)

STUDY = """example = "v6-diesel"
name = "in code"
[doe]
type = "latin-hypercube"
samples = 6
seed = 3
[[doe.parameters]]
name = "mount2.angles_deg.y"
range = [-45.0, -30.0]
[[doe.parameters]]
name = "mount4.rates"
scale = [0.8, 1.2]
[monte_carlo]
samples = 4
seed = 11
distribution = "uniform"
[[monte_carlo.parameters]]
name = "engine.mass"
tolerance_percent = 5
[targets]
min_dominant_ke_percent = 50
frequency_band_hz = [4.0, 20.0]
"""


def in_code():
    return build_study(
        read_input(example_path("v6-diesel")), name="in code",
        doe=DesignOfExperiments([LevelParameter("mount2.angles_deg.y", range=[-45.0, -30.0]),
                                 LevelParameter("mount4.rates", scale=[0.8, 1.2])],
                                type="latin-hypercube", samples=6, seed=3),
        monte_carlo=MonteCarlo(4, seed=11, distribution="uniform",
                               parameters=[ToleranceParameter("engine.mass", tolerance_percent=5)]),
        targets=Targets(min_dominant_ke_percent=50, frequency_band_hz=[4.0, 20.0]))


def test_a_study_built_in_code_has_the_cases_of_the_file(tmp_path):
    """The same cases, labels, varied parameters and targets.  The digest differs, on purpose: a file's
    hashes its text (comments included: what existing results folders' keys were made from, so that a
    resumed batch finds its cases), a code-built study's its base system (as TOML) and its tables."""
    (tmp_path / "s.study.toml").write_text(STUDY)
    file = read_study(tmp_path / "s.study.toml")
    code = in_code()
    assert len(code) == len(file) == 24 and code.name == file.name and code.units == file.units
    assert code.arrays.labels == file.arrays.labels
    for name in ("rates", "positions", "angles", "mass", "inertia", "cg"):
        a, b = getattr(code.arrays, name, None), getattr(file.arrays, name, None)
        if a is not None:
            np.testing.assert_array_equal(a, b)
    assert code.parameters.names == file.parameters.names and code.targets == file.targets
    assert code.system(7) == file.system(7)
    assert code.digest != file.digest and code.digest == in_code().digest  # fixed by the tables


def test_a_study_built_in_code_runs_through_the_batch_without_input_files(tmp_path):
    (tmp_path / "s.study.toml").write_text(STUDY)
    code, file = in_code(), read_study(tmp_path / "s.study.toml")
    s = batch.run_batch(tmp_path / "code", studies=[code])
    f = batch.run_batch(tmp_path / "file", studies=[file])
    assert s.total == 24 and s.failed == 0 and s.stats == f.stats and s.targets == f.targets
    rc = [json.loads(x) for x in (tmp_path / "code" / "results.jsonl").read_text().splitlines()]
    rf = [json.loads(x) for x in (tmp_path / "file" / "results.jsonl").read_text().splitlines()]
    assert [r["frequencies_hz"] for r in rc] == [r["frequencies_hz"] for r in rf]
    assert [r["label"] for r in rc] == [r["label"] for r in rf]


@pytest.mark.parametrize("make, field, text", [
    (lambda: LevelParameter("mount1.rates", values=[1.0], range=[1.0, 2.0]), "values", "exactly one of"),
    (lambda: LevelParameter("mount1.rates", scale=[]), "scale", "must be a list of numbers"),
    (lambda: DesignOfExperiments([LevelParameter("mount1.rates", scale=[1.2, 0.8])], type="latin-hypercube",
                                 samples=3), "parameters[0].scale", "lo > hi"),
    (lambda: DesignOfExperiments([LevelParameter("mount1.rates", scale=[0.8])], samples=3), "samples",
     "samples is for latin-hypercube"),
    (lambda: DesignOfExperiments([], type="full-factorial"), "parameters", "has no"),
    (lambda: MonteCarlo(0), "samples", "samples = N"),
    (lambda: MonteCarlo(3, distribution="beta"), "distribution", "unknown distribution"),
    (lambda: MonteCarlo(3, rate_tolerance_percent=5, parameters=[ToleranceParameter("engine.mass", 5)]),
     "rate_tolerance_percent", "not both"),
    (lambda: ToleranceParameter("engine.mass", 100), "tolerance_percent", r"percentage in \[0, 100\)"),
    (lambda: Targets(frequency_band_hz=[5, 1]), "frequency_band_hz", "lo <= hi"),
    (lambda: build_study(read_input(example_path("v6-diesel")),
                         doe=DesignOfExperiments([LevelParameter("mount9.rates", scale=[1.0])])),
     "doe.parameters[0].name", "neither a body nor a mount"),
])
def test_each_table_checks_itself_with_the_files_rules(make, field, text):
    with pytest.raises(ModelError, match=text) as info:
        make()
    assert info.value.field == field

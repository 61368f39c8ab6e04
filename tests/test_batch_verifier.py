"""The studies' batch runs no simulation: a verification and videos are callables handed in."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass

import pytest

from engsim.errors import OptionError
from engsim.studies import batch
from engsim.studies.batch import BatchOptions
from engsim.studies.design import read_study


@dataclass(frozen=True)
class CheckOptions:
    """Options of the fake verification (a dataclass, as :class:`engsim.sim.verify.VerifyOptions`)."""

    rtol: float = 1e-3


def fake_verifier(system, options) -> dict:
    """A module-level verifier (it pickles for the process pool): the options and the system's mass."""
    return {"passed": True, "failures": [], "max_rel_error": 0.0, "mass": system.body.mass, "rtol": options.rtol}


def fake_renderer(system, folder) -> None:
    folder.mkdir(parents=True)
    (folder / "mode1.txt").write_text(f"{system.body.mass}\n")


@pytest.fixture
def study(tmp_path):
    p = tmp_path / "s.study.toml"
    p.write_text('example = "v6-diesel"\n[monte_carlo]\nsamples = 3\nseed = 1\n')
    return read_study(p)


def test_a_verification_without_a_verifier_is_refused_before_anything_is_written(tmp_path, study):
    for kwargs in ({"verify": True}, {"options": BatchOptions(verify=CheckOptions())},
                   {"options": BatchOptions(animate=True)}):
        with pytest.raises(OptionError) as info:
            batch.run_batch(tmp_path / "out", studies=[study], **kwargs)
        assert "engsim.workflows.batch.run_batch" in str(info.value)
        assert "verifier=" in str(info.value) or "renderer=" in str(info.value)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("workers", [1, 2])
def test_a_verifier_handed_in_runs_on_every_case_and_keeps_the_keys(tmp_path, study, workers):
    """verifier= and renderer= reach each case (pickled into the pool's processes); the keys are those of a
    run with the same verification options (the callables are not part of a case's key)."""
    options = BatchOptions(verify=CheckOptions(rtol=2e-3), animate=True)
    s = batch.run_batch(tmp_path / "out", studies=[study], options=options, verifier=fake_verifier,
                        renderer=fake_renderer, executor=batch.LocalExecutor(workers))
    assert s.failed == 0 and s.done == 3
    recs = [json.loads(line) for line in (tmp_path / "out" / "results.jsonl").read_text().splitlines()]
    masses = {study.system(i).body.mass for i in range(3)}
    assert {r["verify"]["mass"] for r in recs} == masses and all(r["verify"]["rtol"] == 2e-3 for r in recs)
    assert all((tmp_path / "out" / "videos" / r["key"] / "mode1.txt").is_file() for r in recs)
    assert all(r["options"]["rtol"] == 2e-3 and r["options"]["verify"] for r in recs)  # part of the key
    keys = set(batch.case_systems(tmp_path / "out", studies=[study], options=options))
    assert {r["key"] for r in recs} == keys


def test_the_studies_package_imports_no_simulator():
    code = ("import sys; import engsim.studies.batch, engsim.studies.design, engsim.studies.calibrate; "
            "print(sorted(m for m in sys.modules if m == 'mujoco' or m.startswith(('engsim.sim', 'engsim.render'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"

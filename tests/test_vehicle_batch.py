"""Batch studies and file batches on a model with reduced-DOF bodies (the v6-diesel-vehicle example: an engine
on a bounce/roll/pitch body on four bounce-only wheels, 13 DOF): every case equals an independent
``engsim.solve`` of the base model with the case's value, and the records name the free DOF."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import engsim
from engsim.cli import main
from engsim.examples import example_path
from engsim.workflows.inputs import read_input

#: Two eigen-solves of the same 13-DOF system (the batched kernel against solve's path): round-off of the
#: frequencies, ~1e-15 relative; 1e-12 leaves three orders of margin.
FREQ_RTOL = 1e-12

RATES = (20000.0, 25000.0, 30000.0)


def _records(outdir):
    return [json.loads(line) for line in (outdir / "results.jsonl").read_text().splitlines()]


def test_a_doe_over_a_suspension_spring_equals_solve_per_case(tmp_path, capsys):
    study = tmp_path / "springs.study.toml"
    study.write_text('example = "v6-diesel-vehicle"\n[doe]\ntype = "full-factorial"\n[[doe.parameters]]\n'
                     f'name = "spring_fl.rates.compression"\nvalues = {list(RATES)}\n')
    out = tmp_path / "out"
    assert main(["batch", "--study", str(study), "-o", str(out)]) == 0
    capsys.readouterr()
    recs = sorted(_records(out), key=lambda r: r["label"])
    assert [r["status"] for r in recs] == ["ok"] * 3
    base = read_input(example_path("v6-diesel-vehicle"))
    assert base.n_dof == 13
    for rate, rec in zip(sorted(RATES), recs):
        assert f"={rate:g}" in rec["label"]
        mounts = tuple(dataclasses.replace(m, rates=(rate,) + tuple(m.rates[1:])) if m.name == "spring_fl" else m
                       for m in base.mounts)
        sol = engsim.solve(dataclasses.replace(base, mounts=mounts))
        np.testing.assert_allclose(rec["frequencies_hz"], sol.frequencies_hz, rtol=FREQ_RTOL)
        assert rec["dominant_dof"] == [d for d, _ in sol.dominant_dof]  # free-DOF names (no held DOF)
        assert len(rec["static"]) == 6 * base.n_bodies  # per-body 6-vectors, held entries exactly 0
        held = np.setdiff1d(np.arange(6 * base.n_bodies), base.free_index)
        assert np.all(np.asarray(rec["static"])[held] == 0.0)
    # the frequencies move with the spring: the stiffer front-left spring raises the wheel-hop and body modes
    f = np.array([r["frequencies_hz"] for r in recs])
    assert np.all(f[-1] >= f[0] - 1e-12) and np.any(f[-1] > f[0] * (1 + 1e-3))


def test_a_file_batch_of_the_vehicle_solves_it(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["batch", str(example_path("v6-diesel-vehicle")), "-o", str(out)]) == 0
    capsys.readouterr()
    (rec,) = _records(out)
    sol = engsim.solve(read_input(example_path("v6-diesel-vehicle")))
    assert rec["status"] == "ok"
    np.testing.assert_allclose(rec["frequencies_hz"], sol.frequencies_hz, rtol=FREQ_RTOL)
    assert rec["dominant_dof"] == [d for d, _ in sol.dominant_dof]

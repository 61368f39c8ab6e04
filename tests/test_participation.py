"""Modal participation of the six unit loads at the C.G. (engsim.analysis.participation, ``engsim solve
--json``'s ``modal_participation``): closed forms of a decoupled body, and the modal sum against a direct
solve of K x = F built here."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from engsim.analysis.participation import UNIT_LOADS, unit_load_participation
from engsim.analysis.solution import solve
from engsim.examples import example_path
from engsim.model.system import EngineSystem, Mount, RigidBody
from engsim.workflows.inputs import read_input

#: Eigen-decomposition and solves of a 6 x 6 (or 12 x 12) system of condition < 1e6: ~1e-16 times the
#: condition number, so 1e-9 relative leaves orders of margin.
RTOL = 1e-9
#: A decoupled mode's share of another load is round-off of the eigenvectors (~1e-16 relative): 1e-9 %.
ZERO_SHARE = 1e-9


def _decoupled(k=(2.0e5, 3.0e5, 5.0e5), a=0.3, mass=100.0, inertia=(4.0, 5.0, 6.0)):
    """A body on four identical mounts (rates k1, k2, k3 along x, y, z) at (+-a, 0, 0) and (0, +-a, 0) in its
    C.G.'s plane: the six DOF decouple, with stiffnesses 4 k1, 4 k2, 4 k3 (translations), 2 k3 a^2 (about x
    and about y) and 2 (k1 + k2) a^2 (about z)."""
    body = RigidBody(mass=mass, inertia=np.diag(inertia), cg=(0.0, 0.0, 0.0))
    pos = [(a, 0, 0), (-a, 0, 0), (0, a, 0), (0, -a, 0)]
    mounts = tuple(Mount(position=p, rates=k, name=f"m{i + 1}") for i, p in enumerate(pos))
    stiff = np.array([4 * k[0], 4 * k[1], 4 * k[2], 2 * k[2] * a * a, 2 * k[2] * a * a, 2 * (k[0] + k[1]) * a * a])
    modal_mass = np.array([mass, mass, mass, *inertia])
    return EngineSystem(body=body, mounts=mounts), stiff, modal_mass


def test_each_unit_load_of_a_decoupled_body_is_one_mode():
    system, stiff, modal_mass = _decoupled()
    p = unit_load_participation(solve(system))
    assert p.loads == UNIT_LOADS
    w2 = stiff / modal_mass
    np.testing.assert_allclose(p.natural_frequencies_hz, np.sort(np.sqrt(w2)) / (2 * np.pi), rtol=RTOL)
    for j in range(6):
        mode = int(np.argmin(np.abs(p.natural_frequencies_hz - np.sqrt(w2[j]) / (2 * np.pi))))
        # the whole load in its own mode: modal force 1 / sqrt(modal mass), compliance 1 / stiffness
        assert p.share_percent[j, mode] == pytest.approx(100.0, rel=RTOL)
        others = np.delete(p.share_percent[j], mode)
        assert np.all(np.abs(others) < ZERO_SHARE)
        assert abs(p.modal_force[j, mode]) == pytest.approx(1.0 / np.sqrt(modal_mass[j]), rel=RTOL)
        assert abs(p.modal_response[j, mode]) == pytest.approx(1.0 / (w2[j] * np.sqrt(modal_mass[j])), rel=RTOL)
        assert p.compliance[j] == pytest.approx(1.0 / stiff[j], rel=RTOL)


@pytest.mark.parametrize("example", ["v6-diesel", "v6-diesel-cradle"])
def test_the_modal_sum_is_the_static_response(example):
    sol = solve(read_input(example_path(example)))
    p = unit_load_participation(sol)
    k, v = sol.stiffness_matrix, sol.modes.vectors
    w2 = sol.modes.omega2
    for j in range(6):
        f = np.zeros(k.shape[0])
        f[j] = 1.0
        x = np.linalg.solve(k, f)
        np.testing.assert_allclose(v @ p.modal_response[j], x, rtol=0, atol=RTOL * np.abs(x).max())
        q = v.T @ f
        np.testing.assert_allclose(p.modal_force[j], q, rtol=0, atol=RTOL * np.abs(q).max())
        # symmetric K: eta = q / w^2, shares q^2 / w^2 over the compliance f . x, all positive, summing to 100
        np.testing.assert_allclose(p.modal_response[j], q / w2, rtol=0, atol=RTOL * np.abs(q / w2).max())
        assert p.compliance[j] == pytest.approx(f @ x, rel=RTOL)
        np.testing.assert_allclose(p.share_percent[j], 100 * q * q / w2 / (f @ x), rtol=0, atol=1e-9)
        assert p.share_percent[j].sum() == pytest.approx(100.0, rel=1e-12)
        assert np.all(p.share_percent[j] > -1e-12)


def test_solve_json_has_it_and_follows_the_schema(capsys):
    from jsonschema import Draft202012Validator

    from engsim.cli import main
    code = main(["solve", "--example", "v6-diesel", "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    data = json.loads(out)
    schema = json.loads((Path(__file__).resolve().parents[1] / "docs" / "schemas" / "solve.schema.json").read_text())
    Draft202012Validator(schema).validate(data)
    mp = data["modal_participation"]
    assert mp["loads"] == list(UNIT_LOADS)
    sol = solve(read_input(example_path("v6-diesel")))
    k = sol.stiffness_matrix
    # the torque about z: its compliance is K^-1's (5, 5) entry, solved here
    assert mp["compliance"][5] == pytest.approx(np.linalg.inv(k)[5, 5], rel=RTOL)
    np.testing.assert_allclose(np.sum(mp["share_percent"], axis=1), 100.0, rtol=1e-12)

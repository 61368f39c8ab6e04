"""Idle shake from the crank train (engsim.analysis.crank_idle, ``engsim frf --idle-rpm``): with a
[crank_train] the mount forces at the firing orders equal an independent sum of unit-load frequency
responses and the order response at that rpm; without one the cylinder-count approximation is unchanged."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import engsim
from engsim.analysis import frf
from engsim.analysis.crank_idle import crank_train_idle_shake, firing_orders
from engsim.examples import example_path
from engsim.io.crank_train import read_crank_train
from engsim.workflows.inputs import read_input

#: Two double-precision solves of the same well-conditioned (condition < 1e6) complex system agree to
#: ~1e-16 times the condition number; 1e-9 of the largest force leaves three orders of margin.
RTOL = 1e-9
#: The JSON's numbers are written with repr (17 significant digits): round-off only.
JSON_RTOL = 1e-12


def _i4():
    path = example_path("i4-lanchester")
    system = read_input(path)
    return system, read_crank_train(path, system)


def _cli(capsys, *argv):
    from engsim.cli import main
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _validator():
    from jsonschema import Draft202012Validator
    schema = json.loads((Path(__file__).resolve().parents[1] / "docs" / "schemas" / "frf.schema.json").read_text())
    return Draft202012Validator(schema)


def test_firing_orders_of_four_and_two_strokes():
    _, ct = _i4()
    # an inline four-stroke four fires twice a turn: orders 2, 4, 6; as a two-stroke four times a turn
    assert firing_orders(ct, 3) == (2.0, 4.0, 6.0)
    # (firing_orders reads only the cylinders and the strokes)
    assert firing_orders(SimpleNamespace(cylinders=ct.cylinders, strokes=2), 2) == (4.0, 8.0)


def test_mount_forces_are_the_sum_of_unit_load_responses_without_spin():
    """No spinning inertia: the response to the complex load F at order k is sum_j F_j times the frequency
    response to the unit load e_j at the C.G., each computed by frf (a different solver path)."""
    system, ct = _i4()
    ct = dataclasses.replace(ct, rotating_inertia=0.0)
    rpm = 850.0
    idle = crank_train_idle_shake(system, ct, rpm=rpm, harmonics=3)
    assert idle.source == "crank_train" and idle.orders == (2.0, 4.0, 6.0)
    exc = engsim.excitation(system, ct, rpm, orders=[2.0, 4.0, 6.0])
    units = ["force:x", "force:y", "force:z", "torque:x", "torque:y", "torque:z"]
    for h, ol in enumerate(exc.orders):
        hz = ol.order * rpm / 60.0
        assert idle.harmonics_hz[h] == pytest.approx(hz, rel=1e-15)
        expected = np.zeros((system.n_mounts, 3), complex)
        for name, amp in zip(units, ol.load):
            resp = frf.frequency_response(system, frf.parse_excitation(name, system), [hz])
            expected += amp * resp.mount_forces[0]
        scale = np.abs(expected).max()
        assert scale > 0
        np.testing.assert_allclose(idle.mount_forces[h], expected, rtol=0, atol=RTOL * scale)
        # the torque stated is the moment about the crank axis
        assert idle.amplitudes[h] == pytest.approx(abs(ol.moment @ np.asarray(ct.crank_axis)), rel=1e-12)


def test_mount_forces_equal_the_order_response_at_the_firing_orders():
    system, ct = _i4()
    rpm = 800.0
    idle = crank_train_idle_shake(system, ct, rpm=rpm, harmonics=2)
    n = len(ct.cylinders)
    resp = engsim.order_response(system, ct, [rpm], [n / 2, n])  # the four-stroke's firing orders
    scale = np.abs(resp.mount_forces_global).max()
    np.testing.assert_allclose(idle.mount_forces, resp.mount_forces_global[0], rtol=0, atol=RTOL * scale)
    # the firing frequency against the natural frequencies at that rpm (gyroscopic)
    assert idle.firing_hz == pytest.approx(n / 2 * rpm / 60, rel=1e-15)
    np.testing.assert_allclose(idle.ratio, idle.firing_hz / resp.natural_frequencies_hz[0], rtol=1e-12)


def test_cli_uses_the_crank_train_and_says_so(capsys):
    code, out, err = _cli(capsys, "frf", "--example", "i4-lanchester", "--n", "20", "--idle-rpm", "800", "--json")
    assert code == 0, err
    data = json.loads(out)
    _validator().validate(data)
    idle = data["idle_shake"]
    assert idle["source"] == "crank_train" and idle["orders"] == [2.0, 4.0, 6.0]
    system, ct = _i4()
    resp = engsim.order_response(system, ct, [800.0], [2.0, 4.0, 6.0])
    expected = np.abs(resp.mount_forces_global[0])
    np.testing.assert_allclose(idle["mount_forces"]["magnitude"], expected, rtol=0,
                               atol=JSON_RTOL * expected.max())
    code, out, err = _cli(capsys, "frf", "--example", "i4-lanchester", "--n", "20", "--idle-rpm", "800")
    assert code == 0, err
    assert "excitation: the crank train's load at the firing orders 2, 4, 6" in out


def test_cli_without_a_crank_train_keeps_the_cylinder_count(capsys):
    code, out, err = _cli(capsys, "frf", "--example", "v6-diesel", "--n", "20", "--idle-rpm", "700", "--json")
    assert code == 0, err
    idle = json.loads(out)["idle_shake"]
    assert idle["source"] == "cylinder_count" and idle["orders"] == [3.0, 6.0, 9.0]
    system = read_input(example_path("v6-diesel"))
    ref = frf.idle_shake(system, rpm=700.0, cylinders=6, amplitude=100.0)
    expected = np.abs(ref.mount_forces)
    np.testing.assert_allclose(idle["mount_forces"]["magnitude"], expected, rtol=0, atol=JSON_RTOL * expected.max())
    assert idle["torque_amplitude_nm"] == [100.0, 100.0, 100.0]
    code, out, err = _cli(capsys, "frf", "--example", "v6-diesel", "--n", "20", "--idle-rpm", "700")
    assert "excitation: the cylinder-count approximation" in out


def test_bad_harmonics_is_one_line(capsys):
    code, out, err = _cli(capsys, "frf", "--example", "i4-lanchester", "--n", "20", "--idle-rpm", "800",
                          "--harmonics", "0")
    assert code == 2 and "--harmonics" in err and len(err.strip().splitlines()) == 1


def test_cylinder_count_flags_beside_a_crank_train_are_named_unused(capsys):
    code, out, err = _cli(capsys, "frf", "--example", "i4-lanchester", "--n", "20", "--idle-rpm", "800",
                          "--cylinders", "6", "--torque-amplitude", "50")
    assert code == 0
    warnings = [line for line in err.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and "--cylinders and --torque-amplitude not used" in warnings[0]
    assert "orders 2, 4, 6" in out  # the crank train's four cylinders, not the six given


def test_mount_moments_are_the_sum_of_unit_load_responses():
    """Rotational mount rates: the crank-train idle shake's mount moments equal the sum over the order's load
    components of frf's moments for each unit load (no spin: the same linear system on both sides)."""
    system, ct = _i4()
    ct = dataclasses.replace(ct, rotating_inertia=0.0)
    mounts = list(system.mounts)
    mounts[0] = dataclasses.replace(mounts[0], rotational_rates=(300.0, 500.0, 800.0),
                                    rotational_viscous=(0.5, 0.5, 0.5))
    system = dataclasses.replace(system, mounts=tuple(mounts))
    rpm = 850.0
    idle = crank_train_idle_shake(system, ct, rpm=rpm, harmonics=2)
    assert idle.mount_moments is not None
    exc = engsim.excitation(system, ct, rpm, orders=list(idle.orders))
    units = ["force:x", "force:y", "force:z", "torque:x", "torque:y", "torque:z"]
    for h, ol in enumerate(exc.orders):
        expected = np.zeros((system.n_mounts, 3), complex)
        for name, amp in zip(units, ol.load):
            resp = frf.frequency_response(system, frf.parse_excitation(name, system), [idle.harmonics_hz[h]])
            expected += amp * resp.mount_moments[0]
        scale = np.abs(expected).max()
        assert scale > 0 and np.all(idle.mount_moments[h][1:] == 0)  # only mount 0 has rotational rates
        np.testing.assert_allclose(idle.mount_moments[h], expected, rtol=0, atol=RTOL * scale)

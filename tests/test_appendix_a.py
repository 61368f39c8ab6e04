"""Reproduce every number ENGSIM printed in the thesis's Appendix A sample run.

Expected values come only from tests/data/appendix-a-expected.json (the
printout).  Unless said otherwise a value printed with d decimals is matched
to half a unit of its last digit (``HALF_UNIT``) plus a rounding guard of
1e-9 (``ROUND_GUARD``), i.e. to the printed digit.
"""

from __future__ import annotations

import numpy as np
import pytest

from engsim.analysis.linear import normalize

#: a value is matched to its printed digit: |computed - printed| <= half a unit
#: of the last printed place (+ ROUND_GUARD for binary round-off at the tie).
ROUND_GUARD = 1e-9


def half_unit(decimals: int) -> float:
    return 0.5 * 10.0 ** (-decimals) + ROUND_GUARD


#: ENGSIM Rev. 7.1 ran in single precision: its printed stiffness matrix is not
#: symmetric (569.74 vs 569.73), its off-diagonal zeros print as 0.04/0.02
#: (float32 sin(180 deg) = -8.7e-8 times a 4.6e5 N/m rate), and its
#: translational trace is 1.25 N/m below the sum of the twelve mount rates,
#: which no rotation can change. Entries are therefore matched to the
#: printed digit OR to single-precision accumulation, 1e-6 of the largest
#: entry (1.07 N/m here; float32 epsilon 6e-8 over ~20 operations).
FLOAT32_ACCUMULATION = 1e-6


def test_mass(v6, expected):
    assert v6.weight == pytest.approx(expected["weight_n"], abs=half_unit(2))
    assert v6.body.mass == pytest.approx(expected["mass_kg"], abs=half_unit(2))
    np.testing.assert_allclose(v6.body.cg, expected["cg_global_m"], rtol=0, atol=half_unit(4))


def test_local_mount_coordinates(v6, expected):
    np.testing.assert_allclose(v6.mount_offsets(), expected["mount_local_m"], rtol=0, atol=half_unit(4))


def test_mass_matrix(v6_solution, expected):
    np.testing.assert_allclose(v6_solution.mass_matrix, expected["mass_matrix"], rtol=0, atol=half_unit(2))


def test_stiffness_matrix(v6_solution, expected):
    k_exp = np.array(expected["stiffness_matrix"])
    tol = max(half_unit(2), FLOAT32_ACCUMULATION * np.abs(k_exp).max())
    np.testing.assert_allclose(v6_solution.stiffness_matrix, k_exp, rtol=0, atol=tol)


def test_stiffness_matrix_trace_is_rotation_invariant(v6, v6_solution):
    # independent check of the assembly: tr(K_tt) = sum of all mount rates
    assert np.trace(v6_solution.stiffness_matrix[:3, :3]) == pytest.approx(
        sum(sum(m.rates) for m in v6.mounts), rel=1e-14)


def test_literal_thesis_eq29_does_not_reproduce_printout(v6, expected):
    """Pins the convention: the chapter-4 matrices used literally in Eq. 29/30 fail."""
    def rx(t):
        c, s = np.cos(t), np.sin(t)
        return np.array([[1, 0, 0], [0, c, s], [0, -s, c]])

    def ry(t):
        c, s = np.cos(t), np.sin(t)
        return np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])

    def rz(t):
        c, s = np.cos(t), np.sin(t)
        return np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])

    def assemble(rotation_of):
        k = np.zeros((6, 6))
        for m, p in zip(v6.mounts, v6.mount_offsets()):
            r = rotation_of(*np.radians(m.angles_deg))
            k3 = r @ np.diag(m.rates) @ r.T
            t = np.hstack([np.eye(3), -np.array([[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]])])
            k += t.T @ k3 @ t
        return k

    k_exp = np.array(expected["stiffness_matrix"])
    literal = assemble(lambda ax, ay, az: rz(az) @ ry(ay) @ rx(ax))
    assert np.abs(literal - k_exp).max() > 1e4
    working = assemble(lambda ax, ay, az: (rx(ax) @ ry(ay) @ rz(az)).T)
    assert np.abs(working - k_exp).max() < 1.0


def test_frequencies(v6_solution, expected):
    np.testing.assert_allclose(v6_solution.frequencies_hz, expected["natural_frequencies_hz"],
                               rtol=0, atol=half_unit(2))


def test_mode_shapes_largest_dof(v6_solution, expected):
    np.testing.assert_allclose(v6_solution.shapes("largest"),
                               expected["mode_shapes_largest_dof_columns_are_modes"], rtol=0, atol=half_unit(3))


def test_elastic_center(v6_solution, expected):
    np.testing.assert_allclose(v6_solution.elastic.point, expected["center_of_elasticity_m"],
                               rtol=0, atol=half_unit(6))


#: The printed rotation matrix carries ENGSIM's float32 noise in its sixth
#: decimal: the axes computed (in double) from the PRINTED stiffness matrix
#: differ from the printed axes by up to 5.6e-7, more than half a unit (5e-7).
#: float32 epsilon (6e-8) times the ~10x amplification of inverting K gives
#: 1e-6, the tolerance used for the axes' components.
ELASTIC_AXES_FLOAT32 = 1e-6


@pytest.mark.parametrize("source", ["computed K", "printed K"])
def test_elastic_axes_rows_up_to_sign(v6_solution, expected, source):
    if source == "computed K":
        ea = v6_solution.elastic
    else:  # the algorithm alone, fed ENGSIM's own (rounded, symmetrized) matrix
        from engsim.analysis.properties import elastic_axes
        k = np.array(expected["stiffness_matrix"])
        ea = elastic_axes(0.5 * (k + k.T))
        np.testing.assert_allclose(ea.point, expected["center_of_elasticity_m"], rtol=0, atol=half_unit(6))
    exp = np.array(expected["elastic_center_rotation_matrix"])
    for g, e in zip(ea.axes, exp):
        sign = np.sign(g @ e)
        np.testing.assert_allclose(sign * g, e, rtol=0, atol=ELASTIC_AXES_FLOAT32)


def test_elastic_axes_definition(v6_solution):
    """Independent of the printout: at the center of elasticity, a force along
    an elastic axis rotates the body about that same axis only."""
    ea = v6_solution.elastic
    a = np.linalg.inv(v6_solution.stiffness_matrix)
    c = ea.point
    for axis in ea.axes:
        moment = np.cross(c, axis)  # unit force along the axis applied at c
        x = a @ np.concatenate([axis, moment])
        rot = x[3:]
        np.testing.assert_allclose(np.cross(rot, axis), 0, atol=1e-9 * np.linalg.norm(rot))
    np.testing.assert_allclose(ea.axes @ ea.axes.T, np.eye(3), atol=1e-12)


def test_torque_axis_direction(v6_solution, expected):
    point = np.array(expected["torque_axis_point_from_cg"])
    # scale the computed unit direction to the printed point's largest
    # component (Y, 5.25); its own rounding (+-0.005 of 5.25) then moves the
    # other components by up to 0.005 * |c| / 5.25 on top of their rounding.
    d = v6_solution.torque_axis * point[1] / v6_solution.torque_axis[1]
    tol = half_unit(2) + half_unit(2) * np.abs(point) / abs(point[1])
    assert np.all(np.abs(d - point) <= tol)


def test_static_deflection(v6_solution, expected):
    assert v6_solution.static.ratio == expected["dynamic_to_static_stiffness_ratio"]
    np.testing.assert_allclose(v6_solution.static.cg, expected["static_deflection_cg"], rtol=0, atol=half_unit(5))
    np.testing.assert_allclose(v6_solution.static.mounts, expected["static_deflection_mounts_m"],
                               rtol=0, atol=half_unit(5))


def test_mount_forces(v6_solution, expected):
    exp = np.array(expected["normalized_mount_forces"]["by_mode_then_mount"])
    np.testing.assert_allclose(v6_solution.mount_forces, exp, rtol=0, atol=half_unit(2))


def test_other_normalizations_are_rescalings(v6_solution):
    m, k = v6_solution.mass_matrix, v6_solution.stiffness_matrix
    vm = v6_solution.shapes("mass")
    vk = v6_solution.shapes("stiffness")
    np.testing.assert_allclose(vm.T @ m @ vm, np.eye(6), atol=1e-12)
    np.testing.assert_allclose(vk.T @ k @ vk, np.eye(6), atol=1e-12)
    # same shapes as the largest-DOF ones, same sign
    np.testing.assert_allclose(normalize(vm, "largest"), v6_solution.shapes("largest"), atol=1e-12)
    np.testing.assert_allclose(normalize(vk, "largest"), v6_solution.shapes("largest"), atol=1e-12)


def test_measured_frequencies_within_thesis_claim(v6_solution, expected):
    """Not a test of the code: the model agrees with Oldsmobile's test within
    the 'about ten percent' (max 15.6 %) the thesis reports (Table 1)."""
    measured = expected["measured_frequencies_hz_oldsmobile_modal_test"]
    for f, fm in zip(v6_solution.frequencies_hz, measured):
        if fm is not None:
            assert abs(f / fm - 1) < 0.16

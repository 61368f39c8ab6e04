"""Report units: SI (the library's, and JSON's always) or the mm system engineers read.

``--units mm`` scales what a text report, a CSV or a plot shows; nothing is
computed in mm.  The factors and names are :mod:`engsim.model.units`' (one table).

Force (N), moment per length (N*m/m = N) and force per radian (N/rad), mass,
angles, frequencies and percentages are the same in both.
"""

from __future__ import annotations

import numpy as np

from engsim.model.units import UNIT_SYSTEMS, check_unit_system, from_si, unit_name

__all__ = ["UNITS", "factor", "name", "scale_dof_matrix", "scale_dof_vector", "check_units"]

#: The unit systems a report can show (the one table: :mod:`engsim.model.units`).
UNITS = UNIT_SYSTEMS


def check_units(units: str) -> str:
    return check_unit_system(units)


def factor(units: str, quantity: str) -> float:
    """SI number times this = the number shown in ``units``."""
    return from_si(units, quantity)


def name(units: str, quantity: str) -> str:
    return unit_name(units, quantity)


def scale_dof_vector(x, units: str) -> np.ndarray:
    """(..., 6n) motions (m, rad per body): translations in the report's length unit, rotations as they are."""
    x = np.array(x, dtype=float)
    f = factor(units, "length")
    if f != 1.0:
        v = x.reshape(x.shape[:-1] + (-1, 6))
        v[..., :3] *= f
    return x


def scale_dof_matrix(a, units: str, kind: str) -> np.ndarray:
    """(6n, 6n) mass (``"mass"``), stiffness (``"stiffness"``) or viscous (``"viscous"``) matrix in ``units``.

    Translation-translation blocks scale like the translational quantity, rotation-rotation blocks like
    the rotational one; the coupling blocks (N/rad, N, kg*m) are ``length`` -> scaled by the length only
    for the mass matrix (kg*m), not for stiffness or damping (N/rad and N*s/rad do not contain a length).
    """
    a = np.array(a, dtype=float)
    if units == "SI":
        return a
    n = a.shape[-1] // 6
    t = np.zeros(6 * n, bool)
    for b in range(n):
        t[6 * b:6 * b + 3] = True
    r = ~t
    tt, rr = {"mass": (1.0, factor(units, "inertia")),
              "stiffness": (factor(units, "stiffness"), factor(units, "rot_stiffness")),
              "viscous": (factor(units, "viscous"), factor(units, "rot_viscous"))}[kind]
    coupling = factor(units, "length") if kind == "mass" else 1.0
    out = a.copy()
    out[np.ix_(t, t)] *= tt
    out[np.ix_(r, r)] *= rr
    out[np.ix_(t, r)] *= coupling
    out[np.ix_(r, t)] *= coupling
    return out

"""Report units: SI (the library's, and JSON's always) or the mm system engineers read.

``--units mm`` scales what a text report, a CSV or a plot shows; nothing is
computed in mm.  Factors turn an SI number into the shown one:

========== ============== ================ ========
quantity   SI             mm               factor
========== ============== ================ ========
length     m              mm               1e3
stiffness  N/m            N/mm             1e-3
rot_stiff  N*m/rad        N*mm/rad         1e3
viscous    N*s/m          N*s/mm           1e-3
rot_visc   N*m*s/rad      N*mm*s/rad       1e3
inertia    kg*m^2         kg*mm^2          1e6
========== ============== ================ ========

Force (N), moment per length (N*m/m = N) and force per radian (N/rad), mass,
angles, frequencies and percentages are the same in both.
"""

from __future__ import annotations

import numpy as np

from engsim.errors import OptionError

__all__ = ["UNITS", "factor", "name", "scale_dof_matrix", "scale_dof_vector", "check_units"]

#: The unit systems a report can show.
UNITS = ("SI", "mm")

_FACTORS = {
    "SI": {"length": 1.0, "stiffness": 1.0, "rot_stiffness": 1.0, "viscous": 1.0, "rot_viscous": 1.0,
           "inertia": 1.0},
    "mm": {"length": 1e3, "stiffness": 1e-3, "rot_stiffness": 1e3, "viscous": 1e-3, "rot_viscous": 1e3,
           "inertia": 1e6},
}
_NAMES = {
    "SI": {"length": "m", "stiffness": "N/m", "rot_stiffness": "N*m/rad", "viscous": "N*s/m",
           "rot_viscous": "N*m*s/rad", "inertia": "kg*m^2", "force_per_length": "N/m", "moment": "N*m"},
    "mm": {"length": "mm", "stiffness": "N/mm", "rot_stiffness": "N*mm/rad", "viscous": "N*s/mm",
           "rot_viscous": "N*mm*s/rad", "inertia": "kg*mm^2", "force_per_length": "N/mm", "moment": "N*mm"},
}


def check_units(units: str) -> str:
    if units not in UNITS:
        raise OptionError(f"unknown units {units!r}; use one of {', '.join(UNITS)}")
    return units


def factor(units: str, quantity: str) -> float:
    """SI number times this = the number shown in ``units``."""
    return _FACTORS[check_units(units)][quantity]


def name(units: str, quantity: str) -> str:
    return _NAMES[check_units(units)][quantity]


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

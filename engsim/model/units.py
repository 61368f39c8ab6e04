"""The unit systems of engsim's files and reports: the one table of factors and unit names.

engsim computes in SI.  A file or a report may use ``"mm"``, the units the industry uses (mm, N/mm,
N*s/mm, kg*mm^2; mass always kg, angles always degrees, gravity always m/s^2).  Every factor is a power
of ten, kept here as its exponent: a reader shifts the decimal number as written (exact), a report
multiplies by the double nearest the power.

==================  ==========  ============  ===================================
quantity            SI          mm            exponent (SI value = mm number x 10^e)
==================  ==========  ============  ===================================
mass                kg          kg            0
length              m           mm            -3
stiffness           N/m         N/mm          3
rot_stiffness       N*m/rad     N*mm/rad      -3
viscous             N*s/m       N*s/mm        3
rot_viscous         N*m*s/rad   N*mm*s/rad    -3
inertia             kg*m^2      kg*mm^2       -6
force_per_length    N/m         N/mm          3
moment              N*m         N*mm          -3
angle               deg         deg           0
none                (none)      (none)        0
==================  ==========  ============  ===================================
"""

from __future__ import annotations

from engsim.errors import OptionError

__all__ = ["UNIT_SYSTEMS", "QUANTITIES", "EXPONENTS", "NAMES", "check_unit_system", "to_si", "from_si",
           "unit_name"]

#: the unit systems, SI first (the default everywhere)
UNIT_SYSTEMS = ("SI", "mm")

#: quantity -> (SI name, mm name, exponent of the mm factor: SI value = mm number * 10**exponent)
_TABLE = {
    "mass": ("kg", "kg", 0),
    "length": ("m", "mm", -3),
    "stiffness": ("N/m", "N/mm", 3),
    "rot_stiffness": ("N*m/rad", "N*mm/rad", -3),
    "viscous": ("N*s/m", "N*s/mm", 3),
    "rot_viscous": ("N*m*s/rad", "N*mm*s/rad", -3),
    "inertia": ("kg*m^2", "kg*mm^2", -6),
    "force_per_length": ("N/m", "N/mm", 3),
    "moment": ("N*m", "N*mm", -3),
    "angle": ("deg", "deg", 0),
    "none": ("", "", 0),
}
QUANTITIES = tuple(_TABLE)
#: unit system -> quantity -> power of ten that takes a number written in it to SI
EXPONENTS = {"SI": {q: 0 for q in _TABLE}, "mm": {q: e for q, (_, _, e) in _TABLE.items()}}
#: unit system -> quantity -> the unit's name
NAMES = {"SI": {q: si for q, (si, _, _) in _TABLE.items()}, "mm": {q: mm for q, (_, mm, _) in _TABLE.items()}}
# the doubles nearest the powers of ten (float("1e-3") is the double nearest 0.001, exactly what a file's
# "1e-3" reads as)
_TO_SI = {u: {q: float(f"1e{e}") for q, e in exps.items()} for u, exps in EXPONENTS.items()}
_FROM_SI = {u: {q: float(f"1e{-e}") for q, e in exps.items()} for u, exps in EXPONENTS.items()}


def check_unit_system(units) -> str:
    """``units`` when it is one of :data:`UNIT_SYSTEMS`, else an :class:`~engsim.errors.OptionError`."""
    if not isinstance(units, str) or units not in EXPONENTS:
        raise OptionError(f"unknown unit system {units!r}; use one of {', '.join(UNIT_SYSTEMS)}")
    return units


def to_si(units: str, quantity: str) -> float:
    """Factor that takes a number in ``units`` to SI (``0.001`` for a length in mm)."""
    return _TO_SI[check_unit_system(units)][quantity]


def from_si(units: str, quantity: str) -> float:
    """Factor that takes an SI number to ``units`` (``1000.0`` for a length in mm)."""
    return _FROM_SI[check_unit_system(units)][quantity]


def unit_name(units: str, quantity: str) -> str:
    """The name of ``quantity``'s unit in ``units`` (``"N/mm"`` for a stiffness in mm)."""
    return NAMES[check_unit_system(units)][quantity]

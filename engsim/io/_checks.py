"""Checks shared by the input readers that need the linear model."""

from __future__ import annotations

import warnings

from engsim.errors import InputError, InputWarning, ModelError
from engsim.analysis.linear import mass_matrix, modes, stiffness_matrix
from engsim.analysis.properties import principal_axes_mismatch_deg

#: The given principal axes are checked against the inertia matrix; half a
#: degree is above the rounding of angles printed to 0.01 deg and of a matrix
#: printed to 0.01 kg m^2, and below any real mistake in the data.
PRINCIPAL_AXES_TOLERANCE_DEG = 0.5


def check_system(system, *, path, line, field):
    """Raise InputError when the mounts leave a rigid-body mode free."""
    try:
        modes(mass_matrix(system), stiffness_matrix(system), dof_names=system.dof_names)
    except ModelError as exc:
        raise InputError(exc.message, path=path, line=line, field=field, hint=exc.hint) from None


def check_principal_axes(body, *, path, line):
    """Warn when the given principal-axis angles disagree with the inertia matrix."""
    err = principal_axes_mismatch_deg(body.inertia_array, body.principal_angles_deg)
    if err > PRINCIPAL_AXES_TOLERANCE_DEG:
        warnings.warn(InputWarning(
            f"{path}:{line}: principal inertia axes: the given direction-cosine angles differ from the "
            f"principal axes of the inertia matrix by {err:.2f} deg (> {PRINCIPAL_AXES_TOLERANCE_DEG} deg); "
            "the inertia matrix is used"), stacklevel=3)
    return err

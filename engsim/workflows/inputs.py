"""Reading a user's input file as every command does: parsed and validated by :mod:`engsim.io`, then the
model checks that need the analysis (a rigid-body mode left free by the mounts), located at the file's
mounts."""

from __future__ import annotations

from engsim.analysis.linear import check_system
from engsim.io import read_input as _parse_input

__all__ = ["read_input", "check_system"]


def read_input(path):
    """Read a legacy or TOML input file into a checked :class:`~engsim.model.system.EngineSystem`.

    Raises
    ------
    InputError
        Any problem of the file, located (file, line, field, hint); a singular stiffness at the mounts.
    """
    return _parse_input(path, check=check_system)

"""engsim: rigid-body engine-on-mounts dynamics, cross-validated by MuJoCo.

Public names (one line each):

- :class:`EngineSystem`, :class:`RigidBody`, :class:`Mount`, :class:`CradleMount` -- the model (SI)
- :func:`solve` / :class:`Solution` -- every analytic output of ENGSIM for one system
- :func:`read_input` / :func:`write_input` -- legacy ENGSIM and TOML input files
- :func:`example_path` -- path of a bundled example (``"v6-diesel"``)
- :mod:`engsim.linear` -- M, K, C, D, undamped and complex modes, batched solves
- :mod:`engsim.properties` -- elastic axes, torque roll axis, static deflection, mount forces, KE table
- :mod:`engsim.io` -- file formats and reports
- :class:`ModelError`, :class:`InputError`, :class:`InputWarning` -- errors (ValueError subclasses)

MuJoCo is imported only by the cross-validation modules (``engsim.mjcf``,
``engsim.simulate``, ``engsim.verify``), never by the analytic side.
"""

from __future__ import annotations

from .errors import EngsimError, InputError, InputWarning, ModelError, SimulationError
from .examples import example_path
from .io import read_input, write_input
from .model import DOF_NAMES, CradleMount, EngineSystem, Mount, RigidBody
from .solution import Solution, solve

__version__ = "0.1.0"

__all__ = ["EngineSystem", "RigidBody", "Mount", "CradleMount", "DOF_NAMES", "solve", "Solution",
           "read_input", "write_input", "example_path", "EngsimError", "InputError", "InputWarning",
           "ModelError", "SimulationError", "__version__"]

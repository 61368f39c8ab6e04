"""engsim: rigid-body engine-on-mounts dynamics, cross-validated by MuJoCo.

Public names (one line each):

- :class:`EngineSystem`, :class:`RigidBody`, :class:`Mount`, :class:`CradleMount` -- the model (SI)
- :func:`solve` / :class:`Solution` -- every analytic output of ENGSIM for one system
- :func:`read_input` / :func:`write_input` -- legacy ENGSIM and TOML input files
- :func:`example_path` -- path of a bundled example (``"v6-diesel"``)
- :mod:`engsim.linear` -- M, K, C, D, undamped and complex modes, batched solves
- :mod:`engsim.properties` -- elastic axes, torque roll axis, static deflection, mount forces, KE table
- :mod:`engsim.io` -- file formats and reports
- :mod:`engsim.frf` -- damped forced response, transmitted mount forces, idle shake
- :mod:`engsim.plots` -- FRF, mount-force, KE-heatmap and frequency-map plots
- :mod:`engsim.study`, :mod:`engsim.batch` -- design studies and batch runs (local pool or Dask)
- :mod:`engsim.mjcf` -- the MuJoCo model (MjSpec) and MJCF export
- :mod:`engsim.simulate`, :mod:`engsim.identify` -- rollouts; frequency/shape identification
- :mod:`engsim.verify`, :mod:`engsim.testing` -- the cross-validation and its pytest helper
- :mod:`engsim.gl`, :mod:`engsim.render` -- offscreen GL backend choice; stills and MP4s
- :class:`ModelError`, :class:`InputError`, :class:`OptionError`, :class:`SimulationError` -- errors
  (ValueError / RuntimeError subclasses); :class:`InputWarning`

MuJoCo is imported only by ``engsim.mjcf``, ``engsim.simulate``,
``engsim.verify`` and ``engsim.render``, never by the analytic side
(``model``, ``linear``, ``properties``, ``solution``, ``io``, ``frf``,
``identify``, ``study``).
"""

from __future__ import annotations

from .errors import EngsimError, InputError, InputWarning, ModelError, OptionError, SimulationError
from .examples import example_path
from .io import read_input, write_input
from .model import DOF_NAMES, CradleMount, EngineSystem, Mount, RigidBody
from .solution import Solution, solve

__version__ = "0.1.0"

__all__ = ["EngineSystem", "RigidBody", "Mount", "CradleMount", "DOF_NAMES", "solve", "Solution",
           "read_input", "write_input", "example_path", "EngsimError", "InputError", "InputWarning",
           "ModelError", "OptionError", "SimulationError", "__version__"]

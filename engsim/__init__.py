"""engsim: rigid bodies on elastic mounts (an engine, its cradle, ...), cross-validated by MuJoCo.

Public names (one line each):

- :class:`EngineSystem`, :class:`RigidBody`, :class:`Mount`, :class:`CradleMount` -- the model (SI)
- :func:`solve` / :class:`Solution` -- every analytic output of ENGSIM for one system
- :func:`read_input` / :func:`write_input` -- legacy ENGSIM and TOML input files
- :func:`example_path` -- path of a bundled example (``"v6-diesel"``, ``"v6-diesel-cradle"``)
- :mod:`engsim.model` -- bodies, mounts, orientation (numpy only)
- :mod:`engsim.analysis` -- the batched kernel, matrices, modes, properties, forced response
- :mod:`engsim.parameters` -- named parameters, bounds, links; ``as_vector`` / ``with_vector``
- :mod:`engsim.studies` -- DOE, Monte Carlo, batch runs (local pool or Dask)
- :mod:`engsim.io` -- input file formats (legacy, TOML, GEOENG)
- :mod:`engsim.report` -- text, JSON and plots of the results
- :mod:`engsim.sim` -- the MuJoCo side: model, rollouts, identification, verification
- :mod:`engsim.render` -- offscreen GL backend choice; stills and MP4s
- :mod:`engsim.testing` -- ``assert_cross_validated`` for users' test suites
- :class:`ModelError`, :class:`InputError`, :class:`OptionError`, :class:`SimulationError` -- errors
  (ValueError / RuntimeError subclasses); :class:`InputWarning`

MuJoCo is imported only by ``engsim.sim`` and ``engsim.render``, never by the
analytic side (``model``, ``analysis``, ``parameters``, ``studies``, ``io``, ``report``).
"""

from __future__ import annotations

from engsim.errors import EngsimError, InputError, InputWarning, ModelError, OptionError, SimulationError
from engsim.examples import example_path
from engsim.io import write_input
from engsim.workflows.inputs import read_input
from engsim.model.system import DOF_NAMES, CradleMount, EngineSystem, Mount, RigidBody
from engsim.analysis.solution import Solution, solve

from engsim.util.version import ENGSIM_VERSION as __version__

__all__ = ["EngineSystem", "RigidBody", "Mount", "CradleMount", "DOF_NAMES", "solve", "Solution",
           "read_input", "write_input", "example_path", "EngsimError", "InputError", "InputWarning",
           "ModelError", "OptionError", "SimulationError", "__version__"]

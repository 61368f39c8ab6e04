"""engsim: rigid bodies on elastic mounts (an engine, its cradle, ...), cross-validated by MuJoCo.

The Python API, all without files (build the system in code, or read one with :func:`read_input`):

- :class:`EngineSystem`, :class:`RigidBody`, :class:`Mount`, :class:`CradleMount`, :class:`LoadCase`,
  :class:`MountCurve`, :class:`NamedPoint` -- the model (SI); :data:`DOF_NAMES`
- :func:`solve` / :class:`Solution` -- every analytic output of ENGSIM for one system
- :func:`static` -- the static equilibrium under gravity or a load case (nonlinear curves included)
- :func:`sensitivities` -- analytic derivatives of frequencies, shapes, KE shares, statics by any parameter
- :func:`verify` -- the MuJoCo cross-validation (``.passed``, ``.to_dict()``)
- :func:`optimize` with :class:`DesignSpec`, :class:`Variable`, :class:`Constraint`, :class:`Objective`
- :func:`calibrate` with :class:`MeasuredMode` and :class:`CalibrationParameter`
- :class:`Study` and :func:`run_batch` -- DOE and Monte Carlo studies, batches of verifications
- :func:`write_report` -- the self-contained HTML design report
- :func:`read_crank_train`, :func:`excitation`, :func:`order_response` -- the crank train's load by engine
  order, and the mount forces it causes over rpm (with the Campbell diagram's crossings)
- :func:`read_input` / :func:`write_input` -- legacy ENGSIM and TOML input files; :func:`example_path`
- :class:`ModelError`, :class:`InputError`, :class:`OptionError`, :class:`SimulationError` -- the one
  error family (:class:`EngsimError`; ValueError / RuntimeError subclasses); :class:`InputWarning`

The packages, top to bottom (docs/architecture.md; tests/test_architecture.py holds them to it):

- :mod:`engsim.cli` -- the ``engsim`` command, a module per subcommand
- :mod:`engsim.web` -- ``engsim serve``: the local web app that edits a layout and shows its modes
- :mod:`engsim.workflows` -- tasks across the layers (read and check an input, the report, a batch)
- :mod:`engsim.interactive` -- the guided run (``engsim interactive``)
- :mod:`engsim.testing` -- ``assert_cross_validated`` for users' test suites
- :mod:`engsim.report` -- text, JSON, plots and HTML of computed results
- :mod:`engsim.studies` -- optimization, DOE / Monte Carlo and batch runs, calibration
- :mod:`engsim.render` -- offscreen GL backend choice; stills and MP4s
- :mod:`engsim.sim` -- the MuJoCo side: model, rollouts, identification, verification
- :mod:`engsim.io` -- input file formats (legacy, TOML, GEOENG, events, measured data, tables)
- :mod:`engsim.analysis` -- the batched kernel, matrices, modes, properties, forced response
- :mod:`engsim.parameters` -- named parameters, bounds, links; ``as_vector`` / ``with_vector``
- :mod:`engsim.model` -- bodies, mounts, orientation, units (numpy only)
- :mod:`engsim.versions` -- the MuJoCo, numpy and scipy versions engsim runs with and was tested on
- :mod:`engsim.util` -- small helpers below every layer (BLAS threads, a writer thread, the version)
- :mod:`engsim.examples` -- the bundled example inputs
- :mod:`engsim.errors` -- the error and warning types

MuJoCo is imported only by ``engsim.sim`` and ``engsim.render``, never by the analytic side (``model``,
``analysis``, ``parameters``, ``studies``, ``io``, ``report``).  ``import engsim`` imports none of the
subpackages (nor numpy): every name above is loaded on first use, with what it needs and nothing more
(``engsim.solve`` brings numpy and the analysis, not the file readers; :func:`verify` brings MuJoCo).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from engsim.util.version import ENGSIM_VERSION as __version__

#: every public name, loaded on first use (``import engsim`` itself loads nothing else, not even numpy; a
#: command or a script pays for what it uses): name -> (module, attribute)
_LAZY = {
    **{name: ("engsim.model.system", name) for name in ("DOF_NAMES", "CradleMount", "EngineSystem", "LoadCase",
                                                         "Mount", "MountCurve", "NamedPoint", "RigidBody")},
    **{name: ("engsim.errors", name) for name in ("EngsimError", "InputError", "InputWarning", "ModelError",
                                                   "OptionError", "SimulationError")},
    "solve": ("engsim.analysis.solution", "solve"),
    "Solution": ("engsim.analysis.solution", "Solution"),
    "read_input": ("engsim.workflows.inputs", "read_input"),
    "write_input": ("engsim.io", "write_input"),
    "example_path": ("engsim.examples", "example_path"),
    "static": ("engsim.analysis.operating_point", "static"),
    "sensitivities": ("engsim.analysis.sensitivity", "sensitivities"),
    "verify": ("engsim.sim.verify", "verify"),
    "optimize": ("engsim.studies.optimize", "optimize"),
    "DesignSpec": ("engsim.studies.optimize", "DesignSpec"),
    "Variable": ("engsim.studies.optimize", "Variable"),
    "Constraint": ("engsim.studies.optimize", "Constraint"),
    "Objective": ("engsim.studies.optimize", "Objective"),
    "calibrate": ("engsim.studies.calibrate", "calibrate"),
    "MeasuredMode": ("engsim.io.measured", "MeasuredMode"),
    "CalibrationParameter": ("engsim.io.measured", "CalibrationParameter"),
    "Study": ("engsim.studies.design", "Study"),
    "run_batch": ("engsim.workflows.batch", "run_batch"),
    "write_report": ("engsim.workflows.report", "write_report"),
    "read_crank_train": ("engsim.io.crank_train", "read_crank_train"),
    "excitation": ("engsim.analysis.excitation", "excitation"),
    "order_response": ("engsim.analysis.orders", "order_response"),
}

if TYPE_CHECKING:  # for type checkers and editors: the names as plain imports
    from engsim.analysis.solution import Solution, solve
    from engsim.errors import EngsimError, InputError, InputWarning, ModelError, OptionError, SimulationError
    from engsim.examples import example_path
    from engsim.io import write_input
    from engsim.model.system import DOF_NAMES, CradleMount, EngineSystem, LoadCase, Mount, MountCurve, RigidBody
    from engsim.workflows.inputs import read_input

__all__ = ["EngineSystem", "RigidBody", "Mount", "CradleMount", "LoadCase", "MountCurve", "DOF_NAMES", "solve",
           "Solution", "read_input", "write_input", "example_path", "EngsimError", "InputError", "InputWarning",
           "ModelError", "OptionError", "SimulationError", "__version__",
           *[name for name in _LAZY if name not in ("EngineSystem", "RigidBody", "Mount", "CradleMount", "LoadCase",
                                                     "MountCurve", "DOF_NAMES", "solve", "Solution", "read_input",
                                                     "write_input", "example_path", "EngsimError", "InputError",
                                                     "InputWarning", "ModelError", "OptionError", "SimulationError")]]


def __getattr__(name):
    import importlib
    if name in _LAZY:
        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(module), attr)
        globals()[name] = value  # once
        return value
    if not name.startswith("_"):  # a subpackage (engsim.analysis, ...), as if imported: import engsim; engsim.io.X
        try:
            return importlib.import_module(f"engsim.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"engsim.{name}":
                raise
    raise AttributeError(f"module 'engsim' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))

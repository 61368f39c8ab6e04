"""Named parameters of a model: values as vectors, bounds, links.

A parameter is a name that addresses a value of the model, in the pinned
vocabulary that study, design and calibration files use:

- bodies by name (``engine``, ``cradle``, ...): ``<body>.mass`` (kg),
  ``<body>.cg`` and ``<body>.cg.x|y|z``, ``<body>.inertia`` and
  ``<body>.inertia.xx|yy|zz|xy|xz|yz`` (entries of the inertia TENSOR: the
  products of inertia are their negatives off the diagonal);
- mounts by name: ``<mount>.position`` and ``.position.x|y|z`` (global),
  ``<mount>.rates`` and ``.rates.compression|lateral|fore_aft``,
  ``<mount>.angles_deg`` and ``.angles_deg.x|y|z`` (rotations about the
  fixed X, Y, Z, degrees), ``<mount>.viscous`` and ``<mount>.structural``
  with the three axis names of the rates.

Values are absolute and in the units of the input file (``units="mm"``:
mm, N/mm, N*s/mm, kg*mm^2; mass always kg, angles always degrees).  A
vector name (``mount1.rates``) stands for all its entries.

:class:`ParameterSet` turns a model into a vector and back (``as_vector``,
``with_vector``, ``bounds``), and a matrix of N vectors into the kernel's
:class:`~engsim.model.arrays.SystemArrays` in one step (``to_arrays``),
which is how DOE, Monte Carlo, optimization and calibration drive the
analysis.  :class:`Link` ties entries to others: ``Link.equal`` (two
entries share a value) and ``Link.mirror`` (a position mirrored in a plane).
Nothing is mutated in place: every call returns a new model or new arrays.
:class:`Variable` is what a design or calibration may change (free within
bounds, or linked), read from files by :func:`read_variables`.

Modules:

- :mod:`engsim.parameters.vocabulary` -- names to scalar slots (:func:`resolve`, :class:`Slot`, ``UNIT_FACTORS``)
- :mod:`engsim.parameters.parameter_set` -- :class:`Parameter`, :class:`Link`, :class:`ParameterSet`
- :mod:`engsim.parameters.variables` -- :class:`Variable`, :class:`VariableSpec`, :func:`read_variables`

The parameter layer sits below the analysis: it imports only :mod:`engsim.model` and :mod:`engsim.errors`.
"""

from engsim.parameters.parameter_set import Link, Parameter, ParameterSet
from engsim.parameters.variables import (PLANES, Variable, VariableSpec, bind_variables, read_variables,
                                         variables_parameter_set)
from engsim.parameters.vocabulary import UNIT_FACTORS, Slot, entry_names, old_name_hint, resolve, scalar_names

__all__ = ["Parameter", "Link", "ParameterSet", "Slot", "UNIT_FACTORS", "scalar_names", "resolve",
           "old_name_hint", "entry_names", "Variable", "VariableSpec", "PLANES", "bind_variables",
           "read_variables", "variables_parameter_set"]

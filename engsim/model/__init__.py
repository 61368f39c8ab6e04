"""The model: rigid bodies, mounts between two bodies or a body and ground,
mount orientation.  Frozen, validated dataclasses in SI units; numpy only.

- :class:`RigidBody`, :class:`Mount`, :class:`CradleMount`, :class:`EngineSystem` -- the model
- :data:`DOF_NAMES` -- ``X Y Z THETAX THETAY THETAZ``, the six DOF of a body
- :mod:`engsim.model.system` -- the bodies, mounts, curves, dynamic mounts, load cases and the system; ``dof_names``
- :mod:`engsim.model.event` -- transient events: torque histories and ground motion in time
- :mod:`engsim.model.orientation` -- mount rotation convention (fixed X, Y, Z), ``skew``, principal axes
- :mod:`engsim.model.arrays` -- the batched form: N variants of one layout as arrays (``Layout``, ``SystemArrays``)
- :mod:`engsim.model.units` -- the unit systems (SI, mm): the one table of factors and unit names
- :mod:`engsim.model.crank_train` -- the crank train: cylinders, counterweights, balance shafts, gas pressure
"""

from engsim.model.system import (DOF_NAMES, GROUND, STANDARD_GRAVITY_ENGSIM, CradleMount, EngineSystem, Mount,
                                 RigidBody)

__all__ = ["RigidBody", "Mount", "CradleMount", "EngineSystem", "DOF_NAMES", "GROUND", "STANDARD_GRAVITY_ENGSIM"]

"""The model: rigid bodies, mounts between two bodies or a body and ground,
mount orientation.  Frozen, validated dataclasses in SI units; numpy only.

- :class:`RigidBody`, :class:`Mount`, :class:`CradleMount`, :class:`EngineSystem` -- the model
- :data:`DOF_NAMES` -- ``X Y Z THETAX THETAY THETAZ``, the six DOF of a body
- :mod:`engsim.model.orientation` -- mount rotation convention (fixed X, Y, Z), ``skew``
"""

from engsim.model.system import (DOF_NAMES, GROUND, STANDARD_GRAVITY_ENGSIM, CradleMount, EngineSystem, Mount,
                                 RigidBody)

__all__ = ["RigidBody", "Mount", "CradleMount", "EngineSystem", "DOF_NAMES", "GROUND", "STANDARD_GRAVITY_ENGSIM"]

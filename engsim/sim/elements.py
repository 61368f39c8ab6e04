"""Conventions every generated MuJoCo element shares: the axis tags in element names and the anchor length.

The mount axes are named once, in the model (:data:`engsim.model.system.AXIS_NAMES`: ``compression``,
``lateral``, ``fore_aft``).  The MuJoCo elements ``engsim mjcf`` writes spell the third one ``foreaft``
(``mount1_foreaft``, ``mount1_foreaft_anchor``, ``mount1_foreaft_a0``, ...): an external spelling that
users' files, their scenes and the shipped models rely on, kept byte for byte.  :data:`MJCF_AXIS_TAG` is
the one mapping from the model's names to it; every builder and reader of element names (the tendon
backend, the curve pairs, the lumped models, the check of an existing file) takes its tags from
:data:`AXIS_TAGS`.
"""

from __future__ import annotations

from engsim.model.system import AXIS_NAMES

__all__ = ["MJCF_AXIS_TAG", "AXIS_TAGS", "ANCHOR_LENGTH", "axis_tag"]

#: The model's axis name -> its tag in MuJoCo element names (the external spelling, module docstring).
MJCF_AXIS_TAG = {"compression": "compression", "lateral": "lateral", "fore_aft": "foreaft"}
#: The tags of the local axes P, Q, R, in the model's order.
AXIS_TAGS = tuple(MJCF_AXIS_TAG[a] for a in AXIS_NAMES)
#: Distance from a mount point to its tendons' anchors, m (the single tendons' and the curve pairs'): the
#: tendon nonlinearity is of relative size |u| / L (1e-6 for 0.1 mm of motion; a pair's |u|^2 / L^2) and the
#: geometric stiffness under a gravity preload T / L about 1e-5 of the rates.
ANCHOR_LENGTH = 100.0


def axis_tag(axis: int) -> str:
    """The element-name tag of local axis ``axis`` (0, 1, 2: P, Q, R)."""
    return AXIS_TAGS[axis]

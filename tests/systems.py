"""Test systems of our own making (not from the thesis)."""

from __future__ import annotations

import numpy as np

from engsim.model.system import EngineSystem, Mount, RigidBody


def _inertia(moments, angles_deg):
    from engsim.model.orientation import mount_rotation
    r = mount_rotation(angles_deg)
    return r @ np.diag(moments) @ r.T


def three_mount_skewed():
    """Three mounts (a classic transverse 3-point layout), strongly skewed inertia."""
    body = RigidBody(mass=180.0, inertia=_inertia([6.0, 9.0, 11.0], [25.0, -15.0, 40.0]), cg=(0.2, -0.1, 0.5))
    mounts = (
        Mount(position=(0.45, -0.35, 0.40), rates=(2.5e5, 8.0e4, 6.0e4), angles_deg=(0, -90, 0), viscous=(80, 60, 60), name="right"),
        Mount(position=(0.00, 0.30, 0.55), rates=(1.8e5, 1.2e5, 5.0e4), angles_deg=(10, -60, 30), viscous=(60, 60, 40), name="left"),
        Mount(position=(-0.25, -0.05, 0.25), rates=(3.0e5, 1.5e5, 1.0e5), angles_deg=(0, 0, 90), viscous=(120, 90, 90), name="torque_rod"),
    )
    return EngineSystem(body=body, mounts=mounts, title="three mounts, skewed inertia")


def five_mount_inclined():
    """Five mounts, all inclined (V-arrangement), mild products of inertia."""
    body = RigidBody(mass=320.0, inertia=_inertia([14.0, 18.0, 22.0], [5.0, 10.0, -20.0]), cg=(1.0, 0.0, 0.6))
    mounts = tuple(
        Mount(position=(1.0 + x, y, 0.6 + z), rates=(2.0e5 + 2e4 * i, 6.0e4, 5.0e4), angles_deg=(a, -55.0 - 5 * i, b),
              viscous=(100, 70, 70), name=f"m{i + 1}")
        for i, (x, y, z, a, b) in enumerate([(-0.3, -0.3, -0.25, 30, 0), (-0.3, 0.3, -0.25, -30, 0),
                                              (0.35, -0.25, -0.2, 20, 180), (0.35, 0.25, -0.2, -20, 180),
                                              (0.0, 0.45, 0.1, 0, 90)]))
    return EngineSystem(body=body, mounts=mounts, title="five inclined mounts")


def six_mount_mixed():
    """Six mounts with widely spread rates (soft hydromounts and stiff rods)."""
    rng = np.random.default_rng(42)
    body = RigidBody(mass=250.0, inertia=_inertia([9.0, 13.0, 15.0], [-30.0, 20.0, 10.0]), cg=(0.0, 0.0, 0.0))
    mounts = tuple(
        Mount(position=rng.uniform(-0.4, 0.4, 3), rates=rng.uniform(4e4, 4e5, 3), angles_deg=rng.uniform(-90, 90, 3),
              viscous=rng.uniform(30, 150, 3), structural=rng.uniform(0, 3e4, 3), name=f"mount{i + 1}")
        for i in range(6))
    return EngineSystem(body=body, mounts=mounts, title="six mixed mounts")


SYSTEMS = {"three_mount_skewed": three_mount_skewed, "five_mount_inclined": five_mount_inclined,
           "six_mount_mixed": six_mount_mixed}


def random_inertia(rng, scale=1.0):
    """A physical inertia tensor (kg*m^2) in random axes: the principal moments of a random box.

    Random symmetric positive definite matrices are not enough: a rigid body's
    principal moments also meet A + B >= C, which a box always does.
    """
    d2 = rng.uniform(0.3, 1.5, 3) ** 2
    moments = scale * np.array([d2[1] + d2[2], d2[0] + d2[2], d2[0] + d2[1]])
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q @ np.diag(moments) @ q.T


def inline_crank_train(crank_centre) -> str:
    """A two-cylinder inline four-stroke crank train in the explicit form (SI; crank axis Y, cylinders along Z),
    its crank at ``crank_centre`` (m): a ``[crank_train]`` table to append to a test file."""
    x, y, z = crank_centre
    return f"""
[crank_train]
strokes = 4
stroke = 0.086
con_rod = 0.152
bore = 0.0955
reciprocating_mass = 0.95
rotating_inertia = 0.25
crank_centre = [{x!r}, {y!r}, {z!r}]

[[crank_train.cylinders]]
offset = 0.0
axis = [0, 0, 1]
tdc_deg = 0.0

[[crank_train.cylinders]]
offset = 0.1
axis = [0, 0, 1]
tdc_deg = 360.0
"""

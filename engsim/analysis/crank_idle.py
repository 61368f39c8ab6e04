"""Idle shake from the crank train: the response at the firing orders of one engine speed.

Where the input has a crank train (``[crank_train]``), the idle shake loads the engine with the crank
train's whole excitation (:func:`engsim.analysis.excitation.order_loads`: gas torque, reciprocating and
rotating inertia, counterweights, balance shafts) at the harmonics of the firing frequency, and solves the
order response there (:func:`engsim.analysis.orders.order_response`: every mount model, the gyroscopic
coupling of the spinning parts).  Without one, :func:`engsim.analysis.frf.idle_shake` keeps the
cylinder-count approximation (a torque pulsation of given amplitudes about the crank axis).  numpy only.

The firing frequency of ``N`` cylinders is order ``N / 2`` of a four-stroke and order ``N`` of a
two-stroke; harmonic ``h`` is order ``h`` times that.
"""

from __future__ import annotations

import numpy as np

from engsim.analysis import frf, orders
from engsim.errors import OptionError
from engsim.model.system import GROUND, EngineSystem

__all__ = ["crank_train_idle_shake", "firing_orders"]


def firing_orders(crank_train, harmonics: int = 3) -> tuple:
    """The engine orders of the first ``harmonics`` harmonics of the firing frequency.

    Parameters
    ----------
    crank_train : engsim.model.crank_train.CrankTrain
    harmonics : int
        1 to :data:`engsim.analysis.frf.MAX_HARMONICS`.

    Returns
    -------
    tuple of float
        ``h * N / 2`` (four strokes) or ``h * N`` (two strokes), ``h = 1 .. harmonics``, ``N`` the cylinders.

    Raises
    ------
    OptionError
        For a ``harmonics`` that is not an integer in range.
    """
    if not (isinstance(harmonics, (int, np.integer)) and not isinstance(harmonics, bool)
            and 1 <= harmonics <= frf.MAX_HARMONICS):
        raise OptionError(f"harmonics={harmonics!r}: must be an integer in 1..{frf.MAX_HARMONICS}")
    n = len(crank_train.cylinders)
    first = n / 2.0 if crank_train.strokes == 4 else float(n)
    return tuple(first * h for h in range(1, harmonics + 1))


def crank_train_idle_shake(system: EngineSystem, crank_train, *, rpm: float, harmonics: int = 3,
                           damping: str = "both") -> frf.IdleShake:
    """The idle shake of the crank train's excitation at ``rpm``, per harmonic of the firing frequency.

    Parameters
    ----------
    system : EngineSystem
        The linear model (at an operating point where one was taken).
    crank_train : engsim.model.crank_train.CrankTrain
        Its load at the firing orders (:func:`firing_orders`) excites the system.
    rpm : float
        The idle speed, rev/min.
    harmonics : int
        How many harmonics of the firing frequency.
    damping : {"both", "viscous", "structural", "none"}
        As the frequency response's.

    Returns
    -------
    engsim.analysis.frf.IdleShake
        ``source = "crank_train"``; ``amplitudes`` the magnitude of each order's moment about the crank axis
        on the crank train's body (N*m, at its C.G.); ``natural_hz`` the natural frequencies at ``rpm``
        (gyroscopic where the crank train spins an inertia); ``cylinders`` the crank train's.

    Raises
    ------
    OptionError
        For a bad ``rpm`` or ``harmonics``, or a firing order above the order response's limit.
    ModelError
        When the dynamic stiffness is singular at a harmonic.
    """
    n = len(crank_train.cylinders)
    f1 = frf.firing_frequency_hz(rpm, n) * (1.0 if crank_train.strokes == 4 else 2.0)
    ords = firing_orders(crank_train, harmonics)
    if ords[-1] > orders.MAX_ORDER:
        raise OptionError(f"harmonics={harmonics!r}: the firing orders reach {ords[-1]:g}, above the highest "
                          f"order {orders.MAX_ORDER:g} of the order response")
    resp = orders.order_response(system, crank_train, [float(rpm)], ords, damping=damping)
    j = system.body_index(crank_train.body)
    axis = np.asarray(crank_train.crank_axis, float)
    torque = np.abs(resp.loads[0, :, 6 * j + 3:6 * j + 6] @ axis)
    nat = resp.natural_frequencies_hz[0]
    ratio = f1 / nat
    forces = resp.mount_forces_global[0]
    on_ground = np.array([m.base == GROUND for m in system.mounts], bool)
    moments = frf.mount_moments(system, resp.cg[0], 2 * np.pi * resp.frequencies_hz[0], damping)
    return frf.IdleShake(firing_hz=f1, harmonics_hz=resp.frequencies_hz[0].copy(), amplitudes=torque,
                         cg=resp.cg[0].copy(), mount_forces=forces.copy(), natural_hz=nat, ratio=ratio,
                         isolated=ratio > frf.ISOLATION_RATIO, ground_force=forces[:, on_ground].sum(axis=1),
                         rpm=float(rpm), cylinders=n, damping=damping, body_names=resp.body_names,
                         mount_names=resp.mount_names, source="crank_train", orders=tuple(ords),
                         mount_moments=moments)

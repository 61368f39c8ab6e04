"""Engine excitation from the crank train: free forces and moments and the torque reaction, by engine order.

The load that a running crank train puts ON THE BODY it sits in (its
:attr:`~engsim.model.crank_train.CrankTrain.body`, the engine by default), at that body's C.G., in the
system's global axes, N and N*m, at constant crank speed ``w = 2 pi rpm / 60``.  numpy only.

Sign conventions (derived here; the docs repeat them):

- Crank angle ``phi = w t``; the crank turns positively about the unit crank axis ``a`` (right-hand rule).
  Every phase is relative to crank angle 0 at ``t = 0``.  An order-``k`` load is
  ``F(t) = Re(F_k exp(i k phi))``: magnitude ``|F_k|``, phase ``arg F_k`` (``|F_k| cos(k phi + arg F_k)``).
  Orders are multiples of 0.5 for a four-stroke (the cycle is two turns), of 1 for a two-stroke; order 0
  (the mean) is never reported: the mean torque goes to the driveline.
- Cylinder ``i`` (unit axis ``u_i`` from the crank towards the head, ``u_i . a = 0``) has the crank angle
  ``theta_i = phi - tdc_i``; its throw points along ``R_a(theta_i) u_i = cos(theta_i) u_i +
  sin(theta_i) (a x u_i)``.  With ``r`` the crank radius, ``l`` the rod and ``lambda = r / l``, the piston's
  distance from the crank axis along ``u_i`` is ``s = r cos(theta) + sqrt(l^2 - r^2 sin^2(theta))`` and, at
  constant speed, its acceleration (positive towards the head) is ``a_p = w^2 d^2s/dtheta^2 =
  -r w^2 [cos(theta) + lambda (cos(2 theta) / c + lambda^2 sin^2(2 theta) / (4 c^3))]``,
  ``c = sqrt(1 - lambda^2 sin^2(theta))`` (exact; ``-r w^2 (cos theta + lambda cos 2 theta)`` to first order).
- Reciprocating inertia force on the body: ``-m_rec a_p u_i``, acting at the cylinder's point on the crank
  axis ``P_i = crank_centre + offset_i a`` (the momentum the piston gains is taken from the block).
- Crankshaft torque: the rod pushes the crank pin with ``F_p = p A + m_rec a_p`` towards the crank (``p``
  above the crankcase, ``A = pi bore^2 / 4``; the piston's equation ``m_rec a_p = -p A + R`` along ``u_i``
  gives the rod's push ``R``), and ``T = F_p r sin(theta + beta) / cos(beta)``, ``sin(beta) = lambda
  sin(theta)``; ``T = -F_p ds/dtheta``, so ``T w`` is the power the piston delivers and ``T > 0`` turns the
  crank forwards (the expansion stroke).  The body takes the reaction ``-T a``.  Its gas part (``p A``)
  is the ``"gas"`` part, its inertia part (``m_rec a_p``) belongs to ``"reciprocating"``.  The gas force on
  the head and the rod's push on the main bearings cancel, so gas gives no free force.
- Rotating masses and counterweights (at constant speed): the crank pulls each towards the axis, so the body
  takes the centrifugal force ``m r w^2 d(phi)`` along the mass's direction ``d``: a throw's rotating mass
  along its throw, a counterweight along ``R_a(phi + angle) e0``, ``e0`` the system's ``up`` made
  perpendicular to ``a``.  A balance shaft of order ``n``, sense ``s`` and unbalance ``mr`` gives
  ``mr (n w)^2 (cos(psi) e_b + sin(psi) (b x e_b))``, ``psi = s n phi + phase``, ``b`` its axis and ``e_b``
  ``up`` made perpendicular to ``b``, at its position.  In complex form (order 1, or ``n``):
  a throw ``m r w^2 e^{-i tdc} (u - i a x u)``, a counterweight ``mr w^2 e^{i angle} (e0 - i a x e0)``, a
  shaft ``mr n^2 w^2 e^{i s phase} (e_b - i s b x e_b)``.
- Every force ``F`` at a point ``P`` gives the moment ``(P - cg) x F`` about the body's C.G.

Orders of the reciprocating and gas parts: the kernels ``a_p / (r w^2)``, ``a_p T / (m_rec r^2 w^2)``
(functions of ``theta`` alone) and each pressure curve's ``p A r sin(theta+beta)/cos(beta)`` are sampled at
:data:`SAMPLES_PER_TURN` points a turn over the cycle and Fourier transformed once (the inertia kernels are
analytic: their coefficients are exact to round-off; a linearly interpolated pressure table has kinks, which
this many points resolve to ~1e-6 relative); each cylinder's shift ``theta_i = phi - tdc_i`` is the exact
factor ``exp(-i k tdc_i)``.  The inertia parts scale with ``w^2``; the gas part is linear in the pressure,
so between curves at several rpm it is the same interpolation of their transforms.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from engsim.errors import ModelError, OptionError
from engsim.model.crank_train import CrankTrain, perpendicular_unit

__all__ = ["excitation", "order_loads", "default_orders", "Excitation", "OrderLoad", "PARTS", "piston_motion",
           "SAMPLES_PER_TURN"]

#: The parts of the load, in the order of :attr:`Excitation.parts`.
PARTS = ("gas", "reciprocating", "rotating", "counterweight", "balance_shaft")

#: Points per crank turn of the Fourier transforms (8192 over a four-stroke cycle).
SAMPLES_PER_TURN = 4096

#: The highest order the transforms resolve (far below their Nyquist order, 2048).
MAX_ORDER = 512


@dataclass(frozen=True, eq=False)
class OrderLoad:
    """The load of one engine order on the crank train's body, at its C.G., global axes.

    Parameters
    ----------
    order : float
        The engine order ``k`` (multiples of crank speed).
    force : (3,) complex, N
        ``F(t) = Re(force exp(i k w t))``.
    moment : (3,) complex, N*m
        About the body's C.G., the same way.
    """

    order: float
    force: np.ndarray
    moment: np.ndarray

    @property
    def load(self) -> np.ndarray:
        """(6,) complex: force then moment, the body's generalized load in engsim's DOF order."""
        return np.concatenate([self.force, self.moment])


@dataclass(frozen=True, eq=False)
class Excitation:
    """The crank train's excitation at one rpm.

    Parameters
    ----------
    rpm : float
        The crank speed, rev/min.
    orders : tuple of OrderLoad
        The total load of each requested order, in the order requested.
    parts : dict
        ``{"gas", "reciprocating", "rotating", "counterweight", "balance_shaft"}`` -> tuple of OrderLoad, the
        same orders; they sum to :attr:`orders`.
    body : str
        The body the load acts on.
    cg : (3,) float, m
        That body's C.G. (the moments' reference point).
    """

    rpm: float
    orders: tuple
    parts: dict = field(default_factory=dict)
    body: str = "engine"
    cg: tuple = (0.0, 0.0, 0.0)


def piston_motion(theta, lam):
    """The exact crank-slider kinematics, per unit crank radius.

    Parameters
    ----------
    theta : array_like, rad
        The cylinder's crank angle (0 at its TDC).
    lam : float
        ``lambda = r / l``, below 1.

    Returns
    -------
    s, ds, dds : np.ndarray
        ``s / r``, ``(ds/dtheta) / r`` and ``(d^2 s / dtheta^2) / r``: the piston's distance from the crank
        axis and its derivatives (the acceleration at constant speed is ``r w^2 dds``).
    """
    theta = np.asarray(theta, dtype=float)
    sin, cos = np.sin(theta), np.cos(theta)
    c = np.sqrt(1.0 - lam ** 2 * sin ** 2)
    s = cos + c / lam
    ds = -sin - lam * sin * cos / c
    sin2 = 2.0 * sin * cos
    dds = -cos - lam * (np.cos(2.0 * theta) / c + lam ** 2 * sin2 ** 2 / (4.0 * c ** 3))
    return s, ds, dds


def _order_grid(ct: CrankTrain, orders):
    """(n,) float orders, validated against the cycle: positive multiples of the base order."""
    base = 2.0 / ct.strokes
    try:
        arr = np.atleast_1d(np.asarray(orders, dtype=float))
    except (TypeError, ValueError):
        raise OptionError(f"orders must be numbers, got {orders!r}") from None
    if arr.ndim != 1 or arr.size == 0:
        raise OptionError("orders must be a non-empty list of numbers, such as 0.5, 1, 2")
    idx = arr / base
    bad = ~np.isfinite(arr) | (arr <= 0) | (np.abs(idx - np.round(idx)) > 1e-9) | (arr > MAX_ORDER)
    if bad.any():
        k = arr[int(np.argmax(bad))]
        raise OptionError(f"order {k:g} is not a positive multiple of {base:g} up to {MAX_ORDER} (a "
                          f"{ct.strokes}-stroke's orders); give orders such as {base:g}, {2 * base:g}, {4 * base:g}")
    return arr


def default_orders(crank_train: CrankTrain) -> tuple:
    """The orders reported when none are asked for.

    Four strokes: 0.5, 1, 1.5, ... up to ``max(4, n_cylinders)``; two strokes: 1, 2, ... up to
    ``max(4, 2 n_cylinders)`` (twice the firing order, where an even-firing engine's torque and an inline
    engine's first uncancelled inertia orders lie).

    Parameters
    ----------
    crank_train : CrankTrain

    Returns
    -------
    tuple of float
    """
    n = len(crank_train.cylinders)
    if crank_train.strokes == 4:
        top = max(4, n)
        return tuple(0.5 * j for j in range(1, 2 * top + 1))
    return tuple(float(j) for j in range(1, max(4, 2 * n) + 1))


def _harmonics(samples: np.ndarray, ct: CrankTrain, orders: np.ndarray) -> np.ndarray:
    """Complex ``F_k`` (``f = Re(F_k e^{ik theta})``) of samples over the cycle, at ``orders``."""
    n = samples.shape[-1]
    spec = np.fft.rfft(samples, axis=-1) * (2.0 / n)
    idx = np.round(orders * ct.strokes / 2.0).astype(int)  # the cycle is strokes/2 turns
    return spec[..., idx]


def _theta(ct: CrankTrain) -> np.ndarray:
    n = SAMPLES_PER_TURN * ct.strokes // 2
    return np.arange(n) * (np.deg2rad(ct.cycle_deg) / n)


@dataclass(frozen=True)
class _Unit:
    """The loads per part at ``w = 1`` (inertia) and per pressure curve (gas): (n_orders, 6) complex."""

    inertia: dict
    gas: np.ndarray  # (n_curves, n_orders, 6)


def _body_cg(system, ct: CrankTrain) -> np.ndarray:
    try:
        return system.get_body(ct.body).cg_array
    except (KeyError, ModelError, ValueError):
        raise ModelError(f"the crank train's body {ct.body!r} is not a body of the system", field="crank_train.body",
                         hint=f"bodies are {', '.join(system.body_names)}") from None


def _at(points, forces, cg):
    """(n_orders, 6): forces (n_orders, n_points, 3) at points (n_points, 3) -> force and moment about cg."""
    arms = np.asarray(points, dtype=float) - cg
    moments = np.cross(arms[None, :, :], forces)
    return np.concatenate([forces.sum(axis=1), moments.sum(axis=1)], axis=1)


def _unit_loads(system, ct: CrankTrain, orders: np.ndarray) -> _Unit:
    cg = _body_cg(system, ct)
    a = ct.crank_axis_array
    r = ct.radius
    theta = _theta(ct)
    _, ds, dds = piston_motion(theta, ct.lam)
    k_acc, k_torque = _harmonics(np.stack([dds, -dds * ds]), ct, orders)  # a_p/(r w^2), T/(m r^2 w^2)
    cyl = ct.cylinders
    axes = np.array([c.axis for c in cyl])  # (n_cyl, 3)
    points = np.array([ct.point(c.offset) for c in cyl])
    shift = np.exp(-1j * np.outer(orders, np.deg2rad([c.tdc_deg for c in cyl])))  # (n_orders, n_cyl)
    m = ct.reciprocating_mass
    rec_force = (-m * r * k_acc[:, None] * shift)[:, :, None] * axes[None, :, :]
    rec = _at(points, rec_force, cg)
    rec[:, 3:] += -(m * r * r * k_torque[:, None] * shift).sum(axis=1)[:, None] * a[None, :]
    inertia = {"reciprocating": rec}
    zero = np.zeros((orders.size, 6), dtype=complex)
    first = np.isclose(orders, 1.0)
    # rotating masses on the throws: m r w^2 e^{-i tdc} (u - i a x u), order 1
    rot = np.array([c.rotating_mass * r * np.exp(-1j * np.deg2rad(c.tdc_deg)) * (u - 1j * np.cross(a, u))
                    for c, u in zip(cyl, axes)])
    inertia["rotating"] = np.where(first[:, None], _at(points, rot[None], cg), zero)
    e0 = ct.reference_direction
    if ct.counterweights:
        cw = np.array([w.mass_radius * np.exp(1j * np.deg2rad(w.angle_deg)) * (e0 - 1j * np.cross(a, e0))
                       for w in ct.counterweights])
        cw_points = [ct.point(w.offset) for w in ct.counterweights]
        inertia["counterweight"] = np.where(first[:, None], _at(cw_points, cw[None], cg), zero)
    else:
        inertia["counterweight"] = zero
    shafts = zero.copy()
    up = np.array(ct.up)
    for s in ct.balance_shafts:
        b = np.array(s.direction)
        eb = perpendicular_unit(up, b)
        vec = s.mass_radius * s.order ** 2 * np.exp(1j * s.sense * np.deg2rad(s.phase_deg)) * (
            eb - 1j * s.sense * np.cross(b, eb))
        hit = np.isclose(orders, s.order)
        shafts += np.where(hit[:, None], _at([s.position], vec[None, None, :], cg), zero)
    inertia["balance_shaft"] = shafts
    gas = np.zeros((1 if ct.gas is None else len(ct.gas.curves), orders.size, 6), dtype=complex)
    if ct.gas is not None:
        arm = -ds * r * ct.piston_area  # T / p
        for j, curve in enumerate(ct.gas.curves):
            k_gas = _harmonics(curve.at(np.rad2deg(theta), ct.cycle_deg) * arm, ct, orders)
            gas[j, :, 3:] = -(k_gas[:, None] * shift).sum(axis=1)[:, None] * a[None, :]
    return _Unit(inertia=inertia, gas=gas)


def _omega(rpm):
    return 2.0 * np.pi * np.asarray(rpm, dtype=float) / 60.0


def _check_rpm(rpm) -> np.ndarray:
    try:
        arr = np.atleast_1d(np.asarray(rpm, dtype=float))
    except (TypeError, ValueError):
        raise OptionError(f"rpm must be numbers, got {rpm!r}") from None
    if arr.ndim != 1 or arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise OptionError(f"rpm must be positive finite numbers, got {rpm!r}")
    return arr


def _gas_weights(ct: CrankTrain, rpm: np.ndarray) -> np.ndarray:
    if ct.gas is None:
        return np.zeros((rpm.size, 1))
    return ct.gas.weights(rpm)


def excitation(system, crank_train: CrankTrain, rpm: float, orders=None) -> Excitation:
    """The crank train's load on its body by engine order, at one rpm (see the module for the conventions).

    Parameters
    ----------
    system : EngineSystem
        Gives the C.G. of the body the crank train sits in (``crank_train.body``).
    crank_train : CrankTrain
    rpm : float
        Crank speed, rev/min (> 0).
    orders : sequence of float, optional
        Positive multiples of 0.5 (four strokes) or 1 (two strokes); None: :func:`default_orders`.

    Returns
    -------
    Excitation
        The total per order and its parts (gas, reciprocating, rotating, counterweight, balance shaft).

    Raises
    ------
    OptionError
        An order or rpm that is not a positive number (or an order off the cycle's grid).
    ModelError
        The crank train's body is not in the system.

    Notes
    -----
    The directions are the crank train's own ``crank_axis`` and ``up`` (the reader,
    :func:`engsim.io.crank_train.read_crank_train`, copies the system's); the system gives the body's C.G.
    """
    rpm_arr = _check_rpm(rpm)
    if rpm_arr.size != 1:
        raise OptionError(f"rpm must be one number, got {rpm!r}")
    ct = crank_train
    ords = _order_grid(ct, default_orders(ct) if orders is None else orders)
    unit = _unit_loads(system, ct, ords)
    w2 = float(_omega(rpm_arr[0])) ** 2
    parts = {name: unit.inertia[name] * w2 for name in PARTS if name != "gas"}
    parts["gas"] = np.tensordot(_gas_weights(ct, rpm_arr)[0], unit.gas, axes=1)
    total = sum(parts[name] for name in PARTS)

    def loads(arr):
        return tuple(OrderLoad(order=float(k), force=arr[i, :3].copy(), moment=arr[i, 3:].copy())
                     for i, k in enumerate(ords))

    cg = tuple(float(x) for x in _body_cg(system, ct))
    return Excitation(rpm=float(rpm_arr[0]), orders=loads(total), parts={name: loads(parts[name]) for name in PARTS},
                      body=ct.body, cg=cg)


def order_loads(system, crank_train: CrankTrain, rpms, orders) -> np.ndarray:
    """The generalized load vector of every order at every rpm, for the forced response.

    Parameters
    ----------
    system : EngineSystem
    crank_train : CrankTrain
    rpms : sequence of float
        Crank speeds, rev/min (> 0).
    orders : sequence of float
        As for :func:`excitation` (None: :func:`default_orders`).

    Returns
    -------
    np.ndarray
        Complex, shape ``(n_rpm, n_orders, 6 * n_bodies)``: force and moment about each body's C.G. in
        engsim's DOF order (body after body, ``x y z rx ry rz``), zero but for the crank train's body; the
        same loads as :func:`excitation`'s totals.  Vectorized over rpm: the inertia parts scale with
        ``w^2``, the gas part interpolates the curves' transforms.

    Raises
    ------
    OptionError
        As :func:`excitation`.
    """
    ct = crank_train
    rpm_arr = _check_rpm(rpms)
    ords = _order_grid(ct, default_orders(ct) if orders is None else orders)
    unit = _unit_loads(system, ct, ords)
    inertia = sum(unit.inertia[name] for name in PARTS if name != "gas")  # (n_orders, 6)
    w2 = _omega(rpm_arr) ** 2
    body = np.einsum("r,ok->rok", w2, inertia) + np.einsum("rc,cok->rok", _gas_weights(ct, rpm_arr), unit.gas)
    out = np.zeros((rpm_arr.size, ords.size, 6 * system.n_bodies), dtype=complex)
    j = system.body_index(ct.body)
    out[:, :, 6 * j:6 * j + 6] = body
    return out

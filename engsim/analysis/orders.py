"""The steady response by engine order over rpm: mount forces, C.G. motion, the gyroscopic coupling of the
spinning crank train, natural frequencies per rpm and the Campbell diagram's crossings.  numpy only.

At engine speed ``rpm`` (crank speed ``Omega = 2 pi rpm / 60``) an order ``k`` excites at
``f = k rpm / 60`` with the load ``F_k`` (generalized, 6 per body, ``F(t) = Re(F_k exp(i w t))``,
``w = 2 pi f``).  The steady response ``x = X exp(i w t)`` of the free DOF solves

    ``(K*(f) + i w C - w^2 M + i w G(Omega)) X = F_k``

with ``K*(f)`` every mount's complex dynamic stiffness exactly as the frequency response assembles it
(:func:`engsim.analysis.dynamic_stiffness.dynamic_stiffness_matrices`: rates, structural damping ``i D / pi``,
frequency-dependent tables, hydraulic and Maxwell mounts) and ``G`` the gyroscopic matrix of the parts that
spin with the crank (:func:`gyroscopic_matrix`).  With bodies of fewer than six DOF (``dofs``) the matrices are
those of the free DOF (``S^T Z S`` with ``S`` the selection of the free coordinates: the held DOF are guides,
fixed relative to ground), the load is ``S^T F_k`` (what the crank train puts on a held DOF goes into its
guide) and the response is reported as per-body 6-vectors with the held entries exactly 0, as the frequency
response reports it.  All (rpm, order) points are solved as one stack.  The
mount forces are recovered by the frequency response's own recovery
(:func:`engsim.analysis.dynamic_stiffness.direct_response`: the force on the base, the base-side force
along a hydraulic axis; plus the preload turned with a base body at an operating point,
:func:`engsim.analysis.properties.preload_turn`).

Natural frequencies per rpm: the undamped gyroscopic problem ``(K + s G(Omega) + s^2 M) x = 0``
(K the stiffness of :func:`engsim.analysis.solution.solve`, so with no spinning inertia they are its
frequencies), ``f_j = Im(s_j) / 2 pi`` of the roots with positive imaginary part (one per free DOF), ascending.  The
Campbell diagram's crossings are where an order line ``k rpm / 60`` meets a natural-frequency curve
(the ``j``-th lowest at each rpm), interpolated linearly within the rpm grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from engsim.analysis import dynamic_stiffness, excitation, frf, linear, properties
from engsim.errors import ModelError, OptionError
from engsim.model.orientation import skew
from engsim.model.system import EngineSystem

__all__ = ["OrderResponse", "Crossing", "ModalParticipation", "modal_participation", "order_response_from_loads",
           "order_response", "gyroscopic_matrix",
           "natural_frequencies", "campbell_crossings", "rpm_range", "MAX_ORDER", "MAX_RPM", "MAX_POINTS", "CHUNK"]

#: Highest engine order a request may name (a 20-cylinder four-stroke fires at order 10; 100 is far above
#: anything a crank train excites measurably).
MAX_ORDER = 100.0
#: Highest engine speed, rpm (as the idle shake's: no piston engine turns 100,000 rpm).
MAX_RPM = frf.MAX_RPM
#: Most rpm values of one sweep (a 1 rpm step over 0..100,000 rpm).
MAX_POINTS = 100_001
#: (rpm, order) points, or speeds of the natural frequencies, solved as one stack: 2048 dense 6n x 6n complex
#: matrices are 5 MB a body pair, and the stacked solve is as fast per point as a larger one.
CHUNK = 2048


@dataclass(frozen=True)
class Crossing:
    """Where an order line meets a natural frequency on the Campbell diagram.

    Attributes
    ----------
    mode : int
        1-based: the ``mode``-th lowest natural frequency at that rpm.
    order : float
    rpm : float
    frequency_hz : float
        ``order * rpm / 60``.
    """

    mode: int
    order: float
    rpm: float
    frequency_hz: float


@dataclass(frozen=True)
class OrderResponse:
    """The steady response per rpm and order (SI: m, rad, N; complex amplitudes, ``Re(X exp(i w t))``).

    Attributes
    ----------
    rpm : (nr,) float
    orders : (no,) float
    frequencies_hz : (nr, no) float
        ``order * rpm / 60``.
    loads : (nr, no, 6n) complex
        The generalized load of each point, 6 per body (forces and moments about each body's C.G.); on a
        system with held DOF the entries at held DOF act on the guides and do not move the system.
    cg : (nr, no, 6n) complex
        Every body's C.G. displacement, body after body (m, rad): per-body 6-vectors whatever the body's
        ``dofs``, the held entries exactly 0, as :class:`engsim.analysis.frf.FrequencyResponse`'s ``cg``
        (``dof_names`` names the free DOF; ``system.restrict(cg)`` gives their values).
    mount_forces_global : (nr, no, m, 3) complex
        Each mount's force on its base side, reference axes (N), as the frequency response reports it.
    mount_forces : (nr, no, m, 3) complex
        The same in each mount's local axes (P, Q, R).
    natural_frequencies_hz : (nr, nf) float
        The undamped gyroscopic natural frequencies at each rpm, ascending: one per free DOF (6n when every
        body has six).
    crossings : tuple of Crossing
    rotating_inertia : float
        kg*m^2 of the spinning parts.
    spin_axis : (3,) float
        Unit, global; the parts spin positively about it.
    spin_body : str
    damping : str
    body_names, dof_names, mount_names : tuples of str
        ``dof_names``: the free DOF (``EngineSystem.dof_names``), the rows of the natural frequencies and the
        modal participation.
    mount_moments : (nr, no, m, 3) complex or None
        Each mount's moment on its base side from its rotational rates and dampings, in the mount's local axes
        (about P, Q, R: compression, lateral, fore-aft, the order of ``rotational_rates``), N*m; None when no
        mount has rotational rates or damping.
    mount_moments_global : (nr, no, m, 3) complex or None
        The same in the reference axes, as the frequency response's ``mount_moments``.
    """

    rpm: np.ndarray
    orders: np.ndarray
    frequencies_hz: np.ndarray
    loads: np.ndarray
    cg: np.ndarray
    mount_forces_global: np.ndarray
    mount_forces: np.ndarray
    natural_frequencies_hz: np.ndarray
    crossings: tuple
    rotating_inertia: float
    spin_axis: np.ndarray
    spin_body: str
    damping: str
    body_names: tuple
    dof_names: tuple
    mount_names: tuple
    mount_moments: np.ndarray = None
    mount_moments_global: np.ndarray = None

    @property
    def gyroscopic(self) -> bool:
        """True when spinning inertia couples the rotations (natural frequencies depend on rpm)."""
        return self.rotating_inertia > 0

    def peak_mount_force(self) -> np.ndarray:
        """(nr, no, m) float, N: the largest force each mount passes over a cycle of each order,
        ``max_t |Re(F exp(i w t))|``, the force ellipse's semi-major axis
        ``sqrt((|F|^2 + |F . F|) / 2)`` (axes do not matter: the plain dot product is invariant)."""
        return frf.peak_over_cycle(self.mount_forces_global)

    def peak_mount_moment(self) -> np.ndarray | None:
        """(nr, no, m) float, N*m: as :meth:`peak_mount_force` for the moments of the rotational rates; None
        when no mount has them."""
        return None if self.mount_moments_global is None else frf.peak_over_cycle(self.mount_moments_global)

    def body_displacement(self, body=0) -> np.ndarray:
        """(nr, no, 6) complex: one body's C.G. displacement (name or index)."""
        i = self.body_names.index(body) if isinstance(body, str) else int(body)
        return self.cg[..., 6 * i:6 * i + 6]


def rpm_range(start: float, stop: float, step: float) -> np.ndarray:
    """Engine speeds ``start, start + step, ...`` up to ``stop`` (included when on the grid), rpm.

    Raises
    ------
    OptionError
        For a speed outside (0, MAX_RPM], ``stop < start``, a step that is not positive, or more than
        :data:`MAX_POINTS` speeds.
    """
    for name, v in (("rpm_start", start), ("rpm_stop", stop)):
        if not (np.isfinite(v) and 0 < v <= MAX_RPM):
            raise OptionError(f"{name}={v!r}: an engine speed in (0, {MAX_RPM:g}] rpm")
    if stop < start:
        raise OptionError(f"rpm_stop={stop!r} is below rpm_start={start!r}: give the lower speed first")
    if not (np.isfinite(step) and step > 0):
        raise OptionError(f"rpm_step={step!r}: the rpm step must be positive")
    count = np.floor((stop - start) / step + 1e-9) + 1
    if count > MAX_POINTS:
        raise OptionError(f"rpm_step={step!r}: {count:.4g} speeds from {start:g} to {stop:g} rpm, more than "
                          f"{MAX_POINTS} (MAX_POINTS); use a step of {(stop - start) / (MAX_POINTS - 1):.3g} or more")
    return start + step * np.arange(int(count))


def _vector(values, name, lo, hi) -> np.ndarray:
    try:
        v = np.asarray(values, float)
    except (TypeError, ValueError):
        v = np.zeros(0)
    if v.ndim == 0:
        v = v.reshape(1)
    if v.ndim != 1 or v.size == 0 or not np.all(np.isfinite(v)) or np.any(v <= lo) or np.any(v > hi):
        raise OptionError(f"{name}: expected a non-empty list of values in ({lo:g}, {hi:g}], got {values!r}")
    return v


def _spin(system, rotating_inertia, spin_axis, spin_body):
    """(J, unit axis (3,), body name), checked."""
    if not (isinstance(rotating_inertia, (int, float, np.integer, np.floating)) and np.isfinite(rotating_inertia)
            and rotating_inertia >= 0):
        raise OptionError(f"rotating_inertia={rotating_inertia!r}: kg*m^2, finite and >= 0")
    a = system.crank_axis_array if spin_axis is None else np.asarray(spin_axis, float)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or not np.any(a):
        raise OptionError(f"spin_axis={spin_axis!r}: a non-zero direction of 3 numbers")
    body = system.body.name if spin_body is None else spin_body
    if body not in system.body_names:
        raise OptionError(f"spin_body={spin_body!r}: bodies are {', '.join(system.body_names)}")
    return float(rotating_inertia), a / np.linalg.norm(a), body


def gyroscopic_matrix(system: EngineSystem, rotating_inertia: float, rpm: float = 1.0, *, spin_axis=None,
                      spin_body=None) -> np.ndarray:
    """(6n, 6n) float: the gyroscopic matrix ``G`` of parts spinning with the crank, in
    ``M x'' + (C + G) x' + K x = F``.

    Parameters
    ----------
    system : EngineSystem
    rotating_inertia : float
        ``J``, kg*m^2 about the spin axis of all that turns at crank speed.
    rpm : float
        Crank speed; ``G`` is proportional to it.
    spin_axis : (3,) float, optional
        Global direction the parts spin positively about (right-hand rule); default the system's crank axis.
    spin_body : str, optional
        The body carrying the spinning parts; default the engine.

    Returns
    -------
    numpy.ndarray
        (nf, nf), the free DOF's: zero except the spin body's rotational block ``J Omega [a]x^T = -J Omega [a]x``,
        skew-symmetric.  Built in the 6n coordinates, then reduced to ``S^T G S`` (the rows and columns of the
        free DOF): a spin body whose rotations are partly held keeps the entries of its free rotations only.

    Notes
    -----
    The spinning parts' angular momentum relative to the body is ``H = J Omega a`` with ``a`` fixed in the
    body.  Under the body's small rotations ``theta`` (angular velocity ``theta'``) ``a`` turns with it,
    ``a' = theta' x a``, so ``dH/dt = J Omega theta' x a`` (the rotor's own transverse inertia is part of
    the body's).  The body supplies this rate to the rotor; the rotor's reaction torque on the body is
    ``-dH/dt = J Omega a x theta' = J Omega [a]x theta'``.  On the left of the equation of motion the term is
    ``G theta'`` with ``G = -J Omega [a]x``.  Check: an axisymmetric body (transverse inertia ``I``) spinning
    about ``z`` on an isotropic tilt stiffness ``k``: with ``u = theta_x + i theta_y``,
    ``I u'' - i J Omega u' + k u = 0``; ``u = exp(i w t)`` (a whirl in the spin's sense, ``w > 0``) gives
    ``w^2 - (J Omega / I) w - k / I = 0`` and ``u = exp(-i w t)`` (against it)
    ``w^2 + (J Omega / I) w - k / I = 0``: the forward whirl stiffens with speed, the backward softens, as
    rotor dynamics has it.
    """
    j, a, body = _spin(system, rotating_inertia, spin_axis, spin_body)
    g = np.zeros((system.n_coordinates, system.n_coordinates))
    b = system.body_index(body)
    g[6 * b + 3:6 * b + 6, 6 * b + 3:6 * b + 6] = -j * (2 * np.pi * rpm / 60.0) * skew(a)
    if system.is_reduced:
        free = system.free_index
        g = g[np.ix_(free, free)]
    return g


def natural_frequencies(system: EngineSystem, rpms, g_per_rpm: np.ndarray | None = None) -> np.ndarray:
    """(nr, nf) float, Hz (nf the free DOF, 6n when every body has six): the undamped natural frequencies at
    each rpm with the gyroscopic matrix ``rpm * g_per_rpm`` (:func:`gyroscopic_matrix` at 1 rpm; None: no
    spinning parts), ascending.

    The roots ``s`` of ``(K + s G + s^2 M) x = 0`` as the eigenvalues of ``[[0, I], [-M^-1 K, -M^-1 G]]``,
    one stack over rpm; ``Im(s) / 2 pi`` of the nf with positive imaginary part (M, K, G of the free DOF)."""
    r = np.atleast_1d(np.asarray(rpms, float))
    m, k = linear.mass_matrix(system), linear.stiffness_matrix(system)
    n = len(m)
    minv_k = np.linalg.solve(m, k)
    minv_g = None if g_per_rpm is None else np.linalg.solve(m, g_per_rpm)
    im = np.empty((len(r), n))
    for lo in range(0, len(r), CHUNK):
        rc = r[lo:lo + CHUNK]
        a = np.zeros((len(rc), 2 * n, 2 * n))
        a[:, :n, n:] = np.eye(n)
        a[:, n:, :n] = -minv_k
        if minv_g is not None:
            a[:, n:, n:] = -rc[:, None, None] * minv_g[None]
        s = np.linalg.eigvals(a)
        im[lo:lo + CHUNK] = np.sort(s.imag, axis=1)[:, n:]  # the n largest imaginary parts: the upper half plane
    if np.any(im <= 0) or not np.all(np.isfinite(im)):
        raise ModelError("the natural frequencies at some rpm are not all oscillatory (an unstable or free mode)",
                         field="mounts", hint=linear.SINGULAR_HINT)
    return im / (2 * np.pi)


def campbell_crossings(rpms, orders, natural_hz) -> tuple:
    """The crossings (:class:`Crossing`) of every order line ``order * rpm / 60`` with every natural-frequency curve
    ``natural_hz`` (nr, n_modes), interpolated linearly between the rpm grid's points; a crossing on a grid
    point counts once.  Ordered by order, then mode, then rpm."""
    r = np.asarray(rpms, float)
    nat = np.asarray(natural_hz, float)
    out = []
    for order in np.asarray(orders, float):
        d = order * r[:, None] / 60.0 - nat  # (nr, n_modes): order line above the mode where positive
        for j in range(nat.shape[1]):
            dj = d[:, j]
            for i in range(len(r)):
                if dj[i] == 0:
                    rpm = r[i]
                elif i + 1 < len(r) and dj[i] * dj[i + 1] < 0:
                    t = dj[i] / (dj[i] - dj[i + 1])
                    rpm = r[i] + t * (r[i + 1] - r[i])
                else:
                    continue
                out.append(Crossing(mode=j + 1, order=float(order), rpm=float(rpm),
                                    frequency_hz=float(order * rpm / 60.0)))
    return tuple(out)


def _check_loads(system, loads, nr, no):
    """``(loads in the 6n coordinates, loads on the free DOF)``: ``loads`` given per body (6n) or, on a system with
    held DOF, per free DOF (then expanded with zeros at the held DOF)."""
    try:
        f = np.asarray(loads, complex)
    except (TypeError, ValueError):
        f = np.zeros(0, complex)
    shapes = {(nr, no, system.n_coordinates), (nr, no, system.n_dof)}
    if f.shape not in shapes or not np.all(np.isfinite(f)):
        extra = f" or {(nr, no, system.n_dof)} (the free DOF)" if system.is_reduced else ""
        raise OptionError(f"loads: expected finite complex generalized loads of shape {(nr, no, system.n_coordinates)} "
                          f"(rpm, orders, 6 per body){extra}")
    if f.shape[-1] == system.n_coordinates:
        return f, system.restrict(f)
    return system.expand(f), f


def order_response_from_loads(system: EngineSystem, rpms, orders, loads, *, rotating_inertia: float = 0.0,
                              spin_axis=None, spin_body=None, damping: str = "both") -> OrderResponse:
    """The steady response to generalized loads given per rpm and order (module docstring).

    Parameters
    ----------
    system : EngineSystem
        The linear model (at an operating point where one was taken).
    rpms : (nr,) float
        Engine speeds, rpm.
    orders : (no,) float
        Engine orders (multiples of crank speed; half orders for four strokes).
    loads : (nr, no, 6n) complex
        The generalized load of each point: forces and moments about each body's C.G., reference axes,
        ``F(t) = Re(F exp(i w t))``.  On a system with held DOF also (nr, no, nf), the free DOF's
        generalized forces; 6n loads are restricted to the free DOF (``S^T F``).
    rotating_inertia : float
        kg*m^2 of the parts spinning at crank speed (0: no gyroscopic coupling).
    spin_axis : (3,) float, optional
        Their spin direction (default the system's crank axis).
    spin_body : str, optional
        The body carrying them (default the engine).
    damping : {"both", "viscous", "structural", "none"}
        Of the frequency-independent mount axes, as the frequency response's.

    Returns
    -------
    OrderResponse

    Raises
    ------
    OptionError
        For a bad request (speeds, orders, loads' shape, spin).
    ModelError
        When the dynamic stiffness is singular at a point, or the model cannot respond.
    """
    r = _vector(rpms, "rpms", 0.0, MAX_RPM)
    k = _vector(orders, "orders", 0.0, MAX_ORDER)
    f, f_free = _check_loads(system, loads, len(r), len(k))
    j, a, body = _spin(system, rotating_inertia, spin_axis, spin_body)
    freqs = k[None, :] * r[:, None] / 60.0
    if freqs.max() > frf.MAX_FREQUENCY_HZ:
        raise OptionError(f"orders: order {k.max():g} at {r.max():g} rpm excites {freqs.max():.4g} Hz, above "
                          f"{frf.MAX_FREQUENCY_HZ:g} Hz (MAX_FREQUENCY_HZ)")
    n_points = freqs.size
    frf.check_response_size(system, n_points, what="rpms x orders")
    fl, load = freqs.reshape(-1), f_free.reshape(n_points, -1)
    g1 = gyroscopic_matrix(system, j, 1.0, spin_axis=a, spin_body=body) if j > 0 else None
    spin = np.repeat(r, len(k))
    x = np.empty((n_points, system.n_dof), complex)
    forces = np.empty((n_points, system.n_mounts, 3), complex)
    for lo in range(0, n_points, CHUNK):  # the dense (6n x 6n) stacks a chunk at a time
        part = slice(lo, lo + CHUNK)
        x[part], forces[part] = _solve(system, fl[part], spin[part], load[part], g1, damping)
    x = system.expand(x)  # per-body 6-vectors, the held entries 0 (as the frequency response's cg)
    turn = properties.preload_turn(system, x.T)
    if turn is not None:
        forces = forces + np.transpose(turn, (2, 0, 1))
    moments = frf.mount_moments(system, x, 2 * np.pi * fl, damping)  # None without rotational rates
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(forces))
            and (moments is None or np.all(np.isfinite(moments)))):
        raise ModelError("the order response overflowed double precision (a non-finite value)", field="mounts",
                         hint="check the model's magnitudes (rates, masses) and the loads")
    rot = np.array([m.rotation for m in system.mounts])  # (m, 3, 3), columns P Q R
    local = np.einsum("nji,fnj->fni", rot, forces)
    nm = system.n_mounts
    extra = {}
    if moments is not None:
        shape = (len(r), len(k), nm, 3)
        extra = {"mount_moments": np.einsum("nji,fnj->fni", rot, moments).reshape(shape),
                 "mount_moments_global": moments.reshape(shape)}
    nat = natural_frequencies(system, r, None if g1 is None else g1)
    return OrderResponse(rpm=r, orders=k, frequencies_hz=freqs, loads=f, cg=x.reshape(len(r), len(k), -1),
                         mount_forces_global=forces.reshape(len(r), len(k), nm, 3),
                         mount_forces=local.reshape(len(r), len(k), nm, 3), natural_frequencies_hz=nat,
                         crossings=campbell_crossings(r, k, nat), rotating_inertia=j, spin_axis=a, spin_body=body,
                         damping=damping, body_names=tuple(system.body_names), dof_names=tuple(system.dof_names),
                         mount_names=tuple(m.name for m in system.mounts), **extra)


def _solve(system, fl, spin, load, g1, damping):
    """``(x, forces)`` of the points at ``fl`` (Hz) and crank speeds ``spin`` (rpm), ``g1`` the gyroscopic
    matrix at 1 rpm (None: no spinning inertia)."""
    if g1 is None:
        return dynamic_stiffness.direct_response(system, load, fl, damping)
    w = 2 * np.pi * fl
    z = (dynamic_stiffness.dynamic_stiffness_matrices(system, fl, damping)
         - (w ** 2)[:, None, None] * linear.mass_matrix(system)[None])
    gyro = (1j * w * spin)[:, None, None] * g1[None]
    try:
        x = np.linalg.solve(z + gyro, load[..., None])[..., 0]
    except np.linalg.LinAlgError:
        raise ModelError("the dynamic stiffness K*(w) - w^2 M + i w G is singular at a requested rpm and order",
                         field="mounts", hint="add damping, or " + linear.SINGULAR_HINT) from None
    # the frequency response's recovery of the mount forces, handed the load that the non-gyroscopic
    # dynamic stiffness turns into the same motion: (K*(w) - w^2 M) x = F - i w G x
    # (its re-solve returns x to round-off: cond(K*(w) - w^2 M) times machine precision)
    _, forces = dynamic_stiffness.direct_response(system, load - np.einsum("fab,fb->fa", gyro, x), fl, damping)
    return x, forces


def order_response(system: EngineSystem, crank_train, rpms, orders=None, *, damping: str = "both") -> OrderResponse:
    """The steady response to the crank train's excitation by order over rpm.

    Parameters
    ----------
    system : EngineSystem
    crank_train : engsim.model.crank_train.CrankTrain
        Its loads come from :func:`engsim.analysis.excitation.order_loads`; its ``rotating_inertia``,
        ``crank_axis`` and ``body`` give the gyroscopic coupling.
    rpms : (nr,) float
    orders : (no,) float, optional
        Default :func:`engsim.analysis.excitation.default_orders`.
    damping : str
        As :func:`order_response_from_loads`.

    Returns
    -------
    OrderResponse
    """
    if orders is None:
        orders = excitation.default_orders(crank_train)
    r = _vector(rpms, "rpms", 0.0, MAX_RPM)
    k = _vector(orders, "orders", 0.0, MAX_ORDER)
    loads = excitation.order_loads(system, crank_train, r, k)
    return order_response_from_loads(system, r, k, loads, rotating_inertia=crank_train.rotating_inertia,
                                     spin_axis=crank_train.crank_axis, spin_body=crank_train.body, damping=damping)


@dataclass(frozen=True)
class ModalParticipation:
    """Each undamped mode's part in an order response.

    Attributes
    ----------
    natural_frequencies_hz : (nf,) float
        The undamped modes of :func:`engsim.analysis.solution.solve` (no gyroscopic coupling), ascending; nf the
        free DOF (6n when every body has six).
    vectors : (nf, nf) float
        Their mass-normalized shapes over the free DOF (columns, ``V^T M V = I``).
    modal_force : (nr, no, nf) complex
        ``phi_j^T F`` of each point's load (N/sqrt(kg) and N*m/sqrt(kg*m^2) summed: the shapes are
        mass-normalized).
    modal_response : (nr, no, nf) complex
        ``eta_j``: the response in the modes' coordinates, ``x = sum_j phi_j eta_j`` exactly (``x`` the free
        DOF's response, ``system.restrict(cg)``).
    share_percent : (nr, no, nf) float
        ``100 |eta_j|^2 / sum_k |eta_k|^2``: each mode's share of the response's mass-weighted square
        ``x^H M x`` (exact for a symmetric K, where the shapes are M-orthonormal).
    """

    natural_frequencies_hz: np.ndarray
    vectors: np.ndarray
    modal_force: np.ndarray
    modal_response: np.ndarray
    share_percent: np.ndarray


def modal_participation(system: EngineSystem, response: OrderResponse) -> ModalParticipation:
    """The modal force of each undamped mode and its share of the response, at every rpm and order.

    Parameters
    ----------
    system : EngineSystem
        The model ``response`` was computed for.
    response : OrderResponse

    Returns
    -------
    ModalParticipation

    Notes
    -----
    The modal coordinates solve ``V eta = x`` (the shapes are a basis), so the modal sum reproduces the
    response whatever the damping, the frequency-dependent mounts or the gyroscopic coupling, which couple
    the modes; with proportional damping and no spin each is ``eta_j = phi_j^T F / (w_j^2 - w^2 + i w c_j)``.
    """
    m = linear.mass_matrix(system)
    modes = linear.modes(m, linear.stiffness_matrix(system), dof_names=system.dof_names)
    v = modes.vectors
    force = np.einsum("aj,roa->roj", v, system.restrict(response.loads))
    x = system.restrict(response.cg)
    eta = np.linalg.solve(v, x.reshape(-1, v.shape[0]).T).T.reshape(x.shape)
    power = np.abs(eta) ** 2
    total = power.sum(axis=-1, keepdims=True)
    share = np.divide(100 * power, total, out=np.zeros_like(power), where=total > 0)
    return ModalParticipation(natural_frequencies_hz=modes.frequencies_hz, vectors=v, modal_force=force,
                              modal_response=eta, share_percent=share)

"""The explicit integrators' limits, once: stability, step counts, and the timestep checks built on them.

Every MuJoCo run of engsim (``verify``, the sine dwell, ``transient``, the simulated overlay of a video)
checks its timestep against the same table before it runs, and refuses a run longer than the same step
limit; the checks live here so that the numbers do too (no mujoco import: the table is arithmetic).

Stability (:data:`STABILITY_LIMIT`, :data:`STABILITY_MARGIN`)
    An explicit integrator advances ``z' = lambda z`` by ``R(lambda h)`` per step and is stable where
    ``|R| <= 1``.  For an undamped mode ``lambda = i omega``: RK4's ``R`` stays inside the unit circle up to
    ``omega h = 2 sqrt(2) = 2.828...`` on the imaginary axis; MuJoCo's (semi-implicit) Euler up to
    ``omega h = 2``.  Those are the exact limits, so the table holds them.  The callers refuse (or, for the
    dwell, switch to an implicit integrator) beyond :data:`STABILITY_MARGIN` of the limit: 90 percent, which
    also covers a damped pole off the imaginary axis, whatever its angle (the RK4 region's smallest radius
    in the left half plane is 2.616, at about 122 degrees; its reach on the negative real axis, which an
    overdamped Maxwell node's pole has, is 2.785; both lie above ``0.9 * 2 sqrt(2) = 2.546``).

    (Before this module the table was written twice as 2.8 and once as 2.78 for RK4, each used with the
    same 0.9: a rounded-down copy of the limit whose rounding was a second, unnamed margin.  The
    thresholds were 2.52 and 2.502; they are now 2.546 for every caller.)

Step limits (:data:`MAX_STEPS`)
    The most integration steps one run of any command may take, over all its pieces.
"""

from __future__ import annotations

import math

import numpy as np

from engsim.errors import OptionError

__all__ = ["STABILITY_LIMIT", "STABILITY_MARGIN", "MAX_STEPS", "INTEGRATORS", "EXPLICIT_INTEGRATORS",
           "stability_limit", "beyond_stability", "check_timestep", "check_step_size", "integrator_eigenvalues",
           "steps_for"]

#: omega * timestep beyond which the explicit integrators diverge on an undamped mode: RK4's exact limit on the
#: imaginary axis, 2 sqrt(2) = 2.828..., and MuJoCo's semi-implicit Euler's, 2 (module docstring).
STABILITY_LIMIT = {"RK4": 2.0 * math.sqrt(2.0), "Euler": 2.0}
#: The share of :data:`STABILITY_LIMIT` a run may use: 0.9 keeps every damped pole of the same size stable too
#: (module docstring) and leaves room for the mounts' nonlinearity at the amplitudes run.
STABILITY_MARGIN = 0.9
#: MuJoCo integrators a run may use (the implicit ones have no stability limit to check).
INTEGRATORS = ("RK4", "Euler", "implicit", "implicitfast")
#: The integrators :data:`STABILITY_LIMIT` bounds.
EXPLICIT_INTEGRATORS = tuple(STABILITY_LIMIT)
#: Most integration steps one run may take (every piece of it, every batched run counted): about two minutes on
#: the 2-core development machine (RK4 steps of the bundled example cost about 25 us each per core), a
#: thousand times what ``engsim verify`` needs on the bundled example at the default timestep.  Larger
#: requests are refused before any run, naming the timestep that fits.
MAX_STEPS = 5_000_000


def stability_limit(integrator: str):
    """``omega h`` the run may reach with ``integrator``: :data:`STABILITY_MARGIN` of its
    :data:`STABILITY_LIMIT`; None for an integrator without one (MuJoCo's implicit ones)."""
    limit = STABILITY_LIMIT.get(integrator)
    return None if limit is None else STABILITY_MARGIN * limit


def beyond_stability(omega_max: float, timestep: float, integrator: str) -> bool:
    """True when ``omega_max * timestep`` (``omega_max`` rad/s, or the modulus of the fastest pole, 1/s) exceeds
    :func:`stability_limit` of ``integrator``."""
    allowed = stability_limit(integrator)
    return allowed is not None and omega_max * timestep > allowed


def check_timestep(omega_max: float, timestep: float, integrator: str) -> None:
    """OptionError (a bad option, exit 2) for a timestep beyond ``integrator``'s stability limit
    (:func:`beyond_stability`) at the highest angular frequency ``omega_max`` (rad/s); the message suggests a
    step that is accurate as well as stable (``0.2 / omega``: RK4's period error ``(omega h)^4 / 120``, about
    1.3e-5)."""
    if beyond_stability(omega_max, timestep, integrator):
        raise OptionError(
            f"timestep={timestep:g}: timestep {timestep:g} s is too large for the highest natural frequency "
            f"({omega_max / (2 * np.pi):.3g} Hz) with the {integrator} integrator (omega*h = {omega_max * timestep:.2f}, "
            f"stability limit {STABILITY_LIMIT[integrator]:.3g}); use at most {0.2 / omega_max:.2g} s")


def check_step_size(timestep) -> None:
    """OptionError unless ``timestep`` is a positive finite number (int or float) of seconds: the options'
    check of a run's step, before any model is built."""
    if not (isinstance(timestep, (int, float)) and np.isfinite(timestep) and timestep > 0):
        raise OptionError(f"timestep must be a positive number of seconds, got {timestep!r}")


def integrator_eigenvalues(eigenvalues, timestep: float, integrator: str) -> np.ndarray:
    """Continuous-time eigenvalues that ``integrator`` at ``timestep`` makes of ``eigenvalues``.

    RK4 advances ``z' = lambda z`` by ``R(lambda h) = 1 + q + q^2/2 + q^3/6 + q^4/24``
    (``q = lambda h``) per step, so a simulated mode decays and turns as
    ``log(R(lambda h)) / h``.  Other integrators: returned unchanged.
    """
    lam = np.asarray(eigenvalues, complex)
    if integrator != "RK4":
        return lam
    q = lam * timestep
    return np.log(1 + q + q ** 2 / 2 + q ** 3 / 6 + q ** 4 / 24) / timestep


def steps_for(seconds: float, timestep: float, decimate: int = 1) -> int:
    """Steps covering ``seconds`` at ``timestep``, rounded up to a multiple of ``decimate`` (at least one
    sample)."""
    n = max(int(np.ceil(seconds / timestep - 1e-9)), 1)
    return int(-(-n // decimate) * decimate)

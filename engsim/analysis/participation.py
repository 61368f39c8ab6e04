"""Modal participation of the six unit loads at the engine's C.G.: which mode carries which load.

For a unit force along x, y, z and a unit torque about x, y, z at the engine's C.G. (the loads ``e_j`` of
the engine's six DOF, forces and moments about the C.G. in the reference axes), each undamped mode ``phi_i``
(mass-normalized, ``V^T M V = I``, the modes of :func:`engsim.analysis.solution.solve`) takes the modal force
``q_i = phi_i^T F`` and responds quasi-statically with ``eta_i = q_i / w_i^2``; the modal sum
``x = sum_i phi_i eta_i`` is the zero-frequency response ``K^-1 F`` of the same stiffness (the dynamic rates
the modes use; the static deflection's ``K / ratio`` scales every mode alike when the ratio is one number).
A mode's share is its part of the load's work ``F^T x = sum_i q_i eta_i = sum_i q_i^2 / w_i^2`` (the
compliance along the load): each term is positive and they sum to 100 %.  This is the same modal force and
modal coordinate as :func:`engsim.analysis.orders.modal_participation` gives an order response, taken at
zero frequency.  numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["UnitLoadParticipation", "unit_load_participation", "UNIT_LOADS"]

#: The six unit loads at the engine's C.G., in the engine's DOF order.
UNIT_LOADS = ("force:x", "force:y", "force:z", "torque:x", "torque:y", "torque:z")


@dataclass(frozen=True)
class UnitLoadParticipation:
    """Each undamped mode's part in the quasi-static response to the six unit loads at the engine's C.G.

    Attributes
    ----------
    loads : tuple of str
        :data:`UNIT_LOADS` (rows of the arrays).
    natural_frequencies_hz : (6n,) float
        The modes' frequencies, ascending (columns of the arrays).
    modal_force : (6, 6n) float
        ``phi_i^T F`` (a force row in N/sqrt(kg), a torque row in N*m/sqrt(kg) over the mass-normalized shapes).
    modal_response : (6, 6n) float
        ``eta_i``: the modal coordinates of the response ``x = K^-1 F = V eta``.
    share_percent : (6, 6n) float
        ``100 q_i eta_i / F^T x``: each mode's share of the load's work (its compliance along the load);
        a row sums to 100.
    compliance : (6,) float
        ``F^T x`` of each load: m/N for a force, rad/(N*m) for a torque.
    """

    loads: tuple
    natural_frequencies_hz: np.ndarray
    modal_force: np.ndarray
    modal_response: np.ndarray
    share_percent: np.ndarray
    compliance: np.ndarray


def unit_load_participation(solution) -> UnitLoadParticipation:
    """The modal participation of the six unit loads at the engine's C.G.

    Parameters
    ----------
    solution : engsim.analysis.solution.Solution
        Its stiffness matrix and undamped modes (at an operating point where one was taken).

    Returns
    -------
    UnitLoadParticipation

    Notes
    -----
    The modal coordinates solve ``V eta = x`` with ``x = K^-1 F`` solved directly, so the modal sum
    reproduces the response for any K; with a symmetric K (no preload stiffness) ``eta_i = q_i / w_i^2``
    and every share is positive.  A K made non-symmetric by an operating point's preload leaves the shapes
    M-orthogonal only to the order of its antisymmetric part: the shares then still sum to 100 but a small
    one may be slightly negative.
    """
    v = np.asarray(solution.modes.vectors, float)
    k = np.asarray(solution.stiffness_matrix, float)
    system = solution.system
    f = np.zeros((system.n_coordinates, len(UNIT_LOADS)))
    f[np.arange(len(UNIT_LOADS)), np.arange(len(UNIT_LOADS))] = 1.0  # the engine's six DOF come first
    f = system.restrict(f.T).T  # (nf, 6): a load along a held DOF is taken by its guide (a zero column)
    x = np.linalg.solve(k, f)  # (nf, 6)
    eta = np.linalg.solve(v, x).T  # (6, nf)
    q = (v.T @ f).T  # (6, nf)
    compliance = np.einsum("ja,ja->a", f, x)  # F^T x = F^T V eta = sum_i q_i eta_i
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.where(compliance[:, None] != 0, 100.0 * q * eta / compliance[:, None], 0.0)
    return UnitLoadParticipation(loads=UNIT_LOADS, natural_frequencies_hz=np.asarray(solution.modes.frequencies_hz),
                                 modal_force=q, modal_response=eta, share_percent=share, compliance=compliance)

"""``engsim.solve`` runs the kernel's small-system path (:func:`engsim.analysis.kernel.solve_small`): its results
must be those of the batched kernel (:func:`engsim.analysis.kernel.solve_batch` with N = 1), to 1e-12.

A property test on a generated population: 1, 2 and 3-body systems with mounts between any two of them or
ground, any angles, any ``up`` (gravity along -up), per-mount static ratios and a ``ratio`` override, plus the
verifier's population (cradles, chains, curves with load cases, hydromounts, exactly symmetric blocks).
"""

from __future__ import annotations

import numpy as np
import pytest

import engsim
from engsim.analysis import kernel
from engsim.model.orientation import mount_rotation
from population import population

#: Relative agreement of the two paths: they run the same formulas in another summation order (a 6n x 6n
#: GEMM against per-block products), so they differ by round-off, ~1e-16 relative for K; an eigenvector moves by
#: that over its relative eigenvalue gap (>= 1e-3 here), so 1e-12 leaves a factor of ~10 beyond that.
RTOL = 1e-12

#: Modes whose omega^2 lie within this fraction of each other form one cluster: a shape inside a cluster is
#: fixed by round-off only (the symmetric blocks have exactly repeated pairs), so what is compared there is
#: what does not depend on the basis: the M-orthogonal projector V V^T M and the cluster's summed KE shares.
CLUSTER_RTOL = 1e-3


def _inertia(rng, mass):
    moments = mass / 3.0 * np.array([0.1, 0.09, 0.12]) * rng.uniform(0.7, 1.3, 3)
    moments[2] = min(moments[2], 0.99 * (moments[0] + moments[1]))  # A + B >= C
    r = mount_rotation(rng.uniform(-60, 60, 3))
    return r @ np.diag(moments) @ r.T


def random_system(rng) -> engsim.EngineSystem:
    """1-3 bodies; each body on 3-5 mounts to ground or to another body (any angles, rates 1e4-1e6 N/m)."""
    nb = int(rng.integers(1, 4))
    names = ["engine", "cradle", "subframe"][:nb]
    bodies = [engsim.RigidBody(mass=float(rng.uniform(20, 300)), inertia=_inertia(rng, 100.0),
                               cg=tuple(rng.uniform(-0.3, 0.3, 3)), name=n) for n in names]
    up, crank = rng.normal(size=3), rng.normal(size=3)
    mounts = []
    for b, name in enumerate(names):
        for i in range(int(rng.integers(3, 6))):
            others = ["ground"] + [n for n in names if n != name]
            base = others[int(rng.integers(0, len(others)))] if b < nb - 1 or rng.random() < 0.3 else "ground"
            own = float(rng.uniform(1.0, 2.0)) if rng.random() < 0.4 else None
            mounts.append(engsim.Mount(position=tuple(rng.uniform(-0.5, 0.5, 3)),
                                       rates=tuple(10 ** rng.uniform(4, 6, 3)),
                                       angles_deg=tuple(rng.uniform(-180, 180, 3)),
                                       viscous=tuple(rng.uniform(0, 300, 3)), structural=tuple(rng.uniform(0, 1e4, 3)),
                                       name=f"{name}{i}", between=(base, name), static_ratio=own))
    static_ratio = float(rng.uniform(1.0, 2.0)) if rng.random() < 0.5 else None
    return engsim.EngineSystem(body=bodies[0], bodies=tuple(bodies[1:]), mounts=tuple(mounts),
                               up=tuple(up / np.linalg.norm(up)), gravity=float(rng.uniform(9.0, 10.0)),
                               static_ratio=static_ratio, crank_axis=tuple(crank / np.linalg.norm(crank)))


def _cases():
    rng = np.random.default_rng(27)
    out = []
    for i in range(60):
        out.append((f"random{i}", random_system(rng), None if i % 3 else float(rng.uniform(1.1, 1.8))))
    out += [(f"{kind}{i}", s, None) for kind, i, s in population(16, seed=3)]
    out += [(name, engsim.read_input(engsim.example_path(name)), None)
            for name in ("v6-diesel", "v6-diesel-cradle", "v6-diesel-sae")]
    return out


CASES = _cases()


def _close(a, b, what):
    scale = max(np.abs(b).max(), np.finfo(float).tiny)
    err = np.abs(a - b).max() / scale
    assert err <= RTOL, f"{what}: {err:.2e} relative"


def _clusters(omega2):
    groups, start = [], 0
    for i in range(1, len(omega2) + 1):
        if i == len(omega2) or omega2[i] - omega2[i - 1] > CLUSTER_RTOL * abs(omega2[i]):
            groups.append(np.arange(start, i))
            start = i
    return groups


def _usable(system, ratio):
    try:
        return engsim.solve(system, ratio=ratio)
    except engsim.ModelError:
        return None


@pytest.mark.parametrize("name, system, ratio", CASES, ids=[c[0] for c in CASES])
def test_solve_matches_the_batched_kernel(name, system, ratio):
    sol = _usable(system, ratio)
    arrays = kernel.SystemArrays.from_system(system)
    ref = kernel.solve_batch(arrays, ratio=system.static_ratios(override=ratio), forces=True, keep_matrices=True)
    if sol is None:  # rejected: the batched kernel rejects it too, with the same message
        assert not ref.ok[0]
        with pytest.raises(engsim.ModelError, match=ref.error[0].split(" (")[0]):
            engsim.solve(system, ratio=ratio)
        return
    assert ref.ok[0]
    _close(sol.mass_matrix, ref.mass[0], "M")
    _close(sol.stiffness_matrix, ref.stiffness[0], "K")
    _close(sol.modes.omega2, ref.omega2[0], "omega^2")
    _close(sol.static.x, ref.static[0], "static deflection")
    _close(sol.static.mounts, ref.static_mounts[0], "static mount deflections")
    _close(sol.viscous_matrix, kernel.assemble(arrays, "viscous")[0], "C")
    _close(sol.structural_matrix, kernel.assemble(arrays, "structural")[0], "D")
    m = ref.mass[0]
    for group in _clusters(ref.omega2[0]):
        v, vr = sol.modes.vectors[:, group], ref.vectors[0][:, group]
        if group.size == 1:
            _close(v, vr, f"mode {group[0]}")
            _close(sol.kinetic_energy_percent[group], ref.kinetic_energy_percent[0][group], f"KE of mode {group[0]}")
            _close(sol.mount_forces[group], ref.mount_forces[0][group], f"mount forces of mode {group[0]}")
        else:
            _close(v @ v.T @ m, vr @ vr.T @ m, f"projector of modes {group.tolist()}")
            _close(sol.kinetic_energy_percent[group].sum(axis=0),
                   ref.kinetic_energy_percent[0][group].sum(axis=0), f"KE of modes {group.tolist()}")


def test_the_population_has_what_it_should():
    """The generated population holds 1, 2 and 3 bodies, mounts between bodies, a non-axis ``up``, per-mount
    ratios, a load case and clusters of repeated modes (or the property test above would not test them)."""
    cases = CASES
    systems = [s for _, s, _ in cases]
    assert {s.n_bodies for s in systems} == {1, 2, 3}
    assert any(m.between[0] not in ("ground",) for s in systems for m in s.mounts)
    assert any(np.count_nonzero(s.up) == 3 for s in systems)
    assert any(len(set(s.static_ratios().tolist())) > 1 for s in systems)
    assert any(s.load_cases for s in systems) and any(s.has_curves for s in systems)
    assert any(r is not None for _, _, r in cases)
    solved = [_usable(s, r) for _, s, r in cases]
    assert sum(sol is not None for sol in solved) >= 0.8 * len(cases)
    assert any(len(_clusters(sol.modes.omega2)) < len(sol.modes.omega2) for sol in solved if sol is not None)


def test_a_preloaded_system_takes_the_batched_kernel():
    """At an operating point (a preload stiffness, K non-symmetric) ``solve`` is the batched kernel itself."""
    base = engsim.read_input(engsim.example_path("v6-diesel"))
    rng = np.random.default_rng(5)
    pre = rng.normal(scale=2e3, size=(6, 6))  # non-symmetric, small against K's ~1e5 N/m entries
    system = engsim.EngineSystem(body=base.body, mounts=base.mounts, preload_stiffness=pre)
    sol = engsim.solve(system)
    ref = kernel.solve_batch(kernel.SystemArrays.from_system(system), forces=True, keep_matrices=True)
    np.testing.assert_array_equal(sol.modes.vectors, ref.vectors[0])
    np.testing.assert_array_equal(sol.stiffness_matrix, ref.stiffness[0])
    np.testing.assert_array_equal(sol.mount_forces, ref.mount_forces[0])
    np.testing.assert_array_equal(sol.static.x, ref.static[0])

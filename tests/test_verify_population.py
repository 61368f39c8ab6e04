"""The verifier's own population test: generated CORRECT models (tests/population.py) must all pass.

A verifier that gates CI must give no false FAIL: symmetric layouts with exactly repeated modes, engines on
cradles and three-body chains under gravity, a first mode near 1 Hz, modes from 0.7 Hz to 300-450 Hz,
``up`` along any axis with per-mount static ratios, curves at an operating point (verify --case),
hydraulic mounts (verify --frf).  The expected verdict is known without engsim (each model is correct
by construction: MuJoCo is built from the same system), and the numbers judged are engsim's against MuJoCo's.
The wider run (300 models, the pass rate and the slowest case) is benchmarks/bench_verify_population.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from population import KIND_OPTIONS, KINDS, population

from engsim.sim.verify import STATIC_RTOL, mode_clusters, subspace_mac, verify

#: 48 models, 6 of each kind: about 55 s on the 2-core machine.
N_MODELS = 48


@pytest.mark.slow
@pytest.mark.parametrize("kind, index, system", population(N_MODELS, seed=2026),
                         ids=[f"{k}-{i}" for k, i, _ in population(N_MODELS, seed=2026)])
def test_every_correct_model_passes(kind, index, system):
    r = verify(system, **KIND_OPTIONS.get(kind, {}))
    assert r.passed, (kind, index, r.failures)
    if kind == "curves_case":  # verified at the load case's operating point
        assert r.case == "drive" and r.equilibrium.rel_error <= 1e-3
        return
    if kind == "hydraulic":  # the sine dwell of the hydromounts ran and passed
        assert r.frf is not None and r.frf.passed
    assert r.static.max_rel_error <= r.static.tolerance
    # the tolerance is the check's 1e-6 unless the tendon pairs' own error is larger: only across the soft
    # shear of the wide-band and low-first models (1 to 3 kN/m beside a 150 to 300 kN/m compression)
    assert r.static.tolerance == STATIC_RTOL or kind in ("wide_band", "low_first")
    assert r.static.tolerance <= 1e-4
    if kind == "symmetric":  # the square layout's exactly repeated pairs are found and judged as clusters
        assert len(r.clusters) == 2 and all(len(c) == 2 for c in r.clusters)
        assert r.blind.runs == 2


def test_the_population_covers_every_kind():
    kinds = {k for k, _, _ in population(N_MODELS, seed=2026)}
    assert kinds == set(KINDS)
    bands = [s for k, _, s in population(N_MODELS, seed=2026) if k == "wide_band"]
    import engsim
    f = np.array([engsim.solve(s).frequencies_hz[[0, -1]] for s in bands])
    assert f[:, 0].max() < 0.8 and f[:, 1].min() > 300  # 0.6-0.8 Hz to 300-450 Hz


def test_clusters_chain_within_the_tolerance():
    f = np.array([1.0, 1.0005, 1.0011, 2.0, 3.0, 3.0])
    assert mode_clusters(f, 1e-3) == ((0, 1, 2), (4, 5))
    assert mode_clusters(f, 1e-4) == ((4, 5),)
    assert mode_clusters([1.0, 2.0], 1e-3) == ()


def test_subspace_mac_is_basis_free_and_sees_a_turned_plane():
    rng = np.random.default_rng(3)
    w = np.diag(rng.uniform(1, 3, 6))
    a = rng.normal(size=(6, 2))
    turn = np.array([[np.cos(0.7), -np.sin(0.7)], [np.sin(0.7), np.cos(0.7)]])
    assert subspace_mac(a, a @ turn * [2.0, -0.5], w) == pytest.approx(1.0, abs=1e-12)  # any basis of the plane
    # a plane tilted by angle t out of the first: cos^2 t (principal angle written here)
    b = a.copy()
    n = rng.normal(size=6)
    n -= a @ np.linalg.solve(a.T @ w @ a, a.T @ w @ n)  # w-orthogonal to the plane
    q = a[:, 1] - a[:, 0] * (a[:, 0] @ w @ a[:, 1]) / (a[:, 0] @ w @ a[:, 0])
    q /= np.sqrt(q @ w @ q)
    n /= np.sqrt(n @ w @ n)
    b[:, 1] = np.cos(0.3) * q + np.sin(0.3) * n
    assert subspace_mac(a, b, w) == pytest.approx(np.cos(0.3) ** 2, rel=1e-12)

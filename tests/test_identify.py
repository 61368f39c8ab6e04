"""Identification methods on synthetic signals with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from engsim.sim.identify import era, fft_peak, fit_damped_sine, mac, pair_modes


def test_fft_peak_beats_bin_resolution():
    t = np.arange(0, 2.0, 1e-3)
    f = 4.4726
    est = fft_peak(t, np.cos(2 * np.pi * f * t + 0.4))
    assert abs(est - f) < 0.05 * (1 / 2.0)  # well inside one 0.5 Hz bin


@pytest.mark.parametrize("f, s", [(4.4726, 0.0), (16.4612, 0.0), (7.5, 0.35)])
def test_sine_fit_recovers_frequency_and_decay(f, s):
    t = np.arange(0, 2.0, 1e-3)
    y = 3e-4 * np.exp(-s * t) * np.cos(2 * np.pi * f * t + 1.1) + 1e-6
    fit = fit_damped_sine(t, y)
    assert fit.freq_hz == pytest.approx(f, rel=1e-9)
    assert fit.decay == pytest.approx(s, abs=1e-9)
    assert fit.amplitude == pytest.approx(3e-4, rel=1e-8)
    assert fit.damping_ratio == pytest.approx(s / np.hypot(s, 2 * np.pi * f), abs=1e-10)


def test_undamped_fit():
    t = np.arange(0, 1.5, 1e-3)
    fit = fit_damped_sine(t, np.sin(2 * np.pi * 9.87 * t), damped=False)
    assert fit.freq_hz == pytest.approx(9.87, rel=1e-10) and fit.decay == 0


def test_era_recovers_modes_and_shapes():
    dt = 5e-3
    t = np.arange(0, 2.0, dt)
    freqs = np.array([4.0, 4.3, 9.0])
    zeta = np.array([0.01, 0.02, 0.005])
    shapes = np.array([[1.0, 0.2, -0.5], [-0.3, 1.0, 0.4], [0.5, -0.6, 1.0], [0.1, 0.3, 0.2]])
    w = 2 * np.pi * freqs
    y = sum(np.outer(np.exp(-zeta[k] * w[k] * t) * np.cos(w[k] * np.sqrt(1 - zeta[k] ** 2) * t + k), shapes[:, k])
            for k in range(3))
    r = era(y, dt, 3)
    np.testing.assert_allclose(r.freq_hz, freqs, rtol=1e-8)
    np.testing.assert_allclose(r.damping_ratio, zeta, rtol=1e-6)
    np.testing.assert_allclose(r.shapes, shapes, atol=1e-7)


def test_mac_properties():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(6, 6))
    m = np.diag(rng.uniform(1, 5, 6))
    np.testing.assert_allclose(np.diag(mac(a, -3 * a)), 1, rtol=1e-12)
    assert np.all(mac(a, a) <= 1 + 1e-12)
    # M-orthogonal vectors have zero mass-weighted MAC
    w, v = np.linalg.eigh(np.linalg.inv(np.sqrt(m)) @ (a @ a.T) @ np.linalg.inv(np.sqrt(m)))
    modes = np.linalg.inv(np.sqrt(m)) @ v
    off = mac(modes, modes, weight=m) - np.eye(6)
    assert np.abs(off).max() < 1e-12


def test_pair_modes_is_a_permutation():
    mm = np.eye(4)[[2, 0, 3, 1]] * 0.99 + 0.005
    assert list(pair_modes(mm)) == [2, 0, 3, 1]


def test_assignment_is_the_least_total_cost_of_all_permutations():
    """The pairing's Hungarian method against brute force over every permutation (n <= 6), ties included."""
    import itertools
    from engsim.sim.identify import assignment
    rng = np.random.default_rng(11)
    for trial in range(120):
        n = 1 + trial % 6
        c = rng.normal(size=(n, n)) if trial % 2 else rng.integers(0, 3, size=(n, n)).astype(float)
        col = assignment(c)
        assert sorted(col) == list(range(n))
        best = min(sum(c[i, p[i]] for i in range(n)) for p in itertools.permutations(range(n)))
        assert abs(c[np.arange(n), col].sum() - best) <= 1e-12 * max(1.0, abs(best))


def test_verifying_imports_no_scipy_optimize():
    import subprocess
    import sys
    code = ("import sys; from engsim.cli import main; main(['verify', '--example', 'v6-diesel']); "
            "print('scipy.optimize' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "False"

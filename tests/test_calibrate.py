"""engsim calibrate: the measured-data reader, the fit, identifiability, the reports and the CLI.

Expected numbers come from a synthetic truth built in the test (its frequencies and
shapes from engsim.solve of the true model), from finite differences of engsim.solve
computed here (Jacobians, posterior sigmas, singular values), from rank arguments
(5 frequencies cannot determine 8 parameters), and from Table 1 of the thesis.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats

import engsim
from engsim.analysis import kernel
from engsim.cli import main
from engsim.errors import InputError
from engsim.io import write_toml
from engsim.io.measured import read_measured
from engsim.model.system import EngineSystem, Mount, RigidBody
from engsim.report import calibrate as report
from engsim.studies import calibrate as cal

from systems import random_inertia

#: Recovery of a noise-free synthetic truth (the acceptance's numbers): frequencies to 1e-6
#: and parameters to 1e-4 relative.  The fit reaches ~1e-13 (Gauss-Newton on a zero residual).
FREQUENCY_RTOL = 1e-6
PARAMETER_RTOL = 1e-4
#: Analytic vs central-difference Jacobian: the difference's truncation error is ~h^2 f''' with
#: h = 1e-5 relative (~1e-10) and its round-off ~1e-16 / 1e-5 per unit of residual (~1e-11); the
#: eigenvector derivative of close modes amplifies both, so 1e-6 of the column's largest entry.
JACOBIAN_RTOL = 1e-6
#: Posterior sigma and singular values recomputed here from a finite-difference Jacobian:
#: the same 1e-6 (the quantities are smooth functions of the Jacobian's entries).
RECOMPUTED_RTOL = 1e-5
#: Frequencies of the written calibrated file recomputed by engsim.solve: the writer is exact
#: to 17 digits, the two eigen-solves agree to ~1e-13.
WRITTEN_RTOL = 1e-9

RATE_AXES = ("compression", "lateral", "fore_aft")


# --------------------------------------------------------------------------- synthetic systems
def random_system(seed: int, n_mounts: int = 4, *, min_gap: float = 0.03) -> EngineSystem:
    """A random body on ``n_mounts`` mounts that share one rate triple (random positions and
    orientations), drawn again until neighbouring frequencies are ``min_gap`` apart (relative),
    so the pairing of the synthetic measurement is unambiguous."""
    rng = np.random.default_rng(seed)
    while True:
        rates = rng.uniform([1.5e5, 5e4, 4e4], [3e5, 1.2e5, 1e5])
        body = RigidBody(mass=float(rng.uniform(120, 300)), inertia=random_inertia(rng, 4.0),
                         cg=rng.uniform(-0.1, 0.1, 3))
        mounts = tuple(Mount(position=rng.uniform(-0.45, 0.45, 3) + [0, 0, -0.3], rates=rates,
                             angles_deg=rng.uniform(-60, 60, 3), name=f"mount{i + 1}") for i in range(n_mounts))
        s = EngineSystem(body=body, mounts=mounts, title=f"random {seed}")
        f = engsim.solve(s).frequencies_hz
        if np.min(np.diff(f) / f[:-1]) > min_gap:
            return s


def with_rates_and_mass(system: EngineSystem, rates, mass) -> EngineSystem:
    import dataclasses
    body = RigidBody(mass=float(mass), inertia=system.body.inertia, cg=system.body.cg)
    return dataclasses.replace(system, body=body, mounts=tuple(dataclasses.replace(m, rates=tuple(rates))
                                                             for m in system.mounts))


def point_shapes(system: EngineSystem, points) -> np.ndarray:
    """(6 modes, k, 3): every mode's translations at the points, computed independently of the
    calibration module: u = x_t + theta x (q - cg) with numpy's cross product."""
    sol = engsim.solve(system)
    v = sol.modes.vectors
    r = np.asarray(points) - system.body.cg
    return np.array([v[:3, k][None] + np.cross(v[3:, k][None], r) for k in range(6)])


def _fmt(x) -> str:
    return repr(float(x))


def _rows(a) -> str:
    return "[" + ", ".join("[" + ", ".join(_fmt(v) for v in row) + "]" for row in np.asarray(a)) + "]"


def scale_parameters_text(start: EngineSystem, *, prior: str | None = None) -> str:
    """One rate scale per direction across the mounts (mount1's rates free, the others linked
    to them) plus the engine's mass: 4 parameters that frequencies determine."""
    r = np.asarray(start.mounts[0].rates)
    lines = ["[[calibration.parameters]]", 'name = "mount1.rates"',
             f"min = [{', '.join(_fmt(v) for v in 0.4 * r)}]", f"max = [{', '.join(_fmt(v) for v in 2.5 * r)}]"]
    if prior:
        lines.append(f"prior_sigma = {prior}")
    for m in start.mounts[1:]:
        lines += ["", "[[calibration.parameters]]", f'name = "{m.name}.rates"', 'same_as = "mount1.rates"']
    lines += ["", "[[calibration.parameters]]", 'name = "engine.mass"', f"min = {_fmt(0.4 * start.body.mass)}",
              f"max = {_fmt(2.5 * start.body.mass)}"]
    if prior:
        lines.append(f"prior_sigma = {prior}")
    return "\n".join(lines) + "\n"


def measured_text(freqs, *, shapes=None, points=None, sigma=None, order=None) -> str:
    out = []
    idx = range(len(freqs)) if order is None else order
    for k in idx:
        out.append("[[modes]]")
        out.append(f"frequency_hz = {_fmt(freqs[k])}")
        if sigma is not None:
            out.append(f"sigma_hz = {_fmt(sigma[k])}")
        if shapes is not None:
            out.append(f'shape = {{ points = "accelerometers", values = {_rows(shapes[k])} }}')
        out.append("")
    if points is not None:
        out += ["[points]", f"accelerometers = {_rows(points)}", ""]
    return "\n".join(out)


def truth_case(seed, *, shapes=True, n_points=8):
    """(start, truth, points, measured text without parameters): rate scales and mass perturbed."""
    start = random_system(seed)
    rng = np.random.default_rng(1000 + seed)
    factors = 1 + rng.uniform(-0.2, 0.2, 4)
    truth = with_rates_and_mass(start, np.asarray(start.mounts[0].rates) * factors[:3], start.body.mass * factors[3])
    f = engsim.solve(truth).frequencies_hz
    pts = rng.uniform(-0.5, 0.5, (n_points, 3)) if shapes else None
    sh = point_shapes(truth, pts) if shapes else None
    return start, truth, pts, f, sh


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def calibrate_text(tmp_path, start, text, name="measured.toml"):
    path = write(tmp_path, name, text)
    md = read_measured(path, start)
    return cal.calibrate(start, md), md


def truth_vector(truth):
    return np.r_[truth.mounts[0].rates, truth.body.mass]


# --------------------------------------------------------------------------- point shapes
def test_point_transform_is_the_kernel_point_motion():
    """At the mount positions, the measurement-point map equals kernel.point_motion (the carried side)."""
    s = random_system(3)
    arr = kernel.SystemArrays.from_system(s)
    x = np.random.default_rng(0).normal(size=(1, 6, 5))
    pos = np.array([m.position for m in s.mounts])
    p = cal.point_transform(arr, pos, 0)
    want = kernel.point_motion(arr, x, arr.layout.carried)[0]  # (m, 3, K)
    np.testing.assert_allclose((p @ x[0]).reshape(len(pos), 3, -1), want, rtol=1e-13, atol=1e-15)


# --------------------------------------------------------------------------- Jacobian
def test_jacobian_matches_central_differences(tmp_path):
    """Frequencies, real and complex shapes and priors, by rates, mass, C.G., an angle and a product
    of inertia: the analytic Jacobian against central differences of the residuals themselves."""
    start, truth, pts, f, sh = truth_case(5)
    sh = sh.astype(complex)
    rng = np.random.default_rng(7)
    sh[2] = sh[2] * (0.8 + 0.4j) + 0.05j * rng.normal(size=sh[2].shape)  # a complex (damped) measured shape
    text = measured_text(f, shapes=sh.real, points=pts)
    params = """
[[calibration.parameters]]
name = "mount1.rates"
min = 1
max = 1e7
prior_sigma = "30%"

[[calibration.parameters]]
name = "engine.mass"
min = 10
max = 1000

[[calibration.parameters]]
name = "engine.cg"
min = -1
max = 1
prior_sigma = 0.05

[[calibration.parameters]]
name = "mount2.angles_deg.y"
min = -90
max = 90

[[calibration.parameters]]
name = "engine.inertia.xy"
min = -10
max = 10
"""
    md = read_measured(write(tmp_path, "m.toml", text + params), start)
    # the complex shape goes in directly (the TOML holds real numbers; universal files hold complex ones)
    import dataclasses
    modes = list(md.modes)
    modes[2] = dataclasses.replace(modes[2], shape=dataclasses.replace(modes[2].shape, values=sh[2]))
    md = dataclasses.replace(md, modes=tuple(modes))
    prob = cal._Problem(start, md, cal.CalibrationOptions())
    theta = prob.theta0 * (1 + 0.03 * rng.uniform(-1, 1, prob.theta0.size))  # off the start: priors non-zero
    pairing, _ = prob.pair(theta)
    r, jac = prob.residuals(theta, pairing)
    assert jac.shape == (r.size, len(prob.names)) and r.size == 6 + 5 * 24 + 2 * 24 + 3 + 3
    fd = np.zeros_like(jac)
    for j in range(theta.size):
        h = 1e-5 * max(abs(theta[j]), 1e-2)
        e = np.zeros_like(theta)
        e[j] = h
        fd[:, j] = (prob.residuals(theta + e, pairing, jacobian=False)
                    - prob.residuals(theta - e, pairing, jacobian=False)) / (2 * h)
    err = np.abs(jac - fd).max(axis=0) / np.abs(fd).max(axis=0)
    assert np.all(err < JACOBIAN_RTOL), dict(zip(prob.names, err))


# --------------------------------------------------------------------------- synthetic truth
@pytest.mark.parametrize("seed", [11, 12, 13])
@pytest.mark.parametrize("with_shapes", [True, False])
def test_synthetic_truth_is_recovered(tmp_path, seed, with_shapes):
    start, truth, pts, f, sh = truth_case(seed, shapes=with_shapes)
    res, _ = calibrate_text(tmp_path, start, measured_text(f, shapes=sh, points=pts) + scale_parameters_text(start))
    assert res.converged and not res.underdetermined and res.unique
    got = np.array([m.calibrated_hz for m in res.modes])
    np.testing.assert_allclose(got, f, rtol=FREQUENCY_RTOL)
    np.testing.assert_allclose(res.values, truth_vector(truth), rtol=PARAMETER_RTOL)
    assert res.pairing == tuple((i, i) for i in range(6))
    # what is reported as undetermined is exactly what lies below the threshold (frequencies alone
    # may leave e.g. lateral against fore/aft above 10 % at 1 % sigma: recovered here, noise-free)
    small = res.singular_values[res.singular_values < 1 / cal.UNIDENTIFIED_RELATIVE_SIGMA]
    assert [d.singular_value for d in res.unidentified] == list(small)
    if with_shapes:  # 8 points x 3 translations per mode pin every combination
        assert res.unidentified == ()
        assert all(m.paired_by == "mac" and m.mac > 1 - 1e-12 for m in res.modes)
    # the calibrated model is the truth: its every entry, not only the fitted ones
    np.testing.assert_allclose(engsim.solve(res.system).frequencies_hz, f, rtol=FREQUENCY_RTOL)


def test_shapes_pair_by_mac_whatever_order_they_are_listed_in(tmp_path):
    start, truth, pts, f, sh = truth_case(12)
    order = [3, 0, 5, 1, 4, 2]
    res, _ = calibrate_text(tmp_path, start,
                            measured_text(f, shapes=sh, points=pts, order=order) + scale_parameters_text(start))
    assert res.converged
    assert res.pairing == tuple((i, k) for i, k in enumerate(order))
    np.testing.assert_allclose(res.values, truth_vector(truth), rtol=PARAMETER_RTOL)


def test_noisy_truth_lies_within_the_reported_three_sigma(tmp_path):
    """1 % Gaussian noise on the six frequencies (sigma_hz = 1 % of the true ones), 10 seeded
    draws on 5 random systems, 4 parameters each: 40 checks of |estimate - truth| <= 3 sigma.
    If the reported sigmas are right each fails with probability 0.0027; allowing 3 failures of
    40 leaves a false alarm of P(X >= 4) = 5e-6 (binomial).  And the sigmas must not be too
    large either: the sum of the 10 squared Mahalanobis distances is chi^2 with 40 degrees of
    freedom, inside its central 1 - 2e-6 interval."""
    outside, d2 = 0, 0.0
    n = 0
    for seed in range(10):
        start, truth, _, f, _ = truth_case(20 + seed % 5, shapes=False)
        rng = np.random.default_rng(500 + seed)
        noisy = f * (1 + 0.01 * rng.standard_normal(f.size))
        res, _ = calibrate_text(tmp_path, start, measured_text(noisy, sigma=0.01 * f) + scale_parameters_text(start))
        assert res.converged and not res.underdetermined
        delta = res.values - truth_vector(truth)
        outside += int(np.sum(np.abs(delta) > 3 * res.sigma))
        d2 += float(delta @ np.linalg.solve(res.covariance, delta))
        n += delta.size
    assert n == 40
    assert stats.binom.sf(3, 40, 2 * stats.norm.sf(3)) < 1e-5  # the pass count's false-alarm rate, as stated
    assert outside <= 3
    assert stats.chi2.ppf(1e-6, n) < d2 < stats.chi2.isf(1e-6, n)


def test_eight_parameters_five_frequencies_no_prior_is_underdetermined(tmp_path, capsys):
    start, _, _, f, _ = truth_case(14, shapes=False)
    params = "".join(f'[[calibration.parameters]]\nname = "{m.name}.rates.{a}"\nmin = 1000\nmax = 1e7\n\n'
                     for m in start.mounts for a in ("lateral", "fore_aft"))
    text = measured_text(f[:5]) + params
    res, _ = calibrate_text(tmp_path, start, text)
    assert len(res.names) == 8 and res.n_data == 5
    assert res.underdetermined and not res.unique and res.rank <= 5
    assert np.count_nonzero(res.singular_values == 0) >= 3  # 5 rows: at most 5 non-zero singular values
    assert len(res.unidentified) >= 3
    assert np.any(np.isinf(res.sigma))
    txt = report.format_text(res)
    assert "UNDERDETERMINED" in txt and "NOT a unique result" in txt
    assert "converged; the data and priors determine every parameter" not in txt
    # the CLI: the result is written, flagged, exit 1; JSON without NaN/Infinity
    path = write(tmp_path, "under.toml", text)
    src = tmp_path / "start.toml"
    write_toml(start, src)
    out_file = tmp_path / "cal.toml"
    code = main(["calibrate", str(src), "--measured", str(path), "-o", str(out_file), "--json"])
    out, err = capsys.readouterr()
    d = json.loads(out)
    assert code == 1 and out_file.exists() and "wrote" in err
    assert d["underdetermined"] is True and d["unique"] is False
    assert any(p["sigma"] is None for p in d["parameters"].values())
    assert all(u["singular_value"] < 10 and set(u["direction"]) == set(res.names) for u in d["unidentified"])
    # with a prior on every parameter, the same data give a unique (prior-determined) answer
    text_prior = text.replace("max = 1e7\n", 'max = 1e7\nprior_sigma = "30%"\n')
    res2, _ = calibrate_text(tmp_path, start, text_prior, "prior.toml")
    assert not res2.underdetermined and res2.converged and np.all(np.isfinite(res2.sigma))
    assert len(res2.unidentified) >= 3  # the data still do not determine them: said so


def test_pairing_change_during_the_fit_is_reported(tmp_path):
    """Five of six frequencies measured (mode 5 of the truth missing), the truth's rates 30 %
    below the start's: at the start the least-residual assignment pairs the highest measured
    mode with model mode 5, at the first fit's end with mode 6 (where the truth has it); the
    fit runs again with the new pairing, recovers the truth and reports both pairings.
    (Seed and factor found by a search over random systems; the case is deterministic.)"""
    start = random_system(30)
    truth = with_rates_and_mass(start, np.asarray(start.mounts[0].rates) * 0.7, start.body.mass)
    f = engsim.solve(truth).frequencies_hz
    keep = [0, 1, 2, 3, 5]
    res, _ = calibrate_text(tmp_path, start, measured_text(f[keep]) + scale_parameters_text(start))
    assert res.converged and res.pairing_changed
    assert res.pairing_history[0] == res.start_pairing == ((0, 0), (1, 1), (2, 2), (3, 3), (4, 4))
    assert res.pairing == tuple(enumerate(keep))
    np.testing.assert_allclose(res.values, truth_vector(truth), rtol=PARAMETER_RTOL)
    txt = report.format_text(res)
    assert "the pairing changed during the fit" in txt and "5->5" in txt and "5->6" in txt
    assert report.to_dict(res)["pairing_history"] == [[list(q) for q in h] for h in res.pairing_history]


def test_crossed_start_pairing_by_mac_is_also_fitted_by_frequency(tmp_path):
    """Truth with the lateral and fore/aft rates swapped: two modes trade places, so the MAC
    pairing at the start is crossed and its fit ends in a local minimum (chi^2 ~ 1e4); the fit
    from the frequency-rule pairing finds the truth, and that one is kept (and both reported)."""
    start = random_system(34)
    r = np.asarray(start.mounts[0].rates)
    truth = with_rates_and_mass(start, [r[0], r[2], r[1]], start.body.mass)
    f = engsim.solve(truth).frequencies_hz
    pts = np.random.default_rng(34).uniform(-0.5, 0.5, (8, 3))
    res, _ = calibrate_text(tmp_path, start, measured_text(f, shapes=point_shapes(truth, pts), points=pts)
                            + scale_parameters_text(start))
    assert res.start_pairing[:2] == ((0, 1), (1, 0)) and len(res.tried) == 2
    assert res.tried[0][2] > 1e3 and res.tried[1][2] < 1e-12  # chi^2 of each start
    assert res.converged and res.consistent and res.pairing == tuple((i, i) for i in range(6))
    np.testing.assert_allclose(res.values, truth_vector(truth), rtol=PARAMETER_RTOL)
    # a fit that does not explain the data is said to be so (the crossed start alone)
    prob = cal._Problem(start, read_measured(tmp_path / "measured.toml", start), cal.CalibrationOptions())
    z, pairing, *_ , chi2, _ = cal._fit(prob, res.start_pairing, prob.theta0 / prob.scale,
                                         (prob.lower / prob.scale, prob.upper / prob.scale),
                                         cal.CalibrationOptions(), None, 1, "")
    assert chi2 > stats.chi2.isf(cal.FIT_PVALUE, res.dof)


def test_pairing_rules_for_frequencies_only(tmp_path):
    """Two measured frequencies near model modes 2 and 5: the assignment pairs them there,
    ascending order pairs them with modes 1 and 2."""
    start = random_system(15)
    f = engsim.solve(start).frequencies_hz
    base = measured_text([f[1] * 1.001, f[4] * 0.999]) + scale_parameters_text(start)
    md = read_measured(write(tmp_path, "a.toml", base), start)
    prob = cal._Problem(start, md, cal.CalibrationOptions())
    assert prob.pair(prob.theta0)[0] == ((0, 1), (1, 4))
    md = read_measured(write(tmp_path, "o.toml", 'pairing = "order"\n' + base), start)
    prob = cal._Problem(start, md, cal.CalibrationOptions())
    assert prob.pair(prob.theta0)[0] == ((0, 0), (1, 1))


def test_units_mm_give_the_same_calibration(tmp_path):
    """The same truth in an SI and a mm input file (points in the file's units): the same model."""
    start, truth, pts, f, sh = truth_case(16)
    si, _ = calibrate_text(tmp_path, start, measured_text(f, shapes=sh, points=pts) + scale_parameters_text(start))
    mm_input = tmp_path / "start-mm.toml"
    write_toml(start, mm_input, units="mm")
    start_mm = engsim.read_input(mm_input)
    # the bounds in N/mm (rates) and kg (mass)
    r = np.asarray(start.mounts[0].rates) / 1000
    text = measured_text(f, shapes=sh, points=pts * 1000) + scale_parameters_text(
        with_rates_and_mass(start, r, start.body.mass))
    md = read_measured(write(tmp_path, "mm.toml", text), start_mm, units="mm")
    mm = cal.calibrate(start_mm, md)
    np.testing.assert_allclose(mm.values[:3] * 1000, si.values[:3], rtol=PARAMETER_RTOL)
    np.testing.assert_allclose(mm.values[3], si.values[3], rtol=PARAMETER_RTOL)
    np.testing.assert_allclose(mm.sigma[:3] * 1000, si.sigma[:3], rtol=1e-6)


# --------------------------------------------------------------------------- bad files
BAD = {
    "mode without a frequency": ("[[modes]]\nsigma_hz = 0.1\n", "modes[0].frequency_hz", 1),
    "negative frequency": ("[[modes]]\nfrequency_hz = -4.2\n", "modes[0].frequency_hz", 2),
    "zero frequency": ("[[modes]]\nfrequency_hz = 0\n", "modes[0].frequency_hz", 2),
    "frequency as a string": ('[[modes]]\nfrequency_hz = "4.2"\n', "modes[0].frequency_hz", 2),
    "shape of the wrong length": ('[[modes]]\nfrequency_hz = 4.2\nshape = { points = "acc", values = '
                                  '[[1, 0, 0], [0, 1, 0]] }\n\n[points]\nacc = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]\n',
                                  "modes[0].shape.values", 3),
    "shape row of 2": ('[[modes]]\nfrequency_hz = 4.2\nshape = { points = "acc", values = '
                       '[[1, 0], [0, 1]] }\n\n[points]\nacc = [[0, 0, 0], [1, 0, 0]]\n', "modes[0].shape.values", 3),
    "unknown point set": ('[[modes]]\nfrequency_hz = 4.2\nshape = { points = "nowhere", values = [[1, 0, 0]] }\n'
                          '\n[points]\nacc = [[0, 0, 0]]\n', "modes[0].shape.points", 3),
    "points outside the file": ('[[modes]]\nfrequency_hz = 4.2\nshape = { points = "acc", values = [[1, 0, 0]] }\n',
                                "modes[0].shape.points", 3),
    "unknown parameter name": ("[[modes]]\nfrequency_hz = 4.2\n\n[[calibration.parameters]]\n"
                               'name = "mount1.rates.shear"\nmin = 1\nmax = 2\n', "calibration.parameters[0].name", 5),
    "unknown mount": ("[[modes]]\nfrequency_hz = 4.2\n\n[[calibration.parameters]]\n"
                      'name = "mount9.rates"\nmin = 1\nmax = 2\n', "calibration.parameters[0].name", 5),
    "start outside the bounds": ("[[modes]]\nfrequency_hz = 4.2\n\n[[calibration.parameters]]\n"
                                 'name = "mount1.rates.lateral"\nmin = 1\nmax = 2\n',
                                 "calibration.parameters[0].min", 6),
    "bad prior": ("[[modes]]\nfrequency_hz = 4.2\n\n[[calibration.parameters]]\n"
                  'name = "mount1.rates.lateral"\nmin = 1\nmax = 1e7\nprior_sigma = "thirty"\n',
                  "calibration.parameters[0].prior_sigma", 8),
    "400-digit prior": ("[[modes]]\nfrequency_hz = 4.2\n\n[[calibration.parameters]]\n"
                        'name = "mount1.rates.lateral"\nmin = 1\nmax = 1e7\nprior_sigma = 1' + "0" * 400 + "\n",
                        "calibration.parameters[0].prior_sigma", 8),
    "prior on a linked parameter": ("[[modes]]\nfrequency_hz = 4.2\n\n[[calibration.parameters]]\n"
                                    'name = "mount1.rates"\nmin = 1\nmax = 1e7\n\n[[calibration.parameters]]\n'
                                    'name = "mount2.rates"\nsame_as = "mount1.rates"\nprior_sigma = "30%"\n',
                                    "calibration.parameters[1].prior_sigma", 12),
    "inverted bound": ("[[modes]]\nfrequency_hz = 4.2\n\n[[calibration.parameters]]\n"
                       'name = "mount1.rates.lateral"\nmin = 1e7\nmax = 1\n', "calibration.parameters[0].min", 6),
    "no parameters": ("[[modes]]\nfrequency_hz = 4.2\n", "calibration.parameters", None),
    "no modes": ('[[calibration.parameters]]\nname = "mount1.rates.lateral"\nmin = 1\nmax = 1e7\n', "modes", None),
    "unknown key": ("[[modes]]\nfrequency_hz = 4.2\nfreq = 3\n", "modes[0].freq", 3),
    "damping ratio above 1": ("[[modes]]\nfrequency_hz = 4.2\ndamping_ratio = 1.5\n", "modes[0].damping_ratio", 3),
    "bad pairing rule": ('pairing = "mac"\n[[modes]]\nfrequency_hz = 4.2\n', "pairing", 1),
    "too many modes": ("[[modes]]\nfrequency_hz = 4.2\n" * 7, "modes", None),
}
_PARAM = '\n[[calibration.parameters]]\nname = "mount1.rates.lateral"\nmin = 1\nmax = 1e7\n'


@pytest.mark.parametrize("case", list(BAD))
def test_bad_measured_file_is_one_located_line_and_exit_2(tmp_path, capsys, case):
    text, fld, line = BAD[case]
    if "calibration" not in text and case not in ("no parameters",):
        text = text + _PARAM
    path = write(tmp_path, "bad.toml", text)
    out_file = tmp_path / "out.toml"
    code = main(["calibrate", "--example", "v6-diesel", "--measured", str(path), "-o", str(out_file)])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and not out_file.exists()
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    where = f"{path}:{line}: " if line is not None else f"{path}"
    assert where in lines[0] and fld in lines[0] and "Traceback" not in err, (case, lines[0])
    assert ";" in lines[0]  # a hint follows


def test_reader_values(tmp_path):
    system = engsim.read_input(engsim.example_path("v6-diesel"))
    text = ('pairing = "order"\n[[modes]]\nfrequency_hz = 4.17\nsigma_hz = 0.05\ndamping_ratio = 0.012\n'
            'shape = { points = "acc", values = [[1, 0, 0], [0, 2, 0]] }\n\n[[modes]]\nfrequency_hz = 5.66\n\n'
            '[points]\nacc = [[1.5, 0, 0.6], [1.6, 0.1, 0.7]]\n' + _PARAM + 'prior_sigma = 5000\n')
    md = read_measured(write(tmp_path, "m.toml", text), system)
    assert [m.frequency_hz for m in md.modes] == [4.17, 5.66]
    assert md.modes[0].sigma_hz == 0.05 and md.modes[1].sigma_hz == pytest.approx(0.0566, rel=1e-15)
    assert md.modes[0].damping_ratio == 0.012 and md.modes[1].damping_ratio is None
    np.testing.assert_array_equal(md.modes[0].shape.values, [[1, 0, 0], [0, 2, 0]])
    np.testing.assert_array_equal(md.points["acc"].coordinates, [[1.5, 0, 0.6], [1.6, 0.1, 0.7]])
    assert md.priors == {"mount1.rates.lateral": 5000.0} and md.pairing == "order"
    # percent prior: of the start value
    md = read_measured(write(tmp_path, "p.toml", text.replace("prior_sigma = 5000", 'prior_sigma = "30%"')), system)
    assert md.priors["mount1.rates.lateral"] == pytest.approx(0.3 * 44733.0, rel=1e-15)


# --------------------------------------------------------------------------- universal files
def _uff_case(tmp_path, coordinates_dataset, analysis_type):
    pyuff = pytest.importorskip("pyuff")
    start, truth, pts, f, sh = truth_case(17)
    nodes = np.arange(1, len(pts) + 1) * 10
    sets = []
    if coordinates_dataset == 15:
        sets.append(pyuff.prepare_15(node_nums=nodes, def_cs=np.zeros(len(nodes), int),
                                     disp_cs=np.zeros(len(nodes), int), color=np.ones(len(nodes), int),
                                     x=pts[:, 0], y=pts[:, 1], z=pts[:, 2]))
    else:
        sets.append(pyuff.prepare_2411(node_nums=nodes, def_cs=np.ones(len(nodes), int),
                                       disp_cs=np.ones(len(nodes), int), color=np.ones(len(nodes), int),
                                       x=pts[:, 0], y=pts[:, 1], z=pts[:, 2]))
    phase = np.exp(0.3j)
    for k in range(6):
        vals = sh[k] * (phase if analysis_type == 3 else 1.0)
        extra = dict(freq=f[k], modal_m=0, modal_damp_vis=0.01, modal_damp_his=0.0) if analysis_type == 2 else \
            dict(eig=complex(-0.02 * 2 * np.pi * f[k], 2 * np.pi * f[k] * np.sqrt(1 - 0.02 ** 2)),
                 modal_a=0j, modal_b=0j)
        sets.append(pyuff.prepare_55(model_type=1, id1="engsim test", id2="NONE", id3="NONE", id4="NONE",
                                     id5="NONE", analysis_type=analysis_type, data_ch=2, spec_data_type=8,
                                     data_type=2 if analysis_type == 2 else 5, n_data_per_node=3,
                                     r1=vals[:, 0], r2=vals[:, 1], r3=vals[:, 2], node_nums=nodes, load_case=1,
                                     mode_n=k + 1, **extra))
    path = tmp_path / "modes.unv"
    uff = pyuff.UFF(str(path))
    uff.write_sets(sets, mode="overwrite")
    text = 'uff = "modes.unv"\n\n' + scale_parameters_text(start)
    return start, truth, f, text


@pytest.mark.parametrize("coords,kind", [(15, 2), (2411, 3)])
def test_universal_file_modes_calibrate(tmp_path, coords, kind):
    """A universal file written by pyuff itself: dataset 15 or 2411 for the points, 55 for the
    modes (real normal modes, or complex modes with a phase on every shape)."""
    start, truth, f, text = _uff_case(tmp_path, coords, kind)
    md = read_measured(write(tmp_path, "m.toml", text), start)
    assert len(md.modes) == 6 and md.uff.endswith("modes.unv")
    # UFF stores 13 significant digits (E20.12 / E13.5 formats): frequencies to ~1e-12
    np.testing.assert_allclose([m.frequency_hz for m in md.modes], f, rtol=1e-5)
    if kind == 3:
        assert np.iscomplexobj(md.modes[0].shape.values)
        assert md.modes[0].damping_ratio == pytest.approx(0.02, rel=1e-4)
    res = cal.calibrate(start, md)
    assert res.converged and all(m.paired_by == "mac" for m in res.modes)
    # the file's rounding of shapes and frequencies (UFF's E13.5 shape format: 6 digits) limits the recovery
    np.testing.assert_allclose(res.values, truth_vector(truth), rtol=1e-4)


def test_universal_file_errors(tmp_path):
    pytest.importorskip("pyuff")
    start = random_system(17)
    (tmp_path / "broken.unv").write_text("    -1\n    55\ngarbage\n    -1\n")
    path = write(tmp_path, "m.toml", 'uff = "broken.unv"\n' + scale_parameters_text(start))
    with pytest.raises(InputError) as e:
        read_measured(path, start)
    assert "uff" in str(e.value)
    path = write(tmp_path, "m2.toml", 'uff = "missing.unv"\n' + scale_parameters_text(start))
    with pytest.raises(InputError):
        read_measured(path, start)
    path = write(tmp_path, "m3.toml", 'uff = "x.unv"\n[[modes]]\nfrequency_hz = 3\n' + scale_parameters_text(start))
    with pytest.raises(InputError, match="not both"):
        read_measured(path, start)


# --------------------------------------------------------------------------- the thesis case
TABLE1_MEASURED = (4.17, 5.66, 6.47, 8.76, 12.47)
TABLE1_ENGSIM = (4.47, 5.97, 7.48, 9.87, 12.26)
MEASURED_V6 = engsim.example_path("v6-diesel").parent / "measured.toml"


@pytest.fixture(scope="module")
def v6_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("v6cal")
    out = tmp / "calibrated.toml"
    plot = tmp / "calibration.png"
    import contextlib
    import io
    buf, errbuf = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(errbuf):
        code = main(["calibrate", "--example", "v6-diesel", "--measured", str(MEASURED_V6), "-o", str(out),
                     "--json", "--plot", str(plot)])
    return code, json.loads(buf.getvalue()), errbuf.getvalue(), out, plot


def _v6_frequencies(system, names, theta):
    """All six frequencies of the V-6 with the named rates set to theta (engsim.solve: independent)."""
    import dataclasses
    mounts = list(system.mounts)
    for n, v in zip(names, theta):
        m, _, axis = n.split(".")
        j = [mm.name for mm in mounts].index(m)
        rates = list(mounts[j].rates)
        rates[RATE_AXES.index(axis)] = v
        mounts[j] = dataclasses.replace(mounts[j], rates=tuple(rates))
    return engsim.solve(dataclasses.replace(system, mounts=tuple(mounts))).frequencies_hz


def test_thesis_table1_calibration(v6_run, v6):
    code, d, err, out, plot = v6_run
    assert set(report.JSON_KEYS) <= set(d)
    assert code == 0 and d["converged"] and not d["underdetermined"]
    assert f"wrote 2 files in {out.parent}/: calibrated.toml, calibration.png" in err
    assert out.exists() and plot.stat().st_size > 10_000
    assert d["measured_hz"] == list(TABLE1_MEASURED)
    # the start model is the thesis' ENGSIM column (printed to 0.01 Hz)
    np.testing.assert_allclose(d["start_frequencies_hz"], TABLE1_ENGSIM, atol=0.005 + 1e-9)
    assert d["pairing"] == [[i, i] for i in range(5)]
    # the residuals decrease, each mode's and in total
    start_pct = 100 * (np.array(TABLE1_ENGSIM) - TABLE1_MEASURED) / TABLE1_MEASURED
    assert np.sum(np.square(d["residual_percent"])) < 0.05 * np.sum(np.square(start_pct))
    assert np.all(np.abs(d["residual_percent"]) < np.abs(d["start_residual_percent"]))
    assert d["chi2"] < d["start_chi2"]
    # the written file is the calibrated model: its frequencies are the reported ones
    f = engsim.solve(engsim.read_input(out)).frequencies_hz
    np.testing.assert_allclose([f[k] for _, k in d["pairing"]], d["frequencies_hz"], rtol=WRITTEN_RTOL)
    np.testing.assert_allclose(100 * (np.array(d["frequencies_hz"]) - TABLE1_MEASURED) / TABLE1_MEASURED,
                               d["residual_percent"], rtol=1e-12)
    # only the lateral and fore/aft rates moved
    cal_sys = engsim.read_input(out)
    for m0, m1 in zip(v6.mounts, cal_sys.mounts):
        assert m1.rates[0] == m0.rates[0]
    assert set(d["parameters"]) == {f"mount{i}.rates.{a}" for i in range(1, 5) for a in ("lateral", "fore_aft")}


def test_thesis_reported_sigma_and_singular_values_recomputed_independently(v6_run, v6):
    """sigma = sqrt(diag((J^T J)^-1)) with J the weighted Jacobian built here by central
    differences of engsim.solve (frequency rows / sigma_hz, prior rows 1 / prior_sigma), and the
    singular values of its data rows per relative change (times the start values)."""
    _, d, _, _, _ = v6_run
    names = list(d["parameters"])
    theta = np.array([d["parameters"][n]["value"] for n in names])
    start = np.array([d["parameters"][n]["start"] for n in names])
    prior = np.array([d["parameters"][n]["prior_sigma"] for n in names])
    sig_hz = np.array(d["sigma_hz"])
    assert np.allclose(prior, 0.5 * start, rtol=1e-15)  # the file's 50 % prior
    k = [k for _, k in d["pairing"]]
    jd = np.zeros((5, len(names)))
    for j in range(len(names)):
        h = 1e-6 * theta[j]
        tp, tm = theta.copy(), theta.copy()
        tp[j] += h
        tm[j] -= h
        jd[:, j] = (_v6_frequencies(v6, names, tp)[k] - _v6_frequencies(v6, names, tm)[k]) / (2 * h) / sig_hz
    jac = np.vstack([jd, np.diag(1 / prior)])
    sigma = np.sqrt(np.diag(np.linalg.inv(jac.T @ jac)))
    np.testing.assert_allclose([d["parameters"][n]["sigma"] for n in names], sigma, rtol=RECOMPUTED_RTOL)
    sv = np.linalg.svd(jd * start[None], compute_uv=False)
    np.testing.assert_allclose(d["singular_values"][:5], sv, rtol=RECOMPUTED_RTOL)
    assert d["singular_values"][5:] == [0.0, 0.0, 0.0]  # five frequencies, eight rates
    # the undetermined combinations are those of singular value below 1 / 10 %, unit vectors
    small = [s for s in d["singular_values"] if s < 1 / cal.UNIDENTIFIED_RELATIVE_SIGMA]
    assert [u["singular_value"] for u in d["unidentified"]] == pytest.approx(small)
    for u in d["unidentified"]:
        w = np.array([u["direction"][n] for n in names])
        assert np.linalg.norm(w) == pytest.approx(1.0, rel=1e-12)
        if u["singular_value"] > 0:
            assert np.linalg.norm(jd * start[None] @ w) == pytest.approx(u["singular_value"], rel=RECOMPUTED_RTOL)
        else:
            assert np.linalg.norm(jd * start[None] @ w) < 1e-6 * sv[0]
    # the correlation matrix is the normalized covariance
    cov = np.linalg.inv(jac.T @ jac)
    corr = cov / np.outer(sigma, sigma)
    got = np.array([[d["correlation"][a][b] for b in names] for a in names])
    np.testing.assert_allclose(got, corr, atol=1e-5)


def test_thesis_text_report(tmp_path, capsys):
    code = main(["calibrate", "--example", "v6-diesel", "--measured", str(MEASURED_V6), "-o",
                 str(tmp_path / "c.toml")])
    out, err = capsys.readouterr()
    assert code == 0
    for text in ("Modes (Hz", "Parameters (the input file's units, SI", "Identifiability", "NOT determined by the data",
                 "correlation matrix", "model modes without a measurement: 6", "the pairing did not change"):
        assert text in out, text
    assert "wrote" in err and "c.toml" in err


def test_cli_usage_errors(tmp_path, capsys):
    code = main(["calibrate", "--example", "v6-diesel", "--measured", str(MEASURED_V6), "-o", str(tmp_path / "x.txt")])
    assert code == 2 and "name it *.toml" in capsys.readouterr().err
    code = main(["calibrate", "--example", "v6-diesel", "--measured", str(MEASURED_V6), "-o", str(tmp_path / "x.toml"),
                 "--plot", str(tmp_path / "x.pdf")])
    assert code == 2 and ".png or .svg" in capsys.readouterr().err
    code = main(["calibrate", "--example", "v6-diesel", "--measured", str(tmp_path / "none.toml"), "-o",
                 str(tmp_path / "x.toml")])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "none.toml" in err
    assert not (tmp_path / "x.toml").exists()


@pytest.mark.slow
def test_thesis_calibration_verify(tmp_path, capsys):
    """--verify runs the calibrated model through engsim verify: its exit code, and verify's own
    verdict on the written file agrees."""
    out = tmp_path / "c.toml"
    code = main(["calibrate", "--example", "v6-diesel", "--measured", str(MEASURED_V6), "-o", str(out), "--verify",
                 "--json"])
    d = json.loads(capsys.readouterr().out)
    code_v = main(["verify", str(out)])
    capsys.readouterr()
    assert d["verified"] is (code_v == 0)
    assert code == (0 if code_v == 0 else 1)


def test_json_has_no_nan_and_pinned_types(v6_run):
    _, d, _, _, _ = v6_run
    text = json.dumps(d, allow_nan=False)  # raises on NaN/Infinity
    assert "NaN" not in text
    for n, p in d["parameters"].items():
        assert set(p) >= {"start", "value", "sigma"} and all(isinstance(p[k], float) for k in ("start", "value"))
    assert isinstance(d["converged"], bool) and all(len(pr) == 2 for pr in d["pairing"])
    assert all(math.isfinite(x) for x in d["frequencies_hz"] + d["residual_percent"] + d["singular_values"])


def test_two_bodies_points_on_the_cradle(tmp_path):
    """The engine on its cradle: shapes measured at points of the cradle ([point_bodies]) and of
    the engine pin the engine's mass and a cradle mount's rates; the truth is recovered."""
    import dataclasses
    start = engsim.read_input(engsim.example_path("v6-diesel-cradle"))
    cradle = [m for m in start.mounts if m.between[0] == "ground"][0]
    k = [m.name for m in start.mounts].index(cradle.name)
    mounts = list(start.mounts)
    mounts[k] = dataclasses.replace(cradle, rates=tuple(np.asarray(cradle.rates) * [1.15, 0.9, 1.1]))
    body = dataclasses.replace(start.body, mass=start.body.mass * 1.05, principal_angles_deg=None)
    truth = dataclasses.replace(start, body=body, mounts=tuple(mounts))
    sol = engsim.solve(truth)
    rng = np.random.default_rng(3)
    cg_c = truth.bodies[0].cg
    pts_c = cg_c + rng.uniform(-0.4, 0.4, (4, 3))
    pts_e = truth.body.cg + rng.uniform(-0.3, 0.3, (4, 3))
    n = sol.frequencies_hz.size
    v = sol.modes.vectors
    lines = []
    for i in range(n):
        xe, xc = v[:6, i], v[6:12, i]
        ue = xe[:3] + np.cross(xe[3:], pts_e - truth.body.cg)
        uc = xc[:3] + np.cross(xc[3:], pts_c - cg_c)
        lines += ["[[modes]]", f"frequency_hz = {_fmt(sol.frequencies_hz[i])}",
                  f'shape = {{ points = "{"engine_acc" if i % 2 else "cradle_acc"}", '
                  f'values = {_rows(ue if i % 2 else uc)} }}', ""]
    lines += ["[points]", f"engine_acc = {_rows(pts_e)}",
              f"cradle_acc = {_rows(pts_c)}", "", "[point_bodies]", f'cradle_acc = "{truth.bodies[0].name}"', ""]
    r = np.asarray(cradle.rates)
    lines += ["[[calibration.parameters]]", f'name = "{cradle.name}.rates"',
              f"min = [{', '.join(_fmt(x) for x in 0.5 * r)}]", f"max = [{', '.join(_fmt(x) for x in 2 * r)}]", "",
              "[[calibration.parameters]]", 'name = "engine.mass"', f"min = {_fmt(0.5 * start.body.mass)}",
              f"max = {_fmt(2 * start.body.mass)}", ""]
    assert engsim.io.input_units(engsim.example_path("v6-diesel-cradle")) == "SI"  # points and rates in SI
    md = read_measured(write(tmp_path, "m.toml", "\n".join(lines)), start)
    assert md.points["cradle_acc"].body == truth.bodies[0].name and md.points["engine_acc"].body == "engine"
    res = cal.calibrate(start, md)
    assert res.converged and not res.underdetermined
    np.testing.assert_allclose(res.values, np.r_[mounts[k].rates, truth.body.mass],
                               rtol=PARAMETER_RTOL)

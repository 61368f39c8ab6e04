"""``fit-mount --decoupler``: a hydraulic mount with its decoupler fitted jointly to tables measured at two or
more amplitudes (engsim.analysis.decoupler.fit_decoupled_mount).

The tables are generated HERE from a known decoupled hydromount by an independent solve of the describing
function (the dead-zone factor and the series branch impedances written out below, the decoupler's amplitude
found by a scan and bisection of its own), not by the code under test."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from jsonschema import Draft202012Validator

from engsim.analysis.decoupler import DECOUPLER_FIT_PARAMS, fit_decoupled_mount
from engsim.cli import main
from engsim.errors import OptionError
from engsim.examples import example_path
from engsim.io.stiffness_table import write_stiffness_table
from engsim.model.system import HydraulicMount, StiffnessTable

SCHEMA = Path(__file__).resolve().parents[1] / "docs" / "schemas" / "fit-mount.schema.json"

#: The generating mount (SI): a hydromount with bellows and decoupler, unlike the bundled example's.
TRUE = dict(k_r=150e3, c_r=150.0, m_f=40.0, c_f=2500.0, k_f=300e3, decoupler_mass=0.8, decoupler_damping=300.0,
            decoupler_gap=2e-4)
GIVEN = dict(k_b=50e3, decoupler_stop_stiffness=4e6, decoupler_stop_damping=400.0)
FREQ = np.geomspace(2.0, 40.0, 12)
#: 0.1 mm: the decoupler free at every row; 0.5 mm and 2 mm: engaged up to ~14 % and ~46 % (the gap's information).
AMPS = (1e-4, 5e-4, 2e-3)
#: Noise-free recovery: the fit's residual reaches round-off (~1e-15), so the parameters are at round-off times the
#: conditioning of the problem (~1e4 here: the decoupler's mass against the track's); 1e-6 is the brief's bound.
EXACT_RTOL = 1e-6
#: With noise: each parameter's error within this many of its standard errors (from the test's own linearization
#: below): a 5-sigma event has probability ~6e-7 per parameter, and the seed is fixed.
SIGMAS = 5.0
NOISE = 1e-3  # relative, on the real and the imaginary part of each row


def _dead_zone(a, g):
    beta = np.clip(g / np.maximum(a, 1e-300), 0.0, 1.0)
    n = 1.0 - (2.0 / math.pi) * (np.arcsin(beta) + beta * np.sqrt(1.0 - beta ** 2))
    return np.where(a > g, n, 0.0)


def _branches(p, w, n):
    """(k*, Y_d) per unit deflection at engagement ``n``: the series track/decoupler written out."""
    z_i = -p["m_f"] * w ** 2 + 1j * w * p["c_f"]
    z_d = (-p["decoupler_mass"] * w ** 2 + 1j * w * p["decoupler_damping"]
           + (p["decoupler_stop_stiffness"] + 1j * w * p["decoupler_stop_damping"]) * n)
    z_e = z_i * z_d / (z_i + z_d)
    den = z_e + p["k_f"] + p["k_b"]
    k = p["k_r"] + 1j * w * p["c_r"] + p["k_f"] * (z_e + p["k_b"]) / den
    return k, p["k_f"] * z_e / den / z_d


def _generate(p, f, amp):
    """k*(f) at deflection amplitude ``amp``: the smallest decoupler amplitude ``a`` with ``a = amp |Y_d(a)|``."""
    w = 2 * np.pi * np.asarray(f, float)
    g = p["decoupler_gap"]
    free = amp * np.abs(_branches(p, w, 0.0)[1])
    a = free.copy()
    for j in np.nonzero(free > g)[0]:  # the decoupler reaches its stop: the first root above the gap
        grid = g * (1.0 + np.geomspace(1e-10, 1e4, 20000))
        h = amp * np.abs(_branches(p, w[j], _dead_zone(grid, g))[1]) - grid
        k = int(np.nonzero(np.sign(h[:-1]) != np.sign(h[1:]))[0][0])
        lo, hi = grid[k], grid[k + 1]
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if (amp * abs(_branches(p, w[j], _dead_zone(mid, g))[1]) - mid) * h[k] > 0:
                lo = mid
            else:
                hi = mid
            if hi - lo <= 1e-16 * g:
                break
        a[j] = 0.5 * (lo + hi)
    return _branches(p, w, _dead_zone(a, g))[0]


def _table(k, f=FREQ, source=""):
    return StiffnessTable(frequency_hz=tuple(f), storage_n_per_m=tuple(k.real),
                          damping_n_s_per_m=tuple(k.imag / (2 * np.pi * f)), source=source)


def _fit(amps, noise=0.0, seed=0):
    p = {**TRUE, **GIVEN}
    rng = np.random.default_rng(seed)
    tables = []
    for a in amps:
        k = _generate(p, FREQ, a)
        k = k * (1 + noise * (rng.standard_normal(k.shape) + 1j * rng.standard_normal(k.shape)))
        tables.append(_table(k))
    return fit_decoupled_mount(tables, amps, stop_stiffness=GIVEN["decoupler_stop_stiffness"],
                               stop_damping=GIVEN["decoupler_stop_damping"], k_b=GIVEN["k_b"])


def test_the_test_generator_is_the_model_without_a_decoupler_in_the_stop_limit():
    """The generator's closed form: with the decoupler locked (z_d -> inf) it is the hydraulic model's k*."""
    p = {**TRUE, **GIVEN, "decoupler_stop_stiffness": 1e30}
    w = 2 * np.pi * FREQ
    locked = _branches(p, w, 1.0)[0]
    plain = HydraulicMount(TRUE["k_r"], TRUE["c_r"], TRUE["m_f"], TRUE["c_f"], TRUE["k_f"], k_b=GIVEN["k_b"])
    assert np.allclose(locked, plain.complex_stiffness(FREQ), rtol=1e-12, atol=0)


@pytest.mark.parametrize("amps", [(AMPS[0], AMPS[2]), AMPS], ids=["two amplitudes", "three amplitudes"])
def test_noise_free_tables_give_back_the_generating_mount(amps):
    fit = _fit(amps)
    for name in DECOUPLER_FIT_PARAMS:
        assert getattr(fit.model, name) == pytest.approx(TRUE[name], rel=EXACT_RTOL), name
    for name, v in GIVEN.items():
        assert getattr(fit.model, name) == v  # given, not fitted
    assert fit.residual_rms < 1e-9 and len(fit.residuals) == len(amps)
    assert all(r.shape == FREQ.shape for r in fit.residuals)
    assert fit.not_determined == ()


def _linearized_std(amps):
    """The parameters' standard errors (relative) for noise NOISE, from a central-difference Jacobian of the
    test's own generator in the logarithms of the parameters: sqrt(diag(NOISE^2 (J^T J)^-1))."""
    p0 = {**TRUE, **GIVEN}
    cols = []
    for name in DECOUPLER_FIT_PARAMS:
        h = 1e-5
        up, dn = dict(p0), dict(p0)
        up[name] *= math.exp(h)
        dn[name] *= math.exp(-h)
        d = []
        for a in amps:
            k0 = _generate(p0, FREQ, a)
            d.append((_generate(up, FREQ, a) - _generate(dn, FREQ, a)) / (2 * h) / np.abs(k0))
        d = np.concatenate(d)
        cols.append(np.concatenate([d.real, d.imag]))
    jac = np.array(cols).T
    return np.sqrt(np.diag(np.linalg.inv(jac.T @ jac))) * NOISE


def test_noisy_tables_recover_the_mount_within_its_standard_errors():
    fit = _fit(AMPS, noise=NOISE, seed=7)
    std = _linearized_std(AMPS)
    for name, s in zip(DECOUPLER_FIT_PARAMS, std):
        err = math.log(getattr(fit.model, name) / TRUE[name])
        assert abs(err) < SIGMAS * s, (name, err, s)
        # the reported uncertainty: the same linearization with the noise estimated from the residual (24 rows of
        # 2 components less 8 parameters: the estimate of sigma is within ~20 %; a factor 1.6 either way)
        assert s / 1.6 < fit.relative_std[name] < 1.6 * s, (name, fit.relative_std[name], s)
    # the residual is the noise: RMS of |(1 + NOISE (e1 + i e2))| - 1 ~ NOISE sqrt(2) less what the fit absorbs
    assert 0.5 * NOISE < fit.residual_rms < 2 * NOISE


def test_one_amplitude_is_refused():
    t = _table(_generate({**TRUE, **GIVEN}, FREQ, AMPS[1]))
    for amps in ((AMPS[1],), (AMPS[1], AMPS[1])):
        with pytest.raises(OptionError, match="two or more different amplitudes"):
            fit_decoupled_mount([t] * len(amps), amps, stop_stiffness=4e6)


def _write(tmp_path, amps):
    paths = []
    for a in amps:
        path = tmp_path / f"t{a * 1e3:g}mm.csv"
        write_stiffness_table(_table(_generate({**TRUE, **GIVEN}, FREQ, a)), path)
        paths.append(f"{path}@{a * 1e3:g}mm")
    return paths


def test_cli_refuses_one_amplitude_and_bad_tables_in_one_line(tmp_path, capsys):
    one = _write(tmp_path, AMPS[1:2])
    both = _write(tmp_path, (AMPS[0], AMPS[2]))
    flags = ["--model", "hydraulic", "--decoupler", "--decoupler-stop-stiffness", "4e6"]
    cases = [
        (one + flags, "not identifiable from one amplitude"),
        (one + [one[0]] + flags, "not identifiable from one amplitude"),
        ([both[0], both[1].split("@")[0]] + flags, "needs the amplitude"),
        (both + ["--model", "hydraulic", "--decoupler"], "--decoupler-stop-stiffness"),
        (both + ["--model", "maxwell", "--decoupler", "--decoupler-stop-stiffness", "4e6"], "only the hydraulic"),
        (both + ["--model", "hydraulic"], "add --decoupler"),
        ([both[0].replace("@0.1mm", "@0.1")] + [both[1]] + flags, "not a positive length"),
        (both + flags[:-1] + ["-5"], "--decoupler-stop-stiffness"),
    ]
    for argv, text in cases:
        capsys.readouterr()
        assert main(["fit-mount", *argv]) == 2, argv
        err = capsys.readouterr().err.strip()
        assert text in err and "\n" not in err and "Traceback" not in err, (argv, err)


def test_the_bundled_tables_fit_their_example_json_validates_and_the_toml_reads_back():
    """The library fit of the example's two tables, reported both ways (the command's own --json run on them is
    in tests/test_json_schemas.py; one fit here keeps the test short)."""
    from engsim.io.stiffness_table import read_stiffness_table
    from engsim.report.dynamic_stiffness import decoupler_fit_to_dict, format_decoupler_fit
    from engsim.report.jsonout import to_json
    folder = example_path("v6-diesel-decoupler").parent
    tables = [read_stiffness_table(folder / f"mount1-compression-{a}.csv") for a in ("0.1mm", "1mm")]
    fit = fit_decoupled_mount(tables, (1e-4, 1e-3), stop_stiffness=5e6, stop_damping=500.0)
    doc = json.loads(to_json(decoupler_fit_to_dict(fit)))
    Draft202012Validator(json.loads(SCHEMA.read_text(encoding="utf-8"))).validate(doc)
    assert [a["amplitude_m"] for a in doc["amplitudes"]] == [1e-4, 1e-3]
    assert doc["rows"] == 40 and len(doc["residuals"]) == 40
    # the tables are the example's mount (assumed values) rounded as a data sheet (|k*| to 4 digits: 5e-5 relative,
    # the loss angle to 0.01 deg: 9e-5 rad): the residual is that rounding, and the parameters are the example's
    # within a few of their standard errors
    assert doc["residual_rms"] < 2e-4
    truth = dict(k_r=180000.0, c_r=100.0, m_f=60.0, c_f=3000.0, k_f=250000.0, decoupler_mass=0.5,
                 decoupler_damping=200.0, decoupler_gap=1e-4)
    for name, v in truth.items():
        assert abs(math.log(doc["model"][name] / v)) < SIGMAS * doc["relative_std"][name], name
    assert doc["given"] == {"k_b": 0.0, "decoupler_stop_stiffness": 5e6, "decoupler_stop_damping": 500.0}
    text = format_decoupler_fit(fit)
    assert "amplitude 0.1 mm" in text and "amplitude 1 mm" in text
    snippet = text.split("as TOML (SI file):\n", 1)[1]
    toml = tomllib.loads("\n".join(line.strip() for line in snippet.splitlines()))
    back = toml["mounts"]["dynamic"]["compression"]
    assert back.pop("model") == "hydraulic"
    assert HydraulicMount(**back) == fit.model  # the printed values read back exactly (repr of each double)
    assert set(back) == set(HydraulicMount.KEYS) - {"k_b"}  # k_b = 0 is the default, left out as the plain fit does


@pytest.mark.slow
def test_a_gap_no_table_reaches_is_reported_not_determined():
    """Both amplitudes leave the decoupler free at every row (its free motion stays below the gap): the tables hold
    no information on the gap, and the fit must say so rather than report a number."""
    p = {**TRUE, **GIVEN}
    w = 2 * np.pi * FREQ
    amps = (2e-5, 5e-5)
    assert max(amps) * np.abs(_branches(p, w, 0.0)[1]).max() < TRUE["decoupler_gap"]  # free everywhere
    fit = _fit(amps)
    assert "decoupler_gap" in fit.not_determined
    s = fit.relative_std["decoupler_gap"]
    assert s is None or s > 1.0

"""Frequency-dependent mounts (issue 12) in the design report (issue 15) and the guided run (issue 16):
no complex modes where the mounts have none, the effective natural frequencies instead."""

import html
import io
import json
import re
import subprocess
import sys

import numpy as np
import pytest

import engsim
from engsim import interactive
from engsim.analysis import dynamic_stiffness as ds


def _effective_hz_from_cli(example):
    """`engsim dynamic-stiffness --json` (its own command path) gives the effective frequencies to compare with."""
    r = subprocess.run([sys.executable, "-m", "engsim", "dynamic-stiffness", "--example", example, "--mount", "mount1",
                        "--json"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return np.array(json.loads(r.stdout)["effective_natural_frequencies"]["effective_hz"])


def _cells(page, table_id):
    m = re.search(rf'<table[^>]*id="?{table_id}"?[^>]*>(.*?)</table>', page, re.S)
    assert m, table_id
    rows = re.findall(r"<tr[^>]*>(.*?)</tr>", m.group(1), re.S)
    return [[html.unescape(re.sub(r"<[^>]+>", "", c)).strip() for c in re.findall(r"<t[dh][^>]*>(.*?)</t[dh]>", r, re.S)]
            for r in rows]


def test_report_shows_the_dynamic_axes_and_the_effective_frequencies(tmp_path):
    out = tmp_path / "hydro.html"
    r = subprocess.run([sys.executable, "-m", "engsim", "report", "--example", "v6-diesel-hydro-table", "-o", str(out),
                        "--no-picture"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    page = out.read_text()
    axes = _cells(page, "dynamic-axes")[1:]
    assert [(a[0], a[1]) for a in axes] == [("mount1.compression", "hydraulic"), ("mount2.compression", "table"),
                                             ("mount3.compression", "hydraulic")]
    # the hydraulic loss-angle peak, from the closed form at its printed precision (3 decimals)
    system = engsim.read_input(engsim.example_path("v6-diesel-hydro-table"))
    model = system.mounts[0].dynamic[0]
    f = np.linspace(1.0, 30.0, 290001)
    peak = f[np.argmax(np.angle(model.complex_stiffness(f)))]
    assert abs(float(axes[0][3]) - peak) <= 1.5e-3
    eff = _cells(page, "effective")[1:]
    np.testing.assert_allclose([float(row[2]) for row in eff], _effective_hz_from_cli("v6-diesel-hydro-table"),
                               atol=5e-4 + 1e-12)  # printed to 3 decimals
    # no damped columns: complex modes need frequency-independent mounts
    head = _cells(page, "frequencies")[0]
    assert not any("damped" in h for h in head)


def test_level_4_of_the_guided_run_gives_the_effective_frequencies(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = engsim.example_path("v6-diesel-hydro")
    out = io.StringIO()
    code = interactive.run(str(path), stdin=io.StringIO("N\n4\n1.4\nLD\nQU\n"), stdout=out)
    text = out.getvalue()
    assert code == 0
    assert "NO COMPLEX MODES" in text and "COMPLEX (DAMPED) MODES" not in text
    lines = text.splitlines()
    i = next(k for k, ln in enumerate(lines) if "REFERENCE HZ" in ln)
    got = np.array([[float(v) for v in ln.split()[1:]] for ln in lines[i + 1:i + 7]])
    eff = ds.effective_frequencies(engsim.read_input(path))
    np.testing.assert_allclose(got[:, 1], eff.effective_hz, atol=5e-4 + 1e-12)  # printed to 3 decimals
    np.testing.assert_allclose(got[:, 0], engsim.solve(engsim.read_input(path)).frequencies_hz, atol=5e-4 + 1e-12)


@pytest.mark.parametrize("example", ["v6-diesel", "v6-diesel-cradle"])
def test_frequency_independent_designs_keep_their_damped_modes(tmp_path, example):
    out = tmp_path / "r.html"
    r = subprocess.run([sys.executable, "-m", "engsim", "report", "--example", example, "-o", str(out), "--no-picture"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    page = out.read_text()
    assert any("damped" in h for h in _cells(page, "frequencies")[0])
    assert 'id="dynamic-axes"' not in page and "id=dynamic-axes" not in page


def test_fits_stay_inside_what_a_model_file_may_hold(tmp_path):
    """A hydraulic fit of plain rubber data (nearly flat loss angle) has no inertia-track resonance to find: the
    fluid mass runs toward zero.  The fit is bounded to the range an input file may hold (so it can be written
    and read back), the output stays finite, and a parameter that ends at a bound is named as not determined."""
    from engsim.io import limits
    from engsim.model.system import StiffnessTable
    assert ds.FIT_RANGE == (limits.MAGNITUDE_MIN, limits.MAGNITUDE_MAX)
    f = np.array([1, 2, 5, 10, 15, 20, 30, 50], float)
    rubber = StiffnessTable(frequency_hz=f, stiffness_n_per_m=150000 * (1 + 0.05 * np.log(f)), loss_angle_deg=[6.0] * 8)
    for start in (None, (1.5e5, 100.0, 1e-300, 1e3, 3e4)):  # the second starts the fluid mass below the range
        fit = ds.fit_mount(rubber, "hydraulic", x0=start)
        # k_b (the bellows) is not fitted (a k*(f) table does not determine it) and stays at its default 0
        values = [getattr(fit.model, p) for p in fit.model.PARAMS if p != "k_b"]
        assert all(limits.MAGNITUDE_MIN <= v <= limits.MAGNITUDE_MAX for v in values), values
        assert np.isfinite(fit.model.track_frequency_hz)
    fit = ds.fit_mount(rubber, "hydraulic", x0=(1.5e5, 100.0, 1e-300, 1e3, 3e4))
    from engsim.report.dynamic_stiffness import fit_to_dict, format_fit
    text, d = format_fit(fit), fit_to_dict(fit)
    assert d["at_bound"] == list(fit.at_bound) and " inf " not in text
    if fit.at_bound:
        assert "NOT DETERMINED" in text and "track frequency" not in text
    table = tmp_path / "rubber.csv"
    table.write_text("frequency_hz,stiffness_n_per_m,loss_angle_deg\n"
                     + "".join(f"{a},{b},{c}\n" for a, b, c in zip(f, rubber.stiffness_n_per_m, rubber.loss_angle_deg)))
    r = subprocess.run([sys.executable, "-m", "engsim", "fit-mount", str(table), "--model", "hydraulic", "--json"],
                       capture_output=True, text=True)
    assert r.returncode == 0 and "Infinity" not in r.stdout and "NaN" not in r.stdout, r.stderr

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

"""The HTML report's crank-train sections (engine excitation, Campbell diagram, mount forces by order) and the
Modes section's modal participation: their numbers against closed forms and computations made here; none of
the crank-train sections without a crank train."""

from __future__ import annotations

import html as htmllib
import re

import numpy as np
import pytest

import engsim
from engsim.analysis.orders import rpm_range
from engsim.examples import example_path
from engsim.io.crank_train import read_crank_train
from engsim.report.html import ReportOptions
from engsim.report.html.orders import campbell_html, excitation_html, order_forces_html
from engsim.report.html.page import SvgPlots
from engsim.workflows.inputs import read_input
from engsim.workflows.report import compute_results

#: The page keeps every number's repr in data-v: round-off only between the page and the computation.
PAGE_RTOL = 1e-12
#: The excitation's Fourier transform over 8192 samples a cycle resolves the analytic kernel to round-off;
#: the closed form's coefficient computed here by a 65536-point transform: 1e-9 relative is round-off's margin.
CLOSED_RTOL = 1e-9
#: A force ellipse's semi-major axis sampled at 7200 phases over a cycle: the sampled maximum lies within
#: 1 - cos(pi / 7200) ~ 1e-7 of the true one.
SAMPLED_RTOL = 2e-7


def _i4():
    path = example_path("i4-lanchester")
    system = read_input(path)
    return system, read_crank_train(path, system)


def _table(page: str, tid: str) -> list:
    """The body rows of the table with id ``tid``: a number cell as its data-v float, a text cell as text."""
    m = re.search(rf'<table id="{tid}"[^>]*>(.*?)</table>', page, re.S)
    assert m, f"no table {tid}"
    rows = []
    for tr in re.findall(r"<tr>(.*?)</tr>", m.group(1).split("</thead>", 1)[1], re.S):
        row = []
        for attrs, text in re.findall(r"<td([^>]*)>(.*?)</td>", tr, re.S):
            v = re.search(r'data-v="([^"]+)"', attrs)
            row.append(float(v.group(1)) if v else htmllib.unescape(re.sub(r"<[^>]+>", "", text)))
        rows.append(row)
    return rows


def _a2(lam: float) -> float:
    """The exact second-order coefficient of the piston acceleration a / (r w^2) (the textbook crank-slider
    series ``-(cos t + lambda cos 2t + ...)`` is its expansion), by a fine transform of the exact expression."""
    t = np.linspace(0, 2 * np.pi, 65536, endpoint=False)
    c = np.sqrt(1 - lam ** 2 * np.sin(t) ** 2)
    a = -(np.cos(t) + lam * (np.cos(2 * t) / c + lam ** 2 * np.sin(2 * t) ** 2 / (4 * c ** 3)))
    return abs(np.fft.rfft(a)[2] * 2 / t.size)


def test_excitation_table_shows_the_excitation_and_the_inline_fours_second_order():
    system, ct = _i4()
    rpm = 800.0
    exc = engsim.excitation(system, ct, rpm)
    page = excitation_html(exc)
    rows = _table(page, "excitation")
    assert [r[0] for r in rows] == [f"{ol.order:g}" for ol in exc.orders]
    k2 = [ol.order for ol in exc.orders].index(2.0)
    top = max(np.abs(ol.moment).max() for ol in exc.orders)
    # |My| of order 2 (column 1 + 3 forces + 3 phases + 1): the page's number is the excitation's
    assert rows[k2][8] == pytest.approx(abs(exc.orders[k2].moment[1]), rel=PAGE_RTOL)
    assert top > 0
    # the parts: the four cylinders' reciprocating second-order force, 4 m_rec r w^2 |A2| along the cylinders
    # (vertical here), against the closed form
    r = ct.stroke / 2
    w = 2 * np.pi * rpm / 60
    expected = 4 * ct.reciprocating_mass * r * w ** 2 * _a2(r / ct.con_rod)
    parts = {(row[0], row[1]): row[2:] for row in _table(page, "excitation-parts")}
    assert parts[("reciprocating", "2")][2] == pytest.approx(expected, rel=CLOSED_RTOL)
    # and no first-order reciprocating force of the flat crank (round-off shown as 0, or the row left out)
    assert ("reciprocating", "1") not in parts or max(parts[("reciprocating", "1")][:3]) == 0.0


def test_campbell_and_mount_force_tables_against_the_order_response():
    system, ct = _i4()
    resp = engsim.order_response(system, ct, rpm_range(600, 3000, 200), [1.0, 2.0, 4.0])
    plots = SvgPlots()
    try:
        campbell = campbell_html(resp, plots)
        forces = order_forces_html(resp, plots)
    finally:
        plots.close()
    assert "<svg" in campbell and "<svg" in forces
    crossings = _table(campbell, "campbell-crossings")
    assert len(crossings) == len(resp.crossings)
    for row, c in zip(crossings, resp.crossings):
        assert row[:4] == [c.mode, f"{c.order:g}", pytest.approx(c.rpm, rel=PAGE_RTOL),
                           pytest.approx(c.frequency_hz, rel=PAGE_RTOL)]
    rows = {row[0]: row for row in _table(forces, "order-mount-forces")}
    # the largest force over a cycle, max_t |Re(F exp(i phi))|, sampled here over the cycle
    phi = np.linspace(0, 2 * np.pi, 7200, endpoint=False)
    for i, name in enumerate(resp.mount_names):
        f = resp.mount_forces_global[:, 1, i, :]  # order 2
        sampled = np.linalg.norm(np.real(f[:, None, :] * np.exp(1j * phi)[None, :, None]), axis=2).max()
        assert rows[name][2] == pytest.approx(sampled, rel=SAMPLED_RTOL)


def test_results_with_a_crank_train_use_it():
    system, ct = _i4()
    options = ReportOptions(picture=False, n_frequencies=20, idle_rpm=800.0, orders_rpm=(600.0, 1200.0, 200.0),
                            orders=(2.0, 4.0))
    r = compute_results(system, options, crank_train=ct)
    assert r.idle.source == "crank_train" and r.idle.orders == (2.0, 4.0, 6.0)
    assert r.excitation.rpm == 800.0 and [ol.order for ol in r.excitation.orders] == [2.0, 4.0]
    np.testing.assert_array_equal(r.orders.rpm, [600.0, 800.0, 1000.0, 1200.0])
    assert r.participation is not None


def test_results_without_a_crank_train_have_none_of_its_sections():
    system = read_input(example_path("v6-diesel"))
    r = compute_results(system, ReportOptions(picture=False, n_frequencies=20, idle_rpm=750.0))
    assert r.excitation is None and r.orders is None
    assert r.idle.source == "cylinder_count"
    np.testing.assert_allclose(r.participation.share_percent.sum(axis=1), 100.0, rtol=1e-12)


def test_bad_orders_options_are_refused():
    from engsim.errors import OptionError
    with pytest.raises(OptionError, match="orders_rpm"):
        ReportOptions(orders_rpm=(600.0, 500.0, 10.0))
    with pytest.raises(OptionError, match="excitation_rpm"):
        ReportOptions(excitation_rpm=-1.0)


@pytest.mark.slow
def test_the_page_has_the_sections_with_a_crank_train_and_not_without(tmp_path, capsys):
    from engsim.cli import main
    out = tmp_path / "i4.html"
    assert main(["report", "--example", "i4-lanchester", "--no-picture", "--n", "20", "--idle-rpm", "800",
                 "--orders-rpm", "600:2000:200", "--orders", "1,2,4", "--excitation-rpm", "1500",
                 "-o", str(out)]) == 0
    page = out.read_text()
    for sid in ("excitation", "campbell", "order-forces", "modes", "idle"):
        assert f'id="{sid}"' in page or f"id={sid}" in page, sid
    assert "modal-participation" in page and "the crank train&#x27;s whole load" in page
    system, ct = _i4()
    exc = engsim.excitation(system, ct, 1500.0, [1.0, 2.0, 4.0])
    rows = _table(page, "excitation")
    assert rows[1][0] == "2" and rows[1][8] == pytest.approx(abs(exc.orders[1].moment[1]), rel=PAGE_RTOL)
    plain = tmp_path / "v6.html"
    assert main(["report", "--example", "v6-diesel", "--no-picture", "--n", "20", "-o", str(plain)]) == 0
    page = plain.read_text()
    assert "modal-participation" in page
    for tid in ("excitation", "campbell-crossings", "order-mount-forces"):
        assert f'id="{tid}"' not in page
    capsys.readouterr()

"""Frequency-dependent and hydraulic mounts (issue 12), the analytic side.

Expected values come from the closed forms at their limits (written out here, not taken from the code),
from a second, independent formulation of the same physics (the enlarged system's own complex modes
against the direct solve with the fluid mass condensed out; a constant table against the structural
damping path of issue 5), from models that generated the fitted tables, and from the pinned file rules.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
import scipy.linalg

from engsim.analysis import dynamic_stiffness as ds
from engsim.analysis import frf, linear
from engsim.cli import main
from engsim.errors import InputError, ModelError, OptionError
from engsim.examples import example_path
from engsim.io import read_input
from engsim.io.stiffness_table import format_stiffness_table, parse_stiffness_table, read_stiffness_table
from engsim.io.toml_input import format_toml, parse_toml
from engsim.model.system import HydraulicMount, MaxwellMount, Mount, StiffnessTable

#: The issue's hydraulic example (SI).
ISSUE_HYDRO = dict(k_r=200e3, c_r=100.0, m_f=60.0, c_f=2600.0, k_f=440e3)
#: Agreement of two exact formulations of one linear model (direct solve vs enlarged-system modes): the
#: issue pins 1e-9; both are round-off (~1e-14) apart here.
AGREE = 1e-9
#: Parameter recovery of the fit (pinned by the issue).
FIT_RTOL = 1e-6


@pytest.fixture(scope="module")
def v6():
    return read_input(example_path("v6-diesel"))


@pytest.fixture(scope="module")
def hydro():
    return read_input(example_path("v6-diesel-hydro-table"))


def _lumped(system):
    """The V-6 with a hydraulic compression on mount1 and a Maxwell lateral on mount2 (no tables)."""
    ms = list(system.mounts)
    ms[0] = dataclasses.replace(ms[0], viscous=(0.0,) + ms[0].viscous[1:], structural=(0.0,) + ms[0].structural[1:],
                                dynamic=(HydraulicMount(**ISSUE_HYDRO), None, None))
    v, s = list(ms[1].viscous), list(ms[1].structural)
    v[1] = s[1] = 0.0
    ms[1] = dataclasses.replace(ms[1], viscous=tuple(v), structural=tuple(s),
                                dynamic=(None, MaxwellMount(k0=100e3, k1=40e3, c1=300.0), None))
    return dataclasses.replace(system, mounts=tuple(ms))


# ---- closed forms at their limits ------------------------------------------------------------------------

def test_hydraulic_static_stiffness_is_k_r():
    h = HydraulicMount(**ISSUE_HYDRO)
    assert h.complex_stiffness(0.0) == pytest.approx(200e3, rel=0, abs=0)
    assert h.base_stiffness(0.0) == pytest.approx(200e3, rel=0, abs=0)
    # slightly above 0: k' -> k_r, k'' ~ w (c_r + c_f k_f^2/k_f^2) = w (c_r + c_f) (first order in w)
    f = 1e-4
    w = 2 * math.pi * f
    k = complex(h.complex_stiffness(f))
    assert k.imag == pytest.approx(w * (100.0 + 2600.0), rel=1e-6)
    assert k.real == pytest.approx(200e3, rel=1e-8)


def test_locked_track_gives_k_r_plus_k_f():
    # c_f -> inf: the fluid cannot move, k_f acts in parallel: k_r + k_f + i w c_r.  The error is about
    # k_f^2 / (w c_f) (the next term of the expansion in 1 / c_f): ~3e-3 N/m at c_f = 1e12, 10 Hz.
    p = dict(ISSUE_HYDRO, c_f=1e12)
    h = HydraulicMount(**p)
    for f in (1.0, 10.0, 40.0):
        w = 2 * math.pi * f
        expect = 200e3 + 440e3 + 1j * w * 100.0
        assert abs(complex(h.complex_stiffness(f)) - expect) < 10 * 440e3 ** 2 / (w * 1e12) + 1e-9 * abs(expect)


def test_zero_track_damping_pole_at_sqrt_kf_over_mf_with_the_notch_below():
    p = dict(ISSUE_HYDRO, c_f=0.0, c_r=0.0)
    h = HydraulicMount(**p)
    f_pole = math.sqrt(440e3 / 60.0) / (2 * math.pi)
    assert h.track_frequency_hz == pytest.approx(f_pole, rel=1e-15)
    # the magnitude grows without bound at the pole, with a sign change of k' across it
    below, above = (complex(h.complex_stiffness(f_pole * (1 + s * 1e-7))) for s in (-1, 1))
    assert abs(below) > 1e12 and abs(above) > 1e12
    assert below.real < 0 < above.real  # k' falls through the notch to -inf, returns from +inf
    # the notch: k' = 0 where k_r (k_f - m w^2) = k_f m w^2, i.e. w^2 = k_r k_f / (m (k_r + k_f)), below the pole
    w_n = math.sqrt(200e3 * 440e3 / (60.0 * (200e3 + 440e3)))
    f_notch = w_n / (2 * math.pi)
    assert f_notch < f_pole
    assert abs(complex(h.complex_stiffness(f_notch))) < 1e-9 * 200e3
    # and it is the minimum of |k*| below the pole (dense scan)
    f = np.linspace(0.01, f_pole * 0.999, 200001)
    assert f[np.argmin(np.abs(h.complex_stiffness(f)))] == pytest.approx(f_notch, abs=2 * (f[1] - f[0]))


def test_base_force_differs_by_the_fluid_mass_inertia():
    # carried - base = m_f * (fluid acceleration) per unit deflection = -m_f w^2 Y/U with Y/U = k_f / D
    h = HydraulicMount(**ISSUE_HYDRO)
    f = np.linspace(0.1, 60, 50)
    w = 2 * np.pi * f
    y_over_u = 440e3 / (440e3 - 60.0 * w ** 2 + 1j * w * 2600.0)
    np.testing.assert_allclose(h.complex_stiffness(f) - h.base_stiffness(f), -60.0 * w ** 2 * y_over_u, rtol=1e-12)


def test_maxwell_limits_and_loss_peak():
    m = MaxwellMount(k0=150e3, k1=60e3, c1=400.0)
    assert complex(m.complex_stiffness(0.0)) == 150e3
    assert abs(complex(m.complex_stiffness(1e9)) - 210e3) < 210e3 * 1e-8  # ~ k1^2 / (w c1) off
    # tan delta = k1 x / (k0 + (k0 + k1) x^2) with x = w c1 / k1: largest at x^2 = k0 / (k0 + k1), i.e.
    # w = (k1 / c1) / sqrt(1 + k1 / k0)
    f_pk = 60e3 / 400.0 / math.sqrt(1 + 60e3 / 150e3) / (2 * math.pi)
    assert ds.loss_peak_hz(m, 0.1, 200.0) == pytest.approx(f_pk, rel=1e-6)


@pytest.mark.parametrize("seed", range(5))
def test_property_hydraulic_without_fluid_mass_is_maxwell_plus_dashpot(seed):
    # m_f -> 0: carried side -> k_f -> c_f -> base is a Maxwell arm: k_r + i w c_r + k_f i w c_f / (k_f + i w c_f)
    rng = np.random.default_rng(seed)
    k_r, k_f = rng.uniform(5e4, 5e5, 2)
    c_r, c_f = rng.uniform(10, 5000, 2)
    f = rng.uniform(0.1, 100, 20)
    h = HydraulicMount(k_r=k_r, c_r=c_r, m_f=1e-12, c_f=c_f, k_f=k_f)
    mx = MaxwellMount(k0=k_r, k1=k_f, c1=c_f)
    np.testing.assert_allclose(h.complex_stiffness(f), mx.complex_stiffness(f) + 2j * np.pi * f * c_r, rtol=1e-9)
    # passive: the loss angle lies in 0..90 deg when k' > 0, and k'' >= 0 at every frequency
    assert np.all(mx.complex_stiffness(f).imag >= 0)
    assert np.all(HydraulicMount(k_r=k_r, c_r=c_r, m_f=rng.uniform(1, 100), c_f=c_f, k_f=k_f)
                  .complex_stiffness(f).imag >= 0)


# ---- tables -----------------------------------------------------------------------------------------------

def test_interpolation_pinned_linear_in_frequency_constant_beyond_the_ends():
    t = StiffnessTable([2.0, 10.0, 30.0], [100e3, 180e3, 140e3], [4.0, 12.0, 8.0])
    # at the rows: the rows
    np.testing.assert_array_equal(t.magnitude([2.0, 10.0, 30.0]), [100e3, 180e3, 140e3])
    # between: linear in f, for |k*| and for delta separately (not for k' or k'')
    assert t.magnitude(4.0) == pytest.approx(100e3 + (4 - 2) / 8 * 80e3, rel=1e-15)
    assert t.loss_angle(20.0) == pytest.approx(12.0 - 0.5 * 4.0, rel=1e-15)
    # beyond: constant
    assert t.magnitude(0.0) == 100e3 and t.magnitude(1e5) == 140e3
    assert t.loss_angle(0.5) == 4.0 and t.loss_angle(99.0) == 8.0
    k = complex(t.complex_stiffness(20.0))
    assert k == pytest.approx(160e3 * complex(math.cos(math.radians(10)), math.sin(math.radians(10))), rel=1e-15)
    # k* = k' (1 + i tan delta)
    assert k.imag / k.real == pytest.approx(math.tan(math.radians(10.0)), rel=1e-13)


def test_constant_table_matches_the_structural_damping_path(v6):
    # a table with |k*| and delta constant is the frequency-independent k (1 + i eta), eta = d / (pi k):
    # the issue-5 path with that structural damping and no viscous on the axis gives the same response
    m = v6.mounts[2]
    k, d = m.rates[0], m.structural[0]
    ref_mount = dataclasses.replace(m, viscous=(0.0,) + m.viscous[1:])
    ref = dataclasses.replace(v6, mounts=v6.mounts[:2] + (ref_mount,) + v6.mounts[3:])
    kc = complex(k, d / math.pi)
    table = StiffnessTable([1.0, 100.0], [abs(kc)] * 2, [math.degrees(math.atan2(kc.imag, kc.real))] * 2)
    dyn_mount = dataclasses.replace(ref_mount, structural=(0.0,) + m.structural[1:], dynamic=(table, None, None))
    dyn = dataclasses.replace(v6, mounts=v6.mounts[:2] + (dyn_mount,) + v6.mounts[3:])
    f = np.linspace(0.5, 40, 80)
    exc = frf.parse_excitation("force:z@mount3", v6)
    a = frf.frequency_response(ref, exc, f)
    b = frf.frequency_response(dyn, exc, f)
    assert np.abs(b.cg - a.cg).max() < 1e-12 * np.abs(a.cg).max()
    assert np.abs(b.mount_forces - a.mount_forces).max() < 1e-12 * np.abs(a.mount_forces).max()


def test_frf_of_a_frequency_independent_model_unchanged_bit_for_bit(v6):
    # the dispatch leaves systems without dynamic models on the issue-5 code, exactly
    f = np.linspace(1, 50, 60)
    exc = frf.parse_excitation("torque:crank", v6)
    r = frf.frequency_response(v6, exc, f)
    m, c, k, d = linear.damped_matrices(v6, "both")
    x = frf._direct(m, c, k, d, exc.on(v6), 2 * np.pi * f)
    u = np.einsum("nia,fa->fni", linear.mount_transform(v6), x)
    forces = np.einsum("fnij,fnj->fni", frf._mount_dynamic_stiffness(v6, 2 * np.pi * f, "both"), u)
    assert np.array_equal(r.cg, x) and np.array_equal(r.mount_forces, forces)
    rm = frf.frequency_response(v6, exc, f, method="modal")
    assert np.array_equal(rm.cg, frf._modal(m, c, k, d, exc.on(v6), 2 * np.pi * f))


# ---- the enlarged system ----------------------------------------------------------------------------------

@pytest.mark.parametrize("damping", ["both", "viscous", "none"])
def test_direct_solve_equals_enlarged_system_complex_modes(v6, damping):
    s = _lumped(v6)
    f = np.linspace(0.3, 60, 240)
    load = frf.parse_excitation("force:z@mount1", s).on(s)
    x_d, f_d = ds.direct_response(s, load, f, damping)
    x_m, q_m, f_m = ds.enlarged_response(s, load, f, damping, method="modal")
    assert np.abs(x_m - x_d).max() <= AGREE * np.abs(x_d).max()
    assert np.abs(f_m - f_d).max() <= AGREE * np.abs(f_d).max()
    # the carried side's force along mount1's axis (k* u) minus the base's = the fluid mass's inertia
    a = s.mounts[0].rotation[:, 0]
    u = np.einsum("ia,fa->fi", linear.mount_transform(s)[0], x_m) @ a
    carried = s.mounts[0].dynamic[0].complex_stiffness(f) * u
    base = f_m[:, 0] @ a
    inertia = 60.0 * -(2 * np.pi * f) ** 2 * q_m[:, 0]  # ground base: q is the fluid's absolute motion
    assert np.abs(carried - base - inertia).max() <= AGREE * np.abs(carried).max()


def test_two_port_on_a_body_base_equals_the_enlarged_system():
    # a hydraulic mount between the cradle and the engine: the fluid mass moves with both bodies
    cradle = read_input(example_path("v6-diesel-cradle"))
    j = next(i for i, m in enumerate(cradle.mounts) if m.base != "ground")
    m = cradle.mounts[j]
    mm = dataclasses.replace(m, viscous=(0.0,) + m.viscous[1:], structural=(0.0,) + m.structural[1:],
                             dynamic=(HydraulicMount(**ISSUE_HYDRO), None, None))
    s = dataclasses.replace(cradle, mounts=cradle.mounts[:j] + (mm,) + cradle.mounts[j + 1:])
    f = np.linspace(0.5, 80, 160)
    load = frf.parse_excitation("force:z", s).on(s)
    x_d, f_d = ds.direct_response(s, load, f)
    x_e, _, f_e = ds.enlarged_response(s, load, f, method="direct")
    x_m, _, f_m = ds.enlarged_response(s, load, f, method="modal")
    for x, fo in ((x_e, f_e), (x_m, f_m)):
        assert np.abs(x - x_d).max() <= AGREE * np.abs(x_d).max()
        assert np.abs(fo - f_d).max() <= AGREE * np.abs(f_d).max()


def test_enlarged_modes_and_state_space(v6):
    s = _lumped(v6)
    es = ds.enlarged_system(s, "viscous")
    assert es.n_dof == 6 + 2 and es.labels[6:] == ("mount1.compression.fluid", "mount2.lateral.node")
    assert es.mass[6, 6] == 60.0 and es.massless.tolist() == [False] * 7 + [True]
    for mat in (es.mass, es.damping, es.stiffness):
        assert np.abs(mat - mat.T).max() <= 1e-14 * np.abs(mat).max()  # the assembly's round-off
    e, a, b, _ = ds.state_space(es)
    assert e.shape == (2 * 7 + 1,) * 2 and np.linalg.matrix_rank(e) == e.shape[0]
    em = ds.enlarged_modes(s, "viscous")
    # 7 oscillatory (6 body + fluid) and one first-order root of the Maxwell node; the eigenvalues are those
    # of the descriptor pencil, computed here independently of the code's scaling
    lam = scipy.linalg.eigvals(a, e)
    assert len(em.eigenvalues) == 7 and len(em.relaxation_rates) == 1
    for v in em.eigenvalues:
        assert np.min(np.abs(lam - v)) < 1e-9 * abs(v)
    real = lam[np.abs(lam.imag) < 1e-9 * np.abs(lam)]
    assert em.relaxation_rates[0] == pytest.approx(-real[0].real, rel=1e-9)


def test_tables_have_no_time_domain_form_and_modal_is_refused(hydro):
    with pytest.raises(ModelError, match="not a time-domain model"):
        ds.enlarged_system(hydro)
    exc = frf.parse_excitation("torque:crank", hydro)
    with pytest.raises(OptionError, match="frequency-independent"):
        frf.frequency_response(hydro, exc, [5.0, 10.0], method="modal")
    fitted, fits = ds.fit_tables(hydro, "maxwell")
    assert set(fits) == {"mount2.compression"} and not any(
        isinstance(a.model, StiffnessTable) for a in ds.dynamic_axes(fitted))
    assert len(ds.enlarged_modes(fitted).eigenvalues) == 8  # 6 + two fluid masses


def test_modal_refusal_on_the_cli_is_one_line_exit_2(capsys):
    assert main(["frf", "--example", "v6-diesel-hydro-table", "--method", "modal"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "frequency-independent" in err and "direct" in err


# ---- effective natural frequencies --------------------------------------------------------------------------

def test_effective_frequencies_are_fixed_points(hydro):
    eff = ds.effective_frequencies(hydro)
    assert eff.converged.all()
    m = linear.mass_matrix(hydro)
    k0 = linear.stiffness_matrix(ds._zeroed(hydro))
    axes = ds.dynamic_axes(hydro)
    for j, f in enumerate(eff.effective_hz):
        # independently: K with each modelled axis's k'(f) on its deflection has f as a natural frequency
        k = k0.copy()
        for ax in axes:
            mt = hydro.mounts[ax.mount]
            g = mt.rotation[:, ax.axis] @ linear.mount_transform(hydro)[ax.mount]
            k += float(ax.model.complex_stiffness(f).real) * np.outer(g, g)
        fn = np.sqrt(scipy.linalg.eigh(k, m, eigvals_only=True)) / (2 * np.pi)
        assert np.min(np.abs(fn - f)) < 1e-8 * f
    np.testing.assert_allclose(eff.reference_hz, linear.modes(m, linear.stiffness_matrix(hydro)).frequencies_hz)


def test_effective_equals_reference_for_a_flat_table_at_the_rate(v6):
    m = v6.mounts[0]
    t = StiffnessTable([1.0, 50.0], [m.rates[0]] * 2, [0.0, 0.0])
    mm = dataclasses.replace(m, viscous=(0.0,) + m.viscous[1:], structural=(0.0,) + m.structural[1:],
                             dynamic=(t, None, None))
    s = dataclasses.replace(v6, mounts=(mm,) + v6.mounts[1:])
    eff = ds.effective_frequencies(s)
    np.testing.assert_allclose(eff.effective_hz, eff.reference_hz, rtol=1e-12)


# ---- fit-mount ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("model", [MaxwellMount(k0=150e3, k1=60e3, c1=400.0), HydraulicMount(**ISSUE_HYDRO),
                                   HydraulicMount(k_r=180e3, c_r=100.0, m_f=60.0, c_f=3000.0, k_f=250e3)])
def test_fit_recovers_the_generating_model(tmp_path, model, capsys):
    f = np.geomspace(0.5, 60, 40)
    k = model.complex_stiffness(f)
    t = StiffnessTable(f, np.abs(k), np.degrees(np.angle(k)))
    p = tmp_path / "t.csv"
    p.write_text(format_stiffness_table(t))
    fit = ds.fit_mount(read_stiffness_table(p), model.kind)
    np.testing.assert_allclose(fit.model.params, model.params, rtol=FIT_RTOL)
    assert fit.residual_rms < 1e-9
    assert main(["fit-mount", str(p), "--model", model.kind, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose([out["model"][k_] for k_ in model.PARAMS], model.params, rtol=FIT_RTOL)
    assert out["residual_rms"] < 1e-9


def test_fit_of_the_example_table_reports_its_residual(capsys):
    p = example_path("v6-diesel-hydro-table").parent / "mount2-compression.csv"
    assert main(["fit-mount", str(p), "--model", "maxwell"]) == 0
    text = capsys.readouterr().out
    assert "residual" in text and "[mounts.dynamic.compression]" in text


# ---- input ---------------------------------------------------------------------------------------------------

def test_example_reads_and_round_trips(hydro):
    assert [a.label for a in ds.dynamic_axes(hydro)] == ["mount1.compression", "mount2.compression",
                                                        "mount3.compression"]
    assert hydro.mounts[0].rates == read_input(example_path("v6-diesel")).mounts[0].rates
    for units in ("SI", "mm"):
        assert parse_toml(format_toml(hydro, units=units)) == hydro
    # the loss-angle peak of the front mounts sits on the bounce mode (mode 3, Z), within 1 %
    peak = ds.loss_peak_hz(hydro.mounts[0].dynamic[0], 0.5, 50)
    assert peak == pytest.approx(linear.modes(linear.mass_matrix(hydro),
                                              linear.stiffness_matrix(hydro)).frequencies_hz[2], rel=0.01)


def test_dynamic_stiffness_command(tmp_path, capsys):
    png, csv = tmp_path / "k.png", tmp_path / "k.csv"
    assert main(["dynamic-stiffness", "--example", "v6-diesel-hydro-table", "--mount", "mount1", "-o", str(png),
                 "--csv", str(csv), "--json"]) == 0
    out = capsys.readouterr().out
    d = json.loads(out)
    assert "NaN" not in out and "Infinity" not in out
    assert d["mount_axis"] == "mount1.compression" and d["model"]["kind"] == "hydraulic"
    assert d["loss_peak_hz"] == pytest.approx(7.4989, abs=1e-3)
    assert len(d["effective_natural_frequencies"]["effective_hz"]) == 6
    assert png.stat().st_size > 1000 and csv.read_text().startswith("frequency_hz,")
    assert main(["dynamic-stiffness", "--example", "v6-diesel-hydro-table", "--mount", "mount2", "--axis", "compression"]) == 0
    assert "table of 8 rows" in capsys.readouterr().out
    assert main(["dynamic-stiffness", "--example", "v6-diesel-hydro-table", "--mount", "mount4"]) == 2
    assert "no axis of this mount" in capsys.readouterr().err


def test_frf_and_idle_shake_on_the_example(hydro, capsys):
    assert main(["frf", "--example", "v6-diesel-hydro-table", "--json", "--idle-rpm", "700"]) == 0
    out = capsys.readouterr().out
    d = json.loads(out)
    assert "NaN" not in out and set(d["dynamic_mounts"]["axes"]) == {"mount1.compression", "mount2.compression",
                                                                   "mount3.compression"}


_CSV = "frequency_hz,stiffness_n_per_m,loss_angle_deg\n1,100000,5\n10,150000,12\n30,180000,8\n"


@pytest.mark.parametrize("text, where", [
    (_CSV.replace("10,150000", "1,150000"), "row 2, column frequency_hz"),
    (_CSV.replace("10,150000", "0.5,150000"), "row 2, column frequency_hz"),
    (_CSV.replace("150000", "-150000"), "row 2, column stiffness_n_per_m"),
    (_CSV.replace(",12\n", ",91\n"), "row 2, column loss_angle_deg"),
    (_CSV.replace(",8\n", ",-1\n"), "row 3, column loss_angle_deg"),
    ("frequency_hz,stiffness_n_per_m,loss_angle_deg\n1,100000,5\n", "row 2"),
    (_CSV.replace("150000", "nan"), "row 2, column stiffness_n_per_m"),
    (_CSV.replace(",12\n", ",inf\n"), "row 2, column loss_angle_deg"),
    (_CSV.replace("180000", "1e999"), "row 3, column stiffness_n_per_m"),
    (_CSV.replace("180000", "abc"), "row 3, column stiffness_n_per_m"),
    (_CSV.replace("30,180000,8", "30,180000"), "row 3"),
    (_CSV.replace("loss_angle_deg", "loss"), "header"),
])
def test_bad_tables_exit_2_one_line_naming_file_row_column(tmp_path, capsys, text, where):
    (tmp_path / "t.csv").write_text(text)
    assert main(["fit-mount", str(tmp_path / "t.csv"), "--model", "maxwell"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "t.csv:" in err and where in err and "Traceback" not in err
    # the same table through a TOML file names the CSV too
    toml = format_toml(read_input(example_path("v6-diesel-hydro-table")))
    toml = toml.replace("[mounts.dynamic.compression]  # read from", '[mounts.dynamic.compression]\ntable = "t.csv"\n#')
    start = toml.index('table = "t.csv"')
    stop = toml.index("\n\n", start)
    toml = toml[:start] + 'table = "t.csv"' + toml[stop:]
    (tmp_path / "in.toml").write_text(toml)
    assert main(["frf", str(tmp_path / "in.toml")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "t.csv:" in err and where in err


def _toml_with(tmp_path, block, viscous="[0.0, 100.0, 150.0]", structural="[0.0, 25000.0, 27000.0]"):
    v6 = format_toml(read_input(example_path("v6-diesel")))
    first = v6.index("[[mounts]]")
    second = v6.index("[[mounts]]", first + 1)
    mount = v6[first:second].rstrip("\n")
    mount = mount.replace("viscous = [45.0, 100.0, 150.0]", f"viscous = {viscous}")
    mount = mount.replace("structural = [26000.0, 25000.0, 27000.0]", f"structural = {structural}")
    text = v6[:first] + mount + "\n" + block + "\n\n" + v6[second:]
    (tmp_path / "t.csv").write_text(_CSV)
    p = tmp_path / "in.toml"
    p.write_text(text)
    return p


_HYD = '[mounts.dynamic.compression]\nmodel = "hydraulic"\nk_r = 2e5\nc_r = 100\nm_f = 60\nc_f = 2600\nk_f = 4.4e5'


@pytest.mark.parametrize("block, kw, needle", [
    ('[mounts.dynamic.compression]\ntable = "t.csv"', {"viscous": "[45.0, 100.0, 150.0]"}, "viscous"),
    (_HYD, {"structural": "[26000.0, 25000.0, 27000.0]"}, "structural"),
    (_HYD.replace('"hydraulic"', '"voigt"'), {}, "unknown model"),
    (_HYD.replace("m_f = 60\n", ""), {}, "missing key 'm_f'"),
    (_HYD.replace("k_f = 4.4e5", "k_f = -4.4e5"), {}, "k_f"),
    (_HYD.replace("m_f = 60", "m_f = 0"), {}, "m_f"),
    (_HYD + "\nk0 = 5", {}, "unknown key 'k0'"),
    (_HYD + '\ntable = "t.csv"', {}, "exactly one of"),
    ('[mounts.dynamic.compression]\ntable = "missing.csv"', {}, "missing.csv"),
    ('[mounts.dynamic.sideways]\ntable = "t.csv"', {}, "unknown axis"),
    ('[mounts.dynamic.compression]\nmodel = "maxwell"\nk0 = 1e5\nk1 = 4e4\nc1 = true', {}, "boolean"),
    ('[mounts.dynamic.compression]\nfrequency_hz = [1, 2]\nstiffness_n_per_m = [1e5, 1e5]\nloss_angle_deg = [5, 95]',
     {}, "loss_angle_deg[1]"),
])
def test_bad_dynamic_input_exit_2_one_line(tmp_path, capsys, block, kw, needle):
    p = _toml_with(tmp_path, block, **kw)
    assert main(["frf", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err and needle in err
    assert ("in.toml:" in err) or ("missing.csv" in err)


def test_model_parameters_are_in_the_files_units():
    # an mm file gives k in N/mm and c in N*s/mm, m_f in kg: the writer's mm text reads back to SI
    hydro = read_input(example_path("v6-diesel-hydro-table"))
    mm = format_toml(hydro, units="mm")
    assert "k_r = 180.0  # N/mm" in mm and "c_f = 3.0  # N*s/mm" in mm and "m_f = 60.0  # kg" in mm
    assert parse_toml(mm).mounts[0].dynamic[0] == HydraulicMount(180e3, 100.0, 60.0, 3000.0, 250e3)


def test_model_validation():
    with pytest.raises(ModelError):
        HydraulicMount(k_r=0.0, c_r=1, m_f=1, c_f=1, k_f=1)
    with pytest.raises(ModelError):
        MaxwellMount(k0=1, k1=1, c1=float("nan"))
    with pytest.raises(ModelError, match="strictly increasing"):
        StiffnessTable([1, 1], [1, 1], [1, 1])
    with pytest.raises(ModelError, match="viscous"):
        Mount(position=(0, 0, 0), rates=(1, 1, 1), viscous=(1, 0, 0), dynamic=(MaxwellMount(1, 1, 1), None, None))
    with pytest.raises(InputError, match="row 1, column frequency_hz"):
        parse_stiffness_table("frequency_hz,stiffness_n_per_m,loss_angle_deg\n-1,1,1\n2,1,1\n")

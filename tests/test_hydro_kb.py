"""The complete lumped hydraulic mount: the bellows stiffness ``k_b`` from the fluid mass to the base, beside ``c_f``.

Expected values come from the equations of motion solved here (the fluid mass's one equation, harmonically), from
the closed forms at their limits written out here, from today's model without ``k_b`` (its formula written out),
from a second formulation of the same physics (the enlarged system against the condensed two-port), and from
MuJoCo's own linearization and sine dwell — never from the code under test's own closed form.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from engsim.analysis import dynamic_stiffness as ds
from engsim.analysis import frf
from engsim.cli import main
from engsim.examples import example_path
from engsim.io import read_input
from engsim.io.toml_input import format_toml, parse_toml
from engsim.model.system import HydraulicMount, StiffnessTable

#: A hydromount with a bellows (SI): the bundled example's front mounts plus k_b.
BELLOWS = dict(k_r=180e3, c_r=100.0, m_f=60.0, c_f=3000.0, k_f=250e3, k_b=120e3)
#: Two evaluations of one rational function in double precision (a handful of operations): round-off, ~1e-15;
#: 1e-12 leaves room for the cancellation near the notch.
ROUND = 1e-12
#: Two exact formulations of one linear model (direct solve vs the enlarged system): as the issue-12 tests (1e-9).
AGREE = 1e-9
#: MuJoCo's linearized enlarged matrices against the analytic ones: central differences with eps = 1e-6 on the
#: tendons leave ~1e-8 (the tolerance of the existing hydro linearization test).
LINEAR_RTOL = 1e-6
F = np.geomspace(0.2, 200.0, 400)


def _solve(p, f):
    """(carried, base) complex N/m from the fluid mass's equation solved here: carried side displaced by 1, base
    at rest; ``m_f y'' = k_f (1 - y) - c_f y' - k_b y``; carried force ``k_r + i w c_r + k_f (1 - y)``, base force
    ``k_r + i w c_r + (k_b + i w c_f) y``."""
    out_c, out_b = [], []
    for w in 2 * np.pi * np.atleast_1d(f):
        a = np.array([[p["k_f"] + p["k_b"] - p["m_f"] * w ** 2 + 1j * w * p["c_f"]]])
        y = np.linalg.solve(a, np.array([p["k_f"]], complex))[0]
        rubber = p["k_r"] + 1j * w * p["c_r"]
        out_c.append(rubber + p["k_f"] * (1 - y))
        out_b.append(rubber + (p["k_b"] + 1j * w * p["c_f"]) * y)
    return np.array(out_c), np.array(out_b)


def _rel(a, b):
    return float(np.max(np.abs(a - b) / np.abs(b)))


def test_carried_and_base_stiffness_solve_the_equations_of_motion():
    carried, base = _solve(BELLOWS, F)
    m = HydraulicMount(**BELLOWS)
    assert _rel(m.complex_stiffness(F), carried) <= ROUND
    assert _rel(m.base_stiffness(F), base) <= ROUND
    # the two sides differ by the fluid mass's inertia, - m_f w^2 y (y from the base force: (k_b + i w c_f) y)
    w = 2 * np.pi * F
    y = (base - (BELLOWS["k_r"] + 1j * w * BELLOWS["c_r"])) / (BELLOWS["k_b"] + 1j * w * BELLOWS["c_f"])
    assert _rel(m.complex_stiffness(F) - m.base_stiffness(F), -BELLOWS["m_f"] * w ** 2 * y) <= 1e-9


def test_k_b_zero_is_todays_model_exactly():
    p = {k: v for k, v in BELLOWS.items() if k != "k_b"}
    m0, m = HydraulicMount(**p), HydraulicMount(**p, k_b=0.0)
    assert m0 == m and m0.k_b == 0.0
    w = 2 * np.pi * F
    d = p["k_f"] - p["m_f"] * w ** 2 + 1j * w * p["c_f"]  # today's formulas, written out
    carried = p["k_r"] + 1j * w * p["c_r"] + p["k_f"] * (1j * w * p["c_f"] - p["m_f"] * w ** 2) / d
    base = p["k_r"] + 1j * w * p["c_r"] + 1j * w * p["c_f"] * p["k_f"] / d
    # the same operations up to the order of two exact additions of 0: equal to the last bit or one ulp
    assert np.max(np.abs(m.complex_stiffness(F) - carried) / np.abs(carried)) <= 4e-16
    assert np.max(np.abs(m.base_stiffness(F) - base) / np.abs(base)) <= 4e-16
    assert m.static_stiffness() == p["k_r"]
    assert m.track_frequency_hz == math.sqrt(p["k_f"] / p["m_f"]) / (2 * math.pi)


def test_static_stiffness_is_k_r_plus_k_f_k_b_over_k_f_plus_k_b():
    m = HydraulicMount(**BELLOWS)
    expected = 180e3 + 250e3 * 120e3 / (250e3 + 120e3)
    assert m.static_stiffness() == pytest.approx(expected, rel=ROUND)
    assert complex(m.complex_stiffness(0.0)) == pytest.approx(expected, rel=ROUND)
    assert complex(m.base_stiffness(0.0)) == pytest.approx(expected, rel=ROUND)  # no inertia at rest


def test_locked_track_c_f_to_infinity():
    # c_f -> inf: the fluid mass stays with the base, k* -> k_r + k_f + i w c_r on both sides; the errors are,
    # to first order in 1/c_f, k_f^2 / (w c_f) (carried) and k_f |k_f - m_f w^2| / (w c_f) (base: the fluid's
    # inertia); 1 % above them covers the second order (|D - i w c_f| / (w c_f) < 1e-4 here)
    c_f = 1e12
    m = HydraulicMount(**{**BELLOWS, "c_f": c_f})
    w = 2 * np.pi * F
    p = BELLOWS
    locked = p["k_r"] + p["k_f"] + 1j * w * p["c_r"]
    assert np.all(np.abs(m.complex_stiffness(F) - locked) <= 1.01 * p["k_f"] ** 2 / (w * c_f))
    assert np.all(np.abs(m.base_stiffness(F) - locked) <= 1.01 * p["k_f"] * np.abs(p["k_f"] - p["m_f"] * w ** 2)
                  / (w * c_f) + 1e-15 * np.abs(locked))


def test_rigid_bulge_k_f_to_infinity():
    # k_f -> inf: the fluid mass moves with the carried side, k* -> k_r + k_b + i w (c_r + c_f) - m_f w^2 and the
    # base sees k_r + k_b + i w (c_r + c_f); the errors are, to first order in 1/k_f, |inner|^2 / k_f (carried)
    # and |k_b + i w c_f| |inner| / k_f (base), inner = k_b - m_f w^2 + i w c_f; twice that plus round-off bounds
    k_f = 1e14
    m = HydraulicMount(**{**BELLOWS, "k_f": k_f})
    w = 2 * np.pi * F
    p = BELLOWS
    inner = p["k_b"] - p["m_f"] * w ** 2 + 1j * w * p["c_f"]
    carried = p["k_r"] + 1j * w * p["c_r"] + inner
    base = p["k_r"] + p["k_b"] + 1j * w * (p["c_r"] + p["c_f"])
    assert np.all(np.abs(m.complex_stiffness(F) - carried) <= 2 * np.abs(inner) ** 2 / k_f + 1e-14 * np.abs(carried))
    assert np.all(np.abs(m.base_stiffness(F) - base)
                  <= 2 * np.abs(p["k_b"] + 1j * w * p["c_f"]) * np.abs(inner) / k_f + 1e-14 * np.abs(base))


def test_track_resonance_at_sqrt_k_f_plus_k_b_over_m_f_and_the_notch():
    m = HydraulicMount(**{**BELLOWS, "c_f": 0.0})
    f_t = math.sqrt((250e3 + 120e3) / 60.0) / (2 * math.pi)
    assert m.track_frequency_hz == pytest.approx(f_t, rel=ROUND)
    below, above = m.complex_stiffness(f_t * (1 - 1e-6)).real, m.complex_stiffness(f_t * (1 + 1e-6)).real
    assert below < -1e9 and above > 1e9  # the pole: k' runs to -inf below and +inf above (k_b < k_f + k_b)
    # the notch (k' = 0 without damping) below it: m_f w^2 (k_r + k_f) = k_r (k_f + k_b) + k_f k_b
    w_n = math.sqrt((180e3 * 370e3 + 250e3 * 120e3) / ((180e3 + 250e3) * 60.0))
    assert w_n / (2 * math.pi) < f_t
    assert abs(m.complex_stiffness(w_n / (2 * math.pi)).real) <= ROUND * 430e3
    # the fluid mass's row of the enlarged system: with the bodies held it oscillates at sqrt((k_f + k_b) / m_f)
    s = _with_bellows(read_input(example_path("v6-diesel-hydro")), BELLOWS["k_b"])
    es = ds.enlarged_system(s, "viscous")
    p = es.n_body_dof  # mount1.compression.fluid
    assert es.labels[p] == "mount1.compression.fluid"
    assert math.sqrt(es.stiffness[p, p] / es.mass[p, p]) / (2 * math.pi) == pytest.approx(f_t, rel=ROUND)


def test_two_port_on_a_moving_base_is_the_condensed_fluid_equation():
    # q the fluid mass's absolute motion, s_C and s_B the carried and base points along the axis:
    # m_f q'' = k_f (s_C - q) - c_f (q' - s_B') - k_b (q - s_B); forces on carried -(k11 s_C + k12 s_B) and base
    # -(k12 s_C + k22 s_B) from the elements, at two independent (s_C, s_B)
    m = HydraulicMount(**BELLOWS)
    k11, k12, k22 = ds.two_port(m, F)
    p = BELLOWS
    for s_c, s_b in ((1.0, 0.0), (0.3, -0.7)):
        for i, w in enumerate(2 * np.pi * F):
            beta = p["k_b"] + 1j * w * p["c_f"]
            q = (p["k_f"] * s_c + beta * s_b) / (p["k_f"] + beta - p["m_f"] * w ** 2)
            rubber = (p["k_r"] + 1j * w * p["c_r"]) * (s_c - s_b)
            on_carried = -(rubber + p["k_f"] * (s_c - q))
            on_base = rubber + beta * (q - s_b)
            assert abs(-(k11[i] * s_c + k12[i] * s_b) - on_carried) <= ROUND * abs(on_carried)
            assert abs(-(k12[i] * s_c + k22[i] * s_b) - on_base) <= ROUND * abs(on_base)


def _with_bellows(system, k_b, mount=0):
    ms = list(system.mounts)
    m = ms[mount]
    dyn = list(m.dynamic)
    dyn[0] = dataclasses.replace(dyn[0], k_b=k_b)
    ms[mount] = dataclasses.replace(m, dynamic=tuple(dyn))
    return dataclasses.replace(system, mounts=tuple(ms))


def _cradle_bellows():
    """The cradle example with a hydraulic compression axis (with bellows) on an engine-to-cradle mount."""
    cradle = read_input(example_path("v6-diesel-cradle"))
    j = next(i for i, m in enumerate(cradle.mounts) if m.base != "ground")
    m = cradle.mounts[j]
    mm = dataclasses.replace(m, viscous=(0.0,) + m.viscous[1:], structural=(0.0,) + m.structural[1:],
                             dynamic=(HydraulicMount(**BELLOWS), None, None))
    return dataclasses.replace(cradle, mounts=cradle.mounts[:j] + (mm,) + cradle.mounts[j + 1:])


@pytest.mark.parametrize("which", ["ground", "cradle"])
def test_enlarged_system_equals_the_two_port_response(which):
    s = (_with_bellows(read_input(example_path("v6-diesel-hydro")), BELLOWS["k_b"]) if which == "ground"
         else _cradle_bellows())
    f = np.linspace(0.5, 80, 160)
    load = frf.parse_excitation("force:z", s).on(s)
    x_d, f_d = ds.direct_response(s, load, f)
    for method in ("direct", "modal"):
        x_e, _, f_e = ds.enlarged_response(s, load, f, method=method)
        assert np.abs(x_e - x_d).max() <= AGREE * np.abs(x_d).max()
        assert np.abs(f_e - f_d).max() <= AGREE * np.abs(f_d).max()


def test_with_bellows_keeps_k_star_and_changes_the_transmitted_force():
    # every k_b has a model with the same carried-side k*(f): the invariants k_r + k_f, k_f^2 / K, m_f / k_f^2,
    # c_f / k_f^2 (K = k_f + k_b), solved here for k_b = 0
    m = HydraulicMount(**BELLOWS)
    big_k = BELLOWS["k_f"] + BELLOWS["k_b"]
    k_f0 = BELLOWS["k_f"] ** 2 / big_k
    expected = HydraulicMount(k_r=BELLOWS["k_r"] + BELLOWS["k_f"] - k_f0, c_r=BELLOWS["c_r"],
                              m_f=BELLOWS["m_f"] * (k_f0 / BELLOWS["k_f"]) ** 2,
                              c_f=BELLOWS["c_f"] * (k_f0 / BELLOWS["k_f"]) ** 2, k_f=k_f0)
    got = ds.with_bellows(m, 0.0)
    np.testing.assert_allclose(got.params, expected.params, rtol=ROUND)
    assert _rel(got.complex_stiffness(F), m.complex_stiffness(F)) <= ROUND
    # the transmitted force is not the same: at high frequency it tends to k_r, which differs
    assert _rel(got.base_stiffness(F[-1:]), m.base_stiffness(F[-1:])) > 0.1
    back = ds.with_bellows(got, BELLOWS["k_b"])
    np.testing.assert_allclose(back.params, m.params, rtol=ROUND)
    with pytest.raises(Exception, match="no positive main-rubber"):
        ds.with_bellows(m, 1e9)


def test_fit_mount_with_a_given_k_b_recovers_the_generating_model(tmp_path, capsys):
    m = HydraulicMount(**BELLOWS)
    f = np.geomspace(1, 50, 25)
    k = m.complex_stiffness(f)
    csv = tmp_path / "t.csv"
    csv.write_text("frequency_hz,stiffness_n_per_m,loss_angle_deg\n"
                   + "".join(f"{float(a)!r},{float(abs(b))!r},{math.degrees(math.atan2(b.imag, b.real))!r}\n"
                           for a, b in zip(f, k)))
    assert main(["fit-mount", str(csv), "--model", "hydraulic", "--k-b", "120000", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    # parameter recovery of a fit to exact data: the issue-12 fit tolerance (1e-6)
    np.testing.assert_allclose([out["model"][p] for p in HydraulicMount.PARAMS], m.params, rtol=1e-6)
    assert out["model"]["track_frequency_hz"] == pytest.approx(math.sqrt(370e3 / 60.0) / (2 * math.pi), rel=1e-6)
    assert main(["fit-mount", str(csv), "--model", "hydraulic", "--k-b", "120000"]) == 0
    text = capsys.readouterr().out
    assert "k_b   = 120000 N/m" in text and "sqrt((k_f + k_b)/m_f)" in text and "k_b = 120000.0" in text
    assert main(["fit-mount", str(csv), "--model", "hydraulic"]) == 0  # without: k_b = 0, not shown
    assert "k_b" not in capsys.readouterr().out
    for bad in (["--model", "maxwell", "--k-b", "1e5"], ["--model", "hydraulic", "--k-b", "-1"]):
        assert main(["fit-mount", str(csv), *bad]) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and "--k-b" in err


_HYD = ('[mounts.dynamic.compression]\nmodel = "hydraulic"\nk_r = {k_r}\nc_r = {c_r}\nm_f = 60\nc_f = {c_f}\n'
        'k_f = {k_f}\n')


def _toml(tmp_path, block, units="SI"):
    v6 = format_toml(read_input(example_path("v6-diesel")), units=units)
    first = v6.index("[[mounts]]")
    second = v6.index("[[mounts]]", first + 1)
    mount = v6[first:second].rstrip("\n")
    for key in ("viscous", "structural"):  # the modelled axis holds the whole complex stiffness
        i = mount.index(f"{key} = [")
        j = mount.index(",", i)
        mount = mount[:i] + f"{key} = [0.0" + mount[j:]
    p = tmp_path / "in.toml"
    p.write_text(v6[:first] + mount + "\n" + block + "\n\n" + v6[second:])
    return p


def test_toml_k_b_in_the_files_units_optional_and_round_trips(tmp_path, capsys):
    si = _HYD.format(k_r=180e3, c_r=100, c_f=3000, k_f=250e3)
    s0 = read_input(_toml(tmp_path, si))
    assert s0.mounts[0].dynamic[0].k_b == 0.0  # left out: today's model
    assert "k_b" not in format_toml(s0)  # and the writer leaves it out again
    mm = read_input(_toml(tmp_path, _HYD.format(k_r=180, c_r=0.1, c_f=3, k_f=250) + "k_b = 120  # N/mm\n",
                          units="mm"))
    h = mm.mounts[0].dynamic[0]
    assert h.k_b == pytest.approx(120e3, rel=1e-15) and h.k_f == pytest.approx(250e3, rel=1e-15)
    for units in ("SI", "mm"):
        text = format_toml(mm, units=units)
        assert ("k_b = 120000.0  # N/m" if units == "SI" else "k_b = 120.0  # N/mm") in text
        assert parse_toml(text).mounts[0].dynamic[0] == h
    p = _toml(tmp_path, si + "k_b = -5\n")
    assert main(["frf", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "in.toml:" in err and "k_b" in err and "Traceback" not in err


def test_dynamic_stiffness_command_reports_k_b(tmp_path, capsys):
    p = _toml(tmp_path, _HYD.format(k_r=180e3, c_r=100, c_f=3000, k_f=250e3) + "k_b = 120000\n")
    assert main(["dynamic-stiffness", str(p), "--mount", "mount1", "--n", "30", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["model"]["k_b"] == 120e3
    carried, base = _solve(BELLOWS, np.array(d["frequencies_hz"]))
    np.testing.assert_allclose(d["storage_n_per_m"], carried.real, rtol=ROUND)
    np.testing.assert_allclose(d["transmitted"]["magnitude_n_per_m"], np.abs(base), rtol=ROUND)
    assert main(["dynamic-stiffness", str(p), "--mount", "mount1", "--n", "30"]) == 0
    assert "k_b = 120000 N/m" in capsys.readouterr().out


# ---- MuJoCo --------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("which", ["ground", "cradle"])
def test_mujoco_linearization_carries_the_bellows(which):
    from engsim.sim import hydro
    from engsim.sim import spec as mjcf
    s = (_with_bellows(read_input(example_path("v6-diesel-hydro")), BELLOWS["k_b"]) if which == "ground"
         else _cradle_bellows())
    model = mjcf.build_model(s, dynamic=True, visual=False)
    m, c, k = hydro.linearize_enlarged(model, s)
    es = ds.enlarged_system(s, "viscous")
    for a, b in ((m, es.mass), (c, es.damping), (k, es.stiffness)):
        assert np.linalg.norm(a - b) <= LINEAR_RTOL * np.linalg.norm(b)
    # and the analytic enlarged stiffness has k_b between the fluid DOF and the base: K_e[p, p] = k_f + k_b
    p = es.n_body_dof
    assert es.stiffness[p, p] == pytest.approx(BELLOWS["k_f"] + BELLOWS["k_b"], rel=ROUND)


def test_mjcf_file_has_the_bellows_tendon(tmp_path):
    import xml.etree.ElementTree as ET
    src = (example_path("v6-diesel-hydro")).read_text()
    i = src.index("k_f = 250000.0  # N/m") + len("k_f = 250000.0  # N/m")
    (tmp_path / "kb.toml").write_text(src[:i] + "\nk_b = 120000.0  # N/m" + src[i:])
    out = tmp_path / "kb.xml"
    r = subprocess.run([sys.executable, "-m", "engsim", "mjcf", str(tmp_path / "kb.toml"), "-o", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    tendons = {t.get("name"): t for t in ET.parse(out).getroot().iter("spatial")}
    assert float(tendons["mount1_compression_bellows"].get("stiffness")) == 120e3
    assert "mount3_compression_bellows" not in tendons  # k_b = 0: no tendon
    sites = [e.get("site") for e in tendons["mount1_compression_bellows"].iter("site")]
    assert sites == ["mount1_compression_bellows_anchor", "mount1_compression_bellows_site"]


@pytest.mark.slow  # a whole verify --frf (modes, statics, the dwell): about 15 s on the 2-core machine
def test_verify_frf_passes_with_a_bellows(tmp_path):
    src = (example_path("v6-diesel-hydro")).read_text()
    i = src.index("k_f = 250000.0  # N/m") + len("k_f = 250000.0  # N/m")
    (tmp_path / "kb.toml").write_text(src[:i] + "\nk_b = 120000.0  # N/m" + src[i:])
    r = subprocess.run([sys.executable, "-m", "engsim", "verify", str(tmp_path / "kb.toml"), "--frf", "--json"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    d = json.loads(r.stdout)["frf"]
    assert d["kind"] == "dwell" and d["passed"]
    peaks = {p["mount"]: p for p in d["peaks"]}
    m = HydraulicMount(**BELLOWS)
    # the analytic peak the dwell judged is the bellows model's (closed form of the loss angle, scanned here)
    f = np.geomspace(1, 40, 200001)
    assert peaks["mount1"]["analytic_peak_hz"] == pytest.approx(f[np.argmax(np.angle(m.complex_stiffness(f)))],
                                                                rel=1e-4)
    assert abs(peaks["mount1"]["rel_error"]) <= 1e-2

"""The hydraulic mount's decoupler: the free (small-amplitude) and stop (large-amplitude) limits against the
harmonic equations solved here, the dead-zone describing function against a quadrature of the first
harmonic, the describing-function solution's consistency and its two amplitude limits, a time-domain check
of the first harmonic, the two-port and the enlarged system, the input file, and the command."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from jsonschema import Draft202012Validator

from engsim import example_path
from engsim.analysis import decoupler as dc
from engsim.analysis import dynamic_stiffness as ds
from engsim.cli import main
from engsim.errors import ModelError
from engsim.model.system import HydraulicMount

#: an assumed hydromount with a decoupler (the bundled example's values, SI), and a bellows so k_b is exercised
MOUNT = dict(k_r=180000.0, c_r=100.0, m_f=60.0, c_f=3000.0, k_f=250000.0, k_b=40000.0, decoupler_mass=0.5,
             decoupler_damping=200.0, decoupler_gap=1e-4, decoupler_stop_stiffness=5e6, decoupler_stop_damping=500.0)
F = np.array([0.5, 2.0, 5.0, 7.5, 10.0, 15.0, 25.0, 40.0])
#: a closed form evaluated two ways (a 2x2 complex solve here, the series-impedance formula in the code):
#: they agree to round-off; 1e-12 relative leaves room for the condition of the solve at these scales
RTOL_CLOSED = 1e-12


def harmonic(m: HydraulicMount, f, z_stop):
    """(carried, base, Y_d) per unit deflection: the issue's equations ``k_f (x - y) - k_b y = z_i Y_i = z_d Y_d``
    solved as a 2x2 linear system at each frequency, with the decoupler's stop term ``z_stop(w)``."""
    out = []
    for fk in np.atleast_1d(f):
        w = 2 * math.pi * fk
        z_i = -m.m_f * w ** 2 + 1j * w * m.c_f
        z_d = -m.decoupler_mass * w ** 2 + 1j * w * m.decoupler_damping + z_stop(w)
        kk = m.k_f + m.k_b  # chamber force = k_f - kk (Y_i + Y_d)
        a = np.array([[z_i + kk, kk], [kk, z_d + kk]], complex)
        yi, yd = np.linalg.solve(a, np.array([m.k_f, m.k_f], complex))
        carried = m.k_r + 1j * w * m.c_r + m.k_f * (1 - yi - yd)
        out.append((carried, carried + w ** 2 * (m.m_f * yi + m.decoupler_mass * yd), yd))
    return tuple(np.array(c) for c in zip(*out))


def free_term(w):
    return 0.0


def stop_term(w):
    return MOUNT["decoupler_stop_stiffness"] + 1j * w * MOUNT["decoupler_stop_damping"]


def test_free_limit_is_the_small_amplitude_closed_form_and_the_model_default():
    m = HydraulicMount(**MOUNT)
    carried, base, _ = harmonic(m, F, free_term)
    np.testing.assert_allclose(m.complex_stiffness(F), carried, rtol=RTOL_CLOSED)
    np.testing.assert_allclose(m.base_stiffness(F), base, rtol=RTOL_CLOSED)
    k, kb = dc.free_stiffness(m, F)
    np.testing.assert_allclose(k, carried, rtol=RTOL_CLOSED)
    np.testing.assert_allclose(kb, base, rtol=RTOL_CLOSED)


def test_stop_limit_closed_form():
    m = HydraulicMount(**MOUNT)
    carried, base, _ = harmonic(m, F, stop_term)
    k, kb = dc.stop_stiffness(m, F)
    np.testing.assert_allclose(k, carried, rtol=RTOL_CLOSED)
    np.testing.assert_allclose(kb, base, rtol=RTOL_CLOSED)


def test_without_decoupler_keys_the_mount_is_exactly_the_track_only_model():
    base = {k: v for k, v in MOUNT.items() if not k.startswith("decoupler")}
    m = HydraulicMount(**base)
    assert not m.has_decoupler
    w = 2 * np.pi * F
    d = m.k_f + m.k_b - m.m_f * w ** 2 + 1j * w * m.c_f
    closed = m.k_r + 1j * w * m.c_r + m.k_f * (m.k_b - m.m_f * w ** 2 + 1j * w * m.c_f) / d
    np.testing.assert_array_equal(m.complex_stiffness(F), closed)  # the same expression: exactly


def test_a_locked_decoupler_tends_to_the_track_only_model():
    """Decoupler on a stop with zero gap and a stop stiffness 1e6 times k_f: the decoupler branch's compliance
    is ~1/k_s, so the stiffness approaches the track-only closed form like k_f / k_s (1e-6); 1e-5 allows the
    factor of the track's own impedance near its resonance."""
    stiff = {**MOUNT, "decoupler_gap": 0.0, "decoupler_stop_stiffness": 2.5e11}
    m = HydraulicMount(**stiff)
    only = m.without_decoupler
    np.testing.assert_allclose(dc.stop_stiffness(m, F)[0], only.complex_stiffness(F), rtol=1e-5)
    # and the describing function at any amplitude with zero gap is the stop limit itself
    np.testing.assert_allclose(dc.described_stiffness(m, F, 1e-3).stiffness, dc.stop_stiffness(m, F)[0],
                               rtol=RTOL_CLOSED)


def test_dead_zone_factor_against_the_first_harmonic_by_quadrature():
    """n(a) = 1 - (2/pi)(asin(g/a) + (g/a) sqrt(1 - (g/a)^2)) (Gelb & Vander Velde 1968, the dead zone): checked
    against the first Fourier coefficient of dz(a sin t) and of the stop's damper (engaged only beyond the gap)
    on 200000 midpoints.  The spring's integrand is continuous (error ~1/N^2: 1e-6 is ample); the damper's jumps
    at the four corners, each costing at most one step (2 pi / N) times the jump (<= 1) over pi: 5e-5 bounds it."""
    g = 1e-4
    n = 200000
    t = (np.arange(n) + 0.5) * 2 * np.pi / n
    for a in (1.05e-4, 1.5e-4, 3e-4, 1e-3, 1e-2):
        y = a * np.sin(t)
        dz = np.where(np.abs(y) > g, y - g * np.sign(y), 0.0)
        spring = 2 * np.mean(dz * np.sin(t)) / a  # b1 / a
        engaged_cos = 2 * np.mean(np.where(np.abs(y) > g, np.cos(t), 0.0) * np.cos(t))  # damper's a1 / (a w c_s)
        beta = g / a
        textbook = 1 - (2 / np.pi) * (math.asin(beta) + beta * math.sqrt(1 - beta ** 2))
        assert abs(float(dc.dead_zone_factor(a, g)) - textbook) < 1e-15
        assert abs(spring - textbook) < 1e-6
        assert abs(engaged_cos - textbook) < 5e-5
    assert float(dc.dead_zone_factor(0.9e-4, g)) == 0.0  # within the gap: free
    assert float(dc.dead_zone_factor(5e-5, 0.0)) == 1.0  # no gap: always on the stop


def test_described_solution_satisfies_its_equation_and_the_amplitude_limits():
    m = HydraulicMount(**MOUNT)
    for amp in (5e-5, 3e-4, 1e-3, 5e-3):
        d = dc.described_stiffness(m, F, amp)
        for k, fk in enumerate(F):
            n = float(dc.dead_zone_factor(d.decoupler_amplitude_m[k], m.decoupler_gap))
            w = 2 * np.pi * fk
            carried, _, yd = harmonic(m, [fk], lambda w_, n=n: n * stop_term(w_))
            # the fixed point a = A |Y_d(n(a))|, solved by Brent to 1e-14 of the gap: 1e-9 relative is loose
            assert abs(amp * abs(yd[0]) - d.decoupler_amplitude_m[k]) <= 1e-9 * max(d.decoupler_amplitude_m[k], 1e-12)
            np.testing.assert_allclose(d.stiffness[k], carried[0], rtol=1e-9)
            assert d.solutions[k] >= 1
    # tiny amplitude: the decoupler stays within its gap -> the free limit exactly
    np.testing.assert_array_equal(dc.described_stiffness(m, F, 1e-7).stiffness, m.complex_stiffness(F))
    # a huge amplitude (1 m on a 0.1 mm gap): 1 - n ~ (4/pi) g/a ~ 1.3e-4, so within 1e-3 of the stop limit
    np.testing.assert_allclose(dc.described_stiffness(m, F, 1.0).stiffness, dc.stop_stiffness(m, F)[0], rtol=1e-3)


def test_first_harmonic_of_a_time_integration_is_near_the_describing_function():
    """The nonlinear equations integrated (deflection A sin wt, base at rest) over 30 periods, the first
    harmonic of the carried-side force over the last 10: the describing function neglects the higher
    harmonics of the decoupler's motion, so they agree to a few per cent (5 % stated), not to round-off."""
    from scipy.integrate import solve_ivp
    m = HydraulicMount(**MOUNT)
    g, ks, cs = m.decoupler_gap, m.decoupler_stop_stiffness, m.decoupler_stop_damping
    for fk, amp in ((7.5, 3e-4), (15.0, 1e-3)):
        w = 2 * np.pi * fk

        def rhs(t, s):
            yi, yd, vi, vd = s
            x = amp * math.sin(w * t)
            fc = m.k_f * (x - yi - yd) - m.k_b * (yi + yd)
            fs = (ks * (yd - g * math.copysign(1, yd)) + cs * vd) if abs(yd) > g else 0.0
            return [vi, vd, (fc - m.c_f * vi) / m.m_f,
                    (fc - m.decoupler_damping * vd - fs) / m.decoupler_mass]

        period = 2 * np.pi / w
        t = np.linspace(20 * period, 30 * period, 4001)[:-1]
        sol = solve_ivp(rhs, (0, 30 * period), [0, 0, 0, 0], t_eval=t, method="LSODA", rtol=1e-9, atol=1e-13,
                        max_step=period / 200)
        yi, yd, _, _ = sol.y
        x = amp * np.sin(w * t)
        force = m.k_r * x + m.c_r * amp * w * np.cos(w * t) + m.k_f * (x - yi - yd)
        first = 2 * np.mean(force * np.exp(-1j * w * t)) / (-1j * amp)  # k* relative to x = A sin wt
        df = dc.described_stiffness(m, [fk], amp).stiffness[0]
        assert abs(first - df) / abs(df) < 0.05


def test_two_port_and_enlarged_system_in_the_small_amplitude_limit():
    from engsim.io.toml_input import read_toml
    m = HydraulicMount(**MOUNT)
    k11, k12, k22 = ds.two_port(m, F)
    # on a ground base the two-port's carried and base entries are the closed forms (round-off of a 2x2 solve)
    np.testing.assert_allclose(k11, m.complex_stiffness(F), rtol=1e-10)
    np.testing.assert_allclose(-k12, m.base_stiffness(F), rtol=1e-10)
    system = read_toml(example_path("v6-diesel-decoupler"))
    es = ds.enlarged_system(system)
    assert sum(lab.endswith(".decoupler") for lab in es.labels) == 2
    load = np.zeros(system.n_dof)
    load[2] = 100.0
    x_dir, _ = ds.direct_response(system, load, F)
    x_enl = ds.enlarged_response(system, load, F)[0]
    # the enlarged system's modal superposition against the direct solve: the module's tested 1e-9
    np.testing.assert_allclose(x_enl, x_dir, rtol=1e-9, atol=1e-9 * np.abs(x_dir).max())


def test_input_file_round_trip_and_errors(tmp_path, capsys):
    from engsim.io.toml_input import format_toml, read_toml
    system = read_toml(example_path("v6-diesel-decoupler"))
    mod = system.mounts[0].dynamic[0]
    assert mod.decoupler_gap == 1e-4 and mod.decoupler_mass == 0.5
    for units in ("SI", "mm"):
        path = tmp_path / f"back-{units}.toml"
        path.write_text(format_toml(system, units=units))
        again = read_toml(path).mounts[0].dynamic[0]
        for p in HydraulicMount.KEYS:
            assert getattr(again, p) == pytest.approx(getattr(mod, p), rel=1e-15)
    text = example_path("v6-diesel-decoupler").read_text().replace("decoupler_stop_stiffness = 5000000.0  # N/m\n",
                                                                   "", 1)
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    (tmp_path / "GEOENG").write_text(example_path("v6-diesel-decoupler").with_name("GEOENG").read_text())
    assert main(["dynamic-stiffness", str(bad), "--mount", "mount1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "decoupler_stop_stiffness" in err[0] and "bad.toml" in err[0]
    with pytest.raises(ModelError):
        HydraulicMount(**{**MOUNT, "decoupler_mass": 0.0})


def test_mujoco_side_refuses_a_decoupler_it_does_not_model(capsys):
    """A valid input the whole-system cross-validation cannot simulate: a check that could not be completed
    (exit 1, one line), not bad input."""
    pytest.importorskip("mujoco")
    from engsim.errors import SimulationError
    from engsim.io.toml_input import read_toml
    from engsim.sim.lumped import lumped_axes
    with pytest.raises(SimulationError, match="decoupler"):
        lumped_axes(read_toml(example_path("v6-diesel-decoupler")))
    assert main(["verify", "--example", "v6-diesel-decoupler", "--frf"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "decoupler" in err[0]


def test_command_draws_one_curve_per_amplitude(tmp_path, capsys):
    csv = tmp_path / "c.csv"
    argv = ["dynamic-stiffness", "--example", "v6-diesel-decoupler", "--mount", "mount1", "--n", "12",
            "--amplitude", "0.05mm,300um,0.001m", "--csv", str(csv)]
    assert main(argv + ["--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    schema = json.loads(open("docs/schemas/dynamic-stiffness.schema.json").read())
    Draft202012Validator(schema).validate(doc)
    amps = doc["decoupler"]["amplitudes"]
    assert [a["amplitude_m"] for a in amps] == pytest.approx([5e-5, 3e-4, 1e-3], rel=1e-15)
    m = HydraulicMount(**{**MOUNT, "k_b": 0.0})  # the example's values (no bellows)
    f = np.array(doc["frequencies_hz"])
    for a in amps:
        ref = dc.described_stiffness(m, f, a["amplitude_m"]).stiffness
        np.testing.assert_allclose(a["magnitude_n_per_m"], np.abs(ref), rtol=1e-12)
    header = csv.read_text().splitlines()[0].split(",")
    assert len(header) == 7 + 3 * 3 and "stiffness_n_per_m_at_0.001m" in header
    plot = tmp_path / "k.svg"
    assert main(argv[:-2] + ["-o", str(plot)]) == 0
    captured = capsys.readouterr()
    assert "AMPLITUDE-DEPENDENT STIFFNESS" in captured.out and plot.stat().st_size > 0 and str(plot) in captured.err
    assert main(["dynamic-stiffness", "--example", "v6-diesel-decoupler", "--mount", "mount1", "--amplitude",
                 "0.1"]) == 2
    assert "--amplitude" in capsys.readouterr().err
    assert main(["dynamic-stiffness", "--example", "v6-diesel-hydro", "--mount", "mount1", "--amplitude",
                 "0.1mm"]) == 2
    assert "no decoupler" in capsys.readouterr().err


def test_rig_of_a_gapless_decoupler_is_the_linear_stop_limit():
    """Gap 0: the stop is always engaged, the mount is linear, and MuJoCo's rig must give the stop limit's closed
    form (no describing-function error): within the rig's own 2 % (RIG_RTOL), with no higher harmonics
    beyond round-off and the fit (1e-3)."""
    pytest.importorskip("mujoco")
    from engsim.sim.hydro import RIG_RTOL, decoupler_rig
    m = HydraulicMount(**{**MOUNT, "decoupler_gap": 0.0})
    f = [4.0, 10.0, 30.0]
    rig = decoupler_rig(m, 1e-3, f)
    stop = dc.stop_stiffness(m, f)[0]
    for p, k in zip(rig.points, stop):
        assert abs(p.measured - k) / abs(k) < RIG_RTOL
        assert p.harmonics < 1e-3


@pytest.mark.slow
def test_rig_passes_at_two_amplitudes_on_the_bundled_example(capsys):
    pytest.importorskip("mujoco")
    argv = ["dynamic-stiffness", "--example", "v6-diesel-decoupler", "--mount", "mount1", "--n", "5",
            "--amplitude", "0.3mm,1mm", "--verify", "--json"]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    Draft202012Validator(json.loads(open("docs/schemas/dynamic-stiffness.schema.json").read())).validate(doc)
    assert [r["passed"] for r in doc["rig"]] == [True, True] and len(doc["rig"][0]["points"]) == 5

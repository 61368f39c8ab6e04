"""Damped forced response: closed forms, reciprocity, the two methods, idle shake, plots, MuJoCo check."""

from __future__ import annotations

import json

import numpy as np
import pytest
from systems import SYSTEMS

import engsim
from engsim.analysis import frf
from engsim.analysis import linear
from engsim.sim import spec as mjcf
from engsim.report import plots
from engsim.sim import verify
from engsim.cli import main
from engsim.errors import OptionError
from engsim.model.system import EngineSystem, Mount, RigidBody

#: direct solve vs complex-mode superposition: both exact in exact arithmetic;
#: the modal eigen-solve in mass-normalized, time-scaled coordinates with one
#: inverse-iteration step per mode leaves <= 2.4e-13 of the largest response
#: on these systems (the first version, in raw coordinates, lost ~1e-11)
METHODS_RTOL = 1e-12


def sdof(k=2.0e5, m=150.0, c=0.0, d=0.0):
    """One isotropic mount at the C.G.: the translations are three SDOF systems."""
    return EngineSystem(body=RigidBody(mass=m, inertia=np.diag([5.0, 6.0, 7.0])),
                        mounts=(Mount(position=(0, 0, 0), rates=(k, k, k), viscous=(c, c, c), structural=(d, d, d)),))


def test_sdof_resonance_amplitude_and_phase():
    k, m, zeta = 2.0e5, 150.0, 0.02
    c = 2 * zeta * np.sqrt(k * m)
    s = sdof(k, m, c)
    fn = np.sqrt(k / m) / (2 * np.pi)
    r = frf.frequency_response(s, frf.parse_excitation("force:x", s), [fn], damping="viscous")
    x = r.cg[0, 0]
    assert abs(x) * k == pytest.approx(1 / (2 * zeta), rel=1e-12)  # static-normalized amplification
    assert np.degrees(np.angle(x)) == pytest.approx(-90.0, abs=1e-9)
    # transmitted force: k x + i w c x, and the ground sees it all (single mount)
    w = 2 * np.pi * fn
    np.testing.assert_allclose(r.mount_forces[0, 0, 0], (k + 1j * w * c) * x, rtol=1e-12)
    np.testing.assert_allclose(r.cg_acceleration()[0, 0], -w ** 2 * x, rtol=1e-15)


def test_structural_damping_gives_a_frequency_independent_loss():
    k, d = 2.0e5, 3.0e4
    s = sdof(k=k, d=d)
    f = np.linspace(0.5, 40, 50)
    r = frf.frequency_response(s, frf.parse_excitation("force:z", s), f, damping="structural")
    dyn_stiffness = 1 / r.cg[:, 2]  # k - w^2 m + i d / pi
    np.testing.assert_allclose(dyn_stiffness.imag, d / np.pi, rtol=1e-10)
    # energy dissipated per cycle at unit amplitude, pi * Im(Z): the same at every frequency
    np.testing.assert_allclose(np.pi * dyn_stiffness.imag, d, rtol=1e-10)
    # loss factor convention k (1 + i eta): eta = d / (pi k) at every frequency
    np.testing.assert_allclose(dyn_stiffness.imag / k, d / (np.pi * k), rtol=1e-10)


def test_reciprocity(v6):
    a, b = "1.8,0.1,0.5", "mount3"
    pa = frf.parse_point(a, v6)
    pb = frf.parse_point(b, v6)
    f = [3.0, 6.0, 11.0, 30.0]
    r_ab = frf.frequency_response(v6, frf.parse_excitation(f"force:x@{a}", v6), f, points=[pb])
    r_ba = frf.frequency_response(v6, frf.parse_excitation(f"force:z@{b}", v6), f, points=[pa])
    np.testing.assert_allclose(r_ab.points[:, 0, 2], r_ba.points[:, 0, 0], rtol=1e-12)


@pytest.mark.parametrize("damping", frf.DAMPING_MODELS[:3])
@pytest.mark.parametrize("name", ["v6"] + sorted(SYSTEMS))
def test_direct_and_modal_agree(name, damping, v6):
    s = v6 if name == "v6" else SYSTEMS[name]()
    exc = frf.parse_excitation("force:z@mount1" if name == "v6" else "torque:y", s)
    f = frf.frequency_grid(0.5, 60, n=300)
    a = frf.frequency_response(s, exc, f, damping=damping, points=[("cg", s.body.cg)])
    b = frf.frequency_response(s, exc, f, damping=damping, method="modal", points=[("cg", s.body.cg)])
    assert np.abs(a.cg - b.cg).max() <= METHODS_RTOL * np.abs(a.cg).max()
    assert np.abs(a.mount_forces - b.mount_forces).max() <= METHODS_RTOL * np.abs(a.mount_forces).max()


def test_undamped_static_limit(v6):
    exc = frf.parse_excitation("torque:y", v6)
    r = frf.frequency_response(v6, exc, [0.0], damping="none")
    np.testing.assert_allclose(r.cg[0], np.linalg.solve(linear.stiffness_matrix(v6), exc.vector), rtol=1e-12)
    # the mount forces then balance the applied torque
    offs = v6.mount_offsets()
    f = r.mount_forces[0].real
    assert np.allclose(f.sum(axis=0), 0, atol=1e-9)
    np.testing.assert_allclose(np.cross(offs, f).sum(axis=0), exc.vector[3:], atol=1e-9)


def test_idle_shake(v6):
    i = frf.idle_shake(v6, rpm=750, cylinders=6, amplitude=[100, 30, 10])
    assert i.firing_hz == 37.5
    np.testing.assert_allclose(i.harmonics_hz, [37.5, 75, 112.5])
    nat = engsim.solve(v6).frequencies_hz
    np.testing.assert_allclose(i.ratio, 37.5 / nat)
    assert i.isolated.all() and i.margin == pytest.approx(37.5 / nat[-1] / np.sqrt(2))
    unit = frf.frequency_response(v6, frf.parse_excitation("torque:y", v6), i.harmonics_hz)
    np.testing.assert_allclose(i.mount_forces[1], 30 * unit.mount_forces[1], rtol=1e-12)
    slow = frf.idle_shake(v6, rpm=300, cylinders=4, amplitude=50)
    assert slow.firing_hz == 10.0 and not slow.isolated.all()


@pytest.mark.parametrize("call, pattern", [
    (lambda s: frf.frequency_grid(10, 5), "fmin .* must be below fmax"),
    (lambda s: frf.frequency_grid(1, 5, df=0), "resolution must be positive"),
    (lambda s: frf.frequency_grid(1, 5, n=1), "integer >= 2"),
    (lambda s: frf.parse_point("nowhere", s), "unknown point 'nowhere'"),
    (lambda s: frf.parse_excitation("shake:y", s), "expected torque:AXIS or force:AXIS"),
    (lambda s: frf.parse_excitation("torque:y@mount1", s), "acts on the rigid body as a whole"),
    (lambda s: frf.parse_excitation("force:0,0,0", s), "not all zero"),
    (lambda s: frf.idle_shake(s, rpm=-5, cylinders=6, amplitude=1), r"idle_rpm=-5: must be in \(0, 100000\] rpm"),
])
def test_bad_requests(v6, call, pattern):
    with pytest.raises(OptionError, match=pattern):
        call(v6)


@pytest.mark.slow  # about 12 s on the 2-core machine (PNG and SVG of every plot)
def test_cli_json_and_files(capsys, tmp_path):
    args = ["frf", "--example", "v6-diesel", "--excite", "torque:y", "--fmin", "1", "--fmax", "50", "--n", "200",
            "--json", "--csv", str(tmp_path / "frf.csv"), "-o", str(tmp_path / "frf.png"), "--plots", str(tmp_path / "p"),
            "--idle-rpm", "750", "--point", "mount2"]
    assert main(args) == 0
    d = json.loads(capsys.readouterr().out)
    assert np.shape(d["frequencies_hz"]) == (200,)
    assert np.shape(d["cg_displacement"]["magnitude"]) == (200, 6)
    assert np.shape(d["cg_displacement"]["phase_deg"]) == (200, 6)
    assert np.shape(d["mount_forces"]["magnitude"]) == (200, 4, 3)
    assert d["idle_shake"]["firing_hz"] == 37.5 and "mount2" in d["points"]
    p = d["points"]["mount2"]
    w = 2 * np.pi * np.array(d["frequencies_hz"])[:, None]
    np.testing.assert_allclose(p["velocity"]["magnitude"], w * np.array(p["displacement"]["magnitude"]), rtol=1e-12)
    np.testing.assert_allclose(p["acceleration"]["magnitude"], w ** 2 * np.array(p["displacement"]["magnitude"]), rtol=1e-12)
    csv = (tmp_path / "frf.csv").read_text().splitlines()
    assert len(csv) == 201 and csv[0].startswith("frequency_hz,cg_x_mag")
    for name in ("frf", "mount-forces", "kinetic-energy", "frequency-map"):
        for ext in ("png", "svg"):
            assert (tmp_path / "p" / f"{name}.{ext}").stat().st_size > 5000
    assert (tmp_path / "frf.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("argv, pattern", [
    (["--fmin", "50", "--fmax", "10"], "fmin (50 Hz) must be below fmax (10 Hz)"),
    (["--excite", "force:z@nowhere"], "unknown point 'nowhere'"),
    (["--df", "0"], "resolution must be positive"),
    (["-o", "plot.jpg"], "use a .png or .svg extension"),
])
def test_cli_bad_requests(capsys, argv, pattern, tmp_path):
    argv = [a.replace("plot.jpg", str(tmp_path / "plot.jpg")) for a in argv]
    assert main(["frf", "--example", "v6-diesel"] + argv) == 2
    err = capsys.readouterr().err
    assert pattern in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_plots_are_written_atomically_and_by_extension(v6_solution, tmp_path):
    p = plots.plot_ke_heatmap(v6_solution, tmp_path / "ke.svg")
    assert p.read_text().lstrip().startswith("<?xml")
    with pytest.raises(OptionError):
        plots.plot_frequency_map(v6_solution, tmp_path / "map.pdf")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["ke.svg"]


def test_mujoco_forced_response_matches(v6):
    r = verify.frf_check(v6)  # a typed FrfCheck
    assert r.passed, r
    for row in r.points:
        assert abs(row.amplitude_rel_error) <= verify.FRF_AMPLITUDE_RTOL
        assert abs(row.phase_error_deg) <= verify.FRF_PHASE_TOL_DEG
    assert r.points[0].frequency_hz < r.points[1].frequency_hz < r.points[2].frequency_hz
    assert r.to_dict()["points"][0]["frequency_hz"] == r.points[0].frequency_hz  # the JSON keys stay


def test_mujoco_forced_response_check_can_fail(v6, monkeypatch):
    """A MuJoCo model 5 % stiffer than the analytic one must fail the check."""
    original = mjcf.build_model

    def stiffer(system, **kw):
        kw["rate_scale"] = 1.05
        return original(system, **kw)

    monkeypatch.setattr(mjcf, "build_model", stiffer)
    assert not verify.frf_check(v6).passed


# ---- extreme requests, limits, overdamped modes (issue 14) -----------------------------------------

@pytest.mark.parametrize("argv, option, range_text", [
    (["--fmax", "1e308"], "--fmax", "0..1e+06 Hz"),
    (["--fmin", "-1"], "--fmin", "0..1e+06 Hz"),
    (["--excite", "torque:1e-200,0,0"], "--excite", "length in 1e-100..1e+100"),
    (["--excite", "force:1e200,1e200,0"], "--excite", "length in 1e-100..1e+100"),
    (["--idle-rpm", "1e308"], "--idle-rpm", "(0, 100000] rpm"),
    (["--idle-rpm", "750", "--cylinders", "1000"], "--cylinders", "1..64"),
    (["--idle-rpm", "750", "--harmonics", "0"], "--harmonics", "1..100"),
    (["--idle-rpm", "750", "--torque-amplitude", "1e300"], "--torque-amplitude", "0..1e+09 N*m"),
    (["--idle-rpm", "99000", "--cylinders", "64", "--harmonics", "100"], "--idle-rpm", "above the limit"),
])
def test_extreme_values_are_refused_naming_the_option_and_the_range(capsys, argv, option, range_text):
    """Values that would print NaN or Infinity with exit 0 are refused: one line, the option and its range."""
    assert main(["frf", "--example", "v6-diesel", "--json"] + argv) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and option in err and range_text in err, err


def test_a_huge_frequency_count_is_refused_before_allocating(capsys):
    """--n 100000000 would need tens of GiB: refused at once, naming the option, the memory and the limit."""
    import time
    import tracemalloc
    tracemalloc.start()
    t0 = time.perf_counter()
    assert main(["frf", "--example", "v6-diesel", "--n", "100000000"]) == 2
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--n 100000000" in err and "GiB" in err and "MAX_RESPONSE_BYTES" in err
    assert time.perf_counter() - t0 < 5 and peak < 500e6  # nothing near the 53 GiB it would take
    limit = frf.MAX_RESPONSE_BYTES // frf.response_bytes(engsim.read_input(engsim.example_path("v6-diesel")), 1)
    assert f"limit of {limit} frequencies" in err
    with pytest.raises(OptionError, match="MAX_RESPONSE_BYTES"):  # the library checks it too
        frf.check_response_size(engsim.read_input(engsim.example_path("v6-diesel")), 10 ** 8)


def test_extreme_but_accepted_requests_give_finite_output(capsys):
    for argv in (["--fmax", "1e6", "--n", "50"], ["--excite", "torque:1e-99,0,0"], ["--idle-rpm", "1e5"]):
        assert main(["frf", "--example", "v6-diesel", "--json"] + argv) == 0
        text = capsys.readouterr().out
        assert "NaN" not in text and "Infinity" not in text
        json.loads(text)


def _viscous_scaled(system, factor):
    import dataclasses
    return dataclasses.replace(system, mounts=tuple(dataclasses.replace(m, viscous=tuple(factor * v for v in m.viscous))
                                                    for m in system.mounts))


@pytest.mark.parametrize("factor", [1.0, 20.0, 100.0, 1000.0])
def test_overdamped_modes_are_counted_like_the_eigenvalues_of_the_viscous_problem(v6, factor):
    """damped_modes: an overdamped mode has two real roots of M s^2 + C s + K (counted here from the
    companion matrix, independently); the oscillatory ones keep their complex roots."""
    s = _viscous_scaled(v6, factor)
    m, c, k = linear.mass_matrix(s), linear.viscous_damping_matrix(s), linear.stiffness_matrix(s)
    n = len(m)
    companion = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(m, k), -np.linalg.solve(m, c)]])
    roots = np.linalg.eigvals(companion)
    real = np.sort(-roots[np.abs(roots.imag) < 1e-9 * np.abs(roots)].real)
    for damping in ("viscous", "both"):
        cm = frf.damped_modes(s, damping)
        assert cm.n_overdamped == len(real) // 2 and len(cm.eigenvalues) == n - cm.n_overdamped
        np.testing.assert_allclose(cm.overdamped_rates, real, rtol=1e-8)
        assert np.all(cm.eigenvalues.imag > 0) and np.all(np.isfinite(cm.damping_ratios))
    if factor == 1.0:
        assert frf.damped_modes(s).n_overdamped == 0


def test_overdamped_frf_is_finite_and_consistent_with_verify(v6, tmp_path, capsys):
    """frf of an overdamped model exits 0 and names its overdamped modes (text and JSON, all finite);
    verify of the same file exits 1 naming the same number of overdamped modes."""
    from engsim.io.toml_input import write_toml
    path = tmp_path / "over.toml"
    write_toml(_viscous_scaled(v6, 1000.0), path)
    assert main(["frf", str(path), "--damping", "viscous", "--n", "30"]) == 0
    text = capsys.readouterr().out
    assert "6 overdamped modes (no oscillation" in text
    assert main(["frf", str(path), "--json", "--n", "30"]) == 0
    raw = capsys.readouterr().out
    assert "NaN" not in raw and "Infinity" not in raw
    d = json.loads(raw)["complex_modes"]
    assert d["overdamped"] == 6 and d["damped_hz"] == [] and len(d["overdamped_decay_rates"]) == 12
    assert main(["verify", str(path)]) == 1
    assert "6 of the 6 modes are overdamped" in capsys.readouterr().err


def test_verify_frf_of_a_heavily_damped_resonance_is_refused_before_allocating(capsys, tmp_path):
    """A resonance damped to within 1e-9 of critical has a damped frequency of 3e-4 Hz, so eight cycles of
    the forced runs would take some 10^8 steps and tens of GiB: refused at once, naming --frf and the limits."""
    import time
    from engsim.io.toml_input import write_toml
    k, m = 2.0e5, 200.0  # four mounts in the C.G.'s plane, symmetric: the x translation is a mode of its own
    c = 2 * (1 - 1e-9) * np.sqrt(4 * k * m) / 4  # each mount's share of just under critical damping in x
    s = EngineSystem(body=RigidBody(mass=m, inertia=np.diag([10.0, 8.0, 12.0])), mounts=tuple(
        Mount(position=(sx * 0.3, sy * 0.2, 0.0), rates=(k, 5e4, 5e4), viscous=(c, 30.0, 30.0), name=f"m{i}")
        for i, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)])))
    cm = frf.damped_modes(s, "viscous")
    assert cm.n_overdamped == 0 and cm.damped_frequencies_hz.min() < 1e-3
    path = tmp_path / "critical.toml"
    write_toml(s, path)
    t0 = time.perf_counter()
    assert main(["verify", str(path), "--frf", "--excite", "force:x"]) == 2
    err = capsys.readouterr().err
    assert time.perf_counter() - t0 < 10 and err.count("\n") == 1
    assert err.startswith("error: --frf: the forced-response runs would take") and "GiB" in err
    assert "MAX_VERIFY_STEPS" in err and "MAX_TRAJECTORY_BYTES" in err and "heavily damped" in err

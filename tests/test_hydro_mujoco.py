"""Issue 12, MuJoCo half: the lumped dynamic-stiffness models built in MuJoCo, and the sine-dwell check.

Expected values come from the analytic side (engsim.analysis.dynamic_stiffness: the enlarged system, the
direct K*(w) response, the models' closed forms in engsim.model.system) or from closed forms written here,
never from engsim.sim.hydro itself.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from engsim.analysis import dynamic_stiffness as ds
from engsim.errors import SimulationError
from engsim.examples import example_path
from engsim.io import read_input
from engsim.model.system import HydraulicMount, MaxwellMount
from engsim.sim import hydro
from engsim.sim import spec as mjcf

#: MuJoCo's linearized enlarged M, C, K against the analytic enlarged system: central differences with
#: eps = 1e-6 on 100 m tendons leave about 1e-8 (the reference-rate check of verify uses the same 1e-6).
LINEAR_RTOL = 1e-6
#: The issue's bound on the Maxwell node's effect on k*(f) in the band.
NODE_EFFECT_MAX = 1e-4


def _hydro_example():
    return read_input(example_path("v6-diesel-hydro-table"))


def _hydraulic_only():
    """The bundled hydro example with mount2's tabled compression axis back on its reference Kelvin-Voigt rate
    (INPUT.2's viscous 45 N*s/m): every dynamic axis is then a hydraulic one, and the dwell runs on RK4."""
    s = _hydro_example()
    mounts = list(s.mounts)
    m = mounts[1]
    mounts[1] = dataclasses.replace(m, dynamic=(None, None, None), viscous=(45.0,) + tuple(m.viscous[1:]))
    return dataclasses.replace(s, mounts=tuple(mounts))


def _maxwell_system():
    """INPUT.2 with a Maxwell (rubber) compression axis on mount1 and a hydraulic one on mount3."""
    s = _hydraulic_only()
    mounts = list(s.mounts)
    mounts[0] = dataclasses.replace(mounts[0], dynamic=(MaxwellMount(k0=160e3, k1=60e3, c1=400.0), None, None))
    return dataclasses.replace(s, mounts=tuple(mounts))


def _cradle_hydro():
    """The cradle example with a hydraulic compression axis on an engine-to-cradle mount (a moving base) and a
    Maxwell fore/aft axis on a cradle-to-ground mount."""
    s = read_input(example_path("v6-diesel-cradle"))
    mounts = list(s.mounts)
    m = mounts[0]
    mounts[0] = dataclasses.replace(m, viscous=(0.0,) + tuple(m.viscous[1:]), structural=(0.0,) + tuple(m.structural[1:]),
                                    dynamic=(HydraulicMount(180e3, 100.0, 60.0, 3000.0, 250e3), None, None))
    c = mounts[4]
    mounts[4] = dataclasses.replace(c, viscous=tuple(c.viscous[:2]) + (0.0,), structural=tuple(c.structural[:2]) + (0.0,),
                                    dynamic=(None, None, MaxwellMount(k0=300e3, k1=100e3, c1=500.0)))
    return dataclasses.replace(s, mounts=tuple(mounts))


# ---- the MJCF carries the lumped models -------------------------------------------------------------------

def test_mjcf_carries_fluid_body_joint_and_tendons(tmp_path):
    s = _hydro_example()
    out = tmp_path / "hydro.xml"
    r = subprocess.run([sys.executable, "-m", "engsim", "mjcf", "--example", "v6-diesel-hydro-table", "-o", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "mount2.compression has a measured table" in r.stderr  # the table: said, written at its reference rate
    root = ET.parse(out).getroot()
    bodies = {b.get("name"): b for b in root.iter("body")}
    tendons = {t.get("name"): t for t in root.iter("spatial")}
    for i in (0, 2):  # mount1, mount3: hydraulic compression
        m = s.mounts[i]
        hm = m.dynamic[0]
        b = bodies[f"{m.name}_compression_fluid"]
        assert b.get("gravcomp") == "1"  # the fluid mass carries no weight
        assert float(b.find("inertial").get("mass")) == hm.m_f
        joints = b.findall("joint")
        assert len(joints) == 1 and joints[0].get("type") == "slide"  # moves only along the axis
        axis = np.array(joints[0].get("axis").split(), float)
        assert np.allclose(axis, m.rotation[:, 0], atol=1e-15)  # the mount's compression axis
        assert float(joints[0].get("damping")) == hm.c_f  # the track damping, fluid to base (ground)
        assert float(tendons[f"{m.name}_compression_bulge"].get("stiffness")) == hm.k_f
        main = tendons[f"{m.name}_compression"]
        assert float(main.get("stiffness")) == hm.k_r and float(main.get("damping")) == hm.c_r
        # the bulge tendon runs from the fluid body's anchor to the carried site
        sites = [e.get("site") for e in tendons[f"{m.name}_compression_bulge"].iter("site")]
        assert sites == [f"{m.name}_compression_bulge_anchor", f"{m.name}_site"]
    assert float(tendons["mount2_compression"].get("stiffness")) == s.mounts[1].rates[0]
    # plain MuJoCo reads it: same sizes and the same dynamics as the model engsim builds in memory
    plain = mujoco.MjModel.from_xml_path(str(out))
    built = mjcf.build_model(s, dynamic=True, geometry=None)
    assert plain.nv == built.nv == 6 + 2
    m_p, c_p, k_p = hydro.linearize_enlarged(plain, s)
    m_b, c_b, k_b = hydro.linearize_enlarged(built, s)
    for a, b in ((m_p, m_b), (c_p, c_b), (k_p, k_b)):
        assert np.linalg.norm(a - b) <= 1e-9 * np.linalg.norm(b)


def _rel(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


@pytest.mark.parametrize("which", ["hydraulic", "maxwell", "cradle"])
def test_linearized_enlarged_system_equals_analytic(which):
    system = {"hydraulic": _hydraulic_only, "maxwell": _maxwell_system, "cradle": _cradle_hydro}[which]()
    model = mjcf.build_model(system, dynamic=True, visual=False)
    m, c, k = hydro.linearize_enlarged(model, system)
    es = ds.enlarged_system(system, "viscous")
    # the analytic Maxwell node is massless; MuJoCo's carries the (tiny) node mass: compare M without it and
    # check that mass on its own
    mass = es.mass.copy()
    node = np.flatnonzero(es.massless)
    assert np.all(np.abs(m[np.ix_(node, np.arange(len(m)))]) <= np.abs(np.diag(m))[node, None] * (1 + 1e-12))
    mass[node, node] = np.diag(m)[node]
    assert _rel(m, mass) <= LINEAR_RTOL
    assert _rel(c, es.damping) <= LINEAR_RTOL
    assert _rel(k, es.stiffness) <= LINEAR_RTOL
    for q in node:  # a node's mass is small against the band: its resonance with k1 lies far above 1 kHz
        ax = es.axes[q - es.n_body_dof]
        assert np.sqrt(ax.model.k1 / m[q, q]) / (2 * np.pi) > 10 * hydro.BAND_HZ


# ---- the Maxwell node -----------------------------------------------------------------------------------

def test_maxwell_node_effect_in_band_below_1e_4():
    """The Maxwell node's mass, as MuJoCo builds it, changes k*(f) by less than 1e-4 up to the band's top: from
    MuJoCo's own linearized matrices of a one-mount rig, the axis's driving-point stiffness and base force
    against the massless closed form ``k0 + k1 i w c1 / (k1 + i w c1)``."""
    s = _maxwell_system()
    model = mjcf.build_model(s, dynamic=True, visual=False)
    m, c, k = hydro.linearize_enlarged(model, s)
    nd = 6
    q = nd + 0  # mount1's node: the first internal DOF
    mx = s.mounts[0].dynamic[0]
    node_mass = m[q, q]
    assert node_mass > 0
    f = np.linspace(0.5, hydro.BAND_HZ, 400)
    w = 2 * np.pi * f
    # condense MuJoCo's node equation (its row of M, C, K) for a unit deflection along the axis, base at rest:
    # (k_qq + i w c_qq - w^2 m_qq) z = -k_qx x  with x the body motion giving a unit deflection
    a = s.mounts[0].rotation[:, 0]
    offset = np.array(s.mounts[0].position) - np.array(s.body.cg)
    g = np.concatenate([a, np.cross(offset, a)])  # body DOF -> deflection along the axis (small rotations)
    x = g / (g @ g)  # a body motion with unit deflection
    kx = k[q, :nd] @ x
    z = -kx / (k[q, q] + 1j * w * c[q, q] - w ** 2 * node_mass)
    carried = mx.k0 + mx.k1 * (1 - z)  # carried-side force per unit deflection with MuJoCo's node
    base = mx.k0 + 1j * w * c[q, q] * z  # base-side force (the c1 damper's reaction)
    exact = mx.k0 + mx.k1 * 1j * w * mx.c1 / (mx.k1 + 1j * w * mx.c1)
    assert np.max(np.abs(carried / exact - 1)) < NODE_EFFECT_MAX
    assert np.max(np.abs(base / exact - 1)) < NODE_EFFECT_MAX
    # and not vanishingly small: the node is a real mass, its effect measurable (so the test can fail)
    assert np.max(np.abs(carried / exact - 1)) > 1e-7


# ---- rational fit of the peak ---------------------------------------------------------------------------

@pytest.mark.parametrize("model", [HydraulicMount(180e3, 100.0, 60.0, 3000.0, 250e3),
                                   HydraulicMount(200e3, 0.0, 60.0, 2600.0, 440e3),
                                   MaxwellMount(154e3, 48e3, 356.0)])
def test_rational_fit_through_dwell_points_recovers_the_peak(model):
    """Exact k*(f) at 12 dwell-spaced points: the fit of the model's order is exact, so its loss-angle peak is the
    analytic side's (loss_peak_hz) to the refinement's tolerance."""
    order = 2 if isinstance(model, HydraulicMount) else 1
    peak = ds.loss_peak_hz(model, 0.5, 60.0 if order == 2 else 1e3)
    assert peak is not None
    f = np.geomspace(peak / 2, peak * 2, 12)  # 12 points, the dwell's spacing
    fit = hydro.fit_rational(f, model.complex_stiffness(f), order)
    assert abs(hydro.rational_peak(fit, f.min(), f.max()) / peak - 1) < 1e-6


# ---- the dwell -------------------------------------------------------------------------------------------

def test_dwell_refuses_a_table_without_fit_tables():
    with pytest.raises(SimulationError, match="mount2.compression has a measured dynamic-stiffness table.*"
                                              r'fit_tables="hydraulic"'):
        hydro.dwell_check(_hydro_example())


def test_dwell_passes_and_fails_for_5_percent_wrong_fluid_mass():
    """The hydraulic axes on RK4 at 1 ms: the dwell check passes with the model's fluid masses and FAILS when the
    MuJoCo side alone has 5 percent more or less fluid mass."""
    s = _hydraulic_only()
    ok = hydro.dwell_check(s)
    assert ok.passed, ok
    assert len(ok.frequencies_hz) >= 10
    assert ok.integrator == "RK4" and ok.timestep == 1e-3
    peaks = [p.analytic_peak_hz for p in ok.peaks]
    assert min(ok.frequencies_hz) < min(peaks) and max(ok.frequencies_hz) > max(peaks)  # spans the peak
    assert ok.worst_amplitude_rel_error < 0.1 * hydro.DWELL_AMPLITUDE_RTOL
    assert ok.worst_phase_error_deg < 0.1 * hydro.DWELL_PHASE_TOL_DEG
    assert ok.worst_peak_rel_error < 0.1 * hydro.PEAK_RTOL
    # the reference of the forces is the analytic side's K*(w) response (independent of hydro's fit)
    exc_load = np.zeros(6)
    exc_load[4] = 1.0  # torque:crank = unit torque about Y for INPUT.2
    _, forces = ds.direct_response(s, exc_load, ok.frequencies_hz, "viscous")
    rot = np.array([m.rotation for m in s.mounts])
    local = np.abs(np.einsum("nji,fnj->fni", rot, forces)).reshape(len(ok.frequencies_hz), -1)
    amps = np.array([p.analytic_amplitude for p in ok.points]).reshape(local.shape)  # frequency, mount, axis
    ratio = amps / local  # one load scale per frequency (largest body DOF = the run's amplitude)
    assert np.allclose(ratio, ratio[:, :1], rtol=1e-9)
    for scale in (1.05, 0.95):
        bad = hydro.dwell_check(s, mass_scale=scale)
        assert not bad.passed
        assert bad.worst_peak_rel_error > hydro.PEAK_RTOL  # the track resonance moves by about 2.5 percent
        assert bad.worst_amplitude_rel_error > hydro.DWELL_AMPLITUDE_RTOL


@pytest.mark.slow
def test_verify_frf_on_the_bundled_example_with_fitted_table():
    """engsim verify --frf on the bundled v6-diesel-hydro: without --fit-tables the table is named and the check
    is not completed (exit 1); with --fit-tables maxwell it passes, JSON without NaN."""
    r = subprocess.run([sys.executable, "-m", "engsim", "verify", "--example", "v6-diesel-hydro-table", "--frf"],
                       capture_output=True, text=True)
    assert r.returncode == 1
    assert "tables are not time-domain models" in r.stderr and r.stderr.count("\n") >= 1
    r = subprocess.run([sys.executable, "-m", "engsim", "verify", "--example", "v6-diesel-hydro-table", "--fit-tables",
                        "maxwell"], capture_output=True, text=True)
    assert r.returncode == 2 and "--fit-tables" in r.stderr
    r = subprocess.run([sys.executable, "-m", "engsim", "verify", "--example", "v6-diesel-hydro-table", "--frf",
                        "--fit-tables", "maxwell", "--json"], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "NaN" not in r.stdout and "Infinity" not in r.stdout
    out = json.loads(r.stdout)
    d = out["frf"]
    assert d["kind"] == "dwell" and d["passed"]
    assert len(d["frequencies_hz"]) >= 10
    assert [f["axis"] for f in d["fitted_tables"]] == ["mount2.compression"]
    assert {(p["mount"], p["axis"], p["model"]) for p in d["peaks"]} == {
        ("mount1", "compression", "hydraulic"), ("mount2", "compression", "maxwell"),
        ("mount3", "compression", "hydraulic")}
    for p in d["peaks"]:
        assert abs(p["rel_error"]) <= 1e-2
    judged = [p for p in d["points"] if p["judged"]]
    assert max(abs(p["amplitude_rel_error"]) for p in judged) <= 1e-2
    assert max(abs(p["phase_error_deg"]) for p in judged) <= 1.0


@pytest.mark.slow
def test_dwell_on_maxwell_and_hydraulic_axes():
    """A Maxwell axis (its node beyond RK4's limit at 1 ms: the dwell switches to implicitfast and sizes its
    step) and a hydraulic one together pass; a 5 percent fluid-mass error still fails."""
    s = _maxwell_system()
    ok = hydro.dwell_check(s)
    assert ok.passed, [p for p in ok.points if not p.passed][:3]
    assert ok.integrator == "implicitfast" and ok.timestep < 1e-3
    assert any("implicitfast" in n for n in ok.notes)
    assert not hydro.dwell_check(s, mass_scale=1.05).passed


def test_verify_frf_passes_on_the_bundled_hydraulic_example():
    """The issue's done-when: `engsim verify --frf` on the bundled V-6 with hydraulic front mounts (lumped models
    only, so MuJoCo runs them as they are) dwells through both loss-angle peaks and passes, exit 0."""
    r = subprocess.run([sys.executable, "-m", "engsim", "verify", "--example", "v6-diesel-hydro", "--frf", "--json"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    d = json.loads(r.stdout)["frf"]
    assert d["kind"] == "dwell" and d["passed"] and len(d["frequencies_hz"]) >= 10
    assert not d.get("fitted_tables")
    assert {(p["mount"], p["axis"], p["model"]) for p in d["peaks"]} == {
        ("mount1", "compression", "hydraulic"), ("mount3", "compression", "hydraulic")}
    # the dwell spans each peak (the issue: at least 10 frequencies spanning the loss-angle peak)
    for p in d["peaks"]:
        assert min(d["frequencies_hz"]) < p["analytic_peak_hz"] < max(d["frequencies_hz"]), p
        assert abs(p["rel_error"]) <= 1e-2


@pytest.mark.slow  # two dwells of the 12-DOF model: about 20 s on the 2-core machine
def test_dwell_on_a_hydraulic_mount_on_the_cradle_judges_its_forces():
    """The cradle with a hydraulic engine-to-cradle axis (a moving base) and a Maxwell cradle-to-ground axis:
    the dwell runs (before: not completed), every transmitted force agrees with the analytic two-port
    response, the moving-base axis's peak is reported but not judged (F/x there is not k*(f)), and a 5
    percent fluid-mass error fails through the forces alone."""
    s = _cradle_hydro()
    ok = hydro.dwell_check(s)
    assert ok.passed, [p for p in ok.points if not p.passed][:3]
    moving = [p for p in ok.peaks if p.mount == s.mounts[0].name]
    assert len(moving) == 1 and not moving[0].judged and moving[0].passed
    assert any("moving base" in n for n in ok.notes)
    assert all(p.judged for p in ok.peaks if p.mount != s.mounts[0].name)
    # the moving-base mount's own compression force is among the judged points
    assert any(p.judged and p.mount == s.mounts[0].name and p.axis == "compression" for p in ok.points)
    bad = hydro.dwell_check(s, mass_scale=1.05)  # mount1's fluid mass is the model's only one
    assert not bad.passed and bad.worst_amplitude_rel_error > hydro.DWELL_AMPLITUDE_RTOL

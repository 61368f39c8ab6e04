"""Road input: base displacement of ground-based mounts (``--excite base:MOUNT[:AXIS]``), several inputs at once
(superposed), and ``--gain``/``--delay`` per base input.

The expected values are closed forms written here from the equations of motion (a body bouncing on four
identical corners, a two-body quarter car, a hydromount's fluid mass condensed by hand, a rolling body), never from
the code under test; superposition, delay and anti-phase are checked as linear identities between runs.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from engsim import example_path, read_input
from engsim.analysis import frf
from engsim.cli import main
from engsim.errors import OptionError
from engsim.model.system import EngineSystem, HydraulicMount, Mount, RigidBody

#: A closed form against the direct complex solve: both exact; the 6 x 6 (12 x 12) complex solve of a
#: well-conditioned system leaves a few 1e-16 of the response (measured <= 3e-16); the issue pins 1e-12.
CLOSED_RTOL = 1e-12
#: The complex-mode superposition against the closed form: tests/test_frf.py's METHODS_RTOL (<= 2.4e-13
#: measured on its systems, 2e-15 here).
MODAL_RTOL = 1e-12
#: Linear identities between runs (superposition, delay, gain): the same solves summed in another order,
#: round-off of a few ulps of the largest response.
ROUNDOFF = 1e-13
#: A number scaled by 1e-3 before or after its magnitude/phase is taken: a few ulps (relative 2.2e-16 each;
#: 180 degrees' ulp is 2.8e-14).
SCALE_ROUNDOFF = 1e-15
PHASE_ROUNDOFF_DEG = 1e-12

#: Mount axes with compression along +Z (up), lateral along X, fore_aft = compression x lateral = Y.
VERTICAL = ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
CORNERS = ((1, 1), (1, -1), (-1, 1), (-1, -1))
FREQS = np.linspace(0.3, 40.0, 80)
OMEGA = 2 * np.pi * FREQS


def _rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(b)))


def corner_body(m=120.0, k=3.0e4, c=180.0, d=2.5e3, *, a=0.45, b=0.35, z=0.5, lateral=(1.7e4, 2.1e4)):
    """A body on four identical vertical corner mounts at (+-a, +-b) in its C.G.'s plane: bounce decouples."""
    body = RigidBody(mass=m, inertia=np.diag([6.0, 9.0, 11.0]), cg=(0.0, 0.0, z))
    mounts = tuple(Mount(position=(sx * a, sy * b, z), rates=(k,) + lateral, viscous=(c, 0.4 * c, 0.5 * c),
                         structural=(d, 0.3 * d, 0.2 * d), axes=VERTICAL, name=f"corner{i + 1}")
                   for i, (sx, sy) in enumerate(CORNERS))
    return EngineSystem(body=body, mounts=mounts)


def _all_corners(system, prefix="corner"):
    return [frf.parse_excitation(f"base:{prefix}{i + 1}", system) for i in range(4)]


# ---- closed forms ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("method, tol", [("direct", CLOSED_RTOL), ("modal", MODAL_RTOL)])
def test_bounce_on_four_corners_is_the_one_dof_transmissibility(method, tol):
    m, k, c, d = 120.0, 3.0e4, 180.0, 2.5e3
    s = corner_body(m, k, c, d)
    r = frf.frequency_response(s, _all_corners(s), FREQS, method=method)
    ks = k + 1j * d / np.pi + 1j * OMEGA * c  # one corner's complex rate
    x_over_u = 4 * ks / (4 * ks - OMEGA ** 2 * m)  # (K + i w C) / (K - w^2 m + i w C), K = 4 k
    assert _rel(r.cg[:, 2], x_over_u) <= tol
    assert np.max(np.abs(r.cg[:, [0, 1, 3, 4, 5]])) <= tol * np.max(np.abs(x_over_u))  # nothing but bounce
    for j in range(4):  # each corner passes k* (x - u) to the road
        assert _rel(r.mount_forces[:, j, 2], ks * (x_over_u - 1)) <= tol
        assert np.max(np.abs(r.mount_forces[:, j, :2])) <= tol * np.max(np.abs(ks * (x_over_u - 1)))
    assert _rel(r.ground_force[:, 2], 4 * ks * (x_over_u - 1)) <= tol
    # the points move with the body: a corner's position bounces as the C.G.
    rp = frf.frequency_response(s, _all_corners(s), FREQS, points=[frf.parse_point("corner1", s)])
    assert _rel(rp.points[:, 0, 2], x_over_u) <= CLOSED_RTOL


def test_quarter_car_body_and_wheel_match_the_two_dof_equations():
    """Sprung body on four suspension corners on an unsprung plate on four tyre corners, the same road input at
    every tyre: both bodies only bounce, and (per corner) ``ms/4 zs'' = -ks*(zs - zu)``,
    ``mu/4 zu'' = ks*(zs - zu) - kt*(zu - u)``."""
    ms, mu = 1200.0, 160.0
    ks, cs = 2.2e4, 1.5e3  # suspension, per corner
    kt, ct, dt = 2.0e5, 40.0, 1.0e4  # tyre, per corner
    a, b = 1.3, 0.75
    sprung = RigidBody(mass=ms, inertia=np.diag([450.0, 1800.0, 2000.0]), cg=(0.0, 0.0, 0.6), name="engine")
    wheels = RigidBody(mass=mu, inertia=np.diag([60.0, 150.0, 200.0]), cg=(0.0, 0.0, 0.3), name="wheels")
    mounts = []
    for i, (sx, sy) in enumerate(CORNERS):
        mounts.append(Mount(position=(sx * a, sy * b, 0.3), rates=(kt, 0.5 * kt, 0.5 * kt), viscous=(ct, ct, ct),
                            structural=(dt, 0.0, 0.0), axes=VERTICAL, name=f"tyre{i + 1}", between=("ground", "wheels")))
        mounts.append(Mount(position=(sx * a, sy * b, 0.6), rates=(ks, 3 * ks, 3 * ks), viscous=(cs, cs, cs),
                            axes=VERTICAL, name=f"spring{i + 1}", between=("wheels", "engine")))
    s = EngineSystem(body=sprung, bodies=(wheels,), mounts=tuple(mounts))
    r = frf.frequency_response(s, _all_corners(s, "tyre"), FREQS)
    k_s = 4 * (ks + 1j * OMEGA * cs)
    k_t = 4 * (kt + 1j * dt / np.pi + 1j * OMEGA * ct)
    zs, zu = np.empty(len(FREQS), complex), np.empty(len(FREQS), complex)
    for n, w in enumerate(OMEGA):  # [[k_s - w^2 ms, -k_s], [-k_s, k_s + k_t - w^2 mu]] (zs, zu) = (0, k_t u)
        zs[n], zu[n] = np.linalg.solve([[k_s[n] - w ** 2 * ms, -k_s[n]], [-k_s[n], k_s[n] + k_t[n] - w ** 2 * mu]],
                                       [0.0, k_t[n]])
    assert _rel(r.body_displacement("engine")[:, 2], zs) <= CLOSED_RTOL
    assert _rel(r.body_displacement("wheels")[:, 2], zu) <= CLOSED_RTOL
    tyre = [i for i, n in enumerate(r.mount_names) if n.startswith("tyre")]
    assert _rel(r.ground_force[:, 2], k_t * (zu - 1)) <= CLOSED_RTOL
    assert _rel(r.mount_forces[:, tyre[0], 2], k_t / 4 * (zu - 1)) <= CLOSED_RTOL


def test_a_hydromount_under_the_base_input_matches_its_fluid_mass_equations():
    """Four identical hydromounts in compression: per mount, ``m_f q'' = k_f (x - q) - c_f (q' - u') - k_b (q - u)``
    and the body ``m x'' = -4 [(k_r + c_r d/dt)(x - u) + k_f (x - q)]``; the road feels
    ``(k_r + i w c_r)(x - u) + (k_b + i w c_f)(q - u)`` per mount (the fluid mass's inertia is not on the base)."""
    h = dict(k_r=3.0e4, c_r=80.0, m_f=25.0, c_f=1800.0, k_f=9.0e4, k_b=6.0e3)
    m = 120.0
    s = corner_body(m, h["k_r"], 0.0, 0.0)
    mounts = [dataclasses.replace(mt, dynamic=(HydraulicMount(**h), None, None)) for mt in s.mounts]
    s = dataclasses.replace(s, mounts=tuple(mounts))
    r = frf.frequency_response(s, _all_corners(s), FREQS)
    w = OMEGA
    beta = h["k_b"] + 1j * w * h["c_f"]
    den = h["k_f"] + h["k_b"] - h["m_f"] * w ** 2 + 1j * w * h["c_f"]
    rub = h["k_r"] + 1j * w * h["c_r"]
    # q = (k_f x + beta u) / den;  (-w^2 m + 4 rub + 4 k_f (1 - k_f / den)) x = 4 (rub + k_f beta / den) u
    x = 4 * (rub + h["k_f"] * beta / den) / (-w ** 2 * m + 4 * rub + 4 * h["k_f"] * (1 - h["k_f"] / den))
    q = (h["k_f"] * x + beta) / den
    assert _rel(r.cg[:, 2], x) <= CLOSED_RTOL
    assert _rel(r.mount_forces[:, 0, 2], rub * (x - 1) + beta * (q - 1)) <= CLOSED_RTOL


def test_anti_phase_gain_gives_the_roll_closed_form():
    """Left corners +u, right corners -u (``gain -1``): pure roll, ``theta = 4 b k* u / (4 k* b^2 - w^2 I_xx)``."""
    k, c, d, b = 3.0e4, 180.0, 2.5e3, 0.35
    s = corner_body(k=k, c=c, d=d, b=b)
    left = [e for e in _all_corners(s) if s.mounts[[mt.name for mt in s.mounts].index(e.mount)].position[1] > 0]
    right = [dataclasses.replace(e, gain=-1.0) for e in _all_corners(s) if e not in left]
    r = frf.frequency_response(s, left + right, FREQS)
    ks = k + 1j * d / np.pi + 1j * OMEGA * c
    theta = 4 * b * ks / (4 * ks * b ** 2 - OMEGA ** 2 * 6.0)
    assert _rel(r.cg[:, 3], theta) <= CLOSED_RTOL
    assert np.max(np.abs(r.cg[:, [0, 1, 2, 4, 5]])) <= CLOSED_RTOL * np.max(np.abs(theta))
    r_left = frf.frequency_response(s, left, FREQS)
    r_right = frf.frequency_response(s, [dataclasses.replace(e, gain=1.0) for e in right], FREQS)
    assert _rel(r.cg, r_left.cg - r_right.cg) <= ROUNDOFF


# ---- linear identities ----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def v6():
    return read_input(example_path("v6-diesel"))


@pytest.fixture(scope="module")
def v6_hydro():
    return read_input(example_path("v6-diesel-hydro"))


@pytest.mark.parametrize("name", ["v6", "v6_hydro"])
def test_two_inputs_together_are_the_sum_of_each_alone(name, request):
    s = request.getfixturevalue(name)
    one = frf.parse_excitation("base:mount1", s)
    two = dataclasses.replace(frf.parse_excitation("base:mount3:lateral", s), gain=0.7)
    pts = [frf.parse_point("mount2", s)]
    both = frf.frequency_response(s, [one, two], FREQS, points=pts)
    a = frf.frequency_response(s, one, FREQS, points=pts)
    b = frf.frequency_response(s, two, FREQS, points=pts)
    for key in ("cg", "points", "mount_forces", "ground_force"):
        assert _rel(getattr(both, key), getattr(a, key) + getattr(b, key)) <= ROUNDOFF, key


def test_loads_superpose_too(v6):
    t, f = frf.parse_excitation("torque:y", v6), frf.parse_excitation("force:z@mount1", v6)
    both = frf.frequency_response(v6, excitations=[t, f], frequencies_hz=FREQS)
    alone = [frf.frequency_response(v6, e, FREQS) for e in (t, f)]
    assert _rel(both.cg, alone[0].cg + alone[1].cg) <= ROUNDOFF
    assert _rel(both.mount_forces, alone[0].mount_forces + alone[1].mount_forces) <= ROUNDOFF
    assert both.excitation.form == "combined" and not both.is_base_input


@pytest.mark.parametrize("method", ["direct", "modal"])
def test_a_delayed_rear_input_is_the_front_response_plus_the_delayed_rear(method):
    s = corner_body(a=0.55, b=0.3)  # front corner1/2 at +a, rear corner3/4 at -a
    tau = 0.037  # s: wheelbase 1.1 m at 30 m/s
    front = _all_corners(s)[:2]
    rear = _all_corners(s)[2:]
    run = frf.frequency_response(s, front + [dataclasses.replace(e, delay=tau) for e in rear], FREQS, method=method)
    f_only = frf.frequency_response(s, front, FREQS, method=method)
    r_only = frf.frequency_response(s, rear, FREQS, method=method)
    shift = np.exp(-1j * OMEGA * tau)
    assert _rel(run.cg, f_only.cg + shift[:, None] * r_only.cg) <= ROUNDOFF
    assert _rel(run.mount_forces, f_only.mount_forces + shift[:, None, None] * r_only.mount_forces) <= ROUNDOFF
    assert np.max(np.abs(run.cg[:, 4])) > 1e-3 * np.max(np.abs(run.cg[:, 2]))  # the delay pitches the body


def test_direct_and_modal_agree_for_base_inputs(v6):
    inputs = [frf.parse_excitation("base:mount2", v6), frf.parse_excitation("base:mount4:fore_aft", v6)]
    d = frf.frequency_response(v6, inputs, FREQS, method="direct")
    m = frf.frequency_response(v6, inputs, FREQS, method="modal")
    assert _rel(m.cg, d.cg) <= MODAL_RTOL


def test_single_excitation_calls_are_unchanged(v6):
    e = frf.parse_excitation("force:z@mount1", v6)
    r = frf.frequency_response(v6, e, FREQS)
    assert r.excitation is e and r.excitations == (e,) and e.form == "force" and e.axis == "z"
    assert _rel(frf.frequency_response(v6, [e], FREQS).cg, r.cg) == 0.0


# ---- bad input ------------------------------------------------------------------------------------------

def test_library_refusals(v6):
    base = frf.parse_excitation("base:mount1", v6)
    with pytest.raises(OptionError, match="cannot be combined"):
        frf.frequency_response(v6, [base, frf.parse_excitation("torque:y", v6)], FREQS)
    with pytest.raises(OptionError, match="not a base input"):
        frf.with_gains([base], v6, delays={"mount2": 0.1})
    with pytest.raises(OptionError, match="finite"):
        frf.frequency_response(v6, dataclasses.replace(base, delay=math.inf), FREQS)
    with pytest.raises(OptionError, match="non-empty"):
        frf.frequency_response(v6, [], FREQS)
    cradle = read_input(example_path("v6-diesel-cradle"))
    with pytest.raises(OptionError, match="not ground"):
        frf.frequency_response(cradle, frf.BaseInput("mount1"), FREQS)


@pytest.mark.parametrize("argv, pattern", [
    (["--excite", "base:nowhere"], "unknown mount; mounts are mount1"),
    (["--excite", "base:mount1:up"], "the axes are compression, lateral, fore_aft"),
    (["--excite", "base:mount1", "--excite", "torque:y"], "cannot be combined"),
    (["--excite", "torque:y", "--gain", "mount1=2"], "--gain mount1: not a base input"),
    (["--excite", "base:mount1", "--delay", "mount2=0.1"], "--delay mount2: not a base input; the base inputs are "
                                                           "mount1"),
    (["--excite", "base:mount1", "--delay", "mount1"], "expected MOUNT=NUMBER"),
    (["--excite", "base:mount1", "--gain", "mount1=nan"], "expected MOUNT=NUMBER"),
    (["--example", "v6-diesel-cradle", "--excite", "base:mount1"], "its base is the body 'cradle', not ground"),
])
def test_cli_bad_input_is_one_line_and_exit_2(capsys, argv, pattern, tmp_path):
    example = [] if "--example" in argv else ["--example", "v6-diesel"]
    csv = tmp_path / "out.csv"
    assert main(["frf"] + example + argv + ["--n", "5", "--csv", str(csv)]) == 2
    err = capsys.readouterr().err
    assert pattern in err and err.count("\n") == 1 and "Traceback" not in err
    assert not csv.exists()


# ---- the command's outputs ------------------------------------------------------------------------------

def _frf_json(capsys, argv):
    assert main(["frf", "--example", "v6-diesel", "--n", "12", "--json"] + argv) == 0
    return json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"{c} in the JSON"))


def test_json_lists_the_inputs_in_order_and_keeps_the_single_form(capsys, v6):
    one = _frf_json(capsys, ["--excite", "force:z@mount1"])
    assert one["excitation"] == frf.parse_excitation("force:z@mount1", v6).label and one["excited_body"] == "engine"
    assert one["excitations"] == [{"form": "force", "label": one["excitation"], "body": "engine", "mount": None,
                                   "axis": "z", "gain": 1.0, "delay": 0.0}]
    d = _frf_json(capsys, ["--excite", "base:mount3", "--excite", "base:mount1:lateral", "--gain", "mount1=-1",
                           "--delay", "mount1=0.05"])
    assert [(e["form"], e["mount"], e["axis"], e["gain"], e["delay"]) for e in d["excitations"]] == [
        ("base", "mount3", "compression", 1.0, 0.0), ("base", "mount1", "lateral", -1.0, 0.05)]
    assert d["excited_body"] == "engine"
    # per metre in the JSON: the same numbers as the library's (SI) response
    inputs = frf.with_gains([frf.parse_excitation("base:mount3", v6), frf.parse_excitation("base:mount1:lateral", v6)],
                            v6, gains={"mount1": -1.0}, delays={"mount1": 0.05})
    r = frf.frequency_response(v6, inputs, d["frequencies_hz"])
    assert _rel(d["cg_displacement"]["magnitude"], np.abs(r.cg[:, :6])) <= ROUNDOFF


def test_units_mm_give_every_number_per_mm_of_base_motion(capsys, tmp_path):
    argv = ["frf", "--example", "v6-diesel", "--n", "12", "--excite", "base:mount2", "--point", "mount1"]
    out = {}
    for units in ("SI", "mm"):
        csv = tmp_path / f"{units}.csv"
        assert main(argv + ["--units", units, "--csv", str(csv)]) == 0
        text = capsys.readouterr().out
        lines = csv.read_text().splitlines()
        cols = lines[0].split(",")
        out[units] = (text, cols, np.array([[float(v) for v in row.split(",")] for row in lines[1:]]))
    (t_si, c_si, v_si), (t_mm, c_mm, v_mm) = out["SI"], out["mm"]
    assert "PER M OF BASE MOTION" in t_si and "PER MM OF BASE MOTION" in t_mm
    assert c_mm[c_si.index("cg_z_mag")] == "cg_z_mag_mm_per_mm"
    assert c_mm[c_si.index("cg_rx_mag")] == "cg_rx_mag_per_mm"
    assert c_mm[c_si.index("mount1_fz_mag")] == "mount1_fz_mag_per_mm"
    for name, scale in (("cg_z_mag", 1e3 * 1e-3), ("cg_rx_mag", 1e-3), ("mount1_fz_mag", 1e-3),
                        ("ground_fx_mag", 1e-3)):
        i = c_si.index(name)
        np.testing.assert_allclose(v_mm[:, i], scale * v_si[:, i], rtol=1e-15, atol=0)
    phases = [i for i, c in enumerate(c_si) if c.endswith("phase_deg")]
    np.testing.assert_allclose(v_mm[:, phases], v_si[:, phases], rtol=0, atol=PHASE_ROUNDOFF_DEG)

    def ground_peaks(text):
        block = text.split("PEAK FORCE INTO THE GROUND")[1].splitlines()[2:5]
        return np.array([float(line.split()[1]) for line in block])

    def point_peak(text):
        return float(text.split("PEAK POINT RESPONSE")[1].splitlines()[2].split()[1])

    np.testing.assert_allclose(ground_peaks(t_mm), 1e-3 * ground_peaks(t_si), rtol=1e-4)  # 5 printed digits
    np.testing.assert_allclose(point_peak(t_mm), point_peak(t_si), rtol=1e-4)  # mm per mm = m per m


def test_plots_of_a_base_input(tmp_path, capsys):
    assert main(["frf", "--example", "v6-diesel", "--n", "12", "--excite", "base:mount2", "--units", "mm",
                 "--plots", str(tmp_path / "p"), "-o", str(tmp_path / "frf.svg")]) == 0
    svg = (tmp_path / "frf.svg").read_text()
    assert "mm/mm" in svg and "rad/mm" in svg
    assert "N/mm" in (tmp_path / "p" / "mount-forces.svg").read_text()


def test_the_html_report_section_of_a_base_input_is_per_metre(v6):
    """``engsim report --frf base:MOUNT``: the section's units are per metre of base motion (the figures are
    not rendered here: ``plots.figure`` is replaced by a recorder)."""
    from types import SimpleNamespace

    from engsim.analysis.solution import solve
    from engsim.report.html.response import frf_html
    drawn = []
    figures = SimpleNamespace(figure=lambda fn, resp, *a, **k: drawn.append(fn.__name__) or "")
    resp = frf.frequency_response(v6, frf.parse_excitation("base:mount1", v6), FREQS)
    html = frf_html(v6, solve(v6), [resp], SimpleNamespace(damping="both", fmin=0.3, fmax=40.0), figures)
    assert "m/m" in html and "rad/m" in html and "N/m<" in html and "N/N" not in html
    assert drawn == ["plot_frf", "plot_mount_forces"]

"""Forced response of several bodies: the engine on its mounts on a cradle on
ground mounts.  Expected values come from matrices and transforms built here,
from the mount and body data alone (not from engsim.analysis.linear)."""

from __future__ import annotations

import csv
import dataclasses
import json

import numpy as np
import pytest

import engsim
from engsim.analysis import frf
from engsim.cli import main
from engsim.errors import OptionError
from engsim.model.system import EngineSystem, Mount, RigidBody
from engsim.report import frf as frf_report
from engsim.report import plots

#: direct solve vs complex-mode superposition: both exact in exact arithmetic;
#: measured <= 1.4e-13 of the largest response for the 12-DOF cradle example
#: (the modal eigen-solve is done in mass-normalized, time-scaled coordinates)
METHODS_RTOL = 1e-12
#: Z^-1 of a complex symmetric Z is symmetric; the direct solve's round-off is
#: ~cond(Z) * eps (measured <= 3e-15 relative)
RECIPROCITY_RTOL = 1e-12
#: a static solve against an independent assembly of K: round-off of two
#: 12x12 solves with cond(K) ~ 1e4 (measured ~1e-15 relative)
STATIC_RTOL = 1e-11
#: Newton's second law summed over the bodies (mount forces between two
#: bodies cancel) is an identity of the linear model; round-off of sums of
#: terms of the size of the largest one (measured ~1e-14 relative)
BALANCE_RTOL = 1e-10
#: ground mounts 1e6 times stiffer hold the cradle still to ~k_engine / k_ground
#: (measured 5.6e-6 of the single-body response with both dampings, 2.8e-5
#: viscous only, at any frequency)
STIFF_GROUND_RTOL = 1e-4
#: a cradle F times heavier moves by ~F_mount / (F m w^2): the error of the
#: engine's response is first order in 1 / F (measured 6.9e-4 at F = 1e6 and
#: 6.9e-6 at F = 1e8 over 1..60 Hz, viscous damping the worst)
HEAVY_RTOL = 1e-4
#: the same products summed in another order (relative to the largest entry)
ROUNDOFF = 1e-13


@pytest.fixture(scope="module")
def cradle():
    """The bundled 2-body example: engine on four mounts on a 35 kg cradle on six ground mounts."""
    return engsim.read_input(engsim.example_path("v6-diesel-cradle"))


@pytest.fixture(scope="module")
def v6():
    return engsim.read_input(engsim.example_path("v6-diesel"))


def own_two_body(v6, cradle_mass=30.0):
    """The thesis engine, its mounts between cradle and engine, plus a cradle of our own on four ground mounts
    (with viscous and structural damping, tilted axes: no symmetry to hide behind)."""
    eng = [dataclasses.replace(m, between=("cradle", "engine")) for m in v6.mounts]
    ground = [Mount(position=pos, rates=(3.0e5, 2.0e5, 5.0e5), angles_deg=ang, viscous=(60.0, 40.0, 90.0),
                    structural=(2.0e4, 1.5e4, 3.0e4), name=f"g{i}", between=("ground", "cradle"))
              for i, (pos, ang) in enumerate([((1.1, -0.55, 0.5), (0, 10, 0)), ((1.1, 0.55, 0.5), (0, -10, 5)),
                                              ((2.1, -0.5, 0.35), (5, 0, 0)), ((2.1, 0.5, 0.35), (0, 0, -5))])]
    body = RigidBody(name="cradle", mass=cradle_mass, cg=(1.62, 0.02, 0.42),
                     inertia=[[4.0, 0.1, 0.6], [0.1, 5.5, 0.0], [0.6, 0.0, 8.5]])
    return EngineSystem(body=v6.body, mounts=tuple(eng + ground), bodies=(body,), gravity=v6.gravity)


# --- an independent assembly, from the model data alone ---------------------------------------------------------

def skew(p):
    x, y, z = p
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def body_block(system, name):
    return 6 * [b.name for b in system.all_bodies].index(name)


def point_map(system, name, p):
    """(3, 6n): translation of global point p moving with body ``name`` (u = t + theta x r)."""
    t = np.zeros((3, 6 * system.n_bodies))
    j = body_block(system, name)
    r = np.asarray(p, float) - np.array(system.get_body(name).cg)
    t[:, j:j + 3] = np.eye(3)
    t[:, j + 3:j + 6] = -skew(r)
    return t


def relative_map(system, mount):
    g = point_map(system, mount.carried, mount.position)
    if mount.base != "ground":
        g = g - point_map(system, mount.base, mount.position)
    return g


def assembled(system, tensor):
    return sum(relative_map(system, m).T @ getattr(m, tensor) @ relative_map(system, m) for m in system.mounts)


def mass(system):
    out = np.zeros((6 * system.n_bodies,) * 2)
    for i, b in enumerate(system.all_bodies):
        out[6 * i:6 * i + 3, 6 * i:6 * i + 3] = b.mass * np.eye(3)
        out[6 * i + 3:6 * i + 6, 6 * i + 3:6 * i + 6] = np.array(b.inertia)
    return out


def load(system, name, direction, point=None, torque=False):
    """Generalized force of a unit force along ``direction`` at ``point`` on body ``name`` (or a unit torque)."""
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    f = np.zeros(6 * system.n_bodies)
    j = body_block(system, name)
    if torque:
        f[j + 3:j + 6] = d
    else:
        r = np.asarray(point, float) - np.array(system.get_body(name).cg)
        f[j:j + 3] = d
        f[j + 3:j + 6] = np.cross(r, d)
    return f


# --- parsing ------------------------------------------------------------------------------------------------------

def test_excitation_syntax_on_any_body(cradle):
    cg_e, cg_c = np.array(cradle.body.cg), np.array(cradle.get_body("cradle").cg)
    m1 = cradle.mounts[0].position
    c1 = next(m for m in cradle.mounts if m.name == "cradle1").position
    cases = {
        "torque:y": load(cradle, "engine", (0, 1, 0), torque=True),
        "torque:y@engine": load(cradle, "engine", (0, 1, 0), torque=True),
        "torque:1,0,1@cradle": load(cradle, "cradle", (1, 0, 1), torque=True),
        "force:z": load(cradle, "engine", (0, 0, 1), cg_e),
        "force:z@cg": load(cradle, "engine", (0, 0, 1), cg_e),
        "force:z@1.9,-0.2,0.41": load(cradle, "engine", (0, 0, 1), (1.9, -0.2, 0.41)),
        "force:x@mount1": load(cradle, "engine", (1, 0, 0), m1),  # the carried side of mount1: the engine
        "force:x@cradle1": load(cradle, "cradle", (1, 0, 0), c1),  # the carried side of cradle1: the cradle
        "force:x@cradle:mount1": load(cradle, "cradle", (1, 0, 0), m1),  # mount1's base side
        "force:y@cradle": load(cradle, "cradle", (0, 1, 0), cg_c),
        "force:y@cradle:cg": load(cradle, "cradle", (0, 1, 0), cg_c),
        "force:0,1,1@cradle:1.7,0.3,0.4": load(cradle, "cradle", (0, 1, 1), (1.7, 0.3, 0.4)),
        "force:z@engine:1.9,-0.2,0.41": load(cradle, "engine", (0, 0, 1), (1.9, -0.2, 0.41)),
    }
    for text, expected in cases.items():
        exc = frf.parse_excitation(text, cradle)
        np.testing.assert_allclose(exc.vector, expected, rtol=0, atol=1e-15, err_msg=text)
        loaded = "cradle" if "cradle" in text else "engine"
        assert exc.body == loaded
        np.testing.assert_array_equal(exc.wrench, expected.reshape(2, 6)[0 if loaded == "engine" else 1])
    assert frf.parse_excitation("force:x@cradle1", cradle).label == "unit force along x at cradle1 on cradle"


def test_points_on_any_body(cradle):
    c = cradle.get_body("cradle")
    m1 = cradle.mounts[0]
    assert frf.parse_point("mount1", cradle) == ("mount1", pytest.approx(np.array(m1.position)), "engine")
    p = frf.parse_point("cradle:mount1", cradle)
    assert (p.label, p.body) == ("cradle:mount1", "cradle") and np.allclose(p.position, m1.position)
    p = frf.parse_point("cradle", cradle)
    assert p.body == "cradle" and np.allclose(p.position, c.cg)
    p = frf.parse_point(" cradle : 1, 2, 3 ", cradle)
    assert p.body == "cradle" and np.allclose(p.position, [1, 2, 3])
    p = frf.parse_point("1,2,3", cradle)
    assert p.body == "engine" and p.label == "1,2,3"


@pytest.mark.parametrize("call, pattern", [
    (lambda s: frf.parse_excitation("torque:y@mount1", s), "acts on the rigid body as a whole"),
    (lambda s: frf.parse_excitation("torque:y@1,2,3", s), "acts on the rigid body as a whole"),
    (lambda s: frf.parse_excitation("force:x@wheel:1,2,3", s), "no body 'wheel'"),
    (lambda s: frf.parse_excitation("force:x@cradle:1,2", s), r"unknown point 'cradle:1,2' \(after 'cradle:'\)"),
    (lambda s: frf.parse_point("engine:cradle1", s), "mount cradle1 joins ground and cradle, not engine"),
    (lambda s: frf.parse_point("cradle:nowhere", s), "unknown point 'cradle:nowhere'"),
    (lambda s: frf.frequency_response(s, frf.Excitation(np.ones(7), "bad"), [1.0]), "expected 12 generalized forces"),
    (lambda s: frf.frequency_response(s, frf.parse_excitation("torque:y", s), [1.0], points=[("p", (0, 0, 0), "wheel")]),
     "unknown body 'wheel'"),
    (lambda s: frf.frequency_response(s, frf.parse_excitation("torque:y", s), [1.0]).body_displacement("wheel"),
     "unknown body 'wheel'"),
])
def test_bad_requests_are_option_errors(cradle, call, pattern):
    with pytest.raises(OptionError, match=pattern) as info:
        call(cradle)
    assert "\n" not in str(info.value)


def test_a_six_vector_is_a_load_on_the_engine(cradle):
    six = frf.Excitation(np.array([0, 0, 1.0, 0.2, 0, 0]), "six")
    full = frf.Excitation(np.concatenate([six.vector, np.zeros(6)]), "full")
    f = [2.0, 7.0]
    np.testing.assert_array_equal(frf.frequency_response(cradle, six, f).cg, frf.frequency_response(cradle, full, f).cg)


# --- the two methods ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("damping", ["both", "viscous", "structural"])
@pytest.mark.parametrize("excite", ["torque:y", "force:z@mount1", "torque:x@cradle", "force:x@cradle:1.7,0.3,0.4"])
@pytest.mark.parametrize("which", ["example", "own"])
def test_direct_and_modal_agree(cradle, v6, which, excite, damping):
    s = cradle if which == "example" else own_two_body(v6)
    exc = frf.parse_excitation(excite, s)
    f = frf.frequency_grid(0.0, 100, n=400)
    pts = [frf.parse_point(p, s) for p in ("cradle:mount2", "1.8,0.1,0.5", "cradle")]
    a = frf.frequency_response(s, exc, f, damping=damping, points=pts)
    b = frf.frequency_response(s, exc, f, damping=damping, points=pts, method="modal")
    for name in ("cg", "points", "mount_forces", "ground_force"):
        x, y = getattr(a, name), getattr(b, name)
        assert np.abs(x - y).max() <= METHODS_RTOL * np.abs(x).max(), name


# --- reciprocity, statics, balance ----------------------------------------------------------------------------------

@pytest.mark.parametrize("damping", ["both", "viscous", "structural"])
def test_reciprocity_between_bodies(cradle, damping):
    a, b = "1.8,0.1,0.5", "cradle:1.7,-0.3,0.4"  # A on the engine, B on the cradle
    f = [0.0, 4.3, 11.0, 37.0, 72.7]
    r_ab = frf.frequency_response(cradle, frf.parse_excitation(f"force:x@{a}", cradle), f, damping=damping,
                                  points=[frf.parse_point(b, cradle)])
    r_ba = frf.frequency_response(cradle, frf.parse_excitation(f"force:z@{b}", cradle), f, damping=damping,
                                  points=[frf.parse_point(a, cradle)])
    x, y = r_ab.points[:, 0, 2], r_ba.points[:, 0, 0]
    np.testing.assert_allclose(x, y, rtol=0, atol=RECIPROCITY_RTOL * np.abs(x).max())
    # torque on one body, rotation of the other (statically zero here: compared against the largest value)
    t_e = frf.frequency_response(cradle, frf.parse_excitation("torque:y", cradle), f, damping=damping)
    t_c = frf.frequency_response(cradle, frf.parse_excitation("torque:x@cradle", cradle), f, damping=damping)
    x, y = t_e.body_displacement("cradle")[:, 3], t_c.body_displacement("engine")[:, 4]
    assert np.abs(x).max() > 1e-8  # a real coupling to compare
    np.testing.assert_allclose(x, y, rtol=0, atol=RECIPROCITY_RTOL * np.abs(x).max())


@pytest.mark.parametrize("damping", ["none", "both"])
@pytest.mark.parametrize("excite, body, direction, point", [
    ("force:z@cradle:1.7,0.3,0.4", "cradle", (0, 0, 1), (1.7, 0.3, 0.4)),
    ("force:1,1,0@mount3", "engine", (1, 1, 0), None),
])
def test_static_limit(cradle, v6, damping, excite, body, direction, point):
    s = own_two_body(v6)
    point = point if point is not None else next(m for m in s.mounts if m.name == "mount3").position
    f_gen = load(s, body, direction, point)
    k = assembled(s, "stiffness_tensor")
    if damping == "both":
        k = k + 1j * assembled(s, "structural_tensor") / np.pi  # at w = 0 viscous damping has no force
    expected = np.linalg.solve(k, f_gen)
    for method in ("direct", "modal"):
        r = frf.frequency_response(s, frf.parse_excitation(excite, s), [0.0], damping=damping, method=method)
        np.testing.assert_allclose(r.cg[0], expected, rtol=0, atol=STATIC_RTOL * np.abs(expected).max())
    # and the limit f -> 0 is continuous: at 1e-6 Hz the inertia and viscous terms are ~1e-10 of K
    r = frf.frequency_response(s, frf.parse_excitation(excite, s), [1e-6], damping=damping)
    np.testing.assert_allclose(r.cg[0], expected, rtol=0, atol=1e-8 * np.abs(expected).max())


def test_mount_forces_from_the_relative_motion(cradle):
    f = np.array([0.0, 3.0, 9.0, 40.0])
    w = 2 * np.pi * f
    exc = frf.parse_excitation("force:y@cradle:1.7,0.3,0.4", cradle)
    r = frf.frequency_response(cradle, exc, f, points=[frf.parse_point("cradle:mount1", cradle),
                                                       frf.parse_point("mount1", cradle)])
    for i, m in enumerate(cradle.mounts):
        u = np.einsum("ia,fa->fi", relative_map(cradle, m), r.cg)
        dyn = m.stiffness_tensor + 1j * m.structural_tensor / np.pi + 1j * w[:, None, None] * m.viscous_tensor
        expected = np.einsum("fij,fj->fi", dyn, u)
        np.testing.assert_allclose(r.mount_forces[:, i], expected, rtol=0, atol=ROUNDOFF * np.abs(expected).max())
    # the two ends of mount1 as points: their difference is mount1's relative motion
    expected = np.einsum("ia,fa->fi", relative_map(cradle, cradle.mounts[0]), r.cg)
    np.testing.assert_allclose(r.points[:, 1] - r.points[:, 0], expected, rtol=0,
                               atol=ROUNDOFF * np.abs(expected).max())
    on_ground = [i for i, m in enumerate(cradle.mounts) if m.base == "ground"]
    assert len(on_ground) == 6
    np.testing.assert_allclose(r.ground_force, r.mount_forces[:, on_ground].sum(axis=1), rtol=1e-15)


@pytest.mark.parametrize("damping", ["none", "viscous", "structural", "both"])
@pytest.mark.parametrize("excite", ["force:1,2,3@cradle:1.7,0.3,0.4", "torque:y", "force:z@mount2"])
def test_force_and_moment_balance(cradle, damping, excite):
    """The ground sees the applied load plus the bodies' inertia forces (exactly, at every frequency);
    at f = 0 exactly the applied force and its moment."""
    o = np.array([0.3, -1.0, 2.0])  # any point
    exc = frf.parse_excitation(excite, cradle)
    f = np.array([0.0, 0.01, 2.0, 6.1, 30.0, 70.0])
    w2 = (2 * np.pi * f) ** 2
    r = frf.frequency_response(cradle, exc, f, damping=damping)
    applied_f = np.zeros(3)
    applied_m = np.zeros(3)
    inertia_f = np.zeros((len(f), 3), complex)
    inertia_m = np.zeros((len(f), 3), complex)
    for i, b in enumerate(cradle.all_bodies):
        fb, tb = exc.vector[6 * i:6 * i + 3], exc.vector[6 * i + 3:6 * i + 6]
        c = np.array(b.cg) - o
        applied_f += fb
        applied_m += tb + np.cross(c, fb)
        x, th = r.cg[:, 6 * i:6 * i + 3], r.cg[:, 6 * i + 3:6 * i + 6]
        inertia_f += w2[:, None] * b.mass * x
        inertia_m += w2[:, None] * (th @ np.array(b.inertia).T + np.cross(c, b.mass * x))
    ground = [(np.array(m.position) - o, i) for i, m in enumerate(cradle.mounts) if m.base == "ground"]
    moment = sum(np.cross(p, r.mount_forces[:, i]) for p, i in ground)
    scale_f = max(np.abs(r.ground_force).max(), np.abs(inertia_f).max(), 1.0)
    scale_m = max(np.abs(moment).max(), np.abs(inertia_m).max(), 1.0)
    np.testing.assert_allclose(r.ground_force, applied_f + inertia_f, rtol=0, atol=BALANCE_RTOL * scale_f)
    np.testing.assert_allclose(moment, applied_m + inertia_m, rtol=0, atol=BALANCE_RTOL * scale_m)
    # the static limit: the ground carries the load itself
    np.testing.assert_allclose(r.ground_force[0], applied_f, rtol=0, atol=BALANCE_RTOL)
    np.testing.assert_allclose(moment[0], applied_m, rtol=0, atol=BALANCE_RTOL)
    # at 0.01 Hz (1/400 of the first mode) the inertia share is ~(f / f1)^2 of the applied load
    if np.any(applied_f):
        assert np.linalg.norm(r.ground_force[1] - applied_f) < 1e-4 * np.linalg.norm(applied_f)


# --- limits that give back the engine alone on its mounts -----------------------------------------------------------

def _engine_errors(single, double, excite, f, damping, ground=False):
    p1 = [frf.parse_point(p, single) for p in ("mount2", "1.8,0.1,0.5")]
    p2 = [frf.parse_point(p, double) for p in ("mount2", "1.8,0.1,0.5")]
    r1 = frf.frequency_response(single, frf.parse_excitation(excite, single), f, damping=damping, points=p1)
    r2 = frf.frequency_response(double, frf.parse_excitation(excite, double), f, damping=damping, points=p2)
    engine_mounts = [i for i, m in enumerate(double.mounts) if m.carried == "engine"]

    def rel(a, b):  # at each frequency, relative to the single-body response
        a, b = a.reshape(len(f), -1), b.reshape(len(f), -1)
        return float(np.max(np.linalg.norm(a - b, axis=1) / np.linalg.norm(b, axis=1)))
    out = {"cg": rel(r2.body_displacement("engine"), r1.cg), "points": rel(r2.points, r1.points),
           "mount_forces": rel(r2.mount_forces[:, engine_mounts], r1.mount_forces)}
    if ground:  # a cradle held still passes on to the ground what the engine mounts put into it (relative to
        # the largest value: for a torque the net force vanishes at 0 Hz)
        out["ground"] = float(np.abs(r2.ground_force - r1.ground_force).max() / np.abs(r1.ground_force).max())
    return out


@pytest.mark.parametrize("damping", ["both", "viscous", "structural"])
def test_stiff_cradle_mounts_give_back_the_engine_alone(cradle, v6, damping):
    stiff = dataclasses.replace(cradle, mounts=tuple(
        m if m.base != "ground" else dataclasses.replace(m, rates=tuple(1e6 * k for k in m.rates))
        for m in cradle.mounts))
    f = np.concatenate([[0.0], frf.frequency_grid(0.5, 60, n=240)])
    for excite in ("torque:y", "force:z@mount1", "force:x@1.8,0.1,0.5"):
        err = _engine_errors(v6, stiff, excite, f, damping, ground=True)
        assert max(err.values()) <= STIFF_GROUND_RTOL, (excite, err)


@pytest.mark.parametrize("damping", ["both", "viscous", "structural"])
def test_heavy_cradle_gives_back_the_engine_alone(cradle, v6, damping):
    """Above the (then very low) cradle modes a heavy cradle stands still: the error is first order in 1/mass."""
    c = cradle.get_body("cradle")
    f = frf.frequency_grid(1.0, 60, n=240)
    errs = {}
    for factor in (1e6, 1e8):
        heavy = dataclasses.replace(cradle, bodies=(dataclasses.replace(
            c, mass=c.mass * factor, inertia=np.array(c.inertia) * factor),))
        errs[factor] = _engine_errors(v6, heavy, "force:x@1.8,0.1,0.5", f, damping)
    assert max(errs[1e8].values()) <= HEAVY_RTOL, errs
    for key in errs[1e6]:
        assert 50 < errs[1e6][key] / errs[1e8][key] < 200, (key, errs)  # 1/mass: a factor 100


def test_single_body_outputs(v6):
    """The engine alone: every new output reduces to the old one."""
    r = frf.frequency_response(v6, frf.parse_excitation("force:z@mount1", v6), [0.0, 5.0, 20.0])
    assert r.cg.shape == (3, 6) and r.body_names == ("engine",) and len(r.dof_names) == 6
    np.testing.assert_array_equal(r.body_displacement("engine"), r.cg)
    np.testing.assert_array_equal(r.ground_force, r.mount_forces.sum(axis=1))
    np.testing.assert_allclose(r.ground_force[0], [0, 0, 1], atol=1e-12)


# --- idle shake -----------------------------------------------------------------------------------------------------

def test_idle_shake_two_bodies(cradle):
    i = frf.idle_shake(cradle, rpm=750, cylinders=6, amplitude=[100, 30, 10])
    nat = engsim.solve(cradle).frequencies_hz
    assert len(nat) == 12
    np.testing.assert_allclose(i.natural_hz, nat, rtol=1e-12)
    np.testing.assert_allclose(i.ratio, 37.5 / nat, rtol=1e-12)
    np.testing.assert_array_equal(i.isolated, 37.5 / nat > np.sqrt(2))
    # the cradle modes (36.7 Hz and up) sit near and above the firing frequency: not isolated
    assert not i.isolated.all() and i.isolated[:6].all()
    assert i.margin == pytest.approx(37.5 / nat.max() / np.sqrt(2), rel=1e-12)
    unit = frf.frequency_response(cradle, frf.parse_excitation("torque:y", cradle), i.harmonics_hz)
    assert i.mount_forces.shape == (3, 10, 3) and i.cg.shape == (3, 12)
    np.testing.assert_allclose(i.mount_forces, unit.mount_forces * np.array([100, 30, 10])[:, None, None], rtol=1e-12)
    np.testing.assert_allclose(i.ground_force, unit.ground_force * np.array([100, 30, 10])[:, None], rtol=1e-12)
    assert i.mount_names == tuple(m.name for m in cradle.mounts)


# --- reports, plots, CLI --------------------------------------------------------------------------------------------

def test_report_text_and_dict(cradle):
    r = frf.frequency_response(cradle, frf.parse_excitation("torque:y", cradle), frf.frequency_grid(1, 50, n=50),
                               points=[frf.parse_point("cradle:mount1", cradle)])
    cm = frf.damped_modes(cradle)
    idle = frf.idle_shake(cradle, rpm=750, cylinders=6, amplitude=100)
    text = frf_report.format_text(r, cm, idle)
    for word in ("mode 12", "cradle.THETAZ", "cradle6", "FORCE INTO THE GROUND", "cradle:mount1", "NOT isolated"):
        assert word in text, word
    d = json.loads(json.dumps(frf_report.to_dict(r, cm, idle)))
    np.testing.assert_allclose(d["ground_force"]["magnitude"], np.abs(r.ground_force))
    assert d["mounts"][0] == {"name": "mount1", "between": ["cradle", "engine"]}
    assert d["points"]["cradle:mount1"]["body"] == "cradle"
    assert len(d["idle_shake"]["natural_hz"]) == 12 and len(d["idle_shake"]["bodies"]) == 2


def test_plots_two_bodies(cradle, tmp_path):
    sol = engsim.solve(cradle)
    r = frf.frequency_response(cradle, frf.parse_excitation("force:z@cradle", cradle), frf.frequency_grid(1, 80, n=120))
    files = [plots.plot_frf(r, sol.frequencies_hz, tmp_path / "frf-cradle.png", body="cradle"),
             plots.plot_frf(r, sol.frequencies_hz, tmp_path / "frf-1.svg", body=1),
             plots.plot_mount_forces(r, None, sol.frequencies_hz, tmp_path / "mf.png"),
             plots.plot_ke_heatmap(sol, tmp_path / "ke.png"),
             plots.plot_ke_heatmap(sol, tmp_path / "ke-bodies.svg", by_body=True),
             plots.plot_frequency_map(sol, tmp_path / "map.png", firing_hz=37.5)]
    for p in files:
        assert p.stat().st_size > 5000, p
    # every DOF / mode / mount appears: the SVG text holds the labels
    ke = (tmp_path / "ke-bodies.svg").read_text()
    assert "cradle" in ke and "mode 12" in ke
    with pytest.raises(OptionError, match="unknown body 'wheel'"):
        plots.plot_frf(r, sol.frequencies_hz, tmp_path / "x.png", body="wheel")
    assert not (tmp_path / "x.png").exists()


@pytest.mark.slow  # about 20 s on the 2-core machine (PNG and SVG of every plot of two bodies)
def test_cli_two_bodies(capsys, tmp_path, cradle):
    args = ["frf", "--example", "v6-diesel-cradle", "--excite", "torque:y", "--n", "120", "--json",
            "--point", "cradle:mount1", "--idle-rpm", "750", "--csv", str(tmp_path / "frf.csv"),
            "--plots", str(tmp_path / "p"), "-o", str(tmp_path / "frf.png"), "--body", "cradle"]
    assert main(args) == 0
    d = json.loads(capsys.readouterr().out)
    nf = 120
    assert np.shape(d["cg_displacement"]["magnitude"]) == (nf, 6)
    assert np.shape(d["mount_forces"]["magnitude"]) == (nf, 10, 3)
    assert np.shape(d["ground_force"]["phase_deg"]) == (nf, 3)
    assert d["dof_names"][:2] == ["engine.X", "engine.Y"] and d["dof_names"][-1] == "cradle.THETAZ"
    assert [b["name"] for b in d["bodies"]] == ["engine", "cradle"]
    assert d["bodies"][0]["displacement"] == d["cg_displacement"]
    r = frf.frequency_response(cradle, frf.parse_excitation("torque:y", cradle), d["frequencies_hz"],
                               points=[frf.parse_point("cradle:mount1", cradle)])
    np.testing.assert_allclose(d["bodies"][1]["displacement"]["magnitude"], np.abs(r.cg[:, 6:]), rtol=1e-12)
    np.testing.assert_allclose(d["ground_force"]["magnitude"], np.abs(r.ground_force), rtol=1e-12)
    np.testing.assert_allclose(d["points"]["cradle:mount1"]["displacement"]["magnitude"], np.abs(r.points[:, 0]),
                               rtol=1e-12)
    assert len(d["complex_modes"]["damped_hz"]) == 12 and len(d["idle_shake"]["frequency_ratio"]) == 12
    rows = list(csv.reader((tmp_path / "frf.csv").open()))
    head = rows[0]
    assert head[:3] == ["frequency_hz", "cg_x_mag", "cg_x_phase_deg"] and head[13] == "mount1_fx_mag"
    assert head[13 + 60:13 + 62] == ["cradle_x_mag", "cradle_x_phase_deg"] and head[-2:] == ["ground_fz_mag", "ground_fz_phase_deg"]
    assert len(rows) == nf + 1 and all(len(row) == len(head) for row in rows)
    np.testing.assert_allclose(np.array(rows[1:], float)[:, head.index("cradle_ry_mag")], np.abs(r.cg[:, 10]), rtol=1e-12)
    for name in ("frf", "frf-cradle", "mount-forces", "kinetic-energy", "kinetic-energy-bodies", "frequency-map"):
        for ext in ("png", "svg"):
            assert (tmp_path / "p" / f"{name}.{ext}").stat().st_size > 5000
    assert (tmp_path / "frf.png").read_bytes()[:4] == b"\x89PNG"


TOML = """
title = "two bodies"
[engine]
mass = 200.0
cg = [0.0, 0.0, 0.5]
inertia = [[10.0, 0.0, 0.0], [0.0, 8.0, 0.0], [0.0, 0.0, 12.0]]
[[bodies]]
name = "frame"
mass = 40.0
cg = [0.0, 0.0, 0.2]
inertia = [[3.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 4.0]]
"""
MOUNT = """
[[mounts]]
name = "{name}"
between = ["{base}", "{body}"]
position = [{x}, {y}, {z}]
rates = [{k}, {k2}, {k2}]
viscous = [50.0, 50.0, 50.0]
"""


def test_cli_toml_input(capsys, tmp_path):
    text = TOML
    for i, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)]):
        text += MOUNT.format(name=f"e{i}", base="frame", body="engine", x=0.3 * sx, y=0.2 * sy, z=0.35, k=2e5, k2=8e4)
        text += MOUNT.format(name=f"g{i}", base="ground", body="frame", x=0.5 * sx, y=0.4 * sy, z=0.1, k=5e5, k2=3e5)
    path = tmp_path / "two.toml"
    path.write_text(text)
    assert main(["frf", str(path), "--excite", "force:z@frame:0.1,0,0.2", "--n", "30", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["excited_body"] == "frame" and len(d["dof_names"]) == 12
    # a vertical force on a system symmetric about X and Y: the ground carries it in Z, statically at 0 Hz
    system = engsim.read_input(path)
    r = frf.frequency_response(system, frf.parse_excitation("force:z@frame:0.1,0,0.2", system), [0.0])
    np.testing.assert_allclose(r.ground_force[0], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(d["ground_force"]["magnitude"][0],
                               np.abs(frf.frequency_response(system, frf.parse_excitation(
                                   "force:z@frame:0.1,0,0.2", system), d["frequencies_hz"][:1]).ground_force[0]),
                               rtol=1e-12)


@pytest.mark.parametrize("argv, pattern", [
    (["--excite", "torque:y@mount1"], "acts on the rigid body as a whole"),
    (["--excite", "force:x@wheel:1,2,3"], "no body 'wheel'"),
    (["--point", "cradle:nowhere"], "unknown point 'cradle:nowhere'"),
    (["--body", "wheel"], "--body 'wheel': bodies are engine, cradle"),
    (["--idle-rpm", "750", "--torque-amplitude", "lots"], "--torque-amplitude: expected N*m values"),
])
def test_cli_bad_requests(capsys, tmp_path, argv, pattern):
    out = tmp_path / "f.png"
    assert main(["frf", "--example", "v6-diesel-cradle", "-o", str(out)] + argv) == 2
    err = capsys.readouterr().err
    assert pattern in err and err.count("\n") == 1
    assert not out.exists()

"""Transient events (engsim.model.event, engsim.io.event, engsim.sim.transient, engsim transient).

The expected responses come from closed forms inside the tests: the shapes' formulas written out, the
exact step means of a piecewise-linear function by fine quadrature, and the linear state-space
solution z(t) = A^-1 (expm(A t) - I) b of M x'' + C x' + K x = F (scipy.linalg.expm).
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import scipy.linalg

import engsim
from engsim.analysis import linear
from engsim.cli import main
from engsim.errors import InputError
from engsim.io.event import parse_event, read_event
from engsim.model.event import Event, TimeTable, TorqueShape, shape_table
from engsim.model.system import LoadCase
from engsim.sim.transient import TransientOptions, run_event

EXAMPLE_EVENT = engsim.example_path("v6-diesel-loaded").parent / "tip-in.toml"


def _event(text):
    return parse_event(text, path="ev.toml")


# ---- event model and reader -------------------------------------------------------------------------------

@pytest.mark.parametrize("shape", ["tip-in", "tip-out", "step", "start", "shift"])
def test_shapes_follow_their_formulas(shape):
    p = np.array([10.0, 1800.0, -5.0])
    t0, r, hold = 0.1, 0.2, 0.15
    ts = TorqueShape(shape=shape, peak=tuple(p), rise_time=0.0 if shape == "step" else r, start_time=t0,
                     hold_time=hold if shape == "shift" else None)
    table = shape_table(ts, 2.0)
    t = np.linspace(0, 1.5, 3001)

    def ramp(u):
        return np.clip(u, 0.0, 1.0)

    want = {
        "tip-in": ramp((t - t0) / r),
        "tip-out": 1 - ramp((t - t0) / r),
        "step": (t >= t0).astype(float),
        "start": ramp((t - t0) / r) - ramp((t - t0 - r) / r),
        "shift": 1 - ramp((t - t0) / r) + ramp((t - t0 - r - hold) / r),
    }[shape]
    assert np.allclose(table.at(t), want[:, None] * p[None, :], rtol=0, atol=1e-9 * 1800)


def test_step_means_are_exact_means():
    table = TimeTable(time=(0.0, 0.0123, 0.0123, 0.05, 0.08), value=((0, 0, 0), (0, 0, 0), (0, 7, 1), (3, 7, -2),
                                                                    (0, 1, 0)))
    h, n = 1e-3, 100
    means = table.step_means(n, h)
    fine = (np.arange(n * 2000) + 0.5) * h / 2000  # midpoint rule: exact on linear pieces, 1/2000 at the jump
    brute = table.at(fine).reshape(n, 2000, 3).mean(axis=1)
    assert np.abs(means - brute).max() <= 7 / 2000 + 1e-12


def test_reader_reads_the_pinned_layout():
    ev = _event('[event]\nname = "tip-in"\nduration = 2.0\ntimestep = 0.001\n[event.torque]\n'
                'time  = [0.0, 0.1, 0.3, 2.0]\nvalue = [[0, 0, 0], [0, 0, 0], [0, 1800, 0], [0, 1800, 0]]\n'
                '[event.base]\ntime = [0.0, 0.05, 0.10]\ndisplacement = [[0, 0, 0], [0, 0, 0.01], [0, 0, 0]]\n')
    assert ev.duration == 2.0 and ev.timestep == 0.001 and ev.shape is None
    assert np.allclose(ev.torque.at([0.2]), [[0, 900, 0]])
    assert np.allclose(ev.base.at([0.075]), [[0, 0, 0.005]])
    shaped = read_event(EXAMPLE_EVENT)
    assert shaped.shape.shape == "tip-in" and shaped.shape.peak == (0.0, 1807.0, 0.0)


def test_ground_displacement_in_mm_reads_to_the_same_metres():
    """units = "mm": the ground displacement is in mm, the same doubles as the SI file's (a decimal shift, as
    the input's mm files); torques and times keep their units."""
    body = ('[event]\nname = "bump"\nduration = 0.2\n{units}[event.torque]\nshape = "step"\npeak = [0, 10, 0]\n'
            '[event.base]\ntime = [0.0, 0.05, 0.10]\ndisplacement = [[0, 0, 0], [0, 0, {z}], [0, 0, 0]]\n')
    si = _event(body.format(units="", z="0.0123"))
    mm = _event(body.format(units='units = "mm"\n', z="12.3"))
    assert np.array_equal(mm.base.value_array, si.base.value_array) and mm.base.value_array[1, 2] == 0.0123
    assert np.array_equal(mm.torque.value_array, si.torque.value_array)
    with pytest.raises(InputError) as err:
        _event(body.format(units='units = "inch"\n', z="1"))
    assert err.value.line == 4 and err.value.field == "event.units"


@pytest.mark.parametrize("body, line, field", [
    ('[event]\nname = "x"\nduration = 1.0\n[event.torque]\ntime = [0.0, 0.2, 0.1]\nvalue = [[0,0,0],[0,0,0],[0,1,0]]\n',
     5, "event.torque.time[2]"),
    ('[event]\nname = "x"\nduration = -1.0\n[event.torque]\nshape = "step"\npeak = [0, 1, 0]\n', 3, "event.duration"),
    ('[event]\nname = "x"\nduration = 1.0\n[event.torque]\nshape = "wiggle"\npeak = [0, 1, 0]\n', 5,
     "event.torque.shape"),
    ('[event]\nname = "x"\nduration = 1.0\n[event.torque]\nshape = "step"\npeak = [0, nan, 0]\n', 6,
     "event.torque.peak[1]"),
    ('[event]\nname = "x"\nduration = 1.0\n[event.torque]\nshape = "tip-in"\npeak = [0, 1, 0]\n', 4,
     "event.torque.rise_time"),
    ('[event]\nname = "x"\nduration = 1.0\nspeed = 3\n[event.torque]\nshape = "step"\npeak = [0, 1, 0]\n', 4,
     "event.speed"),
    ('[event]\nname = "x"\nduration = 1.0\n[event.torque]\ntime = [0.0, 1.0]\nvalue = [[0, 0, 0]]\n', 6,
     "event.torque.value"),
])
def test_bad_event_files_are_located(body, line, field):
    with pytest.raises(InputError) as err:
        _event(body)
    assert err.value.line == line and err.value.field == field and "\n" not in str(err.value)


def test_cli_bad_event_and_unknown_start_case(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[event]\nname = "x"\nduration = 1.0\n[event.torque]\nshape = "step"\npeak = [0, "a", 0]\n')
    out = tmp_path / "out"
    assert main(["transient", "--example", "v6-diesel-loaded", "--event", str(bad), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.toml:6" in err[0] and "peak[1]" in err[0]
    case = tmp_path / "case.toml"
    case.write_text('[event]\nname = "x"\nduration = 1.0\nstart_case = "launch"\n[event.torque]\nshape = "step"\n'
                    'peak = [0, 1, 0]\n')
    assert main(["transient", "--example", "v6-diesel-loaded", "--event", str(case), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "case.toml:4" in err[0] and "wot-first-gear" in err[0]
    assert not out.exists()  # nothing written


# ---- the linear limit against closed forms -----------------------------------------------------------------

def _state_matrix(m, c, k):
    n = len(m)
    minv = np.linalg.inv(m)
    return np.block([[np.zeros((n, n)), np.eye(n)], [-minv @ k, -minv @ c]]), minv


def test_small_step_torque_matches_the_linear_step_response(v6):
    """Linear mounts, viscous damping only, gravity off (the rest pose is the equilibrium): a 0.5 N*m step of
    couple about Y at 0.05 s against the closed-form step response of (M, C, K/1.4) within 1e-3 of its peak."""
    rest = LoadCase(name="rest", gravity=False)
    system = dataclasses.replace(v6, load_cases=(rest,))
    t0, peak = 0.05, np.array([0.0, 0.5, 0.0])  # 0.03 mrad: the kinematic nonlinearity (~ the angle) is 3e-5
    event = Event(name="step", duration=1.0, timestep=1e-3, start_case="rest",
                  torque=shape_table(TorqueShape(shape="step", peak=tuple(peak), start_time=t0), 1.0))
    r = run_event(system, event)
    a, minv = _state_matrix(linear.mass_matrix(v6), linear.viscous_damping_matrix(v6),
                            linear.stiffness_matrix(v6) / 1.4)
    b = np.concatenate([np.zeros(6), minv @ np.concatenate([np.zeros(3), peak])])
    ainv_b = np.linalg.solve(a, b)
    expected = np.zeros((len(r.time), 6))
    for i, t in enumerate(r.time):
        if t > t0:
            expected[i] = (scipy.linalg.expm(a * (t - t0)) @ ainv_b - ainv_b)[:6]
    got = r.displacement - r.displacement[0]
    for cols in (slice(0, 3), slice(3, 6)):  # translations and rotations, each against its own peak
        scale = np.abs(expected[:, cols]).max()
        assert np.abs(got[:, cols] - expected[:, cols]).max() <= 1e-3 * scale
    assert np.abs(r.displacement[0]).max() < 1e-12  # the rest pose
    json.dumps(r.to_dict(), allow_nan=False)


def test_ground_motion_in_the_moving_frame(v6):
    """A ground ramp (10 mm up in 50 ms, held) on linear mounts, gravity off: the closed form of the relative
    motion y = x - g, M y'' + C y' + K y = 0 with velocity jumps -dv at the ramp's ends, started at rest."""
    rest = LoadCase(name="rest", gravity=False)
    system = dataclasses.replace(v6, load_cases=(rest,))
    h, t1, t2, rise = 1e-3, 0.02, 0.07, 0.01
    base = TimeTable(time=(0.0, t1, t2), value=((0, 0, 0), (0, 0, 0), (0, 0, rise)))
    zero = TimeTable(time=(0.0,), value=((0.0, 0.0, 0.0),))
    r = run_event(system, Event(name="bump", duration=0.5, timestep=h, torque=zero, base=base, start_case="rest"))
    a, _ = _state_matrix(linear.mass_matrix(v6), linear.viscous_damping_matrix(v6), linear.stiffness_matrix(v6) / 1.4)
    dv = rise / (t2 - t1)
    z = np.zeros(12)
    expected = np.zeros((len(r.time), 6))
    t_prev = 0.0
    jumps = {t1: -dv, t2: +dv}  # relative velocity jumps along Z when the ground's velocity jumps by +-dv
    for i, t in enumerate(r.time):
        for tj in sorted(jumps):
            if t_prev < tj <= t:
                z = scipy.linalg.expm(a * (tj - t_prev)) @ z
                z[8] += jumps[tj]
                t_prev = tj
        z = scipy.linalg.expm(a * (t - t_prev)) @ z
        t_prev = t
        expected[i] = z[:6]
    expected[:, 2] += base.at(r.time)[:, 2]  # absolute motion
    # each velocity jump is spread over the step that ends at it: the ground is off by up to dv h / 2
    err = np.abs(r.displacement[:, :3] - expected[:, :3]).max()
    assert err <= dv * h, (err, dv * h)
    assert r.ground is not None and np.allclose(r.ground[:, 2], base.at(r.time)[:, 2])


# ---- the bundled example end to end ---------------------------------------------------------------------------

def test_transient_tip_in_on_the_loaded_example(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["transient", "--example", "v6-diesel-loaded", "--event", str(EXAMPLE_EVENT), "-o", str(out),
                 "--json"]) == 0
    cap = capsys.readouterr()
    data = json.loads(cap.out)
    names = [m.name for m in engsim.read_input(engsim.example_path("v6-diesel-loaded")).mounts]
    assert set(data["time_on_stops_s"]) == set(names) and set(data["limit_used_max"]) == set(names)
    assert all(len(v) == 3 for v in data["time_on_stops_s"].values())
    assert all(set(p) == {"name", "quantity", "value", "time_s"} for p in data["peaks"])
    assert len(data["peaks"]) == 6 + 6 * len(names)
    assert data["worst_limit"]["used"] == max(max(v) for v in data["limit_used_max"].values())
    for f in ("tip-in-history.csv", "tip-in-summary.json", "tip-in-cg.png", "tip-in-deflections.png",
              "tip-in-forces.png", "tip-in-path.png"):
        assert (out / f).stat().st_size > 0 and f in cap.err
    header = (out / "tip-in-history.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "time_s" and "mount2.force.fore_aft" in header
    # the peaks are the histories' extremes
    rows = np.loadtxt(out / "tip-in-history.csv", delimiter=",", skiprows=1)
    col = header.index("mount2.deflection.fore_aft")
    peak = next(p for p in data["peaks"] if p["name"] == "mount2" and p["quantity"] == "deflection.fore_aft")
    k = int(np.argmax(np.abs(rows[:, col])))
    assert peak["value"] == pytest.approx(rows[k, col], rel=1e-8) and peak["time_s"] == pytest.approx(rows[k, 0])
    # the time on the stops: samples beyond the curve's outermost breakpoints, one step each
    system = engsim.read_input(engsim.example_path("v6-diesel-loaded"))
    c = system.mounts[1].curves[2]
    beyond = np.count_nonzero((rows[1:, col] > c.deflection[-1]) | (rows[1:, col] < c.deflection[0])) * 1e-3
    assert data["time_on_stops_s"]["mount2"][2] == pytest.approx(beyond, abs=1.5e-3)


@pytest.mark.slow
def test_transient_video(tmp_path):
    out = tmp_path / "out"
    ev = tmp_path / "short.toml"
    ev.write_text('[event]\nname = "short"\nduration = 0.3\n[event.torque]\nshape = "tip-in"\n'
                  'peak = [0, 1807, 0]\nrise_time = 0.1\n')
    assert main(["transient", "--example", "v6-diesel-loaded", "--event", str(ev), "-o", str(out), "--video",
                 "--slow-motion", "2", "--resolution", "320x180"]) == 0
    import imageio.v2 as imageio
    frames = sum(1 for _ in imageio.get_reader(str(out / "short.mp4")))
    assert frames == int(round(0.3 * 2 * 30)) + 1

"""Per-mount base inputs and RK4's order in ``engsim transient`` (engsim.model.event.BaseInput,
engsim.io.event, engsim.sim.stages).

The expected responses are the exact solution of the linear model written here: ``z' = A z + G s``,
``s' = W s`` (a ramp's ``(1, t)``, the bump's ``(1, cos, sin)``) advanced piece by piece with
``scipy.linalg.expm`` of the augmented matrix, velocity jumps added at their times, from M, C, K and each
mount's transform ``A^T [I, -[r]x]`` (benchmarks/transient_order.py imports these functions from here).  The system: the bundled v6-diesel stiffened (rates x 25, viscous x 5; modes 19-70 Hz) so that
the step error stands above the floor of MuJoCo's geometric nonlinearity and tendon-length round-off
(about 4e-7 of the response at these amplitudes, measured).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg

import engsim
from engsim.analysis import linear
from engsim.cli import main
from engsim.errors import InputError, ModelError
from engsim.io.event import parse_event
from engsim.model.event import BaseInput, Event, TimeTable
from engsim.model.system import LoadCase
from engsim.sim.transient import run_event

RATIO = 1.4  # the example's static ratio (its mounts give none)


def state_matrix(system):
    m, c, k = linear.mass_matrix(system), linear.viscous_damping_matrix(system), linear.stiffness_matrix(system) / RATIO
    n = len(m)
    minv = np.linalg.inv(m)
    return np.block([[np.zeros((n, n)), np.eye(n)], [-minv @ k, -minv @ c]]), minv


def mount_row(system, index, axis):
    """(6,) the mount's local deflection along ``axis`` per DOF of the (one) body: A^T [I, -[r]x]."""
    mt = system.mounts[index]
    a = np.asarray(mt.rotation, float)
    r = np.asarray(mt.position) - system.all_bodies[0].cg_array
    rx = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
    return np.concatenate([a.T, -a.T @ rx], axis=1)[axis]


def exact(a, pieces, jumps, times):
    """z (nt, n) at ``times`` for ``z' = a z + g s``, ``s' = w s`` on each piece ``(start, g, w, s_start)``
    (sorted; None g: free), and ``jumps`` {time: dz} added at their times; z(0) = 0."""
    n = len(a)
    marks = sorted(set([p[0] for p in pieces] + list(jumps)))
    z = np.zeros(n)
    out = np.zeros((len(times), n))
    t = 0.0
    piece, s = None, None

    def advance(z, s, tau):
        if tau <= 0:
            return z, s
        if piece is None or piece[1] is None:
            return scipy.linalg.expm(a * tau) @ z, s
        g, w = piece[1], piece[2]
        ns = len(s)
        big = np.zeros((n + ns, n + ns))
        big[:n, :n], big[:n, n:], big[n:, n:] = a, g, w
        e = scipy.linalg.expm(big * tau) @ np.concatenate([z, s])
        return e[:n], e[n:]

    for i, tn in enumerate(times):
        for tm in marks:
            if t < tm <= tn or (tm == 0 and t == 0 and i == 0):
                z, s = advance(z, s, tm - t)
                t = tm
                for p in pieces:
                    if p[0] == tm:
                        piece, s = p, (None if p[1] is None else np.array(p[3], float))
                if tm in jumps:
                    z = z + jumps[tm]
        z, s = advance(z, s, tn - t)
        t = tn
        out[i] = z
    return out


#: The rate and damping factors of the stiffened example.
STIFFEN = (25.0, 5.0)


def rest_system(stiffen=STIFFEN):
    v6 = engsim.read_input(engsim.example_path("v6-diesel"))
    mounts = tuple(dataclasses.replace(m, rates=tuple(stiffen[0] * np.array(m.rates)),
                                       viscous=tuple(stiffen[1] * np.array(m.viscous))) for m in v6.mounts)
    return dataclasses.replace(v6, mounts=mounts, load_cases=(LoadCase(name="rest", gravity=False),))


def case_ramp(system, h):
    t0, rise, peak = 0.0217, 0.0373, np.array([0.0, 2.5e-2, 0.0])
    torque = TimeTable(time=(0.0, t0, t0 + rise), value=((0, 0, 0), (0, 0, 0), tuple(peak)))
    r = run_event(system, Event(name="ramp", duration=0.3, timestep=h, torque=torque, start_case="rest"))
    a, minv = state_matrix(system)
    f = minv @ np.concatenate([np.zeros(3), peak])
    g_ramp = np.zeros((12, 2))
    g_ramp[6:, 1] = f / rise
    g_hold = np.zeros((12, 1))
    g_hold[6:, 0] = f
    pieces = [(0.0, None, None, None), (t0, g_ramp, np.array([[0.0, 0.0], [1.0, 0.0]]), (1.0, 0.0)),
              (t0 + rise, g_hold, np.zeros((1, 1)), (1.0,))]
    want = exact(a, pieces, {}, r.time)[:, :6]
    return r.displacement - r.displacement[0], want


def case_bump(system, h):
    height, length, speed, ts = 2.5e-6, 0.3, 10.0, 0.0123
    inp = BaseInput(mount="mount1", axis=0, height=height, length=length, speed=speed, start_time=ts)
    zero = TimeTable(time=(0.0,), value=((0.0, 0.0, 0.0),))
    r = run_event(system, Event(name="bump", duration=0.3, timestep=h, torque=zero, start_case="rest",
                                base_inputs=(inp,)))
    a, minv = state_matrix(system)
    mt = system.mounts[0]
    k, c = mt.rates[0] / RATIO, mt.viscous[0]
    w = 2 * np.pi * speed / length
    row = minv @ mount_row(system, 0, 0)
    g = np.zeros((12, 3))
    g[6:] = np.outer(row, 0.5 * height * np.array([k, -k, c * w]))
    wm = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -w], [0.0, w, 0.0]])
    pieces = [(0.0, None, None, None), (ts, g, wm, (1.0, 1.0, 0.0)), (ts + length / speed, None, None, None)]
    want = exact(a, pieces, {}, r.time)[:, :6]
    return r.displacement - r.displacement[0], want


def case_jump(system, h):
    t1, t2, rise = 0.0203, 0.0707, 2.5e-6
    base = TimeTable(time=(0.0, t1, t2), value=((0, 0, 0), (0, 0, 0), (0, 0, rise)))
    zero = TimeTable(time=(0.0,), value=((0.0, 0.0, 0.0),))
    r = run_event(system, Event(name="jump", duration=0.3, timestep=h, torque=zero, base=base, start_case="rest"))
    a, _ = state_matrix(system)
    dv = rise / (t2 - t1)
    j1, j2 = np.zeros(12), np.zeros(12)
    j1[8], j2[8] = -dv, dv  # relative velocity jumps along Z when the ground's velocity jumps by +-dv
    want = exact(a, [(0.0, None, None, None)], {t1: j1, t2: j2}, r.time)[:, :6]
    return r.displacement - r.ground @ np.hstack([np.eye(3), np.zeros((3, 3))]), want



def relative_error(got, want) -> float:
    errs = []
    for cols in (slice(0, 3), slice(3, 6)):
        scale = np.abs(want[:, cols]).max()
        errs.append(np.abs(got[:, cols] - want[:, cols]).max() / scale)
    return max(errs)


@pytest.fixture(scope="module")
def stiff():
    return rest_system()


# ---- the bump formula ------------------------------------------------------------------------------------------

def test_bump_follows_its_formula():
    h, length, speed, t0 = 0.002, 0.4, 8.0, 0.05
    b = BaseInput(mount="m", height=h, length=length, speed=speed, start_time=t0)
    t = np.linspace(0, 0.2, 4001)
    s = speed * (t - t0)
    on = (s >= 0) & (s <= length)
    want = np.where(on, h / 2 * (1 - np.cos(2 * np.pi * s / length)), 0.0)
    assert np.allclose(b.at(t), want, rtol=0, atol=1e-15)
    assert b.at(t0 + length / speed / 2) == pytest.approx(h, rel=1e-15)  # the crest at mid-length
    # velocity and acceleration are the formula's derivatives (central differences, truncation ~ dt^2)
    dt, w = 1e-6, 2 * np.pi * speed / length
    inside = t[(t > t0 + 1e-4) & (t < t0 + length / speed - 1e-4)]
    assert np.allclose(b.velocity(inside), (b.at(inside + dt) - b.at(inside - dt)) / (2 * dt), rtol=0,
                       atol=1e-6 * h / 2 * w)
    assert np.allclose(b.acceleration(inside), (b.velocity(inside + dt) - b.velocity(inside - dt)) / (2 * dt),
                       rtol=0, atol=1e-6 * h / 2 * w * w)
    assert b.breakpoints() == (t0, t0 + length / speed) and b.jumps() == ()


def test_table_input_jumps():
    b = BaseInput(mount="m", time=(0.0, 0.01, 0.03), displacement=(0.0, 0.0, 0.002))
    assert b.jumps() == ((0.01, pytest.approx(0.1)), (0.03, pytest.approx(-0.1)))
    with pytest.raises(ModelError):
        BaseInput(mount="m", time=(0.0, 0.01), displacement=(0.001, 0.0))  # must start at 0


# ---- against the exact solution of the linear model ---------------------------------------------------------------

#: Bound of the bump's error at 1 ms: RK4's fourth-order step error (measured 2.2e-4 at 1 ms on this system,
#: 1.6e-5 at 0.5 ms) with a factor 3 of margin; the base's motion adds no error of its own beyond RK4's O(h^4)
#: on its smooth acceleration, and none from its finite mass (its mount's force is cancelled exactly).
BUMP_BOUND_1MS = 6e-4


def test_bump_under_one_mount_matches_the_exact_solution(stiff):
    got, want = case_bump(stiff, 1e-3)
    assert relative_error(got, want) <= BUMP_BOUND_1MS


def test_bump_base_moves_as_prescribed_and_forces_are_relative(stiff):
    inp = BaseInput(mount="mount1", height=2.5e-6, length=0.3, speed=10.0, start_time=0.0123)
    zero = TimeTable(time=(0.0,), value=((0.0, 0.0, 0.0),))
    r = run_event(stiff, Event(name="bump", duration=0.1, timestep=1e-3, torque=zero, start_case="rest",
                               base_inputs=(inp,)))
    zb = r.base_input_displacement[:, 0]
    # the base's motion: RK4 on z'' = a(t) (Simpson per step), error ~ (w h)^4 / 2880 * height, w = 2 pi 10 / 0.3
    w = 2 * np.pi * 10.0 / 0.3
    assert np.abs(zb - inp.at(r.time)).max() <= 10 * (w * 1e-3) ** 4 / 2880 * 2.5e-6 + 1e-18
    # the mount's compression deflection is the carried point's motion less the base's (mount1's axis 0)
    row = mount_row(stiff, 0, 0)
    carried = (r.displacement - r.displacement[0]) @ row
    assert np.allclose(r.deflection[:, 0, 0] - r.deflection[0, 0, 0], carried - zb, rtol=0, atol=1e-4 * 2.5e-6)


@pytest.mark.slow
def test_ramped_couple_is_fourth_order(stiff):
    e1 = relative_error(*case_ramp(stiff, 1e-3))
    e2 = relative_error(*case_ramp(stiff, 5e-4))
    # order 4: 16 (measured 14.4; the floor ~4e-7 takes a little); the step mean held through the stages gave 4
    assert 10 <= e1 / e2 <= 20, (e1, e2)


def test_ground_velocity_jump_lands_at_its_time(stiff):
    e1 = relative_error(*case_jump(stiff, 1e-3))
    e2 = relative_error(*case_jump(stiff, 5e-4))
    # fourth order (a jump half a step early is first order: ratio 2, 5-7 % of the response)
    # measured 7.6e-4 and 4.8e-5 (the old scheme: first order, a few per cent)
    assert e1 <= 2e-3 and e1 / e2 >= 8, (e1, e2)


def case_table(system, h):
    """A table under mount1 (compression): 0 until t1, a ramp to ``rise`` at t2 (velocity jumps off the grid)."""
    t1, t2, rise = 0.0153, 0.0447, 2.5e-6
    inp = BaseInput(mount="mount1", axis=0, time=(0.0, t1, t2), displacement=(0.0, 0.0, rise))
    zero = TimeTable(time=(0.0,), value=((0.0, 0.0, 0.0),))
    r = run_event(system, Event(name="table", duration=0.3, timestep=h, torque=zero, start_case="rest",
                                base_inputs=(inp,)))
    a, minv = state_matrix(system)
    mt = system.mounts[0]
    k, c = mt.rates[0] / RATIO, mt.viscous[0]
    dv = rise / (t2 - t1)
    row = minv @ mount_row(system, 0, 0)
    g_ramp = np.zeros((12, 2))
    g_ramp[6:, 0], g_ramp[6:, 1] = row * c * dv, row * k * dv  # k z + c z' with z = dv tau, z' = dv
    g_hold = np.zeros((12, 1))
    g_hold[6:, 0] = row * k * rise
    pieces = [(0.0, None, None, None), (t1, g_ramp, np.array([[0.0, 0.0], [1.0, 0.0]]), (1.0, 0.0)),
              (t2, g_hold, np.zeros((1, 1)), (1.0,))]
    return r, (r.displacement - r.displacement[0]), exact(a, pieces, {}, r.time)[:, :6]


def test_table_under_a_mount_is_fourth_order_and_its_base_exact(stiff):
    # 2 ms and 1 ms: measured 8.2e-4 and 5.3e-5 (ratio 15.3: order 4; a jump spread over its step: 2); at
    # 0.5 ms (6.7e-6) the floor of this case already takes a share: 4.5e-6 at 0.25 ms, in the pitch, MuJoCo's
    # geometric nonlinearity (the base stays raised; a tenth of the rise gives a tenth of the floor, measured)
    _, got1, want1 = case_table(stiff, 2e-3)
    r1, got2, want2 = case_table(stiff, 1e-3)
    e1, e2 = relative_error(got1, want1), relative_error(got2, want2)
    assert e2 <= 2e-4 and e1 / e2 >= 10, (e1, e2)
    # the table's base: a = 0 between its times and exact velocity jumps, so RK4 follows it to round-off
    zb = r1.base_input_displacement[:, 0]
    want = np.interp(r1.time, (0.0, 0.0153, 0.0447), (0.0, 0.0, 2.5e-6))
    assert np.abs(zb - want).max() <= 1e-12 * 2.5e-6 + 1e-19


def test_callback_is_reset_after_a_run(stiff):
    import mujoco
    assert mujoco.get_mjcb_control() is None
    case_jump(stiff, 2e-3)
    assert mujoco.get_mjcb_control() is None


# ---- bad input ------------------------------------------------------------------------------------------------------

BASES = {"front": "ground", "rear": "ground", "upper": "cradle"}
HEAD = '[event]\nname = "b"\nduration = 0.5\n[event.torque]\nshape = "step"\npeak = [0, 0, 0]\n'


@pytest.mark.parametrize("body, words", [
    ('mount = "nope"\nshape = "bump"\nheight = 0.001\nlength = 0.3\nspeed = 10\n', "unknown mount"),
    ('mount = "upper"\nshape = "bump"\nheight = 0.001\nlength = 0.3\nspeed = 10\n', "not the ground"),
    ('mount = "front"\nshape = "bump"\nheight = 0.001\nlength = 0.3\nspeed = 10\ntime = [0, 1]\n', "not both"),
    ('mount = "front"\nshape = "bump"\nheight = 0.001\nlength = 0.3\n', "missing key 'speed'"),
    ('shape = "bump"\nheight = 0.001\nlength = 0.3\nspeed = 10\n', "missing key 'mount'"),
    ('mount = "front"\ntime = [0, 0.1]\n', "missing key 'displacement'"),
    ('mount = "front"\naxis = "up"\nshape = "bump"\nheight = 0.001\nlength = 0.3\nspeed = 10\n', "unknown axis"),
    ('mount = "front"\nshape = "hill"\nheight = 0.001\nlength = 0.3\nspeed = 10\n', "unknown base input shape"),
])
def test_bad_base_inputs_are_located(body, words):
    with pytest.raises(InputError) as exc:
        parse_event(HEAD + "[[event.base_inputs]]\n" + body, path="ev.toml", mount_bases=BASES)
    msg = str(exc.value)
    assert words in msg and "ev.toml:" in msg and "\n" not in msg


def test_reader_reads_a_bump_in_mm():
    head = HEAD.replace('duration = 0.5\n', 'duration = 0.5\nunits = "mm"\n')
    ev = parse_event(head + '[[event.base_inputs]]\nmount = "front"\naxis = "lateral"\n'
                     'shape = "bump"\nheight = 0.5\nlength = 300\nspeed = 10000\nstart_time = 0.1\n',
                     path="ev.toml", mount_bases=BASES)
    b = ev.base_inputs[0]
    assert (b.mount, b.axis, b.height, b.length, b.speed, b.start_time) == ("front", 1, 5e-4, 0.3, 10.0, 0.1)


def test_cli_refuses_a_body_mount_in_one_line(tmp_path, capsys):
    ev = tmp_path / "ev.toml"
    ev.write_text(HEAD + '[[event.base_inputs]]\nmount = "mount1"\nshape = "bump"\nheight = 0.001\n'
                  'length = 0.3\nspeed = 10\n')
    out = tmp_path / "out"
    assert main(["transient", "--example", "v6-diesel-cradle", "--event", str(ev), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "ev.toml:" in err[0] and "cradle" in err[0]
    assert not out.exists()


def test_cli_runs_a_bump_and_reports_the_base(tmp_path, capsys):
    import json
    ev = tmp_path / "bump.toml"
    ev.write_text('[event]\nname = "bump"\nunits = "mm"\nduration = 0.2\n[event.torque]\nshape = "step"\n'
                  'peak = [0, 0, 0]\n[[event.base_inputs]]\nmount = "mount1"\nshape = "bump"\nheight = 0.5\n'
                  'length = 300\nspeed = 10000\nstart_time = 0.05\n')
    out = tmp_path / "out"
    assert main(["transient", "--example", "v6-diesel-loaded", "--event", str(ev), "-o", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert any("base inputs: mount1 (compression)" in n for n in data["notes"])
    lines = (out / "bump-history.csv").read_text().splitlines()
    cols = lines[0].split(",")
    z = np.array([float(row.split(",")[cols.index("mount1.base.compression")]) for row in lines[1:]])
    t = np.array([float(row.split(",")[0]) for row in lines[1:]])
    want = BaseInput(mount="mount1", height=5e-4, length=0.3, speed=10.0, start_time=0.05).at(t)
    # the simulated base against the formula: RK4's O(h^4) on the bump and the CSV's 9 digits
    assert np.abs(z - want).max() <= 1e-4 * 5e-4


@pytest.mark.parametrize("integrator", ["Euler", "implicitfast"])
def test_one_evaluation_integrators_move_the_base_within_their_bound(stiff, integrator):
    """Euler and the implicit integrators take each sub-step's mean acceleration: the base's velocity is exact
    at every step and its position off by at most h |v|max (first order, like the integrator)."""
    from engsim.sim.transient import TransientOptions
    h, height, length, speed = 1e-3, 2.5e-6, 0.3, 10.0
    inp = BaseInput(mount="mount2", axis=2, height=height, length=length, speed=speed, start_time=0.0123)
    zero = TimeTable(time=(0.0,), value=((0.0, 0.0, 0.0),))
    r = run_event(stiff, Event(name="b", duration=0.1, timestep=h, torque=zero, start_case="rest",
                               base_inputs=(inp,)), TransientOptions(integrator=integrator))
    vmax = height / 2 * 2 * np.pi * speed / length
    assert np.abs(r.base_input_displacement[:, 0] - inp.at(r.time)).max() <= h * vmax

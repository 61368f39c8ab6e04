"""The run-up event of ``engsim transient``: the order tracking on synthetic signals, the event's input, and a
slow run-up of the inline four against the steady analytic orders."""

from __future__ import annotations

import dataclasses
import json

import jsonschema
import numpy as np
import pytest

from engsim.analysis import linear
from engsim.analysis.excitation import order_loads
from engsim.analysis.order_tracking import check_orders, interpolate4, track_orders
from engsim.cli import main
from engsim.errors import InputError, ModelError, OptionError
from engsim.examples import example_path
from engsim.io.crank_train import read_crank_train
from engsim.io.event import parse_event
from engsim.model.event import Event, RunUp, zero_table
from engsim.render.video import rpm_banner
from engsim.workflows.inputs import read_input

SCHEMA = json.loads((__import__("pathlib").Path(__file__).parents[1] / "docs" / "schemas" /
                     "transient.schema.json").read_text(encoding="utf-8"))


# ---- the tracking on signals of known orders ------------------------------------------------------------------

def _lagrange_bound(h, amps, omegas):
    """The four-point Lagrange interpolation's error bound ``h^4 / 24 * max |y''''|`` (the nodes' product is at
    most ``(3/2 h)(1/2 h)(1/2 h)(3/2 h) = 9 h^4 / 16`` in the middle interval; 9/16 / 4! < 1 / 24 * 1.5: the
    bound below takes 1.5 h^4 / 24), ``|y''''| <= sum |A| w^4`` for a sum of sinusoids at ``w``."""
    return 1.5 * h ** 4 / 24 * sum(abs(a) * w ** 4 for a, w in zip(amps, omegas))


@pytest.mark.parametrize("ramp", [0.0, 5.0, 20.0])  # rev/s^2: constant speed, a slow and a fast ramp
def test_tracking_recovers_constant_orders_exactly(ramp):
    # y = 5 + sum Re(A_k exp(i k phi)) with constant A_k: the Hann-weighted projections over whole cycles are
    # orthogonal, so each A_k comes back to the resampling's error, whatever phi(t) is (a quadratic phase)
    w0 = 2 * np.pi * 10.0
    al = 2 * np.pi * ramp
    t = np.linspace(0.0, 3.0, 30001)
    h = t[1] - t[0]
    ph = w0 * t + 0.5 * al * t * t
    amps = {0.5: 1 + 2j, 2.0: -3 + 0.5j, 3.5: 0.2j}
    y = 5.0 + sum((a * np.exp(1j * k * ph)).real for k, a in amps.items())
    tr = track_orders(t, ph, np.stack([y, -2 * y], axis=1), [0.5, 1.0, 2.0, 3.5])
    w_max = w0 + al * t[-1]
    # the resampling's error bound on y(t); t(phi) = (sqrt(w0^2 + 2 alpha phi) - w0) / alpha is far smoother
    # (its fourth derivative ~ alpha^3 / w^7 moves a sample by < 1e-20 s); the Hann projection's gain on an
    # error is at most 2 (2 sum w / sum w); x3 margin for the bound's constant, plus round-off
    ey = _lagrange_bound(h, list(amps.values()), [k * w_max for k in amps])
    tol = 3 * 2 * ey + 1e-12
    for j, k in enumerate(tr.orders):
        want = amps.get(float(k), 0.0)
        assert np.abs(tr.amplitude[:, j, 0] - want).max() <= tol
        assert np.abs(tr.amplitude[:, j, 1] + 2 * want).max() <= 2 * tol
    # each window's speed: its turns over its duration, the window's ends (4 turns, stepping by 2) at the times
    # of the closed-form inverse of phi(t)
    pa = 4 * np.pi * np.arange(tr.rpm.size)
    t_of = (lambda p: p / w0) if al == 0 else (lambda p: (np.sqrt(w0 ** 2 + 2 * al * p) - w0) / al)
    want_rpm = 60 * 4 / (t_of(pa + 8 * np.pi) - t_of(pa))
    np.testing.assert_allclose(tr.rpm, want_rpm, rtol=1e-9)  # t(phi)'s interpolation error only (~1e-13)


def test_tracking_centre_of_a_linearly_growing_amplitude():
    # A(phi) = a0 + a1 (phi - phi_c): the symmetric window returns a0 at its centre (odd part integrates to
    # zero against the Hann window's even weights), up to the negative-frequency image of order 2k
    t = np.linspace(0.0, 4.0, 40001)
    w0 = 2 * np.pi * 20
    ph = w0 * t
    a1 = 0.01  # per rad
    y = ((1.0 + a1 * ph) * np.exp(1j * 2.0 * ph)).real
    tr = track_orders(t, ph, y, [2.0])
    centre = ph[0] + (np.arange(tr.rpm.size) * 4 * np.pi) + 4 * np.pi  # window of 4 turns, steps of 2 turns
    want = 1.0 + a1 * centre
    # the image: the conjugate half a1 u e^{-2 i phi} / 2 projected on e^{-2 i phi} leaves
    # a1 |int hann(u) u e^{-4 i u} du| / int hann (u from the centre, over the window of 8 pi), computed here by
    # a dense quadrature; plus the resampling's error (< 1e-8 at 1000 samples a period)
    u = np.linspace(-4 * np.pi, 4 * np.pi, 400001)
    hann = np.cos(u / 8) ** 2
    trapezoid = getattr(np, "trapezoid", None) or np.trapz  # numpy < 2 names it trapz
    image = a1 * abs(trapezoid(hann * u * np.exp(-4j * u), u)) / trapezoid(hann, u)
    tol = 1.01 * image + 1e-8
    assert np.abs(tr.amplitude[:, 0] - want).max() <= tol


def test_interpolate4_is_exact_for_cubics():
    x = np.sort(np.random.default_rng(3).uniform(0, 10, 40))
    y = 2 - x + 0.3 * x ** 2 - 0.02 * x ** 3
    xq = np.linspace(x[0], x[-1], 101)
    np.testing.assert_allclose(interpolate4(x, y, xq), 2 - xq + 0.3 * xq ** 2 - 0.02 * xq ** 3, rtol=0, atol=1e-10)


def test_orders_the_window_cannot_separate_are_refused():
    check_orders([0.5, 1.0, 4.0], 4.0)
    with pytest.raises(OptionError):
        check_orders([0.5, 0.75], 4.0)  # a quarter order apart: the Hann window needs half an order
    with pytest.raises(OptionError):
        check_orders([0.3], 4.0)  # not a multiple of 1/4
    with pytest.raises(OptionError):
        track_orders(np.arange(10.0), np.arange(10.0), np.zeros(10), [1.0])  # less than one window


def test_rpm_banner_text():
    assert rpm_banner(3149.0) == "3150 rpm"
    assert rpm_banner(600.2) == "600 rpm"


# ---- the event ---------------------------------------------------------------------------------------------

def test_run_up_reads_and_ramps():
    ev = parse_event('[event]\nname = "ru"\nshape = "run-up"\nrpm = [600, 6000]\nduration = 20.0\n')
    ru = ev.run_up
    assert (ru.rpm_start, ru.rpm_end, ru.duration) == (600.0, 6000.0, 20.0)
    assert ev.torque.first.tolist() == [0.0, 0.0, 0.0]
    t = np.linspace(0, 20, 9)
    np.testing.assert_allclose(ru.rpm_at(t), 600 + 270 * t)
    # phi = integral of w: 2 pi / 60 (600 t + 135 t^2)
    np.testing.assert_allclose(ru.phase_at(t), 2 * np.pi / 60 * (600 * t + 135 * t * t), rtol=1e-14)


@pytest.mark.parametrize("body, line, field", [
    ('[event]\nname = "x"\nshape = "run-up"\nrpm = [600]\nduration = 2.0\n', 4, "event.rpm"),
    ('[event]\nname = "x"\nshape = "run-up"\nrpm = [600, 0]\nduration = 2.0\n', 4, "event.rpm[1]"),
    ('[event]\nname = "x"\nshape = "run-up"\nrpm = [600, "a"]\nduration = 2.0\n', 4, "event.rpm[1]"),
    ('[event]\nname = "x"\nshape = "run-up"\nduration = 2.0\n', 1, "event.rpm"),
    ('[event]\nname = "x"\nshape = "run-up"\nrpm = [600, 900]\nduration = 0.0\n', 5, "event.duration"),
    ('[event]\nname = "x"\nshape = "run-up"\nrpm = [600, 900]\nduration = -1.0\n', 5, "event.duration"),
    ('[event]\nname = "x"\nshape = "ramp"\nrpm = [600, 900]\nduration = 2.0\n', 3, "event.shape"),
])
def test_bad_run_ups_are_located(body, line, field):
    with pytest.raises(InputError) as err:
        parse_event(body)
    assert err.value.field == field and "\n" not in str(err.value)
    if field != "event.rpm" or "rpm =" in body:
        assert err.value.line == line


def test_run_up_without_a_crank_train_is_bad_input(tmp_path, capsys):
    ev = tmp_path / "ru.toml"
    ev.write_text('[event]\nname = "ru"\nshape = "run-up"\nrpm = [600, 900]\nduration = 2.0\n')
    out = tmp_path / "out"
    assert main(["transient", "--example", "v6-diesel", "--event", str(ev), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "ru.toml:3" in err[0] and "crank_train" in err[0]
    assert not out.exists()


def test_model_checks_the_run_up():
    with pytest.raises(ModelError):
        RunUp(600.0, -1.0, 2.0)
    with pytest.raises(ModelError):
        Event(name="x", duration=3.0, torque=zero_table(), run_up=RunUp(600.0, 900.0, 2.0))


# ---- a slow run-up against the steady analytic orders ------------------------------------------------------------

def _static_system(system):
    """What the transient runs, built here independently: each rate divided by its static ratio (the i4 has no
    curves), viscous damping only."""
    ratios = system.static_ratios()
    mounts = tuple(dataclasses.replace(m, rates=tuple(np.asarray(m.rates) / r), structural=(0.0, 0.0, 0.0),
                                       static_ratio=None) for m, r in zip(system.mounts, ratios))
    return dataclasses.replace(system, mounts=mounts, load_cases=())


@pytest.mark.slow  # about 8 s on the 2-core machine: 2 s of MuJoCo at 90 us, the plots
def test_slow_run_up_of_the_inline_four_follows_the_steady_orders(tmp_path, capsys):
    from engsim.analysis.orders import order_response_from_loads
    path = example_path("i4-lanchester", "input")
    ev = tmp_path / "ru.toml"
    r0, r1, dur = 3000.0, 3300.0, 2.0
    ev.write_text(f'[event]\nname = "ru"\nshape = "run-up"\nrpm = [{r0:g}, {r1:g}]\nduration = {dur:g}\n')
    assert main(["transient", "--example", "i4-lanchester", "--event", str(ev), "-o", str(tmp_path / "o"),
                 "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    jsonschema.validate(doc, SCHEMA)
    assert doc["run_up"]["rpm"] == [r0, r1]
    system = read_input(path)
    ct = read_crank_train(path, system)
    static = _static_system(system)
    tracks = doc["order_tracks"]
    orders = sorted({tr["order"] for tr in tracks})
    rpm = np.array(tracks[0]["rpm"])
    assert rpm.min() > r0 and rpm.max() < r1
    steady = order_response_from_loads(static, rpm, orders, order_loads(system, ct, rpm, orders),
                                       damping="viscous")
    ref = steady.mount_forces  # (nr, no, m, 3) complex, the force on the base side in local axes
    big = np.abs(ref).max()
    # the quasi-steady criterion: a swept oscillator's first correction is k alpha (4 W^2 / |w_n^2 - W^2|^2 +
    # 1 / |w_n^2 - W^2|) of its amplitude at the order's frequency W = k w; here every order lies far above
    # the modes (6-13 Hz; the lowest order with force, 2, is at 100 Hz), so with the highest mode it bounds
    # the ramp's effect
    wn = np.sqrt(np.linalg.eigvals(np.linalg.solve(linear.mass_matrix(static), linear.stiffness_matrix(static))).real.max())
    alpha = 2 * np.pi * (r1 - r0) / 60 / dur
    names = [m.name for m in system.mounts]
    for tr in tracks:
        j, i = orders.index(tr["order"]), names.index(tr["mount"])
        # complex: the MuJoCo mount force (elastic + viscous, local axes) and the analytic force on the base
        # agree in sign and phase (Re(F exp(i k phi)), crank angle 0 at t = 0 on both sides)
        got = np.array(tr["magnitude"]) * np.exp(1j * np.radians(tr["phase_deg"]))
        want = ref[:, j, i, :]
        own = np.abs(want).max()
        if own < 0.01 * big:  # an order the crank train hardly excites: leakage and ringing, against the largest
            # the neighbours' leakage as their amplitude changes across a window and the free vibration
            # (measured about 1e-3 of the largest)
            assert np.abs(got - want).max() <= 3e-3 * big, tr
            continue
        big_w = 2 * np.pi * tr["order"] * rpm / 60
        eps = tr["order"] * alpha * (4 * big_w ** 2 / (big_w ** 2 - wn ** 2) ** 2 + 1 / (big_w ** 2 - wn ** 2))
        # floor 5e-3: the weight's preload, which MuJoCo's mounts carry and turn with the motion (a geometric
        # stiffness the linear model at the design position leaves out: up to 2.5e-3 of an order's largest
        # force here, 6e-4 with gravity off), RK4 at 40 steps a period (~1e-4), the Gauss load means; x2 margin
        assert np.all(np.abs(got - want).max(axis=1) <= (eps + 5e-3) * own), tr


def test_constant_speed_loads_are_the_step_means_of_the_excitation():
    # rpm = [3000, 3000]: each step's load is the mean over the step of sum_k Re(F_k exp(i k w t)), whose closed
    # form is Re(F_k (exp(i k w t1) - exp(i k w t0)) / (i k w h)); F_k from engsim.analysis.excitation.excitation
    from engsim.analysis.excitation import excitation
    from engsim.sim.transient import TransientOptions, prepare_event
    path = example_path("i4-lanchester", "input")
    system = read_input(path)
    ct = read_crank_train(path, system)
    ev = Event(name="steady", duration=0.2, torque=zero_table(), run_up=RunUp(3000.0, 3000.0, 0.2))
    prep = prepare_event(system, ev, TransientOptions(), crank_train=ct)
    h, n = prep.timestep, prep.nstep
    assert abs(n * h - 0.2) < 1e-12  # a whole number of steps
    w = 2 * np.pi * 3000 / 60
    # at least RUN_UP_STEPS_PER_PERIOD = 40 steps a period of the highest order (4) at 3000 rpm
    assert 1 / (h * 4 * 3000 / 60) >= 40 - 1e-9
    ex = excitation(system, ct, 3000.0, prep.orders)
    t0 = np.arange(n) * h
    want = np.zeros((n, 6))
    for ol in ex.orders:
        f = np.concatenate([ol.force, ol.moment])
        kw = ol.order * w
        want += (f[None, :] * ((np.exp(1j * kw * (t0 + h)) - np.exp(1j * kw * t0)) / (1j * kw * h))[:, None]).real
    # the two-point Gauss mean of exp(i theta) over a step of angle p errs by at most p^4 / 4320 (its error
    # term f''''(xi) h^4 / 4320 for the mean); x1.5 margin, plus round-off of the largest load
    scale = sum(np.abs(np.concatenate([ol.force, ol.moment])).max() for ol in ex.orders)
    tol = 1.5 * sum(np.abs(np.concatenate([ol.force, ol.moment])).max() * (ol.order * w * h) ** 4 / 4320
                    for ol in ex.orders) + 1e-12 * scale
    assert np.abs(prep.wrench[:, :6] - want).max() <= tol

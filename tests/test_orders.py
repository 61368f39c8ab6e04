"""The steady response by engine order over rpm (engsim.analysis.orders, engsim orders), against independent
computations: direct complex solves built here from solve's matrices, single-DOF and whirl closed forms,
the quasi-static equilibrium, the undamped modes, and constructed Campbell crossings."""

from __future__ import annotations

import json

import numpy as np
import pytest

from engsim.analysis import frf, orders
from engsim.analysis.solution import solve
from engsim.examples import example_path
from engsim.model.system import EngineSystem, Mount, RigidBody
from engsim.workflows.inputs import read_input
from systems import three_mount_skewed

#: Agreement of two double-precision solves of the same well-conditioned (condition < 1e6) complex system:
#: round-off is ~1e-16 times the condition number, so 1e-9 relative leaves three orders of margin.
SOLVE_RTOL = 1e-9


def _skew(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _square(k, c=0.0, a=0.3, mass=100.0, inertia=(4.0, 4.0, 6.0)):
    """A body on four identical isotropic mounts at (+-a, 0, 0) and (0, +-a, 0) in its C.G.'s plane: translations
    and rotations decouple; bounce stiffness 4 k, tilt stiffness about x and y 2 k a^2."""
    body = RigidBody(mass=mass, inertia=np.diag(inertia), cg=(0.0, 0.0, 0.0))
    pos = [(a, 0, 0), (-a, 0, 0), (0, a, 0), (0, -a, 0)]
    mounts = tuple(Mount(position=p, rates=(k, k, k), viscous=(c, c, c), name=f"m{i + 1}") for i, p in enumerate(pos))
    return EngineSystem(body=body, mounts=mounts, crank_axis=(0.0, 0.0, 1.0))


def _direct(system, rpm, order, load, j=0.0, axis=(0.0, 1.0, 0.0)):
    """The response at one point from solve's M, K, C, D and a gyroscopic block written here."""
    sol = solve(system)
    w = 2 * np.pi * order * rpm / 60
    z = (sol.stiffness_matrix + 1j * sol.structural_matrix / np.pi + 1j * w * sol.viscous_matrix
         - w ** 2 * sol.mass_matrix).astype(complex)
    omega = 2 * np.pi * rpm / 60
    # the reaction torque of the spinning parts on the body, J Omega a x theta', moved to the left-hand side
    z[3:6, 3:6] += 1j * w * (-j * omega * _skew(np.asarray(axis) / np.linalg.norm(axis)))
    return np.linalg.solve(z, load)


@pytest.mark.parametrize("j", [0.0, 0.8])
def test_one_point_equals_a_direct_solve_of_the_6x6_system(j):
    system = three_mount_skewed()
    rng = np.random.default_rng(3)
    rpms, ords = np.array([900.0, 2400.0]), np.array([0.5, 2.0, 3.0])
    loads = rng.normal(size=(2, 3, 6)) + 1j * rng.normal(size=(2, 3, 6))
    resp = orders.order_response_from_loads(system, rpms, ords, loads, rotating_inertia=j)
    for a in range(2):
        for b in range(3):
            x = _direct(system, rpms[a], ords[b], loads[a, b], j)
            np.testing.assert_allclose(resp.cg[a, b], x, rtol=SOLVE_RTOL, atol=SOLVE_RTOL * np.abs(x).max())
            # each mount's force on the ground: (k + i d / pi + i w c) times its attachment point's motion
            w = 2 * np.pi * ords[b] * rpms[a] / 60
            for n, m in enumerate(system.mounts):
                r = np.asarray(m.position) - np.asarray(system.body.cg)
                u = x[:3] + np.cross(x[3:], r)
                kc = m.stiffness_tensor + 1j * m.structural_tensor / np.pi + 1j * w * m.viscous_tensor
                f = kc @ u
                np.testing.assert_allclose(resp.mount_forces_global[a, b, n], f, rtol=SOLVE_RTOL,
                                           atol=SOLVE_RTOL * np.abs(f).max())
                np.testing.assert_allclose(resp.mount_forces[a, b, n], m.rotation.T @ f, rtol=SOLVE_RTOL,
                                           atol=SOLVE_RTOL * np.abs(f).max())


def test_two_bodies_equal_a_direct_solve_of_the_12x12_system():
    system = read_input(example_path("v6-diesel-cradle"))
    sol = solve(system)
    rng = np.random.default_rng(5)
    load = rng.normal(size=12) + 1j * rng.normal(size=12)
    rpm, order, j = 1800.0, 1.5, 0.4
    resp = orders.order_response_from_loads(system, [rpm], [order], load[None, None], rotating_inertia=j)
    w, omega = 2 * np.pi * order * rpm / 60, 2 * np.pi * rpm / 60
    a = system.crank_axis_array / np.linalg.norm(system.crank_axis_array)
    z = (sol.stiffness_matrix + 1j * sol.structural_matrix / np.pi + 1j * w * sol.viscous_matrix
         - w ** 2 * sol.mass_matrix).astype(complex)
    z[3:6, 3:6] += 1j * w * (-j * omega * _skew(a))  # the engine (first body) carries the crank
    x = np.linalg.solve(z, load)
    np.testing.assert_allclose(resp.cg[0, 0], x, rtol=SOLVE_RTOL, atol=SOLVE_RTOL * np.abs(x).max())


def test_bounce_equals_the_single_dof_closed_form():
    k, c, mass = 2.0e5, 300.0, 100.0
    system = _square(k, c, mass=mass)
    rpms = np.linspace(300, 6000, 40)
    ords = np.array([0.5, 1.0, 2.0])
    f0 = 250.0
    loads = np.zeros((len(rpms), len(ords), 6), complex)
    loads[..., 2] = f0  # vertical force at the C.G.
    resp = orders.order_response_from_loads(system, rpms, ords, loads, rotating_inertia=0.5)
    w = 2 * np.pi * ords[None] * rpms[:, None] / 60
    expect = f0 / np.sqrt((4 * k - mass * w ** 2) ** 2 + (4 * c * w) ** 2)
    np.testing.assert_allclose(np.abs(resp.cg[..., 2]), expect, rtol=SOLVE_RTOL)
    # nothing else moves: the layout decouples bounce (the spin about z couples only the tilts)
    assert np.abs(resp.cg[..., [0, 1, 3, 4, 5]]).max() <= SOLVE_RTOL * expect.max()
    # each of the four mounts carries a quarter of the transmitted force (k + i w c) x
    trans = np.abs((k + 1j * c * w) * resp.cg[..., 2])
    np.testing.assert_allclose(np.abs(resp.mount_forces_global[..., 2]), np.repeat(trans[..., None], 4, -1),
                               rtol=SOLVE_RTOL)


def test_quasi_static_mount_forces_balance_the_load():
    system = three_mount_skewed()
    rng = np.random.default_rng(11)
    load = rng.normal(size=6) * np.array([100, 100, 100, 10, 10, 10])
    rpm, order = 1.0, 0.5  # 1/120 Hz
    resp = orders.order_response_from_loads(system, [rpm], [order], load[None, None].astype(complex))
    f = resp.mount_forces_global[0, 0]
    cg = np.asarray(system.body.cg)
    moments = sum(np.cross(np.asarray(m.position) - cg, f[n]) for n, m in enumerate(system.mounts))
    # the mounts' forces (damping included) balance the load but for the body's inertia w^2 M x, about
    # (w / w_lowest)^2 of the load: 4e-6 at 1/120 Hz against a lowest mode near 4 Hz; 10 times that covers
    # the mix of forces and moments in one bound
    lowest = solve(system).frequencies_hz[0]
    w = 2 * np.pi * order * rpm / 60
    tol = 10 * (w / (2 * np.pi * lowest)) ** 2 * np.abs(load).max()
    assert lowest > 1
    np.testing.assert_allclose(f.sum(axis=0), load[:3], atol=tol)
    np.testing.assert_allclose(moments, load[3:], atol=tol)


def test_forward_whirl_resonance_has_the_gyroscopic_sign():
    """A moment turning forward about the spin axis z meets ``k_t - I w^2 + J Omega w + i c_t w`` (derived in
    gyroscopic_matrix's notes); the opposite sign of G would give ``- J Omega w``."""
    k, c, a, inertia, j = 2.0e5, 200.0, 0.3, 4.0, 0.9
    system = _square(k, c, a=a, inertia=(inertia, inertia, 6.0))
    kt, ct = 2 * k * a ** 2, 2 * c * a ** 2
    rpms = np.linspace(600, 6000, 28)
    ords = np.array([0.5, 1.0, 1.5])
    m0 = 30.0
    loads = np.zeros((len(rpms), len(ords), 6), complex)
    loads[..., 3], loads[..., 4] = m0, -1j * m0  # (cos wt, sin wt): turns positively about z
    resp = orders.order_response_from_loads(system, rpms, ords, loads, rotating_inertia=j)
    omega = 2 * np.pi * rpms[:, None] / 60
    w = ords[None] * omega
    expect = m0 / np.abs(kt - inertia * w ** 2 + j * omega * w + 1j * ct * w)
    np.testing.assert_allclose(np.abs(resp.cg[..., 3]), expect, rtol=SOLVE_RTOL)
    np.testing.assert_allclose(resp.cg[..., 4], -1j * resp.cg[..., 3], rtol=SOLVE_RTOL,
                               atol=SOLVE_RTOL * expect.max())


def test_whirl_pair_splits_as_the_closed_form():
    k, a, inertia, j = 2.0e5, 0.3, 4.0, 0.9
    system = _square(k, 0.0, a=a, inertia=(inertia, inertia, 6.0))
    kt = 2 * k * a ** 2
    rpms = np.array([0.0001, 1000.0, 3000.0, 6000.0])
    nat = orders.natural_frequencies(system, rpms, orders.gyroscopic_matrix(system, j, 1.0))
    base = solve(system).frequencies_hz
    for r, f in zip(rpms, nat):
        h = j * 2 * np.pi * r / 60 / (2 * inertia)  # roots of w^2 -+ (J Omega / I) w - k_t / I = 0
        fwd = (h + np.sqrt(h ** 2 + kt / inertia)) / (2 * np.pi)
        bwd = (-h + np.sqrt(h ** 2 + kt / inertia)) / (2 * np.pi)
        tilt = np.sqrt(kt / inertia) / (2 * np.pi)
        others = np.delete(base, np.argsort(np.abs(base - tilt))[:2])  # bounce, the translations, the spin's yaw
        expect = np.sort(np.concatenate([others, [fwd, bwd]]))
        np.testing.assert_allclose(f, expect, rtol=1e-9)  # eigenvalues of a 12x12 real matrix: ~1e-13


def test_without_spin_natural_frequencies_are_the_modal_solution():
    for system in (three_mount_skewed(), read_input(example_path("v6-diesel-cradle"))):
        loads = np.ones((3, 2, system.n_dof), complex)
        resp = orders.order_response_from_loads(system, [700.0, 2000.0, 5000.0], [1.0, 2.0], loads)
        modes = solve(system).frequencies_hz
        for row in resp.natural_frequencies_hz:
            np.testing.assert_allclose(row, modes, rtol=1e-9)  # two eigen-solvers of one problem: ~1e-13


def test_crossings_of_a_constructed_diagram():
    rpms = np.arange(600.0, 3001.0, 100.0)
    nat = np.stack([np.full_like(rpms, 20.0), 10.0 + rpms / 600.0], axis=1)
    got = orders.campbell_crossings(rpms, [0.5, 1.0, 2.0], nat)
    # 20 Hz: order 1 at 1200 rpm, order 2 at 600 (grid points), order 0.5 at 2400; the rising mode meets order 1
    # where rpm / 60 = 10 + rpm / 600, 6000 / 9 rpm, order 0.5 where rpm / 120 = 10 + rpm / 600, 1500 rpm, and
    # order 2 at rpm / 30 = 10 + rpm / 600, 6000 / 19 rpm, below the grid (mode j is column j - 1)
    expect = {(1, 0.5, 2400.0), (1, 1.0, 1200.0), (1, 2.0, 600.0), (2, 1.0, 6000.0 / 9), (2, 0.5, 1500.0)}
    assert len(got) == len(expect)
    for cr in got:
        match = [e for e in expect if e[0] == cr.mode and e[1] == cr.order]
        assert len(match) == 1
        assert cr.rpm == pytest.approx(match[0][2], rel=1e-12)  # linear lines: interpolation is exact
        assert cr.frequency_hz == pytest.approx(cr.order * cr.rpm / 60, rel=1e-12)


def test_crossings_of_a_model_are_at_sixty_f_over_k():
    system = three_mount_skewed()
    rpms = orders.rpm_range(300, 6000, 50)
    ords = np.array([0.5, 1.0, 2.0, 3.0])
    resp = orders.order_response_from_loads(system, rpms, ords, np.zeros((len(rpms), 4, 6), complex))
    modes = solve(system).frequencies_hz
    expect = sorted((j + 1, k, 60 * f / k) for k in ords for j, f in enumerate(modes) if 300 <= 60 * f / k <= 6000)
    got = sorted((c.mode, c.order, c.rpm) for c in resp.crossings)
    assert [g[:2] for g in got] == [e[:2] for e in expect]
    np.testing.assert_allclose([g[2] for g in got], [e[2] for e in expect], rtol=1e-9)  # constant curves


def test_frequency_dependent_mounts_as_the_frequency_response():
    system = read_input(example_path("v6-diesel-hydro"))
    assert system.has_dynamic
    exc = frf.parse_excitation("torque:crank", system)
    rpms, order = np.array([600.0, 1500.0, 4200.0]), 1.5
    resp = orders.order_response_from_loads(system, rpms, [order], exc.on(system)[None, None].repeat(3, 0))
    ref = frf.frequency_response(system, exc, order * rpms / 60)
    np.testing.assert_allclose(resp.cg[:, 0], ref.cg, rtol=SOLVE_RTOL, atol=SOLVE_RTOL * np.abs(ref.cg).max())
    np.testing.assert_allclose(resp.mount_forces_global[:, 0], ref.mount_forces, rtol=SOLVE_RTOL,
                               atol=SOLVE_RTOL * np.abs(ref.mount_forces).max())


def test_bad_requests_are_refused():
    from engsim.errors import OptionError
    system = three_mount_skewed()
    with pytest.raises(OptionError, match="loads"):
        orders.order_response_from_loads(system, [1000.0], [1.0], np.zeros((1, 2, 6)))
    with pytest.raises(OptionError, match="rpms"):
        orders.order_response_from_loads(system, [-5.0], [1.0], np.zeros((1, 1, 6)))
    with pytest.raises(OptionError, match="rotating_inertia"):
        orders.order_response_from_loads(system, [1000.0], [1.0], np.zeros((1, 1, 6)), rotating_inertia=-1.0)
    with pytest.raises(OptionError, match="rpm_step"):
        orders.rpm_range(600, 6000, 0)
    np.testing.assert_allclose(orders.rpm_range(600, 6000, 25)[[0, -1]], [600, 6000])
    assert len(orders.rpm_range(600, 6000, 25)) == 217


# ---- the report: JSON (the schema, strict), text, CSV, plots ---------------------------------------------------

def _cradle_response(j=0.25):
    system = read_input(example_path("v6-diesel-cradle"))
    rpms = orders.rpm_range(600, 3000, 100)
    ords = np.array([0.5, 1.0, 3.0])
    rng = np.random.default_rng(2)
    loads = np.zeros((len(rpms), 3, 12), complex)
    loads[..., :6] = rng.normal(size=(len(rpms), 3, 6)) * 50
    return system, orders.order_response_from_loads(system, rpms, ords, loads, rotating_inertia=j)


def _schema_validator():
    from pathlib import Path

    from jsonschema import Draft202012Validator
    schema = json.loads((Path(__file__).resolve().parents[1] / "docs" / "schemas" / "orders.schema.json").read_text())
    Draft202012Validator.check_schema(schema)
    return Draft202012Validator(schema)


def test_json_follows_the_schema_and_the_response():
    from engsim.report import orders as report
    from engsim.report.jsonout import to_json
    system, resp = _cradle_response()
    mp = orders.modal_participation(system, resp)
    data = json.loads(to_json(report.to_dict(resp, case=None, participation=mp)),
                      parse_constant=lambda c: pytest.fail(c))
    _schema_validator().validate(data)
    assert data["rpm"] == resp.rpm.tolist() and data["orders"] == [0.5, 1.0, 3.0]
    assert len(data["mount_forces"]) == system.n_mounts * 3
    entry = next(e for e in data["mount_forces_global"] if e["mount"] == system.mounts[1].name and e["order"] == 1.0)
    np.testing.assert_allclose(entry["magnitude"], np.abs(resp.mount_forces_global[:, 1, 1]), rtol=1e-15)
    assert np.asarray(data["natural_frequencies_hz"]).shape == (len(resp.rpm), 12)
    assert len(data["bodies"]) == 2 and np.asarray(data["cg_displacement"][0]["magnitude"]).shape == (len(resp.rpm), 6)


def test_peak_force_over_a_cycle_is_the_ellipse_semi_major_axis():
    _, resp = _cradle_response()
    f = resp.mount_forces_global[3, 1, 2]  # one mount, one point
    t = np.linspace(0, 2 * np.pi, 200001)
    sampled = np.linalg.norm((f[:, None] * np.exp(1j * t)[None]).real, axis=0).max()
    # the sampled maximum misses the true one by at most (dt / 2)^2 / 2 relative (a cosine's top): 1.3e-10
    assert resp.peak_mount_force()[3, 1, 2] == pytest.approx(sampled, rel=1e-9)


def test_text_csv_and_plots(tmp_path):
    from engsim.report import orders as report
    system, resp = _cradle_response()
    text = report.format_text(resp, participation=orders.modal_participation(system, resp))
    assert "PEAK MOUNT FORCE PER ORDER" in text and "CROSSINGS" in text and "MODAL PARTICIPATION" in text
    for m in system.mounts:
        assert f"   {m.name} " in text
    assert f"CROSSINGS (an order line meets a natural frequency): {len(resp.crossings)}" in text
    rows = report.to_csv(resp).splitlines()
    assert len(rows) == 1 + len(resp.rpm) * 3
    head, first = rows[0].split(","), [float(v) for v in rows[1].split(",")]
    assert len(first) == len(head)
    assert first[:3] == [resp.rpm[0], 0.5, 0.5 * resp.rpm[0] / 60]
    small = orders.order_response_from_loads(three_mount_skewed(), [800.0, 1600.0, 2400.0], [1.0, 2.0],
                                             np.ones((3, 2, 6), complex), rotating_inertia=0.3)
    paths = report.write_plots(small, tmp_path / "plots")
    assert [p.name for p in paths] == ["order-mount-forces.png", "campbell.png", "waterfall.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_modal_participation_sums_to_the_response_and_matches_the_modal_closed_form():
    k, c = 2.0e5, 300.0
    system = _square(k, c, a=0.35, inertia=(4.0, 5.0, 6.0))  # every mount c / k: proportional damping C = (c/k) K
    rng = np.random.default_rng(8)
    rpms, ords = np.array([700.0, 1900.0, 4400.0]), np.array([0.5, 1.0, 2.0])
    loads = rng.normal(size=(3, 3, 6)) + 1j * rng.normal(size=(3, 3, 6))
    resp = orders.order_response_from_loads(system, rpms, ords, loads)
    mp = orders.modal_participation(system, resp)
    sol = solve(system)
    v = sol.modes.vectors
    np.testing.assert_allclose(np.einsum("aj,roj->roa", v, mp.modal_response), resp.cg, rtol=SOLVE_RTOL,
                               atol=SOLVE_RTOL * np.abs(resp.cg).max())
    w = 2 * np.pi * ords[None, :, None] * rpms[:, None, None] / 60
    w2 = sol.modes.omega2[None, None]
    expect = np.einsum("aj,roa->roj", v, loads) / (w2 - w ** 2 + 1j * w * (c / k) * w2)
    np.testing.assert_allclose(mp.modal_response, expect, rtol=SOLVE_RTOL, atol=SOLVE_RTOL * np.abs(expect).max())
    np.testing.assert_allclose(mp.share_percent.sum(axis=-1), 100.0, rtol=1e-12)
    mass_square = np.einsum("roa,ab,rob->ro", resp.cg.conj(), sol.mass_matrix, resp.cg).real
    np.testing.assert_allclose(mp.share_percent, 100 * np.abs(expect) ** 2 / mass_square[..., None], rtol=1e-8)


# ---- the command ---------------------------------------------------------------------------------------------

#: A V6's crank train in the short form, added to an example's input (the crank train's own conventions and
#: closed forms are the excitation's tests; here it is the load the command reads).
_CRANK_TRAIN = """
[crank_train]
strokes = 4
stroke = 0.086
con_rod = 0.152
bore = 0.0955
reciprocating_mass = 0.95
rotating_inertia = 0.25
crank_centre = [1.40, 0.0, 0.55]
layout = "V"
cylinders = 6
bank_angle_deg = 90.0
cylinder_pitch = 0.1
rotating_mass = 0.5
"""


def _input(tmp_path, example="v6-diesel-cradle", crank_train=True):
    text = example_path(example).read_text()
    path = tmp_path / f"{example}-ct.toml"
    path.write_text(text + (_CRANK_TRAIN if crank_train else ""))
    return path


def _cli(capsys, *argv):
    from engsim.cli import main
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_json_is_the_library_response_and_follows_the_schema(tmp_path, capsys):
    from engsim.analysis.excitation import order_loads
    from engsim.io.crank_train import read_crank_train
    path = _input(tmp_path)
    code, out, err = _cli(capsys, "orders", str(path), "--rpm", "600:3000:200", "--orders", "1,2,3", "--json")
    assert code == 0, err
    data = json.loads(out, parse_constant=lambda c: pytest.fail(f"{c} in the JSON"))
    _schema_validator().validate(data)
    system = read_input(path)
    ct = read_crank_train(path, system)
    rpms = np.arange(600.0, 3001.0, 200.0)
    assert data["rpm"] == rpms.tolist() and data["orders"] == [1.0, 2.0, 3.0]
    assert data["rotating_inertia"] == 0.25 and data["gyroscopic"] is True
    # the command's response is the library's on the crank train's loads, mount forces and C.G. alike
    ref = orders.order_response_from_loads(system, rpms, [1.0, 2.0, 3.0], order_loads(system, ct, rpms, [1, 2, 3]),
                                           rotating_inertia=0.25)
    entry = next(e for e in data["mount_forces"] if e["mount"] == "mount2" and e["order"] == 2.0)
    np.testing.assert_allclose(entry["magnitude"], np.abs(ref.mount_forces[:, 1, 1]), rtol=1e-12)
    np.testing.assert_allclose(data["cg_displacement"][0]["magnitude"], np.abs(ref.cg[:, 0, :6]), rtol=1e-12)
    assert len(data["crossings"]) == len(ref.crossings)


def test_cli_csv_plots_and_text(tmp_path, capsys):
    path = _input(tmp_path, "v6-diesel-loaded")
    csv, plots = tmp_path / "o.csv", tmp_path / "plots"
    code, out, err = _cli(capsys, "orders", str(path), "--rpm", "800,1600,2400", "--orders", "1,2", "--csv",
                          str(csv), "--plots", str(plots))
    assert code == 0, err
    assert "PEAK MOUNT FORCE PER ORDER" in out and "CROSSINGS" in out
    assert len(csv.read_text().splitlines()) == 1 + 3 * 2
    for name in ("order-mount-forces.png", "campbell.png", "waterfall.png"):
        assert (plots / name).stat().st_size > 0 and name in err
    assert "o.csv" in err


def test_cli_case_is_the_operating_points_model(tmp_path, capsys):
    from engsim.analysis.operating_point import case_system
    path = _input(tmp_path, "v6-diesel-loaded")
    code, out, err = _cli(capsys, "orders", str(path), "--rpm", "1000,2000", "--orders", "1", "--case",
                          "wot-first-gear", "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["case"] == "wot-first-gear"
    tangent = case_system(read_input(path), "wot-first-gear")
    modes = solve(tangent).frequencies_hz
    _, plain, _ = _cli(capsys, "orders", str(path), "--rpm", "1000,2000", "--orders", "1", "--json")
    # linearized at the operating point: its tangent model's frequencies (to the gyroscopic shift of a
    # 0.25 kg*m^2 crank at 1000 rpm, well under 1 %), not the input's
    np.testing.assert_allclose(data["natural_frequencies_hz"][0], modes, rtol=1e-2)
    assert not np.allclose(json.loads(plain)["natural_frequencies_hz"][0], modes, rtol=1e-3)


@pytest.mark.parametrize("argv, words", [
    (["--rpm", "600:100:25"], ["--rpm", "rpm_stop"]),
    (["--rpm", "fast"], ["--rpm"]),
    (["--orders", "1,-2"], ["--orders"]),
])
def test_cli_bad_options_are_one_line_exit_2(tmp_path, capsys, argv, words):
    path = _input(tmp_path, "v6-diesel-loaded")
    code, out, err = _cli(capsys, "orders", str(path), *argv)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    for w in words:
        assert w in err


def test_cli_without_a_crank_train_is_bad_input(tmp_path, capsys):
    path = _input(tmp_path, "v6-diesel-loaded", crank_train=False)
    code, out, err = _cli(capsys, "orders", str(path), "--json")
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and str(path) in err and "crank_train" in err


def test_chunked_stacks_give_the_same_response(monkeypatch):
    system = read_input(example_path("v6-diesel-cradle"))
    rng = np.random.default_rng(4)
    rpms, ords = orders.rpm_range(600, 2000, 100), np.array([0.5, 1.0, 2.0])
    loads = rng.normal(size=(len(rpms), 3, 12)) + 0j
    whole = orders.order_response_from_loads(system, rpms, ords, loads, rotating_inertia=0.3)
    monkeypatch.setattr(orders, "CHUNK", 7)  # 45 points: six full chunks and a partial one
    parts = orders.order_response_from_loads(system, rpms, ords, loads, rotating_inertia=0.3)
    # the same stacked LAPACK solves, point by point: equal to round-off
    np.testing.assert_allclose(parts.cg, whole.cg, rtol=1e-12, atol=1e-12 * np.abs(whole.cg).max())
    np.testing.assert_allclose(parts.mount_forces, whole.mount_forces, rtol=1e-12,
                               atol=1e-12 * np.abs(whole.mount_forces).max())
    np.testing.assert_allclose(parts.natural_frequencies_hz, whole.natural_frequencies_hz, rtol=1e-12)


def test_spinning_with_frequency_dependent_mounts():
    """The gyroscopic solve on hydraulic mounts: the motion against a direct solve of K*(w) - w^2 M + i w G, and
    the mount forces (the recovery re-solves without G) against the frequency response's forces per unit
    motion, from six unit loads."""
    from engsim.analysis import dynamic_stiffness
    system = read_input(example_path("v6-diesel-hydro"))
    rpm, order, j = 1500.0, 1.5, 0.35
    load = np.array([40.0, -25.0, 300.0, 12.0, -30.0, 55.0]) + 0j
    resp = orders.order_response_from_loads(system, [rpm], [order], load[None, None], rotating_inertia=j)
    f = order * rpm / 60
    w, omega = 2 * np.pi * f, 2 * np.pi * rpm / 60
    a = system.crank_axis_array / np.linalg.norm(system.crank_axis_array)
    z = dynamic_stiffness.dynamic_stiffness_matrices(system, [f])[0] - w ** 2 * solve(system).mass_matrix
    z[3:6, 3:6] += 1j * w * (-j * omega * _skew(a))
    x = np.linalg.solve(z, load)
    np.testing.assert_allclose(resp.cg[0, 0], x, rtol=SOLVE_RTOL, atol=SOLVE_RTOL * np.abs(x).max())
    # forces are linear in the motion: Phi = F_unit X_unit^-1 over the six unit loads of engsim frf
    units = [frf.frequency_response(system, frf.Excitation(np.eye(6)[i], f"unit {i}"), [f]) for i in range(6)]
    x_unit = np.stack([u.cg[0] for u in units], axis=1)  # (6, 6)
    f_unit = np.stack([u.mount_forces[0].reshape(-1) for u in units], axis=1)  # (3m, 6)
    expect = (f_unit @ np.linalg.solve(x_unit, x)).reshape(-1, 3)
    # the unit responses' inverse multiplies the round-off by its condition number, about 30 here: SOLVE_RTOL holds
    np.testing.assert_allclose(resp.mount_forces_global[0, 0], expect, rtol=SOLVE_RTOL,
                               atol=SOLVE_RTOL * np.abs(expect).max())

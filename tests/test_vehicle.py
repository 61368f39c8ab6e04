"""The engine in the vehicle (``--example v6-diesel-vehicle``) against an independent 13-DOF model.

The reference is the layout of a public engine-in-vehicle model (the MATLAB tool NVHteam): the engine with six
DOF at its C.G., a sprung body with bounce, roll and pitch only, four wheels that only bounce; engine mounts
between the engine and the body (each a 3 x 3 stiffness in global axes at a point given relative to both C.G.s),
a vertical suspension spring between the body and each wheel at the wheel's (X, Y) relative to the body's
C.G., and a tyre spring between each wheel and the road.  Its M and K are written here from the equations of
motion (the potential energy 1/2 d^T k d of each spring, with d the relative displacement of its two ends
written out component by component), in the peer's DOF order (wheels, body, engine), for any number of engine
mounts, and compared with engsim's after the permutation to engsim's order (engine, body, wheels).  Nothing
here calls engsim to build the expected values; the mount orientation matrices are written here too.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from engsim.analysis import linear
from engsim.analysis.solution import solve
from engsim.examples import example_path
from engsim.io import read_input
from engsim.io.toml_input import parse_toml

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = example_path("v6-diesel-vehicle")

#: M and K: both sides are sums of a few products of the file's numbers (rates ~1e5 N/m, lever arms ~1 m);
#: the assembly orders differ, so they agree to round-off of the largest entries, a few eps of the norm.
MATRIX_RTOL = 1e-13
#: Frequencies: a symmetric-definite 13 x 13 eigenproblem whose frequencies span 1 to 20 Hz (eigenvalues within
#: a factor ~400 of each other): each solver's backward error is ~eps ||K||, relative error of omega^2 below
#: ~1e-13, halved for omega.
FREQ_RTOL = 1e-11
#: Mode shapes: a MAC of 1 - 1e-9 allows a rotation of sqrt(1e-9) ~ 3e-5 rad between the two shapes; round-off
#: turns a shape by ~eps ||K|| / (its gap to the next mode), < 1e-12 for gaps above 1e-3 of omega^2.
MAC_MIN = 1.0 - 1e-9
#: Modes closer than this (relative gap of their frequencies) are compared as a subspace: within such a pair
#: the split of the shapes is ill-determined (round-off and an ordering swap move it freely).
CLUSTER_RTOL = 1e-3

G = 9.8


# ---- the independent model ---------------------------------------------------------------------------------

def _rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _axes_from_angles(deg):
    """Columns: the mount's compression, lateral, fore/aft directions after turning X, Y, Z by theta_x about the
    fixed X axis, then theta_y about the fixed Y axis, then theta_z about the fixed Z axis (ENGSIM's angles)."""
    tx, ty, tz = (math.radians(a) for a in deg)
    return _rot_z(tz) @ _rot_y(ty) @ _rot_x(tx)


def _global_stiffness(rates, axes):
    """A mount's 3 x 3 stiffness in global axes: sum over its axes of k_i e_i e_i^T."""
    return sum(k * np.outer(axes[:, i], axes[:, i]) for i, k in enumerate(rates))


def peer_matrices(car):
    """(M, K) of the 13-DOF model in the peer's DOF order: z_w1 .. z_w4, body z, body roll, body pitch, engine
    x, y, z, theta_x, theta_y, theta_z (small rotations about the global axes through each C.G.).

    ``car``: dict with ``engine`` (mass, cg, inertia 3 x 3), ``body`` (mass, cg, ixx, iyy), ``wheels`` (list of
    four dicts: mass, x, y, ks, kt) and ``mounts`` (list of dicts: position, rates, axes 3 x 3 columns P, Q, R).
    """
    nw = len(car["wheels"])
    n = nw + 3 + 6
    ib, ie = nw, nw + 3                     # first index of the body's and of the engine's DOF
    M = np.zeros((n, n))
    K = np.zeros((n, n))
    for j, w in enumerate(car["wheels"]):
        M[j, j] = w["mass"]
    M[ib, ib], M[ib + 1, ib + 1], M[ib + 2, ib + 2] = car["body"]["mass"], car["body"]["ixx"], car["body"]["iyy"]
    M[ie:ie + 3, ie:ie + 3] = car["engine"]["mass"] * np.eye(3)
    M[ie + 3:, ie + 3:] = car["engine"]["inertia"]

    bx, by, bz = car["body"]["cg"]
    ex, ey, ez = car["engine"]["cg"]
    for j, w in enumerate(car["wheels"]):
        xs, ys = w["x"] - bx, w["y"] - by
        # suspension: d = z_wheel - (z_body + roll * ys - pitch * xs), the body corner's vertical motion being
        # z + (roll e_x + pitch e_y) x (xs, ys, .) along Z
        t = np.zeros(n)
        t[j], t[ib], t[ib + 1], t[ib + 2] = 1.0, -1.0, -ys, xs
        K += w["ks"] * np.outer(t, t)
        K[j, j] += w["kt"]                  # the tyre: d = z_wheel (the road held)
    for m in car["mounts"]:
        px, py, pz = m["position"]
        rx, ry, rz = px - ex, py - ey, pz - ez   # from the engine's C.G.
        Rx, Ry, Rz = px - bx, py - by, pz - bz   # from the body's C.G.
        T = np.zeros((3, n))
        # engine end: u + theta x r, theta x r = (ty rz - tz ry, tz rx - tx rz, tx ry - ty rx)
        T[:, ie:ie + 3] = np.eye(3)
        T[0, ie + 4], T[0, ie + 5] = rz, -ry
        T[1, ie + 3], T[1, ie + 5] = -rz, rx
        T[2, ie + 3], T[2, ie + 4] = ry, -rx
        # minus the body end: z e_z + (roll e_x + pitch e_y) x R = (pitch Rz, -roll Rz, z + roll Ry - pitch Rx)
        T[2, ib] -= 1.0
        T[1, ib + 1] -= -Rz
        T[2, ib + 1] -= Ry
        T[0, ib + 2] -= Rz
        T[2, ib + 2] -= -Rx
        K += T.T @ _global_stiffness(m["rates"], m["axes"]) @ T
    return M, K


def peer_order_names(car, wheel_names):
    """The engsim DOF names of the peer's order (for the permutation)."""
    return ([f"{w}.Z" for w in wheel_names] + ["body.Z", "body.THETAX", "body.THETAY"]
            + [f"engine.{d}" for d in ("X", "Y", "Z", "THETAX", "THETAY", "THETAZ")])


# ---- the example's numbers, written again here (from the file's text) --------------------------------------

WHEELS = ("wheel_fl", "wheel_fr", "wheel_rl", "wheel_rr")


def example_car():
    """The example's model as the peer's inputs: the values of engsim/examples/v6-diesel-vehicle, typed again."""
    front, rear = (40.0, 1.45, 26000.0), (35.0, 4.15, 22000.0)
    wheels = [dict(mass=m, x=x, y=y, ks=ks, kt=200000.0)
              for (m, x, ks), y in ((front, 0.775), (front, -0.775), (rear, 0.775), (rear, -0.775))]
    thesis = [([1.312, -0.24, 0.462], [223667.0, 44733.0, 44733.0], [0.0, -45.0, 0.0]),
              ([1.898, -0.213, 0.41], [170167.0, 126050.0, 48619.0], [0.0, -39.0, 180.0]),
              ([1.342, 0.21, 0.432], [217167.0, 434334.0, 108583.0], [0.0, -75.0, 0.0]),
              ([1.83, 0.236, 0.416], [232167.0, 464334.0, 116083.0], [0.0, -45.0, 180.0])]
    mounts = [dict(position=p, rates=r, axes=_axes_from_angles(a)) for p, r, a in thesis]
    engine = dict(mass=276.7, cg=[1.5366, 0.0693, 0.6610],
                  inertia=np.array([[15.8, 0.8, -0.9], [0.8, 11.64, 3.2], [-0.9, 3.2, 15.69]]))
    body = dict(mass=1150.0, cg=[2.75, 0.0, 0.55], ixx=420.0, iyy=1880.0)
    return dict(engine=engine, body=body, wheels=wheels, mounts=mounts)


# ---- generated variants: random cars written as engsim input files ----------------------------------------

def _f(x) -> str:
    return repr(float(x))


def _vec(v) -> str:
    return "[" + ", ".join(_f(x) for x in v) + "]"


def random_car(seed, n_mounts):
    """A random car in the peer's layout (positions, rates, orientations, masses and inertias drawn), with the
    engsim TOML text of the same model."""
    rng = np.random.default_rng(seed)
    # engine inertia: principal moments meeting A + B >= C, turned by a random rotation
    while True:
        mom = rng.uniform(5.0, 25.0, 3)
        if all(mom[i] + mom[(i + 1) % 3] >= mom[(i + 2) % 3] for i in range(3)):
            break
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    inertia = q @ np.diag(mom) @ q.T
    inertia = 0.5 * (inertia + inertia.T)
    engine = dict(mass=rng.uniform(120.0, 320.0), cg=rng.uniform([1.2, -0.2, 0.5], [1.8, 0.2, 0.8]),
                  inertia=inertia)
    body = dict(mass=rng.uniform(800.0, 1600.0), cg=rng.uniform([2.4, -0.05, 0.45], [3.0, 0.05, 0.65]),
                ixx=rng.uniform(250.0, 600.0), iyy=rng.uniform(1200.0, 2800.0))
    xf, xr = rng.uniform(1.2, 1.6), rng.uniform(3.8, 4.4)
    wheels = []
    for x, y in ((xf, 1.0), (xf, -1.0), (xr, 1.0), (xr, -1.0)):
        wheels.append(dict(mass=rng.uniform(25.0, 50.0), x=x + rng.uniform(-0.02, 0.02),
                           y=y * rng.uniform(0.7, 0.85), ks=rng.uniform(15e3, 40e3), kt=rng.uniform(150e3, 300e3)))
    mounts = []
    for _ in range(n_mounts):
        angles = rng.uniform(-180.0, 180.0, 3)
        mounts.append(dict(position=engine["cg"] + rng.uniform([-0.4, -0.4, -0.3], [0.4, 0.4, 0.1]),
                           rates=rng.uniform(3e4, 5e5, 3), angles=angles, axes=_axes_from_angles(angles)))
    car = dict(engine=engine, body=body, wheels=wheels, mounts=mounts)

    lines = ['title = "random car"', 'units = "SI"', f"gravity = {G}", "", "[engine]",
             f"mass = {_f(engine['mass'])}", f"cg = {_vec(engine['cg'])}",
             "inertia = [" + ", ".join(_vec(r) for r in inertia) + "]", "",
             "[[bodies]]", 'name = "body"', f"mass = {_f(body['mass'])}", f"cg = {_vec(body['cg'])}",
             'dofs = ["Z", "THETAX", "THETAY"]',
             f"inertia = [[{_f(body['ixx'])}, 0.0, 0.0], [0.0, {_f(body['iyy'])}, 0.0], [0.0, 0.0, 0.0]]", ""]
    for name, w in zip(WHEELS, wheels):
        lines += ["[[bodies]]", f'name = "{name}"', f"mass = {_f(w['mass'])}",
                  f"cg = [{_f(w['x'])}, {_f(w['y'])}, 0.3]", 'dofs = ["Z"]', ""]
    for i, m in enumerate(mounts):
        lines += ["[[mounts]]", f'name = "mount{i + 1}"', 'between = ["body", "engine"]',
                  f"position = {_vec(m['position'])}", f"rates = {_vec(m['rates'])}",
                  f"angles_deg = {_vec(m['angles'])}", ""]
    up = "axes = { compression = [0.0, 0.0, 1.0], lateral = [0.0, 1.0, 0.0] }"
    for name, w in zip(WHEELS, wheels):
        lines += ["[[mounts]]", f'name = "spring_{name}"', f'between = ["body", "{name}"]',
                  f"position = [{_f(w['x'])}, {_f(w['y'])}, 0.3]", up, f"rates = [{_f(w['ks'])}, 0.0, 0.0]", "",
                  "[[mounts]]", f'name = "tyre_{name}"', f'between = ["ground", "{name}"]',
                  f"position = [{_f(w['x'])}, {_f(w['y'])}, 0.0]", up, f"rates = [{_f(w['kt'])}, 0.0, 0.0]", ""]
    return car, "\n".join(lines) + "\n"


# ---- the comparison ----------------------------------------------------------------------------------------

def _permutation(system, car):
    names = list(system.dof_names)
    return np.array([names.index(n) for n in peer_order_names(car, WHEELS)])


def _clusters(freqs):
    """Index groups of modes whose neighbours are closer than CLUSTER_RTOL (relative)."""
    groups = [[0]]
    for i in range(1, len(freqs)):
        if freqs[i] - freqs[i - 1] < CLUSTER_RTOL * freqs[i]:
            groups[-1].append(i)
        else:
            groups.append([i])
    return groups


def _subspace_mac(a, b):
    """The smallest squared cosine of the principal angles between the column spaces of a and b (the MAC of
    single vectors)."""
    qa, _ = np.linalg.qr(a)
    qb, _ = np.linalg.qr(b)
    return float(np.min(np.linalg.svd(qa.T @ qb, compute_uv=False)) ** 2)


def assert_matches_peer(system, car):
    p = _permutation(system, car)
    M_ref, K_ref = peer_matrices(car)
    M = linear.mass_matrix(system)[np.ix_(p, p)]
    K = linear.stiffness_matrix(system)[np.ix_(p, p)]
    assert M.shape == K.shape == (13, 13)
    assert np.linalg.norm(M - M_ref) <= MATRIX_RTOL * np.linalg.norm(M_ref)
    assert np.linalg.norm(K - K_ref) <= MATRIX_RTOL * np.linalg.norm(K_ref)

    w2, vec = scipy.linalg.eigh(K_ref, M_ref)
    f_ref = np.sqrt(w2) / (2 * math.pi)
    sol = solve(system)
    f = sol.modes.frequencies_hz
    assert np.max(np.abs(f / f_ref - 1)) < FREQ_RTOL
    shapes = sol.modes.vectors[p, :]        # engsim's mode shapes in the peer's DOF order
    groups = _clusters(f_ref)
    for g in groups:
        assert _subspace_mac(shapes[:, g], vec[:, g]) >= MAC_MIN, (g, f_ref[g])
    return f_ref, groups


def test_the_example_solves_with_exactly_13_dof():
    system = read_input(EXAMPLE)
    assert system.n_dof == 13
    assert system.dof_names == (
        "engine.X", "engine.Y", "engine.Z", "engine.THETAX", "engine.THETAY", "engine.THETAZ",
        "body.Z", "body.THETAX", "body.THETAY", "wheel_fl.Z", "wheel_fr.Z", "wheel_rl.Z", "wheel_rr.Z")
    assert [p.name for p in system.points] == ["seat_rail", "steering_column"]
    assert len(solve(system).modes.omega2) == 13


def test_the_example_matches_the_peer_equations():
    f, groups = assert_matches_peer(read_input(EXAMPLE), example_car())
    # the bands the issue names: body modes near 1 to 2 Hz, wheel hop near 10 to 15 Hz (the closed form of a
    # wheel on its spring and tyre, the body held: sqrt((ks + kt) / mu) / (2 pi))
    assert 1.0 < f[0] and f[2] < 2.0
    hop = [math.sqrt((26000.0 + 200000.0) / 40.0) / (2 * math.pi), math.sqrt((22000.0 + 200000.0) / 35.0) / (2 * math.pi)]
    assert all(np.min(np.abs(f / h - 1)) < 0.01 for h in hop)
    assert any(len(g) == 2 for g in groups)  # the rear wheels' hop pair is compared as a subspace


@pytest.mark.parametrize("seed,n_mounts", [(1, 3), (2, 4), (3, 3), (4, 4), (5, 3), (6, 4)])
def test_generated_variants_match_the_peer_equations(seed, n_mounts):
    car, text = random_car(seed, n_mounts)
    system = parse_toml(text, path=f"random-{seed}.toml")
    assert system.n_dof == 13
    assert_matches_peer(system, car)


def test_a_changed_engine_mount_is_seen_by_the_comparison():
    """The comparison can fail: moving one engine mount by 1 mm in the reference breaks the K check."""
    car = example_car()
    car["mounts"][1]["position"] = [1.899, -0.213, 0.41]
    M_ref, K_ref = peer_matrices(car)
    system = read_input(EXAMPLE)
    p = _permutation(system, car)
    K = linear.stiffness_matrix(system)[np.ix_(p, p)]
    assert np.linalg.norm(K - K_ref) > 1e3 * MATRIX_RTOL * np.linalg.norm(K_ref)


# ---- the commands that write the model back: dofs, rotational keys and [[points]] -------------------------

#: A variant of the example with rotational rates on one engine mount (the keys the round trips must keep).
ROTATIONAL = "rotational_rates = [150.0, 250.0, 350.0]\nrotational_viscous = [0.5, 0.6, 0.7]\n" \
             "rotational_structural = [10.0, 20.0, 30.0]\n"


def _variant_text() -> str:
    text = EXAMPLE.read_text()
    i = text.index('name = "mount2"')
    j = text.index("structural = ", i)
    k = text.index("\n", j) + 1
    return text[:k] + ROTATIONAL + text[k:]


def _engsim(*argv, cwd):
    return subprocess.run([sys.executable, "-m", "engsim", *argv], capture_output=True, text=True, cwd=cwd,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg"})


def _model_keys(system):
    """What the written files must carry back: every body's dofs, every mount's rotational keys, the points."""
    return ([(b.name, b.dofs) for b in system.all_bodies],
            [(m.name, tuple(m.rotational_rates), tuple(m.rotational_viscous), tuple(m.rotational_structural))
             for m in system.mounts],
            [(p.name, p.body, tuple(p.position)) for p in system.points])


@pytest.fixture
def variant(tmp_path):
    path = tmp_path / "car.toml"
    path.write_text(_variant_text())
    return path


def test_convert_writes_dofs_rotational_keys_and_points_back(variant, tmp_path):
    out = _engsim("convert", str(variant), "-o", "back.toml", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    start, back = read_input(variant), read_input(tmp_path / "back.toml")
    assert _model_keys(back) == _model_keys(start)
    assert start.mounts[1].has_rotational and back.n_dof == 13
    # the same model: M and K exactly (the writer's numbers are the shortest round-trip decimals)
    assert np.array_equal(linear.stiffness_matrix(back), linear.stiffness_matrix(start))
    assert np.array_equal(linear.mass_matrix(back), linear.mass_matrix(start))


DESIGN = """
[[variables]]
name = "mount1.rates"
min = [156566.9, 31313.1, 31313.1]
max = [290767.1, 58152.9, 58152.9]

[[variables]]
name = "spring_fl.rates.compression"
min = 20000
max = 32000

[[constraints]]
quantity = "frequency_hz"
by = "mode"
min = [1.0, 1.2, 1.5, 4.0, 5.0, 8.0, 9.0, 11.0, 11.0, 11.0, 12.0, 12.0, 14.0]
max = [1.5, 1.6, 2.0, 6.0, 7.0, 10.0, 11.0, 13.0, 13.0, 13.5, 13.5, 13.5, 20.0]

[[constraints]]
quantity = "static_deflection"
max = [0.01, 0.01, 0.3, 0.01, 0.03, 0.01, 0.3, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05]

[objective]
maximize = "min_dominant_kinetic_energy_percent"
"""

#: The optimum's frequencies as the optimizer reports them against a fresh solve of the file it wrote: the
#: file holds the shortest decimals of the optimum's values (round-off of the last digit, ~1e-16 relative).
WRITTEN_RTOL = 1e-12


def test_optimize_writes_dofs_rotational_keys_and_points_back(variant, tmp_path):
    (tmp_path / "design.toml").write_text(DESIGN)
    out = _engsim("optimize", str(variant), "--design", "design.toml", "-o", "opt.toml", "--json", cwd=tmp_path)
    assert out.returncode in (0, 1), out.stderr
    assert "Traceback" not in out.stderr
    report = json.loads(out.stdout)
    opt = read_input(tmp_path / "opt.toml")
    assert _model_keys(opt) == _model_keys(read_input(variant))
    assert opt.mounts[0].rates != read_input(variant).mounts[0].rates  # the design moved
    f = solve(opt).modes.frequencies_hz
    reported = np.array(report["frequencies_hz"])
    assert np.max(np.abs(f / reported - 1)) < WRITTEN_RTOL


#: Noise-free frequencies of a planted truth (two rates, three frequencies: determined): the least-squares fit
#: converges to the truth, its last steps quadratic (measured 3e-14); 1e-9 leaves room for the termination.
RECOVERY_RTOL = 1e-9


def test_calibrate_recovers_planted_rates_and_writes_the_model_back(variant, tmp_path):
    truth_text = _variant_text().replace("rates = [26000.0, 0.0, 0.0]", "rates = [24000.0, 0.0, 0.0]", 2) \
        .replace("rates = [22000.0, 0.0, 0.0]", "rates = [25500.0, 0.0, 0.0]", 2)
    truth = parse_toml(truth_text, path="truth.toml")
    f = solve(truth).modes.frequencies_hz
    modes = "".join(f"[[modes]]\nfrequency_hz = {float(x)!r}\n\n" for x in f[:3])
    params = "".join(f'[[calibration.parameters]]\nname = "{n}"\nmin = 10000\nmax = 60000\n\n'
                     for n in ("spring_fl.rates.compression", "spring_rl.rates.compression"))
    links = "".join(f'[[calibration.parameters]]\nname = "{a}"\nsame_as = "{b}"\n\n'
                    for a, b in (("spring_fr.rates.compression", "spring_fl.rates.compression"),
                                 ("spring_rr.rates.compression", "spring_rl.rates.compression")))
    (tmp_path / "measured.toml").write_text(modes + params + links)
    out = _engsim("calibrate", str(variant), "--measured", "measured.toml", "-o", "cal.toml", "--json", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    cal = read_input(tmp_path / "cal.toml")
    assert _model_keys(cal) == _model_keys(read_input(variant))
    got = [m.rates[0] for m in cal.mounts if m.name.startswith("spring_")]
    np.testing.assert_allclose(got, [24000.0, 24000.0, 25500.0, 25500.0], rtol=RECOVERY_RTOL)


# ---- sensitivities of the reduced model against differences -----------------------------------------------

#: Fourth-order central differences with a step of 1e-3 of each value (1e-3 m for positions): truncation
#: ~h^4 f^(5) / 30 and round-off ~eps / h, both below 1e-9 of the derivative's column.
DIFFERENCE_RTOL = 1e-7

SENSITIVITY_PARAMETERS = ("mount1.rates.compression", "mount2.position.x", "mount3.angles_deg.y",
                          "mount2.rotational_rates.lateral", "body.mass", "body.inertia.yy", "body.cg.x",
                          "wheel_fl.mass", "spring_fl.rates.compression", "tyre_rr.rates.compression")


def test_sensitivities_of_the_reduced_model_match_differences(variant):
    """Frequencies (sums over the close wheel-hop pairs, whose split is not differentiable at a veering) and
    the static deflection (six per body, held entries 0) against differences of fresh solves."""
    from engsim.analysis import kernel
    from engsim.analysis.sensitivity import sensitivities
    from engsim.parameters import ParameterSet
    system = read_input(variant)
    ps = ParameterSet(system, list(SENSITIVITY_PARAMETERS))
    sens = sensitivities(system, ps)
    assert sens.dfrequency.shape == (13, len(ps)) and sens.dstatic.shape == (36, len(ps))
    held = np.setdiff1d(np.arange(36), system.free_index)
    assert np.all(sens.static[held] == 0.0) and np.all(sens.dstatic[held] == 0.0)
    pairs = [list(p) for p in sens.close_pairs]
    assert pairs == [[7, 8], [10, 11]]
    single = [i for i in range(13) if not any(i in p for p in pairs)]
    ratios = np.array(sens.mount_ratios)

    def quantities(v):
        sol = kernel.solve_batch(ps.to_arrays(v[None]), ratio=ratios)
        f = sol.frequencies_hz[0]
        return np.concatenate([f[single], [f[p].sum() for p in pairs], sol.static[0]])

    v0 = ps.as_vector()
    for j, name in enumerate(ps.names):
        h = 1e-3 if ".position." in name or ".cg." in name else 1e-3 * abs(v0[j])
        e = np.zeros_like(v0)
        e[j] = h
        fd = (8 * (quantities(v0 + e) - quantities(v0 - e)) - (quantities(v0 + 2 * e) - quantities(v0 - 2 * e))) \
            / (12 * h)
        ana = np.concatenate([sens.dfrequency[single, j], [sens.dfrequency[p, j].sum() for p in pairs],
                              sens.dstatic[:, j]])
        nf = len(single) + len(pairs)
        for part, sl in (("frequency", slice(0, nf)), ("static", slice(nf, None))):
            scale = np.max(np.abs(fd[sl]))
            if scale == 0.0:  # an inertia moves no static deflection
                assert np.max(np.abs(ana[sl])) == 0.0, (name, part)
                continue
            assert np.max(np.abs(ana[sl] - fd[sl])) <= DIFFERENCE_RTOL * scale, (name, part)


def test_default_sensitivity_parameters_leave_out_inertia_about_held_axes():
    from engsim.analysis.sensitivity import select_parameters
    names = select_parameters(read_input(EXAMPLE))
    assert not any(n.startswith("wheel_") and ".inertia." in n for n in names)
    assert [n for n in names if n.startswith("body.inertia.")] == ["body.inertia.xx", "body.inertia.yy",
                                                                   "body.inertia.xy"]
    assert "engine.inertia.yz" in names and "wheel_fl.mass" in names


# ---- frequency-dependent mounts on the reduced model ------------------------------------------------------

HYDRO = """[mounts.dynamic.compression]
model = "hydraulic"
k_r = 180000.0
c_r = 100.0
m_f = 60.0
c_f = 3000.0
k_f = 250000.0
"""

#: Two direct complex solves of the same equations, one with the held DOF deleted by engsim, one with them
#: deleted here from the full six-per-body matrices: round-off of 13 x 13 complex solves (cond ~1e4).
REDUCED_RTOL = 1e-11


def _hydro_text(full: bool) -> str:
    text = EXAMPLE.read_text()
    for name in ("mount1", "mount3"):
        i = text.index(f'name = "{name}"')
        j = text.index("structural = ", i)
        k = text.index("\n", j) + 1
        text = text[:k] + HYDRO + text[k:]
    text = text.replace("viscous = [45.0, 100.0, 150.0]       # N*s/m (INPUT.2)", "viscous = [0.0, 100.0, 150.0]", 1)
    text = text.replace("structural = [26000.0, 25000.0, 27000.0]  # N/m (INPUT.2)", "structural = [0.0, 25000.0, 27000.0]", 1)
    i = text.index('name = "mount3"')
    text = text[:i] + text[i:].replace("viscous = [45.0, 100.0, 150.0]", "viscous = [0.0, 100.0, 150.0]", 1) \
        .replace("structural = [26000.0, 25000.0, 27000.0]", "structural = [0.0, 25000.0, 27000.0]", 1)
    if full:  # every body with six DOF (the wheels get an inertia: their rotations are deleted below anyway)
        text = text.replace('dofs = ["Z", "THETAX", "THETAY"]', "").replace('dofs = ["Z"]', "inertia = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]")
    return text


def test_frequency_dependent_mounts_on_held_dofs_are_the_full_model_with_those_dofs_deleted():
    from engsim.analysis import dynamic_stiffness, frf
    reduced = parse_toml(_hydro_text(False), path="hydro.toml")
    full = parse_toml(_hydro_text(True), path="hydro-full.toml")
    assert reduced.has_dynamic and reduced.n_dof == 13 and full.n_dof == 36
    freqs = np.array([1.2, 7.5, 9.0, 12.0, 37.5])
    # the reference: the full model's K*(w) - w^2 M and load, the held rows and columns deleted by hand
    keep = [6 * b + i for b, dofs in enumerate([range(6), (2, 3, 4)] + [(2,)] * 4) for i in dofs]
    z_full = (dynamic_stiffness.dynamic_stiffness_matrices(full, freqs)
              - (2 * np.pi * freqs)[:, None, None] ** 2 * linear.mass_matrix(full)[None])
    torque = frf.parse_excitation("torque:crank", full)
    x_ref = np.linalg.solve(z_full[:, keep][:, :, keep], np.broadcast_to(torque.on(full)[keep], (len(freqs), 13))[..., None])[..., 0]
    r = frf.frequency_response(reduced, frf.parse_excitation("torque:crank", reduced), freqs)
    x = r.cg[:, keep]
    assert np.max(np.abs(x - x_ref)) <= REDUCED_RTOL * np.max(np.abs(x_ref))
    # and the road: the base input's load from the full model's two-ports, deleted the same way
    load_full, _ = dynamic_stiffness.base_motion_terms(full, _base_at(full, "tyre_fl"), freqs)
    x_ref = np.linalg.solve(z_full[:, keep][:, :, keep], load_full[:, keep][..., None])[..., 0]
    x = frf.frequency_response(reduced, frf.BaseInput("tyre_fl"), freqs).cg[:, keep]
    assert np.max(np.abs(x - x_ref)) <= REDUCED_RTOL * np.max(np.abs(x_ref))


def _base_at(system, mount):
    """(nf, m, 3): a unit motion of ``mount``'s base along its compression axis, the other bases still."""
    b = np.zeros((5, len(system.mounts), 3), complex)
    i = [m.name for m in system.mounts].index(mount)
    b[:, i] = system.mounts[i].rotation[:, 0]
    return b


# ---- the seat-acceleration plot ---------------------------------------------------------------------------

def test_point_acceleration_plot_is_written_and_refuses_an_unknown_point(tmp_path):
    from engsim.analysis import frf
    from engsim.errors import OptionError
    from engsim.report.plots import plot_point_acceleration
    car = read_input(EXAMPLE)
    freqs = np.linspace(1.0, 20.0, 40)
    runs = [("idle torque", frf.frequency_response(car, frf.parse_excitation("torque:crank", car), freqs,
                                                   points=frf.with_named_points(car))),
            ("road", frf.frequency_response(car, [frf.BaseInput("tyre_fl"), frf.BaseInput("tyre_fr")], freqs,
                                            points=frf.with_named_points(car)))]
    out = plot_point_acceleration(runs, "seat_rail", solve(car).modes.frequencies_hz, tmp_path / "seat.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(OptionError, match="no point 'dashboard'"):
        plot_point_acceleration(runs, "dashboard", [], tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()


#: A 13 x 13 solve against the kernel's own (cond ~1e4): round-off.
STATIC_RTOL = 1e-11


def test_static_deflection_divides_the_rotational_rates_too():
    """The static rates are rates / ratio, the rotational ones included (as for bodies with six DOF): the
    variant's weight on K / 2 (every mount's ratio 2), K written here from engsim's dynamic K."""
    text = _variant_text().replace("static_ratio = 1.0", "").replace("gravity = 9.8 ", "static_ratio = 2.0\ngravity = 9.8 ")
    system = parse_toml(text, path="ratio2.toml")
    assert all(r == 2.0 for r in system.static_ratios()) and system.mounts[1].has_rotational
    k = linear.stiffness_matrix(system)
    weight = np.zeros(36)
    weight[2::6] = -np.array([b.mass for b in system.all_bodies]) * system.gravity
    x_ref = np.zeros(36)
    x_ref[system.free_index] = np.linalg.solve(k / 2.0, weight[system.free_index])
    x = solve(system).static.x
    assert np.max(np.abs(x - x_ref)) <= STATIC_RTOL * np.max(np.abs(x_ref))


def test_calibrate_with_measured_shapes_on_the_body(variant, tmp_path):
    """Shapes measured at four points of the body (which has Z, THETAX, THETAY only) pair by MAC and fit: the
    point motion of a mode, written here, is (theta_y dz, -theta_x dz, z + theta_x dy - theta_y dx)."""
    truth_text = _variant_text().replace("rates = [26000.0, 0.0, 0.0]", "rates = [24000.0, 0.0, 0.0]", 2)
    truth = parse_toml(truth_text, path="truth.toml")
    sol = solve(truth)
    names = list(truth.dof_names)
    iz, ix, iy = (names.index(f"body.{d}") for d in ("Z", "THETAX", "THETAY"))
    cg = np.array(next(b.cg for b in truth.all_bodies if b.name == "body"))
    pts = np.array([[2.6, -0.37, 0.3], [2.05, -0.37, 0.95], [1.6, 0.6, 0.5], [3.9, -0.6, 0.5]])
    lines = []
    for k in range(3):
        z, tx, ty = sol.modes.vectors[[iz, ix, iy], k]
        d = pts - cg
        u = np.stack([ty * d[:, 2], -tx * d[:, 2], z + tx * d[:, 1] - ty * d[:, 0]], axis=1)
        rows = "[" + ", ".join("[" + ", ".join(repr(float(c)) for c in r) + "]" for r in u) + "]"
        lines.append(f"[[modes]]\nfrequency_hz = {float(sol.modes.frequencies_hz[k])!r}\n"
                     f'shape = {{ points = "body_points", values = {rows} }}\n')
    pts_text = "[" + ", ".join("[" + ", ".join(repr(float(c)) for c in r) + "]" for r in pts) + "]"
    text = ("\n".join(lines) + f"\n[points]\nbody_points = {pts_text}\n\n[point_bodies]\nbody_points = \"body\"\n\n"
            '[[calibration.parameters]]\nname = "spring_fl.rates.compression"\nmin = 10000\nmax = 60000\n\n'
            '[[calibration.parameters]]\nname = "spring_fr.rates.compression"\nsame_as = "spring_fl.rates.compression"\n')
    (tmp_path / "measured.toml").write_text(text)
    out = _engsim("calibrate", str(variant), "--measured", "measured.toml", "-o", "cal.toml", "--json", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["paired_by"] == ["mac"] * 3
    assert all(m > 1 - 1e-12 for m in report["mac"])
    cal = read_input(tmp_path / "cal.toml")
    np.testing.assert_allclose([m.rates[0] for m in cal.mounts if m.name in ("spring_fl", "spring_fr")],
                               [24000.0, 24000.0], rtol=RECOVERY_RTOL)


def test_report_labels_the_free_dof(tmp_path):
    """The HTML report of the example (no picture: the MuJoCo model is not needed): the matrices, the mode
    shapes and the kinetic-energy table are labelled by the 13 free DOF (every cell under its DOF)."""
    import re
    out = _engsim("report", "--example", "v6-diesel-vehicle", "-o", "car.html", "--no-picture", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    page = (tmp_path / "car.html").read_text()
    names = list(read_input(EXAMPLE).dof_names)
    for tid in ("mass-matrix", "stiffness-matrix", "ke"):  # DOF columns
        head = re.search(rf'<table id="{tid}"[^>]*>(?:<caption>.*?</caption>)?\s*<thead>(.*?)</thead>', page, re.S)
        assert head, tid
        cols = re.findall(r"<th>([^<]*)</th>", head.group(1))
        assert [c.replace(" (%)", "") for c in cols if c and c != "mode"] == names, tid
    for tid in ("mass-matrix", "mode-shapes"):  # DOF rows
        rows = re.search(rf'<table id="{tid}"[^>]*>.*?<tbody>(.*?)</tbody>', page, re.S).group(1)
        assert re.findall(r"<tr><td class=t>([^<]*)</td>", rows) == names, tid


def test_frf_plots_draw_the_points_acceleration(tmp_path):
    out = _engsim("frf", "--example", "v6-diesel-vehicle", "--excite", "base:tyre_fl", "--n", "30", "--plots", "p",
                  cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    for name in ("points.png", "points.svg", "kinetic-energy.png", "kinetic-energy-bodies.png"):
        assert (tmp_path / "p" / name).stat().st_size > 0, name
    assert "points.png" in (out.stdout + out.stderr)  # named with the files written


# ---- pictures and videos ------------------------------------------------------------------------------------

def test_the_drawn_model_gives_every_body_six_dof_and_the_poses_hold_the_held_ones():
    """The render model: every body free-jointed (an isotropic inertia where some DOF are held: poses are
    prescribed, the inertia never acts), the masses, C.G.s and mounts unchanged; a mode's pose on the 6n
    coordinates with the held DOF exactly 0."""
    from engsim.render import video
    car = read_input(EXAMPLE)
    shown = video.display_system(car)
    assert not shown.is_reduced and shown.n_dof == 36
    assert [(b.name, b.mass, b.cg) for b in shown.all_bodies] == [(b.name, b.mass, b.cg) for b in car.all_bodies]
    assert shown.mounts == car.mounts and shown.body == car.body  # the engine has six DOF: unchanged
    for b in shown.all_bodies[1:]:
        assert np.all(np.linalg.eigvalsh(np.asarray(b.inertia)) > 0)
    sol = solve(car)
    held = np.setdiff1d(np.arange(36), car.free_index)
    for mode in (1, 8, 13):
        pose = video._shape(car, sol, mode)
        assert pose.shape == (36,) and np.all(pose[held] == 0.0)
        np.testing.assert_array_equal(pose[car.free_index], sol.shapes("largest")[:, mode - 1])
    v6 = read_input(example_path("v6-diesel"))
    assert video.display_system(v6) is v6


def test_picture_of_a_wheel_hop_mode_and_no_simulated_overlay(tmp_path):
    out = _engsim("picture", "--example", "v6-diesel-vehicle", "--mode", "8", "--width", "320", "--height", "240",
                  "-o", "hop.png", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "hop.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    out = _engsim("animate", "--example", "v6-diesel-vehicle", "--mode", "1", "--simulated", "-o", "m1.mp4",
                  cwd=tmp_path)
    assert out.returncode == 2 and "fewer than six DOF" in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and not (tmp_path / "m1.mp4").exists()


def test_the_torque_roll_axis_objective_needs_an_engine_with_six_dof(tmp_path):
    (tmp_path / "design.toml").write_text(
        '[[variables]]\nname = "fl.rates"\nmin = [1000, 1000, 1000]\nmax = [50000, 50000, 50000]\n\n'
        '[[constraints]]\nquantity = "frequency_gap_hz"\nmin = 0.1\n\n'
        '[objective]\nminimize = "torque_roll_axis_misalignment_deg"\n')
    out = _engsim("optimize", str(ROOT / "tests" / "data" / "reduced_block.toml"), "--design", "design.toml",
                  "-o", "x.toml", cwd=tmp_path)
    assert out.returncode == 2 and "needs an engine with six DOF" in out.stderr
    assert "design.toml:" in out.stderr and len(out.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.toml").exists()


def test_report_of_an_engine_with_fewer_than_six_dof_says_why_it_has_no_axes(tmp_path):
    out = _engsim("report", str(ROOT / "tests" / "data" / "reduced_block.toml"), "-o", "block.html", "--no-picture",
                  cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    page = (tmp_path / "block.html").read_text()
    assert "not six: no torque roll axis, eTRA or elastic axes." in page
    assert 'id="axes-table"' not in page

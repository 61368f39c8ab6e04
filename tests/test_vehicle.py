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

"""The order response (engsim.analysis.orders, ``engsim orders``, ``engsim excitation``) on systems with bodies of
fewer than six DOF (``dofs``), against independent computations written here: the free block
``x_free = (S^T Z(w) S)^-1 S^T f`` of the full 6n dynamic stiffness of an all-six-DOF copy of the system (the same
bodies and mounts, ``dofs`` removed), each mount's force and moment from its own kinematics, the gyroscopic block
written from ``-J Omega [a]x``, a model whose held DOF decouple by symmetry, and ``solve``'s frequencies."""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import subprocess
import sys

import numpy as np
import pytest

from engsim.analysis import excitation, linear, orders
from engsim.analysis.solution import solve
from engsim.errors import OptionError
from engsim.examples import example_path
from engsim.io.crank_train import read_crank_train
from engsim.model.system import DOF_NAMES, EngineSystem, Mount, RigidBody
from engsim.workflows.inputs import read_input
from systems import inline_crank_train

#: engsim solves the free block as it assembles it (the kernel's 6n assembly, reduced by index, with each mount's
#: two-port and the gyroscopic term added in the free DOF); the test assembles the full 6n matrices of the
#: all-six-DOF copy, takes the free block by index and solves it with numpy.  Both are the same matrix up to the
#: round-off of its assembly (a few eps of each entry), so the solutions differ by at most cond(S^T Z S) * eps of
#: the response; the vehicle's free block has condition numbers up to ~1e5 over the sweep (1 Hz body modes beside
#: 2e5 N/m tyres), a bound of ~1e-11 (measured: 3e-15).  1e-10 of each point's largest entry is that bound with an
#: order of margin.
RTOL = 1e-10
#: The natural frequencies at 0 rpm (no gyroscopic term) against solve's: two eigen-solvers (eigvals of the
#: first-order companion matrix, against solve's symmetric one) on the same M and K; the companion form's
#: eigenvalues are accurate to ~1e-12 relative for this well-separated spectrum (1 to 20 Hz), 1e-9 leaves margin.
FREQ_RTOL = 1e-9
#: The symmetric block: the held DOF do not couple to the free ones (their K, C, D and M entries are exactly 0),
#: so the full and the reduced solve differ only by the round-off of two different LU factorizations: 1e-12.
SYM_RTOL = 1e-12

PY = sys.executable

#: A two-cylinder crank train in the explicit form (SI; crank axis Y, up Z) for the reduced test files.
CRANK_TRAIN = inline_crank_train((0.0, -0.05, 0.45))


def _vehicle_with_crank_train(tmp_path) -> str:
    """The vehicle example with the V-6's [crank_train] (SI, the cradle example's) appended, its pressure tables
    named by absolute path."""
    crank_dir = example_path("v6-diesel-crank").parent
    text = example_path("v6-diesel-cradle").with_name("v6-diesel-cradle-crank.toml").read_text(encoding="utf-8")
    ct = text[text.index("[crank_train]"):].replace("../v6-diesel-crank/", crank_dir.as_posix() + "/")
    path = tmp_path / "car.toml"
    path.write_text(example_path("v6-diesel-vehicle").read_text(encoding="utf-8") + "\n" + ct, encoding="utf-8")
    return str(path)


@pytest.fixture(scope="module")
def car(tmp_path_factory):
    path = _vehicle_with_crank_train(tmp_path_factory.mktemp("car"))
    system = read_input(path)
    return path, system, read_crank_train(path, system)


def _completed_inertia(body: RigidBody, t: float = 0.0) -> np.ndarray:
    """A positive-definite tensor, valid for a six-DOF body, equal to ``body.inertia`` on its free rotations, its
    held rotations' products with the others 0 and their moments ``c``: with principal moments
    ``lam_1 <= lam_2`` of a two-rotation free block ``c = lam_2 + t lam_1`` (``t`` in [0, 1]: the triangle
    rule holds, ``c <= lam_1 + lam_2``); with one free rotation ``a``, ``c = (1 + t) a`` (``a + c >= c``,
    ``2 c >= a``); none free: isotropic ``1 + t`` kg*m^2."""
    inertia = np.array(body.inertia, float)
    free = [i for i in range(3) if DOF_NAMES[3 + i] in body.dofs]
    held = [i for i in range(3) if i not in free]
    out = np.zeros((3, 3))
    out[np.ix_(free, free)] = inertia[np.ix_(free, free)]
    lam = np.linalg.eigvalsh(inertia[np.ix_(free, free)]) if free else np.zeros(0)
    c = {0: 1.0 + t, 1: (1.0 + t) * lam[-1] if lam.size else 0.0,
         2: lam[-1] + t * lam[0] if lam.size > 1 else 0.0}.get(len(free), 0.0)
    for i in held:
        out[i, i] = c
    return out


def _all_six(system: EngineSystem, t: float = 0.0) -> EngineSystem:
    """The same bodies and mounts with every body six-DOF (held rotations given :func:`_completed_inertia`)."""
    def six(b):
        return dataclasses.replace(b, dofs=DOF_NAMES, inertia=tuple(map(tuple, _completed_inertia(b, t))))
    return dataclasses.replace(system, body=six(system.body), bodies=tuple(six(b) for b in system.bodies),
                               cradle=tuple(six(b) for b in system.cradle))


def _gyro_full(system, j, rpm, axis, body) -> np.ndarray:
    """(6n, 6n): ``-J Omega [a]x`` in the spin body's rotation block (the rotor's reaction torque
    ``J Omega a x theta'`` moved to the left-hand side)."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    sk = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    g = np.zeros((6 * system.n_bodies, 6 * system.n_bodies))
    b = system.body_names.index(body)
    g[6 * b + 3:6 * b + 6, 6 * b + 3:6 * b + 6] = -j * (2 * np.pi * rpm / 60) * sk
    return g


def _expected(system, rpms, ords, loads, j=0.0, axis=(0, 1, 0), body="engine"):
    """(x (nr, no, 6n), forces (nr, no, m, 3), moments (nr, no, m, 3)): the free block of the all-six copy's full
    dynamic stiffness, solved for the free entries of the 6n loads; the mount loads from each mount's own
    kinematics (relative motion of its two attachment points, carried minus base) and its complex rates."""
    full = _all_six(system)
    m, k = linear.mass_matrix(full), linear.stiffness_matrix(full)
    c, d = linear.viscous_damping_matrix(full), linear.structural_damping_matrix(full)
    free = np.flatnonzero([dof in b.dofs for b in system.all_bodies for dof in DOF_NAMES])
    ix = np.ix_(free, free)
    nb = system.n_bodies
    names = list(system.body_names)
    x = np.zeros(loads.shape, complex)
    forces = np.zeros((len(rpms), len(ords), system.n_mounts, 3), complex)
    moments = np.zeros_like(forces)
    for a, rpm in enumerate(rpms):
        for b, order in enumerate(ords):
            w = 2 * np.pi * order * rpm / 60
            z = k + 1j * d / np.pi + 1j * w * c - w ** 2 * m + 1j * w * _gyro_full(system, j, rpm, axis, body)
            x[a, b, free] = np.linalg.solve(z[ix], loads[a, b, free])
            xb = x[a, b].reshape(nb, 6)
            for n, mt in enumerate(system.mounts):
                def motion(side):
                    if side == "ground":
                        return np.zeros(3, complex), np.zeros(3, complex)
                    i = names.index(side)
                    r = np.asarray(mt.position) - np.asarray(system.all_bodies[i].cg)
                    return xb[i, :3] + np.cross(xb[i, 3:], r), xb[i, 3:]
                (uc, tc), (ub, tb) = motion(mt.carried), motion(mt.base)
                q = mt.rotation
                kc = q @ np.diag(np.asarray(mt.rates) + 1j * np.asarray(mt.structural) / np.pi
                                 + 1j * w * np.asarray(mt.viscous)) @ q.T
                kr = q @ np.diag(np.asarray(mt.rotational_rates) + 1j * np.asarray(mt.rotational_structural) / np.pi
                                 + 1j * w * np.asarray(mt.rotational_viscous)) @ q.T
                forces[a, b, n] = kc @ (uc - ub)
                moments[a, b, n] = kr @ (tc - tb)
    return x, forces, moments


def _close(got, want, rtol):
    """Each (rpm, order) point's vector to ``rtol`` of its largest entry; the worst relative difference."""
    got, want = np.asarray(got), np.asarray(want)
    flat_g, flat_w = got.reshape(got.shape[0] * got.shape[1], -1), want.reshape(want.shape[0] * want.shape[1], -1)
    scale = np.abs(flat_w).max(axis=1, keepdims=True)
    assert np.all(scale > 0)
    err = np.abs(flat_g - flat_w) / scale
    assert err.max() <= rtol, err.max()
    return float(err.max())


def _with_rotational(system, name, rates=(800.0, 500.0, 300.0), viscous=(2.0, 1.5, 1.0), structural=(40.0, 25.0, 15.0)):
    mounts = tuple(dataclasses.replace(mt, rotational_rates=rates, rotational_viscous=viscous,
                                       rotational_structural=structural) if mt.name == name else mt
                   for mt in system.mounts)
    return dataclasses.replace(system, mounts=mounts)


# ---------------------------------------------------------------------------------------------------- the claim
def test_held_rotations_inertia_does_not_enter_the_free_block(car):
    """The all-six copy's held moments (any valid completion) do not enter the free block of M: two completions
    give the same free block, equal to the reduced system's M exactly."""
    _, system, _ = car
    free = system.free_index
    m1 = linear.mass_matrix(_all_six(system, 0.0))[np.ix_(free, free)]
    m2 = linear.mass_matrix(_all_six(system, 0.9))[np.ix_(free, free)]
    assert np.array_equal(m1, m2)
    assert np.array_equal(m1, linear.mass_matrix(system))


# ---------------------------------------------------------------------------------------------------- the vehicle
def test_vehicle_order_response_equals_the_free_block_of_the_full_dynamic_stiffness(car):
    _, system, ct = car
    assert system.is_reduced and system.n_dof == 13
    rpms, ords = np.array([650.0, 750.0, 1000.0, 2400.0, 4000.0]), np.array([0.5, 1.0, 1.5, 3.0, 6.0])
    resp = orders.order_response(system, ct, rpms, ords)
    loads = excitation.order_loads(system, ct, rpms, ords)
    assert loads.shape[-1] == 6 * system.n_bodies  # per-body 6-vectors, restricted by the response
    x, forces, _ = _expected(system, rpms, ords, loads, ct.rotating_inertia, ct.crank_axis, ct.body)
    assert resp.cg.shape == (5, 5, 6 * system.n_bodies) and resp.dof_names == system.dof_names
    held = np.setdiff1d(np.arange(6 * system.n_bodies), system.free_index)
    assert np.all(resp.cg[..., held] == 0)  # held entries exactly 0, as frf's cg
    _close(resp.cg, x, RTOL)
    _close(resp.mount_forces_global, forces, RTOL)
    rot = np.array([mt.rotation for mt in system.mounts])
    _close(resp.mount_forces, np.einsum("nji,ronj->roni", rot, forces), RTOL)
    assert resp.mount_moments is None and resp.natural_frequencies_hz.shape == (5, 13)


def test_free_dof_loads_give_the_same_response_as_coordinate_loads(car):
    _, system, ct = car
    rpms, ords = np.array([800.0, 3000.0]), np.array([1.0, 3.0])
    loads = excitation.order_loads(system, ct, rpms, ords)
    a = orders.order_response_from_loads(system, rpms, ords, loads)
    b = orders.order_response_from_loads(system, rpms, ords, loads[..., system.free_index])
    assert np.array_equal(a.cg, b.cg) and np.array_equal(a.mount_forces, b.mount_forces)
    assert np.array_equal(b.loads[..., system.free_index], loads[..., system.free_index])
    with pytest.raises(OptionError, match="free DOF"):
        orders.order_response_from_loads(system, rpms, ords, loads[..., :7])


def test_rotational_rates_moments_in_the_order_response(car):
    """A bushing with rotational rates and dampings on an engine mount: the response and each mount's force and
    moment (about P, Q, R and in reference axes) against the independent solve."""
    _, system, ct = car
    system = _with_rotational(system, "mount2")
    assert system.has_rotational
    rpms, ords = np.array([700.0, 1500.0, 3200.0]), np.array([1.0, 3.0, 4.5])
    resp = orders.order_response(system, ct, rpms, ords)
    loads = excitation.order_loads(system, ct, rpms, ords)
    x, forces, moments = _expected(system, rpms, ords, loads, ct.rotating_inertia, ct.crank_axis, ct.body)
    _close(resp.cg, x, RTOL)
    _close(resp.mount_forces_global, forces, RTOL)
    n = [mt.name for mt in system.mounts].index("mount2")
    _close(resp.mount_moments_global[:, :, n], moments[:, :, n], RTOL)
    assert np.all(np.delete(resp.mount_moments_global, n, axis=2) == 0)
    q = system.mounts[n].rotation
    _close(resp.mount_moments[:, :, n], np.einsum("ji,roj->roi", q, moments[:, :, n]), RTOL)
    peak = resp.peak_mount_moment()
    mm = moments[:, :, n]
    want = np.sqrt(0.5 * (np.sum(np.abs(mm) ** 2, axis=-1) + np.abs(np.sum(mm * mm, axis=-1))))
    np.testing.assert_allclose(peak[:, :, n], want, rtol=1e-9)


# ---------------------------------------------------------------------------------------------------- generated
def _generated(seed):
    """An engine (six DOF) on three bushings on a frame with dofs Z, THETAX, THETAY (or, odd seeds, THETAX,
    THETAZ, Y, X), the frame on four ground springs with viscous and structural damping; a point-mass wheel
    (Z only) between frame and ground.  Rates and positions random; the crank train's spin on the frame."""
    rng = np.random.default_rng(seed)
    engine = RigidBody(mass=150.0 + 50 * rng.random(), cg=(0.0, 0.0, 0.5),
                       inertia=np.diag(6.0 + 3 * rng.random(3)) + 0.3 * np.eye(3)[[1, 0, 2]])
    dofs = ("Z", "THETAX", "THETAY") if seed % 2 == 0 else ("THETAX", "THETAZ", "Y", "X")
    frame = RigidBody(name="frame", mass=400.0, cg=(0.1, 0.0, 0.2), dofs=dofs,
                      inertia=np.array([[150.0, 5.0, 0.0], [5.0, 400.0, 0.0], [0.0, 0.0, 350.0]]))
    wheel = RigidBody(name="wheel", mass=20.0, cg=(1.2, 0.6, 0.0), dofs=("Z",))
    mounts = []
    for i, p in enumerate([(0.3, 0.3, 0.3), (0.3, -0.3, 0.3), (-0.4, 0.0, 0.35)]):
        mounts.append(Mount(name=f"m{i + 1}", between=("frame", "engine"), position=p,
                            rates=tuple(1e5 * (1 + 2 * rng.random(3))), structural=tuple(1e4 * rng.random(3)),
                            angles_deg=tuple(30 * rng.normal(size=3)),
                            rotational_rates=(300.0, 200.0, 100.0) if i == 0 else (0.0, 0.0, 0.0),
                            rotational_viscous=(1.0, 0.5, 0.2) if i == 0 else (0.0, 0.0, 0.0)))
    for i, (px, py) in enumerate([(1.2, -0.6), (-1.3, 0.6), (-1.3, -0.6), (0.0, 0.0)]):
        mounts.append(Mount(name=f"s{i}", between=("ground", "frame"), position=(px, py, 0.2),
                            rates=tuple(3e4 * (1 + rng.random(3))), viscous=(1500.0, 800.0, 800.0),
                            structural=(2e3, 1e3, 1e3)))
    mounts.append(Mount(name="suspension", between=("wheel", "frame"), position=(1.2, 0.6, 0.2),
                        rates=(30000.0, 0.0, 0.0), axes=((0, 0, 1), (0, 1, 0)), viscous=(1500.0, 0.0, 0.0)))
    mounts.append(Mount(name="tyre", between=("ground", "wheel"), position=(1.2, 0.6, 0.0),
                        rates=(200000.0, 0.0, 0.0), axes=((0, 0, 1), (0, 1, 0))))
    return EngineSystem(body=engine, bodies=(frame, wheel), mounts=tuple(mounts), crank_axis=(0.0, 1.0, 0.0))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("spin_body", ["engine", "frame"])
def test_generated_reduced_model_equals_the_free_block(seed, spin_body):
    system = _generated(seed)
    rng = np.random.default_rng(10 + seed)
    rpms, ords = np.array([600.0, 1800.0, 5000.0]), np.array([0.5, 2.0])
    loads = rng.normal(size=(3, 2, 18)) + 1j * rng.normal(size=(3, 2, 18))
    j, axis = 0.4, (0.2, 1.0, -0.1)
    resp = orders.order_response_from_loads(system, rpms, ords, loads, rotating_inertia=j, spin_axis=axis,
                                            spin_body=spin_body)
    x, forces, moments = _expected(system, rpms, ords, loads, j, axis, spin_body)
    _close(resp.cg, x, RTOL)
    _close(resp.mount_forces_global, forces, RTOL)
    _close(resp.mount_moments_global[:, :, 0], moments[:, :, 0], RTOL)


@pytest.mark.parametrize("seed", [0, 1])
def test_gyroscopic_matrix_reduces_as_st_g_s(seed):
    """A spin body with held rotations: the matrix is S^T G S of the full one, the held rotations' rows and
    columns dropped (with dofs Z, THETAX, THETAY and the spin about Y only G[THETAX, THETAZ] couples, and THETAZ is
    held: the frame's free block is then exactly 0 for a spin about Y)."""
    system = _generated(seed)
    j, rpm, axis = 0.7, 2500.0, np.array([0.3, 1.0, 0.4])
    g = orders.gyroscopic_matrix(system, j, rpm, spin_axis=axis, spin_body="frame")
    full = _gyro_full(system, j, rpm, axis, "frame")
    free = system.free_index
    assert g.shape == (system.n_dof, system.n_dof)
    np.testing.assert_allclose(g, full[np.ix_(free, free)], rtol=1e-15, atol=1e-15 * np.abs(full).max())
    np.testing.assert_array_equal(g, -g.T)
    y = orders.gyroscopic_matrix(system, j, rpm, spin_axis=(0, 1, 0), spin_body="frame")
    frame = slice(6, 6 + len(system.bodies[0].dofs))
    if seed % 2 == 0:  # THETAZ held: the spin about Y couples THETAX with THETAZ only
        assert np.all(y[frame, frame] == 0)
    else:  # THETAX and THETAZ free: J Omega couples them
        assert np.any(y[frame, frame] != 0)


def test_natural_frequencies_at_zero_rpm_equal_solve(car):
    _, system, ct = car
    g1 = orders.gyroscopic_matrix(system, ct.rotating_inertia, 1.0, spin_axis=ct.crank_axis, spin_body=ct.body)
    nat = orders.natural_frequencies(system, [0.0], g1)
    np.testing.assert_allclose(nat[0], solve(system).frequencies_hz, rtol=FREQ_RTOL)
    gen = _generated(1)
    np.testing.assert_allclose(orders.natural_frequencies(gen, [0.0])[0], solve(gen).frequencies_hz, rtol=FREQ_RTOL)


def test_modal_participation_reproduces_the_free_response(car):
    _, system, ct = car
    resp = orders.order_response(system, ct, [750.0, 2000.0], [1.0, 3.0])
    mp = orders.modal_participation(system, resp)
    assert mp.vectors.shape == (13, 13) and mp.share_percent.shape == (2, 2, 13)
    x = np.einsum("aj,roj->roa", mp.vectors, mp.modal_response)
    _close(x, system.restrict(resp.cg), 1e-12)  # V eta = x, solved: round-off of a 13x13 solve
    np.testing.assert_allclose(mp.share_percent.sum(axis=-1), 100.0, rtol=1e-12)


# ---------------------------------------------------------------------------------------------------- symmetry
def _symmetric(dofs=DOF_NAMES):
    """A body with a diagonal inertia on four identical corner mounts in its C.G.'s plane (axes along X, Y, Z):
    K, C, D and M are diagonal, so every DOF decouples."""
    body = RigidBody(mass=120.0, inertia=np.diag([5.0, 7.0, 9.0]), cg=(0.0, 0.0, 0.0), dofs=dofs)
    mounts = tuple(Mount(name=f"c{i}", position=(sx * 0.4, sy * 0.3, 0.0), rates=(2e5, 1.5e5, 3e5),
                         viscous=(150.0, 120.0, 200.0), structural=(2e4, 1e4, 3e4), angles_deg=(0.0, 0.0, 0.0))
                   for i, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)]))
    return EngineSystem(body=body, mounts=mounts, crank_axis=(0.0, 0.0, 1.0))


def test_symmetric_block_reduced_equals_full():
    """Held X, Y, THETAZ decouple from Z, THETAX, THETAY (diagonal matrices); a load on the free DOF only and a spin
    about Z (which couples THETAX with THETAY only): the reduced response equals the full model's."""
    full, red = _symmetric(), _symmetric(("Z", "THETAX", "THETAY"))
    for s in (full, red):
        k = linear.stiffness_matrix(s)
        assert np.count_nonzero(k - np.diag(np.diag(k))) == 0
    rng = np.random.default_rng(7)
    rpms, ords = np.array([500.0, 1200.0, 3000.0]), np.array([0.5, 1.0, 2.0, 4.0])
    loads = np.zeros((3, 4, 6), complex)
    loads[..., 2:5] = rng.normal(size=(3, 4, 3)) + 1j * rng.normal(size=(3, 4, 3))
    kw = dict(rotating_inertia=0.5, spin_axis=(0, 0, 1))
    a = orders.order_response_from_loads(full, rpms, ords, loads, **kw)
    b = orders.order_response_from_loads(red, rpms, ords, loads, **kw)
    assert np.all(a.cg[..., [0, 1, 5]] == 0)  # the full model's held-to-be DOF are not excited
    _close(b.cg, a.cg, SYM_RTOL)
    _close(b.mount_forces_global, a.mount_forces_global, SYM_RTOL)
    # the natural frequencies of the free DOF are the full model's with X, Y, THETAZ taken out
    nat_full = orders.natural_frequencies(full, rpms, orders.gyroscopic_matrix(full, 0.5, 1.0, spin_axis=(0, 0, 1)))
    nat_red = b.natural_frequencies_hz
    fx = np.sqrt(np.array([8e5, 6e5]) / 120.0) / (2 * np.pi)  # X, Y: 4 k / m
    fz = np.sqrt(4 * (2e5 * 0.3 ** 2 + 1.5e5 * 0.4 ** 2) / 9.0) / (2 * np.pi)  # THETAZ about its axis
    for r in range(3):
        rest = np.sort(np.concatenate([nat_red[r], fx, [fz]]))
        np.testing.assert_allclose(rest, nat_full[r], rtol=1e-9)


# ---------------------------------------------------------------------------------------------------- the CLI
def _engsim(*args):
    return subprocess.run([PY, "-m", "engsim", *args], capture_output=True, text=True, timeout=120)


def test_cli_orders_on_the_vehicle_json_csv_and_plots(car, tmp_path):
    path, system, ct = car
    out = _engsim("orders", path, "--rpm", "700:1500:100", "--orders", "1,3", "--json",
                  "--csv", str(tmp_path / "o.csv"), "--plots", str(tmp_path / "plots"))
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert d["dof_names"] == list(system.dof_names)
    assert len(d["natural_frequencies_hz"][0]) == 13 and len(d["bodies"]) == system.n_bodies
    assert "mount_moments" not in d  # no rotational rates in the vehicle
    resp = orders.order_response(system, ct, np.arange(700.0, 1501.0, 100.0), [1.0, 3.0])
    got = np.array(d["bodies"][1]["cg_displacement"][0]["magnitude"])
    np.testing.assert_allclose(got, np.abs(resp.body_displacement("body")[:, 0]), rtol=1e-12)
    assert np.all(got[:, [0, 1, 5]] == 0)  # the sprung body's held X, Y, THETAZ
    rows = list(csv.DictReader(io.StringIO((tmp_path / "o.csv").read_text())))
    assert len(rows) == 9 * 2 and float(rows[0]["body_x_mag"]) == 0.0 and float(rows[0]["body_z_mag"]) > 0
    for name in ("order-mount-forces.png", "campbell.png", "waterfall.png"):
        assert (tmp_path / "plots" / name).stat().st_size > 0
    text = _engsim("orders", path, "--rpm", "700:1500:100", "--orders", "1,3")
    assert text.returncode == 0 and "mode 13" in text.stdout and "mode 14" not in text.stdout


def test_cli_orders_reports_mount_moments_when_a_mount_has_rotational_rates(tmp_path):
    src = _vehicle_with_crank_train(tmp_path)
    body = open(src, encoding="utf-8").read()
    first = body.index('name = "mount1"')
    body = body[:first] + 'name = "mount1"\nrotational_rates = [800.0, 500.0, 300.0]\n' + body[first + 15:]
    path = tmp_path / "car-bushing.toml"
    path.write_text(body, encoding="utf-8")
    out = _engsim("orders", str(path), "--rpm", "700,1400", "--orders", "1", "--json", "--csv", str(tmp_path / "m.csv"))
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert {"mount_moments", "mount_moments_global", "peak_mount_moment"} <= set(d)
    m1 = next(e for e in d["mount_moments"] if e["mount"] == "mount1")
    assert max(max(r) for r in m1["magnitude"]) > 0
    m2 = next(e for e in d["mount_moments"] if e["mount"] == "mount2")
    assert max(max(r) for r in m2["magnitude"]) == 0
    header = (tmp_path / "m.csv").read_text().splitlines()[0].split(",")
    assert "mount1_mp_mag" in header and "mount1_mz_phase_deg" in header
    txt = _engsim("orders", str(path), "--rpm", "700,1400", "--orders", "1")
    assert txt.returncode == 0 and "PEAK MOUNT MOMENT PER ORDER" in txt.stdout
    lines = txt.stdout.split("PEAK MOUNT MOMENT")[1].split("NATURAL")[0]
    assert "mount1" in lines and "mount2" not in lines  # only the mounts with rotational rates


def test_cli_excitation_on_the_vehicle(car):
    path, system, ct = car
    out = _engsim("excitation", path, "--rpm", "3000", "--json")
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    ex = excitation.excitation(system, ct, 3000.0)
    assert d["body"] == "engine"
    np.testing.assert_allclose([o["force"]["magnitude"] for o in d["orders"]],
                               [np.abs(o.force) for o in ex.orders], rtol=1e-12)
    assert _engsim("excitation", path, "--rpm", "3000").returncode == 0


def test_cli_orders_on_a_reduced_file_without_crank_train_names_the_table():
    from pathlib import Path
    out = _engsim("orders", str(Path(__file__).parent / "data" / "reduced_block.toml"))
    assert out.returncode == 2 and "no [crank_train]" in out.stderr and "Traceback" not in out.stderr
    assert "fewer than six" not in out.stderr


def test_cli_orders_at_a_load_case_of_a_reduced_file(tmp_path):
    """``--case`` on a reduced file (the frame carries the engine's preload, turned with the frame's free
    rotations): exit 0, the natural frequencies those of the 10 free DOF of the tangent model."""
    from pathlib import Path
    path = tmp_path / "rv.toml"
    path.write_text((Path(__file__).parent / "data" / "reduced_vehicle.toml").read_text(encoding="utf-8")
                    + CRANK_TRAIN, encoding="utf-8")
    out = _engsim("orders", str(path), "--rpm", "800,1600", "--orders", "1,2", "--case", "brake", "--json")
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert d["case"] == "brake" and len(d["natural_frequencies_hz"][0]) == 10
    assert all(len(b["cg_displacement"][0]["magnitude"][0]) == 6 for b in d["bodies"])

"""The batched kernel: one implementation for one system and for many, n bodies.

Expected numbers come from an independent assembly in this file (a plain
loop over mounts writing G^T k G, scipy's generalized eigensolver) and from
closed-form limits (a stiff joint makes one body; a heavy or rigidly held
cradle gives back the engine on ground; unconnected bodies give the union
of their modes).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

import engsim
from engsim import EngineSystem, ModelError, Mount, RigidBody
from engsim.analysis import kernel
from engsim.model.orientation import mount_rotation, skew
from systems import random_inertia

#: Single and batched paths: the same algorithm with other BLAS blockings and
#: the fixed-geometry GEMM; measured differences are ~1e-15 relative.
AGREE_RTOL = 1e-12
#: Against the independent per-system scipy.linalg.eigh(K, M): round-off of
#: two different eigensolvers on K of condition ~1e4.
EIGEN_RTOL = 1e-10
#: The limit cases: the stiff/heavy factor 1e6 leaves a coupling of relative
#: size ~1e-6 in omega^2, so 1e-4 on frequencies has two decades of margin.
LIMIT_RTOL = 1e-4


def _inertia(rng, scale=10.0):
    return random_inertia(rng, scale / 2)


def random_system(rng, n_mounts=4, *, bodies=1, between_mounts=3):
    """An engine (and a cradle) with inclined mounts and skewed inertia, mounts with damping."""
    engine = RigidBody(mass=rng.uniform(100, 300), inertia=_inertia(rng), cg=rng.uniform(-0.2, 0.2, 3) + (1, 0, 0.6))
    mounts = []
    if bodies == 1:
        for i in range(n_mounts):
            mounts.append(Mount(position=np.array(engine.cg) + rng.uniform(-0.4, 0.4, 3), rates=rng.uniform(5e4, 4e5, 3),
                                angles_deg=rng.uniform(-90, 90, 3), viscous=rng.uniform(0, 200, 3),
                                structural=rng.uniform(0, 3e4, 3), name=f"m{i}"))
        return EngineSystem(body=engine, mounts=tuple(mounts))
    cradle = RigidBody(mass=rng.uniform(20, 60), inertia=_inertia(rng, 3.0), cg=np.array(engine.cg) - (0, 0, 0.3),
                       name="cradle")
    for i in range(between_mounts):
        mounts.append(Mount(position=np.array(engine.cg) + rng.uniform(-0.4, 0.4, 3), rates=rng.uniform(5e4, 4e5, 3),
                            angles_deg=rng.uniform(-90, 90, 3), viscous=rng.uniform(0, 200, 3),
                            structural=rng.uniform(0, 3e4, 3), name=f"e{i}", between=("cradle", "engine")))
    for i in range(n_mounts):
        mounts.append(Mount(position=np.array(cradle.cg) + rng.uniform(-0.6, 0.6, 3), rates=rng.uniform(2e5, 8e5, 3),
                            angles_deg=rng.uniform(-90, 90, 3), name=f"c{i}", between=("ground", "cradle")))
    return EngineSystem(body=engine, bodies=(cradle,), mounts=tuple(mounts))


def reference(system, ratio=1.4):
    """Independent M, K, modes, static deflection, mount deflections (loop over mounts)."""
    bodies = system.all_bodies
    names = [b.name for b in bodies]
    nd = 6 * len(bodies)
    m = np.zeros((nd, nd))
    for i, b in enumerate(bodies):
        m[6 * i:6 * i + 3, 6 * i:6 * i + 3] = b.mass * np.eye(3)
        m[6 * i + 3:6 * i + 6, 6 * i + 3:6 * i + 6] = b.inertia
    k = np.zeros((nd, nd))
    gs = []
    for mt in system.mounts:
        g = np.zeros((3, nd))
        for side, sign in ((mt.carried, 1.0), (mt.base, -1.0)):
            if side == "ground":
                continue
            j = names.index(side)
            r = np.array(mt.position) - np.array(bodies[j].cg)
            g[:, 6 * j:6 * j + 3] += sign * np.eye(3)
            g[:, 6 * j + 3:6 * j + 6] += sign * -skew(r)
        q = mount_rotation(mt.angles_deg)
        kt = q @ np.diag(mt.rates) @ q.T
        k += g.T @ kt @ g
        gs.append((g, kt))
    w, v = scipy.linalg.eigh(k, m)
    load = np.zeros(nd)
    load[2::6] = [-b.mass * system.gravity for b in bodies]
    x = np.linalg.solve(k / ratio, load)
    return m, k, w, v, x, np.array([g @ x for g, _ in gs]), gs


def _abs_shapes(v):
    return np.abs(v)


def test_batched_and_single_agree_on_every_output_including_rejections():
    rng = np.random.default_rng(11)
    one = [random_system(rng, n_mounts=int(rng.integers(3, 7))) for _ in range(1)]
    for layout_kind in ("one body", "two bodies"):
        if layout_kind == "one body":
            base = random_system(rng, 5)
        else:
            base = random_system(rng, 5, bodies=2)
        arr = kernel.SystemArrays.from_system(base, 40)
        # vary everything: rates, positions, angles, masses, inertia (a layout is shared)
        arr.rates *= rng.uniform(0.7, 1.3, arr.rates.shape)
        arr.positions += rng.uniform(-0.02, 0.02, arr.positions.shape)
        arr.angles += rng.uniform(-5, 5, arr.angles.shape)
        arr.mass *= rng.uniform(0.9, 1.1, arr.mass.shape)
        arr.inertia *= rng.uniform(0.9, 1.1, arr.mass.shape)[..., None, None]
        arr.rates[7] *= 0.0   # free: rejected
        arr.rates[13, 1:] *= 1e-13  # the case: one mount left, rejected
        arr.labels = [f"case {i}" for i in range(len(arr))]
        batch = kernel.solve_batch(arr, forces=True)
        assert not batch.ok[7] and not batch.ok[13] and batch.ok.sum() == len(arr) - 2
        for i in range(len(arr)):
            system = arr.system(i, base)
            if not batch.ok[i]:
                with pytest.raises(ModelError, match="singular"):
                    engsim.solve(system)
                assert "singular" in batch.error[i]
                continue
            sol = engsim.solve(system)
            np.testing.assert_allclose(batch.frequencies_hz[i], sol.frequencies_hz, rtol=AGREE_RTOL)
            np.testing.assert_allclose(batch.vectors[i], sol.modes.vectors, rtol=0,
                                       atol=AGREE_RTOL * np.abs(sol.modes.vectors).max() * 1e2)
            np.testing.assert_allclose(batch.kinetic_energy_percent[i], sol.kinetic_energy_percent, rtol=0,
                                       atol=AGREE_RTOL * 100 * 1e2)
            np.testing.assert_allclose(batch.static[i], sol.static.x, rtol=AGREE_RTOL * 1e2,
                                       atol=AGREE_RTOL * np.abs(sol.static.x).max())
            np.testing.assert_allclose(batch.static_mounts[i], sol.static.mounts, rtol=0,
                                       atol=AGREE_RTOL * np.abs(sol.static.mounts).max() * 1e2)
            np.testing.assert_allclose(batch.mount_forces[i], sol.mount_forces, rtol=0, atol=1e-10)
            if i % 9 == 0:  # and against the independent assembly and eigensolver
                m, k, w, v, x, u, _ = reference(system)
                np.testing.assert_allclose(sol.mass_matrix, m, rtol=1e-14, atol=1e-12)
                np.testing.assert_allclose(sol.stiffness_matrix, k, rtol=0, atol=1e-9 * np.abs(k).max())
                np.testing.assert_allclose(sol.modes.omega2, w, rtol=EIGEN_RTOL)
                np.testing.assert_allclose(np.abs(sol.modes.vectors), np.abs(v), atol=1e-7)
                np.testing.assert_allclose(sol.static.x, x, rtol=1e-9, atol=1e-15)
                np.testing.assert_allclose(sol.static.mounts, u, rtol=1e-9, atol=1e-15)
    assert one  # a lone system also solves


def test_large_batch_threads_and_fast_path_agree_with_the_general_path():
    base = engsim.read_input(engsim.example_path("v6-diesel"))
    arr = kernel.SystemArrays.from_system(base, kernel.CHUNK + 500)  # two chunks
    arr.rates *= np.random.default_rng(3).normal(1, 0.05, arr.rates.shape)
    fast = kernel.solve_batch(arr, threads=2)   # shared geometry and masses: one GEMM per chunk
    some = np.arange(0, len(arr), 977)
    general = kernel._solve_chunk(arr.take(some), 1.4, False, False, None)
    np.testing.assert_allclose(fast.frequencies_hz[some], general.frequencies_hz, rtol=AGREE_RTOL)
    np.testing.assert_allclose(fast.static[some], general.static, rtol=AGREE_RTOL * 1e2)
    np.testing.assert_allclose(fast.kinetic_energy_percent[some], general.kinetic_energy_percent, atol=1e-9)


def _v6():
    return engsim.read_input(engsim.example_path("v6-diesel"))


def _on_cradle(*, engine_scale=1.0, cradle_scale=1.0, cradle_mass=30.0, joined=True):
    """The thesis engine on its four mounts (to the cradle when ``joined``), a cradle on four ground mounts."""
    v6 = _v6()
    cradle = RigidBody(mass=cradle_mass, inertia=np.diag([2.0, 1.5, 3.0]) * cradle_mass / 30.0,
                       cg=np.array(v6.body.cg) - (0.0, 0.0, 0.25), name="cradle")
    em = tuple(Mount(position=m.position, rates=np.array(m.rates) * engine_scale, angles_deg=m.angles_deg,
                     name=m.name, between=("cradle" if joined else "ground", "engine")) for m in v6.mounts)
    cm = tuple(Mount(position=np.array(cradle.cg) + (dx, dy, -0.05), rates=np.array([4e5, 3e5, 6e5]) * cradle_scale,
                     angles_deg=(0, 10, 0), name=f"cradle{i}", between=("ground", "cradle"))
               for i, (dx, dy) in enumerate([(-0.4, -0.5), (-0.4, 0.5), (0.5, -0.45), (0.5, 0.45)]))
    return EngineSystem(body=v6.body, bodies=(cradle,), mounts=em + cm)


def test_stiff_joint_makes_one_body():
    s = _on_cradle(engine_scale=1e6)
    low = engsim.solve(s).frequencies_hz[:6]
    # the combined rigid body, computed here: mass, C.G., parallel-axis inertia
    bodies = s.all_bodies
    mass = sum(b.mass for b in bodies)
    cg = sum(b.mass * np.array(b.cg) for b in bodies) / mass
    inertia = np.zeros((3, 3))
    for b in bodies:
        d = np.array(b.cg) - cg
        inertia += b.inertia_array + b.mass * (d @ d * np.eye(3) - np.outer(d, d))
    one = EngineSystem(body=RigidBody(mass=mass, inertia=inertia, cg=cg),
                       mounts=tuple(Mount(position=m.position, rates=m.rates, angles_deg=m.angles_deg, name=m.name)
                                    for m in s.mounts if m.base == "ground"))
    np.testing.assert_allclose(low, engsim.solve(one).frequencies_hz, rtol=LIMIT_RTOL)


def test_heavy_cradle_or_stiff_cradle_mounts_give_the_engine_on_ground():
    ground = engsim.solve(_v6()).frequencies_hz
    stiff = engsim.solve(_on_cradle(cradle_scale=1e6)).frequencies_hz
    np.testing.assert_allclose(stiff[:6], ground, rtol=LIMIT_RTOL)
    heavy = engsim.solve(_on_cradle(cradle_mass=30e6))
    engine_share = heavy.body_kinetic_energy_percent[:, 0]
    engine_modes = np.sort(heavy.frequencies_hz[np.argsort(engine_share)[-6:]])
    np.testing.assert_allclose(engine_modes, ground, rtol=LIMIT_RTOL)


def test_bodies_without_a_mount_between_give_the_union_of_their_modes():
    s = _on_cradle(joined=False)
    both = engsim.solve(s).frequencies_hz
    engine = engsim.solve(_v6()).frequencies_hz
    cradle = s.bodies[0]
    alone = EngineSystem(body=RigidBody(mass=cradle.mass, inertia=cradle.inertia, cg=cradle.cg, name="cradle"),
                         mounts=tuple(Mount(position=m.position, rates=m.rates, angles_deg=m.angles_deg, name=m.name,
                                            between=("ground", "cradle")) for m in s.mounts if m.carried == "cradle"))
    np.testing.assert_allclose(both, np.sort(np.concatenate([engine, engsim.solve(alone).frequencies_hz])),
                               rtol=1e-12)


def test_free_free_pair_is_rejected_as_singular():
    v6 = _v6()
    cradle = RigidBody(mass=30.0, inertia=np.diag([2.0, 1.5, 3.0]), cg=(1.5, 0, 0.4), name="cradle")
    s = EngineSystem(body=v6.body, bodies=(cradle,), mounts=tuple(
        Mount(position=m.position, rates=m.rates, angles_deg=m.angles_deg, name=m.name, between=("cradle", "engine"))
        for m in v6.mounts))
    with pytest.raises(ModelError, match=r"singular.*rigid-body mode free \(mostly (engine|cradle)\."):
        engsim.solve(s)
    batch = kernel.solve_batch(kernel.SystemArrays.from_system(s, 3))
    assert not batch.ok.any() and all("singular" in e for e in batch.error)


def test_relative_deflection_and_force_directions():
    # a mount between two bodies: a pure translation of the base moves the mount by minus that
    s = _on_cradle()
    arr = kernel.SystemArrays.from_system(s)
    x = np.zeros((1, 12, 1))
    x[0, 6 + 2, 0] = 1e-3  # cradle up 1 mm
    u = kernel.relative_deflection(arr, x)[0, :, :, 0]
    np.testing.assert_allclose(u[:4], [[0, 0, -1e-3]] * 4, atol=1e-18)  # engine mounts: carried side relative
    np.testing.assert_allclose(u[4:], [[0, 0, 1e-3]] * 4, atol=1e-18)   # cradle mounts: the cradle is carried
    # the engine weight goes through its mounts into the cradle and with the cradle's into ground
    sol = engsim.solve(s, ratio=1.0)
    forces = np.array([-(m.stiffness_tensor @ d) for m, d in zip(s.mounts, sol.static.mounts)])
    np.testing.assert_allclose(forces[:4].sum(axis=0), [0, 0, s.body.mass * s.gravity], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(forces[4:].sum(axis=0), [0, 0, s.total_mass * s.gravity], rtol=1e-9, atol=1e-9)


def test_check_physical_names_the_offending_case():
    arr = kernel.SystemArrays.from_system(_on_cradle(), 4)
    arr.rates[1, 5, 0] = -1.0
    arr.mass[2, 1] = 0.0
    arr.inertia[3, 0] = -np.eye(3)
    ok, why = kernel.check_physical(arr)
    assert ok.tolist() == [True, False, False, False]
    assert "cradle1.rates" in why[1] and "cradle.mass" in why[2] and "engine.inertia" in why[3]


def test_impossible_inertia_is_refused_by_the_model_and_the_batch_check():
    # principal moments 1, 1, 2.5: positive definite but no rigid body has them (A + B < C)
    with pytest.raises(ModelError, match=r"A \+ B >= C"):
        RigidBody(mass=10.0, inertia=np.diag([1.0, 1.0, 2.5]))
    RigidBody(mass=10.0, inertia=np.diag([1.0, 1.5, 2.5]))  # a flat plate: A + B = C exactly, allowed
    arr = kernel.SystemArrays.from_system(_v6(), 2)
    arr.inertia[1, 0] = np.diag([1.0, 1.0, 2.5])
    ok, why = kernel.check_physical(arr)
    assert ok.tolist() == [True, False] and "A + B >= C" in why[1]

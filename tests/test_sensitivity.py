"""Analytic sensitivities (engsim.analysis.sensitivity) against finite differences.

Every expected value comes from the model evaluated again at perturbed
parameters -- ``ParameterSet.to_arrays`` (which applies the links) and the
kernel's ``solve_batch`` / ``assemble``, or ``linear.complex_modes`` for the
damped modes -- never from the code under test: a Richardson-extrapolated
central difference, the step halved until two successive extrapolations
agree to :data:`AGREE`.

Close frequencies (neighbours within 1e-3 relative) are checked through the
derivative of the sum of the cluster's frequencies, of its subspace (the
M-orthogonal projector ``Phi_S Phi_S^T M``) and of the sum of its
kinetic-energy shares, never mode by mode: the derivatives of the single
modes of such a cluster are not defined (repeated) or hold for parameter
changes far below the gap (close).
"""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

import engsim
from engsim import ModelError, OptionError
from engsim.analysis import kernel
from engsim.analysis.linear import complex_modes
from engsim.analysis.sensitivity import (CLOSE_RTOL, REPEATED_RTOL, matrix_derivatives, select_parameters,
                                         sensitivities, vocabulary)
from engsim.cli import main
from engsim.io import format_toml, parse_toml
from engsim.model.orientation import mount_rotation
from engsim.model.system import EngineSystem, Mount, RigidBody
from engsim.parameters import Link, ParameterSet

#: Two successive Richardson extrapolations must agree to this fraction of
#: the largest entry of the quantity (the issue's convergence criterion).
AGREE = 1e-8
#: Required agreement of the analytic derivative with the extrapolated
#: difference, relative to the largest entry of the derivative of that
#: quantity by that parameter (the issue's target).
RTOL = 1e-6
#: Entries at least this fraction of their column's largest entry are also
#: checked entry by entry at RTOL.  Smaller ones are below what the difference
#: resolves relative to themselves: its error was measured up to ~5e-8 of the
#: column (a damped frequency's derivative by a structural damping entry, at
#: 3 % of its column, differed by 1.7e-6 of itself while the analytic value
#: with Newton-polished eigenvectors agreed with the unpolished one to 1e-10).
ENTRY_FLOOR = 0.1
#: A derivative whose normalized size ``|dy/dp| * p_scale / |y|`` is below
#: this counts as zero: the difference then resolves it in absolute terms
#: (its round-off, ~1e-15 |y| / h, is ~1e-12 of |y| / p_scale there).
ZERO_FLOOR = 1e-4
#: The mm and SI derivatives differ only by the exact unit factor; the two
#: models differ by the decimal shift of their numbers (round-off ~1e-15).
UNIT_RTOL = 1e-11
#: Exact identities of the undamped model (homogeneity of f in the rates and
#: in the masses), evaluated in double precision.
IDENTITY_ATOL = 1e-12
#: First step, as a fraction of the parameter's scale, of the difference that checks the
#: single modes of a close pair (gap 1e-4 relative; a change of ~3e-4 of a parameter
#: closes it): far below the gap, so the expansion holds over the whole step.
SMALL_STEP = 1e-6
#: What such a difference resolves: its round-off (~1e-16 / gap / step) and the veering's
#: curvature leave 1e-8 to 6e-6 (measured on the KE shares, the most sensitive), so the
#: halving-until-1e-8 criterion cannot be met there and one extrapolation is compared.
CLOSE_SINGLE_RTOL = 2e-5
#: Newton steps that polish the reference's damped eigenvalues (quadratic convergence from
#: ~1e-13: two suffice, three leave margin).
POLISH_STEPS = 3
#: Halvings of the step before a difference is declared not converging.
MAX_HALVINGS = 14


# --------------------------------------------------------------------------- systems
def _inertia(moments, angles_deg):
    r = mount_rotation(angles_deg)
    return r @ np.diag(moments) @ r.T


def random_system(seed, *, bodies=1):
    """Skewed inertia (principal axes 20-40 degrees off), inclined mounts (angles +-180), damping."""
    rng = np.random.default_rng(seed)
    mom = rng.uniform(9, 16, 3)  # any two above the third: a physical body (A + B >= C)
    axes = rng.uniform(20, 40, 3) * rng.choice([-1, 1], 3)
    engine = RigidBody(mass=rng.uniform(150, 300), inertia=_inertia(mom, axes),
                       cg=rng.uniform(-0.2, 0.2, 3) + (1.0, 0.0, 0.6))
    cg = np.array(engine.cg)

    def mount(name, centre, spread, between=("ground", "engine"), lo=5e4, hi=4e5):
        return Mount(position=centre + rng.uniform(-spread, spread, 3), rates=rng.uniform(lo, hi, 3),
                     angles_deg=rng.uniform(-180, 180, 3), viscous=rng.uniform(20, 200, 3),
                     structural=rng.uniform(1e3, 3e4, 3), name=name, between=between)

    if bodies == 1:
        return EngineSystem(body=engine, mounts=tuple(mount(f"m{i}", cg, 0.4) for i in range(4 + seed % 3)),
                            title=f"random {seed}")
    cradle = RigidBody(mass=rng.uniform(25, 60), inertia=_inertia(rng.uniform(3, 5, 3), rng.uniform(-40, 40, 3)),
                       cg=cg - (0.0, 0.0, 0.3), name="cradle")
    mounts = [mount(f"e{i}", cg, 0.4, ("cradle", "engine")) for i in range(3)]
    mounts += [mount(f"c{i}", np.array(cradle.cg), 0.6, ("ground", "cradle"), 2e5, 8e5) for i in range(4)]
    return EngineSystem(body=engine, bodies=(cradle,), mounts=tuple(mounts), title=f"random two-body {seed}")


def square_system(iyy_factor=1.0):
    """Four equal mounts on a square under a body with Ixx = Iyy: a 90-degree symmetry about Z,
    so the X-THETAY and Y-THETAX modes come in exactly repeated pairs (``iyy_factor`` splits them);
    the damped modes too (equal damping on every mount keeps the symmetry)."""
    mounts = tuple(Mount(position=(sx * 0.3, sy * 0.3, -0.2), rates=(6e4, 6e4, 2.4e5), viscous=(90.0, 90.0, 250.0),
                         structural=(4e3, 4e3, 1.5e4), name=f"m{i}")
                   for i, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)]))
    return EngineSystem(body=RigidBody(mass=200.0, inertia=np.diag([10.0, 10.0 * iyy_factor, 14.0])), mounts=mounts)


@pytest.fixture(scope="module")
def v6():
    return engsim.read_input(engsim.example_path("v6-diesel"))


@pytest.fixture(scope="module")
def cradle():
    return engsim.read_input(engsim.example_path("v6-diesel-cradle"))


def _all(system):
    return list(vocabulary(system))


# --------------------------------------------------------------------------- the reference: differences
def _step_scale(ps, values, j):
    """A typical size of parameter j in the set's units (the step starts at 1 % of it)."""
    s = ps.slots[j]
    f = ps.unit_factor(j)
    if s.field in ("positions", "cg"):
        return 0.1 / f  # 100 mm
    if s.field == "angles":
        return 10.0  # degrees
    if s.field == "inertia" and s.index[0] != s.index[1]:
        body = ps.system.all_bodies[s.owner]
        return np.trace(body.inertia_array) / 3 / f
    if values[j] == 0.0:  # an undamped mount: the largest value of that field in the model
        arr = getattr(kernel.SystemArrays.from_system(ps.system), s.field)
        return float(np.max(np.abs(arr))) / f or 1.0
    return abs(values[j])


def richardson(fun, h0, floors):
    """d fun / d h at 0 (a dict of arrays): central differences, Richardson-extrapolated,
    the step halved until two successive extrapolations of every entry agree to AGREE
    (relative to each quantity's largest entry, or to its floor when that is larger)."""
    def central(h):
        up, down = fun(h), fun(-h)
        return {k: (up[k] - down[k]) / (2 * h) for k in up}

    h = h0
    d_prev, r_prev, worst = central(h), None, {}
    for _ in range(MAX_HALVINGS):
        h /= 2
        d = central(h)
        r = {k: (4 * d[k] - d_prev[k]) / 3 for k in d}
        if r_prev is not None:
            worst = {k: float(np.max(np.abs(r[k] - r_prev[k])) / max(np.max(np.abs(r[k])), floors[k])) for k in r}
            if all(w <= AGREE for w in worst.values()):
                return r
        d_prev, r_prev = d, r
    raise AssertionError(f"differences did not converge to {AGREE} within {MAX_HALVINGS} halvings: {worst}")


def _align(vectors, base, m):
    """Columns of ``vectors`` signed like ``base`` (positive M-inner product)."""
    return vectors * np.where(np.einsum("im,ij,jm->m", vectors, m, base) < 0, -1.0, 1.0)


def polished_eigenvalues(m, c, k, d, steps=POLISH_STEPS):
    """Damped eigenvalues of (lambda^2 M + lambda C + K + i D/pi) x = 0: linear.complex_modes
    (the 2n pencil, whose poor scaling leaves ~1e-13 relative errors), then Newton steps on the
    quadratic itself (x: the null vector of Q(lambda) by SVD; lambda -= x^T Q x / x^T Q' x, the
    left vector being x for a complex symmetric Q), which bring them to a few ulp."""
    lam = complex_modes(m, c, k, d).eigenvalues.copy()
    kc = k + 1j * d / np.pi
    for _ in range(steps):
        q = lam[:, None, None] ** 2 * m + lam[:, None, None] * c + kc
        dq = 2 * lam[:, None, None] * m + c
        x = np.conj(np.linalg.svd(q)[2][:, -1, :])  # (modes, n): the right singular vector of the least one
        lam = lam - np.einsum("mi,mij,mj->m", x, q, x) / np.einsum("mi,mij,mj->m", x, dq, x)
    return lam


class Observed:
    """The model at perturbed parameter vectors, through ParameterSet.to_arrays and the kernel."""

    def __init__(self, ps, *, ratio=1.4, clusters=(), damped=False, damped_clusters=()):
        self.ps, self.ratio, self.damped = ps, ratio, damped
        self.v0 = ps.as_vector()
        base = self.solve(self.v0, align=False)
        self.base = base
        self.clusters, self.damped_clusters = clusters, damped_clusters
        self.single = [i for i in range(base["f"].size) if not any(i in c for c in clusters)]
        self.damped_single = [i for i in range(base["f"].size) if not any(i in c for c in damped_clusters)]

    def solve(self, v, align=True):
        arr = self.ps.to_arrays(v[None])
        sol = kernel.solve_batch(arr, ratio=self.ratio, keep_matrices=True)
        assert sol.ok[0], sol.error[0]
        m, k = sol.mass[0], sol.stiffness[0]
        vec = sol.vectors[0]
        if align:
            vec = _align(vec, self.base["vectors"], self.base["m"])
        load = np.zeros(k.shape[0])
        load[2::6] = -arr.mass[0] * arr.gravity
        static = np.linalg.solve(k / self.ratio, load)  # directly, not through the modes: no inertia round-off
        out = {"f": sol.frequencies_hz[0], "ke": sol.kinetic_energy_percent[0], "static": static,
               "vectors": vec, "m": m}
        if self.damped:
            lam = polished_eigenvalues(m, kernel.assemble(arr, "viscous")[0], k, kernel.assemble(arr, "structural")[0])
            out["fd"] = lam.imag / (2 * np.pi)
            out["zeta"] = -lam.real / np.abs(lam)
        return out

    def quantities(self, o):
        q = {"f": o["f"][self.single], "ke": o["ke"][self.single], "static": o["static"],
             "vectors": o["vectors"][:, self.single]}
        for c in self.clusters:
            c = list(c)
            key = ",".join(map(str, c))
            q["fsum" + key] = np.array([o["f"][c].sum()])
            q["kesum" + key] = o["ke"][c].sum(axis=0)
            q["proj" + key] = o["vectors"][:, c] @ o["vectors"][:, c].T @ o["m"]
        if self.damped:
            q["fd"], q["zeta"] = o["fd"][self.damped_single], o["zeta"][self.damped_single]
            for c in self.damped_clusters:
                q["fdsum" + ",".join(map(str, c))] = np.array([o["fd"][list(c)].sum()])
        return q

    def derivative(self, j):
        base = self.quantities(self.base)
        scale = _step_scale(self.ps, self.v0, j)
        e = np.zeros_like(self.v0)
        e[j] = 1.0
        floors = {k: ZERO_FLOOR * max(np.max(np.abs(v)), 1e-300) / scale for k, v in base.items()}
        return richardson(lambda h: self.quantities(self.solve(self.v0 + h * e)), 1e-2 * scale, floors)


def analytic_quantities(sens, j, obs, dm, m):
    single = obs.single
    a = {"f": sens.dfrequency[single, j], "ke": sens.dkinetic_energy[single][:, :, j], "static": sens.dstatic[:, j],
         "vectors": sens.dvectors[:, single, j]}
    phi = sens.vectors
    for c in obs.clusters:
        c = list(c)
        key = ",".join(map(str, c))
        ps_, dps = phi[:, c], sens.dvectors[:, c, j]
        a["fsum" + key] = np.array([sens.dfrequency[c, j].sum()])
        a["kesum" + key] = sens.dkinetic_energy[c][:, :, j].sum(axis=0)
        a["proj" + key] = (dps @ ps_.T + ps_ @ dps.T) @ m + ps_ @ ps_.T @ dm[j]
    if sens.ddamped_frequency is not None:
        ds = obs.damped_single
        a["fd"], a["zeta"] = sens.ddamped_frequency[ds, j], sens.ddamping_ratio[ds, j]
        for c in obs.damped_clusters:
            a["fdsum" + ",".join(map(str, c))] = np.array([sens.ddamped_frequency[list(c), j].sum()])
    return a


def check_against_differences(system, ps, *, ratio=1.4, damped=False, columns=None):
    """Every derivative of every parameter against the extrapolated difference; returns the
    worst column-relative and entry-relative errors."""
    sens = sensitivities(system, ps, ratio=ratio, damped=damped)
    clusters = sens.clusters
    obs = Observed(ps, ratio=ratio, clusters=clusters, damped=damped,
                   damped_clusters=sens.damped_clusters)
    np.testing.assert_allclose(sens.frequencies_hz, obs.base["f"], rtol=1e-13)
    dm = matrix_derivatives(system, ps).mass
    worst_col = worst_entry = 0.0
    base = obs.quantities(obs.base)
    for j in (range(len(ps)) if columns is None else columns):
        ref = obs.derivative(j)
        ana = analytic_quantities(sens, j, obs, dm, obs.base["m"])
        for k, r in ref.items():
            a = ana[k]
            assert a.shape == r.shape, k
            zero = ZERO_FLOOR * np.max(np.abs(base[k])) / _step_scale(ps, obs.v0, j)
            col = max(np.max(np.abs(r)), zero)
            err = np.max(np.abs(a - r)) / col
            assert err <= RTOL, f"{ps.names[j]} {k}: column-relative error {err:.2e}"
            big = np.abs(r) >= ENTRY_FLOOR * np.max(np.abs(r))
            if np.max(np.abs(r)) >= zero:  # not a vanishing derivative: entry by entry too
                e = np.max(np.abs(a - r)[big] / np.abs(r)[big])
                assert e <= RTOL, f"{ps.names[j]} {k}: entry-relative error {e:.2e}"
                worst_entry = max(worst_entry, e)
            worst_col = max(worst_col, err)
    return sens, worst_col, worst_entry


# --------------------------------------------------------------------------- the matrices
@pytest.mark.parametrize("which", ["v6", "cradle", "random1", "random2body"])
def test_matrix_derivatives_are_the_closed_forms(which, v6, cradle):
    """dM, dK, dC, dD and the load against differences of the kernel's assembly, for every
    name of the vocabulary (masses, C.G.s, inertia entries, positions, rates, angles, damping)."""
    system = {"v6": v6, "cradle": cradle, "random1": random_system(1),
              "random2body": random_system(2, bodies=2)}[which]
    ps = ParameterSet(system, _all(system))
    der = matrix_derivatives(system, ps)
    v0 = ps.as_vector()
    for j in range(len(ps)):
        e = np.zeros_like(v0)
        e[j] = 1.0

        def mats(h):
            arr = ps.to_arrays((v0 + h * e)[None])
            load = np.zeros(arr.layout.n_dof)
            load[2::6] = -arr.mass[0] * arr.gravity
            return {"mass": kernel.assemble_mass(arr)[0], "stiffness": kernel.assemble(arr)[0],
                    "viscous": kernel.assemble(arr, "viscous")[0], "structural": kernel.assemble(arr, "structural")[0],
                    "load": load}

        base = mats(0.0)
        scale = _step_scale(ps, v0, j) or 1.0
        floors = {k: ZERO_FLOOR * np.max(np.abs(v)) / scale for k, v in base.items()}
        ref = richardson(mats, 1e-2 * scale, floors)
        for k, r in ref.items():
            a = getattr(der, k)[j]
            err = np.max(np.abs(a - r)) / max(np.max(np.abs(r)), floors[k])
            assert err <= RTOL, f"{which} {ps.names[j]} d{k}: {err:.2e}"


# --------------------------------------------------------------------------- modes, KE, statics
def test_v6_every_parameter_against_differences(v6):
    """The thesis case: all 70 scalar parameters; frequencies, KE table, static deflection,
    mode shapes, damped frequencies and damping ratios."""
    ps = ParameterSet(v6, _all(v6))
    sens, col, entry = check_against_differences(v6, ps, damped=True)
    assert not sens.close_pairs
    assert col <= RTOL and entry <= RTOL
    # damping leaves the undamped quantities alone, exactly
    damping = [j for j, s in enumerate(ps.slots) if s.field in ("viscous", "structural")]
    assert len(damping) == 24
    for arr in (sens.dfrequency, sens.dstatic, sens.dkinetic_energy, sens.dvectors):
        assert np.all(arr[..., damping] == 0.0)
    assert np.all(np.abs(sens.ddamping_ratio[:, damping]).max(axis=0) > 0)


@pytest.mark.slow  # over ~10 s on the 2-core machine; runs in make test
def test_cradle_example_against_differences(cradle):
    """The two-body example (12 modes; mounts between engine and cradle move both bodies' blocks)."""
    ps = ParameterSet(cradle, _all(cradle))
    sens, col, entry = check_against_differences(cradle, ps, ratio=1.7)
    assert sens.frequencies_hz.size == 12 and len(ps) == 170
    assert col <= RTOL


@pytest.mark.parametrize("seed,bodies", [(3, 1), (4, 1), (5, 1), (6, 2), (7, 2)])
def test_random_systems_against_differences(seed, bodies):
    system = random_system(seed, bodies=bodies)
    ps = ParameterSet(system, _all(system))
    check_against_differences(system, ps, damped=True)


def test_gravity_and_ratio_of_the_static_deflection(v6):
    ps = ParameterSet(v6, ["engine.mass", "mount2.rates.lateral", "mount1.position.z"])
    a = sensitivities(v6, ps, ratio=1.4)
    b = sensitivities(v6, ps, ratio=2.8, gravity=2 * v6.gravity)
    # x = ratio g K^-1 (m e_z): linear in ratio * gravity, and so is its derivative
    np.testing.assert_allclose(b.static, 4 * a.static, rtol=1e-12)
    np.testing.assert_allclose(b.dstatic, 4 * a.dstatic, rtol=1e-12)
    np.testing.assert_array_equal(b.dfrequency, a.dfrequency)


# --------------------------------------------------------------------------- close and repeated frequencies
@pytest.mark.parametrize("iyy_factor", [1.0, 1.0 + 2e-4])
def test_close_frequencies_through_their_sum_and_subspace(iyy_factor):
    """A repeated pair (iyy_factor 1: exact 90-degree symmetry) and a close one (gap ~1e-4):
    checked ONLY through the sum of the cluster's frequencies, its subspace (projector), the
    sum of its KE shares and the sum of its damped frequencies; the other modes mode by mode
    (the damping ratios of a damped cluster have no derivative and are not checked)."""
    system = square_system(iyy_factor)
    ps = ParameterSet(system, select_parameters(system) + ("m1.viscous.lateral", "m2.structural.compression"))
    sens, _, _ = check_against_differences(system, ps, damped=True)
    f = sens.frequencies_hz
    assert len(sens.close_pairs) == 2 and all(len(c) == 2 for c in sens.clusters)
    assert len(sens.damped_close_pairs) == 2
    for i, j in sens.close_pairs:
        assert (f[j] - f[i]) / f[i] < CLOSE_RTOL
    if iyy_factor == 1.0:  # repeated: each mode carries the cluster's mean, nothing depends on the solver's basis
        assert sens.repeated_pairs == sens.close_pairs
        for i, j in sens.close_pairs:
            assert abs(f[j] - f[i]) / f[i] < REPEATED_RTOL
            np.testing.assert_array_equal(sens.dfrequency[i], sens.dfrequency[j])
        return
    # close but distinct (gap ~1e-4): the single derivatives are exact too, for steps far below the gap;
    # checked where double precision resolves the veering (a mount's position couples the pair so
    # strongly that steps short enough for the expansion drown in round-off)
    assert sens.repeated_pairs == ()
    obs = Observed(ps)
    v0 = obs.v0
    for name in ("engine.inertia.yy", "engine.mass", "m1.rates.compression", "m3.rates.fore_aft"):
        j = ps.names.index(name)
        e = np.zeros_like(v0)
        e[j] = 1.0
        scale = _step_scale(ps, v0, j)

        def single(h):
            o = obs.solve(v0 + h * e)
            return {"f": o["f"], "ke": o["ke"]}

        h = SMALL_STEP * scale
        up, down, up2, down2 = single(h), single(-h), single(h / 2), single(-h / 2)
        for k, a in (("f", sens.dfrequency[:, j]), ("ke", sens.dkinetic_energy[..., j])):
            ref = (4 * (up2[k] - down2[k]) / h - (up[k] - down[k]) / (2 * h)) / 3  # one Richardson step
            assert np.max(np.abs(a - ref)) <= CLOSE_SINGLE_RTOL * np.max(np.abs(ref)), (name, k)
    yy = sens.dfrequency[:2, ps.names.index("engine.inertia.yy")]  # moves one mode of the pair only: not a mean
    assert abs(yy[0] - yy[1]) > 0.5 * np.max(np.abs(yy))


# --------------------------------------------------------------------------- links and units
def test_links_are_chain_ruled(v6):
    """Equal and mirror links: the differences go through ParameterSet.to_arrays, which moves
    the followers; the leader's derivative is the sum of its own and its followers' (sign -1 on
    the mirrored axis)."""
    links = [Link.equal("mount1.rates", "mount3.rates"),
             Link.mirror("mount1.position", "mount3.position", axis="y", offset=v6.body.cg[1]),
             Link.equal("mount2.angles_deg", "mount4.angles_deg")]
    ps = ParameterSet(v6, ["mount1.rates", "mount1.position", "mount2.angles_deg", "engine.mass"], links=links)
    sens, col, _ = check_against_differences(v6, ps)
    # evaluated at the linked model, not at the file's (mount3 is not mount1's mirror image there)
    linked = ps.with_vector(ps.as_vector())
    np.testing.assert_allclose(sens.frequencies_hz, engsim.solve(linked).frequencies_hz, rtol=1e-13)
    assert np.max(np.abs(sens.frequencies_hz - engsim.solve(v6).frequencies_hz)) > 1e-3
    # the same derivatives from an unlinked set at the linked model, summed by hand
    free = ParameterSet(linked, ["mount1.rates", "mount3.rates", "mount1.position", "mount3.position",
                                 "mount2.angles_deg", "mount4.angles_deg", "engine.mass"])
    fs = sensitivities(linked, free)
    col_of = {n: i for i, n in enumerate(free.names)}
    for j, name in enumerate(ps.names):
        owner, rest = name.split(".", 1)
        follower = {"mount1": "mount3", "mount2": "mount4"}.get(owner)
        sign = -1.0 if rest == "position.y" else 1.0
        want = fs.dfrequency[:, col_of[name]] + (sign * fs.dfrequency[:, col_of[f"{follower}.{rest}"]]
                                                  if follower else 0.0)
        np.testing.assert_allclose(sens.dfrequency[:, j], want, rtol=1e-10, atol=1e-14)


def test_mm_units_give_derivatives_per_mm(v6):
    mm = parse_toml(format_toml(v6, units="mm"))
    names = ["mount1.position.z", "mount2.rates.compression", "engine.inertia.xy", "engine.mass",
             "mount3.angles_deg.y", "engine.cg.x", "mount4.viscous.lateral", "mount4.structural.fore_aft"]
    ps_mm = ParameterSet(mm, names, units="mm")
    s_mm, col, _ = check_against_differences(mm, ps_mm, damped=True)  # differences in mm, N/mm, kg*mm^2
    s_si = sensitivities(v6, ParameterSet(v6, names), damped=True)
    factor = np.array([1e-3, 1e3, 1e-6, 1.0, 1.0, 1e-3, 1e3, 1e3])  # SI per file unit
    for a, b in ((s_mm.dfrequency, s_si.dfrequency), (s_mm.dstatic, s_si.dstatic),
                 (s_mm.dkinetic_energy, s_si.dkinetic_energy), (s_mm.ddamping_ratio, s_si.ddamping_ratio)):
        np.testing.assert_allclose(a, b * factor, rtol=UNIT_RTOL, atol=UNIT_RTOL * np.max(np.abs(b * factor)))
    # the normalized sensitivity does not depend on the units
    np.testing.assert_allclose(s_mm.normalized, s_si.normalized, rtol=UNIT_RTOL, atol=1e-14)
    np.testing.assert_allclose(s_mm.values, ps_mm.as_vector(), rtol=0)


# --------------------------------------------------------------------------- normalized sensitivities
def test_normalized_is_the_log_derivative_and_nan_for_geometry(v6):
    ps = ParameterSet(v6, ["mount1.rates.compression", "engine.inertia.yz", "mount2.viscous.lateral",
                           "mount1.position.x", "mount1.angles_deg.y", "engine.cg.z", "engine.mass"])
    sens = sensitivities(v6, ps)
    v0 = ps.as_vector()
    geometry = [3, 4, 5]
    assert np.all(np.isnan(sens.normalized[:, geometry]))
    assert np.all(np.isfinite(sens.normalized[:, [0, 1, 2, 6]]))
    for j in (0, 1, 6):  # d ln f / d ln p by differences of ln f over ln p
        e = np.zeros_like(v0)
        e[j] = 1.0

        def lnf(s):
            arr = ps.to_arrays((v0 * np.exp(s * e))[None])
            return {"lnf": np.log(kernel.solve_batch(arr).frequencies_hz[0])}

        ref = richardson(lnf, 1e-2, {"lnf": ZERO_FLOOR})["lnf"]
        assert np.max(np.abs(sens.normalized[:, j] - ref)) <= RTOL * np.max(np.abs(ref))


def test_homogeneity_of_the_frequencies(cradle):
    """f(a K) = sqrt(a) f and f(a M) = f / sqrt(a): over every rate the normalized
    sensitivities sum to 1/2, over every mass and inertia entry to -1/2 (Euler)."""
    rates = select_parameters(cradle, ["*.rates.*"])
    masses = select_parameters(cradle, ["*.mass", "*.inertia.*"])
    s = sensitivities(cradle, ParameterSet(cradle, list(rates) + list(masses)))
    k = len(rates)
    np.testing.assert_allclose(s.normalized[:, :k].sum(axis=1), 0.5, rtol=0, atol=IDENTITY_ATOL)
    np.testing.assert_allclose(s.normalized[:, k:].sum(axis=1), -0.5, rtol=0, atol=IDENTITY_ATOL)


# --------------------------------------------------------------------------- API contract and errors
def test_contract_fields_and_shapes(cradle):
    ps = ParameterSet(cradle, ["engine.mass", "mount1.rates", "cradle.cg.z"])
    s = sensitivities(cradle, ps, ratio=1.5, damped=False)
    n, p = 12, 5
    assert s.names == ps.names and len(s.names) == p
    assert s.frequencies_hz.shape == (n,) and s.dfrequency.shape == (n, p) and s.normalized.shape == (n, p)
    assert s.dkinetic_energy.shape == (n, n, p) and s.kinetic_energy_percent.shape == (n, n)
    assert s.static.shape == (n,) and s.dstatic.shape == (n, p) and s.dvectors.shape == (n, n, p)
    assert s.damped_frequencies_hz is None and s.ddamping_ratio is None
    ref = kernel.solve_batch(kernel.SystemArrays.from_system(cradle), ratio=1.5)
    np.testing.assert_array_equal(s.frequencies_hz, ref.frequencies_hz[0])
    np.testing.assert_array_equal(s.kinetic_energy_percent, ref.kinetic_energy_percent[0])
    np.testing.assert_array_equal(s.static, ref.static[0])
    lean = sensitivities(cradle, ps, eigenvectors=False)
    assert lean.dvectors is None and lean.dkinetic_energy is None
    np.testing.assert_array_equal(lean.dfrequency, s.dfrequency)
    # one parameter set serves every system of its layout (what an optimizer does)
    other = ps.with_vector(ps.as_vector() * [1.1, 0.9, 1.0, 1.2, 1.0])
    np.testing.assert_allclose(sensitivities(other, ps).frequencies_hz, engsim.solve(other).frequencies_hz,
                               rtol=1e-13)


def test_errors(v6, cradle):
    ps = ParameterSet(v6, ["engine.mass"])
    with pytest.raises(ModelError, match="another layout"):
        sensitivities(cradle, ps)
    with pytest.raises(OptionError, match="ParameterSet"):
        sensitivities(v6, ["engine.mass"])
    with pytest.raises(OptionError, match="ratio"):
        sensitivities(v6, ps, ratio=0.0)
    lone = EngineSystem(body=v6.body, mounts=(v6.mounts[0],))
    with pytest.raises(ModelError, match="singular"):
        sensitivities(lone, ParameterSet(lone, ["engine.mass"]))
    with pytest.raises(OptionError, match="matches no parameter"):
        select_parameters(v6, ["mount9.*"])


def test_kernel_arrays_of_one_case_are_the_same_point(v6, cradle):
    """What the optimizer passes: ps.to_arrays(vector) gives exactly what ps.with_vector(vector) gives."""
    for system in (v6, cradle):
        names = [n for n in select_parameters(system, ["*.rates.*", "*.angles_deg.*", "*.position.*"])
                 if system is not v6 or not n.startswith("mount3.position")]
        ps = ParameterSet(system, names, links=[Link.mirror("mount1.position", "mount3.position", offset=0.0693)]
                          if system is v6 else ())
        v = ps.as_vector() * (1 + 0.05 * np.sin(np.arange(len(ps))))
        a = sensitivities(ps.to_arrays(v[None]), ps, ratio=1.5)
        b = sensitivities(ps.with_vector(v), ps, ratio=1.5)
        for name in ("frequencies_hz", "kinetic_energy_percent", "static", "dfrequency", "dkinetic_energy",
                     "dstatic", "dvectors"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    ps = ParameterSet(v6, ["mount1.rates"])
    with pytest.raises(ModelError, match="one system"):
        sensitivities(ps.to_arrays(np.tile(ps.as_vector(), (2, 1))), ps)
    bad = ps.to_arrays(ps.as_vector()[None])
    bad.rates[0, 0, 0] = -1.0
    with pytest.raises(ModelError, match="negative"):
        sensitivities(bad, ps)
    with pytest.raises(ModelError, match="EngineSystem"):
        sensitivities("INPUT.2", ps)


def test_rotation_tangents_match_the_factor_by_factor_product():
    """dQ/dtheta_a from Q (Q S_x, skew(Rz e_y) Q, S_z Q) equals differentiating Rz Ry Rx factor by factor."""
    from engsim.analysis.sensitivity import _rotation_tangents
    from engsim.model.orientation import rot_x, rot_y, rot_z, skew
    angles = np.random.default_rng(3).uniform(-180, 180, (20, 3))
    a = np.radians(angles)
    rx, ry, rz = rot_x(a[:, 0]), rot_y(a[:, 1]), rot_z(a[:, 2])
    s = skew(np.eye(3))
    direct = np.stack([rz @ ry @ rx @ s[0], rz @ ry @ s[1] @ rx, s[2] @ rz @ ry @ rx], axis=1) * np.pi / 180
    np.testing.assert_allclose(_rotation_tangents(angles), direct, rtol=0, atol=1e-15)


def test_default_selection(v6, cradle):
    names = select_parameters(v6)
    assert len(names) == 43  # 4 mounts x (3 rates + 3 coordinates + 3 angles) + mass + 6 inertia entries
    assert names[0] == "engine.mass" and "mount4.angles_deg.z" in names and "engine.inertia.xy" in names
    assert not any(".viscous." in n or ".structural." in n or ".cg." in n for n in names)
    two = select_parameters(cradle)
    assert "cradle.mass" in two and "cradle.inertia.yz" in two and len(two) == 2 * 7 + 10 * 9
    # a vector name stands for its entries; the order is the vocabulary's, not the patterns'
    assert select_parameters(v6, ["mount2.rates", "engine.mass"]) == (
        "engine.mass", "mount2.rates.compression", "mount2.rates.lateral", "mount2.rates.fore_aft")


def test_speed_against_differences(v6):
    """The analytic derivatives of all 43 default parameters cost less than the 86 solves
    of one central difference done case by case (measured: 1.7 ms against 45-70 ms)."""
    ps = ParameterSet(v6, select_parameters(v6))
    v0 = ps.as_vector()
    sensitivities(v6, ps)
    t0 = time.perf_counter()
    for _ in range(5):
        sensitivities(v6, ps)
    analytic = (time.perf_counter() - t0) / 5
    t0 = time.perf_counter()
    for j in range(len(ps)):
        for s in (1, -1):
            v = v0.copy()
            v[j] += s * 1e-6 * max(abs(v0[j]), 1.0)
            kernel.solve_batch(ps.to_arrays(v[None]))
    differences = time.perf_counter() - t0
    assert analytic < differences


# --------------------------------------------------------------------------- the command line
def _run(capsys, *argv):
    code = main(["sensitivity", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_json_matches_the_api(capsys, v6):
    code, out, err = _run(capsys, "--example", "v6-diesel", "--json")
    assert code == 0, err
    d = json.loads(out)
    for key in ("parameters", "frequencies_hz", "dfrequency_dparameter", "normalized", "dkinetic_energy_dparameter"):
        assert key in d
    ps = ParameterSet(v6, select_parameters(v6))
    s = sensitivities(v6, ps, ratio=1.4)
    assert d["parameters"] == list(ps.names)
    np.testing.assert_array_equal(d["frequencies_hz"], s.frequencies_hz)
    np.testing.assert_array_equal(d["dfrequency_dparameter"], s.dfrequency)
    np.testing.assert_array_equal(d["dkinetic_energy_dparameter"], s.dkinetic_energy)
    assert np.shape(d["dkinetic_energy_dparameter"]) == (6, 6, 43)
    for j, name in enumerate(d["parameters"]):
        col = [row[j] for row in d["normalized"]]
        if ".position." in name or ".angles_deg." in name:
            assert col == [None] * 6
        else:
            np.testing.assert_array_equal(col, s.normalized[:, j])


def test_cli_patterns_units_and_damped(capsys, v6, tmp_path):
    code, out, _ = _run(capsys, "--example", "v6-diesel", "--parameters", "mount1.*", "engine.mass", "--json")
    d = json.loads(out)
    assert code == 0 and d["parameters"][0] == "engine.mass" and len(d["parameters"]) == 16
    f = tmp_path / "engine-mm.toml"
    f.write_text(format_toml(v6, units="mm"))
    code, out, _ = _run(capsys, str(f), "--parameters", "mount1.position.z", "--json", "--damped", "--ratio", "2")
    d = json.loads(out)
    si = sensitivities(v6, ParameterSet(v6, ["mount1.position.z"]), ratio=2.0, damped=True)
    assert d["units"] == "mm" and d["parameter_units"] == ["mm"]
    np.testing.assert_allclose(np.array(d["dfrequency_dparameter"])[:, 0], 1e-3 * si.dfrequency[:, 0], rtol=1e-11)
    np.testing.assert_allclose(np.array(d["ddamping_ratio_dparameter"])[:, 0], 1e-3 * si.ddamping_ratio[:, 0],
                               rtol=1e-9)


def test_cli_text_report_and_plots(capsys, tmp_path):
    code, out, _ = _run(capsys, "--example", "v6-diesel-cradle", "--parameters", "cradle.*", "*.rates.lateral",
                        "--plot", str(tmp_path / "s.png"))
    assert code == 0
    assert "d f / d p" in out and "mode 12" in out and "cradle.inertia.xz" in out and "normalized" in out
    assert out.rstrip().splitlines()[-1] == f"wrote {tmp_path / 's.png'}"
    assert (tmp_path / "s.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    code, out, err = _run(capsys, "--example", "v6-diesel", "--json", "--plot", str(tmp_path / "s.svg"))
    assert code == 0 and json.loads(out) and f"wrote {tmp_path / 's.svg'}" in err
    assert "<svg" in (tmp_path / "s.svg").read_text()[:500]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.png", "s.svg"]  # no temporary files left


def test_cli_names_close_modes(capsys, tmp_path):
    f = tmp_path / "square.toml"
    f.write_text(format_toml(square_system()))
    code, out, _ = _run(capsys, str(f), "--json", "--damped")
    d = json.loads(out)
    assert code == 0 and d["close_modes"] == [[1, 2], [5, 6]] and d["damped_close_modes"] == [[1, 2], [5, 6]]
    dfp = np.array(d["dfrequency_dparameter"])
    np.testing.assert_array_equal(dfp[0], dfp[1])  # the group's mean on both
    code, out, _ = _run(capsys, str(f))
    assert "note: modes 1, 2 have one frequency" in out and "note: modes 5, 6 have one frequency" in out


def test_cli_bad_input_exits_2(capsys, tmp_path):
    code, out, err = _run(capsys, "--example", "v6-diesel", "--parameters", "mount1.rates.*", "nothing.here*")
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1 and "'nothing.here*'" in err
    code, out, err = _run(capsys, "--example", "v6-diesel", "--plot", str(tmp_path / "s.pdf"))
    assert code == 2 and ".png or .svg" in err and not (tmp_path / "s.pdf").exists()
    code, _, err = _run(capsys, "--example", "v6-diesel", "--ratio", "0")
    assert code == 2 and "--ratio" in err


def test_never_imports_mujoco():
    import subprocess
    import sys
    code = ("import sys, engsim; from engsim.analysis.sensitivity import sensitivities, select_parameters; "
            "import engsim.report.sensitivity; from engsim.parameters import ParameterSet; "
            "s = engsim.read_input(engsim.example_path('v6-diesel')); "
            "sensitivities(s, ParameterSet(s, select_parameters(s)), damped=True); "
            "assert 'mujoco' not in sys.modules, 'mujoco imported'")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


def test_sensitivities_from_a_kernel_solution_at_hand(cradle):
    """What the optimizer calls at a design it has just solved: the same derivatives without a second solve."""
    from engsim.analysis.sensitivity import sensitivities, sensitivities_from_solution
    ps = ParameterSet(cradle, ["mount1.rates", "cradle1.position", "engine.mass"])
    arrays = ps.to_arrays(ps.as_vector()[None])
    ratios = arrays.static_ratios()
    sol = kernel.solve_batch(arrays, ratio=ratios, keep_matrices=True)
    a = sensitivities_from_solution(arrays, ps, sol, ratio=ratios)
    b = sensitivities(cradle, ps)
    for name in ("dfrequency", "dstatic", "dkinetic_energy"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


#: derivatives_of_solutions does the one-case products on stacks of cases: equal to the one-case path
#: to round-off (a few ulp of the largest entry; 1e-12 of it leaves room for the GEMMs' summation order).
BATCH_RTOL = 1e-12


def test_derivatives_of_many_solutions_are_the_one_case_ones(v6, cradle):
    from engsim.analysis.sensitivity import derivatives_of_solutions, sensitivities_from_solution
    ps = ParameterSet(v6, [n for n in vocabulary(v6) if ".rates." in n or ".angles_deg." in n or
                           ".position." in n or n.startswith("engine.")])
    rng = np.random.default_rng(11)
    v = ps.as_vector()[None] * rng.uniform(0.8, 1.2, (6, len(ps)))  # six designs about the V-6's own
    arrays = ps.to_arrays(v)
    sol = kernel.solve_batch(arrays, ratio=1.5, keep_matrices=True)
    got = derivatives_of_solutions(arrays, ps, sol, ratio=1.5)
    assert len(got) == 6 and sum(g is not None for g in got) == int(sol.ok.sum()) >= 5
    for c, parts in enumerate(got):
        if parts is None:
            continue
        one = arrays.take(np.array([c]))
        ref = sensitivities_from_solution(one, ps, kernel.solve_batch(one, ratio=1.5, keep_matrices=True), ratio=1.5)
        for part, name in zip(parts, ("dfrequency", "dstatic", "dkinetic_energy")):
            want = np.asarray(getattr(ref, name))
            assert part.shape == want.shape
            assert np.max(np.abs(part - want)) <= BATCH_RTOL * np.max(np.abs(want))
    # mounts with rotational rates are left to the one-case path: every case None
    turned = arrays.copy()
    turned.rotational_rates = arrays.rotational_rates + 1e3
    rsol = kernel.solve_batch(turned, ratio=1.5, keep_matrices=True)
    assert derivatives_of_solutions(turned, ps, rsol, ratio=1.5) == [None] * 6

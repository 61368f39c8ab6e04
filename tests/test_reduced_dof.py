"""Bodies with a subset of DOF (``dofs``), point masses, and the singularity test's round-off tolerance.

Expected values are closed forms written here (M and K of a bounce-roll-pitch block on corner springs, the
bounce frequency of a point mass on four springs, the stiff-and-soft block's six frequencies), never the code
under test.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from engsim.analysis import kernel, linear
from engsim.analysis.operating_point import equilibrium
from engsim.analysis.solution import solve
from engsim.errors import EngsimError, InputWarning, ModelError
from engsim.io.toml_input import format_toml, parse_toml
from engsim.model.system import DOF_NAMES, EngineSystem, Mount, RigidBody

DATA = Path(__file__).resolve().parent / "data"
ROOT = Path(__file__).resolve().parents[1]

#: M and K of a few bodies assembled from sums of products of exact binary-ish numbers: round-off of the
#: assembly only (a few eps of the largest entry).
MATRIX_RTOL = 1e-13

#: Frequencies from an eigen-solution of a well-conditioned 3x3 or 1x1 problem: round-off (~1e-15).
FREQ_RTOL = 1e-12

#: The issue's accuracy target for the stiff-and-soft block (its spread is 1e-11).
STIFF_SOFT_RTOL = 1e-5

UP = (0.0, 0.0, 1.0)
AXES_Z = ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0))  # compression along +Z


def _text(body_lines, mounts="") -> str:
    return 'title = "t"\nunits = "SI"\n\n[engine]\n' + body_lines + "\n" + (mounts or _corner_mounts())


def _corner_mounts(k=1000.0):
    out = []
    for i, (x, y) in enumerate([(0.3, 0.2), (0.3, -0.2), (-0.3, 0.2), (-0.3, -0.2)]):
        out.append(f'[[mounts]]\nname = "c{i}"\nposition = [{x}, {y}, 0.0]\nrates = [{k}, {k}, {k}]\n'
                   'angles_deg = [0.0, 0.0, 0.0]\n')
    return "\n".join(out)


def _parse(text):
    return parse_toml(text, path="t.toml")


# ---- parse errors ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("dofs, words", [
    ("[]", "empty"),
    ('["Z", "Z"]', "given twice"),
    ('["Z", "ROLL"]', "unknown DOF 'ROLL'"),
    ('"Z"', "list of DOF names"),
])
def test_bad_dofs_are_one_line_errors(dofs, words):
    text = _text(f"mass = 10.0\ncg = [0.0, 0.0, 0.0]\ndofs = {dofs}\ninertia = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]")
    with pytest.raises(EngsimError) as exc:
        _parse(text)
    msg = str(exc.value)
    assert words in msg and "engine.dofs" in msg and "\n" not in msg


def test_free_rotation_without_inertia_is_refused():
    text = _text('mass = 10.0\ncg = [0.0, 0.0, 0.0]\ndofs = ["Z", "THETAX"]')
    with pytest.raises(EngsimError) as exc:
        _parse(text)
    assert "THETAX" in str(exc.value) and "inertia" in str(exc.value)


def test_point_mass_inertia_is_ignored_with_a_note():
    text = _text('mass = 10.0\ncg = [0.0, 0.0, 0.0]\ndofs = ["X", "Y", "Z"]\n'
                 'inertia = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]')
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        system = _parse(text)
    notes = [w for w in rec if issubclass(w.category, InputWarning) and "ignored" in str(w.message)]
    assert len(notes) == 1 and "engine.inertia" in str(notes[0].message)
    assert system.body.dofs == ("X", "Y", "Z")
    assert np.all(system.body.inertia_array == 0.0)


def test_partial_inertia_needs_only_the_free_block():
    # THETAX free alone: a tensor with zero moments about Y and Z (no rigid body has it; allowed here)
    body = RigidBody(mass=5.0, inertia=[[2.0, 0, 0], [0, 0, 0], [0, 0, 0]], dofs=("THETAX", "Z"))
    assert body.dofs == ("Z", "THETAX")  # stored in DOF_NAMES order
    with pytest.raises(ModelError, match="free rotations"):
        RigidBody(mass=5.0, inertia=[[2.0, 0, 0], [0, 0, 0], [0, 0, 0]], dofs=("THETAX", "THETAY"))
    with pytest.raises(ModelError, match="A \\+ B >= C"):  # all three free: the rigid-body rule
        RigidBody(mass=5.0, inertia=np.diag([1.0, 1.0, 3.0]))


# ---- closed forms --------------------------------------------------------------------------------------------

def _bounce_system(m=40.0, k=25000.0):
    body = RigidBody(mass=m, cg=(0.1, -0.2, 0.3), dofs=("Z",))  # a point mass: no inertia
    mounts = [Mount(name=f"s{i}", position=(x, y, 0.0), rates=(k, 0.3 * k, 0.2 * k), axes=AXES_Z)
              for i, (x, y) in enumerate([(0.5, 0.4), (0.5, -0.4), (-0.6, 0.4), (-0.6, -0.4)])]
    return EngineSystem(body=body, mounts=mounts)


def test_bounce_only_body_on_four_springs():
    m, k = 40.0, 25000.0
    sol = solve(_bounce_system(m, k))
    f = math.sqrt(4 * k / m) / (2 * math.pi)
    assert sol.frequencies_hz.shape == (1,)
    assert abs(sol.frequencies_hz[0] / f - 1) < FREQ_RTOL
    assert sol.dof_names == ("engine.Z",)
    # the static deflection: six long, held entries exactly 0, z = -m g ratio / (4 k)
    x = sol.static.cg
    assert x.shape == (6,) and np.all(x[[0, 1, 3, 4, 5]] == 0.0)
    assert abs(x[2] / (-m * 9.8 * 1.4 / (4 * k)) - 1) < FREQ_RTOL


def _brp_block():
    return parse_toml((DATA / "reduced_block.toml").read_text(), path=str(DATA / "reduced_block.toml"))


def test_bounce_roll_pitch_block_matrices_and_frequencies():
    s = _brp_block()
    m, ixx, iyy = 100.0, 2.0, 3.0
    corners = [(0.4, 0.3, 20000.0), (0.4, -0.3, 20000.0), (-0.5, 0.3, 25000.0), (-0.5, -0.3, 25000.0)]
    # a corner's vertical motion: w = z + thetax * y - thetay * x  (theta x r, z component)
    k = np.zeros((3, 3))
    for x, y, kz in corners:
        g = np.array([1.0, y, -x])
        k += kz * np.outer(g, g)
    mm = np.diag([m, ixx, iyy])
    assert np.abs(linear.mass_matrix(s) - mm).max() <= MATRIX_RTOL * np.abs(mm).max()
    assert np.abs(linear.stiffness_matrix(s) - k).max() <= MATRIX_RTOL * np.abs(k).max()
    sol = solve(s)
    lam = np.sort(np.linalg.eigvals(np.linalg.solve(mm, k)).real)
    assert np.allclose(sol.modes.omega2, lam, rtol=FREQ_RTOL, atol=0)
    assert sol.dof_names == ("engine.Z", "engine.THETAX", "engine.THETAY")
    assert sol.kinetic_energy_percent.shape == (3, 3)
    assert sol.engine_reduced_reason is not None


def test_reduced_matches_stiff_guides():
    """A 6-DOF body whose held DOF are restrained by guide springs k_g approaches the reduced result as k_g
    grows: the soft frequencies' error falls like 1 / k_g (a property check)."""
    # corners with lateral and fore-aft rates below the C.G.: the held X, Y couple with the free rotations
    b = RigidBody(mass=100.0, inertia=np.diag([2.0, 3.0, 0.0]), dofs=("Z", "THETAX", "THETAY"))
    mounts = tuple(Mount(name=f"c{i}", position=(x, y, -0.1), rates=(kz, 3000.0, 2000.0), axes=AXES_Z)
                   for i, (x, y, kz) in enumerate([(0.4, 0.3, 2e4), (0.4, -0.3, 2e4), (-0.5, 0.3, 2.5e4),
                                                   (-0.5, -0.3, 2.5e4)]))
    s = EngineSystem(body=b, mounts=mounts)
    reduced = solve(s).frequencies_hz
    errors = []
    for kg in (1e8, 1e10):
        full = RigidBody(mass=b.mass, inertia=np.diag([2.0, 3.0, 1.5]), cg=b.cg)
        guides = [Mount(name="gx", position=b.cg, rates=(kg, kg, 0.0), axes=((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))),
                  Mount(name="grz1", position=(0.0, 1.0, 0.0), rates=(kg, 0.0, 0.0),
                        axes=((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))),
                  Mount(name="grz2", position=(0.0, -1.0, 0.0), rates=(kg, 0.0, 0.0),
                        axes=((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)))]
        sys6 = EngineSystem(body=full, mounts=tuple(s.mounts) + tuple(guides))
        f6 = solve(sys6).frequencies_hz[:3]
        errors.append(np.abs(f6 / reduced - 1).max())
    assert 0 < errors[0] < 1e-3 and errors[1] < errors[0] / 50


def test_two_body_reduced_file_outputs():
    path = DATA / "reduced_vehicle.toml"
    s = parse_toml(path.read_text(), path=str(path))
    assert s.n_dof == 10 and s.n_coordinates == 18 and s.is_reduced
    sol = solve(s)
    assert sol.modes.vectors.shape == (10, 10) and sol.mass_matrix.shape == (10, 10)
    bodies = sol.static.bodies
    assert bodies.shape == (3, 6)
    assert np.all(bodies[1, [0, 1, 5]] == 0.0) and np.all(bodies[2, [0, 1, 3, 4, 5]] == 0.0)
    # the static deflection balances gravity on the free DOF: K_static x = f (independent solve here)
    ratio = 1.4
    f = np.zeros(18)
    for i, b in enumerate(s.all_bodies):
        f[6 * i + 2] = -b.mass * s.gravity
    x = np.linalg.solve(linear.stiffness_matrix(s) / ratio, s.restrict(f))
    assert np.allclose(s.restrict(sol.static.x), x, rtol=1e-12, atol=1e-15)
    # the batch kernel and the single-system path agree
    batch = kernel.solve_batch(kernel.SystemArrays.from_system(s), forces=True)
    assert np.allclose(batch.omega2[0], sol.modes.omega2, rtol=1e-12, atol=0)
    # static: held entries stay 0 in the equilibrium too
    op = equilibrium(s, "brake")
    assert op.converged
    d = op.displacement.reshape(3, 6)
    assert np.all(d[1, [0, 1, 5]] == 0.0) and np.all(d[2, [0, 1, 3, 4, 5]] == 0.0)


def test_toml_round_trip_keeps_dofs():
    path = DATA / "reduced_vehicle.toml"
    s = parse_toml(path.read_text(), path=str(path))
    text = format_toml(s)
    assert 'dofs = ["Z", "THETAX", "THETAY"]' in text and 'dofs = ["Z"]' in text
    back = parse_toml(text, path="back.toml")
    assert back == s


def test_legacy_writer_refuses_reduced_bodies():
    from engsim.io.legacy import format_legacy
    with pytest.raises(ModelError, match="all six DOF"):
        format_legacy(_bounce_system())


# ---- the singularity test --------------------------------------------------------------------------------------

def _block(stiff=True, zrate=50.0):
    b = RigidBody(mass=100.0, inertia=np.eye(3))
    ms = [Mount(name=f"c{i}", position=(sx * 0.3, sy * 0.3, 0.0), rates=(50.0, 50.0, zrate))
          for i, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)])]
    if stiff:
        ms.append(Mount(name="stiff", position=(0.0, 0.0, 0.0), rates=(0.0, 0.0, 1e13)))
    return EngineSystem(body=b, mounts=ms)


def test_stiff_and_soft_block_solves_with_every_frequency():
    sol = solve(_block())
    # closed forms: X, Y: 4 * 50 / 100; Z: (4 * 50 + 1e13) / 100; THETAX, THETAY: 4 * 50 * 0.3^2 / 1;
    # THETAZ: 4 * (50 + 50) * 0.3^2 / 1 (the corners at z = 0 and angles 0: rates along X, Y, Z)
    omega2 = np.sort([2.0, 2.0, (200.0 + 1e13) / 100.0, 18.0, 18.0, 36.0])
    f = np.sqrt(omega2) / (2 * math.pi)
    assert np.all(np.abs(sol.frequencies_hz / f - 1) < STIFF_SOFT_RTOL)
    linear.check_system(_block())  # the readers' check accepts it too


def test_free_block_is_refused_naming_the_free_direction():
    with pytest.raises(ModelError) as exc:
        solve(_block(stiff=False, zrate=0.0))
    msg = str(exc.value)
    assert "singular" in msg
    assert any(f"mostly {d})" in msg for d in ("Z", "THETAX", "THETAY"))


# ---- commands ------------------------------------------------------------------------------------------------

def _engsim(*argv):
    return subprocess.run([sys.executable, "-m", "engsim", *argv], capture_output=True, text=True, cwd=ROOT,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})


def test_solve_json_of_a_reduced_file():
    out = _engsim("solve", str(DATA / "reduced_block.toml"), "--json")
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert d["dof_names"] == ["engine.Z", "engine.THETAX", "engine.THETAY"]
    assert d["elastic_center"] is None and d["torque_roll_axis"] is None
    assert len(d["static_deflection"]["cg"]) == 6 and d["static_deflection"]["cg"][0] == 0.0
    assert any("not six" in n for n in d["notes"])


def test_commands_that_do_not_handle_reduced_bodies_refuse_in_one_line():
    out = _engsim("interactive", str(DATA / "reduced_block.toml"))
    assert out.returncode == 2
    assert "fewer than six DOF" in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1


def test_orders_and_excitation_handle_reduced_bodies():
    """orders and excitation no longer refuse a reduced body: without a [crank_train] they name the missing
    table (exit 2, one line), not the body's dofs (tests/test_orders_reduced.py runs them on a crank train)."""
    for command in (["orders"], ["excitation", "--rpm", "3000"]):
        out = _engsim(*command, str(DATA / "reduced_block.toml"))
        assert out.returncode == 2, command
        assert "no [crank_train]" in out.stderr and "fewer than six" not in out.stderr, out.stderr
        assert len(out.stderr.strip().splitlines()) == 1


def test_full_systems_unchanged_dof_names():
    s = _bounce_system()
    full = EngineSystem(body=RigidBody(mass=1.0, inertia=np.eye(3)), mounts=s.mounts)
    assert full.n_dof == 6 and not full.is_reduced and full.dof_names == tuple(f"engine.{d}" for d in DOF_NAMES)
    x = np.arange(6.0)
    assert full.expand(x) is x or np.array_equal(full.expand(x), x)


def test_stiff_and_soft_block_turned_keeps_its_frequencies():
    """The same block with every mount turned by one rotation (the inertia is isotropic): the frequencies are
    invariant; the stiff mount's 1e13 N/m then puts round-off of ~1e13 * eps into the soft directions' entries
    of K (2e-3 N/m against 200 N/m), which the 1e-5 target allows."""
    from engsim.model.orientation import mount_rotation
    ang = (23.0, -41.0, 67.0)
    r = mount_rotation(ang)
    b = RigidBody(mass=100.0, inertia=np.eye(3))
    ms = [Mount(name=f"c{i}", position=tuple(r @ np.array((sx * 0.3, sy * 0.3, 0.0))), rates=(50.0, 50.0, 50.0),
                angles_deg=ang) for i, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)])]
    ms.append(Mount(name="stiff", position=(0.0, 0.0, 0.0), rates=(1e13, 0.0, 0.0),
                    axes=(tuple(r[:, 2]), tuple(r[:, 0]))))
    sol = solve(EngineSystem(body=b, mounts=ms))
    f = np.sqrt(np.sort([2.0, 2.0, (200.0 + 1e13) / 100.0, 18.0, 18.0, 36.0])) / (2 * math.pi)
    assert np.all(np.abs(sol.frequencies_hz / f - 1) < STIFF_SOFT_RTOL)


#: A harmonic solve of a 1x1 system against its closed form: round-off only.
QUARTER_CAR_RTOL = 1e-12


def test_bounce_only_body_on_four_corners_is_the_quarter_car():
    """The same base input under every corner of a bounce-only body: z_body / z_road is the quarter car's
    (k + i w c) / (k - w^2 m / 4 + i w c), each corner carrying a quarter of the mass."""
    from engsim.analysis.frf import BaseInput, frequency_response
    m, k, c = 400.0, 30000.0, 1500.0
    body = RigidBody(mass=m, cg=(0.0, 0.0, 0.3), dofs=("Z",))
    mounts = [Mount(name=f"w{i}", position=(x, y, 0.0), rates=(k, 0.0, 0.0), viscous=(c, 0.0, 0.0), axes=AXES_Z)
              for i, (x, y) in enumerate([(1.3, 0.75), (1.3, -0.75), (-1.4, 0.75), (-1.4, -0.75)])]
    system = EngineSystem(body=body, mounts=mounts)
    f = np.array([0.5, 1.0, 1.37, 2.0, 5.0, 12.0])
    resp = frequency_response(system, [BaseInput(mount=mt.name) for mt in mounts], f)
    w = 2 * np.pi * f
    quarter = (k + 1j * w * c) / (k - w ** 2 * m / 4 + 1j * w * c)
    z = resp.cg[:, 2]
    assert np.all(np.abs(z / quarter - 1) < QUARTER_CAR_RTOL)
    assert np.all(resp.cg[:, [0, 1, 3, 4, 5]] == 0)

"""Several bodies in the input files: TOML [[bodies]] and a mount's between,
the legacy writer's one-body limit, the bundled example v6-diesel-cradle."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest
import scipy.linalg

import engsim
from systems import random_inertia
from engsim.cli import main
from engsim.errors import InputError, InputWarning, OptionError
from engsim.io import format_legacy, format_toml, parse_legacy, parse_toml, write_input
from engsim import read_input
from engsim.model.orientation import mount_rotation
from engsim.model.system import EngineSystem, Mount, RigidBody

# An engine on three mounts on a cradle, the cradle on four mounts on ground, in SI.
SI_TEXT = """title = "engine on a cradle"
gravity = 9.8

[engine]
mass = 200.0
cg = [0.0, 0.0, 0.5]
inertia = [[10.0, 0.0, 0.0], [0.0, 8.0, 0.0], [0.0, 0.0, 12.0]]

[[bodies]]
name = "cradle"
mass = 30.0
cg = [0.0125, 0.0, 0.2]
inertia = [[3.0, 0.0, 0.5], [0.0, 2.0, 0.0], [0.5, 0.0, 4.5]]

[[mounts]]
name = "left"
between = ["cradle", "engine"]
position = [0.3, -0.25, 0.4]
rates = [200000.0, 100000.0, 100000.0]
angles_deg = [0.0, -45.0, 0.0]
viscous = [50.0, 60.0, 70.0]
structural = [10000.0, 20000.0, 30000.0]

[[mounts]]
name = "right"
between = ["cradle", "engine"]
position = [0.3, 0.25, 0.4]
rates = [200000.0, 100000.0, 100000.0]
angles_deg = [0.0, 45.0, 0.0]

[[mounts]]
name = "rear"
between = ["cradle", "engine"]
position = [-0.4, 0.0, 0.45]
rates = [150000.0, 80000.0, 60000.0]

[[mounts]]
name = "c1"
between = ["ground", "cradle"]
position = [0.5, -0.4, 0.2]
rates = [300000.0, 400000.0, 600000.0]

[[mounts]]
name = "c2"
between = ["ground", "cradle"]
position = [0.5, 0.4, 0.2]
rates = [300000.0, 400000.0, 600000.0]

[[mounts]]
name = "c3"
between = ["ground", "cradle"]
position = [-0.5, -0.4, 0.2]
rates = [300000.0, 400000.0, 600000.0]

[[mounts]]
name = "c4"
between = ["ground", "cradle"]
position = [-0.5, 0.4, 0.2]
rates = [300000.0, 400000.0, 600000.0]
"""

# The same system in mm, N/mm, N*s/mm, kg*mm^2, numbers converted by hand.
MM_TEXT = """title = "engine on a cradle"
units = "mm"
gravity = 9.8

[engine]
mass = 200.0
cg = [0.0, 0.0, 500.0]
inertia = [[10.0e6, 0.0, 0.0], [0.0, 8.0e6, 0.0], [0.0, 0.0, 12.0e6]]

[[bodies]]
name = "cradle"
mass = 30.0
cg = [12.5, 0.0, 200.0]
inertia = [[3.0e6, 0.0, 0.5e6], [0.0, 2.0e6, 0.0], [0.5e6, 0.0, 4.5e6]]

[[mounts]]
name = "left"
between = ["cradle", "engine"]
position = [300.0, -250.0, 400.0]
rates = [200.0, 100.0, 100.0]
angles_deg = [0.0, -45.0, 0.0]
viscous = [0.05, 0.06, 0.07]
structural = [10.0, 20.0, 30.0]

[[mounts]]
name = "right"
between = ["cradle", "engine"]
position = [300.0, 250.0, 400.0]
rates = [200.0, 100.0, 100.0]
angles_deg = [0.0, 45.0, 0.0]

[[mounts]]
name = "rear"
between = ["cradle", "engine"]
position = [-400.0, 0.0, 450.0]
rates = [150.0, 80.0, 60.0]

[[mounts]]
name = "c1"
between = ["ground", "cradle"]
position = [500.0, -400.0, 200.0]
rates = [300.0, 400.0, 600.0]

[[mounts]]
name = "c2"
between = ["ground", "cradle"]
position = [500.0, 400.0, 200.0]
rates = [300.0, 400.0, 600.0]

[[mounts]]
name = "c3"
between = ["ground", "cradle"]
position = [-500.0, -400.0, 200.0]
rates = [300.0, 400.0, 600.0]

[[mounts]]
name = "c4"
between = ["ground", "cradle"]
position = [-500.0, 400.0, 200.0]
rates = [300.0, 400.0, 600.0]
"""


def expected_system() -> EngineSystem:
    """SI_TEXT written out with the model API (values typed in, not computed)."""
    cm, em = ("cradle", "engine"), ("ground", "cradle")
    return EngineSystem(
        body=RigidBody(mass=200.0, inertia=((10.0, 0.0, 0.0), (0.0, 8.0, 0.0), (0.0, 0.0, 12.0)), cg=(0.0, 0.0, 0.5)),
        bodies=(RigidBody(mass=30.0, inertia=((3.0, 0.0, 0.5), (0.0, 2.0, 0.0), (0.5, 0.0, 4.5)),
                          cg=(0.0125, 0.0, 0.2), name="cradle"),),
        mounts=(Mount(position=(0.3, -0.25, 0.4), rates=(2e5, 1e5, 1e5), angles_deg=(0.0, -45.0, 0.0),
                      viscous=(50.0, 60.0, 70.0), structural=(1e4, 2e4, 3e4), name="left", between=cm),
                Mount(position=(0.3, 0.25, 0.4), rates=(2e5, 1e5, 1e5), angles_deg=(0.0, 45.0, 0.0),
                      name="right", between=cm),
                Mount(position=(-0.4, 0.0, 0.45), rates=(1.5e5, 8e4, 6e4), name="rear", between=cm),
                Mount(position=(0.5, -0.4, 0.2), rates=(3e5, 4e5, 6e5), name="c1", between=em),
                Mount(position=(0.5, 0.4, 0.2), rates=(3e5, 4e5, 6e5), name="c2", between=em),
                Mount(position=(-0.5, -0.4, 0.2), rates=(3e5, 4e5, 6e5), name="c3", between=em),
                Mount(position=(-0.5, 0.4, 0.2), rates=(3e5, 4e5, 6e5), name="c4", between=em)),
        gravity=9.8, title="engine on a cradle")


def line_of(text: str, start: str, nth: int = 0) -> int:
    """1-based number of the ``nth`` line of ``text`` that starts with ``start``."""
    hits = [i + 1 for i, ln in enumerate(text.splitlines()) if ln.startswith(start)]
    return hits[nth]


# ---- parsing -------------------------------------------------------------------------

def test_bodies_and_between_parse_to_the_expected_model():
    s = parse_toml(SI_TEXT, path="si.toml")
    assert s == expected_system()
    assert s.body_names == ("engine", "cradle") and s.n_dof == 12
    assert s.topology == ((1, 0),) * 3 + ((-1, 1),) * 4


def test_mm_units_scale_bodies_exactly():
    # 1 mm = 1e-3 m, 1 N/mm = 1e3 N/m, 1 N*s/mm = 1e3 N*s/m, 1 kg*mm^2 = 1e-6 kg*m^2. The
    # reader shifts the decimal point of the number as written, so 12.5 mm is the double
    # nearest 0.0125 m and 0.05 N*s/mm is 50.0 N*s/m: the files are equal, exactly.
    mm = parse_toml(MM_TEXT, path="mm.toml")
    assert mm == expected_system()
    cradle = mm.get_body("cradle")
    assert cradle.cg == (0.0125, 0.0, 0.2)
    assert cradle.inertia[0] == (3.0, 0.0, 0.5)
    assert mm.mounts[0].viscous == (50.0, 60.0, 70.0) and mm.mounts[0].structural == (1e4, 2e4, 3e4)


def test_body_weight_products_of_inertia_and_principal_axes():
    text = SI_TEXT.replace('name = "cradle"\nmass = 30.0', 'name = "cradle"\nweight = 294.0').replace(
        "inertia = [[3.0, 0.0, 0.5], [0.0, 2.0, 0.0], [0.5, 0.0, 4.5]]",
        "products_of_inertia = [[3.0, 0.0, -0.5], [0.0, 2.0, 0.0], [-0.5, 0.0, 4.5]]")
    s = parse_toml(text)
    # mass = weight / gravity = 294 / 9.8 = 30: one rounded division of a rounded 9.8, within 1e-15
    ONE_DIVISION_RTOL = 1e-15
    assert s.bodies[0].mass == pytest.approx(30.0, rel=ONE_DIVISION_RTOL)
    assert s.bodies[0].inertia == expected_system().bodies[0].inertia  # opposite off-diagonal signs
    # a diagonal inertia: its principal axes are X, Y, Z -- no warning; tilted ones warn at their line
    diag = SI_TEXT.replace("[[3.0, 0.0, 0.5], [0.0, 2.0, 0.0], [0.5, 0.0, 4.5]]",
                           "[[3.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 4.5]]\n"
                           "principal_axes_angles_deg = [[0.0, 90.0, 90.0], [90.0, 0.0, 90.0], [90.0, 90.0, 0.0]]")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert parse_toml(diag).bodies[0].principal_angles_deg[0] == (0.0, 90.0, 90.0)
    tilted = diag.replace("[[0.0, 90.0, 90.0], [90.0, 0.0, 90.0]", "[[5.0, 85.0, 90.0], [95.0, 5.0, 90.0]")
    with pytest.warns(InputWarning, match=rf"x\.toml:{line_of(tilted, 'principal_axes')}: .* by 5\.00 deg"):
        parse_toml(tilted, path="x.toml")


def test_files_without_bodies_mean_what_they_meant(v6):
    # no [[bodies]], no between: one body called engine, every mount from ground to it
    assert v6.body_names == ("engine",) and v6.bodies == ()
    assert all(m.between == ("ground", "engine") for m in v6.mounts)
    text = format_toml(v6)
    assert "between" not in text and "[[bodies]]" not in text and "name = \"engine\"" not in text
    # a mount without between next to mounts with one is ground -> engine
    s = parse_toml(SI_TEXT.replace('name = "rear"\nbetween = ["cradle", "engine"]\n', 'name = "rear"\n'))
    assert s.mounts[2].between == ("ground", "engine")


def test_engine_may_be_renamed():
    text = SI_TEXT.replace("[engine]\n", '[engine]\nname = "motor"\n').replace('"engine"]', '"motor"]')
    s = parse_toml(text)
    assert s.body_names == ("motor", "cradle") and s.mounts[0].between == ("cradle", "motor")
    assert parse_toml(format_toml(s)) == s


# ---- round trips ---------------------------------------------------------------------

@pytest.mark.parametrize("units", ["SI", "mm"])
def test_round_trip_exact(units, v6):
    example = read_input(engsim.example_path("v6-diesel-cradle"))
    for s in (expected_system(), example, v6):
        text = format_toml(s, units=units)
        back = parse_toml(text)
        assert back == s, units
        assert format_toml(back, units=units) == text
    text = format_toml(expected_system(), units=units)
    # between only where it is not the default; the bodies after the engine, before the mounts
    assert text.count("between = ") == 7 and text.index("[[bodies]]") < text.index("[[mounts]]")


def _random_system(rng) -> EngineSystem:
    """Values with 17 significant digits, where a decimal shift by multiplying with 1e-3 is not exact."""
    def spd(scale):
        return random_inertia(rng, 3 * scale)

    def mount(i, between, z):
        return Mount(position=rng.uniform(-0.6, 0.6, 3) * (1, 1, 0) + (0, 0, z), rates=rng.uniform(1e4, 1e6, 3),
                     angles_deg=rng.uniform(-180, 180, 3), viscous=rng.uniform(0, 200, 3),
                     structural=rng.uniform(0, 5e4, 3), name=f"m{i}", between=between)

    mounts = [mount(i, ("cradle", "engine"), rng.uniform(0.3, 0.5)) for i in range(4)]
    mounts += [mount(i + 4, ("ground", "cradle"), rng.uniform(0.1, 0.3)) for i in range(4)]
    return EngineSystem(body=RigidBody(mass=rng.uniform(100, 300), inertia=spd(3.0), cg=rng.uniform(-1, 1, 3)),
                        bodies=(RigidBody(mass=rng.uniform(10, 50), inertia=spd(0.5), cg=rng.uniform(-1, 1, 3),
                                          name="cradle"),),
                        mounts=tuple(mounts), gravity=9.81, title="random")


def test_round_trip_exact_random_values():
    rng = np.random.default_rng(7)
    for _ in range(20):
        s = _random_system(rng)
        for units in ("SI", "mm"):
            assert parse_toml(format_toml(s, units=units)) == s, units


def test_legacy_files_keep_their_cradle_data_through_toml(v6):
    # legacy -> TOML (SI and mm) -> legacy: the same text, the cradle still unmodelled [[cradle]]
    legacy = format_legacy(v6)
    for units in ("SI", "mm"):
        toml = format_toml(v6, units=units)
        assert toml.count("[[cradle]]") == 6 and "[[bodies]]" not in toml
        back = parse_toml(toml)
        assert back.n_bodies == 1 and back.cradle == v6.cradle
        assert format_legacy(back) == legacy


# ---- the legacy writer holds one body ------------------------------------------------

def test_legacy_writer_refuses_several_bodies(tmp_path, capsys):
    s = expected_system()
    with pytest.raises(OptionError) as info:
        format_legacy(s)
    msg = str(info.value)
    assert "\n" not in msg and "legacy format holds one body" in msg and "engine, cradle" in msg
    out = tmp_path / "OUT.2"
    with pytest.raises(OptionError):
        write_input(s, out)
    assert not out.exists()
    src = tmp_path / "two.toml"
    src.write_text(SI_TEXT)
    assert main(["convert", str(src), "-o", str(out)]) == 2
    _, err = capsys.readouterr()
    assert err.count("\n") == 1 and "legacy format holds one body" in err and "Traceback" not in err
    assert not out.exists()


# ---- bad input: InputError with file, line, field and a hint -------------------------

def _add_body(name, extra=""):
    return lambda t: t.replace("\n[[mounts]]", f'\n[[bodies]]\nname = "{name}"{extra}\nmass = 5.0\ncg = [0.0, 0.0, 0.1]\n'
                               "inertia = [[0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]]\n\n[[mounts]]", 1)


# case: (edit of SI_TEXT, field, start of the line the error points at, message pattern)
BAD = {
    "unknown body in between": (lambda t: t.replace('["cradle", "engine"]', '["cradel", "engine"]', 1),
                                "mounts[0].between", 'between = ["cradel"', r"unknown body 'cradel'"),
    "duplicate body names": (_add_body("cradle", "  # again"), "bodies[1].name", 'name = "cradle"  # again',
                             r"duplicate body name 'cradle' \(first on line 10\)"),
    "body named like the engine": (lambda t: t.replace('name = "cradle"', 'name = "engine"'), "bodies[0].name",
                                   'name = "engine"', r"duplicate body name 'engine'"),
    "body named ground": (lambda t: t.replace('name = "cradle"', 'name = "ground"'), "bodies[0].name",
                          'name = "ground"', r"cannot be called 'ground'"),
    "body with a bad name": (lambda t: t.replace('name = "cradle"', 'name = "my cradle"'), "bodies[0].name",
                             'name = "my cradle"', r"body name must be a word"),
    "body without mounts": (_add_body("bracket"), "bodies[1].name", 'name = "bracket"',
                            r"body 'bracket' has no mount"),
    "engine without mounts": (lambda t: t.replace('["cradle", "engine"]', '["ground", "cradle"]'), "engine",
                              "[engine]", r"body 'engine' has no mount"),
    "body without a name": (lambda t: t.replace('[[bodies]]\nname = "cradle"\n', "[[bodies]]\n"), "bodies[0].name",
                            "[[bodies]]", r"missing key 'name'"),
    "body unknown key": (lambda t: t.replace("mass = 30.0", "mas = 30.0"), "bodies[0].mas", "mas = 30.0",
                         r"unknown key 'mas'"),
    "body without mass": (lambda t: t.replace("mass = 30.0\n", ""), "bodies[0].mass", "[[bodies]]",
                          r"exactly one of 'mass'"),
    "body negative mass": (lambda t: t.replace("mass = 30.0", "mass = -30.0"), "bodies[0].mass", "mass = -30.0",
                           r"mass must be positive"),
    "body cg shape": (lambda t: t.replace("cg = [0.0125, 0.0, 0.2]", "cg = [0.0125, 0.2]"), "bodies[0].cg",
                      "cg = [0.0125, 0.2]", r"expected shape \(3,\)"),
    "body inertia not positive definite": (lambda t: t.replace("[[3.0, 0.0, 0.5], [0.0, 2.0, 0.0], [0.5, 0.0, 4.5]]",
                                                               "[[3.0, 0.0, 5.0], [0.0, 2.0, 0.0], [5.0, 0.0, 4.5]]"),
                                           "bodies[0].inertia", "inertia = [[3.0, 0.0, 5.0]", r"not positive definite"),
    "bodies not an array of tables": (lambda t: t.replace("[[bodies]]", "[bodies]"), "bodies", "[bodies]",
                                      r"array of tables"),
    "between one name": (lambda t: t.replace('["cradle", "engine"]', '["cradle"]', 1), "mounts[0].between",
                         'between = ["cradle"]', r"between must be two names"),
    "between not strings": (lambda t: t.replace('["cradle", "engine"]', '["cradle", 3]', 1), "mounts[0].between",
                            'between = ["cradle", 3]', r"between must be two names"),
    "between a string": (lambda t: t.replace('["cradle", "engine"]', '"cradle"', 1), "mounts[0].between",
                         'between = "cradle"', r"between must be two names"),
    "ground carried": (lambda t: t.replace('["cradle", "engine"]', '["cradle", "ground"]', 1), "mounts[0].between",
                       'between = ["cradle", "ground"]', r"carried side of a mount cannot be ground"),
    "body on itself": (lambda t: t.replace('["cradle", "engine"]', '["engine", "engine"]', 1), "mounts[0].between",
                       'between = ["engine", "engine"]', r"cannot join 'engine' to itself"),
    "renamed engine, between names engine": (lambda t: t.replace("[engine]\n", '[engine]\nname = "motor"\n'),
                                             "mounts[0].between", 'between = ["cradle", "engine"]',
                                             r"unknown body 'engine'"),
    "nothing on ground": (lambda t: t.replace('["ground", "cradle"]', '["cradle", "engine"]'), "mounts",
                          "[[mounts]]", r"stiffness matrix is singular"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_bodies_input(case, tmp_path):
    edit, fld, line_start, pattern = BAD[case]
    text = edit(SI_TEXT)
    assert text != SI_TEXT
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        read_input(path)
    err = info.value
    msg = str(err)
    assert "\n" not in msg and re.search(pattern, msg), msg
    assert err.path == str(path) and err.field == fld, msg
    assert err.line == line_of(text, line_start), msg
    assert msg.startswith(f"{path}:{err.line}: {fld}: ") and ";" in msg  # a hint follows


@pytest.mark.parametrize("case", ["unknown body in between", "body without mounts", "duplicate body names",
                                  "between not strings"])
def test_bad_bodies_input_via_cli(case, tmp_path, capsys):
    edit, fld, line_start, pattern = BAD[case]
    text = edit(SI_TEXT)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert main(["solve", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"error: {path}:{line_of(text, line_start)}: {fld}: ") and re.search(pattern, err), err


# ---- the bundled example --------------------------------------------------------------

def _independent_matrices(s):
    """(M, K) of an n-body system assembled here from the mount definition, not by engsim.analysis.

    A mount at p between base b and carried body c deflects by u = T(p - cg_c) x_c - T(p - cg_b) x_b,
    T(r) = [I, -skew(r)] (ground contributes nothing); it adds G^T Q diag(rates) Q^T G to K.
    """
    names = s.body_names
    n = 6 * len(names)
    m = np.zeros((n, n))
    for i, b in enumerate(s.all_bodies):
        m[6 * i:6 * i + 3, 6 * i:6 * i + 3] = b.mass * np.eye(3)
        m[6 * i + 3:6 * i + 6, 6 * i + 3:6 * i + 6] = b.inertia
    k = np.zeros((n, n))

    def t(r):
        x, y, z = r
        return np.hstack([np.eye(3), -np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])])

    for mt in s.mounts:
        g = np.zeros((3, n))
        for side, sign in ((mt.carried, 1.0), (mt.base, -1.0)):
            if side != "ground":
                j = names.index(side)
                g[:, 6 * j:6 * j + 6] += sign * t(np.subtract(mt.position, s.all_bodies[j].cg))
        q = mount_rotation(mt.angles_deg)
        k += g.T @ q @ np.diag(mt.rates) @ q.T @ g
    return m, k


def test_example_v6_diesel_cradle(v6):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the engine's principal axes agree with its inertia, as in INPUT.2
        s = read_input(engsim.example_path("v6-diesel-cradle"))
    assert s.n_bodies == 2 and s.body_names == ("engine", "cradle") and s.n_mounts == 10
    assert engsim.example_path("v6-diesel-cradle", "geometry").read_bytes() == \
        engsim.example_path("v6-diesel", "geometry").read_bytes()
    # the thesis engine and its mounts, unchanged, now on the cradle
    assert s.body == v6.body and s.cradle == ()
    for a, b in zip(s.mounts[:4], v6.mounts):
        assert a.between == ("cradle", "engine") and a.name == b.name
        assert (a.position, a.rates, a.angles_deg, a.viscous, a.structural) == \
               (b.position, b.rates, b.angles_deg, b.viscous, b.structural)
    # the thesis cradle mounts: its positions, its X Y Z rates along X Y Z
    for i, (a, c) in enumerate(zip(s.mounts[4:], v6.cradle)):
        assert a.name == f"cradle{i + 1}" and a.between == ("ground", "cradle")
        assert a.position == c.position and a.rates == c.stiffness[:3] and a.angles_deg == (0.0, 0.0, 0.0)
        np.testing.assert_array_equal(a.stiffness_tensor, np.diag(c.stiffness[:3]))
    # the assumed cradle: 35 kg tube frame, C.G. between its mounts and below the engine's
    cradle = s.get_body("cradle")
    assert cradle.mass == 35.0 and cradle.cg[2] < s.body.cg[2]
    cpos = np.array([c.position for c in v6.cradle])
    assert np.all(cpos.min(0)[:2] < cradle.cg[:2]) and np.all(cradle.cg[:2] < cpos.max(0)[:2])
    # K positive definite; engine modes where the thesis has them, the cradle's well above
    m, k = _independent_matrices(s)
    assert np.linalg.eigvalsh(k).min() > 0
    f = np.sqrt(scipy.linalg.eigh(k, m, eigvals_only=True)) / (2 * np.pi)
    assert np.all((3.0 < f[:6]) & (f[:6] < 20.0)) and np.all((30.0 < f[6:]) & (f[6:] < 100.0)), f
    # the frequencies the README states for the example (rounded as printed there)
    assert np.round(f[:6], 2).tolist() == [4.26, 5.14, 6.66, 9.25, 10.65, 14.77]
    assert np.round(f[6:], 1).tolist() == [36.7, 42.3, 47.6, 54.1, 70.1, 72.6]


def test_readme_several_bodies_snippet_is_the_example():
    import tomllib
    from pathlib import Path
    page = (Path(__file__).resolve().parents[1] / "docs" / "input.md").read_text()
    section = page.split("### Several bodies: `[[bodies]]` and `between`", 1)[1]
    snippet = tomllib.loads(re.search(r"```toml\n(.*?)```", section, re.S).group(1))
    s = read_input(engsim.example_path("v6-diesel-cradle"))
    body = snippet["bodies"][0]
    cradle = s.get_body(body["name"])
    assert (body["mass"], tuple(body["cg"]), tuple(map(tuple, body["inertia"]))) == \
           (cradle.mass, cradle.cg, cradle.inertia)
    by_name = {m.name: m for m in s.mounts}
    for md in snippet["mounts"]:
        m = by_name[md["name"]]
        assert tuple(md["between"]) == m.between and tuple(md["position"]) == m.position
        assert tuple(md["rates"]) == m.rates and tuple(md["angles_deg"]) == m.angles_deg

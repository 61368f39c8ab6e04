"""engsim verify INPUT --mjcf FILE: an existing MuJoCo file checked as it is (engsim.sim.mjcf_file).

The files are written by engsim mjcf and edited here with ElementTree, as a user edits an exported file;
each seeded defect is a change of a known size to one number, and must fail naming the check that sees it.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import pytest

from engsim import example_path, read_input
from engsim.cli import main
from engsim.sim.verify import STATIC_RTOL, VerifyOptions, verify


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("mjcf")
    for name, extra in (("plain.xml", []), ("gravity.xml", ["--gravity"])):
        assert main(["mjcf", "--example", "v6-diesel", "-o", str(d / name), *extra]) == 0
    return d


def _edit(src, dst, change):
    tree = ET.parse(src)
    change(tree.getroot())
    tree.write(dst)
    return dst


def _scale(el, attr, factor, index=0):
    v = el.get(attr).split()
    v[index] = repr(float(v[index]) * factor)
    el.set(attr, " ".join(v))


def _move(el, attr, delta):
    el.set(attr, " ".join(repr(float(x) + d) for x, d in zip(el.get(attr).split(), delta)))


def _json(capsys, *argv):
    code = main(["verify", "--example", "v6-diesel", *argv, "--json"])
    out = capsys.readouterr()
    return code, (json.loads(out.out, parse_constant=lambda c: pytest.fail(f"not JSON: {c}")) if out.out else None), \
        out.err


def test_the_file_engsim_wrote_passes_with_its_statics(files, capsys):
    code, doc, _ = _json(capsys, "--mjcf", str(files / "gravity.xml"))
    assert code == 0 and doc["passed"] and doc["mjcf"] == str(files / "gravity.xml") and doc["scene"] == []
    assert doc["static"]["verified"] is True and doc["static"]["translation_rel_error"] <= STATIC_RTOL


def test_a_file_without_gravity_leaves_the_statics_not_verified(files, capsys):
    code, doc, _ = _json(capsys, "--mjcf", str(files / "plain.xml"))
    assert code == 0 and doc["passed"] and doc["static"]["verified"] is False
    main(["verify", "--example", "v6-diesel", "--mjcf", str(files / "plain.xml")])
    assert "statics: not verified: the file has no gravity" in capsys.readouterr().out


#: Each edit, and the checks that must see it (a 0.5 % stiffness moves K by 1e-3 of its norm against the
#: linearized check's 1e-6; a 10 % damping moves one damping ratio by about 10 % against 2 %).
DEFECTS = {
    "tendon stiffness 0.5 % off": (lambda r: _scale(r.find(".//spatial[@name='mount2_lateral']"), "stiffness", 1.005),
                                   {"linearized M/K differ from the analytic model", "statics"}),
    "body mass 1 % off": (lambda r: _scale(r.find(".//body[@name='engine']/inertial"), "mass", 1.01),
                          {"linearized M/K differ from the analytic model", "statics"}),
    "mount site moved 5 mm": (lambda r: _move(r.find(".//site[@name='mount3_site']"), "pos", (0.005, 0, 0)),
                              {"linearized M/K differ from the analytic model"}),
    "inertia product's sign flipped": (lambda r: _scale(r.find(".//body[@name='engine']/inertial"), "fullinertia",
                                                        -1.0, 4),
                                       {"linearized M/K differ from the analytic model"}),
    "damping 10 % off": (lambda r: _scale(r.find(".//spatial[@name='mount1_foreaft']"), "damping", 1.1), {"damping"}),
}


@pytest.mark.parametrize("defect", sorted(DEFECTS))
def test_each_seeded_defect_fails_naming_its_check(files, tmp_path, capsys, defect):
    change, checks = DEFECTS[defect]
    path = _edit(files / "gravity.xml", tmp_path / "edited.xml", change)
    code, doc, _ = _json(capsys, "--mjcf", str(path))
    assert code == 1 and doc["passed"] is False
    assert checks <= set(doc["failures"]), (defect, doc["failures"])
    # the same through the Python API
    r = verify(read_input(example_path("v6-diesel")), VerifyOptions(mjcf=path))
    assert not r.passed and checks <= set(r.failures)


def test_a_missing_element_is_one_line_exit_2(files, tmp_path, capsys):
    def drop(root):
        tendon = root.find("tendon")
        tendon.remove(tendon.find("spatial[@name='mount4_compression']"))
    path = _edit(files / "plain.xml", tmp_path / "short.xml", drop)
    assert main(["verify", "--example", "v6-diesel", "--mjcf", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no tendon 'mount4_compression'" in err[0] and str(path) in err[0]
    assert main(["verify", "--example", "v6-diesel", "--mjcf", str(tmp_path / "none.xml")]) == 2
    assert "no such MJCF file" in capsys.readouterr().err


def test_a_larger_scene_is_listed_and_takes_part(files, tmp_path, capsys):
    def add_floor(root):  # a static, colliding floor far below: the engine never touches it
        ET.SubElement(root.find("worldbody"), "geom", name="road", type="plane", size="5 5 0.1", pos="0 0 -2",
                      contype="1", conaffinity="1")
        ET.SubElement(root.find("worldbody"), "body", name="chassis", pos="0 0 -1.5")
    path = _edit(files / "gravity.xml", tmp_path / "scene.xml", add_floor)
    code, doc, _ = _json(capsys, "--mjcf", str(path))
    assert code == 0 and doc["passed"], doc["failures"]
    assert set(doc["scene"]) == {"geom 'road'", "body 'chassis'"}

    def add_spring(root):  # a spring from the world to the engine changes its dynamics: that must fail
        ET.SubElement(root.find("worldbody"), "site", name="hook", pos="1.5 0.0 3.0")
        ET.SubElement(root.find("worldbody").find("body[@name='engine']"), "site", name="eye", pos="0 0 0.2")
        t = ET.SubElement(root.find("tendon"), "spatial", name="extra_spring", stiffness="2000", springlength="2.14")
        ET.SubElement(t, "site", site="hook")
        ET.SubElement(t, "site", site="eye")
    path = _edit(files / "plain.xml", tmp_path / "spring.xml", add_spring)
    code, doc, _ = _json(capsys, "--mjcf", str(path))
    assert code == 1 and "linearized M/K differ from the analytic model" in doc["failures"]
    assert "tendon 'extra_spring'" in doc["scene"]


def test_a_scene_with_degrees_of_freedom_of_its_own_is_bad_input(files, tmp_path, capsys):
    def add_pendulum(root):
        b = ET.SubElement(root.find("worldbody"), "body", name="pendulum", pos="0 0 3")
        ET.SubElement(b, "joint", name="swing", type="hinge")
        ET.SubElement(b, "geom", type="sphere", size="0.05", mass="1")
    path = _edit(files / "plain.xml", tmp_path / "pendulum.xml", add_pendulum)
    assert main(["verify", "--example", "v6-diesel", "--mjcf", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "adds degrees of freedom" in err[0] and "'swing'" in err[0]


def test_the_files_timestep_is_used_unless_given(files, tmp_path, capsys):
    path = _edit(files / "plain.xml", tmp_path / "fine.xml", lambda r: r.find("option").set("timestep", "0.0005"))
    code, doc, _ = _json(capsys, "--mjcf", str(path))
    assert code == 0 and doc["timestep"] == 0.0005
    code, doc, _ = _json(capsys, "--mjcf", str(path), "--timestep", "0.001")
    assert code == 0 and doc["timestep"] == 0.001


def test_mjcf_with_case_or_frf_is_bad_usage(files, capsys):
    assert main(["verify", "--example", "v6-diesel", "--mjcf", str(files / "plain.xml"), "--frf"]) == 2
    assert "goes with neither the weld backend, nor the forced-response check, nor a load case" in \
        capsys.readouterr().err

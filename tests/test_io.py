"""Input formats: legacy reader/writer, GEOENG, TOML; round trips on real files."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pytest

import engsim
from engsim.errors import InputError, InputWarning
from engsim.io import format_legacy, format_toml, parse_legacy, parse_toml, read_geoeng
from engsim import read_input

ROOT = Path(__file__).resolve().parents[1]

# The scanned listing's layout (thesis Appendix A): wrapped rows, '**' in place
# of counts, a stray units line, upper/lower case, Fortran exponents.
SCANNED_STYLE = """*****************
Engine weight. (Newtons)
2.71166D3
Engine C.G. coordinates. (Meters) (X Y Z)
1.5366 0.0693
   0.6610
*****************
Engine mount coordinates. (Meters) (X Y Z mount 1, X Y Z mount 2 etc.)
**
1.312 -.24
              .462
1.898 -.213
              .41
1.342  .21    .432
1.83
      .236 .416
MOUNT STIFFNESS.
** Compression Lateral Fore/Aft (N/m) ThetaX ThetaY ThetaZ (Degrees)
223667. 44733. 44733. 0. -45. 0.
170167. 126050. 48619. 0. -39. 180.
217167. 434334. 108583. 0. -75. 0.
2.32167E5 464334. 116083. 0. -45. 180.
*************
Engine mass moment of inertia matrix. (N-M-SEC2)
15.80 -0.80  .90
-0.80 11.64 -3.2
  .90 -3.2 15.69
*************
Mount viscous damping. Compression Lateral Fore/Aft (N-sec/M)
45. 100. 150.   45. 100. 150.
45. 100. 150.   45. 100. 150.
                                                       (N/M)
Mount structural damping. Compression Lateral Fore/Aft
26000. 25000. 27000.
26000. 25000. 27000.
26000. 25000. 27000.
26000. 25000. 27000.
Number of cradle mounts. (enter 0 for no cradle)
0
"""


def same_physics(a, b):
    assert a.body == b.body or (np.allclose(a.body.inertia, b.body.inertia, rtol=1e-15)
                                and a.body.mass == pytest.approx(b.body.mass, rel=1e-15))
    assert len(a.mounts) == len(b.mounts)
    for ma, mb in zip(a.mounts, b.mounts):
        for f in ("position", "rates", "angles_deg", "viscous", "structural"):
            np.testing.assert_allclose(getattr(ma, f), getattr(mb, f), rtol=1e-14, atol=1e-15)


def test_reads_reference_file(v6):
    assert v6.n_mounts == 4
    assert v6.mounts[2].rates == (217167.0, 434334.0, 108583.0)
    assert v6.mounts[1].angles_deg == (0.0, -39.0, 180.0)
    assert v6.mounts[3].viscous == (45.0, 100.0, 150.0)
    assert v6.mounts[0].structural == (26000.0, 25000.0, 27000.0)
    # products of inertia in the file, tensor inside
    assert v6.body.inertia[0][1] == 0.80 and v6.body.inertia[1][2] == 3.2
    assert len(v6.cradle) == 6 and v6.cradle[2].stiffness[:3] == (250000.0, 520000.0, 950000.0)
    assert v6.body.principal_angles_deg[1] == (100.52, 31.07, 118.87)


def test_scanned_layout_is_tolerated(v6):
    s = parse_legacy(SCANNED_STYLE, path="scanned")
    same_physics(s, v6)
    assert s.cradle == ()


def test_legacy_round_trip_exact(v6):
    text = format_legacy(v6)
    again = parse_legacy(text, path="again")
    assert again.body == v6.body
    assert again.mounts == v6.mounts
    assert again.cradle == v6.cradle
    assert format_legacy(again) == text


def test_legacy_round_trip_random_values():
    rng = np.random.default_rng(11)
    for _ in range(20):
        mass = float(rng.uniform(50, 500))
        text = SCANNED_STYLE.replace("2.71166D3", repr(mass * 9.8))
        s = parse_legacy(text)
        s2 = parse_legacy(format_legacy(s))
        assert s2.body == s.body and s2.mounts == s.mounts


def test_toml_round_trip_exact_si(v6):
    back = parse_toml(format_toml(v6))
    assert back.body == v6.body and back.mounts == v6.mounts and back.cradle == v6.cradle
    assert back.gravity == v6.gravity and back.title == v6.title


def test_toml_round_trip_mm(v6):
    text = format_toml(v6, units="mm")
    assert "units = \"mm\"" in text and "1312.0" in text
    back = parse_toml(text)
    same_physics(back, v6)
    np.testing.assert_allclose(engsim.solve(back).frequencies_hz, engsim.solve(v6).frequencies_hz, rtol=1e-13)


def test_readme_toml_example_is_valid_and_matches_legacy(v6, tmp_path):
    # the thesis engine in mm as docs/input.md gives it (the block written to engine-mm.toml there)
    page = (ROOT / "docs" / "input.md").read_text()
    block = re.search(r'```toml title="engine-mm.toml"\n(.*?)```', page, re.S).group(1)
    s = parse_toml(block, path="docs/input.md")
    assert [m.name for m in s.mounts] == ["front_left", "rear_left", "front_right", "rear_right"]
    np.testing.assert_allclose(engsim.solve(s).frequencies_hz, engsim.solve(v6).frequencies_hz, rtol=1e-12)


def test_products_of_inertia_key_equals_tensor(v6):
    text = format_toml(v6)
    prod = -np.array(v6.body.inertia)
    np.fill_diagonal(prod, np.diag(np.array(v6.body.inertia)))
    rows = ", ".join("[" + ", ".join(repr(float(x)) for x in r) + "]" for r in prod)
    text = re.sub(r"^inertia = .*$", f"products_of_inertia = [{rows}]", text, flags=re.M)
    assert parse_toml(text).body.inertia == v6.body.inertia


def test_principal_axes_warning(v6):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parse_legacy(format_legacy(v6))  # the reference data agree (0.05 deg)
    text = format_legacy(v6).replace("17.87 73.91 82.43", "19.87 71.91 82.43")
    with pytest.warns(InputWarning, match=r"differ .* by 2\.\d+ deg"):
        parse_legacy(text, path="tilted")


def test_geoeng():
    g = read_geoeng(engsim.example_path(what="geometry"))
    assert g.points.shape == (29, 3)
    np.testing.assert_allclose(g.points[0], [0.2934, 0.1667, -0.251])
    # 46 pen moves of which 11 are moves (negative): 35 lines
    assert g.segments.shape == (35, 2)
    assert tuple(g.segments[0]) == (0, 1) and tuple(g.segments[6]) == (6, 0)  # ... 7 -> 1 closes the outline
    segs = set(map(tuple, g.segments))
    assert (6, 22) in segs and (1, 6) not in segs  # '2 -7 23': the pen moves 2 -> 7 unseen, then draws 7 -> 23


def test_geoeng_errors(tmp_path):
    bad = tmp_path / "GEO"
    bad.write_text("2\n0 0 0\n1 1 1\n3\n-1 2 5\n")
    with pytest.raises(InputError, match=r"GEO:5: pen move 3: point number 5 is outside 1..2"):
        read_geoeng(bad)


# ---- bad input: one line, file, line, field, how to fix -------------------------

def _ref_text():
    return (ROOT / "engsim" / "examples" / "v6-diesel" / "INPUT.2").read_text()


BAD_LEGACY = {
    "missing section": (lambda t: re.sub(r"Mount Stiffness\.\n\*\*.*\n(.*\n){4}", "", t),
                        r"missing section 'Mount Stiffness\.'"),
    "malformed section": (lambda t: t.replace("232167. 464334. 116083. 0. -45. 180.", "232167. 464334. 116083. 0. -45."),
                          r":18: mount 4 THETAZ angle: expected 4 row\(s\) of 6 numbers \(24\), found 23"),
    "non-numeric token": (lambda t: t.replace("217167. 434334.", "217167. 4343x4."),
                          r":17: mount 3 lateral rate: '4343x4\.' is not a number"),
    "wrong count": (lambda t: t.replace("etc.)\n4\n", "etc.)\n5\n"),
                    r":8: number of mounts: the count line says 5 mounts but 4 rows"),
    "nan stiffness": (lambda t: t.replace("170167. 126050.", "NaN 126050."),
                      r":16: mount 2 compression rate: 'NaN' is not a finite number"),
    "negative stiffness": (lambda t: t.replace("170167. 126050.", "-170167. 126050."),
                           r":16: mount 2 compression rate: negative rate -170167"),
    "inertia not positive definite": (lambda t: t.replace("15.80 -0.80  .90", "15.80 -0.80  18.90").replace(
        "  .90 -3.2 15.69", "  18.90 -3.2 15.69"), r":20: inertia matrix: inertia matrix is not positive definite"),
    "zero weight": (lambda t: t.replace("2711.66", "0."), r":3: weight: weight must be positive"),
    "sections swapped": (lambda t: t.replace("Mount viscous", "XX").replace("Mount structural", "Mount viscous")
                         .replace("XX", "Mount structural"),
                         r":34: viscous damping: section 'Mount viscous damping\. .*' comes after 'Mount structural"),
    "cut after the inertia": (lambda t: t[:t.index("Direction Cosine")],
                              r":23: viscous damping: missing section 'Mount viscous damping.*cut short"),
    "cradle count 0 with rows": (lambda t: t.replace("no cradle)\n6\n", "no cradle)\n0\n"),
                                 r":42: number of cradle mounts: the count says 0 cradle mounts but 18 numbers"),
    "cradle count text": (lambda t: t.replace("no cradle)\n6\n", "no cradle)\nsix\n"),
                          r":40: number of cradle mounts: 'six' is not a number, and the line is not a section"),
    "text in the first column": (lambda t: t.replace("170167. 126050.", "x 170167. 126050."),
                                 r":16: mount stiffness: 'x' is not a number"),
    "deleted coordinate": (lambda t: t.replace("1.898 -.213  .41", "1.898 .41"),
                           r":8: number of mounts: the count line says 4 mounts but 3\.66667 rows"),
    "overflow": (lambda t: t.replace("1.5366 0.0693", "1e309 0.0693"),
                 r":5: C\.G\. X coordinate: '1e309' is beyond the range of double precision"),
    "D overflow": (lambda t: t.replace("45. 100. 150.", "45. 1D999 150.", 1),
                   r":30: mount 1 lateral viscous damping: '1D999' is beyond the range of double precision"),
    "rate out of range": (lambda t: t.replace("223667.", "1e300"),
                          r":15: mount 1 compression rate: rate 1e300 is outside the range .* 1e-20 to 1e\+20 N/m"),
    "impossible inertia": (lambda t: t.replace("  .90 -3.2 15.69", "  .90 -3.2 45.69"),
                           r":20: inertia matrix: principal moments of inertia .* break A \+ B >= C"),
    "misspelt header": (lambda t: t.replace("Mount structural damping", "Mount structual damping"),
                        r":34: viscous damping: 'Mount' is not a number, and the line is not a section header"),
    "singular K": (lambda t: re.sub(r"etc\.\)\n4\n(.*\n){4}", "etc.)\n1\n1.312 -.24   .462\n", t)
                   .replace("170167. 126050. 48619. 0. -39. 180.\n217167. 434334. 108583. 0. -75. 0.\n"
                            "232167. 464334. 116083. 0. -45. 180.\n", "").replace("45. 100. 150.\n" * 4, "45. 100. 150.\n")
                   .replace("26000. 25000. 27000.\n" * 4, "26000. 25000. 27000.\n"),
                   r":7: mounts: stiffness matrix is singular"),
}


@pytest.mark.parametrize("case", sorted(BAD_LEGACY))
def test_bad_legacy_input(case, tmp_path):
    edit, pattern = BAD_LEGACY[case]
    text = edit(_ref_text())
    assert text != _ref_text()
    path = tmp_path / "BAD.2"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        read_input(path)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(str(path))
    assert re.search(pattern, msg), msg
    assert ";" in msg  # a hint on how to fix it follows


BAD_TOML = {
    "syntax": (lambda t: t.replace("mass = ", "mass == "), r":7: syntax: TOML syntax error at column 7: Invalid value"),
    "unknown key": (lambda t: t.replace("rates = ", "ratez = ", 1), r":\d+: mounts\[0\]\.ratez: unknown key"),
    "wrong shape": (lambda t: t.replace("cg = [", "cg = [0.0, ", 1), r":\d+: engine\.cg: expected shape \(3,\)"),
    "negative": (lambda t: re.sub(r"viscous = \[45\.0", "viscous = [-45.0", t, count=1),
                 r":\d+: mounts\[0\]\.viscous\[0\]: negative viscous damping -45\.0"),
    "units": (lambda t: t.replace('units = "SI"', 'units = "furlongs"'), r":3: units: unknown unit system"),
}


@pytest.mark.parametrize("case", sorted(BAD_TOML))
def test_bad_toml_input(case, v6, tmp_path):
    edit, pattern = BAD_TOML[case]
    good = format_toml(v6)
    text = edit(good)
    assert text != good
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        read_input(path)
    msg = str(info.value)
    assert "\n" not in msg and re.search(pattern, msg), msg


def test_toml_error_line_points_at_the_key(v6, tmp_path):
    text = format_toml(v6).replace("rates = [170167.0", "rates = [-170167.0")
    path = tmp_path / "x.toml"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        read_input(path)
    line = int(re.match(r".*?:(\d+):", str(info.value)).group(1))
    assert text.splitlines()[line - 1].startswith("rates = [-170167.0")


# ---- atomic writes ---------------------------------------------------------------------------------------

def test_atomic_write_to_a_folder_leaves_nothing(tmp_path, v6):
    from engsim.io import write_input
    folder = tmp_path / "out.toml"
    folder.mkdir()
    with pytest.raises(IsADirectoryError, match="is a folder"):
        write_input(v6, folder)
    assert list(tmp_path.iterdir()) == [folder] and list(folder.iterdir()) == []


def test_atomic_write_names_the_file_on_a_full_disk(tmp_path, monkeypatch):
    import errno
    import os
    from engsim.io.atomic import write_text_atomic

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(os, "fsync", full)
    target = tmp_path / "report.txt"
    with pytest.raises(OSError) as info:
        write_text_atomic(target, "x" * 1000)
    assert info.value.filename == str(target) and info.value.errno == errno.ENOSPC
    assert list(tmp_path.iterdir()) == []  # no temporary file left beside it


def test_toml_writer_escapes_every_string_the_reader_accepts():
    """Titles and names may hold what a TOML basic string escapes (a newline, a tab, quotes, backslashes,
    DEL, other control characters): the writer escapes them all, so the file reads back to the same model
    (a raw newline in the title once made the written file unreadable)."""
    import dataclasses

    import engsim
    from engsim.io.toml_input import format_toml, parse_toml
    s = engsim.read_input(engsim.example_path("v6-diesel"))
    odd = 'two\nlines\t"q" \\ \x7f \x01 ünï'
    mounts = (dataclasses.replace(s.mounts[0], name=odd),) + s.mounts[1:]
    s2 = dataclasses.replace(s, title=odd, mounts=mounts)
    back = parse_toml(format_toml(s2))
    assert back.title == odd and back.mounts[0].name == odd and back == parse_toml(format_toml(back))


def test_the_readers_leave_the_analysis_check_to_the_caller(tmp_path):
    """engsim.io parses and validates without the analysis; the singular-stiffness test is handed in
    (engsim.read_input hands it): the same file is a located error only with the check."""
    import engsim.io
    from engsim.analysis.linear import check_system
    text = _ref_text()
    edit, _ = BAD_LEGACY["singular K"]
    path = tmp_path / "SINGULAR.2"
    path.write_text(edit(text))
    system = engsim.io.read_input(path)  # parsed, every value valid: the model is built
    with pytest.raises(engsim.ModelError, match="singular"):
        check_system(system)
    with pytest.raises(InputError, match=r"singular"):
        engsim.io.read_input(path, check=check_system)
    with pytest.raises(InputError, match=r"singular"):
        engsim.read_input(path)

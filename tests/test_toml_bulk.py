"""The TOML reader's two bulk paths for files with many mounts (issue 14: 20,000 mounts under 2 s).

- ``_scan_mount_tables`` reads a run of plain ``[[mounts]]`` tables itself and leaves the rest of the
  file to tomllib: its result must be exactly ``tomllib.loads(text)`` (values, types, key order) or
  None (then tomllib reads the whole file and reports its errors).
- ``_plain_mounts`` makes all the mounts at once when every table is plain and valid: the model must
  equal the one the general per-mount loop makes, and a bad value anywhere must give exactly the
  general loop's located error.

The expected results come from tomllib and the general loop themselves (the paths disabled), over the
fuzz suite's hostile mutations and hand-made edge cases.
"""

from __future__ import annotations

import functools
from decimal import Decimal

import numpy as np
import pytest

import engsim
from engsim.errors import InputError
from engsim.io import toml_input
from engsim.io.toml_input import format_toml, tomllib

from test_fuzz import generate  # the suite's seeded generator of hostile inputs

LOADS = functools.partial(tomllib.loads, parse_float=Decimal)


def _full(text):
    """tomllib's verdict: the document, or the exception type."""
    try:
        return LOADS(text)
    except Exception as exc:  # noqa: BLE001 - any failure is a verdict to compare
        return type(exc)


def _assert_scan_is_tomllib(text):
    """True when the scanner read ``text`` (and then exactly as tomllib), False when it left it to tomllib."""
    scan = toml_input._scan_mount_tables(text, Decimal, LOADS)
    if scan is None:
        return False
    full = _full(text)
    assert isinstance(full, dict), f"the scanner read a file tomllib refuses ({full}):\n{text[:300]}"
    # repr: the values with their types (1 against Decimal('1.0')), every table's key order, and NaN
    # equal to NaN (a NaN left to tomllib in the rest of the file is no difference)
    assert repr(scan) == repr(full)
    return True


def _system(n, seed=3):
    """The example with n mounts (the four spread about, rates varied): a many-mount model."""
    v6 = engsim.read_input(engsim.example_path("v6-diesel"))
    rng = np.random.default_rng(seed)
    mounts = []
    for i in range(n):
        m = v6.mounts[i % 4]
        mounts.append(type(m)(name=f"m{i}", position=tuple(np.add(m.position, rng.normal(0, 0.01, 3))),
                              rates=tuple(np.multiply(m.rates, rng.uniform(0.5, 1.5, 3))),
                              angles_deg=m.angles_deg, viscous=m.viscous, structural=m.structural))
    return type(v6)(body=v6.body, mounts=tuple(mounts), title="many", gravity=v6.gravity)


def test_the_scanner_reads_many_mount_files_exactly_as_tomllib():
    for units in ("SI", "mm"):
        text = format_toml(_system(300), units=units)
        assert _assert_scan_is_tomllib(text)  # the path is taken (300 >= _SCAN_MIN_MOUNTS)
        tail = text + '\n[[load_cases]]\nname = "wot"\ntorque = [0.0, 100.0, 0.0]\n'
        assert _assert_scan_is_tomllib(tail)  # tables after the mounts: left to tomllib, merged in order


EDGES = [
    # the subset's own spellings (a key the mount lacks): each must read as tomllib reads it
    ("extra = [1, 2, 3]", True), ("extra = [+1.5, -0.0, 1e05]", True), ("extra = [1E+5, 2.50, 0]", True),
    ("extra = [ 1.0 ,2.0,  3.0 , ]", True), ("extra = [1.0, 2.0, 3.0]\t# tab and comment", True),
    ('label = "a b-c_d"  # spaces in a name', True), ("count = 1", True), ("   # an indented comment", True),
    # outside the subset (left to tomllib, which may accept or refuse them)
    ("extra = [1_000.0, 2.0, 3.0]", False), ("extra = [inf, 2.0, 3.0]", False), ("extra = [nan, 1, 2]", False),
    ("extra = [01.5, 2.0, 3.0]", False), ("extra = [1., 2.0, 3.0]", False), ("extra = [.5, 2.0, 3.0]", False),
    ('label = "tab\\there"', False), ("label = 'literal'", False), ("extra = [\n1.0, 2.0, 3.0]", False),
    ("position.x = 1.0", False), ("extra = [[1.0], 2.0, 3.0]", False), ("label = true", False),
    ("extra = [1.0, 2.0, 3.0]\nextra = [1.0, 2.0, 3.0]", False),  # a key twice: an error tomllib names
    ("[mounts.curves]\ncompression = { deflection = [0.0, 0.01], force = [0.0, 100.0] }", False),
    ("[[ mounts ]]\nposition = [0.0, 0.0, 0.0]\nrates = [1.0, 1.0, 1.0]", False),  # spaced header: mounts again
    ("[engine]\nmass = 1.0", False),  # a second [engine] after the run: tomllib refuses the merged rest
    ("extra = [" + "9" * 5000 + ", 1, 2]", False),  # an integer of more digits than Python converts
]


@pytest.mark.parametrize("line,scanned", EDGES)
def test_the_scanner_on_edge_cases_is_tomllib_or_steps_aside(line, scanned, monkeypatch):
    monkeypatch.setattr(toml_input, "_SCAN_MIN_MOUNTS", 1)
    text = format_toml(_system(6))
    at = text.index("[[mounts]]", text.index("[[mounts]]") + 1)  # inside the run, after the first mount
    edited = text[:at] + line + "\n" + text[at:]
    assert _assert_scan_is_tomllib(edited) is scanned


@pytest.mark.parametrize("head", [
    'title = """\n',  # a multi-line string open before the run: its [[mounts]] lines are text
    "x = [\n",  # an array open across the run
])
def test_a_run_inside_a_string_or_array_is_not_scanned(head, monkeypatch):
    monkeypatch.setattr(toml_input, "_SCAN_MIN_MOUNTS", 1)
    text = format_toml(_system(6))
    at = text.index("[[mounts]]")
    close = '"""\n' if head.startswith("title") else "]\n"
    last = text.index("[[mounts]]", at + 1)
    edited = text[:at].replace('title = "many"\n', "") + head + text[at:last] + close + text[last:]
    assert not _assert_scan_is_tomllib(edited)
    if head.startswith("title"):
        assert isinstance(_full(edited), dict)  # still valid TOML, of another meaning: a title, no mounts


def test_the_scanner_over_the_fuzz_suites_hostile_toml_files(monkeypatch):
    """Every TOML case of the fuzz generator (lines cut, swapped, joined by odd separators, numbers replaced
    by NaN, 1e309, text, ...), with the scanner taking files of one mount up: tomllib's result or None."""
    monkeypatch.setattr(toml_input, "_SCAN_MIN_MOUNTS", 1)
    scanned = total = 0
    for case in generate(1500, seed=29):
        if case.base.kind != "toml":
            continue
        try:
            text = case.data.decode("utf-8")
        except UnicodeDecodeError:
            continue
        total += 1
        scanned += _assert_scan_is_tomllib(text.removeprefix("\ufeff"))
    assert total > 400 and scanned > 0.3 * total  # the scanner met most cases, not a few


def _without_bulk(monkeypatch):
    monkeypatch.setattr(toml_input, "_scan_mount_tables", lambda *a: None)
    monkeypatch.setattr(toml_input, "_plain_mounts", lambda *a: None)


@pytest.mark.parametrize("units", ["SI", "mm"])
def test_bulk_read_equals_the_general_loop(units, tmp_path, monkeypatch):
    path = tmp_path / "many.toml"
    path.write_text(format_toml(_system(400), units=units))
    fast = engsim.read_input(path)
    with monkeypatch.context() as mp:
        _without_bulk(mp)
        slow = engsim.read_input(path)
    assert fast == slow
    assert [m.__dict__ for m in fast.mounts] == [m.__dict__ for m in slow.mounts]


BAD = [  # (pattern in mount m250's table, its replacement)
    (r"rates = \[[^,]+", "rates = [-44.7"),  # a negative rate
    (r"rates = \[[^,]+", 'rates = ["44.7"'),  # a string for a number
    (r"rates = \[[^,]+", "rates = [true"),  # a boolean
    (r"rates = \[[^,]+", "rates = [1e309"),  # beyond double precision
    (r"rates = \[[^,]+", "rates = [1" + "0" * 400),  # an integer beyond float range
    (r"angles_deg = \[[^\]]+\]", "angles_deg = [0.0, -45.0]"),  # two numbers
    (r'name = "m250"', 'name = "m3"'),  # a duplicate name
    (r'name = "m250"', 'name = ""'),  # an empty name
    (r'name = "m250"', 'name = "m250"\nstiffness = 3'),  # an unknown key
    (r"viscous = \[[^,]+", "viscous = [-45.0"),  # negative damping
    (r"position = \[[^,]+", "position = [1e12"),  # beyond engsim's length range
]


@pytest.mark.parametrize("pattern,new", BAD)
def test_a_bad_mount_deep_in_a_many_mount_file_gives_the_general_loops_error(pattern, new, tmp_path, monkeypatch):
    import re
    text = format_toml(_system(400))
    at = text.index('name = "m250"')
    stop = text.index("[[mounts]]", at)
    block, n = re.subn(pattern, lambda m: new, text[at:stop], count=1)
    assert n == 1, pattern
    path = tmp_path / "bad.toml"
    path.write_text(text[:at] + block + text[stop:])
    with pytest.raises(InputError) as fast:
        engsim.read_input(path)
    with monkeypatch.context() as mp:
        _without_bulk(mp)
        with pytest.raises(InputError) as slow:
            engsim.read_input(path)
    assert str(fast.value) == str(slow.value)
    assert fast.value.line is not None and fast.value.line > text[:at].count("\n")  # on mount m250's lines


def test_the_whole_array_range_rule_is_the_element_rule():
    """out_of_range (the bulk path's check, and check_values' for more than 16 values) flags exactly the
    values that check_values refuses one at a time, for every kind (a negative rate among 17 once passed)."""
    from engsim.io import validate as v
    rng = np.random.default_rng(5)
    special = [0.0, -0.0, 1e-300, -1e-300, 1e300, -1e300, np.nan, np.inf, -np.inf, 1e-13, -1e-13, 5.0, -5.0]
    for kind, k in v.KINDS.items():
        values = np.concatenate([special, [k.lo, -k.lo, k.hi, -k.hi, k.hi * 1.0001, k.lo * 0.9999],
                                 rng.normal(0, 1, 40) * 10.0 ** rng.integers(-320, 300, 40)])
        for x, bad in zip(values.tolist(), v.out_of_range(values, kind).tolist()):
            try:
                v.check_values([x], kind, lambda i: (v.Where("f", 1, "x"), str(x)))
                refused = False
            except InputError:
                refused = True
            assert bad == refused, (kind, x)
        with pytest.raises(InputError, match="negative" if k.sign == "nonneg" else "."):
            v.check_values([1.0] * 16 + [-1.0] if k.sign != "any" else [1.0] * 16 + [np.inf], kind,
                           lambda i: (v.Where("f", 1, "x"), "-1"))

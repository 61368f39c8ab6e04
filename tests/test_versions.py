"""The versions engsim records (engsim.versions) and the range it declares tested.

The tested range must be the one the project's own files install: pyproject.toml's floors and
requirements/lowest.txt at the lowest end (make test-compat), requirements/lock.txt at the newest end
(make test).  Expected warnings are written from the version strings here, not from the code under test.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from engsim import versions
from engsim.cli import main

ROOT = Path(__file__).resolve().parents[1]


def _pins(path):
    return dict(re.findall(r"^([A-Za-z0-9_.-]+)==(\S+)$", path.read_text(), flags=re.M))


def _floors():
    text = (ROOT / "pyproject.toml").read_text()
    return dict(re.findall(r'"([a-z_-]+)>=([0-9.]+)"', text[text.index("dependencies = ["):]))


def test_tested_range_is_what_the_lock_files_install():
    lock, lowest, floors = _pins(ROOT / "requirements" / "lock.txt"), _pins(ROOT / "requirements" / "lowest.txt"), \
        _floors()
    for name, (low, high) in versions.TESTED.items():
        assert lock[name] == high, (name, lock[name], high)
        assert lowest[name] == low, (name, lowest[name], low)
        assert versions._key(floors[name]) == versions._key(low), (name, floors[name], low)


def test_every_direct_dependency_is_locked_at_its_floor_in_the_lowest_lock():
    lowest = _pins(ROOT / "requirements" / "lowest.txt")
    for name, floor in _floors().items():
        assert versions._key(lowest[name]) == versions._key(floor), (name, lowest[name], floor)


@pytest.mark.parametrize("version, expected", [
    ("4.2.0", None), ("3.14.0", None), ("4.0.1", None), ("4.2", None),
    ("4.3.0", "mujoco 4.3.0 is newer than the newest tested version 4.2.0: results are not checked on it"),
    ("10.0", "mujoco 10.0 is newer than the newest tested version 4.2.0: results are not checked on it"),
    ("3.13.9", "mujoco 3.13.9 is older than the lowest supported version 3.14.0"),
    ("4.2.1rc1", "mujoco 4.2.1rc1 is newer than the newest tested version 4.2.0: results are not checked on it"),
])
def test_a_version_outside_the_tested_range_is_one_warning(monkeypatch, version, expected):
    monkeypatch.setitem(versions.TESTED, "mujoco", ("3.14.0", "4.2.0"))
    got = versions.version_warnings({"mujoco": version, "numpy": None, "scipy": None})
    assert got == ([] if expected is None else [expected])


def test_verify_records_the_versions_in_text_and_json(capsys, monkeypatch):
    installed = versions.installed()
    assert main(["verify", "--example", "v6-diesel"]) == 0
    out = capsys.readouterr().out
    line = out.splitlines()[1]
    for name in ("mujoco", "numpy", "scipy"):
        assert f"{name} {installed[name]}" in line
    assert "warning:" not in out
    # a newer MuJoCo than tested: the warning is in the text, in the JSON and on stderr
    monkeypatch.setitem(versions.TESTED, "mujoco", ("3.7.0", "3.7.0"))
    assert main(["verify", "--example", "v6-diesel-loaded", "--case", "wot-first-gear", "--json"]) == 0
    captured = capsys.readouterr()
    doc = json.loads(captured.out, parse_constant=lambda c: pytest.fail(f"not JSON: {c}"))
    assert doc["versions"]["mujoco"] == installed["mujoco"]
    assert doc["versions"]["tested"]["mujoco"] == {"lowest": "3.7.0", "newest": "3.7.0"}
    if versions._key(installed["mujoco"]) > versions._key("3.7.0"):
        warning = f"mujoco {installed['mujoco']} is newer than the newest tested version 3.7.0"
        assert any(w.startswith(warning) for w in doc["versions"]["warnings"])
        assert f"warning: {warning}" in captured.err


def test_module_prints_the_versions():
    import subprocess
    import sys
    out = subprocess.run([sys.executable, "-m", "engsim.versions"], capture_output=True, text=True, check=True)
    assert out.stdout.startswith(f"versions: mujoco {versions.installed()['mujoco']}, ") and out.stderr == ""


def test_the_package_version_is_pyproject_s():
    import tomllib
    from pathlib import Path

    import engsim
    project = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]
    assert engsim.__version__ == project["version"]

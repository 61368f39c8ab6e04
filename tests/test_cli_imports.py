"""The command line imports what a command needs only: building the parser (``engsim --help``) and a
linear command (``engsim solve``) load neither MuJoCo nor matplotlib (a fresh interpreter each)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("mujoco", "matplotlib")


def _loaded_after(argv) -> dict:
    code = ("import contextlib, io, json, sys\n"
            "from engsim.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):\n"
            "    try:\n"
            f"        code = main({argv!r})\n"
            "    except SystemExit as exc:\n"
            "        code = exc.code\n"
            f"print(json.dumps({{'code': code, 'loaded': [m for m in {HEAVY!r} if m in sys.modules]}}))\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("argv", [["--help"], ["solve", "--help"], ["solve", "--example", "v6-diesel", "--json"]])
def test_no_mujoco_and_no_matplotlib_for_help_and_solve(argv):
    got = _loaded_after(argv)
    assert got["code"] == 0 and got["loaded"] == []


def test_every_command_module_registers_and_runs():
    """Each command is a module of engsim.cli with register(subparsers) and run(args)."""
    from engsim.cli import COMMANDS, build_parser
    names = set(build_parser().commands)
    assert len(COMMANDS) == len(names) == 19
    for module in COMMANDS:
        assert callable(module.register) and callable(module.run)
        assert module.__name__.rpartition(".")[2].replace("_", "-") in names

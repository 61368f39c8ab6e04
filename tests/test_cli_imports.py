"""The command line imports what a command needs only: building the parser (``engsim --help``) and a
linear command (``engsim solve``) load neither MuJoCo nor matplotlib nor scipy, and no engsim module beyond
what they use; ``import engsim`` loads none of its subpackages (a fresh interpreter each)."""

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
            f"print(json.dumps({{'code': code, 'loaded': [m for m in {HEAVY!r} if m in sys.modules],\n"
            "                  'modules': sorted(sys.modules)}))\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.strip().splitlines()[-1])


#: What ``engsim solve`` may load of engsim (an example in the legacy format, text or JSON): the model, the
#: linear analysis and its report, the legacy reader, and the command modules (small; argparse only).  Not the
#: TOML or GEOENG readers, the forced response, statics, studies, MuJoCo side, rendering or HTML.
SOLVE_MAY_LOAD = ("engsim", "engsim.errors", "engsim.examples", "engsim.util", "engsim.util.version", "engsim.model",
                  "engsim.model.*", "engsim.analysis", "engsim.analysis.kernel", "engsim.analysis.linear",
                  "engsim.analysis.properties", "engsim.analysis.solution", "engsim.analysis.participation",
                  "engsim.io", "engsim.io.limits", "engsim.io.validate", "engsim.io.legacy", "engsim.io.atomic",
                  "engsim.io.locate", "engsim.report", "engsim.report.text", "engsim.report.units",
                  "engsim.report.jsonout", "engsim.workflows", "engsim.workflows.inputs", "engsim.cli",
                  "engsim.cli.*")
#: What building every command's options (``engsim --help``) may load: the option defaults' modules.
HELP_MAY_LOAD = ("engsim", "engsim.errors", "engsim.util", "engsim.util.version", "engsim.model", "engsim.model.*",
                 "engsim.analysis", "engsim.analysis.kernel", "engsim.analysis.linear", "engsim.sim",
                 "engsim.sim.defaults", "engsim.cli", "engsim.cli.*")


def _beyond(modules, allowed) -> list:
    """The engsim modules of ``modules`` that ``allowed`` (names, ``pkg.*`` for a package's modules) does not hold."""
    def ok(name):
        return any(name == a or (a.endswith(".*") and name.startswith(a[:-1])) for a in allowed)
    return [m for m in modules if (m == "engsim" or m.startswith("engsim.")) and not ok(m)]


@pytest.mark.parametrize("argv, allowed", [
    (["--help"], HELP_MAY_LOAD), (["solve", "--help"], HELP_MAY_LOAD),
    (["solve", "--example", "v6-diesel"], SOLVE_MAY_LOAD), (["solve", "--example", "v6-diesel", "--json"],
                                                           SOLVE_MAY_LOAD)])
def test_solve_and_help_load_what_they_use_only(argv, allowed):
    got = _loaded_after(argv)
    assert got["code"] == 0
    top = {m.split(".")[0] for m in got["modules"]}
    assert not top & {"scipy", "matplotlib", "mujoco"}
    assert _beyond(got["modules"], allowed) == []


def test_solve_registers_its_own_options_only():
    """A command line that names a command builds that command's parser alone (the others' options are neither
    built nor their defaults imported); ``--help`` and no command build every one."""
    from engsim.cli import build_parser
    assert set(build_parser(only="solve").commands) == {"solve"}
    from engsim.cli import COMMANDS
    assert len(build_parser(only="--help").commands) == len(build_parser().commands) == len(COMMANDS) >= 19


def test_import_engsim_loads_no_subpackage():
    """``import engsim`` loads neither numpy nor any engsim subpackage; the first use of a name loads its module."""
    code = ("import json, sys\nimport engsim\nfirst = sorted(m for m in sys.modules if m.startswith('engsim'))\n"
            "numpy_first = 'numpy' in sys.modules\nengsim.solve\n"
            "print(json.dumps([first, numpy_first, 'engsim.analysis.solution' in sys.modules,\n"
            "                  'engsim.io.legacy' in sys.modules]))\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    first, numpy_first, solution_then, legacy_then = json.loads(res.stdout.strip().splitlines()[-1])
    assert set(first) <= {"engsim", "engsim.util", "engsim.util.version"} and not numpy_first
    assert solution_then and not legacy_then


@pytest.mark.parametrize("argv", [["--help"], ["solve", "--help"], ["solve", "--example", "v6-diesel", "--json"]])
def test_no_mujoco_and_no_matplotlib_for_help_and_solve(argv):
    got = _loaded_after(argv)
    assert got["code"] == 0 and got["loaded"] == []


def test_every_command_module_registers_and_runs():
    """Each command is a module of engsim.cli with register(subparsers) and run(args)."""
    from engsim.cli import COMMANDS, build_parser
    names = set(build_parser().commands)
    assert len(COMMANDS) == len(names) >= 19  # one subcommand per module (19 when this test was written)
    for module in COMMANDS:
        assert callable(module.register) and callable(module.run)
        assert module.__name__.rpartition(".")[2].replace("_", "-") in names

"""The one error handler of the command line names the running command's flags where the library
names its parameters (``timestep=1e-4`` -> ``--timestep 1e-4``): the translator on a table of
messages, the flag tables the parsers record, and the handler end to end."""

from __future__ import annotations

import warnings

import pytest

from engsim.cli import build_parser, main
from engsim.cli.flags import translate

VERIFY = {"timestep": "--timestep", "mounts": "--mounts", "frf": "--frf", "fit_tables": "--fit-tables",
          "ratio": "--ratio", "case": "--case", "mount": "--mount", "excite": "--excite", "json": "--json"}


@pytest.mark.parametrize("message, expected", [
    ("timestep=1e-4 is too large", "--timestep 1e-4 is too large"),
    ('drop mounts="weld"', "drop --mounts weld"),
    ("drop mounts='weld'", "drop --mounts weld"),
    ("needs frf=True", "needs --frf"),
    ("with frf=False", "with without --frf"),
    ("give ratio=None to use the file's", "give without --ratio to use the file's"),
    ('fit_tables="maxwell" only with frf=True', "--fit-tables maxwell only with --frf"),
    ('case="wot": no such load case', "--case wot: no such load case"),
    ("use timestep=1e-4.", "use --timestep 1e-4."),
    ("timestep=0.05, integrator RK4", "--timestep 0.05, integrator RK4"),
    ('drop mounts="weld" or frf=True; timestep=2e-3', "drop --mounts weld or --frf; --timestep 2e-3"),
    ('mount="mount1" has no table', "--mount mount1 has no table"),
    # left alone: fields, names inside longer words, names that are not this command's dests, flags, comparisons
    ("mounts[2].rates: must be positive", "mounts[2].rates: must be positive"),
    ("mounts[2].rates=3 is negative", "mounts[2].rates=3 is negative"),
    ("options.timestep=1e-4 is too large", "options.timestep=1e-4 is too large"),
    ("nmount=3 and static_ratio=1.4", "nmount=3 and static_ratio=1.4"),
    ('frf_excitation="torque:y"', 'frf_excitation="torque:y"'),
    ("--timestep=1e-4 given", "--timestep=1e-4 given"),
    ("timestep==1e-4", "timestep==1e-4"),
    ("the timestep is too large", "the timestep is too large"),
    ("", ""),
])
def test_translate_names_the_flags_of_the_running_command(message, expected):
    assert translate(message, VERIFY) == expected


def test_translate_without_flags_leaves_the_message():
    assert translate('timestep=1e-4 and mounts="weld"', {}) == 'timestep=1e-4 and mounts="weld"'


def test_each_parser_records_its_dests_first_long_flags():
    parser = build_parser()
    verify = parser.commands["verify"].flags
    assert verify["fit_tables"] == "--fit-tables" and verify["timestep"] == "--timestep" and verify["frf"] == "--frf"
    assert "help" not in verify and "input" not in verify  # -h/--help and the positional input are no parameters
    assert parser.commands["solve"].flags["output"] == "--output"  # -o/--output: the long spelling
    assert parser.commands["transient"].flags["slow_motion"] == "--slow-motion"
    assert parser.commands["report"].flags["idle_rpm"] == "--idle-rpm"
    assert "mount" in parser.commands["dynamic-stiffness"].flags and "mount" not in verify


def _failing_verify(monkeypatch, exc, warning=None):
    from engsim.sim import verify as verify_mod

    def failing(*args, **kwargs):
        if warning:
            warnings.warn(warning)
        raise exc

    monkeypatch.setattr(verify_mod, "verify", failing)


def test_a_library_error_names_the_flags_on_the_command_line(capsys, monkeypatch):
    from engsim.errors import OptionError
    _failing_verify(monkeypatch, OptionError('frf=True needs mounts="tendon"; or use timestep=1e-4, '
                                             'or ratio=None; mounts[1].rates is fine'))
    code = main(["verify", "--example", "v6-diesel"])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert err == ("error: --frf needs --mounts tendon; or use --timestep 1e-4, or without --ratio; "
                   "mounts[1].rates is fine\n")


def test_a_simulation_error_and_a_warning_name_the_flags(capsys, monkeypatch):
    from engsim.errors import SimulationError
    _failing_verify(monkeypatch, SimulationError("diverged at timestep=0.002"), warning="fit_tables=\"maxwell\" used")
    code = main(["verify", "--example", "v6-diesel"])
    err = capsys.readouterr().err
    assert code == 1
    assert err.splitlines() == ["error: verify could not be completed: diverged at --timestep 0.002",
                                "warning: --fit-tables maxwell used"]


def test_only_the_running_commands_dests_are_translated(capsys, monkeypatch):
    """``mount`` is a dest of dynamic-stiffness, not of solve: solve's message keeps ``mount=``."""
    from engsim.analysis import solution
    from engsim.errors import OptionError

    def failing(*args, **kwargs):
        raise OptionError('mount="mount1" and ratio=2')

    monkeypatch.setattr(solution, "solve", failing)
    assert main(["solve", "--example", "v6-diesel"]) == 2
    assert capsys.readouterr().err == 'error: mount="mount1" and --ratio 2\n'


def test_a_file_error_is_not_translated(capsys, tmp_path):
    missing = tmp_path / "ratio=2.toml"
    assert main(["solve", str(missing)]) == 2
    err = capsys.readouterr().err
    assert "ratio=2.toml" in err and "--ratio" not in err


def test_an_input_errors_location_is_not_translated(capsys, monkeypatch):
    """The file name of an InputError is the user's: ``ratio=2.toml`` stays; its message is translated."""
    from engsim.errors import InputError
    _failing_verify(monkeypatch, InputError("timestep=0.5 is too large", path="ratio=2.toml", line=3,
                                            field="event.timestep"))
    assert main(["verify", "--example", "v6-diesel"]) == 2
    assert capsys.readouterr().err == "error: ratio=2.toml:3: event.timestep: --timestep 0.5 is too large\n"

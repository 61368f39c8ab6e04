"""The HTML design report computes nothing: :func:`engsim.workflows.report.build_report` computes every result
into a :class:`~engsim.report.html.results.DesignResults`, then :mod:`engsim.report.html` only formats it.

Checked here: no module of ``engsim/report/`` imports the simulation, the renderer, MuJoCo or the workflows
(not even inside a function; the one documented exception is the deprecated alias of ``build_report``); the
page rendered from computed results is the page ``build_report`` writes, with every analysis function
replaced by one that fails; the deprecated aliases warn and name their new home; the batch index's and the
include reader's messages name Python parameters, not command-line flags.
"""

from __future__ import annotations

import ast
import dataclasses
import json
import warnings
from pathlib import Path

import pytest

from engsim.errors import InputError, OptionError
from engsim.examples import example_path
from engsim.io import read_input

REPORT = Path(__file__).resolve().parents[1] / "engsim" / "report"
#: what the report package never imports (the computing side)
FORBIDDEN = ("engsim.sim", "engsim.render", "mujoco", "engsim.workflows", "engsim.cli")
#: (importing module, imported module): the deprecated alias of build_report (tests/test_architecture.py's)
ALLOWED = {("engsim.report.html", "engsim.workflows")}


def _imports(path: Path):
    module = ".".join(path.relative_to(REPORT.parents[1]).with_suffix("").parts)
    module = module.removesuffix(".__init__")
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            yield module, node.lineno, [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([node.module] if node.module else []))
            yield module, node.lineno, [base]


def test_the_report_package_imports_no_simulation_renderer_or_workflow():
    bad = []
    for path in sorted(REPORT.rglob("*.py")):
        for module, line, names in _imports(path):
            for name in names:
                hit = [f for f in FORBIDDEN if name == f or name.startswith(f + ".")]
                if hit and (module, hit[0]) not in ALLOWED:
                    bad.append(f"{path.relative_to(REPORT.parents[1])}:{line}: {module} imports {name}")
    assert not bad, "\n".join(bad)


@pytest.fixture(scope="module")
def computed():
    from engsim.report.html import ReportOptions
    from engsim.workflows.report import compute_results
    system = read_input(example_path("v6-diesel"))
    options = ReportOptions(picture=False, idle_rpm=750.0, excitations=("torque:crank", "force:z@mount1"))
    return system, options, compute_results(system, options)


def test_the_results_hold_every_number_the_page_shows(computed):
    system, options, r = computed
    assert dataclasses.is_dataclass(r) and r.__dataclass_params__.frozen
    assert r.system is system and r.given is system and r.operating_point is None
    assert [x.excitation.label for x in r.responses][1] == "unit force along z at mount1"
    assert r.idle is not None and r.idle.rpm == 750.0
    assert r.damped_modes is not None and r.dynamic is None  # frequency-independent mounts
    assert r.verification is None and r.verified is None and r.picture_png is None and r.videos is None
    assert r.static_ratios.shape == (system.n_mounts,)
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.idle = None


def test_the_page_is_formatted_from_the_results_alone(computed, monkeypatch):
    """render_report with every analysis entry point failing gives the page build_report gives."""
    from engsim.analysis import dynamic_stiffness, frf, operating_point, solution
    from engsim.report.html import render_report
    from engsim.workflows.report import build_report
    system, options, r = computed
    expected, expected_result = build_report(system, options=options)

    def refuse(*args, **kwargs):
        raise AssertionError("the page computed a result of its own")

    for mod, names in ((frf, ("frequency_response", "damped_modes", "idle_shake", "parse_excitation",
                              "frequency_grid")), (solution, ("solve",)), (operating_point, ("solve_at",)),
                       (dynamic_stiffness, ("effective_frequencies", "loss_peak_hz"))):
        for name in names:
            monkeypatch.setattr(mod, name, refuse)
    text, result = render_report(r)
    assert text == expected and result == expected_result
    assert result.sections == ("input", "matrices", "modes", "kinetic-energy", "axes", "statics", "frf", "idle")


def test_a_design_with_frequency_dependent_mounts_has_their_results():
    from engsim.report.html import ReportOptions
    from engsim.workflows.report import compute_results
    system = read_input(example_path("v6-diesel-hydro-table"))
    r = compute_results(system, ReportOptions(picture=False))
    assert r.damped_modes is None and r.dynamic is not None
    assert len(r.dynamic.axes) >= 1 and len(r.dynamic.effective.effective_hz) == system.n_dof
    tables = [a for a in r.dynamic.axes if a.axis.model.kind == "table"]
    assert all(a.peak_hz is None and a.peak_loss_deg is None for a in tables)


def test_progress_counts_every_stage_once(computed):
    from engsim.workflows.report import build_report
    system, options, _ = computed
    seen = []
    build_report(system, options=options, progress=lambda done, total, stage: seen.append((done, total, stage)))
    assert [d for d, _, _ in seen] == list(range(1, len(seen) + 1)) and {t for _, t, _ in seen} == {len(seen)}
    assert [s for _, _, s in seen] == ["solve", "forced response 1/2", "forced response 2/2", "idle shake", "tables",
                                      "statics", "page"]


@pytest.mark.parametrize("name", ["build_report", "write_report"])
def test_the_old_path_is_a_deprecated_alias(name):
    import engsim.report.html as html
    import engsim.workflows.report as workflow
    with pytest.warns(DeprecationWarning, match=f"engsim.workflows.report.{name}"):
        got = getattr(html, name)
    assert got is getattr(workflow, name)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert html.ReportOptions is not None and html.build_batch_index is not None  # the rest: no warning
    with pytest.raises(AttributeError):
        html.no_such_name  # noqa: B018


def _summary(d: Path):
    d.mkdir()
    head = ["key", "source", "label", "status"] + [f"f{j}_hz" for j in range(1, 3)] + \
        [f"mode{j}_dominant_ke_percent" for j in range(1, 3)] + ["verify_max_rel_error", "error"]
    rows = [["k0", "s.toml", "a", "ok", "4.0", "5.0", "80", "90", "", ""],
            ["k1", "s.toml", "b", "ok", "3.0", "6.0", "70", "95", "", ""]]
    (d / "summary.csv").write_text("\n".join(",".join(r) for r in [head] + rows) + "\n")
    (d / "summary.json").write_text(json.dumps({"cases": 2, "failed": 0}))


def test_the_batch_index_messages_name_parameters(tmp_path):
    from engsim.report.html import build_batch_index, ranked_keys
    _summary(tmp_path / "b")
    assert ranked_keys(tmp_path / "b", sort="f1_hz") == ("k1", "k0")
    for kwargs, text in ((dict(sort="nope"), "report_sort='nope': not a summary column; use one of"),
                         (dict(worst="middle"), "report_worst='middle': must be low or high"),
                         (dict(sort="verify_max_rel_error"),
                          "report_sort='verify_max_rel_error': the column has no numbers in this batch")):
        with pytest.raises(OptionError) as info:
            build_batch_index(tmp_path / "b", **kwargs)
        assert text in str(info.value) and "--" not in str(info.value)


def test_an_include_that_is_not_json_names_the_parameter(tmp_path):
    from engsim.report.html import read_include
    bad = tmp_path / "bad.json"
    bad.write_text('{"a": 1,\n oops}\n')
    with pytest.raises(InputError) as info:
        read_include(bad)
    assert info.value.line == 2 and info.value.field == f"include={str(bad)!r}"
    assert "--" not in str(info.value) and "not JSON" in str(info.value)

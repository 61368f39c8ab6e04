"""The published JSON Schemas (docs/schemas/*.schema.json, draft 2020-12) hold every ``--json`` output and the
batch's ``summary.json`` and ``results.jsonl``: each schema is a valid schema, each command's output on the
bundled examples validates against its schema, and a command that gains ``--json`` without a schema fails here.
docs/json.md describes the outputs key by key."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest
from jsonschema import Draft202012Validator

from engsim import example_path
from engsim.cli import build_parser, main
from systems import inline_crank_train

ROOT = Path(__file__).resolve().parents[1]
SCHEMAS = ROOT / "docs" / "schemas"

#: The schemas that are not a command's ``--json``: the files ``engsim batch`` writes.
BATCH_SCHEMAS = {"batch-summary", "batch-results"}


def _example(name: str, file: str) -> str:
    return str(example_path(name).parent / file)


#: the test data files (bodies with fewer than six DOF)
DATA = Path(__file__).resolve().parent / "data"

#: (schema, command line, exit code): one run per command and example ("{tmp}" is the test's folder).
RUNS = [
    ("solve", ["solve", "--example", "v6-diesel", "--json"], 0),
    ("solve", ["solve", "--example", "v6-diesel-cradle", "--json", "--normalization", "mass"], 0),
    ("solve", ["solve", "--example", "v6-diesel-loaded", "--case", "wot-first-gear", "--json"], 0),
    ("static", ["static", "--example", "v6-diesel-loaded", "--json"], 0),
    ("solve", ["solve", str(DATA / "reduced_block.toml"), "--json"], 0),  # a body with fewer than six DOF
    ("solve", ["solve", str(DATA / "reduced_vehicle.toml"), "--json"], 0),
    ("static", ["static", str(DATA / "reduced_vehicle.toml"), "--json"], 0),
    ("frf", ["frf", str(DATA / "reduced_vehicle.toml"), "--n", "20", "--point", "m1", "--json"], 0),
    ("frf", ["frf", "--example", "v6-diesel", "--n", "40", "--idle-rpm", "700", "--point", "mount1", "--json"], 0),
    ("frf", ["frf", "--example", "v6-diesel-cradle", "--n", "40", "--point", "cradle", "--json"], 0),
    ("frf", ["frf", "--example", "v6-diesel-hydro", "--n", "40", "--json"], 0),
    ("frf", ["frf", "--example", "v6-diesel-hydro", "--n", "20", "--excite", "base:mount1", "--excite",
             "base:mount2:lateral", "--gain", "mount2=-1", "--delay", "mount2=0.02", "--point", "mount3", "--json"], 0),
    ("frf", ["frf", "--example", "v6-diesel", "--n", "20", "--excite", "torque:y", "--excite", "force:z@mount1",
             "--json"], 0),
    ("frf", ["frf", "--example", "v6-diesel-hydro-table", "--n", "40", "--json"], 0),
    ("dynamic-stiffness", ["dynamic-stiffness", "--example", "v6-diesel-hydro", "--mount", "mount1", "--n", "40",
                           "--json"], 0),
    ("dynamic-stiffness", ["dynamic-stiffness", "--example", "v6-diesel-hydro-table", "--mount", "mount2", "--n", "40",
                           "--json"], 0),
    ("dynamic-stiffness", ["dynamic-stiffness", "--example", "v6-diesel-decoupler", "--mount", "mount1", "--n", "20",
                           "--amplitude", "0.05mm,1mm", "--json"], 0),
    ("frf", ["frf", "--example", "v6-diesel-decoupler", "--n", "30", "--json"], 0),
    ("transient", ["transient", "--example", "i4-lanchester", "--event", "{run-up}", "-o", "{tmp}/run-up",
                   "--json"], 0),
    ("fit-mount", ["fit-mount", _example("v6-diesel-hydro", "mount2-compression.csv"), "--model", "hydraulic",
                   "--json"], 0),
    ("fit-mount", ["fit-mount", _example("v6-diesel-hydro", "mount1-compression-0.1mm.csv") + "@0.1mm",
                   _example("v6-diesel-hydro", "mount1-compression-1mm.csv") + "@1mm", "--model", "hydraulic",
                   "--decoupler", "--decoupler-stop-stiffness", "5e6", "--decoupler-stop-damping", "500", "--json"], 0),
    ("verify", ["verify", "--example", "v6-diesel", "--json"], 0),
    ("verify", ["verify", "--example", "v6-diesel-hydro", "--frf", "--json"], 0),
    ("verify", ["verify", "--example", "v6-diesel-vehicle", "--frf", "--excite", "base:tyre_fl", "--json"], 0),
    ("sensitivity", ["sensitivity", "--example", "v6-diesel", "--damped", "--json"], 0),
    ("optimize", ["optimize", "--example", "v6-diesel", "--design", _example("v6-diesel", "design.toml"),
                  "--method", "local", "--tolerance", "rates=5%", "-o", "{tmp}/opt.toml", "--json"], 0),
    ("calibrate", ["calibrate", "--example", "v6-diesel", "--measured", _example("v6-diesel", "measured.toml"),
                   "-o", "{tmp}/cal.toml", "--json"], 0),
    ("transient", ["transient", "--example", "v6-diesel-loaded", "--event", _example("v6-diesel-loaded", "tip-in.toml"),
                   "-o", "{tmp}/tip-in", "--json"], 0),
]

#: The commands of the crank-train excitation, when they are registered: their runs join RUNS then, on the bundled
#: example with a crank train, or (while there is none) on the cradle example with the crank train below.
CRANK_TRAIN_EXAMPLE = "i4-lanchester"
OPTIONAL_RUNS = {
    "excitation": ("excitation", ["excitation", "{crank-train}", "--rpm", "3000", "--json"], 0),
    "orders": ("orders", ["orders", "{crank-train}", "--rpm", "1000:6000:500", "--json"], 0),
}
#: On a system with bodies of fewer than six DOF and a bushing with rotational rates (the ``mount_moments`` keys).
RUNS += [("orders", ["orders", "{reduced-crank-train}", "--rpm", "800:3000:200", "--json"], 0),
         ("excitation", ["excitation", "{reduced-crank-train}", "--rpm", "3000", "--json"], 0)]

#: An inline two-cylinder crank train in the explicit form (SI, as the cradle example; its crank axis is Y, up Z):
#: the schema runs need a [crank_train], not these numbers.
CRANK_TRAIN = inline_crank_train((1.54, -0.05, 0.55))


def _registered() -> set:
    return set(build_parser().commands)


RUNS += [run for command, run in OPTIONAL_RUNS.items() if command in _registered()]

#: Slower or rarer forms, run with the slow tests.
SLOW_RUNS = [
    ("verify", ["verify", "--example", "v6-diesel-cradle", "--json"], 0),
    ("verify", ["verify", "--example", "v6-diesel-loaded", "--case", "wot-first-gear", "--json"], 0),
    ("verify", ["verify", "--example", "v6-diesel", "--mounts", "weld", "--json"], 0),
    ("verify", ["verify", "--example", "v6-diesel", "--frf", "--json"], 0),
    ("verify", ["verify", "--example", "v6-diesel-hydro-table", "--frf", "--fit-tables", "maxwell", "--json"], 0),
    ("optimize", ["optimize", "--example", "v6-diesel", "--design", _example("v6-diesel", "design.toml"),
                  "--method", "local", "--verify", "-o", "{tmp}/opt.toml", "--json"], 0),
    ("sensitivity", ["sensitivity", "--example", "v6-diesel-cradle", "--parameters", "mount1.*", "--json"], 0),
    # the vehicle example: bodies with fewer than six DOF, named points, a road input at the front wheels
    ("solve", ["solve", "--example", "v6-diesel-vehicle", "--json"], 0),
    ("frf", ["frf", "--example", "v6-diesel-vehicle", "--excite", "base:tyre_fl", "--excite", "base:tyre_fr",
             "--n", "20", "--json"], 0),
    ("sensitivity", ["sensitivity", "--example", "v6-diesel-vehicle", "--parameters", "spring_fl.*", "--json"], 0),
]


def _refuse(constant):
    raise AssertionError(f"not strict JSON: {constant}")


def _strict(text: str):
    return json.loads(text, parse_constant=_refuse)


def _schema_names() -> set:
    return {p.name[:-len(".schema.json")] for p in SCHEMAS.glob("*.schema.json")}


_VALIDATORS: dict = {}


def validator(name: str) -> Draft202012Validator:
    if name not in _VALIDATORS:
        schema = json.loads((SCHEMAS / f"{name}.schema.json").read_text(encoding="utf-8"))
        Draft202012Validator.check_schema(schema)
        _VALIDATORS[name] = Draft202012Validator(schema)
    return _VALIDATORS[name]


def assert_valid(name: str, doc, what: str = ""):
    errors = sorted(validator(name).iter_errors(doc), key=lambda e: list(e.absolute_path))
    assert not errors, f"{what or name}: " + "\n".join(
        f"{'/'.join(map(str, e.absolute_path)) or '(top)'}: {e.message[:300]}" for e in errors[:10])


def _crank_train_input(tmp_path) -> str:
    """The bundled example with a crank train, else the cradle example with :data:`CRANK_TRAIN` added."""
    from engsim.examples import EXAMPLES
    if CRANK_TRAIN_EXAMPLE in EXAMPLES:
        return str(example_path(CRANK_TRAIN_EXAMPLE))
    path = tmp_path / "crank-train.toml"
    path.write_text(example_path("v6-diesel-cradle").read_text(encoding="utf-8") + CRANK_TRAIN, encoding="utf-8")
    return str(path)


#: A short run-up of the inline four (a quarter of a second): the transient's run-up and order-track keys.
RUN_UP = '[event]\nname = "run-up"\nshape = "run-up"\nrpm = [3000, 3150]\nduration = 0.25\n'


def _argument(a: str, tmp_path) -> str:
    if a == "{crank-train}":
        return _crank_train_input(tmp_path)
    if a == "{reduced-crank-train}":
        path = tmp_path / "reduced-crank-train.toml"
        text = (DATA / "reduced_vehicle.toml").read_text(encoding="utf-8")
        text = text.replace('name = "m1"\n', 'name = "m1"\nrotational_rates = [500.0, 300.0, 300.0]\n'
                            'rotational_viscous = [1.0, 1.0, 1.0]\n', 1)
        path.write_text(text + CRANK_TRAIN, encoding="utf-8")
        return str(path)
    if a == "{run-up}":
        path = tmp_path / "run-up.toml"
        path.write_text(RUN_UP, encoding="utf-8")
        return str(path)
    return a.replace("{tmp}", str(tmp_path))


#: Each command line's document, once per session (the negative tests mutate copies).
_OUTPUTS: dict = {}


def _run(capsys, argv, tmp_path, code=0):
    key = tuple(argv)
    if key not in _OUTPUTS:
        args = [_argument(a, tmp_path) for a in argv]
        got = main(args)
        out = capsys.readouterr().out
        assert got == code, (args, got)
        _OUTPUTS[key] = (_strict(out), tmp_path)
    return copy.deepcopy(_OUTPUTS[key][0])


# ---------------------------------------------------------------------------------------------------- the schemas
@pytest.mark.parametrize("name", sorted(_schema_names()))
def test_every_schema_is_a_valid_draft_2020_12_schema(name):
    schema = json.loads((SCHEMAS / f"{name}.schema.json").read_text(encoding="utf-8"))
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    Draft202012Validator.check_schema(schema)


def _objects(schema, path=""):
    """Every (path, subschema) of ``schema`` that lists properties (the ``if`` of a condition excluded)."""
    if isinstance(schema, dict):
        if "properties" in schema:
            yield path, schema
        for k, v in schema.items():
            if k != "if":
                yield from _objects(v, f"{path}/{k}")
    elif isinstance(schema, list):
        for i, v in enumerate(schema):
            yield from _objects(v, f"{path}/{i}")


@pytest.mark.parametrize("name", sorted(_schema_names()))
def test_every_key_is_described_and_every_object_says_whether_it_is_closed(name):
    """A key's meaning and unit are in its "description"; an object's keys are closed or open on purpose."""
    schema = json.loads((SCHEMAS / f"{name}.schema.json").read_text(encoding="utf-8"))
    undescribed = [f"{path}/{key}" for path, obj in _objects(schema) for key, sub in obj["properties"].items()
                   if isinstance(sub, dict) and not sub.get("description")]
    assert not undescribed, f"docs/schemas/{name}.schema.json: keys without a description (meaning, unit): " \
                            f"{undescribed[:8]}"
    unstated = [path or "(top)" for path, obj in _objects(schema) if "additionalProperties" not in obj]
    assert not unstated, f"docs/schemas/{name}.schema.json: objects without additionalProperties: {unstated[:8]}"


def _json_commands() -> set:
    parser = build_parser()
    return {name for name, sub in parser.commands.items()
            if any("--json" in a.option_strings for a in sub._actions)}


def test_every_command_with_json_has_a_schema_and_every_schema_an_output():
    commands = _json_commands()
    names = _schema_names()
    assert commands - names == set(), (
        f"engsim {sorted(commands - names)} accept --json but have no docs/schemas/NAME.schema.json: add one "
        "(draft 2020-12, like the others there), a run of the command in RUNS of tests/test_json_schemas.py and its "
        "section in docs/json.md")
    assert names - commands - BATCH_SCHEMAS == set(), (
        f"docs/schemas has a schema for no command with --json: {sorted(names - commands - BATCH_SCHEMAS)}")
    assert BATCH_SCHEMAS <= names


def test_every_schema_is_exercised_here():
    missing = _schema_names() - {s for s, _, _ in RUNS} - BATCH_SCHEMAS
    assert not missing, f"no run validates docs/schemas/{sorted(missing)}: add the command's run to RUNS here"


def test_the_page_links_every_schema():
    page = (ROOT / "docs" / "json.md").read_text(encoding="utf-8")
    missing = [n for n in _schema_names() if f"(schemas/{n}.schema.json)" not in page]
    assert not missing, f"docs/json.md does not link {missing}"


# ---------------------------------------------------------------------------------------------------- the outputs
@pytest.mark.parametrize("name, argv, code", RUNS, ids=[" ".join(a[:3]) + f" #{i}" for i, (_, a, _) in enumerate(RUNS)])
def test_the_output_validates(name, argv, code, capsys, tmp_path):
    doc = _run(capsys, argv, tmp_path, code)
    assert_valid(name, doc, " ".join(argv))
    if name == "transient":  # the summary file in the output folder is the same document
        folder = _OUTPUTS[tuple(argv)][1]
        out = argv[argv.index("-o") + 1].replace("{tmp}/", "")
        written = _strict((folder / out / f"{doc['event']}-summary.json").read_text(encoding="utf-8"))
        assert written == doc


@pytest.mark.slow
@pytest.mark.parametrize("name, argv, code", SLOW_RUNS,
                         ids=[" ".join(a[:3]) + f" #{i}" for i, (_, a, _) in enumerate(SLOW_RUNS)])
def test_the_slower_forms_validate(name, argv, code, capsys, tmp_path):
    assert_valid(name, _run(capsys, argv, tmp_path, code), " ".join(argv))


def _study(tmp_path) -> Path:
    p = tmp_path / "rates.study.toml"
    p.write_text('example = "v6-diesel"\n[doe]\ntype = "full-factorial"\n[[doe.parameters]]\n'
                 'name = "mount1.rates.compression"\nvalues = [180000.0, 260000.0]\n'
                 '[targets]\nmin_dominant_ke_percent = 80\nfrequency_band_hz = [4.0, 20.0]\n', encoding="utf-8")
    return p


def _batch_files(out: Path) -> tuple:
    summary = _strict((out / "summary.json").read_text(encoding="utf-8"))
    lines = [_strict(line) for line in (out / "results.jsonl").read_text(encoding="utf-8").splitlines()]
    return summary, lines


def test_a_batch_study_validates(capsys, tmp_path):
    assert main(["batch", "--study", str(_study(tmp_path)), "-o", str(tmp_path / "out"), "--workers", "1"]) == 0
    capsys.readouterr()
    summary, lines = _batch_files(tmp_path / "out")
    assert_valid("batch-summary", summary)
    assert len(lines) == 2
    for rec in lines:
        assert_valid("batch-results", rec, rec.get("label", ""))
    # the mutated files are refused: a missing count, an unknown key, a number as a string, an ok case with an error
    assert not validator("batch-summary").is_valid({k: v for k, v in summary.items() if k != "cases"})
    assert not validator("batch-summary").is_valid({**summary, "unexpected_key": 1})
    rec = lines[0]
    assert not validator("batch-results").is_valid({**rec, "unexpected_key": 1})
    assert not validator("batch-results").is_valid({**rec, "frequencies_hz": ["NaN", *rec["frequencies_hz"][1:]]})
    assert not validator("batch-results").is_valid({**rec, "error": "an ok case has no error"})


def test_a_batch_of_files_with_a_failed_case_and_several_bodies_validates(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("not toml\n", encoding="utf-8")
    files = [str(example_path("v6-diesel")), str(example_path("v6-diesel-cradle")), str(bad)]
    main(["batch", *files, "-o", str(tmp_path / "out"), "--workers", "1"])  # exit 1: one case failed
    capsys.readouterr()
    summary, lines = _batch_files(tmp_path / "out")
    assert_valid("batch-summary", summary)
    assert sorted(r["status"] for r in lines) == ["failed", "ok", "ok"]
    for rec in lines:
        assert_valid("batch-results", rec, rec.get("label", ""))


@pytest.mark.slow
def test_a_verified_batch_validates(capsys, tmp_path):
    main(["batch", str(example_path("v6-diesel")), "-o", str(tmp_path / "out"), "--verify", "--workers", "1"])
    capsys.readouterr()
    summary, lines = _batch_files(tmp_path / "out")
    assert_valid("batch-summary", summary)
    assert "verify" in lines[0]
    assert_valid("batch-results", lines[0])


# ---------------------------------------------------------------------------------------------------- the contract
@pytest.fixture(scope="module")
def solve_doc():
    import engsim
    from engsim.report.text import to_dict
    return json.loads(json.dumps(to_dict(engsim.solve(engsim.read_input(example_path("v6-diesel"))))))


def test_a_closed_object_refuses_an_unknown_key_and_a_missing_one(solve_doc):
    assert_valid("solve", solve_doc)
    extra = copy.deepcopy(solve_doc)
    extra["frequency_hz"] = extra["frequencies_hz"]
    assert not validator("solve").is_valid(extra)
    missing = copy.deepcopy(solve_doc)
    del missing["static_deflection"]["cg"]
    assert not validator("solve").is_valid(missing)
    short = copy.deepcopy(solve_doc)
    short["up"] = short["up"][:2]
    assert not validator("solve").is_valid(short)


def test_gravity_is_a_positive_number_in_m_s2_where_published(solve_doc):
    assert not validator("solve").is_valid({**solve_doc, "gravity_m_s2": "9.8"})
    assert not validator("solve").is_valid({**solve_doc, "gravity_m_s2": 0.0})
    for name in ("solve", "static", "frf"):
        published = validator(name).schema
        assert "gravity_m_s2" in published["required"]
        assert published["properties"]["gravity_m_s2"]["type"] == "number"
        assert published["properties"]["gravity_m_s2"]["exclusiveMinimum"] == 0


def _first_run(name: str) -> tuple:
    return next(run for run in RUNS if run[0] == name)


def _number_paths(doc, path=()):
    """The paths of the document's numbers (not booleans), depth first."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _number_paths(v, path + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _number_paths(v, path + (i,))
    elif isinstance(doc, (int, float)) and not isinstance(doc, bool):
        yield path


def _set(doc, path, value):
    for k in path[:-1]:
        doc = doc[k]
    doc[path[-1]] = value


@pytest.mark.parametrize("name", sorted(_schema_names() - BATCH_SCHEMAS))
def test_a_mutated_document_is_rejected(name, capsys, tmp_path):
    """Each schema refuses the real output with a required key removed, an unknown key added (the documents are
    closed) and a number written as the string the non-strict writers put there: so the validation can fail."""
    if name not in {s for s, _, _ in RUNS}:
        pytest.fail(f"no run of docs/schemas/{name}.schema.json in RUNS")
    _, argv, code = _first_run(name)
    doc = _run(capsys, argv, tmp_path, code)
    check = validator(name)
    assert check.is_valid(doc)
    required = check.schema.get("required") or check.schema["oneOf"][0]["required"]
    for key in required:
        if key in doc:
            assert not check.is_valid({k: v for k, v in doc.items() if k != key}), f"{name} without {key}"
            break
    assert not check.is_valid({**doc, "unexpected_key": 1}), f"{name} with an unknown key"
    paths = list(_number_paths(doc))
    assert paths, f"{name}: no number in the document"
    for path in (paths[0], paths[len(paths) // 2], paths[-1]):
        bad = copy.deepcopy(doc)
        _set(bad, path, "NaN")
        assert not check.is_valid(bad), f"{name}: the string 'NaN' accepted at {'/'.join(map(str, path))}"


def test_a_null_reason_is_allowed_beside_a_number_of_the_strict_writer(capsys, tmp_path):
    doc = _run(capsys, ["dynamic-stiffness", "--example", "v6-diesel-hydro", "--mount", "mount1", "--n", "20",
                        "--json"], tmp_path)
    nan = {**doc, "loss_peak_hz": None, "loss_peak_hz_null_reason": "not a number"}
    assert_valid("dynamic-stiffness", nan)
    assert not validator("dynamic-stiffness").is_valid({**nan, "loss_peak_hz_null_reason": "huge"})
    assert not validator("dynamic-stiffness").is_valid({**doc, "reference_rate_n_per_m": None})

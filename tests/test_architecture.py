"""The house's rules, checked over the source (``ast``, every import, function-level ones included).

The layers, top to bottom (docs/architecture.md draws them).  A module imports from its own layer's
package and from the layers below, never from above; the packages named on one line are independent of
each other (neither imports the other):

1. ``engsim`` (the Python API), ``engsim.cli``, ``engsim.workflows``, ``engsim.interactive``,
   ``engsim.testing``, ``engsim.__main__`` -- commands and end-to-end tasks
2. ``engsim.report`` -- text, JSON, plots and HTML of results computed before (no MuJoCo)
3. ``engsim.studies`` -- optimization, DOE and batch, calibration (no MuJoCo: a verifier is handed in)
4. ``engsim.render`` -- stills and videos
5. ``engsim.sim`` -- the MuJoCo side
6. ``engsim.io`` | ``engsim.analysis`` -- file formats | the linear analysis
7. ``engsim.parameters`` -- named parameters of a layout
8. ``engsim.model`` -- bodies, mounts, units
9. ``engsim.versions``, ``engsim.util``, ``engsim.examples`` -- leaves
10. ``engsim.errors`` -- the one error family

Further rules: MuJoCo is imported only by ``sim`` and ``render`` (and the commands that run them);
no import cycle between modules; no private name (one leading underscore) imported from another
module; no function over :data:`MAX_FUNCTION_LINES` lines; every package's docstring names each of
its public modules; no library message names a command-line flag (the CLI adds its flags' names).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "engsim"

LAYERS = (
    ("engsim", "engsim.cli", "engsim.workflows", "engsim.interactive", "engsim.testing", "engsim.__main__",
     "engsim.web"),
    ("engsim.report",),
    ("engsim.studies",),
    ("engsim.render",),
    ("engsim.sim",),
    ("engsim.io", "engsim.analysis"),
    ("engsim.parameters",),
    ("engsim.model",),
    ("engsim.versions", "engsim.util", "engsim.examples"),
    ("engsim.errors",),
)
#: packages of one layer that may import each other (the top layer's commands and tasks build on each other)
SHARED_LAYER = {0}
#: packages that never import MuJoCo, even lazily
NO_MUJOCO = ("engsim.model", "engsim.parameters", "engsim.analysis", "engsim.io", "engsim.studies",
             "engsim.report", "engsim.errors", "engsim.versions", "engsim.util", "engsim.examples")
#: the longest function allowed (a function longer than this holds several steps: split it on them)
MAX_FUNCTION_LINES = 150
#: kept exceptions to the layers: (importer, imported) -> why
EXCEPTIONS: dict = {
    ("engsim.report.html", "engsim.workflows.report"): "deprecated alias of build_report for one release",
}


def _modules() -> dict:
    out = {}
    for p in sorted(ROOT.rglob("*.py")):
        parts = p.relative_to(ROOT.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = (p, ast.parse(p.read_text(encoding="utf-8"), filename=str(p)))
    return out


MODULES = _modules()


def _imports(name: str, tree) -> list:
    """(line, imported module, imported name or None) of every import in the module, at any depth."""
    path = MODULES[name][0]
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name, None) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            for a in node.names:
                full = f"{mod}.{a.name}"
                out.append((node.lineno, full, None) if full in MODULES else (node.lineno, mod, a.name))
    return out


def _package(module: str) -> str:
    parts = module.split(".")
    return ".".join(parts[:2]) if len(parts) > 1 else module


def _layer(module: str) -> int:
    pkg = _package(module)
    for i, layer in enumerate(LAYERS):
        if pkg in layer:
            return i
    raise AssertionError(f"{module}: in no layer of tests/test_architecture.py; add its package to LAYERS")


def _engsim_edges():
    for name, (path, tree) in MODULES.items():
        for line, mod, attr in _imports(name, tree):
            if mod == "engsim" or mod.startswith("engsim."):
                yield name, path, line, mod, attr


def test_every_package_is_in_a_layer():
    for name in MODULES:
        _layer(name)


def test_imports_go_down_the_layers():
    bad = []
    for name, path, line, mod, _ in _engsim_edges():
        a, b = _layer(name), _layer(mod)
        same_pkg = _package(name) == _package(mod)
        if same_pkg or (name, mod) in EXCEPTIONS:
            continue
        if b < a or (b == a and a not in SHARED_LAYER):
            bad.append(f"{path.relative_to(ROOT.parent)}:{line}: {name} imports {mod} "
                       f"({'a higher layer' if b < a else 'a package of its own layer'})")
    assert not bad, "\n".join(bad)


def test_mujoco_only_on_the_simulation_side():
    bad = [f"{MODULES[n][0].relative_to(ROOT.parent)}:{line}: imports {mod}"
           for n, (_, tree) in MODULES.items() if _package(n) in NO_MUJOCO
           for line, mod, _ in _imports(n, tree) if mod == "mujoco" or mod.startswith("mujoco.")]
    assert not bad, "\n".join(bad)


def test_no_import_cycle():
    graph = {n: set() for n in MODULES}
    for name, _, _, mod, _ in _engsim_edges():
        if mod in MODULES and mod != name:
            graph[name].add(mod)
    # Tarjan's strongly connected components
    index, low, stack, on, comps, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    assert not comps, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in comps)


def test_no_private_name_across_modules():
    bad = []
    for name, path, line, mod, attr in _engsim_edges():
        private_attr = attr is not None and attr.startswith("_") and not attr.startswith("__")
        private_mod = any(p.startswith("_") and not p.startswith("__") for p in mod.split("."))
        if (private_attr or private_mod) and mod != name:
            bad.append(f"{path.relative_to(ROOT.parent)}:{line}: {name} imports {mod}{'.' + attr if attr else ''}")
    assert not bad, "\n".join(bad)


def _module_aliases(name: str, tree) -> dict:
    """Local names bound to engsim modules in the module (``from engsim.analysis import kernel``,
    ``import engsim.sim.verify as v``): name -> module."""
    out = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("engsim") and a.asname:
                    out[a.asname] = a.name
        elif isinstance(node, ast.ImportFrom):
            for line, mod, attr in _imports(name, ast.Module(body=[node], type_ignores=[])):
                if attr is None and mod.startswith("engsim"):
                    out[[a.asname or a.name for a in node.names if mod.endswith("." + a.name)][0]] = mod
    return out


def test_no_private_attribute_of_another_module():
    bad = []
    for name, (path, tree) in MODULES.items():
        aliases = _module_aliases(name, tree)
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                    and node.attr.startswith("_") and not node.attr.startswith("__")
                    and aliases[node.value.id] != name):
                bad.append(f"{path.relative_to(ROOT.parent)}:{node.lineno}: {name} uses "
                           f"{aliases[node.value.id]}.{node.attr}")
    assert not bad, "\n".join(bad)


def test_no_function_over_the_limit():
    bad = []
    for name, (path, tree) in MODULES.items():
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    bad.append(f"{path.relative_to(ROOT.parent)}:{node.lineno}: {node.name} has {n} lines")
    assert not bad, "\n".join(bad)


def test_every_package_docstring_indexes_its_public_modules():
    bad = []
    for name, (path, tree) in MODULES.items():
        if path.name != "__init__.py":
            continue
        doc = ast.get_docstring(tree) or ""
        for child in sorted(path.parent.iterdir()):
            stem = child.stem if child.suffix == ".py" else child.name if (child / "__init__.py").exists() else None
            if not stem or stem.startswith("_"):
                continue
            if not re.search(rf"\b{re.escape(name)}\.{re.escape(stem)}\b", doc):
                bad.append(f"{path.relative_to(ROOT.parent)}: the docstring does not name {name}.{stem}")
    assert not bad, "\n".join(bad)


_FLAG = re.compile(r"(?<![\w-])--[a-z][a-z0-9-]*")


def _strings(node):
    for sub in ast.walk(node):
        if isinstance(sub, ast.Constant) and isinstance(sub.value, str):
            yield sub.value


@pytest.mark.parametrize("rule", ["raise"])
def test_library_messages_name_no_command_line_flag(rule):
    bad = []
    for name, (path, tree) in MODULES.items():
        if _layer(name) == 0:
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.Raise) and node.exc is not None:
                for s in _strings(node.exc):
                    m = _FLAG.search(s)
                    if m:
                        bad.append(f"{path.relative_to(ROOT.parent)}:{node.lineno}: names {m.group()}")
    assert not bad, "\n".join(bad)

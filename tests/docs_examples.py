"""The runner of the documentation's examples (README.md and docs/*.md), used by tests/test_docs.py.

A page's fenced blocks run in order, in a fresh folder of their own:

- ```` ```toml title="engine.toml" ```` (any language with a ``title``): the block's text is written to that
  file first, so that the commands below can read it;
- ```` ```console ````: each line starting with ``$ `` is a shell command (``engsim`` is the one of the test
  run's environment); the lines after it, up to the next ``$ ``, are its expected standard output. An
  expected line matches when equal after trailing spaces; ``...`` inside a line matches any text, and a line
  holding only ``...`` matches any number of lines. A command must exit 0 (show a failing one as
  ``$ engsim ...; echo "exit $?"``). Nothing shown: only the exit status is checked.
- ```` ```pycon ````: a doctest (``>>>`` / ``...`` prompts, expected output below), ELLIPSIS and
  NORMALIZE_WHITESPACE on, in the page's namespace;
- ```` ```python ````: executed in the page's namespace (its output is not compared).

A block right after a line ``> **Not run by the tests:** REASON`` is skipped; the reason is shown on the page.
"""

from __future__ import annotations

import doctest
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SKIP = re.compile(r"^> \*\*Not run by the tests:\*\*\s*(.*)$")
FENCE = re.compile(r"^(?P<indent> *)(?P<fence>`{3,}|~{3,})\s*(?P<info>[^`]*)$")
TITLE = re.compile(r'title="([^"]+)"')


@dataclass
class Block:
    lang: str
    title: str | None
    text: str
    line: int            # of the opening fence, 1-based
    skip: str | None     # the reason, when not run


def pages() -> list:
    """README.md and every page of docs/ (the generated API reference excluded)."""
    out = [ROOT / "README.md"]
    out += sorted(p for p in (ROOT / "docs").rglob("*.md") if "reference" not in p.relative_to(ROOT / "docs").parts)
    return out


def blocks(text: str) -> list:
    lines = text.split("\n")
    out, i, last_text = [], 0, ""
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            if lines[i].strip():
                last_text = lines[i]
            i += 1
            continue
        fence, indent, info = m.group("fence"), len(m.group("indent")), m.group("info").strip()
        j = i + 1
        while j < len(lines) and not (lines[j].strip().startswith(fence) and lines[j].strip().strip(fence[0]) == ""):
            j += 1
        body = "\n".join(ln[indent:] if ln[:indent].strip() == "" else ln for ln in lines[i + 1:j])
        lang = info.split()[0] if info else ""
        t = TITLE.search(info)
        s = SKIP.match(last_text)
        out.append(Block(lang, t.group(1) if t else None, body + "\n", i + 1, s.group(1).strip() if s else None))
        last_text = ""
        i = j + 1
    return out


def _line_matches(expected: str, got: str) -> bool:
    expected, got = expected.rstrip(), got.rstrip()
    if "..." not in expected:
        return expected == got
    pattern = ".*".join(re.escape(part) for part in expected.split("..."))
    return re.fullmatch(pattern, got) is not None


def output_matches(expected: list, got: list) -> bool:
    """``got`` lines match ``expected`` (``...`` lines match any run of lines, ``...`` in a line any text)."""
    def match(e, g):
        if e == len(expected):
            return g == len(got) or all(not x.strip() for x in got[g:])
        if expected[e].strip() == "...":
            return any(match(e + 1, k) for k in range(g, len(got) + 1))
        return g < len(got) and _line_matches(expected[e], got[g]) and match(e + 1, g + 1)
    while expected and not expected[-1].strip():
        expected = expected[:-1]
    return match(0, 0)


def console_commands(text: str) -> list:
    """(command, expected output lines) of a console block."""
    out, cmd, expect = [], None, []
    lines = text.rstrip("\n").split("\n")
    k = 0
    while k < len(lines):
        ln = lines[k]
        if ln.startswith("$ "):
            if cmd is not None:
                out.append((cmd, expect))
            cmd, expect = ln[2:], []
            while cmd.endswith("\\") and k + 1 < len(lines):
                k += 1
                cmd = cmd[:-1] + "\n" + lines[k]
        elif cmd is not None:
            expect.append(ln)
        k += 1
    if cmd is not None:
        out.append((cmd, expect))
    return out


def environment() -> dict:
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env.setdefault("MUJOCO_GL", "egl")
    env["COLUMNS"] = "100"
    return env


def run_page(path: Path, workdir: Path) -> list:
    """Run every example of the page in ``workdir``; the list of failures (empty: all passed)."""
    failures, namespace = [], {"__name__": "__docs__"}
    env = environment()
    rel = path.relative_to(ROOT)
    old = os.getcwd()
    os.chdir(workdir)
    try:
        for b in blocks(path.read_text(encoding="utf-8")):
            where = f"{rel}:{b.line}"
            if b.skip is not None:
                if not b.skip:
                    failures.append(f"{where}: a block is skipped without a reason")
                continue
            if b.title:
                (workdir / b.title).parent.mkdir(parents=True, exist_ok=True)
                (workdir / b.title).write_text(b.text, encoding="utf-8")
            if b.lang == "console":
                for cmd, expect in console_commands(b.text):
                    r = subprocess.run(["bash", "-c", "set -o pipefail\n" + cmd], cwd=workdir, env=env,
                                       capture_output=True, text=True, timeout=300)
                    got = r.stdout.rstrip("\n").split("\n") if r.stdout else []
                    if r.returncode != 0:
                        failures.append(f"{where}: `{cmd}` exited {r.returncode}: {r.stderr.strip()[-800:]}")
                    elif expect and not output_matches(expect, got):
                        failures.append(f"{where}: `{cmd}` printed\n{r.stdout}\nexpected\n" + "\n".join(expect))
            elif b.lang == "pycon":
                test = doctest.DocTestParser().get_doctest(b.text, namespace, str(rel), str(rel), b.line)
                runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
                report = []
                runner.run(test, out=report.append, clear_globs=False)
                namespace.update(test.globs)  # get_doctest works on a copy: the next blocks see these names
                if runner.failures:
                    failures.append(f"{where}: doctest failed\n" + "".join(report))
            elif b.lang == "python":
                try:
                    exec(compile(b.text, f"{rel}:{b.line}", "exec"), namespace)
                except Exception as exc:  # noqa: BLE001 - reported as the example's failure
                    failures.append(f"{where}: {type(exc).__name__}: {exc}")
    finally:
        os.chdir(old)
    return failures

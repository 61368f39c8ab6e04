"""Start-up time: ``python -c "import engsim"`` and whole ``engsim solve`` processes against
``python -c "import numpy"``, measured in the same run.

Each command is a fresh interpreter (``subprocess``, output discarded); the commands run in turn, round after
round (interleaved, so a change of the machine's load falls on all of them alike), and each one's time is the
best of N rounds.  Goals: ``import engsim`` at most 1.15x ``import numpy``; ``engsim solve --example v6-diesel
--json`` at most 1.6x.  ``import engsim`` loads no subpackage (every name is loaded on first use), so
``import engsim; engsim.solve`` (numpy and the analysis) is printed too: the cost of the first use.

Bytecode: an installed package has its ``.pyc`` files (numpy's are in site-packages); a source checkout run
with ``PYTHONDONTWRITEBYTECODE`` compiles every engsim module at every start.  The commands run with a
bytecode cache of their own (``PYTHONPYCACHEPREFIX``, a temporary folder, filled by a first round not
timed), so numpy and engsim are both timed as installed; then the compile-every-start case (``--cached``:
the first only).  ``v6-diesel`` is a legacy-format input, ``v6-diesel-cradle`` a TOML one.  Also printed: the modules each command loads beyond numpy's (``-X importtime`` finds what they
cost).

Not a test: ``python benchmarks/bench_startup.py [N]``.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time

PY = sys.executable
#: the ``engsim`` console script beside this interpreter (what a user runs), else its equivalent
SCRIPT = os.path.join(os.path.dirname(PY), "engsim")
ENGSIM = [SCRIPT] if os.path.exists(SCRIPT) else [PY, "-c", "import sys; from engsim.cli import main; "
                                                           "sys.exit(main(sys.argv[1:]))"]

COMMANDS = {
    "import numpy": [PY, "-c", "import numpy"],
    "import engsim": [PY, "-c", "import engsim"],
    "import engsim; engsim.solve": [PY, "-c", "import engsim; engsim.solve"],
    "engsim solve --json": [*ENGSIM, "solve", "--example", "v6-diesel", "--json"],
    "engsim solve --json (TOML)": [*ENGSIM, "solve", "--example", "v6-diesel-cradle", "--json"],
    "engsim solve": [*ENGSIM, "solve", "--example", "v6-diesel"],
    "engsim --help": [*ENGSIM, "--help"],
}
GOALS = {"import engsim": 1.15, "engsim solve --json": 1.6}


def environment(cache) -> dict:
    """The commands' environment: bytecode cached under ``cache``, or (None) never written."""
    env = dict(os.environ)
    env.pop("PYTHONPYCACHEPREFIX", None)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    if cache is None:
        env["PYTHONDONTWRITEBYTECODE"] = "1"
    else:
        env["PYTHONPYCACHEPREFIX"] = str(cache)
    return env


def run_once(argv, env) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, check=True)
    return time.perf_counter() - t0


def timings(rounds, env) -> dict:
    for argv in COMMANDS.values():  # warm the file cache (and fill the bytecode cache)
        run_once(argv, env)
    best = {name: float("inf") for name in COMMANDS}
    for _ in range(rounds):
        for name, argv in COMMANDS.items():
            best[name] = min(best[name], run_once(argv, env))
    return best


def show(best):
    base = best["import numpy"]
    for name, t in best.items():
        goal = GOALS.get(name)
        verdict = "" if goal is None else f"   goal <= {goal}x: {'met' if t / base <= goal else 'NOT met'}"
        print(f"  {name:28s} {t * 1e3:7.1f} ms   {t / base:5.2f}x import numpy{verdict}")


def loaded_beyond_numpy(code: str, env) -> list:
    """The modules ``code`` loads that ``import numpy`` does not."""
    probe = ("import sys, json\nbase = set(sys.modules)\nimport numpy\nbase |= set(sys.modules)\n"
             "import contextlib, io\n"
             "with contextlib.redirect_stdout(io.StringIO()):\n"
             "    try:\n"
             f"        exec({code!r})\n"
             "    except SystemExit:\n"
             "        pass\n"
             "print(json.dumps(sorted(m for m in set(sys.modules) - base if not m.startswith('_'))))\n")
    out = subprocess.run([PY, "-c", probe], capture_output=True, text=True, env=env, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(rounds=15, compile_too=False):
    print(f"Python {platform.python_version()}, {platform.machine()}, {os.cpu_count()} CPUs; best of {rounds} "
          "rounds, the commands interleaved")
    with tempfile.TemporaryDirectory() as cache:
        env = environment(cache)
        print("bytecode cached (as installed):")
        show(timings(rounds, env))
        if compile_too:
            print("every module compiled at every start (a checkout with PYTHONDONTWRITEBYTECODE):")
            show(timings(rounds, environment(None)))
        cli = "import sys; from engsim.cli import main; main({!r})"
        for label, code in (("import engsim", "import engsim"),
                            ("engsim solve --json", cli.format(["solve", "--example", "v6-diesel", "--json"]))):
            mods = loaded_beyond_numpy(code, env)
            print(f"\n{label} loads {len(mods)} modules beyond numpy's: {' '.join(mods)}")


if __name__ == "__main__":
    numbers = [int(a) for a in sys.argv[1:] if a.isdigit()]
    main(*numbers[:1], compile_too="--cached" not in sys.argv)

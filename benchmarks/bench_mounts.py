"""Mount count: `engsim solve` of files with 2,000 and 20,000 mounts, legacy and TOML.

The issue's targets: cost linear in the mounts, and 20,000 mounts under 2 s.
Prints, per format, the in-process stages (read, solve, text report) at both
sizes, the 20,000 / 2,000 ratio (10 for linear cost; 100 for quadratic), and
the whole `engsim solve FILE` process (imports, reading, solving, the text
report) at 20,000 mounts, best of 3.

Not a test: `python benchmarks/bench_mounts.py`.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _timing import best_of  # benchmarks/ is the script folder

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def stages(path):
    import engsim
    from engsim.report.text import format_text
    t = {}
    t0 = time.perf_counter()
    system = engsim.read_input(path)
    t["read"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    sol = engsim.solve(system)
    t["solve"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    format_text(sol)
    t["text"] = time.perf_counter() - t0
    t["total"] = sum(t.values())
    return t


def main():
    from test_fuzz import _many_mounts_legacy  # the suite's generator of many-mount legacy files
    import engsim
    from engsim.io.toml_input import format_toml
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        files = {}
        for n in (2_000, 20_000):
            legacy = tmp / f"m{n}.2"
            legacy.write_text(_many_mounts_legacy(n))
            toml = tmp / f"m{n}.toml"
            toml.write_text(format_toml(engsim.read_input(legacy)))
            files[("legacy", n)], files[("toml", n)] = legacy, toml
        for fmt in ("legacy", "toml"):
            res = {}
            for n in (2_000, 20_000):
                runs = [stages(files[(fmt, n)]) for _ in range(3)]
                res[n] = {k: min(r[k] for r in runs) for k in runs[0]}
                r = res[n]
                print(f"{fmt:6} {n:6d} mounts: read {r['read']:.3f} s, solve {r['solve']:.3f} s, "
                      f"text report {r['text']:.3f} s, total {r['total']:.3f} s")
            print(f"{fmt:6} 20,000 / 2,000 mounts: {res[20_000]['total'] / res[2_000]['total']:.1f} x "
                  f"(10 = linear cost)")
            whole = best_of(lambda: subprocess.run([sys.executable, "-m", "engsim", "solve",
                                                    str(files[(fmt, 20_000)])], check=True,
                                                   capture_output=True), 3)
            print(f"{fmt:6} whole `engsim solve` process, 20,000 mounts (best of 3): {whole:.2f} s (target < 2 s)")


if __name__ == "__main__":
    main()

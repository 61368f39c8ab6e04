"""The baseline the benchmarks time against: engsim as of BASELINE_COMMIT, exported from git."""

from __future__ import annotations

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASELINE_COMMIT = "422fd42"


def export(commit, dest) -> bool:
    """Write the ``engsim`` package of ``commit`` under ``dest``; False when git cannot (not a checkout)."""
    try:
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", commit, "engsim"], capture_output=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        return False
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive.stdout, check=True)
    return True

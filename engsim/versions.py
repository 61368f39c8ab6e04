"""The versions of MuJoCo, numpy and scipy engsim runs with, and the range its test suite covers.

``TESTED`` is the range that ``make test`` (the newest end: requirements/lock.txt) and ``make test-compat``
(the lowest end: pyproject.toml's floors, requirements/lowest.txt) pass on; ``tests/test_versions.py``
checks that it agrees with those files.  Outside it engsim still runs, but its cross-validation has not
been checked there: :func:`environment` says so, and ``engsim verify`` prints and records it.

``python -m engsim.versions`` prints the installed versions and any such warning (the compatibility runs
start with it, so their logs say what they ran).

Versions are read from the installed distributions' metadata: nothing here imports MuJoCo.
"""

from __future__ import annotations

import platform
import re
from importlib import metadata

__all__ = ["TESTED", "ROTATIONAL_MUJOCO", "installed", "older_than", "version_warnings", "environment",
           "format_environment"]

#: package -> (lowest supported, newest tested).  The lowest is pyproject.toml's floor, the newest the lock's.
#: Why these floors: before MuJoCo 3.14 the compiler's decomposition of a full inertia tensor is exact to
#: 2.5e-8 only (6.8e-15 from 3.14 on), which the cross-validation's 1e-13 mass-matrix checks see, and the
#: API differs further back (no tendon stiffness triple in MjSpec before 3.7, ``mj_fullM(m, dst, M)`` before
#: 3.10, no ``MjData.efc_diagA`` before 3.10); scipy's ``differential_evolution`` takes ``rng`` from 1.15.
TESTED = {
    "mujoco": ("3.14.0", "4.2.0"),
    "numpy": ("1.24.0", "2.4.6"),
    "scipy": ("1.15.0", "1.17.1"),
}


#: The oldest MuJoCo whose site actuator with a refsite (engsim.sim.spec's rotational mount rates) gives the
#: moment -k theta about the mount's axis: measured, 3.14.0 applies it about another axis (an imposed rotation
#: about X gave the moment about Z) and diverges in verify; 3.15.0, 3.16.0, 3.17.0 and 4.2.0 agree with the
#: closed form to round-off.  On older versions the MuJoCo side refuses rotational rates in one line.
ROTATIONAL_MUJOCO = "3.15.0"


def older_than(package: str, version: str) -> bool:
    """True when ``package`` is installed at a release older than ``version`` (False when not installed)."""
    try:
        have = metadata.version(package)
    except metadata.PackageNotFoundError:
        return False
    return _key(have) < _key(version)


def _key(version: str) -> tuple:
    """Release numbers of a version string, for ordering (``"4.2.0"`` -> (4, 2, 0); a pre-release's
    letters and what follows them are dropped, so ``"2.0.0rc1"`` orders as 2.0.0)."""
    parts = []
    for piece in version.split("."):
        m = re.match(r"\d+", piece)
        if m is None:
            break
        parts.append(int(m.group()))
        if m.end() != len(piece):
            break
    while parts and parts[-1] == 0:
        parts.pop()
    return tuple(parts)


def installed() -> dict:
    """package -> installed version (None where it is not installed), for every package of :data:`TESTED`."""
    out = {}
    for name in TESTED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def version_warnings(versions: dict | None = None) -> list:
    """One sentence per package whose installed version lies outside :data:`TESTED` (none when all lie in it)."""
    versions = installed() if versions is None else versions
    out = []
    for name, (low, high) in TESTED.items():
        v = versions.get(name)
        if v is None:
            continue
        if _key(v) < _key(low):
            out.append(f"{name} {v} is older than the lowest supported version {low}")
        elif _key(v) > _key(high):
            out.append(f"{name} {v} is newer than the newest tested version {high}: results are not checked on it")
    return out


def environment() -> dict:
    """The JSON record of what ran: ``{"python", "mujoco", "numpy", "scipy", "tested", "warnings"}``."""
    versions = installed()
    return {"python": platform.python_version(), **versions,
            "tested": {name: {"lowest": low, "newest": high} for name, (low, high) in TESTED.items()},
            "warnings": version_warnings(versions)}


def format_environment(env: dict | None = None) -> list:
    """Text lines of :func:`environment`: the versions, then a ``warning:`` line per warning."""
    env = environment() if env is None else env
    names = ", ".join(f"{name} {env.get(name) or 'not installed'}" for name in TESTED)
    lines = [f"versions: {names}, Python {env['python']} (tested: "
             + ", ".join(f"{n} {t['lowest']} to {t['newest']}" for n, t in env["tested"].items()) + ")"]
    lines += [f"warning: {w}" for w in env["warnings"]]
    return lines


if __name__ == "__main__":
    print("\n".join(format_environment()))

"""Shared fixtures. Tests never depend on the working directory."""

from __future__ import annotations

import os

# MuJoCo picks its GL backend at import: in-process rendering tests use EGL
# (Mesa, CPU); both backends are also exercised in subprocesses.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import json
from pathlib import Path

import numpy as np
import pytest

import engsim
from engsim.model.system import EngineSystem, Mount, RigidBody

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="session")
def expected():
    """Every number ENGSIM printed for the Appendix A run (thesis printout)."""
    return json.loads((DATA / "appendix-a-expected.json").read_text())


@pytest.fixture(scope="session")
def v6():
    return engsim.read_input(engsim.example_path("v6-diesel"))


@pytest.fixture(scope="session")
def v6_solution(v6):
    return engsim.solve(v6, ratio=1.4)


def symmetric_system(k=(2.0e5, 5.0e4, 5.0e4), half=(0.3, 0.2), z=-0.2, mass=200.0,
                     inertia=(10.0, 8.0, 12.0), angles=(0.0, 0.0, 0.0)):
    """A body with two planes of symmetry (XZ, YZ) on four identical mounts."""
    hx, hy = half
    mounts = [Mount(position=(sx * hx, sy * hy, z), rates=k, angles_deg=angles, name=f"m{i}")
              for i, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)])]
    return EngineSystem(body=RigidBody(mass=mass, inertia=np.diag(inertia)), mounts=tuple(mounts))


#: What makes a test module part of `make test-compat` (the lowest and the newest supported versions): it
#: builds, compiles, steps or renders a MuJoCo model (directly, or through the commands that do), or it is
#: the CLI smoke test.  Read from the module's source, so that a new test file is included without a list.
COMPAT_SOURCES = ("import mujoco", "engsim.sim", "engsim.render", "from engsim import sim", '"verify"',
                  '"animate"', '"mjcf"', '"picture"', '"transient"', '"--verify"', '"--videos"', '"--mjcf"')
COMPAT_MODULES = {"test_cli.py"}


def _is_compat(path: Path, cache={}) -> bool:
    if path not in cache:
        cache[path] = path.name in COMPAT_MODULES or any(s in path.read_text() for s in COMPAT_SOURCES)
    return cache[path]


def pytest_collection_modifyitems(config, items):
    for item in items:
        if _is_compat(Path(str(item.fspath))):
            item.add_marker(pytest.mark.compat)

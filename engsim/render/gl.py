"""Choose MuJoCo's offscreen OpenGL backend (EGL or OSMesa) BEFORE mujoco is imported.

MuJoCo reads ``MUJOCO_GL`` when it is imported, so this module never imports
mujoco itself: it sets the environment, probing a backend in a subprocess
when asked for ``"auto"``.
"""

from __future__ import annotations

import os
import subprocess
import sys

from engsim.errors import EngsimError

__all__ = ["select_gl", "GL_BACKENDS", "GLError", "INSTALL_HINT"]

GL_BACKENDS = ("egl", "osmesa")
INSTALL_HINT = {
    "egl": "apt-get install libegl1 libegl-mesa0 libopengl0 libgbm1 libgl1-mesa-dri",
    "osmesa": "apt-get install libosmesa6",
}
_PROBE = (
    "import mujoco, numpy as np\n"
    "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"1\"/></worldbody></mujoco>')\n"
    "r = mujoco.Renderer(m, 16, 16)\n"
    "d = mujoco.MjData(m); mujoco.mj_forward(m, d); r.update_scene(d)\n"
    "assert r.render().shape == (16, 16, 3)\n"
)
_chosen: str | None = None


class GLError(EngsimError, RuntimeError):
    """No usable offscreen OpenGL backend."""


def _env(backend):
    env = dict(os.environ)
    env["MUJOCO_GL"] = backend
    env["PYOPENGL_PLATFORM"] = backend
    return env


def _probe(backend) -> tuple[bool, str]:
    try:
        res = subprocess.run([sys.executable, "-c", _PROBE], env=_env(backend), capture_output=True,
                             text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return False, str(exc)
    tail = (res.stderr.strip().splitlines() or [""])[-1]
    return res.returncode == 0, tail


def select_gl(backend: str = "auto") -> str:
    """Set ``MUJOCO_GL`` (and ``PYOPENGL_PLATFORM``) for offscreen rendering.

    Parameters
    ----------
    backend : {"auto", "egl", "osmesa"}
        ``"auto"`` keeps a valid ``MUJOCO_GL`` already set, else picks the
        first backend that renders in a probe subprocess (EGL, then OSMesa).

    Returns
    -------
    str
        The backend in use.

    Raises
    ------
    GLError
        When mujoco was already imported with another backend, or no backend
        works (the message names the Debian packages to install).
    """
    global _chosen
    if backend not in ("auto",) + GL_BACKENDS:
        raise GLError(f"unknown GL backend {backend!r}; choose auto, egl or osmesa")
    current = os.environ.get("MUJOCO_GL")
    if "mujoco" in sys.modules:
        if current in GL_BACKENDS and backend in ("auto", current):
            return current
        raise GLError(f"mujoco was imported before the GL backend was chosen (MUJOCO_GL={current!r}); "
                      f"call engsim.render.gl.select_gl({backend!r}) or set MUJOCO_GL before importing mujoco")
    if backend == "auto":
        if _chosen:
            return _chosen
        candidates = ([current] if current in GL_BACKENDS else []) + [b for b in GL_BACKENDS if b != current]
        reasons = []
        for cand in candidates:
            ok, why = _probe(cand)
            if ok:
                backend = cand
                break
            reasons.append(f"{cand}: {why}")
        else:
            raise GLError("no offscreen OpenGL backend works (" + "; ".join(reasons) + "); install Mesa: "
                          f"{INSTALL_HINT['egl']} (EGL) or {INSTALL_HINT['osmesa']} (OSMesa)")
    os.environ.update({"MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend})
    _chosen = backend
    return backend

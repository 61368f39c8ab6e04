"""MP4 of a transient event (``engsim transient --video``): the bodies' simulated motion in slow motion,
with the engine C.G.'s path drawn as a trail
(magnified on its own, the factor in the banner).

Import only after :func:`engsim.render.gl.select_gl` (MuJoCo picks its OpenGL backend at import).
The scene is :class:`engsim.render.video.Stage`'s (wireframes, mounts stretching with the motion, the
fixed ground); with ``[event.base]`` the motion is drawn relative to the ground.  The motion is the
run's, from the design position, multiplied by ``exaggeration`` (1 = true scale); video time runs
``slow_motion`` times slower than the event.  A bar along the bottom shows the event's time.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from engsim.errors import OptionError
from engsim.io.atomic import atomic_path
from engsim.render import video

__all__ = ["animate_transient", "MAX_TRAIL_SEGMENTS", "PATH_EXTENT"]

#: Most capsules of the drawn path (the scene's geometry buffer is shared with the wireframes).
MAX_TRAIL_SEGMENTS = 400
_TRAIL_RGBA = (0.1, 0.7, 0.2, 1.0)
#: The drawn path of the C.G. spans about this fraction of the engine's size (it is magnified to it).
PATH_EXTENT = 0.3
_BAR_RGB = (200, 60, 40)


def animate_transient(result, path, *, geometry=None, options: video.RenderOptions | None = None,
                      slow_motion: float = 10.0, exaggeration: float = 1.0, progress=None) -> Path:
    """Write the event's MP4 (atomically); ``progress(done, total, stage)`` after every frame."""
    if not (isinstance(slow_motion, (int, float)) and np.isfinite(slow_motion) and slow_motion > 0):
        raise OptionError(f"slow_motion must be positive, got {slow_motion!r}")
    if not (isinstance(exaggeration, (int, float)) and np.isfinite(exaggeration) and exaggeration > 0):
        raise OptionError(f"exaggeration must be positive, got {exaggeration!r}")
    options = options or video.RenderOptions()
    duration = float(result.time[-1])
    nframes = max(2, int(round(duration * slow_motion * options.fps)) + 1)
    if nframes > video.MAX_FRAMES:
        raise OptionError(f"slow_motion={slow_motion:g}: {nframes:,} frames, more than the limit of "
                          f"{video.MAX_FRAMES:,} (MAX_FRAMES); use less slow motion")
    system = result.system
    rel = result.displacement.copy()
    if result.ground is not None:
        for i in range(system.n_bodies):
            rel[:, 6 * i:6 * i + 3] -= result.ground
    # the camera leaves room for the largest motion: exaggeration as a fraction of the engine's size
    size = max(video.mjcf.geometry_or_box(system, geometry).extent, 0.2)
    reach = float(np.abs(rel[:, :3]).max() * exaggeration / size) + 0.01
    stage = video.Stage(system, geometry, dataclasses.replace(options, exaggeration=min(max(reach, 0.01), 1.0)))
    t_phys = np.arange(nframes) / (options.fps * slow_motion)
    t_phys = np.minimum(t_phys, duration)
    poses = np.column_stack([np.interp(t_phys, result.time, rel[:, j]) for j in range(rel.shape[1])]) * exaggeration
    cg = stage.cg
    # the C.G.'s path, magnified on its own (a 1 cm path would be a few pixels) so that it spans about
    # PATH_EXTENT of the engine's size, from the C.G.'s start position; never less than the motion's scale
    moved = poses[:, :3] - poses[:1, :3]
    extent = float(np.abs(moved).max())
    magnify = max(exaggeration, PATH_EXTENT * size / extent) if extent > 0 else exaggeration
    magnify = float(f"{magnify:.2g}")
    trail = cg + poses[:1, :3] + moved * (magnify / exaggeration)
    stride = max(1, int(np.ceil(nframes / MAX_TRAIL_SEGMENTS)))
    scale = "true scale" if exaggeration == 1 else f"motion x{exaggeration:g}"
    lines = [f"{result.event.name} - {duration:g} s event, {slow_motion:g}x slow motion, {scale}",
             f"green: path of the engine C.G., magnified x{magnify:g}"
             + (" (relative to the moving ground)" if result.ground is not None else "")]
    stage.set_banner(lines)
    try:
        with atomic_path(path, suffix=".mp4") as tmp:
            w = video.open_writer(tmp, options)
            try:
                for k in range(nframes):
                    if getattr(result, "rpm", None) is not None:  # a run-up: the crank speed on screen
                        stage.set_banner(lines + [video.rpm_banner(np.interp(t_phys[k], result.time, result.rpm))])
                    keep = np.append(np.arange(0, k + 1, stride), k)
                    pts = trail[keep]
                    segs = [(pts[i], pts[i + 1], _TRAIL_RGBA, 0.006) for i in range(len(pts) - 1)
                            if np.linalg.norm(pts[i + 1] - pts[i]) > 0]
                    img = stage.frame(poses[k], lines=segs)
                    _time_bar(img, t_phys[k] / duration if duration > 0 else 1.0)
                    w.append_data(img)
                    if progress is not None:
                        progress(k + 1, nframes, "video")
            finally:
                w.close()
    finally:
        stage.close()
    return Path(path)


def _time_bar(img, fraction):
    h, wdt = img.shape[:2]
    th = max(3, h // 120)
    img[h - th:h, :int(round(fraction * wdt))] = _BAR_RGB

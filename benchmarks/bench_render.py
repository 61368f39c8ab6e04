"""Render speed: `engsim animate --example v6-diesel --mode all` (six 1280x720,
30 fps, 3 s mode MP4s plus all-modes.mp4), against a baseline timed in the same run.

1. The whole command as a process (best of 3), per GL backend (MuJoCo picks
   it at import), and the baseline: the same command as of commit 422fd42
   (every frame rendered and encoded, all-modes.mp4 encoded a second time,
   a gradient skybox), exported from git into a temporary folder; the ratio
   is printed.  Skipped when git or that commit is not available.
2. In-process: frames/s of rendering alone (one period of each mode), of
   encoding alone (libx264 `ultrafast` through imageio-ffmpeg), and the
   seconds the stream-copy joins take; then the twelve MP4s of the engine on
   its cradle.

What makes it fast (engsim/render/video.py): one cycle is rendered and
encoded, and repeated by stream copy when a whole number of cycles spans a
whole number of frames (30 fps at one cycle per second: 30 of the 90
frames); all-modes.mp4 joins the six files the same way; a flat calibrated
backdrop instead of MuJoCo's skybox; shadows and multisampling off, 12x6
capsule facets, a coarse floor grid.  Timings are best of 3; the load of the
shared 2-core machine is printed.  Not a test:
`python benchmarks/bench_render.py [egl|osmesa]`.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

from _baseline import BASELINE_COMMIT  # benchmarks/ is the script folder
from _baseline import export as _export


def _animate(env, gl, repeat=3) -> float:
    best = float("inf")
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "engsim", "animate", "--example", "v6-diesel", "--mode", "all",
                            "-o", out, "--gl", gl], env=env, check=True, cwd="/", stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
            best = min(best, time.perf_counter() - t0)
            assert len(os.listdir(out)) == 7
    return best


def whole(backend):
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "PYTHONPATH")}
    new = _animate(env, backend)
    line = f"{backend}: engsim animate --mode all (six 1280x720 3 s MP4s + all-modes.mp4): {new:.1f} s (target 8 s)"
    with tempfile.TemporaryDirectory() as tmp:
        if _export(BASELINE_COMMIT, tmp):
            old = _animate(dict(env, PYTHONPATH=tmp), backend)
            line += f"; baseline {BASELINE_COMMIT} {old:.1f} s; speed-up {old / new:.1f}x"
        else:
            line += f"; baseline {BASELINE_COMMIT} not available (no git history)"
    print(line, flush=True)


def parts(backend):
    os.environ["MUJOCO_GL"] = backend
    os.environ["PYOPENGL_PLATFORM"] = backend
    import imageio.v2 as imageio

    import engsim
    from engsim.io import read_geoeng
    from engsim.render import video as render

    system = engsim.read_input(engsim.example_path("v6-diesel"))
    geometry = read_geoeng(engsim.example_path("v6-diesel", "geometry"))
    opts = render.RenderOptions(width=1280, height=720, fps=30, cycles=3)
    period = render.period_frames(opts)
    sol = engsim.solve(system)
    stage = render.Stage(system, geometry, opts)
    frames = []
    t0 = time.perf_counter()
    for mode in range(1, 7):
        for img in render._mode_frames(stage, system, sol, mode, opts, count=period):
            frames.append(img)
    t_render = time.perf_counter() - t0
    stage.close()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        w = imageio.get_writer(os.path.join(tmp, "enc.mp4"), format="FFMPEG", fps=30, codec="libx264",
                               pixelformat="yuv420p", macro_block_size=2, quality=None,
                               ffmpeg_params=["-preset", opts.preset, "-crf", str(opts.crf)], ffmpeg_log_level="error")
        for img in frames:
            w.append_data(img)
        w.close()
        t_enc = time.perf_counter() - t0
        t0 = time.perf_counter()
        for _ in range(6):
            render._ffmpeg_concat([(os.path.join(tmp, "enc.mp4"), None)] * 3, os.path.join(tmp, "joined.mp4"), 30)
        t_join = time.perf_counter() - t0
    print(f"{backend}: {len(frames)} frames rendered ({period} per mode of {opts.nframes}): rendering alone "
          f"{len(frames) / t_render:.0f} frames/s; encoding alone {len(frames) / t_enc:.0f} frames/s; six stream-copy "
          f"joins {t_join:.2f} s", flush=True)
    cradle = engsim.read_input(engsim.example_path("v6-diesel-cradle"))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        render.animate_all(cradle, tmp, geometry=geometry, options=opts)
        total = time.perf_counter() - t0
    print(f"{backend}: the cradle example's {cradle.n_dof} MP4s + all-modes.mp4 at the same settings, in-process: "
          f"{total:.1f} s", flush=True)


if __name__ == "__main__":
    if len(sys.argv) > 2 and sys.argv[2] == "parts":
        parts(sys.argv[1])
    else:
        print(f"{os.cpu_count()} cores; load average {os.getloadavg()[0]:.1f} (1 min)", flush=True)
        for b in (sys.argv[1:] or ["egl", "osmesa"]):
            whole(b)
            env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
            subprocess.run([sys.executable, __file__, b, "parts"], env=env, check=False)

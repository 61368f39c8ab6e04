"""Render speed: the six mode MP4s of the bundled example at 1280x720, 30 fps, 3 s each.

Prints, per GL backend (each in its own process, MuJoCo picks the backend at
import): the total wall time of `animate_all` (six MP4s, no combined video),
the rendering rate alone (frames/s, no encoding) and the encoding rate alone
(frames/s of libx264 `ultrafast` through imageio-ffmpeg, frames given).
Quality settings: shadows off, multisampling off, 12x6 capsule facets,
coarse floor grid (see engsim/render/video.py); then the twelve MP4s of the
engine on its cradle. Not a test:
`python benchmarks/bench_render.py [egl|osmesa]`.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time


def one(backend):
    os.environ["MUJOCO_GL"] = backend
    os.environ["PYOPENGL_PLATFORM"] = backend
    import engsim
    from engsim.render import video as render
    from engsim.io import read_geoeng

    system = engsim.read_input(engsim.example_path("v6-diesel"))
    geometry = read_geoeng(engsim.example_path("v6-diesel", "geometry"))
    opts = render.RenderOptions(width=1280, height=720, fps=30, cycles=3)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        render.animate_all(system, tmp, geometry=geometry, options=opts, combined=False)
        total = time.perf_counter() - t0
        sizes = sum(os.path.getsize(os.path.join(tmp, f)) for f in os.listdir(tmp))

        sol = engsim.solve(system)
        stage = render.Stage(system, geometry, opts)
        frames = []
        t0 = time.perf_counter()
        n = 0
        for mode in range(1, 7):
            for img in render._mode_frames(stage, system, sol, mode, opts):
                n += 1
                if mode == 1:
                    frames.append(img)
        t_render = time.perf_counter() - t0
        stage.close()

        import imageio.v2 as imageio
        t0 = time.perf_counter()
        w = imageio.get_writer(os.path.join(tmp, "enc.mp4"), format="FFMPEG", fps=30, codec="libx264",
                               pixelformat="yuv420p", macro_block_size=2, quality=None,
                               ffmpeg_params=["-preset", opts.preset, "-crf", str(opts.crf)], ffmpeg_log_level="error")
        for _ in range(6):
            for img in frames:
                w.append_data(img)
        w.close()
        t_enc = time.perf_counter() - t0
    print(f"{backend}: six MP4s 1280x720 30 fps 3 s ({n} frames, {sizes / 1e6:.1f} MB): {total:.1f} s wall; "
          f"rendering alone {n / t_render:.0f} frames/s; encoding alone {n / t_enc:.0f} frames/s")
    cradle = engsim.read_input(engsim.example_path("v6-diesel-cradle"))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        render.animate_all(cradle, tmp, geometry=geometry, options=opts, combined=False)
        total = time.perf_counter() - t0
    print(f"{backend}: the cradle example's {cradle.n_dof} MP4s at the same settings: {total:.1f} s wall")


if __name__ == "__main__":
    if len(sys.argv) > 1:
        one(sys.argv[1])
    else:
        print(f"{os.cpu_count()} cores; target: six MP4s in under 15 s")
        for b in ("egl", "osmesa"):
            env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
            subprocess.run([sys.executable, __file__, b], env=env, check=False)

"""Offscreen pictures and MP4 animations (EGL in-process; EGL and OSMesa in subprocesses)."""

from __future__ import annotations

import os
import subprocess
import sys

import imageio.v3 as iio
import numpy as np
import pytest

import engsim
from engsim.render import gl
from engsim.render import video as render
from engsim.cli import main
from engsim.errors import OptionError
from engsim.io import read_geoeng

SMALL = dict(width=320, height=240, fps=20)


@pytest.fixture(scope="module")
def geometry():
    return read_geoeng(engsim.example_path("v6-diesel", "geometry"))


def frame_distance(frames):
    ref = frames[0].astype(np.float32)
    return np.array([np.abs(f.astype(np.float32) - ref).mean() for f in frames])


def test_mode_video_decodes_with_requested_format_and_is_periodic(v6, geometry, tmp_path):
    opts = render.RenderOptions(cycles=3, **SMALL)
    path = render.animate_mode(v6, 6, tmp_path / "mode6.mp4", geometry=geometry, options=opts)
    frames = iio.imread(path)
    meta = iio.immeta(path)
    assert frames.shape == (60, 240, 320, 3)
    assert meta["fps"] == 20 and meta["codec"] == "h264"
    assert frames.std() > 20  # not blank
    d = frame_distance(frames)
    # one cycle per second of video: frames 20 and 40 repeat frame 0; half-cycles differ most
    assert d[20] < 0.2 * d.max() and d[40] < 0.2 * d.max()  # (H.264 noise: ~0.1)
    assert d[10] > 0.5 * d.max() and d[30] > 0.5 * d.max()
    minima = [k for k in range(1, 59) if d[k] < d[k - 1] and d[k] <= d[k + 1] and d[k] < 0.25 * d.max()]
    assert len(minima) == 2  # three cycles: back to the start at 20 and 40 (and 60, past the end)
    assert [p.name for p in tmp_path.iterdir()] == ["mode6.mp4"]  # no temp file left


def test_all_modes_and_combined(v6, geometry, tmp_path):
    opts = render.RenderOptions(cycles=1, width=160, height=120, fps=10)
    paths = render.animate_all(v6, tmp_path, geometry=geometry, options=opts)
    assert sorted(p.name for p in paths) == sorted([f"mode{i}.mp4" for i in range(1, 7)] + ["all-modes.mp4"])
    assert iio.imread(tmp_path / "all-modes.mp4").shape[0] == 60
    first = iio.imread(tmp_path / "mode1.mp4")
    assert first.shape == (10, 120, 160, 3)


def test_banner_names_dominant_dof(v6_solution):
    assert render.mode_banner(v6_solution, 6) == "Mode 6 - 16.46 Hz - THETAX 39%"
    assert render.mode_banner(v6_solution, 3).startswith("Mode 3 - 7.48 Hz - Z 98%")


def test_simulated_motion_coincides_with_analytic(v6, geometry):
    opts = render.RenderOptions(simulated=True, cycles=2, **SMALL)
    stage = render.Stage(v6, geometry, opts)
    try:
        sol = engsim.solve(v6)
        for mode in (1, 6):
            analytic, simulated, s = render._mode_motion(v6, sol, stage, mode, opts)
            amp = np.abs(analytic).max()
            # the MuJoCo run, linearly interpolated between its 1 ms steps
            # (error (omega h)^2 / 8), is the analytic motion up to the
            # nonlinear leakage of a 0.1 mm/mrad run (< 1e-3, see verify)
            wh = 2 * np.pi * sol.frequencies_hz[mode - 1] * 1e-3
            tol = amp * (wh ** 2 / 8 + 1e-3)
            assert np.abs(simulated - analytic).max() < tol
    finally:
        stage.close()


def test_axes_picture_differs_from_plain_where_axes_are(v6, geometry, tmp_path):
    opts = render.RenderOptions(**SMALL)
    a = iio.imread(render.picture_axes(v6, tmp_path / "axes.png", geometry=geometry, options=opts))
    b = iio.imread(render.picture_axes(v6, tmp_path / "plain.png", geometry=geometry, options=opts, axes=False))
    assert a.shape[:2] == (240, 320)
    changed = np.abs(a[..., :3].astype(int) - b[..., :3]).sum(-1) > 60
    assert changed[60:].mean() > 0.01  # the axes and labels cover part of the picture below the banner
    # the torque roll axis is magenta: its pixels appear only with --axes
    magenta = (a[..., 0] > 150) & (a[..., 1] < 80) & (a[..., 2] > 150)
    magenta_plain = (b[..., 0] > 150) & (b[..., 1] < 80) & (b[..., 2] > 150)
    assert magenta.sum() > 50 and magenta_plain.sum() == 0


def test_mode_picture(v6, geometry, tmp_path):
    img = iio.imread(render.picture_mode(v6, 2, tmp_path / "m2.png", geometry=geometry,
                                         options=render.RenderOptions(**SMALL)))
    red = (img[..., 0] > 150) & (img[..., 1] < 110) & (img[..., 2] < 110)
    assert red.sum() > 50  # the + extreme pose


def test_failed_render_leaves_no_file(v6, geometry, tmp_path, monkeypatch):
    calls = {"n": 0}
    original = render.Stage.frame

    def failing(self, *a, **k):
        calls["n"] += 1
        if calls["n"] > 5:
            raise RuntimeError("crash in the middle")
        return original(self, *a, **k)

    monkeypatch.setattr(render.Stage, "frame", failing)
    with pytest.raises(RuntimeError):
        render.animate_mode(v6, 1, tmp_path / "m.mp4", geometry=geometry, options=render.RenderOptions(**SMALL))
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("kw, pattern", [
    (dict(width=321), "even number of pixels"), (dict(fps=0), "fps"), (dict(cycles=-1), "cycles"),
    (dict(view=(0, 0, 0)), "not all zero"), (dict(exaggeration=0), "exaggeration")])
def test_bad_render_options(kw, pattern):
    with pytest.raises(OptionError, match=pattern):
        render.RenderOptions(**kw)


def test_cli_usage_errors(capsys, tmp_path):
    assert main(["picture", "--example", "v6-diesel", "-o", str(tmp_path / "x.png")]) == 2
    assert "give either --axes or --mode N" in capsys.readouterr().err
    assert main(["animate", "--example", "v6-diesel", "--mode", "9", "-o", str(tmp_path / "x.mp4")]) == 2
    assert "--mode: expected 1..6 or all" in capsys.readouterr().err
    assert main(["animate", "--example", "v6-diesel", "--mode", "1", "--resolution", "big", "-o", "x.mp4"]) == 2
    assert list(tmp_path.iterdir()) == []


def test_select_gl_refuses_a_switch_after_import():
    import mujoco  # noqa: F401 - already imported with MUJOCO_GL=egl by conftest
    assert gl.select_gl("auto") == os.environ["MUJOCO_GL"]
    other = "osmesa" if os.environ["MUJOCO_GL"] == "egl" else "egl"
    with pytest.raises(gl.GLError, match="imported before the GL backend was chosen"):
        gl.select_gl(other)


def test_no_backend_error_names_packages(monkeypatch):
    monkeypatch.setattr(gl, "_probe", lambda b: (False, "cannot open display"))
    monkeypatch.setattr(gl, "_chosen", None)
    monkeypatch.delitem(sys.modules, "mujoco")
    try:
        with pytest.raises(gl.GLError, match="apt-get install libegl1 .* apt-get install libosmesa6"):
            gl.select_gl("auto")
    finally:
        import mujoco
        sys.modules["mujoco"] = mujoco


@pytest.mark.parametrize("backend", gl.GL_BACKENDS)
def test_cli_backends_in_subprocess(backend, tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    out = tmp_path / "m.mp4"
    cmd = [sys.executable, "-m", "engsim", "animate", "--example", "v6-diesel", "--mode", "1", "-o", str(out),
           "--gl", backend, "--resolution", "160x120", "--fps", "10", "--cycles", "1"]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    frames = iio.imread(out)
    assert frames.shape == (10, 120, 160, 3) and frames.std() > 10
    png = tmp_path / "a.png"
    res = subprocess.run([sys.executable, "-m", "engsim", "picture", "--example", "v6-diesel", "--axes", "-o", str(png),
                          "--gl", backend, "--resolution", "320x240"], env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert iio.imread(png).shape[:2] == (240, 320)


def test_failed_animate_all_leaves_no_combined_video(v6, geometry, tmp_path, monkeypatch):
    calls = {"n": 0}
    original = render.Stage.frame

    def failing(self, *a, **k):
        calls["n"] += 1
        if calls["n"] > 12:  # inside mode 2
            raise RuntimeError("crash in the middle")
        return original(self, *a, **k)

    monkeypatch.setattr(render.Stage, "frame", failing)
    with pytest.raises(RuntimeError):
        render.animate_all(v6, tmp_path, geometry=geometry,
                           options=render.RenderOptions(cycles=1, width=160, height=120, fps=10))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mode1.mp4"]  # finished files only, no temp files


# ---- several bodies -----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def cradle():
    return engsim.read_input(engsim.example_path("v6-diesel-cradle"))


def _cradle_mode(sol):
    """The mode with the largest share of kinetic energy in the cradle."""
    return int(np.argmax(sol.body_kinetic_energy_percent[:, 1])) + 1


def test_banner_of_a_cradle_mode(cradle):
    sol = engsim.solve(cradle)
    mode = _cradle_mode(sol)
    dof, pct = sol.dominant_dof[mode - 1]
    assert dof.startswith("cradle.")
    assert render.mode_banner(sol, mode) == f"Mode {mode} - {sol.frequencies_hz[mode - 1]:.2f} Hz - {dof} {pct:.0f}%"


def test_the_cradle_moves_with_its_own_dof(cradle, geometry):
    """With the engine made invisible, a pose that moves only the engine renders
    exactly as the rest pose, and the cradle's part of a cradle mode moves pixels."""
    import mujoco
    sol = engsim.solve(cradle)
    stage = render.Stage(cradle, geometry, render.RenderOptions(draw_mounts=False, **SMALL))
    try:
        m = stage.model
        engine = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "engine")
        m.geom_rgba[m.geom_bodyid == engine, 3] = 0
        m.site_rgba[m.site_bodyid == engine, 3] = 0
        shape = sol.shapes("largest")[:, _cradle_mode(sol) - 1]
        x = render._scale(stage, shape) * shape
        engine_only, cradle_only = x.copy(), x.copy()
        engine_only[6:] = 0
        cradle_only[:6] = 0
        rest = stage.frame(np.zeros(12)).astype(int)
        moved_engine = stage.frame(engine_only).astype(int)
        plus, minus = stage.frame(cradle_only).astype(int), stage.frame(-cradle_only).astype(int)
    finally:
        stage.close()
    assert np.abs(moved_engine - rest).max() == 0  # nothing of the engine is drawn, the cradle stays put

    def green(img):  # the cradle's colour (olive box and edges), not the grey floor or the sky
        return (img[..., 1] > img[..., 0] + 8) & (img[..., 1] > img[..., 2] + 25)

    assert green(rest).sum() > 1000
    changed = np.abs(plus - minus).sum(-1) > 30
    assert changed.mean() > 0.01  # the cradle's pixels move between the two extremes
    assert (green(plus) ^ green(minus)).sum() > 200


def test_mounts_between_bodies_are_drawn_between_their_attachment_points():
    from test_sim_bodies import two_body_system
    s = two_body_system()
    stage = render.Stage(s, None, render.RenderOptions(**SMALL))
    try:
        t = np.array([0.01, -0.02, 0.005])
        x = np.zeros(12)
        x[6:9] = t  # translate the cradle only
        rest, moved = stage.mount_ends(np.zeros(12)), stage.mount_ends(x)
    finally:
        stage.close()
    for j, m in enumerate(s.mounts):
        np.testing.assert_allclose(rest[j, 1], m.position, atol=1e-15)  # the tip is the mount point
        if m.base == "ground":  # base end fixed, tip on the cradle moves with it
            np.testing.assert_allclose(moved[j], rest[j] + [np.zeros(3), t], atol=1e-15)
        else:  # engine on cradle: the base end rides on the cradle, the tip on the (resting) engine
            np.testing.assert_allclose(moved[j], rest[j] + [t, np.zeros(3)], atol=1e-15)


def test_simulated_motion_of_two_bodies_coincides_with_analytic(cradle, geometry):
    opts = render.RenderOptions(simulated=True, cycles=1, **SMALL)
    stage = render.Stage(cradle, geometry, opts)
    try:
        sol = engsim.solve(cradle)
        mode = _cradle_mode(sol)
        analytic, simulated, s = render._mode_motion(cradle, sol, stage, mode, opts)
        assert analytic.shape == simulated.shape == (opts.nframes, 12)
        wh = 2 * np.pi * sol.frequencies_hz[mode - 1] * 1e-3
        # as for one body (see above), plus RK4's phase error (omega h)^4/120 per radian over one cycle
        tol = np.abs(analytic).max() * (wh ** 2 / 8 + 1e-3 + 2 * np.pi * wh ** 4 / 120)
        assert np.abs(simulated - analytic).max() < tol
    finally:
        stage.close()


def test_all_modes_of_two_bodies_with_progress(cradle, geometry, tmp_path):
    opts = render.RenderOptions(cycles=1, width=64, height=48, fps=4)
    calls = []
    paths = render.animate_all(cradle, tmp_path, geometry=geometry, options=opts,
                               progress=lambda done, total, stage: calls.append((done, total, stage)))
    assert [p.name for p in paths] == [f"mode{i}.mp4" for i in range(1, 13)] + ["all-modes.mp4"]
    assert iio.imread(tmp_path / "all-modes.mp4").shape[0] == 48
    assert calls[-1] == (48, 48, "mode 12") and [c[0] for c in calls] == list(range(1, 49))
    with pytest.raises(OptionError, match="mode must be 1..12"):
        render.animate_mode(cradle, 13, tmp_path / "x.mp4", options=opts)


def test_cli_animate_names_modes_of_n_bodies_and_the_files_written(capsys, tmp_path):
    assert main(["animate", "--example", "v6-diesel-cradle", "--mode", "13", "-o", str(tmp_path / "x.mp4")]) == 2
    assert "--mode: expected 1..12 or all, got 13" in capsys.readouterr().err
    out = tmp_path / "m7.mp4"
    assert main(["animate", "--example", "v6-diesel-cradle", "--mode", "7", "-o", str(out), "--resolution", "64x48",
                 "--fps", "4", "--cycles", "1"]) == 0
    assert capsys.readouterr().err.strip().endswith(f"wrote {out}")
    assert iio.imread(out).shape == (4, 48, 64, 3)
    assert main(["picture", "--example", "v6-diesel-cradle", "--mode", "12", "-o", str(tmp_path / "p.png"),
                 "--resolution", "64x48"]) == 0
    assert "wrote" in capsys.readouterr().err


# ---- one period rendered and repeated, all-modes joined, CLI (issue 14) ----------------------------

@pytest.mark.parametrize("fps, spc, cycles, expected", [
    (30, 1.0, 3, 30), (20, 1.0, 3, 20), (24, 1.1, 3, 0),  # 26.4 frames a cycle: repeats only after 5 cycles
    (24, 1.1, 6, 132), (30, 1.0, 1, 0), (25, 0.5, 4, 25),  # 12.5 frames a cycle: two cycles are 25 frames
])
def test_period_frames(fps, spc, cycles, expected):
    assert render.period_frames(render.RenderOptions(fps=fps, seconds_per_cycle=spc, cycles=cycles)) == expected
    assert render.period_frames(render.RenderOptions(fps=fps, seconds_per_cycle=spc, cycles=cycles,
                                                     simulated=True)) == 0  # MuJoCo's motion is not periodic


def _count_frames(monkeypatch):
    calls = {"n": 0}
    original = render.Stage.frame

    def counting(self, *a, **k):
        calls["n"] += 1
        return original(self, *a, **k)

    monkeypatch.setattr(render.Stage, "frame", counting)
    return calls


def test_one_period_is_rendered_and_later_cycles_decode_identically(v6, geometry, tmp_path, monkeypatch):
    """2.5 cycles at 20 fps: 20 frames rendered, 50 in the video; every later frame decodes bit for bit
    like the frame one period before (stream copy), and the last half cycle is the first one's start."""
    calls = _count_frames(monkeypatch)
    opts = render.RenderOptions(cycles=2.5, **SMALL)
    path = render.animate_mode(v6, 4, tmp_path / "m4.mp4", geometry=geometry, options=opts)
    assert calls["n"] == 20
    frames = iio.imread(path)
    assert frames.shape == (50, 240, 320, 3) and iio.immeta(path)["fps"] == 20
    for k in range(20, 50):
        assert np.array_equal(frames[k], frames[k - 20]), k
    d = frame_distance(frames[:20])
    assert d[10] > 3 * d[1] > 0  # it moves within the period, most at half a cycle
    assert [p.name for p in tmp_path.iterdir()] == ["m4.mp4"]  # no cycle or list file left


def test_a_timing_without_a_whole_frame_period_renders_every_frame(v6, geometry, tmp_path, monkeypatch):
    calls = _count_frames(monkeypatch)
    opts = render.RenderOptions(width=160, height=120, fps=24, seconds_per_cycle=1.1, cycles=2)
    path = render.animate_mode(v6, 1, tmp_path / "m1.mp4", geometry=geometry, options=opts)
    assert calls["n"] == opts.nframes == 53 and iio.imread(path).shape[0] == 53


def test_all_modes_video_is_the_mode_videos_joined(v6, geometry, tmp_path, monkeypatch):
    calls = _count_frames(monkeypatch)
    opts = render.RenderOptions(cycles=2, width=160, height=120, fps=10)
    render.animate_all(v6, tmp_path, geometry=geometry, options=opts)
    assert calls["n"] == 6 * 10  # one period of each mode, nothing rendered again for all-modes.mp4
    joined = iio.imread(tmp_path / "all-modes.mp4")
    parts = np.concatenate([iio.imread(tmp_path / f"mode{i}.mp4") for i in range(1, 7)])
    assert joined.shape == parts.shape == (120, 120, 160, 3) and np.array_equal(joined, parts)


def test_the_backdrop_shows_the_sky_colour(v6, geometry):
    stage = render.Stage(v6, geometry, render.RenderOptions(**SMALL))
    try:
        img = stage.frame(np.zeros(6))
    finally:
        stage.close()
    np.testing.assert_allclose(img[2, 2] / 255.0, render._SKY_RGB, atol=3 / 255)


def test_cli_mode_all_needs_a_folder_not_a_file_name(capsys, tmp_path):
    out = tmp_path / "x.mp4"
    assert main(["animate", "--example", "v6-diesel", "--mode", "all", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "needs a folder" in err and not out.exists()
    existing = tmp_path / "file"
    existing.write_text("")
    assert main(["animate", "--example", "v6-diesel", "--mode", "all", "-o", str(existing)]) == 2
    assert "needs a folder" in capsys.readouterr().err and existing.is_file()
    with pytest.raises(OptionError, match="not a folder"):  # the library refuses too
        render.animate_all(engsim.read_input(engsim.example_path("v6-diesel")), existing)


def test_cli_animate_timestep_for_the_simulated_overlay(capsys, tmp_path):
    out = tmp_path / "m2.mp4"
    assert main(["animate", "--example", "v6-diesel", "--mode", "2", "--simulated", "--timestep", "0.05",
                 "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--timestep" in err and "too large" in err and not out.exists()
    assert main(["animate", "--example", "v6-diesel", "--mode", "2", "--simulated", "--timestep", "5e-4",
                 "--resolution", "64x48", "--fps", "8", "--cycles", "1", "-o", str(out)]) == 0
    assert iio.imread(out).shape == (8, 48, 64, 3)


def test_simulated_overlay_uses_the_timestep(v6, geometry):
    sol = engsim.solve(v6)
    for h in (1e-3, 2.5e-4):
        opts = render.RenderOptions(simulated=True, cycles=1, timestep=h, **SMALL)
        stage = render.Stage(v6, geometry, opts)
        try:
            analytic, simulated, s = render._mode_motion(v6, sol, stage, 6, opts)
        finally:
            stage.close()
        wh = 2 * np.pi * sol.frequencies_hz[5] * h
        assert np.abs(simulated - analytic).max() < np.abs(analytic).max() * (wh ** 2 / 8 + 1e-3)


def test_video_length_and_simulated_steps_are_limited():
    with pytest.raises(OptionError, match=r"cycles=1e\+09: .* \(MAX_FRAMES"):
        render.RenderOptions(cycles=1e9)
    with pytest.raises(OptionError, match="timestep must be a positive"):
        render.RenderOptions(timestep=0.0)
    v6 = engsim.read_input(engsim.example_path("v6-diesel"))
    opts = render.RenderOptions(simulated=True, cycles=3000, seconds_per_cycle=1.0, fps=30, timestep=1e-5,
                                width=64, height=48)
    stage = render.Stage(v6, None, opts)
    try:
        with pytest.raises(OptionError, match="MAX_SIMULATED_STEPS"):
            render._mode_motion(v6, engsim.solve(v6), stage, 1, opts)
    finally:
        stage.close()

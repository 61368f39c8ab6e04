"""Offscreen pictures and MP4 animations of the modes (MuJoCo Renderer, EGL or OSMesa).

Import this module only after :func:`engsim.render.gl.select_gl` (or with
``MUJOCO_GL`` set): MuJoCo picks its OpenGL backend at import time.

What is drawn: the engine's GEOENG wireframe as thin capsules with a faint
translucent hull, every further body (a cradle, ...) as a box spanning its
mounts in another colour, C.G. markers, a light floor and background; each
mount as a short rubber block from its base end on the base side of its
compression axis (fixed for a mount on ground, moving with the base body for
a mount between bodies) to its mount point on the carried body, so it
stretches and squeezes with the motion; a banner "Mode 6 - 16.46 Hz - THETAX 39%"
(number, frequency, and the DOF with the largest share of the mode's kinetic
energy; ``cradle.Z`` style names for n bodies). The physics helpers of the
MuJoCo model (tendons, anchor sites) are hidden.

Motion is the analytic mode shape (6n DOF) played kinematically, every body
with its own rigid poses (not linearized), exaggerated so the largest point
displacement is ``exaggeration`` times the engine size, in slow motion so
that one cycle lasts ``seconds_per_cycle`` of video whatever the frequency.
With ``simulated`` the MuJoCo free vibration of the same mode (started at a
physical 0.1 mm / 0.1 mrad, shown with the same exaggeration) is overlaid as
translucent copies of the bodies.

The played motion is periodic: when a whole number of cycles spans a whole
number of frames (30 fps at one cycle per second: every 30 frames), only
that period is rendered and encoded, and the video repeats it by stream copy
(no re-encoding, so the frames of later cycles decode bit for bit like the
first cycle's); ``all-modes.mp4`` is the mode videos joined the same way.
The frame rate and the period are never changed to make this possible: any
other timing (and the ``simulated`` overlay, which is not periodic) renders
every frame.

Long runs report to an optional ``progress(done, total, stage)`` callback
(frames done of all frames).
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import mujoco

from engsim.sim import spec as mjcf
from engsim.sim import rollout as simulate
from engsim.sim.integrator import MAX_STEPS, check_step_size, check_timestep
from engsim.errors import OptionError
from engsim.io.atomic import atomic_path
from engsim.io.geoeng import Geometry
from engsim.model.system import EngineSystem
from engsim.analysis.solution import Solution, solve

__all__ = ["RenderOptions", "Stage", "display_system", "animate_mode", "animate_all", "picture_axes", "picture_mode",
           "axes_lines", "axes_labels", "AxisLine", "AxisLabel", "AXIS_HALF_LENGTH", "TORQUE_AXIS_HALF_LENGTH",
           "mode_banner", "rpm_banner", "RPM_BANNER_STEP", "period_frames", "SIMULATED_AMPLITUDE", "MAX_FRAMES", "MAX_SIMULATED_STEPS"]

#: Physical amplitude of the simulated overlay (largest DOF, m or rad): small
#: enough to be linear (see the linearity limit of `engsim verify`).
SIMULATED_AMPLITUDE = 1e-4
#: Most frames one video may have: 100,000 frames (55 minutes at 30 fps, some
#: 30 minutes of rendering at 720p on the 2-core machine).
MAX_FRAMES = 100_000
#: Most MuJoCo steps of the ``simulated`` overlay's run: the one limit of every
#: MuJoCo run (:data:`engsim.sim.integrator.MAX_STEPS`, about two minutes).
MAX_SIMULATED_STEPS = MAX_STEPS
#: A motion repeats after ``k`` cycles when ``k * fps * seconds_per_cycle`` is
#: a whole number of frames to this relative precision (float round-off of
#: the options, e.g. 30 * 1.1 = 33.000000000000004).
_WHOLE_FRAMES = 1e-9
#: Largest number of cycles searched for a whole-frame period (24 fps at 1.1 s
#: per cycle repeats after 5 cycles, 132 frames).
_MAX_PERIOD_CYCLES = 100

_WIRE_RGBA = (0.12, 0.22, 0.45, 1.0)
_GHOST_RGBA = (0.95, 0.45, 0.1, 0.45)
_MODE_GHOST_RGBA = ((0.85, 0.2, 0.15, 0.5), (0.15, 0.45, 0.85, 0.5))
_MOUNT_RGBA = (0.1, 0.1, 0.1, 1.0)
_AXIS_RGBA = ((0.85, 0.15, 0.15, 1.0), (0.1, 0.6, 0.2, 1.0), (0.15, 0.3, 0.85, 1.0))
_TORQUE_RGBA = (0.75, 0.1, 0.75, 1.0)
#: Colour of the sky behind the scene (the light end of the former gradient skybox, as it showed).
_SKY_RGB = (0.89, 0.91, 0.945)


@dataclass(frozen=True)
class RenderOptions:
    """Picture and video options (validated).

    width, height : int, pixels (even, for H.264)
    fps : int
    cycles : float -- video length in mode cycles
    seconds_per_cycle : float -- slow motion: one cycle lasts this long in the video
    view : (3,) float -- direction from which the camera looks at the C.G. (ENGSIM's VIEWPOINT)
    draw_mounts : bool
    title : str or None -- extra banner line
    exaggeration : float -- largest point displacement / engine size
    simulated : bool -- overlay the MuJoCo free vibration
    timestep : float, s -- MuJoCo timestep of the ``simulated`` run (RK4)
    preset, crf : libx264 encoder preset and quality
    """

    width: int = 1280
    height: int = 720
    fps: int = 30
    cycles: float = 3.0
    seconds_per_cycle: float = 1.0
    view: tuple = (10.0, 10.0, 3.0)
    draw_mounts: bool = True
    title: str | None = None
    exaggeration: float = 0.05
    simulated: bool = False
    preset: str = "ultrafast"
    crf: int = 23
    timestep: float = mjcf.DEFAULT_TIMESTEP

    def __post_init__(self):
        for name in ("width", "height"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 16 or v > 4096 or v % 2:
                raise OptionError(f"{name} must be an even number of pixels in 16..4096, got {v!r}")
        if not isinstance(self.fps, int) or not 1 <= self.fps <= 240:
            raise OptionError(f"fps must be an integer in 1..240, got {self.fps!r}")
        for name in ("cycles", "seconds_per_cycle", "exaggeration"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise OptionError(f"{name} must be positive, got {v!r}")
        view = np.asarray(self.view, float)
        if view.shape != (3,) or not np.all(np.isfinite(view)) or not np.any(view):
            raise OptionError(f"view must be three numbers, not all zero, got {self.view!r}")
        if self.preset not in ("ultrafast", "superfast", "veryfast", "faster", "fast", "medium", "slow"):
            raise OptionError(f"unknown encoder preset {self.preset!r}")
        check_step_size(self.timestep)
        frames = self.cycles * self.seconds_per_cycle * self.fps
        if not frames <= MAX_FRAMES:
            raise OptionError(f"cycles={self.cycles:g}: {frames:.4g} frames ({self.cycles:g} cycles of "
                              f"{self.seconds_per_cycle:g} s at {self.fps} fps), more than the limit of {MAX_FRAMES} "
                              "(MAX_FRAMES, 55 minutes at 30 fps)")

    @property
    def nframes(self) -> int:
        return max(1, int(round(self.cycles * self.seconds_per_cycle * self.fps)))


def mode_banner(sol: Solution, mode: int) -> str:
    """``"Mode 6 - 16.46 Hz - THETAX 39%"``; ``mode`` is 1-based."""
    dof, pct = sol.dominant_dof[mode - 1]
    return f"Mode {mode} - {sol.frequencies_hz[mode - 1]:.2f} Hz - {dof} {pct:.0f}%"


#: A run-up's banner shows the crank speed rounded to this many rpm (the banner is drawn again only when
#: its text changes: about 500 times over a 600 to 6000 rpm run).
RPM_BANNER_STEP = 10


def rpm_banner(rpm: float) -> str:
    """``"3150 rpm"``: a run-up video's banner line of the crank speed at a frame, rounded to
    :data:`RPM_BANNER_STEP` rpm."""
    return f"{int(round(float(rpm) / RPM_BANNER_STEP)) * RPM_BANNER_STEP:d} rpm"


def _banner_fonts():
    """DejaVu Sans (bold, regular), the fonts matplotlib ships, found without importing matplotlib
    (its import costs about half a second); None when they are not there."""
    import importlib.util
    spec = importlib.util.find_spec("matplotlib")
    if spec is None or not spec.origin:
        return None
    folder = Path(spec.origin).parent / "mpl-data" / "fonts" / "ttf"
    fonts = (folder / "DejaVuSans-Bold.ttf", folder / "DejaVuSans.ttf")
    return fonts if all(f.exists() for f in fonts) else None


def _text_rgba(lines, width, scale):
    """Rasterize banner lines (dark text, light box behind the first) into an RGBA uint8 array, once per
    video, with Pillow (the layout and fonts of the former matplotlib banner: 22 pt at 100 dpi, scaled with
    the height; the first line bold on a 75 % white box)."""
    from PIL import Image, ImageDraw, ImageFont
    size = max(8.0, 22.0 * scale)  # points at 100 dpi
    h = int(size * 1.9 * len(lines) + 10)
    fonts = _banner_fonts()
    layer = Image.new("RGBA", (width, h), (0, 0, 0, 0))
    draw = ImageDraw.Draw(layer)
    ink = (20, 20, 31, 255)
    pad = 3 * 100 / 72  # the box's padding, 3 pt
    for i, line in enumerate(lines):
        px = size * (1.0 if i == 0 else 0.7) * 100 / 72
        font = (ImageFont.truetype(str(fonts[0 if i == 0 else 1]), max(1, round(px))) if fonts
                else ImageFont.load_default(size=max(1, round(px))))
        x, y = 0.012 * width, h * (i + 0.72) / len(lines)
        if i == 0:
            left, top, right, bottom = draw.textbbox((x, y), line, font=font, anchor="lm")
            box = Image.new("RGBA", (width, h), (0, 0, 0, 0))
            ImageDraw.Draw(box).rectangle((left - pad, top - pad, right + pad, bottom + pad), fill=(255, 255, 255, 191))
            layer = Image.alpha_composite(layer, box)
            draw = ImageDraw.Draw(layer)
        text = Image.new("RGBA", (width, h), (0, 0, 0, 0))
        ImageDraw.Draw(text).text((x, y), line, font=font, fill=ink, anchor="lm")
        layer = Image.alpha_composite(layer, text)
        draw = ImageDraw.Draw(layer)
    return np.asarray(layer).copy()


def display_system(system: EngineSystem) -> EngineSystem:
    """The system to draw: a body with fewer than six DOF gets all six and an isotropic inertia (the mean of
    its moments, at least its mass times (1 mm)^2), so that the render model is the free-jointed one of every
    other system; the poses drawn are prescribed (``Stage`` sets them), so the inertia never acts."""
    if not system.is_reduced:
        return system
    import dataclasses

    from engsim.model.system import DOF_NAMES

    def full(b):
        if not b.is_reduced:
            return b
        i = max(float(np.trace(np.asarray(b.inertia, float))) / 3.0, b.mass * 1e-6)
        return dataclasses.replace(b, dofs=DOF_NAMES, inertia=((i, 0.0, 0.0), (0.0, i, 0.0), (0.0, 0.0, i)),
                                   principal_angles_deg=None)

    return dataclasses.replace(system, body=full(system.body), bodies=tuple(full(b) for b in system.bodies))


def _check_simulated(system: EngineSystem, options) -> None:
    """OptionError for the MuJoCo overlay (``simulated``) of bodies with fewer than six DOF."""
    if options.simulated and system.is_reduced:
        raise OptionError("simulated=True: the MuJoCo run of bodies with fewer than six DOF is not available to "
                          "the videos yet; draw the analytic motion (simulated=False)")


def _shape(system: EngineSystem, sol: Solution, mode: int) -> np.ndarray:
    """Mode ``mode``'s shape (largest DOF = 1) on the 6n coordinates (held DOF 0): the poses ``Stage`` draws."""
    return system.expand(sol.shapes("largest")[:, mode - 1])


class Stage:
    """A render model of one system plus a camera; draws poses as frames.

    Poses are analytic DOF ``x`` (6n,), displacements from the rest pose,
    body after body (held DOF of bodies with fewer than six: 0; :func:`display_system`).
    """

    def __init__(self, system: EngineSystem, geometry: Geometry | None, options: RenderOptions):
        self.system = system
        self.options = options
        self.wires = mjcf.body_geometries(system, geometry)  # one per body, in its frame
        self.wire = self.wires[0]
        self.size = max(self.wire.extent, 0.2)
        spec = mjcf.build_spec(display_system(system), geometry=self.wire)
        self._dress(spec)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.cgs = mjcf.reference_positions(system)  # (n, 3)
        self.cg = self.cgs[0]
        self.n_dof = system.n_coordinates  # a pose: six per body
        top = system.topology
        self.carried = np.array([c for _, c in top])
        self.based = np.array([b for b, _ in top])  # -1: ground
        pos = np.array([m.position for m in system.mounts])
        self.offsets = pos - self.cgs[self.carried]  # mount points in their carried body's frame
        self.axes = mjcf.mount_axes(system)  # rows P, Q, R
        # base ends of the drawn mounts: fixed points for mounts on ground, else in the base body's frame
        self.base = pos - 0.07 * self.size * self.axes[:, 0]
        self.base_local = self.base - np.where(self.based[:, None] >= 0, self.cgs[np.maximum(self.based, 0)], 0.0)
        try:
            self.renderer = mujoco.Renderer(self.model, options.height, options.width)
        except Exception as exc:  # no GL context: name the packages
            from engsim.render.gl import GLError, INSTALL_HINT
            raise GLError(f"offscreen rendering failed with MUJOCO_GL={os.environ.get('MUJOCO_GL')!r} ({exc}); "
                          f"install Mesa: {INSTALL_HINT['egl']} (EGL) or {INSTALL_HINT['osmesa']} (OSMesa)") from None
        self.camera = self._camera()
        self.vopt = mujoco.MjvOption()
        for group in range(6):
            self.vopt.geomgroup[group] = group in (0, 2)
            self.vopt.sitegroup[group] = group == 0
            self.vopt.tendongroup[group] = 0
        self._banner = None
        self._banner_key = None  # the lines of the banner drawn (set_banner redraws only on a change)
        self._sky = self._backdrop_geom()

    # -- model dressing -------------------------------------------------------------
    def _dress(self, spec):
        if self.system.up != (0.0, 0.0, 1.0):  # a free camera is Z-up: a fixed one, placed in _camera, follows up
            spec.worldbody.add_camera(name="engsim_view", pos=[0.0, 0.0, 0.0])
        q = spec.visual.quality
        q.shadowsize = 0  # shadows and multisampling off: ~10x faster on CPU Mesa
        q.offsamples = 0
        q.numslices = 12  # thin capsules need few facets: 8 ms less per 720p frame
        q.numstacks = 6
        spec.visual.global_.offwidth = max(self.options.width, 64)
        spec.visual.global_.offheight = max(self.options.height, 64)
        spec.visual.headlight.ambient = [0.45, 0.45, 0.45]
        spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
        # no skybox (its textured sphere cost 12-17 ms of a 720p frame on CPU Mesa): a flat backdrop
        # behind the scene, added per frame (see _backdrop), gives the sky its colour
        floor = spec.geom("floor")
        floor.size = [3 * self.size, 3 * self.size, 0.5 * self.size]  # coarse render grid: 15x faster
        floor.rgba = [0.78, 0.78, 0.75, 1]
        spec.add_material(name="floor_mat", emission=0.3, specular=0.0, rgba=[0.78, 0.78, 0.75, 1])
        floor.material = "floor_mat"
        for g in spec.geoms:  # mounts are drawn per frame, stretched; hide the rigid blocks
            if g.name.endswith("_block"):
                g.group = 4
        body = spec.body("engine")
        lo, hi = self.wire.points.min(axis=0), self.wire.points.max(axis=0)
        body.add_geom(name="hull", type=mujoco.mjtGeom.mjGEOM_BOX, size=((hi - lo) / 2).tolist(),
                      pos=((hi + lo) / 2).tolist(), rgba=[0.3, 0.45, 0.7, 0.10], group=0)

    def _view_dir(self) -> np.ndarray:
        """The direction the camera looks from: ``options.view``; the default view turned with the file's up."""
        v = np.asarray(self.options.view, float)
        if self.system.up != (0.0, 0.0, 1.0) and tuple(self.options.view) == RenderOptions.view:
            v = mjcf.up_rotation(self.system.up) @ v
        return v

    def _camera(self):
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        v = self._view_dir()
        v = v / np.linalg.norm(v)
        fwd = -v
        cam.lookat[:] = self.cg
        cam.azimuth = float(np.degrees(np.arctan2(fwd[1], fwd[0])))
        cam.elevation = float(np.degrees(np.arcsin(np.clip(fwd[2], -1, 1))))
        # fit the bodies and mounts (with room for the motion) in the vertical field of view
        pts = np.vstack([self.wire.points] + [w.points + c - self.cg for w, c in zip(self.wires[1:], self.cgs[1:])]
                        + [self.offsets + self.cgs[self.carried] - self.cg])
        radius = float(np.max(np.linalg.norm(pts, axis=1))) * (1 + 2 * self.options.exaggeration) + 0.05 * self.size
        fovy = np.radians(self.model.vis.global_.fovy)
        aspect = self.options.width / self.options.height
        half = min(np.tan(fovy / 2), np.tan(fovy / 2) * aspect)
        cam.distance = float(radius / half * 0.92)
        if self.system.up != (0.0, 0.0, 1.0):
            # the same view with the file's up as the picture's up: the camera looks along -z (its frame's),
            # x to the right, y up (up projected off the view direction)
            up = np.asarray(self.system.up, float)
            y = up - (up @ fwd) * fwd
            if np.linalg.norm(y) < 1e-9:  # looking straight along up: any up in the picture
                y = np.eye(3)[int(np.argmin(np.abs(fwd)))] - fwd * fwd[int(np.argmin(np.abs(fwd)))]
            y /= np.linalg.norm(y)
            x = np.cross(fwd, y)
            i = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, "engsim_view")
            self.model.cam_pos[i] = np.asarray(self.cg, float) - fwd * cam.distance
            self.model.cam_quat[i] = mjcf.matrix_quat(np.column_stack([x, y, -fwd]))
            cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            cam.fixedcamid = i
        return cam

    # -- poses ----------------------------------------------------------------------
    def world(self, x, local, body: int = 0):
        """World coordinates of points ``local`` in body ``body``'s frame under pose ``x`` (6n,)."""
        xb = np.asarray(x, float)[6 * body:6 * body + 6]
        r = simulate.quat_to_matrix(simulate.quat_from_rotvec(xb[3:]))
        return self.cgs[body] + xb[:3] + np.asarray(local) @ r.T

    def _set_pose(self, x):
        x = np.asarray(x, float)
        if x.shape != (self.n_dof,):
            raise OptionError(f"a pose has {self.n_dof} DOF (6 per body), got shape {x.shape}")
        for b, cg in enumerate(self.cgs):
            self.data.qpos[7 * b:7 * b + 3] = cg + x[6 * b:6 * b + 3]
            self.data.qpos[7 * b + 3:7 * b + 7] = simulate.quat_from_rotvec(x[6 * b + 3:6 * b + 6])
        self.data.qvel[:] = 0
        mujoco.mj_kinematics(self.model, self.data)
        if self.system.up != (0.0, 0.0, 1.0):  # the fixed camera of a turned frame (on the world body) placed;
            i = self.camera.fixedcamid           # the lights left as the Z-up pictures have them
            self.data.cam_xpos[i] = self.model.cam_pos[i]
            mat = np.zeros(9)
            mujoco.mju_quat2Mat(mat, self.model.cam_quat[i])
            self.data.cam_xmat[i] = mat

    def _backdrop_geom(self):
        """(size, pos, mat, rgba) of the backdrop: a thin box square to the view, behind the floor's
        far edge, covering the field of view; its colour is calibrated once on an empty scene so
        that, lit by the headlight and the key light, it shows _SKY_RGB."""
        v = self._view_dir()
        v = v / np.linalg.norm(v)
        depth = self.camera.distance + 8 * self.size  # the floor spans 3 sizes around the C.G.
        fovy = np.radians(self.model.vis.global_.fovy)
        half_h = 1.3 * depth * np.tan(fovy / 2)
        half_w = half_h * self.options.width / self.options.height
        z = -v  # the box's normal towards the camera is +v
        up = np.asarray(self.system.up, float)
        x = np.cross(up, z) if abs(z @ up) < 0.99 else np.array([1.0, 0.0, 0.0])
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        mat = np.column_stack([x, y, z])
        size = np.array([half_w, half_h, 0.01 * self.size])
        pos = np.asarray(self.cg, float) - v * 8 * self.size
        probe = np.array([0.5, 0.5, 0.5, 1.0], np.float32)
        self.renderer.update_scene(self.data, camera=self.camera, scene_option=self.vopt)
        scn = self.renderer.scene
        scn.ngeom = 0
        self._put_backdrop(size, pos, mat, probe)
        lit = self.renderer.render()[self.options.height // 2, self.options.width // 2, :3] / 255.0
        gain = np.maximum(lit / probe[:3], 1e-3)
        rgba = np.concatenate([np.clip(np.asarray(_SKY_RGB) / gain, 0.0, 1.0), [1.0]]).astype(np.float32)
        return size, pos, mat, rgba

    def _put_backdrop(self, size, pos, mat, rgba):
        scn = self.renderer.scene
        if scn.ngeom >= scn.maxgeom:
            return
        g = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_BOX, np.asarray(size, float), np.asarray(pos, float),
                            np.asarray(mat, float).ravel(), np.asarray(rgba, np.float32))
        g.specular = 0.0
        g.shininess = 0.0
        scn.ngeom += 1

    def _add(self, kind, a, b, width, rgba, label=""):
        scn = self.renderer.scene
        if scn.ngeom >= scn.maxgeom:
            return
        g = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(g, kind, np.zeros(3), np.zeros(3), np.eye(3).ravel(), np.asarray(rgba, np.float32))
        mujoco.mjv_connector(g, kind, width, np.asarray(a, float), np.asarray(b, float))
        g.label = label
        scn.ngeom += 1

    def _add_wire(self, x, rgba):
        """Every body's wireframe at pose ``x`` (a ghost)."""
        for body, wire in enumerate(self.wires):
            pts = self.world(x, wire.points, body)
            for a, b in wire.segments:
                self._add(mujoco.mjtGeom.mjGEOM_CAPSULE, pts[a], pts[b], 0.005 * self.size, rgba)

    def mount_ends(self, x):
        """(m, 2, 3): each drawn mount's base end and tip (its mount point on the carried body) at pose ``x``."""
        out = np.empty((len(self.offsets), 2, 3))
        for j, (c, b) in enumerate(zip(self.carried, self.based)):
            out[j, 0] = self.base[j] if b < 0 else self.world(x, self.base_local[j], b)
            out[j, 1] = self.world(x, self.offsets[j], c)
        return out

    def _add_mounts(self, x):
        for base, tip in self.mount_ends(x):
            self._add(mujoco.mjtGeom.mjGEOM_CAPSULE, base, tip, 0.022 * self.size, _MOUNT_RGBA)
            foot = base - 0.012 * self.size * (tip - base) / max(np.linalg.norm(tip - base), 1e-12)
            self._add(mujoco.mjtGeom.mjGEOM_CYLINDER, foot, base, 0.04 * self.size, (0.45, 0.45, 0.45, 1))

    def set_banner(self, lines):
        """Draw ``lines`` over every frame from now on (rasterized again only when they change, so a banner
        that follows the frames, such as :func:`rpm_banner`'s, may be set before each frame)."""
        key = tuple(lines) if lines else ()
        if key == self._banner_key:
            return
        self._banner_key = key
        self._banner = _Overlay(_text_rgba(lines, self.options.width, self.options.height / 720)) if lines else None

    def frame(self, x, *, ghosts=(), lines=()) -> np.ndarray:
        """Render pose ``x`` (6n,); ``ghosts`` = [(pose, rgba)], ``lines`` = [(a, b, rgba, width_factor)]."""
        self._set_pose(np.asarray(x, float))
        self.renderer.update_scene(self.data, camera=self.camera, scene_option=self.vopt)
        self._put_backdrop(*self._sky)
        if self.options.draw_mounts:
            self._add_mounts(x)
        for pose, rgba in ghosts:
            self._add_wire(pose, rgba)
        for a, b, rgba, wf in lines:
            self._add(mujoco.mjtGeom.mjGEOM_CAPSULE, a, b, wf * self.size, rgba)
        img = self.renderer.render()
        if self._banner is not None:
            img = self._banner.apply(img)
        return img

    def project(self, points) -> np.ndarray:
        """Pixel coordinates (col, row) of world points in the last rendered frame."""
        cams = self.renderer.scene.camera
        pos = 0.5 * (np.array(cams[0].pos) + np.array(cams[1].pos))
        fwd = np.array(cams[0].forward)
        up = np.array(cams[0].up)
        right = np.cross(fwd, up)
        c = cams[0]
        half_h = (c.frustum_top - c.frustum_bottom) / 2
        half_w = half_h * self.options.width / self.options.height
        v = np.atleast_2d(points) - pos
        z = v @ fwd
        xs = (v @ right) / z * c.frustum_near
        ys = (v @ up) / z * c.frustum_near
        col = (xs - c.frustum_center) / half_w * 0.5 * self.options.width + 0.5 * self.options.width
        row = 0.5 * self.options.height - (ys - (c.frustum_top + c.frustum_bottom) / 2) / half_h * 0.5 * self.options.height
        return np.column_stack([col, row])

    def close(self):
        self.renderer.close()


class _Overlay:
    """An RGBA image prepared for fast alpha blending onto frames (integer math,
    only over the columns and rows where it is not transparent)."""

    def __init__(self, rgba):
        alpha = rgba[..., 3]
        rows = np.where(alpha.max(axis=1) > 0)[0]
        cols = np.where(alpha.max(axis=0) > 0)[0]
        if rows.size == 0:
            self.box = None
            return
        self.box = (rows[0], rows[-1] + 1, cols[0], cols[-1] + 1)
        r0, r1, c0, c1 = self.box
        a = alpha[r0:r1, c0:c1, None].astype(np.uint16)
        self.inv = 255 - a
        self.pre = rgba[r0:r1, c0:c1, :3].astype(np.uint16) * a

    def apply(self, img):
        if self.box is None:
            return img
        r0, r1, c0, c1 = self.box
        r1 = min(r1, img.shape[0])
        c1 = min(c1, img.shape[1])
        region = img[r0:r1, c0:c1].astype(np.uint16)
        img[r0:r1, c0:c1] = ((region * self.inv[:r1 - r0, :c1 - c0] + self.pre[:r1 - r0, :c1 - c0]) // 255).astype(np.uint8)
        return img


def _scale(stage: Stage, shape) -> float:
    """Factor that makes the largest point displacement of ``shape`` (6n,), over
    every body's drawn points and mount points, = exaggeration * size."""
    umax = 0.0
    for b, wire in enumerate(stage.wires):
        pts = np.vstack([wire.points, stage.offsets[stage.carried == b], stage.base_local[stage.based == b]])
        sb = shape[6 * b:6 * b + 6]
        disp = sb[:3] + np.cross(sb[3:], pts)
        umax = max(umax, float(np.max(np.linalg.norm(disp, axis=1))))
    return stage.options.exaggeration * stage.size / umax


def _mode_motion(system, sol, stage, mode, options):
    """Per-frame analytic poses and, with ``simulated``, MuJoCo poses (both exaggerated)."""
    _check_simulated(system, options)
    shape = _shape(system, sol, mode)
    s = _scale(stage, shape)
    tau = np.arange(options.nframes) / options.fps  # video time
    phase = 2 * np.pi * tau / options.seconds_per_cycle
    analytic = s * np.cos(phase)[:, None] * shape[None, :]
    simulated = None
    if options.simulated:
        f = sol.frequencies_hz[mode - 1]
        t_phys = tau / options.seconds_per_cycle / f
        h = options.timestep
        check_timestep(float(2 * np.pi * sol.frequencies_hz[-1]), h, "RK4")
        steps = int(np.ceil(float(t_phys[-1]) / h)) + 2
        if steps > MAX_SIMULATED_STEPS:
            raise OptionError(f"simulated=True: {float(t_phys[-1]):.4g} s of mode {mode} at timestep={h:g} would take "
                              f"{steps:,} MuJoCo steps, more than the limit of {MAX_SIMULATED_STEPS:,} "
                              "(MAX_SIMULATED_STEPS); use fewer cycles or a larger timestep")
        model = mjcf.build_model(system, damping=False, timestep=h, visual=False)
        traj = simulate.run(model, mjcf.reference_positions(system), (SIMULATED_AMPLITUDE * shape)[None],
                            nstep=steps)
        t = np.concatenate([[0.0], traj.time])
        xs = np.concatenate([(SIMULATED_AMPLITUDE * shape)[None], traj.x[0]])
        sampled = np.column_stack([np.interp(t_phys, t, xs[:, i]) for i in range(len(shape))])
        simulated = sampled * (s / SIMULATED_AMPLITUDE)
    return analytic, simulated, s


class _Writer:
    """MP4 writer (imageio-ffmpeg, libx264) fed from a background thread, so
    that piping a frame to ffmpeg overlaps with rendering the next one."""

    def __init__(self, path, options):
        import imageio.v2 as imageio

        from engsim.util.background import Background
        self._w = imageio.get_writer(str(path), format="FFMPEG", fps=options.fps, codec="libx264",
                                     pixelformat="yuv420p", macro_block_size=2, quality=None,
                                     ffmpeg_params=["-preset", options.preset, "-crf", str(options.crf)],
                                     ffmpeg_log_level="error")
        self._bg = Background(depth=4)

    def append_data(self, img):
        self._bg.submit(lambda: self._w.append_data(img))  # frames are fresh arrays (Renderer.render allocates)

    def close(self):
        try:
            self._bg.join()
        finally:
            self._w.close()


def open_writer(path, options):
    """An MP4 writer of ``options``' frame rate and encoder settings at ``path`` (frames piped to ffmpeg from a
    background thread); ``append_data(frame)`` each frame, ``close()`` at the end."""
    return _Writer(path, options)


def _check_mode(mode, system):
    n = system.n_dof
    if not isinstance(mode, (int, np.integer)) or isinstance(mode, bool) or not 1 <= mode <= n:
        raise OptionError(f"mode must be 1..{n}, got {mode!r}")


def _banner_lines(sol, mode, options, scale):
    extra = (f"exaggerated (largest motion {options.exaggeration * 100:g}% of engine size), "
             f"{scale_note(sol, mode, options)}")
    if options.simulated:
        extra += "; orange: MuJoCo"
    return [mode_banner(sol, mode)] + ([options.title] if options.title else []) + [extra]


def scale_note(sol, mode, options):
    """How much the video slows the mode down, e.g. ``"16.5x slower"``."""
    return f"{sol.frequencies_hz[mode - 1] * options.seconds_per_cycle:.1f}x slow motion"


def period_frames(options: RenderOptions) -> int:
    """Frames after which the played (analytic) motion repeats exactly: the
    fewest whole cycles that span a whole number of frames, or 0 when that is
    not shorter than the video (or with the ``simulated`` overlay, which is
    not periodic).  30 fps at one cycle per second: 30."""
    if options.simulated:
        return 0
    per_cycle = options.fps * options.seconds_per_cycle
    for k in range(1, _MAX_PERIOD_CYCLES + 1):
        n = k * per_cycle
        whole = round(n)
        if whole >= options.nframes:
            return 0
        if whole >= 1 and abs(n - whole) <= _WHOLE_FRAMES * n:
            return int(whole)
    return 0


def _mode_frames(stage, system, sol, mode, options, count=None):
    """The first ``count`` (default: all) frames of a mode's video."""
    analytic, simulated, s = _mode_motion(system, sol, stage, mode, options)
    stage.set_banner(_banner_lines(sol, mode, options, s))
    for k in range(options.nframes if count is None else count):
        ghosts = [(simulated[k], _GHOST_RGBA)] if simulated is not None else []
        yield stage.frame(analytic[k], ghosts=ghosts)


def _ffmpeg_concat(parts, out, fps):
    """Join MP4 files by stream copy (no re-encoding) into ``out``: ``parts`` = [(path, frames)],
    ``frames`` None for the whole file, else its first ``frames`` frames (cut between packets:
    libx264's ``ultrafast`` has no B-frames, so the kept frames decode as in the whole file)."""
    import subprocess

    import imageio_ffmpeg
    with tempfile.NamedTemporaryFile("w", suffix=".txt", dir=Path(out).parent, prefix=".concat.", delete=False) as fh:
        for path, frames in parts:
            quoted = str(Path(path).resolve()).replace("'", "'\\''")
            fh.write(f"file '{quoted}'\n")
            if frames is not None:
                fh.write(f"outpoint {(frames - 0.5) / fps!r}\n")  # before frame `frames`, after the last kept one
        listing = fh.name
    try:
        res = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-v", "error", "-f", "concat", "-safe", "0",
                              "-i", listing, "-c", "copy", "-f", "mp4", str(out)], capture_output=True, text=True)
    finally:
        os.unlink(listing)
    if res.returncode != 0:
        from engsim.errors import SimulationError
        raise SimulationError(f"the video {Path(out).name} could not be completed: ffmpeg could not join its parts "
                              f"({' '.join(res.stderr.split())[:300]})")


def _write_mode(stage, system, sol, mode, options, tmp, progress=None, done=0, total=None):
    """Write one mode's MP4 to ``tmp``: one period rendered and repeated by stream copy when the
    motion repeats within the video, else every frame.  Returns the frames done."""
    n = options.nframes
    total = n if total is None else total
    period = period_frames(options)
    target = tmp
    if period:
        fd, cycle = tempfile.mkstemp(prefix=f".{Path(tmp).name}.cycle.", suffix=".mp4", dir=Path(tmp).parent)
        os.close(fd)
        target = Path(cycle)
    try:
        w = open_writer(target, options)
        try:
            for img in _mode_frames(stage, system, sol, mode, options, count=period or n):
                w.append_data(img)
                done += 1
                if progress is not None:
                    progress(done, total, f"mode {mode}")
        finally:
            w.close()
        if period:
            whole, rest = divmod(n, period)
            _ffmpeg_concat([(target, None)] * whole + ([(target, rest)] if rest else []), tmp, options.fps)
            for _ in range(n - period):  # the repeated frames
                done += 1
                if progress is not None:
                    progress(done, total, f"mode {mode}")
    finally:
        if period:
            target.unlink(missing_ok=True)
    return done


def animate_mode(system: EngineSystem, mode: int, path, *, geometry: Geometry | None = None,
                 options: RenderOptions = RenderOptions(), progress=None) -> Path:
    """Write one mode's MP4 (atomically). ``mode`` is 1-based (1..6n).

    ``progress(done, total, stage)``, optional, is called after every frame.
    """
    _check_mode(mode, system)
    _check_simulated(system, options)
    sol = solve(system)
    stage = Stage(system, geometry, options)
    try:
        with atomic_path(path, suffix=".mp4") as tmp:
            _write_mode(stage, system, sol, mode, options, tmp, progress)
    finally:
        stage.close()
    return Path(path)


def animate_all(system: EngineSystem, outdir, *, geometry: Geometry | None = None,
                options: RenderOptions = RenderOptions(), combined: bool = True, progress=None) -> list:
    """Write ``mode1.mp4`` .. ``mode<6n>.mp4`` and (``combined``) ``all-modes.mp4``,
    all modes one after the other, each labelled (the mode videos joined by
    stream copy, not encoded again). Returns the paths.

    ``progress(done, total, stage)``, optional, is called after every frame
    (``done`` of ``total`` frames over all modes, ``stage`` = ``"mode 3"``).

    Raises
    ------
    OptionError
        When ``outdir`` exists and is not a folder.
    """
    _check_simulated(system, options)
    outdir = Path(outdir)
    if outdir.exists() and not outdir.is_dir():
        raise OptionError(f"{outdir} exists and is not a folder; the videos of every mode need a folder")
    outdir.mkdir(parents=True, exist_ok=True)
    sol = solve(system)
    n_modes = system.n_dof
    total = n_modes * options.nframes
    done = 0
    paths = []
    stage = Stage(system, geometry, options)
    try:
        for mode in range(1, n_modes + 1):
            with atomic_path(outdir / f"mode{mode}.mp4", suffix=".mp4") as tmp:
                done = _write_mode(stage, system, sol, mode, options, tmp, progress, done, total)
            paths.append(outdir / f"mode{mode}.mp4")
    finally:
        stage.close()
    if combined:  # written only when every mode is
        with atomic_path(outdir / "all-modes.mp4", suffix=".mp4") as tmp:
            _ffmpeg_concat([(p, None) for p in paths], tmp, options.fps)
        paths.append(outdir / "all-modes.mp4")
    return paths


def _save_png(img, path, labels=()):
    """PNG with optional text labels drawn by matplotlib: :class:`AxisLabel` items (anchored by their
    corner), or ``(col, row, text, rgba)`` tuples (their lower left corner there)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    import matplotlib.patheffects as pe
    h, w = img.shape[:2]
    fig = Figure(figsize=(w / 100, h / 100), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_axes([0, 0, 1, 1])
    ax.imshow(img)
    ax.set_axis_off()
    for item in labels:
        label = item if isinstance(item, AxisLabel) else AxisLabel(item[2], item[0], item[1], item[3], "left", "baseline")
        ax.text(label.col, label.row, label.text, color=label.rgba[:3], fontsize=max(7, 13 * h / 720),
                fontweight="bold", ha=label.ha, va=label.va,
                path_effects=[pe.withStroke(linewidth=3, foreground="white")])
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    return Path(path)


#: Half the length of each elastic axis drawn, and of the torque roll axis, in engine sizes.
AXIS_HALF_LENGTH = 0.55
TORQUE_AXIS_HALF_LENGTH = 0.8
#: How far above the floor an axis drawn ends at the least (engine sizes): an axis that would reach below it
#: is drawn shorter, both halves alike, so that its end and its label stay in view.
FLOOR_CLEARANCE = 0.02
#: The margin (a fraction of the picture's width and height) an axis end needs for its label's text to fit
#: beside it; the end that has it is the one labelled.
LABEL_ROOM = 0.05


@dataclass(frozen=True)
class AxisLine:
    """A line of the axes picture: ``name`` (``E1``, ``E2``, ``E3``, ``TRA``) from ``start`` to ``end``
    (world points, m) through ``middle`` (the center of elasticity, the C.G.), drawn ``width`` engine sizes
    thick in ``rgba``."""

    name: str
    start: np.ndarray
    end: np.ndarray
    middle: np.ndarray
    rgba: tuple
    width: float


@dataclass(frozen=True)
class AxisLabel:
    """A text label of a picture: its anchor ``(col, row)`` in pixels and which corner of the text sits
    there (matplotlib's ``ha``: ``left``/``center``/``right``, ``va``: ``bottom``/``center``/``top``/``baseline``)."""

    text: str
    col: float
    row: float
    rgba: tuple
    ha: str
    va: str


def axes_lines(stage: "Stage", solution: Solution) -> tuple:
    """The :class:`AxisLine` items of the axes picture: the elastic axes E1, E2, E3 through the center of
    elasticity and the torque roll axis TRA through the engine's C.G."""
    center = stage.cg + solution.elastic.point
    up = np.asarray(stage.system.up, dtype=float)
    floor = float(np.asarray(stage.model.geom("floor").pos) @ up) + FLOOR_CLEARANCE * stage.size

    def half(point, axis, length):
        """``length``, or less where the axis would reach below the floor (its end hidden, its label lost):
        both halves alike, so that the line stays centred on its point."""
        rise = abs(float(np.asarray(axis) @ up))
        room = float(np.asarray(point) @ up) - floor
        return min(length, room / rise) if rise > 1e-12 and room > 0 else length

    out = []
    for i, (axis, rgba) in enumerate(zip(solution.elastic.axes, _AXIS_RGBA)):
        h = half(center, axis, AXIS_HALF_LENGTH * stage.size)
        out.append(AxisLine(f"E{i + 1}", center - h * axis, center + h * axis, center, rgba, 0.006))
    ta = np.asarray(solution.torque_axis)
    tra = half(stage.cg, ta, TORQUE_AXIS_HALF_LENGTH * stage.size) * ta
    out.append(AxisLine("TRA", stage.cg - tra, stage.cg + tra, stage.cg, _TORQUE_RGBA, 0.008))
    return tuple(out)


def axes_labels(stage: "Stage", lines) -> tuple:
    """A label for each of ``lines`` (:func:`axes_lines`) at its end in the last rendered frame: its ``end``
    (the positive direction), or its ``start`` where the end lies outside the picture; the text's corner on
    that end's projected point and the text beyond it, away from the line; and ``CE`` at the center of
    elasticity."""
    width, height = stage.options.width, stage.options.height

    def inside(p, mx=0.0, my=0.0):
        return mx <= p[0] < width - mx and my <= p[1] < height - my

    def roomy(p):  # inside with room for the text beyond the end
        return inside(p, LABEL_ROOM * width, LABEL_ROOM * height)

    out = []
    for line in lines:
        (a, b) = stage.project(np.array([line.start, line.end]))
        if roomy(a) != roomy(b):
            tip, other = (a, b) if roomy(a) else (b, a)
        else:
            tip, other = (a, b) if inside(a) and not inside(b) else (b, a)
        dx, dy = tip - other  # a line near upright on the picture: the text centred over its end, and so on
        ha = "center" if abs(dx) < 0.3 * abs(dy) else "left" if dx >= 0 else "right"
        va = "center" if abs(dy) < 0.3 * abs(dx) else "bottom" if dy <= 0 else "top"
        out.append(AxisLabel(line.name, float(tip[0]), float(tip[1]), line.rgba, ha, va))
    elastic = [line for line in lines if line.name.startswith("E")]
    if elastic:
        (c,) = stage.project(np.array([elastic[0].middle]))
        out.append(AxisLabel("CE", float(c[0]), float(c[1]), (0.1, 0.1, 0.1, 1), "left", "top"))
    return tuple(out)


def picture_axes(system: EngineSystem, path, *, geometry: Geometry | None = None,
                 options: RenderOptions = RenderOptions(), axes: bool = True) -> Path:
    """Still of the engine at rest with the elastic axes (at the center of
    elasticity) and the torque roll axis drawn as lines, each labelled at its end
    (:func:`axes_lines`, :func:`axes_labels`)."""
    sol = solve(system)
    if axes and sol.engine_reduced_reason:
        raise OptionError(f"the axes picture: {sol.engine_reduced_reason}; draw the rest pose (axes=False) "
                          "or a mode")
    stage = Stage(system, geometry, options)
    try:
        lines = axes_lines(stage, sol) if axes else ()
        banner = [options.title or (system.title or "engine"),
                  "elastic axes E1 E2 E3 at the center of elasticity, torque roll axis TRA through the C.G."
                  if axes else "rest pose"]
        stage.set_banner(banner)
        img = stage.frame(np.zeros(system.n_coordinates),
                          lines=[(ln.start, ln.end, ln.rgba, ln.width) for ln in lines])
        return _save_png(img, path, axes_labels(stage, lines) if axes else ())
    finally:
        stage.close()


def picture_mode(system: EngineSystem, mode: int, path, *, geometry: Geometry | None = None,
                 options: RenderOptions = RenderOptions()) -> Path:
    """Still of a mode (1..6n): its two extreme poses (translucent) over the rest pose."""
    _check_mode(mode, system)
    sol = solve(system)
    stage = Stage(system, geometry, options)
    try:
        shape = _shape(system, sol, mode)
        s = _scale(stage, shape)
        stage.set_banner([mode_banner(sol, mode)] + ([options.title] if options.title else [])
                         + ["rest pose with the two extreme poses (red +, blue -), largest point motion "
                            f"{options.exaggeration * 100:g}% of the engine size"])
        img = stage.frame(np.zeros(system.n_coordinates),
                          ghosts=[(s * shape, _MODE_GHOST_RGBA[0]), (-s * shape, _MODE_GHOST_RGBA[1])])
        return _save_png(img, path)
    finally:
        stage.close()

"""
The robot rendered offscreen by MuJoCo: the replay video of a recorded run and a still.

:class:`MotionRenderer` draws the generated MJCF (:func:`biped_sim.mjcf.load_model`, the one
robot description) at given joint positions offscreen with MuJoCo's own renderer (``mjr_render``
into an offscreen buffer, as ``mujoco.Renderer`` does) from a fixed camera above the hips that
frames the legs' whole workspace, so that every frame of every run is drawn at one scale. The
picture has a floor of FLOOR_SQUARE_MM checker squares under the legs (the fixed base's at
:func:`~biped_control.report.motion_frames.floor_height`, the floating base's on its ground
plane), the torso box see-through with its edges drawn (the hips and the folded legs sit inside
it) and a legend naming the legs' colours and the floor's squares. :func:`write_motion_video`
replays :class:`~biped_control.report.motion_frames.MotionFrames` (the recorded `joint_states`
sampled at the video's frame rate by stamp) into an MP4 with the sim time and the plan's phase
written in the top-left corner; :func:`write_still` draws one pose. :func:`write_motion_media`
writes both for a report and says in one line when there is no OpenGL context to render with. A
floating-base model is drawn from MuJoCo's whole ``qpos`` (base pose and joints,
:meth:`MotionRenderer.render_qpos`) from
:func:`~biped_control.report.motion_frames.floating_view`, a camera above the ground that
follows the base horizontally once it has left its start (:func:`follow_shifts`), with marks of
the caller's drawn into the scene (:class:`SceneMarks`: arrows, lines, spheres, discs) and text
at points of the world (:meth:`MotionRenderer.project`); :func:`write_video` encodes any
sequence of frames.

The floor is added to the rendered model only (:func:`scene_model`), as a plane that neither
collides nor has mass: the plant's model, and so every simulated run, is unchanged.

The OpenGL backend is ``MUJOCO_GL`` (``egl``, ``osmesa`` or ``glfw``), ``egl`` where it is
unset, and is chosen when a renderer is made. (``mujoco.Renderer`` takes the backend MuJoCo
chose when it was first imported, GLFW where ``MUJOCO_GL`` was unset then: in a process that
imported MuJoCo before this module, such as a test session, it could not render headless.)
"""

from __future__ import annotations

import importlib
import os
import sys
from pathlib import Path
from typing import Any, Callable, Self, Sequence

import mujoco
import numpy as np
from PIL import Image, ImageDraw, ImageFont
from tqdm import tqdm

from biped_control.config import BipedConfig, RobotDescription
from biped_control.report.files import write_atomic
from biped_control.report.motion_frames import (
    CameraView, MotionFrames, floor_height, pose_view, workspace_view)
from biped_control.structure import biped_structure
from biped_sim.mjcf import build_mjcf, load_model

VIDEO_FILE = 'motion.mp4'
STILL_FILE = 'robot.png'
#: (width, height) [px] of the video; multiples of 16, as H.264 in yuv420p wants.
VIDEO_SIZE = (640, 480)
STILL_SIZE = (960, 720)
#: Side [mm] of the floor's checker squares: the pictures' scale.
FLOOR_SQUARE_MM = 10
#: Name of the fixed base's floor geom in the rendered model (the floating base has 'ground').
FLOOR_GEOM = 'floor'
#: The two colours (rgb 0..1) of the floor's checker squares (lit by the top light and the
#: headlight: about as bright on the pictures seen from 20 degrees above).
FLOOR_RGB = ((0.80, 0.80, 0.79), (0.66, 0.68, 0.72))
_FLOOR_LIT = 1.0
_TOP_LIGHT = 0.45                # diffuse rgb of the model's top light in the pictures
_FLOOR_HALF_SIZE = 0.3           # m, the fixed base's floor drawn out to +-this
_TORSO_ALPHA = 0.12              # opacity of the torso box in the pictures
_EDGE_RGBA = (0.3, 0.3, 0.3, 1.0)   # the torso box's edges
_EDGE_PX = 2.0                   # px, their width
_BACKDROP_TOP = (1.0, 1.0, 1.0)      # rgb 0..1 of the backdrop's gradient
_BACKDROP_BOTTOM = (0.82, 0.85, 0.9)
_TEXT_RGB = (20, 20, 20)
_TEXT_SIZE = 0.045               # text height / image height
_LEGEND_SIZE = 0.035             # legend text height / image height
_CRF_QUALITY = 8                 # imageio's 0..10 quality of the H.264 stream
#: MUJOCO_GL value -> the MuJoCo module whose GLContext makes an offscreen context.
_GL_BACKENDS = {'egl': 'mujoco.egl', 'osmesa': 'mujoco.osmesa', 'glfw': 'mujoco.glfw'}
_DEFAULT_GL = 'egl'
_FOLLOW_SLACK = 0.02             # m the floating base moves before the camera follows it
_MAX_GEOMS = 1000                # scene capacity: the model's geoms and the marks


class RenderUnavailable(RuntimeError):
    """No OpenGL context can be made for offscreen rendering; the message says why."""


def gl_backend() -> str:
    """Return the OpenGL backend to render with: ``MUJOCO_GL``, else ``egl``."""
    return os.environ.get('MUJOCO_GL', '').strip().lower() or _DEFAULT_GL


def gl_context(width: int, height: int) -> Any:
    """Make and bind an offscreen GL context of the backend; RenderUnavailable if none."""
    backend = gl_backend()
    if backend not in _GL_BACKENDS:
        raise RenderUnavailable(f'no OpenGL context for offscreen rendering (MUJOCO_GL='
                                f"{backend!r}: not one of {', '.join(_GL_BACKENDS)})")
    try:
        context = importlib.import_module(_GL_BACKENDS[backend]).GLContext(width, height)
        context.make_current()
    except Exception as err:   # each backend fails in its own way (ImportError, GL errors)
        raise RenderUnavailable(f'no OpenGL context for offscreen rendering '
                                f'(MUJOCO_GL={backend!r}: {err})') from err
    return context


def scene_model(config: BipedConfig) -> mujoco.MjModel:
    """
    Compile the plant's MJCF (:func:`biped_sim.mjcf.build_mjcf`) with a backdrop and a floor.

    Added: a skybox texture (MuJoCo clears to black without one, and a see-through torso
    would show black) and a checker material of FLOOR_SQUARE_MM squares, on the floating
    base's ground plane or, for the fixed base, on a FLOOR_GEOM plane at
    :func:`~biped_control.report.motion_frames.floor_height` that neither collides
    (contype = conaffinity = 0) nor has mass. Bodies, joints and the other geoms are those of
    :func:`biped_sim.mjcf.load_model`, checked name for name.
    """
    settings = {'timestep': config.plant.timestep,
                'hard_stop_margin_deg': config.plant.hard_stop_margin_deg}
    spec = mujoco.MjSpec.from_string(build_mjcf(config.robot, **settings))
    spec.add_texture(name='backdrop', type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=_BACKDROP_TOP,
                     rgb2=_BACKDROP_BOTTOM, width=64, height=64)
    _add_floor(spec, config.robot)
    model = spec.compile()
    plant = load_model(config.robot, **settings)
    for kind, count in (('joint', 'njnt'), ('body', 'nbody'), ('geom', 'ngeom')):
        names = [[getattr(m, kind)(k).name for k in range(getattr(m, count))]
                 for m in (model, plant)]
        if [n for n in names[0] if n != FLOOR_GEOM] != names[1]:
            raise RuntimeError(f'the rendered model\'s {kind}s differ from the plant\'s')
    return model


def _add_floor(spec: mujoco.MjSpec, description: RobotDescription) -> None:
    """Give the floor its checker: the floating base's ground, or a new visual plane."""
    # A 2-D checker texture holds 2 x 2 squares; on a plane with texuniform, a texture repeats
    # 2 / texrepeat m (measured: test/tools/test_motion_views.py finds the squares' side).
    spec.add_texture(name='floor_checker', type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, rgb1=FLOOR_RGB[0],
                     rgb2=FLOOR_RGB[1], width=64, height=64)
    material = spec.add_material(name='floor_checker', texuniform=True,
                                 texrepeat=[1000.0 / FLOOR_SQUARE_MM] * 2,
                                 reflectance=0.0, specular=0.0, rgba=[1.0, 1.0, 1.0, 1.0])
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = 'floor_checker'
    if description.base == 'floating':
        ground = spec.geom('ground')
        ground.material, ground.rgba = 'floor_checker', [1.0, 1.0, 1.0, 1.0]
        return
    toe_radius = float(spec.site('right_toe').size[0])
    spec.worldbody.add_geom(name=FLOOR_GEOM, type=mujoco.mjtGeom.mjGEOM_PLANE,
                            size=[_FLOOR_HALF_SIZE, _FLOOR_HALF_SIZE, 0.01],
                            pos=[0.0, 0.0, floor_height(description, toe_radius)],
                            material='floor_checker', contype=0, conaffinity=0,
                            group=1, mass=0.0)


class SceneMarks:
    """
    Marks drawn into a rendered scene besides the model: arrows, lines, spheres, discs.

    Positions are in the world [m], colours rgba 0..1. Made by
    :meth:`MotionRenderer.render_qpos` for its `marks` callback, which adds to it.
    """

    def __init__(self, scene: mujoco.MjvScene) -> None:
        """Add to `scene`, after the model's geoms."""
        self._scene = scene

    def _geom(self, kind: int, rgba: Sequence[float]) -> mujoco.MjvGeom | None:
        """Return the next free geom of the scene, initialised (None when it is full)."""
        if self._scene.ngeom >= self._scene.maxgeom:
            return None
        geom = self._scene.geoms[self._scene.ngeom]
        mujoco.mjv_initGeom(geom, kind, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                            np.asarray(rgba, dtype=np.float32))
        geom.category = mujoco.mjtCatBit.mjCAT_DECOR
        self._scene.ngeom += 1
        return geom

    def line(self, start: np.ndarray, end: np.ndarray, rgba: Sequence[float],
             width_px: float = 2.0) -> None:
        """Draw a line from `start` to `end`, `width_px` wide on the image."""
        geom = self._geom(mujoco.mjtGeom.mjGEOM_LINE, rgba)
        if geom is not None:
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, width_px,
                                 np.asarray(start, float), np.asarray(end, float))

    def arrow(self, start: np.ndarray, end: np.ndarray, rgba: Sequence[float],
              radius: float) -> None:
        """Draw an arrow from `start` to `end` [m], its shaft `radius` [m] thick."""
        if np.linalg.norm(np.asarray(end, float) - start) < 1e-9:
            return
        geom = self._geom(mujoco.mjtGeom.mjGEOM_ARROW, rgba)
        if geom is not None:
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, radius,
                                 np.asarray(start, float), np.asarray(end, float))

    def sphere(self, centre: np.ndarray, radius: float, rgba: Sequence[float]) -> None:
        """Draw a sphere of `radius` [m] at `centre`."""
        geom = self._geom(mujoco.mjtGeom.mjGEOM_SPHERE, rgba)
        if geom is not None:
            geom.size[:] = radius
            geom.pos[:] = centre

    def disc(self, centre: np.ndarray, radius: float, rgba: Sequence[float],
             height: float = 2e-4) -> None:
        """Draw a flat disc of `radius` [m] on the horizontal plane through `centre`."""
        geom = self._geom(mujoco.mjtGeom.mjGEOM_CYLINDER, rgba)
        if geom is not None:
            geom.size[:] = (radius, radius, 0.5 * height)
            geom.pos[:] = np.asarray(centre, float) + (0.0, 0.0, 0.5 * height)

    def box_edges(self, centre: np.ndarray, rotation: np.ndarray, half: np.ndarray,
                  rgba: Sequence[float], width_px: float) -> None:
        """Draw the twelve edges of a box of half sizes `half` (3,) at `centre`, `rotation`."""
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        corners = centre + (signs * half) @ np.asarray(rotation).T
        for i in range(8):
            for j in range(i + 1, 8):
                if np.sum(signs[i] != signs[j]) == 1:
                    self.line(corners[i], corners[j], rgba, width_px)


Marks = Callable[[SceneMarks, mujoco.MjData], None]


class OffscreenRenderer:
    """
    An offscreen MuJoCo view of a model from a fixed camera: images, a caption and a legend.

    What every picture of this package shares (the paper's biped's and a URDF robot's): the
    model's offscreen buffer grown to `size` (width, height) [px], the camera of a
    :class:`CameraView`, a soft headlight, images read back top row first, the caption in the
    top-left corner and the legend at the bottom. One offscreen GL context per renderer;
    :meth:`close` (or ``with``) frees it. Raises RenderUnavailable when no context can be
    made (no EGL, an unusable ``MUJOCO_GL``).
    """

    def __init__(self, model: mujoco.MjModel, size: tuple[int, int], view: CameraView,
                 legend: Sequence[tuple[str, tuple[int, int, int]]], *,
                 legend_size: float = _LEGEND_SIZE, max_geoms: int = _MAX_GEOMS) -> None:
        """Open a renderer of `model` at `size`, seen from `view`, with its `legend` entries."""
        width, height = size
        model.vis.global_.offwidth = max(width, model.vis.global_.offwidth)
        model.vis.global_.offheight = max(height, model.vis.global_.offheight)
        model.vis.global_.fovy = view.fovy
        # A soft headlight plus the model's own lights: the robot reads in 3-D from any side.
        model.vis.headlight.ambient[:] = 0.35
        model.vis.headlight.diffuse[:] = 0.55
        self.model = model
        self.data = mujoco.MjData(model)
        self.size = (width, height)
        self.legend = list(legend)
        self._gl = gl_context(width, height)
        self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self._scene = mujoco.MjvScene(model, maxgeom=max_geoms)
        self._option = mujoco.MjvOption()
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._pixels = np.empty((height, width, 3), dtype=np.uint8)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.lookat[:] = view.lookat
        self.camera.distance = view.distance
        self.camera.azimuth = view.azimuth
        self.camera.elevation = view.elevation
        self._view = view
        self._lookat = np.array(view.lookat, dtype=float)
        self._font = ImageFont.load_default(size=max(10, round(_TEXT_SIZE * height)))
        self._legend_font = ImageFont.load_default(size=max(9, round(legend_size * height)))

    def _read(self, decorate: Callable[[mujoco.MjvScene], None] | None = None) -> np.ndarray:
        """Render ``data`` as it stands (kinematics done), `decorate` the scene; the image."""
        self._gl.make_current()
        mujoco.mjv_updateScene(self.model, self.data, self._option, None, self.camera,
                               mujoco.mjtCatBit.mjCAT_ALL, self._scene)
        if decorate is not None:
            decorate(self._scene)
        mujoco.mjr_render(self._rect, self._scene, self._context)
        mujoco.mjr_readPixels(self._pixels, None, self._rect, self._context)
        return np.flipud(self._pixels).copy()   # OpenGL's rows run bottom-up

    def caption(self, image: np.ndarray, text: str = '') -> np.ndarray:
        """Return `image` with `text` written in its top-left corner and the legend."""
        picture = Image.fromarray(image)
        margin = round(0.02 * self.size[1])
        draw = ImageDraw.Draw(picture)
        if text:
            draw.text((margin, margin), text, fill=_TEXT_RGB, font=self._font)
        draw_legend(draw, self.legend, self._legend_font, (margin, self.size[1] - margin))
        return np.asarray(picture)

    def close(self) -> None:
        """Free the rendering context and the GL context."""
        self._gl.make_current()
        self._context.free()
        self._gl.free()

    def __enter__(self) -> Self:
        """Use as a context manager: the GL context is freed on exit."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Free the GL context."""
        self.close()


class MotionRenderer(OffscreenRenderer):
    """
    Draws the paper's biped at joint positions q (n,) [rad] into RGB images (h, w, 3) uint8.

    The scene of :func:`scene_model`: the torso see-through with its edges drawn, the floor,
    the top light; one GL context per renderer (:class:`OffscreenRenderer`).
    """

    def __init__(self, config: BipedConfig, size: tuple[int, int] = VIDEO_SIZE,
                 view: CameraView | None = None) -> None:
        """Load the MJCF of `config` and open a renderer of `size` (width, height) [px]."""
        model = scene_model(config)
        super().__init__(model, size, view or workspace_view(config.robot),
                         legend_entries(config.robot, model))
        model.light_diffuse[:] = _TOP_LIGHT   # the floor's squares not washed out
        # The torso box would hide the hips and the upper links inside it: drawn see-through,
        # its edges drawn as lines (:meth:`_draw`) so that it still reads as a box.
        self._torso = model.body('torso').id
        self._torso_geom = model.geom('torso_geom').id
        model.geom_rgba[self._torso_geom, 3] = _TORSO_ALPHA
        self._torso_half = model.geom_size[self._torso_geom].copy()
        # qpos addresses of the joints in joint order (a floating base puts its own first).
        self._joints = [model.joint(name).qposadr[0] for name in config.robot.joint_names]

    def render(self, q: np.ndarray) -> np.ndarray:
        """Return the image of the robot at `q` (n,) [rad] on the backdrop."""
        self.data.qpos[self._joints] = q
        return self._draw()

    def render_qpos(self, qpos: np.ndarray, shift: np.ndarray | None = None,
                    marks: Marks | None = None) -> np.ndarray:
        """
        Return the image of the model at MuJoCo positions `qpos` (nq,) (a free joint's too).

        The camera looks at its view's point moved by `shift` (3,) [m] for this image only
        (a camera that follows the robot); `marks` adds its marks to the scene, given the
        model's data at `qpos`.
        """
        self.data.qpos[:] = qpos
        if shift is not None:
            self.camera.lookat[:] = self._lookat + shift
        try:
            return self._draw(marks)
        finally:
            self.camera.lookat[:] = self._lookat

    def project(self, points: np.ndarray, shift: np.ndarray | None = None) -> np.ndarray:
        """
        Return the pixel (column, row) (..., 2) of world points (..., 3) [m] on the images.

        The camera is the renderer's, looking at its point moved by `shift` as
        :meth:`render_qpos` does: a label written there sits on the point drawn.
        """
        lookat = self._lookat + (0.0 if shift is None else np.asarray(shift, float))
        view = CameraView(lookat=lookat, distance=self._view.distance,
                          azimuth=self._view.azimuth, elevation=self._view.elevation,
                          fovy=self._view.fovy)
        return project_points(view, self.size, points)

    def _draw(self, marks: Marks | None = None) -> np.ndarray:
        """Render the model at ``data.qpos`` at rest, the marks too, and read the image back."""
        self.data.qvel[:] = 0.0
        mujoco.mj_forward(self.model, self.data)

        def decorate(scene: mujoco.MjvScene) -> None:
            for k in range(scene.ngeom):
                geom = scene.geoms[k]
                if geom.objtype == mujoco.mjtObj.mjOBJ_GEOM and geom.objid == self._torso_geom:
                    geom.castshadow = 0     # a see-through box: its shadow would hide the legs'
            extra = SceneMarks(scene)
            extra.box_edges(self.data.xpos[self._torso],
                            self.data.xmat[self._torso].reshape(3, 3), self._torso_half,
                            _EDGE_RGBA, _EDGE_PX)
            if marks is not None:
                marks(extra, self.data)

        return self._read(decorate)

    def frame(self, frames: MotionFrames, k: int) -> np.ndarray:
        """Frame `k` of the replay: the state it shows, its sim time and phase written on it."""
        return self.caption(self.render(frames.q[k]),
                            f't = {frames.t[k]:6.3f} s   {frames.phase[k]}')


def project_points(view: CameraView, size: tuple[int, int], points: np.ndarray) -> np.ndarray:
    """
    Pixel (column, row) (..., 2) of world points (..., 3) [m] seen by MuJoCo's free camera.

    The camera at `view` with its vertical field of view on an image of `size` (width,
    height) [px]; rows count down from the top, as the images read back have them.
    """
    az, el = np.radians(view.azimuth), np.radians(view.elevation)
    forward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    right = np.cross(forward, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    relative = np.asarray(points, dtype=float) - view.position
    depth = relative @ forward
    scale = 1.0 / np.tan(np.radians(0.5 * view.fovy))
    width, height = size
    x = scale * (relative @ right) / depth * height / width
    y = scale * (relative @ up) / depth
    return np.stack([0.5 * (1.0 + x) * width, 0.5 * (1.0 - y) * height], axis=-1)


def legend_entries(description: RobotDescription,
                   model: mujoco.MjModel) -> list[tuple[str, tuple[int, int, int]]]:
    """(label, rgb 0..255) of the legend: each leg in its colour (the model's), the floor."""
    entries = []
    for leg in biped_structure(description):
        rgba = model.geom_rgba[model.geom(f'{leg.links[0].body_name}_geom').id]
        entries.append((f'{leg.leg} leg', tuple(int(round(255 * c)) for c in rgba[:3])))
    entries.append((f'floor: {FLOOR_SQUARE_MM} mm squares',
                    tuple(int(round(min(255.0, 255 * _FLOOR_LIT * c))) for c in FLOOR_RGB[1])))
    return entries


def draw_legend(draw: ImageDraw.ImageDraw, entries: Sequence[tuple[str, tuple[int, int, int]]],
                font: Any, bottom_left: tuple[int, int]) -> None:
    """Write the legend's entries in one row on a white plate from `bottom_left` [px]."""
    height = font.size
    gap, pad = round(0.4 * height), round(0.3 * height)
    widths = [height + gap + round(draw.textlength(label, font=font)) for label, _ in entries]
    left, bottom = bottom_left
    right = left + sum(widths) + height * (len(entries) - 1) + 2 * pad
    draw.rectangle((left, bottom - height - 2 * pad, right, bottom), fill=(255, 255, 255),
                   outline=(170, 170, 170))
    x, top = left + pad, bottom - pad - height
    for (label, rgb), width in zip(entries, widths):
        draw.rectangle((x, top, x + height, top + height), fill=rgb, outline=(60, 60, 60))
        draw.text((x + height + gap, top), label, fill=_TEXT_RGB, font=font)
        x += width + height


def write_motion_video(path: Path, frames: MotionFrames, renderer: MotionRenderer, *,
                       progress: bool = False) -> Path:
    """Encode every frame of `frames` into an H.264 MP4 at `path` (atomically)."""
    return write_video(path, len(frames), frames.fps, renderer.size,
                       lambda k: renderer.frame(frames, k), progress=progress)


def write_video(path: Path, count: int, fps: float, size: tuple[int, int],
                draw: Callable[[int], np.ndarray], *, progress: bool = False) -> Path:
    """Encode frames ``draw(0) .. draw(count - 1)`` of `size` into an H.264 MP4 (atomically)."""
    import imageio_ffmpeg

    def encode(tmp: Path) -> None:
        # The temporary name has no .mp4 extension, so the container is named for ffmpeg.
        # Without the macroblock tree a frame's quantisers do not depend on the frames after
        # it: the same picture in two videos is encoded alike.
        writer = imageio_ffmpeg.write_frames(str(tmp), size, fps=fps,
                                             codec='libx264', quality=_CRF_QUALITY,
                                             macro_block_size=16,
                                             output_params=['-f', 'mp4', '-x264-params',
                                                            'mbtree=0'])
        writer.send(None)
        bar = tqdm(total=count, unit='frame', desc=f'rendering {path.name}',
                   file=sys.stderr, disable=not (progress and sys.stderr.isatty()),
                   mininterval=0.5)
        try:
            for k in range(count):
                writer.send(np.ascontiguousarray(draw(k)))
                bar.update()
        finally:
            bar.close()
            writer.close()

    return write_atomic(path, encode)


def follow_shifts(base_positions: Sequence[np.ndarray],
                  slack: float = _FOLLOW_SLACK) -> np.ndarray:
    """
    Camera shifts (F, 3) [m] that follow the base horizontally once it leaves its start.

    Along x and y the camera stays put while the base is within `slack` [m] of its first
    position, and then keeps it at `slack`: a sway of millimetres moves against a floor at
    rest (a camera that followed it would move the floor instead), a fall stays in view.
    """
    base = np.asarray(base_positions, dtype=float)
    away = base - base[0]
    shifts = np.sign(away) * np.maximum(np.abs(away) - slack, 0.0)
    shifts[:, 2] = 0.0          # the ground stays where it is in the picture
    return shifts


def still_pose(description: RobotDescription) -> np.ndarray:
    """Joints (n,) [rad] of the still: both legs half-way through the sweep (mid-range)."""
    middle = 0.5 * (description.lower_limits + description.upper_limits)
    return np.tile(middle, len(description.joint_names) // len(middle))


def write_still(path: Path, config: BipedConfig, q: np.ndarray | None = None) -> Path:
    """Write a PNG of the robot at `q` (default :func:`still_pose`), framed, at STILL_SIZE."""
    q = still_pose(config.robot) if q is None else np.asarray(q, dtype=float)
    with MotionRenderer(config, STILL_SIZE, pose_view(config.robot, q)) as renderer:
        image = renderer.caption(renderer.render(q))
    return write_atomic(path, lambda tmp: Image.fromarray(image).save(tmp, format='PNG'))


def write_motion_media(out: Path, frames: MotionFrames, config: BipedConfig, *,
                       progress: bool = False,
                       log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """
    Write VIDEO_FILE and STILL_FILE into `out`; return the report's section about them.

    Without an OpenGL context nothing is written and the section says why in
    ``unavailable`` (also logged in one line).
    """
    out = Path(out)
    try:
        with MotionRenderer(config, VIDEO_SIZE) as renderer:
            if log is not None:
                log(f'rendering {VIDEO_FILE} ({len(frames)} frames) and {STILL_FILE} '
                    f'offscreen (MUJOCO_GL={gl_backend()})')
            write_motion_video(out / VIDEO_FILE, frames, renderer, progress=progress)
        write_still(out / STILL_FILE, config)
    except RenderUnavailable as err:
        if log is not None:
            log(f'no video or still: {err}')
        return {'unavailable': str(err)}
    return {'video': VIDEO_FILE, 'still': STILL_FILE, 'fps': frames.fps,
            'frames': len(frames), 'video_size_px': list(VIDEO_SIZE),
            'still_size_px': list(STILL_SIZE),
            'sim_time_s': {'start': float(frames.t[0]), 'end': float(frames.t[-1])}}

"""
The robot rendered offscreen by MuJoCo: the replay video of a recorded run and a still.

:class:`MotionRenderer` draws the generated MJCF (:func:`biped_sim.mjcf.load_model`, the one
robot description) at given joint positions offscreen with MuJoCo's own renderer
(``mjr_render`` into an offscreen buffer, as ``mujoco.Renderer`` does) from a fixed camera that
frames the legs' whole workspace, so that every frame of every run is drawn at one scale.
:func:`write_motion_video` replays :class:`~biped_control.report.motion_frames.MotionFrames`
(the recorded `joint_states` sampled at the video's frame rate by stamp) into an MP4 with the
sim time and the plan's phase written in the top-left corner; :func:`write_still` draws one
pose. :func:`write_motion_media` writes both for a report and says in one line when there is
no OpenGL context to render with. A floating-base model is drawn from MuJoCo's whole ``qpos``
(base pose and joints, :meth:`MotionRenderer.render_qpos`) from :func:`floating_view`, a
camera above the ground that follows the base horizontally; :func:`write_video` encodes any
sequence of frames.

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
from typing import Any, Callable, Sequence

import mujoco
import numpy as np
from PIL import Image, ImageDraw, ImageFont
from tqdm import tqdm

from biped_control.config import BipedConfig, RobotDescription
from biped_control.report.files import write_atomic
from biped_control.report.motion_frames import (
    CameraView, MotionFrames, pose_view, workspace_view)
from biped_sim.mjcf import build_mjcf, load_model

VIDEO_FILE = 'motion.mp4'
STILL_FILE = 'robot.png'
#: (width, height) [px] of the video; multiples of 16, as H.264 in yuv420p wants.
VIDEO_SIZE = (640, 480)
STILL_SIZE = (960, 720)
_TORSO_ALPHA = 0.3               # opacity of the torso box in the pictures
_BACKDROP_TOP = (1.0, 1.0, 1.0)      # rgb 0..1 of the backdrop's gradient
_BACKDROP_BOTTOM = (0.82, 0.85, 0.9)
_TEXT_RGB = (20, 20, 20)
_TEXT_SIZE = 0.045               # text height / image height
_CRF_QUALITY = 8                 # imageio's 0..10 quality of the H.264 stream
#: MUJOCO_GL value -> the MuJoCo module whose GLContext makes an offscreen context.
_GL_BACKENDS = {'egl': 'mujoco.egl', 'osmesa': 'mujoco.osmesa', 'glfw': 'mujoco.glfw'}
_DEFAULT_GL = 'egl'
#: Camera distance of the floating robot's view / that of the view framing its start pose:
#: room for the torso to lean and move before it leaves the picture.
_FLOATING_ROOM = 1.5
_FLOATING_ELEVATION = -20.0      # deg: from above, the ground under the soles in view


class RenderUnavailable(RuntimeError):
    """No OpenGL context can be made for offscreen rendering; the message says why."""


def gl_backend() -> str:
    """Return the OpenGL backend to render with: ``MUJOCO_GL``, else ``egl``."""
    return os.environ.get('MUJOCO_GL', '').strip().lower() or _DEFAULT_GL


def _gl_context(width: int, height: int) -> Any:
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
    Compile the plant's MJCF (:func:`biped_sim.mjcf.build_mjcf`) with a light backdrop.

    Only a skybox texture is added (MuJoCo clears to black without one, and a see-through
    torso would show black); bodies, joints and geoms are those of
    :func:`biped_sim.mjcf.load_model`, checked name for name.
    """
    settings = {'timestep': config.plant.timestep,
                'hard_stop_margin_deg': config.plant.hard_stop_margin_deg}
    spec = mujoco.MjSpec.from_string(build_mjcf(config.robot, **settings))
    spec.add_texture(name='backdrop', type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=_BACKDROP_TOP,
                     rgb2=_BACKDROP_BOTTOM, width=64, height=64)
    model = spec.compile()
    plant = load_model(config.robot, **settings)
    for kind, count in (('joint', 'njnt'), ('body', 'nbody'), ('geom', 'ngeom')):
        names = [[getattr(m, kind)(k).name for k in range(getattr(m, count))]
                 for m in (model, plant)]
        if names[0] != names[1]:
            raise RuntimeError(f'the rendered model\'s {kind}s differ from the plant\'s')
    return model


class MotionRenderer:
    """
    Draws the robot at joint positions q (n,) [rad] into RGB images (height, width, 3) uint8.

    One offscreen GL context per renderer; :meth:`close` (or ``with``) frees it. Raises
    RenderUnavailable when no context can be made (no EGL, an unusable ``MUJOCO_GL``).
    """

    def __init__(self, config: BipedConfig, size: tuple[int, int] = VIDEO_SIZE,
                 view: CameraView | None = None) -> None:
        """Load the MJCF of `config` and open a renderer of `size` (width, height) [px]."""
        view = view or workspace_view(config.robot)
        self.model = scene_model(config)
        width, height = size
        self.model.vis.global_.offwidth = max(width, self.model.vis.global_.offwidth)
        self.model.vis.global_.offheight = max(height, self.model.vis.global_.offheight)
        self.model.vis.global_.fovy = view.fovy
        # A soft headlight plus the model's top light: the legs read in 3-D from any side.
        self.model.vis.headlight.ambient[:] = 0.35
        self.model.vis.headlight.diffuse[:] = 0.55
        # The torso box would hide the hips and the upper links inside it: drawn see-through.
        self.model.geom_rgba[self.model.geom('torso_geom').id, 3] = _TORSO_ALPHA
        self.data = mujoco.MjData(self.model)
        # qpos addresses of the joints in joint order (a floating base puts its own first).
        self._joints = [self.model.joint(name).qposadr[0] for name in config.robot.joint_names]
        self.size = (width, height)
        self._gl = _gl_context(width, height)
        self._context = mujoco.MjrContext(self.model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self._scene = mujoco.MjvScene(self.model, maxgeom=1000)
        self._option = mujoco.MjvOption()
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._pixels = np.empty((height, width, 3), dtype=np.uint8)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.lookat[:] = view.lookat
        self.camera.distance = view.distance
        self.camera.azimuth = view.azimuth
        self.camera.elevation = view.elevation
        self._lookat = np.array(view.lookat, dtype=float)
        self._font = ImageFont.load_default(size=max(10, round(_TEXT_SIZE * height)))

    def render(self, q: np.ndarray) -> np.ndarray:
        """Return the image of the robot at `q` (n,) [rad] on the backdrop."""
        self.data.qpos[self._joints] = q
        return self._draw()

    def render_qpos(self, qpos: np.ndarray, shift: np.ndarray | None = None) -> np.ndarray:
        """
        Return the image of the model at MuJoCo positions `qpos` (nq,) (a free joint's too).

        The camera looks at its view's point moved by `shift` (3,) [m] for this image only
        (a camera that follows the robot).
        """
        self.data.qpos[:] = qpos
        if shift is not None:
            self.camera.lookat[:] = self._lookat + shift
        try:
            return self._draw()
        finally:
            self.camera.lookat[:] = self._lookat

    def _draw(self) -> np.ndarray:
        """Render the model at ``data.qpos`` at rest and read the image back."""
        self.data.qvel[:] = 0.0
        mujoco.mj_forward(self.model, self.data)
        self._gl.make_current()
        mujoco.mjv_updateScene(self.model, self.data, self._option, None, self.camera,
                               mujoco.mjtCatBit.mjCAT_ALL, self._scene)
        mujoco.mjr_render(self._rect, self._scene, self._context)
        mujoco.mjr_readPixels(self._pixels, None, self._rect, self._context)
        return np.flipud(self._pixels).copy()   # OpenGL's rows run bottom-up

    def caption(self, image: np.ndarray, text: str) -> np.ndarray:
        """Return `image` with `text` written in its top-left corner."""
        picture = Image.fromarray(image)
        margin = round(0.02 * self.size[1])
        ImageDraw.Draw(picture).text((margin, margin), text, fill=_TEXT_RGB, font=self._font)
        return np.asarray(picture)

    def frame(self, frames: MotionFrames, k: int) -> np.ndarray:
        """Frame `k` of the replay: the state it shows, its sim time and phase written on it."""
        return self.caption(self.render(frames.q[k]),
                            f't = {frames.t[k]:6.3f} s   {frames.phase[k]}')

    def close(self) -> None:
        """Free the rendering context and the GL context."""
        self._gl.make_current()
        self._context.free()
        self._gl.free()

    def __enter__(self) -> MotionRenderer:
        """Use as a context manager: the GL context is freed on exit."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Free the GL context."""
        self.close()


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
        writer = imageio_ffmpeg.write_frames(str(tmp), size, fps=fps,
                                             codec='libx264', quality=_CRF_QUALITY,
                                             macro_block_size=16, output_params=['-f', 'mp4'])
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


def floating_view(description: RobotDescription, qpos: np.ndarray) -> CameraView:
    """
    Return a camera (world axes) on the floating robot at MuJoCo positions `qpos` and the ground.

    It frames the robot's pose as :func:`pose_view` does, from farther away (room for the
    torso to move) and from above, so that the ground around the soles is in view.
    """
    qpos = np.asarray(qpos, dtype=float)
    pose = pose_view(description, qpos[7:])      # torso frame: moved to the base's place
    return CameraView(lookat=pose.lookat + qpos[:3], distance=_FLOATING_ROOM * pose.distance,
                      azimuth=pose.azimuth, elevation=_FLOATING_ELEVATION, fovy=pose.fovy)


def follow_shifts(base_positions: Sequence[np.ndarray]) -> np.ndarray:
    """Camera shifts (F, 3) [m] that follow the base horizontally from its first position."""
    base = np.asarray(base_positions, dtype=float)
    shifts = base - base[0]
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
        image = renderer.render(q)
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

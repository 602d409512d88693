"""
``motion.html``: a recorded run replayed in 3-D in a browser, one self-contained file.

The page embeds MeshCat's viewer bundle (the `meshcat` wheel's ``viewer/dist/main.min.js``:
three.js, orbit controls and MeshCat's scene tree; the viewer Pinocchio's ``MeshcatVisualizer``
uses) and the run as JSON, so it works offline and from ``file://``. The robot is drawn from
the one description: each link a cylinder of ``link_radius`` along its segment, a dark
cylinder on each joint axis, a sphere on each toe, the torso box see-through (the hips sit
inside it). Every frame places the ten link bodies (:func:`~.motion_frames.body_poses`, the
MJCF's bodies) in the torso frame as position + quaternion.

Controls: play / pause, a slider that scrubs through the frames, the sim time and the plan's
phase (``sweep``, ``hold``, ...) beside it; the view turns with the mouse. The run plays at
its real pace on load and loops. A page opened as ``motion.html#t=2.5`` starts paused at that
sim time. Pure Python: no rclpy, no MuJoCo; the viewer bundle is read from the installed
`meshcat` package without importing it (its Python side needs ZeroMQ and a server).
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from biped_control.config import RobotDescription
from biped_control.report.errors import ReportError
from biped_control.report.files import write_text_atomic
from biped_control.report.motion_frames import (
    CameraView, MotionFrames, body_names, body_poses, workspace_view)
from biped_control.structure import biped_structure, torso_half_size

HTML_FILE = 'motion.html'
#: The viewer bundle inside the `meshcat` package.
_BUNDLE = Path('viewer', 'dist', 'main.min.js')
#: Colours (rgb 0..1) of the legs, joints and torso: those of the MJCF's visual geoms.
LEG_RGB = {'right': (0.85, 0.33, 0.10), 'left': (0.00, 0.45, 0.74)}
_JOINT_RGB = (0.2, 0.2, 0.2)
_TORSO_RGB = (0.6, 0.6, 0.6)
_TORSO_OPACITY = 0.3
_JOINT_MARK_SCALE = 1.6          # joint cylinder radius / link radius (as the MJCF)
_TOE_SCALE = 1.5                 # toe sphere radius / link radius (as the MJCF)
_DECIMALS = 6                    # of the positions [m] and quaternions in the page (1 um)


class ViewerUnavailable(ReportError):
    """The MeshCat viewer bundle is not installed; the message says how to get it."""


def viewer_bundle() -> str:
    """Return the text of MeshCat's viewer bundle from the installed `meshcat` package."""
    spec = importlib.util.find_spec('meshcat')
    if spec is None or not spec.submodule_search_locations:
        raise ViewerUnavailable('no motion.html: the meshcat package is not installed '
                                '(pip install -r requirements.txt)')
    path = Path(next(iter(spec.submodule_search_locations)), _BUNDLE)
    try:
        return path.read_text(encoding='utf-8')
    except OSError as err:
        raise ViewerUnavailable(f'no motion.html: cannot read the viewer bundle {path} '
                                f'({err.strerror})') from err


def scene_description(description: RobotDescription) -> dict[str, Any]:
    """Return the robot's shapes for the page: per link body its segment, axis, toe; sizes."""
    radius = description.link_radius
    links = []
    for leg in biped_structure(description):
        for k, link in enumerate(leg.links):
            toe = leg.toe_placement[:3, 3] if k == len(leg.links) - 1 else None
            links.append({'name': link.body_name, 'leg': leg.leg,
                          'segment': link.segment.tolist(), 'axis': link.axis.tolist(),
                          'toe': None if toe is None else toe.tolist()})
    return {'links': links, 'link_radius': radius,
            'joint_radius': _JOINT_MARK_SCALE * radius, 'toe_radius': _TOE_SCALE * radius,
            'torso_half_size': torso_half_size(description).tolist(),
            'colours': {**{leg: list(rgb) for leg, rgb in LEG_RGB.items()},
                        'joint': list(_JOINT_RGB), 'torso': list(_TORSO_RGB)},
            'torso_opacity': _TORSO_OPACITY}


def _camera(view: CameraView) -> dict[str, Any]:
    return {'lookat': view.lookat.tolist(), 'position': view.position.tolist(),
            'fovy': view.fovy}


def motion_payload(description: RobotDescription, frames: MotionFrames,
                   view: CameraView | None = None) -> dict[str, Any]:
    """
    Return the page's data: the scene, the camera, per frame its time, phase, link poses.

    ``poses[k]`` lists, for each body of :func:`~.motion_frames.body_names` in order, its
    position [m] and quaternion [x, y, z, w] in the torso frame (7 numbers per body).
    """
    poses = body_poses(description, frames.q)
    # scipy's quaternions are scalar-last [x, y, z, w], three.js's order.
    quat = Rotation.from_matrix(poses[..., :3, :3].reshape(-1, 3, 3)).as_quat()
    flat = np.concatenate([poses[..., :3, 3], quat.reshape(poses.shape[:-2] + (4,))], axis=-1)
    phases = sorted(set(frames.phase))
    return {'bodies': list(body_names(description)),
            'scene': scene_description(description),
            'camera': _camera(view or workspace_view(description)),
            'fps': frames.fps, 't': np.round(frames.t, 6).tolist(),
            'phases': phases, 'phase': [phases.index(p) for p in frames.phase],
            'poses': np.round(flat.reshape(len(frames), -1), _DECIMALS).tolist()}


def render_html(payload: dict[str, Any], bundle: str) -> str:
    """Return the page: the viewer bundle, the payload as JSON and the player, as one HTML."""
    data = json.dumps(payload, separators=(',', ':'), allow_nan=False)
    # Inside <script> only "</" could end the element early; JSON and the bundle allow "<\/".
    data, bundle = data.replace('</', '<\\/'), bundle.replace('</script', '<\\/script')
    return (_PAGE.replace('@BUNDLE@', bundle, 1).replace('@DATA@', data, 1)
            .replace('@PLAYER@', _PLAYER, 1))


def write_motion_html(path: Path, description: RobotDescription, frames: MotionFrames,
                      view: CameraView | None = None) -> dict[str, Any]:
    """Write the page of `frames` to `path` (atomically); return the report's section."""
    text = render_html(motion_payload(description, frames, view), viewer_bundle())
    write_text_atomic(Path(path), text)
    return {'file': Path(path).name, 'frames': len(frames), 'fps': frames.fps,
            'bytes': len(text.encode('utf-8')),
            'viewer': 'MeshCat (three.js), embedded from the meshcat package'}


_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>biped_control: the recorded run</title>
<style>
  html, body { margin: 0; height: 100%; overflow: hidden; font-family: sans-serif; }
  #meshcat-pane { width: 100vw; height: 100vh; }
  #player { position: absolute; left: 0; right: 0; bottom: 0; display: flex; gap: 12px;
            align-items: center; padding: 8px 14px; background: rgba(255, 255, 255, 0.85); }
  #scrub { flex: 1; }
  #time { font-family: monospace; min-width: 17em; }
  #play { min-width: 5em; }
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="player">
  <button id="play" type="button">Pause</button>
  <input id="scrub" type="range" min="0" value="0" step="1" aria-label="frame">
  <span id="time"></span>
</div>
<script>@BUNDLE@</script>
<script id="motion-data" type="application/json">@DATA@</script>
<script>@PLAYER@</script>
</body>
</html>
"""

_PLAYER = r"""
'use strict';
const data = JSON.parse(document.getElementById('motion-data').textContent);
const THREE = MeshCat.THREE;
const viewer = new MeshCat.Viewer(document.getElementById('meshcat-pane'));
viewer.set_property(['Grid'], 'visible', false);
viewer.set_property(['Axes'], 'visible', false);
viewer.set_property(['Background'], 'top_color', [1.0, 1.0, 1.0]);
viewer.set_property(['Background'], 'bottom_color', [0.82, 0.85, 0.9]);

const scene = data.scene;
function colour(rgb) { return new THREE.Color(rgb[0], rgb[1], rgb[2]); }
function material(rgb, opacity) {
  const m = new THREE.MeshPhongMaterial({color: colour(rgb), shininess: 40});
  if (opacity < 1) { m.transparent = true; m.opacity = opacity; m.depthWrite = false; }
  return m;
}
// A cylinder (three.js: along y, centred) from point a to point b.
function cylinder(a, b, radius, mat) {
  const from = new THREE.Vector3(...a), to = new THREE.Vector3(...b);
  const along = to.clone().sub(from), length = along.length();
  const mesh = new THREE.Mesh(new THREE.CylinderGeometry(radius, radius, length, 24), mat);
  mesh.position.copy(from.clone().add(to).multiplyScalar(0.5));
  mesh.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), along.normalize());
  return mesh;
}
function sphere(centre, radius, mat) {
  const mesh = new THREE.Mesh(new THREE.SphereGeometry(radius, 24, 16), mat);
  mesh.position.set(...centre);
  return mesh;
}

const torso = new THREE.Mesh(new THREE.BoxGeometry(...scene.torso_half_size.map(h => 2 * h)),
                             material(scene.colours.torso, scene.torso_opacity));
torso.renderOrder = 1;
viewer.set_object(['biped', 'torso'], torso);
const jointMat = material(scene.colours.joint, 1);
const paths = scene.links.map(link => {
  const group = new THREE.Group(), legMat = material(scene.colours[link.leg], 1);
  const half = link.axis.map(v => v * scene.joint_radius);
  group.add(cylinder(half.map(v => -v), half, scene.joint_radius, jointMat));
  group.add(cylinder([0, 0, 0], link.segment, scene.link_radius, legMat));
  group.add(sphere([0, 0, 0], scene.link_radius, legMat));
  if (link.toe) { group.add(sphere(link.toe, scene.toe_radius, legMat)); }
  const path = ['biped', link.name];
  viewer.set_object(path, group);
  return path;
});

// The camera of the video: MeshCat orbits its camera about the origin of /Cameras/default,
// whose child "rotated" is y-up; world (x, y, z) is (x, z, -y) there.
const cam = data.camera;
viewer.set_transform(['Cameras', 'default'],
                     new THREE.Matrix4().makeTranslation(...cam.lookat).toArray());
const offset = cam.position.map((v, i) => v - cam.lookat[i]);
viewer.camera.position.set(offset[0], offset[2], -offset[1]);
viewer.camera.fov = cam.fovy;
viewer.camera.updateProjectionMatrix();

const count = data.t.length, bodies = data.bodies.length;
const scrub = document.getElementById('scrub'), button = document.getElementById('play');
const label = document.getElementById('time');
scrub.max = count - 1;
const matrix = new THREE.Matrix4(), unit = new THREE.Vector3(1, 1, 1);
function show(k) {
  const row = data.poses[k];
  for (let b = 0; b < bodies; b++) {
    const p = row.slice(7 * b, 7 * b + 3), q = row.slice(7 * b + 3, 7 * b + 7);
    matrix.compose(new THREE.Vector3(...p), new THREE.Quaternion(...q), unit);
    viewer.set_transform(paths[b], matrix.toArray());
  }
  viewer.set_dirty();
  scrub.value = k;
  label.textContent = 't = ' + data.t[k].toFixed(3) + ' s   ' + data.phases[data.phase[k]];
  document.body.dataset.frame = k;
}

const span = data.t[count - 1] - data.t[0];
let playing = true, elapsed = 0, last = null;
function frameAt(seconds) {
  return Math.min(count - 1, Math.max(0, Math.floor(seconds * data.fps + 1e-6)));
}
function setPlaying(on) {
  playing = on;
  button.textContent = on ? 'Pause' : 'Play';
  last = null;
}
button.addEventListener('click', () => setPlaying(!playing));
scrub.addEventListener('input', () => {
  setPlaying(false);
  elapsed = scrub.valueAsNumber / data.fps;
  show(scrub.valueAsNumber);
});
// The clock runs on a timer, not on requestAnimationFrame: the pose follows the run's time
// even where frames are not drawn (a headless browser's virtual time drives timers only);
// MeshCat's own animation loop draws whenever a pose changed.
function tick() {
  const now = performance.now();
  if (playing) {
    if (last !== null) {
      elapsed += (now - last) / 1000;
      // Loop, with a one-frame pause on the last frame.
      if (elapsed > span + 1 / data.fps) { elapsed = 0; }
    }
    last = now;
    const k = frameAt(elapsed);
    if (String(k) !== document.body.dataset.frame) { show(k); }
  }
}
const start = /[#&]t=([0-9.eE+-]+)/.exec(location.hash);
if (start) {
  elapsed = Math.max(0, parseFloat(start[1]) - data.t[0]);
  setPlaying(false);
}
show(frameAt(elapsed));
setInterval(tick, 1000 / data.fps);
"""

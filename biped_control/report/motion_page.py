"""
The page and the player of ``motion.html`` (:mod:`.motion_html` fills in the data).

PAGE is the HTML with three placeholders, ``@BUNDLE@`` (MeshCat's viewer bundle), ``@DATA@``
(the run as JSON) and ``@PLAYER@`` (PLAYER, the script below); nothing is fetched.

The player draws the robot over its floor with a legend (the legs' colours, the floor's
squares) and, where the data has plots, a panel of plots under it, the plan's phases shaded, a
cursor at the frame shown and the values there in the legends: for a fixed base the joint
positions of the chosen joint's leg (actual solid, desired dashed) [deg] and the torque terms
of the chosen joint [N m]; for a floating base the data's own panels. A floating base's data
(``world``) also places the torso per frame, adds the feet and draws the balance's marks: the
CoM with its foot on the floor, the ZMP, the support polygon, the contact forces (over the
robot, as arrows from the centres of pressure) and the push, labelled, while it acts. Controls:
play / pause, one frame back and forward, the playback speed, a slider over the frames with the
phases marked on it, the sim time and the phase, the joint plotted (fixed base; also chosen by
clicking a link; hovering one names its joint). Keys: space plays or pauses, the arrows step a
frame, Home and End go to the first and last frame. The run plays at its real pace on load and
loops; ``motion.html#t=2.5`` opens paused at that sim time, ``#speed=0.25`` at a quarter of the
pace (both: ``#t=2.5&speed=0.25``).
The body's ``data-frame`` attribute is the frame shown, ``data-joint`` the joint plotted.
"""

PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>biped_control: the recorded run</title>
<style>
  html, body { margin: 0; height: 100%; overflow: hidden; font-family: sans-serif; }
  body { display: flex; flex-direction: column; }
  #view { position: relative; flex: 1 1 auto; min-height: 0; }
  #meshcat-pane { position: absolute; left: 0; top: 0; right: 0; bottom: 0; }
  #legend { position: absolute; left: 8px; top: 8px; padding: 4px 8px; font-size: 13px;
            background: rgba(255, 255, 255, 0.92); border: 1px solid #bbb; }
  #legend .entry { display: inline-block; margin-right: 12px; }
  #legend .swatch { display: inline-block; width: 12px; height: 12px; margin: 0 5px -1px 0;
                    border: 1px solid #444; }
  #legend .hint { color: #666; font-size: 11px; margin-top: 2px; }
  #push-label { position: absolute; display: none; pointer-events: none; font-weight: bold;
                font-size: 14px; color: #cc008c; text-shadow: 0 0 3px #fff, 0 0 3px #fff; }
  #tip { position: absolute; display: none; pointer-events: none; padding: 3px 7px;
         font-size: 12px; color: #fff; background: rgba(30, 30, 30, 0.88);
         border-radius: 3px; white-space: nowrap; }
  #plots { flex: 0 0 34%; display: flex; min-height: 120px; border-top: 1px solid #ccc;
           background: #fff; }
  #plots canvas { flex: 1 1 50%; min-width: 0; height: 100%; cursor: crosshair; }
  #player { flex: 0 0 auto; display: flex; gap: 8px; align-items: center; padding: 6px 10px;
            background: #f3f3f3; border-top: 1px solid #ccc; font-size: 13px; }
  #track { flex: 1; position: relative; height: 30px; min-width: 80px; }
  #phasebar { position: absolute; left: 0; top: 0; width: 100%; height: 100%; }
  #scrub { position: absolute; left: 0; top: 0; width: 100%; height: 100%; margin: 0;
           background: transparent; -webkit-appearance: none; appearance: none; }
  #scrub::-webkit-slider-runnable-track { height: 30px; background: transparent; }
  #scrub::-webkit-slider-thumb { -webkit-appearance: none; width: 12px; height: 30px;
                                 background: rgba(20, 20, 20, 0.75); border-radius: 2px; }
  #scrub::-moz-range-track { background: transparent; }
  #scrub::-moz-range-thumb { width: 12px; height: 28px; background: rgba(20, 20, 20, 0.75);
                             border: 0; border-radius: 2px; }
  #time { font-family: monospace; min-width: 15em; }
  body.live #play, body.live #back, body.live #forward, body.live #speed, body.live #track,
  body.live #joint { display: none; }
  #play { min-width: 4.5em; }
  button, select { font-size: 13px; }
</style>
</head>
<body>
<div id="view">
  <div id="meshcat-pane"></div>
  <div id="legend"></div>
  <div id="push-label"></div>
  <div id="tip"></div>
</div>
<div id="plots"></div>
<div id="player">
  <button id="play" type="button" title="play / pause (space)">Pause</button>
  <button id="back" type="button" title="one frame back (left arrow)">&#9664;</button>
  <button id="forward" type="button" title="one frame forward (right arrow)">&#9654;</button>
  <select id="speed" title="playback speed">
    <option value="0.1">0.1&times;</option><option value="0.25">0.25&times;</option>
    <option value="0.5">0.5&times;</option><option value="1" selected>1&times;</option>
    <option value="2">2&times;</option><option value="4">4&times;</option>
  </select>
  <div id="track">
    <canvas id="phasebar"></canvas>
    <input id="scrub" type="range" min="0" value="0" step="1" aria-label="frame">
  </div>
  <span id="time"></span>
  <select id="joint" title="the joint plotted (or click a link)"></select>
</div>
<script>@BUNDLE@</script>
<script id="motion-data" type="application/json">@DATA@</script>
<script>@PLAYER@</script>
</body>
</html>
"""

PLAYER = r"""
'use strict';
const data = JSON.parse(document.getElementById('motion-data').textContent);
const THREE = MeshCat.THREE;
const pane = document.getElementById('meshcat-pane');
const viewer = new MeshCat.Viewer(pane);
// MeshCat sizes its canvas to the window's height; here the pane shares it with the plots.
const paneSize = viewer.set_3d_pane_size.bind(viewer);
viewer.set_3d_pane_size = (w, h) => paneSize(w === undefined ? pane.clientWidth : w,
                                             h === undefined ? pane.clientHeight : h);
// MeshCat's scene-tree controls would cover the view; the page has its own.
viewer.gui.domElement.style.display = 'none';
viewer.set_property(['Grid'], 'visible', false);
viewer.set_property(['Axes'], 'visible', false);
viewer.set_property(['Background'], 'top_color', [1.0, 1.0, 1.0]);
viewer.set_property(['Background'], 'bottom_color', [0.82, 0.85, 0.9]);

const scene = data.scene;
const count = data.t.length, bodies = data.bodies.length;
function colour(rgb) { return new THREE.Color(rgb[0], rgb[1], rgb[2]); }
function css(rgb) { return 'rgb(' + rgb.map(v => Math.round(255 * v)).join(',') + ')'; }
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

// The floor: checker squares of a known side, two per repeat of a 2 x 2 texture.
function checker(light, dark) {
  const canvas = document.createElement('canvas');
  canvas.width = canvas.height = 64;
  const g = canvas.getContext('2d');
  g.fillStyle = css(light); g.fillRect(0, 0, 64, 64);
  g.fillStyle = css(dark); g.fillRect(0, 0, 32, 32); g.fillRect(32, 32, 32, 32);
  const texture = new THREE.CanvasTexture(canvas);
  texture.wrapS = texture.wrapT = THREE.RepeatWrapping;
  texture.anisotropy = viewer.renderer.capabilities.getMaxAnisotropy();
  return texture;
}
const floor = scene.floor, side = 2 * floor.half_size;
const floorTexture = checker(scene.colours.floor[0], scene.colours.floor[1]);
floorTexture.repeat.set(side / (2 * floor.square), side / (2 * floor.square));
const floorMesh = new THREE.Mesh(new THREE.PlaneGeometry(side, side),
                                 new THREE.MeshBasicMaterial({map: floorTexture}));
floorMesh.position.z = floor.z;
viewer.set_object(['floor'], floorMesh);

// The torso see-through, its edges drawn: the hips and folded legs inside stay in view. A
// robot without one (from its URDF) has the sticks from its fixed root to its first joints.
if (scene.torso_half_size) {
  const torsoBox = new THREE.BoxGeometry(...scene.torso_half_size.map(h => 2 * h));
  const torso = new THREE.Mesh(torsoBox, material(scene.colours.torso, scene.torso_opacity));
  torso.renderOrder = 1;
  torso.add(new THREE.LineSegments(new THREE.EdgesGeometry(torsoBox),
    new THREE.LineBasicMaterial({color: colour(scene.colours.edge)})));
  viewer.set_object(['biped', 'torso'], torso);
}
if (scene.base_segments && scene.base_segments.length) {
  const root = new THREE.Group(), rootMat = material(scene.colours[scene.links[0].leg], 1);
  scene.base_segments.forEach(([a, b]) => root.add(cylinder(a, b, scene.link_radius, rootMat)));
  viewer.set_object(['biped', 'root'], root);
}
const jointMat = material(scene.colours.joint, 1);
const pickable = [];
const paths = scene.links.map((link, b) => {
  const group = new THREE.Group(), legMat = material(scene.colours[link.leg], 1);
  const half = link.axis.map(v => v * scene.joint_radius);
  // A body with its link's meshes is drawn by them alone (below).
  if (!link.meshed) {
    group.add(cylinder(half.map(v => -v), half, scene.joint_radius, jointMat));
    [link.segment, ...(link.extra || [])].filter(end => end).forEach(
      end => group.add(cylinder([0, 0, 0], end, scene.link_radius, legMat)));
    group.add(sphere([0, 0, 0], scene.link_radius, legMat));
  }
  if (link.toe) { group.add(sphere(link.toe, scene.toe_radius, legMat)); }
  group.children.forEach(mesh => { mesh.userData.joint = b; pickable.push(mesh); });
  const path = ['biped', link.name];
  viewer.set_object(path, group);
  return path;
});
// A robot's meshes (from its URDF's files): each on the body of the joint that moves it, or
// on the fixed root.
function decoded(text, Kind) {
  const bytes = Uint8Array.from(atob(text), c => c.charCodeAt(0));
  return new Kind(bytes.buffer);
}
(scene.meshes || []).forEach((m, k) => {
  const geometry = new THREE.BufferGeometry();
  const position = new THREE.BufferAttribute(decoded(m.vertices, Float32Array), 3);
  geometry.setAttribute('position', position);
  geometry.setIndex(new THREE.BufferAttribute(decoded(m.faces, Uint32Array), 1));
  geometry.computeVertexNormals();
  const mesh = new THREE.Mesh(geometry, material(scene.colours.mesh, 1));
  mesh.position.set(...m.position);
  mesh.quaternion.set(...m.quaternion);
  if (m.body === null) {
    viewer.set_object(['biped', 'root', 'mesh_' + k], mesh);
  } else {
    mesh.userData.joint = m.body;
    pickable.push(mesh);
    viewer.set_object([...paths[m.body], 'mesh_' + k], mesh);
  }
});

// The camera of the video. MeshCat's camera sits under /Cameras/default/rotated, which is
// y-up: world (x, y, z) is (x, z, -y) there; its orbit controls turn it about their target,
// a point of three.js's own (y-up) world, which is the camera's look-at point.
const cam = data.camera;
const yUp = p => new THREE.Vector3(p[0], p[2], -p[1]);
viewer.camera.position.copy(yUp(cam.position));
viewer.controls.target.copy(yUp(cam.lookat));
viewer.camera.fov = cam.fovy;
viewer.camera.updateProjectionMatrix();
viewer.controls.update();

// --- a floating base: the torso's pose per frame, the feet, the balance's marks ------------
const world = data.world;
const marks = {};
function flatMaterial(rgb, opacity) {
  const m = new THREE.MeshBasicMaterial({color: colour(rgb)});
  if (opacity < 1) { m.transparent = true; m.opacity = opacity; }
  return m;
}
// Drawn over the robot: a force rising from under the ankle would be hidden by the shank.
function onTop(object) {
  object.traverse(o => {
    if (o.material) { o.material.depthTest = false; o.material.transparent = true; }
    o.renderOrder = 10;
  });
  return object;
}
function line(rgb, loop) {
  const geometry = new THREE.BufferGeometry().setFromPoints([new THREE.Vector3()]);
  const material = new THREE.LineBasicMaterial({color: colour(rgb)});
  return loop ? new THREE.LineLoop(geometry, material) : new THREE.Line(geometry, material);
}
if (world && world.feet) {
  world.feet.forEach(foot => {
    const box = new THREE.Mesh(new THREE.BoxGeometry(...foot.half_size.map(h => 2 * h)),
                               material(scene.colours[foot.leg], 1));
    box.position.set(...foot.position);
    box.quaternion.set(...foot.quaternion);
    const path = ['biped', scene.links[foot.link].name, 'foot'];
    viewer.set_object(path, box);
  });
}
if (world && world.com) {
  const c = world.colours, lift = world.above_floor;
  marks.com = sphere([0, 0, 0], world.com_radius, flatMaterial(c.com, 1));
  marks.comLine = line(c.com, false);
  marks.comRing = new THREE.Mesh(new THREE.RingGeometry(0.6 * world.com_radius,
                                                        world.com_radius, 32),
                                 flatMaterial(c.com, 1));
  marks.zmp = new THREE.Mesh(new THREE.CircleGeometry(world.zmp_radius, 32),
                             flatMaterial(c.zmp, 1));
  marks.polygon = line(c.support, true);
  marks.forces = world.forces[0].map(() => onTop(new THREE.ArrowHelper(
    new THREE.Vector3(0, 0, 1), new THREE.Vector3(), 0.01, colour(c.force).getHex(),
    0.008, 0.005)));
  marks.push = onTop(new THREE.ArrowHelper(new THREE.Vector3(1, 0, 0), new THREE.Vector3(),
                                           0.04, colour(c.push).getHex(), 0.012, 0.008));
  [['com', marks.com], ['com_line', marks.comLine], ['com_ring', marks.comRing],
   ['zmp', marks.zmp], ['support', marks.polygon], ['push', marks.push],
   ...marks.forces.map((arrow, i) => ['force_' + i, arrow])].forEach(
    ([name, object]) => viewer.set_object(['marks', name], object));
  marks.comRing.position.z = lift;
  marks.zmp.position.z = 2 * lift;
}
const pushLabel = document.getElementById('push-label');
const along = new THREE.Vector3();
function showMarks(k) {
  const b = world.base[k];
  matrix.compose(new THREE.Vector3(b[0], b[1], b[2]),
                 new THREE.Quaternion(b[3], b[4], b[5], b[6]), unit);
  viewer.set_transform(['biped'], matrix.toArray());
  if (!world.com) { return; }
  const com = world.com[k], lift = world.above_floor;
  marks.com.position.set(...com);
  marks.comLine.geometry.setFromPoints([new THREE.Vector3(...com),
                                        new THREE.Vector3(com[0], com[1], lift)]);
  marks.comRing.position.set(com[0], com[1], lift);
  const zmp = world.zmp[k];
  marks.zmp.visible = zmp !== null;
  if (zmp) { marks.zmp.position.set(zmp[0], zmp[1], 2 * lift); }
  marks.polygon.geometry.setFromPoints(world.support[k].map(
    p => new THREE.Vector3(p[0], p[1], lift)));
  marks.forces.forEach((arrow, i) => {
    const force = world.forces[k][i], centre = world.pressure_centres[k][i];
    along.set(...force);
    const length = along.length() * world.force_scale;
    arrow.visible = centre !== null && length > 1e-4;
    if (arrow.visible) {
      arrow.position.set(centre[0], centre[1], lift);
      arrow.setDirection(along.normalize());
      arrow.setLength(length, Math.min(0.008, 0.4 * length), 0.005);
    }
  });
  const push = world.push[k];
  marks.push.visible = push !== null;
  pushLabel.style.display = 'none';
  if (push) {
    const tail = new THREE.Vector3(...push.tail), tip = new THREE.Vector3(...push.tip);
    marks.push.position.copy(tail);
    marks.push.setDirection(tip.clone().sub(tail).normalize());
    marks.push.setLength(tip.distanceTo(tail), 0.012, 0.008);
    // The label beside the arrow's tail, where the camera sees it.
    viewer.camera.updateMatrixWorld();
    const seen = yUp(push.tail).project(viewer.camera), r = pane.getBoundingClientRect();
    if (seen.z < 1) {
      pushLabel.textContent = push.label;
      pushLabel.style.display = 'block';
      pushLabel.style.left = ((seen.x + 1) / 2 * r.width - pushLabel.offsetWidth - 6) + 'px';
      pushLabel.style.top = ((1 - seen.y) / 2 * r.height - 10) + 'px';
    }
  }
}

// The legend: the legs' colours, the floor's squares, what the mouse does.
const legend = document.getElementById('legend');
function legendRow(rgb, label) {
  const entry = document.createElement('span'), swatch = document.createElement('span');
  entry.className = 'entry';
  swatch.className = 'swatch';
  swatch.style.background = css(rgb);
  entry.append(swatch, label);
  legend.append(entry);
}
scene.legend.forEach(([key, label]) => legendRow(scene.colours[key], label));
legendRow(scene.colours.floor[1], 'floor: ' + Math.round(1000 * floor.square) + ' mm squares');
if (world && world.legend) {
  legend.append(document.createElement('br'));
  world.legend.forEach(([label, name]) => legendRow(world.colours[name], label));
}
const hint = document.createElement('div');
hint.className = 'hint';
hint.textContent = 'drag: turn, wheel: zoom; hover a link: its joint' +
                   (data.plots && !data.plots.panels ? ', click: plot it' : '');
legend.append(hint);

// --- the plan's phases: shaded on the plots, marked on the slider -------------------------
// The tint of a phase: the sweep, a move (of the joints or the CoM), a push acting, a hold.
function tint(name) {
  if (/push \d/.test(name)) { return '#f6d5ec'; }
  if (/sweep/.test(name)) { return '#dde9f7'; }
  if (/move|CoM/.test(name)) { return '#f7e7cf'; }
  return '#ececec';
}
const spans = [];
for (let k = 0; k < count; k++) {
  const name = data.phases[data.phase[k]];
  if (!spans.length || spans[spans.length - 1].name !== name) {
    spans.push({name: name, first: k, last: k});
  } else { spans[spans.length - 1].last = k; }
}
const t0 = data.t[0], t1 = data.t[count - 1];
const span = Math.max(t1 - t0, 1e-9);

function fitCanvas(canvas) {
  const ratio = window.devicePixelRatio || 1;
  const w = Math.max(1, Math.round(canvas.clientWidth * ratio));
  const h = Math.max(1, Math.round(canvas.clientHeight * ratio));
  if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
  const g = canvas.getContext('2d');
  g.setTransform(ratio, 0, 0, ratio, 0, 0);
  return {g: g, w: canvas.clientWidth, h: canvas.clientHeight};
}

const THUMB = 12;        // px, the slider's thumb (the CSS): frames run from THUMB/2 inwards
const phasebar = document.getElementById('phasebar');
function drawPhasebar() {
  const {g, w, h} = fitCanvas(phasebar);
  const x = k => THUMB / 2 + (w - THUMB) * (count > 1 ? k / (count - 1) : 0);
  g.clearRect(0, 0, w, h);
  g.font = '11px sans-serif';
  g.textBaseline = 'middle';
  spans.forEach((s, i) => {
    const a = i ? 0.5 * (x(s.first - 1) + x(s.first)) : 0;
    const b = i < spans.length - 1 ? 0.5 * (x(s.last) + x(s.last + 1)) : w;
    g.fillStyle = tint(s.name);
    g.fillRect(a, 4, b - a, h - 8);
    g.fillStyle = '#333';
    g.textAlign = 'center';
    if (g.measureText(s.name).width + 8 < b - a) { g.fillText(s.name, 0.5 * (a + b), h / 2); }
    if (i) { g.fillStyle = '#555'; g.fillRect(a - 0.5, 0, 1, h); }
  });
}

// --- the plot panel -------------------------------------------------------------------------
const plots = data.plots;
const plotPanel = document.getElementById('plots');
const jointSelect = document.getElementById('joint');
data.joints.forEach((name, j) => jointSelect.add(new Option(name, String(j))));
const LEGEND_WIDTH = 190;   // px, the column of each plot's legend and values
const JOINT_COLOURS = ['#1f77b4', '#ff7f0e', '#2ca02c', '#d62728', '#9467bd'];
const TERM_COLOURS = ['#1f77b4', '#ff7f0e', '#2ca02c', '#222222', '#9467bd'];
const legJoints = leg => data.joints.map((n, j) => j).filter(
  j => scene.links[j].leg === leg);
let chosen = 0;

function niceStep(range, ticks) {
  const raw = range / ticks, power = Math.pow(10, Math.floor(Math.log10(raw)));
  return [1, 2, 5, 10].map(m => m * power).find(s => s >= raw) || raw;
}
function extent(series) {
  let lo = Infinity, hi = -Infinity;
  series.forEach(s => s.values.forEach(v => {
    if (v !== null) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
  }));
  if (!isFinite(lo)) { return [-1, 1]; }
  // At least a range of 1e-6 of the values' size: rounding noise is drawn flat.
  const least = 1e-6 * Math.max(Math.abs(lo), Math.abs(hi)) || 1;
  const pad = Math.max(0.06 * (hi - lo), 0.5 * least - 0.5 * (hi - lo), 0);
  return [lo - pad, hi + pad];
}
function tickFormat(step) {
  const decimals = Math.max(0, -Math.floor(Math.log10(step) + 1e-9));
  return v => (Math.abs(v) < 1e-4 && decimals > 6 ? v.toExponential(0) : v.toFixed(decimals));
}
function format(v) {
  if (v === null || v === undefined) { return 'n/a'; }
  const a = Math.abs(v);
  return a !== 0 && (a < 1e-3 || a >= 1e4) ? v.toExponential(3) : v.toFixed(a < 1 ? 4 : 2);
}

// A plot: its series over the frames, the phases shaded (drawn once per joint and size, kept
// in `canvas.layer`), then per frame a cursor at frame k and the values there in the legend.
function drawLayer(canvas, title, unit, series) {
  const ratio = window.devicePixelRatio || 1;
  const w = canvas.clientWidth, h = canvas.clientHeight;
  const layer = document.createElement('canvas');
  layer.width = Math.max(1, Math.round(w * ratio));
  layer.height = Math.max(1, Math.round(h * ratio));
  const g = layer.getContext('2d');
  g.setTransform(ratio, 0, 0, ratio, 0, 0);
  const left = 58, right = Math.min(LEGEND_WIDTH, 0.45 * w), top = 22, bottom = 24;
  const pw = Math.max(10, w - left - right), ph = Math.max(10, h - top - bottom);
  const [lo, hi] = extent(series);
  const x = i => left + pw * (count > 1 ? (data.t[i] - t0) / span : 0);
  const y = v => top + ph * (hi - v) / (hi - lo);
  spans.forEach(s => {
    g.fillStyle = tint(s.name);
    g.globalAlpha = 0.6;
    g.fillRect(x(s.first), top, Math.max(1, x(s.last) - x(s.first)), ph);
    g.globalAlpha = 1;
  });
  g.strokeStyle = '#999';
  g.lineWidth = 1;
  g.strokeRect(left, top, pw, ph);
  g.font = '11px sans-serif';
  g.fillStyle = '#333';
  g.textAlign = 'right';
  g.textBaseline = 'middle';
  const step = niceStep(hi - lo, 4), tick = tickFormat(step);
  for (let i = Math.ceil(lo / step); i * step <= hi; i++) {
    const v = i * step;
    g.fillText(tick(i === 0 ? 0 : v), left - 4, y(v));
    g.fillStyle = '#e4e4e4'; g.fillRect(left, y(v), pw, 1); g.fillStyle = '#333';
  }
  g.textAlign = 'center';
  g.textBaseline = 'top';
  const tStep = niceStep(span, 6);
  for (let i = Math.ceil(t0 / tStep); i * tStep <= t1 + 1e-9; i++) {
    const t = i * tStep, px = left + pw * (t - t0) / span;
    g.fillText(t.toFixed(tStep < 1 ? 1 : 0), px, top + ph + 4);
  }
  g.textAlign = 'left';
  g.font = 'bold 12px sans-serif';
  g.textBaseline = 'alphabetic';
  g.fillText(title + ' [' + unit + '] against t [s]', left, top - 7);
  g.save();
  g.beginPath(); g.rect(left, top, pw, ph); g.clip();
  series.forEach(s => {
    g.strokeStyle = s.colour;
    g.lineWidth = s.width;
    g.setLineDash(s.dash || []);
    g.beginPath();
    let pen = false;
    s.values.forEach((v, i) => {
      if (v === null) { pen = false; return; }
      if (pen) { g.lineTo(x(i), y(v)); } else { g.moveTo(x(i), y(v)); pen = true; }
    });
    g.stroke();
  });
  g.restore();
  return {image: layer, x: x, left: left, top: top, width: pw, height: ph, series: series};
}

function drawPlot(canvas, key, make, k) {
  const {g, w, h} = fitCanvas(canvas);
  key += ' ' + w + 'x' + h;
  if (!canvas.layer || canvas.layer.key !== key) {
    canvas.layer = make();
    canvas.layer.key = key;
  }
  const p = canvas.layer;
  g.clearRect(0, 0, w, h);
  g.drawImage(p.image, 0, 0, w, h);
  g.fillStyle = '#d00000';           // the cursor: the frame shown
  g.fillRect(p.x(k) - 1, p.top, 2, p.height);
  g.font = '11px sans-serif';        // the legend, with each series' value at the cursor
  g.textBaseline = 'middle';
  const rows = p.series.filter(s => s.label), rowH = 15, xx = p.left + p.width + 8;
  g.fillStyle = '#222';
  g.fillText('at t = ' + data.t[k].toFixed(3) + ' s', xx, p.top + 4);
  rows.forEach((s, r) => {
    const yy = p.top + 8 + rowH * (r + 1);
    g.strokeStyle = s.colour; g.lineWidth = 2; g.setLineDash(s.dash || []);
    g.beginPath(); g.moveTo(xx, yy); g.lineTo(xx + 16, yy); g.stroke(); g.setLineDash([]);
    g.fillStyle = '#222';
    g.textAlign = 'left';
    g.fillText(s.label, xx + 20, yy);
    g.textAlign = 'right';
    g.fillText(format(s.values[k]), w - 4, yy);
  });
  g.textAlign = 'left';
}

// The panels: the data's own (a floating run: fixed series), or the chosen joint's leg and
// torque terms (a fixed run: they follow the joint chosen).
function jointPanels() {
  const leg = scene.links[chosen].leg, series = [];
  legJoints(leg).forEach((j, i) => {
    const bold = j === chosen, name = data.joints[j].replace(leg + '_', '');
    series.push({values: plots.q_desired.map(row => row[j]), colour: '#222', width: 1,
                 dash: [4, 3], label: bold ? name + ' desired' : null});
    series.push({values: plots.q.map(row => row[j]), colour: JOINT_COLOURS[i % 5],
                 width: bold ? 2.6 : 1.4, label: name + (bold ? ' actual' : '')});
  });
  const group = scene.torso_half_size ? leg + ' leg ' : '';    // a URDF robot: all its joints
  return [{key: 'q ' + chosen, title: group + 'joint positions', unit: 'deg',
           series: series},
          {key: 'tau ' + chosen, title: data.joints[chosen] + ' torque terms', unit: 'N·m',
           series: plots.term_names.map((name, i) => ({
             values: plots.terms[name].map(row => row[chosen]), colour: TERM_COLOURS[i % 5],
             width: name === 'total' ? 2.2 : 1.5, label: name}))}];
}
const plotCanvases = [];
function drawPlots(k) {
  if (!plots) { return; }
  const panels = plots.panels || jointPanels();
  while (plotCanvases.length < panels.length) {
    const canvas = document.createElement('canvas');
    canvas.addEventListener('click', ev => {
      const p = canvas.layer;
      if (!p) { return; }
      const r = canvas.getBoundingClientRect();
      const t = t0 + span * (ev.clientX - r.left - p.left) / p.width;
      seek(Math.round((t - t0) * data.fps));
    });
    plotPanel.append(canvas);
    plotCanvases.push(canvas);
  }
  panels.forEach((panel, i) => {
    const canvas = plotCanvases[i];
    canvas.setAttribute('aria-label', panel.title);
    drawPlot(canvas, panel.key || panel.title,
             () => drawLayer(canvas, panel.title, panel.unit, panel.series), k);
  });
}
function choose(j) {
  chosen = j;
  jointSelect.value = String(j);
  document.body.dataset.joint = data.joints[j];
  drawPlots(current);
}
if (!plots) { plotPanel.style.display = 'none'; }
if (!plots || plots.panels) { jointSelect.style.display = 'none'; }

// --- the player -----------------------------------------------------------------------------
const scrub = document.getElementById('scrub'), button = document.getElementById('play');
const label = document.getElementById('time'), speedSelect = document.getElementById('speed');
scrub.max = count - 1;
const matrix = new THREE.Matrix4(), unit = new THREE.Vector3(1, 1, 1);
let current = 0;
function show(k) {
  current = k;
  const row = data.poses[k];
  for (let b = 0; b < bodies; b++) {
    const p = row.slice(7 * b, 7 * b + 3), q = row.slice(7 * b + 3, 7 * b + 7);
    matrix.compose(new THREE.Vector3(...p), new THREE.Quaternion(...q), unit);
    viewer.set_transform(paths[b], matrix.toArray());
  }
  if (world) { showMarks(k); }
  viewer.set_dirty();
  scrub.value = k;
  label.textContent = 't = ' + data.t[k].toFixed(3) + ' s   ' + data.phases[data.phase[k]];
  document.body.dataset.frame = k;
  drawPlots(k);
}

let playing = true, elapsed = 0, last = null, speed = 1;
const MAX_TICK = 50;     // ms: 1.5 frames at 30 fps
function frameAt(seconds) {
  return Math.min(count - 1, Math.max(0, Math.floor(seconds * data.fps + 1e-6)));
}
function setPlaying(on) {
  playing = on;
  button.textContent = on ? 'Pause' : 'Play';
  last = null;
}
function seek(k) {
  setPlaying(false);
  k = Math.min(count - 1, Math.max(0, k));
  elapsed = k / data.fps;
  show(k);
}
button.addEventListener('click', () => setPlaying(!playing));
document.getElementById('back').addEventListener('click', () => seek(current - 1));
document.getElementById('forward').addEventListener('click', () => seek(current + 1));
speedSelect.addEventListener('change', () => { speed = parseFloat(speedSelect.value); });
scrub.addEventListener('input', () => seek(scrub.valueAsNumber));
jointSelect.addEventListener('change', () => choose(parseInt(jointSelect.value, 10)));
document.addEventListener('keydown', ev => {
  if (ev.target.tagName === 'SELECT') { return; }
  const keys = {' ': () => setPlaying(!playing), ArrowLeft: () => seek(current - 1),
                ArrowRight: () => seek(current + 1), Home: () => seek(0),
                End: () => seek(count - 1)};
  if (keys[ev.key]) { ev.preventDefault(); keys[ev.key](); }
});

// Hovering a link names its joint (and its angle); clicking one plots it.
const tip = document.getElementById('tip');
const ray = new THREE.Raycaster(), pointer = new THREE.Vector2();
function pick(ev) {
  const r = viewer.renderer.domElement.getBoundingClientRect();
  pointer.set(2 * (ev.clientX - r.left) / r.width - 1, 1 - 2 * (ev.clientY - r.top) / r.height);
  viewer.camera.updateMatrixWorld();
  ray.setFromCamera(pointer, viewer.camera);
  const hit = ray.intersectObjects(pickable, false)[0];
  return hit ? hit.object.userData.joint : null;
}
pane.addEventListener('mousemove', ev => {
  const j = pick(ev);
  if (j === null) { tip.style.display = 'none'; return; }
  let text = data.joints[j];
  if (plots) { text += ': ' + format(plots.q[current][j]) + '°'; }
  tip.textContent = text;
  const r = pane.getBoundingClientRect();
  tip.style.left = (ev.clientX - r.left + 14) + 'px';
  tip.style.top = (ev.clientY - r.top + 10) + 'px';
  tip.style.display = 'block';
});
pane.addEventListener('mouseleave', () => { tip.style.display = 'none'; });
pane.addEventListener('click', ev => {
  const j = pick(ev);
  if (j !== null && plots && !plots.panels) { choose(j); }
});

window.addEventListener('resize', () => { drawPhasebar(); drawPlots(current); });
// The clock runs on a timer, not on requestAnimationFrame: the pose follows the run's time
// even where frames are not drawn (a headless browser's virtual time drives timers only);
// MeshCat's own animation loop draws whenever a pose changed.
function tick() {
  const now = performance.now();
  if (playing) {
    if (last !== null) {
      // A stall (the first draw compiling its shaders, a busy machine) holds the run for its
      // length instead of jumping over its frames: at most MAX_TICK of the run per tick.
      elapsed += speed * Math.min(now - last, MAX_TICK) / 1000;
      // Loop, with a one-frame pause on the last frame.
      if (elapsed > span + 1 / data.fps) { elapsed = 0; }
    }
    last = now;
    const k = frameAt(elapsed);
    if (k !== current || String(k) !== document.body.dataset.frame) { show(k); }
  }
}
const start = /[#&]t=([0-9.eE+-]+)/.exec(location.hash);
if (start) {
  elapsed = Math.max(0, parseFloat(start[1]) - t0);
  setPlaying(false);
}
const pace = /[#&]speed=([0-9.eE+-]+)/.exec(location.hash);
if (pace && parseFloat(pace[1]) > 0) {
  speed = parseFloat(pace[1]);
  if (![...speedSelect.options].some(o => parseFloat(o.value) === speed)) {
    speedSelect.add(new Option(speed + '×', String(speed)));
  }
  speedSelect.value = [...speedSelect.options].find(o => parseFloat(o.value) === speed).value;
}
// Live: the newest state the view node holds, fetched at the page's rate; a state that came
// and went between two fetches is never drawn (the node drops frames, not the run's steps).
function live() {
  setPlaying(false);
  document.body.classList.add('live');
  let drawn = 0;
  async function poll() {
    try {
      const reply = await fetch('state', {cache: 'no-store'});
      const state = reply.ok ? await reply.json() : {};
      if (state.poses) {
        data.poses[0] = state.poses;
        if (world && state.base) { world.base[0] = state.base; }
        if (world && state.marks) {
          Object.entries(state.marks).forEach(([key, value]) => { world[key][0] = value; });
        }
        drawn += 1;
        show(0);
        label.textContent = 't = ' + state.t.toFixed(3) + ' s   live: ' + drawn + ' drawn';
        document.body.dataset.received = state.received;
        document.body.dataset.drawn = drawn;
        document.body.dataset.stamp = state.t;
      } else { label.textContent = 'live: waiting for joint_states'; }
    } catch (err) { label.textContent = 'live: the view node does not answer'; }
    setTimeout(poll, 1000 / data.live.fps);
  }
  poll();
}
viewer.set_3d_pane_size();
drawPhasebar();
document.body.dataset.joint = data.joints[chosen];
show(frameAt(elapsed));
if (data.live) { live(); } else { setInterval(tick, 1000 / data.fps); }
"""

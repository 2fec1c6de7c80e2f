// fva live page: plays the server's stream of the lab assistant (three.js), sends the viewer's head.
//
// Frames of the room are Z-up metres (the project's convention); three.js is Y-up, so everything of
// the room lives under `room`, an Object3D whose rotation C takes Z-up to Y-up (and, in AR, whose
// pose puts the room's chair where the participant sits). The server sends the skeleton once
// (names, parents, rest offsets and rotations) and then per step the Blender basis rotations of
// every bone and the hips position; the page runs forward kinematics itself and poses the glTF
// bones by their world rotation relative to rest, which needs no knowledge of bone axes.
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { mergeGeometries } from 'three/addons/utils/BufferGeometryUtils.js';

const params = new URLSearchParams(location.search);
const ROLE = params.get('role') === 'operator' ? 'operator' : 'viewer';
const DELAY_MS = 30;               // playout delay: interpolate between the two samples around now - delay
const $ = (id) => document.getElementById(id);
if (ROLE === 'operator') document.body.classList.add('operator-only');

const C = new THREE.Quaternion().setFromAxisAngle(new THREE.Vector3(1, 0, 0), -Math.PI / 2);   // Z-up -> Y-up
const metrics = { fps: 0, framesReceived: 0, commandLatencyMs: [], headRoundTripMs: [], displayedK: -1,
                  rafTimes: [] };
const live = { hello: null, connected: false, xr: null, metrics };
window.fvaLive = live;

// ------------------------------------------------------------------ scene
const renderer = new THREE.WebGLRenderer({ antialias: false, alpha: true });
renderer.setPixelRatio(1);
renderer.setSize(window.innerWidth, window.innerHeight);
renderer.xr.enabled = true;
renderer.xr.setReferenceSpaceType('local-floor');
$('view').appendChild(renderer.domElement);
const glInfo = (() => {
  const gl = renderer.getContext();
  const ext = gl.getExtension('WEBGL_debug_renderer_info');
  return ext ? gl.getParameter(ext.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER);
})();
const LIGHT_SHADING = params.get('shading') === 'light' ||
  (params.get('shading') !== 'full' && /swiftshader|llvmpipe|software/i.test(glInfo));
live.renderer = { gl: glInfo, lightShading: LIGHT_SHADING };
const scene = new THREE.Scene();
const background = new THREE.Color(0x3a3f45);
scene.background = background;
const camera = new THREE.PerspectiveCamera(70, window.innerWidth / window.innerHeight, 0.05, 50);
scene.add(new THREE.HemisphereLight(0xffffff, 0x444444, 2.2));
const sun = new THREE.DirectionalLight(0xffffff, 1.4);
sun.position.set(1, 4, 2);
scene.add(sun);
const room = new THREE.Object3D();
room.quaternion.copy(C);
scene.add(room);
const roomDecor = new THREE.Group();           // walls and furniture: hidden in AR (the real room is there)
roomDecor.visible = params.get('room') !== '0';  // ?room=0: the agent alone in the preview too
room.add(roomDecor);
window.addEventListener('resize', () => {
  camera.aspect = window.innerWidth / window.innerHeight;
  camera.updateProjectionMatrix();
  renderer.setSize(window.innerWidth, window.innerHeight);
});

// The room's faces are flat, so their lighting is one value per face: baked into vertex colours and
// drawn unlit, which saves a lit full-screen pass (a third of the frame rate in SwiftShader).
const ROOM_LIGHT = new THREE.Vector3(1, -2, 4).normalize();       // the sun, in room coordinates
function shade(normal) {
  return Math.min(1, 0.55 + 0.2 * normal.z + 0.35 * Math.max(0, normal.dot(ROOM_LIGHT)));
}

function buildRoom(r) {                // one merged mesh: each draw call costs milliseconds in SwiftShader
  for (const o of roomDecor.children) { o.geometry.dispose(); o.material.dispose(); }   // a reconnect's hello
  roomDecor.clear();
  const parts = [];
  const n = new THREE.Vector3();
  const add = (geo, colour, x, y, z) => {
    geo = geo.toNonIndexed();
    geo.translate(x, y, z);
    const c = new THREE.Color(colour), normals = geo.attributes.normal, cols = [];
    for (let i = 0; i < normals.count; i++) {
      const k = shade(n.fromBufferAttribute(normals, i));
      cols.push(c.r * k, c.g * k, c.b * k);
    }
    geo.setAttribute('color', new THREE.Float32BufferAttribute(cols, 3));
    geo.deleteAttribute('uv');
    parts.push(geo);
  };
  for (const b of r.floor) {
    const w = b.max[0] - b.min[0], d = b.max[1] - b.min[1];
    add(new THREE.PlaneGeometry(w, d), 0x8d8a84, (b.min[0] + b.max[0]) / 2, (b.min[1] + b.max[1]) / 2, 0);
  }
  const colours = { wall: 0xd7d2c8, door_frame: 0x6d4c41, furniture: 0x8d6e63 };
  for (const b of r.obstacles) {
    const w = b.max[0] - b.min[0], d = b.max[1] - b.min[1], h = b.height_m;
    add(new THREE.BoxGeometry(w, d, h), colours[b.kind] || 0x999999, (b.min[0] + b.max[0]) / 2,
        (b.min[1] + b.max[1]) / 2, h / 2);
  }
  roomDecor.add(new THREE.Mesh(mergeGeometries(parts), new THREE.MeshBasicMaterial({ vertexColors: true })));
}

// ------------------------------------------------------------------ the character and its pose
const rig = { loaded: false, joints: [], restW: [], restRoom: [], parentRoom: [], names: [] };
const tmpM = new THREE.Matrix4(), tmpM2 = new THREE.Matrix4(), one = new THREE.Vector3(1, 1, 1);

function q4(a, i) { return new THREE.Quaternion(a[i + 1], a[i + 2], a[i + 3], a[i]); }   // wxyz -> three

async function loadCharacter(skel) {
  const gltf = await new GLTFLoader().loadAsync('/character.glb');
  const model = gltf.scene;
  model.quaternion.copy(C).invert();              // the file is Y-up; inside `room` we want Z-up again
  room.add(model);
  rig.model = model;
  model.traverse((o) => {
    if (!o.isMesh) return;
    o.frustumCulled = false;
    if (LIGHT_SHADING) {   // a software renderer: the file's PBR materials cost a third of the frame rate
      const m = o.material;
      o.material = new THREE.MeshLambertMaterial({ color: m.color, map: m.map || null });
    }
  });
  room.updateMatrixWorld(true);
  const roomInv = new THREE.Matrix4().copy(room.matrixWorld).invert();
  rig.names = skel.names;
  rig.parents = skel.parents;
  rig.offsets = skel.offsets.map((o) => new THREE.Vector3(...o));
  rig.restLocal = skel.rest_rotations.map((q) => q4(q, 0));
  rig.joints = skel.names.map((n) => model.getObjectByName(THREE.PropertyBinding.sanitizeNodeName(n)));
  const missing = skel.names.filter((n, j) => !rig.joints[j]);
  if (missing.length) throw new Error(`bones missing in the glTF: ${missing.join(', ')}`);
  // our rest world rotations (FK with identity pose) and each bone's rest rotation inside `room`
  rig.restW = [];
  skel.names.forEach((n, j) => {
    const p = rig.parents[j];
    rig.restW.push(p < 0 ? rig.restLocal[j].clone() : rig.restW[p].clone().multiply(rig.restLocal[j]));
  });
  rig.restRoom = rig.joints.map((b) => {
    const q = new THREE.Quaternion();
    tmpM.multiplyMatrices(roomInv, b.matrixWorld).decompose(new THREE.Vector3(), q, new THREE.Vector3());
    return q;
  });
  rig.restRoomInv = rig.restRoom.map((q) => q.clone().invert());
  // the root bone's parent (the armature node) never moves inside `room`
  const root = rig.joints[0];
  rig.rootParentInv = new THREE.Matrix4().multiplyMatrices(roomInv, root.parent.matrixWorld).invert();
  rig.roomM = rig.joints.map(() => new THREE.Matrix4());
  rig.eyes = rig.joints.filter((b, j) => /eye/i.test(skel.names[j]) && !/end/i.test(skel.names[j]));
  rig.head = rig.joints[skel.names.findIndex((n) => /head$/i.test(n))];
  rig.headIndex = skel.names.findIndex((n) => /head$/i.test(n));
  rig.loaded = true;
}

const W = [], P = [], restWInv = [];
const basis = new THREE.Quaternion(), inRoom = new THREE.Quaternion();
function applyPose(root, rot) {        // root: [x, y, z], rot: Float64Array J*4 (wxyz, Blender basis)
  const n = rig.names.length;
  if (!W.length) {
    for (let j = 0; j < n; j++) { W.push(new THREE.Quaternion()); P.push(new THREE.Vector3()); restWInv.push(rig.restW[j].clone().invert()); }
  }
  for (let j = 0; j < n; j++) {
    const p = rig.parents[j];
    basis.set(rot[4 * j + 1], rot[4 * j + 2], rot[4 * j + 3], rot[4 * j]);
    if (p < 0) {
      W[j].copy(rig.restLocal[j]).multiply(basis);
      P[j].set(root[0], root[1], root[2]);
    } else {
      W[j].copy(W[p]).multiply(rig.restLocal[j]).multiply(basis);
      P[j].copy(rig.offsets[j]).applyQuaternion(W[p]).add(P[p]);
    }
    // the bone's rotation in `room`: (our world relative to our rest) applied to its rest in `room`
    inRoom.copy(W[j]).multiply(restWInv[j]).multiply(rig.restRoom[j]);
    rig.roomM[j].compose(P[j], inRoom, one);
    const parentInv = p < 0 ? rig.rootParentInv : tmpM2.copy(rig.roomM[p]).invert();
    tmpM.multiplyMatrices(parentInv, rig.roomM[j]);
    tmpM.decompose(rig.joints[j].position, rig.joints[j].quaternion, rig.joints[j].scale);
  }
}

// ------------------------------------------------------------------ the stream: buffer and playout
const frames = [];                    // {k, t, seq, root, rot}
let offsets = [];                     // recent (arrival wall ms - sample ms): the playout clock
let pendingEvents = [];               // events shown when the display reaches their time
let pendingCommand = null;

function onFrame(buf) {
  const a = new Float64Array(buf);
  const f = { k: a[0], t: a[1], seq: a[2], root: [a[3], a[4], a[5]], rot: a.subarray(6) };
  const now = performance.now();
  frames.push(f);
  if (frames.length > 90) frames.shift();
  offsets.push([now, now - f.t * 1000]);
  while (offsets.length && now - offsets[0][0] > 1000) offsets.shift();
  metrics.framesReceived++;
  if (headSent.length) {
    while (headSent.length && headSent[0][0] <= f.seq) {
      metrics.headRoundTripMs.push(now - headSent.shift()[1]);
      if (metrics.headRoundTripMs.length > 600) metrics.headRoundTripMs.shift();
    }
  }
}

function sampleAt(tDisplay) {
  if (!frames.length) return null;
  let b = frames.findIndex((f) => f.t >= tDisplay);
  if (b < 0) return frames[frames.length - 1];
  if (b === 0) return frames[0];
  const f0 = frames[b - 1], f1 = frames[b];
  const u = (tDisplay - f0.t) / Math.max(1e-9, f1.t - f0.t);
  const rot = new Float64Array(f0.rot.length);
  const qa = new THREE.Quaternion(), qb = new THREE.Quaternion();
  for (let i = 0; i < rot.length; i += 4) {
    qa.set(f0.rot[i + 1], f0.rot[i + 2], f0.rot[i + 3], f0.rot[i]);
    qb.set(f1.rot[i + 1], f1.rot[i + 2], f1.rot[i + 3], f1.rot[i]);
    qa.slerp(qb, u);
    rot[i] = qa.w; rot[i + 1] = qa.x; rot[i + 2] = qa.y; rot[i + 3] = qa.z;
  }
  const root = f0.root.map((v, i) => v + u * (f1.root[i] - v));
  return { k: u < 1 ? f0.k : f1.k, kNext: f1.k, t: tDisplay, root, rot };
}

function shownTime(tDisplay) {        // the time sampleAt(tDisplay) would show, without posing anything
  if (!frames.length) return null;
  const last = frames[frames.length - 1].t;
  return tDisplay >= last ? last : Math.max(frames[0].t, tDisplay);
}

function displayTime(now) {
  if (!offsets.length) return frames.length ? frames[frames.length - 1].t : 0;
  let base = Infinity;
  for (const o of offsets) base = Math.min(base, o[1]);
  return (now - base - DELAY_MS) / 1000;
}

// ------------------------------------------------------------------ head: preview controls and XR
const head = { x: 0, y: -1.3, z: 1.2, yaw: 0, pitch: 0 };   // room coordinates; yaw 0 looks along +Y
const keys = new Set();
let headSeq = 0;
const headSent = [];                  // [seq, sent at]
function resetHead() {
  const p = live.hello && live.hello.participant;
  if (p) Object.assign(head, { x: p.eye_m[0], y: p.eye_m[1], z: p.eye_m[2], yaw: 0, pitch: 0 });
}
window.addEventListener('keydown', (e) => {
  const k = e.key.toLowerCase();
  keys.add(k);
  if (k === 'r') resetHead();
  if (k === 'h' && !live.xr) roomDecor.visible = !roomDecor.visible;     // the agent alone
});
live.showRoom = (on) => { roomDecor.visible = !!on; };

window.addEventListener('keyup', (e) => keys.delete(e.key.toLowerCase()));
let drag = null;
renderer.domElement.addEventListener('pointerdown', (e) => { drag = [e.clientX, e.clientY]; });
window.addEventListener('pointerup', () => { drag = null; });
window.addEventListener('pointermove', (e) => {
  if (!drag) return;
  head.yaw -= (e.clientX - drag[0]) * 0.004;
  head.pitch = Math.max(-1.4, Math.min(1.4, head.pitch - (e.clientY - drag[1]) * 0.004));
  drag = [e.clientX, e.clientY];
});
const R0 = new THREE.Quaternion().setFromAxisAngle(new THREE.Vector3(1, 0, 0), Math.PI / 2);
function previewCamera(dt) {
  const v = 1.0 * dt, fwd = [-Math.sin(head.yaw), Math.cos(head.yaw)], right = [fwd[1], -fwd[0]];
  const mv = (a, s) => { head.x += a[0] * s; head.y += a[1] * s; };
  if (keys.has('arrowup') || keys.has('w')) mv(fwd, v);
  if (keys.has('arrowdown') || keys.has('s')) mv(fwd, -v);
  if (keys.has('arrowright') || keys.has('d')) mv(right, v);
  if (keys.has('arrowleft') || keys.has('a')) mv(right, -v);
  if (keys.has('q')) head.z -= v;
  if (keys.has('e')) head.z += v;
  const rz = new THREE.Quaternion().setFromAxisAngle(new THREE.Vector3(0, 0, 1), head.yaw);
  const rx = new THREE.Quaternion().setFromAxisAngle(new THREE.Vector3(1, 0, 0), head.pitch);
  camera.position.copy(new THREE.Vector3(head.x, head.y, head.z).applyMatrix4(room.matrixWorld));
  camera.quaternion.copy(room.quaternion).multiply(rz).multiply(R0).multiply(rx);
}
live.setHead = (p, yaw) => {        // tests and scripted trials: the preview head in room coordinates
  head.x = p[0]; head.y = p[1]; head.z = p[2];
  if (yaw !== undefined) head.yaw = yaw;
};

// the viewer's eye in room coordinates, from the XR viewer pose or the preview camera
const viewerWorld = new THREE.Vector3(), viewerQ = new THREE.Quaternion();
function viewerInRoom(frame) {
  if (frame && live.xr) {
    const pose = frame.getViewerPose(renderer.xr.getReferenceSpace());
    if (!pose) return null;
    const t = pose.transform;
    viewerWorld.set(t.position.x, t.position.y, t.position.z);
    viewerQ.set(t.orientation.x, t.orientation.y, t.orientation.z, t.orientation.w);
  } else {
    viewerWorld.copy(camera.position);
    viewerQ.copy(camera.quaternion);
  }
  room.updateWorldMatrix(false, false);           // the room only, not the whole character below it
  const p = room.worldToLocal(viewerWorld.clone());
  return { p, q: room.quaternion.clone().invert().multiply(viewerQ), world: viewerWorld.clone() };
}
live.viewer = () => live.viewerRoom || null;    // as of the last frame drawn (an XRFrame is valid only then)

// one-step calibration: put the room's chair (the participant's seat) under the headset, facing its way
function calibrate(frame) {
  const pose = frame.getViewerPose(renderer.xr.getReferenceSpace());
  const part = live.hello && live.hello.participant;
  if (!pose || !part) return false;
  const t = pose.transform;
  const q = new THREE.Quaternion(t.orientation.x, t.orientation.y, t.orientation.z, t.orientation.w);
  const f = new THREE.Vector3(0, 0, -1).applyQuaternion(q);
  const phi = Math.atan2(-f.x, -f.z);                    // about +Y, taking -Z to the view's heading
  // the participant faces facing_deg (about +Z from -Y); in `room` at identity that maps to three's -Z at 180
  const facing = (part.facing_deg - 180) * Math.PI / 180;
  const yaw = new THREE.Quaternion().setFromAxisAngle(new THREE.Vector3(0, 1, 0), phi - facing);
  room.quaternion.copy(yaw).multiply(C);
  const seat = new THREE.Vector3(part.position[0], part.position[1], 0).applyQuaternion(room.quaternion);
  room.position.set(t.position.x - seat.x, 0, t.position.z - seat.z);
  room.updateMatrixWorld(true);
  live.calibration = { position: room.position.toArray(), yaw_deg: (phi - facing) * 180 / Math.PI };
  return true;
}

// ------------------------------------------------------------------ captions, panel, status
const captionEl = $('caption');
let caption3d = null;
function showCaption(text) {
  captionEl.hidden = !text;
  captionEl.textContent = text || '';
  live.caption = text || null;
  if (caption3d) caption3d.set(text);
}
function makeCaption3d() {              // in a headset the DOM is not seen: a card in front of the agent
  const canvas = document.createElement('canvas');
  canvas.width = 1024; canvas.height = 256;
  const ctx = canvas.getContext('2d');
  const tex = new THREE.CanvasTexture(canvas);
  const mesh = new THREE.Mesh(new THREE.PlaneGeometry(1.2, 0.3), new THREE.MeshBasicMaterial({ map: tex, transparent: true }));
  mesh.visible = false;
  scene.add(mesh);
  return { mesh, set(text) {
    ctx.clearRect(0, 0, 1024, 256);
    mesh.visible = !!text && !!live.xr;
    if (!text) return;
    ctx.fillStyle = 'rgba(0,0,0,0.75)'; ctx.fillRect(0, 0, 1024, 256);
    ctx.fillStyle = '#fff'; ctx.font = '44px sans-serif'; ctx.textAlign = 'center';
    const words = text.split(' '); let line = '', y = 70;
    for (const w of words) {
      if (ctx.measureText(line + w).width > 960) { ctx.fillText(line, 512, y); line = ''; y += 56; }
      line += w + ' ';
    }
    ctx.fillText(line, 512, y);
    tex.needsUpdate = true;
  } };
}
caption3d = makeCaption3d();

let shownStatus = null;
function setStatus(text, cls) {          // the DOM only when it changes: a layout per frame costs frames
  const key = `${text}|${cls || ''}`;
  if (key === shownStatus) return;
  shownStatus = key;
  const s = $('status'); s.textContent = text; s.className = cls || '';
}
let shownClock = null;

function renderPanel() {
  const h = live.hello;
  if (!h) return;
  $('variant').textContent = `${h.scenario} · ${h.variant}: ${h.description}`;
  const said = {};
  for (const e of h.history) if (e.kind === 'said' && e.task) (said[e.task] = said[e.task] || []).push(e.text);
  const other = $('said-other');             // the introduction and the goodbye belong to no task
  other.innerHTML = '';
  for (const e of h.history) {
    if (e.kind !== 'said' || e.task) continue;
    const sp = document.createElement('div'); sp.className = 'said'; sp.textContent = `agent: ${e.text}`; other.appendChild(sp);
  }
  const list = $('tasks');
  list.innerHTML = '';
  for (const t of h.tasks) {
    const li = document.createElement('li');
    li.dataset.task = t.id;
    li.className = (t.issued ? 'issued' : '') + (h.task === t.id ? ' current' : '');
    const id = document.createElement('b');
    id.textContent = t.id;
    li.append(id, ` ${t.description}: “${t.command}”`);     // text nodes: the scenario's words, never markup
    for (const s of said[t.id] || []) {
      const sp = document.createElement('span'); sp.className = 'said'; sp.textContent = `agent: ${s}`; li.appendChild(sp);
    }
    list.appendChild(li);
  }
  const next = h.tasks.find((t) => !t.issued);
  $('next').disabled = !next;
  $('next-text').textContent = next ? `next: ${next.id} “${next.command}”` : 'every task has been given';
  $('pause').textContent = h.paused ? 'Resume' : 'Pause';
  $('state').textContent = h.state || '–';
}

// ------------------------------------------------------------------ the connection
let ws = null, retry = 500;
function connect() {
  const url = `${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws?role=${ROLE}`;
  ws = new WebSocket(url);
  ws.binaryType = 'arraybuffer';
  setStatus('connecting…', 'warn');
  ws.onopen = () => { retry = 500; };
  ws.onmessage = async (ev) => {
    if (typeof ev.data !== 'string') { onFrame(ev.data); return; }
    const msg = JSON.parse(ev.data);
    if (msg.type === 'error') {           // the session stopped on the server: say so, not "connected"
      live.failed = msg.text; live.connected = false;
      setStatus(`error: ${msg.text}`, 'bad');
      return;
    }
    if (msg.type === 'hello') {
      live.hello = msg;
      live.connected = true; live.failed = null;
      frames.length = 0; offsets = []; pendingEvents = [];
      setStatus('connected', '');
      buildRoom(msg.room);
      if (!rig.loaded && ROLE !== 'operator') {
        if (!live.moved) { resetHead(); live.moved = true; }
        // one model: a hello that comes (a reconnect) while the character loads waits for the same load
        rig.loading = rig.loading || loadCharacter(msg.skeleton);
        try { await rig.loading; } catch (err) { rig.loading = null; setStatus(`character: ${err.message}`, 'bad'); throw err; }
        if (live.hello !== msg) return;            // a newer hello took over while this one waited
      }
      showCaption(msg.caption);
      renderPanel();
      return;
    }
    const h = live.hello;
    if (msg.type === 'command') {
      const t = h.tasks.find((x) => x.id === msg.task); if (t) t.issued = true;
      h.history.push({ kind: 'command', ...msg });
      if (pendingCommand && pendingCommand.k === undefined) pendingCommand.t = msg.t_s;
      renderPanel();
    } else if (msg.type === 'pause') {
      h.paused = msg.paused; offsets = []; renderPanel();
    } else if (msg.type === 'state' || msg.type === 'caption' || msg.type === 'finished') {
      pendingEvents.push(msg);
    }
  };
  ws.onclose = () => {
    live.connected = false;
    const why = live.failed ? `error: ${live.failed} · ` : 'disconnected: ';
    setStatus(`${why}reconnecting in ${(retry / 1000).toFixed(1)} s`, 'bad');
    setTimeout(connect, retry);
    retry = Math.min(4000, retry * 2);
  };
}
function send(msg) { if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify(msg)); }
$('next').addEventListener('click', () => { pendingCommand = { clicked: performance.now() }; send({ type: 'command' }); });
$('pause').addEventListener('click', () => send({ type: 'pause', paused: !(live.hello && live.hello.paused) }));
live.next = () => $('next').click();

function applyEvents(tDisplay) {
  while (pendingEvents.length && pendingEvents[0].t_s <= tDisplay + 1e-9) {
    const e = pendingEvents.shift(), h = live.hello;
    if (e.type === 'state') { h.state = e.state; h.task = e.task; renderPanel(); }
    if (e.type === 'caption') {
      showCaption(e.text);
      if (e.text) { h.history.push({ kind: 'said', text: e.text, task: e.task, say: e.say, t_s: e.t_s }); renderPanel(); }
    }
    if (e.type === 'finished') h.finished = true;
  }
}

// ------------------------------------------------------------------ XR
async function setupXR() {
  if (params.get('xr') === 'emulate') {         // tests and trials without a headset: Meta's iwer emulator
    const { XRDevice, metaQuest3 } = await import('/vendor/iwer/iwer.module.js');
    const device = new XRDevice(metaQuest3);
    device.installRuntime({ forceInstall: true });
    live.xrDevice = device;
  }
  if (!navigator.xr || !(await navigator.xr.isSessionSupported('immersive-ar').catch(() => false))) return;
  const btn = $('enter-ar');
  btn.hidden = false;
  btn.addEventListener('click', async () => {
    const session = await navigator.xr.requestSession('immersive-ar', { requiredFeatures: ['local-floor'] });
    await renderer.xr.setSession(session);
    live.xr = session; live.calibrated = false;
    caption3d.set(live.caption);                   // the card's visibility depends on being in AR
    live.xrMode = { mode: 'immersive-ar', blend: session.environmentBlendMode };
    scene.background = null; roomDecor.visible = false;
    $('recalibrate').hidden = false; btn.hidden = true;
    session.addEventListener('select', () => { live.calibrated = false; });
    session.addEventListener('end', () => {
      live.xr = null; scene.background = background; roomDecor.visible = params.get('room') !== '0';
      caption3d.set(live.caption);
      $('recalibrate').hidden = true;
      btn.hidden = false;
      room.position.set(0, 0, 0); room.quaternion.copy(C);
    });
  });
  $('recalibrate').addEventListener('click', () => { live.calibrated = false; });
}
live.enterAR = () => $('enter-ar').click();


// ------------------------------------------------------------------ the loop
let lastT = performance.now();
renderer.setAnimationLoop((now, frame) => {
  const t0 = performance.now();
  const dt = Math.min(0.1, (now - lastT) / 1000); lastT = now;
  metrics.rafTimes.push(now);
  while (metrics.rafTimes.length && now - metrics.rafTimes[0] > 1000) metrics.rafTimes.shift();
  metrics.fps = metrics.rafTimes.length;
  if (live.xr && frame && !live.calibrated) live.calibrated = calibrate(frame);
  if (!live.xr) previewCamera(dt);
  const tDisplay = displayTime(performance.now());
  const s = rig.loaded ? sampleAt(tDisplay) : null;
  // the operator page has no character: its state, captions and clock follow the same display clock
  const tShown = s ? s.t : (ROLE === 'operator' ? shownTime(tDisplay) : null);
  if (tShown !== null) {
    applyEvents(tShown);
    if (pendingCommand && pendingCommand.t !== undefined && tShown >= pendingCommand.t - 1e-9) {
      metrics.commandLatencyMs.push(performance.now() - pendingCommand.clicked);
      pendingCommand = null;
    }
  }
  if (s) {
    applyPose(s.root, s.rot);
    metrics.displayedK = s.k;
    if (caption3d.mesh.visible && rig.head) {        // the card under the agent's head, facing the viewer
      rig.head.getWorldPosition(caption3d.mesh.position);
      caption3d.mesh.position.y -= 0.55;
      const v = viewerInRoom(frame);
      if (v) caption3d.mesh.lookAt(v.world);
    }
  }
  if (live.hello) {
    const clock = `${(tShown !== null ? tShown : live.hello.t_s).toFixed(1)} s`;
    if (clock !== shownClock) { shownClock = clock; $('clock').textContent = clock; }
    if (live.connected) setStatus(live.hello.paused ? 'connected · paused' : (live.hello.finished ? 'connected · finished' : 'connected'),
      live.hello.paused ? 'warn' : '');
  }
  const r0 = performance.now();
  renderer.render(scene, camera);
  const r1 = performance.now();
  metrics.renderMs = 0.9 * (metrics.renderMs || 0) + 0.1 * (r1 - r0);           // smoothed, for the bench
  metrics.scriptMs = 0.9 * (metrics.scriptMs || 0) + 0.1 * (r0 - t0);
  const v = viewerInRoom(frame);
  if (v) live.viewerRoom = v.p.toArray();
  if (ROLE !== 'operator' && live.connected) {
    if (v) {
      headSeq++;
      headSent.push([headSeq, performance.now()]);
      if (headSent.length > 120) headSent.shift();
      send({ type: 'head', seq: headSeq, p: v.p.toArray(), q: [v.q.w, v.q.x, v.q.y, v.q.z] });
    }
  }
});

// what a test reads: the rendered bones' world matrices, the eyes, the viewer, and the room transform
live.probe = () => {
  if (!rig.loaded) return null;
  room.updateMatrixWorld(true);
  return { head: rig.head.matrixWorld.toArray(), headRestRoom: rig.restRoom[rig.headIndex].toArray(),
           eyes: rig.eyes.map((b) => b.getWorldPosition(new THREE.Vector3()).toArray()),
           room: room.matrixWorld.toArray(), viewer: live.viewer(), displayedK: metrics.displayedK,
           caption: live.caption, caption3d: caption3d.mesh.visible, state: live.hello && live.hello.state,
           xr: !!live.xr, models: room.children.filter((o) => o !== roomDecor).length,
           geometries: renderer.info.memory.geometries };
};

setupXR();
connect();

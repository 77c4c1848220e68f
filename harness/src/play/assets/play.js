// Consistency-IL play: draws the frames the server streams, sends the supervisor's input.
// The lander is drawn in 2-D on a canvas; the Panda in 3-D with three.js (served at /three.js,
// bundled into the binary), or with a small perspective projection on the 2-D canvas where WebGL
// is not available.
"use strict";
const $ = (id) => document.getElementById(id);
const view = new URLSearchParams(location.search).has("view");
let ws, env = null, frame = null, seq = 0, rounds = [], lastDecision = null, robot = false;
const held = new Set();
let padAxes = [];
let camAz = -0.9, camEl = 0.45, dragging = null;

const KEYS = {
  lander: "<kbd>↑</kbd>/<kbd>W</kbd> main engine · <kbd>←</kbd><kbd>→</kbd> (<kbd>A</kbd><kbd>D</kbd>) side engines",
  panda: "<kbd>↑</kbd><kbd>↓</kbd> away from / towards the robot · <kbd>←</kbd><kbd>→</kbd> left / right · <kbd>W</kbd><kbd>S</kbd> up / down · <kbd>E</kbd> open, <kbd>Q</kbd> close the fingers · drag the view to turn it",
};
const COMMON = "<br><kbd>T</kbd> or <kbd>Space</kbd> take over (and answer a request for help; any control key answers too) · <kbd>H</kbd> hand back · <kbd>R</kbd> reset the episode. When the filter asks you to relabel a block: <kbd>T</kbd> starts its replay, <kbd>H</kbd> declines. Gamepad: left stick (and right stick y for the arm's height), button A take over, B hand back, Y reset.";

function send(obj) {
  if (view || !ws || ws.readyState !== 1) return;
  obj.seq = ++seq;
  ws.send(JSON.stringify(obj));
}
function sendInput() { send({ op: "input", keys: [...held], axes: padAxes }); }

function connect() {
  ws = new WebSocket(`ws://${location.host}/ws${view ? "?view" : ""}`);
  ws.onopen = () => { $("conn").textContent = view ? "viewing" : "connected"; };
  ws.onclose = () => { $("conn").textContent = "disconnected: retrying"; setTimeout(connect, 1000); };
  ws.onmessage = (ev) => {
    const m = JSON.parse(ev.data);
    if (m.type === "frame") { frame = m; if (!drawnOnce) drawFrame(); }
    else if (m.type === "hello") hello(m);
    else if (m.type === "decisions") { lastDecision = m; decisions(m); }
    else if (m.type === "round") { rounds.push(m); plotRounds(); }
    else if (m.type === "status") $("learner").textContent = `learner: ${m.learner}`;
  };
}

function hello(m) {
  env = m.env;
  const n = m.supervisor.noise, short = (v) => Number(Number(v).toPrecision(3));
  const sup = m.supervisor.kind === "robot" ? `robot supervisor (noise σ ${short(n.sigma)}${n.p < 1 ? ` on ${Math.round(100 * n.p)}% of labels` : ""})` : "person";
  robot = m.supervisor.kind === "robot";
  $("meta").textContent = `${m.env} · ${m.method} (${m.rule} rule) · ${sup} · ${m.step_hz} Hz · ${m.session}`;
  $("keys").innerHTML = (KEYS[m.env] || "") + COMMON;
  rounds = []; plotRounds();
}

const CONTROL_KEYS = new Set(["arrowup", "arrowdown", "arrowleft", "arrowright", "w", "a", "s", "d", "q", "e"]);
addEventListener("keydown", (e) => {
  const k = e.key.length === 1 ? e.key.toLowerCase() : e.key;
  if (k === "t" || k === " ") { send({ op: "take" }); e.preventDefault(); return; }
  if (k === "h") { send({ op: "hand_back" }); return; }
  if (k === "r") { send({ op: "reset" }); return; }
  if (CONTROL_KEYS.has(k.toLowerCase()) && !held.has(k)) { held.add(k); sendInput(); e.preventDefault(); }
});
addEventListener("keyup", (e) => {
  const k = e.key.length === 1 ? e.key.toLowerCase() : e.key;
  if (held.delete(k)) sendInput();
});
addEventListener("blur", () => { if (held.size) { held.clear(); sendInput(); } });

let padButtons = [];
function pollPad() {
  const pads = navigator.getGamepads ? navigator.getGamepads() : [];
  const p = [...pads].find((x) => x);
  if (!p) return;
  const axes = p.axes.map((a) => Math.round(a * 20) / 20);
  if (axes.join() !== padAxes.join()) { padAxes = axes; sendInput(); }
  const pressed = p.buttons.map((b) => b.pressed);
  const edge = (i) => pressed[i] && !padButtons[i];
  if (edge(0)) send({ op: "take" });
  if (edge(1)) send({ op: "hand_back" });
  if (edge(3)) send({ op: "reset" });
  padButtons = pressed;
}

// ---- the scene ----
const cv = $("scene"), g = cv.getContext("2d");
const cv3 = $("scene3d");
for (const c of [cv, cv3]) c.addEventListener("mousedown", (e) => { dragging = [e.clientX, e.clientY, camAz, camEl]; });
addEventListener("mouseup", () => { dragging = null; });
addEventListener("mousemove", (e) => {
  if (!dragging) return;
  camAz = dragging[2] - (e.clientX - dragging[0]) * 0.01;
  camEl = Math.max(0.05, Math.min(1.4, dragging[3] + (e.clientY - dragging[1]) * 0.01));
});

function drawLander(s, action) {
  const [W, H] = s.size;
  const k = Math.min(cv.width / W, cv.height / H);
  const X = (x) => x * k, Y = (y) => cv.height - y * k;
  g.fillStyle = "#0b0e13"; g.fillRect(0, 0, cv.width, cv.height);
  g.fillStyle = "#c9ced6"; g.beginPath(); g.moveTo(0, cv.height);
  s.terrain.forEach((h, i) => g.lineTo(X((W / (s.terrain.length - 1)) * i), Y(h)));
  g.lineTo(cv.width, cv.height); g.closePath(); g.fill();
  const [x1, x2, hy] = s.helipad;
  for (const fx of [x1, x2]) {
    g.strokeStyle = "#fff"; g.lineWidth = 2; g.beginPath(); g.moveTo(X(fx), Y(hy)); g.lineTo(X(fx), Y(hy) - 50); g.stroke();
    g.fillStyle = "#e6c229"; g.beginPath(); g.moveTo(X(fx), Y(hy) - 50); g.lineTo(X(fx), Y(hy) - 40); g.lineTo(X(fx) + 25, Y(hy) - 45); g.fill();
  }
  const [hx, hy2, ang] = s.hull;
  g.save(); g.translate(X(hx), Y(hy2)); g.rotate(-ang);
  const u = k / 30; // Gymnasium's lander polygon is in pixels of SCALE 30
  if (action && action[0] > 0) { // main engine flame
    g.fillStyle = "#ff9f1c"; g.beginPath(); g.moveTo(-6 * u, 10 * u); g.lineTo(6 * u, 10 * u); g.lineTo(0, (14 + 30 * action[0]) * u); g.fill();
  }
  if (action && Math.abs(action[1]) > 0.5) { // side engine: lateral > 0 pushes right, from the left side
    const sx = action[1] > 0 ? -1 : 1;
    g.fillStyle = "#ff9f1c"; g.beginPath(); g.moveTo(sx * 17 * u, -2 * u); g.lineTo(sx * 17 * u, 6 * u); g.lineTo(sx * 32 * u, 2 * u); g.fill();
  }
  g.strokeStyle = "#8a97a6"; g.lineWidth = 3 * u;
  for (const sx of [-1, 1]) { g.beginPath(); g.moveTo(sx * 10 * u, 4 * u); g.lineTo(sx * 22 * u, 26 * u); g.stroke(); }
  g.fillStyle = "#8066cc"; g.strokeStyle = "#4d4080"; g.lineWidth = 2;
  g.beginPath();
  [[-14, -17], [-17, 0], [-17, 10], [17, 10], [17, 0], [14, -17]].forEach(([px, py], i) => (i ? g.lineTo(px * u, py * u) : g.moveTo(px * u, py * u)));
  g.closePath(); g.fill(); g.stroke();
  g.restore();
  s.legs.forEach((c, i) => { if (c) { g.fillStyle = "#9fe0b4"; g.fillRect(10 + i * 14, 10, 10, 10); } });
}

function camera() {
  const target = [-0.25, 0, 0.15], dist = 1.9;
  const eye = [target[0] + dist * Math.cos(camEl) * Math.cos(camAz), target[1] + dist * Math.cos(camEl) * Math.sin(camAz), target[2] + dist * Math.sin(camEl)];
  const sub = (a, b) => a.map((v, i) => v - b[i]);
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  const norm = (a) => { const l = Math.hypot(...a); return a.map((v) => v / l); };
  const f = norm(sub(target, eye)), r = norm(cross(f, [0, 0, 1])), up = cross(r, f);
  return (p) => {
    const d = sub(p, eye);
    const z = d[0] * f[0] + d[1] * f[1] + d[2] * f[2];
    const x = d[0] * r[0] + d[1] * r[1] + d[2] * r[2];
    const y = d[0] * up[0] + d[1] * up[1] + d[2] * up[2];
    const s = (cv.height * 1.2) / Math.max(z, 0.05);
    return [cv.width / 2 + x * s, cv.height / 2 - y * s, z];
  };
}

function drawPanda(s) {
  const P = camera();
  g.fillStyle = "#0b0e13"; g.fillRect(0, 0, cv.width, cv.height);
  const poly = (pts, fill, stroke) => {
    g.beginPath(); pts.map(P).forEach(([x, y], i) => (i ? g.lineTo(x, y) : g.moveTo(x, y))); g.closePath();
    if (fill) { g.fillStyle = fill; g.fill(); }
    if (stroke) { g.strokeStyle = stroke; g.stroke(); }
  };
  // The table top (z = 0) with a 10 cm grid.
  poly([[-0.85, -0.4, 0], [0.25, -0.4, 0], [0.25, 0.4, 0], [-0.85, 0.4, 0]], "#2a3340", "#3b4656");
  g.lineWidth = 1; g.strokeStyle = "#344050";
  for (let x = -0.8; x <= 0.25; x += 0.1) { const a = P([x, -0.4, 0]), b = P([x, 0.4, 0]); g.beginPath(); g.moveTo(a[0], a[1]); g.lineTo(b[0], b[1]); g.stroke(); }
  for (let y = -0.4; y <= 0.4; y += 0.1) { const a = P([-0.85, y, 0]), b = P([0.25, y, 0]); g.beginPath(); g.moveTo(a[0], a[1]); g.lineTo(b[0], b[1]); g.stroke(); }
  const shadow = (p, r) => { const c = P([p[0], p[1], 0]); g.fillStyle = "rgba(0,0,0,0.45)"; g.beginPath(); g.ellipse(c[0], c[1], r, r * 0.5, 0, 0, 2 * Math.PI); g.fill(); };
  // Goal.
  const goal = P(s.goal); shadow(s.goal, 8);
  g.fillStyle = "rgba(80, 220, 120, 0.45)"; g.beginPath(); g.arc(goal[0], goal[1], 10, 0, 2 * Math.PI); g.fill();
  g.strokeStyle = "#50dc78"; g.beginPath(); const gb = P([s.goal[0], s.goal[1], 0]); g.moveTo(goal[0], goal[1]); g.lineTo(gb[0], gb[1]); g.stroke();
  // Cube: faces drawn far to near.
  shadow(s.cube, 10);
  const h = 0.02, yaw = s.cube_rot[2] || 0, c = Math.cos(yaw), sn = Math.sin(yaw);
  const corner = (dx, dy, dz) => [s.cube[0] + c * dx - sn * dy, s.cube[1] + sn * dx + c * dy, s.cube[2] + dz];
  const faces = [
    [[-h, -h, -h], [h, -h, -h], [h, h, -h], [-h, h, -h]], [[-h, -h, h], [h, -h, h], [h, h, h], [-h, h, h]],
    [[-h, -h, -h], [h, -h, -h], [h, -h, h], [-h, -h, h]], [[-h, h, -h], [h, h, -h], [h, h, h], [-h, h, h]],
    [[-h, -h, -h], [-h, h, -h], [-h, h, h], [-h, -h, h]], [[h, -h, -h], [h, h, -h], [h, h, h], [h, -h, h]],
  ].map((f) => f.map(([a, b, d]) => corner(a, b, d)));
  faces.map((f) => ({ f, z: f.map((p) => P(p)[2]).reduce((a, b) => a + b) / 4 }))
    .sort((a, b) => b.z - a.z)
    .forEach(({ f }, i) => poly(f, i === 5 ? "#e05d5d" : "#b84444", "#6e2020"));
  // Arm: base, joints, grasp target.
  if (s.arm.length > 1) {
    const pts = s.arm.map(P);
    g.lineCap = "round"; g.strokeStyle = "#e8ecf1"; g.lineWidth = 9;
    g.beginPath(); pts.forEach(([x, y], i) => (i ? g.lineTo(x, y) : g.moveTo(x, y))); g.stroke();
    g.fillStyle = "#4c8bf5"; pts.forEach(([x, y]) => { g.beginPath(); g.arc(x, y, 5, 0, 2 * Math.PI); g.fill(); });
    const tcp = s.arm[s.arm.length - 1]; shadow(tcp, 7);
    g.strokeStyle = "#ffd166"; g.lineWidth = 4;
    for (const side of [-1, 1]) {
      const a = P([tcp[0], tcp[1] + side * (s.width / 2 + 0.005), tcp[2] + 0.05]), b = P([tcp[0], tcp[1] + side * (s.width / 2 + 0.005), tcp[2] - 0.01]);
      g.beginPath(); g.moveTo(a[0], a[1]); g.lineTo(b[0], b[1]); g.stroke();
    }
  }
}


// ---- the Panda in 3-D (three.js; world frame: metres, z up, the table top at z = 0) ----
let three; // undefined: not tried yet; null: no WebGL (the 2-D projection draws instead)
function initThree() {
  if (typeof THREE === "undefined") return null;
  let renderer;
  try { renderer = new THREE.WebGLRenderer({ canvas: cv3, antialias: true, preserveDrawingBuffer: true }); } catch (e) { return null; }
  renderer.setClearColor(0x0b0e13);
  const scene = new THREE.Scene();
  const camera = new THREE.PerspectiveCamera(40, cv3.width / cv3.height, 0.05, 20);
  camera.up.set(0, 0, 1);
  scene.add(new THREE.HemisphereLight(0xdde6f0, 0x202830, 1.2));
  const sun = new THREE.DirectionalLight(0xffffff, 1.6); sun.position.set(0.6, -0.8, 1.5); scene.add(sun);
  const table = new THREE.Mesh(new THREE.BoxGeometry(1.1, 0.8, 0.02), new THREE.MeshStandardMaterial({ color: 0x3a4452, roughness: 0.9 }));
  table.position.set(-0.3, 0, -0.01); scene.add(table);
  const grid = new THREE.GridHelper(0.8, 8, 0x55657a, 0x4a5868); grid.rotation.x = Math.PI / 2; grid.position.set(-0.3, 0, 0.001); scene.add(grid);
  const white = new THREE.MeshStandardMaterial({ color: 0xe8ecf1, roughness: 0.5 });
  const joint = new THREE.MeshStandardMaterial({ color: 0x4c8bf5, roughness: 0.4 });
  // Links thinning towards the hand; a joint sphere at the base and at joint frames 1 to 7 (the
  // grasp target, the arm's last point, gets none: the hand and fingers sit above it).
  const links = [], joints = [];
  for (let i = 0; i < 8; i++) { const r = i < 3 ? 0.032 : i < 6 ? 0.027 : 0.02; const m = new THREE.Mesh(new THREE.CylinderGeometry(r, r, 1, 16), white); scene.add(m); links.push(m); }
  for (let i = 0; i < 8; i++) { const m = new THREE.Mesh(new THREE.SphereGeometry(i === 0 ? 0.07 : i < 6 ? 0.038 : 0.03, 16, 12), i === 0 ? white : joint); scene.add(m); joints.push(m); }
  const fingerMat = new THREE.MeshStandardMaterial({ color: 0xffd166, roughness: 0.4 });
  const hand = new THREE.Mesh(new THREE.BoxGeometry(0.05, 0.2, 0.045), white); scene.add(hand);
  const fingers = [0, 1].map(() => { const m = new THREE.Mesh(new THREE.BoxGeometry(0.018, 0.012, 0.05), fingerMat); scene.add(m); return m; });
  const cube = new THREE.Mesh(new THREE.BoxGeometry(0.04, 0.04, 0.04), new THREE.MeshStandardMaterial({ color: 0xd04848, roughness: 0.6 }));
  scene.add(cube);
  const goal = new THREE.Mesh(new THREE.SphereGeometry(0.02, 20, 14), new THREE.MeshStandardMaterial({ color: 0x50dc78, transparent: true, opacity: 0.55 }));
  scene.add(goal);
  const shadowMat = new THREE.MeshBasicMaterial({ color: 0x000000, transparent: true, opacity: 0.35 });
  const shadows = [0.025, 0.03, 0.02].map((r) => { const m = new THREE.Mesh(new THREE.CylinderGeometry(r, r, 0.001, 24), shadowMat); m.rotation.x = Math.PI / 2; scene.add(m); return m; });
  return { renderer, scene, camera, links, joints, hand, fingers, cube, goal, shadows };
}

const Y_AXIS = typeof THREE === "undefined" ? null : new THREE.Vector3(0, 1, 0);
function drawPanda3d(s) {
  const t = three;
  const target = [-0.25, 0, 0.15], dist = 1.7;
  t.camera.position.set(target[0] + dist * Math.cos(camEl) * Math.cos(camAz), target[1] + dist * Math.cos(camEl) * Math.sin(camAz), target[2] + dist * Math.sin(camEl));
  t.camera.lookAt(target[0], target[1], target[2]);
  // The arm's last point is the grasp target between the fingertips; the hand sits HAND_UP above
  // it (the gripper points down) and the last link ends there.
  const HAND_UP = 0.075;
  const pts = s.arm.map((p) => new THREE.Vector3(p[0], p[1], p[2]));
  const tcp = s.arm[s.arm.length - 1];
  if (pts.length > 1) pts[pts.length - 1] = new THREE.Vector3(tcp[0], tcp[1], tcp[2] + HAND_UP);
  t.joints.forEach((m, i) => { m.visible = i < pts.length - 1 || pts.length === 1; if (m.visible) m.position.copy(pts[i]); });
  t.links.forEach((m, i) => {
    m.visible = i + 1 < pts.length;
    if (!m.visible) return;
    const d = new THREE.Vector3().subVectors(pts[i + 1], pts[i]), len = d.length();
    m.visible = len > 1e-4;
    if (!m.visible) return;
    m.position.copy(pts[i]).addScaledVector(d, 0.5);
    m.quaternion.setFromUnitVectors(Y_AXIS, d.divideScalar(len));
    m.scale.set(1, len, 1);
  });
  t.hand.visible = s.arm.length > 1;
  t.hand.position.set(tcp[0], tcp[1], tcp[2] + HAND_UP);
  t.fingers.forEach((m, i) => { m.visible = s.arm.length > 1; m.position.set(tcp[0], tcp[1] + (i ? 1 : -1) * (s.width / 2 + 0.006), tcp[2] + 0.028); });
  t.cube.position.set(s.cube[0], s.cube[1], s.cube[2]);
  // The observation's Euler angles are extrinsic x, y, z rotations (PyBullet's convention).
  t.cube.rotation.set(s.cube_rot[0], s.cube_rot[1], s.cube_rot[2], "ZYX");
  t.goal.position.set(s.goal[0], s.goal[1], s.goal[2]);
  [s.cube, tcp, s.goal].forEach((p, i) => t.shadows[i].position.set(p[0], p[1], 0.002));
  t.renderer.render(t.scene, t.camera);
}

function meter(fill, mark, value, at, max) {
  const pct = (v) => `${Math.max(0, Math.min(100, (100 * v) / max))}%`;
  $(fill).style.width = pct(value); $(mark).style.left = pct(at);
}
const fmt = (v, d = 3) => (v === undefined || v === null || !isFinite(v) ? "–" : Number(v).toFixed(d));
const fmtA = (a) => (a && a.length ? `[${a.map((v) => fmt(v, 2)).join(", ")}]` : "–");

function panels(f) {
  const cue = $("cue"), R = f.relabel;
  cue.className = f.control + (R && R.waiting ? " waiting" : "");
  cue.textContent = R
    ? (R.waiting
      ? `The filter asks you to relabel steps ${R.start}–${R.start + R.len - 1} of episode ${R.episode}: a replay of its ${R.len} recorded states at the real rate. Hold the keys you would press, T starts; H declines (the block is dropped)`
      : `Relabelling episode ${R.episode}, steps ${R.start}–${R.start + R.len - 1}: step ${Math.min(R.done + 1, R.len)} of ${R.len}; the keys you hold are the labels (recorded: ${fmtA(R.original)})`)
    : f.control === "asking"
    ? `The learner asks for help (${f.asking === "risk" ? "risk: Q below ε_H" : "novelty above β_H"}): press T or a control key to take over`
    : f.control === "supervisor" ? (robot ? "The robot supervisor is in control (it hands back by ThriftyDAgger's test)" : "You are in control: H hands back to the learner") : "Learner in control (T takes over)";
  const th = f.thresholds, L = f.learner;
  $("epinfo").textContent = R
    ? `replay of episode ${f.episode}, step ${f.step}, relabelled ${R.done} of ${R.len}`
    : `episode ${f.episode}, step ${f.step}, return ${fmt(f.return, 1)}, ${robot ? "supervised" : "your"} steps ${f.supervised}`;
  $("nov").textContent = fmt(L.novelty, 4); $("betah").textContent = fmt(th.beta_h, 4);
  meter("novfill", "novmark", L.novelty, th.beta_h, Math.max(th.beta_h * 2, L.novelty, 1e-6));
  $("q").textContent = fmt(L.q); $("epsh").textContent = fmt(th.eps_h); $("epsr").textContent = fmt(th.eps_r);
  meter("qfill", "qmark", L.q, th.eps_h, 1); $("qback").style.left = `${100 * Math.max(0, Math.min(1, th.eps_r))}%`;
  $("lact").textContent = fmtA(L.action); $("xact").textContent = fmtA(f.action);
}

function decisions(m) {
  $("decinfo").textContent = `(episode ${m.index}, ${m.ended}${m.success ? ", success" : ""}): ${m.labels.offered} labels offered, ${m.labels.admitted} admitted, ${m.labels.changed} changed, ${m.labels.dropped} dropped`;
  const tb = $("blocks").tBodies[0]; tb.innerHTML = "";
  for (const b of m.blocks) {
    const d = b.decision || {}, ev = d.evidence || {};
    const changed = d.steps ? d.steps.length : d.outliers ? d.outliers.length : 0;
    const tr = tb.insertRow();
    [`${b.start}–${b.start + b.len - 1} (${b.len})`, d.decision ? `${d.decision}${d.reason ? ` (${d.reason})` : ""}` : "shorter than L: unfiltered",
      b.outcome, fmt(ev.max_similarity), fmt(ev.conflict_fraction, 2), changed].forEach((v) => { tr.insertCell().textContent = v; });
  }
  if (!m.blocks.length) tb.insertRow().insertCell().textContent = "no takeover in this episode";
  plotLabels(m);
}

const DIM_COLOURS = ["#4c8bf5", "#ff9f1c", "#9fe0b4", "#e05dd0"];
function plotLabels(m) {
  const c = $("labels"), x = c.getContext("2d");
  x.fillStyle = "#0b0e13"; x.fillRect(0, 0, c.width, c.height);
  const n = m.steps.length; if (!n) return;
  const X = (i) => 5 + ((c.width - 10) * i) / Math.max(1, n - 1), Y = (v) => c.height / 2 - (v * (c.height - 10)) / 2;
  m.steps.forEach((s, i) => { if (s.changed) { x.fillStyle = "rgba(255, 209, 102, 0.18)"; x.fillRect(X(i) - 3, 0, 6, c.height); } if (!s.admitted) { x.fillStyle = "rgba(255, 107, 107, 0.15)"; x.fillRect(X(i) - 3, 0, 6, c.height); } });
  const dims = m.steps[0].supervisor.length;
  for (let d = 0; d < dims; d++) {
    x.strokeStyle = DIM_COLOURS[d % 4]; x.lineWidth = 1.5;
    x.setLineDash([]); x.beginPath(); m.steps.forEach((s, i) => (i ? x.lineTo(X(i), Y(s.supervisor[d])) : x.moveTo(X(i), Y(s.supervisor[d])))); x.stroke();
    x.setLineDash([4, 3]); x.beginPath(); let on = false;
    m.steps.forEach((s, i) => { if (!s.admitted) { on = false; return; } const p = [X(i), Y(s.admitted[d])]; on ? x.lineTo(...p) : x.moveTo(...p); on = true; });
    x.stroke(); x.setLineDash([]);
  }
}

function plotRounds() {
  const c = $("rounds"), x = c.getContext("2d");
  x.fillStyle = "#0b0e13"; x.fillRect(0, 0, c.width, c.height);
  x.fillStyle = "#8a97a6"; x.fillText(rounds.length ? "" : "no round trained yet", 10, 20);
  if (!rounds.length) return;
  const n = rounds.length, X = (i) => 20 + ((c.width - 40) * i) / Math.max(1, n - 1), Y = (v) => c.height - 10 - v * (c.height - 20);
  const series = [
    ["#9fe0b4", (r) => r.round.eval_success_rate],
    ["#4c8bf5", (r) => r.round.expert_steps / Math.max(1, r.round.expert_steps + r.round.robot_steps)],
    ["#ffd166", (r) => { const f = r.round.filter; return f.corrected / Math.max(1, f.kept + f.corrected + f.requeried + f.discarded + f.passed_through); }],
    ["#ff6b6b", (r) => { const f = r.round.filter; return f.discarded / Math.max(1, f.kept + f.corrected + f.requeried + f.discarded + f.passed_through); }],
  ];
  for (const [col, fn] of series) {
    x.strokeStyle = col; x.fillStyle = col; x.beginPath();
    rounds.forEach((r, i) => (i ? x.lineTo(X(i), Y(fn(r))) : x.moveTo(X(i), Y(fn(r)))));
    x.stroke(); rounds.forEach((r, i) => { x.beginPath(); x.arc(X(i), Y(fn(r)), 3, 0, 2 * Math.PI); x.fill(); });
  }
  x.fillStyle = "#8a97a6"; x.fillText(`round ${rounds[0].round.iteration}`, 5, c.height - 1); x.fillText(`${rounds[n - 1].round.iteration}`, c.width - 20, c.height - 1);
}

// The scene and the learner's panel are drawn at the browser's frame rate (requestAnimationFrame),
// and also when a frame arrives while the page has drawn none yet or when no animation frame has
// come for 250 ms: a page that runs no animation frames (a one-shot headless screenshot, a
// throttled tab) still shows the latest frame.
let drawnOnce = false, lastDraw = 0;
setInterval(() => { if (frame && performance.now() - lastDraw > 250) drawFrame(); }, 250);
function drawFrame() {
  drawnOnce = true; lastDraw = performance.now();
  if (frame) {
    const panda = frame.scene.kind === "panda";
    if (panda && three === undefined) three = initThree();
    const webgl = panda && three !== null;
    cv.hidden = webgl; cv3.hidden = !webgl;
    if (!panda) drawLander(frame.scene, frame.action); else if (webgl) drawPanda3d(frame.scene); else drawPanda(frame.scene);
    panels(frame);
  }
}
function draw() {
  pollPad();
  drawFrame();
  requestAnimationFrame(draw);
}
plotRounds();
connect();
requestAnimationFrame(draw);

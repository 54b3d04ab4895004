// The grasp viewer: draws what the service answers, and nothing it computes itself.
//
// Every pose comes from the API: POST /grasp gives the answer (wrist pose, postures, contacts,
// P_T-C), POST /hands/{name}/forward_kinematics places the hand's collision boxes and
// fingertip spheres for the chosen posture, GET /tables/{version}/map gives the table's map.
// The page only turns the object-pose inputs (mm, degrees) into the request's quaternion.
// URLs are relative to the page, so a proxy prefix works unchanged.
import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";

const MM = 0.001;
const DEBOUNCE_MS = 120;
// the object's extent the drawing assumes: as the build's MuJoCo check (docs/physics.md)
const BELOW_MIN = 0.01;  // m: the box goes on below the grasp plane by max(height, this)
const Y_MARGIN = 0.02;  // m beyond the contacts along y
const ROLE_COLOURS = { thumb: 0xd62728, index: 0x1f77b4, middle: 0x2ca02c, ring: 0xff7f0e };
const REST_COLOUR = 0x8c8c8c;
const LINK_COLOUR = 0x4f7cac;

const $ = (id) => document.getElementById(id);
const sceneBox = $("scene");

// --- the API ---------------------------------------------------------------------------------

class ApiError extends Error {
  constructor(status, body) {
    const message = body && body.message ? body.message : `HTTP ${status}`;
    super(message);
    this.status = status;
    this.code = body && body.error ? body.error : null;
  }
}

async function api(path, body) {
  const init = body === undefined ? {} : {
    method: "POST",
    headers: { "Content-Type": "application/json" },
    body: JSON.stringify(body),
  };
  const response = await fetch(path, init);
  const text = await response.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch { data = null; }
  if (!response.ok) throw new ApiError(response.status, data);
  return data;
}

// --- the 3-D scene ---------------------------------------------------------------------------

const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio);
renderer.setClearColor(0xf4f5f7);
sceneBox.appendChild(renderer.domElement);

const scene = new THREE.Scene();
THREE.Object3D.DEFAULT_UP.set(0, 0, 1);
const camera = new THREE.PerspectiveCamera(40, 1, 0.001, 10);
camera.up.set(0, 0, 1);
const CAMERA_OFFSET = new THREE.Vector3(0.38, -0.5, 0.285);  // from the point looked at
const controls = new OrbitControls(camera, renderer.domElement);
controls.addEventListener("change", render);

scene.add(new THREE.HemisphereLight(0xffffff, 0x888888, 2.0));
const sun = new THREE.DirectionalLight(0xffffff, 1.5);
sun.position.set(0.5, -0.3, 1.0);
scene.add(sun);
const axes = new THREE.AxesHelper(0.03);  // the world frame: x red, y green, z blue
scene.add(axes);

const objectGroup = new THREE.Group();  // the object frame O, placed by the object pose
const answerGroup = new THREE.Group();  // contacts and P_T-C, in the answer's frame
const handGroup = new THREE.Group();  // the placed collision geometry, in the answer's frame
const supportGroup = new THREE.Group();  // the support plane of a box request, in the world
scene.add(objectGroup, answerGroup, handGroup, supportGroup);

function resize() {
  const { clientWidth: w, clientHeight: h } = sceneBox;
  renderer.setSize(w, h, true);
  camera.aspect = w / Math.max(h, 1);
  camera.updateProjectionMatrix();
  render();
}
function render() {
  renderer.render(scene, camera);
}
new ResizeObserver(resize).observe(sceneBox);

function clear(group) {
  for (const child of [...group.children]) {
    group.remove(child);
    child.traverse((o) => {
      if (o.geometry) o.geometry.dispose();
      if (o.material) o.material.dispose();
    });
  }
}

function placed(mesh, pose) {
  mesh.position.fromArray(pose.position);
  if (pose.orientation) mesh.quaternion.fromArray(pose.orientation);  // [x, y, z, w], as three
  return mesh;
}

function drawObject(height, width, yHalf, pose) {
  clear(objectGroup);
  placed(objectGroup, pose);
  const below = Math.max(height, BELOW_MIN);
  const slab = (zLow, zHigh, colour, opacity) => {
    const mesh = new THREE.Mesh(
      new THREE.BoxGeometry(width, 2 * yHalf, zHigh - zLow),
      new THREE.MeshStandardMaterial({ color: colour, transparent: true, opacity, depthWrite: false }),
    );
    mesh.position.set(0, 0, (zLow + zHigh) / 2);
    const edges = new THREE.LineSegments(
      new THREE.EdgesGeometry(mesh.geometry),
      new THREE.LineBasicMaterial({ color: 0x996515 }),
    );
    mesh.add(edges);
    return mesh;
  };
  objectGroup.add(slab(0, height, 0xe8b04a, 0.45));  // the paper's height: above the grasp plane
  objectGroup.add(slab(-below, 0, 0xc9c2b0, 0.3));  // the object going on below it
  const plane = new THREE.Mesh(
    new THREE.PlaneGeometry(width + 0.06, 2 * yHalf + 0.04),
    new THREE.MeshBasicMaterial({
      color: 0x6a5acd, transparent: true, opacity: 0.15, side: THREE.DoubleSide, depthWrite: false,
    }),
  );
  plane.name = "grasp-plane";
  objectGroup.add(plane);
}

function dot(position, radius, colour) {
  const mesh = new THREE.Mesh(
    new THREE.SphereGeometry(radius, 16, 12),
    new THREE.MeshStandardMaterial({ color: colour }),
  );
  mesh.position.fromArray(position);
  return mesh;
}

function drawAnswer(answer) {
  clear(answerGroup);
  for (const role of Object.keys(answer.contacts)) {
    answerGroup.add(dot(answer.contacts[role].point, 0.0025, 0x111111));
  }
  const star = new THREE.Mesh(
    new THREE.OctahedronGeometry(0.005),
    new THREE.MeshStandardMaterial({ color: 0xffd700, emissive: 0x554400 }),
  );
  star.position.fromArray(answer.reference_point);  // P_T-C
  star.name = "P_T-C";
  answerGroup.add(star);
}

function drawHand(placement, roles) {
  clear(handGroup);
  // a little transparent: the contacts and P_T-C stay visible through the fingers
  const linkMaterial = new THREE.MeshStandardMaterial({
    color: LINK_COLOUR, roughness: 0.6, transparent: true, opacity: 0.85,
  });
  for (const box of placement.boxes) {
    const mesh = new THREE.Mesh(new THREE.BoxGeometry(...box.size), linkMaterial.clone());
    handGroup.add(placed(mesh, box));
  }
  for (const sphere of placement.spheres) {
    const colour = ROLE_COLOURS[roles[sphere.finger]] ?? REST_COLOUR;
    handGroup.add(dot(sphere.position, sphere.radius, colour));
  }
  linkMaterial.dispose();
  handGroup.visible = $("show-hand").checked;
}

// --- inputs and state ------------------------------------------------------------------------

const state = {
  hand: null, detail: null, map: null, mode: "size", marker: null,
  sequence: 0, handSequence: 0, drawn: 0,
};

function number(id) {
  const value = Number($(id).value);
  return Number.isFinite(value) ? value : 0;
}

function objectPose() {
  const euler = new THREE.Euler(
    THREE.MathUtils.degToRad(number("roll")),
    THREE.MathUtils.degToRad(number("pitch")),
    THREE.MathUtils.degToRad(number("yaw")),
    "ZYX",  // URDF rpy: roll about x, pitch about y, yaw about z, fixed axes
  );
  const q = new THREE.Quaternion().setFromEuler(euler);
  return {
    position: [number("px") * MM, number("py") * MM, number("pz") * MM],
    orientation: [q.x, q.y, q.z, q.w],
  };
}

function setMessage(text, isError) {
  const message = $("message");
  message.textContent = text;
  message.classList.toggle("error", Boolean(isError));
}

function showFacts(rows) {
  const facts = $("facts");
  facts.replaceChildren();
  for (const [name, value] of rows) {
    const dt = document.createElement("dt");
    dt.textContent = name;
    const dd = document.createElement("dd");
    dd.textContent = value;
    dd.dataset.fact = name;
    facts.append(dt, dd);
  }
}

const mm = (m) => `${(m * 1000).toFixed(1)} mm`;
const fixed = (x, digits) => (x === null || x === undefined ? "—" : x.toFixed(digits));

function answerFacts(answer) {
  const physics = answer.physics;
  return [
    ["grasp type", `${answer.grasp_type} (${answer.roles.join(", ")})`],
    ["Q", fixed(answer.quality.q, 4)],
    ["allowed height", mm(answer.allowed_height)],
    ["region", answer.region === null ? "—" : String(answer.region)],
    ["table version", answer.table_version === null ? "—" : String(answer.table_version)],
    ["method", answer.method],
    ["valid", `${answer.valid} (${answer.status})`],
    ["approach", `${mm(answer.approach.desired_distance)} along the approach`],
    ["held in MuJoCo", physics ? `${(100 * physics.held_fraction).toFixed(0)}% of ${physics.samples} in its region` : "—"],
  ];
}

function postureOf(answer, posture) {
  // the pre-grasp posture sits at the start of the approach: its wrist pose is the approach's
  const wrist = posture === "pregrasp" ? answer.approach.pregrasp_wrist : answer.wrist;
  return { joints: answer.postures[posture], wrist };
}

async function update() {
  const sequence = ++state.sequence;
  sceneBox.dataset.state = "loading";
  try {
    const drawn = await (state.mode === "box" ? showBox : showSize)(sequence);
    if (!drawn) return;  // a newer input is on its way
    sceneBox.dataset.state = "drawn";
    sceneBox.dataset.error = "";
  } catch (error) {
    if (sequence !== state.sequence) return;
    clear(answerGroup);
    clear(handGroup);
    $("candidate").replaceChildren();
    state.marker = null;
    setMessage(error.code ? `${error.code}: ${error.message}` : error.message, true);
    showFacts([]);
    sceneBox.dataset.state = "refused";
    sceneBox.dataset.error = error.code ?? "";
  } finally {
    if (sequence === state.sequence) {
      state.drawn += 1;
      sceneBox.dataset.drawn = String(state.drawn);
      drawMap();
      render();
    }
  }
}

async function placeHand(hand, answer, posture) {
  return api(`hands/${encodeURIComponent(hand)}/forward_kinematics`, postureOf(answer, posture));
}

async function showSize(sequence) {
  const height = number("height") * MM;
  const width = number("width") * MM;
  const pose = objectPose();
  state.marker = { height, width };
  sceneBox.dataset.width = String(width);
  sceneBox.dataset.height = String(height);
  clear(supportGroup);
  drawObject(height, width, 0.03, pose);
  const { hand, detail } = state;  // the hand of this drawing, whatever is chosen meanwhile
  const body = { height, width, hand, method: $("method").value, object_pose: pose };
  if (graspType()) body.grasp_type = graspType();
  const answer = await api("grasp", body);
  if (sequence !== state.sequence) return false;
  const placement = await placeHand(hand, answer, $("posture").value);
  if (sequence !== state.sequence) return false;
  drawObject(height, width, contactsHalfY(answer.contacts) + Y_MARGIN, pose);
  drawAnswer(answer);
  drawHand(placement, rolesOf(detail));
  setMessage(`${answer.valid ? "Grasp" : "Best (not valid) grasp"} for ${mm(height)} × ${mm(width)}`);
  showFacts(answerFacts(answer));
  return true;
}

function graspType() {
  // "" asks the service's default order (planar, tripod, pinch: the first that takes it)
  return $("grasp-type").value;
}

function mapVersion(detail) {
  // the chosen type's active table set (the default order's first, planar, for the map)
  const kind = graspType() || "planar";
  const entry = (detail.grasp_types ?? []).find((t) => t.name === kind);
  return entry ? entry.active_table_version : detail.active_table_version;
}

function supportOf() {
  return $("support").checked ? { normal: [0, 0, 1], offset: number("support-z") * MM } : null;
}

async function showBox(sequence) {
  const size = ["sx", "sy", "sz"].map((id) => number(id) * MM);
  const pose = objectPose();
  const support = supportOf();
  drawBox(size, pose, support);
  const { hand, detail } = state;
  const body = { box: { size, pose }, hand };
  if (support) body.support = support;
  if (graspType()) body.grasp_type = graspType();
  const result = await api("grasp/box", body);
  if (sequence !== state.sequence) return false;
  const select = $("candidate");
  const chosen = Math.min(Math.max(select.selectedIndex, 0), result.candidates.length - 1);
  const candidate = result.candidates[chosen];
  const placement = await placeHand(hand, candidate.answer, $("posture").value);
  if (sequence !== state.sequence) return false;
  select.replaceChildren(...result.candidates.map((c) => {
    const option = document.createElement("option");
    option.textContent = `#${c.rank} ${c.grasp_type}: width along ${c.box_axes.width}, palm on ${c.box_axes.approach_face}, Q ${c.q.toFixed(3)}`;
    return option;
  }));
  select.selectedIndex = chosen;
  state.marker = { height: candidate.depth, width: candidate.width };
  drawAnswer(candidate.answer);
  drawGraspPlane(candidate.answer, size);
  drawHand(placement, rolesOf(detail));
  setMessage(`Grasp #${candidate.rank} of ${result.count} for a ${size.map((v) => (v * 1000).toFixed(0)).join(" × ")} mm box`);
  const axes = candidate.box_axes;
  showFacts([
    ["box axes", `width along ${axes.width}, palm on ${axes.approach_face}, thumb on ${axes.thumb_face}`],
    ["depth", mm(candidate.depth)],
    ["support clearance", candidate.support_clearance === null ? "—" : mm(candidate.support_clearance)],
    ...answerFacts(candidate.answer),
  ]);
  return true;
}

function drawBox(size, pose, support) {
  clear(objectGroup);
  placed(objectGroup, pose);
  const mesh = new THREE.Mesh(
    new THREE.BoxGeometry(...size),
    new THREE.MeshStandardMaterial({ color: 0xe8b04a, transparent: true, opacity: 0.4, depthWrite: false }),
  );
  mesh.add(new THREE.LineSegments(
    new THREE.EdgesGeometry(mesh.geometry), new THREE.LineBasicMaterial({ color: 0x996515 }),
  ));
  objectGroup.add(mesh);
  clear(supportGroup);
  if (support) {
    const plane = new THREE.Mesh(
      new THREE.PlaneGeometry(0.6, 0.6),
      new THREE.MeshBasicMaterial({
        color: 0x777777, transparent: true, opacity: 0.25, side: THREE.DoubleSide, depthWrite: false,
      }),
    );
    const normal = new THREE.Vector3().fromArray(support.normal);
    plane.quaternion.setFromUnitVectors(new THREE.Vector3(0, 0, 1), normal);
    plane.position.copy(normal.multiplyScalar(support.offset));
    supportGroup.add(plane);
  }
}

function drawGraspPlane(answer, size) {
  // through the contacts, across the approach (which is O's -z): the answer says both
  const centre = new THREE.Vector3();
  const roles = Object.keys(answer.contacts);
  for (const role of roles) centre.add(new THREE.Vector3().fromArray(answer.contacts[role].point));
  centre.divideScalar(roles.length);
  const extent = Math.max(...size) + 0.04;
  const plane = new THREE.Mesh(
    new THREE.PlaneGeometry(extent, extent),
    new THREE.MeshBasicMaterial({
      color: 0x6a5acd, transparent: true, opacity: 0.15, side: THREE.DoubleSide, depthWrite: false,
    }),
  );
  const up = new THREE.Vector3().fromArray(answer.approach.direction).negate();
  plane.quaternion.setFromUnitVectors(new THREE.Vector3(0, 0, 1), up);
  plane.position.copy(centre);
  plane.name = "grasp-plane";
  answerGroup.add(plane);
}

function contactsHalfY(contacts) {
  // the contacts' |y| in O: the answer is in the world frame, O is the object group's frame
  objectGroup.updateMatrixWorld(true);
  let half = 0;
  for (const role of Object.keys(contacts)) {
    const p = objectGroup.worldToLocal(new THREE.Vector3().fromArray(contacts[role].point));
    half = Math.max(half, Math.abs(p.y));
  }
  return half;
}

function rolesOf(detail) {
  const roles = {};
  for (const finger of detail.fingers) roles[finger.name] = finger.role;
  return roles;
}

let timer = null;
function scheduleUpdate() {
  clearTimeout(timer);
  timer = setTimeout(update, DEBOUNCE_MS);
}

// --- the table map ---------------------------------------------------------------------------

const VIRIDIS = [
  [68, 1, 84], [72, 40, 120], [62, 74, 137], [49, 104, 142], [38, 130, 142],
  [31, 158, 137], [53, 183, 121], [109, 205, 89], [180, 222, 44], [253, 231, 37],
];

function viridis(t) {
  const x = Math.min(Math.max(t, 0), 1) * (VIRIDIS.length - 1);
  const k = Math.min(Math.floor(x), VIRIDIS.length - 2);
  const f = x - k;
  return VIRIDIS[k].map((c, n) => Math.round(c + f * (VIRIDIS[k + 1][n] - c)));
}

function regionColour(region) {
  // golden-ratio hues: neighbouring region indices get distant colours
  const colour = new THREE.Color().setHSL((region * 0.618034) % 1, 0.55, 0.55);
  return [colour.r, colour.g, colour.b].map((c) => Math.round(255 * c));
}

const MAP_PAD = { left: 34, right: 6, top: 6, bottom: 22 };

function mapWindow(map) {
  // the feasible sizes' bounding box and one cell around it: most of a grid is ungraspable
  let [i1, j0, j1] = [-1, Infinity, -1];
  map.feasible.forEach((row, i) => row.forEach((ok, j) => {
    if (ok) { i1 = Math.max(i1, i); j0 = Math.min(j0, j); j1 = Math.max(j1, j); }
  }));
  if (i1 < 0) return { i0: 0, rows: map.heights.length, j0: 0, cols: map.widths.length };
  const last = (n, k) => Math.min(n - 1, k + 1);
  const first = Math.max(0, j0 - 1);
  return { i0: 0, rows: last(map.heights.length, i1) + 1, j0: first, cols: last(map.widths.length, j1) - first + 1 };
}

function mapGeometry(canvas, map) {
  const window = mapWindow(map);
  const plotW = canvas.width - MAP_PAD.left - MAP_PAD.right;
  const plotH = canvas.height - MAP_PAD.top - MAP_PAD.bottom;
  return { ...window, plotW, plotH, cellW: plotW / window.cols, cellH: plotH / window.rows };
}

function drawMap() {
  const canvas = $("map");
  const context = canvas.getContext("2d");
  context.clearRect(0, 0, canvas.width, canvas.height);
  const map = state.map;
  if (!map || map.heights.length === 0) return;
  const mode = $("map-mode").value;
  const { i0, rows, j0, cols, cellW, cellH, plotW, plotH } = mapGeometry(canvas, map);
  // the plot area in canvas pixels and the grid cells it shows, for whoever clicks a size
  // programmatically (the tests)
  canvas.dataset.plot = [MAP_PAD.left, MAP_PAD.top, plotW, plotH].join(",");
  canvas.dataset.cells = [i0, rows, j0, cols].join(",");
  const qKey = mode === "q" ? "q" : "q_table";
  const shown = (i, j) => map[qKey][i][j] !== null && (mode === "q" ? map.feasible[i][j] : map.table_valid[i][j]);
  // the colour scale spans the Q values shown (the paper's Q is far below 1 on most hands)
  let [qLow, qHigh] = [Infinity, -Infinity];
  map[qKey].forEach((row, i) => row.forEach((value, j) => {
    if (shown(i, j)) { qLow = Math.min(qLow, value); qHigh = Math.max(qHigh, value); }
  }));
  const qScale = (value) => (qHigh > qLow ? (value - qLow) / (qHigh - qLow) : 1);
  for (let i = i0; i < i0 + rows; i++) {
    for (let j = j0; j < j0 + cols; j++) {
      let rgb = [235, 235, 235];  // infeasible: no valid grasp of that size
      if (mode === "region") {
        if (map.region[i][j] !== null) rgb = regionColour(map.region[i][j]);
      } else if (mode === "held") {
        if (map.feasible[i][j]) rgb = [205, 205, 205];
      } else if (shown(i, j)) {
        rgb = viridis(qScale(map[qKey][i][j]));
      }
      context.fillStyle = `rgb(${rgb.join(",")})`;
      // heights up, widths to the right, as the paper's figures
      const x = MAP_PAD.left + (j - j0) * cellW;
      const y = MAP_PAD.top + plotH - (i - i0 + 1) * cellH;
      context.fillRect(Math.floor(x), Math.floor(y), Math.ceil(cellW), Math.ceil(cellH));
    }
  }
  if (mode === "held") {
    for (const check of map.physics) {
      const x = MAP_PAD.left + (check.j - j0 + 0.5) * cellW;
      const y = MAP_PAD.top + plotH - (check.i - i0 + 0.5) * cellH;
      context.fillStyle = check.held ? "#1a9850" : "#d73027";
      context.beginPath();
      context.arc(x, y, Math.max(1.5, Math.min(cellW, cellH) * 0.4), 0, 2 * Math.PI);
      context.fill();
    }
  }
  context.fillStyle = "#333";
  context.font = "11px system-ui, sans-serif";
  if ((mode === "q" || mode === "q_table") && qHigh >= qLow) {
    context.textAlign = "right";
    context.fillText(`Q ${qLow.toFixed(3)} (dark) to ${qHigh.toFixed(3)} (bright)`, canvas.width - MAP_PAD.right - 2, MAP_PAD.top + 12);
    context.textAlign = "left";
  }
  const [w0, w1] = [map.widths[j0], map.widths[j0 + cols - 1]];
  const [h0, h1] = [map.heights[i0], map.heights[i0 + rows - 1]];
  context.fillText(`${(w0 * 1000).toFixed(0)}`, MAP_PAD.left, canvas.height - 8);
  context.textAlign = "right";
  context.fillText(`${(w1 * 1000).toFixed(0)} width, mm`, canvas.width - MAP_PAD.right, canvas.height - 8);
  context.fillText(`${(h0 * 1000).toFixed(0)}`, MAP_PAD.left - 3, MAP_PAD.top + plotH);
  context.fillText(`${(h1 * 1000).toFixed(0)}`, MAP_PAD.left - 3, MAP_PAD.top + 9);
  context.save();
  context.translate(10, MAP_PAD.top + plotH / 2);
  context.rotate(-Math.PI / 2);
  context.textAlign = "center";
  context.fillText("height, mm", 0, 0);
  context.restore();
  context.textAlign = "left";
  drawMapMarker();
}

function drawMapMarker() {
  const map = state.map;
  if (!map || map.heights.length === 0) return;
  const canvas = $("map");
  const context = canvas.getContext("2d");
  const { i0, rows, j0, cols, cellW, cellH, plotH, plotW } = mapGeometry(canvas, map);
  const [w0, w1] = [map.widths[j0], map.widths[j0 + cols - 1]];
  const [h0, h1] = [map.heights[i0], map.heights[i0 + rows - 1]];
  if (!state.marker) return;
  const { width, height } = state.marker;
  const outside = (x, low, high) => x < low - 1e-9 || x > high + 1e-9;
  if (outside(width, w0, w1) || outside(height, h0, h1)) return;  // beyond the map shown
  const x = MAP_PAD.left + cellW / 2 + (w1 > w0 ? (width - w0) / (w1 - w0) : 0) * (plotW - cellW);
  const y = MAP_PAD.top + plotH - cellH / 2 - (h1 > h0 ? (height - h0) / (h1 - h0) : 0) * (plotH - cellH);
  context.strokeStyle = "#000";
  context.lineWidth = 1.5;
  context.strokeRect(x - 4, y - 4, 8, 8);
}

function pickFromMap(event) {
  const map = state.map;
  if (!map || map.heights.length === 0) return;
  const canvas = $("map");
  const rect = canvas.getBoundingClientRect();
  const px = ((event.clientX - rect.left) * canvas.width) / rect.width;
  const py = ((event.clientY - rect.top) * canvas.height) / rect.height;
  const { i0, rows, j0, cols, cellW, cellH, plotH } = mapGeometry(canvas, map);
  const j = j0 + Math.floor((px - MAP_PAD.left) / cellW);
  const i = i0 + Math.floor((MAP_PAD.top + plotH - py) / cellH);
  if (i < i0 || j < j0 || i >= i0 + rows || j >= j0 + cols) return;
  if (state.mode === "box") {
    $("mode").value = "size";
    setMode("size");
  }
  $("height").value = (map.heights[i] * 1000).toFixed(3).replace(/\.?0+$/, "");
  $("width").value = (map.widths[j] * 1000).toFixed(3).replace(/\.?0+$/, "");
  drawMap();
  scheduleUpdate();
}

async function loadMap(version, handSequence) {
  const note = $("map-note");
  if (version === null) {
    note.textContent = "No table set of this grasp type is served for this hand: see GET /hands/{name}.";
    return;
  }
  note.textContent = `Loading table set ${version}…`;
  let map;
  try {
    map = await api(`tables/${version}/map`);
  } catch (error) {
    if (handSequence === state.handSequence) note.textContent = `The map could not be loaded: ${error.message}`;
    return;
  }
  if (handSequence !== state.handSequence) return;  // another hand was chosen meanwhile
  state.map = map;
  const checked = map.physics.length;
  const held = map.physics.filter((c) => c.held).length;
  note.textContent = `Table set ${version}: ${map.heights.length} × ${map.widths.length} sizes` +
    (checked ? `; ${held} of ${checked} checked in MuJoCo held.` : "; no physics checks.") +
    " Click a size to show it.";
  drawMap();
}

// --- start -----------------------------------------------------------------------------------

async function selectHand(name) {
  // the last hand chosen wins: answers for an earlier choice are dropped when they arrive
  const handSequence = ++state.handSequence;
  const detail = await api(`hands/${encodeURIComponent(name)}`);
  if (handSequence !== state.handSequence) return;
  state.hand = name;
  state.detail = detail;
  state.map = null;
  drawMap();
  await Promise.all([loadMap(mapVersion(detail), handSequence), update()]);
}

async function start() {
  resize();
  const hands = await api("hands");
  const select = $("hand");
  for (const hand of hands) {
    const option = document.createElement("option");
    option.value = hand.name;
    option.textContent = hand.active_table_version === null ? `${hand.name} (no table)` : hand.name;
    select.append(option);
  }
  // ?hand= wins; else the service's default hand (that of requests naming none), else the
  // first hand served, else the first hand
  const params = new URLSearchParams(window.location.search);
  const served = hands.find((h) => h.active_table_version !== null);
  const chosen = params.get("hand") ?? (hands.find((h) => h.default) ?? served ?? hands[0])?.name;
  if (!chosen) {
    setMessage("The service knows no hand.", true);
    return;
  }
  select.value = chosen;
  for (const key of ["height", "width", "sx", "sy", "sz", "pz", "mode", "grasp-type"]) {
    if (params.has(key)) $(key).value = params.get(key);
  }
  select.addEventListener("change", () => selectHand(select.value).catch((error) => {
    setMessage(`Hand ${select.value}: ${error.message}`, true);
  }));
  const inputs = [
    "height", "width", "method", "posture", "px", "py", "pz", "roll", "pitch", "yaw",
    "sx", "sy", "sz", "support", "support-z", "candidate",
  ];
  for (const id of inputs) $(id).addEventListener("input", scheduleUpdate);
  for (const id of ["px", "py", "pz"]) $(id).addEventListener("input", followObject);
  $("mode").addEventListener("input", () => {
    setMode($("mode").value);
    scheduleUpdate();
  });
  setMode($("mode").value);
  $("inputs").addEventListener("submit", (event) => event.preventDefault());
  $("show-hand").addEventListener("change", () => {
    handGroup.visible = $("show-hand").checked;
    render();
  });
  $("map-mode").addEventListener("change", drawMap);
  $("grasp-type").addEventListener("change", () => selectHand(state.hand).catch((error) => {
    setMessage(`Grasp type ${graspType()}: ${error.message}`, true);
  }));
  $("map").addEventListener("click", pickFromMap);
  await selectHand(chosen);
}

function lookAt() {
  // the box's centre, or O's origin a little above the grasp plane, in the world
  const offset = state.mode === "box" ? 0 : 0.055;
  return new THREE.Vector3(number("px") * MM, number("py") * MM, number("pz") * MM + offset);
}

function followObject() {
  // the camera moves with the object, keeping the user's view of it
  const target = lookAt();
  camera.position.add(target.clone().sub(controls.target));
  controls.target.copy(target);
  controls.update();
}

function setMode(mode) {
  // a box is taken from the active table (POST /grasp/box); its pose is the box centre's
  state.mode = mode;
  $("size-inputs").hidden = mode === "box";
  $("box-inputs").hidden = mode !== "box";
  $("method").disabled = mode === "box";
  const target = lookAt();
  controls.target.copy(target);
  camera.position.copy(target).add(CAMERA_OFFSET.clone().multiplyScalar(mode === "box" ? 1.2 : 1));
  controls.update();
  $("pose-legend").textContent = mode === "box"
    ? "Box pose in the world (its centre and axes)"
    : "Object pose in the world (O at the grasp plane)";
}

function fail(error) {
  setMessage(`The viewer could not start: ${error.message}`, true);
  sceneBox.dataset.state = "failed";
}

start().catch(fail);

// viewplan's plan viewer: the mesh coloured by how many selected views see each face, the selected
// cameras as labelled frusta, the candidates, the tour and its flights, a replay of the plan, and its
// figures. Everything it shows comes from the page's data block; it loads nothing from the network.
import * as THREE from "three";
import { OrbitControls } from "three/examples/jsm/controls/OrbitControls.js";
import { coverageAfter, faceTables, readData } from "./data.js";

// Colour-blind-safe colours: viridis for the number of selected views seeing a face, Okabe-Ito for
// the rest; coverable faces no selected view sees are vermillion.
const UNSEEN = new THREE.Color("#d55e00");
const COUNTS = ["#fde725", "#7ad151", "#22a884", "#2a788e", "#414487", "#440154"].map((c) => new THREE.Color(c));
const NOT_YET = new THREE.Color("#bbbbbb");
const NO_CANDIDATE = new THREE.Color("#666666");
const LIT = new THREE.Color("#cc79a7");
const FLIGHTS = ["#e69f00", "#009e73", "#0072b2", "#56b4e9", "#f0e442", "#000000"];
const FRUSTUM = new THREE.Color("#444444");
const HIGHLIGHT = new THREE.Color("#cc79a7");

const data = readData(document.getElementById("viewplan-data"));
const tables = faceTables(data);
const state = { highlighted: null, replay: data.views.length, faceClicked: null };

const canvas = document.getElementById("view");
const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio);
const scene = new THREE.Scene();
scene.background = new THREE.Color("#ffffff");
const radius = data.object.radius;
const camera = new THREE.PerspectiveCamera(45, 1, radius / 100, radius * 1000);
const up = new THREE.Vector3(...data.up);
camera.up.copy(up);
const controls = new OrbitControls(camera, canvas);

// The mesh, one vertex per face corner so that each face takes its own colour.
const n = tables.n;
const corner = new Float32Array(9 * n);
for (let f = 0; f < n; f++) {
  for (let j = 0; j < 3; j++) {
    const v = data.faces[3 * f + j];
    corner.set(data.positions.subarray(3 * v, 3 * v + 3), 9 * f + 3 * j);
  }
}
const geometry = new THREE.BufferGeometry();
geometry.setAttribute("position", new THREE.BufferAttribute(corner, 3));
const colours = new Float32Array(9 * n);
geometry.setAttribute("color", new THREE.BufferAttribute(colours, 3));
geometry.computeVertexNormals();
const surface = new THREE.Mesh(geometry, new THREE.MeshLambertMaterial({ vertexColors: true, side: THREE.DoubleSide }));
scene.add(surface);
scene.add(new THREE.HemisphereLight(0xffffff, 0x666666, 2.2));
const sun = new THREE.DirectionalLight(0xffffff, 1.2);
scene.add(sun);

function paint() {
  const { covered } = coverageAfter(data, tables, state.replay);
  const lit = new Set();
  if (state.highlighted !== null) {
    const k = data.views.indexOf(state.highlighted);
    for (let i = data.viewOffsets[k]; i < data.viewOffsets[k + 1]; i++) lit.add(data.viewFaces[i]);
  }
  const c = new THREE.Color();
  for (let f = 0; f < n; f++) {
    if (lit.has(f)) c.copy(LIT);
    else if (!data.coverable[f]) c.copy(NO_CANDIDATE);
    else if (!covered[f]) c.copy(tables.count[f] === 0 ? UNSEEN : NOT_YET);
    else c.copy(COUNTS[Math.min(tables.count[f], COUNTS.length) - 1]);
    for (let j = 0; j < 3; j++) c.toArray(colours, 9 * f + 3 * j);
  }
  geometry.attributes.color.needsUpdate = true;
  draw();
}

// Selected cameras as frusta (a pyramid to a quarter of the object's radius), labelled by view id.
const frusta = new Map();
const labels = document.getElementById("labels");
const depth = radius / 4;
for (const pose of data.view_poses) {
  const o = new THREE.Vector3(...pose.position);
  const fwd = new THREE.Vector3(...pose.forward).normalize();
  const top = new THREE.Vector3(...pose.up).normalize();
  const right = new THREE.Vector3().crossVectors(fwd, top).normalize();
  const h = depth * Math.tan((pose.yfov_deg * Math.PI) / 360);
  const w = h * data.image.width / data.image.height;
  const corners = [[-1, -1], [1, -1], [1, 1], [-1, 1]].map(([x, y]) =>
    o.clone().addScaledVector(fwd, depth).addScaledVector(right, x * w).addScaledVector(top, y * h));
  const points = [];
  for (let i = 0; i < 4; i++) points.push(o, corners[i], corners[i], corners[(i + 1) % 4]);
  const lines = new THREE.LineSegments(new THREE.BufferGeometry().setFromPoints(points),
    new THREE.LineBasicMaterial({ color: FRUSTUM.clone() }));
  scene.add(lines);
  const label = document.createElement("div");
  label.className = "label";
  label.textContent = String(pose.view);
  label.dataset.view = String(pose.view);
  label.addEventListener("click", () => select(pose.view));
  labels.appendChild(label);
  frusta.set(pose.view, { lines, label, origin: o });
}

// Candidates as small points; the tour's flights, the take-off and the safety volume.
const candidates = new THREE.Points(new THREE.BufferGeometry().setAttribute("position",
  new THREE.BufferAttribute(data.candidates, 3)), new THREE.PointsMaterial({ color: 0x888888, size: radius / 80 }));
candidates.visible = false;
scene.add(candidates);
const tourGroup = new THREE.Group();
for (const leg of data.tour ? data.tour.legs : []) {
  const colour = FLIGHTS[(leg.flight - 1) % FLIGHTS.length];
  const pts = leg.path.map((p) => new THREE.Vector3(...p));
  tourGroup.add(new THREE.Line(new THREE.BufferGeometry().setFromPoints(pts), new THREE.LineBasicMaterial({ color: colour })));
}
if (data.tour && data.tour.start) {
  const takeoff = new THREE.Mesh(new THREE.SphereGeometry(radius / 30), new THREE.MeshBasicMaterial({ color: 0x000000 }));
  takeoff.position.set(...data.tour.start);
  tourGroup.add(takeoff);
}
scene.add(tourGroup);
const safety = new THREE.Mesh(new THREE.SphereGeometry(data.tour ? data.tour.safe_radius : radius, 32, 16),
  new THREE.MeshBasicMaterial({ color: 0x0072b2, wireframe: true, transparent: true, opacity: 0.15 }));
safety.position.set(...data.object.center);
safety.visible = false;
scene.add(safety);

function select(view) {
  state.highlighted = state.highlighted === view ? null : view;
  for (const [id, f] of frusta) {
    f.lines.material.color.copy(id === state.highlighted ? HIGHLIGHT : FRUSTUM);
    f.label.classList.toggle("on", id === state.highlighted);
  }
  paint();
  document.getElementById("picked").textContent = state.highlighted === null ? "" :
    `view ${state.highlighted}: ${faceCountOf(state.highlighted)} faces`;
}

function faceCountOf(view) {
  const k = data.views.indexOf(view);
  return data.viewOffsets[k + 1] - data.viewOffsets[k];
}

function setReplay(k) {
  state.replay = k;
  const { coverage } = coverageAfter(data, tables, k);
  document.getElementById("replay-views").textContent = `${k} of ${data.views.length} views`;
  document.getElementById("replay-coverage").textContent = `${(100 * coverage).toFixed(1)}%`;
  document.getElementById("replay-coverage").dataset.value = String(coverage);
  paint();
}

// Clicking a face names the selected views that see it.
const ray = new THREE.Raycaster();
canvas.addEventListener("click", (event) => {
  const r = canvas.getBoundingClientRect();
  ray.setFromCamera(new THREE.Vector2(((event.clientX - r.left) / r.width) * 2 - 1,
    -((event.clientY - r.top) / r.height) * 2 + 1), camera);
  const hit = ray.intersectObject(surface)[0];
  if (!hit) return;
  state.faceClicked = hit.faceIndex;
  const views = tables.seenBy[hit.faceIndex].map((k) => data.views[k]);
  document.getElementById("picked").textContent = `face ${hit.faceIndex}: seen by ` +
    (views.length ? `view${views.length > 1 ? "s" : ""} ${views.join(", ")}` : "no selected view");
});

function figures() {
  const rows = [["method", data.method], ["faces", n], ["views", data.views.length],
    ["candidates", data.n_candidates], ["coverage", `${(100 * data.coverage).toFixed(3)}%`], ["RCC", data.rcc]];
  if (data.lower_bound !== undefined && data.lower_bound !== null) rows.push(["lower bound", data.lower_bound], ["gap", data.gap]);
  if (data.tour) rows.push(["tour length", data.tour.length.toFixed(2)], ["flights", data.tour.flights]);
  const table = document.getElementById("figures");
  for (const [k, v] of rows) {
    const tr = table.insertRow();
    tr.insertCell().textContent = k;
    const cell = tr.insertCell();
    cell.textContent = String(v);
    cell.id = `figure-${k.replace(/ /g, "-")}`;
  }
  const list = document.getElementById("view-list");
  for (const view of data.views) {
    const b = document.createElement("button");
    b.textContent = String(view);
    b.dataset.view = String(view);
    b.addEventListener("click", () => select(view));
    list.appendChild(b);
  }
  const legend = document.getElementById("legend");
  const entries = [[UNSEEN, "seen by no selected view"], [NO_CANDIDATE, "seen by no candidate"], ...COUNTS.map((c, i) =>
    [c, i + 1 < COUNTS.length ? `${i + 1} view${i ? "s" : ""}` : `${i + 1} or more`]), [NOT_YET, "not yet (replay)"], [LIT, "seen by the picked view"]];
  for (const [colour, text] of entries) {
    const item = document.createElement("div");
    item.innerHTML = `<span class="swatch" style="background:#${colour.getHexString()}"></span>`;
    item.append(text);
    legend.appendChild(item);
  }
  const slider = document.getElementById("replay");
  slider.max = String(data.views.length);
  slider.value = slider.max;
  slider.addEventListener("input", () => setReplay(Number(slider.value)));
  for (const [id, object] of [["show-candidates", candidates], ["show-tour", tourGroup], ["show-safety", safety]]) {
    const box = document.getElementById(id);
    box.checked = object.visible;
    box.addEventListener("change", () => { object.visible = box.checked; });
  }
}

// The first view frames the object, the selected cameras and the tour: a sphere of radius R fits a
// 45 degree field of view from 2.6 R.
function frame() {
  const center = new THREE.Vector3(...data.object.center);
  let reach = radius;
  for (const f of frusta.values()) reach = Math.max(reach, f.origin.distanceTo(center) + depth);
  if (data.tour) for (const leg of data.tour.legs) for (const p of leg.path) reach = Math.max(reach, Math.hypot(...p));
  const side = new THREE.Vector3(1, 0, 0);
  if (Math.abs(side.dot(up)) > 0.9) side.set(0, 1, 0);
  camera.position.copy(center).addScaledVector(side.addScaledVector(up, 0.45).normalize(), 2.6 * reach);
  controls.target.copy(center);
  controls.update();
}

function resize() {
  const w = canvas.clientWidth, h = canvas.clientHeight;
  renderer.setSize(w, h, false);
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
}

const projected = new THREE.Vector3();
function draw() {
  sun.position.copy(camera.position);
  renderer.render(scene, camera);
  const w = canvas.clientWidth, h = canvas.clientHeight;
  for (const f of frusta.values()) {
    projected.copy(f.origin).project(camera);
    const behind = projected.z > 1;
    f.label.style.display = behind ? "none" : "";
    f.label.style.transform = `translate(${((projected.x + 1) / 2) * w}px, ${((1 - projected.y) / 2) * h}px)`;
  }
}

figures();
frame();
resize();
setReplay(data.views.length);
window.addEventListener("resize", () => { resize(); draw(); });
controls.addEventListener("change", draw);
draw();
document.body.dataset.ready = "1";
// For scripts and tests: the viewer's state and actions.
window.viewplanViewer = { state, select, setReplay, draw, faceCount: n, viewCount: data.views.length };

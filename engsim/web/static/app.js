// engsim serve: the page. An ES module, no build step; three.js (vendored) draws the 3D view.
// Every request carries the token (Authorization: Bearer; ?token= where a header cannot be set:
// EventSource, downloads). The tab's id is kept in the page's URL.

const TOKEN = document.querySelector('meta[name="engsim-token"]').content;
const TAB = document.querySelector('meta[name="engsim-tab"]').content;
const DEBOUNCE_MS = 40;  // typing pauses longer than this; the answer then comes within 100 ms of the edit
const FRAME_MS = 33;
/** The fields whose edit renames fields (a body's or mount's name, a mount's bodies). */
const RENAMES = /\.(name|between)$/;
const $ = (sel, root = document) => root.querySelector(sel);

history.replaceState(null, "", `/?token=${encodeURIComponent(TOKEN)}&tab=${encodeURIComponent(TAB)}`);

const state = {
  fields: [], bodies: [], mounts: [], solution: null, scene: null, mode: 0,
  seq: 0, shown: 0, timers: new Map(), queue: Promise.resolve(), file: "model.toml",
};

// ------------------------------------------------------------------ HTTP
class ApiError extends Error {
  constructor(status, message, field) { super(message); this.status = status; this.field = field; }
}

function url(path, params = {}) {
  const u = new URL(path, location.origin);
  for (const [k, v] of Object.entries(params)) if (v !== undefined && v !== null) u.searchParams.set(k, v);
  return u.pathname + u.search;
}

async function api(method, path, params = {}, body = undefined, as = "json") {
  const headers = { Authorization: `Bearer ${TOKEN}` };
  let payload;
  if (body !== undefined) {
    if (typeof body === "string") { payload = body; headers["Content-Type"] = "text/plain; charset=utf-8"; }
    else { payload = JSON.stringify(body); headers["Content-Type"] = "application/json"; }
  }
  let resp;
  try {
    resp = await fetch(url(path, params), { method, headers, body: payload, cache: "no-store" });
  } catch (exc) {
    throw new ApiError(0, `the server does not answer (${exc.message}): is engsim serve still running?`, null);
  }
  if (!resp.ok) {
    let message = `${resp.status} ${resp.statusText}`, field = null;
    try { const j = await resp.json(); message = j.error || message; field = j.field ?? null; } catch (_) { /* not JSON */ }
    throw new ApiError(resp.status, message, field);
  }
  return as === "text" ? resp.text() : resp.json();
}

const tabParams = (extra = {}) => ({ tab: TAB, ...extra });

function setStatus(text, kind = "") {
  const el = $("#status");
  el.textContent = text;
  el.className = `status ${kind}`;
}

// ------------------------------------------------------------------ formatting
function fmt(v, digits = 4) {
  if (v === null || v === undefined || Number.isNaN(v)) return "—";
  if (typeof v !== "number") return String(v);
  if (v === 0) return "0";
  const a = Math.abs(v);
  if (a >= 1e6 || a < 1e-3) return v.toExponential(digits - 1);
  return Number(v.toPrecision(digits)).toString();
}

/** The frequency as printed in the table: 10 significant digits (at least 7 are pinned). */
const fmtHz = (f) => f.toPrecision(10);

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null || v === false) continue;
    if (k === "class") e.className = v;
    else if (k === "style") e.style.cssText = v;
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else if (k === "dataset") Object.assign(e.dataset, v);
    else e.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children.flat()) if (c !== null && c !== undefined) e.append(c instanceof Node ? c : String(c));
  return e;
}

/** The HTML report's heat colour of a kinetic-energy share (engsim.report.html.page.heat_table). */
function heatStyle(percent, dominant) {
  const a = Math.min(Math.max(Number(percent), 0), 100) / 100;
  const bg = a > 0.005 ? `rgba(11,92,173,${(0.08 + 0.85 * a).toFixed(3)})` : "transparent";
  const fg = a > 0.55 ? "#fff" : "inherit";
  const ring = dominant ? ";outline:2px solid #cf222e;outline-offset:-2px" : "";
  return `background:${bg};color:${fg}${ring}`;
}

// ------------------------------------------------------------------ the model's tables
function fieldInput(f) {
  const isText = typeof f.value === "string";
  const input = el("input", {
    name: f.name, value: f.value === null ? "" : String(f.value), class: isText ? "text" : null,
    title: `${f.name}${f.unit ? ` (${f.unit})` : ""}`, spellcheck: "false", autocomplete: "off",
    dataset: { unit: f.unit || "" }, "aria-label": `${f.item ? `${f.item} ` : ""}${f.label}`,
  });
  // a name or a pair of bodies is applied when left (renaming re-draws the tables); numbers as typed
  if (RENAMES.test(f.name)) input.addEventListener("change", () => flushEdit(input));
  else input.addEventListener("input", () => scheduleEdit(input));
  input.addEventListener("keydown", (ev) => {
    if (ev.key === "Enter") { if (RENAMES.test(f.name)) input.blur(); else flushEdit(input); }
  });
  return el("span", { class: "field" }, input, el("span", { class: "field-error", dataset: { field: f.name } }));
}

function renderFields() {
  const byGroup = { model: [], bodies: new Map(), mounts: new Map() };
  for (const f of state.fields) {
    if (f.group === "model" || !f.item) { byGroup.model.push(f); continue; }
    const m = f.group === "mounts" ? byGroup.mounts : byGroup.bodies;
    if (!m.has(f.item)) m.set(f.item, []);
    m.get(f.item).push(f);
  }
  const labelled = (f) => `${f.label}${f.unit ? ` (${f.unit})` : ""}`;
  // model-wide fields
  $("#model-fields").replaceChildren(el("table", { class: "fields" }, el("tbody", {},
    byGroup.model.map((f) => el("tr", {}, el("td", { class: "label" }, labelled(f)), el("td", {}, fieldInput(f)))))));
  // bodies: one table each, a row per quantity ("cg": x, y, z; "inertia": xx ... yz)
  $("#bodies").replaceChildren(...[...byGroup.bodies].map(([body, fs]) => {
    const rows = new Map();
    for (const f of fs) {
      const cut = f.label.lastIndexOf(" ");
      const key = cut < 0 ? f.label : f.label.slice(0, cut), part = cut < 0 ? "" : f.label.slice(cut + 1);
      if (!rows.has(key)) rows.set(key, { unit: f.unit, cells: [] });
      rows.get(key).cells.push(el("span", { class: "part" }, part ? el("span", { class: "muted" }, part) : null, fieldInput(f)));
    }
    return el("div", { class: "body" }, el("h3", {}, body),
      el("table", { class: "fields", id: `body-${body}` }, el("tbody", {}, [...rows].map(([key, r]) =>
        el("tr", {}, el("td", { class: "label" }, `${key.replaceAll("_", " ")}${r.unit ? ` (${r.unit})` : ""}`),
          el("td", {}, r.cells))))));
  }));
  // mounts: a row each, a column per entry
  const cols = [], units = new Map();
  for (const fs of byGroup.mounts.values()) for (const f of fs) {
    if (!cols.includes(f.label)) { cols.push(f.label); units.set(f.label, f.unit); }
  }
  const head = el("tr", {}, el("th", {}, ""), cols.map((c) => el("th", {}, c, units.get(c) ? el("br") : null,
    units.get(c) ? el("span", { class: "muted" }, units.get(c)) : null)));
  const rows = [...byGroup.mounts].map(([mount, fs]) => {
    const byLabel = new Map(fs.map((f) => [f.label, f]));
    return el("tr", { dataset: { mount } },
      el("td", {},
        el("button", { type: "button", class: "small", title: `duplicate ${mount}`, dataset: { action: "duplicate", mount },
          onclick: () => mountAction("duplicate", mount) }, "dup"),
        " ",
        el("button", { type: "button", class: "small", title: `remove ${mount}`, dataset: { action: "remove", mount },
          onclick: () => mountAction("remove", mount) }, "×")),
      cols.map((c) => el("td", {}, byLabel.has(c) ? fieldInput(byLabel.get(c)) : "")));
  });
  $("#mounts").replaceChildren(el("table", { class: "mounts", id: "mount-table" }, el("thead", {}, head), el("tbody", {}, rows)));
}

async function loadFields() {
  const f = await api("GET", "/api/fields", tabParams());
  state.fields = f.fields; state.bodies = f.bodies; state.mounts = f.mounts;
  if (f.file) { state.file = f.file; if (!$("#file-name").dataset.touched) $("#file-name").value = f.file; }
  renderFields();
}

// ------------------------------------------------------------------ edits
function showFieldError(name, message) {
  const input = document.querySelector(`input[name="${CSS.escape(name)}"]`);
  const box = document.querySelector(`.field-error[data-field="${CSS.escape(name)}"]`);
  if (input) input.classList.toggle("invalid", Boolean(message));
  if (box) box.textContent = message || "";
}

function scheduleEdit(input) {
  clearTimeout(state.timers.get(input.name));
  state.timers.set(input.name, setTimeout(() => flushEdit(input), DEBOUNCE_MS));
}

function flushEdit(input) {
  clearTimeout(state.timers.get(input.name));
  state.timers.delete(input.name);
  const name = input.name, value = input.value;
  enqueue(async () => {
    const answer = await api("POST", "/api/edit", tabParams(), { name, value });
    showFieldError(name, "");
    return { answer, refresh: RENAMES.test(name) };
  }, name);
}

/** Requests that change the model run one after another, in the order typed. */
function enqueue(work, field = null) {
  const seq = ++state.seq;
  setStatus("solving…");
  state.queue = state.queue.then(async () => {
    const t0 = performance.now();
    try {
      const { answer, refresh } = await work();
      if (refresh) await loadFields();
      if (answer && answer.solution) show(answer, seq, performance.now() - t0);
      else setStatus("ok", "ok");
    } catch (exc) {
      if (exc instanceof ApiError && (exc.field || field) && exc.status === 400) {
        showFieldError(exc.field || field, exc.message);
        document.body.dataset.errors = String(Number(document.body.dataset.errors || 0) + 1);
        setStatus(`not applied: ${exc.message}`, "error");
      } else {
        setStatus(exc.message, "error");
      }
    }
  });
  return state.queue;
}

function mountAction(action, mount) {
  enqueue(async () => ({ answer: await api("POST", "/api/mount", tabParams(), { action, mount }), refresh: true }));
}

function show(answer, seq, ms) {
  if (seq < state.shown) return;  // a later answer is already shown
  state.shown = seq;
  state.solution = answer.solution;
  document.body.dataset.answers = String(Number(document.body.dataset.answers || 0) + 1);
  if (answer.scene) state.scene = answer.scene;
  renderResults();
  if (answer.scene) view.setScene(answer.scene, state.mode);
  setStatus(`solved (${state.solution.frequencies_hz.length} modes, ${Math.round(ms)} ms)`, "ok");
  loadFrf();
}

// ------------------------------------------------------------------ results
function renderResults() {
  const s = state.solution;
  $("#title").textContent = s.title || "";
  const nModes = s.frequencies_hz.length;
  if (state.mode >= nModes) state.mode = 0;
  // frequencies
  const tbody = $("#frequencies tbody");
  tbody.replaceChildren(...s.frequencies_hz.map((f, i) => {
    const n = i + 1, dom = (s.dominant_dof || [])[i] || {};
    return el("tr", { class: i === state.mode ? "selected" : null, dataset: { mode: n }, onclick: () => selectMode(i) },
      el("td", { class: "n", dataset: { mode: n } }, n),
      el("td", { class: "n frequency", dataset: { mode: n, hz: String(f) } }, fmtHz(f)),
      el("td", { dataset: { mode: n } }, dom.dof ?? "—"),
      el("td", { class: "n", dataset: { mode: n }, style: heatStyle(dom.percent ?? 0, false) }, fmt(dom.percent, 3)));
  }));
  // mode selector
  const sel = $("#mode-select");
  sel.replaceChildren(...s.frequencies_hz.map((f, i) => el("option", { value: i }, `${i + 1}: ${f.toPrecision(4)} Hz`)));
  sel.value = String(state.mode);
  // kinetic energy
  const names = s.dof_names || s.dof_order;
  const ke = s.kinetic_energy_percent || [];
  $("#kinetic-energy").replaceChildren(
    el("thead", {}, el("tr", {}, el("th", {}, "mode"), names.map((d) => el("th", {}, d)))),
    el("tbody", {}, ke.map((row, i) => {
      let dom = 0;
      row.forEach((v, j) => { if (v > row[dom]) dom = j; });
      return el("tr", { dataset: { mode: i + 1 } }, el("td", {}, `${i + 1} (${s.frequencies_hz[i].toPrecision(4)} Hz)`),
        row.map((v, j) => el("td", { class: "n", dataset: { v: String(v) }, style: heatStyle(v, j === dom) }, v.toFixed(1))));
    })));
  renderTra(s);
  renderStatics(s);
}

function vec(v, digits = 4) { return v ? `[${v.map((x) => fmt(x, digits)).join(", ")}]` : "—"; }

function renderTra(s) {
  const tra = s.torque_roll_axis || {}, etra = s.elastic_torque_roll_axis || {}, ec = s.elastic_center || {};
  const proj = s.tra_etra_projected_angles_deg || {};
  const items = [
    ["TRA direction", `${vec(tra.direction)} through the ${tra.through || "C.G."}`],
    ["eTRA direction", vec(etra.direction)],
    ["eTRA point (m)", vec(etra.point)],
    ["eTRA distance from the C.G. (m)", fmt(etra.cg_distance_m)],
    ["angle TRA–eTRA (deg)", fmt(s.tra_etra_angle_deg)],
    ["projected angles (deg)", Object.entries(proj).map(([k, v]) => `${k} ${fmt(v)}`).join(", ") || "—"],
    ["elastic center (m)", vec(ec.point)],
  ];
  $("#tra").replaceChildren(el("dl", { class: "kv", id: "tra-values" }, items.flatMap(([k, v]) => [el("dt", {}, k), el("dd", {}, v)])));
}

/** The static force of mount i (N, global axes): its static rates (its static_rates, else dynamic / ratio)
 * along its P, Q, R axes times its deflection's components along them; null where the rates are not plain
 * N/m fields (rates from a table, other units). */
function staticForce(s, i) {
  const name = s.mount_names[i];
  const mount = state.scene && state.scene.mounts.find((m) => m.name === name);
  const d = s.static_deflection && s.static_deflection.mounts[i];
  const ratio = (s.static_deflection.mount_ratios || [])[i] || 1;
  if (!mount || !d) return null;
  const f = [0, 0, 0];
  const entries = ["compression", "lateral", "fore_aft"];
  for (let k = 0; k < 3; k++) {
    const fixed = state.fields.find((x) => x.name === `${name}.static_rates.${entries[k]}`);
    const field = fixed || state.fields.find((x) => x.name === `${name}.rates.${entries[k]}`);
    if (!field || field.unit !== "N/m" || typeof field.value !== "number") return null;
    const rate = fixed ? field.value : field.value / ratio;
    const a = mount.axes[k], along = a[0] * d[0] + a[1] * d[1] + a[2] * d[2];
    for (let j = 0; j < 3; j++) f[j] += rate * along * a[j];
  }
  return f;
}

function renderStatics(s) {
  const sd = s.static_deflection || {};
  const bodyRows = (s.bodies || []).map((b) => el("tr", {}, el("td", {}, b.name),
    (b.static_deflection || []).map((v, j) => el("td", { class: "n" }, j < 3 ? fmt(v * 1000, 4) : fmt(v * 1000, 4)))));
  const mf = (s.mount_forces || [])[state.mode] || [];
  const mountRows = (s.mount_names || []).map((m, i) => {
    const d = (sd.mounts || [])[i] || [], f = staticForce(s, i), r = mf[i];
    return el("tr", { dataset: { mount: m } }, el("td", {}, m),
      d.map((v) => el("td", { class: "n" }, fmt(v * 1000, 4))),
      (f || [null, null, null]).map((v, j) => el("td", { class: "n force", dataset: { axis: "xyz"[j], v: v === null ? "" : String(v) } }, fmt(v, 4))),
      el("td", { class: "n" }, r ? fmt(r[3], 3) : "—"));
  });
  $("#statics").replaceChildren(
    el("p", { class: "note" }, `under gravity at the static rates (dynamic rates / ratio ${fmt(sd.ratio)}); mm and mrad`),
    el("div", { class: "scroll" }, el("table", { id: "static-bodies" },
      el("thead", {}, el("tr", {}, el("th", {}, "body"), ["X", "Y", "Z", "θX", "θY", "θZ"].map((h) => el("th", {}, h)))),
      el("tbody", {}, bodyRows))),
    el("div", { class: "scroll" }, el("table", { id: "mount-forces" },
      el("thead", {}, el("tr", {}, el("th", {}, "mount"), ["dx (mm)", "dy (mm)", "dz (mm)", "Fx (N)", "Fy (N)", "Fz (N)"]
        .map((h) => el("th", {}, h)), el("th", {}, `mode ${state.mode + 1} force (normalized)`))),
      el("tbody", {}, mountRows))));
}

function selectMode(i) {
  state.mode = i;
  document.querySelectorAll("#frequencies tbody tr").forEach((tr, j) => tr.classList.toggle("selected", j === i));
  $("#mode-select").value = String(i);
  if (state.solution) renderStatics(state.solution);
  view.setMode(i);
}

// ------------------------------------------------------------------ forced response (SVG)
let frfSeq = 0;
async function loadFrf() {
  const seq = ++frfSeq;
  let data;
  try { data = await api("GET", "/api/frf", tabParams()); } catch (exc) { $("#frf").replaceChildren(); return; }
  if (seq === frfSeq) drawFrf(data);
}

function drawFrf(data) {
  const svg = $("#frf"), NS = "http://www.w3.org/2000/svg";
  const W = 640, H = 260, L = 56, R = 12, T = 12, B = 34;
  const mk = (tag, attrs, text) => {
    const e = document.createElementNS(NS, tag);
    for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
    if (text !== undefined) e.textContent = text;
    return e;
  };
  const f = data.frequencies_hz || [], series = data.series || [];
  svg.replaceChildren();
  if (!f.length || !series.length) return;
  const all = series.flatMap((s) => s.values).filter((v) => Number.isFinite(v) && v > 0);
  const logY = all.length > 0 && all.length === series.reduce((n, s) => n + s.values.length, 0);
  const yv = (v) => (logY ? Math.log10(v) : v);
  let lo = Math.min(...series.flatMap((s) => s.values.map(yv))), hi = Math.max(...series.flatMap((s) => s.values.map(yv)));
  if (!(hi > lo)) { hi = lo + 1; }
  const x0 = f[0], x1 = f[f.length - 1];
  const X = (x) => L + ((x - x0) / (x1 - x0 || 1)) * (W - L - R);
  const Y = (v) => T + (1 - (yv(v) - lo) / (hi - lo)) * (H - T - B);
  for (let k = 0; k <= 5; k++) {
    const x = x0 + (k / 5) * (x1 - x0);
    svg.append(mk("line", { class: "grid", x1: X(x), x2: X(x), y1: T, y2: H - B }));
    svg.append(mk("text", { x: X(x), y: H - B + 14, "text-anchor": "middle" }, x.toFixed(1)));
  }
  const yTicks = [];
  if (logY && hi - lo >= 1) {  // decades
    const step = Math.max(1, Math.ceil((hi - lo) / 6));
    for (let k = Math.ceil(lo); k <= Math.floor(hi); k += step) yTicks.push([k, `1e${k}`]);
  } else {
    for (let k = 0; k <= 4; k++) {
      const yy = lo + (k / 4) * (hi - lo);
      yTicks.push([yy, logY ? fmt(10 ** yy, 3) : fmt(yy, 3)]);
    }
  }
  for (const [yy, label] of yTicks) {
    const py = T + (1 - (yy - lo) / (hi - lo)) * (H - T - B);
    svg.append(mk("line", { class: "grid", x1: L, x2: W - R, y1: py, y2: py }));
    svg.append(mk("text", { x: L - 4, y: py + 4, "text-anchor": "end" }, label));
  }
  if (state.solution) for (const fn of state.solution.frequencies_hz) {
    if (fn >= x0 && fn <= x1) svg.append(mk("line", { x1: X(fn), x2: X(fn), y1: T, y2: H - B, stroke: "#cf222e",
      "stroke-dasharray": "2 3", "stroke-width": 0.8 }));
  }
  svg.append(mk("line", { class: "axis", x1: L, x2: W - R, y1: H - B, y2: H - B }));
  svg.append(mk("line", { class: "axis", x1: L, x2: L, y1: T, y2: H - B }));
  svg.append(mk("text", { x: (L + W - R) / 2, y: H - 4, "text-anchor": "middle" }, "frequency (Hz)"));
  const caption = data.title || data.load || data.caption;
  $("#frf-caption").textContent = caption ? String(caption) : "amplitude per unit load (each curve's unit in its label); dotted: the natural frequencies";
  const colours = ["#0b5cad", "#1a7f37", "#bf8700", "#8250df", "#cf222e", "#57606a"];
  series.forEach((s, k) => {
    const pts = s.values.map((v, i) => `${X(f[i]).toFixed(1)},${Y(v).toFixed(1)}`).join(" ");
    svg.append(mk("polyline", { points: pts, fill: "none", stroke: colours[k % colours.length], "stroke-width": 1.5 }));
    svg.append(mk("text", { x: W - R - 4, y: T + 12 + 13 * k, "text-anchor": "end", fill: colours[k % colours.length] }, s.label));
  });
}

// ------------------------------------------------------------------ 3D view
const view = {
  THREE: null, renderer: null, scene: null, camera: null, controls: null, groups: new Map(), data: null, mode: 0,
  t0: performance.now(),

  async init() {
    const canvas = $("#view");
    try {
      this.THREE = await import("three");
      const { OrbitControls } = await import("three/orbit");
      const T = this.THREE;
      this.renderer = new T.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
      this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
      this.renderer.setClearColor(0xfbfcfd, 1);
      this.camera = new T.PerspectiveCamera(40, 1, 0.001, 1000);
      this.controls = new OrbitControls(this.camera, canvas);
      this.controls.enableDamping = true;
      this.controls.addEventListener("change", () => { this.dirty = true; });
      for (const id of ["#animate", "#amplification"]) $(id).addEventListener("input", () => { this.dirty = true; });
      this.resize();
      new ResizeObserver(() => this.resize()).observe(canvas);
      const loop = () => { this.frame(); requestAnimationFrame(loop); };
      requestAnimationFrame(loop);
    } catch (exc) {
      this.renderer = null;
      $("#view-message").textContent = `no 3D view: ${exc.message}`;
    }
  },

  resize() {
    if (!this.renderer) return;
    const c = this.renderer.domElement, w = c.clientWidth || 640, h = c.clientHeight || 420;
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.dirty = true;
  },

  setScene(data, mode) {
    if (!this.renderer) return;
    const T = this.THREE, first = this.data === null;
    this.data = data; this.mode = mode;
    const scene = new T.Scene();
    const L = data.size || 1;
    const up = new T.Vector3(...(data.up || [0, 0, 1])).normalize();
    scene.add(new T.AmbientLight(0xffffff, 0.7));
    const sun = new T.DirectionalLight(0xffffff, 1.6);
    sun.position.copy(up.clone().multiplyScalar(3 * L).add(new T.Vector3(L, L, 0)));
    scene.add(sun);
    const centre = new T.Vector3();
    data.bodies.forEach((b) => centre.add(new T.Vector3(...b.cg)));
    centre.divideScalar(Math.max(data.bodies.length, 1));
    this.groups = new Map();
    const colours = [0x0b5cad, 0x1a7f37, 0x8250df, 0xbf8700];
    data.bodies.forEach((b, i) => {
      const g = new T.Group();
      g.matrixAutoUpdate = false;
      const colour = colours[i % colours.length];
      const line = new T.LineBasicMaterial({ color: colour });
      if (b.wireframe && b.wireframe.length) {
        const pts = b.wireframe.flatMap(([p, q]) => [...p, ...q]);
        const geo = new T.BufferGeometry();
        geo.setAttribute("position", new T.Float32BufferAttribute(pts, 3));
        g.add(new T.LineSegments(geo, line));
      }
      if (b.box) {
        const [hx, hy, hz] = b.box.half;
        const box = new T.BoxGeometry(2 * hx, 2 * hy, 2 * hz);
        const mesh = new T.Mesh(box, new T.MeshLambertMaterial({ color: colour, transparent: true, opacity: 0.18 }));
        const edges = new T.LineSegments(new T.EdgesGeometry(box), line);
        for (const o of [mesh, edges]) { o.position.set(...b.box.center); g.add(o); }
      }
      const dot = new T.Mesh(new T.SphereGeometry(0.015 * L, 12, 8), new T.MeshLambertMaterial({ color: colour }));
      dot.position.set(...b.cg);
      g.add(dot);
      scene.add(g);
      this.groups.set(b.name, { group: g, cg: new T.Vector3(...b.cg), index: i });
    });
    const yAxis = new T.Vector3(0, 1, 0);
    for (const m of data.mounts) {
      const geo = new T.CylinderGeometry(0.022 * L, 0.022 * L, 0.06 * L, 16);
      const mesh = new T.Mesh(geo, new T.MeshLambertMaterial({ color: m.base === "ground" ? 0x57606a : 0xbf8700 }));
      mesh.position.set(...m.position);
      mesh.quaternion.setFromUnitVectors(yAxis, new T.Vector3(...m.axes[0]).normalize());
      const carrier = this.groups.get(m.body);
      (carrier ? carrier.group : scene).add(mesh);
    }
    const axisLine = (p, d, len, colour, dashed) => {
      const a = new T.Vector3(...p), v = new T.Vector3(...d).normalize().multiplyScalar(len / 2);
      const geo = new T.BufferGeometry().setFromPoints([a.clone().sub(v), a.clone().add(v)]);
      const mat = dashed ? new T.LineDashedMaterial({ color: colour, dashSize: 0.03 * L, gapSize: 0.02 * L })
        : new T.LineBasicMaterial({ color: colour });
      const line = new T.Line(geo, mat);
      if (dashed) line.computeLineDistances();
      scene.add(line);
    };
    if (data.elastic) data.elastic.axes.forEach((ax, k) => axisLine(data.elastic.point, ax, 0.7 * L, [0xcf222e, 0x1a7f37, 0x0b5cad][k], false));
    if (data.tra) axisLine(data.tra.point, data.tra.direction, 1.3 * L, 0x8250df, true);
    this.scene = scene;
    this.dirty = true;
    if (first) {
      this.camera.up.copy(up);
      const side = new T.Vector3(1, -1.4, 0);
      side.sub(up.clone().multiplyScalar(side.dot(up))).normalize();
      this.camera.position.copy(centre).add(side.multiplyScalar(1.95 * L)).add(up.clone().multiplyScalar(0.8 * L));
      this.controls.target.copy(centre);
      this.controls.update();
    }
    $("#view-message").textContent = data.tra ? "purple dashed: TRA; red/green/blue: elastic axes" : "";
  },

  setMode(i) { this.mode = i; this.dirty = true; },

  /** One animation frame: drawn when the view changed, or at most every FRAME_MS while a mode animates
   * (the view is drawn on the CPU where there is no GPU). */
  frame() {
    if (!this.renderer || !this.scene) return;
    const T = this.THREE, data = this.data;
    const mode = data.modes[this.mode];
    const amp = Number($("#amplification").value) / 100;
    const on = $("#animate").checked && mode;
    if (this.controls.update()) this.dirty = true;
    const now = performance.now();
    if (!this.dirty && !(on && now - (this.last || 0) >= FRAME_MS)) return;
    this.dirty = false;
    this.last = now;
    let s = 0;
    if (on) {
      const L = data.size || 1;
      let peak = 1e-30;
      for (const q of mode.shape) {
        peak = Math.max(peak, Math.hypot(q[0], q[1], q[2]) + Math.hypot(q[3], q[4], q[5]) * L / 2);
      }
      s = amp * 0.15 * L / peak * Math.sin(2 * Math.PI * (performance.now() - this.t0) / 1600);
    }
    for (const { group, cg, index } of this.groups.values()) {
      const q = on ? mode.shape[index] : [0, 0, 0, 0, 0, 0];
      const r = new T.Vector3(q[3], q[4], q[5]).multiplyScalar(s);
      const angle = r.length();
      const rot = new T.Matrix4();
      if (angle > 0) rot.makeRotationAxis(r.clone().normalize(), angle);
      const m = new T.Matrix4().makeTranslation(cg.x + q[0] * s, cg.y + q[1] * s, cg.z + q[2] * s)
        .multiply(rot).multiply(new T.Matrix4().makeTranslation(-cg.x, -cg.y, -cg.z));
      group.matrix.copy(m);
      group.matrixWorldNeedsUpdate = true;
    }
    this.renderer.render(this.scene, this.camera);
  },
};

// ------------------------------------------------------------------ jobs
async function startJob(kind) {
  const body = { kind };
  const design = $("#design-name").value.trim();
  if (kind === "optimize") {
    if (!design) { setStatus("optimize needs a design file: name it in the design box", "error"); return; }
    body.design = design;
  }
  const box = el("div", { class: "job-box", dataset: { kind } },
    el("strong", {}, kind), " ", el("span", { class: "job-stage" }, "starting…"), " ",
    el("progress", { max: 1, value: 0 }), " ", el("span", { class: "job-count" }, ""),
    el("div", { class: "job-end" }));
  $("#jobs").prepend(box);
  let job;
  try { job = await api("POST", "/api/jobs", tabParams(), body); } catch (exc) {
    $(".job-stage", box).textContent = "";
    $(".job-end", box).replaceChildren(el("span", { class: "verdict error" }, "ERROR"), " ", exc.message);
    return;
  }
  box.dataset.job = job.id;
  const events = new EventSource(url(`/api/jobs/${job.id}/events`, { token: TOKEN }));
  events.onmessage = (ev) => {
    const e = JSON.parse(ev.data);
    if (e.state) { events.close(); endJob(box, e); return; }
    box.dataset.events = String(Number(box.dataset.events || 0) + 1);
    $(".job-stage", box).textContent = e.stage || "";
    const p = $("progress", box);
    if (e.total) { p.max = e.total; p.value = e.done; $(".job-count", box).textContent = `${e.done}/${e.total}`; }
  };
  events.onerror = () => {
    if (events.readyState === EventSource.CLOSED) $(".job-stage", box).textContent = "the event stream ended";
  };
}

async function endJob(box, e) {
  const p = $("progress", box);
  p.value = p.max;
  $(".job-stage", box).textContent = "";
  const href = url(e.result, { token: TOKEN });
  const end = $(".job-end", box);
  end.replaceChildren(el("span", { class: `verdict ${e.state}` }, e.state.toUpperCase()), " ", e.summary || "", " ",
    e.state === "error" ? null : el("a", { href, download: "", class: "download" }, "download"));
  if (e.state === "error") return;
  if (box.dataset.kind === "report") {
    end.append(" ", el("a", { href, target: "_blank", rel: "noopener" }, "open"));
    return;
  }
  try {
    const text = await api("GET", e.result, {}, undefined, "text");
    end.append(el("pre", { class: "job-result" }, text.length > 20000 ? `${text.slice(0, 20000)}\n…` : text));
  } catch (_) { /* the download link stays */ }
}

// ------------------------------------------------------------------ files, undo
function fileName() { return $("#file-name").value.trim(); }

function wire() {
  $("#undo").addEventListener("click", () =>
    enqueue(async () => ({ answer: await api("POST", "/api/undo", tabParams()), refresh: true })));
  $("#add-mount").addEventListener("click", () =>
    mountAction("add", state.mounts[state.mounts.length - 1] || "mount1"));
  $("#file-name").addEventListener("input", (ev) => { ev.target.dataset.touched = "1"; });
  $("#save").addEventListener("click", () => enqueue(async () => {
    const r = await api("POST", "/api/save", tabParams({ name: fileName() }));
    $("#file-message").textContent = `saved ${r.saved}`;
    return { answer: null, refresh: false };
  }));
  $("#load").addEventListener("click", () => enqueue(async () => {
    const answer = await api("POST", "/api/load", tabParams({ name: fileName() }));
    $("#file-message").textContent = `loaded ${fileName()}`;
    return { answer, refresh: true };
  }));
  document.querySelectorAll("button.job").forEach((b) => b.addEventListener("click", () => startJob(b.dataset.kind)));
  $("#mode-select").addEventListener("change", (ev) => selectMode(Number(ev.target.value)));
}

async function start() {
  wire();
  await view.init();
  try {
    await loadFields();
    const [text, scene] = await Promise.all([api("GET", "/api/model", tabParams(), undefined, "text"),
      api("GET", "/api/scene", tabParams())]);
    const t0 = performance.now();
    const solution = await api("POST", "/api/solve", { name: state.file }, text);
    show({ solution, scene }, ++state.seq, performance.now() - t0);
    document.body.dataset.ready = "1";
  } catch (exc) {
    setStatus(exc.message, "error");
  }
}

start();

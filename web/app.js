/* armopt dashboard: a static single-page app on the JSON API (no build step).
 *
 * Views (hash routes): #/ jobs list, #/submit form + raw JSON, #/job/{id} job view,
 * #/compare?ids=a,b,... overlay of several jobs with d_AB.
 * Plots use the Plotly bundle served by the API at /static/plotly.min.js (works offline).
 */
"use strict";

const TERMINAL = new Set(["succeeded", "failed", "cancelled"]);
const COORDS = {
  planar2: ["θ₁ (shoulder)", "θ₂ (elbow)"],
  arm4: ["θ", "η", "ζ", "φ"],
  path: ["φ"],
};
const COST_MODELS = {
  msd: ["planar2", "arm4", "path"],
  mctc: ["planar2"],
  geodesic: ["planar2", "arm4"],
  path_jerk: ["path"],
};
const MODEL_DEFAULTS = {
  planar2: { cost: "msd", boundary: "discrete",
    start: "0, 0.5235987755982988", end: "2.0943951023931953, 1.0471975511965976" },
  arm4: { cost: "geodesic", boundary: "discrete",
    start: "1.5707963267948966, -0.7853981633974483, 0.7853981633974483, 0.2617993877991494",
    end: "1.0471975511965976, -0.2617993877991494, 0.39269908169872414, 0.7853981633974483" },
  path: { cost: "path_jerk", boundary: "rhythmic", start: "0", end: "6.283185307179586" },
};
const PLOT_CONFIG = { displaylogo: false, responsive: true };
const COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf"];

const $ = (sel, root = document) => root.querySelector(sel);
const $$ = (sel, root = document) => Array.from(root.querySelectorAll(sel));

function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null || v === false) continue;
    if (k === "class") node.className = v;
    else if (k === "text") node.textContent = v;
    else if (k.startsWith("on")) node.addEventListener(k.slice(2), v);
    else node.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children.flat()) {
    if (c === null || c === undefined) continue;
    node.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return node;
}

function fmt(x, digits = 6) {
  if (x === null || x === undefined || Number.isNaN(x)) return "—";
  if (typeof x !== "number") return String(x);
  if (x === 0) return "0";
  const a = Math.abs(x);
  return a >= 1e-3 && a < 1e5 ? x.toPrecision(digits).replace(/\.?0+$/, "") : x.toExponential(2);
}

function seconds(a, b) {
  if (!a) return null;
  const t0 = Date.parse(a), t1 = b ? Date.parse(b) : Date.now();
  return (t1 - t0) / 1000;
}

/* ---------------------------------------------------------------- API ---------------- */

class ApiError extends Error {
  constructor(status, problem) {
    super((problem && (problem.detail || problem.title)) || `HTTP ${status}`);
    this.status = status;
    this.problem = problem || {};
  }
}

/** The API token of this browser (localStorage), sent as a bearer token when set. */
function apiToken() {
  try { return localStorage.getItem("armopt-token") || ""; } catch { return ""; }
}

function askToken() {
  const value = prompt("API token (empty for none):", apiToken());
  if (value === null) return;
  try { localStorage.setItem("armopt-token", value.trim()); } catch { /* private mode: keep none */ }
  $("#token-button").classList.toggle("active", Boolean(apiToken()));
}

async function api(path, options = {}) {
  let response;
  const token = apiToken();
  try {
    response = await fetch(path, {
      ...options,
      headers: { Accept: "application/json, application/problem+json",
        ...(options.body ? { "Content-Type": "application/json" } : {}),
        ...(token ? { Authorization: `Bearer ${token}` } : {}), ...(options.headers || {}) },
    });
  } catch (exc) {
    banner(`Cannot reach the API (${exc.message}).`);
    throw exc;
  }
  banner(null);
  const text = await response.text();
  let body = null;
  try { body = text ? JSON.parse(text) : null; } catch { body = { detail: text }; }
  if (!response.ok) throw new ApiError(response.status, body);
  return body;
}

function banner(message) {
  const b = $("#banner");
  b.hidden = !message;
  b.textContent = message || "";
}

const resultCache = new Map();
async function getResult(id) {
  if (!resultCache.has(id)) resultCache.set(id, await api(`/v1/jobs/${id}/result`));
  return resultCache.get(id);
}

/* -------------------------------------------------------------- router --------------- */

let timers = [];
function clearTimers() { timers.forEach(clearTimeout); timers = []; }
function later(fn, ms) { timers.push(setTimeout(fn, ms)); }

function route() {
  clearTimers();
  const hash = location.hash.replace(/^#/, "") || "/";
  const [path, query] = hash.split("?");
  const params = new URLSearchParams(query || "");
  const parts = path.split("/").filter(Boolean);
  $$(".view").forEach((v) => (v.hidden = true));
  $$("nav a[data-nav]").forEach((a) => a.classList.remove("active"));
  const show = (name) => {
    $(`#view-${name}`).hidden = false;
    const nav = $(`nav a[data-nav="${name}"]`);
    if (nav) nav.classList.add("active");
  };
  if (parts[0] === "submit") { show("submit"); showSubmit(); }
  else if (parts[0] === "job" && parts[1]) { show("job"); showJob(decodeURIComponent(parts[1])); }
  else if (parts[0] === "compare") {
    show("compare");
    showCompare((params.get("ids") || "").split(",").filter(Boolean));
  } else { show("jobs"); showJobs(); }
}

/* ------------------------------------------------------------ jobs list -------------- */

const selected = new Set();

function progressCell(job) {
  if (job.state === "queued") return el("span", { class: "muted" }, "waiting");
  if (job.state !== "running") return "";
  const p = job.progress || {};
  const orderMax = (job.spec.solver && job.spec.solver.order_max) || 20;
  const bar = el("progress", { max: "1", class: "job-progress" });
  if (p.stage === "paramopt" && p.order) bar.value = Math.min(1, p.order / orderMax) * 0.85;
  else if (p.stage === "shooting") bar.value = 0.9;
  const parts = [p.stage || "starting"];
  if (p.order) parts.push(`N=${p.order}`);
  if (p.iteration !== null && p.iteration !== undefined) parts.push(`it ${p.iteration}`);
  return el("span", { class: "progress-cell" }, bar, " ", parts.join(" "));
}

function jobRow(job) {
  const r = job.result;
  const check = el("input", { type: "checkbox", "data-id": job.id,
    title: job.state === "succeeded" ? "select for comparison" : "only succeeded jobs can be compared",
    disabled: job.state !== "succeeded" });
  check.checked = selected.has(job.id);
  check.addEventListener("click", (e) => {
    e.stopPropagation();
    if (check.checked) selected.add(job.id); else selected.delete(job.id);
    updateCompareButton();
  });
  const time = seconds(job.started_at, job.finished_at);
  const row = el("tr", { "data-id": job.id, "data-state": job.state, class: "job-row" },
    el("td", {}, check),
    el("td", {}, el("span", { class: `state state-${job.state}` }, job.state)),
    el("td", {}, el("a", { href: `#/job/${job.id}` }, job.label || job.id.slice(0, 8))),
    el("td", {}, job.model),
    el("td", {}, job.cost),
    el("td", { class: "num" }, r ? fmt(r.cost) : "—"),
    el("td", { class: "num" }, r ? fmt(r.emax, 3) : "—"),
    el("td", { title: job.created_at }, new Date(job.created_at).toLocaleTimeString()),
    el("td", { class: "num" }, time === null ? "—" : `${time.toFixed(1)} s`),
    el("td", {}, progressCell(job)));
  row.addEventListener("click", (e) => {
    if (e.target.closest("a,input")) return;
    location.hash = `#/job/${job.id}`;
  });
  return row;
}

function updateCompareButton() {
  const b = $("#compare-selected");
  b.disabled = selected.size < 2;
  b.textContent = `Compare selected (${selected.size})`;
}

let jobsCursor = null;
async function loadJobs(append = false) {
  const params = new URLSearchParams({ limit: "50" });
  const state = $("#filter-state").value, model = $("#filter-model").value;
  if (state) params.set("state", state);
  if (model) params.set("model", model);
  if (append && jobsCursor) params.set("cursor", jobsCursor);
  const page = await api(`/v1/jobs?${params}`);
  const body = $("#jobs-table tbody");
  if (!append) body.replaceChildren();
  page.items.forEach((job) => body.append(jobRow(job)));
  jobsCursor = page.next_cursor;
  $("#jobs-more").hidden = !jobsCursor;
  $("#jobs-empty").hidden = body.children.length > 0;
  return page.items;
}

async function showJobs() {
  updateCompareButton();
  let items = [];
  try { items = await loadJobs(); } catch (exc) { $("#jobs-status").textContent = exc.message; }
  const active = items.filter((j) => !TERMINAL.has(j.state)).length;
  $("#jobs-status").textContent = active ? `${active} active — updating every second` : "";
  // Poll fast while anything runs, slowly otherwise (new jobs from other clients).
  later(() => { if (!$("#view-jobs").hidden) showJobs(); }, active ? 1000 : 3000);
}

/* -------------------------------------------------------------- submit --------------- */

let formBase = null; // the example spec the form was loaded from (fields the form lacks)

function formValue(name) {
  const input = $(`#spec-form [name="${name}"]`);
  if (!input) return undefined;
  if (input.type === "checkbox") return input.checked;
  return input.value.trim();
}

function setFormValue(name, value) {
  const input = $(`#spec-form [name="${name}"]`);
  if (!input || value === undefined || value === null) return;
  if (input.type === "checkbox") input.checked = !!value;
  else input.value = Array.isArray(value) ? value.join(", ") : String(value);
}

/** A number if the text is one (also "pi/2", "2*pi"), else the text (the API names it). */
function parseNumber(text) {
  if (text === "") return undefined;
  const n = Number(text);
  if (!Number.isNaN(n)) return n;
  if (/^[\d\s.+\-*/()eE]*pi[\d\s.+\-*/()epi]*$/i.test(text)) {
    try {
      const v = Function(`"use strict"; return (${text.replace(/pi/gi, "Math.PI")});`)();
      if (typeof v === "number" && Number.isFinite(v)) return v;
    } catch { /* fall through */ }
  }
  return text;
}

function parseList(text) {
  return text.split(/[,;\s]+/).filter(Boolean).map(parseNumber);
}

function clone(x) { return x === undefined ? undefined : JSON.parse(JSON.stringify(x)); }

function setIf(obj, key, value) { if (value !== undefined && value !== "") obj[key] = value; }

function buildSpec() {
  const base = clone(formBase) || {};
  const spec = {};
  setIf(spec, "label", formValue("label"));
  const modelType = formValue("model.type");
  const model = base.model && base.model.type === modelType ? base.model : { type: modelType };
  if (modelType === "path") {
    model.shape = formValue("model.shape");
    setIf(model, "a", parseNumber(formValue("model.a")));
    if (model.shape === "ellipse") setIf(model, "eps", parseNumber(formValue("model.eps")));
    else delete model.eps;
  } else {
    setIf(model, "l1", parseNumber(formValue("model.l1")));
    setIf(model, "l2", parseNumber(formValue("model.l2")));
  }
  spec.model = model;
  const costType = formValue("cost.type");
  const cost = base.cost && base.cost.type === costType ? base.cost : { type: costType };
  if (costType === "msd") setIf(cost, "m", parseNumber(formValue("cost.m")));
  if (costType === "mctc" && (cost.plane || formValue("cost.plane") !== "horizontal")) cost.plane = formValue("cost.plane");
  if (costType === "geodesic") setIf(cost, "gravity_weight", parseNumber(formValue("cost.gravity_weight")));
  spec.cost = cost;
  setIf(spec, "duration", parseNumber(formValue("duration")));
  const btype = formValue("boundary.type");
  const endpoint = (name) => {
    const kind = formValue(`boundary.${name}.kind`);
    const old = base.boundary && base.boundary.type === btype && base.boundary[name];
    const values = parseList(formValue(`boundary.${name}`));
    if (old && old[kind] && JSON.stringify(old[kind]) === JSON.stringify(values)) return old;
    return { [kind]: values };
  };
  spec.boundary = { type: btype, start: endpoint("start"), end: endpoint("end") };
  if (base.boundary && base.boundary.type === btype && base.boundary.redundancy)
    spec.boundary.redundancy = base.boundary.redundancy;
  spec.solver = { ...(base.solver || {}) };
  setIf(spec.solver, "order_max", parseNumber(formValue("solver.order_max")));
  setIf(spec.solver, "intervals", parseNumber(formValue("solver.intervals")));
  if (base.output) spec.output = base.output;
  if (formValue("fresh")) spec.fresh = true;
  return spec;
}

function fillForm(spec) {
  formBase = clone(spec);
  setFormValue("label", spec.label || "");
  const m = spec.model || {};
  setFormValue("model.type", m.type);
  onModelChange(false);
  // Absent values become empty inputs, which the spec omits (the API fills its defaults).
  for (const k of ["l1", "l2", "a", "eps"]) setFormValue(`model.${k}`, m[k] ?? "");
  setFormValue("model.shape", m.shape);
  const c = spec.cost || {};
  setFormValue("cost.type", c.type);
  for (const k of ["m", "gravity_weight"]) setFormValue(`cost.${k}`, c[k] ?? "");
  setFormValue("cost.plane", c.plane || "horizontal");
  setFormValue("duration", spec.duration ?? "");
  const b = spec.boundary || {};
  setFormValue("boundary.type", b.type === "periodic" ? "rhythmic" : b.type);
  const ends = { start: b.start || {}, end: b.end || b.start || {} };
  for (const [name, e] of Object.entries(ends)) {
    const kind = e.hand ? "hand" : "q";
    setFormValue(`boundary.${name}.kind`, kind);
    setFormValue(`boundary.${name}`, e[kind] || []);
  }
  const s = spec.solver || {};
  setFormValue("solver.order_max", s.order_max ?? "");
  setFormValue("solver.intervals", s.intervals ?? "");
  updateFormVisibility();
}

function onModelChange(resetValues = true) {
  const type = formValue("model.type");
  const d = MODEL_DEFAULTS[type];
  if (resetValues) {
    formBase = null;
    setFormValue("cost.type", d.cost);
    setFormValue("boundary.type", d.boundary);
    setFormValue("boundary.start.kind", "q");
    setFormValue("boundary.end.kind", "q");
    setFormValue("boundary.start", d.start);
    setFormValue("boundary.end", d.end);
  }
  updateFormVisibility();
}

function updateFormVisibility() {
  const model = formValue("model.type"), cost = formValue("cost.type");
  const shape = formValue("model.shape");
  $$("#spec-form [class*='only-']").forEach((f) => {
    const classes = Array.from(f.classList).filter((c) => c.startsWith("only-"));
    const models = classes.filter((c) => ["only-planar2", "only-arm4", "only-path"].includes(c));
    let visible = models.some((c) => c === `only-${model}`);
    if (f.classList.contains("only-ellipse")) visible = visible && shape === "ellipse";
    f.hidden = !visible;
  });
  $$("#spec-form [class*='cost-']").forEach((f) => (f.hidden = !f.classList.contains(`cost-${cost}`)));
  $$("#spec-form select[name='cost.type'] option").forEach((o) => {
    o.disabled = !COST_MODELS[o.value].includes(model);
  });
  for (const name of ["start", "end"]) {
    $(`#spec-form select[name='boundary.${name}.kind'] option[value='hand']`).disabled = model === "path";
    if (model === "path") setFormValue(`boundary.${name}.kind`, "q");
  }
}

function clearErrors() {
  $$(".field-error").forEach((e) => e.remove());
  $$(".field.invalid").forEach((f) => f.classList.remove("invalid"));
  const box = $("#submit-errors");
  box.hidden = true;
  box.replaceChildren();
}

/** The form field of an API error location such as "boundary.start.q[1]" (longest prefix). */
function fieldFor(location) {
  let name = (location || "").replace(/\[\d+\]/g, "");
  while (name) {
    const f = $(`#spec-form .field[data-field="${name}"]`);
    if (f && !f.hidden) return f;
    name = name.includes(".") ? name.slice(0, name.lastIndexOf(".")) : "";
  }
  return null;
}

function showErrors(exc, fromForm) {
  clearErrors();
  const box = $("#submit-errors");
  const p = exc.problem || {};
  let errors = p.errors || [];
  if (!errors.length) {
    // Semantic checks answer "field: message" in the detail.
    const m = /^([A-Za-z_][\w.\[\]]*): (.*)$/s.exec(p.detail || exc.message || "");
    errors = m ? [{ field: m[1], message: m[2] }] : [{ field: "", message: p.detail || exc.message }];
  }
  const unplaced = [];
  for (const e of errors) {
    const f = fromForm ? fieldFor(e.field) : null;
    if (f) {
      f.classList.add("invalid");
      f.append(el("div", { class: "field-error", "data-for": e.field }, `${e.field}: ${e.message}`));
    } else unplaced.push(e);
  }
  box.hidden = false;
  box.append(el("strong", {}, `${exc.status || ""} ${p.title || "Error"}: `), p.detail || exc.message);
  if (unplaced.length)
    box.append(el("ul", {}, unplaced.map((e) => el("li", { "data-for": e.field || "" },
      e.field ? `${e.field}: ${e.message}` : e.message))));
}

async function submitSpec(spec, fromForm) {
  clearErrors();
  const button = fromForm ? $("#submit-form") : $("#submit-raw");
  button.disabled = true;
  try {
    const job = await api("/v1/jobs", { method: "POST", body: JSON.stringify(spec) });
    location.hash = `#/job/${job.id}`;
  } catch (exc) {
    if (exc instanceof ApiError) showErrors(exc, fromForm);
  } finally {
    button.disabled = false;
  }
}

function selectTab(name) {
  $$(".tabs [data-tab]").forEach((t) => t.classList.toggle("active", t.dataset.tab === name));
  $$("[data-tabpanel]").forEach((p) => (p.hidden = p.dataset.tabpanel !== name));
  clearErrors();
}

let examplesLoaded = false;
async function showSubmit() {
  if (examplesLoaded) return;
  examplesLoaded = true;
  if (!$("#raw-spec").value) $("#raw-spec").value = JSON.stringify(buildSpec(), null, 2);
  const list = $("#examples-list");
  try {
    const { items } = await api("/v1/examples");
    list.replaceChildren(...items.map((ex) => el("button", {
      type: "button", class: "chip", "data-example": ex.name, title: ex.label,
      onclick: async () => {
        const spec = await api(`/v1/examples/${ex.name}`);
        fillForm(spec);
        $("#raw-spec").value = JSON.stringify(spec, null, 2);
        clearErrors();
        $$(".chip").forEach((c) => c.classList.toggle("active", c.dataset.example === ex.name));
      },
    }, ex.name)));
  } catch (exc) {
    examplesLoaded = false;
    list.replaceChildren(el("span", { class: "muted" }, `examples unavailable: ${exc.message}`));
  }
}

function setupSubmit() {
  const form = $("#spec-form");
  $("#spec-form [name='model.type']").addEventListener("change", () => onModelChange(true));
  $("#spec-form [name='model.shape']").addEventListener("change", updateFormVisibility);
  $("#spec-form [name='cost.type']").addEventListener("change", updateFormVisibility);
  form.addEventListener("submit", (e) => { e.preventDefault(); submitSpec(buildSpec(), true); });
  $$(".tabs [data-tab]").forEach((t) => t.addEventListener("click", () => {
    if (t.dataset.tab === "raw") $("#raw-spec").value = JSON.stringify(buildSpec(), null, 2);
    selectTab(t.dataset.tab);
  }));
  $("#form-to-raw").addEventListener("click", () => {
    $("#raw-spec").value = JSON.stringify(buildSpec(), null, 2);
    selectTab("raw");
  });
  $("#raw-to-form").addEventListener("click", () => {
    try { fillForm(JSON.parse($("#raw-spec").value)); selectTab("form"); }
    catch (exc) { showErrors(new ApiError(0, { title: "Invalid JSON", detail: exc.message }), false); }
  });
  $("#submit-raw").addEventListener("click", () => {
    let spec;
    try { spec = JSON.parse($("#raw-spec").value); }
    catch (exc) { showErrors(new ApiError(0, { title: "Invalid JSON", detail: exc.message }), false); return; }
    submitSpec(spec, false);
  });
  updateFormVisibility();
}

/* ------------------------------------------------------------- job view -------------- */

function coordNames(model, n) {
  const names = COORDS[model] || [];
  return Array.from({ length: n }, (_, i) => names[i] || `q${i + 1}`);
}

function column(rows, i) { return rows.map((r) => (r ? r[i] : null)); }

let currentJob = null;
async function showJob(id) {
  let job;
  try { job = await api(`/v1/jobs/${id}`); }
  catch (exc) {
    $("#job-title").textContent = `Job ${id}`;
    $("#job-message").textContent = exc.message;
    $("#job-plots").hidden = true;
    return;
  }
  const fresh = !currentJob || currentJob.id !== job.id || currentJob.state !== job.state;
  currentJob = job;
  $("#job-title").textContent = job.label || `Job ${job.id.slice(0, 8)}`;
  const st = $("#job-state");
  st.textContent = job.state;
  st.className = `state state-${job.state}`;
  $("#job-progress").replaceChildren(progressCell(job));
  $("#job-cancel").hidden = TERMINAL.has(job.state);
  $("#job-download-json").href = job.links.result;
  $("#job-download-json").setAttribute("download", `${job.id}.json`);
  $("#job-download-csv").href = job.links.trajectory_csv;
  $("#job-spec").textContent = JSON.stringify(job.spec, null, 2);
  $$("#job-download-json, #job-download-csv").forEach((a) => a.classList.toggle("disabled", !job.result));
  const msg = job.error || (job.result && job.result.message) || (job.cancel_requested ? "cancel requested" : "");
  $("#job-message").textContent = msg;
  if (!TERMINAL.has(job.state)) {
    $("#job-plots").hidden = true;
    $("#job-summary").replaceChildren(el("span", { class: "muted" }, "waiting for the solver…"));
    later(() => showJob(id), 700);
    return;
  }
  if (!job.result) {
    $("#job-plots").hidden = true;
    $("#job-summary").replaceChildren();
    return;
  }
  if (!fresh && $("#job-plots").dataset.rendered === job.id) return;
  const result = await getResult(job.id);
  renderJob(job, result);
}

function renderSummary(job, r) {
  const item = (k, v) => el("div", { class: "metric" }, el("span", { class: "k" }, k), el("span", { class: "v" }, v));
  const summary = [
    item("status", r.status), item("cost C", fmt(r.cost, 9)), item("E_max", fmt(r.emax, 3)),
    item("model", `${r.model} / ${r.cost_type}`), item("n, m", `${r.n}, ${r.m}`),
    item("T", `${r.duration} s`),
  ];
  if (r.analysis && r.analysis.beta !== undefined) summary.push(item("β", fmt(r.analysis.beta, 5)));
  if (job.result && job.result.reused) summary.push(item("result", "reused"));
  $("#job-summary").replaceChildren(...summary);
}

function renderJoints(r) {
  const tr = r.trajectory, n = r.n, names = coordNames(r.model, n);
  const traces = [];
  const rows = [["q", tr.q, "rad"], ["dq", tr.dq, "rad/s"], ["ddq", tr.ddq, "rad/s²"]].filter((x) => x[1]);
  rows.forEach(([key, data], row) => {
    for (let i = 0; i < n; i++) {
      traces.push({ x: tr.t, y: column(data, i), mode: "lines", name: `${key}: ${names[i]}`,
        legendgroup: names[i], line: { color: COLORS[i % COLORS.length], dash: ["solid", "dash", "dot"][row] },
        xaxis: "x", yaxis: row ? `y${row + 1}` : "y", meta: key });
    }
  });
  const layout = {
    margin: { t: 10, r: 10, b: 40, l: 60 }, grid: { rows: rows.length, columns: 1, pattern: "coupled", roworder: "top to bottom" },
    xaxis: { title: { text: "t (s)" } }, legend: { orientation: "h", y: -0.12 },
  };
  rows.forEach(([key, , unit], row) => { layout[row ? `yaxis${row + 1}` : "yaxis"] = { title: { text: `${key} (${unit})` } }; });
  Plotly.newPlot("plot-joints", traces, layout, PLOT_CONFIG);
}

/** Arm segments (shoulder → elbow → hand) at a few instants, or null if the model has no arm. */
function armPoints(r, spec, count = 5) {
  const q = r.trajectory.q, hand = r.analysis && r.analysis.hand;
  if (!hand || !q || (r.model !== "planar2" && r.model !== "arm4")) return null;
  const l1 = (spec.model && spec.model.l1) || (r.model === "arm4" ? 0.30 : 0.345);
  // trajectory and analysis share the sampling when their lengths agree.
  const tq = r.trajectory.t, th = r.analysis.t || tq;
  const pick = Array.from({ length: count }, (_, k) => Math.round((k * (th.length - 1)) / (count - 1)));
  return pick.map((j) => {
    const t = th[j];
    let i = tq.length === th.length ? j : tq.reduce((b, v, k) => (Math.abs(v - t) < Math.abs(tq[b] - t) ? k : b), 0);
    const qi = q[i];
    let elbow;
    if (r.model === "planar2") elbow = [l1 * Math.cos(qi[0]), l1 * Math.sin(qi[0])];
    else {
      const [theta, eta] = qi;
      elbow = [-l1 * Math.sin(eta) * Math.sin(theta), l1 * Math.cos(eta) * Math.sin(theta), -l1 * Math.cos(theta)];
    }
    const shoulder = elbow.map(() => 0);
    return { t, points: [shoulder, elbow, hand[j]] };
  });
}

function renderHand(job, r) {
  const hand = (r.analysis && r.analysis.hand) || [];
  const dim = hand.length ? hand[0].length : 2;
  const arms = armPoints(r, job.spec);
  const traces = [];
  if (dim === 3) {
    $("#hand-title").textContent = "Hand path (3D) and arm";
    traces.push({ type: "scatter3d", mode: "lines", name: "hand path", x: column(hand, 0), y: column(hand, 1), z: column(hand, 2),
      line: { color: COLORS[0], width: 5 } });
    (arms || []).forEach((a, k) => traces.push({ type: "scatter3d", mode: "lines+markers", name: "arm (5 instants)",
      hovertext: `t=${fmt(a.t, 3)} s`,
      x: column(a.points, 0), y: column(a.points, 1), z: column(a.points, 2),
      line: { color: "#777", width: 3 }, marker: { size: 3, color: "#444" }, showlegend: k === 0, legendgroup: "arm" }));
    Plotly.newPlot("plot-hand", traces, { margin: { t: 0, r: 0, b: 0, l: 0 },
      scene: { aspectmode: "data", xaxis: { title: "x (m)" }, yaxis: { title: "y (m)" }, zaxis: { title: "z (m)" } } }, PLOT_CONFIG);
    return;
  }
  $("#hand-title").textContent = arms ? "Hand path and arm" : "Hand path";
  traces.push({ x: column(hand, 0), y: column(hand, 1), mode: "lines", name: "hand path", line: { color: COLORS[0], width: 3 } });
  (arms || []).forEach((a, k) => traces.push({ x: column(a.points, 0), y: column(a.points, 1), mode: "lines+markers",
    name: "arm", legendgroup: "arm", showlegend: k === 0, hovertext: `t=${fmt(a.t, 3)} s`,
    line: { color: "rgba(90,90,90,0.6)", width: 2 }, marker: { size: 5, color: "#555" } }));
  if (hand.length) traces.push({ x: [hand[0][0], hand[hand.length - 1][0]], y: [hand[0][1], hand[hand.length - 1][1]],
    mode: "markers", name: "start / end", marker: { size: 9, color: [COLORS[2], COLORS[1]] } });
  Plotly.newPlot("plot-hand", traces, { margin: { t: 10, r: 10, b: 40, l: 55 },
    xaxis: { title: { text: "x (m)" } }, yaxis: { title: { text: "y (m)" }, scaleanchor: "x", scaleratio: 1 },
    legend: { orientation: "h", y: -0.2 } }, PLOT_CONFIG);
}

function renderSpeed(r) {
  const a = r.analysis || {};
  Plotly.newPlot("plot-speed", [{ x: a.t, y: a.speed, mode: "lines", name: "speed", line: { color: COLORS[0] } }],
    { margin: { t: 10, r: 10, b: 40, l: 55 }, xaxis: { title: { text: "t (s)" } },
      yaxis: { title: { text: "v (m/s)" }, rangemode: "tozero" } }, PLOT_CONFIG);
}

function renderPowerLaw(r) {
  const a = r.analysis || {};
  const card = $("#card-powerlaw");
  if (a.beta === undefined || !a.curvature) { card.hidden = true; return; }
  card.hidden = false;
  const lk = [], lv = [];
  a.curvature.forEach((k, i) => {
    const v = a.speed[i];
    if (k !== null && v !== null && k !== 0 && v > 0 && Number.isFinite(k)) { lk.push(Math.log(Math.abs(k))); lv.push(Math.log(v)); }
  });
  const x0 = Math.min(...lk), x1 = Math.max(...lk), lg = Math.log(a.gain);
  Plotly.newPlot("plot-powerlaw", [
    { x: lk, y: lv, mode: "markers", name: "samples", marker: { size: 4, color: COLORS[0] } },
    { x: [x0, x1], y: [lg - a.beta * x0, lg - a.beta * x1], mode: "lines", name: `fit β = ${fmt(a.beta, 4)}`,
      line: { color: COLORS[1], width: 2 } },
  ], { margin: { t: 10, r: 10, b: 40, l: 55 }, xaxis: { title: { text: "log κ" } }, yaxis: { title: { text: "log v" } },
    legend: { x: 0.02, y: 0.02 } }, PLOT_CONFIG);
}

function renderCoefficients(r) {
  const c = r.coefficients;
  if (!c || !c.values) { Plotly.purge("plot-coefficients"); return; }
  const names = coordNames(r.model, c.values.length);
  const traces = c.values.map((vals, i) => ({ type: "bar", name: names[i], x: vals.map((_, k) => k), y: vals,
    marker: { color: COLORS[i % COLORS.length] } }));
  Plotly.newPlot("plot-coefficients", traces, { barmode: "group", margin: { t: 30, r: 10, b: 40, l: 55 },
    title: { text: `${c.signature}`, font: { size: 12 } }, xaxis: { title: { text: "k" }, dtick: 1 },
    yaxis: { title: { text: coefficientAxisLabel(r) } }, legend: { orientation: "h", y: -0.2 } }, PLOT_CONFIG);
}

function renderResiduals(r) {
  const s = r.stages || {}, p = s.paramopt || {}, sh = s.shooting;
  const rows = [
    ["", "parameter optimization", "multiple shooting"],
    ["status", "", sh ? sh.status : "not run"],
    ["order N", p.order, ""],
    ["iterations", p.iterations, sh ? sh.iterations : ""],
    ["cost C", fmt(p.cost, 9), sh ? fmt(sh.cost, 9) : ""],
    ["E_max", fmt(p.emax, 3), sh ? fmt(sh.emax, 3) : ""],
    ["defect", "", sh ? fmt(sh.defect, 3) : ""],
    ["boundary residual", "", sh ? fmt(sh.boundary_residual, 3) : ""],
    ["seconds", fmt(p.seconds, 3), sh ? fmt(sh.seconds, 3) : ""],
  ];
  $("#residuals").replaceChildren(...rows.map((row, i) => el("tr", {},
    row.map((cell, j) => el(i === 0 || j === 0 ? "th" : "td", { class: j ? "num" : "" }, cell ?? "")))));
  const hist = sh && sh.residual_history;
  if (hist && hist.length) {
    Plotly.newPlot("plot-residual-history", [{ y: hist, x: hist.map((_, k) => k), mode: "lines+markers", name: "Newton residual" }],
      { margin: { t: 10, r: 10, b: 35, l: 55 }, xaxis: { title: { text: "Newton iteration" }, dtick: 1 },
        yaxis: { type: "log", title: { text: "residual" }, exponentformat: "e" } }, PLOT_CONFIG);
  } else Plotly.purge("plot-residual-history");
}

function renderJob(job, r) {
  $("#job-plots").hidden = false;
  renderSummary(job, r);
  renderJoints(r);
  renderHand(job, r);
  renderSpeed(r);
  renderPowerLaw(r);
  renderCoefficients(r);
  renderResiduals(r);
  $("#job-plots").dataset.rendered = job.id;
}

function setupJob() {
  $("#job-cancel").addEventListener("click", async () => {
    if (!currentJob) return;
    try { await api(currentJob.links.cancel, { method: "POST" }); }
    catch (exc) { $("#job-message").textContent = exc.message; }
  });
  $("#job-compare").addEventListener("click", () => {
    if (currentJob) location.hash = `#/compare?ids=${currentJob.id}`;
  });
}

/* ------------------------------------------------------------- compare --------------- */

let compareIds = [];

function setCompareIds(ids) {
  const h = `#/compare?ids=${ids.join(",")}`;
  if (location.hash !== h) location.hash = h;
}

/** Euclidean distance of flattened coefficient vectors (eq. 22), or why it is undefined. */
function distance(a, b) {
  const ca = a.coefficients, cb = b.coefficients;
  if (!ca || !cb) return { why: "no coefficients" };
  if (ca.signature !== cb.signature) return { why: `signatures differ: ${ca.signature} vs ${cb.signature}` };
  const va = ca.values.flat(), vb = cb.values.flat();
  if (va.length !== vb.length) return { why: `lengths differ: ${va.length} vs ${vb.length}` };
  return { d: Math.sqrt(va.reduce((s, x, i) => s + (x - vb[i]) ** 2, 0)) };
}

function handPathDistance(a, b) {
  const ha = a.analysis && a.analysis.hand_path, hb = b.analysis && b.analysis.hand_path;
  if (!ha || !hb) return { why: "hand-path coefficients only for planar discrete movements" };
  if (ha.order !== hb.order || ha.abscissa !== hb.abscissa)
    return { why: `hand paths differ in order/abscissa (${ha.abscissa} N${ha.order} vs ${hb.abscissa} N${hb.order})` };
  return { d: Math.sqrt(ha.coefficients.reduce((s, x, i) => s + (x - hb.coefficients[i]) ** 2, 0)) };
}

async function renderPicker() {
  const picker = $("#compare-picker");
  let items = [];
  try { items = (await api("/v1/jobs?state=succeeded&limit=100")).items; }
  catch (exc) { picker.replaceChildren(el("span", { class: "muted" }, exc.message)); return; }
  const known = new Set(items.map((j) => j.id));
  const extra = compareIds.filter((id) => !known.has(id));
  for (const id of extra) { try { items.push(await api(`/v1/jobs/${id}`)); } catch { /* gone */ } }
  picker.replaceChildren(...items.map((job) => {
    const box = el("input", { type: "checkbox", "data-id": job.id });
    box.checked = compareIds.includes(job.id);
    box.addEventListener("change", () => {
      const ids = compareIds.filter((x) => x !== job.id);
      if (box.checked) ids.push(job.id);
      setCompareIds(ids);
    });
    return el("label", { class: "pick" }, box, ` ${job.label || job.id.slice(0, 8)} `,
      el("span", { class: "muted" }, `${job.model}/${job.cost} C=${fmt(job.result && job.result.cost, 5)}`));
  }));
  if (!items.length) picker.replaceChildren(el("span", { class: "muted" }, "no succeeded jobs yet"));
}

async function showCompare(ids) {
  compareIds = ids;
  selected.clear(); ids.forEach((id) => selected.add(id));
  await renderPicker();
  const sel = $("#similar-job");
  const jobs = [];
  for (const id of ids) {
    try { jobs.push({ id, job: await api(`/v1/jobs/${id}`), r: await getResult(id) }); }
    catch (exc) { jobs.push({ id, error: exc.message }); }
  }
  const ok = jobs.filter((j) => j.r);
  sel.replaceChildren(...ok.map((j) => el("option", { value: j.id }, j.job.label || j.id.slice(0, 8))));
  const msg = $("#compare-message");
  const errors = jobs.filter((j) => j.error).map((j) => `${j.id}: ${j.error}`);
  msg.textContent = ok.length < 2 ? "Select at least two jobs to compare." : "";
  if (errors.length) msg.textContent += ` ${errors.join("; ")}`;
  if (!ok.length) {
    ["plot-compare-hand", "plot-compare-speed"].forEach((p) => Plotly.purge(p));
    $("#compare-distances").replaceChildren();
    return;
  }
  const name = (j) => j.job.label || j.id.slice(0, 8);
  const all3d = ok.every((j) => j.r.analysis.hand[0].length === 3);
  const handTraces = ok.map((j, i) => {
    const h = j.r.analysis.hand;
    const base = { name: name(j), mode: "lines", line: { color: COLORS[i % COLORS.length], width: 3 } };
    return all3d ? { ...base, type: "scatter3d", x: column(h, 0), y: column(h, 1), z: column(h, 2) }
      : { ...base, x: column(h, 0), y: column(h, 1) };
  });
  const mixed = !all3d && ok.some((j) => j.r.analysis.hand[0].length === 3);
  Plotly.newPlot("plot-compare-hand", handTraces, all3d
    ? { margin: { t: 0, r: 0, b: 0, l: 0 }, scene: { aspectmode: "data" } }
    : { margin: { t: mixed ? 30 : 10, r: 10, b: 40, l: 55 }, title: mixed ? { text: "3D paths projected on x–y", font: { size: 12 } } : undefined,
      xaxis: { title: { text: "x (m)" } }, yaxis: { title: { text: "y (m)" }, scaleanchor: "x", scaleratio: 1 },
      legend: { orientation: "h", y: -0.2 } }, PLOT_CONFIG);
  Plotly.newPlot("plot-compare-speed", ok.map((j, i) => ({ x: j.r.analysis.t, y: j.r.analysis.speed, mode: "lines",
    name: name(j), line: { color: COLORS[i % COLORS.length] } })),
    { margin: { t: 10, r: 10, b: 40, l: 55 }, xaxis: { title: { text: "t (s)" } }, yaxis: { title: { text: "v (m/s)" }, rangemode: "tozero" },
      legend: { orientation: "h", y: -0.2 } }, PLOT_CONFIG);
  const rows = [el("tr", {}, el("th", {}, "A"), el("th", {}, "B"), el("th", {}, "d_AB (joint coefficients)"),
    el("th", {}, "d_AB (hand path, eq. 73)"))];
  for (let i = 0; i < ok.length; i++) for (let k = i + 1; k < ok.length; k++) {
    const d = distance(ok[i].r, ok[k].r), h = handPathDistance(ok[i].r, ok[k].r);
    const cell = (x) => (x.why ? el("td", { class: "why" }, x.why) : el("td", { class: "num dab" }, fmt(x.d, 6)));
    rows.push(el("tr", { "data-a": ok[i].id, "data-b": ok[k].id }, el("td", {}, name(ok[i])), el("td", {}, name(ok[k])), cell(d), cell(h)));
  }
  $("#compare-distances").replaceChildren(...rows);
}

async function findSimilar() {
  const out = $("#similar-result");
  const id = $("#similar-job").value;
  if (!id) { out.replaceChildren(el("p", { class: "muted" }, "Select a job above first.")); return; }
  const k = Number($("#similar-k").value) || 5;
  out.replaceChildren(el("p", { class: "muted" }, "searching…"));
  try {
    const res = await api("/v1/search", { method: "POST", body: JSON.stringify({ job_id: id, k }) });
    const items = Array.isArray(res) ? res : res.items || res.results || [];
    if (!items.length) { out.replaceChildren(el("p", { class: "muted" }, "No similar movements with the same signature.")); return; }
    const keys = Object.keys(items[0]).filter((key) => typeof items[0][key] !== "object");
    out.replaceChildren(el("table", { class: "similar" },
      el("tr", {}, keys.map((key) => el("th", {}, key)), el("th", {}, "")),
      items.map((it) => {
        const jid = it.job_id || it.id;
        return el("tr", {}, keys.map((key) => el("td", {}, typeof it[key] === "number" ? fmt(it[key]) : it[key])),
          el("td", {}, jid ? el("button", { type: "button", onclick: () => setCompareIds([...new Set([...compareIds, jid])]) }, "add to compare") : ""));
      })));
  } catch (exc) {
    out.replaceChildren(el("p", { class: "error" }, `Search failed: ${exc.message}`));
  }
}

/* --------------------------------------------------------------- start --------------- */

function setup() {
  setupSubmit();
  setupJob();
  $("#filter-state").addEventListener("change", () => { clearTimers(); showJobs(); });
  $("#filter-model").addEventListener("change", () => { clearTimers(); showJobs(); });
  $("#jobs-more").addEventListener("click", () => loadJobs(true));
  $("#compare-selected").addEventListener("click", () => setCompareIds([...selected]));
  $("#similar-go").addEventListener("click", findSimilar);
  if (typeof Plotly === "undefined") banner("Plotly did not load from /static/plotly.min.js; plots are unavailable.");
  window.addEventListener("hashchange", route);
  route();
}

document.addEventListener("DOMContentLoaded", setup);

/** Axis label of a coefficient vector: c_k for the Jacobi basis (eq. 13), a_k/b_k for Fourier (eqs 18-19). */
function coefficientAxisLabel(result) {
  return result && result.coefficients && result.coefficients.basis === "fourier" ? "a_k, b_k" : "c_k";
}

document.addEventListener("DOMContentLoaded", () => {
  const button = $("#token-button");
  if (!button) return;
  button.addEventListener("click", askToken);
  button.classList.toggle("active", Boolean(apiToken()));
});

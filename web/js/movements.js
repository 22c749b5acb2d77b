/* Measured movements (#/movements, #/movement/{id}): upload a CSV or C3D file, list the stored
 * movements, and for one: its samples with the fitted expansion, the residual, the nearest
 * computed movements overlaid (POST /v1/search from its movement_id), and the fit of a cost
 * mixture (fitform.js). */
import { api, ApiError, apiToken, banner, getResult } from "./api.js";
import { setupMovementFit, showMovementFit } from "./fitform.js";
import { $, COLORS, column, el, fmt, PLOT_CONFIG } from "./util.js";

/** POST the file as the body of /v1/movements:upload with the form's options as the query. */
async function upload(event) {
  event.preventDefault();
  const form = $("#movement-upload");
  const out = $("#movement-upload-result");
  const file = form.querySelector("input[type=file]").files[0];
  if (!file) { out.replaceChildren(el("p", { class: "error" }, "Choose a CSV or C3D file first.")); return; }
  const params = new URLSearchParams();
  for (const input of form.querySelectorAll("[data-param]")) {
    if (input.value !== "" && !(input.type === "checkbox" && !input.checked)) params.set(input.dataset.param, input.value);
  }
  if (!params.has("format")) params.set("format", /\.c3d$/i.test(file.name) ? "c3d" : "csv");
  out.replaceChildren(el("p", { class: "muted" }, `uploading ${file.name}…`));
  const token = apiToken();
  let response;
  try {
    response = await fetch(`/v1/movements:upload?${params}`, { method: "POST", body: file,
      headers: { "Content-Type": params.get("format") === "csv" ? "text/csv" : "application/octet-stream",
        "X-Filename": file.name, Accept: "application/json, application/problem+json",
        ...(token ? { Authorization: `Bearer ${token}` } : {}) } });
  } catch (exc) { banner(`Cannot reach the API (${exc.message}).`); return; }
  const body = await response.json().catch(() => ({}));
  if (!response.ok) {
    out.replaceChildren(el("p", { class: "error upload-error" }, `Upload refused (${response.status}): ${body.detail || body.title || ""}`));
    return;
  }
  out.replaceChildren(el("p", {}, `${body.items.length} movement(s) stored: `,
    ...body.items.map((m) => el("a", { href: `#/movement/${m.id}`, class: "movement-link" }, ` ${movementName(m)} `))),
  segmentsTable(body));
  await listMovements();
  if (body.items.length) location.hash = `#/movement/${body.items[0].id}`;
}

/** A movement's short name: its trial (or label, or id) and its segment index. */
function movementName(m) {
  const name = m.trial || m.label || m.id.slice(0, 8);
  return m.segment === null || m.segment === undefined ? name : `${name} #${m.segment}`;
}

function warningCodes(m) { return (m.warnings || []).map((w) => w.code).join(", "); }

/** The movements segment=auto found in an upload: window, speeds, warnings; each opens its movement. */
function segmentsTable(body) {
  if (!body.segments || !body.segments.length) return null;
  const found = (body.trials || []).map((t) => `${t.trial || "trial"}: ${t.found} found, ${t.discarded.length} discarded`).join("; ");
  return el("div", { id: "movement-segments" }, el("p", { class: "muted" }, `Segments (${found}; onset at ${fmt(body.trials[0].options.onset_fraction * 100, 3)} % of the peak speed)`),
    el("table", { class: "jobs segments" }, el("tr", {}, ["trial", "#", "window (s)", "peak speed (m/s)", "end speeds (m/s)", "warnings"].map((h) => el("th", {}, h))),
      ...body.segments.map((s) => el("tr", { "data-movement": s.movement_id },
        el("td", {}, s.trial || "—"), el("td", { class: "num" }, el("a", { href: `#/movement/${s.movement_id}` }, String(s.segment))),
        el("td", { class: "num" }, `${fmt(s.window[0], 4)} – ${fmt(s.window[1], 4)}`), el("td", { class: "num" }, fmt(s.peak_speed, 3)),
        el("td", { class: "num" }, `${fmt(s.start_speed, 2)} / ${fmt(s.end_speed, 2)}`),
        el("td", { class: s.warnings.length ? "warn-codes" : "muted" }, s.warnings.map((w) => w.code).join(", ") || "none")))));
}

function projectionsText(m) {
  return Object.entries(m.projections).map(([kind, p]) => `${kind} N=${p.order}`).join(", ");
}

export async function listMovements() {
  const table = $("#movements-table");
  let page;
  try { page = await api("/v1/movements?limit=50"); }
  catch (exc) { table.replaceChildren(el("tr", {}, el("td", { class: "error" }, exc.message))); return; }
  table.replaceChildren(el("tr", {}, ["created", "source", "subject / session / trial", "label", "projections", "warnings"].map((h) => el("th", {}, h))),
    ...page.items.map((m) => el("tr", { "data-id": m.id },
      el("td", {}, el("a", { href: `#/movement/${m.id}` }, new Date(m.created_at).toLocaleString())),
      el("td", {}, m.source), el("td", {}, movementName({ ...m, trial: [m.subject, m.session, m.trial].filter(Boolean).join(" / ") || "—" })),
      el("td", {}, m.label || "—"), el("td", {}, projectionsText(m)),
      el("td", { class: m.warnings && m.warnings.length ? "warn-codes" : "muted" }, warningCodes(m) || "—"))));
  $("#movements-empty").hidden = page.items.length > 0;
}

export function showMovements() {
  $("#movement-detail").hidden = true;
  listMovements();
}

/** The hand x-y of a movement's samples (a hand path, or the fit of the hand path of joint samples). */
function handOf(m) {
  const s = m.samples;
  if (s.x) return [s.x, s.y];
  const fit = s.fitted && (s.fitted.hand_chord || s.fitted.hand_path);
  return fit ? fit : null;
}

function plotSamples(m) {
  const s = m.samples, fitted = s.fitted || {};
  const traces = [];
  let layout;
  if (m.source === "hand_path") {
    traces.push({ x: s.x, y: s.y, mode: "markers", name: "samples", marker: { size: 4, color: COLORS[0] } });
    const fit = fitted.hand_chord;
    if (fit) traces.push({ x: fit[0], y: fit[1], mode: "lines", name: `projection (chord frame, N=${m.projections.hand_chord.order})`, line: { color: COLORS[1], width: 2 } });
    layout = { xaxis: { title: { text: "x (m)" } }, yaxis: { title: { text: "y (m)" }, scaleanchor: "x", scaleratio: 1 } };
  } else {
    const t = s.t;
    s.values.forEach((row, i) => {
      traces.push({ x: t, y: row, mode: "markers", name: `q${i + 1} samples`, marker: { size: 3, color: COLORS[i % COLORS.length] } });
      if (fitted.joint) traces.push({ x: t, y: fitted.joint[i], mode: "lines", name: `q${i + 1} projection (N=${m.projections.joint.order})`,
        line: { color: COLORS[i % COLORS.length], width: 2 } });
    });
    layout = { xaxis: { title: { text: "t (s)" } }, yaxis: { title: { text: "q (rad)" } } };
  }
  Plotly.newPlot("plot-movement-samples", traces, { margin: { t: 10, r: 10, b: 40, l: 60 }, legend: { orientation: "h", y: -0.2 }, ...layout }, PLOT_CONFIG);
}

function plotResidual(m) {
  const s = m.samples, fitted = s.fitted || {};
  const traces = [];
  const x = s.t || (s.x || []).map((_, j) => j);
  if (m.source === "hand_path" && fitted.hand_chord) {
    const r = s.x.map((xj, j) => Math.hypot(xj - fitted.hand_chord[0][j], s.y[j] - fitted.hand_chord[1][j]));
    traces.push({ x, y: r, mode: "lines", name: "|sample − projection| (m)", line: { color: COLORS[0] } });
  } else if (fitted.joint) {
    s.values.forEach((row, i) => traces.push({ x, y: row.map((v, j) => v - fitted.joint[i][j]), mode: "lines",
      name: `q${i + 1} residual (rad)`, line: { color: COLORS[i % COLORS.length] } }));
  }
  Plotly.newPlot("plot-movement-residual", traces, { margin: { t: 10, r: 10, b: 40, l: 60 },
    xaxis: { title: { text: s.t ? "t (s)" : "sample" } }, yaxis: { title: { text: "residual" } }, legend: { orientation: "h", y: -0.25 } }, PLOT_CONFIG);
  const rows = Object.entries(m.projections).map(([kind, p]) => el("tr", { "data-kind": kind },
    el("td", {}, kind), el("td", {}, p.signature), el("td", { class: "num" }, p.order),
    el("td", {}, p.order_rule.rule), el("td", { class: "num" }, fmt(p.order_rule.noise, 3)), el("td", { class: "num" }, fmt(p.rms_residual, 3))));
  $("#movement-projections").replaceChildren(el("tr", {}, ["kind", "signature", "N", "order rule", "noise", "RMS residual"].map((h) => el("th", {}, h))), ...rows);
}

async function plotNearest(m) {
  const out = $("#movement-nearest");
  const kind = m.projections.hand_chord ? "hand_chord" : "joint";
  let res;
  try { res = await api("/v1/search", { method: "POST", body: JSON.stringify({ movement_id: m.id, kind, k: 5 }) }); }
  catch (exc) { out.replaceChildren(el("p", { class: "error" }, `Search failed: ${exc.message}`)); return; }
  const items = res.items;
  out.replaceChildren(items.length
    ? el("table", { class: "similar nearest" }, el("tr", {}, ["d_AB", "job", "label", "model", "cost"].map((h) => el("th", {}, h))),
      ...items.map((it) => el("tr", { "data-job": it.job_id }, el("td", { class: "num" }, fmt(it.distance, 4)),
        el("td", {}, el("a", { href: `#/job/${it.job_id}` }, it.job_id.slice(0, 8))), el("td", {}, it.label || "—"),
        el("td", {}, it.model), el("td", {}, it.cost_type))))
    : el("p", { class: "muted" }, res.message || "No computed movement of this signature."));
  const hand = handOf(m);
  const traces = hand ? [{ x: hand[0], y: hand[1], mode: "lines", name: "measured", line: { color: "#000", width: 3 } }] : [];
  for (const [i, it] of items.entries()) {
    try {
      const r = await getResult(it.job_id);
      const h = r.analysis && r.analysis.hand;
      if (h && h[0].length === 2) traces.push({ x: column(h, 0), y: column(h, 1), mode: "lines",
        name: `${it.label || it.job_id.slice(0, 8)} (d=${fmt(it.distance, 3)})`, line: { color: COLORS[(i + 1) % COLORS.length], dash: "dash" } });
    } catch (exc) { if (!(exc instanceof ApiError)) throw exc; }
  }
  Plotly.newPlot("plot-movement-nearest", traces, { margin: { t: 10, r: 10, b: 40, l: 60 },
    xaxis: { title: { text: "x (m)" } }, yaxis: { title: { text: "y (m)" }, scaleanchor: "x", scaleratio: 1 }, legend: { orientation: "h", y: -0.2 } }, PLOT_CONFIG);
}

/** The movement's warnings (not at rest, several peaks, out of plane, ...) under its title. */
function showWarnings(m) {
  const list = $("#movement-warnings");
  const warnings = m.warnings || [];
  list.hidden = warnings.length === 0;
  list.replaceChildren(...warnings.map((w) => el("li", { class: "warning", "data-code": w.code }, el("strong", {}, w.code), `: ${w.message}`)));
}

/** The other movements found in the same upload, each a link (segment=auto). */
async function showSiblings(m) {
  const out = $("#movement-siblings");
  out.replaceChildren();
  if (!m.upload_id || m.segment === null || m.segment === undefined) return;
  let page;
  try { page = await api(`/v1/movements?upload_id=${encodeURIComponent(m.upload_id)}&limit=200`); }
  catch (exc) { out.replaceChildren(el("span", { class: "error" }, exc.message)); return; }
  const items = page.items.filter((s) => s.trial === m.trial).sort((a, b) => a.segment - b.segment);
  out.replaceChildren(el("span", { class: "muted" }, "Segments of this upload: "),
    ...items.map((s) => s.id === m.id ? el("strong", { "data-segment": s.segment }, ` #${s.segment} `)
      : el("a", { href: `#/movement/${s.id}`, "data-segment": s.segment }, ` #${s.segment} `)));
}

const DEG = 180 / Math.PI;

/** The plane report of a movement made from markers: normal, angles, out-of-plane RMS,
 * the arm's lengths and branch, and the figure of the hand's distance from the plane. */
function showPlane(m) {
  const card = $("#movement-plane");
  const p = m.details.plane_fit;
  card.hidden = !p;
  if (!p) return;
  const lengths = m.details.lengths || {};
  const rows = [
    ["plane", p.mode === "auto" ? `fitted (closest file plane ${p.closest_axis_plane}, ${fmt(p.tilt * DEG, 3)}° off it)` : `file plane ${p.mode}`],
    ["normal (file axes)", p.normal.map((v) => fmt(v, 3)).join(", ")],
    ["angle to the file planes", Object.entries(p.plane_angles).map(([k, v]) => `${k} ${fmt(v * DEG, 3)}°`).join(", ")],
    ["out of plane (RMS / max)", `${fmt(p.out_of_plane_rms * 1e3, 3)} / ${fmt(p.out_of_plane_max * 1e3, 3)} mm (warned above ${fmt(p.threshold * 1e3, 3)} mm)`],
  ];
  if (lengths.measured) rows.push(["segment lengths measured (3-D)", `l1 ${fmt(lengths.measured.l1, 4)} m, l2 ${fmt(lengths.measured.l2, 4)} m`]);
  if (lengths.used) rows.push(["lengths used", Object.entries(lengths.used).map(([k, v]) => `${k} ${fmt(v, 4)} m (${lengths.source[k]})`).join(", ")]);
  if (m.details.elbow_branch) rows.push(["elbow branch", `${m.details.elbow_branch.branch} (${fmt(m.details.elbow_branch.agreement * 100, 3)} % of samples)`]);
  $("#movement-plane-table").replaceChildren(...rows.map(([k, v]) => el("tr", {}, el("th", {}, k), el("td", { "data-row": k }, v))));
  const s = m.samples, d = s.out_of_plane || [];
  const t = s.t || d.map((_, j) => j);
  const mm = d.map((v) => v * 1e3), edge = [t[0], t[t.length - 1]];
  Plotly.newPlot("plot-movement-plane", [
    { x: t, y: mm, mode: "lines", name: "hand's distance from the plane (mm)", line: { color: COLORS[0] } },
    { x: edge, y: [p.out_of_plane_rms * 1e3, p.out_of_plane_rms * 1e3], mode: "lines", name: "RMS", line: { color: COLORS[2], dash: "dot" } },
    { x: edge, y: [p.threshold * 1e3, p.threshold * 1e3], mode: "lines", name: "warning threshold", line: { color: COLORS[1], dash: "dash" } },
  ], { margin: { t: 10, r: 10, b: 40, l: 60 }, xaxis: { title: { text: s.t ? "t (s)" : "sample" } },
    yaxis: { title: { text: "out of plane (mm)" } }, legend: { orientation: "h", y: -0.25 } }, PLOT_CONFIG);
}

export async function showMovement(id) {
  await listMovements();
  const detail = $("#movement-detail");
  let m;
  try { m = await api(`/v1/movements/${id}`); }
  catch (exc) { detail.hidden = false; $("#movement-title").textContent = `Movement ${id}: ${exc.message}`; return; }
  detail.hidden = false;
  const names = [m.subject, m.session, m.trial].filter(Boolean).join(" / ") || m.label || m.id.slice(0, 8);
  $("#movement-title").textContent = `Movement ${movementName({ ...m, trial: names })} (${m.source})`;
  $("#movement-notes").textContent = (m.details.notes || []).join(" ");
  showWarnings(m);
  showPlane(m);
  await showSiblings(m);
  plotSamples(m);
  plotResidual(m);
  await showMovementFit(m);
  await plotNearest(m);
}

export function setupMovements() {
  $("#movement-upload").addEventListener("submit", upload);
  setupMovementFit();
}

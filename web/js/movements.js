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
  // C3D, TRC, Nexus CSV and CSV are told apart by the service from the file's first bytes.
  out.replaceChildren(el("p", { class: "muted" }, `uploading ${file.name}…`));
  const token = apiToken();
  let response;
  try {
    response = await fetch(`/v1/movements:upload?${params}`, { method: "POST", body: file,
      headers: { "Content-Type": /\.csv$/i.test(file.name) ? "text/csv" : "application/octet-stream",
        "X-Filename": file.name, Accept: "application/json, application/problem+json",
        ...(token ? { Authorization: `Bearer ${token}` } : {}) } });
  } catch (exc) { banner(`Cannot reach the API (${exc.message}).`); return; }
  const body = await response.json().catch(() => ({}));
  if (!response.ok) {
    out.replaceChildren(el("p", { class: "error upload-error" }, `Upload refused (${response.status}): ${body.detail || body.title || ""}`));
    return;
  }
  out.replaceChildren(el("p", {}, `${body.items.length} movement(s) stored: `,
    ...body.items.map((m) => el("a", { href: `#/movement/${m.id}`, class: "movement-link" }, ` ${m.trial || m.label || m.id.slice(0, 8)} `))));
  await listMovements();
  if (body.items.length) location.hash = `#/movement/${body.items[0].id}`;
}

function projectionsText(m) {
  return Object.entries(m.projections).map(([kind, p]) => `${kind} N=${p.order}`).join(", ");
}

export async function listMovements() {
  const table = $("#movements-table");
  let page;
  try { page = await api("/v1/movements?limit=50"); }
  catch (exc) { table.replaceChildren(el("tr", {}, el("td", { class: "error" }, exc.message))); return; }
  table.replaceChildren(el("tr", {}, ["created", "source", "subject / session / trial", "label", "projections"].map((h) => el("th", {}, h))),
    ...page.items.map((m) => el("tr", { "data-id": m.id },
      el("td", {}, el("a", { href: `#/movement/${m.id}` }, new Date(m.created_at).toLocaleString())),
      el("td", {}, m.source), el("td", {}, [m.subject, m.session, m.trial].filter(Boolean).join(" / ") || "—"),
      el("td", {}, m.label || "—"), el("td", {}, projectionsText(m)))));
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

export async function showMovement(id) {
  await listMovements();
  const detail = $("#movement-detail");
  let m;
  try { m = await api(`/v1/movements/${id}`); }
  catch (exc) { detail.hidden = false; $("#movement-title").textContent = `Movement ${id}: ${exc.message}`; return; }
  detail.hidden = false;
  $("#movement-title").textContent = `Movement ${[m.subject, m.session, m.trial].filter(Boolean).join(" / ") || m.label || m.id.slice(0, 8)} (${m.source})`;
  $("#movement-notes").textContent = (m.details.notes || []).join(" ");
  plotSamples(m);
  plotResidual(m);
  await showMovementFit(m);
  await plotNearest(m);
}

export function setupMovements() {
  $("#movement-upload").addEventListener("submit", upload);
  setupMovementFit();
}

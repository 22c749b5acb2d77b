/* Fits of cost mixtures (#/fits list, #/fit/{id} view): the weights (bars), the d_AB
 * landscape over the simplex (a curve for two terms, a ternary plot for three), and the
 * measured movement overlaid with the prediction (joint angles, hand path, speed). */
import { api } from "./api.js";
import { $, COLORS, column, el, fmt, later, PLOT_CONFIG, TERMINAL } from "./util.js";

const LAYOUT = { margin: { t: 10, r: 10, b: 45, l: 60 }, legend: { orientation: "h", y: -0.25 } };

/** A term's cost spec in a few words (its fields; no cost names in the dashboard's code). */
export function termName(cost) {
  return Object.entries(cost).map(([k, v]) => (k === "type" ? v : `${k}=${v}`)).join(" ");
}

export async function showFits() {
  const body = $("#fits-table tbody");
  const page = await api("/v1/fits?limit=100");
  body.replaceChildren(...page.items.map((f) => el("tr", { "data-id": f.id },
    el("td", {}, verdictBadge(f.verdict)),
    el("td", {}, el("span", { class: `state state-${f.state}` }, f.state)),
    el("td", {}, el("a", { href: `#/fit/${f.id}` }, f.label || f.id.slice(0, 8))),
    el("td", {}, f.method),
    el("td", {}, f.phase),
    el("td", { class: "num" }, f.raw_weights ? f.raw_weights.map((w) => fmt(w, 3)).join(" / ") : "—"),
    el("td", {}, f.movement_id ? el("a", { href: `#/movement/${f.movement_id}` }, f.movement_id.slice(0, 8)) : "—"),
    el("td", { title: f.created_at }, new Date(f.created_at).toLocaleTimeString()))));
  $("#fits-empty").hidden = page.items.length > 0;
  if (page.items.some((f) => !TERMINAL.has(f.state))) later(() => { if (!$("#view-fits").hidden) showFits(); }, 1500);
}

/** The verdict of a fit as a badge ("—" before it has one). */
export function verdictBadge(verdict) {
  if (!verdict) return "—";
  return el("span", { class: `verdict verdict-${verdict}` }, verdict.replace("_", " "));
}

/** A fit's title: its label (not prefixed when it already says "fit"), else its id. */
export function fitTitle(fit) {
  const label = fit.label || fit.id.slice(0, 8);
  return /^fit\b/i.test(label) ? label : `Fit ${label}`;
}

/** Two-link planar forward kinematics for a model spec with l1 and l2 and two joints (the
 * dashboard draws the measured hand path with it); null otherwise. */
function planarHand(model, q) {
  if (model.l1 === undefined || model.l2 === undefined || !q.length || q[0].length !== 2) return null;
  const { l1, l2 } = model;
  return q.map(([a, b]) => [l1 * Math.cos(a) + l2 * Math.cos(a + b), l1 * Math.sin(a) + l2 * Math.sin(a + b)]);
}

/** The 4-DOF arm's elbow and hand (eqs 104-106, shoulder at the origin, z up) for a model
 * spec with l1 and l2 and four joints (theta, eta, zeta, phi); null otherwise. */
function arm4Points(model, q) {
  if (model.l1 === undefined || model.l2 === undefined || !q.length || q[0].length !== 4) return null;
  const { l1, l2 } = model;
  return q.map(([th, eta, ze, ph]) => {
    const [st, ct, se, ce, sz, cz, sp, cp] = [th, th, eta, eta, ze, ze, ph, ph].map((a, i) => (i % 2 ? Math.cos(a) : Math.sin(a)));
    const elbow = [-l1 * se * st, l1 * ce * st, -l1 * ct];
    const hand = [
      elbow[0] - l2 * (cp * se * st + sp * (cz * se * ct + sz * ce)),
      elbow[1] + l2 * (cp * ce * st + sp * (cz * ce * ct - sz * se)),
      elbow[2] + l2 * (sp * cz * st - cp * ct)];
    return { elbow, hand };
  });
}

/** The measured and predicted hand paths of a 4-DOF arm in 3-D, with the arm (shoulder,
 * elbow, hand) drawn at the start, middle and end of the measured movement. */
function renderArm3d(measured, predictedHand) {
  const hands = measured.map((p) => p.hand);
  const traces = [{ type: "scatter3d", mode: "markers", name: "measured", x: column(hands, 0), y: column(hands, 1), z: column(hands, 2),
    marker: { size: 2, color: COLORS[0] } }];
  if (predictedHand) traces.push({ type: "scatter3d", mode: "lines", name: "predicted", x: column(predictedHand, 0), y: column(predictedHand, 1),
    z: column(predictedHand, 2), line: { color: COLORS[1], width: 4 } });
  [0, Math.floor(measured.length / 2), measured.length - 1].forEach((j, k) => {
    const pts = [[0, 0, 0], measured[j].elbow, measured[j].hand];
    traces.push({ type: "scatter3d", mode: "lines+markers", name: ["arm at start", "arm at middle", "arm at end"][k],
      x: column(pts, 0), y: column(pts, 1), z: column(pts, 2), line: { color: COLORS[3 + k], width: 6 }, marker: { size: 3 } });
  });
  const axis = (name) => ({ title: { text: `${name} (m)` } });
  Plotly.newPlot("plot-fit-hand", traces, { ...LAYOUT, scene: { xaxis: axis("x"), yaxis: axis("y"), zaxis: axis("z"), aspectmode: "data" } }, PLOT_CONFIG);
}

function speedOf(t, hand) {
  const v = [];
  for (let j = 1; j < t.length; j++) {
    const d = Math.hypot(...hand[j].map((x, i) => x - hand[j - 1][i]));
    v.push([(t[j] + t[j - 1]) / 2, d / (t[j] - t[j - 1])]);
  }
  return v;
}

function renderWeights(fit) {
  const r = fit.result, names = r.terms.map(termName);
  const traces = [{ type: "bar", name: "raw weight", x: names, y: r.raw_weights,
    error_y: { type: "data", array: r.uncertainty, visible: true }, marker: { color: COLORS[0] } }];
  if (r.weights) traces.push({ type: "bar", name: "share of effort", x: names, y: r.weights, marker: { color: COLORS[2] } });
  Plotly.newPlot("plot-fit-weights", traces, { ...LAYOUT, barmode: "group", yaxis: { title: { text: "weight" }, range: [0, 1] } }, PLOT_CONFIG);
}

function renderLandscape(fit) {
  const r = fit.result, ok = r.landscape.filter((p) => p.distance !== null);
  const k = r.terms.length;
  if (k === 3) {
    Plotly.newPlot("plot-fit-landscape", [{ type: "scatterternary", mode: "markers", name: "grid",
      a: ok.map((p) => p.weights[0]), b: ok.map((p) => p.weights[1]), c: ok.map((p) => p.weights[2]),
      text: ok.map((p) => `d_AB ${fmt(p.distance, 4)}`),
      marker: { size: 12, color: ok.map((p) => p.distance), colorscale: "Viridis", showscale: true } },
    { type: "scatterternary", mode: "markers", name: "fit", a: [r.raw_weights[0]], b: [r.raw_weights[1]], c: [r.raw_weights[2]],
      marker: { size: 14, symbol: "x", color: COLORS[1] } }],
    { ...LAYOUT, ternary: { aaxis: { title: { text: termName(r.terms[0]) } }, baxis: { title: { text: termName(r.terms[1]) } },
      caxis: { title: { text: termName(r.terms[2]) } } } }, PLOT_CONFIG);
    return;
  }
  if (k === 2) {
    Plotly.newPlot("plot-fit-landscape", [
      { x: ok.map((p) => p.weights[0]), y: ok.map((p) => p.distance), mode: "lines+markers", name: "grid d_AB" },
      { x: [r.raw_weights[0]], y: [r.distance], mode: "markers", name: "fit", marker: { size: 12, symbol: "x", color: COLORS[1] } }],
    { ...LAYOUT, xaxis: { title: { text: `raw weight of ${termName(r.terms[0])}` } }, yaxis: { title: { text: "d_AB" } } }, PLOT_CONFIG);
    return;
  }
  $("#plot-fit-landscape").replaceChildren(el("table", { class: "distances" },
    ...ok.map((p) => el("tr", {}, el("td", {}, p.weights.map((w) => fmt(w, 3)).join(" / ")), el("td", { class: "num" }, fmt(p.distance, 4))))));
}

function renderOverlay(fit, predicted) {
  const m = fit.result.measured, tr = predicted.trajectory, n = tr.q[0].length;
  const joints = [];
  for (let i = 0; i < n; i++) {
    joints.push({ x: m.t, y: column(m.q, i), mode: "markers", name: `measured q${i + 1}`, marker: { size: 4, color: COLORS[i] } });
    joints.push({ x: tr.t, y: column(tr.q, i), mode: "lines", name: `predicted q${i + 1}`, line: { color: COLORS[i] } });
  }
  Plotly.newPlot("plot-fit-joints", joints, { ...LAYOUT, xaxis: { title: { text: "t (s)" } }, yaxis: { title: { text: "q (rad)" } } }, PLOT_CONFIG);
  const arm = arm4Points(fit.model, m.q), a = predicted.analysis || {};
  const measuredHand = arm ? arm.map((p) => p.hand) : planarHand(fit.model, m.q);
  if (arm) renderArm3d(arm, a.hand);
  else {
    const hand = [];
    if (measuredHand) hand.push({ x: column(measuredHand, 0), y: column(measuredHand, 1), mode: "markers", name: "measured", marker: { size: 4, color: COLORS[0] } });
    if (a.hand) hand.push({ x: column(a.hand, 0), y: column(a.hand, 1), mode: "lines", name: "predicted", line: { color: COLORS[1] } });
    Plotly.newPlot("plot-fit-hand", hand, { ...LAYOUT, xaxis: { title: { text: "x (m)" } }, yaxis: { title: { text: "y (m)" }, scaleanchor: "x" } }, PLOT_CONFIG);
  }
  const speed = [];
  if (measuredHand) {
    const v = speedOf(m.t, measuredHand);
    speed.push({ x: column(v, 0), y: column(v, 1), mode: "markers", name: "measured (differences)", marker: { size: 4, color: COLORS[0] } });
  }
  if (a.speed) speed.push({ x: a.t, y: a.speed, mode: "lines", name: "predicted", line: { color: COLORS[1] } });
  Plotly.newPlot("plot-fit-speed", speed, { ...LAYOUT, xaxis: { title: { text: "t (s)" } }, yaxis: { title: { text: "v (m/s)" } } }, PLOT_CONFIG);
}

export async function showFit(id) {
  const fit = await api(`/v1/fits/${encodeURIComponent(id)}`);
  $("#fit-title").textContent = fitTitle(fit);
  const state = $("#fit-state");
  state.textContent = fit.state;
  state.className = `state state-${fit.state}`;
  const back = $("#fit-movement-link"); // the stored movement the fit was made from
  back.hidden = !fit.movement_id;
  if (fit.movement_id) {
    back.href = `#/movement/${fit.movement_id}`;
    back.textContent = `measured movement ${fit.movement_id.slice(0, 8)}`;
  }
  const p = fit.progress || {};
  $("#fit-progress").textContent = TERMINAL.has(fit.state) ? "" : `${fit.phase}: jobs ${p.jobs_finished}/${p.jobs}`;
  $("#fit-message").textContent = fit.error || "";
  $("#fit-cancel").hidden = TERMINAL.has(fit.state);
  $("#fit-cancel").onclick = async () => { await api(`/v1/fits/${fit.id}:cancel`, { method: "POST" }); showFit(fit.id); };
  const r = fit.result;
  $("#fit-results").hidden = !r;
  if (!r) { later(() => { if (!$("#view-fit").hidden) showFit(id); }, 1000); return; }
  const a = r.assessment;
  $("#fit-summary").replaceChildren(
    el("div", { id: "fit-verdict" }, el("b", {}, "verdict "), verdictBadge(a && a.verdict),
      a ? ` ${fmt(a.rms_over_noise, 3)}× the noise, ${fmt(100 * a.rms_over_amplitude, 3)} % of the amplitude` : ""),
    ...(a ? a.reasons : []).map((x) => el("div", { class: "reason", "data-code": x.code }, x.message)),
    el("div", {}, el("b", {}, "method "), r.method),
    el("div", {}, el("b", {}, "d_AB "), fmt(r.distance, 5)),
    el("div", {}, el("b", {}, "rms "), r.rms ? `${fmt(r.rms.rad, 4)} rad (${fmt(r.rms.deg, 3)}°)`
      + (r.rms.hand_m != null ? `, hand ${fmt(1000 * r.rms.hand_m, 3)} mm` : "") : "—"),
    el("div", {}, el("b", {}, "prediction "), el("a", { href: `#/job/${r.prediction_job_id}` }, r.prediction_job_id.slice(0, 8))),
    ...r.failed.map((f) => el("div", { class: "errors" }, `failed grid point ${f.weights.join(" / ")}: ${f.error}`)));
  renderWeights(fit);
  renderLandscape(fit);
  try { renderOverlay(fit, await api(`/v1/jobs/${r.prediction_job_id}/result`)); }
  catch (exc) { $("#fit-message").textContent = `prediction: ${exc.message}`; }
}

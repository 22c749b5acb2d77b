/* The job view's plots: joints, hand path and arm (2D or 3D), speed, power law, coefficients, residuals. */
import { coordNames, coordUnit, handNames, statusMessage } from "./catalog.js";
import { $, COLORS, column, el, fmt, PLOT_CONFIG } from "./util.js";

export function renderJoints(r) {
  const tr = r.trajectory, n = r.n, names = coordNames(r.model, n), u = coordUnit(r.model);
  const traces = [];
  const rows = [["q", tr.q, u], ["dq", tr.dq, `${u}/s`], ["ddq", tr.ddq, `${u}/s²`]].filter((x) => x[1]);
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
  rows.forEach(([key, , unit], row) => {
    layout[row ? `yaxis${row + 1}` : "yaxis"] = { title: { text: `${key} (${unit})` }, automargin: true };
  });
  Plotly.newPlot("plot-joints", traces, layout, PLOT_CONFIG);
}

/** The arm at a few instants: its joints from the base to the hand, as the result draws them
 * (analysis.arm, from the model's chain), or null if the model has no links to draw. */
export function armPoints(r) {
  const arm = r.analysis && r.analysis.arm;
  if (!arm || !arm.points || !arm.points.length) return null;
  return arm.points.map((points, k) => ({ t: arm.t[k], points }));
}

export function renderHand(r) {
  const hand = (r.analysis && r.analysis.hand) || [];
  const dim = hand.length ? hand[0].length : 2;
  const arms = armPoints(r);
  const traces = [];
  if (dim === 3) {
    $("#hand-title").textContent = "Hand path (3D) and arm";
    traces.push({ type: "scatter3d", mode: "lines", name: "hand path", x: column(hand, 0), y: column(hand, 1), z: column(hand, 2),
      line: { color: COLORS[0], width: 5 } });
    (arms || []).forEach((a, k) => traces.push({ type: "scatter3d", mode: "lines+markers", name: "arm (5 instants)",
      hovertext: `t=${fmt(a.t, 3)} s`,
      x: column(a.points, 0), y: column(a.points, 1), z: column(a.points, 2),
      line: { color: "#777", width: 3 }, marker: { size: 3, color: "#444" }, showlegend: k === 0, legendgroup: "arm" }));
    Plotly.newPlot("plot-hand", traces, { margin: { t: 10, r: 10, b: 10, l: 10 },
      scene: scene3d(handNames(r.model, 3)), legend: { orientation: "h", y: 0 } }, PLOT_CONFIG);
    return;
  }
  $("#hand-title").textContent = arms ? "Hand path and arm" : "Hand path";
  traces.push({ x: column(hand, 0), y: column(hand, 1), mode: "lines", name: "hand path", line: { color: COLORS[0], width: 3 } });
  (arms || []).forEach((a, k) => traces.push({ x: column(a.points, 0), y: column(a.points, 1), mode: "lines+markers",
    name: "arm", legendgroup: "arm", showlegend: k === 0, hovertext: `t=${fmt(a.t, 3)} s`,
    line: { color: "rgba(90,90,90,0.6)", width: 2 }, marker: { size: 5, color: "#555" } }));
  if (hand.length) traces.push({ x: [hand[0][0], hand[hand.length - 1][0]], y: [hand[0][1], hand[hand.length - 1][1]],
    mode: "markers", name: "start / end", marker: { size: 9, color: [COLORS[2], COLORS[1]] } });
  const [hx, hy] = handNames(r.model, 2);
  Plotly.newPlot("plot-hand", traces, { margin: { t: 10, r: 10, b: 40, l: 55 },
    xaxis: { title: { text: `${hx} (m)` }, automargin: true },
    yaxis: { title: { text: `${hy} (m)` }, scaleanchor: "x", scaleratio: 1, automargin: true },
    legend: { orientation: "h", y: -0.2 } }, PLOT_CONFIG);
}

/** A 3D scene with the hand coordinates' names and units on its axes (title objects: plotly.js 4). */
export function scene3d(names) {
  const axis = (name) => ({ title: { text: `${name} (m)` } });
  // The camera a little further out than plotly's default, so that the axis titles stay in view.
  return { aspectmode: "data", camera: { eye: { x: 1.6, y: 1.6, z: 1.1 } },
    xaxis: axis(names[0]), yaxis: axis(names[1]), zaxis: axis(names[2]) };
}

/** The bars of one coordinate's coefficients with their real indices: c_k, k = 0..N (Jacobi,
 * eq. 13), or a_k and b_k, k = 1..N, from [a_1, b_1, ..., a_N, b_N] (Fourier, eqs 18-19). */
export function coefficientSeries(basis, values) {
  if (basis !== "fourier") return [{ name: "", k: values.map((_, k) => k), y: values }];
  const half = Array.from({ length: values.length / 2 }, (_, i) => i);
  return [
    { name: "a_k", k: half.map((i) => i + 1), y: half.map((i) => values[2 * i]) },
    { name: "b_k", k: half.map((i) => i + 1), y: half.map((i) => values[2 * i + 1]) },
  ];
}

export function renderSpeed(r) {
  const a = r.analysis || {};
  Plotly.newPlot("plot-speed", [{ x: a.t, y: a.speed, mode: "lines", name: "speed", line: { color: COLORS[0] } }],
    { margin: { t: 10, r: 10, b: 40, l: 55 }, xaxis: { title: { text: "t (s)" }, automargin: true },
      yaxis: { title: { text: "v (m/s)" }, rangemode: "tozero", automargin: true } }, PLOT_CONFIG);
}

export function renderPowerLaw(r) {
  const a = r.analysis || {};
  const card = $("#card-powerlaw");
  if (a.beta === undefined || a.beta === null || !a.curvature) { card.hidden = true; return; }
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

export function renderCoefficients(r) {
  const c = r.coefficients;
  if (!c || !c.values) { Plotly.purge("plot-coefficients"); return; }
  const names = coordNames(r.model, c.values.length);
  const traces = c.values.flatMap((vals, i) => coefficientSeries(c.basis, vals).map((series, j) => ({
    type: "bar", name: series.name ? `${names[i]}: ${series.name}` : names[i], x: series.k, y: series.y,
    marker: { color: COLORS[(2 * i + j) % COLORS.length] } })));
  Plotly.newPlot("plot-coefficients", traces, { barmode: "group", margin: { t: 30, r: 10, b: 40, l: 55 },
    title: { text: `${c.signature}`, font: { size: 12 } }, xaxis: { title: { text: "k" }, dtick: 1, automargin: true },
    yaxis: { title: { text: coefficientAxisLabel(r) }, automargin: true }, legend: { orientation: "h", y: -0.2 } }, PLOT_CONFIG);
}

/** Decades between log-axis ticks so that values spanning many decades get about five ticks. */
export function decadeStep(values) {
  const positive = values.filter((v) => v > 0);
  if (!positive.length) return 1;
  const decades = Math.log10(Math.max(...positive) / Math.min(...positive));
  return Math.max(1, Math.ceil(decades / 5));
}

export function renderResiduals(r) {
  const s = r.stages || {}, p = s.paramopt || {}, sh = s.shooting, integ = s.integration;
  // A stage's message is the one of the solver's table (carried by the block, else from the catalog).
  const said = (stage, block) => (block ? block.message || statusMessage(stage, block.status) : "");
  const rows = [
    ["", "parameter optimization", "multiple shooting"],
    ["status", p.status || "", sh ? sh.status : "not run"],
    ["", said("paramopt", p), said("shooting", sh)],
    ["order N", p.order, ""],
    ["iterations", p.iterations, sh ? sh.iterations : ""],
    ["cost C", fmt(p.cost, 9), sh ? fmt(sh.cost, 9) : ""],
    ["E_max (eq. 58)", fmt(p.emax, 3), sh ? fmt(sh.emax, 3) : ""],
    ["defect", "", sh ? fmt(sh.defect, 3) : ""],
    ["boundary residual", "", sh ? fmt(sh.boundary_residual, 3) : ""],
    ["relative residual (node jets)", "", sh && sh.relative_residual != null
      ? `${fmt(sh.relative_residual, 3)} (floor ${fmt(sh.relative_residual_floor, 3)})` : ""],
    ["integration error (rad)", "", sh ? fmt(sh.integration_error, 3) : ""],
    ["cost error", "", sh ? fmt(sh.cost_error, 3) : ""],
    ["integration error control", "", integ ? said("integration", integ) : ""],
    ["grid", "", sh && sh.intervals ? `${sh.intervals} intervals × ${sh.substeps} substeps` : ""],
    ["seconds", fmt(p.seconds, 3), sh ? fmt(sh.seconds, 3) : ""],
    ...certificateRows(r.certificate),
  ];
  $("#residuals").replaceChildren(...rows.map((row, i) => el("tr", {},
    row.map((cell, j) => el(i === 0 || j === 0 ? "th" : "td", { class: j ? "num" : "" }, cell ?? "")))));
  const hist = sh && sh.residual_history;
  if (hist && hist.length) {
    Plotly.newPlot("plot-residual-history", [{ y: hist, x: hist.map((_, k) => k), mode: "lines+markers", name: "Newton residual" }],
      { margin: { t: 10, r: 10, b: 35, l: 55 }, xaxis: { title: { text: "Newton iteration" }, dtick: 1 },
        // Ticks on whole decades, about five, labelled 1e-5 (plotly's own log labels read "1, 5, 2, 0.1, 5").
        yaxis: { type: "log", title: { text: "residual" }, dtick: decadeStep(hist), tickformat: ".0e", automargin: true } },
      PLOT_CONFIG);
  } else Plotly.purge("plot-residual-history");
}

/** Rows of the second-variation certificate (README, "Verdicts") for the residual table. */
export function certificateRows(cert) {
  if (!cert) return [["verdict", "", "none (no certificate)"]];
  const conj = cert.conjugate_point || {}, leg = cert.legendre || {}, hess = cert.hessian || {};
  return [
    ["verdict", "", cert.verdict],
    ["Legendre: min eigenvalue", "", `${fmt(leg.min_eigenvalue, 3)} (${leg.holds ? "holds" : "fails"})`],
    ["conjugate point", "", conj.found ? `t = ${fmt(conj.time, 6)} s` : "none in (0, T]"],
    ["Hessian: min eigenvalue", hess.order != null ? `N = ${hess.order}` : "", fmt(hess.min_eigenvalue, 3)],
    ["certificate", "", cert.message],
  ];
}

/** Axis label of a coefficient vector: c_k for the Jacobi basis (eq. 13), a_k/b_k for Fourier (eqs 18-19). */
export function coefficientAxisLabel(result) {
  return result && result.coefficients && result.coefficients.basis === "fourier" ? "a_k, b_k" : "c_k";
}

/* The compare view (#/compare?ids=a,b,...): picker, overlaid hand paths and speeds, d_AB table. */
import { api, getResult } from "./api.js";
import { handNames } from "./catalog.js";
import { scene3d } from "./plots.js";
import { $, COLORS, column, el, fmt, PLOT_CONFIG } from "./util.js";

export let compareIds = [];

export function setCompareIds(ids) {
  const h = `#/compare?ids=${ids.join(",")}`;
  if (location.hash !== h) location.hash = h;
}

/** Euclidean distance of flattened coefficient vectors (eq. 22), or why it is undefined. */
export function distance(a, b) {
  const ca = a.coefficients, cb = b.coefficients;
  if (!ca || !cb) return { why: "no coefficients" };
  if (ca.signature !== cb.signature) return { why: `signatures differ: ${ca.signature} vs ${cb.signature}` };
  const va = ca.values.flat(), vb = cb.values.flat();
  if (va.length !== vb.length) return { why: `lengths differ: ${va.length} vs ${vb.length}` };
  return { d: Math.sqrt(va.reduce((s, x, i) => s + (x - vb[i]) ** 2, 0)) };
}

export function handPathDistance(a, b) {
  const ha = a.analysis && a.analysis.hand_path, hb = b.analysis && b.analysis.hand_path;
  if (!ha || !hb) return { why: "hand-path coefficients only for planar discrete movements" };
  if (ha.abscissa !== hb.abscissa)
    return { why: `not comparable: A's hand path is expanded as a function of ${ha.abscissa}, B's of ${hb.abscissa} `
      + "(eq. 73 needs the same abscissa; it follows the larger hand displacement)" };
  if (ha.order !== hb.order)
    return { why: `not comparable: the hand paths are expanded to different orders (A N=${ha.order}, B N=${hb.order})` };
  return { d: Math.sqrt(ha.coefficients.reduce((s, x, i) => s + (x - hb.coefficients[i]) ** 2, 0)) };
}

export async function renderPicker() {
  const picker = $("#compare-picker");
  let items = [];
  try { items = (await api("/v1/jobs?state=succeeded&limit=100")).items; }
  catch (exc) { picker.replaceChildren(el("span", { class: "muted" }, exc.message)); return; }
  const known = new Set(items.map((j) => j.id));
  const extra = compareIds.filter((id) => !known.has(id));
  for (const id of extra) { try { items.push(await api(`/v1/jobs/${id}`)); } catch { /* gone */ } }
  // The compared jobs first, in their order, then the others newest first.
  const rank = (job) => (compareIds.includes(job.id) ? compareIds.indexOf(job.id) : compareIds.length);
  items.sort((a, b) => rank(a) - rank(b));
  const filter = $("#compare-filter");
  filter.hidden = items.length < 2;
  $("#compare-count").textContent = `${compareIds.length} selected`;
  picker.replaceChildren(...items.map((job) => {
    const box = el("input", { type: "checkbox", "data-id": job.id });
    box.checked = compareIds.includes(job.id);
    box.addEventListener("change", () => {
      const ids = compareIds.filter((x) => x !== job.id);
      if (box.checked) ids.push(job.id);
      setCompareIds(ids);
    });
    const created = new Date(job.created_at);
    return el("label", { class: "pick", "data-id": job.id, title: job.id }, box, " ", job.label || "(no label)", " ",
      el("code", {}, job.id.slice(0, 8)), " ",
      el("span", { class: "muted" }, `${job.model}/${job.cost} C=${fmt(job.result && job.result.cost, 5)} · `
        + `${created.toLocaleDateString()} ${created.toLocaleTimeString()}`));
  }));
  if (!items.length) picker.replaceChildren(el("span", { class: "muted" }, "no succeeded jobs yet"));
  filterPicker();
}

/** Show only the picker's jobs whose label, id, model or cost contain the filter text (ticked ones always). */
export function filterPicker() {
  const text = $("#compare-filter").value.trim().toLowerCase();
  for (const label of document.querySelectorAll("#compare-picker label.pick")) {
    const ticked = label.querySelector("input").checked;
    label.hidden = Boolean(text) && !ticked && !label.textContent.toLowerCase().includes(text) && !label.dataset.id.startsWith(text);
  }
}

export async function showCompare(ids) {
  compareIds = ids;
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
    ? { margin: { t: 10, r: 10, b: 10, l: 10 }, scene: scene3d(handNames(ok[0].r.model, 3)) }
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

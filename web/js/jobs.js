/* The jobs list (#/): live table, filters, paging, selection for comparison. */
import { api } from "./api.js";
import { $, el, fmt, later, seconds, TERMINAL } from "./util.js";

export const selected = new Set();

export function progressCell(job) {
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

export function jobRow(job) {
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

export function updateCompareButton() {
  const b = $("#compare-selected");
  b.disabled = selected.size < 2;
  b.textContent = `Compare selected (${selected.size})`;
}

export let jobsCursor = null;
export async function loadJobs(append = false) {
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

export async function showJobs() {
  updateCompareButton();
  let items = [];
  try { items = await loadJobs(); } catch (exc) { $("#jobs-status").textContent = exc.message; }
  const active = items.filter((j) => !TERMINAL.has(j.state)).length;
  $("#jobs-status").textContent = active ? `${active} active — updating every second` : "";
  // Poll fast while anything runs, slowly otherwise (new jobs from other clients).
  later(() => { if (!$("#view-jobs").hidden) showJobs(); }, active ? 1000 : 3000);
}

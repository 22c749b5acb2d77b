/* The job view (#/job/{id}): state, progress, summary, downloads, cancel, the plots once terminal. */
import { api, getResult } from "./api.js";
import { renderTerms } from "./costs.js";
import { progressCell } from "./jobs.js";
import { renderCoefficients, renderHand, renderJoints, renderPowerLaw, renderResiduals, renderSpeed } from "./plots.js";
import { $, $$, el, fmt, later, TERMINAL } from "./util.js";

export let currentJob = null;
export async function showJob(id) {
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
    $("#job-warning").hidden = true;
    $("#job-summary").replaceChildren(el("span", { class: "muted" }, "waiting for the solver…"));
    later(() => showJob(id), 700);
    return;
  }
  if (!job.result) {
    $("#job-plots").hidden = true;
    $("#job-warning").hidden = true;
    $("#job-summary").replaceChildren();
    return;
  }
  if (!fresh && $("#job-plots").dataset.rendered === job.id) return;
  const result = await getResult(job.id);
  renderJob(job, result);
}

export function renderSummary(job, r) {
  const item = (k, v) => el("div", { class: "metric" }, el("span", { class: "k" }, k), el("span", { class: "v" }, v));
  const summary = [
    item("status", r.status), item("cost C", fmt(r.cost, 9)), item("E_max", fmt(r.emax, 3)),
    item("model", `${r.model} / ${r.cost_type}`), item("n, m", `${r.n}, ${r.m}`),
    item("T", `${r.duration} s`),
  ];
  if (r.analysis && r.analysis.beta !== undefined && r.analysis.beta !== null) summary.push(item("β", fmt(r.analysis.beta, 5)));
  if (job.result && job.result.reused) summary.push(item("result", "reused"));
  $("#job-summary").replaceChildren(...summary);
}

/** The warning over the plots of a job that did not succeed or whose solve did not converge. */
export function jobWarning(job, r) {
  if (job.state === "succeeded" && (!r.status || r.status === "converged")) return "";
  const why = job.error || r.message || r.status || job.state;
  return `This job ${job.state === "succeeded" ? "did not converge" : job.state}: ${why}. `
    + "The plots show the solver's last iterate, not an optimal movement.";
}

export function renderJob(job, r) {
  $("#job-plots").hidden = false;
  const warning = jobWarning(job, r);
  $("#job-warning").hidden = !warning;
  $("#job-warning").textContent = warning;
  renderSummary(job, r);
  renderTerms(r);
  renderJoints(r);
  renderHand(r);
  renderSpeed(r);
  renderPowerLaw(r);
  renderCoefficients(r);
  renderResiduals(r);
  $("#job-plots").dataset.rendered = job.id;
}

export function setupJob() {
  $("#job-cancel").addEventListener("click", async () => {
    if (!currentJob) return;
    try { await api(currentJob.links.cancel, { method: "POST" }); }
    catch (exc) { $("#job-message").textContent = exc.message; }
  });
  $("#job-compare").addEventListener("click", () => {
    if (currentJob) location.hash = `#/compare?ids=${currentJob.id}`;
  });
}

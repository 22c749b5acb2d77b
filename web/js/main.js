/* armopt dashboard: a static single-page app on the JSON API, ES modules without a build step.
 *
 * Views (hash routes): #/ jobs list, #/submit form + raw JSON, #/job/{id} job view,
 * #/compare?ids=a,b,... overlay of several jobs with d_AB, #/movements upload and list of
 * measured movements, #/movement/{id} one of them with its projection and nearest movements,
 * #/fits and #/fit/{id} cost-mixture fits.
 * Plots use the Plotly bundle served by the API at /static/plotly.min.js (works offline).
 */
import { api, apiToken, askToken, banner } from "./api.js";
import { current } from "./catalog.js";
import { filterPicker, setCompareIds, showCompare } from "./compare.js";
import { showFit, showFits } from "./fits.js";
import { setupJob, showJob } from "./job.js";
import { loadJobs, selected, showJobs } from "./jobs.js";
import { setupMovements, showMovement, showMovements } from "./movements.js";
import { findSimilar } from "./search.js";
import { buildSpec, setupSubmit, showSubmit } from "./submit.js";
import { $, $$, clearTimers, el } from "./util.js";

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
  else if (parts[0] === "fits") { show("fits"); showFits(); }
  else if (parts[0] === "fit" && parts[1]) { show("fit"); showFit(decodeURIComponent(parts[1])); }
  else if (parts[0] === "compare") {
    show("compare");
    showCompare((params.get("ids") || "").split(",").filter(Boolean));
  } else if (parts[0] === "movements") { show("movements"); showMovements(); }
  else if (parts[0] === "movement" && parts[1]) { show("movements"); showMovement(decodeURIComponent(parts[1])); }
  else { show("jobs"); showJobs(); }
}

async function setup() {
  const button = $("#token-button");
  button.addEventListener("click", askToken);
  button.classList.toggle("active", Boolean(apiToken()));
  if (typeof Plotly === "undefined") banner("Plotly did not load from /static/plotly.min.js; plots are unavailable.");
  try { await setupSubmit(); } // loads the catalog the forms and labels are built from
  catch (exc) { banner(`The catalog (GET /v1/catalog) did not load: ${exc.message}`); }
  $("#filter-model").append(...current().models.map((m) => el("option", { value: m.type }, m.type)));
  setupJob();
  setupMovements();
  $("#filter-state").addEventListener("change", () => { clearTimers(); showJobs(); });
  $("#filter-model").addEventListener("change", () => { clearTimers(); showJobs(); });
  $("#jobs-more").addEventListener("click", () => loadJobs(true));
  $("#compare-selected").addEventListener("click", () => {
    const ids = [...selected];
    selected.clear(); // the compare view has its own selection from here on
    setCompareIds(ids);
  });
  $("#compare-filter").addEventListener("input", filterPicker);
  $("#similar-go").addEventListener("click", findSimilar);
  window.addEventListener("hashchange", route);
  route();
  document.body.dataset.ready = "1";
}

/** For scripts and tests in the page (modules keep their names private). */
window.armopt = { api, buildSpec };

setup();

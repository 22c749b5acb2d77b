/* The "fit cost mixture" action of a stored measured movement (#/movement/{id}): 2 to 8
 * candidate terms, each a cost of the movement's model with its own parameters, all from
 * GET /v1/catalog (no cost names here); POST /v1/fits with the movement_id, then the fit view.
 * The fits already made from the movement are listed with their links. */
import { api, ApiError } from "./api.js";
import { readTermCost, startingTerms, termRow as costTermRow } from "./costs.js";
import { parseNumber } from "./submit.js";
import { $, $$, el, fmt } from "./util.js";

const MIN_TERMS = 2;
const MAX_TERMS = 8;
let movement = null; // the movement of the view

/** One candidate term: a cost of ``model`` (from the catalog) with its parameters, no weight. */
function termRow(cost, model) {
  return costTermRow({ cost }, model, { weighted: false, renumber, className: "fit-term" });
}

/** Field names of the rows' index (a 422 on ``terms[k].cost...`` lands on its row), and the
 * 2-to-8 bounds on removing and adding terms. */
function renumber() {
  const rows = $$("#movement-fit-terms .fit-term");
  rows.forEach((row, k) => {
    row.dataset.field = `terms[${k}]`;
    $(".term-remove", row).disabled = rows.length <= MIN_TERMS;
  });
  $("#movement-fit-add").disabled = rows.length >= MAX_TERMS;
  $("#movement-fit-count").textContent = `${rows.length} terms (${MIN_TERMS} to ${MAX_TERMS})`;
}

async function listMovementFits(id) {
  const box = $("#movement-fits");
  let page;
  try { page = await api(`/v1/fits?movement_id=${encodeURIComponent(id)}&limit=20`); }
  catch (exc) { box.replaceChildren(el("p", { class: "error" }, exc.message)); return; }
  box.replaceChildren(page.items.length
    ? el("ul", {}, page.items.map((f) => el("li", { "data-fit": f.id },
      el("a", { href: `#/fit/${f.id}` }, f.label || f.id.slice(0, 8)), ` ${f.method}, ${f.state}`,
      f.raw_weights ? `, raw weights ${f.raw_weights.map((w) => fmt(w, 3)).join(" / ")}` : "")))
    : el("p", { class: "muted" }, "No fit of this movement yet."));
}

/** The action for the movement ``m`` of the view (a movement without a model cannot be fitted). */
export async function showMovementFit(m) {
  movement = m;
  $("#movement-fit-error").textContent = "";
  const box = $("#movement-fit-terms");
  $("#movement-fit-go").disabled = !m.model;
  if (!m.model) {
    box.replaceChildren(el("p", { class: "muted" }, "This movement was stored without a model: a fit needs one."));
  } else {
    box.replaceChildren(...startingTerms(m.model).slice(0, MAX_TERMS).map((t) => termRow(t.cost, m.model)));
    while ($$(".fit-term", box).length < MIN_TERMS) box.append(termRow({}, m.model));
    renumber();
  }
  await listMovementFits(m.id);
}

async function submitFit() {
  const error = $("#movement-fit-error");
  error.textContent = "";
  $$("#movement-fit-terms .fit-term").forEach((row) => row.classList.remove("invalid"));
  const body = {
    movement_id: movement.id,
    label: `fit of ${movement.label || movement.trial || movement.id.slice(0, 8)}`,
    method: $("#movement-fit-method").value,
    terms: $$("#movement-fit-terms .fit-term").map((row) => ({ cost: readTermCost(row, parseNumber) })),
  };
  let fit;
  try { fit = await api("/v1/fits", { method: "POST", body: JSON.stringify(body) }); }
  catch (exc) {
    if (!(exc instanceof ApiError)) throw exc;
    const field = exc.problem.field || ((exc.problem.errors || [])[0] || {}).field || "";
    error.textContent = `Fit refused (${exc.status}): ${exc.message}`;
    const k = /^terms\[(\d+)\]/.exec(field);
    if (k) { const row = $$("#movement-fit-terms .fit-term")[Number(k[1])]; if (row) row.classList.add("invalid"); }
    return;
  }
  location.hash = `#/fit/${fit.id}`;
}

export function setupMovementFit() {
  $("#movement-fit-add").addEventListener("click", () => {
    if (movement && movement.model) $("#movement-fit-terms").append(termRow({}, movement.model));
    renumber();
  });
  $("#movement-fit-go").addEventListener("click", submitFit);
}

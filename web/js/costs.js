/* The cost builder of the submit form: a weighted sum of terms (weight + cost each) or an
 * expression Lagrangian; and the job view's table of the terms' values (analysis.terms). */
import { $, $$, el, fmt } from "./util.js";

/** Cost types a term of a sum may have, and the parameters each shows. */
export const TERM_TYPES = { msd: ["m"], mctc: ["plane"], geodesic: ["gravity_weight"], path_jerk: [], expression: ["lagrangian", "m", "plane"] };

function param(k, name, label, input) {
  return el("label", { class: "term-param", "data-param": name, "data-field": `cost.terms[${k}].cost.${name}` }, label, " ", input);
}

/** One row of the terms table; ``term`` is a spec term {weight, cost}. */
export function termRow(term) {
  const c = term.cost || { type: "msd" };
  const type = el("select", { name: "type" }, Object.keys(TERM_TYPES).map((t) => el("option", { value: t }, t)));
  type.value = c.type;
  const plane = el("select", { name: "plane" }, el("option", {}, "horizontal"), el("option", {}, "vertical"));
  plane.value = c.plane || "horizontal";
  const row = el("div", { class: "term" },
    el("label", { class: "term-weight" }, "weight ", el("input", { name: "weight", type: "number", step: "any", min: "0", value: term.weight ?? 1 })),
    el("label", { class: "term-type" }, "cost ", type),
    param(0, "m", "m", el("input", { name: "m", type: "number", step: "1", min: "1", value: c.m ?? 3 })),
    param(0, "plane", "plane", plane),
    param(0, "gravity_weight", "w", el("input", { name: "gravity_weight", type: "number", step: "any", value: c.gravity_weight ?? 0 })),
    param(0, "lagrangian", "F =", el("input", { name: "lagrangian", class: "lagrangian", spellcheck: "false", value: c.lagrangian ?? "d3q1**2 + d3q2**2" })),
    el("button", { type: "button", class: "term-remove", title: "remove this term", onclick: () => { row.remove(); renumberTerms(); } }, "×"));
  type.addEventListener("change", () => showTermParams(row));
  showTermParams(row);
  return row;
}

function showTermParams(row) {
  const shown = TERM_TYPES[$("[name='type']", row).value] || [];
  $$(".term-param", row).forEach((p) => (p.hidden = !shown.includes(p.dataset.param)));
}

/** Give every row the field names of its index, so a 422 on ``cost.terms[k]...`` lands on it. */
export function renumberTerms() {
  $$("#cost-terms .term").forEach((row, k) => {
    row.dataset.field = `cost.terms[${k}]`;
    row.classList.add("field");
    $(".term-weight", row).dataset.field = `cost.terms[${k}].weight`;
    $(".term-type", row).dataset.field = `cost.terms[${k}].cost`;
    $$(".term-param", row).forEach((p) => (p.dataset.field = `cost.terms[${k}].cost.${p.dataset.param}`));
    $$("label", row).forEach((l) => l.classList.add("field"));
  });
}

export function setTerms(terms) {
  $("#cost-terms").replaceChildren(...(terms || []).map(termRow));
  renumberTerms();
}

export function addTerm(term = { weight: 1, cost: { type: "msd", m: 3 } }) {
  $("#cost-terms").append(termRow(term));
  renumberTerms();
}

const number = (text) => (text === "" ? undefined : Number(text));

/** The spec's ``terms`` from the rows (numbers as typed; the API names what is wrong). */
export function readTerms() {
  return $$("#cost-terms .term").map((row) => {
    const v = (name) => $(`[name='${name}']`, row).value.trim();
    const cost = { type: v("type") };
    const shown = TERM_TYPES[cost.type];
    if (shown.includes("m")) cost.m = number(v("m"));
    if (shown.includes("lagrangian")) cost.lagrangian = v("lagrangian");
    if (shown.includes("plane") && v("plane") !== "horizontal") cost.plane = v("plane");
    if (shown.includes("gravity_weight") && v("gravity_weight") !== "") cost.gravity_weight = number(v("gravity_weight"));
    return { weight: number(v("weight")), cost };
  });
}

/** analysis.terms of a sum cost as a table: type, weight, value C_k, weighted w_k C_k. */
export function renderTerms(r) {
  const box = $("#job-terms");
  const terms = r.analysis && r.analysis.terms;
  box.hidden = !terms;
  if (!terms) { box.replaceChildren(); return; }
  const describe = (c) => (c.type === "expression" ? `F = ${c.lagrangian}` : c.type === "msd" ? `msd, m = ${c.m}` : c.type);
  box.replaceChildren(el("h3", {}, "Cost terms"), el("table", { class: "terms" },
    el("tr", {}, el("th", {}, "term"), el("th", {}, "weight"), el("th", {}, "value C_k"), el("th", {}, "weighted w_k C_k")),
    terms.map((t) => el("tr", {}, el("td", {}, describe(t.cost)), el("td", {}, fmt(t.weight, 6)),
      el("td", {}, fmt(t.value, 9)), el("td", {}, fmt(t.weighted, 9))))));
}

export function setupCosts() {
  $("#add-term").addEventListener("click", () => addTerm());
  if (!$$("#cost-terms .term").length) setTerms([{ weight: 1, cost: { type: "msd", m: 3 } },
    { weight: 0.2, cost: { type: "expression", lagrangian: "d3q1**2 + d3q2**2", m: 3 } }]);
}

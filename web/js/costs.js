/* The cost builder of the submit form, from the catalog: a cost with a ``terms`` parameter is
 * built as rows of weighted terms (weight + a cost of the model with its own parameters), a
 * cost that takes user symbols (``symbols`` in the catalog) shows the model's symbols; and the
 * job view's table of the terms' values (analysis.terms). No cost names here: all from
 * GET /v1/catalog. */
import { costInfo, current, modelInfo } from "./catalog.js";
import { readParameter, renderParameters, writeParameter } from "./fields.js";
import { $, $$, el, fmt } from "./util.js";

/** Whether a catalog cost is assembled from terms (its spec has ``terms``). */
export function hasTerms(info) {
  return Boolean(info && info.parameters.some((p) => p.name === "terms"));
}

/** The costs a term may have on ``model``: those the model offers, except term-built ones. */
function termCosts(model) {
  const offered = (modelInfo(model) || {}).costs || [];
  return current().costs.filter((c) => offered.includes(c.type) && !hasTerms(c));
}

/** The terms a new term-built cost starts from: the model's first built-in cost, and 0.2 of a
 * user Lagrangian, the squared third derivatives of the coordinates. */
export function startingTerms(model) {
  const costs = termCosts(model);
  const user = costs.find((c) => c.symbols);
  const builtin = costs.find((c) => !c.symbols) || user;
  const n = ((modelInfo(model) || {}).coordinates || ["q1"]).length;
  const lagrangian = Array.from({ length: n }, (_, i) => `d3q${i + 1}**2`).join(" + ");
  const terms = [{ weight: 1, cost: { type: builtin.type } }];
  if (user) terms.push({ weight: 0.2, cost: { type: user.type, lagrangian, m: 3 } });
  return terms;
}

/** A Lagrangian is read as typed text (never as a number or JSON) under ``box``. */
function textLagrangians(box) {
  $$("input[name$='lagrangian']", box).forEach((input) => {
    input.dataset.kind = "text";
    input.classList.add("lagrangian");
    input.spellcheck = false;
  });
}

let modelOfTerms = null; // the model type the rows were made for

/** Render the parameters of the term ``row``'s cost type, filled from ``cost``; then
 * ``renumber`` the rows. */
function renderTermParameters(row, cost, renumber) {
  const box = $(".term-params", row);
  const info = costInfo($("[name='type']", row).value);
  renderParameters(box, "cost", info ? info.parameters : [], { bare: true });
  textLagrangians(box);
  for (const input of $$("[name]", box)) writeParameter(input, cost[input.name]);
  renumber();
}

/** One row of the terms; ``term`` is a spec term {weight, cost}. Options: ``weighted``
 * (a weight field: the submit form's sums; the fit's candidate terms have none), the rows'
 * ``renumber`` and an extra ``className``. */
export function termRow(term, model, { weighted = true, renumber = renumberTerms, className = "" } = {}) {
  const c = term.cost || {};
  const type = el("select", { name: "type" }, termCosts(model).map((x) => el("option", { value: x.type }, x.type)));
  if (c.type) type.value = c.type;
  const row = el("div", { class: `term ${className}`.trim() },
    weighted ? el("label", { class: "term-weight field" }, "weight ",
      el("input", { name: "weight", type: "number", "data-kind": "number", step: "any", min: "0", value: term.weight ?? 1 })) : null,
    el("label", { class: "term-type field" }, "cost ", type),
    el("div", { class: "term-params" }),
    el("button", { type: "button", class: "term-remove", title: "remove this term",
      onclick: () => { row.remove(); renumber(); } }, "×"));
  type.addEventListener("change", () => renderTermParameters(row, {}, renumber));
  renderTermParameters(row, c, renumber);
  return row;
}

/** The cost of a term row, its parameters as typed (numbers by ``parseNumber``). */
export function readTermCost(row, parseNumber) {
  const cost = { type: $("[name='type']", row).value };
  for (const input of $$(".term-params [name]", row)) {
    const value = readParameter(input, parseNumber);
    if (value !== undefined) cost[input.name] = value;
  }
  return cost;
}

/** Give every row the field names of its index, so a 422 on ``cost.terms[k]...`` lands on it. */
export function renumberTerms() {
  $$("#cost-terms .term").forEach((row, k) => {
    row.dataset.field = `cost.terms[${k}]`;
    row.classList.add("field");
    $(".term-weight", row).dataset.field = `cost.terms[${k}].weight`;
    $(".term-type", row).dataset.field = `cost.terms[${k}].cost`;
    $$(".term-params [name]", row).forEach((input) => {
      input.closest(".field").dataset.field = `cost.terms[${k}].cost.${input.name}`;
    });
  });
}

export function setTerms(terms, model) {
  modelOfTerms = model;
  $("#cost-terms").replaceChildren(...(terms || []).map((t) => termRow(t, model)));
  renumberTerms();
}

/** The spec's ``terms`` from the rows (numbers as typed; the API names what is wrong). */
export function readTerms(parseNumber) {
  return $$("#cost-terms .term").map((row) => (
    { weight: readParameter($("[name='weight']", row), parseNumber), cost: readTermCost(row, parseNumber) }));
}

/** Show the builder of a term-built cost (rows kept while the model stays) and the symbols
 * of a cost that takes them, for the cost ``info`` on ``model``. */
export function renderCostBuilder(info, model) {
  const built = hasTerms(info);
  $("#cost-builder").hidden = !built;
  if (built && (modelOfTerms !== model || !$$("#cost-terms .term").length)) setTerms(startingTerms(model), model);
  const symbols = info && info.symbols && info.symbols[model];
  const hint = $("#cost-symbols");
  hint.hidden = !symbols;
  hint.textContent = symbols ? `symbols on ${model}: ${symbols.join(" ")}; functions sin cos tan exp log sqrt `
    + "tanh; operators + - * / ** (numeric exponents)" : "";
  textLagrangians($("#cost-fields"));
}

export function setupCosts() {
  $("#add-term").addEventListener("click", () => {
    const model = modelOfTerms;
    $("#cost-terms").append(termRow({ weight: 1, cost: {} }, model));
    renumberTerms();
  });
}

/** A term's cost for display: its Lagrangian, or its type and parameters ("<type>, m = 1"). */
function describe(cost) {
  if (cost.lagrangian) return `F = ${cost.lagrangian}`;
  const params = Object.entries(cost).filter(([k, v]) => k !== "type" && v !== null && typeof v !== "object");
  return [cost.type, ...params.map(([k, v]) => `${k} = ${v}`)].join(", ");
}

/** analysis.terms of a term-built cost as a table: cost, weight, value C_k, weighted w_k C_k. */
export function renderTerms(r) {
  const box = $("#job-terms");
  const terms = r.analysis && r.analysis.terms;
  box.hidden = !terms;
  if (!terms) { box.replaceChildren(); return; }
  box.replaceChildren(el("h3", {}, "Cost terms"), el("table", { class: "terms" },
    el("tr", {}, el("th", {}, "term"), el("th", {}, "weight"), el("th", {}, "value C_k"), el("th", {}, "weighted w_k C_k")),
    terms.map((t) => el("tr", {}, el("td", {}, describe(t.cost)), el("td", {}, fmt(t.weight, 6)),
      el("td", {}, fmt(t.value, 9)), el("td", {}, fmt(t.weighted, 9))))));
}

/* The submit view (#/submit): the spec form, the raw JSON tab, the paper examples, 422 errors per field. */
import { api, ApiError } from "./api.js";
import { coordUnit, costInfo, current, loadCatalog, modelInfo, pretty } from "./catalog.js";
import { hasTerms, readTerms, renderCostBuilder, setTerms, setupCosts } from "./costs.js";
import { readParameter, renderParameters, writeParameter } from "./fields.js";
import { $, $$, el } from "./util.js";

let formBase = null; // the example spec the form was loaded from (fields the form lacks)

export function formValue(name) {
  const input = $(`#spec-form [name="${name}"]`);
  if (!input) return undefined;
  if (input.type === "checkbox") return input.checked;
  return input.value.trim();
}

export function setFormValue(name, value) {
  const input = $(`#spec-form [name="${name}"]`);
  if (!input || value === undefined || value === null) return;
  if (input.type === "checkbox") input.checked = !!value;
  else input.value = Array.isArray(value) ? value.join(", ") : String(value);
}

/** A number if the text is one (also "pi/2", "2*pi"), else the text (the API names it). */
export function parseNumber(text) {
  if (text === "") return undefined;
  const n = Number(text);
  if (!Number.isNaN(n)) return n;
  if (/^[\d\s.+\-*/()eE]*pi[\d\s.+\-*/()epi]*$/i.test(text)) {
    try {
      const v = Function(`"use strict"; return (${text.replace(/pi/gi, "Math.PI")});`)();
      if (typeof v === "number" && Number.isFinite(v)) return v;
    } catch { /* fall through */ }
  }
  return text;
}

export function parseList(text) {
  return text.split(/[,;\s]+/).filter(Boolean).map(parseNumber);
}

export function clone(x) { return x === undefined ? undefined : JSON.parse(JSON.stringify(x)); }

export function setIf(obj, key, value) { if (value !== undefined && value !== "") obj[key] = value; }

/** The parameter fields (inputs and selects) under ``#${box}``. */
function parameterInputs(box) { return $$(`#${box} [name]`); }

/** ``target`` with the values of the parameter fields under ``#${box}`` (empty ones removed). */
function readParameters(box, prefix, target) {
  for (const input of parameterInputs(box)) {
    const key = input.name.slice(prefix.length + 1);
    const value = readParameter(input, parseNumber);
    if (value === undefined) delete target[key]; else target[key] = value;
  }
  return target;
}

function fillParameters(box, prefix, source) {
  for (const input of parameterInputs(box)) writeParameter(input, source[input.name.slice(prefix.length + 1)]);
}

export function buildSpec() {
  const base = clone(formBase) || {};
  const spec = {};
  setIf(spec, "label", formValue("label"));
  const modelType = formValue("model.type");
  const model = base.model && base.model.type === modelType ? base.model : { type: modelType };
  spec.model = readParameters("model-fields", "model", model);
  const costType = formValue("cost.type");
  const cost = base.cost && base.cost.type === costType ? base.cost : { type: costType };
  spec.cost = readParameters("cost-fields", "cost", cost);
  if (hasTerms(costInfo(costType))) spec.cost.terms = readTerms(parseNumber);
  setIf(spec, "duration", parseNumber(formValue("duration")));
  const btype = formValue("boundary.type");
  const endpoint = (name) => {
    const kind = formValue(`boundary.${name}.kind`);
    const old = base.boundary && base.boundary.type === btype && base.boundary[name];
    const values = parseList(formValue(`boundary.${name}`));
    if (old && old[kind] && JSON.stringify(old[kind]) === JSON.stringify(values)) return old;
    return { [kind]: values };
  };
  spec.boundary = { type: btype, start: endpoint("start"), end: endpoint("end") };
  if (base.boundary && base.boundary.type === btype && base.boundary.redundancy)
    spec.boundary.redundancy = base.boundary.redundancy;
  spec.solver = { ...(base.solver || {}) };
  setIf(spec.solver, "order_max", parseNumber(formValue("solver.order_max")));
  setIf(spec.solver, "intervals", parseNumber(formValue("solver.intervals")));
  if (base.output) spec.output = base.output;
  if (formValue("fresh")) spec.fresh = true;
  return spec;
}

export function fillForm(spec) {
  formBase = clone(spec);
  setFormValue("label", spec.label || "");
  const m = spec.model || {};
  setFormValue("model.type", m.type);
  renderModel();
  fillParameters("model-fields", "model", m);
  const c = spec.cost || {};
  setFormValue("cost.type", c.type);
  renderCost();
  fillParameters("cost-fields", "cost", c);
  if (hasTerms(costInfo(c.type))) setTerms(c.terms, m.type);
  setFormValue("duration", spec.duration ?? "");
  const b = spec.boundary || {};
  setFormValue("boundary.type", b.type);
  const ends = { start: b.start || {}, end: b.end || b.start || {} };
  for (const [name, e] of Object.entries(ends)) {
    const kind = e.hand ? "hand" : "q";
    setFormValue(`boundary.${name}.kind`, kind);
    setFormValue(`boundary.${name}`, e[kind] || []);
  }
  const s = spec.solver || {};
  setFormValue("solver.order_max", s.order_max ?? "");
  setFormValue("solver.intervals", s.intervals ?? "");
  setFormValue("fresh", Boolean(spec.fresh));
}

/** The paper examples' specs, fetched once and in parallel. */
let exampleSpecs = null;
function allExamples() {
  if (!exampleSpecs) exampleSpecs = Promise.all(examples.map((ex) => api(`/v1/examples/${ex.name}`)));
  return exampleSpecs;
}

/** The first paper example of a model type (its endpoints are the form's defaults), or null. */
async function firstExample(type) {
  return (await allExamples()).find((spec) => spec.model && spec.model.type === type) || null;
}

/** A new model type: its parameters, its first cost and boundary, endpoints from its first example. */
export async function onModelChange() {
  const type = formValue("model.type");
  const info = modelInfo(type);
  formBase = null;
  renderModel();
  setFormValue("cost.type", info.costs[0]);
  renderCost();
  setFormValue("boundary.type", info.boundary[0]);
  const ex = await firstExample(type).catch(() => null);
  const b = ex && ex.boundary;
  const zeros = info.coordinates.map(() => 0).join(", ");
  setFormValue("boundary.start.kind", "q");
  setFormValue("boundary.end.kind", "q");
  setFormValue("boundary.start", b && b.start && b.start.q ? b.start.q : zeros);
  setFormValue("boundary.end", b && b.end && b.end.q ? b.end.q : zeros);
}

/** The model's parameter fields, boundary types and coordinate hint; which costs apply. */
function renderModel() {
  const info = modelInfo(formValue("model.type"));
  if (!info) return;
  renderParameters($("#model-fields"), "model", info.parameters);
  const boundary = $("#spec-form select[name='boundary.type']");
  const kept = boundary.value;
  boundary.replaceChildren(...info.boundary.map((b) => el("option", { value: b }, b)));
  if (info.boundary.includes(kept)) boundary.value = kept;
  $$("#spec-form select[name='cost.type'] option").forEach((o) => { o.disabled = !info.costs.includes(o.value); });
  const coords = info.coordinates.map(pretty).join(", ");
  $("#endpoint-hint").textContent = `joint values q in ${coordUnit(info.type)} (${coords}) or a hand position in m `
    + `(${info.hand.join(", ")}); comma-separated, pi allowed`;
}

/** The cost's parameter fields; the rows of a cost built from terms (costs.js). */
function renderCost() {
  const info = costInfo(formValue("cost.type"));
  const params = info ? info.parameters.filter((p) => p.name !== "terms" || !hasTerms(info)) : [];
  renderParameters($("#cost-fields"), "cost", params);
  renderCostBuilder(info, formValue("model.type"));
}

/** Model and cost selects from the catalog. */
function renderChoices() {
  const cat = current();
  $("#spec-form select[name='model.type']").replaceChildren(...cat.models.map((m) =>
    el("option", { value: m.type }, `${m.type} — ${m.title}`)));
  $("#spec-form select[name='cost.type']").replaceChildren(...cat.costs.map((c) =>
    el("option", { value: c.type }, `${c.type} — ${c.title}`)));
}

export function clearErrors() {
  $$(".field-error").forEach((e) => e.remove());
  $$(".field.invalid").forEach((f) => f.classList.remove("invalid"));
  const box = $("#submit-errors");
  box.hidden = true;
  box.replaceChildren();
}

/** The form field of an API error location such as "boundary.start.q[1]" (longest prefix; a
 * field named with its indices first, e.g. a term's "cost.terms[1].cost.lagrangian"). */
export function fieldFor(location) {
  for (const exact of [true, false]) {
    let name = exact ? location || "" : (location || "").replace(/\[\d+\]/g, "");
    while (name) {
      const f = $(`#spec-form .field[data-field="${name}"]`);
      if (f && !f.hidden && !f.closest("[hidden]")) return f;
      name = name.includes(".") ? name.slice(0, name.lastIndexOf(".")) : "";
    }
  }
  return null;
}

export function showErrors(exc, fromForm) {
  clearErrors();
  const box = $("#submit-errors");
  const p = exc.problem || {};
  let errors = p.errors || [];
  if (!errors.length) {
    // Semantic checks answer "field: message" in the detail.
    const m = /^([A-Za-z_][\w.\[\]]*): (.*)$/s.exec(p.detail || exc.message || "");
    errors = m ? [{ field: m[1], message: m[2] }] : [{ field: "", message: p.detail || exc.message }];
  }
  const unplaced = [];
  for (const e of errors) {
    const f = fromForm ? fieldFor(e.field) : null;
    if (f) {
      f.classList.add("invalid");
      f.append(el("div", { class: "field-error", "data-for": e.field }, `${e.field}: ${e.message}`));
    } else unplaced.push(e);
  }
  box.hidden = false;
  box.append(el("strong", {}, `${exc.status || ""} ${p.title || "Error"}: `), p.detail || exc.message);
  if (unplaced.length)
    box.append(el("ul", {}, unplaced.map((e) => el("li", { "data-for": e.field || "" },
      e.field ? `${e.field}: ${e.message}` : e.message))));
}

export async function submitSpec(spec, fromForm) {
  clearErrors();
  const button = fromForm ? $("#submit-form") : $("#submit-raw");
  button.disabled = true;
  try {
    const job = await api("/v1/jobs", { method: "POST", body: JSON.stringify(spec) });
    location.hash = `#/job/${job.id}`;
    return true;
  } catch (exc) {
    if (exc instanceof ApiError) showErrors(exc, fromForm);
    return false;
  } finally {
    button.disabled = false;
  }
}

export function selectTab(name) {
  $$(".tabs [data-tab]").forEach((t) => t.classList.toggle("active", t.dataset.tab === name));
  $$("[data-tabpanel]").forEach((p) => (p.hidden = p.dataset.tabpanel !== name));
  clearErrors();
}

let examples = []; // names and labels of the paper examples (GET /v1/examples)
let examplesLoaded = false;
export async function showSubmit() {
  if (examplesLoaded) return;
  examplesLoaded = true;
  const list = $("#examples-list");
  try {
    ({ items: examples } = await api("/v1/examples"));
    // The form's defaults first (endpoints from the first example of the model), then the chips,
    // so that a chip clicked at once is not overwritten by the defaults arriving late.
    if (!formBase) await onModelChange();
    list.replaceChildren(...examples.map((ex) => el("button", {
      type: "button", class: "chip", "data-example": ex.name, title: ex.label,
      onclick: async () => {
        const spec = await api(`/v1/examples/${ex.name}`);
        fillForm(spec);
        $("#raw-spec").value = JSON.stringify(spec, null, 2);
        clearErrors();
        $$(".chip").forEach((c) => c.classList.toggle("active", c.dataset.example === ex.name));
      },
    }, ex.name)));
  } catch (exc) {
    examplesLoaded = false;
    list.replaceChildren(el("span", { class: "muted" }, `examples unavailable: ${exc.message}`));
  }
  if (!$("#raw-spec").value) $("#raw-spec").value = JSON.stringify(buildSpec(), null, 2);
}

/** After a submission: "solve again even if cached" applies to that one only. */
function resetOnce() { setFormValue("fresh", false); }

export async function setupSubmit() {
  const form = $("#spec-form");
  await loadCatalog();
  setupCosts();
  renderChoices();
  renderModel();
  renderCost();
  $("#spec-form [name='model.type']").addEventListener("change", () => onModelChange());
  $("#spec-form [name='cost.type']").addEventListener("change", renderCost);
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    if (await submitSpec(buildSpec(), true)) resetOnce();
  });
  $$(".tabs [data-tab]").forEach((t) => t.addEventListener("click", () => {
    if (t.dataset.tab === "raw") $("#raw-spec").value = JSON.stringify(buildSpec(), null, 2);
    selectTab(t.dataset.tab);
  }));
  $("#form-to-raw").addEventListener("click", () => {
    $("#raw-spec").value = JSON.stringify(buildSpec(), null, 2);
    selectTab("raw");
  });
  $("#raw-to-form").addEventListener("click", () => {
    try { fillForm(JSON.parse($("#raw-spec").value)); selectTab("form"); }
    catch (exc) { showErrors(new ApiError(0, { title: "Invalid JSON", detail: exc.message }), false); }
  });
  $("#submit-raw").addEventListener("click", () => {
    let spec;
    try { spec = JSON.parse($("#raw-spec").value); }
    catch (exc) { showErrors(new ApiError(0, { title: "Invalid JSON", detail: exc.message }), false); return; }
    submitSpec(spec, false);
  });
}

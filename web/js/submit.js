/* The submit view (#/submit): the spec form, the raw JSON tab, the paper examples, 422 errors per field. */
import { api, ApiError } from "./api.js";
import { COST_MODELS, MODEL_DEFAULTS } from "./models.js";
import { $, $$, el } from "./util.js";

export let formBase = null; // the example spec the form was loaded from (fields the form lacks)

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

export function buildSpec() {
  const base = clone(formBase) || {};
  const spec = {};
  setIf(spec, "label", formValue("label"));
  const modelType = formValue("model.type");
  const model = base.model && base.model.type === modelType ? base.model : { type: modelType };
  if (modelType === "path") {
    model.shape = formValue("model.shape");
    setIf(model, "a", parseNumber(formValue("model.a")));
    if (model.shape === "ellipse") setIf(model, "eps", parseNumber(formValue("model.eps")));
    else delete model.eps;
  } else {
    setIf(model, "l1", parseNumber(formValue("model.l1")));
    setIf(model, "l2", parseNumber(formValue("model.l2")));
  }
  spec.model = model;
  const costType = formValue("cost.type");
  const cost = base.cost && base.cost.type === costType ? base.cost : { type: costType };
  if (costType === "msd") setIf(cost, "m", parseNumber(formValue("cost.m")));
  if (costType === "mctc" && (cost.plane || formValue("cost.plane") !== "horizontal")) cost.plane = formValue("cost.plane");
  if (costType === "geodesic") setIf(cost, "gravity_weight", parseNumber(formValue("cost.gravity_weight")));
  spec.cost = cost;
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
  onModelChange(false);
  // Absent values become empty inputs, which the spec omits (the API fills its defaults).
  for (const k of ["l1", "l2", "a", "eps"]) setFormValue(`model.${k}`, m[k] ?? "");
  setFormValue("model.shape", m.shape);
  const c = spec.cost || {};
  setFormValue("cost.type", c.type);
  for (const k of ["m", "gravity_weight"]) setFormValue(`cost.${k}`, c[k] ?? "");
  setFormValue("cost.plane", c.plane || "horizontal");
  setFormValue("duration", spec.duration ?? "");
  const b = spec.boundary || {};
  setFormValue("boundary.type", b.type === "periodic" ? "rhythmic" : b.type);
  const ends = { start: b.start || {}, end: b.end || b.start || {} };
  for (const [name, e] of Object.entries(ends)) {
    const kind = e.hand ? "hand" : "q";
    setFormValue(`boundary.${name}.kind`, kind);
    setFormValue(`boundary.${name}`, e[kind] || []);
  }
  const s = spec.solver || {};
  setFormValue("solver.order_max", s.order_max ?? "");
  setFormValue("solver.intervals", s.intervals ?? "");
  updateFormVisibility();
}

export function onModelChange(resetValues = true) {
  const type = formValue("model.type");
  const d = MODEL_DEFAULTS[type];
  if (resetValues) {
    formBase = null;
    setFormValue("cost.type", d.cost);
    setFormValue("boundary.type", d.boundary);
    setFormValue("boundary.start.kind", "q");
    setFormValue("boundary.end.kind", "q");
    setFormValue("boundary.start", d.start);
    setFormValue("boundary.end", d.end);
  }
  updateFormVisibility();
}

export function updateFormVisibility() {
  const model = formValue("model.type"), cost = formValue("cost.type");
  const shape = formValue("model.shape");
  $$("#spec-form [class*='only-']").forEach((f) => {
    const classes = Array.from(f.classList).filter((c) => c.startsWith("only-"));
    const models = classes.filter((c) => ["only-planar2", "only-arm4", "only-path"].includes(c));
    let visible = models.some((c) => c === `only-${model}`);
    if (f.classList.contains("only-ellipse")) visible = visible && shape === "ellipse";
    f.hidden = !visible;
  });
  $$("#spec-form [class*='cost-']").forEach((f) => (f.hidden = !f.classList.contains(`cost-${cost}`)));
  $$("#spec-form select[name='cost.type'] option").forEach((o) => {
    o.disabled = !COST_MODELS[o.value].includes(model);
  });
  for (const name of ["start", "end"]) {
    $(`#spec-form select[name='boundary.${name}.kind'] option[value='hand']`).disabled = model === "path";
    if (model === "path") setFormValue(`boundary.${name}.kind`, "q");
  }
}

export function clearErrors() {
  $$(".field-error").forEach((e) => e.remove());
  $$(".field.invalid").forEach((f) => f.classList.remove("invalid"));
  const box = $("#submit-errors");
  box.hidden = true;
  box.replaceChildren();
}

/** The form field of an API error location such as "boundary.start.q[1]" (longest prefix). */
export function fieldFor(location) {
  let name = (location || "").replace(/\[\d+\]/g, "");
  while (name) {
    const f = $(`#spec-form .field[data-field="${name}"]`);
    if (f && !f.hidden) return f;
    name = name.includes(".") ? name.slice(0, name.lastIndexOf(".")) : "";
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
  } catch (exc) {
    if (exc instanceof ApiError) showErrors(exc, fromForm);
  } finally {
    button.disabled = false;
  }
}

export function selectTab(name) {
  $$(".tabs [data-tab]").forEach((t) => t.classList.toggle("active", t.dataset.tab === name));
  $$("[data-tabpanel]").forEach((p) => (p.hidden = p.dataset.tabpanel !== name));
  clearErrors();
}

export let examplesLoaded = false;
export async function showSubmit() {
  if (examplesLoaded) return;
  examplesLoaded = true;
  if (!$("#raw-spec").value) $("#raw-spec").value = JSON.stringify(buildSpec(), null, 2);
  const list = $("#examples-list");
  try {
    const { items } = await api("/v1/examples");
    list.replaceChildren(...items.map((ex) => el("button", {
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
}

export function setupSubmit() {
  const form = $("#spec-form");
  $("#spec-form [name='model.type']").addEventListener("change", () => onModelChange(true));
  $("#spec-form [name='model.shape']").addEventListener("change", updateFormVisibility);
  $("#spec-form [name='cost.type']").addEventListener("change", updateFormVisibility);
  form.addEventListener("submit", (e) => { e.preventDefault(); submitSpec(buildSpec(), true); });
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
  updateFormVisibility();
}

/* Form fields of a model's or cost's parameters, built from their catalog entries
 * ({name, default, unit, description, choices}). An empty field is left out of the spec,
 * so the server applies the default the placeholder shows. */
import { el } from "./util.js";

function isStructured(value) { return value !== null && typeof value === "object"; }

/** The label text of a parameter: its name and unit, e.g. "l1 (m)". */
export function parameterLabel(p) {
  return p.unit ? `${p.name} (${p.unit})` : p.name;
}

/** One field per parameter, named ``${prefix}.${name}`` (``${name}`` if ``bare``: the rows of
 * the cost builder), replacing the children of ``box``. */
export function renderParameters(box, prefix, parameters, { bare = false } = {}) {
  box.replaceChildren(...parameters.map((p) => {
    const name = bare ? p.name : `${prefix}.${p.name}`;
    let input;
    if (p.choices) {
      const options = p.default === null || p.default === undefined ? []
        : [el("option", { value: "" }, `default (${p.default})`)];
      input = el("select", { name, title: p.description },
        options, p.choices.map((c) => el("option", { value: String(c) }, String(c))));
    } else {
      // Numbers get a number field; anything else (objects, lists, no default) a text field
      // read as JSON when it parses, so that {"b11": 0.05, ...} or [..] can be typed.
      const numeric = typeof p.default === "number";
      input = el("input", { name, title: p.description, "data-kind": numeric ? "number" : "json",
        type: numeric ? "number" : "text", step: numeric ? "any" : undefined,
        placeholder: p.default === null || p.default === undefined ? "default"
          : `default ${isStructured(p.default) ? JSON.stringify(p.default) : p.default}` });
    }
    return el("div", { class: "field param", "data-field": `${prefix}.${p.name}` },
      el("label", {}, el("span", { title: p.description }, parameterLabel(p)), " ", input));
  }));
}

/** The value of a parameter field: undefined when empty, JSON or a number as its kind says. */
export function readParameter(input, parseNumber) {
  const text = input.value.trim();
  if (text === "") return undefined;
  if (input.dataset.kind === "json") {
    try { return JSON.parse(text); } catch { return parseNumber(text); } // else the API names the field
  }
  return input.dataset.kind === "number" ? parseNumber(text) : text;
}

/** Show ``value`` in a parameter field (empty when absent). */
export function writeParameter(input, value) {
  if (value === undefined || value === null) input.value = "";
  else input.value = isStructured(value) ? JSON.stringify(value) : String(value);
}

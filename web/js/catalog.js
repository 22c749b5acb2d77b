/* What the server offers, from GET /v1/catalog: models (coordinates, units, hand names, parameters),
 * costs (the models they apply to, their parameters), bases, limits and the statuses of the stages
 * with their messages (the solver's one table, solver.contract.status.MESSAGES). The dashboard keeps no
 * model or cost tables of its own: every form field, label and coordinate name comes from here. */
import { api } from "./api.js";

let catalog = null;

/** The catalog, fetched once. */
export async function loadCatalog() {
  if (!catalog) catalog = await api("/v1/catalog");
  return catalog;
}

/** The loaded catalog (after {@link loadCatalog}); empty lists before. */
export function current() {
  return catalog || { models: [], costs: [], bases: [], limits: {}, statuses: [] };
}

export function modelInfo(type) {
  return current().models.find((m) => m.type === type) || null;
}

export function costInfo(type) {
  return current().costs.find((c) => c.type === type) || null;
}

const GREEK = { alpha: "α", beta: "β", gamma: "γ", delta: "δ", eta: "η", zeta: "ζ", theta: "θ", phi: "φ",
  psi: "ψ", lambda: "λ", mu: "μ", sigma: "σ", tau: "τ", omega: "ω", xi: "ξ", chi: "χ", rho: "ρ" };
const SUBSCRIPT = "₀₁₂₃₄₅₆₇₈₉";

/** A coordinate name for display: "theta1" → "θ₁", "phi" → "φ", "x'" stays. */
export function pretty(name) {
  const m = /^([A-Za-z]+)(\d*)(.*)$/.exec(name);
  if (!m) return name;
  const head = GREEK[m[1].toLowerCase()] || m[1];
  return head + Array.from(m[2], (d) => SUBSCRIPT[Number(d)]).join("") + m[3];
}

/** Display names of the n coordinates of ``model`` (q1, q2, ... where the catalog has none). */
export function coordNames(model, n) {
  const names = (modelInfo(model) || {}).coordinates || [];
  return Array.from({ length: n }, (_, i) => (names[i] ? pretty(names[i]) : `q${i + 1}`));
}

/** Unit of the coordinates of ``model`` (all of a model's coordinates share one here: rad). */
export function coordUnit(model) {
  const units = (modelInfo(model) || {}).coordinate_units || [];
  return units[0] || "rad";
}

/** Display names of the hand coordinates of ``model`` (x, y or x, y, z). */
export function handNames(model, dim) {
  const names = (modelInfo(model) || {}).hand || [];
  return Array.from({ length: dim }, (_, i) => names[i] || ["x", "y", "z"][i]);
}

/** What ``status`` means when ``stage`` (solve, paramopt, shooting, integration, certificate,
 * redundancy) reports it, from the catalog's status table; the status itself where it has none. */
export function statusMessage(stage, status) {
  const info = (current().statuses || []).find((s) => s.status === status);
  return (info && info.messages[stage]) || status || "";
}

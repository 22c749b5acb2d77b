/* The JSON API: fetch with the bearer token, problem+json errors, the error banner, cached results. */
import { $ } from "./util.js";

export class ApiError extends Error {
  constructor(status, problem) {
    super((problem && (problem.detail || problem.title)) || `HTTP ${status}`);
    this.status = status;
    this.problem = problem || {};
  }
}

/** The API token of this browser (localStorage), sent as a bearer token when set. */
export function apiToken() {
  try { return localStorage.getItem("armopt-token") || ""; } catch { return ""; }
}

export function askToken() {
  const value = prompt("API token (empty for none):", apiToken());
  if (value === null) return;
  try { localStorage.setItem("armopt-token", value.trim()); } catch { /* private mode: keep none */ }
  $("#token-button").classList.toggle("active", Boolean(apiToken()));
}

export async function api(path, options = {}) {
  let response;
  const token = apiToken();
  try {
    response = await fetch(path, {
      ...options,
      headers: { Accept: "application/json, application/problem+json",
        ...(options.body ? { "Content-Type": "application/json" } : {}),
        ...(token ? { Authorization: `Bearer ${token}` } : {}), ...(options.headers || {}) },
    });
  } catch (exc) {
    banner(`Cannot reach the API (${exc.message}).`);
    throw exc;
  }
  banner(null);
  const text = await response.text();
  let body = null;
  try { body = text ? JSON.parse(text) : null; } catch { body = { detail: text }; }
  if (!response.ok) throw new ApiError(response.status, body);
  return body;
}

export function banner(message) {
  const b = $("#banner");
  b.hidden = !message;
  b.textContent = message || "";
}

export const resultCache = new Map();
export async function getResult(id) {
  if (!resultCache.has(id)) resultCache.set(id, await api(`/v1/jobs/${id}/result`));
  return resultCache.get(id);
}

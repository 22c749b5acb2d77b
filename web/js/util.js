/* Small helpers of the dashboard: DOM building, number formatting, timers, plot constants. */

export const TERMINAL = new Set(["succeeded", "failed", "cancelled"]);
export const PLOT_CONFIG = { displaylogo: false, responsive: true };
export const COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf"];

export const $ = (sel, root = document) => root.querySelector(sel);
export const $$ = (sel, root = document) => Array.from(root.querySelectorAll(sel));

export function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null || v === false) continue;
    if (k === "class") node.className = v;
    else if (k === "text") node.textContent = v;
    else if (k.startsWith("on")) node.addEventListener(k.slice(2), v);
    else node.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children.flat()) {
    if (c === null || c === undefined) continue;
    node.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return node;
}

export function fmt(x, digits = 6) {
  if (x === null || x === undefined || Number.isNaN(x)) return "—";
  if (typeof x !== "number") return String(x);
  if (x === 0) return "0";
  const a = Math.abs(x);
  if (a < 1e-3 || a >= 1e5) return x.toExponential(2);
  const text = x.toPrecision(digits);  // trailing zeros of the fraction only: 100, not 1
  return text.includes(".") && !text.includes("e") ? text.replace(/\.?0+$/, "") : text;
}

export function seconds(a, b) {
  if (!a) return null;
  const t0 = Date.parse(a), t1 = b ? Date.parse(b) : Date.now();
  return (t1 - t0) / 1000;
}

/** Column i of a list of rows (null for missing rows). */
export function column(rows, i) { return rows.map((r) => (r ? r[i] : null)); }

/* Timers of the current view, cleared by the router on every navigation. */
let timers = [];
export function clearTimers() { timers.forEach(clearTimeout); timers = []; }
export function later(fn, ms) { timers.push(setTimeout(fn, ms)); }

/* Find similar: POST /v1/search from a job of the compare view. */
import { api } from "./api.js";
import { compareIds, setCompareIds } from "./compare.js";
import { $, el, fmt } from "./util.js";

export async function findSimilar() {
  const out = $("#similar-result");
  const id = $("#similar-job").value;
  if (!id) { out.replaceChildren(el("p", { class: "muted" }, "Select a job above first.")); return; }
  const k = Number($("#similar-k").value) || 5;
  out.replaceChildren(el("p", { class: "muted" }, "searching…"));
  try {
    const res = await api("/v1/search", { method: "POST", body: JSON.stringify({ job_id: id, k }) });
    const items = Array.isArray(res) ? res : res.items || res.results || [];
    if (!items.length) { out.replaceChildren(el("p", { class: "muted" }, "No similar movements with the same signature.")); return; }
    const keys = Object.keys(items[0]).filter((key) => typeof items[0][key] !== "object");
    out.replaceChildren(el("table", { class: "similar" },
      el("tr", {}, keys.map((key) => el("th", {}, key)), el("th", {}, "")),
      items.map((it) => {
        const jid = it.job_id || it.id;
        return el("tr", {}, keys.map((key) => el("td", {}, typeof it[key] === "number" ? fmt(it[key]) : it[key])),
          el("td", {}, jid ? el("button", { type: "button", onclick: () => setCompareIds([...new Set([...compareIds, jid])]) }, "add to compare") : ""));
      })));
  } catch (exc) {
    out.replaceChildren(el("p", { class: "error" }, `Search failed: ${exc.message}`));
  }
}

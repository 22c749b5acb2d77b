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
    const items = res.items || [];
    if (!items.length) {
      out.replaceChildren(el("p", { class: "muted" }, res.message || "No similar movements with the same signature."));
      return;
    }
    const num = (x, d) => el("td", { class: "num" }, fmt(x, d));
    out.replaceChildren(el("table", { class: "similar" },
      el("tr", {}, ["job", "label", "model / cost", "d_AB", "C", "E_max", ""].map((h) => el("th", {}, h))),
      items.map((it) => el("tr", { "data-id": it.job_id },
        el("td", {}, el("a", { href: `#/job/${it.job_id}`, title: it.job_id }, el("code", {}, it.job_id.slice(0, 8)))),
        el("td", {}, it.label || ""),
        el("td", {}, `${it.model} / ${it.cost_type}`),
        num(it.distance, 4), num(it.cost), num(it.emax, 3),
        el("td", {}, compareIds.includes(it.job_id) ? el("span", { class: "muted" }, "compared")
          : el("button", { type: "button", onclick: () => setCompareIds([...compareIds, it.job_id]) }, "add to compare"))))));
  } catch (exc) {
    out.replaceChildren(el("p", { class: "error" }, `Search failed: ${exc.message}`));
  }
}

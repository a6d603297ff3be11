// The method comparison (the paper's Table 1: mean squared error of each method on each
// factor) as a table and a bar chart drawn from the JSON, plus "run evaluation" for admins.

import { API_ROOT, get, idempotencyKey, post } from "../api.js";
import { barChart } from "../charts.js";
import { FACTOR_KEYS } from "../effort.js";
import { fmt, guarded, h, jobProgress, replace, shortTime } from "../ui.js";

const cap = (s) => s.charAt(0).toUpperCase() + s.slice(1);
const methodName = (methods, m) => (typeof methods[m].label === "string" ? methods[m].label : m);

/** The measured columns: entries that carry an mse_mean (flow, weight, time, mean, ...). */
function factorsOf(methods) {
  const keys = new Set();
  for (const m of Object.values(methods)) {
    for (const [k, v] of Object.entries(m || {})) if (v && typeof v === "object" && "mse_mean" in v) keys.add(k);
  }
  return [...FACTOR_KEYS.filter((k) => keys.has(k)), ...[...keys].filter((k) => !FACTOR_KEYS.includes(k))];
}

function reportView(ev) {
  const methods = (ev.report && ev.report.methods) || {};
  const names = Object.keys(methods);
  if (!names.length) return h("p", { class: "muted" }, `Evaluation #${ev.id} has no report yet (${ev.status}).`);
  const factors = factorsOf(methods);
  const cell = (m, f) => (methods[m] && methods[m][f]) || {};
  const byName = Object.fromEntries(names.map((m) => [methodName(methods, m), m]));
  return h("div", {},
    h("table", { class: "table1" },
      h("caption", {}, `Evaluation #${ev.id}: mean squared error on the held-out clips `
        + "(mean ± standard deviation over the splits; lower is better)"),
      h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "method"), factors.map((f) => h("th", { scope: "col" }, cap(f))))),
      h("tbody", {}, names.map((m) => h("tr", {}, h("th", { scope: "row", title: m }, methodName(methods, m)),
        factors.map((f) => h("td", {}, `${fmt(cell(m, f).mse_mean, 3)} ± ${fmt(cell(m, f).mse_std, 3)}`)))))),
    barChart({
      groups: factors.map(cap), series: names.map((m) => methodName(methods, m)), title: `Mean squared error per method, evaluation #${ev.id}`, yLabel: "mean squared error",
      value: (g, s) => cell(byName[s], g.toLowerCase()).mse_mean ?? null,
      error: (g, s) => cell(byName[s], g.toLowerCase()).mse_std ?? null,
    }),
    headroomView(ev),
    h("p", {}, h("a", { href: `${API_ROOT}/evaluations/${ev.id}/chart.png`, target: "_blank", rel: "noopener" },
      "The server's chart (PNG)")));
}

const pText = (p) => (p === null || p === undefined ? "p n/a" : p < 0.001 ? "p < 0.001" : `p = ${fmt(p, 3)}`);

/** How much each model learnt beyond linear interpolation: floor, linear R², headroom share, p. */
function headroomView(ev) {
  const head = ev.report && ev.report.headroom;
  if (!head || !head.factors) return null;
  const methods = ev.report.methods || {};
  const factors = FACTOR_KEYS.filter((f) => head.factors[f]);
  const kinds = factors.length ? Object.keys(head.factors[factors[0]].methods || {}) : [];
  const cellOf = (m) => {
    const share = m.headroom_share;
    const main = share === null || share === undefined ? `gain ${fmt(m.gain, 3)}` : `${Math.round(share * 100)} %`;
    return h("td", { class: m.significant ? "significant" : "not-significant", title: m.verdict },
      `${main} (${pText(m.p_value)})`, m.significant ? null : h("span", { class: "muted" }, ` ${m.verdict}`));
  };
  return h("table", { class: "table1-headroom" },
    h("caption", {}, "Beyond linear interpolation: share of the headroom above the noise floor each method takes"),
    h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "factor"), h("th", { scope: "col" }, "noise floor"),
      h("th", { scope: "col" }, "linear R²"), kinds.map((k) => h("th", { scope: "col" }, methodName(methods, k))))),
    h("tbody", {}, factors.map((f) => {
      const row = head.factors[f];
      const floor = typeof row.noise_floor === "number" ? fmt(row.noise_floor, 3) : "unknown";
      return h("tr", {}, h("th", { scope: "row" }, cap(f)), h("td", {}, floor), h("td", {}, fmt(row.linear_share, 3)),
        kinds.map((k) => cellOf(row.methods[k])));
    })),
    h("tfoot", {}, h("tr", {}, h("td", { colspan: 3 + kinds.length, class: "muted" },
      `Share = (MSE linear − MSE) / (MSE linear − noise floor); floor from ${head.noise_floor_source}. `
      + `p: Wilcoxon signed-rank test over the splits; a gain counts only with p < ${head.alpha}.`))));
}

/** The evaluation card: choose an evaluation, see its report; admins can run one. */
export function evaluationSection(errors, isAdmin) {
  const select = h("select", { id: "eval-select", onChange: () => show(select.value) });
  const box = h("div", { class: "chart-box" });
  const slot = h("div");

  async function show(id) {
    if (!id) return;
    const ev = await guarded(errors, () => get(`/evaluations/${id}`));
    if (ev) replace(box, reportView(ev));
  }

  async function load(selectId) {
    const list = await guarded(errors, () => get("/evaluations", { limit: 100 }));
    if (!list) return;
    if (!list.items.length) {
      replace(select, h("option", { value: "" }, "no evaluations yet"));
      select.disabled = true;
      replace(box, h("p", { class: "muted empty-state" }, isAdmin
        ? "No evaluations yet: run one above (with 500 splits it takes a few minutes; fewer splits are quicker but noisier)."
        : "No evaluations yet: an admin runs them from this page."));
      return;
    }
    select.disabled = false;
    replace(select, list.items.map((ev) => h("option", { value: ev.id }, `#${ev.id} ${ev.status} ${shortTime(ev.created_at)}`)));
    select.value = String(selectId ?? list.items[0].id);
    show(select.value);
  }

  const splits = h("input", { id: "eval-splits", type: "number", min: 1, step: 1, value: 500 });
  const testSize = h("input", { id: "eval-test", type: "number", min: 1, step: 1, value: 20 });
  const form = h("form", { class: "row admin-action", "aria-label": "Run an evaluation" },
    h("label", { for: "eval-splits", title: "How many times the labelled clips are split into training and test sets" },
      "Splits "), splits,
    h("label", { for: "eval-test", title: "How many labelled clips each split holds out for testing" },
      " clips held out per split "), testSize,
    h("button", { type: "submit" }, "Run evaluation"), slot);
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    const job = await guarded(errors, () => post("/evaluations",
      { splits: Number(splits.value), test_size: Number(testSize.value), seed: 0 },
      { headers: { "Idempotency-Key": idempotencyKey() } }));
    if (!job) return;
    const progress = jobProgress(job, { label: "Evaluation job" });
    replace(slot, progress.el);
    const done = await progress.done.catch((err) => {
      errors.show(err);
      return null;
    });
    load(done && done.result ? done.result.evaluation_id : undefined);
  });

  load();
  return h("section", { class: "card" }, h("h2", {}, "How well each method predicts (the paper's Table 1)"),
    h("p", { class: "muted help" }, "Each split trains every method on part of the rated blends and "
      + "measures its error on the blends held out. Methods: kernel ridge regression (krr), support vector "
      + "regression (svr), linear ridge regression (ridge) and, as a baseline, linear interpolation: the "
      + "two source clips' ratings mixed by α (linear)."),
    isAdmin ? form : null, h("div", { class: "row" }, h("label", { for: "eval-select" }, "Evaluation "), select), box);
}

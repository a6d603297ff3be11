// Models: the trained regressors with their CV scores, train now and activate (admin), the
// Table 1 report as a table and bar chart, and the Figure 1 curves for a chosen pair.

import { get, idempotencyKey, post } from "../api.js";
import { lineChart } from "../charts.js";
import { errorArea, fmt, guarded, h, jobProgress, replace } from "../ui.js";
import { agreementSection } from "./agreement.js";
import { evaluationSection } from "./evaluations.js";

export const title = "Models";

const KINDS = ["krr", "svr", "ridge", "linear"];

/** The training decision ({activated, reason, ...}) in words. */
function decisionText(decision) {
  if (!decision) return "";
  if (typeof decision === "string") return decision;
  return decision.reason || (decision.activated ? "activated" : "not activated");
}

export async function mount(root, ctx) {
  const isAdmin = ctx.user.role === "admin";
  const errors = errorArea();
  const modelsBox = h("div", { class: "table-box" });
  const trainSlot = h("div");
  let models = [];

  async function loadModels() {
    const list = await guarded(errors, () => get("/models", { limit: 200 }));
    if (!list) return;
    models = list.items;
    const cols = ["id", "kind", "version", "labels", "CV Flow", "CV Weight", "CV Time", "CV mean", "active", "decision"];
    if (isAdmin) cols.push("");
    replace(modelsBox, models.length ? h("table", {},
      h("caption", {}, `Models (${list.total}); CV scores are cross-validated errors, lower is better`),
      h("thead", {}, h("tr", {}, cols.map((c) => h("th", { scope: "col" }, c)))),
      h("tbody", {}, models.map((m) => h("tr", { class: m.active ? "active" : "" },
        h("td", {}, m.id), h("td", {}, m.kind), h("td", {}, m.version), h("td", {}, m.n_labels),
        ["flow", "weight", "time", "mean"].map((k) => h("td", {}, fmt(m.cv_scores && m.cv_scores[k], 3))),
        h("td", {}, m.active ? "active" : ""), h("td", { class: "decision" }, decisionText(m.decision)),
        isAdmin ? h("td", {}, m.active ? null : h("button", { type: "button", class: "admin-action",
          "aria-label": `Activate model ${m.id}`, onClick: () => activate(m) }, "Activate")) : null))))
      : h("p", { class: "muted" }, "No models yet."));
    fillModelSelect();
  }

  async function activate(m) {
    if (await guarded(errors, () => post(`/models/${m.id}/activate`))) loadModels();
  }

  const kindSelect = h("select", { id: "train-kind" }, KINDS.map((k) => h("option", { value: k }, k)));
  const trainForm = h("form", { class: "row admin-action", "aria-label": "Train a model" },
    h("label", { for: "train-kind" }, "Kind "), kindSelect,
    h("button", { type: "submit", class: "primary" }, "Train now"), trainSlot);
  trainForm.addEventListener("submit", async (e) => {
    e.preventDefault();
    const job = await guarded(errors, () => post("/models/train", { kind: kindSelect.value },
      { headers: { "Idempotency-Key": idempotencyKey() } }));
    if (!job) return;
    const progress = jobProgress(job, { label: "Training job" });
    replace(trainSlot, progress.el);
    if (await progress.done.catch((err) => errors.show(err))) loadModels();
  });

  // Figure 1: predicted Effort against α for one pair of fragments.
  const modelSelect = h("select", { id: "curve-model" });
  const fragI = h("select", { id: "curve-i" });
  const fragJ = h("select", { id: "curve-j" });
  const curveBox = h("div", { class: "chart-box" });
  const curveForm = h("form", { class: "row wrap", "aria-label": "Figure 1 curves" },
    h("label", { for: "curve-model" }, "Model "), modelSelect,
    h("label", { for: "curve-i" }, " fragment i "), fragI,
    h("label", { for: "curve-j" }, " fragment j "), fragJ,
    h("button", { type: "submit" }, "Draw curves"));
  function fillModelSelect() {
    replace(modelSelect, models.map((m) => h("option", { value: m.id, selected: m.active },
      `#${m.id} ${m.kind} v${m.version}${m.active ? " (active)" : ""}`)));
  }
  curveForm.addEventListener("submit", async (e) => {
    e.preventDefault();
    if (!modelSelect.value) return errors.show("There is no model to draw curves for yet.");
    const curve = await guarded(errors, () => get(`/models/${modelSelect.value}/curve`,
      { fragment_i: fragI.value, fragment_j: fragJ.value, points: 31 }));
    if (!curve) return;
    replace(curveBox, lineChart({
      x: curve.alpha, title: `Predicted Effort vs α, fragments #${fragI.value} and #${fragJ.value}`,
      xLabel: "α (0 = fragment i, 1 = fragment j)",
      series: [["Flow", curve.flow], ["Weight", curve.weight], ["Time", curve.time]]
        .map(([name, values]) => ({ name, values })),
    }));
  });

  const [fragments, clusters] = await Promise.all([
    guarded(errors, () => get("/fragments", { limit: 500 })),
    get("/clusters").catch(() => null),
  ]);
  if (fragments) {
    const opts = () => fragments.items.map((f) => h("option", { value: f.id }, `#${f.id} ${f.action}`));
    replace(fragI, opts());
    replace(fragJ, opts());
    // default pair: two fragments with the same content (the first cluster that has two)
    const pair = clusters && clusters.items.find((c) => c.fragment_ids.length > 1);
    if (pair) {
      fragI.value = String(pair.fragment_ids[0]);
      fragJ.value = String(pair.fragment_ids[1]);
    } else if (fragments.items.length > 1) fragJ.selectedIndex = 1;
  }

  root.append(h("div", { class: "models-page" },
    h("h1", {}, "Models"), errors.el,
    h("section", { class: "card" }, h("h2", {}, "Trained models"), isAdmin ? trainForm : null, modelsBox),
    evaluationSection(errors, isAdmin),
    isAdmin ? agreementSection(errors) : null,
    h("section", { class: "card" }, h("h2", {}, "Figure 1: predicted style against α"), curveForm, curveBox)));
  await loadModels();
}

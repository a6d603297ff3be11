// Models: the trained regressors with their cross-validated errors and what they were trained
// on, train now and activate (admin), the method comparison (the paper's Table 1) as a table
// and bar chart, and the predicted style along a blend (the paper's Figure 1) for a chosen pair.

import { describe, get, idempotencyKey, post } from "../api.js";
import { lineChart } from "../charts.js";
import { errorArea, fmt, guarded, h, jobProgress, replace } from "../ui.js";
import { agreementSection } from "./agreement.js";
import { evaluationSection } from "./evaluations.js";

export const title = "Models";

const KINDS = [
  ["krr", "krr: kernel ridge regression"],
  ["svr", "svr: support vector regression"],
  ["ridge", "ridge: linear ridge regression"],
  ["linear", "linear: the source clips' ratings mixed by α (baseline)"],
];

/** What a model was trained on, from decision.label_sources ({expert, estimate} item counts). */
function trainedOn(decision) {
  const src = (decision && decision.label_sources) || null;
  if (!src) return h("span", { class: "muted" }, "—");
  const expert = Number(src.expert || 0);
  const estimate = Number(src.estimate || 0);
  const parts = [`${expert} clip${expert === 1 ? "" : "s"} rated by experts`];
  if (estimate) parts.push(`${estimate} machine estimate${estimate === 1 ? "" : "s"}`);
  return h("span", {
    class: estimate ? "warn trained-on" : "trained-on",
    dataset: { estimates: String(estimate) },
    title: estimate ? "Clips without an expert rating were filled in with the machine's own estimate." : null,
  }, parts.join(" + "), estimate && !expert ? " (no expert ratings)" : "");
}

/** The training decision ({activated, reason, ...}) in words. */
function decisionText(decision) {
  if (!decision) return "";
  if (typeof decision === "string") return decision;
  return decision.reason || (decision.activated ? "activated" : "not activated");
}

export async function mount(root, ctx) {
  const isAdmin = ctx.user.role === "admin";
  const errors = errorArea();
  const modelsBox = h("div", { class: "table-box models-box" });
  const trainSlot = h("div");
  let models = [];

  async function loadModels() {
    const list = await guarded(errors, () => get("/models", { limit: 200 }));
    if (!list) return;
    models = list.items;
    const cols = ["id", "kind", "version", "labels", "trained on", "error Flow", "error Weight", "error Time",
      "error mean", "active", "decision"];
    if (isAdmin) cols.push("");
    replace(modelsBox, models.length ? h("table", {},
      h("caption", {}, `Models (${list.total}); errors are cross-validated (CV): each is the mean squared `
        + "error on ratings held out while training, on the −3 to +3 scale; lower is better"),
      h("thead", {}, h("tr", {}, cols.map((c) => h("th", { scope: "col" }, c)))),
      h("tbody", {}, models.map((m) => h("tr", { class: m.active ? "active" : "", dataset: { model: m.id } },
        h("td", {}, m.id), h("td", { title: (KINDS.find(([k]) => k === m.kind) || [])[1] || null }, m.kind),
        h("td", {}, m.version), h("td", {}, m.n_labels), h("td", {}, trainedOn(m.decision)),
        ["flow", "weight", "time", "mean"].map((k) => h("td", {}, fmt(m.cv_scores && m.cv_scores[k], 3))),
        h("td", {}, m.active ? "active" : ""), h("td", { class: "decision" }, decisionText(m.decision)),
        isAdmin ? h("td", {}, m.active ? null : h("button", { type: "button", class: "admin-action",
          "aria-label": `Activate model ${m.id}`, onClick: () => activate(m) }, "Activate")) : null))))
      : h("p", { class: "muted empty-state" }, isAdmin
        ? ["No models yet. Train one above once experts have rated some blends and their source clips. ",
          "A training started automatically may still be running: see the ",
          h("a", { href: "#/jobs" }, "Jobs page"), "."]
        : "No models yet: an admin trains one once experts have rated enough clips (a training may be "
          + "running now). Style transfer works once a model is active."));
    fillModelSelect();
  }

  async function activate(m) {
    if (await guarded(errors, () => post(`/models/${m.id}/activate`))) loadModels();
  }

  const kindSelect = h("select", { id: "train-kind" },
    KINDS.map(([k, text]) => h("option", { value: k }, text)));
  const trainForm = h("form", { class: "row admin-action", "aria-label": "Train a model" },
    h("label", { for: "train-kind" }, "Method "), kindSelect,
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

  // The paper's Figure 1: predicted Effort against α for one pair of fragments.
  const modelSelect = h("select", { id: "curve-model" });
  const fragI = h("select", { id: "curve-i" });
  const fragJ = h("select", { id: "curve-j" });
  const curveBox = h("div", { class: "chart-box" });
  const curveErrors = errorArea();
  const curveForm = h("form", { class: "row wrap", "aria-label": "Predicted style along a blend" },
    h("label", { for: "curve-model" }, "Model "), modelSelect,
    h("label", { for: "curve-i" }, " clip i "), fragI,
    h("label", { for: "curve-j" }, " clip j "), fragJ,
    h("button", { type: "submit" }, "Draw curves"));
  function fillModelSelect() {
    replace(modelSelect, models.length ? models.map((m) => h("option", { value: m.id, selected: m.active },
      `#${m.id} ${m.kind} v${m.version}${m.active ? " (active)" : ""}`))
      : h("option", { value: "" }, "no models yet"));
    modelSelect.disabled = !models.length;
  }
  curveForm.addEventListener("submit", async (e) => {
    e.preventDefault();
    if (!modelSelect.value) return errors.show("There is no model to draw curves for yet: train one first.");
    const curve = await guarded(errors, () => get(`/models/${modelSelect.value}/curve`,
      { fragment_i: fragI.value, fragment_j: fragJ.value, points: 31 }));
    if (!curve) return;
    const band = curve.uncertainty;
    replace(curveBox, lineChart({
      x: curve.alpha, title: `Predicted Effort along the blend of clips #${fragI.value} and #${fragJ.value}`,
      xLabel: "α (0 = clip i, 1 = clip j)",
      series: [["Flow", "flow"], ["Weight", "weight"], ["Time", "time"]]
        .map(([name, key]) => ({ name, values: curve[key], band: band ? band[key] : null })),
    }), h("p", { class: band ? "muted curve-note" : "muted curve-note no-band",
      dataset: { band: band ? "drawn" : "none" } }, band
      ? `Shaded: the predicted Effort ± ${band.width_sd} standard deviations of the model's own uncertainty.`
      : `No uncertainty band: ${curve.uncertainty_note}.`));
  });

  const [fragments, clusters] = await Promise.all([
    guarded(errors, () => get("/fragments", { limit: 500 })),
    get("/clusters").catch((err) => {
      // only the default pair needs them: say so in the curves' card (the page's error area is
      // cleared by the next request) and go on
      curveErrors.show(`Could not load the kinds of movement for the default pair of clips: ${describe(err)}`);
      return null;
    }),
  ]);
  if (fragments) {
    const opts = () => fragments.items.map((f) => h("option", { value: f.id }, `#${f.id} ${f.action}`));
    replace(fragI, opts());
    replace(fragJ, opts());
    // default pair: two fragments of the same kind of movement (the first cluster with two)
    const pair = clusters && clusters.items.find((c) => c.fragment_ids.length > 1);
    if (pair) {
      fragI.value = String(pair.fragment_ids[0]);
      fragJ.value = String(pair.fragment_ids[1]);
    } else if (fragments.items.length > 1) fragJ.selectedIndex = 1;
  }

  root.append(h("div", { class: "models-page" },
    h("h1", {}, "Models"), errors.el,
    h("section", { class: "card" }, h("h2", {}, "Trained models"),
      h("p", { class: "muted help" }, "A model predicts the Effort (Flow, Weight, Time) of a blend from the "
        + "movement of its two source clips, their ratings and α; style transfer uses the active model. "
        + "Only one model is active at a time."),
      isAdmin ? trainForm : null, modelsBox),
    evaluationSection(errors, isAdmin),
    isAdmin ? agreementSection(errors) : null,
    h("section", { class: "card" }, h("h2", {}, "Predicted style along a blend (the paper's Figure 1)"),
      h("p", { class: "muted help" }, "α mixes two clips: 0 is clip i, 1 is clip j, values between blend "
        + "them and values outside 0–1 exaggerate one of them (blends use −0.25 to 1.25). The curves show "
        + "the Effort the model predicts at each α."),
      h("p", { class: "muted help band-help" }, "The shaded band shows where the model is unsure: it is "
        + "narrow near blends it was trained on and wide where it has seen no rated blend like this one, "
        + "so rating blends there teaches it most. Only kernel ridge (krr) models measure this."),
      curveForm, curveErrors.el, curveBox)));
  await loadModels();
}

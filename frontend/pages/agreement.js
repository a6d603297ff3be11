// Expert agreement (admins): ICC and Krippendorff's alpha per factor, and per expert the
// test-retest ICC next to the bias and scale that training removes from their labels.

import { get } from "../api.js";
import { FACTOR_KEYS } from "../effort.js";
import { fmt, guarded, h, replace } from "../ui.js";

const cap = (s) => s.charAt(0).toUpperCase() + s.slice(1);

function factorTable(report) {
  return h("table", { class: "agreement-factors" },
    h("caption", {}, "Agreement between experts (first ratings)"),
    h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "factor"), h("th", { scope: "col" }, "ICC(2,1)"),
      h("th", { scope: "col" }, "Krippendorff α"), h("th", { scope: "col" }, "items rated twice"))),
    h("tbody", {}, FACTOR_KEYS.map((f) => {
      const s = report.factors[f] || {};
      return h("tr", {}, h("th", { scope: "row" }, cap(f)), h("td", {}, fmt(s.icc, 2)),
        h("td", {}, fmt(s.krippendorff_alpha, 2)), h("td", {}, String(s.n_items ?? 0)));
    })));
}

function expertTable(report) {
  const perFactor = (obj, digits, signed) => FACTOR_KEYS.map((f) => {
    const v = obj ? obj[f] : null;
    const text = fmt(v, digits);
    return h("td", {}, signed && typeof v === "number" && v > 0 ? `+${text}` : text);
  });
  return h("table", { class: "agreement-experts" },
    h("caption", {}, "Per expert: test-retest ICC, and the bias and scale removed before training"),
    h("thead", {},
      h("tr", {}, h("th", { scope: "col", rowspan: 2 }, "expert"), h("th", { scope: "col", rowspan: 2 }, "labels"),
        h("th", { scope: "colgroup", colspan: 3 }, "test-retest ICC"), h("th", { scope: "colgroup", colspan: 3 }, "bias"),
        h("th", { scope: "colgroup", colspan: 3 }, "scale")),
      h("tr", {}, [0, 1, 2].flatMap(() => FACTOR_KEYS.map((f) => h("th", { scope: "col" }, cap(f)))))),
    h("tbody", {}, report.experts.map((e) => h("tr", {},
      h("th", { scope: "row" }, e.name || `#${e.annotator_id}`),
      h("td", {}, `${e.n_labels} (${e.n_repeats} repeats)`),
      perFactor(e.retest, 2, false), perFactor(e.bias, 2, true), perFactor(e.scale, 2, false),
      e.calibrated ? null : h("td", { class: "muted" }, `uncorrected: ${e.n_shared} shared items`)))));
}

/** The agreement card of the models page (admins only). */
export function agreementSection(errors) {
  const box = h("div", {}, h("p", { class: "muted" }, "Loading agreement…"));
  guarded(errors, () => get("/labels/agreement")).then((report) => {
    if (!report) return;
    if (!report.experts.length) replace(box, h("p", { class: "muted" }, "No expert labels yet."));
    else replace(box, factorTable(report), expertTable(report));
  });
  return h("section", { class: "card", id: "agreement" }, h("h2", {}, "Expert agreement and calibration"), box);
}

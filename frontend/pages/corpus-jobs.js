// The corpus page's long-running actions: content matching (clusters) and blend generation.

import { get, idempotencyKey, post } from "../api.js";
import { ALPHA_RANGE } from "../effort.js";
import { helpLine } from "../glossary.js";
import { guarded, h, jobProgress, replace } from "../ui.js";

/** Run a job-creating POST and show its progress bar in `slot`; resolves with the final job. */
async function runJob(errors, slot, label, path, body) {
  const job = await guarded(errors, () => post(path, body, { headers: { "Idempotency-Key": idempotencyKey() } }));
  if (!job) return null;
  const progress = jobProgress(job, { label });
  replace(slot, progress.el);
  return progress.done.catch((err) => {
    errors.show(err);
    return null;
  });
}

/** Content clusters table plus the "Run matching" form; returns {el, load}. */
export function clustersSection(errors, onDone) {
  const box = h("div", { class: "table-box" });
  const slot = h("div");
  const nInput = h("input", { id: "match-n", type: "number", min: 1, step: 1, placeholder: "automatic",
    title: "Fragments with an action name are grouped by that name; this number only splits the unnamed ones" });
  const form = h("form", { class: "row", "aria-label": "Run matching" },
    h("label", { for: "match-n" }, "Clusters of unnamed fragments "), nInput,
    h("button", { type: "submit" }, "Run matching"), slot);

  async function load() {
    const list = await guarded(errors, () => get("/clusters"));
    if (!list) return;
    replace(box, list.items.length ? [helpLine("medoid", { label: "Medoid" }), h("table", {},
      h("caption", {}, `Content clusters (${list.total})`),
      h("thead", {}, h("tr", {}, ["cluster", "fragments", "medoid", "actions"].map((c) => h("th", { scope: "col" }, c)))),
      h("tbody", {}, list.items.map((c) => h("tr", {},
        h("td", {}, c.cluster), h("td", {}, c.fragment_ids.length), h("td", {}, `#${c.medoid_id}`),
        h("td", {}, Object.entries(c.actions || {}).map(([a, n]) => `${a} × ${n}`).join(", "))))))]
      : h("p", { class: "muted" }, "No clusters yet: define fragments, then run matching."));
  }

  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    const n = nInput.value ? Number(nInput.value) : null;
    const job = await runJob(errors, slot, "Matching", "/matching", { n_clusters: n });
    if (job) {
      await load();
      onDone();
    }
  });

  const el = h("section", { class: "card", id: "clusters" }, h("h2", {}, "Content clusters"),
    helpLine("cluster", { label: "Content cluster" }), form, box);
  return { el, load };
}

/** The "Generate blends" form (count, α range, random seed) with its progress bar and the
 * plain-words help for seeds, α and the random seed. */
export function blendsForm(errors) {
  const field = (id, label, attrs) => [h("label", { for: id }, label), h("input", { id, type: "number", ...attrs })];
  const [cl, count] = field("blend-count", "Count ", { min: 1, step: 1, value: 20, required: true });
  const [al, amin] = field("blend-amin", " α from ", { min: ALPHA_RANGE[0], max: ALPHA_RANGE[1], step: 0.05, value: ALPHA_RANGE[0], required: true });
  const [bl, amax] = field("blend-amax", " to ", { min: ALPHA_RANGE[0], max: ALPHA_RANGE[1], step: 0.05, value: ALPHA_RANGE[1], required: true });
  const [sl, seed] = field("blend-seed", " Random seed ", { step: 1, value: 0 });
  const slot = h("div");
  const result = h("p", { class: "muted", role: "status" });
  const form = h("form", { class: "row wrap", "aria-label": "Generate blends" },
    cl, count, al, amin, bl, amax, sl, seed, h("button", { type: "submit", class: "primary" }, "Generate"), slot, result);
  const help = h("div", { class: "blend-help" },
    helpLine("seed", { label: "Seeds" }), helpLine("α"), helpLine("random seed", { label: "Random seed" }));
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    result.textContent = "";
    const body = { count: Number(count.value), alpha_min: Number(amin.value),
      alpha_max: Number(amax.value), seed: Number(seed.value || 0) };
    const job = await runJob(errors, slot, "Blend generation", "/blends/generate", body);
    if (job) result.textContent = `Done${job.result ? ": " + JSON.stringify(job.result) : ""}.`;
  });
  return h("div", { class: "blends-form" }, help, form);
}

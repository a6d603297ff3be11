// The corpus page's library import: a directory under the server's library root, actions from
// a regex on the file paths or from a CSV, the job's progress, then what it imported.

import { idempotencyKey, post } from "../api.js";
import { guarded, h, jobProgress, replace } from "../ui.js";

const SHOWN = 50; // failures and unmatched files listed (the counts are exact)

function table(caption, columns, rows) {
  return h("table", {},
    h("caption", {}, caption),
    h("thead", {}, h("tr", {}, columns.map((c) => h("th", { scope: "col" }, c)))),
    h("tbody", {}, rows.map((r) => h("tr", {}, r.map((v) => h("td", {}, v))))));
}

/** What the job's result says: counts, skeleton groups, actions, failures, unmatched files. */
function resultView(r) {
  const counts = table("Files", ["found", "imported", "changed", "already imported", "failed"],
    [[r.found, r.imported, r.changed, r.skipped, r.failed]]);
  counts.classList.add("library-counts");
  const parts = [counts];
  if (r.skeletons.length) {
    parts.push(table("Skeleton groups (the directory's takes)", ["skeleton", "takes", "joints"],
      r.skeletons.map((g) => [`#${g.skeleton_id}`, g.takes, g.n_joints])));
  }
  const actions = Object.entries(r.actions);
  if (actions.length) parts.push(table("Actions", ["action", "takes"], actions));
  if (r.failures.length) {
    const more = r.failed > SHOWN ? ` (first ${SHOWN} of ${r.failed})` : "";
    const failures = table(`Failed files${more}`, ["file", "error"],
      r.failures.slice(0, SHOWN).map((f) => [f.path, f.error]));
    failures.classList.add("library-failures");
    parts.push(failures);
  }
  if (r.unmatched) {
    const shown = r.unmatched_files.slice(0, SHOWN).join(", ");
    const more = r.unmatched > SHOWN ? ` and ${r.unmatched - SHOWN} more` : "";
    parts.push(h("p", { class: "muted" }, `No action for ${r.unmatched} file(s): ${shown}${more}.`));
  }
  return parts;
}

/** The "Import a library" card; `onDone()` runs after a successful import (reload takes). */
export function librarySection(errors, onDone) {
  const dir = h("input", { id: "library-dir", type: "text", required: true, size: 32,
    placeholder: "a directory under the library root" });
  const regex = h("input", { id: "library-regex", type: "text", size: 32,
    placeholder: "dataset-1_(?P<action>[a-z-]+)_" });
  const csv = h("input", { id: "library-csv", type: "text", size: 24, placeholder: "actions.csv" });
  const slot = h("div");
  const box = h("div", { class: "table-box library-result", role: "status" });
  const form = h("form", { class: "row wrap", "aria-label": "Import a library" },
    h("label", { for: "library-dir" }, "Directory "), dir,
    h("label", { for: "library-regex" }, " Action regex "), regex,
    h("label", { for: "library-csv" }, " or actions CSV "), csv,
    h("button", { type: "submit", class: "primary" }, "Import"), slot);
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    replace(box, []);
    const body = { directory: dir.value.trim(), action_regex: regex.value.trim() || null,
      actions_csv: csv.value.trim() || null };
    const job = await guarded(errors, () =>
      post("/library/imports", body, { headers: { "Idempotency-Key": idempotencyKey() } }));
    if (!job) return;
    const progress = jobProgress(job, { label: "Library import" });
    replace(slot, progress.el);
    const final = await progress.done.catch((err) => {
      errors.show(err);
      return null;
    });
    if (!final) return;
    replace(box, resultView(final.result));
    onDone();
  });
  return h("section", { class: "card", id: "library-import" }, h("h2", {}, "Import a library"),
    h("p", { class: "muted" }, "Every .bvh file below the directory becomes a take; files "
      + "imported before are skipped, bad files are listed and skipped. A named group "
      + "(?P<action>…) in the regex, searched in each file's path, names its action."),
    form, box);
}

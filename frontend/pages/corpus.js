// Corpus (admin): upload BVH takes or import a library directory, define fragments by dragging
// a range on a take's timeline, see the content clusters, run matching and generate blends with
// a job progress bar.

import { del, get, post, upload } from "../api.js";
import { rangeSelector } from "../timeline.js";
import { errorArea, guarded, h, replace } from "../ui.js";
import { Player, SkeletonView } from "../viewer.js";
import { gaitSection } from "./corpus-gait.js";
import { blendsForm, clustersSection } from "./corpus-jobs.js";
import { librarySection } from "./corpus-library.js";
import { pager } from "./paging.js";

export const title = "Corpus";

function num(id, label, attrs) {
  return [h("label", { for: id }, label), h("input", { id, type: "number", ...attrs })];
}

const PAGE_SIZE = 500;
const FRAGMENTS_PAGE = 100; // a take's fragments (strides of a long walk can be many)

export async function mount(root) {
  const takesPager = pager({ id: "takes-pager", pageSize: PAGE_SIZE, noun: "takes", onPage: (o) => loadTakes(o) });
  const fragmentsPager = pager({ id: "fragments-pager", pageSize: FRAGMENTS_PAGE, noun: "fragments",
    onPage: (o) => loadFragments(o) });
  fragmentsPager.show(0, 0, 0); // hidden until an open take has more than a page
  const errors = errorArea();
  const takesBox = h("div", { class: "table-box" });
  const fragmentsBox = h("div", { class: "table-box" });
  const stage = h("div", { class: "stage single short" });
  const controls = h("div", { class: "controls" });
  const view = new SkeletonView(stage, { title: "Take",
    empty: "Open a take from the list above to play it here and mark its fragments." });
  const player = new Player(controls, { label: "Take", loop: true });
  player.add(view);
  let take = null;
  let fragmentsSeq = 0;
  let fragmentsTotal = 0;

  const [startLabel, startInput] = num("frag-start", "Start frame ", { min: 0, step: 1, value: 0 });
  const [endLabel, endInput] = num("frag-end", " End frame (exclusive) ", { min: 1, step: 1, value: 1 });
  const actionInput = h("input", { id: "frag-action", type: "text", required: true, placeholder: "e.g. walk" });
  const range = rangeSelector(player, (r) => {
    if (!r) return;
    startInput.value = String(r.start);
    endInput.value = String(r.end);
  });
  const syncRange = () => range.set(Number(startInput.value), Number(endInput.value));
  startInput.addEventListener("input", syncRange);
  endInput.addEventListener("input", syncRange);
  const takeTitle = h("h2", {}, "Open a take above to see it and define fragments");
  const gait = gaitSection(errors, player, { getTake: () => take, onAdded: () => showAdded() });

  const fragmentForm = h("form", { class: "row wrap", "aria-label": "Define a fragment" },
    startLabel, startInput, endLabel, endInput,
    h("label", { for: "frag-action" }, " Action "), actionInput,
    h("button", { type: "submit", class: "primary" }, "Add fragment"),
    h("button", { type: "button", id: "frag-whole", onClick: () => addFragment(true) }, "Whole take as fragment"));
  fragmentForm.addEventListener("submit", (e) => {
    e.preventDefault();
    addFragment(false);
  });

  async function addFragment(whole) {
    if (!take) return errors.show("Choose a take first.");
    if (!actionInput.value.trim()) return errors.show("Name the action of the fragment.");
    const body = whole ? { whole: true, action: actionInput.value.trim() }
      : { start: Number(startInput.value), end: Number(endInput.value), action: actionInput.value.trim() };
    const made = await guarded(errors, () => post(`/takes/${take.id}/fragments`, body));
    if (made) await showAdded();
  }

  async function openTake(t) {
    take = t;
    fragmentsSeq += 1; // the earlier take's list and page position go with it
    fragmentsTotal = 0;
    fragmentsPager.show(0, 0, 0);
    // the earlier take's suggestions go with its title, in the same step
    gait.reset();
    takeTitle.textContent = `Take #${t.id}: ${t.name} (${t.n_frames} frames at ${t.fps} fps)`;
    const motion = await guarded(errors, () => get(`/takes/${t.id}/motion`));
    if (!motion) return;
    view.setMotion(motion);
    player.reset();
    range.clear();
    startInput.max = String(t.n_frames - 1);
    endInput.max = String(t.n_frames);
    endInput.value = String(t.n_frames);
    await loadFragments(0);
  }

  async function loadTakes(offset = takesPager.offset) {
    const list = await guarded(errors, () => get("/takes", { limit: PAGE_SIZE, offset }));
    if (!list) return;
    if (!list.items.length && offset > 0 && list.total > 0) {
      return loadTakes(Math.max(0, Math.floor((list.total - 1) / PAGE_SIZE) * PAGE_SIZE));
    }
    takesPager.show(offset, list.items.length, list.total);
    replace(takesBox, list.items.length ? h("table", {},
      h("caption", {}, `Takes (${list.total})`),
      h("thead", {}, h("tr", {}, ["id", "name", "performer", "frames", "fps", "source", ""].map((c) => h("th", { scope: "col" }, c)))),
      h("tbody", {}, list.items.map((t) => h("tr", {},
        h("td", {}, t.id), h("td", {}, t.name), h("td", {}, t.performer || ""), h("td", {}, t.n_frames),
        h("td", {}, t.fps), h("td", {}, t.source),
        h("td", {}, h("button", { type: "button", "aria-label": `Open take ${t.name}`, onClick: () => openTake(t) }, "Open"))))))
      : h("p", { class: "muted" }, "No takes yet: upload BVH files above."));
  }

  /** After adding: the page that holds the first new fragment (ids grow, the list is by id). */
  const showAdded = () => loadFragments(Math.floor(fragmentsTotal / FRAGMENTS_PAGE) * FRAGMENTS_PAGE);

  async function loadFragments(offset = fragmentsPager.offset) {
    if (!take) return;
    const seq = ++fragmentsSeq;
    const list = await guarded(errors, () => get("/fragments", { take_id: take.id, limit: FRAGMENTS_PAGE, offset }));
    if (!list || seq !== fragmentsSeq) return; // another take or page was asked for meanwhile
    if (!list.items.length && offset > 0 && list.total > 0) { // the last page emptied: go back
      return loadFragments(Math.max(0, Math.floor((list.total - 1) / FRAGMENTS_PAGE) * FRAGMENTS_PAGE));
    }
    fragmentsTotal = list.total;
    fragmentsPager.show(offset, list.items.length, list.total);
    replace(fragmentsBox, list.items.length ? h("table", {},
      h("caption", {}, `Fragments of this take (${list.total})`),
      h("thead", {}, h("tr", {}, ["id", "action", "frames", "cluster", ""].map((c) => h("th", { scope: "col" }, c)))),
      h("tbody", {}, list.items.map((f) => h("tr", {},
        h("td", {}, f.id), h("td", {}, f.action), h("td", {}, `${f.start}–${f.end}`),
        h("td", {}, f.cluster ?? "—"),
        h("td", {},
          h("button", { type: "button", "aria-label": `Show fragment ${f.id}`,
            onClick: () => { range.set(f.start, f.end); player.seekFrame(f.start); } }, "Show"),
          h("button", { type: "button", "aria-label": `Delete fragment ${f.id}`, onClick: async () => {
            if (await guarded(errors, () => del(`/fragments/${f.id}`)) !== undefined) loadFragments();
          } }, "Delete"))))))
      : h("p", { class: "muted" }, "No fragments in this take yet."));
  }

  const fileInput = h("input", { id: "take-file", type: "file", accept: ".bvh", multiple: true, required: true });
  const performerInput = h("input", { id: "take-performer", type: "text" });
  const uploadStatus = h("span", { role: "status", class: "muted" });
  const uploadForm = h("form", { class: "row wrap", "aria-label": "Upload takes" },
    h("label", { for: "take-file" }, "BVH files "), fileInput,
    h("label", { for: "take-performer" }, " Performer "), performerInput,
    h("button", { type: "submit", class: "primary" }, "Upload"), uploadStatus);
  uploadForm.addEventListener("submit", async (e) => {
    e.preventDefault();
    errors.clear();
    const files = [...fileInput.files];
    for (const [i, file] of files.entries()) {
      uploadStatus.textContent = `Uploading ${i + 1} / ${files.length}: ${file.name}…`;
      const form = new FormData();
      form.append("file", file);
      form.append("name", file.name.replace(/\.bvh$/i, ""));
      if (performerInput.value.trim()) form.append("performer", performerInput.value.trim());
      if ((await guarded(errors, () => upload("/takes", form))) === undefined) break;
    }
    uploadStatus.textContent = files.length ? `${files.length} file(s) processed.` : "";
    uploadForm.reset();
    loadTakes();
  });

  const clusters = clustersSection(errors, () => loadFragments());
  root.append(h("div", { class: "corpus-page" },
    h("h1", {}, "Corpus"), errors.el,
    h("section", { class: "card" }, h("h2", {}, "Upload takes"), uploadForm),
    librarySection(errors, () => loadTakes()),
    h("section", { class: "card", id: "takes-section" }, h("h2", {}, "Takes"), takesPager.el, takesBox),
    h("section", { class: "card" }, takeTitle, stage, controls,
      h("p", { class: "muted" }, "Drag on the timeline above the slider to select the frames of a fragment."),
      fragmentForm, gait.el, fragmentsPager.el, fragmentsBox),
    clusters.el,
    h("section", { class: "card" }, h("h2", {}, "Generate blends"), blendsForm(errors))));
  await loadTakes();
  await clusters.load();

  return () => {
    player.dispose();
    view.dispose();
  };
}

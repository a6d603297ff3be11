// The expert's labelling page: the next clip plays on loop; three Effort sliders; submit & next,
// skip, undo; keyboard shortcuts; progress. Blind: nothing about the clip's origin is shown.

import { del, describe, get, post } from "../api.js";
import { EffortSliders, FACTORS } from "../effort.js";
import { LabelHistory, LabelQueue } from "../labelqueue.js";
import { errorArea, h, replace } from "../ui.js";
import { Player, SkeletonView } from "../viewer.js";
import { anchorsPanel } from "./anchors.js";
import { labelKeyHandler, SHORTCUTS } from "./label-keys.js";

export const title = "Label";

function sameItem(a, b) {
  return a && b && a.item_type === b.item_type && a.item_id === b.item_id;
}

export async function mount(root, ctx) {
  performance.mark("label:open");
  const project = ctx.project || {};
  const userKey = `motionstyle.${ctx.user.id}`;
  const history = new LabelHistory(`${userKey}.labelHistory`);
  const errors = errorArea();
  const saveState = h("div", { class: "save-state", role: "status", "aria-live": "polite" });
  const progressEl = h("div", { class: "progress-box", "aria-live": "polite" });
  const estimateEl = h("p", { class: "estimate", hidden: true });
  const notice = h("p", { class: "notice", role: "status" });
  const stage = h("div", { class: "stage single" });
  const controls = h("div", { class: "controls" });

  const view = new SkeletonView(stage, { title: "Clip to label", empty: "Loading the next clip…" });
  const player = new Player(controls, { label: "Clip", loop: true });
  player.add(view);

  let current = null; // {item, motion_url, shownAt}
  let skipped = [];
  let busy = false;
  let timing = null; // "first" | "next": which performance measure the next draw closes
  let disposed = false;
  let anchors = null;
  let lastProgress = null; // the server's last word, adjusted locally between answers
  let savedCount = 0; // labels this visit sent to the server ("All labels saved" needs one)

  const sliders = new EffortSliders(h("div"), {
    idPrefix: "label", keys: ["1", "2", "3"], keyboard: false,
    legend: "Effort of this clip",
    help: "Move each slider toward the quality you see; 0 when neither pole stands out.",
  });
  const stepSelect = h("select", { id: "label-step", onChange: () => sliders.setStep(Number(stepSelect.value)) },
    h("option", { value: "0.5", selected: true }, "0.5"), h("option", { value: "0.1" }, "0.1"));
  const submitBtn = h("button", { type: "button", class: "primary", id: "label-submit",
    title: "Submit & next (Enter)", onClick: () => submit() }, "Submit & next");
  const skipBtn = h("button", { type: "button", id: "label-skip", title: "Skip (S)", onClick: () => skip() }, "Skip");
  const undoBtn = h("button", { type: "button", id: "label-undo", title: "Undo last (U or Ctrl+Z)",
    onClick: () => undo() }, "Undo last");
  const estimateBox = project.show_estimates
    ? h("input", { type: "checkbox", id: "label-estimate", onChange: () => refreshEstimate() }) : null;

  const queue = new LabelQueue(`${userKey}.pendingLabels`, {
    onChange: () => renderSaveState(),
    onSaved: (entry, label) => {
      savedCount += 1;
      history.saved(entry.uid, label.id);
      if (!current && !busy && queue.waiting.length === 0) loadNext();
    },
  });

  function renderSaveState() {
    const waiting = queue.waiting.length;
    const rejected = queue.rejected;
    const parts = [];
    if (waiting) {
      parts.push(h("span", { class: "warn" },
        `${waiting} label${waiting > 1 ? "s" : ""} not saved yet`,
        queue.lastError ? ` (${queue.lastError})` : "", "; retrying automatically. "),
      h("button", { type: "button", onClick: () => queue.flush() }, "Retry now"));
    }
    for (const r of rejected) {
      parts.push(h("div", { class: "error" }, `The server refused a label: ${r.rejected} `,
        h("button", { type: "button", onClick: () => queue.remove(r.uid) }, "Discard")));
    }
    if (!parts.length && savedCount) parts.push(h("span", { class: "ok" }, "All labels saved."));
    replace(saveState, parts);
    saveState.hidden = !parts.length;
  }

  function renderProgress(progress) {
    if (!progress) return;
    lastProgress = progress;
    const clusters = progress.clusters || [];
    replace(progressEl,
      h("div", { class: "progress-line" },
        h("label", { for: "label-progress" }, `${progress.labelled} / ${progress.total} labelled`),
        h("progress", { id: "label-progress", max: progress.total || 1, value: progress.labelled })),
      clusters.length ? h("details", { class: "clusters" },
        h("summary", {}, `Per kind of movement (${clusters.length})`),
        h("p", { class: "muted help" }, "Clips are grouped by the movement they show (e.g. walking, reaching)."),
        h("ul", {}, clusters.map((c, k) => h("li", { dataset: { cluster: c.cluster } },
          h("span", {}, `Movement ${k + 1}: ${c.labelled} / ${c.total}`),
          h("progress", { max: c.total || 1, value: c.labelled, "aria-label": `Movement ${k + 1} progress` }))))) : null);
    progressEl.dataset.labelled = String(progress.labelled);
    progressEl.dataset.total = String(progress.total);
  }

  function renderEstimate(estimate) {
    if (!estimateBox || !estimateBox.checked || !estimate) {
      estimateEl.hidden = true;
      return;
    }
    estimateEl.hidden = false;
    estimateEl.textContent = "Machine estimate: " +
      FACTORS.map((f) => `${f.name} ${Number(estimate[f.key]).toFixed(1)}`).join(", ");
  }

  async function fetchNext() {
    return get("/labels/next", { with_estimate: Boolean(estimateBox && estimateBox.checked) });
  }

  async function show(next, values) {
    const motion = await get(next.motion_url);
    if (disposed) return;
    current = { item: next.item, motion_url: next.motion_url, shownAt: 0 };
    sliders.values = values || { flow: 0, weight: 0, time: 0 };
    view.setMotion(motion);
    player.reset();
    root.querySelector(".label-page").dataset.item = `${next.item.item_type}:${next.item.item_id}`;
  }

  async function loadNext() {
    if (busy) return;
    busy = true;
    errors.clear();
    notice.textContent = "";
    try {
      const next = await fetchNext();
      if (disposed) return;
      if (!next) {
        current = null;
        view.setEmpty("No clip to label right now.");
        view.setMotion(null);
        player.reset();
        notice.textContent = skipped.length
          ? "No more clips to label besides the ones you skipped."
          : "The queue is empty: every clip has its labels. Thank you!";
        root.querySelector(".label-page").dataset.item = "";
        timing = null;
        renderProgress(lastProgress);
        return;
      }
      renderProgress(next.progress);
      renderEstimate(next.estimate);
      await show(next);
    } catch (err) {
      errors.show(err);
      timing = null;
    } finally {
      busy = false;
    }
  }

  async function submit() {
    if (!current || busy) return;
    performance.clearMarks("label:submit");
    performance.mark("label:submit");
    timing = "next";
    player.pause(); // free the main thread for the save and the next clip
    const spent = current.shownAt ? (performance.now() - current.shownAt) / 1000 : null;
    const body = { item_type: current.item.item_type, item_id: current.item.item_id, ...sliders.values };
    if (spent !== null) body.time_spent_s = Math.round(spent * 100) / 100;
    const uid = queue.enqueue(body);
    history.push({ uid, item: current.item, motion_url: current.motion_url, values: sliders.values });
    const done = current;
    current = null;
    const ok = await queue.flush();
    if (disposed) return;
    if (ok) {
      if (lastProgress) renderProgress({ ...lastProgress, labelled: lastProgress.labelled + 1 });
      skipped = skipped.filter((s) => !sameItem(s, done.item));
      await loadNext();
    } else {
      timing = null;
      notice.textContent = "Your label is kept in this browser and will be sent as soon as the server answers.";
    }
  }

  async function skip() {
    if (!current || busy) return;
    const was = current.item;
    try {
      await post("/labels/skip", { item_type: was.item_type, item_id: was.item_id });
    } catch (err) {
      if (err.code !== "not_assigned") {
        errors.show(`Could not skip this clip: ${describe(err)}`);
        return;
      }
      // the server no longer holds this clip for you (e.g. another tab moved on): nothing
      // to skip, so simply go on with the clip it holds
    }
    skipped.push(was);
    await loadNext();
    if (current && sameItem(current.item, was)) {
      notice.textContent = "The server offered the same clip again: there is nothing else to label right now.";
    }
  }

  async function undo() {
    if (busy) return;
    const last = history.pop();
    if (!last) {
      notice.textContent = "Nothing to undo.";
      return;
    }
    busy = true;
    errors.clear();
    try {
      if (queue.has(last.uid)) queue.remove(last.uid); // never sent: just forget it
      else if (last.label_id) await del(`/labels/${last.label_id}`);
    } catch (err) {
      history.restore(last); // still stored: it can be undone again
      errors.show(err);
      busy = false;
      return;
    }
    try {
      timing = null;
      await show({ item: last.item, motion_url: last.motion_url }, last.values);
      if (lastProgress && lastProgress.labelled > 0) {
        renderProgress({ ...lastProgress, labelled: lastProgress.labelled - 1 });
      }
      notice.textContent = "Last label undone: adjust it and submit again.";
    } catch (err) {
      errors.show(err);
    } finally {
      busy = false;
    }
  }

  async function refreshEstimate() {
    if (!current) return;
    if (!estimateBox.checked) {
      renderEstimate(null);
      return;
    }
    try {
      const next = await get("/labels/next", { with_estimate: true });
      if (next && sameItem(next.item, current.item)) renderEstimate(next.estimate);
    } catch (err) {
      errors.show(err);
    }
  }

  view.el.addEventListener("motiondrawn", () => {
    const now = performance.now();
    if (current) current.shownAt = now;
    if (timing === "first") {
      performance.mark("label:first-frame");
      performance.measure("label-open-to-first-frame", "label:open", "label:first-frame");
    } else if (timing === "next") {
      performance.clearMarks("label:next-frame");
      performance.mark("label:next-frame");
      performance.measure("label-submit-to-next-frame", "label:submit", "label:next-frame");
    }
    timing = null;
  });

  const onKey = labelKeyHandler(sliders, { submit, skip, undo, togglePlay: () => player.toggle() });
  document.addEventListener("keydown", onKey);

  const side = h("aside", { class: "panel", "aria-label": "Labelling" },
    sliders.el,
    h("div", { class: "row" }, h("label", { for: "label-step" }, "Slider step "), stepSelect),
    h("div", { class: "actions" }, submitBtn, skipBtn, undoBtn),
    saveState, notice, errors.el,
    estimateBox ? h("div", { class: "row" }, estimateBox,
      h("label", { for: "label-estimate" }, " Show machine estimate")) : null,
    estimateEl,
    progressEl);
  // under the player, where the panel's changing height (notices, save state) cannot push it
  // below the fold: on screen without scrolling at 1280x800
  const shortcuts = h("section", { class: "shortcuts", "aria-label": "Keyboard shortcuts" },
    h("h2", {}, "Keys"),
    h("dl", {}, SHORTCUTS.map(([k, what]) => h("div", {}, h("dt", {}, h("kbd", {}, k)), h("dd", {}, what)))));
  const anchorsSlot = h("section", { class: "anchors-slot" });
  root.append(h("div", { class: "label-page" },
    h("section", { class: "main-col", "aria-label": "Clip" }, stage, controls, shortcuts, anchorsSlot), side));
  renderSaveState();

  if (project.show_anchors) {
    anchors = anchorsPanel(anchorsSlot);
  }

  timing = "first";
  const flushed = queue.waiting.length ? await queue.flush() : true;
  if (flushed) await loadNext();
  else {
    timing = null;
    notice.textContent = "Labels from an earlier visit are waiting to be saved; the next clip loads once they are.";
  }

  return () => {
    disposed = true;
    document.removeEventListener("keydown", onKey);
    queue.dispose();
    player.dispose();
    view.dispose();
    if (anchors) anchors.dispose();
  };
}

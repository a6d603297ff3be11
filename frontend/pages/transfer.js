// Style transfer: choose or upload an input take, set the target Effort (constant, or keyframes
// on the timeline), run, follow the job, then play input and result in sync with the per-snippet
// report on the timeline, and download the result BVH. With one style for the whole take, moving
// the sliders shows a live preview in the result view (POST /transfers/preview: not saved, no job;
// debounced, stale requests aborted); "Run transfer" queues the saved, downloadable transfer.
// A transfer is known by its own id everywhere ("Transfer #3", transfer-3.bvh, the address
// #/transfer/3 that opens it again); the job that computes it is background detail.

import { API_ROOT, get, idempotencyKey, post, upload } from "../api.js";
import { EffortSliders } from "../effort.js";
import { drawMarkers, drawSegments } from "../timeline.js";
import { errorArea, fmt, guarded, h, jobProgress, replace, shortTime } from "../ui.js";
import { Player, SkeletonView } from "../viewer.js";
import { pager } from "./paging.js";
import { reachPanel, reportTable, snippetSegments } from "./transfer-report.js";

export const title = "Transfer";

const PREVIEW_DEBOUNCE_MS = 150;
const TAKES_PAGE = 500;
const HISTORY_PAGE = 50;
const TRANSFER_ROUTE = /^#\/transfer\/(\d+)$/;

/** The transfer id in the address (#/transfer/3), or null. */
export function transferFromHash(hash) {
  const m = TRANSFER_ROUTE.exec(hash || "");
  return m ? Number(m[1]) : null;
}

/** Point the address at transfer `id` (or at the plain page) without re-routing. */
function showInAddress(id) {
  const target = id ? `#/transfer/${id}` : "#/transfer";
  if (location.hash !== target) history.replaceState(null, "", target);
  document.title = `${id ? `Transfer #${id}` : "Transfer"} · motionstyle`;
}

export async function mount(root) {
  const errors = errorArea();
  const stage = h("div", { class: "stage double" });
  const controls = h("div", { class: "controls" });
  const inputView = new SkeletonView(stage, { title: "Input",
    empty: "Choose an input take on the right, or upload a BVH file, to see it here." });
  const resultView = new SkeletonView(stage, { title: "Result",
    empty: "The restyled take appears here once you run a transfer (or open an earlier one)." });
  const player = new Player(controls, { label: "Input and result", loop: true });
  player.add(inputView);
  player.add(resultView);
  const takeSelect = h("select", { id: "transfer-take", onChange: () => chooseTake(Number(takeSelect.value)) });
  const fileInput = h("input", { id: "transfer-file", type: "file", accept: ".bvh" });
  const sliders = new EffortSliders(h("div"), { idPrefix: "transfer", step: 0.5,
    onChange: () => schedulePreview() });
  const previewState = h("p", { class: "muted preview-state", id: "transfer-preview-state", role: "status" },
    "Move the sliders to preview the restyled take here (not saved); run the transfer to save and download it.");
  const jobSlot = h("div");
  const resultBox = h("div", { class: "result-box", "aria-live": "polite" });
  const historyBox = h("div", { class: "table-box" });
  const takesPager = pager({ id: "transfer-takes-pager", pageSize: TAKES_PAGE, noun: "takes",
    onPage: (o) => loadTakes(null, o) });
  const historyPager = pager({ id: "transfer-history-pager", pageSize: HISTORY_PAGE, noun: "transfers",
    onPage: (o) => loadHistory(o) });
  const keyframeList = h("ol", { class: "keyframes" });
  let take = null;
  let keyframes = [];
  let previewTimer = null;
  let previewAbort = null;
  let previewSeq = 0;
  let lastInputAt = 0;

  const pageEl = () => root.querySelector(".transfer-page");
  const effortText = (v) => `Flow ${fmt(v.flow, 1)}, Weight ${fmt(v.weight, 1)}, Time ${fmt(v.time, 1)}`;
  const targetKey = (v) => [v.flow, v.weight, v.time].map((x) => Number(x).toFixed(1)).join(",");

  /** Drop the pending and running preview (a newer input, a queued run, another take). */
  function stopPreview() {
    clearTimeout(previewTimer);
    previewTimer = null;
    previewSeq += 1;
    if (previewAbort) previewAbort.abort();
    previewAbort = null;
  }

  function schedulePreview() {
    lastInputAt = performance.now();
    performance.mark("transfer-preview-input");
    if (!take || modeKeys.checked) return;
    stopPreview();
    previewTimer = setTimeout(() => preview(), PREVIEW_DEBOUNCE_MS);
  }

  async function preview() {
    previewTimer = null;
    const seq = previewSeq;
    const controller = new AbortController();
    previewAbort = controller;
    const target = sliders.values;
    const startedAt = lastInputAt;
    replace(previewState, `Previewing ${effortText(target)}…`);
    let answer;
    try {
      answer = await post("/transfers/preview", { take_id: take.id, target, clip_to_reach: clipBox.checked },
        { signal: controller.signal });
    } catch (err) {
      if (seq !== previewSeq || err.name === "AbortError") return;
      previewAbort = null;
      replace(previewState, h("span", { class: "warn" }, `No live preview: ${err.detail || err.message}`));
      return;
    }
    if (seq !== previewSeq) return; // a newer input or a queued run took over
    previewAbort = null;
    const fetchedAt = performance.now();
    const { time, playing } = player; // in place: same phase, paused stays paused
    resultView.setMotion(answer.motion);
    player.reset();
    if (!playing) player.pause();
    if (!playing && time > 0) player.seekFrame(Math.round(time * player.fps));
    else player.time = Math.min(time, Math.max(player.nFrames - 1, 0) / player.fps);
    const shown = { report: answer.report };
    drawSegments(player, snippetSegments(shown, inputView.nFrames, player.nFrames));
    replace(resultBox,
      h("h2", {}, "Preview (not saved)"),
      h("p", { class: "muted" }, `${effortText(target)} with model #${answer.model_id}. ` +
        "Run the transfer to save it and download the BVH."),
      reachPanel(shown),
      reportTable(shown));
    requestAnimationFrame(() => {
      if (seq !== previewSeq) return;
      const ms = performance.measure("transfer-preview", { start: startedAt, end: performance.now() }).duration;
      const el = pageEl();
      el.dataset.previewMs = String(Math.round(ms));
      el.dataset.previewServerMs = String(Math.round(answer.seconds * 1000));
      el.dataset.previewFetchMs = String(Math.round(fetchedAt - startedAt));
      el.dataset.previewTarget = targetKey(target);
      el.dataset.previewCached = String(Boolean(answer.segmentation_cached));
      delete el.dataset.transfer;
      replace(previewState, h("strong", {}, "Preview (not saved)"),
        `: ${effortText(target)}, shown ${Math.round(ms)} ms after the last slider move` +
        (answer.segmentation_cached ? "." : " (first preview of this take: segmented it)."));
    });
  }

  const modeConstant = h("input", { type: "radio", name: "transfer-mode", id: "mode-constant", value: "constant",
    checked: true, onChange: () => renderMode() });
  const modeKeys = h("input", { type: "radio", name: "transfer-mode", id: "mode-keys", value: "keyframes",
    onChange: () => renderMode() });
  const addKeyBtn = h("button", { type: "button", id: "transfer-add-key", onClick: () => addKeyframe(),
    title: "Add a keyframe with the slider values at the current frame of the timeline" }, "Add keyframe here");
  const keyBox = h("div", { class: "keyframe-box", hidden: true }, addKeyBtn, keyframeList);

  function renderMode() {
    keyBox.hidden = !modeKeys.checked;
    if (modeKeys.checked) {
      stopPreview();
      replace(previewState, "Live preview: with one style for the whole take only.");
    }
    drawMarkers(player, modeKeys.checked ? keyframes.map((k) => ({
      frame: Math.round(k.time_s * player.fps), title: `${k.time_s.toFixed(2)} s` })) : []);
  }

  function addKeyframe() {
    if (!take) return errors.show("Choose an input take first.");
    const time_s = Math.round((player.frame / inputView.fps) * 100) / 100;
    keyframes = [...keyframes.filter((k) => k.time_s !== time_s), { time_s, ...sliders.values }]
      .sort((a, b) => a.time_s - b.time_s);
    renderKeyframes();
  }

  function renderKeyframes() {
    replace(keyframeList, keyframes.map((k, i) => h("li", {},
      `${k.time_s.toFixed(2)} s: Flow ${fmt(k.flow, 1)}, Weight ${fmt(k.weight, 1)}, Time ${fmt(k.time, 1)} `,
      h("button", { type: "button", "aria-label": `Remove keyframe at ${k.time_s} s`,
        onClick: () => { keyframes.splice(i, 1); renderKeyframes(); } }, "Remove"))));
    renderMode();
  }

  async function chooseTake(id) {
    stopPreview();
    showInAddress(null); // a new input: no transfer on screen any more
    take = await guarded(errors, () => get(`/takes/${id}`));
    if (!take) return;
    const motion = await guarded(errors, () => get(`/takes/${id}/motion`));
    if (!motion) return;
    inputView.setMotion(motion);
    resultView.setMotion(null);
    replace(resultBox);
    drawSegments(player, []);
    keyframes = [];
    renderKeyframes();
    player.reset();
    delete pageEl().dataset.previewTarget;
    if (!modeKeys.checked) schedulePreview(); // also keeps the take's segmentation for the sliders
  }

  async function loadTakes(selectId, offset = selectId ? 0 : takesPager.offset) {
    const list = await guarded(errors, () => get("/takes", { limit: TAKES_PAGE, offset }));
    if (!list) return;
    takesPager.show(offset, list.items.length, list.total);
    const inputs = list.items.filter((t) => t.source !== "transfer");
    replace(takeSelect, h("option", { value: "" }, "— choose a take —"),
      inputs.map((t) => h("option", { value: t.id }, `#${t.id} ${t.name} (${t.n_frames} frames)`)));
    if (take && inputs.some((t) => t.id === take.id)) takeSelect.value = String(take.id);
    if (selectId) {
      takeSelect.value = String(selectId);
      await chooseTake(selectId);
    }
  }

  fileInput.addEventListener("change", async () => {
    const file = fileInput.files[0];
    if (!file) return;
    const form = new FormData();
    form.append("file", file);
    form.append("name", file.name.replace(/\.bvh$/i, ""));
    const made = await guarded(errors, () => upload("/takes", form));
    fileInput.value = "";
    if (made) await loadTakes(made.id);
  });

  async function showTransfer(transfer) {
    stopPreview();
    const result = transfer.result_take_id
      ? await guarded(errors, () => get(`/takes/${transfer.result_take_id}/motion`)) : null;
    if (transfer.take_id && (!take || take.id !== transfer.take_id)) {
      takeSelect.value = String(transfer.take_id);
      take = await guarded(errors, () => get(`/takes/${transfer.take_id}`));
      const motion = await guarded(errors, () => get(`/takes/${transfer.take_id}/motion`));
      if (motion) inputView.setMotion(motion);
    }
    resultView.setMotion(result || null);
    player.reset();
    drawSegments(player, snippetSegments(transfer, inputView.nFrames, player.nFrames));
    const done = transfer.status === "succeeded" && transfer.result_take_id;
    replace(resultBox,
      h("h2", { id: "transfer-title" }, `Transfer #${transfer.id}: ${transfer.status}`),
      h("p", { class: "muted transfer-meta" }, `Input take #${transfer.take_id}, started ${shortTime(transfer.created_at)} · `,
        h("a", { href: `#/transfer/${transfer.id}`, id: "transfer-link" }, "link to this transfer")),
      done ? h("a", { class: "button primary", id: "transfer-download", href: `${API_ROOT}/transfers/${transfer.id}/bvh`,
        download: `transfer-${transfer.id}.bvh` }, "Download the result BVH") : null,
      reachPanel(transfer),
      reportTable(transfer));
    const el = pageEl();
    el.dataset.transfer = String(transfer.id);
    delete el.dataset.previewTarget;
    showInAddress(transfer.id);
    replace(previewState, h("strong", {}, `Queued transfer #${transfer.id}`),
      done ? ": saved, downloadable." : `: ${transfer.status}.`);
  }

  async function run() {
    if (!take) return errors.show("Choose or upload an input take first.");
    const body = modeKeys.checked
      ? { take_id: take.id, keyframes }
      : { take_id: take.id, target: sliders.values };
    body.clip_to_reach = clipBox.checked;
    if (modeKeys.checked && !keyframes.length) return errors.show("Add at least one keyframe.");
    stopPreview();
    const answer = await guarded(errors, () => post("/transfers", body,
      { headers: { "Idempotency-Key": idempotencyKey() } }));
    if (!answer) return;
    const progress = jobProgress(answer.job, { name: `Transfer #${answer.transfer.id}` });
    replace(jobSlot, progress.el);
    const ok = await progress.done.catch((err) => errors.show(err));
    const transfer = await guarded(errors, () => get(`/transfers/${answer.transfer.id}`));
    if (transfer) await showTransfer(transfer);
    if (ok) loadHistory();
  }

  async function loadHistory(offset = historyPager.offset) {
    const list = await guarded(errors, () => get("/transfers", { limit: HISTORY_PAGE, offset }));
    if (!list) return;
    historyPager.show(offset, list.items.length, list.total);
    replace(historyBox, list.items.length ? h("table", {},
      h("caption", {}, `Earlier transfers (${list.total})`),
      h("thead", {}, h("tr", {}, ["transfer", "input take", "status", "created", ""].map((c) => h("th", { scope: "col" }, c)))),
      h("tbody", {}, list.items.map((t) => h("tr", { dataset: { transfer: t.id } },
        h("td", {}, h("a", { href: `#/transfer/${t.id}`, onClick: (e) => { e.preventDefault(); showTransfer(t); } },
          `Transfer #${t.id}`)),
        h("td", {}, `#${t.take_id}`), h("td", {}, t.status), h("td", {}, shortTime(t.created_at)),
        h("td", {}, h("button", { type: "button", "aria-label": `Open transfer ${t.id}`, onClick: () => showTransfer(t) }, "Open"))))))
      : h("p", { class: "muted" }, "No transfers yet."));
  }

  const clipBox = h("input", { type: "checkbox", id: "transfer-clip", onChange: () => schedulePreview() });
  const clipRow = h("div", { class: "row" }, clipBox, h("label", { for: "transfer-clip",
    title: "Clamp each snippet's target, factor by factor, into the range its blends reach" },
  " clip the target to what the database reaches"));
  const runBtn = h("button", { type: "button", class: "primary", id: "transfer-run", onClick: () => run() }, "Run transfer");
  root.append(h("div", { class: "transfer-page" },
    h("section", { class: "main-col", "aria-label": "Input and result" }, stage, controls, resultBox),
    h("aside", { class: "panel", "aria-label": "Transfer settings" },
      h("h1", {}, "Style transfer"),
      h("div", { class: "row" }, h("label", { for: "transfer-take" }, "Input take "), takeSelect), takesPager.el,
      h("div", { class: "row" }, h("label", { for: "transfer-file" }, "or upload a BVH "), fileInput),
      h("fieldset", { class: "mode" }, h("legend", {}, "Target"),
        modeConstant, h("label", { for: "mode-constant" }, " one style for the whole take "),
        modeKeys, h("label", { for: "mode-keys" }, " keyframes on the timeline")),
      sliders.el, previewState, keyBox, clipRow,
      h("div", { class: "actions" }, runBtn), jobSlot, errors.el, historyPager.el, historyBox)));
  await loadTakes();
  await loadHistory();
  const linked = transferFromHash(location.hash);
  if (linked) {
    const transfer = await guarded(errors, () => get(`/transfers/${linked}`));
    if (transfer) await showTransfer(transfer);
    else showInAddress(null);
  }

  return () => {
    stopPreview();
    player.dispose();
    inputView.dispose();
    resultView.dispose();
  };
}

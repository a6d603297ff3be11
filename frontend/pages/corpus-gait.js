// Corpus: the open take's gait cycles (strides or steps found from its foot contacts,
// GET /takes/{id}/suggested-fragments) drawn on its timeline; the admin names the action and
// adds all or the ticked ones as fragments (POST /takes/{id}/fragments/from-suggestions).

import { get, post } from "../api.js";
import { drawSegments } from "../timeline.js";
import { fmt, guarded, h, replace } from "../ui.js";

const CLASS = "gait-suggestion";
const FOOT_TONE = { left: 0, right: 1 };

/**
 * @param {{show, clear}} errors the page's error area
 * @param {Player} player the take's player (its track gets the suggestions)
 * @param {{getTake: () => object | null, onAdded: () => Promise<void> | void}} hooks
 * @returns {{el: HTMLElement, reset: () => void}}
 */
export function gaitSection(errors, player, { getTake, onAdded }) {
  let suggested = null; // {take_id, unit, foot, items}
  let picked = [];

  const unitSelect = h("select", { id: "gait-unit", "aria-label": "Gait unit" },
    h("option", { value: "stride" }, "strides (same foot)"),
    h("option", { value: "step" }, "steps (alternate feet)"));
  const actionInput = h("input", { id: "gait-action", type: "text", placeholder: "e.g. walk-stride",
    "aria-label": "Action of the added fragments" });
  const status = h("span", { id: "gait-status", role: "status", class: "muted" });
  const list = h("div", { id: "gait-list", class: "table-box" });
  const addSelected = h("button", { type: "button", id: "gait-add-selected", class: "primary",
    disabled: true, onClick: () => add(false) }, "Add selected as fragments");
  const addAll = h("button", { type: "button", id: "gait-add-all", disabled: true,
    onClick: () => add(true) }, "Add all");
  const suggestButton = h("button", { type: "button", id: "gait-suggest", onClick: () => suggest() },
    "Suggest gait cycles");

  function draw() {
    const items = suggested ? suggested.items : [];
    drawSegments(player, items.map((s, i) => ({
      start: s.start, end: s.end, tone: FOOT_TONE[s.foot] ?? 2, label: String(i + 1),
      title: `${suggested.unit} ${i + 1}: frames ${s.start}–${s.end}, ${s.foot} foot, `
        + `${fmt(s.duration)} s, confidence ${fmt(s.confidence)}`,
    })), { className: CLASS });
    for (const el of player.track.querySelectorAll(`.${CLASS}`)) {
      el.classList.toggle("unpicked", !picked[Number(el.dataset.index)]);
    }
    const any = picked.some(Boolean);
    addSelected.disabled = !any;
    addAll.disabled = !items.length;
  }

  function renderList() {
    const items = suggested ? suggested.items : [];
    replace(list, items.length ? h("table", {},
      h("caption", {}, `Suggested ${suggested.unit}s (${items.length})`),
      h("thead", {}, h("tr", {}, ["", "#", "frames", "foot", "seconds", "confidence"]
        .map((c) => h("th", { scope: "col" }, c)))),
      h("tbody", {}, items.map((s, i) => h("tr", {},
        h("td", {}, h("input", { type: "checkbox", class: "gait-pick", checked: picked[i],
          "aria-label": `Select ${suggested.unit} ${i + 1}`, dataset: { index: i },
          onChange: (e) => { picked[i] = e.target.checked; draw(); } })),
        h("td", {}, i + 1), h("td", {}, `${s.start}–${s.end}`), h("td", {}, s.foot),
        h("td", {}, fmt(s.duration)), h("td", {}, fmt(s.confidence)))))) : null);
  }

  function reset() {
    suggested = null;
    picked = [];
    status.textContent = "";
    draw();
    renderList();
  }

  async function suggest() {
    const take = getTake();
    if (!take) return errors.show("Choose a take first.");
    const unit = unitSelect.value;
    status.textContent = "Looking for heel strikes…";
    const found = await guarded(errors, () => get(`/takes/${take.id}/suggested-fragments`, { unit }));
    if (!found || getTake() !== take) {
      status.textContent = "";
      return;
    }
    suggested = found;
    picked = found.items.map(() => true);
    if (found.items.length && !actionInput.value.trim()) actionInput.value = found.items[0].action_suggestion;
    status.textContent = found.items.length
      ? `${found.items.length} ${unit}(s) found; untick the ones you do not want.`
      : `No ${unit}s found: the take has no walking with foot contacts.`;
    draw();
    renderList();
  }

  async function add(all) {
    const take = getTake();
    if (!take || !suggested) return;
    const action = actionInput.value.trim();
    if (!action) return errors.show("Name the action of the new fragments.");
    const ranges = all ? null
      : suggested.items.filter((_, i) => picked[i]).map((s) => ({ start: s.start, end: s.end }));
    const made = await guarded(errors, () => post(`/takes/${take.id}/fragments/from-suggestions`,
      { action, unit: suggested.unit, foot: suggested.foot, ranges }));
    if (!made) return;
    reset();
    status.textContent = `Added ${made.total} fragment(s) named ${action}.`;
    await onAdded();
  }

  const el = h("div", { class: "gait", "aria-label": "Gait cycles" },
    h("div", { class: "row wrap" }, unitSelect, suggestButton, status),
    list,
    h("div", { class: "row wrap" },
      h("label", { for: "gait-action" }, "Action "), actionInput, addSelected, addAll));
  reset();
  return { el, reset };
}

// Decorations on a Player's timeline track: a draggable frame range (for defining fragments),
// coloured segments (the per-snippet transfer report) and point markers (keyframes).

import { h } from "./ui.js";

const pct = (frame, n) => `${(100 * frame) / Math.max(n, 1)}%`;

function frameAt(track, clientX, n) {
  const rect = track.getBoundingClientRect();
  const x = Math.min(Math.max(clientX - rect.left, 0), rect.width);
  return Math.round((x / Math.max(rect.width, 1)) * n);
}

/**
 * Let the user drag a range [start, end) of frames on `player.track`.
 * @param {Player} player
 * @param {(range: {start: number, end: number}) => void} onChange
 * @returns {{get: () => {start, end} | null, set: (start, end) => void, clear: () => void}}
 */
export function rangeSelector(player, onChange) {
  const track = player.track;
  track.classList.add("selectable");
  track.title = "Drag to select a range of frames";
  const band = h("div", { class: "range-band", hidden: true });
  track.append(band);
  let range = null;
  let anchor = null;

  const draw = () => {
    const n = player.nFrames;
    band.hidden = !range;
    if (!range) return;
    band.style.left = pct(range.start, n);
    band.style.width = pct(range.end - range.start, n);
  };
  const set = (start, end, notify = true) => {
    const n = player.nFrames;
    const a = Math.max(0, Math.min(start, end, n));
    const b = Math.min(n, Math.max(start, end));
    range = b > a ? { start: a, end: b } : null;
    draw();
    if (notify) onChange(range);
  };
  track.addEventListener("pointerdown", (e) => {
    if (!player.nFrames) return;
    anchor = frameAt(track, e.clientX, player.nFrames);
    track.setPointerCapture(e.pointerId);
    set(anchor, anchor + 1);
  });
  track.addEventListener("pointermove", (e) => {
    if (anchor === null) return;
    const f = frameAt(track, e.clientX, player.nFrames);
    set(Math.min(anchor, f), Math.max(anchor, f) + (f >= anchor ? 1 : 0));
    player.seekFrame(Math.min(f, player.nFrames - 1));
  });
  const end = (e) => {
    if (anchor === null) return;
    anchor = null;
    track.releasePointerCapture(e.pointerId);
  };
  track.addEventListener("pointerup", end);
  track.addEventListener("pointercancel", end);
  return {
    get: () => range,
    set: (start, endFrame) => set(start, endFrame, false),
    clear: () => {
      range = null;
      draw();
    },
  };
}

/**
 * Draw segments on the track, replacing earlier ones.
 * @param {Player} player
 * @param {{start: number, end: number, label?: string, title?: string, tone?: number}[]} segments
 *   frames of the master motion; `tone` picks one of the alternating colours
 */
export function drawSegments(player, segments, { className = "segment" } = {}) {
  const track = player.track;
  for (const old of track.querySelectorAll(`.${className}`)) old.remove();
  const n = player.nFrames;
  segments.forEach((s, i) => {
    track.append(h("div", {
      class: `${className} tone${(s.tone ?? i) % 4}`,
      title: s.title || s.label || "",
      style: { left: pct(s.start, n), width: pct(Math.max(s.end - s.start, 1), n) },
      dataset: { index: i },
    }, s.label || ""));
  });
}

/** Draw point markers at frames (replacing earlier ones). */
export function drawMarkers(player, markers, { className = "marker" } = {}) {
  const track = player.track;
  for (const old of track.querySelectorAll(`.${className}`)) old.remove();
  const n = player.nFrames;
  markers.forEach((m, i) => {
    track.append(h("div", { class: className, title: m.title || "", style: { left: pct(m.frame, n) },
      dataset: { index: i } }));
  });
}

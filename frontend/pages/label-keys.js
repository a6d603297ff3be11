// Keyboard shortcuts of the labelling page (listed on the page from SHORTCUTS).

import { FACTORS } from "../effort.js";

export const SHORTCUTS = [
  ["1 2 3 / Q W E", "select Flow, Weight, Time"],
  ["↑ ↓", "previous / next factor"],
  ["← →", "adjust by the step (Shift: 0.1)"],
  ["0", "set the factor to 0"],
  ["Enter", "submit & next"],
  ["S", "skip"],
  ["U / Ctrl+Z", "undo last"],
  ["Space", "play / pause"],
];

const FINE_STEP = 0.1;
const PICK = { 1: 0, 2: 1, 3: 2, q: 0, w: 1, e: 2 };

/** True when the key belongs to a text field (shortcuts stay out of the way). */
function isTyping(target) {
  if (!(target instanceof HTMLElement)) return false;
  if (target.isContentEditable || target.tagName === "TEXTAREA" || target.tagName === "SELECT") return true;
  return target.tagName === "INPUT" && !["range", "checkbox", "radio", "button"].includes(target.type);
}

/**
 * A keydown handler for the document.
 * @param {EffortSliders} sliders
 * @param {{submit, skip, undo, togglePlay}} actions  functions called by the shortcuts
 */
export function labelKeyHandler(sliders, { submit, skip, undo, togglePlay }) {
  return (e) => {
    if (isTyping(e.target) || e.altKey || e.metaKey) return;
    const key = e.key.length === 1 ? e.key.toLowerCase() : e.key;
    if (e.ctrlKey) {
      if (key !== "z") return;
      undo();
    } else if (PICK[key] !== undefined) sliders.select(PICK[key]);
    else if (key === "ArrowUp") sliders.select(sliders.selected - 1);
    else if (key === "ArrowDown") sliders.select(sliders.selected + 1);
    else if (key === "ArrowLeft" || key === "ArrowRight") {
      const step = e.shiftKey ? FINE_STEP : sliders.step;
      sliders.nudge(key === "ArrowLeft" ? -step : step);
    } else if (key === "0") sliders.values = { [FACTORS[sliders.selected].key]: 0 };
    else if (key === "Enter") submit();
    else if (key === "s") skip();
    else if (key === "u") undo();
    else if (key === " ") togglePlay();
    else return;
    e.preventDefault(); // also keeps a focused button or slider from acting on the same key
  };
}

// The three LMA Effort factors and the slider group used on the labelling and transfer pages.

import { h } from "./ui.js";

export const MIN = -3;
export const MAX = 3;

export const FACTORS = [
  {
    key: "flow", name: "Flow",
    about: "Flow: the continuity of the movement.",
    neg: { pole: "bound", name: "Bound", about: "controlled, contained, restrained" },
    pos: { pole: "free", name: "Free", about: "fluid, released" },
  },
  {
    key: "weight", name: "Weight",
    about: "Weight: the relationship of the movement to gravity.",
    neg: { pole: "light", name: "Light", about: "gentle, delicate, fine touch" },
    pos: { pole: "strong", name: "Strong", about: "powerful, forceful, firm touch" },
  },
  {
    key: "time", name: "Time",
    about: "Time: the mover's inner attitude toward the time available, not how long it takes.",
    neg: { pole: "sustained", name: "Sustained", about: "stretching the time, indulging" },
    pos: { pole: "sudden", name: "Sudden", about: "urgent, quick" },
  },
];

const FINE_STEP = 0.1; // the inputs accept 0.1; mouse input snaps to the chosen step
const clamp = (v) => Math.min(MAX, Math.max(MIN, v));
const round1 = (v) => Math.round(v * 10) / 10;

/**
 * Three labelled range sliders Flow / Weight / Time in [-3, 3].
 * @param {HTMLElement} container
 * @param {{idPrefix?: string, step?: number, onChange?: (values) => void, keys?: string[],
 *          keyboard?: boolean}} opts
 *   `keys`: the shortcut keys to show next to each factor (e.g. ["1", "2", "3"]);
 *   `keyboard`: arrow keys on a focused slider move it by the step (Shift: 0.1), Home/End go
 *   to the poles; turn off when the page handles the keys itself.
 */
export class EffortSliders {
  constructor(container, {
    idPrefix = "effort", step = 0.5, onChange = () => {}, keys = null, keyboard = true,
  } = {}) {
    this.step = step;
    this.onChange = onChange;
    this.selected = 0;
    this.inputs = {};
    this.outputs = {};
    this.rows = [];
    this.el = h("fieldset", { class: "effort" }, h("legend", {}, "Effort"));
    FACTORS.forEach((f, i) => {
      const id = `${idPrefix}-${f.key}`;
      const negTip = `${f.neg.name} (−3): ${f.neg.about}`;
      const posTip = `${f.pos.name} (+3): ${f.pos.about}`;
      const input = h("input", {
        type: "range", id, name: f.key, min: MIN, max: MAX, step: FINE_STEP, value: 0,
        title: `${f.about} ${negTip}. ${posTip}.`,
        "aria-label": `${f.name}: ${f.neg.name} (−3) to ${f.pos.name} (+3)`,
        "aria-describedby": `${id}-about`,
        onInput: () => this._snap(f.key),
        onFocus: () => this.select(i),
        onKeydown: keyboard ? (e) => this._key(e, i) : null,
      });
      const output = h("output", { for: id, class: "value" }, "0.0");
      const row = h("div", { class: "effort-row", dataset: { factor: f.key } },
        h("label", { for: id, class: "factor", title: f.about },
          keys ? h("kbd", {}, keys[i]) : null, ` ${f.name}`),
        h("span", { class: "pole neg", title: negTip }, f.neg.name),
        input,
        h("span", { class: "pole pos", title: posTip }, f.pos.name),
        output,
        h("span", { id: `${id}-about`, class: "sr-only" },
          `${f.about} ${negTip}. ${posTip}.`));
      this.inputs[f.key] = input;
      this.outputs[f.key] = output;
      this.rows.push(row);
      this.el.append(row);
    });
    this.select(0);
    container.append(this.el);
  }

  get values() {
    const out = {};
    for (const f of FACTORS) out[f.key] = round1(Number(this.inputs[f.key].value));
    return out;
  }

  set values(v) {
    for (const f of FACTORS) {
      if (v && v[f.key] !== undefined && v[f.key] !== null) this.inputs[f.key].value = String(clamp(v[f.key]));
      this._render(f.key);
    }
  }

  /** The step (0.5 or 0.1) that dragging snaps to and the arrow keys move by. */
  setStep(step) {
    this.step = step;
  }

  _key(e, i) {
    const delta = { ArrowLeft: -1, ArrowDown: -1, ArrowRight: 1, ArrowUp: 1 }[e.key];
    const jump = { Home: MIN - MAX, End: MAX - MIN }[e.key];
    if (!delta && !jump) return;
    e.preventDefault();
    this.select(i);
    this.nudge(delta ? delta * (e.shiftKey ? FINE_STEP : this.step) : jump);
  }

  _snap(key) {
    const input = this.inputs[key];
    input.value = String(clamp(round1(Math.round(Number(input.value) / this.step) * this.step)));
    this._changed(key);
  }

  /** Mark factor `i` (0..2) as the one the arrow keys adjust. */
  select(i) {
    this.selected = (i + FACTORS.length) % FACTORS.length;
    this.rows.forEach((row, k) => row.classList.toggle("selected", k === this.selected));
  }

  /** Move the selected factor by `delta` (clamped to [-3, 3]). */
  nudge(delta) {
    const key = FACTORS[this.selected].key;
    const input = this.inputs[key];
    input.value = String(clamp(round1(Number(input.value) + delta)));
    this._changed(key);
  }

  reset() {
    this.values = { flow: 0, weight: 0, time: 0 };
  }

  _render(key) {
    this.outputs[key].textContent = Number(this.inputs[key].value).toFixed(1);
  }

  _changed(key) {
    this._render(key);
    this.onChange(this.values);
  }
}

// The three LMA Effort factors and the slider group used on the labelling and transfer pages.
// The constants below are the front end's copy of app/style/vocabulary.py (one list for every
// page; tests/test_vocabulary.py checks that the two agree).

import { h } from "./ui.js";

/** The Effort factors in the order of every Effort triple. */
export const FACTOR_KEYS = ["flow", "weight", "time"];
/** Closed interval of an Effort value. */
export const EFFORT_RANGE = [-3, 3];
/** Closed interval of a blend's α (outside [0, 1] extrapolates). */
export const ALPHA_RANGE = [-0.25, 1.25];
/** The regressor kinds the server trains. */
export const MODEL_KINDS = ["linear", "ridge", "krr", "svr"];

export const [MIN, MAX] = EFFORT_RANGE;

export const FACTORS = [
  {
    key: FACTOR_KEYS[0], name: "Flow",
    definition: "how the mover handles the movement's ongoing energy: holding it back or letting it go on",
    neg: { pole: "bound", name: "Bound", about: "controlled, contained, restrained" },
    pos: { pole: "free", name: "Free", about: "released, outpouring, fluid" },
  },
  {
    key: FACTOR_KEYS[1], name: "Weight",
    definition: "the mover's intention in using body weight: a fine touch or a forceful impact",
    neg: { pole: "light", name: "Light", about: "delicate, buoyant, fine touch" },
    pos: { pole: "strong", name: "Strong", about: "forceful, powerful, firm" },
  },
  {
    key: FACTOR_KEYS[2], name: "Time",
    definition: "the mover's inner attitude toward time, not the tempo: lingering or urgent",
    neg: { pole: "sustained", name: "Sustained", about: "lingering, leisurely, indulging in time" },
    pos: { pole: "sudden", name: "Sudden", about: "urgent, quick, staccato" },
  },
];
for (const f of FACTORS) f.about = `${f.name}: ${f.definition}.`;

/** The tick marks under each slider: value and visible label. */
const MARKS = [[MIN, "−3"], [0, "0"], [MAX, "+3"]];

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
 *   to the poles; turn off when the page handles the keys itself;
 *   `legend`, `help`: the group's title and an optional one-line instruction under it.
 * Each factor shows its name, a one-line definition, the slider with −3 / 0 / +3 marks, the
 * current value and both poles with their short LMA description (all visible, and as titles).
 */
export class EffortSliders {
  constructor(container, {
    idPrefix = "effort", step = 0.5, onChange = () => {}, keys = null, keyboard = true,
    legend = "Effort", help = null,
  } = {}) {
    this.step = step;
    this.onChange = onChange;
    this.selected = 0;
    this.inputs = {};
    this.outputs = {};
    this.leans = {};
    this.rows = [];
    this.el = h("fieldset", { class: "effort" }, h("legend", {}, legend),
      help ? h("p", { class: "effort-help" }, help) : null);
    FACTORS.forEach((f, i) => {
      const id = `${idPrefix}-${f.key}`;
      const negTip = `${f.neg.name} (−3): ${f.neg.about}`;
      const posTip = `${f.pos.name} (+3): ${f.pos.about}`;
      const marks = h("datalist", { id: `${id}-marks` },
        MARKS.map(([v, text]) => h("option", { value: v, label: text })));
      const input = h("input", {
        type: "range", id, name: f.key, min: MIN, max: MAX, step: FINE_STEP, value: 0,
        list: `${id}-marks`,
        title: `${f.about} ${negTip}. ${posTip}.`,
        "aria-label": `${f.name}: ${f.neg.name} (−3) to ${f.pos.name} (+3)`,
        "aria-describedby": `${id}-about`,
        onInput: () => this._snap(f.key),
        onFocus: () => this.select(i),
        onKeydown: keyboard ? (e) => this._key(e, i) : null,
      });
      const output = h("output", { for: id, class: "value" }, "0.0");
      const lean = h("span", { class: "lean" }, "neutral");
      const pole = (p, side, tip) => h("span", { class: `pole ${side}`, title: tip },
        h("span", { class: "pole-name" }, p.name),
        h("span", { class: "pole-about" }, p.about));
      const row = h("div", { class: "effort-row", dataset: { factor: f.key } },
        h("label", { for: id, class: "factor", title: f.about },
          keys ? h("kbd", {}, keys[i]) : null, ` ${f.name}`),
        h("span", { class: "reading" }, lean, output),
        h("p", { class: "definition" }, f.definition),
        input, marks,
        h("div", { class: "ticks", "aria-hidden": "true" },
          MARKS.map(([v, text]) => h("span", {
            class: "tick", dataset: { value: v },
            // centred under the thumb's position for that value (the thumb is about 16 px wide)
            style: { left: `calc(8px + (100% - 16px) * ${(v - MIN) / (MAX - MIN)})` } }, text))),
        pole(f.neg, "neg", negTip),
        pole(f.pos, "pos", posTip),
        h("span", { id: `${id}-about`, class: "sr-only" },
          `${f.about} ${negTip}. ${posTip}.`));
      this.inputs[f.key] = input;
      this.outputs[f.key] = output;
      this.leans[f.key] = lean;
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
    const v = Number(this.inputs[key].value);
    this.outputs[key].textContent = v.toFixed(1);
    const f = FACTORS.find((x) => x.key === key);
    this.leans[key].textContent = v === 0 ? "neutral" : `toward ${(v < 0 ? f.neg : f.pos).name}`;
  }

  _changed(key) {
    this._render(key);
    this.onChange(this.values);
  }
}

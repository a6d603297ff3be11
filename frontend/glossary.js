// Plain words for the paper's terms: one sentence each, for someone who has never heard the
// term, shown as a visible help line (not a tooltip) wherever a page uses it.

import { h } from "./ui.js";

export const GLOSSARY = {
  cluster: "a group of fragments that show the same movement (say, all the waves), whatever "
    + "their style; only fragments of one group are blended with each other.",
  medoid: "the one fragment of a group that is most like all the others, so it stands for "
    + "the whole group.",
  seed: "a blend's seeds are the two recorded fragments it mixes; the blend moves partly like "
    + "one and partly like the other.",
  "random seed": "a starting number for the random choices: the same number picks the same "
    + "pairs of seeds and the same α values again, so a run can be repeated.",
  α: "how much of each seed a blend takes: 0 is the first seed, 1 the second, values between "
    + "mix them and values below 0 or above 1 (down to −0.25, up to 1.25) exaggerate one.",
  "content SSD": "how different a piece of the input is from the corpus fragment it was matched "
    + "to, once the two are lined up in time (the summed squared differences of their poses): "
    + "0 means the same movement, larger means less alike, whatever the style.",
  distance: "how far the chosen blend's predicted Effort is from the target, measured across "
    + "Flow, Weight and Time on their −3 to +3 scales (0 means the target is met).",
};

/**
 * A help line for `term` ("medoid: the one fragment ..."), with `data-term` for tests and
 * styling; `text` replaces the glossary's sentence where a page needs its own wording.
 */
export function helpLine(term, { label = term, text } = {}) {
  const sentence = text ?? GLOSSARY[term];
  if (!sentence) throw new Error(`no help text for ${term}`);
  return h("p", { class: "muted help term-help", dataset: { term } }, h("dfn", {}, label), `: ${sentence}`);
}

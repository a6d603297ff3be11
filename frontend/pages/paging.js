// Previous / next paging of an API list (`limit` / `offset`, answer `{items, total}`) with a
// visible "items 1–500 of 1,234".

import { h, replace } from "../ui.js";

const count = (n) => Number(n).toLocaleString("en-US");

/**
 * @param {{id: string, pageSize: number, noun?: string, onPage: (offset: number) => void}} opts
 * `el` holds the range and the buttons; call `show(offset, shown, total)` after each load.
 */
export function pager({ id, pageSize, noun = "items", onPage }) {
  let offset = 0;
  let total = 0;
  const range = h("span", { class: "page-range", id: `${id}-range`, "aria-live": "polite" });
  const prev = h("button", { type: "button", id: `${id}-prev`, "aria-label": `Previous ${pageSize} ${noun}`,
    onClick: () => onPage(Math.max(0, offset - pageSize)) }, "‹ Previous");
  const next = h("button", { type: "button", id: `${id}-next`, "aria-label": `Next ${pageSize} ${noun}`,
    onClick: () => onPage(offset + pageSize) }, "Next ›");
  const el = h("div", { class: "pager row", id }, prev, range, next);
  return {
    el,
    get offset() { return offset; },
    show(at, shown, all) {
      offset = at;
      total = all;
      replace(range, total ? `${noun} ${count(offset + 1)}–${count(offset + shown)} of ${count(total)}`
        : `no ${noun}`);
      prev.disabled = offset <= 0;
      next.disabled = offset + shown >= total;
      el.style.display = total <= pageSize && offset === 0 ? "none" : ""; // .row sets display
      el.dataset.offset = String(offset);
    },
  };
}

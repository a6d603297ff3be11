// The per-snippet report of a transfer: segments for the timeline and a table.

import { fmt, h } from "../ui.js";

const effort = (e) => (e ? `F ${fmt(e.flow, 1)} W ${fmt(e.weight, 1)} T ${fmt(e.time, 1)}` : "—");

/**
 * Timeline segments for the report's snippets. Snippets are in input frames; the timeline shows
 * the longest motion, so frames are scaled by masterFrames / inputFrames.
 */
export function snippetSegments(transfer, inputFrames, masterFrames) {
  const snippets = (transfer.report && transfer.report.snippets) || [];
  const scale = inputFrames > 0 ? masterFrames / inputFrames : 1;
  return snippets.map((s, i) => ({
    start: Math.round(s.input_start * scale),
    end: Math.round(s.input_end * scale),
    label: String(i + 1),
    title: `Snippet ${i + 1}: input frames ${s.input_start}–${s.input_end}, fragment #${s.fragment}, ` +
      `α ${fmt(s.alpha)}; predicted ${effort(s.predicted)}; target ${effort(s.target)}; ` +
      `distance ${fmt(s.distance, 3)}`,
  }));
}

export function reportTable(transfer) {
  const report = transfer.report || {};
  const snippets = report.snippets || [];
  if (!snippets.length) return h("p", { class: "muted" }, "No snippet report yet.");
  return h("table", { class: "snippets" },
    h("caption", {}, `Per-snippet report (${snippets.length} snippets, ${report.output_frames ?? "?"} output frames)`),
    h("thead", {}, h("tr", {}, ["#", "input frames", "fragment", "pair", "α", "predicted", "target", "distance", "content SSD"]
      .map((c) => h("th", { scope: "col" }, c)))),
    h("tbody", {}, snippets.map((s, i) => h("tr", {},
      h("td", {}, i + 1), h("td", {}, `${s.input_start}–${s.input_end}`), h("td", {}, `#${s.fragment}`),
      h("td", {}, Array.isArray(s.pair) ? s.pair.map((p) => `#${p}`).join(" + ") : String(s.pair ?? "—")),
      h("td", {}, fmt(s.alpha)), h("td", {}, effort(s.predicted)), h("td", {}, effort(s.target)),
      h("td", {}, fmt(s.distance, 3)), h("td", {}, fmt(s.content_ssd, 3))))));
}

// The per-snippet report of a transfer: segments for the timeline and a table.

import { rangeChart } from "../charts.js";
import { FACTOR_KEYS } from "../effort.js";
import { helpLine } from "../glossary.js";
import { fmt, h } from "../ui.js";

/** Shown with three decimals as 0.000: the snippet is, to that precision, its matched fragment. */
const ZERO_SSD = 0.0005;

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
    title: `Snippet ${i + 1}: input frames ${s.input_start}–${s.input_end}, matched fragment #${s.fragment}, ` +
      `seeds ${seeds(s)}, α ${fmt(s.alpha)}; predicted ${effort(s.predicted)}; target ${effort(s.target)}; ` +
      `distance ${fmt(s.distance, 3)}` +
      (s.unreachable ? `; target out of reach (${fmt(s.target_distance, 2)} from every blend)` : ""),
  }));
}

function seeds(s) {
  return Array.isArray(s.pair) ? s.pair.map((p) => `#${p}`).join(" + ") : String(s.pair ?? "—");
}

/**
 * The per-snippet table with a plain-words line for each of its terms (matched fragment,
 * seeds, α, distance, content SSD), and, when a snippet's content SSD shows as 0.000, why.
 */
export function reportTable(transfer) {
  const report = transfer.report || {};
  const snippets = report.snippets || [];
  if (!snippets.length) return h("p", { class: "muted" }, "No snippet report yet.");
  const zero = snippets.map((s, i) => ({ s, i }))
    .filter(({ s }) => s.content_ssd !== null && s.content_ssd !== undefined && Math.abs(s.content_ssd) < ZERO_SSD);
  return h("div", { class: "snippet-report" },
    h("table", { class: "snippets" },
      h("caption", {}, `Per-snippet report (${snippets.length} snippets, ${report.output_frames ?? "?"} output frames)`),
      h("thead", {}, h("tr", {}, ["#", "input frames", "matched fragment", "seeds", "α", "predicted", "target", "distance", "content SSD"]
        .map((c) => h("th", { scope: "col" }, c)))),
      h("tbody", {}, snippets.map((s, i) => h("tr", {},
        h("td", {}, i + 1), h("td", {}, `${s.input_start}–${s.input_end}`), h("td", {}, `#${s.fragment}`),
        h("td", {}, seeds(s)),
        h("td", {}, fmt(s.alpha)), h("td", {}, effort(s.predicted)), h("td", {}, effort(s.target)),
        h("td", {}, fmt(s.distance, 3)), h("td", {}, fmt(s.content_ssd, 3)))))),
    helpLine("matched fragment", { label: "Matched fragment", text: "the corpus fragment whose "
      + "movement this piece of the input is most like; the blends for it are made from "
      + "fragments of the same kind of movement." }),
    helpLine("seed", { label: "Seeds" }),
    helpLine("α"),
    helpLine("distance", { label: "Distance" }),
    helpLine("content SSD", { label: "Content SSD" }),
    zero.length ? h("p", { class: "muted help zero-ssd", role: "note" },
      `A content SSD of 0.000 (snippet${zero.length > 1 ? "s" : ""} ${zero.map(({ i }) => `#${i + 1}`).join(", ")}) `
      + "means that piece of the input is, to three decimals, the very fragment it was matched to: "
      + "the input take is itself in the corpus, so its own recording was found.") : null);
}

/**
 * Reach of each snippet: per factor the range its candidate blends are predicted to reach, the
 * requested target (tick) and the chosen blend's predicted Effort (dot); snippets whose target
 * is out of reach are shaded and named in a warning above the chart.
 */
export function reachPanel(transfer) {
  const report = transfer.report || {};
  const snippets = (report.snippets || []).filter((s) => s.reachable_min && s.reachable_max);
  if (!snippets.length) return null;
  const out = (report.snippets || []).map((s, i) => ({ s, i })).filter(({ s }) => s.unreachable);
  const goal = (s) => s.requested_target || s.target;
  const warning = out.length
    ? h("p", { class: "warn reach-warning", role: "status" },
      `Target out of reach in ${out.length} of ${report.snippets.length} snippets ` +
      `(${out.map(({ s, i }) => `#${i + 1}, ${fmt(s.target_distance, 2)} away`).join("; ")}): ` +
      "no blend of the corpus fragments most like them is predicted that close, so they get the nearest reachable style" +
      (report.clip_to_reach ? " of the target clamped to their range." : "."))
    : h("p", { class: "muted reach-warning" }, "The target is within reach of every snippet's blends.");
  const chart = rangeChart({
    title: "Reachable Effort per snippet (bar), target (tick) and chosen blend (dot)",
    factors: FACTOR_KEYS.map((f) => f[0].toUpperCase() + f.slice(1)),
    rows: report.snippets.map((s, i) => ({
      label: `#${i + 1}`,
      out: Boolean(s.unreachable),
      note: s.unreachable ? `out of reach (${fmt(s.target_distance, 2)})` : `${fmt(s.target_distance, 2)} away`,
      cells: FACTOR_KEYS.map((f) => ({
        min: s.reachable_min ? s.reachable_min[f] : -3,
        max: s.reachable_max ? s.reachable_max[f] : 3,
        target: goal(s)[f],
        value: s.predicted ? s.predicted[f] : undefined,
      })),
    })),
  });
  return h("div", { class: "reach-panel", id: "transfer-reach" }, h("h3", {}, "Reach of the database"), warning, chart);
}

// Small SVG charts drawn from the API's JSON: grouped bars with error bars (Table 1) and
// line curves (Figure 1: predicted Flow / Weight / Time against α, with optional shaded
// uncertainty bands).

import { EFFORT_RANGE } from "./effort.js";

const NS = "http://www.w3.org/2000/svg";
const PALETTE = ["#3b7dd8", "#e07b39", "#2fbf71", "#9b59b6", "#c0392b", "#7f8c8d"];

function svg(tag, attrs = {}, text) {
  const el = document.createElementNS(NS, tag);
  for (const [k, v] of Object.entries(attrs)) el.setAttribute(k, String(v));
  if (text !== undefined) el.textContent = text;
  return el;
}

function niceMax(v) {
  if (!(v > 0)) return 1;
  const p = 10 ** Math.floor(Math.log10(v));
  for (const m of [1, 2, 2.5, 5, 10]) if (m * p >= v) return m * p;
  return 10 * p;
}

const LEGEND_CHAR_PX = 7; // generous average glyph width at font-size 12
const LEGEND_ROW_PX = 18;

// Legend entries laid out left to right, each as wide as its name, wrapping before maxX.
function legendLayout(names, x0, maxX) {
  let x = x0, row = 0;
  const items = names.map((name) => {
    const width = 16 + name.length * LEGEND_CHAR_PX + 14;
    if (x > x0 && x + width > maxX) { x = x0; row += 1; }
    const item = { name, x, row };
    x += width;
    return item;
  });
  return { items, rows: row + 1 };
}

function legend(root, layout, y) {
  layout.items.forEach(({ name, x, row }, i) => {
    const top = y + row * LEGEND_ROW_PX;
    root.append(svg("rect", { x, y: top, width: 12, height: 12, fill: PALETTE[i % PALETTE.length] }));
    root.append(svg("text", { x: x + 16, y: top + 11, "font-size": 12 }, name));
  });
}

/**
 * Grouped bar chart.
 * @param {{groups: string[], series: string[], value: (g, s) => number|null, error?: (g, s) => number|null,
 *          title: string, yLabel?: string}} spec
 * @returns {SVGSVGElement}
 */
export function barChart({ groups, series, value, error = () => null, title, yLabel = "" }) {
  const W = 640, L = 56, R = 12, B = 44;
  const keys = legendLayout(series, L, W - R);
  const T = 18 + keys.rows * LEGEND_ROW_PX, H = 264 + T;
  const root = svg("svg", { viewBox: `0 0 ${W} ${H}`, role: "img", "aria-label": title, class: "chart" });
  root.append(svg("title", {}, title));
  let top = 0;
  for (const g of groups) for (const s of series) top = Math.max(top, (value(g, s) || 0) + (error(g, s) || 0));
  const ymax = niceMax(top);
  const y = (v) => T + (H - T - B) * (1 - v / ymax);
  for (let k = 0; k <= 4; k++) {
    const v = (ymax * k) / 4;
    root.append(svg("line", { x1: L, x2: W - R, y1: y(v), y2: y(v), stroke: "#e1e4ea" }));
    root.append(svg("text", { x: L - 6, y: y(v) + 4, "text-anchor": "end", "font-size": 11 }, v.toPrecision(2)));
  }
  if (yLabel) {
    root.append(svg("text", { x: 14, y: (T + H - B) / 2, transform: `rotate(-90 14 ${(T + H - B) / 2})`,
      "text-anchor": "middle", "font-size": 12 }, yLabel));
  }
  const gw = (W - L - R) / groups.length;
  const bw = (gw * 0.8) / series.length;
  groups.forEach((g, gi) => {
    const x0 = L + gi * gw + gw * 0.1;
    root.append(svg("text", { x: L + gi * gw + gw / 2, y: H - B + 18, "text-anchor": "middle", "font-size": 12 }, g));
    series.forEach((s, si) => {
      const v = value(g, s);
      if (v === null || v === undefined || Number.isNaN(v)) return;
      const x = x0 + si * bw;
      const rect = svg("rect", { x, y: y(v), width: bw - 2, height: y(0) - y(v),
        fill: PALETTE[si % PALETTE.length], class: "bar", "data-group": g, "data-series": s });
      rect.append(svg("title", {}, `${s}, ${g}: ${v.toFixed(3)}`));
      root.append(rect);
      const e = error(g, s);
      if (e) {
        const cx = x + (bw - 2) / 2;
        root.append(svg("line", { x1: cx, x2: cx, y1: y(v + e), y2: y(Math.max(v - e, 0)), stroke: "#333" }));
      }
    });
  });
  legend(root, keys, 10);
  return root;
}

/**
 * Line chart of several series over a shared x. A series with `band` also gets a shaded area
 * between band.lower and band.upper (drawn under every line, in the series' colour).
 * @param {{x: number[], series: {name: string, values: number[],
 *          band?: {lower: number[], upper: number[]}}[], title: string,
 *          xLabel?: string, yRange?: [number, number]}} spec
 */
export function lineChart({ x, series, title, xLabel = "", yRange = EFFORT_RANGE }) {
  const W = 640, L = 48, R = 12, B = 44;
  const keys = legendLayout(series.map((s) => s.name), L, W - R);
  const T = 18 + keys.rows * LEGEND_ROW_PX, H = 264 + T;
  const root = svg("svg", { viewBox: `0 0 ${W} ${H}`, role: "img", "aria-label": title, class: "chart" });
  root.append(svg("title", {}, title));
  const [xmin, xmax] = [Math.min(...x), Math.max(...x)];
  const [ymin, ymax] = yRange;
  const px = (v) => L + ((W - L - R) * (v - xmin)) / Math.max(xmax - xmin, 1e-9);
  const py = (v) => T + ((H - T - B) * (ymax - v)) / (ymax - ymin);
  for (let k = 0; k <= 6; k++) {
    const v = ymin + ((ymax - ymin) * k) / 6;
    root.append(svg("line", { x1: L, x2: W - R, y1: py(v), y2: py(v), stroke: v === 0 ? "#aab" : "#e1e4ea" }));
    root.append(svg("text", { x: L - 6, y: py(v) + 4, "text-anchor": "end", "font-size": 11 }, v.toFixed(1)));
  }
  const ticks = 6;
  for (let k = 0; k <= ticks; k++) {
    const v = xmin + ((xmax - xmin) * k) / ticks;
    root.append(svg("text", { x: px(v), y: H - B + 16, "text-anchor": "middle", "font-size": 11 }, v.toFixed(2)));
  }
  for (const edge of [0, 1]) {
    if (edge >= xmin && edge <= xmax) {
      root.append(svg("line", { x1: px(edge), x2: px(edge), y1: T, y2: H - B, stroke: "#ccd", "stroke-dasharray": "4 3" }));
    }
  }
  if (xLabel) root.append(svg("text", { x: (L + W - R) / 2, y: H - 6, "text-anchor": "middle", "font-size": 12 }, xLabel));
  const clip = (v) => py(Math.max(ymin, Math.min(ymax, v))).toFixed(1);
  series.forEach((s, i) => {
    if (!s.band) return;
    const upper = s.band.upper.map((v, k) => `${px(x[k]).toFixed(1)},${clip(v)}`);
    const lower = s.band.lower.map((v, k) => `${px(x[k]).toFixed(1)},${clip(v)}`).reverse();
    const area = svg("polygon", { points: upper.concat(lower).join(" "), fill: PALETTE[i % PALETTE.length],
      "fill-opacity": 0.16, stroke: "none", class: "band", "data-series": s.name });
    area.append(svg("title", {}, `${s.name}: uncertainty band`));
    root.append(area);
  });
  series.forEach((s, i) => {
    const pts = s.values.map((v, k) => `${px(x[k]).toFixed(1)},${clip(v)}`);
    const line = svg("polyline", { points: pts.join(" "), fill: "none", stroke: PALETTE[i % PALETTE.length],
      "stroke-width": 2, class: "curve", "data-series": s.name });
    line.append(svg("title", {}, s.name));
    root.append(line);
  });
  legend(root, keys, 10);
  return root;
}

/**
 * Range chart: one row per item, one column per factor; each cell draws a range bar on a shared
 * axis with a target tick and a value dot. Rows flagged `out` are shaded and labelled.
 * @param {{rows: {label: string, out: boolean, note?: string,
 *          cells: {min: number, max: number, target: number, value?: number}[]}[],
 *          factors: string[], title: string, range?: [number, number]}} spec
 */
export function rangeChart({ rows, factors, title, range = EFFORT_RANGE }) {
  const W = 640, L = 40, R = 96, T = 28, ROW = 22, gap = 12;
  const H = T + rows.length * ROW + 20;
  const root = svg("svg", { viewBox: `0 0 ${W} ${H}`, role: "img", "aria-label": title, class: "chart range-chart" });
  root.append(svg("title", {}, title));
  const cw = (W - L - R - gap * (factors.length - 1)) / factors.length;
  const [lo, hi] = range;
  const px = (c, v) => L + c * (cw + gap) + (cw * (Math.max(lo, Math.min(hi, v)) - lo)) / (hi - lo);
  factors.forEach((f, c) => {
    root.append(svg("text", { x: L + c * (cw + gap) + cw / 2, y: 14, "text-anchor": "middle", "font-size": 12 }, f));
    for (const v of [lo, 0, hi]) {
      root.append(svg("line", { x1: px(c, v), x2: px(c, v), y1: T - 6, y2: H - 16, stroke: v === 0 ? "#aab" : "#e1e4ea" }));
      root.append(svg("text", { x: px(c, v), y: H - 4, "text-anchor": "middle", "font-size": 10 }, String(v)));
    }
  });
  rows.forEach((r, i) => {
    const y = T + i * ROW;
    const g = svg("g", { class: r.out ? "range-row out" : "range-row", "data-row": i });
    if (r.out) g.append(svg("rect", { x: 0, y: y - 2, width: W, height: ROW - 2, fill: "#fdecea" }));
    g.append(svg("text", { x: L - 6, y: y + 13, "text-anchor": "end", "font-size": 11 }, r.label));
    r.cells.forEach((cell, c) => {
      const x0 = px(c, cell.min), x1 = px(c, cell.max);
      const bar = svg("rect", { x: x0, y: y + 4, width: Math.max(x1 - x0, 2), height: ROW - 12,
        fill: PALETTE[c % PALETTE.length], opacity: 0.45, class: "reach-bar" });
      bar.append(svg("title", {}, `${factors[c]}: reachable ${cell.min.toFixed(2)} to ${cell.max.toFixed(2)}, ` +
        `target ${cell.target.toFixed(2)}`));
      g.append(bar);
      g.append(svg("line", { x1: px(c, cell.target), x2: px(c, cell.target), y1: y, y2: y + ROW - 4,
        stroke: "#222", "stroke-width": 2, class: "target-mark" }));
      if (cell.value !== undefined && cell.value !== null) {
        g.append(svg("circle", { cx: px(c, cell.value), cy: y + ROW / 2 - 2, r: 3, fill: "#222", class: "value-dot" }));
      }
    });
    if (r.note) {
      g.append(svg("text", { x: W - R + 6, y: y + 13, "font-size": 11, fill: r.out ? "#b03a2e" : "#5d6675" }, r.note));
    }
    root.append(g);
  });
  return root;
}

// Compare view (admin): source A | blend | source B playing in sync (the blend's two "seed"
// fragments), the blend's α and quality, and choosing reference clips (anchors) for the
// labelling page.

import { get, put } from "../api.js";
import { FACTORS } from "../effort.js";
import { errorArea, fmt, guarded, h, replace } from "../ui.js";
import { Player, SkeletonView } from "../viewer.js";

export const title = "Compare";

const QUALITY_KEYS = ["foot_skating", "contact_fraction", "jitter", "max_joint_speed", "speed_outlier_fraction"];

/** The blend's quality measures worth a glance, and why it was flagged. */
function qualityText(quality) {
  const parts = QUALITY_KEYS.filter((k) => typeof quality[k] === "number")
    .map((k) => `${k.replace(/_/g, " ")} ${fmt(quality[k], 3)}`);
  const reasons = quality.flag_reasons || [];
  if (reasons.length) parts.push(`flagged: ${reasons.join("; ")}`);
  return parts.length ? `Quality: ${parts.join(", ")}` : "";
}

/** Where α puts the blend between its sources A (0) and B (1), in words. */
function alphaWords(alpha) {
  if (alpha < 0) return "beyond A, away from B";
  if (alpha > 1) return "beyond B, away from A";
  if (Math.abs(alpha - 0.5) < 0.05) return "halfway";
  return alpha < 0.5 ? "closer to A" : "closer to B";
}

export async function mount(root, ctx) {
  const errors = errorArea();
  const stage = h("div", { class: "stage triple" });
  const controls = h("div", { class: "controls" });
  const info = h("div", { class: "blend-info", "aria-live": "polite" });
  const tableBox = h("div", { class: "table-box" });
  const flaggedOnly = h("input", { type: "checkbox", id: "compare-flagged", onChange: () => loadList() });
  const views = [
    new SkeletonView(stage, { title: "Source A", empty: "Source A of the chosen blend." }),
    new SkeletonView(stage, { title: "Blend", empty: "Choose a blend in the list below to play it here." }),
    new SkeletonView(stage, { title: "Source B", empty: "Source B of the chosen blend." }),
  ];
  const player = new Player(controls, { label: "Comparison", loop: true });
  views.forEach((v) => player.add(v));
  let currentBlend = null;

  const anchorClip = h("select", { id: "anchor-clip" },
    h("option", { value: "blend" }, "the blend"), h("option", { value: "a" }, "source A"),
    h("option", { value: "b" }, "source B"));
  const anchorPole = h("select", { id: "anchor-pole" },
    FACTORS.flatMap((f) => [f.neg, f.pos].map((p) =>
      h("option", { value: `${f.key}:${p.pole}` }, `${f.name}: ${p.name}`))));
  const anchorMsg = h("span", { class: "muted", role: "status" });
  const anchorForm = h("form", { class: "row", "aria-label": "Choose a reference clip" },
    h("label", { for: "anchor-clip" }, "Use "), anchorClip,
    h("label", { for: "anchor-pole" }, " as the reference for "), anchorPole,
    h("button", { type: "submit" }, "Set anchor"), anchorMsg);
  anchorForm.addEventListener("submit", async (e) => {
    e.preventDefault();
    if (!currentBlend) return;
    const [factor, pole] = anchorPole.value.split(":");
    const which = anchorClip.value;
    const item = which === "blend" ? { item_type: "blend", item_id: currentBlend.id }
      : { item_type: "fragment", item_id: which === "a" ? currentBlend.fragment_i : currentBlend.fragment_j };
    const saved = await guarded(errors, () => put("/anchors", { factor, pole, ...item }));
    if (saved) anchorMsg.textContent = `Anchor set: ${factor} ${pole} → ${item.item_type} #${item.item_id}.`;
  });

  async function open(blend) {
    currentBlend = blend;
    replace(info, h("p", {}, `Blend #${blend.id} of fragments #${blend.fragment_i} (A) and #${blend.fragment_j} (B): `,
      `α = ${fmt(blend.alpha)} (${alphaWords(blend.alpha)}), ${blend.n_frames} frames, method ${blend.method}`,
      blend.flagged ? " — flagged for a quality check" : ""),
      blend.quality ? h("p", { class: "muted" }, qualityText(blend.quality)) : null);
    const motions = await guarded(errors, () => Promise.all([
      get(`/fragments/${blend.fragment_i}/motion`),
      get(`/blends/${blend.id}/motion`),
      get(`/fragments/${blend.fragment_j}/motion`),
    ]));
    if (!motions) return;
    motions.forEach((m, i) => views[i].setMotion(m));
    player.reset();
    root.querySelector(".compare-page").dataset.blend = String(blend.id);
  }

  async function loadList() {
    const list = await guarded(errors, () => get("/blends", { limit: 200, flagged: flaggedOnly.checked ? true : undefined }));
    if (!list) return;
    if (!list.items.length) {
      replace(tableBox, h("p", { class: "muted empty-state" }, flaggedOnly.checked
        ? "No flagged blends: untick \"flagged only\" to see them all."
        : ["No blends yet: generate some on the ", h("a", { href: "#/corpus" }, "Corpus page"),
          " (after running matching there)."]));
      return;
    }
    replace(tableBox, h("table", {},
      h("caption", {}, `Blends (${list.total})`),
      h("thead", {}, h("tr", {}, ["id", "source A", "source B", "α", "frames", "flagged", ""].map((c) => h("th", { scope: "col" }, c)))),
      h("tbody", {}, list.items.map((b) => h("tr", {},
        h("td", {}, b.id), h("td", {}, b.fragment_i), h("td", {}, b.fragment_j), h("td", {}, fmt(b.alpha)),
        h("td", {}, b.n_frames), h("td", {}, b.flagged ? "yes" : ""),
        h("td", {}, h("button", { type: "button", "aria-label": `Compare blend ${b.id}`, onClick: () => open(b) }, "Compare")))))));
    if (!currentBlend) open(list.items[0]);
  }

  root.append(h("div", { class: "compare-page" },
    h("h1", {}, "Compare: source A | blend | source B"),
    h("p", { class: "muted help" }, "A blend mixes two fragments of the same kind of movement (its sources, "
      + "the paper's seeds) by α: 0 is A, 1 is B, values between mix them and values outside 0–1 "
      + "exaggerate one of them (blends use −0.25 to 1.25). A reference clip (anchor) is shown to the "
      + "experts as an example of a pole, to keep their scale steady."),
    stage, controls, info, anchorForm, errors.el,
    h("div", { class: "row" }, flaggedOnly, h("label", { for: "compare-flagged" }, " flagged only")),
    tableBox));
  await loadList();

  return () => {
    player.dispose();
    views.forEach((v) => v.dispose());
  };
}

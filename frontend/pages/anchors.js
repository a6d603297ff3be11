// Reference clips ("anchors") the admin chose for each pole of each factor, shown on the
// labelling page when the project allows it, so experts keep one scale over weeks of labelling.

import { get } from "../api.js";
import { FACTORS } from "../effort.js";
import { errorArea, guarded, h, replace } from "../ui.js";
import { Player, SkeletonView } from "../viewer.js";

/** Fill `slot` with the anchor buttons and a small reference viewer; returns {dispose}. */
export function anchorsPanel(slot) {
  const errors = errorArea();
  const list = h("div", { class: "anchor-buttons" }, h("span", { class: "muted" }, "Loading reference clips…"));
  const stage = h("div", { class: "stage reference", hidden: true });
  const controls = h("div", { class: "controls", hidden: true });
  const caption = h("p", { class: "muted", "aria-live": "polite" });
  let view = null;
  let player = null;

  slot.append(h("h2", {}, "Reference clips"), list, caption, stage, controls, errors.el);

  async function play(anchor, label) {
    const motion = await guarded(errors, () => get(anchor.motion_url));
    if (!motion) return;
    if (!view) {
      stage.hidden = false;
      controls.hidden = false;
      view = new SkeletonView(stage, { title: "Reference" });
      player = new Player(controls, { label: "Reference", loop: true });
      player.add(view);
    }
    caption.textContent = `Reference for ${label}`;
    view.setMotion(motion);
    player.reset();
  }

  guarded(errors, async () => {
    const { items = [] } = await get("/anchors");
    if (!items.length) {
      // nothing an expert can act on: the section appears once an admin chooses clips
      replace(list);
      slot.hidden = true;
      return;
    }
    const buttons = [];
    for (const f of FACTORS) {
      for (const pole of [f.neg, f.pos]) {
        const anchor = items.find((a) => a.factor === f.key && a.pole === pole.pole);
        if (!anchor) continue;
        const label = `${f.name}: ${pole.name}`;
        buttons.push(h("button", { type: "button", title: `${pole.name}: ${pole.about}`,
          "aria-label": `Play the reference clip for ${label}`, onClick: () => play(anchor, label) }, label));
      }
    }
    replace(list, buttons);
  });

  return {
    dispose() {
      if (player) player.dispose();
      if (view) view.dispose();
    },
  };
}

// Log in with a one-time login code: follow the link "/#login=CODE" an administrator made,
// or paste the code (or the whole link) here. Each code works once and for a few minutes.

import { errorArea, guarded, h } from "../ui.js";

export const title = "Log in";

export function mount(root, ctx) {
  const errors = errorArea();
  if (ctx.loginError) errors.show(ctx.loginError);
  const code = h("input", {
    id: "login-code", type: "password", name: "code", required: true, autocomplete: "off",
    "aria-describedby": "login-help", size: 48,
  });
  const form = h("form", { class: "card narrow", "aria-labelledby": "login-title" },
    h("h1", { id: "login-title" }, "Log in"),
    h("p", { id: "login-help", class: "muted" },
      "Open the one-time login link your administrator gave you, or paste it (or its code) "
      + "here. A link works once and only for a few minutes; ask for a new one if it has expired."),
    h("label", { for: "login-code" }, "Login link or code"),
    code,
    h("div", { class: "actions" }, h("button", { type: "submit", class: "primary" }, "Log in")),
    errors.el);
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    const user = await guarded(errors, () => ctx.login(code.value));
    if (user) ctx.navigate(ctx.home());
  });
  root.append(form);
  code.focus();
}

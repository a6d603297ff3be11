// Log in by pasting an API token (or follow a one-time link "/#login=TOKEN").

import { errorArea, guarded, h } from "../ui.js";

export const title = "Log in";

export function mount(root, ctx) {
  const errors = errorArea();
  if (ctx.loginError) errors.show(ctx.loginError);
  const token = h("input", {
    id: "login-token", type: "password", name: "token", required: true, autocomplete: "off",
    "aria-describedby": "login-help", size: 48,
  });
  const form = h("form", { class: "card narrow", "aria-labelledby": "login-title" },
    h("h1", { id: "login-title" }, "Log in"),
    h("p", { id: "login-help", class: "muted" },
      "Paste the API token your administrator gave you, or open the one-time login link."),
    h("label", { for: "login-token" }, "API token"),
    token,
    h("div", { class: "actions" }, h("button", { type: "submit", class: "primary" }, "Log in")),
    errors.el);
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    const user = await guarded(errors, () => ctx.login(token.value));
    if (user) ctx.navigate(ctx.home());
  });
  root.append(form);
  token.focus();
}

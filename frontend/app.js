// The shell: who is logged in, which pages their role may see, and hash routing between them.
// Routes: #/login #/label #/compare #/corpus #/models #/transfer (#/transfer/ID: that transfer)
// #/jobs; a one-time login link "/#login=CODE" exchanges that code for a session (cookie) and
// removes it from the address bar.

import { ApiError, describe, get, post } from "./api.js";
import { h } from "./ui.js";

export const ROUTES = {
  label: { title: "Label", roles: ["expert", "admin"], load: () => import("./pages/label.js") },
  compare: { title: "Compare", roles: ["admin"], load: () => import("./pages/compare.js") },
  corpus: { title: "Corpus", roles: ["admin"], load: () => import("./pages/corpus.js") },
  models: { title: "Models", roles: ["client", "admin"], load: () => import("./pages/models.js") },
  transfer: { title: "Transfer", roles: ["client", "admin"], load: () => import("./pages/transfer.js") },
  jobs: { title: "Jobs", roles: ["admin"], load: () => import("./pages/jobs.js") },
};

const HOME = { expert: "label", client: "transfer", admin: "corpus" };

const state = { user: null, project: null, unmount: null, seq: 0, loginError: null };
const main = document.getElementById("main");
const nav = document.getElementById("nav");
const who = document.getElementById("who");
const logoutButton = document.getElementById("logout");
const appError = document.getElementById("app-error");

export function allowedRoutes(role) {
  return Object.keys(ROUTES).filter((name) => ROUTES[name].roles.includes(role));
}

function showAppError(err) {
  appError.textContent = err ? describe(err) : "";
  appError.hidden = !err;
}

function renderNav(current) {
  nav.replaceChildren();
  who.textContent = state.user ? `${state.user.name} (${state.user.role})` : "";
  logoutButton.hidden = !state.user;
  if (!state.user) return;
  for (const name of allowedRoutes(state.user.role)) {
    const link = h("a", { href: `#/${name}`, "data-route": name }, ROUTES[name].title);
    if (name === current) link.setAttribute("aria-current", "page");
    nav.append(link);
  }
}

async function loadUser() {
  try {
    state.user = (await get("/auth/session")).user;
  } catch (err) {
    if (!(err instanceof ApiError) || err.status !== 401) showAppError(err);
    state.user = null;
  }
  if (state.user) {
    try {
      state.project = await get("/project");
    } catch (err) {
      state.project = null;
      showAppError(err);
    }
  }
  return state.user;
}

// A one-time login code, or a whole login link pasted as it is.
export function loginCode(text) {
  const value = text.trim();
  const at = value.indexOf("#login=");
  return at >= 0 ? decodeURIComponent(value.slice(at + "#login=".length)) : value;
}

export async function login(codeOrLink) {
  state.user = await post("/auth/login", { code: loginCode(codeOrLink) });
  await loadUser();
  return state.user;
}

function navigate(name) {
  const target = `#/${name}`;
  if (location.hash === target) route();
  else location.hash = target;
}

async function route() {
  const seq = ++state.seq;
  const hash = location.hash.replace(/^#\/?/, "");
  if (hash.startsWith("login=")) {
    const code = decodeURIComponent(hash.slice("login=".length));
    history.replaceState(null, "", location.pathname + location.search);
    try {
      await login(code);
      state.loginError = null;
    } catch (err) {
      state.loginError = `The login link did not work: ${describe(err)}`;
    }
    navigate(state.user ? HOME[state.user.role] || "login" : "login");
    return;
  }
  let name = hash.split(/[/?]/)[0] || "";
  if (!state.user && name !== "login") name = "login";
  if (state.user && (name === "login" || !ROUTES[name])) name = HOME[state.user.role];
  if (state.user && !ROUTES[name].roles.includes(state.user.role)) {
    showAppError(`The ${ROUTES[name].title} page is not available to the ${state.user.role} role.`);
    name = HOME[state.user.role];
    history.replaceState(null, "", `#/${name}`);
  }
  if (state.unmount) {
    state.unmount();
    state.unmount = null;
  }
  renderNav(name);
  main.replaceChildren();
  const page = name === "login" ? await import("./pages/login.js") : await ROUTES[name].load();
  if (seq !== state.seq) return; // a newer navigation started meanwhile
  document.title = `${page.title || name} · motionstyle`;
  main.dataset.page = name;
  const ctx = {
    user: state.user, project: state.project, navigate, login,
    home: () => HOME[state.user.role], loginError: state.loginError,
  };
  state.loginError = null;
  // Each page gets its own container: a page still loading when the user moves on keeps
  // writing into its detached container, never into the next page.
  const root = h("div", { class: "page-root" });
  main.replaceChildren(root);
  try {
    const unmount = (await page.mount(root, ctx)) || null;
    if (seq === state.seq) state.unmount = unmount;
    else if (unmount) unmount(); // navigated away while it was loading
  } catch (err) {
    root.append(h("div", { class: "error", role: "alert" }, describe(err)));
  }
}

logoutButton.addEventListener("click", async () => {
  try {
    await post("/auth/logout");
  } catch (err) {
    showAppError(err);
  }
  state.user = null;
  state.project = null;
  navigate("login");
});

window.addEventListener("motionstyle:unauthorized", () => {
  if (!state.user) return;
  state.user = null;
  state.project = null;
  state.loginError = "Your session has ended; log in again.";
  navigate("login");
});

window.addEventListener("hashchange", () => {
  showAppError(null);
  route();
});

// A login link logs in first; otherwise ask who is logged in (401 simply means nobody).
if (/^#\/?login=/.test(location.hash)) route();
else loadUser().then(route);

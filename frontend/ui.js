// Small DOM helpers shared by the pages: element builder, error/notice areas, job progress.

import { describe, FINISHED, pollJob } from "./api.js";

/**
 * Build an element. `attrs` keys: class, text, html-free attributes, `on<Event>` handlers,
 * `dataset` (object), `style` (object). Children may be strings, nodes, arrays or null.
 */
export function h(tag, attrs = {}, ...children) {
  const el = document.createElement(tag);
  for (const [key, value] of Object.entries(attrs || {})) {
    if (value === undefined || value === null || value === false) continue;
    if (key === "class") el.className = value;
    else if (key === "text") el.textContent = value;
    else if (key === "dataset") Object.assign(el.dataset, value);
    else if (key === "style") Object.assign(el.style, value);
    else if (key.startsWith("on") && typeof value === "function") {
      el.addEventListener(key.slice(2).toLowerCase(), value);
    } else if (value === true) el.setAttribute(key, "");
    else el.setAttribute(key, String(value));
  }
  append(el, children);
  return el;
}

function append(el, children) {
  for (const child of children) {
    if (child === null || child === undefined || child === false) continue;
    if (Array.isArray(child)) append(el, child);
    else el.append(child instanceof Node ? child : document.createTextNode(String(child)));
  }
}

/** An area that shows one error (role=alert) or nothing. */
export function errorArea() {
  const el = h("div", { class: "error", role: "alert", hidden: true });
  return {
    el,
    show(err) {
      el.textContent = typeof err === "string" ? err : describe(err);
      el.hidden = false;
    },
    clear() {
      el.textContent = "";
      el.hidden = true;
    },
  };
}

/** Run an async action, showing its error in `area`; returns the result or undefined. */
export async function guarded(area, action) {
  area.clear();
  try {
    return await action();
  } catch (err) {
    if (err && err.name === "AbortError") return undefined;
    area.show(err);
    return undefined;
  }
}

/**
 * A progress bar that follows a job until it finishes, headed "<label> #<job id>" or, given
 * `name`, by that name.
 * @returns {{el: HTMLElement, done: Promise<object>}} `done` resolves with the final JobRead
 *   and rejects with an Error whose message is the job's error when it did not succeed.
 */
export function jobProgress(job, { label = "Job", name, signal } = {}) {
  // `name` ("Transfer #3") is what the user knows the work by; the job's own id then stays
  // secondary (the element's title and data-job-id)
  const called = (j) => name || `${label} #${j.id}`;
  const bar = h("progress", { max: 1, value: 0, "aria-label": `${name || label} progress` });
  const text = h("span", { class: "job-text", "aria-live": "polite" });
  const el = h("div", { class: "job-progress", dataset: { jobId: job.id },
    title: name ? `background job ${job.id}` : null }, bar, text);
  const update = (j) => {
    bar.value = j.status === "succeeded" ? 1 : Number(j.progress) || 0;
    const pct = Math.round(bar.value * 100);
    el.dataset.status = j.status;
    text.textContent = `${called(j)}: ${j.status} ${pct}%${j.message ? " — " + j.message : ""}`;
  };
  update(job);
  let shown = false; // stop polling once the bar was on the page and has left it
  const stop = () => {
    if (el.isConnected) shown = true;
    return shown && !el.isConnected;
  };
  const done = (FINISHED.has(job.status) ? Promise.resolve(job) : pollJob(job.id, update, { signal, stop }))
    .then((final) => {
      update(final);
      if (final.status !== "succeeded") {
        const why = final.error ? `${final.error_type || "error"}: ${final.error}` : final.status;
        text.textContent = `${called(final)} ${final.status}: ${why}`;
        el.classList.add("failed");
        throw new Error(`${called(final)} ${final.status}: ${why}`);
      }
      return final;
    });
  return { el, done };
}

/** Format a number for display, or an em dash for null. */
export function fmt(value, digits = 2) {
  if (value === null || value === undefined || Number.isNaN(value)) return "—";
  return Number(value).toFixed(digits);
}

/** Replace all children of `el`. */
export function replace(el, ...children) {
  el.replaceChildren();
  append(el, children);
}

/** An ISO time as a short local date and time ("" for null). */
export function shortTime(iso) {
  if (!iso) return "";
  const d = new Date(iso);
  return Number.isNaN(d.getTime()) ? String(iso) : d.toLocaleString([], { dateStyle: "short", timeStyle: "medium" });
}

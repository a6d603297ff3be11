// Jobs (admin): the job queue with progress, errors and cancel, plus the workers; refreshes
// every two seconds while the page is open.

import { get, post } from "../api.js";
import { errorArea, guarded, h, replace, shortTime } from "../ui.js";

export const title = "Jobs";

const REFRESH_MS = 2000;
const STATUSES = ["", "queued", "running", "succeeded", "failed", "cancelled"];

export async function mount(root) {
  const errors = errorArea();
  const jobsBox = h("div", { class: "table-box", "aria-live": "polite" });
  const workersBox = h("div", { class: "table-box" });
  const statusSelect = h("select", { id: "jobs-status", onChange: () => refresh() },
    STATUSES.map((s) => h("option", { value: s }, s || "any")));
  let timer = 0;
  let stopped = false;

  async function cancel(job) {
    if (await guarded(errors, () => post(`/jobs/${job.id}/cancel`))) refresh();
  }

  function jobsTable(list) {
    if (!list.items.length) return h("p", { class: "muted" }, "No jobs.");
    return h("table", {},
      h("caption", {}, `Jobs (${list.total})`),
      h("thead", {}, h("tr", {}, ["id", "kind", "status", "progress", "attempts", "message / error", "created", ""]
        .map((c) => h("th", { scope: "col" }, c)))),
      h("tbody", {}, list.items.map((j) => h("tr", { dataset: { status: j.status } },
        h("td", {}, j.id), h("td", {}, j.kind), h("td", {}, j.status),
        h("td", {}, h("progress", { max: 1, value: j.status === "succeeded" ? 1 : j.progress || 0,
          "aria-label": `Job ${j.id} progress` })),
        h("td", {}, `${j.attempts} / ${j.max_attempts}`),
        h("td", { class: j.error ? "error-text" : "" }, j.error ? `${j.error_type}: ${j.error}` : j.message || ""),
        h("td", {}, shortTime(j.created_at)),
        h("td", {}, ["queued", "running"].includes(j.status)
          ? h("button", { type: "button", "aria-label": `Cancel job ${j.id}`, onClick: () => cancel(j) }, "Cancel") : null)))));
  }

  function workersTable(list) {
    if (!list.items.length) return h("p", { class: "muted" }, "No workers have reported.");
    return h("table", {},
      h("caption", {}, `Workers (${list.total})`),
      h("thead", {}, h("tr", {}, ["worker", "host", "pid", "state", "job", "last seen", "alive"].map((c) => h("th", { scope: "col" }, c)))),
      h("tbody", {}, list.items.map((w) => h("tr", {},
        h("td", {}, w.worker_id), h("td", {}, w.hostname), h("td", {}, w.pid), h("td", {}, w.state),
        h("td", {}, w.current_job_id ?? ""), h("td", {}, shortTime(w.last_seen_at)), h("td", {}, w.alive ? "yes" : "no")))));
  }

  async function refresh() {
    clearTimeout(timer);
    const [jobs, workers] = await Promise.all([
      guarded(errors, () => get("/jobs", { limit: 100, status: statusSelect.value })),
      get("/workers").catch(() => null),
    ]);
    if (stopped) return;
    if (jobs) replace(jobsBox, jobsTable(jobs));
    if (workers) replace(workersBox, workersTable(workers));
    timer = setTimeout(refresh, REFRESH_MS);
  }

  root.append(h("div", { class: "jobs-page" },
    h("h1", {}, "Jobs"), errors.el,
    h("div", { class: "row" }, h("label", { for: "jobs-status" }, "Status "), statusSelect),
    jobsBox, h("h2", {}, "Workers"), workersBox));
  await refresh();
  return () => {
    stopped = true;
    clearTimeout(timer);
  };
}

// Jobs (admin): the job queue with progress, errors and cancel, plus the workers; refreshes
// every two seconds while the page is open.

import { describe, get, post } from "../api.js";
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

  /** What a job's work is known by elsewhere (a transfer's own id), once its result names it. */
  const subject = (j) => (j.result && j.result.transfer_id
    ? h("span", { class: "muted job-subject" }, ` (transfer #${j.result.transfer_id})`) : null);

  function jobsTable(list) {
    if (!list.items.length) {
      return h("p", { class: "muted empty-state" }, statusSelect.value
        ? `No ${statusSelect.value} jobs: choose "any" to see all of them.`
        : "No jobs yet: matching, blends, training, evaluations and transfers started from the other pages appear here.");
    }
    return h("table", {},
      h("caption", {}, `Jobs (${list.total.toLocaleString("en")}${list.total_exact === false ? "+" : ""})`),
      h("thead", {}, h("tr", {}, ["id", "kind", "status", "progress", "attempts", "message / error", "created", ""]
        .map((c) => h("th", { scope: "col" }, c)))),
      h("tbody", {}, list.items.map((j) => h("tr", { dataset: { status: j.status } },
        h("td", {}, j.id), h("td", {}, j.kind, subject(j)), h("td", {}, j.status),
        h("td", {}, h("progress", { max: 1, value: j.status === "succeeded" ? 1 : j.progress || 0,
          "aria-label": `Job ${j.id} progress` })),
        h("td", {}, `${j.attempts} / ${j.max_attempts}`),
        h("td", { class: j.error ? "error-text" : "" }, j.error ? `${j.error_type}: ${j.error}` : j.message || ""),
        h("td", {}, shortTime(j.created_at)),
        h("td", {}, ["queued", "running"].includes(j.status)
          ? h("button", { type: "button", "aria-label": `Cancel job ${j.id}`, onClick: () => cancel(j) }, "Cancel") : null)))));
  }

  function workersTable(list) {
    if (!list.items.length) {
      return h("p", { class: "muted empty-state" },
        "No workers have reported: jobs wait in the queue until one runs (start one with ",
        h("code", {}, "motionstyle worker"), ", or run the server with its in-process worker).");
    }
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
      get("/workers").catch((err) => ({ error: err })),
    ]);
    if (stopped) return;
    if (jobs) replace(jobsBox, jobsTable(jobs));
    // the workers' list has its own error line, so the jobs' error area stays theirs
    if (workers && workers.error) {
      replace(workersBox, h("p", { class: "error", role: "alert" },
        `Could not load the workers: ${describe(workers.error)}`));
    } else if (workers) replace(workersBox, workersTable(workers));
    timer = setTimeout(refresh, REFRESH_MS);
  }

  root.append(h("div", { class: "jobs-page" },
    h("h1", {}, "Jobs"),
    h("p", { class: "muted help" }, "The long tasks (matching, blends, training, evaluations, transfers) "
      + "run here in the background, one per worker; this list refreshes every two seconds."),
    errors.el,
    h("div", { class: "row" }, h("label", { for: "jobs-status" }, "Status "), statusSelect),
    jobsBox, h("h2", {}, "Workers"), workersBox));
  await refresh();
  return () => {
    stopped = true;
    clearTimeout(timer);
  };
}

// The one place that talks to the server. Every call goes to /api/v1 with the session cookie;
// a non-2xx answer becomes an ApiError carrying the server's `code` and `detail`.

export const API_ROOT = "/api/v1";

export class ApiError extends Error {
  constructor(status, code, detail) {
    super(detail);
    this.name = "ApiError";
    this.status = status; // 0 when the server could not be reached
    this.code = code;
    this.detail = detail;
  }

  /** True when trying again later may succeed (network down, 5xx, 429). */
  get transient() {
    return this.status === 0 || this.status >= 500 || this.status === 429;
  }
}

function url(path, query) {
  const base = path.startsWith(API_ROOT) ? path : API_ROOT + path;
  if (!query) return base;
  const params = new URLSearchParams();
  for (const [key, value] of Object.entries(query)) {
    if (value !== undefined && value !== null && value !== "") params.set(key, String(value));
  }
  const qs = params.toString();
  return qs ? `${base}?${qs}` : base;
}

async function errorFrom(response) {
  let code = `http_${response.status}`;
  let detail = `${response.status} ${response.statusText || "error"}`;
  try {
    const body = await response.json();
    if (body && typeof body === "object") {
      if (body.code) code = String(body.code);
      if (typeof body.detail === "string") detail = body.detail;
      else if (body.detail !== undefined) detail = JSON.stringify(body.detail);
    }
  } catch {
    // not JSON: keep the status line
  }
  return new ApiError(response.status, code, detail);
}

/**
 * Call the API.
 * @param {string} path  e.g. "/labels/next" (or a full "/api/v1/..." URL from the server)
 * @param {{method?: string, query?: object, json?: any, form?: FormData,
 *          headers?: object, raw?: boolean, signal?: AbortSignal}} options
 * @returns the parsed JSON body, null for 204, or the Response when `raw` is set.
 */
export async function request(path, options = {}) {
  const { method = "GET", query, json, form, headers = {}, raw = false, signal } = options;
  const init = { method, credentials: "same-origin", headers: { ...headers }, signal };
  if (json !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(json);
  } else if (form !== undefined) {
    init.body = form;
  }
  let response;
  try {
    response = await fetch(url(path, query), init);
  } catch (err) {
    if (err && err.name === "AbortError") throw err;
    throw new ApiError(0, "network_error", `The server could not be reached (${err.message}).`);
  }
  if (!response.ok) {
    const error = await errorFrom(response);
    if (response.status === 401 && !path.includes("/auth/")) {
      // the session ended (token revoked or cookie expired): let the shell show the login page
      window.dispatchEvent(new CustomEvent("motionstyle:unauthorized", { detail: error }));
    }
    throw error;
  }
  if (raw) return response;
  if (response.status === 204) return null;
  const type = response.headers.get("Content-Type") || "";
  return type.includes("json") ? response.json() : response.text();
}

export const get = (path, query, opts = {}) => request(path, { ...opts, query });
export const post = (path, json, opts = {}) => request(path, { ...opts, method: "POST", json });
export const put = (path, json, opts = {}) => request(path, { ...opts, method: "PUT", json });
export const del = (path, opts = {}) => request(path, { ...opts, method: "DELETE" });
export const upload = (path, form, opts = {}) =>
  request(path, { ...opts, method: "POST", form });

export const FINISHED = new Set(["succeeded", "failed", "cancelled"]);

/**
 * Poll GET /jobs/{id} until the job finishes.
 * @param {number} jobId
 * @param {(job: object) => void} onUpdate  called with every JobRead
 * @param {{intervalMs?: number, signal?: AbortSignal, stop?: () => boolean}} opts
 *   `stop`: polled before each request; true ends the polling with an AbortError
 * @returns the final JobRead (any finished status; the caller decides what failure means)
 */
export async function pollJob(jobId, onUpdate = () => {}, opts = {}) {
  const { intervalMs = 500, signal, stop = () => false } = opts;
  for (;;) {
    if ((signal && signal.aborted) || stop()) throw new DOMException("aborted", "AbortError");
    const job = await get(`/jobs/${jobId}`, undefined, { signal });
    onUpdate(job);
    if (FINISHED.has(job.status)) return job;
    await new Promise((resolve) => setTimeout(resolve, intervalMs));
  }
}

/** A message for any error, for showing to the user. */
export function describe(err) {
  if (err instanceof ApiError) return err.detail;
  return (err && err.message) || String(err);
}

/** A fresh Idempotency-Key (crypto.randomUUID needs a secure context, so fall back). */
export function idempotencyKey() {
  if (globalThis.crypto && crypto.randomUUID) return crypto.randomUUID();
  return `${Date.now().toString(36)}-${Math.random().toString(36).slice(2)}`;
}

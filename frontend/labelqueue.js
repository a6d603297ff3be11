// Labels waiting to be saved, kept in localStorage so that nothing is lost silently: a label is
// written here first, then POSTed; it leaves the queue only when the server has stored it.
// Failed sends are retried with back-off and re-sent on the next page load.

import { describe, post } from "./api.js";

const BACKOFF_MS = [1000, 2000, 4000, 8000, 15000, 30000];

export class LabelQueue {
  /**
   * @param {string} storageKey  one queue per user
   * @param {{onChange?: (queue) => void, onSaved?: (entry, label) => void}} hooks
   */
  constructor(storageKey, { onChange = () => {}, onSaved = () => {} } = {}) {
    this.key = storageKey;
    this.onChange = onChange;
    this.onSaved = onSaved;
    this.attempt = 0;
    this.lastError = null;
    this.retryAt = 0;
    this._timer = 0;
    this._flushing = null;
  }

  get entries() {
    try {
      return JSON.parse(localStorage.getItem(this.key) || "[]");
    } catch {
      return [];
    }
  }

  _store(entries) {
    localStorage.setItem(this.key, JSON.stringify(entries));
    this.onChange(this);
  }

  /** Entries still waiting to be sent (not rejected by the server). */
  get waiting() {
    return this.entries.filter((e) => !e.rejected);
  }

  /** Entries the server refused for good (shown to the user to fix or discard). */
  get rejected() {
    return this.entries.filter((e) => e.rejected);
  }

  /** Add a label body {item_type, item_id, flow, weight, time, time_spent_s}; returns its uid. */
  enqueue(body) {
    const uid = `${Date.now().toString(36)}-${Math.random().toString(36).slice(2, 8)}`;
    this._store([...this.entries, { uid, body, queued_at: new Date().toISOString() }]);
    return uid;
  }

  has(uid) {
    return this.entries.some((e) => e.uid === uid);
  }

  remove(uid) {
    this._store(this.entries.filter((e) => e.uid !== uid));
  }

  /**
   * Send every waiting entry in order. Resolves true when nothing is left waiting; on a
   * transient failure (network, 5xx) keeps the rest, schedules a retry and resolves false.
   */
  flush() {
    if (!this._flushing) {
      this._flushing = this._flush().finally(() => {
        this._flushing = null;
      });
    }
    return this._flushing;
  }

  async _flush() {
    clearTimeout(this._timer);
    this._timer = 0;
    for (const entry of this.waiting) {
      try {
        const label = await post("/labels", entry.body);
        this.remove(entry.uid);
        this.attempt = 0;
        this.lastError = null;
        this.onSaved(entry, label);
      } catch (err) {
        if (err.transient === false) {
          this._store(this.entries.map((e) => (e.uid === entry.uid
            ? { ...e, rejected: describe(err) } : e)));
          continue;
        }
        this.lastError = describe(err);
        const delay = BACKOFF_MS[Math.min(this.attempt, BACKOFF_MS.length - 1)];
        this.attempt += 1;
        this.retryAt = Date.now() + delay;
        this._timer = setTimeout(() => this.flush(), delay);
        this.onChange(this);
        return false;
      }
    }
    this.onChange(this);
    return true;
  }

  dispose() {
    clearTimeout(this._timer);
  }
}

const HISTORY_MAX = 50;

/**
 * The expert's recent submissions, newest last, for "undo last" (kept in localStorage so an
 * undo works after a reload): {uid, item, motion_url, values, label_id?}.
 */
export class LabelHistory {
  constructor(storageKey) {
    this.key = storageKey;
  }

  get entries() {
    try {
      return JSON.parse(localStorage.getItem(this.key) || "[]");
    } catch {
      return [];
    }
  }

  _store(list) {
    localStorage.setItem(this.key, JSON.stringify(list.slice(-HISTORY_MAX)));
  }

  push(entry) {
    this._store([...this.entries, entry]);
  }

  /** Record the server's label id once the entry `uid` was saved. */
  saved(uid, labelId) {
    this._store(this.entries.map((e) => (e.uid === uid ? { ...e, label_id: labelId } : e)));
  }

  /** Remove and return the newest entry (or undefined). */
  pop() {
    const list = this.entries;
    const last = list.pop();
    this._store(list);
    return last;
  }

  /** Put an entry back (when undoing it failed). */
  restore(entry) {
    this.push(entry);
  }
}

// Playback for one or several SkeletonViews in sync, with its control bar: play/pause, loop,
// speed, a scrub timeline and the frame number. When a loop restarts, the frame number and a
// "from the start" mark flash briefly, so the seam of the loop is not mistaken for movement.
//
// Time runs in seconds of the longest member (the "master"), at its own frame rate. Shorter
// members are shown at the same phase (fraction of their length), so a blend and its two seeds,
// or an input and its restyled result, stay aligned from start to end.

import { h } from "./ui.js";

const SPEEDS = [0.25, 0.5, 1, 1.5, 2];

export class Player {
  /**
   * @param {HTMLElement} container  receives the control bar
   * @param {{label?: string, loop?: boolean, autoplay?: boolean}} options
   */
  constructor(container, { label = "Playback", loop = true, autoplay = true } = {}) {
    this.views = [];
    this.time = 0;
    this.speed = 1;
    this.loop = loop;
    this.autoplay = autoplay;
    this.playing = false;
    this._raf = 0;
    this._last = 0;
    this.listeners = new Set();
    const id = `p${Math.random().toString(36).slice(2, 8)}`;
    this.playButton = h("button", {
      type: "button", class: "play", "aria-label": `Play ${label}`, title: "Play / pause (Space)",
      onClick: () => this.toggle(),
    }, "▶");
    this.loopBox = h("input", { type: "checkbox", id: `${id}-loop`, checked: loop,
      onChange: () => { this.loop = this.loopBox.checked; } });
    this.speedSelect = h("select", { id: `${id}-speed`, "aria-label": `${label} speed`,
      onChange: () => { this.speed = Number(this.speedSelect.value); } },
      SPEEDS.map((s) => h("option", { value: s, selected: s === 1 }, `${s}×`)));
    this.scrub = h("input", { type: "range", min: 0, max: 0, step: 1, value: 0, class: "scrub",
      "aria-label": `${label} timeline (frame)`,
      onInput: () => this.seekFrame(Number(this.scrub.value)) });
    this.readout = h("output", { class: "frame-readout", "aria-live": "off" }, "frame 0 / 0");
    this.loops = 0;
    this.loopMark = h("span", { class: "loop-mark", "aria-hidden": "true",
      onAnimationend: () => this._endFlash() }, "↻ from the start");
    this.track = h("div", { class: "track" }); // decorations drawn over the timeline
    this.el = h("div", { class: "player", role: "group", "aria-label": `${label} controls` },
      this.playButton,
      h("label", { class: "inline", for: `${id}-loop` }, this.loopBox, " loop"),
      h("label", { class: "inline", for: `${id}-speed` }, "speed ", this.speedSelect),
      h("div", { class: "timeline" }, this.track, this.scrub),
      h("span", { class: "readout-box" }, this.loopMark, this.readout));
    container.append(this.el);
  }

  /** Add a SkeletonView to play in sync. */
  add(view) {
    this.views.push(view);
    return view;
  }

  /** The longest member: it sets the clock, frame rate and timeline. */
  get master() {
    let best = null;
    for (const v of this.views) if (v.motion && (!best || v.duration > best.duration)) best = v;
    return best;
  }

  get nFrames() {
    return this.master ? this.master.nFrames : 0;
  }

  get fps() {
    return this.master ? this.master.fps : 30;
  }

  get frame() {
    return Math.min(this.nFrames - 1, Math.floor(this.time * this.fps + 1e-6));
  }

  /** Call after setting motions on the views: rewinds, redraws and (by default) plays. */
  reset() {
    this.time = 0;
    this.scrub.max = String(Math.max(this.nFrames - 1, 0));
    this._show();
    if (this.autoplay && this.nFrames > 1) this.play();
    else this.pause();
  }

  play() {
    if (!this.master) return;
    if (!this.loop && this.frame >= this.nFrames - 1) this.time = 0;
    this.playing = true;
    this.playButton.textContent = "❚❚";
    this.playButton.setAttribute("aria-pressed", "true");
    this.el.dataset.playing = "true";
    this._last = performance.now();
    if (!this._raf) this._raf = requestAnimationFrame((t) => this._tick(t));
  }

  pause() {
    this.playing = false;
    this.playButton.textContent = "▶";
    this.playButton.setAttribute("aria-pressed", "false");
    this.el.dataset.playing = "false";
    if (this._raf) cancelAnimationFrame(this._raf);
    this._raf = 0;
  }

  toggle() {
    if (this.playing) this.pause();
    else this.play();
  }

  seekFrame(frame) {
    this.time = Math.max(0, frame) / this.fps;
    this._show();
  }

  _tick(now) {
    this._raf = 0;
    if (!this.playing) return;
    const dt = Math.min((now - this._last) / 1000, 0.25);
    this._last = now;
    const duration = this.nFrames / this.fps;
    this.time += dt * this.speed;
    if (this.time >= duration) {
      if (this.loop) {
        this.time %= duration;
        this._flashLoop();
      } else {
        this.time = (this.nFrames - 1) / this.fps;
        this._show();
        this.pause();
        return;
      }
    }
    this._show();
    this._raf = requestAnimationFrame((t) => this._tick(t));
  }

  _show() {
    const master = this.master;
    if (!master) {
      this.readout.textContent = "frame 0 / 0";
      return;
    }
    const frame = this.frame;
    const phase = this.nFrames > 1 ? frame / (this.nFrames - 1) : 0;
    for (const v of this.views) {
      if (!v.motion) continue;
      v.showFrame(v === master ? frame : Math.round(phase * (v.nFrames - 1)));
    }
    this.scrub.value = String(frame);
    this.readout.textContent = `frame ${frame + 1} / ${this.nFrames}`;
    this.el.dataset.frame = String(frame);
    for (const fn of this.listeners) fn(frame);
  }

  /** Mark the restart of the loop: the readout and the "from the start" mark flash. */
  _flashLoop() {
    this.loops += 1;
    this.el.dataset.loops = String(this.loops);
    for (const el of [this.loopMark, this.readout]) {
      el.classList.remove("flash");
      void el.offsetWidth; // restart the animation
      el.classList.add("flash");
    }
  }

  _endFlash() {
    this.loopMark.classList.remove("flash");
    this.readout.classList.remove("flash");
  }

  /** Subscribe to frame changes; returns an unsubscribe function. */
  onFrame(fn) {
    this.listeners.add(fn);
    return () => this.listeners.delete(fn);
  }

  dispose() {
    this.pause();
    this.listeners.clear();
    this.el.remove();
  }
}

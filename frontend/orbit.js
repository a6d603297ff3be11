// A small orbit camera controller: drag to orbit, wheel to zoom, shift/right drag to pan,
// double-click to re-frame. Calls `onChange` whenever the camera moved.

import * as THREE from "/vendor/three/three.module.js";

const MIN_POLAR = 0.05;
const MAX_POLAR = Math.PI / 2 - 0.02; // never below the ground
const ORBIT_SPEED = 0.008; // radians per pixel
const ZOOM_STEP = 1.12;

export class OrbitController {
  constructor(camera, element, onChange) {
    this.camera = camera;
    this.element = element;
    this.onChange = onChange;
    this.target = new THREE.Vector3();
    this.distance = 500;
    this.azimuth = Math.PI / 5;
    this.polar = Math.PI / 2.6;
    this.minDistance = 1;
    this.maxDistance = 1e5;
    this.home = null;
    this._drag = null;
    this._listeners = [];
    this._listen("pointerdown", (e) => this._down(e));
    this._listen("pointermove", (e) => this._move(e));
    this._listen("pointerup", (e) => this._up(e));
    this._listen("pointercancel", (e) => this._up(e));
    this._listen("wheel", (e) => this._wheel(e), { passive: false });
    this._listen("dblclick", () => this.reset());
    this._listen("contextmenu", (e) => e.preventDefault());
  }

  _listen(type, fn, opts) {
    this.element.addEventListener(type, fn, opts);
    this._listeners.push([type, fn, opts]);
  }

  /**
   * Frame a bounding box (THREE.Box3) and remember it as the home view, seen from `azimuth`
   * (radians about +Y; 0 looks from +Z) and `polar` (from straight above).
   */
  frame(box, { azimuth = Math.PI / 5, polar = Math.PI / 2.6 } = {}) {
    const size = box.getSize(new THREE.Vector3());
    const radius = Math.max(size.length() / 2, 1);
    box.getCenter(this.target);
    const fov = THREE.MathUtils.degToRad(this.camera.fov);
    const fit = radius / Math.sin(Math.min(fov, fov * this.camera.aspect) / 2);
    this.distance = fit * 1.0;
    this.minDistance = radius * 0.2;
    this.maxDistance = radius * 30;
    this.camera.near = Math.max(radius / 100, 0.01);
    this.camera.far = radius * 100;
    this.camera.updateProjectionMatrix();
    this.home = { target: this.target.clone(), distance: this.distance, azimuth, polar };
    this.azimuth = azimuth;
    this.polar = polar;
    this.update();
  }

  reset() {
    if (!this.home) return;
    this.target.copy(this.home.target);
    this.distance = this.home.distance;
    this.azimuth = this.home.azimuth;
    this.polar = this.home.polar;
    this.update();
  }

  update() {
    const s = Math.sin(this.polar);
    const offset = new THREE.Vector3(
      this.distance * s * Math.sin(this.azimuth),
      this.distance * Math.cos(this.polar),
      this.distance * s * Math.cos(this.azimuth),
    );
    this.camera.position.copy(this.target).add(offset);
    this.camera.lookAt(this.target);
    this.onChange();
  }

  _down(e) {
    const pan = e.button === 2 || e.shiftKey;
    this._drag = { x: e.clientX, y: e.clientY, pan, id: e.pointerId };
    this.element.setPointerCapture(e.pointerId);
  }

  _move(e) {
    if (!this._drag || this._drag.id !== e.pointerId) return;
    const dx = e.clientX - this._drag.x;
    const dy = e.clientY - this._drag.y;
    this._drag.x = e.clientX;
    this._drag.y = e.clientY;
    if (this._drag.pan) {
      const scale = this.distance / Math.max(this.element.clientHeight, 1);
      const right = new THREE.Vector3().setFromMatrixColumn(this.camera.matrix, 0);
      const up = new THREE.Vector3().setFromMatrixColumn(this.camera.matrix, 1);
      this.target.addScaledVector(right, -dx * scale).addScaledVector(up, dy * scale);
    } else {
      this.azimuth -= dx * ORBIT_SPEED;
      this.polar = THREE.MathUtils.clamp(this.polar - dy * ORBIT_SPEED, MIN_POLAR, MAX_POLAR);
    }
    this.update();
  }

  _up(e) {
    if (this._drag && this._drag.id === e.pointerId) {
      this.element.releasePointerCapture(e.pointerId);
      this._drag = null;
    }
  }

  _wheel(e) {
    e.preventDefault();
    const factor = e.deltaY > 0 ? ZOOM_STEP : 1 / ZOOM_STEP;
    this.distance = THREE.MathUtils.clamp(this.distance * factor, this.minDistance, this.maxDistance);
    this.update();
  }

  /** Keyboard zoom for accessibility: +1 zooms in, -1 out. */
  zoom(direction) {
    const factor = direction > 0 ? 1 / ZOOM_STEP : ZOOM_STEP;
    this.distance = THREE.MathUtils.clamp(this.distance * factor, this.minDistance, this.maxDistance);
    this.update();
  }

  dispose() {
    for (const [type, fn, opts] of this._listeners) this.element.removeEventListener(type, fn, opts);
    this._listeners = [];
  }
}

// The 3D motion viewer: one skeleton drawn as lit cylinders and spheres on a ground grid with
// soft blob shadows under the joints and foot-contact rings. Playback (and syncing several
// viewers) lives in player.js.
//
// MotionView = {fps, n_frames, n_joints, joints: [{name, parent}], positions: flat [x, y, z, ...]
// (n_frames * n_joints * 3, world coordinates in file units, +Y up), contacts?, foot_joints?}

import * as THREE from "/vendor/three/three.module.js";
import { OrbitController } from "./orbit.js";

export { Player } from "./player.js";

// Software WebGL (SwiftShader, llvmpipe) renders every pixel on the CPU: skip multisampling there.
const SOFTWARE_GL = (() => {
  try {
    const gl = document.createElement("canvas").getContext("webgl2");
    const info = gl && gl.getExtension("WEBGL_debug_renderer_info");
    const name = info ? gl.getParameter(info.UNMASKED_RENDERER_WEBGL) : "";
    gl?.getExtension("WEBGL_lose_context")?.loseContext();
    return /swiftshader|llvmpipe|software/i.test(name);
  } catch {
    return false;
  }
})();
const SHADOW_OPACITY = 0.22;

const COLOURS = { left: 0x3b7dd8, right: 0xe07b39, centre: 0xb8bcc6, contact: 0x2fbf71 };

function side(name) {
  if (/left/i.test(name) || /(^|[_.])l($|[_.])/i.test(name) || /^l[A-Z]/.test(name)) return "left";
  if (/right/i.test(name) || /(^|[_.])r($|[_.])/i.test(name) || /^r[A-Z]/.test(name)) return "right";
  return "centre";
}

/** Validate a MotionView and return it with `positions` as a Float32Array. */
export function normaliseMotion(view) {
  const { fps, n_frames: nFrames, n_joints: nJoints, joints, positions } = view || {};
  if (!(fps > 0) || !(nFrames > 0) || !(nJoints > 0) || !Array.isArray(joints)) {
    throw new Error("The motion is missing fps, n_frames, n_joints or joints.");
  }
  if (!positions || positions.length !== nFrames * nJoints * 3) {
    throw new Error(
      `The motion has ${positions ? positions.length : 0} position values, ` +
        `expected n_frames * n_joints * 3 = ${nFrames * nJoints * 3}.`,
    );
  }
  return { ...view, positions: Float32Array.from(positions) };
}

function boundingBox(motion) {
  const p = motion.positions;
  const box = new THREE.Box3();
  const v = new THREE.Vector3();
  for (let i = 0; i < p.length; i += 3) box.expandByPoint(v.set(p[i], p[i + 1], p[i + 2]));
  return box;
}

export class SkeletonView {
  /**
   * @param {HTMLElement} container  the viewer fills it
   * @param {{title?: string}} options  `title` names the view (shown and used as aria-label)
   */
  constructor(container, { title = "Motion" } = {}) {
    this.title = title;
    this.motion = null;
    this.frame = -1;
    this.drawCount = 0;
    this._dirty = true;
    this.el = document.createElement("div");
    this.el.className = "viewer";
    this.el.dataset.frame = "-1";
    this.el.dataset.draws = "0";
    const caption = document.createElement("div");
    caption.className = "viewer-title";
    caption.textContent = title;
    this.renderer = new THREE.WebGLRenderer({ antialias: !SOFTWARE_GL, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.canvas = this.renderer.domElement;
    this.canvas.tabIndex = 0;
    this.canvas.setAttribute("role", "img");
    this.canvas.setAttribute(
      "aria-label",
      `${title}: 3D view. Drag to orbit, shift-drag to pan, wheel or +/- to zoom, double-click to reset.`,
    );
    this.el.append(this.canvas, caption);
    container.append(this.el);

    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0xf3f4f7);
    this.camera = new THREE.PerspectiveCamera(40, 1, 1, 10000);
    this.orbit = new OrbitController(this.camera, this.canvas, () => this.requestRender());
    this.canvas.addEventListener("keydown", (e) => {
      if (e.key === "+" || e.key === "=") this.orbit.zoom(1);
      else if (e.key === "-") this.orbit.zoom(-1);
    });
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x8a8f99, 1.6));
    this.sun = new THREE.DirectionalLight(0xffffff, 1.8);
    this.scene.add(this.sun, this.sun.target);
    this.figure = new THREE.Group();
    this.scene.add(this.figure);
    this.stage = new THREE.Group();
    this.scene.add(this.stage);

    this._resize = new ResizeObserver(() => this._fit());
    this._resize.observe(this.el);
    this._fit();
    this._warmTimer = setTimeout(() => this._warmUp(), 0);
  }

  /**
   * Compile the shader programs the figure will use while the first motion is still being
   * fetched (runs once the caller has yielded), so the first frame does not wait for them.
   */
  _warmUp() {
    if (this.motion) return;
    const warm = new THREE.Group();
    const geom = new THREE.SphereGeometry(1, 4, 2);
    const mats = [
      new THREE.MeshStandardMaterial({ color: COLOURS.centre, roughness: 0.55 }),
      new THREE.MeshBasicMaterial({ color: 0x1d2330, transparent: true, depthWrite: false }),
      new THREE.MeshBasicMaterial({ color: COLOURS.contact, side: THREE.DoubleSide }),
    ];
    for (const m of mats) warm.add(new THREE.Mesh(geom, m));
    const grid = new THREE.GridHelper(1, 2);
    warm.add(grid);
    this.scene.add(warm);
    this.renderer.compile(this.scene, this.camera);
    this.scene.remove(warm);
    geom.dispose();
    mats.forEach((m) => m.dispose());
    grid.geometry.dispose();
    grid.material.dispose();
  }

  get nFrames() {
    return this.motion ? this.motion.n_frames : 0;
  }

  get fps() {
    return this.motion ? this.motion.fps : 30;
  }

  /** Seconds the motion lasts when played at its own frame rate. */
  get duration() {
    return this.motion ? this.motion.n_frames / this.motion.fps : 0;
  }

  /** Show a MotionView (or clear the view with null). Frames the camera on its bounding box. */
  setMotion(view) {
    this._clearFigure();
    this.motion = view ? normaliseMotion(view) : null;
    this.frame = -1;
    this._firstDrawPending = Boolean(this.motion);
    if (this.motion) {
      this._buildFigure();
      this._buildStage();
      this.showFrame(0);
    } else {
      this.requestRender();
    }
  }

  _buildFigure() {
    const { joints, positions } = this.motion;
    const box = boundingBox(this.motion);
    const height = Math.max(box.max.y - box.min.y, 1e-3);
    this.scale = height;
    const radius = height * 0.018;
    const boneGeom = new THREE.CylinderGeometry(radius, radius, 1, 12);
    const jointGeom = new THREE.SphereGeometry(radius * 1.35, 14, 10);
    const materials = {};
    for (const key of Object.keys(COLOURS)) {
      materials[key] = new THREE.MeshStandardMaterial({ color: COLOURS[key], roughness: 0.55 });
    }
    this._materials = materials;
    this._geoms = [boneGeom, jointGeom];
    this.bones = [];
    this.spheres = [];
    joints.forEach((joint, j) => {
      const mat = materials[side(joint.name)];
      const sphere = new THREE.Mesh(jointGeom, mat);
      if (/head/i.test(joint.name)) sphere.scale.setScalar(3);
      this.figure.add(sphere);
      this.spheres.push(sphere);
      if (joint.parent >= 0) {
        const bone = new THREE.Mesh(boneGeom, mat);
        this.figure.add(bone);
        this.bones.push({ mesh: bone, child: j, parent: joint.parent });
      }
    });
    const feet = this.motion.foot_joints || {};
    this.feet = Object.entries(feet).filter(([, j]) => j >= 0 && j < joints.length);
    this._box = box;
    this._positions = positions;
  }

  _buildStage() {
    const box = this._box;
    const size = box.getSize(new THREE.Vector3());
    const centre = box.getCenter(new THREE.Vector3());
    const span = Math.max(size.x, size.z, size.y) * 1.6 + this.scale;
    const groundY = box.min.y;
    const grid = new THREE.GridHelper(span, 16, 0x9aa1ad, 0xd5d8de);
    grid.position.set(centre.x, groundY, centre.z);
    this.stage.add(grid);
    // a soft blob under every joint, darker the closer the joint is to the ground
    this.blobs = this.spheres.map(() => {
      const blob = new THREE.Mesh(
        new THREE.CircleGeometry(this.scale * 0.045, 20),
        new THREE.MeshBasicMaterial({ color: 0x1d2330, transparent: true, opacity: SHADOW_OPACITY,
          depthWrite: false }),
      );
      blob.rotation.x = -Math.PI / 2;
      this.stage.add(blob);
      return blob;
    });
    this.rings = this.feet.map(() => {
      const ring = new THREE.Mesh(
        new THREE.RingGeometry(this.scale * 0.03, this.scale * 0.05, 24),
        new THREE.MeshBasicMaterial({ color: COLOURS.contact, side: THREE.DoubleSide }),
      );
      ring.rotation.x = -Math.PI / 2;
      ring.visible = false;
      this.stage.add(ring);
      return ring;
    });
    this.groundY = groundY;
    const reach = span / 2;
    this.sun.position.set(centre.x + reach * 0.6, box.max.y + reach * 1.5, centre.z + reach * 0.8);
    this.sun.target.position.copy(centre);
    this.orbit.frame(box.clone().expandByScalar(this.scale * 0.08)); // room for the head
  }

  _clearFigure() {
    for (const group of [this.figure, this.stage]) {
      for (const child of [...group.children]) {
        group.remove(child);
        if (group === this.stage) {
          child.geometry.dispose();
          child.material.dispose();
        }
      }
    }
    for (const g of this._geoms || []) g.dispose();
    for (const m of Object.values(this._materials || {})) m.dispose();
    this._geoms = [];
    this._materials = {};
  }

  /** Pose the figure at `frame` (clamped) and draw it if anything changed. */
  showFrame(frame) {
    if (!this.motion) return;
    const f = Math.max(0, Math.min(this.motion.n_frames - 1, Math.floor(frame)));
    if (f !== this.frame) {
      this.frame = f;
      this._pose(f);
      this._dirty = true;
    }
    if (this._dirty) this._draw();
  }

  _pose(f) {
    const p = this._positions;
    const nJ = this.motion.n_joints;
    const base = f * nJ * 3;
    const a = new THREE.Vector3();
    const b = new THREE.Vector3();
    const dir = new THREE.Vector3();
    const up = new THREE.Vector3(0, 1, 0);
    this.spheres.forEach((s, j) => s.position.set(p[base + 3 * j], p[base + 3 * j + 1], p[base + 3 * j + 2]));
    for (const { mesh, child, parent } of this.bones) {
      a.copy(this.spheres[parent].position);
      b.copy(this.spheres[child].position);
      dir.subVectors(b, a);
      const len = dir.length();
      mesh.visible = len > 1e-6;
      if (!mesh.visible) continue;
      mesh.position.addVectors(a, b).multiplyScalar(0.5);
      mesh.quaternion.setFromUnitVectors(up, dir.divideScalar(len));
      mesh.scale.set(1, len, 1);
    }
    this.blobs.forEach((blob, j) => {
      const s = this.spheres[j].position;
      const lift = Math.min(Math.max((s.y - this.groundY) / this.scale, 0), 1);
      blob.position.set(s.x, this.groundY + this.scale * 5e-4, s.z);
      blob.material.opacity = SHADOW_OPACITY * (1 - lift) ** 2;
      blob.scale.setScalar(1 + lift);
    });
    const contacts = this.motion.contacts || {};
    this.feet.forEach(([name, j], k) => {
      const on = Boolean(contacts[name] && contacts[name][f]);
      const ring = this.rings[k];
      ring.visible = on;
      this.spheres[j].material = on ? this._materials.contact : this._materials[side(this.motion.joints[j].name)];
      if (on) ring.position.set(this.spheres[j].position.x, this.groundY + this.scale * 1e-3, this.spheres[j].position.z);
    });
  }

  requestRender() {
    this._dirty = true;
    if (!this._raf) {
      this._raf = requestAnimationFrame(() => {
        this._raf = 0;
        if (this._dirty) this._draw();
      });
    }
  }

  _draw() {
    this._dirty = false;
    this.renderer.render(this.scene, this.camera);
    this.drawCount += 1;
    this.el.dataset.frame = String(this.frame);
    this.el.dataset.draws = String(this.drawCount);
    if (this._firstDrawPending) {
      this._firstDrawPending = false;
      this.el.dispatchEvent(new CustomEvent("motiondrawn", { bubbles: true, detail: { view: this } }));
    }
  }

  _fit() {
    const w = Math.max(this.el.clientWidth, 1);
    const hgt = Math.max(this.el.clientHeight, 1);
    this.renderer.setSize(w, hgt, false);
    this.camera.aspect = w / hgt;
    this.camera.updateProjectionMatrix();
    if (this.orbit.home) this.orbit.update();
    else this.requestRender();
  }

  dispose() {
    clearTimeout(this._warmTimer);
    if (this._raf) cancelAnimationFrame(this._raf);
    this._resize.disconnect();
    this.orbit.dispose();
    this._clearFigure();
    this.renderer.dispose();
    this.renderer.forceContextLoss();
    this.el.remove();
  }
}

// The 3D motion viewer: one skeleton drawn as lit cylinders and spheres on a ground grid with
// soft blob shadows under the joints and foot-contact rings, read as a body: a torso with
// volume (pelvis and chest), a nose on the head pointing where the figure faces, hands and
// feet as small blocks along their last bone, and a legend for the colours. The camera looks
// at the figure from slightly above and in front. Playback (and syncing several viewers)
// lives in player.js.
//
// "Forward" comes from the skeleton: the limb roots (left/right joints whose parent is on the
// centre line: shoulders or collars, hips) give the body's left-right axis, and forward is
// (left - right) x up; if the feet (ankle -> toe) point the other way on average, the file's
// sides are mirrored and the axis is turned round.
//
// MotionView = {fps, n_frames, n_joints, joints: [{name, parent}], positions: flat [x, y, z, ...]
// (n_frames * n_joints * 3, world coordinates in file units, +Y up), contacts?, foot_joints?}

import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";
import { h } from "./ui.js";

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

const COLOURS = { left: 0x3b7dd8, right: 0xe07b39, centre: 0xb8bcc6, contact: 0x2fbf71, face: 0x39404d };
const CSS_HEX = (c) => `#${c.toString(16).padStart(6, "0")}`;
const UP = new THREE.Vector3(0, 1, 0);
const CAMERA_POLAR = Math.PI / 2.45; // about 17 degrees above the horizon
const CAMERA_TURN = Math.PI / 12; // a little off the front: depth reads, both shoulders still show
const MIN_POLAR = 0.05; // the orbit stops short of straight above
const MAX_POLAR = Math.PI / 2 - 0.02; // and never goes below the ground
const ZOOM_STEP = 1.12; // one +/- key press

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
   * @param {{title?: string, empty?: string}} options  `title` names the view (shown and used
   *   as aria-label); `empty` is shown in the view while it has no motion (what to do to see one)
   */
  constructor(container, { title = "Motion", empty = "" } = {}) {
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
    const swatch = (colour, text, cls = "") => h("span", { class: "legend-item" },
      h("span", { class: `swatch ${cls}`, style: { color: CSS_HEX(colour) } }), text);
    this.legendRings = swatch(COLOURS.contact, "foot on the ground", "ring");
    this.legendFacing = swatch(COLOURS.face, "nose: facing", "nose");
    this.legend = h("div", { class: "viewer-legend", hidden: true, "aria-label": "Legend" },
      swatch(COLOURS.left, "left"), swatch(COLOURS.right, "right"), this.legendRings, this.legendFacing);
    this.emptyEl = h("div", { class: "viewer-empty", role: "note" });
    this.el.append(this.canvas, caption, this.legend, this.emptyEl);
    this.setEmpty(empty);
    container.append(this.el);

    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0xf3f4f7);
    this.camera = new THREE.PerspectiveCamera(40, 1, 1, 10000);
    // three.js's OrbitControls: drag orbits, right or shift drag pans, the wheel zooms. Its
    // arrow-key panning stays off (listenToKeyEvents is not called): the labelling page uses
    // the arrows.
    this.controls = new OrbitControls(this.camera, this.canvas);
    this.controls.minPolarAngle = MIN_POLAR;
    this.controls.maxPolarAngle = MAX_POLAR;
    this.controls.addEventListener("change", () => this.requestRender());
    this.canvas.addEventListener("dblclick", () => this.controls.reset());
    this.canvas.addEventListener("keydown", (e) => {
      if (e.key === "+" || e.key === "=") this.zoom(1);
      else if (e.key === "-") this.zoom(-1);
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

  /** The text shown while the view has no motion ("" for none). */
  setEmpty(text) {
    this.emptyText = text || "";
    this.emptyEl.textContent = this.emptyText;
    this.emptyEl.hidden = Boolean(this.motion) || !this.emptyText;
  }

  /** Show a MotionView (or clear the view with null). Frames the camera on its bounding box. */
  setMotion(view) {
    this._clearFigure();
    this.motion = view ? normaliseMotion(view) : null;
    this.emptyEl.hidden = Boolean(this.motion) || !this.emptyText;
    this.frame = -1;
    this._firstDrawPending = Boolean(this.motion);
    if (this.motion) {
      this._buildFigure();
      this._buildStage();
      this.legend.hidden = false;
      this.legendRings.hidden = !this.feet.length;
      this.legendFacing.hidden = this.el.dataset.facing !== "nose";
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
    this._buildBody(radius);
  }

  /** Position of joint j at frame f (into `out`). */
  _at(f, j, out = new THREE.Vector3()) {
    const i = (f * this.motion.n_joints + j) * 3;
    return out.set(this._positions[i], this._positions[i + 1], this._positions[i + 2]);
  }

  /**
   * Find the body's landmarks (limb roots, head, hands, feet) and add the torso, nose, hands
   * and feet meshes. Parts whose joints are not found are left out.
   */
  _buildBody(radius) {
    const { joints } = this.motion;
    const h = this.scale;
    const children = joints.map(() => []);
    joints.forEach((j, k) => { if (j.parent >= 0) children[j.parent].push(k); });
    const depth = joints.map(() => 0);
    joints.forEach((j, k) => { depth[k] = j.parent >= 0 ? depth[j.parent] + 1 : 0; });
    const sides = joints.map((j) => side(j.name));
    // limb roots per side, highest first at frame 0: [shoulder (or collar), ..., hip]
    const roots = { left: [], right: [] };
    joints.forEach((j, k) => {
      if (sides[k] !== "centre" && j.parent >= 0 && sides[j.parent] === "centre") roots[sides[k]].push(k);
    });
    for (const key of ["left", "right"]) roots[key].sort((a, b) => this._at(0, b).y - this._at(0, a).y);
    const body = { children };
    if (roots.left.length >= 2 && roots.right.length >= 2) {
      body.shoulders = [roots.left[0], roots.right[0]];
      body.hips = [roots.left.at(-1), roots.right.at(-1)];
    }
    const pick = (re, key) => {
      let best = -1;
      joints.forEach((j, k) => {
        if (sides[k] === key && re.test(j.name) && (best < 0 || depth[k] < depth[best])) best = k;
      });
      return best;
    };
    const head = joints.findIndex((j) => /head/i.test(j.name));
    if (head >= 0 && joints[head].parent >= 0) body.head = head;
    const footOf = Object.fromEntries(this.feet);
    body.hands = ["left", "right"].map((key) => pick(/hand|wrist/i, key)).filter((k) => k >= 0);
    body.feet = ["left", "right"].map((key) => (footOf[key] ?? pick(/foot|ankle/i, key)))
      .filter((k) => k >= 0);
    this.body = body;
    this.facingSign = 1;
    this.el.dataset.facing = "";

    const mats = this._materials;
    const capsule = new THREE.CapsuleGeometry(0.5, 1, 6, 18);
    const box = new THREE.BoxGeometry(1, 1, 1);
    const cone = new THREE.ConeGeometry(1, 1, 14);
    this._geoms.push(capsule, box, cone);
    if (body.shoulders) {
      const a = new THREE.Vector3();
      const b = new THREE.Vector3();
      const width = (pair) => {
        let w = this._at(0, pair[0], a).distanceTo(this._at(0, pair[1], b));
        const [cl, cr] = [children[pair[0]][0], children[pair[1]][0]];
        if (cl !== undefined && cr !== undefined) w = Math.max(w, this._at(0, cl, a).distanceTo(this._at(0, cr, b)));
        return w;
      };
      const chestW = THREE.MathUtils.clamp(width(body.shoulders) * 0.62, h * 0.1, h * 0.26);
      const hipW = THREE.MathUtils.clamp(width(body.hips) * 1.25, h * 0.08, chestW * 0.88);
      this.torso = {
        chest: new THREE.Mesh(capsule, mats.centre), pelvis: new THREE.Mesh(capsule, mats.centre),
        chestW, hipW, depth: chestW * 0.46,
      };
      this.figure.add(this.torso.chest, this.torso.pelvis);
      this.facingSign = this._mirrored() ? -1 : 1;
      if (body.head !== undefined) {
        this.headR = radius * 1.35 * 3;
        this.nose = new THREE.Mesh(cone, mats.face);
        this.nose.scale.set(this.headR * 0.32, this.headR * 0.75, this.headR * 0.32);
        this.figure.add(this.nose);
        this.el.dataset.facing = "nose";
      } else {
        this.el.dataset.facing = "chest";
      }
    }
    this.chestMark = body.shoulders ? new THREE.Mesh(box, mats.face) : null;
    if (this.chestMark) this.figure.add(this.chestMark);
    this.ends = [
      ...body.hands.map((j) => ({ j, kind: "hand", mesh: new THREE.Mesh(box, mats[sides[j]]) })),
      ...body.feet.map((j) => ({ j, kind: "foot", mesh: new THREE.Mesh(box, mats[sides[j]]) })),
    ];
    for (const e of this.ends) this.figure.add(e.mesh);
    this.el.dataset.body = [this.torso ? "torso" : "", this.ends.length ? "ends" : ""].filter(Boolean).join(" ");
  }

  /** The body's axes at frame f from the limb roots: {lateral (left - right), up, forward, ...}. */
  _axes(f, out = {}) {
    const { shoulders, hips } = this.body;
    const p = (j, v) => this._at(f, j, v);
    const sl = p(shoulders[0], new THREE.Vector3()); const sr = p(shoulders[1], new THREE.Vector3());
    const hl = p(hips[0], new THREE.Vector3()); const hr = p(hips[1], new THREE.Vector3());
    out.shoulderMid = sl.clone().add(sr).multiplyScalar(0.5);
    out.hipMid = hl.clone().add(hr).multiplyScalar(0.5);
    out.lateral = sl.sub(sr).add(hl.sub(hr)).multiplyScalar(this.facingSign);
    out.forward = new THREE.Vector3().crossVectors(out.lateral, UP);
    return out;
  }

  /** True when the feet point against (left - right) x up: the file's sides are mirrored. */
  _mirrored() {
    const feet = this.body.feet.filter((j) => this.body.children[j].length);
    if (!feet.length) return false;
    const n = this.motion.n_frames;
    const step = Math.max(1, Math.floor(n / 30));
    const a = new THREE.Vector3();
    const b = new THREE.Vector3();
    let agree = 0;
    for (let f = 0; f < n; f += step) {
      const fwd = this._axes(f).forward.setY(0);
      for (const j of feet) {
        const toe = this._at(f, this.body.children[j][0], b).sub(this._at(f, j, a)).setY(0);
        agree += toe.dot(fwd);
      }
    }
    return agree < 0;
  }

  /** The mean horizontal facing over the clip (unit vector), or null when unknown. */
  _meanFacing() {
    if (!this.body || !this.body.shoulders) return null;
    const n = this.motion.n_frames;
    const step = Math.max(1, Math.floor(n / 30));
    const sum = new THREE.Vector3();
    let first = null;
    for (let f = 0; f < n; f += step) {
      const fwd = this._axes(f).forward.setY(0);
      if (fwd.lengthSq() < 1e-12) continue;
      fwd.normalize();
      if (!first) first = fwd.clone();
      sum.add(fwd);
    }
    if (!first) return null;
    return sum.length() > 0.3 * Math.ceil(n / step) ? sum.normalize() : first;
  }

  /** Pose the torso, nose, chest mark, hands and feet at frame f (joints already placed). */
  _poseBody(f) {
    const h = this.scale;
    const basis = new THREE.Matrix4();
    const x = new THREE.Vector3();
    const y = new THREE.Vector3();
    const z = new THREE.Vector3();
    // orient `mesh` with local y along `along`, local x as close as possible to `side`
    const orient = (mesh, along, sideHint) => {
      y.copy(along).normalize();
      x.copy(sideHint).addScaledVector(y, -sideHint.dot(y));
      if (x.lengthSq() < 1e-10) x.set(1, 0, 0).addScaledVector(y, -y.x);
      x.normalize();
      z.crossVectors(x, y);
      basis.makeBasis(x, y, z);
      mesh.quaternion.setFromRotationMatrix(basis);
    };
    if (this.torso) {
      const ax = this._axes(f);
      const { chest, pelvis, chestW, hipW, depth } = this.torso;
      const spine = ax.shoulderMid.clone().sub(ax.hipMid);
      const len = spine.length();
      const ok = len > 1e-6 && ax.lateral.lengthSq() > 1e-12;
      chest.visible = pelvis.visible = ok;
      if (this.nose) this.nose.visible = ok;
      if (this.chestMark) this.chestMark.visible = ok;
      if (ok) {
        const waist = ax.hipMid.clone().addScaledVector(spine, 0.45);
        const top = ax.shoulderMid.clone().addScaledVector(spine, -0.04); // just under the shoulders
        const chestLen = top.distanceTo(waist);
        orient(chest, spine, ax.lateral);
        chest.position.addVectors(top, waist).multiplyScalar(0.5);
        chest.scale.set(chestW, chestLen * 0.62 + depth * 0.2, depth);
        const bottom = ax.hipMid.clone().addScaledVector(spine, -0.08);
        orient(pelvis, spine, ax.lateral);
        pelvis.position.addVectors(bottom, waist).multiplyScalar(0.5);
        pelvis.scale.set(hipW, bottom.distanceTo(waist) * 0.62 + depth * 0.2, depth * 0.92);
        // a dark mark on the breastbone: the front of the chest
        const front = z.crossVectors(ax.lateral, spine).normalize();
        this.chestMark.quaternion.copy(chest.quaternion);
        this.chestMark.position.copy(chest.position).addScaledVector(spine, 0.12 / 1)
          .addScaledVector(front, depth * 0.5);
        this.chestMark.scale.set(chestW * 0.14, chestLen * 0.35, depth * 0.12);
        this._front = front.clone();
        this._facingNow = ax.forward.clone().setY(0);
        if (this.nose) {
          const head = this.spheres[this.body.head].position;
          const neck = this.spheres[this.motion.joints[this.body.head].parent].position;
          const headUp = head.clone().sub(neck);
          if (headUp.lengthSq() < 1e-12) headUp.copy(UP);
          const look = new THREE.Vector3().crossVectors(ax.lateral, headUp).normalize();
          this.nose.position.copy(head).addScaledVector(look, this.headR * 1.12);
          this.nose.quaternion.setFromUnitVectors(UP, look);
        }
      }
    }
    const side3 = new THREE.Vector3();
    const along = new THREE.Vector3();
    for (const { j, kind, mesh } of this.ends) {
      const at = this.spheres[j].position;
      const kids = this.body.children[j];
      if (kids.length) {
        along.set(0, 0, 0);
        for (const k of kids) along.add(this.spheres[k].position);
        along.multiplyScalar(1 / kids.length).sub(at);
      } else {
        along.copy(at).sub(this.spheres[this.motion.joints[j].parent].position);
      }
      const len = along.length();
      mesh.visible = len > 1e-6;
      if (!mesh.visible) continue;
      if (kind === "foot") {
        // a block from the ankle past the toe, flat side down
        const reach = (kids.length ? len : 0) + h * 0.05;
        side3.crossVectors(along, UP);
        orient(mesh, along, side3.lengthSq() > 1e-12 ? side3 : new THREE.Vector3(1, 0, 0));
        mesh.position.copy(at).addScaledVector(along, reach / (2 * len));
        mesh.scale.set(h * 0.045, reach, h * 0.028);
      } else {
        // a flat hand past the wrist, palm across the forearm
        const reach = h * 0.085;
        orient(mesh, along, this._front || new THREE.Vector3(0, 0, 1));
        mesh.position.copy(at).addScaledVector(along, reach / (2 * len));
        mesh.scale.set(h * 0.048, reach, h * 0.02);
      }
    }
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
    // from slightly above and in front, turned a little off the mean facing direction
    const facing = this._meanFacing();
    const azimuth = facing ? Math.atan2(facing.x, facing.z) + CAMERA_TURN : Math.PI / 5;
    this._frameCamera(box.clone().expandByScalar(this.scale * 0.08), azimuth, CAMERA_POLAR);
  }

  /**
   * Frame a bounding box (THREE.Box3) and keep it as the home view that double-click returns
   * to, seen from `azimuth` (radians about +Y; 0 looks from +Z) and `polar` (from straight
   * above).
   */
  _frameCamera(box, azimuth, polar) {
    const radius = Math.max(box.getSize(new THREE.Vector3()).length() / 2, 1);
    const target = box.getCenter(new THREE.Vector3());
    const fov = THREE.MathUtils.degToRad(this.camera.fov);
    const distance = radius / Math.sin(Math.min(fov, fov * this.camera.aspect) / 2);
    this.controls.minDistance = radius * 0.2;
    this.controls.maxDistance = radius * 30;
    this.camera.near = Math.max(radius / 100, 0.01);
    this.camera.far = radius * 100;
    this.camera.updateProjectionMatrix();
    this.controls.target.copy(target);
    this.camera.position
      .setFromSphericalCoords(distance, polar, azimuth)
      .add(target);
    this.controls.update();
    this.controls.saveState();
    this.requestRender();
  }

  /** Keyboard zoom for accessibility: +1 zooms in, -1 out, within the controls' distances. */
  zoom(direction) {
    const offset = this.camera.position.clone().sub(this.controls.target);
    const distance = THREE.MathUtils.clamp(
      offset.length() * (direction > 0 ? 1 / ZOOM_STEP : ZOOM_STEP),
      this.controls.minDistance,
      this.controls.maxDistance,
    );
    this.camera.position.copy(this.controls.target).addScaledVector(offset.normalize(), distance);
    this.controls.update();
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
    this.body = null;
    this.torso = null;
    this.nose = null;
    this.chestMark = null;
    this.ends = [];
    this._front = null;
    this._facingNow = null;
    if (this.legend) this.legend.hidden = true;
    if (this.el) {
      this.el.dataset.facing = "";
      this.el.dataset.body = "";
      delete this.el.dataset.viewAngle;
    }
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
    if (this.body) this._poseBody(f);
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
    if (this.torso && this._facingNow && this._facingNow.lengthSq() > 1e-12) {
      // the horizontal angle between where the figure faces and where the camera is
      const toCamera = this.camera.position.clone().sub(this.torso.chest.position).setY(0);
      const angle = toCamera.angleTo(this._facingNow);
      this.el.dataset.viewAngle = String(Math.round(THREE.MathUtils.radToDeg(angle)));
    }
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
    this.requestRender();
  }

  dispose() {
    clearTimeout(this._warmTimer);
    if (this._raf) cancelAnimationFrame(this._raf);
    this._resize.disconnect();
    this.controls.dispose();
    this._clearFigure();
    this.renderer.dispose();
    this.renderer.forceContextLoss();
    this.el.remove();
  }
}

// The 3-D view: one renderer, a z-up scene in the scan's frame, orbit controls with zoom
// to cursor, grid and axes, the cloud as ONE Points draw, an optional shaded mesh, cone
// solids with a rotate gizmo, and grasps as compact gripper outlines: every in-cone
// grasp in ONE line-segment draw, every out-of-cone one in a second, the selected and
// hovered grasps as solid bars on top.

import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import { TransformControls } from 'three/examples/jsm/controls/TransformControls.js';
import { coneLatheProfile, type ConeSpec } from '../lib/cone';
import { diagonal, type Bounds } from '../lib/cloud';
import { gripperSegments, outlineBuffers, poseMatrix, type GraspView, type GripperStyle } from '../lib/grasps';
import type { Rgb } from '../lib/colormap';
import type { Vec3, QuatWxyz } from '../lib/vec';
import type { LoadedCloud } from '../workers/protocol';
import { gripperBars, gripperBarsGeometry, gripperLines } from './gripper';

THREE.Object3D.DEFAULT_UP.set(0, 0, 1);

export type ColorMode = 'height' | 'normal' | 'plain';
export type ViewPreset = 'front' | 'top' | 'side' | 'iso' | 'camera';

export interface GraspDrawState {
  grasps: readonly GraspView[];
  visible: readonly number[];
  inCone: (i: number) => boolean;
  /** Colour of grasp i (score or simulated outcome). */
  colorOf: (i: number) => Rgb;
  /** Colour of the mark on grasp i (its label's), or null for no mark. */
  markOf?: (i: number) => Rgb | null;
  /** The full Panda outline or the compact glyph (default full). */
  style?: GripperStyle;
  selected: number | null;
}

// Grey in the renderer's working (linear) space, as vertex colours are.
const OUT_OF_CONE_COLOR = new THREE.Color(0x8a8f99);
const OUT_OF_CONE: Rgb = [OUT_OF_CONE_COLOR.r, OUT_OF_CONE_COLOR.g, OUT_OF_CONE_COLOR.b];

/**
 * Whether WebGL here is a software rasteriser (SwiftShader, llvmpipe): there 4x MSAA
 * costs more than the whole scene (every sample is shaded, stored and resolved on the
 * CPU), so the view is drawn without it; GPUs keep their antialiasing.
 */
export function isSoftwareRenderer(): boolean {
  try {
    const c = document.createElement('canvas');
    const gl = (c.getContext('webgl2') ?? c.getContext('webgl')) as WebGLRenderingContext | null;
    if (!gl) return false;
    const info = gl.getExtension('WEBGL_debug_renderer_info');
    const name = String(gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
    gl.getExtension('WEBGL_lose_context')?.loseContext();
    return /swiftshader|llvmpipe|softpipe|software/i.test(name);
  } catch {
    return false;
  }
}

export class Viewer {
  readonly renderer: THREE.WebGLRenderer;
  readonly scene = new THREE.Scene();
  readonly camera: THREE.PerspectiveCamera;
  readonly controls: OrbitControls;
  readonly gizmo: TransformControls;
  private readonly raycaster = new THREE.Raycaster();
  private readonly grid = new THREE.Group();
  private points: THREE.Points | null = null;
  private mesh: THREE.Mesh | null = null;
  private cloud: LoadedCloud | null = null;
  private colorMode: ColorMode = 'height';
  private readonly cones = new Map<string, THREE.Object3D>();
  private activeConeKey: string | null = null;
  private graspsIn: THREE.LineSegments | null = null;
  private graspsOut: THREE.LineSegments | null = null;
  private readonly selection: THREE.Mesh;
  private readonly hover: THREE.Mesh;
  private barThickness = 0;
  private readonly handGripper: THREE.Group;
  private drawState: GraspDrawState | null = null;
  private frameRequested = false;
  /** Called after the gizmo turned the active cone; gives the new axis (end of drag). */
  onConeDragEnd: ((key: string, before: Vec3, after: Vec3) => void) | null = null;
  onConeDrag: ((key: string, axis: Vec3) => void) | null = null;
  onHandGraspMoved: (() => void) | null = null;
  private dragStartAxis: Vec3 | null = null;

  constructor(private readonly host: HTMLElement) {
    const software = isSoftwareRenderer();
    this.renderer = new THREE.WebGLRenderer({ antialias: !software, preserveDrawingBuffer: true });
    host.dataset.antialias = String(!software);
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio, 2));
    this.renderer.setClearColor(0x1b1e24);
    host.appendChild(this.renderer.domElement);
    this.renderer.domElement.setAttribute('data-testid', 'viewer-canvas');

    this.camera = new THREE.PerspectiveCamera(45, 1, 0.001, 100);
    this.camera.position.set(0.3, -0.3, 0.25);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.zoomToCursor = true;
    this.controls.enableDamping = true;
    this.controls.addEventListener('change', () => this.requestRender());

    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x445060, 1.6));
    const sun = new THREE.DirectionalLight(0xffffff, 1.4);
    sun.position.set(1, -1, 2);
    this.scene.add(sun);
    this.scene.add(this.grid);

    this.gizmo = new TransformControls(this.camera, this.renderer.domElement);
    this.gizmo.setMode('rotate');
    this.gizmo.addEventListener('dragging-changed', (e) => {
      const dragging = (e as unknown as { value: boolean }).value;
      // Orbiting while turning the gizmo would fight the drag.
      this.controls.enabled = !dragging;
      const obj = this.gizmo.object;
      if (!obj) return;
      if (obj === this.handGripper) {
        if (!dragging) this.onHandGraspMoved?.();
        return;
      }
      const key = this.activeConeKey;
      if (!key) return;
      if (dragging) this.dragStartAxis = this.coneAxisOf(obj);
      else if (this.dragStartAxis) {
        this.onConeDragEnd?.(key, this.dragStartAxis, this.coneAxisOf(obj));
        this.dragStartAxis = null;
      }
    });
    this.gizmo.addEventListener('objectChange', () => {
      const obj = this.gizmo.object;
      if (obj && obj !== this.handGripper && this.activeConeKey) this.onConeDrag?.(this.activeConeKey, this.coneAxisOf(obj));
      this.requestRender();
    });
    this.gizmo.addEventListener('change', () => this.requestRender());
    this.scene.add(this.gizmo.getHelper());

    this.selection = gripperBars(0xffffff);
    this.selection.renderOrder = 10;
    this.selection.visible = false;
    this.selection.matrixAutoUpdate = false;
    this.scene.add(this.selection);
    this.hover = gripperBars(0x64b5f6);
    this.hover.renderOrder = 9;
    this.hover.visible = false;
    this.hover.matrixAutoUpdate = false;
    this.scene.add(this.hover);

    this.handGripper = new THREE.Group();
    this.handGripper.add(gripperLines(0x4fc3f7));
    this.handGripper.visible = false;
    this.scene.add(this.handGripper);

    new ResizeObserver(() => this.resize()).observe(host);
    this.resize();
    this.renderer.setAnimationLoop(() => {
      // Damping and spinning need updates; otherwise render only on demand.
      if (this.controls.update() || this.frameRequested) {
        this.frameRequested = false;
        this.renderer.render(this.scene, this.camera);
        // Frames drawn and the last frame's draw calls, for the frame-rate check.
        this.host.dataset.frames = String(++this.frames);
        this.host.dataset.drawCalls = String(this.renderer.info.render.calls);
      }
    });
  }

  requestRender(): void { this.frameRequested = true; }

  private frames = 0;

  get spinning(): boolean { return this.controls.autoRotate; }

  /** Turn the camera around the object continuously (a turntable). */
  setSpinning(on: boolean): void {
    this.controls.autoRotate = on;
    this.controls.autoRotateSpeed = 6;
    this.requestRender();
  }

  private resize(): void {
    const w = Math.max(1, this.host.clientWidth), h = Math.max(1, this.host.clientHeight);
    this.renderer.setSize(w, h, false);
    this.renderer.domElement.style.width = '100%';
    this.renderer.domElement.style.height = '100%';
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.requestRender();
  }

  get bounds(): Bounds | null { return this.cloud?.bounds ?? null; }
  get centre(): Vec3 { return this.cloud?.centre ?? [0, 0, 0]; }
  get size(): number { return this.cloud ? Math.max(diagonal(this.cloud.bounds), 1e-3) : 0.2; }

  // ---------------- cloud and mesh ----------------

  setCloud(cloud: LoadedCloud): void {
    this.clearObject();
    this.cloud = cloud;
    const geo = new THREE.BufferGeometry();
    geo.setAttribute('position', new THREE.BufferAttribute(cloud.positions, 3));
    geo.setAttribute('color', new THREE.BufferAttribute(this.colorsFor(this.colorMode), 3));
    geo.computeBoundingSphere();
    const mat = new THREE.PointsMaterial({ size: 3, sizeAttenuation: false, vertexColors: true });
    this.points = new THREE.Points(geo, mat);
    this.scene.add(this.points);
    this.raycaster.params.Points = { threshold: this.size / 150 };
    this.buildGrid();
    this.resetView();
  }

  setMesh(mesh: THREE.Mesh | null): void {
    if (this.mesh) { this.scene.remove(this.mesh); this.mesh.geometry.dispose(); }
    this.mesh = mesh;
    if (mesh) this.scene.add(mesh);
    this.requestRender();
  }

  setMeshVisible(v: boolean): void { if (this.mesh) { this.mesh.visible = v; this.requestRender(); } }
  setPointsVisible(v: boolean): void { if (this.points) { this.points.visible = v; this.requestRender(); } }
  get hasMesh(): boolean { return this.mesh !== null; }

  clearObject(): void {
    if (this.points) { this.scene.remove(this.points); this.points.geometry.dispose(); this.points = null; }
    this.setMesh(null);
    for (const key of [...this.cones.keys()]) this.removeCone(key);
    this.setGrasps(null);
    this.setHandGrasp(null);
    this.cloud = null;
    this.requestRender();
  }

  private colorsFor(mode: ColorMode): Float32Array {
    const c = this.cloud!;
    if (mode === 'height') return c.heightColors;
    if (mode === 'normal') return c.normalColors;
    const plain = new Float32Array(c.positions.length);
    for (let i = 0; i < plain.length; i += 3) { plain[i] = 0.85; plain[i + 1] = 0.86; plain[i + 2] = 0.9; }
    return plain;
  }

  setColorMode(mode: ColorMode): void {
    this.colorMode = mode;
    if (!this.points || !this.cloud) return;
    this.points.geometry.setAttribute('color', new THREE.BufferAttribute(this.colorsFor(mode), 3));
    this.requestRender();
  }

  setPointSize(px: number): void {
    if (this.points) { (this.points.material as THREE.PointsMaterial).size = px; this.requestRender(); }
  }

  private buildGrid(): void {
    this.grid.clear();
    const b = this.cloud!.bounds;
    const span = Math.max(b.max[0] - b.min[0], b.max[1] - b.min[1], 0.01);
    // Grid steps of 1-2-5 x 10^k, about 10 cells across the object's footprint x2.
    const raw = (span * 2) / 10;
    const pow = 10 ** Math.floor(Math.log10(raw));
    const step = [1, 2, 5, 10].map((m) => m * pow).find((s) => s >= raw) ?? raw;
    const cells = 20;
    const grid = new THREE.GridHelper(step * cells, cells, 0x556070, 0x30363f);
    grid.rotation.x = Math.PI / 2; // GridHelper lies in XZ; the scan frame is z-up.
    grid.position.set(0, 0, b.min[2]);
    this.grid.add(grid);
    const axes = new THREE.AxesHelper(Math.max(span, 0.02) * 0.75);
    (axes.material as THREE.Material).depthTest = false;
    axes.renderOrder = 5;
    this.grid.add(axes);
    this.requestRender();
  }

  setGridVisible(v: boolean): void { this.grid.visible = v; this.requestRender(); }

  // ---------------- views ----------------

  resetView(): void { this.setView('iso'); }

  setView(preset: ViewPreset): void {
    const c = new THREE.Vector3(...this.centre);
    // Far enough to frame the object and grippers around it (a Panda hand is 0.1 m long).
    const d = this.size * 1.6 + 0.25;
    const dirs: Record<Exclude<ViewPreset, 'camera'>, THREE.Vector3> = {
      front: new THREE.Vector3(0, -1, 0),
      side: new THREE.Vector3(1, 0, 0),
      top: new THREE.Vector3(0, -0.0001, 1),
      iso: new THREE.Vector3(1, -1.2, 0.9).normalize(),
    };
    if (preset === 'camera') {
      // A scan's frame is its camera's: look from the origin at the object. Objects
      // centred on the origin (meshes) have no camera; look down from above instead.
      const from = new THREE.Vector3(0, 0, 0);
      if (from.distanceTo(c) < this.size * 0.5) from.copy(c).add(new THREE.Vector3(0, -0.0001, d));
      this.camera.position.copy(from);
    } else {
      this.camera.position.copy(c).addScaledVector(dirs[preset], d);
    }
    this.camera.near = this.size / 500;
    this.camera.far = this.size * 200 + this.camera.position.distanceTo(c) * 4;
    this.camera.updateProjectionMatrix();
    this.controls.target.copy(c);
    this.controls.update();
    this.requestRender();
  }

  /** Direction the camera looks along (unit), for "cone from the view direction". */
  viewDirection(): Vec3 {
    const d = new THREE.Vector3();
    this.camera.getWorldDirection(d);
    return [d.x, d.y, d.z];
  }

  // ---------------- picking ----------------

  private ndc(clientX: number, clientY: number): THREE.Vector2 {
    const r = this.renderer.domElement.getBoundingClientRect();
    return new THREE.Vector2(((clientX - r.left) / r.width) * 2 - 1, -((clientY - r.top) / r.height) * 2 + 1);
  }

  /** The cloud point (or mesh surface point) under the cursor, nearest the camera. */
  pickSurface(clientX: number, clientY: number): Vec3 | null {
    this.raycaster.setFromCamera(this.ndc(clientX, clientY), this.camera);
    const targets: THREE.Object3D[] = [];
    if (this.mesh?.visible) targets.push(this.mesh);
    if (this.points?.visible) targets.push(this.points);
    const hit = this.raycaster.intersectObjects(targets, false)[0];
    return hit ? [hit.point.x, hit.point.y, hit.point.z] : null;
  }

  /** First surface hit along a ray (used to snap a hand-placed grasp). */
  castRay(origin: Vec3, dir: Vec3): Vec3 | null {
    this.raycaster.set(new THREE.Vector3(...origin), new THREE.Vector3(...dir).normalize());
    const targets: THREE.Object3D[] = [];
    if (this.mesh) targets.push(this.mesh);
    if (this.points) targets.push(this.points);
    const hits = this.raycaster.intersectObjects(targets, false);
    // Point hits are "near the ray"; the nearest along it is the surface we reach first.
    const hit = hits.sort((a, b) => a.distance - b.distance)[0];
    return hit ? [hit.point.x, hit.point.y, hit.point.z] : null;
  }

  /** The visible grasp whose wireframe passes nearest the cursor, within `px` pixels. */
  pickGrasp(clientX: number, clientY: number, px = 10): number | null {
    const s = this.drawState;
    if (!s) return null;
    const r = this.renderer.domElement.getBoundingClientRect();
    const mx = clientX - r.left, my = clientY - r.top;
    const m = new THREE.Matrix4();
    const a = new THREE.Vector3(), b = new THREE.Vector3();
    const toScreen = (v: THREE.Vector3) => {
      v.project(this.camera);
      return [((v.x + 1) / 2) * r.width, ((1 - v.y) / 2) * r.height, v.z] as const;
    };
    let best: number | null = null, bestD = px;
    const segments = gripperSegments(s.style ?? 'full');
    for (const i of s.visible) {
      const g = s.grasps[i];
      m.fromArray(poseMatrix(g.q, g.p) as number[]);
      for (const [p0, p1] of segments) {
        const s0 = toScreen(a.set(...p0).applyMatrix4(m));
        const s1 = toScreen(b.set(...p1).applyMatrix4(m));
        if (s0[2] > 1 || s1[2] > 1) continue;
        const d = segmentDistance(mx, my, s0[0], s0[1], s1[0], s1[1]);
        if (d < bestD) { bestD = d; best = i; }
      }
    }
    return best;
  }

  // ---------------- cones ----------------

  /** Show a cone solid (apex at the object centre, spanning where the gripper comes from). */
  upsertCone(key: string, cone: ConeSpec, active: boolean): void {
    let pivot = this.cones.get(key);
    if (!pivot) {
      pivot = new THREE.Object3D();
      this.cones.set(key, pivot);
      this.scene.add(pivot);
    }
    pivot.clear();
    const radius = this.size * 0.7;
    const profile = coneLatheProfile(cone.halfAngleDeg, radius).map(([x, y]) => new THREE.Vector2(x, y));
    const geo = new THREE.LatheGeometry(profile, 48);
    const color = active ? 0xffb74d : 0x64b5f6;
    const solid = new THREE.Mesh(geo, new THREE.MeshStandardMaterial({
      color, transparent: true, opacity: active ? 0.28 : 0.14, side: THREE.DoubleSide, depthWrite: false,
    }));
    solid.renderOrder = 2;
    pivot.add(solid);
    // The approach arrow: from outside toward the centre along the axis.
    const arrow = new THREE.ArrowHelper(new THREE.Vector3(0, -1, 0), new THREE.Vector3(0, radius * 1.15, 0), radius * 1.1, color, radius * 0.12, radius * 0.06);
    pivot.add(arrow);
    pivot.position.set(...this.centre);
    // Lathe +y is the opening direction; turn it onto -axis.
    pivot.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), new THREE.Vector3(...cone.axis).negate());
    if (active) this.activeConeKey = key;
    else if (this.activeConeKey === key) this.activeConeKey = null;
    this.requestRender();
  }

  removeCone(key: string): void {
    const pivot = this.cones.get(key);
    if (!pivot) return;
    if (this.gizmo.object === pivot) this.gizmo.detach();
    this.scene.remove(pivot);
    this.cones.delete(key);
    if (this.activeConeKey === key) this.activeConeKey = null;
    this.requestRender();
  }

  /** Attach the rotate gizmo to a cone (or detach with null). */
  attachGizmo(key: string | null): void {
    if (key && this.cones.has(key)) {
      this.activeConeKey = key;
      this.gizmo.setMode('rotate');
      this.gizmo.setSpace('world');
      this.gizmo.size = 1.1;
      this.gizmo.attach(this.cones.get(key)!);
    } else if (this.gizmo.object !== this.handGripper) {
      this.gizmo.detach();
    }
    this.requestRender();
  }

  private coneAxisOf(pivot: THREE.Object3D): Vec3 {
    const v = new THREE.Vector3(0, -1, 0).applyQuaternion(pivot.quaternion).normalize();
    return [v.x, v.y, v.z];
  }

  // ---------------- grasps ----------------

  setGrasps(state: GraspDrawState | null): void {
    this.drawState = state;
    for (const m of [this.graspsIn, this.graspsOut]) {
      if (!m) continue;
      this.scene.remove(m);
      m.geometry.dispose();
      (m.material as THREE.Material).dispose();
    }
    this.graspsIn = this.graspsOut = null;
    this.selection.visible = false;
    this.hover.visible = false;
    if (!state || state.visible.length === 0) { this.requestRender(); return; }
    // The highlight bars scale with the object, between 0.8 and 2 mm thick.
    const thickness = Math.max(0.0008, Math.min(0.002, this.size / 120));
    if (thickness !== this.barThickness) {
      this.barThickness = thickness;
      for (const m of [this.selection, this.hover]) { m.geometry.dispose(); m.geometry = gripperBarsGeometry(thickness); }
    }
    const ins = state.visible.filter((i) => state.inCone(i));
    const outs = state.visible.filter((i) => !state.inCone(i));
    const markOf = state.markOf ?? (() => null);
    const make = (idx: number[], colorOf: (i: number) => Rgb, material: THREE.LineBasicMaterial) => {
      const { positions, colors } = outlineBuffers(state.grasps, idx, colorOf, markOf, state.style ?? 'full');
      const geo = new THREE.BufferGeometry();
      geo.setAttribute('position', new THREE.BufferAttribute(positions, 3));
      geo.setAttribute('color', new THREE.BufferAttribute(colors, 3));
      geo.computeBoundingSphere();
      const lines = new THREE.LineSegments(geo, material);
      this.scene.add(lines);
      return lines;
    };
    if (ins.length) this.graspsIn = make(ins, state.colorOf, new THREE.LineBasicMaterial({ vertexColors: true }));
    // Out-of-cone grasps: translucent and greyed, so in-cone ones stand out.
    const greyed = (i: number): Rgb => {
      const c = state.colorOf(i);
      return [OUT_OF_CONE[0] + (c[0] - OUT_OF_CONE[0]) * 0.25, OUT_OF_CONE[1] + (c[1] - OUT_OF_CONE[1]) * 0.25, OUT_OF_CONE[2] + (c[2] - OUT_OF_CONE[2]) * 0.25];
    };
    if (outs.length) this.graspsOut = make(outs, greyed, new THREE.LineBasicMaterial({ vertexColors: true, transparent: true, opacity: 0.45, depthWrite: false }));
    this.host.dataset.gripperStyle = state.style ?? 'full';
    this.showSelection(state.selected);
  }

  /** Outline grasp i in blue (the grasp list's row under the pointer); null hides it. */
  showHover(i: number | null): void {
    const s = this.drawState;
    const g = s && i !== null ? s.grasps[i] : undefined;
    this.hover.visible = !!g;
    if (g) this.hover.matrix.fromArray(poseMatrix(g.q, g.p) as number[]);
    this.requestRender();
  }

  /** Draw calls of the last rendered frame (the grippers take one or two). */
  get drawCalls(): number { return this.renderer.info.render.calls; }

  showSelection(i: number | null): void {
    const s = this.drawState;
    if (!s || i === null || !s.grasps[i]) { this.selection.visible = false; this.requestRender(); return; }
    const g = s.grasps[i];
    this.selection.matrix.fromArray(poseMatrix(g.q, g.p) as number[]);
    this.selection.visible = true;
    this.requestRender();
  }

  // ---------------- hand-placed grasp ----------------

  setHandGrasp(pose: { q: QuatWxyz; p: Vec3 } | null, mode: 'translate' | 'rotate' = 'translate'): void {
    if (!pose) {
      this.handGripper.visible = false;
      if (this.gizmo.object === this.handGripper) this.gizmo.detach();
      this.requestRender();
      return;
    }
    this.handGripper.position.set(...pose.p);
    const [w, x, y, z] = pose.q;
    this.handGripper.quaternion.set(x, y, z, w);
    this.handGripper.visible = true;
    this.gizmo.setMode(mode);
    this.gizmo.setSpace('local');
    this.gizmo.size = 0.8;
    this.gizmo.attach(this.handGripper);
    this.requestRender();
  }

  handGrasp(): { q: QuatWxyz; p: Vec3 } | null {
    if (!this.handGripper.visible) return null;
    const p = this.handGripper.position, q = this.handGripper.quaternion;
    return { q: [q.w, q.x, q.y, q.z], p: [p.x, p.y, p.z] };
  }

  setHandGizmoMode(mode: 'translate' | 'rotate'): void {
    if (this.gizmo.object === this.handGripper) { this.gizmo.setMode(mode); this.requestRender(); }
  }

  /** Render now (tests and screenshots read pixels right after). */
  renderNow(): void { this.renderer.render(this.scene, this.camera); }
}

function segmentDistance(px: number, py: number, ax: number, ay: number, bx: number, by: number): number {
  const dx = bx - ax, dy = by - ay;
  const len2 = dx * dx + dy * dy;
  const t = len2 > 0 ? Math.max(0, Math.min(1, ((px - ax) * dx + (py - ay) * dy) / len2)) : 0;
  return Math.hypot(px - (ax + t * dx), py - (ay + t * dy));
}

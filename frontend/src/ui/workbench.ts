// The workbench: panels around the 3-D viewer. State lives here; the math lives in
// ../lib and the drawing in ../viewer.

import * as THREE from 'three';
import { OBJLoader } from 'three/examples/jsm/loaders/OBJLoader.js';
import { STLLoader } from 'three/examples/jsm/loaders/STLLoader.js';
import { PLYLoader } from 'three/examples/jsm/loaders/PLYLoader.js';
import { mergeGeometries } from 'three/examples/jsm/utils/BufferGeometryUtils.js';
import {
  Api, ApiError, isTerminal, parseJobEvent,
  type Annotation, type AnnotationLabel, type ApiGrasp, type Constraint, type GraspSet, type Job, type JobEvent, type ObjectMeta, type User,
} from '../lib/api';
import {
  axisFromSurfacePoint, clampHalfAngle, DEFAULT_HALF_ANGLE_DEG, describeCone, makeCone, parseHalfAngle,
  TOP_DOWN_AXIS, type NamedCone,
} from '../lib/cone';
import { AUTO_COMPACT_ABOVE, checkCone, filterGrasps, graspAtSurface, poseOf, resolveStyle, scoreOn, simOf, stepSelection, type GraspView, type GripperStyle, type Label, type ScoreScale } from '../lib/grasps';
import { human, rankScores, samplingSummary, setCone } from '../lib/sets';
import { actionFor, SHORTCUTS } from '../lib/keys';
import { UndoStack } from '../lib/undo';
import { METHOD_FAMILIES, methodName, REFINEMENTS, type Refinement } from '../lib/methods';
import { diagonal } from '../lib/cloud';
import { labelColor, scoreColor, simColor } from '../lib/colormap';
import { approachOf } from '../lib/cone';
import { quatFromTo, type Vec3 } from '../lib/vec';
import { parseInWorker, type LoadedCloud } from '../workers/protocol';
import { parseScale, problemField } from '../lib/forms';
import type { Id } from '../lib/api';
import { Viewer, type ColorMode, type ViewPreset } from '../viewer/viewer';
import { clear, fmt, h } from './dom';
import { GraspList } from './grasp-list';

const UPLOAD_TYPES = '.ply,.pcd,.obj,.stl,.xyz';


interface ConeEntry extends NamedCone { key: string }

/** Names the workbench gives cones after how their axis was set. */
const AUTO_CONE_NAME = /^(top-down|picked|picked point|view direction|principal axis \d)( \d+)?$/;

export class Workbench {
  private readonly viewer: Viewer;
  private readonly undo: UndoStack;
  private objects: ObjectMeta[] = [];
  private object: ObjectMeta | null = null;
  private cloud: LoadedCloud | null = null;
  private cones: ConeEntry[] = [];
  private activeCone: string | null = null;
  private graspSets: GraspSet[] = [];
  private graspSet: GraspSet | null = null;
  private grasps: GraspView[] = [];
  private annotationIds = new Map<Id, Id>();
  private visible: number[] = [];
  private selected: number | null = null;
  private minScore = 0;
  private listFilter: { label?: Label | 'none'; sim?: 'held' | 'failed' | 'none' } = {};
  private topK = 0;
  private pickMode: 'none' | 'cone' = 'none';
  private nextConeKey = 1;
  private eventSource: EventSource | null = null;
  private toastTimer = 0;
  private loadSeq = 0;

  // DOM handles
  private readonly el = {
    objectList: h('ul', { class: 'list', testid: 'object-list' }),
    uploadProgress: h('progress', { max: 1, value: 0, testid: 'upload-progress' }),
    uploadError: h('div', { class: 'error', role: 'alert', testid: 'upload-error' }),
    uploadStatus: h('div', { class: 'small muted', testid: 'upload-status' }),
    objectInfo: h('div', { class: 'small muted', testid: 'object-info' }),
    objectName: h('input', { type: 'text', id: 'object-name', testid: 'object-name', 'aria-describedby': 'object-error' }),
    objectRename: h('button', { testid: 'object-rename' }, 'Rename'),
    objectDelete: h('button', { testid: 'object-delete', title: 'Hide the object from the list; its grasp sets stay for review' }, 'Delete'),
    objectError: h('div', { class: 'error', role: 'alert', id: 'object-error', testid: 'object-error' }),
    objectTools: h('div', { testid: 'object-tools' }),
    coneList: h('ul', { class: 'list', testid: 'cone-list' }),
    coneName: h('input', { type: 'text', testid: 'cone-name', placeholder: 'name' }),
    coneSlider: h('input', { type: 'range', min: 1, max: 180, step: 1, value: DEFAULT_HALF_ANGLE_DEG, testid: 'cone-angle-slider', 'aria-label': 'half-angle in degrees' }),
    coneNumber: h('input', { type: 'number', min: 0.5, max: 180, step: 0.5, value: DEFAULT_HALF_ANGLE_DEG, id: 'cone-angle', testid: 'cone-angle' }),
    coneAxis: h('div', { class: 'small muted', testid: 'cone-axis' }),
    coneError: h('div', { class: 'error', role: 'alert', testid: 'cone-error' }),
    coneAngleError: h('div', { class: 'error', role: 'alert', id: 'cone-angle-error', testid: 'cone-angle-error' }),
    scaleError: h('div', { class: 'error', role: 'alert', id: 'upload-scale-error', testid: 'upload-scale-error' }),
    pickBtn: h('button', { testid: 'cone-pick', title: 'Click a point on the object: the gripper comes in through it' }, 'Pick point'),
    gizmoBtn: h('button', { testid: 'cone-gizmo', title: 'Turn the cone with a rotate gizmo' }, 'Rotate'),
    method: h('select', { testid: 'sample-method' }),
    n: h('input', { type: 'number', min: 1, max: 5000, step: 1, value: 200, testid: 'sample-n' }),
    refinement: h('select', { testid: 'sample-refinement' }),
    sampleBtn: h('button', { class: 'primary', testid: 'sample-run' }, 'Sample grasps'),
    cancelBtn: h('button', { testid: 'job-cancel' }, 'Cancel'),
    jobProgress: h('progress', { max: 1, value: 0, testid: 'job-progress' }),
    jobStatus: h('div', { class: 'small muted', testid: 'job-status' }),
    jobError: h('div', { class: 'error', role: 'alert', testid: 'job-error' }),
    setSelect: h('select', { testid: 'grasp-set' }),
    threshold: h('input', { type: 'range', min: 0, max: 1, step: 0.01, value: 0, testid: 'score-threshold' }),
    thresholdLabel: h('span', { class: 'small' }, '0.00'),
    topK: h('input', { type: 'number', min: 0, max: 10000, step: 1, value: 0, testid: 'top-k', title: '0 = all' }),
    graspCount: h('div', { class: 'small muted', testid: 'grasp-count' }),
    evalBtn: h('button', { testid: 'evaluate-run', title: 'Simulate every grasp of this set' }, 'Simulate set'),
    gripperStyle: h('select', { testid: 'gripper-style', title: 'The full Panda outline, or a small fork at the fingertips that keeps hundreds of grasps readable (and fast)' },
      h('option', { value: 'auto' }, `auto (compact above ${AUTO_COMPACT_ABOVE})`), h('option', { value: 'full' }, 'full outline'), h('option', { value: 'compact' }, 'compact')),
    graspColor: h('select', { id: 'grasp-color', testid: 'grasp-color' }, h('option', { value: 'score' }, 'score'), h('option', { value: 'sim' }, 'simulation'), h('option', { value: 'label' }, 'label')),
    scoreScale: h('select', { testid: 'score-scale', title: 'Methods score on their own scales; the rank in the set compares across methods' },
      h('option', { value: 'rank' }, 'rank in set (0 worst, 1 best)'), h('option', { value: 'raw' }, "method's raw score")),
    setSummary: h('div', { class: 'small muted', testid: 'set-summary' }),
    simSummary: h('div', { class: 'small muted', testid: 'sim-summary' }),
    inspector: h('div', { testid: 'inspector' }),
    hand: h('div', { testid: 'hand-panel' }),
    undoBtn: h('button', { testid: 'undo', title: 'Ctrl+Z' }, 'Undo'),
    redoBtn: h('button', { testid: 'redo', title: 'Ctrl+Shift+Z' }, 'Redo'),
    toast: h('div', { class: 'toast', testid: 'toast' }),
    viewport: h('div', { class: 'viewport', testid: 'viewport' }),
    hint: h('div', { class: 'overlay-hint' }, 'Drag: orbit · right-drag: pan · wheel: zoom to cursor · click a grasp to inspect'),
  };

  private readonly list = new GraspList({
    select: (i) => this.select(i),
    hover: (i) => this.viewer.showHover(i),
    filterChanged: (f) => { this.listFilter = f; this.applyFilter(); },
  });

  constructor(private readonly root: HTMLElement, private readonly api: Api, private readonly user: User, private readonly onLogout: () => void) {
    this.undo = new UndoStack(200, () => this.refreshUndo());
    this.buildLayout();
    this.viewer = new Viewer(this.el.viewport);
    this.viewer.onConeDrag = (key, axis) => this.previewConeAxis(key, axis);
    this.viewer.onConeDragEnd = (key, before, after) => void this.commitConeAxis(key, before, after, true);
    this.viewer.onHandGraspMoved = () => this.renderHandPanel();
    this.bindViewportEvents();
    window.addEventListener('keydown', (e) => this.onKey(e));
    window.addEventListener('hashchange', () => void this.followHash());
    void this.refreshObjects().then(() => this.followHash(true));
  }

  // ---------------- layout ----------------

  private buildLayout(): void {
    const e = this.el;
    for (const m of METHOD_FAMILIES) e.method.append(h('option', { value: m.id }, m.label));
    for (const [v, label] of REFINEMENTS) e.refinement.append(h('option', { value: v }, label));
    e.method.addEventListener('change', () => {
      e.refinement.disabled = !METHOD_FAMILIES.find((m) => m.id === e.method.value)?.refinable;
    });
    e.uploadError.hidden = true; e.coneError.hidden = true; e.jobError.hidden = true;
    e.coneAngleError.hidden = true; e.scaleError.hidden = true; e.objectError.hidden = true; e.objectTools.hidden = true;
    e.objectTools.append(
      h('div', { class: 'row' }, h('label', { for: 'object-name' }, 'Name'), e.objectName, e.objectRename, e.objectDelete),
      e.objectError);
    e.objectRename.addEventListener('click', () => void this.renameObject());
    e.objectName.addEventListener('keydown', (ev) => { if ((ev as KeyboardEvent).key === 'Enter') void this.renameObject(); });
    e.objectName.addEventListener('input', () => this.clearFieldError(e.objectName, e.objectError));
    e.objectDelete.addEventListener('click', () => void this.deleteObject());
    e.coneNumber.setAttribute('aria-describedby', 'cone-angle-error');
    e.uploadProgress.hidden = true; e.jobProgress.hidden = true; e.cancelBtn.hidden = true;

    const fileInput = h('input', { type: 'file', accept: UPLOAD_TYPES, testid: 'upload-input', hidden: true });
    fileInput.addEventListener('change', () => { const f = fileInput.files?.[0]; if (f) void this.upload(f); fileInput.value = ''; });
    const scale = h('input', { type: 'number', min: 0, step: 'any', value: 1, testid: 'upload-scale', title: 'metres per file unit', 'aria-describedby': 'upload-scale-error' }) as HTMLInputElement;
    scale.addEventListener('input', () => this.clearFieldError(scale, e.scaleError));
    this.uploadScale = scale;
    const drop = h('div', { class: 'drop', testid: 'drop-zone', tabindex: 0 }, 'Drop a scan here (PLY, PCD, OBJ, STL, XYZ) or click to choose');
    drop.addEventListener('click', () => fileInput.click());
    drop.addEventListener('keydown', (ev) => { if ((ev as KeyboardEvent).key === 'Enter') fileInput.click(); });
    drop.addEventListener('dragover', (ev) => { ev.preventDefault(); drop.classList.add('over'); });
    drop.addEventListener('dragleave', () => drop.classList.remove('over'));
    drop.addEventListener('drop', (ev) => {
      ev.preventDefault(); drop.classList.remove('over');
      const f = (ev as DragEvent).dataTransfer?.files?.[0];
      if (f) void this.upload(f);
    });
    // Dropping anywhere on the page works too; the browser must not navigate to the file.
    window.addEventListener('dragover', (ev) => ev.preventDefault());
    window.addEventListener('drop', (ev) => {
      ev.preventDefault();
      const f = ev.dataTransfer?.files?.[0];
      if (f && !drop.contains(ev.target as Node)) void this.upload(f);
    });

    const viewBtns = (['front', 'top', 'side', 'camera'] as ViewPreset[]).map((v) =>
      h('button', { testid: `view-${v}`, onclick: () => this.viewer.setView(v) }, v[0].toUpperCase() + v.slice(1)));
    const reset = h('button', { testid: 'view-reset', title: 'r', onclick: () => this.viewer.resetView() }, 'Reset');
    const spin = h('button', { testid: 'view-spin', title: 'Turn the view around the object', 'aria-pressed': 'false' }, 'Spin');
    spin.addEventListener('click', () => {
      const on = !this.viewer.spinning;
      this.viewer.setSpinning(on);
      spin.classList.toggle('on', on);
      spin.setAttribute('aria-pressed', String(on));
    });
    e.viewport.append(h('div', { class: 'viewbar' }, ...viewBtns, reset, spin), e.hint);

    const colorSel = h('select', { testid: 'color-mode' },
      h('option', { value: 'height' }, 'height'), h('option', { value: 'normal' }, 'normal'), h('option', { value: 'plain' }, 'plain'));
    colorSel.addEventListener('change', () => this.viewer.setColorMode(colorSel.value as ColorMode));
    const size = h('input', { type: 'range', min: 1, max: 12, step: 0.5, value: 3, testid: 'point-size' });
    this.pointSize = size;
    size.addEventListener('input', () => this.viewer.setPointSize(Number(size.value)));
    const gridToggle = h('input', { type: 'checkbox', checked: true, testid: 'grid-toggle' });
    gridToggle.addEventListener('change', () => this.viewer.setGridVisible(gridToggle.checked));
    const meshToggle = h('input', { type: 'checkbox', checked: true, testid: 'mesh-toggle' });
    meshToggle.addEventListener('change', () => this.viewer.setMeshVisible(meshToggle.checked));
    const pointsToggle = h('input', { type: 'checkbox', checked: true, testid: 'points-toggle' });
    pointsToggle.addEventListener('change', () => this.viewer.setPointsVisible(pointsToggle.checked));

    e.coneSlider.addEventListener('input', () => { e.coneNumber.value = e.coneSlider.value; this.previewHalfAngle(Number(e.coneSlider.value)); });
    e.coneSlider.addEventListener('change', () => void this.commitHalfAngle(e.coneSlider.value));
    e.coneNumber.addEventListener('change', () => void this.commitHalfAngle(e.coneNumber.value));
    e.coneName.addEventListener('change', () => void this.renameCone(e.coneName.value));
    e.pickBtn.addEventListener('click', () => this.setPickMode(this.pickMode === 'cone' ? 'none' : 'cone'));
    e.gizmoBtn.addEventListener('click', () => this.toggleGizmo());

    e.sampleBtn.addEventListener('click', () => void this.sample());
    e.cancelBtn.addEventListener('click', () => void this.cancelJob());
    e.evalBtn.addEventListener('click', () => void this.evaluate());
    e.setSelect.addEventListener('change', () => void this.loadGraspSet(this.graspSets.find((g) => String(g.id) === e.setSelect.value)?.id ?? null));
    e.threshold.addEventListener('input', () => { this.minScore = Number(e.threshold.value); this.applyFilter(); });
    e.topK.addEventListener('change', () => { this.topK = Math.max(0, Math.floor(Number(e.topK.value) || 0)); this.applyFilter(); });
    e.graspColor.addEventListener('change', () => this.applyFilter());
    e.gripperStyle.addEventListener('change', () => this.applyFilter());
    e.scoreScale.addEventListener('change', () => this.applyFilter());
    e.undoBtn.addEventListener('click', () => void this.doUndo());
    e.redoBtn.addEventListener('click', () => void this.doRedo());

    // Sections fold; the running job and the current set's summary stay in view above them.
    const panel = (title: string, key: string, ...children: (Node | string | null)[]) => {
      const d = h('details', { class: 'panel', open: true, testid: `panel-${key}` }, h('summary', {}, h('h2', {}, title)), ...children);
      return d;
    };
    // Every input gets a label tied to it (for=id).
    const field = (label: string, input: HTMLElement, ...after: (Node | string)[]) => {
      if (!input.id) input.id = `f-${input.dataset.testid ?? label.toLowerCase().replace(/\W+/g, '-')}`;
      return h('div', { class: 'row' }, h('label', { for: input.id }, label), ...(input instanceof HTMLInputElement && input.type === 'range' ? [h('div', { class: 'grow' }, input)] : [input]), ...after);
    };
    const status = h('div', { class: 'status-strip', testid: 'status-strip', 'aria-live': 'polite' },
      e.jobProgress, h('div', { class: 'row' }, h('div', { class: 'grow' }, e.jobStatus), e.cancelBtn), e.jobError,
      e.setSummary, e.graspCount, e.simSummary);
    const sidebar = h('aside', { class: 'sidebar', 'aria-label': 'Objects, cones, sampling and grasps' },
      status,
      panel('Objects', 'objects',
        drop, fileInput,
        field('Scale', scale, h('span', { class: 'small muted' }, 'm per unit')),
        e.scaleError,
        e.uploadProgress, e.uploadStatus, e.uploadError,
        e.objectList, e.objectInfo, e.objectTools),
      panel('Display', 'display',
        field('Colour by', colorSel),
        field('Point size', size),
        h('div', { class: 'row' },
          h('label', { class: 'small' }, pointsToggle, ' points'),
          h('label', { class: 'small' }, meshToggle, ' mesh'),
          h('label', { class: 'small' }, gridToggle, ' grid & axes'))),
      panel('Approach cones', 'cones',
        h('div', { class: 'row' },
          h('button', { testid: 'cone-add', onclick: () => void this.addCone(TOP_DOWN_AXIS, 'top-down') }, '+ Cone'),
          h('button', { testid: 'cone-delete', onclick: () => void this.deleteCone() }, 'Delete')),
        e.coneList,
        field('Name', e.coneName),
        h('div', { class: 'row' }, h('label', { for: 'cone-angle' }, 'Half-angle'), h('div', { class: 'grow' }, e.coneSlider), e.coneNumber, '°'),
        e.coneAngleError,
        e.coneAxis,
        h('div', { class: 'row' }, e.pickBtn,
          h('button', { testid: 'cone-from-view', title: 'Approach along the current view direction', onclick: () => void this.setConeAxis(this.viewer.viewDirection(), 'view direction') }, 'From view'),
          e.gizmoBtn),
        h('div', { class: 'row' },
          h('span', { class: 'small muted' }, 'Presets'),
          h('button', { testid: 'preset-top-down', onclick: () => void this.setConeAxis(TOP_DOWN_AXIS, 'top-down') }, 'Top-down'),
          ...[0, 1, 2].map((k) => h('button', { testid: `preset-pc${k + 1}`, title: `principal axis ${k + 1} of the cloud`, onclick: () => void this.presetPca(k) }, `PC${k + 1}`))),
        e.coneError),
      panel('Sample', 'sample',
        field('Method', e.method),
        field('Grasps', e.n),
        field('Refinement', e.refinement),
        h('div', { class: 'row' }, e.sampleBtn)),
      panel('Grasps', 'grasps',
        field('Set', e.setSelect),
        field('Score scale', e.scoreScale),
        field('Min score', e.threshold, e.thresholdLabel),
        field('Colour by', e.graspColor),
        field('Grippers', e.gripperStyle),
        h('div', { class: 'legend', title: 'score 0 (red) to 1 (green) on the chosen scale; grey: outside the cone' }),
        field('Top-k', e.topK, h('span', { class: 'small muted' }, '0 = all')),
        h('div', { class: 'row' }, e.evalBtn)),
    );
    const help = panel('Shortcuts', 'shortcuts',
      h('div', { class: 'kv small' }, ...SHORTCUTS.flatMap(([k, v]) => [h('div', {}, h('kbd', {}, k)), h('div', {}, v)])));
    help.open = false;
    const inspector = h('aside', { class: 'inspector', 'aria-label': 'The selected grasp and the grasp list' },
      panel('Grasp', 'grasp', e.inspector),
      panel('Grasp list', 'list', this.list.element),
      panel('Add a grasp by hand', 'hand', e.hand),
      help);
    const topbar = h('header', { class: 'topbar' },
      h('span', { class: 'brand' }, 'capgrasp'),
      h('span', { class: 'muted', testid: 'object-title' }, ''),
      h('span', { class: 'spacer' }),
      this.dashLink,
      h('a', { href: '/api/docs', testid: 'link-api', title: 'REST API reference' }, 'API'),
      e.undoBtn, e.redoBtn,
      h('span', { class: 'muted', testid: 'user' }, this.user.username ?? ''),
      h('button', { testid: 'logout', onclick: () => void this.logout() }, 'Sign out'));
    this.root.replaceChildren(h('div', { class: 'layout' }, topbar, sidebar, e.viewport, inspector), e.toast);
    this.renderInspector();
    this.renderHandPanel();
    this.refreshUndo();
    this.renderCones();
  }

  /** The dashboards, at the current set's review page when one is open. */
  private readonly dashLink = h('a', { href: '/dash/methods', testid: 'link-dash', title: 'Dashboards: methods, runs, review' }, 'Dashboards');

  private uploadScale!: HTMLInputElement;
  private pointSize!: HTMLInputElement;

  private setPointSize(px: number): void {
    this.pointSize.value = String(px);
    this.viewer.setPointSize(px);
  }

  private toast(msg: string): void {
    this.el.toast.textContent = msg;
    this.el.toast.classList.add('show');
    clearTimeout(this.toastTimer);
    this.toastTimer = window.setTimeout(() => this.el.toast.classList.remove('show'), 2500);
  }

  private showError(box: HTMLElement, e: unknown): void {
    box.textContent = e instanceof Error ? e.message : String(e);
    box.hidden = false;
  }

  /** A message next to a field; what was typed stays in it. */
  private showFieldError(input: HTMLElement, box: HTMLElement, e: unknown): void {
    this.showError(box, e);
    input.setAttribute('aria-invalid', 'true');
  }

  private clearFieldError(input: HTMLElement, box: HTMLElement): void {
    box.hidden = true;
    box.textContent = '';
    input.removeAttribute('aria-invalid');
  }

  private async logout(): Promise<void> {
    try { await this.api.logout(); } catch { /* the session may already be gone */ }
    this.eventSource?.close();
    this.onLogout();
  }

  // ---------------- objects ----------------

  private objectsCursor: string | null = null;

  private async refreshObjects(more = false): Promise<void> {
    try {
      const page = await this.api.objects(more ? this.objectsCursor ?? undefined : undefined);
      this.objects = more ? [...this.objects, ...(page.items ?? [])] : page.items ?? [];
      this.objectsCursor = page.next_cursor ?? null;
    } catch (e) {
      this.showError(this.el.uploadError, e);
    }
    this.renderObjects();
  }

  private renderObjects(): void {
    clear(this.el.objectList);
    for (const o of this.objects) {
      const li = h('li', { class: String(o.id) === String(this.object?.id) ? 'sel' : '', testid: 'object-item', title: String(o.id) },
        h('span', { class: 'name' }, o.name || String(o.id)),
        h('span', { class: 'small muted' }, o.format ? String(o.format).toUpperCase() : ''));
      li.addEventListener('click', () => { location.hash = `#/objects/${o.id}`; });
      this.el.objectList.append(li);
    }
    if (this.objects.length === 0) this.el.objectList.append(h('li', { class: 'muted' }, 'No objects yet: upload a scan.'));
    if (this.objectsCursor) {
      this.el.objectList.append(h('li', { class: 'muted small', testid: 'objects-more', onclick: () => void this.refreshObjects(true) }, 'Show more…'));
    }
  }

  private async followHash(initial = false): Promise<void> {
    const m = /^#\/objects\/([^/]+)(?:\/sets\/([^/]+))?/.exec(location.hash);
    if (m) {
      const [, oid, sid] = m;
      const objectId = this.objects.find((o) => String(o.id) === decodeURIComponent(oid))?.id ?? (/^\d+$/.test(oid) ? Number(oid) : decodeURIComponent(oid));
      const setId = sid ? (/^\d+$/.test(sid) ? Number(sid) : decodeURIComponent(sid)) : undefined;
      if (String(this.object?.id) !== String(objectId)) await this.loadObject(objectId, setId);
      else if (setId !== undefined && String(this.graspSet?.id) !== String(setId)) await this.loadGraspSet(setId);
    } else if (initial && this.objects.length) {
      location.hash = `#/objects/${this.objects[0].id}`;
    }
  }

  private async upload(file: File): Promise<void> {
    const e = this.el;
    e.uploadError.hidden = true;
    this.clearFieldError(this.uploadScale, e.scaleError);
    let scale: number;
    try { scale = parseScale(this.uploadScale.value); } catch (err) {
      e.uploadStatus.textContent = `${file.name} was not uploaded.`;
      this.showFieldError(this.uploadScale, e.scaleError, err);
      return;
    }
    e.uploadProgress.hidden = false;
    e.uploadProgress.value = 0;
    e.uploadStatus.textContent = `Uploading ${file.name} (${(file.size / 1024).toFixed(0)} KiB)…`;
    try {
      const meta = await this.api.upload(file, { name: file.name.replace(/\.[^.]+$/, ''), scale }, (f) => {
        e.uploadProgress.value = f;
        if (f >= 1) e.uploadStatus.textContent = `Processing ${file.name}…`;
      });
      e.uploadStatus.textContent = `Uploaded ${meta.name ?? file.name}.`;
      await this.refreshObjects();
      location.hash = `#/objects/${meta.id}`;
    } catch (err) {
      e.uploadStatus.textContent = `Upload of ${file.name} failed.`;
      if (err instanceof ApiError && problemField(err.problem, ['scale'])) this.showFieldError(this.uploadScale, e.scaleError, err);
      else this.showError(e.uploadError, err);
    } finally {
      e.uploadProgress.hidden = true;
    }
  }

  private async loadObject(id: Id, setId?: Id): Promise<void> {
    const seq = ++this.loadSeq;
    this.eventSource?.close();
    this.undo.clear();
    this.viewer.clearObject();
    this.cones = []; this.activeCone = null; this.grasps = []; this.graspSet = null; this.selected = null;
    this.renderCones(); this.renderInspector(); this.applyFilter();
    this.el.objectInfo.textContent = 'Loading…';
    this.el.viewport.dataset.mesh = '0';
    try {
      const [meta, buffer] = await Promise.all([this.api.object(id), this.api.cloud(id)]);
      const cloud = await parseInWorker(buffer);
      if (seq !== this.loadSeq) return;
      this.object = meta;
      this.cloud = cloud;
      this.viewer.setCloud(cloud);
      this.setPointSize(cloud.count > 300_000 ? 1.5 : cloud.count > 50_000 ? 2 : 4);
      this.el.viewport.dataset.points = String(cloud.count);
      const d = cloud.bounds;
      const scale = typeof meta.scale === 'number' ? `scale ${human(meta.scale, 6)} m per unit · ` : '';
      this.el.objectInfo.textContent = `${scale}${cloud.count.toLocaleString()} points · ${fmt((d.max[0] - d.min[0]) * 100, 1)} × ${fmt((d.max[1] - d.min[1]) * 100, 1)} × ${fmt((d.max[2] - d.min[2]) * 100, 1)} cm · parsed in ${cloud.millis.toFixed(0)} ms`;
      this.el.objectName.value = meta.name ?? '';
      this.el.objectTools.hidden = false;
      this.armDelete(false);
      (this.root.querySelector('[data-testid=object-title]') as HTMLElement).textContent = meta.name ?? meta.id;
      this.renderObjects();
      void this.loadMesh(meta, seq);
      await Promise.all([this.loadCones(), this.loadGraspSets(setId)]);
    } catch (e) {
      if (seq !== this.loadSeq) return;
      this.el.objectInfo.textContent = '';
      this.showError(this.el.uploadError, e);
    }
  }

  /** Meshes (OBJ, STL, PLY with faces) are shown shaded under the points. */
  private async loadMesh(meta: ObjectMeta, seq: number): Promise<void> {
    const fmtName = String(meta.format ?? '').toLowerCase();
    const isMesh = meta.has_mesh === true || fmtName === 'obj' || fmtName === 'stl' || (fmtName === 'ply' && meta.has_mesh !== false && Number(meta.triangle_count ?? meta.face_count ?? 0) > 0);
    if (!isMesh || !this.cloud) return;
    try {
      const res = await fetch(this.api.originalUrl(meta.id), { credentials: 'same-origin' });
      if (!res.ok) return;
      let geo: THREE.BufferGeometry | null = null;
      if (fmtName === 'obj') {
        const group = new OBJLoader().parse(await res.text());
        const geos: THREE.BufferGeometry[] = [];
        group.traverse((o) => { if ((o as THREE.Mesh).isMesh) geos.push((o as THREE.Mesh).geometry); });
        // Convex decompositions come as many objects: draw them as one mesh.
        const parts = geos.map((g) => {
          const only = new THREE.BufferGeometry();
          only.setAttribute('position', g.getAttribute('position'));
          return only;
        });
        geo = parts.length ? mergeGeometries(parts, false) : null;
      } else if (fmtName === 'stl') geo = new STLLoader().parse(await res.arrayBuffer());
      else geo = new PLYLoader().parse(await res.arrayBuffer());
      if (!geo || seq !== this.loadSeq) return;
      const scale = Number(meta.scale ?? 1) || 1;
      geo.scale(scale, scale, scale);
      geo.computeBoundingBox();
      // Draw the mesh only when it lines up with the server's cloud (same frame and units).
      const bb = geo.boundingBox!;
      const meshDiag = bb.max.distanceTo(bb.min);
      const cloudDiag = diagonal(this.cloud.bounds);
      if (!(Math.abs(meshDiag - cloudDiag) < 0.05 * cloudDiag)) return;
      geo.computeVertexNormals();
      const mesh = new THREE.Mesh(geo, new THREE.MeshStandardMaterial({ color: 0x9ea7b3, roughness: 0.7, metalness: 0.05, flatShading: false }));
      this.viewer.setMesh(mesh);
      // Small points over a shaded surface: both stay readable.
      this.setPointSize(Math.min(Number(this.pointSize.value), 2));
      this.el.viewport.dataset.mesh = '1';
    } catch {
      // A mesh that three's loaders cannot read is still shown as its points.
    }
  }

  private async renameObject(): Promise<void> {
    const o = this.object;
    const e = this.el;
    if (!o) return;
    const name = e.objectName.value.trim();
    this.clearFieldError(e.objectName, e.objectError);
    if (!name) { this.showFieldError(e.objectName, e.objectError, new Error('name must not be empty')); return; }
    if (name === o.name) return;
    try {
      const saved = await this.api.renameObject(o.id, name);
      o.name = saved.name ?? name;
      (this.root.querySelector('[data-testid=object-title]') as HTMLElement).textContent = o.name;
      const listed = this.objects.find((x) => String(x.id) === String(o.id));
      if (listed) listed.name = o.name;
      this.renderObjects();
      this.toast(`Renamed to ${o.name}`);
    } catch (err) {
      this.showFieldError(e.objectName, e.objectError, err);
    }
  }

  private deleteArmed = 0;

  /** The first click arms the button, the second (within 5 s) deletes. */
  private armDelete(on: boolean): void {
    clearTimeout(this.deleteArmed);
    this.deleteArmed = 0;
    this.el.objectDelete.textContent = on ? 'Click again to delete' : 'Delete';
    this.el.objectDelete.classList.toggle('danger', on);
    if (on) this.deleteArmed = window.setTimeout(() => this.armDelete(false), 5000);
  }

  private async deleteObject(): Promise<void> {
    const o = this.object;
    if (!o) return;
    if (!this.deleteArmed) { this.armDelete(true); return; }
    this.armDelete(false);
    try {
      await this.api.deleteObject(o.id);
      this.toast(`Deleted ${o.name}`);
      this.object = null;
      this.viewer.clearObject();
      this.el.objectTools.hidden = true;
      this.el.objectInfo.textContent = '';
      (this.root.querySelector('[data-testid=object-title]') as HTMLElement).textContent = '';
      this.cones = []; this.activeCone = null; this.graspSets = []; this.graspSet = null; this.grasps = []; this.selected = null;
      this.renderCones(); this.applyFilter(); this.renderInspector();
      clear(this.el.setSelect);
      await this.refreshObjects();
      location.hash = this.objects.length ? `#/objects/${this.objects[0].id}` : '#/';
    } catch (err) {
      this.showError(this.el.objectError, err);
    }
  }

  // ---------------- cones ----------------

  private cone(key: string | null = this.activeCone): ConeEntry | undefined {
    return this.cones.find((c) => c.key === key);
  }

  private async loadCones(): Promise<void> {
    if (!this.object) return;
    try {
      const page = await this.api.constraints(this.object.id);
      this.cones = (page.items ?? []).map((c) => this.entryFrom(c));
      this.activeCone = this.cones[0]?.key ?? null;
    } catch (e) {
      this.showError(this.el.coneError, e);
    }
    this.renderCones();
  }

  private entryFrom(c: Constraint): ConeEntry {
    return { key: `c${this.nextConeKey++}`, id: c.id, name: c.name, axis: c.axis, halfAngleDeg: c.half_angle_deg };
  }

  private renderCones(): void {
    const e = this.el;
    clear(e.coneList);
    for (const c of this.cones) {
      const li = h('li', { class: c.key === this.activeCone ? 'sel' : '', testid: 'cone-item' },
        h('span', { class: 'name' }, c.name), h('span', { class: 'small muted' }, `±${Math.round(c.halfAngleDeg)}°`));
      li.addEventListener('click', () => { this.activeCone = c.key; this.renderCones(); this.applyFilter(); });
      e.coneList.append(li);
    }
    if (!this.cones.length) e.coneList.append(h('li', { class: 'muted small' }, 'No cone: sampling is unconstrained.'));
    const active = this.cone();
    for (const el of [e.coneName, e.coneSlider, e.coneNumber, e.pickBtn, e.gizmoBtn]) (el as HTMLInputElement).disabled = !active;
    if (active) {
      e.coneName.value = active.name;
      e.coneSlider.value = String(Math.round(active.halfAngleDeg));
      e.coneNumber.value = String(active.halfAngleDeg);
      e.coneAxis.textContent = `axis ${describeCone(active)} (approach direction)`;
    } else {
      e.coneName.value = '';
      e.coneAxis.textContent = '';
    }
    // Viewer: every cone drawn, the active one highlighted.
    const keys = new Set(this.cones.map((c) => c.key));
    for (const c of this.cones) this.viewer.upsertCone(c.key, c, c.key === this.activeCone);
    this.knownConeKeys.forEach((k) => { if (!keys.has(k)) this.viewer.removeCone(k); });
    this.knownConeKeys = keys;
    if (this.gizmoOn) this.viewer.attachGizmo(this.activeCone);
    e.gizmoBtn.classList.toggle('on', this.gizmoOn);
  }
  private knownConeKeys = new Set<string>();
  private gizmoOn = false;

  private toggleGizmo(): void {
    this.gizmoOn = !this.gizmoOn;
    this.viewer.attachGizmo(this.gizmoOn ? this.activeCone : null);
    this.el.gizmoBtn.classList.toggle('on', this.gizmoOn);
  }

  private async addCone(axis: Vec3, name: string): Promise<ConeEntry | undefined> {
    if (!this.object) { this.toast('Load an object first.'); return; }
    this.el.coneError.hidden = true;
    const spec = makeCone(axis, DEFAULT_HALF_ANGLE_DEG);
    const unique = this.uniqueName(name);
    try {
      const saved = await this.api.createConstraint({ object_id: this.object.id, name: unique, axis: spec.axis, half_angle_deg: spec.halfAngleDeg });
      const entry = this.entryFrom({ ...saved, name: saved.name ?? unique, axis: saved.axis ?? spec.axis, half_angle_deg: saved.half_angle_deg ?? spec.halfAngleDeg });
      this.cones.push(entry);
      this.activeCone = entry.key;
      this.renderCones();
      this.applyFilter();
      return entry;
    } catch (e) {
      this.showError(this.el.coneError, e);
      return undefined;
    }
  }

  private uniqueName(base: string): string {
    const names = new Set(this.cones.map((c) => c.name));
    if (!names.has(base)) return base;
    for (let i = 2; ; i++) if (!names.has(`${base} ${i}`)) return `${base} ${i}`;
  }

  private async deleteCone(): Promise<void> {
    const c = this.cone();
    if (!c) return;
    try {
      if (c.id) await this.api.deleteConstraint(c.id);
      this.cones = this.cones.filter((x) => x !== c);
      this.activeCone = this.cones[0]?.key ?? null;
      this.renderCones();
      this.applyFilter();
    } catch (e) {
      this.showError(this.el.coneError, e);
    }
  }

  /** Save a cone's current fields; used by edits and their undo/redo. */
  private async saveCone(key: string, patch: { axis?: Vec3; halfAngleDeg?: number; name?: string }): Promise<void> {
    const c = this.cone(key);
    if (!c) return;
    if (c.id) {
      await this.api.updateConstraint(c.id, {
        ...(patch.axis ? { axis: patch.axis } : {}),
        ...(patch.halfAngleDeg !== undefined ? { half_angle_deg: patch.halfAngleDeg } : {}),
        ...(patch.name !== undefined ? { name: patch.name } : {}),
      });
    }
    if (patch.axis) c.axis = patch.axis;
    if (patch.halfAngleDeg !== undefined) c.halfAngleDeg = patch.halfAngleDeg;
    if (patch.name !== undefined) c.name = patch.name;
    if (key === this.activeCone || !this.activeCone) this.activeCone = key;
    this.renderCones();
    this.applyFilter();
  }

  private async editCone(key: string, label: string, before: Partial<NamedCone>, after: Partial<NamedCone>, alreadyApplied = false): Promise<void> {
    this.el.coneError.hidden = true;
    this.clearFieldError(this.el.coneNumber, this.el.coneAngleError);
    const cmd = {
      label,
      apply: () => this.saveCone(key, after),
      revert: () => this.saveCone(key, before),
    };
    try {
      if (alreadyApplied) { await cmd.apply(); this.undo.record(cmd); } else await this.undo.run(cmd);
    } catch (e) {
      if (after.halfAngleDeg !== undefined && (!(e instanceof ApiError) || problemField(e.problem, ['half_angle_deg', 'half-angle', 'half_angle']))) {
        // The typed value stays in the field, with the server's words under it.
        this.showFieldError(this.el.coneNumber, this.el.coneAngleError, e);
        return;
      }
      this.showError(this.el.coneError, e);
      this.renderCones();
    }
  }

  private previewHalfAngle(v: number): void {
    const c = this.cone();
    if (!c) return;
    this.viewer.upsertCone(c.key, { axis: c.axis, halfAngleDeg: clampHalfAngle(v) }, true);
    this.applyFilter({ axis: c.axis, halfAngleDeg: clampHalfAngle(v) });
  }

  private async commitHalfAngle(text: string): Promise<void> {
    const c = this.cone();
    if (!c) return;
    let v: number;
    try { v = parseHalfAngle(text); } catch (e) {
      // Out of range is a message next to the field, not a clamped value.
      this.el.coneNumber.value = String(text);
      this.showFieldError(this.el.coneNumber, this.el.coneAngleError, e);
      return;
    }
    this.clearFieldError(this.el.coneNumber, this.el.coneAngleError);
    if (v === c.halfAngleDeg) { this.renderCones(); return; }
    await this.editCone(c.key, `half-angle ${fmt(c.halfAngleDeg, 1)}° → ${fmt(v, 1)}°`, { halfAngleDeg: c.halfAngleDeg }, { halfAngleDeg: v });
  }

  private async renameCone(name: string): Promise<void> {
    const c = this.cone();
    const n = name.trim();
    if (!c || !n || n === c.name) { this.renderCones(); return; }
    await this.editCone(c.key, `rename cone to ${n}`, { name: c.name }, { name: n });
  }

  private async setConeAxis(axis: Vec3, why: string): Promise<void> {
    let spec;
    try { spec = makeCone(axis, DEFAULT_HALF_ANGLE_DEG); } catch (e) { this.showError(this.el.coneError, e); return; }
    const c = this.cone();
    if (!c) { await this.addCone(spec.axis, why); return; }
    // A cone still named after how its axis was set is renamed with the new axis; a
    // name a user gave it stays.
    if (AUTO_CONE_NAME.test(c.name)) {
      const name = c.name.replace(/ \d+$/, '') === why ? c.name : this.uniqueName(why);
      await this.editCone(c.key, `cone axis: ${why}`, { axis: c.axis, name: c.name }, { axis: spec.axis, name });
    } else {
      await this.editCone(c.key, `cone axis: ${why}`, { axis: c.axis }, { axis: spec.axis });
    }
  }

  private async presetPca(k: number): Promise<void> {
    const pca = this.cloud?.pca;
    if (!pca) { this.toast('The cloud has too few points for principal axes.'); return; }
    // Approach from above along the axis: of +-PC, take the one pointing downward.
    let axis = pca.axes[k];
    if (axis[2] > 0) axis = [-axis[0], -axis[1], -axis[2]];
    await this.setConeAxis(axis, `principal axis ${k + 1}`);
  }

  private previewConeAxis(key: string, axis: Vec3): void {
    const c = this.cone(key);
    if (!c) return;
    this.el.coneAxis.textContent = `axis ${describeCone({ axis, halfAngleDeg: c.halfAngleDeg })} (dragging)`;
    this.applyFilter({ axis, halfAngleDeg: c.halfAngleDeg });
  }

  private async commitConeAxis(key: string, before: Vec3, after: Vec3, fromGizmo: boolean): Promise<void> {
    await this.editCone(key, 'turn cone', { axis: before }, { axis: after }, fromGizmo);
  }

  private setPickMode(mode: 'none' | 'cone'): void {
    this.pickMode = mode;
    this.el.pickBtn.classList.toggle('on', mode === 'cone');
    this.el.viewport.style.cursor = mode === 'cone' ? 'crosshair' : '';
  }

  // ---------------- viewport interaction ----------------

  private bindViewportEvents(): void {
    const canvas = this.viewer.renderer.domElement;
    let down: { x: number; y: number } | null = null;
    canvas.addEventListener('pointerdown', (e) => { down = { x: e.clientX, y: e.clientY }; });
    canvas.addEventListener('pointerup', (e) => {
      // A click, not the end of an orbit drag.
      if (!down || Math.hypot(e.clientX - down.x, e.clientY - down.y) > 4 || e.button !== 0) return;
      if (this.viewer.gizmo.dragging) return;
      down = null;
      if (this.pickMode === 'cone') {
        const p = this.viewer.pickSurface(e.clientX, e.clientY);
        if (!p) { this.toast('No point under the cursor: click on the object.'); return; }
        this.setPickMode('none');
        try {
          const axis = axisFromSurfacePoint(this.viewer.centre, p);
          void (this.cone() ? this.setConeAxis(axis, 'picked point') : this.addCone(axis, 'picked'));
        } catch (err) { this.showError(this.el.coneError, err); }
        return;
      }
      const gi = this.viewer.pickGrasp(e.clientX, e.clientY);
      if (gi !== null) this.select(gi);
    });
  }

  private onKey(e: KeyboardEvent): void {
    const a = actionFor({ key: e.key, ctrlKey: e.ctrlKey, metaKey: e.metaKey, shiftKey: e.shiftKey, altKey: e.altKey, targetTag: (e.target as HTMLElement)?.tagName });
    if (!a) return;
    e.preventDefault();
    switch (a.kind) {
      case 'label': if (this.selected !== null) void this.annotate(a.label); break;
      case 'step': this.select(stepSelection(this.visible, this.selected, a.delta)); break;
      case 'undo': void this.doUndo(); break;
      case 'redo': void this.doRedo(); break;
      case 'reset-view': this.viewer.resetView(); break;
      case 'deselect': this.select(null); this.setPickMode('none'); break;
    }
  }

  private async doUndo(): Promise<void> {
    try { const l = await this.undo.undo(); if (l) this.toast(`Undone: ${l}`); } catch (e) { this.toast(`Undo failed: ${(e as Error).message}`); }
  }
  private async doRedo(): Promise<void> {
    try { const l = await this.undo.redo(); if (l) this.toast(`Redone: ${l}`); } catch (e) { this.toast(`Redo failed: ${(e as Error).message}`); }
  }

  private refreshUndo(): void {
    this.el.undoBtn.disabled = !this.undo.canUndo;
    this.el.redoBtn.disabled = !this.undo.canRedo;
    this.el.undoBtn.title = this.undo.undoLabel ? `Undo ${this.undo.undoLabel} (Ctrl+Z)` : 'Nothing to undo';
    this.el.redoBtn.title = this.undo.redoLabel ? `Redo ${this.undo.redoLabel} (Ctrl+Shift+Z)` : 'Nothing to redo';
  }

  // ---------------- sampling and jobs ----------------

  private async sample(): Promise<void> {
    if (!this.object) { this.toast('Load an object first.'); return; }
    const e = this.el;
    e.jobError.hidden = true;
    const n = Math.floor(Number(e.n.value));
    if (!(n >= 1 && n <= 5000)) { this.showError(e.jobError, new Error('Number of grasps must be a whole number from 1 to 5000.')); return; }
    const c = this.cone();
    try {
      const job = await this.api.enqueueSample({
        object_id: this.object.id,
        method: methodName(e.method.value, e.refinement.value as Refinement),
        n,
        // A saved cone is named by id: the set then refers to it and keeps a snapshot.
        ...(c?.id !== undefined && c.id !== null ? { constraint_id: c.id } : c ? { constraint: { axis: c.axis, half_angle_deg: c.halfAngleDeg } } : {}),
      });
      this.followJob(job, 'Sampling', (result) => {
        const id = (result?.grasp_set_id ?? result?.grasp_set) as Id | undefined;
        void this.loadGraspSets(id);
      });
    } catch (err) {
      this.showError(e.jobError, err);
    }
  }

  private async evaluate(): Promise<void> {
    if (!this.graspSet) { this.toast('Choose a grasp set first.'); return; }
    this.el.jobError.hidden = true;
    const setId = this.graspSet.id;
    try {
      const job = await this.api.enqueueEvaluate(setId);
      this.followJob(job, 'Simulating', () => void this.loadGraspSet(setId));
    } catch (err) {
      this.showError(this.el.jobError, err);
    }
  }

  private currentJob: Job | null = null;

  /** Live progress over SSE; falls back to polling if the stream drops for good. */
  private followJob(job: Job, verb: string, onSuccess: (result: Record<string, unknown> | null | undefined) => void): void {
    const e = this.el;
    this.eventSource?.close();
    this.currentJob = job;
    e.jobProgress.hidden = false; e.cancelBtn.hidden = false;
    e.jobProgress.value = job.progress ?? 0;
    e.jobStatus.textContent = `${verb}: ${job.status}`;
    e.sampleBtn.disabled = true; e.evalBtn.disabled = true;
    let finished = false;
    const finish = (ev: JobEvent) => {
      if (finished) return;
      finished = true;
      this.eventSource?.close();
      this.eventSource = null;
      this.currentJob = null;
      e.cancelBtn.hidden = true; e.jobProgress.hidden = true;
      e.sampleBtn.disabled = false; e.evalBtn.disabled = false;
      if (ev.status === 'succeeded') {
        e.jobStatus.textContent = `${verb}: done`;
        onSuccess(ev.result);
      } else {
        e.jobStatus.textContent = `${verb}: ${ev.status}`;
        if (ev.status !== 'cancelled') this.showError(e.jobError, new Error(ev.error || ev.message || `the job ${ev.status}`));
      }
    };
    const onEvent = (ev: JobEvent) => {
      if (typeof ev.progress === 'number') e.jobProgress.value = ev.progress;
      const pct = typeof ev.progress === 'number' ? ` ${Math.round(ev.progress * 100)}%` : '';
      e.jobStatus.textContent = `${verb}: ${ev.status ?? ev.event}${pct}${ev.message ? ` · ${ev.message}` : ''}`;
      if (isTerminal(ev.status)) {
        // Terminal events may omit the result; the job resource has it.
        if (ev.status === 'succeeded' && !ev.result) void this.api.job(job.id).then((j) => finish({ ...ev, result: j.result })).catch(() => finish(ev));
        else finish(ev);
      }
    };
    const es = new EventSource(this.api.jobEventsUrl(job.id), { withCredentials: true });
    this.eventSource = es;
    const kinds = ['message', 'queued', 'running', 'progress', 'cancel_requested', 'succeeded', 'failed', 'cancelled', 'dead'];
    for (const k of kinds) es.addEventListener(k, (m) => onEvent(parseJobEvent(k, (m as MessageEvent).data, (m as MessageEvent).lastEventId)));
    es.onerror = () => {
      if (finished || es.readyState !== EventSource.CLOSED) return; // the browser reconnects with Last-Event-ID
      const poll = async () => {
        if (finished) return;
        try {
          const j = await this.api.job(job.id);
          onEvent({ event: j.status, status: j.status, progress: j.progress, message: j.progress_message, error: j.last_error, result: j.result });
        } catch { /* keep trying */ }
        if (!finished) setTimeout(poll, 1000);
      };
      void poll();
    };
  }

  private async cancelJob(): Promise<void> {
    if (!this.currentJob) return;
    try { await this.api.cancelJob(this.currentJob.id); this.el.jobStatus.textContent = 'Cancelling…'; } catch (e) { this.showError(this.el.jobError, e); }
  }

  // ---------------- grasp sets ----------------

  private async loadGraspSets(select?: Id): Promise<void> {
    if (!this.object) return;
    try {
      const page = await this.api.graspSets(this.object.id);
      this.graspSets = page.items ?? [];
    } catch (e) {
      this.graspSets = [];
      this.showError(this.el.jobError, e);
    }
    const s = this.el.setSelect;
    clear(s);
    s.append(h('option', { value: '' }, this.graspSets.length ? '— choose —' : 'none yet'));
    for (const g of this.graspSets) {
      const n = g.grasp_count ?? g.grasps?.length;
      s.append(h('option', { value: String(g.id) }, `${g.method ?? 'grasps'}${n !== undefined ? ` · ${n}` : ''}${g.created_at ? ` · ${String(g.created_at).slice(5, 16).replace('T', ' ')}` : ''}`));
    }
    const pick = select ?? this.graspSets[0]?.id;
    if (pick) await this.loadGraspSet(pick);
  }

  private async loadGraspSet(id: Id | null): Promise<void> {
    this.selected = null;
    if (!id || !this.object) {
      this.graspSet = null; this.grasps = [];
      this.applyFilter(); this.renderInspector();
      return;
    }
    try {
      const gs = await this.api.graspSet(id);
      this.graspSet = gs;
      this.el.setSelect.value = String(id);
      this.grasps = (gs.grasps ?? []).map((g) => this.toView(g));
      const ranks = rankScores(this.grasps.map((g) => g.score));
      this.grasps.forEach((g, i) => { g.rank = ranks[i]; });
      await this.mergeAnnotations(gs);
      this.dashLink.setAttribute('href', `/dash/review/sets/${encodeURIComponent(String(id))}`);
      this.dashLink.title = `This set on the dashboards (review, kept ratio, success)`;
      const wanted = `#/objects/${this.object.id}/sets/${id}`;
      if (location.hash !== wanted) history.replaceState(null, '', wanted);
      this.applyFilter();
      this.renderInspector();
    } catch (e) {
      this.showError(this.el.jobError, e);
    }
  }

  private toView(g: ApiGrasp): GraspView {
    const ann = g.annotation ?? (g.annotations?.length ? [...g.annotations].sort((a, b) => Number(a.id) - Number(b.id)).at(-1)! : null);
    if (ann) this.annotationIds.set(g.id, ann.id);
    const pose = poseOf(g as Record<string, unknown>);
    const sim = simOf(g.sim_outcome ?? g.sim_success);
    return {
      id: g.id, idx: typeof g.idx === 'number' ? g.idx : undefined, q: pose.q, p: pose.p,
      score: typeof g.score === 'number' ? g.score : null,
      simSuccess: sim.success,
      simDetail: sim.detail,
      label: ann?.label ?? null,
      comment: ann?.comment || null,
    };
  }

  /** Labels live in their own resource when the set's grasps do not carry them. */
  private async mergeAnnotations(gs: GraspSet): Promise<void> {
    if ((gs.grasps ?? []).some((g) => g.annotation !== undefined || g.annotations !== undefined)) return;
    let items: Annotation[] = [];
    try {
      items = (await this.api.annotations(gs.id)).items ?? [];
    } catch {
      return; // no annotations to show is not an error for viewing grasps
    }
    // Newest annotation per grasp wins: ids grow with time.
    items.sort((a, b) => Number(a.id) - Number(b.id));
    const byGrasp = new Map<string, Annotation>();
    for (const a of items) byGrasp.set(String(a.grasp_id), a);
    for (const g of this.grasps) {
      const a = byGrasp.get(String(g.id));
      if (!a) continue;
      g.label = a.label;
      g.comment = a.comment || null;
      this.annotationIds.set(g.id, a.id);
    }
  }

  /**
   * The cone grasps are judged against: the one the set was sampled for (its snapshot,
   * whatever became of the constraint since); a preview while a cone is being edited;
   * the active cone only for sets made without one.
   */
  private judgingCone(preview?: { axis: Vec3; halfAngleDeg: number }) {
    const own = setCone(this.graspSet);
    if (own) return own;
    if (preview) return preview;
    const c = this.cone();
    return c ? { axis: c.axis, halfAngleDeg: c.halfAngleDeg } : null;
  }

  private applyFilter(preview?: { axis: Vec3; halfAngleDeg: number }): void {
    this.el.thresholdLabel.textContent = this.minScore.toFixed(2);
    const scale = this.el.scoreScale.value as ScoreScale;
    this.visible = filterGrasps(this.grasps, { minScore: this.minScore, topK: this.topK, scale, ...this.listFilter });
    const cone = this.judgingCone(preview);
    const inCone = (i: number) => {
      const check = checkCone(cone, this.grasps[i].q);
      return check ? check.inCone : true;
    };
    if (this.selected !== null && !this.visible.includes(this.selected)) this.selected = null;
    const bySim = this.el.graspColor.value === 'sim';
    const byLabel = this.el.graspColor.value === 'label';
    const colorOf = (i: number) => (bySim ? simColor(this.grasps[i].simSuccess) : byLabel ? labelColor(this.grasps[i].label) : scoreColor(scoreOn(this.grasps[i], scale) ?? 0.5));
    // Labelled grasps carry a mark in their label's colour whatever the colour mode.
    const markOf = (i: number) => { const l = this.grasps[i].label; return l ? labelColor(l) : null; };
    const style = resolveStyle(this.el.gripperStyle.value as GripperStyle | 'auto', this.visible.length);
    this.viewer.setGrasps(this.grasps.length ? { grasps: this.grasps, visible: this.visible, inCone, colorOf, markOf, style, selected: this.selected } : null);
    const nSim = this.grasps.filter((g) => g.simSuccess !== null && g.simSuccess !== undefined).length;
    const nHeld = this.grasps.filter((g) => g.simSuccess === true).length;
    this.el.simSummary.textContent = nSim ? `simulated ${nSim}: ${nHeld} held (${Math.round((100 * nHeld) / nSim)}%)` : '';
    const nIn = this.visible.filter(inCone).length;
    const own = setCone(this.graspSet);
    this.el.setSummary.textContent = this.graspSet
      ? `${samplingSummary(this.graspSet, this.grasps.length).text} · ${own ? `sampled for a ±${human(own.halfAngleDeg, 1)}° cone` : 'no cone recorded'}`
      : '';
    this.el.graspCount.textContent = this.grasps.length
      ? `${this.visible.length} of ${this.grasps.length} shown${cone ? ` · ${nIn} in cone, ${this.visible.length - nIn} outside${own ? '' : ' the active cone'}` : ''}`
      : 'No grasps loaded.';
    this.el.viewport.dataset.grasps = String(this.visible.length);
    this.list.update(this.grasps, this.visible, (i) => checkCone(cone, this.grasps[i].q)?.angleDeg ?? null, this.selected);
    this.el.evalBtn.disabled = !this.graspSet || !!this.currentJob;
  }

  // ---------------- inspection and annotation ----------------

  private select(i: number | null): void {
    this.selected = i;
    this.viewer.showSelection(i);
    this.list.setSelected(i);
    this.renderInspector();
  }

  private renderInspector(): void {
    const box = this.el.inspector;
    clear(box);
    const g = this.selected !== null ? this.grasps[this.selected] : null;
    if (!g) {
      box.append(h('div', { class: 'muted small' }, this.grasps.length ? 'Click a grasp, or press → to step through them.' : 'Sample grasps to inspect them.'));
      return;
    }
    const check = checkCone(this.judgingCone(), g.q);
    const a = approachOf(g.q);
    const sim = g.simSuccess === true ? `held the object${g.simDetail ? ` (${g.simDetail})` : ''}` : g.simSuccess === false ? `failed${g.simDetail ? ` (${g.simDetail})` : ''}` : g.simDetail ?? 'not simulated';
    const rank = this.visible.indexOf(this.selected!) + 1;
    box.append(
      h('div', { class: 'kv small', testid: 'grasp-details' },
        h('div', {}, 'Grasp'), h('div', { title: `grasp id ${g.id}`, testid: 'grasp-number' }, `#${g.idx ?? this.selected} · ${rank} of ${this.visible.length} shown`),
        h('div', {}, 'Score'), h('div', { testid: 'grasp-score', title: "the method's raw score, on its own scale" }, g.score === null ? '—' : human(g.score, 4)),
        h('div', {}, 'Rank in set'), h('div', { testid: 'grasp-rank', title: '0 = the set\'s worst score, 1 = its best' }, g.rank === null || g.rank === undefined ? '—' : fmt(g.rank, 2)),
        h('div', {}, 'Position'), h('div', {}, g.p.map((v) => fmt(v, 4)).join(', ') + ' m'),
        h('div', {}, 'Quaternion'), h('div', {}, g.q.map((v) => fmt(v, 3)).join(', ') + ' (w,x,y,z)'),
        h('div', {}, 'Approach'), h('div', {}, a.map((v) => fmt(v, 3)).join(', ')),
        h('div', {}, 'Cone angle'), h('div', { testid: 'grasp-cone' }, check ? `${fmt(check.angleDeg, 1)}° · ${check.inCone ? 'inside' : 'outside'}` : 'no cone'),
        h('div', {}, 'Simulation'), h('div', { testid: 'grasp-sim' }, sim),
        h('div', {}, 'Label'), h('div', { testid: 'grasp-label' }, g.label ? h('span', { class: `tag ${g.label}` }, g.label) : 'none'),
      ),
    );
    const comment = h('textarea', { rows: 2, placeholder: 'comment (optional)', 'aria-label': 'comment on the label', testid: 'annotation-comment', style: 'width:100%;margin-top:8px' }) as HTMLTextAreaElement;
    comment.value = g.comment ?? '';
    this.commentBox = comment;
    const btn = (label: Label, key: string) => h('button', {
      class: `${label}${g.label === label ? ' on' : ''}`, testid: `label-${label}`, title: key,
      onclick: () => void this.annotate(label),
    }, `${label} (${key})`);
    box.append(comment, h('div', { class: 'row labels' }, btn('good', 'g'), btn('bad', 'b'), btn('unsure', 'u')),
      h('div', { class: 'row' },
        h('button', { testid: 'grasp-prev', onclick: () => this.select(stepSelection(this.visible, this.selected, -1)) }, '← prev'),
        h('button', { testid: 'grasp-next', onclick: () => this.select(stepSelection(this.visible, this.selected, 1)) }, 'next →')));
  }
  private commentBox: HTMLTextAreaElement | null = null;

  private async annotate(label: Label): Promise<void> {
    if (this.selected === null) return;
    const g = this.grasps[this.selected];
    const comment = this.commentBox?.value.trim() ?? '';
    const before = { label: g.label ?? null, comment: g.comment ?? null, id: this.annotationIds.get(g.id) };
    // The list, the colours and the 3-D label marks follow the new label.
    const setLocal = (l: Label | null, c: string | null) => { g.label = l; g.comment = c; this.applyFilter(); if (this.grasps[this.selected ?? -1] === g) this.renderInspector(); };
    const cmd = {
      label: `label ${label}`,
      apply: async () => {
        const a = await this.api.annotate(g.id, label as AnnotationLabel, comment);
        this.annotationIds.set(g.id, a.id);
        setLocal(label, comment || null);
      },
      revert: async () => {
        const id = this.annotationIds.get(g.id);
        if (id) await this.api.deleteAnnotation(id);
        // Annotations are a history; the one before this becomes current again.
        if (before.id) this.annotationIds.set(g.id, before.id); else this.annotationIds.delete(g.id);
        setLocal(before.label, before.comment);
      },
    };
    try {
      await this.undo.run(cmd);
      this.toast(`Labelled ${label}`);
    } catch (e) {
      this.toast(`Could not save the label: ${(e as Error).message}`);
    }
  }

  // ---------------- hand-placed grasps ----------------

  private handMode: 'translate' | 'rotate' = 'translate';

  private renderHandPanel(): void {
    const box = this.el.hand;
    clear(box);
    const pose = this.viewer?.handGrasp();
    if (!pose) {
      box.append(h('div', { class: 'small muted' }, 'Place a gripper with a gizmo, snap it to the surface and save it with a label.'),
        h('button', { testid: 'hand-start', onclick: () => this.startHandGrasp() }, 'Place gripper'));
      return;
    }
    const check = checkCone(this.judgingCone(), pose.q);
    box.append(
      h('div', { class: 'row' },
        h('button', { class: this.handMode === 'translate' ? 'on' : '', testid: 'hand-move', onclick: () => { this.handMode = 'translate'; this.viewer.setHandGizmoMode('translate'); this.renderHandPanel(); } }, 'Move'),
        h('button', { class: this.handMode === 'rotate' ? 'on' : '', testid: 'hand-rotate', onclick: () => { this.handMode = 'rotate'; this.viewer.setHandGizmoMode('rotate'); this.renderHandPanel(); } }, 'Rotate'),
        h('button', { testid: 'hand-snap', title: 'Slide along the approach until the fingertips meet the surface', onclick: () => this.snapHandGrasp() }, 'Snap to surface')),
      h('div', { class: 'small muted' }, `at ${pose.p.map((v) => fmt(v, 3)).join(', ')}${check ? ` · cone angle ${fmt(check.angleDeg, 1)}°` : ''}`),
      h('div', { class: 'row labels' },
        ...(['good', 'bad', 'unsure'] as Label[]).map((l) => h('button', { class: l, testid: `hand-save-${l}`, onclick: () => void this.saveHandGrasp(l) }, `Save ${l}`)),
        h('button', { testid: 'hand-cancel', onclick: () => { this.viewer.setHandGrasp(null); this.renderHandPanel(); } }, 'Cancel')),
    );
  }

  private startHandGrasp(): void {
    if (!this.cloud) { this.toast('Load an object first.'); return; }
    const c = this.cone();
    const approach = c?.axis ?? TOP_DOWN_AXIS;
    const q = quatFromTo([0, 0, 1], approach);
    const centre = this.cloud.centre;
    const start = graspAtSurface(centre, approach, q);
    // Fingertips just outside the object's bounding sphere, along the way in: snapping
    // has room to slide and the gripper starts in view next to the object.
    const back = this.viewer.size * 0.5 + 0.005;
    start.p = [start.p[0] - approach[0] * back, start.p[1] - approach[1] * back, start.p[2] - approach[2] * back];
    this.viewer.setHandGrasp(start, this.handMode);
    this.renderHandPanel();
  }

  private snapHandGrasp(): void {
    const pose = this.viewer.handGrasp();
    if (!pose) return;
    const a = approachOf(pose.q);
    const hit = this.viewer.castRay(pose.p, a);
    if (!hit) { this.toast('Nothing on the object along the approach direction.'); return; }
    this.viewer.setHandGrasp(graspAtSurface(hit, a, pose.q), this.handMode);
    this.renderHandPanel();
  }

  private async saveHandGrasp(label: Label): Promise<void> {
    const pose = this.viewer.handGrasp();
    if (!pose || !this.object) return;
    try {
      const gs = await this.api.createGraspSet(this.object.id, 'manual', [pose]);
      const full = gs.grasps?.length ? gs : await this.api.graspSet(gs.id);
      const gid = full.grasps?.[0]?.id;
      if (gid) await this.api.annotate(gid, label, 'placed by hand');
      this.viewer.setHandGrasp(null);
      this.renderHandPanel();
      await this.loadGraspSets(gs.id);
      this.toast(`Saved a hand-placed grasp as ${label}`);
    } catch (e) {
      this.toast(`Could not save the grasp: ${(e as Error).message}`);
    }
  }
}



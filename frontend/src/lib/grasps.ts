// Grasps as the viewer needs them: filtering by score and top-k, poses as matrices,
// the gripper's wireframe in its own frame, and the cone check per grasp.

import { angleToAxisDeg, approachOf, type ConeSpec } from './cone';
import { quatToMatrix, normalizeQuat, type QuatWxyz, type Vec3 } from './vec';

export type Label = 'good' | 'bad' | 'unsure';

export interface GraspView {
  id: string | number;
  /** The grasp's number within its set (sampling order), the same on the dashboards. */
  idx?: number;
  q: QuatWxyz;
  p: Vec3;
  /** The method's raw score, on its own scale; null when it gave none (hand-placed grasps). */
  score: number | null;
  /** The common scale: rank of the raw score within its set in [0, 1] (see sets.ts). */
  rank?: number | null;
  /** Simulated outcome when evaluated: true = held the object. */
  simSuccess?: boolean | null;
  simDetail?: string | null;
  label?: Label | null;
  comment?: string | null;
}

export type ScoreScale = 'rank' | 'raw';

export interface GraspFilter {
  /** Lowest score kept, on `scale`. */
  minScore: number;
  /** Keep only the k best by score; 0 or less keeps all. */
  topK: number;
  /** What `minScore` is measured on: the per-set rank (default) or the raw score. */
  scale?: ScoreScale;
  /** Keep only grasps with this label ('none': unlabelled); undefined keeps all. */
  label?: Label | 'none';
  /** Keep only grasps with this simulated outcome; undefined keeps all. */
  sim?: 'held' | 'failed' | 'none';
}

/** The score a grasp is coloured and filtered by on a scale. */
export function scoreOn(g: GraspView, scale: ScoreScale): number | null {
  return scale === 'rank' ? g.rank ?? null : g.score;
}

/** Indices into `grasps` that pass the filter, best score first (unscored grasps last). */
export function filterGrasps(grasps: readonly GraspView[], f: GraspFilter): number[] {
  const idx: number[] = [];
  const scale = f.scale ?? 'raw';
  for (let i = 0; i < grasps.length; i++) {
    const g = grasps[i];
    const s = scoreOn(g, scale);
    if (s !== null && s < f.minScore) continue;
    if (f.label !== undefined && (g.label ?? 'none') !== f.label) continue;
    if (f.sim !== undefined) {
      const sim = g.simSuccess === true ? 'held' : g.simSuccess === false ? 'failed' : 'none';
      if (sim !== f.sim) continue;
    }
    idx.push(i);
  }
  idx.sort((a, b) => (grasps[b].score ?? -Infinity) - (grasps[a].score ?? -Infinity) || a - b);
  return f.topK > 0 ? idx.slice(0, f.topK) : idx;
}

/** Column-major 4x4 matrix (three.js Matrix4.fromArray order) of a grasp pose. */
export function poseMatrix(q: QuatWxyz, p: Vec3, out: Float32Array | number[] = new Float32Array(16)): Float32Array | number[] {
  const r = quatToMatrix(normalizeQuat(q) ?? [1, 0, 0, 0]);
  out[0] = r[0][0]; out[1] = r[1][0]; out[2] = r[2][0]; out[3] = 0;
  out[4] = r[0][1]; out[5] = r[1][1]; out[6] = r[2][1]; out[7] = 0;
  out[8] = r[0][2]; out[9] = r[1][2]; out[10] = r[2][2]; out[11] = 0;
  out[12] = p[0]; out[13] = p[1]; out[14] = p[2]; out[15] = 1;
  return out;
}

/**
 * Panda gripper wireframe in the gripper frame (metres): the paper's control points
 * (Eq. 4) joined as stem, crossbar and two fingers. Pairs of segment end points.
 */
export const GRIPPER_SEGMENTS: [Vec3, Vec3][] = [
  [[0, 0, 0], [0, 0, 0.0753]],
  [[-0.0527, 0, 0.0753], [0.0527, 0, 0.0753]],
  [[0.0527, 0, 0.0753], [0.0527, 0, 0.1053]],
  [[-0.0527, 0, 0.0753], [-0.0527, 0, 0.1053]],
];

/**
 * The compact gripper glyph: a small fork at the fingertips (3 cm across, 1.5 cm deep)
 * on a 2.5 cm stub along the approach. It marks where a grasp closes, from where and
 * across which direction, at a third of the outline's length, so hundreds of grasps
 * neither bury the object nor cost a software renderer its frame rate.
 */
export const COMPACT_SEGMENTS: [Vec3, Vec3][] = [
  [[0, 0, 0.0653], [0, 0, 0.0903]],
  [[-0.015, 0, 0.0903], [0.015, 0, 0.0903]],
  [[0.015, 0, 0.0903], [0.015, 0, 0.1053]],
  [[-0.015, 0, 0.0903], [-0.015, 0, 0.1053]],
];

export type GripperStyle = 'full' | 'compact';

/** Above this many shown grasps the `auto` style draws the compact glyph. */
export const AUTO_COMPACT_ABOVE = 150;

/** The style `auto` picks for `shown` grasps; an explicit style is kept. */
export function resolveStyle(style: GripperStyle | 'auto', shown: number): GripperStyle {
  if (style !== 'auto') return style;
  return shown > AUTO_COMPACT_ABOVE ? 'compact' : 'full';
}

/** The segments a style draws (and picks by). */
export function gripperSegments(style: GripperStyle): [Vec3, Vec3][] {
  return style === 'compact' ? COMPACT_SEGMENTS : GRIPPER_SEGMENTS;
}

/**
 * The mark on a labelled grasp: an X across the stem (in the plane of the approach and
 * the normal of the closing direction), in the label's colour, drawn with the outline.
 */
export function labelMarkSegments(style: GripperStyle): [Vec3, Vec3][] {
  const [z0, z1, w] = style === 'compact' ? [0.066, 0.084, 0.009] : [0.028, 0.052, 0.012];
  return [
    [[0, -w, z0], [0, w, z1]],
    [[0, w, z0], [0, -w, z1]],
  ];
}

export interface OutlineBuffers {
  /** xyz per vertex, two vertices per segment, in the scene's frame. */
  positions: Float32Array;
  /** rgb per vertex. */
  colors: Float32Array;
}

/**
 * Every outline of `indices` as ONE list of line segments: the style's segments posed
 * by each grasp in `colorOf`'s colour, plus the label mark in `markOf`'s colour where
 * it gives one. One buffer is one draw call, whatever the count.
 */
export function outlineBuffers(
  grasps: readonly GraspView[], indices: readonly number[],
  colorOf: (i: number) => readonly [number, number, number],
  markOf: (i: number) => readonly [number, number, number] | null = () => null,
  style: GripperStyle = 'full',
): OutlineBuffers {
  const segments = gripperSegments(style), mark = labelMarkSegments(style);
  const marks = indices.map(markOf);
  const nSeg = indices.length * segments.length + marks.filter((m) => m !== null).length * mark.length;
  const positions = new Float32Array(nSeg * 6), colors = new Float32Array(nSeg * 6);
  const m = new Float32Array(16);
  let o = 0;
  const put = (segs: [Vec3, Vec3][], rgb: readonly [number, number, number]) => {
    for (const seg of segs) for (const [x, y, z] of seg) {
      positions[o] = m[0] * x + m[4] * y + m[8] * z + m[12];
      positions[o + 1] = m[1] * x + m[5] * y + m[9] * z + m[13];
      positions[o + 2] = m[2] * x + m[6] * y + m[10] * z + m[14];
      colors[o] = rgb[0]; colors[o + 1] = rgb[1]; colors[o + 2] = rgb[2];
      o += 3;
    }
  };
  indices.forEach((gi, k) => {
    const g = grasps[gi];
    poseMatrix(g.q, g.p, m);
    put(segments, colorOf(gi));
    const c = marks[k];
    if (c) put(mark, c);
  });
  return { positions, colors };
}

/** Where the fingertips close: 0.105 m along the approach axis from the hand origin. */
export const GRASP_CENTER_OFFSET = 0.105;

export interface ConeCheck {
  angleDeg: number;
  inCone: boolean;
}

export function checkCone(cone: ConeSpec | null, q: QuatWxyz): ConeCheck | null {
  if (!cone) return null;
  const angleDeg = angleToAxisDeg(cone, approachOf(q));
  return { angleDeg, inCone: angleDeg <= cone.halfAngleDeg + 1e-9 };
}

/** Step the selection through the visible grasps, wrapping at the ends. */
export function stepSelection(visible: readonly number[], current: number | null, delta: number): number | null {
  if (visible.length === 0) return null;
  const at = current === null ? -1 : visible.indexOf(current);
  if (at < 0) return delta >= 0 ? visible[0] : visible[visible.length - 1];
  return visible[(((at + delta) % visible.length) + visible.length) % visible.length];
}

/** A grasp whose fingertips sit at `surfacePoint`, approaching along `approach` (unit). */
export function graspAtSurface(surfacePoint: Vec3, approach: Vec3, q: QuatWxyz): { q: QuatWxyz; p: Vec3 } {
  return {
    q,
    p: [
      surfacePoint[0] - approach[0] * GRASP_CENTER_OFFSET,
      surfacePoint[1] - approach[1] * GRASP_CENTER_OFFSET,
      surfacePoint[2] - approach[2] * GRASP_CENTER_OFFSET,
    ],
  };
}

/** A grasp's pose whichever way the server spells it: q/p, a nested pose, or columns. */
export function poseOf(g: Record<string, unknown>): { q: QuatWxyz; p: Vec3 } {
  const r = g;
  const nested = (r.pose ?? r.grasp) as { q?: QuatWxyz; p?: Vec3 } | undefined;
  const q = (r.q ?? nested?.q ?? [r.qw, r.qx, r.qy, r.qz]) as QuatWxyz;
  const p = (r.p ?? nested?.p ?? [r.px, r.py, r.pz]) as Vec3;
  return { q: q.map(Number) as QuatWxyz, p: p.map(Number) as Vec3 };
}

/** The simulated outcome: a boolean, a word, or an object with `success` and a reason. */
export function simOf(v: unknown): { success: boolean | null; detail: string | null } {
  if (v === null || v === undefined) return { success: null, detail: null };
  if (typeof v === 'boolean') return { success: v, detail: null };
  if (typeof v === 'string') return { success: /^(success|held|ok|true)$/i.test(v), detail: v };
  if (typeof v === 'object') {
    const o = v as Record<string, unknown>;
    const success = typeof o.success === 'boolean' ? o.success : typeof o.held === 'boolean' ? o.held : null;
    const detail = [o.reason, o.outcome, o.failure, o.message].find((x) => typeof x === 'string') as string | undefined;
    return { success, detail: detail ?? null };
  }
  return { success: null, detail: null };
}

export type SortKey = 'idx' | 'rank' | 'score' | 'angle' | 'sim' | 'label';

const SIM_ORDER = (g: GraspView): number => (g.simSuccess === true ? 2 : g.simSuccess === false ? 1 : 0);
const LABEL_ORDER: Record<string, number> = { good: 3, unsure: 2, bad: 1 };

/**
 * The rows of the grasp list in `key` order (descending when `desc`); missing values
 * (unscored, not simulated, unlabelled, no cone) always go last, ties by number.
 */
export function sortGrasps(
  grasps: readonly GraspView[], rows: readonly number[], key: SortKey, desc: boolean,
  angleOf: (i: number) => number | null = () => null,
): number[] {
  const value = (i: number): number | null => {
    const g = grasps[i];
    switch (key) {
      case 'idx': return g.idx ?? i;
      case 'rank': return g.rank ?? null;
      case 'score': return g.score;
      case 'angle': return angleOf(i);
      case 'sim': return g.simSuccess === null || g.simSuccess === undefined ? null : SIM_ORDER(g);
      case 'label': return g.label ? LABEL_ORDER[g.label] : null;
    }
  };
  const num = (i: number) => grasps[i].idx ?? i;
  return [...rows].sort((a, b) => {
    const va = value(a), vb = value(b);
    if (va === null && vb === null) return num(a) - num(b);
    if (va === null) return 1;
    if (vb === null) return -1;
    return (desc ? vb - va : va - vb) || num(a) - num(b);
  });
}

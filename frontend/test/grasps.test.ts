import { describe, expect, it } from 'vitest';
import { checkCone, filterGrasps, graspAtSurface, COMPACT_SEGMENTS, GRIPPER_SEGMENTS, labelMarkSegments, outlineBuffers, resolveStyle, poseMatrix, sortGrasps, stepSelection, type GraspView } from '../src/lib/grasps';
import { makeCone } from '../src/lib/cone';
import { quatFromTo, type QuatWxyz } from '../src/lib/vec';

const g = (id: string, score: number | null, q: QuatWxyz = [1, 0, 0, 0]): GraspView => ({ id, q, p: [0, 0, 0], score });

describe('filterGrasps', () => {
  const grasps = [g('a', 0.2), g('b', 0.9), g('c', 0.5), g('d', null), g('e', 0.7)];
  it('keeps scores above the threshold, best first, unscored last', () => {
    expect(filterGrasps(grasps, { minScore: 0.4, topK: 0 }).map((i) => grasps[i].id)).toEqual(['b', 'e', 'c', 'd']);
  });
  it('applies top-k after the threshold', () => {
    expect(filterGrasps(grasps, { minScore: 0, topK: 2 }).map((i) => grasps[i].id)).toEqual(['b', 'e']);
  });
  it('filters on the per-set rank when asked, whatever the raw scale', () => {
    const tiny = [g('a', 0.0001), g('b', 0.0006), g('c', 0.0003)];
    expect(filterGrasps(tiny, { minScore: 0.4, topK: 0 })).toEqual([]);
    const ranked = tiny.map((x, i) => ({ ...x, rank: [0, 1, 0.5][i] }));
    expect(filterGrasps(ranked, { minScore: 0.4, topK: 0, scale: 'rank' }).map((i) => ranked[i].id)).toEqual(['b', 'c']);
  });
  it('filters by label and by simulated outcome', () => {
    const mixed: GraspView[] = [
      { ...g('a', 0.5), label: 'good', simSuccess: true },
      { ...g('b', 0.6), label: 'bad', simSuccess: false },
      { ...g('c', 0.7) },
    ];
    expect(filterGrasps(mixed, { minScore: 0, topK: 0, label: 'good' }).map((i) => mixed[i].id)).toEqual(['a']);
    expect(filterGrasps(mixed, { minScore: 0, topK: 0, label: 'none' }).map((i) => mixed[i].id)).toEqual(['c']);
    expect(filterGrasps(mixed, { minScore: 0, topK: 0, sim: 'failed' }).map((i) => mixed[i].id)).toEqual(['b']);
    expect(filterGrasps(mixed, { minScore: 0, topK: 0, sim: 'none' }).map((i) => mixed[i].id)).toEqual(['c']);
  });
});

describe('poseMatrix', () => {
  it('is column-major with the translation last', () => {
    const m = poseMatrix([Math.SQRT1_2, 0, 0, Math.SQRT1_2], [1, 2, 3]);
    // 90 degrees about z: x -> y; first column is R[:,0] = (0, 1, 0).
    expect(m[0]).toBeCloseTo(0, 12);
    expect(m[1]).toBeCloseTo(1, 12);
    expect([m[12], m[13], m[14], m[15]]).toEqual([1, 2, 3, 1]);
  });
});

describe('checkCone', () => {
  it('reports the approach angle and membership', () => {
    const down = quatFromTo([0, 0, 1], [0, 0, -1]);
    const side = quatFromTo([0, 0, 1], [1, 0, 0]);
    const cone = makeCone([0, 0, -1], 30);
    expect(checkCone(cone, down)).toEqual({ angleDeg: 0, inCone: true });
    const s = checkCone(cone, side)!;
    expect(s.angleDeg).toBeCloseTo(90, 9);
    expect(s.inCone).toBe(false);
    expect(checkCone(null, down)).toBeNull();
  });
});

describe('stepSelection', () => {
  it('wraps around the visible list', () => {
    expect(stepSelection([4, 2, 7], null, 1)).toBe(4);
    expect(stepSelection([4, 2, 7], null, -1)).toBe(7);
    expect(stepSelection([4, 2, 7], 7, 1)).toBe(4);
    expect(stepSelection([4, 2, 7], 4, -1)).toBe(7);
    expect(stepSelection([], 3, 1)).toBeNull();
  });
});

describe('graspAtSurface', () => {
  it('puts the fingertip centre on the surface point', () => {
    const r = graspAtSurface([0, 0, 0.1], [0, 0, -1], [0, 1, 0, 0]);
    expect(r.p[2]).toBeCloseTo(0.205, 12);
  });
});

import { methodName } from '../src/lib/methods';
describe('methodName', () => {
  it('folds the refinement choice into the CAPGrasp method name', () => {
    expect(methodName('capgrasp', 'constrained')).toBe('capgrasp-cr');
    expect(methodName('capgrasp', 'unconstrained')).toBe('capgrasp-ur');
    expect(methodName('capgrasp', 'none')).toBe('capgrasp-nr');
    expect(methodName('antipodal', 'constrained')).toBe('antipodal');
  });
});

import { poseOf, simOf } from '../src/lib/grasps';
describe('server grasp shapes', () => {
  it('reads q/p, nested poses and column form', () => {
    expect(poseOf({ q: [1, 0, 0, 0], p: [1, 2, 3] })).toEqual({ q: [1, 0, 0, 0], p: [1, 2, 3] });
    expect(poseOf({ pose: { q: [0, 1, 0, 0], p: [0, 0, 1] } }).q).toEqual([0, 1, 0, 0]);
    expect(poseOf({ qw: 1, qx: 0, qy: 0, qz: 0, px: 4, py: 5, pz: 6 }).p).toEqual([4, 5, 6]);
  });
  it('reads simulated outcomes', () => {
    expect(simOf(null)).toEqual({ success: null, detail: null });
    expect(simOf(true).success).toBe(true);
    expect(simOf({ success: false, reason: 'slipped while shaking' })).toEqual({ success: false, detail: 'slipped while shaking' });
    expect(simOf('success').success).toBe(true);
  });
});

describe('sortGrasps', () => {
  const gs: GraspView[] = [
    { ...g('a', 0.2), idx: 0, rank: 0, label: 'bad', simSuccess: false },
    { ...g('b', 0.9), idx: 1, rank: 1, simSuccess: true },
    { ...g('c', null), idx: 2, rank: null, label: 'good' },
    { ...g('d', 0.5), idx: 3, rank: 0.5 },
  ];
  const ids = (rows: number[]) => rows.map((i) => gs[i].id);
  it('orders by any column, missing values last either way', () => {
    expect(ids(sortGrasps(gs, [0, 1, 2, 3], 'score', true))).toEqual(['b', 'd', 'a', 'c']);
    expect(ids(sortGrasps(gs, [0, 1, 2, 3], 'score', false))).toEqual(['a', 'd', 'b', 'c']);
    expect(ids(sortGrasps(gs, [3, 2, 1, 0], 'idx', false))).toEqual(['a', 'b', 'c', 'd']);
    expect(ids(sortGrasps(gs, [0, 1, 2, 3], 'label', true))).toEqual(['c', 'a', 'b', 'd']);
    expect(ids(sortGrasps(gs, [0, 1, 2, 3], 'sim', true))).toEqual(['b', 'a', 'c', 'd']);
    expect(ids(sortGrasps(gs, [0, 1, 2, 3], 'angle', false, (i) => [30, 10, null, 20][i]))).toEqual(['b', 'd', 'a', 'c']);
  });
});

describe('outlineBuffers', () => {
  it('poses every outline into one buffer, two vertices per segment, coloured per grasp', () => {
    const a: GraspView = { id: 'a', q: [1, 0, 0, 0], p: [1, 2, 3], score: 1 };
    // Half a turn about z: x -> -x, y -> -y.
    const b: GraspView = { id: 'b', q: [0, 0, 0, 1], p: [0, 0, 0], score: 1 };
    const grasps = [a, b];
    const { positions, colors } = outlineBuffers(grasps, [1, 0], (i) => (i === 0 ? [1, 0, 0] : [0, 0, 1]));
    const perGrasp = GRIPPER_SEGMENTS.length * 6;
    expect(positions.length).toBe(2 * perGrasp);
    // Grasp b first (the order given): the crossbar's end (0.0527, 0, 0.0753) turned.
    const [p0, p1] = GRIPPER_SEGMENTS[1];
    expect(positions[6]).toBeCloseTo(-p0[0]);
    expect(positions[9]).toBeCloseTo(-p1[0]);
    expect(positions[11]).toBeCloseTo(p1[2]);
    // Then grasp a, shifted by its position.
    expect([...positions.slice(perGrasp, perGrasp + 6)].map((v) => +v.toFixed(4))).toEqual([1, 2, 3, 1, 2, 3 + GRIPPER_SEGMENTS[0][1][2]]);
    expect([...colors.slice(0, 3)]).toEqual([0, 0, 1]);
    expect([...colors.slice(perGrasp, perGrasp + 3)]).toEqual([1, 0, 0]);
  });
  it('adds the label mark only to grasps that have one, in its own colour', () => {
    const grasps: GraspView[] = [0, 1, 2].map((i) => ({ id: i, q: [1, 0, 0, 0], p: [0, 0, 0], score: 0.5 }));
    const { positions, colors } = outlineBuffers(grasps, [0, 1, 2], () => [0.5, 0.5, 0.5], (i) => (i === 1 ? [0, 1, 0] : null));
    const LABEL_MARK_SEGMENTS = labelMarkSegments('full');
    const segs = 3 * GRIPPER_SEGMENTS.length + LABEL_MARK_SEGMENTS.length;
    expect(positions.length).toBe(segs * 6);
    // Grasp 1's mark follows its outline.
    const markAt = (GRIPPER_SEGMENTS.length * 2) * 6;
    expect([...colors.slice(markAt, markAt + 3)]).toEqual([0, 1, 0]);
    expect(positions[markAt + 1]).toBeCloseTo(LABEL_MARK_SEGMENTS[0][0][1]);
    expect([...colors.slice(markAt + LABEL_MARK_SEGMENTS.length * 6, markAt + LABEL_MARK_SEGMENTS.length * 6 + 3)]).toEqual([0.5, 0.5, 0.5]);
  });
  it('draws the compact glyph at the fingertips, a third of the outline long', () => {
    const grasps: GraspView[] = [{ id: 0, q: [1, 0, 0, 0], p: [0, 0, 0], score: 1 }];
    const { positions } = outlineBuffers(grasps, [0], () => [1, 1, 1], () => null, 'compact');
    expect(positions.length).toBe(COMPACT_SEGMENTS.length * 6);
    const length = (segs: typeof GRIPPER_SEGMENTS) => segs.reduce((s, [a, b]) => s + Math.hypot(b[0] - a[0], b[1] - a[1], b[2] - a[2]), 0);
    expect(length(COMPACT_SEGMENTS) / length(GRIPPER_SEGMENTS)).toBeLessThan(0.4);
    // It ends where the full outline's fingertips end.
    expect(Math.max(...COMPACT_SEGMENTS.flat().map((p) => p[2]))).toBeCloseTo(Math.max(...GRIPPER_SEGMENTS.flat().map((p) => p[2])));
  });
  it('auto is the full outline for a few grasps and compact for many', () => {
    expect(resolveStyle('auto', 40)).toBe('full');
    expect(resolveStyle('auto', 1000)).toBe('compact');
    expect(resolveStyle('full', 1000)).toBe('full');
    expect(resolveStyle('compact', 1)).toBe('compact');
  });
  it('is empty for no grasps', () => {
    expect(outlineBuffers([], [], () => [1, 1, 1]).positions.length).toBe(0);
  });
});

import { describe, expect, it } from 'vitest';
import { checkCone, filterGrasps, graspAtSurface, poseMatrix, sortGrasps, stepSelection, type GraspView } from '../src/lib/grasps';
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

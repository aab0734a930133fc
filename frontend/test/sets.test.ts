import { describe, expect, it } from 'vitest';
import { duration, human, percent, rankScores, samplingSummary, setCone } from '../src/lib/sets';

describe('setCone', () => {
  it('reads the snapshot the set keeps', () => {
    expect(setCone({ cone: { axis: [0, 0, -1], half_angle_deg: 30 } })).toEqual({ axis: [0, 0, -1], halfAngleDeg: 30 });
    expect(setCone({ cone: null })).toBeNull();
    expect(setCone(null)).toBeNull();
  });
});

describe('samplingSummary', () => {
  it("shows a filter baseline's sampled and discarded grasps from its own kept ratio", () => {
    const s = samplingSummary({ grasp_count: 29, params: { n: 200, kept_ratio: 0.145 } });
    expect(s.discarded).toBe(171);
    expect(s.keptRatio).toBe(0.145);
    expect(s.text).toBe('200 sampled, 171 discarded outside the cone, 29 kept (kept ratio 14.5%)');
  });
  it('says nothing was discarded when the method stores every grasp', () => {
    const s = samplingSummary({ grasp_count: 200, params: { n: 200, kept_ratio: 0.96 } });
    expect(s.discarded).toBe(0);
    expect(s.text).toBe('200 grasps · kept ratio 96%');
  });
  it('reports fewer found than requested without calling them discarded', () => {
    const s = samplingSummary({ grasp_count: 150, params: { n: 200, kept_ratio: 1 } });
    expect(s.discarded).toBe(0);
    expect(s.text).toBe('150 of 200 requested · kept ratio 100%');
  });
  it('copes with sets without params', () => {
    expect(samplingSummary({ grasp_count: 1 }).text).toBe('1 grasps');
  });
});

describe('rankScores', () => {
  it('maps each set onto 0..1 by rank, whatever the raw scale', () => {
    expect(rankScores([0.0006, 0.0001, 0.0003])).toEqual([1, 0, 0.5]);
    expect(rankScores([0.81, 0.58, 0.7])).toEqual([1, 0, 0.5]);
  });
  it('gives ties the mean of their places and leaves unscored grasps out', () => {
    expect(rankScores([0.2, null, 0.2, 0.9])).toEqual([0.25, null, 0.25, 1]);
    expect(rankScores([0.4])).toEqual([1]);
    expect(rankScores([null])).toEqual([null]);
  });
});

describe('human numbers', () => {
  it('rounds float noise away', () => {
    expect(human(29.999999999999996)).toBe('30');
    expect(human(0.145)).toBe('0.145');
    expect(human(0.00061234)).toBe('6.1e-4');
    expect(human(123.456)).toBe('123');
    expect(percent(0.145)).toBe('14.5%');
    expect(percent(1)).toBe('100%');
  });
  it('shows durations in units people read', () => {
    expect(duration(1234.5678901234567)).toBe('1.2 s');
    expect(duration(850.123)).toBe('850 ms');
    expect(duration(125000)).toBe('2 min 5 s');
  });
});

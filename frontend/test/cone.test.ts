import { describe, expect, it } from 'vitest';
import {
  angleToAxisDeg, approachOf, axisFromSurfacePoint, coneContains, coneLatheProfile, ConeError,
  makeCone, parseHalfAngle, TOP_DOWN_AXIS,
} from '../src/lib/cone';
import { quatFromTo, rotate, type Vec3 } from '../src/lib/vec';

describe('half-angle input', () => {
  it('parses text in (0, 180]', () => {
    expect(parseHalfAngle('30')).toBe(30);
    expect(parseHalfAngle(' 45.5 ')).toBe(45.5);
    expect(parseHalfAngle('0.5')).toBe(0.5);
    expect(parseHalfAngle('180')).toBe(180);
  });
  it('rejects out-of-range values instead of clamping them', () => {
    for (const bad of ['0', '-5', '200', 500]) expect(() => parseHalfAngle(bad)).toThrow(/more than 0 and at most 180/);
  });
  it('rejects what is not a number', () => {
    expect(() => parseHalfAngle('abc')).toThrow(ConeError);
    expect(() => parseHalfAngle('')).toThrow(/number of degrees/);
  });

});

describe('cone containment', () => {
  it('is the angle between approach and axis', () => {
    const c = makeCone([0, 0, -2], 30);
    expect(c.axis).toEqual([0, 0, -1]);
    expect(coneContains(c, [0, 0, -1])).toBe(true);
    const tilt = (d: number): Vec3 => [Math.sin((d * Math.PI) / 180), 0, -Math.cos((d * Math.PI) / 180)];
    expect(angleToAxisDeg(c, tilt(29.9))).toBeCloseTo(29.9, 6);
    expect(coneContains(c, tilt(29.9))).toBe(true);
    expect(coneContains(c, tilt(30.1))).toBe(false);
    expect(coneContains(makeCone([1, 0, 0], 180), [-1, 0, 0])).toBe(true);
  });
  it('rejects a zero axis', () => {
    expect(() => makeCone([0, 0, 0], 30)).toThrow(/non-zero/);
  });
  it('reads the approach direction as the gripper +z axis', () => {
    const q = quatFromTo([0, 0, 1], TOP_DOWN_AXIS);
    const a = approachOf(q);
    expect(a[2]).toBeCloseTo(-1, 12);
    const r = rotate(q, [0, 0, 1]);
    expect(r[0]).toBeCloseTo(a[0], 12);
  });
  it('makes the clicked point the way in: axis points from the point to the centre', () => {
    expect(axisFromSurfacePoint([0, 0, 0], [0, 0, 0.1])).toEqual([0, 0, -1]);
    expect(() => axisFromSurfacePoint([1, 1, 1], [1, 1, 1])).toThrow(/centre/);
  });
});

describe('cone solid profile', () => {
  it('starts at the apex and ends on the axis at the radius', () => {
    for (const a of [1, 30, 90, 135, 180]) {
      const p = coneLatheProfile(a, 2, 8);
      expect(p[0]).toEqual([0, 0]);
      expect(p.at(-1)).toEqual([0, 2]);
      // Rim lies at the half-angle from +y.
      const [x, y] = p[1];
      expect((Math.atan2(x, y) * 180) / Math.PI).toBeCloseTo(a, 6);
      expect(Math.hypot(x, y)).toBeCloseTo(2, 12);
      expect(p.every(([px]) => px >= 0)).toBe(true);
    }
  });
});

// Cone constraints on the approach direction, as in the paper and `models::Cone`:
// a unit axis and a half-angle in (0, 180] degrees. A grasp's approach direction is the
// gripper's +z axis; it satisfies the cone when its angle to the axis <= half-angle.

import { angleBetween, deg, normalize, quatToMatrix, rad, sub, type QuatWxyz, type Vec3 } from './vec';

export const MIN_HALF_ANGLE_DEG = 1;
export const MAX_HALF_ANGLE_DEG = 180;
/** The paper fixes alpha to 30 degrees for its experiments. */
export const DEFAULT_HALF_ANGLE_DEG = 30;

export interface ConeSpec {
  axis: Vec3;
  halfAngleDeg: number;
}

/** A cone kept per object; `id` is the server's once saved. */
export interface NamedCone extends ConeSpec {
  id?: string | number;
  name: string;
}

export class ConeError extends Error {}

/**
 * Parse a half-angle typed by a user. Out of range or not a number is an error with a
 * message for the field, never a substitute: the server's cones take (0, 180] degrees.
 */
export function parseHalfAngle(text: string | number): number {
  const v = typeof text === 'number' ? text : Number(String(text).trim());
  if (!Number.isFinite(v) || (typeof text === 'string' && text.trim() === '')) {
    throw new ConeError(`half-angle must be a number of degrees, more than 0 and at most ${MAX_HALF_ANGLE_DEG}`);
  }
  if (!(v > 0 && v <= MAX_HALF_ANGLE_DEG)) {
    throw new ConeError(`half-angle must be more than 0 and at most ${MAX_HALF_ANGLE_DEG} degrees, not ${v}`);
  }
  return v;
}

/** For the slider preview only, whose range is already 1..180. */
export const clampHalfAngle = (v: number): number => Math.min(MAX_HALF_ANGLE_DEG, Math.max(MIN_HALF_ANGLE_DEG, v));

export function makeCone(axis: Vec3, halfAngleDeg: number): ConeSpec {
  const unit = normalize(axis);
  if (!unit) throw new ConeError('cone axis must be a non-zero direction');
  return { axis: unit, halfAngleDeg: clampHalfAngle(halfAngleDeg) };
}

/** Approach direction (+z of the gripper frame) of a grasp with rotation q. */
export function approachOf(q: QuatWxyz): Vec3 {
  const m = quatToMatrix(q);
  return [m[0][2], m[1][2], m[2][2]];
}

/** Angle in degrees between the approach direction and the cone axis. */
export function angleToAxisDeg(cone: ConeSpec, approach: Vec3): number {
  return deg(angleBetween(approach, cone.axis));
}

export function coneContains(cone: ConeSpec, approach: Vec3): boolean {
  const a = angleToAxisDeg(cone, approach);
  return Number.isFinite(a) && a <= cone.halfAngleDeg + 1e-9;
}

/**
 * The approach direction that reaches `target` on the surface from outside, heading to
 * the object's centre: clicking a point means "come at the object through here".
 */
export function axisFromSurfacePoint(centre: Vec3, target: Vec3): Vec3 {
  const a = normalize(sub(centre, target));
  if (!a) throw new ConeError('the picked point is the object centre; pick a point on the surface');
  return a;
}

/** Top-down in the z-up world frame: the gripper moves along -z. */
export const TOP_DOWN_AXIS: Vec3 = [0, 0, -1];

/**
 * Profile for a lathe (rotated about +y) of the cone solid: apex at the origin, the
 * side ray at the half-angle out to `radius`, then the spherical cap back to the axis.
 * The solid opens toward +y; the viewer turns +y onto -axis so it spans the directions
 * the gripper comes from. Works for every half-angle up to 180 (a full sphere).
 */
export function coneLatheProfile(halfAngleDeg: number, radius: number, capSegments = 24): [number, number][] {
  const a = rad(clampHalfAngle(halfAngleDeg));
  const pts: [number, number][] = [[0, 0]];
  // Cap from the rim (angle a) to the pole (angle 0); lathe x = sin, y = cos.
  for (let i = 0; i <= capSegments; i++) {
    const t = a * (1 - i / capSegments);
    pts.push([radius * Math.sin(t), radius * Math.cos(t)]);
  }
  // three's LatheGeometry needs x >= 0 and is happiest when the pole is exactly on the axis.
  pts[pts.length - 1] = [0, radius];
  return pts.map(([x, y]) => [Math.max(0, x), y]);
}

/** Short human label for a cone, e.g. "top-down 30°". */
export function describeCone(c: ConeSpec): string {
  const f = (v: number) => (Math.abs(v) < 5e-4 ? '0' : v.toFixed(3));
  return `[${c.axis.map(f).join(', ')}] ±${Math.round(c.halfAngleDeg * 10) / 10}°`;
}

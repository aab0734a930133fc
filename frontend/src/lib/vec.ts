// Small vector helpers on plain tuples, so the logic modules need no renderer.

export type Vec3 = [number, number, number];
/** Quaternion as the server writes it: scalar first, [w, x, y, z]. */
export type QuatWxyz = [number, number, number, number];

export const dot = (a: Vec3, b: Vec3): number => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];

export const cross = (a: Vec3, b: Vec3): Vec3 => [
  a[1] * b[2] - a[2] * b[1],
  a[2] * b[0] - a[0] * b[2],
  a[0] * b[1] - a[1] * b[0],
];

export const sub = (a: Vec3, b: Vec3): Vec3 => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
export const add = (a: Vec3, b: Vec3): Vec3 => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
export const scale = (a: Vec3, s: number): Vec3 => [a[0] * s, a[1] * s, a[2] * s];
export const norm = (a: Vec3): number => Math.hypot(a[0], a[1], a[2]);

/** Unit vector, or null for a zero / non-finite input (callers must decide what that means). */
export function normalize(a: Vec3): Vec3 | null {
  const n = norm(a);
  if (!Number.isFinite(n) || n < 1e-12) return null;
  return [a[0] / n, a[1] / n, a[2] / n];
}

/** Angle in radians between two non-zero vectors; atan2 keeps it accurate near 0 and pi. */
export function angleBetween(a: Vec3, b: Vec3): number {
  return Math.atan2(norm(cross(a, b)), dot(a, b));
}

export const deg = (rad: number): number => (rad * 180) / Math.PI;
export const rad = (degrees: number): number => (degrees * Math.PI) / 180;

/** Rotate v by the unit quaternion q = [w, x, y, z]. */
export function rotate(q: QuatWxyz, v: Vec3): Vec3 {
  const [w, x, y, z] = q;
  // v' = v + 2w(u x v) + 2u x (u x v), u = (x, y, z)
  const u: Vec3 = [x, y, z];
  const t = scale(cross(u, v), 2);
  return add(add(v, scale(t, w)), cross(u, t));
}

/** Rotation matrix of q as rows [[r00, r01, r02], ...]. */
export function quatToMatrix(q: QuatWxyz): [Vec3, Vec3, Vec3] {
  const [w, x, y, z] = q;
  return [
    [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
    [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
    [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
  ];
}

export function normalizeQuat(q: QuatWxyz): QuatWxyz | null {
  const n = Math.hypot(q[0], q[1], q[2], q[3]);
  if (!Number.isFinite(n) || n < 1e-12) return null;
  return [q[0] / n, q[1] / n, q[2] / n, q[3] / n];
}

/** The shortest-arc rotation taking unit vector `from` to unit vector `to`. */
export function quatFromTo(from: Vec3, to: Vec3): QuatWxyz {
  const d = dot(from, to);
  if (d < -1 + 1e-9) {
    // Opposite vectors: rotate pi about any axis perpendicular to `from`.
    const helper: Vec3 = Math.abs(from[0]) < 0.9 ? [1, 0, 0] : [0, 1, 0];
    const axis = normalize(cross(from, helper))!;
    return [0, axis[0], axis[1], axis[2]];
  }
  const c = cross(from, to);
  return normalizeQuat([1 + d, c[0], c[1], c[2]])!;
}

// The server's cloud format and what the viewer derives from it. Runs in the cloud
// worker for big clouds and in unit tests directly.
//
// Wire format of `GET /api/v1/objects/{id}/cloud`: little-endian float32 x, y, z per
// point, nothing else (12 bytes a point).

import { symmetricEigen3 } from './pca';
import type { Vec3 } from './vec';

export class CloudFormatError extends Error {}

export interface Bounds {
  min: Vec3;
  max: Vec3;
}

export interface ParsedCloud {
  positions: Float32Array;
  count: number;
  bounds: Bounds;
  centre: Vec3;
}

const IS_LITTLE_ENDIAN = new Uint8Array(new Uint16Array([1]).buffer)[0] === 1;

export function parseCloud(buffer: ArrayBuffer): ParsedCloud {
  if (buffer.byteLength % 12 !== 0) {
    throw new CloudFormatError(`cloud buffer is ${buffer.byteLength} bytes, not a whole number of xyz float32 points (12 bytes each)`);
  }
  const count = buffer.byteLength / 12;
  let positions: Float32Array;
  if (IS_LITTLE_ENDIAN) {
    positions = new Float32Array(buffer);
  } else {
    const view = new DataView(buffer);
    positions = new Float32Array(count * 3);
    for (let i = 0; i < count * 3; i++) positions[i] = view.getFloat32(4 * i, true);
  }
  for (let i = 0; i < positions.length; i++) {
    if (!Number.isFinite(positions[i])) {
      throw new CloudFormatError(`point ${Math.floor(i / 3)} has a non-finite coordinate`);
    }
  }
  const bounds = computeBounds(positions);
  const centre: Vec3 = [
    (bounds.min[0] + bounds.max[0]) / 2,
    (bounds.min[1] + bounds.max[1]) / 2,
    (bounds.min[2] + bounds.max[2]) / 2,
  ];
  return { positions, count, bounds, centre };
}

export function computeBounds(xyz: Float32Array): Bounds {
  const min: Vec3 = [Infinity, Infinity, Infinity];
  const max: Vec3 = [-Infinity, -Infinity, -Infinity];
  for (let i = 0; i < xyz.length; i += 3) {
    for (let k = 0; k < 3; k++) {
      const v = xyz[i + k];
      if (v < min[k]) min[k] = v;
      if (v > max[k]) max[k] = v;
    }
  }
  if (xyz.length === 0) return { min: [0, 0, 0], max: [0, 0, 0] };
  return { min, max };
}

export const diagonal = (b: Bounds): number =>
  Math.hypot(b.max[0] - b.min[0], b.max[1] - b.min[1], b.max[2] - b.min[2]);

/** Encode points in the wire format (tests, and hand-made clouds). */
export function encodeCloud(points: ArrayLike<number>): ArrayBuffer {
  const buf = new ArrayBuffer(points.length * 4);
  const view = new DataView(buf);
  for (let i = 0; i < points.length; i++) view.setFloat32(4 * i, points[i], true);
  return buf;
}

/**
 * Normals by PCA over voxel neighbourhoods: points are hashed into cubic cells of about
 * `targetPerCell` points; each cell's normal is the least-variance axis of its 3x3x3
 * neighbourhood. O(n), so a million points take well under a second in the worker.
 * Normals are flipped to point away from the centre (a good guess for scanned objects).
 */
export function estimateNormals(xyz: Float32Array, bounds: Bounds, targetPerCell = 24): Float32Array {
  const n = xyz.length / 3;
  const normals = new Float32Array(xyz.length);
  if (n === 0) return normals;
  const ext: Vec3 = [bounds.max[0] - bounds.min[0], bounds.max[1] - bounds.min[1], bounds.max[2] - bounds.min[2]];
  // Surface clouds grow with area: cell edge so that cells hold ~targetPerCell points.
  const area = 2 * (ext[0] * ext[1] + ext[1] * ext[2] + ext[0] * ext[2]) || 1;
  const cell = Math.max(1e-9, Math.sqrt((area * targetPerCell) / n));
  const dims = ext.map((e) => Math.max(1, Math.floor(e / cell) + 1)) as Vec3;
  const key = (x: number, y: number, z: number) => (x * dims[1] + y) * dims[2] + z;
  const cellOf = new Int32Array(n * 3);
  // Per-cell sums of x, y, z, xx, xy, xz, yy, yz, zz and count.
  const sums = new Map<number, Float64Array>();
  for (let i = 0; i < n; i++) {
    const cx = Math.min(dims[0] - 1, Math.floor((xyz[3 * i] - bounds.min[0]) / cell));
    const cy = Math.min(dims[1] - 1, Math.floor((xyz[3 * i + 1] - bounds.min[1]) / cell));
    const cz = Math.min(dims[2] - 1, Math.floor((xyz[3 * i + 2] - bounds.min[2]) / cell));
    cellOf[3 * i] = cx; cellOf[3 * i + 1] = cy; cellOf[3 * i + 2] = cz;
    const k = key(cx, cy, cz);
    let s = sums.get(k);
    if (!s) { s = new Float64Array(10); sums.set(k, s); }
    // Coordinates relative to the bounds' corner keep the sums well conditioned.
    const x = xyz[3 * i] - bounds.min[0], y = xyz[3 * i + 1] - bounds.min[1], z = xyz[3 * i + 2] - bounds.min[2];
    s[0] += x; s[1] += y; s[2] += z;
    s[3] += x * x; s[4] += x * y; s[5] += x * z; s[6] += y * y; s[7] += y * z; s[8] += z * z; s[9] += 1;
  }
  const centre: Vec3 = [ext[0] / 2, ext[1] / 2, ext[2] / 2];
  const cellNormal = new Map<number, Vec3>();
  const acc = new Float64Array(10);
  for (const k of sums.keys()) {
    const cz = k % dims[2];
    const cy = Math.floor(k / dims[2]) % dims[1];
    const cx = Math.floor(k / (dims[1] * dims[2]));
    acc.fill(0);
    for (let dx = -1; dx <= 1; dx++) for (let dy = -1; dy <= 1; dy++) for (let dz = -1; dz <= 1; dz++) {
      const x = cx + dx, y = cy + dy, z = cz + dz;
      if (x < 0 || y < 0 || z < 0 || x >= dims[0] || y >= dims[1] || z >= dims[2]) continue;
      const s = sums.get(key(x, y, z));
      if (s) for (let j = 0; j < 10; j++) acc[j] += s[j];
    }
    const c = acc[9];
    const mx = acc[0] / c, my = acc[1] / c, mz = acc[2] / c;
    const cov = [
      [acc[3] / c - mx * mx, acc[4] / c - mx * my, acc[5] / c - mx * mz],
      [acc[4] / c - mx * my, acc[6] / c - my * my, acc[7] / c - my * mz],
      [acc[5] / c - mx * mz, acc[7] / c - my * mz, acc[8] / c - mz * mz],
    ];
    let nrm: Vec3 = symmetricEigen3(cov).vectors[2];
    const out: Vec3 = [mx - centre[0], my - centre[1], mz - centre[2]];
    if (nrm[0] * out[0] + nrm[1] * out[1] + nrm[2] * out[2] < 0) nrm = [-nrm[0], -nrm[1], -nrm[2]];
    cellNormal.set(k, nrm);
  }
  for (let i = 0; i < n; i++) {
    const nrm = cellNormal.get(key(cellOf[3 * i], cellOf[3 * i + 1], cellOf[3 * i + 2]))!;
    normals[3 * i] = nrm[0]; normals[3 * i + 1] = nrm[1]; normals[3 * i + 2] = nrm[2];
  }
  return normals;
}

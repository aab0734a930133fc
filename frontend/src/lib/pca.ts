// Principal axes of a point cloud: the cone presets use them (the paper's table-picking
// experiment used the second principal component as an approach direction).

import type { Vec3 } from './vec';

export interface PrincipalAxes {
  centroid: Vec3;
  /** Unit eigenvectors, largest variance first. */
  axes: [Vec3, Vec3, Vec3];
  /** Variances along `axes`, descending. */
  variances: [number, number, number];
}

/** Mean and covariance of xyz triples stored flat; `stride` skips points for speed on huge clouds. */
export function covariance(xyz: ArrayLike<number>, stride = 1): { centroid: Vec3; cov: number[][] } {
  const n = Math.floor(xyz.length / 3);
  if (n === 0) throw new Error('cannot compute principal axes of an empty cloud');
  let count = 0;
  let mx = 0, my = 0, mz = 0;
  for (let i = 0; i < n; i += stride) {
    mx += xyz[3 * i]; my += xyz[3 * i + 1]; mz += xyz[3 * i + 2];
    count++;
  }
  mx /= count; my /= count; mz /= count;
  let xx = 0, xy = 0, xz = 0, yy = 0, yz = 0, zz = 0;
  for (let i = 0; i < n; i += stride) {
    const dx = xyz[3 * i] - mx, dy = xyz[3 * i + 1] - my, dz = xyz[3 * i + 2] - mz;
    xx += dx * dx; xy += dx * dy; xz += dx * dz;
    yy += dy * dy; yz += dy * dz; zz += dz * dz;
  }
  const k = 1 / count;
  return {
    centroid: [mx, my, mz],
    cov: [
      [xx * k, xy * k, xz * k],
      [xy * k, yy * k, yz * k],
      [xz * k, yz * k, zz * k],
    ],
  };
}

/** Eigen-decomposition of a symmetric 3x3 matrix by cyclic Jacobi rotations. */
export function symmetricEigen3(m: number[][]): { values: [number, number, number]; vectors: [Vec3, Vec3, Vec3] } {
  const a = m.map((r) => r.slice());
  const v = [[1, 0, 0], [0, 1, 0], [0, 0, 1]];
  for (let sweep = 0; sweep < 50; sweep++) {
    const off = a[0][1] ** 2 + a[0][2] ** 2 + a[1][2] ** 2;
    if (off < 1e-30) break;
    for (const [p, q] of [[0, 1], [0, 2], [1, 2]] as const) {
      if (Math.abs(a[p][q]) < 1e-300) continue;
      const theta = (a[q][q] - a[p][p]) / (2 * a[p][q]);
      const t = Math.sign(theta || 1) / (Math.abs(theta) + Math.sqrt(theta * theta + 1));
      const c = 1 / Math.sqrt(t * t + 1);
      const s = t * c;
      for (let k = 0; k < 3; k++) {
        const akp = a[k][p], akq = a[k][q];
        a[k][p] = c * akp - s * akq;
        a[k][q] = s * akp + c * akq;
      }
      for (let k = 0; k < 3; k++) {
        const apk = a[p][k], aqk = a[q][k];
        a[p][k] = c * apk - s * aqk;
        a[q][k] = s * apk + c * aqk;
      }
      for (let k = 0; k < 3; k++) {
        const vkp = v[k][p], vkq = v[k][q];
        v[k][p] = c * vkp - s * vkq;
        v[k][q] = s * vkp + c * vkq;
      }
    }
  }
  const order = [0, 1, 2].sort((i, j) => a[j][j] - a[i][i]);
  const values = order.map((i) => a[i][i]) as [number, number, number];
  const vectors = order.map((i) => [v[0][i], v[1][i], v[2][i]] as Vec3) as [Vec3, Vec3, Vec3];
  return { values, vectors };
}

/**
 * Principal axes with a deterministic sign (the largest component of each axis is made
 * positive), so the same scan always gives the same preset directions.
 */
export function principalAxes(xyz: ArrayLike<number>, maxSamples = 200_000): PrincipalAxes {
  const n = Math.floor(xyz.length / 3);
  const stride = Math.max(1, Math.floor(n / maxSamples));
  const { centroid, cov } = covariance(xyz, stride);
  const { values, vectors } = symmetricEigen3(cov);
  const axes = vectors.map((axis) => orientAxis(axis)) as [Vec3, Vec3, Vec3];
  return { centroid, axes, variances: values.map((x) => Math.max(0, x)) as [number, number, number] };
}

function orientAxis(axis: Vec3): Vec3 {
  let best = 0;
  for (let i = 1; i < 3; i++) if (Math.abs(axis[i]) > Math.abs(axis[best]) + 1e-12) best = i;
  return axis[best] < 0 ? [-axis[0], -axis[1], -axis[2]] : axis;
}

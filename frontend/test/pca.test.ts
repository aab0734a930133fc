import { describe, expect, it } from 'vitest';
import { principalAxes, symmetricEigen3 } from '../src/lib/pca';
import { dot, normalize, type Vec3 } from '../src/lib/vec';

function lcg(seed: number) {
  let s = seed >>> 0;
  return () => ((s = (1664525 * s + 1013904223) >>> 0) / 2 ** 32);
}

describe('symmetricEigen3', () => {
  it('recovers eigenpairs of a rotated diagonal matrix', () => {
    // R diag(9, 4, 1) R^T with R a rotation about z by 30 degrees.
    const c = Math.cos(Math.PI / 6), s = Math.sin(Math.PI / 6);
    const R = [[c, -s, 0], [s, c, 0], [0, 0, 1]];
    const D = [9, 4, 1];
    const M = [0, 1, 2].map((i) => [0, 1, 2].map((j) => R[i][0] * D[0] * R[j][0] + R[i][1] * D[1] * R[j][1] + R[i][2] * D[2] * R[j][2]));
    const { values, vectors } = symmetricEigen3(M);
    expect(values[0]).toBeCloseTo(9, 10);
    expect(values[1]).toBeCloseTo(4, 10);
    expect(values[2]).toBeCloseTo(1, 10);
    expect(Math.abs(dot(vectors[0], [c, s, 0]))).toBeCloseTo(1, 10);
    expect(Math.abs(dot(vectors[2], [0, 0, 1]))).toBeCloseTo(1, 10);
    // Eigenvectors are orthonormal.
    expect(dot(vectors[0], vectors[1])).toBeCloseTo(0, 10);
  });
});

describe('principalAxes', () => {
  it('finds the long, middle and short axes of an anisotropic box of points', () => {
    const rnd = lcg(7);
    const dir0 = normalize([1, 1, 0])!, dir1 = normalize([-1, 1, 0])!, dir2: Vec3 = [0, 0, 1];
    const pts: number[] = [];
    for (let i = 0; i < 20000; i++) {
      const a = (rnd() - 0.5) * 10, b = (rnd() - 0.5) * 3, h = (rnd() - 0.5) * 0.5;
      for (let k = 0; k < 3; k++) pts.push(5 + a * dir0[k] + b * dir1[k] + h * dir2[k]);
    }
    const pa = principalAxes(new Float32Array(pts));
    expect(pa.centroid[0]).toBeCloseTo(5, 1);
    expect(Math.abs(dot(pa.axes[0], dir0))).toBeGreaterThan(0.999);
    expect(Math.abs(dot(pa.axes[1], dir1))).toBeGreaterThan(0.999);
    expect(Math.abs(dot(pa.axes[2], dir2))).toBeGreaterThan(0.999);
    expect(pa.variances[0]).toBeGreaterThan(pa.variances[1]);
    expect(pa.variances[1]).toBeGreaterThan(pa.variances[2]);
    // Deterministic sign: the largest component is positive.
    for (const ax of pa.axes) {
      const big = ax.reduce((m, v) => (Math.abs(v) > Math.abs(m) ? v : m), 0);
      expect(big).toBeGreaterThan(0);
    }
  });

  it('refuses an empty cloud with a message', () => {
    expect(() => principalAxes(new Float32Array(0))).toThrow(/empty/);
  });
});

import { describe, expect, it } from 'vitest';
import { CloudFormatError, encodeCloud, estimateNormals, parseCloud } from '../src/lib/cloud';
import { heightColors, normalColor, scoreColor, viridis } from '../src/lib/colormap';

describe('cloud wire format', () => {
  it('round-trips little-endian float32 xyz and finds bounds and centre', () => {
    const pts = [0, 0, 0, 1, 2, 3, -1, 0.5, 10];
    const c = parseCloud(encodeCloud(pts));
    expect(c.count).toBe(3);
    expect(Array.from(c.positions)).toEqual(pts);
    expect(c.bounds.min).toEqual([-1, 0, 0]);
    expect(c.bounds.max).toEqual([1, 2, 10]);
    expect(c.centre).toEqual([0, 1, 5]);
  });
  it('is little-endian on the wire', () => {
    const buf = encodeCloud([1, 0, 0]);
    // 1.0f = 0x3f800000, little-endian bytes 00 00 80 3f
    expect(Array.from(new Uint8Array(buf, 0, 4))).toEqual([0, 0, 0x80, 0x3f]);
  });
  it('rejects truncated and non-finite buffers', () => {
    expect(() => parseCloud(new ArrayBuffer(13))).toThrow(CloudFormatError);
    expect(() => parseCloud(encodeCloud([0, NaN, 0]))).toThrow(/non-finite/);
  });
  it('accepts an empty cloud', () => {
    expect(parseCloud(new ArrayBuffer(0)).count).toBe(0);
  });
});

describe('normals', () => {
  it('points outward on a sphere', () => {
    const pts: number[] = [];
    const n = 20000;
    for (let i = 0; i < n; i++) {
      // Fibonacci sphere of radius 0.05 centred at (1, 2, 3).
      const y = 1 - (2 * (i + 0.5)) / n, r = Math.sqrt(1 - y * y), t = i * Math.PI * (3 - Math.sqrt(5));
      pts.push(1 + 0.05 * r * Math.cos(t), 2 + 0.05 * y, 3 + 0.05 * r * Math.sin(t));
    }
    const c = parseCloud(encodeCloud(pts));
    const normals = estimateNormals(c.positions, c.bounds);
    let worst = 1;
    for (let i = 0; i < n; i++) {
      const d = [pts[3 * i] - 1, pts[3 * i + 1] - 2, pts[3 * i + 2] - 3].map((v) => v / 0.05);
      const cos = d[0] * normals[3 * i] + d[1] * normals[3 * i + 1] + d[2] * normals[3 * i + 2];
      worst = Math.min(worst, cos);
    }
    expect(worst).toBeGreaterThan(0.9);
  });
});

describe('colour maps', () => {
  it('maps height low to dark purple and high to yellow', () => {
    const col = heightColors(new Float32Array([0, 0, 0, 0, 0, 1, 0, 0, 0.5]));
    expect(col[0]).toBeCloseTo(viridis(0)[0], 5);
    expect(col[3 + 1]).toBeCloseTo(viridis(1)[1], 5);
    expect(col[3 + 2]).toBeLessThan(0.2); // yellow: little blue
    expect(col[2]).toBeGreaterThan(0.3); // purple: much blue
  });
  it('clamps out of range and non-finite input', () => {
    expect(viridis(-1)).toEqual(viridis(0));
    expect(viridis(2)).toEqual(viridis(1));
    expect(viridis(NaN)).toEqual(viridis(0));
    expect(scoreColor(1)[1]).toBeGreaterThan(scoreColor(1)[0]); // green at 1
    expect(scoreColor(0)[0]).toBeGreaterThan(scoreColor(0)[1]); // red at 0
  });
  it('shows normals as rgb', () => {
    expect(normalColor(0, 0, 1)).toEqual([0.5, 0.5, 1]);
  });
});

import { simColor } from '../src/lib/colormap';
describe('simulation colours', () => {
  it('separates held, dropped and unknown', () => {
    expect(simColor(true)[1]).toBeGreaterThan(simColor(true)[0]);
    expect(simColor(false)[0]).toBeGreaterThan(simColor(false)[1]);
    expect(simColor(null)).toEqual(simColor(undefined));
  });
});

// `npx vitest bench`: what the cloud worker does for a 1 M point scan.
import { bench, describe } from 'vitest';
import { encodeCloud, estimateNormals, parseCloud } from '../src/lib/cloud';
import { heightColors } from '../src/lib/colormap';
import { principalAxes } from '../src/lib/pca';

const N = 1_000_000;
const pts = new Float32Array(N * 3);
for (let i = 0; i < N; i++) {
  const y = 1 - (2 * (i + 0.5)) / N, r = Math.sqrt(1 - y * y), t = i * 2.399963;
  pts[3 * i] = 0.06 * r * Math.cos(t); pts[3 * i + 1] = 0.04 * r * Math.sin(t); pts[3 * i + 2] = 0.05 + 0.05 * y;
}
const wire = encodeCloud(pts);

describe('1 M point cloud', () => {
  bench('parse', () => { parseCloud(wire.slice(0)); }, { iterations: 5 });
  const c = parseCloud(wire.slice(0));
  bench('height colours', () => { heightColors(c.positions); }, { iterations: 5 });
  bench('normals', () => { estimateNormals(c.positions, c.bounds); }, { iterations: 3 });
  bench('principal axes', () => { principalAxes(c.positions); }, { iterations: 5 });
});

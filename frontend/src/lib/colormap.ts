// Colour maps as plain RGB in [0, 1]; used for heights, normals and grasp scores.

export type Rgb = [number, number, number];

// Viridis control points (matplotlib), evenly spaced; perceptually uniform and
// readable by colour-blind users, so heights and scores both use it.
const VIRIDIS: Rgb[] = [
  [0.267, 0.005, 0.329], [0.283, 0.141, 0.458], [0.254, 0.265, 0.53], [0.207, 0.372, 0.553],
  [0.164, 0.471, 0.558], [0.128, 0.567, 0.551], [0.135, 0.659, 0.518], [0.267, 0.749, 0.441],
  [0.478, 0.821, 0.318], [0.741, 0.873, 0.15], [0.993, 0.906, 0.144],
];

/** Score colours: red (bad) through amber to green (good). */
const SCORE: Rgb[] = [[0.84, 0.19, 0.15], [0.96, 0.64, 0.13], [0.99, 0.88, 0.3], [0.45, 0.78, 0.3], [0.1, 0.6, 0.32]];

function sample(stops: Rgb[], t: number): Rgb {
  const x = Number.isFinite(t) ? Math.min(1, Math.max(0, t)) : 0;
  const f = x * (stops.length - 1);
  const i = Math.min(stops.length - 2, Math.floor(f));
  const u = f - i;
  const a = stops[i], b = stops[i + 1];
  return [a[0] + (b[0] - a[0]) * u, a[1] + (b[1] - a[1]) * u, a[2] + (b[2] - a[2]) * u];
}

export const viridis = (t: number): Rgb => sample(VIRIDIS, t);
export const scoreColor = (t: number): Rgb => sample(SCORE, t);

/** A unit normal shown as colour: each component mapped from [-1, 1] to [0, 1]. */
export function normalColor(nx: number, ny: number, nz: number): Rgb {
  return [(nx + 1) / 2, (ny + 1) / 2, (nz + 1) / 2];
}

/** Fill `out` (rgb per point) with viridis by z between the cloud's min and max z. */
export function heightColors(xyz: Float32Array, out: Float32Array = new Float32Array(xyz.length)): Float32Array {
  const n = xyz.length / 3;
  let lo = Infinity, hi = -Infinity;
  for (let i = 0; i < n; i++) {
    const z = xyz[3 * i + 2];
    if (z < lo) lo = z;
    if (z > hi) hi = z;
  }
  const span = hi - lo > 0 ? hi - lo : 1;
  // A 256-entry table keeps the per-point cost to one lookup on million-point clouds.
  const lut = new Float32Array(256 * 3);
  for (let i = 0; i < 256; i++) lut.set(viridis(i / 255), 3 * i);
  for (let i = 0; i < n; i++) {
    const k = Math.round(((xyz[3 * i + 2] - lo) / span) * 255) * 3;
    out[3 * i] = lut[k]; out[3 * i + 1] = lut[k + 1]; out[3 * i + 2] = lut[k + 2];
  }
  return out;
}

export function normalColors(normals: Float32Array, out: Float32Array = new Float32Array(normals.length)): Float32Array {
  for (let i = 0; i < normals.length; i++) out[i] = (normals[i] + 1) / 2;
  return out;
}

export function rgbToHex([r, g, b]: Rgb): string {
  const h = (v: number) => Math.round(Math.min(1, Math.max(0, v)) * 255).toString(16).padStart(2, '0');
  return `#${h(r)}${h(g)}${h(b)}`;
}

/** Simulated outcome colours: held (green), dropped (red), not simulated (grey). */
export function simColor(success: boolean | null | undefined): Rgb {
  if (success === true) return [0.2, 0.75, 0.35];
  if (success === false) return [0.9, 0.22, 0.2];
  return [0.55, 0.57, 0.62];
}

/** Annotation colours: good (green), bad (red), unsure (amber), unlabelled (grey). */
export function labelColor(label: string | null | undefined): Rgb {
  if (label === 'good') return [0.3, 0.69, 0.31];
  if (label === 'bad') return [0.9, 0.22, 0.21];
  if (label === 'unsure') return [0.98, 0.75, 0.18];
  return [0.55, 0.57, 0.62];
}

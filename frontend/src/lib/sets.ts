// What a grasp set says about itself: the cone it was sampled for (a snapshot the server
// keeps, whatever happened to its constraint since), how many grasps its method sampled
// and discarded, and a score scale that compares across methods.

import type { ConeSpec } from './cone';
import type { Vec3 } from './vec';

/** The fields of a grasp set these helpers read. */
export interface SetFacts {
  method?: string;
  grasp_count?: number;
  cone?: { axis: Vec3; half_angle_deg: number } | null;
  params?: unknown;
}

/** The cone the set was sampled for, or null for a set made without one. */
export function setCone(set: SetFacts | null | undefined): ConeSpec | null {
  const c = set?.cone;
  if (!c || !Array.isArray(c.axis) || typeof c.half_angle_deg !== 'number') return null;
  return { axis: c.axis, halfAngleDeg: c.half_angle_deg };
}

export interface SamplingSummary {
  /** Grasps the method was asked for (params.n). */
  requested: number | null;
  /** Grasps stored in the set. */
  stored: number;
  /** The method's own kept ratio (params.kept_ratio), when it reported one. */
  keptRatio: number | null;
  /** Sampled grasps the method threw away outside the cone (filter baselines). */
  discarded: number;
  /** One line for people. */
  text: string;
}

function num(v: unknown): number | null {
  return typeof v === 'number' && Number.isFinite(v) ? v : null;
}

/**
 * How the set came to hold its grasps. A filter baseline (graspnet-filter) samples
 * `n` grasps and keeps those inside the cone: its kept ratio is kept / sampled, and
 * the set stores only the kept ones. Methods that sample inside the cone store all `n`.
 */
export function samplingSummary(set: SetFacts, stored: number = set.grasp_count ?? 0): SamplingSummary {
  const params = (set.params && typeof set.params === 'object' ? set.params : {}) as Record<string, unknown>;
  const requested = num(params.n);
  const keptRatio = num(params.kept_ratio);
  // Filtered: the stored count is what the kept ratio leaves of the requested ones.
  const filtered = requested !== null && keptRatio !== null && stored < requested && Math.abs(keptRatio * requested - stored) <= 1;
  const discarded = filtered ? requested - stored : 0;
  let text: string;
  if (filtered) {
    text = `${requested} sampled, ${discarded} discarded outside the cone, ${stored} kept (kept ratio ${percent(keptRatio)})`;
  } else if (requested !== null && stored < requested) {
    text = `${stored} of ${requested} requested${keptRatio !== null ? ` · kept ratio ${percent(keptRatio)}` : ''}`;
  } else {
    text = `${stored} grasps${keptRatio !== null ? ` · kept ratio ${percent(keptRatio)}` : ''}`;
  }
  return { requested, stored, keptRatio, discarded, text };
}

/** A fraction as a percentage for people: 0.145 -> "14.5%", 1 -> "100%". */
export function percent(f: number): string {
  return `${Number((f * 100).toFixed(1))}%`;
}

/**
 * Per-set rank score: the common scale the workbench colours and filters by. Each
 * method scores on its own scale (graspnet-filter's peak near 0.0006, capgrasp-cr's
 * sit in 0.58-0.81), so the grasps of a set are ranked by their raw score and mapped
 * to [0, 1]: 1 for the best, 0 for the worst, evenly in between, ties sharing the mean
 * of their places. A set with one scored grasp gives it 1. Unscored grasps get null.
 */
export function rankScores(scores: readonly (number | null)[]): (number | null)[] {
  const idx: number[] = [];
  scores.forEach((s, i) => { if (s !== null && Number.isFinite(s)) idx.push(i); });
  idx.sort((a, b) => (scores[a] as number) - (scores[b] as number));
  const out: (number | null)[] = scores.map(() => null);
  const n = idx.length;
  if (n === 1) { out[idx[0]] = 1; return out; }
  for (let i = 0; i < n;) {
    let j = i;
    while (j + 1 < n && scores[idx[j + 1]] === scores[idx[i]]) j++;
    const place = (i + j) / 2 / (n - 1);
    for (let k = i; k <= j; k++) out[idx[k]] = place;
    i = j + 1;
  }
  return out;
}

/** A number for people: at most `digits` significant decimals, no float noise. */
export function human(v: number | null | undefined, digits = 3): string {
  if (v === null || v === undefined || !Number.isFinite(v)) return '—';
  const abs = Math.abs(v);
  if (abs !== 0 && abs < 10 ** -digits) return v.toExponential(1);
  const d = abs >= 100 ? 0 : abs >= 10 ? Math.min(1, digits) : digits;
  return String(Number(v.toFixed(d)));
}

/** Milliseconds for people: "850 ms", "12.3 s", "2 min 5 s". */
export function duration(ms: number | null | undefined): string {
  if (ms === null || ms === undefined || !Number.isFinite(ms)) return '—';
  if (ms < 1000) return `${Math.round(ms)} ms`;
  const s = ms / 1000;
  if (s < 60) return `${human(s, 1)} s`;
  return `${Math.floor(s / 60)} min ${Math.round(s % 60)} s`;
}

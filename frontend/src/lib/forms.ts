// Form input checked before it is sent, and the server's problem+json placed next to
// the field it is about. Bad input gets a message, never a silent substitute.

import type { Problem } from './api';

export class FieldError extends Error {
  constructor(readonly field: string, message: string) { super(message); }
}

/** A scale (metres per file unit) typed by a user: a positive finite number. */
export function parseScale(text: string): number {
  const t = String(text).trim();
  const v = Number(t);
  if (t === '' || !Number.isFinite(v)) throw new FieldError('scale', 'scale must be a number of metres per file unit, such as 0.001 for millimetres');
  if (!(v > 0)) throw new FieldError('scale', `scale must be more than 0 (metres per file unit), not ${v}`);
  return v;
}

/**
 * Which of `fields` a server problem is about: a `field` / `pointer` / `errors` member
 * when the server names one, else the first field its detail mentions by name.
 */
export function problemField(p: Problem, fields: readonly string[]): string | null {
  const named = [p.field, p.pointer, p.parameter].find((v) => typeof v === 'string') as string | undefined;
  if (named) {
    const key = named.replace(/^\/+/, '').split('/').pop() ?? named;
    if (fields.includes(key)) return key;
  }
  const errs = p.errors;
  if (errs && typeof errs === 'object') {
    for (const k of Object.keys(errs as object)) if (fields.includes(k)) return k;
  }
  const text = `${p.title ?? ''} ${p.detail ?? ''}`;
  for (const f of fields) if (new RegExp(`\\b${f.replace(/[_-]/g, '[ _-]')}\\b`, 'i').test(text)) return f;
  return null;
}

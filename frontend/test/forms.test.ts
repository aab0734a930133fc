import { describe, expect, it } from 'vitest';
import { FieldError, parseScale, problemField } from '../src/lib/forms';

describe('parseScale', () => {
  it('takes a positive number', () => {
    expect(parseScale(' 0.015 ')).toBe(0.015);
  });
  it('rejects zero, negative and missing scales instead of storing 1', () => {
    for (const bad of ['0', '-1', '', 'abc']) expect(() => parseScale(bad)).toThrow(FieldError);
    expect(() => parseScale('-2')).toThrow(/more than 0/);
  });
});

describe('problemField', () => {
  const p = (extra: Record<string, unknown>) => ({ type: 'about:blank', title: 'Unprocessable', status: 422, ...extra });
  it('follows a field the server names', () => {
    expect(problemField(p({ field: 'half_angle_deg' }), ['scale', 'half_angle_deg'])).toBe('half_angle_deg');
    expect(problemField(p({ pointer: '/scale' }), ['scale'])).toBe('scale');
    expect(problemField(p({ errors: { scale: ['must be > 0'] } }), ['name', 'scale'])).toBe('scale');
  });
  it('else finds the field in the words of the detail', () => {
    expect(problemField(p({ detail: 'scale must be a positive number, got -1' }), ['name', 'scale'])).toBe('scale');
    expect(problemField(p({ detail: 'half-angle 200 is outside (0, 180]' }), ['half_angle'])).toBe('half_angle');
    expect(problemField(p({ detail: 'the file is empty' }), ['scale'])).toBeNull();
  });
});

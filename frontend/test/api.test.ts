import { describe, expect, it } from 'vitest';
import { Api, ApiError, CSRF_HEADER, formatProblem, parseJobEvent, readCookie, toProblem } from '../src/lib/api';

describe('problem+json', () => {
  it('formats title and detail for people', () => {
    expect(formatProblem({ type: 't', title: 'Malformed scan', status: 422, detail: 'line 3: expected 3 numbers' }))
      .toBe('Malformed scan: line 3: expected 3 numbers');
    expect(formatProblem({ type: 't', title: 'Too big', status: 413, detail: 'Too big' })).toBe('Too big');
    expect(formatProblem({ type: 't', title: '', status: 500 })).toBe('request failed (HTTP 500)');
  });
  it('parses problem JSON and falls back for anything else', () => {
    const p = toProblem(422, 'application/problem+json', '{"type":"/errors/bad-scan","title":"Bad scan","status":422,"detail":"no vertices"}');
    expect(p.type).toBe('/errors/bad-scan');
    expect(p.detail).toBe('no vertices');
    const h = toProblem(502, 'text/html', '<h1>Bad Gateway</h1>');
    expect(h.title).toMatch(/502/);
    expect(toProblem(413, null, '').title).toMatch(/too large/);
  });
});

describe('Api client', () => {
  it('sends CSRF and Idempotency-Key on POST and raises ApiError with the server message', async () => {
    const seen: { url: string; init: RequestInit }[] = [];
    const fakeFetch = (async (url: string, init: RequestInit) => {
      seen.push({ url, init });
      return new Response(JSON.stringify({ type: '/errors/validation', title: 'Invalid constraint', status: 422, detail: 'half_angle_deg must be in (0, 180]' }), {
        status: 422, headers: { 'content-type': 'application/problem+json' },
      });
    }) as unknown as typeof fetch;
    const api = new Api({ fetch: fakeFetch, readCookie: (n) => (n === 'capgrasp_csrf' ? 'tok123' : undefined) });
    const err = await api.createConstraint({ object_id: 'o', name: 'n', axis: [0, 0, 1], half_angle_deg: 999 }).catch((e) => e);
    expect(err).toBeInstanceOf(ApiError);
    expect(err.message).toBe('Invalid constraint: half_angle_deg must be in (0, 180]');
    expect(seen[0].url).toBe('/api/v1/constraints');
    const h = seen[0].init.headers as Record<string, string>;
    expect(h[CSRF_HEADER]).toBe('tok123');
    expect(h['Idempotency-Key']).toBeTruthy();
  });
  it('reads cookies', () => {
    expect(readCookie('a=1; capgrasp_csrf=x%20y; b=2', 'capgrasp_csrf')).toBe('x y');
    expect(readCookie('a=1', 'capgrasp_csrf')).toBeUndefined();
  });
});

describe('job events', () => {
  it('parses the SSE data the job queue writes', () => {
    const e = parseJobEvent('progress', '{"status":"running","attempt":1,"progress":0.25,"message":"sampling"}', '17');
    expect(e).toMatchObject({ id: '17', event: 'progress', status: 'running', progress: 0.25, message: 'sampling' });
    expect(parseJobEvent('failed', 'not json').message).toBe('not json');
  });
});

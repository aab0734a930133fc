// REST client for the capgrasp API (`/api/v1`, see docs/api.md). Browser sessions use
// the server's cookie plus a CSRF token sent back in a header on every unsafe request.
// Errors are `application/problem+json`; they become ApiError with the server's words.

import type { Vec3, QuatWxyz } from './vec';

export interface Problem {
  type: string;
  title: string;
  status: number;
  detail?: string;
  [extra: string]: unknown;
}

export class ApiError extends Error {
  constructor(readonly problem: Problem) {
    super(formatProblem(problem));
  }
  get status(): number { return this.problem.status; }
}

/** One line a user can act on: the title, then the detail when it adds something. */
export function formatProblem(p: Problem): string {
  const title = (p.title || '').trim();
  const detail = (p.detail || '').trim();
  if (!detail || detail === title) return title || `request failed (HTTP ${p.status})`;
  if (!title) return detail;
  return `${title}: ${detail}`;
}

/** Turn any failed response body into a Problem, whatever the server sent. */
export function toProblem(status: number, contentType: string | null, body: string): Problem {
  if (contentType && /json/i.test(contentType)) {
    try {
      const j = JSON.parse(body);
      if (j && typeof j === 'object') {
        return {
          ...j,
          type: typeof j.type === 'string' ? j.type : 'about:blank',
          title: typeof j.title === 'string' ? j.title : typeof j.error === 'string' ? j.error : `HTTP ${status}`,
          status: typeof j.status === 'number' ? j.status : status,
          detail: typeof j.detail === 'string' ? j.detail : typeof j.message === 'string' ? j.message : undefined,
        };
      }
    } catch {
      // fall through: not JSON after all
    }
  }
  const text = body.trim().slice(0, 300);
  return { type: 'about:blank', title: statusTitle(status), status, detail: text || undefined };
}

function statusTitle(status: number): string {
  if (status === 0) return 'The server could not be reached';
  if (status === 413) return 'The file is too large';
  if (status === 401) return 'Please log in';
  if (status === 403) return 'Not allowed';
  if (status === 404) return 'Not found';
  return `Request failed (HTTP ${status})`;
}

// ---- Resource shapes (fields the workbench reads; the server may send more) ----

/** Server ids are integers; the client treats them as opaque. */
export type Id = number | string;

export interface User { id: Id; username: string; is_admin?: boolean }
export interface Project { id: Id; name: string; role?: string }

export interface ObjectMeta {
  id: Id;
  name: string;
  format?: string;
  point_count?: number;
  has_mesh?: boolean;
  project_id?: Id;
  created_at?: string;
  /** Metres per file unit, applied at upload. */
  scale?: number;
  [k: string]: unknown;
}

export interface Page<T> { items: T[]; next_cursor?: string | null }

export interface Constraint {
  id: Id;
  object_id: Id;
  name: string;
  axis: Vec3;
  half_angle_deg: number;
}

export type JobStatus = 'queued' | 'running' | 'succeeded' | 'failed' | 'cancelled' | 'dead';
export interface Job {
  id: Id;
  kind: string;
  status: JobStatus;
  progress: number;
  progress_message?: string;
  result?: Record<string, unknown> | null;
  last_error?: string | null;
  [k: string]: unknown;
}

export interface JobEvent {
  id?: string;
  event: string;
  status?: JobStatus;
  progress?: number;
  message?: string;
  error?: string | null;
  result?: Record<string, unknown> | null;
}

export interface ApiGrasp {
  id: Id;
  q?: QuatWxyz;
  p?: Vec3;
  score?: number | null;
  in_cone?: boolean | null;
  cone_angle_deg?: number | null;
  sim_success?: boolean | null;
  /** JSON: the simulator's outcome (an object with `success`, or a word). */
  sim_outcome?: unknown;
  annotation?: Annotation | null;
  annotations?: Annotation[];
  [k: string]: unknown;
}

export interface GraspSet {
  id: Id;
  object_id: Id;
  method?: string;
  /** The constraint as it stands now (it may have been edited since sampling). */
  constraint?: { axis: Vec3; half_angle_deg: number } | null;
  constraint_id?: Id | null;
  /** The cone the set was sampled for, kept when its constraint changes. */
  cone?: { axis: Vec3; half_angle_deg: number } | null;
  params?: Record<string, unknown>;
  grasp_count?: number;
  created_at?: string;
  grasps?: ApiGrasp[];
  [k: string]: unknown;
}

export type AnnotationLabel = 'good' | 'bad' | 'unsure';
export interface Annotation {
  id: Id;
  grasp_id: Id;
  label: AnnotationLabel;
  comment?: string | null;
  author?: string;
  created_at?: string;
}

export interface SampleRequest {
  object_id: Id;
  method: string;
  n: number;
  constraint?: { axis: Vec3; half_angle_deg: number };
  constraint_id?: Id;
}

// ---- Client ----

type Fetch = typeof fetch;

export interface ClientOptions {
  base?: string;
  fetch?: Fetch;
  /** Reads the CSRF cookie; injected so tests need no DOM. */
  readCookie?: (name: string) => string | undefined;
}

export const CSRF_COOKIE = 'capgrasp_csrf';
export const CSRF_HEADER = 'X-CSRF-Token';

export function readCookie(cookieString: string, name: string): string | undefined {
  for (const part of cookieString.split(';')) {
    const [k, ...v] = part.trim().split('=');
    if (k === name) return decodeURIComponent(v.join('='));
  }
  return undefined;
}

export function idempotencyKey(): string {
  const c = (globalThis as { crypto?: Crypto }).crypto;
  if (c?.randomUUID) return c.randomUUID();
  return `k-${Date.now().toString(36)}-${Math.random().toString(36).slice(2)}`;
}

export class Api {
  readonly base: string;
  private readonly fetchFn: Fetch;
  private readonly cookie: (name: string) => string | undefined;
  /** Token the login response handed us, used when no CSRF cookie is readable. */
  csrfToken: string | undefined;

  constructor(opts: ClientOptions = {}) {
    this.base = (opts.base ?? '').replace(/\/$/, '');
    this.fetchFn = opts.fetch ?? ((...a) => fetch(...a));
    this.cookie = opts.readCookie ?? ((n) => (typeof document === 'undefined' ? undefined : readCookie(document.cookie, n)));
  }

  url(path: string): string { return `${this.base}/api/v1${path}`; }

  private headers(method: string, extra: Record<string, string> = {}): Record<string, string> {
    const h: Record<string, string> = { Accept: 'application/json', ...extra };
    if (method !== 'GET' && method !== 'HEAD') {
      const csrf = this.cookie(CSRF_COOKIE) ?? this.csrfToken;
      if (csrf) h[CSRF_HEADER] = csrf;
      if (method === 'POST' && !h['Idempotency-Key']) h['Idempotency-Key'] = idempotencyKey();
    }
    return h;
  }

  async request<T>(method: string, path: string, body?: unknown): Promise<T> {
    let res: Response;
    try {
      res = await this.fetchFn(this.url(path), {
        method,
        credentials: 'same-origin',
        headers: this.headers(method, body === undefined ? {} : { 'Content-Type': 'application/json' }),
        body: body === undefined ? undefined : JSON.stringify(body),
      });
    } catch (e) {
      throw new ApiError({ type: 'about:blank', title: 'The server could not be reached', status: 0, detail: String(e) });
    }
    return this.read<T>(res);
  }

  private async read<T>(res: Response): Promise<T> {
    const text = await res.text();
    if (!res.ok) throw new ApiError(toProblem(res.status, res.headers.get('content-type'), text));
    if (!text) return undefined as T;
    try {
      return JSON.parse(text) as T;
    } catch {
      throw new ApiError({ type: 'about:blank', title: 'The server sent a response that is not JSON', status: res.status, detail: text.slice(0, 200) });
    }
  }

  // Sessions
  async login(username: string, password: string): Promise<User> {
    const r = await this.request<{ user?: User; csrf_token?: string } & Partial<User>>('POST', '/auth/login', { username, password });
    if (r?.csrf_token) this.csrfToken = r.csrf_token;
    return (r?.user ?? (r as User));
  }
  logout(): Promise<void> { return this.request('POST', '/auth/logout'); }
  async me(): Promise<User | null> {
    try {
      const r = await this.request<{ user?: User; csrf_token?: string } & Partial<User>>('GET', '/auth/me');
      if (r?.csrf_token) this.csrfToken = r.csrf_token;
      return r?.user ?? (r as User);
    } catch (e) {
      if (e instanceof ApiError && e.status === 401) return null;
      throw e;
    }
  }

  projects(): Promise<Page<Project>> { return this.request('GET', '/projects'); }

  // Objects
  objects(cursor?: string, limit = 50): Promise<Page<ObjectMeta>> {
    const q = new URLSearchParams({ limit: String(limit) });
    if (cursor) q.set('cursor', cursor);
    return this.request('GET', `/objects?${q}`);
  }
  object(id: Id): Promise<ObjectMeta> { return this.request('GET', `/objects/${encodeURIComponent(String(id))}`); }
  async cloud(id: Id): Promise<ArrayBuffer> {
    const res = await this.fetchFn(this.url(`/objects/${encodeURIComponent(String(id))}/cloud`), { credentials: 'same-origin', headers: { Accept: 'application/octet-stream' } });
    if (!res.ok) throw new ApiError(toProblem(res.status, res.headers.get('content-type'), await res.text()));
    return res.arrayBuffer();
  }
  renameObject(id: Id, name: string): Promise<ObjectMeta> {
    return this.request('PATCH', `/objects/${encodeURIComponent(String(id))}`, { name });
  }
  /** Soft delete: hidden from listings, its grasp sets kept for review history. */
  deleteObject(id: Id): Promise<void> { return this.request('DELETE', `/objects/${encodeURIComponent(String(id))}`); }
  originalUrl(id: Id): string { return this.url(`/objects/${encodeURIComponent(String(id))}/original`); }

  /** Multipart upload through XHR, the only browser API that reports upload progress. */
  upload(file: File, fields: { name?: string; scale?: number; project?: string }, onProgress: (fraction: number) => void): Promise<ObjectMeta> {
    const form = new FormData();
    if (fields.name) form.append('name', fields.name);
    if (fields.scale !== undefined) form.append('scale', String(fields.scale));
    if (fields.project) form.append('project', fields.project);
    form.append('file', file, file.name);
    return new Promise((resolve, reject) => {
      const xhr = new XMLHttpRequest();
      xhr.open('POST', this.url('/objects'));
      for (const [k, v] of Object.entries(this.headers('POST'))) xhr.setRequestHeader(k, v);
      xhr.upload.onprogress = (e) => { if (e.lengthComputable) onProgress(e.loaded / e.total); };
      xhr.onerror = () => reject(new ApiError({ type: 'about:blank', title: 'The upload failed: the server could not be reached', status: 0 }));
      xhr.onload = () => {
        const text = xhr.responseText;
        if (xhr.status >= 200 && xhr.status < 300) {
          onProgress(1);
          try { resolve(JSON.parse(text)); } catch { reject(new ApiError({ type: 'about:blank', title: 'Upload response is not JSON', status: xhr.status })); }
        } else {
          reject(new ApiError(toProblem(xhr.status, xhr.getResponseHeader('content-type'), text)));
        }
      };
      xhr.send(form);
    });
  }

  // Constraints
  constraints(objectId: Id): Promise<Page<Constraint>> {
    return this.request('GET', `/constraints?object_id=${encodeURIComponent(String(objectId))}`);
  }
  createConstraint(c: Omit<Constraint, 'id'>): Promise<Constraint> { return this.request('POST', '/constraints', c); }
  updateConstraint(id: Id, c: Partial<Omit<Constraint, 'id' | 'object_id'>>): Promise<Constraint> {
    return this.request('PATCH', `/constraints/${encodeURIComponent(String(id))}`, c);
  }
  deleteConstraint(id: Id): Promise<void> { return this.request('DELETE', `/constraints/${encodeURIComponent(String(id))}`); }

  // Jobs
  enqueueSample(r: SampleRequest): Promise<Job> { return this.request('POST', '/jobs', { kind: 'sample', ...r }); }
  enqueueEvaluate(graspSetId: Id): Promise<Job> { return this.request('POST', '/jobs', { kind: 'evaluate', grasp_set_id: graspSetId }); }
  job(id: Id): Promise<Job> { return this.request('GET', `/jobs/${encodeURIComponent(String(id))}`); }
  cancelJob(id: Id): Promise<Job> { return this.request('POST', `/jobs/${encodeURIComponent(String(id))}/cancel`); }
  jobEventsUrl(id: Id): string { return this.url(`/jobs/${encodeURIComponent(String(id))}/events`); }

  // Grasp sets, grasps, annotations
  graspSets(objectId: Id): Promise<Page<GraspSet>> {
    return this.request('GET', `/grasp-sets?object_id=${encodeURIComponent(String(objectId))}`);
  }
  graspSet(id: Id): Promise<GraspSet> { return this.request('GET', `/grasp-sets/${encodeURIComponent(String(id))}`); }
  createGraspSet(objectId: Id, name: string, grasps: { q: QuatWxyz; p: Vec3 }[]): Promise<GraspSet> {
    return this.request('POST', '/grasp-sets', { object_id: objectId, name, method: 'manual', grasps });
  }
  annotate(graspId: Id, label: AnnotationLabel, comment: string): Promise<Annotation> {
    return this.request('POST', `/grasps/${encodeURIComponent(String(graspId))}/annotations`, { label, comment });
  }
  annotations(graspSetId: Id): Promise<Page<Annotation>> {
    return this.request('GET', `/annotations?grasp_set_id=${encodeURIComponent(String(graspSetId))}&limit=1000`);
  }
  deleteAnnotation(id: Id): Promise<void> { return this.request('DELETE', `/annotations/${encodeURIComponent(String(id))}`); }
}

/** Parse one SSE message body from the job stream into a JobEvent. */
export function parseJobEvent(event: string, data: string, lastEventId?: string): JobEvent {
  let d: Record<string, unknown> = {};
  try { d = JSON.parse(data); } catch { d = { message: data }; }
  return {
    id: lastEventId,
    event,
    status: (d.status as JobStatus) ?? undefined,
    progress: typeof d.progress === 'number' ? d.progress : undefined,
    message: typeof d.message === 'string' ? d.message : undefined,
    error: (d.error as string | null) ?? null,
    result: (d.result as Record<string, unknown> | null) ?? null,
  };
}

export const isTerminal = (s: JobStatus | undefined): boolean =>
  s === 'succeeded' || s === 'failed' || s === 'cancelled' || s === 'dead';

import type { Bounds } from '../lib/cloud';
import type { PrincipalAxes } from '../lib/pca';
import type { Vec3 } from '../lib/vec';

export interface CloudMessage {
  requestId: number;
  buffer: ArrayBuffer;
}

export type CloudReply =
  | {
      requestId: number;
      ok: true;
      positions: Float32Array;
      heightColors: Float32Array;
      normalColors: Float32Array;
      normals: Float32Array;
      count: number;
      bounds: Bounds;
      centre: Vec3;
      pca: PrincipalAxes | null;
      millis: number;
    }
  | { requestId: number; ok: false; error: string };

export type LoadedCloud = Extract<CloudReply, { ok: true }>;

let worker: Worker | null = null;
let nextId = 1;
const pending = new Map<number, { resolve: (c: LoadedCloud) => void; reject: (e: Error) => void }>();

/** Parse a cloud buffer in the shared worker; the buffer is transferred (not copied). */
export function parseInWorker(buffer: ArrayBuffer): Promise<LoadedCloud> {
  if (!worker) {
    worker = new Worker(new URL('./cloud.worker.ts', import.meta.url), { type: 'module' });
    worker.onmessage = (ev: MessageEvent<CloudReply>) => {
      const p = pending.get(ev.data.requestId);
      if (!p) return;
      pending.delete(ev.data.requestId);
      if (ev.data.ok) p.resolve(ev.data);
      else p.reject(new Error(ev.data.error));
    };
  }
  const requestId = nextId++;
  return new Promise((resolve, reject) => {
    pending.set(requestId, { resolve, reject });
    worker!.postMessage({ requestId, buffer } satisfies CloudMessage, [buffer]);
  });
}

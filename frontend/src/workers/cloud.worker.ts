// Parses the server's cloud buffer and derives colours, normals and principal axes off
// the main thread, so a million-point scan never freezes the page.

import { estimateNormals, parseCloud } from '../lib/cloud';
import { heightColors, normalColors } from '../lib/colormap';
import { principalAxes } from '../lib/pca';
import type { CloudMessage, CloudReply } from './protocol';

self.onmessage = (ev: MessageEvent<CloudMessage>) => {
  const { requestId, buffer } = ev.data;
  try {
    const t0 = performance.now();
    const cloud = parseCloud(buffer);
    const height = heightColors(cloud.positions);
    const normals = estimateNormals(cloud.positions, cloud.bounds);
    const normalCol = normalColors(normals);
    const pca = cloud.count >= 3 ? principalAxes(cloud.positions) : null;
    const reply: CloudReply = {
      requestId,
      ok: true,
      positions: cloud.positions,
      heightColors: height,
      normalColors: normalCol,
      normals,
      count: cloud.count,
      bounds: cloud.bounds,
      centre: cloud.centre,
      pca,
      millis: performance.now() - t0,
    };
    (self as unknown as Worker).postMessage(reply, [
      cloud.positions.buffer, height.buffer, normalCol.buffer, normals.buffer,
    ]);
  } catch (e) {
    const reply: CloudReply = { requestId, ok: false, error: e instanceof Error ? e.message : String(e) };
    (self as unknown as Worker).postMessage(reply);
  }
};

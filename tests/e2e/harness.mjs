// Shared pieces of the browser tests: a real `capgrasp serve` on an ephemeral port with
// a temporary data dir, Debian's chromium through playwright-core, canvas pixel reads,
// and test data converted from the files vendored in tests/data (tests/data/README.md).

import { spawn } from 'node:child_process';
import fs from 'node:fs';
import net from 'node:net';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';

export const REPO = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../..');
export const TEST_DATA = path.join(REPO, 'tests', 'data');
export const SCREENSHOTS = path.join(REPO, 'artifacts', 'screenshots');
export const ADMIN_USER = 'admin';
export const ADMIN_PASSWORD = 'e2e-admin-password-1234';
export const ADMIN_TOKEN = 'cg_e2e_admin_token_0123456789abcdef';

export function serverBinary() {
  const bin = process.env.CAPGRASP_BIN ?? path.join(REPO, 'target', 'debug', 'capgrasp');
  if (!fs.existsSync(bin)) throw new Error(`capgrasp binary not found at ${bin}: run cargo build -p capgrasp-server (or set CAPGRASP_BIN)`);
  return bin;
}

function freePort() {
  return new Promise((resolve, reject) => {
    const s = net.createServer();
    s.once('error', reject);
    s.listen(0, '127.0.0.1', () => { const { port } = s.address(); s.close(() => resolve(port)); });
  });
}

/** Start the real server; resolves once /api/v1/health answers. */
export async function startServer() {
  const port = await freePort();
  const dataDir = fs.mkdtempSync(path.join(os.tmpdir(), 'capgrasp-e2e-'));
  const log = [];
  const frontend = process.env.CAPGRASP_FRONTEND_DIR ?? path.join(REPO, 'frontend', 'dist');
  if (!fs.existsSync(path.join(frontend, 'index.html'))) throw new Error(`no built frontend at ${frontend}: run scripts/frontend-build.sh`);
  const args = ['serve', '--bind', `127.0.0.1:${port}`, '--data-dir', dataDir, '--frontend', frontend];
  const child = spawn(serverBinary(), args, {
    cwd: REPO,
    env: {
      ...process.env,
      CAPGRASP_ADMIN_PASSWORD: ADMIN_PASSWORD,
      CAPGRASP_ADMIN_TOKEN: ADMIN_TOKEN,
      RUST_LOG: process.env.RUST_LOG ?? 'info',
    },
    stdio: ['ignore', 'pipe', 'pipe'],
  });
  child.stdout.on('data', (d) => log.push(String(d)));
  child.stderr.on('data', (d) => log.push(String(d)));
  const base = `http://127.0.0.1:${port}`;
  const deadline = Date.now() + 60_000;
  for (;;) {
    if (child.exitCode !== null) throw new Error(`capgrasp serve exited with ${child.exitCode}:\n${log.join('')}`);
    try {
      const r = await fetch(`${base}/api/v1/health`);
      if (r.ok) break;
    } catch { /* not up yet */ }
    if (Date.now() > deadline) { child.kill('SIGTERM'); throw new Error(`capgrasp serve did not become healthy in 60 s:\n${log.join('')}`); }
    await new Promise((r) => setTimeout(r, 200));
  }
  return {
    base, port, dataDir, log,
    /** Authenticated API call with the admin token (checks, never to fake the UI). */
    async api(method, p, body) {
      const r = await fetch(`${base}/api/v1${p}`, {
        method,
        headers: { Authorization: `Bearer ${ADMIN_TOKEN}`, ...(body ? { 'Content-Type': 'application/json' } : {}) },
        body: body ? JSON.stringify(body) : undefined,
      });
      const text = await r.text();
      let json = null;
      try { json = text ? JSON.parse(text) : null; } catch { /* not json */ }
      return { status: r.status, json, text };
    },
    async stop() {
      if (child.exitCode === null) {
        child.kill('SIGTERM');
        await new Promise((r) => { const t = setTimeout(() => { child.kill('SIGKILL'); r(); }, 10_000); child.once('exit', () => { clearTimeout(t); r(); }); });
      }
      fs.rmSync(dataDir, { recursive: true, force: true });
    },
  };
}

export const CHROMIUM_ARGS = [
  '--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
  '--disable-background-networking', '--disable-component-update', '--disable-sync',
  // WebGL through SwiftShader: the canvas really renders without a GPU.
  '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
];

export async function launchBrowser() {
  const userDataDir = fs.mkdtempSync(path.join(os.tmpdir(), 'capgrasp-chromium-'));
  const context = await chromium.launchPersistentContext(userDataDir, {
    executablePath: process.env.CHROMIUM ?? '/usr/bin/chromium',
    args: CHROMIUM_ARGS,
    headless: true,
    viewport: { width: 1400, height: 860 },
  });
  return {
    context,
    async close() { await context.close(); fs.rmSync(userDataDir, { recursive: true, force: true }); },
  };
}

/** RGBA of the viewer canvas, scaled down to w x h, read inside the page. */
export async function canvasPixels(page, w = 240, h = 160) {
  const b64 = await page.evaluate(([w, h]) => {
    const src = document.querySelector('[data-testid=viewer-canvas]');
    const c = document.createElement('canvas');
    c.width = w; c.height = h;
    const ctx = c.getContext('2d');
    ctx.drawImage(src, 0, 0, w, h);
    const data = ctx.getImageData(0, 0, w, h).data;
    let s = '';
    for (let i = 0; i < data.length; i += 0x8000) s += String.fromCharCode(...data.subarray(i, i + 0x8000));
    return btoa(s);
  }, [w, h]);
  return new Uint8Array(Buffer.from(b64, 'base64'));
}

/** Pixels whose colour differs by more than `tol` in any channel. */
export function changedPixels(a, b, tol = 24) {
  let n = 0;
  for (let i = 0; i < a.length; i += 4) {
    if (Math.abs(a[i] - b[i]) > tol || Math.abs(a[i + 1] - b[i + 1]) > tol || Math.abs(a[i + 2] - b[i + 2]) > tol) n++;
  }
  return n;
}

/** Pixels far from the viewer's background colour #1b1e24. */
export function nonBackgroundPixels(a, tol = 30) {
  let n = 0;
  for (let i = 0; i < a.length; i += 4) {
    if (Math.abs(a[i] - 0x1b) > tol || Math.abs(a[i + 1] - 0x1e) > tol || Math.abs(a[i + 2] - 0x24) > tol) n++;
  }
  return n;
}

/** Wait until the viewer has drawn at least one frame after the last change. */
export async function settle(page, ms = 400) {
  await page.waitForTimeout(ms);
}

/** An OBJ of the vendored blobs as an ASCII PLY mesh in metres (scale applied). */
export function objToPly(objPath, scale) {
  const v = [], f = [];
  for (const line of fs.readFileSync(objPath, 'utf8').split('\n')) {
    const t = line.trim().split(/\s+/);
    if (t[0] === 'v') v.push(t.slice(1, 4).map((x) => Number(x) * scale));
    else if (t[0] === 'f') {
      const idx = t.slice(1).map((s) => parseInt(s.split('/')[0], 10)).map((i) => (i < 0 ? v.length + i : i - 1));
      for (let k = 1; k + 1 < idx.length; k++) f.push([idx[0], idx[k], idx[k + 1]]);
    }
  }
  if (!v.length || !f.length) throw new Error(`${objPath} has no mesh`);
  return [
    'ply', 'format ascii 1.0', 'comment converted from a pybullet random_urdfs blob for the capgrasp e2e test',
    `element vertex ${v.length}`, 'property float x', 'property float y', 'property float z',
    `element face ${f.length}`, 'property list uchar int vertex_indices', 'end_header',
    ...v.map((p) => p.map((x) => x.toPrecision(7)).join(' ')),
    ...f.map((t) => `3 ${t.join(' ')}`), '',
  ].join('\n');
}

export function shot(name) {
  fs.mkdirSync(SCREENSHOTS, { recursive: true });
  return path.join(SCREENSHOTS, `${name}.png`);
}

/**
 * The screenshot mode for the documentation: with CAPGRASP_E2E_DOC_IMAGES=docs/img the
 * page (or `clip` of it) is saved as `<name>.png` there, scaled down to `width` pixels
 * in the browser itself (a blank page's canvas, so no image tool is needed). Without
 * the variable nothing is written.
 */
export async function docImage(page, name, { clip, width = 800 } = {}) {
  const dir = process.env.CAPGRASP_E2E_DOC_IMAGES;
  if (!dir) return null;
  const png = await page.screenshot(clip ? { clip } : {});
  const blank = await page.context().newPage();
  try {
    const b64 = await blank.evaluate(async ([src, w]) => {
      const img = new Image();
      img.src = `data:image/png;base64,${src}`;
      await img.decode();
      const c = document.createElement('canvas');
      c.width = Math.min(w, img.width);
      c.height = Math.round((img.height * c.width) / img.width);
      const ctx = c.getContext('2d');
      ctx.imageSmoothingQuality = 'high';
      ctx.drawImage(img, 0, 0, c.width, c.height);
      return c.toDataURL('image/png').split(',')[1];
    }, [png.toString('base64'), width]);
    const out = path.resolve(REPO, dir, `${name}.png`);
    fs.mkdirSync(path.dirname(out), { recursive: true });
    fs.writeFileSync(out, Buffer.from(b64, 'base64'));
    return out;
  } finally {
    await blank.close();
  }
}

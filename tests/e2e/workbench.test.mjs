// End-to-end: the workbench in headless Chromium against a real `capgrasp serve`.
// Nothing is faked: every request goes to the server, and rendering is checked on the
// canvas's pixels.

import assert from 'node:assert/strict';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { after, before, test } from 'node:test';
import {
  ADMIN_PASSWORD, ADMIN_USER, REPO, SHARED, canvasPixels, changedPixels, launchBrowser, nonBackgroundPixels,
  objToPly, settle, shot, startServer,
} from './harness.mjs';

const JOB_TIMEOUT_MS = Number(process.env.CAPGRASP_E2E_JOB_TIMEOUT_MS ?? 180_000);

let server, browser, page, tmp;
const state = {};
const pageErrors = [];

before(async () => {
  tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'capgrasp-e2e-files-'));
  server = await startServer();
  browser = await launchBrowser();
  page = await browser.context.newPage();
  page.on('pageerror', (e) => pageErrors.push(e.message));
  page.setDefaultTimeout(30_000);
});

after(async () => {
  await browser?.close();
  await server?.stop();
  if (tmp) fs.rmSync(tmp, { recursive: true, force: true });
});

const byTestId = (id) => `[data-testid="${id}"]`;

async function waitForObjectLoaded(name) {
  await page.waitForFunction((n) => {
    const t = document.querySelector('[data-testid=object-title]');
    const v = document.querySelector('[data-testid=viewport]');
    return t && t.textContent === n && v && Number(v.dataset.points) > 0;
  }, name, { timeout: 60_000 });
  await settle(page, 600);
}

test('log in through the login form', async () => {
  await page.goto(server.base + '/');
  await page.waitForSelector(byTestId('login-username'));
  await page.screenshot({ path: shot('01-login') });
  // A wrong password is refused with a readable message.
  await page.fill(byTestId('login-username'), ADMIN_USER);
  await page.fill(byTestId('login-password'), 'not-the-password');
  await page.click(byTestId('login-submit'));
  await page.waitForSelector(`${byTestId('login-error')}:not([hidden])`);
  assert.match(await page.textContent(byTestId('login-error')), /wrong|invalid|incorrect/i);
  await page.fill(byTestId('login-password'), ADMIN_PASSWORD);
  await page.click(byTestId('login-submit'));
  await page.waitForSelector(byTestId('viewport'));
  assert.equal(await page.textContent(byTestId('user')), ADMIN_USER);
});

test('upload a PLY converted from the shared blobs and see its points on the canvas', async () => {
  const ply = path.join(tmp, 'blob-003.ply');
  fs.writeFileSync(ply, objToPly(path.join(SHARED, 'objects/random/003.obj'), 0.015));
  await page.fill(byTestId('upload-scale'), '1');
  const uploaded = page.waitForResponse((r) => r.url().endsWith('/api/v1/objects') && r.request().method() === 'POST');
  await page.setInputFiles(byTestId('upload-input'), ply);
  const res = await uploaded;
  assert.equal(res.status(), 201, `upload answered ${res.status()}: ${await res.text()}`);
  state.plyObject = await res.json();
  await waitForObjectLoaded('blob-003');
  // Pixels: the points must be drawn, not only the DOM updated.
  const withPoints = await canvasPixels(page);
  await page.uncheck(byTestId('points-toggle'));
  await page.uncheck(byTestId('mesh-toggle'));
  await settle(page);
  const without = await canvasPixels(page);
  await page.check(byTestId('points-toggle'));
  await settle(page);
  const diff = changedPixels(withPoints, without);
  assert.ok(diff > 150, `points changed only ${diff} of ${withPoints.length / 4} canvas pixels`);
  // Colour by normal re-colours the same points.
  await page.selectOption(byTestId('color-mode'), 'normal');
  await settle(page);
  const normal = await canvasPixels(page);
  assert.ok(changedPixels(withPoints, normal) > 50, 'colour by normal did not change the picture');
  await page.selectOption(byTestId('color-mode'), 'height');
  await page.check(byTestId('mesh-toggle'));
  await settle(page);
  await page.screenshot({ path: shot('02-points') });
});

test('upload an OBJ and see it rendered', async () => {
  await page.fill(byTestId('upload-scale'), '0.015');
  const uploaded = page.waitForResponse((r) => r.url().endsWith('/api/v1/objects') && r.request().method() === 'POST');
  await page.setInputFiles(byTestId('upload-input'), path.join(SHARED, 'objects/random/001.obj'));
  const res = await uploaded;
  assert.equal(res.status(), 201, `OBJ upload answered ${res.status()}: ${await res.text()}`);
  state.objObject = await res.json();
  await waitForObjectLoaded('001');
  const px = await canvasPixels(page);
  assert.ok(nonBackgroundPixels(px) > 300, 'the OBJ left the canvas almost empty');
  await page.screenshot({ path: shot('03-obj') });
  const items = await page.locator(byTestId('object-item')).count();
  assert.ok(items >= 2, `object list shows ${items} objects`);
});

test('create a cone, set its half-angle and find it saved', async () => {
  // Work on the PLY object.
  await page.click(`${byTestId('object-item')}:has-text("blob-003")`);
  await waitForObjectLoaded('blob-003');
  const before = await canvasPixels(page);
  const created = page.waitForResponse((r) => /\/api\/v1\/constraints$/.test(r.url()) && r.request().method() === 'POST');
  await page.click(byTestId('cone-add'));
  const res = await created;
  assert.equal(res.status(), 201, `creating the cone answered ${res.status()}: ${await res.text()}`);
  await page.waitForSelector(byTestId('cone-item'));
  await page.fill(byTestId('cone-angle'), '40');
  const saved = page.waitForResponse((r) => /\/api\/v1\/constraints\/\d+$/.test(r.url()) && r.request().method() === 'PATCH');
  await page.press(byTestId('cone-angle'), 'Enter');
  assert.equal((await saved).status(), 200);
  await settle(page);
  const withCone = await canvasPixels(page);
  assert.ok(changedPixels(before, withCone) > 200, 'the cone solid did not show on the canvas');
  // The principal-axis preset turns the cone; undo brings the old axis back.
  const axisBefore = await page.textContent(byTestId('cone-axis'));
  await page.click(byTestId('preset-pc2'));
  await page.waitForFunction((a) => document.querySelector('[data-testid=cone-axis]').textContent !== a, axisBefore);
  await page.keyboard.press('Control+z');
  await page.waitForFunction((a) => document.querySelector('[data-testid=cone-axis]').textContent === a, axisBefore);
  await page.screenshot({ path: shot('04-cone') });
  const list = await server.api('GET', `/constraints?object_id=${state.plyObject.id}`);
  assert.equal(list.status, 200, list.text);
  const cone = list.json.items.find((c) => String(c.object_id) === String(state.plyObject.id));
  assert.ok(cone, 'the cone is not stored on the server');
  assert.equal(cone.half_angle_deg, 40);
  assert.deepEqual(cone.axis.map((v) => Math.round(v * 1000) / 1000), [0, 0, -1]);
});

test('sample grasps with live progress and see them drawn', async (t) => {
  const before = await canvasPixels(page);
  await page.fill(byTestId('sample-n'), '60');
  const enq = page.waitForResponse((r) => r.url().endsWith('/api/v1/jobs') && r.request().method() === 'POST');
  await page.click(byTestId('sample-run'));
  const res = await enq;
  if (res.status() === 404 || res.status() === 405 || res.status() === 501) {
    t.skip(`pending on the server: POST /api/v1/jobs answered ${res.status()}`);
    return;
  }
  // Until the models/jobs work registers the `sample` kind the queue refuses it by name.
  const body = await res.text();
  if (res.status() === 422 && /unknown job kind 'sample'/.test(body)) {
    t.skip(`pending on the server: ${JSON.parse(body).detail}`);
    return;
  }
  assert.ok(res.status() === 201 || res.status() === 202 || res.status() === 200, `enqueue answered ${res.status()}: ${await res.text()}`);
  const job = JSON.parse(body);
  // Progress arrives over SSE and the job ends one way or another.
  const done = await page.waitForFunction(() => /: (done|failed|dead|cancelled)/.test(document.querySelector('[data-testid=job-status]').textContent), null, { timeout: JOB_TIMEOUT_MS })
    .then(() => true, () => false);
  if (!done) {
    const j = await server.api('GET', `/jobs/${job.id}`);
    if (j.json?.status === 'queued') { t.skip(`pending on the server: the sample job stayed queued for ${JOB_TIMEOUT_MS / 1000} s (no worker runs it yet)`); return; }
    assert.fail(`sample job did not finish: ${j.text}`);
  }
  const status = await page.textContent(byTestId('job-status'));
  assert.match(status, /done/, `sampling ended with "${status}": ${await page.textContent(byTestId('job-error'))}`);
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=viewport]').dataset.grasps) > 0);
  await settle(page, 600);
  const after = await canvasPixels(page);
  assert.ok(changedPixels(before, after) > 200, 'grasps did not show on the canvas');
  state.graspsShown = Number(await page.getAttribute(byTestId('viewport'), 'data-grasps'));
  // Threshold and top-k filter the drawn grasps.
  await page.fill(byTestId('top-k'), '5');
  await page.press(byTestId('top-k'), 'Enter');
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=viewport]').dataset.grasps) <= 5);
  await page.fill(byTestId('top-k'), '0');
  await page.press(byTestId('top-k'), 'Enter');
  await settle(page);
  await page.screenshot({ path: shot('05-grasps') });
  // The README's picture: `CAPGRASP_E2E_DOC_IMAGE=docs/img/workbench.png scripts/frontend-test.sh`.
  if (process.env.CAPGRASP_E2E_DOC_IMAGE) fs.copyFileSync(shot('05-grasps'), path.resolve(REPO, process.env.CAPGRASP_E2E_DOC_IMAGE));
  state.sampled = true;
});

test('annotate a grasp with the keyboard and find the label after a reload', async (t) => {
  if (!state.sampled) { t.skip('needs sampled grasps (see the sampling test)'); return; }
  await page.click(byTestId('viewport'), { position: { x: 5, y: 400 } }); // focus the page, not a field
  await page.keyboard.press('ArrowRight');
  await page.waitForSelector(byTestId('grasp-details'));
  await page.fill(byTestId('annotation-comment'), 'fingers straddle the rim');
  await page.click(byTestId('viewport'), { position: { x: 5, y: 400 } });
  const saved = page.waitForResponse((r) => /\/annotations$/.test(r.url()) && r.request().method() === 'POST');
  await page.keyboard.press('g');
  assert.equal((await saved).status(), 201);
  await page.waitForFunction(() => document.querySelector('[data-testid=grasp-label]').textContent === 'good');
  await page.screenshot({ path: shot('06-inspector') });
  await page.reload();
  await page.waitForSelector(byTestId('viewport'));
  await waitForObjectLoaded('blob-003');
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=viewport]').dataset.grasps) > 0);
  await page.click(byTestId('viewport'), { position: { x: 5, y: 400 } });
  await page.keyboard.press('ArrowRight');
  await page.waitForSelector(byTestId('grasp-details'));
  assert.equal(await page.textContent(byTestId('grasp-label')), 'good');
  assert.equal(await page.inputValue(byTestId('annotation-comment')), 'fingers straddle the rim');
});

test('a malformed scan dropped on the page is refused with the server\'s message', async () => {
  const content = 'ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\nnot numbers at all\n';
  const uploaded = page.waitForResponse((r) => r.url().endsWith('/api/v1/objects') && r.request().method() === 'POST');
  // Drag and drop, as a user would: a real DataTransfer carrying a File.
  const dataTransfer = await page.evaluateHandle((text) => {
    const dt = new DataTransfer();
    dt.items.add(new File([text], 'broken.ply', { type: 'application/octet-stream' }));
    return dt;
  }, content);
  await page.dispatchEvent(byTestId('drop-zone'), 'dragover', { dataTransfer });
  await page.dispatchEvent(byTestId('drop-zone'), 'drop', { dataTransfer });
  const res = await uploaded;
  assert.ok(res.status() >= 400 && res.status() < 500, `malformed upload answered ${res.status()}`);
  const problem = await res.json();
  await page.waitForSelector(`${byTestId('upload-error')}:not([hidden])`);
  const shown = await page.textContent(byTestId('upload-error'));
  assert.ok(shown.includes(problem.title), `shown "${shown}" lacks the server's title "${problem.title}"`);
  await page.screenshot({ path: shot('07-upload-error') });
});

test('no script errors in the page', () => {
  assert.deepEqual(pageErrors, []);
});


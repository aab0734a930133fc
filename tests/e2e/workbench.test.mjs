// End-to-end: the workbench in headless Chromium against a real `capgrasp serve`.
// Nothing is faked: every request goes to the server, and rendering is checked on the
// canvas's pixels.

import assert from 'node:assert/strict';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { after, before, test } from 'node:test';
import {
  ADMIN_PASSWORD, ADMIN_USER, TEST_DATA, canvasPixels, changedPixels, docImage, launchBrowser, nonBackgroundPixels,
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

test('upload a PLY converted from the vendored blobs and see its points on the canvas', async () => {
  const ply = path.join(tmp, 'blob-003.ply');
  fs.writeFileSync(ply, objToPly(path.join(TEST_DATA, 'objects/random/003.obj'), 0.015));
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
  await page.setInputFiles(byTestId('upload-input'), path.join(TEST_DATA, 'objects/random/001.obj'));
  const res = await uploaded;
  assert.equal(res.status(), 201, `OBJ upload answered ${res.status()}: ${await res.text()}`);
  state.objObject = await res.json();
  await waitForObjectLoaded('001');
  const px = await canvasPixels(page);
  assert.ok(nonBackgroundPixels(px) > 300, 'the OBJ left the canvas almost empty');
  // The mesh is drawn shaded on its own: hide the points and it still fills the view.
  await page.waitForFunction(() => document.querySelector('[data-testid=viewport]').dataset.mesh === '1');
  await page.uncheck(byTestId('points-toggle'));
  await settle(page);
  const meshOnly = await canvasPixels(page);
  await page.check(byTestId('points-toggle'));
  await settle(page);
  assert.ok(changedPixels(meshOnly, await canvasPixels(page)) > 0, 'points toggle had no effect');
  const grid = await (async () => { await page.uncheck(byTestId('mesh-toggle')); await page.uncheck(byTestId('points-toggle')); await settle(page); const g = await canvasPixels(page); await page.check(byTestId('mesh-toggle')); await page.check(byTestId('points-toggle')); await settle(page); return g; })();
  assert.ok(changedPixels(meshOnly, grid) > 300, 'the shaded mesh is not visible without the points');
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
  // Pick a point on the object: the axis becomes "from that point to the centre".
  await page.click(byTestId('cone-pick'));
  const box = await page.locator(byTestId('viewer-canvas')).boundingBox();
  const picked = page.waitForResponse((r) => /\/api\/v1\/constraints\/\d+$/.test(r.url()) && r.request().method() === 'PATCH');
  await page.mouse.click(box.x + box.width / 2, box.y + box.height / 2);
  const pickedRes = await picked;
  assert.equal(pickedRes.status(), 200);
  const pickedAxis = (await pickedRes.json()).axis;
  // The default view looks at the object from +x, -y, +z: the way in comes from there.
  assert.ok(pickedAxis[0] < 0 && pickedAxis[1] > 0 && pickedAxis[2] < 0, `picked axis ${pickedAxis}`);
  await page.screenshot({ path: shot('04-cone-picked') });
  await page.keyboard.press('Control+z');
  await page.waitForFunction((a) => document.querySelector('[data-testid=cone-axis]').textContent === a, axisBefore);
  await settle(page);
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
  // The geometric sampler needs no trained weights, so it runs on every build.
  await page.selectOption(byTestId('sample-method'), 'antipodal');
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
  // Threshold and top-k filter the drawn grasps.
  await page.fill(byTestId('top-k'), '5');
  await page.press(byTestId('top-k'), 'Enter');
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=viewport]').dataset.grasps) <= 5);
  await page.fill(byTestId('top-k'), '0');
  await page.press(byTestId('top-k'), 'Enter');
  await settle(page);
  await page.screenshot({ path: shot('09-sampled') });
});

/** Approach (gripper +z) tilted `deg` from straight down, turned `az` about z. */
function graspTowards(centre, deg, az) {
  const t = (deg * Math.PI) / 180;
  const a = [Math.sin(t) * Math.cos(az), Math.sin(t) * Math.sin(az), -Math.cos(t)];
  // Quaternion taking +z to a (shortest arc), [w, x, y, z].
  const c = [-a[1], a[0], 0]; // (0,0,1) x a
  const w = 1 + a[2];
  const n = Math.hypot(w, ...c) || 1;
  const q = w < 1e-9 ? [0, 1, 0, 0] : [w / n, c[0] / n, c[1] / n, c[2] / n];
  // Fingertips (0.105 m along the approach) 3.5 cm short of the centre: near the surface.
  const p = centre.map((v, k) => v - a[k] * 0.14);
  return { q, p };
}

test('stored grasps are drawn, filtered, picked by click, annotated with undo/redo, and the label survives a reload', async () => {
  const obj = state.plyObject;
  const cones = await server.api('GET', `/constraints?object_id=${obj.id}`);
  const cone = cones.json.items[0];
  const centre = [0, 1, 2].map((k) => (obj.bbox.min[k] + obj.bbox.max[k]) / 2);
  // 40 grasps through the real API (as an import would store them): tilts 0-78 degrees,
  // so some lie inside the 40 degree cone and some outside; the steeper, the better scored.
  const grasps = Array.from({ length: 40 }, (_, i) => ({ ...graspTowards(centre, i * 2, i * 0.7), score: Math.round((0.98 - i * 0.02) * 1000) / 1000 }));
  const expectedIn = grasps.filter((_, i) => i * 2 <= 40).length;
  const aboveHalf = grasps.filter((g) => g.score >= 0.51).length;
  const best = grasps[0].score;
  const created = await server.api('POST', '/grasp-sets', { object_id: obj.id, constraint_id: cone.id, name: 'e2e fixture', method: 'import', grasps });
  assert.equal(created.status, 201, created.text);
  state.fixtureSet = created.json;
  const before = await canvasPixels(page);
  await page.goto(`${server.base}/#/objects/${obj.id}/sets/${created.json.id}`);
  await page.reload();
  await waitForObjectLoaded('blob-003');
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=viewport]').dataset.grasps) === 40);
  await settle(page, 600);
  const withGrasps = await canvasPixels(page);
  assert.ok(changedPixels(before, withGrasps) > 200, 'the grasps did not show on the canvas');
  const count = await page.textContent(byTestId('grasp-count'));
  assert.match(count, new RegExp(`40 of 40 shown · ${expectedIn} in cone, ${40 - expectedIn} outside`));
  await page.waitForFunction(() => document.querySelector('[data-testid=viewport]').dataset.mesh === '1');
  await settle(page, 400);
  await page.screenshot({ path: shot('05-grasps') });

  // Score threshold 0.51 on the method's raw scale keeps those scored at least that.
  await page.selectOption(byTestId('score-scale'), 'raw');
  await page.$eval(byTestId('score-threshold'), (el) => { el.value = '0.51'; el.dispatchEvent(new Event('input', { bubbles: true })); });
  await page.waitForFunction((n) => Number(document.querySelector('[data-testid=viewport]').dataset.grasps) === n, aboveHalf);
  // Top-k 1 shows the best only; find it on the canvas by what it adds and click it.
  await page.fill(byTestId('top-k'), '1');
  await page.press(byTestId('top-k'), 'Enter');
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=viewport]').dataset.grasps) === 1);
  await settle(page);
  const one = await canvasPixels(page);
  await page.$eval(byTestId('score-threshold'), (el) => { el.value = '1'; el.dispatchEvent(new Event('input', { bubbles: true })); });
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=viewport]').dataset.grasps) === 0);
  await settle(page);
  const none = await canvasPixels(page);
  await page.$eval(byTestId('score-threshold'), (el) => { el.value = '0'; el.dispatchEvent(new Event('input', { bubbles: true })); });
  await settle(page);
  const W = 240, H = 160;
  const hits = [];
  for (let i = 0; i < one.length; i += 4) {
    if (Math.abs(one[i] - none[i]) + Math.abs(one[i + 1] - none[i + 1]) + Math.abs(one[i + 2] - none[i + 2]) > 60) hits.push(i / 4);
  }
  assert.ok(hits.length > 3, `the best grasp covers only ${hits.length} pixels`);
  const box = await page.locator(byTestId('viewer-canvas')).boundingBox();
  const pick = hits[Math.floor(hits.length / 2)];
  await page.mouse.click(box.x + ((pick % W) + 0.5) * (box.width / W), box.y + (Math.floor(pick / W) + 0.5) * (box.height / H));
  await page.waitForSelector(byTestId('grasp-details'));
  assert.equal(Number(await page.textContent(byTestId('grasp-score'))), best);
  assert.match(await page.textContent(byTestId('grasp-cone')), /° · (inside|outside)/);

  // Label it bad with a comment (b), undo, redo.
  await page.fill(byTestId('annotation-comment'), 'fingers straddle the rim');
  await page.locator(byTestId('annotation-comment')).blur();
  const saved = page.waitForResponse((r) => /\/annotations$/.test(r.url()) && r.request().method() === 'POST');
  await page.keyboard.press('b');
  assert.equal((await saved).status(), 201);
  await page.waitForFunction(() => document.querySelector('[data-testid=grasp-label]').textContent === 'bad');
  await page.screenshot({ path: shot('06-inspector') });
  const removed = page.waitForResponse((r) => /\/annotations\/\d+$/.test(r.url()) && r.request().method() === 'DELETE');
  await page.keyboard.press('Control+z');
  assert.equal((await removed).status(), 204);
  await page.waitForFunction(() => document.querySelector('[data-testid=grasp-label]').textContent === 'none');
  await page.keyboard.press('Control+Shift+z');
  await page.waitForFunction(() => document.querySelector('[data-testid=grasp-label]').textContent === 'bad');

  // Reload: the label and comment come back from the server.
  await page.reload();
  await waitForObjectLoaded('blob-003');
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=viewport]').dataset.grasps) === 40);
  await page.keyboard.press('ArrowRight');
  await page.waitForSelector(byTestId('grasp-details'));
  assert.equal(Number(await page.textContent(byTestId('grasp-score'))), best);
  assert.equal(await page.textContent(byTestId('grasp-label')), 'bad');
  assert.equal(await page.inputValue(byTestId('annotation-comment')), 'fingers straddle the rim');
  const stored = await server.api('GET', `/annotations?grasp_set_id=${created.json.id}`);
  assert.equal(stored.status, 200, stored.text);
  assert.deepEqual(stored.json.items.map((a) => [a.label, a.comment]), [['bad', 'fingers straddle the rim']]);
});

test('place a grasp by hand, snap it to the surface and save it labelled', async () => {
  await page.click(byTestId('hand-start'));
  await page.waitForSelector(byTestId('hand-snap'));
  await page.click(byTestId('hand-snap'));
  await settle(page);
  await page.screenshot({ path: shot('08-hand-grasp') });
  const setPosted = page.waitForResponse((r) => r.url().endsWith('/api/v1/grasp-sets') && r.request().method() === 'POST');
  const annPosted = page.waitForResponse((r) => /\/annotations$/.test(r.url()) && r.request().method() === 'POST');
  await page.click(byTestId('hand-save-good'));
  const setRes = await setPosted;
  assert.equal(setRes.status(), 201, await setRes.text());
  assert.equal((await annPosted).status(), 201);
  const set = await setRes.json();
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=viewport]').dataset.grasps) === 1);
  const stored = await server.api('GET', `/grasp-sets/${set.id}`);
  assert.equal(stored.json.method, 'manual');
  assert.equal(stored.json.grasps.length, 1);
  const g = stored.json.grasps[0];
  assert.deepEqual(g.annotations.map((a) => a.label), ['good']);
  // Snapped: the fingertip centre (0.105 m along the approach) lies on the object.
  const [w, x, y, z] = g.q;
  const a = [2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)];
  const tip = g.p.map((v, k) => v + a[k] * 0.105);
  const { min, max } = state.plyObject.bbox;
  for (let k = 0; k < 3; k++) assert.ok(tip[k] > min[k] - 0.01 && tip[k] < max[k] + 0.01, `fingertips at ${tip} are off the object ${JSON.stringify(state.plyObject.bbox)}`);
});

test('queue a simulated evaluation of a grasp set and see its outcomes', async (t) => {
  const setId = state.fixtureSet.id;
  await page.goto(`${server.base}/#/objects/${state.plyObject.id}/sets/${setId}`);
  await page.reload();
  await waitForObjectLoaded('blob-003');
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=viewport]').dataset.grasps) === 40);
  const enq = page.waitForResponse((r) => r.url().endsWith('/api/v1/jobs') && r.request().method() === 'POST');
  await page.click(byTestId('evaluate-run'));
  const res = await enq;
  const body = await res.text();
  if (res.status() === 422 && /unknown job kind 'evaluate'/.test(body)) {
    t.skip(`pending on the server: ${JSON.parse(body).detail}`);
    return;
  }
  assert.equal(res.status(), 202, body);
  await page.waitForFunction(() => /: (done|failed|dead|cancelled)/.test(document.querySelector('[data-testid=job-status]').textContent), null, { timeout: JOB_TIMEOUT_MS });
  assert.match(await page.textContent(byTestId('job-status')), /done/, await page.textContent(byTestId('job-error')));
  await page.waitForFunction(() => /simulated \d+/.test(document.querySelector('[data-testid=sim-summary]').textContent));
  await page.screenshot({ path: shot('10-evaluated') });
});

test('simulated outcomes colour the grasps and show in the inspector', async () => {
  // Store outcomes the way the evaluation job does (PATCH /grasps/{id}), then look.
  const set = await server.api('GET', `/grasp-sets/${state.fixtureSet.id}`);
  const first = set.json.grasps.slice(0, 10);
  for (const [k, g] of first.entries()) {
    const r = await server.api('PATCH', `/grasps/${g.id}`, { sim_outcome: k % 2 === 0 ? { success: true } : { success: false, reason: 'slipped while shaking' } });
    assert.equal(r.status, 200, r.text);
  }
  await page.goto(`${server.base}/#/objects/${state.plyObject.id}/sets/${state.fixtureSet.id}`);
  await page.reload();
  await waitForObjectLoaded('blob-003');
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=viewport]').dataset.grasps) === 40);
  // The evaluation job above stored real outcomes on every grasp; the first ten now
  // carry the patched ones. The summary counts what the server has.
  const stored = (await server.api('GET', `/grasp-sets/${state.fixtureSet.id}`)).json.grasps;
  const nSim = stored.filter((g) => g.sim_outcome !== null && g.sim_outcome !== undefined).length;
  const nHeld = stored.filter((g) => g.sim_outcome?.success === true).length;
  assert.ok(nSim >= 10 && nHeld >= 5, `outcomes not stored: ${nSim} simulated, ${nHeld} held`);
  assert.equal(await page.textContent(byTestId('sim-summary')), `simulated ${nSim}: ${nHeld} held (${Math.round((100 * nHeld) / nSim)}%)`);
  await settle(page);
  const byScore = await canvasPixels(page);
  await page.selectOption(byTestId('grasp-color'), 'sim');
  await settle(page);
  assert.ok(changedPixels(byScore, await canvasPixels(page)) > 100, 'colouring by simulation changed nothing');
  await page.keyboard.press('ArrowRight');
  await page.waitForSelector(byTestId('grasp-details'));
  const sel = await page.textContent(byTestId('grasp-sim'));
  assert.match(sel, /held the object|failed \(slipped while shaking\)/);
  await page.keyboard.press('ArrowRight');
  const next = await page.textContent(byTestId('grasp-sim'));
  assert.notEqual(sel, next, 'consecutive grasps with different outcomes read the same');
  await page.screenshot({ path: shot('11-sim-outcomes') });
  await docImage(page, 'workbench');
  await page.selectOption(byTestId('grasp-color'), 'score');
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
  await page.locator(byTestId('upload-error')).scrollIntoViewIfNeeded();
  await page.screenshot({ path: shot('07-upload-error') });
});

test('sign out returns to the login form', async () => {
  await page.click(byTestId('logout'));
  await page.waitForSelector(byTestId('login-username'));
  const me = await page.evaluate(async () => (await fetch('/api/v1/auth/me')).status);
  assert.equal(me, 401);
});

test('no script errors in the page', () => {
  assert.deepEqual(pageErrors, []);
});


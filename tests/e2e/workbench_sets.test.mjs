// End-to-end: what a grasp set says about itself, in the workbench and on the
// dashboards, against a real `capgrasp serve` in headless Chromium. A set keeps the cone
// it was sampled for; a filter baseline's kept ratio is its own; scores compare on a
// per-set rank; bad input gets a message next to its field, never a substitute; the
// grasp list and the 3-D view select the same grasp; a refused review form keeps what
// was typed; 1,000 grippers are drawn in one or two draw calls at a measured frame rate.

import assert from 'node:assert/strict';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { after, before, test } from 'node:test';
import { ADMIN_PASSWORD, ADMIN_USER, canvasPixels, docImage, launchBrowser, settle, shot, startServer } from './harness.mjs';

const JOB_TIMEOUT_MS = Number(process.env.CAPGRASP_E2E_JOB_TIMEOUT_MS ?? 180_000);
/**
 * The frame rate the 1,000-grasp orbit must reach in Chromium's software renderer. It
 * is always measured, reported and written to artifacts/perf/orbit-fps.json; a bar only
 * with CAPGRASP_E2E_MIN_FPS (e.g. 30 on a quiet machine), since on a shared one the load
 * of others decides the figure (0 fps is also what a starved renderer draws).
 */
const MIN_FPS = process.env.CAPGRASP_E2E_MIN_FPS ? Number(process.env.CAPGRASP_E2E_MIN_FPS) : 0;

let server, browser, page, tmp;
const state = {};
const pageErrors = [];
const byTestId = (id) => `[data-testid="${id}"]`;

before(async () => {
  tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'capgrasp-e2e-sets-'));
  server = await startServer();
  browser = await launchBrowser();
  page = await browser.context.newPage();
  page.on('pageerror', (e) => pageErrors.push(e.message));
  page.setDefaultTimeout(30_000);
  await page.setViewportSize({ width: 1400, height: 900 });
});

after(async () => {
  await browser?.close();
  await server?.stop();
  if (tmp) fs.rmSync(tmp, { recursive: true, force: true });
});

/** A closed box mesh (metres), `w` wide and deep, `hgt` tall, standing on z = 0. */
function boxPly(w = 0.06, hgt = 0.08) {
  const x = w / 2;
  const v = [[-x, -x, 0], [x, -x, 0], [x, x, 0], [-x, x, 0], [-x, -x, hgt], [x, -x, hgt], [x, x, hgt], [-x, x, hgt]];
  const f = [[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]];
  return ['ply', 'format ascii 1.0', `element vertex ${v.length}`, 'property float x', 'property float y', 'property float z',
    `element face ${f.length}`, 'property list uchar int vertex_indices', 'end_header',
    ...v.map((p) => p.join(' ')), ...f.map((t) => `3 ${t.join(' ')}`), ''].join('\n');
}

/** Approach (gripper +z) tilted `deg` from straight down, turned `az` about z. */
function graspTowards(centre, deg, az) {
  const t = (deg * Math.PI) / 180;
  const a = [Math.sin(t) * Math.cos(az), Math.sin(t) * Math.sin(az), -Math.cos(t)];
  const c = [-a[1], a[0], 0];
  const w = 1 + a[2];
  const n = Math.hypot(w, ...c) || 1;
  const q = w < 1e-9 ? [0, 1, 0, 0] : [w / n, c[0] / n, c[1] / n, c[2] / n];
  return { q, p: centre.map((v, k) => v - a[k] * 0.14) };
}

async function waitForObject(name) {
  await page.waitForFunction((n) => {
    const t = document.querySelector('[data-testid=object-title]');
    const v = document.querySelector('[data-testid=viewport]');
    return t && t.textContent === n && v && Number(v.dataset.points) > 0;
  }, name, { timeout: 60_000 });
  await settle(page, 400);
}

async function openSet(set, n) {
  await page.goto(`${server.base}/#/objects/${set.object_id}/sets/${set.id}`);
  await page.reload();
  await page.waitForFunction((k) => Number(document.querySelector('[data-testid=viewport]').dataset.grasps) === k, n, { timeout: 60_000 });
}

async function createSet(body) {
  const r = await server.api('POST', '/grasp-sets', body);
  assert.equal(r.status, 201, r.text);
  return r.json;
}

test('sign in', async () => {
  await page.goto(server.base + '/');
  await page.fill(byTestId('login-username'), ADMIN_USER);
  await page.fill(byTestId('login-password'), ADMIN_PASSWORD);
  await page.click(byTestId('login-submit'));
  await page.waitForSelector(byTestId('viewport'));
});

test('a zero or negative scale gets a message next to the field and nothing is uploaded', async () => {
  const file = path.join(tmp, 'box.ply');
  fs.writeFileSync(file, boxPly());
  let posted = 0;
  const count = (r) => { if (r.url().endsWith('/api/v1/objects') && r.method() === 'POST') posted++; };
  page.on('request', count);
  for (const bad of ['0', '-1']) {
    await page.fill(byTestId('upload-scale'), bad);
    await page.setInputFiles(byTestId('upload-input'), file);
    await page.waitForSelector(`${byTestId('upload-scale-error')}:not([hidden])`);
    assert.match(await page.textContent(byTestId('upload-scale-error')), /scale must be more than 0/);
    assert.equal(await page.inputValue(byTestId('upload-scale')), bad, 'what was typed stays in the field');
    assert.equal(await page.getAttribute(byTestId('upload-scale'), 'aria-invalid'), 'true');
  }
  await page.screenshot({ path: shot('20-scale-error') });
  page.off('request', count);
  assert.equal(posted, 0, 'a bad scale must not be sent (nor replaced by 1)');

  await page.fill(byTestId('upload-scale'), '1');
  assert.ok(await page.isHidden(byTestId('upload-scale-error')));
  const uploaded = page.waitForResponse((r) => r.url().endsWith('/api/v1/objects') && r.request().method() === 'POST');
  await page.setInputFiles(byTestId('upload-input'), file);
  const res = await uploaded;
  assert.equal(res.status(), 201, await res.text());
  state.object = await res.json();
  await waitForObject('box');
  // The object shows its scale.
  assert.match(await page.textContent(byTestId('object-info')), /scale 1 m per unit/);
});

test('half-angles of 0, -5 and 200 get a message next to the field, never a clamped value', async () => {
  const created = page.waitForResponse((r) => /\/api\/v1\/constraints$/.test(r.url()) && r.request().method() === 'POST');
  await page.click(byTestId('cone-add'));
  assert.equal((await created).status(), 201);
  await page.waitForSelector(byTestId('cone-item'));
  let patched = 0;
  const count = (r) => { if (/\/api\/v1\/constraints\/\d+$/.test(r.url()) && r.method() === 'PATCH') patched++; };
  page.on('request', count);
  for (const bad of ['0', '-5', '200']) {
    await page.fill(byTestId('cone-angle'), bad);
    await page.press(byTestId('cone-angle'), 'Enter');
    await page.waitForSelector(`${byTestId('cone-angle-error')}:not([hidden])`);
    assert.match(await page.textContent(byTestId('cone-angle-error')), /more than 0 and at most 180/);
    assert.equal(await page.inputValue(byTestId('cone-angle')), bad);
  }
  page.off('request', count);
  assert.equal(patched, 0);
  const cones = await server.api('GET', `/constraints?object_id=${state.object.id}`);
  assert.equal(cones.json.items[0].half_angle_deg, 30, 'the stored cone is unchanged');
  state.cone = cones.json.items[0];
  // A good value clears the message and is saved.
  await page.fill(byTestId('cone-angle'), '40');
  const saved = page.waitForResponse((r) => /\/api\/v1\/constraints\/\d+$/.test(r.url()) && r.request().method() === 'PATCH');
  await page.press(byTestId('cone-angle'), 'Enter');
  assert.equal((await saved).status(), 200);
  assert.ok(await page.isHidden(byTestId('cone-angle-error')));
});

test('a set sampled in the workbench keeps its cone after the cone is edited and deleted', async () => {
  await page.selectOption(byTestId('sample-method'), 'antipodal');
  await page.fill(byTestId('sample-n'), '24');
  const enq = page.waitForResponse((r) => r.url().endsWith('/api/v1/jobs') && r.request().method() === 'POST');
  await page.click(byTestId('sample-run'));
  const res = await enq;
  assert.ok(res.status() < 300, `enqueue answered ${res.status()}: ${await res.text()}`);
  assert.equal(JSON.parse(res.request().postData()).constraint_id, state.cone.id, 'the saved cone is named by id');
  await page.waitForFunction(() => /: done/.test(document.querySelector('[data-testid=job-status]').textContent), null, { timeout: JOB_TIMEOUT_MS });
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=viewport]').dataset.grasps) > 0);
  const setId = Number(/sets\/(\d+)/.exec(page.url())[1]);
  const set = (await server.api('GET', `/grasp-sets/${setId}`)).json;
  assert.equal(set.constraint_id, state.cone.id);
  assert.equal(set.cone.half_angle_deg, 40);
  const countBefore = await page.textContent(byTestId('grasp-count'));
  assert.match(countBefore, /in cone/);
  assert.match(await page.textContent(byTestId('set-summary')), /sampled for a ±40° cone/);

  // Narrow the cone to 5 degrees: the set's grasps are still judged by its own 40.
  await page.fill(byTestId('cone-angle'), '5');
  const saved = page.waitForResponse((r) => /\/api\/v1\/constraints\/\d+$/.test(r.url()) && r.request().method() === 'PATCH');
  await page.press(byTestId('cone-angle'), 'Enter');
  assert.equal((await saved).status(), 200);
  await settle(page);
  assert.equal(await page.textContent(byTestId('grasp-count')), countBefore);
  const again = (await server.api('GET', `/grasp-sets/${setId}`)).json;
  assert.equal(again.cone.half_angle_deg, 40);
  assert.equal(again.constraint.half_angle_deg, 5, 'the constraint itself did change');
  assert.deepEqual(again.grasps.map((g) => g.in_cone), set.grasps.map((g) => g.in_cone));

  // Deleted: the dashboards still put the set under alpha 40, not "no cone".
  assert.equal((await server.api('DELETE', `/constraints/${state.cone.id}`)).status, 204);
  const runs = await page.goto(`${server.base}/dash/runs`);
  assert.equal(runs.status(), 200);
  const row = page.locator(`tr[data-set-id="${setId}"]`);
  assert.match(await row.textContent(), /40°/);
  await page.goto(`${server.base}/dash/methods`);
  const antipodal = page.locator('td[data-method="antipodal"][data-alpha="40"]');
  assert.equal(await antipodal.count(), 1, await page.content());
  state.sampledSet = setId;
});

test("the kept ratio shown for a filter baseline equals its params, in the workbench and on the dashboards", async () => {
  const centre = [0, 0, 0.04];
  // graspnet-filter sampled 200 and kept the 29 inside its 30 degree cone.
  const grasps = Array.from({ length: 29 }, (_, i) => ({ ...graspTowards(centre, i, i * 0.9), score: 0.0006 - i * 0.00001 }));
  const set = await createSet({
    object_id: state.object.id, name: 'filtered', method: 'graspnet-filter', grasps,
    cone: { axis: [0, 0, -1], half_angle_deg: 30 },
    params: { n: 200, kept_ratio: 0.145, cone: { axis: [0, 0, -1], half_angle_deg: 30 } },
  });
  state.filterSet = set;
  await openSet(set, 29);
  const summary = await page.textContent(byTestId('set-summary'));
  assert.match(summary, /200 sampled, 171 discarded outside the cone, 29 kept \(kept ratio 14\.5%\)/);
  // Scores peaking at 0.0006 still spread over the whole colour scale: ranks 0..1.
  await page.keyboard.press('ArrowRight');
  assert.equal(await page.textContent(byTestId('grasp-rank')), '1.00');
  assert.equal(Number(await page.textContent(byTestId('grasp-score'))), 0.0006);

  await page.goto(`${server.base}/dash/runs`);
  assert.equal((await page.textContent(`tr[data-set-id="${set.id}"] [data-testid=set-kept]`)).trim(), '14.5%');
  await page.goto(`${server.base}/dash/review/sets/${set.id}`);
  assert.equal((await page.textContent('[data-testid=set-kept]')).trim(), '14.5%');
  await page.goto(`${server.base}/dash/methods`);
  const cell = page.locator('td[data-method="graspnet-filter"][data-alpha="30"] .kept');
  assert.equal((await cell.textContent()).trim(), '14.5%');
});

test('the grasp list selects the same grasp as a click in 3-D, and the other way round', async () => {
  const centre = [0, 0, 0.04];
  const grasps = Array.from({ length: 30 }, (_, i) => ({ ...graspTowards(centre, (i % 10) * 4, i * 0.6), score: 0.5 + i * 0.01 }));
  const set = await createSet({ object_id: state.object.id, name: 'list', method: 'import', grasps });
  await openSet(set, 30);
  // Clicking a row selects that grasp: its number shows in the inspector.
  const row = page.locator(`${byTestId('grasp-row')}`).nth(4);
  const idx = (await row.locator('td').first().textContent()).trim();
  await row.click();
  assert.match(await page.textContent(byTestId('grasp-number')), new RegExp(`^#${idx} `));
  assert.match(await row.getAttribute('class'), /sel/);
  // Hovering another row outlines that grasp on the canvas.
  const plain = await canvasPixels(page);
  await page.locator(byTestId('grasp-row')).nth(12).hover();
  await settle(page, 300);
  const hovered = await canvasPixels(page);
  let changed = 0;
  for (let i = 0; i < plain.length; i += 4) if (Math.abs(plain[i] - hovered[i]) + Math.abs(plain[i + 2] - hovered[i + 2]) > 40) changed++;
  assert.ok(changed > 3, `the hovered grasp's outline changed ${changed} pixels`);

  // A click in 3-D on the only shown grasp marks its row.
  await page.mouse.move(5, 5);
  await page.fill(byTestId('top-k'), '1');
  await page.press(byTestId('top-k'), 'Enter');
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=viewport]').dataset.grasps) === 1);
  await page.keyboard.press('Escape');
  await settle(page);
  const one = await canvasPixels(page);
  // None simulated: the "held" filter shows nothing.
  await page.selectOption(byTestId('list-sim-filter'), 'held');
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=viewport]').dataset.grasps) === 0);
  await settle(page);
  const none = await canvasPixels(page);
  await page.selectOption(byTestId('list-sim-filter'), '');
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=viewport]').dataset.grasps) === 1);
  await settle(page);
  const W = 240, H = 160, hits = [];
  for (let i = 0; i < one.length; i += 4) if (Math.abs(one[i] - none[i]) + Math.abs(one[i + 1] - none[i + 1]) + Math.abs(one[i + 2] - none[i + 2]) > 60) hits.push(i / 4);
  assert.ok(hits.length > 3, `the best grasp covers ${hits.length} pixels`);
  const box = await page.locator(byTestId('viewer-canvas')).boundingBox();
  const pick = hits[Math.floor(hits.length / 2)];
  await page.mouse.click(box.x + ((pick % W) + 0.5) * (box.width / W), box.y + (Math.floor(pick / W) + 0.5) * (box.height / H));
  await page.waitForSelector(byTestId('grasp-details'));
  const number = /^#(\d+)/.exec(await page.textContent(byTestId('grasp-number')))[1];
  const selectedRow = page.locator(`${byTestId('grasp-row')}.sel`);
  assert.equal(await selectedRow.count(), 1);
  assert.equal((await selectedRow.locator('td').first().textContent()).trim(), number);
  assert.equal(number, '29', 'the best-scored grasp is number 29');
  await page.screenshot({ path: shot('21-grasp-list') });
  await docImage(page, 'grasp-list');

  // Filters by label and by simulated outcome narrow the list and the view together.
  await page.keyboard.press('g');
  await page.waitForFunction(() => document.querySelector('[data-testid=grasp-label]')?.textContent === 'good');
  await page.selectOption(byTestId('list-label-filter'), 'good');
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=viewport]').dataset.grasps) === 1);
  assert.equal(await page.locator(byTestId('grasp-row')).count(), 1);
  await page.selectOption(byTestId('list-label-filter'), '');
  await page.selectOption(byTestId('list-sim-filter'), 'held');
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=viewport]').dataset.grasps) === 0);
  await page.selectOption(byTestId('list-sim-filter'), '');
});

test('a refused review form shows its message next to the form and keeps what was chosen', async () => {
  const set = state.filterSet;
  await page.goto(`${server.base}/dash/review/sets/${set.id}`);
  await page.selectOption('[data-testid=state-form] select[name=state]', 'rejected');
  await page.selectOption('[data-testid=state-form] select[name=verdict]', 'disagree');
  const [res] = await Promise.all([
    page.waitForResponse((r) => r.url().endsWith(`/dash/review/sets/${set.id}/state`)),
    page.click('[data-testid=state-form] button[type=submit]'),
  ]);
  assert.equal(res.status(), 422);
  await page.waitForSelector('[data-testid=state-form-error]');
  assert.match(await page.textContent('[data-testid=state-form-error]'), /reason/);
  assert.equal(await page.inputValue('[data-testid=state-form] select[name=state]'), 'rejected');
  assert.equal(await page.inputValue('[data-testid=state-form] select[name=verdict]'), 'disagree');
  assert.ok(await page.isVisible('[data-testid=review-history]'), 'the page is the set page, not a bare error page');
  await page.screenshot({ path: shot('22-review-form-error') });
  // With the reason it goes through.
  await page.fill('[data-testid=state-form] textarea[name=comment]', 'scores on a different scale');
  await Promise.all([page.waitForNavigation(), page.click('[data-testid=state-form] button[type=submit]')]);
  assert.equal((await page.textContent('[data-testid=review-state]')).trim(), 'rejected');

  // The comment form keeps its typed verdict too.
  await page.selectOption('[data-testid=comment-form] select[name=verdict]', 'comment');
  const [res2] = await Promise.all([
    page.waitForResponse((r) => r.url().endsWith(`/dash/review/sets/${set.id}/comment`)),
    page.click('[data-testid=comment-form] button[type=submit]'),
  ]);
  assert.equal(res2.status(), 422);
  assert.match(await page.textContent('[data-testid=comment-form-error]'), /comment/);
});

test('objects are renamed and deleted from the workbench', async () => {
  const file = path.join(tmp, 'spare.ply');
  fs.writeFileSync(file, boxPly(0.04, 0.04));
  await page.goto(`${server.base}/`);
  await page.waitForSelector(byTestId('viewport'));
  const uploaded = page.waitForResponse((r) => r.url().endsWith('/api/v1/objects') && r.request().method() === 'POST');
  await page.setInputFiles(byTestId('upload-input'), file);
  const obj = await (await uploaded).json();
  await waitForObject('spare');
  // An empty name is refused next to the field, with what was typed kept.
  await page.fill(byTestId('object-name'), '   ');
  await page.click(byTestId('object-rename'));
  await page.waitForSelector(`${byTestId('object-error')}:not([hidden])`);
  assert.match(await page.textContent(byTestId('object-error')), /name must not be empty/);
  await page.fill(byTestId('object-name'), 'spare box');
  const renamed = page.waitForResponse((r) => r.url().endsWith(`/api/v1/objects/${obj.id}`) && r.request().method() === 'PATCH');
  await page.click(byTestId('object-rename'));
  assert.equal((await renamed).status(), 200);
  await page.waitForFunction(() => document.querySelector('[data-testid=object-title]').textContent === 'spare box');
  assert.ok(await page.locator(`${byTestId('object-item')}:has-text("spare box")`).count());
  // Delete takes a second click.
  await page.click(byTestId('object-delete'));
  assert.match(await page.textContent(byTestId('object-delete')), /again/);
  const deleted = page.waitForResponse((r) => r.url().endsWith(`/api/v1/objects/${obj.id}`) && r.request().method() === 'DELETE');
  await page.click(byTestId('object-delete'));
  assert.equal((await deleted).status(), 204);
  await page.waitForFunction(() => ![...document.querySelectorAll('[data-testid=object-item]')].some((li) => li.textContent.includes('spare box')));
});

test('1,000 grasps are drawn in one or two draw calls; the frame rate of an orbit is measured', async () => {
  const centre = [0, 0, 0.04];
  const grasps = Array.from({ length: 1000 }, (_, i) => ({ ...graspTowards(centre, (i * 7) % 80, i * 0.37), score: (i % 97) / 97 }));
  const set = await createSet({ object_id: state.object.id, name: 'thousand', method: 'import', grasps });
  await openSet(set, 1000);
  await settle(page, 600);
  // Draw calls of one frame with and without the grasps: the grippers add at most two.
  const callsWith = Number(await page.getAttribute(byTestId('viewport'), 'data-draw-calls'));
  await page.selectOption(byTestId('list-sim-filter'), 'held');
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=viewport]').dataset.grasps) === 0);
  await settle(page, 300);
  const callsWithout = Number(await page.getAttribute(byTestId('viewport'), 'data-draw-calls'));
  await page.selectOption(byTestId('list-sim-filter'), '');
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=viewport]').dataset.grasps) === 1000);
  await settle(page, 300);
  assert.ok(callsWith - callsWithout <= 2 && callsWith > callsWithout, `grippers took ${callsWith - callsWithout} draw calls (${callsWith} with, ${callsWithout} without)`);

  const fps = async () => {
    await page.click(byTestId('view-spin'));
    await settle(page, 500);
    const f0 = Number(await page.getAttribute(byTestId('viewport'), 'data-frames'));
    const t0 = Date.now();
    await page.waitForTimeout(3000);
    const f1 = Number(await page.getAttribute(byTestId('viewport'), 'data-frames'));
    const rate = ((f1 - f0) * 1000) / (Date.now() - t0);
    await page.click(byTestId('view-spin'));
    return rate;
  };
  const showing = (n) => page.waitForFunction((k) => Number(document.querySelector('[data-testid=viewport]').dataset.grasps) === k, n);
  // The default style: above AUTO_COMPACT_ABOVE grasps, the compact glyph.
  const style = await page.getAttribute(byTestId('viewport'), 'data-gripper-style');
  assert.equal(style, 'compact');
  const withGrasps = await fps();
  await page.screenshot({ path: shot('23-thousand-grasps') });
  // The full Panda outline of every grasp, for the record.
  await page.selectOption(byTestId('gripper-style'), 'full');
  await page.waitForFunction(() => document.querySelector('[data-testid=viewport]').dataset.gripperStyle === 'full');
  await settle(page, 300);
  const callsFull = Number(await page.getAttribute(byTestId('viewport'), 'data-draw-calls'));
  assert.ok(callsFull - callsWithout <= 2, `the full outlines took ${callsFull - callsWithout} draw calls`);
  const withFull = await fps();
  await page.screenshot({ path: shot('23-thousand-grasps-full') });
  await page.selectOption(byTestId('gripper-style'), 'auto');
  await page.selectOption(byTestId('list-sim-filter'), 'held');
  await showing(0);
  const without = await fps();
  await page.selectOption(byTestId('list-sim-filter'), '');
  await showing(1000);
  const antialias = await page.getAttribute(byTestId('viewport'), 'data-antialias');
  console.log(`# orbit frame rate at 1400x900 in Chromium's software renderer (antialias ${antialias}): ${withGrasps.toFixed(1)} fps with 1,000 compact grasps, ${withFull.toFixed(1)} with their full outlines, ${without.toFixed(1)} without`);
  const perf = path.join(path.dirname(shot('x')), '..', 'perf');
  fs.mkdirSync(perf, { recursive: true });
  fs.writeFileSync(path.join(perf, 'orbit-fps.json'), JSON.stringify({
    grasps: 1000, style, fps_with: withGrasps, fps_with_full_outline: withFull, fps_without: without,
    draw_calls_with: callsWith, draw_calls_full_outline: callsFull, draw_calls_without: callsWithout, antialias: antialias === 'true',
    min_fps: MIN_FPS,
  }, null, 2));
  assert.ok(withGrasps > 0 && without > 0 && withFull > 0, 'the orbit draws frames');
  if (MIN_FPS > 0) {
    assert.ok(withGrasps >= MIN_FPS, `${withGrasps.toFixed(1)} fps with 1,000 grasps (${without.toFixed(1)} without); want at least ${MIN_FPS} (CAPGRASP_E2E_MIN_FPS)`);
  }
});

test('layout: the job and the set summary stay in view; the 3-D view keeps half the width at 1000x700', async () => {
  await openSet(state.filterSet, 29);
  const inView = async (id) => {
    const b = await page.locator(byTestId(id)).boundingBox();
    const vp = page.viewportSize();
    return b && b.y >= 0 && b.y + b.height <= vp.height;
  };
  for (const size of [{ width: 1400, height: 900 }, { width: 1000, height: 700 }]) {
    await page.setViewportSize(size);
    await settle(page, 300);
    // Scrolled to the bottom of the sidebar, the status strip is still on screen.
    await page.$eval('.sidebar', (el) => { el.scrollTop = el.scrollHeight; });
    await settle(page, 100);
    assert.ok(await inView('set-summary'), `set summary out of view at ${size.width}x${size.height}`);
    const method = await page.locator(byTestId('sample-method')).boundingBox();
    const sidebar = await page.locator('.sidebar').boundingBox();
    assert.ok(method.x + method.width <= sidebar.x + sidebar.width, 'the Method select overflows the sidebar');
    const view = await page.locator(byTestId('viewport')).boundingBox();
    assert.ok(view.width >= size.width / 2 - 1, `the 3-D view is ${view.width} px of ${size.width}`);
    // Sections fold.
    await page.click(`${byTestId('panel-display')} > summary`);
    assert.ok(await page.isHidden(byTestId('point-size')));
    await page.click(`${byTestId('panel-display')} > summary`);
    await page.screenshot({ path: shot(`24-layout-${size.width}x${size.height}`) });
  }
  await page.setViewportSize({ width: 1400, height: 900 });
});

test('every input in the workbench has a label tied to it', async () => {
  const unlabelled = await page.$$eval('input:not([type=hidden]):not([type=file]), select, textarea', (els) =>
    els.filter((el) => !el.closest('[hidden]') && !(el.labels && el.labels.length) && !el.getAttribute('aria-label') && !el.getAttribute('aria-labelledby'))
      .map((el) => el.dataset.testid || el.id || el.outerHTML.slice(0, 60)));
  assert.deepEqual(unlabelled, []);
});

test('the bundle is compressed and cached by its hash, the HTML is not cached', async () => {
  const html = await fetch(`${server.base}/`, { headers: { 'Accept-Encoding': 'gzip' } });
  assert.equal(html.headers.get('cache-control'), 'no-cache');
  const text = await html.text();
  const js = /src="(\/assets\/[^"]+\.js)"/.exec(text)[1];
  const res = await fetch(`${server.base}${js}`, { headers: { 'Accept-Encoding': 'gzip' } });
  assert.equal(res.headers.get('cache-control'), 'public, max-age=31536000, immutable');
  assert.equal(res.headers.get('content-encoding'), 'gzip');
});

test('no script errors in the page', () => {
  assert.deepEqual(pageErrors, []);
});

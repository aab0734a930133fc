// End-to-end: the server-rendered dashboards in headless Chromium against a real
// `capgrasp serve`. A benchmark run is registered through its HTTP endpoint, the user
// signs in through the dashboard's login form, and the plots are checked as drawn:
// SVG elements present with real geometry, legends with the stored AUCs.

import assert from 'node:assert/strict';
import { after, before, test } from 'node:test';
import { ADMIN_PASSWORD, ADMIN_TOKEN, ADMIN_USER, launchBrowser, shot, startServer } from './harness.mjs';

let server, browser, page, runId, projectId;
const pageErrors = [];

function benchmarkRun(project) {
  const methods = [['capgrasp-cr', 0.41, 0.99], ['capgrasp-nr', 0.33, 0.97], ['graspnet-filter', 0.22, 0.28]];
  const metrics = [];
  const results = [];
  for (const [method, auc, kept] of methods) {
    for (const alpha of [30, 60, 90]) {
      const curve = [];
      for (let i = 0; i <= 20; i++) curve.push([i * 0.02, Math.max(0, 1 - i * (1 - auc) / 20)]);
      metrics.push({ method, alpha_deg: alpha, auc: auc + alpha / 1000, kept_ratio: kept, success_rate: auc + 0.2,
        grasps: 6400, sampling_time_s: 0.5 + alpha / 100, curve });
      for (const object of ['mug', 'bowl', 'bottle']) {
        results.push({ object, method, alpha_deg: alpha, sector: 0, grasps: 200, kept: Math.round(200 * kept),
          successes: Math.round(200 * auc) });
      }
    }
  }
  return { project_id: project, name: 'e2e run', config: { seed: 1, weights: 'capgrasp.safetensors' },
    duration_s: 312, metrics, results };
}

before(async () => {
  server = await startServer();
  const projects = await server.api('GET', '/projects');
  projectId = projects.json.items.find((p) => p.name === 'Demo').id;
  const r = await fetch(`${server.base}/dash/benchmark-runs`, {
    method: 'POST',
    headers: { Authorization: `Bearer ${ADMIN_TOKEN}`, 'Content-Type': 'application/json' },
    body: JSON.stringify(benchmarkRun(projectId)),
  });
  const body = await r.text();
  assert.equal(r.status, 201, body);
  runId = JSON.parse(body).id;
  browser = await launchBrowser();
  page = await browser.context.newPage();
  page.on('pageerror', (e) => pageErrors.push(e.message));
  page.setDefaultTimeout(30_000);
});

after(async () => {
  await browser?.close();
  await server?.stop();
});

test('the dashboard sends a signed-out browser to its login form', async () => {
  await page.goto(`${server.base}/dash/methods?run=${runId}`);
  assert.match(page.url(), /\/dash\/login\?next=/);
  await page.fill('input[name=username]', ADMIN_USER);
  await page.fill('input[name=password]', ADMIN_PASSWORD);
  await Promise.all([page.waitForNavigation(), page.click('button[type=submit]')]);
  assert.match(page.url(), new RegExp(`/dash/methods\\?run=${runId}$`));
  assert.equal((await page.textContent('[data-testid=signed-in]')).trim(), ADMIN_USER);
});

test('Table I shows the stored AUCs with the best in bold', async () => {
  const cell = await page.textContent('td[data-method="capgrasp-cr"][data-alpha="30"]');
  assert.equal(cell.replace(/\s+/g, ' ').trim(), '0.440 / 99.0%');
  const bold = await page.$$eval('[data-testid=table-one] td b', (els) => els.map((e) => e.textContent));
  assert.ok(bold.includes('0.440') && bold.includes('0.470') && bold.includes('0.500'), bold.join());
});

test('the curves are drawn: one SVG per half-angle, a path per method, AUC in the legend', async () => {
  for (const alpha of [30, 60, 90]) {
    const sel = `svg[data-testid="curves-plot-${alpha}"]`;
    await page.waitForSelector(sel);
    const info = await page.$eval(sel, (svg) => {
      const box = svg.getBoundingClientRect();
      const paths = [...svg.querySelectorAll('g.series path')].map((p) => ({
        d: p.getAttribute('d'), length: p.getTotalLength(), width: p.getBBox().width,
      }));
      const legend = [...svg.querySelectorAll('g.legend text')].map((t) => t.textContent);
      const ticks = svg.querySelectorAll('g.tick-labels text').length;
      return { w: box.width, h: box.height, paths, legend, ticks,
        xLabel: svg.querySelector('.x-label')?.textContent, yLabel: svg.querySelector('.y-label')?.textContent };
    });
    assert.ok(info.w > 200 && info.h > 100, `plot laid out: ${info.w}x${info.h}`);
    assert.equal(info.paths.length, 3);
    for (const p of info.paths) {
      assert.ok(p.d && p.d.startsWith('M'), 'path has geometry');
      assert.ok(p.length > 50 && p.width > 50, `path drawn with extent (${p.length.toFixed(0)} px)`);
    }
    const auc = (0.41 + alpha / 1000).toFixed(3);
    assert.ok(info.legend.includes(`capgrasp-cr (AUC ${auc})`), info.legend.join(' | '));
    assert.ok(info.ticks >= 6, 'axes have tick labels');
    assert.match(info.xLabel, /coverage/);
    assert.match(info.yLabel, /success rate/);
  }
  await page.screenshot({ path: shot('dash-01-methods'), fullPage: true });
});

test('the scatter puts any metric on the x-axis', async () => {
  await page.selectOption('select[name=x]', 'sampling_time');
  await page.selectOption('select[name=y]', 'success_rate');
  await Promise.all([page.waitForNavigation(), page.click('[data-testid=methods-filters] button[type=submit]')]);
  const marks = await page.$$eval('svg[data-testid=scatter-plot] g.series circle', (cs) =>
    cs.map((c) => [Number(c.getAttribute('cx')), Number(c.getAttribute('cy'))]));
  assert.equal(marks.length, 9, 'three methods at three half-angles');
  const xs = new Set(marks.map(([x]) => Math.round(x)));
  assert.ok(xs.size >= 3, 'points spread along x');
  assert.match(await page.textContent('svg[data-testid=scatter-plot] .x-label'), /sampling time \(s/);
});

test('the SVG and CSV downloads answer with the plot and the table', async () => {
  const cookies = await browser.context.cookies();
  const cookie = cookies.map((c) => `${c.name}=${c.value}`).join('; ');
  const svg = await fetch(`${server.base}/dash/methods/curves.svg?run=${runId}&alpha=60`, { headers: { cookie } });
  assert.equal(svg.status, 200);
  assert.equal(svg.headers.get('content-type'), 'image/svg+xml');
  const text = await svg.text();
  assert.equal((text.match(/<path /g) ?? []).length, 3);
  const csv = await fetch(`${server.base}/dash/methods/table.csv?run=${runId}`, { headers: { cookie } });
  const rows = (await csv.text()).trim().split('\n');
  assert.equal(rows.length, 1 + 9);
});

test('the PNG button renders the plot to an image', async () => {
  await page.goto(`${server.base}/dash/methods?run=${runId}`);
  const [download] = await Promise.all([
    page.waitForEvent('download'),
    page.click('button.png[data-plot="curves-plot-30"]'),
  ]);
  assert.equal(download.suggestedFilename(), 'curves-plot-30.png');
  assert.deepEqual(pageErrors, []);
});

test('the review page of a set and the runs page render for the signed-in user', async () => {
  await page.goto(`${server.base}/dash/runs?project=${projectId}`);
  await page.waitForSelector('[data-testid=bench-table]');
  assert.match(await page.textContent('[data-testid=bench-table]'), /e2e run/);
  await page.goto(`${server.base}/dash/activity?project=${projectId}`);
  assert.match(await page.textContent('[data-testid=activity-table]'), /benchmark_run\.created/);
  await page.screenshot({ path: shot('dash-02-activity') });
  assert.deepEqual(pageErrors, []);
});

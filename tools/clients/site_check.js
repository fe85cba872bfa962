#!/usr/bin/env node
// Checks a release written by `closecap publish` in a real browser: Playwright (playwright-core) driving
// Debian's Chromium (/usr/bin/chromium, headless, software WebGL).
//
//   node tools/clients/site_check.js RELEASE_DIR [--http] [--json OUT.json] [--chromium PATH]
//
// Over file:// (and, with --http, also over a local static HTTP server):
//   - index.html loads without console errors and lists every take of database.json (a link to its page);
//     the session, object and QA filters show exactly the matching takes;
//   - every take page loads take.glb into the viewer with no console error, page error or failed request;
//   - the canvas is not blank, and shows different pixels at t = 0 and t = 1 s (or the end of a shorter take);
//   - moving the scrubber moves the animation (viewer time and pixels follow), Play advances time;
//   - with previews (publish --previews): the index shows every take's thumbnail (the image loads,
//     naturalWidth > 0), the take page's <video> (muted, loop) loads preview.mp4 and lasts the take's
//     duration within one video frame;
//   - no link of the release is broken: every href/src/poster of every page names an existing file.
// Prints one line per check and "N passed, M failed"; exits 1 when a check failed.
'use strict';
const fs = require('fs');
const path = require('path');
const http = require('http');
const { chromium } = require('playwright-core');

function parseArgs(argv) {
  const a = { dir: null, http: false, json: null, chromium: '/usr/bin/chromium' };
  for (let i = 2; i < argv.length; i++) {
    if (argv[i] === '--http') a.http = true;
    else if (argv[i] === '--json') a.json = argv[++i];
    else if (argv[i] === '--chromium') a.chromium = argv[++i];
    else if (!a.dir) a.dir = argv[i];
    else throw new Error('unexpected argument ' + argv[i]);
  }
  if (!a.dir) throw new Error('usage: site_check.js RELEASE_DIR [--http] [--json OUT] [--chromium PATH]');
  a.dir = path.resolve(a.dir);
  return a;
}

const results = [];
function check(name, ok, detail) {
  results.push({ name, ok: !!ok, detail: detail || '' });
  console.log((ok ? 'ok   ' : 'FAIL ') + name + (detail ? ' (' + detail + ')' : ''));
}

const MIME = { '.html': 'text/html', '.js': 'text/javascript', '.css': 'text/css', '.json': 'application/json',
               '.svg': 'image/svg+xml', '.png': 'image/png', '.glb': 'model/gltf-binary', '.mp4': 'video/mp4' };
function serve(dir) {
  return new Promise((resolve) => {
    const server = http.createServer((req, res) => {
      const rel = decodeURIComponent(new URL(req.url, 'http://x').pathname).replace(/^\/+/, '');
      const file = path.join(dir, rel || 'index.html');
      if (!file.startsWith(dir) || !fs.existsSync(file) || !fs.statSync(file).isFile()) {
        res.writeHead(404);
        return res.end('not found');
      }
      res.writeHead(200, { 'Content-Type': MIME[path.extname(file)] || 'application/octet-stream' });
      fs.createReadStream(file).pipe(res);
    });
    server.listen(0, '127.0.0.1', () => resolve(server));
  });
}

// Opens a page and records console errors, page errors and failed requests.
async function open(context, url) {
  const page = await context.newPage();
  const errors = [];
  page.on('console', (m) => { if (m.type() === 'error') errors.push('console: ' + m.text()); });
  page.on('pageerror', (e) => errors.push('pageerror: ' + e.message));
  page.on('requestfailed', (r) => errors.push('requestfailed: ' + r.url() + ' ' + (r.failure() || {}).errorText));
  page.on('response', (r) => { if (r.status() >= 400) errors.push('http ' + r.status() + ': ' + r.url()); });
  await page.goto(url, { waitUntil: 'load' });
  return { page, errors };
}

// Every href/src of the page that is not external must name an existing file of the release.
async function brokenLinks(page, pageFile, dir) {
  const refs = await page.evaluate(() => {
    const out = [];
    document.querySelectorAll('a[href], link[href]').forEach((e) => out.push(e.getAttribute('href')));
    document.querySelectorAll('img[src], script[src], video[src], source[src]').forEach((e) => out.push(e.getAttribute('src')));
    document.querySelectorAll('video[poster]').forEach((e) => out.push(e.getAttribute('poster')));
    return out;
  });
  const broken = [];
  for (const ref of refs) {
    if (/^(https?:|mailto:|data:|#)/.test(ref)) continue;
    const target = path.resolve(path.dirname(pageFile), decodeURIComponent(ref.split('#')[0].split('?')[0]));
    if (!target.startsWith(dir) || !fs.existsSync(target)) broken.push(ref);
  }
  return { count: refs.length, broken };
}

// Pixels of the viewer's canvas that differ from the stored frame (and how many are not background).
async function grab(page, store) {
  return page.evaluate((store) => {
    const gl = document.getElementById('canvas');
    const c = document.createElement('canvas');
    c.width = gl.width;
    c.height = gl.height;
    const ctx = c.getContext('2d');
    ctx.drawImage(gl, 0, 0);
    const d = ctx.getImageData(0, 0, c.width, c.height).data;
    const bg = [d[0], d[1], d[2]];
    let differ = 0, foreground = 0;
    const prev = window.__closecapFrame;
    for (let i = 0; i < d.length; i += 4) {
      if (Math.abs(d[i] - bg[0]) + Math.abs(d[i + 1] - bg[1]) + Math.abs(d[i + 2] - bg[2]) > 12) foreground++;
      if (prev && Math.abs(d[i] - prev[i]) + Math.abs(d[i + 1] - prev[i + 1]) + Math.abs(d[i + 2] - prev[i + 2]) > 12) differ++;
    }
    if (store) window.__closecapFrame = d;
    return { differ, foreground, pixels: d.length / 4 };
  }, store);
}

async function checkIndex(context, base, dir, catalogue, label) {
  const takes = [];
  for (const s of catalogue.sessions) for (const t of s.takes) takes.push(t);
  const { page, errors } = await open(context, base + 'index.html');
  const listed = await page.$$eval('#takes tr.take td:first-child a', (as) => as.map((a) => a.getAttribute('href')));
  const missing = takes.filter((t) => !listed.includes(t.page)).map((t) => t.session + '/' + t.take);
  check(label + 'index lists every take', missing.length === 0 && takes.length > 0,
        takes.length + ' takes in database.json, ' + listed.length + ' listed' + (missing.length ? ', missing ' + missing : ''));
  const visible = async () => page.$$eval('#takes tr.take', (rs) => rs.filter((r) => !r.hidden).length);
  const filters = [];
  for (const s of catalogue.sessions) filters.push(['#filter-session', s.id, takes.filter((t) => t.session === s.id).length]);
  const objects = new Set();
  takes.forEach((t) => t.objects.forEach((o) => objects.add(o)));
  for (const o of objects) filters.push(['#filter-object', o, takes.filter((t) => t.objects.includes(o)).length]);
  for (const st of ['ok', 'warnings']) filters.push(['#filter-status', st, takes.filter((t) => t.qa_status === st).length]);
  let bad = [];
  for (const [sel, value, want] of filters) {
    await page.selectOption(sel, value);
    const got = await visible();
    if (got !== want) bad.push(sel + '=' + value + ': ' + got + ' shown, ' + want + ' expected');
    await page.selectOption(sel, '');
  }
  check(label + 'index filters (session, object, QA status)', bad.length === 0, filters.length + ' filters' + (bad.length ? '; ' + bad.join('; ') : ''));
  const withThumb = takes.filter((t) => t.thumbnail);
  if (withThumb.length) {
    // Every thumbnail image of the index has loaded (complete, naturalWidth > 0).
    await page.waitForFunction(() => Array.prototype.every.call(document.images, (i) => i.complete), null, { timeout: 30000 })
      .catch(() => {});
    const imgs = await page.$$eval('#takes tr.take img', (is) => is.map((i) => ({ src: i.getAttribute('src'), w: i.naturalWidth, h: i.naturalHeight })));
    const bad = withThumb.filter((t) => !imgs.some((i) => i.src === t.thumbnail && i.w > 0 && i.h > 0))
      .map((t) => t.session + '/' + t.take);
    check(label + 'index thumbnails load', bad.length === 0,
          withThumb.length + ' thumbnails, ' + imgs.filter((i) => i.w > 0).map((i) => i.w + 'x' + i.h)[0] +
          (bad.length ? '; not loaded: ' + bad.join(' ') : ''));
  }
  const links = await brokenLinks(page, path.join(dir, 'index.html'), dir);
  check(label + 'index links', links.broken.length === 0, links.count + ' links' + (links.broken.length ? ', broken: ' + links.broken.join(' ') : ''));
  check(label + 'index has no console error', errors.length === 0, errors.join(' | '));
  await page.close();
  if (!label) {
    // The catalogue's paths (pages, take.json, downloads, object meshes) name files of the release too.
    const paths = [];
    for (const s of catalogue.sessions) {
      for (const t of s.takes) {
        paths.push(t.page, t.take_json, ...Object.values(t.downloads));
        if (t.thumbnail) paths.push(t.thumbnail, t.preview);
      }
      for (const o of s.objects) if (o.mesh) paths.push(o.mesh);
      for (const q of s.qa || []) paths.push(q);
    }
    const missingPaths = paths.filter((p) => !fs.existsSync(path.join(dir, p)));
    check('database.json paths', missingPaths.length === 0, paths.length + ' paths' + (missingPaths.length ? ', missing: ' + missingPaths.join(' ') : ''));
  }
  return takes;
}

async function checkTake(context, base, dir, t, label) {
  const name = label + t.session + '/' + t.take + ': ';
  const { page, errors } = await open(context, base + t.page);
  let viewer = null;
  try {
    await page.waitForFunction(() => window.closecapViewer && (window.closecapViewer.ready || window.closecapViewer.error),
                               null, { timeout: 120000 });
    viewer = await page.evaluate(() => ({ ready: window.closecapViewer.ready, error: window.closecapViewer.error || '',
                                          duration: window.closecapViewer.duration || 0, clips: window.closecapViewer.clips || 0 }));
  } catch (e) {
    viewer = { ready: false, error: 'timeout waiting for the viewer: ' + e.message };
  }
  check(name + 'take.glb loads in the viewer', viewer.ready, viewer.ready ? viewer.clips + ' clip(s), ' + viewer.duration.toFixed(3) + ' s' : viewer.error);
  if (viewer.ready) {
    await page.evaluate(() => { window.closecapViewer.pause(); window.closecapViewer.setTime(0); });
    const f0 = await grab(page, true);
    check(name + 'canvas shows the take', f0.foreground > f0.pixels * 0.002, f0.foreground + ' of ' + f0.pixels + ' pixels not background');
    const t1 = Math.min(1, viewer.duration);
    await page.evaluate((t1) => window.closecapViewer.setTime(t1), t1);
    const f1 = await grab(page, false);
    check(name + 'different pixels at t = 0 and t = ' + t1 + ' s', f1.differ > 20, f1.differ + ' pixels differ');
    // The scrubber: drive the range input as a user does (input event), then the viewer's time and pixels follow.
    const target = Math.round(viewer.duration * 0.6 * 1000) / 1000;
    await page.evaluate(() => window.closecapViewer.setTime(0));
    await page.fill('#scrub', String(target));
    const after = await page.evaluate(() => ({ t: window.closecapViewer.time(), playing: window.closecapViewer.playing(),
                                               label: document.getElementById('time').textContent }));
    const f2 = await grab(page, false);
    check(name + 'scrubber moves the animation', Math.abs(after.t - target) < 1e-3 && f2.differ > 20 && !after.playing,
          'slider ' + target + ' -> time ' + after.t.toFixed(3) + ' (' + after.label + '), ' + f2.differ + ' pixels differ from t = 0');
    await page.evaluate(() => window.closecapViewer.setTime(0));
    await page.click('#play');
    await page.waitForTimeout(700);
    const played = await page.evaluate(() => window.closecapViewer.time());
    check(name + 'play advances time', played > 0.05, 'time ' + played.toFixed(3) + ' s after 0.7 s');
    await page.selectOption('#speed', '0.25');
  }
  if (t.preview) {
    // The preview video: muted, looping, loads its mp4, lasts the take within one frame of its rate.
    const info = JSON.parse(fs.readFileSync(path.join(dir, t.take_json), 'utf8'));
    const fps = (info.previews && info.previews.fps) || 12;
    const v = await page.evaluate(() => new Promise((resolve) => {
      const e = document.querySelector('video#preview');
      if (!e) return resolve(null);
      const done = () => resolve({ src: e.getAttribute('src'), muted: e.muted, loop: e.loop, state: e.readyState,
                                   duration: e.duration, w: e.videoWidth, h: e.videoHeight, error: e.error ? e.error.code : 0 });
      if (e.readyState >= 1) return done();
      e.addEventListener('loadedmetadata', done);
      e.addEventListener('error', done);
      setTimeout(done, 30000);
    }));
    const want = Number(info.duration_s);
    check(name + 'preview video plays', v && v.state >= 1 && !v.error && v.muted && v.loop &&
          path.posix.join(path.posix.dirname(t.page), v.src) === t.preview && Math.abs(v.duration - want) <= 1 / fps + 1e-6,
          v ? v.src + ' ' + v.w + 'x' + v.h + ', ' + Number(v.duration).toFixed(3) + ' s (take ' + want + ' s, ' + fps +
              ' fps), muted ' + v.muted + ', loop ' + v.loop + (v.error ? ', media error ' + v.error : '') : 'no video#preview');
  }
  const links = await brokenLinks(page, path.join(dir, t.page), dir);
  check(name + 'links', links.broken.length === 0, links.count + ' links' + (links.broken.length ? ', broken: ' + links.broken.join(' ') : ''));
  check(name + 'no console error', errors.length === 0, errors.join(' | '));
  await page.close();
}

async function main() {
  const args = parseArgs(process.argv);
  const catalogue = JSON.parse(fs.readFileSync(path.join(args.dir, 'database.json'), 'utf8'));
  const browser = await chromium.launch({
    executablePath: args.chromium,
    headless: true,
    // Software WebGL (SwiftShader): no GPU on CI.
    args: ['--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist'],
  });
  const started = Date.now();
  try {
    const modes = [['', 'file://' + args.dir + '/']];
    let server = null;
    if (args.http) {
      server = await serve(args.dir);
      modes.push(['http: ', 'http://127.0.0.1:' + server.address().port + '/']);
    }
    for (const [label, base] of modes) {
      const context = await browser.newContext({ viewport: { width: 1280, height: 900 } });
      const takes = await checkIndex(context, base, args.dir, catalogue, label);
      for (const t of takes) await checkTake(context, base, args.dir, t, label);
      await context.close();
    }
    if (server) server.close();
  } finally {
    await browser.close();
  }
  const failed = results.filter((r) => !r.ok).length;
  console.log('browser: ' + args.chromium + ', ' + ((Date.now() - started) / 1000).toFixed(1) + ' s');
  console.log((results.length - failed) + ' passed, ' + failed + ' failed');
  if (args.json) fs.writeFileSync(args.json, JSON.stringify({ results }, null, 2) + '\n');
  process.exit(failed ? 1 : 0);
}

main().catch((e) => {
  console.error('site_check: ' + (e && e.stack ? e.stack : e));
  process.exit(2);
});

#!/usr/bin/env node
// Renders every take's preview of a release written by `closecap publish` (which calls it with --previews):
// opens takes/<s>/<t>/take.html headless in Debian's Chromium through Playwright (playwright-core, software
// WebGL), sets the animation time with the page's window.closecapSetTime(t) (tools/site/take.js: pauses, renders
// that time, resolves after the frame), reads the 3D canvas at a fixed size and writes, per take,
//
//   takes/<s>/<t>/thumbnail.png   320 x 240 PNG, the take at half its duration
//   takes/<s>/<t>/preview.mp4     320 x 240 H.264 (yuv420p, CRF 23, faststart), 12 frames per second at
//                                 t = i / 12 for i = 0 .. round(duration * 12) - 1, so it lasts the take's
//                                 duration to within half a frame (ffmpeg, Debian's package)
//
//   node tools/clients/render_previews.js RELEASE_DIR [--takes S/T,...] [--chromium PATH] [--ffmpeg PATH]
//                                         [--size WxH] [--fps N] [--json OUT.json]
//
// Without --takes, every takes/<s>/<t>/take.html of the folder. The parameters are fixed (no clock, no
// randomness): the same release renders the same frames on one machine; another machine's software
// rasteriser may differ in a few bits, so publish hashes the files after rendering them. Files are written
// atomically (temporary name, rename). One line per take: frames, sizes, seconds. Exit 1 on any failure.
'use strict';
const fs = require('fs');
const path = require('path');
const { spawn } = require('child_process');
const { chromium } = require('playwright-core');

function parseArgs(argv) {
  const a = { dir: null, takes: null, chromium: '/usr/bin/chromium', ffmpeg: 'ffmpeg', width: 320, height: 240,
              fps: 12, json: null };
  for (let i = 2; i < argv.length; i++) {
    const v = argv[i];
    if (v === '--takes') a.takes = argv[++i].split(',').filter((s) => s);
    else if (v === '--chromium') a.chromium = argv[++i];
    else if (v === '--ffmpeg') a.ffmpeg = argv[++i];
    else if (v === '--fps') a.fps = Number(argv[++i]);
    else if (v === '--json') a.json = argv[++i];
    else if (v === '--size') {
      const m = /^(\d+)x(\d+)$/.exec(argv[++i] || '');
      if (!m) throw new Error('--size WxH, e.g. 320x240');
      a.width = Number(m[1]);
      a.height = Number(m[2]);
    } else if (!a.dir && !v.startsWith('--')) a.dir = v;
    else throw new Error('unexpected argument ' + v);
  }
  if (!a.dir) throw new Error('usage: render_previews.js RELEASE_DIR [--takes S/T,...] [--chromium PATH] ' +
                              '[--ffmpeg PATH] [--size WxH] [--fps N] [--json OUT]');
  if (!(a.fps > 0) || a.width % 2 || a.height % 2) throw new Error('--fps > 0 and an even --size (yuv420p)');
  a.dir = path.resolve(a.dir);
  return a;
}

// takes/<s>/<t>/ folders holding a take.html.
function allTakes(dir) {
  const out = [];
  const root = path.join(dir, 'takes');
  if (!fs.existsSync(root)) return out;
  for (const s of fs.readdirSync(root).sort())
    for (const t of fs.existsSync(path.join(root, s)) ? fs.readdirSync(path.join(root, s)).sort() : [])
      if (fs.existsSync(path.join(root, s, t, 'take.html'))) out.push(s + '/' + t);
  return out;
}

function writeAtomic(file, bytes) {
  const tmp = file + '.tmp' + process.pid;
  fs.writeFileSync(tmp, bytes);
  fs.renameSync(tmp, file);
}

// Encodes PNG frames (Buffers) into an mp4 at `fps`; resolves when ffmpeg has written `out`.
function encode(ffmpeg, frames, fps, out) {
  return new Promise((resolve, reject) => {
    const tmp = out + '.tmp' + process.pid + '.mp4';
    const args = ['-hide_banner', '-loglevel', 'error', '-y', '-f', 'image2pipe', '-c:v', 'png', '-framerate',
                  String(fps), '-i', '-', '-c:v', 'libx264', '-preset', 'medium', '-crf', '23', '-pix_fmt',
                  'yuv420p', '-threads', '1', '-g', String(fps * 2), '-movflags', '+faststart',
                  '-map_metadata', '-1', '-fflags', '+bitexact', '-flags:v', '+bitexact', '-an', tmp];
    const p = spawn(ffmpeg, args, { stdio: ['pipe', 'ignore', 'pipe'] });
    let err = '';
    p.stderr.on('data', (d) => { err += d; });
    p.on('error', (e) => reject(new Error(ffmpeg + ': ' + e.message)));
    p.on('close', (code) => {
      if (code !== 0) {
        try { fs.unlinkSync(tmp); } catch (e) { /* none */ }
        return reject(new Error('ffmpeg exited ' + code + ': ' + err.trim()));
      }
      fs.renameSync(tmp, out);
      resolve();
    });
    p.stdin.on('error', () => { /* reported by close */ });
    (async () => {
      for (const f of frames) {
        if (!p.stdin.write(f)) await new Promise((r) => p.stdin.once('drain', r));
      }
      p.stdin.end();
    })();
  });
}

// The canvas at time t as PNG bytes (exactly width x height: the viewer's setSize, pixel ratio 1).
async function frameAt(page, t) {
  const b64 = await page.evaluate(async (t) => {
    await window.closecapSetTime(t);
    return document.getElementById('canvas').toDataURL('image/png').slice('data:image/png;base64,'.length);
  }, t);
  return Buffer.from(b64, 'base64');
}

async function renderTake(context, a, id) {
  const started = Date.now();
  const dir = path.join(a.dir, 'takes', id);
  const take = JSON.parse(fs.readFileSync(path.join(dir, 'take.json'), 'utf8'));
  const page = await context.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(e.message));
  try {
    await page.goto('file://' + path.join(dir, 'take.html'), { waitUntil: 'load' });
    await page.waitForFunction(() => window.closecapViewer && (window.closecapViewer.ready || window.closecapViewer.error),
                               null, { timeout: 120000 });
    const v = await page.evaluate(() => ({ ready: window.closecapViewer.ready, error: window.closecapViewer.error,
                                           duration: window.closecapViewer.duration }));
    if (!v.ready) throw new Error('viewer: ' + v.error + (errors.length ? ' (' + errors.join('; ') + ')' : ''));
    await page.evaluate(([w, h]) => {
      window.closecapViewer.pause();
      window.closecapViewer.setSize(w, h);
    }, [a.width, a.height]);
    // The take's own length (take.json: (frames - 1) / rate); the viewer clamps t to its clip.
    const duration = Number(take.duration_s) > 0 ? Number(take.duration_s) : v.duration;
    const thumb = await frameAt(page, duration / 2);
    const n = Math.max(1, Math.round(duration * a.fps));
    const frames = [];
    for (let i = 0; i < n; i++) frames.push(await frameAt(page, i / a.fps));
    if (errors.length) throw new Error('page error: ' + errors.join('; '));
    writeAtomic(path.join(dir, 'thumbnail.png'), thumb);
    await encode(a.ffmpeg, frames, a.fps, path.join(dir, 'preview.mp4'));
    const r = { take: id, duration_s: duration, frames: n, fps: a.fps, width: a.width, height: a.height,
                thumbnail_bytes: fs.statSync(path.join(dir, 'thumbnail.png')).size,
                preview_bytes: fs.statSync(path.join(dir, 'preview.mp4')).size,
                seconds: (Date.now() - started) / 1000 };
    console.log('render_previews: ' + id + ': ' + n + ' frames at ' + a.fps + ' fps (' + duration + ' s), ' +
                a.width + 'x' + a.height + ', thumbnail.png ' + r.thumbnail_bytes + ' bytes, preview.mp4 ' +
                r.preview_bytes + ' bytes, ' + r.seconds.toFixed(1) + ' s');
    return r;
  } finally {
    await page.close();
  }
}

async function main() {
  const a = parseArgs(process.argv);
  const takes = a.takes || allTakes(a.dir);
  for (const id of takes)
    if (!/^[^/]+\/[^/]+$/.test(id) || id.includes('..') || !fs.existsSync(path.join(a.dir, 'takes', id, 'take.html')))
      throw new Error(id + ': no takes/' + id + '/take.html in ' + a.dir);
  const started = Date.now();
  const browser = await chromium.launch({
    executablePath: a.chromium,
    headless: true,
    // Software WebGL (SwiftShader): no GPU needed.
    args: ['--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist'],
  });
  const results = [];
  try {
    const context = await browser.newContext({ viewport: { width: 1280, height: 900 }, deviceScaleFactor: 1 });
    for (const id of takes) results.push(await renderTake(context, a, id));
    await context.close();
  } finally {
    await browser.close();
  }
  console.log('render_previews: ' + results.length + ' takes, ' + ((Date.now() - started) / 1000).toFixed(1) + ' s');
  if (a.json) fs.writeFileSync(a.json, JSON.stringify({ takes: results }, null, 2) + '\n');
}

main().catch((e) => {
  console.error('render_previews: ' + (e && e.message ? e.message : e));
  process.exit(1);
});

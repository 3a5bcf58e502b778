// Drive Debian's headless Chromium (playwright-core, no downloaded browser) to the WebGL2 page
// gpu_page.html served from 127.0.0.1, and sample every texel of every listed cube map file.
//
// usage: node gpu_sample.mjs MANIFEST.json OUT.json
// MANIFEST: { "axes": [54 numbers: cubemap.FACE_AXES flattened], "files": [{"id", "path",
//             "container": "dds" | "ktx2"}], "jobs": [{"id", "textures": [file ids], "prelude",
//             "expr", "k", "lod", "s", "gridSize", "filter"}] (optional; see gpu_page.js runJob) }
// OUT: { "renderer", "files": {id: {info, size, mipCount, levels: [{size, rgba: base64 f32}]}},
//        "jobs": {id: {size, rgba}} }   (rgba: float32 RGBA, rows j, columns face * size + i)
import fs from 'node:fs';
import http from 'node:http';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { runOnPage } from './browser.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));
const [manifestPath, outPath] = process.argv.slice(2);
const manifest = JSON.parse(fs.readFileSync(manifestPath, 'utf8'));
const byId = new Map(manifest.files.map((f) => [f.id, f.path]));

const STATIC = {
  '/': [path.join(here, 'gpu_page.html'), 'text/html'],
  '/gpu_page.js': [path.join(here, 'gpu_page.js'), 'text/javascript'],
  '/dds.js': [path.join(here, 'dds.js'), 'text/javascript'],
  '/ktx-parse.mjs': [path.join(here, 'node_modules/ktx-parse/dist/index.mjs'), 'text/javascript'],
};
const server = http.createServer((req, res) => {
  const url = new URL(req.url, 'http://127.0.0.1');
  let file = null, type = 'application/octet-stream';
  if (STATIC[url.pathname]) [file, type] = STATIC[url.pathname];
  else if (url.pathname.startsWith('/file/')) file = byId.get(decodeURIComponent(url.pathname.slice(6)));
  if (!file) { res.writeHead(404); res.end(); return; }
  res.writeHead(200, { 'content-type': type, 'cache-control': 'no-store' });
  res.end(fs.readFileSync(file));
});
await new Promise((resolve) => server.listen(0, '127.0.0.1', resolve));
const origin = `http://127.0.0.1:${server.address().port}`;

await runOnPage(async (page) => {
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  await page.goto(origin + '/');
  try {
    await page.waitForFunction(() => window.cubebakeReady === true, null, { timeout: 20000 });
  } catch (e) {
    throw new Error(`page did not become ready: ${errors.join(' | ') || e}`);
  }
  const out = { renderer: await page.evaluate(() => window.cubebakeRenderer),
                floatLinear: await page.evaluate(() => window.cubebakeFloatLinear),
                bptc: await page.evaluate(() => window.cubebakeBptc), files: {}, jobs: {} };
  for (const f of manifest.files) {
    if (f.needs === 'bptc' && !out.bptc) continue;  // BC6H files on a GPU without EXT_texture_compression_bptc
    out.files[f.id] = await page.evaluate(([id, u, c, a]) => window.sampleFile(id, u, c, a),
      [f.id, `${origin}/file/${encodeURIComponent(f.id)}`, f.container, manifest.axes]);
  }
  for (const job of manifest.jobs || []) {
    out.jobs[job.id] = await page.evaluate(([j, a]) => window.runJob(j, a), [job, manifest.axes]);
  }
  fs.writeFileSync(outPath, JSON.stringify(out));
}, () => server.close());

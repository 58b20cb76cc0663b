// Measures interactive frame rates in headless Chromium while dragging (not a test):
//   VOLCAST_BIN=target/release/volcast node e2e/measure-drag.mjs VOLUME SIZE [SECONDS] [BUDGET_MS]
// Starts `volcast view VOLUME --port 0`, opens the page at SIZE², drags continuously for
// SECONDS (a pointer move every 16 ms), and reports the frames that arrived during the
// drag (previews), their render times and sizes, and the full frame after the release.
import { spawn } from "node:child_process";
import { launch } from "./browser.mjs";

const [volume = "builtin:shepp-logan:256", sizeArg = "256", secArg = "5", budgetArg = "50"] = process.argv.slice(2);
const size = Math.round(+sizeArg), seconds = +secArg, budget = +budgetArg;
const bin = process.env.VOLCAST_BIN || "volcast";

const proc = spawn(bin, ["view", volume, "--port", "0", "--budget-ms", String(budget)], { stdio: ["ignore", "pipe", "inherit"] });
const url = await new Promise((ok, fail) => {
  let out = "";
  proc.stdout.on("data", (d) => { out += d; const m = out.match(/http:\/\/127\.0\.0\.1:\d+\//); if (m) ok(m[0]); });
  proc.on("exit", (c) => fail(new Error(`viewer exited ${c}`)));
});
const { context, close } = await launch({ viewport: { width: Math.max(900, size + 420), height: Math.max(700, size + 200) } });
try {
  const page = await context.newPage();
  await page.goto(`${url}?size=${size}&az=30&el=20`);
  await page.waitForFunction(() => window.volcastViewer && window.volcastViewer.fullFrames >= 1, null, { timeout: 120000 });
  // Record every frame header with its arrival time.
  await page.evaluate(() => {
    const v = window.volcastViewer;
    v.log = [];
    const orig = Object.getOwnPropertyDescriptor(v, "lastHeader");
    let last = v.lastHeader;
    Object.defineProperty(v, "lastHeader", {
      get: () => last,
      set: (h) => { last = h; v.log.push({ t: performance.now(), h }); },
    });
    void orig;
  });
  const box = await page.locator("#view").boundingBox();
  const cx = box.x + box.width / 2, cy = box.y + box.height / 2;
  await page.mouse.move(cx, cy);
  await page.mouse.down();
  const t0 = Date.now();
  let i = 0;
  while (Date.now() - t0 < seconds * 1000) {
    i++;
    await page.mouse.move(cx + 60 * Math.sin(i / 20), cy + 20 * Math.cos(i / 33));
    await page.waitForTimeout(16);
  }
  const tDrag = (Date.now() - t0) / 1000;
  const during = await page.evaluate(() => window.volcastViewer.log.length);
  await page.mouse.up();
  await page.waitForFunction((n) => {
    const v = window.volcastViewer;
    return v.lastHeader.quality === "full" && v.lastHeader.id === v.lastSent;
  }, during, { timeout: 120000 });
  const log = await page.evaluate(() => window.volcastViewer.log.map((e) => ({ t: e.t, ...e.h, stats: { engine: e.h.stats.engine, simd: e.h.stats.simd, threads: e.h.stats.threads } })));
  const drag = log.slice(0, during);
  const med = (a) => { const s = [...a].sort((x, y) => x - y); return s.length ? s[Math.floor(s.length / 2)] : NaN; };
  const full = log[log.length - 1];
  const eng = full.stats;
  console.log(`volume ${volume}, ${size}² requested, budget ${budget} ms, engine ${eng.engine} (${eng.simd}, ${eng.threads} threads)`);
  console.log(`drag ${tDrag.toFixed(1)} s, ${i} pointer moves: ${drag.length} frames = ${(drag.length / tDrag).toFixed(1)} frames/s; ` +
    `previews ${drag.filter((h) => h.quality === "preview").length}, median preview ${med(drag.map((h) => h.width))}² render ${med(drag.map((h) => h.render_ms)).toFixed(1)} ms + encode ${med(drag.map((h) => h.encode_ms)).toFixed(1)} ms, ` +
    `median latency ${med(drag.map((h) => h.latency_ms)).toFixed(1)} ms, superseded ${full.superseded}`);
  console.log(`after release: full ${full.width}² ${full.format}, render ${full.render_ms.toFixed(1)} ms + encode ${full.encode_ms.toFixed(1)} ms`);
  await page.screenshot({ path: process.env.SHOT || "/tmp/volcast-view-measure.png" });
} finally {
  await close();
  proc.kill("SIGTERM");
}

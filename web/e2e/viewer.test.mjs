// End-to-end test of `volcast view` in Debian's headless Chromium (playwright-core):
// load the page for a built-in volume, drag to rotate, check that a new, different frame
// arrives, change the preset, save a PNG, and compare the saved PNG with `volcast render`
// of the same camera (PSNR).
//
// Needs the `volcast` binary: $VOLCAST_BIN, else target/{debug,release}/volcast under
// $CARGO_TARGET_DIR or the workspace's target/. Run: `node --test e2e/` in web/.
import { test } from "node:test";
import assert from "node:assert/strict";
import { spawn, execFileSync } from "node:child_process";
import { existsSync, mkdtempSync, readFileSync, rmSync, mkdirSync } from "node:fs";
import { tmpdir } from "node:os";
import { join, dirname, resolve } from "node:path";
import { fileURLToPath } from "node:url";
import { PNG } from "pngjs";
import { launch } from "./browser.mjs";

const here = dirname(fileURLToPath(import.meta.url));
const root = resolve(here, "../..");
const SIZE = 128;
const VOLUME = "builtin:shepp-logan:64";
const PSNR_MIN_DB = 40;

function volcastBin() {
  if (process.env.VOLCAST_BIN) return process.env.VOLCAST_BIN;
  const dirs = [process.env.CARGO_TARGET_DIR, join(root, "target")].filter(Boolean);
  for (const d of dirs) for (const p of ["debug", "release"]) {
    const b = join(d, p, "volcast");
    if (existsSync(b)) return b;
  }
  throw new Error("volcast binary not found: build it (cargo build -p volcast-cli) or set VOLCAST_BIN");
}

// Starts `volcast view` on a free loopback port; resolves with its URL.
function startViewer(bin) {
  const proc = spawn(bin, ["view", VOLUME, "--port", "0"], { stdio: ["ignore", "pipe", "pipe"] });
  let log = "";
  proc.stderr.on("data", (d) => { log += d; });
  const url = new Promise((ok, fail) => {
    let out = "";
    const timer = setTimeout(() => fail(new Error(`viewer did not start: ${out} ${log}`)), 60000);
    proc.stdout.on("data", (d) => {
      out += d;
      const m = out.match(/http:\/\/127\.0\.0\.1:\d+\//);
      if (m) { clearTimeout(timer); ok(m[0]); }
    });
    proc.on("exit", (code) => fail(new Error(`viewer exited with ${code}: ${log}`)));
  });
  return { proc, url, log: () => log };
}

function decode(path) {
  return PNG.sync.read(readFileSync(path));
}

function psnr(a, b) {
  assert.equal(a.width, b.width);
  assert.equal(a.height, b.height);
  let se = 0, n = 0;
  for (let i = 0; i < a.data.length; i += 4) {
    for (let c = 0; c < 3; c++) {
      const d = a.data[i + c] - b.data[i + c];
      se += d * d;
      n++;
    }
  }
  const mse = se / n;
  return mse === 0 ? Infinity : 10 * Math.log10((255 * 255) / mse);
}

// The canvas pixels (RGBA) as a plain array.
async function canvasPixels(page) {
  return page.evaluate(() => {
    const c = document.getElementById("view");
    return Array.from(c.getContext("2d").getImageData(0, 0, c.width, c.height).data);
  });
}

function meanAbsDiff(a, b) {
  let s = 0;
  for (let i = 0; i < a.length; i++) s += Math.abs(a[i] - b[i]);
  return s / a.length;
}

async function waitFullFrames(page, n) {
  await page.waitForFunction((k) => window.volcastViewer.fullFrames >= k, n, { timeout: 60000 });
}

test("the viewer rotates, changes preset and saves a PNG equal to `volcast render`", { timeout: 240000 }, async () => {
  const bin = volcastBin();
  const work = mkdtempSync(join(tmpdir(), "volcast-view-e2e-"));
  const results = join(here, "..", "test-results");
  mkdirSync(results, { recursive: true });
  const viewer = startViewer(bin);
  const { context, close } = await launch();
  try {
    const url = await viewer.url;
    const page = await context.newPage();
    const pageErrors = [];
    page.on("pageerror", (e) => pageErrors.push(String(e)));
    await page.goto(`${url}?size=${SIZE}&az=30&el=20`);
    await waitFullFrames(page, 1);
    const before = await canvasPixels(page);
    assert.ok(before.some((v, i) => i % 4 !== 3 && v > 20), "the first frame shows the phantom");

    // Drag to rotate: previews while moving, a full frame after the release.
    const box = await page.locator("#view").boundingBox();
    const cx = box.x + box.width / 2, cy = box.y + box.height / 2;
    const full0 = await page.evaluate(() => window.volcastViewer.fullFrames);
    await page.mouse.move(cx, cy);
    await page.mouse.down();
    for (let i = 1; i <= 10; i++) {
      await page.mouse.move(cx + i * 8, cy + i * 2);
      await page.waitForTimeout(30);
    }
    await page.mouse.up();
    await waitFullFrames(page, full0 + 1);
    await page.waitForFunction(() => {
      const v = window.volcastViewer;
      return v.lastHeader && v.lastHeader.quality === "full" && v.lastHeader.id === v.lastSent;
    }, null, { timeout: 60000 });
    const cam = await page.evaluate(() => window.volcastViewer.state.camera);
    assert.notEqual(cam.azimuth, 30, "dragging changed the azimuth");
    const rotated = await canvasPixels(page);
    const dRot = meanAbsDiff(before, rotated);
    assert.ok(dRot > 0.5, `the rotated frame differs (mean |Δ| ${dRot.toFixed(2)})`);

    // Change the preset.
    const full1 = await page.evaluate(() => window.volcastViewer.fullFrames);
    await page.selectOption("#preset", "grayscale");
    await waitFullFrames(page, full1 + 1);
    const gray = await canvasPixels(page);
    const dTf = meanAbsDiff(rotated, gray);
    assert.ok(dTf > 0.5, `the new preset changes the frame (mean |Δ| ${dTf.toFixed(2)})`);

    // Save a PNG.
    const [download] = await Promise.all([page.waitForEvent("download", { timeout: 60000 }), page.click("#save")]);
    const saved = join(work, "saved.png");
    await download.saveAs(saved);
    const req = await page.evaluate(() => window.volcastViewer.lastSaveRequest);
    assert.equal(req.preset, "grayscale");
    await page.screenshot({ path: join(results, "viewer.png"), fullPage: true });

    // The CLI's render of the same camera.
    const ref = join(work, "cli.png");
    execFileSync(bin, [
      "render", VOLUME, "-o", ref, "--size", `${SIZE}x${SIZE}`,
      "--azimuth", String(req.camera.azimuth), "--elevation", String(req.camera.elevation),
      "--zoom", String(req.camera.zoom), "--tf", req.preset, "--step", String(req.step),
      "--mode", req.mode, "--background", "black", ...(req.shading ? ["--shading"] : []),
    ], { stdio: ["ignore", "ignore", "inherit"] });
    const a = decode(saved), b = decode(ref);
    assert.equal(a.width, SIZE);
    const db = psnr(a, b);
    console.log(`saved PNG vs volcast render: PSNR ${db === Infinity ? "inf (identical)" : db.toFixed(2) + " dB"}`);
    assert.ok(db > PSNR_MIN_DB, `PSNR ${db} dB above ${PSNR_MIN_DB} dB`);
    assert.deepEqual(pageErrors, [], "no script errors on the page");
  } finally {
    await close();
    viewer.proc.kill("SIGTERM");
    rmSync(work, { recursive: true, force: true });
  }
});

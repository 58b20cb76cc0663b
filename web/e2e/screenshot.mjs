// Takes a screenshot of a running viewer: node e2e/screenshot.mjs URL OUT.png
import { launch } from "./browser.mjs";

const [url, out] = process.argv.slice(2);
const { context, close } = await launch();
try {
  const page = await context.newPage();
  await page.goto(url);
  await page.waitForFunction(() => window.volcastViewer && window.volcastViewer.fullFrames >= 1, null, { timeout: 60000 });
  await page.waitForTimeout(300);
  await page.screenshot({ path: out, fullPage: true });
} finally {
  await close();
}

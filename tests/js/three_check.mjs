// Drive headless Chromium (Debian's /usr/bin/chromium via playwright-core) to a page, wait
// for window.__result, save a screenshot and print the result as JSON.
// Usage: node three_check.mjs URL SCREENSHOT.png
import { launch } from "./browser.mjs";

const [url, shot] = process.argv.slice(2);
const browser = await launch();
try {
  const page = await browser.newPage({ viewport: { width: 320, height: 240 } });
  const logs = [];
  page.on("console", (m) => logs.push(`${m.type()}: ${m.text()}`));
  page.on("pageerror", (e) => logs.push(`pageerror: ${e}`));
  await page.goto(url);
  await page.waitForFunction(() => window.__result !== undefined, null, { timeout: 60000 });
  const result = await page.evaluate(() => window.__result);
  await page.locator("canvas").screenshot({ path: shot });
  process.stdout.write(JSON.stringify({ ...result, logs }));
} finally {
  await browser.close();
}

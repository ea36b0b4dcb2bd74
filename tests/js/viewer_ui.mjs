// Drive the viewer page's controls in headless Chromium with the real clock and print what
// the player did as JSON (tests/test_web_view.py).
// Usage: node viewer_ui.mjs URL LOOP_LENGTH
import { launch } from "./browser.mjs";

const [url, loopLength] = process.argv.slice(2);
const browser = await launch();
const state = (page) => page.evaluate(() => ({ ...window.__player.state,
  options: JSON.parse(JSON.stringify(window.__player.options)) }));
const out = { logs: [] };
try {
  const page = await browser.newPage({ viewport: { width: 640, height: 400 } });
  page.on("console", (m) => { if (m.type() === "error") out.logs.push(m.text()); });
  page.on("pageerror", (e) => out.logs.push(`pageerror: ${e}`));
  await page.goto(url);
  await page.waitForFunction(() => window.__player && window.__player.state.frame > 10, null,
                             { timeout: 60000 });
  out.clips = await page.$$eval("#steer option", (os) => os.map((o) => o.value));
  out.first = await state(page);
  // steering: pick the last clip, then wait until the walk shows it
  const target = out.clips[out.clips.length - 1];
  await page.selectOption("#steer", target);
  await page.waitForFunction((t) => window.__player.state.clip === t, target, { timeout: 30000 });
  out.steered = await state(page);
  // blend mode and length
  await page.selectOption("#mode", "freeze");
  await page.selectOption("#blend", "auto");
  out.blend = await state(page);
  // a new seed restarts play from time 0
  await page.fill("#seed", "12345");
  await page.dispatchEvent("#seed", "change");
  out.reseeded = await state(page);
  // a bad schedule shows an error instead of breaking the page
  await page.fill("#schedule", "nosuchclip:10");
  await page.dispatchEvent("#schedule", "change");
  out.error = await page.textContent("#error");
  await page.waitForTimeout(300);
  out.afterError = await state(page);
  // a fixed loop, then back to endless play
  await page.fill("#loop", String(loopLength));
  await page.dispatchEvent("#loop", "change");
  out.loop = await page.evaluate(() => window.__player.loopLength);
  // the stats line is rewritten on a later frame: wait for it, not for a fixed time
  await page.waitForFunction((n) => document.querySelector("#stats").textContent
    .includes(`loop         ${n} frames`), loopLength, { timeout: 10000 }).catch(() => {});
  out.loopStats = await page.textContent("#stats");
  await page.fill("#loop", "");
  await page.dispatchEvent("#loop", "change");
  out.endless = await page.evaluate(() => window.__player.loopLength);
  out.stats = await page.textContent("#stats");
  out.ok = true;
} catch (err) {
  out.ok = false;
  out.error = String(err && err.stack || err);
} finally {
  await browser.close();
}
process.stdout.write(JSON.stringify(out));

// Headless Debian chromium for the browser tests (playwright-core drives /usr/bin/chromium;
// software WebGL2 through SwiftShader; no background traffic on this closed network).
import { chromium } from "playwright-core";

export function launch() {
  return chromium.launch({
    executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
    headless: true,
    args: ["--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           "--no-first-run"],
  });
}

// The headless Chromium the GPU tests render with: playwright-core driving Debian's browser
// (CUBEBAKE_CHROMIUM overrides its path), WebGL2 on SwiftShader, nothing reaching the network.
import { chromium } from 'playwright-core';

export function launchBrowser() {
  return chromium.launch({
    executablePath: process.env.CUBEBAKE_CHROMIUM || '/usr/bin/chromium',
    headless: true,
    args: ['--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
           '--disable-background-networking', '--disable-component-update', '--disable-sync',
           '--no-first-run', '--disable-quic', '--disable-extensions'],
  });
}

// Run work(page) on a new page of the browser and exit: 0, or 1 with the error's stack on stderr.
// The browser is closed, then cleanup() (if given) is called, whatever happens.
export async function runOnPage(work, cleanup) {
  const browser = await launchBrowser();
  let exitCode = 0;
  try {
    await work(await browser.newPage());
  } catch (e) {
    process.stderr.write(String(e && e.stack || e) + '\n');
    exitCode = 1;
  } finally {
    await browser.close();
    if (cleanup) cleanup();
  }
  process.exit(exitCode);
}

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

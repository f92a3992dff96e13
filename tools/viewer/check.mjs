// Headless browser half of the viewer check; check.py starts it (with the loopback server running)
// and reads the JSON it prints. Not meant to be run by hand:
//   node check.mjs CONFIG.json   CONFIG: {url, outDir, npmDir, chromium, seeks, timeoutS, settleS, viewport}
// It launches Debian's Chromium through playwright-core, opens the shell with the MCAP and layout,
// waits until Studio has loaded the log, seeks, screenshots, and reports what the page showed.
import fs from "node:fs";
import os from "node:os";
import path from "node:path";
import { createRequire } from "node:module";

const cfg = JSON.parse(fs.readFileSync(process.argv[2], "utf8"));
// playwright-core lives in check.py's npm cache folder, not next to this file.
const require = createRequire(path.join(cfg.npmDir ?? path.dirname(new URL(import.meta.url).pathname), "package.json"));
const { chromium } = require("playwright-core");
const seeks = cfg.seeks ?? [0.25, 0.5, 0.75];
const timeoutMs = (cfg.timeoutS ?? 240) * 1000;
const settleMs = (cfg.settleS ?? 2) * 1000;
fs.mkdirSync(cfg.outDir, { recursive: true });

const t0 = Date.now();
const elapsed = () => Math.round((Date.now() - t0) / 100) / 10;
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const timeline = [];
const mark = (what) => timeline.push({ t: elapsed(), what });

const consoleMessages = [];
const pageErrors = [];
const failedRequests = [];
const blockedRequests = [];

const userDataDir = fs.mkdtempSync(path.join(os.tmpdir(), "topolog-viewer-profile-"));
const context = await chromium.launchPersistentContext(userDataDir, {
  executablePath: cfg.chromium ?? "/usr/bin/chromium",
  headless: true,
  args: [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
  ],
  viewport: cfg.viewport ?? { width: 1600, height: 1000 },
  deviceScaleFactor: 1,
});

const result = { ok: false, timeline, screenshots: {} };
try {
  // Nothing may leave the machine: only the loopback server is reachable.
  await context.route("**/*", (route) => {
    const u = new URL(route.request().url());
    if (u.hostname === "127.0.0.1" || u.protocol === "data:" || u.protocol === "blob:") return route.continue();
    blockedRequests.push(u.href);
    return route.abort();
  });
  const page = context.pages()[0] ?? (await context.newPage());
  // The page's console event carries the messages of its workers too (msg.worker() says which).
  page.on("console", (msg) => {
    const loc = msg.location?.() ?? {};
    const source = typeof msg.worker === "function" && msg.worker() ? "worker" : "page";
    consoleMessages.push({ source, type: msg.type(), text: msg.text(), url: loc.url, t: elapsed() });
  });
  page.on("pageerror", (err) => pageErrors.push({ message: err.message, stack: String(err.stack ?? "").slice(0, 2000), t: elapsed() }));
  page.on("requestfailed", (req) => {
    const f = req.failure()?.errorText ?? "";
    const u = new URL(req.url());
    // Studio opens the remote file with a GET it aborts on purpose (BrowserHttpReader.open).
    if (f.includes("ERR_ABORTED") && u.pathname.startsWith("/files/")) return;
    if (blockedRequests.includes(req.url())) return;
    failedRequests.push({ url: req.url(), error: f });
  });

  const T = (expr) => page.evaluate(expr);
  const snapshot = () =>
    T(() => {
      const t = window.__topolog;
      return t && {
        phase: t.phase,
        shellError: t.shellError,
        presence: t.presence,
        stateCount: t.stateCount,
        blocks: t.blocks,
        startNs: t.startNs,
        endNs: t.endNs,
        currentNs: t.currentNs,
        problems: t.problems.length,
      };
    });

  mark("goto");
  await page.goto(cfg.url, { waitUntil: "load", timeout: timeoutMs });
  mark("page loaded");

  // 1. Wait until the player is PRESENT (or failed).
  let snap;
  for (;;) {
    snap = await snapshot();
    if (snap?.phase === "error") throw new Error("shell: " + snap.shellError);
    if (snap?.presence === "PRESENT" || snap?.presence === "ERROR") break;
    if (Date.now() - t0 > timeoutMs) throw new Error(`timed out waiting for the player (presence ${snap?.presence})`);
    await sleep(250);
  }
  mark(`player ${snap.presence}`);
  result.presence = snap.presence;

  // 2. Wait until preloading (block cache) is complete or stops moving for 8 s.
  let lastLoaded = -1;
  let lastChange = Date.now();
  for (;;) {
    snap = await snapshot();
    const loaded = snap?.blocks?.loaded ?? 0;
    if (loaded !== lastLoaded) {
      lastLoaded = loaded;
      lastChange = Date.now();
    }
    if (snap?.blocks && snap.blocks.total > 0 && snap.blocks.loaded >= snap.blocks.total) break;
    if (Date.now() - lastChange > 8000) break;
    if (Date.now() - t0 > timeoutMs) break;
    await sleep(250);
  }
  result.blocksAtLoad = snap?.blocks;
  mark(`preloaded ${snap?.blocks ? `${snap.blocks.loaded}/${snap.blocks.total} blocks` : "(no block cache)"}`);
  await sleep(settleMs);

  async function settle() {
    // Wait until the player has stopped emitting states for a moment (it emits about once a second
    // while idle, so this is bounded), then let panels draw.
    let last = -1;
    let stableSince = Date.now();
    const start = Date.now();
    for (;;) {
      const s = await snapshot();
      if (s.stateCount !== last) {
        last = s.stateCount;
        stableSince = Date.now();
      }
      if (Date.now() - stableSince > 700 || Date.now() - start > 4000) break;
      await sleep(200);
    }
    await sleep(settleMs);
  }

  async function inspect() {
    const panels = await T(() => window.__topolog.inspectPanels());
    for (const p of panels) {
      if (p.canvasRect && p.canvasRect.width >= 4 && p.canvasRect.height >= 4) {
        const clip = {
          x: Math.max(0, p.canvasRect.x),
          y: Math.max(0, p.canvasRect.y),
          width: Math.floor(p.canvasRect.width),
          height: Math.floor(p.canvasRect.height),
        };
        const png = await page.screenshot({ clip });
        p.pixels = await page.evaluate(
          ([b64, origin, exclude]) => window.__topolog.pixelStats(b64, origin, exclude, 1),
          [png.toString("base64"), clip, p.exclude],
        );
      }
      delete p.exclude;
    }
    return panels;
  }

  await settle();
  result.screenshots.loaded = path.join(cfg.outDir, "loaded.png");
  await page.screenshot({ path: result.screenshots.loaded });
  result.atLoad = { panels: await inspect(), messageCounts: await T(() => ({ ...window.__topolog.messageCounts })) };
  mark("inspected at load");

  // 3. Seek to each fraction of the log; screenshot and inspect.
  result.seeks = [];
  for (const f of seeks) {
    const name = `seek${Math.round(f * 100)}`;
    const target = await page.evaluate((fr) => window.__topolog.seek(fr), f);
    const start = Date.now();
    for (;;) {
      const s = await snapshot();
      if (s.currentNs === target && s.presence === "PRESENT") break;
      if (Date.now() - start > 20000) break;
      await sleep(150);
    }
    await settle();
    const file = path.join(cfg.outDir, `${name}.png`);
    await page.screenshot({ path: file });
    result.screenshots[name] = file;
    const s = await snapshot();
    result.seeks.push({
      fraction: f,
      targetNs: target,
      reachedNs: s.currentNs,
      reached: s.currentNs === target,
      panels: await inspect(),
      messageCountsSinceSeek: await T(() => ({ ...window.__topolog.messageCountsSinceSeek })),
    });
    mark(`${name} done`);
  }

  // 4. What Studio's own Problems tab lists (Data source sidebar).
  try {
    const tab = page.getByRole("tab", { name: /Problems/ });
    if ((await tab.count()) > 0) {
      await tab.first().click();
      await sleep(500);
      result.problemsTab = await T(() => {
        const items = [];
        for (const li of document.querySelectorAll(".MuiListItem-root")) {
          const txt = (li.innerText ?? "").trim();
          if (txt) items.push(txt);
        }
        const empty = document.body.innerText.includes("No problems found");
        return { items, empty };
      });
      result.screenshots.problems = path.join(cfg.outDir, "problems.png");
      await page.screenshot({ path: result.screenshots.problems });
    } else {
      result.problemsTab = { missing: true };
    }
  } catch (err) {
    result.problemsTab = { error: String(err) };
  }

  // 5. Settings-tree errors still shown at the end by the 3D / Image panels (error icons with a
  //    tooltip in the panel settings sidebar).
  result.panelSettingsErrors = [];
  const threeDLike = (result.seeks.at(-1)?.panels ?? result.atLoad.panels).filter((p) => ["3D", "Image"].includes(p.type));
  for (const p of threeDLike) {
    const entry = { id: p.id, errors: [] };
    try {
      // the toolbar's gear (its title is dropped while Studio shows its onboarding tooltip)
      const btn = page
        .locator(`[data-testid="panel-mouseenter-container ${p.id}"] [data-testid="mosaic-drag-handle"] button:has(svg[data-testid="SettingsIcon"])`)
        .first();
      if ((await btn.count()) === 0) {
        entry.note = "no settings button";
        result.panelSettingsErrors.push(entry);
        continue;
      }
      await btn.click();
      await sleep(1000);
      const icons = page.locator('[data-testid="ErrorIcon"]');
      const n = await icons.count();
      for (let i = 0; i < n; i++) {
        const icon = icons.nth(i);
        if (await icon.evaluate((el) => el.closest('[data-testid^="panel-mouseenter-container"]') != null)) continue;
        const before = new Set(await page.locator('[role="tooltip"]').allInnerTexts());
        await icon.hover();
        await sleep(500);
        const after = await page.locator('[role="tooltip"]').allInnerTexts();
        const tips = after.filter((t) => !before.has(t) && t.trim());
        entry.errors.push(tips.join(" | ") || "(error icon without tooltip text)");
        await page.mouse.move(1, 1);
        await sleep(200);
      }
      const shot = path.join(cfg.outDir, `settings-${p.type}.png`);
      await page.screenshot({ path: shot });
      result.screenshots[`settings-${p.type}`] = shot;
    } catch (err) {
      entry.note = String(err).split("\n")[0];
    }
    result.panelSettingsErrors.push(entry);
  }

  // 6. Everything the player/Studio reported, and the layout as Studio now holds it.
  const final = await T(async () => {
    const t = window.__topolog;
    return {
      dataSource: t.dataSource,
      presence: t.presence,
      startNs: t.startNs,
      endNs: t.endNs,
      problems: t.problems,
      allProblems: t.allProblems,
      toasts: t.toasts,
      reportedErrors: t.reportedErrors,
      topics: t.topics,
      datatypes: t.datatypes,
      blocks: t.blocks,
      messageCounts: t.messageCounts,
      sampleMessages: t.sampleMessages,
      layoutAsStudioHoldsIt: await t.currentLayout(),
    };
  });
  Object.assign(result, final);
  const pathsToEval = new Set();
  for (const conf of Object.values(result.layoutAsStudioHoldsIt?.configById ?? {})) {
    for (const p of conf?.paths ?? []) if (typeof p?.value === "string" && p.value) pathsToEval.add(p.value);
  }
  result.pathEvaluation = await page.evaluate((ps) => window.__topolog.evalPaths(ps), [...pathsToEval]);
  result.ok = true;
} catch (err) {
  result.error = String(err?.stack ?? err);
} finally {
  result.consoleMessages = consoleMessages;
  result.pageErrors = pageErrors;
  result.failedRequests = failedRequests;
  result.blockedRequests = blockedRequests;
  result.elapsedS = elapsed();
  await context.close().catch(() => {});
  fs.rmSync(userDataDir, { recursive: true, force: true });
}
fs.writeFileSync(path.join(cfg.outDir, "raw.json"), JSON.stringify(result, null, 1));
process.stdout.write(JSON.stringify({ raw: path.join(cfg.outDir, "raw.json"), ok: result.ok }) + "\n");

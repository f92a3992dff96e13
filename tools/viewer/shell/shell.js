// topolog viewer shell: mounts @foxglove/studio-base's App (loaded by index.html into
// window.__studioBase) with a data source chosen from the query string, and a layout JSON (the
// output of `topolog layout`) as the current layout.
//
//   ?mcap=URL     an .mcap (or .bag) over HTTP with Range support -> RemoteDataSourceFactory
//   ?ws=URL       a Foxglove WebSocket server (ws:// or wss://)   -> FoxgloveWebSocketDataSourceFactory
//   &layout=URL   a Foxglove layout JSON (configById, layout, globalVariables, ...); optional
//   &cfg.KEY=VAL  an app setting (e.g. cfg.enableNewImagePanel=true); optional
//
// It exposes window.__topolog for the headless driver (check.mjs): what the player reported
// (presence, problems, times, topics, datatypes, message counts), every toast Studio showed,
// every error given to Studio's reportError, and seek(fraction).
(function () {
  "use strict";

  const T = (window.__topolog = {
    phase: "starting",
    shellError: undefined,
    dataSource: undefined,
    layoutId: undefined,
    layoutName: undefined,
    stateCount: 0,
    presence: undefined,
    problems: [], // the player's current problems (what the "Problems" tab lists)
    allProblems: [], // every distinct problem the player reported during the session
    toasts: [], // every snackbar / toast Studio showed
    reportedErrors: [], // every error passed to Studio's reportError
    startNs: undefined,
    endNs: undefined,
    currentNs: undefined,
    lastSeekTime: undefined,
    isPlaying: undefined,
    fullyLoadedFractionRanges: undefined,
    topics: [],
    datatypes: {},
    messageCounts: {}, // topic -> messages delivered to panels since the page loaded
    messageCountsSinceSeek: {}, // topic -> messages delivered since the last seek() call
    sampleMessages: {}, // topic -> first message seen (JSON-safe, truncated)
    recentMessages: {}, // topic -> the last 500 message events delivered to panels (live sources)
    blocks: undefined, // {total, loaded}: the player's block cache (preloading for Plot etc.)
    messageCache: undefined, // the player's block cache itself (read by inspect.js)
    layoutStorage: undefined, // where Studio keeps (and re-saves) the current layout
    seek: undefined,
  });

  function shellFail(message) {
    T.phase = "error";
    T.shellError = message;
    console.error("topolog shell: " + message);
    const el = document.createElement("div");
    el.id = "topolog-shell-error";
    el.textContent = "topolog shell: " + message;
    document.body.prepend(el);
  }

  const SB = window.__studioBase;
  if (!SB || typeof SB.App !== "function") {
    shellFail("@foxglove/studio-base did not load (window.__studioBase.App missing)");
    return;
  }

  // ---- toasts: notistack snackbars come and go, so record each as it appears ----
  const seenToastEls = new WeakSet();
  function scanToasts(root) {
    const els = root.querySelectorAll
      ? root.querySelectorAll(".SnackbarContent-root, [id='notistack-snackbar']")
      : [];
    for (const el of els) {
      const content = el.closest(".SnackbarContent-root") ?? el;
      if (seenToastEls.has(content)) continue;
      seenToastEls.add(content);
      const cls = String(content.className);
      const m = cls.match(/SnackbarItem-variant(\w+)/);
      const text = (content.textContent ?? "").replace(/\s*\(see details\)\s*$/, "").trim();
      T.toasts.push({ variant: m ? m[1].toLowerCase() : "unknown", text, at: Date.now() });
    }
  }
  new MutationObserver((mutations) => {
    for (const m of mutations) {
      for (const n of m.addedNodes) {
        if (n.nodeType === 1) {
          scanToasts(n.parentElement ?? n);
        }
      }
    }
  }).observe(document.documentElement, { childList: true, subtree: true });

  if (typeof SB.setReportErrorHandler === "function") {
    SB.setReportErrorHandler((error, type) => {
      T.reportedErrors.push({ type: String(type), message: String(error?.message ?? error) });
      console.error("studio reportError:", error);
    });
  }

  // ---- time helpers ({sec, nsec} <-> BigInt ns, stored as decimal strings) ----
  const toNs = (t) => (t == undefined ? undefined : BigInt(t.sec) * 1000000000n + BigInt(t.nsec));
  const fromNs = (ns) => ({ sec: Number(ns / 1000000000n), nsec: Number(ns % 1000000000n) });

  function jsonSafe(value, depth = 0) {
    if (depth > 6) return "...";
    if (value == undefined || typeof value === "boolean" || typeof value === "number") return value ?? null;
    if (typeof value === "string") return value.length > 200 ? value.slice(0, 200) + "..." : value;
    if (typeof value === "bigint") return value.toString();
    if (ArrayBuffer.isView(value)) return `<${value.constructor.name} length ${value.length}>`;
    if (Array.isArray(value)) {
      const out = value.slice(0, 12).map((v) => jsonSafe(v, depth + 1));
      if (value.length > 12) out.push(`... ${value.length} items`);
      return out;
    }
    if (typeof value === "object") {
      const out = {};
      for (const [k, v] of Object.entries(value).slice(0, 40)) out[k] = jsonSafe(v, depth + 1);
      return out;
    }
    return String(value);
  }

  const problemKey = (p) => `${p.severity}\u0000${p.message}\u0000${p.error ?? ""}`;
  const seenProblemKeys = new Set();

  function observe(state) {
    T.stateCount++;
    T.presence = state.presence;
    T.problems = (state.problems ?? []).map((p) => ({
      severity: p.severity,
      message: p.message,
      error: p.error == undefined ? undefined : String(p.error.message ?? p.error),
      tip: p.tip,
    }));
    for (const p of T.problems) {
      const key = problemKey(p);
      if (!seenProblemKeys.has(key)) {
        seenProblemKeys.add(key);
        T.allProblems.push(p);
      }
    }
    T.fullyLoadedFractionRanges = state.progress?.fullyLoadedFractionRanges?.map((r) => [r.start, r.end]);
    // Preloaded ("full" subscription) data for Plot / State Transitions: the block cache.
    const mc = state.progress?.messageCache;
    if (mc) {
      T.messageCache = mc;
      T.blocks = {
        total: mc.blocks.length,
        loaded: mc.blocks.filter((b) => b != undefined && b.needTopics.size === 0).length,
      };
    }
    const ad = state.activeData;
    if (ad) {
      T.startNs = toNs(ad.startTime)?.toString();
      T.endNs = toNs(ad.endTime)?.toString();
      T.currentNs = toNs(ad.currentTime)?.toString();
      T.lastSeekTime = ad.lastSeekTime;
      T.isPlaying = ad.isPlaying;
      if (T.topics.length !== ad.topics.length) {
        T.topics = ad.topics.map((t) => ({ name: t.name, schemaName: t.schemaName }));
      }
      if (ad.datatypes && Object.keys(T.datatypes).length !== ad.datatypes.size) {
        const dt = {};
        for (const [name, def] of ad.datatypes) {
          dt[name] = (def.definitions ?? []).map((f) => ({
            name: f.name,
            type: f.type,
            isArray: f.isArray ?? false,
            isComplex: f.isComplex ?? false,
            isConstant: f.isConstant ?? false,
          }));
        }
        T.datatypes = dt;
      }
      for (const ev of ad.messages ?? []) {
        T.messageCounts[ev.topic] = (T.messageCounts[ev.topic] ?? 0) + 1;
        T.messageCountsSinceSeek[ev.topic] = (T.messageCountsSinceSeek[ev.topic] ?? 0) + 1;
        const recent = (T.recentMessages[ev.topic] ??= []);
        recent.push(ev);
        if (recent.length > 500) recent.shift();
        if (!(ev.topic in T.sampleMessages)) {
          T.sampleMessages[ev.topic] = { schemaName: ev.schemaName, message: jsonSafe(ev.message) };
        }
      }
    }
  }

  function instrument(player) {
    T.seek = (fraction) => {
      if (T.startNs == undefined || T.endNs == undefined) {
        throw new Error("player has no start/end time yet");
      }
      const s = BigInt(T.startNs);
      const e = BigInt(T.endNs);
      const target = s + ((e - s) * BigInt(Math.round(fraction * 1e6))) / 1000000n;
      T.messageCountsSinceSeek = {};
      player.seekPlayback(fromNs(target));
      return target.toString();
    };
    return new Proxy(player, {
      get(target, prop) {
        if (prop === "setListener") {
          return (listener) =>
            target.setListener(async (state) => {
              try {
                observe(state);
              } catch (err) {
                console.error("topolog shell: observe failed", err);
              }
              return await listener(state);
            });
        }
        const value = Reflect.get(target, prop, target);
        return typeof value === "function" ? value.bind(target) : value;
      },
    });
  }

  // Same factory (same id, so Studio's deep links resolve to it), with the player instrumented.
  function wrapFactory(factory) {
    const wrapped = Object.create(factory);
    wrapped.initialize = (args) => {
      const player = factory.initialize(args);
      return player == undefined ? undefined : instrument(player);
    };
    return wrapped;
  }

  class MemoryLayoutStorage {
    constructor(initial) {
      this.layouts = new Map();
      if (initial) this.layouts.set(initial.id, initial);
    }
    async list(_namespace) {
      return [...this.layouts.values()];
    }
    async get(_namespace, id) {
      return this.layouts.get(id);
    }
    async put(_namespace, layout) {
      this.layouts.set(layout.id, layout);
      return layout;
    }
    async delete(_namespace, id) {
      this.layouts.delete(id);
    }
    async importLayouts() {}
    async migrateUnnamespacedLayouts() {}
  }

  class MemoryAppConfiguration {
    constructor(values) {
      this.values = new Map(Object.entries(values));
      this.listeners = new Map();
    }
    get(key) {
      return this.values.get(key);
    }
    async set(key, value) {
      this.values.set(key, value);
      for (const cb of [...(this.listeners.get(key) ?? [])]) cb(value);
    }
    addChangeListener(key, cb) {
      if (!this.listeners.has(key)) this.listeners.set(key, new Set());
      this.listeners.get(key).add(cb);
    }
    removeChangeListener(key, cb) {
      this.listeners.get(key)?.delete(cb);
    }
  }

  function parseSetting(v) {
    if (v === "true") return true;
    if (v === "false") return false;
    if (v !== "" && !isNaN(Number(v))) return Number(v);
    return v;
  }

  async function main() {
    const q = new URLSearchParams(location.search);
    const mcap = q.get("mcap");
    const ws = q.get("ws");
    const layoutUrl = q.get("layout");
    if ((mcap == undefined) === (ws == undefined)) {
      shellFail("give exactly one of ?mcap=URL or ?ws=URL");
      return;
    }

    let initialLayout;
    if (layoutUrl) {
      T.phase = "fetching layout";
      const res = await fetch(layoutUrl, { cache: "no-store" });
      if (!res.ok) {
        shellFail(`layout ${layoutUrl}: HTTP ${res.status}`);
        return;
      }
      const data = await res.json();
      const name = decodeURIComponent(new URL(layoutUrl, location.href).pathname.split("/").pop() ?? "layout");
      // The same normalisation Studio applies to stored and imported layouts.
      initialLayout = SB.migrateLayout({ id: "topolog-layout", name, data });
      T.layoutId = initialLayout.id;
      T.layoutName = name;
    }

    // Studio reads the data source and layout from deep-link params in the page URL
    // (ds, ds.url, layoutId; see useInitialDeepLinkState / CurrentLayoutProvider).
    const url = new URL(location.href);
    if (mcap) {
      url.searchParams.set("ds", "remote-file");
      url.searchParams.set("ds.url", new URL(mcap, location.href).href);
    } else {
      url.searchParams.set("ds", "foxglove-websocket");
      url.searchParams.set("ds.url", ws);
    }
    if (initialLayout) {
      url.searchParams.set("layoutId", initialLayout.id);
    }
    history.replaceState(undefined, "", url.href);
    T.dataSource = { id: url.searchParams.get("ds"), url: url.searchParams.get("ds.url") };

    const settings = {
      [SB.AppSetting.TELEMETRY_ENABLED]: false,
      [SB.AppSetting.CRASH_REPORTING_ENABLED]: false,
      [SB.AppSetting.HIDE_SIGN_IN_PROMPT]: true,
      [SB.AppSetting.SHOW_OPEN_DIALOG_ON_STARTUP]: false,
      [SB.AppSetting.UPDATES_ENABLED]: false,
      [SB.AppSetting.COLOR_SCHEME]: "light",
    };
    for (const [k, v] of q) {
      if (k.startsWith("cfg.")) settings[k.slice(4)] = parseSetting(v);
    }

    T.phase = "initializing";
    await SB.initI18n();
    const dataSources = [
      new SB.RemoteDataSourceFactory(),
      new SB.FoxgloveWebSocketDataSourceFactory(),
      new SB.McapLocalDataSourceFactory(),
    ].map(wrapFactory);

    T.layoutStorage = new MemoryLayoutStorage(initialLayout);
    const props = {
      deepLinks: [url.href],
      dataSources,
      appConfiguration: new MemoryAppConfiguration(settings),
      layoutStorage: T.layoutStorage,
      extensionLoaders: [],
      enableGlobalCss: true,
    };
    window.ReactDOM.render(window.React.createElement(SB.App, props), document.getElementById("root"));
    T.phase = "mounted";
  }

  main().catch((err) => shellFail(String(err?.stack ?? err)));
})();

// Page-side helpers for the headless check (check.mjs calls them through page.evaluate).
// They only read: the DOM Studio rendered, the player state shell.js recorded, and the layout
// as Studio re-saved it.
(function () {
  "use strict";
  const T = window.__topolog;
  if (!T) return;

  // ---- message paths (the subset topolog's layouts use: .field, [n], [a:b]; filters noted) ----
  function splitPath(path, topicNames) {
    let topic;
    for (const name of topicNames) {
      if (path.startsWith(name) && (path.length === name.length || ".[{@".includes(path[name.length]))) {
        if (topic == undefined || name.length > topic.length) topic = name;
      }
    }
    let rest;
    if (topic == undefined) {
      const m = path.match(/^("[^"]*"|\/?[A-Za-z0-9_/-]*)(.*)$/);
      topic = m ? m[1].replace(/^"|"$/g, "") : path;
      rest = m ? m[2] : "";
    } else {
      rest = path.slice(topic.length);
    }
    const tokens = [];
    const re = /^(?:\.([A-Za-z0-9_]+)|\[(-?\d+)\]|\[(-?\d*):(-?\d*)\]|(\{[^}]*\})|(@[A-Za-z_]+))/;
    let unparsed = "";
    while (rest.length > 0) {
      const m = rest.match(re);
      if (!m) {
        unparsed = rest;
        break;
      }
      if (m[1] != undefined) tokens.push({ kind: "field", name: m[1] });
      else if (m[2] != undefined) tokens.push({ kind: "index", index: Number(m[2]) });
      else if (m[5] != undefined) tokens.push({ kind: "filter", text: m[5] });
      else if (m[6] != undefined) tokens.push({ kind: "modifier", text: m[6] });
      else tokens.push({ kind: "slice", start: m[3] === "" ? undefined : Number(m[3]), end: m[4] === "" ? undefined : Number(m[4]) });
      rest = rest.slice(m[0].length);
    }
    return { topic, tokens, unparsed };
  }

  function evaluate(value, tokens) {
    let values = [value];
    for (const t of tokens) {
      const next = [];
      for (const v of values) {
        if (v == undefined) continue;
        if (t.kind === "field") {
          if (typeof v === "object" && t.name in v) next.push(v[t.name]);
        } else if (t.kind === "index") {
          if (typeof v === "object" && v.length != undefined) {
            const i = t.index < 0 ? v.length + t.index : t.index;
            if (i >= 0 && i < v.length) next.push(v[i]);
          }
        } else if (t.kind === "slice") {
          if (typeof v === "object" && v.length != undefined) {
            next.push(...Array.from(v).slice(t.start ?? 0, t.end == undefined ? undefined : t.end + 1));
          }
        } else {
          next.push(v); // filters/modifiers: not evaluated here
        }
      }
      values = next;
    }
    return values;
  }

  function schemaCheck(schemaName, tokens) {
    let typeName = schemaName;
    let field;
    const walked = [];
    for (const t of tokens) {
      if (t.kind === "field") {
        const defs = T.datatypes[typeName];
        if (defs == undefined) return { ok: false, reason: `no datatype ${JSON.stringify(typeName)} in the player's datatypes` };
        field = defs.find((f) => f.name === t.name && !f.isConstant);
        if (field == undefined) {
          return {
            ok: false,
            reason: `field ${JSON.stringify(t.name)} not in ${typeName}${walked.length ? ` (at ${walked.join("")})` : ""}; fields: ${defs.filter((f) => !f.isConstant).map((f) => f.name).join(", ")}`,
          };
        }
        typeName = field.type;
        walked.push("." + t.name);
      } else if (t.kind === "index" || t.kind === "slice") {
        if (!field?.isArray) return { ok: false, reason: `${walked.join("") || "message"} is not an array` };
        walked.push(t.kind === "index" ? `[${t.index}]` : "[:]");
      }
    }
    return { ok: true, leafType: field?.type };
  }

  T.evalPaths = function evalPaths(paths) {
    const topicNames = T.topics.map((t) => t.name);
    const out = [];
    for (const path of paths) {
      const { topic, tokens, unparsed } = splitPath(path, topicNames);
      const topicInfo = T.topics.find((t) => t.name === topic);
      const r = { path, topic, topicInPlayer: topicInfo != undefined, schemaName: topicInfo?.schemaName };
      if (unparsed) r.unparsed = unparsed;
      if (tokens.some((t) => t.kind === "filter" || t.kind === "modifier")) r.note = "filters/modifiers not evaluated";
      if (topicInfo) {
        r.schema = schemaCheck(topicInfo.schemaName, tokens);
        let messages = 0;
        let numeric = 0;
        let primitive = 0;
        let sample;
        // Preloaded block cache (files); live sources have none: use the messages delivered.
        let events = [];
        for (const block of T.messageCache?.blocks ?? []) events = events.concat(block?.messagesByTopic?.[topic] ?? []);
        r.source = "blockCache";
        if (events.length === 0 && (T.recentMessages[topic] ?? []).length > 0) {
          events = T.recentMessages[topic];
          r.source = "recentMessages";
        }
        {
          for (const ev of events) {
            messages++;
            for (const v of evaluate(ev.message, tokens)) {
              if (typeof v === "number" || typeof v === "bigint" || typeof v === "boolean") numeric++;
              if (v != undefined && typeof v !== "object") {
                primitive++;
                if (sample === undefined) sample = typeof v === "bigint" ? v.toString() : v;
              }
            }
          }
        }
        Object.assign(r, { messagesInBlockCache: messages, numericValues: numeric, primitiveValues: primitive, sampleValue: sample });
      }
      out.push(r);
    }
    return out;
  };

  // ---- the layout as Studio holds it now (after its own migrations / default-config saves) ----
  T.currentLayout = async function currentLayout() {
    if (!T.layoutStorage || !T.layoutId) return undefined;
    const layout = await T.layoutStorage.get("local", T.layoutId);
    return layout ? (layout.working?.data ?? layout.baseline.data) : undefined;
  };

  // ---- panels: what each mosaic tile shows ----
  const PLACEHOLDERS = [
    /Unknown panel type: [^\n]*/g,
    /Waiting for [^\n]*/g,
    /No data[^\n]*/gi,
    /No messages[^\n]*/gi,
    /Select a topic[^\n]*/g,
    /This panel encountered an unexpected error/g,
    /Something went wrong[^\n]*/g,
    /Missing transform[^\n]*/gi,
    /No topic[^\n]*/gi,
  ];
  const visible = (el) => {
    const r = el.getBoundingClientRect();
    const s = getComputedStyle(el);
    return r.width > 2 && r.height > 2 && s.visibility !== "hidden" && s.display !== "none" && Number(s.opacity) > 0.05;
  };
  const rectOf = (el) => {
    const r = el.getBoundingClientRect();
    return { x: r.x, y: r.y, width: r.width, height: r.height };
  };
  // Transparent wrappers (hover layers, zoom overlays) cover whole charts; only mask out elements
  // that paint: text, icons, form controls, or a background.
  const paintsSomething = (el) => {
    if (["BUTTON", "svg", "INPUT", "IMG", "TEXTAREA", "SELECT"].includes(el.tagName)) return true;
    for (const n of el.childNodes) if (n.nodeType === 3 && n.textContent.trim() !== "") return true;
    const s = getComputedStyle(el);
    const bg = s.backgroundColor.match(/rgba?\(([^)]+)\)/);
    if (bg) {
      const parts = bg[1].split(",").map(Number);
      if (parts.length < 4 || parts[3] > 0.05) return true;
    }
    return s.borderTopWidth !== "0px" || s.borderLeftWidth !== "0px";
  };
  const overlaps = (a, b) => a.x < b.x + b.width && b.x < a.x + a.width && a.y < b.y + b.height && b.y < a.y + a.height;

  T.inspectPanels = function inspectPanels() {
    const out = [];
    for (const el of document.querySelectorAll('[data-testid^="panel-mouseenter-container "]')) {
      const id = el.getAttribute("data-testid").slice("panel-mouseenter-container ".length);
      const type = id.split("!")[0];
      const header = el.querySelector('[data-testid="mosaic-drag-handle"]');
      const title = (header?.innerText ?? "").split("\n").map((s) => s.trim()).filter(Boolean)[0];
      const text = el.innerText ?? "";
      const placeholders = [];
      for (const re of PLACEHOLDERS) for (const m of text.matchAll(re)) placeholders.push(m[0].trim());
      const canvases = [...el.querySelectorAll("canvas")].filter(visible);
      canvases.sort((a, b) => b.clientWidth * b.clientHeight - a.clientWidth * a.clientHeight);
      const canvas = canvases[0];
      let canvasRect;
      const exclude = [];
      if (canvas) {
        canvasRect = rectOf(canvas);
        // everything drawn over the canvas (legends, buttons, labels, hover bars) is not "data"
        for (const other of el.querySelectorAll("*")) {
          if (other === canvas || other.contains(canvas) || other.tagName === "CANVAS") continue;
          if (!visible(other) || !paintsSomething(other)) continue;
          const r = rectOf(other);
          if (overlaps(r, canvasRect)) exclude.push(r);
        }
      }
      const info = { id, type, title, placeholders, canvasRect, exclude, textSample: text.slice(0, 600) };
      if (type === "RosOut") {
        const rows = [...el.querySelectorAll("div[title]")].filter((d) => /^\[\s*(DEBUG|INFO|WARN|ERROR|FATAL)\]/.test(d.innerText ?? ""));
        info.logRows = rows.length;
        info.logSample = rows.slice(0, 3).map((d) => d.innerText.replace(/\s+/g, " ").trim());
      }
      if (type === "Plot" || type === "StateTransitions") {
        // series / row labels as Studio rendered them
        const labels = type === "Plot"
          ? [...el.querySelectorAll("p, span")].filter((n) => n.children.length === 0 && /^\//.test(n.textContent ?? "")).map((n) => n.textContent)
          : [...el.querySelectorAll("button")].map((b) => (b.textContent ?? "").trim()).filter(Boolean);
        info.labels = [...new Set(labels)];
      }
      out.push(info);
    }
    return out;
  };

  // Pixel statistics of a PNG (base64) with some rectangles masked out; offsets in CSS pixels.
  T.pixelStats = async function pixelStats(b64, origin, exclude, scale) {
    const img = new Image();
    img.src = "data:image/png;base64," + b64;
    await img.decode();
    const c = document.createElement("canvas");
    c.width = img.width;
    c.height = img.height;
    const g = c.getContext("2d", { willReadFrequently: true });
    g.drawImage(img, 0, 0);
    const d = g.getImageData(0, 0, c.width, c.height).data;
    const mask = new Uint8Array(c.width * c.height);
    for (const r of exclude) {
      const x0 = Math.max(0, Math.floor((r.x - origin.x) * scale));
      const y0 = Math.max(0, Math.floor((r.y - origin.y) * scale));
      const x1 = Math.min(c.width, Math.ceil((r.x + r.width - origin.x) * scale));
      const y1 = Math.min(c.height, Math.ceil((r.y + r.height - origin.y) * scale));
      for (let y = y0; y < y1; y++) mask.fill(1, y * c.width + x0, y * c.width + Math.max(x0, x1));
    }
    const hist = new Map();
    let counted = 0;
    let colored = 0;
    // State Transitions draws a topic's first value as a grey bar (~#b8b8b8): a log with one place
    // is all grey, which the colour count alone reads as an empty panel.
    let stateGrey = 0;
    for (let i = 0; i < mask.length; i++) {
      if (mask[i]) continue;
      const r = d[i * 4], gg = d[i * 4 + 1], b = d[i * 4 + 2];
      counted++;
      const chroma = Math.max(r, gg, b) - Math.min(r, gg, b);
      if (chroma > 60) colored++;
      if (chroma <= 8 && r >= 176 && r <= 199) stateGrey++;
      const key = ((r >> 3) << 10) | ((gg >> 3) << 5) | (b >> 3);
      hist.set(key, (hist.get(key) ?? 0) + 1);
    }
    let modeKey = 0;
    let modeCount = 0;
    for (const [k, n] of hist) if (n > modeCount) [modeKey, modeCount] = [k, n];
    const mr = (modeKey >> 10) << 3, mg = ((modeKey >> 5) & 31) << 3, mb = (modeKey & 31) << 3;
    let nonBackground = 0;
    for (let i = 0; i < mask.length; i++) {
      if (mask[i]) continue;
      const diff = Math.abs(d[i * 4] - mr) + Math.abs(d[i * 4 + 1] - mg) + Math.abs(d[i * 4 + 2] - mb);
      if (diff > 48) nonBackground++;
    }
    return { counted, colored, stateGrey, nonBackground, distinctColors: hist.size,
             background: [mr, mg, mb] };
  };
})();

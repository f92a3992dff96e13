// Replay recorded messages through the Foxglove WebSocket protocol's reference server.
//
//   node serve.mjs MESSAGES.jsonl [RATE_HZ]
//
// @foxglove/ws-protocol's FoxgloveServer is the TypeScript implementation of the protocol
// (subprotocol foxglove.websocket.v1, as foxglove_bridge before 3.x speaks it): a server that is
// not built on foxglove-sdk like topolog's own. MESSAGES.jsonl holds one JSON object per line:
//   {"kind": "channel", "topic", "encoding", "schemaName", "schema", "schemaEncoding"}
//   {"kind": "message", "topic", "logTime" (ns, string), "data" (base64)}
// The server listens on 127.0.0.1 (a free port), prints "listening PORT", waits until every
// channel has a subscriber, publishes the messages in file order at RATE_HZ (default 500), prints
// "published N", and serves on until it is killed.
import { readFileSync } from "node:fs";
import wsProtocol from "@foxglove/ws-protocol"; // CommonJS: no named exports
import { WebSocketServer } from "ws";

const { FoxgloveServer } = wsProtocol;

const [file, rateArg] = process.argv.slice(2);
if (!file) {
  console.error("usage: node serve.mjs MESSAGES.jsonl [RATE_HZ]");
  process.exit(2);
}
const records = readFileSync(file, "utf8").split("\n").filter(Boolean).map((l) => JSON.parse(l));
const rateHz = Number(rateArg ?? 500);

const server = new FoxgloveServer({ name: "topolog reference-server test" });
const ids = new Map();
for (const r of records.filter((r) => r.kind === "channel")) {
  ids.set(r.topic, server.addChannel({
    topic: r.topic,
    encoding: r.encoding,
    schemaName: r.schemaName,
    schema: r.schema,
    schemaEncoding: r.schemaEncoding,
  }));
}
const messages = records.filter((r) => r.kind === "message");

const subscribed = new Set();
let started = false;
server.on("subscribe", (id) => {
  subscribed.add(id);
  if (!started && subscribed.size === ids.size) {
    started = true;
    publish(0);
  }
});
server.on("error", (error) => console.error(`server error: ${error}`));

function publish(i) {
  if (i === messages.length) {
    console.log(`published ${i}`);
    return;
  }
  const m = messages[i];
  server.sendMessage(ids.get(m.topic), BigInt(m.logTime), Buffer.from(m.data, "base64"));
  setTimeout(() => publish(i + 1), 1000 / rateHz);
}

const ws = new WebSocketServer({
  host: "127.0.0.1",
  port: 0,
  handleProtocols: (protocols) => server.handleProtocols(protocols),
});
ws.on("listening", () => console.log(`listening ${ws.address().port}`));
ws.on("connection", (conn, req) => {
  server.handleConnection(conn, `${req.socket.remoteAddress}:${req.socket.remotePort}`);
});

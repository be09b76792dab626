// The official JavaScript client (@foxglove/ws-protocol, over the `ws` package) against `bruce foxglove`:
// connect offering foxglove.websocket.v1, wait for /state to be advertised, subscribe, print one JSON line with
// what was negotiated and received, exit. Usage: node foxglove_ws_protocol_client.js URL N_MESSAGES
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");

const [url, nText] = process.argv.slice(2);
const want = Number(nText);
const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });
const out = { subprotocol: null, offered: FoxgloveClient.SUPPORTED_SUBPROTOCOL, serverName: null, topics: [],
              schemaEncoding: null, ticks: [], error: null };
const guard = setTimeout(() => { out.error = "timed out"; done(1); }, 60000);
let subscribed = false;

function done(code) {
  clearTimeout(guard);
  console.log(JSON.stringify(out));
  try { client.close(); } catch (e) { /* already closed */ }
  process.exit(code);
}

client.on("open", () => { out.subprotocol = ws.protocol; });
client.on("error", (e) => { out.error = String(e && e.message ? e.message : e); done(1); });
client.on("serverInfo", (info) => { out.serverName = info.name; });
client.on("advertise", (channels) => {
  for (const ch of channels) {
    out.topics.push(ch.topic);
    if (ch.topic === "/state" && !subscribed) {
      subscribed = true;
      out.schemaEncoding = ch.schemaEncoding;
      client.subscribe(ch.id);
    }
  }
});
client.on("message", ({ data }) => {
  const rec = JSON.parse(new TextDecoder().decode(data));
  out.ticks.push(rec.tick);
  if (out.ticks.length >= want) done(0);
});

// The receiving end of WS /ws/live, in a worker: the page's main thread draws the charts
// (and, with the 3D view, waits for its WebGL frames), so frames received there would queue
// behind the drawing. Here each frame is taken the moment it arrives, dated, parsed and
// handed on as one flat Float64Array (rows x columns, null -> NaN), transferred, not copied.
//
// main -> worker: {type: "connect", url}: connect (at once, if not connected or connecting)
//                 and reconnect after each close, until a hold
//                 {type: "hold"}: no reconnecting after a close (the login page is up); the
//                 open connection, if any, stays until the server closes it
// worker -> main: {type: "conn", state: "connecting" | "open" | "closed", since_epoch_ms}
//                 (closed with the close's code and reason; since_epoch_ms: when the
//                 connection was asked for, performance.timeOrigin + performance.now())
//                 {type: "samples", rows, width, data, skipped, every, first_seq,
//                  newest_seq, newest_wall_s, backlog, arrival_epoch_ms}
//                 hello and status frames as the server sent them
// A close with 1008 (the server's "credentials no longer valid: log in again") holds: it is
// not retried until the page says "connect" again (after a new login).

const RECONNECT_MS = 1000;

function samples(msg, arrivalEpochMs) {
  const rows = msg.rows;
  const n = rows.length;
  const width = n ? rows[0].length : 0;
  const data = new Float64Array(n * width);
  for (let i = 0; i < n; i++) {
    const row = rows[i];
    const base = i * width;
    for (let k = 0; k < width; k++) {
      const v = row[k];
      data[base + k] = v === null ? NaN : v;
    }
  }
  const seq = (v) => (typeof v === "number" ? v : null);
  return {type: "samples", rows: n, width, data, skipped: msg.skipped || 0,
    every: msg.every || 1, first_seq: seq(msg.first_seq), newest_seq: seq(msg.newest_seq),
    newest_wall_s: typeof msg.newest_wall_s === "number" ? msg.newest_wall_s : null,
    backlog: msg.backlog === true, arrival_epoch_ms: arrivalEpochMs};
}

const CREDENTIALS_ENDED = 1008;

let url = null;
let ws = null;  // the connection, open or connecting
let retry = null;  // the reconnect timer
let held = false;

function connect() {
  retry = null;
  const since = performance.timeOrigin + performance.now();
  self.postMessage({type: "conn", state: "connecting", since_epoch_ms: since});
  const socket = new WebSocket(url);
  ws = socket;
  socket.onopen = () => self.postMessage({type: "conn", state: "open", since_epoch_ms: since});
  socket.onmessage = (ev) => {
    const arrival = Date.now();  // the wall clock, as the server dates its samples
    const msg = JSON.parse(ev.data);
    if (msg.type === "samples") {
      const out = samples(msg, arrival);
      self.postMessage(out, [out.data.buffer]);
    } else {
      self.postMessage(msg);
    }
  };
  socket.onclose = (ev) => {
    if (ws === socket) ws = null;
    if (ev.code === CREDENTIALS_ENDED) held = true;  // until the page asks again
    self.postMessage({type: "conn", state: "closed", code: ev.code, reason: ev.reason,
      since_epoch_ms: since});
    if (!held && ws === null && retry === null) retry = setTimeout(connect, RECONNECT_MS);
  };
}

self.onmessage = (e) => {
  if (e.data.type === "connect") {
    url = e.data.url;
    held = false;
    if (ws !== null) return;  // open or on its way: nothing to do
    clearTimeout(retry);
    connect();
  } else if (e.data.type === "hold") {
    held = true;
    clearTimeout(retry);
    retry = null;
  }
};

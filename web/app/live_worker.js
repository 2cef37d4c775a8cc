// The receiving end of WS /ws/live, in a worker: the page's main thread draws the charts
// (and, with the 3D view, waits for its WebGL frames), so frames received there would queue
// behind the drawing. Here each frame is taken the moment it arrives, dated, parsed and
// handed on as one flat Float64Array (rows x columns, null -> NaN), transferred, not copied.
//
// main -> worker: {type: "connect", url}
// worker -> main: {type: "conn", state: "connecting" | "open" | "closed"}
//                 {type: "samples", rows, width, data, skipped, every, first_seq,
//                  newest_seq, newest_wall_s, backlog, arrival_epoch_ms}
//                 hello and status frames as the server sent them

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

function connect(url) {
  self.postMessage({type: "conn", state: "connecting"});
  const ws = new WebSocket(url);
  ws.onopen = () => self.postMessage({type: "conn", state: "open"});
  ws.onmessage = (ev) => {
    const arrival = Date.now();  // the wall clock, as the server dates its samples
    const msg = JSON.parse(ev.data);
    if (msg.type === "samples") {
      const out = samples(msg, arrival);
      self.postMessage(out, [out.data.buffer]);
    } else {
      self.postMessage(msg);
    }
  };
  ws.onclose = () => {
    self.postMessage({type: "conn", state: "closed"});
    setTimeout(() => connect(url), RECONNECT_MS);
  };
}

self.onmessage = (e) => {
  if (e.data.type === "connect") connect(e.data.url);
};

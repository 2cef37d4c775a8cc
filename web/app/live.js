// Live traces from WS /ws/live: every 2 ms sample into typed-array ring buffers, the charts
// redrawn at most once per animation frame and about MAX_REDRAWS_PER_S times a second at
// most (never per message). The stream is received in a worker (live_worker.js), so frames are
// taken and dated on arrival even while the main thread is drawing. A close for ended
// credentials (1008) is a session's end, not a server gone: it brings the login page as an
// API call's 401 does, and the stream waits (no reconnecting) until the next login.
//
// window.tribo.stats, for tests and the latency benchmark:
//   samples      rows received            frames      sample frames received
//   backlogRows  of those, rows of the recent past the server sent first on connecting
//   statusFrames status frames received   skipped     rows the server skipped for us
//   every        the newest frame's decimation: 1 row sent of `every` (>1 only in fast pace)
//   decimated    rows the server left out of a decimated stream on purpose (not missing)
//   gaps         rows neither received, nor reported skipped, nor decimated (should stay 0)
//   lastSeq      ring seq of the newest row (samples + skipped + decimated + gaps = the seqs
//                covered since the connection's first frame)
//   redraws      chart redraws            lastT       t_s of the newest row
//   lastRunId    run_id of the newest row (-1: idle)   segments  x restarts (run changes)
//   lastClose    {code, reason} of the stream's last close (null: none yet)
//   lastArrival  performance.now() when the main thread took the newest frame
//   arrivals     the last ARRIVALS_KEPT frames: {seq, perf_ms, epoch_ms, run_id, t_first_s,
//                t_last_s, rows, newest_ms, oldest_ms, handed_ms}: seq = 1, 2, ... (frames
//                counted); epoch_ms = the wall clock (Date.now(), ms since 1970) at which the
//                frame arrived in the page (its worker), perf_ms = performance.now() when
//                the main thread took it; newest_ms /
//                oldest_ms the latency of the frame's newest / oldest sample: arrival - the
//                wall time the control loop wrote it (the frame's newest_wall_s, the oldest
//                (rows - 1) wall periods earlier); handed_ms the newest sample's age when
//                the main thread took the frame into the charts' buffers (all three null
//                for backlog frames: old on purpose)
//   drawn        the last ARRIVALS_KEPT redraws: {seq, perf_ms, age_ms}: seq = 1, 2, ...
//                (redraws counted), performance.now() when the redraw was done, and the age
//                then (wall clock) of the newest sample it drew
//   latency      {frames, newest, oldest, handed, drawn: {p50_ms, p95_ms, max_ms}} over
//                `arrivals` / `drawn`, refreshed each second (null until the server dates
//                its frames)

import { reportUnauthorized } from "./api.js";
import { PanelGroup, TRACE_COLUMNS_USED, columnNames, decimalsOf, describeColumn, setColumns,
  unitOf } from "./plots.js";
import { $, el, emit, fixed, on } from "./util.js";

const MAX_WINDOW_S = 60;
const ARRIVALS_KEPT = 2000;
const MAX_REDRAWS_PER_S = 30;  // smooth to the eye; the rest of the frame budget stays free
const REDRAW_JITTER_MS = 4;  // a frame that comes this much early still draws
const WORKER_RESTART_MS = 1000;
const CREDENTIALS_ENDED = 1008;  // the server's close when the stream's credentials end
const NUMBERS_EVERY_MS = 200;
const RING_COLUMNS = ["t_s", "run_id", "step", ...TRACE_COLUMNS_USED,
  "vertical_speed_rpm", "tangential_force_n"].filter((c, i, a) => a.indexOf(c) === i);

// the latest values' labels (the console's wording; the units come from the server)
const LATEST_LABELS = {
  normal_force_n: "normal force", normal_force_ref_n: "  reference",
  tangential_force_n: "tangential", friction_coefficient: "friction μ",
  disk_speed_rpm: "disk speed", sliding_speed_m_s: "sliding speed",
  sliding_distance_m: "distance", carrier_position_mm: "carrier",
  vertical_speed_rpm: "vert. motor", specimen_temp_c: "T specimen",
  disk_temp_c: "T disk", load_cell_temp_c: "T load cell",
};
const LATEST_HIDDEN = new Set(["t_s", "run_id", "seq", "step", "disk_speed_ref_rpm",
  "disk_angle_deg", "vertical_speed_ref_rpm", "vertical_torque_ref_nm", "disk_torque_ref_nm"]);

export const stats = {
  connected: false, connects: 0, lastClose: null, period_s: null, columns: null,
  samples: 0, backlogRows: 0, frames: 0, statusFrames: 0, skipped: 0, redraws: 0, segments: 0,
  every: 1, decimated: 0, gaps: 0, lastSeq: null, decimatedStream: false,
  lastT: null, lastRunId: null, lastStep: null, lastArrival: null,
  arrivals: [], drawn: [], latency: null, drawMsLast: 0, drawMsMax: 0,
};

function keepLast(list, item) {
  list.push(item);
  if (list.length > ARRIVALS_KEPT) list.splice(0, list.length - ARRIVALS_KEPT);
}

function quantiles(values) {
  const d = values.slice().sort((x, y) => x - y);
  const q = (p) => d[Math.min(d.length - 1, Math.floor(p * d.length))];
  return {p50_ms: q(0.5), p95_ms: q(0.95), max_ms: d[d.length - 1]};
}

/** Latency quantiles of the kept frames (sample written -> frame arrived in the page). */
export function latency() {
  const a = stats.arrivals.filter((f) => f.newest_ms !== null);
  if (!a.length) return null;
  const summary = (key) => quantiles(a.map((f) => f[key]));
  const drawn = stats.drawn.map((d) => d.age_ms);
  return {frames: a.length, newest: summary("newest_ms"), oldest: summary("oldest_ms"),
    handed: summary("handed_ms"), drawn: drawn.length ? quantiles(drawn) : null};
}

class Ring {
  // Each column is stored twice (at i and i + cap), so the newest n samples are always
  // one contiguous subarray: no copy to hand them to uPlot.
  constructor(cap, names) {
    this.cap = cap;
    this.w = 0;
    this.n = 0;
    this.cols = Object.fromEntries(names.map((k) => [k, new Float64Array(2 * cap)]));
  }

  clear() { this.w = 0; this.n = 0; }

  view(name, from = 0) {
    const end = this.w + this.cap;
    return this.cols[name].subarray(end - this.n + from, end);
  }

  last(name) {
    return this.n ? this.cols[name][this.w + this.cap - 1] : NaN;
  }

  /** Index (in the current view) of the first t >= t0. */
  firstAtOrAfter(t0) {
    const t = this.view("t_s");
    let lo = 0;
    let hi = t.length;
    while (lo < hi) {
      const mid = (lo + hi) >> 1;
      if (t[mid] < t0) lo = mid + 1; else hi = mid;
    }
    return lo;
  }
}

export class LiveView {
  constructor() {
    this.windowS = 10;
    this.paused = false;
    this.pausedByZoom = false;
    this.dirty = false;
    this.ring = null;
    this.index = null;
    this.latest = {};
    this.lastNumbers = 0;
    this.lastDraw = -Infinity;
    this.newestWallMs = null;
    this.prevSeq = null;  // newest seq of the previous frame
    // what the charts hold: {run: run id (-1 the idle rig, null nothing yet), originT: the
    // t_s of x = 0, ended: the run has ended (its data kept), endedT: t_s then}
    this.segment = {run: null, originT: 0, ended: false, endedT: null};
    this.prevEvery = 1;
    this.rate = {at: performance.now(), samples: 0, frames: 0, redraws: 0};
    this.group = new PanelGroup($("#live-panels"), {
      syncKey: "live",
      onZoom: () => this.setPaused(true, true),
      onReset: () => { if (this.pausedByZoom) this.setPaused(false); },
    });
    this._latestTable();
    this.tCell = $("#live-t");
    $("#live-window").addEventListener("change", (e) => {
      this.windowS = Number(e.target.value);
      this.dirty = true;
      if (this.paused) this._freeze();
    });
    $("#live-pause").addEventListener("click", () => this.setPaused(!this.paused));
    window.tribo.stats = stats;
    window.tribo.latency = latency;
    window.tribo.live = this;
    this.held = false;  // the login page is up: no reconnecting until the next login
    this.worker = null;
    on("auth", (a) => (a.state === "in" ? this.resume() : this.hold()));
    this.connect();
    const tick = () => {
      requestAnimationFrame(tick);
      this.frame();
    };
    requestAnimationFrame(tick);
    setInterval(() => this._rates(), 1000);
  }

  // --- stream ----------------------------------------------------------------------------
  /** The stream worker reconnects by itself (but after a 1008); one that fails is replaced. */
  connect() {
    const worker = new Worker(new URL("./live_worker.js", import.meta.url), {type: "module"});
    this.worker = worker;
    worker.onmessage = (e) => this.onMessage(e.data);
    worker.onerror = worker.onmessageerror = (e) => {
      e.preventDefault?.();
      console.error("live stream worker failed:", e.message || e);
      worker.terminate();
      if (this.worker === worker) this.worker = null;
      this.onConn({state: "closed"});
      setTimeout(() => { if (!this.held && !this.worker) this.connect(); }, WORKER_RESTART_MS);
    };
    this._conn("connecting");
    this._ask();
  }

  _ask() {
    const proto = location.protocol === "https:" ? "wss:" : "ws:";
    this.worker.postMessage({type: "connect", url: `${proto}//${location.host}/ws/live`});
  }

  /** The login page is up: the stream is not reconnected after its next close. */
  hold() {
    this.held = true;
    this.worker?.postMessage({type: "hold"});
    if ($("#conn").dataset.state === "closed") this._conn("held");  // no server gone said
  }

  /** Logged in (again): the stream connects once, unless it is still open. */
  resume() {
    if (!this.held) return;
    this.held = false;
    if (this.worker) this._ask(); else this.connect();
  }

  onConn({state, code, reason, since_epoch_ms: since}) {
    if (state === "open") { stats.connected = true; stats.connects += 1; }
    if (state === "closed") {
      stats.connected = false;
      stats.lastClose = {code: code ?? null, reason: reason ?? ""};
      if (code === CREDENTIALS_ENDED) {
        this._conn("ended");
        // the socket's credentials, as of when it connected, ended: as a 401 of a request
        // sent then (one from before the latest login is not this session's end)
        reportUnauthorized(typeof since === "number" ? since - performance.timeOrigin
          : performance.now());
        // unless the handler brought the login page (which holds the stream at once), the
        // credentials that ended were those before the latest login: connect with the new
        if (!this.held) {
          setTimeout(() => { if (!this.held && this.worker) this._ask(); }, WORKER_RESTART_MS);
        }
        return;
      }
      if (this.held) { this._conn("held"); return; }  // logged out: not a server gone
    }
    this._conn(state);
  }

  _conn(state) {
    const node = $("#conn");
    node.dataset.state = state;
    node.textContent = {connecting: "live: connecting", open: "live: connected",
      closed: "live: disconnected (retrying)", ended: "live: session ended",
      held: "live: waiting for a login"}[state];
    // the stream lost: nothing shown can be trusted until it is back (a session's end is
    // no server gone: the login page says it)
    if (state !== "connecting") {
      const gone = state === "closed";
      $("#server-gone").hidden = !gone;
      document.body.dataset.server = gone ? "gone" : "up";
    }
  }

  onMessage(msg) {
    if (msg.type === "samples") this.onSamples(msg);
    else if (msg.type === "conn") this.onConn(msg);
    else if (msg.type === "status") { stats.statusFrames += 1; emit("status", msg); }
    else if (msg.type === "hello") this.onHello(msg);
  }

  onHello(msg) {
    setColumns(msg.column_info);
    stats.columns = msg.columns;
    stats.decimatedStream = msg.decimated === true;
    this.prevSeq = null;  // a new connection: seqs are counted from its first frame
    this.prevEvery = 1;
    stats.period_s = msg.period_s;
    stats.wall_period_s = msg.wall_period_s ?? null;
    this.index = Object.fromEntries(msg.columns.map((c, i) => [c, i]));
    const cap = Math.ceil(MAX_WINDOW_S / msg.period_s) + 16;
    this.ring = new Ring(cap, RING_COLUMNS.filter((c) => c in this.index));
    this.segment = {run: null, originT: 0, ended: false, endedT: null};
    this._latestTable();
    // [buffer, column index in a row] for each column kept
    this.ringCols = Object.entries(this.ring.cols).map(([c, buffer]) => [buffer, this.index[c]]);
  }

  /** msg.data: msg.rows x msg.width values, row-major, in the hello's column order. */
  onSamples(msg) {
    const n = msg.rows;
    if (!this.ring || !n) return;
    const now = performance.now();
    const epochNow = Date.now();
    const {data, width} = msg;
    const ring = this.ring;
    const {cap} = ring;
    const iT = this.index.t_s;
    const iRun = this.index.run_id;
    const pairs = this.ringCols;
    const iRingT = pairs.findIndex(([buffer]) => buffer === ring.cols.t_s);
    let drawn = false;
    for (let r = 0; r < n; r++) {
      const base = r * width;
      const t = data[base + iT];
      const run = data[base + iRun];
      const restarted = stats.lastT !== null && t < stats.lastT;
      const segment = this.segment;
      const kept = segment.run !== null && segment.run >= 0;  // a run's data in the charts
      if (run >= 0) {  // a run's row (idle rows: null, NaN here, or -1)
        // t_s restarts at 0 with each run: a new x segment
        if (segment.run !== run || restarted) this._newSegment(run, 0);
      } else if (kept) {
        // the run ended (completed, aborted, E-STOPped): its data stays in the charts
        // until the next run starts; the idle rows only update the numbers
        if (!segment.ended) { segment.ended = true; segment.endedT = t; }
        stats.lastT = t;
        stats.lastRunId = run;
        continue;
      } else if (segment.run === null || restarted) {
        // an idle rig: its own clock, from the first idle row seen (the server's idle
        // t_s runs on from the last run's start)
        this._newSegment(-1, t);
      }
      const w = ring.w;
      for (let k = 0; k < pairs.length; k++) {
        const a = pairs[k][0];
        a[w] = a[w + cap] = data[base + pairs[k][1]];
      }
      if (this.segment.originT) {
        const a = pairs[iRingT][0];
        a[w] = a[w + cap] = t - this.segment.originT;
      }
      ring.w = w + 1 === cap ? 0 : w + 1;
      if (ring.n < cap) ring.n += 1;
      drawn = true;
      stats.lastT = t;
      stats.lastRunId = run;
    }
    const last = data.slice((n - 1) * width, n * width);  // NaN where the server sent null
    const step = last[this.index.step];
    stats.lastStep = Number.isNaN(step) ? null : step;
    stats.samples += n;
    stats.frames += 1;
    stats.skipped += msg.skipped;
    this._countSeqs(msg);
    stats.lastArrival = now;
    const arrival = msg.arrival_epoch_ms;
    let newest = null;
    let oldest = null;
    let handed = null;
    if (msg.backlog) stats.backlogRows += n;
    if (msg.newest_wall_s !== null) this.newestWallMs = msg.newest_wall_s * 1000;
    if (msg.newest_wall_s !== null && !msg.backlog) {
      newest = arrival - this.newestWallMs;
      oldest = newest + (n - 1) * (stats.wall_period_s ?? stats.period_s) * 1000;
      handed = epochNow - this.newestWallMs;
    }
    keepLast(stats.arrivals, {seq: stats.frames, perf_ms: now, epoch_ms: arrival,
      run_id: stats.lastRunId, t_first_s: data[iT], t_last_s: stats.lastT, rows: n,
      newest_ms: newest, oldest_ms: oldest, handed_ms: handed});
    this.lastRow = last;
    if (drawn) this.dirty = true;
  }

  /** The charts start a new segment: a run's (run id, x = its t_s) or the idle rig's
   * (run -1, x = t_s - originT). */
  _newSegment(run, originT) {
    this.ring.clear();
    this.segment = {run, originT, ended: false, endedT: null};
    stats.segments += 1;
    const node = $("#view-live");
    node.dataset.segmentRun = String(run);
    node.dataset.segmentEnded = "false";
    window.tribo.segment = this.segment;
  }

  /**
   * Rows the frame's seqs cover but that did not come: reported `skipped` (the client fell
   * behind), else decimated on purpose (fast pace: the frame, or the one before it, sent
   * one row of `every`), else an unexplained gap.
   */
  _countSeqs(msg) {
    const every = msg.every || 1;
    stats.every = every;
    if (msg.newest_seq === null || msg.first_seq === null) return;
    const covered = this.prevSeq === null
      ? msg.newest_seq - msg.first_seq + 1 : msg.newest_seq - this.prevSeq;
    const missing = Math.max(0, covered - msg.rows - msg.skipped);
    if (every > 1 || this.prevEvery > 1) stats.decimated += missing;
    else stats.gaps += missing;
    this.prevSeq = msg.newest_seq;
    this.prevEvery = every;
    stats.lastSeq = msg.newest_seq;
  }

  // --- drawing ---------------------------------------------------------------------------
  frame() {
    const now = performance.now();
    if (this.lastRow && now - this.lastNumbers >= NUMBERS_EVERY_MS) {
      this.lastNumbers = now;
      this._numbers();
    }
    if (!this.dirty || this.paused || !this.ring || !this.visible()) return;
    if (now - this.lastDraw < 1000 / MAX_REDRAWS_PER_S - REDRAW_JITTER_MS) return;
    this.lastDraw = now;
    this.dirty = false;
    const t0 = performance.now();
    const {x, cols, range} = this._window(false);
    this.group.setData(x, cols, range);
    stats.redraws += 1;
    const t1 = performance.now();
    if (this.newestWallMs !== null) {
      keepLast(stats.drawn, {seq: stats.redraws, perf_ms: t1, age_ms: Date.now() - this.newestWallMs});
    }
    stats.drawMsLast = t1 - t0;
    stats.drawMsMax = Math.max(stats.drawMsMax, stats.drawMsLast);
  }

  visible() {
    return !document.getElementById("view-live").hidden;
  }

  /** The rolling window's data (views into the ring, or copies when frozen). */
  _window(copy) {
    const ring = this.ring;
    const tLast = ring.last("t_s");
    const from = ring.n ? ring.firstAtOrAfter(tLast - this.windowS) : 0;
    const take = (name) => (copy ? ring.view(name, from).slice() : ring.view(name, from));
    const x = take("t_s");
    const cols = {};
    for (const c of TRACE_COLUMNS_USED) {
      if (!(c in ring.cols)) continue;
      const v = take(c);
      // uPlot draws gaps for null, not NaN (friction_coefficient without load)
      cols[c] = c === "friction_coefficient" ? Array.from(v, (y) => (Number.isNaN(y) ? null : y)) : v;
    }
    const tFirst = x.length ? x[0] : 0;
    const start = x.length ? Math.max(tFirst, tLast - this.windowS) : 0;
    return {x, cols, range: [start, start + this.windowS]};
  }

  _freeze() {
    if (!this.ring) return;
    const {x, cols, range} = this._window(true);
    this.group.setData(x, cols, range);
  }

  setPaused(paused, byZoom = false) {
    if (paused && !this.paused) this._freeze();
    this.paused = paused;
    this.pausedByZoom = paused && byZoom;
    if (!paused) {
      this.group.zoomed = null;
      this.dirty = true;
    }
    const button = $("#live-pause");
    button.textContent = paused ? "Resume" : "Pause";
    button.setAttribute("aria-pressed", String(paused));
    button.classList.toggle("active", paused);
    $("#view-live").dataset.paused = String(paused);
  }

  // --- numbers ---------------------------------------------------------------------------
  /**
   * The side card's numbers: every trace column the server streams (its column info), in
   * its order, labelled here (LATEST_LABELS) or by its name; references, torques and the
   * disk angle are left to the charts (LATEST_HIDDEN). A column the server adds shows up by
   * itself; units and decimals are the server's. Two columns of label, value, unit.
   */
  _latestTable() {
    const names = this.index ? Object.keys(this.index) : [...columnNames()];
    const cols = (names.length ? names : Object.keys(LATEST_LABELS))
      .filter((c) => !LATEST_HIDDEN.has(c));
    this.latestCells = {};
    $("#latest").replaceChildren(...cols.map((col) => {
      const cell = el("span", {class: "v", dataset: {latest: col}}, "–");
      this.latestCells[col] = [cell, decimalsOf(col)];
      return el("div", {class: "latest-item", title: describeColumn(col), dataset: {col}},
        el("span", {class: "k"}, LATEST_LABELS[col] || col.replaceAll("_", " ")), cell,
        el("span", {class: "u"}, unitOf(col)));
    }));
  }

  _numbers() {
    const row = this.lastRow;
    for (const [col, i] of Object.entries(this.index)) this.latest[col] = row[i];
    window.tribo.latest = this.latest;
    for (const [col, [cell, decimals]] of Object.entries(this.latestCells)) {
      const text = fixed(this.latest[col], decimals);
      if (cell.textContent !== text) cell.textContent = text;
    }
    this.group.showLatest(this.latest);
    // the charts' time: the run's (its last sample's, once it has ended) or the idle rig's
    // own clock, never the idle rows' t_s running on from the run's
    const seg = this.segment;
    const chartT = this.ring && this.ring.n ? this.ring.last("t_s") : NaN;
    const t = fixed(chartT, decimalsOf("t_s", 4));
    if (this.tCell.textContent !== t) this.tCell.textContent = t;
    this.tCell.dataset.latestT = Number.isNaN(chartT) ? "" : String(chartT);
    const label = seg.run === null ? "no samples yet"
      : seg.run === -1 ? "idle rig"
        : seg.ended ? `run ${seg.run} ended (kept)` : `run ${seg.run}`;
    const node = $("#live-segment");
    if (node.textContent !== label) {
      node.textContent = label;
      node.title = seg.run === -1 ? "the idle rig's time counts from the first idle sample this page received"
        : seg.ended ? "the charts keep the run's last samples until the next run starts; the numbers are the rig's now" : "";
    }
    $("#view-live").dataset.segmentEnded = String(seg.ended);
  }

  _rates() {
    const now = performance.now();
    const dt = (now - this.rate.at) / 1000;
    const samples = (stats.samples - this.rate.samples) / dt;
    const frames = (stats.frames - this.rate.frames) / dt;
    const redraws = (stats.redraws - this.rate.redraws) / dt;
    this.rate = {at: now, samples: stats.samples, frames: stats.frames, redraws: stats.redraws};
    stats.rates = {samples_per_s: samples, frames_per_s: frames, redraws_per_s: redraws};
    stats.latency = latency();
    const rate = $("#live-rate");
    rate.textContent = `${samples.toFixed(0)} samples/s · ${frames.toFixed(0)} frames/s · `
      + `${redraws.toFixed(0)} redraws/s${stats.skipped ? ` · skipped ${stats.skipped}` : ""}`
      + (stats.every > 1 ? ` · 1 row in ${stats.every} (fast pace: the stream is thinned)` : "");
    const lat = stats.latency;
    rate.title = lat ? `latency sample -> page over ${lat.frames} frames: newest sample p50 `
      + `${lat.newest.p50_ms.toFixed(0)} ms, p95 ${lat.newest.p95_ms.toFixed(0)} ms; oldest sample p95 `
      + `${lat.oldest.p95_ms.toFixed(0)} ms; newest sample when drawn p95 `
      + `${lat.drawn ? lat.drawn.p95_ms.toFixed(0) : "–"} ms` : "";
  }
}

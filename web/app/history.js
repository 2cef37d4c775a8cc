// Run history (#/runs) and one run's results (#/runs/{id}): recorded traces (downsampled by
// the server to about 5000 points), per-step figures, the Stribeck curve and its fit.

import { get, getText } from "./api.js";
import { AXIS, PanelGroup, tickValues, uPlot } from "./plots.js";
import { $, clock, duration, el, fmt, message, on, splitUnit } from "./util.js";

const TRACE_POINTS = 5000;
const FIT_POINTS = 200;

/** mu(v) = mu_c + (mu_s - mu_c) exp(-(|v|/v_s)^delta) + mu_v |v| */
export function stribeckMu(fit, v) {
  const a = Math.abs(v);
  return fit.mu_coulomb + (fit.mu_static - fit.mu_coulomb)
    * Math.exp(-((a / fit.stribeck_speed_m_s) ** fit.exponent)) + fit.mu_viscous_s_per_m * a;
}

export function parseCsv(text) {
  const lines = text.trim().split("\n");
  const header = lines[0].split(",");
  const cols = Object.fromEntries(header.map((h) => [h, new Array(lines.length - 1)]));
  const arrays = header.map((h) => cols[h]);
  for (let i = 1; i < lines.length; i++) {
    const parts = lines[i].split(",");
    for (let j = 0; j < arrays.length; j++) {
      const v = parts[j] === "nan" || parts[j] === "" ? null : Number(parts[j]);
      arrays[j][i - 1] = Number.isNaN(v) ? null : v;
    }
  }
  return {header, cols, rows: lines.length - 1};
}

/** The run history, a page at a time (GET /api/runs: newest first, `total` on all pages). */
export class RunsView {
  constructor() {
    this.offset = 0;
    // window.tribo.runs: what the table shows, for tests
    this.info = window.tribo.runs = {refreshes: 0, status: "", limit: null, offset: 0, total: null, ids: []};
    $("#runs-filter").addEventListener("change", () => { this.offset = 0; this.refresh(); });
    $("#runs-limit").addEventListener("change", () => { this.offset = 0; this.refresh(); });
    $("#runs-prev").addEventListener("click", () => this.page(-1));
    $("#runs-next").addEventListener("click", () => this.page(1));
    on("runs-changed", () => { if (!$("#view-runs").hidden) this.refresh(); });
    setInterval(() => { if (!$("#view-runs").hidden) this.refresh(); }, 2000);
  }

  enter() { this.refresh(); }

  page(direction) {
    const limit = Number($("#runs-limit").value);
    this.offset = Math.max(0, this.offset + direction * limit);
    this.refresh();
  }

  async refresh() {
    const status = $("#runs-filter").value;
    const limit = Number($("#runs-limit").value);
    const seq = (this.seq = (this.seq || 0) + 1);
    let page;
    try {
      const query = new URLSearchParams({limit, offset: this.offset});
      if (status) query.set("status", status);
      page = await get(`/api/runs?${query}`);
    } catch (err) {
      message(`runs: ${err.message}`, "error");
      return;
    }
    if (seq !== this.seq) return;  // a newer refresh (another filter or page) is on its way
    if (page.total > 0 && page.offset >= page.total) {  // runs went away under this page
      this.offset = Math.floor((page.total - 1) / limit) * limit;
      this.refresh();
      return;
    }
    const runs = page.items;
    $("#runs-table").dataset.filter = status;
    $("#runs-count").textContent = `${page.total} run${page.total === 1 ? "" : "s"}`;
    $("#runs-range").textContent = runs.length
      ? `${page.offset + 1}–${page.offset + runs.length} of ${page.total}` : "";
    $("#runs-prev").disabled = page.offset === 0;
    $("#runs-next").disabled = page.offset + runs.length >= page.total;
    Object.assign(this.info, {refreshes: this.info.refreshes + 1, status, limit: page.limit,
      offset: page.offset, total: page.total, ids: runs.map((r) => r.id)});
    const head = el("tr", {}, ...["#", "status", "recipe", "seed", "queued", "started", "duration",
      "samples", "queued by", "stopped by", "reason"].map((h) => el("th", {}, h)));
    const rows = runs.map((r) => el("tr", {dataset: {runId: r.id, status: r.status},
      onclick: () => { location.hash = `#/runs/${r.id}`; }},
    el("td", {class: "num"}, el("a", {href: `#/runs/${r.id}`}, r.id)),
    el("td", {}, el("span", {class: `badge ${r.status}`}, r.status)),
    el("td", {}, r.recipe_name),
    el("td", {class: "num"}, r.seed),
    el("td", {class: "num"}, clock(r.created_at)),
    el("td", {class: "num"}, clock(r.started_at)),
    el("td", {class: "num", title: "rig (simulated) time"}, r.summary ? duration(r.summary.duration_s)
      : r.status === "running" ? `${((r.progress || 0) * 100).toFixed(0)} % of ${duration(r.estimated_duration_s)}` : "–"),
    el("td", {class: r.samples_lost > 0 ? "num warn" : "num",
      title: r.samples_lost > 0 ? `${r.samples_lost} samples were not stored` : ""},
    r.summary ? r.summary.samples : "–", r.samples_lost > 0 ? ` (${r.samples_lost} lost)` : ""),
    el("td", {class: "who", dataset: {col: "queued_by"}}, r.queued_by ?? ""),
    el("td", {class: "who", dataset: {col: "stopped_by"}}, r.stopped_by ?? ""),
    el("td", {class: "reason", title: r.reason || ""}, r.reason || "")));
    $("#runs-table").replaceChildren(head, ...(rows.length ? rows : [el("tr", {}, el("td", {colspan: 11, class: "muted"}, "no runs"))]));
  }
}

export class RunPage {
  constructor() {
    this.group = null;
    this.stribeck = null;
    this.runId = null;
    window.tribo.run = {id: null, tracePoints: 0, every: null, stribeckPoints: 0, fitPoints: 0, loaded: false};
  }

  async enter(id) {
    id = Number(id);
    this.runId = id;
    const info = window.tribo.run;
    Object.assign(info, {id, tracePoints: 0, every: null, stribeckPoints: 0, fitPoints: 0, loaded: false});
    $("#view-run").dataset.loaded = "false";
    $("#run-warning").hidden = true;
    $("#run-title").textContent = `run ${id}`;
    let run;
    let results;
    try {
      [run, results] = await Promise.all([get(`/api/runs/${id}`), get(`/api/runs/${id}/results`)]);
    } catch (err) {
      $("#run-title").textContent = `run ${id}: ${err.message}`;
      return;
    }
    if (this.runId !== id) return;
    this.renderHead(run, results);
    this.renderFigures(results);
    this.renderStribeck(results);
    await this.renderTraces(run, results);
    if (this.runId !== id) return;
    info.loaded = true;
    $("#view-run").dataset.loaded = "true";
    if (["running", "queued"].includes(run.status)) {
      setTimeout(() => { if (this.runId === id && !$("#view-run").hidden) this.enter(id); }, 3000);
    }
  }

  leave() { this.runId = null; }

  renderHead(run, results) {
    const s = run.summary;
    $("#run-title").replaceChildren(`run ${run.id} · ${run.recipe_name} `,
      el("span", {class: `badge ${run.status}`, id: "run-status", dataset: {status: run.status}}, run.status));
    const items = [
      ["started", clock(run.started_at)], ["ended", clock(run.ended_at)],
      ["duration", s ? duration(s.duration_s) : "–"], ["samples", s ? String(s.samples) : "–"],
      // null until the run ended; 0: every sample stored
      ["samples lost", run.samples_lost === null || run.samples_lost === undefined ? "–" : String(run.samples_lost)],
      ["estimated", duration(run.estimated_duration_s)], ["seed", String(run.seed)],
      ["tuning", run.recipe_snapshot.controller?.tuning?.replace("_", " ") || "–"],
    ];
    if (run.queued_by) items.push(["queued by", run.queued_by]);
    if (run.stopped_by) items.push(["stopped by", run.stopped_by]);
    if (run.reason) items.push(["reason", run.reason]);
    $("#run-info").replaceChildren(...items.flatMap(([k, v]) => [el("dt", {}, k), el("dd", {dataset: {key: k}}, v)]));
    const warning = $("#run-warning");
    warning.hidden = !(run.samples_lost > 0);
    warning.textContent = run.samples_lost > 0
      ? `⚠ ${run.samples_lost} samples were not stored: the recorded trace has gaps (the recorder fell behind)` : "";
    const trace = $("#dl-trace");
    trace.href = `/api/runs/${run.id}/trace.csv`;
    trace.setAttribute("download", `run-${run.id}-trace.csv`);
    trace.textContent = `trace.csv${s ? ` (${s.samples} samples)` : ""}`;
    const st = $("#dl-stribeck");
    const has = !!(results.stribeck_points && results.stribeck_points.sliding_speed_m_s.length);
    st.hidden = !has;
    st.href = has ? `/api/runs/${run.id}/stribeck.csv` : "";
    st.setAttribute("download", `run-${run.id}-stribeck.csv`);
  }

  renderFigures(results) {
    const table = $("#run-figures");
    const steps = results.figures || [];
    if (!steps.length) {
      table.replaceChildren(el("tr", {}, el("td", {class: "muted"}, "no figures (the run has not ended)")));
      return;
    }
    const rows = [];
    for (const s of steps) {
      rows.push(el("tr", {class: "step-row", dataset: {step: s.index}},
        el("th", {colspan: 3}, `${s.index + 1}. ${s.type}`,
          el("span", {class: "muted"}, `  ${fmt(s.start_s, 4)} – ${fmt(s.end_s, 4)} s`))));
      if (s.error) rows.push(el("tr", {}, el("td", {colspan: 3, class: "error"}, s.error)));
      for (const [k, v] of Object.entries(s.figures || {})) {
        const [name, unit] = splitUnit(k);
        rows.push(el("tr", {dataset: {figure: `${s.index}.${k}`}}, el("td", {}, name),
          el("td", {class: "v"}, fmt(v, 4)), el("td", {class: "u"}, unit)));
      }
    }
    table.replaceChildren(...rows);
  }

  renderStribeck(results) {
    const host = $("#stribeck-plot");
    this.stribeck?.destroy();
    this.stribeck = null;
    host.replaceChildren();
    const pts = results.stribeck_points;
    const fit = results.stribeck_fit;
    const fitTable = $("#stribeck-fit");
    fitTable.replaceChildren();
    if (!pts || !pts.sliding_speed_m_s.length) {
      host.dataset.points = "0";
      host.append(el("div", {class: "muted empty"}, "this run recorded no Stribeck curve"));
      $("#stribeck-note").textContent = "";
      return;
    }
    const order = pts.sliding_speed_m_s.map((v, i) => i).sort((a, b) => pts.sliding_speed_m_s[a] - pts.sliding_speed_m_s[b]);
    const vs = order.map((i) => pts.sliding_speed_m_s[i]);
    const mus = order.map((i) => pts.friction_coefficient[i]);
    const tables = [[vs, mus]];
    let fitN = 0;
    if (fit) {
      const vmax = Math.max(...vs.map(Math.abs)) * 1.05;
      const fv = Array.from({length: FIT_POINTS}, (_, i) => (vmax * i) / (FIT_POINTS - 1));
      tables.push([fv, fv.map((v) => stribeckMu(fit, v))]);
      fitN = FIT_POINTS;
      const rows = [["mu_static", "μ_s static", ""], ["mu_coulomb", "μ_c Coulomb", ""],
        ["stribeck_speed_m_s", "v_s Stribeck speed", "m/s"], ["exponent", "δ exponent", ""],
        ["mu_viscous_s_per_m", "μ_v viscous", "s/m"], ["rms_residual", "rms residual", ""]];
      fitTable.replaceChildren(...rows.filter(([k]) => k in fit).map(([k, label, unit]) =>
        el("tr", {}, el("th", {}, label), el("td", {class: "v", dataset: {fit: k}}, fmt(fit[k], 4)), el("td", {class: "u"}, unit))));
    }
    const data = uPlot.join(tables);
    const w = Math.max(240, host.clientWidth);
    const h = Math.max(160, host.clientHeight);
    this.stribeck = new uPlot({
      width: w, height: h,
      legend: {show: true, live: false},
      cursor: {drag: {x: true, y: false}},
      scales: {x: {time: false}},
      axes: [
        {...AXIS, label: "sliding speed v (m/s)", labelSize: 14, size: 24, values: tickValues("")},
        {...AXIS, label: "μ (–)", labelSize: 14, labelGap: 0, size: 46, values: tickValues("")},
      ],
      series: [
        {label: "v"},
        {label: `measured (${vs.length})`, stroke: "#4fc3f7", fill: "#4fc3f7", paths: () => null,
          points: {show: true, size: 4, stroke: "#4fc3f7", fill: "#4fc3f7"}},
        ...(fit ? [{label: "fitted model", stroke: "#ffb74d", width: 1.5, spanGaps: true, points: {show: false}}] : []),
      ],
    }, data, host);
    host.dataset.points = String(vs.length);
    host.dataset.fitPoints = String(fitN);
    Object.assign(window.tribo.run, {stribeckPoints: vs.length, fitPoints: fitN});
    $("#stribeck-note").textContent = `${vs.length} points${fit ? " + fit" : ""}`;
    if (!this._ro) {
      this._ro = new ResizeObserver(() => {
        if (this.stribeck && host.clientWidth > 0) this.stribeck.setSize({width: host.clientWidth, height: host.clientHeight - 26});
      });
      this._ro.observe(host);
    }
    this.stribeck.setSize({width: w, height: Math.max(140, host.clientHeight - 26)});
  }

  async renderTraces(run, results) {
    // a running run: from the estimate (null for a recipe the rig refuses)
    const samples = run.summary?.samples
      ?? Math.ceil((run.estimated_duration_s || 0) / run.rig_snapshot.sampling.period_s);
    const every = Math.max(1, Math.ceil(samples / TRACE_POINTS));
    let text;
    try {
      // through the API's wrapper: a 401 brings the login page like any other call's
      text = await getText(`/api/runs/${run.id}/trace.csv?every=${every}`,
        "text/csv, application/json");
    } catch (err) {
      $("#run-trace-note").textContent = `trace: ${err.message}`;
      return;
    }
    if (this.runId !== run.id) return;
    const csv = parseCsv(text);
    if (!this.group) this.group = new PanelGroup($("#run-panels"), {syncKey: "run"});
    this.group.markers = (results.figures || []).map((s) => ({t: s.start_s, label: s.type}));
    const x = csv.cols.t_s || [];
    this.group.zoomed = null;
    this.group.setData(x, csv.cols, x.length ? [x[0], x[x.length - 1]] : [0, 1]);
    this.group.resize();
    this.group.showLatest({});
    Object.assign(window.tribo.run, {tracePoints: csv.rows, every});
    $("#run-trace-note").textContent = `${csv.rows} points (1 in ${every} of ${samples} samples) · drag to zoom, double-click resets`;
  }
}

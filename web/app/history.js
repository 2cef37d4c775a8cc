// Run history (#/runs: searched and filtered, runs selected for a comparison) and one
// run's results (#/runs/{id}): its test metadata, recorded traces (downsampled by the
// server to about 5000 points), per-step figures, the Stribeck curve and its fit. A
// comparison of runs (#/runs/compare/{id},{id},...) is compare.js, entered from here.
// Step numbers people read are 1-based: the API's zero-based `index` + 1.

import { ApiError, get, getText } from "./api.js";
import { CompareView, FIT_POINTS, MAX_COMPARE, stribeckMu } from "./compare.js";
import { stepPlots } from "./step_plots.js";
import { AXIS, PanelGroup, tickValues, uPlot } from "./plots.js";
import { SAFE_STOP, recipeSchema, stepTypeLabel } from "./schema.js";
import { $, dateTime, duration, el, fmt, message, on, short, splitUnit } from "./util.js";

export { stribeckMu };

const TRACE_POINTS = 5000;
const REASON_CHARS = 80;  // a reason longer than this is shortened, the whole on demand
const SEARCH_DELAY_MS = 300;  // typing pauses this long before the history is searched
const SEARCH_FIELDS = [["q", "#runs-q"], ["material", "#runs-material"], ["tag", "#runs-tag"],
  ["lubricant", "#runs-lubricant"]];

/** A long text shortened to its first `chars` characters, the whole in a <details> the
 * reader opens (a click there does not open the row's run). */
export function shortened(text, chars = REASON_CHARS) {
  if (!text) return "";
  if (text.length <= chars) return el("span", {class: "reason-text"}, text);
  const cut = text.slice(0, chars).replace(/\s+\S*$/, "");
  return el("details", {class: "reason-more", onclick: (e) => e.stopPropagation()},
    el("summary", {title: "show the whole reason"}, `${cut || text.slice(0, chars)}…`),
    el("div", {class: "reason-full"}, text));
}

/** The materials of a test section as one line: "AISI 52100 on grey cast iron". */
export function pairText(test) {
  const pin = test?.specimen?.material;
  const disk = test?.counterface?.material;
  if (pin && disk) return `${pin} on ${disk}`;
  return pin || (disk ? `– on ${disk}` : "");
}

/** A run's test section as [label, text] pairs, only what was given. */
export function testItems(test) {
  if (!test) return [];
  const part = (p) => [p?.material, p?.id && `id ${p.id}`].filter(Boolean).join(", ");
  const items = [];
  if (part(test.specimen)) items.push(["specimen", part(test.specimen)]);
  if (part(test.counterface)) items.push(["counterface", part(test.counterface)]);
  if (test.lubricant) items.push(["lubricant", test.lubricant]);
  const amb = test.ambient || {};
  const ambient = [amb.temperature_c != null && `${fmt(amb.temperature_c, 3)} °C`,
    amb.humidity_pct != null && `${fmt(amb.humidity_pct, 3)} % RH`].filter(Boolean).join(", ");
  if (ambient) items.push(["ambient", ambient]);
  if (test.operator) items.push(["operator", test.operator]);
  if (test.tags?.length) items.push(["tags", test.tags.join(", ")]);
  if (test.notes) items.push(["notes", test.notes]);
  return items;
}

/** Whether a run ever ran: started, with rows (a run refused, cancelled or cleared before
 * its start has neither). */
export function ranAtAll(run) {
  return !!run.started_at && (run.summary ? run.summary.samples > 0 : true);
}

/** "did not start: REASON" for a run that never ran, by its status. */
function notStarted(run) {
  if (run.status === "queued") return "queued: nothing recorded yet";
  const why = run.reason ? `: ${run.reason}` : "";
  return `this run did not start (${run.status}${why}): nothing was recorded`;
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
    this.info = window.tribo.runs = {refreshes: 0, status: "", limit: null, offset: 0, total: null, ids: [],
      search: {}, selected: []};
    this.selected = new Map();  // run id -> its row's run, kept across pages and refreshes
    $("#runs-filter").addEventListener("change", () => { this.offset = 0; this.refresh(); });
    for (const [, sel] of SEARCH_FIELDS) {
      $(sel).addEventListener("input", () => {
        clearTimeout(this.searchTimer);
        this.searchTimer = setTimeout(() => { this.offset = 0; this.refresh(); }, SEARCH_DELAY_MS);
      });
    }
    $("#runs-compare").addEventListener("click", () => {
      if (this.selected.size >= 2) location.hash = `#/runs/compare/${[...this.selected.keys()].join(",")}`;
    });
    $("#runs-clear").addEventListener("click", () => { this.selected.clear(); this.refresh(); });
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

  /** The search fields' values that are set: {q, material, tag, lubricant}. */
  search() {
    const out = {};
    for (const [key, sel] of SEARCH_FIELDS) {
      const v = $(sel).value.trim();
      if (v) out[key] = v;
    }
    return out;
  }

  toggle(run, on) {
    if (on && this.selected.size < MAX_COMPARE) this.selected.set(run.id, run);
    else this.selected.delete(run.id);
    this.showSelection();
  }

  showSelection() {
    const n = this.selected.size;
    const ids = [...this.selected.keys()];
    $("#runs-selected").textContent = n === 0 ? `select 2 to ${MAX_COMPARE} runs to compare them`
      : `${n} selected (${ids.map((id) => `#${id}`).join(", ")})${n >= MAX_COMPARE ? ": the most one comparison takes" : ""}`;
    $("#runs-compare").disabled = n < 2;
    $("#runs-compare").textContent = n >= 2 ? `Compare ${n} runs` : "Compare";
    $("#runs-clear").disabled = n === 0;
    this.info.selected = ids;
    for (const box of document.querySelectorAll("#runs-table input.run-select")) {
      const id = Number(box.dataset.runId);
      box.checked = this.selected.has(id);
      box.disabled = !box.checked && n >= MAX_COMPARE;
    }
  }

  async refresh() {
    const status = $("#runs-filter").value;
    const limit = Number($("#runs-limit").value);
    const search = this.search();
    const seq = (this.seq = (this.seq || 0) + 1);
    let page;
    try {
      const query = new URLSearchParams({limit, offset: this.offset, ...search});
      if (status) query.set("status", status);
      page = await get(`/api/runs?${query}`);
    } catch (err) {
      if (seq !== this.seq) return;
      // a search the server refuses (422 naming the field): said next to the fields
      if (err instanceof ApiError && err.status === 422) {
        $("#runs-search-error").textContent = err.errors.map((e) => `${e.loc.at(-1)}: ${e.msg}`).join("; ") || err.message;
        return;
      }
      message(`runs: ${err.message}`, "error");
      return;
    }
    if (seq !== this.seq) return;  // a newer refresh (another filter or page) is on its way
    $("#runs-search-error").textContent = "";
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
      offset: page.offset, total: page.total, ids: runs.map((r) => r.id), search});
    const head = el("tr", {}, el("th", {title: `select up to ${MAX_COMPARE} runs to compare`}, "cmp"),
      ...["#", "status", "recipe", "materials", "tags", "seed", "queued", "started", "duration",
        "samples", "queued by", "stopped by", "reason"].map((h) => el("th", {}, h)));
    const rows = runs.map((r) => el("tr", {dataset: {runId: r.id, status: r.status},
      onclick: () => { location.hash = `#/runs/${r.id}`; }},
    el("td", {class: "select", onclick: (e) => e.stopPropagation()},
      el("input", {type: "checkbox", class: "run-select", dataset: {runId: r.id},
        title: `compare run ${r.id}`, "aria-label": `select run ${r.id} for a comparison`,
        onchange: (e) => this.toggle(r, e.target.checked)})),
    el("td", {class: "num"}, el("a", {href: `#/runs/${r.id}`}, r.id)),
    el("td", {}, el("span", {class: `badge ${r.status}`}, r.status)),
    el("td", {}, r.recipe_name),
    el("td", {class: "materials", dataset: {col: "materials"}, title: testItems(r.test).map((i) => i.join(": ")).join("\n")},
      pairText(r.test), r.test?.lubricant ? el("span", {class: "muted"}, ` · ${r.test.lubricant}`) : ""),
    el("td", {class: "tags", dataset: {col: "tags"}}, (r.test?.tags || []).map((t) => el("span", {class: "tag"}, t))),
    el("td", {class: "num"}, r.seed),
    el("td", {class: "num"}, dateTime(r.created_at)),
    el("td", {class: "num"}, dateTime(r.started_at)),
    el("td", {class: "num", title: "rig (simulated) time"}, r.summary ? duration(r.summary.duration_s)
      : r.status === "running" ? `${((r.progress || 0) * 100).toFixed(0)} % of ${duration(r.estimated_duration_s)}` : "–"),
    el("td", {class: r.samples_lost > 0 ? "num warn" : "num",
      title: r.samples_lost > 0 ? `${r.samples_lost} samples were not stored` : ""},
    r.summary ? r.summary.samples : "–", r.samples_lost > 0 ? ` (${r.samples_lost} lost)` : ""),
    el("td", {class: "who", dataset: {col: "queued_by"}}, r.queued_by ?? ""),
    el("td", {class: "who", dataset: {col: "stopped_by"}}, r.stopped_by ?? ""),
    el("td", {class: "reason", title: r.reason || ""}, shortened(r.reason))));
    const none = Object.keys(search).length || status ? "no runs match" : "no runs";
    $("#runs-table").replaceChildren(head, ...(rows.length ? rows : [el("tr", {}, el("td", {colspan: 14, class: "muted"}, none))]));
    this.showSelection();
  }
}

/** The run's loop timing (its summary's `loop_timing`) as the run page's items; none for a
 * run that did not keep it (before it was kept). */
export function loopTimingItems(t) {
  if (!t) return [];
  const ms = (v) => (v === null || v === undefined ? "–" : `${short(v)} ms`);
  return [["loop", t.paced ? `paced, ${short(t.period_ms)} ms periods` : "fast (unpaced)"],
    ["missed deadlines", String(t.missed_deadlines)], ["skipped periods", String(t.skipped_periods)],
    ["period p99", ms(t.p99_period_ms)], ["worst period", ms(t.worst_period_ms)]];
}

export class RunPage {
  constructor() {
    this.group = null;
    this.stribeck = null;
    this.runId = null;
    this.compare = null;
    window.tribo.run = {id: null, tracePoints: 0, every: null, stribeckPoints: 0, fitPoints: 0, loaded: false,
      ran: null};
  }

  /** #/runs/{id}, or #/runs/compare/{ids}: the comparison (its own section). */
  async enter(id) {
    if (id === "compare") {
      this.runId = null;
      this.compare = this.compare || new CompareView();
      $("#view-run").hidden = true;
      $("#view-compare").hidden = false;
      document.body.dataset.view = "compare";
      const ids = location.hash.replace(/^#\/?/, "").split("/")[2] || "";
      return this.compare.enter(ids);
    }
    this.compare?.leave();
    $("#view-compare").hidden = true;
    id = Number(id);
    this.runId = id;
    const info = window.tribo.run;
    Object.assign(info, {id, tracePoints: 0, every: null, stribeckPoints: 0, fitPoints: 0, loaded: false,
      ran: null});
    $("#view-run").dataset.loaded = "false";
    $("#run-warning").hidden = true;
    $("#run-title").textContent = `run ${id}`;
    let run;
    let results;
    try {
      // the schema brings the step types' labels (the safe stop's among them)
      [run, results] = await Promise.all([get(`/api/runs/${id}`), get(`/api/runs/${id}/results`),
        recipeSchema()]);
    } catch (err) {
      $("#run-title").textContent = `run ${id}: ${err.message}`;
      return;
    }
    if (this.runId !== id) return;
    this.renderHead(run, results);
    this.renderFigures(results, run);
    this.renderStribeck(results);
    stepPlots($("#run-step-plots"), results.figures || []);
    await this.renderTraces(run, results);
    if (this.runId !== id) return;
    info.loaded = true;
    $("#view-run").dataset.loaded = "true";
    if (["running", "queued"].includes(run.status)) {
      setTimeout(() => { if (this.runId === id && !$("#view-run").hidden) this.enter(id); }, 3000);
    }
  }

  leave() {
    this.runId = null;
    this.compare?.leave();
  }

  renderHead(run, results) {
    const s = run.summary;
    $("#run-title").replaceChildren(`run ${run.id} · ${run.recipe_name} `,
      el("span", {class: `badge ${run.status}`, id: "run-status", dataset: {status: run.status}}, run.status));
    const ran = ranAtAll(run);
    const items = [
      ["queued", dateTime(run.created_at)], ["started", dateTime(run.started_at)], ["ended", dateTime(run.ended_at)],
      ["duration", s ? duration(s.duration_s) : "–"], ["samples", s ? String(s.samples) : "–"],
      // null until the run ended; 0: every sample stored
      ["samples lost", run.samples_lost === null || run.samples_lost === undefined ? "–" : String(run.samples_lost)],
      ["estimated", duration(run.estimated_duration_s)], ["seed", String(run.seed)],
      ["tuning", run.recipe_snapshot.controller?.tuning?.replace("_", " ") || "–"],
    ];
    items.push(...loopTimingItems(s?.loop_timing));
    if (run.queued_by) items.push(["queued by", run.queued_by]);
    if (run.stopped_by) items.push(["stopped by", run.stopped_by]);
    if (run.reason) items.push(["reason", shortened(run.reason, 160)]);
    $("#run-info").replaceChildren(...items.flatMap(([k, v]) => [el("dt", {}, k), el("dd", {dataset: {key: k}}, v)]));
    const test = testItems(run.test);
    $("#run-test").hidden = !test.length;
    $("#run-test").replaceChildren(...test.flatMap(([k, v]) => [el("dt", {}, k),
      el("dd", {dataset: {key: k}}, k === "tags" ? run.test.tags.map((t) => el("span", {class: "tag"}, t)) : v)]));
    const warning = $("#run-warning");
    warning.hidden = !(run.samples_lost > 0);
    warning.textContent = run.samples_lost > 0
      ? `⚠ ${run.samples_lost} samples were not stored: the recorded trace has gaps (the recorder fell behind)` : "";
    // a paced run whose loop missed deadlines or skipped periods: the machine starved it
    const lt = s?.loop_timing;
    const starved = !!lt?.paced && (lt.missed_deadlines > 0 || lt.skipped_periods > 0);
    const timing = $("#run-timing-warning");
    timing.hidden = !starved;
    timing.textContent = starved
      ? `⚠ the control loop missed ${lt.missed_deadlines} deadlines and skipped ${lt.skipped_periods} periods `
        + `during this run (worst period ${short(lt.worst_period_ms)} ms): the machine starved it, the rig's timing was not kept`
      : "";
    const trace = $("#dl-trace");
    trace.hidden = !ran;  // no CSV of a header alone
    trace.href = ran ? `/api/runs/${run.id}/trace.csv` : "";
    trace.setAttribute("download", `run-${run.id}-trace.csv`);
    trace.textContent = `trace.csv${s ? ` (${s.samples} samples)` : ""}`;
    this.renderReportLinks(run, ran);
    const st = $("#dl-stribeck");
    const has = !!(results.stribeck_points && results.stribeck_points.sliding_speed_m_s.length);
    st.hidden = !has;
    st.href = has ? `/api/runs/${run.id}/stribeck.csv` : "";
    st.setAttribute("download", `run-${run.id}-stribeck.csv`);
  }

  /** The run's report (a page of its own), its PDF and the bundle of its files. */
  renderReportLinks(run, ran) {
    const host = $("#view-run .downloads");
    let links = $("#run-report-links");
    if (!links) {
      links = el("span", {id: "run-report-links", class: "report-links"});
      host.append(links);
    }
    const terminal = !["queued", "running"].includes(run.status);
    links.hidden = !terminal;
    links.replaceChildren(
      el("a", {class: "button", id: "dl-report", href: `/api/runs/${run.id}/report.html`, target: "_blank",
        rel: "noopener", title: "the run's test report (ASTM G99's items), as a page"}, "report"),
      el("a", {class: "button", id: "dl-report-pdf", href: `/api/runs/${run.id}/report.pdf`,
        download: `run-${run.id}-report.pdf`}, "report.pdf"),
      el("a", {class: "button", id: "dl-bundle", href: `/api/runs/${run.id}/bundle.zip`,
        download: `run-${run.id}.zip`, title: "trace.csv, metadata.json, results.json, stribeck.csv and the report"},
      ran ? "bundle.zip" : "bundle.zip (no trace)"));
  }

  renderFigures(results, run) {
    const table = $("#run-figures");
    const steps = results.figures || [];
    if (!steps.length) {
      const why = ranAtAll(run) ? "no figures (the run has not ended)" : "no figures: the run did not start";
      table.replaceChildren(el("tr", {}, el("td", {class: "muted"}, why)));
      return;
    }
    const rows = [];
    for (const s of steps) {
      rows.push(el("tr", {class: "step-row", dataset: {step: s.index}},
        el("th", {colspan: 3}, el("span", {class: "step-no"},
          s.type === SAFE_STOP ? stepTypeLabel(s.type) : `step ${s.index + 1}`),
        s.type === SAFE_STOP ? ` (after step ${s.index})` : ` ${stepTypeLabel(s.type)}`,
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
    // each branch at the same speeds (null where a bin had none, or a run kept none)
    const branches = [["accelerating_mu", "accelerating", "#ef5350"], ["decelerating_mu", "decelerating", "#66bb6a"]]
      .filter(([key]) => Array.isArray(pts[key]) && pts[key].some((m) => m !== null));
    for (const [key] of branches) tables.push([vs, order.map((i) => pts[key][i])]);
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
        {label: branches.length ? `mean of the branches (${vs.length})` : `measured (${vs.length})`,
          stroke: "#4fc3f7", fill: "#4fc3f7", paths: () => null,
          points: {show: true, size: 4, stroke: "#4fc3f7", fill: "#4fc3f7"}},
        ...branches.map(([, label, colour]) => ({label, stroke: colour, fill: colour, paths: () => null,
          points: {show: true, size: 3, stroke: colour, fill: colour}})),
        ...(fit ? [{label: "fitted model", stroke: "#ffb74d", width: 1.5, spanGaps: true, points: {show: false}}] : []),
      ],
    }, data, host);
    host.dataset.points = String(vs.length);
    host.dataset.branches = branches.map(([key]) => key).join(" ");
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
    window.tribo.run.ran = ranAtAll(run);
    if (!ranAtAll(run)) {  // nothing recorded: said so, no empty charts or "0 points"
      this.group?.destroy();
      this.group = null;
      $("#run-panels").replaceChildren(el("div", {class: "muted empty run-empty"}, notStarted(run)));
      $("#run-trace-note").textContent = "";
      return;
    }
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
    // step markers numbered as people read them (step 1 is the first)
    this.group.markers = (results.figures || []).map((s) => ({t: s.start_s,
      label: s.type === SAFE_STOP ? stepTypeLabel(s.type) : `${s.index + 1} ${stepTypeLabel(s.type)}`}));
    const x = csv.cols.t_s || [];
    this.group.zoomed = null;
    this.group.setData(x, csv.cols, x.length ? [x[0], x[x.length - 1]] : [0, 1]);
    this.group.resize();
    this.group.showLatest({});
    Object.assign(window.tribo.run, {tracePoints: csv.rows, every});
    $("#run-trace-note").textContent = `${csv.rows} points (1 in ${every} of ${samples} samples) · drag to zoom, double-click resets`;
  }
}

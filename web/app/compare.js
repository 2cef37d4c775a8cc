// Runs side by side (#/runs/compare/{id},{id},...: entered from the run history): their
// Stribeck curves overlaid (measured points and fitted lines), the friction coefficient
// against sliding distance, the three thermocouples against time, and a table of their
// test metadata and figures. One colour per run throughout. The series come decimated
// from the server (GET /api/compare: at most 1000 points a series and run), so ten
// one-hour runs draw as fast as ten short ones.
// window.tribo.compare: what the view shows and how long it took, for tests and benchmarks.

import { get } from "./api.js";
import { recipeSchema, stepTypesWith } from "./schema.js";
import { $, dateTime, duration, el, fmt } from "./util.js";
import { xyPlot } from "./xyplot.js";

export const MAX_COMPARE = 10;  // the server's bound (GET /api/compare)
export const FIT_POINTS = 200;  // points of a drawn Stribeck fit: a smooth line at any width
/** One colour per run, told apart on the dashboard's dark background (up to MAX_COMPARE). */
export const COLORS = ["#4fc3f7", "#ffb74d", "#81c784", "#f06292", "#ba68c8", "#fff176",
  "#4db6ac", "#e57373", "#90a4ae", "#a1887f"];

const TEMPERATURES = [
  ["specimen_temp_c", "#cmp-temp-specimen", "specimen temperature"],
  ["disk_temp_c", "#cmp-temp-disk", "disk temperature"],
  ["load_cell_temp_c", "#cmp-temp-load-cell", "load-cell temperature"],
];
const WEAR = [["wear_depth_um", "depth", "µm"], ["wear_volume_mm3", "volume", "mm³"],
  ["specific_wear_rate_mm3_per_n_m", "k", "mm³/(N·m)"]];
const FIT = [["mu_static", "μ_s"], ["mu_coulomb", "μ_c"], ["stribeck_speed_m_s", "v_s", "m/s"],
  ["exponent", "δ"], ["mu_viscous_s_per_m", "μ_v", "s/m"]];

/** mu(v) = mu_c + (mu_s - mu_c) exp(-(|v|/v_s)^delta) + mu_v |v| */
export function stribeckMu(fit, v) {
  const a = Math.abs(v);
  return fit.mu_coulomb + (fit.mu_static - fit.mu_coulomb)
    * Math.exp(-((a / fit.stribeck_speed_m_s) ** fit.exponent)) + fit.mu_viscous_s_per_m * a;
}

/** "run 3 · stribeck-200N · AISI 52100": what names a run in a legend. */
export function runLabel(run) {
  const material = run.test?.specimen?.material;
  return [`run ${run.id}`, run.recipe_name || null, material || null].filter(Boolean).join(" · ");
}

/** The distinct values of `key` over the recipe's steps of the given types, in order. */
function stepValues(run, types, key) {
  const steps = Array.isArray(run.recipe?.steps) ? run.recipe.steps : [];
  return [...new Set(steps.filter((s) => types.has(s?.type) && typeof s[key] === "number").map((s) => s[key]))];
}

const part = (p) => [p?.material, p?.id && `id ${p.id}`].filter(Boolean).join(", ") || "–";
const lines = (items) => (items.length ? items.map((t) => el("div", {}, t)) : "–");
const withUnit = (v, unit, digits = 4) => (v === null || v === undefined ? "–" : `${fmt(v, digits)} ${unit}`);

/** The table's rows: [field, label, cell(run)]. */
const ROWS = [
  ["recipe", "recipe", (r) => r.recipe_name || "–"],
  ["status", "status", (r) => el("span", {class: `badge ${r.status}`}, r.status)],
  ["started", "started", (r) => dateTime(r.started_at)],
  ["duration", "duration", (r) => duration(r.duration_s)],
  ["specimen", "specimen (pin)", (r) => part(r.test?.specimen)],
  ["counterface", "counterface (disk)", (r) => part(r.test?.counterface)],
  ["lubricant", "lubricant", (r) => r.test?.lubricant || "–"],
  ["ambient", "ambient", (r) => {
    const a = r.test?.ambient || {};
    const t = [a.temperature_c != null && `${fmt(a.temperature_c, 3)} °C`,
      a.humidity_pct != null && `${fmt(a.humidity_pct, 3)} % RH`].filter(Boolean);
    return t.join(", ") || "–";
  }],
  ["operator", "operator", (r) => r.test?.operator || "–"],
  ["tags", "tags", (r) => (r.test?.tags?.length ? r.test.tags.map((t) => el("span", {class: "tag"}, t)) : "–")],
  // the steps' traits as the server defines them (the recipe schema, loaded with the runs)
  ["load", "normal load", (r) => stepValues(r, stepTypesWith("sets_force"), "force_n").map((v) => `${fmt(v)} N`).join(", ") || "–"],
  ["speed", "disk speed", (r) => stepValues(r, stepTypesWith("holds_disk_speed"), "rpm").map((v) => `${fmt(v)} rpm`).join(", ") || "–"],
  ["distance", "sliding distance", (r) => withUnit(r.series.sliding_distance_m, "m")],
  ["mu", "μ mean ± std (per step)", (r) => lines(r.steps.filter((s) => s.figures?.mu_mean != null).map((s) =>
    `step ${s.index + 1} ${s.type}: ${fmt(s.figures.mu_mean, 3)} ± ${fmt(s.figures.mu_std, 2)}`))],
  ["wear", "wear (per wear_test step)", (r) => lines(r.steps.filter((s) => s.type === "wear_test").map((s) =>
    `step ${s.index + 1}: ${WEAR.map(([k, name, unit]) => `${name} ${withUnit(s.figures?.[k], unit, 3)}`).join(", ")}`))],
  ["stribeck", "Stribeck fit", (r) => (r.stribeck_fit
    ? lines(FIT.map(([k, name, unit]) => `${name} ${fmt(r.stribeck_fit[k], 4)}${unit ? ` ${unit}` : ""}`)) : "–")],
  ["temperatures", "highest temperatures", (r) => lines(TEMPERATURES.map(([k, , name]) =>
    `${name.replace(" temperature", "")}: ${withUnit(r.series.max_temp_c?.[k], "°C")}`))],
  ["notes", "notes", (r) => r.test?.notes || "–"],
];

export class CompareView {
  constructor() {
    this.seq = 0;
    this.info = window.tribo.compare = {ids: [], loaded: false, error: null, fetchMs: null, drawMs: null,
      stribeck: {measured: [], fits: []}, mu: [], temperatures: {}};
  }

  /** `idsText`: "3,5,8" from the route. */
  async enter(idsText) {
    const seq = ++this.seq;
    const ids = String(idsText || "").split(",").filter(Boolean);
    Object.assign(this.info, {ids: ids.map(Number), loaded: false, error: null, fetchMs: null, drawMs: null});
    const view = $("#view-compare");
    view.dataset.loaded = "false";
    $("#cmp-title").textContent = `comparing runs ${ids.join(", ")}`;
    $("#cmp-note").textContent = "loading…";
    const t0 = performance.now();
    let body;
    try {
      [body] = await Promise.all([get(`/api/compare?ids=${encodeURIComponent(ids.join(","))}`),
        recipeSchema()]);
    } catch (err) {
      if (seq !== this.seq) return;
      $("#cmp-note").textContent = `not compared: ${err.message}`;
      $("#cmp-note").className = "error";
      Object.assign(this.info, {error: err.message, loaded: true});
      view.dataset.loaded = "error";
      return;
    }
    if (seq !== this.seq) return;
    const t1 = performance.now();
    this.render(body.runs);
    // drawn once the browser has laid the charts out and painted them (two frames)
    await new Promise((resolve) => requestAnimationFrame(() => requestAnimationFrame(resolve)));
    if (seq !== this.seq) return;
    Object.assign(this.info, {fetchMs: t1 - t0, drawMs: performance.now() - t1, loaded: true});
    view.dataset.loaded = "true";
  }

  leave() { this.seq += 1; }

  render(runs) {
    $("#cmp-note").className = "muted";
    const colour = new Map(runs.map((r, i) => [r.id, COLORS[i % COLORS.length]]));
    const missing = [];
    this.drawStribeck(runs, colour, missing);
    this.drawMu(runs, colour, missing);
    this.drawTemperatures(runs, colour);
    this.drawTable(runs, colour);
    $("#cmp-note").textContent = [`${runs.length} runs`,
      `each series at most ${Math.max(0, ...runs.map((r) => (r.series.temperatures?.t_s.length ?? 0)))} points (server-side means)`,
      ...missing].join(" · ");
    this.info.runs = runs.map((r) => ({id: r.id, label: runLabel(r), colour: colour.get(r.id)}));
  }

  /** Marks each drawn series (xyPlot draws them in the order given) with its run. */
  static tag(host, drawn) {
    const groups = host.querySelectorAll("g.xy-series");
    drawn.forEach((d, i) => {
      if (!groups[i]) return;
      Object.assign(groups[i].dataset, {runId: d.runId, kind: d.kind, label: d.label, points: d.n});
    });
  }

  drawStribeck(runs, colour, missing) {
    const series = [];
    const drawn = [];
    const measured = [];
    const fits = [];
    for (const r of runs) {
      const pts = r.stribeck_points;
      const pairs = pts ? pts.sliding_speed_m_s.map((v, i) => [v, pts.friction_coefficient[i]])
        .filter(([v, mu]) => Number.isFinite(v) && Number.isFinite(mu)).sort((a, b) => a[0] - b[0]) : [];
      if (!pairs.length) {
        missing.push(`run ${r.id}: no Stribeck curve`);
        continue;
      }
      const label = runLabel(r);
      series.push({label, x: pairs.map((p) => p[0]), y: pairs.map((p) => p[1]), color: colour.get(r.id), points: true});
      drawn.push({runId: r.id, kind: "measured", label, n: pairs.length});
      measured.push({runId: r.id, label, points: pairs.length});
      if (r.stribeck_fit) {
        const vmax = Math.max(...pairs.map((p) => Math.abs(p[0]))) * 1.05;
        const fv = Array.from({length: FIT_POINTS}, (_, i) => (vmax * i) / (FIT_POINTS - 1));
        series.push({x: fv, y: fv.map((v) => stribeckMu(r.stribeck_fit, v)), color: colour.get(r.id)});
        drawn.push({runId: r.id, kind: "fit", label: `${label} (fit)`, n: FIT_POINTS});
        fits.push({runId: r.id, label, points: FIT_POINTS});
      }
    }
    const host = $("#cmp-stribeck");
    xyPlot(host, {title: "μ against sliding speed", x: {label: "sliding speed v", unit: "m/s"},
      y: {label: "μ", unit: "–"}, series, empty: "none of these runs recorded a Stribeck curve"});
    CompareView.tag(host, drawn);
    this.info.stribeck = {measured, fits};
  }

  drawMu(runs, colour, missing) {
    const series = [];
    const drawn = [];
    for (const r of runs) {
      const mu = r.series.mu_vs_distance;
      if (!mu) {
        missing.push(`run ${r.id}: ${r.series.rows ? "no sliding distance recorded (stored before it was)" : "no trace"}`);
        continue;
      }
      const label = runLabel(r);
      series.push({label, x: mu.sliding_distance_m, y: mu.friction_coefficient, color: colour.get(r.id)});
      drawn.push({runId: r.id, kind: "mu", label, n: mu.sliding_distance_m.length});
    }
    const host = $("#cmp-mu");
    xyPlot(host, {title: "μ against sliding distance", x: {label: "sliding distance s", unit: "m"},
      y: {label: "μ", unit: "–"}, series, empty: "no sliding distance recorded"});
    CompareView.tag(host, drawn);
    this.info.mu = drawn;
  }

  drawTemperatures(runs, colour) {
    this.info.temperatures = {};
    for (const [col, sel, title] of TEMPERATURES) {
      const series = [];
      const drawn = [];
      for (const r of runs) {
        const t = r.series.temperatures;
        const y = t?.[col];
        if (!y || !y.some((v) => v !== null)) continue;
        const label = runLabel(r);
        series.push({label, x: t.t_s, y, color: colour.get(r.id)});
        drawn.push({runId: r.id, kind: col, label, n: y.length});
      }
      const host = $(sel);
      xyPlot(host, {title, x: {label: "time t", unit: "s"}, y: {label: "T", unit: "°C"}, series,
        empty: "no thermocouple readings"});
      CompareView.tag(host, drawn);
      this.info.temperatures[col] = drawn;
    }
  }

  drawTable(runs, colour) {
    const head = el("tr", {}, el("th", {}, ""), ...runs.map((r) => el("th", {dataset: {runId: r.id}},
      el("i", {class: "swatch", style: `--c:${colour.get(r.id)}`}),
      el("a", {href: `#/runs/${r.id}`}, `run ${r.id}`))));
    const body = ROWS.map(([field, label, cell]) => el("tr", {dataset: {field}}, el("th", {}, label),
      ...runs.map((r) => el("td", {dataset: {runId: r.id, field}}, cell(r)))));
    $("#cmp-table").replaceChildren(head, ...body);
  }
}

// Commissioning: run the commissioning recipe, see what it measured (starting and stopping
// curves with their fits and the friction torque over speed, the initial speed delay, the
// loading curve), compare a rig-model version with the active model, see the tuning and the
// robustness (root loci) it gives, and activate it.

import { ApiError, get, post } from "./api.js";
import { gate } from "./auth.js";
import { identificationPlots } from "./identification_plots.js";
import { TUNING } from "./rig.js";
import { $, dateTime, el, fmt, message, on, splitUnit } from "./util.js";
import { xyPlot } from "./xyplot.js";

const ENDED = new Set(["completed", "failed", "aborted", "interrupted"]);
const COLORS = ["#4fc3f7", "#ffb74d", "#81c784", "#f06292"];

/** The leaves of a model.json body as [dotted name, value], in the file's order. */
function leaves(body, prefix = "") {
  const out = [];
  for (const [k, v] of Object.entries(body || {})) {
    if (v && typeof v === "object") out.push(...leaves(v, `${prefix}${k}.`));
    else out.push([`${prefix}${k}`, v]);
  }
  return out;
}

function differencePct(a, b) {
  if (typeof a !== "number" || typeof b !== "number" || a === 0) return null;
  return (100 * (b - a)) / Math.abs(a);
}

export class CommissioningView {
  constructor() {
    this.selected = null;  // the version shown beside the active model
    this.active = null;
    this.runId = null;     // the commissioning run this page started, while it runs
    this.rigKey = null;    // the rig configuration the page shows (its versions are that rig's)
    this.loads = 0;        // each load and each selection's rendering is numbered: a response
    this.shown = 0;        // that comes back after a newer one was asked for is dropped
    $("#commission-run").addEventListener("click", () => this.commission());
    $("#model-activate").addEventListener("click", () => this.activate());
    on("rig", (rig) => this.onRig(rig));
  }

  enter() {
    this.load();
  }

  onRig(rig) {
    if ($("#view-commissioning").hidden) return;
    const busy = rig.active_run_id !== null || rig.starting_run_id !== null || rig.estop?.latched;
    gate($("#commission-run"), Boolean(busy));
    gate($("#model-activate"), Boolean(busy || !this.selected || this.selected.active));
    const rigKey = JSON.stringify(rig.rig);
    if (rigKey !== this.rigKey || rig.model_version_id !== (this.active?.version_id ?? null)) {
      this.rigKey = rigKey;  // another rig (or its model): its own versions, its own model
      this.load();
    }
    if (this.runId !== null && rig.active_run_id !== this.runId && rig.starting_run_id !== this.runId) {
      this.watchRun();
    }
  }

  async load() {
    const n = ++this.loads;
    try {
      const [active, page] = await Promise.all([get("/api/rig/model"), get("/api/rig/models?limit=20")]);
      if (n !== this.loads) return;  // a newer load was asked for (a rig or model change)
      this.active = active;
      if (this.selected) this.selected = page.items.find((v) => v.id === this.selected.id) || null;
      if (!this.selected && page.items.length) this.selected = page.items[0];
      this.renderActive();
      this.renderVersions(page);
      await this.renderSelected();
    } catch (err) {
      $("#model-state").textContent = `rig model: ${err.message}`;
    }
  }

  renderActive() {
    const a = this.active;
    const state = $("#model-state");
    state.dataset.source = a.source;
    state.textContent = a.source === "nominal"
      ? "Not commissioned: the controllers are tuned from the design (nominal) values. Run the commissioning, then activate the version it produces."
      : `Active: rig-model version ${a.version_id}, identified by run ${a.run_id ?? "–"}, activated ${dateTime(a.activated_at)}.`;
  }

  renderVersions(page) {
    const rows = page.items.map((v) => el("tr", {
      class: v.id === this.selected?.id ? "selected" : "",
      dataset: {versionId: v.id}, onclick: () => { this.selected = v; this.renderVersions(page); this.selecting = this.renderSelected(); },
    }, el("td", {class: "num"}, v.id), el("td", {class: "num"}, dateTime(v.created_at)),
    el("td", {}, v.run_id ? el("a", {href: `#/runs/${v.run_id}`}, `run ${v.run_id}`) : "–"),
    el("td", {}, v.active ? "active" : "")));
    $("#model-versions").replaceChildren(el("tr", {}, el("th", {}, "version"), el("th", {}, "created"),
      el("th", {}, "from"), el("th", {}, "")), ...(rows.length ? rows
      : [el("tr", {}, el("td", {colspan: 4, class: "muted"}, "no versions yet: run the commissioning"))]));
    $("#versions-count").textContent = `${page.total} on this rig`;
  }

  async renderSelected() {
    const v = this.selected;
    const n = ++this.shown;
    const current = () => n === this.shown;  // no newer selection or load since
    gate($("#model-activate"), Boolean(!v || v.active));
    $("#selected-title").textContent = v ? `version ${v.id}` : "no version";
    let detail = null;
    if (v) {
      try { detail = await get(`/api/rig/models/${v.id}`); } catch (err) { message(err.message, "error"); }
    }
    if (!current()) return;
    this.renderCompare(detail);
    this.renderTuning(detail);
    this.renderPlots(v, current);
    this.renderRobustness(v, current);
  }

  renderCompare(detail) {
    const active = new Map(leaves(this.active.parameters));
    const other = new Map(detail ? leaves(detail.parameters) : []);
    const rows = [...active.keys()].filter((k) => k !== "source").map((k) => {
      const [what, unit] = splitUnit(k.split(".").pop());
      const d = differencePct(active.get(k), other.get(k));
      return el("tr", {dataset: {param: k}},
        el("th", {title: k}, `${k.split(".")[0]} ${what}`), el("td", {class: "u"}, unit),
        el("td", {class: "v"}, fmt(active.get(k))), el("td", {class: "v", dataset: {selected: k}}, fmt(other.get(k))),
        el("td", {class: `v ${d !== null && Math.abs(d) > 5 ? "warn" : ""}`}, d === null ? "–" : `${d > 0 ? "+" : ""}${d.toFixed(1)} %`));
    });
    $("#model-compare").replaceChildren(el("tr", {}, el("th", {}, "parameter"), el("th", {}, ""),
      el("th", {}, `active (${this.active.source})`), el("th", {}, $("#selected-title").textContent),
      el("th", {}, "difference")), ...rows);
  }

  renderTuning(detail) {
    const a = this.active.tuning || {};
    const b = detail?.tuning || {};
    const rows = TUNING.map(([k, sym, what, unit]) => el("tr", {},
      el("th", {}, el("b", {}, sym), " ", el("span", {class: "muted"}, what)), el("td", {class: "u"}, unit),
      el("td", {class: "v"}, fmt(a[k], 5)), el("td", {class: "v", dataset: {tuning: k}}, fmt(b[k], 5))));
    const refusal = detail?.refusal ? [el("tr", {}, el("td", {colspan: 4, class: "error"}, detail.refusal))] : [];
    $("#model-tuning").replaceChildren(el("tr", {}, el("th", {}, "tuning"), el("th", {}, ""),
      el("th", {}, "active"), el("th", {}, $("#selected-title").textContent)), ...rows, ...refusal);
  }

  async renderPlots(v, current = () => true) {
    const host = $("#identification-plots");
    if (!v?.run_id) {
      host.replaceChildren(el("div", {class: "muted"}, "the plots of a commissioning run appear here"));
      return;
    }
    try {
      const results = await get(`/api/runs/${v.run_id}/results`);
      if (current()) identificationPlots(host, results.figures || []);
    } catch (err) {
      if (current()) host.replaceChildren(el("div", {class: "error"}, `run ${v.run_id}: ${err.message}`));
    }
  }

  async renderRobustness(v, current = () => true) {
    let r;
    try {
      r = await get(`/api/rig/robustness${v ? `?version_id=${v.id}` : ""}`);
    } catch (err) {
      if (current()) $("#robustness-note").textContent = `robustness: ${err.message}`;
      return;
    }
    if (!current()) return;
    const locus = (name, l, color, i) => (l?.branches || []).map((b, j) => ({
      label: j === 0 ? name : "", x: b.re_rad_s, y: b.im_rad_s, color: COLORS[i] || color, points: true,
    }));
    xyPlot($("#fig6"), {
      title: "Fig. 6: loci of (16) over ω₀, DO vs SO",
      x: {label: "Re p", unit: "rad/s"}, y: {label: "Im p", unit: "rad/s"}, zeroLines: true,
      series: [...locus("damping optimum", r.fig6?.damping_optimum, COLORS[0], 0),
        ...locus("symmetrical optimum", r.fig6?.symmetrical_optimum, COLORS[1], 1)],
    });
    xyPlot($("#fig7"), {
      title: `Fig. 7: tuned for ω₀ = ${fmt(r.fig7?.tuned_omega0_rad_s, 3)} rad/s, true ω₀ varied`,
      x: {label: "Re p", unit: "rad/s"}, y: {label: "Im p", unit: "rad/s"}, zeroLines: true,
      series: locus("true ω₀ / model's ω₀ varied", r.fig7?.locus, COLORS[2], 2),
    });
    const f6 = r.fig6 || {};
    const f7 = r.fig7 || {};
    const range = f7.stable_stiffness_factor_range || [null, null];
    $("#robustness-note").replaceChildren(
      el("div", {}, `damping optimum: the loop (16) stays stable up to ω₀ = ${fmt(f6.damping_optimum?.stability_limit_omega0_rad_s, 3)} rad/s; `
        + `its gains exist up to ${fmt(f6.damping_optimum?.feasibility_limit_omega0_rad_s, 3)} rad/s.`),
      el("div", {}, `with the model's tuning, stable for a true stiffness between ${fmt(range[0], 3)} × and ${fmt(range[1], 3)} × the model's.`),
      ...(r.warnings || []).map((w) => el("div", {class: "warn"}, w)));
  }

  async commission() {
    if (!confirm("Run the commissioning recipe now? It spins the disk and moves the carrier; "
      + "the specimen touches down for the loading curve.")) return;
    try {
      const recipe = await get("/api/rig/commissioning");
      const run = await post("/api/runs", {recipe});
      this.runId = run.id;
      $("#commission-status").replaceChildren("commissioning run ",
        el("a", {href: `#/runs/${run.id}`}, `${run.id}`), " queued");
    } catch (err) {
      message(err instanceof ApiError ? err.message : String(err), "error");
    }
  }

  async watchRun() {
    const id = this.runId;
    let run;
    try { run = await get(`/api/runs/${id}`); } catch { return; }
    if (!ENDED.has(run.status)) return;
    this.runId = null;
    $("#commission-status").replaceChildren(`commissioning run ${id}: ${run.status}`,
      run.reason ? ` (${run.reason})` : "");
    this.selected = null;  // show the version it produced (the newest)
    await this.load();
  }

  async activate() {
    const v = this.selected;
    if (!v || !confirm(`Activate rig-model version ${v.id}? The runs queued from now on are tuned by it.`)) return;
    try {
      this.active = await post(`/api/rig/models/${v.id}/activate`);
      message(`rig-model version ${v.id} is active`);
      await this.load();
    } catch (err) {
      message(err.message, "error");
    }
  }
}

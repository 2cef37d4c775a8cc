// uPlot panels shared by the live view and a run's page: one panel per signal group, the
// x axes kept together (drag-zoom in any panel zooms all, double-click resets).

import uPlot from "/vendor/uplot/uPlot.esm.js";
import { get } from "./api.js";
import { el, fixed, tickLabel } from "./util.js";

export { uPlot };

// The trace's columns as the server defines them (GET /api/trace/columns, and the live
// stream's hello): units and printed decimals come from there, not from a copy here.
const columnInfo = new Map();
const groups = new Set();  // panel groups to relabel when the definitions arrive

export function setColumns(list) {
  if (!Array.isArray(list)) return;
  for (const c of list) columnInfo.set(c.name, c);
  for (const g of groups) g.relabel();
}

/** The served columns' names, in the server's order. */
export const columnNames = () => columnInfo.keys();
export const unitOf = (name) => columnInfo.get(name)?.unit ?? "";
export const decimalsOf = (name, fallback = 3) => columnInfo.get(name)?.decimals ?? fallback;
export const describeColumn = (name) => columnInfo.get(name)?.description ?? "";

export const columnsLoaded = get("/api/trace/columns").then(setColumns)
  .catch((err) => console.warn("trace columns not loaded (the live stream's hello brings them):", err));

const DASH = [6, 4];

// Which columns are drawn together, their symbols and colours: the console's choice.
export const TRACE_PANELS = [
  {key: "normal", title: "normal force", symbol: "F_N", series: [
    {col: "normal_force_n", label: "measured", color: "#4fc3f7"},
    {col: "normal_force_ref_n", label: "reference", color: "#ffb74d", dash: DASH},
  ]},
  {key: "tangential", title: "tangential force", symbol: "F_T", series: [
    {col: "tangential_force_n", label: "measured", color: "#81c784"},
  ]},
  {key: "mu", title: "friction coefficient", symbol: "μ", nullable: true, fallback: [0, 0.6],
    series: [
      {col: "friction_coefficient", label: "μ = F_T / F_N", color: "#f06292"},
    ]},
  {key: "speed", title: "disk speed", symbol: "n", series: [
    {col: "disk_speed_rpm", label: "measured", color: "#ba68c8"},
    {col: "disk_speed_ref_rpm", label: "reference", color: "#ffb74d", dash: DASH},
  ]},
  {key: "position", title: "carrier position", symbol: "z", series: [
    {col: "carrier_position_mm", label: "travel below start", color: "#4db6ac"},
  ]},
];

/** "F_N (N)"; a dimensionless column shows "(–)"; the unit is the panel's first column's. */
function axisLabel(spec) {
  if (!columnInfo.size) return spec.symbol;
  return `${spec.symbol} (${unitOf(spec.series[0].col) || "–"})`;
}

export const TRACE_COLUMNS_USED = TRACE_PANELS.flatMap((p) => p.series.map((s) => s.col));

export const AXIS = {
  stroke: "#9fb0c0",
  font: "11px system-ui, sans-serif",
  labelFont: "11px system-ui, sans-serif",
  grid: {stroke: "rgba(159,176,192,0.13)", width: 1},
  ticks: {stroke: "rgba(159,176,192,0.35)", width: 1, size: 4},
};

/** Tick labels with a unit (a string, or a function: read at each draw), with the decimals
 * the tick step needs (util.tickLabel: a 2.5 step prints 2.5 and 7.5, not 3 and 8). */
export function tickValues(unit) {
  return (u, splits, axisIdx, space, incr) => {
    const text = typeof unit === "function" ? unit() : unit;
    return splits.map((v) => (v == null ? "" : tickLabel(v, incr || 1) + (text ? ` ${text}` : "")));
  };
}

function yRange(fallback) {
  return (u, min, max) => {
    if (min == null || max == null || !Number.isFinite(min) || !Number.isFinite(max)) {
      return fallback || [0, 1];
    }
    if (min === max) {
      const pad = Math.abs(min) > 1e-9 ? Math.abs(min) * 0.1 : 1;
      return [min - pad, max + pad];
    }
    return uPlot.rangeNum(min, max, 0.08, true);
  };
}

/** Vertical step boundary lines, drawn under the series. */
function markerHook(group, labels) {
  return (u) => {
    const marks = group.markers;
    if (!marks || !marks.length) return;
    const {ctx} = u;
    const {left, top, width, height} = u.bbox;
    ctx.save();
    ctx.beginPath();
    ctx.rect(left, top, width, height);
    ctx.clip();
    ctx.strokeStyle = "rgba(255,255,255,0.28)";
    ctx.setLineDash([3, 3]);
    ctx.lineWidth = devicePixelRatio;
    ctx.fillStyle = "rgba(220,230,240,0.75)";
    ctx.font = `${10 * devicePixelRatio}px system-ui, sans-serif`;
    ctx.textBaseline = "top";
    ctx.textAlign = "left";
    let free = -Infinity;  // labels that would overlap the previous one are left out
    for (const m of marks) {
      const x = Math.round(u.valToPos(m.t, "x", true));
      if (x < left || x > left + width) continue;
      ctx.beginPath();
      ctx.moveTo(x, top);
      ctx.lineTo(x, top + height);
      ctx.stroke();
      if (labels && m.label) {
        const lx = x + 3 * devicePixelRatio;
        const w = ctx.measureText(m.label).width;
        if (lx >= free && lx + w <= left + width) {
          ctx.fillText(m.label, lx, top + 2);
          free = lx + w + 6 * devicePixelRatio;
        }
      }
    }
    ctx.restore();
  };
}

export class PanelGroup {
  /**
   * host: element to fill; opts.syncKey: cursor sync key; opts.onZoom(min, max) and
   * opts.onReset() are told about the operator's zoom (the group applies it itself).
   */
  constructor(host, opts = {}) {
    this.host = host;
    this.opts = opts;
    this.panels = [];
    this.markers = [];
    this.zoomed = null;
    this.data = null;
    this.xRange = null;
    host.replaceChildren();
    for (const [i, spec] of TRACE_PANELS.entries()) this.panels.push(this._panel(spec, i));
    this._ro = new ResizeObserver(() => this.resize());
    for (const p of this.panels) this._ro.observe(p.chartHost);
    groups.add(this);
  }

  _panel(spec, index) {
    const values = spec.series.map((s) => el("span", {class: "val num", dataset: {col: s.col}}, "–"));
    const units = spec.series.map((s) => el("span", {class: "unit", dataset: {col: s.col}}, unitOf(s.col)));
    const head = el("div", {class: "panel-head"},
      el("span", {class: "panel-title"}, spec.title),
      spec.series.map((s, i) => el("span", {class: "legend", title: describeColumn(s.col)},
        el("i", {class: s.dash ? "swatch dashed" : "swatch", style: `--c:${s.color}`}),
        s.label, " ", values[i], units[i])));
    const chartHost = el("div", {class: "chart-host", dataset: {panel: spec.key}});
    const node = el("div", {class: "panel", dataset: {panel: spec.key}}, head, chartHost);
    this.host.append(node);
    const group = this;
    const opts = {
      width: Math.max(200, chartHost.clientWidth),
      height: Math.max(60, chartHost.clientHeight),
      legend: {show: false},
      pxAlign: 0,
      cursor: {
        sync: this.opts.syncKey ? {key: this.opts.syncKey, setSeries: false} : undefined,
        drag: {x: true, y: false, setScale: false},
        points: {size: 5},
      },
      select: {show: true},
      scales: {x: {time: false}, y: {range: yRange(spec.fallback)}},
      axes: [
        {...AXIS, size: 22, values: tickValues(() => unitOf("t_s")), space: 70},
        {...AXIS, size: 58, label: axisLabel(spec), labelSize: 14, labelGap: 0, space: 24,
          values: tickValues("")},
      ],
      series: [
        {label: "t (s)"},
        ...spec.series.map((s) => ({
          // 1 px: a hairline, which a software-rastered canvas strokes over ten times
          // faster than a 1.25 px line (5000 noisy points a series, bench_dashboard)
          label: s.label, stroke: s.color, width: 1, dash: s.dash, spanGaps: false,
          points: {show: false},
        })),
      ],
      hooks: {
        setSelect: [(u) => {
          // the synced panels see the same drag: only the one dragged in decides
          const {left, width} = u.select;
          if (width > 3 && u === group.dragSource) {
            const min = u.posToVal(left, "x");
            const max = u.posToVal(left + width, "x");
            group.zoom(min, max);
            group.opts.onZoom?.(min, max);
          }
          u.setSelect({left: 0, top: 0, width: 0, height: 0}, false);
        }],
        setCursor: [(u) => group._cursor(u.cursor.idx)],
        drawClear: [markerHook(group, index === 0)],
      },
    };
    const u = new uPlot(opts, [[], ...spec.series.map(() => [])], chartHost);
    u.over.addEventListener("mousedown", () => { group.dragSource = u; });
    u.over.addEventListener("dblclick", () => {
      group.resetZoom();
      group.opts.onReset?.();
    });
    return {spec, node, head, chartHost, values, units, u};
  }

  /** The served column definitions arrived (or changed): units, axis labels, decimals. */
  relabel() {
    for (const p of this.panels) {
      p.spec.series.forEach((s, i) => {
        p.units[i].textContent = unitOf(s.col);
        p.head.querySelectorAll(".legend")[i].title = describeColumn(s.col);
      });
      p.u.axes[1].label = axisLabel(p.spec);
      p.u.redraw(false, true);
    }
    if (!this._hover && this.latest) this._write(this.latest);
  }

  resize() {
    for (const p of this.panels) {
      const w = p.chartHost.clientWidth;
      const h = p.chartHost.clientHeight;
      if (w > 0 && h > 0 && (w !== p.u.width || h !== p.u.height)) p.u.setSize({width: w, height: h});
    }
  }

  /** x: time array; cols: {column: array}; range: [min, max] of the x axis (unzoomed). */
  setData(x, cols, range) {
    this.data = {x, cols};
    this.xRange = range || (x.length ? [x[0], x[x.length - 1]] : [0, 1]);
    const [min, max] = this.zoomed || this.xRange;
    for (const p of this.panels) {
      const series = p.spec.series.map((s) => cols[s.col] || []);
      p.u.batch(() => {
        p.u.setData([x, ...series], false);
        p.u.setScale("x", {min, max: max > min ? max : min + 1});
      });
    }
  }

  zoom(min, max) {
    this.zoomed = [Math.min(min, max), Math.max(min, max)];
    for (const p of this.panels) p.u.setScale("x", {min: this.zoomed[0], max: this.zoomed[1]});
  }

  resetZoom() {
    this.zoomed = null;
    if (!this.xRange) return;
    const [min, max] = this.xRange;
    for (const p of this.panels) p.u.setScale("x", {min, max: max > min ? max : min + 1});
  }

  /** Head numbers: the latest values ({col: value}). */
  showLatest(latest) {
    this.latest = latest;
    if (this._hover) return;
    this._write(latest);
  }

  _write(values) {
    for (const p of this.panels) {
      p.spec.series.forEach((s, i) => {
        const v = values ? values[s.col] : undefined;  // undefined: nothing to show
        const text = v === undefined ? "" : fixed(v, decimalsOf(s.col));
        if (p.values[i].textContent !== text) p.values[i].textContent = text;
      });
    }
  }

  _cursor(idx) {
    if (idx == null || !this.data) {
      this._hover = false;
      this._write(this.latest);
      return;
    }
    this._hover = true;
    const values = {};
    for (const [col, arr] of Object.entries(this.data.cols)) values[col] = arr[idx];
    this._write(values);
  }

  destroy() {
    groups.delete(this);
    this._ro.disconnect();
    for (const p of this.panels) p.u.destroy();
    this.host.replaceChildren();
  }
}

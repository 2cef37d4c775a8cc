// A small SVG x-y plot for the commissioning figures: curves whose x is not time and not
// sorted (a loading curve goes up and back, a root locus wanders in the complex plane),
// which the time-series panels (uPlot, x sorted) do not draw. Axes with ticks and units,
// a legend, lines or points; the number of points drawn is in data-points for the tests.

import { el, tickLabel } from "./util.js";

const SVG = "http://www.w3.org/2000/svg";
const W = 460;
const H = 280;
const PAD = {left: 62, right: 12, top: 26, bottom: 40};

function svg(tag, attrs = {}, text) {
  const node = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) if (v !== undefined && v !== null) node.setAttribute(k, v);
  if (text !== undefined) node.textContent = text;
  return node;
}

/** Round tick positions covering [lo, hi], about `n` of them. */
export function ticks(lo, hi, n = 5) {
  if (!(hi > lo) || !Number.isFinite(hi - lo)) return Number.isFinite(lo) ? [lo] : [];
  const raw = (hi - lo) / n;
  const mag = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 2.5, 5, 10].map((f) => f * mag).find((s) => s >= raw) ?? 10 * mag;
  const out = [];
  const first = Math.ceil(lo / step);
  // counted, not summed: a step below the values' resolution (1e16 + 0.5) must end too
  for (let i = 0; i <= 2 * n + 2; i++) {
    const t = (first + i) * step;
    if (!(t <= hi + step * 1e-9)) break;
    if (out.length && t === out[out.length - 1]) break;
    out.push(Math.abs(t) < step * 1e-9 ? 0 : t);
  }
  return out;
}

/** The step of ticks() (a lone tick: its own magnitude, for its label's decimals). */
export function tickStep(list) {
  if (list.length > 1) return list[1] - list[0];
  return list.length && list[0] !== 0 ? Math.abs(list[0]) : 1;
}

function range(values, fallback) {
  let lo = Infinity;
  let hi = -Infinity;
  for (const v of values) {
    if (v === null || !Number.isFinite(v)) continue;
    if (v < lo) lo = v;
    if (v > hi) hi = v;
  }
  if (lo === Infinity) return fallback;
  if (lo === hi) { const d = Math.abs(lo) * 0.1 || 1; return [lo - d, hi + d]; }
  const m = (hi - lo) * 0.05;
  return [lo - m, hi + m];
}

/**
 * Draw into `host`: {title, x: {label, unit}, y: {label, unit}, series: [{label, x, y,
 * color, dash, points}], zeroLines}. Null points break a line. Returns the number of points.
 */
export function xyPlot(host, spec) {
  host.replaceChildren();
  const series = (spec.series || []).filter((s) => s && s.x && s.y && s.x.length);
  const xs = series.flatMap((s) => s.x);
  const ys = series.flatMap((s) => s.y);
  const [x0, x1] = spec.xRange || range(xs, [0, 1]);
  const [y0, y1] = spec.yRange || range(ys, [0, 1]);
  const px = (x) => PAD.left + ((x - x0) / (x1 - x0)) * (W - PAD.left - PAD.right);
  const py = (y) => H - PAD.bottom - ((y - y0) / (y1 - y0)) * (H - PAD.top - PAD.bottom);
  const root = svg("svg", {viewBox: `0 0 ${W} ${H}`, class: "xyplot", role: "img",
    "aria-label": spec.title || ""});
  root.append(svg("text", {x: PAD.left, y: 14, class: "xy-title"}, spec.title || ""));
  const frame = svg("g", {class: "xy-axes"});
  const xt = ticks(x0, x1);
  const yt = ticks(y0, y1);
  for (const t of xt) {
    frame.append(svg("line", {x1: px(t), x2: px(t), y1: PAD.top, y2: H - PAD.bottom, class: "xy-grid"}));
    frame.append(svg("text", {x: px(t), y: H - PAD.bottom + 14, "text-anchor": "middle"}, tickLabel(t, tickStep(xt))));
  }
  for (const t of yt) {
    frame.append(svg("line", {x1: PAD.left, x2: W - PAD.right, y1: py(t), y2: py(t), class: "xy-grid"}));
    frame.append(svg("text", {x: PAD.left - 5, y: py(t) + 4, "text-anchor": "end"}, tickLabel(t, tickStep(yt))));
  }
  if (spec.zeroLines) {
    if (x0 < 0 && x1 > 0) frame.append(svg("line", {x1: px(0), x2: px(0), y1: PAD.top, y2: H - PAD.bottom, class: "xy-zero"}));
    if (y0 < 0 && y1 > 0) frame.append(svg("line", {x1: PAD.left, x2: W - PAD.right, y1: py(0), y2: py(0), class: "xy-zero"}));
  }
  frame.append(svg("rect", {x: PAD.left, y: PAD.top, width: W - PAD.left - PAD.right,
    height: H - PAD.top - PAD.bottom, class: "xy-frame"}));
  const label = (a) => (a ? `${a.label}${a.unit ? ` (${a.unit})` : ""}` : "");
  frame.append(svg("text", {x: (W + PAD.left) / 2, y: H - 6, "text-anchor": "middle", class: "xy-label"}, label(spec.x)));
  frame.append(svg("text", {x: 12, y: (H - PAD.bottom + PAD.top) / 2, "text-anchor": "middle", class: "xy-label",
    transform: `rotate(-90 12 ${(H - PAD.bottom + PAD.top) / 2})`}, label(spec.y)));
  root.append(frame);
  let drawn = 0;
  const legend = el("div", {class: "xy-legend"});
  for (const s of series) {
    const g = svg("g", {class: "xy-series", "clip-path": "url(#xy-clip)"});
    if (s.points) {
      for (let i = 0; i < s.x.length; i++) {
        if (!Number.isFinite(s.x[i]) || !Number.isFinite(s.y[i])) continue;
        g.append(svg("circle", {cx: px(s.x[i]).toFixed(1), cy: py(s.y[i]).toFixed(1), r: 2.2, fill: s.color}));
        drawn += 1;
      }
    } else {
      let d = "";
      let pen = "M";
      for (let i = 0; i < s.x.length; i++) {
        if (!Number.isFinite(s.x[i]) || !Number.isFinite(s.y[i])) { pen = "M"; continue; }
        d += `${pen}${px(s.x[i]).toFixed(1)},${py(s.y[i]).toFixed(1)}`;
        pen = "L";
        drawn += 1;
      }
      g.append(svg("path", {d, stroke: s.color, fill: "none", "stroke-width": 1.5,
        "stroke-dasharray": s.dash ? "5 3" : undefined}));
    }
    root.append(g);
    if (s.label) legend.append(el("span", {class: "xy-key"}, el("i", {style: `background:${s.color}`}), s.label));
  }
  const clip = svg("clipPath", {id: "xy-clip"});
  clip.append(svg("rect", {x: PAD.left, y: PAD.top, width: W - PAD.left - PAD.right, height: H - PAD.top - PAD.bottom}));
  const defs = svg("defs");
  defs.append(clip);
  root.prepend(defs);
  host.append(root, legend);
  host.dataset.points = String(drawn);
  if (!drawn) host.append(el("div", {class: "muted"}, spec.empty || "no data"));
  return drawn;
}

/** A titled box for each plot spec, drawn (`data-plot` holds its title, for the tests). */
export function plotBoxes(specs) {
  return specs.map((spec) => {
    const box = el("div", {class: "xy-host", dataset: {plot: spec.title}});
    xyPlot(box, spec);
    return box;
  });
}

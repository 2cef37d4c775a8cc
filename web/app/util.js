// Small DOM and formatting helpers shared by the views.

export const $ = (sel, root = document) => root.querySelector(sel);
export const $$ = (sel, root = document) => [...root.querySelectorAll(sel)];

/** el("td", {class: "num", dataset: {x: 1}}, "text", child) */
export function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === undefined || v === null || v === false) continue;
    if (k === "class") node.className = v;
    else if (k === "dataset") Object.assign(node.dataset, v);
    else if (k.startsWith("on") && typeof v === "function") node.addEventListener(k.slice(2), v);
    else if (k in node && typeof v !== "string") node[k] = v;
    else node.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children.flat()) {
    if (c === undefined || c === null || c === false) continue;
    node.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return node;
}

/** A number with about `digits` significant digits, no exponent for lab-sized values. */
export function fmt(v, digits = 4) {
  if (v === null || v === undefined || Number.isNaN(v)) return "–";
  if (typeof v === "boolean") return v ? "yes" : "no";
  if (typeof v !== "number") return String(v);
  if (Number.isInteger(v) && Math.abs(v) < 1e7) return String(v);
  const a = Math.abs(v);
  if (a >= 1e6 || a < 1e-4) return v.toExponential(digits - 1);
  const decimals = Math.max(0, digits - 1 - Math.floor(Math.log10(a)));
  return v.toFixed(Math.min(decimals, 6));
}

/** Shortest faithful form (5 significant digits, no trailing zeros): parameters. */
export function short(v) {
  if (typeof v !== "number") return fmt(v);
  if (Number.isInteger(v) && Math.abs(v) < 1e7) return String(v);
  const r = Number(v.toPrecision(5));
  const a = Math.abs(r);
  return a !== 0 && (a < 1e-3 || a >= 1e7) ? r.toExponential() : String(r);
}

/** Fixed decimals (for live numbers that must not jump in width). */
export function fixed(v, decimals) {
  if (v === null || v === undefined || Number.isNaN(v)) return "–";
  return v.toFixed(decimals);
}

export function duration(s) {
  if (s === null || s === undefined || Number.isNaN(s)) return "–";
  if (s < 60) return `${s.toFixed(s < 10 ? 1 : 0)} s`;
  const m = Math.floor(s / 60);
  const r = Math.round(s - 60 * m);
  if (m < 60) return `${m} min ${String(r).padStart(2, "0")} s`;
  return `${Math.floor(m / 60)} h ${String(m % 60).padStart(2, "0")} min`;
}

/** "2025-03-04 13:05:09": local date and time, always with the date (records, logs). */
export function dateTime(iso) {
  if (!iso) return "–";
  const d = new Date(iso);
  const p = (n) => String(n).padStart(2, "0");
  return `${d.getFullYear()}-${p(d.getMonth() + 1)}-${p(d.getDate())} `
    + `${p(d.getHours())}:${p(d.getMinutes())}:${p(d.getSeconds())}`;
}

/** A time as people read it in the console: always with its date (a log read the next
 * morning, or a run that ended before midnight, must not look like today's). */

/** The date and time of now, as `dateTime` prints them. */
export const now = () => dateTime(new Date().toISOString());

/**
 * Decimals a tick label needs at a tick step (and at ticks that are multiples of it), so
 * that round values print as themselves: 2.5 -> 1 ("2.5", "5.0", "7.5"), 0.25 -> 2, 20 -> 0,
 * 1e-3 -> 3. Rounding the step's logarithm instead printed 0, 3, 5, 8 for 0, 2.5, 5, 7.5.
 * The step's floating-point error (0.1 + 0.2) is ignored up to 1e-9 of it; at most `max`.
 */
export function tickDecimals(step, max = 6) {
  const a = Math.abs(step);
  if (!Number.isFinite(a) || a === 0) return 0;
  for (let d = 0; d < max; d++) {
    const scaled = a * 10 ** d;
    if (Math.abs(scaled - Math.round(scaled)) <= 1e-9 * Math.max(1, scaled)) return d;
  }
  return max;
}

/** A tick label: `v` with the decimals its step needs; an exponent for values a fixed
 * number of decimals cannot show (below 1e-4 or from 1e7 on). */
export function tickLabel(v, step) {
  if (v === null || v === undefined || !Number.isFinite(v)) return "";
  const a = Math.abs(v);
  if (a !== 0 && (a >= 1e7 || Math.abs(step) < 1e-4)) return fmt(v, 4);
  const text = v.toFixed(tickDecimals(step));
  return /^-0(\.0*)?$/.test(text) ? text.slice(1) : text;  // no "-0.0"
}

// Units from the API's SI-suffixed names (longest suffix first).
const SUFFIXES = [
  ["_mm3_per_n_m", "mm³/(N·m)"], ["_um_per_k", "µm/K"], ["_n_per_k", "N/K"],
  ["_j_per_k", "J/K"], ["_per_k", "1/K"], ["_rise_k", "K"],
  ["_mm3", "mm³"], ["_mm2", "mm²"], ["_c", "°C"],
  ["_nm_s_per_rad", "N·m·s/rad"], ["_counts_per_rev", "counts/rev"], ["_n_per_m", "N/m"],
  ["_rad_per_mm", "rad/mm"], ["_rad_per_m", "rad/m"], ["_s_per_m", "s/m"], ["_per_m", "1/m"],
  ["_kgm2", "kg·m²"], ["_rad_s", "rad/s"],
  ["_mm_s", "mm/s"], ["_m_s", "m/s"], ["_nm", "N·m"], ["_rpm", "rpm"], ["_mm", "mm"], ["_um", "µm"],
  ["_ms", "ms"], ["_pct", "%"], ["_hz", "Hz"], ["_deg", "°"], ["_rad", "rad"], ["_n", "N"],
  ["_s", "s"], ["_m", "m"],
];

const NAMED_BY_UNIT = {rpm: "disk speed"};

/** A recipe field's label and unit, the unit said once: "duration_s" -> ["duration",
 * "s"], "force_n" -> ["force", "N"]; a field named by its unit alone ("rpm": the disk
 * speed, see the README) -> ["disk speed", "rpm"]. `unit`: the schema's, when it has one. */
export function fieldLabel(name, unit = "") {
  const [label, suffixUnit] = splitUnit(name);
  const u = unit || suffixUnit;
  if (u && label === u) return [NAMED_BY_UNIT[name] || name, u];
  return [label, u];
}

/** "normal_range_n" -> ["normal range", "N"] */
export function splitUnit(key) {
  for (const [suffix, unit] of SUFFIXES) {
    if (key.endsWith(suffix) && key.length > suffix.length) {
      return [key.slice(0, -suffix.length).replaceAll("_", " "), unit];
    }
  }
  return [key.replaceAll("_", " "), ""];
}

/** A tiny event bus between the views. */
const listeners = new Map();
export function on(name, fn) {
  if (!listeners.has(name)) listeners.set(name, new Set());
  listeners.get(name).add(fn);
}
export function emit(name, detail) {
  // a listener that throws (one tab's bug) is reported and never keeps the others from
  // their update
  for (const fn of listeners.get(name) || []) {
    try {
      fn(detail);
    } catch (err) {
      console.error(`listener of "${name}" failed:`, err);
      window.tribo && (window.tribo.listenerErrors = (window.tribo.listenerErrors || 0) + 1);
    }
  }
}

/** The header's message line. */
let messageTimer = null;
export function message(text, kind = "info") {
  const node = document.getElementById("message");
  if (!node) return;
  node.textContent = text;
  node.dataset.kind = kind;
  node.title = text;
  clearTimeout(messageTimer);
  messageTimer = setTimeout(() => { node.textContent = ""; }, 15000);
}

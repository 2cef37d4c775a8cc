// The identification steps' plots from a run's results (each step's `plot` series, as the
// engine records them): per drive the starting and stopping curves with their fourth-order
// fits and the friction torque over speed with its line (the paper's Fig. 9), the start's
// first milliseconds with the line that gives the initial delay (Fig. 10); the loading
// curve with its fits (Fig. 4).

import { el, fmt } from "./util.js";
import { plotBoxes } from "./xyplot.js";

const MEASURED = "#4fc3f7";
const SECOND = "#81c784";
const FIT = "#ffb74d";

const line = (label, x, y, color, dash = false) => ({label, x, y, color, dash});

function drivePlots(step) {
  const p = step.plot;
  const f = step.figures || {};
  const axis = step.axis || f.axis || "";
  const name = `${axis ? `${axis} ` : ""}drive (step ${step.index + 1})`;
  return [
    {title: `${name}: starting and stopping`, x: {label: "t", unit: "s"}, y: {label: "ω", unit: "rad/s"},
      series: [line("starting (torque step)", p.start_time_s, p.start_speed_rad_s, MEASURED),
        line("stopping (zero torque)", p.stop_time_s, p.stop_speed_rad_s, SECOND),
        line("4th-order fits", p.start_fit_time_s, p.start_fit_speed_rad_s, FIT, true),
        line("", p.stop_fit_time_s, p.stop_fit_speed_rad_s, FIT, true)]},
    {title: `${name}: friction torque, J = ${fmt(f.inertia_kgm2, 4)} kg·m²`,
      x: {label: "ω", unit: "rad/s"}, y: {label: "M_f", unit: "N·m"},
      series: [line("M_f(ω) = −J dω_II/dt (18)", p.friction_speed_rad_s, p.friction_torque_nm, MEASURED),
        line(`M_c + b ω: M_c = ${fmt(f.coulomb_torque_nm, 3)} N·m`, p.friction_fit_speed_rad_s,
          p.friction_fit_torque_nm, FIT, true)]},
    {title: `${name}: initial delay ${fmt((f.initial_delay_s ?? NaN) * 1e3, 3)} ms, T_m = ${fmt((f.torque_lag_s ?? NaN) * 1e3, 3)} ms`,
      x: {label: "t", unit: "s"}, y: {label: "ω", unit: "rad/s"},
      series: [{...line("measured speed", p.delay_time_s, p.delay_speed_rad_s, MEASURED), points: true},
        line("trend back to ω = 0", p.delay_fit_time_s, p.delay_fit_speed_rad_s, FIT, true)]},
  ];
}

function loadingPlots(step) {
  const p = step.plot;
  const f = step.figures || {};
  return [{title: `loading curve: c = ${fmt(f.effective_stiffness_n_per_m, 4)} N/m`,
    x: {label: "carrier travel (motor encoder)", unit: "mm"}, y: {label: "F_N", unit: "N"},
    series: [line("pressing", p.loading_travel_mm, p.loading_force_n, MEASURED),
      line("releasing", p.unloading_travel_mm, p.unloading_force_n, SECOND),
      line("linear fits", p.loading_fit_travel_mm, p.loading_fit_force_n, FIT, true),
      line("", p.unloading_fit_travel_mm, p.unloading_fit_force_n, FIT, true)]}];
}

/** Draw every identification plot of `steps` into `host`; returns how many were drawn. */
export function identificationPlots(host, steps) {
  const specs = [];
  for (const s of steps) {
    if (!s.plot) continue;
    if (s.type === "identify_drive") specs.push(...drivePlots(s));
    else if (s.type === "loading_curve") specs.push(...loadingPlots(s));
  }
  const tare = steps.find((s) => s.type === "tare" && s.figures);
  const boxes = plotBoxes(specs);
  const notes = tare ? [el("div", {class: "muted"}, `tare: normal offset ${fmt(tare.figures.normal_offset_n, 3)} N, `
    + `tangential offset ${fmt(tare.figures.tangential_offset_n, 3)} N`)] : [];
  host.replaceChildren(...boxes, ...notes);
  if (!boxes.length) host.append(el("div", {class: "muted"}, "this run recorded no identification plots"));
  return boxes.length;
}

// The run page's plots of steps whose curves are not against time (phase-averaged, as the
// engine records each step's `plot`): a harmonic_force step's friction against the normal
// force over its sweep, a loop whose opening is the friction's lag behind the force, and
// with the learning feedforward its error window by window; an
// oscillation step's friction loop, F_T against the track's position, whose area is the
// energy a cycle dissipates; a presliding step's loop, F_T against the track's displacement
// in micrometres before the contact slides, whose slope is the contact's stiffness.

import { fmt } from "./util.js";
import { plotBoxes } from "./xyplot.js";

const MEASURED = "#4fc3f7";
const SECOND = "#81c784";

function harmonicForcePlots(step) {
  const p = step.plot;
  const f = step.figures || {};
  const name = `harmonic force (step ${step.index + 1})`;
  return [
    {title: `${name}: μ against F_N, μ mean ${fmt(f.mu_mean, 3)}`,
      x: {label: "F_N", unit: "N"}, y: {label: "μ", unit: ""},
      series: [{label: "μ over the sweep (phase-averaged)", x: p.normal_force_n, y: p.friction_coefficient,
        color: MEASURED}]},
    {title: `${name}: F_T against F_N, friction lag ${fmt(f.friction_lag_deg, 3)}°`,
      x: {label: "F_N", unit: "N"}, y: {label: "F_T", unit: "N"},
      series: [{label: "F_T over the sweep (phase-averaged)", x: p.normal_force_n, y: p.tangential_force_n,
        color: SECOND}]},
    ...learningPlots(step, name),
  ];
}

// The learning feedforward's progress, a point per window: the force's error against the
// sinusoid asked, and its amplitude and phase parts.
function learningPlots(step, name) {
  const l = step.plot.learning;
  const f = step.figures || {};
  if (!l) return [];
  const state = f.learning_converged ? "converged" : "not converged";
  return [{title: `${name}: learning, ${state} (${fmt(f.learning_error_pct, 3)} % off the sinusoid asked)`,
    x: {label: "period", unit: ""}, y: {label: "error", unit: "%"},
    series: [
      {label: "error against the sinusoid asked", x: l.end_period, y: l.error_pct, color: MEASURED},
      {label: "amplitude error", x: l.end_period, y: l.amplitude_error_pct, color: SECOND},
    ]}];
}

function oscillationPlots(step) {
  const p = step.plot;
  const f = step.figures || {};
  const name = `oscillation (step ${step.index + 1})`;
  const followed = f.stroke_followed === false ? " — the disk did not follow the stroke" : "";
  return [{title: `${name}: friction loop, ${fmt(f.energy_per_cycle_j, 3)} J per cycle${followed}`,
    x: {label: "track position", unit: "mm"}, y: {label: "F_T", unit: "N"},
    series: [{label: `F_T (μ forward ${fmt(f.mu_forward, 3)}, backward ${fmt(f.mu_backward, 3)})`,
      x: p.displacement_mm, y: p.tangential_force_n, color: MEASURED}]}];
}

function preslidingPlots(step) {
  const p = step.plot;
  const f = step.figures || {};
  const name = `presliding (step ${step.index + 1})`;
  const followed = f.displacement_followed === false ? " — the contact did not follow the displacement" : "";
  return [{title: `${name}: F_T against displacement, stiffness ${fmt(f.stiffness_n_per_m, 3)} N/m ` +
      `(σ₀ ${fmt(f.sigma0_per_m, 3)} 1/m)${followed}`,
    x: {label: "track displacement", unit: "µm"}, y: {label: "F_T", unit: "N"},
    series: [{label: `F_T (${fmt(f.loop_energy_j, 3)} J per loop)`,
      x: p.displacement_um, y: p.tangential_force_n, color: MEASURED}]}];
}

const PLOTS = {harmonic_force: harmonicForcePlots, oscillation: oscillationPlots,
  presliding: preslidingPlots};

/** Draw the step plots of `steps` (a run's results' figures) into `host`; returns how many. */
export function stepPlots(host, steps) {
  const specs = steps.filter((s) => s.plot && PLOTS[s.type]).flatMap((s) => PLOTS[s.type](s));
  const boxes = plotBoxes(specs);
  host.replaceChildren(...boxes);
  host.closest(".card").hidden = !boxes.length;
  host.dataset.plots = String(boxes.length);
  return boxes.length;
}

// Rig and tuning panel: the rig configuration form (rig_edit.js), the computed tuning with
// units, the control loop's timing, the interlocks (interlocks.js) and the emergency-stop
// state, the console's own events.

import { get } from "./api.js";
import { state, stepIndexOf, stepLabel } from "./control.js";
import { InterlocksPanel } from "./interlocks.js";
import { decimalsOf, unitOf } from "./plots.js";
import { RigEditor } from "./rig_edit.js";
import { $, dateTime, el, fixed, fmt, on } from "./util.js";

const EVENTS_SHOWN = 6;

export const TUNING = [
  ["omega0_rad_s", "ω₀", "axis natural freq.", "rad/s", "natural frequency of the vertical axis"],
  ["t_sigma_s", "T_Σ", "small time consts.", "s", "sum of the small time constants"],
  ["t_e_omega_s", "T_eω", "speed loop equiv.", "s", "equivalent time constant of the vertical speed loop"],
  ["k_rv", "K_Rv", "speed PI gain", "N·m·s/rad", "vertical speed PI controller gain"],
  ["t_rv_s", "T_Rv", "speed PI int. time", "s", "vertical speed PI integral time"],
  ["k_e_omega", "K_eω", "speed loop gain", "–", "equivalent gain of the vertical speed loop"],
  ["k_rf", "K_RF", "force P gain", "rad/(s·N)", "normal force P controller gain"],
  ["t_ef_s", "T_eF", "force loop equiv.", "s", "equivalent time constant of the force loop"],
  ["k_rd", "K_Rd", "disk PI gain", "N·m·s/rad", "disk speed PI controller gain"],
  ["t_rd_s", "T_Rd", "disk PI int. time", "s", "disk speed PI integral time"],
];

const TIMING = [
  ["p50_ms", "period p50", "ms"], ["p99_ms", "period p99", "ms"], ["max_ms", "period max", "ms"],
  ["work_p99_ms", "work p99", "ms"], ["work_max_ms", "work max", "ms"],
  ["missed", "missed deadlines", ""], ["skipped", "skipped periods", ""],
  ["periods", "periods measured", ""], ["window", "stats window (periods)", ""],
  ["fifo", "SCHED_FIFO", ""], ["cpu", "cpu", ""], ["pace", "pace (× real time)", ""],
  ["dropped_messages", "dropped messages", ""],
];

export class RigView {
  constructor() {
    on("rig", (rig) => this.render(rig));
    on("estop-changed", () => this.loadEvents());
    $("#tuning-method").addEventListener("change", () => this.loadTuning());
    this.loadTuning();
    this.editor = new RigEditor();  // the rig configuration form (rig_edit.js)
    this.interlocks = new InterlocksPanel();  // limits, readings, trips (interlocks.js)
    this.initViewer();
  }

  /**
   * The 3D view in the live view's side column: shown by default; hidden, it is unloaded
   * (about:blank), so its WebGL rendering costs nothing. The choice is remembered; the URL
   * parameter view3d=0/1 overrides it for the page's life.
   */
  initViewer() {
    const param = new URLSearchParams(location.search).get("view3d");
    let shown = localStorage.getItem("tribo.view3d") !== "off";
    if (param === "0" || param === "1") shown = param === "1";
    this.forwardEscape($("#rig-view"));
    this.setViewer(shown, false);
    $("#rig-view-toggle").addEventListener("click", () => this.setViewer(!this.viewerShown, true));
  }

  /**
   * After a click or drag in the 3D view the keyboard focus is in its iframe, whose keys
   * the dashboard does not see: Escape there is passed on, so it still stops the rig.
   * (The view is same-origin, so its document can be watched.)
   */
  forwardEscape(frame) {
    const watch = () => {
      let doc = null;
      try { doc = frame.contentDocument; } catch { return; }
      if (!doc || doc.triboEscape) return;
      doc.triboEscape = true;
      doc.addEventListener("keydown", (e) => {
        if (e.key !== "Escape" || e.repeat) return;
        e.preventDefault();
        document.dispatchEvent(new KeyboardEvent("keydown", {key: "Escape", bubbles: true}));
      }, true);
    };
    frame.addEventListener("load", watch);
    watch();  // in case it has loaded already
  }

  setViewer(shown, remember) {
    this.viewerShown = shown;
    const frame = $("#rig-view");
    const card = frame.closest(".rig-3d");
    card.dataset.shown = String(shown);
    $(".rig-view-host", card).hidden = !shown;
    const button = $("#rig-view-toggle");
    button.textContent = shown ? "Hide" : "Show";
    button.setAttribute("aria-pressed", String(shown));
    if (shown && frame.getAttribute("src") !== "/viser/") frame.setAttribute("src", "/viser/");
    if (!shown && frame.getAttribute("src") !== "about:blank") frame.setAttribute("src", "about:blank");
    if (remember) localStorage.setItem("tribo.view3d", shown ? "on" : "off");
    if (shown) this.checkViewer();
  }

  /** The iframe stays; a note covers it while /viser/ does not answer. */
  async checkViewer() {
    if (!this.viewerShown) return;
    let status = 0;
    try {  // the status only, not viser's whole client
      status = (await fetch("/viser/", {method: "HEAD", cache: "no-store"})).status;
    } catch { status = 0; }
    const note = $("#rig-view-note");
    note.hidden = status >= 200 && status < 400;
    note.textContent = `3D view not available yet: /viser/ answered ${status || "nothing"}`;
    if (!note.hidden) {
      clearTimeout(this._viewerTimer);
      this._viewerTimer = setTimeout(() => this.checkViewer(), 10000);
    } else if (this._viewerDown) {
      $("#rig-view").src = "/viser/";
    }
    this._viewerDown = !note.hidden;
  }

  enter() {
    this.editor.enter();
    this.interlocks.enter();
    this.loadTuning();
    this.loadEvents();
  }

  /** The latest few console events (E-STOPs, resets, control process exits), newest first. */
  async loadEvents() {
    if ($("#view-rig").hidden) return;
    let page;
    try {
      page = await get(`/api/events?limit=${EVENTS_SHOWN}`);
    } catch (err) {
      $("#console-events").replaceChildren(el("tr", {}, el("td", {class: "error"}, `events: ${err.message}`)));
      return;
    }
    $("#events-count").textContent = `${page.total} in all`;
    $("#console-events").replaceChildren(...(page.items.length ? page.items.map((e) => el("tr", {
      dataset: {eventId: e.id, kind: e.kind}, class: ["estop", "interlock", "control_exit"].includes(e.kind) ? "tripped" : ""},
    el("td", {class: "num"}, dateTime(e.at)), el("td", {}, e.kind), el("td", {title: e.message}, e.message)))
      : [el("tr", {}, el("td", {class: "muted"}, "no events yet"))]));
  }

  async loadTuning() {
    const table = $("#tuning");
    try {
      const t = await get(`/api/tuning?method=${$("#tuning-method").value}`);
      table.replaceChildren(...TUNING.map(([k, sym, what, unit, long]) => el("tr", {title: long},
        el("th", {}, el("b", {}, sym), " ", el("span", {class: "muted"}, what)),
        el("td", {class: "v", dataset: {tuning: k}}, fmt(t[k], 5)), el("td", {class: "u"}, unit))));
    } catch (err) {
      table.replaceChildren(el("tr", {}, el("td", {class: "error"}, `no tuning: ${err.message}`)));
    }
  }

  render(rig) {
    const s = rig.sample || {};
    const e = rig.estop || {};
    const sample = (label, col) => row(label, fixed(s[col], decimalsOf(col)), unitOf(col), col, "sample");
    $("#rig-state").replaceChildren(
      row("control state", rig.control_state, "", "control_state"),
      row("active run", rig.active_run_id ?? "none", "", "active_run_id"),
      row("starting run", rig.starting_run_id ?? "none", "", "starting_run_id"),
      row("current step", stepText(rig), "", "current_step"),
      el("tr", {class: e.latched ? "tripped" : ""}, el("th", {}, "latch"),
        el("td", {class: "v", dataset: {rig: "estop"}, colspan: 2}, e.latched
          ? `${e.reason} since ${dateTime(e.since)}${e.resettable ? " (resettable)"
            : ` (not resettable yet: ${e.reset_refusal || "the rig is not in its safe state"})`}` : "clear")),
      el("tr", {class: rig.interlock ? "tripped" : ""}, el("th", {}, "interlock"),
        el("td", {class: "v", dataset: {rig: "interlock"}, colspan: 2}, rig.interlock || "clear")),
      el("tr", {class: rig.control_process_last_exit ? "tripped" : ""},
        el("th", {}, "control process restarts"),
        el("td", {class: "v", dataset: {rig: "control_process_restarts"}, colspan: 2},
          restarts(rig.control_process_restarts, rig.control_process_last_exit))),
      sample("normal force", "normal_force_n"),
      sample("disk speed", "disk_speed_rpm"),
      sample("carrier position", "carrier_position_mm"));
    const t = rig.loop_timing || {};
    $("#loop-timing").replaceChildren(...TIMING.filter(([k]) => k in t).map(([k, label, unit]) =>
      row(label, typeof t[k] === "boolean" ? (t[k] ? "yes" : "no") : fmt(t[k], 4), unit, k, "timing")));
    this.editor.rigChanged(rig);
    this.loadEvents();  // polled with the rig (loadEvents skips a hidden tab)
  }
}

/** The active run's step as people count it (from 1; the API's index is zero-based), or
 * "–" with no run. */
function stepText(rig) {
  const index = stepIndexOf(rig);
  if (index === null || index === undefined || rig.active_run_id === null) return "–";
  const run = state.run && state.run.id === rig.active_run_id ? state.run : null;
  const steps = run ? run.recipe_snapshot.steps : null;
  return stepLabel(index, steps ? steps.length : null,
    steps?.[index]?.type ?? (state.currentStep === index ? state.stepType : null));
}

/** "0", or the count with the last unasked exit's reason and time. */
function restarts(count, last) {
  if (!last) return String(count ?? 0);
  return `${count} (last: ${last.reason}, ${dateTime(last.at)})`;
}

function row(label, value, unit, key, kind = "rig") {
  return el("tr", {}, el("th", {}, label),
    el("td", {class: "v", dataset: key ? {[kind]: key} : {}}, String(value)), el("td", {class: "u"}, unit));
}


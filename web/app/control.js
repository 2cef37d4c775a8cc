// Run control: the header's run/step/progress indicator, queueing, the queue, abort, the
// emergency stop (button and Escape) and the latch, an E-STOP's or an interlock trip's:
// while the server holds it, a banner on every tab says so (for a trip: which interlock,
// what it measured, what the safe stop did, what to do), queueing is disabled, and only an
// explicit Reset releases it. The header's interlock pill names the interlock tripped.

import { del, firstError, get, post } from "./api.js";
import { applyRoles, can, gate, needsText } from "./auth.js";
import { $, $$, clock, duration, el, emit, message, on, short, splitUnit } from "./util.js";
import { stats } from "./live.js";

const POLL_MS = 1000;
const QUEUE_LIMIT = 500;  // the API's largest page: the queue shown in one
const NOT_LATCHED = {latched: false, reason: null, since: null, run_id: null, resettable: false};

export const state = {
  activeRunId: null,   // from the live status frames, confirmed by the API
  run: null,           // GET /api/runs/{active}
  currentStep: null,
  stepType: null,
  queued: [],
  interlock: null,     // the trip's reason, as the run's reason says it (GET /api/rig)
  trip: null,          // the trip the latch holds for (the status frames' `trip`)
  tripped: [],         // the interlocks tripped since the last reset (`tripped`)
  stepLog: [],         // every step change seen: {run_id, step, step_type, at_ms}
  pace: 1,             // the loop's pace factor; null in fast pace
  controlState: "idle",  // idle | running | stopping (the control process's engine)
  estop: NOT_LATCHED,  // GET /api/estop's shape, from the status frames and the polls
  recipes: [],         // GET /api/recipes (for the queue picker)
  polls: 0,            // polls answered (tests wait for the next one)
};

export class RunControl {
  constructor() {
    window.tribo.state = state;
    window.tribo.estop = {count: 0, last: null};
    on("status", (s) => this.onStatus(s));
    on("recipes-changed", () => this.loadRecipes());
    $("#rc-queue-saved").addEventListener("click", () => this.queueSaved());
    $("#rc-queue-paste").addEventListener("click", () => this.queuePasted());
    $("#rc-abort").addEventListener("click", () => this.abort());
    $("#estop").addEventListener("click", () => this.estop("button"));
    $("#estop-reset").addEventListener("click", () => this.resetEstop());
    $("#rc-recipe").addEventListener("change", () => this.renderQueueButtons());
    this._estopAt = -Infinity;  // when the latch state shown was obtained
    this._releasedSince = null;  // `since` of the latch this page reset
    document.addEventListener("keydown", (e) => {
      if (e.key === "Escape" && !e.repeat) {
        e.preventDefault();
        this.estop("Esc key");
      }
    }, true);
    this.loadRecipes();
    this.poll();
    setInterval(() => this.poll(), POLL_MS);
    setInterval(() => this.renderProgress(), 250);
  }

  // --- live status -------------------------------------------------------------------------
  onStatus(s) {
    const changed = s.active_run_id !== state.activeRunId || s.current_step !== state.currentStep;
    state.activeRunId = s.active_run_id;
    state.currentStep = s.current_step;
    state.stepType = s.step_type;
    state.queued = s.queued || [];
    state.interlock = s.interlock;
    if (s.control_state) state.controlState = s.control_state;
    this.applyEstop(s.estop, performance.now(), {trip: s.trip ?? null, tripped: s.tripped || []});
    if (changed && s.active_run_id !== null) {
      state.stepLog.push({run_id: s.active_run_id, step: s.current_step, step_type: s.step_type,
        at_ms: performance.now()});
    }
    if (s.active_run_id === null) state.run = null;
    this.renderHeader();
    this.renderActive();
    if (changed) this.poll();
  }

  async poll() {
    const asked = performance.now();
    try {
      const [queued, rig] = await Promise.all([get(`/api/runs?status=queued&limit=${QUEUE_LIMIT}`),
        this._rigDue() ? get("/api/rig") : Promise.resolve(null)]);
      this.renderQueue(queued);
      if (rig) {
        state.interlock = rig.interlock;
        state.controlState = rig.control_state;
        // "5.0", "1.0" or "fast" (unpaced: no wall-time estimate)
        const pace = Number(rig.loop_timing?.pace);
        state.pace = Number.isFinite(pace) && pace > 0 ? pace : rig.loop_timing?.pace === "fast" ? null : 1;
        window.tribo.pace = state.pace;
        this.applyEstop(rig.estop, asked);
        const rigKey = JSON.stringify(rig.rig);
        if (this._rigKey !== undefined && rigKey !== this._rigKey) this.loadRecipes();  // validity may differ
        this._rigKey = rigKey;
        this.showModel(rig);
        emit("rig", rig);
      }
      const id = state.activeRunId;
      state.run = id !== null ? await get(`/api/runs/${id}`) : null;
      if (state.run && state.run.status !== "running") state.run = null;
    } catch (err) {
      message(`API: ${err.message}`, "error");
    }
    state.polls += 1;
    this.renderHeader();
    this.renderActive();
  }

  _rigDue() {
    const now = performance.now();
    const every = document.getElementById("view-rig").hidden ? 3000 : 900;
    if (this._rigAt && now - this._rigAt < every) return false;
    this._rigAt = now;
    return true;
  }

  // --- header ------------------------------------------------------------------------------
  renderHeader() {
    const run = state.run;
    const active = state.activeRunId;
    const ind = $("#run-indicator");
    ind.dataset.state = active !== null ? "running" : "idle";
    ind.dataset.control = state.controlState;
    $("#hdr-run").textContent = active !== null ? `run ${active}${run ? ` · ${run.recipe_name}` : ""}` : "idle";
    const step = $("#hdr-step");
    if (active !== null && state.currentStep !== null) {
      const total = run ? run.recipe_snapshot.steps.length : null;
      step.textContent = `step ${state.currentStep + 1}${total ? `/${total}` : ""} · ${state.stepType || "…"}`;
      step.dataset.stepType = state.stepType || "";
      step.dataset.stepIndex = String(state.currentStep);
    } else {
      step.textContent = "no run active";
      step.dataset.stepType = "";
      step.dataset.stepIndex = "";
    }
    this.renderPill();
    $("#hdr-queue").textContent = `queue: ${state.queued.length}`;
    this.renderProgress();
  }

  /** "interlock: clear", or "interlock: NAME tripped" until the reset. */
  renderPill() {
    const name = trippedName();
    const il = $("#hdr-interlock");
    il.dataset.state = name ? "tripped" : "clear";
    il.dataset.interlock = name || "";
    il.textContent = name ? `interlock: ${name} tripped` : "interlock: clear";
    il.title = name ? state.interlock || state.estop.reason || il.textContent
      : "no interlock has tripped since the last reset";
  }

  /** Progress and time left: from the live sample time when it is the active run's. */
  renderProgress() {
    const run = state.run;
    let progress = null;
    let left = null;
    if (run && state.activeRunId === run.id) {
      const est = run.estimated_duration_s;
      const t = stats.lastRunId === run.id ? stats.lastT : null;
      progress = t !== null && est > 0 ? Math.min(1, t / est) : run.progress;
      if (progress !== null && est > 0) left = Math.max(0, est * (1 - progress));  // est: may be null
    }
    $("#hdr-progress-bar").style.width = `${((progress || 0) * 100).toFixed(1)}%`;
    const p = $("#hdr-progress");
    p.textContent = progress === null ? "–" : `${(progress * 100).toFixed(0)} %`;
    p.dataset.progress = progress === null ? "" : progress.toFixed(4);
    const eta = $("#hdr-eta");
    if (left === null) {
      eta.textContent = "–";
    } else {
      const wall = state.pace && state.pace !== 1 ? ` · ${duration(left / state.pace)} wall` : "";
      eta.textContent = `${duration(left)} left${wall}`;
      eta.title = `estimated time left: ${left.toFixed(1)} s of rig time${wall ? `, ${(left / state.pace).toFixed(1)} s of wall time at pace ×${state.pace}` : ""}`;
    }
    eta.dataset.leftS = left === null ? "" : left.toFixed(2);
  }

  // --- active run and queue ---------------------------------------------------------------
  renderActive() {
    const run = state.run;
    const info = $("#active-info");
    const list = $("#active-steps");
    gate($("#rc-abort"), !run);
    if (!run) {
      info.textContent = state.activeRunId !== null ? `run ${state.activeRunId} starting…` : "no run active";
      info.className = "muted";
      list.replaceChildren();
      return;
    }
    info.className = "";
    info.replaceChildren(el("b", {}, `#${run.id} ${run.recipe_name}`),
      ` · seed ${run.seed} · started ${clock(run.started_at)} · est. ${duration(run.estimated_duration_s)}`);
    const steps = run.recipe_snapshot.steps;
    const current = state.currentStep;
    list.replaceChildren(...steps.map((s, i) => el("li", {
      class: i < current ? "done" : i === current ? "current" : "",
      dataset: {index: i, type: s.type}}, el("span", {class: "idx"}, i < current ? "✓" : i + 1), s.type, " ",
      el("span", {class: "muted"}, stepSummary(s)))));
  }

  /** page: GET /api/runs?status=queued (newest first); shown in the order they will run. */
  renderQueue(page) {
    const runs = page.items.slice().sort((a, b) => (a.queue_position ?? a.id) - (b.queue_position ?? b.id) || a.id - b.id);
    state.queued = runs.map((r) => r.id);
    $("#hdr-queue").textContent = `queue: ${page.total}`;
    // rebuild only when the queue changed: a rebuild under the pointer loses the click
    const key = JSON.stringify([page.total, runs.map((r) => [r.id, r.recipe_name, r.estimated_duration_s])]);
    if (key === this._queueKey) return;
    this._queueKey = key;
    const table = $("#queue");
    if (!runs.length) {
      table.replaceChildren(el("tr", {}, el("td", {class: "muted"}, "queue empty")));
      return;
    }
    const more = page.total - runs.length;
    table.replaceChildren(el("tr", {}, el("th", {}, "#"), el("th", {}, "recipe"), el("th", {}, "est."), el("th")),
      ...runs.map((r) => el("tr", {dataset: {runId: r.id}},
        el("td", {}, r.id), el("td", {}, r.recipe_name), el("td", {class: "num"}, duration(r.estimated_duration_s)),
        el("td", {}, el("button", {type: "button", class: "small", dataset: {cancel: r.id, needs: "operator"},
          onclick: () => this.cancel(r.id)}, "Cancel")))),
      more > 0 ? el("tr", {}, el("td", {colspan: 4, class: "muted"}, `+ ${more} more (see Runs)`)) : null);
    applyRoles(table);
  }

  /** The picker: a saved recipe the current rig refuses is shown, with why, but not offered. */
  async loadRecipes() {
    try {
      const recipes = await get("/api/recipes");
      state.recipes = recipes;
      const select = $("#rc-recipe");
      const keep = select.value;
      select.replaceChildren(...(recipes.length ? recipes.map((r) => el("option", {
        value: r.id, disabled: !r.valid, title: r.valid ? "" : `not valid on this rig: ${firstError(r)}`,
        dataset: {valid: String(r.valid)}},
      r.valid ? `${r.name} (${duration(r.estimated_duration_s)})` : `${r.name} — invalid: ${firstError(r)}`))
        : [el("option", {value: ""}, "no saved recipes")]));
      const valid = recipes.filter((r) => r.valid);
      if (keep && valid.some((r) => String(r.id) === keep)) select.value = keep;
      else if (valid.length) select.value = String(valid[0].id);
      this.renderQueueButtons();
    } catch (err) {
      message(`recipes: ${err.message}`, "error");
    }
  }

  selectedRecipe() {
    const id = Number($("#rc-recipe").value);
    return state.recipes.find((r) => r.id === id) || null;
  }

  /** The header says which model tunes the runs: nominal (not commissioned) or a version. */
  showModel(rig) {
    const pill = $("#hdr-model");
    pill.dataset.source = rig.model_source || "";
    pill.textContent = rig.model_source === "nominal" ? "model: nominal (not commissioned)"
      : `model: version ${rig.model_version_id}`;
  }

  // --- the emergency-stop latch -------------------------------------------------------
  /**
   * Show the latch state `e`, obtained at `at` (performance.now() when it was asked for or
   * arrived), with the trip it came with (`interlocks`: {trip, tripped} of a status frame;
   * undefined: a report that does not say, the trip shown is kept while latched): a report
   * older than the one shown is dropped, and so is one that still shows the latch this page
   * has just reset (a frame or poll on its way before the reset).
   */
  applyEstop(e, at, interlocks) {
    if (!e || at < this._estopAt) return;
    if (e.latched && e.since && e.since === this._releasedSince) return;
    this._estopAt = at;
    state.estop = e;
    if (interlocks) {
      state.trip = interlocks.trip;
      state.tripped = interlocks.tripped;
    } else if (!e.latched) {
      state.trip = null;
      state.tripped = [];
    }
    this.renderLatch();
  }

  renderLatch() {
    const e = state.estop;
    const banner = $("#estop-banner");
    banner.hidden = !e.latched;
    document.body.dataset.latched = String(e.latched);
    banner.dataset.resettable = String(!!e.resettable);
    const trip = e.latched ? state.trip : null;
    const interlock = latchInterlock(e.reason);
    banner.dataset.kind = e.latched && interlock ? "interlock" : "estop";
    banner.dataset.interlock = trip?.name || interlock || "";
    $("#trip-detail").hidden = !trip;
    banner.dataset.detail = String(!!trip);
    if (e.latched) {
      const run = e.run_id !== null && e.run_id !== undefined ? ` · run ${e.run_id} stopped` : "";
      const since = e.since ? clock(e.since) : "–";
      $("#estop-banner-text").textContent = interlock
        ? `INTERLOCK TRIP LATCHED since ${since} — ${trip && trip.name === interlock ? trip.title : e.reason}${run}`
        : `EMERGENCY STOP LATCHED since ${since} — ${e.reason || "emergency stop"}${run}`;
      if (trip) {
        $("#trip-title").textContent = trip.name === interlock ? `${trip.title}:`
          : `${trip.title} (tripped in the safe stop):`;
        $("#trip-message").textContent = trip.message;
        const values = valuesText(trip.values);
        $("#trip-values").textContent = values ? `(${values})` : "";
        $("#trip-safe").textContent = trip.untrusted?.length
          ? `${trip.safe_path} (without the ${trip.untrusted.join(", ").replaceAll("_", " ")}: no longer trusted)`
          : trip.safe_path;
        $("#trip-todo").textContent = trip.what_to_do;
      }
      $("#estop-banner-state").textContent = e.resettable
        ? "the rig is in its safe state: Reset releases the latch (it starts nothing)"
        : state.controlState === "stopping"
          ? "safe stop in progress: lifting the specimen, stopping the disk…"
          : "waiting for the rig's safe state (specimen lifted, disk stopped)…";
    }
    const off = !e.latched || !e.resettable || this._resetting === true;
    gate($("#estop-reset"), off, off && e.latched && !this._resetting
      ? "not yet: the rig is not in its safe state" : "release the latch (starts nothing)");
    this.renderQueueButtons();
    this.renderPill();
    this.fitBanner();
  }

  /** The views move down by the banner's height (a trip's takes more than a line). */
  fitBanner() {
    const banner = $("#estop-banner");
    if (!this._bannerObserver && window.ResizeObserver) {
      this._bannerObserver = new ResizeObserver(() => this.fitBanner());
      this._bannerObserver.observe(banner);
    }
    if (!banner.hidden) document.body.style.setProperty("--latch-h", `${banner.offsetHeight}px`);
  }

  /** Queueing: not while latched (the server answers 409), not an invalid saved recipe. */
  renderQueueButtons() {
    const latched = state.estop.latched;
    const what = latchInterlock(state.estop.reason) ? "the interlock trip" : "the emergency stop";
    $("#rc-latched").hidden = !latched;
    if (latched) $("#rc-latched").textContent = `queueing is disabled while ${what} is latched: reset it first`;
    for (const b of $$("[data-queue]")) {
      gate(b, latched, latched ? `${what} is latched: reset it before queueing runs` : "");
    }
    const saved = $("#rc-queue-saved");
    const recipe = this.selectedRecipe();
    if (!latched && (!recipe || !recipe.valid)) {
      gate(saved, true, recipe ? `not valid on this rig: ${firstError(recipe)}` : "no valid saved recipe selected");
    }
  }

  /** The explicit reset (the button, enabled once the server says the rig is safe). */
  async resetEstop() {
    const box = $("#estop-result");
    const at = new Date().toLocaleTimeString([], {hour12: false});
    const since = state.estop.since;
    this._resetting = true;
    this.renderLatch();
    try {
      const e = await post("/api/estop/reset");
      this._releasedSince = since;
      box.dataset.state = "reset";
      box.textContent = `E-STOP reset ${at}: latch released`;
      message("emergency stop reset: runs can be queued again");
      this._resetting = false;
      this.applyEstop(e, performance.now());
    } catch (err) {
      // 409: the server's reason (the safe stop still running, or nothing latched)
      box.dataset.state = "reset-refused";
      box.textContent = `E-STOP reset ${at}: refused: ${err.message}`;
      message(`reset refused: ${err.message}`, "error");
      this._resetting = false;
      this.renderLatch();
    }
    emit("estop-changed");
    this.poll();
  }

  // --- commands -----------------------------------------------------------------------------
  _seed() {
    const seed = Number($("#rc-seed").value || 0);
    return Number.isInteger(seed) && seed >= 0 ? seed : 0;
  }

  async queue(body, what) {
    const result = $("#rc-result");
    try {
      const run = await post("/api/runs", {...body, seed: this._seed()});
      result.textContent = `queued run ${run.id}`;
      result.dataset.kind = "ok";
      result.dataset.runId = run.id;
      message(`queued run ${run.id} (${run.recipe_name}${what})`);
      this.poll();
      return run;
    } catch (err) {
      result.textContent = err.message;
      result.dataset.kind = "error";
      return null;
    }
  }

  queueSaved() {
    const recipe = this.selectedRecipe();
    if (!recipe || !recipe.valid) {
      $("#rc-result").textContent = recipe ? `recipe not valid: ${firstError(recipe)}` : "no saved recipe selected";
      $("#rc-result").dataset.kind = "error";
      return null;
    }
    return this.queue({recipe_id: recipe.id}, ", saved");
  }

  queuePasted() {
    let recipe;
    try {
      recipe = JSON.parse($("#rc-paste").value);
    } catch (err) {
      $("#rc-result").textContent = `not valid JSON: ${err.message}`;
      $("#rc-result").dataset.kind = "error";
      return null;
    }
    return this.queue({recipe}, ", pasted");
  }

  async cancel(id) {
    try {
      await del(`/api/runs/${id}`);
      message(`run ${id} cancelled`);
    } catch (err) {
      message(`cancel run ${id}: ${err.message}`, "error");
    }
    this.poll();
  }

  /** Abort asks first (a slip of the mouse must not end a long test); the E-STOP never does. */
  async abort() {
    const id = state.run?.id;
    if (id === undefined) return;
    if (!confirm(`Abort run ${id}? It stops into the safe stop (specimen lifted, disk `
      + "stopped); its data so far is kept.")) return;
    try {
      await post(`/api/runs/${id}/abort`);
      message(`abort sent to run ${id}`);
      this._watchEnd(id, (r) => message(`run ${id} ${r.status}${r.reason ? `: ${r.reason}` : ""}`));
    } catch (err) {
      message(`abort run ${id}: ${err.message}`, "error");
    }
  }

  async estop(source) {
    const box = $("#estop-result");
    const active = state.activeRunId;
    const at = new Date().toLocaleTimeString([], {hour12: false});
    if (!can("operator")) {  // the console would refuse it: say so at once, and what is left
      box.dataset.state = "error";
      box.textContent = `E-STOP (${source}) ${at}: not sent: ${needsText("operator")}; use the hardware emergency stop`;
      return;
    }
    window.tribo.estop.count += 1;
    document.body.classList.add("estopped");
    setTimeout(() => document.body.classList.remove("estopped"), 1500);
    box.dataset.state = "sent";
    box.textContent = `E-STOP (${source}) ${at}: sent…`;
    try {
      const res = await post("/api/estop");
      // latched now (the server says so); its time and reason come with the next report
      const asked = performance.now();
      const shown = state.estop.latched ? state.estop
        : {...NOT_LATCHED, reason: "emergency stop", run_id: res.stopping_run_id};
      this.applyEstop({...shown, latched: true, resettable: false}, asked);
      get("/api/estop").then((e) => this.applyEstop(e, asked), () => {});
      emit("estop-changed");
      const cleared = res.cleared_runs.length ? `; queue cleared (runs ${res.cleared_runs.join(", ")})` : "";
      const last = {source, at, active_run_id: active, cleared_runs: res.cleared_runs, run_status: null};
      window.tribo.estop.last = last;
      box.dataset.state = "accepted";
      if (active === null) {
        box.textContent = `E-STOP (${source}) ${at}: accepted, no run was active${cleared}`;
      } else {
        box.textContent = `E-STOP (${source}) ${at}: accepted, stopping run ${active}${cleared}`;
        this._watchEnd(active, (run) => {
          last.run_status = run.status;
          box.dataset.state = run.status;
          box.dataset.runId = run.id;
          box.textContent = `E-STOP (${source}) ${at}: run ${run.id} ${run.status}${cleared}`;
        });
      }
      this.poll();
    } catch (err) {
      box.dataset.state = "error";
      box.textContent = `E-STOP (${source}) ${at}: FAILED: ${err.message}`;
    }
  }

  /** Poll a run until it has ended, then call done(run). */
  _watchEnd(id, done) {
    const started = performance.now();
    const check = async () => {
      try {
        const run = await get(`/api/runs/${id}`);
        if (!["running", "queued"].includes(run.status)) {
          done(run);
          emit("runs-changed");
          return;
        }
      } catch { /* retry */ }
      if (performance.now() - started < 60000) setTimeout(check, 250);
    };
    check();
  }
}

/** The interlock a latch reason names ("interlock trip (NAME)"), or null. */
export function latchInterlock(reason) {
  const m = /^interlock trip \((\w+)\)$/.exec(reason || "");
  return m ? m[1] : null;
}

/** The interlock tripped since the last reset: the trip's, else the latch's, else the one
 * the run's reason names (a poll before the first status frame). */
function trippedName() {
  if (state.trip) return state.trip.name;
  if (state.tripped.length) return state.tripped[0];
  const latched = state.estop.latched ? latchInterlock(state.estop.reason) : null;
  if (latched) return latched;
  const m = /^interlock (\w+):/.exec(state.interlock || "");
  return m ? m[1] : null;
}

/** A trip's values as the operator reads them: "raw 2000 N · saturation 1990 N". */
export function valuesText(values) {
  return Object.entries(values || {}).map(([key, v]) => {
    const [label, unit] = splitUnit(key);
    if (typeof v !== "number") return `${label} ${v ?? "–"}`;
    return `${label} ${short(v)}${unit ? ` ${unit}` : ""}`;
  }).join(" · ");
}

export function stepSummary(s) {
  const parts = [];
  const unit = {force_n: "N", duration_s: "s", rpm: "rpm", ramp_s: "s ramp", mean_rpm: "rpm mean",
    amplitude_rpm: "rpm amp.", frequency_hz: "Hz", periods: "periods", revolutions: "rev",
    lowering_speed_rpm: "rpm lowering"};
  for (const [k, u] of Object.entries(unit)) {
    if (s[k] !== undefined && s[k] !== null && !(k === "ramp_s" && !s[k])) parts.push(`${s[k]} ${u}`);
  }
  if (s.stribeck) parts.push("Stribeck");
  return parts.join(", ");
}

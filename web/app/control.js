// Run control: the header's run/step/progress indicator, queueing, the queue, abort, the
// emergency stop (button and Escape) and the latch, an E-STOP's or an interlock trip's:
// while the server holds it, a banner on every tab says so (for a trip: which interlock,
// what it measured, what the safe stop did, what to do), queueing is disabled, and only an
// explicit Reset releases it. The header's interlock pill names the interlock tripped.

import { del, firstError, get, locKey, post } from "./api.js";
import { applyRoles, gate } from "./auth.js";
import { $, $$, dateTime, duration, el, emit, message, now, on, short, splitUnit } from "./util.js";
import { stats } from "./live.js";
import { SAFE_STOP, recipeSchema, stepTypeLabel } from "./schema.js";

const POLL_MS = 1000;
const QUEUE_LIMIT = 500;  // the API's largest page: the queue shown in one
const RUN_EVENTS_SHOWN = 6;
const NOT_LATCHED = {latched: false, reason: null, since: null, run_id: null, resettable: false,
  reset_refusal: null};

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
  runEvents: null,     // {id, events}: GET /api/runs/{id}/events of the active run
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
    $("#rc-test").addEventListener("input", () => countTestFields());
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
    const step = stepIndexOf(s);
    const changed = s.active_run_id !== state.activeRunId || step !== state.currentStep;
    state.activeRunId = s.active_run_id;
    state.currentStep = step;
    state.stepType = s.step_type;
    state.queued = s.queued || [];
    state.interlock = s.interlock;
    if (s.control_state) state.controlState = s.control_state;
    this.applyEstop(s.estop, performance.now(), {trip: s.trip ?? null, tripped: s.tripped || []});
    if (changed && s.active_run_id !== null) {
      state.stepLog.push({run_id: s.active_run_id, step, step_type: s.step_type,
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
      // the recipe schema (once) brings the step types' labels; without it, the types
      const [queued, rig] = await Promise.all([get(`/api/runs?status=queued&limit=${QUEUE_LIMIT}`),
        this._rigDue() ? get("/api/rig") : Promise.resolve(null), recipeSchema().catch(() => null)]);
      this.renderQueue(queued);
      if (rig) {
        state.interlock = rig.interlock;
        state.controlState = rig.control_state;
        // "5.0", "1.0" or "fast" (unpaced: no wall-time estimate)
        const pace = Number(rig.loop_timing?.pace);
        state.pace = Number.isFinite(pace) && pace > 0 ? pace : rig.loop_timing?.pace === "fast" ? null : 1;
        window.tribo.pace = state.pace;
        this.applyEstop(rig.estop, asked);
        showLink(rig.loop_timing?.io);
        const rigKey = JSON.stringify(rig.rig);
        if (this._rigKey !== undefined && rigKey !== this._rigKey) this.loadRecipes();  // validity may differ
        this._rigKey = rigKey;
        this.showModel(rig);
        emit("rig", rig);
      }
      const id = state.activeRunId;
      state.run = id !== null ? await get(`/api/runs/${id}`) : null;
      if (state.run && state.run.status !== "running") state.run = null;
      if (state.run) await this.loadRunEvents(state.run.id);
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
      // people count steps from 1; the API's index is zero-based (the safe stop: the index
      // after the last step)
      step.textContent = stepLabel(state.currentStep, total, state.stepType);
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
      $("#active-events").replaceChildren();
      return;
    }
    info.className = "";
    info.replaceChildren(el("b", {}, `#${run.id} ${run.recipe_name}`),
      ` · seed ${run.seed} · started ${dateTime(run.started_at)} · est. ${duration(run.estimated_duration_s)}`);
    const steps = run.recipe_snapshot.steps;
    const current = state.currentStep;
    list.replaceChildren(...steps.map((s, i) => el("li", {
      class: i < current ? "done" : i === current ? "current" : "",
      dataset: {index: i, type: s.type}}, el("span", {class: "idx"}, i + 1),
    el("span", {class: "mark", title: i < current ? "done" : ""}, i < current ? "✓" : ""), s.type, " ",
    el("span", {class: "muted"}, stepSummary(s)))));
    this.renderRunEvents();
  }

  /** The active run's events (GET /api/runs/{id}/events), read on each poll while it runs. */
  async loadRunEvents(id) {
    try {
      const events = await get(`/api/runs/${id}/events`);
      if (state.run?.id === id) state.runEvents = {id, events};
    } catch { /* the next poll reads them again */ }
  }

  /** The last few events of the active run: time in the run, then what happened, the step
   * counted from 1 as everywhere a person reads it. */
  renderRunEvents() {
    const run = state.run;
    const list = $("#active-events");
    const events = run && state.runEvents?.id === run.id ? state.runEvents.events : [];
    const shown = events.slice(-RUN_EVENTS_SHOWN);
    const key = JSON.stringify([run?.id, events.length]);
    if (key === this._eventsKey) return;
    this._eventsKey = key;
    list.replaceChildren(...shown.map((e) => el("li", {dataset: {kind: e.kind, stepIndex: eventStep(e) ?? ""},
      title: e.message},
    el("span", {class: "num muted"}, `${e.t_s.toFixed(2)} s`), " ", eventText(e, run.recipe_snapshot.steps))));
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
      const since = e.since ? dateTime(e.since) : "–";
      $("#estop-banner-text").textContent = interlock
        ? `INTERLOCK TRIP LATCHED since ${since} — ${trip && trip.name === interlock ? trip.title : e.reason}${run}`
        : `EMERGENCY STOP LATCHED since ${since} — ${e.reason || "emergency stop"}${run}`;
      if (trip) {
        $("#trip-title").textContent = trip.name === interlock ? `${trip.title}:`
          : `${trip.title} (tripped in the ${stepTypeLabel(SAFE_STOP)}):`;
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
          ? `${stepTypeLabel(SAFE_STOP)} in progress: lifting the specimen, stopping the disk…`
          : "waiting for the rig's safe state (specimen lifted, disk stopped)…";
    }
    const off = !e.latched || !e.resettable || this._resetting === true;
    // disabled: the server's own reason (what a reset would be refused with now)
    gate($("#estop-reset"), off, off && e.latched && !this._resetting
      ? `not yet: ${e.reset_refusal || "the rig is not in its safe state"}`
      : "release the latch (starts nothing)");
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
    const at = now();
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
    const test = testMetadata();
    if (test === null) {
      result.textContent = "test metadata: see the marked fields";
      result.dataset.kind = "error";
      return null;
    }
    try {
      const run = await post("/api/runs", {...body, ...(test ? {test} : {}), seed: this._seed()});
      showTestErrors([]);
      result.textContent = `queued run ${run.id}`;
      result.dataset.kind = "ok";
      result.dataset.runId = run.id;
      message(`queued run ${run.id} (${run.recipe_name}${what})`);
      this.poll();
      return run;
    } catch (err) {
      // a 422 of the test metadata at the field its loc names; the recipe's in the line
      const loc = (e) => (e.loc?.[0] === "body" ? e.loc.slice(1) : e.loc || []);
      const mine = err.errors?.filter((e) => loc(e)[0] === "test") || [];
      showTestErrors(mine.map((e) => ({...e, loc: loc(e).slice(1)})));
      const others = err.errors?.filter((e) => loc(e)[0] !== "test") || [];
      result.textContent = mine.length && !others.length
        ? `test metadata: ${mine.length} error${mine.length > 1 ? "s" : ""}, see the marked fields`
        : err.message;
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
    if (!confirm(`Abort run ${id}? It stops into the ${stepTypeLabel(SAFE_STOP)} (specimen lifted, disk `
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
    const at = now();
    // every signed-in role may stop: stopping is always safe (the reset stays an operator's)
    window.tribo.estop.count += 1;
    document.body.classList.add("estopped");
    setTimeout(() => document.body.classList.remove("estopped"), 1500);
    box.dataset.state = "sent";
    box.textContent = `E-STOP (${source}) ${at}: sent…`;
    const queuedAtPress = [...state.queued];
    try {
      const res = await post("/api/estop");
      // latched now (the server says so); its time and reason come with the next report
      const asked = performance.now();
      const shown = state.estop.latched ? state.estop
        : {...NOT_LATCHED, reason: "emergency stop", run_id: res.stopping_run_id};
      this.applyEstop({...shown, latched: true, resettable: false,
        reset_refusal: "the stop was just sent: waiting for the rig's report"}, asked);
      get("/api/estop").then((e) => this.applyEstop(e, asked), () => {});
      emit("estop-changed");
      const last = {source, at, active_run_id: active, cleared_runs: res.cleared_runs, run_status: null};
      window.tribo.estop.last = last;
      // an answer before the bookkeeping (complete: false) cannot name the runs it cleared:
      // they are the ones queued at the press that end aborted
      let clearing = res.complete === false;
      const show = () => {
        const said = last.cleared_runs.length
          ? `; queue cleared (runs ${last.cleared_runs.join(", ")})` : "";
        if (last.run_status !== null && !clearing) {
          box.dataset.state = last.run_status;
          box.dataset.runId = active;
          box.textContent = `E-STOP (${source}) ${at}: run ${active} ${last.run_status}${said}`;
        } else {
          box.dataset.state = "accepted";
          box.textContent = `E-STOP (${source}) ${at}: accepted, `
            + `${active === null ? "no run was active" : `stopping run ${active}`}${said}`;
        }
      };
      show();
      if (clearing) {
        this._clearedOf(queuedAtPress).then((ids) => {
          last.cleared_runs = ids;
          clearing = false;
          show();
        });
      }
      if (active !== null) {
        this._watchEnd(active, (run) => {
          last.run_status = run.status;
          show();
        });
      }
      this.poll();
    } catch (err) {
      box.dataset.state = "error";
      box.textContent = `E-STOP (${source}) ${at}: FAILED: ${err.message}`;
    }
  }

  /** The runs of `ids` an E-STOP cleared from the queue: those that end aborted (each
   * polled until it has left the queue, for at most a minute). */
  async _clearedOf(ids) {
    const ends = await Promise.all(ids.map((id) => new Promise((resolve) => {
      this._watchEnd(id, (run) => resolve(run), () => resolve(null));
    })));
    return ends.filter((run) => run && run.status === "aborted").map((run) => run.id);
  }

  /** Poll a run until it has ended, then call done(run); gaveUp() after a minute. */
  _watchEnd(id, done, gaveUp = null) {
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
      else if (gaveUp) gaveUp();
    };
    check();
  }
}

/** The rig I/O's state (GET /api/rig's loop_timing.io): while its readings repeat old ones
 * (a bridge's link down, a simulated io_timeout) the latest values are dimmed as stale. */
export function showLink(io) {
  const down = !!io && (io.answering === false || (io.faults || []).some((f) => /no reply|not connected/.test(f)));
  document.body.dataset.link = down ? "down" : "up";
  const note = $("#latest-stale");
  note.hidden = !down;
  if (down) {
    const why = (io.faults || []).join("; ");
    note.textContent = `stale: the rig is not answering${why ? ` (${why})` : ""}; these are its last readings`;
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

/** The zero-based step index of a status frame or a run (`step_index`; `current_step`, its
 * older name, while a console still sends that); null: none. */
export function stepIndexOf(s) {
  const v = s.step_index !== undefined ? s.step_index : s.current_step;
  return v === undefined ? null : v;
}

/** "step 2/3 · touchdown": a zero-based step index as people read it (from 1), of `total`
 * steps (null: not known yet); the index after the last is the safe stop. */
export function stepLabel(index, total, type) {
  if (total !== null && index >= total) return `${stepTypeLabel(SAFE_STOP)} (after step ${total}/${total})`;
  return `step ${index + 1}${total ? `/${total}` : ""} · ${type ? stepTypeLabel(type) : "…"}`;
}

/** A run event's zero-based step index (`step_index`; `step`, its older name), or null. */
function eventStep(e) {
  const v = e.step_index !== undefined ? e.step_index : e.step;
  return v === undefined || v === null || v < 0 ? null : v;
}

/** A run event as the operator reads it: a step's start or end by its 1-based number and
 * type (the safe stop after the last step by name), anything else by its message. */
export function eventText(e, steps) {
  const m = /^step_(started|ended)$/.exec(e.kind);
  const index = eventStep(e);
  if (!m || index === null) return e.message;
  const type = steps[index]?.type;
  const step = index >= steps.length ? stepTypeLabel(SAFE_STOP)
    : `step ${index + 1} (${type === undefined || type === null ? "?" : stepTypeLabel(type)})`;
  return `${step} ${m[1]}`;
}

/**
 * The queue form's test metadata (the card's inputs named data-test="specimen.material",
 * ...): only the fields filled in, nested as POST /api/runs takes them; tags split at commas;
 * null when a number field holds no number (marked at the field, nothing is sent); undefined
 * when nothing is filled in. An operator left empty is the account's (the server's
 * default; none in local mode).
 */
export function testMetadata() {
  const test = {};
  const bad = [];
  for (const input of $$("#rc-test [data-test]")) {
    const path = input.dataset.test;
    const text = input.value.trim();
    let value = text;
    if (input.type === "number") {
      if (input.validity.badInput) { bad.push({loc: path.split("."), msg: "not a number"}); continue; }
      value = text === "" ? "" : Number(text);
    } else if (path === "tags") {
      value = text.split(",").map((t) => t.trim()).filter(Boolean);
      if (!value.length) value = "";
    }
    if (value === "") continue;
    const keys = path.split(".");
    let node = test;
    for (const k of keys.slice(0, -1)) node = node[k] ??= {};
    node[keys.at(-1)] = value;
  }
  showTestErrors(bad);
  if (bad.length) return null;
  return Object.keys(test).length ? test : undefined;
}

/** The section's summary says how many fields are filled in (it is folded by default). */
function countTestFields() {
  const filled = $$("#rc-test [data-test]").filter((i) => i.value.trim()).length;
  $("#rc-test-count").textContent = filled ? `${filled} filled in` : "optional";
}

/** Each error [{loc (within `test`), msg}] under the input its loc names (or its nearest
 * named parent's), the section opened; the others' marks cleared. */
export function showTestErrors(errors) {
  const card = $("#rc-test");
  for (const n of $$(".field-error", card)) n.remove();
  for (const n of $$(".invalid", card)) n.classList.remove("invalid");
  for (const e of errors) {
    let target = null;
    for (let n = e.loc.length; n > 0 && !target; n--) {
      target = card.querySelector(`[data-test="${CSS.escape(e.loc.slice(0, n).join("."))}"]`);
    }
    const note = el("div", {class: "field-error", dataset: {errorFor: `test.${locKey(e.loc)}`}},
      target ? e.msg : `${locKey(e.loc) || "test"}: ${e.msg}`);
    if (target) {
      target.classList.add("invalid");
      target.closest("label").append(note);
    } else {
      card.querySelector(".rc-test-grid").prepend(note);
    }
  }
  if (errors.length) card.open = true;
  card.dataset.errors = String(errors.length);
}

// The simulated rig's faults (GET /api/sim/faults), on the Live tab: each fault with which
// rig it acts on (the active run's, the idle rig's — a fault without a duration outlives
// its run there and can hold the latch unresettable — or the next run's) and its state;
// Clear ends them all (operator), Recover restarts the idle simulated rig and resets the
// latch (admin, POST /api/sim/recover). Hidden on a console whose rig I/O is a bridge (409).

import { del, get, post } from "./api.js";
import { applyRoles } from "./auth.js";
import { $, el, emit, message, now, on } from "./util.js";

const POLL_MS = 2000;
const SCOPES = {run: "this run", idle_rig: "idle rig (outlived its run)", next_run: "next run"};
const SHOWN = new Set(["type", "at_s", "duration_s", "state", "scope"]);

export class SimFaultsPanel {
  constructor() {
    this.faults = null;  // the last answer's faults; null: not known (or a bridge)
    window.tribo.simFaults = this;
    $("#sim-faults-clear").addEventListener("click", () => this.clear());
    $("#sim-recover").addEventListener("click", () => this.recover());
    on("estop-changed", () => this.load());
    this.load();
    setInterval(() => { if (!$("#view-live").hidden) this.load(); }, POLL_MS);
  }

  async load() {
    try {
      this.render(await get("/api/sim/faults"));
    } catch (err) {
      if (err.status === 409 && /bridge/.test(err.message)) {  // no simulation here
        $("#sim-faults").hidden = true;
        return;
      }
      $("#sim-faults-count").textContent = `(${err.message})`;
    }
  }

  /** answer: {t_s, faults: [{type, at_s, duration_s, state, scope, ...parameters}]}. */
  render(answer) {
    const card = $("#sim-faults");
    card.hidden = false;
    this.faults = answer.faults;
    const acting = answer.faults.filter((f) => f.state !== "ended");
    $("#sim-faults-count").textContent = acting.length
      ? `${acting.length} pending or active` : "none acting";
    card.dataset.acting = String(acting.length);
    const table = $("#sim-faults-table");
    if (!answer.faults.length) {
      table.replaceChildren(el("tr", {}, el("td", {class: "muted"}, "no faults injected")));
      return;
    }
    table.replaceChildren(el("tr", {}, el("th", {}, "fault"), el("th", {}, "rig"), el("th", {}, "state"),
      el("th", {}, "from")),
    ...answer.faults.map((f) => el("tr", {dataset: {type: f.type, state: f.state, scope: f.scope}},
      el("td", {title: params(f)}, f.type, params(f) ? el("span", {class: "muted"}, ` ${params(f)}`) : ""),
      el("td", {}, SCOPES[f.scope] || f.scope), el("td", {}, f.state),
      el("td", {class: "num"}, `${f.at_s} s${f.duration_s === null ? ", to the run's end or a clear" : ` for ${f.duration_s} s`}`))));
  }

  async clear() {
    const box = $("#sim-faults-result");
    try {
      this.render(await del("/api/sim/faults"));
      box.dataset.state = "cleared";
      box.textContent = `${now()}: every fault ended`;
      message("simulated faults cleared");
    } catch (err) {
      box.dataset.state = "error";
      box.textContent = `clear refused: ${err.message}`;
    }
    emit("estop-changed");
  }

  async recover() {
    if (!confirm("Recover the simulated rig? Every fault ends, the idle simulated rig restarts "
      + "(specimen lifted, disk at rest) and a latch is reset (it starts nothing).")) return;
    const box = $("#sim-faults-result");
    try {
      const r = await post("/api/sim/recover");
      box.dataset.state = "recovered";
      box.textContent = `${now()}: recovered, ${r.faults_cleared.length} faults cleared`
        + (r.latch ? (r.latch_released ? `, the ${r.latch} reset` : `; still latched: ${r.refusal}`) : "");
      message(box.textContent);
    } catch (err) {
      box.dataset.state = "error";
      box.textContent = `recovery refused: ${err.message}`;
    }
    emit("estop-changed");
    this.load();
  }
}

/** A fault's own parameters as text ("channel both"). */
function params(f) {
  return Object.entries(f).filter(([k]) => !SHOWN.has(k)).map(([k, v]) => `${k} ${v}`).join(", ");
}

// applied once the panel's buttons exist: roles decide which are enabled
export function initSimFaults() {
  const panel = new SimFaultsPanel();
  applyRoles($("#sim-faults"));
  return panel;
}

// The Rig tab's Interlocks panel: every interlock the control process checks during a run,
// its limit on the current rig, the reading it judges as the newest sample has it, and
// whether it tripped since the last reset (GET /api/interlocks; the tripped ones listed
// first). Refreshed when the live status says the latch, the trip or the run changed, and
// at most once a second otherwise while the tab is shown.

import { get } from "./api.js";
import { decimalsOf, unitOf } from "./plots.js";
import { SAFE_STOP, recipeSchema, stepTypeLabel } from "./schema.js";
import { $, el, fixed, on, short } from "./util.js";

const REFRESH_MS = 1000;

export class InterlocksPanel {
  constructor() {
    this.data = null;      // the last GET /api/interlocks
    this.loading = null;   // the request on its way
    this.statusKey = null; // what of the live status last asked for a refresh
    this.loads = 0;        // answers taken (tests wait for the next one)
    window.tribo.interlocks = this;
    on("status", (s) => {
      const key = JSON.stringify([s.estop?.latched, s.estop?.reason, s.tripped, s.trip?.run_id,
        s.trip?.t_s, s.active_run_id, s.control_state]);
      if (key === this.statusKey) return;
      this.statusKey = key;
      this.load(true);
    });
    on("estop-changed", () => this.load(true));
    setInterval(() => this.load(false), REFRESH_MS);
  }

  visible() {
    return !document.getElementById("view-rig").hidden;
  }

  enter() {
    this.load(true);
  }

  /** One request at a time; `changed`: something the status frame said changed, so a
   * request already on its way is followed by one more (its answer may predate it). */
  load(changed) {
    if (!this.visible()) return null;
    if (this.loading) {
      if (changed) this.again = true;
      return this.loading;
    }
    this.loading = this.fetch().finally(() => {
      this.loading = null;
      if (this.again) {
        this.again = false;
        this.load(false);
      }
    });
    return this.loading;
  }

  async fetch() {
    try {
      // the recipe schema (once) brings the safe stop's label; without it, its type
      [this.data] = await Promise.all([get("/api/interlocks"), recipeSchema().catch(() => null)]);
    } catch (err) {
      $("#interlocks-note").textContent = `not available: ${err.message}`;
      return;
    }
    this.loads += 1;
    this.render();
  }

  render() {
    const d = this.data;
    const tripped = d.interlocks.filter((i) => i.state === "tripped");
    $("#interlocks-note").textContent = tripped.length
      ? `${tripped.map((i) => i.name).join(", ")} tripped${d.latched ? " · latched: reset once the rig is safe" : ""}`
      : "all clear";
    $("#interlocks-note").dataset.state = tripped.length ? "tripped" : "clear";
    $("#interlocks").replaceChildren(
      el("tr", {}, el("th", {}, "interlock"), el("th", {class: "r"}, "limit"),
        el("th", {class: "r", title: "the reading the limit judges, in the newest sample"}, "now"),
        el("th", {}, "state")),
      ...[...tripped, ...d.interlocks.filter((i) => i.state !== "tripped")].map((i) => el("tr", {
        class: i.state === "tripped" ? "tripped" : "", dataset: {interlock: i.name, state: i.state},
        title: `${i.name}: trips after ${i.detection}\n${stepTypeLabel(SAFE_STOP)}: ${i.safe_path}\nwhat to do: ${i.what_to_do}`},
      el("td", {}, i.title),
      el("td", {class: "v", dataset: {limit: i.name}}, i.limit === null ? "–" : `${short(i.limit)} ${i.unit}`.trim()),
      el("td", {class: "v", dataset: {value: i.name},
        title: i.reading ? `${i.reading} in the newest sample` : "no single reading"},
      i.reading === null ? "–" : `${fixed(i.value, decimalsOf(i.reading))} ${unitOf(i.reading)}`.trim()),
      el("td", {class: "state"}, i.state))));
  }
}

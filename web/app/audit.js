// The audit trail (#/audit, admins only): who did what, through what, from where, and what
// the console answered; newest first, 100 a page (GET /api/audit), filtered by actor,
// action, refused only and a start date. Each record's detail is summarised in its row, the
// full JSON a click away. Nothing of it outlives the account that saw it: the login page
// (a session's end, a log-out) clears the records, the counts and the filters.

import { get } from "./api.js";
import { can, needsText } from "./auth.js";
import { $, dateTime, el, on } from "./util.js";

const LIMIT = 100;
const SUMMARY_CHARS = 90;

/** The actions the console records (server/api/audit_trail.py), offered in the filter. */
export const ACTIONS = ["login", "logout", "run.queue", "run.cancel", "run.abort", "estop",
  "estop.reset", "recipe.create", "recipe.update", "recipe.delete", "recipe.validate",
  "rig.change", "rig.validate", "model.activate", "faults.inject", "faults.clear", "sim.recover",
  "user.add", "user.remove", "token.create", "token.revoke"];

/** "name: short; diff: {3}": a detail object in one line (the JSON is shown on demand). */
export function summarise(detail) {
  if (detail === null || detail === undefined) return "";
  if (typeof detail !== "object") return String(detail);
  const part = (v) => {
    if (v === null || typeof v !== "object") return JSON.stringify(v);
    return Array.isArray(v) ? `[${v.length}]` : `{${Object.keys(v).length}}`;
  };
  const text = Object.entries(detail).map(([k, v]) => `${k}: ${part(v)}`).join("; ");
  return text.length > SUMMARY_CHARS ? `${text.slice(0, SUMMARY_CHARS - 1)}…` : text;
}

export class AuditView {
  constructor() {
    this.offset = 0;
    this.seq = 0;
    // what the table shows, for tests
    this.info = window.tribo.audit = {loads: 0, total: null, offset: 0, ids: [], query: ""};
    $("#audit-action-list").replaceChildren(...ACTIONS.map((a) => el("option", {value: a})));
    $("#audit-filters").addEventListener("submit", (e) => {
      e.preventDefault();
      this.filter();
    });
    for (const id of ["#audit-actor", "#audit-action", "#audit-refused", "#audit-since"]) {
      $(id).addEventListener("change", () => this.filter());
    }
    $("#audit-prev").addEventListener("click", () => this.page(-1));
    $("#audit-next").addEventListener("click", () => this.page(1));
    on("auth", (a) => { if (a.state !== "in") this.clear(true); });
  }

  /** Nothing shown (and, with `filters`, the filters back to none); an answer on its way
   * is dropped. */
  clear(filters = false) {
    this.seq += 1;
    this.offset = 0;
    if (filters) {
      for (const id of ["#audit-actor", "#audit-action", "#audit-since"]) $(id).value = "";
      $("#audit-refused").checked = false;
    }
    for (const id of ["#audit-count", "#audit-range", "#audit-error"]) $(id).textContent = "";
    $("#audit-prev").disabled = true;
    $("#audit-next").disabled = true;
    $("#audit-table").replaceChildren();
    Object.assign(this.info, {total: null, offset: 0, ids: [], query: ""});
  }

  enter() { this.refresh(); }

  filter() {
    this.offset = 0;
    this.refresh();
  }

  page(direction) {
    this.offset = Math.max(0, this.offset + direction * LIMIT);
    this.refresh();
  }

  query() {
    const q = new URLSearchParams({limit: LIMIT, offset: this.offset});
    const actor = $("#audit-actor").value.trim();
    const action = $("#audit-action").value.trim();
    const since = $("#audit-since").value;  // YYYY-MM-DD: from that day's local midnight
    if (actor) q.set("actor", actor);
    if (action) q.set("action", action);
    if ($("#audit-refused").checked) q.set("refused", "true");
    if (since) q.set("since", new Date(`${since}T00:00:00`).toISOString());
    return q;
  }

  async refresh() {
    const table = $("#audit-table");
    if (!can("admin")) {
      this.clear();
      table.replaceChildren(el("tr", {}, el("td", {class: "muted"}, `the audit trail ${needsText("admin")}`)));
      return;
    }
    const q = this.query();
    const seq = ++this.seq;
    $("#audit-error").textContent = "";
    let page;
    try {
      page = await get(`/api/audit?${q}`);
    } catch (err) {
      if (seq === this.seq) $("#audit-error").textContent = `audit trail: ${err.message}`;
      return;
    }
    if (seq !== this.seq) return;  // a newer filter or page is on its way
    if (page.total > 0 && page.offset >= page.total) {  // records went away under this page
      this.offset = Math.floor((page.total - 1) / LIMIT) * LIMIT;
      this.refresh();
      return;
    }
    this.render(page);
    q.delete("limit");
    q.delete("offset");
    Object.assign(this.info, {loads: this.info.loads + 1, total: page.total, offset: page.offset,
      ids: page.items.map((r) => r.id), query: q.toString()});
  }

  render(page) {
    const items = page.items;
    $("#audit-count").textContent = `${page.total} record${page.total === 1 ? "" : "s"}`;
    $("#audit-range").textContent = items.length
      ? `${page.offset + 1}–${page.offset + items.length} of ${page.total}` : "";
    $("#audit-prev").disabled = page.offset === 0;
    $("#audit-next").disabled = page.offset + items.length >= page.total;
    const head = el("tr", {}, ...["time", "actor", "via", "source", "action", "target", "status",
      "detail"].map((h) => el("th", {}, h)));
    const rows = items.map((r) => {
      const refused = r.status_code >= 400;
      const summary = summarise(r.detail);
      return el("tr", {dataset: {auditId: r.id, action: r.action, actor: r.actor,
        refused: String(refused)}, class: refused ? "refused" : ""},
      el("td", {class: "num", title: r.at}, dateTime(r.at)),
      el("td", {}, r.actor),
      el("td", {}, r.token_id !== null && r.token_id !== undefined ? `${r.via} ${r.token_id}` : r.via),
      el("td", {class: "num"}, r.source ?? "–"),
      el("td", {}, r.action),
      el("td", {}, r.target ?? ""),
      el("td", {}, el("span", {class: `badge ${refused ? "failed" : "completed"}`,
        title: refused ? "refused" : "done"}, r.status_code)),
      el("td", {class: "audit-detail"}, r.detail ? el("details", {},
        el("summary", {title: "show the full detail (JSON)"}, summary || "{}"),
        el("pre", {}, JSON.stringify(r.detail, null, 2))) : ""));
    });
    $("#audit-table").replaceChildren(head, ...(rows.length ? rows
      : [el("tr", {}, el("td", {colspan: 8, class: "muted"}, "no records"))]));
  }
}

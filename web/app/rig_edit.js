// The Rig tab's configuration form: every field of the rig file (GET /api/rig/fields), the
// hardware facts first, then the simulated plant's truth, marked as simulation-only. The
// server validates as the operator types (POST /api/rig/config/validate, debounced) and its
// message is shown at the field; Apply replaces the rig's overrides (PUT /api/rig/config)
// after a confirmation, never during a run or while the emergency stop is latched. The
// rig file's top-level `faults` (simulation only) is shown read-only as JSON and kept as it
// is when the form is applied.

import { ApiError, get, locKey, post, put } from "./api.js";
import { can, gate, needsText } from "./auth.js";
import { $, $$, el, message, short, splitUnit } from "./util.js";

const VALIDATE_DELAY_MS = 350;  // as the recipe editor
const NUMBER = /^[+-]?(\d+\.?\d*|\.\d+)(e[+-]?\d+)?$/i;

const GROUPS = [
  ["fact", "Hardware facts", "what a lab writes down about its rig; the controllers are told them"],
  ["simulation", "Simulation only — the plant's truth, unknown to the controllers",
    "how the simulated rig really behaves (friction, surface, damping, noise, the true values of what commissioning measures); the control system never sees these"],
];

/** Text for an input: 10 significant digits, an exponent for very large or small values. */
export function valueText(v) {
  if (typeof v !== "number") return String(v ?? "");
  if (Number.isInteger(v) && Math.abs(v) < 1e7) return String(v);
  const r = Number(v.toPrecision(10));
  const a = Math.abs(r);
  return a !== 0 && (a < 1e-3 || a >= 1e7) ? r.toExponential() : String(r);  // as short()
}

/** What a typed text sends: the number, or the text itself for the server to refuse. */
function parse(text) {
  const t = text.trim();
  if (NUMBER.test(t) && Number.isFinite(Number(t))) return Number(t);
  return t;
}

const same = (a, b) => (typeof a === "object" || typeof b === "object"
  ? JSON.stringify(a) === JSON.stringify(b) : a === b);

/** "≥ 0.001 and ≤ 1 m": a field's range as its definition states it. */
export function rangeText(f) {
  const unit = f.unit ? ` ${f.unit}` : "";
  const parts = [];
  if (f.minimum !== null && f.minimum !== undefined) parts.push(`${f.minimum_exclusive ? ">" : "≥"} ${f.minimum}${unit}`);
  if (f.maximum !== null && f.maximum !== undefined) parts.push(`${f.maximum_exclusive ? "<" : "≤"} ${f.maximum}${unit}`);
  return parts.join(" and ");
}

function tooltip(f) {
  const range = rangeText(f);
  return [f.path || f.name, f.description, range ? `range: ${range}` : null,
    f.type !== "list" ? `default: ${valueText(f.default)}${f.unit ? ` ${f.unit}` : ""}` : null]
    .filter(Boolean).join("\n");
}

export class RigEditor {
  constructor() {
    this.fields = [];       // GET /api/rig/fields
    this.values = {};       // path -> the form's value (number, boolean, list, or a refused text)
    this.errors = [];       // [{field, message}] of the last validation
    this.general = [];      // refusals not at a field (409, a network error)
    this.rigKey = null;     // the rig in use the form was loaded from
    this.busy = false;      // a validation or an apply is on its way
    this.seq = 0;
    this.loading = null;    // the fields' request on its way
    this.blocked = "";      // why the rig cannot be changed now ("" when it can)
    $("#rig-apply").addEventListener("click", () => this.askApply());
    $("#rig-confirm-apply").addEventListener("click", () => this.apply());
    $("#rig-confirm-cancel").addEventListener("click", () => this.closeConfirm());
    $("#rig-defaults").addEventListener("click", () => this.setAll((f) => f.default));
    $("#rig-discard").addEventListener("click", () => this.setAll((f) => f.value));
  }

  enter() {
    if (!this.fields.length || !this.dirty()) this.load();
  }

  /** The live rig state (polled): reload an untouched form when the rig changed elsewhere,
   * and allow Apply only while no run is active or starting and nothing is latched. */
  rigChanged(rig) {
    const run = rig.active_run_id ?? rig.starting_run_id;
    this.blocked = rig.estop?.latched ? "the emergency stop is latched: reset it first"
      : run !== null && run !== undefined ? `run ${run} is active: the rig can only be changed while idle` : "";
    const key = JSON.stringify(rig.rig);
    if (key !== this.rigKey && !this.dirty() && !this.busy) this.load();
    else if (key !== this.rigKey) this.status("the rig in use was changed elsewhere: Discard changes to reload it", "error");
    this.updateButtons();
  }

  /** The form from the rig in use (one request at a time: the tab's entry and the first
   * poll both ask). */
  load() {
    this.loading ??= this.fetchFields().finally(() => { this.loading = null; });
    return this.loading;
  }

  async fetchFields() {
    let fields;
    try {
      fields = await get("/api/rig/fields");
    } catch (err) {
      this.status(`rig fields: ${err.message}`, "error");
      return;
    }
    this.fields = fields;
    this.rigKey = JSON.stringify(sectioned(fields, (f) => f.value));
    this.values = Object.fromEntries(fields.map((f) => [f.path, structuredClone(f.value)]));
    this.errors = [];
    this.general = [];
    this.render();
    this.refresh();
    this.status(this.summary(), "ok");
  }

  dirty() {
    return this.fields.some((f) => !same(this.values[f.path], f.value));
  }

  /** The rig file the form describes: every value that differs from the default (the
   * faults among them, as the rig has them). */
  overrides() {
    const body = {};
    for (const f of this.fields) {
      const v = this.values[f.path];
      if (same(v, f.default)) continue;
      setAt(body, f.path, v);
    }
    return body;
  }

  summary() {
    const n = this.fields.filter((f) => !same(this.values[f.path], f.default)).length;
    const pending = this.fields.filter((f) => !same(this.values[f.path], f.value)).length;
    return `${n} override${n === 1 ? "" : "s"} of the reference rig${pending ? ` · ${pending} change${pending === 1 ? "" : "s"} not applied` : ""}`;
  }

  // --- the form ----------------------------------------------------------------------------
  render() {
    const host = $("#rig-params");
    host.replaceChildren(...GROUPS.map(([kind, title, help]) => {
      const sections = new Map();
      for (const f of this.fields.filter((x) => x.kind === kind)) {
        const section = f.path.split(".")[0];
        if (!sections.has(section)) sections.set(section, []);
        sections.get(section).push(f);
      }
      return el("fieldset", {class: `rig-group ${kind}`, dataset: {kind}},
        el("legend", {title: help}, title),
        el("div", {class: "rig-sections"}, ...[...sections].map(([section, fs]) => {
          const scalars = fs.filter((f) => f.type !== "list");
          const lists = fs.filter((f) => f.type === "list");
          return el("div", {class: "rig-section", dataset: {section}},
            scalars.length ? el("table", {class: "kv num params rig-edit"},
              el("caption", {}, section.replaceAll("_", " ")),
              el("tr", {class: "rig-head"}, el("th", {}), el("th", {}, "in use"), el("th", {}, "set"),
                el("th", {}), el("th", {}, "default")),
              ...scalars.flatMap((f) => this.row(f))) : null,
            ...lists.map((f) => (f.items ? this.listTable(f, section) : this.jsonList(f))));
        })));
    }));
  }

  row(f) {
    // the name within its section; a group's fields (friction_pair.dynamics.*) with the group's
    const [name] = splitUnit(f.path.split(".").slice(1).join("_"));
    let input;
    if (f.type === "boolean") {
      input = el("input", {type: "checkbox", checked: this.values[f.path] === true,
        onchange: (e) => this.set(f.path, e.target.checked)});
    } else if (f.type === "choice") {
      input = el("select", {onchange: (e) => this.set(f.path, e.target.value)},
        ...f.choices.map((c) => el("option", {value: c, selected: this.values[f.path] === c}, c)));
    } else {
      input = el("input", {type: "text", inputmode: "decimal", spellcheck: "false", autocomplete: "off",
        value: valueText(this.values[f.path]), oninput: (e) => this.set(f.path, parse(e.target.value))});
    }
    input.dataset.input = f.path;
    input.title = tooltip(f);
    input.setAttribute("aria-label", `${f.path} (${f.unit || "no unit"})`);
    return [
      el("tr", {class: "rig-field", dataset: {field: f.path, kind: f.kind}, title: tooltip(f)},
        el("th", {}, el("span", {class: "differs-mark", title: "differs from the default"}, "●"), name),
        el("td", {class: "v in-use", dataset: {param: f.path}}, short(f.value)),
        el("td", {class: "set"}, input),
        el("td", {class: "u"}, f.unit),
        el("td", {class: "d", dataset: {default: f.path}}, short(f.default))),
      el("tr", {class: "err-row", dataset: {errorRow: f.path}, hidden: true},
        el("td", {colspan: 5}, el("div", {class: "field-error", dataset: {errorFor: f.path}}))),
    ];
  }

  /** A list of objects (the disk profile's harmonics): a row each, added and removed. */
  listTable(f, section) {
    const list = this.values[f.path] || [];
    const [name] = splitUnit(f.path.split(".")[1]);
    const item = (h, i) => el("tr", {dataset: {field: `${f.path}.${i}`}},
      el("td", {class: "muted"}, i),
      ...f.items.map((spec) => el("td", {class: "set"}, el("input", {
        type: "text", inputmode: "decimal", spellcheck: "false", autocomplete: "off",
        value: valueText(h[spec.name]), title: tooltip(spec), dataset: {input: `${f.path}.${i}.${spec.name}`},
        oninput: (e) => {
          const next = structuredClone(this.values[f.path]);
          next[i][spec.name] = parse(e.target.value);
          this.set(f.path, next);
        }}))),
      el("td", {}, el("button", {type: "button", class: "small danger", title: "remove this harmonic",
        onclick: () => {
          const next = structuredClone(this.values[f.path]);
          next.splice(i, 1);
          this.set(f.path, next, true);
        }}, "✕")));
    const add = () => {
      const next = structuredClone(this.values[f.path]);
      const blank = Object.fromEntries(f.items.map((s) => [s.name, s.default ?? 0]));
      blank.harmonic = Math.max(0, ...next.map((h) => Number(h.harmonic) || 0)) + 1;
      next.push(blank);
      this.set(f.path, next, true);
    };
    return el("table", {class: "grid num params rig-list rig-field", dataset: {field: f.path, kind: f.kind},
      title: tooltip(f)},
    el("caption", {}, el("span", {class: "differs-mark", title: "differs from the default"}, "●"),
      `${section.replaceAll("_", " ")} ${name}`),
    el("tr", {}, el("th", {}, "#"), ...f.items.map((s) => el("th", {title: tooltip(s)},
      splitUnit(s.name)[0], s.unit ? el("span", {class: "muted"}, ` ${s.unit}`) : null)), el("th", {})),
    ...list.map(item),
    el("tr", {class: "err-row", dataset: {errorRow: f.path}, hidden: true},
      el("td", {colspan: f.items.length + 2}, el("div", {class: "field-error", dataset: {errorFor: f.path}}))),
    el("tr", {}, el("td", {colspan: f.items.length + 2},
      el("button", {type: "button", class: "small", disabled: list.length >= (f.max_items ?? Infinity),
        dataset: {addItem: f.path}, onclick: add}, "+ harmonic"),
      el("span", {class: "muted"}, ` in use: ${(f.value || []).length}, default: ${(f.default || []).length}`))));
  }

  /** A list whose entries are of several kinds (the rig file's faults): read-only JSON. */
  jsonList(f) {
    const list = this.values[f.path] || [];
    return el("div", {class: "rig-field rig-json", dataset: {field: f.path, kind: f.kind}, title: tooltip(f)},
      el("div", {class: "rig-json-head"},
        el("span", {class: "differs-mark", title: "differs from the default"}, "●"),
        el("span", {class: "rig-json-name"}, f.path.replaceAll("_", " ")),
        el("span", {class: "muted"}, ` ${list.length} of at most ${f.max_items ?? "–"}, read-only here: `
          + "kept as they are when the form is applied (the rig file sets them; POST /api/sim/faults "
          + "injects faults during a run)")),
      el("pre", {class: "num", dataset: {json: f.path}}, list.length ? JSON.stringify(list, null, 1) : "[]"),
      el("div", {class: "err-row", dataset: {errorRow: f.path}, hidden: true},
        el("div", {class: "field-error", dataset: {errorFor: f.path}})));
  }

  /** One field's new value (`rerender`: the list's rows changed). */
  set(path, value, rerender = false) {
    this.values[path] = value;
    this.closeConfirm();
    if (rerender) this.render();
    this.refresh();
    this.scheduleValidate();
  }

  setAll(pick) {
    for (const f of this.fields) this.values[f.path] = structuredClone(pick(f));
    this.closeConfirm();
    this.render();
    this.refresh();
    this.scheduleValidate();
  }

  /** The marks: differs from the default, not applied yet; and the errors at their fields. */
  refresh() {
    for (const f of this.fields) {
      const node = $(`#rig-params [data-field="${CSS.escape(f.path)}"]`);
      if (!node) continue;
      const differs = !same(this.values[f.path], f.default);
      node.classList.toggle("differs", differs);
      node.dataset.differs = String(differs);
      node.classList.toggle("pending", !same(this.values[f.path], f.value));
      if (f.type === "list") {  // the entries changed against the rig in use, one by one
        for (const input of $$("input[data-input]", node)) {
          const [i, name] = input.dataset.input.slice(f.path.length + 1).split(".");
          input.classList.toggle("pending", !same(this.values[f.path][i]?.[name], f.value[i]?.[name]));
        }
      }
    }
    for (const n of $$("#rig-params .invalid")) n.classList.remove("invalid");
    for (const r of $$("#rig-params .err-row")) {
      r.hidden = true;
      $(".field-error", r).textContent = "";
    }
    const unplaced = [];
    for (const e of this.errors) {
      const input = $(`#rig-params [data-input="${CSS.escape(e.field)}"]`);
      const top = this.fields.find((f) => e.field === f.path || e.field.startsWith(`${f.path}.`))?.path
        ?? e.field.split(".").slice(0, 2).join(".");
      const holder = $(`#rig-params [data-error-row="${CSS.escape(top)}"]`);
      if (!holder) { unplaced.push(e); continue; }
      (input || $(`#rig-params [data-field="${CSS.escape(top)}"]`))?.classList.add("invalid");
      holder.hidden = false;
      const note = $(".field-error", holder);
      const text = e.field === top ? e.message : `${e.field.slice(top.length + 1)}: ${e.message}`;
      note.textContent = note.textContent ? `${note.textContent}; ${text}` : text;
    }
    const general = [...unplaced.map((e) => (e.field ? `${e.field}: ${e.message}` : e.message)), ...this.general];
    $("#rig-edit-errors").replaceChildren(...general.map((t) => el("div", {class: "field-error"}, t)));
    $("#rig-edit-errors").hidden = !general.length;
    $("#view-rig").dataset.rigErrors = String(this.errors.length);
    this.updateButtons();
  }

  updateButtons() {
    const apply = $("#rig-apply");
    const reason = !this.fields.length ? "the rig's fields are not loaded"
      : this.blocked ? this.blocked
        : this.busy || this.validateTimer ? "validating…"
          : this.errors.length ? "the rig is refused: see the marked fields"
            : !this.dirty() ? "nothing changed" : "";
    gate(apply, reason, reason || "replace the simulated rig's overrides with the form's (asks first)");
    apply.dataset.reason = reason;
    $("#rig-discard").disabled = !this.dirty();
    $("#rig-apply-note").textContent = this.blocked;
    if (this.blocked) this.closeConfirm();
  }

  status(text, kind) {
    const node = $("#rig-edit-status");
    node.textContent = text;
    node.dataset.kind = kind;
  }

  // --- validation and apply ----------------------------------------------------------------
  scheduleValidate() {
    clearTimeout(this.validateTimer);
    this.status("validating…", "busy");
    this.validateTimer = setTimeout(() => this.validate(), VALIDATE_DELAY_MS);
    this.updateButtons();
  }

  async validate() {
    clearTimeout(this.validateTimer);
    this.validateTimer = null;
    if (!can("admin")) {  // the console would refuse it: the form is for reading
      this.status(`read only: changing the rig ${needsText("admin")}`, "");
      this.updateButtons();
      return;
    }
    const seq = ++this.seq;
    this.busy = true;
    this.updateButtons();
    let errors;
    let general = [];
    try {
      const res = await post("/api/rig/config/validate", this.overrides());
      errors = res.errors;
    } catch (err) {  // a body the form should never build (422), or the server is away
      errors = err instanceof ApiError ? err.errors.map((e) => ({field: locKey(e.loc), message: e.msg})) : [];
      if (!errors.length) general = [`validation: ${err.message}`];
    }
    if (seq !== this.seq) return;
    this.busy = false;
    this.errors = errors;
    this.general = general;
    this.refresh();
    const n = errors.length + general.length;
    this.status(n ? `${n} error${n > 1 ? "s" : ""}: see the marked fields` : `valid · ${this.summary()}`, n ? "error" : "ok");
  }

  /** The changes against the rig in use, to be confirmed. */
  askApply() {
    if ($("#rig-apply").disabled) return;
    const changes = this.fields.filter((f) => !same(this.values[f.path], f.value)).map((f) => {
      const shown = (v) => (f.type === "list" ? `${v.length} ${f.items ? "harmonics" : f.name}` : valueText(v));
      return el("li", {dataset: {change: f.path}}, el("code", {}, f.path), ` ${shown(f.value)} → ${shown(this.values[f.path])}${f.unit ? ` ${f.unit}` : ""}`,
        f.kind === "simulation" ? el("span", {class: "sim-tag"}, " simulation only") : null);
    });
    $("#rig-confirm-list").replaceChildren(...changes);
    $("#rig-confirm").hidden = false;
    $("#rig-confirm-apply").focus();
  }

  closeConfirm() {
    $("#rig-confirm").hidden = true;
  }

  async apply() {
    this.closeConfirm();
    if (this.blocked) return this.status(this.blocked, "error");
    this.busy = true;
    this.seq += 1;  // no validation in flight may overwrite what the apply answers
    this.updateButtons();
    this.status("applying: the control process takes the new rig…", "busy");
    try {
      await put("/api/rig/config", this.overrides());
      this.busy = false;
      message("the simulated rig's overrides were replaced");
      await this.load();
      this.status(`applied · ${this.summary()}`, "ok");
    } catch (err) {
      this.busy = false;
      if (err instanceof ApiError && err.errors.length) {
        this.errors = err.errors.map((e) => ({field: locKey(e.loc), message: e.msg}));
        this.general = [];
      } else {
        this.general = [err.message];  // 409: a run, the latch, queued runs; said by the server
      }
      this.refresh();
      this.status(`not applied: ${err.message}`, "error");
    }
  }
}

/** {section: {name: pick(field)}} from the list of fields (a top-level field: its value). */
function sectioned(fields, pick) {
  const out = {};
  for (const f of fields) setAt(out, f.path, pick(f));
  return out;
}

/** `value` at `path` ("section.name", "section.group.name", or a top-level "faults") of a
 * rig file. */
function setAt(body, path, value) {
  const keys = path.split(".");
  const name = keys.pop();
  let at = body;
  for (const key of keys) at = (at[key] ??= {});
  at[name] = value;
}

// Recipe editor: a form and a JSON tab over one recipe object, validated by the server
// (POST /api/recipes/validate); each 422 error is shown at the input its loc names
// (inputs carry data-field="steps.0.force_n").

import { ApiError, del, get, locKey, post, put } from "./api.js";
import { $, $$, duration, el, emit, message } from "./util.js";

// Every step type's fields: [name, kind, unit, default (null: required), help]
export const STEP_FIELDS = {
  touchdown: [
    ["force_n", "number", "N", null, "normal force after contact"],
    ["lowering_speed_rpm", "number", "rpm", 330, "vertical motor speed while lowering"],
    ["speed_reversal", "bool", "", true, "reverse briefly after contact"],
    ["timeout_s", "number", "s", 30, "fail when no contact within"],
  ],
  record_profile: [
    ["rpm", "number", "rpm", 1.6, "disk speed while recording"],
    ["revolutions", "number", "rev", 1, "revolutions to record"],
  ],
  force: [
    ["force_n", "number", "N", null, "normal force reference"],
    ["duration_s", "number", "s", null, "step duration"],
    ["ramp_s", "number", "s", 0, "linear ramp from the previous reference"],
  ],
  disk_speed: [
    ["rpm", "number", "rpm", null, "disk speed reference"],
    ["duration_s", "number", "s", null, "step duration"],
    ["ramp_s", "number", "s", 0, "linear ramp from the previous reference"],
  ],
  harmonic_speed: [
    ["mean_rpm", "number", "rpm", null, "mean disk speed"],
    ["amplitude_rpm", "number", "rpm", null, "speed amplitude"],
    ["frequency_hz", "number", "Hz", null, "oscillation frequency"],
    ["periods", "number", "", null, "number of periods"],
    ["stribeck", "bool", "", false, "record a Stribeck curve"],
  ],
  hold: [["duration_s", "number", "s", null, "keep every reference for"]],
  lift_off: [],
};
const STEP_TYPES = Object.keys(STEP_FIELDS);

const TEMPLATE = {
  name: "new recipe",
  controller: {tuning: "damping_optimum", feedforward: false, friction_compensation: true},
  steps: [
    {type: "touchdown", force_n: 200},
    {type: "disk_speed", rpm: 30, duration_s: 5},
    {type: "lift_off"},
  ],
};

function newStep(type, from = {}) {
  const step = {type};
  for (const [name, , , def] of STEP_FIELDS[type]) {
    if (from[name] !== undefined) step[name] = from[name];
    else if (def === null) step[name] = name === "periods" ? 5 : name === "frequency_hz" ? 0.2 : 10;
  }
  return step;
}

export class RecipeEditor {
  constructor() {
    this.model = structuredClone(TEMPLATE);
    this.recipeId = null;
    this.tab = "form";
    this.errors = [];
    this.validateTimer = null;
    this.validateSeq = 0;
    this.deleteArmed = false;
    window.tribo.editor = this;
    $("#ed-new").addEventListener("click", () => this.load(null, structuredClone(TEMPLATE)));
    $("#ed-validate").addEventListener("click", () => this.validate());
    $("#ed-save").addEventListener("click", () => this.save());
    $("#ed-update").addEventListener("click", () => this.update());
    $("#ed-delete").addEventListener("click", () => this.remove());
    $("#ed-queue").addEventListener("click", () => this.queue());
    for (const b of $$("[data-edtab]")) b.addEventListener("click", () => this.setTab(b.dataset.edtab));
    $("#ed-json").addEventListener("input", () => this.onJsonInput());
    this.renderForm();
    this.refreshList();
  }

  enter(id) {
    this.refreshList().then(() => {
      if (id !== undefined && Number(id) !== this.recipeId) {
        const r = this.recipes?.find((x) => x.id === Number(id));
        if (r) this.load(r.id, r.recipe);
      }
    });
  }

  async refreshList() {
    try {
      this.recipes = await get("/api/recipes");
    } catch (err) {
      message(`recipes: ${err.message}`, "error");
      return;
    }
    $("#ed-list").replaceChildren(...this.recipes.map((r) => el("li", {
      class: r.id === this.recipeId ? "selected" : "", dataset: {recipeId: r.id},
      onclick: () => this.load(r.id, r.recipe)},
    el("span", {}, r.name), el("span", {class: "muted num"}, duration(r.estimated_duration_s)))));
    if (!this.recipes.length) $("#ed-list").append(el("li", {class: "muted"}, "none saved yet"));
  }

  /** Edit `recipe` (saved as `id`, or null); validate unless the server just did. */
  load(id, recipe, validate = true) {
    this.recipeId = id;
    this.model = structuredClone(recipe);
    this.deleteArmed = false;
    this.errors = [];
    $("#ed-title").textContent = id === null ? "new recipe (not saved)" : `recipe #${id}`;
    $("#ed-update").disabled = id === null;
    $("#ed-delete").disabled = id === null;
    $("#ed-delete").textContent = "Delete";
    $$("#ed-list li").forEach((li) => li.classList.toggle("selected", Number(li.dataset.recipeId) === id));
    this.renderForm();
    this.syncJson();
    this.status("", "");
    if (validate) this.scheduleValidate();
  }

  // --- tabs --------------------------------------------------------------------------------
  setTab(tab) {
    if (tab === this.tab) return;
    if (tab === "form" && this.jsonError) {
      this.status(`fix the JSON first: ${this.jsonError}`, "error");
      return;
    }
    this.tab = tab;
    for (const b of $$("[data-edtab]")) b.setAttribute("aria-selected", String(b.dataset.edtab === tab));
    $("#ed-form").hidden = tab !== "form";
    $("#ed-json-pane").hidden = tab !== "json";
    if (tab === "form") this.renderForm(); else this.syncJson();
    this.showErrors();
  }

  syncJson() {
    $("#ed-json").value = JSON.stringify(this.model, null, 2);
    this.jsonError = null;
  }

  onJsonInput() {
    try {
      const parsed = JSON.parse($("#ed-json").value);
      if (!parsed || typeof parsed !== "object" || Array.isArray(parsed)) throw new Error("a recipe is a JSON object");
      this.model = parsed;
      this.jsonError = null;
      this.scheduleValidate();
    } catch (err) {
      this.jsonError = err.message;
      this.status(`not valid JSON: ${err.message}`, "error");
    }
  }

  changed() {
    if (this.tab === "json") this.syncJson();
    this.scheduleValidate();
  }

  // --- form ---------------------------------------------------------------------------------
  renderForm() {
    const m = this.model;
    const form = $("#ed-form");
    const ctl = (m.controller = m.controller && typeof m.controller === "object" ? m.controller : {});
    const steps = Array.isArray(m.steps) ? m.steps : (m.steps = []);
    const nameInput = el("input", {type: "text", value: m.name ?? "", dataset: {field: "name"},
      oninput: (e) => { m.name = e.target.value; this.changed(); }});
    const tuning = el("select", {dataset: {field: "controller.tuning"},
      onchange: (e) => { ctl.tuning = e.target.value; this.changed(); }},
    ...["damping_optimum", "symmetrical_optimum"].map((t) => el("option", {value: t, selected: (ctl.tuning || "damping_optimum") === t}, t.replace("_", " "))));
    const check = (key, def, label) => field(label, "", el("input", {type: "checkbox",
      checked: ctl[key] ?? def, dataset: {field: `controller.${key}`},
      onchange: (e) => { ctl[key] = e.target.checked; this.changed(); }}), `controller.${key}`);
    const others = Object.keys(ctl).filter((k) => !["tuning", "feedforward", "friction_compensation"].includes(k));
    form.replaceChildren(
      el("div", {class: "ed-section", dataset: {field: ""}},
        field("name", "", nameInput, "name"),
        el("fieldset", {class: "ctl", dataset: {field: "controller"}},
          el("legend", {}, "controller"),
          field("tuning", "", tuning, "controller.tuning"),
          check("feedforward", false, "feedforward"),
          check("friction_compensation", true, "friction compensation"),
          others.length ? el("span", {class: "muted small-note", title: others.join(", ")},
            `+ ${others.length} more settings (JSON tab)`) : null)),
      el("div", {class: "steps-head"}, el("h3", {}, `steps (${steps.length})`),
        el("select", {id: "ed-add-type"}, ...STEP_TYPES.map((t) => el("option", {value: t}, t))),
        el("button", {type: "button", class: "small", id: "ed-add-step", onclick: () => {
          steps.push(newStep($("#ed-add-type").value));
          this.renderForm();
          this.changed();
        }}, "Add step")),
      el("ol", {class: "ed-steps", dataset: {field: "steps"}}, ...steps.map((s, i) => this.stepRow(s, i))),
    );
    this.showErrors();
  }

  stepRow(step, i) {
    const steps = this.model.steps;
    const type = STEP_FIELDS[step?.type] ? step.type : null;
    const typeSel = el("select", {dataset: {field: `steps.${i}.type`}, onchange: (e) => {
      steps[i] = newStep(e.target.value, step);
      this.renderForm();
      this.changed();
    }}, ...(type ? [] : [el("option", {value: "", selected: true}, String(step?.type ?? "?"))]),
    ...STEP_TYPES.map((t) => el("option", {value: t, selected: t === type}, t)));
    const cells = [];
    for (const [name, kind, unit, def, help] of type ? STEP_FIELDS[type] : []) {
      const path = `steps.${i}.${name}`;
      let input;
      if (kind === "bool") {
        input = el("input", {type: "checkbox", checked: step[name] ?? def, dataset: {field: path},
          onchange: (e) => { step[name] = e.target.checked; this.changed(); }});
      } else {
        input = el("input", {type: "number", step: "any", value: step[name] ?? "",
          placeholder: def === null ? "required" : String(def), dataset: {field: path},
          oninput: (e) => {
            const text = e.target.value.trim();
            if (text === "") delete step[name]; else step[name] = Number(text);
            this.changed();
          }});
      }
      cells.push(field(name, unit, input, path, help));
    }
    const extra = type ? Object.keys(step).filter((k) => k !== "type" && !STEP_FIELDS[type].some((f) => f[0] === k)) : [];
    const move = (d) => {
      const j = i + d;
      if (j < 0 || j >= steps.length) return;
      [steps[i], steps[j]] = [steps[j], steps[i]];
      this.renderForm();
      this.changed();
    };
    return el("li", {class: "ed-step", dataset: {field: `steps.${i}`, index: i}},
      el("span", {class: "idx"}, i),
      field("type", "", typeSel, `steps.${i}.type`),
      ...cells,
      extra.length ? el("span", {class: "muted small-note"}, `+ ${extra.join(", ")} (JSON)`) : null,
      el("span", {class: "step-tools"},
        el("button", {type: "button", class: "small", title: "move up", onclick: () => move(-1)}, "↑"),
        el("button", {type: "button", class: "small", title: "move down", onclick: () => move(1)}, "↓"),
        el("button", {type: "button", class: "small danger", title: "remove step",
          dataset: {removeStep: i}, onclick: () => {
            steps.splice(i, 1);
            this.renderForm();
            this.changed();
          }}, "✕")));
  }

  // --- validation ---------------------------------------------------------------------------
  scheduleValidate() {
    clearTimeout(this.validateTimer);
    this.validateTimer = setTimeout(() => this.validate(), 350);
  }

  async validate() {
    clearTimeout(this.validateTimer);
    if (this.jsonError) return false;
    const seq = ++this.validateSeq;
    this.status("validating…", "busy");
    try {
      const res = await post("/api/recipes/validate", this.model);
      if (seq !== this.validateSeq) return true;
      this.errors = [];
      this.showErrors();
      this.estimate = res.estimated_duration_s;
      this.status(`valid · estimated duration ${duration(res.estimated_duration_s)} (${res.estimated_duration_s.toFixed(1)} s)`, "ok");
      return true;
    } catch (err) {
      if (seq !== this.validateSeq) return false;
      this.failed(err);
      return false;
    }
  }

  failed(err, prefix = "") {
    // a save's error stays until the next edit: no pending validation may clear it
    clearTimeout(this.validateTimer);
    this.validateSeq += 1;
    if (err instanceof ApiError && err.errors.length) {
      this.errors = err.errors.map((e) => ({...e, loc: prefix && e.loc[0] === prefix ? e.loc.slice(1) : e.loc}));
      this.status(`${this.errors.length} error${this.errors.length > 1 ? "s" : ""}: see the marked fields`, "error");
    } else if (err instanceof ApiError && err.status === 409) {
      this.errors = [{loc: ["name"], msg: err.message, type: "conflict"}];
      this.status(err.message, "error");
    } else {
      this.errors = [];
      this.status(err.message, "error");
    }
    this.showErrors();
  }

  /** Each error at the element its loc names (or its nearest named ancestor). */
  showErrors() {
    for (const n of $$(".field-error, .error-general", $("#view-recipes"))) n.remove();
    for (const n of $$(".invalid", $("#view-recipes"))) n.classList.remove("invalid");
    const form = $("#ed-form");
    const general = [];
    for (const e of this.errors) {
      const loc = e.loc[0] === "body" ? e.loc.slice(1) : e.loc;
      let target = null;
      for (let n = loc.length; n > 0 && !target; n--) {
        target = form.querySelector(`[data-field="${CSS.escape(loc.slice(0, n).join("."))}"]`);
      }
      if (!target) { general.push(e); continue; }
      target.classList.add("invalid");
      const holder = target.closest(".fld") || target;
      const note = el("div", {class: "field-error", dataset: {errorFor: locKey(loc)}}, e.msg);
      if (holder.tagName === "LI" || holder.tagName === "OL" || holder.tagName === "FIELDSET") holder.append(note);
      else holder.append(note);
    }
    if (general.length) {
      form.prepend(el("div", {class: "error-general"}, ...general.map((e) =>
        el("div", {class: "field-error", dataset: {errorFor: locKey(e.loc)}}, e.loc.length ? `${locKey(e.loc)}: ${e.msg}` : e.msg))));
    }
    $("#ed-json-errors").replaceChildren(...this.errors.map((e) =>
      el("li", {dataset: {errorFor: locKey(e.loc)}}, el("code", {}, locKey(e.loc) || "recipe"), " ", e.msg)));
    $("#view-recipes").dataset.errors = String(this.errors.length);
  }

  status(text, kind) {
    const node = $("#ed-status");
    node.textContent = text;
    node.dataset.kind = kind;
  }

  // --- store -------------------------------------------------------------------------------
  async save() {
    if (this.jsonError) return this.status(`fix the JSON first: ${this.jsonError}`, "error");
    try {
      const r = await post("/api/recipes", this.model);
      message(`recipe '${r.name}' saved as #${r.id}`);
      await this.refreshList();
      this.load(r.id, r.recipe, false);
      this.status(`saved as #${r.id} · estimated duration ${duration(r.estimated_duration_s)}`, "ok");
      emit("recipes-changed");
    } catch (err) {
      this.failed(err);
    }
  }

  async update() {
    if (this.recipeId === null) return;
    if (this.jsonError) return this.status(`fix the JSON first: ${this.jsonError}`, "error");
    try {
      const r = await put(`/api/recipes/${this.recipeId}`, this.model);
      message(`recipe #${r.id} updated ('${r.name}')`);
      await this.refreshList();
      this.load(r.id, r.recipe, false);
      this.status(`#${r.id} updated · estimated duration ${duration(r.estimated_duration_s)}`, "ok");
      emit("recipes-changed");
    } catch (err) {
      this.failed(err);
    }
  }

  async remove() {
    if (this.recipeId === null) return;
    const button = $("#ed-delete");
    if (!this.deleteArmed) {
      this.deleteArmed = true;
      button.textContent = "Confirm delete";
      setTimeout(() => { this.deleteArmed = false; button.textContent = "Delete"; }, 4000);
      return;
    }
    try {
      const id = this.recipeId;
      await del(`/api/recipes/${id}`);
      message(`recipe #${id} deleted`);
      this.load(null, this.model);
      await this.refreshList();
      emit("recipes-changed");
    } catch (err) {
      this.failed(err);
    }
  }

  async queue() {
    if (this.jsonError) return this.status(`fix the JSON first: ${this.jsonError}`, "error");
    try {
      const run = await post("/api/runs", {recipe: this.model});
      this.status(`queued run ${run.id}`, "ok");
      message(`queued run ${run.id} (${run.recipe_name})`);
    } catch (err) {
      this.failed(err, "recipe");
    }
  }
}

function field(name, unit, input, path, help) {
  return el("label", {class: "fld", title: help || name, dataset: {for: path}},
    el("span", {class: "fld-name"}, name, unit ? el("span", {class: "unit"}, ` ${unit}`) : null), input);
}

// Recipe editor: a form and a JSON tab over one recipe object, validated by the server
// (POST /api/recipes/validate); each 422 error is shown at the input its loc names
// (inputs carry data-field="steps.0.force_n"). The form is built from the server's recipe
// schema (GET /api/schema/recipe): step types, fields, units, defaults, limits.

import { ApiError, del, firstError, get, locKey, post, put } from "./api.js";
import { can, gate, needsText } from "./auth.js";
import { newStep, recipeForm, recipeSchema } from "./schema.js";
import { $, $$, duration, el, emit, fieldLabel, message } from "./util.js";

const SCHEMA_RETRY_MS = 2000;

const TEMPLATE = {
  name: "new recipe",
  controller: {tuning: "damping_optimum", feedforward: false, friction_compensation: true},
  steps: [
    {type: "touchdown", force_n: 200},
    {type: "disk_speed", rpm: 30, duration_s: 5},
    {type: "lift_off"},
  ],
};

export class RecipeEditor {
  constructor() {
    this.model = structuredClone(TEMPLATE);
    this.recipeId = null;
    this.tab = "form";
    this.errors = [];
    this.validateTimer = null;
    this.validateSeq = 0;
    this.deleteArmed = false;
    this.form = null;  // recipeForm(schema), once loaded
    window.tribo.editor = this;
    this.saved = canonical(this.model);  // the recipe as last loaded or saved
    this.pending = null;  // the load an unsaved edit holds back: {what, go}
    $("#ed-new").addEventListener("click", () => this.guard("a new recipe",
      () => this.load(null, structuredClone(TEMPLATE))));
    $("#ed-discard").addEventListener("click", () => this.discardAndGo());
    $("#ed-keep").addEventListener("click", () => this.keepEditing());
    // leaving (or reloading) the page drops the edit: the browser asks first
    window.addEventListener("beforeunload", (e) => {
      if (!this.dirty()) return;
      e.preventDefault();
      e.returnValue = "";
    });
    $("#ed-form").addEventListener("focusin", (e) => this.help(e.target));
    $("#ed-validate").addEventListener("click", () => this.validate());
    $("#ed-save").addEventListener("click", () => this.save());
    $("#ed-update").addEventListener("click", () => this.update());
    $("#ed-delete").addEventListener("click", () => this.remove());
    $("#ed-queue").addEventListener("click", () => this.queue());
    for (const b of $$("[data-edtab]")) b.addEventListener("click", () => this.setTab(b.dataset.edtab));
    $("#ed-json").addEventListener("input", () => this.onJsonInput());
    this.renderForm();
    this.refreshList();
    this.loadSchema();
  }

  async loadSchema() {
    try {
      this.form = recipeForm(await recipeSchema());
    } catch (err) {
      $("#ed-form").replaceChildren(el("div", {class: "error"}, `recipe schema not loaded: ${err.message} (retrying; the JSON tab works)`));
      setTimeout(() => this.loadSchema(), SCHEMA_RETRY_MS);
      return;
    }
    $("#ed-form").dataset.schema = "loaded";
    if (this.tab === "form") this.renderForm();
  }

  /** A viewer's editor: for reading (the console would refuse a validation); says so. */
  readOnly() {
    if (can("operator")) return false;
    this.status(`read only: validating, saving and queueing recipes ${needsText("operator")}`, "");
    return true;
  }

  enter(id) {
    this.readOnly();
    this.refreshList().then(() => {
      if (id !== undefined && Number(id) !== this.recipeId) {
        const r = this.recipes?.find((x) => x.id === Number(id));
        if (r) this.guard(`recipe #${r.id} '${r.name}'`, () => this.load(r.id, r.recipe));
      }
    });
  }

  /** Leaving the tab keeps the edit (this page holds it), but says so. */
  leave() {
    if (this.dirty()) message("recipe editor: unsaved changes kept there (not saved yet)", "info");
  }

  // --- unsaved edits --------------------------------------------------------------------
  /** The recipe differs from the one last loaded or saved (or its JSON does not parse). */
  dirty() {
    return this.jsonError !== null && this.jsonError !== undefined
      || canonical(this.model) !== this.saved;
  }

  /** Run `go` (which replaces the recipe being edited by `what`) at once, or, with unsaved
   * changes, only once the operator has said to discard them. */
  guard(what, go) {
    if (!this.dirty()) {
      this.keepEditing();
      go();
      return true;
    }
    this.pending = {what, go};
    $("#ed-unsaved-text").textContent = `Unsaved changes to ${this.titleText()} would be lost by opening ${what}.`;
    $("#ed-unsaved").hidden = false;
    return false;
  }

  discardAndGo() {
    const pending = this.pending;
    this.keepEditing();
    pending?.go();
  }

  keepEditing() {
    this.pending = null;
    $("#ed-unsaved").hidden = true;
  }

  titleText() {
    const name = typeof this.model?.name === "string" ? ` '${this.model.name}'` : "";
    return this.recipeId === null ? `the new recipe${name}` : `recipe #${this.recipeId}${name}`;
  }

  /** The Recipes tab and the title say whether there are unsaved changes. */
  markDirty() {
    const dirty = this.dirty();
    const tab = $('#tabs a[data-tab="recipes"]');
    tab.dataset.unsaved = String(dirty);
    tab.title = dirty ? "the recipe editor has unsaved changes" : "";
    $("#ed-title").dataset.unsaved = String(dirty);
    $("#view-recipes").dataset.unsaved = String(dirty);
  }

  /** The help of the field in focus, in sight (not only as a tooltip). */
  help(target) {
    const holder = target?.closest?.(".fld");
    const node = $("#ed-help");
    if (!holder) return;
    node.textContent = holder.dataset.help || "";
    node.dataset.for = holder.dataset.for || "";
  }

  async refreshList() {
    try {
      this.recipes = await get("/api/recipes");
    } catch (err) {
      message(`recipes: ${err.message}`, "error");
      return;
    }
    // a recipe the current rig refuses: marked, its first error as text and tooltip
    $("#ed-list").replaceChildren(...this.recipes.map((r) => el("li", {
      class: `${r.id === this.recipeId ? "selected" : ""}${r.valid ? "" : " invalid-recipe"}`,
      dataset: {recipeId: r.id, valid: String(r.valid)},
      title: r.valid ? "" : `not valid on this rig: ${firstError(r)}`,
      onclick: () => this.guard(`recipe #${r.id} '${r.name}'`, () => this.load(r.id, r.recipe))},
    el("span", {class: "name"}, r.name),
    r.valid ? el("span", {class: "muted num"}, duration(r.estimated_duration_s))
      : el("span", {class: "badge failed", title: firstError(r)}, "invalid"),
    r.valid ? null : el("span", {class: "recipe-error"}, firstError(r)))));
    if (!this.recipes.length) $("#ed-list").append(el("li", {class: "muted"}, "none saved yet"));
  }

  /** Edit `recipe` (saved as `id`, or null); validate unless the server just did. */
  load(id, recipe, validate = true) {
    this.recipeId = id;
    this.model = structuredClone(recipe);
    this.deleteArmed = false;
    this.errors = [];
    $("#ed-title").textContent = id === null ? "new recipe (not saved)" : `recipe #${id}`;
    gate($("#ed-update"), id === null);
    gate($("#ed-delete"), id === null);
    $("#ed-delete").textContent = "Delete";
    $$("#ed-list li").forEach((li) => li.classList.toggle("selected", Number(li.dataset.recipeId) === id));
    this.renderForm();
    this.syncJson();
    this.saved = canonical(this.model);
    this.markDirty();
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
    this.markDirty();
  }

  changed() {
    if (this.tab === "json") this.syncJson();
    this.markDirty();
    this.scheduleValidate();
  }

  // --- form (built from the schema) -------------------------------------------------------
  renderForm() {
    const form = $("#ed-form");
    const spec = this.form;
    if (!spec) {
      form.replaceChildren(el("div", {class: "muted"}, "loading the recipe schema…"));
      return;
    }
    const m = this.model;
    const ctl = (m.controller = m.controller && typeof m.controller === "object" ? m.controller : {});
    const steps = Array.isArray(m.steps) ? m.steps : (m.steps = []);
    // switches and choices in sight, the numeric fine-tuning folded away
    const main = spec.controller.filter((f) => f.kind !== "number");
    const more = spec.controller.filter((f) => f.kind === "number");
    const known = new Set(spec.controller.map((f) => f.name));
    const others = Object.keys(ctl).filter((k) => !known.has(k));
    form.replaceChildren(
      el("div", {class: "ed-section", dataset: {field: ""}},
        this.input(spec.name, m, "name"),
        el("fieldset", {class: "ctl", dataset: {field: "controller"}},
          el("legend", {}, "controller"),
          ...main.map((f) => this.input(f, ctl, `controller.${f.name}`)),
          more.length ? el("details", {class: "ctl-more"},
            el("summary", {}, `${more.length} more settings`),
            el("div", {class: "ctl-more-fields"}, ...more.map((f) => this.input(f, ctl, `controller.${f.name}`)))) : null,
          others.length ? el("span", {class: "muted small-note", title: others.join(", ")},
            `+ ${others.length} unknown (JSON tab)`) : null)),
      el("div", {class: "steps-head"}, el("h3", {}, `steps (${steps.length})`),
        el("select", {id: "ed-add-type"}, ...spec.types.map((t) => el("option", {value: t, title: spec.steps[t].description}, t))),
        el("button", {type: "button", class: "small", id: "ed-add-step", onclick: () => {
          steps.push(newStep(spec, $("#ed-add-type").value));
          this.renderForm();
          this.changed();
        }}, "Add step")),
      el("ol", {class: "ed-steps", dataset: {field: "steps"}}, ...steps.map((s, i) => this.stepRow(s, i))),
    );
    this.showErrors();
  }

  /** One field's input, bound to obj[f.name]; data-field = path (where errors land). */
  input(f, obj, path) {
    const set = (v) => {
      if (v === undefined) delete obj[f.name]; else obj[f.name] = v;
      this.changed();
    };
    let input;
    if (f.kind === "bool") {
      input = el("input", {type: "checkbox", checked: obj[f.name] ?? f.default ?? false, dataset: {field: path},
        onchange: (e) => set(e.target.checked)});
    } else if (f.kind === "enum") {
      const value = obj[f.name] ?? f.default;
      input = el("select", {dataset: {field: path}, onchange: (e) => set(e.target.value)},
        ...(f.options.includes(value) ? [] : [el("option", {value: "", selected: true}, String(value ?? "–"))]),
        ...f.options.map((o) => el("option", {value: o, selected: o === value}, String(o).replaceAll("_", " "))));
    } else if (f.kind === "number") {
      input = el("input", {type: "number", step: "any", value: obj[f.name] ?? "",
        min: f.minimum ?? f.exclusiveMinimum, max: f.maximum ?? f.exclusiveMaximum,
        placeholder: f.default !== undefined && f.default !== null ? String(f.default) : f.required ? "required" : "auto",
        dataset: {field: path},
        oninput: (e) => {
          const text = e.target.value.trim();
          set(text === "" ? undefined : Number(text));
        }});
    } else {
      input = el("input", {type: "text", value: obj[f.name] ?? "", maxlength: f.maxLength,
        dataset: {field: path}, oninput: (e) => set(e.target.value)});
    }
    return field(f, input, path);
  }

  stepRow(step, i) {
    const spec = this.form;
    const steps = this.model.steps;
    const type = spec.steps[step?.type] ? step.type : null;
    const typeSel = el("select", {dataset: {field: `steps.${i}.type`}, onchange: (e) => {
      steps[i] = newStep(spec, e.target.value, step);
      this.renderForm();
      this.changed();
    }}, ...(type ? [] : [el("option", {value: "", selected: true}, String(step?.type ?? "?"))]),
    ...spec.types.map((t) => el("option", {value: t, selected: t === type, title: spec.steps[t].description}, t)));
    const fields = type ? spec.steps[type].fields : [];
    const extra = type ? Object.keys(step).filter((k) => k !== "type" && !fields.some((f) => f.name === k)) : [];
    const move = (d) => {
      const j = i + d;
      if (j < 0 || j >= steps.length) return;
      [steps[i], steps[j]] = [steps[j], steps[i]];
      this.renderForm();
      this.changed();
    };
    return el("li", {class: "ed-step", dataset: {field: `steps.${i}`, index: i}, title: type ? spec.steps[type].description : ""},
      el("span", {class: "idx", title: `step ${i + 1}`}, i + 1),
      field({name: "type", description: "the step's type"}, typeSel, `steps.${i}.type`),
      ...fields.map((f) => this.input(f, step, `steps.${i}.${f.name}`)),
      extra.length ? el("span", {class: "muted small-note"}, `+ ${extra.join(", ")} (JSON)`) : null,
      type ? el("div", {class: "step-desc"}, spec.steps[type].description) : null,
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
    if (this.readOnly()) return false;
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

  /** A pending or running validation is dropped: a save's answer (which the server
   * validated itself) must not be overwritten by an older validation's. */
  dropValidation() {
    clearTimeout(this.validateTimer);
    this.validateSeq += 1;
  }

  failed(err, prefix = "") {
    // a save's error stays until the next edit: no pending validation may clear it
    this.dropValidation();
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
      target.closest("details")?.setAttribute("open", "");  // an error in folded settings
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
    this.dropValidation();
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
    this.dropValidation();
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

/** The field's limits and default, short: shown under its input. */
function limits(f) {
  const u = f.unit ? ` ${f.unit}` : "";
  const parts = [
    f.minimum !== undefined ? `≥ ${f.minimum}` : null, f.exclusiveMinimum !== undefined ? `> ${f.exclusiveMinimum}` : null,
    f.maximum !== undefined ? `≤ ${f.maximum}` : null, f.exclusiveMaximum !== undefined ? `< ${f.exclusiveMaximum}` : null,
  ].filter(Boolean);
  const def = f.required ? "required" : f.default !== undefined && f.default !== null
    ? `default ${f.default}${f.kind === "number" ? u : ""}` : null;
  return [parts.join(", "), def].filter(Boolean).join(" · ");
}

/** The field's help: its JSON name, the schema's description, limits and default. */
function describe(f) {
  return [f.name, f.description, limits(f)].filter(Boolean).join(" · ");
}

/**
 * One form cell: the label with its unit said once ("duration s", not "duration_s s"), the
 * input, and under it the limits and default in sight (replaced by the field's error when
 * there is one: the cell keeps its width and height, the columns do not move). The full
 * help (the schema's description) is the tooltip, and the help line's text while the
 * field has the focus.
 */
function field(f, input, path) {
  const [label, unit] = fieldLabel(f.name, f.unit || "");
  const help = describe(f);
  return el("label", {class: `fld fld-${f.kind || "enum"}`, title: help, dataset: {for: path, help}},
    el("span", {class: "fld-name"}, label, unit ? el("span", {class: "unit"}, ` ${unit}`) : null), input,
    el("span", {class: "fld-hint"}, f.kind ? limits(f) || "\u00a0" : "\u00a0"));
}

/** The recipe as a string with its keys sorted (and the sections the form adds when they
 * are missing counted as empty): equal for equal recipes, whatever the keys' order. */
function canonical(recipe) {
  const sort = (v) => (Array.isArray(v) ? v.map(sort) : v && typeof v === "object"
    ? Object.fromEntries(Object.keys(v).sort().map((k) => [k, sort(v[k])])) : v);
  if (!recipe || typeof recipe !== "object" || Array.isArray(recipe)) return JSON.stringify(recipe);
  return JSON.stringify(sort({controller: {}, steps: [], ...recipe}));
}

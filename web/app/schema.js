// The recipe's JSON schema (GET /api/schema/recipe: pydantic's Recipe.model_json_schema(),
// with `unit` on every property whose name carries one), fetched once for the page: read
// into what the editor's form needs (the step types in the server's order and, for each,
// its fields), and the step types' labels and traits (its `x-step-types`, defined with each
// step on the server: nothing here restates them).

import { get } from "./api.js";

export const STEP_TYPES_KEY = "x-step-types";
/** The type of the step that ends every run (a run's records name it; no recipe does). */
export const SAFE_STOP = "safe_stop";

const stepTypes = new Map();  // type -> {label, traits}
let schemaLoad = null;

/** The schema, fetched on the first call (again after one that failed). */
export function recipeSchema() {
  schemaLoad ??= get("/api/schema/recipe").then((schema) => {
    for (const [type, info] of Object.entries(schema[STEP_TYPES_KEY] || {})) stepTypes.set(type, info);
    return schema;
  }, (err) => {
    schemaLoad = null;
    throw err;
  });
  return schemaLoad;
}

/** A step type as people read it ("safe stop"); the type itself until the schema is in. */
export const stepTypeLabel = (type) => stepTypes.get(type)?.label ?? type;

/** The step types with `trait` (a name of the server's traits: "sets_force", ...). */
export const stepTypesWith = (trait) =>
  new Set([...stepTypes].filter(([, info]) => info.traits?.[trait]).map(([type]) => type));

/**
 * A field: {name, kind: "number" | "bool" | "enum" | "text", unit, default (undefined:
 * none), required, nullable, description, minimum, maximum, exclusiveMinimum,
 * exclusiveMaximum, options (enum), maxLength}.
 */
export function fieldSpec(name, prop, required) {
  // a nullable field (anyOf [{type...}, {type: "null"}]) takes its type and limits from
  // the other branch; its description, default and unit are on the property itself
  const branches = prop.anyOf || [prop];
  const branch = branches.find((b) => b.type !== "null") || {};
  const options = prop.enum || branch.enum;
  const type = branch.type;
  const kind = options ? "enum" : type === "boolean" ? "bool"
    : type === "number" || type === "integer" ? "number" : "text";
  return {
    name, kind, options, unit: prop.unit || "", required,
    default: "default" in prop ? prop.default : undefined,
    nullable: branches.some((b) => b.type === "null"),
    description: prop.description || "", integer: type === "integer",
    minimum: branch.minimum, maximum: branch.maximum,
    exclusiveMinimum: branch.exclusiveMinimum, exclusiveMaximum: branch.exclusiveMaximum,
    maxLength: branch.maxLength,
  };
}

function fieldsOf(model) {
  const required = new Set(model?.required || []);
  return Object.entries(model?.properties || {}).filter(([name]) => name !== "type")
    .map(([name, prop]) => fieldSpec(name, prop, required.has(name)));
}

/** {name: field, controller: [field], steps: {type: {description, fields}}, types: [type]} */
export function recipeForm(schema) {
  const defs = schema.$defs || {};
  const deref = (node) => (node && node.$ref ? defs[node.$ref.split("/").pop()] : node);
  const props = schema.properties || {};
  const items = props.steps?.items || {};
  const mapping = items.discriminator?.mapping || {};
  const byRef = Object.fromEntries(Object.entries(mapping).map(([type, ref]) => [ref, type]));
  // the server's order (oneOf), then any type only the mapping names
  const types = [...(items.oneOf || []).map((o) => byRef[o.$ref]).filter(Boolean),
    ...Object.keys(mapping)].filter((t, i, a) => a.indexOf(t) === i);
  const steps = {};
  for (const type of types) {
    const model = deref({$ref: mapping[type]});
    steps[type] = {description: model?.description || "", fields: fieldsOf(model)};
  }
  const required = new Set(schema.required || []);
  return {
    name: fieldSpec("name", props.name || {type: "string"}, required.has("name")),
    controller: fieldsOf(deref(props.controller)),
    steps, types,
  };
}

/** A required number without a default: 1, brought within the field's limits. */
export function startValue(f) {
  let v = 1;
  if (f.minimum !== undefined) v = Math.max(v, f.minimum);
  if (f.exclusiveMinimum !== undefined && v <= f.exclusiveMinimum) v = f.exclusiveMinimum + 1;
  if (f.maximum !== undefined) v = Math.min(v, f.maximum);
  return v;
}

/** A new step of `type`: its schema defaults, a start value for a required number; the
 * values of `from` (the step it replaces) where the new type has the field too. */
export function newStep(form, type, from = {}) {
  const step = {type};
  for (const f of form.steps[type]?.fields || []) {
    if (from[f.name] !== undefined) step[f.name] = from[f.name];
    else if (f.default !== undefined && f.default !== null) step[f.name] = f.default;
    else if (f.required) step[f.name] = f.kind === "number" ? startValue(f) : f.kind === "bool" ? false : "";
  }
  return step;
}

// fetch() wrappers for the console's REST API.

export class ApiError extends Error {
  constructor(status, detail, text) {
    super(describe(detail) || text || `HTTP ${status}`);
    this.status = status;
    this.detail = detail;
  }

  /** The 422 list [{loc, msg, type}], or [] for a plain message. */
  get errors() {
    return Array.isArray(this.detail) ? this.detail : [];
  }
}

export function locKey(loc) {
  return (loc || []).join(".");
}

/** "steps.0.force_n: 5000 N exceeds ...": a saved recipe's first error (GET /api/recipes). */
export function firstError(recipe) {
  const e = recipe.errors?.[0];
  if (!e) return "";
  return e.loc?.length ? `${locKey(e.loc)}: ${e.msg}` : e.msg;
}

export function describe(detail) {
  if (detail === undefined || detail === null) return "";
  if (typeof detail === "string") return detail;
  if (Array.isArray(detail)) {
    return detail.map((e) => (e.loc && e.loc.length ? `${locKey(e.loc)}: ${e.msg}` : e.msg))
      .join("; ");
  }
  return JSON.stringify(detail);
}

export async function api(method, path, body) {
  const init = {method, headers: {accept: "application/json"}};
  if (body !== undefined) {
    init.headers["content-type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  const res = await fetch(path, init);
  const text = await res.text();
  let data = null;
  if (text) {
    try { data = JSON.parse(text); } catch { data = text; }
  }
  if (!res.ok) {
    throw new ApiError(res.status, data && typeof data === "object" ? data.detail : data, text);
  }
  return data;
}

export const get = (path) => api("GET", path);
export const post = (path, body) => api("POST", path, body);
export const put = (path, body) => api("PUT", path, body);
export const del = (path) => api("DELETE", path);

// fetch() wrappers for the console's REST API. A 401 (no session, or one that ended) calls
// the handler auth.js sets, which brings the login page; a refused change (403) is said in
// the header whichever view sent it. The live stream's close for ended credentials (1008)
// goes to the same handler (reportUnauthorized).

import { message } from "./util.js";

let unauthorized = null;

/** `fn(sentAt)` on each 401 of a call outside /api/auth/ (those handle their own), and on
 * each reportUnauthorized; sentAt: performance.now() when the request was sent. */
export function onUnauthorized(fn) {
  unauthorized = fn;
}

/** The credentials a request (or a socket) sent at `sentAt` (performance.now()) were
 * refused: the same as a 401 of an API call. */
export function reportUnauthorized(sentAt) {
  unauthorized?.(sentAt);
}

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

/** fetch(path, init) and its body as text; an error status throws an ApiError (a 401 and a
 * refused change handled as said above). */
async function request(method, path, init) {
  const sentAt = performance.now();
  const res = await fetch(path, {...init, method});
  const text = await res.text();
  if (!res.ok) {
    let data = text || null;
    try { data = JSON.parse(text); } catch { /* not JSON: the text itself */ }
    const error = new ApiError(res.status, data && typeof data === "object" ? data.detail : data, text);
    if (res.status === 401 && !path.startsWith("/api/auth/")) reportUnauthorized(sentAt);
    if (res.status === 403 && method !== "GET") message(`refused: ${error.message}`, "error");
    throw error;
  }
  return text;
}

export async function api(method, path, body) {
  const init = {headers: {accept: "application/json"}};
  if (body !== undefined) {
    init.headers["content-type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  const text = await request(method, path, init);
  if (!text) return null;
  try { return JSON.parse(text); } catch { return text; }
}

/** GET a non-JSON resource (a CSV) as text, with the API's 401 and error handling. */
export const getText = (path, accept = "*/*") => request("GET", path, {headers: {accept}});

export const get = (path) => api("GET", path);
export const post = (path, body) => api("POST", path, body);
export const put = (path, body) => api("PUT", path, body);
export const del = (path) => api("DELETE", path);

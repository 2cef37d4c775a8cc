// Who is at the console: the login page (shown when /api/auth/me, or any API call later,
// answers 401), the header's user menu, the local-mode notice, and the role gates of the
// controls (data-needs="operator|admin": disabled, with a title naming the role, for an
// account below it; the server refuses anyway, this only spares the surprise).
// Each change is announced on the views' bus: emit("auth", {state: "in", me}) after a login,
// {state: "login", me: null} when the login page comes up (synchronously, from the 401 or
// the stream's close that brought it), so that the views drop what the last account saw.

import { ApiError, get, onUnauthorized, post } from "./api.js";
import { $, $$, emit, message } from "./util.js";

const RANK = {viewer: 0, operator: 1, admin: 2};
const RETRY_MS = 2000;

export const session = {me: null};
let signedInAt = -Infinity;  // performance.now() when the session was known good

/** Whether the account may do what `role` may. */
export function can(role) {
  const me = session.me;
  return !!me && (RANK[me.role] ?? -1) >= (RANK[role] ?? Infinity);
}

export function needsText(role) {
  const me = session.me;
  return `needs the ${role} role${me ? ` (${me.name} is ${me.role})` : ""}`;
}

// each gated control's own state (what its view wants), kept apart from the role's veto so
// that another account's login re-evaluates it
const own = new WeakMap();

function ownState(node) {
  if (!own.has(node)) own.set(node, {disabled: node.disabled, title: node.getAttribute("title") ?? ""});
  return own.get(node);
}

function render(node, s) {
  const role = node.dataset.needs;
  const refused = Boolean(role) && !can(role);
  node.disabled = refused || s.disabled;
  node.title = refused ? needsText(role) : s.title;
  if (refused) node.dataset.refused = role; else delete node.dataset.refused;
}

/** Set a control's disabled state (and title; undefined: keep its own) under its role gate. */
export function gate(node, disabled, title) {
  const s = ownState(node);
  s.disabled = Boolean(disabled);
  if (title !== undefined) s.title = title;
  render(node, s);
}

export function applyRoles(root = document) {
  for (const node of $$("[data-needs]", root)) {
    if (node.tagName === "A") node.hidden = !can(node.dataset.needs);  // a tab: hidden
    else render(node, ownState(node));
  }
}

/**
 * Find out who is asking, showing the login page until someone is: `onIn(me)` is called
 * after each login (and once at once when already logged in or in the local mode).
 */
export function initAuth(onIn) {
  const form = $("#login-form");
  let waiting = false;  // the login page is up
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    const name = $("#login-name").value.trim();
    const pw = $("#login-password");
    const button = $("#login-submit");
    button.disabled = true;
    showError("");
    try {
      // the password goes from the input into the request body and nowhere else
      const me = await post("/api/auth/login", {name, password: pw.value});
      pw.value = "";
      waiting = false;
      signedIn(me, onIn);
    } catch (err) {
      pw.value = "";
      pw.focus();
      showError(err instanceof ApiError ? err.message : `the console does not answer: ${err.message}`);
    } finally {
      button.disabled = false;
    }
  });
  $("#logout").addEventListener("click", logout);
  // a session that ended (expired, logged out elsewhere): back to the login page
  onUnauthorized((sentAt) => {
    // a request sent before the login came back without its cookie: not a session's end
    if (waiting || sentAt < signedInAt) return;
    waiting = true;
    showLogin(session.me ? "your session has ended: log in again" : "");
  });
  const ask = async () => {
    let me;
    try {
      me = await get("/api/auth/me");
    } catch (err) {
      if (err instanceof ApiError && err.status === 401) {
        waiting = true;
        showLogin("");
        return;
      }
      $("#login").hidden = false;
      $("#login-status").textContent = `the console does not answer (${err.message}): retrying…`;
      setTimeout(ask, RETRY_MS);
      return;
    }
    signedIn(me, onIn);
  };
  ask();
}

function signedIn(me, onIn) {
  signedInAt = performance.now();
  session.me = me;
  window.tribo.auth = {state: "in", me};
  document.body.dataset.auth = "in";
  document.body.dataset.role = me.role;
  document.body.dataset.local = String(me.local_mode);
  $("#login").hidden = true;
  $("#login-status").textContent = "";
  renderUser(me);
  applyRoles();
  emit("auth", {state: "in", me});
  onIn(me);
}

function showLogin(note) {
  window.tribo.auth = {state: "login", me: null};
  document.body.dataset.auth = "login";
  $("#login").hidden = false;
  $("#login-status").textContent = note;
  if (session.me?.name) $("#login-name").value = session.me.name;
  showError("");
  ($("#login-name").value ? $("#login-password") : $("#login-name")).focus();
  emit("auth", {state: "login", me: null});
}

function showError(text) {
  const node = $("#login-error");
  node.textContent = text;
  node.hidden = !text;
}

function renderUser(me) {
  $("#user-name").textContent = `${me.name} · ${me.role}`;
  $("#user-name").title = me.local_mode ? "the local mode: no accounts exist"
    : `logged in as ${me.name} (${me.role}, via ${me.via})`;
  $("#user-rig").textContent = `rig: ${me.rig_name}`;
  $("#logout").hidden = me.via !== "session";  // a token or the local mode has no session
  $("#local-mode").hidden = !me.local_mode;
}

async function logout() {
  const button = $("#logout");
  button.disabled = true;
  try {
    await post("/api/auth/logout");
  } catch (err) {
    if (!(err instanceof ApiError && err.status === 401)) {  // 401: it had ended already
      button.disabled = false;
      message(`log out failed: ${err.message}`, "error");
      return;
    }
  }
  // a fresh page: no timer, stream or data of the account that left stays behind
  location.reload();
}

// The operator dashboard: hash routes #/live, #/recipes[/id], #/runs, #/runs/{id}, #/commissioning,
// #/rig, #/audit (admins).
// Nothing starts (no poll, no stream) until auth.js knows who is asking: the login page
// until then. window.tribo exposes the live counters and view state to tests and benchmarks.

import { AuditView } from "./audit.js";
import { initAuth } from "./auth.js";
import { CommissioningView } from "./commissioning.js";
import { RunControl } from "./control.js";
import { RecipeEditor } from "./editor.js";
import { RunPage, RunsView } from "./history.js";
import { LiveView } from "./live.js";
import { RigView } from "./rig.js";
import { initSimFaults } from "./sim_faults.js";
import { $$ } from "./util.js";

window.tribo = {stats: {}, ready: false};

let views = null;
let current = null;

function start() {
  const live = new LiveView();
  const control = new RunControl();
  initSimFaults();
  views = {
    live: {enter: () => live.group.resize()},
    recipes: new RecipeEditor(),
    runs: new RunsView(),
    run: new RunPage(),
    commissioning: new CommissioningView(),
    rig: new RigView(),
    audit: new AuditView(),
  };
  window.tribo.control = control;
  window.tribo.commissioning = views.commissioning;
  window.addEventListener("hashchange", route);
}

function route() {
  const parts = location.hash.replace(/^#\/?/, "").split("/").filter(Boolean);
  let name = parts[0] || "live";
  let arg;
  if (name === "runs" && parts[1]) { name = "run"; arg = parts[1]; }
  else if (name === "recipes" && parts[1]) arg = parts[1];
  if (!(name in views)) name = "live";
  if (current && current !== name) views[current].leave?.();
  for (const v of $$(".view")) v.hidden = v.dataset.view !== name;
  const tab = name === "run" ? "runs" : name;
  for (const a of $$("#tabs a")) a.classList.toggle("active", a.dataset.tab === tab);
  current = name;
  document.body.dataset.view = name;
  views[name].enter?.(arg);
}

// after each login (another account may have logged in after a session ended): the views
// start once, the current one is entered again for the account's eyes
initAuth(() => {
  if (!views) start();
  route();
  window.tribo.ready = true;
});

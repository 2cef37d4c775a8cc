// The operator dashboard: hash routes #/live, #/recipes[/id], #/runs, #/runs/{id}, #/commissioning,
// #/rig.
// window.tribo exposes the live counters and view state to tests and benchmarks.

import { CommissioningView } from "./commissioning.js";
import { RunControl } from "./control.js";
import { RecipeEditor } from "./editor.js";
import { RunPage, RunsView } from "./history.js";
import { LiveView } from "./live.js";
import { RigView } from "./rig.js";
import { $$ } from "./util.js";

window.tribo = {stats: {}, ready: false};

const live = new LiveView();
const control = new RunControl();
const views = {
  live: {enter: () => live.group.resize()},
  recipes: new RecipeEditor(),
  runs: new RunsView(),
  run: new RunPage(),
  commissioning: new CommissioningView(),
  rig: new RigView(),
};
window.tribo.control = control;
window.tribo.commissioning = views.commissioning;

let current = null;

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

window.addEventListener("hashchange", route);
route();
window.tribo.ready = true;

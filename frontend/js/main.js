// The seasnake dashboard: wires the panels together. No build step: plain ES modules.
import { api } from "./api.js";
import { $ } from "./ui.js";
import * as terrains from "./terrains.js";
import * as missions from "./missions.js";
import * as runs from "./runs.js";

async function health() {
  const h = $("#health");
  try {
    const r = await api.health();
    h.textContent = `server ok (v${r.version}), ${r.runs_running} running, ${r.runs_queued} queued`;
    h.className = "pill ok";
  } catch (e) {
    h.textContent = `server down: ${e.message}`;
    h.className = "pill down";
  }
}

async function viewer() {
  const status = $("#viewer-status");
  try {
    const v = await api.viewer();
    if (v.enabled) {
      const frame = $("#viewer-frame");
      frame.src = v.url;
      frame.hidden = false;
      status.replaceChildren("Draw waypoints on the terrain and play back runs here (", Object.assign(
        document.createElement("a"), { href: v.url, target: "_blank", rel: "noopener", textContent: "open in its own tab" }), ").");
    } else {
      status.textContent = v.error || "The 3D viewer is off (started without a viewer port).";
    }
  } catch (e) {
    status.textContent = `viewer: ${e.message}`;
  }
}

async function main() {
  terrains.init();
  missions.init();
  runs.init();
  health();
  setInterval(health, 5000);
  viewer();
  await terrains.refresh();
  await missions.refresh();
  await runs.refresh();
  document.body.dataset.ready = "1";
  setInterval(() => {
    if (document.hidden) return;
    terrains.refresh().catch(() => {});
    missions.refresh().catch(() => {});
  }, 5000);
}

main();

// Missions panel: list; YAML editor that the server validates (its field errors shown beside it).
import { api } from "./api.js";
import { $, el, showError, when, emit, on } from "./ui.js";
import { state as terrainState } from "./terrains.js";

export const state = { missions: [], editing: null };

const TEMPLATE = `version: 1
name: my mission
sensor_noise: false
start:
  position_ned_m: [0.0, 0.0, 20.0]
segments:
  - type: joystick
    duration_s: 30.0
    schedule:
      - {t_start_s: 2.0, t_end_s: 20.0, surge: 1.0}
`;

function terrainName(id) {
  if (!id) return "–";
  const t = terrainState.terrains.find((x) => x.id === id);
  return t ? t.name : id;
}

function render() {
  const body = $("#mission-list tbody");
  body.replaceChildren(...state.missions.map((m) =>
    el("tr", { "data-testid": "mission-row", "data-id": m.id, class: state.editing === m.id ? "selected" : null },
      el("td", { "data-testid": "mission-name" }, m.name),
      el("td", {}, terrainName(m.terrain)),
      el("td", {}, m.spec.segments.map((s) => s.type).join(", ")),
      el("td", {}, when(m.updated_at)),
      el("td", {},
        el("button", { class: "secondary", type: "button", "data-testid": "mission-edit", onclick: () => edit(m) }, "Edit"),
        " ",
        el("button", { type: "button", "data-testid": "mission-run", onclick: () => emit("run-mission", m.id) }, "Run"),
        " ",
        el("button", { class: "secondary", type: "button", "data-testid": "mission-delete", onclick: () => remove(m) }, "Delete")))));
  if (!state.missions.length) body.append(el("tr", {}, el("td", { colspan: 5, class: "muted" }, "no missions yet")));
}

function setEditing(m) {
  state.editing = m ? m.id : null;
  $("#mission-editing").textContent = m ? `editing: ${m.name}` : "new mission";
  $("#mission-save").textContent = m ? "Save changes" : "Save as new";
  render();
}

function setErrors(err) {
  showError($("#mission-errors"), err);
  $("#mission-text").classList.toggle("invalid", Boolean(err));
}

function edit(m) {
  $("#mission-text").value = m.yaml;
  setErrors(null);
  $("#mission-status").textContent = "";
  setEditing(m);
}

async function remove(m) {
  if (!confirm(`Delete mission ${m.name}? Its runs stay.`)) return;
  try {
    await api.deleteMission(m.id);
    if (state.editing === m.id) setEditing(null);
    await refresh();
  } catch (e) {
    setErrors(e);
  }
}

let shown = null; // the list as last drawn (JSON)

// Re-read the list; redraw only if it changed (it is polled: the 3D viewer adds to it too).
export async function refresh() {
  const next = await api.missions();
  const text = JSON.stringify(next);
  if (text === shown) return;
  shown = text;
  state.missions = next;
  render();
  emit("missions", state.missions);
}

export function init() {
  $("#mission-text").value = TEMPLATE;
  setEditing(null);
  $("#mission-new").addEventListener("click", () => {
    $("#mission-text").value = TEMPLATE;
    setErrors(null);
    $("#mission-status").textContent = "";
    setEditing(null);
  });
  $("#mission-validate").addEventListener("click", async () => {
    try {
      const r = await api.validateMission($("#mission-text").value);
      setErrors(null);
      $("#mission-status").textContent = `valid: ${r.spec.segments.length} segment(s)`;
    } catch (e) {
      $("#mission-status").textContent = "invalid";
      setErrors(e);
    }
  });
  $("#mission-save").addEventListener("click", async () => {
    const text = $("#mission-text").value;
    try {
      const m = state.editing ? await api.updateMission(state.editing, text) : await api.createMission(text);
      setErrors(null);
      $("#mission-status").textContent = `saved ${m.name}`;
      await refresh();
      edit(m);
      $("#mission-status").textContent = `saved ${m.name}`;
    } catch (e) {
      $("#mission-status").textContent = "not saved";
      setErrors(e);
    }
  });
  on("terrains", render);
}

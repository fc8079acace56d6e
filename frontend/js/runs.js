// Runs panel: start a run of a mission, live progress (polls /api/runs/{id}), cancel, the
// summary table, downloads and the PNG plots of the selected run; the list of runs.
import { api } from "./api.js";
import { $, el, showError, fmt, when, on } from "./ui.js";
import { state as missionState } from "./missions.js";

const ACTIVE = ["queued", "running"];
const POLL_MS = 500;
const LIST_MS = 3000;
const state = { runs: [], current: null, timer: null };

// summary keys shown first, with units in their names; the rest follow
const SUMMARY_ORDER = ["status", "duration_s", "distance_m", "coverage", "min_clearance_m", "cross_track_rms_m",
  "cross_track_max_m", "standoff_rms_m", "standoff_max_m", "energy_J", "propulsive_power_mean_W",
  "electrical_energy_J", "electrical_power_mean_W", "hotel_energy_J", "power_assumptions", "thrust_impulse_Ns",
  "collisions", "saturation_events", "warnings", "wall_time_s", "real_time_factor"];
// what the energy keys mean (the row's tooltip and label): energy_J is the ideal (actuator-disk)
// propulsive energy, a lower bound; the electrical figures rest on the robot file's [power]
const SUMMARY_LABEL = {
  energy_J: "ideal propulsive energy [Wh]",
  propulsive_power_mean_W: "ideal propulsive power, mean [W]",
  electrical_energy_J: "electrical energy [Wh] (assumptions below)",
  electrical_power_mean_W: "electrical power, mean [W]",
  hotel_energy_J: "hotel energy [Wh]",
  power_assumptions: "power assumptions (robot file)",
};
// a nested dict (power_assumptions) as "name value, ..." in one row (one row per summary key)
const nested = (d) => Object.entries(d).map(([k, v]) => `${k} ${fmt(v)}`).join(", ");
const WH_KEYS = ["energy_J", "electrical_energy_J", "hotel_energy_J"];

function summaryRow(k, v, label = k) {
  let text = fmt(v);
  if (k === "coverage" && typeof v === "number") text = `${(100 * v).toFixed(1)} %`;
  else if (v && typeof v === "object" && !Array.isArray(v)) text = nested(v);
  else if (WH_KEYS.includes(k) && typeof v === "number") text = fmt(v / 3600, 2);
  return el("tr", { "data-testid": "summary-row", "data-key": k, title: k },
    el("th", {}, label), el("td", { class: "num" }, text));
}

function renderSelect() {
  const sel = $("#run-mission");
  const keep = sel.value;
  sel.replaceChildren(...missionState.missions.map((m) => el("option", { value: m.id }, m.name)));
  if (keep && missionState.missions.some((m) => m.id === keep)) sel.value = keep;
}

function renderList() {
  const body = $("#run-list tbody");
  body.replaceChildren(...[...state.runs].reverse().map((r) =>
    el("tr", { "data-testid": "run-row", "data-id": r.id, class: state.current && state.current.id === r.id ? "selected" : null },
      el("td", {}, r.id),
      el("td", {}, r.mission_name),
      el("td", {}, el("span", { class: `pill ${r.status}`, "data-testid": "run-row-status" }, r.status)),
      el("td", { class: "num" }, `${Math.round(100 * r.progress)} %`),
      el("td", {}, when(r.created_at)),
      el("td", {},
        el("button", { class: "secondary", type: "button", "data-testid": "run-view", onclick: () => select(r.id) }, "Show"),
        " ",
        ACTIVE.includes(r.status) ? null : el("button", {
          class: "secondary", type: "button", "data-testid": "run-delete", onclick: () => remove(r),
        }, "Delete")))));
  if (!state.runs.length) body.append(el("tr", {}, el("td", { colspan: 6, class: "muted" }, "no runs yet")));
}

function renderSummary(run) {
  const body = $("#run-summary tbody");
  const s = run.summary;
  if (!s) {
    body.replaceChildren(el("tr", {}, el("td", { class: "muted" },
      ACTIVE.includes(run.status) ? "the summary appears when the run ends" : "no summary")));
    return;
  }
  const keys = [...SUMMARY_ORDER.filter((k) => k in s), ...Object.keys(s).filter((k) => !SUMMARY_ORDER.includes(k)
    && !["mission", "reason", "segments"].includes(k))];
  body.replaceChildren(
    ...keys.map((k) => summaryRow(k, s[k], SUMMARY_LABEL[k] || k)),
    ...(s.segments || []).map((g) => el("tr", { "data-testid": "summary-segment" },
      el("th", {}, `segment ${g.index}`), el("td", {}, `${g.type}, ${fmt(g.duration_s, 1)} s`))));
}

function renderFiles(run) {
  const files = run.files || [];
  $("#run-files").replaceChildren(...files.map((f) =>
    el("li", {}, el("a", { href: api.fileUrl(run.id, f), download: f, "data-testid": "run-file", "data-name": f }, f))));
  $("#run-plots").replaceChildren(...files.filter((f) => f.endsWith(".png")).map((f) =>
    el("figure", {}, el("img", { src: `${api.fileUrl(run.id, f)}?t=${encodeURIComponent(run.finished_at || "")}`,
      alt: f, "data-testid": "run-plot", loading: "lazy" }))));
}

function renderCurrent() {
  const run = state.current;
  $("#run-current").hidden = !run;
  if (!run) return;
  const active = ACTIVE.includes(run.status);
  $("#run-title").textContent = `${run.mission_name} (run ${run.id})`;
  const st = $("#run-status");
  st.textContent = run.status;
  st.className = `pill ${run.status}`;
  st.dataset.status = run.status;
  $("#run-progress").value = run.progress;
  const eta = run.eta_s === null || run.eta_s === undefined ? "" : `, about ${Math.ceil(run.eta_s)} s left`;
  $("#run-progress-text").textContent = `${Math.round(100 * run.progress)} %, t = ${fmt(run.sim_time_s || 0, 1)} s${active ? eta : ""}`;
  $("#run-cancel").hidden = !active;
  const reason = $("#run-reason");
  reason.hidden = !run.error;
  reason.textContent = run.error ? `${run.status}: ${run.error}` : "";
  renderSummary(run);
  renderFiles(run);
}

async function poll() {
  clearTimeout(state.timer);
  const run = state.current;
  if (!run) return;
  try {
    state.current = await api.run(run.id);
    renderCurrent();
  } catch (e) {
    showError($("#run-error"), e);
    return;
  }
  if (ACTIVE.includes(state.current.status)) state.timer = setTimeout(poll, POLL_MS);
  else refresh();
}

async function select(id) {
  showError($("#run-error"), null);
  state.current = await api.run(id);
  renderCurrent();
  renderList();
  poll();
}

async function start(missionId) {
  showError($("#run-error"), null);
  try {
    const r = await api.startRun(missionId);
    await refresh();
    await select(r.id);
  } catch (e) {
    showError($("#run-error"), e);
  }
}

async function remove(r) {
  try {
    await api.deleteRun(r.id);
    if (state.current && state.current.id === r.id) state.current = null;
    renderCurrent();
    await refresh();
  } catch (e) {
    showError($("#run-error"), e);
  }
}

export async function refresh() {
  state.runs = await api.runs();
  renderList();
}

export function init() {
  $("#run-start").addEventListener("click", () => {
    const id = $("#run-mission").value;
    if (id) start(id);
    else showError($("#run-error"), { message: "no mission to run: save one first" });
  });
  $("#run-cancel").addEventListener("click", async () => {
    if (!state.current) return;
    try {
      state.current = await api.cancelRun(state.current.id);
      renderCurrent();
    } catch (e) {
      showError($("#run-error"), e);
    }
  });
  on("missions", renderSelect);
  on("run-mission", (id) => {
    $("#run-mission").value = id;
    start(id);
  });
  // keep the list fresh while something runs (runs started from the 3D viewer show up too)
  setInterval(() => { if (!document.hidden) refresh().catch(() => {}); }, LIST_MS);
}

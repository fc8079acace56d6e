// Terrains panel: upload form (validation errors from the API shown under it), list with stats.
import { api } from "./api.js";
import { $, el, showError, fmt, bytes, emit, on } from "./ui.js";

export const state = { terrains: [] };

function size(stats) {
  const [lo, hi] = stats.bounds;
  return hi.map((h, i) => (h - lo[i]).toFixed(1)).join(" × ");
}

function render() {
  const body = $("#terrain-list tbody");
  body.replaceChildren(...state.terrains.map((t) =>
    el("tr", { "data-testid": "terrain-row", "data-id": t.id },
      el("td", { "data-testid": "terrain-name" }, t.name),
      el("td", {}, t.kind),
      el("td", { class: "num", "data-testid": "terrain-triangles" }, t.stats.triangles),
      el("td", { class: "nowrap" }, size(t.stats)),
      el("td", { class: "num" }, fmt(t.stats.area_m2, 1)),
      el("td", {}, fmt(t.stats.watertight)),
      el("td", {}, `${t.filename} (${bytes(t.size_bytes)}, up ${t.up}, scale ${t.scale})`),
      el("td", {}, el("button", {
        class: "secondary", "data-testid": "terrain-delete", type: "button",
        onclick: () => remove(t),
      }, "Delete")))));
  if (!state.terrains.length) body.append(el("tr", {}, el("td", { colspan: 8, class: "muted" }, "no terrains yet")));
}

async function remove(t) {
  if (!confirm(`Delete terrain ${t.name}?`)) return;
  try {
    await api.deleteTerrain(t.id);
    showError($("#terrain-upload-error"), null);
    await refresh();
  } catch (e) {
    showError($("#terrain-upload-error"), e);
  }
}

let shown = null; // the list as last drawn (JSON)

// Re-read the list; redraw only if it changed (it is polled: the 3D viewer adds to it too).
export async function refresh() {
  const next = await api.terrains();
  const text = JSON.stringify(next);
  if (text === shown) return;
  shown = text;
  state.terrains = next;
  render();
  emit("terrains", state.terrains);
}

export function init() {
  const form = $("#terrain-upload");
  const status = $("#terrain-upload-status");
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const data = new FormData(form);
    if (!data.get("name")) data.delete("name");
    const btn = $("#terrain-upload-submit");
    btn.disabled = true;
    status.textContent = "uploading and checking...";
    showError($("#terrain-upload-error"), null);
    try {
      const t = await api.uploadTerrain(data);
      status.textContent = `added ${t.name}: ${t.stats.triangles} triangles`;
      form.reset();
      await refresh();
    } catch (e) {
      status.textContent = "upload refused";
      showError($("#terrain-upload-error"), e);
    } finally {
      btn.disabled = false;
    }
  });
  on("terrains-changed", refresh);
}

// Thin client of the seasnake REST API. Every error becomes an ApiError carrying the API's
// detail: {message, problems: [{path, message, value}]}.

export class ApiError extends Error {
  constructor(status, detail) {
    super(detail && detail.message ? detail.message : `HTTP ${status}`);
    this.status = status;
    this.problems = (detail && detail.problems) || [];
  }
}

async function call(method, path, { json, body, headers } = {}) {
  const opts = { method, headers: { ...(headers || {}) } };
  if (json !== undefined) {
    opts.body = JSON.stringify(json);
    opts.headers["content-type"] = "application/json";
  } else if (body !== undefined) {
    opts.body = body;
  }
  let resp;
  try {
    resp = await fetch(`api/${path}`, opts);
  } catch (e) {
    throw new ApiError(0, { message: `the server does not answer (${e.message})` });
  }
  if (resp.status === 204) return null;
  const type = resp.headers.get("content-type") || "";
  const data = type.includes("application/json") ? await resp.json() : await resp.text();
  if (!resp.ok) {
    const detail = data && typeof data === "object" ? data.detail : { message: String(data) };
    throw new ApiError(resp.status, typeof detail === "string" ? { message: detail } : detail);
  }
  return data;
}

export const api = {
  health: () => call("GET", "health"),
  viewer: () => call("GET", "viewer"),
  terrains: () => call("GET", "terrains"),
  uploadTerrain: (form) => call("POST", "terrains", { body: form }),
  deleteTerrain: (id) => call("DELETE", `terrains/${id}`),
  missions: () => call("GET", "missions"),
  mission: (id) => call("GET", `missions/${id}`),
  createMission: (text) => call("POST", "missions", { json: { text } }),
  updateMission: (id, text) => call("PUT", `missions/${id}`, { json: { text } }),
  validateMission: (text) => call("POST", "missions/validate", { json: { text } }),
  deleteMission: (id) => call("DELETE", `missions/${id}`),
  runs: () => call("GET", "runs"),
  run: (id) => call("GET", `runs/${id}`),
  startRun: (missionId) => call("POST", "runs", { json: { mission_id: missionId } }),
  cancelRun: (id) => call("POST", `runs/${id}/cancel`),
  deleteRun: (id) => call("DELETE", `runs/${id}`),
  fileUrl: (id, name) => `api/runs/${id}/files/${encodeURIComponent(name)}`,
};

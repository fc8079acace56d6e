// Small DOM helpers shared by the panels.

export const $ = (sel, root = document) => root.querySelector(sel);

export function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null || v === false) continue;
    if (k === "class") node.className = v;
    else if (k === "text") node.textContent = v;
    else if (k.startsWith("on")) node.addEventListener(k.slice(2), v);
    else if (k === "dataset") Object.assign(node.dataset, v);
    else node.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children.flat()) {
    if (c === null || c === undefined) continue;
    node.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return node;
}

// Show an ApiError (message plus the field problems) in a box; null hides the box.
export function showError(box, err) {
  box.replaceChildren();
  if (!err) {
    box.hidden = true;
    return;
  }
  box.hidden = false;
  const problems = err.problems || [];
  const message = err.message || String(err);
  // with field problems listed below, the message's first line is enough
  box.append(el("div", { "data-testid": "error-message" }, problems.length ? message.split("\n")[0] : message));
  if (problems.length) {
    box.append(el("ul", {}, problems.map((p) =>
      el("li", { "data-testid": "error-problem", "data-path": p.path },
        el("code", {}, p.path || "(document)"), `: ${p.message}`,
        p.value === undefined || p.value === null ? "" : ` (got ${JSON.stringify(p.value)})`))));
  }
}

export function fmt(v, digits = 3) {
  if (v === null || v === undefined) return "–";
  if (typeof v === "number") {
    if (Number.isInteger(v)) return String(v);
    const a = Math.abs(v);
    return a !== 0 && (a < 1e-3 || a >= 1e6) ? v.toExponential(2) : v.toFixed(digits).replace(/\.?0+$/, "");
  }
  if (typeof v === "boolean") return v ? "yes" : "no";
  if (Array.isArray(v) && v.length === 0) return "none";
  if (typeof v === "object") return JSON.stringify(v);
  return String(v);
}

export function when(iso) {
  if (!iso) return "–";
  const d = new Date(iso);
  return d.toLocaleString();
}

export function bytes(n) {
  if (n < 1024) return `${n} B`;
  if (n < 2 ** 20) return `${(n / 1024).toFixed(1)} KiB`;
  return `${(n / 2 ** 20).toFixed(1)} MiB`;
}

// A tiny event bus between the panels ("terrains", "missions", "runs", "run-selected").
const bus = new EventTarget();
export const emit = (name, detail) => bus.dispatchEvent(new CustomEvent(name, { detail }));
export const on = (name, fn) => bus.addEventListener(name, (e) => fn(e.detail));

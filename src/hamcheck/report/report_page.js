// hamcheck report.html: sortable tables and the trajectory viewer. No libraries, no network.
"use strict";

// Tables: a click on a header sorts by that column (numbers by value, text by name); a
// second click reverses. Empty cells (no value) sort last either way.
function makeSortable(table) {
  const headers = table.querySelectorAll("thead th");
  headers.forEach((th, col) => {
    th.addEventListener("click", () => {
      const body = table.tBodies[0];
      const rows = Array.from(body.rows);
      const dir = th.dataset.dir === "asc" ? -1 : 1;
      headers.forEach((h) => delete h.dataset.dir);
      th.dataset.dir = dir === 1 ? "asc" : "desc";
      const key = (r) => r.cells[col].dataset.v ?? r.cells[col].textContent;
      const numeric = rows.every((r) => key(r) === "" || !isNaN(Number(key(r))));
      rows.sort((a, b) => {
        const x = key(a), y = key(b);
        if (x === "" || y === "") return (x === "") - (y === "");
        return dir * (numeric ? Number(x) - Number(y) : x.localeCompare(y));
      });
      rows.forEach((r) => body.appendChild(r));
    });
  });
}

// Line styles: each series its own colour, dash pattern and width. Series are drawn in
// order with widths falling, so a line drawn later over an identical one leaves the earlier
// one's edges and dashes visible.
const COLORS = ["#000000", "#4c72b0", "#dd8452", "#55a868", "#c44e52", "#8172b3",
                "#937860", "#da8bc3", "#8c8c8c"];
const DASHES = ["", "9 4", "3 3", "12 3 3 3", "6 2", "2 2", "14 4 2 4"];
function seriesStyle(i) {
  return {
    color: COLORS[i % COLORS.length],
    dash: i === 0 ? "" : DASHES[1 + ((i - 1) % (DASHES.length - 1))],
    width: Math.max(1.6, 4.2 - 0.5 * i),
  };
}

function niceTicks(lo, hi, count) {
  if (!(hi > lo)) { hi = lo + 1; }
  const step0 = (hi - lo) / count;
  const mag = Math.pow(10, Math.floor(Math.log10(step0)));
  const step = [1, 2, 5, 10].map((m) => m * mag).find((s) => s >= step0);
  const ticks = [];
  for (let t = Math.ceil(lo / step) * step; t <= hi + 1e-12 * step; t += step) ticks.push(t);
  return ticks;
}

function fmt(x) {
  const a = Math.abs(x);
  return a !== 0 && (a < 1e-3 || a >= 1e4) ? x.toExponential(1) : String(Number(x.toPrecision(4)));
}

const SVG = "http://www.w3.org/2000/svg";
function el(name, attrs, parent) {
  const node = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  if (parent) parent.appendChild(node);
  return node;
}

function makeViewer(div, d) {
  const state = { traj: 0, joint: 0, qty: "q", hidden: new Set() };
  const controls = div.querySelector(".controls");
  const select = (name, options, onChange) => {
    const label = document.createElement("label");
    label.textContent = name + " ";
    const s = document.createElement("select");
    s.name = name;
    options.forEach(([value, text]) => {
      const o = document.createElement("option");
      o.value = value; o.textContent = text; s.appendChild(o);
    });
    s.addEventListener("change", () => { onChange(s.value); draw(); });
    label.appendChild(s);
    controls.appendChild(label);
  };
  select("trajectory", [...Array(d.n).keys()].map((i) => [i, String(i)]),
         (v) => { state.traj = Number(v); });
  select("joint", d.joints.map((j, i) => [i, j]), (v) => { state.joint = Number(v); });
  select("quantity", [["q", "q (rad)"], ["p", "p (kg·m²/s)"], ["tau", "τ (N·m), the test torque"]],
         (v) => { state.qty = v; });

  const legend = div.querySelector(".legend");
  d.series.forEach((s, i) => {
    const st = seriesStyle(i);
    const b = document.createElement("button");
    b.type = "button";
    b.dataset.label = s.label;
    b.innerHTML = `<svg width="36" height="10"><line x1="0" y1="5" x2="36" y2="5" stroke="${st.color}"
      stroke-width="${Math.min(st.width, 3)}" stroke-dasharray="${st.dash}"/></svg> `;
    b.appendChild(document.createTextNode(s.label));
    b.addEventListener("click", () => {
      state.hidden.has(s.label) ? state.hidden.delete(s.label) : state.hidden.add(s.label);
      b.classList.toggle("off");
      draw();
    });
    legend.appendChild(b);
  });

  const plot = div.querySelector(".plot");
  const W = 820, H = 330, L = 70, R = 16, T = 14, B = 44;
  function draw() {
    plot.innerHTML = "";
    const svg = el("svg", { width: W, height: H, viewBox: `0 0 ${W} ${H}`,
                            "data-trajectory": state.traj, "data-joint": state.joint,
                            "data-quantity": state.qty }, plot);
    const shown = d.series.map((s, i) => [s, i]).filter(([s]) =>
      s[state.qty] !== undefined && !state.hidden.has(s.label));
    const ys = shown.flatMap(([s]) => s[state.qty][state.traj].map((row) => row[state.joint]));
    const steps = d.series[0].q[state.traj].length;
    const ms = 1000 * d.dt;  // the axis in ms, as the trajectory figures'
    const tMax = (steps - 1) * ms;
    let lo = Math.min(...ys), hi = Math.max(...ys);
    if (!isFinite(lo)) { lo = 0; hi = 1; }
    if (hi - lo < 1e-12 * Math.max(1, Math.abs(hi))) { lo -= 0.5 * Math.max(1e-9, Math.abs(lo)); hi += 0.5 * Math.max(1e-9, Math.abs(hi)); }
    const pad = 0.05 * (hi - lo); lo -= pad; hi += pad;
    const x = (t) => L + (W - L - R) * t / (tMax || 1);
    const y = (v) => T + (H - T - B) * (1 - (v - lo) / (hi - lo));
    el("rect", { x: L, y: T, width: W - L - R, height: H - T - B, fill: "none", stroke: "#999" }, svg);
    for (const t of niceTicks(0, tMax, 8)) {
      el("line", { x1: x(t), x2: x(t), y1: H - B, y2: H - B + 4, stroke: "#666" }, svg);
      el("text", { x: x(t), y: H - B + 16, "text-anchor": "middle" }, svg).textContent = fmt(t);
    }
    for (const v of niceTicks(lo, hi, 6)) {
      el("line", { x1: L - 4, x2: L, y1: y(v), y2: y(v), stroke: "#666" }, svg);
      el("line", { x1: L, x2: W - R, y1: y(v), y2: y(v), stroke: "#eee" }, svg);
      el("text", { x: L - 7, y: y(v) + 4, "text-anchor": "end" }, svg).textContent = fmt(v);
    }
    el("text", { x: (L + W - R) / 2, y: H - 8, "text-anchor": "middle" }, svg).textContent =
      `time (ms), ${steps} points, trajectory ${state.traj}, ${d.joints[state.joint]}`;
    for (const [s, i] of shown) {
      const st = seriesStyle(i);
      const pts = s[state.qty][state.traj].map((row, k) => `${x(k * ms).toFixed(1)},${y(row[state.joint]).toFixed(1)}`);
      el("path", { d: "M" + pts.join("L"), fill: "none", stroke: st.color,
                   "stroke-width": st.width, "stroke-dasharray": st.dash,
                   "stroke-opacity": i === 0 ? 0.45 : 0.9, "data-label": s.label }, svg);
    }
  }
  draw();
}

document.querySelectorAll("table.sortable").forEach(makeSortable);
const viewerData = JSON.parse(document.getElementById("viewer-data").textContent);
document.querySelectorAll(".viewer").forEach((div) => {
  makeViewer(div, viewerData.policies[div.dataset.policy]);
});

// vigna dashboard: live fleet view over server-sent events. No framework, no external resources.
//
// Map drawing: the SVG works in screen pixels. Map geometry sits in the #world group under one
// transform (ENU metres -> pixels, north up); vehicles, labels, the scale bar and the north arrow
// are placed in pixels so they keep their size at any zoom.
"use strict";

const SVG_NS = "http://www.w3.org/2000/svg";
const TRAIL_SECONDS = 120;
const TRAIL_MAX_POINTS = 600;
const TRAIL_CHUNKS = 8;
const KINDS = ["fixed-wing", "ugv4ws", "quadrotor"];

const state = {
  map: null, // MapResource outline
  mapHash: null,
  status: null, // FleetStatus
  statusAt: 0, // performance.now() of the last status event
  trails: new Map(), // agent -> [[east, north, tMs], ...]
  alertsSeen: new Set(),
  alerts: [], // newest first
  view: { s: 1, tx: 0, ty: 0 }, // pixel = (s * east + tx, -s * north + ty)
  autoFit: true,
  fitted: null, // the bounds the view was last fitted to
  width: 0,
  height: 0,
};

const $ = (id) => document.getElementById(id);

/** Makes an element: el("td", {class: "num"}, "12 %", child, ...). */
function el(tag, attrs, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v !== undefined && v !== null) node.setAttribute(k, v);
  }
  for (const c of children) {
    if (c === null || c === undefined) continue;
    node.append(c instanceof Node ? c : String(c));
  }
  return node;
}

/** Makes an SVG element with attributes. */
function sv(tag, attrs, ...children) {
  const node = document.createElementNS(SVG_NS, tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v !== undefined && v !== null) node.setAttribute(k, v);
  }
  for (const c of children) {
    if (c === null || c === undefined) continue;
    node.append(c instanceof Node ? c : String(c));
  }
  return node;
}

const fin = (x) => typeof x === "number" && Number.isFinite(x);
const fmt = (x, d) => (fin(x) ? x.toFixed(d) : "—");
const pct = (x) => (fin(x) ? Math.round(Math.max(0, Math.min(1, x)) * 100) : 0);

function ago(ms) {
  if (!fin(ms)) return "never";
  const s = ms / 1000;
  if (s < 60) return s < 10 ? `${s.toFixed(1)} s` : `${Math.round(s)} s`;
  if (s < 3600) return `${Math.floor(s / 60)} min ${Math.round(s % 60)} s`;
  return `${Math.floor(s / 3600)} h ${Math.round((s % 3600) / 60)} min`;
}

function duration(ms) {
  if (!fin(ms) || ms < 0) return "";
  const t = Math.floor(ms / 1000);
  const h = Math.floor(t / 3600);
  const m = Math.floor((t % 3600) / 60);
  const s = t % 60;
  const two = (n) => String(n).padStart(2, "0");
  return h > 0 ? `${h}:${two(m)}:${two(s)}` : `${m}:${two(s)}`;
}

function clock(unixMs) {
  if (!fin(unixMs)) return "";
  const d = new Date(unixMs);
  const two = (n) => String(n).padStart(2, "0");
  return `${two(d.getHours())}:${two(d.getMinutes())}:${two(d.getSeconds())}`;
}

// ---------------------------------------------------------------- frame maths

/** Axis-aligned bounds of [east, north] points, or null for none. */
function bounds(points) {
  let b = null;
  for (const p of points) {
    if (!p || !fin(p[0]) || !fin(p[1])) continue;
    if (!b) b = { minE: p[0], maxE: p[0], minN: p[1], maxN: p[1] };
    else {
      b.minE = Math.min(b.minE, p[0]);
      b.maxE = Math.max(b.maxE, p[0]);
      b.minN = Math.min(b.minN, p[1]);
      b.maxN = Math.max(b.maxN, p[1]);
    }
  }
  return b;
}

/** The view (scale and offset) that fits `b` into the pane with a margin, north up. */
function fitView(b, width, height) {
  const margin = 48;
  const spanE = Math.max(b.maxE - b.minE, 10);
  const spanN = Math.max(b.maxN - b.minN, 10);
  const s = Math.max(1e-6, Math.min((width - 2 * margin) / spanE, (height - 2 * margin) / spanN));
  const cE = (b.minE + b.maxE) / 2;
  const cN = (b.minN + b.maxN) / 2;
  return { s, tx: width / 2 - s * cE, ty: height / 2 + s * cN };
}

const px = (e, n) => [state.view.s * e + state.view.tx, -state.view.s * n + state.view.ty];
const world = (x, y) => [(x - state.view.tx) / state.view.s, -(y - state.view.ty) / state.view.s];

/** The longest 1, 2 or 5 times a power of ten metres that is at most `maxMetres`. */
function niceLength(maxMetres) {
  if (!(maxMetres > 0)) return 1;
  const p = Math.pow(10, Math.floor(Math.log10(maxMetres)));
  for (const k of [5, 2, 1]) if (k * p <= maxMetres) return k * p;
  return p;
}

// ---------------------------------------------------------------- map geometry

function pointsAttr(pts) {
  return pts
    .filter((p) => p && fin(p[0]) && fin(p[1]))
    .map((p) => `${p[0].toFixed(3)},${(-p[1]).toFixed(3)}`)
    .join(" ");
}

function everythingToFit() {
  const pts = [];
  const m = state.map && state.map.map;
  if (m) {
    pts.push(...(m.boundary || []));
    for (const r of m.rows || []) pts.push(...(r.centerline || []));
    for (const t of m.turning_areas || []) pts.push(...t);
  }
  const st = state.status;
  if (st) {
    for (const p of st.mission.survey_plan || []) pts.push(p);
    for (const a of st.agents || []) {
      const pose = a.last_status && a.last_status.pose;
      if (pose) pts.push([pose.enu.east, pose.enu.north]);
    }
  }
  return bounds(pts);
}

/** Refits the view when following automatically and something left the fitted area. */
function maybeRefit(force) {
  if (!state.width || !state.height) return false;
  const b = everythingToFit();
  if (!b) return false;
  if (!force) {
    if (!state.autoFit) return false;
    const f = state.fitted;
    const inside = f && b.minE >= f.minE && b.maxE <= f.maxE && b.minN >= f.minN && b.maxN <= f.maxN;
    if (inside) return false;
    if (f) {
      // Grow generously so a moving vehicle at the edge does not refit every update.
      const padE = (b.maxE - b.minE) * 0.1;
      const padN = (b.maxN - b.minN) * 0.1;
      b.minE = Math.min(b.minE, f.minE) - padE;
      b.maxE = Math.max(b.maxE, f.maxE) + padE;
      b.minN = Math.min(b.minN, f.minN) - padN;
      b.maxN = Math.max(b.maxN, f.maxN) + padN;
    }
  }
  state.fitted = b;
  state.view = fitView(b, state.width, state.height);
  return true;
}

function drawMap() {
  const layers = ["layer-boundary", "layer-turning", "layer-rows", "layer-virtual"].map($);
  for (const l of layers) l.replaceChildren();
  const m = state.map && state.map.map;
  $("map-empty").style.display = m || (state.status && state.status.agents.length) ? "none" : "";
  if (!m) return;
  const [gBoundary, gTurning, gRows, gVirtual] = layers;
  if ((m.boundary || []).length >= 3) {
    gBoundary.append(sv("polygon", { class: "boundary", points: pointsAttr(m.boundary) }));
  }
  for (const t of m.turning_areas || []) {
    if (t.length >= 3) gTurning.append(sv("polygon", { class: "turning", points: pointsAttr(t) }));
  }
  for (const r of m.rows || []) {
    const pts = pointsAttr(r.centerline || []);
    // The row drawn at its width, in metres: this stroke scales with the zoom on purpose.
    const w = fin(r.width_m) && r.width_m > 0 ? r.width_m : 0.5;
    gRows.append(sv("polyline", { class: "vine-row", points: pts, "stroke-width": w, "data-row": r.index }));
    gRows.append(sv("polyline", { class: "vine-center", points: pts }));
  }
  for (const seg of m.virtual_obstacles || []) {
    if (seg.length === 2) gVirtual.append(sv("polyline", { class: "virtual", points: pointsAttr(seg) }));
  }
}

function drawPlan() {
  const g = $("layer-plan");
  g.replaceChildren();
  const plan = (state.status && state.status.mission.survey_plan) || [];
  if (plan.length >= 2) g.append(sv("polyline", { class: "plan", points: pointsAttr(plan) }));
}

function planSignature() {
  const plan = (state.status && state.status.mission.survey_plan) || [];
  if (!plan.length) return "";
  const a = plan[0];
  const z = plan[plan.length - 1];
  return `${plan.length}:${a.join(",")}:${z.join(",")}`;
}

/** Everything placed in pixels: redrawn on every view change and every status. */
function drawPixelLayers() {
  const { s, tx, ty } = state.view;
  $("world").setAttribute("transform", `matrix(${s} 0 0 ${s} ${tx} ${ty})`);

  // survey grid waypoints, when there is room for them
  const dots = $("layer-plan-dots");
  dots.replaceChildren();
  const plan = (state.status && state.status.mission.survey_plan) || [];
  if (plan.length && plan.length <= 3000) {
    for (const p of plan) {
      const [x, y] = px(p[0], p[1]);
      const c = sv("circle", { class: "plan-dot", cx: x.toFixed(1), cy: y.toFixed(1), r: 2.4 });
      c.append(sv("title", {}, `survey point E ${fmt(p[0], 1)} N ${fmt(p[1], 1)} U ${fmt(p[2], 1)} m`));
      dots.append(c);
    }
  }

  // row numbers at the first end, when rows are far enough apart on screen
  const rl = $("layer-row-labels");
  rl.replaceChildren();
  const rows = (state.map && state.map.map.rows) || [];
  if (rows.length >= 2 && rows.length <= 400) {
    const a = rows[0].ends && rows[0].ends[0];
    const b = rows[1].ends && rows[1].ends[0];
    const spacing = a && b ? Math.hypot(a[0] - b[0], a[1] - b[1]) * s : 0;
    if (spacing >= 13) {
      for (const r of rows) {
        const [e0, e1] = r.ends || [];
        if (!e0 || !e1) continue;
        const len = Math.hypot(e1[0] - e0[0], e1[1] - e0[1]) || 1;
        const off = 9 / s; // 9 px beyond the end
        const [x, y] = px(e0[0] - ((e1[0] - e0[0]) / len) * off, e0[1] - ((e1[1] - e0[1]) / len) * off);
        rl.append(sv("text", { class: "row-label", x: x.toFixed(1), y: y.toFixed(1) }, String(r.index)));
      }
    }
  }

  drawVehicles();
  drawFurniture();
}

// ---------------------------------------------------------------- vehicles

function iconFor(kind) {
  const g = sv("g", { class: `icon kind-${KINDS.includes(kind) ? kind : "ugv4ws"}` });
  if (kind === "fixed-wing") {
    g.append(sv("path", { d: "M15 0 L-10 -13 L-5 0 L-10 13 Z" }));
  } else if (kind === "quadrotor") {
    g.append(sv("path", { d: "M-7 -7 L7 7 M-7 7 L7 -7", stroke: "#444", "stroke-width": 2.5 }));
    for (const [x, y] of [[-7, -7], [7, -7], [-7, 7], [7, 7]]) g.append(sv("circle", { cx: x, cy: y, r: 5 }));
    g.append(sv("path", { d: "M4 -3.5 L11 0 L4 3.5 Z", class: "nose" }));
  } else {
    for (const [x, y] of [[-9, -10], [5, -10], [-9, 7], [5, 7]]) {
      g.append(sv("rect", { x, y, width: 5, height: 3, rx: 1, fill: "#333", stroke: "none" }));
    }
    g.append(sv("rect", { x: -11, y: -7.5, width: 22, height: 15, rx: 3 }));
    g.append(sv("path", { d: "M4 -4.5 L11 0 L4 4.5 Z", class: "nose" }));
  }
  return g;
}

function recordTrails(st) {
  const now = Date.now();
  const alive = new Set();
  for (const a of st.agents) {
    const ls = a.last_status;
    if (!ls || !ls.pose) continue;
    alive.add(a.agent);
    const e = ls.pose.enu.east;
    const n = ls.pose.enu.north;
    if (!fin(e) || !fin(n)) continue;
    let t = state.trails.get(a.agent);
    if (!t) state.trails.set(a.agent, (t = []));
    const last = t[t.length - 1];
    if (!last || Math.hypot(last[0] - e, last[1] - n) > 0.05) t.push([e, n, now]);
    while (t.length > TRAIL_MAX_POINTS || (t.length && now - t[0][2] > TRAIL_SECONDS * 1000)) t.shift();
  }
  for (const k of [...state.trails.keys()]) if (!alive.has(k)) state.trails.delete(k);
}

function drawTrails(st) {
  const g = $("layer-trails");
  g.replaceChildren();
  const kinds = new Map(st.agents.map((a) => [a.agent, a.last_status && a.last_status.kind]));
  const online = new Map(st.agents.map((a) => [a.agent, a.online]));
  for (const [agent, t] of state.trails) {
    if (t.length < 2) continue;
    const colour = online.get(agent) ? `var(--${kinds.get(agent) || "ugv4ws"})` : "var(--offline)";
    const per = Math.ceil(t.length / TRAIL_CHUNKS);
    for (let i = 0, chunk = 0; i < t.length - 1; i += per, chunk++) {
      const part = t.slice(i, Math.min(t.length, i + per + 1));
      const age = (chunk + 1) / Math.ceil((t.length - 1) / per);
      g.append(sv("polyline", {
        class: "trail", points: pointsAttr(part), stroke: colour, "stroke-opacity": (0.08 + 0.62 * age).toFixed(2),
      }));
    }
  }
}

function drawVehicles() {
  const gv = $("layer-vehicles");
  const gl = $("layer-labels");
  gv.replaceChildren();
  gl.replaceChildren();
  const st = state.status;
  if (!st) return;
  // Offline first, so the live ones are drawn on top.
  const agents = [...st.agents].sort((a, b) => Number(a.online) - Number(b.online));
  for (const a of agents) {
    const ls = a.last_status;
    if (!ls || !ls.pose) continue;
    const e = ls.pose.enu.east;
    const n = ls.pose.enu.north;
    if (!fin(e) || !fin(n)) continue;
    const [x, y] = px(e, n);
    const yaw = fin(ls.pose.yaw_deg) ? ls.pose.yaw_deg : 0;
    const cls = `vehicle kind-${ls.kind}${a.online ? "" : " offline"}`;
    const g = sv("g", {
      class: cls, "data-agent": a.agent, "data-kind": ls.kind,
      "data-east": e.toFixed(2), "data-north": n.toFixed(2), "data-yaw": yaw.toFixed(1),
      transform: `translate(${x.toFixed(1)} ${y.toFixed(1)}) rotate(${(-yaw).toFixed(1)})`,
    });
    g.append(iconFor(ls.kind));
    g.append(sv("title", {}, `${a.agent} (${ls.kind}) E ${fmt(e, 1)} N ${fmt(n, 1)} m, heading ${fmt(yaw, 0)}°`));
    gv.append(g);

    const label = sv("text", {
      class: `veh-label${a.online ? "" : " offline"}`, "data-agent": a.agent,
      x: (x + 16).toFixed(1), y: (y - 10).toFixed(1),
    }, a.agent);
    if (!a.online) {
      label.append(sv("tspan", { class: "veh-sub", x: (x + 16).toFixed(1), dy: 14 }, `offline · ${ago(a.age_ms)} ago`));
    }
    gl.append(label);
  }
}

function drawFurniture() {
  const g = $("layer-furniture");
  g.replaceChildren();
  const { s } = state.view;
  const h = state.height;
  // scale bar, bottom left: the longest nice length that fits in 160 px
  const metres = niceLength(160 / s);
  const len = metres * s;
  const bar = sv("g", { class: "scale-bar", transform: `translate(16 ${h - 28})` });
  for (let i = 0; i < 4; i++) {
    bar.append(sv("rect", { x: (i * len) / 4, y: 0, width: len / 4, height: 6, fill: i % 2 ? "#fff" : "#222" }));
  }
  bar.append(sv("text", { x: 0, y: -5 }, "0"));
  bar.append(sv("text", { x: len, y: -5, "text-anchor": "middle", id: "scale-label" },
    metres >= 1000 ? `${metres / 1000} km` : `${metres} m`));
  bar.append(sv("text", { x: 0, y: 20, class: "frame-note" }, "local ENU, metres, north up"));
  g.append(bar);
  // north arrow, top right
  const w = state.width;
  const north = sv("g", { class: "north", transform: `translate(${w - 30} 58)` });
  north.append(sv("path", { d: "M0 -22 L9 6 L0 0 L-9 6 Z" }));
  north.append(sv("text", { x: 0, y: 20, "text-anchor": "middle", "font-weight": 700 }, "N"));
  g.append(north);
}

// ---------------------------------------------------------------- side panel

function phaseState(ps) {
  if (typeof ps === "string") return { name: ps, reason: null };
  if (ps && typeof ps === "object") {
    const [k] = Object.keys(ps);
    return { name: k || "?", reason: ps[k] };
  }
  return { name: "?", reason: null };
}

function bar(progress, cls) {
  return el("div", { class: `bar ${cls || ""}` }, (() => {
    const d = el("div");
    d.style.width = `${pct(progress)}%`;
    return d;
  })());
}

function renderHeader(st) {
  const m = st.mission;
  $("mission-head").textContent = `${m.fleet} · ${m.scenario}`;
  const cur = $("current-phase");
  const phase = m.phase || (m.finished ? "finished" : "not started");
  cur.textContent = phase;
  cur.dataset.phase = m.phase || "";
  cur.classList.toggle("none", !m.phase);
  const end = m.finished_ms || st.now_ms;
  $("elapsed").textContent = m.started_ms ? `elapsed ${duration(end - m.started_ms)}` : "";
  const ms = $("mission-state");
  ms.textContent = m.finished ? "finished" : m.started_ms ? "running" : "not started";
  ms.className = `badge state ${m.finished ? "done" : m.started_ms ? "running" : "pending"}`;
}

function renderPhases(st) {
  const m = st.mission;
  const items = (m.phases || []).map((p) => {
    const ps = phaseState(p.state);
    const li = el("li", { class: p.phase === m.phase ? "current" : "", "data-phase": p.phase },
      el("span", { class: "phase-name" }, p.phase),
      el("span", {}, el("span", { class: `state ${ps.name}` }, ps.name)),
      bar(p.progress),
      el("span", { class: "pct" }, `${pct(p.progress)} %`));
    if (ps.reason) li.append(el("span", { class: "phase-reason" }, ps.reason));
    const figs = Object.entries(p.figures || {});
    if (figs.length) li.title = figs.map(([k, v]) => `${k}: ${v}`).join("\n");
    return li;
  });
  $("phases").replaceChildren(...items);
}

function renderVehicles(st) {
  const rows = st.agents.map((a) => {
    const ls = a.last_status;
    const kind = ls ? ls.kind : "?";
    const st8 = a.online ? (ls ? ls.state : "online") : "offline";
    const stateCell = el("td", {}, el("span", { class: `state ${st8}` }, st8));
    if (!a.online) stateCell.append(" ", el("small", {}, ago(a.age_ms)));
    return el("tr", { class: a.online ? "" : "offline", "data-agent": a.agent },
      el("td", {}, el("span", { class: `dot kind-${kind}${a.online ? "" : " offline"}` }), a.agent),
      el("td", {}, kind),
      stateCell,
      el("td", { class: "num" }, ls ? `${pct(ls.battery)} %` : "—"),
      el("td", { class: "num" }, ls ? `${fmt(ls.speed_mps, 1)} m/s` : "—"),
      el("td", {}, ls && ls.task ? ls.task : "—"));
  });
  $("vehicles").tBodies[0].replaceChildren(...rows);
  const online = st.agents.filter((a) => a.online).length;
  $("vehicle-count").textContent = `${online} of ${st.agents.length} online`;
}

function renderTasks(st) {
  const rows = (st.tasks || []).map((t) => el("tr", { "data-task": t.task },
    el("td", { class: "id" }, t.task),
    el("td", { class: "label", title: t.note ? `${t.label}\n${t.note}` : t.label }, t.label),
    el("td", { class: "nowrap" }, t.agent || "—"),
    el("td", {}, el("span", { class: `state ${t.state}` }, t.state)),
    el("td", { class: "nowrap" }, bar(t.progress), `${pct(t.progress)} %`),
    el("td", { class: "num" }, String(t.reassignments))));
  const body = $("tasks").tBodies[0];
  if (!rows.length) rows.push(el("tr", {}, el("td", { colspan: 6, class: "empty" }, "no tasks yet")));
  body.replaceChildren(...rows);
  const c = st.mission.tasks;
  $("task-counts").textContent = c
    ? `${c.total} total · ${c.pending} pending · ${c.assigned} assigned · ${c.done} done · ${c.failed} failed`
    : "";
}

function renderAlerts(st) {
  let fresh = false;
  for (const a of st.alerts || []) {
    const key = `${a.at_ms}|${a.agent || ""}|${a.text}`;
    if (state.alertsSeen.has(key)) continue;
    state.alertsSeen.add(key);
    state.alerts.unshift({ ...a, key, isNew: true });
    fresh = true;
  }
  if (!fresh) return;
  state.alerts.sort((x, y) => y.at_ms - x.at_ms);
  while (state.alerts.length > 200) state.alertsSeen.delete(state.alerts.pop().key);
  const items = state.alerts.map((a) => {
    const li = el("li", { class: `${a.level}${a.isNew ? " new" : ""}` },
      el("time", {}, clock(a.at_ms)),
      a.agent ? el("span", { class: "who" }, a.agent) : null,
      el("span", { class: "text" }, a.text));
    a.isNew = false;
    return li;
  });
  $("alerts").replaceChildren(...items);
  const warnings = state.alerts.filter((a) => a.level === "warning").length;
  $("alert-count").textContent = `${state.alerts.length}${warnings ? ` · ${warnings} warning${warnings > 1 ? "s" : ""}` : ""}`;
}

// ---------------------------------------------------------------- live feed

let lastPlan = "";

function onStatus(st) {
  state.status = st;
  state.statusAt = performance.now();
  recordTrails(st);
  const sig = planSignature();
  if (sig !== lastPlan) {
    lastPlan = sig;
    drawPlan();
  }
  maybeRefit(false);
  drawTrails(st);
  drawPixelLayers();
  if (!state.map) $("map-empty").style.display = st.agents.length ? "none" : "";
  renderHeader(st);
  renderPhases(st);
  renderVehicles(st);
  renderTasks(st);
  renderAlerts(st);
  setConn("live", "live");
}

async function onMap(info) {
  if (!info || info.hash === null || info.version === null) {
    state.map = null;
    state.mapHash = null;
    drawMap();
    return;
  }
  if (info.hash === state.mapHash) return;
  try {
    const r = await fetch("/api/map?view=outline", { cache: "no-store" });
    if (r.status === 404) {
      state.map = null;
    } else if (r.ok) {
      state.map = await r.json();
    } else {
      throw new Error(`HTTP ${r.status}`);
    }
    state.mapHash = state.map ? state.map.hash : null;
    drawMap();
    maybeRefit(state.autoFit);
    drawPixelLayers();
  } catch (e) {
    console.warn("map fetch failed", e);
    setTimeout(() => onMap(info), 2000);
  }
}

function setConn(cls, text) {
  const c = $("conn");
  c.className = `conn ${cls}`;
  c.textContent = text;
}

function connect() {
  const es = new EventSource("/api/events");
  es.addEventListener("status", (ev) => {
    try {
      onStatus(JSON.parse(ev.data));
    } catch (e) {
      console.error("bad status event", e);
    }
  });
  es.addEventListener("map", (ev) => {
    try {
      onMap(JSON.parse(ev.data));
    } catch (e) {
      console.error("bad map event", e);
    }
  });
  es.onopen = () => setConn("live", "live");
  es.onerror = () => setConn("lost", "reconnecting…"); // EventSource retries by itself
}

// A quiet feed is worth showing: the coordinator normally sends five updates a second.
setInterval(() => {
  if (!state.statusAt) return;
  const quiet = performance.now() - state.statusAt;
  const c = $("conn");
  if (c.classList.contains("lost")) return;
  if (quiet > 3000) setConn("stale", `no update for ${ago(quiet)}`);
}, 1000);

// ---------------------------------------------------------------- zoom and pan

function setAuto(on) {
  state.autoFit = on;
  $("fit").classList.toggle("on", on);
}

function resize() {
  const r = $("map-pane").getBoundingClientRect();
  state.width = r.width;
  state.height = r.height;
  if (!maybeRefit(state.autoFit)) {
    if (!state.fitted) state.view = { s: 4, tx: r.width / 2, ty: r.height / 2 };
  }
  drawPixelLayers();
}

function setupInteraction() {
  const svg = $("map");
  svg.addEventListener("wheel", (ev) => {
    ev.preventDefault();
    const r = svg.getBoundingClientRect();
    const x = ev.clientX - r.left;
    const y = ev.clientY - r.top;
    const [e, n] = world(x, y);
    const k = Math.exp(-ev.deltaY * 0.0015);
    const s = Math.min(500, Math.max(0.01, state.view.s * k));
    state.view = { s, tx: x - s * e, ty: y + s * n };
    setAuto(false);
    drawPixelLayers();
  }, { passive: false });
  let drag = null;
  svg.addEventListener("pointerdown", (ev) => {
    drag = { x: ev.clientX, y: ev.clientY, tx: state.view.tx, ty: state.view.ty };
    svg.setPointerCapture(ev.pointerId);
    svg.classList.add("dragging");
  });
  svg.addEventListener("pointermove", (ev) => {
    const r = svg.getBoundingClientRect();
    const [e, n] = world(ev.clientX - r.left, ev.clientY - r.top);
    $("cursor-pos").textContent = `E ${e.toFixed(1)} m  N ${n.toFixed(1)} m`;
    if (!drag) return;
    state.view = { ...state.view, tx: drag.tx + ev.clientX - drag.x, ty: drag.ty + ev.clientY - drag.y };
    setAuto(false);
    drawPixelLayers();
  });
  const end = () => {
    drag = null;
    svg.classList.remove("dragging");
  };
  svg.addEventListener("pointerup", end);
  svg.addEventListener("pointercancel", end);
  svg.addEventListener("pointerleave", () => ($("cursor-pos").textContent = ""));
  const fit = () => {
    setAuto(true);
    maybeRefit(true);
    drawPixelLayers();
  };
  svg.addEventListener("dblclick", fit);
  $("fit").addEventListener("click", fit);
  new ResizeObserver(resize).observe($("map-pane"));
}

/** The legend's vehicle icons are the map's own. */
function drawLegendIcons() {
  for (const svg of document.querySelectorAll("svg.legend-icon")) {
    const g = iconFor(svg.dataset.kind);
    if (svg.classList.contains("offline")) {
      const wrap = sv("g", { class: "vehicle offline" });
      wrap.append(g);
      svg.append(wrap);
    } else {
      svg.append(g);
    }
  }
}

drawLegendIcons();
setupInteraction();
setAuto(true);
resize();
connect();

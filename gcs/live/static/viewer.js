// The swarm map: one page for a replay (gcs view) and a live run (gcs simulate --live).
// Plain JS and a canvas, no library. Data layout: docs/live.md.
"use strict";

const ROLE_COLOURS = { s: "#1f77b4", t: "#d62728", r: "#9467bd", h: "#ff7f0e", f: "#999999" };
const FLOW_COLOURS = ["#2ca02c", "#e377c2", "#17becf", "#8c564b", "#bcbd22", "#1f3f99"];

const state = {
  mode: "",
  header: null,
  frames: [],
  coveredAt: null, // per cell: the index of the frame it was first covered in, or -1
  idx: 0,
  playing: false,
  playPos: 0,
  connected: false,
  ended: null,
  summary: {},
  events: [],
  framesWhileRunning: 0,
  lastRouteIndex: -1, // the newest frame with a route up
  lastPipeIndex: -1, // the newest frame with a pipe
};

// What the tests (and a curious user) can read: what the page has drawn last.
window.__liveState = { ready: false, mode: "", frames: 0, t: null, uavsDrawn: 0, aliveDrawn: 0,
  routesDrawn: 0, pipesDrawn: 0, connected: false, ended: false, framesWhileRunning: 0, lastRouteIndex: -1,
  lastPipeIndex: -1 };

const $ = (id) => document.getElementById(id);
const canvas = $("map");
const ctx = canvas.getContext("2d");

function setupCanvas() {
  const ratio = window.devicePixelRatio || 1;
  const css = 720;
  canvas.width = css * ratio;
  canvas.height = css * ratio;
  ctx.setTransform(ratio, 0, 0, ratio, 0, 0);
}

function layer(name) { return $("layer-" + name).checked; }

function colourOf(flow) {
  return FLOW_COLOURS[Math.abs(parseInt(flow, 10)) % FLOW_COLOURS.length];
}

function resetCoverage() {
  const m = state.header.map;
  const nx = Math.round(m.width_m / m.cell_m);
  const ny = Math.round(m.height_m / m.cell_m);
  state.coveredAt = new Int32Array(nx * ny).fill(-1);
}

function markCovered(cells, index) {
  const cov = state.coveredAt;
  for (const c of cells) {
    if (c >= 0 && c < cov.length && cov[c] < 0) cov[c] = index;
  }
}

// --- drawing ---------------------------------------------------------------------------------

function draw() {
  const S = 720;
  ctx.clearRect(0, 0, S, S);
  const h = state.header;
  const f = state.frames[state.idx];
  if (!h || !f) { updateStatus(null); return; }
  const W = h.map.width_m, H = h.map.height_m, cell = h.map.cell_m;
  const sx = S / W, sy = S / H;
  const X = (e) => e * sx;
  const Y = (n) => S - n * sy;
  const nx = Math.round(W / cell);
  const n = h.n_uavs;
  // Node k: 0 the BS, k >= 1 UAV k (pos[k - 1]).
  const where = (k) => (k === 0 ? h.bs : f.pos[k - 1]);
  const alive = (k) => k === 0 || (k <= n && f.role[k - 1] !== "f");

  ctx.strokeStyle = "#eee";
  ctx.lineWidth = 1;
  for (let e = 0; e <= W; e += 1000) { ctx.beginPath(); ctx.moveTo(X(e), 0); ctx.lineTo(X(e), S); ctx.stroke(); }
  for (let m = 0; m <= H; m += 1000) { ctx.beginPath(); ctx.moveTo(0, Y(m)); ctx.lineTo(S, Y(m)); ctx.stroke(); }

  if (layer("coverage") && state.coveredAt) {
    ctx.fillStyle = "rgba(60, 170, 90, 0.22)";
    const cov = state.coveredAt;
    for (let c = 0; c < cov.length; c++) {
      if (cov[c] >= 0 && cov[c] <= state.idx) {
        const ix = c % nx, iy = Math.floor(c / nx);
        ctx.fillRect(X(ix * cell), Y((iy + 1) * cell), cell * sx + 0.5, cell * sy + 0.5);
      }
    }
  }

  if (layer("masks")) {
    for (const m of f.masks) {
      const ew = m.orientation === "east-west";
      const hx = ew ? m.half_long : m.half_short;
      const hy = ew ? m.half_short : m.half_long;
      const [ix, iy] = m.cell;
      ctx.fillStyle = "rgba(255, 140, 0, 0.18)";
      ctx.strokeStyle = "rgba(220, 110, 0, 0.9)";
      ctx.lineWidth = 1.5;
      const x0 = X((ix - hx) * cell), y0 = Y((iy + hy + 1) * cell);
      const w = (2 * hx + 1) * cell * sx, hh = (2 * hy + 1) * cell * sy;
      ctx.fillRect(x0, y0, w, hh);
      ctx.strokeRect(x0, y0, w, hh);
    }
  }

  if (layer("links")) {
    const R2 = h.radio_range_m * h.radio_range_m;
    ctx.strokeStyle = "rgba(90, 90, 90, 0.35)";
    ctx.lineWidth = 1;
    ctx.beginPath();
    for (let a = 0; a <= n; a++) {
      if (!alive(a)) continue;
      const pa = where(a);
      for (let b = a + 1; b <= n; b++) {
        if (!alive(b)) continue;
        const pb = where(b);
        const de = pa[0] - pb[0], dn = pa[1] - pb[1];
        if (de * de + dn * dn <= R2) { ctx.moveTo(X(pa[0]), Y(pa[1])); ctx.lineTo(X(pb[0]), Y(pb[1])); }
      }
    }
    ctx.stroke();
  }

  let pipesDrawn = 0;
  if (layer("pipes")) {
    for (const [flow, nodes] of Object.entries(f.pipes)) {
      ctx.strokeStyle = colourOf(flow);
      ctx.lineWidth = 2;
      for (const k of nodes) {
        if (!alive(k) || k > n) continue;
        const p = where(k);
        ctx.beginPath();
        ctx.arc(X(p[0]), Y(p[1]), 11, 0, 2 * Math.PI);
        ctx.stroke();
      }
      if (nodes.length > 0) pipesDrawn++;
    }
  }

  let routesDrawn = 0;
  if (layer("routes")) {
    for (const [flow, nodes] of Object.entries(f.routes)) {
      if (nodes.some((k) => k > n || !alive(k))) continue;
      ctx.strokeStyle = colourOf(flow);
      ctx.lineWidth = 4;
      ctx.beginPath();
      nodes.forEach((k, i) => {
        const p = where(k);
        if (i === 0) ctx.moveTo(X(p[0]), Y(p[1])); else ctx.lineTo(X(p[0]), Y(p[1]));
      });
      ctx.stroke();
      routesDrawn++;
    }
  }

  ctx.strokeStyle = "#c00";
  ctx.lineWidth = 3;
  for (const [e, m] of h.targets) {
    const x = X(e), y = Y(m);
    ctx.beginPath();
    ctx.moveTo(x - 7, y - 7); ctx.lineTo(x + 7, y + 7);
    ctx.moveTo(x + 7, y - 7); ctx.lineTo(x - 7, y + 7);
    ctx.stroke();
  }
  ctx.fillStyle = "#111";
  ctx.fillRect(X(h.bs[0]) - 7, Y(h.bs[1]) - 7, 14, 14);

  let uavsDrawn = 0, aliveDrawn = 0;
  for (let i = 0; i < n; i++) {
    const [e, m] = f.pos[i];
    const role = f.role[i];
    const x = X(e), y = Y(m);
    ctx.save();
    ctx.translate(x, y);
    ctx.fillStyle = ROLE_COLOURS[role] || "#000";
    if (role === "f") {
      ctx.strokeStyle = ROLE_COLOURS.f;
      ctx.lineWidth = 2;
      ctx.beginPath();
      ctx.moveTo(-5, -5); ctx.lineTo(5, 5); ctx.moveTo(5, -5); ctx.lineTo(-5, 5);
      ctx.stroke();
    } else {
      // Compass heading: 0 north, clockwise; the canvas's y grows downwards.
      ctx.rotate((f.hdg[i] * Math.PI) / 180);
      ctx.beginPath();
      ctx.moveTo(0, -9); ctx.lineTo(6, 7); ctx.lineTo(0, 3); ctx.lineTo(-6, 7);
      ctx.closePath();
      ctx.fill();
      aliveDrawn++;
    }
    ctx.restore();
    if (layer("labels")) {
      ctx.fillStyle = "#333";
      ctx.font = "11px sans-serif";
      ctx.fillText(String(i + 1), x + 8, y - 8);
    }
    uavsDrawn++;
  }

  Object.assign(window.__liveState, { t: f.t, uavsDrawn, aliveDrawn, routesDrawn, pipesDrawn });
  updateStatus(f, aliveDrawn);
}

// --- the panel ---------------------------------------------------------------------------------

function updateStatus(f, aliveCount) {
  const ls = window.__liveState;
  Object.assign(ls, { mode: state.mode, frames: state.frames.length, connected: state.connected,
    ended: state.ended !== null, framesWhileRunning: state.framesWhileRunning,
    lastRouteIndex: state.lastRouteIndex, lastPipeIndex: state.lastPipeIndex });
  const slider = $("slider");
  slider.max = String(Math.max(0, state.frames.length - 1));
  slider.value = String(state.idx);
  if (!f) return;
  const h = state.header;
  $("st-time").textContent = `${f.t.toFixed(0)} s / ${h.duration_s.toFixed(0)} s`;
  $("st-alive").textContent = `${aliveCount} of ${h.n_uavs}`;
  $("st-flows").textContent = String(Object.keys(f.routes).length);
  $("st-pdr").textContent = f.gen > 0 ? `${((100 * f.dlv) / f.gen).toFixed(1)} % (${f.dlv} / ${f.gen})` : "–";
  let covered = 0;
  const cov = state.coveredAt;
  for (let c = 0; c < cov.length; c++) if (cov[c] >= 0 && cov[c] <= state.idx) covered++;
  $("st-cov").textContent = `${((100 * covered) / cov.length).toFixed(1)} % of cells`;
  let run;
  if (state.mode === "view") {
    const s = state.summary;
    run = `replay, ${s.status || "?"}` + (typeof s.pdr === "number" ? `, PDR ${s.pdr.toFixed(1)} % (metrics window)` : "");
  } else if (state.ended) {
    run = `finished (${state.ended.status})`;
  } else {
    run = state.connected ? "running" : "disconnected";
  }
  $("st-run").textContent = run;
  const list = $("event-list");
  const shown = state.events.filter((e) => e.t <= f.t).slice(-12);
  list.replaceChildren(...shown.map((e) => {
    const li = document.createElement("li");
    const extra = e.route ? ` ${e.route.join("→")}` : e.new ? ` ${e.new.join("→")}` : "";
    li.textContent = `${e.t.toFixed(1)} s  node ${e.node}  ${e.kind}${extra}`;
    return li;
  }));
}

// --- data --------------------------------------------------------------------------------------

function addFrame(frame) {
  const last = state.frames[state.frames.length - 1];
  if (last && frame.t <= last.t) return false;
  state.frames.push(frame);
  markCovered(frame.cov, state.frames.length - 1);
  if (Object.keys(frame.routes).length) state.lastRouteIndex = state.frames.length - 1;
  if (Object.values(frame.pipes).some((p) => p.length > 0)) state.lastPipeIndex = state.frames.length - 1;
  state.events.push(...frame.ev);
  return true;
}

function setHeader(header) {
  state.header = header;
  state.frames = [];
  state.events = [];
  state.lastRouteIndex = -1;
  state.lastPipeIndex = -1;
  resetCoverage();
  $("title").textContent = `${header.scenario} · seed ${header.seed} · ${header.scheme} · ${header.n_uavs} UAVs`;
}

async function loadReplay() {
  const response = await fetch("api/replay");
  const data = await response.json();
  setHeader(data.header);
  state.summary = data.summary || {};
  for (const f of data.frames) addFrame(f);
  state.idx = 0;
  window.__liveState.ready = true;
  draw();
}

function connectLive() {
  const ws = new WebSocket(`ws://${location.host}/ws`);
  ws.onopen = () => { state.connected = true; draw(); };
  ws.onclose = () => {
    state.connected = false;
    draw();
    if (!state.ended) setTimeout(connectLive, 2000);
  };
  ws.onmessage = (event) => {
    const msg = JSON.parse(event.data);
    if (msg.type === "batch") {
      for (const [kind, payload] of msg.items) {
        if (kind === "header") {
          setHeader(payload);
        } else if (kind === "frame") {
          if (state.header && addFrame(payload) && !state.ended) state.framesWhileRunning++;
        } else if (kind === "end") {
          state.ended = payload;
        }
      }
    } else if (msg.type === "sync") {
      if (!state.header || state.header.seed !== msg.header.seed) setHeader(msg.header);
      const fresh = state.frames.length === 0;
      if (msg.frame) addFrame(msg.frame);
      // Cells covered in frames this page never got: shown from the newest frame on.
      if (state.frames.length) markCovered(msg.covered, state.frames.length - 1);
      if (fresh) state.events = msg.events.slice();
      if (msg.end) state.ended = msg.end;
      if (!msg.end && msg.frame) state.framesWhileRunning++;
    }
    if ($("follow").checked) state.idx = Math.max(0, state.frames.length - 1);
    window.__liveState.ready = state.frames.length > 0;
    scheduleDraw();
  };
}

let drawPending = false;
function scheduleDraw() {
  if (drawPending) return;
  drawPending = true;
  requestAnimationFrame(() => { drawPending = false; draw(); });
}

// --- controls ----------------------------------------------------------------------------------

function tick() {
  if (!state.playing || state.frames.length === 0) return;
  state.playPos += Number($("speed").value) / 10;
  const step = Math.floor(state.playPos);
  state.playPos -= step;
  if (step > 0) {
    state.idx = Math.min(state.frames.length - 1, state.idx + step);
    if (state.idx === state.frames.length - 1 && state.mode === "view") togglePlay(false);
    draw();
  }
}

function togglePlay(on) {
  state.playing = on === undefined ? !state.playing : on;
  $("play").textContent = state.playing ? "Pause" : "Play";
  if (state.playing) $("follow").checked = false;
}

function init() {
  setupCanvas();
  $("play").addEventListener("click", () => {
    if (!state.playing && state.idx >= state.frames.length - 1) state.idx = 0;
    togglePlay();
  });
  $("slider").addEventListener("input", (e) => {
    state.idx = Number(e.target.value);
    $("follow").checked = false;
    draw();
  });
  $("follow").addEventListener("change", () => {
    if ($("follow").checked) { togglePlay(false); state.idx = Math.max(0, state.frames.length - 1); draw(); }
  });
  for (const box of document.querySelectorAll("#layers input")) box.addEventListener("change", draw);
  setInterval(tick, 100);
  fetch("api/info").then((r) => r.json()).then((info) => {
    state.mode = info.mode;
    window.__liveState.mode = info.mode;
    $("mode").textContent = info.mode === "live" ? "live" : "replay";
    if (info.mode === "live") connectLive();
    else { $("follow-label").hidden = true; loadReplay(); }
  });
}

init();

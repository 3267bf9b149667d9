// aislemind dashboard: one canvas for the floor, a side panel in plain DOM, live frames over a WebSocket.
// No build step. window.dashboard exposes the state and the map transform (for the browser tests).
"use strict";
(function () {
  const $ = (id) => document.getElementById(id);
  const HISTORY_S = 60;
  const LABELS_UP_TO = 60; // more workers than this: only the selected one is labelled on the map
  const params = new URLSearchParams(location.search);
  const hashParams = new URLSearchParams(location.hash.slice(1));
  let token = params.get("token") || hashParams.get("token") || sessionStorage.getItem("aislemind-token") || "";
  if (token) sessionStorage.setItem("aislemind-token", token);

  const state = {
    map: null, mapImage: null, frame: null, frames: 0, rate: 0, selected: null,
    history: new Map(), // worker id -> [{t, p}]
    colors: new Map(), adding: false, drag: null, view: null, drawn: { workers: 0, robots: 0, goals: 0, edges: 0 },
    renderMs: 0,
  };

  // ---- API ------------------------------------------------------------------------
  function headers(extra) {
    const h = Object.assign({}, extra || {});
    if (token) h["Authorization"] = "Bearer " + token;
    return h;
  }
  async function api(method, path, body) {
    const r = await fetch(path, {
      method, headers: headers(body ? { "Content-Type": "application/json" } : null),
      body: body ? JSON.stringify(body) : undefined,
    });
    let doc = null;
    try { doc = await r.json(); } catch (e) { doc = null; }
    if (r.status === 401) askToken();
    if (!r.ok) throw new Error((doc && doc.error) || (r.status + " " + r.statusText));
    return doc;
  }
  function askToken() {
    $("token-box").hidden = false;
    setStatus("closed", "token needed");
  }
  $("token-go").addEventListener("click", () => {
    token = $("token").value.trim();
    sessionStorage.setItem("aislemind-token", token);
    $("token-box").hidden = true;
    start();
  });
  function say(text, ok) {
    const m = $("message");
    m.textContent = text;
    m.className = ok ? "ok" : "";
  }
  function setStatus(s, text) {
    const el = $("status");
    el.dataset.state = s;
    el.textContent = text;
  }

  // ---- map and colours ------------------------------------------------------------
  async function loadMap() {
    state.map = await api("GET", "api/map");
    $("site").textContent = state.map.site;
    if (!state.mapImage) {
      const r = await fetch("api/map.png", { headers: headers() });
      if (!r.ok) throw new Error("map image: " + r.status);
      const img = new Image();
      img.src = URL.createObjectURL(await r.blob());
      await img.decode();
      state.mapImage = img;
    }
    fit();
  }
  function colorOf(key) {
    if (key === "unknown") return "#888888";
    if (key === "irrational") return "#d62728";
    if (key == null) return "#bbbbbb";
    let c = state.colors.get(key);
    if (!c) {
      // golden-angle hues, skipping the reds kept for 'irrational'
      const i = state.colors.size;
      const hue = (40 + i * 137.508) % 360;
      c = `hsl(${hue.toFixed(0)}, 65%, ${i % 2 ? 38 : 46}%)`;
      state.colors.set(key, c);
    }
    return c;
  }

  // world metres <-> canvas pixels: grid pixel (u right, v down from the top row), then the view
  function worldToGrid(x, y) {
    const m = state.map, [ox, oy, yaw] = m.origin, c = Math.cos(yaw), s = Math.sin(yaw);
    const dx = x - ox, dy = y - oy;
    return [(c * dx + s * dy) / m.resolution, m.rows - (-s * dx + c * dy) / m.resolution];
  }
  function gridToWorld(u, v) {
    const m = state.map, [ox, oy, yaw] = m.origin, c = Math.cos(yaw), s = Math.sin(yaw);
    const a = u * m.resolution, b = (m.rows - v) * m.resolution;
    return [ox + c * a - s * b, oy + s * a + c * b];
  }
  function worldToScreen(x, y) {
    const [u, v] = worldToGrid(x, y), w = state.view;
    return [w.x0 + u * w.k, w.y0 + v * w.k];
  }
  function screenToWorld(px, py) {
    const w = state.view;
    return gridToWorld((px - w.x0) / w.k, (py - w.y0) / w.k);
  }
  const canvas = $("map"), ctx = canvas.getContext("2d");
  function fit() {
    const dpr = window.devicePixelRatio || 1, rect = canvas.getBoundingClientRect();
    canvas.width = Math.round(rect.width * dpr);
    canvas.height = Math.round(rect.height * dpr);
    if (!state.map) return;
    const pad = 16, m = state.map;
    const k = Math.min((rect.width - 2 * pad) / m.cols, (rect.height - 2 * pad) / m.rows);
    state.view = { k, x0: (rect.width - k * m.cols) / 2, y0: (rect.height - k * m.rows) / 2, dpr };
    draw();
  }
  window.addEventListener("resize", fit);

  // ---- drawing --------------------------------------------------------------------
  function polyline(pts) {
    ctx.beginPath();
    for (let i = 0; i < pts.length; i++) {
      const [sx, sy] = worldToScreen(pts[i][0], pts[i][1]);
      if (i === 0) ctx.moveTo(sx, sy); else ctx.lineTo(sx, sy);
    }
  }
  function label(text, x, y, color) {
    ctx.lineWidth = 3;
    ctx.strokeStyle = "rgba(255,255,255,.85)";
    ctx.strokeText(text, x, y);
    ctx.fillStyle = color;
    ctx.fillText(text, x, y);
  }
  function draw() {
    const t0 = performance.now();
    const v = state.view, m = state.map, f = state.frame;
    if (!v || !m) return;
    ctx.setTransform(v.dpr, 0, 0, v.dpr, 0, 0);
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    if (state.mapImage) {
      ctx.imageSmoothingEnabled = false;
      ctx.drawImage(state.mapImage, v.x0, v.y0, m.cols * v.k, m.rows * v.k);
    }
    const cut = new Set(f ? f.cut : []);
    ctx.lineWidth = 1;
    ctx.strokeStyle = "rgba(40, 90, 200, 0.45)";
    m.edges.forEach((e, i) => { if (!cut.has(i)) { polyline(e); ctx.stroke(); } });
    ctx.strokeStyle = "#d62728";
    ctx.lineWidth = 3;
    ctx.setLineDash([6, 4]);
    for (const i of cut) { if (m.edges[i]) { polyline(m.edges[i]); ctx.stroke(); } }
    ctx.setLineDash([]);
    ctx.fillStyle = "rgba(40, 90, 200, 0.6)";
    for (const [x, y, kind] of m.nodes) {
      if (kind !== "junction" && kind !== "end") continue;
      const [sx, sy] = worldToScreen(x, y);
      ctx.fillRect(sx - 1.5, sy - 1.5, 3, 3);
    }
    state.drawn = { workers: 0, robots: 0, goals: 0, edges: m.edges.length, cut: cut.size };
    if (!f) return;
    // robots: disc of the blocking radius, id
    const rr = Math.max(3, m.robotRadius * v.k / m.resolution);
    ctx.font = "11px system-ui, sans-serif";
    for (const r of f.robots) {
      const [sx, sy] = worldToScreen(r.x, r.y);
      ctx.beginPath();
      ctx.arc(sx, sy, rr, 0, 2 * Math.PI);
      ctx.fillStyle = r.offline ? "rgba(120,120,120,.3)" : "rgba(255,140,0,.3)";
      ctx.fill();
      ctx.lineWidth = 2;
      ctx.strokeStyle = r.offline ? "#777" : "#e67e00";
      ctx.stroke();
      label(r.id.split("/").pop(), sx + rr + 2, sy + 4, "#7a4100");
      state.drawn.robots++;
    }
    // goals: a labelled square in the goal's colour (hollow while not yet applied)
    for (const g of f.goals) {
      const [sx, sy] = worldToScreen(g.x, g.y);
      const c = colorOf(g.id);
      ctx.lineWidth = 2;
      ctx.strokeStyle = c;
      ctx.fillStyle = c;
      if (g.applied) ctx.fillRect(sx - 6, sy - 6, 12, 12); else ctx.strokeRect(sx - 6, sy - 6, 12, 12);
      ctx.font = "bold 12px system-ui, sans-serif";
      label(g.id, sx + 8, sy - 6, "#111");
      state.drawn.goals++;
    }
    // predicted paths, then workers on top
    ctx.lineWidth = 1.5;
    for (const w of f.workers) {
      if (w.path.length < 2) continue;
      ctx.strokeStyle = colorOf(w.state);
      ctx.globalAlpha = w.id === state.selected ? 0.95 : 0.5;
      polyline(w.path);
      ctx.stroke();
    }
    ctx.globalAlpha = 1;
    ctx.font = "10px system-ui, sans-serif";
    for (const w of f.workers) {
      if (w.x == null) continue;
      const [sx, sy] = worldToScreen(w.x, w.y);
      const c = colorOf(w.state);
      if (w.heading != null) {
        // heading arrow (world angle: y up, so the screen angle is negated for yaw-free maps)
        const [hx, hy] = worldToScreen(w.x + Math.cos(w.heading), w.y + Math.sin(w.heading));
        const a = Math.atan2(hy - sy, hx - sx), L = 14;
        ctx.beginPath();
        ctx.moveTo(sx + Math.cos(a) * L, sy + Math.sin(a) * L);
        ctx.lineTo(sx + Math.cos(a + 2.5) * 7, sy + Math.sin(a + 2.5) * 7);
        ctx.lineTo(sx + Math.cos(a - 2.5) * 7, sy + Math.sin(a - 2.5) * 7);
        ctx.closePath();
        ctx.fillStyle = c;
        ctx.fill();
      }
      ctx.beginPath();
      ctx.arc(sx, sy, w.id === state.selected ? 7 : 5, 0, 2 * Math.PI);
      ctx.fillStyle = c;
      ctx.fill();
      ctx.lineWidth = 1.5;
      ctx.strokeStyle = "#fff";
      ctx.stroke();
      if (f.workers.length <= LABELS_UP_TO || w.id === state.selected) label(w.id, sx + 7, sy + 12, "#222");
      state.drawn.workers++;
    }
    state.renderMs = performance.now() - t0;
  }
  let drawPending = false;
  function requestDraw() {
    if (drawPending) return;
    drawPending = true;
    requestAnimationFrame(() => { drawPending = false; draw(); });
  }

  // ---- side panel -----------------------------------------------------------------
  function keysOf(p) {
    const ks = Object.keys(p).filter((k) => k !== "unknown" && k !== "irrational").sort();
    ks.push("unknown", "irrational");
    return ks;
  }
  const rows = new Map();
  function workerRow(w) {
    let row = rows.get(w.id);
    if (!row) {
      row = document.createElement("div");
      row.className = "worker";
      row.dataset.id = w.id;
      row.innerHTML = '<span class="wid"></span><span class="wstate"></span><span class="stack"></span>';
      row.querySelector(".wid").textContent = w.id;
      row.addEventListener("click", () => select(w.id));
      rows.set(w.id, row);
    }
    return row;
  }
  function fillStack(el, p) {
    const ks = p ? keysOf(p) : [];
    if (el.childElementCount !== ks.length || el.dataset.keys !== ks.join(",")) {
      el.textContent = "";
      for (const k of ks) {
        const s = document.createElement("span");
        s.className = "seg";
        s.dataset.k = k;
        s.style.background = colorOf(k);
        s.title = k;
        el.appendChild(s);
      }
      el.dataset.keys = ks.join(",");
    }
    let i = 0;
    for (const s of el.children) {
      const v = p[ks[i++]];
      s.dataset.p = v;
      s.style.width = (100 * v).toFixed(2) + "%";
    }
  }
  function updatePanel(f) {
    $("n-workers").textContent = f.workers.length;
    $("n-robots").textContent = f.robots.length;
    $("n-goals").textContent = f.goals.length;
    const box = $("workers");
    const seen = new Set();
    const sorted = f.workers.slice().sort((a, b) => a.id.localeCompare(b.id, undefined, { numeric: true }));
    let prev = null;
    for (const w of sorted) {
      seen.add(w.id);
      const row = workerRow(w);
      row.dataset.state = w.state == null ? "" : w.state;
      row.dataset.header = w.headerId == null ? "" : w.headerId;
      row.classList.toggle("selected", w.id === state.selected);
      const st = row.children[1];
      const top = w.p && w.state != null ? w.p[w.state] : null;
      st.textContent = w.state == null ? "…" : `${w.state} ${top != null ? top.toFixed(2) : ""}`;
      st.style.color = colorOf(w.state);
      fillStack(row.children[2], w.p);
      const want = prev ? prev.nextSibling : box.firstChild;
      if (want !== row) box.insertBefore(row, want);
      prev = row;
    }
    for (const [id, row] of rows) {
      if (!seen.has(id)) { row.remove(); rows.delete(id); state.history.delete(id); }
    }
    // goals
    const gl = $("goals");
    const gids = f.goals.map((g) => g.id + (g.applied ? "" : "*")).join(",");
    if (gl.dataset.ids !== gids) {
      gl.textContent = "";
      for (const g of f.goals) {
        const li = document.createElement("li");
        li.dataset.id = g.id;
        li.className = g.applied ? "" : "pending";
        li.innerHTML = '<i class="sw"></i><span></span><button title="remove">×</button>';
        li.querySelector(".sw").style.background = colorOf(g.id);
        li.querySelector("span").textContent = g.id;
        li.querySelector("button").addEventListener("click", () => removeGoal(g.id));
        gl.appendChild(li);
      }
      gl.dataset.ids = gids;
    }
    // robots
    const rl = $("robots");
    rl.textContent = "";
    for (const r of f.robots) {
      const li = document.createElement("li");
      li.dataset.id = r.id;
      li.dataset.x = r.x;
      li.dataset.y = r.y;
      li.textContent = `${r.id}  (${r.x.toFixed(2)}, ${r.y.toFixed(2)})${r.offline ? " offline" : ""}`;
      rl.appendChild(li);
    }
    updateDetail(f);
  }
  function select(id) {
    state.selected = id;
    const f = state.frame;
    if (f) { updatePanel(f); requestDraw(); }
  }
  function updateDetail(f) {
    const w = state.selected && f.workers.find((x) => x.id === state.selected);
    $("detail").hidden = !w;
    if (!w) return;
    $("detail-id").textContent = w.id;
    $("detail-state").textContent = w.state == null ? "" : "→ " + w.state;
    const bars = $("detail-bars");
    bars.textContent = "";
    if (w.p) {
      for (const k of keysOf(w.p)) {
        const b = document.createElement("div");
        b.className = "bar";
        b.dataset.k = k;
        b.dataset.p = w.p[k];
        b.innerHTML = '<span class="key"></span><span class="track"><span class="fill"></span></span><span class="val"></span>';
        b.querySelector(".key").textContent = k;
        const fill = b.querySelector(".fill");
        fill.style.display = "block";
        fill.style.width = (100 * w.p[k]).toFixed(2) + "%";
        fill.style.background = colorOf(k);
        b.querySelector(".val").textContent = w.p[k].toFixed(3);
        bars.appendChild(b);
      }
    }
    drawHistory(w.id);
  }
  function drawHistory(id) {
    const hc = $("history"), h = hc.getContext("2d");
    const dpr = window.devicePixelRatio || 1, W = hc.clientWidth, H = hc.clientHeight;
    hc.width = W * dpr; hc.height = H * dpr;
    h.setTransform(dpr, 0, 0, dpr, 0, 0);
    h.clearRect(0, 0, W, H);
    const hist = state.history.get(id) || [];
    if (hist.length < 2) return;
    const tEnd = hist[hist.length - 1].t, x = (t) => W - (tEnd - t) / HISTORY_S * W, y = (p) => H - 4 - p * (H - 8);
    h.strokeStyle = "#eee";
    h.beginPath(); h.moveTo(0, y(0.5)); h.lineTo(W, y(0.5)); h.stroke();
    const keys = new Set();
    for (const e of hist) for (const k in e.p) keys.add(k);
    for (const k of keys) {
      h.strokeStyle = colorOf(k);
      h.lineWidth = 1.5;
      h.beginPath();
      let started = false;
      for (const e of hist) {
        const v = e.p[k];
        if (v == null) { started = false; continue; }
        if (!started) { h.moveTo(x(e.t), y(v)); started = true; } else h.lineTo(x(e.t), y(v));
      }
      h.stroke();
    }
  }
  function remember(f) {
    for (const w of f.workers) {
      if (!w.p) continue;
      let hist = state.history.get(w.id);
      if (!hist) { hist = []; state.history.set(w.id, hist); }
      const last = hist[hist.length - 1];
      if (last && last.header === w.headerId) continue;
      hist.push({ t: f.t, p: w.p, header: w.headerId });
      while (hist.length && f.t - hist[0].t > HISTORY_S) hist.shift();
    }
  }

  // ---- goals from the page --------------------------------------------------------
  function nextGoalId() {
    const used = new Set(state.frame ? state.frame.goals.map((g) => g.id) : []);
    for (let i = 1; ; i++) if (!used.has("goal-" + i)) return "goal-" + i;
  }
  async function putGoal(id, x, y) {
    try {
      await api("PUT", "api/goals/" + encodeURIComponent(id), { x: +x.toFixed(3), y: +y.toFixed(3) });
      say(`goal ${id} at (${x.toFixed(2)}, ${y.toFixed(2)}) published`, true);
    } catch (e) { say(e.message); }
  }
  async function removeGoal(id) {
    try { await api("DELETE", "api/goals/" + encodeURIComponent(id)); say(`goal ${id} removed`, true); } catch (e) { say(e.message); }
  }
  $("add-goal").addEventListener("click", () => {
    state.adding = !state.adding;
    $("add-goal").setAttribute("aria-pressed", String(state.adding));
    if (state.adding && !$("goal-id").value) $("goal-id").value = nextGoalId();
  });
  function eventXY(ev) {
    const r = canvas.getBoundingClientRect();
    return [ev.clientX - r.left, ev.clientY - r.top];
  }
  function hit(list, px, py, radius) {
    let best = null, bd = radius * radius;
    for (const o of list) {
      if (o.x == null) continue;
      const [sx, sy] = worldToScreen(o.x, o.y), d = (sx - px) ** 2 + (sy - py) ** 2;
      if (d <= bd) { best = o; bd = d; }
    }
    return best;
  }
  canvas.addEventListener("mousedown", (ev) => {
    if (!state.view || !state.frame) return;
    const [px, py] = eventXY(ev);
    if (state.adding) {
      const [x, y] = screenToWorld(px, py);
      const id = $("goal-id").value.trim() || nextGoalId();
      state.adding = false;
      $("add-goal").setAttribute("aria-pressed", "false");
      $("goal-id").value = "";
      putGoal(id, x, y);
      return;
    }
    const g = hit(state.frame.goals, px, py, 10);
    if (g) { state.drag = { id: g.id, moved: false }; ev.preventDefault(); return; }
    const w = hit(state.frame.workers, px, py, 10);
    if (w) select(w.id);
  });
  canvas.addEventListener("mousemove", (ev) => {
    if (!state.drag) return;
    state.drag.moved = true;
    const [px, py] = eventXY(ev), [x, y] = screenToWorld(px, py);
    const g = state.frame && state.frame.goals.find((q) => q.id === state.drag.id);
    if (g) { g.x = x; g.y = y; g.applied = false; requestDraw(); }
  });
  window.addEventListener("mouseup", (ev) => {
    const d = state.drag;
    state.drag = null;
    if (!d || !d.moved) return;
    const [x, y] = screenToWorld(...eventXY(ev));
    putGoal(d.id, x, y);
  });

  // ---- live frames ----------------------------------------------------------------
  let ws = null, backoff = 250, countStart = performance.now(), counted = 0;
  function connect() {
    const url = new URL("ws", location.href);
    url.protocol = location.protocol === "https:" ? "wss:" : "ws:";
    if (token) url.searchParams.set("token", token);
    ws = new WebSocket(url);
    ws.onopen = () => { backoff = 250; setStatus("live", "live"); };
    ws.onmessage = (ev) => {
      const f = JSON.parse(ev.data);
      if (f.type !== "frame") return;
      if (state.drag && state.frame) {
        // keep the goal being dragged where the pointer is
        const mine = state.frame.goals.find((q) => q.id === state.drag.id);
        const i = f.goals.findIndex((q) => q.id === state.drag.id);
        if (mine && i >= 0) f.goals[i] = mine;
      }
      state.frame = f;
      state.frames++;
      counted++;
      const now = performance.now();
      if (now - countStart > 2000) { state.rate = 1000 * counted / (now - countStart); counted = 0; countStart = now; $("rate").textContent = state.rate.toFixed(1); }
      remember(f);
      if (state.map && f.graphVersion !== state.map.version && !state.loadingMap) {
        state.loadingMap = true;
        loadMap().catch((e) => say(e.message)).finally(() => { state.loadingMap = false; });
      }
      updatePanel(f);
      requestDraw();
    };
    ws.onclose = (ev) => {
      setStatus("closed", ev.code === 1008 ? "token refused" : "disconnected, retrying…");
      if (ev.code === 1008) { askToken(); return; }
      setTimeout(connect, backoff);
      backoff = Math.min(backoff * 2, 5000);
    };
  }
  async function start() {
    try {
      await loadMap();
      connect();
    } catch (e) {
      setStatus("closed", e.message);
      if (!$("token-box").hidden) return;
      setTimeout(start, 2000);
    }
  }

  window.dashboard = { state, worldToScreen, screenToWorld, draw };
  start();
})();

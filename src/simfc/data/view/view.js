/* simfc view: the replay page's script (plotly.js is embedded before it).
 *
 * The data (JSON in #simfc-data) holds the UAVs' ids, layers and leaders, the sample times,
 * positions as base64 float32 (sample-major, then UAV, then x y z), leader ages (-1: unknown),
 * status broadcasts, the pairs closer than r1 at each sample and the root's planned path.
 * Every frame is drawn from those arrays alone; window.simfcView exposes the page's state.
 */
(function () {
  "use strict";
  const D = JSON.parse(document.getElementById("simfc-data").textContent);

  function f32(b64) {
    const bin = atob(b64);
    const bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    return new Float32Array(bytes.buffer);
  }

  const N = D.ids.length;
  const K = D.t.length;
  const T = D.t;
  const P = f32(D.pos);
  const AGE = D.age ? f32(D.age) : null;
  const parent = D.parent;
  const r1 = D.r1, r2 = D.r2;
  const followers = [];
  for (let i = 0; i < N; i++) if (parent[i] >= 0) followers.push(i);
  const index = new Map(D.ids.map((id, i) => [id, i]));
  const layerIdx = [];
  for (let L = 1; L <= D.depth; L++) layerIdx.push([]);
  for (let i = 0; i < N; i++) if (i !== D.root) layerIdx[D.layer[i] - 1].push(i);
  const closeAt = new Map();
  D.close[0].forEach((k, m) => {
    if (!closeAt.has(k)) closeAt.set(k, []);
    closeAt.get(k).push(m);
  });
  const dtMed = K > 1 ? (T[K - 1] - T[0]) / (K - 1) : 1;
  const BWIN = Math.max(1.0, dtMed); // a broadcast stays on screen this long (s)
  const order = D.broadcast_t.map((_, m) => m).sort((a, b) => D.broadcast_t[a] - D.broadcast_t[b]);
  const BT = order.map((m) => D.broadcast_t[m]);
  const BU = order.map((m) => D.broadcast_uav[m]);
  const RICH_HOVER = N <= 2000;

  const st = { k: 0, playing: false, speed: 5, selected: -1, follow: true, three: D.three_d, simT: T[0] };

  const X = (k, i) => P[(k * N + i) * 3];
  const Y = (k, i) => P[(k * N + i) * 3 + 1];
  const Z = (k, i) => P[(k * N + i) * 3 + 2];
  function dist(k, i, j) {
    const dx = X(k, i) - X(k, j), dy = Y(k, i) - Y(k, j), dz = Z(k, i) - Z(k, j);
    return Math.sqrt(dx * dx + dy * dy + dz * dz);
  }
  function age(k, i) {
    if (!AGE) return null;
    const a = AGE[k * N + i];
    return a < 0 ? null : a;
  }
  function frameOf(t) {
    let lo = 0, hi = K - 1;
    if (t <= T[0]) return 0;
    if (t >= T[K - 1]) return K - 1;
    while (hi - lo > 1) {
      const mid = (lo + hi) >> 1;
      if (T[mid] <= t) lo = mid; else hi = mid;
    }
    return lo;
  }
  function lowerBound(arr, x) {
    let lo = 0, hi = arr.length;
    while (lo < hi) {
      const mid = (lo + hi) >> 1;
      if (arr[mid] < x) lo = mid + 1; else hi = mid;
    }
    return lo;
  }

  // the fixed half-size of the followed view: the largest half-span of the swarm
  let half = 10;
  let gx0 = Infinity, gx1 = -Infinity, gy0 = Infinity, gy1 = -Infinity;
  for (let k = 0; k < K; k++) {
    let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
    for (let i = 0; i < N; i++) {
      const x = X(k, i), y = Y(k, i);
      if (x < x0) x0 = x; if (x > x1) x1 = x; if (y < y0) y0 = y; if (y > y1) y1 = y;
    }
    half = Math.max(half, 0.5 * (x1 - x0) * 1.15 + 5, 0.5 * (y1 - y0) * 1.15 + 5);
    gx0 = Math.min(gx0, x0); gx1 = Math.max(gx1, x1); gy0 = Math.min(gy0, y0); gy1 = Math.max(gy1, y1);
  }
  let gz0 = Infinity, gz1 = -Infinity;
  for (let m = 2; m < P.length; m += 3) { if (P[m] < gz0) gz0 = P[m]; if (P[m] > gz1) gz1 = P[m]; }
  gz0 -= 5; gz1 += 5;
  for (const p of D.path) {
    gx0 = Math.min(gx0, p[0]); gx1 = Math.max(gx1, p[0]); gy0 = Math.min(gy0, p[1]); gy1 = Math.max(gy1, p[1]);
  }

  // ------------------------------------------------------------------ what one frame draws
  function frame(k) {
    const t = T[k];
    const f = {};
    // markers as typed arrays (no per-point boxing); hover texts per frame only when rich
    f.layers = layerIdx.map((idx) => ({
      x: Float64Array.from(idx, (i) => X(k, i)), y: Float64Array.from(idx, (i) => Y(k, i)),
      z: Float64Array.from(idx, (i) => Z(k, i)), text: RICH_HOVER ? idx.map((i) => hoverText(k, i)) : null,
    }));
    f.root = { x: [X(k, D.root)], y: [Y(k, D.root)], z: [Z(k, D.root)], text: [hoverText(k, D.root)] };
    const lx = [], ly = [], lz = [], ox = [], oy = [], oz = [];
    f.outsidePairs = [];
    for (const i of followers) {
      const j = parent[i];
      const d = dist(k, i, j);
      const out = d < r1 || d > r2;
      const ax = out ? ox : lx, ay = out ? oy : ly, az = out ? oz : lz;
      ax.push(X(k, i), X(k, j), null); ay.push(Y(k, i), Y(k, j), null); az.push(Z(k, i), Z(k, j), null);
      if (out) f.outsidePairs.push([D.ids[i], D.ids[j]]);
    }
    f.links = { x: lx, y: ly, z: lz };
    f.outside = { x: ox, y: oy, z: oz };
    const cx = [], cy = [], cz = [], mx = [], my = [], mz = [];
    f.closePairs = [];
    for (const m of closeAt.get(k) || []) {
      const i = D.close[1][m], j = D.close[2][m];
      cx.push(X(k, i), X(k, j), null); cy.push(Y(k, i), Y(k, j), null); cz.push(Z(k, i), Z(k, j), null);
      mx.push(0.5 * (X(k, i) + X(k, j))); my.push(0.5 * (Y(k, i) + Y(k, j))); mz.push(0.5 * (Z(k, i) + Z(k, j)));
      f.closePairs.push([D.ids[i], D.ids[j]]);
    }
    f.close = { x: cx, y: cy, z: cz };
    f.closeMarks = { x: mx, y: my, z: mz };
    const bx = [], by = [], bz = [], bs = [], bo = [];
    f.broadcasting = [];
    for (let m = lowerBound(BT, t - BWIN + 1e-9); m < BT.length && BT[m] <= t + 1e-9; m++) {
      const i = BU[m];
      const a = (t - BT[m]) / BWIN; // 0 as it goes out, 1 when it fades
      bx.push(X(k, i)); by.push(Y(k, i)); bz.push(Z(k, i));
      bs.push(14 + 26 * a); bo.push(1 - 0.7 * a);
      f.broadcasting.push(D.ids[i]);
    }
    f.bcast = { x: bx, y: by, z: bz, size: bs, opacity: bo };
    const rx = [], ry = [], rz = [];
    if (st.selected >= 0) {
      const s = st.selected, x0 = X(k, s), y0 = Y(k, s), z0 = Z(k, s);
      for (const r of [r1, r2]) {
        for (let a = 0; a <= 64; a++) {
          const th = (2 * Math.PI * a) / 64;
          rx.push(x0 + r * Math.cos(th)); ry.push(y0 + r * Math.sin(th)); rz.push(z0);
        }
        rx.push(null); ry.push(null); rz.push(null);
      }
    }
    f.rings = { x: rx, y: ry, z: rz };
    f.sel = st.selected >= 0
      ? { x: [X(k, st.selected)], y: [Y(k, st.selected)], z: [Z(k, st.selected)] }
      : { x: [], y: [], z: [] };
    return f;
  }

  function hoverText(k, i) {
    const id = D.ids[i];
    if (!RICH_HOVER) return parent[i] >= 0 ? `${id}, leader ${D.ids[parent[i]]}` : `${id} (root)`;
    if (parent[i] < 0) return `${id} (root)`;
    const a = age(k, i);
    return `${id}, leader ${D.ids[parent[i]]}<br>distance to leader ${dist(k, i, parent[i]).toFixed(1)} m` +
      (a === null ? "" : `<br>leader age ${a.toFixed(1)} s`);
  }

  // ------------------------------------------------------------------ the figures
  const topDiv = document.getElementById("top");
  const threeDiv = document.getElementById("three");
  const tlDiv = document.getElementById("timeline");
  const TRACE = ["path", "links", "outside", "close", "closeMarks", "bcast", "rings", "sel"];
  const tr = {}; // name -> trace index (same in both views)
  const uavTraces = [];
  const baseSize = { "2d": {}, "3d": {} }; // trace index -> marker size (restyle sets every trace's)

  function traces(f, gl) {
    const type = gl === "3d" ? "scatter3d" : "scattergl";
    const z3 = (o) => (gl === "3d" ? { z: o.z } : {});
    const line = (o, color, width, name, extra) => Object.assign(
      { type, mode: "lines", x: o.x, y: o.y, name, hoverinfo: "skip", line: { color, width }, connectgaps: false },
      z3(o), extra || {});
    // the planned path only from above: in 3-D it would stretch the scene to the whole flight
    const path = gl === "3d" ? { x: [], y: [], z: [] } : { x: D.path.map((p) => p[0]), y: D.path.map((p) => p[1]) };
    const list = [
      line(path, "#888", 1.5, "root path (planned)", gl === "3d" ? {} : { line: { color: "#888", width: 1.5, dash: "dot" } }),
      line(f.links, "#555", 1, "follower-leader link"),
      line(f.outside, "#e67e22", 3.5, "link outside [r1, r2]"),
      line(f.close, "#c0392b", 4, "pair closer than r1"),
      Object.assign({ type, mode: "markers", x: f.closeMarks.x, y: f.closeMarks.y, name: "collision (< r1)",
        hoverinfo: "skip", marker: { symbol: gl === "3d" ? "x" : "x-open", size: 16, color: "#c0392b", line: { width: 3, color: "#c0392b" } } }, z3(f.closeMarks)),
      Object.assign({ type, mode: "markers", x: f.bcast.x, y: f.bcast.y, name: "status broadcast", hoverinfo: "skip",
        marker: { symbol: gl === "3d" ? "circle-open" : "circle-open", size: f.bcast.size, opacity: gl === "3d" ? 0.8 : f.bcast.opacity,
          color: "#8e44ad", line: { width: 2, color: "#8e44ad" } } }, z3(f.bcast)),
      line(f.rings, "#16a085", 1.5, "r1 / r2 of the selected UAV", gl === "3d" ? {} : { line: { color: "#16a085", width: 1.5, dash: "dash" } }),
      Object.assign({ type, mode: "markers", x: f.sel.x, y: f.sel.y, name: "selected", hoverinfo: "skip",
        marker: { symbol: "circle-open", size: 20, color: "#111", line: { width: 2, color: "#111" } } }, z3(f.sel)),
    ];
    TRACE.forEach((name, n) => { tr[name] = n; });
    const size = N > 2000 ? 4 : N > 300 ? 6 : 10;
    layerIdx.forEach((idx, L) => {
      const text = f.layers[L].text || idx.map((i) => hoverText(0, i));
      list.push(Object.assign({ type, mode: "markers", x: f.layers[L].x, y: f.layers[L].y, text,
        customdata: idx, hoverinfo: "text", name: `layer ${L + 1}` + (L === 0 ? " (backbone)" : ""), meta: "uav",
        marker: { size: gl === "3d" ? size * 0.6 : size, color: D.layer_colors[L], line: { width: N > 2000 ? 0 : 1, color: "#222" } } },
      z3(f.layers[L])));
    });
    list.push(Object.assign({ type, mode: "markers", x: f.root.x, y: f.root.y, text: f.root.text, customdata: [D.root],
      hoverinfo: "text", name: "root", meta: "uav",
      marker: { symbol: gl === "3d" ? "diamond" : "star", size: gl === "3d" ? 8 : 18, color: D.layer_colors[0], line: { width: 1, color: "#222" } } },
    z3(f.root)));
    if (gl !== "3d") { uavTraces.length = 0; list.forEach((t, n) => { if (t.meta === "uav") uavTraces.push(n); }); }
    list.forEach((t, n) => { baseSize[gl][n] = t.marker && !Array.isArray(t.marker.size) ? t.marker.size : 6; });
    return list;
  }

  function topRange(k) {
    if (!st.follow) {
      const cx = 0.5 * (gx0 + gx1), cy = 0.5 * (gy0 + gy1), h = 0.55 * Math.max(gx1 - gx0, gy1 - gy0) + 10;
      return { x: [cx - h, cx + h], y: [cy - h, cy + h] };
    }
    let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
    for (let i = 0; i < N; i++) {
      const x = X(k, i), y = Y(k, i);
      if (x < x0) x0 = x; if (x > x1) x1 = x; if (y < y0) y0 = y; if (y > y1) y1 = y;
    }
    const cx = 0.5 * (x0 + x1), cy = 0.5 * (y0 + y1);
    return { x: [cx - half, cx + half], y: [cy - half, cy + half] };
  }

  function sceneAxes(k) {
    const r = topRange(k);
    const w = r.x[1] - r.x[0];
    return {
      aspectmode: "manual", aspectratio: { x: 1, y: (r.y[1] - r.y[0]) / w, z: Math.max(0.15, (gz1 - gz0) / w) },
      xaxis: { title: { text: "east (m)" }, range: r.x }, yaxis: { title: { text: "north (m)" }, range: r.y },
      zaxis: { title: { text: "up (m)" }, range: [gz0, gz1] },
    };
  }

  const cfg = { responsive: true, displaylogo: false, scrollZoom: true };
  const f0 = frame(0);
  const rg = topRange(0);
  const topLayout = {
    margin: { l: 55, r: 10, t: 30, b: 40 }, title: { text: "top view", font: { size: 13 } },
    xaxis: { title: { text: "east (m)" }, range: rg.x, zeroline: false },
    yaxis: { title: { text: "north (m)" }, range: rg.y, scaleanchor: "x", scaleratio: 1, zeroline: false },
    hovermode: "closest", showlegend: true, legend: { orientation: "h", y: -0.12, font: { size: 11 } },
    uirevision: "keep",
  };
  const threeLayout = {
    margin: { l: 0, r: 0, t: 30, b: 0 }, title: { text: "3-D view", font: { size: 13 } }, showlegend: false,
    scene: sceneAxes(0),
    uirevision: "keep",
  };
  Plotly.newPlot(topDiv, traces(f0, "2d"), topLayout, cfg);
  let threeReady = false;
  function ensureThree() {
    if (threeReady || !st.three) return;
    threeDiv.classList.remove("off");
    Plotly.newPlot(threeDiv, traces(frame(st.k), "3d"), threeLayout, cfg);
    threeDiv.on("plotly_click", onClick);
    threeReady = true;
  }

  // timeline: pairs outside the annulus per sample, collisions, broadcasts
  const closeCount = T.map((_, k) => (closeAt.get(k) || []).length);
  const ck = [], cc = [];
  closeCount.forEach((c, k) => { if (c > 0) { ck.push(T[k]); cc.push(c); } });
  const tl = [
    { type: "scatter", mode: "lines", x: T, y: D.outside, name: "links outside [r1, r2]", line: { color: "#e67e22", width: 1.5 }, hovertemplate: "t = %{x} s: %{y} links outside<extra></extra>" },
    { type: "scatter", mode: "markers", x: ck, y: cc, name: "pairs closer than r1", marker: { color: "#c0392b", symbol: "x", size: 9 }, hovertemplate: "t = %{x} s: %{y} pairs closer than r1<extra></extra>" },
    { type: "scatter", mode: "markers", x: BT, y: BT.map(() => 0), yaxis: "y2", name: "status broadcasts", marker: { color: "#8e44ad", symbol: "line-ns-open", size: 10 }, text: BU.map((i) => D.ids[i]), hovertemplate: "%{text} broadcast at t = %{x} s<extra></extra>" },
  ];
  const tlLayout = {
    margin: { l: 55, r: 10, t: 10, b: 35 }, showlegend: true, legend: { orientation: "h", y: 1.15, font: { size: 11 } },
    xaxis: { title: { text: "time (s)" }, range: [T[0], T[K - 1]] },
    yaxis: { title: { text: "pairs" }, rangemode: "tozero", domain: [0.25, 1] },
    yaxis2: { domain: [0, 0.18], showticklabels: false, range: [-1, 1], title: { text: "" } },
    hovermode: "closest",
  };
  Plotly.newPlot(tlDiv, tl, tlLayout, cfg);
  // the timeline's cursor is a plain element over the plot: moving it costs no redraw
  const cursor = document.createElement("div");
  cursor.id = "cursor";
  tlDiv.style.position = "relative";
  tlDiv.appendChild(cursor);
  function moveCursor(t) {
    const L = tlDiv._fullLayout;
    if (!L || !L.xaxis) return;
    cursor.style.left = `${L._size.l + L.xaxis.l2p(t)}px`;
    cursor.style.top = `${L._size.t}px`;
    cursor.style.height = `${L._size.h}px`;
  }
  tlDiv.on("plotly_relayout", () => moveCursor(T[st.k]));
  tlDiv.on("plotly_afterplot", () => moveCursor(T[st.k]));

  // ------------------------------------------------------------------ drawing a frame
  function update(gd, f, is3d, layout) {
    const names = ["links", "outside", "close", "closeMarks", "bcast", "rings", "sel"];
    const parts = names.map((n) => [tr[n], f[n], []]);
    f.layers.forEach((l, L) => parts.push([TRACE.length + L, l, l.text]));
    parts.push([TRACE.length + f.layers.length, f.root, f.root.text]);
    const idx = parts.map((p) => p[0]);
    const upd = { x: parts.map((p) => p[1].x), y: parts.map((p) => p[1].y) };
    if (is3d) upd.z = parts.map((p) => p[1].z);
    else if (RICH_HOVER) upd.text = parts.map((p) => p[2]); // else the static ids stay
    upd["marker.size"] = idx.map((n) => (n === tr.bcast ? f.bcast.size : baseSize[is3d ? "3d" : "2d"][n]));
    if (!is3d) upd["marker.opacity"] = idx.map((n) => (n === tr.bcast ? f.bcast.opacity : 1));
    return Plotly.update(gd, upd, layout || {}, idx); // one redraw: data and view together
  }

  function setFrame(k, fromPlay) {
    k = Math.max(0, Math.min(K - 1, k | 0));
    st.k = k;
    if (!fromPlay) st.simT = T[k];
    const f = frame(k);
    st.last = f;
    const r = st.follow ? topRange(k) : null;
    update(topDiv, f, false, r ? { "xaxis.range": r.x, "yaxis.range": r.y } : {});
    if (threeReady && st.three) {
      update(threeDiv, f, true, r ? { "scene.xaxis.range": r.x, "scene.yaxis.range": r.y } : {});
    }
    moveCursor(T[k]);
    slider.value = String(k);
    clock.textContent = `t = ${T[k].toFixed(1)} s` + (K > 1 ? ` (${k + 1}/${K})` : "");
    showInfo();
    return k;
  }

  // ------------------------------------------------------------------ the side panel
  const info = document.getElementById("info");
  function fmt(v, d) { return v === null || v === undefined ? "-" : Number(v).toFixed(d); }
  function showInfo() {
    const i = st.selected;
    if (i < 0) return;
    const k = st.k;
    const rows = [["UAV", `<b id="info-id">${D.ids[i]}</b> (layer ${D.layer[i]}${i === D.root ? ", root" : ""})`]];
    if (parent[i] >= 0) {
      const d = dist(k, i, parent[i]);
      const ok = d >= r1 && d <= r2;
      rows.push(["leader", `<span id="info-leader">${D.ids[parent[i]]}</span>`]);
      rows.push(["distance to leader", `<span class="${ok ? "ok" : "bad"}">${d.toFixed(2)} m</span> ${ok ? "inside" : "outside"} [${r1}, ${r2}]`]);
      const a = age(k, i);
      rows.push(["leader age", a === null ? (AGE ? "unknown" : "not recorded") : `${a.toFixed(2)} s`]);
    } else {
      rows.push(["leader", `<span id="info-leader">none (root)</span>`]);
    }
    const kids = followers.filter((j) => parent[j] === i).length;
    if (kids) rows.push(["followers", String(kids)]);
    rows.push(["position", `${fmt(X(k, i), 1)}, ${fmt(Y(k, i), 1)}, ${fmt(Z(k, i), 1)} m`]);
    const close = (closeAt.get(k) || []).filter((m) => D.close[1][m] === i || D.close[2][m] === i)
      .map((m) => D.ids[D.close[1][m] === i ? D.close[2][m] : D.close[1][m]]);
    if (close.length) rows.push(["closer than r1 to", `<span class="bad">${close.join(", ")}</span>`]);
    info.innerHTML = `<table>${rows.map((r) => `<tr><td>${r[0]}</td><td>${r[1]}</td></tr>`).join("")}</table>`;
  }

  function select(i) {
    st.selected = i;
    setFrame(st.k, true);
  }
  function onClick(ev) {
    const p = ev && ev.points && ev.points[0];
    if (!p || p.customdata === undefined || p.customdata === null) return;
    select(Number(p.customdata));
  }
  topDiv.on("plotly_click", onClick);
  tlDiv.on("plotly_click", (ev) => { if (ev.points && ev.points[0]) setFrame(frameOf(ev.points[0].x + 1e-9)); });

  const legend = document.getElementById("legend");
  legend.innerHTML = [
    ...D.layer_colors.map((c, L) => `<div><span class="dot" style="background:${c}"></span>layer ${L + 1}${L === 0 ? " (backbone; root: star)" : ""}</div>`),
    `<div><span class="sw" style="border-color:#555"></span>follower-leader link</div>`,
    `<div><span class="sw" style="border-color:#e67e22"></span>link outside [r1, r2] = [${r1}, ${r2}] m</div>`,
    `<div><span class="sw" style="border-color:#c0392b"></span>pair closer than r1 (collision)</div>`,
    `<div><span class="dot" style="background:none;border:2px solid #8e44ad"></span>status broadcast (for ${BWIN.toFixed(1)} s)</div>`,
  ].join("");
  const clist = document.getElementById("collisions");
  const items = [];
  for (let m = 0; m < D.close[0].length && items.length < 200; m++) {
    const k = D.close[0][m];
    items.push(`<li data-k="${k}" data-i="${D.close[1][m]}">t = ${T[k].toFixed(1)} s: ${D.ids[D.close[1][m]]} - ${D.ids[D.close[2][m]]}</li>`);
  }
  clist.innerHTML = items.length ? items.join("") : "<li style='color:#1e8449;list-style:none'>none at the recorded samples</li>";
  clist.addEventListener("click", (ev) => {
    const li = ev.target.closest("li[data-k]");
    if (!li) return;
    st.selected = Number(li.dataset.i);
    setFrame(Number(li.dataset.k));
  });

  // ------------------------------------------------------------------ controls
  const slider = document.getElementById("slider");
  const clock = document.getElementById("clock");
  const playBtn = document.getElementById("play");
  slider.max = String(K - 1);
  slider.addEventListener("input", () => setFrame(Number(slider.value)));
  document.getElementById("speed").addEventListener("change", (ev) => { st.speed = Number(ev.target.value); });
  const follow = document.getElementById("follow");
  follow.addEventListener("change", () => { st.follow = follow.checked; const r = topRange(st.k); Plotly.relayout(topDiv, { "xaxis.range": r.x, "yaxis.range": r.y }); });
  const threeOn = document.getElementById("three-on");
  threeOn.checked = st.three;
  threeOn.addEventListener("change", () => {
    st.three = threeOn.checked;
    if (st.three) { ensureThree(); threeDiv.classList.remove("off"); setFrame(st.k, true); } else threeDiv.classList.add("off");
    window.dispatchEvent(new Event("resize"));
  });
  if (!st.three) threeDiv.classList.add("off");
  const find = document.getElementById("find");
  find.addEventListener("change", () => {
    const i = index.get(find.value.trim());
    if (i === undefined) { find.style.outline = "2px solid #c0392b"; return; }
    find.style.outline = "";
    select(i);
  });
  let lastTs = null;
  function tick(ts) {
    if (!st.playing) return;
    if (lastTs !== null) st.simT += ((ts - lastTs) / 1000) * st.speed;
    lastTs = ts;
    const k = frameOf(st.simT);
    if (k !== st.k) setFrame(k, true);
    if (st.k >= K - 1) { pause(); return; }
    requestAnimationFrame(tick);
  }
  function play() {
    if (st.k >= K - 1) setFrame(0);
    st.playing = true; lastTs = null; playBtn.innerHTML = "&#10074;&#10074; pause";
    requestAnimationFrame(tick);
  }
  function pause() { st.playing = false; playBtn.innerHTML = "&#9654; play"; }
  playBtn.addEventListener("click", () => (st.playing ? pause() : play()));
  document.addEventListener("keydown", (ev) => {
    if (ev.target.tagName === "INPUT" && ev.target.type === "text") return;
    if (ev.key === " ") { ev.preventDefault(); st.playing ? pause() : play(); }
    else if (ev.key === "ArrowRight") setFrame(st.k + 1);
    else if (ev.key === "ArrowLeft") setFrame(st.k - 1);
  });

  // ------------------------------------------------------------------ header
  const m = D.metrics;
  document.getElementById("title").textContent =
    `${D.title}${D.kind === "field" ? " (field flight)" : ""}: ${D.controller}, ${N} UAVs, seed ${D.seed}`;
  const bits = [];
  for (const [key, label, d] of [["duration", "duration", 0], ["NTAD", "NTAD", 1], ["min_separation", "min separation", 2], ["collisions", "collisions", 0], ["ACM", "ACM", 2], ["NLP", "NLP", 0]]) {
    if (m[key] !== undefined && m[key] !== null) bits.push(`${label} ${typeof m[key] === "number" ? Number(m[key]).toFixed(d) : m[key]}`);
  }
  document.getElementById("summary").textContent = bits.join(" · ") + ` · r1 = ${r1} m, r2 = ${r2} m`;
  const notes = [];
  if (D.stride > 1) notes.push(`Samples thinned for the page: every ${D.stride}th of ${D.samples_total} kept (${K}).`);
  if (!AGE) notes.push("Leader ages are not recorded in this folder.");
  if (!BT.length) notes.push("No status broadcasts are recorded in this folder.");
  if (D.collision_pairs.length) notes.push(`metrics.json: ${D.collision_pairs.length} pair(s) came closer than r1 at some control period: ${D.collision_pairs.slice(0, 5).map((p) => p.join("-")).join(", ")}${D.collision_pairs.length > 5 ? ", ..." : ""}.`);
  document.getElementById("notes").textContent = notes.join(" ");

  ensureThree();
  setFrame(0);

  // ------------------------------------------------------------------ the page's state
  function topPoint(i) {
    const L = topDiv._fullLayout;
    const box = topDiv.getBoundingClientRect();
    return {
      x: box.left + L._size.l + L.xaxis.l2p(X(st.k, i)),
      y: box.top + L._size.t + L.yaxis.l2p(Y(st.k, i)),
    };
  }
  window.simfcView = {
    ready: true, N, K, times: T, ids: D.ids,
    frame: () => st.k,
    time: () => T[st.k],
    setFrame: (k) => setFrame(k),
    setTime: (t) => setFrame(frameOf(t + 1e-9)),
    select: (i) => select(typeof i === "string" ? index.get(i) : i),
    selected: () => st.selected,
    play, pause, playing: () => st.playing,
    /* the UAV markers as drawn: [{id, x, y}] read back from the top view's traces */
    markers: () => {
      const out = [];
      for (const n of uavTraces) {
        const t = topDiv.data[n];
        t.customdata.forEach((i, m) => out.push({ id: D.ids[i], x: t.x[m], y: t.y[m] }));
      }
      return out;
    },
    markers3d: () => {
      if (!threeReady) return [];
      const out = [];
      for (const n of uavTraces) {
        const t = threeDiv.data[n];
        t.customdata.forEach((i, m) => out.push({ id: D.ids[i], x: t.x[m], y: t.y[m], z: t.z[m] }));
      }
      return out;
    },
    highlighted: () => ({
      outside: st.last.outsidePairs, close: st.last.closePairs, broadcasting: st.last.broadcasting,
      closeMarks: topDiv.data[tr.closeMarks].x.length, outsideSegments: topDiv.data[tr.outside].x.filter((v) => v === null).length,
      rings: topDiv.data[tr.rings].x.filter((v) => v !== null).length,
    }),
    screenPoint: topPoint,
    infoText: () => info.innerText,
  };
})();

// The WiSAR map: draws the records the server pushes (see wisar_sim/web/state.py) on a
// canvas, at the live end or at any time on the timeline.  Served by the project; nothing
// is fetched from elsewhere, and nothing is sent back.
'use strict';

const UAV = '#1a9641', UGV = '#2c7bb6', INTERCEPT = '#c2185b', TRACK = '#ff8c00';
const DET = '#ffb000', TRUTH = '#d7191c', OTHER = '#f781bf';
const TRAIL_S = 120;          // trail behind each vehicle (simulated s)
const TRACK_KEEP_S = 5;       // a sighting older than this is no longer drawn
const PLAN_AHEAD_S = 300;     // how much of each remaining plan is drawn (simulated s)
const PLAY_RATE = 30;         // playback: simulated s per wall s

const S = {
  meta: { vehicles: [], title: '', n_true: null }, mode: 'live',
  per: { pose: {}, path: {}, mode: {}, sighting: {}, aim: {} },
  curves: [], targets: [], events: [], clocks: [],
  terrain: null, terrainImg: null,
  T: null, follow: true, playing: false, lastFrame: null,
  view: null, userView: false, dirty: true,
  shownEvents: -1, shownT: null,
};

const $ = (id) => document.getElementById(id);
const canvas = $('map');
let ctx = canvas.getContext('2d');  // the drawing helpers' target (see background())

// ------------------------------------------------------------------ records
function pushSorted(arr, r) {
  if (!arr.length || arr[arr.length - 1].t <= r.t) { arr.push(r); return; }
  let lo = 0, hi = arr.length;
  while (lo < hi) { const m = (lo + hi) >> 1; if (arr[m].t <= r.t) lo = m + 1; else hi = m; }
  arr.splice(lo, 0, r);
}
// index of the last record at or before t (-1 if none)
function at(arr, t) {
  let lo = 0, hi = arr.length;
  while (lo < hi) { const m = (lo + hi) >> 1; if (arr[m].t <= t) lo = m + 1; else hi = m; }
  return lo - 1;
}
function latest(arr, t) { const i = at(arr, t); return i >= 0 ? arr[i] : null; }
function perVehicle(kind, v) { return S.per[kind][v] || (S.per[kind][v] = []); }

function ingest(r) {
  switch (r.k) {
    case 'clock': pushSorted(S.clocks, r); break;
    case 'pose': case 'path': case 'mode': case 'sighting': case 'aim':
      pushSorted(perVehicle(r.k, r.v), r); break;
    case 'curves': pushSorted(S.curves, r); break;
    case 'targets': pushSorted(S.targets, r); break;
    case 'event': pushSorted(S.events, r); S.shownEvents = -1; break;
    case 'vehicles': setVehicles(r.vehicles); break;
    case 'terrain': loadTerrain(r); break;
  }
}
function tRange() {
  if (!S.clocks.length) return null;
  return [S.clocks[0].t, S.clocks[S.clocks.length - 1].t];
}
function loadTerrain(r) {
  const img = new Image();
  img.onload = () => { S.terrainImg = img; S.terrain = r; invalidate(); };
  img.src = r.url;
}

// ------------------------------------------------------------------ vehicles list
function label(v) { const [k, i] = v.split('_'); return k.toUpperCase() + '-' + i; }
function setVehicles(names) {
  S.meta.vehicles = names.slice();
  const ul = $('vehicles');
  for (const v of names) {
    if (ul.querySelector(`li[data-vehicle="${v}"]`)) continue;
    const li = document.createElement('li');
    li.dataset.vehicle = v; li.dataset.kind = v.slice(0, 3); li.dataset.mode = '';
    li.innerHTML = '<span class="dot"></span><span class="name"></span><span class="mode"></span>';
    li.querySelector('.name').textContent = label(v);
    ul.appendChild(li);
  }
  // keep the team's order (UAVs first)
  const order = new Map(names.map((n, i) => [n, i]));
  [...ul.children].sort((a, b) => (order.get(a.dataset.vehicle) ?? 1e9) - (order.get(b.dataset.vehicle) ?? 1e9))
    .forEach((li) => ul.appendChild(li));
  invalidate();
}
function interceptStart(v, T) {
  let t0 = -Infinity;
  for (const e of S.events) { if (e.t > T) break; if (e.type === 'dispatch' && e.ugv === v) t0 = e.t; }
  return t0;
}
function lostAt(v, T) {
  for (const e of S.events) { if (e.t > T) break; if (e.type === 'agent_lost' && e.vehicle === v) return true; }
  return false;
}
function updateVehicleList(T) {
  for (const li of $('vehicles').children) {
    const v = li.dataset.vehicle;
    const m = latest(S.per.mode[v] || [], T);
    const mode = m ? m.mode : (S.per.pose[v] && at(S.per.pose[v], T) >= 0 ? 'search' : '');
    if (li.dataset.mode !== mode) { li.dataset.mode = mode; li.querySelector('.mode').textContent = mode || 'waiting'; }
    const lost = lostAt(v, T) ? 'true' : 'false';
    if (li.dataset.lost !== lost) li.dataset.lost = lost;
    const p = latest(S.per.pose[v] || [], T);  // where the map draws it
    if (p) { setData(li, 'x', String(p.x)); setData(li, 'y', String(p.y)); setData(li, 't', String(p.t)); }
  }
}

// ------------------------------------------------------------------ event log
function fmtXY(p) { return p ? `(${Math.round(p[0])}, ${Math.round(p[1])})` : ''; }
function describe(e) {
  const who = [e.uav, e.ugv, e.vehicle].filter(Boolean).map(label).join(' + ');
  const bits = [who, e.position ? 'at ' + fmtXY(e.position) : ''];
  if (e.how) bits.push(e.how.replace(/_/g, ' '));
  if (e.reason) bits.push(String(e.reason).replace(/_/g, ' '));
  if (e.target === true) bits.push('the lost person'); else if (e.target === false) bits.push('not the lost person');
  if (e.eta_s !== undefined) bits.push(`ETA ${Math.round(e.eta_s)} s`);
  return bits.filter(Boolean).join(' ');
}
function updateEvents(T) {
  const n = at(S.events, T) + 1;
  if (n === S.shownEvents) return;
  const ol = $('events');
  while (ol.children.length > n) ol.removeChild(ol.lastChild);
  for (let i = ol.children.length; i < n; i++) {
    const e = S.events[i];
    const li = document.createElement('li');
    li.dataset.event = e.type; li.dataset.t = e.t;
    li.innerHTML = '<span class="t"></span> <span class="type"></span> <span class="what"></span>';
    li.querySelector('.t').textContent = Math.round(e.t) + ' s';
    li.querySelector('.type').textContent = e.type;
    li.querySelector('.what').textContent = describe(e);
    ol.appendChild(li);
  }
  S.shownEvents = n;
  $('event-count').textContent = n ? `(${n})` : '';
  ol.scrollTop = ol.scrollHeight;
}

// ------------------------------------------------------------------ view
// the canvas's size in CSS pixels, read from the DOM once a frame (by size()), not once a
// point: a layout read per point cost the page more than all its drawing
let viewW = 0, viewH = 0;
function size() {
  const r = canvas.getBoundingClientRect(), d = window.devicePixelRatio || 1;
  if (canvas.width !== Math.round(r.width * d) || canvas.height !== Math.round(r.height * d)) {
    canvas.width = Math.round(r.width * d); canvas.height = Math.round(r.height * d); S.dirty = true;
  }
  viewW = r.width; viewH = r.height;
  return [r.width, r.height, d];
}
function fitBox(T) {
  let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
  const add = (x, y) => { x0 = Math.min(x0, x); x1 = Math.max(x1, x); y0 = Math.min(y0, y); y1 = Math.max(y1, y); };
  const c = latest(S.curves, T);
  if (c) for (const ln of c.lines) for (const p of ln.pts) add(p[0], p[1]);
  for (const v of S.meta.vehicles) { const p = latest(S.per.pose[v] || [], T); if (p) add(p.x, p.y); }
  const tg = latest(S.targets, T);
  if (tg) for (const p of tg.pts) add(p[0], p[1]);
  if (!isFinite(x0) && S.terrain) [x0, x1, y0, y1] = S.terrain.extent;
  if (!isFinite(x0)) return null;
  const half = Math.max(x1 - x0, y1 - y0, 1000) / 2 * 1.12;
  return { cx: (x0 + x1) / 2, cy: (y0 + y1) / 2, half };
}
function fit(T) {
  const b = fitBox(T); if (!b) return;
  const [w, h] = size();
  S.view = { cx: b.cx, cy: b.cy, s: Math.min(w, h) / (2 * b.half) };
}
function toScreen(x, y) {
  return [viewW / 2 + (x - S.view.cx) * S.view.s, viewH / 2 - (y - S.view.cy) * S.view.s];
}
function toWorld(X, Y) {
  return [S.view.cx + (X - viewW / 2) / S.view.s, S.view.cy - (Y - viewH / 2) / S.view.s];
}

// ------------------------------------------------------------------ drawing
function poly(pts, colour, width, dash) {
  if (pts.length < 2) return;
  ctx.beginPath();
  pts.forEach((p, i) => { const [X, Y] = toScreen(p[0], p[1]); if (i) ctx.lineTo(X, Y); else ctx.moveTo(X, Y); });
  ctx.strokeStyle = colour; ctx.lineWidth = width; ctx.setLineDash(dash || []); ctx.stroke(); ctx.setLineDash([]);
}
function dot(x, y, r, fill, stroke) {
  const [X, Y] = toScreen(x, y);
  ctx.beginPath(); ctx.arc(X, Y, r, 0, 2 * Math.PI); ctx.fillStyle = fill; ctx.fill();
  if (stroke) { ctx.strokeStyle = stroke; ctx.lineWidth = 1.2; ctx.stroke(); }
}
function text(x, y, s, colour, dx = 7, dy = -6, font = '11px system-ui, sans-serif') {
  const [X, Y] = toScreen(x, y);
  ctx.font = font; ctx.lineWidth = 3; ctx.strokeStyle = 'rgba(255,255,255,0.85)';
  ctx.strokeText(s, X + dx, Y + dy); ctx.fillStyle = colour; ctx.fillText(s, X + dx, Y + dy);
}
function diamond(x, y, r, fill) {
  const [X, Y] = toScreen(x, y);
  ctx.beginPath(); ctx.moveTo(X, Y - r); ctx.lineTo(X + r, Y); ctx.lineTo(X, Y + r); ctx.lineTo(X - r, Y); ctx.closePath();
  ctx.fillStyle = fill; ctx.fill(); ctx.strokeStyle = '#5a3d00'; ctx.lineWidth = 1; ctx.stroke();
}
function star(x, y, r) {
  const [X, Y] = toScreen(x, y);
  ctx.beginPath();
  for (let i = 0; i < 10; i++) {
    const a = -Math.PI / 2 + i * Math.PI / 5, rr = i % 2 ? r * 0.45 : r;
    ctx.lineTo(X + rr * Math.cos(a), Y + rr * Math.sin(a));
  }
  ctx.closePath(); ctx.fillStyle = '#ffd400'; ctx.fill(); ctx.strokeStyle = '#000'; ctx.lineWidth = 1.2; ctx.stroke();
}
function vehicleIcon(v, p, mode, lost) {
  const [X, Y] = toScreen(p.x, p.y);
  const uav = v.startsWith('uav');
  ctx.save(); ctx.translate(X, Y); ctx.rotate(-p.yaw);
  ctx.beginPath();
  if (uav) { ctx.moveTo(9, 0); ctx.lineTo(-6, 5.5); ctx.lineTo(-3, 0); ctx.lineTo(-6, -5.5); ctx.closePath(); }
  else ctx.rect(-5, -5, 10, 10);
  ctx.fillStyle = lost ? '#9e9e9e' : (uav ? UAV : UGV); ctx.fill();
  ctx.lineWidth = mode === 'track' || mode === 'virtual' || mode === 'intercept' ? 2.2 : 1.2;
  ctx.strokeStyle = mode === 'intercept' ? INTERCEPT : (mode === 'track' || mode === 'virtual') ? TRACK : '#fff';
  ctx.stroke(); ctx.restore();
  text(p.x, p.y, label(v), uav ? '#0b5d28' : '#124a75');
}

// the background (the terrain and the current curves), drawn into a layer of its own only
// when the view, the terrain or the curves change: a frame copies it and draws the vehicles
let layer = null, layerKey = '';
function background(w, h, d, T) {
  const ci = at(S.curves, T);
  const key = [S.view.cx, S.view.cy, S.view.s, w, h, d, S.terrainImg && S.terrain ? S.terrain.url : '', ci].join();
  if (key === layerKey) return layer;
  layer = layer || document.createElement('canvas');
  layer.width = Math.round(w * d); layer.height = Math.round(h * d);
  const main = ctx;
  ctx = layer.getContext('2d');
  try {
    ctx.setTransform(d, 0, 0, d, 0, 0);
    ctx.fillStyle = '#f4f4f0'; ctx.fillRect(0, 0, w, h);
    if (S.terrainImg && S.terrain) {
      const [x0, x1, y0, y1] = S.terrain.extent;
      const [X0, Y0] = toScreen(x0, y1), [X1, Y1] = toScreen(x1, y0);
      ctx.imageSmoothingEnabled = S.view.s < 0.2;
      ctx.drawImage(S.terrainImg, X0, Y0, X1 - X0, Y1 - Y0);
      ctx.imageSmoothingEnabled = true;
    }
    if (ci >= 0) curves(S.curves[ci]);
  } finally {
    ctx = main;
  }
  layerKey = key;
  return layer;
}
// iso-probability curves, each with its label; the 0 % one (a point) is the LKP
function curves(c) {
  for (const ln of c.lines) {
    if (ln.lkp) {
      const p = ln.pts[0]; if (!p) continue;
      const [X, Y] = toScreen(p[0], p[1]);
      ctx.beginPath(); ctx.moveTo(X - 6, Y - 6); ctx.lineTo(X + 6, Y + 6); ctx.moveTo(X + 6, Y - 6); ctx.lineTo(X - 6, Y + 6);
      ctx.strokeStyle = '#000'; ctx.lineWidth = 2; ctx.stroke(); text(p[0], p[1], 'LKP', '#000');
      continue;
    }
    poly(ln.pts, ln.colour, ln.label === '100%' ? 1.8 : 1.1);
    let top = ln.pts[0]; for (const p of ln.pts) if (p[1] > top[1]) top = p;
    text(top[0], top[1], ln.label, ln.colour, -10, -4, '10px system-ui, sans-serif');
  }
}

// set a data- attribute, or a text, only when it changes (a write, even of the same value,
// is a DOM mutation)
function setData(el, key, value) { if (el.dataset[key] !== value) el.dataset[key] = value; }
function setText(el, value) { if (el.textContent !== value) el.textContent = value; }

function draw(T) {
  const [w, h, d] = size();
  ctx.setTransform(d, 0, 0, d, 0, 0);
  if (!S.view || !S.userView) fit(T);
  if (!S.view) { ctx.fillStyle = '#f4f4f0'; ctx.fillRect(0, 0, w, h); return; }
  ctx.drawImage(background(w, h, d, T), 0, 0, w, h);
  // how many curves are drawn, and whether the terrain is, are kept on the canvas element
  // for scripts and tests: data-curves, data-terrain
  const c = latest(S.curves, T);
  setData(canvas, 'curves', String(c ? c.lines.filter((ln) => !ln.lkp).length : 0));
  setData(canvas, 'terrain', S.terrainImg ? 'shown' : 'none');
  // ground truth
  const tg = latest(S.targets, T), nTrue = S.meta.n_true == null ? 1 : S.meta.n_true;
  if (tg) tg.pts.forEach((p, j) => {
    const truth = j < nTrue;
    dot(p[0], p[1], truth ? 5.5 : 4.5, truth ? TRUTH : OTHER, '#000');
    text(p[0], p[1], truth ? 'lost person (truth)' : 'walker (truth)', truth ? '#8b0000' : '#9c2b6b', 8, 12);
  });
  // detections and finds
  const nev = at(S.events, T) + 1;
  for (let i = 0; i < nev; i++) {
    const e = S.events[i];
    if (!e.position) continue;
    if (e.type === 'detection' || e.type === 'redetected') diamond(e.position[0], e.position[1], 6, DET);
    else if (e.type === 'found') star(e.position[0], e.position[1], 11);
  }
  // vehicles: trail, remaining plan, track, interceptor
  for (const v of S.meta.vehicles) {
    const poses = S.per.pose[v] || [];
    const i = at(poses, T);
    if (i < 0) continue;
    const p = poses[i];
    const m = latest(S.per.mode[v] || [], T), mode = m ? m.mode : 'search';
    const lost = lostAt(v, T);
    const colour = v.startsWith('uav') ? UAV : UGV;
    const path = latest(S.per.path[v] || [], T);
    if (path && !lost && mode !== 'idle' && mode !== 'intercept') {
      // the plan it follows (an interceptor steers by guidance instead)
      const rest = path.pts.filter((q) => q[2] >= T && q[2] <= T + PLAN_AHEAD_S);
      ctx.globalAlpha = 0.6; poly([[p.x, p.y]].concat(rest), colour, 1.2, [6, 5]); ctx.globalAlpha = 1;
    }
    const trail = [];
    for (let j = i; j >= 0 && poses[j].t >= T - TRAIL_S; j--) trail.push([poses[j].x, poses[j].y]);
    poly(trail, colour, 2.2);
    if (mode === 'intercept') {
      // the interceptor's path: where it has driven since it was dispatched, and its aim
      const since = interceptStart(v, T);
      const driven = [];
      for (let j = i; j >= 0 && poses[j].t >= since; j--) driven.push([poses[j].x, poses[j].y]);
      poly(driven, INTERCEPT, 3.2);
      const a = latest(S.per.aim[v] || [], T);
      if (a && T - a.t < 600) {
        poly([[p.x, p.y], [a.x, a.y]], INTERCEPT, 1, [2, 3]);
        const [X, Y] = toScreen(a.x, a.y);
        ctx.beginPath(); ctx.arc(X, Y, 7, 0, 2 * Math.PI); ctx.strokeStyle = INTERCEPT; ctx.lineWidth = 1.6; ctx.stroke();
      }
    }
    if (mode === 'track' || mode === 'virtual') {
      const sgt = latest(S.per.sighting[v] || [], T);
      if (sgt && T - sgt.t <= TRACK_KEEP_S) {
        const [X, Y] = toScreen(sgt.x, sgt.y);
        ctx.beginPath(); ctx.arc(X, Y, 8, 0, 2 * Math.PI); ctx.strokeStyle = TRACK; ctx.lineWidth = 2;
        ctx.setLineDash(mode === 'virtual' ? [3, 3] : []); ctx.stroke(); ctx.setLineDash([]);
        poly([[sgt.x, sgt.y], [sgt.x + 60 * sgt.vx, sgt.y + 60 * sgt.vy]], TRACK, 2);
        text(sgt.x, sgt.y, mode === 'virtual' ? 'virtual target' : 'track', '#a35a00', -52, 16);
      }
    }
    vehicleIcon(v, p, mode, lost);
  }
  // scale bar
  const metres = niceLength(120 / S.view.s);
  const px = metres * S.view.s;
  ctx.fillStyle = 'rgba(255,255,255,0.8)'; ctx.fillRect(w - px - 28, 44, px + 18, 22);
  ctx.fillStyle = '#000'; ctx.fillRect(w - px - 19, 58, px, 3);
  ctx.font = '11px system-ui, sans-serif'; ctx.fillText(metres >= 1000 ? `${metres / 1000} km` : `${metres} m`, w - px - 19, 55);
}
function niceLength(m) {
  const p = Math.pow(10, Math.floor(Math.log10(m)));
  for (const k of [5, 2, 1]) if (k * p <= m) return k * p;
  return p;
}

// ------------------------------------------------------------------ time and timeline
function currentT() {
  const r = tRange();
  if (!r) return null;
  if (S.follow || S.T == null) return r[1];
  return Math.min(Math.max(S.T, r[0]), r[1]);
}
function updateClock(T) {
  const r = tRange();
  setText($('sim-time'), T == null ? '' : `${Math.round(T)} s`);
  setText($('sim-elapsed'), T == null || !r ? '' : `(${Math.round(T - r[0])} s into the search)`);
  const tl = $('timeline');
  if (r) {
    tl.min = r[0]; tl.max = r[1];
    if (document.activeElement !== tl || S.follow) tl.value = T;
    setText($('timeline-label'), `${Math.round(r[0])} – ${Math.round(r[1])} s`);
  }
  const live = $('live'), pressed = S.follow ? 'true' : 'false', hidden = S.mode !== 'live';
  if (live.getAttribute('aria-pressed') !== pressed) live.setAttribute('aria-pressed', pressed);
  if (live.hidden !== hidden) live.hidden = hidden;
}
// A frame is drawn only when something changed (invalidate) or while playing: an idle page
// asks the browser for no frames at all (a loop of animation frames costs a headless
// Chromium a core's worth of compositing at 60 frames a second).
let framePending = false;
function invalidate() {
  S.dirty = true;
  if (!framePending) { framePending = true; requestAnimationFrame(frame); }
}
// New records redraw the map at most LIVE_FPS times a second (?fps=N in the address, 0.2 to
// 30; default 1, a redraw per step of a search paced at real time): any frame costs a
// browser without a GPU 7-30 ms of CPU however little has changed (headless Chromium,
// 1400 x 860), a redraw per push (5 a second) more than a tenth of a core beside the team.
// A pan, a zoom, the timeline or playing are drawn at once.
const LIVE_FPS = Math.min(Math.max(parseFloat(new URLSearchParams(location.search).get('fps')) || 1, 0.2), 30);
let lastFrameAt = -Infinity, recordsTimer = null;
function invalidateRecords() {
  S.dirty = true;
  if (framePending || recordsTimer !== null) return;
  const wait = lastFrameAt + 1000 / LIVE_FPS - performance.now();
  if (wait <= 0) { framePending = true; requestAnimationFrame(frame); return; }
  recordsTimer = setTimeout(() => { recordsTimer = null; if (S.dirty) invalidate(); }, wait);
}
function frame(now) {
  framePending = false;
  lastFrameAt = performance.now();
  if (S.playing) {
    const r = tRange();
    if (r && S.lastFrame != null) {
      S.T = (S.T ?? r[0]) + PLAY_RATE * (now - S.lastFrame) / 1000;
      if (S.T >= r[1]) { S.T = r[1]; S.playing = false; $('play').innerHTML = '&#9654;'; if (S.mode === 'live') S.follow = true; }
    }
    S.lastFrame = now; S.dirty = true;
  }
  const T = currentT();
  if (T !== S.shownT) { S.dirty = true; S.shownT = T; }
  if (S.dirty) {
    S.dirty = false;
    if (T != null) { draw(T); updateVehicleList(T); updateEvents(T); }
    else { size(); draw(0); }
    updateClock(T);
  }
  if (S.playing) S.dirty = true;
  if (S.dirty && !framePending) { framePending = true; requestAnimationFrame(frame); }
}

$('timeline').addEventListener('input', (ev) => {
  const r = tRange(); if (!r) return;
  S.T = parseFloat(ev.target.value);
  S.follow = S.mode === 'live' && S.T >= r[1];
  invalidate();
});
$('live').addEventListener('click', () => { S.follow = true; S.playing = false; invalidate(); });
$('play').addEventListener('click', () => {
  const r = tRange(); if (!r) return;
  if (S.playing) { S.playing = false; $('play').innerHTML = '&#9654;'; return; }
  if (S.follow || S.T == null || S.T >= r[1]) S.T = r[0];  // from the start
  S.follow = false; S.playing = true; S.lastFrame = null; $('play').innerHTML = '&#10074;&#10074;';
  invalidate();
});
$('fit').addEventListener('click', () => { S.userView = false; invalidate(); });

// ------------------------------------------------------------------ pan and zoom
let drag = null;
canvas.addEventListener('mousedown', (e) => { if (!S.view) return; drag = { x: e.clientX, y: e.clientY, cx: S.view.cx, cy: S.view.cy }; canvas.classList.add('dragging'); });
window.addEventListener('mouseup', () => { drag = null; canvas.classList.remove('dragging'); });
canvas.addEventListener('mousemove', (e) => {
  if (!S.view) return;
  const b = canvas.getBoundingClientRect();
  const [x, y] = toWorld(e.clientX - b.left, e.clientY - b.top);
  $('cursor-xy').textContent = `x ${Math.round(x)} m, y ${Math.round(y)} m`;
  if (drag) {
    S.view.cx = drag.cx - (e.clientX - drag.x) / S.view.s;
    S.view.cy = drag.cy + (e.clientY - drag.y) / S.view.s;
    S.userView = true; invalidate();
  }
});
canvas.addEventListener('wheel', (e) => {
  if (!S.view) return;
  e.preventDefault();
  const b = canvas.getBoundingClientRect(), X = e.clientX - b.left, Y = e.clientY - b.top;
  const [x, y] = toWorld(X, Y);
  S.view.s *= Math.exp(-e.deltaY * 0.0015);
  const [x2, y2] = toWorld(X, Y);
  S.view.cx += x - x2; S.view.cy += y - y2;
  S.userView = true; invalidate();
}, { passive: false });
canvas.addEventListener('dblclick', () => { S.userView = false; invalidate(); });
window.addEventListener('resize', () => { invalidate(); });

// ------------------------------------------------------------------ connection
function setStatus(kind, textContent) { const s = $('status'); s.dataset.status = kind; s.textContent = textContent; }
function resetData() {
  S.per = { pose: {}, path: {}, mode: {}, sighting: {}, aim: {} };
  S.curves = []; S.targets = []; S.events = []; S.clocks = []; S.shownEvents = -1;
  const ol = $('events'); while (ol.firstChild) ol.removeChild(ol.firstChild);
}
// ?t=SECONDS opens a recording at that time (and stops following a live run)
const START_T = parseFloat(new URLSearchParams(location.search).get('t'));
function connect() {
  resetData();
  const ws = new WebSocket(`${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws`);
  let ended = false;
  ws.onmessage = (ev) => {
    const m = JSON.parse(ev.data);
    if (m.type === 'hello') {
      S.meta = Object.assign(S.meta, m.meta); S.mode = m.meta.mode;
      $('title').textContent = m.meta.title || '';
      document.title = `WiSAR map: ${m.meta.title || ''}`;
      setVehicles(m.meta.vehicles || []);
      invalidate();
      if (S.mode === 'bag') { S.follow = false; setStatus('recording', 'recording'); }
      else setStatus('live', 'live');
    } else if (m.type === 'records') {
      for (const r of m.records) ingest(r);
      if (S.T == null && S.clocks.length && (S.mode === 'bag' || isFinite(START_T))) {
        S.T = isFinite(START_T) ? START_T : S.clocks[0].t;
        S.follow = false;
      }
      invalidateRecords();
    } else if (m.type === 'bye') {
      ended = true; setStatus('ended', `ended: ${m.reason}`);
    }
  };
  ws.onclose = () => { if (!ended) { setStatus('disconnected', 'disconnected'); setTimeout(connect, 2000); } };
}
connect();
invalidate();

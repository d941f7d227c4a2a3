// The ground-station dashboard: one ES module, no build step. It keeps a WebSocket to /ws for
// live telemetry (latest message per vessel and topic) and the fleet summary, draws the map in
// local metres about the station's origin, and sends commands through the JSON API.

// ---- WGS-84, as in shared::geodesy (paper eq. 33-39) ----
const A = 6378137.0, B = 6356752.3142, E2 = (A * A - B * B) / (A * A), EP2 = (A * A - B * B) / (B * B);
const rad = (d) => d * Math.PI / 180, deg = (r) => r * 180 / Math.PI;
function geodeticToEcef(latRad, lonRad, h) {
  const n = A * A / Math.sqrt(A * A * Math.cos(latRad) ** 2 + B * B * Math.sin(latRad) ** 2);
  return [(n + h) * Math.cos(latRad) * Math.cos(lonRad), (n + h) * Math.cos(latRad) * Math.sin(lonRad),
          (n * (1 - E2) + h) * Math.sin(latRad)];
}
function ecefToGeodetic([x, y, z]) {
  const p = Math.hypot(x, y), th = Math.atan2(z * A, p * B);
  const lat = Math.atan2(z + EP2 * B * Math.sin(th) ** 3, p - E2 * A * Math.cos(th) ** 3);
  const lon = x + p > 0 ? 2 * Math.atan(y / (x + p)) : Math.PI;
  return [lat, lon];
}
class LocalNed {
  constructor(latDeg, lonDeg) {
    this.lat = rad(latDeg); this.lon = rad(lonDeg);
    this.o = geodeticToEcef(this.lat, this.lon, 0);
    const sl = Math.sin(this.lat), cl = Math.cos(this.lat), so = Math.sin(this.lon), co = Math.cos(this.lon);
    this.r = [[-sl * co, -so, -cl * co], [-sl * so, co, -cl * so], [cl, 0, -sl]]; // R_n^e
  }
  toGeodetic(north, east) {
    const r = this.r, v = [north, east, 0];
    const e = [0, 1, 2].map((i) => this.o[i] + r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2]);
    const [lat, lon] = ecefToGeodetic(e);
    return [deg(lat), deg(lon)];
  }
  toNed(latDeg, lonDeg) {
    const e = geodeticToEcef(rad(latDeg), rad(lonDeg), 0), d = e.map((v, i) => v - this.o[i]), r = this.r;
    return [0, 1].map((j) => r[0][j] * d[0] + r[1][j] * d[1] + r[2][j] * d[2]);
  }
}

// ---- state ----
const COLOURS = ['#3fa7ff', '#f0b429', '#2fbf71', '#e879f9', '#fb7185', '#22d3ee', '#a3e635', '#fdba74'];
const TRAIL_POINTS = 600;
const LINK_BUDGET_KBIT_S = 200;
// A battery under this charge raises the header alarm (a WAM-V needs the rest to get home).
const BATTERY_ALARM = 0.2;
const STALE_S = 2.0;
const vessels = new Map();   // id -> { summary, state, health, mission, path, detections, frame, trail: [[n,e]], colour }
let origin = null;           // LocalNed
let view = { north: 0, east: 0, pxPerM: 4 };
let fitted = false;
let selected = null;
let wsOpen = false;
const layers = { grid: true, hulls: true, detections: true, acoustic: true, world: true, fence: true, paths: true, trails: true, uncertainty: true };
let planning = null;         // { vessel, points: [[n, e]] } while an operator plans a mission (map frame)

const $ = (sel) => document.querySelector(sel);
// The dashboard's state, for the browser console and the browser tests.
window.dashboard = { vessels, layers, plan: () => planning, view };
const canvas = $('#map');
const ctx = canvas.getContext('2d');
const tokenInput = $('#token');
tokenInput.value = sessionStorage.getItem('operator-token') || '';
tokenInput.addEventListener('change', () => sessionStorage.setItem('operator-token', tokenInput.value.trim()));

function vesselEntry(id) {
  if (!vessels.has(id)) {
    vessels.set(id, { summary: null, state: null, trail: [], colour: COLOURS[vessels.size % COLOURS.length] });
  }
  return vessels.get(id);
}

// ---- telemetry ----
function onTelemetry(frame) {
  const v = vesselEntry(frame.vessel);
  if (frame.topic === 'state') {
    const s = frame.msg.body;
    v.state = s;
    record(v, 'speed', frame.msg.stamp_ns, [s.speed_mps]);
    record(v, 'heading', frame.msg.stamp_ns, [(deg(s.yaw_rad) + 360) % 360]);
    v.stateReceivedMs = Date.now();
    if (origin) {
      const [n, e] = origin.toNed(s.position.lat_deg, s.position.lon_deg);
      v.north = n; v.east = e;
      const last = v.trail[v.trail.length - 1];
      if (!last || Math.hypot(last[0] - n, last[1] - e) > 0.2) {
        v.trail.push([n, e]);
        if (v.trail.length > TRAIL_POINTS) v.trail.shift();
      }
    }
  } else if (frame.topic === 'health') {
    v.health = frame.msg.body;
    const th = v.health.thrusters;
    if (th.length === 2) record(v, 'thrust', frame.msg.stamp_ns, [th[0].force_n, th[1].force_n]);
    const est = v.health.estimator;
    if (est) record(v, 'nis', frame.msg.stamp_ns, PLOTS.nis.series.map((name) => {
      const k = est.sensors.find((x) => x.sensor === name);
      return k ? k.nis_last : null;
    }));
    const d = v.health.datum;
    if (!v.frame || v.frame.latDeg !== d.lat_deg || v.frame.lonDeg !== d.lon_deg) {
      v.frame = new LocalNed(d.lat_deg, d.lon_deg);
      v.frame.latDeg = d.lat_deg; v.frame.lonDeg = d.lon_deg;
    }
  } else if (frame.topic === 'mission') {
    v.mission = frame.msg.body;
  } else if (frame.topic === 'task') {
    v.task = frame.msg.body;
  } else if (frame.topic === 'world') {
    v.world = frame.msg.body;
  } else if (frame.topic === 'path') {
    v.path = frame.msg.body;
  } else if (frame.topic === 'detections') {
    v.detections = frame.msg.body.objects;
    v.detectionsMs = Date.now();
  } else if (frame.topic === 'acoustic') {
    v.acoustic = frame.msg.body;
    v.acousticMs = Date.now();
  } else if (frame.topic === 'map') {
    onMap(frame.vessel, v, frame.msg.body);
  } else if (frame.topic.startsWith('camera/')) {
    showThumbnail(frame.vessel, frame.msg.body);
  }
}

// ---- live plots: the last minute of the vessel's own time (so a replay's plots follow it) ----
const PLOT_WINDOW_S = 60;
const PLOTS = {
  speed: { title: 'speed m/s', series: ['speed'], colours: ['#3fa7ff'] },
  heading: { title: 'heading °', series: ['heading'], colours: ['#f0b429'], min: 0, max: 360 },
  thrust: { title: 'thrust N (L, R)', series: ['left', 'right'], colours: ['#2fbf71', '#e5484d'] },
  nis: { title: 'NIS gps·lmk·mag', series: ['gps', 'landmark', 'magnetometer'], colours: ['#3fa7ff', '#f0b429', '#cc66ff'], min: 0 },
};
function record(v, plot, stampNs, values) {
  v.plots = v.plots || {};
  const p = v.plots[plot] = v.plots[plot] || [];
  const t = stampNs / 1e9;
  if (p.length && t < p[p.length - 1][0]) p.length = 0;   // time went back: a replay seeking
  p.push([t, values]);
  while (p.length && p[0][0] < t - PLOT_WINDOW_S) p.shift();
}
function drawPlot(canvasEl, spec, points) {
  const dpr = devicePixelRatio;
  const w = canvasEl.clientWidth * dpr, h = canvasEl.clientHeight * dpr;
  if (canvasEl.width !== w || canvasEl.height !== h) { canvasEl.width = w; canvasEl.height = h; }
  const c = canvasEl.getContext('2d');
  c.clearRect(0, 0, w, h);
  c.fillStyle = '#8aa0b4'; c.font = `${10 * dpr}px system-ui`; c.textAlign = 'left';
  c.fillText(spec.title, 4 * dpr, 11 * dpr);
  if (!points || points.length < 2) return;
  const t1 = points[points.length - 1][0], t0 = t1 - PLOT_WINDOW_S;
  let lo = spec.min ?? Infinity, hi = spec.max ?? -Infinity;
  if (spec.min === undefined || spec.max === undefined) {
    for (const [, vals] of points) for (const x of vals) if (x !== null) {
      if (spec.min === undefined) lo = Math.min(lo, x);
      if (spec.max === undefined) hi = Math.max(hi, x);
    }
  }
  if (!(hi > lo)) { hi = lo + 1; }
  const y = (x) => h - 2 * dpr - (x - lo) / (hi - lo) * (h - 16 * dpr);
  const x = (t) => (t - t0) / PLOT_WINDOW_S * w;
  spec.series.forEach((_, k) => {
    c.strokeStyle = spec.colours[k]; c.lineWidth = 1.5 * dpr; c.beginPath();
    let pen = false;
    for (const [t, vals] of points) {
      const val = vals[k];
      if (val === null || val === undefined) { pen = false; continue; }
      if (pen) c.lineTo(x(t), y(val)); else c.moveTo(x(t), y(val));
      pen = true;
    }
    c.stroke();
  });
  c.fillStyle = '#8aa0b4'; c.textAlign = 'right';
  c.fillText(`${hi.toFixed(hi >= 100 ? 0 : 1)}`, w - 3 * dpr, 11 * dpr);
  c.fillText(`${lo.toFixed(lo <= -100 || lo >= 100 ? 0 : 1)}`, w - 3 * dpr, h - 3 * dpr);
}
function drawPlots() {
  for (const [id, v] of vessels) {
    const el = document.querySelector(`.vessel[data-vessel="${id}"]`);
    if (!el) continue;
    for (const [name, spec] of Object.entries(PLOTS)) {
      const cv = el.querySelector(`canvas[data-plot="${name}"]`);
      if (cv) drawPlot(cv, spec, v.plots && v.plots[name]);
    }
  }
}
setInterval(drawPlots, 250);

// ---- occupancy grid and obstacle hulls (fleet/{id}/map) ----
// The vessel sends changed 32x32 tiles of i8 log-odds (1/16 per unit), zlib + base64; the
// station keeps the whole grid, fetched once when a vessel's first update arrives here.
const MAP_UNIT = 1 / 16;
async function inflate(b64) {
  const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
  const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream('deflate'));
  return new Int8Array(await new Response(stream).arrayBuffer());
}
function gridFor(v, u) {
  const g = v.grid;
  if (g && g.rows === u.rows && g.cols === u.cols && g.res === u.resolution_m
      && g.north === u.origin.north_m && g.east === u.origin.east_m) return g;
  const c = document.createElement('canvas');
  c.width = u.cols; c.height = u.rows;
  v.grid = { rows: u.rows, cols: u.cols, res: u.resolution_m, north: u.origin.north_m, east: u.origin.east_m,
             canvas: c, ctx: c.getContext('2d'), hulls: [], margin: 0, known: 0, occupied: 0, cells: new Int8Array(u.rows * u.cols) };
  return v.grid;
}
// Open water pale and faint, obstacles dark red, both by how sure the cell is; unknown clear.
function cellColour(q, out, k) {
  if (q === 0) { out[k + 3] = 0; return; }
  const p = 1 / (1 + Math.exp(-q * MAP_UNIT));
  if (q < 0) { out[k] = 120; out[k + 1] = 190; out[k + 2] = 230; out[k + 3] = Math.round(110 * (1 - p)); }
  else { out[k] = 230; out[k + 1] = 70; out[k + 2] = 50; out[k + 3] = Math.round(255 * p); }
}
async function applyMap(v, u) {
  const g = gridFor(v, u);
  for (const p of u.patches) {
    let cells;
    try { cells = await inflate(p.cells); } catch (e) { console.warn('map patch', e); continue; }
    if (cells.length !== p.rows * p.cols || p.row + p.rows > g.rows || p.col + p.cols > g.cols) continue;
    const img = g.ctx.createImageData(p.cols, p.rows);
    for (let r = 0; r < p.rows; r++) {
      for (let c = 0; c < p.cols; c++) {
        const q = cells[r * p.cols + c];
        const at = (p.row + r) * g.cols + p.col + c;
        const was = g.cells[at];
        g.known += (q !== 0) - (was !== 0); g.occupied += (q > 0) - (was > 0);
        g.cells[at] = q;
        // Image rows run south from the top: row r of the patch is image row rows-1-(row+r).
        cellColour(q, img.data, ((p.rows - 1 - r) * p.cols + c) * 4);
      }
    }
    g.ctx.putImageData(img, p.col, g.rows - p.row - p.rows);
  }
  if (u.hulls) g.hulls = u.hulls;
  g.margin = u.margin_m;
}
async function onMap(id, v, u) {
  if (!v.gridSynced) {
    v.gridSynced = true;
    try {
      const r = await fetch(`/api/vessels/${encodeURIComponent(id)}/map`);
      if (r.ok) await applyMap(v, await r.json());
    } catch (e) { v.gridSynced = false; }
  }
  await applyMap(v, u);
}
function drawOccupancy(v) {
  const g = v.grid;
  if (!g || !layers.grid) return;
  const sw = vesselToMap(v, g.north, g.east);
  if (!sw) return;
  const [x0, y0] = toScreen(sw[0] + g.rows * g.res, sw[1]);
  const px = view.pxPerM * devicePixelRatio * g.res;
  ctx.imageSmoothingEnabled = px < 1;
  ctx.drawImage(g.canvas, x0, y0, g.cols * px, g.rows * px);
}
// Each cluster's convex hull, and the safety margin round it as a wide translucent stroke
// (a stroke of width 2m with round joins is the hull grown by m).
function drawHulls(v) {
  const g = v.grid;
  if (!g || !layers.hulls || !g.hulls.length) return;
  const dpr = devicePixelRatio;
  const toMap = (p) => vesselToMap(v, p.north_m, p.east_m);
  ctx.save(); ctx.lineJoin = 'round';
  for (const h of g.hulls) {
    const pts = h.map(toMap).filter(Boolean);
    if (pts.length < 1) continue;
    ctx.strokeStyle = 'rgba(240,180,41,0.18)'; ctx.lineWidth = Math.max(2 * g.margin * view.pxPerM * dpr, 1);
    drawPolyline(pts.length > 1 ? pts : [pts[0], pts[0]], true);
    ctx.strokeStyle = '#f0b429'; ctx.lineWidth = 1.5 * dpr;
    drawPolyline(pts, true);
  }
  ctx.restore();
}

// ---- hydroacoustics (fleet/{id}/acoustic) ----
// The latest ping's bearing line from where the array was, with its ±1σ wedge, and the
// pinger's estimate with its 2σ ellipse (from the horizontal covariance [nn, ne, ee]).
const ACOUSTIC_STALE_MS = 10000;
function drawAcoustic(v) {
  const a = v.acoustic;
  if (!layers.acoustic || !a || Date.now() - v.acousticMs > ACOUSTIC_STALE_MS) return;
  const dpr = devicePixelRatio;
  const o = vesselToMap(v, a.origin.north_m, a.origin.east_m);
  if (!o) return;
  const reach = a.pinger ? Math.hypot(a.pinger.north_m - a.origin.north_m, a.pinger.east_m - a.origin.east_m) * 1.3 + 10 : 80;
  const [ox, oy] = toScreen(o[0], o[1]);
  const ray = (b) => toScreen(o[0] + reach * Math.cos(b), o[1] + reach * Math.sin(b));
  const spread = Math.min(a.bearing_std_rad, 0.5);
  ctx.save();
  ctx.fillStyle = 'rgba(102,217,232,0.12)';
  const [lx, ly] = ray(a.bearing_rad - spread), [rx, ry] = ray(a.bearing_rad + spread);
  ctx.beginPath(); ctx.moveTo(ox, oy); ctx.lineTo(lx, ly); ctx.lineTo(rx, ry); ctx.closePath(); ctx.fill();
  const [ex, ey] = ray(a.bearing_rad);
  ctx.strokeStyle = a.fused ? '#66d9e8' : '#868e96'; ctx.lineWidth = 1.5 * dpr; ctx.setLineDash([6 * dpr, 4 * dpr]);
  ctx.beginPath(); ctx.moveTo(ox, oy); ctx.lineTo(ex, ey); ctx.stroke(); ctx.setLineDash([]);
  if (a.pinger && a.covariance_m2) {
    const p = vesselToMap(v, a.pinger.north_m, a.pinger.east_m);
    if (p) {
      const [nn, ne, ee] = a.covariance_m2;
      // Eigen-decomposition of the 2x2 covariance: semi-axes 2 sqrt(lambda).
      const tr = nn + ee, det = nn * ee - ne * ne, disc = Math.sqrt(Math.max(tr * tr / 4 - det, 0));
      const l1 = tr / 2 + disc, l2 = Math.max(tr / 2 - disc, 0);
      const angle = Math.atan2(l1 - nn, ne || 1e-12); // major axis from north towards east
      const [px, py] = toScreen(p[0], p[1]);
      const s = view.pxPerM * dpr;
      ctx.strokeStyle = '#66d9e8'; ctx.lineWidth = 1.5 * dpr;
      ctx.beginPath();
      // Screen x is east, y is south: a bearing b from north is the screen angle b - 90°.
      ctx.ellipse(px, py, Math.max(2 * Math.sqrt(l1) * s, 3 * dpr), Math.max(2 * Math.sqrt(l2) * s, 3 * dpr), (ne === 0 && nn >= ee ? 0 : angle) - Math.PI / 2, 0, 2 * Math.PI);
      ctx.stroke();
      ctx.beginPath(); ctx.moveTo(px - 4 * dpr, py); ctx.lineTo(px + 4 * dpr, py); ctx.moveTo(px, py - 4 * dpr); ctx.lineTo(px, py + 4 * dpr); ctx.stroke();
    }
  }
  ctx.restore();
}
function acousticSummary(v) {
  const a = v.acoustic;
  if (!a || Date.now() - v.acousticMs > ACOUSTIC_STALE_MS) return '—';
  const bearing = ((a.bearing_rad * 180 / Math.PI) + 360) % 360;
  const head = `${bearing.toFixed(1)}° ±${(a.bearing_std_rad * 180 / Math.PI).toFixed(1)}° at ${a.snr_db.toFixed(0)} dB`;
  if (!a.pinger || !a.covariance_m2) return head;
  const sigma = Math.sqrt(a.covariance_m2[0] + a.covariance_m2[2]);
  return `${head} · pinger ±${sigma.toFixed(1)} m (${a.pings} pings)`;
}

// ---- detections and camera thumbnails ----
const DETECTION_STALE_MS = 2000;
const DETECTION_COLOURS = { red: '#ff4d4d', green: '#35d07f', blue: '#4d8dff', yellow: '#ffd43b', white: '#f5f5f5', black: '#111111', orange: '#ff922b' };
function detectionSummary(list) {
  if (!list || !list.length) return 'none';
  const counts = new Map();
  for (const d of list) {
    const what = d.class.replace('_', ' ');
    counts.set(what, (counts.get(what) || 0) + 1);
  }
  return [...counts].map(([k, n]) => `${n} ${k}${n > 1 ? 's' : ''}`).join(', ');
}
function showThumbnail(id, cam) {
  const el = document.querySelector(`#vessels [data-vessel="${id}"] .cameras`);
  if (!el) return;
  let img = el.querySelector(`img[data-camera="${cam.camera}"]`);
  if (!img) {
    const fig = document.createElement('figure');
    fig.innerHTML = `<img class="thumb" data-camera="${cam.camera}" alt="camera ${cam.camera}"><figcaption>camera ${cam.camera}</figcaption>`;
    const after = [...el.children].find((f) => Number(f.querySelector('img').dataset.camera) > cam.camera);
    el.insertBefore(fig, after || null);
    img = fig.querySelector('img');
  }
  img.width = cam.width_px; img.height = cam.height_px;
  img.src = `data:image/jpeg;base64,${cam.jpeg}`;
  img.dataset.receivedMs = Date.now();
}
// Detections placed by the vessel's estimate: a faint sight line from the vessel, and a marker
// by class (buoy circle, totem square, placard diamond, light buoy triangle) in its colour.
function drawDetections(v) {
  if (!layers.detections || !v.detections || Date.now() - v.detectionsMs > DETECTION_STALE_MS) return;
  const dpr = devicePixelRatio;
  const [vx, vy] = toScreen(v.north, v.east);
  for (const d of v.detections) {
    if (!d.position) continue;
    const p = vesselToMap(v, d.position.north_m, d.position.east_m);
    if (!p) continue;
    const [x, y] = toScreen(p[0], p[1]);
    ctx.strokeStyle = v.colour; ctx.globalAlpha = 0.25; ctx.lineWidth = 1 * dpr;
    ctx.beginPath(); ctx.moveTo(vx, vy); ctx.lineTo(x, y); ctx.stroke(); ctx.globalAlpha = 1;
    const r = 5 * dpr;
    ctx.fillStyle = DETECTION_COLOURS[d.colour] || '#cccccc'; ctx.strokeStyle = '#0f1720'; ctx.lineWidth = 1.5 * dpr;
    ctx.beginPath();
    if (d.class === 'totem') ctx.rect(x - r, y - r, 2 * r, 2 * r);
    else if (d.class === 'placard') { ctx.moveTo(x, y - r * 1.3); ctx.lineTo(x + r * 1.3, y); ctx.lineTo(x, y + r * 1.3); ctx.lineTo(x - r * 1.3, y); ctx.closePath(); }
    else if (d.class === 'light_buoy') { ctx.moveTo(x, y - r * 1.3); ctx.lineTo(x + r * 1.2, y + r); ctx.lineTo(x - r * 1.2, y + r); ctx.closePath(); }
    else ctx.arc(x, y, r, 0, 2 * Math.PI);
    ctx.fill(); ctx.stroke();
  }
}

// The simulator's truth of the course (fleet/{id}/world): hollow rings at the objects' true
// size, so what the vessels detect and map can be judged against it. Vessels of one world send
// the same objects; it is drawn once.
function drawWorld() {
  if (!layers.world) return;
  const v = [...vessels.values()].find((v) => v.world && v.frame);
  if (!v) return;
  const dpr = devicePixelRatio;
  ctx.lineWidth = 1.5 * dpr; ctx.globalAlpha = 0.8;
  for (const o of v.world.objects) {
    const p = vesselToMap(v, o.position.north_m, o.position.east_m);
    if (!p) continue;
    const [x, y] = toScreen(p[0], p[1]);
    const r = Math.max(o.radius_m * view.pxPerM * dpr, 2.5 * dpr);
    ctx.strokeStyle = DETECTION_COLOURS[o.colour] || '#cccccc';
    ctx.beginPath();
    if (o.class === 'placard') ctx.rect(x - r, y - r, 2 * r, 2 * r);
    else ctx.arc(x, y, r, 0, 2 * Math.PI);
    ctx.stroke();
  }
  if (v.world.pinger) {
    const p = vesselToMap(v, v.world.pinger.north_m, v.world.pinger.east_m);
    if (p) {
      const [x, y] = toScreen(p[0], p[1]);
      const r = 5 * dpr;
      ctx.strokeStyle = '#cc66ff';
      ctx.beginPath(); ctx.moveTo(x - r, y - r); ctx.lineTo(x + r, y + r); ctx.moveTo(x + r, y - r); ctx.lineTo(x - r, y + r); ctx.stroke();
    }
  }
  ctx.globalAlpha = 1;
}

// A point in the vessel's own NED frame (its datum) on the station's map.
function vesselToMap(v, north, east) {
  if (!origin || !v.frame) return null;
  if (v.frame.latDeg === origin.latDeg && v.frame.lonDeg === origin.lonDeg) return [north, east];
  const [lat, lon] = v.frame.toGeodetic(north, east);
  return origin.toNed(lat, lon);
}

function onFleet(frame) {
  $('#station').textContent = `station ${frame.station}`;
  showReplay(frame.replay);
  if (frame.origin && !origin) {
    origin = new LocalNed(frame.origin.lat_deg, frame.origin.lon_deg);
    origin.latDeg = frame.origin.lat_deg; origin.lonDeg = frame.origin.lon_deg;
  }
  const seen = new Set();
  for (const s of frame.vessels) {
    seen.add(s.id);
    const v = vesselEntry(s.id);
    v.summary = s;
    if (v.north === undefined && s.north_m !== null) { v.north = s.north_m; v.east = s.east_m; }
  }
  renderPanels();
  if (!fitted && [...vessels.values()].some((v) => v.north !== undefined)) { fitFleet(); fitted = true; }
}

// ---- panels ----
const fmt = (x, digits = 1, unit = '') => (x === null || x === undefined ? '—' : `${x.toFixed(digits)}${unit}`);
function safetyBadge(s) {
  if (!s.alive) return '<span class="badge bad">LOST</span>';
  if (s.killed) return `<span class="badge bad">KILLED${s.kill_reason ? ' · ' + s.kill_reason.replace('_', ' ') : ''}</span>`;
  if (s.armed) return '<span class="badge ok">ARMED</span>';
  return '<span class="badge dim">DISARMED</span>';
}
function renderPanels() {
  const alarms = renderVesselPanels();
  const a = $('#alarm');
  a.hidden = alarms.length === 0;
  a.textContent = alarms.length ? `⚠ ${alarms.join(' · ')}` : '';
}
function renderVesselPanels() {
  const pane = $('#vessels');
  const alarms = [];
  for (const [id, v] of vessels) {
    const s = v.summary;
    if (!s) continue;
    let el = pane.querySelector(`[data-vessel="${id}"]`);
    if (!el) {
      el = document.createElement('div');
      el.className = 'vessel';
      el.dataset.vessel = id;
      el.innerHTML = `
        <h2><span class="swatch" style="background:${v.colour}"></span><span class="name">${id}</span>
          <span class="safety"></span></h2>
        <dl>
          <dt>mode</dt><dd class="mode"></dd>
          <dt>heartbeat age</dt><dd class="hb"></dd>
          <dt>battery</dt><dd class="battery"></dd>
          <dt>speed</dt><dd class="speed"></dd>
          <dt>heading</dt><dd class="heading"></dd>
          <dt>thrust L / R</dt><dd class="thrust"></dd>
          <dt>link</dt><dd class="link"></dd>
          <dt>latency p50 / p99</dt><dd class="latency"></dd>
          <dt>loss</dt><dd class="loss"></dd>
          <dt>state</dt><dd class="source"></dd>
          <dt>estimate σ</dt><dd class="sigma"></dd>
          <dt>mission</dt><dd class="mission"></dd>
          <dt title="the simulator's referee, on the truth">score</dt><dd class="task-score"></dd>
          <dt>detections</dt><dd class="detections"></dd>
          <dt>map</dt><dd class="map-summary"></dd>
          <dt>pinger</dt><dd class="acoustic-summary"></dd>
        </dl>
        <div class="plots">${Object.keys(PLOTS).map((p) => `<canvas data-plot="${p}"></canvas>`).join('')}</div>
        <div class="cameras"></div>
        <div class="actions">
          <button class="arm" data-action="arm" data-vessel="${id}">Arm</button>
          <button class="estop" data-action="estop" data-vessel="${id}">E-STOP</button>
          <button data-action="follow" data-vessel="${id}">Follow</button>
        </div>
        <div class="actions mission-actions">
          <button data-action="plan" data-vessel="${id}" title="click the map to add waypoints">Plan</button>
          <button data-action="send-mission" data-vessel="${id}" disabled>Send</button>
          <button data-action="hold" data-vessel="${id}" title="station keep where it is">Hold</button>
          <button data-action="home" data-vessel="${id}">Home</button>
          <button data-action="pause" data-vessel="${id}" title="hold here, keeping the mission">Pause</button>
          <button data-action="resume" data-vessel="${id}">Resume</button>
          <button data-action="abort" data-vessel="${id}">Abort</button>
        </div>
        <div class="actions task-actions">
          <select data-role="task" title="a RobotX task the vessel runs on its own perception">
            <option value="gates">Gates ×2</option>
            <option value="scan_code">Scan the code</option>
            <option value="dock">Dock at</option>
            <option value="find_pinger">Find pinger</option>
            <option value="course">Full course, dock at</option>
          </select>
          <select data-role="dock-colour" title="the dock bay's symbol colour">
            <option>red</option><option>green</option><option>blue</option>
          </select>
          <select data-role="dock-symbol" title="the dock bay's symbol">
            <option>circle</option><option>triangle</option><option>cross</option>
          </select>
          <button data-action="start-task" data-vessel="${id}">Start task</button>
        </div>`;
      el.addEventListener('click', (ev) => {
        const action = ev.target.dataset && ev.target.dataset.action;
        if (action === 'arm') command(`/api/vessels/${id}/arm`, true, `arm ${id}`);
        else if (action === 'estop') command(`/api/vessels/${id}/estop`, false, `e-stop ${id}`);
        else if (action === 'follow') { selected = selected === id ? null : id; renderPanels(); }
        else if (action === 'plan') togglePlanning(id);
        else if (action === 'send-mission') sendPlan(id);
        else if (action === 'hold') sendMission(id, { type: 'station_keep' }, `hold ${id}`);
        else if (action === 'home') sendMission(id, { type: 'return_home' }, `return home ${id}`);
        else if (action === 'abort') sendMission(id, { type: 'abort' }, `abort ${id}`);
        else if (action === 'pause') sendMission(id, { type: 'pause' }, `pause ${id}`);
        else if (action === 'resume') sendMission(id, { type: 'resume' }, `resume ${id}`);
        else if (action === 'start-task') {
          const task = el.querySelector('[data-role="task"]').value;
          const colour = el.querySelector('[data-role="dock-colour"]').value;
          const symbol = el.querySelector('[data-role="dock-symbol"]').value;
          const spec = task === 'gates' ? { type: 'gates', gates: 2 }
            : (task === 'dock' || task === 'course') ? { type: task, colour, symbol }
            : { type: task };
          sendMission(id, spec, `${task.replace('_', ' ')} ${id}`);
        }
      });
      pane.appendChild(el);
    }
    const stale = !s.alive || s.state_age_s === null || s.state_age_s > STALE_S;
    el.classList.toggle('stale', stale);
    if (!s.alive) alarms.push(`${id} lost`);
    else if (stale) alarms.push(`${id} telemetry ${s.state_age_s === null ? 'missing' : `${s.state_age_s.toFixed(1)} s old`}`);
    else if (s.heartbeat_age_s !== null && s.heartbeat_age_s > 0.5) alarms.push(`${id} heartbeat ${s.heartbeat_age_s.toFixed(1)} s old`);
    const bat = s.battery;
    if (s.alive && bat && bat.charge_fraction < BATTERY_ALARM) alarms.push(`${id} battery ${(100 * bat.charge_fraction).toFixed(0)} %`);
    el.classList.toggle('selected', selected === id);
    el.dataset.armed = s.armed; el.dataset.killed = s.killed; el.dataset.alive = s.alive;
    el.querySelector('.safety').innerHTML = safetyBadge(s) + (s.estop_requested ? ' <span class="badge warn">E-STOP SENT</span>' : '');
    el.querySelector('.mode').textContent = s.mode || '—';
    const hbOld = s.heartbeat_age_s === null || s.heartbeat_age_s > 0.5;
    el.querySelector('.hb').innerHTML = `<span class="${hbOld ? 'alarm' : ''}">${fmt(s.heartbeat_age_s, 2, ' s')}</span>`;
    const battery = el.querySelector('.battery');
    battery.textContent = bat
      ? `${(100 * bat.charge_fraction).toFixed(0)} % · ${bat.voltage_v.toFixed(1)} V · ${(bat.power_w / 1000).toFixed(2)} kW`
      : '—';
    battery.classList.toggle('alarm', !!bat && bat.charge_fraction < BATTERY_ALARM);
    el.querySelector('.speed').textContent = fmt(s.speed_mps, 2, ' m/s');
    el.querySelector('.heading').textContent = s.yaw_rad === null ? '—' : `${((deg(s.yaw_rad) + 360) % 360).toFixed(0)}°`;
    el.querySelector('.thrust').textContent = s.thrusters.length === 2
      ? s.thrusters.map((t) => `${t.force_n.toFixed(0)} N ${deg(t.angle_rad).toFixed(0)}°`).join(' / ') : '—';
    // Downlink against the per-vessel budget of ARCHITECTURE.md (200 kbit/s, so 50 vessels
    // fit in half of a real 802.11g link).
    const kbit = s.link.bytes_per_s * 8 / 1000;
    const link = el.querySelector('.link');
    // When the station sees the downlink congested it tells the vessel to stretch its map
    // and thumbnail periods by 2^level; the panel says so, and whether the vessel follows.
    const backoff = s.bulk_backoff > 0
      ? ` · bulk ÷${2 ** s.bulk_backoff}${s.bulk_backoff_applied === s.bulk_backoff ? '' : ' (asked)'}`
      : '';
    link.textContent = `${s.link.rate_hz.toFixed(1)} msg/s · ${kbit.toFixed(1)} / ${LINK_BUDGET_KBIT_S} kbit/s${backoff}`;
    link.classList.toggle('over-budget', kbit > LINK_BUDGET_KBIT_S || s.bulk_backoff > 0);
    el.querySelector('.latency').textContent = `${fmt(s.link.latency_p50_ms, 1)} / ${fmt(s.link.latency_p99_ms, 1)} ms`;
    el.querySelector('.loss').textContent = `${(100 * s.link.loss).toFixed(1)} %`;
    el.querySelector('.source').innerHTML = stale
      ? `<span class="alarm">STALE ${fmt(s.state_age_s, 1, ' s')}</span>`
      : (s.state_source || '—').replace('_', ' ');
    el.querySelector('.mission').innerHTML = missionText(s, v.mission);
    el.querySelector('.task-score').innerHTML = taskScoreText(v.task);
    const fresh = v.detections && Date.now() - v.detectionsMs < DETECTION_STALE_MS;
    el.querySelector('.detections').textContent = fresh ? detectionSummary(v.detections) : '—';
    const g = v.grid;
    el.querySelector('.map-summary').textContent = g
      ? `${Math.round(g.known * g.res * g.res)} m² seen · ${g.occupied} obstacle cells · ${g.hulls.length} hull${g.hulls.length === 1 ? '' : 's'}`
      : '—';
    el.querySelector('.acoustic-summary').textContent = acousticSummary(v);
    el.querySelector('.sigma').textContent = s.position_std_m === null || s.position_std_m === undefined
      ? '—' : `${s.position_std_m.toFixed(2)} m · steering by ${(s.steering_by || '—').replace('_', ' ')}`;
    const planningThis = planning && planning.vessel === id;
    el.classList.toggle('planning', !!planningThis);
    el.querySelector('[data-action="plan"]').textContent = planningThis ? `Planning (${planning.points.length})` : 'Plan';
    el.querySelector('[data-action="send-mission"]').disabled = !(planningThis && planning.points.length);
  }
  return alarms;
}
function missionText(s, m) {
  if (!s.mission) return '—';
  let t = s.mission.replace('_', ' ');
  if (s.mission === 'waypoints' && s.active_waypoint !== null) t += ` · ${s.active_waypoint + 1}/${s.mission_waypoints}`;
  if (m && m.paused) t += ' · <span class="alarm">PAUSED</span>';
  else if (s.mission_arrived) t += ' · arrived';
  if (m && m.tracking_error_m !== null && s.mission !== 'idle') t += ` · error ${m.tracking_error_m.toFixed(1)} m`;
  const clean = (x) => String(x).replace(/[<>&]/g, '');
  if (m && m.task) t += `<br><span class="task">${clean(m.task)}</span>`;
  if (m && m.task_reports && m.task_reports.length) t += `<br><span class="task-reports">reported ${m.task_reports.map(clean).join(' · ')}</span>`;
  if (s.mission_aborted) t += `<br><span class="alarm">${clean(s.mission_aborted)}</span>`;
  return t;
}

// The simulator's referee (fleet/{id}/task): what the vessel did since its last mission
// command, judged on the truth. Real vessels send none.
const LETTER = { red: 'R', green: 'G', blue: 'B', yellow: 'Y', orange: 'O', white: 'W', black: 'K' };
function taskScoreText(t) {
  if (!t || !t.mission) return '—';
  const ok = (b) => b ? '<span class="ok">✓</span>' : '<span class="alarm">✗</span>';
  const parts = [`${t.mission.replace('_', ' ')} ${t.elapsed_s.toFixed(0)} s`];
  parts.push(t.collisions ? `<span class="alarm">${t.collisions} contact${t.collisions === 1 ? '' : 's'}</span>` : '0 contacts');
  if (t.gates_total) parts.push(`gates ${t.gates_passed.length}/${t.gates_total}`);
  const docked = t.bays.filter((b) => b.docked_s > 0).sort((a, b) => b.docked_s - a.docked_s)[0];
  if (docked) {
    const name = docked.colour ? `${LETTER[docked.colour] || docked.colour} ${docked.symbol}` : `bay ${docked.bay + 1}`;
    parts.push(`docked ${name} ${docked.docked_s.toFixed(1)} s${t.bays.some((b) => b.wanted) ? ' ' + ok(docked.wanted) : ''}`);
  }
  if (t.dock_report_correct !== null) parts.push(`$RXDOK ${ok(t.dock_report_correct)}`);
  if (t.code_reported !== null) parts.push(`code ${t.code_reported} ${ok(t.code_reported === t.code_truth)}`);
  if (t.pinger_distance_m !== null) {
    let p = `pinger ${t.pinger_distance_m.toFixed(1)} m off`;
    if (t.pinger_error_m !== null) p += `, estimate ${t.pinger_error_m.toFixed(1)} m out`;
    parts.push(p);
  }
  return parts.join(' · ');
}

// ---- mission planning ----
function togglePlanning(id) {
  planning = planning && planning.vessel === id ? null : { vessel: id, points: [] };
  renderPanels();
  if (planning) toast(`planning ${id}: click the map to add waypoints, Backspace removes the last, Esc cancels`);
}
function sendPlan(id) {
  if (!planning || planning.vessel !== id || !planning.points.length || !origin) return;
  // Geodetic waypoints: the vessel resolves them in its own frame, whatever its datum.
  const waypoints = planning.points.map(([n, e]) => {
    const [lat, lon] = origin.toGeodetic(n, e);
    return { lat_deg: lat, lon_deg: lon };
  });
  sendMission(id, { type: 'waypoints', waypoints }, `mission ${id}`).then((ok) => {
    if (ok) { planning = null; renderPanels(); }
  });
}
function sendMission(id, body, what) {
  return command(`/api/vessels/${id}/mission`, true, what, body);
}

// ---- commands ----
function toast(text, error = false) {
  const t = $('#toast');
  t.textContent = text; t.className = 'show' + (error ? ' error' : '');
  clearTimeout(toast.timer);
  toast.timer = setTimeout(() => { t.className = ''; }, 4000);
}
async function command(path, needsToken, what, body) {
  const headers = { 'content-type': 'application/json' };
  const token = tokenInput.value.trim();
  if (needsToken) {
    if (!token) { toast(`${what}: enter the operator token first`, true); return; }
    headers.authorization = `Bearer ${token}`;
  }
  try {
    const r = await fetch(path, { method: 'POST', headers, body: body ? JSON.stringify(body) : undefined });
    const j = await r.json().catch(() => ({}));
    if (r.ok) toast(`${what}: ${j.status || (j.file && (j.messages !== undefined ? `${j.file}, ${j.messages} messages` : j.file)) || 'ok'}`);
    else toast(`${what}: ${j.reason || j.error || r.status}`, true);
    return r.ok;
  } catch (e) {
    toast(`${what}: ${e}`, true);
    return false;
  }
}
function estopAll() { command('/api/estop', false, 'e-stop all'); }

// ---- replay ----
// A replaying station sends its replay clock in every fleet frame; when it seeks backwards
// it starts its registry over and says so with a reset frame, and the page drops what it
// built (trails, grids, detections) so the view is the recording's at the new time.
let replay = null;
let seeking = false;
function onReset() {
  vessels.clear();
  planning = null;
  renderPanels();
}
function clockText(ns) { return new Date(ns / 1e6).toISOString().slice(11, 19) + ' UTC'; }
function showReplay(r) {
  replay = r || null;
  const bar = $('#replay-bar');
  bar.hidden = !replay;
  $('#recorder').hidden = !!replay;
  if (!replay) return;
  if (wsOpen) $('#link-status').textContent = 'replay';
  $('#replay-file').textContent = replay.file;
  $('#replay-play').textContent = replay.playing ? '❚❚ pause' : '▶ play';
  const span = Math.max(1, replay.end_ns - replay.start_ns);
  if (!seeking) $('#replay-seek').value = Math.round(1000 * (replay.t_ns - replay.start_ns) / span);
  const elapsed = (replay.t_ns - replay.start_ns) / 1e9;
  $('#replay-time').textContent = `${clockText(replay.t_ns)} · ${elapsed.toFixed(1)} / ${(span / 1e9).toFixed(1)} s`;
  const speed = $('#replay-speed');
  if (document.activeElement !== speed) speed.value = String(replay.speed);
}
async function steerReplay(body) {
  try {
    const r = await fetch('/api/replay', { method: 'POST', headers: { 'content-type': 'application/json' }, body: JSON.stringify(body) });
    const j = await r.json().catch(() => ({}));
    if (r.ok) showReplay(j); else toast(`replay: ${j.error || r.status}`, true);
  } catch (e) { toast(`replay: ${e}`, true); }
}
function toggleReplay() { if (replay) steerReplay({ play: !replay.playing }); }
$('#replay-play').addEventListener('click', toggleReplay);
$('#replay-seek').addEventListener('input', () => { seeking = true; });
$('#replay-seek').addEventListener('change', async (ev) => {
  if (!replay) return;
  const t = replay.start_ns + Math.round((replay.end_ns - replay.start_ns) * Number(ev.target.value) / 1000);
  await steerReplay({ seek_ns: t });
  seeking = false;
});
$('#replay-speed').addEventListener('change', (ev) => steerReplay({ speed: Number(ev.target.value) }));

// ---- recording ----
let recording = false;
async function refreshRecorder() {
  if (replay) return;
  try {
    const r = await (await fetch('/api/recording')).json();
    recording = !!r.recording;
    const b = $('#record');
    b.textContent = recording ? '■ stop recording' : '● record';
    b.className = recording ? 'on' : '';
    $('#rec-status').textContent = recording ? `${r.file} · ${r.messages} msgs` : '';
  } catch (e) { /* the station is unreachable; the link badge says so */ }
}
function megabytes(n) { return `${(n / 1e6).toFixed(1)} MB`; }
async function listRecordings() {
  const ul = $('#recording-list');
  try {
    const { recordings } = await (await fetch('/api/recordings')).json();
    ul.replaceChildren(...(recordings.length ? recordings.reverse().map((r) => {
      const li = document.createElement('li');
      const a = document.createElement('a');
      a.href = `/api/recordings/${encodeURIComponent(r.file)}`; a.textContent = r.file; a.download = r.file;
      const info = document.createElement('span');
      info.textContent = r.complete
        ? `${megabytes(r.bytes)} · ${r.duration_s.toFixed(0)} s · ${r.messages} msgs`
        : `${megabytes(r.bytes)} · ${recording ? 'recording' : 'incomplete (ground-station recover)'}`;
      li.append(a, info);
      return li;
    }) : [Object.assign(document.createElement('li'), { textContent: 'none yet' })]));
  } catch (e) { ul.replaceChildren(Object.assign(document.createElement('li'), { textContent: `${e}` })); }
}
$('#record').addEventListener('click', async () => {
  await command(recording ? '/api/recording/stop' : '/api/recording/start', true, recording ? 'stop recording' : 'record');
  await refreshRecorder();
  if ($('#recordings').open) listRecordings();
});
$('#recordings').addEventListener('toggle', () => { if ($('#recordings').open) listRecordings(); });
setInterval(refreshRecorder, 2000);
refreshRecorder();
$('#estop-all').addEventListener('click', estopAll);
document.addEventListener('keydown', (ev) => {
  if (ev.target === tokenInput) return;
  if (ev.code === 'Space') { ev.preventDefault(); estopAll(); }
  if (replay && (ev.key === 'p' || ev.key === 'P')) toggleReplay();
  if (ev.key === 'f' || ev.key === 'F') { selected = null; fitFleet(); }
  if (planning && ev.key === 'Backspace') { ev.preventDefault(); planning.points.pop(); renderPanels(); }
  if (planning && ev.key === 'Escape') { planning = null; renderPanels(); }
});

// ---- map ----
for (const box of document.querySelectorAll('#layers input[data-layer]')) {
  box.addEventListener('change', () => { layers[box.dataset.layer] = box.checked; });
}
function resize() {
  const r = canvas.getBoundingClientRect();
  canvas.width = Math.round(r.width * devicePixelRatio);
  canvas.height = Math.round(r.height * devicePixelRatio);
}
window.addEventListener('resize', resize);
resize();
// Screen x grows east, y grows south.
const toScreen = (n, e) => [canvas.width / 2 + (e - view.east) * view.pxPerM * devicePixelRatio,
                            canvas.height / 2 - (n - view.north) * view.pxPerM * devicePixelRatio];
const toLocal = (x, y) => [view.north - (y * devicePixelRatio - canvas.height / 2) / (view.pxPerM * devicePixelRatio),
                           view.east + (x * devicePixelRatio - canvas.width / 2) / (view.pxPerM * devicePixelRatio)];
function fitFleet() {
  const pts = [...vessels.values()].filter((v) => v.north !== undefined);
  if (!pts.length) return;
  const ns = pts.map((v) => v.north), es = pts.map((v) => v.east);
  view.north = (Math.min(...ns) + Math.max(...ns)) / 2;
  view.east = (Math.min(...es) + Math.max(...es)) / 2;
  const span = Math.max(Math.max(...ns) - Math.min(...ns), Math.max(...es) - Math.min(...es), 30);
  const r = canvas.getBoundingClientRect();
  view.pxPerM = Math.min(r.width, r.height) / (span * 1.6);
}
let drag = null;
// While planning, a planned waypoint under the pointer (within 10 px) is dragged, and deleted
// by a right click; anywhere else a drag pans and a click adds a waypoint.
function plannedPointAt(clientX, clientY) {
  if (!planning) return -1;
  const r = canvas.getBoundingClientRect();
  const dpr = devicePixelRatio;
  const px = (clientX - r.left) * dpr, py = (clientY - r.top) * dpr;
  let best = -1, bestD = 10 * dpr;
  planning.points.forEach(([n, e], i) => {
    const [x, y] = toScreen(n, e);
    const d = Math.hypot(x - px, y - py);
    if (d < bestD) { best = i; bestD = d; }
  });
  return best;
}
canvas.addEventListener('mousedown', (ev) => {
  if (ev.button !== 0) return;
  drag = { x: ev.clientX, y: ev.clientY, n: view.north, e: view.east, moved: false, point: plannedPointAt(ev.clientX, ev.clientY) };
  canvas.style.cursor = 'grabbing';
});
canvas.addEventListener('contextmenu', (ev) => {
  const k = plannedPointAt(ev.clientX, ev.clientY);
  if (k < 0) return;
  ev.preventDefault();
  planning.points.splice(k, 1);
  renderPanels();
});
window.addEventListener('mouseup', (ev) => {
  // A click (no drag) on the map while planning adds a waypoint there.
  if (drag && !drag.moved && drag.point < 0 && planning && ev.target === canvas && ev.button === 0) {
    const r = canvas.getBoundingClientRect();
    planning.points.push(toLocal(ev.clientX - r.left, ev.clientY - r.top));
    renderPanels();
  }
  drag = null; canvas.style.cursor = 'grab';
});
canvas.addEventListener('mousemove', (ev) => {
  const r = canvas.getBoundingClientRect();
  if (drag && Math.hypot(ev.clientX - drag.x, ev.clientY - drag.y) > 4) drag.moved = true;
  if (drag && drag.moved && drag.point >= 0 && planning && planning.points[drag.point]) {
    planning.points[drag.point] = toLocal(ev.clientX - r.left, ev.clientY - r.top);
  } else if (drag && drag.moved) {
    selected = null;
    view.north = drag.n + (ev.clientY - drag.y) / view.pxPerM;
    view.east = drag.e - (ev.clientX - drag.x) / view.pxPerM;
  }
  const [n, e] = toLocal(ev.clientX - r.left, ev.clientY - r.top);
  let text = `N ${n.toFixed(1)} m  E ${e.toFixed(1)} m`;
  if (origin) {
    const [lat, lon] = origin.toGeodetic(n, e);
    text += `  ·  ${lat.toFixed(6)}°, ${lon.toFixed(6)}°`;
  }
  $('#map-readout').textContent = text;
});
canvas.addEventListener('wheel', (ev) => {
  ev.preventDefault();
  const r = canvas.getBoundingClientRect();
  const [n0, e0] = toLocal(ev.clientX - r.left, ev.clientY - r.top);
  view.pxPerM = Math.min(200, Math.max(0.05, view.pxPerM * Math.exp(-ev.deltaY * 0.0015)));
  const [n1, e1] = toLocal(ev.clientX - r.left, ev.clientY - r.top);
  view.north += n0 - n1; view.east += e0 - e1;
}, { passive: false });

function drawGrid() {
  const dpr = devicePixelRatio;
  const mPerPx = 1 / (view.pxPerM * dpr);
  const target = 100 * mPerPx;
  const step = [1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000].find((s) => s >= target) || 10000;
  const [nTop, eLeft] = toLocal(0, 0);
  const [nBot, eRight] = toLocal(canvas.width / dpr, canvas.height / dpr);
  ctx.strokeStyle = 'rgba(120,160,190,0.12)'; ctx.lineWidth = 1;
  ctx.beginPath();
  for (let e = Math.ceil(eLeft / step) * step; e <= eRight; e += step) { const [x] = toScreen(0, e); ctx.moveTo(x, 0); ctx.lineTo(x, canvas.height); }
  for (let n = Math.ceil(nBot / step) * step; n <= nTop; n += step) { const [, y] = toScreen(n, 0); ctx.moveTo(0, y); ctx.lineTo(canvas.width, y); }
  ctx.stroke();
  // Scale bar.
  const barPx = step * view.pxPerM * dpr;
  const x0 = canvas.width - barPx - 20 * dpr, y0 = canvas.height - 40 * dpr;
  ctx.strokeStyle = '#dce6ef'; ctx.lineWidth = 2 * dpr;
  ctx.beginPath(); ctx.moveTo(x0, y0); ctx.lineTo(x0 + barPx, y0); ctx.moveTo(x0, y0 - 5 * dpr); ctx.lineTo(x0, y0 + 5 * dpr);
  ctx.moveTo(x0 + barPx, y0 - 5 * dpr); ctx.lineTo(x0 + barPx, y0 + 5 * dpr); ctx.stroke();
  ctx.fillStyle = '#dce6ef'; ctx.font = `${12 * dpr}px system-ui`; ctx.textAlign = 'center';
  ctx.fillText(step >= 1000 ? `${step / 1000} km` : `${step} m`, x0 + barPx / 2, y0 - 8 * dpr);
  // North arrow.
  ctx.textAlign = 'left'; ctx.fillText('N ↑', 12 * dpr, 20 * dpr);
}

// The estimate's 95 % position ellipse and, in simulation, the true position beside it.
function drawUncertainty(v) {
  const dpr = devicePixelRatio;
  const s = v.state;
  if (!layers.uncertainty || !s || !s.horizontal_covariance_m2) return;
  const [a, b, c] = s.horizontal_covariance_m2;
  const mid = (a + c) / 2, rad2 = Math.sqrt(((a - c) / 2) ** 2 + b * b);
  const k = Math.sqrt(5.991); // χ²(2) at 95 %
  const major = k * Math.sqrt(Math.max(mid + rad2, 0)), minor = k * Math.sqrt(Math.max(mid - rad2, 0));
  const angle = 0.5 * Math.atan2(2 * b, a - c); // from north towards east
  const [x, y] = toScreen(v.north, v.east);
  const px = view.pxPerM * dpr;
  ctx.save();
  ctx.translate(x, y); ctx.rotate(angle);
  ctx.strokeStyle = v.colour; ctx.globalAlpha = 0.9; ctx.lineWidth = 1.5 * dpr;
  ctx.beginPath(); ctx.ellipse(0, 0, Math.max(minor * px, 1), Math.max(major * px, 1), 0, 0, 2 * Math.PI); ctx.stroke();
  ctx.restore();
  if (s.truth) {
    const p = vesselToMap(v, s.truth.north_m, s.truth.east_m);
    if (p) {
      const [tx, ty] = toScreen(p[0], p[1]);
      ctx.strokeStyle = '#ffffff'; ctx.lineWidth = 1.5 * dpr;
      ctx.beginPath(); ctx.moveTo(tx - 5 * dpr, ty); ctx.lineTo(tx + 5 * dpr, ty); ctx.moveTo(tx, ty - 5 * dpr); ctx.lineTo(tx, ty + 5 * dpr); ctx.stroke();
    }
  }
}

function drawVessel(id, v) {
  const dpr = devicePixelRatio;
  if (layers.trails && v.trail.length > 1) {
    ctx.strokeStyle = v.colour; ctx.globalAlpha = 0.5; ctx.lineWidth = 1.5 * dpr;
    ctx.beginPath();
    v.trail.forEach(([n, e], i) => { const [x, y] = toScreen(n, e); i ? ctx.lineTo(x, y) : ctx.moveTo(x, y); });
    ctx.stroke(); ctx.globalAlpha = 1;
  }
  const [x, y] = toScreen(v.north, v.east);
  const yaw = v.state ? v.state.yaw_rad : (v.summary && v.summary.yaw_rad) || 0;
  // Hull outline to scale (4.9 m x 2.4 m) but never smaller than a readable icon.
  const scale = Math.max(view.pxPerM * dpr, 14 * dpr / 4.9);
  ctx.save();
  ctx.translate(x, y); ctx.rotate(yaw);
  ctx.fillStyle = v.colour;
  const s = v.summary;
  ctx.strokeStyle = s && s.killed ? '#e5484d' : (s && s.armed ? '#2fbf71' : '#dce6ef');
  ctx.lineWidth = 2 * dpr;
  ctx.beginPath();
  ctx.moveTo(0, -2.45 * scale); ctx.lineTo(1.2 * scale, 2.45 * scale); ctx.lineTo(0, 1.6 * scale); ctx.lineTo(-1.2 * scale, 2.45 * scale);
  ctx.closePath(); ctx.fill(); ctx.stroke();
  ctx.restore();
  ctx.fillStyle = '#dce6ef'; ctx.font = `${12 * dpr}px system-ui`; ctx.textAlign = 'left';
  ctx.fillText(id + (s && s.killed ? ' ✖' : ''), x + 14 * dpr, y - 10 * dpr);
}

function drawPolyline(points, close) {
  ctx.beginPath();
  points.forEach(([n, e], i) => { const [x, y] = toScreen(n, e); i ? ctx.lineTo(x, y) : ctx.moveTo(x, y); });
  if (close) ctx.closePath();
  ctx.stroke();
}

// Geofence, planned path and mission waypoints of one vessel, in its own frame.
function drawMission(v) {
  const dpr = devicePixelRatio;
  const m = v.mission;
  const toMap = (p) => vesselToMap(v, p.north_m, p.east_m);
  if (layers.fence && m && m.geofence && m.geofence.length > 2) {
    const fence = m.geofence.map(toMap).filter(Boolean);
    ctx.strokeStyle = 'rgba(240,180,41,0.7)'; ctx.lineWidth = 1.5 * dpr; ctx.setLineDash([8 * dpr, 6 * dpr]);
    drawPolyline(fence, true); ctx.setLineDash([]);
  }
  if (!layers.paths) return;
  if (v.path && v.path.waypoints.length > 1 && m && m.kind !== 'idle') {
    ctx.strokeStyle = v.colour; ctx.lineWidth = 2 * dpr; ctx.setLineDash([4 * dpr, 4 * dpr]);
    drawPolyline(v.path.waypoints.map(toMap).filter(Boolean), false); ctx.setLineDash([]);
  }
  if (m && m.kind !== 'idle') {
    m.waypoints.forEach((w, i) => {
      const p = toMap(w); if (!p) return;
      const [x, y] = toScreen(p[0], p[1]);
      const active = m.active_waypoint === i && !m.arrived;
      ctx.strokeStyle = v.colour; ctx.fillStyle = active ? v.colour : 'rgba(15,23,32,0.8)'; ctx.lineWidth = 2 * dpr;
      ctx.beginPath(); ctx.arc(x, y, 7 * dpr, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
      ctx.fillStyle = active ? '#0f1720' : '#dce6ef'; ctx.font = `${10 * dpr}px system-ui`; ctx.textAlign = 'center';
      ctx.fillText(m.kind === 'waypoints' ? String(i + 1) : (m.kind === 'return_home' ? 'H' : 'S'), x, y + 3.5 * dpr);
    });
  }
}

function drawPlan() {
  if (!planning) return;
  const dpr = devicePixelRatio;
  const v = vessels.get(planning.vessel);
  const pts = (v && v.north !== undefined ? [[v.north, v.east]] : []).concat(planning.points);
  ctx.strokeStyle = '#ffffff'; ctx.lineWidth = 1.5 * dpr; ctx.setLineDash([2 * dpr, 4 * dpr]);
  drawPolyline(pts, false); ctx.setLineDash([]);
  planning.points.forEach(([n, e], i) => {
    const [x, y] = toScreen(n, e);
    ctx.fillStyle = '#ffffff'; ctx.beginPath(); ctx.arc(x, y, 6 * dpr, 0, 2 * Math.PI); ctx.fill();
    ctx.fillStyle = '#0f1720'; ctx.font = `${10 * dpr}px system-ui`; ctx.textAlign = 'center';
    ctx.fillText(String(i + 1), x, y + 3.5 * dpr);
  });
}

function frame() {
  if (selected && vessels.get(selected) && vessels.get(selected).north !== undefined) {
    view.north = vessels.get(selected).north; view.east = vessels.get(selected).east;
  }
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  for (const v of vessels.values()) drawOccupancy(v);
  drawGrid();
  for (const v of vessels.values()) drawHulls(v);
  drawWorld();
  for (const v of vessels.values()) drawMission(v);
  for (const v of vessels.values()) if (v.north !== undefined) drawDetections(v);
  for (const v of vessels.values()) drawAcoustic(v);
  drawPlan();
  for (const [id, v] of vessels) if (v.north !== undefined) drawVessel(id, v);
  for (const v of vessels.values()) if (v.north !== undefined) drawUncertainty(v);
  requestAnimationFrame(frame);
}
requestAnimationFrame(frame);

// ---- WebSocket ----
function connect() {
  const ws = new WebSocket(`${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws`);
  const status = $('#link-status');
  ws.onopen = () => {
    wsOpen = true; status.textContent = 'live'; status.className = 'badge ok';
    // Map updates may have been missed while away: fetch each grid whole again.
    for (const v of vessels.values()) v.gridSynced = false;
  };
  ws.onclose = () => {
    wsOpen = false; status.textContent = 'station unreachable'; status.className = 'badge bad';
    setTimeout(connect, 1000);
  };
  ws.onmessage = (ev) => {
    const f = JSON.parse(ev.data);
    if (f.type === 'telemetry') onTelemetry(f);
    else if (f.type === 'fleet') onFleet(f);
    else if (f.type === 'reset') onReset();
  };
}
connect();

// Dashboard entry point: websocket -> per-robot rolling buffers -> plots and map (batched per frame).
import { api, ApiError, authMessage, fieldErrors, getToken, routes, setToken } from "./api.js";
import { fmtDetail, fmtNum } from "./format.js";
import { GainsEditor } from "./gains.js";
import { MapView, mapFrame, ROBOT_COLOURS } from "./mapview.js";
import { LiveCharts } from "./charts.js";
import { PLOT_FIELDS, TimePlots } from "./plots.js";
import { RingBuffer } from "./ring.js";
import { Connection } from "./ws.js";

const $ = (id) => document.getElementById(id);
// x_m/y_m/theta_rad: the robot's own (estimated) pose; x_true_m...: a simulated robot's true pose
const MAP_FIELDS = ["x_m", "y_m", "theta_rad", "x_r_m", "y_r_m", "x_true_m", "y_true_m"];
const RING_FIELDS = [...new Set([...PLOT_FIELDS, ...MAP_FIELDS, "t_wall_s", "seq"])];
const RING_CAPACITY = 50 * 150; // 2.5 min at 50 Hz: covers the longest window (2 min)

// ------------------------------------------------------------------ measurements (read by the tests)
const stats = {
  latencies: [], // receipt -> drawn [ms], most recent 2000 batches
  batches: 0,
  samples: 0,
  messages: 0,
  maxLatencyMs: 0,
  draws: [], // synchronous plot-update time per frame [ms], most recent 500
  recordDraw(ms) {
    this.draws.push(ms);
    if (this.draws.length > 500) this.draws.shift();
  },
  recordLatency(ms, n) {
    this.batches += 1;
    this.samples += n;
    if (ms > this.maxLatencyMs) this.maxLatencyMs = ms;
    this.latencies.push(ms);
    if (this.latencies.length > 2000) this.latencies.splice(0, this.latencies.length - 2000);
  },
  reset() {
    this.latencies = [];
    this.draws = [];
    this.maxLatencyMs = 0;
    this.batches = 0;
    this.samples = 0;
    this.messages = 0;
  },
  summary() {
    const s = [...this.latencies].sort((a, b) => a - b);
    const q = (p) => (s.length ? s[Math.min(s.length - 1, Math.floor(p * s.length))] : null);
    const heap = performance.memory ? performance.memory.usedJSHeapSize : null;
    const d = [...this.draws].sort((a, b) => a - b);
    return { count: s.length, p50: q(0.5), p95: q(0.95), p99: q(0.99), max: this.maxLatencyMs,
      drawP50: d.length ? d[Math.floor(0.5 * d.length)] : null, drawMax: d.length ? d[d.length - 1] : null,
      samples: this.samples, messages: this.messages, heapBytes: heap, longTasks: { ...this.longTasks } };
  },
};

// ------------------------------------------------------------------ state
class RobotState {
  constructor(id) {
    this.id = id;
    this.ring = new RingBuffer(RING_FIELDS, RING_CAPACITY);
    this.status = null;
    this.gains = null;
    this.map = null;
    this.globalPath = null;
    this.localPlan = null;
    this.scan = null;
    this.obstacles = [];
    this.info = null; // robot row from the service (kind sim|real, source, online)
    this.events = [];
    this.eventKeys = new Set(); // recent event identities of the current run, for de-duplication (bounded)
    this.lastEventT = null; // robot time of the newest event applied [s] (a smaller one starts a new run)
    this.lastSample = null;
    this.stateLog = []; // navigator states in the order seen (bounded)
    this.trailFrom = -Infinity; // robot time from which the map draws the trajectories ("clear trail")
  }

  noteState(state) {
    if (!state || this.stateLog[this.stateLog.length - 1] === state) return;
    this.stateLog.push(state);
    if (this.stateLog.length > 200) this.stateLog.shift();
  }
}

const app = {
  robots: new Map(),
  selected: null,
  mode: "live", // "live" | "history"
  runs: [], // the selected robot's runs (GET /api/robots/{id}/runs), for the history's run picker
  userPicked: false, // the user chose a robot in the selector (until then an online one is preferred)
  conn: null,
  serverOffsetS: 0, // service clock minus the page's clock [s], from the hello message
};
window.__abhsmc = { app, stats };
// main-thread tasks over 50 ms (anything that could delay a frame), for the measurements
stats.longTasks = { count: 0, totalMs: 0, maxMs: 0 };
try {
  new PerformanceObserver((list) => {
    for (const e of list.getEntries()) {
      stats.longTasks.count += 1;
      stats.longTasks.totalMs += e.duration;
      stats.longTasks.maxMs = Math.max(stats.longTasks.maxMs, e.duration);
    }
  }).observe({ type: "longtask", buffered: false });
} catch {
  /* longtask timing not supported: the latency figures still are */
}

function robot(id) {
  let r = app.robots.get(id);
  if (!r) {
    r = new RobotState(id);
    app.robots.set(id, r);
    refreshRobotSelect();
  }
  return r;
}

// ------------------------------------------------------------------ UI helpers
// the result of an action is shown next to the control that caused it, and clears itself
const feedbackTimers = new WeakMap();
function feedback(el, text, kind = "info", ms = null) {
  if (typeof el === "string") el = $(el);
  if (!el) return;
  clearTimeout(feedbackTimers.get(el));
  el.textContent = text;
  el.className = `${el.className.split(" ").filter((c) => !["ok", "error", "info"].includes(c)).join(" ")} ${kind}`;
  el.dataset.kind = kind;
  const life = ms ?? (kind === "error" ? 12000 : 6000);
  if (text && life > 0) {
    feedbackTimers.set(el, setTimeout(() => {
      el.textContent = "";
      delete el.dataset.kind;
    }, life));
  }
}

function refreshRobotSelect() {
  const sel = $("robot-select");
  const ids = [...app.robots.keys()].sort();
  const current = sel.value;
  sel.innerHTML = "";
  if (!ids.length) sel.append(new Option("(waiting for robots)", ""));
  for (const id of ids) sel.append(new Option(id, id));
  const want = app.selected && ids.includes(app.selected) ? app.selected : current && ids.includes(current) ? current : ids[0];
  if (want) sel.value = want;
  if (want && want !== app.selected) selectRobot(want);
}

/** Until the user picks a robot, show one that is online: the first robot by name may be one known only
 *  from the database (an ESP32 that posted once, a robot of an earlier demo). */
function preferOnline() {
  if (app.userPicked) return;
  const isOnline = (id) => Boolean(app.robots.get(id)?.info?.online);
  if (app.selected && isOnline(app.selected)) return;
  const online = [...app.robots.keys()].sort().find(isOnline);
  if (online) selectRobot(online);
}

function showStatus(r) {
  const st = r.status;
  const badge = $("nav-state");
  const state = st ? st.nav_state : r.lastSample ? r.lastSample.nav_state : null;
  // fault: a numeric failure, the robot brakes and holds until cancel, a new goal or new gains
  badge.textContent = state === "fault" ? "FAULT (braked)" : state || "–";
  badge.dataset.state = state || "";
  const parts = [];
  if (st && st.controller_id) parts.push(`controller ${st.controller_id}`);
  if (st && st.goal) {
    const g = st.goal;
    parts.push(`goal (${g.x_m.toFixed(2)}, ${g.y_m.toFixed(2)}${g.theta_rad != null ? `, ${g.theta_rad.toFixed(2)} rad` : ""})`);
  }
  if (st && st.failure_reason) parts.push(`failure: ${st.failure_reason}`);
  const others = r.id === app.selected ? otherRobots() : [];
  if (others.length) parts.push(`also on the map: ${others.map((o) => o.id).join(", ")}`);
  if (st && st.kind) parts.push(st.kind === "sim" ? "simulated" : "real robot");
  $("robot-info").textContent = parts.join(" · ");
  // follow the robot's controller, except while the user has picked another one and not yet switched
  // (a status heartbeat arriving between the pick and the click must not undo the pick)
  if (st && st.controller_id && !$("controller-select").dataset.picked) $("controller-select").value = st.controller_id;
  // obstacles can only be placed in a simulation
  const real = (st && st.kind === "real") || (r.info && r.info.kind === "real");
  for (const mode of ["add", "remove"]) {
    const input = document.querySelector(`input[name="map-mode"][value="${mode}"]`);
    input.disabled = real;
    if (real && input.checked) document.querySelector('input[name="map-mode"][value="goal"]').checked = true;
  }
}

// ------------------------------------------------------------------ map overlays
// derived drawing data, computed once per plan/scan message (not per telemetry sample)
const derived = new WeakMap();
function memo(obj, fn) {
  if (!obj) return null;
  let v = derived.get(obj);
  if (v === undefined) {
    v = fn(obj);
    derived.set(obj, v);
  }
  return v;
}

function pathXY(path) {
  if (!path || !path.poses) return null;
  return { x: path.poses.map((p) => p.x), y: path.poses.map((p) => p.y) };
}

function scanXY(scan) {
  if (!scan || !scan.pose || !scan.ranges) return null;
  const { x: sx, y: sy, theta: st } = scan.pose;
  const xs = [];
  const ys = [];
  for (let i = 0; i < scan.ranges.length; i++) {
    const r = scan.ranges[i];
    if (r == null || r < scan.range_min || r >= scan.range_max) continue;
    const a = st + scan.angle_min + i * scan.angle_increment;
    xs.push(sx + r * Math.cos(a));
    ys.push(sy + r * Math.sin(a));
  }
  return { x: xs, y: ys };
}

/** Colour of a robot that is not the selected one (stable: by its place in the sorted ids). */
function robotColour(id) {
  const ids = [...app.robots.keys()].sort();
  return ROBOT_COLOURS[Math.max(0, ids.indexOf(id)) % ROBOT_COLOURS.length];
}

/** The robots drawn beside the selected one: those whose map has the selected robot's frame (same size,
 * resolution and origin), so their coordinates mean the same place. A robot without a map (an ESP32
 * posting over HTTP) has a frame of its own and is left off every other robot's map. */
function otherRobots() {
  const out = [];
  const sel = app.robots.get(app.selected);
  const frame = sel ? sel.mapFrame : null;
  if (!frame) return out;
  for (const o of app.robots.values()) {
    if (o.id === app.selected || o.mapFrame !== frame) continue;
    const s = o.lastSample;
    if (!s || s.x_m == null) continue;
    out.push({ id: o.id, colour: robotColour(o.id), ring: o.ring, trailFrom: o.trailFrom,
      pose: { x: s.x_m, y: s.y_m, theta: s.theta_rad || 0 } });
  }
  return out;
}

function updateMapOverlays(r) {
  if (app.mode !== "live") return;
  if (r.id !== app.selected) {
    // another robot moved: only its footprint and trail change (drawn in its own colour)
    mapView.update({ others: otherRobots() });
    return;
  }
  const s = r.lastSample;
  const truth = !!(s && s.x_true_m != null && s.y_true_m != null);
  const legendTruth = $("legend-truth");
  if (legendTruth.hidden === truth) legendTruth.hidden = !truth;
  const goal = r.status && r.status.goal ? { x: r.status.goal.x_m, y: r.status.goal.y_m, theta: r.status.goal.theta_rad } : null;
  mapView.update({
    globalPath: memo(r.globalPath, pathXY),
    localPlan: memo(r.localPlan, pathXY),
    scan: memo(r.scan, scanXY),
    robot: s && s.x_m != null ? { x: s.x_m, y: s.y_m, theta: s.theta_rad || 0 } : null,
    truePose: s && s.x_true_m != null && s.y_true_m != null ?
      { x: s.x_true_m, y: s.y_true_m, theta: s.theta_true_rad || 0 } : null,
    goal,
    obstacles: r.obstacles,
    ring: r.ring,
    trailFrom: r.trailFrom,
    others: otherRobots(),
  });
}

// ------------------------------------------------------------------ map data (possibly zlib-compressed)
async function decodeMap(m) {
  if (!m) return null;
  if (m.data || !m.data_zlib_b64) return m;
  const bin = Uint8Array.from(atob(m.data_zlib_b64), (c) => c.charCodeAt(0));
  const stream = new Blob([bin]).stream().pipeThrough(new DecompressionStream("deflate"));
  const buf = new Int8Array(await new Response(stream).arrayBuffer());
  return { ...m, data: buf };
}

async function setMap(r, m) {
  // maps decode asynchronously: one that finishes after a newer one arrived is dropped
  const seq = (r.mapSeq = (r.mapSeq || 0) + 1);
  const decoded = await decodeMap(m);
  if (seq !== r.mapSeq) return;
  r.map = decoded;
  r.mapFrame = mapFrame(decoded);
  if (r.id === app.selected) {
    mapView.setMap(decoded);
    showMapInfo();
    updateMapOverlays(r);
  }
}

/** What the map panel shows of the map itself: its revision and occupied cells (also as data attributes). */
function showMapInfo() {
  const wrap = $("map-wrap");
  wrap.dataset.occupiedCells = String(mapView.grid ? mapView.occupiedCells : 0);
  wrap.dataset.mapRevision = mapView.revision == null ? "" : String(mapView.revision);
  const li = $("map-stats");
  li.hidden = mapView.revision == null;
  li.textContent = mapView.revision == null ? "" :
    `map built so far: revision ${mapView.revision}, ${mapView.occupiedCells} occupied cells`;
}

// ------------------------------------------------------------------ incoming messages
// e_v = v - v_r and e_ω = ω - ω_r by the contract's definition: derived when a robot (an ESP32 posting
// the short aliases) sends the velocities but not the errors
function completeSample(s) {
  if (s.e_v_mps == null && typeof s.v_mps === "number" && typeof s.v_r_mps === "number") s.e_v_mps = s.v_mps - s.v_r_mps;
  if (s.e_omega_radps == null && typeof s.omega_radps === "number" && typeof s.omega_r_radps === "number") {
    s.e_omega_radps = s.omega_radps - s.omega_r_radps;
  }
  return s;
}

function onTelemetry(r, sample, receivedAt) {
  if (!sample || typeof sample.t_robot_s !== "number") return;
  completeSample(sample);
  if (r.ring.length && sample.t_robot_s < r.ring.lastT - 1.0) {
    // the robot restarted (its clock went back): start a fresh run
    r.ring.clear();
    if (r.id === app.selected && app.mode === "live") charts.setRing(r.ring);
  }
  if (sample.t_robot_s <= r.ring.lastT) return; // duplicate (snapshot overlap)
  r.ring.push(sample);
  r.ring.lastT = sample.t_robot_s;
  r.lastSample = sample;
  r.lastReceipt = receivedAt;
  r.noteState(sample.nav_state);
  stats.messages += 1;
  if (r.id === app.selected && app.mode === "live") {
    charts.notify(receivedAt);
    updateMapOverlays(r);
    if (!r.status) showStatus(r);
  }
}

// ------------------------------------------------------------------ events
const xy = (x, y) => `(${fmtNum(Number(x), 3)}, ${fmtNum(Number(y), 3)}) m`;
const m = (v) => `${fmtNum(Number(v), 3)} m`;
const KIND_LABEL = {
  nav_state: "navigator", global_plan: "global plan", replan_failed: "replan failed", path_blocked: "path blocked",
  approach: "approach", local_plan_failed: "local planner", local_plan_fallback: "local planner",
  no_progress: "no progress", gains: "gains", gains_changed: "gains", controller: "controller",
  controller_switched: "controller", obstacle_added: "obstacle", obstacle_moved: "obstacle",
  obstacle_removed: "obstacle", obstacle_appeared: "obstacle", obstacles: "obstacles", goal: "goal",
  cancel: "goal", command: "command", command_refused: "command", command_failed: "command",
  invalid_message: "invalid message", fault: "fault", run_started: "run", restarted: "restart",
  localization_lost: "localisation", localization_recovered: "localisation",
};

/** A plain-language line for an event (the raw detail is shown on demand). */
export function eventText(ev) {
  const d = ev.detail && typeof ev.detail === "object" ? ev.detail : {};
  const str = (v) => (v === undefined || v === null ? "" : String(v));
  switch (ev.kind) {
    case "nav_state": {
      // the service's transitions carry from/to; the navigator's own carry previous/state
      const from = d.from ?? d.previous;
      const to = d.to ?? d.state;
      const why = d.why ?? d.reason;
      return `${from ? `${str(from)} → ` : "now "}${str(to) || "?"}${why ? ` (${fmtDetail(why)})` : ""}`;
    }
    case "global_plan":
      return `new global path${d.reason ? ` (${str(d.reason).replace(/_/g, " ")})` : ""}${d.length_m != null ? `, ${m(d.length_m)} long` : ""}`;
    case "replan_failed":
      return `no path found${d.reason ? ` (${str(d.reason).replace(/_/g, " ")})` : ""}${d.message ? `: ${fmtDetail(d.message)}` : ""}`;
    case "path_blocked":
      return "an obstacle blocks the path ahead: replanning";
    case "approach":
      return `approaching the goal, ${m(d.distance_m)} to go`;
    case "local_plan_failed":
      return `local plan failed${d.message ? `: ${fmtDetail(d.message)}` : ""}`;
    case "local_plan_fallback":
      return `local planner fell back to the global path${d.reason ? `: ${fmtDetail(d.reason)}` : ""}`;
    case "no_progress":
      return `no progress, ${m(d.remaining_m)} still to go`;
    case "gains":
      return `gains of ${str(d.controller_id) || "the controller"} in use (${Object.keys(d.values || d.gains || {}).length} values)`;
    case "gains_changed": {
      const vals = Object.entries(d.values || {}).slice(0, 4).map(([k, v]) => `${k} = ${fmtDetail(v)}`);
      return `gains changed${d.controller_id ? ` (${str(d.controller_id)})` : ""}${vals.length ? `: ${vals.join(", ")}` : ""}`;
    }
    case "controller":
    case "controller_switched":
      return `controller switched to ${str(d.controller_id)}${d.previous ? ` (was ${str(d.previous)})` : ""}`;
    case "obstacle_added":
      return `obstacle ${str(d.id)} added${d.spec && d.spec.x_m != null ? ` at ${xy(d.spec.x_m, d.spec.y_m)}` : ""}`;
    case "obstacle_moved":
      return `obstacle ${str(d.id)} moved to ${xy(d.x_m, d.y_m)}`;
    case "obstacle_removed":
      return `obstacle ${str(d.id)} removed`;
    case "obstacle_appeared":
      return `obstacle ${str(d.id)} appeared in the world`;
    case "obstacles": {
      const n = Array.isArray(d.obstacles) ? d.obstacles.length : null;
      const what = d.action ? `after ${str(d.action)} ${str(d.obstacle_id)}: ` : "";
      return `${what}${n == null ? "obstacle list" : `${n} obstacle${n === 1 ? "" : "s"} in the world`}`;
    }
    case "goal":
      return `new goal at ${xy(d.x_m, d.y_m)}${d.theta_rad != null ? `, heading ${fmtNum(Number(d.theta_rad), 3)} rad` : ""}` +
        `${d.source ? ` (${d.source === "auto" ? "automatic" : d.source === "command" ? "from a command" : str(d.source)})` : ""}`;
    case "cancel":
      return "goal cancelled";
    case "command":
      return `${str(d.command) || "command"} accepted by the robot`;
    case "command_refused":
      return `${str(d.command) || "command"} refused: ${fmtDetail(d.reason ?? "")}`;
    case "command_failed":
      return `${str(d.command) || "command"} failed: ${fmtDetail(d.error ?? "")}`;
    case "invalid_message":
      return `invalid ${str(d.topic)} message from the robot`;
    case "fault":
      return `FAULT${d.reason ? `: ${fmtDetail(d.reason)}` : ""}`;
    case "run_started":
      return `robot process started, run ${str(d.run_id) || "without an id"} (robot time starts again at 0)`;
    case "restarted": {
      const code = d.exit_code;
      const sig = { 2: "SIGINT", 6: "SIGABRT", 9: "SIGKILL", 11: "SIGSEGV", 15: "SIGTERM" }[-Number(code)];
      const how = code == null ? "" : Number(code) < 0 ? ` after it was killed by ${sig || `signal ${-Number(code)}`}` :
        ` after it exited with status ${str(code)}`;
      return `robot process started again${how}${d.restart != null ? ` (restart ${str(d.restart)})` : ""}`;
    }
    case "localization_lost":
      return `localisation lost${d.reason ? `: ${fmtDetail(d.reason)}` : ""}${d.scans != null ? ` (${str(d.scans)} scans in a row)` : ""}`;
    case "localization_recovered":
      return `localisation recovered${Array.isArray(d.pose) && d.pose.length >= 2 ? ` at ${xy(d.pose[0], d.pose[1])}` : ""}`;
    default: {
      const text = fmtDetail(d);
      return text || "(no details)";
    }
  }
}

/** Periodic replans in a row are one line with a count (they would push everything else out). */
function isPeriodic(ev) {
  return ev.kind === "global_plan" && ev.detail && ev.detail.reason === "periodic";
}

/** The lines to show: newest first, periodic replans collapsed, filtered by kind; at most `max`. */
export function eventLines(events, filter, max = 40) {
  const lines = [];
  for (let i = events.length - 1; i >= 0 && lines.length < max; i--) {
    const ev = events[i];
    if (filter && (KIND_LABEL[ev.kind] || ev.kind) !== filter) continue;
    const prev = lines[lines.length - 1];
    if (prev && isPeriodic(ev) && isPeriodic(prev.ev)) {
      prev.count += 1;
      prev.first = ev;
      continue;
    }
    lines.push({ ev, count: 1, first: ev });
  }
  return lines;
}

const eventFilterKinds = new Set();

function renderEvents(r) {
  if (r.id !== app.selected) return;
  const ol = $("events");
  const sel = $("events-filter");
  // the filter lists the kinds seen so far (as plain labels)
  for (const ev of r.events) {
    const label = KIND_LABEL[ev.kind] || ev.kind;
    if (!eventFilterKinds.has(label)) {
      eventFilterKinds.add(label);
      const opts = [...eventFilterKinds].sort();
      const keep = sel.value;
      sel.replaceChildren(new Option("all kinds", ""), ...opts.map((k) => new Option(k, k)));
      sel.value = keep;
    }
  }
  // keep open the lines the user opened
  const open = new Set([...ol.querySelectorAll("details[open]")].map((d) => d.dataset.key));
  const lines = eventLines(r.events, sel.value);
  ol.replaceChildren(
    ...lines.map(({ ev, count, first }) => {
      const li = document.createElement("li");
      li.dataset.kind = ev.kind;
      const det = document.createElement("details");
      det.dataset.key = `${ev.t_s ?? ev.t_robot_s ?? ev.t_wall_s}|${ev.kind}`;
      if (open.has(det.dataset.key)) det.open = true;
      const sum = document.createElement("summary");
      const t = document.createElement("span");
      t.className = "t";
      const tr = ev.t_s ?? ev.t_robot_s;
      t.textContent = tr == null ? (ev.t_wall_s ? new Date(ev.t_wall_s * 1000).toLocaleTimeString() : "service") : `${fmtNum(Number(tr), 4)} s`;
      const k = document.createElement("span");
      k.className = "k";
      k.textContent = KIND_LABEL[ev.kind] || ev.kind;
      const text = document.createElement("span");
      text.className = "x";
      text.textContent = count > 1 ? `periodic replan ×${count} (latest ${m(ev.detail.length_m)} long)` : eventText(ev);
      sum.append(t, k, text);
      if (count > 1) {
        const n = document.createElement("span");
        n.className = "n";
        const t0 = first.t_s ?? first.t_robot_s;
        n.textContent = t0 != null ? `since ${fmtNum(Number(t0), 4)} s` : "";
        sum.append(n);
      }
      const pre = document.createElement("pre");
      pre.textContent = `${ev.kind}${ev.source ? ` (from the ${ev.source})` : ""}\n${JSON.stringify(ev.detail ?? {}, null, 1)}`;
      det.append(sum, pre);
      li.append(det);
      return li;
    }),
  );
}

function eventKey(ev) {
  return `${ev.t_s ?? ev.t_robot_s}|${ev.kind}|${JSON.stringify(ev.detail ?? {})}`;
}

/** Robot time of an event [s], or null (an event of the service may carry only the wall clock). */
function eventT(ev) {
  const t = ev.t_s ?? ev.t_robot_s;
  return typeof t === "number" && Number.isFinite(t) ? t : null;
}

/** Whether an event belongs to a new run of the robot process: its clock went back (as in telemetry).
 *  A simulated run repeats the last one's events at the same robot times with the same details, so an
 *  event identity only holds within a run. */
function startsRun(ev, prevT) {
  const t = eventT(ev);
  return t != null && prevT != null && t < prevT - 1.0;
}

function applyEvents(r, events) {
  let added = 0;
  for (const ev of events || []) {
    if (!ev || typeof ev !== "object") continue;
    // the same robot event can arrive inside a status message and as a separate event message
    const key = eventKey(ev);
    if (r.eventKeys.has(key)) continue;
    if (startsRun(ev, r.lastEventT)) r.eventKeys.clear(); // a new run: the last one's identities do not apply
    if (eventT(ev) != null) r.lastEventT = eventT(ev);
    r.eventKeys.add(key);
    if (r.eventKeys.size > 400) r.eventKeys.delete(r.eventKeys.values().next().value);
    added += 1;
    r.events.push(ev);
    if (r.events.length > 200) r.events.shift();
    if (ev.kind === "obstacles" && ev.detail && Array.isArray(ev.detail.obstacles)) {
      r.obstacles = ev.detail.obstacles;
      r.obstaclesSeen = true;
    }
  }
  if (added) renderEvents(r);
}

function onStatus(r, st) {
  if (!st) return;
  r.status = st;
  // the world's current obstacles, when the robot's state carries them (a reload then shows them all)
  if (Array.isArray(st.obstacles)) {
    r.obstacles = st.obstacles;
    r.obstaclesFromStatus = true;
  }
  applyEvents(r, st.events);
  for (const ev of st.events || []) {
    if (ev.kind === "nav_state" && ev.detail) r.noteState(ev.detail.to ?? ev.detail.state);
  }
  r.noteState(st.nav_state);
  if (r.id === app.selected) {
    showStatus(r);
    updateMapOverlays(r);
  }
}

function onGains(r, g) {
  if (!g) return;
  r.gains = g;
  if (r.id === app.selected) {
    gainsEditor.setGains(withSpecs(r, g), { robotId: r.id });
    loadSpecs(r);
  }
}

/** The gains with the specification last fetched for the same controller (the websocket sends none). */
function withSpecs(r, g) {
  if (!g || g.spec || !r.specs || r.specs.controller_id !== g.controller_id) return g;
  return { ...g, spec: r.specs.specs };
}

/**
 * Fetch the robot's gain specification (`GET …/gains`): the safe range of a gain depends on the
 * others, so it is fetched again whenever the selected robot's controller or gain values change.
 */
async function loadSpecs(r) {
  const g = r.gains;
  if (!g) return;
  const key = `${g.controller_id}|${JSON.stringify(g.values)}`;
  if (r.specKey === key) return;
  r.specKey = key;
  let body;
  try {
    body = await api.gains(r.id);
  } catch {
    r.specKey = null; // fetched again with the next gains message
    return;
  }
  if (r.specKey !== key || !body || !body.specs || typeof body.specs !== "object") return;
  r.specs = { controller_id: body.controller_id, specs: body.specs };
  if (r.id === app.selected && r.gains) gainsEditor.setGains(withSpecs(r, r.gains), { robotId: r.id });
}

function onPlan(r, p, kind) {
  if (!p) return;
  if ((p.kind || kind) === "local") r.localPlan = p;
  else r.globalPath = p;
  updateMapOverlays(r);
}

// live messages carry their body under a key named after the type (docs/service.md):
// telemetry.sample, status.status, gains.gains, plan.path (+kind), scan.scan, map.map, event.event
const BODY_KEY = { telemetry: "sample", status: "status", gains: "gains", plan: "path", scan: "scan", map: "map", event: "event" };

function onSnapshot(msg, receivedAt) {
  const id = msg.robot_id;
  if (!id) return;
  const r = robot(id);
  if (msg.robot) r.info = msg.robot;
  if (r.id === app.selected) loadPastEvents(r); // (once per robot; it needs the robot's row)
  if (msg.map) setMap(r, msg.map);
  const plans = msg.plans || {};
  if (plans.global) onPlan(r, plans.global, "global");
  if (plans.local) onPlan(r, plans.local, "local");
  if (msg.gains) onGains(r, msg.gains);
  if (msg.scan) r.scan = msg.scan;
  if (msg.status) onStatus(r, msg.status);
  const samples = msg.telemetry || [];
  for (const s of samples) {
    if (!(s.t_robot_s <= r.ring.lastT)) {
      r.ring.push(completeSample(s));
      r.ring.lastT = s.t_robot_s;
      r.lastSample = s;
    }
  }
  // before anything live arrives, the data is as old as the robot's last message to the service, so a
  // robot that was already gone when the page opened is marked stale like one that stops sending
  if (r.lastReceipt == null && samples.length) {
    const seen = r.info && typeof r.info.last_seen_s === "number" ? r.info.last_seen_s : null;
    const nowS = Date.now() / 1000 + app.serverOffsetS;
    r.lastReceipt = receivedAt - (seen == null ? 0 : Math.max(0, nowS - seen)) * 1000;
  }
  if (r.id === app.selected && app.mode === "live") {
    charts.setRing(r.ring);
    updateMapOverlays(r);
    showStatus(r);
  }
}

function onMessage(msg, receivedAt) {
  const type = msg.type;
  if (type === "snapshot") return onSnapshot(msg, receivedAt);
  if (type === "hello" && typeof msg.server_time_s === "number") {
    app.serverOffsetS = msg.server_time_s - Date.now() / 1000; // service clock minus the page's [s]
  }
  if (type === "hello" || type === "robot") {
    const list = type === "hello" ? msg.robots || [] : [msg.robot];
    for (const info of list) {
      const id = info && info.robot_id;
      if (!id) continue;
      if (!app.robots.has(id)) {
        robot(id);
        if (type === "robot") subscribeNew(id);
      }
      app.robots.get(id).info = info;
      // a robot selected before the service described it gets its stored events now
      if (id === app.selected) loadPastEvents(app.robots.get(id));
    }
    preferOnline();
    return;
  }
  if (type === "subscribed" || type === "pong" || type === "dropped") return;
  if (type === "error") {
    feedback("map-feedback", `service: ${msg.message}`, "error");
    return;
  }
  const body = msg[BODY_KEY[type]];
  const id = msg.robot_id;
  if (!id || body === undefined) return;
  const known = app.robots.has(id);
  const r = robot(id);
  if (!known) subscribeNew(id);
  switch (type) {
    case "telemetry":
      onTelemetry(r, body, receivedAt);
      break;
    case "status":
      onStatus(r, body);
      break;
    case "gains":
      onGains(r, body);
      break;
    case "plan":
      onPlan(r, body, msg.kind);
      break;
    case "scan":
      r.scan = body;
      updateMapOverlays(r);
      break;
    case "map":
      setMap(r, body);
      break;
    case "event":
      applyEvents(r, [body]);
      updateMapOverlays(r);
      break;
    default:
      break;
  }
}

// ------------------------------------------------------------------ connection
// on (re)connect: everything, with snapshots of the robots known to the service; a robot that
// appears later is subscribed by id, which brings its snapshot (map, plans, gains, recent telemetry)
function subscribeAll() {
  if (!app.conn) return;
  app.conn.send({ type: "subscribe", robots: ["*"], map_encoding: "zlib_b64" });
}

function subscribeNew(id) {
  if (app.conn) app.conn.send({ type: "subscribe", robots: [id], map_encoding: "zlib_b64" });
}

async function discoverRobots() {
  try {
    const list = await api.robots();
    const items = Array.isArray(list) ? list : list.robots || [];
    for (const info of items) {
      const id = typeof info === "string" ? info : info.robot_id;
      if (id && !app.robots.has(id)) {
        robot(id);
        subscribeNew(id);
      }
    }
  } catch (err) {
    /* the service may be restarting: the websocket reconnect retries */
  }
}

function connect() {
  app.conn = new Connection({
    url: routes.ws,
    firstMessage: authMessage, // the token goes in the first message, never in the URL
    onClose: (ev) => {
      if (ev.code === 4401) { // reading needs a token and this one is missing or wrong
        setTokenState("refused", ev.reason ? `(${ev.reason})` : "");
        $("token-box").open = true;
      }
    },
    onMessage,
    onState: (state, detail) => {
      const el = $("conn-status");
      el.className = `conn conn-${state}`;
      el.textContent = state === "open" ? "live" : state === "connecting" ? `connecting… ${detail}` : `disconnected: ${detail}`;
      el.dataset.state = state;
    },
    onOpen: () => {
      subscribeAll();
      // after the service came back (it may be a new one, with new tokens) a token that was accepted
      // is no longer vouched for: the next control call checks it (a reconnect for a new token does not count)
      if (app.opened && !app.tokenReconnect && tokenState === "ok") setTokenState("recheck");
      app.opened = true;
      app.tokenReconnect = false;
    },
  });
  app.conn.start();
  setInterval(discoverRobots, 5000); // robots that appear later
}

// ------------------------------------------------------------------ robot selection / view
function selectRobot(id) {
  app.selected = id;
  delete $("controller-select").dataset.picked; // a pick made for the previous robot does not carry over
  $("robot-select").value = id;
  const r = robot(id);
  if (r.map) mapView.setMap(r.map);
  else mapView.clear();
  showMapInfo();
  // the editor shows this robot's current gains: nothing typed for the previous robot carries over
  if (r.gains) {
    gainsEditor.setGains(withSpecs(r, r.gains), { force: true, robotId: id });
    loadSpecs(r);
  } else gainsEditor.clear();
  showStatus(r);
  renderEvents(r);
  loadPastEvents(r);
  if ($("hist-run").dataset.robot !== id) $("hist-run").value = ""; // a run of another robot does not carry over
  loadRuns();
  updateCsvLink();
  charts.setRing(r.ring);
  updateMapOverlays(r);
}

/** Once per robot the service knows: its stored events of the last 15 minutes, before the live ones. */
async function loadPastEvents(r) {
  if (r.eventsFetched || !r.info) return;
  r.eventsFetched = true;
  try {
    const res = await api.events(r.id, { start_s: (Date.now() / 1000 - 900).toFixed(3), limit: 200 });
    const stored = ((res && res.events) || []).filter((ev) => ev && typeof ev === "object"); // oldest first
    // the stored rows are distinct; only those of the newest run can also have arrived live since the
    // page opened (an earlier run repeats the same events at the same robot times)
    let lastRun = 0; // index of the newest run's first stored event
    let prevT = null;
    stored.forEach((ev, i) => {
      if (startsRun(ev, prevT)) lastRun = i;
      if (eventT(ev) != null) prevT = eventT(ev);
    });
    const live = new Set(r.events.map(eventKey));
    const older = stored.filter((ev, i) => i < lastRun || !live.has(eventKey(ev)));
    for (const ev of stored.slice(lastRun)) r.eventKeys.add(eventKey(ev)); // later live copies are skipped
    if (!older.length) return;
    r.events = [...older, ...r.events].slice(-200);
    for (const ev of older) {
      if (ev.kind === "obstacles" && ev.detail && Array.isArray(ev.detail.obstacles) && !r.obstaclesFromStatus &&
          !r.obstaclesSeen) {
        r.obstacles = ev.detail.obstacles; // the newest list stored (replaced by any live one)
      }
    }
    renderEvents(r);
    updateMapOverlays(r);
  } catch {
    /* no stored events (or the service is restarting): the live ones still come */
  }
}

function currentRobot(where = "map-feedback") {
  if (!app.selected) {
    feedback(where, "no robot selected yet (waiting for a robot to publish)", "error");
    return null;
  }
  return app.selected;
}

/** A control call was refused with 401: say so where the user looked, and open the token box. */
function tokenRefused(label, where) {
  feedback(where, `${label}: refused, the control token is wrong or missing: enter it under "Control token"`, "error");
  setTokenState("refused");
  $("token-box").open = true;
  $("token-input").focus({ preventScroll: true });
}

/** Run a control call; its result is shown at `where` (next to the control that caused it). */
async function command(label, fn, where = "map-feedback") {
  const id = currentRobot(where);
  if (!id) return null;
  try {
    const res = await fn(id);
    feedback(where, `${label}: accepted`, "ok");
    if (tokenState !== "ok") setTokenState("ok");
    return res;
  } catch (err) {
    if (err instanceof ApiError && err.status === 401) tokenRefused(label, where);
    else {
      // the service's message often starts with what was refused ("goal (-4.000 m, 1.000 m) is inside
      // an obstacle"): then it stands alone instead of repeating the label
      const noun = label.split(" ")[0].toLowerCase();
      const text = err.message.toLowerCase().startsWith(noun) ? err.message : `${label}: ${err.message}`;
      feedback(where, text, "error");
    }
    return null;
  }
}

function obstaclesFromReply(res) {
  const d = res && (res.detail || (res.reply && res.reply.detail));
  const r = app.robots.get(app.selected);
  if (r && d && Array.isArray(d.obstacles)) {
    r.obstacles = d.obstacles;
    r.obstaclesSeen = true;
    updateMapOverlays(r);
  }
}

// ------------------------------------------------------------------ history
function toLocalInput(d) {
  const pad = (n) => String(n).padStart(2, "0");
  return `${d.getFullYear()}-${pad(d.getMonth() + 1)}-${pad(d.getDate())}T${pad(d.getHours())}:${pad(d.getMinutes())}:${pad(d.getSeconds())}`;
}

function historyRange() {
  const from = $("hist-from").value ? new Date($("hist-from").value) : new Date(Date.now() - 5 * 60_000);
  const to = $("hist-to").value ? new Date($("hist-to").value) : new Date();
  return { start: from.getTime() / 1000, end: to.getTime() / 1000 };
}

/** The run picked in the history form, or null (then the wall-clock range applies). */
function historyRun() {
  const v = $("hist-run").value;
  return v ? (app.runs || []).find((r) => (r.run_id ?? "") === v) || null : null;
}

/** What the history and the CSV export read: one run (its whole span) or the wall-clock range. */
function historyQuery() {
  const run = historyRun();
  if (run) return { run_id: run.run_id };
  const { start, end } = historyRange();
  return { start_s: start.toFixed(3), end_s: end.toFixed(3) };
}

function runLabel(r) {
  const from = new Date(r.first_s * 1000).toLocaleString();
  const to = new Date(r.last_s * 1000).toLocaleTimeString();
  return `${from} – ${to} (${r.samples} samples)`;
}

/** The selected robot's runs (each start of its process) into the run picker; the pick is kept if the
 *  run is still listed. */
async function loadRuns() {
  const id = app.selected;
  const sel = $("hist-run");
  if (!id) return;
  let res;
  try {
    res = await api.runs(id);
  } catch {
    return; // a robot known only live (no stored samples yet) or a read refused: the range still works
  }
  if (id !== app.selected) return;
  const runs = ((res && res.runs) || []).filter((r) => r && typeof r.run_id === "string");
  app.runs = runs;
  const keep = sel.value;
  sel.replaceChildren(new Option("by time range", ""));
  for (const r of runs.slice().reverse()) { // newest first
    const o = new Option(runLabel(r), r.run_id);
    o.title = r.run_id;
    sel.append(o);
  }
  sel.value = runs.some((r) => r.run_id === keep) ? keep : "";
  sel.dataset.robot = id;
  updateRangeInputs();
}

function updateRangeInputs() {
  const byRun = Boolean($("hist-run").value);
  $("hist-from").disabled = byRun;
  $("hist-to").disabled = byRun;
}

function updateCsvLink() {
  const a = $("csv-link");
  if (!app.selected) {
    a.removeAttribute("href");
    return;
  }
  a.href = routes.csv(app.selected, historyQuery());
}

async function showHistory(ev) {
  ev.preventDefault();
  const id = currentRobot("hist-info");
  if (!id) return;
  const run = historyRun();
  let { start, end } = historyRange();
  if (run) {
    start = run.first_s;
    end = run.last_s;
  } else if (!(end > start)) {
    $("hist-info").textContent = "the 'to' time must be after the 'from' time";
    return;
  }
  try {
    const fields = PLOT_FIELDS.filter((f) => f !== "t_robot_s");
    // one run on its robot time; a wall-clock range on the wall clock, where runs follow each other
    const axis = run ? "robot" : "wall";
    const res = await api.history(id, {
      ...historyQuery(), fields: fields.join(","), max_points: 1000, time: axis,
    });
    app.mode = "history";
    setPaused(true);
    $("charts").hidden = true;
    $("plots").hidden = false;
    $("live-btn").hidden = false;
    $("layout").classList.add("hist");
    $("plots-title").textContent = `History of ${id}`;
    const n = await historyPlot.showSeries(res.series || {}, axis);
    const marks = historyPlot.marks; // values left out of the panels' scale (non-finite or outliers)
    $("hist-marks").hidden = !marks.text;
    $("hist-marks").textContent = marks.text || "";
    const rows = res.rows ?? 0;
    $("hist-info").textContent = `history: ${rows} samples${res.truncated ? " (truncated)" : ""}, drawn as at most ` +
      `1000 points per series (min/max per bucket kept by the service), ${n} points in all, ` +
      (run ? `of the run ${run.run_id}, ` : "") +
      `from ${new Date(start * 1000).toLocaleString()} to ${new Date(end * 1000).toLocaleString()}. "Back to live" resumes.`;
    updateCsvLink();
  } catch (err) {
    $("hist-info").textContent = `history: ${err.message}`;
  }
}

function backToLive() {
  app.mode = "live";
  $("plots").hidden = true;
  $("charts").hidden = false;
  $("live-btn").hidden = true;
  $("hist-marks").hidden = true;
  $("layout").classList.remove("hist");
  $("plots-title").textContent = "Live plots";
  setPaused(false);
  $("hist-info").textContent = "";
  if (app.selected) selectRobot(app.selected);
}

function setPaused(p) {
  charts.paused = p;
  const b = $("pause-btn");
  b.setAttribute("aria-pressed", String(p));
  b.textContent = p ? "Resume" : "Pause";
  if (!p) charts.request(true);
  if (!p && app.mode === "history") backToLive();
}

// ------------------------------------------------------------------ wiring
const charts = new LiveCharts($("charts"), stats);
const historyPlot = new TimePlots($("plots")); // Plotly: the history view
const mapMode = () => document.querySelector('input[name="map-mode"]:checked').value;
const mapView = new MapView($("map-base"), $("map-overlay"), {
  getMode: mapMode,
  onGoal: (x, y, theta) =>
    command(`goal (${x.toFixed(2)}, ${y.toFixed(2)}${theta != null ? `, ${theta.toFixed(2)} rad` : ""})`, (id) => api.setGoal(id, x, y, theta)),
  onAddObstacle: async (x, y) => {
    const radius = Number($("obstacle-radius").value) || 0.25;
    const res = await command("drop obstacle", (id) => api.obstacle(id, { action: "add", shape: "circle", x_m: x, y_m: y, radius_m: radius }));
    obstaclesFromReply(res);
  },
  onMoveObstacle: async (oid, x, y) => {
    const res = await command(`move obstacle ${oid}`, (id) => api.obstacle(id, { action: "move", obstacle_id: oid, x_m: x, y_m: y }));
    obstaclesFromReply(res);
  },
  onRemoveObstacle: async (oid) => {
    const res = await command(`remove obstacle ${oid}`, (id) => api.obstacle(id, { action: "remove", obstacle_id: oid }));
    obstaclesFromReply(res);
  },
  onInfo: (text) => feedback("map-feedback", text, "info"),
  onFollowOff: () => setFollow(false),
});
function setFollow(on) {
  mapView.follow = on;
  $("follow-btn").setAttribute("aria-pressed", String(on));
  if (on && mapView.layers.robot) mapView.centreOn(mapView.layers.robot.x, mapView.layers.robot.y);
}
$("follow-btn").addEventListener("click", () => setFollow(!mapView.follow));
// the map from the keyboard: arrows pan by a tenth of the view, + / − zoom, F toggles follow
$("map-overlay").addEventListener("keydown", (ev) => {
  const v = mapView.view;
  if (!v || ev.altKey || ev.ctrlKey || ev.metaKey) return;
  const step = { ArrowLeft: [-0.1, 0], ArrowRight: [0.1, 0], ArrowUp: [0, 0.1], ArrowDown: [0, -0.1] }[ev.key];
  if (step) {
    setFollow(false);
    mapView.pan(step[0] * v.wM, step[1] * v.hM);
  } else if (ev.key === "+" || ev.key === "=") zoomAtCentre(1 / 1.5);
  else if (ev.key === "-") zoomAtCentre(1.5);
  else if (ev.key === "f" || ev.key === "F") setFollow(!mapView.follow);
  else return;
  ev.preventDefault();
});
$("clear-trail").addEventListener("click", () => {
  // every robot's drawn trajectory starts again from now (the plots keep their data)
  for (const r of app.robots.values()) r.trailFrom = r.ring.length ? r.ring.last("t_robot_s") : -Infinity;
  const r = app.selected && app.robots.get(app.selected);
  if (r) updateMapOverlays(r);
  feedback("map-feedback", "trail cleared", "ok", 2500);
});
for (const input of document.querySelectorAll('input[name="map-mode"]')) {
  input.addEventListener("change", () => $("map-overlay").classList.toggle("pan-mode", mapMode() === "pan"));
}
window.__abhsmc.map = mapView;
const zoomAtCentre = (f) => {
  const v = mapView.view;
  if (!v) return;
  mapView.zoom(f, v.x0 + v.wM / 2, v.y1 - v.hM / 2);
};
$("zoom-in").addEventListener("click", () => zoomAtCentre(1 / 1.5));
$("zoom-out").addEventListener("click", () => zoomAtCentre(1.5));
$("zoom-fit").addEventListener("click", () => mapView.zoom(null));
window.__abhsmc.charts = charts;
window.__abhsmc.history = historyPlot;

const gainsEditor = new GainsEditor($("gains-fields"), $("gains-error"), $("gains-controller"), $("gains-dirty"));
window.__abhsmc.gains = gainsEditor;
window.__abhsmc.receive = (msg) => onMessage(msg, performance.now()); // one message as if from the websocket
$("gains-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  const id = currentRobot("gains-feedback");
  if (!id) return;
  const values = gainsEditor.read();
  if (!values) {
    feedback("gains-feedback", "not sent: fix the marked fields", "error");
    return;
  }
  if (!Object.keys(values).length) {
    feedback("gains-feedback", "nothing changed: edit a field first", "info");
    return;
  }
  const body = gainsEditor.payload(values);
  const shown = gainsEditor.gains;
  try {
    await api.setGains(id, body);
    feedback("gains-feedback", `gains accepted by ${id}: ${Object.keys(values).join(", ")}`, "ok");
    // clean again: the robot's values, with what it just accepted (its gains message confirms them)
    const r = app.robots.get(id);
    const base = (r && r.gains) || shown;
    if (app.selected === id && base) {
      gainsEditor.setGains(withSpecs(r || {}, { ...base, values: { ...base.values, ...values } }),
        { force: true, robotId: id });
    }
    if (tokenState !== "ok") setTokenState("ok");
  } catch (err) {
    if (err instanceof ApiError && err.status === 401) {
      tokenRefused("gains", "gains-feedback");
      return;
    }
    const errs = err instanceof ApiError ? fieldErrors(err.body) : [{ field: null, message: err.message }];
    gainsEditor.showErrors(errs.length ? errs : [{ field: null, message: err.message }]);
    feedback("gains-feedback", "gains refused: see the marked field", "error");
  }
});
$("gains-reset").addEventListener("click", () => {
  const r = app.selected && app.robots.get(app.selected);
  if (r && r.gains) gainsEditor.setGains(withSpecs(r, r.gains), { force: true, robotId: r.id });
  feedback("gains-feedback", "fields show the robot's current gains", "info", 2500);
});

$("controller-select").addEventListener("change", () => { $("controller-select").dataset.picked = "1"; });
$("controller-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  const cid = $("controller-select").value;
  const res = await command(`controller ${cid}`, (id) => api.setController(id, cid), "controller-feedback");
  delete $("controller-select").dataset.picked; // accepted or refused: show the robot's controller again
  const r = app.selected && app.robots.get(app.selected);
  // a controller switch: the editor shows the robot's gains again (the new controller's arrive next)
  if (res && r && r.gains) gainsEditor.setGains(withSpecs(r, r.gains), { force: true, robotId: r.id });
});
$("cancel-btn").addEventListener("click", () => command("cancel", (id) => api.cancel(id), "goal-feedback"));
$("goal-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  const x = Number($("goal-x").value);
  const y = Number($("goal-y").value);
  const thText = $("goal-theta").value.trim();
  const theta = thText === "" ? null : Number(thText);
  command(`goal (${x}, ${y})`, (id) => api.setGoal(id, x, y, theta), "goal-feedback");
});
$("robot-select").addEventListener("change", (ev) => {
  if (!ev.target.value) return;
  app.userPicked = true; // from now on the page shows the robot the user picked, online or not
  selectRobot(ev.target.value);
});
$("events-filter").addEventListener("change", () => {
  const r = app.selected && app.robots.get(app.selected);
  if (r) renderEvents(r);
});
for (const b of document.querySelectorAll("button.win")) {
  b.addEventListener("click", () => {
    for (const o of document.querySelectorAll("button.win")) {
      o.classList.toggle("active", o === b);
      o.setAttribute("aria-pressed", String(o === b));
    }
    charts.windowS = Number(b.dataset.window);
    charts.request(true);
  });
}
$("pause-btn").addEventListener("click", () => setPaused(!charts.paused));
$("history-form").addEventListener("submit", showHistory);
$("live-btn").addEventListener("click", backToLive);
$("hist-from").addEventListener("change", updateCsvLink);
$("csv-link").addEventListener("click", async (ev) => {
  ev.preventDefault(); // fetched with the token in a header and saved from a Blob (no token in the URL)
  const id = app.selected;
  if (!id) return;
  const q = historyQuery();
  const name = `${id}-${q.run_id ? q.run_id : "telemetry"}.csv`;
  try {
    const res = await api.csv(id, q, name);
    $("hist-info").textContent = `CSV export: ${res.rows} samples saved as ${name}`;
  } catch (err) {
    $("hist-info").textContent = `CSV export: ${err.message}`;
    if (err instanceof ApiError && err.status === 401) {
      setTokenState("refused");
      $("token-box").open = true;
    }
  }
});
$("hist-run").addEventListener("change", () => {
  updateRangeInputs();
  updateCsvLink();
});
$("hist-run").addEventListener("focus", loadRuns); // the list grows while a run goes on
$("hist-to").addEventListener("change", updateCsvLink);
$("hist-from").value = toLocalInput(new Date(Date.now() - 5 * 60_000));
$("hist-to").value = toLocalInput(new Date(Date.now() + 60 * 60_000));

// ------------------------------------------------------------------ control token
// "ok" (the service accepted it for control), "refused", "unchecked", "none"
let tokenState = "none";
function setTokenState(state, note = "") {
  tokenState = state;
  const text = {
    ok: "accepted by the service for control",
    refused: "refused by the service: this token is wrong (a new demo prints new tokens)",
    unchecked: "saved in this browser; not checked yet (the service is not reachable)",
    recheck: "saved in this browser; the service reconnected, so the next control action checks it again",
    checking: "checking…",
    none: "not set: reading works, control needs the token",
  }[state] || state;
  $("token-state").textContent = note ? `${text} ${note}` : text;
  $("token-state").dataset.state = state;
  const chip = $("token-chip");
  chip.textContent = state === "refused" ? "wrong" : state === "ok" ? "ok" : state === "none" ? "not set" : "";
  chip.className = `chip ${state === "refused" ? "error" : state === "ok" ? "ok" : ""}`;
}

/**
 * Ask the service whether the stored token is good for control, without changing anything: a goal
 * with no coordinates is refused as malformed (422) when the token is good, and with 401 when not
 * (the token is checked before the body).
 */
async function checkToken() {
  if (!getToken()) {
    setTokenState("none");
    return;
  }
  setTokenState("checking");
  try {
    await api.probeControl(app.selected || "robot1");
    setTokenState("ok");
  } catch (err) {
    if (err instanceof ApiError && err.status === 401) setTokenState("refused");
    else if (err instanceof ApiError && err.status !== 403) setTokenState("ok");
    else setTokenState("unchecked");
  }
}

function useToken(token, why) {
  setToken(token);
  $("token-input").value = getToken();
  checkToken().then(() => {
    if (why && tokenState === "refused") $("token-box").open = true;
  });
  // the websocket's first message carries the token too: reconnect with the new one
  if (app.conn && app.conn.ws) {
    app.tokenReconnect = true;
    app.conn.ws.close(4000, "token changed");
  }
}

$("token-input").value = getToken();
$("token-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  useToken($("token-input").value.trim(), "form");
});
// a token passed in the URL fragment (#token=...) is stored and removed from the address bar; also
// when the link is pasted into a tab that is already open (hashchange)
function tokenFromHash() {
  if (!location.hash.startsWith("#token=")) return false;
  const token = decodeURIComponent(location.hash.slice(7));
  window.history.replaceState(null, "", location.pathname + location.search);
  useToken(token, "link");
  return true;
}
window.addEventListener("hashchange", tokenFromHash);
if (!tokenFromHash()) checkToken();

// a robot that stopped sending is marked as such (the data shown is then the last received)
setInterval(() => {
  const r = app.selected && app.robots.get(app.selected);
  const badge = $("nav-state");
  if (!r || r.lastReceipt == null) return;
  const age = (performance.now() - r.lastReceipt) / 1000;
  const stale = age > 3 && app.conn && app.conn.ws && app.conn.ws.readyState === WebSocket.OPEN;
  badge.classList.toggle("stale", stale);
  badge.title = stale ? `no telemetry from ${r.id} for ${age.toFixed(0)} s` : "navigator state";
  $("stale-info").textContent = stale ? `no telemetry from ${r.id} for ${age.toFixed(0)} s (robot offline?)` : "";
}, 1000);

setInterval(() => {
  const s = stats.summary();
  if (s.count) {
    $("perf-info").textContent = `receipt→draw p50 ${s.p50.toFixed(0)} ms, p95 ${s.p95.toFixed(0)} ms, max ${s.max.toFixed(0)} ms over ${s.count} frames`;
  }
}, 2000);

connect();

// @ts-check
// The page's one store: what the service told the page about each robot. It applies the websocket's
// messages (docs/service.md) and the replies of REST calls, and notifies the views of what changed;
// it touches no element of the page.
import { mapFrame } from "./mapgrid.js";
import { ROBOT_COLOURS } from "./palette.js";
import { PLOT_FIELDS } from "./plots.js";
import { RingBuffer } from "./ring.js";

// x_m/y_m/theta_rad: the robot's own (estimated) pose; x_true_m...: a simulated robot's true pose
const MAP_FIELDS = ["x_m", "y_m", "theta_rad", "x_r_m", "y_r_m", "x_true_m", "y_true_m"];
export const RING_FIELDS = [...new Set([...PLOT_FIELDS, ...MAP_FIELDS, "t_wall_s", "seq"])];
export const RING_CAPACITY = 50 * 150; // 2.5 min at 50 Hz: covers the longest window (2 min)
const MAX_EVENTS = 200;
const MAX_EVENT_KEYS = 400;

/** A telemetry sample: numbers by field name, plus the navigator's state. @typedef {Record<string, any>} Sample */
/** A robot event (`t_s` / `t_robot_s` robot time [s], `t_wall_s` wall clock [s]). @typedef {{kind: string, detail?: any,
 *  t_s?: number, t_robot_s?: number, t_wall_s?: number, source?: string}} RobotEvent */
/** A path: poses in the map frame [m, rad]. @typedef {{poses?: {x: number, y: number, theta?: number}[], kind?: string}} Path */
/** A Gains message: the controller, its values and (optional) the announced spec per gain.
 * @typedef {{controller_id?: string, values?: Record<string, any>, specs?: Record<string, GainSpec> | null,
 *   robot_id?: string}} Gains */
/**
 * What the robot announces about one gain (the wire's GainSpec).
 * @typedef {{name?: string, type?: "number"|"integer"|"string", unit?: string|null, description?: string,
 *   default?: any, minimum?: number|null, maximum?: number|null, exclusive_minimum?: boolean,
 *   exclusive_maximum?: boolean, choices?: string[]|null, paper?: any, symbol?: string|null}} GainSpec
 */
/** A robot row of the service (kind sim|real, source, online, last_seen_s). @typedef {Record<string, any>} RobotInfo */
/**
 * One change the store made, as the views hear of it.
 * @typedef {{kind: "robots"} | {kind: "selected", robot: RobotState} | {kind: "mode"}
 *   | {kind: "info", robot: RobotState} | {kind: "infos"}
 *   | {kind: "telemetry", robot: RobotState, receivedAt: number, restarted: boolean}
 *   | {kind: "snapshot", robot: RobotState} | {kind: "status", robot: RobotState}
 *   | {kind: "gains", robot: RobotState} | {kind: "specs", robot: RobotState}
 *   | {kind: "plan", robot: RobotState} | {kind: "scan", robot: RobotState}
 *   | {kind: "map", robot: RobotState} | {kind: "events", robot: RobotState}
 *   | {kind: "obstacles", robot: RobotState} | {kind: "trail"}
 *   | {kind: "error", message: string}} Change
 */

export class RobotState {
  /** @param {string} id */
  constructor(id) {
    this.id = id;
    this.ring = new RingBuffer(RING_FIELDS, RING_CAPACITY);
    /** @type {Record<string, any> | null} the robot's last status */
    this.status = null;
    /** @type {Gains | null} */
    this.gains = null;
    /** @type {{controller_id: string, specs: Record<string, GainSpec>} | null} last spec fetched (GET …/gains) */
    this.specs = null;
    /** @type {string | null} controller and values the spec was fetched for */
    this.specKey = null;
    /** @type {Record<string, any> | null} the decoded map */
    this.map = null;
    /** @type {string | null} the map's frame (size, resolution, origin): robots sharing it share the map */
    this.mapFrame = null;
    this.mapSeq = 0;
    /** @type {Path | null} */
    this.globalPath = null;
    /** @type {Path | null} */
    this.localPlan = null;
    /** @type {Record<string, any> | null} */
    this.scan = null;
    /** @type {import("./mapview.js").Obstacle[]} the world's obstacles */
    this.obstacles = [];
    this.obstaclesSeen = false; // a live obstacle list arrived (a stored one does not replace it)
    this.obstaclesFromStatus = false;
    /** @type {RobotInfo | null} robot row from the service (kind sim|real, source, online) */
    this.info = null;
    /** @type {RobotEvent[]} */
    this.events = [];
    this.eventKeys = new Set(); // recent event identities of the current run, for de-duplication (bounded)
    /** @type {number | null} robot time of the newest event applied [s] (a smaller one starts a new run) */
    this.lastEventT = null;
    this.eventsFetched = false;
    /** @type {Sample | null} */
    this.lastSample = null;
    /** @type {number | null} performance.now() of the last live sample [ms] */
    this.lastReceipt = null;
    /** @type {string[]} navigator states in the order seen (bounded) */
    this.stateLog = [];
    this.trailFrom = -Infinity; // robot time from which the map draws the trajectories ("clear trail") [s]
  }

  /** @param {string | null | undefined} state */
  noteState(state) {
    if (!state || this.stateLog[this.stateLog.length - 1] === state) return;
    this.stateLog.push(state);
    if (this.stateLog.length > 200) this.stateLog.shift();
  }
}

// ------------------------------------------------------------------ pure functions
/**
 * e_v = v - v_r and e_ω = ω - ω_r by the contract's definition: derived when a robot (an ESP32 posting
 * the short aliases) sends the velocities but not the errors.
 * @param {Sample} s
 * @returns {Sample}
 */
export function completeSample(s) {
  if (s.e_v_mps == null && typeof s.v_mps === "number" && typeof s.v_r_mps === "number") s.e_v_mps = s.v_mps - s.v_r_mps;
  if (s.e_omega_radps == null && typeof s.omega_radps === "number" && typeof s.omega_r_radps === "number") {
    s.e_omega_radps = s.omega_radps - s.omega_r_radps;
  }
  return s;
}

/** @param {RobotEvent} ev */
export function eventKey(ev) {
  return `${ev.t_s ?? ev.t_robot_s}|${ev.kind}|${JSON.stringify(ev.detail ?? {})}`;
}

/**
 * Robot time of an event [s], or null (an event of the service may carry only the wall clock).
 * @param {RobotEvent} ev
 * @returns {number | null}
 */
export function eventT(ev) {
  const t = ev.t_s ?? ev.t_robot_s;
  return typeof t === "number" && Number.isFinite(t) ? t : null;
}

/**
 * Whether an event belongs to a new run of the robot process: its clock went back (as in telemetry).
 * A simulated run repeats the last one's events at the same robot times with the same details, so an
 * event identity only holds within a run.
 * @param {RobotEvent} ev
 * @param {number | null} prevT
 */
export function startsRun(ev, prevT) {
  const t = eventT(ev);
  return t != null && prevT != null && t < prevT - 1.0;
}

/**
 * A map message as the map view draws it: `data_zlib_b64` (deflate, base64) inflated to `data`.
 * @param {Record<string, any> | null} m
 * @returns {Promise<Record<string, any> | null>}
 */
export async function decodeMap(m) {
  if (!m) return null;
  if (m.data || !m.data_zlib_b64) return m;
  const bin = Uint8Array.from(atob(m.data_zlib_b64), (c) => c.charCodeAt(0));
  const stream = new Blob([bin]).stream().pipeThrough(new DecompressionStream("deflate"));
  const buf = new Int8Array(await new Response(stream).arrayBuffer());
  return { ...m, data: buf };
}

// live messages carry their body under a key named after the type (docs/service.md):
// telemetry.sample, status.status, gains.gains, plan.path (+kind), scan.scan, map.map, event.event
/** @type {Record<string, string>} */
const BODY_KEY = { telemetry: "sample", status: "status", gains: "gains", plan: "path", scan: "scan", map: "map", event: "event" };

// ------------------------------------------------------------------ the store
export class Store {
  /**
   * @param {{onNewRobot?: (id: string) => void}} [opts] `onNewRobot`: a robot first heard of in a live
   *   message (not in the service's hello), so the connection subscribes to it
   */
  constructor({ onNewRobot } = {}) {
    /** @type {Map<string, RobotState>} */
    this.robots = new Map();
    /** @type {string | null} */
    this.selected = null;
    /** @type {"live" | "history"} */
    this.mode = "live";
    /** @type {Record<string, any>[]} the selected robot's runs (GET /api/robots/{id}/runs), for the history's run picker */
    this.runs = [];
    this.userPicked = false; // the user chose a robot in the selector (until then an online one is preferred)
    this.serverOffsetS = 0; // service clock minus the page's clock [s], from the hello message
    /** @type {import("./ws.js").Connection | null} */
    this.conn = null;
    this.opened = false; // the websocket was open once (a later open is a reconnect)
    this.tokenReconnect = false; // the websocket was closed to send a new token
    this.onNewRobot = onNewRobot || (() => {});
    /** @type {Set<(change: Change) => void>} */
    this.listeners = new Set();
  }

  /**
   * Hear of every change; returns the function that stops it.
   * @param {(change: Change) => void} fn
   */
  subscribe(fn) {
    this.listeners.add(fn);
    return () => this.listeners.delete(fn);
  }

  /** @param {Change} change */
  notify(change) {
    for (const fn of this.listeners) fn(change);
  }

  /** The selected robot's state, or null. */
  current() {
    return (this.selected && this.robots.get(this.selected)) || null;
  }

  /** @param {RobotState} r whether the views draw this robot's live data now */
  isShown(r) {
    return r.id === this.selected && this.mode === "live";
  }

  /**
   * The robot's state, created (and announced) on first use.
   * @param {string} id
   */
  robot(id) {
    let r = this.robots.get(id);
    if (!r) {
      r = new RobotState(id);
      this.robots.set(id, r);
      this.notify({ kind: "robots" });
    }
    return r;
  }

  /** @param {string} id show this robot */
  select(id) {
    this.selected = id;
    this.notify({ kind: "selected", robot: this.robot(id) });
  }

  /** @param {"live" | "history"} mode */
  setMode(mode) {
    if (mode === this.mode) return;
    this.mode = mode;
    this.notify({ kind: "mode" });
  }

  /** Colour of a robot that is not the selected one (stable: by its place in the sorted ids). @param {string} id */
  robotColour(id) {
    const ids = [...this.robots.keys()].sort();
    return ROBOT_COLOURS[Math.max(0, ids.indexOf(id)) % ROBOT_COLOURS.length];
  }

  /**
   * The robots drawn beside the selected one: those whose map has the selected robot's frame (same size,
   * resolution and origin), so their coordinates mean the same place. A robot without a map (an ESP32
   * posting over HTTP) has a frame of its own and is left off every other robot's map.
   */
  otherRobots() {
    /** @type {{id: string, colour: string, ring: RingBuffer, trailFrom: number,
     *   pose: {x: number, y: number, theta: number}}[]} */
    const out = [];
    const sel = this.current();
    const frame = sel ? sel.mapFrame : null;
    if (!frame) return out;
    for (const o of this.robots.values()) {
      if (o.id === this.selected || o.mapFrame !== frame) continue;
      const s = o.lastSample;
      if (!s || s.x_m == null) continue;
      out.push({ id: o.id, colour: this.robotColour(o.id), ring: o.ring, trailFrom: o.trailFrom,
        pose: { x: s.x_m, y: s.y_m, theta: s.theta_rad || 0 } });
    }
    return out;
  }

  /** Every robot's drawn trajectory starts again from now (the plots keep their data). */
  clearTrails() {
    for (const r of this.robots.values()) r.trailFrom = r.ring.length ? r.ring.last("t_robot_s") : -Infinity;
    this.notify({ kind: "trail" });
  }

  // ---------------------------------------------------------------- applying what the service sent
  /**
   * One websocket message (already parsed).
   * @param {Record<string, any>} msg
   * @param {number} receivedAt performance.now() at receipt [ms]
   */
  apply(msg, receivedAt) {
    const type = msg.type;
    if (type === "snapshot") return this.applySnapshot(msg, receivedAt);
    if (type === "hello" && typeof msg.server_time_s === "number") {
      this.serverOffsetS = msg.server_time_s - Date.now() / 1000; // service clock minus the page's [s]
    }
    if (type === "hello" || type === "robot") {
      const list = type === "hello" ? msg.robots || [] : [msg.robot];
      for (const info of list) this.applyInfo(info, type === "robot");
      this.notify({ kind: "infos" }); // the service's list of robots (and whether each is online) is in
      return;
    }
    if (type === "subscribed" || type === "pong" || type === "dropped") return;
    if (type === "error") {
      this.notify({ kind: "error", message: String(msg.message) });
      return;
    }
    const body = msg[BODY_KEY[type]];
    const id = msg.robot_id;
    if (!id || body === undefined) return;
    const known = this.robots.has(id);
    const r = this.robot(id);
    if (!known) this.onNewRobot(id);
    switch (type) {
      case "telemetry":
        this.applyTelemetry(r, body, receivedAt);
        break;
      case "status":
        this.applyStatus(r, body);
        break;
      case "gains":
        this.applyGains(r, body);
        break;
      case "plan":
        this.applyPlan(r, body, msg.kind);
        break;
      case "scan":
        r.scan = body;
        this.notify({ kind: "scan", robot: r });
        break;
      case "map":
        this.applyMap(r, body);
        break;
      case "event":
        this.applyEvents(r, [body]);
        break;
      default:
        break;
    }
  }

  /**
   * A robot row of the service (hello, robot message, GET /api/robots).
   * @param {RobotInfo | string | null} info
   * @param {boolean} announce a robot new to the page is subscribed to
   */
  applyInfo(info, announce) {
    const id = typeof info === "string" ? info : info && info.robot_id;
    if (!id) return;
    if (!this.robots.has(id)) {
      this.robot(id);
      if (announce) this.onNewRobot(id);
    }
    if (typeof info === "string") return;
    const r = this.robot(id);
    r.info = info;
    this.notify({ kind: "info", robot: r });
  }

  /**
   * @param {RobotState} r
   * @param {Sample} sample
   * @param {number} receivedAt
   */
  applyTelemetry(r, sample, receivedAt) {
    if (!sample || typeof sample.t_robot_s !== "number") return;
    completeSample(sample);
    let restarted = false;
    if (r.ring.length && sample.t_robot_s < r.ring.lastT - 1.0) {
      // the robot restarted (its clock went back): start a fresh run
      r.ring.clear();
      restarted = true;
    }
    if (sample.t_robot_s <= r.ring.lastT) return; // duplicate (snapshot overlap)
    r.ring.push(sample);
    r.ring.lastT = sample.t_robot_s;
    r.lastSample = sample;
    r.lastReceipt = receivedAt;
    r.noteState(sample.nav_state);
    this.notify({ kind: "telemetry", robot: r, receivedAt, restarted });
  }

  /**
   * @param {RobotState} r
   * @param {Record<string, any>} st
   */
  applyStatus(r, st) {
    if (!st) return;
    r.status = st;
    // the world's current obstacles, when the robot's state carries them (a reload then shows them all)
    if (Array.isArray(st.obstacles)) {
      r.obstacles = st.obstacles;
      r.obstaclesFromStatus = true;
    }
    this.applyEvents(r, st.events, typeof st.t_wall_s === "number" ? st.t_wall_s : null);
    for (const ev of st.events || []) {
      if (ev.kind === "nav_state" && ev.detail) r.noteState(ev.detail.to ?? ev.detail.state);
    }
    r.noteState(st.nav_state);
    this.notify({ kind: "status", robot: r });
  }

  /**
   * @param {RobotState} r
   * @param {Gains} g
   */
  applyGains(r, g) {
    if (!g) return;
    r.gains = g;
    this.notify({ kind: "gains", robot: r });
  }

  /**
   * The gain specification fetched for a controller (`GET …/gains`).
   * @param {RobotState} r
   * @param {string} controllerId
   * @param {Record<string, GainSpec>} specs
   */
  applySpecs(r, controllerId, specs) {
    r.specs = { controller_id: controllerId, specs };
    this.notify({ kind: "specs", robot: r });
  }

  /**
   * The gains with the specification announced for the same controller: the message's own, else the
   * one last fetched (the websocket's gains messages carry none).
   * @param {RobotState} r
   * @param {Gains} g
   * @returns {Gains}
   */
  gainsWithSpecs(r, g) {
    if (!g || g.specs || !r.specs || r.specs.controller_id !== g.controller_id) return g;
    return { ...g, specs: r.specs.specs };
  }

  /**
   * @param {RobotState} r
   * @param {Path} p
   * @param {string} [kind] "global" | "local"
   */
  applyPlan(r, p, kind) {
    if (!p) return;
    if ((p.kind || kind) === "local") r.localPlan = p;
    else r.globalPath = p;
    this.notify({ kind: "plan", robot: r });
  }

  /**
   * Maps decode asynchronously: one that finishes after a newer one arrived is dropped.
   * @param {RobotState} r
   * @param {Record<string, any>} m
   */
  async applyMap(r, m) {
    const seq = (r.mapSeq += 1);
    const decoded = await decodeMap(m);
    if (seq !== r.mapSeq) return;
    r.map = decoded;
    r.mapFrame = mapFrame(decoded);
    this.notify({ kind: "map", robot: r });
  }

  /**
   * Live events (a status message's or an event message's), de-duplicated within a run.
   * @param {RobotState} r
   * @param {RobotEvent[] | undefined} events
   * @param {number | null} [wallS] the wall clock of the status message that carried them [s] (its events
   *   have none of their own; the event list places the service's records beside them by it)
   */
  applyEvents(r, events, wallS = null) {
    let added = 0;
    for (let ev of events || []) {
      if (!ev || typeof ev !== "object") continue;
      if (wallS !== null && ev.t_wall_s == null) ev = { ...ev, t_wall_s: wallS, source: ev.source ?? "robot" };
      // the same robot event can arrive inside a status message and as a separate event message
      const key = eventKey(ev);
      if (r.eventKeys.has(key)) continue;
      if (startsRun(ev, r.lastEventT)) r.eventKeys.clear(); // a new run: the last one's identities do not apply
      if (eventT(ev) != null) r.lastEventT = eventT(ev);
      r.eventKeys.add(key);
      if (r.eventKeys.size > MAX_EVENT_KEYS) r.eventKeys.delete(r.eventKeys.values().next().value);
      added += 1;
      r.events.push(ev);
      if (r.events.length > MAX_EVENTS) r.events.shift();
      if (ev.kind === "obstacles" && ev.detail && Array.isArray(ev.detail.obstacles)) {
        r.obstacles = ev.detail.obstacles;
        r.obstaclesSeen = true;
      }
    }
    if (added) this.notify({ kind: "events", robot: r });
  }

  /**
   * The robot's stored events (oldest first, GET …/events) before the live ones.
   * @param {RobotState} r
   * @param {RobotEvent[]} stored
   */
  applyStoredEvents(r, stored) {
    stored = stored.filter((ev) => ev && typeof ev === "object");
    // the stored rows are distinct; only those of the newest run can also have arrived live since the
    // page opened (an earlier run repeats the same events at the same robot times)
    let lastRun = 0; // index of the newest run's first stored event
    /** @type {number | null} */
    let prevT = null;
    stored.forEach((ev, i) => {
      if (startsRun(ev, prevT)) lastRun = i;
      if (eventT(ev) != null) prevT = eventT(ev);
    });
    const live = new Set(r.events.map(eventKey));
    const older = stored.filter((ev, i) => i < lastRun || !live.has(eventKey(ev)));
    for (const ev of stored.slice(lastRun)) r.eventKeys.add(eventKey(ev)); // later live copies are skipped
    if (!older.length) return;
    r.events = [...older, ...r.events].slice(-MAX_EVENTS);
    for (const ev of older) {
      if (ev.kind === "obstacles" && ev.detail && Array.isArray(ev.detail.obstacles) && !r.obstaclesFromStatus &&
          !r.obstaclesSeen) {
        r.obstacles = ev.detail.obstacles; // the newest list stored (replaced by any live one)
      }
    }
    this.notify({ kind: "events", robot: r });
  }

  /**
   * The world's obstacles as a command's reply gives them.
   * @param {string} id
   * @param {import("./mapview.js").Obstacle[]} obstacles
   */
  applyObstacles(id, obstacles) {
    const r = this.robots.get(id);
    if (!r) return;
    r.obstacles = obstacles;
    r.obstaclesSeen = true;
    this.notify({ kind: "obstacles", robot: r });
  }

  /**
   * A snapshot: what the service holds of a robot (row, map, plans, gains, scan, status, recent telemetry).
   * @param {Record<string, any>} msg
   * @param {number} receivedAt
   */
  applySnapshot(msg, receivedAt) {
    const id = msg.robot_id;
    if (!id) return;
    const r = this.robot(id);
    if (msg.robot) {
      r.info = msg.robot;
      this.notify({ kind: "info", robot: r });
    }
    if (msg.map) this.applyMap(r, msg.map);
    const plans = msg.plans || {};
    if (plans.global) this.applyPlan(r, plans.global, "global");
    if (plans.local) this.applyPlan(r, plans.local, "local");
    if (msg.gains) this.applyGains(r, msg.gains);
    if (msg.scan) r.scan = msg.scan;
    if (msg.status) this.applyStatus(r, msg.status);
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
      const nowS = Date.now() / 1000 + this.serverOffsetS;
      r.lastReceipt = receivedAt - (seen == null ? 0 : Math.max(0, nowS - seen)) * 1000;
    }
    this.notify({ kind: "snapshot", robot: r });
  }
}

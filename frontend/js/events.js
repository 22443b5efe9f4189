// @ts-check
// The events view: the selected robot's recent events in plain language, newest first, periodic
// replans collapsed, filterable by kind; the robot's stored events are fetched once before the live ones.
import { api } from "./api.js";
import { $ } from "./dom.js";
import { fmtDetail, fmtNum } from "./format.js";

/** @typedef {import("./state.js").RobotEvent} RobotEvent */

/** @param {any} x @param {any} y */
const xy = (x, y) => `(${fmtNum(Number(x), 3)}, ${fmtNum(Number(y), 3)}) m`;
/** @param {any} v */
const m = (v) => `${fmtNum(Number(v), 3)} m`;
/** @type {Record<string, string>} the kinds as the filter lists them */
export const KIND_LABEL = {
  nav_state: "navigator", global_plan: "global plan", replan_failed: "replan failed", path_blocked: "path blocked",
  approach: "approach", local_plan_failed: "local planner", local_plan_fallback: "local planner",
  no_progress: "no progress", gains: "gains", gains_changed: "gains", controller: "controller",
  controller_switched: "controller", obstacle_added: "obstacle", obstacle_moved: "obstacle",
  obstacle_removed: "obstacle", obstacle_appeared: "obstacle", obstacles: "obstacles", goal: "goal",
  cancel: "goal", command: "command", command_refused: "command", command_failed: "command",
  command_queued: "command", command_delivered: "command", command_acknowledged: "command",
  command_expired: "command", capabilities: "capabilities",
  invalid_message: "invalid message", fault: "fault", run_started: "run", restarted: "restart",
  localization_lost: "localisation", localization_recovered: "localisation",
  mission_started: "mission", waypoint_reached: "mission", mission_lap: "mission", mission_completed: "mission",
  mission_cancelled: "mission", mission_failed: "mission",
};

/**
 * A plain-language line for an event (the raw detail is shown on demand).
 * @param {RobotEvent} ev
 * @returns {string}
 */
export function eventText(ev) {
  const d = ev.detail && typeof ev.detail === "object" ? ev.detail : {};
  const str = (/** @type {any} */ v) => (v === undefined || v === null ? "" : String(v));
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
    case "command_queued":
      return `${str(d.kind) || "command"} ${str(d.command_id)} queued for the robot`;
    case "command_delivered":
      return `${str(d.kind) || "command"} ${str(d.command_id)} delivered to the robot`;
    case "command_acknowledged":
      return d.accepted === false
        ? `${str(d.kind) || "command"} ${str(d.command_id)} refused by the robot${d.reason ? `: ${fmtDetail(d.reason)}` : ""}`
        : `${str(d.kind) || "command"} ${str(d.command_id)} acknowledged by the robot`;
    case "command_expired":
      return `${str(d.kind) || "command"} ${str(d.command_id)} expired: the robot did not acknowledge it in time`;
    case "capabilities":
      return `the robot says it takes: ${Array.isArray(d.can) ? d.can.join(", ") : "?"}`;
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
    case "mission_started":
      return `mission ${str(d.mission_id)} started: ${str(d.count)} waypoint${d.count === 1 ? "" : "s"}${d.loop ? ", looping" : ""}`;
    case "waypoint_reached":
      return `waypoint ${Number(d.index) + 1} reached at ${xy(d.x_m, d.y_m)}${d.lap ? ` (lap ${Number(d.lap) + 1})` : ""}` +
        `${d.wait_s ? `, waiting ${Number(d.wait_s)} s` : ""}`;
    case "mission_lap":
      return `mission ${str(d.mission_id)}: lap ${Number(d.lap) + 1} starts at waypoint 1`;
    case "mission_completed":
      return `mission ${str(d.mission_id)} completed`;
    case "mission_cancelled":
      return `mission ${str(d.mission_id)} cancelled at waypoint ${Number(d.index) + 1}${d.reason && d.reason !== "cancelled" ? ` (${fmtDetail(d.reason)})` : ""}`;
    case "mission_failed":
      return `mission ${str(d.mission_id)} failed${d.reason ? `: ${fmtDetail(d.reason)}` : ""}`;
    default: {
      const text = fmtDetail(d);
      return text || "(no details)";
    }
  }
}

/** Periodic replans in a row are one line with a count (they would push everything else out). @param {RobotEvent} ev */
function isPeriodic(ev) {
  return ev.kind === "global_plan" && ev.detail && ev.detail.reason === "periodic";
}

/** the robot's own event that reports an accepted command (the service's record of it is then left out)
 * @type {Record<string, string[]>} */
const COMMAND_ECHO = {
  "cmd/goal": ["goal", "mission"], "cmd/cancel": ["cancel"], "cmd/gains": ["gains_changed", "gains"],
  "cmd/controller": ["controller_switched", "controller"],
  "cmd/obstacle": ["obstacle_added", "obstacle_moved", "obstacle_removed", "obstacles"],
};
/** @param {any} d @param {string} a @param {string} b */
const transition = (d, a, b) => `${(d && (d[a] ?? d.previous)) || ""}>${(d && (d[b] ?? d.state)) || ""}`;

/**
 * One entry per event, on one time base. The same happening can reach the page twice: a navigator
 * transition the robot reports and the service also inferred from its status (`from`/`to`; recordings
 * stored before the service kept one entry per transition), and a
 * command the service records on the wall clock while the robot reports what it did in robot time.
 * The service's copy is left out where the robot's own event says it; a service event without robot
 * time gets one from the wall-clock offset of the robot's events around it (`t_est_s`).
 * @param {RobotEvent[]} events oldest first
 * @returns {RobotEvent[]} oldest first
 */
export function mergeEvents(events) {
  const robotNav = [];
  const robotByWall = [];
  for (const ev of events) {
    if (ev.source === "service") continue;
    if (ev.kind === "nav_state") robotNav.push(ev);
    if (typeof ev.t_wall_s === "number") robotByWall.push(ev);
  }
  /** @type {RobotEvent[]} */
  const out = [];
  for (let i = 0; i < events.length; i++) {
    const ev = events[i];
    if (ev.source === "service" && ev.kind === "nav_state") {
      const key = transition(ev.detail, "from", "to");
      const t = ev.t_s ?? ev.t_robot_s;
      const echo = robotNav.some((r) => transition(r.detail, "previous", "state") === key &&
        (t == null || Math.abs(Number(r.t_s ?? r.t_robot_s) - Number(t)) <= 1.0));
      if (echo) continue;
    }
    if (ev.source === "service" && ev.kind === "command" && ev.detail && typeof ev.t_wall_s === "number") {
      const kinds = COMMAND_ECHO[String(ev.detail.command)] || [];
      const tw = ev.t_wall_s;
      if (robotByWall.some((r) => kinds.includes(r.kind) && Math.abs(Number(r.t_wall_s) - tw) <= 3.0)) continue;
    }
    // a refusal the robot reports itself (same command, same reason) is listed once, in robot time
    if (ev.source === "service" && ev.kind === "command_refused" && ev.detail && typeof ev.t_wall_s === "number") {
      const tw = ev.t_wall_s;
      const d = ev.detail;
      if (robotByWall.some((r) => r.kind === "command_refused" && r.detail && r.detail.command === d.command &&
        r.detail.reason === d.reason && Math.abs(Number(r.t_wall_s) - tw) <= 3.0)) continue;
    }
    if ((ev.t_s ?? ev.t_robot_s) == null && typeof ev.t_wall_s === "number" && robotByWall.length) {
      // the robot's event nearest in wall-clock time gives the offset between the two clocks
      let best = null;
      for (const r of robotByWall) {
        if ((r.t_s ?? r.t_robot_s) == null) continue;
        if (!best || Math.abs(r.t_wall_s - ev.t_wall_s) < Math.abs(best.t_wall_s - ev.t_wall_s)) best = r;
      }
      if (best && Math.abs(best.t_wall_s - ev.t_wall_s) < 600) {
        const est = Number(best.t_s ?? best.t_robot_s) + (ev.t_wall_s - best.t_wall_s);
        out.push(/** @type {RobotEvent} */ ({ ...ev, t_est_s: Math.max(0, est) }));
        continue;
      }
    }
    out.push(ev);
  }
  return out;
}

/**
 * The lines to show: newest first, periodic replans collapsed, filtered by kind; at most `max`.
 * @param {RobotEvent[]} events oldest first
 * @param {string} filter a kind label, or "" for all
 * @param {number} [max]
 * @returns {{ev: RobotEvent, count: number, first: RobotEvent}[]}
 */
export function eventLines(events, filter, max = 40) {
  /** @type {{ev: RobotEvent, count: number, first: RobotEvent}[]} */
  const lines = [];
  events = mergeEvents(events);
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

export class EventsView {
  /** @param {import("./state.js").Store} store */
  constructor(store) {
    this.store = store;
    /** @type {Set<string>} kinds seen so far (as plain labels) */
    this.kinds = new Set();
    store.subscribe((c) => {
      if (c.kind === "events") this.render(c.robot);
      else if (c.kind === "selected") {
        this.render(c.robot);
        this.loadPast(c.robot);
      } else if (c.kind === "info" && c.robot.id === store.selected) {
        this.loadPast(c.robot); // a robot selected before the service described it gets its stored events now
      }
    });
    $("events-filter").addEventListener("change", () => {
      const r = store.current();
      if (r) this.render(r);
    });
  }

  /** @param {import("./state.js").RobotState} r */
  render(r) {
    if (r.id !== this.store.selected) return;
    const ol = $("events");
    const sel = $("events-filter");
    // the filter lists the kinds seen so far (as plain labels)
    for (const ev of r.events) {
      const label = KIND_LABEL[ev.kind] || ev.kind;
      if (!this.kinds.has(label)) {
        this.kinds.add(label);
        const opts = [...this.kinds].sort();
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
        // robot time throughout; a service event is placed on it from the wall clock (≈), the clock time in its tooltip
        const tr = ev.t_s ?? ev.t_robot_s;
        const est = /** @type {any} */ (ev).t_est_s;
        t.textContent = tr != null ? `${fmtNum(Number(tr), 4)} s` : est != null ? `≈${fmtNum(Number(est), 4)} s` :
          ev.t_wall_s ? new Date(ev.t_wall_s * 1000).toLocaleTimeString() : "service";
        if (ev.t_wall_s) t.title = `received ${new Date(ev.t_wall_s * 1000).toLocaleString()}`;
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

  /**
   * Once per robot the service knows: its stored events of the last 15 minutes, before the live ones.
   * @param {import("./state.js").RobotState} r
   */
  async loadPast(r) {
    if (r.eventsFetched || !r.info) return;
    r.eventsFetched = true;
    try {
      const res = await api.events(r.id, { start_s: (Date.now() / 1000 - 900).toFixed(3), limit: "200" });
      this.store.applyStoredEvents(r, (res && res.events) || []); // oldest first
    } catch {
      /* no stored events (or the service is restarting): the live ones still come */
    }
  }
}

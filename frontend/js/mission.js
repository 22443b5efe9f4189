// @ts-check
// The mission panel: several goals driven in order. Waypoints are set on the map (the "mission" mode: a
// click adds one, a drag sets its heading) or edited as rows (x, y, heading, wait); with "loop" the robot
// patrols them until cancelled. Send posts them as one command; the map draws the draft, or the robot's
// mission once it runs, numbered, with the waypoint the robot is on highlighted.
import { api } from "./api.js";
import { $, feedback } from "./dom.js";

/** One waypoint as the service takes it. @typedef {{x_m: number, y_m: number, theta_rad?: number | null, wait_s?: number}} Waypoint */
/** A waypoint as the map draws it. @typedef {{x: number, y: number, theta?: number | null}} MapWaypoint */

/** the most waypoints a mission holds (the service's MissionCommand) */
export const MAX_WAYPOINTS = 100;

/**
 * The mission command of edited rows, or the first problem found (row numbers from 1).
 * @param {{x: string, y: string, theta: string, wait: string}[]} rows the rows' texts
 * @param {boolean} loop
 * @returns {{body: {waypoints: Waypoint[], loop: boolean}} | {error: string}}
 */
export function missionBody(rows, loop) {
  if (!rows.length) return { error: "no waypoints yet: click on the map in mission mode, or add a row" };
  if (rows.length > MAX_WAYPOINTS) return { error: `at most ${MAX_WAYPOINTS} waypoints, got ${rows.length}` };
  if (loop && rows.length < 2) return { error: "a looping mission needs at least 2 waypoints" };
  /** @type {Waypoint[]} */
  const waypoints = [];
  for (const [i, r] of rows.entries()) {
    const num = (/** @type {string} */ s) => (s.trim() === "" ? NaN : Number(s));
    const x = num(r.x);
    const y = num(r.y);
    if (!Number.isFinite(x) || !Number.isFinite(y)) return { error: `waypoint ${i + 1}: x and y must be numbers [m]` };
    /** @type {Waypoint} */
    const w = { x_m: x, y_m: y };
    if (r.theta.trim() !== "") {
      const th = Number(r.theta);
      if (!Number.isFinite(th) || Math.abs(th) > 2 * Math.PI) {
        return { error: `waypoint ${i + 1}: heading must be a number of radians within ±2π, or empty for any` };
      }
      w.theta_rad = th;
    }
    if (r.wait.trim() !== "") {
      const wait = Number(r.wait);
      if (!Number.isFinite(wait) || wait < 0 || wait > 3600) return { error: `waypoint ${i + 1}: wait must be 0 to 3600 s` };
      w.wait_s = wait;
    }
    waypoints.push(w);
  }
  return { body: { waypoints, loop } };
}

/**
 * Draw waypoints numbered in order, joined by a thin line; `current` (an index) is highlighted.
 * @param {CanvasRenderingContext2D} ctx
 * @param {(x: number, y: number) => number[]} toCanvas world [m] -> canvas [px]
 * @param {MapWaypoint[]} wps
 * @param {number | null} current the waypoint the robot is on, or null (a draft)
 */
export function drawWaypoints(ctx, toCanvas, wps, current) {
  if (!wps.length) return;
  const pts = wps.map((w) => toCanvas(w.x, w.y));
  ctx.save();
  ctx.strokeStyle = "#6A3D9A";
  ctx.lineWidth = 1.5;
  ctx.setLineDash([4, 4]);
  ctx.beginPath();
  pts.forEach(([px, py], i) => (i ? ctx.lineTo(px, py) : ctx.moveTo(px, py)));
  ctx.stroke();
  ctx.setLineDash([]);
  ctx.font = "bold 11px system-ui, sans-serif";
  ctx.textAlign = "center";
  ctx.textBaseline = "middle";
  wps.forEach((w, i) => {
    const [px, py] = pts[i];
    const on = i === current;
    const r = on ? 10 : 8;
    if (w.theta != null) {
      ctx.strokeStyle = "#6A3D9A";
      ctx.lineWidth = 2;
      ctx.beginPath();
      ctx.moveTo(px, py);
      ctx.lineTo(px + (r + 8) * Math.cos(w.theta), py - (r + 8) * Math.sin(w.theta));
      ctx.stroke();
    }
    ctx.fillStyle = on ? "#6A3D9A" : "#fff";
    ctx.strokeStyle = "#6A3D9A";
    ctx.lineWidth = on ? 3 : 2;
    ctx.beginPath();
    ctx.arc(px, py, r, 0, 2 * Math.PI);
    ctx.fill();
    ctx.stroke();
    ctx.fillStyle = on ? "#fff" : "#6A3D9A";
    ctx.fillText(String(i + 1), px, py + 0.5);
  });
  ctx.restore();
}

/** @param {Record<string, any> | null | undefined} m a status's mission @returns {boolean} */
const running = (m) => !!m && (m.phase === "driving" || m.phase === "waiting");

/**
 * The line saying what the robot's mission does.
 * @param {Record<string, any> | null | undefined} m a status's mission (protocol MissionState)
 * @returns {string}
 */
export function missionText(m) {
  if (!m) return "";
  const at = `waypoint ${m.index + 1} of ${m.count}${m.loop ? `, lap ${m.lap + 1}` : ""}`;
  switch (m.phase) {
    case "driving":
      return `mission ${m.mission_id}: driving to ${at}`;
    case "waiting": {
      const w = m.waypoints && m.waypoints[m.index];
      return `mission ${m.mission_id}: waiting at ${at}${w && w.wait_s ? ` (${w.wait_s} s)` : ""}`;
    }
    case "completed":
      return `mission ${m.mission_id} completed (${m.count} waypoints)`;
    default:
      return `mission ${m.mission_id} ${m.phase} at ${at}${m.reason ? `: ${m.reason}` : ""}`;
  }
}

export class MissionPanel {
  /**
   * @param {import("./state.js").Store} store
   * @param {import("./commands.js").Commands} commands
   * @param {import("./mapview.js").MapView} view the map the waypoints are set on and drawn
   */
  constructor(store, commands, view) {
    this.store = store;
    this.commands = commands;
    this.view = view;
    this.tbody = $("mission-rows");
    view.h.onWaypoint = (x, y, theta) => this.add(x, y, theta);
    $("mission-add").addEventListener("click", () => this.add(null, null, null));
    $("mission-clear").addEventListener("click", () => {
      this.tbody.replaceChildren();
      this.changed();
    });
    $("mission-form").addEventListener("submit", (/** @type {Event} */ ev) => {
      ev.preventDefault();
      this.send();
    });
    $("mission-cancel").addEventListener("click", () => this.commands.run("cancel mission", (id) => api.cancel(id), "mission-feedback"));
    this.tbody.addEventListener("input", () => this.changed());
    this.tbody.addEventListener("click", (/** @type {MouseEvent} */ ev) => {
      const btn = /** @type {HTMLElement} */ (ev.target).closest("button.mission-del");
      if (btn) {
        btn.closest("tr")?.remove();
        this.changed();
      }
    });
    for (const input of document.querySelectorAll('input[name="map-mode"]')) {
      input.addEventListener("change", () => {
        if (/** @type {HTMLInputElement} */ (input).checked && /** @type {HTMLInputElement} */ (input).value === "mission") {
          /** @type {HTMLDetailsElement} */ ($("mission-box")).open = true;
        }
      });
    }
    store.subscribe((c) => {
      if ((c.kind === "status" || c.kind === "selected" || c.kind === "snapshot") && c.robot.id === store.selected) this.show();
    });
    this.changed();
  }

  /** The rows' texts. @returns {{x: string, y: string, theta: string, wait: string}[]} */
  rows() {
    return [...this.tbody.querySelectorAll("tr")].map((tr) => {
      const val = (/** @type {string} */ cls) => /** @type {HTMLInputElement} */ (tr.querySelector(`input.${cls}`)).value;
      return { x: val("wp-x"), y: val("wp-y"), theta: val("wp-theta"), wait: val("wp-wait") };
    });
  }

  /**
   * Add a waypoint row (from a map click: its position and heading; from the button: empty).
   * @param {number | null} x @param {number | null} y @param {number | null} theta
   */
  add(x, y, theta) {
    if (this.tbody.children.length >= MAX_WAYPOINTS) {
      feedback("mission-feedback", `a mission holds at most ${MAX_WAYPOINTS} waypoints`, "error");
      return;
    }
    const n = this.tbody.children.length + 1;
    const tr = document.createElement("tr");
    const cell = (/** @type {string} */ cls, /** @type {string} */ label, /** @type {string} */ value, /** @type {string} */ placeholder) => {
      const td = document.createElement("td");
      const input = document.createElement("input");
      input.type = "number";
      input.step = "any";
      input.className = cls;
      input.value = value;
      input.placeholder = placeholder;
      input.setAttribute("aria-label", `waypoint ${n} ${label}`);
      td.append(input);
      return td;
    };
    const num = document.createElement("th");
    num.scope = "row";
    num.textContent = String(n);
    const del = document.createElement("td");
    const btn = document.createElement("button");
    btn.type = "button";
    btn.className = "mission-del";
    btn.textContent = "×";
    btn.title = "remove this waypoint";
    btn.setAttribute("aria-label", `remove waypoint ${n}`);
    del.append(btn);
    tr.append(num, cell("wp-x", "x [m]", x == null ? "" : x.toFixed(2), ""), cell("wp-y", "y [m]", y == null ? "" : y.toFixed(2), ""),
      cell("wp-theta", "heading [rad]", theta == null ? "" : theta.toFixed(2), "any"), cell("wp-wait", "wait [s]", "", "0"), del);
    this.tbody.append(tr);
    /** @type {HTMLDetailsElement} */ ($("mission-box")).open = true;
    this.changed();
  }

  /** The rows changed: renumber them and redraw the draft. */
  changed() {
    [...this.tbody.querySelectorAll("tr")].forEach((tr, i) => {
      const th = tr.querySelector("th");
      if (th) th.textContent = String(i + 1);
    });
    $("mission-count").textContent = this.tbody.children.length ? `${this.tbody.children.length} waypoints` : "";
    this.show();
  }

  /** The draft's waypoints that can be drawn (rows with numbers in x and y). @returns {MapWaypoint[]} */
  draft() {
    /** @type {MapWaypoint[]} */
    const out = [];
    for (const r of this.rows()) {
      const x = Number(r.x);
      const y = Number(r.y);
      if (r.x.trim() === "" || r.y.trim() === "" || !Number.isFinite(x) || !Number.isFinite(y)) continue;
      const th = r.theta.trim() === "" ? null : Number(r.theta);
      out.push({ x, y, theta: th != null && Number.isFinite(th) ? th : null });
    }
    return out;
  }

  /** Draw the robot's running mission (current waypoint highlighted), else the draft; say what it does. */
  show() {
    const r = this.store.current();
    const m = r && r.status ? r.status.mission : null;
    const state = $("mission-state");
    state.textContent = missionText(m);
    const wrap = $("map-wrap");
    if (running(m) && Array.isArray(m.waypoints) && m.waypoints.length) {
      const wps = m.waypoints.map((/** @type {Waypoint} */ w) => ({ x: w.x_m, y: w.y_m, theta: w.theta_rad }));
      wrap.dataset.missionIndex = String(m.index);
      this.view.update({ waypoints: wps, waypointIndex: m.index });
    } else {
      wrap.dataset.missionIndex = "";
      this.view.update({ waypoints: this.draft(), waypointIndex: null });
    }
  }

  /** Send the rows as one mission to the selected robot. */
  async send() {
    const made = missionBody(this.rows(), /** @type {HTMLInputElement} */ ($("mission-loop")).checked);
    if ("error" in made) {
      feedback("mission-feedback", made.error, "error");
      return null;
    }
    const n = made.body.waypoints.length;
    return this.commands.run(`mission of ${n} waypoint${n === 1 ? "" : "s"}${made.body.loop ? " (loop)" : ""}`,
      (id) => api.setMission(id, made.body), "mission-feedback");
  }
}

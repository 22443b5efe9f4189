// @ts-check
// What the user should not miss, wherever the page is scrolled: the selected robot's distance to its
// goal (and its arrival) in the top bar, and a transient notice (toast) when a robot arrives, faults
// or goes silent (and when it is back).
import { $ } from "./dom.js";
import { fmtNum } from "./format.js";
import { frameClock } from "./frameclock.js";

/** how long a notice stays [ms] */
export const TOAST_MS = 6000;
/** a robot silent for this long while the connection is open is said to be offline [s] */
const OFFLINE_S = 3;

export class NoticesView {
  /** @param {import("./state.js").Store} store */
  constructor(store) {
    this.store = store;
    /** @type {Map<string, string>} last navigator state seen live, per robot */
    this.state = new Map();
    /** @type {Set<string>} robots said to be offline (until they send again) */
    this.offline = new Set();
    /** @type {{kind: string, text: string}[]} every notice shown (newest last) */
    this.shown = [];
    this.goalText = "";
    this._showGoal = () => this.showGoal();
    store.subscribe((c) => {
      switch (c.kind) {
        case "status":
        case "snapshot":
          this.noteState(c.robot, c.kind === "snapshot");
          if (c.robot.id === store.selected) this.showGoal();
          break;
        case "telemetry":
          if (this.offline.delete(c.robot.id)) this.toast("online", `${c.robot.id} is sending again`);
          // the distance changes with every sample: shown in the page's next frame, with the plots
          if (c.robot.id === store.selected) frameClock.request(this._showGoal);
          break;
        case "selected":
          this.showGoal();
          break;
        default:
          break;
      }
    });
    setInterval(() => this.checkOffline(), 1000);
  }

  /**
   * A robot's navigator state: a change seen live to goal_reached or fault is announced.
   * @param {import("./state.js").RobotState} r
   * @param {boolean} snapshot the state the page was handed on (re)connecting: not a change seen
   */
  noteState(r, snapshot) {
    const st = r.status;
    const now = st ? st.nav_state : null;
    if (!now) return;
    const before = this.state.get(r.id);
    this.state.set(r.id, now);
    if (snapshot || before === undefined || before === now) return;
    if (now === "goal_reached") {
      const g = st.goal;
      this.toast("arrived", `${r.id} arrived at the goal${g ? ` (${fmtNum(g.x_m, 3)}, ${fmtNum(g.y_m, 3)}) m` : ""}`);
    } else if (now === "fault") {
      this.toast("fault", `${r.id}: FAULT, braked${st.failure_reason ? `: ${st.failure_reason}` : ""} (cancel, a new goal or new gains release it)`);
    } else if (now === "failed") {
      this.toast("fault", `${r.id} could not reach its goal${st.failure_reason ? `: ${st.failure_reason}` : ""}`);
    }
  }

  /** Robots silent for OFFLINE_S while the page's connection is open are announced once. */
  checkOffline() {
    const conn = this.store.conn;
    if (!conn || !conn.ws || conn.ws.readyState !== WebSocket.OPEN) return;
    for (const r of this.store.robots.values()) {
      if (r.lastReceipt == null || this.offline.has(r.id)) continue;
      const age = (performance.now() - r.lastReceipt) / 1000;
      // only robots heard from while the page is open (a robot known from the database is not news)
      if (age > OFFLINE_S && age < OFFLINE_S + 60 && this.state.has(r.id)) {
        this.offline.add(r.id);
        this.toast("offline", `${r.id} is offline: no telemetry for ${age.toFixed(0)} s`);
      }
    }
  }

  /** The selected robot's distance to its goal, or its arrival, in the top bar. */
  showGoal() {
    const r = this.store.current();
    const el = $("goal-info");
    const st = r && r.status;
    const s = r && r.lastSample;
    let text = "";
    let state = "";
    if (st && st.nav_state === "goal_reached" && st.goal) {
      text = `arrived at (${fmtNum(st.goal.x_m, 3)}, ${fmtNum(st.goal.y_m, 3)}) m`;
      state = "arrived";
    } else if (st && st.goal && s && typeof s.distance_to_goal_m === "number" && Number.isFinite(s.distance_to_goal_m)) {
      text = `${fmtNum(s.distance_to_goal_m, 3)} m to goal`;
      state = "going";
    }
    if (text !== this.goalText) {
      this.goalText = text;
      el.textContent = text;
      el.dataset.state = state;
    }
  }

  /**
   * A transient notice in the corner (kept in `shown`).
   * @param {string} kind "arrived" | "fault" | "offline" | "online"
   * @param {string} text
   */
  toast(kind, text) {
    this.shown.push({ kind, text });
    if (this.shown.length > 50) this.shown.shift();
    const box = $("toasts");
    const el = document.createElement("div");
    el.className = "toast";
    el.dataset.kind = kind;
    el.setAttribute("role", kind === "fault" ? "alert" : "status");
    el.textContent = text;
    el.addEventListener("click", () => el.remove());
    box.append(el);
    while (box.children.length > 4) box.firstElementChild.remove();
    setTimeout(() => el.classList.add("fading"), TOAST_MS - 400);
    setTimeout(() => el.remove(), TOAST_MS);
  }
}

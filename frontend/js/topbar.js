// @ts-check
// The top bar's view: the robot selector, the navigator-state badge and the line under the map about
// the selected robot, the stale-telemetry mark, and the connection state.
import { $ } from "./dom.js";

export class TopBar {
  /** @param {import("./state.js").Store} store */
  constructor(store) {
    this.store = store;
    $("robot-select").addEventListener("change", (/** @type {Event} */ ev) => {
      const value = /** @type {HTMLSelectElement} */ (ev.target).value;
      if (!value) return;
      store.userPicked = true; // from now on the page shows the robot the user picked, online or not
      store.select(value);
    });
    store.subscribe((c) => {
      switch (c.kind) {
        case "robots":
          this.refreshSelect();
          break;
        case "infos":
          this.preferOnline();
          break;
        case "selected":
          $("robot-select").value = c.robot.id;
          this.showStatus(c.robot);
          break;
        case "status":
          if (c.robot.id === store.selected) this.showStatus(c.robot);
          break;
        case "snapshot":
          if (store.isShown(c.robot)) this.showStatus(c.robot);
          break;
        case "telemetry":
          if (store.isShown(c.robot) && !c.robot.status) this.showStatus(c.robot);
          break;
        default:
          break;
      }
    });
    // a robot that stopped sending is marked as such (the data shown is then the last received)
    setInterval(() => this.markStale(), 1000);
  }

  /** The selector lists every robot known; the first one is shown until one is picked. */
  refreshSelect() {
    const store = this.store;
    const sel = $("robot-select");
    const ids = [...store.robots.keys()].sort();
    const current = sel.value;
    sel.innerHTML = "";
    if (!ids.length) sel.append(new Option("(waiting for robots)", ""));
    for (const id of ids) sel.append(new Option(id, id));
    const want = store.selected && ids.includes(store.selected) ? store.selected :
      current && ids.includes(current) ? current : ids[0];
    if (want) sel.value = want;
    if (want && want !== store.selected) store.select(want);
  }

  /** Until the user picks a robot, show one that is online: the first robot by name may be one known only
   *  from the database (an ESP32 that posted once, a robot of an earlier demo). */
  preferOnline() {
    const store = this.store;
    if (store.userPicked) return;
    const isOnline = (/** @type {string} */ id) => Boolean(store.robots.get(id)?.info?.online);
    if (store.selected && isOnline(store.selected)) return;
    const online = [...store.robots.keys()].sort().find(isOnline);
    if (online) store.select(online);
  }

  /** @param {import("./state.js").RobotState} r */
  showStatus(r) {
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
    const others = r.id === this.store.selected ? this.store.otherRobots() : [];
    if (others.length) parts.push(`also on the map: ${others.map((o) => o.id).join(", ")}`);
    if (st && st.kind) parts.push(st.kind === "sim" ? "simulated" : "real robot");
    $("robot-info").textContent = parts.join(" · ");
    // obstacles can only be placed in a simulation
    const real = (st && st.kind === "real") || (r.info && r.info.kind === "real");
    for (const mode of ["add", "remove"]) {
      const input = /** @type {HTMLInputElement} */ (document.querySelector(`input[name="map-mode"][value="${mode}"]`));
      input.disabled = real;
      if (real && input.checked) {
        /** @type {HTMLInputElement} */ (document.querySelector('input[name="map-mode"][value="goal"]')).checked = true;
      }
    }
  }

  markStale() {
    const r = this.store.current();
    const badge = $("nav-state");
    if (!r || r.lastReceipt == null) return;
    const age = (performance.now() - r.lastReceipt) / 1000;
    const conn = this.store.conn;
    const stale = age > 3 && conn && conn.ws && conn.ws.readyState === WebSocket.OPEN;
    badge.classList.toggle("stale", stale);
    badge.title = stale ? `no telemetry from ${r.id} for ${age.toFixed(0)} s` : "navigator state";
    $("stale-info").textContent = stale ? `no telemetry from ${r.id} for ${age.toFixed(0)} s (robot offline?)` : "";
  }

  /**
   * @param {string} state "connecting" | "open" | "closed"
   * @param {string} detail
   */
  showConnection(state, detail) {
    const el = $("conn-status");
    el.className = `conn conn-${state}`;
    el.textContent = state === "open" ? "live" : state === "connecting" ? `connecting… ${detail}` : `disconnected: ${detail}`;
    el.dataset.state = state;
  }
}

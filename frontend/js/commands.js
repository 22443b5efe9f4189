// @ts-check
// The commands view: control calls to the selected robot (goal by coordinates, cancel, and those the
// map and the controller panel make), each with its result shown next to the control that caused it.
// Only the controls the robot can take are offered: the others say why they are absent (the robot's
// `capabilities` from the service). A command queued in the mailbox of a robot that posts over HTTP shows
// its state as it moves on: pending, delivered, acknowledged (or refused with the robot's reason), expired.
import { ApiError, api } from "./api.js";
import { $, feedback } from "./dom.js";

/** the capability a call needs, by the first word of its label */
const NEEDS = /** @type {Record<string, string>} */ ({
  goal: "goal", cancel: "cancel", controller: "controller", gains: "gains", drop: "obstacles", move: "obstacles",
  remove: "obstacles",
});

/** what the user reads for each state of a queued command */
const STATE_TEXT = /** @type {Record<string, string>} */ ({
  pending: "queued for the robot (pending)",
  delivered: "delivered to the robot, waiting for its answer",
  acknowledged: "acknowledged by the robot",
  expired: "expired: the robot did not acknowledge it in time",
});

/**
 * What the robot can do (`can`) and why the rest is absent (`why_not`), from its service row; a robot whose
 * row has none yet is taken to accept everything (the service then answers for it).
 * @param {Record<string, any> | null | undefined} info
 * @returns {{can: Set<string> | null, whyNot: Record<string, string>}}
 */
export function capabilitiesOf(info) {
  const c = info && info.capabilities;
  if (!c || !Array.isArray(c.can)) return { can: null, whyNot: {} };
  return { can: new Set(c.can.map(String)), whyNot: (c.why_not && typeof c.why_not === "object") ? c.why_not : {} };
}

export class Commands {
  /**
   * @param {import("./state.js").Store} store
   * @param {import("./tokens.js").TokenView} tokens
   */
  constructor(store, tokens) {
    this.store = store;
    this.tokens = tokens;
    /** @type {Map<string, {label: string, where: string, state: string}>} queued commands by id, watched until finished */
    this.queued = new Map();
    /** @type {WeakSet<object>} events already looked at for command states */
    this.seenEvents = new WeakSet();
    $("cancel-btn").addEventListener("click", () => this.run("cancel", (id) => api.cancel(id), "goal-feedback"));
    $("goal-form").addEventListener("submit", (/** @type {Event} */ ev) => {
      ev.preventDefault();
      const x = Number($("goal-x").value);
      const y = Number($("goal-y").value);
      const thText = $("goal-theta").value.trim();
      const theta = thText === "" ? null : Number(thText);
      this.run(`goal (${x}, ${y})`, (id) => api.setGoal(id, x, y, theta), "goal-feedback");
    });
    store.subscribe((c) => {
      if (c.kind === "selected" || c.kind === "infos" ||
          ((c.kind === "info" || c.kind === "gains") && c.robot.id === store.selected)) {
        this.showCapabilities();
      } else if (c.kind === "events" && c.robot.id === store.selected) this.followStates(c.robot);
    });
  }

  /**
   * The reason the selected robot cannot take `capability`, or null if it can (or nothing says it cannot).
   * @param {string} capability
   * @returns {string | null}
   */
  absent(capability) {
    const r = this.store.current();
    const { can, whyNot } = capabilitiesOf(r && r.info);
    if (!can || can.has(capability)) return null;
    return whyNot[capability] || `this robot does not take ${capability}`;
  }

  /** Offer only the controls the selected robot can take; each absent one says why where it would be. */
  showCapabilities() {
    const goal = this.absent("goal");
    const cancel = this.absent("cancel");
    const gains = this.absent("gains");
    const controller = this.absent("controller");
    const obstacles = this.absent("obstacles");
    const goBtn = /** @type {HTMLButtonElement | null} */ (document.querySelector("#goal-form button[type=submit]"));
    if (goBtn) {
      goBtn.disabled = goal !== null;
      goBtn.title = goal || "";
    }
    $("cancel-btn").disabled = cancel !== null;
    $("cancel-btn").title = cancel || "";
    const goalNote = $("goal-absent");
    const goalText = goal ? `Goals: ${goal}.` : cancel ? `Cancel: ${cancel}.` : "";
    goalNote.textContent = goalText;
    goalNote.hidden = !goalText;
    for (const input of document.querySelectorAll("input[name=map-mode]")) {
      const el = /** @type {HTMLInputElement} */ (input);
      const why = el.value === "goal" ? goal : el.value === "add" || el.value === "remove" ? obstacles : null;
      el.disabled = why !== null;
      const label = el.closest("label");
      if (label) label.title = why || "";
    }
    const ctlNote = $("controller-absent");
    ctlNote.textContent = controller ? `Controller: ${controller}.` : "";
    ctlNote.hidden = !controller;
    $("controller-form").hidden = controller !== null;
    const gainsNote = $("gains-absent");
    const r = this.store.current();
    const viaMailbox = !!(r && r.info && r.info.capabilities && r.info.capabilities.commands_via === "mailbox");
    // a robot that takes gains through its mailbox but never reported them leaves nothing to edit here
    const unreported = !gains && viaMailbox && r && !r.gains
      ? `Gains: this robot takes gains through its mailbox but has not reported their values, so there is nothing to edit here; POST /api/robots/${r.id}/gains sets them.`
      : "";
    gainsNote.textContent = gains ? `Gains: ${gains}.` : unreported;
    gainsNote.hidden = !gainsNote.textContent;
    $("gains-box").hidden = gains !== null;
  }

  /**
   * The selected robot's id, or null after saying at `where` that none is selected.
   * @param {string} [where] id of the feedback element
   */
  currentRobot(where = "map-feedback") {
    if (!this.store.selected) {
      feedback(where, "no robot selected yet (waiting for a robot to publish)", "error");
      return null;
    }
    return this.store.selected;
  }

  /**
   * Run a control call on the selected robot; its result is shown at `where`.
   * @param {string} label what the call does, as the user reads it
   * @param {(id: string) => Promise<any>} fn the call
   * @param {string} [where] id of the feedback element
   * @returns {Promise<any>} the reply, or null when refused or failed
   */
  async run(label, fn, where = "map-feedback") {
    const id = this.currentRobot(where);
    if (!id) return null;
    const el = $(where);
    if (el) { // the state shown belongs to the previous command sent from here
      delete el.dataset.commandState;
      delete el.dataset.commandId;
    }
    const need = NEEDS[label.split(/[ (]/)[0].toLowerCase()];
    const why = need ? this.absent(need) : null;
    if (why) {
      feedback(where, `${label}: not sent, ${why}`, "error");
      return null;
    }
    try {
      const res = await fn(id);
      if (!this.track(res, label, where)) feedback(where, `${label}: accepted`, "ok");
      this.tokens.accepted();
      return res;
    } catch (err) {
      if (err instanceof ApiError && err.status === 401) this.tokens.refused(label, where);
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

  /**
   * Follow a command the service queued in the robot's mailbox (its reply says `queued`): its state is
   * shown at `where` until the robot acknowledges it or it expires. False for any other reply.
   * @param {any} res the command's reply
   * @param {string} label
   * @param {string} where id of the feedback element
   * @returns {boolean}
   */
  track(res, label, where) {
    const d = res && res.detail;
    if (!d || d.queued !== true || typeof d.command_id !== "string") return false;
    this.queued.set(d.command_id, { label, where, state: "pending" });
    if (this.queued.size > 64) this.queued.delete(this.queued.keys().next().value);
    this.showState(d.command_id, "pending");
    const r = this.store.current();
    if (r) this.followStates(r); // its events may have come before the reply
    return true;
  }

  /**
   * Show a queued command's state next to its control (kept on screen until it is final).
   * @param {string} commandId
   * @param {string} state pending | delivered | acknowledged | expired
   * @param {{accepted?: boolean | null, reason?: string | null}} [answer]
   */
  showState(commandId, state, answer = {}) {
    const q = this.queued.get(commandId);
    if (!q) return;
    const order = ["pending", "delivered", "acknowledged", "expired"];
    if (order.indexOf(state) < order.indexOf(q.state)) return; // an event that arrives late changes nothing
    q.state = state;
    const refused = state === "acknowledged" && answer.accepted === false;
    const text = refused ? `refused by the robot${answer.reason ? `: ${answer.reason}` : ""}` : STATE_TEXT[state];
    const final = state === "acknowledged" || state === "expired";
    feedback(q.where, `${q.label}: ${text}`, refused || state === "expired" ? "error" : final ? "ok" : "info",
      final ? null : 0);
    const el = $(q.where);
    if (el) {
      el.dataset.commandId = commandId;
      el.dataset.commandState = refused ? "refused" : state;
    }
    if (final) this.queued.delete(commandId);
  }

  /**
   * The states of the queued commands, from the robot's events (`command_delivered`, ...).
   * @param {import("./state.js").RobotState} r
   */
  followStates(r) {
    if (!this.queued.size) return;
    for (const ev of r.events) {
      if (!ev || this.seenEvents.has(ev)) continue;
      const d = ev.detail;
      const m = /^command_(delivered|acknowledged|expired)$/.exec(ev.kind);
      if (m && d && typeof d.command_id === "string" && this.queued.has(d.command_id)) {
        this.seenEvents.add(ev);
        this.showState(d.command_id, m[1], { accepted: d.accepted, reason: d.reason });
      }
    }
  }

  /**
   * An obstacle command on the selected robot; the world's obstacles in its reply go to the store.
   * @param {string} label
   * @param {Record<string, any>} body the obstacle command (action add|move|remove)
   */
  async obstacle(label, body) {
    const res = await this.run(label, (id) => api.obstacle(id, body));
    const d = res && (res.detail || (res.reply && res.reply.detail));
    if (this.store.selected && d && Array.isArray(d.obstacles)) this.store.applyObstacles(this.store.selected, d.obstacles);
  }
}

// @ts-check
// The commands view: control calls to the selected robot (goal by coordinates, cancel, and those the
// map and the controller panel make), each with its result shown next to the control that caused it.
import { ApiError, api } from "./api.js";
import { $, feedback } from "./dom.js";

export class Commands {
  /**
   * @param {import("./state.js").Store} store
   * @param {import("./tokens.js").TokenView} tokens
   */
  constructor(store, tokens) {
    this.store = store;
    this.tokens = tokens;
    $("cancel-btn").addEventListener("click", () => this.run("cancel", (id) => api.cancel(id), "goal-feedback"));
    $("goal-form").addEventListener("submit", (/** @type {Event} */ ev) => {
      ev.preventDefault();
      const x = Number($("goal-x").value);
      const y = Number($("goal-y").value);
      const thText = $("goal-theta").value.trim();
      const theta = thText === "" ? null : Number(thText);
      this.run(`goal (${x}, ${y})`, (id) => api.setGoal(id, x, y, theta), "goal-feedback");
    });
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
    try {
      const res = await fn(id);
      feedback(where, `${label}: accepted`, "ok");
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

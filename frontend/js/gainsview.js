// @ts-check
// The controller panel's view: the controller switch and the gains editor for the selected robot, with
// the gain specification the robot announces (fetched again whenever its controller or gains change,
// since the safe range of a gain depends on the others).
import { ApiError, api, fieldErrors } from "./api.js";
import { $, feedback } from "./dom.js";
import { GainsEditor } from "./gains.js";

export class GainsView {
  /**
   * @param {import("./state.js").Store} store
   * @param {import("./commands.js").Commands} commands
   * @param {import("./tokens.js").TokenView} tokens
   */
  constructor(store, commands, tokens) {
    this.store = store;
    this.commands = commands;
    this.tokens = tokens;
    this.editor = new GainsEditor($("gains-fields"), $("gains-error"), $("gains-controller"), $("gains-dirty"));
    $("gains-form").addEventListener("submit", (/** @type {Event} */ ev) => this.apply(ev));
    $("gains-reset").addEventListener("click", () => {
      this.showRobot(store.current());
      feedback("gains-feedback", "fields show the robot's current gains", "info", 2500);
    });
    const select = $("controller-select");
    select.addEventListener("change", () => { select.dataset.picked = "1"; });
    $("controller-form").addEventListener("submit", async (/** @type {Event} */ ev) => {
      ev.preventDefault();
      const cid = select.value;
      const res = await commands.run(`controller ${cid}`, (id) => api.setController(id, cid), "controller-feedback");
      delete select.dataset.picked; // accepted or refused: show the robot's controller again
      // a controller switch: the editor shows the robot's gains again (the new controller's arrive next)
      if (res) this.showRobot(store.current());
    });
    store.subscribe((c) => {
      switch (c.kind) {
        case "selected":
          delete select.dataset.picked; // a pick made for the previous robot does not carry over
          this.followController(c.robot);
          // the editor shows this robot's current gains: nothing typed for the previous robot carries over
          if (c.robot.gains) {
            this.showRobot(c.robot);
            this.loadSpecs(c.robot);
          } else this.editor.clear();
          break;
        case "status":
          if (c.robot.id === store.selected) this.followController(c.robot);
          break;
        case "snapshot":
          if (store.isShown(c.robot)) this.followController(c.robot);
          break;
        case "gains":
          if (c.robot.id !== store.selected) break;
          this.editor.setGains(store.gainsWithSpecs(c.robot, c.robot.gains), { robotId: c.robot.id });
          this.loadSpecs(c.robot);
          break;
        case "specs":
          if (c.robot.id === store.selected && c.robot.gains) {
            this.editor.setGains(store.gainsWithSpecs(c.robot, c.robot.gains), { robotId: c.robot.id });
          }
          break;
        default:
          break;
      }
    });
  }

  /**
   * Follow the robot's controller, except while the user has picked another one and not yet switched
   * (a status heartbeat arriving between the pick and the click must not undo the pick).
   * @param {import("./state.js").RobotState} r
   */
  followController(r) {
    const st = r.status;
    if (st && st.controller_id && !$("controller-select").dataset.picked) $("controller-select").value = st.controller_id;
  }

  /** Every field shows the robot's current value again. @param {import("./state.js").RobotState | null} r */
  showRobot(r) {
    if (r && r.gains) this.editor.setGains(this.store.gainsWithSpecs(r, r.gains), { force: true, robotId: r.id });
  }

  /**
   * Fetch the robot's gain specification (`GET …/gains`) for its current controller and values.
   * @param {import("./state.js").RobotState} r
   */
  async loadSpecs(r) {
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
    this.store.applySpecs(r, body.controller_id, body.specs);
  }

  /** Send the changed gains (only those) to the selected robot. @param {Event} ev the form's submit */
  async apply(ev) {
    ev.preventDefault();
    const editor = this.editor;
    const id = this.commands.currentRobot("gains-feedback");
    if (!id) return;
    const values = editor.read();
    if (!values) {
      feedback("gains-feedback", "not sent: fix the marked fields", "error");
      return;
    }
    if (!Object.keys(values).length) {
      feedback("gains-feedback", "nothing changed: edit a field first", "info");
      return;
    }
    const body = editor.payload(values);
    const shown = editor.gains;
    try {
      const res = await api.setGains(id, body);
      // a robot reading its mailbox answers later: the state of the queued command is shown as it moves on
      if (!this.commands.track(res, `gains ${Object.keys(values).join(", ")}`, "gains-feedback")) {
        feedback("gains-feedback", `gains accepted by ${id}: ${Object.keys(values).join(", ")}`, "ok");
      }
      // clean again: the robot's values, with what it just accepted (its gains message confirms them)
      const r = this.store.robots.get(id);
      const base = (r && r.gains) || shown;
      if (this.store.selected === id && base) {
        const g = { ...base, values: { ...base.values, ...values } };
        editor.setGains(r ? this.store.gainsWithSpecs(r, g) : g, { force: true, robotId: id });
      }
      this.tokens.accepted();
    } catch (err) {
      if (err instanceof ApiError && err.status === 401) {
        this.tokens.refused("gains", "gains-feedback");
        return;
      }
      /** @type {import("./api.js").FieldError[]} */
      const errs = err instanceof ApiError ? fieldErrors(err.body) : [{ field: null, message: err.message }];
      editor.showErrors(errs.length ? errs : [{ field: null, message: err.message }]);
      feedback("gains-feedback", "gains refused: see the marked field", "error");
    }
  }
}

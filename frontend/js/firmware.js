// @ts-check
// The board view: for the selected robot, the status its ESP32 link writes every second to
// /robots/<id>/firmware.json (docs/esp32.md) — the Mega 2560's law, neurons, load and counters, and
// the link's own. A robot on the simulated board (abhsmc robot --firmware mega2560) posts through its
// ESP32 as <id>-esp32, so that node is read when the robot has none of its own.
import { api } from "./api.js";
import { $ } from "./dom.js";
import { fmtNum } from "./format.js";

/** @typedef {import("./state.js").Store} Store */

/**
 * One line of plain text for a firmware node, or "" when there is none.
 * @param {any} node
 * @param {string} from the robot id whose node it is
 * @returns {string}
 */
export function firmwareText(node, from) {
  if (!node || typeof node !== "object" || !node.mega) return "";
  const m = node.mega;
  const e = node.esp32 || {};
  const n = (/** @type {any} */ v) => (typeof v === "number" && Number.isFinite(v) ? String(v) : "–");
  const flags = [m.braking && "braking", m.link_lost && "serial link lost", m.overrun && "overran"].filter(Boolean);
  return `Board: Arduino Mega 2560 — ${String(m.controller || "no law").toUpperCase()}` +
    `${m.neurons ? `, ${m.neurons} neurons` : ""}, load ${fmtNum(Number(m.load), 2)}` +
    ` (step ≤ ${fmtNum(Number(m.step_us_max) / 1000, 2)} ms)${flags.length ? `, ${flags.join(", ")}` : ""}; ` +
    `serial ${n(m.serial_ok)} ok / ${n(m.serial_bad)} bad, overruns ${n(m.overruns)}, link losses ` +
    `${n(m.link_losses)}, I2C failed ${n(m.i2c_failed)}. ESP32 (${from}): ${n(e.samples_posted)} samples posted, ` +
    `${n(e.frames_bad)} bad frames, ${n(e.samples_dropped)} dropped, ${n(e.buffered)} waiting.`;
}

export class FirmwareView {
  /** @param {Store} store */
  constructor(store) {
    this.store = store;
    this.el = /** @type {HTMLElement} */ ($("firmware-info"));
    store.subscribe((change) => {
      if (change.kind === "selected") this.refresh();
    });
    setInterval(() => this.refresh(), 2000);
  }

  async refresh() {
    const id = this.store.selected;
    if (!id) return this.show("", "");
    for (const from of [id, `${id}-esp32`]) {
      try {
        const node = await api.firmware(from);
        if (node && node.mega) return this.show(firmwareText(node, from), id);
      } catch {
        /* no node, or the service is restarting */
      }
    }
    this.show("", id);
  }

  /** @param {string} text @param {string} id */
  show(text, id) {
    if (id !== (this.store.selected || "")) return; // the selection moved on meanwhile
    this.el.textContent = text;
    this.el.hidden = !text;
  }
}

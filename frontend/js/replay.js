// @ts-check
// The replay of a stored run (or range) on the map: a time slider and play at 1× / 4× move the robot, its
// trail up to that time, the plans in force then and the scan stored last before it, in step with a
// vertical cursor on every history plot. Data: the telemetry history (x, y, theta, robot time at full
// rate up to MAX_SAMPLES samples, past it whole samples evenly thinned, so each pose keeps its own robot
// time) and GET /api/robots/{id}/replay (each stored plan change and scan, at its time).
import { api } from "./api.js";
import { $ } from "./dom.js";
import { pathXY, scanXY } from "./mappanel.js";
import { plotlyReady } from "./plotlyjs.js";
import { PANELS } from "./plots.js";
import { RingBuffer } from "./ring.js";

/** samples of the run asked for (beyond it the service keeps this many whole samples, evenly spread) */
export const MAX_SAMPLES = 20000;

/**
 * The index of the last element of the sorted `ts` that is <= t (-1 if none).
 * @param {number[]} ts
 * @param {number} t
 */
export function lastAtOrBefore(ts, t) {
  let lo = 0;
  let hi = ts.length;
  while (lo < hi) {
    const mid = (lo + hi) >> 1;
    if (ts[mid] <= t) lo = mid + 1;
    else hi = mid;
  }
  return lo - 1;
}

/** unix s as the local-time milliseconds of the history's date axis (as plots.js draws it) @param {number} tS */
function localMs(tS) {
  const ms = tS * 1000;
  return ms - new Date(ms).getTimezoneOffset() * 60_000;
}

export class Replay {
  /**
   * @param {import("./state.js").Store} store
   * @param {import("./mapview.js").MapView} map
   * @param {import("./plots.js").TimePlots} plot the history figure
   */
  constructor(store, map, plot) {
    this.store = store;
    this.map = map;
    this.plot = plot;
    /** @type {number[]} */ this.t = []; // t_wall_s of each sample [s]
    /** @type {number[]} */ this.x = [];
    /** @type {number[]} */ this.y = [];
    /** @type {number[]} */ this.th = [];
    /** @type {number[]} */ this.tr = []; // t_robot_s (the cursor of a run's plots, on robot time)
    /** @type {{t: number[], items: any[]}} */ this.global = { t: [], items: [] };
    /** @type {{t: number[], items: any[]}} */ this.local = { t: [], items: [] };
    /** @type {{t: number[], items: any[]}} */ this.scans = { t: [], items: [] };
    this.axis = "wall";
    this.ring = new RingBuffer(["t_wall_s", "x_m", "y_m", "x_r_m", "y_r_m"], 1);
    this.shown = -1; // the last sample in the trail
    this.now = NaN; // the replay time [unix s]
    /** @type {number | null} */ this.timer = null;
    this.seeks = 0;
    this.thinNote = "";
    $("replay-slider").addEventListener("input", () => {
      this.pause();
      this.seek(this.t0() + Number(/** @type {HTMLInputElement} */ ($("replay-slider")).value) / 1000);
    });
    $("replay-play").addEventListener("click", () => (this.timer == null ? this.play() : this.pause()));
    store.subscribe((c) => {
      if ((c.kind === "mode" && store.mode === "live") || c.kind === "selected") this.close();
    });
  }

  t0() {
    return this.t.length ? this.t[0] : 0;
  }

  /**
   * Load a run or range of robot `id` and show it at its start.
   * @param {string} id
   * @param {Record<string, string>} query run_id, or start_s and end_s
   * @param {string} axis the history plots' time axis: "robot" | "wall"
   */
  async load(id, query, axis) {
    this.pause();
    const [hist, rep] = await Promise.all([
      api.history(id, { ...query, fields: "x_m,y_m,theta_rad,t_robot_s", max_points: String(MAX_SAMPLES), time: "wall",
        sampling: "rows" }),
      api.replay(id, query).catch(() => /** @type {any} */ (null)), // no stored plans or scans (or a refusal): the pose still replays
    ]);
    const s = (hist && hist.series) || {};
    const sx = s.x_m || { t: [], v: [] };
    const same = (/** @type {any} */ o) => o && o.t && o.t.length === sx.t.length;
    this.t = sx.t;
    this.x = sx.v;
    this.y = same(s.y_m) ? s.y_m.v : sx.v.map(() => NaN);
    this.th = same(s.theta_rad) ? s.theta_rad.v : sx.v.map(() => 0);
    this.tr = same(s.t_robot_s) ? s.t_robot_s.v : sx.t;
    const timed = (/** @type {any[]} */ list) => ({ t: (list || []).map((m) => m.t_s), items: list || [] });
    this.global = timed(rep && rep.global);
    this.local = timed(rep && rep.local);
    this.scans = timed(rep && rep.scans);
    this.axis = axis;
    this.ring = new RingBuffer(["t_wall_s", "x_m", "y_m", "x_r_m", "y_r_m"], Math.max(1, this.t.length));
    this.shown = -1;
    const box = $("replay");
    box.hidden = !this.t.length;
    const slider = /** @type {HTMLInputElement} */ ($("replay-slider"));
    slider.max = String(Math.max(0, Math.round((this.t[this.t.length - 1] - this.t0()) * 1000) || 0));
    slider.value = "0";
    box.dataset.samples = String(this.t.length);
    box.dataset.thinned = String(Boolean(sx.downsampled));
    // a run longer than MAX_SAMPLES is replayed on evenly spread samples: say so beside the time
    this.thinNote = sx.downsampled ? `, ${sx.t.length.toLocaleString()} of ${Number(sx.n).toLocaleString()} samples` : "";
    box.dataset.plans = String(this.global.items.length + this.local.items.length);
    box.dataset.scans = String(this.scans.items.length);
    if (this.t.length) this.seek(this.t0());
    return this.t.length;
  }

  /** Show the run at time `t` [unix s]: the robot, its trail, the plans in force, the scan, the cursor. @param {number} t */
  seek(t) {
    if (!this.t.length) return;
    const tEnd = this.t[this.t.length - 1];
    t = Math.min(Math.max(t, this.t0()), tEnd);
    this.now = t;
    this.seeks += 1;
    const i = Math.max(0, lastAtOrBefore(this.t, t));
    if (i < this.shown) {
      this.ring.clear();
      this.shown = -1;
    }
    for (let k = this.shown + 1; k <= i; k++) {
      this.ring.push({ t_wall_s: this.t[k], x_m: this.x[k], y_m: this.y[k] });
    }
    this.shown = i;
    const at = (/** @type {{t: number[], items: any[]}} */ s) => {
      const j = lastAtOrBefore(s.t, t);
      return j >= 0 ? s.items[j] : null;
    };
    const scan = at(this.scans);
    this.map.update({
      robot: Number.isFinite(this.x[i]) ? { x: this.x[i], y: this.y[i], theta: this.th[i] || 0 } : null,
      truePose: null,
      goal: null,
      globalPath: pathXY(at(this.global)),
      localPlan: pathXY(at(this.local)),
      scan: scan ? scanXY(scan) : null,
      ring: this.ring,
      trailFrom: -Infinity,
      others: [],
    });
    const slider = /** @type {HTMLInputElement} */ ($("replay-slider"));
    slider.value = String(Math.round((t - this.t0()) * 1000));
    const box = $("replay");
    box.dataset.t = String(t);
    box.dataset.index = String(i);
    box.dataset.sampleT = String(this.t[i]); // the time of the sample shown (at or before t)
    $("replay-time").textContent = `${new Date(t * 1000).toLocaleTimeString()} (+${(t - this.t0()).toFixed(1)} s of ` +
      `${(tEnd - this.t0()).toFixed(1)} s${this.thinNote})`;
    this.cursor(this.axis === "robot" ? this.tr[i] : localMs(t));
  }

  /** A vertical line at `x` (the plots' x units) on every history panel. @param {number} x */
  cursor(x) {
    const el = /** @type {any} */ (this.plot.el);
    if (!this.plot.layout || !Number.isFinite(x) || !plotlyReady()) return;
    const shapes = PANELS.map((_p, pi) => ({
      type: "line", xref: pi ? `x${pi + 1}` : "x", yref: `${pi ? `y${pi + 1}` : "y"} domain`, x0: x, x1: x, y0: 0, y1: 1,
      line: { color: "#d62728", width: 1.5 }, name: "replay",
    }));
    this.plot.layout.shapes = shapes;
    el.dataset.cursor = String(x);
    Plotly.relayout(el, { shapes });
  }

  play() {
    if (!this.t.length) return;
    const speed = Number(/** @type {HTMLSelectElement} */ ($("replay-speed")).value) || 1;
    if (this.now >= this.t[this.t.length - 1]) this.seek(this.t0());
    $("replay-play").textContent = "Pause";
    $("replay-play").setAttribute("aria-pressed", "true");
    let last = performance.now();
    this.timer = window.setInterval(() => {
      const now = performance.now();
      this.seek(this.now + ((now - last) / 1000) * speed);
      last = now;
      if (this.now >= this.t[this.t.length - 1]) this.pause();
    }, 100);
  }

  pause() {
    if (this.timer != null) window.clearInterval(this.timer);
    this.timer = null;
    $("replay-play").textContent = "Play";
    $("replay-play").setAttribute("aria-pressed", "false");
  }

  close() {
    this.pause();
    $("replay").hidden = true;
  }
}

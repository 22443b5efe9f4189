// @ts-check
// The plots panel's view: the live panels (canvas, drawn from the selected robot's ring buffer) and, in
// history mode, the Plotly panels of a stored range; the time window and pause buttons.
import { LiveCharts } from "./charts.js";
import { $ } from "./dom.js";
import { TimePlots } from "./plots.js";

export class PlotsView {
  /** @param {import("./state.js").Store} store */
  constructor(store) {
    this.store = store;
    this.charts = new LiveCharts($("charts"));
    this.history = new TimePlots($("plots")); // Plotly: the history view
    const charts = this.charts;
    for (const b of document.querySelectorAll("button.win")) {
      b.addEventListener("click", () => {
        for (const o of document.querySelectorAll("button.win")) {
          o.classList.toggle("active", o === b);
          o.setAttribute("aria-pressed", String(o === b));
        }
        charts.windowS = Number(/** @type {HTMLElement} */ (b).dataset.window);
        charts.request(true);
      });
    }
    // wheel / drag / double-click on a live plot: the zoomed or panned range is said, and how to leave it
    const hint = "wheel zooms, drag pans, double-click returns to the live window";
    $("charts").title = hint;
    charts.onView = (v) => {
      $("chart-zoom").textContent = v ? `zoomed to ${v.t0.toFixed(2)}–${v.t1.toFixed(2)} s (double-click a plot: live window)` : "";
    };
    // the history plots as PNG or SVG (Plotly draws them)
    $("hist-dl").addEventListener("click", (/** @type {Event} */ ev) => {
      const b = /** @type {HTMLElement} */ (ev.target).closest("button[data-download]");
      if (b) this.history.download(/** @type {"png" | "svg"} */ (/** @type {HTMLElement} */ (b).dataset.download));
    });
    $("pause-btn").addEventListener("click", () => {
      const paused = !charts.paused;
      // resuming from the history view is going back to live
      if (!paused && store.mode === "history") store.setMode("live");
      else this.setPaused(paused);
    });
    store.subscribe((c) => {
      switch (c.kind) {
        case "selected":
          charts.setRing(c.robot.ring);
          break;
        case "snapshot":
          if (store.isShown(c.robot)) charts.setRing(c.robot.ring);
          break;
        case "telemetry":
          if (!store.isShown(c.robot)) break;
          if (c.restarted) charts.setRing(c.robot.ring); // the robot restarted: its fresh run
          charts.notify(c.receivedAt);
          break;
        case "mode":
          this.showMode();
          break;
        default:
          break;
      }
    });
  }

  /** @param {boolean} p stop (or resume) following the live data */
  setPaused(p) {
    const charts = this.charts;
    charts.paused = p;
    const b = $("pause-btn");
    b.setAttribute("aria-pressed", String(p));
    b.textContent = p ? "Resume" : "Pause";
    if (!p) charts.request(true);
  }

  showMode() {
    const hist = this.store.mode === "history";
    $("charts").hidden = hist;
    $("plots").hidden = !hist;
    $("live-btn").hidden = !hist;
    $("hist-dl").hidden = !hist;
    if (hist) $("chart-zoom").textContent = "";
    // the live window and pause act on the live panels only: not offered over a stored range
    for (const b of document.querySelectorAll("button.win, #pause-btn")) /** @type {HTMLElement} */ (b).hidden = hist;
    for (const b of document.querySelectorAll(".plots-head .win-label")) /** @type {HTMLElement} */ (b).hidden = hist;
    $("layout").classList.toggle("hist", hist);
    if (!hist) {
      $("hist-marks").hidden = true;
      $("plots-title").textContent = "Live plots";
    }
    this.setPaused(hist);
  }
}

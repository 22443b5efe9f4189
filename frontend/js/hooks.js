// @ts-check
// The page's measurements and its handle for automated checks, loaded only when the address asks for
// them (`?hooks`, see main.js): receipt-to-draw latency, draw time, main-thread stalls and memory, shown under
// the events, and `window.__abhsmc` (the store, the panels and `receive`, which applies one message as
// if it came from the websocket).
import { $ } from "./dom.js";

export class Stats {
  constructor() {
    /** @type {number[]} receipt -> drawn [ms], most recent 2000 batches */
    this.latencies = [];
    this.batches = 0;
    this.samples = 0;
    this.messages = 0;
    this.maxLatencyMs = 0;
    /** @type {number[]} synchronous plot-update time per frame [ms], most recent 500 */
    this.draws = [];
    // main-thread stretches over 50 ms (anything that could delay a frame), from the longtask timing
    this.longTasks = { count: 0, totalMs: 0, maxMs: 0 };
  }

  /** @param {number} ms */
  recordDraw(ms) {
    this.draws.push(ms);
    if (this.draws.length > 500) this.draws.shift();
  }

  /**
   * @param {number} ms receipt of the batch's oldest sample to the frame after its draw
   * @param {number} n samples in the batch
   */
  recordLatency(ms, n) {
    this.batches += 1;
    this.samples += n;
    if (ms > this.maxLatencyMs) this.maxLatencyMs = ms;
    this.latencies.push(ms);
    if (this.latencies.length > 2000) this.latencies.splice(0, this.latencies.length - 2000);
  }

  reset() {
    this.latencies = [];
    this.draws = [];
    this.maxLatencyMs = 0;
    this.batches = 0;
    this.samples = 0;
    this.messages = 0;
  }

  summary() {
    const s = [...this.latencies].sort((a, b) => a - b);
    const q = (/** @type {number} */ p) => (s.length ? s[Math.min(s.length - 1, Math.floor(p * s.length))] : null);
    const heap = performance.memory ? performance.memory.usedJSHeapSize : null;
    const d = [...this.draws].sort((a, b) => a - b);
    return { count: s.length, p50: q(0.5), p95: q(0.95), p99: q(0.99), max: this.maxLatencyMs,
      drawP50: d.length ? d[Math.floor(0.5 * d.length)] : null, drawMax: d.length ? d[d.length - 1] : null,
      samples: this.samples, messages: this.messages, heapBytes: heap, longTasks: { ...this.longTasks } };
  }

  observeLongTasks() {
    try {
      new PerformanceObserver((list) => {
        for (const e of list.getEntries()) {
          this.longTasks.count += 1;
          this.longTasks.totalMs += e.duration;
          this.longTasks.maxMs = Math.max(this.longTasks.maxMs, e.duration);
        }
      }).observe({ type: "longtask", buffered: false });
    } catch {
      /* longtask timing not supported: the latency figures still are */
    }
  }
}

/**
 * Measure the page and expose it as `window.__abhsmc`.
 * @param {{store: import("./state.js").Store, charts: import("./charts.js").LiveCharts,
 *   map: import("./mapview.js").MapView, history: import("./plots.js").TimePlots,
 *   gains: import("./gains.js").GainsEditor, receive: (msg: Record<string, any>) => void,
 *   notices?: import("./notices.js").NoticesView | null}} parts
 * @returns {Stats}
 */
export function installHooks({ store, charts, map, history, gains, receive, notices = null }) {
  const stats = new Stats();
  stats.observeLongTasks();
  charts.stats = stats;
  store.subscribe((c) => {
    if (c.kind === "telemetry") stats.messages += 1;
  });
  /** @type {any} */ (window).__abhsmc = { app: store, stats, charts, map, history, gains, receive, notices };
  setInterval(() => {
    const s = stats.summary();
    if (s.count) {
      $("perf-info").textContent = `receipt→draw p50 ${s.p50.toFixed(0)} ms, p95 ${s.p95.toFixed(0)} ms, ` +
        `max ${s.max.toFixed(0)} ms over ${s.count} frames`;
    }
  }, 2000);
  return stats;
}

// @ts-check
// Live time-series panels drawn on <canvas>, straight from the rolling ring buffer.
//
// Why not Plotly for the live view: on the shared 2-core machine a single Plotly.react /
// extendTraces call of the five-panel figure took 15-300 ms whatever the number of points (the
// per-call SVG overhead dominates), which breaks the < 100 ms receipt-to-draw budget at 50 Hz.
// A canvas redraw of all panels takes a few ms. Plotly (served from /static) is used for the
// history view, where interactive zoom/hover over a fixed range matters more than frame rate.
import { PANELS } from "./plots.js";
import { fmtTick, fmtWithUnit } from "./format.js";
import { firstAtOrAfter } from "./ring.js";
import { alignZeros, niceTicks, robustRange } from "./scale.js";
import { SvgContext } from "./svgctx.js";
import { chartColours, onThemeChange } from "./theme.js";
import { frameClock } from "./frameclock.js";

/** @typedef {import("./ring.js").RingBuffer} RingBuffer */
/** @typedef {(typeof PANELS)[number]} Panel */

const T = "t_robot_s";
/** @type {Record<string, number[]>} */
const DASH = { solid: [], dash: [8, 5], dot: [2, 4], dashdot: [9, 4, 2, 4] };
const M = { t: 8, b: 34 }; // left/right margins follow the width of the tick labels

/** One panel: a canvas with its title, legend and read-outs. */
class Chart {
  /**
   * @param {HTMLElement} parent
   * @param {Panel} panel
   */
  constructor(parent, panel) {
    this.panel = panel;
    const fig = document.createElement("figure");
    fig.className = "chart";
    fig.dataset.panel = panel.id;
    const cap = document.createElement("figcaption");
    const title = document.createElement("span");
    title.className = "chart-title";
    title.textContent = panel.title;
    this.clipMark = document.createElement("span");
    this.clipMark.className = "chart-clip";
    this.clipMark.setAttribute("role", "status");
    const legend = document.createElement("ul");
    legend.className = "chart-legend";
    this.values = [];
    for (const tr of panel.traces) {
      const li = document.createElement("li");
      const sw = document.createElement("span");
      sw.className = `sw line ${tr.dash === "solid" ? "" : tr.dash}`;
      sw.style.setProperty("--c", tr.color);
      const val = document.createElement("output");
      val.className = "chart-value";
      li.append(sw, document.createTextNode(` ${tr.name}${tr.y2 ? " (right)" : ""} `), val);
      legend.append(li);
      this.values.push(val);
    }
    // the panel as PNG or SVG (the SVG is drawn by the same code, in vector form)
    this.tools = document.createElement("span");
    this.tools.className = "chart-tools";
    for (const fmt of ["PNG", "SVG"]) {
      const b = document.createElement("button");
      b.type = "button";
      b.textContent = fmt;
      b.dataset.download = fmt.toLowerCase();
      b.title = `download this panel as ${fmt}`;
      b.setAttribute("aria-label", `download ${panel.title} as ${fmt}`);
      this.tools.append(b);
    }
    cap.append(title, this.clipMark, legend, this.tools);
    this.box = document.createElement("div");
    this.box.className = "chart-box";
    this.canvas = document.createElement("canvas");
    this.canvas.setAttribute("role", "img");
    this.canvas.setAttribute("aria-label", `${panel.title}: ${panel.traces.map((t) => t.name).join(", ")} against robot time`);
    this.box.append(this.canvas);
    fig.append(cap, this.box);
    parent.append(fig);
    this.fig = fig;
    this.cssW = 0;
    this.cssH = 0;
    this.points = 0;
    /** @type {{count: number, extreme?: number | null, yr?: number[][], nonFinite?: number}} what the last draw clipped */
    this.clip = { count: 0 };
    /** @type {{t0: number, t1: number, pw: number, ml: number, mr: number, labelW: number[], W: number} | null} */
    this.geom = null;
    /** @type {Float64Array[] | null} */
    this.scratch = null;
    this.sizeDirty = true;
    this.readoutOwed = false;
    this.readoutAt = 0;
    /** colours of text, grid and frame (theme.js), set by LiveCharts */
    this.colours = { text: "#222", grid: "#e3e6ea", zero: "#9aa0a6", frame: "#444", cursor: "rgba(0,0,0,0.45)", bg: "#fff", ink: "#1b1f24" };
  }

  /** Re-measure the box (only after a ResizeObserver notice: measuring forces a layout). */
  resize() {
    if (!this.sizeDirty && this.cssW) return;
    this.sizeDirty = false;
    const w = Math.max(200, Math.floor(this.box.clientWidth));
    const h = Math.max(120, Math.floor(this.box.clientHeight));
    if (w === this.cssW && h === this.cssH) return;
    const dpr = window.devicePixelRatio || 1;
    this.canvas.width = Math.round(w * dpr);
    this.canvas.height = Math.round(h * dpr);
    this.canvas.style.width = `${w}px`;
    this.canvas.style.height = `${h}px`;
    this.canvas.getContext("2d").setTransform(dpr, 0, 0, dpr, 0, 0);
    this.cssW = w;
    this.cssH = h;
  }

  /**
   * y range of each axis over the samples i0..n-1, guarded against absurd values.
   * @param {RingBuffer} ring
   * @param {number} i0
   * @param {number} n
   */
  _ranges(ring, i0, n) {
    // one scratch buffer per axis, reused frame after frame (no garbage at 20 redraws a second)
    const need = (n - i0) * this.panel.traces.length;
    if (!this.scratch || this.scratch[0].length < need) this.scratch = [new Float64Array(need), new Float64Array(need)];
    const fill = [0, 0];
    for (const tr of this.panel.traces) {
      const k = tr.y2 ? 1 : 0;
      const out = this.scratch[k];
      for (let i = i0; i < n; i++) {
        const v = ring.at(tr.field, i);
        if (!Number.isNaN(v)) out[fill[k]++] = v;
      }
    }
    return [0, 1].map((k) => robustRange(this.scratch[k].subarray(0, fill[k])));
  }

  /**
   * Draw the window [t0, t1] of robot time [s]; the read-outs at `hoverT` (else the newest sample).
   * @param {RingBuffer | null} ring
   * @param {number} t0
   * @param {number} t1
   * @param {number | null} hoverT
   * @param {CanvasRenderingContext2D | SvgContext | null} [into] another context to draw into (an SVG export)
   */
  draw(ring, t0, t1, hoverT, into = null) {
    this.resize();
    const ctx = /** @type {CanvasRenderingContext2D} */ (into || this.canvas.getContext("2d"));
    const col = this.colours;
    const W = this.cssW;
    const H = this.cssH;
    const hasY2 = this.panel.traces.some((t) => t.y2);
    ctx.clearRect(0, 0, W, H);
    const i0 = ring ? Math.max(0, firstAtOrAfter(ring, t0) - 1) : 0;
    const n = ring ? ring.length : 0;
    const rr = ring ? this._ranges(ring, i0, n) : [{ lo: NaN, hi: NaN, clipped: 0 }, { lo: NaN, hi: NaN, clipped: 0 }];
    // data range per axis, padded; a flat signal (a robot standing still) gets ±0.001 around it
    let lim = rr.map(({ lo, hi }) => {
      if (!Number.isFinite(lo)) return [-1, 1];
      if (hi - lo < 0.002) {
        const c = (lo + hi) / 2;
        return [c - 0.001, c + 0.001];
      }
      const pad = (hi - lo) * 0.06;
      return [lo - pad, hi + pad];
    });
    // two-axis panels: one zero line for both scales
    if (hasY2 && Number.isFinite(rr[0].lo) && Number.isFinite(rr[1].lo)) lim = alignZeros(lim[0], lim[1]);
    const tickTarget = Math.max(3, Math.min(6, Math.floor((H - M.t - M.b) / 40)));
    const axes = lim.map(([lo, hi]) => niceTicks(lo, hi, tickTarget));
    let yr = lim.map((l) => l.slice());
    if (hasY2 && Number.isFinite(rr[0].lo) && Number.isFinite(rr[1].lo)) {
      // widen both to their outer ticks, keeping the shared zero
      const outer = axes.map((a, k) => [Math.min(lim[k][0], a.ticks[0] ?? lim[k][0]),
        Math.max(lim[k][1], a.ticks[a.ticks.length - 1] ?? lim[k][1])]);
      yr = alignZeros(outer[0], outer[1]);
    } else {
      yr = axes.map((a, k) => [Math.min(lim[k][0], a.ticks[0] ?? lim[k][0]),
        Math.max(lim[k][1], a.ticks[a.ticks.length - 1] ?? lim[k][1])]);
    }
    for (const r of yr) if (!(r[1] > r[0])) r[1] = r[0] + 1;
    // margins from the widest tick label, so labels never run into the axis title
    ctx.font = "11px system-ui, sans-serif";
    const labels = axes.map((a, k) => a.ticks.filter((v) => v >= yr[k][0] - 1e-12 && v <= yr[k][1] + 1e-12)
      .map((v) => /** @type {[number, string]} */ ([v, fmtTick(v, a.step)])));
    const widest = (/** @type {number} */ k) => labels[k].reduce((m, [, t]) => Math.max(m, ctx.measureText(t).width), 0);
    const ml = Math.ceil(widest(0)) + 26;
    const mr = hasY2 ? Math.ceil(widest(1)) + 26 : 14;
    const pw = W - ml - mr;
    const ph = H - M.t - M.b;
    const X = (/** @type {number} */ t) => ml + ((t - t0) / (t1 - t0)) * pw;
    const Y = (/** @type {number} */ v, /** @type {number} */ k) => M.t + (1 - (v - yr[k][0]) / (yr[k][1] - yr[k][0])) * ph;
    // grid + axes
    ctx.lineWidth = 1;
    ctx.fillStyle = col.text;
    ctx.textAlign = "right";
    ctx.textBaseline = "middle";
    for (const [v, text] of labels[0]) {
      const y = Y(v, 0);
      ctx.strokeStyle = Math.abs(v) < axes[0].step * 1e-6 ? col.zero : col.grid;
      ctx.beginPath();
      ctx.moveTo(ml, y);
      ctx.lineTo(ml + pw, y);
      ctx.stroke();
      ctx.fillText(text, ml - 5, y);
    }
    if (hasY2) {
      ctx.textAlign = "left";
      for (const [v, text] of labels[1]) ctx.fillText(text, ml + pw + 5, Y(v, 1));
    }
    const xt = niceTicks(t0, t1, Math.max(3, Math.floor(pw / 90)));
    ctx.textAlign = "center";
    ctx.textBaseline = "top";
    ctx.strokeStyle = col.grid;
    for (const v of xt.ticks) {
      if (v < t0 || v > t1) continue;
      const x = X(v);
      ctx.beginPath();
      ctx.moveTo(x, M.t);
      ctx.lineTo(x, M.t + ph);
      ctx.stroke();
      ctx.fillText(fmtTick(v, xt.step), x, M.t + ph + 4);
    }
    ctx.strokeStyle = col.frame;
    ctx.strokeRect(ml, M.t, pw, ph);
    ctx.fillText("robot time t [s]", ml + pw / 2, H - 14);
    ctx.save();
    ctx.translate(12, M.t + ph / 2);
    ctx.rotate(-Math.PI / 2);
    ctx.textBaseline = "middle";
    ctx.fillText(this.panel.y, 0, 0);
    ctx.restore();
    if (hasY2) {
      ctx.save();
      ctx.translate(W - 12, M.t + ph / 2);
      ctx.rotate(Math.PI / 2);
      ctx.textBaseline = "middle";
      ctx.fillText(this.panel.y2, 0, 0);
      ctx.restore();
    }
    // traces (a clipped value is drawn at the edge of the plot, and marked there)
    ctx.save();
    ctx.beginPath();
    ctx.rect(ml, M.t, pw, ph);
    ctx.clip();
    let pts = 0;
    const yTop = M.t - 2;
    const yBot = M.t + ph + 2;
    const marks = [];
    let nonFinite = 0;
    for (const tr of this.panel.traces) {
      const k = tr.y2 ? 1 : 0;
      ctx.strokeStyle = tr.color === "#000000" ? col.ink : tr.color; // black reads on a dark page as its ink
      ctx.lineWidth = tr.width || 2;
      ctx.setLineDash(DASH[tr.dash] || []);
      ctx.beginPath();
      let pen = false;
      for (let i = i0; i < n; i++) {
        const v = ring.at(tr.field, i);
        if (Number.isNaN(v)) {
          pen = false;
          if (ring.nonFinite(tr.field, i)) {
            nonFinite += 1;
            marks.push([X(ring.at(T, i)), M.t, 1]);
          }
          continue;
        }
        const x = X(ring.at(T, i));
        let y = Y(v, k);
        if (y < yTop) {
          y = yTop;
          marks.push([x, M.t, 1]);
        } else if (y > yBot) {
          y = yBot;
          marks.push([x, M.t + ph, -1]);
        }
        if (pen) ctx.lineTo(x, y);
        else ctx.moveTo(x, y);
        pen = true;
        pts++;
      }
      ctx.stroke();
    }
    ctx.setLineDash([]);
    if (marks.length) {
      ctx.fillStyle = "#a63d00";
      let lastX = -Infinity;
      for (const [x, y, dir] of marks) {
        if (Math.abs(x - lastX) < 6) continue; // one marker per few pixels
        lastX = x;
        ctx.beginPath();
        ctx.moveTo(x, y + (dir > 0 ? 0 : 0));
        ctx.lineTo(x - 4, y + dir * 7);
        ctx.lineTo(x + 4, y + dir * 7);
        ctx.closePath();
        ctx.fill();
      }
    }
    const hovered = hoverT != null && hoverT >= t0 && hoverT <= t1;
    if (hovered) {
      ctx.strokeStyle = col.cursor;
      ctx.beginPath();
      ctx.moveTo(X(hoverT), M.t);
      ctx.lineTo(X(hoverT), M.t + ph);
      ctx.stroke();
    }
    ctx.restore();
    if (hovered) {
      // the time under the cursor, on the time axis
      const label = `t = ${fmtTick(hoverT, xt.step / 10)} s`;
      const w = ctx.measureText(label).width + 8;
      const x = Math.min(Math.max(X(hoverT) - w / 2, ml), ml + pw - w);
      ctx.fillStyle = col.bg;
      ctx.fillRect(x, M.t + ph + 2, w, 15);
      ctx.strokeStyle = col.frame;
      ctx.strokeRect(x, M.t + ph + 2, w, 15);
      ctx.fillStyle = col.text;
      ctx.textAlign = "center";
      ctx.textBaseline = "top";
      ctx.fillText(label, x + w / 2, M.t + ph + 4);
    }
    this.hoverLabel = hovered ? `t = ${fmtTick(hoverT, xt.step / 10)} s` : "";
    this.points = pts;
    const clipped = rr[0].clipped + rr[1].clipped;
    const extreme = Math.abs(rr[0].extreme || 0) >= Math.abs(rr[1].extreme || 0) ? rr[0].extreme : rr[1].extreme;
    this.clip = { count: clipped, extreme: clipped ? extreme : null, yr, nonFinite };
    // legend read-out: values at the hover time, else the latest (4 times a second: text changes
    // cost a layout)
    const now = performance.now();
    // a skipped read-out is owed: LiveCharts draws once more when the 250 ms are over, so the last
    // values and the clip caption are shown even when no further sample comes
    this.readoutOwed = Boolean(n) && hoverT == null && now - (this.readoutAt || 0) < 250;
    if (n && (hoverT != null || !(now - (this.readoutAt || 0) < 250))) {
      this.readoutAt = now;
      const idx = hoverT != null ? Math.min(n - 1, firstAtOrAfter(ring, hoverT)) : n - 1;
      this.panel.traces.forEach((tr, j) => {
        const k = tr.y2 ? 1 : 0;
        const v = ring.at(tr.field, idx);
        // below 0.5 % of the axis span a value is drawn on the zero line: shown as 0 (no "-0.0000")
        this.values[j].textContent = fmtWithUnit(v, tr.unit, 3, (yr[k][1] - yr[k][0]) * 5e-3);
      });
      const parts = [];
      if (clipped) parts.push(`${clipped} value${clipped > 1 ? "s" : ""} outside the view (up to ${fmtWithUnit(extreme, "", 3)})`);
      if (nonFinite) parts.push(`${nonFinite} non-finite (gaps)`);
      const text = parts.length ? `⚠ ${parts.join(", ")}` : "";
      if (this.clipMark.textContent !== text) {
        this.clipMark.textContent = text;
        this.clipMark.title = clipped ? "a few values lie far outside the rest: the view is clipped to the bulk of the data and the clipped points are marked with red triangles at the edge" : "";
      }
    }
    this.geom = { t0, t1, pw, ml, mr, labelW: [widest(0), hasY2 ? widest(1) : 0], W };
  }
}

export class LiveCharts {
  /**
   * @param {HTMLElement} container
   * @param {{recordDraw: (ms: number) => void, recordLatency: (ms: number, n: number) => void} | null} [stats]
   *   where the page's measurements go (latency and draw time), when they are asked for
   */
  constructor(container, stats = null) {
    this.container = container;
    this.stats = stats;
    this.charts = PANELS.map((p) => new Chart(container, p));
    this.windowS = 30;
    this.paused = false;
    this.ring = null;
    this.tEnd = 0;
    this.pendingSince = null; // receipt time of the oldest sample not drawn yet
    this.pendingCount = 0;
    this.frames = 0;
    this.hoverT = null;
    this._draw = () => this._frame();
    /** @type {{t0: number, t1: number} | null} a zoomed or panned time range [s] shown instead of the live window */
    this.view = null;
    /** @type {{x: number, t0: number, t1: number, moved: boolean, id: number, chart: Chart} | null} */
    this.drag = null;
    /** @type {((v: {t0: number, t1: number} | null) => void) | null} told when the view leaves or rejoins the live window */
    this.onView = null;
    const colours = () => {
      const col = chartColours();
      for (const c of this.charts) c.colours = col;
      this.request(true);
    };
    colours();
    onThemeChange(colours);
    for (const c of this.charts) {
      /** the robot time [s] under a pointer, or null outside the plot @param {MouseEvent} ev */
      const timeAt = (ev) => {
        const g = c.geom;
        if (!g) return null;
        const r = c.canvas.getBoundingClientRect();
        const f = (ev.clientX - r.left - g.ml) / g.pw;
        return f >= 0 && f <= 1 ? g.t0 + f * (g.t1 - g.t0) : null;
      };
      c.canvas.addEventListener("pointermove", (ev) => {
        const d = this.drag;
        if (d && d.chart === c && c.geom) {
          // drag: pan the time axis of every panel with the pointer
          const dt = ((ev.clientX - d.x) / c.geom.pw) * (d.t1 - d.t0);
          if (Math.abs(ev.clientX - d.x) > 3) d.moved = true;
          if (d.moved) this.setView(d.t0 - dt, d.t1 - dt);
        }
        this.hoverT = timeAt(ev);
        this.request();
      });
      c.canvas.addEventListener("pointerdown", (ev) => {
        if (ev.button !== 0 || !c.geom) return;
        this.drag = { x: ev.clientX, t0: c.geom.t0, t1: c.geom.t1, moved: false, id: ev.pointerId, chart: c };
        c.canvas.setPointerCapture(ev.pointerId);
        c.canvas.classList.add("dragging");
      });
      const endDrag = () => {
        this.drag = null;
        c.canvas.classList.remove("dragging");
      };
      c.canvas.addEventListener("pointerup", endDrag);
      c.canvas.addEventListener("pointercancel", endDrag);
      c.canvas.addEventListener("pointerleave", () => {
        this.hoverT = null;
        this.request();
      });
      // wheel: zoom the time axis about the time under the pointer
      c.canvas.addEventListener("wheel", (ev) => {
        const t = timeAt(ev);
        const g = c.geom;
        if (t == null || !g) return;
        ev.preventDefault();
        const k = Math.exp(Math.max(-1, Math.min(1, ev.deltaY / 300)));
        this.setView(t - (t - g.t0) * k, t + (g.t1 - t) * k);
      }, { passive: false });
      c.canvas.addEventListener("dblclick", () => this.setView(null));
      c.tools.addEventListener("click", (ev) => {
        const b = /** @type {HTMLElement} */ (ev.target).closest("button[data-download]");
        if (b) this.download(c, /** @type {"png" | "svg"} */ (/** @type {HTMLElement} */ (b).dataset.download));
      });
    }
    new ResizeObserver(() => {
      for (const c of this.charts) c.sizeDirty = true;
      this.request(true);
    }).observe(container);
  }

  /** Show this ring buffer (a robot's telemetry); redraws at once. @param {RingBuffer | null} ring */
  setRing(ring) {
    this.ring = ring;
    // the read-outs show this ring's values at the next frame, even if the previous ring's were
    // written less than 250 ms ago and this ring gets no new sample (a robot that stopped sending)
    for (const c of this.charts) c.readoutAt = 0;
    this.tEnd = ring && ring.length ? ring.last(T) : 0;
    this.request(true);
  }

  /** A new sample was appended to the ring. @param {number} receivedAt performance.now() at websocket receipt [ms] */
  notify(receivedAt) {
    if (this.paused) return;
    if (this.pendingSince === null) this.pendingSince = receivedAt;
    this.pendingCount += 1;
    this.request();
  }

  /** Redraw in the page's next frame (frameclock.js): at most 20 per second, so telemetry at 50 Hz is
   * batched and the page leaves CPU to the rest of the machine (the budget is receipt-to-draw < 100 ms);
   * `force` (a zoom, a resize, a new ring) draws at the next animation frame. */
  request(force = false) {
    if (force) this.forced = true;
    frameClock.request(this._draw, force);
  }

  points() {
    return this.charts.map((c) => c.points);
  }

  /**
   * Show the time range [t0, t1] [s] on every panel (zoom, pan), or the live window again (null).
   * @param {number | null} t0
   * @param {number} [t1]
   */
  setView(t0, t1 = 0) {
    if (t0 === null) this.view = null;
    else {
      // at least 0.05 s, at most a day; the samples kept decide what is drawn
      const mid = (t0 + t1) / 2;
      const half = Math.min(43200, Math.max(0.025, (t1 - t0) / 2));
      this.view = { t0: mid - half, t1: mid + half };
    }
    if (this.onView) this.onView(this.view);
    this.request(true);
  }

  /**
   * Save one panel as PNG (the canvas) or SVG (drawn again into an SVG context).
   * @param {Chart} c
   * @param {"png" | "svg"} format
   */
  download(c, format) {
    const name = `${c.panel.id}-${new Date().toISOString().replace(/[:.]/g, "-").slice(0, 19)}.${format}`;
    const save = (/** @type {Blob} */ blob) => {
      const a = document.createElement("a");
      a.href = URL.createObjectURL(blob);
      a.download = name;
      document.body.append(a);
      a.click();
      a.remove();
      setTimeout(() => URL.revokeObjectURL(a.href), 10_000);
    };
    this.lastDownload = name;
    if (format === "svg") {
      save(new Blob([this.svgOf(c)], { type: "image/svg+xml" }));
    } else {
      c.canvas.toBlob((blob) => blob && save(blob), "image/png");
    }
  }

  /** The SVG text of a panel as now shown. @param {Chart} c */
  svgOf(c) {
    const svg = new SvgContext(c.cssW, c.cssH);
    const g = c.geom;
    const t0 = g ? g.t0 : 0;
    const t1 = g ? g.t1 : this.windowS;
    c.draw(this.ring, t0, t1, null, svg);
    return svg.toString(c.colours.bg, c.panel.title);
  }

  _frame() {
    const t0 = performance.now();
    const ring = this.ring;
    if (!this.paused && ring && ring.length) this.tEnd = ring.last(T);
    let end = Math.max(this.windowS, this.tEnd);
    let start = end - this.windowS;
    if (this.view) ({ t0: start, t1: end } = this.view);
    for (const c of this.charts) c.draw(ring, start, end, this.hoverT);
    if (this.charts.some((c) => c.readoutOwed) && !this.owedTimer) {
      this.owedTimer = setTimeout(() => {
        this.owedTimer = null;
        this.request(true);
      }, 260);
    }
    this.frames += 1;
    this.forced = false;
    if (this.stats) this.stats.recordDraw(performance.now() - t0);
    if (this.pendingSince !== null) {
      const since = this.pendingSince;
      const count = this.pendingCount;
      this.pendingSince = null;
      this.pendingCount = 0;
      // the next frame starts after the browser painted this one: count the latency up to there
      if (this.stats) requestAnimationFrame(() => this.stats.recordLatency(performance.now() - since, count));
    }
  }
}

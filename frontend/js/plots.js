// @ts-check
// The history view: the paper's monitor panels as ONE Plotly figure with five subplots (one Plotly
// call draws them all), filled from the REST history. The live view is charts.js.
import { loadPlotly } from "./plotlyjs.js";
import { chartColours, isDark, onThemeChange } from "./theme.js";
import { fmtNum } from "./format.js";
import { OI, STYLE } from "./palette.js";
import { alignZeros, robustRange } from "./scale.js";

const T = "t_robot_s";

/**
 * One line of a panel: the telemetry field, its legend name and unit, its style; `y2` puts it on the
 * panel's right-hand axis.
 * @typedef {{field: string, name: string, unit: string, color: string, dash: string, width: number,
 *   y2?: boolean}} Trace
 */
/** The panels, top to bottom. @type {{id: string, title: string, y: string, y2?: string, traces: Trace[]}[]} */
export const PANELS = [
  {
    id: "v",
    title: "Linear velocity",
    y: "v [m/s]",
    traces: [
      { field: "v_mps", name: "v (actual)", unit: "m/s", ...STYLE.actual },
      { field: "v_r_mps", name: "v_r (reference)", unit: "m/s", ...STYLE.reference },
    ],
  },
  {
    id: "w",
    title: "Angular velocity",
    y: "ω [rad/s]",
    traces: [
      { field: "omega_radps", name: "ω (actual)", unit: "rad/s", ...STYLE.actual },
      { field: "omega_r_radps", name: "ω_r (reference)", unit: "rad/s", ...STYLE.reference },
    ],
  },
  {
    id: "ev",
    title: "Velocity errors",
    y: "e_v [m/s]",
    y2: "e_ω [rad/s]",
    traces: [
      { field: "e_v_mps", name: "e_v = v − v_r", unit: "m/s", color: OI.blue, dash: "solid", width: 2 },
      { field: "e_omega_radps", name: "e_ω = ω − ω_r", unit: "rad/s", color: OI.orange, dash: "dot", width: 2, y2: true },
    ],
  },
  {
    id: "exy",
    title: "Tracking errors",
    y: "e_x, e_y [m]",
    y2: "e_θ [rad]",
    traces: [
      { field: "e_x_m", name: "e_x", unit: "m", color: OI.blue, dash: "solid", width: 2 },
      { field: "e_y_m", name: "e_y", unit: "m", color: OI.orange, dash: "dash", width: 2 },
      { field: "e_theta_rad", name: "e_θ", unit: "rad", color: OI.purple, dash: "dot", width: 2, y2: true },
    ],
  },
  {
    id: "dist",
    title: "Distance",
    y: "distance [m]",
    traces: [
      { field: "distance_from_start_m", name: "from start", unit: "m", color: OI.sky, dash: "solid", width: 2 },
      { field: "distance_to_goal_m", name: "to goal", unit: "m", color: OI.black, dash: "dash", width: 2 },
    ],
  },
];

export const PLOT_FIELDS = [T, ...new Set(PANELS.flatMap((p) => p.traces.map((t) => t.field)))];
/** flat list of traces in figure order: {panel index, trace spec} */
export const TRACES = PANELS.flatMap((p, pi) => p.traces.map((tr) => ({ pi, ...tr })));

/** A field's stored samples: times (robot [s] or wall clock) and values (null: not finite).
 * @typedef {{t: number[], v: (number | null)[]}} Series */
/** A Plotly layout or trace (a plain object Plotly reads). @typedef {Record<string, any>} PlotlyObject */

const CONFIG = { displaylogo: false, responsive: true, modeBarButtonsToRemove: ["toImage", "sendDataToCloud"] };

/**
 * A history layout in the page's colour scheme (dark when the system asks for it): text, grid and
 * backgrounds from the style sheet's variables.
 * @param {PlotlyObject} layout
 */
function themed(layout) {
  const col = chartColours();
  layout.font = { ...(layout.font || {}), color: col.text };
  layout.plot_bgcolor = col.bg;
  for (const [k, ax] of Object.entries(layout)) {
    if (/^[xy]axis\d*$/.test(k) && ax && typeof ax === "object") {
      ax.gridcolor = col.grid;
      ax.zerolinecolor = col.zero;
      ax.linecolor = col.frame;
    }
    if (/^legend\d*$/.test(k) && ax && typeof ax === "object") ax.bgcolor = isDark() ? "rgba(28,32,38,0.7)" : "rgba(255,255,255,0.7)";
  }
  return layout;
}

/** Axis names of panel i: primary x/y and the secondary y (overlaying) if the panel has one. @param {number} i */
function axesOf(i) {
  const n = i + 1;
  return { x: n === 1 ? "x" : `x${n}`, y: n === 1 ? "y" : `y${n}`, y2: `y${PANELS.length + n}` };
}

const axisKey = (/** @type {string} */ name) => name.replace(/^x/, "xaxis").replace(/^y/, "yaxis");

/** @type {Record<string, string>} */
const X_TITLE = { robot: "robot time t [s]", wall: "wall-clock time (local)" };

/**
 * @param {number[]} range the x range shown
 * @param {number} cols panels per row
 * @param {string} [axis] "robot" | "wall"
 * @returns {PlotlyObject}
 */
function layoutFor(range, cols, axis = "robot") {
  const rows = Math.ceil(PANELS.length / cols);
  const gapX = cols > 1 ? 0.11 : 0;
  const gapY = cols > 1 ? 0.1 : 0.06;
  const w = (1 - gapX * (cols - 1)) / cols;
  const h = (1 - gapY * (rows - 1)) / rows;
  /** @type {PlotlyObject} */
  const layout = {
    margin: { l: 60, r: 60, t: 44, b: 44 },
    paper_bgcolor: "rgba(0,0,0,0)",
    plot_bgcolor: "#fff",
    hovermode: "x",
    uirevision: "keep",
    showlegend: true,
    annotations: [],
    datarevision: 0,
  };
  PANELS.forEach((p, i) => {
    const row = Math.floor(i / cols);
    const col = i % cols;
    const x0 = col * (w + gapX);
    const y1 = 1 - row * (h + gapY);
    const ax = axesOf(i);
    layout[axisKey(ax.x)] = {
      domain: [x0, x0 + w], anchor: ax.y, range: range.slice(), zeroline: false,
      title: { text: X_TITLE[axis], standoff: 4, font: { size: 11 } },
      ...(axis === "wall" ? { type: "date" } : {}),
    };
    layout[axisKey(ax.y)] = {
      domain: [y1 - h, y1], anchor: ax.x, title: { text: p.y, font: { size: 11 } }, zeroline: true,
      zerolinecolor: "#bbb", automargin: true, exponentformat: "e",
    };
    if (p.y2) {
      layout[axisKey(ax.y2)] = {
        overlaying: ax.y, side: "right", anchor: ax.x, title: { text: p.y2, font: { size: 11 } }, zeroline: false, automargin: true, exponentformat: "e", tickmode: "auto",
        showgrid: false,
      };
    }
    const legend = i === 0 ? "legend" : `legend${i + 1}`;
    layout[legend] = {
      x: x0 + w, xanchor: "right", y: y1, yanchor: "bottom", orientation: "h", font: { size: 11 },
      bgcolor: "rgba(255,255,255,0.7)",
    };
    layout.annotations.push({
      text: `<b>${p.title}</b>`, x: x0, xanchor: "left", y: y1, yanchor: "bottom", xref: "paper", yref: "paper",
      showarrow: false, font: { size: 13 },
    });
  });
  return layout;
}

/** @returns {PlotlyObject[]} */
function traceObjects() {
  return TRACES.map((tr) => {
    const ax = axesOf(tr.pi);
    return {
      type: "scatter",
      mode: "lines",
      name: tr.name,
      x: /** @type {number[]} */ ([]),
      y: /** @type {(number | null)[]} */ ([]),
      xaxis: ax.x,
      yaxis: tr.y2 ? ax.y2 : ax.y,
      legend: tr.pi === 0 ? "legend" : `legend${tr.pi + 1}`,
      line: { color: tr.color, dash: tr.dash, width: tr.width, simplify: true },
      hovertemplate: `%{y:.4~g} ${tr.unit || ""}<extra>${tr.name}</extra>`,
    };
  });
}

/** y range [lo, hi] padded by 6 % (a flat signal gets ±0.001). @param {number} lo @param {number} hi */
function padded(lo, hi) {
  if (!Number.isFinite(lo)) return [-1, 1];
  if (hi - lo < 0.002) return [(lo + hi) / 2 - 0.001, (lo + hi) / 2 + 0.001];
  const pad = (hi - lo) * 0.06;
  return [lo - pad, hi + pad];
}

/**
 * Scale every panel to the bulk of its data: non-finite values (null in JSON) and outliers far outside
 * the rest are left out of the axis range and drawn as markers on the panel's edge instead (their
 * value in the hover). Two-axis panels share their zero. Returns {ranges, markTraces, counts}.
 * @param {Record<string, Series>} series
 */
function guard(series) {
  /** @type {Record<number, number[][]>} */
  const ranges = {};
  /** @type {PlotlyObject[]} */
  const markTraces = [];
  const counts = { nonFinite: 0, clipped: 0, panels: new Set() };
  PANELS.forEach((p, pi) => {
    const axes = [0, 1].map((k) => {
      /** @type {number[]} */
      const vals = [];
      for (const tr of p.traces) {
        if (!!tr.y2 !== (k === 1)) continue;
        const s = series[tr.field];
        if (!s || !s.v) continue;
        for (const v of s.v) if (typeof v === "number" && Number.isFinite(v)) vals.push(v);
      }
      return robustRange(vals);
    });
    let lim = axes.map((r) => padded(r.lo, r.hi));
    if (p.y2 && Number.isFinite(axes[0].lo) && Number.isFinite(axes[1].lo)) lim = alignZeros(lim[0], lim[1]);
    ranges[pi] = lim;
    const ax = axesOf(pi);
    for (const tr of p.traces) {
      const k = tr.y2 ? 1 : 0;
      const [lo, hi] = lim[k];
      const s = series[tr.field];
      if (!s || !s.v) continue;
      /** @type {number[]} */
      const mx = [];
      /** @type {number[]} */
      const my = [];
      /** @type {string[]} */
      const mt = [];
      /** @type {string[]} */
      const sym = [];
      s.v.forEach((v, i) => {
        const finite = typeof v === "number" && Number.isFinite(v);
        if (finite && v >= lo && v <= hi) return;
        mx.push(s.t[i]);
        if (!finite) {
          counts.nonFinite += 1;
          my.push(hi);
          mt.push(`${tr.name}: not a finite number`);
          sym.push("x");
        } else {
          counts.clipped += 1;
          my.push(v > hi ? hi : lo);
          mt.push(`${tr.name} = ${fmtNum(v, 4)} ${tr.unit || ""} (outside the view)`);
          sym.push(v > hi ? "triangle-up" : "triangle-down");
        }
        counts.panels.add(p.title);
      });
      if (mx.length) {
        markTraces.push({
          type: "scatter", mode: "markers", name: `${tr.name}: outside the view`, meta: "mark", x: mx, y: my,
          text: mt, hovertemplate: "%{text}<extra></extra>", xaxis: ax.x, yaxis: tr.y2 ? ax.y2 : ax.y,
          marker: { color: "#a63d00", size: 9, symbol: sym, line: { width: 1, color: "#fff" } },
          legend: pi === 0 ? "legend" : `legend${pi + 1}`, showlegend: false, cliponaxis: false,
        });
      }
    }
  });
  return { ranges, markTraces, counts };
}

/** Unix seconds as the milliseconds a Plotly date axis shows as this browser's local time. @param {number} tS */
function localMs(tS) {
  const ms = tS * 1000;
  return ms - new Date(ms).getTimezoneOffset() * 60_000;
}

/** The series with their x values (unix s) as local-time milliseconds for a date axis.
 * @param {Record<string, Series>} series */
function wallClockSeries(series) {
  /** @type {Record<string, Series>} */
  const out = {};
  for (const [k, s] of Object.entries(series)) out[k] = s && s.t ? { ...s, t: s.t.map(localMs) } : s;
  return out;
}

export class TimePlots {
  /** @param {HTMLElement} el the figure's element */
  constructor(el) {
    this.el = el;
    this.windowS = 30;
    /** @type {PlotlyObject[] | null} */
    this.data = null;
    /** @type {PlotlyObject | null} */
    this.layout = null;
    this.cols = 2;
    /** @type {{text: string, nonFinite?: number, clipped?: number, panels?: string[]}} what the panels leave out */
    this.marks = { text: "" };
    this.axis = "robot";
    onThemeChange(() => {
      if (this.layout) this._draw();
    });
  }

  async _draw() {
    this.layout.datarevision += 1;
    themed(this.layout);
    const plotly = await loadPlotly();
    await plotly.react(this.el, this.data, this.layout, CONFIG);
  }

  /** Save the figure as PNG or SVG (Plotly's own export, at the size shown). @param {"png" | "svg"} format */
  download(format) {
    if (!this.layout) return Promise.resolve();
    const name = `history-${new Date().toISOString().replace(/[:.]/g, "-").slice(0, 19)}`;
    this.lastDownload = `${name}.${format}`;
    return loadPlotly().then((plotly) => plotly.downloadImage(this.el, { format, filename: name }));
  }

  /**
   * Draw a past range from the REST history ({field: {t: [...], v: [...]}}); returns #points.
   * `axis` "robot": t is robot time [s] (one run); "wall": t is wall-clock time [unix s], drawn on a date
   * axis in local time, so the runs of a range that spans a restart follow each other instead of
   * being drawn on top of each other (robot time starts again at 0 in each run).
   * @param {Record<string, Series>} series
   * @param {string} [axis] "robot" | "wall"
   * @returns {Promise<number>}
   */
  async showSeries(series, axis = "robot") {
    if (axis === "wall") series = wallClockSeries(series);
    this.axis = axis;
    let tMin = Infinity;
    let tMax = -Infinity;
    let total = 0;
    for (const s of Object.values(series)) {
      if (s.t && s.t.length) {
        tMin = Math.min(tMin, s.t[0]);
        tMax = Math.max(tMax, s.t[s.t.length - 1]);
        total += s.t.length;
      }
    }
    // a robot that sends v, v_r, ω, ω_r but not the errors (an ESP32 posting the short aliases): the
    // errors by their definition, as in the live view
    series = { ...series };
    for (const [e, a, b] of [["e_v_mps", "v_mps", "v_r_mps"], ["e_omega_radps", "omega_radps", "omega_r_radps"]]) {
      const sa = series[a];
      const sb = series[b];
      if ((!series[e] || !(series[e].t || []).length) && sa && sb && sa.t && sb.t && sa.t.length === sb.t.length &&
          sa.t.every((/** @type {number} */ t, /** @type {number} */ i) => t === sb.t[i])) {
        series[e] = { t: sa.t, v: sa.v.map((/** @type {number | null} */ v, /** @type {number} */ i) => (typeof v === "number" && typeof sb.v[i] === "number" ? v - sb.v[i] : null)) };
      }
    }
    this.data = traceObjects();
    TRACES.forEach((tr, k) => {
      const s = series[tr.field] || { t: [], v: [] };
      this.data[k].x = s.t;
      this.data[k].y = s.v;
    });
    // panels tall enough to read: about 260 px each (one column on a phone)
    this.cols = this.el.parentElement && this.el.parentElement.clientWidth < 700 ? 1 : 2;
    const rows = Math.ceil(PANELS.length / this.cols);
    this.el.style.height = `${rows * (this.cols > 1 ? 270 : 250) + 90}px`;
    const minSpan = axis === "wall" ? 1000 : 1; // 1 s (wall-clock x values are in ms)
    const empty = axis === "wall" ? [localMs(Date.now() / 1000 - this.windowS), localMs(Date.now() / 1000)] : [0, this.windowS];
    this.layout = layoutFor(Number.isFinite(tMin) ? [tMin, Math.max(tMax, tMin + minSpan)] : empty, this.cols, axis);
    const g = guard(series);
    PANELS.forEach((p, pi) => {
      const ax = axesOf(pi);
      this.layout[axisKey(ax.y)].range = g.ranges[pi][0];
      this.layout[axisKey(ax.y)].autorange = false;
      if (p.y2) {
        this.layout[axisKey(ax.y2)].range = g.ranges[pi][1];
        this.layout[axisKey(ax.y2)].autorange = false;
      }
    });
    this.data.push(...g.markTraces);
    const parts = [];
    if (g.counts.nonFinite) parts.push(`${g.counts.nonFinite} non-finite value${g.counts.nonFinite > 1 ? "s" : ""} (× at the top edge)`);
    if (g.counts.clipped) parts.push(`${g.counts.clipped} outlier${g.counts.clipped > 1 ? "s" : ""} far outside the rest (▲▼ at the edge)`);
    this.marks = { ...g.counts, panels: [...g.counts.panels],
      text: parts.length ? `⚠ Not scaled into the panels: ${parts.join("; ")}, in ${[...g.counts.panels].join(", ")}. Hover a marker for its value.` : "" };
    await this._draw();
    return total;
  }
}

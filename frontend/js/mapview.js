// @ts-check
// Map panel: the occupancy grid (with inflation shading) is rendered ONCE into an offscreen
// canvas; each animation frame only the overlays (paths, trajectories, scan, robot, goal,
// obstacles) are redrawn on a second canvas stacked above it.
import { gridImage, knownBounds, normaliseGrid } from "./mapgrid.js";
import { drawWaypoints } from "./mission.js";
import { STYLE } from "./palette.js";
import { firstAtOrAfter } from "./ring.js";
import { frameClock } from "./frameclock.js";

const MARGIN = { l: 48, r: 10, t: 10, b: 34 };
/** Without a map, the frame is the trail's extent widened by this fraction of its size on each side, */
const TRAIL_MARGIN = 0.15;
/** and at least this much [m] on each side (a robot at rest still gets a readable frame). */
const TRAIL_MIN_MARGIN_M = 1.0;

/**
 * The extent of a robot's trail: the ring's (x_m, y_m) from robot time `t0`, and the pose; null if nothing
 * is known of where the robot is.
 * @param {RingBuffer | undefined} ring
 * @param {number} t0 robot time the trail is drawn from [s]
 * @param {Pose | null | undefined} pose
 * @returns {Bounds | null}
 */
export function trailExtent(ring, t0, pose) {
  let x0 = Infinity;
  let x1 = -Infinity;
  let y0 = Infinity;
  let y1 = -Infinity;
  if (ring && ring.cols.x_m && ring.cols.y_m) {
    const i0 = Number.isFinite(t0) ? firstAtOrAfter(ring, t0) : 0;
    for (let i = i0; i < ring.length; i++) {
      const x = ring.at("x_m", i);
      const y = ring.at("y_m", i);
      if (!Number.isFinite(x) || !Number.isFinite(y)) continue;
      if (x < x0) x0 = x;
      if (x > x1) x1 = x;
      if (y < y0) y0 = y;
      if (y > y1) y1 = y;
    }
  }
  if (pose && Number.isFinite(pose.x) && Number.isFinite(pose.y)) {
    x0 = Math.min(x0, pose.x);
    x1 = Math.max(x1, pose.x);
    y0 = Math.min(y0, pose.y);
    y1 = Math.max(y1, pose.y);
  }
  return x1 >= x0 && y1 >= y0 ? { x0, x1, y0, y1 } : null;
}

/**
 * The frame that shows a trail of extent `b`: widened by TRAIL_MARGIN of its size on each side, at least
 * TRAIL_MIN_MARGIN_M.
 * @param {Bounds} b
 * @returns {Bounds}
 */
export function trailFrame(b) {
  const mx = Math.max(TRAIL_MIN_MARGIN_M, TRAIL_MARGIN * (b.x1 - b.x0));
  const my = Math.max(TRAIL_MIN_MARGIN_M, TRAIL_MARGIN * (b.y1 - b.y0));
  return { x0: b.x0 - mx, x1: b.x1 + mx, y0: b.y0 - my, y1: b.y1 + my };
}

/** @param {Bounds} inner @param {Bounds} outer */
function inside(inner, outer) {
  return inner.x0 >= outer.x0 && inner.x1 <= outer.x1 && inner.y0 >= outer.y0 && inner.y1 <= outer.y1;
}

/** @typedef {import("./ring.js").RingBuffer} RingBuffer */
/** A pose in the map frame [m, m, rad]. @typedef {{x: number, y: number, theta: number}} Pose */
/** Coordinates of a line's vertices [m]. @typedef {{x: number[], y: number[]}} XY */
/** A line's style (palette.js). @typedef {{color: string, width?: number, dash?: string}} LineStyle */
/** An obstacle of the world (docs/dashboard.md). @typedef {{id: string, shape?: string, x_m: number, y_m: number,
 *   radius_m?: number, width_m?: number, height_m?: number, yaw_rad?: number}} Obstacle */
/** Another robot on the same map. @typedef {{id: string, colour: string, ring: RingBuffer, trailFrom: number,
 *   pose: Pose}} OtherRobot */
/**
 * What the overlay draws (each part replaced by `update`).
 * @typedef {{globalPath?: XY | null, localPlan?: XY | null, scan?: XY | null, robot?: Pose | null,
 *   truePose?: Pose | null, goal?: {x: number, y: number, theta?: number | null} | null,
 *   obstacles?: Obstacle[], ring?: RingBuffer, trailFrom?: number, others?: OtherRobot[],
 *   waypoints?: import("./mission.js").MapWaypoint[], waypointIndex?: number | null}} Layers
 */
/**
 * What a click or drag on the map does, and what the panel around the map hears of it.
 * @typedef {{getMode: () => string, onGoal: (x: number, y: number, theta: number | null) => any,
 *   onAddObstacle: (x: number, y: number) => any, onMoveObstacle: (id: string, x: number, y: number) => any,
 *   onRemoveObstacle: (id: string) => any, onInfo: (text: string) => void, onFollowOff?: () => void,
 *   onWaypoint?: (x: number, y: number, theta: number | null) => any}} Handlers
 */
/** @typedef {import("./mapgrid.js").Grid} Grid */
/** @typedef {import("./mapgrid.js").Bounds} Bounds */
/** The view: scale [px/m], world corner shown top-left, canvas offsets and sizes.
 * @typedef {{s: number, x0: number, y1: number, ox: number, oy: number, wM: number, hM: number, cssW: number,
 *   cssH: number, bw: number, bh: number}} View */
/** @type {Record<string, number[]>} */
const DASHES = { solid: [], dash: [8, 5], dot: [2, 4], dashdot: [9, 4, 2, 4] };
const PHONE = typeof window !== "undefined" && window.matchMedia ? window.matchMedia("(max-width: 700px)") : null;

/**
 * A round step (1, 2, 5 times a power of ten) giving about `target` steps over `span`.
 * @param {number} span
 * @param {number} target
 */
function niceStep(span, target) {
  const raw = span / target;
  const p = 10 ** Math.floor(Math.log10(raw));
  for (const m of [1, 2, 5, 10]) if (m * p >= raw) return m * p;
  return 10 * p;
}

export class MapView {
  /**
   * @param {HTMLCanvasElement} base grid + axes layer
   * @param {HTMLCanvasElement} overlay dynamic layer, receives the pointer events
   * @param {Handlers} handlers what a click or drag does (getMode: "goal" | "mission" | "add" | "remove" | "pan")
   */
  constructor(base, overlay, handlers) {
    this.base = base;
    this.overlay = overlay;
    this.h = handlers;
    /** @type {Grid | null} */
    this.grid = null;
    /** @type {HTMLCanvasElement | null} offscreen canvas, one pixel per cell */
    this.gridImage = null;
    /** @type {View | null} */
    this.view = null;
    /** @type {Layers} */
    this.layers = {};
    /** @type {Bounds | null} the known part of the map (not unknown cells); without a map, the trail's frame */
    this.known = null;
    /** what the view shows where a map would be while it has none (the panel says why) */
    this.noMapText = "waiting for the robot's map…";
    this.trailFits = 0; // how many times the frame was widened to the trail (no map)
    /** @type {Bounds | null} what zoom and pan ask to show (null: the known part) */
    this.zoomBounds = null;
    /** @type {any} the drag under way (goal, obstacle or pan), or null */
    this.drag = null;
    this.dirty = true;
    this._draw = () => {
      if (this.dirty) this._drawOverlay();
    };
    this.gridDraws = 0; // how many times the grid was rendered (tests assert it stays at 1 per map)
    this.mapsSet = 0; // how many maps were handed to setMap (a robot selection or a map message)
    this.overlayDraws = 0;
    this.inflationRadius = 0.35;
    this.robotRadius = 0.2;
    this.follow = false; // keep the selected robot in the middle of the view
    this.occupiedCells = 0; // occupied cells (>= 65) of the map shown
    /** @type {number | null} its revision (a map built while driving), null for a static map */
    this.revision = null;
    this.drawnPoses = { estimate: false, truth: false }; // the pose markers of the last overlay frame
    this.pans = 0;
    this._bindPointer();
    new ResizeObserver(() => this._resize()).observe(overlay.parentElement);
  }

  /**
   * Show a map (its grid is rendered once, here); false if it is not one.
   * @param {Record<string, any> | null} msg
   */
  setMap(msg) {
    const grid = normaliseGrid(msg);
    if (!grid) return false;
    this.mapsSet += 1;
    if (grid.inflationRadius > 0) this.inflationRadius = grid.inflationRadius;
    if (grid.robotRadius > 0) this.robotRadius = grid.robotRadius;
    const sameMap = this.grid && this.grid.width === grid.width && this.grid.height === grid.height &&
      this.grid.x0 === grid.x0 && this.grid.y0 === grid.y0;
    if (!sameMap) this.zoomBounds = null;
    this.grid = grid;
    let occupied = 0;
    for (let i = 0; i < grid.data.length; i++) if (grid.data[i] >= 65) occupied += 1;
    this.occupiedCells = occupied;
    this.revision = Number.isInteger(msg.revision) ? msg.revision : null;
    this.known = knownBounds(grid);
    this.gridImage = gridImage(grid, this.robotRadius, this.inflationRadius);
    this.gridDraws += 1;
    this._resize();
    return true;
  }

  clear() {
    this.known = null;
    this.zoomBounds = null;
    this.grid = null;
    this.occupiedCells = 0;
    this.revision = null;
    this.gridImage = null;
    this.layers = {};
    this._resize();
  }

  /** What the map area says while there is no map. @param {string} text */
  setNoMapText(text) {
    if (text === this.noMapText) return;
    this.noMapText = text;
    if (!this.grid && this.view) this._drawBase();
  }

  /** Replace overlay data (the parts given). @param {Layers} partial */
  update(partial) {
    Object.assign(this.layers, partial);
    if (!this.grid) this._fitTrail();
    this.requestDraw();
  }

  /**
   * Without a map, the frame follows the trail: once the trail (or the pose) leaves the frame, the frame
   * becomes the trail's extent with a margin (so it is re-laid only as the trail grows, not every sample).
   */
  _fitTrail() {
    const L = this.layers;
    const extent = trailExtent(L.ring, L.trailFrom ?? -Infinity, L.robot);
    if (!extent || (this.known && inside(extent, this.known))) return;
    this.known = trailFrame(extent);
    this.trailFits += 1;
    this._resize();
  }

  requestDraw() {
    this.dirty = true;
    // overlays change at the lidar/TEB rate (10 Hz) and with the pose: drawn in the page's frames (20 per
    // second at most, with the plots: frameclock.js), at once while something is dragged
    frameClock.request(this._draw, Boolean(this.drag));
  }

  /** @param {number} x @param {number} y [m] @returns {[number, number]} canvas [px] */
  worldToCanvas(x, y) {
    const v = this.view;
    return [v.ox + (x - v.x0) * v.s, v.oy + (v.y1 - y) * v.s];
  }

  /** @param {number} px @param {number} py [px] @returns {[number, number]} world [m] */
  canvasToWorld(px, py) {
    const v = this.view;
    return [v.x0 + (px - v.ox) / v.s, v.y1 - (py - v.oy) / v.s];
  }

  _resize() {
    const parent = this.overlay.parentElement;
    const cssW = Math.max(200, parent.clientWidth);
    // the map's own aspect ratio sets the height, up to the CSS max-height (no blank bands above and
    // below the map; the known part of the map decides, so zooming and panning keep the height)
    const b = this.known || { x0: 0, y0: 0, x1: 10, y1: 10 };
    const plotW = cssW - MARGIN.l - MARGIN.r;
    const maxH = parseFloat(getComputedStyle(parent).maxHeight) || (PHONE && PHONE.matches ? 0.75 * window.innerHeight : 640);
    const want = Math.round(Math.min(Math.max(200, plotW * ((b.y1 - b.y0) / (b.x1 - b.x0)) + MARGIN.t + MARGIN.b), maxH));
    if (Math.abs(parent.clientHeight - want) > 1) parent.style.height = `${want}px`;
    const cssH = Math.max(200, parent.clientHeight);
    const dpr = window.devicePixelRatio || 1;
    for (const c of [this.base, this.overlay]) {
      c.width = Math.round(cssW * dpr);
      c.height = Math.round(cssH * dpr);
      c.style.width = `${cssW}px`;
      c.style.height = `${cssH}px`;
      c.getContext("2d").setTransform(dpr, 0, 0, dpr, 0, 0);
    }
    this.cssW = cssW;
    this.cssH = cssH;
    this._layout();
  }

  /** The view: the wanted bounds (zoom/pan, else the known part of the map), widened to fill the canvas. */
  _layout() {
    const { cssW, cssH } = this;
    // fit the known part of the map (SLAM maps are mostly "unknown" around the building)
    const b = this.zoomBounds || this.known || { x0: 0, y0: 0, x1: 10, y1: 10 };
    const plotW = cssW - MARGIN.l - MARGIN.r;
    const plotH = cssH - MARGIN.t - MARGIN.b;
    const s = Math.min(plotW / (b.x1 - b.x0), plotH / (b.y1 - b.y0));
    const wM = plotW / s;
    const hM = plotH / s;
    const cx = (b.x0 + b.x1) / 2;
    const cy = (b.y0 + b.y1) / 2;
    this.view = { s, x0: cx - wM / 2, y1: cy + hM / 2, ox: MARGIN.l, oy: MARGIN.t, wM, hM, cssW, cssH,
      bw: b.x1 - b.x0, bh: b.y1 - b.y0 };
    this._drawBase();
    this._drawOverlay();
  }

  /** Move the view by (dx, dy) metres (a pan; the zoom stays). @param {number} dx @param {number} dy */
  pan(dx, dy) {
    const b = /** @type {Bounds | null} */ (this.zoomBounds || this.known);
    if (!b) return;
    this.zoomBounds = { x0: b.x0 + dx, x1: b.x1 + dx, y0: b.y0 + dy, y1: b.y1 + dy };
    this._layout();
  }

  /** Centre the view on (x, y), keeping the zoom. @param {number} x @param {number} y [m] */
  centreOn(x, y) {
    const b = this.zoomBounds || this.known;
    if (!b) return;
    const w = b.x1 - b.x0;
    const h = b.y1 - b.y0;
    this.zoomBounds = { x0: x - w / 2, x1: x + w / 2, y0: y - h / 2, y1: y + h / 2 };
    this._layout();
  }

  _drawBase() {
    const ctx = this.base.getContext("2d");
    const v = this.view;
    ctx.clearRect(0, 0, v.cssW, v.cssH);
    ctx.fillStyle = "#f4f4f4";
    ctx.fillRect(v.ox, v.oy, v.wM * v.s, v.hM * v.s);
    if (this.gridImage) {
      const g = this.grid;
      const [gx, gy] = this.worldToCanvas(g.x0, g.y0 + g.height * g.resolution);
      ctx.save();
      ctx.beginPath();
      ctx.rect(v.ox, v.oy, v.wM * v.s, v.hM * v.s);
      ctx.clip();
      ctx.imageSmoothingEnabled = false;
      ctx.drawImage(this.gridImage, gx, gy, g.width * g.resolution * v.s, g.height * g.resolution * v.s);
      ctx.restore();
    } else {
      ctx.fillStyle = "#555";
      ctx.font = "14px system-ui, sans-serif";
      ctx.fillText(this.noMapText, v.ox + 12, v.oy + 24);
    }
    // axes with ticks and units
    ctx.strokeStyle = "#333";
    ctx.lineWidth = 1;
    ctx.strokeRect(v.ox, v.oy, v.wM * v.s, v.hM * v.s);
    ctx.fillStyle = "#222";
    ctx.font = "11px system-ui, sans-serif";
    const step = niceStep(Math.max(v.wM, v.hM), 6);
    ctx.textAlign = "center";
    ctx.textBaseline = "top";
    for (let x = Math.ceil(v.x0 / step) * step; x <= v.x0 + v.wM + 1e-9; x += step) {
      const [px] = this.worldToCanvas(x, 0);
      ctx.beginPath();
      ctx.moveTo(px, v.oy + v.hM * v.s);
      ctx.lineTo(px, v.oy + v.hM * v.s + 4);
      ctx.stroke();
      ctx.fillText(String(+x.toFixed(2)), px, v.oy + v.hM * v.s + 5);
    }
    ctx.fillText("x [m]", v.ox + (v.wM * v.s) / 2, v.oy + v.hM * v.s + 19);
    this.axisLabels = { x: [v.ox + (v.wM * v.s) / 2, v.oy + v.hM * v.s + 19], y: [Math.max(8, v.ox - 40), v.oy + (v.hM * v.s) / 2] };
    ctx.textAlign = "right";
    ctx.textBaseline = "middle";
    const y0 = v.y1 - v.hM;
    for (let y = Math.ceil(y0 / step) * step; y <= v.y1 + 1e-9; y += step) {
      const [, py] = this.worldToCanvas(0, y);
      ctx.beginPath();
      ctx.moveTo(v.ox - 4, py);
      ctx.lineTo(v.ox, py);
      ctx.stroke();
      ctx.fillText(String(+y.toFixed(2)), v.ox - 6, py);
    }
    ctx.save();
    ctx.translate(Math.max(8, v.ox - 40), v.oy + (v.hM * v.s) / 2);
    ctx.rotate(-Math.PI / 2);
    ctx.textAlign = "center";
    ctx.fillText("y [m]", 0, 0);
    ctx.restore();
  }

  /**
   * @param {CanvasRenderingContext2D} ctx
   * @param {ArrayLike<number> | null | undefined} xs
   * @param {ArrayLike<number> | null | undefined} ys
   * @param {LineStyle} style
   */
  _polyline(ctx, xs, ys, style) {
    if (!xs || xs.length < 2) return;
    ctx.strokeStyle = style.color;
    ctx.lineWidth = style.width || 2;
    ctx.setLineDash(DASHES[style.dash || "solid"]);
    ctx.beginPath();
    let pen = false;
    for (let i = 0; i < xs.length; i++) {
      const x = xs[i];
      const y = ys[i];
      if (x == null || y == null || Number.isNaN(x) || Number.isNaN(y)) {
        pen = false;
        continue;
      }
      const [px, py] = this.worldToCanvas(x, y);
      if (pen) ctx.lineTo(px, py);
      else ctx.moveTo(px, py);
      pen = true;
    }
    ctx.stroke();
    ctx.setLineDash([]);
  }

  /**
   * A trajectory straight from the telemetry ring buffer (no copy), at most ~2000 vertices.
   * @param {CanvasRenderingContext2D} ctx
   * @param {RingBuffer} ring
   * @param {string} fx field of x [m]
   * @param {string} fy field of y [m]
   * @param {LineStyle} style
   * @param {number} [tFrom] robot time the line starts at [s]
   */
  _ringLine(ctx, ring, fx, fy, style, tFrom = -Infinity) {
    const n = ring.length;
    const i0 = Number.isFinite(tFrom) ? firstAtOrAfter(ring, tFrom) : 0;
    if (n - i0 < 2) return;
    const step = Math.max(1, Math.ceil((n - i0) / 2000));
    ctx.strokeStyle = style.color;
    ctx.lineWidth = style.width || 2;
    ctx.setLineDash(DASHES[style.dash || "solid"]);
    ctx.beginPath();
    let pen = false;
    const vertex = (/** @type {number} */ i) => {
      const x = ring.at(fx, i);
      const y = ring.at(fy, i);
      if (Number.isNaN(x) || Number.isNaN(y)) {
        pen = false;
        return;
      }
      const [px, py] = this.worldToCanvas(x, y);
      if (pen) ctx.lineTo(px, py);
      else ctx.moveTo(px, py);
      pen = true;
    };
    for (let i = i0; i < n; i += step) vertex(i);
    if ((n - 1 - i0) % step) vertex(n - 1); // always end at the newest pose
    ctx.stroke();
    ctx.setLineDash([]);
  }

  _drawOverlay() {
    this.dirty = false;
    if (!this.view) return;
    this.overlayDraws += 1;
    const tDraw = performance.now();
    const ctx = this.overlay.getContext("2d");
    const v = this.view;
    const L = this.layers;
    if (this.follow && L.robot && !this.drag) {
      // keep the selected robot in the middle (re-lay the view once it moved a few pixels)
      const [px, py] = this.worldToCanvas(L.robot.x, L.robot.y);
      const cx = v.ox + (v.wM * v.s) / 2;
      const cy = v.oy + (v.hM * v.s) / 2;
      if (Math.hypot(px - cx, py - cy) > 3) {
        this.centreOn(L.robot.x, L.robot.y);
        return; // _layout drew the overlay
      }
    }
    ctx.clearRect(0, 0, v.cssW, v.cssH);
    ctx.save();
    ctx.beginPath();
    ctx.rect(v.ox, v.oy, v.wM * v.s, v.hM * v.s);
    ctx.clip();
    for (const ob of L.obstacles || []) this._obstacle(ctx, ob);
    if (L.globalPath) this._polyline(ctx, L.globalPath.x, L.globalPath.y, STYLE.globalPath);
    // the other robots: trail and footprint in their own colour, thinner, under the selected one
    for (const o of L.others || []) {
      if (o.ring) this._ringLine(ctx, o.ring, "x_m", "y_m", { color: o.colour, dash: "solid", width: 1.5 }, o.trailFrom);
    }
    for (const o of L.others || []) if (o.pose) this._otherRobot(ctx, o);
    if (L.ring) {
      this._ringLine(ctx, L.ring, "x_r_m", "y_r_m", STYLE.reference, L.trailFrom);
      if (L.truePose) this._ringLine(ctx, L.ring, "x_true_m", "y_true_m", STYLE.truth, L.trailFrom);
      this._ringLine(ctx, L.ring, "x_m", "y_m", STYLE.actual, L.trailFrom);
    }
    if (L.localPlan) this._polyline(ctx, L.localPlan.x, L.localPlan.y, STYLE.localPlan);
    if (L.scan) {
      ctx.fillStyle = STYLE.lidar.color;
      const { x, y } = L.scan;
      for (let i = 0; i < x.length; i++) {
        const [px, py] = this.worldToCanvas(x[i], y[i]);
        ctx.fillRect(px - 1.25, py - 1.25, 2.5, 2.5);
      }
    }
    if (L.goal) this._goal(ctx, L.goal.x, L.goal.y, L.goal.theta);
    // over the goal: the waypoint the robot is on is the goal, and its number stays readable
    if (L.waypoints) drawWaypoints(ctx, (x, y) => this.worldToCanvas(x, y), L.waypoints, L.waypointIndex ?? null);
    if (L.truePose) this._truePose(ctx, L.truePose.x, L.truePose.y, L.truePose.theta);
    if (L.robot) this._robot(ctx, L.robot.x, L.robot.y, L.robot.theta);
    this.drawnPoses = { estimate: !!L.robot, truth: !!L.truePose };
    if (this.drag && (this.drag.kind === "goal" || this.drag.kind === "mission")) {
      const d = this.drag;
      const th = d.moved ? Math.atan2(d.y1 - d.y, d.x1 - d.x) : null;
      this._goal(ctx, d.x, d.y, th, true);
    }
    ctx.restore();
    const ms = performance.now() - tDraw;
    this.overlayMs = this.overlayMs ? 0.95 * this.overlayMs + 0.05 * ms : ms; // moving average [ms]
  }

  /** @param {CanvasRenderingContext2D} ctx @param {Obstacle} ob */
  _obstacle(ctx, ob) {
    ctx.fillStyle = STYLE.obstacle.fill;
    ctx.strokeStyle = STYLE.obstacle.color;
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    if (ob.shape === "box") {
      const w = ob.width_m;
      const h = ob.height_m;
      const c = Math.cos(ob.yaw_rad || 0);
      const s = Math.sin(ob.yaw_rad || 0);
      const pts = [
        [-w / 2, -h / 2],
        [w / 2, -h / 2],
        [w / 2, h / 2],
        [-w / 2, h / 2],
      ].map(([a, b]) => this.worldToCanvas(ob.x_m + c * a - s * b, ob.y_m + s * a + c * b));
      ctx.moveTo(pts[0][0], pts[0][1]);
      for (const p of pts.slice(1)) ctx.lineTo(p[0], p[1]);
      ctx.closePath();
    } else {
      const [px, py] = this.worldToCanvas(ob.x_m, ob.y_m);
      ctx.arc(px, py, Math.max(2, (ob.radius_m || 0.2) * this.view.s), 0, 2 * Math.PI);
    }
    ctx.fill();
    ctx.stroke();
  }

  /**
   * @param {CanvasRenderingContext2D} ctx
   * @param {number} x
   * @param {number} y [m]
   * @param {number | null | undefined} theta [rad]
   * @param {boolean} [preview]
   */
  _goal(ctx, x, y, theta, preview = false) {
    const [px, py] = this.worldToCanvas(x, y);
    ctx.strokeStyle = STYLE.goal.color;
    ctx.fillStyle = preview ? "rgba(204,121,167,0.35)" : STYLE.goal.color;
    ctx.lineWidth = 2.5;
    const r = 8;
    ctx.beginPath(); // a star: visible on any background, not only by colour
    for (let k = 0; k < 10; k++) {
      const a = -Math.PI / 2 + (k * Math.PI) / 5;
      const rr = k % 2 ? r * 0.45 : r;
      ctx.lineTo(px + rr * Math.cos(a), py + rr * Math.sin(a));
    }
    ctx.closePath();
    ctx.fill();
    ctx.stroke();
    if (theta != null && !Number.isNaN(theta)) {
      const len = 26;
      const ex = px + len * Math.cos(theta);
      const ey = py - len * Math.sin(theta);
      ctx.beginPath();
      ctx.moveTo(px, py);
      ctx.lineTo(ex, ey);
      ctx.stroke();
      this._arrowHead(ctx, ex, ey, -theta);
    }
  }

  /**
   * @param {CanvasRenderingContext2D} ctx
   * @param {number} x
   * @param {number} y [m, canvas px]
   * @param {number | null | undefined} angleCanvas [rad]
   */
  _arrowHead(ctx, x, y, angleCanvas) {
    ctx.beginPath();
    ctx.moveTo(x, y);
    ctx.lineTo(x - 8 * Math.cos(angleCanvas - 0.45), y - 8 * Math.sin(angleCanvas - 0.45));
    ctx.lineTo(x - 8 * Math.cos(angleCanvas + 0.45), y - 8 * Math.sin(angleCanvas + 0.45));
    ctx.closePath();
    ctx.fill();
  }

  /**
   * @param {CanvasRenderingContext2D} ctx
   * @param {number} x
   * @param {number} y [m]
   * @param {number | null | undefined} theta [rad]
   */
  _robot(ctx, x, y, theta) {
    const [px, py] = this.worldToCanvas(x, y);
    const r = Math.max(5, this.robotRadius * this.view.s);
    ctx.fillStyle = STYLE.robot.fill;
    ctx.strokeStyle = STYLE.robot.color;
    ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.arc(px, py, r, 0, 2 * Math.PI);
    ctx.fill();
    ctx.stroke();
    const hx = px + r * 1.5 * Math.cos(theta);
    const hy = py - r * 1.5 * Math.sin(theta);
    ctx.beginPath();
    ctx.moveTo(px, py);
    ctx.lineTo(hx, hy);
    ctx.stroke();
    ctx.fillStyle = STYLE.robot.color;
    this._arrowHead(ctx, hx, hy, -theta);
  }

  /** A simulated robot's true pose: a hollow dashed circle with a heading tick (the estimate is the filled one). */
  /**
   * @param {CanvasRenderingContext2D} ctx
   * @param {number} x
   * @param {number} y [m]
   * @param {number | null | undefined} theta [rad]
   */
  _truePose(ctx, x, y, theta) {
    const [px, py] = this.worldToCanvas(x, y);
    // a little larger than the estimate's disc, so it shows around it when the two coincide
    const r = Math.max(8, this.robotRadius * this.view.s + 3);
    ctx.strokeStyle = STYLE.truth.color;
    ctx.lineWidth = 2.5;
    ctx.setLineDash([4, 3]);
    ctx.beginPath();
    ctx.arc(px, py, r, 0, 2 * Math.PI);
    ctx.stroke();
    ctx.setLineDash([]);
    ctx.beginPath();
    ctx.moveTo(px, py);
    ctx.lineTo(px + r * 1.5 * Math.cos(theta), py - r * 1.5 * Math.sin(theta));
    ctx.stroke();
  }

  /** @param {CanvasRenderingContext2D} ctx @param {OtherRobot} o */
  _otherRobot(ctx, o) {
    const [px, py] = this.worldToCanvas(o.pose.x, o.pose.y);
    const r = Math.max(4, this.robotRadius * this.view.s * 0.9);
    ctx.fillStyle = "rgba(255,255,255,0.85)";
    ctx.strokeStyle = o.colour;
    ctx.lineWidth = 3;
    ctx.beginPath();
    ctx.arc(px, py, r, 0, 2 * Math.PI);
    ctx.fill();
    ctx.stroke();
    const th = o.pose.theta || 0;
    ctx.beginPath();
    ctx.moveTo(px, py);
    ctx.lineTo(px + r * 1.4 * Math.cos(th), py - r * 1.4 * Math.sin(th));
    ctx.stroke();
    ctx.font = "11px system-ui, sans-serif";
    ctx.textAlign = "left";
    ctx.textBaseline = "bottom";
    ctx.fillStyle = "#fff";
    const label = String(o.id);
    const w = ctx.measureText(label).width;
    ctx.fillRect(px + r + 1, py - r - 13, w + 4, 13);
    ctx.fillStyle = o.colour;
    ctx.fillText(label, px + r + 3, py - r);
  }

  /** @param {PointerEvent | WheelEvent} ev @returns {[number, number]} world [m] */
  _eventWorld(ev) {
    const rect = this.overlay.getBoundingClientRect();
    return this.canvasToWorld(ev.clientX - rect.left, ev.clientY - rect.top);
  }

  /** @param {number} x @param {number} y [m] */
  _insideMap(x, y) {
    const g = this.grid;
    if (!g) return false;
    return x >= g.x0 && x <= g.x0 + g.width * g.resolution && y >= g.y0 && y <= g.y0 + g.height * g.resolution;
  }

  /** The obstacle under (x, y) [m], if any. @param {number} x @param {number} y */
  _obstacleAt(x, y) {
    let best = null;
    let bestD = Infinity;
    for (const ob of this.layers.obstacles || []) {
      const reach = ob.shape === "box" ? Math.hypot(ob.width_m, ob.height_m) / 2 : ob.radius_m || 0.2;
      const d = Math.hypot(ob.x_m - x, ob.y_m - y);
      if (d <= reach + 0.15 && d < bestD) {
        best = ob;
        bestD = d;
      }
    }
    return best;
  }

  /**
   * Zoom by `factor` (the view's new size over its old) about (x, y) [m]; null: fit the known map (without a
   * map: the trail).
   * @param {number | null} factor
   * @param {number} [x]
   * @param {number} [y]
   */
  zoom(factor, x, y) {
    if (!this.known) return;
    if (factor == null) {
      this.zoomBounds = null;
      if (!this.grid) {
        // no map: fit the trail as it is now (it may have been cleared, or the frame grown past it)
        const L = this.layers;
        const extent = trailExtent(L.ring, L.trailFrom ?? -Infinity, L.robot);
        if (extent) this.known = trailFrame(extent);
        this._resize();
        return;
      }
    } else {
      const b = this.zoomBounds || this.known;
      if (this.follow && this.layers.robot) {
        x = this.layers.robot.x; // following: zoom around the robot
        y = this.layers.robot.y;
      }
      const w = Math.min(Math.max((b.x1 - b.x0) * factor, 1.0), (this.known.x1 - this.known.x0) * 2);
      const h = Math.min(Math.max((b.y1 - b.y0) * factor, 1.0), (this.known.y1 - this.known.y0) * 2);
      const fx = (x - b.x0) / (b.x1 - b.x0);
      const fy = (y - b.y0) / (b.y1 - b.y0);
      this.zoomBounds = { x0: x - fx * w, x1: x - fx * w + w, y0: y - fy * h, y1: y - fy * h + h };
    }
    this._layout();
  }

  _bindPointer() {
    const el = this.overlay;
    el.addEventListener("wheel", (ev) => {
      if (!this.known) return;
      ev.preventDefault();
      const [x, y] = this._eventWorld(ev);
      this.zoom(ev.deltaY > 0 ? 1.2 : 1 / 1.2, x, y);
    }, { passive: false });
    el.addEventListener("pointerdown", (ev) => {
      if (!this.known || (ev.button !== 0 && ev.button !== 1)) return;
      const [x, y] = this._eventWorld(ev);
      const mode = ev.button === 1 || ev.shiftKey ? "pan" : this.h.getMode();
      if (mode === "pan") {
        ev.preventDefault();
        el.setPointerCapture(ev.pointerId);
        this.drag = { kind: "pan", px: ev.clientX, py: ev.clientY, moved: false };
        el.classList.add("panning");
        if (this.follow && this.h.onFollowOff) this.h.onFollowOff();
        this.follow = false;
        return;
      }
      if (!this._insideMap(x, y)) {
        if (this.h.onInfo) this.h.onInfo("outside the robot's map: click inside it (drag with Shift or the middle button to pan)");
        return;
      }
      el.setPointerCapture(ev.pointerId);
      const hit = mode !== "goal" && mode !== "mission" ? this._obstacleAt(x, y) : null;
      this.drag = { kind: mode, x, y, x1: x, y1: y, moved: false, px: ev.clientX, py: ev.clientY, hit };
      this.requestDraw();
    });
    el.addEventListener("pointermove", (ev) => {
      if (!this.drag) return;
      if (this.drag.kind === "pan") {
        const s = this.view.s;
        this.pan(-(ev.clientX - this.drag.px) / s, (ev.clientY - this.drag.py) / s);
        this.drag.px = ev.clientX;
        this.drag.py = ev.clientY;
        this.drag.moved = true;
        return;
      }
      const [x, y] = this._eventWorld(ev);
      this.drag.x1 = x;
      this.drag.y1 = y;
      if (Math.hypot(ev.clientX - this.drag.px, ev.clientY - this.drag.py) > 8) this.drag.moved = true;
      this.requestDraw();
    });
    const finish = (/** @type {PointerEvent} */ ev, /** @type {boolean} */ cancelled) => {
      const d = this.drag;
      this.drag = null;
      this.requestDraw();
      if (!d || cancelled) {
        el.classList.remove("panning");
        return;
      }
      if (ev.pointerId !== undefined && el.hasPointerCapture(ev.pointerId)) el.releasePointerCapture(ev.pointerId);
      if (d.kind === "pan") {
        el.classList.remove("panning");
        if (d.moved) this.pans += 1;
        return;
      }
      if (d.kind === "goal") {
        this.h.onGoal(d.x, d.y, d.moved ? Math.atan2(d.y1 - d.y, d.x1 - d.x) : null);
      } else if (d.kind === "mission") {
        if (this.h.onWaypoint) this.h.onWaypoint(d.x, d.y, d.moved ? Math.atan2(d.y1 - d.y, d.x1 - d.x) : null);
      } else if (d.kind === "add") {
        if (d.hit && d.moved) this.h.onMoveObstacle(d.hit.id, d.x1, d.y1);
        else if (!d.hit) this.h.onAddObstacle(d.x, d.y);
      } else if (d.kind === "remove") {
        if (d.hit) this.h.onRemoveObstacle(d.hit.id);
        else this.h.onInfo("no obstacle there: click on a dropped obstacle to remove it");
      }
    };
    el.addEventListener("pointerup", (ev) => finish(ev, false));
    el.addEventListener("auxclick", (ev) => ev.button === 1 && ev.preventDefault());
    el.addEventListener("pointercancel", (ev) => finish(ev, true));
  }
}

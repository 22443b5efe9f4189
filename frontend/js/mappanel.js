// @ts-check
// The map panel's view: the selected robot's map with its paths, scan, obstacles, goal and the other
// robots on the same map; the panel's modes, zoom, follow and clear-trail controls; goals and obstacles
// set on the map go out as commands.
import { api } from "./api.js";
import { capabilitiesOf } from "./commands.js";
import { $, feedback } from "./dom.js";
import { MapAttach } from "./mapattach.js";
import { MapView } from "./mapview.js";

/** What the map area says while the robot has none and (per its capabilities) serves none. @param {string} id */
export const noMapText = (id) => `this robot has no map: attach one below ("attach map") or PUT it to /api/robots/${id}/map`;

/** @type {WeakMap<object, any>} derived drawing data, computed once per plan/scan message (not per sample) */
const derived = new WeakMap();

/**
 * @template {object} T
 * @template R
 * @param {T | null} obj
 * @param {(obj: T) => R} fn
 * @returns {R | null}
 */
function memo(obj, fn) {
  if (!obj) return null;
  let v = derived.get(obj);
  if (v === undefined) {
    v = fn(obj);
    derived.set(obj, v);
  }
  return v;
}

/**
 * @param {import("./state.js").Path} path
 * @returns {{x: number[], y: number[]} | null}
 */
export function pathXY(path) {
  if (!path || !path.poses) return null;
  return { x: path.poses.map((p) => p.x), y: path.poses.map((p) => p.y) };
}

/**
 * The lidar hits in the map frame [m]: ranges outside [range_min, range_max) are no hit.
 * @param {Record<string, any>} scan
 * @returns {{x: number[], y: number[]} | null}
 */
export function scanXY(scan) {
  if (!scan || !scan.pose || !scan.ranges) return null;
  const { x: sx, y: sy, theta: st } = scan.pose;
  const xs = [];
  const ys = [];
  for (let i = 0; i < scan.ranges.length; i++) {
    const r = scan.ranges[i];
    if (r == null || r < scan.range_min || r >= scan.range_max) continue;
    const a = st + scan.angle_min + i * scan.angle_increment;
    xs.push(sx + r * Math.cos(a));
    ys.push(sy + r * Math.sin(a));
  }
  return { x: xs, y: ys };
}

export class MapPanel {
  /**
   * @param {import("./state.js").Store} store
   * @param {import("./commands.js").Commands} commands
   */
  constructor(store, commands) {
    this.store = store;
    const mapMode = () => /** @type {HTMLInputElement} */ (document.querySelector('input[name="map-mode"]:checked')).value;
    this.view = new MapView($("map-base"), $("map-overlay"), {
      getMode: mapMode,
      onGoal: (/** @type {number} */ x, /** @type {number} */ y, /** @type {number | null} */ theta) =>
        commands.run(`goal (${x.toFixed(2)}, ${y.toFixed(2)}${theta != null ? `, ${theta.toFixed(2)} rad` : ""})`,
          (id) => api.setGoal(id, x, y, theta)),
      onAddObstacle: (/** @type {number} */ x, /** @type {number} */ y) => {
        const radius = Number($("obstacle-radius").value) || 0.25;
        return commands.obstacle("drop obstacle", { action: "add", shape: "circle", x_m: x, y_m: y, radius_m: radius });
      },
      onMoveObstacle: (/** @type {string} */ oid, /** @type {number} */ x, /** @type {number} */ y) =>
        commands.obstacle(`move obstacle ${oid}`, { action: "move", obstacle_id: oid, x_m: x, y_m: y }),
      onRemoveObstacle: (/** @type {string} */ oid) =>
        commands.obstacle(`remove obstacle ${oid}`, { action: "remove", obstacle_id: oid }),
      onInfo: (/** @type {string} */ text) => feedback("map-feedback", text, "info"),
      onFollowOff: () => this.setFollow(false),
    });
    const view = this.view;
    this.attach = new MapAttach(store);
    $("follow-btn").addEventListener("click", () => this.setFollow(!view.follow));
    // the map from the keyboard: arrows pan by a tenth of the view, + / − zoom, F toggles follow
    $("map-overlay").addEventListener("keydown", (/** @type {KeyboardEvent} */ ev) => {
      const v = view.view;
      if (!v || ev.altKey || ev.ctrlKey || ev.metaKey) return;
      /** @type {Record<string, number[]>} */
      const steps = { ArrowLeft: [-0.1, 0], ArrowRight: [0.1, 0], ArrowUp: [0, 0.1], ArrowDown: [0, -0.1] };
      const step = steps[ev.key];
      if (step) {
        this.setFollow(false);
        view.pan(step[0] * v.wM, step[1] * v.hM);
      } else if (ev.key === "+" || ev.key === "=") this.zoomAtCentre(1 / 1.5);
      else if (ev.key === "-") this.zoomAtCentre(1.5);
      else if (ev.key === "f" || ev.key === "F") this.setFollow(!view.follow);
      else return;
      ev.preventDefault();
    });
    $("clear-trail").addEventListener("click", () => {
      store.clearTrails(); // every robot's drawn trajectory starts again from now (the plots keep their data)
      feedback("map-feedback", "trail cleared", "ok", 2500);
    });
    for (const input of document.querySelectorAll('input[name="map-mode"]')) {
      input.addEventListener("change", () => $("map-overlay").classList.toggle("pan-mode", mapMode() === "pan"));
    }
    $("zoom-in").addEventListener("click", () => this.zoomAtCentre(1 / 1.5));
    $("zoom-out").addEventListener("click", () => this.zoomAtCentre(1.5));
    $("zoom-fit").addEventListener("click", () => view.zoom(null));

    store.subscribe((c) => {
      switch (c.kind) {
        case "selected":
          if (c.robot.map) view.setMap(c.robot.map);
          else view.clear();
          this.showMapAbsent(c.robot);
          this.showMapInfo();
          this.overlays(c.robot);
          break;
        case "map":
          if (c.robot.id !== store.selected) break;
          view.setMap(c.robot.map);
          this.showMapInfo();
          this.overlays(c.robot);
          break;
        case "info":
          if (c.robot.id === store.selected) this.showMapAbsent(c.robot);
          break;
        case "telemetry":
        case "snapshot":
        case "status":
          if (store.isShown(c.robot)) this.overlays(c.robot);
          break;
        case "plan":
        case "scan":
        case "events":
        case "obstacles":
          this.overlays(c.robot);
          break;
        case "trail": {
          const r = store.current();
          if (r) this.overlays(r);
          break;
        }
        default:
          break;
      }
    });
  }

  /** @param {boolean} on keep the selected robot in the middle of the map */
  setFollow(on) {
    const view = this.view;
    view.follow = on;
    $("follow-btn").setAttribute("aria-pressed", String(on));
    if (on && view.layers.robot) view.centreOn(view.layers.robot.x, view.layers.robot.y);
  }

  /** @param {number} f the view's new size over its old one */
  zoomAtCentre(f) {
    const v = this.view.view;
    if (!v) return;
    this.view.zoom(f, v.x0 + v.wM / 2, v.y1 - v.hM / 2);
  }

  /**
   * Without a map, the map area says whether one is on its way (the robot serves one) or this robot has
   * none (and how to attach one); the attach control shows for robots that post over HTTP or Firebase.
   * @param {import("./state.js").RobotState} r
   */
  showMapAbsent(r) {
    const { can } = capabilitiesOf(r.info);
    this.view.setNoMapText(can && !can.has("map") ? noMapText(r.id) : "waiting for the robot's map…");
    this.attach.show(r);
  }

  /** What the map panel shows of the map itself: its revision and occupied cells (also as data attributes). */
  showMapInfo() {
    const view = this.view;
    const wrap = $("map-wrap");
    wrap.dataset.occupiedCells = String(view.grid ? view.occupiedCells : 0);
    wrap.dataset.mapRevision = view.revision == null ? "" : String(view.revision);
    const li = $("map-stats");
    li.hidden = view.revision == null;
    li.textContent = view.revision == null ? "" :
      `map built so far: revision ${view.revision}, ${view.occupiedCells} occupied cells`;
  }

  /** @param {import("./state.js").RobotState} r the robot whose data changed */
  overlays(r) {
    const store = this.store;
    if (store.mode !== "live") return;
    if (r.id !== store.selected) {
      // another robot moved: only its footprint and trail change (drawn in its own colour)
      this.view.update({ others: store.otherRobots() });
      return;
    }
    const s = r.lastSample;
    const truth = !!(s && s.x_true_m != null && s.y_true_m != null);
    const legendTruth = $("legend-truth");
    if (legendTruth.hidden === truth) legendTruth.hidden = !truth;
    const g = r.status && r.status.goal;
    this.view.update({
      globalPath: memo(r.globalPath, pathXY),
      localPlan: memo(r.localPlan, pathXY),
      scan: memo(r.scan, scanXY),
      robot: s && s.x_m != null ? { x: s.x_m, y: s.y_m, theta: s.theta_rad || 0 } : null,
      truePose: truth ? { x: s.x_true_m, y: s.y_true_m, theta: s.theta_true_rad || 0 } : null,
      goal: g ? { x: g.x_m, y: g.y_m, theta: g.theta_rad } : null,
      obstacles: r.obstacles,
      ring: r.ring,
      trailFrom: r.trailFrom,
      others: store.otherRobots(),
    });
  }
}

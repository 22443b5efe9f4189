// @ts-check
// The history view: a stored run or wall-clock range of the selected robot drawn in the plots panel
// (Plotly, at most 1000 points per series), the run picker, the CSV and MCAP exports, and the replay of
// what is shown on the map (replay.js).
import { ApiError, api, routes } from "./api.js";
import { $, feedback } from "./dom.js";
import { plotlyReady } from "./plotlyjs.js";
import { PLOT_FIELDS } from "./plots.js";
import { Replay } from "./replay.js";

/** unix s as a compact UTC time for file names: 20261224T170405Z @param {number} tS */
export function fileTime(tS) {
  return new Date(tS * 1000).toISOString().replace(/\.\d+Z$/, "Z").replace(/[-:]/g, "");
}

/**
 * A date as the value of a datetime-local input (local time, to the second).
 * @param {Date} d
 */
export function toLocalInput(d) {
  const pad = (/** @type {number} */ n) => String(n).padStart(2, "0");
  return `${d.getFullYear()}-${pad(d.getMonth() + 1)}-${pad(d.getDate())}T${pad(d.getHours())}:${pad(d.getMinutes())}:${pad(d.getSeconds())}`;
}

/** @param {Record<string, any>} r a run: first_s, last_s [s, wall clock], samples */
function runLabel(r) {
  const from = new Date(r.first_s * 1000).toLocaleString();
  const to = new Date(r.last_s * 1000).toLocaleTimeString();
  return `${from} – ${to} (${r.samples} samples)`;
}

export class HistoryView {
  /**
   * @param {import("./state.js").Store} store
   * @param {import("./plotsview.js").PlotsView} plots
   * @param {import("./tokens.js").TokenView} tokens
   * @param {import("./mapview.js").MapView} [map] the map the replay moves the robot on
   */
  constructor(store, plots, tokens, map) {
    this.store = store;
    this.plots = plots;
    this.tokens = tokens;
    this.replay = map ? new Replay(store, map, plots.history) : null;
    $("mcap-link").addEventListener("click", (/** @type {Event} */ ev) => this.exportMcap(ev));
    $("history-form").addEventListener("submit", (/** @type {Event} */ ev) => this.show(ev));
    $("live-btn").addEventListener("click", () => store.setMode("live"));
    $("hist-from").addEventListener("change", () => this.updateCsvLink());
    $("hist-to").addEventListener("change", () => {
      delete $("hist-to").dataset.auto; // a 'to' the user set stays; an untouched one means "now"
      this.updateCsvLink();
    });
    $("csv-link").addEventListener("click", (/** @type {Event} */ ev) => this.exportCsv(ev));
    $("hist-run").addEventListener("change", () => {
      this.updateRangeInputs();
      this.updateCsvLink();
    });
    $("hist-run").addEventListener("focus", () => this.loadRuns()); // the list grows while a run goes on
    $("hist-from").value = toLocalInput(new Date(Date.now() - 5 * 60_000));
    $("hist-to").value = toLocalInput(new Date());
    $("hist-to").dataset.auto = "1";
    store.subscribe((c) => {
      if (c.kind === "selected") {
        if ($("hist-run").dataset.robot !== c.robot.id) {
          // another robot's runs cannot be picked while this robot's are loaded
          $("hist-run").replaceChildren(new Option("by time range", ""));
          $("hist-run").dataset.robot = "";
        }
        this.loadRuns();
        this.updateCsvLink();
      } else if (c.kind === "mode" && store.mode === "live") {
        $("hist-info").textContent = "";
        if (store.selected) store.select(store.selected); // every view shows the live robot again
      }
    });
  }

  range() {
    if ($("hist-to").dataset.auto) $("hist-to").value = toLocalInput(new Date());
    const from = $("hist-from").value ? new Date($("hist-from").value) : new Date(Date.now() - 5 * 60_000);
    const to = $("hist-to").value ? new Date($("hist-to").value) : new Date();
    return { start: from.getTime() / 1000, end: to.getTime() / 1000 };
  }

  /** The run picked in the history form, or null (then the wall-clock range applies). */
  run() {
    const v = $("hist-run").value;
    return v ? (this.store.runs || []).find((r) => (r.run_id ?? "") === v) || null : null;
  }

  /**
   * What the history and the CSV export read: one run (its whole span) or the wall-clock range.
   * @returns {Record<string, string>}
   */
  query() {
    const run = this.run();
    if (run) return { run_id: run.run_id };
    const { start, end } = this.range();
    return { start_s: start.toFixed(3), end_s: end.toFixed(3) };
  }

  /** The selected robot's runs (each start of its process) into the run picker; the pick is kept if the
   *  run is still listed. */
  async loadRuns() {
    const store = this.store;
    const id = store.selected;
    const sel = $("hist-run");
    if (!id) return;
    let res;
    try {
      res = await api.runs(id);
    } catch {
      return; // a robot known only live (no stored samples yet) or a read refused: the range still works
    }
    if (id !== store.selected) return;
    const runs = ((res && res.runs) || []).filter((/** @type {any} */ r) => r && typeof r.run_id === "string");
    store.runs = runs;
    const keep = sel.value;
    sel.replaceChildren(new Option("by time range", ""));
    for (const r of runs.slice().reverse()) { // newest first
      const o = new Option(runLabel(r), r.run_id);
      o.title = r.run_id;
      sel.append(o);
    }
    sel.value = runs.some((/** @type {any} */ r) => r.run_id === keep) ? keep : "";
    sel.dataset.robot = id;
    this.updateRangeInputs();
  }

  updateRangeInputs() {
    const byRun = Boolean($("hist-run").value);
    $("hist-from").disabled = byRun;
    $("hist-to").disabled = byRun;
    const run = this.run();
    if (run) { // the inputs show the run's span
      $("hist-from").value = toLocalInput(new Date(run.first_s * 1000));
      $("hist-to").value = toLocalInput(new Date(Math.ceil(run.last_s) * 1000));
    }
  }

  updateCsvLink() {
    const a = $("csv-link");
    const m = $("mcap-link");
    if (!this.store.selected) {
      a.removeAttribute("href");
      m.removeAttribute("href");
      return;
    }
    a.href = routes.csv(this.store.selected, this.query());
    m.href = routes.mcap(this.store.selected, this.query());
    m.setAttribute("download", this.mcapName());
  }

  /** The MCAP file's name: robot, run (or "range") and time range (UTC), e.g.
   *  robot1-20261224T170000Z-ab12cd-20261224T170001Z-20261224T170130Z.mcap */
  mcapName() {
    const run = this.run();
    const { start, end } = run ? { start: run.first_s, end: run.last_s } : this.range();
    const safe = (/** @type {string} */ s) => s.replace(/[^A-Za-z0-9_.-]/g, "_");
    return `${safe(this.store.selected || "robot")}-${run ? safe(run.run_id) : "range"}-${fileTime(start)}-${fileTime(end)}.mcap`;
  }

  /** The recording of what the history shows as MCAP, fetched with the token in a header. @param {Event} ev */
  async exportMcap(ev) {
    ev.preventDefault();
    const id = this.store.selected;
    if (!id) return;
    const name = this.mcapName();
    try {
      const res = await api.mcap(id, this.query(), name);
      $("hist-info").textContent = `MCAP export: ${res.rows} samples, ${(res.bytes / 1024).toFixed(0)} KiB, saved as ${name}`;
    } catch (err) {
      $("hist-info").textContent = `MCAP export: ${err.message}`;
      if (err instanceof ApiError && err.status === 401) this.tokens.refusedNow();
    }
  }

  /** @param {Event} ev the form's submit */
  async show(ev) {
    ev.preventDefault();
    const store = this.store;
    const id = store.selected;
    if (!id) {
      feedback("hist-info", "no robot selected yet (waiting for a robot to publish)", "error");
      return;
    }
    const run = this.run();
    let { start, end } = this.range();
    if (run) {
      start = run.first_s;
      end = run.last_s;
    } else if (!(end > start)) {
      $("hist-info").textContent = "the 'to' time must be after the 'from' time";
      return;
    }
    try {
      if (!plotlyReady()) $("hist-info").textContent = "loading the plotting library for the history (once per page)…";
      const fields = PLOT_FIELDS.filter((f) => f !== "t_robot_s");
      // one run on its robot time; a wall-clock range on the wall clock, where runs follow each other
      const axis = run ? "robot" : "wall";
      const res = await api.history(id, {
        ...this.query(), fields: fields.join(","), max_points: "1000", time: axis,
      });
      store.setMode("history");
      $("plots-title").textContent = `History of ${id}`;
      const plot = this.plots.history;
      const n = await plot.showSeries(res.series || {}, axis);
      const marks = plot.marks; // values left out of the panels' scale (non-finite or outliers)
      $("hist-marks").hidden = !marks.text;
      $("hist-marks").textContent = marks.text || "";
      const rows = res.rows ?? 0;
      $("hist-info").textContent = `history: ${rows} samples${res.truncated ? " (truncated)" : ""}, drawn as at most ` +
        `1000 points per series (min/max per bucket kept by the service), ${n} points in all, ` +
        (run ? `of the run ${run.run_id}, ` : "") +
        `from ${new Date(start * 1000).toLocaleString()} to ${new Date(end * 1000).toLocaleString()}. "Back to live" resumes.`;
      this.updateCsvLink();
      if (this.replay) await this.replay.load(id, this.query(), axis);
    } catch (err) {
      $("hist-info").textContent = `history: ${err.message}`;
    }
  }

  /** Fetched with the token in a header and saved from a Blob (no token in the URL). @param {Event} ev */
  async exportCsv(ev) {
    ev.preventDefault();
    const id = this.store.selected;
    if (!id) return;
    const q = this.query();
    const name = `${id}-${q.run_id ? q.run_id : "telemetry"}.csv`;
    try {
      const res = await api.csv(id, q, name);
      $("hist-info").textContent = `CSV export: ${res.rows} samples saved as ${name}`;
    } catch (err) {
      $("hist-info").textContent = `CSV export: ${err.message}`;
      if (err instanceof ApiError && err.status === 401) this.tokens.refusedNow();
    }
  }
}

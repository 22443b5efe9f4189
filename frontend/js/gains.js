// @ts-check
// Gains editor: the selected robot's current gains, the paper's Table 2 gains first and the rest
// folded under "advanced"; each field says what the gain is, its unit, its safe range and the paper's
// value, all as the robot announces them with its gains (its GainSpec per gain). Values are shown rounded (the full value is in the field's tooltip and is what stays on the
// robot unless the field is edited). A field that differs from the robot's value is marked; Apply
// sends only those. Errors from the service (422 names the field, 409 carries the robot's reason)
// are shown next to the field they concern.
import { fmtGain } from "./format.js";
import { calibrate, rangeWith } from "./gaincond.js";

/** The gains of the paper's Table 2, in the paper's order (shown first, open). */
export const TABLE2 = ["c1", "c2", "k2", "eta2", "lam1", "beta1", "gamma1", "gamma2"];

/** Groups of the other gains (folded under "advanced"). */
const GROUPS = [
  { id: "heading", title: "Heading loop and boundary layer (paper §3)", names: ["a1", "a2", "boundary_layer"] },
  { id: "corrected", title: "Corrected law (our correction of the paper's law)", names: ["k_lat_per_m", "steer_max_rad", "den_floor"] },
  {
    id: "rbf", title: "RBF network (paper §4) and its projection bounds",
    names: ["gamma_c", "gamma_b", "n_neurons", "rbf_inputs", "width0", "w_max", "c_max", "b_min", "b_max",
      "v_scale_m_s", "omega_scale_rad_s"],
  },
  { id: "st", title: "Super-twisting laws (RBFN-SOSMC reconstruction)", names: ["lipschitz_pos", "lipschitz_head"] },
];

/**
 * A gain as the editor shows and checks it, read from the spec the robot announces.
 * @typedef {{symbol?: string, unit?: string, description?: string, default?: any, paper?: any,
 *   min?: number, max?: number, min_inclusive?: boolean, max_inclusive?: boolean, integer?: boolean,
 *   options?: string[], fromRobot: boolean}} GainInfo
 */

/**
 * escape a string for a regular expression
 * @param {string} s
 */
function escapeRe(s) {
  return s.replace(/[.*+?^${}()|[\]\\]/g, "\\$&");
}

/**
 * One gain's spec in the editor's terms. The robot's `GainSpec` (served by `GET /api/robots/{id}/gains`
 * as `specs`, or carried by a gains message) uses JSON Schema's names: `minimum` / `maximum`, inclusive
 * unless the boolean `exclusive_minimum` / `exclusive_maximum` says otherwise (a number there is the bound
 * itself, exclusive); `type`; `choices` for a string gain. Nothing is known of a gain without a spec.
 * @param {import("./state.js").GainSpec | null | undefined} spec
 * @returns {GainInfo}
 */
export function specInfo(spec) {
  if (!spec || typeof spec !== "object") return { fromRobot: false };
  /** @type {GainInfo} */
  const info = { fromRobot: true };
  if (typeof spec.symbol === "string" && spec.symbol) info.symbol = spec.symbol;
  if (typeof spec.unit === "string" && spec.unit) info.unit = spec.unit;
  if (typeof spec.description === "string" && spec.description) info.description = spec.description;
  if (spec.default !== undefined && spec.default !== null) info.default = spec.default;
  if (spec.paper !== undefined && spec.paper !== null) info.paper = spec.paper;
  if (spec.type === "integer") info.integer = true;
  if (Array.isArray(spec.choices)) info.options = spec.choices.map(String);
  for (const [side, long] of /** @type {const} */ ([["min", "minimum"], ["max", "maximum"]])) {
    const ex = spec[`exclusive_${long}`];
    const bound = spec[long];
    if (typeof ex === "number") {
      info[side] = ex;
      info[`${side}_inclusive`] = false;
    } else if (typeof bound === "number") {
      info[side] = bound;
      info[`${side}_inclusive`] = ex !== true;
    }
  }
  return info;
}

/**
 * @param {string} name
 * @param {Record<string, import("./state.js").GainSpec> | null | undefined} specs the announced spec per gain
 */
function infoOf(name, specs) {
  return specInfo(specs && typeof specs === "object" ? specs[name] : null);
}

/**
 * The gain a refusal is about: the one it names as "gain NAME" (the robot's and the service's wording,
 * "gain c1 = 90 is outside its safe range … (c1 + k2 + eta2/boundary_layer) dt < 2"), else the gain
 * named first in the text; null when it names none of `names`.
 * @param {string} message
 * @param {string[]} names
 * @returns {string | null}
 */
export function blamedGain(message, names) {
  const m = /\bgains?\s+[`'"]?([A-Za-z_][A-Za-z0-9_]*)/.exec(message);
  if (m && names.includes(m[1])) return m[1];
  let best = null;
  let at = Infinity;
  for (const n of names) {
    const hit = new RegExp(`(^|[^A-Za-z0-9_])${escapeRe(n)}([^A-Za-z0-9_]|$)`).exec(message);
    if (hit) {
      const pos = hit.index + hit[1].length;
      if (pos < at || (pos === at && best !== null && n.length > best.length)) {
        best = n;
        at = pos;
      }
    }
  }
  return best;
}

/** "(0, 300]", "> 0", "1 … 64" @param {GainInfo} info */
export function rangeText(info) {
  const hasMin = typeof info.min === "number";
  const hasMax = typeof info.max === "number";
  if (!hasMin && !hasMax) return "";
  const lo = hasMin ? fmtGain(info.min) : "";
  const hi = hasMax ? fmtGain(info.max) : "";
  if (hasMin && !hasMax) return `${info.min_inclusive ? "≥" : ">"} ${lo}`;
  if (!hasMin && hasMax) return `${info.max_inclusive ? "≤" : "<"} ${hi}`;
  return `${info.min_inclusive ? "[" : "("}${lo}, ${hi}${info.max_inclusive ? "]" : ")"}`;
}

/** @param {number} v @param {GainInfo} info */
function outOfRange(v, info) {
  if (typeof info.min === "number" && (info.min_inclusive ? v < info.min : v <= info.min)) return true;
  if (typeof info.max === "number" && (info.max_inclusive ? v > info.max : v >= info.max)) return true;
  return false;
}

/**
 * One gain's field: its input (a list for a choice), the line under it and its error, the spec it
 * follows and the text shown for the robot's value.
 * @typedef {{input: any, err: HTMLElement, wrap: HTMLElement, help: HTMLElement, unit: HTMLElement,
 *   labelText: HTMLElement, info: GainInfo, shown: string}} Field
 */

export class GainsEditor {
  /**
   * @param {HTMLElement} container where the fields go
   * @param {HTMLElement} errorEl general errors
   * @param {HTMLElement} titleEl the controller's name
   * @param {HTMLElement} dirtyEl the "n changed" chip
   */
  constructor(container, errorEl, titleEl, dirtyEl) {
    this.container = container;
    this.errorEl = errorEl;
    this.titleEl = titleEl;
    this.dirtyEl = dirtyEl;
    /** @type {import("./state.js").Gains | null} last Gains message of the robot shown */
    this.gains = null;
    /** @type {string | null} */
    this.robotId = null;
    /** @type {Map<string, Field>} one per gain shown */
    this.inputs = new Map();
  }

  clear() {
    this.gains = null;
    this.robotId = null;
    this.inputs.clear();
    const p = document.createElement("p");
    p.className = "hint";
    p.textContent = "waiting for the robot's gains…";
    this.container.replaceChildren(p);
    this.titleEl.textContent = "";
    this._updateDirty();
  }

  /**
   * Show a robot's gains. Fields the user has not changed follow the robot; a changed field keeps
   * its text until the robot's value equals it. `force` (an accepted Apply, a robot switch, Reset)
   * makes every field show the robot's value again; another robot or another controller always does.
   */
  /**
   * @param {import("./state.js").Gains} g
   * @param {{force?: boolean, robotId?: string | null}} [opts]
   */
  setGains(g, { force = false, robotId = null } = {}) {
    const values = (g && g.values) || {};
    const names = Object.keys(values);
    const other = robotId !== null && robotId !== this.robotId;
    const sameSet = !other && this.gains && this.gains.controller_id === g.controller_id &&
      names.length === this.inputs.size && names.every((n) => this.inputs.has(n));
    this.gains = g;
    if (robotId !== null) this.robotId = robotId;
    this.titleEl.textContent = g.controller_id ? `(${g.controller_id})` : "";
    if (!sameSet) {
      this._build(names, g.specs);
      force = true;
    } else if (g.specs) {
      for (const name of names) this._refit(name, infoOf(name, g.specs));
    }
    for (const [name, f] of this.inputs) {
      const v = values[name];
      const text = fmtGain(v);
      if (f.input.tagName === "SELECT" && ![...f.input.options].some((o) => o.value === text)) {
        f.input.append(new Option(text, text));
      }
      const dirty = this.isDirty(name);
      if (force || !dirty || this._parse(name, f.input.value) === v) {
        f.input.value = text;
      }
      f.shown = text;
      f.input.title = `current value on the robot: ${String(v)}`;
      this._markDirty(name);
    }
    if (force) this.clearErrors();
    this._calibrate();
    this._updateDirty();
  }

  /** The sampled-law conditions with their constants, from the announced ranges at the robot's values. */
  _calibrate() {
    const current = (this.gains && this.gains.values) || {};
    /** @type {Record<string, {min?: number, max?: number}>} */
    const ranges = {};
    for (const [name, f] of this.inputs) {
      if (f.info.fromRobot) ranges[name] = { min: f.info.min, max: f.info.max };
    }
    this.calibrated = calibrate(current, ranges);
    this._updateRanges();
  }

  /** The gains as edited: a field's parsed text, else the robot's value. */
  edited() {
    /** @type {Record<string, any>} */
    const out = { ...((this.gains && this.gains.values) || {}) };
    for (const name of this.dirtyNames()) {
      const v = this._parse(name, this.inputs.get(name).input.value);
      if (v !== undefined) out[name] = v;
    }
    return out;
  }

  /**
   * A gain's safe range with the other gains as edited: the announced range narrowed by the sampled-law
   * conditions at the edited values (two values each shown inside their range are safe together).
   * @param {string} name
   * @param {Record<string, any>} [values] the gains as edited
   * @returns {GainInfo}
   */
  effectiveInfo(name, values = this.edited()) {
    const f = this.inputs.get(name);
    const info = f.info;
    if (!this.calibrated || !this.calibrated.length || typeof values[name] !== "number") return info;
    const r = rangeWith(this.calibrated, values, name);
    const out = { ...info };
    // the announced bound stands unless the edit moves it (not by the last digit of a rounding)
    const tol = (/** @type {number} */ b) => Math.abs(b) * 1e-9;
    if (typeof r.max === "number" && (typeof out.max !== "number" || r.rawMax < out.max - tol(out.max))) {
      out.max = r.max;
      out.max_inclusive = true;
    }
    if (typeof r.min === "number" && (typeof out.min !== "number" || r.rawMin > out.min + tol(out.min))) {
      out.min = r.min;
      out.min_inclusive = true;
    }
    return out;
  }

  /** Every field's line shows its range with the others as now edited. */
  _updateRanges() {
    const values = this.edited();
    for (const name of this.inputs.keys()) this._help(name, values);
  }

  /**
   * @param {string[]} names
   * @param {Record<string, import("./state.js").GainSpec> | null | undefined} spec
   */
  _build(names, spec) {
    this.inputs.clear();
    const frag = document.createDocumentFragment();
    const groups = [{ id: "paper", title: "Paper (Table 2)", names: TABLE2 }, ...GROUPS];
    const placed = new Set();
    const lists = [];
    for (const grp of groups) {
      const here = grp.names.filter((n) => names.includes(n));
      here.forEach((n) => placed.add(n));
      if (here.length) lists.push({ ...grp, here });
    }
    const rest = names.filter((n) => !placed.has(n));
    if (rest.length) lists.push({ id: "other", title: "Other", here: rest });
    let advanced = null;
    for (const grp of lists) {
      const fs = document.createElement("fieldset");
      fs.className = "gains-group";
      fs.dataset.group = grp.id;
      const legend = document.createElement("legend");
      legend.textContent = grp.title;
      const list = document.createElement("div");
      list.className = "gains-list";
      for (const name of grp.here) list.append(this._field(name, infoOf(name, spec)));
      fs.append(legend, list);
      if (grp.id === "paper") {
        frag.append(fs);
      } else {
        if (!advanced) {
          advanced = document.createElement("details");
          advanced.className = "gains-adv";
          advanced.id = "gains-advanced";
          const sum = document.createElement("summary");
          sum.textContent = "Advanced: the corrected law's and the RBF network's gains";
          advanced.append(sum);
          frag.append(advanced);
        }
        advanced.append(fs);
      }
    }
    this.container.replaceChildren(frag);
  }

  /**
   * A field with the spec the robot now announces (it may arrive after the values): a choice becomes a
   * list, the rest keeps its element and the text typed in it.
   * @param {string} name
   * @param {GainInfo} info
   */
  _refit(name, info) {
    const f = this.inputs.get(name);
    const wantSelect = Array.isArray(info.options);
    if (wantSelect === (f.input.tagName === "SELECT")) {
      f.info = info;
      return;
    }
    const typed = this.isDirty(name) ? f.input.value : null;
    const shown = f.shown;
    const wrap = this._field(name, info);
    f.wrap.replaceWith(wrap);
    const g = this.inputs.get(name);
    g.shown = shown;
    if (typed !== null) {
      if (wantSelect && ![...g.input.options].some((o) => o.value === typed)) g.input.append(new Option(typed, typed));
      g.input.value = typed;
    }
  }

  /**
   * @param {string} name
   * @param {GainInfo} info
   */
  _field(name, info) {
    const id = `gain-${name}`;
    const wrap = document.createElement("div");
    wrap.className = "gain";
    wrap.dataset.gain = name;
    const label = document.createElement("label");
    label.htmlFor = id;
    const labelText = document.createElement("span");
    labelText.className = "name";
    const unit = document.createElement("span");
    unit.className = "unit";
    label.append(labelText, unit);
    let input;
    if (Array.isArray(info.options)) {
      input = document.createElement("select");
      for (const o of info.options) input.append(new Option(String(o), String(o)));
    } else {
      input = document.createElement("input");
      input.type = "text";
      input.inputMode = "decimal";
      input.autocomplete = "off";
      input.spellcheck = false;
    }
    input.id = id;
    input.name = name;
    input.dataset.gain = name;
    const help = document.createElement("span");
    help.className = "gain-help";
    help.id = `${id}-help`;
    const err = document.createElement("span");
    err.className = "field-error";
    err.id = `${id}-err`;
    err.setAttribute("role", "alert");
    input.setAttribute("aria-describedby", `${help.id} ${err.id}`);
    const onEdit = () => {
      this._markDirty(name);
      this._updateDirty();
      this._updateRanges();
    };
    input.addEventListener("input", onEdit);
    input.addEventListener("change", onEdit);
    wrap.append(label, input, help, err);
    this.inputs.set(name, { input, err, wrap, help, unit, labelText, info, shown: "" });
    return wrap;
  }

  /**
   * The line under a field: description, unit, safe range (with the other gains as edited), the paper's value.
   * @param {string} name
   * @param {Record<string, any>} [values] the gains as edited
   */
  _help(name, values) {
    const f = this.inputs.get(name);
    const info = values ? this.effectiveInfo(name, values) : f.info;
    const labelText = info.symbol ? `${info.symbol} (${name}) ` : `${name} `;
    if (f.labelText.textContent !== labelText) f.labelText.textContent = labelText;
    f.unit.textContent = info.unit ? `[${info.unit}]` : "";
    const parts = [];
    if (info.description) parts.push(info.description);
    const range = rangeText(info);
    if (range) parts.push(`safe ${range}`);
    if (info.paper !== undefined) parts.push(`paper ${fmtGain(info.paper)}`);
    else if (info.default !== undefined) parts.push(`default ${fmtGain(info.default)}`);
    const text = parts.join(" · ");
    if (f.help.textContent !== text) f.help.textContent = text;
    f.wrap.title = text;
  }

  /**
   * The value a field's text stands for (of the robot's value's type), or undefined.
   * @param {string} name
   * @param {string} text
   * @returns {number | string | boolean | undefined}
   */
  _parse(name, text) {
    const current = this.gains && this.gains.values ? this.gains.values[name] : undefined;
    const t = String(text).trim();
    if (typeof current === "string") return t;
    if (typeof current === "boolean") return t === "true" ? true : t === "false" ? false : undefined;
    if (t === "") return undefined;
    const v = Number(t);
    return Number.isFinite(v) ? v : undefined;
  }

  /** A field differs from the robot's value when its text is not what was shown for that value. @param {string} name */
  isDirty(name) {
    const f = this.inputs.get(name);
    return !!f && f.input.value.trim() !== f.shown;
  }

  /** @param {string} name */
  _markDirty(name) {
    const f = this.inputs.get(name);
    const d = this.isDirty(name);
    f.wrap.classList.toggle("dirty", d);
    if (d) f.input.dataset.edited = "1";
    else delete f.input.dataset.edited;
  }

  dirtyNames() {
    return [...this.inputs.keys()].filter((n) => this.isDirty(n));
  }

  _updateDirty() {
    if (!this.dirtyEl) return;
    const n = this.dirtyNames().length;
    this.dirtyEl.textContent = n ? `${n} changed` : "";
    this.dirtyEl.className = n ? "chip dirty" : "chip";
  }

  clearErrors() {
    this.errorEl.textContent = "";
    for (const { input, err } of this.inputs.values()) {
      input.removeAttribute("aria-invalid");
      err.textContent = "";
    }
  }

  /** Parsed values of the changed fields ({} if none), or null after marking the fields that are wrong. */
  read() {
    this.clearErrors();
    /** @type {Record<string, any>} */
    const out = {};
    let ok = true;
    const current = (this.gains && this.gains.values) || {};
    const edited = this.edited();
    for (const name of this.dirtyNames()) {
      const { input, err } = this.inputs.get(name);
      const info = this.effectiveInfo(name, edited);
      const v = this._parse(name, input.value);
      let problem = null;
      if (v === undefined) problem = typeof current[name] === "boolean" ? "enter true or false" : "enter a finite number";
      else if (typeof v === "number" && info.integer && !Number.isInteger(v)) problem = "enter a whole number";
      else if (typeof v === "number" && outOfRange(v, info)) problem = `${name} = ${input.value.trim()} is outside the safe range ${rangeText(info)}`;
      if (problem) {
        this._mark(name, problem);
        ok = false;
      } else {
        out[name] = v;
      }
    }
    // a gain left as it is may leave its safe range because of the others edited
    if (ok && Object.keys(out).length) {
      for (const name of this.inputs.keys()) {
        if (name in out || typeof current[name] !== "number") continue;
        const info = this.effectiveInfo(name, edited);
        if (outOfRange(current[name], info)) {
          this._mark(name, `with the gains as edited, ${name} = ${fmtGain(current[name])} is outside its safe range ${rangeText(info)}: change it too, or the others less`);
          ok = false;
        }
      }
    }
    // each marked field says what is wrong under it; the form's feedback line says nothing was sent
    if (!ok) this.errorEl.textContent = "";
    return ok ? out : null;
  }

  /**
   * The request body: only the changed gains, for the controller shown.
   * @param {Record<string, any>} values
   */
  payload(values) {
    /** @type {{values: Record<string, any>, controller_id?: string}} */
    const body = { values };
    if (this.gains && this.gains.controller_id) body.controller_id = this.gains.controller_id;
    return body;
  }

  /**
   * Mark a field as wrong with `message` under it; a field folded under "advanced" opens it.
   * @param {string} name
   * @param {string} message
   */
  _mark(name, message) {
    const { input, err, wrap } = this.inputs.get(name);
    input.setAttribute("aria-invalid", "true");
    err.textContent = message;
    const adv = wrap.closest("details.gains-adv");
    if (adv && !(/** @type {HTMLDetailsElement} */ (adv)).open) /** @type {HTMLDetailsElement} */ (adv).open = true;
  }

  /**
   * errs: [{field, message}] — field may be null, then the message is searched for a gain name.
   * @param {import("./api.js").FieldError[]} errs
   */
  showErrors(errs) {
    const general = [];
    const names = [...this.inputs.keys()];
    for (const e of errs) {
      let field = e.field && this.inputs.has(e.field) ? e.field : null;
      if (!field && e.message) field = blamedGain(e.message, names);
      if (field) {
        this._mark(field, e.message);
      } else {
        general.push(e.field ? `${e.field}: ${e.message}` : e.message);
      }
    }
    this.errorEl.textContent = general.join("; ");
  }
}

// @ts-check
// The safe range of a gain with the other gains as they are being edited.
//
// The robot announces, per gain, the range that keeps its sampled-data conditions true with the other
// gains at their CURRENT values (controller.gains.sampled_range). Two values each inside those ranges
// may break a condition together. The conditions (controller.gains.sampled_conditions, the loops of
// docs/controllers.md "Safe ranges") all read `P h(gains) < 1`: `h` is the part made of gains and
// numbers, mirrored here; `P` is one of a few quantities the page is not told: the control period dt,
// dt times the top speed, and dt over the actuator envelopes. Each `P` is recovered from the announced
// ranges: every announced bound is admissible with the others at their current values, so
// `P <= 1 / h(bound)` for every condition that uses `P`, with equality (up to the robot's inward
// rounding) for the bound that condition sets. The smallest of these is the `P` used: never below the
// true one, so a range recomputed from it never shows a refused value as safe, and one condition that
// binds (c1's bound, for dt) gives `P` to all the others that share it.

/** @typedef {Record<string, any>} Values */
/** @typedef {{name: string, param: string, gains: string[], h: (g: Values) => number}} Condition */

/** @param {Values} g */
const reach = (g) => g.k2 + g.eta2 / g.boundary_layer; // K = k2 + eta2/boundary_layer [1/s]
/** @param {Values} g */
const g2 = (g) => g.lam1 ** 2 + g.beta1 ** 2;
const REACH = ["k2", "eta2", "boundary_layer"];
/** k2 = 1.1 C of Levant's super-twisting gains (controller.gains.levant_gains) */
const LEVANT_K2 = 1.1;

/**
 * The conditions of a gain set, each as `P h(gains) < 1` with `h` as in controller.gains.sampled_conditions
 * and `P` named by `param`: "dt" [s]; "dt_vmax" = dt v_max [m]; "dt_pos_env" = dt / (2 T_max b2),
 * "dt_head_env" = dt / (2 T_max b1), "dt_b2_env" = dt (2 T_max b2)^2. Which law's conditions apply is
 * read from the gains the robot has (the law's model decides its fields).
 * @param {Values} v
 * @returns {Condition[]}
 */
export function conditionsOf(v) {
  /** @type {Condition[]} */
  const out = [];
  const has = (/** @type {string[]} */ ...names) => names.every((n) => typeof v[n] === "number");
  /** @param {string} name @param {string} param @param {string[]} gains @param {(g: Values) => number} h */
  const add = (name, param, gains, h) => out.push({ name, param, gains, h });
  if (has("lipschitz_pos", "lipschitz_head", "c1", "c2", "a1")) {
    // RBFN-SOSMC
    add("position_along", "dt", ["c1"], (g) => g.c1 / 2);
    add("position_lateral", "dt", ["c2"], (g) => g.c2 / 2);
    add("heading_damping", "dt", ["a1"], (g) => g.a1 / 2);
    add("heading_stiffness", "dt", ["a1"], (g) => 1 / (2 * g.a1));
    if (has("lam1", "beta1")) {
      add("st_position_step", "dt_pos_env", ["lipschitz_pos", "lam1", "beta1"],
        (g) => (LEVANT_K2 * g.lipschitz_pos) / Math.sqrt(g2(g)));
    }
    add("st_heading_step", "dt_head_env", ["lipschitz_head"], (g) => LEVANT_K2 * g.lipschitz_head);
  } else if (has("c1", "c2", "a1", "a2", ...REACH)) {
    // BHSMC and ABHSMC
    add("position_along", "dt", ["c1", ...REACH], (g) => (g.c1 + reach(g)) / 2);
    add("position_lateral", "dt", ["c2", ...REACH], (g) => (g.c2 + reach(g)) / 2);
    add("heading_damping", "dt", ["a1", "a2"], (g) => (g.a1 + g.a2) / 2);
    add("heading_stiffness", "dt", ["a1", "a2"], (g) => (1 + g.a1 * g.a2) / (2 * (g.a1 + g.a2)));
    if (v.adaptation === "lumped" && has("predictor_rate_per_s", "gamma_dv", "gamma_dw", "sliding_weight", "lam1", "beta1")) {
      const P = "predictor_rate_per_s";
      add("predictor", "dt", [P], (g) => g[P] / 2);
      add("adaptation_gamma_dv_predictor", "dt", ["gamma_dv", P], (g) => g.gamma_dv / g[P]);
      add("adaptation_gamma_dw_predictor", "dt", ["gamma_dw", P], (g) => g.gamma_dw / g[P]);
      add("adaptation_gamma_dv_sliding", "dt", ["gamma_dv", "sliding_weight", "lam1", "beta1", ...REACH],
        (g) => (g.gamma_dv * g.sliding_weight * g2(g)) / reach(g));
      add("adaptation_gamma_dw_sliding", "dt", ["gamma_dw", "sliding_weight", "a2"],
        (g) => (g.gamma_dw * g.sliding_weight) / g.a2);
      if (has("gamma_b2") && v.gamma_b2 > 0) add("adaptation_gamma_b2", "dt_b2_env", ["gamma_b2", P], (g) => g.gamma_b2 / g[P]);
    } else if (has("gamma1", "gamma2", "lam1", "beta1")) {
      for (const name of ["gamma1", "gamma2"]) {
        add(`adaptation_${name}`, "dt", [name, "lam1", "beta1", ...REACH], (g) => (g[name] * g2(g)) / reach(g));
      }
    }
  }
  if (has("k_lat_per_m", "steer_max_rad")) {
    add("cross_track", "dt_vmax", ["k_lat_per_m", "steer_max_rad"], (g) => (g.k_lat_per_m * g.steer_max_rad) / Math.PI);
  }
  return out;
}

/**
 * Each condition with its `P` (as `C`), from the announced ranges at the current values (see the top of
 * this file); a condition whose `P` no announced bound tells anything of is left out (the robot still
 * checks it).
 * @param {Values} current the robot's gains
 * @param {Record<string, {min?: number, max?: number}>} ranges the announced range per gain
 * @returns {{cond: Condition, C: number}[]}
 */
export function calibrate(current, ranges) {
  const conds = conditionsOf(current);
  /** @type {Record<string, number>} */
  const P = {};
  for (const cond of conds) {
    const h0 = cond.h(current);
    if (!(h0 > 0 && Number.isFinite(h0))) continue;
    for (const name of cond.gains) {
      const r = ranges[name];
      if (!r) continue;
      for (const b of [r.min, r.max]) {
        if (typeof b !== "number" || !Number.isFinite(b) || b === current[name]) continue;
        const h = cond.h({ ...current, [name]: b });
        // only a bound on the side where h grows says something of P
        if (h > h0 && Number.isFinite(h)) P[cond.param] = Math.min(P[cond.param] ?? Infinity, 1 / h);
      }
    }
  }
  const out = [];
  for (const cond of conds) {
    const C = P[cond.param];
    if (typeof C === "number" && Number.isFinite(C) && C > 0) out.push({ cond, C });
  }
  return out;
}

/** `x` rounded to 4 significant digits towards the inside of a range. @param {number} x @param {boolean} up */
function roundInside(x, up) {
  if (x === 0 || !Number.isFinite(x)) return x;
  const e = Math.floor(Math.log10(Math.abs(x))) - 3;
  const q = 10 ** e;
  const r = (up ? Math.ceil(x / q) : Math.floor(x / q)) * q;
  return Number(r.toFixed(Math.max(0, -e)));
}

/**
 * The range of gain `name` that keeps every calibrated condition true with the other gains at `values`
 * (bisection, as controller.gains.sampled_range; each condition is monotone in each gain), rounded
 * inwards to 4 significant digits (`rawMin` / `rawMax`: before rounding). `{}` sides are unbounded by the
 * conditions.
 * @param {{cond: Condition, C: number}[]} calibrated
 * @param {Values} values the gains as edited (numbers)
 * @param {string} name
 * @returns {{min?: number, max?: number, rawMin?: number, rawMax?: number}}
 */
export function rangeWith(calibrated, values, name) {
  /** @type {{min?: number, max?: number, rawMin?: number, rawMax?: number}} */
  const out = {};
  const ref = Math.abs(values[name]) || 1;
  for (const { cond, C } of calibrated) {
    if (!cond.gains.includes(name)) continue;
    const f = (/** @type {number} */ t) => C * cond.h({ ...values, [name]: t });
    const lo = ref * 1e-12;
    const hi = ref * 2 ** 60;
    const fl = f(lo);
    const fh = f(hi);
    if (!(Number.isFinite(fl) || Number.isFinite(fh))) continue;
    const increasing = !(fh < fl);
    if (increasing ? !(fh >= 1) : !(fl >= 1)) continue; // not bounded on that side
    // bisection in log space between a value that holds and one that does not
    let ok = increasing ? lo : hi;
    let bad = increasing ? hi : lo;
    if (!(f(ok) < 1)) {
      // no value of this gain meets the condition with the others as edited
      out.min = Infinity;
      out.max = -Infinity;
      continue;
    }
    for (let i = 0; i < 80; i++) {
      const mid = Math.sqrt(ok * bad);
      if (f(mid) < 1) ok = mid;
      else bad = mid;
    }
    if (increasing) {
      out.rawMax = Math.min(out.rawMax ?? Infinity, ok);
      out.max = Math.min(out.max ?? Infinity, roundInside(ok, false));
    } else {
      out.rawMin = Math.max(out.rawMin ?? -Infinity, ok);
      out.min = Math.max(out.min ?? -Infinity, roundInside(ok, true));
    }
  }
  return out;
}

/**
 * Whether the edited `values` meet every calibrated condition; the first broken one otherwise.
 * @param {{cond: Condition, C: number}[]} calibrated
 * @param {Values} values
 * @returns {Condition | null}
 */
export function broken(calibrated, values) {
  for (const { cond, C } of calibrated) {
    if (!(C * cond.h(values) < 1)) return cond;
  }
  return null;
}

// @ts-check
// The safe range of a gain with the other gains as they are being edited.
//
// The robot announces, per gain, the range that keeps its sampled-data conditions true with the other
// gains at their CURRENT values (controller.gains.sampled_range). Two values each inside those ranges
// may break a condition together. The conditions (controller.gains.sampled_conditions, the loops of
// docs/controllers.md "Safe ranges") all read `C h(gains) < 1`: `h` is the part made of gains, mirrored
// here; `C` holds what the page is not told (the control period dt, the top speed, the actuator
// envelope). `C` is recovered from the announced ranges: every announced bound is admissible with the
// others at their current values, so `C <= 1 / h(bound)` for each of them, with equality (up to the
// robot's inward rounding) for the bound the condition sets. The smallest of these is the `C` used:
// never below the true one, so a range recomputed from it never shows a refused value as safe.

/** @typedef {Record<string, any>} Values */
/** @typedef {{name: string, gains: string[], h: (g: Values) => number}} Condition */

/** @param {Values} g */
const reach = (g) => g.k2 + g.eta2 / g.boundary_layer; // K = k2 + eta2/boundary_layer [1/s]
/** @param {Values} g */
const g2 = (g) => g.lam1 ** 2 + g.beta1 ** 2;
const REACH = ["k2", "eta2", "boundary_layer"];

/**
 * The conditions of a gain set, each as `C h(gains) < 1` with `h` as in controller.gains.sampled_conditions
 * (the constant factors dt/2, 2/pi, 1.1, ... are part of `C`). Which law's conditions apply is read
 * from the gains the robot has (the law's model decides its fields).
 * @param {Values} v
 * @returns {Condition[]}
 */
export function conditionsOf(v) {
  /** @type {Condition[]} */
  const out = [];
  const has = (/** @type {string[]} */ ...names) => names.every((n) => typeof v[n] === "number");
  if (has("lipschitz_pos", "lipschitz_head", "c1", "c2", "a1")) {
    // RBFN-SOSMC
    out.push({ name: "position_along", gains: ["c1"], h: (g) => g.c1 });
    out.push({ name: "position_lateral", gains: ["c2"], h: (g) => g.c2 });
    out.push({ name: "heading_damping", gains: ["a1"], h: (g) => g.a1 });
    out.push({ name: "heading_stiffness", gains: ["a1"], h: (g) => 1 / g.a1 });
    if (has("lam1", "beta1")) {
      out.push({ name: "st_position_step", gains: ["lipschitz_pos", "lam1", "beta1"],
        h: (g) => g.lipschitz_pos / Math.sqrt(g2(g)) });
    }
    out.push({ name: "st_heading_step", gains: ["lipschitz_head"], h: (g) => g.lipschitz_head });
  } else if (has("c1", "c2", "a1", "a2", ...REACH)) {
    // BHSMC and ABHSMC
    out.push({ name: "position_along", gains: ["c1", ...REACH], h: (g) => g.c1 + reach(g) });
    out.push({ name: "position_lateral", gains: ["c2", ...REACH], h: (g) => g.c2 + reach(g) });
    out.push({ name: "heading_damping", gains: ["a1", "a2"], h: (g) => g.a1 + g.a2 });
    out.push({ name: "heading_stiffness", gains: ["a1", "a2"], h: (g) => (1 + g.a1 * g.a2) / (g.a1 + g.a2) });
    if (v.adaptation === "lumped" && has("predictor_rate_per_s", "gamma_dv", "gamma_dw", "sliding_weight", "lam1", "beta1")) {
      const P = "predictor_rate_per_s";
      out.push({ name: "predictor", gains: [P], h: (g) => g[P] });
      out.push({ name: "adaptation_gamma_dv_predictor", gains: ["gamma_dv", P], h: (g) => g.gamma_dv / g[P] });
      out.push({ name: "adaptation_gamma_dw_predictor", gains: ["gamma_dw", P], h: (g) => g.gamma_dw / g[P] });
      out.push({ name: "adaptation_gamma_dv_sliding", gains: ["gamma_dv", "sliding_weight", "lam1", "beta1", ...REACH],
        h: (g) => (g.gamma_dv * g.sliding_weight * g2(g)) / reach(g) });
      out.push({ name: "adaptation_gamma_dw_sliding", gains: ["gamma_dw", "sliding_weight", "a2"],
        h: (g) => (g.gamma_dw * g.sliding_weight) / g.a2 });
      if (has("gamma_b2") && v.gamma_b2 > 0) {
        out.push({ name: "adaptation_gamma_b2", gains: ["gamma_b2", P], h: (g) => g.gamma_b2 / g[P] });
      }
    } else if (has("gamma1", "gamma2", "lam1", "beta1")) {
      for (const name of ["gamma1", "gamma2"]) {
        out.push({ name: `adaptation_${name}`, gains: [name, "lam1", "beta1", ...REACH], h: (g) => (g[name] * g2(g)) / reach(g) });
      }
    }
  }
  if (has("k_lat_per_m", "steer_max_rad")) {
    out.push({ name: "cross_track", gains: ["k_lat_per_m", "steer_max_rad"], h: (g) => g.k_lat_per_m * g.steer_max_rad });
  }
  return out;
}

/**
 * `C` of each condition, from the announced ranges at the current values (see the top of this file);
 * a condition no announced bound tells anything of is left out (the robot still checks it).
 * @param {Values} current the robot's gains
 * @param {Record<string, {min?: number, max?: number}>} ranges the announced range per gain
 * @returns {{cond: Condition, C: number}[]}
 */
export function calibrate(current, ranges) {
  const out = [];
  for (const cond of conditionsOf(current)) {
    const h0 = cond.h(current);
    if (!(h0 > 0 && Number.isFinite(h0))) continue;
    let C = Infinity;
    for (const name of cond.gains) {
      const r = ranges[name];
      if (!r) continue;
      for (const b of [r.min, r.max]) {
        if (typeof b !== "number" || !Number.isFinite(b) || b === current[name]) continue;
        const h = cond.h({ ...current, [name]: b });
        // only the bound on the side where h grows says something of C
        if (h > h0 && Number.isFinite(h)) C = Math.min(C, 1 / h);
      }
    }
    if (Number.isFinite(C) && C > 0) out.push({ cond, C });
  }
  return out;
}

/** `x` rounded to 4 significant digits towards the inside of a range. @param {number} x @param {boolean} up */
function roundInside(x, up) {
  if (x === 0 || !Number.isFinite(x)) return x;
  const e = Math.floor(Math.log10(Math.abs(x))) - 3;
  const q = 10 ** e;
  const r = (up ? Math.ceil(x / q - 1e-9) : Math.floor(x / q + 1e-9)) * q;
  return Number(r.toFixed(Math.max(0, -e)));
}

/**
 * The range of gain `name` that keeps every calibrated condition true with the other gains at `values`
 * (bisection, as controller.gains.sampled_range; each condition is monotone in each gain), rounded
 * inwards to 4 significant digits. `{}` sides are unbounded by the conditions.
 * @param {{cond: Condition, C: number}[]} calibrated
 * @param {Values} values the gains as edited (numbers)
 * @param {string} name
 * @returns {{min?: number, max?: number}}
 */
export function rangeWith(calibrated, values, name) {
  /** @type {{min?: number, max?: number}} */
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
    if (increasing) out.max = Math.min(out.max ?? Infinity, roundInside(ok, false));
    else out.min = Math.max(out.min ?? -Infinity, roundInside(ok, true));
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

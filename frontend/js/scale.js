// @ts-check
// Axis scales shared by the live panels (charts.js) and the history (plots.js): nice ticks, a y range
// that one absurd value cannot flatten, and two axes whose zeros line up.

/**
 * A value is "absurd" (left out of the scale and marked) when it lies more than CLIP_FACTOR robust
 * scales outside the bulk of the data: the scale is the largest of the bulk's spread, the bulk's
 * magnitude and SCALE_FLOOR. The bulk is the data without its 2 % extremes (at least one value each
 * side). Only orders of magnitude are clipped: a genuine, rare excursion (a robot starting to drive
 * at the end of a window of standstill) stays in view.
 */
const CLIP_FACTOR = 1000;
const SCALE_FLOOR = 1e-2;
/** values sampled per axis for the quantiles (a subsample) */
const QUANTILE_SAMPLES = 800;

/**
 * About `target` round tick values (1, 2 or 5 times a power of ten apart) covering [lo, hi].
 * @param {number} lo
 * @param {number} hi
 * @param {number} target
 */
export function niceTicks(lo, hi, target) {
  if (!(hi > lo)) {
    const c = Number.isFinite(lo) ? lo : 0;
    lo = c - 1;
    hi = c + 1;
  }
  const raw = (hi - lo) / target;
  const p = 10 ** Math.floor(Math.log10(raw));
  let step = 10 * p;
  for (const m of [1, 2, 2.5, 5, 10]) {
    if (m * p >= raw) {
      step = m * p;
      break;
    }
  }
  const ticks = [];
  const first = Math.ceil(lo / step - 1e-9);
  for (let k = first; k * step <= hi + 1e-9 * step && ticks.length < 50; k++) ticks.push(+(k * step).toPrecision(12));
  return { ticks, step };
}

/**
 * The y range of one axis from the values in view: the full range unless a few values lie far
 * outside the bulk (an absurd 1e80, a blown-up state), then the bulk's range, and how many values
 * were left out. Returns {lo, hi, clipped, clipLo, clipHi, extreme}.
 * @param {ArrayLike<number>} values
 * @returns {{lo: number, hi: number, clipped: number, clipLo?: boolean, clipHi?: boolean, extreme?: number}}
 */
export function robustRange(values) {
  const n = values.length;
  if (!n) return { lo: NaN, hi: NaN, clipped: 0 };
  let lo = Infinity;
  let hi = -Infinity;
  for (let i = 0; i < n; i++) {
    const v = values[i];
    if (v < lo) lo = v;
    if (v > hi) hi = v;
  }
  const stride = Math.max(1, Math.floor(n / QUANTILE_SAMPLES));
  const sub = [];
  for (let i = 0; i < n; i += stride) sub.push(values[i]);
  sub.sort((x, y) => x - y);
  if (sub.length < 3) return { lo, hi, clipped: 0 };
  const k = Math.max(1, Math.floor(0.02 * sub.length));
  const qlo = sub[k];
  const qhi = sub[sub.length - 1 - k];
  const scale = Math.max(qhi - qlo, Math.abs(qlo), Math.abs(qhi), SCALE_FLOOR);
  const allowLo = qlo - CLIP_FACTOR * scale;
  const allowHi = qhi + CLIP_FACTOR * scale;
  if (lo >= allowLo && hi <= allowHi) return { lo, hi, clipped: 0 };
  // the view: every value inside the allowed band (so a genuine but rare excursion stays in view)
  let vlo = Infinity;
  let vhi = -Infinity;
  let clipped = 0;
  let extreme = 0;
  for (let i = 0; i < n; i++) {
    const v = values[i];
    if (v < allowLo || v > allowHi) {
      clipped += 1;
      if (Math.abs(v) > Math.abs(extreme)) extreme = v;
      continue;
    }
    if (v < vlo) vlo = v;
    if (v > vhi) vhi = v;
  }
  return { lo: vlo, hi: vhi, clipped, extreme, clipLo: lo < allowLo, clipHi: hi > allowHi };
}

/**
 * Two axes [lo, hi] that both contain 0, widened so that 0 sits at the same height on both (the
 * panel's zero line is then one line for both scales).
 * @param {number[]} a
 * @param {number[]} b
 * @returns {number[][]}
 */
export function alignZeros(a, b) {
  const r = [a, b].map(([lo, hi]) => [Math.min(lo, 0), Math.max(hi, 0)]);
  const frac = r.map(([lo, hi]) => (hi > lo ? -lo / (hi - lo) : 0.5)); // zero's height from the bottom
  const fit = (/** @type {number} */ f) => r.map(([lo, hi]) => {
    if (f <= 0) return [0, hi > 0 ? hi : 1];
    if (f >= 1) return [lo < 0 ? lo : -1, 0];
    const span = Math.max(-lo / f, hi / (1 - f));
    return [-f * span, (1 - f) * span];
  });
  let best = null;
  let bestWaste = Infinity;
  for (const f of [frac[0], frac[1], (frac[0] + frac[1]) / 2, 0.5]) {
    // zero at the bottom (top) only works if no axis has negative (positive) values
    if ((f <= 0 && r.some(([lo]) => lo < 0)) || (f >= 1 && r.some(([, hi]) => hi > 0))) continue;
    const out = fit(f);
    // waste: how much each axis was widened relative to its own span
    const waste = out.reduce((w, [lo, hi], k) => w + (hi - lo) / Math.max(1e-12, r[k][1] - r[k][0]), 0);
    if (waste < bestWaste) {
      bestWaste = waste;
      best = out;
    }
  }
  return best;
}


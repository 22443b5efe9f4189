// @ts-check
// Number formatting shared by the plots, the gains editor and the event list: values at a few
// significant digits, no "-0.000", absurd magnitudes in exponent form.

/**
 * `v` at `sig` significant digits; |v| below `floor` (e.g. the resolution of a panel) prints as 0.
 * Non-finite or non-number values print as "–".
 * @param {unknown} v
 * @param {number} [sig]
 * @param {number} [floor]
 * @returns {string}
 */
export function fmtNum(v, sig = 3, floor = 0) {
  if (typeof v !== "number" || !Number.isFinite(v)) return "–";
  const a = Math.abs(v);
  if (a === 0 || a < floor) return "0";
  if (a >= 1e5 || a < 1e-4) return v.toExponential(Math.max(0, sig - 1)).replace("e+", "e");
  const d = Math.min(6, Math.max(0, sig - 1 - Math.floor(Math.log10(a))));
  const s = v.toFixed(d);
  return /^-0(\.0*)?$/.test(s) ? s.slice(1) : s;
}

/**
 * A value with its unit ("0.123 m/s"); units of "" or "–" are left out.
 * @param {unknown} v
 * @param {string | null | undefined} unit
 * @param {number} [sig]
 * @param {number} [floor]
 * @returns {string}
 */
export function fmtWithUnit(v, unit, sig = 3, floor = 0) {
  const s = fmtNum(v, sig, floor);
  return unit && unit !== "–" && s !== "–" ? `${s} ${unit}` : s;
}

/**
 * The exponent of the last significant digit of a tick step: -4 for 0.0025, -1 for 0.5, 1 for 20
 * (a step is a 1, 2, 2.5 or 5 times a power of ten; up to 6 significant digits are looked for).
 * @param {number} step
 * @returns {number}
 */
export function stepDigitExp(step) {
  const a = Math.abs(step);
  if (!(a > 0) || !Number.isFinite(a)) return 0;
  let e = Math.floor(Math.log10(a) + 1e-9);
  for (let i = 0; i < 6; i++) {
    const m = a / 10 ** e;
    if (Math.abs(m - Math.round(m)) < 1e-6 * Math.max(1, m)) break;
    e -= 1;
  }
  return e;
}

/**
 * A tick label for a tick step `step`: as many decimals as the step has (0.0025 -> 4, 0.25 -> 2);
 * exponent form for huge/tiny ticks, with the step's significant digits.
 * @param {number} v
 * @param {number} step
 * @returns {string}
 */
export function fmtTick(v, step) {
  if (Math.abs(v) < step * 1e-6) return "0";
  const a = Math.max(Math.abs(v), step);
  const e = stepDigitExp(step);
  if (a >= 1e5 || step < 1e-5) {
    const digits = Math.max(0, Math.min(6, Math.floor(Math.log10(Math.abs(v)) + 1e-9) - e));
    return v.toExponential(digits).replace("e+", "e");
  }
  return v.toFixed(Math.min(6, Math.max(0, -e)));
}

/**
 * A gain value as shown in the editor: at most 6 significant digits (the full value is kept apart).
 * @param {unknown} v
 * @returns {string}
 */
export function fmtGain(v) {
  if (typeof v === "number") {
    if (!Number.isFinite(v)) return String(v);
    if (Number.isInteger(v)) return String(v);
    const a = Math.abs(v);
    if (a !== 0 && (a >= 1e6 || a < 1e-4)) return v.toExponential(5).replace(/\.?0+e/, "e");
    return String(Number(v.toPrecision(6)));
  }
  return String(v);
}

/**
 * Compact, rounded text of an event detail value (numbers at 3 significant digits).
 * @param {unknown} v
 * @param {number} [depth] nesting level (inner lists and objects are summarised)
 * @returns {string}
 */
export function fmtDetail(v, depth = 0) {
  if (v === null || v === undefined) return "–";
  if (typeof v === "number") return Number.isInteger(v) && Math.abs(v) < 1e15 ? String(v) : fmtNum(v, 3);
  if (typeof v === "string") return v.length > 80 ? `${v.slice(0, 77)}…` : v;
  if (typeof v === "boolean") return v ? "yes" : "no";
  if (Array.isArray(v)) {
    if (depth > 0) return `[${v.length} items]`;
    const items = v.slice(0, 4).map((/** @type {unknown} */ x) => fmtDetail(x, depth + 1));
    return `[${items.join(", ")}${v.length > 4 ? `, … ${v.length - 4} more` : ""}]`;
  }
  if (typeof v === "object") {
    if (depth > 0) return "{…}";
    const obj = /** @type {Record<string, unknown>} */ (v);
    const keys = Object.keys(obj);
    const parts = keys.slice(0, 6).map((k) => `${k} ${fmtDetail(obj[k], depth + 1)}`);
    return parts.join(", ") + (keys.length > 6 ? `, … ${keys.length - 6} more` : "");
  }
  return String(v);
}

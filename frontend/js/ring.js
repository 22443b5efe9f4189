// @ts-check
// Columnar ring buffer for telemetry: one Float64Array per field, fixed capacity,
// so memory stays bounded however long the page runs.

export class RingBuffer {
  /**
   * @param {string[]} fields numeric field names kept per sample
   * @param {number} capacity maximum number of samples kept (oldest dropped first)
   */
  constructor(fields, capacity) {
    this.fields = fields;
    this.capacity = capacity;
    /** @type {Record<string, Float64Array>} one column per field */
    this.cols = {};
    for (const f of fields) this.cols[f] = new Float64Array(capacity).fill(NaN);
    // one bit per field: the sample carried the field but not as a finite number (null / NaN / ±inf
    // in the robot's message): drawn as a gap and marked, unlike a field the robot never sends
    this.bad = new Uint32Array(capacity);
    /** @type {Record<string, number>} */
    this.bit = Object.fromEntries(fields.map((f, i) => [f, i < 32 ? 1 << i : 0]));
    this.start = 0; // index of the oldest sample
    this.length = 0;
    this.lastT = -Infinity;
  }

  clear() {
    this.start = 0;
    this.length = 0;
    this.lastT = -Infinity;
  }

  /**
   * Append one sample (an object with the field names); missing/None values become NaN.
   * @param {Record<string, unknown>} sample
   * @returns {number} the slot written
   */
  push(sample) {
    let idx;
    if (this.length < this.capacity) {
      idx = (this.start + this.length) % this.capacity;
      this.length += 1;
    } else {
      idx = this.start;
      this.start = (this.start + 1) % this.capacity;
    }
    let bad = 0;
    for (const f of this.fields) {
      const v = sample[f];
      const ok = typeof v === "number" && Number.isFinite(v);
      this.cols[f][idx] = ok ? /** @type {number} */ (v) : NaN;
      if (!ok && v !== undefined && !(typeof v === "string" && v === "")) bad |= this.bit[f];
    }
    this.bad[idx] = bad;
    return idx;
  }

  /**
   * Value of field at logical position i (0 = oldest).
   * @param {string} field
   * @param {number} i
   * @returns {number}
   */
  at(field, i) {
    return this.cols[field][(this.start + i) % this.capacity];
  }

  /**
   * True if the sample at logical position i carried `field` as a non-finite value.
   * @param {string} field
   * @param {number} i
   */
  nonFinite(field, i) {
    return (this.bad[(this.start + i) % this.capacity] & this.bit[field]) !== 0;
  }

  /** The newest value of `field` (NaN when empty). @param {string} field */
  last(field) {
    return this.length ? this.at(field, this.length - 1) : NaN;
  }
}

/**
 * Index of the first sample with t >= t0 in a time-ordered ring (binary search).
 * @param {RingBuffer} ring
 * @param {number} t0 robot time [s]
 * @param {string} [field] the time field
 */
export function firstAtOrAfter(ring, t0, field = "t_robot_s") {
  let lo = 0;
  let hi = ring.length;
  while (lo < hi) {
    const mid = (lo + hi) >> 1;
    if (ring.at(field, mid) < t0) lo = mid + 1;
    else hi = mid;
  }
  return lo;
}

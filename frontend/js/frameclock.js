// @ts-check
// One redraw clock for what the page changes as telemetry arrives (the plots, the map overlay, the
// distance to the goal in the top bar): whatever asked for a change is done in the same animation frame,
// at most one frame per MIN_FRAME_GAP_MS unless asked for now. Each view throttled on its own took frames
// of its own, out of step (and a text changed at every 50 Hz sample took one at every sample): without a
// GPU (a headless or remote browser, software compositing) every frame costs the page's style, layout,
// paint and commit, and a copy of each changed canvas.

/** the least time between two throttled frames [ms]: 20 frames per second */
export const MIN_FRAME_GAP_MS = 50;

class FrameClock {
  constructor() {
    /** @type {Set<() => void>} the drawings of the next frame */
    this.due = new Set();
    /** performance.now() at the start of the last frame [ms] */
    this.lastFrameAt = -Infinity;
    this.frameRequested = false;
    /** @type {ReturnType<typeof setTimeout> | null} */
    this.timer = null;
  }

  /**
   * Run `draw` in the next shared frame: at the next animation frame if `now` (a drag, a resize, a
   * click), else no sooner than MIN_FRAME_GAP_MS after the last frame. Asking again before that frame
   * draws once.
   * @param {() => void} draw
   * @param {boolean} [now]
   */
  request(draw, now = false) {
    this.due.add(draw);
    if (this.frameRequested) return;
    const wait = this.lastFrameAt + MIN_FRAME_GAP_MS - performance.now();
    if (now || wait <= 0) {
      if (this.timer !== null) {
        clearTimeout(this.timer);
        this.timer = null;
      }
      this._animate();
    } else if (this.timer === null) {
      this.timer = setTimeout(() => {
        this.timer = null;
        this._animate();
      }, wait);
    }
  }

  _animate() {
    this.frameRequested = true;
    requestAnimationFrame(() => {
      this.frameRequested = false;
      this.lastFrameAt = performance.now();
      const due = [...this.due];
      this.due.clear();
      for (const draw of due) draw();
    });
  }
}

/** the page's clock (one per page: every view draws in its frames) */
export const frameClock = new FrameClock();

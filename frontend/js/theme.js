// @ts-check
// The page's colour scheme follows the system setting (prefers-color-scheme); the canvases read the
// colours of their text, grid and frame from the style sheet's variables, and redraw on a change.

const QUERY = "(prefers-color-scheme: dark)";

/** Whether the system asks for a dark page. */
export function isDark() {
  return typeof matchMedia === "function" && matchMedia(QUERY).matches;
}

/**
 * The colours a plot canvas draws with (from the style sheet's variables).
 * @returns {{text: string, grid: string, zero: string, frame: string, cursor: string, bg: string, ink: string}}
 */
export function chartColours() {
  const cs = getComputedStyle(document.documentElement);
  const v = (/** @type {string} */ name, /** @type {string} */ fallback) => cs.getPropertyValue(name).trim() || fallback;
  return {
    text: v("--chart-text", "#222"), grid: v("--chart-grid", "#e3e6ea"), zero: v("--chart-zero", "#9aa0a6"),
    frame: v("--chart-frame", "#444"), cursor: v("--chart-cursor", "rgba(0,0,0,0.45)"), bg: v("--panel", "#fff"),
    ink: v("--ink", "#1b1f24"),
  };
}

/** Call `fn` when the system's colour scheme changes. @param {(dark: boolean) => void} fn */
export function onThemeChange(fn) {
  if (typeof matchMedia !== "function") return;
  matchMedia(QUERY).addEventListener("change", (ev) => fn(ev.matches));
}

// @ts-check
// What every view uses: an element by id, and the result of an action next to its control.

/**
 * The page's element with this id (the views are written for index.html, where each one exists).
 * @param {string} id
 * @returns {any} the element (typed loosely: inputs, selects, canvases and details are all reached this way)
 */
export const $ = (id) => document.getElementById(id);

/** @type {WeakMap<HTMLElement, ReturnType<typeof setTimeout>>} */
const feedbackTimers = new WeakMap();

/**
 * Show the result of an action next to the control that caused it; it clears itself after `ms`
 * (12 s for an error, 6 s otherwise; 0 keeps it).
 * @param {HTMLElement | string | null} el the element or its id
 * @param {string} text
 * @param {"info" | "ok" | "error"} [kind]
 * @param {number | null} [ms]
 */
export function feedback(el, text, kind = "info", ms = null) {
  const node = typeof el === "string" ? $(el) : el;
  if (!node) return;
  clearTimeout(feedbackTimers.get(node));
  node.textContent = text;
  node.className = `${node.className.split(" ").filter((/** @type {string} */ c) => !["ok", "error", "info"].includes(c)).join(" ")} ${kind}`;
  node.dataset.kind = kind;
  const life = ms ?? (kind === "error" ? 12000 : 6000);
  if (text && life > 0) {
    feedbackTimers.set(node, setTimeout(() => {
      node.textContent = "";
      delete node.dataset.kind;
    }, life));
  }
}

// @ts-check
// plotly.js (about 4.8 MB, served by the service from the installed plotly package) draws only the history
// view and its PNG/SVG downloads; the live view draws on canvases of its own. It is therefore loaded on
// first use instead of by a script tag, so the first screen does not wait for it to be parsed.

export const PLOTLY_SRC = "/static/plotly.min.js";

/** @type {Promise<any> | null} */
let loading = null;

/** Whether plotly.js is loaded (so a drawn history figure can be changed at once). */
export function plotlyReady() {
  return typeof Plotly !== "undefined";
}

/**
 * plotly.js, loaded once (by a script element of this origin) on the first call.
 * @returns {Promise<any>} the Plotly object
 */
export function loadPlotly() {
  if (plotlyReady()) return Promise.resolve(Plotly);
  if (!loading) {
    loading = new Promise((resolve, reject) => {
      const s = document.createElement("script");
      s.src = PLOTLY_SRC;
      s.async = true;
      s.onload = () => (plotlyReady() ? resolve(Plotly) : reject(new Error(`${PLOTLY_SRC} did not define Plotly`)));
      s.onerror = () => {
        loading = null; // a later call tries again (the service may have been restarting)
        s.remove();
        reject(new Error(`the history plots could not load ${PLOTLY_SRC} from the service; reload the page`));
      };
      document.head.append(s);
    });
  }
  return loading;
}

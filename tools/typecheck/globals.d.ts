// What the page finds in the browser beyond the DOM library: Plotly (a classic script that
// frontend/js/plotlyjs.js loads on first use) and Chromium's non-standard heap figures.
declare const Plotly: any;
interface Performance {
  readonly memory?: { usedJSHeapSize: number; totalJSHeapSize: number; jsHeapSizeLimit: number };
}

// What the page finds in the browser beyond the DOM library: Plotly (loaded by a classic script
// tag before the modules) and Chromium's non-standard heap figures.
declare const Plotly: any;
interface Performance {
  readonly memory?: { usedJSHeapSize: number; totalJSHeapSize: number; jsHeapSizeLimit: number };
}

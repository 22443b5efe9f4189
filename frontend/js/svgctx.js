// @ts-check
// A recording 2D context that writes SVG: the plot panels draw into it with the same code that draws
// them on their canvas, so a downloaded SVG is the panel as shown, in vector form. It implements the
// part of CanvasRenderingContext2D the panels use (paths of lines and rectangles, text, dashes, clip,
// save/restore, translate/rotate).

/** @param {string} s */
const esc = (s) => s.replace(/&/g, "&amp;").replace(/</g, "&lt;").replace(/>/g, "&gt;").replace(/"/g, "&quot;");
/** @param {number} v */
const n = (v) => String(Math.round(v * 100) / 100);

export class SvgContext {
  /** @param {number} width @param {number} height [CSS px] */
  constructor(width, height) {
    this.width = width;
    this.height = height;
    /** @type {string[]} */
    this.out = [];
    /** @type {string[]} */
    this.defs = [];
    this.clipN = 0;
    this.fillStyle = "#000";
    this.strokeStyle = "#000";
    this.lineWidth = 1;
    this.font = "11px sans-serif";
    this.textAlign = "start";
    this.textBaseline = "alphabetic";
    /** @type {number[]} */
    this.dash = [];
    this.m = [1, 0, 0, 1, 0, 0];
    /** @type {string | null} */
    this.clipId = null;
    /** @type {any[]} */
    this.stack = [];
    this.path = "";
    this.measure = document.createElement("canvas").getContext("2d");
  }

  /** @param {number} x @param {number} y */
  _p(x, y) {
    const [a, b, c, d, e, f] = this.m;
    return [a * x + c * y + e, b * x + d * y + f];
  }

  _clipAttr() {
    return this.clipId ? ` clip-path="url(#${this.clipId})"` : "";
  }

  setTransform() { this.m = [1, 0, 0, 1, 0, 0]; }
  save() {
    this.stack.push({ m: this.m.slice(), clipId: this.clipId, fillStyle: this.fillStyle, strokeStyle: this.strokeStyle,
      lineWidth: this.lineWidth, font: this.font, textAlign: this.textAlign, textBaseline: this.textBaseline, dash: this.dash.slice() });
  }
  restore() { Object.assign(this, this.stack.pop() || {}); }
  /** @param {number} x @param {number} y */
  translate(x, y) {
    const [a, b, c, d, e, f] = this.m;
    this.m = [a, b, c, d, a * x + c * y + e, b * x + d * y + f];
  }
  /** @param {number} r */
  rotate(r) {
    const [a, b, c, d, e, f] = this.m;
    const cs = Math.cos(r);
    const sn = Math.sin(r);
    this.m = [a * cs + c * sn, b * cs + d * sn, -a * sn + c * cs, -b * sn + d * cs, e, f];
  }
  /** @param {number[]} d */
  setLineDash(d) { this.dash = d.slice(); }
  clearRect() {}
  beginPath() { this.path = ""; }
  /** @param {number} x @param {number} y */
  moveTo(x, y) { const [px, py] = this._p(x, y); this.path += `M${n(px)} ${n(py)}`; }
  /** @param {number} x @param {number} y */
  lineTo(x, y) { const [px, py] = this._p(x, y); this.path += `L${n(px)} ${n(py)}`; }
  closePath() { this.path += "Z"; }
  /** @param {number} x @param {number} y @param {number} w @param {number} h */
  rect(x, y, w, h) {
    this.moveTo(x, y);
    this.lineTo(x + w, y);
    this.lineTo(x + w, y + h);
    this.lineTo(x, y + h);
    this.closePath();
  }
  _dashAttr() { return this.dash.length ? ` stroke-dasharray="${this.dash.join(" ")}"` : ""; }
  stroke() {
    if (!this.path) return;
    this.out.push(`<path d="${this.path}" fill="none" stroke="${esc(String(this.strokeStyle))}" stroke-width="${n(this.lineWidth)}"` +
      `${this._dashAttr()} stroke-linejoin="round"${this._clipAttr()}/>`);
  }
  fill() {
    if (!this.path) return;
    this.out.push(`<path d="${this.path}" fill="${esc(String(this.fillStyle))}"${this._clipAttr()}/>`);
  }
  clip() {
    const id = `clip${this.clipN++}`;
    this.defs.push(`<clipPath id="${id}"><path d="${this.path}"/></clipPath>`);
    this.clipId = id;
  }
  /** @param {number} x @param {number} y @param {number} w @param {number} h */
  fillRect(x, y, w, h) { this.beginPath(); this.rect(x, y, w, h); this.fill(); }
  /** @param {number} x @param {number} y @param {number} w @param {number} h */
  strokeRect(x, y, w, h) { this.beginPath(); this.rect(x, y, w, h); this.stroke(); }
  /** @param {string} text */
  measureText(text) {
    this.measure.font = this.font;
    return this.measure.measureText(text);
  }
  /** @param {string} text @param {number} x @param {number} y */
  fillText(text, x, y) {
    const anchor = { center: "middle", right: "end", end: "end" }[this.textAlign] || "start";
    const base = { middle: "central", top: "hanging", bottom: "text-after-edge" }[this.textBaseline] || "alphabetic";
    const size = /(\d+(?:\.\d+)?)px/.exec(this.font);
    this.out.push(`<text x="${n(x)}" y="${n(y)}" transform="matrix(${this.m.map(n).join(" ")})" text-anchor="${anchor}" ` +
      `dominant-baseline="${base}" font-family="system-ui, sans-serif" font-size="${size ? size[1] : 11}" ` +
      `fill="${esc(String(this.fillStyle))}"${this._clipAttr()}>${esc(String(text))}</text>`);
  }

  /** The SVG document; `bg` fills the page first. @param {string} [bg] @param {string} [title] */
  toString(bg = "#fff", title = "") {
    return `<svg xmlns="http://www.w3.org/2000/svg" width="${this.width}" height="${this.height}" viewBox="0 0 ${this.width} ${this.height}">` +
      `${title ? `<title>${esc(title)}</title>` : ""}<defs>${this.defs.join("")}</defs>` +
      `<rect width="100%" height="100%" fill="${esc(bg)}"/>${this.out.join("")}</svg>`;
  }
}

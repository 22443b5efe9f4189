// @ts-check
// The control-token view: the token box in the top bar, what the service said of the token, and the
// token passed in the page's address (#token=...).
import { ApiError, api, getToken, setToken } from "./api.js";
import { $, feedback } from "./dom.js";

/** "ok" (the service accepted it for control), "refused", "needed" (a control call without a token),
 * "notcontrol" (one of the service's tokens, but not the control token),
 * "saved" (kept from an earlier visit, checked by the next control call), "unchecked", "recheck", "checking", "none"
 * @typedef {"ok" | "refused" | "needed" | "notcontrol" | "saved" | "unchecked" | "recheck" | "checking" | "none"} TokenState */

/** @type {Record<TokenState, string>} */
const TEXT = {
  ok: "accepted by the service for control",
  refused: "refused by the service: this token is wrong (a new demo prints new tokens)",
  notcontrol: "a token of the service, but not the control token: control needs the control token",
  needed: "control needs a token: paste the control token that abhsmc demo / abhsmc serve printed",
  saved: "saved in this browser; the next control action checks it",
  unchecked: "saved in this browser; not checked yet (the service is not reachable)",
  recheck: "saved in this browser; the service reconnected, so the next control action checks it again",
  checking: "checking…",
  none: "not set: reading works, control needs the token",
};

export class TokenView {
  /** @param {import("./state.js").Store} store */
  constructor(store) {
    this.store = store;
    /** @type {TokenState} */
    this.state = "none";
    $("token-input").value = getToken();
    $("token-form").addEventListener("submit", (/** @type {Event} */ ev) => {
      ev.preventDefault();
      this.use($("token-input").value.trim(), "form");
    });
    // a token passed in the URL fragment (#token=...) is stored and removed from the address bar; also
    // when the link is pasted into a tab that is already open (hashchange)
    window.addEventListener("hashchange", () => this.fromHash());
    // a token kept from an earlier visit is not checked at every page load: the next control call checks it
    if (!this.fromHash()) this.set(getToken() ? "saved" : "none");
  }

  /**
   * @param {TokenState} state
   * @param {string} [note]
   */
  set(state, note = "") {
    this.state = state;
    const text = TEXT[state] || state;
    $("token-state").textContent = note ? `${text} ${note}` : text;
    $("token-state").dataset.state = state;
    const chip = $("token-chip");
    chip.textContent = state === "refused" ? "wrong" : state === "needed" ? "needed" : state === "ok" ? "ok" :
      state === "notcontrol" ? "not control" : state === "none" ? "not set" : "";
    const bad = state === "refused" || state === "needed" || state === "notcontrol";
    chip.className = `chip ${bad ? "error" : state === "ok" ? "ok" : ""}`;
  }

  /** A control call went through: the token is good. */
  accepted() {
    if (this.state !== "ok") this.set("ok");
  }

  /** The token was refused (401) somewhere: say so and open the token box (with no token entered: that
   *  one is needed, not that it is wrong). @param {string} [note] */
  refusedNow(note = "") {
    this.set(getToken() ? "refused" : "needed", note);
    $("token-box").open = true;
  }

  /**
   * A control call was refused with 401: say so where the user looked, and open the token box.
   * @param {string} label what was refused
   * @param {string} where id of the feedback element next to the control
   */
  refused(label, where) {
    const why = getToken() ? "the control token is wrong" : "a control token is needed";
    feedback(where, `${label}: refused, ${why}: enter it under "Control token"`, "error");
    this.refusedNow();
    $("token-input").focus({ preventScroll: true });
  }

  /** The websocket (re)opened: after the service came back (it may be a new one, with new tokens) a token
   *  that was accepted is no longer vouched for, and the next control call checks it (a reconnect for a
   *  new token does not count). */
  connectionOpened() {
    if (this.store.opened && !this.store.tokenReconnect && this.state === "ok") this.set("recheck");
    this.store.opened = true;
    this.store.tokenReconnect = false;
  }

  /**
   * Ask the service what the stored token is good for (GET /api/auth/token answers 200 whether it is
   * right or wrong, so checking it costs no refused request and no red line in the console).
   */
  async check() {
    if (!getToken()) {
      this.set("none");
      return;
    }
    this.set("checking");
    try {
      const info = await api.tokenInfo();
      if (info.scopes.includes("control")) this.set("ok");
      else if (info.valid) this.set("notcontrol", `(it is the ${info.roles.join(" and ")} token)`);
      else this.set("refused");
    } catch (err) {
      if (err instanceof ApiError && err.status === 429) this.set("unchecked", "(too many wrong tokens: wait a moment)");
      else this.set("unchecked");
    }
  }

  /**
   * Store a token, check it, and reconnect the websocket with it (its first message carries the token).
   * @param {string} token
   * @param {string} why "form" | "link"
   */
  use(token, why) {
    setToken(token);
    $("token-input").value = getToken();
    this.check().then(() => {
      if (why && (this.state === "refused" || this.state === "notcontrol")) $("token-box").open = true;
    });
    const conn = this.store.conn;
    if (conn && conn.ws) {
      this.store.tokenReconnect = true;
      conn.ws.close(4000, "token changed");
    }
  }

  /** @returns {boolean} whether the address carried a token */
  fromHash() {
    if (!location.hash.startsWith("#token=")) return false;
    const token = decodeURIComponent(location.hash.slice(7));
    window.history.replaceState(null, "", location.pathname + location.search);
    this.use(token, "link");
    return true;
  }
}

// @ts-check
// REST calls to the service. Every route the page uses is listed here, in one place.

const TOKEN_KEY = "abhsmc.controlToken";

export function getToken() {
  try {
    return localStorage.getItem(TOKEN_KEY) || "";
  } catch {
    return "";
  }
}

/** @param {string} token "" forgets it */
export function setToken(token) {
  try {
    if (token) localStorage.setItem(TOKEN_KEY, token);
    else localStorage.removeItem(TOKEN_KEY);
  } catch {
    /* private mode: keep it for this page only */
  }
}

const enc = encodeURIComponent;

// Reading is open unless the service sets ABHSMC_VIEWER_TOKEN; then it accepts the viewer token or the
// control token. The token entered on the page goes with every read too, never in a URL (the service
// refuses that, so tokens stay out of logs and history): as a Bearer header on fetches (the CSV export
// too, saved from a Blob) and as the first websocket message {"type": "auth", "token"}.

/** A query string's parameters. @typedef {Record<string, string>} Query */

export const routes = {
  robots: () => "/api/robots",
  // what the token sent is good for, answered 200 whether it is right or wrong (docs/service.md)
  token: () => "/api/auth/token",
  goal: (/** @type {string} */ id) => `/api/robots/${enc(id)}/goal`,
  gains: (/** @type {string} */ id) => `/api/robots/${enc(id)}/gains`,
  controller: (/** @type {string} */ id) => `/api/robots/${enc(id)}/controller`,
  cancel: (/** @type {string} */ id) => `/api/robots/${enc(id)}/cancel`,
  mission: (/** @type {string} */ id) => `/api/robots/${enc(id)}/mission`,
  obstacle: (/** @type {string} */ id) => `/api/robots/${enc(id)}/obstacles`,
  telemetry: (/** @type {string} */ id, /** @type {Query} */ q) => `/api/robots/${enc(id)}/telemetry?${new URLSearchParams(q)}`,
  events: (/** @type {string} */ id, /** @type {Query} */ q) => `/api/robots/${enc(id)}/events?${new URLSearchParams(q)}`,
  runs: (/** @type {string} */ id) => `/api/robots/${enc(id)}/runs`,
  // a map file attached to a robot that serves none (control token; docs/service.md)
  attachMap: (/** @type {string} */ id) => `/api/robots/${enc(id)}/map/attach`,
  // the node an ESP32 link writes its board's status to (Firebase-compatible tree, docs/esp32.md)
  firmware: (/** @type {string} */ id) => `/robots/${enc(id)}/firmware.json`,
  csv: (/** @type {string} */ id, /** @type {Query} */ q) => `/api/robots/${enc(id)}/telemetry.csv?${new URLSearchParams(q)}`,
  mcap: (/** @type {string} */ id, /** @type {Query} */ q) => `/api/robots/${enc(id)}/export.mcap?${new URLSearchParams(q)}`,
  replay: (/** @type {string} */ id, /** @type {Query} */ q) => `/api/robots/${enc(id)}/replay?${new URLSearchParams(q)}`,
  ws: () => `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`,
};

/**
 * The service's answer on a token: whether it is one of its tokens and what it may do ("read", "control",
 * "ingest": its own and those that need no token on this service).
 * @typedef {{presented: boolean, valid: boolean, roles: string[], scopes: string[], open: string[], robots: string}} TokenInfo
 */

/** Error carrying the HTTP status and the parsed body, so the page can point at the faulty field. */
export class ApiError extends Error {
  /**
   * @param {number} status
   * @param {any} body the reply, parsed if it was JSON
   * @param {string} message
   */
  constructor(status, body, message) {
    super(message);
    this.status = status;
    this.body = body;
  }
}

/** One error of a refused call: the field (a gain's name) it concerns, or null. @typedef {{field: string | null, message: string}} FieldError */

/**
 * Turn a FastAPI/pydantic error body into [{field, message}] (field may be null).
 * @param {any} body
 * @returns {FieldError[]}
 */
export function fieldErrors(body) {
  /** @type {FieldError[]} */
  const out = [];
  if (!body) return out;
  if (typeof body.reason === "string" && body.reason) return [{ field: null, message: body.reason }];
  const detail = body.detail !== undefined ? body.detail : body;
  if (Array.isArray(detail)) {
    for (const d of detail) {
      const loc = Array.isArray(d.loc) ? d.loc.filter((/** @type {unknown} */ p) => p !== "body") : [];
      out.push({ field: loc.length ? String(loc[loc.length - 1]) : null, message: d.msg || JSON.stringify(d) });
    }
  } else if (detail && typeof detail === "object") {
    const field = detail.field || detail.gain || null;
    const message = detail.reason || detail.message || detail.msg || JSON.stringify(detail);
    if (Array.isArray(detail.errors)) {
      for (const e of detail.errors) out.push({ field: e.field || e.gain || null, message: e.reason || e.message || e.msg });
    } else {
      out.push({ field, message });
    }
  } else if (typeof detail === "string") {
    out.push({ field: null, message: detail });
  } else if (body.error) {
    out.push({ field: null, message: String(body.error) });
  }
  return out;
}

/** @param {number} status @param {any} body */
function errorText(status, body) {
  const errs = fieldErrors(body);
  if (errs.length) return errs.map((e) => (e.field ? `${e.field}: ${e.message}` : e.message)).join("; ");
  return `HTTP ${status}`;
}

/**
 * One call to the service; the parsed JSON reply, or an ApiError.
 * @param {"GET" | "POST" | "PUT"} method
 * @param {string} url
 * @param {any} [body] sent as JSON
 * @param {{auth?: boolean}} [opts] `auth`: a control call (the token goes with it)
 * @returns {Promise<any>}
 */
async function request(method, url, body, { auth = false } = {}) {
  /** @type {Record<string, string>} */
  const headers = {};
  if (body !== undefined) headers["Content-Type"] = "application/json";
  const token = getToken();
  if ((auth || method === "GET") && token) headers.Authorization = `Bearer ${token}`;
  const resp = await fetch(url, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
  const text = await resp.text();
  let parsed = null;
  try {
    parsed = text ? JSON.parse(text) : null;
  } catch {
    parsed = text;
  }
  if (!resp.ok) throw new ApiError(resp.status, parsed, errorText(resp.status, parsed));
  return parsed;
}

/** The websocket's first message: the token the page holds (null if none). */
export function authMessage() {
  const token = getToken();
  return token ? { type: "auth", token } : null;
}

/** Download a CSV export with the token in the Authorization header, saved from a Blob. */
/**
 * @param {string} url
 * @param {string} filename
 * @returns {Promise<{rows: number, bytes: number}>}
 */
async function downloadCsv(url, filename) {
  /** @type {Record<string, string>} */
  const headers = {};
  const token = getToken();
  if (token) headers.Authorization = `Bearer ${token}`;
  const resp = await fetch(url, { headers });
  if (!resp.ok) {
    const text = await resp.text();
    let parsed = text;
    try {
      parsed = JSON.parse(text);
    } catch {
      /* not JSON */
    }
    throw new ApiError(resp.status, parsed, errorText(resp.status, parsed));
  }
  const blob = await resp.blob();
  const href = URL.createObjectURL(blob);
  const a = document.createElement("a");
  a.href = href;
  a.download = filename;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(href), 10_000);
  return { rows: Number(resp.headers.get("X-Rows") || 0), bytes: blob.size };
}

export const api = {
  robots: () => request("GET", routes.robots()),
  /** @param {string} id @param {number} x_m @param {number} y_m @param {number | null} theta_rad (null: any heading) */
  setGoal: (id, x_m, y_m, theta_rad) => request("POST", routes.goal(id), { x_m, y_m, theta_rad }, { auth: true }),
  /** the robot's gains with the specification it announced (`specs`: ranges, units; null if none) @param {string} id */
  gains: (id) => request("GET", routes.gains(id)),
  /** @param {string} id @param {{values: Record<string, any>, controller_id?: string}} gains */
  setGains: (id, gains) => request("POST", routes.gains(id), gains, { auth: true }),
  /** @param {string} id @param {string} controller_id */
  setController: (id, controller_id) => request("POST", routes.controller(id), { controller_id }, { auth: true }),
  /** several goals as one command @param {string} id @param {{waypoints: import("./mission.js").Waypoint[], loop: boolean}} mission */
  setMission: (id, mission) => request("POST", routes.mission(id), mission, { auth: true }),
  /** @param {string} id */
  cancel: (id) => request("POST", routes.cancel(id), {}, { auth: true }),
  /** @param {string} id @param {Record<string, any>} body an obstacle command (action add | move | remove) */
  obstacle: (id, body) => request("POST", routes.obstacle(id), body, { auth: true }),
  /** @param {string} id @param {Query} q */
  history: (id, q) => request("GET", routes.telemetry(id, q)),
  /** @param {string} id @param {Query} q */
  events: (id, q) => request("GET", routes.events(id, q)),
  /** @param {string} id */
  runs: (id) => request("GET", routes.runs(id)),
  /** @param {string} id */
  firmware: (id) => request("GET", routes.firmware(id)),
  /** @param {string} id @param {Query} q @param {string} filename */
  csv: (id, q, filename) => downloadCsv(routes.csv(id, q), filename),
  /** the recording as MCAP, saved from a Blob like the CSV @param {string} id @param {Query} q @param {string} filename */
  mcap: (id, q, filename) => downloadCsv(routes.mcap(id, q), filename),
  /** the stored plan changes and scans of a range or run, for the replay @param {string} id @param {Query} q */
  replay: (id, q) => request("GET", routes.replay(id, q)),
  /** attach a map (an OccupancyGrid, or {yaml, pgm_base64}) to a robot that serves none @param {string} id @param {Record<string, any>} body */
  attachMap: (id, body) => request("PUT", routes.attachMap(id), body, { auth: true }),
  /** what the page's token is good for (200, right or wrong; never a refused call) @returns {Promise<TokenInfo>} */
  tokenInfo: () => request("GET", routes.token(), undefined, { auth: true }),
};

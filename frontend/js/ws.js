// @ts-check
// WebSocket connection to the service with automatic reconnect (exponential backoff + jitter).

export class Connection {
  /**
   * @param {object} opts
   * @param {() => string} opts.url builds the ws URL (called on every (re)connect)
   * @param {(msg: object, receivedAt: number) => void} opts.onMessage one parsed JSON message
   * @param {(state: string, detail: string) => void} opts.onState "connecting"|"open"|"closed"
   * @param {() => void} [opts.onOpen] called after each successful (re)connect
   * @param {() => (object|null)} [opts.firstMessage] sent before anything else on each connect (the auth message)
   * @param {(ev: CloseEvent) => void} [opts.onClose] called when a connection closes (code and reason)
   */
  constructor({ url, onMessage, onState, onOpen, firstMessage, onClose }) {
    this.url = url;
    this.onMessage = onMessage;
    this.onState = onState;
    this.onOpen = onOpen || (() => {});
    this.firstMessage = firstMessage || (() => null);
    this.onClose = onClose || (() => {});
    this.ws = null;
    this.attempt = 0;
    this.timer = null;
    this.stopped = false;
    this.reconnects = 0;
    this.minDelayMs = 250;
    this.maxDelayMs = 8000;
  }

  start() {
    this.stopped = false;
    this._connect();
  }

  stop() {
    this.stopped = true;
    clearTimeout(this.timer);
    if (this.ws) this.ws.close();
  }

  /**
   * Send one message as JSON; false when the socket is not open (nothing is queued).
   * @param {object} obj
   */
  send(obj) {
    if (this.ws && this.ws.readyState === WebSocket.OPEN) {
      this.ws.send(JSON.stringify(obj));
      return true;
    }
    return false;
  }

  _connect() {
    clearTimeout(this.timer);
    this.onState("connecting", this.attempt ? `retry ${this.attempt}` : "");
    let ws;
    try {
      ws = new WebSocket(this.url());
    } catch (err) {
      this._schedule(String(err));
      return;
    }
    this.ws = ws;
    ws.onopen = () => {
      const first = this.firstMessage();
      if (first) ws.send(JSON.stringify(first));
      if (this.attempt > 0) this.reconnects += 1;
      this.attempt = 0;
      this.onState("open", "");
      this.onOpen();
    };
    ws.onmessage = (ev) => {
      const receivedAt = performance.now();
      let msg;
      try {
        msg = JSON.parse(ev.data);
      } catch {
        return; // not JSON: ignore (the service only sends JSON)
      }
      this.onMessage(msg, receivedAt);
    };
    ws.onclose = (ev) => {
      if (this.ws !== ws) return;
      this.ws = null;
      this.onClose(ev);
      if (this.stopped) {
        this.onState("closed", "stopped");
        return;
      }
      this._schedule(ev.reason || `code ${ev.code}`);
    };
    ws.onerror = () => {
      // onclose follows; nothing to do here (the browser already logs nothing for a refused ws)
    };
  }

  /** @param {string} reason why the socket closed (shown while waiting) */
  _schedule(reason) {
    this.attempt += 1;
    const base = Math.min(this.maxDelayMs, this.minDelayMs * 2 ** (this.attempt - 1));
    const delay = base / 2 + Math.random() * (base / 2);
    this.onState("closed", `${reason}; reconnecting in ${(delay / 1000).toFixed(1)} s`);
    this.timer = setTimeout(() => this._connect(), delay);
  }
}

// @ts-check
// The page's entry point: one store (state.js) fed by the websocket and by the service's robot list,
// and one view per panel listening to it. The measurements and the automated-check handle
// (hooks.js) are loaded only when the address asks for them: `/?hooks`.
import { api, authMessage, routes } from "./api.js";
import { Commands } from "./commands.js";
import { EventsView } from "./events.js";
import { FirmwareView } from "./firmware.js";
import { GainsView } from "./gainsview.js";
import { HistoryView } from "./history.js";
import { MapPanel } from "./mappanel.js";
import { MissionPanel } from "./mission.js";
import { NoticesView } from "./notices.js";
import { PlotsView } from "./plotsview.js";
import { Store } from "./state.js";
import { TokenView } from "./tokens.js";
import { TopBar } from "./topbar.js";
import { Connection } from "./ws.js";

// on (re)connect: everything, with snapshots of the robots known to the service; a robot that
// appears later is subscribed by id, which brings its snapshot (map, plans, gains, recent telemetry)
/** @param {string} id */
function subscribeNew(id) {
  if (store.conn) store.conn.send({ type: "subscribe", robots: [id], map_encoding: "zlib_b64" });
}

const store = new Store({ onNewRobot: subscribeNew });
const topBar = new TopBar(store);
const plots = new PlotsView(store);
const tokens = new TokenView(store);
const commands = new Commands(store, tokens);
const mapPanel = new MapPanel(store, commands);
new MissionPanel(store, commands, mapPanel.view);
const gains = new GainsView(store, commands, tokens);
new HistoryView(store, plots, tokens, mapPanel.view);
new EventsView(store);
new FirmwareView(store);
const notices = new NoticesView(store);

/** @param {Record<string, any>} msg @param {number} receivedAt */
const receive = (msg, receivedAt) => store.apply(msg, receivedAt);

if (new URLSearchParams(location.search).has("hooks")) {
  const { installHooks } = await import("./hooks.js");
  installHooks({ store, charts: plots.charts, map: mapPanel.view, history: plots.history, gains: gains.editor, notices,
    receive: (msg) => receive(msg, performance.now()) });
}

/** Robots the service lists that the page has not heard of yet (polled: robots that appear later). */
async function discoverRobots() {
  try {
    const list = await api.robots();
    const items = Array.isArray(list) ? list : list.robots || [];
    for (const info of items) {
      const id = typeof info === "string" ? info : info.robot_id;
      if (id && !store.robots.has(id)) {
        store.robot(id);
        subscribeNew(id);
      }
    }
  } catch {
    /* the service may be restarting: the websocket reconnect retries */
  }
}

store.conn = new Connection({
  url: routes.ws,
  firstMessage: authMessage, // the token goes in the first message, never in the URL
  onClose: (ev) => {
    // reading needs a token and this one is missing or wrong
    if (ev.code === 4401) tokens.refusedNow(ev.reason ? `(${ev.reason})` : "");
  },
  onMessage: receive,
  onState: (state, detail) => topBar.showConnection(state, detail),
  onOpen: () => {
    store.conn.send({ type: "subscribe", robots: ["*"], map_encoding: "zlib_b64" });
    tokens.connectionOpened();
  },
});
store.conn.start();
setInterval(discoverRobots, 5000);

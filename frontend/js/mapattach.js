// @ts-check
// "Attach map": a map file for a robot that serves none (an ESP32 posting over HTTP), read in the page and
// sent to PUT /api/robots/{id}/map/attach with the control token: a ROS map (its .yaml and .pgm) or one
// OccupancyGrid .json (docs/dashboard.md).
import { api } from "./api.js";
import { $, feedback } from "./dom.js";

/**
 * The bytes of a file as base64 (in chunks: a spread of a whole image would overflow the call stack).
 * @param {ArrayBuffer} buf
 */
export function base64Of(buf) {
  const bytes = new Uint8Array(buf);
  let text = "";
  for (let i = 0; i < bytes.length; i += 0x8000) text += String.fromCharCode(...bytes.subarray(i, i + 0x8000));
  return btoa(text);
}

/** @param {File} f */
const ext = (f) => (f.name.toLowerCase().match(/\.([a-z0-9]+)$/) || ["", ""])[1];

/**
 * The request body for the chosen files: one .json (an OccupancyGrid), or a .yaml/.yml with a .pgm.
 * @param {File[]} files
 * @returns {Promise<Record<string, any>>}
 * @throws {Error} saying which files are wanted
 */
export async function mapBodyFromFiles(files) {
  const json = files.filter((f) => ext(f) === "json");
  const yaml = files.filter((f) => ext(f) === "yaml" || ext(f) === "yml");
  const pgm = files.filter((f) => ext(f) === "pgm" || ext(f) === "pnm");
  if (json.length === 1 && files.length === 1) {
    try {
      return JSON.parse(await json[0].text());
    } catch (err) {
      throw new Error(`${json[0].name} is not JSON: ${err instanceof Error ? err.message : err}`);
    }
  }
  if (yaml.length === 1 && pgm.length === 1 && files.length === 2) {
    return { yaml: await yaml[0].text(), pgm_base64: base64Of(await pgm[0].arrayBuffer()) };
  }
  throw new Error("choose a map's .yaml and its .pgm together, or one OccupancyGrid .json");
}

/** The map panel's "attach map" control. */
export class MapAttach {
  /** @param {import("./state.js").Store} store */
  constructor(store) {
    this.store = store;
    const input = /** @type {HTMLInputElement} */ ($("map-attach-files"));
    $("map-attach-form").addEventListener("submit", async (/** @type {Event} */ ev) => {
      ev.preventDefault();
      const id = store.selected;
      if (!id) return;
      try {
        const body = await mapBodyFromFiles([...(input.files || [])]);
        feedback("map-attach-feedback", "sending the map…", "info");
        const got = await api.attachMap(id, body);
        feedback("map-attach-feedback", `map attached: ${got.width}×${got.height} cells of ${got.resolution} m`, "ok");
        input.value = "";
      } catch (err) {
        feedback("map-attach-feedback", err instanceof Error ? err.message : String(err), "error");
      }
    });
  }

  /**
   * Shown for robots commanded through a mailbox (they post over HTTP or Firebase): their map comes from
   * them or from here.
   * @param {import("./state.js").RobotState | null} r
   */
  show(r) {
    const caps = r && r.info && r.info.capabilities;
    $("map-attach").hidden = !(caps && caps.commands_via === "mailbox");
  }
}

// @ts-check
// The map's occupancy grid, apart from its drawing: reading a map message, its frame, the known part,
// and the grid image with its inflation shading (rendered once per map; mapview.js blits it).

/**
 * An occupancy grid, normalised: cells row 0 = lowest y; values -1 unknown, 0..100 occupancy.
 * @typedef {{resolution: number, width: number, height: number, x0: number, y0: number,
 *   data: ArrayLike<number>, inflationRadius: number, robotRadius: number}} Grid
 */
/** World bounds [m]. @typedef {{x0: number, y0: number, x1: number, y1: number}} Bounds */

/**
 * Accept a ROS-like OccupancyGrid ({info:{resolution,width,height,origin}, data}) or a flat variant.
 * @param {Record<string, any> | null} m
 * @returns {Grid | null}
 */
export function normaliseGrid(m) {
  if (!m) return null;
  const info = m.info || m;
  const origin = info.origin || {};
  const pos = origin.position || origin;
  const grid = {
    resolution: Number(info.resolution ?? info.resolution_m),
    width: Number(info.width ?? info.width_cells),
    height: Number(info.height ?? info.height_cells),
    x0: Number(pos.x ?? pos.x_m ?? info.origin_x_m ?? 0),
    y0: Number(pos.y ?? pos.y_m ?? info.origin_y_m ?? 0),
    data: m.data,
    inflationRadius: Number(m.inflation_radius_m ?? info.inflation_radius_m ?? NaN),
    robotRadius: Number(m.robot_radius_m ?? info.robot_radius_m ?? NaN),
  };
  if (!(grid.resolution > 0 && grid.width > 0 && grid.height > 0) || !grid.data) return null;
  if (grid.data.length !== grid.width * grid.height) return null;
  return grid;
}

/** A key naming a map's frame (size in cells, resolution, origin): two maps with the same key place a
 * coordinate at the same cell. null for no map or one that does not normalise.
 * @param {Record<string, any> | null} m
 * @returns {string | null} */
export function mapFrame(m) {
  const g = normaliseGrid(m);
  return g ? `${g.width}x${g.height}@${g.resolution}:${g.x0},${g.y0}` : null;
}

/**
 * Chamfer (3-4) distance transform from occupied cells, in metres; capped at capM.
 * @param {Grid} grid
 * @param {number} capM [m]
 */
function distanceToObstacles(grid, capM) {
  const { width: w, height: h, data, resolution: r } = grid;
  const INF = 1e9;
  const d = new Float32Array(w * h);
  for (let i = 0; i < w * h; i++) d[i] = data[i] >= 65 ? 0 : INF;
  const a = 3;
  const b = 4;
  for (let y = 0; y < h; y++) {
    for (let x = 0; x < w; x++) {
      const i = y * w + x;
      let v = d[i];
      if (v === 0) continue;
      if (x > 0) v = Math.min(v, d[i - 1] + a);
      if (y > 0) {
        v = Math.min(v, d[i - w] + a);
        if (x > 0) v = Math.min(v, d[i - w - 1] + b);
        if (x < w - 1) v = Math.min(v, d[i - w + 1] + b);
      }
      d[i] = v;
    }
  }
  for (let y = h - 1; y >= 0; y--) {
    for (let x = w - 1; x >= 0; x--) {
      const i = y * w + x;
      let v = d[i];
      if (v === 0) continue;
      if (x < w - 1) v = Math.min(v, d[i + 1] + a);
      if (y < h - 1) {
        v = Math.min(v, d[i + w] + a);
        if (x < w - 1) v = Math.min(v, d[i + w + 1] + b);
        if (x > 0) v = Math.min(v, d[i + w - 1] + b);
      }
      d[i] = v;
    }
  }
  for (let i = 0; i < w * h; i++) d[i] = Math.min(capM, (d[i] / a) * r);
  return d;
}

/**
 * World bounds of the cells that are not unknown, padded by 0.5 m and kept inside the map.
 * @param {Grid} g
 * @returns {Bounds}
 */
export function knownBounds(g) {
  let c0 = g.width;
  let c1 = -1;
  let r0 = g.height;
  let r1 = -1;
  for (let r = 0; r < g.height; r++) {
    const base = r * g.width;
    for (let c = 0; c < g.width; c++) {
      if (g.data[base + c] >= 0) {
        if (c < c0) c0 = c;
        if (c > c1) c1 = c;
        if (r < r0) r0 = r;
        if (r > r1) r1 = r;
      }
    }
  }
  const res = g.resolution;
  const full = { x0: g.x0, y0: g.y0, x1: g.x0 + g.width * res, y1: g.y0 + g.height * res };
  if (c1 < 0) return full;
  const pad = 0.5;
  return {
    x0: Math.max(full.x0, g.x0 + c0 * res - pad),
    y0: Math.max(full.y0, g.y0 + r0 * res - pad),
    x1: Math.min(full.x1, g.x0 + (c1 + 1) * res + pad),
    y1: Math.min(full.y1, g.y0 + (r1 + 1) * res + pad),
  };
}

/**
 * The grid as an image, one pixel per cell (image row 0 = the top of the map): unknown bluish grey,
 * occupied black, the robot's radius around an obstacle dark grey, the inflation shaded lighter with
 * the distance, free white.
 * @param {Grid} g
 * @param {number} robotRadius [m]
 * @param {number} inflationRadius [m]
 * @returns {HTMLCanvasElement}
 */
export function gridImage(g, robotRadius, inflationRadius) {
const dist = distanceToObstacles(g, inflationRadius + 1);
  const img = new ImageData(g.width, g.height);
  const px = img.data;
  for (let row = 0; row < g.height; row++) {
    for (let col = 0; col < g.width; col++) {
      const i = row * g.width + col; // row 0 = lowest y (ROS)
      const o = ((g.height - 1 - row) * g.width + col) * 4; // image row 0 = top
      const occ = g.data[i];
      let c;
      if (occ < 0) c = [205, 205, 215];
      else if (occ >= 65) c = [20, 20, 20];
      else {
        const dm = dist[i];
        if (dm <= robotRadius) c = [120, 120, 120];
        else if (dm <= inflationRadius) {
          const k = (dm - robotRadius) / Math.max(1e-6, inflationRadius - robotRadius);
          const gray = Math.round(165 + 80 * k);
          c = [gray, gray, gray];
        } else c = [255, 255, 255];
      }
      px[o] = c[0];
      px[o + 1] = c[1];
      px[o + 2] = c[2];
      px[o + 3] = 255;
    }
  }
  const off = document.createElement("canvas");
  off.width = g.width;
  off.height = g.height;
  off.getContext("2d").putImageData(img, 0, 0);
  return off;
}

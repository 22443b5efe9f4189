// @ts-check
// Okabe-Ito colour-blind-safe palette. The paper's semantics are kept (actual = red,
// desired/reference = green, global path = blue) with CB-safe shades, and every pair that
// must be told apart also differs in line style or marker.
export const OI = {
  black: "#000000",
  orange: "#E69F00",
  sky: "#56B4E9",
  green: "#009E73",
  yellow: "#F0E442",
  blue: "#0072B2",
  vermillion: "#D55E00",
  purple: "#CC79A7",
};

export const STYLE = {
  actual: { color: OI.vermillion, dash: "solid", width: 2 },
  reference: { color: OI.green, dash: "dash", width: 2 },
  globalPath: { color: OI.blue, dash: "solid", width: 2.5 },
  localPlan: { color: OI.orange, dash: "dashdot", width: 2.5 },
  // lidar hits apart from the trail (actual, vermillion): sky-blue dots
  lidar: { color: OI.sky },
  goal: { color: OI.purple },
  robot: { color: OI.black, fill: "rgba(240, 228, 66, 0.85)" },
  // a simulated robot's true pose beside its estimate: hollow, dashed, in another hue
  truth: { color: OI.blue, dash: "dot", width: 2 },
  obstacle: { color: OI.black, fill: "rgba(204, 121, 167, 0.55)" },
};

/** colours of the robots that are not selected (the selected one keeps the paper's red/green) */
export const ROBOT_COLOURS = [OI.blue, OI.purple, OI.green, OI.orange, OI.sky, OI.black];

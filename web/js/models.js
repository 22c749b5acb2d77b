/* What the dashboard knows of the models and costs: coordinate names, which cost fits which model,
 * the default endpoints of a model. */

export const COORDS = {
  planar2: ["θ₁ (shoulder)", "θ₂ (elbow)"],
  arm4: ["θ", "η", "ζ", "φ"],
  path: ["φ"],
};
export const COST_MODELS = {
  msd: ["planar2", "arm4", "path"],
  mctc: ["planar2"],
  geodesic: ["planar2", "arm4"],
  path_jerk: ["path"],
};
export const MODEL_DEFAULTS = {
  planar2: { cost: "msd", boundary: "discrete",
    start: "0, 0.5235987755982988", end: "2.0943951023931953, 1.0471975511965976" },
  arm4: { cost: "geodesic", boundary: "discrete",
    start: "1.5707963267948966, -0.7853981633974483, 0.7853981633974483, 0.2617993877991494",
    end: "1.0471975511965976, -0.2617993877991494, 0.39269908169872414, 0.7853981633974483" },
  path: { cost: "path_jerk", boundary: "rhythmic", start: "0", end: "6.283185307179586" },
};

export function coordNames(model, n) {
  const names = COORDS[model] || [];
  return Array.from({ length: n }, (_, i) => names[i] || `q${i + 1}`);
}

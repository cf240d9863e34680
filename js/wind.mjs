// CPU wind of a vegbake tree: a line-by-line port of the numpy oracle (the length-preserving
// bend and leaf rotations of docs/wind.md)
// (vegbake/wind/animate.py, docs/wind.md), in float64.  Used by the Node round-trip test of
// the glTF-Transform extension and as a reference for engines that want wind on the CPU
// (collision proxies, baking).  No dependencies.

const X = [1, 0, 0];
const Y = [0, 1, 0];

const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];

/** Rotate v by the unit quaternion q = [x, y, z, w]. */
export function quatRotate(q, v) {
  const qv = [q[0], q[1], q[2]];
  const t = cross(qv, v).map((x) => 2 * x);
  const c = cross(qv, t);
  return [v[0] + q[3] * t[0] + c[0], v[1] + q[3] * t[1] + c[1], v[2] + q[3] * t[2] + c[2]];
}

const sinc = (x) => (Math.abs(x) < 1e-4 ? 1 - (x * x) / 6 : Math.sin(x) / x);

/** How far v moves when rotated about omega / |omega| by |omega| radians (0 at omega = 0). */
export function rotateDelta(v, omega) {
  const th = Math.hypot(omega[0], omega[1], omega[2]);
  const a = sinc(th), h = sinc(0.5 * th), b = 0.5 * h * h;
  const c1 = cross(omega, v), c2 = cross(omega, c1);
  return [a * c1[0] + b * c2[0], a * c1[1] + b * c2[1], a * c1[2] + b * c2[2]];
}

/** The turn, then the flutter: the change of v under both rotations. */
function leafDelta(v, turn, flutter) {
  const d1 = rotateDelta(v, turn);
  const d2 = rotateDelta([v[0] + d1[0], v[1] + d1[1], v[2] + d1[2]], flutter);
  return [d1[0] + d2[0], d1[1] + d2[1], d1[2] + d2[2]];
}

const FACT = [1, 1, 2, 6, 24, 120, 720, 5040, 40320, 362880, 3628800, 39916800];
const BEND_LIMIT = Math.PI / 2;

/** G(u) - 1 = i u sum_{n>=1} (i u)^(n-1) / (n! (m n + 1)) as [real, imaginary] (docs/wind.md). */
export function bendSeries(u, m) {
  let hx = 1 / (FACT[11] * (11 * m + 1)), hy = 0;
  for (let n = 10; n >= 1; n--) {
    const c = 1 / (FACT[n] * (m * n + 1));
    const nx = c - hy * u;
    hy = hx * u;
    hx = nx;
  }
  return [-u * hy, u * hx];
}

/** Time wrapped to [0, period) (docs/wind.md, "Time that runs for hours"). */
export const wrapTime = (t, period) => ((t % period) + period) % period;

const fract = (x) => x - Math.floor(x);

/** The noise clocks at time t: per level, flutter, gust (docs/wind.md; doubles). */
export function clocks(params, t) {
  const tw = wrapTime(t, params.period ?? 3600);
  return {
    level: params.speed.map((f) => fract(tw * f)),
    flutter: fract(tw * params.flutterSpeed),
    gust: fract((tw * params.gustSpeed) / params.gustScale),
  };
}

const mod = (i, s) => ((i % s) + s) % s;

/**
 * Manual bilinear, wrapping noise lookup (row from v, column from u).
 * @param {{values: ArrayLike<number>, size: number, stride: number}} noise  decoded values in
 *   [-1, 1], row-major S x S texels of `stride` channels
 */
export function sampleNoise(noise, u, v) {
  const s = noise.size, st = noise.stride, a = noise.values;
  const x = u * s - 0.5, y = v * s - 0.5;
  const x0 = Math.floor(x), y0 = Math.floor(y);
  const fx = x - x0, fy = y - y0;
  const i0 = mod(x0, s), j0 = mod(y0, s), i1 = (i0 + 1) % s, j1 = (j0 + 1) % s;
  const out = [0, 0, 0];
  for (let c = 0; c < 3; c++) {
    const top = a[(j0 * s + i0) * st + c] * (1 - fx) + a[(j0 * s + i1) * st + c] * fx;
    const bot = a[(j1 * s + i0) * st + c] * (1 - fx) + a[(j1 * s + i1) * st + c] * fx;
    out[c] = top * (1 - fy) + bot * fy;
  }
  return out;
}

/** Wind parameters from the VEGBAKE_wind `parameters` object (absolute units). */
export function windParams(p) {
  const w = p.windDirection;
  const n = Math.hypot(w[0], w[1], w[2]) || 1;
  return { ...p, wind: [w[0] / n, w[1] / n, w[2] / n] };
}

/**
 * Branch bend D of one vertex (docs/wind.md, "Branch bend", "Curved branches").
 * @param {number[]} weights  4 weights
 * @param {number[]} rows     4 rows, < 0 (or >= 65535) for none
 * @param {ArrayLike<number>} table  the branch table, 16 floats per row
 * @param {number[][]|null} curve  [X, Y, Z]: the _VEGBAKE_WIND_CURVE_X/Y/Z values (4 each,
 *   component k = level k's curve offset); null for straight branches
 */
export function branchDisplacement(weights, rows, table, noise, params, t, levels = 4, curve = null) {
  const d = [0, 0, 0];
  const W = params.wind;
  const clock = clocks(params, t).level;
  const L = params.levelLength;
  for (let k = 0; k < Math.min(levels, 4); k++) {
    const r = Math.round(rows[k]);
    if (!(r >= 0) || r >= 65535) continue;
    const o = r * 16;
    const p = [table[o], table[o + 1], table[o + 2], table[o + 3]];
    const m = Math.hypot(p[0], p[1], p[2], p[3]);
    const q = p.map((x) => x / Math.max(m, 1e-30));
    const phase = m - 1;
    const right = quatRotate(q, X), up = quatRotate(q, Y);
    const axis = cross(right, up);
    const nz = sampleNoise(noise, clock[k] + phase, phase + 0.25 * k);
    const a = nz[0] + params.push * dot(right, W);
    const b = nz[1] + params.push * dot(up, W);
    const f = params.amplitude[k] * params.strength;
    const sway = [0, 1, 2].map((c) => f * (a * right[c] + b * up[c]));
    const mag = Math.hypot(sway[0], sway[1], sway[2]);
    const bend = params.bend[k];
    const len = Math.max(L[k], 1e-9);
    const beta = BEND_LIMIT * Math.tanh((bend * mag) / len / BEND_LIMIT);
    const w = weights[k];
    const u = w > 0 ? beta * Math.pow(w, bend - 1) : 0;
    const [gx, gy] = bendSeries(u, bend - 1);
    const s = w * len;
    const toward = sway.map((x) => x / Math.max(mag, 1e-30));
    for (let c = 0; c < 3; c++) d[c] += s * (gx * axis[c] + gy * toward[c]);
    if (curve) {
      const n = cross(axis, toward);
      const dc = rotateDelta([curve[0][k], curve[1][k], curve[2][k]], n.map((x) => u * x));
      for (let c = 0; c < 3; c++) d[c] += dc[c];
    }
  }
  return d;
}

/** Animated bark position. */
export function animateBark(position, weights, rows, table, noise, params, t, levels = 4, curve = null) {
  const d = branchDisplacement(weights, rows, table, noise, params, t, levels, curve);
  return [position[0] + d[0], position[1] + d[1], position[2] + d[2]];
}

/** Animated leaf position and normal (rotations about the petiole); pivot = [x, y, z, phase]. */
export function animateLeaf(position, normal, weights, rows, pivot, table, noise, params, t, levels = 4,
                            curve = null) {
  const d = branchDisplacement(weights, rows, table, noise, params, t, levels, curve);
  const w = params.wind;
  const c = clocks(params, t);
  const p0 = [pivot[0], pivot[1], pivot[2]];
  const phi = pivot[3];
  let axis = cross(Y, w);
  const an = Math.hypot(...axis);
  const ts = params.leafTurn * params.strength;
  const turn = axis.map((x) => (x / an) * ts);
  const side = cross(w, Y);
  const gs = params.gustScale;
  const g = sampleNoise(noise, dot(p0, w) / gs - c.gust, dot(p0, side) / gs);
  const h = sampleNoise(noise, c.flutter + phi, phi + 0.5);
  const e = [0, 1, 2].map((c) => params.gust * g[c] + params.flutter * h[c]);
  const flutter = [0, 1, 2].map((c) => params.strength * (e[0] * w[c] + e[1] * Y[c] + e[2] * side[c]));
  const rel = [position[0] - p0[0], position[1] - p0[1], position[2] - p0[2]];
  const dp = leafDelta(rel, turn, flutter);
  const dn = leafDelta(normal, turn, flutter);
  return {
    position: [0, 1, 2].map((c) => position[c] + d[c] + dp[c]),
    normal: [0, 1, 2].map((c) => normal[c] + dn[c]),
  };
}

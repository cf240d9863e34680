// CPU wind of a vegbake tree: a line-by-line port of the numpy oracle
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

function rodrigues(v, axis, theta) {
  const c = Math.cos(theta), s = Math.sin(theta);
  const ax = cross(axis, v);
  const d = dot(v, axis) * (1 - c);
  return [v[0] * c + ax[0] * s + axis[0] * d, v[1] * c + ax[1] * s + axis[1] * d,
    v[2] * c + ax[2] * s + axis[2] * d];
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
 * Branch sway D of one vertex (docs/wind.md, "Branch sway").
 * @param {number[]} weights  4 weights
 * @param {number[]} rows     4 rows, < 0 (or >= 65535) for none
 * @param {ArrayLike<number>} table  the branch table, 16 floats per row
 */
export function branchDisplacement(weights, rows, table, noise, params, t, levels = 4) {
  const d = [0, 0, 0];
  const W = params.wind;
  for (let k = 0; k < Math.min(levels, 4); k++) {
    const r = Math.round(rows[k]);
    if (!(r >= 0) || r >= 65535) continue;
    const o = r * 16;
    const p = [table[o], table[o + 1], table[o + 2], table[o + 3]];
    const m = Math.hypot(p[0], p[1], p[2], p[3]);
    const q = p.map((x) => x / m);
    const phase = m - 1;
    const right = quatRotate(q, X), up = quatRotate(q, Y);
    const nz = sampleNoise(noise, t * params.speed[k] + phase, phase + 0.25 * k);
    const f = params.amplitude[k] * params.strength * Math.pow(weights[k], params.bend[k]);
    const a = nz[0] + params.push * dot(right, W);
    const b = nz[1] + params.push * dot(up, W);
    for (let c = 0; c < 3; c++) d[c] += f * (a * right[c] + b * up[c]);
  }
  return d;
}

/** Animated bark position. */
export function animateBark(position, weights, rows, table, noise, params, t, levels = 4) {
  const d = branchDisplacement(weights, rows, table, noise, params, t, levels);
  return [position[0] + d[0], position[1] + d[1], position[2] + d[2]];
}

/** Animated leaf position and normal; pivot = [x, y, z, phase]. */
export function animateLeaf(position, normal, weights, rows, pivot, table, noise, params, t, levels = 4) {
  const d = branchDisplacement(weights, rows, table, noise, params, t, levels);
  const w = params.wind;
  const p0 = [pivot[0], pivot[1], pivot[2]];
  const phi = pivot[3];
  const rel = [position[0] - p0[0], position[1] - p0[1], position[2] - p0[2]];
  let axis = cross(Y, w);
  const an = Math.hypot(...axis);
  axis = axis.map((x) => x / an);
  const theta = params.leafTurn * params.strength;
  const relT = rodrigues(rel, axis, theta);
  const nT = rodrigues(normal, axis, theta);
  const gs = params.gustScale;
  const g = sampleNoise(noise, (p0[0] - w[0] * params.gustSpeed * t) / gs, (p0[2] - w[2] * params.gustSpeed * t) / gs);
  const h = sampleNoise(noise, t * params.flutterSpeed + phi, phi + 0.5);
  const e = [0, 1, 2].map((c) => params.gust * g[c] + params.flutter * h[c]);
  const side = cross(w, Y);
  const mag = params.strength * Math.hypot(rel[0], rel[1], rel[2]);
  const out = [0, 0, 0];
  for (let c = 0; c < 3; c++) {
    out[c] = p0[c] + relT[c] + mag * (e[0] * w[c] + e[1] * Y[c] + e[2] * side[c]) + d[c];
  }
  return { position: out, normal: nT };
}

// Node round-trip test of the glTF-Transform extension module.
//
//   node js/gltf-transform/test/roundtrip.mjs TREE.glb ORACLE.json OUTDIR [command ...]
//
// ORACLE.json (written by tests/test_gltf_transform.py from vegbake's numpy oracle,
// vegbake/wind/animate.py, on TREE.glb as vegbake wrote it):
//   {height, times: [t...], bark|leaves: {rest: [x,y,z,...], rows: [...], anim: [[x,y,z,...] per t]}}
// For every command (default: copy prune dedup weld quantize meshopt optimize) this runs the
// real gltf-transform CLI with js/gltf-transform/gltf-transform.config.mjs, re-reads the result
// with the extension registered, animates every vertex of the transformed file with ITS OWN
// data (decoded attributes, branch table, noise, parameters, windSpace, node matrix) through
// js/wind.mjs, matches each vertex to the original (same rows, nearest rest position) and
// prints one JSON report on stdout: per command the max |wind - oracle| / height per primitive
// and what was kept. Exit code 1 when any check fails.

import { execFileSync } from 'node:child_process';
import { existsSync, readFileSync, statSync } from 'node:fs';
import { dirname, join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';
import { NodeIO } from '@gltf-transform/core';
import { ALL_EXTENSIONS } from '@gltf-transform/extensions';
import { MeshoptDecoder } from 'meshoptimizer';
import { VEGBAKE_EXTENSIONS } from '../vegbake.mjs';
import { animateBark, animateLeaf, windParams } from '../../wind.mjs';

const HERE = dirname(fileURLToPath(import.meta.url));
const ROOT = resolve(HERE, '../../..');
const CONFIG = join(ROOT, 'js/gltf-transform/gltf-transform.config.mjs');
const CLI = join(ROOT, 'node_modules/@gltf-transform/cli/bin/cli.js');
const TOLERANCE = 1e-4; // of the tree height

const [tree, oraclePath, outDir, ...cmds] = process.argv.slice(2);
const commands = cmds.length ? cmds : ['copy', 'prune', 'dedup', 'weld', 'quantize', 'meshopt', 'optimize'];
const EXTRA = {};
const oracle = JSON.parse(readFileSync(oraclePath, 'utf8'));

await MeshoptDecoder.ready;
const io = new NodeIO().registerExtensions([...ALL_EXTENSIONS, ...VEGBAKE_EXTENSIONS])
  .registerDependencies({ 'meshopt.decoder': MeshoptDecoder });

const applyM = (m, p) => [0, 1, 2].map((r) => m[r] * p[0] + m[r + 4] * p[1] + m[r + 8] * p[2] + m[r + 12]);
const applyDir = (m, p) => [0, 1, 2].map((r) => m[r] * p[0] + m[r + 4] * p[1] + m[r + 8] * p[2]);

/** Original vertices bucketed by their rows and a coarse grid cell of the rest position. */
function indexOriginal(prim, cell) {
  const map = new Map();
  const n = prim.rest.length / 3;
  for (let i = 0; i < n; i++) {
    const key = prim.rows.slice(i * 4, i * 4 + 4).join(',');
    const c = [0, 1, 2].map((k) => Math.floor(prim.rest[i * 3 + k] / cell));
    const k2 = `${key}|${c.join(',')}`;
    if (!map.has(k2)) map.set(k2, []);
    map.get(k2).push(i);
  }
  return map;
}

function nearest(prim, map, cell, rows, p) {
  const key = rows.join(',');
  const c = p.map((x) => Math.floor(x / cell));
  let best = -1, bd = Infinity;
  for (let dx = -1; dx <= 1; dx++) for (let dy = -1; dy <= 1; dy++) for (let dz = -1; dz <= 1; dz++) {
    const list = map.get(`${key}|${c[0] + dx},${c[1] + dy},${c[2] + dz}`);
    if (!list) continue;
    for (const i of list) {
      const d = Math.hypot(prim.rest[i * 3] - p[0], prim.rest[i * 3 + 1] - p[1], prim.rest[i * 3 + 2] - p[2]);
      if (d < bd) { bd = d; best = i; }
    }
  }
  return [best, bd];
}

function check(file) {
  return io.read(file).then((doc) => {
    const root = doc.getRoot();
    const wind = root.getExtension('VEGBAKE_wind');
    const report = { bytes: statSync(file).size, windExtension: !!wind, errors: {}, failures: [] };
    if (!wind) { report.failures.push('VEGBAKE_wind dropped'); return report; }
    const def = wind.getDef();
    const table = wind.getAccessor('branchTable')?.getArray();
    const noiseAcc = wind.getAccessor('noiseTexture/values');
    report.branchTexture = !!wind.getTexture('branchTexture');
    report.noiseTexture = !!wind.getTexture('noiseTexture');
    const leafMats = root.listMaterials().filter((m) => m.getExtension('VEGBAKE_leaf'));
    report.leafExtension = leafMats.length;
    report.leafTextures = leafMats.length ? leafMats[0].getExtension('VEGBAKE_leaf').listRefMapKeys('textures').length : 0;
    report.windSpace = def.windSpace || null;
    if (!table || !noiseAcc) { report.failures.push('branch table or noise accessor dropped'); return report; }
    if (!report.branchTexture || !report.noiseTexture) report.failures.push('wind textures dropped');
    if (report.leafExtension !== 1 || report.leafTextures < 5) report.failures.push('VEGBAKE_leaf or its textures dropped');
    const size = def.noiseTexture.size;
    const noise = { values: noiseAcc.getArray(), size, stride: 4 };
    const params = windParams(def.parameters);
    const S = def.windSpace || [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1];
    const h = oracle.height;
    const cell = 0.01 * h;
    for (const node of root.listNodes()) {
      const mesh = node.getMesh();
      if (!mesh) continue;
      const M = node.getWorldMatrix();
      for (const prim of mesh.listPrimitives()) {
        const leaves = !!prim.getAttribute('_VEGBAKE_LEAF_PIVOT');
        if (!prim.getAttribute('_VEGBAKE_WIND_ROWS')) continue;
        const name = leaves ? 'leaves' : 'bark';
        const ref = oracle[name];
        const map = indexOriginal(ref, cell);
        const acc = (s) => prim.getAttribute(s);
        const pos = acc('POSITION'), nrm = acc('NORMAL'), w = acc('_VEGBAKE_WIND_WEIGHTS');
        const rows = acc('_VEGBAKE_WIND_ROWS'), piv = acc('_VEGBAKE_LEAF_PIVOT');
        const curveAcc = ['X', 'Y', 'Z'].map((c) => acc(`_VEGBAKE_WIND_CURVE_${c}`));
        const hasCurve = curveAcc.every((a) => !!a);
        const rowsCompact = rows.getComponentType() === 5123;
        let maxErr = 0, maxRest = 0, maxDisp = 0, unmatched = 0;
        const n = pos.getCount();
        const [p, nn, ww, rr, pv] = [[], [], [], [], []];
        const cv = [[], [], []];
        for (let i = 0; i < n; i++) {
          pos.getElement(i, p); w.getElement(i, ww); rows.getElement(i, rr);
          if (hasCurve) curveAcc.forEach((a, c) => a.getElement(i, cv[c]));
          const curve = hasCurve ? cv : null;
          const r4 = rr.map((x) => (rowsCompact && x === 65535 ? -1 : Math.round(x)));
          const restWorld = applyM(M, p);
          const [j, d] = nearest(ref, map, cell, r4, restWorld);
          if (j < 0) { unmatched++; continue; }
          maxRest = Math.max(maxRest, d / h);
          const pw = applyM(S, p);   // into the wind's space (the tree's metres)
          let pivW = null;
          if (leaves) { piv.getElement(i, pv); pivW = [...applyM(S, pv), pv[3]]; nrm.getElement(i, nn); }
          oracle.times.forEach((t, ti) => {
            const a = leaves
              ? animateLeaf(pw, applyDir(S, nn), ww, r4, pivW, table, noise, params, t, def.levels, curve).position
              : animateBark(pw, ww, r4, table, noise, params, t, def.levels, curve);
            // wind space -> POSITION space -> world: M * S^-1 = the original node matrix
            const aw = applyM(M, applyInv(S, a));
            const o = ref.anim[ti];
            const e = Math.hypot(aw[0] - o[j * 3], aw[1] - o[j * 3 + 1], aw[2] - o[j * 3 + 2]) / h;
            maxErr = Math.max(maxErr, e);
            const dr = [0, 1, 2].map((c) => (aw[c] - restWorld[c]) - (o[j * 3 + c] - ref.rest[j * 3 + c]));
            maxDisp = Math.max(maxDisp, Math.hypot(...dr) / h);
          });
        }
        report.errors[name] = { vertices: n, unmatched, maxPositionError: maxErr,
          maxDisplacementError: maxDisp, maxRestError: maxRest };
        if (unmatched) report.failures.push(`${name}: ${unmatched} vertices match no original vertex`);
        if (!(maxErr <= TOLERANCE)) report.failures.push(`${name}: wind error ${maxErr.toExponential(2)} of height > ${TOLERANCE}`);
      }
    }
    for (const name of ['bark', 'leaves']) {
      if (oracle[name] && !report.errors[name]) report.failures.push(`${name} primitive lost its wind attributes`);
    }
    return report;
  });
}

function applyInv(S, p) {
  // S is affine: solve S x = p
  const [a, b, c, d, e, f, g, h, i] = [S[0], S[4], S[8], S[1], S[5], S[9], S[2], S[6], S[10]];
  const q = [p[0] - S[12], p[1] - S[13], p[2] - S[14]];
  const A = e * i - f * h, B = -(d * i - f * g), C = d * h - e * g;
  const det = a * A + b * B + c * C;
  const inv = [A, -(b * i - c * h), b * f - c * e, B, a * i - c * g, -(a * f - c * d), C, -(a * h - b * g), a * e - b * d];
  return [0, 1, 2].map((r) => (inv[r * 3] * q[0] + inv[r * 3 + 1] * q[1] + inv[r * 3 + 2] * q[2]) / det);
}

const results = {};
let ok = true;
results.original = await check(tree);
for (const cmd of commands) {
  const out = join(outDir, `${cmd}.glb`);
  const t0 = Date.now();
  try {
    execFileSync(process.execPath, [CLI, cmd, tree, out, ...(EXTRA[cmd] || []), '--config', CONFIG],
      { stdio: ['ignore', 'ignore', 'pipe'] });
  } catch (err) {
    results[cmd] = { failures: [`gltf-transform ${cmd} failed: ${String(err.stderr || err).slice(0, 400)}`] };
    ok = false;
    continue;
  }
  results[cmd] = await check(out);
  results[cmd].seconds = (Date.now() - t0) / 1000;
  if (!existsSync(out)) results[cmd].failures.push('no output');
}
for (const r of Object.values(results)) if (r.failures.length) ok = false;
process.stdout.write(JSON.stringify(results, null, 1) + '\n');
process.exit(ok ? 0 : 1);

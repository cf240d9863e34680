// Generate the ez-tree corpus: one OBJ (objects `trunk` and `leaves`) and one ground-truth
// JSON per tree, from @dgreenheck/ez-tree's own bookkeeping (not from vegbake).
//
//   node tools/eztree/generate.mjs OUTDIR [--preset "Oak Large"]... [--seeds 0,1,2] [--textures]
//
// --textures: also write NAME.mtl with the tree's bark and leaf materials and copy ez-tree's
// own textures beside it (bark_<type>_color/normal/roughness.jpg, leaves_<type>_color.png), as
// a user's OBJ export of the tree would: Kd is the preset's tint, the bark maps carry the
// preset's texture repeat as `-s` (three.js: repeat (x, 1 / y)), the OBJ names the .mtl
// (`mtllib`) and the objects their materials (`usemtl bark`, `usemtl leaves`).
//
// Default: every preset ez-tree ships, each with its own seed and seeds 1 and 2.
// Truth per branch (order of generation): parent (index, -1 for the trunk), level (ez-tree's
// level), kind (root / child / continuation), the triangle range [face_start, face_end) in
// `trunk`, the leaf-triangle range [leaf_face_start, leaf_face_end) in `leaves`, the vertex
// range, sections/segments (ring i = vertices vert_start + i*(segments+1) ...), and for a
// child its attachment on the parent (`attach`: parent ring coordinate, section index + alpha).
// Geometry comes from the generator's raw arrays: its BufferGeometry stores Uint16 indices,
// which wrap above 65535 vertices.

// three only needs document.createElementNS in Node (texture loaders create <img>/<canvas>).
globalThis.document = {
  createElementNS: () => ({
    style: {}, addEventListener() {}, removeEventListener() {}, getContext: () => null,
    setAttribute() {},
  }),
};

import { mkdirSync, writeFileSync, renameSync, copyFileSync, existsSync } from 'node:fs';
import { dirname, join } from 'node:path';
import { readFileSync } from 'node:fs';
import { createRequire } from 'node:module';

const { Tree, TreePreset } = await import('@dgreenheck/ez-tree');
// the package's "exports" hide package.json: find it next to the resolved entry point
const entry = createRequire(import.meta.url).resolve('@dgreenheck/ez-tree');
const EZ_VERSION = JSON.parse(readFileSync(join(dirname(entry), '..', 'package.json'), 'utf8')).version;

function parseArgs(argv) {
  const args = { out: null, presets: [], seeds: null, textures: false };
  for (let i = 0; i < argv.length; i++) {
    const a = argv[i];
    if (a === '--preset') args.presets.push(argv[++i]);
    else if (a === '--seeds') args.seeds = argv[++i].split(',').map(Number);
    else if (a === '--textures') args.textures = true;
    else if (a === '-h' || a === '--help') {
      console.log('usage: node tools/eztree/generate.mjs OUTDIR [--preset NAME]... [--seeds a,b,c]');
      process.exit(0);
    } else if (args.out === null) args.out = a;
    else throw new Error(`unexpected argument ${a}`);
  }
  if (args.out === null) {
    console.error('generate.mjs: missing OUTDIR (usage: node tools/eztree/generate.mjs OUTDIR)');
    process.exit(2);
  }
  for (const p of args.presets) {
    if (!(p in TreePreset)) {
      console.error(`generate.mjs: unknown preset "${p}"; presets: ${Object.keys(TreePreset).join(', ')}`);
      process.exit(2);
    }
  }
  if (args.presets.length === 0) args.presets = Object.keys(TreePreset);
  return args;
}

/** Instrument one Tree instance; returns the list the branch records go to. */
function instrument(tree) {
  const records = [];
  const origBranch = tree.generateBranch.bind(tree);
  const origChildren = tree.generateChildBranches.bind(tree);
  let childSpan = null; // [start, end) of queue entries pushed by generateChildBranches
  let currentSections = null;
  tree.generateBranch = function (branch) {
    const id = records.length;
    const rec = {
      id,
      parent: branch.__parent ?? -1,
      kind: branch.__kind ?? 'root',
      level: branch.level,
      attach: branch.__attach ?? null,
      sections: branch.sectionCount,
      segments: branch.segmentCount,
      radius: branch.radius,
      length: branch.length,
      vert_start: this.branches.verts.length / 3,
      face_start: this.branches.indices.length / 3,
      leaf_face_start: this.leaves.indices.length / 3,
    };
    records.push(rec);
    const q0 = this.branchQueue.length;
    childSpan = null;
    origBranch(branch);
    rec.vert_end = this.branches.verts.length / 3;
    rec.face_end = this.branches.indices.length / 3;
    rec.leaf_face_end = this.leaves.indices.length / 3;
    for (let k = q0; k < this.branchQueue.length; k++) {
      const b = this.branchQueue[k];
      b.__parent = id;
      const isChild = childSpan !== null && k >= childSpan[0] && k < childSpan[1];
      b.__kind = isChild ? 'child' : 'continuation';
      if (!isChild) b.__attach = rec.sections; // grows from the parent's last ring
    }
  };
  tree.generateChildBranches = function (count, level, sections) {
    const q0 = this.branchQueue.length;
    // replay the generator's own attachment arithmetic on a copy of its RNG state
    const rng = this.rng;
    const saved = { w: rng.m_w, z: rng.m_z };
    rng.random(); // radialOffset
    const starts = [];
    for (let i = 0; i < count; i++) starts.push(rng.random(1.0, this.options.branch.start[level]));
    rng.m_w = saved.w;
    rng.m_z = saved.z;
    origChildren(count, level, sections);
    childSpan = [q0, this.branchQueue.length];
    const n = sections.length - 1;
    for (let k = q0; k < this.branchQueue.length; k++) {
      const s = starts[k - q0];
      const idx = Math.floor(s * n);
      const alpha = (s - idx / n) / (1 / n);
      this.branchQueue[k].__attach = idx + alpha;
    }
  };
  return records;
}

const fmt = (x) => { const v = parseFloat(x.toPrecision(7)); return Object.is(v, -0) ? "0" : String(v); };

const ASSETS = join(dirname(entry), '..', 'src', 'lib', 'assets');

function srgbHex(tint) {
  return [(tint >> 16) & 255, (tint >> 8) & 255, tint & 255].map((c) => fmt(c / 255)).join(' ');
}

/** NAME.mtl of the tree's materials, ez-tree's textures copied beside it. */
function writeMtl(outdir, base, options) {
  const bark = options.bark;
  const leaves = options.leaves;
  const lines = ['# ez-tree ' + EZ_VERSION + ' materials (generated by vegbake tools/eztree/generate.mjs)'];
  lines.push('newmtl bark', `Kd ${srgbHex(bark.tint)}`, 'Ks 0 0 0', 'illum 2');
  if (bark.textured) {
    const sx = bark.textureScale?.x ?? 1;
    const sy = 1 / (bark.textureScale?.y ?? 1);
    const opt = sx === 1 && sy === 1 ? '' : `-s ${fmt(sx)} ${fmt(sy)} 1 `;
    for (const [key, kind] of [['map_Kd', 'color'], ['norm', 'normal'], ['map_Pr', 'roughness']]) {
      const file = `bark_${bark.type}_${kind}.jpg`;
      const dst = join(outdir, file);
      if (!existsSync(dst)) copyFileSync(join(ASSETS, 'bark', `${bark.type}_${kind}_1k.jpg`), dst);
      lines.push(`${key} ${opt}${file}`);
    }
  }
  lines.push('', 'newmtl leaves', `Kd ${srgbHex(leaves.tint)}`, 'Ks 0 0 0', 'illum 2');
  const leafFile = `leaves_${leaves.type}_color.png`;
  const dst = join(outdir, leafFile);
  if (!existsSync(dst)) copyFileSync(join(ASSETS, 'leaves', `${leaves.type}_color.png`), dst);
  lines.push(`map_Kd ${leafFile}`);
  const path = join(outdir, base + '.mtl');
  writeFileSync(path + '.tmp', lines.join('\n') + '\n');
  renameSync(path + '.tmp', path);
  return base + '.mtl';
}

function writeObj(path, tree, mtl = null) {
  const b = tree.branches;
  const l = tree.leaves;
  const lines = ['# ez-tree ' + EZ_VERSION + ' (generated by vegbake tools/eztree/generate.mjs)'];
  if (mtl) lines.push(`mtllib ${mtl}`);
  lines.push('o trunk');
  if (mtl) lines.push('usemtl bark');
  for (let i = 0; i < b.verts.length; i += 3) lines.push(`v ${fmt(b.verts[i])} ${fmt(b.verts[i + 1])} ${fmt(b.verts[i + 2])}`);
  for (let i = 0; i < b.uvs.length; i += 2) lines.push(`vt ${fmt(b.uvs[i])} ${fmt(b.uvs[i + 1])}`);
  for (let i = 0; i < b.normals.length; i += 3) lines.push(`vn ${fmt(b.normals[i])} ${fmt(b.normals[i + 1])} ${fmt(b.normals[i + 2])}`);
  for (let i = 0; i < b.indices.length; i += 3) {
    const [p, q, r] = [b.indices[i] + 1, b.indices[i + 1] + 1, b.indices[i + 2] + 1];
    lines.push(`f ${p}/${p}/${p} ${q}/${q}/${q} ${r}/${r}/${r}`);
  }
  const nb = b.verts.length / 3;
  lines.push('o leaves');
  if (mtl) lines.push('usemtl leaves');
  for (let i = 0; i < l.verts.length; i += 3) lines.push(`v ${fmt(l.verts[i])} ${fmt(l.verts[i + 1])} ${fmt(l.verts[i + 2])}`);
  for (let i = 0; i < l.uvs.length; i += 2) lines.push(`vt ${fmt(l.uvs[i])} ${fmt(l.uvs[i + 1])}`);
  for (let i = 0; i < l.normals.length; i += 3) lines.push(`vn ${fmt(l.normals[i])} ${fmt(l.normals[i + 1])} ${fmt(l.normals[i + 2])}`);
  for (let i = 0; i < l.indices.length; i += 3) {
    const [p, q, r] = [l.indices[i] + 1 + nb, l.indices[i + 1] + 1 + nb, l.indices[i + 2] + 1 + nb];
    lines.push(`f ${p}/${p}/${p} ${q}/${q}/${q} ${r}/${r}/${r}`);
  }
  const tmp = path + '.tmp';
  writeFileSync(tmp, lines.join('\n') + '\n');
  renameSync(tmp, path);
}

function slug(name) {
  return name.toLowerCase().replace(/[^a-z0-9]+/g, '_').replace(/^_|_$/g, '');
}

const args = parseArgs(process.argv.slice(2));
mkdirSync(args.out, { recursive: true });
const index = [];
for (const name of args.presets) {
  const preset = TreePreset[name];
  const seeds = args.seeds ?? [preset.seed, 1, 2];
  for (const seed of seeds) {
    const tree = new Tree();
    const records = instrument(tree);
    const json = structuredClone(preset);
    json.seed = seed;
    tree.loadFromJson(json);
    const base = `${slug(name)}_s${seed}`;
    const mtl = args.textures ? writeMtl(args.out, base, tree.options) : null;
    writeObj(join(args.out, base + '.obj'), tree, mtl);
    const truth = {
      generator: '@dgreenheck/ez-tree', version: EZ_VERSION, preset: name, seed,
      type: tree.options.type, levels: tree.options.branch.levels,
      leaf_billboard: tree.options.leaves.billboard, leaf_size: tree.options.leaves.size,
      n_trunk_vertices: tree.branches.verts.length / 3,
      n_trunk_faces: tree.branches.indices.length / 3,
      n_leaf_vertices: tree.leaves.verts.length / 3,
      n_leaf_faces: tree.leaves.indices.length / 3,
      branches: records,
    };
    const tp = join(args.out, base + '.json');
    writeFileSync(tp + '.tmp', JSON.stringify(truth, null, 1) + '\n');
    renameSync(tp + '.tmp', tp);
    index.push({ name: base, preset: name, seed, obj: base + '.obj', truth: base + '.json',
                 branches: records.length });
  }
}
writeFileSync(join(args.out, 'index.json'), JSON.stringify(index, null, 1) + '\n');
console.log(`ez-tree ${EZ_VERSION}: ${index.length} trees in ${args.out}`);

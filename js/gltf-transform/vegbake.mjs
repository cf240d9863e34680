// glTF-Transform extensions for vegbake's VEGBAKE_wind (root), VEGBAKE_leaf (material) and VEGBAKE_impostor (primitive).
//
//   import { NodeIO } from '@gltf-transform/core';
//   import { ALL_EXTENSIONS } from '@gltf-transform/extensions';
//   import { VEGBAKE_EXTENSIONS } from './js/gltf-transform/vegbake.mjs';
//   const io = new NodeIO().registerExtensions([...ALL_EXTENSIONS, ...VEGBAKE_EXTENSIONS]);
//
// or on the command line (js/gltf-transform/gltf-transform.config.mjs):
//   npx gltf-transform optimize tree.glb out.glb --config js/gltf-transform/gltf-transform.config.mjs
//
// MSFT_lod (a --lods chain) is read and written too: the level nodes become references of the
// LOD 0 node, so prune keeps them and ids are renumbered; quantize's per-mesh spaces are
// brought back to LOD 0's for every level (one windSpace), and an accessor that dedup shares
// between levels is mapped once.
//
// What is kept: every field of both extensions; their references become graph edges, so
// copy/prune/dedup/weld/quantize/meshopt/optimize keep (and renumber) the branch-table and
// noise accessors, the branch-table/noise textures and every VEGBAKE_leaf texture with its
// sampler. `primitives` (bark/leaves [mesh, primitive]) is recomputed on write from the
// attributes (_VEGBAKE_LEAF_PIVOT marks the leaves).
//
// Leaf pivot space: quantize (and meshopt, optimize, which quantize) move POSITION into a unit
// cube and compensate with the node matrix; _VEGBAKE_LEAF_PIVOT is a point in POSITION's
// space, so on write this module maps the pivots with the same transform (exactly: from the
// node's world matrix, checked against POSITION's bounds), stores them as FLOAT, and records
// in VEGBAKE_wind.windSpace the matrix from POSITION's space back to the tree's metres, in
// which the wind parameters (amplitudes, gust scale) are given.
// docs/engines.md has the details and measured errors.

import { Extension, ExtensionProperty, PropertyType, RefList, RefMap, TextureChannel, TextureInfo } from '@gltf-transform/core';

export const VEGBAKE_WIND = 'VEGBAKE_wind';
export const VEGBAKE_LEAF = 'VEGBAKE_leaf';
export const VEGBAKE_IMPOSTOR = 'VEGBAKE_impostor';
const PIVOT = '_VEGBAKE_LEAF_PIVOT';
const ROWS = '_VEGBAKE_WIND_ROWS';
/** Accessor references of VEGBAKE_wind, by JSON path. */
const WIND_ACCESSORS = ['branchTable', 'noiseTexture/values'];

// ------------------------------------------------------------------ JSON <-> references
// A texture reference is any object with an integer `index` (a textureInfo); it becomes a
// {"$texture": key} placeholder plus a Texture and TextureInfo ref under `key` (its path).

function isTextureInfo(v) {
  return v && typeof v === 'object' && !Array.isArray(v) && Number.isInteger(v.index);
}

function stripRefs(def, path, onTexture, onAccessor) {
  if (Array.isArray(def)) return def.map((v, i) => stripRefs(v, `${path}/${i}`, onTexture, onAccessor));
  if (def === null || typeof def !== 'object') {
    if (Number.isInteger(def) && WIND_ACCESSORS.includes(path.slice(1))) {
      onAccessor(path.slice(1), def);
      return { $accessor: path.slice(1) };
    }
    return def;
  }
  const out = {};
  for (const [k, v] of Object.entries(def)) out[k] = stripRefs(v, `${path}/${k}`, onTexture, onAccessor);
  if (isTextureInfo(def)) {
    const key = path.slice(1) || 'root';
    onTexture(key, def);
    delete out.index;
    delete out.texCoord;
    out.$texture = key;
  }
  return out;
}

function restoreRefs(def, texDef, accIndex) {
  if (Array.isArray(def)) return def.map((v) => restoreRefs(v, texDef, accIndex));
  if (def === null || typeof def !== 'object') return def;
  if (def.$accessor !== undefined) return accIndex(def.$accessor);
  const out = {};
  for (const [k, v] of Object.entries(def)) {
    if (k === '$texture') continue;
    out[k] = restoreRefs(v, texDef, accIndex);
  }
  if (def.$texture !== undefined) {
    const t = texDef(def.$texture);
    if (t === null) return undefined;
    return { index: t.index, ...(t.texCoord ? { texCoord: t.texCoord } : {}), ...out };
  }
  for (const k of Object.keys(out)) if (out[k] === undefined) delete out[k];
  return out;
}

/** An extension object: its JSON (references as placeholders) plus graph references. */
class VegbakeData extends ExtensionProperty {
  getDefaults() {
    return Object.assign(super.getDefaults(), {
      def: {}, textures: new RefMap(), texturesInfo: new RefMap(), accessors: new RefMap(),
    });
  }
  getDef() { return this.get('def'); }
  setDef(def) { return this.set('def', def); }
  getTexture(key) { return this.getRefMap('textures', key); }
  getTextureInfo(key) { return this.getRefMap('texturesInfo', key); }
  setTexture(key, texture, info) {
    this.setRefMap('textures', key, texture, textureEdgeAttributes(this.extensionName, key));
    return this.setRefMap('texturesInfo', key, info);
  }
  getAccessor(key) { return this.getRefMap('accessors', key); }
  setAccessor(key, accessor) { return this.setRefMap('accessors', key, accessor, { usage: 'OTHER' }); }
  listAccessorKeys() { return this.listRefMapKeys('accessors'); }
}

/** VEGBAKE_wind on the Root: branch table, noise, parameters. */
export class Wind extends VegbakeData {
  static EXTENSION_NAME = VEGBAKE_WIND;
  init() {
    this.extensionName = VEGBAKE_WIND;
    this.propertyType = 'VegbakeWind';
    this.parentTypes = [PropertyType.ROOT];
  }
}

/** VEGBAKE_impostor on a Primitive: the octahedral impostor's atlases and view grid. */
export class ImpostorData extends VegbakeData {
  static EXTENSION_NAME = VEGBAKE_IMPOSTOR;
  init() {
    this.extensionName = VEGBAKE_IMPOSTOR;
    this.propertyType = 'VegbakeImpostor';
    this.parentTypes = [PropertyType.PRIMITIVE];
  }
}

/** VEGBAKE_leaf on a Material: HL2 maps, back-side textures, optics. */
export class Leaf extends VegbakeData {
  static EXTENSION_NAME = VEGBAKE_LEAF;
  init() {
    this.extensionName = VEGBAKE_LEAF;
    this.propertyType = 'VegbakeLeaf';
    this.parentTypes = [PropertyType.MATERIAL];
  }
}

function readData(ext, prop, def, context) {
  const json = context.jsonDoc.json;
  const graph = ext.document.getGraph();
  const textures = [];
  const accessors = [];
  const stripped = stripRefs(def, '', (key, info) => textures.push([key, info]),
    (key, index) => accessors.push([key, index]));
  prop.setDef(stripped);
  for (const [key, infoDef] of textures) {
    const textureDef = json.textures[infoDef.index];
    const texture = context.textures[textureDef.source];
    const info = new TextureInfo(graph, `${key}Info`);
    context.setTextureInfo(info, infoDef);
    prop.setTexture(key, texture, info);
    if (isDataTextureKey(ext.extensionName, key)) hideDataTexture(texture);
  }
  for (const [key, index] of accessors) prop.setAccessor(key, context.accessors[index]);
  return prop;
}

function writeData(prop, context) {
  return restoreRefs(prop.getDef(), (key) => {
    const texture = prop.getTexture(key);
    return texture ? context.createTextureInfoDef(texture, prop.getTextureInfo(key)) : null;
  }, (key) => {
    const a = prop.getAccessor(key);
    return a ? context.accessorIndexMap.get(a) : undefined;
  });
}

// ------------------------------------------------------------------ data textures
// The branch table, the wind noise and the HL2 coefficient maps hold numbers, not colours.
// glTF-Transform's image transforms (textureCompress: resize, optimize, png/webp/avif) would
// resize them (the 1024x1 branch table to height 0: a crash) and re-encode their 16-bit PNGs
// to 8 bits. While a document is in memory their MIME type is hidden as
// 'application/x.vegbake-data;type=image/png', which those transforms skip as unsupported;
// registerVegbake() (and vegbakeSync()) put the real type back before every write.

const DATA_MIME = 'application/x.vegbake-data;type=';
const RGBA = TextureChannel.R | TextureChannel.G | TextureChannel.B | TextureChannel.A;
const COLOR_KEY = /(^|\/)(baseColorTexture|translucencyTexture)$/;

/** Whether the texture under `key` of extension `extensionName` holds data (left alone). */
export function isDataTextureKey(extensionName, key) {
  return extensionName === VEGBAKE_WIND || /(^|\/)hl2Texture(sRGB)?($|\/)/.test(key)
    || (extensionName === VEGBAKE_IMPOSTOR && /(^|\/)normalDepthTexture$/.test(key));
}

/** Edge attributes glTF-Transform reads on texture references: channels used, colour or not. */
function textureEdgeAttributes(extensionName, key) {
  const isColor = !isDataTextureKey(extensionName, key) && COLOR_KEY.test(key);
  return { channels: RGBA, ...(isColor ? { isColor: true } : {}) };
}

/** Hide a data texture's MIME type from the image transforms (restoreDataTextures undoes it). */
export function hideDataTexture(texture) {
  const mime = texture.getMimeType();
  if (!mime.startsWith(DATA_MIME)) texture.setMimeType(DATA_MIME + mime);
  return texture;
}

/** Give every hidden data texture its real MIME type back; returns the textures changed. */
export function restoreDataTextures(document) {
  const out = [];
  for (const texture of document.getRoot().listTextures()) {
    const mime = texture.getMimeType();
    if (mime.startsWith(DATA_MIME)) {
      texture.setMimeType(mime.slice(DATA_MIME.length));
      out.push(texture);
    }
  }
  return out;
}

/**
 * Safety net for writers that registerVegbake() did not wrap: the images were written with
 * the hidden MIME type; give their JSON the real one (GLB images live in buffer views, so
 * the bytes are right; a .gltf's external image names should go through registerVegbake).
 */
function fixWrittenDataMimes(document, context) {
  const images = context.jsonDoc.json.images || [];
  for (const texture of document.getRoot().listTextures()) {
    const mime = texture.getMimeType();
    const i = context.imageIndexMap.get(texture);
    if (mime.startsWith(DATA_MIME) && images[i]) images[i].mimeType = mime.slice(DATA_MIME.length);
  }
}

// ------------------------------------------------------------------ leaf pivot space
function bounds(accessor) {
  const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
  const el = [];
  for (let i = 0, n = accessor.getCount(); i < n; i++) {
    accessor.getElement(i, el);  // decoded (normalized integers become floats)
    for (let c = 0; c < 3; c++) {
      if (el[c] < lo[c]) lo[c] = el[c];
      if (el[c] > hi[c]) hi[c] = el[c];
    }
  }
  return { lo, hi };
}

const apply = (m, p) => [0, 1, 2].map((r) => m[r] * p[0] + m[r + 4] * p[1] + m[r + 8] * p[2] + m[r + 12]);

function invertAffine(m) {
  // column-major 4x4 affine -> inverse (3x3 inverse + translation)
  const [a, b, c, d, e, f, g, h, i] = [m[0], m[4], m[8], m[1], m[5], m[9], m[2], m[6], m[10]];
  const A = e * i - f * h, B = -(d * i - f * g), C = d * h - e * g;
  const det = a * A + b * B + c * C;
  if (!det) return null;
  const inv = [A, -(b * i - c * h), b * f - c * e, B, a * i - c * g, -(a * f - c * d), C, -(a * h - b * g), a * e - b * d]
    .map((x) => x / det);  // row-major 3x3
  const out = [inv[0], inv[3], inv[6], 0, inv[1], inv[4], inv[7], 0, inv[2], inv[5], inv[8], 0, 0, 0, 0, 1];
  const t = apply(out, [m[12], m[13], m[14]]);
  out[12] = -t[0]; out[13] = -t[1]; out[14] = -t[2];
  return out;
}

function multiply(a, b) {
  const out = new Array(16).fill(0);
  for (let col = 0; col < 4; col++) for (let row = 0; row < 4; row++) {
    let s = 0;
    for (let k = 0; k < 4; k++) s += a[k * 4 + row] * b[col * 4 + k];
    out[col * 4 + row] = s;
  }
  return out;
}

const IDENTITY = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1];

/** Meshes with wind primitives (bark or leaves), each with those primitives. */
function windMeshes(document) {
  const out = [];
  for (const mesh of document.getRoot().listMeshes()) {
    const prims = mesh.listPrimitives().filter((p) => p.getAttribute('POSITION')
      && (p.getAttribute(PIVOT) || p.getAttribute(ROWS)));
    if (prims.length) out.push({ mesh, prims });
  }
  return out;
}

function meshBounds(prims) {
  const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
  for (const p of prims) {
    const b = bounds(p.getAttribute('POSITION'));
    for (let c = 0; c < 3; c++) { lo[c] = Math.min(lo[c], b.lo[c]); hi[c] = Math.max(hi[c], b.hi[c]); }
  }
  return { lo, hi };
}

function meshWorldMatrix(document, mesh) {
  const node = document.getRoot().listNodes().find((n) => n.getMesh() === mesh);
  return node ? node.getWorldMatrix() : IDENTITY;
}

/**
 * Remember the space of each wind mesh's POSITION (bounds and node world matrix) while its
 * _VEGBAKE_LEAF_PIVOT and the wind space agree with it (right after reading a file).
 */
export function recordLeafSpaces(document) {
  const spaces = new Map();
  for (const { mesh, prims } of windMeshes(document)) {
    spaces.set(mesh, { ...meshBounds(prims), matrix: meshWorldMatrix(document, mesh) });
  }
  return spaces;
}

/**
 * After a transform moved POSITION (quantize, meshopt, optimize), map every
 * _VEGBAKE_LEAF_PIVOT into POSITION's new space and update the wind's `windSpace` matrix
 * (POSITION space -> the metres the wind parameters are in). Returns the meshes changed.
 * `spaces` comes from recordLeafSpaces() on the document as read.
 */
export function syncLeafPivots(document, spaces, logger = document.getLogger()) {
  const wind = document.getRoot().getExtension(VEGBAKE_WIND);
  shareWindSpace(document, spaces, logger);
  let moved = 0;
  let first = null;
  const done = new Set();  // pivot accessors already mapped (dedup shares them between levels)
  for (const { mesh, prims } of windMeshes(document)) {
    const before = spaces.get(mesh);
    if (!before) continue;
    const now = meshBounds(prims);
    const extent = Math.max(...[0, 1, 2].map((c) => before.hi[c] - before.lo[c])) || 1;
    const extentNow = Math.max(...[0, 1, 2].map((c) => now.hi[c] - now.lo[c])) || 1;
    const same = [0, 1, 2].every((c) => Math.abs(now.lo[c] - before.lo[c]) <= 1e-7 * extent
      && Math.abs(now.hi[c] - before.hi[c]) <= 1e-7 * extent);
    const pivots = [...new Set(prims.map((p) => p.getAttribute(PIVOT)).filter(Boolean))]
      .filter((a) => !done.has(a));
    if (same && pivots.every((a) => a.getComponentType() === 5126 && !a.getNormalized())) continue;
    let m = IDENTITY;
    if (!same) {
      // old local -> world -> new local, exact when the transform compensated in the node
      const inv = invertAffine(meshWorldMatrix(document, mesh));
      m = inv ? multiply(inv, before.matrix) : null;
      const fits = (mat) => [[before.lo, now.lo], [before.hi, now.hi]].every(([b, n]) => {
        const p = apply(mat, b);
        return [0, 1, 2].every((c) => Math.abs(p[c] - n[c]) <= 2e-3 * extentNow);
      });
      if (!m || !fits(m)) {
        // vertices moved without a compensating node transform: per-axis scale/offset fit
        m = [...IDENTITY];
        for (let c = 0; c < 3; c++) {
          const span = before.hi[c] - before.lo[c];
          const s = span > 0 ? (now.hi[c] - now.lo[c]) / span : extentNow / extent;
          m[c * 5] = s;
          m[12 + c] = now.lo[c] - s * before.lo[c];
        }
        logger.warn(`${VEGBAKE_WIND}: POSITION moved without a node transform; wind space refitted from bounds.`);
      }
    }
    for (const pivot of pivots) {
      const n = pivot.getCount();
      const out = new Float32Array(n * 4);
      const el = [];
      for (let i = 0; i < n; i++) {
        pivot.getElement(i, el);
        const p = apply(m, el);
        out.set([p[0], p[1], p[2], el[3]], i * 4);
      }
      pivot.setArray(out).setNormalized(false);
      done.add(pivot);
    }
    if (first && m.some((x, i) => Math.abs(x - first[i]) > 1e-9 * (1 + Math.abs(x)))) {
      logger.warn(`${VEGBAKE_WIND}: the wind meshes (an MSFT_lod chain?) moved by different transforms; `
        + 'windSpace holds one. Quantize with --quantization-volume scene.');
    }
    first ??= m;
    if (wind && m !== IDENTITY && first === m) {
      const def = { ...wind.getDef() };
      const old = def.windSpace || IDENTITY;
      const s = multiply(old, invertAffine(m));
      const isId = s.every((x, i) => Math.abs(x - IDENTITY[i]) < 1e-12);
      if (isId) delete def.windSpace; else def.windSpace = s;
      wind.setDef(def);
    }
    spaces.set(mesh, { ...now, matrix: meshWorldMatrix(document, mesh) });
    moved++;
  }
  return moved;
}

/**
 * An MSFT_lod chain's levels are one mesh each; quantize (volume "mesh", its default) gives
 * each its own POSITION space and node matrix, but VEGBAKE_wind.windSpace is one matrix. Map
 * every wind mesh whose node moved differently from the first (LOD 0's) into that mesh's
 * space: POSITION (and a shared accessor once) as FLOAT, the node matrix set to LOD 0's.
 * Meshes that still agree with the file as read are left alone.
 */
function shareWindSpace(document, spaces, logger) {
  const meshes = windMeshes(document).filter(({ mesh }) => spaces.has(mesh));
  if (meshes.length < 2) return;
  const ref = meshWorldMatrix(document, meshes[0].mesh);
  const refInv = invertAffine(ref);
  if (!refInv) return;
  const done = new Set();
  for (const { mesh, prims } of meshes.slice(1)) {
    const M = meshWorldMatrix(document, mesh);
    const m = multiply(refInv, M);
    if (m.every((x, i) => Math.abs(x - IDENTITY[i]) < 1e-9)) continue;
    const lin = [m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]];
    const uniform = Math.abs(lin[1]) + Math.abs(lin[2]) + Math.abs(lin[3]) + Math.abs(lin[5])
      + Math.abs(lin[6]) + Math.abs(lin[7]) < 1e-9 * Math.abs(lin[0])
      && Math.abs(lin[0] - lin[4]) < 1e-9 * Math.abs(lin[0]) && Math.abs(lin[0] - lin[8]) < 1e-9 * Math.abs(lin[0]);
    for (const prim of prims) {
      const pos = prim.getAttribute('POSITION');
      if (done.has(pos)) continue;
      const n = pos.getCount();
      const out = new Float32Array(n * 3);
      const el = [];
      for (let i = 0; i < n; i++) { pos.getElement(i, el); out.set(apply(m, el), i * 3); }
      pos.setArray(out).setNormalized(false);
      done.add(pos);
      if (!uniform) logger.warn(`${VEGBAKE_WIND}: a level moved by a non-uniform scale; normals kept as they are.`);
    }
    const node = document.getRoot().listNodes().find((nd) => nd.getMesh() === mesh);
    if (node) node.setMatrix(ref);
  }
}

// ------------------------------------------------------------------ MSFT_lod
export const MSFT_LOD = 'MSFT_lod';

/** MSFT_lod on a Node: the nodes of its coarser levels, finest first (graph edges). */
export class Lod extends ExtensionProperty {
  static EXTENSION_NAME = MSFT_LOD;
  init() {
    this.extensionName = MSFT_LOD;
    this.propertyType = 'MsftLod';
    this.parentTypes = [PropertyType.NODE];
  }
  getDefaults() { return Object.assign(super.getDefaults(), { levels: new RefList() }); }
  addLevel(node) { return this.addRef('levels', node); }
  listLevels() { return this.listRefs('levels'); }
}

/**
 * MSFT_lod (node extension): the level nodes become references of the LOD 0 node, so prune
 * keeps them (they are in no scene) and every command renumbers and writes `ids`.
 */
export class MsftLod extends Extension {
  static EXTENSION_NAME = MSFT_LOD;
  extensionName = MSFT_LOD;

  createLod() { return new Lod(this.document.getGraph()); }

  read(context) {
    const nodes = context.jsonDoc.json.nodes || [];
    nodes.forEach((def, i) => {
      const ext = def.extensions?.[MSFT_LOD];
      if (!ext) return;
      const lod = this.createLod();
      for (const id of ext.ids || []) if (context.nodes[id]) lod.addLevel(context.nodes[id]);
      context.nodes[i].setExtension(MSFT_LOD, lod);
    });
    return this;
  }

  write(context) {
    const json = context.jsonDoc.json;
    for (const node of this.document.getRoot().listNodes()) {
      const lod = node.getExtension(MSFT_LOD);
      if (!lod) continue;
      const def = json.nodes[context.nodeIndexMap.get(node)];
      const ids = lod.listLevels().map((n) => context.nodeIndexMap.get(n)).filter((i) => i !== undefined);
      def.extensions ??= {};
      def.extensions[MSFT_LOD] = { ids };
    }
    return this;
  }
}

// ------------------------------------------------------------------ extensions
/** VEGBAKE_wind: root extension. */
export class VegbakeWind extends Extension {
  static EXTENSION_NAME = VEGBAKE_WIND;
  extensionName = VEGBAKE_WIND;
  prewriteTypes = [PropertyType.ACCESSOR];
  /** POSITION spaces of the leaf primitives as read (see syncLeafPivots). */
  leafSpaces = new Map();

  createWind() { return new Wind(this.document.getGraph()); }

  read(context) {
    const def = context.jsonDoc.json.extensions?.[VEGBAKE_WIND];
    if (def) {
      const wind = readData(this, this.createWind(), def, context);
      this.document.getRoot().setExtension(VEGBAKE_WIND, wind);
    }
    // extensions are read after the nodes and meshes: the pivots agree with POSITION here
    this.leafSpaces = recordLeafSpaces(this.document);
    this._recorded = true;
    return this;
  }

  prewrite(context, type) {
    if (type !== PropertyType.ACCESSOR) return this;
    if (!this._recorded) return this;
    syncLeafPivots(this.document, this.leafSpaces);
    return this;
  }

  write(context) {
    fixWrittenDataMimes(this.document, context);
    const wind = this.document.getRoot().getExtension(VEGBAKE_WIND);
    if (!wind) return this;
    const def = writeData(wind, context);
    // bark/leaves primitives, found by their attributes after any join/flatten/prune
    const prims = {};
    for (const mesh of this.document.getRoot().listMeshes()) {
      const mi = context.meshIndexMap.get(mesh);
      mesh.listPrimitives().forEach((prim, pi) => {
        if (prim.getAttribute(PIVOT)) prims.leaves ??= [mi, pi];
        else if (prim.getAttribute(ROWS)) prims.bark ??= [mi, pi];
      });
    }
    if (prims.bark || prims.leaves) def.primitives = prims;
    const json = context.jsonDoc.json;
    json.extensions ??= {};
    json.extensions[VEGBAKE_WIND] = def;
    return this;
  }
}

/** VEGBAKE_leaf: material extension. */
export class VegbakeLeaf extends Extension {
  static EXTENSION_NAME = VEGBAKE_LEAF;
  extensionName = VEGBAKE_LEAF;

  createLeaf() { return new Leaf(this.document.getGraph()); }

  read(context) {
    (context.jsonDoc.json.materials || []).forEach((m, i) => {
      const def = m.extensions?.[VEGBAKE_LEAF];
      if (def) context.materials[i].setExtension(VEGBAKE_LEAF, readData(this, this.createLeaf(), def, context));
    });
    return this;
  }

  write(context) {
    fixWrittenDataMimes(this.document, context);
    for (const material of this.document.getRoot().listMaterials()) {
      const leaf = material.getExtension(VEGBAKE_LEAF);
      if (!leaf) continue;
      const def = context.jsonDoc.json.materials[context.materialIndexMap.get(material)];
      def.extensions ??= {};
      def.extensions[VEGBAKE_LEAF] = writeData(leaf, context);
    }
    return this;
  }
}

/**
 * VEGBAKE_impostor: primitive extension (the octahedral impostor level). Its atlases are
 * referenced from the extension, so prune keeps them; the normal+depth atlas holds data and is
 * left alone by the image transforms, as the wind's textures are.
 */
export class VegbakeImpostor extends Extension {
  static EXTENSION_NAME = VEGBAKE_IMPOSTOR;
  extensionName = VEGBAKE_IMPOSTOR;

  read(context) {
    (context.jsonDoc.json.meshes || []).forEach((meshDef, mi) => {
      (meshDef.primitives || []).forEach((primDef, pi) => {
        const def = primDef.extensions?.[VEGBAKE_IMPOSTOR];
        if (!def) return;
        const prim = context.meshes[mi].listPrimitives()[pi];
        prim.setExtension(VEGBAKE_IMPOSTOR,
          readData(this, new ImpostorData(this.document.getGraph()), def, context));
      });
    });
    return this;
  }

  write(context) {
    fixWrittenDataMimes(this.document, context);
    const json = context.jsonDoc.json;
    for (const mesh of this.document.getRoot().listMeshes()) {
      const mi = context.meshIndexMap.get(mesh);
      if (mi === undefined) continue;
      mesh.listPrimitives().forEach((prim, pi) => {
        const data = prim.getExtension(VEGBAKE_IMPOSTOR);
        if (!data) return;
        const def = json.meshes[mi].primitives[pi];
        def.extensions ??= {};
        def.extensions[VEGBAKE_IMPOSTOR] = writeData(data, context);
      });
    }
    return this;
  }
}

export const VEGBAKE_EXTENSIONS = [VegbakeWind, VegbakeLeaf, VegbakeImpostor, MsftLod];

/** Bring the leaf pivots and windSpace of `document` up to date (see syncLeafPivots). */
export function syncDocument(document) {
  const ext = document.getRoot().listExtensionsUsed().find((e) => e.extensionName === VEGBAKE_WIND);
  if (ext && ext._recorded) return syncLeafPivots(document, ext.leafSpaces);
  return 0;
}

/**
 * A glTF-Transform transform that syncs the leaf pivots now: put it last in a pipeline,
 * `await document.transform(quantize(), vegbakeSync())`, when writing with an io that
 * registerVegbake() did not wrap.
 */
export function vegbakeSync() {
  return function vegbakeSyncTransform(document) {
    syncDocument(document);
    restoreDataTextures(document);  // last in the pipeline: the writer sees image/png again
  };
}

/**
 * Register both extensions on `io` and sync the leaf pivots before every write, ahead of any
 * extension that encodes accessors at write time (EXT_meshopt_compression's prewrite runs
 * before ours: extensions prewrite in name order). Returns `io`.
 */
export function registerVegbake(io) {
  io.registerExtensions(VEGBAKE_EXTENSIONS);
  if (!io.__vegbake) {
    const writeJSON = io.writeJSON.bind(io);
    io.writeJSON = async (doc, options) => {
      syncDocument(doc);
      const hidden = restoreDataTextures(doc);
      try {
        return await writeJSON(doc, options);
      } finally {
        hidden.forEach(hideDataTexture);  // the document stays safe for further transforms
      }
    };
    io.__vegbake = true;
  }
  return io;
}

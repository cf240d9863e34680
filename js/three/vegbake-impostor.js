// vegbake's octahedral impostor for three.js (WebGL2), as vegbake's viewer draws it
// (docs/lod.md "Impostor", shaders/wgsl/impostor.wgsl, docs/format.md VEGBAKE_impostor).
//
//   const wind = await installVegbake(gltf);          // first: the wind uniforms
//   const impostors = await installImpostors(gltf, wind);
//
// A primitive with VEGBAKE_impostor holds two crossed fallback cards (what any reader draws).
// Here the cards are hidden and a sibling mesh draws one camera-facing quad of side
// 2 radius about `center` instead: the three views of the hemi-octahedral grid nearest the
// direction to the camera blended with barycentric weights, each looked up where the eye ray
// meets that view's surface (one parallax step on its depth), coverage an alpha test against
// interleaved gradient noise times the file's per-mip-level coverage gain.  The quad's row r
// sways as the cards' row vertices 2r, 2r + 1 do (vegbake's wind GLSL on their wind
// attributes).  The material is the cards' MeshStandardMaterial, patched: three's lights
// shade the blended colour atlas with the blended normal atlas (as they shade the fallback
// cards' colour), so the quad also takes the cross-fade (vegbake-crossfade.js).

import * as THREE from 'three';
import { WIND_GLSL } from './vegbake-three.js';

const EXT = 'VEGBAKE_impostor';

const VERTEX = /* glsl */ `
attribute vec2 vbCorner;             // x -1/1 across, y -1 (bottom) .. 1 (top)
#ifdef VEGBAKE_WIND
attribute vec4 _vegbake_wind_weights;
attribute vec4 _vegbake_wind_rows;
attribute vec4 _vegbake_leaf_pivot;
#ifdef VEGBAKE_CURVE
attribute vec4 _vegbake_wind_curve_x;
attribute vec4 _vegbake_wind_curve_y;
attribute vec4 _vegbake_wind_curve_z;
#define VB_CURVE mat3x4(_vegbake_wind_curve_x, _vegbake_wind_curve_y, _vegbake_wind_curve_z)
#else
#define VB_CURVE mat3x4(0.0)
#endif
#endif
uniform vec4 vbImpCenter;            // xyz the quad's centre (the tree's space), w half side
uniform vec4 vbImpGrid;              // x views per side, y texels per view, w parallax steps
varying vec3 vbRestPos;              // on the quad at rest (the tree's space)
varying vec3 vbEye;                  // the camera (the tree's space)
varying vec2 vbQuad;
flat varying vec4 vbCell;
flat varying vec4 vbCell2;
flat varying vec3 vbWeights;
flat varying vec3 vbNm0;             // normalMatrix (the tree's space -> view)
flat varying vec3 vbNm1;
flat varying vec3 vbNm2;

vec2 vbOctEncode(vec3 d) {
  float s = max(abs(d.x) + max(d.y, 0.0) + abs(d.z), 1e-12);
  vec2 p = vec2(d.x, d.z) / s;
  return vec2(p.x + p.y, p.x - p.y);
}

vec3 vbViewRight(vec3 d) {
  vec3 up = abs(d.y) > 0.999 ? vec3(0.0, 0.0, 1.0) : vec3(0.0, 1.0, 0.0);
  return normalize(cross(-d, up));
}
`;

const VERTEX_MAIN = /* glsl */ `
  vec3 c = vbImpCenter.xyz;
  float r = vbImpCenter.w;
  vbEye = (inverse(modelMatrix) * vec4(cameraPosition, 1.0)).xyz;
  vec3 toEye = normalize(vbEye - c);
  vec3 right = vbViewRight(toEye);
  vec3 up = cross(right, -toEye);
  vec3 rest = c + (right * vbCorner.x + up * vbCorner.y) * r;
  vec3 moved = rest;
#ifdef VEGBAKE_WIND
  vec3 vbP, vbN, vbT;
  vbAnimate(position, normal, vec3(1.0, 0.0, 0.0), _vegbake_wind_weights, _vegbake_wind_rows, VB_CURVE, _vegbake_leaf_pivot, true, vbP, vbN, vbT);
  moved += vbP - position;
#endif
  vec3 transformed = moved;
  vbRestPos = rest;
  vbNm0 = normalMatrix[0];
  vbNm1 = normalMatrix[1];
  vbNm2 = normalMatrix[2];
  vbQuad = vec2(0.5 + 0.5 * vbCorner.x, 0.5 - 0.5 * vbCorner.y);
  float n = vbImpGrid.x;
  vec2 g = (vbOctEncode(toEye) * 0.5 + 0.5) * (n - 1.0);
  vec2 cell = clamp(floor(g), vec2(0.0), vec2(n - 2.0));
  vec2 f = g - cell;
  if (f.x + f.y < 1.0) {
    vbCell = vec4(cell, cell + vec2(1.0, 0.0));
    vbCell2 = vec4(cell + vec2(0.0, 1.0), 0.0, 0.0);
    vbWeights = vec3(1.0 - f.x - f.y, f.x, f.y);
  } else {
    vbCell = vec4(cell + vec2(1.0, 1.0), cell + vec2(1.0, 0.0));
    vbCell2 = vec4(cell + vec2(0.0, 1.0), 0.0, 0.0);
    vbWeights = vec3(f.x + f.y - 1.0, 1.0 - f.y, 1.0 - f.x);
  }
`;

const FRAGMENT = /* glsl */ `
uniform sampler2D vbImpColor;        // radiance / scale (sRGB), coverage
uniform sampler2D vbImpNormalDepth;  // 0.5 n + 0.5, 0.5 depth + 0.5
uniform vec4 vbImpCenter;
uniform vec4 vbImpGrid;
uniform vec4 vbImpGain[12];          // per mip level: colour (rgb), coverage (a)
uniform vec2 vbImpGainInfo;          // first level, count
varying vec3 vbRestPos;
varying vec3 vbEye;
varying vec2 vbQuad;
flat varying vec4 vbCell;
flat varying vec4 vbCell2;
flat varying vec3 vbWeights;
flat varying vec3 vbNm0;
flat varying vec3 vbNm1;
flat varying vec3 vbNm2;

vec3 vbOctDecode(vec2 q) {
  float px = (q.x + q.y) * 0.5, pz = (q.x - q.y) * 0.5;
  return normalize(vec3(px, max(1.0 - abs(px) - abs(pz), 0.0), pz));
}

vec3 vbRight(vec3 d) {
  vec3 up = abs(d.y) > 0.999 ? vec3(0.0, 0.0, 1.0) : vec3(0.0, 1.0, 0.0);
  return normalize(cross(-d, up));
}

vec2 vbTileUv(vec3 x, vec3 d) {
  vec3 s = vbRight(d);
  vec3 u = cross(s, -d);
  vec3 p = (x - vbImpCenter.xyz) / vbImpCenter.w;
  return vec2(0.5 + 0.5 * dot(s, p), 0.5 - 0.5 * dot(u, p));
}

// texture coordinates of tile point t (rows down) of view cell (glTF textures: flipY false,
// v = 0 the image's first row)
vec2 vbAtlasUv(vec2 cell, vec2 t) {
  float texel = 0.5 / vbImpGrid.y;
  return (cell + clamp(t, vec2(texel), vec2(1.0 - texel))) / vbImpGrid.x;
}

void vbView(vec2 cell, vec3 eye, vec3 dir, float lod, out vec4 color, out vec3 nrm) {
  float n = vbImpGrid.x;
  vec3 d = vbOctDecode(cell / (n - 1.0) * 2.0 - 1.0);
  vec3 c = vbImpCenter.xyz;
  float dd = min(dot(d, dir), -1e-3);
  vec3 x0 = eye + dir * (dot(d, c - eye) / dd);
  vec2 t1 = vbTileUv(x0, d);
  for (int k = 0; k < 4; k++) {      // vbImpGrid.w steps on the view's depth
    if (float(k) + 0.5 > vbImpGrid.w) break;
    float depth = (textureLod(vbImpNormalDepth, vbAtlasUv(cell, t1), lod).a * 2.0 - 1.0) * vbImpCenter.w;
    vec3 x1 = eye + dir * ((depth + dot(d, c - eye)) / dd);
    t1 = vbTileUv(x1, d);
  }
  vec2 uv = vbAtlasUv(cell, t1);
  color = textureLod(vbImpColor, uv, lod);
  nrm = textureLod(vbImpNormalDepth, uv, lod).xyz * 2.0 - 1.0;
  bool inside = all(greaterThanEqual(t1, vec2(0.0))) && all(lessThanEqual(t1, vec2(1.0)));
  if (!inside) color.a = 0.0;
}

float vbIgn(vec2 p) {
  return fract(52.9829189 * fract(dot(floor(p), vec2(0.06711056, 0.00583715))));
}

vec4 vbLevelGain(float lod) {
  float count = max(vbImpGainInfo.y, 1.0);
  float x = clamp(lod - vbImpGainInfo.x, 0.0, count - 1.0);
  int i = int(floor(x));
  int j = min(i + 1, int(count) - 1);
  return mix(vbImpGain[i], vbImpGain[j], x - floor(x));
}
`;

const FRAGMENT_MAIN = /* glsl */ `
  vec2 q2 = vec2(length(dFdx(vbQuad)), length(dFdy(vbQuad)));
  float lodRaw = log2(max(max(q2.x, q2.y) * vbImpGrid.y, 1e-6));
  float lod = max(lodRaw, 0.0);
  vec3 dir = normalize(vbRestPos - vbEye);
  vec4 ca, cb, cc;
  vec3 na, nb, nc;
  vbView(vbCell.xy, vbEye, dir, lod, ca, na);
  vbView(vbCell.zw, vbEye, dir, lod, cb, nb);
  vbView(vbCell2.xy, vbEye, dir, lod, cc, nc);
  vec3 w = vbWeights * vec3(ca.a, cb.a, cc.a);
  float alpha = w.x + w.y + w.z;
  vec4 gain = vbLevelGain(lodRaw);
  if (min(alpha * gain.a, 1.0) <= vbIgn(gl_FragCoord.xy)) discard;
  vec3 rgb = (ca.rgb * w.x + cb.rgb * w.y + cc.rgb * w.z) / alpha * gain.rgb;
  vec3 vbNormalTree = normalize(na * w.x + nb * w.y + nc * w.z + vec3(0.0, 1e-4, 0.0));
  vec4 diffuseColor = vec4(diffuse * rgb, 1.0);
`;

function cornerGeometry(cards, rows) {
  // card 0's row vertices (2 per row, top first) carry the wind; the quad's corners follow
  const n = 2 * (rows + 1);
  const g = new THREE.BufferGeometry();
  for (const name of ['position', 'normal', '_vegbake_wind_weights', '_vegbake_wind_rows',
    '_vegbake_leaf_pivot', '_vegbake_wind_curve_x', '_vegbake_wind_curve_y', '_vegbake_wind_curve_z']) {
    const a = cards.getAttribute(name);
    if (!a) continue;
    const out = new Float32Array(n * a.itemSize);
    for (let i = 0; i < n; i++) for (let c = 0; c < a.itemSize; c++) out[i * a.itemSize + c] = a.getComponent(i, c);
    g.setAttribute(name, new THREE.BufferAttribute(out, a.itemSize));
  }
  const corner = new Float32Array(2 * n);
  for (let r = 0; r <= rows; r++) {
    corner.set([-1, 1 - 2 * r / rows, 1, 1 - 2 * r / rows], 4 * r);
  }
  g.setAttribute('vbCorner', new THREE.BufferAttribute(corner, 2));
  const idx = [];
  for (let k = 0; k < rows; k++) { const i = 2 * k; idx.push(i, i + 2, i + 1, i + 1, i + 2, i + 3); }
  g.setIndex(idx);
  return g;
}

/**
 * Draw every VEGBAKE_impostor primitive of a GLTFLoader result as the octahedral quad.
 * @param {object} gltf  GLTFLoader's result (needs gltf.parser)
 * @param {VegbakeWind} wind  installVegbake's controller (its uniforms sway the quad)
 * @returns {Promise<THREE.Mesh[]>} the quads (their fallback cards are hidden)
 */
// The three views nearest the direction from the impostor's centre to the eye (the vertex
// shader's cell and weights, lod/octahedral.py nearest3) and their per-view gains blended:
// levels x 4 numbers.
// Steps of the parallax search on each view's depth (vegbake's viewer: ImpostorDraw.parallax;
// docs/lod.md "Impostor": 2 steps were not better overall).
const PARALLAX_STEPS = 1;

function blendedGain(viewGain, n, center, eye, levels) {
  let x = eye.x - center[0], y = eye.y - center[1], z = eye.z - center[2];
  const len = Math.hypot(x, y, z) || 1;
  x /= len; y = Math.max(y / len, 0); z /= len;
  const s = Math.max(Math.abs(x) + y + Math.abs(z), 1e-12);
  const px = x / s, pz = z / s;
  const g = [((px + pz) * 0.5 + 0.5) * (n - 1), ((px - pz) * 0.5 + 0.5) * (n - 1)];
  const c = g.map((v) => Math.min(Math.max(Math.floor(v), 0), n - 2));
  const f = [g[0] - c[0], g[1] - c[1]];
  const views = f[0] + f[1] < 1
    ? [[0, 0, 1 - f[0] - f[1]], [1, 0, f[0]], [0, 1, f[1]]]
    : [[1, 1, f[0] + f[1] - 1], [1, 0, 1 - f[1]], [0, 1, 1 - f[0]]];
  const out = new Array(4 * levels).fill(0);
  for (const [dc, dr, w] of views) {
    const v = viewGain[(c[1] + dr) * n + c[0] + dc];
    for (let i = 0; i < out.length; i++) out[i] += w * v[i];
  }
  return out;
}

export async function installImpostors(gltf, wind) {
  const parser = gltf.parser;
  const json = parser.json;
  const cards = [];
  gltf.scene.traverse((obj) => {
    if (!obj.isMesh) return;
    const assoc = parser.associations.get(obj);
    if (!assoc || assoc.meshes === undefined) return;
    const prim = json.meshes[assoc.meshes].primitives[assoc.primitives ?? 0];
    const ext = prim?.extensions?.[EXT];
    if (ext && ext.layout === 'hemi-octahedral' && obj.geometry.getIndex()?.count === 24 * 3) cards.push([obj, ext]);
  });
  const quads = [];
  for (const [mesh, ext] of cards) {
    const color = (await parser.getDependency('texture', ext.colorTexture.index)).clone();
    const nd = (await parser.getDependency('texture', ext.normalDepthTexture.index)).clone();
    color.colorSpace = THREE.SRGBColorSpace;
    nd.colorSpace = THREE.NoColorSpace;
    for (const t of [color, nd]) {
      t.wrapS = t.wrapT = THREE.ClampToEdgeWrapping;
      t.minFilter = THREE.LinearMipmapLinearFilter;
      t.magFilter = THREE.LinearFilter;
      t.generateMipmaps = true;
      t.needsUpdate = true;
    }
    const sways = !!mesh.geometry.getAttribute('_vegbake_wind_rows') && !!wind;
    const curve = ['x', 'y', 'z'].every((c) => !!mesh.geometry.getAttribute(`_vegbake_wind_curve_${c}`));
    const geometry = cornerGeometry(mesh.geometry, ext.rows);
    const gains = (ext.levelGain ?? [[1, 1, 1, 1]]).slice(0, 12);
    const gainArr = Array.from({ length: 12 }, (_, i) => new THREE.Vector4(...(gains[Math.min(i, gains.length - 1)])));
    const local = {
      vbImpColor: { value: color }, vbImpNormalDepth: { value: nd },
      vbImpCenter: { value: new THREE.Vector4(...ext.center, ext.radius) },
      vbImpGrid: { value: new THREE.Vector4(ext.views, ext.tileSize, 0, PARALLAX_STEPS) },
      vbImpGain: { value: gainArr },
      vbImpGainInfo: { value: new THREE.Vector2(ext.levelGainFirstLod ?? 0, gains.length) },
    };
    const material = new THREE.MeshStandardMaterial({ color: 0xffffff, roughness: 1, metalness: 0,
      side: THREE.DoubleSide });
    material.onBeforeCompile = (shader) => {
      Object.assign(shader.uniforms, local, sways ? wind.uniforms : {});
      shader.defines = { ...(shader.defines || {}), ...(sways ? { VEGBAKE_WIND: '' } : {}),
        ...(sways && curve ? { VEGBAKE_CURVE: '' } : {}) };
      shader.vertexShader = shader.vertexShader
        .replace('#include <common>', `#include <common>\n${VERTEX}\n${sways ? WIND_GLSL : ''}`)
        .replace('#include <begin_vertex>', VERTEX_MAIN);
      shader.fragmentShader = shader.fragmentShader
        .replace('#include <common>', `#include <common>\n${FRAGMENT}`)
        .replace('vec4 diffuseColor = vec4( diffuse, opacity );', FRAGMENT_MAIN)
        .replace('#include <normal_fragment_begin>', `#include <normal_fragment_begin>
  normal = normalize(mat3(vbNm0, vbNm1, vbNm2) * vbNormalTree);
  nonPerturbedNormal = normal;`);
    };
    material.customProgramCacheKey = () => `vegbake-impostor-${sways ? 'wind' : ''}-${curve ? 'curve' : ''}`;
    const quad = new THREE.Mesh(geometry, material);
    quad.name = `${mesh.name || 'impostor'}_octahedral`;
    quad.frustumCulled = false;
    quad.userData.vegbakeImpostor = ext;
    quad.userData.cards = mesh;
    mesh.parent.add(quad);
    quad.position.copy(mesh.position);
    quad.quaternion.copy(mesh.quaternion);
    quad.scale.copy(mesh.scale);
    mesh.visible = false;
    const viewGain = ext.viewLevelGain;
    if (Array.isArray(viewGain) && viewGain.length === ext.views * ext.views) {
      // per-view gains (docs/format.md viewLevelGain): the gains of the three views the quad
      // blends, with their weights (constant over the quad), as vegbake's viewer does
      const eye = new THREE.Vector3();
      quad.onBeforeRender = (_r, _s, camera) => {
        quad.worldToLocal(eye.setFromMatrixPosition(camera.matrixWorld));
        const mix = blendedGain(viewGain, ext.views, ext.center, eye, gains.length);
        for (let i = 0; i < 12; i++) gainArr[i].fromArray(mix, 4 * Math.min(i, gains.length - 1));
      };
    }
    quads.push(quad);
  }
  return quads;
}

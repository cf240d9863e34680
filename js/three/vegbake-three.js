// vegbake wind and leaf translucency for three.js (WebGL2), as an ES module.
//
//   import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
//   import { installVegbake } from './js/three/vegbake-three.js';
//   const gltf = await new GLTFLoader().loadAsync('tree.glb');
//   const wind = await installVegbake(gltf);        // patches the tree's materials
//   scene.add(gltf.scene);
//   renderer.setAnimationLoop((ms) => { wind.setTime(ms / 1000); renderer.render(scene, camera); });
//
// It reads everything from the glb: the branch table (the exact float `branchTable` accessor
// in its 2D layout, uploaded as an RGBA32F texture as it is), the noise (the float
// `noiseTexture.values` accessor; a --compact file only has the 16-bit PNG, which browsers
// decode to 8 bits), the parameters, `windSpace` (files that glTF-Transform quantised), and
// VEGBAKE_leaf's HL2 coefficient map and translucency for light from behind the leaves.
// The wind is the GLSL twin of vegbake/wind/animate.py (docs/wind.md), evaluated per vertex in
// onBeforeCompile-patched MeshStandardMaterial/MeshPhysicalMaterial shaders; windPositions()
// reads the animated positions back through a float render target (what the browser test
// compares with the numpy oracle).

import * as THREE from 'three';

const WIND = 'VEGBAKE_wind';
const LEAF = 'VEGBAKE_leaf';

/** The wind maths in GLSL ES 3.00 (uniforms below; one branch-table fetch per level). */
export const WIND_GLSL = /* glsl */ `
uniform highp sampler2D vbBranches;   // RGBA32F, branchTableLayout, record r texel j at 4r + j
uniform int vbBranchWidth;
uniform highp sampler2D vbNoise;      // RGBA32F, S x S, values in [-1, 1]
uniform int vbNoiseSize;
uniform int vbLevels;
uniform vec4 vbDirStrength;           // wind direction (unit), strength
uniform vec4 vbAmplitude, vbSpeed, vbBend;
uniform vec4 vbLeaf;                  // push, leafTurn, gust, flutter
uniform vec4 vbRates;                 // flutterSpeed, gustSpeed, gustScale, time
uniform mat4 vbWindSpace;             // POSITION space -> the tree's metres
uniform mat4 vbWindSpaceInv;

int vbWrap(int i, int s) { int r = i - s * (i / s); return r < 0 ? r + s : r; }

vec3 vbNoiseAt(vec2 uv) {
  int s = vbNoiseSize;
  vec2 x = uv * float(s) - vec2(0.5);
  vec2 i0f = floor(x);
  vec2 f = x - i0f;
  ivec2 i0 = ivec2(i0f);
  int x0 = vbWrap(i0.x, s), y0 = vbWrap(i0.y, s);
  int x1 = vbWrap(i0.x + 1, s), y1 = vbWrap(i0.y + 1, s);
  vec3 t00 = texelFetch(vbNoise, ivec2(x0, y0), 0).rgb;
  vec3 t01 = texelFetch(vbNoise, ivec2(x1, y0), 0).rgb;
  vec3 t10 = texelFetch(vbNoise, ivec2(x0, y1), 0).rgb;
  vec3 t11 = texelFetch(vbNoise, ivec2(x1, y1), 0).rgb;
  return mix(mix(t00, t01, f.x), mix(t10, t11, f.x), f.y);
}

vec3 vbQuatRotate(vec4 q, vec3 v) {
  vec3 t = 2.0 * cross(q.xyz, v);
  return v + q.w * t + cross(q.xyz, t);
}

vec3 vbRodrigues(vec3 v, vec3 a, float theta) {
  float c = cos(theta), s = sin(theta);
  return v * c + cross(a, v) * s + a * (dot(a, v) * (1.0 - c));
}

vec3 vbBranchOffset(vec4 weights, vec4 rows) {
  vec3 W = vbDirStrength.xyz;
  float strength = vbDirStrength.w;
  float t = vbRates.w;
  vec3 d = vec3(0.0);
  for (int k = 0; k < 4; k++) {
    if (k >= vbLevels) break;
    float r = rows[k];
    if (r < 0.0 || r > 65534.5) continue;      // -1 (FLOAT) or 65535 (--compact) = none
    int idx = int(r + 0.5) * 4;
    vec4 packed = texelFetch(vbBranches, ivec2(idx - vbBranchWidth * (idx / vbBranchWidth), idx / vbBranchWidth), 0);
    float m = length(packed);
    float phase = m - 1.0;
    vec4 q = packed / m;
    vec3 right = vbQuatRotate(q, vec3(1.0, 0.0, 0.0));
    vec3 up = vbQuatRotate(q, vec3(0.0, 1.0, 0.0));
    vec2 n = vbNoiseAt(vec2(t * vbSpeed[k] + phase, phase + 0.25 * float(k))).rg;
    float w = weights[k];
    float wb = w > 0.0 ? pow(max(w, 1e-30), vbBend[k]) : 0.0;
    d += vbAmplitude[k] * strength * wb
       * ((n.x + vbLeaf.x * dot(W, right)) * right + (n.y + vbLeaf.x * dot(W, up)) * up);
  }
  return d;
}

vec3 vbLeafAxis() { return normalize(cross(vec3(0.0, 1.0, 0.0), vbDirStrength.xyz)); }

vec3 vbAnimateLeaf(vec3 p, vec4 pivot, vec3 d) {
  vec3 W = vbDirStrength.xyz;
  float strength = vbDirStrength.w;
  float t = vbRates.w;
  vec3 p0 = pivot.xyz;
  float phi = pivot.w;
  vec3 rel = p - p0;
  vec3 relT = vbRodrigues(rel, vbLeafAxis(), vbLeaf.y * strength);
  float vg = vbRates.y, lg = vbRates.z;
  vec3 g = vbNoiseAt(vec2((p0.x - W.x * vg * t) / lg, (p0.z - W.z * vg * t) / lg));
  vec3 h = vbNoiseAt(vec2(t * vbRates.x + phi, phi + 0.5));
  vec3 e = vbLeaf.z * g + vbLeaf.w * h;
  vec3 side = cross(W, vec3(0.0, 1.0, 0.0));
  return p0 + relT + strength * length(rel) * (e.x * W + e.y * vec3(0.0, 1.0, 0.0) + e.z * side) + d;
}

// The animated position in POSITION's space (what the material draws).
vec3 vbAnimate(vec3 position, vec4 weights, vec4 rows, vec4 pivot, bool leaf) {
  vec3 p = (vbWindSpace * vec4(position, 1.0)).xyz;
  vec3 d = vbBranchOffset(weights, rows);
  vec3 a;
  if (leaf) {
    vec4 pv = vec4((vbWindSpace * vec4(pivot.xyz, 1.0)).xyz, pivot.w);
    a = vbAnimateLeaf(p, pv, d);
  } else {
    a = p + d;
  }
  return (vbWindSpaceInv * vec4(a, 1.0)).xyz;
}
`;

const ATTRS = /* glsl */ `
attribute vec4 _vegbake_wind_weights;
attribute vec4 _vegbake_wind_rows;
#ifdef VEGBAKE_LEAVES
attribute vec4 _vegbake_leaf_pivot;
varying vec3 vbViewNormal;
varying vec4 vbViewTangent;
#endif
`;

/** HL2 transmission of the directional lights through a leaf (docs/translucency.md). */
const LEAF_FRAGMENT = /* glsl */ `
#ifdef VEGBAKE_LEAVES
uniform sampler2D vbHl2Map;
uniform sampler2D vbTranslucencyMap;
uniform vec3 vbHl2Scale, vbHl2Bias, vbTranslucencyColor;
uniform float vbTranslucencyOn;
varying vec3 vbViewNormal;
varying vec4 vbViewTangent;
const vec3 VB_HL2_B0 = vec3(0.816496580927726, 0.0, -0.577350269189626);   // mirrored: z -> -z
const vec3 VB_HL2_B1 = vec3(-0.408248290463863, 0.707106781186548, -0.577350269189626);
const vec3 VB_HL2_B2 = vec3(-0.408248290463863, -0.707106781186548, -0.577350269189626);
#endif
`;

const LEAF_LIGHT = /* glsl */ `
#if defined(VEGBAKE_LEAVES) && NUM_DIR_LIGHTS > 0
{
  float vbSide = gl_FrontFacing ? 1.0 : -1.0;
  vec3 ng = normalize(vbViewNormal) * vbSide;
  vec3 tt = normalize(vbViewTangent.xyz - ng * dot(ng, vbViewTangent.xyz) + vec3(1e-7, 0.0, 0.0));
  vec3 bb = cross(ng, tt) * (vbViewTangent.w * vbSide < 0.0 ? -1.0 : 1.0);
#ifdef USE_MAP
  vec2 vbUv = vMapUv;     // the leaves' TEXCOORD_0 (the base colour map's transform is identity)
#else
  vec2 vbUv = vec2(0.5);
#endif
  vec3 c = texture2D(vbHl2Map, vbUv).rgb * vbHl2Scale + vbHl2Bias;
  vec3 trans = texture2D(vbTranslucencyMap, vbUv).rgb;
  for (int i = 0; i < NUM_DIR_LIGHTS; i++) {
    vec3 l = directionalLights[i].direction;
    if (dot(ng, l) >= 0.0) continue;          // lit from the front: ordinary shading only
    vec3 lts = vec3(dot(l, tt), dot(l, bb), dot(l, ng));
    float tl = max(c.x * dot(lts, VB_HL2_B0) + c.y * dot(lts, VB_HL2_B1) + c.z * dot(lts, VB_HL2_B2), 0.0);
    outgoingLight += vbTranslucencyOn * tl * trans * vbTranslucencyColor * directionalLights[i].color / PI;
  }
}
#endif
`;

function floatTexture(array, width, height) {
  const tex = new THREE.DataTexture(array, width, height, THREE.RGBAFormat, THREE.FloatType);
  tex.minFilter = tex.magFilter = THREE.NearestFilter;
  tex.generateMipmaps = false;
  tex.needsUpdate = true;
  return tex;
}

function toFloat32(attr) {
  const a = attr.array;
  if (a instanceof Float32Array && !attr.normalized) return a;
  const out = new Float32Array(attr.count * attr.itemSize);
  for (let i = 0; i < attr.count; i++) for (let c = 0; c < attr.itemSize; c++) {
    out[i * attr.itemSize + c] = attr.getComponent(i, c);
  }
  return out;
}

function invertHL2(leaf) {
  // the file stores code = c * scale + bias: the shader wants c = texel * s + b
  const scale = leaf.hl2Scale || [1, 1, 1], bias = leaf.hl2Bias || [0, 0, 0];
  return { s: scale.map((x) => 1 / (x || 1)), b: bias.map((x, i) => -x / (scale[i] || 1)) };
}

/**
 * Install vegbake's wind (and the leaves' HL2 translucency) on a GLTFLoader result.
 * @param {object} gltf  GLTFLoader's result (needs gltf.parser)
 * @param {object} [options]  {translucency: true}
 * @returns {Promise<VegbakeWind>} the controller: setTime, setStrength, setDirection, windPositions
 */
export async function installVegbake(gltf, options = {}) {
  const parser = gltf.parser;
  const json = parser.json;
  const ext = json.extensions?.[WIND];
  if (!ext) throw new Error('vegbake-three: the glb has no VEGBAKE_wind extension (build it with `vegbake build`)');
  const table = await parser.getDependency('accessor', ext.branchTable);
  const layout = ext.branchTableLayout || { width: table.count, height: 1 };
  const branches = floatTexture(toFloat32(table), layout.width, layout.height);
  const size = ext.noiseTexture.size;
  let noise;
  if (ext.noiseTexture.values !== undefined) {
    const values = await parser.getDependency('accessor', ext.noiseTexture.values);
    noise = floatTexture(toFloat32(values), size, size);
  } else {
    // --compact: decode the PNG (8 bits in a browser) to [-1, 1] on the CPU
    const tex = await parser.getDependency('texture', ext.noiseTexture.index);
    const img = tex.image;
    const canvas = document.createElement('canvas');
    canvas.width = img.width; canvas.height = img.height;
    const ctx = canvas.getContext('2d');
    ctx.drawImage(img, 0, 0);
    const px = ctx.getImageData(0, 0, img.width, img.height).data;
    const f = new Float32Array(size * size * 4);
    for (let i = 0; i < size * size; i++) for (let c = 0; c < 3; c++) f[i * 4 + c] = px[i * 4 + c] / 255 * 2 - 1;
    noise = floatTexture(f, size, size);
    console.warn('vegbake-three: --compact file, noise read from the 8-bit PNG (build without --compact for exact wind)');
  }
  const p = ext.parameters;
  const dir = new THREE.Vector3(...p.windDirection).normalize();
  const space = new THREE.Matrix4();
  if (ext.windSpace) space.fromArray(ext.windSpace);
  const uniforms = {
    vbBranches: { value: branches }, vbBranchWidth: { value: layout.width },
    vbNoise: { value: noise }, vbNoiseSize: { value: size }, vbLevels: { value: ext.levels },
    vbDirStrength: { value: new THREE.Vector4(dir.x, dir.y, dir.z, p.strength) },
    vbAmplitude: { value: new THREE.Vector4(...p.amplitude) },
    vbSpeed: { value: new THREE.Vector4(...p.speed) },
    vbBend: { value: new THREE.Vector4(...p.bend) },
    vbLeaf: { value: new THREE.Vector4(p.push, p.leafTurn, p.gust, p.flutter) },
    vbRates: { value: new THREE.Vector4(p.flutterSpeed, p.gustSpeed, p.gustScale, 0) },
    vbWindSpace: { value: space }, vbWindSpaceInv: { value: space.clone().invert() },
  };
  const meshes = [];
  const patches = [];
  gltf.scene.traverse((obj) => {
    if (!obj.isMesh || !obj.geometry.getAttribute('_vegbake_wind_rows')) return;
    meshes.push(obj);
  });
  for (const mesh of meshes) {
    const leaves = !!mesh.geometry.getAttribute('_vegbake_leaf_pivot');
    const assoc = parser.associations.get(mesh.material);
    const matDef = assoc && assoc.materials !== undefined ? json.materials[assoc.materials] : null;
    const leafDef = leaves ? matDef?.extensions?.[LEAF] : null;
    const local = {};
    if (leafDef && leafDef.hl2Texture && leafDef.translucencyTexture && options.translucency !== false) {
      const hl2 = await parser.getDependency('texture', leafDef.hl2Texture.index);
      const tr = await parser.getDependency('texture', leafDef.translucencyTexture.index);
      hl2.colorSpace = THREE.NoColorSpace;
      tr.colorSpace = THREE.SRGBColorSpace;
      const { s, b } = invertHL2(leafDef);
      const gain = leafDef.optics?.translucency_gain ?? leafDef.optics?.translucencyGain ?? [1];
      const g = Array.isArray(gain) ? gain : [gain];
      const tc = leafDef.translucencyColor || [1, 1, 1];
      Object.assign(local, {
        vbHl2Map: { value: hl2 }, vbTranslucencyMap: { value: tr },
        vbHl2Scale: { value: new THREE.Vector3(...s) }, vbHl2Bias: { value: new THREE.Vector3(...b) },
        vbTranslucencyColor: { value: new THREE.Vector3(tc[0] * g[0], tc[1] * (g[1] ?? g[0]), tc[2] * (g[2] ?? g[0])) },
        vbTranslucencyOn: { value: 1 },
      });
    }
    const hl2 = !!local.vbHl2Map;
    const material = mesh.material.clone();
    material.onBeforeCompile = (shader) => {
      Object.assign(shader.uniforms, uniforms, local);
      if (leaves) shader.defines = { ...(shader.defines || {}), VEGBAKE_LEAVES: '' };
      shader.vertexShader = shader.vertexShader
        .replace('#include <common>', `#include <common>\n${ATTRS}\n${WIND_GLSL}`)
        .replace('#include <beginnormal_vertex>', `#include <beginnormal_vertex>
#ifdef VEGBAKE_LEAVES
  objectNormal = (vbWindSpaceInv * vec4(vbRodrigues((vbWindSpace * vec4(objectNormal, 0.0)).xyz, vbLeafAxis(), vbLeaf.y * vbDirStrength.w), 0.0)).xyz;
  #ifdef USE_TANGENT
  objectTangent = (vbWindSpaceInv * vec4(vbRodrigues((vbWindSpace * vec4(objectTangent, 0.0)).xyz, vbLeafAxis(), vbLeaf.y * vbDirStrength.w), 0.0)).xyz;
  #endif
#endif`)
        .replace('#include <begin_vertex>', `#include <begin_vertex>
#ifdef VEGBAKE_LEAVES
  transformed = vbAnimate(transformed, _vegbake_wind_weights, _vegbake_wind_rows, _vegbake_leaf_pivot, true);
  vbViewNormal = normalize(normalMatrix * objectNormal);
  #ifdef USE_TANGENT
  vbViewTangent = vec4(normalize((modelViewMatrix * vec4(objectTangent, 0.0)).xyz), tangent.w);
  #else
  vbViewTangent = vec4(normalize((modelViewMatrix * vec4(1.0, 0.0, 0.0, 0.0)).xyz), 1.0);
  #endif
#else
  transformed = vbAnimate(transformed, _vegbake_wind_weights, _vegbake_wind_rows, vec4(0.0), false);
#endif`);
      if (hl2) {
        shader.fragmentShader = shader.fragmentShader
          .replace('#include <common>', `#include <common>\n${LEAF_FRAGMENT}`)
          .replace('#include <opaque_fragment>', `${LEAF_LIGHT}\n#include <opaque_fragment>`);
      }
    };
    material.customProgramCacheKey = () => `vegbake-${leaves ? 'leaves' : 'bark'}-${hl2 ? 'hl2' : ''}`;
    mesh.material = material;
    patches.push({ mesh, leaves, material, local });
  }
  return new VegbakeWind(uniforms, patches, ext);
}

/** The controller returned by installVegbake. */
export class VegbakeWind {
  constructor(uniforms, patches, ext) {
    this.uniforms = uniforms;
    this.meshes = patches;
    this.extension = ext;
  }

  /** Time in seconds. */
  setTime(t) { this.uniforms.vbRates.value.w = t; }

  /** Strength multiplier (the file's default is `parameters.strength`). */
  setStrength(s) { this.uniforms.vbDirStrength.value.w = s; }

  /** Wind azimuth in degrees about +Y (0 blows along +X, 90 along -Z), as vegbake's config. */
  setDirection(deg) {
    const a = deg * Math.PI / 180;
    const v = this.uniforms.vbDirStrength.value;
    v.x = Math.cos(a); v.y = 0; v.z = -Math.sin(a);
  }

  setTranslucency(on) {
    for (const m of this.meshes) if (m.local.vbTranslucencyOn) m.local.vbTranslucencyOn.value = on ? 1 : 0;
  }

  /**
   * Animated positions (POSITION's space) of every vertex of each wind mesh at time t, read
   * back from the GPU through an RGBA32F render target (one point per vertex).
   * @returns {{name: string, positions: Float32Array}[]}
   */
  windPositions(renderer, t) {
    const out = [];
    const old = this.uniforms.vbRates.value.w;
    this.setTime(t);
    for (const { mesh, leaves } of this.meshes) {
      const geom = mesh.geometry;
      const n = geom.getAttribute('position').count;
      const w = Math.min(n, 1024), h = Math.ceil(n / w);
      const g = new THREE.BufferGeometry();
      for (const name of ['position', '_vegbake_wind_weights', '_vegbake_wind_rows', '_vegbake_leaf_pivot']) {
        if (geom.getAttribute(name)) g.setAttribute(name, geom.getAttribute(name));
      }
      const mat = new THREE.ShaderMaterial({
        uniforms: this.uniforms,
        defines: { VB_W: w, VB_H: h, ...(leaves ? { VEGBAKE_LEAVES: '' } : {}) },
        vertexShader: `${ATTRS.replace(/varying[^\n]*\n/g, '')}\n${WIND_GLSL}
out vec3 vbOut;
void main() {
  int i = gl_VertexID;
  vec2 px = vec2(float(i % VB_W) + 0.5, float(i / VB_W) + 0.5) / vec2(VB_W, VB_H);
  gl_Position = vec4(px * 2.0 - 1.0, 0.0, 1.0);
  gl_PointSize = 1.0;
#ifdef VEGBAKE_LEAVES
  vbOut = vbAnimate(position, _vegbake_wind_weights, _vegbake_wind_rows, _vegbake_leaf_pivot, true);
#else
  vbOut = vbAnimate(position, _vegbake_wind_weights, _vegbake_wind_rows, vec4(0.0), false);
#endif
}`,
        fragmentShader: `in vec3 vbOut;\nvoid main() { gl_FragColor = vec4(vbOut, 1.0); }`,
      });
      const points = new THREE.Points(g, mat);
      points.frustumCulled = false;
      const target = new THREE.WebGLRenderTarget(w, h, { type: THREE.FloatType, format: THREE.RGBAFormat,
        minFilter: THREE.NearestFilter, magFilter: THREE.NearestFilter, depthBuffer: false });
      const scene = new THREE.Scene();
      scene.add(points);
      const cam = new THREE.Camera();
      const prevTarget = renderer.getRenderTarget();
      renderer.setRenderTarget(target);
      renderer.setClearColor(0x000000, 0);
      renderer.clear();
      renderer.render(scene, cam);
      const px = new Float32Array(w * h * 4);
      renderer.readRenderTargetPixels(target, 0, 0, w, h, px);
      renderer.setRenderTarget(prevTarget);
      const pos = new Float32Array(n * 3);
      for (let i = 0; i < n; i++) pos.set(px.subarray(i * 4, i * 4 + 3), i * 3);
      out.push({ name: leaves ? 'leaves' : 'bark', positions: pos, matrixWorld: mesh.matrixWorld.toArray() });
      target.dispose(); mat.dispose(); g.dispose();
    }
    this.setTime(old);
    return out;
  }
}

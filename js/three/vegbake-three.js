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
// VEGBAKE_leaf's HL2 coefficient map and translucency for light from behind the leaves, and
// `_VEGBAKE_BOUNCE` for the light scattered between leaves (the viewer's term, below).
// The wind is vegbake's own wind.glsl (the GLSL twin of vegbake/wind/animate.py, docs/wind.md)
// converted to GLSL ES 3.00 (vegbake-wind.glsl.js, generated), evaluated per vertex in
// onBeforeCompile-patched MeshStandardMaterial/MeshPhysicalMaterial shaders; windPositions()
// reads the animated positions back through a float render target (what the browser test
// compares with the numpy oracle).

import * as THREE from 'three';
import WIND_CHUNK from './vegbake-wind.glsl.js';

const WIND = 'VEGBAKE_wind';
const LEAF = 'VEGBAKE_leaf';

/**
 * The wind in GLSL ES 3.00: the GLSL generated from vegbake/shaders/source/wind.vsl, converted by
 * `vegbake shaders js/three --target webgl` (vb_* uniforms, the branch table as a float
 * texture), plus the glue below: POSITION space <-> the tree's metres (windSpace).
 */
export const WIND_GLSL = WIND_CHUNK + /* glsl */ `
uniform mat4 vbWindSpace;             // POSITION space -> the tree's metres
uniform mat4 vbWindSpaceInv;

// Animated position, normal and tangent (POSITION's space) of a bark or leaf vertex.
void vbAnimate(vec3 position, vec3 normal, vec3 tangent, vec4 weights, vec4 rows, mat3x4 curve,
               vec4 pivot, bool leaf, out vec3 p, out vec3 n, out vec3 tg) {
  WindClock c = wind_clock_now();   // noise phases, computed on the CPU in doubles (setTime)
  vec3 pw = (vbWindSpace * vec4(position, 1.0)).xyz;
  vec3 nw = normalize(mat3(vbWindSpace) * normal);
  vec3 tw = normalize(mat3(vbWindSpace) * tangent);
  vec3 d = wind_bend(weights, rows, curve, c);
  vec3 po = pw + d, no = nw, to = tw;
  if (leaf) {
    vec4 pv = vec4((vbWindSpace * vec4(pivot.xyz, 1.0)).xyz, pivot.w);
    WindLeaf l = wind_leaf_at(pw, nw, tw, pv, d, c);
    po = l.position;
    no = l.normal;
    to = l.tangent;
  }
  p = (vbWindSpaceInv * vec4(po, 1.0)).xyz;
  n = normalize(mat3(vbWindSpaceInv) * no);
  tg = normalize(mat3(vbWindSpaceInv) * to);
}
`;

const ATTRS = /* glsl */ `
attribute vec4 _vegbake_wind_weights;
attribute vec4 _vegbake_wind_rows;
#ifdef VEGBAKE_CURVE
attribute vec4 _vegbake_wind_curve_x;   // the curve offsets (docs/wind.md, "Curved branches")
attribute vec4 _vegbake_wind_curve_y;
attribute vec4 _vegbake_wind_curve_z;
#define VB_CURVE mat3x4(_vegbake_wind_curve_x, _vegbake_wind_curve_y, _vegbake_wind_curve_z)
#else
#define VB_CURVE mat3x4(0.0)            // a file without them: straight branches
#endif
#ifdef VEGBAKE_LEAVES
attribute vec4 _vegbake_leaf_pivot;
varying vec3 vbViewNormal;
varying vec4 vbViewTangent;
#endif
#ifdef VEGBAKE_BOUNCE
attribute vec4 _vegbake_bounce;         // the inter-leaf factor: r the front side, g the back
varying vec2 vbBounce;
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

/**
 * Light scattered between leaves (docs/translucency.md §12): lighting.vsl's
 * vegbake_leaf_bounce, the function the viewer's shade_leaf and the HLSL engines call, in GLSL
 * ES.  The covering leaves receive b (rho + tau) (E_sun / 4 + E_sky) on each side; the viewed
 * side reflects its own and transmits the far side's, the later bounces a geometric series.
 * E_sun: the directional lights' irradiance (unshadowed); E_sky: the ambient light's
 * irradiance plus the hemisphere lights' mean of sky and ground.
 */
const LEAF_BOUNCE_FRAGMENT = /* glsl */ `
#ifdef VEGBAKE_BOUNCE
uniform float vbBounceOn;
varying vec2 vbBounce;
vec3 vegbake_leaf_bounce(vec3 albedo, vec3 tau, float b_near, float b_far, vec3 sun, vec3 sky) {
  vec3 e_nb = (albedo + tau) * (0.25 * sun + sky);
  vec3 series = vec3(1.0) / max(vec3(1.0) - (albedo + tau) * (0.5 * (b_near + b_far)), vec3(0.05));
  return (albedo * b_near + tau * b_far) * e_nb * series / PI;
}
#endif
`;

const LEAF_BOUNCE = /* glsl */ `
#ifdef VEGBAKE_BOUNCE
{
  vec2 vbB = gl_FrontFacing ? vbBounce : vbBounce.yx;        // (viewed side, far side)
  vec3 vbTau = vec3(0.0);
#ifdef VEGBAKE_HL2
#ifdef USE_MAP
  vec2 vbUvB = vMapUv;
#else
  vec2 vbUvB = vec2(0.5);
#endif
  vec3 vbC = texture2D(vbHl2Map, vbUvB).rgb * vbHl2Scale + vbHl2Bias;
  // t((0, 0, -1)): light straight through a flat leaf, the mirrored basis' z is -1/sqrt(3)
  vbTau = vbTranslucencyOn * max((vbC.x + vbC.y + vbC.z) * 0.577350269189626, 0.0)
    * texture2D(vbTranslucencyMap, vbUvB).rgb * vbTranslucencyColor;
#endif
  vec3 vbSun = vec3(0.0);
#if NUM_DIR_LIGHTS > 0
  for (int i = 0; i < NUM_DIR_LIGHTS; i++) vbSun += directionalLights[i].color;
#endif
  vec3 vbSky = ambientLightColor;
#if NUM_HEMI_LIGHTS > 0
  for (int i = 0; i < NUM_HEMI_LIGHTS; i++) vbSky += 0.5 * (hemisphereLights[i].skyColor + hemisphereLights[i].groundColor);
#endif
  outgoingLight += vbBounceOn * vegbake_leaf_bounce(material.diffuseColor, vbTau, vbB.x, vbB.y, vbSun, vbSky);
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

/** Whether a geometry carries the curve offsets (_VEGBAKE_WIND_CURVE_X/Y/Z). */
function hasCurve(geom) {
  return ['x', 'y', 'z'].every((c) => !!geom.getAttribute(`_vegbake_wind_curve_${c}`));
}

function invertHL2(leaf) {
  // the file stores code = c * scale + bias: the shader wants c = texel * s + b
  const scale = leaf.hl2Scale || [1, 1, 1], bias = leaf.hl2Bias || [0, 0, 0];
  return { s: scale.map((x) => 1 / (x || 1)), b: bias.map((x, i) => -x / (scale[i] || 1)) };
}

/**
 * Install vegbake's wind (and the leaves' HL2 translucency) on a GLTFLoader result.
 * @param {object} gltf  GLTFLoader's result (needs gltf.parser)
 * @param {object} [options]  {translucency: true, bounce: true}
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
  if (!p.levelLength) throw new Error('vegbake-three: VEGBAKE_wind.parameters has no levelLength (rebuild the glb with this vegbake)');
  const dir = new THREE.Vector3(...p.windDirection).normalize();
  const space = new THREE.Matrix4();
  if (ext.windSpace) space.fromArray(ext.windSpace);
  const uniforms = {
    vb_branches: { value: branches }, vb_branch_width: { value: layout.width },
    vb_noise: { value: noise },
    vb_counts: { value: new Uint32Array([ext.levels, size, 0, 0]) },
    vb_dir_strength: { value: new THREE.Vector4(dir.x, dir.y, dir.z, p.strength) },
    vb_amplitude: { value: new THREE.Vector4(...p.amplitude) },
    vb_clock: { value: new THREE.Vector4(0, 0, 0, 0) },
    vb_clock_prev: { value: new THREE.Vector4(0, 0, 0, 0) },
    vb_bend: { value: new THREE.Vector4(...p.bend) },
    vb_leaf: { value: new THREE.Vector4(p.push, p.leafTurn, p.gust, p.flutter) },
    vb_rates: { value: new THREE.Vector4(0, 0, p.gustScale, 0) },
    vb_rates_prev: { value: new THREE.Vector4(0, 0, p.gustScale, 0) },
    vb_level_length: { value: new THREE.Vector4(...p.levelLength) },
    vbWindSpace: { value: space }, vbWindSpaceInv: { value: space.clone().invert() },
  };
  const period = p.period || 3600;
  const meshes = [];
  const patches = [];
  gltf.scene.traverse((obj) => {
    if (!obj.isMesh || !obj.geometry.getAttribute('_vegbake_wind_rows')) return;
    meshes.push(obj);
  });
  for (const mesh of meshes) {
    const leaves = !!mesh.geometry.getAttribute('_vegbake_leaf_pivot');
    const curve = hasCurve(mesh.geometry);
    const rowsAttr = mesh.geometry.getAttribute('_vegbake_wind_rows');
    if (!(rowsAttr.array instanceof Float32Array)) {
      // --compact rows: 16-bit codes, 65535 = none; the shader wants FLOAT with -1 = none
      const f = new Float32Array(rowsAttr.count * 4);
      for (let i = 0; i < f.length; i++) f[i] = rowsAttr.array[i] === 65535 ? -1 : rowsAttr.array[i];
      mesh.geometry.setAttribute('_vegbake_wind_rows', new THREE.BufferAttribute(f, 4));
    }
    if (curve && ext.curveScale) {
      // --compact curve offsets: normalised SHORT of C / curveScale (per level); the shader
      // wants metres (a FLOAT file, or one glTF-Transform quantised, holds metres already)
      const scale = ext.curveScale;
      for (const c of ['x', 'y', 'z']) {
        const name = `_vegbake_wind_curve_${c}`;
        const attr = mesh.geometry.getAttribute(name);
        const f = toFloat32(attr);
        for (let i = 0; i < f.length; i++) f[i] *= scale[i % 4];
        mesh.geometry.setAttribute(name, new THREE.BufferAttribute(f, 4));
      }
    }
    // the wind moves vertices up to maxDisplacement: keep the mesh out of frustum culling's way
    if (ext.maxDisplacement !== undefined) {
      mesh.geometry.computeBoundingSphere();
      const md = Array.isArray(ext.maxDisplacement) ? Math.max(...ext.maxDisplacement)
        : typeof ext.maxDisplacement === 'object' ? Math.max(...Object.values(ext.maxDisplacement).flat().filter(Number.isFinite))
          : ext.maxDisplacement;
      if (Number.isFinite(md)) mesh.geometry.boundingSphere.radius += md / Math.max(space.getMaxScaleOnAxis(), 1e-12);
    } else {
      mesh.frustumCulled = false;
    }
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
    const bounce = leaves && !!mesh.geometry.getAttribute('_vegbake_bounce') && options.bounce !== false;
    if (bounce) local.vbBounceOn = { value: 1 };
    const material = mesh.material.clone();
    material.onBeforeCompile = (shader) => {
      Object.assign(shader.uniforms, uniforms, local);
      if (leaves) shader.defines = { ...(shader.defines || {}), VEGBAKE_LEAVES: '' };
      if (curve) shader.defines = { ...(shader.defines || {}), VEGBAKE_CURVE: '' };
      if (bounce) shader.defines = { ...(shader.defines || {}), VEGBAKE_BOUNCE: '' };
      if (hl2) shader.defines = { ...(shader.defines || {}), VEGBAKE_HL2: '' };
      shader.vertexShader = shader.vertexShader
        .replace('#include <common>', `#include <common>\n${ATTRS}\n${WIND_GLSL}`)
        .replace('#include <beginnormal_vertex>', `#include <beginnormal_vertex>
  vec3 vbPos, vbNrm, vbTan;
#ifdef USE_TANGENT
  vec3 vbTan0 = objectTangent;
#else
  vec3 vbTan0 = vec3(1.0, 0.0, 0.0);
#endif
#ifdef VEGBAKE_LEAVES
  vbAnimate(position, objectNormal, vbTan0, _vegbake_wind_weights, _vegbake_wind_rows, VB_CURVE, _vegbake_leaf_pivot, true, vbPos, vbNrm, vbTan);
  objectNormal = vbNrm;
  #ifdef USE_TANGENT
  objectTangent = vbTan;
  #endif
  vbViewNormal = normalize(normalMatrix * vbNrm);
  #ifdef USE_TANGENT
  vbViewTangent = vec4(normalize((modelViewMatrix * vec4(vbTan, 0.0)).xyz), tangent.w);
  #else
  vbViewTangent = vec4(normalize((modelViewMatrix * vec4(vbTan, 0.0)).xyz), 1.0);
  #endif
#else
  vbAnimate(position, objectNormal, vbTan0, _vegbake_wind_weights, _vegbake_wind_rows, VB_CURVE, vec4(0.0), false, vbPos, vbNrm, vbTan);
#endif`)
        .replace('#include <begin_vertex>', `#include <begin_vertex>
  transformed = vbPos;
#ifdef VEGBAKE_BOUNCE
  vbBounce = _vegbake_bounce.xy;
#endif`);
      if (hl2 || bounce) {
        shader.fragmentShader = shader.fragmentShader
          .replace('#include <common>', `#include <common>\n${hl2 ? LEAF_FRAGMENT : ''}\n${LEAF_BOUNCE_FRAGMENT}`)
          .replace('#include <opaque_fragment>', `${hl2 ? LEAF_LIGHT : ''}\n${LEAF_BOUNCE}\n#include <opaque_fragment>`);
      }
    };
    material.customProgramCacheKey = () => `vegbake-${leaves ? 'leaves' : 'bark'}-${hl2 ? 'hl2' : ''}-${curve ? 'curve' : ''}-${bounce ? 'bounce' : ''}`;
    mesh.material = material;
    patches.push({ mesh, leaves, material, local });
  }
  const wind = new VegbakeWind(uniforms, patches, ext, period);
  wind.setTime(0);
  return wind;
}

/** The controller returned by installVegbake. */
export class VegbakeWind {
  constructor(uniforms, patches, ext, period) {
    this.uniforms = uniforms;
    this.meshes = patches;
    this.extension = ext;
    this.period = period;
    this.time = 0;
  }

  /**
   * Time in seconds. As docs/wind.md says, the host (here, in JS doubles) wraps it to
   * [0, period) and hands the shader each noise phase modulo one tile: fract(t_w f_k) per
   * level, fract(t_w f_flutter), fract(t_w v_gust / L_gust).
   */
  setTime(t) {
    const u = this.uniforms;
    u.vb_clock_prev.value.copy(u.vb_clock.value);
    u.vb_rates_prev.value.copy(u.vb_rates.value);
    this.time = t;
    const p = this.extension.parameters;
    const tw = ((t % this.period) + this.period) % this.period;
    const fract = (x) => x - Math.floor(x);
    u.vb_clock.value.set(...p.speed.map((f) => fract(tw * f)));
    u.vb_rates.value.set(fract(tw * p.flutterSpeed), fract(tw * p.gustSpeed / p.gustScale), p.gustScale, tw);
  }

  /** Strength multiplier (the file's default is `parameters.strength`). */
  setStrength(s) { this.uniforms.vb_dir_strength.value.w = s; }

  /** Wind azimuth in degrees about +Y (0 blows along +X, 90 along -Z), as vegbake's config. */
  setDirection(deg) {
    const a = deg * Math.PI / 180;
    const v = this.uniforms.vb_dir_strength.value;
    v.x = Math.cos(a); v.y = 0; v.z = -Math.sin(a);
  }

  setTranslucency(on) {
    for (const m of this.meshes) if (m.local.vbTranslucencyOn) m.local.vbTranslucencyOn.value = on ? 1 : 0;
  }

  /** Light scattered between leaves (`_VEGBAKE_BOUNCE`; on where the file has it). */
  setBounce(on) {
    for (const m of this.meshes) if (m.local.vbBounceOn) m.local.vbBounceOn.value = on ? 1 : 0;
  }

  /**
   * Animated positions (POSITION's space) of every vertex of each wind mesh at time t, read
   * back from the GPU through an RGBA32F render target (one point per vertex).
   * @returns {{name: string, positions: Float32Array}[]}
   */
  windPositions(renderer, t) {
    const out = [];
    const old = this.time;
    this.setTime(t);
    for (const { mesh, leaves } of this.meshes) {
      const geom = mesh.geometry;
      const n = geom.getAttribute('position').count;
      const w = Math.min(n, 1024), h = Math.ceil(n / w);
      const g = new THREE.BufferGeometry();
      for (const name of ['position', 'normal', '_vegbake_wind_weights', '_vegbake_wind_rows', '_vegbake_leaf_pivot',
        '_vegbake_wind_curve_x', '_vegbake_wind_curve_y', '_vegbake_wind_curve_z']) {
        if (geom.getAttribute(name)) g.setAttribute(name, geom.getAttribute(name));
      }
      const mat = new THREE.ShaderMaterial({
        uniforms: this.uniforms,
        defines: { VB_W: w, VB_H: h, ...(leaves ? { VEGBAKE_LEAVES: '' } : {}),
          ...(hasCurve(geom) ? { VEGBAKE_CURVE: '' } : {}) },
        vertexShader: `${ATTRS.replace(/varying[^\n]*\n/g, '')}\n${WIND_GLSL}
out vec3 vbOut;
void main() {
  int i = gl_VertexID;
  vec2 px = vec2(float(i % VB_W) + 0.5, float(i / VB_W) + 0.5) / vec2(VB_W, VB_H);
  gl_Position = vec4(px * 2.0 - 1.0, 0.0, 1.0);
  gl_PointSize = 1.0;
  vec3 n, tg;
#ifdef VEGBAKE_LEAVES
  vbAnimate(position, normal, vec3(1.0, 0.0, 0.0), _vegbake_wind_weights, _vegbake_wind_rows, VB_CURVE, _vegbake_leaf_pivot, true, vbOut, n, tg);
#else
  vbAnimate(position, normal, vec3(1.0, 0.0, 0.0), _vegbake_wind_weights, _vegbake_wind_rows, VB_CURVE, vec4(0.0), false, vbOut, n, tg);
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

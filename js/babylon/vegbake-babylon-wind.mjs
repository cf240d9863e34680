// vegbake's wind evaluated by Babylon.js (WebGL2) from a glb loaded with
// js/babylon/vegbake-babylon.js: the GLSL ES 3.00 wind that `vegbake shaders js/three --target
// webgl` generates from vegbake/shaders/source/wind.vsl (the chunk three.js uses), compiled by
// Babylon as a ShaderMaterial, the branch table and noise as RGBA32F RawTextures read with
// texelFetch, every clock computed here in doubles.
//
//   import { windPositions } from './js/babylon/vegbake-babylon-wind.mjs';
//   const p = await windPositions(scene, mesh, { t: 0.75, strength: 2, direction: 30 });
//
// windPositions renders the mesh as one point per vertex into a float render target and reads
// the animated positions back (glTF space, metres): what tests/test_babylon.py compares with
// the numpy oracle. installVegbakeWind(scene, meshes) puts the same wind into the glTF's own
// PBR materials (a material plugin) so the lit tree sways (docs/engines.md, "Babylon.js").
import WIND_CHUNK from '../three/vegbake-wind.glsl.js';

const BABYLON = globalThis.BABYLON;
const WIDTH = 256;   // readback target width (vertices per row)

const VERTEX = (chunk) => `precision highp float;
precision highp int;
attribute vec3 position;
attribute vec3 normal;
attribute vec4 tangent;
attribute vec4 _VEGBAKE_WIND_WEIGHTS;
attribute vec4 _VEGBAKE_WIND_ROWS;
#ifdef VB_CURVE_ATTRIBUTES
attribute vec4 _VEGBAKE_WIND_CURVE_X;
attribute vec4 _VEGBAKE_WIND_CURVE_Y;
attribute vec4 _VEGBAKE_WIND_CURVE_Z;
#endif
#ifdef VB_LEAVES
attribute vec4 _VEGBAKE_LEAF_PIVOT;
#endif
uniform vec2 vbTarget;
varying vec3 vbPosition;
${chunk}
void main() {
#ifdef VB_CURVE_ATTRIBUTES
  mat3x4 curve = mat3x4(_VEGBAKE_WIND_CURVE_X, _VEGBAKE_WIND_CURVE_Y, _VEGBAKE_WIND_CURVE_Z);
#else
  mat3x4 curve = mat3x4(0.0);
#endif
  WindClock c = wind_clock_now();
  vec3 d = wind_bend(_VEGBAKE_WIND_WEIGHTS, _VEGBAKE_WIND_ROWS, curve, c);
  vec3 p = position + d;
#ifdef VB_LEAVES
  WindLeaf l = wind_leaf_at(position, normalize(normal), normalize(tangent.xyz), _VEGBAKE_LEAF_PIVOT, d, c);
  p = l.position;
#endif
  int w = int(vbTarget.x);
  vec2 texel = vec2(float(gl_VertexID - w * (gl_VertexID / w)), float(gl_VertexID / w)) + 0.5;
  gl_Position = vec4(texel / vbTarget * 2.0 - 1.0, 0.0, 1.0);
  gl_PointSize = 1.0;
  vbPosition = p;
}
`;

const FRAGMENT = `precision highp float;
varying vec3 vbPosition;
void main() {
  gl_FragColor = vec4(vbPosition, 1.0);
}
`;

const fract = (x) => x - Math.floor(x);

/** The uniforms of docs/wind.md's WindParams at time t (clocks in doubles), as three.js sets them. */
export function windUniforms(wind, { t = 0, strength, direction } = {}) {
  const p = wind.parameters;
  const s = strength === undefined ? p.strength : strength;
  let dir = p.windDirection;
  if (direction !== undefined) {
    const a = direction * Math.PI / 180;
    dir = [Math.cos(a), 0, -Math.sin(a)];
  }
  const period = p.period || 3600;
  const tw = ((t % period) + period) % period;
  const clock = p.speed.map((f) => fract(tw * f));
  const rates = [fract(tw * p.flutterSpeed), fract(tw * p.gustSpeed / p.gustScale), p.gustScale, tw];
  return {
    vb_dir_strength: [...dir, s], vb_amplitude: p.amplitude, vb_clock: clock, vb_bend: p.bend,
    vb_leaf: [p.push, p.leafTurn, p.gust, p.flutter], vb_rates: rates,
    vb_level_length: p.levelLength, vb_clock_prev: clock, vb_rates_prev: rates,
    vb_counts: [wind.levels, wind.noiseTexture.size, 0, 0],
  };
}

function floatTexture(scene, data, w, h) {
  return new BABYLON.RawTexture(data, w, h, BABYLON.Constants.TEXTUREFORMAT_RGBA, scene, false, false,
    BABYLON.Constants.TEXTURE_NEAREST_SAMPLINGMODE, BABYLON.Constants.TEXTURETYPE_FLOAT);
}

/**
 * Animated positions of every vertex of `mesh` (a wind primitive loaded with
 * vegbake-babylon.js), read back from the GPU.
 * @returns {Promise<Float32Array>} x, y, z per vertex, glTF space
 */
export async function windPositions(scene, mesh, options = {}) {
  const vb = mesh.metadata && mesh.metadata.vegbake;
  if (!vb || !vb.noise) throw new Error('vegbake-babylon-wind: the mesh has no vegbake wind data (load the glb with vegbake-babylon.js; a --compact file has no float noise)');
  const wind = vb.wind;
  const layout = wind.branchTableLayout || { width: vb.branchTable.length / 4, height: 1 };
  const n = mesh.getTotalVertices();
  const rows = Math.ceil(n / WIDTH);
  const kinds = mesh.getVerticesDataKinds();
  const defines = [];
  if (kinds.includes('_VEGBAKE_WIND_CURVE_X')) defines.push('#define VB_CURVE_ATTRIBUTES');
  if (vb.leaves) defines.push('#define VB_LEAVES');
  const attributes = ['position', 'normal', 'tangent', '_VEGBAKE_WIND_WEIGHTS', '_VEGBAKE_WIND_ROWS',
    ...(kinds.includes('_VEGBAKE_WIND_CURVE_X') ? ['_VEGBAKE_WIND_CURVE_X', '_VEGBAKE_WIND_CURVE_Y', '_VEGBAKE_WIND_CURVE_Z'] : []),
    ...(vb.leaves ? ['_VEGBAKE_LEAF_PIVOT'] : [])];
  const u = windUniforms(wind, options);
  const vec4s = ['vb_dir_strength', 'vb_amplitude', 'vb_clock', 'vb_bend', 'vb_leaf', 'vb_rates',
    'vb_level_length', 'vb_clock_prev', 'vb_rates_prev'];
  const name = `vegbakeWind${mesh.uniqueId}`;
  BABYLON.Effect.ShadersStore[`${name}VertexShader`] = VERTEX(WIND_CHUNK);
  BABYLON.Effect.ShadersStore[`${name}FragmentShader`] = FRAGMENT;
  const material = new BABYLON.ShaderMaterial(name, scene, name, {
    attributes, uniforms: [...vec4s, 'vb_counts', 'vb_branch_width', 'vbTarget'],
    samplers: ['vb_branches', 'vb_noise'], defines, needAlphaBlending: false,
  });
  material.pointsCloud = true;
  material.backFaceCulling = false;
  for (const k of vec4s) material.setVector4(k, new BABYLON.Vector4(...u[k]));
  material.setInt('vb_branch_width', layout.width);
  material.setVector2('vbTarget', new BABYLON.Vector2(WIDTH, rows));
  const branches = floatTexture(scene, vb.branchTable, layout.width, layout.height);
  const noise = floatTexture(scene, vb.noise, wind.noiseTexture.size, wind.noiseTexture.size);
  material.setTexture('vb_branches', branches);
  material.setTexture('vb_noise', noise);
  material.onBindObservable.add(() => {
    material.getEffect().setUInt4('vb_counts', ...u.vb_counts);
  });
  const target = new BABYLON.RenderTargetTexture(`${name}Target`, { width: WIDTH, height: rows }, scene,
    false, true, BABYLON.Constants.TEXTURETYPE_FLOAT, false, BABYLON.Constants.TEXTURE_NEAREST_SAMPLINGMODE,
    true, false, false, BABYLON.Constants.TEXTUREFORMAT_RGBA);
  target.clearColor = new BABYLON.Color4(0, 0, 0, 0);
  target.renderList = [mesh];
  target.setMaterialForRendering(mesh, material);
  mesh.alwaysSelectAsActiveMesh = true;
  await new Promise((resolve, reject) => {
    const t0 = performance.now();
    const wait = () => material.isReady(mesh) ? resolve()
      : performance.now() - t0 > 60000 ? reject(new Error('vegbake-babylon-wind: the shader did not compile'))
      : setTimeout(wait, 20);
    wait();
  });
  target.render();
  const px = await target.readPixels();
  const out = new Float32Array(3 * n);
  for (let i = 0; i < n; i++) for (let c = 0; c < 3; c++) out[3 * i + c] = px[4 * i + c];
  target.dispose();
  material.dispose();
  branches.dispose();
  noise.dispose();
  return out;
}

// ---------------------------------------------------------------------------------------------
// The wind in Babylon's own lit materials: a MaterialPluginBase that adds the same chunk to the
// vertex stage of the glTF's PBRMaterials (positionUpdated / normalUpdated), its uniforms in the
// material's uniform buffer, the two tables as samplers.

const VEC4S = ['vb_dir_strength', 'vb_amplitude', 'vb_clock', 'vb_bend', 'vb_leaf', 'vb_rates',
  'vb_level_length', 'vb_clock_prev', 'vb_rates_prev'];

/** The chunk with its plain uniforms taken out (they live in Babylon's Material UBO). */
function pluginChunk() {
  return WIND_CHUNK
    .replace(/^uniform vec4 (vb_\w+);.*$/gm, '')
    .replace(/^uniform uvec4 vb_counts;.*$/gm, '#define vb_counts uvec4(vbCounts)')
    .replace(/^uniform int vb_branch_width;.*$/gm, '#define vb_branch_width int(vbCounts.z)');
}

const PLUGIN_ATTRIBUTES = `
attribute vec4 _VEGBAKE_WIND_WEIGHTS;
attribute vec4 _VEGBAKE_WIND_ROWS;
#ifdef VB_CURVE_ATTRIBUTES
attribute vec4 _VEGBAKE_WIND_CURVE_X;
attribute vec4 _VEGBAKE_WIND_CURVE_Y;
attribute vec4 _VEGBAKE_WIND_CURVE_Z;
#endif
#ifdef VB_LEAVES
attribute vec4 _VEGBAKE_LEAF_PIVOT;
#endif
`;

const PLUGIN_UPDATE = `
#ifdef VEGBAKE_WIND
{
#ifdef VB_CURVE_ATTRIBUTES
  mat3x4 vbCurve = mat3x4(_VEGBAKE_WIND_CURVE_X, _VEGBAKE_WIND_CURVE_Y, _VEGBAKE_WIND_CURVE_Z);
#else
  mat3x4 vbCurve = mat3x4(0.0);
#endif
  WindClock vbc = wind_clock_now();
  vec3 vbd = wind_bend(_VEGBAKE_WIND_WEIGHTS, _VEGBAKE_WIND_ROWS, vbCurve, vbc);
#if defined(VB_LEAVES) && defined(NORMAL)
  WindLeaf vbl = wind_leaf_at(positionUpdated, normalUpdated, vec3(1.0, 0.0, 0.0), _VEGBAKE_LEAF_PIVOT, vbd, vbc);
  positionUpdated = vbl.position;
  normalUpdated = vbl.normal;
#else
  positionUpdated = positionUpdated + vbd;
#endif
}
#endif
`;

class VegbakeWindPlugin extends BABYLON.MaterialPluginBase {
  constructor(material, state) {
    super(material, 'VegbakeWind', 300, { VEGBAKE_WIND: false, VB_LEAVES: false, VB_CURVE_ATTRIBUTES: false });
    this._state = state;
    this._enable(true);
  }

  getClassName() { return 'VegbakeWindPlugin'; }

  prepareDefines(defines, scene, mesh) {
    const vb = mesh.metadata && mesh.metadata.vegbake;
    defines.VEGBAKE_WIND = !!vb;
    defines.VB_LEAVES = !!(vb && vb.leaves);
    defines.VB_CURVE_ATTRIBUTES = !!(vb && mesh.isVerticesDataPresent('_VEGBAKE_WIND_CURVE_X'));
  }

  getAttributes(attributes, scene, mesh) {
    const vb = mesh.metadata && mesh.metadata.vegbake;
    if (!vb) return;
    attributes.push('_VEGBAKE_WIND_WEIGHTS', '_VEGBAKE_WIND_ROWS');
    if (mesh.isVerticesDataPresent('_VEGBAKE_WIND_CURVE_X')) {
      attributes.push('_VEGBAKE_WIND_CURVE_X', '_VEGBAKE_WIND_CURVE_Y', '_VEGBAKE_WIND_CURVE_Z');
    }
    if (vb.leaves) attributes.push('_VEGBAKE_LEAF_PIVOT');
  }

  getSamplers(samplers) { samplers.push('vb_branches', 'vb_noise'); }

  getUniforms() {
    const ubo = [...VEC4S.map((name) => ({ name, size: 4, type: 'vec4' })), { name: 'vbCounts', size: 4, type: 'vec4' }];
    const decl = ubo.map((u) => `uniform vec4 ${u.name};`).join('\n');
    return { ubo, vertex: decl, fragment: '' };
  }

  bindForSubMesh(uniformBuffer) {
    const u = this._state.uniforms;
    for (const k of VEC4S) uniformBuffer.updateVector4(k, new BABYLON.Vector4(...u[k]));
    uniformBuffer.updateFloat4('vbCounts', u.vb_counts[0], u.vb_counts[1], this._state.branchWidth, 0);
    uniformBuffer.setTexture('vb_branches', this._state.branches);
    uniformBuffer.setTexture('vb_noise', this._state.noise);
  }

  getCustomCode(shaderType) {
    if (shaderType !== 'vertex') return null;
    return {
      CUSTOM_VERTEX_DEFINITIONS: `#ifdef VEGBAKE_WIND\n${PLUGIN_ATTRIBUTES}\n${pluginChunk()}\n#endif\n`,
      CUSTOM_VERTEX_UPDATE_POSITION: PLUGIN_UPDATE,
    };
  }
}

/**
 * Sway the wind meshes of a glb loaded with vegbake-babylon.js in their own (PBR) materials.
 * @param {BABYLON.Scene} scene
 * @param {BABYLON.AbstractMesh[]} meshes  e.g. the ImportMeshAsync result's meshes
 * @returns the controller: setTime(t), setStrength(s), setDirection(degrees), dispose()
 */
export function installVegbakeWind(scene, meshes) {
  const wind = meshes.map((m) => m.metadata && m.metadata.vegbake).find((v) => v && v.noise);
  if (!wind) throw new Error('vegbake-babylon-wind: no wind data on these meshes (load the glb with vegbake-babylon.js; a --compact file has no float noise)');
  const layout = wind.wind.branchTableLayout || { width: wind.branchTable.length / 4, height: 1 };
  const options = { t: 0 };
  const state = {
    branches: floatTexture(scene, wind.branchTable, layout.width, layout.height),
    noise: floatTexture(scene, wind.noise, wind.wind.noiseTexture.size, wind.wind.noiseTexture.size),
    branchWidth: layout.width, uniforms: windUniforms(wind.wind, options),
  };
  const plugins = [];
  for (const m of meshes) {
    if (!(m.metadata && m.metadata.vegbake) || !m.material) continue;
    if (!m.material.pluginManager || !m.material.pluginManager.getPlugin('VegbakeWind')) {
      plugins.push(new VegbakeWindPlugin(m.material, state));
    }
    m.alwaysSelectAsActiveMesh = true;   // the sway leaves the rest bounds: never cull it
  }
  const update = () => { state.uniforms = windUniforms(wind.wind, options); };
  return {
    setTime(t) { options.t = t; update(); },
    setStrength(s) { options.strength = s; update(); },
    setDirection(degrees) { options.direction = degrees; update(); },
    dispose() { for (const p of plugins) p.dispose(); state.branches.dispose(); state.noise.dispose(); },
  };
}

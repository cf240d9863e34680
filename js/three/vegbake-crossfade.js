// Dithered LOD cross-fade for three.js (docs/lod.md "Transitions"), as vegbake's viewer
// does it (vegbake/viewer/crossfade.py, shaders/wgsl/lod_fade.wgsl) and as Unity's LOD
// cross-fade / Unreal's dithered LOD transition: over a band of screen heights about each
// switch height both levels of a THREE.LOD are drawn, and a share of the pixels that grows
// across the band (a 4 x 4 Bayer pattern) shows the coarser level instead of the finer one,
// so no switch pops within one frame.
//
//   import { CrossFade } from './js/three/vegbake-crossfade.js';
//   const fade = new CrossFade(lod, switchHeightsPx, treeHeight);   // after installVegbake
//   renderer.setAnimationLoop(() => { lod.update(camera); fade.update(camera, innerHeight); ... });

import * as THREE from 'three';

/** Half width of the band, as a share of the switch height (the viewer's BAND). */
export const BAND = 0.15;

const FADE_GLSL = /* glsl */ `
uniform vec3 vbFade;   // x share handed over, y 1 on the coarser level, z 1 while fading
bool vbLodKeep(vec3 fade) {
  if (fade.z < 0.5) return true;
  ivec2 p = ivec2(gl_FragCoord.xy) % 4;
  int m[16] = int[16](0, 8, 2, 10, 12, 4, 14, 6, 3, 11, 1, 9, 15, 7, 13, 5);
  float t = (float(m[p.y * 4 + p.x]) + 0.5) / 16.0;
  return (t < fade.x) == (fade.y > 0.5);
}
`;

/** Let ``material`` drop the pixels of the other level (its vbFade uniform); keeps any
 *  onBeforeCompile already there (installVegbake's wind). Returns the uniform. */
const PATCHED = new WeakMap();

export function patchFade(material) {
  if (PATCHED.has(material)) return PATCHED.get(material);
  const fade = { value: new THREE.Vector3(0, 0, 0) };
  const before = material.onBeforeCompile;
  material.onBeforeCompile = (shader, renderer) => {
    if (before) before.call(material, shader, renderer);
    shader.uniforms.vbFade = fade;
    shader.fragmentShader = shader.fragmentShader
      .replace('#include <common>', `#include <common>\n${FADE_GLSL}`)
      .replace('#include <clipping_planes_fragment>',
        '#include <clipping_planes_fragment>\n  if (!vbLodKeep(vbFade)) discard;');
  };
  const key = material.customProgramCacheKey;
  material.customProgramCacheKey = () => `${key ? key.call(material) : ''}-vbfade`;
  PATCHED.set(material, fade);
  material.needsUpdate = true;
  return fade;
}

/** The cross-fade at a tree height of ``pixels`` (the viewer's fade_state):
 *  {finer, coarser, share} or null outside every band. */
export function fadeState(heights, pixels, band = BAND) {
  for (let k = 1; k < heights.length; k++) {
    const lo = (1 - band) * heights[k], hi = (1 + band) * heights[k];
    if (pixels > lo && pixels < hi) return { finer: k - 1, coarser: k, share: (hi - pixels) / (hi - lo) };
  }
  return null;
}

/** Cross-fades the levels of a THREE.LOD whose level k is drawn while the tree is at most
 *  ``heights[k]`` pixels tall (``extras.vegbake_lod.levels[k].switchHeightPx``). */
export class CrossFade {
  constructor(lod, heights, treeHeight, { band = BAND, centre = null } = {}) {
    this.lod = lod;
    this.centre = centre;   // the tree's centre (world), else the LOD's position
    this.heights = heights;
    this.treeHeight = treeHeight;
    this.band = band;
    this.state = null;
    const seen = new Set();
    this.uniforms = lod.levels.map((level) => {
      const list = [];
      level.object.traverse((o) => {
        if (!o.isMesh) return;
        // levels share the file's materials: each level needs its own fade
        if (seen.has(o.material)) o.material = o.material.clone();
        seen.add(o.material);
        list.push(patchFade(o.material));
      });
      return list;
    });
  }

  /** Tree height on screen (pixels) seen by ``camera`` in a viewport ``viewportHeight`` tall. */
  pixels(camera, viewportHeight) {
    const p = new THREE.Vector3();
    if (this.centre) p.copy(this.centre); else this.lod.getWorldPosition(p);
    const d = camera.position.distanceTo(p);
    return this.treeHeight * viewportHeight / (2 * d * Math.tan(THREE.MathUtils.degToRad(camera.fov) / 2));
  }

  /** After lod.update(camera): inside a band, both levels visible with complementary pixels.
   *  ``share`` overrides the share (tests); ``on`` false draws THREE.LOD's one level. */
  update(camera, viewportHeight, share = null, on = true) {
    let s = on ? fadeState(this.heights, this.pixels(camera, viewportHeight), this.band) : null;
    if (s && share !== null) s = { ...s, share };
    this.state = s;
    this.lod.levels.forEach((level, k) => {
      let fade = [0, 0, 0];
      if (s && (k === s.finer || k === s.coarser)) {
        level.object.visible = true;
        fade = [s.share, k === s.coarser ? 1 : 0, 1];
      } else if (s) {
        level.object.visible = false;
      }
      for (const u of this.uniforms[k]) u.value.set(...fade);
    });
    return s;
  }
}

/*
 * vegbake's custom vertex attributes through Babylon.js's glTF loader (babylonjs 9).
 *
 * Babylon's glTF 2.0 loader reads only the standard attributes (POSITION, NORMAL, TANGENT,
 * TEXCOORD_n, COLOR_0, JOINTS_n, WEIGHTS_n) and drops vegbake's `_VEGBAKE_*` attributes
 * (measured with babylonjs 9.28: docs/engines.md, "Babylon.js"). This loader extension,
 * enabled for files that use `VEGBAKE_wind`, lets Babylon load a primitive as usual and then
 * adds every `_VEGBAKE_*` attribute of it as a vertex buffer of the same name (float, the
 * accessor's width, normalised integers decoded by Babylon's own accessor reader), so a
 * ShaderMaterial or a material plugin can read the wind data with `attribute vec4
 * _VEGBAKE_WIND_ROWS;`. The root extension's JSON stays at `loader.gltf.extensions.VEGBAKE_wind`.
 *
 *   Browser: <script src="babylon.js"></script><script src="babylonjs.loaders.js"></script>
 *            <script src="js/babylon/vegbake-babylon.js"></script>  (registers itself)
 *   Node:    const BABYLON = require('babylonjs'); require('babylonjs-loaders');
 *            require('./js/babylon/vegbake-babylon.js');
 *
 * It does not animate the tree: Babylon has no port of vegbake's wind shader (not provided).
 */
(function (root, factory) {
  if (typeof module === 'object' && module.exports) {
    module.exports = factory(require('babylonjs'), require('babylonjs-loaders'));
  } else {
    root.vegbakeBabylon = factory(root.BABYLON, root.BABYLON);
  }
})(typeof self !== 'undefined' ? self : this, function (BABYLON, LOADERS) {
  'use strict';
  const NAME = 'VEGBAKE_wind';
  const WIDTH = { SCALAR: 1, VEC2: 2, VEC3: 3, VEC4: 4 };

  class VegbakeWindLoaderExtension {
    constructor(loader) {
      this.name = NAME;
      this.enabled = loader.isExtensionUsed(NAME);
      this._loader = loader;
      this._inner = false;
    }

    dispose() {
      this._loader = null;
    }

    /** Babylon's own vertex data, then every `_VEGBAKE_*` attribute as a vertex buffer. */
    _loadVertexDataAsync(context, primitive, babylonMesh) {
      if (this._inner) return null;      // the default loader calls the extensions first
      const custom = Object.keys(primitive.attributes || {}).filter((n) => n.startsWith('_VEGBAKE_'));
      if (custom.length === 0) return null;
      const loader = this._loader;
      this._inner = true;
      let base;
      try {
        base = loader._loadVertexDataAsync(context, primitive, babylonMesh);
      } finally {
        this._inner = false;
      }
      return base.then(async (geometry) => {
        for (const name of custom) {
          const index = primitive.attributes[name];
          const accessor = loader.gltf.accessors[index];
          const data = await loader._loadFloatAccessorAsync(`/accessors/${index}`, accessor);
          geometry.setVerticesData(name, data, false, WIDTH[accessor.type]);
        }
        return geometry;
      });
    }
  }

  function register() {
    const G = (LOADERS && LOADERS.GLTF2) || BABYLON.GLTF2;
    if (G.registerGLTFExtension) {
      G.unregisterGLTFExtension(NAME);
      G.registerGLTFExtension(NAME, true, (loader) => new VegbakeWindLoaderExtension(loader));
    } else {
      G.GLTFLoader.UnregisterExtension(NAME);
      G.GLTFLoader.RegisterExtension(NAME, (loader) => new VegbakeWindLoaderExtension(loader));
    }
  }

  register();
  return { NAME, VegbakeWindLoaderExtension, register };
});

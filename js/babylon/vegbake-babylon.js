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
 * _VEGBAKE_WIND_ROWS;`. Each wind mesh also gets `mesh.metadata.vegbake`: { wind (the root
 * extension's JSON), branchTable and noise (Float32Array RGBA texels of the `branchTable` and
 * `noiseTexture.values` accessors, exactly as stored), leaves (true for a leaf primitive) },
 * what js/babylon/vegbake-babylon-wind.mjs needs to evaluate the wind on the GPU.
 *
 *   Browser: <script src="babylon.js"></script><script src="babylonjs.loaders.js"></script>
 *            <script src="js/babylon/vegbake-babylon.js"></script>  (registers itself)
 *   Node:    const BABYLON = require('babylonjs'); require('babylonjs-loaders');
 *            require('./js/babylon/vegbake-babylon.js');
 *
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
      this._tables = null;
    }

    /** The branch table and noise accessors, read once per file. */
    _windTables() {
      if (!this._tables) {
        const loader = this._loader;
        const ext = loader.gltf.extensions[NAME];
        const read = (index) => index === undefined ? Promise.resolve(null)
          : loader._loadFloatAccessorAsync(`/accessors/${index}`, loader.gltf.accessors[index]);
        this._tables = Promise.all([read(ext.branchTable), read((ext.noiseTexture || {}).values)])
          .then(([branchTable, noise]) => ({ wind: ext, branchTable, noise }));
      }
      return this._tables;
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
      const tables = this._windTables();
      return base.then(async (geometry) => {
        const windData = await tables;
        babylonMesh.metadata = Object.assign({}, babylonMesh.metadata, {
          vegbake: Object.assign({ leaves: custom.includes('_VEGBAKE_LEAF_PIVOT') }, windData),
        });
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

// Load a glb with Babylon.js's own glTF loader on its NullEngine (headless, no GPU), with or
// without js/babylon/vegbake-babylon.js, and write what Babylon holds per mesh as JSON:
//   node load.cjs IN.glb OUT.json [--extension]
// tests/test_babylon.py compares it with vegbake's reader of the same file.
const fs = require('fs');
const path = require('path');
const BABYLON = require('babylonjs');
require('babylonjs-loaders');

async function main() {
  const [src, out, flag] = process.argv.slice(2);
  if (flag === '--extension') require(path.join(__dirname, '..', 'vegbake-babylon.js'));
  BABYLON.Logger.LogLevels = BABYLON.Logger.ErrorLogLevel;
  const engine = new BABYLON.NullEngine();
  const scene = new BABYLON.Scene(engine);
  const data = new Uint8Array(fs.readFileSync(src));
  const result = await BABYLON.SceneLoader.ImportMeshAsync('', '', data, scene, null, '.glb');
  const meshes = [];
  for (const m of result.meshes) {
    if (!m.getTotalVertices || m.getTotalVertices() === 0) continue;
    const kinds = m.getVerticesDataKinds();
    const attributes = {};
    for (const k of kinds) {
      const buf = m.getVertexBuffer(k);
      attributes[k] = { size: buf.getSize(), values: Array.from(m.getVerticesData(k)) };
    }
    meshes.push({ name: m.name, vertices: m.getTotalVertices(), material: m.material ? m.material.name : null,
                  kinds, attributes });
  }
  fs.writeFileSync(out, JSON.stringify({ babylon: BABYLON.Engine.Version, meshes }));
  engine.dispose();
}

main().catch((e) => { console.error(String(e && e.message || e)); process.exit(1); });

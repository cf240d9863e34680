// glTF-Transform CLI configuration that keeps vegbake's wind and leaf data:
//   npx gltf-transform <command> in.glb out.glb --config js/gltf-transform/gltf-transform.config.mjs
import { ALL_EXTENSIONS } from '@gltf-transform/extensions';
import { VEGBAKE_EXTENSIONS, registerVegbake } from './vegbake.mjs';

export default {
  extensions: [...ALL_EXTENSIONS, ...VEGBAKE_EXTENSIONS],
  // sync the leaf pivots with POSITION before each write (before meshopt encodes them)
  onProgramReady: async ({ io }) => { registerVegbake(io); },
};

// Validate glTF/GLB files with the Khronos validator; prints one JSON report per file.
// usage: node tools/gltf_validate.js FILE [FILE...]
const fs = require('fs');
const path = require('path');
const validator = require('gltf-validator');

async function validate(file) {
  const data = new Uint8Array(fs.readFileSync(file));
  const dir = path.dirname(file);
  const report = await validator.validateBytes(data, {
    uri: path.basename(file),
    maxIssues: 200,
    externalResourceFunction: (uri) => new Promise((resolve, reject) => {
      fs.readFile(path.join(dir, decodeURIComponent(uri)), (err, d) => err ? reject(err.toString()) : resolve(new Uint8Array(d)));
    }),
  });
  return { file, issues: report.issues };
}

(async () => {
  const out = [];
  for (const f of process.argv.slice(2)) out.push(await validate(f));
  console.log(JSON.stringify(out));
})().catch((e) => { console.error(String(e)); process.exit(3); });

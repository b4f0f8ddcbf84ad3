// Validates glTF/GLB files with the Khronos glTF-Validator and prints one JSON report per file.
// Usage: node validate_gltf.mjs FILE...   (gltf-validator resolved from NODE_PATH)
import { createRequire } from "node:module";
import { readFile } from "node:fs/promises";
import path from "node:path";

const require = createRequire(import.meta.url);
const validator = require("gltf-validator");

const reports = [];
for (const file of process.argv.slice(2)) {
  const data = new Uint8Array(await readFile(file));
  const report = await validator.validateBytes(data, {
    uri: path.basename(file),
    externalResourceFunction: (uri) =>
      readFile(path.join(path.dirname(file), decodeURIComponent(uri))).then((b) => new Uint8Array(b)),
  });
  reports.push({ file, issues: report.issues });
}
console.log(JSON.stringify(reports));

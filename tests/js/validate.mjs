// Khronos glTF validator over files given on the command line; prints one JSON array of
// reports on stdout. External resources resolve inside each asset's folder only.
// Usage: node validate.mjs FILE.glb [FILE.gltf ...]
import { readFile } from "node:fs/promises";
import { createRequire } from "node:module";
import path from "node:path";

const require = createRequire(import.meta.url);
const validator = require("gltf-validator");

async function validateFile(file) {
  const folder = path.resolve(path.dirname(file));
  const bytes = new Uint8Array(await readFile(file));
  return validator.validateBytes(bytes, {
    uri: path.basename(file),
    maxIssues: 1000,
    externalResourceFunction: async (uri) => {
      const target = path.resolve(folder, decodeURIComponent(uri));
      if (!target.startsWith(folder + path.sep)) throw new Error(`outside the folder: ${uri}`);
      return new Uint8Array(await readFile(target));
    },
  });
}

const reports = [];
for (const file of process.argv.slice(2)) {
  reports.push(await validateFile(file));
}
process.stdout.write(JSON.stringify(reports));

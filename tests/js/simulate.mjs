// Run assetjump/web/player.js simulatePath on the analysis block of a glTF/GLB, for the
// Python-vs-JavaScript equality tests (tests/test_web_player.py).
// Usage: node simulate.mjs JOB.json OUT.json
//   JOB: {"file": "a.glb", "cases": [{"seed": 0, "nFrames": 10000, "schedule": ..., ...}],
//         "files": [{"file": "b.glb", "cases": [...]}, ...], "pcg": [{"seed": "123", "n": 8}]}
//   OUT: {"cases": [{"sourceFrames": base64 int32, "weights": base64 float32, ...} or
//         {"error": "...", "name": ...}], "files": [[...cases of b.glb...], ...],
//         "pcg": [{"raw": [uint32, ...], "uniform": [...]}]}
import { readFileSync, writeFileSync } from "node:fs";
import { PCG32, simulatePath } from "../../assetjump/web/player.js";
import { analysisBlock } from "./glb_analysis.mjs";

const b64 = (a) => Buffer.from(a.buffer, a.byteOffset, a.byteLength).toString("base64");

const [jobPath, outPath] = process.argv.slice(2);
const job = JSON.parse(readFileSync(jobPath, "utf8"));
async function runCases(file, cases) {
  const extras = await analysisBlock(file);
  const results = [];
  for (const c of cases || []) {
    try {
      const t0 = performance.now();
      const r = simulatePath(extras, { ...c, weights: true });
      results.push({
        sourceFrames: b64(r.sourceFrames), weights: b64(r.weights), nComponents: r.nComponents,
        transitions: r.transitions, start: r.options.start, ms: performance.now() - t0,
      });
    } catch (err) {
      results.push({ error: String(err && err.message || err), name: err && err.name });
    }
  }
  return results;
}

const out = { cases: [], pcg: [], files: [] };
if (job.file) out.cases = await runCases(job.file, job.cases);
// several assets in one run: "files": [{"file": ..., "cases": [...]}]
for (const f of job.files || []) out.files.push(await runCases(f.file, f.cases));
for (const p of job.pcg || []) {
  const g = new PCG32(BigInt(p.seed));
  const vals = [];
  const uni = [];
  for (let i = 0; i < p.n; i++) vals.push(g.nextUint32());
  const g2 = new PCG32(BigInt(p.seed));
  for (let i = 0; i < p.n; i++) uni.push(g2.uniform());
  out.pcg.push({ raw: vals, uniform: uni });
}
writeFileSync(outPath, JSON.stringify(out));

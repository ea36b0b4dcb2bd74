"""Web player speed: the JavaScript walk (assetjump/web/player.js in Node) against
``aj.generate`` in this process, on the same analysis GLB and options.

Run by hand: ``python3 benchmarks/web_player.py [--frames 1000000] [--repeat 3]``.

Prints, per case, the best-of-``--repeat`` seconds of ``aj.generate(n_frames=N)`` and of
``simulatePath(extras, {nFrames: N})`` (timed inside Node: no start-up or JSON parsing),
the JS/Python ratio, the JS output frames per second and that rate over the asset's frame
rate (how many times faster than real-time playback the path is made). Also the JS PCG32
rate.
Uses the Fox asset from ../shared/data when present, else the synthetic multi-clip sheet.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import assetjump as aj
from assetjump.testing import synthetic

ROOT = Path(__file__).resolve().parents[1]
FOX = ROOT / ".." / "shared" / "data" / "gltf" / "Fox" / "Fox.glb"

NODE_SCRIPT = r"""
import { readFileSync } from "node:fs";
import { PCG32, simulatePath } from "%s";
const [file, casesJson, repeat] = process.argv.slice(2);
const raw = readFileSync(file);
const n = raw.readUInt32LE(12);
const ex = JSON.parse(raw.subarray(20, 20 + n).toString()).nodes
  .find((nd) => nd.extras && nd.extras.assetjump).extras.assetjump;
simulatePath(ex, { seed: 0, nFrames: 1000 });  // preparation and JIT warm-up
const out = [];
for (const c of JSON.parse(casesJson)) {
  simulatePath(ex, { ...c, nFrames: 1000 });   // tables of this case
  let best = Infinity;
  for (let r = 0; r < Number(repeat); r++) {
    const t = performance.now();
    simulatePath(ex, c);
    best = Math.min(best, (performance.now() - t) / 1000);
  }
  out.push(best);
}
const g = new PCG32(1);
let t = performance.now();
let s = 0;
for (let i = 0; i < 1e6; i++) s += g.uniform();
out.push((performance.now() - t) / 1000);
process.stdout.write(JSON.stringify(out));
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    node = shutil.which("node")
    if node is None:
        raise SystemExit("needs node")
    if FOX.is_file():
        an = aj.analyze(aj.read(FOX), n_components=8, n_velocity_components=4)
        sched = "Survey:300,Run:300,Walk:300,Survey"
    else:
        an = aj.analyze(synthetic.multi_clip(n_points=300))
        sched = "walk:300,run:300,idle:300,walk"
    n = args.frames
    cases = [("random, blend 3", {"seed": 1}),
             ("random, auto freeze", {"seed": 2, "blend": "auto", "blend_mode": "freeze"}),
             ("schedule", {"seed": 3, "schedule": sched})]
    with tempfile.TemporaryDirectory() as tmp:
        path = aj.write(an, Path(tmp) / "a.glb")
        script = Path(tmp) / "bench.mjs"
        script.write_text(NODE_SCRIPT % (ROOT / "assetjump" / "web" / "player.js").as_uri())
        js_cases = [{"nFrames": n, **{"blendMode" if k == "blend_mode" else k: v
                                      for k, v in kw.items()}} for _, kw in cases]
        proc = subprocess.run([node, str(script), str(path), json.dumps(js_cases),
                               str(args.repeat)], capture_output=True, text=True, check=True)
        js = json.loads(proc.stdout)
    print(f"asset {an.name}: {an.n_frames} frames, {an.n_components} components; "
          f"{n:,} output frames, best of {args.repeat}")
    print(f"{'case':24s} {'python s':>9s} {'js s':>8s} {'js/py':>6s} {'js frames/s':>12s} "
          f"{'x realtime':>10s}")
    for (name, kw), t_js in zip(cases, js):
        aj.generate(an, n_frames=1000, **kw)
        best = float("inf")
        for _ in range(args.repeat):
            t = time.perf_counter()
            aj.generate(an, n_frames=n, **kw)
            best = min(best, time.perf_counter() - t)
        rate = n / t_js
        print(f"{name:24s} {best:9.3f} {t_js:8.3f} {t_js / best:6.2f} {rate:12,.0f} "
              f"{rate / float(an.frame_rate):10,.0f}")
    print(f"JS PCG32: {1e6 / js[-1]:,.0f} uniforms/s")


if __name__ == "__main__":
    main()

// node --test tests/js/player.test.mjs, with ASSETJUMP_TEST_GLB=analysis.glb (run by
// tests/test_web_player_node.py). createPlayer on a stand-in mesh (no three.js): its
// influences follow simulatePath, steering reaches its target, seeking is reproducible,
// memory stays bounded in endless play.
import assert from "node:assert/strict";
import test from "node:test";
import { createPlayer, inflateAnalysis, parseSchedule, prepare, simulatePath } from "../../assetjump/web/player.js";
import { accessorArray, analysisBlock, readGltf } from "./glb_analysis.mjs";

const extras = await analysisBlock(process.env.ASSETJUMP_TEST_GLB);
const c = extras.nComponents;
const fps = extras.frameRate;
const { offset, scale } = extras.weightRemap;

function fakeMesh() {
  return { userData: { assetjump: extras }, morphTargetInfluences: new Array(c).fill(0) };
}

function expected(weights, t) {
  const pos = t * fps;
  const i = Math.floor(pos);
  const f = pos - i;
  const out = [];
  for (let k = 0; k < c; k++) {
    const w = (1 - f) * weights[i * c + k] + f * weights[(i + 1) * c + k];
    out.push((w - offset[k]) / scale[k]);
  }
  return out;
}

function close(a, b, tol = 1e-12) {
  assert.equal(a.length, b.length);
  for (let i = 0; i < a.length; i++) assert.ok(Math.abs(a[i] - b[i]) <= tol, `${i}: ${a[i]} vs ${b[i]}`);
}

test("influences follow simulatePath with a fixed clock", () => {
  let now = 100; // the clock's origin is arbitrary: play starts when the player is made
  const mesh = fakeMesh();
  const player = createPlayer(mesh, { seed: 9, clock: () => now });
  const ref = simulatePath(extras, { seed: 9, nFrames: 2000, weights: true });
  for (const t of [0, 0.01, 1.234, 10, 33.3, 60.5]) {
    now = 100 + t;
    const st = player.update();
    assert.ok(Math.abs(st.time - t) < 1e-9);
    close(mesh.morphTargetInfluences, expected(ref.weights, st.time));
    assert.equal(st.frame, Math.floor(st.time * fps));
    assert.equal(st.sourceFrame, ref.sourceFrames[st.frame]);
  }
});

test("no interpolation shows whole output frames", () => {
  const mesh = fakeMesh();
  const player = createPlayer(mesh, { seed: 2, interpolate: false, clock: () => 0 });
  const ref = simulatePath(extras, { seed: 2, nFrames: 400, weights: true });
  player.setTime(7.49 / fps);
  close(mesh.morphTargetInfluences, expected(ref.weights, 7 / fps));
});

test("seeking backwards replays the same frames", () => {
  const mesh = fakeMesh();
  const player = createPlayer(mesh, { seed: 4, clock: () => 0 });
  player.setTime(500); // 15000 frames: the buffer has dropped the start
  const late = Array.from(mesh.morphTargetInfluences);
  player.setTime(1.5);
  const early = Array.from(mesh.morphTargetInfluences);
  player.setTime(500);
  close(mesh.morphTargetInfluences, late, 0);
  const ref = simulatePath(extras, { seed: 4, nFrames: 100, weights: true });
  close(early, expected(ref.weights, 1.5));
});

test("setSeed restarts play with the new seed", () => {
  const mesh = fakeMesh();
  let now = 0;
  const player = createPlayer(mesh, { seed: 1, clock: () => now });
  now = 5;
  player.update();
  player.setSeed(77);
  now = 7;
  player.update();
  const ref = simulatePath(extras, { seed: 77, nFrames: 200, weights: true });
  close(mesh.morphTargetInfluences, expected(ref.weights, 2));
});

test("a schedule plays as in simulatePath", () => {
  const sched = extras.clips.map((cl) => `${cl.name}:90`).join(",");
  const mesh = fakeMesh();
  const player = createPlayer(mesh, { seed: 5, schedule: sched, blend: "auto", clock: () => 0 });
  const ref = simulatePath(extras, { seed: 5, nFrames: 2000, schedule: sched, blend: "auto", weights: true });
  for (const t of [0.5, 3.1, 8.9, 20]) {
    player.setTime(t);
    close(mesh.morphTargetInfluences, expected(ref.weights, t));
  }
  assert.equal(parseSchedule(extras, sched).length, extras.clips.length);
});

test("live steering reaches and stays in the target clip", () => {
  const base = prepare(extras);
  for (const clip of base.clips) {
    const mesh = fakeMesh();
    const player = createPlayer(mesh, { seed: 3, clock: () => 0 });
    player.setTime(2);
    player.steer(clip.name);
    let reached = -1;
    for (let i = 0; i < 600; i++) {
      const st = player.setTime(2 + i / fps);
      const inside = st.pathFrame >= clip.start && st.pathFrame < clip.stop;
      if (reached < 0 && inside) reached = i;
      if (reached >= 0 && i > reached + 2 * 10 + 2) {
        assert.ok(inside, `left ${clip.name} at ${i}: frame ${st.pathFrame}`);
      }
    }
    assert.ok(reached >= 0 && reached < 200, `${clip.name} reached at ${reached}`);
    assert.equal(player.options.steering, clip.name);
  }
});

test("setBlend changes later jumps only; freeze inserts frames", () => {
  const mesh = fakeMesh();
  const player = createPlayer(mesh, { seed: 6, blend: 0, clock: () => 0 });
  player.setTime(10);
  assert.equal(player.state.sourceFrame >= 0, true);
  player.setBlend(8, "freeze");
  let blended = 0;
  for (let i = 1; i < 900; i++) if (player.setTime(10 + i / fps).sourceFrame < 0) blended += 1;
  assert.ok(blended > 50, `blend frames after setBlend: ${blended}`);
  assert.equal(player.options.blendMode, "freeze");
});

test("setSchedule ends live steering", () => {
  const steered = createPlayer(fakeMesh(), { seed: 3, clock: () => 0 });
  steered.steer(extras.clips[extras.clips.length - 1].name);
  steered.setTime(5);
  steered.setSchedule(null);
  const fresh = createPlayer(fakeMesh(), { seed: 3, clock: () => 0 });
  for (const t of [1, 5, 9]) assert.deepEqual({ ...steered.setTime(t) }, { ...fresh.setTime(t) });
});

test("endless play keeps memory bounded", () => {
  const mesh = fakeMesh();
  const player = createPlayer(mesh, { seed: 8, clock: () => 0 });
  for (let t = 0; t < 3000; t += 7.3) player.setTime(t);
  const st = player.setTime(3000);
  assert.equal(st.frame, 3000 * fps);
  // 90,000 frames played; the buffer keeps 1024 behind and less than a window ahead
  assert.ok(player.buffered < 8192 + 1024, `frames held: ${player.buffered}`);
  for (const v of mesh.morphTargetInfluences) assert.ok(v >= 0 && v <= 1);
});

test("bad input is refused with an AssetJumpPlayerError", () => {
  assert.throws(() => createPlayer({ userData: {} }), { name: "AssetJumpPlayerError" });
  assert.throws(() => createPlayer({ userData: { assetjump: extras }, morphTargetInfluences: [] }),
    /morph targets/);
  const player = createPlayer(fakeMesh(), { clock: () => 0 });
  assert.throws(() => player.steer("no such clip"), { name: "AssetJumpPlayerError" });
  assert.throws(() => player.setBlend(-3), { name: "AssetJumpPlayerError" });
  assert.throws(() => player.setSeed(1.5), { name: "AssetJumpPlayerError" });
  assert.throws(() => createPlayer(fakeMesh(), { loopLength: 40, schedule: "0-5" }),
    /cannot be combined/);
  assert.throws(() => simulatePath({ ...extras, kind: "sequence" }, { nFrames: 3 }), /analysis/);
});

test("loop mode plays the fixed loop cyclically", () => {
  const lengths = extras.loopTable.lengths;
  const n = lengths[Math.floor(lengths.length / 2)];
  const mesh = fakeMesh();
  const player = createPlayer(mesh, { loopLength: n, clock: () => 0 });
  assert.equal(player.loopLength, n);
  const ref = simulatePath(extras, { loopLength: n, weights: true });
  assert.equal(ref.sourceFrames.length, n);
  assert.ok(ref.isLoop);
  // the period wraps: time t and t + n/fps show the same influences
  for (const t of [0.2, 1.01, (n - 0.5) / fps]) {
    player.setTime(t);
    const a = Array.from(mesh.morphTargetInfluences);
    player.setTime(t + (3 * n) / fps);
    close(mesh.morphTargetInfluences, a, 1e-9);
  }
  // across the seam: between the last frame and the first
  player.setTime((n - 0.5) / fps);
  const w = new Float64Array(c);
  for (let k = 0; k < c; k++) w[k] = 0.5 * ref.weights[(n - 1) * c + k] + 0.5 * ref.weights[k];
  close(mesh.morphTargetInfluences, Array.from(w, (x, k) => Math.min(1, Math.max(0, (x - offset[k]) / scale[k]))), 1e-9);
  assert.throws(() => player.steer(extras.clips[0].name), /setLoop\(null\)/);
  player.setBlend("auto");  // rebuilds the loop, keeps the time
  assert.equal(player.loopLength, n);
  player.setLoop(null);
  assert.equal(player.loopLength, 0);
  player.setTime(100);
  assert.equal(player.state.frame, 100 * fps);
  assert.throws(() => player.setLoop(extras.loopTable.maxLength + 7), /no loop of that length/);
  assert.equal(player.loopLength, 0);  // a refused loop leaves play unchanged
});

// (that inflated blocks walk as Python does is test_compressed_and_processed_files_walk_the_same)
test("a format-3 block without its buffer arrays names loadAnalysis; inflating fills them", async () => {
  const doc = readGltf(process.env.ASSETJUMP_TEST_GLB);
  const raw = doc.json.nodes.find((nd) => nd.extras && nd.extras.assetjump).extras.assetjump;
  assert.equal(raw.formatVersion, 3);
  assert.equal(raw.weights, undefined);
  assert.throws(() => simulatePath(raw, { nFrames: 10 }), /loadAnalysis/);
  const full = await inflateAnalysis(raw, doc.json.accessors, (i) => accessorArray(doc, i));
  assert.equal(simulatePath(full, { seed: 4, nFrames: 500 }).sourceFrames.length, 500);
  assert.equal(full.weights.length, raw.nFrames);
  assert.equal(full.jumpMap.data.length, raw.jumpMap.nnz);
  assert.equal(full.loopTable.lengths.length, raw.loopTable.count);
});

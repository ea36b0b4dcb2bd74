// assetjump web player: endless animation in the browser from one analysis glTF/GLB.
//
// A dependency-free ES module. It replays the random walk of the Python engine
// (assetjump.generate) bit for bit from the analysis block that assetjump writes into
// node.extras.assetjump (three.js: mesh.userData.assetjump): the same portable PCG32
// stream, kept component, survival tables, history, blends (crossfade / freeze, fixed or
// "auto" length) and schedules (steering). The exact procedure is the module docstring of
// assetjump/synthesis/walk.py; this file follows its reference implementation line by line.
//
//   import { createPlayer } from "./player.js";
//   const player = createPlayer(mesh, { seed: 7 });       // mesh from GLTFLoader
//   renderer.setAnimationLoop(() => { player.update(); renderer.render(scene, camera); });
//
//   import { simulatePath } from "./player.js";           // Node or browser, no three.js
//   const { sourceFrames } = simulatePath(extras, { seed: 7, nFrames: 1000 });
//
// Both also play the fixed seamless loops of assetjump.generate(loop_length=n) from the
// loop table (option loopLength, player.setLoop(n)).

const MASK64 = (1n << 64n) - 1n;
const MULT = 6364136223846793005n;
const TWO32 = 4294967296;
/** Fixed PCG32 stream (initseq) of the portable mode. */
export const PCG32_STREAM = 54;
/** Steering's per-move cost (assetjump.synthesis.steering.STEP) when a block lacks it. */
export const DEFAULT_STEER_STEP = 0.5;
/** steering.py DETOUR: planning a jump as if the walk stopped at its target. */
const DETOUR = 1.0e6;
export const BLEND_MODES = Object.freeze(["crossfade", "freeze"]);

export class AssetJumpPlayerError extends Error {
  constructor(message) {
    super(message);
    this.name = "AssetJumpPlayerError";
  }
}

function fail(message) {
  throw new AssetJumpPlayerError(message);
}

function toU64(seed) {
  if (seed === undefined || seed === null) return 0n;
  if (typeof seed === "bigint") return BigInt.asUintN(64, seed);
  if (typeof seed === "number") {
    if (!Number.isSafeInteger(seed)) fail(`seed: expected an integer, got ${seed}`);
    return BigInt.asUintN(64, BigInt(seed));
  }
  if (typeof seed === "string" && /^\s*-?\d+\s*$/.test(seed)) {
    return BigInt.asUintN(64, BigInt(seed.trim()));
  }
  return fail(`seed: expected an integer, got ${String(seed)}`);
}

// -- the portable random stream -----------------------------------------------------------

// MULT in 16-bit limbs (low word) and its high word, for exact 64-bit products in doubles
const M_LO = Number(MULT & 0xffffffffn);
const M_HI = Number(MULT >> 32n);
const M_LO0 = M_LO & 0xffff;
const M_LO1 = M_LO >>> 16;

/**
 * O'Neill's pcg32 (pcg_basic.c: XSH RR output, 64-bit LCG state), seeded as
 * pcg32_srandom_r(initstate = seed mod 2**64, initseq = stream). The state is kept as two
 * 32-bit words so each step costs a few double and Math.imul operations (no BigInt).
 */
export class PCG32 {
  constructor(seed = 0, stream = PCG32_STREAM) {
    const inc = ((BigInt(stream) << 1n) | 1n) & MASK64;
    let state = (0n * MULT + inc) & MASK64;
    state = (state + toU64(seed)) & MASK64;
    state = (state * MULT + inc) & MASK64;
    this.incHi = Number(inc >> 32n);
    this.incLo = Number(inc & 0xffffffffn);
    this.hi = Number(state >> 32n);
    this.lo = Number(state & 0xffffffffn);
  }

  /** The 64-bit state as a BigInt. */
  get state() {
    return (BigInt(this.hi) << 32n) | BigInt(this.lo);
  }

  /** Next 32-bit output (a Number in [0, 2**32)). */
  nextUint32() {
    const hi = this.hi;
    const lo = this.lo;
    // state * MULT + inc (mod 2**64): lo * M_LO exactly via 16-bit limbs, cross terms mod 2**32
    const a0 = lo & 0xffff;
    const a1 = lo >>> 16;
    const mid = a0 * M_LO1 + a1 * M_LO0;
    const t = a0 * M_LO0 + (mid % 65536) * 65536;
    const pHi = a1 * M_LO1 + Math.floor(mid / 65536) + Math.floor(t / TWO32);
    const cross = (Math.imul(hi, M_LO) + Math.imul(lo, M_HI)) | 0;
    const sumLo = (t % TWO32) + this.incLo;
    this.lo = sumLo >>> 0;
    this.hi = (pHi + cross + this.incHi + (sumLo >= TWO32 ? 1 : 0)) >>> 0;
    // XSH RR output of the old state
    const xh = hi ^ (hi >>> 18);
    const xl = lo ^ ((lo >>> 18) | (hi << 14));
    const xs = ((xl >>> 27) | (xh << 5)) >>> 0;
    const rot = hi >>> 27;
    return ((xs >>> rot) | (xs << ((-rot) & 31))) >>> 0;
  }

  /** Next uniform (out + 0.5) / 2**32 in (0, 1): exact in float64, never 0 or 1. */
  uniform() {
    return (this.nextUint32() + 0.5) / TWO32;
  }
}

// -- helpers --------------------------------------------------------------------------------

/** First index i with a[i] > x in a sorted array slice [lo, hi) (Python bisect_right). */
function bisectRight(a, x, lo, hi) {
  while (lo < hi) {
    const mid = (lo + hi) >> 1;
    if (x < a[mid]) hi = mid;
    else lo = mid + 1;
  }
  return lo;
}

/** First index i with a[i] >= x in a sorted array slice [lo, hi) (Python bisect_left). */
function bisectLeft(a, x, lo, hi) {
  while (lo < hi) {
    const mid = (lo + hi) >> 1;
    if (a[mid] < x) lo = mid + 1;
    else hi = mid;
  }
  return lo;
}

function isInt(v) {
  return typeof v === "number" && Number.isInteger(v);
}

function checkBlend(blend) {
  if (blend === "auto") return "auto";
  if (!isInt(blend) || blend < 0) fail(`blend: expected an int >= 0 or 'auto', got ${blend}`);
  return blend;
}

/** Strongly connected components (iterative Tarjan); returns Int32Array labels. */
function strongComponents(n, indptr, indices) {
  const index = new Int32Array(n).fill(-1);
  const low = new Int32Array(n);
  const onStack = new Uint8Array(n);
  const label = new Int32Array(n).fill(-1);
  const stack = [];
  const callV = new Int32Array(n);
  const callE = new Int32Array(n);
  let counter = 0;
  let nComp = 0;
  for (let root = 0; root < n; root++) {
    if (index[root] >= 0) continue;
    let depth = 0;
    callV[0] = root;
    callE[0] = indptr[root];
    index[root] = low[root] = counter++;
    stack.push(root);
    onStack[root] = 1;
    while (depth >= 0) {
      const v = callV[depth];
      const e = callE[depth];
      if (e < indptr[v + 1]) {
        callE[depth] = e + 1;
        const w = indices[e];
        if (index[w] < 0) {
          index[w] = low[w] = counter++;
          stack.push(w);
          onStack[w] = 1;
          depth += 1;
          callV[depth] = w;
          callE[depth] = indptr[w];
        } else if (onStack[w] && index[w] < low[v]) {
          low[v] = index[w];
        }
        continue;
      }
      if (low[v] === index[v]) {
        let w;
        do {
          w = stack.pop();
          onStack[w] = 0;
          label[w] = nComp;
        } while (w !== v);
        nComp += 1;
      }
      depth -= 1;
      if (depth >= 0) {
        const u = callV[depth];
        if (low[v] < low[u]) low[u] = low[v];
      }
    }
  }
  return { label, nComp };
}

// -- preparation (walk.py "Preparation") ----------------------------------------------------

/**
 * Per-analysis tables every walk shares, from an assetjump analysis extras block.
 * Cached on the block object (the block is treated as immutable).
 */
export function prepare(extras) {
  if (!extras || typeof extras !== "object") fail("no assetjump extras block (userData.assetjump)");
  requireArrays(extras);
  const cached = baseCache.get(extras);
  if (cached) return cached;
  if (extras.kind !== "analysis") {
    fail(`extras.assetjump.kind is ${JSON.stringify(extras.kind)}, the player needs an analysis`);
  }
  const l = extras.nFrames;
  const c = extras.nComponents;
  if (!isInt(l) || l < 1 || !isInt(c) || c < 0) fail("extras.assetjump: bad nFrames/nComponents");
  const jmj = extras.jumpMap;
  if (!jmj || !Array.isArray(jmj.indptr) || jmj.indptr.length !== l + 1) {
    fail("extras.assetjump.jumpMap: expected CSR with nFrames + 1 indptr entries");
  }
  if (!Array.isArray(extras.weights) || extras.weights.length !== l) {
    fail("extras.assetjump.weights: expected nFrames rows");
  }
  // Weights are float32 values written in shortest decimal form: fround restores them.
  const w32 = new Float32Array(l * c);
  for (let f = 0; f < l; f++) {
    const row = extras.weights[f];
    if (!Array.isArray(row) || row.length !== c) fail(`extras.assetjump.weights[${f}]: expected ${c} values`);
    for (let k = 0; k < c; k++) w32[f * c + k] = row[k];
  }
  const w64 = Float64Array.from(w32);

  // the jump map: finite non-zero entries, sorted per row, duplicates summed
  const costsIn = Array.isArray(jmj.costs) && jmj.costs.length === jmj.data.length ? jmj.costs : null;
  const rowsT = [];
  const rowsP = [];
  const rowsC = [];
  let nnz = 0;
  for (let f = 0; f < l; f++) {
    const a = jmj.indptr[f];
    const b = jmj.indptr[f + 1];
    const ent = [];
    for (let i = a; i < b; i++) {
      const j = jmj.indices[i];
      if (!isInt(j) || j < 0 || j >= l) fail(`extras.assetjump.jumpMap: column ${j} out of range`);
      let p = Number(jmj.data[i]);
      if (!Number.isFinite(p)) p = 0;
      const cost = costsIn ? Number(costsIn[i]) : -Math.log(Math.max(p, 1e-300));
      ent.push([j, p, cost]);
    }
    ent.sort((x, y) => x[0] - y[0]);
    const tg = [];
    const pr = [];
    const co = [];
    for (const [j, p, cost] of ent) {
      if (tg.length && tg[tg.length - 1] === j) {
        pr[pr.length - 1] += p;
        continue;
      }
      tg.push(j);
      pr.push(p);
      co.push(cost);
    }
    const t2 = [];
    const p2 = [];
    const c2 = [];
    for (let i = 0; i < tg.length; i++) {
      if (pr[i] !== 0) {
        t2.push(tg[i]);
        p2.push(pr[i]);
        c2.push(co[i]);
      }
    }
    rowsT.push(t2);
    rowsP.push(p2);
    rowsC.push(c2);
    nnz += t2.length;
  }
  if (nnz === 0) fail(`jump_map of ${JSON.stringify(extras.name)} has no transitions`);
  const fullPtr = new Int32Array(l + 1);
  const fullIdx = new Int32Array(nnz);
  for (let f = 0, at = 0; f < l; f++) {
    for (const j of rowsT[f]) fullIdx[at++] = j;
    fullPtr[f + 1] = at;
  }

  // 1. the kept component: the largest strongly connected one (ties: lowest frame)
  const { label, nComp } = strongComponents(l, fullPtr, fullIdx);
  const sizes = new Int32Array(nComp);
  for (let f = 0; f < l; f++) sizes[label[f]] += 1;
  let maxSize = 0;
  for (const s of sizes) maxSize = Math.max(maxSize, s);
  if (maxSize <= 1) fail(`jump_map of ${JSON.stringify(extras.name)} has no cycle to play`);
  let best = -1;
  for (let f = 0; f < l && best < 0; f++) if (sizes[label[f]] === maxSize) best = label[f];
  const keep = new Uint8Array(l);
  for (let f = 0; f < l; f++) keep[f] = label[f] === best ? 1 : 0;

  // rows restricted to the kept component
  const indptr = new Int32Array(l + 1);
  const idx = [];
  const probs = [];
  const costs = [];
  for (let f = 0; f < l; f++) {
    if (keep[f]) {
      const tg = rowsT[f];
      for (let i = 0; i < tg.length; i++) {
        if (keep[tg[i]]) {
          idx.push(tg[i]);
          probs.push(rowsP[f][i]);
          costs.push(rowsC[f][i]);
        }
      }
    }
    indptr[f + 1] = idx.length;
  }

  const clips = clipRanges(extras, l);
  const clipOf = new Int32Array(l).fill(-1);
  clips.forEach((cl, ci) => {
    for (let f = cl.start; f < cl.stop; f++) clipOf[f] = ci;
  });
  const natural = new Uint8Array(l);
  for (let f = 0; f < l; f++) {
    if (f + 1 >= l || clipOf[f] < 0 || clipOf[f] !== clipOf[f + 1]) continue;
    for (let i = indptr[f]; i < indptr[f + 1]; i++) if (idx[i] === f + 1) natural[f] = 1;
  }
  const navail = new Int32Array(l);
  for (let f = l - 2; f >= 0; f--) if (natural[f]) navail[f] = navail[f + 1] + 1;
  // mean natural-step distance s, summed sequentially in frame order
  let sum = 0;
  let count = 0;
  for (let f = 0; f < l; f++) {
    if (!natural[f]) continue;
    sum += dist(w64, c, f + 1, f);
    count += 1;
  }
  const step = count ? sum / count : 0;
  // largest natural-step distance and the far-jump blend cap (blending.py, issue 19)
  let top = 0;
  for (let f = 0; f < l; f++) if (natural[f]) top = Math.max(top, dist(w64, c, f + 1, f));

  const player = extras.player || {};
  const opts = extras.options || {};
  const history = isInt(opts.history) ? opts.history : isInt(player.history) ? player.history : 3;
  const window = isInt(player.window) && player.window > 0 ? player.window : 64;
  const steerStep = typeof player.steerStep === "number" && player.steerStep >= 0
    ? player.steerStep : DEFAULT_STEER_STEP;
  const base = {
    extras, l, c, w32, w64, keep, indptr, indices: Int32Array.from(idx),
    probs: Float64Array.from(probs), costs: Float64Array.from(costs), natural, navail, step,
    clipOf, clips, history, window, steerStep, frameRate: Number(extras.frameRate) || 30,
    tables: new Map(), top, farCap: 0,
  };
  base.farCap = Math.floor(base.frameRate + 0.5);
  baseCache.set(extras, base);
  return base;
}

const baseCache = new WeakMap();

function clipRanges(extras, l) {
  const clips = Array.isArray(extras.clips) ? extras.clips : [];
  if (!clips.length) return [{ name: String(extras.name ?? "clip"), start: 0, stop: l }];
  return clips.map((cl) => ({ name: String(cl.name), start: cl.start | 0, stop: cl.stop | 0 }));
}

/** ||w[a] - w[b]|| in float64, summed in component order. */
function dist(w64, c, a, b) {
  let acc = 0;
  for (let k = 0; k < c; k++) {
    const d = w64[a * c + k] - w64[b * c + k];
    acc += d * d;
  }
  return Math.sqrt(acc);
}

// -- per-row tables (walk.py build_table) --------------------------------------------------

/** j - 1 when j - 1 -> j is a natural step, else j (blending.landing_anchor). */
function landingAnchor(natural, j) {
  return j >= 1 && natural[j - 1] ? j - 1 : j;
}

/** A jump's discontinuity (blending.py, walk.smooth_entries): ||w(f+1) - w(j)||, or
 * ||w(f) - w(anchor(j))|| at a clip's end. */
function jumpDistance(base, f, j, navail = base.navail, natural = base.natural) {
  return navail[f] >= 1 ? dist(base.w64, base.c, f + 1, j)
    : dist(base.w64, base.c, f, landingAnchor(natural, j));
}

/** steering.py _detour: the weight of planning entry i as if the walk stopped at its target. */
function detourWeight(base, i) {
  return (Math.max(base.costs[i], 0) + base.steerStep) + DETOUR;
}

/** blending.py HOLD_SPREAD: frames per unit of pose distance (in top) of a hold. */
const HOLD_SPREAD = 1.2;
/** blending.py HOLD_SECONDS: the longest hold, in seconds (times base.farCap). */
const HOLD_SECONDS = 2;

/**
 * blending.holds: a far crossfade jump, or one whose crossfade would blend streams further
 * apart than top * (b + 1) / 4, holds both poses and eases (random play, steering).
 */
function isHold(base, src, dst, blend, mode, navail = base.navail, natural = base.natural) {
  if (!(mode === "crossfade" && blend !== "auto" && blend > 0 && base.top > 0)) return false;
  if (jumpDistance(base, src, dst, navail, natural) > base.top) return true;
  const b = Math.min(blend, navail[dst]);
  const ne = navail[src];
  const a = ne >= 1 ? dst + ne - 1 : landingAnchor(natural, dst);
  for (let t = 1; t <= b; t++) {
    const g = t <= ne ? dist(base.w64, base.c, dst + t - 1, src + t)
      : dist(base.w64, base.c, a, src + ne);
    if (g * 4 > base.top * (b + 1)) return true;
  }
  return false;
}

/** blending.blend_lengths; `far`: random play's holds for far crossfade jumps. */
function blendLength(base, src, dst, blend, mode, maxBlend, navail = base.navail, far = false,
  natural = base.natural) {
  let b;
  if (blend === "auto") {
    const x = mode === "freeze" ? src : src + Math.min(1, navail[src]);
    const d = dist(base.w64, base.c, x, dst);
    if (base.step > 0) b = Math.ceil(d / base.step);
    else b = d > 0 ? maxBlend : 1;
    b = Math.min(Math.max(b, 1), maxBlend);
  } else {
    b = blend;
  }
  if (mode === "crossfade") b = Math.min(b, navail[dst]);
  if (far && isHold(base, src, dst, blend, mode, navail, natural)) {
    const pose = dist(base.w64, base.c, src, dst);
    const need = Math.ceil(HOLD_SPREAD * pose / base.top) - 1;
    const cap = Math.max(HOLD_SECONDS * base.farCap, maxBlend, blend);
    b = Math.min(Math.max(need, blend), cap);
  }
  return b;
}

function entryCost(base, f, j) {
  const lo = base.indptr[f];
  const hi = base.indptr[f + 1];
  const k = bisectLeft(base.indices, j, lo, hi);
  return k < hi && base.indices[k] === j ? base.costs[k] : Infinity;
}

/** Tables from explicit rows: rowOf(f) -> [targets, probs] or null for unvisited frames. */
function buildTable(base, rowOf, blend, mode, maxBlend) {
  const { l, window: W } = base;
  const p = new Float64Array(l + W);
  const hasRow = new Uint8Array(l);
  const hasNat = new Uint8Array(l);
  const total = new Float64Array(l);
  const jptr = new Int32Array(l + 1);
  const jt = [];
  const jq = [];
  const jc = [];
  for (let f = 0; f < l; f++) {
    const row = rowOf(f);
    if (row) {
      const [tg, pr] = row;
      hasRow[f] = 1;
      let a = 0;
      let t = 0;
      for (let i = 0; i < tg.length; i++) {
        if (tg[i] === f + 1 && base.natural[f]) {
          a += pr[i];
        } else {
          t += pr[i];
          jt.push(tg[i]);
          jq.push(pr[i]);
          jc.push(t);
        }
      }
      hasNat[f] = a > 0 ? 1 : 0;
      total[f] = t;
      p[f] = a > 0 ? a / (a + t) : 0;
    }
    jptr[f + 1] = jt.length;
  }
  // survival S_f(1..W): S_f(k) = S_f(k-1) * p(f+k-1), row-major (l, W)
  const surv = new Float64Array(l * W);
  const s = new Float64Array(l).fill(1);
  for (let k = 0; k < W; k++) {
    for (let f = 0; f < l; f++) {
      s[f] = s[f] * p[f + k];
      surv[f * W + k] = s[f];
    }
  }
  const n = jt.length;
  const jtg = Int32Array.from(jt);
  const jblend = new Int32Array(n);
  const jcost = new Float64Array(n);
  const jhold = new Uint8Array(n);
  for (let f = 0; f < l; f++) {
    for (let i = jptr[f]; i < jptr[f + 1]; i++) {
      jblend[i] = blendLength(base, f, jtg[i], blend, mode, maxBlend, base.navail, true);
      jcost[i] = entryCost(base, f, jtg[i]);
      jhold[i] = isHold(base, f, jtg[i], blend, mode) ? 1 : 0;
    }
  }
  return {
    hasRow, hasNat, total, surv, jptr, jtg, jq: Float64Array.from(jq), jcum: Float64Array.from(jc),
    jblend, jcost, jhold,
  };
}

/**
 * Entries random play may take (walk.py smooth_entries): a jump whose discontinuity exceeds
 * the largest natural step only when its row has nothing else.
 */
function smoothEntries(base) {
  const { l, navail, natural } = base;
  const ok = new Uint8Array(base.indices.length);
  for (let f = 0; f < l; f++) {
    const a = base.indptr[f];
    const b = base.indptr[f + 1];
    let any = false;
    for (let i = a; i < b; i++) {
      const j = base.indices[i];
      const d = jumpDistance(base, f, j, navail, natural);
      if (d <= base.top || (j === f + 1 && natural[f])) {
        ok[i] = 1;
        any = true;
      }
    }
    if (!any) for (let i = a; i < b; i++) ok[i] = 1;
  }
  return ok;
}

function freeTable(base, blend, mode, maxBlend) {
  const key = `free|${blend}|${mode}|${maxBlend}`;
  let got = base.tables.get(key);
  if (!got) {
    const smooth = smoothEntries(base);
    got = buildTable(base, (f) => {
      if (!base.keep[f]) return null;
      const tg = [];
      const pr = [];
      for (let i = base.indptr[f]; i < base.indptr[f + 1]; i++) {
        if (smooth[i]) {
          tg.push(base.indices[i]);
          pr.push(base.probs[i]);
        }
      }
      return [tg, pr];
    }, blend, mode, maxBlend);
    base.tables.set(key, got);
  }
  return got;
}

// -- steering (steering.py) -----------------------------------------------------------------

/**
 * Where each kept entry leaves the walk and its edge weight (steering.py landings): a
 * crossfade jump f -> j with blend b continues at L = j + b (freeze, holds: j), or at the
 * first goal frame max(j, lo) when the blend already shows [lo, hi); weight
 * max(cost, 0) + STEP * (L - j + 1).
 */
function landings(base, lo, hi, blend, mode, maxBlend) {
  const nnz = base.indices.length;
  const land = new Int32Array(nnz);
  const weight = new Float64Array(nnz);
  for (let f = 0; f < base.l; f++) {
    for (let i = base.indptr[f]; i < base.indptr[f + 1]; i++) {
      const j = base.indices[i];
      let b = 0;
      if (mode !== "freeze" && !(j === f + 1 && base.natural[f])
        && !isHold(base, f, j, blend, mode)) {
        // a hold goes on at its target, as freeze does
        b = blendLength(base, f, j, blend, mode, maxBlend, base.navail, true);
      }
      const first = Math.max(j, lo);
      const L = first <= j + b && first < hi ? first : j + b;
      land[i] = L;
      weight[i] = Math.max(base.costs[i], 0) + base.steerStep * (L - j + 1);
    }
  }
  return { land, weight };
}

/** Lowest path cost from every frame to the goal set (Dijkstra over the landing edges). */
function costToGo(base, goal, land, weight) {
  const { l } = base;
  // incoming edges of each frame: landings L <- f, and detours j <- f where L != j
  const nnz = land.length;
  const ptr = new Int32Array(l + 1);
  for (let i = 0; i < nnz; i++) {
    ptr[land[i] + 1] += 1;
    if (land[i] !== base.indices[i]) ptr[base.indices[i] + 1] += 1;
  }
  for (let j = 0; j < l; j++) ptr[j + 1] += ptr[j];
  const src = new Int32Array(ptr[l]);
  const wt = new Float64Array(ptr[l]);
  const at = ptr.slice(0, l);
  for (let f = 0; f < l; f++) {
    for (let i = base.indptr[f]; i < base.indptr[f + 1]; i++) {
      const L = land[i];
      src[at[L]] = f;
      wt[at[L]] = weight[i];
      at[L] += 1;
      const j = base.indices[i];
      if (L !== j) {
        src[at[j]] = f;
        wt[at[j]] = detourWeight(base, i);
        at[j] += 1;
      }
    }
  }
  const d = new Float64Array(l).fill(Infinity);
  const done = new Uint8Array(l);
  const heap = []; // [dist, node]
  const push = (item) => {
    heap.push(item);
    let i = heap.length - 1;
    while (i > 0) {
      const parent = (i - 1) >> 1;
      if (heap[parent][0] <= heap[i][0]) break;
      [heap[parent], heap[i]] = [heap[i], heap[parent]];
      i = parent;
    }
  };
  const pop = () => {
    const top = heap[0];
    const last = heap.pop();
    if (heap.length) {
      heap[0] = last;
      let i = 0;
      for (;;) {
        const a = 2 * i + 1;
        const b = a + 1;
        let m = i;
        if (a < heap.length && heap[a][0] < heap[m][0]) m = a;
        if (b < heap.length && heap[b][0] < heap[m][0]) m = b;
        if (m === i) break;
        [heap[m], heap[i]] = [heap[i], heap[m]];
        i = m;
      }
    }
    return top;
  };
  for (const g of goal) {
    d[g] = 0;
    push([0, g]);
  }
  while (heap.length) {
    const [du, u] = pop();
    if (done[u] || du > d[u]) continue;
    done[u] = 1;
    for (let i = ptr[u]; i < ptr[u + 1]; i++) {
      const v = src[i];
      const nd = du + wt[i];
      if (nd < d[v]) {
        d[v] = nd;
        push([nd, v]);
      }
    }
  }
  return d;
}

function targetTable(base, name, target, blend, mode, maxBlend) {
  const key = `target|${target[0]}|${target[1]}|${blend}|${mode}|${maxBlend}`;
  let got = base.tables.get(key);
  if (got) return got;
  const [lo, hi] = target;
  const goal = [];
  for (let f = lo; f < hi; f++) if (base.keep[f]) goal.push(f);
  if (!goal.length) {
    fail(`schedule: target ${JSON.stringify(name)} cannot be reached (none of its frames is in ` +
         "the kept component of the jump map)");
  }
  const { land, weight } = landings(base, lo, hi, blend, mode, maxBlend);
  const togo = costToGo(base, goal, land, weight);
  const rows = new Array(base.l).fill(null);
  for (let f = 0; f < base.l; f++) {
    if (!base.keep[f]) continue;
    const a = base.indptr[f];
    const b = base.indptr[f + 1];
    if (f >= lo && f < hi) {
      const tg = [];
      const pr = [];
      for (let i = a; i < b; i++) {
        const j = base.indices[i];
        if (j >= lo && j < hi) {
          tg.push(j);
          pr.push(base.probs[i]);
        }
      }
      if (tg.length) {
        rows[f] = [tg, pr];
        continue;
      }
    }
    let h = -1;
    let bestScore = Infinity;
    for (let i = a; i < b; i++) {
      let score = weight[i] + togo[land[i]];
      const j = base.indices[i];
      if (land[i] !== j) {
        score = Math.min(score, detourWeight(base, i) + togo[j]);
      }
      if (h < 0 || score < bestScore) {
        h = i;
        bestScore = score;
      }
    }
    if (h < 0 || !Number.isFinite(bestScore)) {
      fail(`schedule: target ${JSON.stringify(name)} cannot be reached from frame ${f}`);
    }
    rows[f] = [[base.indices[h]], [1]];
  }
  got = buildTable(base, (f) => rows[f], blend, mode, maxBlend);
  base.tables.set(key, got);
  return got;
}

const RANGE = /^\s*(\d+)\s*-\s*(\d+)\s*$/;

function parseTarget(base, spec) {
  if (typeof spec === "string") {
    const clip = base.clips.find((cl) => cl.name === spec);
    if (clip) return [spec, [clip.start, clip.stop]];
    const m = RANGE.exec(spec);
    if (!m) {
      fail(`schedule: no clip named ${JSON.stringify(spec)} (clips: ` +
           `${JSON.stringify(base.clips.map((cl) => cl.name))}; or give a frame range 'start-stop')`);
    }
    spec = [Number(m[1]), Number(m[2])];
  }
  if (Array.isArray(spec) && spec.length === 2) {
    const [a, b] = spec.map(Number);
    if (!Number.isInteger(a) || !Number.isInteger(b)) fail(`schedule: bad frame range ${JSON.stringify(spec)}`);
    if (!(a >= 0 && a < b && b <= base.l)) fail(`schedule: frame range ${a}-${b} outside [0, ${base.l}]`);
    return [`${a}-${b}`, [a, b]];
  }
  return fail(`schedule: expected a clip name or a [start, stop] range, got ${JSON.stringify(spec)}`);
}

/**
 * Schedule segments from "walk:200,run:100,idle" or [["walk", 200], [[10, 50], 100], "idle"]
 * (assetjump.synthesis.steering.parse_schedule).
 */
export function parseSchedule(extras, schedule) {
  const base = prepare(extras);
  return parseScheduleBase(base, schedule);
}

function parseScheduleBase(base, schedule) {
  const items = [];
  if (typeof schedule === "string") {
    for (let part of schedule.split(",")) {
      part = part.trim();
      if (!part) continue;
      const at = part.lastIndexOf(":");
      if (at >= 0) items.push([part.slice(0, at), part.slice(at + 1)]);
      else items.push([part, null]);
    }
  } else if (Array.isArray(schedule)) {
    for (const entry of schedule) {
      if (typeof entry === "string") items.push([entry, null]);
      else if (Array.isArray(entry) && entry.length === 2) items.push([entry[0], entry[1]]);
      else fail(`schedule: expected [target, frames] pairs, got ${JSON.stringify(schedule)}`);
    }
  } else {
    fail(`schedule: expected a string or a list, got ${JSON.stringify(schedule)}`);
  }
  if (!items.length) fail("schedule: empty");
  return items.map(([tgt, cnt], i) => {
    const [name, range] = parseTarget(base, tgt);
    let frames = null;
    if (cnt === null || cnt === undefined || cnt === "") {
      if (i !== items.length - 1) fail(`schedule: segment ${JSON.stringify(name)} needs a frame count`);
    } else {
      const n = typeof cnt === "string" && /^\s*[+-]?\d+\s*$/.test(cnt) ? Number(cnt) : cnt;
      if (!isInt(n)) fail(`schedule: bad frame count ${JSON.stringify(cnt)} for ${JSON.stringify(name)}`);
      if (n < 1) fail(`schedule: frame count of ${JSON.stringify(name)} must be >= 1`);
      frames = n;
    }
    return { name, frames, target: range };
  });
}

// -- the walk (walk.py walk_blocks) ---------------------------------------------------------

function resolveOptions(base, options) {
  const blendMode = options.blendMode ?? options.blend_mode ?? "crossfade";
  if (!BLEND_MODES.includes(blendMode)) {
    fail(`blend_mode: expected one of ${JSON.stringify(BLEND_MODES)}, got ${JSON.stringify(blendMode)}`);
  }
  const blend = checkBlend(options.blend ?? 3);
  const maxBlend = options.maxBlend ?? options.max_blend ?? 10;
  if (!isInt(maxBlend) || maxBlend < 1) fail(`max_blend: expected an int >= 1, got ${maxBlend}`);
  const history = options.history ?? base.history;
  if (!isInt(history) || history < 0) fail(`history: expected an int >= 0, got ${history}`);
  return { blend, blendMode, maxBlend, history };
}

function planSegments(base, schedule, blend, mode, maxBlend) {
  if (schedule === undefined || schedule === null) {
    return { tables: [freeTable(base, blend, mode, maxBlend)], bounds: [Infinity], first: null, segs: null };
  }
  const segs = parseScheduleBase(base, schedule);
  const tables = [];
  const bounds = [];
  let at = 0;
  segs.forEach((seg, i) => {
    tables.push(targetTable(base, seg.name, seg.target, blend, mode, maxBlend));
    if (seg.frames === null || i === segs.length - 1) bounds.push(Infinity);
    else {
      at += seg.frames;
      bounds.push(at);
    }
  });
  const [lo, hi] = segs[0].target;
  let first = -1;
  for (let f = lo; f < hi && first < 0; f++) if (base.keep[f]) first = f;
  return { tables, bounds, first, segs };
}

function resolveStart(base, start, first) {
  if (start === undefined || start === null) {
    if (first !== null && first >= 0) return first;
    for (let f = 0; f < base.l; f++) if (base.keep[f]) return f;
  }
  if (typeof start === "string") {
    const clip = base.clips.find((cl) => cl.name === start);
    if (!clip) fail(`start: no clip named ${JSON.stringify(start)} (clips: ${JSON.stringify(base.clips.map((cl) => cl.name))})`);
    for (let f = clip.start; f < clip.stop; f++) if (base.keep[f]) return f;
    fail(`start: clip ${JSON.stringify(start)} has no frame in the kept component of the jump map`);
  }
  if (!isInt(start)) fail(`start: expected a frame index or clip name, got ${start}`);
  if (!(start >= 0 && start < base.l)) fail(`start: frame ${start} outside [0, ${base.l})`);
  if (!base.keep[start]) {
    fail(`start: frame ${start} is not in the kept component of the jump map (a dead end or dropped frame)`);
  }
  return start;
}

/**
 * The walk as a resumable state machine. Each step() runs one iteration of walk.py's loop
 * and appends the output frames it emits to `sink` (newFrames, oldFrames, alpha).
 */
class Walker {
  constructor(base, opts) {
    this.base = base;
    this.rng = new PCG32(opts.seed ?? 0);
    this.m = opts.history;
    this.freeze = opts.blendMode === "freeze";
    this.tables = opts.tables;
    this.bounds = opts.bounds;
    this.seg = 0;
    this.bound = this.bounds[0];
    this.tab = this.tables[0];
    this.f = opts.start;
    this.out = 1;
    this.rs = opts.start;
    this.prev = { tail: [], lo: opts.start, hi: opts.start - 1 };
    this.sink = opts.sink;
    this.sink.push(opts.start, -1, 1);
  }

  /** Replace the schedule from the next free position on (live steering). */
  retarget(tables, bounds, freeze) {
    this.tables = tables;
    this.bounds = bounds.map((b) => b + this.out);
    this.seg = 0;
    this.bound = this.bounds[0];
    this.tab = this.tables[0];
    this.freeze = freeze;
  }

  emitNatural(k) {
    const { sink } = this;
    for (let i = 1; i <= k; i++) sink.push(this.f + i, -1, 1);
    this.f += k;
    this.out += k;
  }

  step() {
    const W = this.base.window;
    if (this.out >= this.bound) {
      while (this.out >= this.bound) {
        this.seg += 1;
        this.bound = this.bounds[this.seg];
      }
      this.tab = this.tables[this.seg];
    }
    const tab = this.tab;
    let f = this.f;
    const v = this.rng.uniform();
    // k = #{i in 1..W : S_f(i) > v}; S_f is non-increasing
    let lo = 0;
    let hi = W;
    const s0 = f * W;
    while (lo < hi) {
      const mid = (lo + hi) >> 1;
      if (tab.surv[s0 + mid] > v) lo = mid + 1;
      else hi = mid;
    }
    const k = lo;
    if (k) {
      const room = this.bound - this.out;
      if (k >= room) {
        this.emitNatural(room);
        return;
      }
      this.emitNatural(k);
      if (k === W) return;
      f = this.f;
    }
    // frame f jumps
    const a = tab.jptr[f];
    const b = tab.jptr[f + 1];
    const tg = tab.jtg;
    let idx = -1;
    const m = this.m;
    if (m) {
      const nRun = f - this.rs + 1;
      let hlo;
      let tail;
      if (nRun >= m) {
        hlo = f - m + 1;
        tail = [];
      } else {
        hlo = this.rs;
        const { tail: ptail, lo: plo, hi: phi } = this.prev;
        const full = ptail.slice();
        for (let x = plo; x <= phi; x++) full.push(x);
        tail = full.slice(Math.max(0, full.length - (m - nRun)));
      }
      const i0 = bisectLeft(tg, hlo, a, b);
      let conflict = i0 < b && tg[i0] <= f;
      if (!conflict && tail.length) {
        for (const h of tail) {
          const p = bisectLeft(tg, h, a, b);
          if (p < b && tg[p] === h) {
            conflict = true;
            break;
          }
        }
      }
      if (conflict) {
        const hist = new Set(tail);
        for (let x = hlo; x <= f; x++) hist.add(x);
        const allowed = [];
        for (let i = a; i < b; i++) if (!hist.has(tg[i])) allowed.push(i);
        if (!allowed.length) {
          if (tab.hasNat[f]) {
            // natural step, no draw; the run (and its history) goes on
            this.emitNatural(1);
            return;
          }
          let best = a;
          for (let i = a + 1; i < b; i++) if (tab.jq[i] > tab.jq[best]) best = i;
          idx = best;
        } else {
          const c2 = [];
          let acc = 0;
          for (const i of allowed) {
            acc += tab.jq[i];
            c2.push(acc);
          }
          const u = this.rng.uniform();
          const kk = bisectRight(c2, u * c2[c2.length - 1], 0, c2.length);
          idx = allowed[Math.min(kk, allowed.length - 1)];
        }
      }
      this.prev = { tail, lo: hlo, hi: f };
    }
    if (idx < 0) {
      const u = this.rng.uniform();
      idx = bisectRight(tab.jcum, u * tab.total[f], a, b);
      if (idx >= b) idx = b - 1;
    }
    const j = tg[idx];
    const bl = tab.jblend[idx];
    const hold = tab.jhold[idx] === 1;
    const still = this.freeze || hold;
    this.sink.jump(this.out, f, j, bl, tab.jcost[idx]);
    const { sink } = this;
    const navail = this.base.navail;
    const ne = navail[f];
    // past its end the old stream goes on with the new one's motion (blending.py)
    const anchor = ne >= 1 ? j + ne - 1 : landingAnchor(this.base.natural, j);
    for (let t = 1; t <= bl; t++) {
      const x = t / (bl + 1);
      // freeze and holds insert frames between two still poses; a hold eases
      if (still) sink.push(j, f, hold ? x * x * (3 - 2 * x) : x);
      else sink.push(j + t - 1, f + Math.min(t, ne), x, t > ne ? anchor : -1);
    }
    sink.push(still ? j : j + bl, -1, 1);
    this.out += bl + 1;
    this.rs = j;
    this.f = still ? j : j + bl;
  }
}

/**
 * Growable per-output-frame description: path frame, old-stream frame (-1), alpha, anchor of
 * an old stream past its end (-1).
 */
class FrameBuffer {
  constructor(capacity = 1024) {
    this.newF = new Int32Array(capacity);
    this.oldF = new Int32Array(capacity);
    this.ancF = new Int32Array(capacity);
    this.alpha = new Float64Array(capacity);
    this.offset = 0; // output index of element 0
    this.length = 0;
    this.jumps = [];
    this.keepJumps = true;
  }

  push(nf, of, a, an = -1) {
    if (this.length === this.newF.length) this.grow(this.length * 2);
    this.newF[this.length] = nf;
    this.oldF[this.length] = of;
    this.ancF[this.length] = an;
    this.alpha[this.length] = a;
    this.length += 1;
  }

  jump(start, from, to, blend, cost) {
    if (this.keepJumps) this.jumps.push({ start, from, to, blend, cost });
  }

  grow(n) {
    for (const key of ["newF", "oldF", "ancF"]) {
      const a = new Int32Array(n);
      a.set(this[key].subarray(0, this.length));
      this[key] = a;
    }
    const al = new Float64Array(n);
    al.set(this.alpha.subarray(0, this.length));
    this.alpha = al;
  }

  /** Forget output frames before index `o` (keeps memory constant in endless play). */
  dropBefore(o) {
    const n = o - this.offset;
    if (n <= 0) return;
    this.newF.copyWithin(0, n, this.length);
    this.oldF.copyWithin(0, n, this.length);
    this.ancF.copyWithin(0, n, this.length);
    this.alpha.copyWithin(0, n, this.length);
    this.length -= n;
    this.offset = o;
  }

  get end() {
    return this.offset + this.length;
  }
}

/** Weights (float32 values) of buffered output frame `o` into `out` (Float64Array(c)). */
function frameWeights(base, buf, o, out) {
  const { c, w32, w64 } = base;
  const i = o - buf.offset;
  const nf = buf.newF[i];
  const of = buf.oldF[i];
  if (of < 0) {
    for (let k = 0; k < c; k++) out[k] = w32[nf * c + k];
  } else {
    const a = buf.alpha[i];
    const an = buf.ancF[i];
    if (an < 0) {
      for (let k = 0; k < c; k++) out[k] = Math.fround((1 - a) * w64[of * c + k] + a * w64[nf * c + k]);
    } else {
      for (let k = 0; k < c; k++) {
        const old = (w64[of * c + k] + w64[nf * c + k]) - w64[an * c + k];
        out[k] = Math.fround((1 - a) * old + a * w64[nf * c + k]);
      }
    }
  }
  return out;
}

function makeWalker(base, options, sink) {
  const o = resolveOptions(base, options);
  const plan = planSegments(base, options.schedule, o.blend, o.blendMode, o.maxBlend);
  const start = resolveStart(base, options.start, plan.first);
  const walker = new Walker(base, {
    seed: options.seed ?? 0, history: o.history, blendMode: o.blendMode, tables: plan.tables,
    bounds: plan.bounds, start, sink,
  });
  return { walker, resolved: { ...o, start, schedule: plan.segs } };
}

/**
 * The path of random play or of a fixed loop, exactly as assetjump.generate(analysis,
 * n_frames=nFrames, seed, schedule, blend, blend_mode, history, max_blend, start,
 * loop_length=loopLength) makes it.
 *
 * @param {object} extras  the analysis block (node.extras.assetjump / mesh.userData.assetjump)
 * @param {object} options {seed, nFrames, schedule, blend, blendMode, history, maxBlend,
 *                          start, loopLength (a seamless loop of exactly that many frames;
 *                          not with a schedule), weights: true to also return the blended
 *                          weights}
 * @returns {{sourceFrames: Int32Array, newFrames: Int32Array, oldFrames: Int32Array,
 *            alpha: Float64Array, transitions: object[], weights?: Float32Array,
 *            nComponents: number, frameRate: number, options: object, isLoop: boolean}}
 *   sourceFrames[o] is the input frame output o shows, -1 inside a blend (as
 *   Sequence.source_frames); weights is row-major (nFrames, nComponents).
 */
export function simulatePath(extras, options = {}) {
  const base = prepare(extras);
  const loopLength = options.loopLength ?? options.loop_length;
  let n = options.nFrames ?? options.n_frames;
  let resolved;
  let buf;
  if (loopLength !== undefined && loopLength !== null) {
    if (options.schedule !== undefined && options.schedule !== null) {
      fail("loop_length and schedule cannot be combined");
    }
    const o = resolveOptions(base, options);
    if (n !== undefined && n !== null && n !== loopLength) {
      fail(`n_frames (${n}) contradicts loop_length (${loopLength})`);
    }
    n = loopLength;
    buf = new FrameBuffer(Math.max(1, n));
    const loop = buildLoop(base, loopLength, o, options.start, buf);
    resolved = { ...o, loopLength, loopIndex: loop.index, loopCost: loop.cost };
  } else {
    if (!isInt(n) || n < 1) fail(`nFrames: expected an int >= 1, got ${n}`);
    buf = new FrameBuffer(n + 64);
    let walker;
    ({ walker, resolved } = makeWalker(base, options, buf));
    while (walker.out < n) walker.step();
  }
  const newFrames = buf.newF.slice(0, n);
  const oldFrames = buf.oldF.slice(0, n);
  const alpha = buf.alpha.slice(0, n);
  const sourceFrames = new Int32Array(n);
  for (let o = 0; o < n; o++) sourceFrames[o] = oldFrames[o] >= 0 ? -1 : newFrames[o];
  const result = {
    sourceFrames, newFrames, oldFrames, alpha,
    transitions: buf.jumps.filter((t) => t.start < n), nComponents: base.c,
    frameRate: base.frameRate, options: resolved, isLoop: loopLength !== undefined && loopLength !== null,
  };
  if (options.weights) {
    const c = base.c;
    const w = new Float32Array(n * c);
    const row = new Float64Array(c);
    for (let o = 0; o < n; o++) {
      frameWeights(base, buf, o, row);
      for (let k = 0; k < c; k++) w[o * c + k] = row[k];
    }
    result.weights = w;
  }
  return result;
}

// -- fixed-length loops (loops.py loop_sequence) ---------------------------------------------

/** Frames after each frame inside its clip (the old stream of a loop's crossfade). */
function clipAvail(base) {
  if (!base.clipAvail) {
    const a = new Int32Array(base.l);
    for (const cl of base.clips) for (let f = cl.start; f < cl.stop; f++) a[f] = cl.stop - 1 - f;
    base.clipAvail = a;
  }
  return base.clipAvail;
}

function loopTable(base) {
  const lt = base.extras.loopTable;
  if (!lt || !Array.isArray(lt.lengths) || !lt.lengths.length) {
    fail(`the analysis ${JSON.stringify(base.extras.name)} has no loops`);
  }
  return lt;
}

/** Blend length of each jump [s, d] of one loop (crossfade: capped by its landing segment). */
function loopBlends(base, jumps, blend, mode, maxBlend) {
  const avail = clipAvail(base);
  const natural = avail.map((x) => (x > 0 ? 1 : 0));
  const k = jumps.length;
  return jumps.map(([s, d], i) => {
    // far jumps blend as long as their distance needs (crossfade keeps the loop's length)
    let b = blendLength(base, s, d, blend, mode, maxBlend, avail, true, natural);
    if (mode === "crossfade") b = Math.min(b, jumps[(i + 1) % k][0] - d);
    return Math.max(b, 0);
  });
}

function loopJumps(lt, i) {
  return lt.jumps.slice(lt.jumpOffsets[i], lt.jumpOffsets[i + 1]).map(([s, d]) => [s, d]);
}

function rawCost(base, s, d) {
  const jm = base.extras.jumpMap;
  for (let i = jm.indptr[s]; i < jm.indptr[s + 1]; i++) {
    if (jm.indices[i] === d) {
      return Array.isArray(jm.costs) ? jm.costs[i] : -Math.log(Math.max(jm.data[i], 1e-300));
    }
  }
  return NaN;
}

/** The loop of exactly n output frames, written into `sink` (as aj.generate(loop_length=n)). */
function buildLoop(base, n, o, start, sink) {
  if (!isInt(n)) fail(`loop_length: expected an int, got ${n}`);
  const lt = loopTable(base);
  let index = -1;
  if (o.blendMode === "crossfade") {
    index = lt.lengths.indexOf(n);
    if (index < 0) {
      let near = lt.lengths[0];
      for (const len of lt.lengths) if (Math.abs(len - n) < Math.abs(near - n)) near = len;
      fail(`loop_length=${n}: no loop of that length; nearest achievable length is ${near}`);
    }
  } else {
    const best = new Map();
    for (let i = 0; i < lt.lengths.length; i++) {
      const bl = loopBlends(base, loopJumps(lt, i), o.blend, o.blendMode, o.maxBlend);
      const len = lt.lengths[i] + bl.reduce((x, y) => x + y, 0);
      if (!best.has(len) || lt.costs[i] < best.get(len)[0]) best.set(len, [lt.costs[i], i]);
    }
    if (!best.has(n)) {
      let near = null;
      for (const len of [...best.keys()].sort((x, y) => x - y)) {
        if (near === null || Math.abs(len - n) < Math.abs(near - n)) near = len;
      }
      fail(`loop_length=${n}: no loop of that length with freeze blends; nearest achievable length is ${near}`);
    }
    index = best.get(n)[1];
  }
  const jumps = loopJumps(lt, index);
  const k = jumps.length;
  for (let i = 0; i < k; i++) {
    if (jumps[(i + k - 1) % k][1] > jumps[i][0]) fail(`loop table entry ${index} cannot be played as a cycle`);
  }
  const bl = loopBlends(base, jumps, o.blend, o.blendMode, o.maxBlend);
  const avail = clipAvail(base);
  const freeze = o.blendMode === "freeze";
  const newF = [];
  const oldF = [];
  const ancF = [];
  const alpha = [];
  const recs = [];
  for (let seg = 0; seg < k; seg++) {
    const jj = (seg + k - 1) % k;
    const [e, j] = jumps[jj];
    const b = bl[jj];
    const stop = jumps[seg][0];
    recs.push({ start: newF.length, from: e, to: j, blend: b, cost: rawCost(base, e, j) });
    // crossfade: an old stream past its clip's end goes on with the new one's motion
    const ne = avail[e];
    const anchor = ne >= 1 ? j + ne - 1 : j >= 1 && avail[j - 1] >= 1 ? j - 1 : j;
    for (let t = 1; t <= b; t++) {
      newF.push(freeze ? j : j + t - 1);
      oldF.push(freeze ? e : e + Math.min(t, ne));
      ancF.push(!freeze && t > ne ? anchor : -1);
      alpha.push(t / (b + 1));
    }
    for (let f = freeze ? j : j + b; f <= stop; f++) {
      newF.push(f);
      oldF.push(-1);
      ancF.push(-1);
      alpha.push(1);
    }
  }
  if (newF.length !== n) fail(`loop_length=${n}: loop table entry ${index} has ${newF.length} frames`);
  let shift = 0;
  if (start !== undefined && start !== null) {
    let lo = start;
    let hi = start + 1;
    if (typeof start === "string") {
      const clip = base.clips.find((cl) => cl.name === start);
      if (!clip) fail(`start: no clip named ${JSON.stringify(start)}`);
      [lo, hi] = [clip.start, clip.stop];
    }
    shift = -1;
    for (let i = 0; i < n && shift < 0; i++) if (oldF[i] < 0 && newF[i] >= lo && newF[i] < hi) shift = i;
    if (shift < 0) fail(`start: the loop does not show ${JSON.stringify(start)}`);
  }
  for (let i = 0; i < n; i++) {
    const at = (i + shift) % n;
    sink.push(newF[at], oldF[at], alpha[at], ancF[at]);
  }
  for (const r of recs) r.start = (r.start - shift + n) % n;
  recs.sort((x, y) => x.start - y.start);
  for (const r of recs) sink.jump(r.start, r.from, r.to, r.blend, r.cost);
  return { index, cost: lt.costs[index] };
}

// -- the three.js player --------------------------------------------------------------------

function defaultClock() {
  return (globalThis.performance ? globalThis.performance.now() : Date.now()) / 1000;
}

// -- loading: format-version-3 blocks keep their arrays in the buffer --------------------

/** Arrays a format-version-3 writer stores as accessors named `assetjump.<key>`, with
 * their stored kind (extras.py BINARY): float64 values are VEC2 uint32 accessors holding
 * each value's two little-endian words, so they come back bit-exact; uint: uint16 or
 * uint32; uint2: the loop jumps' (from, to) pairs as VEC2. */
export const BINARY_ARRAYS = Object.freeze({
  weights: "float32", times: "float64", "jumpMap.indptr": "uint", "jumpMap.indices": "uint",
  "jumpMap.data": "float64", "jumpMap.costs": "float64", "loopTable.lengths": "uint",
  "loopTable.costs": "float64", "loopTable.jumpOffsets": "uint", "loopTable.jumps": "uint2",
});

function storedValues(key, kind, arr) {
  if (kind === "float64") {
    if (!(arr instanceof Uint32Array) || arr.length % 2) fail(`accessor assetjump.${key}: expected VEC2 uint32 words`);
    return Array.from(new Float64Array(Uint32Array.from(arr).buffer)); // copy: 8-byte aligned
  }
  if (kind === "float32" ? !(arr instanceof Float32Array) : !(arr instanceof Uint32Array || arr instanceof Uint16Array)) {
    fail(`accessor assetjump.${key}: expected ${kind} values`);
  }
  return Array.from(arr);
}

/**
 * The analysis block with its buffer-stored arrays filled in (a new object in the layout
 * of format version 2: weights as nFrames rows, loop jumps as [from, to] pairs); blocks
 * of versions 1 and 2 are returned as they are.
 *
 * @param {object} block  node.extras.assetjump
 * @param {object[]} accessors  the document's accessors JSON (found by name: tools renumber them)
 * @param {(index: number) => Promise<ArrayLike<number>> | ArrayLike<number>} getArray
 *   the decoded values of accessor `index` as the stored typed array (Uint32Array,
 *   Float32Array), e.g. `(i) => parser.getDependency("accessor", i).then((a) => a.array)`
 */
export async function inflateAnalysis(block, accessors, getArray) {
  if (!block || typeof block !== "object" || !(block.formatVersion >= 3) || Array.isArray(block.weights)) return block;
  const stored = block.accessors || {};
  const byName = new Map();
  (accessors || []).forEach((a, i) => { if (a && typeof a.name === "string") byName.set(a.name, i); });
  const values = {};
  for (const [key, kind] of Object.entries(BINARY_ARRAYS)) {
    if (key === "times" && typeof block.timesStart === "number") { // start + k / frameRate
      values.times = Array.from({ length: block.nFrames }, (_, k) => block.timesStart + k / block.frameRate);
      continue;
    }
    const index = byName.has(`assetjump.${key}`) ? byName.get(`assetjump.${key}`) : stored[key];
    if (index === null || index === undefined) {
      if (index === undefined) fail(`extras.assetjump.accessors.${key}: no accessor named assetjump.${key}`);
      values[key] = [];
      continue;
    }
    values[key] = storedValues(key, kind, await getArray(index));
  }
  const c = block.nComponents;
  const rows = [];
  for (let f = 0; f < block.nFrames; f++) rows.push(values.weights.slice(f * c, (f + 1) * c));
  const pairs = [];
  for (let i = 0; i + 1 < values["loopTable.jumps"].length; i += 2) {
    pairs.push([values["loopTable.jumps"][i], values["loopTable.jumps"][i + 1]]);
  }
  return {
    ...block, weights: rows, times: values.times,
    jumpMap: { ...block.jumpMap, indptr: values["jumpMap.indptr"], indices: values["jumpMap.indices"],
               data: values["jumpMap.data"], costs: values["jumpMap.costs"] },
    loopTable: { ...block.loopTable, lengths: values["loopTable.lengths"], costs: values["loopTable.costs"],
                 jumpOffsets: values["loopTable.jumpOffsets"], jumps: pairs },
  };
}

/**
 * After three.js GLTFLoader: fill in the analysis arrays of every object whose
 * `userData.assetjump` is an analysis (through `parser.getDependency("accessor", i)`, so
 * meshopt-compressed buffers are decoded by the loader's decoder), replacing
 * `userData.assetjump` with the complete block; returns that block (or null).
 *
 *   const gltf = await loader.loadAsync("walk.jump.glb");
 *   await loadAnalysis(gltf);
 *   const player = createPlayer(gltf.scene, { seed: 7 });
 */
export async function loadAnalysis(gltf) {
  const parser = gltf?.parser;
  const holders = [];
  (gltf?.scene ?? gltf)?.traverse?.((o) => { if (o.userData?.assetjump?.kind === "analysis") holders.push(o); });
  let first = null;
  for (const o of holders) {
    const getArray = (i) => {
      if (!parser) fail("loadAnalysis needs the GLTFLoader result (gltf.parser)");
      return parser.getDependency("accessor", i).then((a) => a.array);
    };
    o.userData.assetjump = await inflateAnalysis(o.userData.assetjump, parser?.json?.accessors, getArray);
    first = first ?? o.userData.assetjump;
  }
  return first;
}

function requireArrays(extras) {
  if (extras && extras.formatVersion >= 3 && !Array.isArray(extras.weights)) {
    fail("extras.assetjump: format version 3 keeps its arrays in the buffer; call loadAnalysis(gltf) (three.js) or inflateAnalysis first");
  }
}

/** The object holding the analysis block: `target` itself or the first one below it. */
function analysisHolder(target) {
  if (target?.userData?.assetjump) return target;
  let found = null;
  target?.traverse?.((o) => {
    if (!found && o.userData?.assetjump?.kind === "analysis") found = o;
  });
  return found;
}

/**
 * The meshes a player drives: `target` itself when it is a mesh (one part), else every
 * mesh below it whose morph targets are the eigenframes (all parts of a whole asset; the
 * writer names them eigenframe_1..c, three.js keeps them in morphTargetDictionary).
 */
function partMeshes(target, first, c) {
  if (target?.morphTargetInfluences) return [target];
  const out = [];
  const name = `eigenframe_${first + 1}`;
  target?.traverse?.((o) => {
    if (o.morphTargetInfluences && (c === 0 || !o.morphTargetDictionary || name in o.morphTargetDictionary)) {
      out.push(o);
    }
  });
  return out;
}

/**
 * Drive the morph influences of an analysis asset with endless random play, or with a
 * fixed loop.
 *
 * @param {object} target  what GLTFLoader loaded from an assetjump analysis: the scene
 *   (`gltf.scene`; every part mesh is driven with the same weights) or one Mesh (only it
 *   is driven). Anything with `userData.assetjump` and `morphTargetInfluences` works.
 * @param {object} options
 *   seed (0), schedule (null: free play; "walk:200,run:100" or [[target, frames], ...]),
 *   blend (3 | "auto"), blendMode ("crossfade" | "freeze"), history, maxBlend, start,
 *   clock (() => seconds; default performance.now() / 1000), speed (1),
 *   interpolate (true: blend linearly between output frames, as glTF LINEAR keys do),
 *   loopLength (play the seamless loop of exactly that many frames cyclically; not with a
 *   schedule), extras (the analysis block, if not in userData.assetjump), meshes (the
 *   meshes to drive instead of those found from `target`)
 * @returns the player: update(), setTime(t), steer(target), setSeed(s), setSchedule(s),
 *   setBlend(blend, mode), setLoop(n), reset(), and read-only state (time, frame,
 *   sourceFrame, ...), loopLength, buffered and meshes
 */
export function createPlayer(target, options = {}) {
  const extras = options.extras ?? analysisHolder(target)?.userData?.assetjump;
  const base = prepare(extras);
  const first = extras.targets?.first ?? 0;
  const meshes = options.meshes ?? partMeshes(target, first, base.c);
  if (!meshes.length) fail(`mesh has 0 morph targets, the analysis needs ${first + base.c}`);
  const parts = meshes.map((m) => m.morphTargetInfluences);
  for (const influences of parts) {
    if (!influences || influences.length < first + base.c) {
      fail(`mesh has ${influences ? influences.length : 0} morph targets, the analysis needs ${first + base.c}`);
    }
  }
  const remap = extras.weightRemap || {};
  const offset = Float64Array.from(remap.offset ?? new Array(base.c).fill(0));
  const scale = Float64Array.from(remap.scale ?? new Array(base.c).fill(1));
  if (offset.length !== base.c || scale.length !== base.c) fail("extras.assetjump.weightRemap: need nComponents values");
  const cfg = {
    seed: options.seed ?? 0, schedule: options.schedule ?? null, blend: options.blend ?? 3,
    blendMode: options.blendMode ?? "crossfade", history: options.history, maxBlend: options.maxBlend ?? 10,
    start: options.start, loopLength: options.loopLength ?? null,
  };
  if (cfg.loopLength !== null && cfg.schedule !== null) {
    fail("loopLength and schedule cannot be combined"); // as simulatePath and aj.generate
  }
  const clock = options.clock ?? defaultClock;
  const interpolate = options.interpolate ?? true;
  let speed = options.speed ?? 1;
  let buf;
  let walker;
  let resolved;
  let t0 = clock();
  let timeOffset = 0;
  const wa = new Float64Array(base.c);
  const wb = new Float64Array(base.c);
  const state = { time: 0, frame: 0, sourceFrame: 0, pathFrame: 0, clip: null, jumps: 0 };

  // live steering: undefined follows cfg.schedule; null is free play; else a target
  let live;

  // a fixed loop (cfg.loopLength) fills the buffer once and plays it cyclically
  let loopN = 0;

  function restart() {
    const next = new FrameBuffer(4096);
    next.keepJumps = false;
    let jumps = 0;
    next.jump = () => {
      jumps += 1;
    };
    if (cfg.loopLength !== null && cfg.loopLength !== undefined) {
      const o = resolveOptions(base, cfg);
      const loop = buildLoop(base, cfg.loopLength, o, cfg.start, next);
      walker = null;
      resolved = { ...o, start: cfg.start, schedule: null, loopIndex: loop.index };
      loopN = cfg.loopLength;
    } else {
      const made = makeWalker(base, cfg, next);
      walker = made.walker;
      resolved = made.resolved;
      loopN = 0;
    }
    buf = next;
    state.jumps = jumps;
    buf.jump = () => {
      state.jumps += 1;
    };
    if (live !== undefined && walker) applySteering();
  }

  function applySteering() {
    const o = resolveOptions(base, cfg);
    const sched = live === null ? null : [[live, null]];
    const plan = planSegments(base, sched, o.blend, o.blendMode, o.maxBlend);
    walker.retarget(plan.tables, plan.bounds, o.blendMode === "freeze");
  }

  function ensure(o) {
    if (loopN) return;
    if (o < buf.offset) restart(); // seeking back past the buffer: replay deterministically
    while (walker.out <= o) walker.step();
  }

  function show(time) {
    const pos = Number.isFinite(time) ? Math.max(0, time) * base.frameRate : 0;
    const i = Math.floor(pos);
    const frac = interpolate ? pos - i : 0;
    ensure(i + 1);
    const o = loopN ? i % loopN : i;
    frameWeights(base, buf, o, wa);
    if (frac > 0) {
      frameWeights(base, buf, loopN ? (i + 1) % loopN : i + 1, wb);
      for (let k = 0; k < base.c; k++) wa[k] = (1 - frac) * wa[k] + frac * wb[k];
    }
    // not clamped to [0, 1]: a compact file's remap may span [0, a_k] with a_k > 1 (normal
    // deltas larger than their normalized range, see formats/gltf/compress.py)
    for (let k = 0; k < base.c; k++) {
      const u = (wa[k] - offset[k]) / scale[k];
      for (const influences of parts) influences[first + k] = u;
    }
    const at = o - buf.offset;
    state.time = time;
    state.frame = i;
    state.pathFrame = buf.newF[at];
    state.sourceFrame = buf.oldF[at] >= 0 ? -1 : buf.newF[at];
    state.clip = base.clipOf[state.pathFrame] >= 0 ? base.clips[base.clipOf[state.pathFrame]].name : null;
    // keep a short history for small backward seeks; memory stays constant
    if (!loopN && i - buf.offset > 8192) buf.dropBefore(i - 1024);
    return state;
  }

  restart();
  show(0);

  const player = {
    /** Show the frame for the clock's current time; call once per animation frame. */
    update() {
      return show((clock() - t0) * speed + timeOffset);
    },
    /** Show the frame at `time` seconds of play (and continue from there). */
    setTime(time) {
      t0 = clock();
      timeOffset = time;
      return show(time);
    },
    /** Restart play from time 0 with the current settings. */
    reset() {
      restart();
      return player.setTime(0);
    },
    setSeed(seed) {
      toU64(seed);
      cfg.seed = seed;
      return player.reset();
    },
    /** A new schedule from time 0 (null: free play); it ends live steering. */
    setSchedule(schedule) {
      const next = { ...cfg, schedule: schedule ?? null, loopLength: null };
      if (next.schedule !== null) parseScheduleBase(base, next.schedule);
      Object.assign(cfg, next);
      live = undefined;
      return player.reset();
    },
    /**
     * Play the fixed loop of exactly `n` output frames cyclically (as
     * aj.generate(loop_length=n)); null returns to endless random play.
     */
    setLoop(n) {
      const next = { ...cfg, loopLength: n ?? null };
      if (next.loopLength !== null) {
        buildLoop(base, next.loopLength, resolveOptions(base, next), next.start, new FrameBuffer(16));
        live = undefined;
      }
      Object.assign(cfg, next);
      return player.reset();
    },
    /**
     * Live steering: from the next free position of the walk on, move to and stay in
     * `target` (clip name, "a-b" or [a, b]); null: free play; undefined: back to the
     * schedule given at creation (from time 0). Frames already generated (at most one
     * blend ahead of the shown frame) are kept.
     */
    steer(target) {
      if (loopN && target !== undefined) fail("steering needs random play: setLoop(null) first");
      if (target === undefined) {
        live = undefined;
        return player.reset();
      }
      if (target !== null) parseTarget(base, target);
      live = target;
      applySteering();
      return state;
    },
    /** Live change of blend length and mode for the jumps still to come. */
    setBlend(blend, blendMode = cfg.blendMode) {
      const next = { ...cfg, blend: checkBlend(blend), blendMode };
      const o = resolveOptions(base, next);
      if (loopN) {
        // a loop's blends are part of the loop: rebuild it and keep the time
        buildLoop(base, next.loopLength, o, next.start, new FrameBuffer(16));
        Object.assign(cfg, next);
        const time = state.time;
        restart();
        return player.setTime(time);
      }
      Object.assign(cfg, next);
      if (live !== undefined) {
        applySteering();
        return state;
      }
      const plan = planSegments(base, cfg.schedule, o.blend, o.blendMode, o.maxBlend);
      walker.tables = plan.tables;
      walker.tab = plan.tables[walker.seg];
      walker.freeze = o.blendMode === "freeze";
      return state;
    },
    set speed(v) {
      const now = (clock() - t0) * speed + timeOffset;
      t0 = clock();
      timeOffset = now;
      speed = v;
    },
    get speed() {
      return speed;
    },
    get state() {
      return state;
    },
    get options() {
      return { ...resolved, ...cfg, start: resolved.start, steering: live };
    },
    /** Output frames of one period in loop mode, else 0. */
    get loopLength() {
      return loopN;
    },
    /** Output frames held in memory (a short history and what is generated ahead). */
    get buffered() {
      return buf.length;
    },
    /** The meshes driven (every part of the asset), each with the same influences. */
    meshes: meshes.slice(),
    clips: base.clips.map((cl) => ({ ...cl })),
    frameRate: base.frameRate,
    nComponents: base.c,
  };
  return player;
}

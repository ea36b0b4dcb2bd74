// Type declarations for assetjump/web/player.js (no runtime code).

/** node.extras.assetjump of an analysis asset (three.js: mesh.userData.assetjump) with its
 * arrays: format-version-3 files keep weights, times, the jump map and the loop table in
 * the buffer, filled in by loadAnalysis / inflateAnalysis. */
export interface AssetJumpExtras {
  kind: "analysis";
  nFrames: number;
  nComponents: number;
  frameRate: number;
  weights: number[][];
  weightRemap: { offset: number[]; scale: number[] };
  clips: { name: string; start: number; stop: number }[];
  jumpMap: { indptr: number[]; indices: number[]; data: number[]; costs?: number[] };
  targets?: { first: number; count: number };
  loopTable?: { maxLength: number; lengths: number[]; costs: number[]; jumpOffsets: number[];
                jumps: [number, number][] };
  player?: { history?: number; window?: number; steerStep?: number;
             generateDefaults?: Record<string, string | number | boolean | null> };
  [key: string]: unknown;
}

/** A schedule target: a clip name, "start-stop" or [start, stop) frames. */
export type Target = string | [number, number];
/** "walk:200,run:100,idle" or [["walk", 200], [[10, 50], 100], "idle"]. */
export type Schedule = string | (string | [Target, number | null])[];
export type Seed = number | bigint | string;

export interface WalkOptions {
  seed?: Seed;
  schedule?: Schedule | null;
  blend?: number | "auto";
  blendMode?: "crossfade" | "freeze";
  history?: number;
  maxBlend?: number;
  start?: number | string;
}

export interface Transition {
  start: number;
  from: number;
  to: number;
  blend: number;
  cost: number;
}

export interface Path {
  /** Input frame shown by each output frame, -1 inside a blend (Sequence.source_frames). */
  sourceFrames: Int32Array;
  newFrames: Int32Array;
  oldFrames: Int32Array;
  alpha: Float64Array;
  transitions: Transition[];
  /** Row-major (nFrames, nComponents) when options.weights is true. */
  weights?: Float32Array;
  nComponents: number;
  frameRate: number;
  isLoop: boolean;
  options: Record<string, unknown>;
}

export function simulatePath(
  extras: AssetJumpExtras,
  options: WalkOptions & { nFrames?: number; loopLength?: number; weights?: boolean },
): Path;

export function parseSchedule(
  extras: AssetJumpExtras,
  schedule: Schedule,
): { name: string; frames: number | null; target: [number, number] }[];

export interface PlayerState {
  time: number;
  frame: number;
  sourceFrame: number;
  pathFrame: number;
  clip: string | null;
  jumps: number;
}

export interface Player {
  update(): PlayerState;
  setTime(seconds: number): PlayerState;
  reset(): PlayerState;
  setSeed(seed: Seed): PlayerState;
  setSchedule(schedule: Schedule | null): PlayerState;
  steer(target: Target | null | undefined): PlayerState;
  setBlend(blend: number | "auto", blendMode?: "crossfade" | "freeze"): PlayerState;
  /** Play the fixed loop of n output frames cyclically; null: endless random play. */
  setLoop(n: number | null): PlayerState;
  /** Frames of one period in loop mode, else 0. */
  readonly loopLength: number;
  /** Output frames held in memory (a short history and what is generated ahead). */
  readonly buffered: number;
  /** The meshes driven (every part of the asset), each with the same influences. */
  readonly meshes: MeshLike[];
  speed: number;
  readonly state: PlayerState;
  readonly options: Record<string, unknown>;
  readonly clips: { name: string; start: number; stop: number }[];
  readonly frameRate: number;
  readonly nComponents: number;
}

export interface MeshLike {
  userData?: { assetjump?: AssetJumpExtras };
  morphTargetInfluences?: number[];
  morphTargetDictionary?: Record<string, number>;
  /** three.js Object3D.traverse: a scene or group is searched for the part meshes. */
  traverse?: (fn: (o: MeshLike) => void) => void;
}

/** `target`: gltf.scene (every part mesh is driven) or one Mesh (only it is driven). */
export function createPlayer(
  target: MeshLike,
  options?: WalkOptions & {
    clock?: () => number;
    speed?: number;
    interpolate?: boolean;
    loopLength?: number | null;
    extras?: AssetJumpExtras;
    meshes?: MeshLike[];
  },
): Player;

export class PCG32 {
  constructor(seed?: Seed, stream?: number);
  readonly state: bigint;
  nextUint32(): number;
  uniform(): number;
}

export class AssetJumpPlayerError extends Error {}
export function prepare(extras: AssetJumpExtras): unknown;
export const PCG32_STREAM: number;
export const DEFAULT_STEER_STEP: number;
export const BLEND_MODES: readonly ["crossfade", "freeze"];

/** Stored kind of each array a format-version-3 block keeps in the buffer. */
export const BINARY_ARRAYS: Readonly<Record<string, "float32" | "float64" | "uint" | "uint2">>;

/**
 * The block with its buffer-stored arrays filled in (format version 3; earlier blocks are
 * returned as they are). `accessors`: the document's accessors JSON; `getArray(i)`: the
 * decoded typed array of accessor i.
 */
export function inflateAnalysis(
  block: Record<string, unknown>,
  accessors: { name?: string }[] | undefined,
  getArray: (index: number) => Promise<ArrayLike<number>> | ArrayLike<number>,
): Promise<AssetJumpExtras>;

/** After three.js GLTFLoader: fills in `userData.assetjump` of the analysis object(s)
 * through `gltf.parser.getDependency("accessor", i)`; returns the block or null. */
export function loadAnalysis(gltf: {
  parser: { json: { accessors?: { name?: string }[] };
            getDependency(type: "accessor", index: number): Promise<{ array: ArrayLike<number> }> };
  scene: MeshLike;
}): Promise<AssetJumpExtras | null>;

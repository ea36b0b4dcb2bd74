// The analysis block of a glTF/GLB file for the Node tests, with the arrays a
// format-version-3 writer keeps in the buffer filled in by player.js inflateAnalysis:
// accessors are decoded here (plain and EXT_meshopt_compression views, the latter with
// meshoptimizer's own decoder), independently of assetjump's Python reader.
import { readFileSync } from "node:fs";
import path from "node:path";
import { MeshoptDecoder } from "meshoptimizer";
import { inflateAnalysis } from "../../assetjump/web/player.js";

const CTYPES = { 5120: Int8Array, 5121: Uint8Array, 5122: Int16Array, 5123: Uint16Array, 5125: Uint32Array, 5126: Float32Array };
const NCOMP = { SCALAR: 1, VEC2: 2, VEC3: 3, VEC4: 4 };

export function readGltf(file) {
  const raw = readFileSync(file);
  if (raw.readUInt32LE(0) === 0x46546c67) {
    const n = raw.readUInt32LE(12);
    const json = JSON.parse(raw.subarray(20, 20 + n).toString("utf8"));
    const bin = raw.length > 20 + n ? raw.subarray(20 + n + 8, 20 + n + 8 + raw.readUInt32LE(20 + n)) : null;
    return { json, buffers: (json.buffers || []).map((b, i) => (i === 0 && !b.uri ? bin : null)) };
  }
  const json = JSON.parse(raw.toString("utf8"));
  const buffers = (json.buffers || []).map((b) => {
    if (!b.uri) return null;
    if (b.uri.startsWith("data:")) return Buffer.from(b.uri.split(",", 2)[1], "base64");
    return readFileSync(path.join(path.dirname(file), decodeURIComponent(b.uri)));
  });
  return { json, buffers };
}

function viewBytes(doc, vi) {
  const bv = doc.json.bufferViews[vi];
  const ext = bv.extensions && bv.extensions.EXT_meshopt_compression;
  if (ext) {
    const src = doc.buffers[ext.buffer];
    const out = new Uint8Array(ext.count * ext.byteStride);
    MeshoptDecoder.decodeGltfBuffer(out, ext.count, ext.byteStride,
      new Uint8Array(src.buffer, src.byteOffset + (ext.byteOffset || 0), ext.byteLength),
      ext.mode, ext.filter || "NONE");
    return out;
  }
  const src = doc.buffers[bv.buffer];
  return new Uint8Array(src.buffer, src.byteOffset + (bv.byteOffset || 0), bv.byteLength);
}

/** Accessor `i` as a fresh typed array of its component type (no sparse, tightly packed). */
export function accessorArray(doc, i) {
  const a = doc.json.accessors[i];
  const T = CTYPES[a.componentType];
  const n = a.count * NCOMP[a.type];
  const bytes = viewBytes(doc, a.bufferView);
  const start = a.byteOffset || 0;
  return new T(bytes.slice(start, start + n * T.BYTES_PER_ELEMENT).buffer);
}

export async function analysisBlock(file) {
  await MeshoptDecoder.ready;
  const doc = readGltf(file);
  const node = (doc.json.nodes || []).find((nd) => nd.extras && nd.extras.assetjump && nd.extras.assetjump.kind === "analysis");
  if (!node) throw new Error("no analysis block in node extras");
  return inflateAnalysis(node.extras.assetjump, doc.json.accessors, (i) => accessorArray(doc, i));
}

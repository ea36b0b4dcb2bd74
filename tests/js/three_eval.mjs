// Evaluate a glTF/GLB's animations with three.js in Node (GLTFLoader + AnimationMixer), for
// the reader-vs-three.js equality tests (tests/test_gltf_whole_asset.py).
// Usage: node three_eval.mjs JOB.json OUT.json
//   JOB: {"file": "a.glb", "queries": [{"animation": 0, "times": [0.1, 0.5]}, ...]}
//   OUT: [[{"NODE/MESH/PRIMITIVE": base64 float32 world positions (count x 3), ...} per time]
//         per query]
// Every query starts from the rest pose; one action plays once (clamped at its end), as a
// player shows the clip at time t. Positions: SkinnedMesh/Mesh.getVertexPosition (morph
// targets and skinning) then matrixWorld. Images are dropped before parsing: Node has no
// image decoder, and textures do not move vertices.
import { readFileSync, writeFileSync } from "node:fs";
import * as THREE from "three";
import { GLTFLoader } from "three/examples/jsm/loaders/GLTFLoader.js";

function withoutImages(doc) {
  delete doc.images;
  delete doc.textures;
  delete doc.samplers;
  if (doc.materials) doc.materials = doc.materials.map(() => ({}));
  return doc;
}

function load(path) {
  const raw = readFileSync(path);
  if (raw.readUInt32LE(0) !== 0x46546c67) {
    return JSON.stringify(withoutImages(JSON.parse(raw.toString("utf8"))));
  }
  const jsonLength = raw.readUInt32LE(12);
  const doc = withoutImages(JSON.parse(raw.subarray(20, 20 + jsonLength).toString("utf8")));
  let json = Buffer.from(JSON.stringify(doc), "utf8");
  json = Buffer.concat([json, Buffer.alloc((4 - (json.length % 4)) % 4, 0x20)]);
  const rest = raw.subarray(20 + jsonLength);
  const header = Buffer.alloc(20);
  header.writeUInt32LE(0x46546c67, 0);
  header.writeUInt32LE(2, 4);
  header.writeUInt32LE(20 + json.length + rest.length, 8);
  header.writeUInt32LE(json.length, 12);
  header.writeUInt32LE(0x4e4f534a, 16);
  const glb = Buffer.concat([header, json, rest]);
  return glb.buffer.slice(glb.byteOffset, glb.byteOffset + glb.byteLength);
}

const [jobPath, outPath] = process.argv.slice(2);
const job = JSON.parse(readFileSync(jobPath, "utf8"));
const gltf = await new Promise((resolve, reject) =>
  new GLTFLoader().parse(load(job.file), "", resolve, reject));
const scene = gltf.scene;
const assoc = gltf.parser.associations;
const rest = [];
scene.traverse((o) => {
  rest.push([o, o.position.clone(), o.quaternion.clone(), o.scale.clone(),
    o.morphTargetInfluences ? o.morphTargetInfluences.slice() : null]);
});
// the loader's own node objects (a mesh shared by two nodes is cloned per node, and the
// clones share one association record, so associations alone cannot tell them apart)
const meshes = [];
const nodeDefs = gltf.parser.json.nodes || [];
for (let i = 0; i < nodeDefs.length; i++) {
  if (nodeDefs[i].mesh === undefined) continue;
  const obj = await gltf.parser.getDependency("node", i);
  const prims = obj.isMesh ? [obj] : obj.children.filter((c) => c.isMesh);
  prims.forEach((m, k) => {
    const a = assoc.get(m) || {};
    meshes.push([m, `${i}/${nodeDefs[i].mesh}/${a.primitives ?? k}`]);
  });
}

const out = [];
const v = new THREE.Vector3();
for (const q of job.queries) {
  const clip = gltf.animations[q.animation];
  const frames = [];
  for (const t of q.times) {
    for (const [o, p, r, s, m] of rest) {
      o.position.copy(p);
      o.quaternion.copy(r);
      o.scale.copy(s);
      if (m) for (let k = 0; k < m.length; k++) o.morphTargetInfluences[k] = m[k];
    }
    const mixer = new THREE.AnimationMixer(scene);
    const action = mixer.clipAction(clip);
    action.setLoop(THREE.LoopOnce, 1);
    action.clampWhenFinished = true;
    action.play();
    mixer.setTime(t);
    scene.updateMatrixWorld(true);
    const res = {};
    for (const [o, key] of meshes) {
      const n = o.geometry.attributes.position.count;
      const arr = new Float32Array(n * 3);
      for (let i = 0; i < n; i++) {
        o.getVertexPosition(i, v);
        v.applyMatrix4(o.matrixWorld);
        arr[3 * i] = v.x;
        arr[3 * i + 1] = v.y;
        arr[3 * i + 2] = v.z;
      }
      res[key] = Buffer.from(arr.buffer).toString("base64");
    }
    frames.push(res);
    mixer.stopAllAction();
    mixer.uncacheRoot(scene);
  }
  out.push(frames);
}
writeFileSync(outPath, JSON.stringify(out));

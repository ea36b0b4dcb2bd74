// The reference decoder for the compressed-glTF tests: glTF Transform reads a file with
// its Draco (draco3dgltf) and meshopt (meshoptimizer) decoders, drops the compression
// extensions, dequantizes vertex attributes to float and writes a plain GLB.
// Usage: node decompress.mjs IN.glb OUT.glb [IN2.glb OUT2.glb ...]
import { NodeIO } from "@gltf-transform/core";
import { ALL_EXTENSIONS } from "@gltf-transform/extensions";
import { dequantize } from "@gltf-transform/functions";
import draco3d from "draco3dgltf";
import { MeshoptDecoder } from "meshoptimizer";

const COMPRESSION = ["KHR_draco_mesh_compression", "EXT_meshopt_compression",
  "KHR_meshopt_compression", "KHR_mesh_quantization"];

await MeshoptDecoder.ready;
const io = new NodeIO()
  .registerExtensions(ALL_EXTENSIONS)
  .registerDependencies({
    "draco3d.decoder": await draco3d.createDecoderModule(),
    "meshopt.decoder": MeshoptDecoder,
  });

const args = process.argv.slice(2);
for (let i = 0; i + 1 < args.length; i += 2) {
  const doc = await io.read(args[i]);
  for (const ext of doc.getRoot().listExtensionsUsed()) {
    if (COMPRESSION.includes(ext.extensionName)) ext.dispose();
  }
  await doc.transform(dequantize({ pattern: /^(POSITION|NORMAL|TANGENT|TEXCOORD_\d+)$/ }));
  await io.write(args[i + 1], doc);
}

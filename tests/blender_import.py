"""Run inside Blender: import a glTF with Blender's own importer and print vertex positions.

Usage: blender -b --factory-startup --python tests/blender_import.py -- FILE.glb OUT.json
       WEIGHTS_JSON

WEIGHTS_JSON: a JSON list of shape-key values (one per morph target); the first mesh
object with shape keys gets them, and its evaluated world-space vertices (converted back to
glTF's Y-up) are written to OUT.json with the shape key names. Every mesh object with
shape keys gets the same values, and ``objects`` lists each of them (name, evaluated
world-space points), with the file's material and image counts: a multi-part analysis is
one set of weights driving every part mesh.
"""

import json
import sys

import bpy
import numpy

# Debian's Blender 3.4.1 importer calls numpy.bool, removed in the numpy 1.24 it ships with
# (the importer fails on every file without this; it is no part of what is tested)
if not hasattr(numpy, "bool") or numpy.bool is not bool:
    numpy.bool = bool

args = sys.argv[sys.argv.index("--") + 1:]
path, out, weights = args[0], args[1], json.loads(args[2])
bpy.ops.wm.read_factory_settings(use_empty=True)
result = {"ok": False}
try:
    bpy.ops.import_scene.gltf(filepath=path)
    shaped = [o for o in bpy.context.scene.objects
              if o.type == "MESH" and o.data.shape_keys is not None]
    for obj in shaped:
        keys = [k for k in obj.data.shape_keys.key_blocks
                if k != obj.data.shape_keys.reference_key]
        for k, w in zip(keys, weights):
            # the importer widens a key's slider range only to the first key of each
            # animation (io_scene_gltf2 animation_weight.py, ``coords[1:2]``) and Blender
            # clamps values to it: widen it as a user must for weights above 1
            k.slider_min = min(k.slider_min, w)
            k.slider_max = max(k.slider_max, w)
            k.value = w
    deps = bpy.context.evaluated_depsgraph_get()

    def world_points(obj):
        ev = obj.evaluated_get(deps)
        mesh = ev.to_mesh()
        m = ev.matrix_world
        pts = []
        for v in mesh.vertices:
            p = m @ v.co
            pts.append([p.x, p.z, -p.y])  # Blender Z-up -> glTF Y-up
        ev.to_mesh_clear()
        return pts

    obj = shaped[0]
    keys = [k for k in obj.data.shape_keys.key_blocks if k != obj.data.shape_keys.reference_key]
    result = {"ok": True, "names": [k.name for k in keys], "points": world_points(obj),
              "ranges": [[k.slider_min, k.slider_max] for k in keys],
              "objects": [{"name": o.name, "points": world_points(o),
                           "materials": sorted(s.material.name for s in o.material_slots
                                               if s.material is not None),
                           "uv_layers": len(o.data.uv_layers)} for o in shaped],
              "n_materials": len(bpy.data.materials), "n_images": len(bpy.data.images)}
except Exception as exc:  # report, do not hang Blender
    result = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
with open(out, "w") as fh:
    json.dump(result, fh)

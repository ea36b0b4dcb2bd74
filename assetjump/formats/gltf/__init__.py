"""glTF 2.0 (.gltf, .glb): morph and skinned animations in; analyses and sequences out.

Modules: :mod:`.reading` (scene, parts, sampling), :mod:`.skin` (skinning and node
transforms), :mod:`.accessors` (the document and its typed accessors), :mod:`.extras` (the
``extras.assetjump`` block and ``read_analysis``), :mod:`.writing` (documents out),
:mod:`.build` (buffers and accessors for writing), :mod:`.validation` (Khronos validator and
assetjump's rules).

Reading
    The selected mesh node's primitives are merged into one topology (vertex order:
    primitives in order, each primitive's vertices in accessor order; primitives sharing
    their vertex accessors share vertices). Morph weights come from ``weights`` channels,
    node transforms from TRS channels (LINEAR with quaternion slerp, STEP, CUBICSPLINE);
    skinned meshes are baked by linear blend skinning. Every glTF animation that moves the
    mesh becomes one :class:`~assetjump.Clip`. Frames are the keyframe times when all
    selected keys lie on one uniform grid, else samples at ``fps`` (default 30).
    Positions are in world space (the node's world transform, or the skeleton for skinned
    meshes, as a viewer shows them); ``space="local"`` keeps mesh space for unskinned meshes.

Writing (one self-contained file; GLB or .gltf with an embedded base64 buffer, by suffix)
    - Analysis: base = mean with each component's weights remapped to [0, 1] (DCC importers
      clamp morph weights: Blender to >= 0, Godot to [-1, 1]), one morph target per
      eigenframe (POSITION with min/max, NORMAL deltas), ``mesh.extras.targetNames``, one
      weights animation per clip reproducing the original frames, and the jump map, loop
      table, weight remap, per-frame weights and everything else in ``node.extras.assetjump``
      (JSON Schema: ``assetjump/schemas/gltf/assetjump-extras.schema.json``).
    - Sequence: the same morph targets, one weights animation (a loop gets a closing key
      equal to its first so engines loop seamlessly); ``bake="points"`` instead stores each
      frame as a morph target played by one-hot (sparse) weights.
    - Animation: baked per-frame positions as morph targets, one glTF animation per clip.

Weights in files: ``influence[k] = (w[k] - offset[k]) / scale[k]`` with ``weightRemap``
from the extras block; ``read_analysis`` undoes the remap.
"""

from __future__ import annotations

from .extras import FORMAT_VERSION, GENERATOR, SCHEMA_NAME, analysis_node, read_analysis
from .reading import read
from .validation import (
                         extras_messages,
                         khronos_validate,
                         khronos_validate_many,
                         schema_path,
                         validate,
)
from .writing import MAX_POINT_BAKE_KEYS, write

__all__ = ["FORMAT_VERSION", "GENERATOR", "MAX_POINT_BAKE_KEYS", "SCHEMA_NAME", "SUFFIXES",
           "analysis_node", "extras_messages", "khronos_validate", "khronos_validate_many",
           "read", "read_analysis", "schema_path", "validate", "write"]

SUFFIXES = (".gltf", ".glb")

"""glTF 2.0 (.gltf, .glb): morph and skinned animations in; analyses and sequences out.

Modules: :mod:`.reading` (scene, parts, sampling), :mod:`.skin` (skinning and node
transforms), :mod:`.accessors` (the document and its typed accessors), :mod:`.extras` (the
``extras.assetjump`` block and ``read_analysis``), :mod:`.writing` (documents out),
:mod:`.build` (buffers and accessors for writing), :mod:`.validation` (Khronos validator and
assetjump's rules).

Reading
    The whole animated asset: every mesh node of the default scene whose world-space
    geometry some animation changes (morph weights; skins; TRS of the node, an ancestor, a
    joint or a joint's ancestor, so rigid parts count) is read into one animation. Point
    order: those nodes depth first in scene order, each node's primitives in order
    (primitives sharing their vertex accessors share vertices), one ``Part`` per (node,
    mesh, primitive). Every glTF animation that moves a part is one
    :class:`~assetjump.Clip`, all sampled at one frame rate: the key grid when every clip
    shares one of >= 10 keys/s, else 30 fps (``fps=`` overrides), interpolated between keys
    as a player does (LINEAR with slerp, STEP, CUBICSPLINE). Skins and node transforms are
    matrix products per block of frames (float32, float64 when that would not be within
    1e-6 of the bounding box). Positions are in world space; ``space="local"`` keeps mesh
    space for unskinned parts; ``mesh=`` reads a single mesh node.

Writing (GLB or .gltf with an embedded base64 buffer, by suffix)
    - Analyses and sequences read from a glTF file start from that document (``metadata
      ["source"]``): materials, textures, images, samplers, UV sets, vertex colours, other
      nodes and meshes, cameras, lights, extensions, the scene graph and the copyright are
      kept (our generator appended). Each part (:attr:`~assetjump.Animation.parts`)
      becomes a primitive of a morph mesh on its node (positions are world space: a node
      whose world transform is not the identity moves to the scene root at the identity
      when it is a leaf and no joint, as a prop on a hand, and otherwise keeps its place
      while the mesh goes on a new root node of the same name); the primitives of
      one node form one mesh, one weights channel per part mesh, all channels of a clip on
      one sampler. Skins and channels baked into the parts are dropped (with the accessors
      only they used); other channels stay in their clip. ``partMeshes`` in the block lists
      where each part went. Images stay in the GLB's buffer, or are copied beside a
      ``.gltf`` under the same relative URIs; unsafe source URIs are refused. Without a
      glTF source the document is standalone (one mesh node).
    - Analysis: base = mean with each component's weights remapped to [0, 1] (DCC importers
      clamp morph weights: Blender to >= 0, Godot to [-1, 1]), one morph target per
      eigenframe (POSITION with min/max, NORMAL deltas scaled per vertex by the base
      normal's 1/|n| so engines' normalised sums follow the analysed normals; read back
      through ``accessors.normalScale``), ``mesh.extras.targetNames``, one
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

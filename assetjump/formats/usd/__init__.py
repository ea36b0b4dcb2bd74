"""OpenUSD format (usd-core): time-sampled and UsdSkel meshes in, analyses and sequences out.

Reading
    :func:`read` takes one animated ``UsdGeomMesh``: time-sampled ``points`` (normals from
    ``primvars:normals`` or ``normals``, vertex or faceVarying), or a UsdSkel-skinned mesh
    (joints and/or blend shapes), baked with ``UsdSkel.BakeSkinning`` into the stage's
    session layer so the file is never modified. :func:`read_analysis` restores an
    :class:`~assetjump.Analysis` from an asset written by :func:`write`.

Writing
    An Animation becomes a plain time-sampled mesh. An Analysis becomes a ``SkelRoot``
    asset that plays the compressed original in usdview: one identity joint, a Mesh whose
    rest points are the mean (plus folded weight offsets), one ``UsdSkelBlendShape`` per
    eigenframe and a ``SkelAnimation`` of the weights, remapped per component to [0, 1]
    (DCC importers clamp blend shape weights) with the ranges stored. Everything else
    (jump map, loop table, velocity basis, options, errors) is in ``assetjump:``
    attributes on the SkelRoot, described by the codeless ``AssetJumpAPI`` schema.
    A Sequence is baked as ``weights`` (a SkelAnimation over the same blend shapes) or
    ``points`` (plain mesh with points, normals and velocities). ``.usdz`` packages hold
    one usdc layer.

The ``AssetJumpAPI`` plugin is registered when this module is imported, before any stage
is opened (USD silently ignores schema plugins registered later); files do not need it.
Other USD tools load it from the environment, e.g. for usdview::

    PXR_PLUGINPATH_NAME="$(python3 -c 'import assetjump.formats.usd.schema as s; \
print(s.SCHEMA_DIR)')" usdview walk.jump.usda
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from collections.abc import Sequence as _Seq
from pathlib import Path
from typing import Any

from ...errors import WriteError

SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")
WRITES = ("animation", "analysis", "sequence")
DESCRIPTION = "OpenUSD: time-sampled or UsdSkel meshes; analysis as blend shapes"

__all__ = ["SUFFIXES", "read", "read_analysis", "validate", "write"]


def _register() -> None:
    from . import schema as _usd_schema

    _usd_schema.register()


_register()


def read(path: str | os.PathLike[str], *, mesh: str | None = None, root: str | None = None,
         clip: str | _Seq[str] | None = None, space: str = "local",
         fps: float | None = None, world_space: Any = None) -> Any:
    """Read the whole animated asset (or one mesh) as one :class:`~assetjump.Animation`.

    Every animated ``Mesh`` under the default prim (or under ``root``) is a *part*: meshes
    with time-sampled ``points``, meshes UsdSkel deforms (joints and/or blend shapes,
    baked with ``UsdSkel.BakeSkinning`` into the stage's session layer, so the file is
    never modified), and meshes moved by an animated transform of their own or of an
    ancestor. Meshes that never move are not read. The parts are read jointly: points
    concatenated in prim traversal order, face indices offset per part, one
    :class:`~assetjump.Part` each in ``Animation.parts`` (source ``{"prim": path}``,
    material = the bound material's path). Frames are every time code of the stage's
    range in steps of one code, as usdview plays it (keys in between are interpolated by
    USD), not only the authored samples.

    Parameters
    ----------
    path : path-like
        ``.usd``, ``.usda``, ``.usdc`` or ``.usdz``.
    mesh : str, optional
        Prim path of one mesh to read alone (it must be animated).
    root : str, optional
        Prim path whose subtree is read instead of the default prim's (without a default
        prim: the whole stage).
    clip : str or sequence of str, optional
        Clip name(s) (stored by assetjump as ``assetjump:clips:*``) to keep.
    space : {"local", "world"}
        The one option name for this in every format (glTF's ``space`` too):
        ``"world"`` applies the meshes' (animated) local-to-world transforms to points and
        normals; ``"local"`` (default) keeps mesh space and records the placement so a
        writer can restore it. World space is used anyway when a part's transform is
        animated or parts sit under different transforms. The former ``world_space=`` is
        refused with a message naming ``space``.
    fps : float, optional
        Override the stage's ``timeCodesPerSecond``.

    Returns
    -------
    Animation
        ``points`` float32 (n_frames, n_points, 3) with ``n_points`` the sum over the
        parts; ``times`` in seconds from ``startTimeCode``; ``parts``; ``metadata`` with
        ``source``, ``prim_path`` (the mesh, or the root read), ``up_axis``,
        ``meters_per_unit``, ``time_codes_per_second``, ``start_time_code``,
        ``time_codes`` (first, last), ``skinned``, ``space``, ``normals``, and
        ``local_to_world`` (16 floats) when local-space parts share a non-identity
        placement.

    Raises
    ------
    ReadError
        Unreadable file, no animated mesh, unknown ``mesh``/``root``, fewer than 3 frames,
        a part whose topology changes over time, NaN points.
    """
    from ...errors import ReadError
    from . import reading as _usd_read

    if world_space is not None:
        raise ReadError("the option world_space= is space= (space='world' or "
                        "space='local'), the same name as for glTF", path)
    if space not in ("local", "world"):
        raise ReadError(f"space: expected 'local' or 'world', got {space!r}", path)
    with _usd_errors(path):
        return _usd_read.read(Path(path), mesh=mesh, root=root, clip=clip,
                              world_space=space == "world", fps=fps)


def read_analysis(path: str | os.PathLike[str]) -> Any:
    """Read the :class:`~assetjump.Analysis` stored in an asset written by :func:`write`.

    Eigenframes, weights, jump map and loop table come back bit-exact (float32 data).
    """
    from . import reading as _usd_read

    with _usd_errors(path):
        return _usd_read.read_analysis(Path(path))


@contextlib.contextmanager
def _usd_errors(path: str | os.PathLike[str]) -> Iterator[None]:
    """A USD error raised anywhere in a read (a corrupt crate value is only unpacked when
    first read) becomes one ReadError."""
    from pxr import Tf

    from ...errors import ReadError
    from .common import tf_message

    try:
        yield
    except Tf.ErrorException as exc:
        raise ReadError(f"USD error: {tf_message(exc)}", path) from None


def write(obj: Any, path: str | os.PathLike[str], *, bake: str = "weights",
          flatten: bool = False) -> None:
    """Write an Animation, Analysis or Sequence to exactly one file at ``path``.

    An Analysis or Sequence read from a USD asset (``metadata["source"]`` and a ``{"prim":
    ...}`` part table) is written *over its source*: the output's root layer sublayers the
    source by a path relative to the output's folder and overrides only the part meshes
    (the mean as points, their slices of the eigenframes as blend shapes, a rigid binding
    to one assetjump skeleton and SkelAnimation, ``!resetXformStack!`` when the points are
    in world space), so materials, bindings, primvars, other prims and stage metadata are
    the source's. Otherwise a standalone ``SkelRoot`` asset is built.

    Parameters
    ----------
    obj : Animation, Analysis or Sequence
    path : path-like
        The suffix picks usda (text), usdc/usd (crate) or usdz. A ``.usdz`` over a source
        is flattened and packaged with every asset it names (textures), self-contained.
    bake : {"weights", "points"}
        Sequences only: a SkelAnimation of generated weights over the analysis' blend
        shapes (compact), or time-sampled points, normals, velocities.
    flatten : bool
        Over a source: write one layer holding the composed result (no sublayer; asset
        paths relative to the output's folder) for pipelines that want no reference.

    Output is deterministic: the same object and options give byte-identical files. The
    source is never modified.

    Raises
    ------
    WriteError
        Unknown object, bad ``bake``, a source asset path (texture) that cannot be
        resolved or read; nothing is written then.
    """
    from ...analysis.result import Analysis
    from ...animation import Animation
    from ...synthesis.sequence import Sequence
    from . import writing as _usd_write

    p = Path(path)
    if isinstance(obj, Sequence):
        _usd_write.write_sequence(obj, p, bake=bake, flatten=flatten)
        return
    if bake != "weights":
        raise WriteError("bake= applies to sequences only", p)
    if isinstance(obj, Analysis):
        _usd_write.write_analysis(obj, p, flatten=flatten)
    elif isinstance(obj, Animation):
        if flatten:
            raise WriteError("flatten= applies to analyses and sequences only", p)
        _usd_write.write_animation(obj, p)
    else:
        raise WriteError(f"USD cannot store {type(obj).__name__}", p)


def validate(path: str | os.PathLike[str]) -> list[dict[str, str]]:
    """Run every ``pxr.UsdValidation`` validator plus assetjump's rules on a file.

    assetjump's rules (registered as UsdValidation validators ``assetjump:*``): jump map
    rows sum to 1, eigenframe counts agree everywhere, blend shape weights in [0, 1], loops
    are playable cycles of their length.

    Returns
    -------
    list of dict
        ``{"severity": "error" | "warning", "code": str, "message": str}``, errors first.
    """
    from . import validation as _usd_validate

    return _usd_validate.validate(Path(path))

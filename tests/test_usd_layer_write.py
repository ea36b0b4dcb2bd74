"""USD writes over a source: deterministic bytes, and the layer authored at the Sdf level
holds what USD's schema calls would author (the parts' overrides, blend shapes, samples)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import assetjump.formats.usd  # noqa: F401  (registers the schema before stages open)

ROOT = Path(__file__).resolve().parents[1]


def _source(path: Path, n_parts: int, n_points: int, n_frames: int) -> Path:
    """Time-sampled parts under one Xform, written as a usdc (the benchmark's fixture)."""
    from test_usd_read_composed import _mesh, _new

    stage = _new(path, 0, n_frames - 1)
    for k in range(n_parts):
        _mesh(stage, f"/Asset/Part{k:02d}", n_points // n_parts, range(n_frames), k)
    stage.GetRootLayer().Save()
    return path


_WRITE = """
import sys
import assetjump as aj
an = aj.analyze(aj.read(sys.argv[1]), n_components=3, n_velocity_components=2)
aj.write(an, sys.argv[2])
aj.write(aj.generate(an, n_frames=20, seed=1), sys.argv[3])
"""


def test_layers_over_a_usdc_source_are_the_same_bytes_in_every_process(tmp_path: Path
                                                                        ) -> None:
    # a usdc source lists its layer metadata in a different order in every process; the
    # layer copies it in sorted order
    from pxr import Sdf, UsdGeom

    src = _source(tmp_path / "src.usdc", 3, 60, 12)
    layer = Sdf.Layer.FindOrOpen(str(src))
    layer.documentation, layer.comment = "three parts", "for a test"
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.metersPerUnit, 0.01)
    layer.Save()
    assert len(set(layer.pseudoRoot.ListInfoKeys()) - {"timeCodesPerSecond", "startTimeCode",
                                                       "endTimeCode"}) == 5
    outs = []
    for run in range(3):
        an, seq = tmp_path / f"an{run}.usdc", tmp_path / f"seq{run}.usdc"
        subprocess.run([sys.executable, "-c", _WRITE, str(src), str(an), str(seq)],
                       check=True, cwd=ROOT, env={"PYTHONPATH": str(ROOT), "PATH": ""})
        outs.append((an.read_bytes(), seq.read_bytes()))
    assert outs[0] == outs[1] == outs[2]


# -- the Sdf-level authoring against the schema calls it replaces --------------------------

def _usd_author(stage, mesh, shapes, a: int, b: int, prefix: str) -> None:  # type: ignore[no-untyped-def]
    """The blend shapes of points [a, b) through UsdGeom/UsdSkel schema calls (the
    writer's former code, kept here as the oracle)."""
    from pxr import UsdGeom, UsdSkel, Vt

    from assetjump.formats.usd.writing import _conservative_bounds, _extent

    from_numpy = Vt.Vec3fArray.FromNumpy
    mesh.CreatePointsAttr().Set(from_numpy(np.ascontiguousarray(shapes.rest[a:b])))
    mesh.CreateNormalsAttr().Set(from_numpy(np.ascontiguousarray(shapes.nrest[a:b])))
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    lo, hi = _conservative_bounds(shapes.rest64[a:b], shapes.offsets[:, a:b], shapes.wmax)
    mesh.CreateExtentAttr().Set(_extent(lo, hi))
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateBlendShapesAttr().Set(Vt.TokenArray(shapes.names))
    targets = []
    for k, name in enumerate(shapes.names):
        bs = UsdSkel.BlendShape.Define(stage, mesh.GetPath().AppendChild(prefix + name))
        bs.CreateOffsetsAttr().Set(from_numpy(np.ascontiguousarray(shapes.offsets[k, a:b])))
        bs.CreateNormalOffsetsAttr().Set(from_numpy(
            np.ascontiguousarray(shapes.noffsets[k, a:b])))
        targets.append(bs.GetPath())
    binding.CreateBlendShapeTargetsRel().SetTargets(targets)


def _usd_bind(prim, skel) -> None:  # type: ignore[no-untyped-def]
    from pxr import Gf, UsdSkel, Vt

    binding = UsdSkel.BindingAPI.Apply(prim)
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateJointIndicesPrimvar(True, 1).Set(Vt.IntArray([0]))
    binding.CreateJointWeightsPrimvar(True, 1).Set(Vt.FloatArray([1.0]))
    binding.CreateGeomBindTransformAttr().Set(Gf.Matrix4d(1))


def _usd_samples(meshes, tc, points) -> None:  # type: ignore[no-untyped-def]
    from pxr import Sdf, UsdGeom, Vt

    attrs = [(m.CreatePointsAttr(), m.CreateExtentAttr()) for m, _ in meshes]
    normals = []
    for m, _ in meshes:
        normals.append(m.CreateNormalsAttr())
        m.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    with Sdf.ChangeBlock():
        for (_, (a, b)), (pa, ea), na in zip(meshes, attrs, normals):
            for i, t in enumerate(tc):
                v = Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(points[i, a:b]))
                pa.Set(v, float(t))
                ea.Set(UsdGeom.PointBased.ComputeExtent(v), float(t))
                na.Set(v, float(t))


def _stages(suffix: str):  # type: ignore[no-untyped-def]
    from pxr import Sdf, Usd

    out = []
    for _ in range(2):
        layer = Sdf.Layer.CreateAnonymous("x" + suffix)
        out.append((layer, Usd.Stage.Open(layer)))
    return out


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_sdf_authoring_writes_what_the_schema_calls_write(tmp_path: Path, suffix: str
                                                          ) -> None:
    from types import SimpleNamespace

    from pxr import Sdf, UsdGeom, UsdSkel, Vt

    from assetjump.formats.usd import layering, writing

    rng = np.random.default_rng(5)
    c, n = 3, 50
    an = SimpleNamespace(n_components=c, eigenframes=rng.normal(size=(c, n, 3)),
                         mean=rng.normal(size=(n, 3)), normal_mean=rng.normal(size=(n, 3)),
                         normal_offsets=rng.normal(size=(c, n, 3)))
    weights = rng.random((7, c)).astype(np.float32)
    shapes = writing._Shapes(an, np.zeros(c, np.float32), np.ones(c, np.float32), weights)
    tc = np.arange(7.0)
    points = rng.normal(size=(7, n, 3)).astype(np.float32)
    ranges = [(0, 20), (20, 50)]
    written = []
    for k, (layer, stage) in enumerate(_stages(suffix)):
        root = UsdGeom.Xform.Define(stage, "/Asset")
        meshes = [UsdGeom.Mesh.Define(stage, f"/Asset/Part{i}") for i in range(2)]
        seqs = [UsdGeom.Mesh.Define(stage, f"/Asset/Seq{i}") for i in range(2)]
        if k == 0:  # the schema calls
            skel = layering.skeleton(stage, root.GetPath(), shapes.names, None, tc)
            anim = UsdSkel.Animation.Define(
                stage, root.GetPath().AppendChild(layering.PREFIX + "animation"))
            anim.CreateBlendShapesAttr().Set(Vt.TokenArray(shapes.names))
            w = anim.CreateBlendShapeWeightsAttr()
            with Sdf.ChangeBlock():
                for i, t in enumerate(tc):
                    w.Set(Vt.FloatArray.FromNumpy(weights[i]), float(t))
            UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets(
                [anim.GetPath()])
            for m, (a, b) in zip(meshes, ranges):
                _usd_bind(m.GetPrim(), skel)
                _usd_author(stage, m, shapes, a, b, "aj_")
            _usd_samples(list(zip(seqs, ranges)), tc, points)
        else:  # the writer's Sdf-level authoring
            skel = layering.skeleton(stage, root.GetPath(), shapes.names, weights, tc)
            with Sdf.ChangeBlock():
                for m, (a, b) in zip(meshes, ranges):
                    layering.bind_rigidly(m.GetPrim(), skel)
                    shapes.author(stage, m, a, b, "aj_")
            frames = iter([(0, points, points, None)])
            writing._sample_meshes([(m, a, b) for m, (a, b) in zip(seqs, ranges)], tc,
                                   frames)
        out = tmp_path / f"{k}{suffix}"
        assert layer.Export(str(out))
        written.append(out.read_bytes())
    if suffix == ".usda":
        assert written[0].decode() == written[1].decode()
    assert written[0] == written[1]


def test_extent_rounds_float64_corners_as_gf_vec3f() -> None:
    # the writer builds extents with one FromNumpy; Gf.Vec3f (the former code) is the oracle
    from pxr import Gf

    from assetjump.formats.usd.writing import _extent

    rng = np.random.default_rng(5)
    corners = rng.normal(0, 1e3, (200, 2, 3)) * rng.choice([1e-30, 1e-3, 1.0, 1e30], (200, 1, 1))
    # halfway between two float32 neighbours: round-half-to-even in both
    f = np.float32(1.5)
    half = (np.float64(f) + np.float64(np.nextafter(f, np.float32(2)))) / 2
    corners[0] = [[half, -half, 0.0], [1.0, 2.0, 3.0]]
    for lo, hi in corners:
        got = list(_extent(lo, hi))
        assert got == [Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]


@given(st.integers(1, 6), st.lists(st.integers(1, 40), min_size=1, max_size=6),
       st.integers(0, 2**32 - 1))
@settings(max_examples=60, deadline=None)
def test_part_extents_from_the_whole_asset_point_bounds_are_the_slice_bounds(
        n_components: int, sizes: list[int], seed: int) -> None:
    # the writer computes the per-point bounds once for all parts and reduces each part's
    # rows; the part's own computation (the former code) must give the same bits
    from assetjump.formats.usd.writing import _conservative_bounds, _point_bounds

    rng = np.random.default_rng(seed)
    n = sum(sizes)
    rest = rng.normal(0, 10, (n, 3))
    offsets = (rng.normal(0, 1, (n_components, n, 3))
               * rng.choice([1e-6, 1.0, 1e6], (n_components, 1, 1))).astype(np.float32)
    wmax = rng.uniform(0, 1, n_components).astype(np.float32)
    lo_points, hi_points = _point_bounds(rest, offsets, wmax)
    a = 0
    for size in sizes:
        b = a + size
        lo, hi = _conservative_bounds(rest[a:b], offsets[:, a:b], wmax)
        assert lo.tobytes() == lo_points[a:b].min(axis=0).tobytes()
        assert hi.tobytes() == hi_points[a:b].max(axis=0).tobytes()
        a = b


@pytest.mark.parametrize("existing", [None, "explicit", "prepended"])
def test_apply_schema_lists_the_schema_as_usd_does(existing):
    """The Sdf-level apply_schema leaves the same apiSchemas list op as UsdPrim.ApplyAPI,
    whatever list op the spec already holds (an explicit one is extended, not replaced)."""
    from pxr import Sdf, Usd

    from assetjump.formats.usd import layering

    ops = []
    for k in range(2):
        stage = Usd.Stage.CreateInMemory()
        prim = stage.DefinePrim("/A")
        spec = stage.GetRootLayer().GetPrimAtPath("/A")
        if existing is not None:
            op = Sdf.TokenListOp()
            setattr(op, f"{existing}Items", ["MaterialBindingAPI"])
            spec.SetInfo("apiSchemas", op)
        if k == 0:
            prim.ApplyAPI("SkelBindingAPI")
        else:
            layering.apply_schema(spec, "SkelBindingAPI")
        ops.append(spec.GetInfo("apiSchemas"))
    assert ops[0] == ops[1], ops


@pytest.mark.parametrize("existing", [None, "explicit", "prepended"])
@pytest.mark.parametrize("targets", [[], ["/T/A"], ["/T/A", "/T/B"]])
def test_set_targets_authors_what_usd_set_targets_authors(existing, targets):
    """The Sdf-level set_targets leaves the relationship USD's SetTargets leaves, for a
    new relationship (``new=True``: no lookup, and explicit items set without clearing
    first unless there are none) and for one already in the layer (explicit or not)."""
    from pxr import Sdf, Usd

    from assetjump.formats.usd import layering

    paths = [Sdf.Path(t) for t in targets]
    texts = []
    for k in range(3):
        stage = Usd.Stage.CreateInMemory()
        prim = stage.DefinePrim("/A")
        layer = stage.GetRootLayer()
        if existing is not None:
            rel = prim.CreateRelationship("r", False)
            if existing == "explicit":
                rel.SetTargets([Sdf.Path("/T/Old")])
            else:
                rel.AddTarget("/T/Old", Usd.ListPositionFrontOfPrependList)
        spec = layer.GetPrimAtPath("/A")
        if k == 0:
            prim.CreateRelationship("r", False).SetTargets(paths)
        else:
            layering.set_targets(spec, "r", paths, new=(k == 2 and existing is None))
        texts.append(layer.ExportToString())
    assert texts[0] == texts[1] == texts[2], texts


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_a_new_rigid_binding_is_the_same_bytes_as_a_looked_up_one(tmp_path: Path,
                                                                  suffix: str) -> None:
    # the layered writer binds its just-made overrides with new=True (no lookups)
    from pxr import Sdf, UsdGeom

    from assetjump.formats.usd import layering

    written = []
    for k, (layer, stage) in enumerate(_stages(suffix)):
        root = UsdGeom.Xform.Define(stage, "/Asset")
        skel = layering.skeleton(stage, root.GetPath(), ["a"], None, np.arange(3.0))
        prims = [stage.OverridePrim(f"/Asset/Part{i}") for i in range(3)]
        with Sdf.ChangeBlock():
            for prim in prims:
                spec = layering.bind_rigidly(prim, skel, new=k == 1)
                layering.set_targets(spec, "skel:blendShapeTargets", [], new=k == 1)
                layering.set_targets(spec, "skel:blendShapeTargets",
                                     [spec.path.AppendChild("bs")])
        out = tmp_path / f"{k}{suffix}"
        assert layer.Export(str(out))
        written.append(out.read_bytes())
    assert written[0] == written[1]


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
@pytest.mark.parametrize("source", ["parts", "openusd/lbs.usda", "RiggedFigure.usdz",
                                    "openusd/blendshapes.usda"])
def test_blend_shapes_made_after_the_stage_closes_are_the_same_bytes(
        tmp_path: Path, suffix: str, source: str, monkeypatch: pytest.MonkeyPatch) -> None:
    # over a source the part meshes' blend shape prims are created once the output stage
    # is closed (Written.later), their relationship set once by _override_mesh
    # (Written.targets); created at once, inside the change block, they are the same file
    from conftest import data_file

    import assetjump as aj
    from assetjump.formats.usd import layering, writing

    src = (_source(tmp_path / "src.usdc", 4, 80, 10) if source == "parts"
           else data_file("usd", *source.split("/")))
    anim = aj.read(src)
    an = aj.analyze(anim, n_components=min(4, anim.n_frames - 2), n_velocity_components=2)
    seq = aj.generate(an, n_frames=15, seed=2)
    made = []
    orig = writing._Shapes.author

    def at_once(self, stage, mesh, a, b, prefix="", later=None,  # type: ignore[no-untyped-def]
                targets_set=False):
        made.append(later is not None and targets_set)
        orig(self, stage, mesh, a, b, prefix, None, targets_set)

    def as_before(self, stage, mesh, a, b, prefix="", later=None,  # type: ignore[no-untyped-def]
                  targets_set=False):
        orig(self, stage, mesh, a, b, prefix, None, False)

    orig_override = layering._override_mesh

    def emptied(stage, src, path, skel, has_normals, shapes=()):  # type: ignore[no-untyped-def]
        return orig_override(stage, src, path, skel, has_normals, ())

    outs = []
    for k in range(3):
        with monkeypatch.context() as m:
            if k == 1:
                m.setattr(writing._Shapes, "author", at_once)
            if k == 2:  # the former order: targets emptied, then set after the prims
                m.setattr(writing._Shapes, "author", as_before)
                m.setattr(layering, "_override_mesh", emptied)
            aj.write(an, tmp_path / f"an{k}{suffix}")
            aj.write(seq, tmp_path / f"w{k}{suffix}")
        outs.append(((tmp_path / f"an{k}{suffix}").read_bytes(),
                     (tmp_path / f"w{k}{suffix}").read_bytes()))
    assert made and all(made)  # the writer did hand over a list of later work
    assert outs[0] == outs[1] == outs[2]


@given(st.lists(st.integers(1, 30), min_size=1, max_size=8), st.integers(0, 2**32 - 1))
@settings(max_examples=40, deadline=None)
def test_prepared_part_extents_are_the_part_slices_bounds(sizes: list[int], seed: int
                                                          ) -> None:
    # the writer reduces every part's rows in two reduceat calls; each part's own min and
    # max (the former code) must give the same bits
    from types import SimpleNamespace

    from assetjump.formats.usd.writing import _Shapes

    rng = np.random.default_rng(seed)
    n, c = sum(sizes), 3
    an = SimpleNamespace(n_components=c, eigenframes=rng.normal(size=(c, n, 3)),
                         mean=rng.normal(0, 10, size=(n, 3)), normal_mean=None,
                         normal_offsets=None)
    shapes = _Shapes(an, np.zeros(c, np.float32), np.ones(c, np.float32),
                     rng.random((5, c)).astype(np.float32))
    stops = np.cumsum(sizes).tolist()
    ranges = list(zip([0, *stops[:-1]], stops))
    shapes.prepare(ranges)
    assert set(shapes._bounds) == set(ranges)
    for a, b in ranges:
        lo, hi = shapes._bounds[(a, b)]
        assert lo.tobytes() == shapes.lo_points[a:b].min(axis=0).tobytes()
        assert hi.tobytes() == shapes.hi_points[a:b].max(axis=0).tobytes()
    # ranges that do not tile the points: nothing prepared, each part reduces its own
    for bad in ([(0, n - 1)] if n > 1 else [], ranges[1:], [*ranges, (n, n)]):
        if bad and bad != ranges:
            shapes._bounds = {}
            shapes.prepare(bad)
            assert shapes._bounds == {}


def test_parts_under_shared_and_separate_parents_become_skel_roots_as_before(
        tmp_path: Path) -> None:
    # find_source walks up once per parent (siblings share the answer); the SkelRoots it
    # plans: the asset root, and the top prim of parts outside it; parts inside a
    # SkelRoot need none
    from pxr import Sdf, UsdGeom, UsdSkel
    from test_usd_read_composed import _mesh, _new

    from assetjump.animation import Part
    from assetjump.formats.usd import layering

    stage = _new(tmp_path / "s.usda", 0, 3)
    for path in ("/Asset/G/A", "/Asset/G/B", "/Asset/C", "/Other/D", "/Other/E"):
        _mesh(stage, path, 12, range(4))
    UsdSkel.Root.Define(stage, "/Rooted")
    UsdGeom.Xform.Define(stage, "/Rooted/In")
    _mesh(stage, "/Rooted/In/F", 12, range(4))
    stage.GetRootLayer().Save()
    names = ["/Asset/G/A", "/Asset/G/B", "/Asset/C", "/Other/D", "/Other/E", "/Rooted/In/F"]
    parts = tuple(Part(p, {"prim": p}, 12 * i, 12 * (i + 1), 0, 0)
                  for i, p in enumerate(names))
    src = layering.find_source({"source": str(tmp_path / "s.usda")}, parts,
                               tmp_path / "o.usda")
    assert src is not None
    assert src.meshes == [Sdf.Path(p) for p in names]
    assert src.retype == [Sdf.Path("/Asset"), Sdf.Path("/Other")]
    # a part whose top prim cannot become a SkelRoot: a standalone asset instead
    UsdGeom.Scope.Define(stage, "/Other")
    stage.GetPrimAtPath("/Other").SetTypeName("Mesh")
    stage.GetRootLayer().Save()
    assert layering.find_source({"source": str(tmp_path / "s.usda")}, parts,
                                tmp_path / "o.usda") is None

"""The one analysis schema: stored fields, check_analysis, the weight remap, round trips."""

from __future__ import annotations

import dataclasses
import inspect
import json
import zipfile

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import assetjump as aj
from assetjump.analysis import schema
from assetjump.animation import Part
from assetjump.testing import multi_clip

FORMATS = ("glb", "gltf", "usdc", "usda", "usdz", "npz")


@pytest.fixture(scope="module")
def analysis():
    anim = multi_clip(60, frames=(80, 70, 50), seed=3)
    half = anim.n_points // 2
    faces = anim.topology.n_faces
    parts = (Part("body", {"node": 0, "mesh": 0, "primitive": 0}, 0, half, 0, faces // 2, 0),
             Part("cape", {"prim": "/Root/Cape"}, half, anim.n_points, faces // 2, faces,
                  "/Root/Materials/Cloth"))
    return aj.analyze(dataclasses.replace(anim, parts=parts))


@pytest.mark.parametrize("fmt", FORMATS)
def test_costs_and_parts_round_trip_and_walk_the_same_path(tmp_path, analysis, fmt,
                                                           monkeypatch):
    from assetjump.analysis import jumpmap

    path = tmp_path / f"a.{fmt}"
    aj.write(analysis, path)
    with monkeypatch.context() as m:  # stored, not recomputed (the values would be equal)
        m.setattr(jumpmap, "recompute_costs", lambda an: pytest.fail("costs recomputed"))
        back = aj.read_analysis(path)
    c0, c1 = analysis.transition_costs, back.transition_costs
    np.testing.assert_array_equal(c1.indptr, c0.indptr)
    np.testing.assert_array_equal(c1.indices, c0.indices)
    np.testing.assert_array_equal(c1.data, c0.data)
    assert back.parts == analysis.parts
    for seed in (0, 5):
        a = aj.generate(analysis, n_frames=300, seed=seed)
        b = aj.generate(back, n_frames=300, seed=seed)
        np.testing.assert_array_equal(a.source_frames, b.source_frames)


def test_eigenframes_round_trip_exactly_through_the_power_of_two_remap(tmp_path, analysis):
    for fmt in ("glb", "usdc"):
        back = aj.read_analysis(aj.write(analysis, tmp_path / f"e.{fmt}"))
        np.testing.assert_array_equal(back.eigenframes, analysis.eigenframes)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1e4, 1e4, allow_nan=False, width=32), min_size=1, max_size=40))
def test_power_of_two_remap_is_exact_and_covers_the_range(values):
    w = np.asarray(values, np.float32)[:, None]
    lo, scale = schema.power_of_two_scales(w)
    s = float(scale[0])
    assert s == 2.0 ** np.round(np.log2(s))
    assert lo[0] == w.min()
    u = schema.unit_weights(w, lo, scale)
    assert u.min() >= 0 and u.max() <= 1
    assert float(w.max()) - float(lo[0]) <= s


def _npz_with(path, out, **changes):
    """Copy an npz archive, replacing entries (``name=array``) or meta keys (``meta=...``)."""
    with zipfile.ZipFile(path) as zin, zipfile.ZipFile(out, "w") as zout:
        for info in zin.infolist():
            key = info.filename[:-4]
            data = zin.read(info)
            if key == "meta" and "meta" in changes:
                import io

                meta = json.loads(bytes(np.load(io.BytesIO(data))).decode())
                changes["meta"](meta)
                buf = io.BytesIO()
                arr = np.frombuffer(json.dumps(meta).encode(), np.uint8)
                np.lib.format.write_array(buf, arr)
                data = buf.getvalue()
            elif key in changes:
                import io

                buf = io.BytesIO()
                np.lib.format.write_array(buf, np.asarray(changes[key]))
                data = buf.getvalue()
            if key in changes and changes[key] is None:
                continue
            zout.writestr(info, data)


@pytest.mark.parametrize(("entry", "value", "message"), [
    ("transition_costs", lambda a: np.full_like(a.transition_costs.data, np.nan),
     "transition_costs.data: non-finite"),
    ("jump_indices", lambda a: a.jump_map.indices + a.n_frames, "jump_map.indices: index"),
    ("jump_indptr", lambda a: a.jump_map.indptr[::-1].copy(), "jump_map.indptr"),
    ("loop_jumps", lambda a: a.loop_table.jumps + 10 * a.n_frames, "loop_table.jumps"),
    ("loop_offsets", lambda a: a.loop_table.jump_offsets[::-1].copy(),
     "loop_table.jump_offsets"),
    ("weights", lambda a: np.where(np.arange(a.weights.size).reshape(a.weights.shape) == 3,
                                   np.float32(np.inf), a.weights), "weights: non-finite"),
    ("times", lambda a: a.times[::-1].copy(), "times: must increase"),
    ("velocity_weights", lambda a: a.velocity_weights[:-1], "velocity_weights"),
    ("transition_costs", lambda a: a.transition_costs.data[:-1], "transition_costs"),
])
def test_tampered_npz_fields_give_one_line_naming_the_field(tmp_path, analysis, entry,
                                                            value, message):
    good = tmp_path / "good.npz"
    aj.write(analysis, good)
    bad = tmp_path / "bad.npz"
    _npz_with(good, bad, **{entry: value(analysis)})
    with pytest.raises(aj.ReadError) as err:
        aj.read_analysis(bad)
    assert message in str(err.value) and "\n" not in str(err.value)
    assert str(bad) in str(err.value)


def test_tampered_parts_are_refused(tmp_path, analysis):
    good = tmp_path / "good.npz"
    aj.write(analysis, good)
    bad = tmp_path / "bad.npz"

    def widen(meta):
        meta["parts"][1]["points"] = [0, analysis.n_points + 5]

    _npz_with(good, bad, meta=widen)
    with pytest.raises(aj.ReadError, match="parts: 'cape' point range"):
        aj.read_analysis(bad)


def test_version_1_npz_reads_with_costs_recomputed(tmp_path, analysis):
    good = tmp_path / "good.npz"
    aj.write(analysis, good)
    old = tmp_path / "v1.npz"

    def v1(meta):
        meta["version"] = 1
        meta.pop("parts")

    _npz_with(good, old, meta=v1, transition_costs=None)
    with zipfile.ZipFile(old) as z:
        assert "transition_costs.npy" not in z.namelist()
    back = aj.read_analysis(old)
    np.testing.assert_allclose(back.transition_costs.data, analysis.transition_costs.data,
                               rtol=1e-9, atol=1e-12)
    assert back.parts == ()


def test_every_stored_field_is_in_every_format_schema():
    from assetjump.formats.gltf.extras import SCHEMA_NAME
    from assetjump.formats.usd.schema import ATTRIBUTES

    usd = {n for n, _, _ in ATTRIBUTES}
    gltf_schema = json.loads((aj.__file__ and __import__("pathlib").Path(aj.__file__).parent
                              / "schemas" / "gltf" / SCHEMA_NAME).read_text())
    props = gltf_schema["properties"]
    for f in schema.FIELDS:
        if f.usd not in ("blendShapes", "mesh"):
            assert f.usd in usd, f"{f.name}: USD attribute assetjump:{f.usd} not in the schema"
        if f.gltf in ("morph", "mesh") or f.gltf.startswith("accessor:"):
            continue
        node = props
        *parents, leaf = f.gltf.split(".")
        for p in parents:
            node = node[p]["properties"]
        assert leaf in node, f"{f.name}: extras.assetjump.{f.gltf} not in the JSON Schema"
    # numeric USD types agree with the table's dtypes
    types = {n: t for n, t, _ in ATTRIBUTES}
    family = {"float32": ("float", "point3f", "vector3f", "normal3f"), "float64": ("double",),
              "int32": ("int", "int2"), "int64": ("int",), "json": ("string",),
              "str": ("string",)}
    for f in schema.FIELDS:
        if f.usd in types and f.usd != "clips:names":
            assert types[f.usd].rstrip("[]") in family[f.dtype], (f.name, types[f.usd])


def test_npz_stores_exactly_the_table(tmp_path, analysis):
    path = tmp_path / "t.npz"
    aj.write(analysis, path)
    with zipfile.ZipFile(path) as z:
        entries = {n[:-4] for n in z.namelist()}
    want = {f.npz for f in schema.FIELDS}
    assert entries == want


def test_player_block_is_data_that_agrees_with_synthesis(analysis):
    from assetjump.formats.gltf.extras import PLAYER, _player_block
    from assetjump.synthesis import _rng, generate, steering, walk

    defaults = {name: p.default for name, p in inspect.signature(generate).parameters.items()
                if p.default is not inspect.Parameter.empty}
    assert PLAYER["generateDefaults"] == {k: defaults[k] for k in PLAYER["generateDefaults"]}
    assert PLAYER["window"] == walk.WINDOW
    assert PLAYER["steerStep"] == steering.STEP
    assert PLAYER["rng"]["initseq"] == _rng.STREAM
    assert _player_block(analysis)["history"] == analysis.options["history"]


def test_check_analysis_names_the_field():
    an = aj.analyze(multi_clip(30, frames=(40, 30, 30), seed=1))
    with pytest.raises(aj.AnalysisError, match=r"^eigenvalues: expected shape"):
        dataclasses.replace(an, eigenvalues=np.zeros(an.n_components + 1))
    with pytest.raises(aj.AnalysisError, match=r"^clips: "):
        dataclasses.replace(an, clips=(aj.Clip("x", 0, an.n_frames + 1),))
    with pytest.raises(aj.AnalysisError, match=r"^frame_rate: "):
        dataclasses.replace(an, frame_rate=float("nan"))


@pytest.mark.parametrize("fmt", ["glb", "usdc"])
def test_world_space_option_is_refused_with_the_new_name(tmp_path, fmt):
    from assetjump.testing import wave

    path = tmp_path / f"w.{fmt}"
    aj.write(wave(6, 20), path)
    with pytest.raises(aj.ReadError, match="world_space= is space="):
        aj.read(path, world_space=True)
    assert aj.read(path, space="local").n_frames == 6
    assert aj.read(path, space="world").n_frames == 6

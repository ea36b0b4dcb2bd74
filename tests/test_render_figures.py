"""Figures (jump map, used frames), colour map, sequence/analysis sheets and the CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_render_raster import compare_golden, load

import assetjump as aj
from assetjump.analysis.result import Analysis, LoopTable
from assetjump.cli import main
from assetjump.errors import RenderError
from assetjump.render import colormap
from assetjump.render._image import read_provenance
from assetjump.render.figures import (
    MAX_CELLS,
    jump_map_figure,
    matrix_panel,
    plot_used_frames,
    used_frames_figure,
)
from assetjump.synthesis.sequence import TRANSITION_DTYPE, Sequence
from assetjump.testing.synthetic import multi_clip, wave


# -- fixtures --------------------------------------------------------------------------------
def hand_made_analysis(l: int = 40, n_points: int = 64) -> tuple[Analysis, dict[str, np.ndarray]]:
    """An Analysis built directly (no engine), with known matrices and error curve."""
    from scipy import sparse

    anim = wave(l, n_points, seed=5)
    x = anim.points.reshape(l, -1).astype(np.float64)
    mean = x.mean(0)
    _, s, vt = np.linalg.svd(x - mean, full_matrices=False)
    c = 4
    ef = vt[:c]
    w = (x - mean) @ ef.T
    i, j = np.meshgrid(np.arange(l), np.arange(l), indexing="ij")
    d = np.abs(i - j).astype(np.float64) * 0.5
    p_star = np.exp(-np.abs(i + 1 - j) / 3.0)
    jump = np.zeros((l, l))
    jump[np.arange(l - 1), np.arange(1, l)] = 0.7
    jump[np.arange(l - 1), (np.arange(l - 1) * 7) % l] += 0.3
    jump[l - 1, 0] = 1.0
    np.fill_diagonal(jump, 0.0)
    jump /= jump.sum(1, keepdims=True)
    n = anim.n_points
    an = Analysis(
        mean=mean.reshape(n, 3).astype(np.float32),
        eigenframes=ef.reshape(c, n, 3).astype(np.float32), weights=w.astype(np.float32),
        eigenvalues=s[:c] ** 2, explained_variance=s[:c] ** 2 / (s ** 2).sum(),
        velocity_mean=np.zeros((n, 3), np.float32),
        velocity_eigenframes=np.zeros((2, n, 3), np.float32),
        velocity_weights=np.zeros((l, 2), np.float32), normal_mean=None, normal_offsets=None,
        jump_map=sparse.csr_matrix(jump), loop_table=LoopTable.empty(),
        errors={"curve": {"c": [1, 2, 3, 4, 5, 6], "E": [9.0, 4.0, 2.0, 1.0, 0.5, 0.2],
                          "c_star": [1, 2, 3, 4], "E_star": [150.0, 90.0, 60.0, 40.0]}},
        compression_ratio=1.0, clips=(), topology=anim.topology, times=anim.times,
        frame_rate=30.0, name="handmade", metadata={})
    return an, {"D": d, "P_star": p_star}


def hand_made_sequence(an: Analysis) -> Sequence:
    src = np.concatenate([np.arange(0, 15), [-1, -1], np.arange(7, 30), np.arange(3, 20)])
    trans = np.array([(14, 5, 15, 2, 0.4), (29, 3, 40, 0, 0.9)], TRANSITION_DTYPE)
    w = an.weights[np.maximum(src, 0)]
    return Sequence(src.astype(np.int32), w.astype(np.float32), trans, an, seed=11)


@pytest.fixture(scope="module")
def engine() -> tuple[Analysis, Sequence]:
    anim = multi_clip(n_points=300, frames=(50, 40, 30))
    an = aj.analyze(anim)
    return an, aj.generate(an, n_frames=240, seed=4)


def panel_values(img: np.ndarray, panel: dict, n: int) -> np.ndarray:
    """Read an (n, n) matrix back from a figure panel through the colour map."""
    x0, y0, _, _ = panel["box"]
    scale = panel["scale"]
    centres = (np.arange(n) * scale + scale // 2).astype(int)
    rgb = img[y0 + centres[:, None], x0 + centres[None, :]]
    return colormap.invert(rgb, panel["vmin"], panel["vmax"])


# -- colour map -------------------------------------------------------------------------------
@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(0, 1), min_size=1, max_size=50), st.floats(-5, 5), st.floats(0.1, 9))
def test_colormap_inverts(values, vmin, span):
    v = vmin + np.asarray(values) * span
    back = colormap.invert(colormap.apply(v, vmin, vmin + span), vmin, vmin + span)
    np.testing.assert_allclose(back, v, atol=span / (colormap.LUT_SIZE - 1) / 2 + 1e-12)


def test_colormap_lightness_rises_monotonically():
    rgb = colormap.lut().astype(np.float64)
    lin = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    luminance = lin @ [0.2126, 0.7152, 0.0722]  # Rec. 709 relative luminance
    assert (np.diff(luminance) > 0).all()
    assert luminance[0] < 0.05 and luminance[-1] > 0.8


# -- jump-map figure ----------------------------------------------------------------------
def test_matrix_panels_reproduce_the_matrices(tmp_path):
    an, mats = hand_made_analysis()
    out = jump_map_figure(an, tmp_path / "fig.png", matrices=mats)
    prov = read_provenance(out)
    img = load(out)
    panels = {p["key"]: p for p in prov["panels"]}
    expected = {"D": mats["D"], "P_star": mats["P_star"], "jump_map": an.jump_map.toarray()}
    for key, m in expected.items():
        p = panels[key]
        assert p["vmax"] == pytest.approx(m.max())
        got = panel_values(img, p, an.n_frames)
        np.testing.assert_allclose(got, m, atol=2.5 * m.max() / 255)


def test_figure_with_the_real_engine(tmp_path, engine):
    an, _ = engine
    from assetjump.analysis import jumpmap

    out = jump_map_figure(an, tmp_path / "fig.png")
    prov = read_provenance(out)
    img = load(out)
    mats = jumpmap.matrices(an)
    panels = {p["key"]: p for p in prov["panels"]}
    for key, m in (("D", mats["D"]), ("P_star", mats["P_star"]),
                   ("jump_map", an.jump_map.toarray())):
        got = panel_values(img, panels[key], an.n_frames)
        np.testing.assert_allclose(got, m, atol=2.5 * m.max() / 255)
    assert prov["curve"] is not None


def test_jump_map_figure_matches_golden(tmp_path):
    an, mats = hand_made_analysis()
    compare_golden(jump_map_figure(an, tmp_path / "fig.png", matrices=mats),
                   "jump_map_handmade.png")


def test_error_curve_panel_drawn_and_left_out(tmp_path):
    an, mats = hand_made_analysis()
    with_curve = load(jump_map_figure(an, tmp_path / "a.png", matrices=mats))
    info = read_provenance(tmp_path / "a.png")["curve"]
    x0, y0, x1, y1 = (int(v) for v in info["box"])
    region = with_curve[y0 + 2:y1 - 2, x0 + 2:x1 - 2]
    blue = (np.abs(region - [0.10, 0.38, 0.72]).max(axis=2) < 0.08).sum()
    orange = (np.abs(region - [0.86, 0.36, 0.08]).max(axis=2) < 0.08).sum()
    assert blue > 100 and orange > 100
    # the E point (c=3, E=2) sits there in the panel's data coordinates (at c=1 the
    # E* marker, drawn later, covers it)
    xl, xh = info["xlim"]
    el, eh = info["E_lim"]
    px = x0 + (3 - xl) / (xh - xl) * (x1 - x0)
    py = y1 - (2.0 - el) / (eh - el) * (y1 - y0)
    patch = with_curve[int(py) - 2:int(py) + 3, int(px) - 2:int(px) + 3]
    assert (np.abs(patch - [0.10, 0.38, 0.72]).max(axis=2) < 0.1).any()
    import dataclasses

    bare = dataclasses.replace(an, errors={})
    without = load(jump_map_figure(bare, tmp_path / "b.png", matrices=mats))
    assert without.shape[0] < with_curve.shape[0]
    assert read_provenance(tmp_path / "b.png")["curve"] is None


def test_large_matrices_are_block_reduced_keeping_isolated_jumps():
    n = MAX_CELLS * 2 + 5
    m = np.zeros((n, n))
    m[401, 17] = 0.9
    values, scale, factor = matrix_panel(m, "max")
    assert scale == 1 and factor == 3 and values.shape == (269, 269)
    assert values[401 // 3, 17 // 3] == 0.9 and values.sum() == pytest.approx(0.9)
    small, scale, factor = matrix_panel(np.eye(10), "max", target=100)
    assert factor == 1 and scale == 10 and small.shape == (100, 100)


def test_figure_rejects_bad_matrices(tmp_path):
    an, mats = hand_made_analysis()
    with pytest.raises(RenderError, match="D"):
        jump_map_figure(an, tmp_path / "x.png", matrices={"D": np.zeros((3, 3)),
                                                          "P_star": mats["P_star"]})
    with pytest.raises(RenderError, match="lack"):
        jump_map_figure(an, tmp_path / "x.png", matrices={"D": mats["D"]})


# -- used-frames figure ---------------------------------------------------------------------
def sample(img: np.ndarray, info: dict, x: float, y: float) -> np.ndarray:
    x0, y0, x1, y1 = info["box"]
    xl, xh = info["xlim"]
    yl, yh = info["ylim"]
    u = x0 + (x - xl) / (xh - xl) * (x1 - x0)
    v = y1 - (y - yl) / (yh - yl) * (y1 - y0)
    return img[int(v) - 1:int(v) + 2, int(u) - 1:int(u) + 2].reshape(-1, 3)


def near(colors: np.ndarray, ref, tol: float = 0.15) -> bool:
    return bool((np.abs(colors - np.asarray(ref)).max(axis=1) < tol).any())


def test_used_frames_plot_marks_play_and_jumps(tmp_path, engine):
    _, seq = engine
    out = used_frames_figure(seq, tmp_path / "used.png")
    img = load(out)
    info = read_provenance(out)
    assert info["jumps"] == len(seq.transitions) and info["frames"] == seq.n_frames
    src = np.asarray(seq.source_frames)
    play = [i for i in range(2, seq.n_frames - 2)
            if (src[i - 2:i + 3] >= 0).all() and (np.diff(src[i - 2:i + 3]) == 1).all()]
    assert len(play) > 20
    for i in play[::5]:
        assert near(sample(img, info, i, src[i]), (0.10, 0.38, 0.72)), i
    for tr in seq.transitions[:10]:
        mid = (float(tr["from"]) + float(tr["to"])) / 2
        if abs(float(tr["from"]) - float(tr["to"])) > 6:
            assert near(sample(img, info, float(tr["start"]), mid), (0.84, 0.12, 0.15), 0.22)


def test_used_frames_golden_and_plain_arrays(tmp_path):
    an, _ = hand_made_analysis()
    seq = hand_made_sequence(an)
    a = used_frames_figure(seq, tmp_path / "a.png")
    compare_golden(a, "used_frames_handmade.png")
    b = plot_used_frames(seq.source_frames, seq.transitions, tmp_path / "b.png",
                         n_source=an.n_frames, name=an.name, seed=11, source=an.name)
    np.testing.assert_array_equal(load(a), load(b))
    with pytest.raises(RenderError):
        used_frames_figure(seq, tmp_path / "c.png", width=50)


# -- sheets of sequences and analyses ------------------------------------------------------
def test_sequence_sheet_labels_output_and_source_frames(tmp_path, engine):
    _, seq = engine
    out = aj.contact_sheet(seq, tmp_path / "seq.png", count=6, size=64)
    prov = read_provenance(out)
    assert prov["kind"] == "sequence" and prov["seed"] == 4
    assert prov["source_frames"] == [int(seq.source_frames[i]) for i in prov["frames"]]


def test_sequence_cells_show_the_reconstruction(tmp_path, engine):
    an, seq = engine
    from assetjump.synthesis import reconstruct

    baked = reconstruct(an, seq)
    kw = dict(frames=[0, 50, 100], size=64, title=False, labels=False)
    a = aj.contact_sheet(seq, tmp_path / "a.png", **kw)
    b = aj.contact_sheet(baked, tmp_path / "b.png", **kw)
    np.testing.assert_array_equal(load(a), load(b))


def test_analysis_sheet_shows_its_reconstruction_of_the_input(tmp_path, engine):
    an, _ = engine
    anim = multi_clip(n_points=300, frames=(50, 40, 30))
    kw = dict(frames=[0, 60, 119], size=64, title=False, labels=False, camera=None)
    a = load(aj.contact_sheet(an, tmp_path / "a.png", **kw))
    b = load(aj.contact_sheet(anim, tmp_path / "b.png", **kw))
    # the PCA reconstruction is close to the input, so the pictures nearly agree
    assert np.abs(a - b).mean() < 0.01
    assert read_provenance(tmp_path / "a.png")["kind"] == "analysis"


# -- CLI ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def assets(tmp_path_factory, engine) -> dict[str, Path]:
    an, seq = engine
    d = tmp_path_factory.mktemp("assets")
    paths = {"an_glb": d / "an.glb", "an_usd": d / "an.usdc", "seq_glb": d / "seq.glb",
             "seq_usd": d / "seq.usdc", "an_npz": d / "an.npz"}
    aj.write(an, paths["an_glb"])
    aj.write(an, paths["an_usd"])
    aj.write(an, paths["an_npz"])
    aj.write(seq, paths["seq_glb"])
    aj.write(seq, paths["seq_usd"])
    return paths


@pytest.mark.parametrize("key", ["an_glb", "seq_glb", "seq_usd", "an_npz"])
def test_cli_thumbnails(tmp_path, assets, engine, key, capsys):
    out = tmp_path / "sheet.png"
    assert main(["thumbnails", str(assets[key]), "-o", str(out), "--count", "4",
                 "--size", "48", "--json"]) == 0
    import json

    report = json.loads(capsys.readouterr().out)
    assert report["output"] == str(out) and len(report["frames"]) == 4
    _, seq = engine
    if key.startswith("seq"):
        assert report["source_frames"] == [int(seq.source_frames[i]) for i in report["frames"]]


def test_cli_thumbnails_frames_and_errors(tmp_path, assets, capsys):
    out = tmp_path / "s.png"
    assert main(["thumbnails", str(assets["an_glb"]), "-o", str(out), "--frames", "0-20:10,5",
                 "--size", "32", "--wireframe"]) == 0
    assert read_provenance(out)["frames"] == [0, 10, 20, 5]
    assert main(["thumbnails", str(assets["an_glb"]), "-o", str(out), "--count", "0"]) == 2
    assert main(["thumbnails", str(assets["an_glb"]), "-o", str(out), "--frames", "a"]) == 2
    assert main(["thumbnails", str(tmp_path / "nope.glb"), "-o", str(out)]) == 1
    assert main(["thumbnails", str(assets["an_glb"]), "-o", str(tmp_path / "x.bmp")]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and "unsupported image suffix" in err


@pytest.mark.parametrize("args,figure", [
    ([], "jump_map_figure"),
    (["--sequence", "seq_glb"], "used_frames_figure"),
    (["--generate", "120", "--seed", "3"], "used_frames_figure"),
])
def test_cli_plot(tmp_path, assets, args, figure):
    args = [str(assets[a]) if a in assets else a for a in args]
    out = tmp_path / "fig.png"
    assert main(["plot", str(assets["an_glb"]), "-o", str(out), *args]) == 0
    assert read_provenance(out)["kind"] == figure


def test_cli_plot_sequence_from_usd_matches_the_sequence(tmp_path, assets, engine):
    _, seq = engine
    out = tmp_path / "fig.png"
    assert main(["plot", str(assets["an_usd"]), "--sequence", str(assets["seq_usd"]),
                 "-o", str(out)]) == 0
    direct = used_frames_figure(seq, tmp_path / "direct.png")
    # same plot, only the title's provenance may differ
    assert np.abs(load(out) - load(direct)).max(axis=2).mean() < 0.01


def test_cli_plot_errors(tmp_path, assets):
    out = str(tmp_path / "f.png")
    an_glb = str(assets["an_glb"])
    assert main(["plot", an_glb, "-o", out, "--sequence", an_glb]) == 1
    assert main(["plot", str(assets["an_glb"]), "-o", out, "--sequence", "x",
                 "--generate", "3"]) == 2
    assert main(["plot", str(assets["an_glb"]), "-o", out, "--generate", "0"]) == 2


def test_large_sparse_jump_map_is_reduced_without_densifying(tmp_path):
    from scipy import sparse

    n = 3 * MAX_CELLS + 1
    m = sparse.csr_matrix(([0.25, 0.75], ([5, n - 1], [n - 2, 0])), shape=(n, n))
    values, scale, factor = matrix_panel(m, "max")
    assert factor == 4 and scale == 1 and values.shape == (301, 301)
    assert values[1, (n - 2) // 4] == 0.25 and values[(n - 1) // 4, 0] == 0.75
    assert np.count_nonzero(values) == 2
    dense, _, _ = matrix_panel(m.toarray(), "max")
    np.testing.assert_array_equal(values, dense)


def test_huge_sheets_are_refused_before_rendering(tmp_path):
    anim = wave(3000, 16)
    with pytest.raises(RenderError, match="limit"):
        aj.contact_sheet(anim, tmp_path / "x.png", count=3000, size=512)


def test_long_sequences_are_drawn_as_column_occupancy(tmp_path, engine):
    an, _ = engine
    seq = aj.generate(an, n_frames=6000, seed=9)
    out = used_frames_figure(seq, tmp_path / "long.png")
    img = load(out)
    info = read_provenance(out)
    assert info["dense"] is True
    src = np.asarray(seq.source_frames)
    # away from the axes' frame lines
    inner = (src >= 2) & (src <= an.n_frames - 3)
    inner[:120] = inner[-120:] = False
    shown = np.flatnonzero(inner)[::97]
    assert shown.size > 30
    for i in shown:
        px = sample(img, info, float(i), float(src[i]))
        assert ((px[:, 0] < 0.6) & (px[:, 2] > 0.7)).any(), i
    # a source frame never shown in a stretch of output stays white there
    x0, y0, x1, y1 = info["box"]
    assert (img[int(y0) + 2:int(y1) - 2, int(x0) + 2:int(x1) - 2] > 0.99).all(axis=2).mean() > 0.2


def test_small_cells_get_short_labels(tmp_path, engine):
    _, seq = engine
    kw = dict(frames=[0, 1, 2, 3], size=48, columns=4, title=False)
    with_labels = load(aj.contact_sheet(seq, tmp_path / "l.png", **kw))
    without = load(aj.contact_sheet(seq, tmp_path / "n.png", labels=False, **kw))
    diff = np.abs(with_labels - without).max(axis=2) > 0.05
    for k in range(4):
        x0 = 2 + k * 50
        assert diff[2:20, x0:x0 + 48].sum() > 10  # "i>src" on one line at the top
        assert not diff[30:50, x0:x0 + 48].any()  # nothing at the bottom

"""Rasterizer, camera and contact sheets of Animation objects."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import OpenImageIO as oiio  # a hard runtime dependency: its absence fails
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import assetjump as aj
from assetjump.animation import Animation, Topology
from assetjump.errors import RenderError, WriteError
from assetjump.render import raster
from assetjump.render._image import read_provenance
from assetjump.render.camera import Camera, fit_camera
from assetjump.render.raster import Style, fan_edge_mask, render, srgb_to_linear
from assetjump.testing.synthetic import grid_topology, wave

GOLDEN = Path(__file__).parent / "golden"
DATA = Path(__file__).parents[1] / ".." / "shared" / "data"
UPDATE = os.environ.get("ASSETJUMP_UPDATE_GOLDEN") == "1"


# -- independent references ----------------------------------------------------------------
def look_at_project(points, eye, target, up, fov, width, height):
    """Pinhole projection written out from first principles (not the library's camera)."""
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    f = target - eye
    f /= np.linalg.norm(f)
    s = np.cross(f, up)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    rel = np.asarray(points, float) - eye
    x, y, z = rel @ s, rel @ u, rel @ f  # z: distance along the view direction
    t = np.tan(np.radians(fov) / 2)
    px = (x / (z * t * width / height) + 1) / 2 * width
    py = (1 - y / (z * t)) / 2 * height
    return np.stack([px, py], 1), z


def cube() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit cube centred at the origin, outward counter-clockwise quads."""
    p = np.array([[x, y, z] for z in (-0.5, 0.5) for y in (-0.5, 0.5) for x in (-0.5, 0.5)],
                 np.float32)
    quads = np.array([[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2],
                      [1, 3, 7, 5]], np.int32)
    return p, np.full(6, 4, np.int32), quads.ravel()


def convex_mask(poly: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixel centres inside a convex polygon, and their distance to its boundary."""
    from scipy.spatial import ConvexHull

    hull = poly[ConvexHull(poly).vertices]  # counter-clockwise in x-right, y-down? any order
    gx, gy = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    pts = np.stack([gx.ravel(), gy.ravel()], 1)
    signed = []
    for a, b in zip(hull, np.roll(hull, -1, axis=0)):
        e = b - a
        n = np.array([-e[1], e[0]]) / np.linalg.norm(e)
        signed.append((pts - a) @ n)
    signed = np.array(signed)
    if np.median(signed[:, len(pts) // 2 :]) < 0:
        signed = -signed
    inside = (signed >= 0).all(0)
    dist = np.abs(signed).min(0)
    return inside.reshape(height, width), dist.reshape(height, width)


# -- camera -------------------------------------------------------------------------------
@settings(max_examples=40, deadline=None)
@given(lo=st.tuples(*[st.floats(-50, 50)] * 3), ext=st.tuples(*[st.floats(0.01, 40)] * 3),
       az=st.floats(-180, 180), el=st.floats(-60, 80), up=st.sampled_from("XYZ"),
       aspect=st.floats(0.5, 2.0))
def test_fitted_camera_sees_every_corner(lo, ext, az, el, up, aspect):
    lo = np.array(lo)
    hi = lo + np.array(ext)
    cam = fit_camera(lo, hi, up_axis=up, azimuth=az, elevation=el, aspect=aspect)
    corners = np.array([[(lo, hi)[(k >> i) & 1][i] for i in range(3)] for k in range(8)])
    h = 200
    w = round(h * aspect)
    xy, depth = look_at_project(corners, cam.eye, cam.target, cam.up, cam.fov, w, h)
    assert (depth > 0).all()
    assert (xy[:, 0] >= -1e-6).all() and (xy[:, 0] <= w + 1e-6).all()
    assert (xy[:, 1] >= -1e-6).all() and (xy[:, 1] <= h + 1e-6).all()
    # tight: some corner reaches close to the border (the margin is 6 %)
    border = np.minimum.reduce([xy[:, 0], w - xy[:, 0], xy[:, 1], h - xy[:, 1]])
    assert border.min() < 0.2 * min(w, h)


def test_camera_projection_matches_first_principles():
    cam = Camera(np.array([3.0, 2.0, 5.0]), np.array([0.2, 0.1, -0.3]), np.array([0, 1.0, 0]),
                 35.0)
    pts = np.random.default_rng(0).normal(size=(50, 3))
    ours = cam.project(pts, 320, 240)
    ref, depth = look_at_project(pts, cam.eye, cam.target, cam.up, 35.0, 320, 240)
    np.testing.assert_allclose(ours[:, :2], ref, atol=1e-9)
    np.testing.assert_allclose(ours[:, 2], depth, atol=1e-9)


def test_camera_rejects_bad_bounds_and_up_axis():
    with pytest.raises(RenderError):
        fit_camera(np.array([0, 0, np.nan]), np.ones(3))
    with pytest.raises(RenderError):
        fit_camera(np.zeros(3), np.ones(3), up_axis="W")


# -- rasterizer -------------------------------------------------------------------------------
def test_cube_covers_its_projected_silhouette():
    pts, counts, idx = cube()
    topo = Topology(counts, idx)
    cam = Camera(np.array([2.2, 1.6, 3.0]), np.zeros(3), np.array([0, 1.0, 0]), 30.0)
    w, h = 160, 120
    _, alpha = render(pts, topo.triangles(), cam, w, h, style=Style(supersample=1))
    xy, _ = look_at_project(pts, cam.eye, cam.target, cam.up, cam.fov, w, h)
    inside, dist = convex_mask(xy, w, h)
    covered = alpha > 0.5
    wrong = covered != inside
    assert inside.sum() > 2000
    # only pixel centres within a hair of the silhouette may disagree
    assert not wrong[dist > 1e-6].any()


def test_nearer_surface_wins_whatever_the_order():
    # two parallel squares facing the camera, the red one nearer
    def square(z):
        return np.array([[-1, -1, z], [1, -1, z], [1, 1, z], [-1, 1, z]], float)

    pts = np.concatenate([square(0.0), square(0.5) * [0.5, 0.5, 1]])
    tris = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    cam = Camera(np.array([0, 0, 4.0]), np.zeros(3), np.array([0, 1.0, 0]), 40.0)
    style = Style(supersample=1, shading="lambert")
    a, _ = render(pts, tris, cam, 64, 64, style=style)
    b, _ = render(pts, tris[::-1], cam, 64, 64, style=style)
    np.testing.assert_array_equal(a, b)
    # same image when the far square is drawn alone outside the near one's footprint
    far, _ = render(pts, tris[:2], cam, 64, 64, style=style)
    near, _ = render(pts, tris[2:], cam, 64, 64, style=style)
    _, near_alpha = render(pts, tris[2:], cam, 64, 64, style=style)
    expected = np.where(near_alpha[..., None] > 0, near, far)
    np.testing.assert_array_equal(a, expected)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), jitter=st.floats(0.0, 0.45))
def test_shared_edges_leave_no_cracks(seed, jitter):
    # a jittered grid that covers the whole view: every pixel must be covered exactly
    n = 9
    rng = np.random.default_rng(seed)
    rest, counts, idx = grid_topology(n * n)
    p = rest.astype(np.float64) * 2.4 - 1.2
    interior = (np.abs(p[:, 0]) < 1.19) & (np.abs(p[:, 1]) < 1.19)
    p[interior, :2] += rng.uniform(-jitter, jitter, (interior.sum(), 2)) * (2.4 / (n - 1))
    cam = Camera(np.array([0, 0, 3.0]), np.zeros(3), np.array([0, 1.0, 0]), 30.0)
    _, alpha = render(p, Topology(counts, idx).triangles(), cam, 48, 48,
                      style=Style(supersample=1))
    assert (alpha == 1.0).all()


def test_back_faces_tinted_two_sided_or_culled():
    tri = np.array([[0, 1, 2]])
    pts = np.array([[-1, -1, 0], [1, -1, 0], [0, 1, 0]], float)
    front_cam = Camera(np.array([0, 0, 3.0]), np.zeros(3), np.array([0, 1.0, 0]), 40.0)
    back_cam = Camera(np.array([0, 0, -3.0]), np.zeros(3), np.array([0, 1.0, 0]), 40.0)
    s = Style(supersample=1, shading="lambert", color=(0.8, 0.8, 0.8),
              back_color=(0.9, 0.2, 0.1))
    front, fa = render(pts, tri, front_cam, 32, 32, style=s)
    back, ba = render(pts, tri, back_cam, 32, 32, style=s)
    culled, ca = render(pts, tri, back_cam, 32, 32, style=Style(supersample=1, backfaces="cull"))
    two, _ = render(pts, tri, back_cam, 32, 32,
                    style=Style(supersample=1, backfaces="two-sided", shading="lambert",
                                color=(0.8, 0.8, 0.8)))
    assert fa.sum() > 100 and ba.sum() > 100
    assert ca.sum() == 0 and (culled == culled[0, 0]).all()
    inside = ba > 0
    assert (back[inside][:, 0] > back[inside][:, 2] + 0.2).all()  # reddish tint
    assert abs(front[fa > 0][:, 0] - front[fa > 0][:, 2]).max() < 1e-6  # grey
    assert abs(two[inside][:, 0] - two[inside][:, 2]).max() < 1e-6


def test_lambert_brightest_where_normal_meets_the_key_light():
    # a finely tessellated sphere with exact normals, seen from +z
    u, v = np.meshgrid(np.linspace(0, np.pi, 60), np.linspace(0, 2 * np.pi, 120),
                       indexing="ij")
    p = np.stack([np.sin(u) * np.cos(v), np.cos(u), np.sin(u) * np.sin(v)], -1).reshape(-1, 3)
    rows, cols = u.shape
    r, c = np.meshgrid(np.arange(rows - 1), np.arange(cols - 1), indexing="ij")
    a = (r * cols + c).ravel()
    quads = np.stack([a, a + cols, a + cols + 1, a + 1], 1)
    topo = Topology(np.full(len(quads), 4, np.int32), quads.ravel().astype(np.int32))
    cam = Camera(np.array([0, 0, 6.0]), np.zeros(3), np.array([0, 1.0, 0]), 25.0)
    style = Style(supersample=1, shading="lambert", ambient=0.0)
    tris = topo.triangles()
    rgb, alpha = render(p, tris, cam, 160, 160, p, style)
    lum = np.where(alpha > 0, rgb[..., 0], -1)
    y, x = np.unravel_index(np.argmax(lum), lum.shape)
    # back-project the brightest pixel onto the sphere (orthographic enough at this distance)
    ray = np.array([(x + 0.5) / 80 - 1, 1 - (y + 0.5) / 80, -cam.focal()])
    ray /= np.linalg.norm(ray)
    o = cam.eye
    b = 2 * o @ ray
    t = (-b - np.sqrt(b * b - 4 * (o @ o - 1))) / 2
    normal = o + t * ray
    # the weak fill light is on the far side of the key (n.fill < 0 there), so the diffuse
    # maximum is where the normal points at the key light
    assert raster.KEY_LIGHT @ raster.FILL_LIGHT < 0.5
    angle = np.degrees(np.arccos(np.clip(normal @ raster.KEY_LIGHT, -1, 1)))
    assert angle < 4.0


def test_wireframe_draws_polygon_edges_not_diagonals():
    rest, counts, idx = grid_topology(16)  # 3 x 3 quads in the unit square
    topo = Topology(counts, idx)
    mask = fan_edge_mask(topo)
    tris = topo.triangles()
    # independent check: an edge is a polygon edge iff it appears in a quad's boundary
    quad_edges = set()
    for q in idx.reshape(-1, 4):
        for k in range(4):
            quad_edges.add(frozenset((int(q[k]), int(q[(k + 1) % 4]))))
    for t, m in zip(tris, mask):
        opposite = [(t[1], t[2]), (t[2], t[0]), (t[0], t[1])]
        for (a, b), flag in zip(opposite, m):
            assert flag == (frozenset((int(a), int(b))) in quad_edges)
    pts = rest.astype(np.float64) - [0.5, 0.5, 0]
    cam = Camera(np.array([0, 0, 2.5]), np.zeros(3), np.array([0, 1.0, 0]), 30.0)
    s = Style(supersample=2, wireframe=True, wire_color=(0, 0, 0), shading="lambert",
              wire_width=1.5)
    rgb, _ = render(pts, tris, cam, 120, 120, None, s, mask)
    plain, _ = render(pts, tris, cam, 120, 120, None,
                      Style(supersample=2, shading="lambert"))
    xy = cam.project(pts, 120, 120)[:, :2]
    # midpoint of a vertical grid line vs the centre of a quad's diagonal
    edge_mid = (xy[5] + xy[9]) / 2
    diag_mid = (xy[5] + xy[10]) / 2 + 0.0
    ex, ey = (int(v) for v in edge_mid)
    dx, dy = (int(v) for v in diag_mid)
    assert rgb[ey, ex].mean() < 0.5 * plain[ey, ex].mean()
    np.testing.assert_allclose(rgb[dy, dx], plain[dy, dx], atol=1e-6)


def test_supersampling_antialiases_edges_and_is_deterministic():
    pts = np.array([[-1, -1, 0], [1, -0.6, 0], [0, 1, 0]], float)
    cam = Camera(np.array([0, 0, 3.0]), np.zeros(3), np.array([0, 1.0, 0]), 40.0)
    _, a1 = render(pts, np.array([[0, 1, 2]]), cam, 40, 40, style=Style(supersample=1))
    _, a3 = render(pts, np.array([[0, 1, 2]]), cam, 40, 40, style=Style(supersample=3))
    assert set(np.unique(a1)) <= {0.0, 1.0}
    partial = (a3 > 0) & (a3 < 1)
    assert partial.sum() > 20
    _, again = render(pts, np.array([[0, 1, 2]]), cam, 40, 40, style=Style(supersample=3))
    np.testing.assert_array_equal(a3, again)


def test_style_and_input_validation():
    with pytest.raises(RenderError):
        Style(shading="toon")
    with pytest.raises(RenderError):
        Style(supersample=0)
    with pytest.raises(RenderError):
        Style(color=(1, 2))
    with pytest.raises(RenderError, match="unknown render option"):
        Style.from_options({"wirefram": True})
    cam = Camera(np.array([0, 0, 3.0]), np.zeros(3), np.array([0, 1.0, 0]))
    with pytest.raises(RenderError):
        render(np.zeros((3, 2)), np.array([[0, 1, 2]]), cam, 8, 8)
    with pytest.raises(RenderError):
        render(np.zeros((3, 3)), np.array([[0, 1, 5]]), cam, 8, 8)


# -- contact sheets -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def small_wave() -> Animation:
    return wave(24, 400, seed=3)


def load(path: Path) -> np.ndarray:
    buf = oiio.ImageBuf(str(path))
    return np.asarray(buf.get_pixels(oiio.FLOAT))


def compare_golden(path: Path, name: str, fail: float = 0.04, fraction: float = 0.005) -> None:
    """Compare with a golden image: no pixel beyond ``fail`` except a tiny fraction."""
    golden = GOLDEN / name
    if UPDATE:
        GOLDEN.mkdir(exist_ok=True)
        golden.write_bytes(path.read_bytes())
    if not golden.exists():
        pytest.fail(f"golden image {golden} missing (run with ASSETJUMP_UPDATE_GOLDEN=1)")
    a, b = oiio.ImageBuf(str(path)), oiio.ImageBuf(str(golden))
    assert a.spec().width == b.spec().width and a.spec().height == b.spec().height
    res = oiio.ImageBufAlgo.compare(a, b, fail, fail / 2)
    total = a.spec().width * a.spec().height * a.spec().nchannels
    assert res.nfail <= fraction * total, (res.nfail, res.maxerror, res.meanerror)
    assert res.meanerror < 0.01


def test_sheet_matches_golden(tmp_path, small_wave):
    out = aj.contact_sheet(small_wave, tmp_path / "sheet.png", count=6, size=96)
    compare_golden(out, "sheet_wave.png")


def test_wireframe_sheet_matches_golden(tmp_path, small_wave):
    out = aj.contact_sheet(small_wave, tmp_path / "wire.png", count=4, size=96, wireframe=True,
                           columns=4, azimuth=-20, elevation=35)
    compare_golden(out, "sheet_wave_wire.png")


def test_sheet_layout_frames_and_provenance(tmp_path, small_wave):
    out = aj.contact_sheet(small_wave, tmp_path / "s.png", count=5, size=64, columns=2)
    prov = read_provenance(out)
    assert prov["frames"] == [0, 6, 12, 17, 23]  # evenly spaced, ends included
    assert prov["kind"] == "animation" and prov["columns"] == 2 and prov["size"] == 64
    assert prov["seed"] == 3 and prov["source"] == "wave"
    img = load(out)
    gap = max(2, 64 // 64)
    header = round(max(9, round(64 / 16)) * 2.2)
    assert img.shape[1] == 2 * 64 + 3 * gap
    assert img.shape[0] == header + 3 * 64 + 4 * gap
    chosen = aj.contact_sheet(small_wave, tmp_path / "c.png", frames=[23, 2], size=32)
    assert read_provenance(chosen)["frames"] == [23, 2]


def test_camera_is_fitted_to_all_frames_not_the_shown_ones(tmp_path, small_wave):
    a = read_provenance(aj.contact_sheet(small_wave, tmp_path / "a.png", frames=[0], size=32))
    b = read_provenance(aj.contact_sheet(small_wave, tmp_path / "b.png", frames=[20], size=32))
    assert a["camera"] == b["camera"]
    # and a cell shows the same pixels whatever else is on the sheet
    one = aj.contact_sheet(small_wave, tmp_path / "one.png", frames=[7], size=48, title=False,
                           labels=False)
    two = aj.contact_sheet(small_wave, tmp_path / "two.png", frames=[3, 7], size=48,
                           title=False, labels=False)
    gap = 2
    np.testing.assert_array_equal(load(one)[gap:gap + 48, gap:gap + 48],
                                  load(two)[gap:gap + 48, 2 * gap + 48:2 * gap + 96])


def test_labels_change_only_the_label_areas(tmp_path, small_wave):
    kw = dict(count=4, size=96, columns=4, title=False)
    with_labels = load(aj.contact_sheet(small_wave, tmp_path / "l.png", **kw))
    without = load(aj.contact_sheet(small_wave, tmp_path / "n.png", labels=False, **kw))
    diff = np.abs(with_labels - without).max(axis=2) > 0.05
    gap, font = 2, 6
    for k in range(4):
        x0 = gap + k * (96 + gap)
        top = diff[gap:gap + 3 * font + 6, x0:x0 + 60]
        bottom = diff[gap + 96 - 3 * font:gap + 96, x0:x0 + 60]
        assert top.sum() > 15 and bottom.sum() > 10
    mask = np.zeros_like(diff)
    for k in range(4):
        x0 = gap + k * (96 + gap)
        mask[gap:gap + 3 * font + 6, x0:x0 + 96] = True
        mask[gap + 96 - 3 * font - 4:gap + 96, x0:x0 + 96] = True
    assert not diff[~mask].any()


@pytest.mark.parametrize("suffix", [".png", ".jpg", ".exr", ".tif"])
def test_formats_by_suffix_keep_provenance_and_are_deterministic(tmp_path, small_wave, suffix):
    a = aj.contact_sheet(small_wave, tmp_path / f"a{suffix}", count=2, size=32)
    b = aj.contact_sheet(small_wave, tmp_path / f"b{suffix}", count=2, size=32)
    assert a.read_bytes() == b.read_bytes()
    assert read_provenance(a)["frames"] == [0, 23]
    assert oiio.ImageInput.open(str(a)).format_name() == {
        ".png": "png", ".jpg": "jpeg", ".exr": "openexr", ".tif": "tiff"}[suffix]
    assert list(tmp_path.glob(".*tmp*")) == []


def test_exr_holds_linear_light(tmp_path, small_wave):
    png = load(aj.contact_sheet(small_wave, tmp_path / "a.png", count=2, size=32))
    exr = load(aj.contact_sheet(small_wave, tmp_path / "a.exr", count=2, size=32))
    np.testing.assert_allclose(exr, srgb_to_linear(png), atol=0.01)


def test_threads_do_not_change_pixels(tmp_path, small_wave):
    a = aj.contact_sheet(small_wave, tmp_path / "a.png", count=4, size=48, threads=1)
    b = aj.contact_sheet(small_wave, tmp_path / "b.png", count=4, size=48, threads=2)
    assert a.read_bytes() == b.read_bytes()


def test_sheet_errors(tmp_path, small_wave):
    with pytest.raises(RenderError, match="unsupported image suffix"):
        aj.contact_sheet(small_wave, tmp_path / "x.bmp")
    with pytest.raises(RenderError, match="frames"):
        aj.contact_sheet(small_wave, tmp_path / "x.png", frames=[0, 24])
    with pytest.raises(RenderError, match="count"):
        aj.contact_sheet(small_wave, tmp_path / "x.png", count=0)
    with pytest.raises(RenderError, match="size"):
        aj.contact_sheet(small_wave, tmp_path / "x.png", size=4)
    with pytest.raises(RenderError, match="columns"):
        aj.contact_sheet(small_wave, tmp_path / "x.png", columns=0)
    with pytest.raises(RenderError, match="unknown render option"):
        aj.contact_sheet(small_wave, tmp_path / "x.png", wirefrme=True)
    with pytest.raises(RenderError, match="expected an Animation"):
        aj.contact_sheet("walk.glb", tmp_path / "x.png")
    with pytest.raises(WriteError):
        aj.contact_sheet(small_wave, tmp_path / "missing" / "x.png", count=1, size=16)
    assert not (tmp_path / "x.png").exists()


def test_input_animation_is_not_modified(tmp_path, small_wave):
    before = small_wave.points.copy()
    aj.contact_sheet(small_wave, tmp_path / "x.png", count=2, size=32)
    np.testing.assert_array_equal(small_wave.points, before)


def test_animation_without_normals_and_z_up(tmp_path):
    anim = wave(10, 300, normals=False)
    # rotate +90 degrees about x: Y-up (x, y, z) -> Z-up (x, -z, y); front +Z becomes -Y
    zup = Animation(anim.points[..., [0, 2, 1]] * [1, -1, 1], anim.face_vertex_counts,
                    anim.face_vertex_indices, metadata={"up_axis": "Z"})
    a = load(aj.contact_sheet(anim, tmp_path / "a.png", count=2, size=64, title=False,
                              labels=False))
    b = load(aj.contact_sheet(zup, tmp_path / "b.png", count=2, size=64, title=False,
                              labels=False))
    # the same geometry in a Z-up frame looks the same
    assert np.abs(a - b).mean() < 0.01


@pytest.mark.parametrize("rel", ["gltf/Fox/Fox.glb",
                                 "gltf/AnimatedMorphCube/AnimatedMorphCube.gltf",
                                 "usd/RiggedSimple.usdz"])
def test_real_assets_render(tmp_path, rel):
    path = DATA / rel
    if not path.exists():
        pytest.skip(f"shared test data not present: {path}")
    anim = aj.read(path)
    out = aj.contact_sheet(anim, tmp_path / "real.png", count=4, size=64, columns=4,
                           title=False, labels=False)
    img = load(out)
    bg = np.array(Style().background, np.float32)
    for k in range(4):
        cell = img[2:66, 2 + k * 66:66 + k * 66]
        covered = np.abs(cell - bg).max(axis=2) > 0.05
        assert covered.mean() > 0.02, f"cell {k} of {rel} is empty"


def test_degenerate_meshes_render_the_background(tmp_path):
    one = Animation(np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], np.float32), [3], [0, 1, 2])
    prov = read_provenance(aj.contact_sheet(one, tmp_path / "one.png", count=16, size=32))
    assert prov["frames"] == [0]
    flat = Animation(np.zeros((2, 3, 3), np.float32), [3], [0, 1, 2])
    img = load(aj.contact_sheet(flat, tmp_path / "flat.png", size=32, title=False,
                                labels=False))
    bg = np.array(Style().background, np.float32)
    assert np.abs(img[2:34, 2:34] - bg).max() < 1 / 255 + 1e-6
    cloud = Animation(np.random.default_rng(0).random((2, 5, 3)).astype(np.float32),
                      np.zeros(0, np.int32), np.zeros(0, np.int32))
    assert aj.contact_sheet(cloud, tmp_path / "cloud.png", size=32).exists()


@settings(max_examples=12, deadline=None)
@given(exponent=st.integers(-30, 30), shift=st.floats(-100, 100))
def test_pictures_do_not_depend_on_scene_scale(tmp_path_factory, exponent, shift):
    anim = wave(3, 100, normals=False)
    kw = dict(count=2, size=32, title=False, labels=False)
    tmp = tmp_path_factory.mktemp("scale")
    ref = load(aj.contact_sheet(anim, tmp / "ref.png", **kw))
    scale = 10.0 ** exponent
    moved = anim.with_points((anim.points.astype(np.float64) + shift) * scale)
    img = load(aj.contact_sheet(moved, tmp / "s.png", **kw))
    assert np.abs(img - ref).mean() < 0.004


def ray_cast_ids(pts, tris, cam, w, h):
    """Nearest triangle per pixel centre by brute-force ray casting (Moller-Trumbore),
    and whether the answer is robust (hit well inside, clear depth order)."""
    eye = np.asarray(cam.eye, float)
    f = np.asarray(cam.target, float) - eye
    f /= np.linalg.norm(f)
    s = np.cross(f, cam.up)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    t = np.tan(np.radians(cam.fov) / 2)
    ids = np.full((h, w), -1)
    robust = np.ones((h, w), bool)
    for py in range(h):
        for px in range(w):
            nx = ((px + 0.5) / w * 2 - 1) * t * w / h
            ny = (1 - (py + 0.5) / h * 2) * t
            d = f + nx * s + ny * u
            hits = []
            for k, (a, b, c) in enumerate(pts[tris]):
                e1, e2 = b - a, c - a
                p = np.cross(d, e2)
                det = e1 @ p
                if abs(det) < 1e-12:
                    continue
                tv = eye - a
                bu = (tv @ p) / det
                q = np.cross(tv, e1)
                bv = (d @ q) / det
                dist = (e2 @ q) / det
                margin = min(bu, bv, 1 - bu - bv)
                if margin > -1e-9 and dist > 0:
                    hits.append((dist, k, margin))
            if hits:
                hits.sort()
                ids[py, px] = hits[0][1]
                robust[py, px] = hits[0][2] > 1e-3 and (
                    len(hits) == 1 or hits[1][0] - hits[0][0] > 1e-6)
    return ids, robust


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 100_000))
def test_visibility_matches_brute_force_ray_casting(seed):
    rng = np.random.default_rng(seed)
    n_tri = 8
    centres = rng.uniform(-1, 1, (n_tri, 1, 3))
    pts = (centres + rng.normal(0, 0.6, (n_tri, 3, 3))).reshape(-1, 3)
    tris = np.arange(n_tri * 3).reshape(n_tri, 3)
    cam = Camera(np.array([0.3, 0.4, 5.0]), np.zeros(3), np.array([0, 1.0, 0]), 45.0)
    w, h = 24, 20
    screen = cam.project(pts, w, h)
    setup = raster._tri_setup(screen, tris, w, h, False, False)
    got = raster._visibility(setup, w, h)[0].reshape(h, w)
    got = np.where(got >= 0, setup["idx"][np.maximum(got, 0)], -1)
    want, robust = ray_cast_ids(pts, tris, cam, w, h)
    assert robust.mean() > 0.5
    np.testing.assert_array_equal(got[robust], want[robust])

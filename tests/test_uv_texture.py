"""UV layout, its quality, the rasterizer, texture filling, ASTD and texture files (no bpy)."""

from __future__ import annotations

import numpy as np
import pytest

from headtake.core import project as P
from headtake.core import raster, texture_io, uv
from headtake.core.cameras import arc_rig, from_blender, project, to_blender


def test_rasterizer_covers_a_triangle_and_keeps_the_nearest():
    pts = np.array([[0.0, 0.0], [9.0, 0.0], [0.0, 9.0], [0.0, 0.0], [9.0, 0.0], [0.0, 9.0]])
    faces = np.array([[0, 1, 2], [3, 4, 5]])
    face, bary, z = raster.rasterize(pts, faces, 10, 10, depth=np.array([2.0, 2, 2, 1, 1, 1]))
    covered = face >= 0
    assert covered.sum() == 55  # x + y <= 9 on a 10 x 10 grid of pixel centres
    assert (face[covered] == 1).all() and np.allclose(z[covered], 1.0)
    assert np.allclose(bary[3, 2], [1 - 5 / 9, 2 / 9, 3 / 9])


def test_raster_depth_and_barycentrics_are_perspective_correct():
    """A steeply tilted triangle seen in perspective: each covered pixel's depth and barycentric
    point equal the exact intersection of that pixel's ray with the triangle's plane."""
    from headtake.core.cameras import look_at

    K = np.array([[60.0, 0, 31.5], [0, 60.0, 23.5], [0, 0, 1]])
    c2w = look_at((0.0, -1.0, 0.0), (0.0, 0.0, 0.0))
    tri = np.array([[-0.3, -0.6, -0.3], [0.3, -0.6, -0.3], [0.0, 3.0, 0.4]])  # 0.4 m to 4 m away
    px, z = project(tri, K, c2w)
    face, bary, zmap = raster.rasterize(px, np.array([[0, 1, 2]]), 48, 64, depth=z)
    ys, xs = np.nonzero(face == 0)
    assert len(ys) > 200
    rays = np.stack([(xs - K[0, 2]) / K[0, 0], (ys - K[1, 2]) / K[1, 1], np.ones(len(xs))], 1)
    rays_w = rays @ c2w[:3, :3].T  # camera z = 1 along each ray
    n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
    t = ((tri[0] - c2w[:3, 3]) @ n) / (rays_w @ n)  # the plane's depth along each pixel's ray
    assert np.allclose(zmap[ys, xs], t, rtol=1e-5)
    points = bary[ys, xs].astype(np.float64) @ tri
    assert np.allclose(points, c2w[:3, 3] + t[:, None] * rays_w, atol=1e-5)


def test_a_triangle_behind_the_camera_is_not_drawn():
    K = np.array([[40.0, 0, 15.5], [0, 40.0, 11.5], [0, 0, 1]])
    from headtake.core.cameras import look_at

    c2w = look_at((0.0, -1.0, 0.0), (0.0, -2.0, 0.0))  # facing away
    tri = np.array([[-0.2, 0.0, -0.2], [0.2, 0.0, -0.2], [0.0, 0.0, 0.2]])  # 1 m behind it
    px, z = project(tri, K, c2w)
    assert (z < 0).all() and ((px >= 0) & (px < [32, 24])).all()  # it would project on screen
    face, _bary, zmap = raster.rasterize(px, np.array([[0, 1, 2]]), 24, 32, depth=z)
    assert (face == -1).all() and np.isinf(zmap).all()


def test_quality_of_a_perfect_layout_is_perfect():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]])
    f = np.array([[0, 1, 2], [0, 2, 3]])
    uvs = (v[f][:, :, :2] * 0.5 + 0.25).astype(np.float32)
    q = uv.uv_quality(v, f, uvs, resolution=64)
    assert q["angle_mean"] < 1e-9 and q["area_distortion_mean"] < 1e-9
    assert q["overlap_texels"] == 0 and q["texel_use"] == pytest.approx(0.25, abs=0.03)
    sheared = uvs.copy()
    sheared[:, :, 0] += 0.3 * (sheared[:, :, 1] - 0.25)
    assert uv.uv_quality(v, f, sheared, resolution=64)["angle_mean"] > 0.1
    overlapping = np.stack([uvs[0], uvs[0]])
    assert uv.uv_quality(v, f, overlapping, resolution=64)["overlap_texels"] > 100


@pytest.fixture(scope="module")
def head():
    from headtake.sample_scenes.head import build_head

    return build_head(4000)


def test_unwrap_of_the_sample_head(head):
    uvs, info = uv.unwrap(head.vertices, head.faces, uv.UnwrapOptions(resolution=512))
    assert uvs.shape == (len(head.faces), 3, 2) and (uvs >= 0).all() and (uvs <= 1).all()
    q = uv.uv_quality(head.vertices, head.faces, uvs)
    assert q["overlap_texels"] == 0
    assert q["angle_mean"] < 0.05 and q["texel_use"] > 0.4 and info["charts"] > 1


def test_unwrap_keeps_each_polygon_in_one_chart(head):
    """The head's triangle pairs as quads: xatlas alone cuts seams through some of them; with the
    triangles' polygons every quad's corners get one UV each, the moved triangles undistorted."""
    from take_fields import quads_of_triangle_pairs

    from headtake.core.take import corner_uvs, triangle_corners

    polygons = quads_of_triangle_pairs(head.faces, head.uvs)
    owners = polygons.triangle_polygons
    assert (polygons.sizes == 4).sum() > 1000
    options = uv.UnwrapOptions(resolution=512)
    plain, _ = uv.unwrap(head.vertices, head.faces, options)
    cut = uv.split_polygons(head.faces, plain, owners)
    assert len(cut) > 5, "xatlas should cut through some quads: else this test shows nothing"
    whole, info = uv.unwrap(head.vertices, head.faces, options, triangle_polygons=owners)
    assert info["polygons_moved"] == len(cut) and len(uv.split_polygons(head.faces, whole, owners)) == 0
    per_corner = corner_uvs(whole, triangle_corners(polygons, head.faces), len(polygons.corners), None)
    assert per_corner.shape == (len(polygons.corners), 2)
    moved = (whole != plain).any((1, 2))
    assert np.isin(owners[moved], cut).all() and moved.sum() < 2 * len(cut)
    before, after = (uv.uv_quality(head.vertices, head.faces, u, 512) for u in (plain, whole))
    assert after["angle"][moved].max() < 1e-4  # each moved triangle keeps its shape
    assert after["overlap_texels"] <= 4 and (whole >= -0.01).all() and (whole <= 1.01).all()
    assert after["angle_mean"] <= before["angle_mean"] + 1e-4


def test_a_quad_split_across_charts_is_unfolded_into_one():
    """A unit square whose two triangles xatlas put apart (the second moved, turned and smaller in
    UV): laid into the first one's chart, the square comes back as a square of the first's scale."""
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    uvs = np.array(
        [[[0.1, 0.1], [0.3, 0.1], [0.3, 0.3]], [[0.8, 0.8], [0.8, 0.65], [0.65, 0.65]]], np.float32
    )
    whole, moved = uv.keep_polygons_whole(v, faces, uvs, np.array([0, 0]), resolution=64)
    assert moved == 1
    assert np.array_equal(whole[0], uvs[0])
    assert np.allclose(whole[1], [[0.1, 0.1], [0.3, 0.3], [0.1, 0.3]], atol=1e-6)


def test_camera_conversion_round_trips_and_projects():
    rig = arc_rig(count=3, width=64, height=48)
    for cam in rig["cameras"]:
        b = to_blender(cam["K"], cam["camera_to_world"], 64, 48)
        K, c2w = from_blender(
            b["lens"], b["sensor_width"], b["shift_x"], b["shift_y"], b["matrix_world"], 64, 48
        )
        assert np.allclose(K, cam["K"]) and np.allclose(c2w, cam["camera_to_world"])
        px, z = project(np.array([[0.0, 0.0, -0.02]]), cam["K"], cam["camera_to_world"])
        assert np.allclose(px, [[31.5, 23.5]]) and z[0] > 0  # the target sits on the centre


def test_fills_keep_seen_texels_and_symmetry_beats_inpainting(head):
    from headtake.core.symmetry import symmetry_plane
    from headtake.sample_scenes.sample_take import control_points, paint_albedo

    size = 256
    albedo = paint_albedo(head, size).astype(np.float32) / 255
    surface = P.surface_map(head.vertices, head.faces, head.uvs, size)
    cps = control_points(head)
    names = [c.name for c in cps]
    normal, offset = symmetry_plane(names, head.vertices[[c.vertex for c in cps]])
    side = surface.position.astype(np.float64) @ normal - offset
    hidden = surface.inside & (side > 0.004)
    known = surface.inside & ~hidden
    texture = np.where(known[..., None], albedo, 0.0)
    sym, filled = P.symmetric_fill(texture, known, surface, normal, offset)
    assert np.array_equal(sym[known], texture[known])
    both = P.inpaint_fill(sym, known | filled, region=surface.inside)
    alone = P.inpaint_fill(texture, known, region=surface.inside)
    assert np.array_equal(both[known], texture[known]) and np.array_equal(alone[known], texture[known])
    assert filled[hidden].mean() > 0.8
    assert P.psnr(both, albedo, hidden) > P.psnr(alone, albedo, hidden) + 3.0


def test_astd():
    a = np.zeros((2, 4, 4, 3), np.uint8)
    a[1] = 10
    assert P.astd(a) == pytest.approx(5.0)
    assert P.astd(np.repeat(a[:1], 3, 0)) == 0.0


@pytest.mark.parametrize("name,bits", [("t.png", 8), ("t.png", 16), ("t.exr", 16), ("t.exr", 32)])
def test_texture_files_round_trip(tmp_path, name, bits):
    rng = np.random.default_rng(0)
    img = rng.random((16, 24, 3)).astype(np.float32)
    texture_io.write_texture(tmp_path / name, img, bits)
    back = texture_io.read_texture(tmp_path / name)
    tol = {8: 1 / 255, 16: 1 / 65535 if name.endswith("png") else 1e-3, 32: 0}[bits]
    assert back.shape == img.shape and np.abs(back - img).max() <= tol + 1e-7


def test_texture_file_errors_name_the_file(tmp_path):
    with pytest.raises(ValueError, match="t.jpg"):
        texture_io.write_texture(tmp_path / "t.jpg", np.zeros((2, 2, 3)), 8)
    with pytest.raises(ValueError, match="NaN"):
        texture_io.write_texture(tmp_path / "t.png", np.full((2, 2, 3), np.nan))
    assert not any(tmp_path.iterdir())

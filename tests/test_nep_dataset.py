"""NeP's training dataset (core/nep_dataset.py) without Blender: the downsampling that keeps NeP's
pixel convention, straight alpha as NeP's loader undoes it, position-map columns as its loader
swaps them, cameras in NeP's world, and a malformed capture refused with nothing written."""

from __future__ import annotations

import json

import numpy as np
import pytest

from headtake.core import nep_dataset as nd
from headtake.core.errors import TakeError


def test_downsample_by_two_is_the_hand_computed_centred_box():
    row = np.array([0.0, 4.0, 8.0, 0.0, 0.0, 6.0])[None, :, None]
    got = nd.downsample(np.repeat(row, 2, axis=0), 2)[0, :, 0]
    # small pixel j: a[2j - 1] / 4 + a[2j] / 2 + a[2j + 1] / 4, edges repeated
    assert got.tolist() == [
        0.0 / 4 + 0.0 / 2 + 4.0 / 4,
        4.0 / 4 + 8.0 / 2 + 0.0 / 4,
        0.0 / 4 + 0.0 / 2 + 6.0 / 4,
    ]
    assert nd.downsample(np.ones((7, 5, 1)), 3).shape == (3, 2, 1)  # ceil(H / F) x ceil(W / F)


@pytest.mark.parametrize("factor", [2, 3, 4])
def test_downsampled_blob_sits_where_nep_divides_the_intrinsics(factor):
    # NeP's loader scales K by 1 / F, so a point at full-resolution pixel x (centres at integers)
    # must appear at x / F; an area resize (cv2.INTER_AREA) puts it at (x - (F - 1) / 2) / F.
    h, w, centre = 60, 80, np.array([31.3, 22.7])  # x, y in full-resolution pixels
    ys, xs = np.mgrid[0:h, 0:w]
    blob = np.exp(-((xs - centre[0]) ** 2 + (ys - centre[1]) ** 2) / (2 * 3.0**2))[..., None]
    small = nd.downsample(blob, factor)[..., 0]
    sy, sx = np.mgrid[0 : small.shape[0], 0 : small.shape[1]]
    got = np.array([(small * sx).sum(), (small * sy).sum()]) / small.sum()
    assert np.abs(got - centre / factor).max() < 1e-3
    import cv2

    area = cv2.resize(blob[..., 0], (w // factor, h // factor), interpolation=cv2.INTER_AREA)
    ay, ax = np.mgrid[0 : area.shape[0], 0 : area.shape[1]]
    shifted = np.array([(area * ax).sum(), (area * ay).sum()]) / area.sum()
    assert np.abs(shifted - centre / factor).min() > 0.2  # the half-pixel NeP's loader would miss


def test_straight_colour_is_the_surface_colour_and_neps_loader_gets_the_capture_where_solid():
    # by hand: alpha 0.2 (51 / 255) over linear premultiplied 0.1 is straight linear 0.5, sRGB
    # 0.73536 -> 188 (dividing the encoded values, 0.349 / 0.2, would give 1.75: clipped)
    colour = np.full((1, 1, 3), nd.linear_to_srgb(0.1))
    _images, rgba, clipped = nd.nep_images(colour, np.full((1, 1), 51 / 255), 1)
    assert rgba[0, 0].tolist() == [188, 188, 188, 51] and clipped == 0
    rng = np.random.default_rng(3)
    alpha = np.rint(rng.uniform(0, 1, (20, 30)) * 255) / 255
    alpha[:8] = 1.0
    alpha[-4:] = 0.0
    straight_linear = rng.uniform(0, 1, (20, 30, 3))
    capture = np.rint(nd.linear_to_srgb(straight_linear * alpha[..., None]) * 255) / 255  # as rendered
    images, rgba, clipped = nd.nep_images(capture, alpha, 1)
    assert images.dtype == np.uint8 and rgba.shape == (20, 30, 4) and clipped == 0
    assert (rgba[..., 3] == np.rint(alpha * 255)).all() and (rgba[alpha == 0] == 0).all()
    solid = alpha == 1.0  # NeP's loader (rgba / 255, rgb *= a) reads the capture there exactly
    assert np.array_equal(rgba[solid][:, :3], images[solid]) and np.array_equal(images / 255, capture)
    want = np.rint(nd.linear_to_srgb(straight_linear) * 255)
    half = alpha >= 0.5  # the 8-bit capture's rounding, divided by alpha, moves a level or two
    assert np.abs(rgba[..., :3] - want)[half].max() <= 2
    over = nd.nep_images(np.ones((1, 1, 3)), np.full((1, 1), 0.5), 1)  # brighter than its coverage
    assert over[2] == 1 and over[1][0, 0].tolist() == [255, 255, 255, 128]


def test_position_map_uv_columns_read_back_as_the_bundle_obj_writes_them():
    faces = np.array([[0, 1, 2], [2, 1, 3]])
    uvs = np.array([[[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]], [[0.9, 0.9], [0.7, 0.8], [0.25, 0.75]]])
    uv = nd.vertex_uvs(faces, uvs, 4)
    assert uv.tolist() == [[0.1, 0.2], [0.3, 0.4], [0.5, 0.6], [0.25, 0.75]]  # first corner wins
    with pytest.raises(TakeError, match="vertex 4 is on no face"):
        nd.vertex_uvs(faces, uvs, 5)
    verts = np.array([[0.1, 0.2, 0.3], [1.0, 2.0, 3.0], [0.0, 0.0, 1.0], [-1.0, 0.5, 0.0]])
    rows = nd.position_map(verts, uv, scale=0.5)
    assert rows.dtype == np.float32 and rows.shape == (4, 5)
    # ours (x, y, z) -> NeP (x, -z, y) / scale, by hand
    assert np.allclose(rows[:, :3], np.stack([verts[:, 0], -verts[:, 2], verts[:, 1]], 1) / 0.5)
    # NeP's loader swaps columns 3 and 4, maps (0, 1) to (-1, 1) (uv_map_face_roi 1); its OBJ export
    # writes vt = ((u + 1) / 2, (1 - v) / 2): that must give our UVs back
    swapped = np.concatenate([rows[:, :3], rows[:, 4:5], rows[:, 3:4]], axis=1)
    u_nep, v_nep = swapped[:, 3] * 2 - 1, swapped[:, 4] * 2 - 1
    assert np.allclose(np.stack([(u_nep + 1) / 2, (1 - v_nep) / 2], 1), uv, atol=1e-7)


def test_cameras_in_neps_world_project_as_ours_do():
    from headtake.core.cameras import arc_rig, project

    rig = arc_rig(count=5, width=64, height=48)
    points = np.random.default_rng(0).normal(0, 0.08, (50, 3))
    scale = 0.25
    poses, intrinsics = nd.nep_cameras(rig["cameras"], scale)
    nep_points = np.stack([points[:, 0], -points[:, 2], points[:, 1]], 1) / scale
    for pose, K, cam in zip(poses, intrinsics, rig["cameras"]):
        ours, _z = project(points, cam["K"], cam["camera_to_world"])
        local = (nep_points - pose[:, 3]) @ pose[:, :3]  # R^T (X - C), OpenCV camera axes
        pixels = local @ K.T
        assert np.abs(pixels[:, :2] / pixels[:, 2:] - ours).max() < 1e-9
        assert np.isclose(np.linalg.det(pose[:, :3]), 1.0)


def test_canonical_head_sits_in_neps_box_with_its_pose_undone():
    from headtake.sample_scenes.sample_take import build_sample_take

    take, _texture, truth = build_sample_take(vertex_count=2500, frame_count=12, texture_size=16)
    t = 7
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = truth["rotations"][t], truth["translations"][t]
    canonical = nd.canonical_vertices(take.vertices[t].astype(np.float64), pose, 0.25)
    assert ((canonical > nd.CANONICAL_BOX[0]) & (canonical < nd.CANONICAL_BOX[1])).all()
    assert np.allclose((canonical.min(0) + canonical.max(0)) / 2, nd.CANONICAL_BOX.mean(0))
    # NeP fits A_t by least squares from a frame's rows to the canonical rows: rigid here, so exact
    rows = np.c_[take.vertices[t].astype(np.float64), np.ones(take.vertex_count)]
    affine, *_ = np.linalg.lstsq(rows, canonical, rcond=None)
    assert np.abs(rows @ affine - canonical).max() < 1e-6


def test_an_unfinished_or_broken_capture_is_refused_and_nothing_is_written(tmp_path):
    topology = nd.Topology(np.array([[0, 1, 2]]), np.zeros((1, 3, 2)), ["a"], [0])
    capture = tmp_path / "capture"
    capture.mkdir()
    with pytest.raises(TakeError, match="manifest.json: is missing"):
        nd.write_dataset(capture, tmp_path / "nep", topology)
    (capture / "manifest.json").write_text(
        json.dumps({"format": "headtake.capture", "settings": {"frames": [0], "test_cameras": []}})
    )
    from headtake.core.cameras import arc_rig
    from headtake.core.rig import write_rig

    write_rig(arc_rig(count=2, width=8, height=6), capture / "rig.json")
    with pytest.raises(TakeError, match=r"meshes/00000.npy: is missing"):
        nd.write_dataset(capture, tmp_path / "nep", topology)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["capture"]
    with pytest.raises(ValueError, match="factor"):
        nd.write_dataset(capture, tmp_path / "nep", topology, factor=0)


def test_a_killed_dataset_write_inside_a_capture_is_cleaned_up_by_the_next_capture(tmp_path):
    from headtake.core import atomic, capture

    root = tmp_path / "capture"
    (root / "images" / "cam00").mkdir(parents=True)
    atomic.write_bytes(root / "images" / "cam00" / "00000.png", b"kept")
    (root / "images" / "cam00" / "00001.png.1a2b3c4d.partial.png").write_bytes(b"half")
    hidden = root / ".nep_dataset.1a2b3c4d.partial"  # what atomic.folder_for_write leaves when killed
    (hidden / "images_1x" / "cam00").mkdir(parents=True)
    (hidden / "images_1x" / "cam00" / "00000.png").write_bytes(b"half")
    (hidden / "kpts.npy.9f8e7d6c.partial.npy").write_bytes(b"half")
    assert capture.remove_partials(root) == 3
    assert [p.relative_to(root).as_posix() for p in root.rglob("*")] == [
        "images",
        "images/cam00",
        "images/cam00/00000.png",
    ]


def test_uv_weight_map_is_white_where_nep_samples_the_layout():
    uvs = np.array([[[0.1, 0.9], [0.4, 0.9], [0.1, 0.6]]])  # one triangle near the top of UV space
    image = nd.uv_weight_map(uvs, size=64)
    assert image.shape == (64, 64, 3) and image.dtype == np.uint8 and (image[..., 0] == image[..., 2]).all()
    rng = np.random.default_rng(1)
    bary = rng.dirichlet((1, 1, 1), 500)
    points = bary @ uvs[0]
    inner = (bary > 0.1).all(axis=1)  # away from the edges, where texel centres decide
    # NeP: grid_sample(map, (2 u - 1, 2 (1 - v) - 1)), align_corners False -> column u W - 0.5,
    # row (1 - v) H - 0.5, coded here from its formula
    col = np.rint(((2 * points[:, 0] - 1) + 1) / 2 * 64 - 0.5).astype(int)
    row = np.rint(((2 * (1 - points[:, 1]) - 1) + 1) / 2 * 64 - 0.5).astype(int)
    assert (image[row[inner], col[inner], 0] == 255).all()
    assert image[..., 0].mean() / 255 == pytest.approx(0.5 * 0.3 * 0.3, abs=0.01)  # its area
    assert (image[40:, :, 0] == 0).all()  # the bottom of the image is v near 0: nothing there

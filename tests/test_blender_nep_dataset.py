"""A Cycles capture written as NeP's training dataset (the Capture operator's NeP option,
tools/nep_dataset.py): read back as NeP's loader reads it, the take's control points and vertices
projected with the written cameras in NeP's convention (coded here, not by the writer) land where
Blender put them and on the rendered mattes, at full resolution and downsampled."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys

import numpy as np
import pytest
from test_blender_import import import_take
from test_blender_warp import take_settings

W, H = 64, 48
FRAMES = (0, 3)


def nep_world(points):
    """Ours (z up, face toward -y), metres -> NeP's world (y down, face toward -z), scale 1."""
    p = np.asarray(points, np.float64)
    return np.stack([p[:, 0], -p[:, 2], p[:, 1]], axis=1)


def nep_project(points, pose, K):
    """NeP's pinhole: camera = R^T (X - C) in OpenCV axes, pixel = K camera / z (centres at integers)."""
    cam = (points - pose[:, 3]) @ pose[:, :3]
    pix = cam @ K.T
    return pix[:, :2] / pix[:, 2:]


def load_like_nep(folder, factor):
    """What NeP's loader reads, as it reads it: sorted camera folders, the first one's sorted file
    names in every camera, images_rgba found by replacing 'images' in the path, RGB times alpha,
    intrinsics divided by the factor, position maps with columns 3 and 4 swapped."""
    from headtake.core.texture_io import read_texture

    root = folder / f"images_{factor}x"
    cams = sorted(p.name for p in root.iterdir())
    names = sorted(p.name for p in (root / cams[0]).iterdir())
    rgba = {}
    for cam in cams:
        for name in names:
            path = str(root / cam / name).replace("images", "images_rgba").replace(".jpg", ".png")
            pixels = np.rint(read_texture(path) * 255) / 255
            assert pixels.shape[2] == 4, path
            pixels[..., :3] *= pixels[..., 3:4]
            rgba[cam, name] = pixels
    data = np.load(folder / "poses_bounds.npz", allow_pickle=False)
    intrinsics = data["intrinsics"].astype(np.float64)
    intrinsics[:, :2, :3] /= factor
    maps = {}
    for name in names:
        rows = np.load(
            folder / f"prnet_{factor}x" / "global" / f"{name.split('.')[0]}.npy", allow_pickle=False
        )
        maps[name] = np.concatenate([rows[:, :3], rows[:, 4:5], rows[:, 3:4]], axis=1)
    return cams, names, rgba, data["poses"].astype(np.float64), intrinsics, data, maps


@pytest.fixture
def dataset(blender, ext, small_take, tmp_path):
    bpy = blender
    from headtake.core.cameras import arc_rig
    from headtake.core.rig import write_rig

    folder, take = small_take
    import_take(bpy, folder)
    rig = arc_rig(count=6, arc_degrees=100, distance=1.0, width=W, height=H, fov_degrees=30)
    write_rig(rig, tmp_path / "rig.json")
    out = tmp_path / "capture"
    result = bpy.ops.headtake.capture(
        directory=str(out),
        rig_file=str(tmp_path / "rig.json"),
        frames=",".join(map(str, FRAMES)),
        samples=2,
        nep_dataset=True,
    )
    assert result == {"FINISHED"}
    return bpy, take_settings(bpy), take, rig, out


def test_capture_writes_a_dataset_neps_loader_reads(dataset, ext):
    bpy, s, take, rig, out = dataset
    from bpy_extras.object_utils import world_to_camera_view
    from mathutils import Vector

    from headtake.core.texture_io import read_texture

    nep = out / "nep_dataset"
    cams, names, rgba, poses, intrinsics, data, maps = load_like_nep(nep, 1)
    assert cams == sorted(c["name"] for c in rig["cameras"]) and names == [f"{f:05d}.png" for f in FRAMES]
    for cam in cams:  # the same file names in every camera folder, in both image folders
        assert sorted(p.name for p in (nep / "images_1x" / cam).iterdir()) == names
        assert sorted(p.name for p in (nep / "images_rgba_1x" / cam).iterdir()) == names
    config = dict(
        line.split(" = ", 1) for line in (nep / "nep_config.txt").read_text().splitlines() if " = " in line
    )
    manifest = json.loads((out / "manifest.json").read_text())
    assert config["test_ids"] == "4" and cams[4] == manifest["settings"]["test_cameras"][0]
    assert config["factor"] == "1" and config["datadir"] == str(nep)
    assert read_texture(config["uvweightdir"]).shape == (1024, 1024, 3)  # NeP reads channel 0
    assert poses.shape == (6, 3, 4) and intrinsics.shape == (6, 3, 3)
    assert data["poses"].dtype == np.float32 and data["box_min"].shape == (3,)

    rig_objects = importlib.import_module(f"{ext.__name__}.addon.rig_objects")
    coll = bpy.data.collections.new("check")
    bpy.context.scene.collection.children.link(coll)
    blender_cams = dict(
        zip((c["name"] for c in rig["cameras"]), rig_objects.create_rig(rig, coll, bpy.context.scene))
    )
    scene = bpy.context.scene
    for t, frame in enumerate(FRAMES):
        name = names[t]
        points = take.control_point_positions()[frame].astype(np.float64)  # the take's own tracks
        verts = take.vertices[frame].astype(np.float64)
        # The position maps: the take's vertices in NeP's world, UVs (u, 1 - v) of each vertex's
        # first corner after the loader's swap.
        assert np.abs(maps[name][:, :3] - nep_world(verts)).max() < 1e-6
        first = {}
        for f, face in enumerate(take.faces):
            for c, v in enumerate(face):
                first.setdefault(int(v), take.uvs[f, c])
        uv = np.array([first[v] for v in range(take.vertex_count)], np.float64)
        assert np.abs(maps[name][:, 3:] - np.stack([uv[:, 0], 1 - uv[:, 1]], 1)).max() < 1e-7
        for i, cam in enumerate(cams):
            # control points: the written camera in NeP's convention against Blender's own projection
            got = nep_project(nep_world(points), poses[i], intrinsics[i])
            want = []
            for p in points:
                ndc = world_to_camera_view(scene, blender_cams[cam], Vector(p))
                want.append(
                    (ndc.x * W - 0.5, (1 - ndc.y) * H - 0.5)
                )  # Blender's window -> centres at integers
            assert np.abs(got - np.array(want)).max() < 0.01, cam
            # every vertex (from the position map, as NeP reads it) lands on the rendered matte
            alpha = rgba[cam, name][..., 3]
            px = nep_project(maps[name][:, :3].astype(np.float64), poses[i], intrinsics[i])
            inside = (px[:, 0] > -0.5) & (px[:, 0] < W - 0.5) & (px[:, 1] > -0.5) & (px[:, 1] < H - 0.5)
            xi, yi = np.rint(px[inside]).astype(int).T
            near = np.max(
                [
                    alpha[np.clip(yi + dy, 0, H - 1), np.clip(xi + dx, 0, W - 1)]
                    for dy in (-1, 0, 1)
                    for dx in (-1, 0, 1)
                ],
                axis=0,
            )
            assert inside.mean() > 0.99 and (near > 0).all(), cam
            # the RGB NeP trains on (straight colour times alpha) is the capture's colour
            capture_rgb = np.rint(read_texture(out / "images" / cam / name)[..., :3] * 255) / 255
            solid = alpha == 1.0
            assert solid.sum() > 100 and np.abs(rgba[cam, name][..., :3] - capture_rgb)[solid].max() == 0
            assert np.array_equal(
                np.rint(alpha * 255), np.rint(read_texture(out / "masks" / cam / name)[..., 0] * 255)
            )
    every = np.concatenate([m[:, :3] for m in maps.values()])
    assert np.allclose(data["box_min"], every.min(0)) and np.allclose(data["box_max"], every.max(0))
    kpts = np.load(nep / "kpts.npy", allow_pickle=False)
    assert kpts.dtype == np.int64 and kpts.tolist() == [cp.vertex for cp in take.control_points]
    canonical = np.load(nep / "canonical_vertices.npy", allow_pickle=False)
    # NeP fits each frame's affine by least squares from its rows to the canonical rows: exact on
    # the frame the canonical head was made from (the first), the rows matching vertex for vertex
    rows = np.c_[maps[names[0]][:, :3], np.ones(take.vertex_count)].astype(np.float64)
    affine, *_ = np.linalg.lstsq(rows, canonical.astype(np.float64), rcond=None)
    assert np.abs(rows @ affine - canonical).max() < 1e-5
    meta = json.loads((nep / "nep_dataset.json").read_text())
    assert meta["format"] == "headtake.nep_dataset" and meta["capture"]["settings"] == manifest["settings"]


def test_downsampled_dataset_keeps_neps_pixel_convention(dataset, ext, small_take, tmp_path):
    bpy, s, take, rig, out = dataset
    head_topology = importlib.import_module(f"{ext.__name__}.addon.nep_capture").head_topology
    from headtake.core.nep_dataset import write_dataset
    from headtake.core.texture_io import read_texture

    nep = tmp_path / "nep2"
    summary = write_dataset(out, nep, head_topology(s), factor=2)
    assert summary["views"] == 12 and summary["test_ids"] == [4]
    cams, names, rgba, poses, intrinsics, _data, maps = load_like_nep(nep, 2)
    assert rgba[cams[0], names[0]].shape == (H // 2, W // 2, 4)
    for name in names:
        for i, cam in enumerate(cams):
            alpha = rgba[cam, name][..., 3]
            full = read_texture(out / "masks" / cam / name)[..., 0].astype(np.float64)
            # the matte's centroid at half resolution is the full one's over 2 (pixel centres at
            # integers in both, as NeP's K / 2 has them), not shifted by an area resize's 1/4 px
            ys, xs = np.mgrid[0:H, 0:W]
            sy, sx = np.mgrid[0 : H // 2, 0 : W // 2]
            want = np.array([(full * xs).sum(), (full * ys).sum()]) / full.sum() / 2
            got = np.array([(alpha * sx).sum(), (alpha * sy).sum()]) / alpha.sum()
            assert np.abs(got - want).max() < 0.05, (cam, name)
            px = nep_project(maps[name][:, :3].astype(np.float64), poses[i], intrinsics[i])
            xi = np.clip(np.rint(px[:, 0]).astype(int), 0, W // 2 - 1)
            yi = np.clip(np.rint(px[:, 1]).astype(int), 0, H // 2 - 1)
            assert (alpha[yi, xi] > 0).mean() > 0.99, (cam, name)
    # The headless tool from the take folder writes the same dataset as Blender's head gave
    from conftest import ROOT

    done = subprocess.run(
        [
            sys.executable,
            str(ROOT / "tools" / "nep_dataset.py"),
            str(out),
            str(tmp_path / "tool"),
            "--take",
            str(small_take[0]),
            "--factor",
            "2",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    for rel in (
        ["poses_bounds.npz", "canonical_vertices.npy", "kpts.npy", "uv_weight_map.png"]
        + [
            f"{kind}/{cam}/{name}"
            for kind in ("images_2x", "images_rgba_2x")
            for cam in cams
            for name in names
        ]
        + [f"prnet_2x/global/{n.split('.')[0]}.npy" for n in names]
    ):
        assert (tmp_path / "tool" / rel).read_bytes() == (nep / rel).read_bytes(), rel
    again = subprocess.run(
        [
            sys.executable,
            str(ROOT / "tools" / "nep_dataset.py"),
            str(out),
            str(tmp_path / "tool"),
            "--take",
            str(small_take[0]),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert again.returncode == 1 and "is not empty" in again.stderr

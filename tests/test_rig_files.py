"""Rig presets and rig files without Blender: core/cameras.make_rig for every kind the Capture panel
offers, and core/rig.load_rig_file telling rig.json, OpenCV YAML/JSON and transforms.json apart."""

from __future__ import annotations

import math

import numpy as np
import pytest

from headtake.core import calibration
from headtake.core.cameras import PRESETS, RIG_KINDS, arc_rig, make_rig
from headtake.core.errors import TakeError
from headtake.core.rig import load_rig_file, write_rig


def known_rig():
    rig = arc_rig(count=4, arc_degrees=80.0, distance=0.7, width=64, height=48, fov_degrees=30.0)
    for i, cam in enumerate(rig["cameras"]):
        cam["K"] = cam["K"] + np.array([[3.0 * i, 0, 1.5], [0, 2.0 * i, -0.5], [0, 0, 0]])
        cam["distortion"] = [0.01 * i, -0.002, 0.0, 0.0, 0.0]
    return rig


def writers():
    def rig_json(rig, path):
        write_rig(rig, path)

    def transforms(rig, path):
        calibration.write_transforms(
            [calibration.transforms_frame(c, f"images/{c['name']}/00000.png", 0.0) for c in rig["cameras"]],
            path,
        )

    return {
        "rig.json": rig_json,
        "cameras.yaml": calibration.write_opencv,
        "cameras.json": calibration.write_opencv,  # cv2.FileStorage's JSON flavour
        "transforms.json": transforms,
    }


@pytest.mark.parametrize("name", list(writers()))
def test_every_rig_file_is_guessed_and_read_back(tmp_path, name):
    rig = known_rig()
    path = tmp_path / name
    writers()[name](rig, path)
    back = load_rig_file(path)
    assert [c["name"] for c in back["cameras"]] == [c["name"] for c in rig["cameras"]]
    for a, b in zip(rig["cameras"], back["cameras"]):
        assert (b["width"], b["height"]) == (64, 48)
        assert np.allclose(b["K"], a["K"], atol=1e-9), name
        assert np.allclose(b["camera_to_world"], a["camera_to_world"], atol=1e-9), name
        assert np.allclose(b["distortion"][:2], a["distortion"][:2], atol=1e-12), name


def test_a_broken_rig_file_is_named(tmp_path):
    for text in ("{", "\xff\xfe not text"):
        path = tmp_path / "broken.json"
        path.write_bytes(text.encode("latin-1"))
        with pytest.raises(TakeError, match="broken.json"):
            load_rig_file(path)
    with pytest.raises(TakeError, match="missing.json"):
        load_rig_file(tmp_path / "missing.json")


def directions(rig):
    return np.array([np.asarray(c["camera_to_world"])[:3, 2] for c in rig["cameras"]])  # OpenCV +Z: forward


def test_make_rig_builds_every_kind_the_panel_offers():
    kinds = [k for k, _label, _description in RIG_KINDS]
    assert kinds == ["NEP", "TOFU", "ARC", "RINGS", "SPHERE"]
    for preset in ("NEP", "TOFU"):
        a, b = make_rig(preset, count=3, width=8, height=8), PRESETS[preset]()
        assert len(a["cameras"]) == {"NEP": 12, "TOFU": 15}[preset]  # presets ignore the custom options
        assert all(
            np.array_equal(x["camera_to_world"], y["camera_to_world"])
            for x, y in zip(a["cameras"], b["cameras"])
        )
    arc = make_rig("ARC", count=5, distance=0.6, fov_degrees=40.0, width=80, height=60, arc_degrees=90.0)
    d = directions(arc)
    assert len(d) == 5 and math.degrees(math.acos(np.clip(d[0] @ d[-1], -1, 1))) == pytest.approx(
        90.0, abs=1.0
    )
    eyes = np.array([np.asarray(c["camera_to_world"])[:3, 3] for c in arc["cameras"]])
    assert np.linalg.norm(eyes - (0.0, 0.0, -0.02), axis=1) == pytest.approx(np.full(5, 0.6))
    cam = arc["cameras"][0]
    assert (cam["width"], cam["height"]) == (80, 60)
    assert 2 * math.degrees(math.atan(40 / cam["K"][0, 0])) == pytest.approx(40.0)  # horizontal field of view
    rings = make_rig("RINGS", count=10)
    elevations = np.round(np.degrees(np.arcsin(-directions(rings)[:, 2])), 6)
    assert len(rings["cameras"]) == 10 and len(set(elevations)) == 3
    assert len(make_rig("SPHERE", count=7)["cameras"]) == 7
    with pytest.raises(ValueError, match="CUBE"):
        make_rig("CUBE")


def test_deeply_nested_rig_and_capture_files_are_named_not_a_recursion_error(tmp_path):
    from headtake.core.field.fit import fit_from_capture

    deep = "[" * 100_000 + "]" * 100_000
    (tmp_path / "rig.json").write_text(deep)
    with pytest.raises(TakeError, match="rig.json"):
        load_rig_file(tmp_path / "rig.json")
    (tmp_path / "manifest.json").write_text(deep)
    with pytest.raises(TakeError, match="manifest.json"):
        fit_from_capture(tmp_path, None)

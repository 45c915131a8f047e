"""Saving control points into a take folder (no bpy): round trip through the reader, the
backup, every other key kept, bad points refused, and a failure part-way leaving take.json whole."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from headtake.core import control_points as C
from headtake.core.errors import TakeError
from headtake.core.take import ControlPoint, load_take


def edited_points(take):
    """The small take's points renamed, regrouped, one removed, one added, one free."""
    points = [ControlPoint(cp.name, cp.group, cp.vertex, cp.radius) for cp in take.control_points]
    points[0].name = "left_corner_renamed"
    points[1].group = "other"
    del points[5]
    used = {cp.vertex for cp in points}
    points.append(ControlPoint("mole", "inner_face", next(v for v in range(100) if v not in used), 0.004))
    points.append(ControlPoint("floating", "other", None, 0.01))
    return points


def test_saved_points_load_back_and_the_backup_holds_the_old_file(small_take):
    folder, take = small_take
    meta_before = json.loads((folder / "take.json").read_text())
    old_bytes = (folder / "take.json").read_bytes()
    points = edited_points(take)
    free = np.random.default_rng(1).normal(size=(take.frame_count, 1, 3)).astype(np.float32)
    C.save_control_points(folder, points, free, vertex_count=take.vertex_count)
    loaded = load_take(folder)
    assert loaded.control_points == points
    assert np.array_equal(loaded.free_control_points, free)
    assert (folder / "take.json.bak").read_bytes() == old_bytes
    meta_after = json.loads((folder / "take.json").read_text())
    for key, value in meta_before.items():
        if key != "control_points":
            assert meta_after[key] == value, key
    # saving the same points again keeps the free points' file and changes nothing
    listing = sorted(p.name for p in folder.iterdir())
    text = (folder / "take.json").read_bytes()
    C.save_control_points(folder, points, free)
    assert sorted(p.name for p in folder.iterdir()) == listing
    assert (folder / "take.json").read_bytes() == text


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda p: p.append(ControlPoint(p[0].name, "other", 3, 0.01)), "used twice"),
        (lambda p: p.append(ControlPoint("far", "other", 10**6, 0.01)), "not an index"),
        (lambda p: p.append(ControlPoint("twin", "other", p[0].vertex, 0.01)), "already carries"),
        (lambda p: p.append(ControlPoint("flat", "other", 7, 0.0)), "radius"),
        (lambda p: p.append(ControlPoint("odd", "ears", 7, 0.01)), "group"),
        (lambda p: p.append(ControlPoint("floating", "other", None, 0.01)), "on no vertex"),
    ],
)
def test_bad_points_are_refused_and_nothing_changes(small_take, change, message):
    folder, take = small_take
    points = [ControlPoint(cp.name, cp.group, cp.vertex, cp.radius) for cp in take.control_points]
    change(points)
    before = {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}
    with pytest.raises(TakeError, match=message) as info:
        C.save_control_points(folder, points)
    assert "take.json" in str(info.value)
    assert {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()} == before


def test_another_takes_folder_is_refused(small_take):
    folder, take = small_take
    with pytest.raises(TakeError, match="vertex_count"):
        C.save_control_points(folder, take.control_points, vertex_count=take.vertex_count + 1)
    assert not (folder / "take.json.bak").exists()


@pytest.mark.parametrize("failing", ["fsync", "replace"])
def test_a_failure_mid_save_leaves_the_old_take_json_whole(small_take, monkeypatch, failing):
    folder, take = small_take
    old = (folder / "take.json").read_bytes()
    points = edited_points(take)[:-1]  # no free point
    real_fsync, real_replace = os.fsync, os.replace
    writing = {"take.json": False}

    def fsync(fd):
        if writing["take.json"]:
            raise OSError(28, "No space left on device")
        return real_fsync(fd)

    def replace(src, dst):
        if str(dst).endswith("take.json"):
            raise OSError(5, "Input/output error")
        if str(dst).endswith("take.json.bak"):
            writing["take.json"] = failing == "fsync"  # the next write is take.json's
        return real_replace(src, dst)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(OSError):
        C.save_control_points(folder, points)
    monkeypatch.undo()
    assert (folder / "take.json").read_bytes() == old
    assert load_take(folder).control_points == take.control_points
    leftovers = [p.name for p in folder.iterdir() if p.name.endswith(".tmp")]
    assert leftovers == []

"""A corpus of broken takes: each case breaks a copy of a good take folder in one way and says
what the error must name."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np


def _meta(folder: Path) -> dict:
    return json.loads((folder / "take.json").read_text())


def _set_meta(folder: Path, **changes) -> None:
    meta = _meta(folder)
    meta.update(changes)
    (folder / "take.json").write_text(json.dumps(meta))


def _edit_vertices(folder: Path, edit) -> None:
    v = np.load(folder / "vertices.npy")
    v = edit(v)
    np.save(folder / "vertices.npy", v)


def _control_points(folder: Path, edit) -> None:
    meta = _meta(folder)
    edit(meta["control_points"])
    (folder / "take.json").write_text(json.dumps(meta))


def _per_frame_objs(folder: Path, broken_frame: int, how: str) -> None:
    """Rewrite the take as one OBJ per frame, breaking one frame."""
    v = np.load(folder / "vertices.npy")
    f = np.load(folder / "faces.npy")
    (folder / "frames").mkdir()
    for t, verts in enumerate(v):
        if t == broken_frame and how == "missing":
            continue
        if t == broken_frame and how == "fewer":
            verts = verts[:-5]
        lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in verts]
        keep = f if how != "fewer" or t != broken_frame else f[(f < len(verts)).all(1)]
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in keep]
        (folder / "frames" / f"{t:04d}.obj").write_text("\n".join(lines) + "\n")
    os.remove(folder / "vertices.npy")
    _set_meta(folder, vertices={"frames": "frames/{frame:04d}.obj"})


def _pickle_faces(folder: Path) -> None:
    np.save(folder / "faces.npy", np.array([{"evil": 1}], dtype=object), allow_pickle=True)


def _truncate(folder: Path, name: str) -> None:
    data = (folder / name).read_bytes()
    (folder / name).write_bytes(data[: len(data) // 3])


def _escape_symlink(folder: Path) -> None:
    outside = folder.parent / "outside_faces.npy"
    os.replace(folder / "faces.npy", outside)
    os.symlink(outside, folder / "faces.npy")


def _faces_as(folder: Path, dtype, face: int, index: int) -> None:
    """Save faces.npy in `dtype` with one corner of `face` set to `index` (exact, no wrapping)."""
    faces = np.load(folder / "faces.npy").astype(dtype)
    faces[face, 2] = index
    np.save(folder / "faces.npy", faces)


def _stable_as(folder: Path, dtype, index: int) -> None:
    stable = np.load(folder / "stable_vertices.npy").astype(dtype)
    stable[1] = index
    np.save(folder / "stable_vertices.npy", stable)


def _deep_json(folder: Path) -> None:
    meta = (folder / "take.json").read_text()
    (folder / "take.json").write_text(meta[:-2] + ', "deep": ' + "[" * 100000 + "]" * 100000 + "}\n")


# name -> (break(folder), fragments the message must contain: file name first, frame if any)
CASES = {
    "no_take_json": (lambda d: os.remove(d / "take.json"), ["no take.json"]),
    "invalid_json": (lambda d: (d / "take.json").write_text('{"format": '), ["take.json", "not valid JSON"]),
    "wrong_format": (lambda d: _set_meta(d, format="something.else"), ["take.json", "'format'"]),
    "future_version": (lambda d: _set_meta(d, format_version=99), ["take.json", "format_version"]),
    "zero_fps": (lambda d: _set_meta(d, fps=0), ["take.json", "'fps' must be > 0"]),
    "nan_fps": (
        lambda d: (d / "take.json").write_text(
            (d / "take.json").read_text().replace('"fps": 30.0', '"fps": NaN')
        ),
        ["take.json", "NaN"],
    ),
    "vertices_missing": (lambda d: os.remove(d / "vertices.npy"), ["vertices.npy", "missing"]),
    "wrong_vertex_count": (
        lambda d: _edit_vertices(d, lambda v: v[:, :-1]),
        ["vertices.npy", "vertex_count"],
    ),
    "missing_frames": (lambda d: _edit_vertices(d, lambda v: v[:-2]), ["vertices.npy", "frames", "missing"]),
    "nan_vertex": (
        lambda d: _edit_vertices(d, lambda v: (v.__setitem__((3, 17, 1), np.nan), v)[1]),
        ["vertices.npy", "frame 3", "vertex 17", "NaN"],
    ),
    "inf_vertex": (
        lambda d: _edit_vertices(d, lambda v: (v.__setitem__((5, 2, 0), np.inf), v)[1]),
        ["vertices.npy", "frame 5", "vertex 2"],
    ),
    "face_out_of_range": (
        lambda d: np.save(
            d / "faces.npy", np.concatenate([np.load(d / "faces.npy"), [[0, 1, 10**7]]]).astype(np.int32)
        ),
        ["faces.npy", "outside"],
    ),
    # 2**63 + 1 wraps to 1 in int32 (the face then "repeats a vertex"); 2**32 + 7 wraps to 7 silently
    "uint64_face_overflows": (
        lambda d: _faces_as(d, np.uint64, 11, 2**63 + 1),
        ["faces.npy", "face 11", str(2**63 + 1), "outside 0..2499"],
    ),
    "int64_face_wraps": (
        lambda d: _faces_as(d, np.int64, 12, 2**32 + 7),
        ["faces.npy", "face 12", str(2**32 + 7), "outside"],
    ),
    "uint32_face_large": (
        lambda d: _faces_as(d, np.uint32, 13, 2**32 - 1),
        ["faces.npy", "face 13", str(2**32 - 1), "outside"],
    ),
    "stable_vertex_wraps": (
        lambda d: _stable_as(d, np.int64, 2**32 + 5),
        ["stable_vertices.npy", f"vertex index {2**32 + 5}", "outside"],
    ),
    "deeply_nested_json": (_deep_json, ["take.json", "nested more than 32 levels"]),
    "float_faces": (
        lambda d: np.save(d / "faces.npy", np.load(d / "faces.npy").astype(np.float32)),
        ["faces.npy", "dtype"],
    ),
    "pickled_faces": (_pickle_faces, ["faces.npy", "not a readable .npy"]),
    "truncated_vertices": (lambda d: _truncate(d, "vertices.npy"), ["vertices.npy", "not a readable .npy"]),
    "control_vertex_out_of_range": (
        lambda d: _control_points(d, lambda cps: cps[4].__setitem__("vertex", 10**6)),
        ["take.json", "control point 4", "not an index"],
    ),
    "zero_radius": (
        lambda d: _control_points(d, lambda cps: cps[2].__setitem__("radius", 0.0)),
        ["take.json", "control point 2", "radius"],
    ),
    "duplicate_control_name": (
        lambda d: _control_points(d, lambda cps: cps[1].__setitem__("name", cps[0]["name"])),
        ["take.json", "used twice"],
    ),
    "path_escapes": (lambda d: _set_meta(d, faces="../faces.npy"), ["take.json", "leaves the take folder"]),
    "absolute_path": (lambda d: _set_meta(d, faces="/etc/passwd"), ["take.json", "must be relative"]),
    "symlink_escapes": (_escape_symlink, ["take.json", "leaves the take folder"]),
    "hostile_pattern": (
        lambda d: _set_meta(d, vertices={"frames": "{frame.__class__}.obj"}),
        ["take.json", "{frame} field"],
    ),
    "part_label_out_of_range": (
        lambda d: np.save(d / "parts.npy", np.full(len(np.load(d / "vertices.npy")[0]), 9, np.uint8)),
        ["parts.npy", "part label 9"],
    ),
    "frame_file_missing": (lambda d: _per_frame_objs(d, 3, "missing"), ["0003.obj", "frame 3", "missing"]),
    "frame_topology_differs": (
        lambda d: _per_frame_objs(d, 2, "fewer"),
        ["0002.obj", "frame 2", "same topology"],
    ),
}

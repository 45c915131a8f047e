"""The take format: a folder holding a tracked head performance in one topology.

A take folder holds `take.json` and the files it names (all paths relative, inside the folder):

    take.json            format name and version, fps, frame and vertex counts, units, file names
    vertices.npy         (T, N, 3) float32, metres, +Z up, the face looking down -Y
      or frames/*.obj    one OBJ or PLY per frame (`"vertices": {"frames": "frames/{frame:04d}.ply"}`)
    faces.npy            (F, 3) integer triangles (read as int32), the same on every frame
    uvs.npy              optional (F, 3, 2) float32 per-corner UVs, shared by every frame
    texture.png          optional albedo for those UVs
    stable_vertices.npy  optional (S,) int32: vertices that move rigidly with the skull (head pose fit)
    free_control_points.npy  optional (T, P, 3) float32: positions of control points on no vertex
    rig.json             optional camera rig (see core/rig.py)
    parts.npy            optional (N,) uint8 part label per vertex, names in take.json "parts"

Control points are listed in take.json: name, group, vertex index (or null for a free point,
whose positions come from free_control_points.npy in list order) and radius in metres.
Loading validates everything and raises TakeError naming the file and the frame.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import atomic, pose
from .errors import TakeError
from .json_file import read_json

FORMAT_NAME = "headtake.take"
FORMAT_VERSION = 1
TAKE_FILE = "take.json"
CONTROL_GROUPS = (
    "left_eye",
    "right_eye",
    "nose",
    "mouth",
    "left_brow",
    "right_brow",
    "outer_face",
    "inner_face",
    "other",
)
_FRAME_PATTERN = re.compile(r"^[^{}]*\{frame(:0?[1-9]d)?\}[^{}]*$")
_MESH_SUFFIXES = (".obj", ".ply")


@dataclass
class ControlPoint:
    """A semantic point on the head. `vertex` is its mesh vertex, or None for a free point."""

    name: str
    group: str
    vertex: int | None
    radius: float  # metres: the Gaussian width r_i of the warp (NeP eq. 4)


@dataclass
class Take:
    """A loaded take. Arrays are in metres; T frames, N vertices, F triangles, K control points."""

    name: str
    fps: float
    vertices: np.ndarray  # (T, N, 3) float32; may be a read-only memory map
    faces: np.ndarray  # (F, 3) int32
    control_points: list[ControlPoint]
    uvs: np.ndarray | None = None  # (F, 3, 2) float32 per-corner
    free_control_points: np.ndarray | None = None  # (T, P, 3) float32
    stable_vertices: np.ndarray | None = None  # (S,) int32
    texture: Path | None = None  # absolute path of the albedo image
    rig: dict | None = None  # parsed rig.json, see core/rig.py
    parts: dict | None = None  # {"names": [str], "labels": (N,) int} facial parts per vertex
    folder: Path | None = None  # where it was loaded from
    extra: dict = field(default_factory=dict)  # unknown take.json keys, kept for round trips

    @property
    def frame_count(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def vertex_count(self) -> int:
        return int(self.vertices.shape[1])

    def control_point_positions(self, frames=slice(None)) -> np.ndarray:
        """Positions (T, K, 3) float32 of every control point on the chosen frames."""
        verts = self.vertices[frames]
        out = np.empty(verts.shape[:1] + (len(self.control_points), 3), dtype=np.float32)
        free = 0
        for k, cp in enumerate(self.control_points):
            if cp.vertex is None:
                out[:, k] = self.free_control_points[frames][:, free]
                free += 1
            else:
                out[:, k] = verts[:, cp.vertex]
        return out


# ----------------------------------------------------------------------------- reading


def load_take(folder: str | Path, check_finite: bool = True) -> Take:
    """Read and validate the take in `folder` (or the folder of a take.json path)."""
    folder = Path(folder)
    if folder.name == TAKE_FILE:
        folder = folder.parent
    folder = folder.resolve()
    meta_path = folder / TAKE_FILE
    if not meta_path.is_file():
        raise TakeError("no take.json here: a take folder needs one", folder)
    meta = read_json(meta_path)
    if not isinstance(meta, dict):
        raise TakeError("top level must be a JSON object", meta_path)

    fmt = meta.get("format")
    if fmt != FORMAT_NAME:
        raise TakeError(f"'format' is {fmt!r}, expected {FORMAT_NAME!r}", meta_path)
    version = meta.get("format_version")
    if not isinstance(version, int) or isinstance(version, bool) or not 1 <= version <= FORMAT_VERSION:
        raise TakeError(
            f"'format_version' {version!r} is not supported (this Head Take reads 1 to {FORMAT_VERSION})",
            meta_path,
        )
    units = meta.get("units", "m")
    if units != "m":
        raise TakeError(f"'units' is {units!r}; takes are in metres ('m')", meta_path)
    fps = _number(meta, "fps", meta_path)
    if not fps > 0:
        raise TakeError(f"'fps' must be > 0, got {fps}", meta_path)
    frame_count = _count(meta, "frame_count", meta_path, minimum=1)
    vertex_count = _count(meta, "vertex_count", meta_path, minimum=3)
    name = meta.get("name", folder.name)
    if not isinstance(name, str) or not name.strip():
        raise TakeError("'name' must be a non-empty string", meta_path)

    faces_path = _member(folder, meta, "faces", meta_path)
    raw_faces = _load_array(faces_path, kind="i", ndim=2, last=3, what="faces")
    if len(raw_faces) == 0:
        raise TakeError("no faces", faces_path)
    # Checked in the file's own dtype: a cast first would wrap uint64 or large int64 indices.
    outside = _outside(raw_faces, vertex_count)
    bad = np.flatnonzero(outside.any(1))
    if len(bad):
        f = int(bad[0])
        index = int(raw_faces[f][outside[f]][0])
        raise TakeError(
            f"face {f} {raw_faces[f].tolist()} has vertex index {index} outside 0..{vertex_count - 1} "
            f"({len(bad)} faces out of range)",
            faces_path,
        )
    faces = raw_faces.astype(np.int32, copy=False)
    degenerate = np.flatnonzero(
        (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
    )
    if len(degenerate):
        f = int(degenerate[0])
        raise TakeError(f"face {f} repeats a vertex: {faces[f].tolist()}", faces_path)

    vertices = _load_vertices(folder, meta, meta_path, frame_count, vertex_count, faces, check_finite)

    uvs = None
    if meta.get("uvs") is not None:
        uv_path = _member(folder, meta, "uvs", meta_path)
        uvs = _load_array(uv_path, kind="f", ndim=3, last=2, what="per-corner UVs")
        if uvs.shape[:2] != faces.shape:
            raise TakeError(
                f"shape {uvs.shape}, expected ({len(faces)}, 3, 2): one UV per face corner", uv_path
            )
        if not np.isfinite(uvs).all():
            raise TakeError("UVs hold NaN or Inf", uv_path)
        uvs = uvs.astype(np.float32, copy=False)

    stable = None
    if meta.get("stable_vertices") is not None:
        sp = _member(folder, meta, "stable_vertices", meta_path)
        stable = _load_array(sp, kind="i", ndim=1, what="stable vertex indices")
        if len(stable) < 3:
            raise TakeError("at least 3 stable vertices are needed for a head pose", sp)
        out = stable[_outside(stable, vertex_count)]
        if len(out):
            raise TakeError(f"vertex index {int(out[0])} outside 0..{vertex_count - 1}", sp)
        problem = pose.stable_vertices_problem(vertices[0], stable)
        if problem:
            raise TakeError(problem, sp)
        stable = stable.astype(np.int32)

    control_points = _parse_control_points(meta, meta_path, vertex_count)
    n_free = sum(cp.vertex is None for cp in control_points)
    free = None
    if n_free or meta.get("free_control_points") is not None:
        fp = _member(folder, meta, "free_control_points", meta_path)
        free = _load_array(fp, kind="f", ndim=3, last=3, what="free control points")
        if free.shape != (frame_count, n_free, 3):
            raise TakeError(
                f"shape {free.shape}, expected ({frame_count}, {n_free}, 3): one position "
                f"per frame for each control point whose vertex is null",
                fp,
            )
        finite = np.isfinite(free).all(axis=(1, 2))
        if not finite.all():
            raise TakeError("control point position is NaN or Inf", fp, int(np.argmin(finite)))
        free = free.astype(np.float32, copy=False)

    texture = None
    if meta.get("texture") is not None:
        texture = _member(folder, meta, "texture", meta_path)

    parts = None
    if meta.get("parts") is not None:
        spec = meta["parts"]
        names = spec.get("names") if isinstance(spec, dict) else None
        if (
            not isinstance(names, list)
            or not names
            or len(set(names)) != len(names)
            or not all(isinstance(n, str) and n for n in names)
            or len(names) > 255
        ):
            raise TakeError("'parts.names' must be a list of up to 255 unique names", meta_path)
        lp = resolve_member(folder, spec.get("labels"), meta_path, "parts.labels")
        if not lp.is_file():
            raise TakeError("file named by 'parts.labels' is missing", lp)
        labels = _load_array(lp, kind="i", ndim=1, what="part labels")
        if labels.shape != (vertex_count,):
            raise TakeError(f"shape {labels.shape}, expected ({vertex_count},): one part per vertex", lp)
        bad = labels[_outside(labels, len(names))]
        if len(bad):
            raise TakeError(
                f"part label {int(bad[0])} is not an index into parts.names (0..{len(names) - 1})", lp
            )
        parts = {"names": list(names), "labels": labels.astype(np.int32)}

    rig = None
    if meta.get("rig") is not None:
        from .rig import load_rig

        rig = load_rig(_member(folder, meta, "rig", meta_path))

    known = {
        "format",
        "format_version",
        "name",
        "fps",
        "frame_count",
        "vertex_count",
        "units",
        "vertices",
        "faces",
        "uvs",
        "texture",
        "stable_vertices",
        "control_points",
        "free_control_points",
        "rig",
        "parts",
    }
    extra = {k: v for k, v in meta.items() if k not in known}
    return Take(
        name=name,
        fps=fps,
        vertices=vertices,
        faces=faces,
        control_points=control_points,
        uvs=uvs,
        free_control_points=free,
        stable_vertices=stable,
        texture=texture,
        rig=rig,
        parts=parts,
        folder=folder,
        extra=extra,
    )


def _number(meta: dict, key: str, path: Path) -> float:
    value = meta.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise TakeError(f"'{key}' must be a finite number, got {value!r}", path)
    return float(value)


def _count(meta: dict, key: str, path: Path, minimum: int) -> int:
    value = meta.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise TakeError(f"'{key}' must be an integer >= {minimum}, got {value!r}", path)
    return value


def resolve_member(folder: Path, relative, source: Path, key: str) -> Path:
    """The file `relative` inside `folder`; refuses absolute paths and anything escaping it."""
    if not isinstance(relative, str) or not relative:
        raise TakeError(f"'{key}' must be a relative file name, got {relative!r}", source)
    if os.path.isabs(relative) or relative.startswith(("~", "\\")) or "\0" in relative:
        raise TakeError(f"'{key}' path {relative!r} must be relative to the take folder", source)
    candidate = (folder / relative).resolve()
    root = folder.resolve()
    if candidate != root and root not in candidate.parents:
        raise TakeError(f"'{key}' path {relative!r} leaves the take folder", source)
    return candidate


def _member(folder: Path, meta: dict, key: str, source: Path) -> Path:
    path = resolve_member(folder, meta.get(key), source, key)
    if not path.is_file():
        raise TakeError(f"file named by '{key}' is missing", path)
    return path


def _load_npy(path: Path, mmap: bool = False) -> np.ndarray:
    if path.suffix.lower() != ".npy":
        raise TakeError("expected a .npy file", path)
    try:
        array = np.load(path, allow_pickle=False, mmap_mode="r" if mmap else None)
    except (ValueError, OSError, EOFError) as exc:
        raise TakeError(f"not a readable .npy array: {exc}", path) from None
    if not isinstance(array, np.ndarray):
        raise TakeError("holds an archive, expected one .npy array", path)
    return array


def _load_array(
    path: Path, kind: str, ndim: int, last: int | None = None, what: str = "array", mmap: bool = False
) -> np.ndarray:
    array = _load_npy(path, mmap=mmap)
    ok_kind = array.dtype.kind in ("iu" if kind == "i" else "f")
    if not ok_kind:
        raise TakeError(
            f"{what} have dtype {array.dtype}, expected {'integers' if kind == 'i' else 'floats'}", path
        )
    if array.ndim != ndim or (last is not None and array.shape[-1] != last):
        want = "(" + ", ".join(["n"] * (ndim - 1) + [str(last) if last else "n"]) + ")"
        raise TakeError(f"{what} have shape {array.shape}, expected {want}", path)
    return array


def _outside(indices: np.ndarray, count: int) -> np.ndarray:
    """Which integer indices (any integer dtype, uncast) fall outside 0..count - 1."""
    low = indices < 0 if indices.dtype.kind == "i" else np.zeros(indices.shape, bool)
    return low | (indices >= count)


def _load_vertices(folder, meta, meta_path, frame_count, vertex_count, faces, check_finite):
    spec = meta.get("vertices")
    if isinstance(spec, dict):
        return _load_frame_files(folder, spec, meta_path, frame_count, vertex_count, faces, check_finite)
    path = _member(folder, meta, "vertices", meta_path)
    verts = _load_array(path, kind="f", ndim=3, last=3, what="vertices", mmap=True)
    if verts.shape[0] != frame_count:
        missing = (
            f"; frames {verts.shape[0]} to {frame_count - 1} are missing"
            if verts.shape[0] < frame_count
            else ""
        )
        raise TakeError(
            f"holds {verts.shape[0]} frames, take.json says frame_count {frame_count}{missing}", path
        )
    if verts.shape[1] != vertex_count:
        raise TakeError(
            f"holds {verts.shape[1]} vertices per frame, take.json says vertex_count {vertex_count}", path
        )
    if verts.dtype != np.float32:
        verts = np.ascontiguousarray(verts, dtype=np.float32)
    if check_finite:
        _check_finite_frames(verts, path)
    return verts


def _check_finite_frames(verts: np.ndarray, path: Path, chunk: int = 64) -> None:
    for start in range(0, len(verts), chunk):
        block = verts[start : start + chunk]
        finite = np.isfinite(block).all(axis=2)
        if not finite.all():
            bad_frame, bad_vertex = np.argwhere(~finite)[0]
            raise TakeError(f"vertex {int(bad_vertex)} is NaN or Inf", path, start + int(bad_frame))


def _load_frame_files(folder, spec, meta_path, frame_count, vertex_count, faces, check_finite):
    pattern = spec.get("frames")
    if not isinstance(pattern, str) or not _FRAME_PATTERN.match(pattern):
        raise TakeError(
            "'vertices.frames' must be a relative file pattern with one {frame} field, "
            f"such as 'frames/{{frame:04d}}.obj'; got {pattern!r}",
            meta_path,
        )
    first = int(spec.get("first_frame", 0)) if isinstance(spec.get("first_frame", 0), int) else None
    if first is None or first < 0:
        raise TakeError("'vertices.first_frame' must be an integer >= 0", meta_path)
    out = np.empty((frame_count, vertex_count, 3), dtype=np.float32)
    for t in range(frame_count):
        rel = pattern.format(frame=first + t)
        path = resolve_member(folder, rel, meta_path, "vertices.frames")
        if path.suffix.lower() not in _MESH_SUFFIXES:
            raise TakeError("frame files must be .obj or .ply", path, t)
        if not path.is_file():
            raise TakeError("frame file is missing", path, t)
        verts, frame_faces = read_mesh_file(path, t)
        if len(verts) != vertex_count:
            raise TakeError(
                f"has {len(verts)} vertices, the take has {vertex_count}: every frame needs "
                f"the same topology",
                path,
                t,
            )
        if frame_faces is not None and len(frame_faces) and not np.array_equal(frame_faces, faces):
            raise TakeError("faces differ from faces.npy: every frame needs the same topology", path, t)
        if check_finite and not np.isfinite(verts).all():
            v = int(np.argwhere(~np.isfinite(verts).all(1))[0, 0])
            raise TakeError(f"vertex {v} is NaN or Inf", path, t)
        out[t] = verts
    return out


def read_mesh_file(path: Path, frame: int | None = None):
    """Vertices (N, 3) float32 and triangle faces (F, 3) int32 (or None) of an OBJ or PLY, in file order."""
    if Path(path).suffix.lower() == ".obj":  # NumPy reader: several times faster than trimesh's
        from .obj_frames import read_obj

        mesh = read_obj(path, frame)
        return mesh.vertices, mesh.triangles()
    import trimesh

    try:
        mesh = trimesh.load(path, process=False, maintain_order=True, force="mesh")
    except Exception as exc:  # trimesh raises many types for broken files
        raise TakeError(f"cannot read mesh: {exc}", path, frame) from None
    verts = np.asarray(getattr(mesh, "vertices", np.empty((0, 3))), dtype=np.float32)
    faces = getattr(mesh, "faces", None)
    return verts, None if faces is None else np.asarray(faces, dtype=np.int32)


def _parse_control_points(meta: dict, path: Path, vertex_count: int) -> list[ControlPoint]:
    entries = meta.get("control_points", [])
    if not isinstance(entries, list):
        raise TakeError("'control_points' must be a list", path)
    points, names, vertices = [], set(), {}
    for i, entry in enumerate(entries):
        where = f"control point {i}"
        if not isinstance(entry, dict):
            raise TakeError(f"{where} must be an object", path)
        name = entry.get("name")
        if not isinstance(name, str) or not name:
            raise TakeError(f"{where} needs a non-empty 'name'", path)
        where = f"control point {i} ({name!r})"
        if name in names:
            raise TakeError(f"{where}: the name is used twice", path)
        group = entry.get("group", "other")
        if group not in CONTROL_GROUPS:
            raise TakeError(f"{where}: group {group!r} is not one of {', '.join(CONTROL_GROUPS)}", path)
        vertex = entry.get("vertex")
        if vertex is not None:
            if isinstance(vertex, bool) or not isinstance(vertex, int) or not 0 <= vertex < vertex_count:
                raise TakeError(f"{where}: vertex {vertex!r} is not an index in 0..{vertex_count - 1}", path)
            if vertex in vertices:
                raise TakeError(
                    f"{where}: vertex {vertex} already carries control point {vertices[vertex]!r}", path
                )
            vertices[vertex] = name
        radius = entry.get("radius")
        if (
            isinstance(radius, bool)
            or not isinstance(radius, (int, float))
            or not math.isfinite(radius)
            or radius <= 0
        ):
            raise TakeError(f"{where}: radius must be a number > 0 (metres), got {radius!r}", path)
        names.add(name)
        points.append(ControlPoint(name=name, group=group, vertex=vertex, radius=float(radius)))
    return points


# ----------------------------------------------------------------------------- writing


def write_take(take: Take, folder: str | Path, texture_bytes: bytes | None = None) -> Path:
    """Write `take` as a take folder (vertices as .npy) and return the take.json path.

    The texture is copied from `take.texture` unless `texture_bytes` (an encoded image) is given.
    Every file is written atomically (core/atomic.py); take.json and rig.json are serialised before
    any file is written, and take.json is written last, so a folder with a take.json is complete.
    """
    folder = Path(folder)
    meta = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "name": take.name,
        "fps": float(take.fps),
        "frame_count": take.frame_count,
        "vertex_count": take.vertex_count,
        "units": "m",
        "vertices": "vertices.npy",
        "faces": "faces.npy",
    }
    arrays = {
        "vertices.npy": np.asarray(take.vertices, dtype=np.float32),
        "faces.npy": np.asarray(take.faces, dtype=np.int32),
    }
    for key, value, dtype in (
        ("uvs", take.uvs, np.float32),
        ("stable_vertices", take.stable_vertices, np.int32),
        ("free_control_points", take.free_control_points, np.float32),
    ):
        if value is not None:
            arrays[f"{key}.npy"] = np.asarray(value, dtype=dtype)
            meta[key] = f"{key}.npy"
    texture = None
    if texture_bytes is not None or take.texture is not None:
        suffix = ".png" if take.texture is None else Path(take.texture).suffix.lower()
        data = texture_bytes if texture_bytes is not None else Path(take.texture).read_bytes()
        texture = (f"texture{suffix}", data)
        meta["texture"] = texture[0]
    if take.parts is not None:
        arrays["parts.npy"] = np.asarray(take.parts["labels"], np.uint8)
        meta["parts"] = {"names": list(take.parts["names"]), "labels": "parts.npy"}
    rig_text = None
    if take.rig is not None:
        from .rig import rig_document

        rig_text = json.dumps(rig_document(take.rig), indent=1) + "\n"
        meta["rig"] = "rig.json"
    meta["control_points"] = [
        {"name": cp.name, "group": cp.group, "vertex": cp.vertex, "radius": cp.radius}
        for cp in take.control_points
    ]
    meta.update(take.extra)
    take_text = json.dumps(meta, indent=1) + "\n"  # a value JSON cannot hold fails here, before any file

    folder.mkdir(parents=True, exist_ok=True)
    for name, array in arrays.items():
        atomic.write_npy(folder / name, array)
    if texture is not None:
        atomic.write_bytes(folder / texture[0], texture[1])
    if rig_text is not None:
        atomic.write_text(folder / "rig.json", rig_text)
    atomic.write_text(folder / TAKE_FILE, take_text)
    return folder / TAKE_FILE

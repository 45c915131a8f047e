"""Export the edited take: every frame of the head as its modifiers show it (the frame cache, every
edit, the control points' live offsets), for other tools.

Alembic and USD go through Blender's own exporters, which evaluate the scene frame by frame and
stream to the file. OBJ and PLY frames (one file a frame, the take's polygons, UVs and texture) and
the PC2 / MDD point caches (the rest frame as an OBJ beside them) are written here, a frame a
step: only one frame is ever held. Positions are world space, metres, Blender's axes (+Z up).
Everything is written under temporary names and renamed at the end, so an Esc or a failure leaves
the disk as it was; the scene's frame and selection are put back however the export ends.
"""

from __future__ import annotations

import contextlib
import re
from pathlib import Path

import bpy
import numpy as np

from ..core import atomic
from ..core.errors import TakeError

FORMATS = (
    ("ABC", "Alembic (.abc)", "One Alembic archive, through Blender's Alembic exporter"),
    ("USD", "USD (.usdc)", "One USD stage, through Blender's USD exporter"),
    ("OBJ", "OBJ frames", "A folder of one OBJ a frame, with the take's UVs and texture"),
    ("PLY", "PLY frames", "A folder of one binary PLY a frame, with per-corner UVs"),
    ("PC2", "PC2 point cache", "A folder: the rest frame as OBJ and every frame as a .pc2"),
    ("MDD", "MDD point cache", "A folder: the rest frame as OBJ and every frame as a .mdd"),
)
SINGLE_FILE = {"ABC": (".abc",), "USD": (".usd", ".usdc", ".usda")}


def frame_positions(head, depsgraph, out: np.ndarray) -> np.ndarray:
    """The head's evaluated vertices on the current frame into `out` (N, 3) float32, world space."""
    evaluated = head.evaluated_get(depsgraph)
    mesh = evaluated.data
    if len(mesh.vertices) != len(out):
        raise TakeError(
            f"head '{head.name}': {len(mesh.vertices)} vertices evaluated, the take has {len(out)}"
        )
    attr = mesh.attributes.get("position")
    if attr is not None and attr.domain == "POINT" and attr.data_type == "FLOAT_VECTOR":
        attr.data.foreach_get("vector", out.reshape(-1))
    else:
        mesh.vertices.foreach_get("co", out.reshape(-1))
    matrix = np.array(evaluated.matrix_world, dtype=np.float64)
    if not np.array_equal(matrix, np.eye(4)):
        out[:] = out @ matrix[:3, :3].T + matrix[:3, 3]
    return out


def head_polygons(mesh) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The head mesh's polygons as the take holds them: corners (C,) int32, sizes (P,) int32, and
    the active UV map's per-corner UVs (C, 2) float32 or None."""
    corners = np.empty(len(mesh.loops), np.int32)
    mesh.loops.foreach_get("vertex_index", corners)
    sizes = np.empty(len(mesh.polygons), np.int32)
    mesh.polygons.foreach_get("loop_total", sizes)
    uvs = None
    layer = mesh.uv_layers.active
    if layer is not None:
        uvs = np.empty(len(mesh.loops) * 2, np.float32)
        layer.data.foreach_get("uv", uvs)
        uvs = uvs.reshape(-1, 2)
    return corners, sizes, uvs


def file_stem(name: str) -> str:
    """A take's name as a file name stem (letters, digits, ._- kept)."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "take"


def frame_range(settings, start: int | None, end: int | None) -> tuple[int, int]:
    """Scene frames start..end (both included; default the take's), refused outside the take."""
    first, last = settings.first_frame, settings.first_frame + settings.frame_count - 1
    start = first if start is None else int(start)
    end = last if end is None else int(end)
    if end < start:
        raise ValueError(f"frame range {start} to {end} holds no frame")
    if start < first or end > last:
        raise ValueError(f"frames {start} to {end} reach outside the take (scene frames {first} to {last})")
    return start, end


@contextlib.contextmanager
def _kept_scene(context, head):
    """Only `head` selected (the exporters' 'selected only'), the frame and range kept; all put back."""
    scene, view_layer = context.scene, context.view_layer
    saved_frame = (scene.frame_current, scene.frame_subframe)
    saved_range = (scene.frame_start, scene.frame_end)
    selected = [o for o in view_layer.objects if o.select_get()]
    active = view_layer.objects.active
    try:
        for obj in selected:
            obj.select_set(False)
        head.select_set(True)
        view_layer.objects.active = head
        yield
    finally:
        head.select_set(False)
        for obj in selected:
            if obj.name in view_layer.objects:
                obj.select_set(True)
        view_layer.objects.active = active
        scene.frame_start, scene.frame_end = saved_range
        scene.frame_set(saved_frame[0], subframe=saved_frame[1])


def chunk_paths(path: Path, start: int, end: int, chunk: int) -> list[tuple[Path, int, int]]:
    """An Alembic export in archives of `chunk` frames: (path, first, last) each, named
    <stem>_<first>-<last><suffix> beside `path` (scene frames, four digits)."""
    return [
        (
            path.with_name(f"{path.stem}_{a:04d}-{min(a + chunk - 1, end):04d}{path.suffix}"),
            a,
            min(a + chunk - 1, end),
        )
        for a in range(start, end + 1, chunk)
    ]


def export_steps(
    context,
    coll,
    path: str | Path,
    fmt: str,
    start: int | None = None,
    end: int | None = None,
    chunk: int = 0,
):
    """Export the take collection `coll`'s head, scene frames start..end, as `fmt` (FORMATS) to
    `path` (a file for ABC/USD, a new folder otherwise). Yields (fraction, text); returns a report.
    chunk > 0 (Alembic only): archives of that many frames each (chunk_paths), which bounds the
    memory Blender's exporter holds while it runs (README, "Alembic memory")."""
    settings = coll.headtake
    head = settings.head
    fmt = fmt.upper()
    if head is None or head.type != "MESH":
        raise TakeError(f"take '{coll.name}' has no head mesh")
    if fmt not in {f[0] for f in FORMATS}:
        raise ValueError(f"unknown format {fmt!r}: choose one of {', '.join(f[0].lower() for f in FORMATS)}")
    path = Path(path)
    start, end = frame_range(settings, start, end)
    if fmt in SINGLE_FILE:
        if path.suffix.lower() not in SINGLE_FILE[fmt]:
            path = path.with_name(path.name + SINGLE_FILE[fmt][0])
        if path.is_dir():
            raise ValueError(f"{path} is a folder: give a file name")
        if not path.parent.is_dir():
            raise ValueError(f"{path.parent}: no such folder")
    elif path.exists() and (not path.is_dir() or any(path.iterdir())):
        raise ValueError(f"{path}: export frames into a new or empty folder")
    total = end - start + 1
    name = file_stem(settings.take_name or coll.name)
    if chunk and fmt != "ABC":
        raise ValueError(f"chunks are for Alembic only, not {fmt}")
    if chunk < 0:
        raise ValueError(f"chunk {chunk}: give a number of frames, or 0 for one archive")
    with _kept_scene(context, head):
        yield 0.0, f"exporting {total} frames"
        if fmt == "ABC" and chunk:
            parts = chunk_paths(path, start, end, chunk)
            with contextlib.ExitStack() as stack:  # every archive renamed at the end, or none
                for k, (part, a, b) in enumerate(parts):
                    _alembic(stack.enter_context(atomic.temporary_path(part)), a, b)
                    yield (k + 1) / len(parts), f"archive {k + 1} of {len(parts)} (frames {a} to {b})"
            path = f"{len(parts)} archives {parts[0][0].name} .. {parts[-1][0].name}"
        elif fmt == "ABC":
            with atomic.temporary_path(path) as tmp:
                _alembic(tmp, start, end)
        elif fmt == "USD":
            with atomic.temporary_path(path) as tmp:
                _usd(context.scene, tmp, start, end)
        else:
            yield from _frames(context, settings, head, path, fmt, name, start, end)
    return f"Exported {total} frames of '{coll.name}' to {path}"


def _alembic(path: Path, start: int, end: int) -> None:
    result = bpy.ops.wm.alembic_export(
        filepath=str(path),
        start=start,
        end=end,
        selected=True,
        flatten=True,
        uvs=True,
        packuv=False,
        normals=False,
        orcos=False,
        export_hair=False,
        export_particles=False,
        export_custom_properties=False,
        evaluation_mode="VIEWPORT",
        init_scene_frame_range=False,
        as_background_job=False,
    )
    if result != {"FINISHED"} or not path.stat().st_size:
        raise OSError(f"{path}: Blender's Alembic exporter wrote nothing")


def _usd(scene, path: Path, start: int, end: int) -> None:
    scene.frame_start, scene.frame_end = start, end  # the USD exporter takes the scene's range
    result = bpy.ops.wm.usd_export(
        filepath=str(path),
        selected_objects_only=True,
        export_animation=True,
        export_uvmaps=True,
        rename_uvmaps=False,
        export_normals=False,
        export_materials=True,
        export_textures_mode="KEEP",
        export_shapekeys=False,
        export_armatures=False,
        export_lights=False,
        export_cameras=False,
        export_custom_properties=False,
        evaluation_mode="VIEWPORT",
        export_subdivision="IGNORE",
    )
    if result != {"FINISHED"} or not path.stat().st_size:
        raise OSError(f"{path}: Blender's USD exporter wrote nothing")


def _texture(head) -> tuple[str, bytes] | None:
    from .take_sources import base_color_image, image_for_take

    image = base_color_image(head)
    if image is None:
        return None
    source, data = image_for_take(image)
    if source is not None:
        return source.name, source.read_bytes()
    return ("texture.png", data) if data else None


def _frames(context, settings, head, folder: Path, fmt: str, name: str, start: int, end: int):
    """OBJ/PLY frames or a PC2/MDD cache with its rest-frame OBJ, a frame a step, into `folder`."""
    from ..core import mesh_export, pc2

    scene = context.scene
    corners, sizes, uvs = head_polygons(head.data)
    n = len(head.data.vertices)
    total = end - start + 1
    texture = _texture(head)
    mtl = f"{name}.mtl" if fmt != "PLY" else None
    frames = mesh_export.MeshFrames(n, corners, sizes, uvs, material=name if mtl else None, mtl_file=mtl)
    positions = np.empty((n, 3), np.float32)
    depsgraph = context.evaluated_depsgraph_get()
    with atomic.folder_for_write(folder) as tmp:
        if mtl:
            atomic.write_bytes(tmp / mtl, mesh_export.obj_material(name, texture[0] if texture else None))
        if texture and fmt != "PLY":
            atomic.write_bytes(tmp / texture[0], texture[1])
        cache = None
        stack = contextlib.ExitStack()
        with stack:
            if fmt == "PC2":
                cache = stack.enter_context(atomic.open_for_write(tmp / f"{name}.pc2"))
                cache.write(pc2.pc2_header(n, total))
            elif fmt == "MDD":
                cache = stack.enter_context(atomic.open_for_write(tmp / f"{name}.mdd"))
                cache.write(mesh_export.mdd_header(total, n, settings.fps or scene.render.fps))
            for t in range(total):
                frame = start + t
                scene.frame_set(frame)
                frame_positions(head, depsgraph, positions)
                if not np.isfinite(positions).all():
                    v = int(np.flatnonzero(~np.isfinite(positions).all(1))[0])
                    raise TakeError(f"head '{head.name}': frame {frame}: vertex {v} is NaN or Inf")
                if fmt == "OBJ":
                    atomic.write_bytes(tmp / f"{name}_{frame:04d}.obj", frames.obj_bytes(positions))
                elif fmt == "PLY":
                    atomic.write_bytes(tmp / f"{name}_{frame:04d}.ply", frames.ply_bytes(positions))
                else:
                    if t == 0:
                        atomic.write_bytes(tmp / f"{name}.obj", frames.obj_bytes(positions))
                    cache.write(
                        np.ascontiguousarray(positions, "<f4").tobytes()
                        if fmt == "PC2"
                        else mesh_export.mdd_frame(positions)
                    )
                yield (t + 1) / total, f"frame {t + 1} of {total}"

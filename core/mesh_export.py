"""Files other tools read, one frame at a time: OBJ and PLY frames, MDD point caches (PC2 is
core/pc2.py). Polygons as the take holds them, per-corner UVs, positions in metres in Blender's
axes (+Z up), written exactly (float32 as 9 significant digits in text).

The parts that are the same on every frame (an OBJ's UVs and faces, a PLY's header and faces) are
made once by `MeshFrames`; each frame then costs the formatting of its positions alone.
"""

from __future__ import annotations

import struct

import numpy as np

MDD_TIME = ">f4"


def polygon_rings(corners: np.ndarray, sizes: np.ndarray) -> list[np.ndarray]:
    """Each polygon's corners (a slice of `corners` (C,) int, sizes (P,) int)."""
    return np.split(np.asarray(corners), np.cumsum(sizes)[:-1])


class MeshFrames:
    """One topology written as OBJ or PLY frames.

    corners (C,) int: each polygon corner's vertex, polygon after polygon; sizes (P,) int: corners
    per polygon; corner_uvs (C, 2) float32 or None; material: the OBJ's material name (with
    `mtl_file`), or None.
    """

    def __init__(self, vertex_count: int, corners, sizes, corner_uvs=None, material=None, mtl_file=None):
        self.vertex_count = int(vertex_count)
        self.corners = np.asarray(corners, np.int64)
        self.sizes = np.asarray(sizes, np.int64)
        if self.sizes.sum() != len(self.corners):
            raise ValueError(f"{len(self.corners)} corners for polygons of {int(self.sizes.sum())} corners")
        bad = np.flatnonzero((self.corners < 0) | (self.corners >= self.vertex_count))
        if bad.size:
            raise ValueError(
                f"corner {int(bad[0])} names vertex {int(self.corners[bad[0]])} of {vertex_count}"
            )
        self.corner_uvs = None if corner_uvs is None else np.asarray(corner_uvs, np.float32).reshape(-1, 2)
        self.material, self.mtl_file = material, mtl_file
        self._v_format = b"v %.9g %.9g %.9g\n" * self.vertex_count
        self._obj_head = self._obj_header()
        self._obj_tail = self._obj_faces()
        self._ply_tail = self._ply_faces()

    # ------------------------------------------------------------------ OBJ
    def _obj_header(self) -> bytes:
        lines = ["# Head Take frame: metres, Blender axes (+Z up); polygons as the take holds them"]
        if self.mtl_file:
            lines.append(f"mtllib {self.mtl_file}")
        return ("\n".join(lines) + "\n").encode()

    def _obj_faces(self) -> bytes:
        parts = []
        v = (self.corners + 1).astype(str)
        if self.corner_uvs is not None:
            unique, index = np.unique(self.corner_uvs, axis=0, return_inverse=True)
            parts.append(b"vt %.9g %.9g\n" * len(unique) % tuple(unique.astype(np.float64).ravel()))
            refs = np.char.add(np.char.add(v, "/"), (index.reshape(-1) + 1).astype(str))
        else:
            refs = v
        if self.material:
            parts.append(f"usemtl {self.material}\n".encode())
        lines = ["f " + " ".join(ring) for ring in polygon_rings(refs, self.sizes)]
        parts.append(("\n".join(lines) + "\n").encode())
        return b"".join(parts)

    def obj_bytes(self, positions: np.ndarray) -> bytes:
        """One frame, positions (N, 3) float32 metres, as an OBJ file's bytes."""
        values = tuple(np.asarray(positions, np.float32).astype(np.float64).ravel())
        return self._obj_head + self._v_format % values + self._obj_tail

    # ------------------------------------------------------------------ PLY
    def _ply_faces(self) -> bytes:
        """Binary little-endian face records: uchar count, int32 vertices, and with UVs MeshLab's
        per-corner `texcoord` (uchar 2k, float32 u v ...)."""
        out = bytearray()
        rings = polygon_rings(self.corners.astype("<i4"), self.sizes)
        uv_rings = (
            None if self.corner_uvs is None else polygon_rings(self.corner_uvs.astype("<f4"), self.sizes)
        )
        for p, ring in enumerate(rings):
            out += struct.pack("<B", len(ring)) + ring.tobytes()
            if uv_rings is not None:
                out += struct.pack("<B", 2 * len(ring)) + uv_rings[p].tobytes()
        return bytes(out)

    def ply_header(self) -> bytes:
        lines = [
            "ply",
            "format binary_little_endian 1.0",
            "comment Head Take frame: metres, Blender axes (+Z up)",
            f"element vertex {self.vertex_count}",
            "property float x",
            "property float y",
            "property float z",
            f"element face {len(self.sizes)}",
            "property list uchar int vertex_indices",
        ]
        if self.corner_uvs is not None:
            lines.append("property list uchar float texcoord")
        return ("\n".join(lines) + "\nend_header\n").encode()

    def ply_bytes(self, positions: np.ndarray) -> bytes:
        """One frame, positions (N, 3) float32 metres, as a binary PLY file's bytes."""
        return self.ply_header() + np.ascontiguousarray(positions, "<f4").tobytes() + self._ply_tail


def obj_material(name: str, texture_file: str | None) -> bytes:
    """The .mtl beside OBJ frames: one material showing the take's texture."""
    lines = [f"newmtl {name}", "Ka 0 0 0", "Kd 1 1 1", "Ks 0 0 0", "d 1", "illum 1"]
    if texture_file:
        lines.append(f"map_Kd {texture_file}")
    return ("\n".join(lines) + "\n").encode()


def mdd_header(frame_count: int, vertex_count: int, fps: float) -> bytes:
    """An MDD point cache's header (big-endian): int32 frames, int32 points, float32 time of each
    frame in seconds; the frames follow, each points x 3 float32 big-endian."""
    times = (np.arange(frame_count, dtype=np.float64) / float(fps)).astype(MDD_TIME)
    return struct.pack(">2i", frame_count, vertex_count) + times.tobytes()


def mdd_frame(positions: np.ndarray) -> bytes:
    return np.ascontiguousarray(positions, ">f4").tobytes()

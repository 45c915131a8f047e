"""Camera rig files (rig.json): calibrated cameras in OpenCV conventions.

    {"format": "headtake.rig", "format_version": 1,
     "cameras": [{"name": "cam00", "width": 512, "height": 374,
                  "K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]],
                  "camera_to_world": 4x4 row-major, OpenCV axes (+X right, +Y down, +Z forward),
                  "distortion": [k1, k2, p1, p2, k3]  (optional)}]}

Pixel centres sit at integer coordinates (OpenCV), so a centred camera has cx = width / 2 - 0.5.
World units are metres, the take's axes (+Z up).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from . import atomic, calibration
from .errors import TakeError

FORMAT_NAME = "headtake.rig"


def load_rig(path: str | Path) -> dict:
    """Read and validate a rig.json; returns {"cameras": [{name, width, height, K, camera_to_world, distortion}]}
    with K (3, 3) and camera_to_world (4, 4) as float64 arrays."""
    from .json_file import read_json

    path = Path(path)
    meta = read_json(path)
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
        raise TakeError(f"not a rig file: 'format' must be {FORMAT_NAME!r}", path)
    cams = meta.get("cameras")
    if not isinstance(cams, list) or not cams:
        raise TakeError("'cameras' must be a non-empty list", path)
    out, names = [], set()
    for i, cam in enumerate(cams):
        where = f"camera {i}"
        if not isinstance(cam, dict):
            raise TakeError(f"{where} must be an object", path)
        name = cam.get("name")
        if (
            not isinstance(name, str)
            or not name
            or name in names
            or "/" in name
            or "\\" in name
            or name in (".", "..")
        ):
            raise TakeError(f"{where}: 'name' must be a unique plain name, got {name!r}", path)
        names.add(name)
        w, h = cam.get("width"), cam.get("height")
        if not all(isinstance(v, int) and not isinstance(v, bool) and 0 < v <= 65536 for v in (w, h)):
            raise TakeError(f"{where} ({name}): width and height must be positive integers", path)
        K = _matrix(cam.get("K"), (3, 3), f"{where} ({name}): 'K'", path)
        if not (K[0, 0] > 0 and K[1, 1] > 0) or not np.allclose(K[2], [0, 0, 1]):
            raise TakeError(f"{where} ({name}): 'K' needs fx, fy > 0 and last row 0 0 1", path)
        c2w = _matrix(cam.get("camera_to_world"), (4, 4), f"{where} ({name}): 'camera_to_world'", path)
        rot = c2w[:3, :3]
        if (
            not np.allclose(rot.T @ rot, np.eye(3), atol=1e-5)
            or np.linalg.det(rot) < 0
            or not np.allclose(c2w[3], [0, 0, 0, 1])
        ):
            raise TakeError(f"{where} ({name}): 'camera_to_world' must be a rigid transform", path)
        dist = cam.get("distortion", [])
        if not isinstance(dist, list) or not all(
            isinstance(d, (int, float)) and not isinstance(d, bool) and math.isfinite(d) for d in dist
        ):
            raise TakeError(f"{where} ({name}): 'distortion' must be a list of numbers", path)
        out.append(
            {
                "name": name,
                "width": w,
                "height": h,
                "K": K,
                "camera_to_world": c2w,
                "distortion": [float(d) for d in dist],
            }
        )
    return {"cameras": out}


def load_rig_file(path: str | Path) -> dict:
    """A rig from any of the calibrations we read, told apart by extension and content: rig.json
    ("format": "headtake.rig"), a transforms.json (a "frames" list) or an OpenCV FileStorage file
    (.yaml, .yml, .xml, or any other JSON). Returns load_rig's dict."""
    path = Path(path)
    if path.suffix.lower() in (".yaml", ".yml", ".xml"):
        return calibration.read_opencv(path)
    from .json_file import read_json

    doc = read_json(path)  # a TakeError naming the file: unreadable, invalid or nested too deep
    if isinstance(doc, dict) and doc.get("format") == FORMAT_NAME:
        return load_rig(path)
    if isinstance(doc, dict) and "frames" in doc:
        return calibration.cameras_from_transforms(doc)
    return calibration.read_opencv(path)


def _matrix(value, shape, what, path) -> np.ndarray:
    try:
        m = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TakeError(f"{what} must be a {shape[0]}x{shape[1]} matrix of numbers", path) from None
    if m.shape != shape or not np.isfinite(m).all():
        raise TakeError(f"{what} must be a finite {shape[0]}x{shape[1]} matrix", path)
    return m


def rig_document(rig: dict) -> dict:
    """The rig.json document of `rig` (as load_rig returns it): plain lists, ready for JSON."""
    cams = [
        {
            "name": c["name"],
            "width": int(c["width"]),
            "height": int(c["height"]),
            "K": np.asarray(c["K"], float).tolist(),
            "camera_to_world": np.asarray(c["camera_to_world"], float).tolist(),
            "distortion": list(c.get("distortion", [])),
        }
        for c in rig["cameras"]
    ]
    return {"format": FORMAT_NAME, "format_version": 1, "cameras": cams}


def write_rig(rig: dict, path: str | Path) -> None:
    """Write `rig` (as load_rig returns it) to `path` atomically."""
    atomic.write_json(path, rig_document(rig))

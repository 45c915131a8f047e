"""Camera calibration files: OpenCV FileStorage (YAML or JSON) and NeRF-family transforms.json.

OpenCV file (cv2.FileStorage): `camera_count`, `camera_names` (a string, one per line) and per
camera i: `camera_<i>_K` (3x3), `camera_<i>_R` and `camera_<i>_t` (world -> camera: x_cam = R X + t,
OpenCV axes), `camera_<i>_dist` (1xN), `camera_<i>_size` (width, height). Pixel centres at integers.

transforms.json (instant-ngp / nerfstudio): `camera_model` "OPENCV", per-frame `fl_x`, `fl_y`, `cx`,
`cy`, `w`, `h`, `k1` .. `p2`, `file_path`, `transform_matrix` (camera -> world, OpenGL axes: +X right,
+Y up, looking down -Z), `mask_path`, `depth_file_path`, `time` in [0, 1], `camera`. Its `cx`, `cy`
use the continuous convention (the image centre is w / 2), that is OpenCV's cx + 0.5.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import atomic
from .errors import TakeError

FLIP = np.diag([1.0, -1.0, -1.0, 1.0])


def write_opencv(rig: dict, path: str | Path) -> Path:
    import cv2

    path = Path(path)
    cams = rig["cameras"]
    with atomic.temporary_path(path) as tmp:  # the suffix (.yaml, .json) picks FileStorage's format
        fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE)
        if not fs.isOpened():
            raise OSError(f"{path}: cannot open for writing")
        try:
            fs.write("camera_count", len(cams))
            fs.write("camera_names", "\n".join(c["name"] for c in cams))
            for i, c in enumerate(cams):
                c2w = np.asarray(c["camera_to_world"], np.float64)
                R = c2w[:3, :3].T
                t = -R @ c2w[:3, 3]
                dist = np.asarray(c.get("distortion") or [0.0] * 5, np.float64).reshape(1, -1)
                fs.write(f"camera_{i}_K", np.asarray(c["K"], np.float64))
                fs.write(f"camera_{i}_R", R)
                fs.write(f"camera_{i}_t", t.reshape(3, 1))
                fs.write(f"camera_{i}_dist", dist)
                fs.write(f"camera_{i}_size", np.array([[c["width"], c["height"]]], np.float64))
        finally:
            fs.release()
    return path


def read_opencv(path: str | Path) -> dict:
    import cv2

    path = Path(path)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    if not fs.isOpened():
        raise TakeError("not an OpenCV calibration file", path)
    try:
        count = int(fs.getNode("camera_count").real())
        names = fs.getNode("camera_names").string().split("\n")
        cams = []
        for i in range(count):
            K = fs.getNode(f"camera_{i}_K").mat()
            R = fs.getNode(f"camera_{i}_R").mat()
            t = fs.getNode(f"camera_{i}_t").mat().reshape(3)
            size = fs.getNode(f"camera_{i}_size").mat().reshape(-1)
            dist = fs.getNode(f"camera_{i}_dist").mat()
            if K is None or R is None or size is None:
                raise TakeError(f"camera {i} lacks K, R or size", path)
            c2w = np.eye(4)
            c2w[:3, :3] = R.T
            c2w[:3, 3] = -R.T @ t
            cams.append(
                {
                    "name": names[i] if i < len(names) else f"cam{i:02d}",
                    "width": int(size[0]),
                    "height": int(size[1]),
                    "K": K,
                    "camera_to_world": c2w,
                    "distortion": [] if dist is None else dist.reshape(-1).tolist(),
                }
            )
    finally:
        fs.release()
    return {"cameras": cams}


def transforms_frame(
    cam: dict, file_path: str, time: float, mask_path: str | None = None, depth_path: str | None = None
) -> dict:
    K = np.asarray(cam["K"], np.float64)
    dist = list(cam.get("distortion") or []) + [0.0] * 5
    frame = {
        "file_path": file_path,
        "camera": cam["name"],
        "time": float(time),
        "transform_matrix": (np.asarray(cam["camera_to_world"], np.float64) @ FLIP).tolist(),
        "fl_x": float(K[0, 0]),
        "fl_y": float(K[1, 1]),
        "cx": float(K[0, 2] + 0.5),
        "cy": float(K[1, 2] + 0.5),
        "w": int(cam["width"]),
        "h": int(cam["height"]),
        "k1": float(dist[0]),
        "k2": float(dist[1]),
        "p1": float(dist[2]),
        "p2": float(dist[3]),
    }
    if mask_path:
        frame["mask_path"] = mask_path
    if depth_path:
        frame["depth_file_path"] = depth_path
    return frame


def write_transforms(frames: list[dict], path: str | Path, extra: dict | None = None) -> Path:
    """transforms.json with shared intrinsics at the top level when every frame agrees."""
    path = Path(path)
    doc = {"camera_model": "OPENCV"}
    keys = ("fl_x", "fl_y", "cx", "cy", "w", "h", "k1", "k2", "p1", "p2")
    if frames and all(all(f[k] == frames[0][k] for k in keys) for f in frames):
        doc.update({k: frames[0][k] for k in keys})
    doc.update(extra or {})
    doc["frames"] = frames
    return atomic.write_json(path, doc)


def cameras_from_transforms(doc: dict) -> dict:
    """The rig (OpenCV conventions) of a transforms.json document, one camera per distinct name."""
    cams, seen = [], set()
    for f in doc["frames"]:

        def get(k, f=f):
            return f.get(k, doc.get(k))

        name = f.get("camera", Path(f["file_path"]).parent.name)
        if name in seen:
            continue
        seen.add(name)
        K = np.array(
            [[get("fl_x"), 0.0, get("cx") - 0.5], [0.0, get("fl_y"), get("cy") - 0.5], [0.0, 0.0, 1.0]]
        )
        c2w = np.asarray(f["transform_matrix"], np.float64) @ FLIP
        cams.append(
            {
                "name": name,
                "width": int(get("w")),
                "height": int(get("h")),
                "K": K,
                "camera_to_world": c2w,
                "distortion": [get(k) or 0.0 for k in ("k1", "k2", "p1", "p2")],
            }
        )
    return {"cameras": cams}

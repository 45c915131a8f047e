"""The shell field's file (.npz): save() and load() of a HeadField (shell.py) with its warp."""

from __future__ import annotations

import numpy as np

from .. import atomic
from .shell import FrameWarp, HeadField

FORMAT = "headtake.field"
FORMAT_VERSION = 2
_KEYS = ("faces", "face_uvs", "texture")
_WARP_KEYS = ("warp_controls", "warp_displacements", "warp_radii", "head_rotations", "head_translations")


def save(field: HeadField, path) -> None:
    """Write a field as .npz (written atomically): format, format_version, width (metres),
    optical_depth and the arrays faces (F, 3) int32, face_uvs (F, 3, 2) float32, texture (S, S, 3)
    float32; optionally box (2, 3) and the per-frame warp: warp_controls, warp_displacements
    (T, K, 3), warp_radii (T, K), head_rotations (T, 3, 3), head_translations (T, 3) float32,
    warp_mode ("LOCAL" or "NEP"), warp_background."""
    from pathlib import Path

    path = Path(path)
    extra = {}
    if field.box is not None:
        extra["box"] = np.asarray(field.box, np.float64)
    if field.warp is not None:
        w = field.warp
        extra.update(
            warp_controls=w.controls,
            warp_displacements=w.displacements,
            warp_radii=w.radii,
            head_rotations=w.rotations,
            head_translations=w.translations,
            warp_mode=np.array(w.mode),
            warp_background=np.array(w.background),
        )
    arrays = dict(
        format=np.array(FORMAT),
        format_version=np.array(FORMAT_VERSION),
        width=np.array(field.width),
        optical_depth=np.array(field.optical_depth),
        faces=np.asarray(field.faces, np.int32),
        face_uvs=np.asarray(field.face_uvs, np.float32),
        texture=np.asarray(field.texture, np.float32),
        **extra,
    )
    pickled = [k for k, a in arrays.items() if np.asarray(a).dtype == object]
    if pickled:  # load() reads with allow_pickle=False: such a file could never be read back
        raise TypeError(f"{path}: cannot store {', '.join(pickled)} without pickling")
    with atomic.open_for_write(path) as f:  # a file object: savez adds no ".npz"
        np.savez_compressed(f, **arrays)


def load(path) -> HeadField:
    """Read a field written by save(); errors name the file."""
    from pathlib import Path

    from ..errors import TakeError
    from ..warp import MODES

    path = Path(path)
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise TakeError(f"not a readable field file: {exc}", path) from None
    with data:
        missing = [
            k for k in ("format", "format_version", "width", "optical_depth", *_KEYS) if k not in data.files
        ]
        if missing:
            raise TakeError(f"missing {', '.join(missing)}", path)
        try:
            if str(data["format"]) != FORMAT or int(data["format_version"]) != FORMAT_VERSION:
                raise TakeError(f"not a {FORMAT} version {FORMAT_VERSION} file", path)
            arrays = {k: data[k] for k in _KEYS}
            width, tau = float(data["width"]), float(data["optical_depth"])
            box = data["box"].astype(np.float64) if "box" in data.files else None
            present = [k for k in _WARP_KEYS if k in data.files]
            if present and len(present) != len(_WARP_KEYS):
                raise TakeError(
                    f"an incomplete warp: {', '.join(sorted(set(_WARP_KEYS) - set(present)))} missing", path
                )
            warp = None
            if present:
                warp_arrays = {k: data[k].astype(np.float32) for k in _WARP_KEYS}
                mode = str(data["warp_mode"]) if "warp_mode" in data.files else "LOCAL"
                background = float(data["warp_background"]) if "warp_background" in data.files else 0.1
        except TakeError:
            raise
        except (ValueError, TypeError) as exc:  # object arrays (pickles) and the like
            raise TakeError(f"unreadable arrays: {exc}", path) from None
    faces, uvs, tex = arrays["faces"], arrays["face_uvs"], arrays["texture"]
    if (
        faces.ndim != 2
        or faces.shape[1] != 3
        or uvs.shape != (len(faces), 3, 2)
        or tex.ndim != 3
        or tex.shape[2] != 3
        or faces.dtype.kind not in "iu"
        or (faces.size and faces.min() < 0)
    ):
        raise TakeError("array shapes disagree", path)
    if not (width > 0 and np.isfinite(width)) or not (tau > 0 and np.isfinite(tau)):
        raise TakeError(f"width {width} and optical depth {tau} must be > 0", path)
    if not (np.isfinite(uvs).all() and np.isfinite(tex).all()):
        raise TakeError("UVs and texture must be finite", path)
    if box is not None and (box.shape != (2, 3) or not np.isfinite(box).all() or (box[1] < box[0]).any()):
        raise TakeError("box must be finite (2, 3), min then max", path)
    if present:
        c, dsp, r = warp_arrays["warp_controls"], warp_arrays["warp_displacements"], warp_arrays["warp_radii"]
        rot, tr = warp_arrays["head_rotations"], warp_arrays["head_translations"]
        t = len(c)
        if (
            c.ndim != 3
            or c.shape[2] != 3
            or dsp.shape != c.shape
            or r.shape[:2] != c.shape[:2]
            or rot.shape != (t, 3, 3)
            or tr.shape != (t, 3)
        ):
            raise TakeError("warp array shapes disagree", path)
        if not all(np.isfinite(a).all() for a in warp_arrays.values()):
            bad = next(k for k, a in warp_arrays.items() if not np.isfinite(a).all())
            raise TakeError(
                f"{bad} is not finite", path, frame=int(np.argwhere(~np.isfinite(warp_arrays[bad]))[0][0])
            )
        if (r <= 0).any():
            raise TakeError("warp radii must be > 0", path, frame=int(np.argwhere(r <= 0)[0][0]))
        if mode not in MODES or not (background > 0 and np.isfinite(background)):
            raise TakeError(f"warp mode {mode!r} / background {background} invalid", path)
        warp = FrameWarp(
            controls=c,
            displacements=dsp,
            radii=r,
            rotations=rot,
            translations=tr,
            mode=mode,
            background=background,
        )
    return HeadField(
        faces=faces.astype(np.int64),
        face_uvs=uvs.astype(np.float32),
        texture=tex.astype(np.float32),
        width=width,
        optical_depth=tau,
        warp=warp,
        box=box,
    )

"""A take made from another source (an animated object, a folder of frames) written all or nothing.

The take is written into a hidden folder beside the destination, read back through `load_take`
(so it passes every check an import makes), and only then renamed into place: a failure leaves
no folder and no file behind.
"""

from __future__ import annotations

from pathlib import Path

from . import atomic
from .errors import TakeError
from .take import TAKE_FILE, Take, load_take, write_take


def check_destination(folder: str | Path, overwrite: bool = False) -> Path:
    """The absolute destination folder; refuses one that holds anything but a take (or any take,
    unless `overwrite`)."""
    folder = Path(folder).expanduser().resolve()
    if folder.exists():
        if not folder.is_dir():
            raise TakeError("exists and is not a folder", folder)
        entries = list(folder.iterdir())
        if entries and not overwrite:
            raise TakeError("is not empty: choose a new folder (or allow overwriting a take)", folder)
        if entries and not (folder / TAKE_FILE).is_file():
            raise TakeError("is not empty and holds no take: it is not overwritten", folder)
    return folder


def write_new_take(
    take: Take, folder: str | Path, texture_bytes: bytes | None = None, overwrite=False
) -> Path:
    """Write `take` as the take folder `folder` and return its take.json; all or nothing."""
    folder = check_destination(folder, overwrite)
    with atomic.folder_for_write(folder, replace=overwrite) as partial:
        write_take(take, partial, texture_bytes=texture_bytes)
        try:
            load_take(partial)  # every check an import makes, before anything is in place
        except TakeError as exc:  # name the file as it would have been, not the hidden folder
            file = None if exc.file is None else exc.file.replace(str(partial), str(folder))
            raise TakeError(exc.reason, file, exc.frame) from None
    return folder / TAKE_FILE


def run_to_end(steps):
    """Drive a generator of steps to its end and return its return value."""
    while True:
        try:
            next(steps)
        except StopIteration as stop:
            return stop.value

"""The one error type for bad take data: it names the file and, where it applies, the frame."""

from __future__ import annotations

from pathlib import Path


class TakeError(ValueError):
    """Bad input in a take. `str()` reads "<file>: frame <n>: <what is wrong>"."""

    def __init__(self, message: str, file: str | Path | None = None, frame: int | None = None):
        self.file = None if file is None else str(file)
        self.frame = frame
        self.reason = message
        where = []
        if self.file is not None:
            where.append(self.file)
        if frame is not None:
            where.append(f"frame {frame}")
        super().__init__(": ".join(where + [message]))

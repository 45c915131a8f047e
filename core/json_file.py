"""Reading JSON files we are handed (take.json, rig.json, capture manifests) without surprises:
every failure is a TakeError naming the file, never a RecursionError or a NaN."""

from __future__ import annotations

import json
from pathlib import Path

from .errors import TakeError

MAX_JSON_DEPTH = 32  # take.json needs 3; deeper nesting is refused, so every writer can write it back


def read_json(path: Path):
    """A JSON file's value; TakeError naming the file when it is unreadable, invalid, holds NaN or
    Infinity, or nests deeper than MAX_JSON_DEPTH."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise TakeError(f"cannot read: {exc}", path) from None
    too_deep = TakeError(f"JSON nested more than {MAX_JSON_DEPTH} levels deep", path)
    try:
        value = json.loads(text, parse_constant=_reject_constant)
    except RecursionError:
        raise too_deep from None
    except (json.JSONDecodeError, ValueError) as exc:
        raise TakeError(f"not valid JSON: {exc}", path) from None
    if _json_depth(value) > MAX_JSON_DEPTH:
        raise too_deep
    return value


def _json_depth(value) -> int:
    """How deeply lists and objects nest in a parsed JSON value (a scalar is 0); no recursion."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, (list, dict)):
            deepest = max(deepest, depth + 1)
            stack.extend((child, depth + 1) for child in (item.values() if isinstance(item, dict) else item))
    return deepest


def _reject_constant(name):
    raise ValueError(f"{name} is not a number JSON allows")

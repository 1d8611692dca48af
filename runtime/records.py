"""One JSON record of a berry, written wherever a berry leaves the program as data.

``strawpick perceive``'s ``snapshots.jsonl``, the pick log's snapshots and the scenes that
``strawpick plan`` reads share it::

    {"cls": "ripe", "track_id": 3, "score": 0.91,
     "center_m": [x, y, z], "size_m": [l, w, h], "box_xyxy": [x1, y1, x2, y2]}

``center_m`` and ``size_m`` are the berry's 3D box in the arm frame, metres (5 decimals);
``box_xyxy`` the image box it came from, pixels (2 decimals), or null; ``track_id`` null for an
untracked berry. A reader needs only ``center_m`` and ``size_m`` (:func:`read_box`); files
written before this schema named them ``center`` and ``size`` (:data:`LEGACY_KEYS`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from strawpick.types import Berry3D, Box3D

CENTER_KEY = "center_m"
SIZE_KEY = "size_m"
#: the keys of the earlier plan-scene and pick-log records, by the key that replaced them
LEGACY_KEYS = {CENTER_KEY: "center", SIZE_KEY: "size"}


def _rounded(values: Any, decimals: int) -> list[float]:
    return [round(float(v), decimals) + 0.0 for v in values]


def berry_record(b: Berry3D) -> dict[str, Any]:
    """The berry as plain JSON data (the schema of this module's docstring)."""
    return {
        "cls": b.cls,
        "track_id": b.track_id,
        "score": round(float(b.score), 4),
        CENTER_KEY: _rounded(b.box.center, 5),
        SIZE_KEY: _rounded(b.box.size, 5),
        "box_xyxy": None if b.box_xyxy is None else _rounded(b.box_xyxy, 2),
    }


def read_box(data: Any) -> tuple[Box3D, bool]:
    """The 3D box of a berry record and whether it used the earlier ``center``/``size`` keys.

    Raises ValueError (a message naming the expected keys) for anything else: not an object,
    a key missing, a centre or size that is not three finite numbers."""
    if not isinstance(data, Mapping):
        raise ValueError(f"expected an object with {CENTER_KEY!r} and {SIZE_KEY!r}, got {data!r}")
    legacy = CENTER_KEY not in data and SIZE_KEY not in data
    keys = [LEGACY_KEYS[k] if legacy else k for k in (CENTER_KEY, SIZE_KEY)]
    if any(k not in data for k in keys):
        raise ValueError(f"expected an object with {CENTER_KEY!r} and {SIZE_KEY!r}, got {data!r}")
    try:
        return Box3D(data[keys[0]], data[keys[1]]), legacy
    except (TypeError, ValueError) as exc:
        raise ValueError(str(exc)) from None

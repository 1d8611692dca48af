"""One JSON record per perception snapshot (``snapshots.jsonl`` of ``strawpick perceive``).

Each berry is a berry record (:mod:`strawpick.runtime.records`: ``center_m`` and ``size_m`` in
the arm frame in metres, 5 decimals; ``box_xyxy`` in image pixels, 2 decimals; ``cls``,
``track_id``, ``score``), latencies are in milliseconds. A snapshot whose timestamp is not
finite has no line (:func:`snapshot_line`): NaN and infinities are not JSON.
"""

from __future__ import annotations

import json
import math
from typing import Any

from strawpick.runtime.records import berry_record
from strawpick.types import Snapshot


def snapshot_record(index: int, s: Snapshot) -> dict[str, Any]:
    """One JSONL line: the snapshot in the arm frame, with latencies in milliseconds."""
    return {
        "frame": index,
        "timestamp_s": s.timestamp,
        "target": None if s.target is None else berry_record(s.target),
        "target_stale": s.target_stale,
        "berries": [berry_record(b) for b in s.berries],
        "n_obstacles": len(s.obstacles),
        "latency_ms": {k: round(v * 1000, 3) for k, v in s.latency_s.items()},
    }


def snapshot_line(index: int, s: Snapshot) -> str | None:
    """The JSONL line of :func:`snapshot_record`, or None for a snapshot whose timestamp is not
    finite (such a line is never written)."""
    if not math.isfinite(s.timestamp):
        return None
    return json.dumps(snapshot_record(index, s), allow_nan=False)

"""The pick log: every snapshot, plan, command, sensor change and event of one pick, as JSONL.

Each record is one JSON object with ``t`` (the robot clock, seconds), ``kind`` and the kind's
fields:

- ``event``: ``stage`` and ``name`` plus details. Names: ``pick_started``, ``stage_entered``,
  ``stage_left``, ``mode`` (stage 1's), ``reached`` (P0, P1), ``repush``, ``round`` (n and
  action ``drag_push`` or ``rise``), ``passed_layer``, ``ir`` (a change of the gripper's IR
  readings: ``berry_inside``, ``passed_cutter``, the tip), ``target_lost``, ``target_found``,
  ``refused`` (an unreachable goal), ``timeout``, ``skip``, ``arm_limit``, ``cut``,
  ``pick_ended`` (outcome, reason), ``retreat_failed``; hybrid_plus's ``recovery``
  (``recovery``: the kind, ``n``, ``reason``, ``tip``), ``recovered`` (``duration_s``) and
  ``recovery_declined`` (:mod:`strawpick.runtime.control.recovery`).
- ``snapshot``: ``timestamp``, ``target`` or null, ``stale``, ``obstacles``, ``latency``;
  the target and each obstacle a berry record (:mod:`strawpick.runtime.records`:
  ``center_m``, ``size_m``, ``cls``, ``track_id``, ``score``, ``box_xyxy``).
- ``plan``: ``stage`` and the plan's own ``to_dict()`` (stage 1 or a drag-push round).
- ``command``: ``stage``, ``op`` (``move``, ``servo``, ``open``, ``close``, ``stop``) and its
  arguments (joint targets, Cartesian goals, joint speeds).
- ``result``: the pick's :class:`~strawpick.runtime.control.context.PickResult` (last record).

Arrays become lists, so a log replays and plots without this package.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from strawpick.runtime.hardware import Clock
from strawpick.runtime.records import berry_record
from strawpick.types import Snapshot


def jsonable(value: Any) -> Any:
    """Plain JSON data for numpy arrays and scalars, tuples, mappings and ``to_dict`` objects."""
    if isinstance(value, np.ndarray):
        return [jsonable(v) for v in value.tolist()]
    if isinstance(value, np.floating | float):
        return round(float(value), 6) + 0.0
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if hasattr(value, "to_dict"):
        return jsonable(value.to_dict())
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    return value


@dataclass
class PickLog:
    """An in-memory list of records, appended to a JSONL file on :meth:`write_jsonl`."""

    clock: Clock
    records: list[dict[str, Any]] = field(default_factory=list)

    def add(self, kind: str, **data: Any) -> dict[str, Any]:
        record = {"t": round(float(self.clock.now()), 6), "kind": kind, **jsonable(data)}
        self.records.append(record)
        return record

    def event(self, stage: str, name: str, **data: Any) -> dict[str, Any]:
        return self.add("event", stage=stage, name=name, **data)

    def snapshot(self, snap: Snapshot) -> None:
        self.add(
            "snapshot",
            timestamp=snap.timestamp,
            target=None if snap.target is None else berry_record(snap.target),
            stale=snap.target_stale,
            obstacles=[berry_record(b) for b in snap.obstacles],
            latency=dict(snap.latency_s),
        )

    def events(self) -> list[dict[str, Any]]:
        return [r for r in self.records if r["kind"] == "event"]

    def write_jsonl(self, path: str | Path) -> Path:
        """Append every record, one JSON object a line."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("a") as f:
            for record in self.records:
                f.write(json.dumps(record) + "\n")
        return path


def read_jsonl(path: str | Path) -> list[dict[str, Any]]:
    """Every record of a pick log file."""
    with Path(path).open() as f:
        return [json.loads(line) for line in f if line.strip()]

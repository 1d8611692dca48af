"""``strawpick plan SCENE.json [--method hybrid]``: print the separation plan of one scene as JSON.

The scene, in the arm frame, metres::

    {"target": {"center_m": [x, y, z], "size_m": [l, w, h]},
     "obstacles": [{"center_m": [...], "size_m": [...], "cls": "ripe" | "unripe"}, ...],
     "gripper": {"r_gri": 0.0175}}

The target and obstacles are berry records (:mod:`strawpick.runtime.records`), so a target and
the berries of a ``strawpick perceive`` snapshot make a scene as they are; their other keys
(``track_id``, ``score``, ``box_xyxy``) are not read. A scene with the earlier keys ``center``
and ``size`` is still read, with one deprecation warning naming the new keys.
Missing gripper values take their defaults; ``--config`` reads the planner's parameters and
the arm from a runtime YAML. The output is the plan from this one look (see docs/planner.md for
its keys). Refused (exit 2, the message naming the file and the field): a number that is not
finite, a coordinate beyond :data:`SCENE_LIMIT` or a box larger than :data:`BOX_LIMIT`, and a
target the arm cannot reach (its P1,l or the centre of its top outside the workspace).
"""

from __future__ import annotations

import argparse
import json
import logging
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from strawpick.cli import Command
from strawpick.config import ConfigError, from_mapping
from strawpick.options import add_options
from strawpick.runtime.control.kinematics import ScaraConfig, Unreachable, inverse
from strawpick.runtime.picking_config import (
    GripperConfig,
    PickingConfig,
    PlannerConfig,
    load_picking_config,
)
from strawpick.runtime.planning.push import low_point
from strawpick.runtime.planning.stages import plan_scene
from strawpick.runtime.planning.zigzag import plan_look_once
from strawpick.runtime.records import CENTER_KEY, SIZE_KEY, read_box
from strawpick.types import Box3D

log = logging.getLogger(__name__)

#: [m] the largest coordinate of a scene (arm frame): nothing a picking arm sees is farther
SCENE_LIMIT = 100.0
#: [m] the largest extent of a berry's box
BOX_LIMIT = 1.0


def _box(data: Any, where: str) -> tuple[Box3D, bool]:
    """The box of one berry record and whether it used the earlier ``center``/``size`` keys."""
    try:
        box, legacy = read_box(data)
    except ValueError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    if np.abs(box.center).max() > SCENE_LIMIT:
        raise ConfigError(
            f"{where}: {CENTER_KEY} {box.center.tolist()} is beyond {SCENE_LIMIT:g} m of the arm"
        )
    if box.size.max() > BOX_LIMIT:
        raise ConfigError(f"{where}: {SIZE_KEY} {box.size.tolist()} is over {BOX_LIMIT:g} m")
    return box, legacy


def check_reach(target: Box3D, scara: ScaraConfig, planner: PlannerConfig, where: str) -> None:
    """ConfigError unless the arm reaches the points a pick of ``target`` starts from: P1,l
    under it and the centre of its top."""
    top = np.array([target.center[0], target.center[1], target.top_z])
    for name, point in (("P1,l", low_point(target, planner)), ("top", top)):
        try:
            inverse(scara, point)
        except Unreachable as exc:
            raise ConfigError(f"{where}: target out of the arm's reach ({name}): {exc}") from None


def read_scene(path: str | Path) -> tuple[Box3D, list[Box3D], GripperConfig]:
    """The target, obstacles and gripper of a scene file; errors name the file and the field."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such scene file") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path}: not valid JSON: line {exc.lineno}: {exc.msg}") from None
    except RecursionError:  # json recurses once per nesting level
        raise ConfigError(f"{path}: JSON nested too deeply to be a scene") from None
    if not isinstance(data, Mapping) or "target" not in data:
        raise ConfigError(f"{path}: expected an object with a 'target'")
    unknown = sorted(set(data) - {"target", "obstacles", "gripper"})
    if unknown:
        raise ConfigError(f"{path}: unknown key {unknown[0]!r} (known: gripper, obstacles, target)")
    target, legacy = _box(data["target"], f"{path}: target")
    obstacles = []
    for i, ob in enumerate(data.get("obstacles", [])):
        if isinstance(ob, Mapping) and ob.get("cls", "unripe") not in ("ripe", "unripe"):
            raise ConfigError(f"{path}: obstacles[{i}].cls: {ob['cls']!r} is not ripe or unripe")
        box, old = _box(ob, f"{path}: obstacles[{i}]")
        obstacles.append(box)
        legacy = legacy or old
    if legacy:
        log.warning(
            "%s: the keys 'center' and 'size' are deprecated; name a box's centre and size "
            "%r and %r (metres), as strawpick perceive writes them",
            path,
            CENTER_KEY,
            SIZE_KEY,
        )
    gripper = from_mapping(GripperConfig, data.get("gripper"), f"{path}: gripper")
    return target, obstacles, gripper


def plan_dict(
    target: Box3D,
    obstacles: list[Box3D],
    gripper: GripperConfig,
    planner: PlannerConfig,
    method: str = "hybrid",
) -> dict[str, object]:
    """The plan of ``method`` as plain JSON data: stage1, stage2, stage3 (+ what each adds)."""
    if method == "direct":
        p1 = low_point(target, planner)
        stage1 = {"mode": "direct", "P0": None, "P1": [round(float(v), 6) for v in p1]}
        return {"method": method, "stage1": {**stage1, "push": None}, "stage2": [], "stage3": []}
    plan = plan_scene(target, obstacles, gripper, planner).to_dict()
    out: dict[str, object] = {"method": method, **plan}
    if method == "look_once":
        out["look_once"] = plan_look_once(target, obstacles, gripper, planner).to_dict()
    return out


_NUMBER_LIST = re.compile(r"\[\s+([-+0-9.eE,\s]+?)\s+\]")


def to_json(plan: dict[str, object]) -> str:
    """Indented JSON with every list of numbers (a point, a vector) on one line."""
    text = json.dumps(plan, indent=2)
    return _NUMBER_LIST.sub(
        lambda m: "[" + ", ".join(v.strip() for v in m[1].split(",")) + "]", text
    )


def _configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scene", help="scene JSON (arm frame, metres)")
    add_options(parser, PickingConfig, ("method",))
    parser.add_argument("--config", help="runtime YAML for the planner parameters")


def _run(args: argparse.Namespace) -> int:
    config = load_picking_config(args.config) if args.config else None
    planner = config.planner if config else PlannerConfig()
    target, obstacles, gripper = read_scene(args.scene)
    check_reach(target, config.scara if config else ScaraConfig(), planner, args.scene)
    print(to_json(plan_dict(target, obstacles, gripper, planner, args.method)))
    return 0


PLAN = Command(configure=_configure, run=_run)

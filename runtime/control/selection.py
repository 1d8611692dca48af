"""Target selection among the ripe berries in view.

A candidate is a ripe berry with a track id (only tracked berries can be followed through a
pick), not excluded (already picked or skipped), and reachable: P1,l under it and the centre
of its top both have an inverse-kinematics solution inside the joint limits.

Orders (``PickingConfig.selection``):

- ``fewest_obstacles`` (default): the easiest first, so that picking it can only clear the way
  for the others: the number of layers in which the target is not isolated, then the number of
  obstacles inside its RoI cylinders, then the lowest bottom, then the track id.
- ``lowest``: the lowest bottom first (the gripper comes from below), then the track id.
"""

from __future__ import annotations

from collections.abc import Collection

import numpy as np

from strawpick.runtime.control.kinematics import ScaraConfig, inverse_all
from strawpick.runtime.picking_config import PickingConfig, planner_for
from strawpick.runtime.planning.layers import isolation_by_layer, layer_geometry, layer_members
from strawpick.runtime.planning.push import low_point
from strawpick.types import Berry3D, Snapshot


def reachable(scara: ScaraConfig, berry: Berry3D, cfg: PickingConfig) -> bool:
    """P1,l and the top centre of ``berry`` are both inside the workspace."""
    box = berry.box
    top = np.array([box.center[0], box.center[1], box.top_z])
    return all(inverse_all(scara, p) for p in (low_point(box, cfg.planner), top))


def difficulty(berry: Berry3D, others: list[Berry3D], cfg: PickingConfig) -> tuple[int, int]:
    """(layers not isolated, obstacles inside the RoI) of ``berry`` among ``others``."""
    boxes = [b.box for b in others]
    geom = layer_geometry(berry.box, cfg.gripper, planner_for(cfg))
    busy = sum(not iso for iso in isolation_by_layer(berry.box, boxes, geom).values())
    inside = sum(len(v) for v in layer_members(berry.box, boxes, geom).values())
    return busy, inside


def candidates(
    snapshot: Snapshot, cfg: PickingConfig, exclude: Collection[int] = ()
) -> list[Berry3D]:
    """Every selectable berry, in the configured order."""
    pool = [
        b
        for b in snapshot.berries
        if b.cls == "ripe" and b.track_id is not None and b.track_id not in exclude
    ]
    pool = [b for b in pool if reachable(cfg.scara, b, cfg)]

    def key(b: Berry3D) -> tuple[float, ...]:
        tid = float(b.track_id if b.track_id is not None else -1)
        if cfg.selection == "lowest":
            return (b.box.bottom_z, tid)
        others = [o for o in snapshot.berries if o is not b]
        busy, inside = difficulty(b, others, cfg)
        return (float(busy), float(inside), b.box.bottom_z, tid)

    return sorted(pool, key=key)


def select_target(
    snapshot: Snapshot, cfg: PickingConfig, exclude: Collection[int] = ()
) -> Berry3D | None:
    """The next berry to pick, or None when no ripe, tracked, reachable berry is in view."""
    ranked = candidates(snapshot, cfg, exclude)
    return ranked[0] if ranked else None

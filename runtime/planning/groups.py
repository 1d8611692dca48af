"""Obstacle groups in the central layer (Eq. 1) and the push-back height end_z (Eq. 2).

Heights are the bottoms ``low_z`` of the obstacles' boxes (arm frame z, metres), because the
gripper picks from below.
"""

from __future__ import annotations

import numpy as np


def group_by_height(low_z: np.ndarray, threshold: float) -> list[tuple[int, ...]]:
    """Eq. 1: sort bottom to top; an obstacle joins the group of the nearest one below it when
    ``low_z[i+1] - low_z[i] < threshold`` (10 mm).

    Returns the groups bottom to top, each a tuple of indices into ``low_z`` in height order;
    together they partition ``range(len(low_z))``. Equal heights keep their input order.
    """
    low_z = np.asarray(low_z, dtype=np.float64).reshape(-1)
    order = np.argsort(low_z, kind="stable")
    groups: list[list[int]] = []
    for k, i in enumerate(order):
        if k > 0 and low_z[i] - low_z[order[k - 1]] < threshold:
            groups[-1].append(int(i))
        else:
            groups.append([int(i)])
    return [tuple(g) for g in groups]


def end_height(
    group_low_z: np.ndarray,
    upper_low_z: np.ndarray | None,
    step_z: float,
    offset_push: float,
) -> float:
    """Eq. 2: end_z, the height of C and D for one group.

    gro_high_z is the highest bottom in the group; upp_gro_z the lowest bottom of the group
    above (``upper_low_z``, None for the last or only group). The paper's "num_group = 1" is
    read as "there is no upper group": the last group of several is treated like a single one.

        end_z = gro_high_z + step_z / 2   if no upper group or upp_gro_z - gro_high_z > step_z
        end_z = upp_gro_z - offset_push   otherwise
    """
    gro_high_z = float(np.max(group_low_z))
    if upper_low_z is None or len(upper_low_z) == 0:
        return gro_high_z + step_z / 2
    upp_gro_z = float(np.min(upper_low_z))
    if upp_gro_z - gro_high_z > step_z:
        return gro_high_z + step_z / 2
    return upp_gro_z - offset_push

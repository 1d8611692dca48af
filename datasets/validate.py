"""Checks on the boxes of a loaded dataset: inside the image and of positive area.

A box may stick out of the image by :data:`TOLERANCE_PX` (labelling tools and normalised
coordinates round); beyond that it is an error naming the label file and line or field.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from strawpick.datasets.types import DatasetError, DetectionSet, Issue, Loaded

TOLERANCE_PX = 0.5


def box_issues(loaded: Loaded) -> list[Issue]:
    """Every box outside its image or of zero area, as errors."""
    issues = []
    for s in loaded.dataset.samples:
        where = loaded.box_where.get(s.image, ())
        for i, (x1, y1, x2, y2) in enumerate(s.boxes_xyxy):
            file, loc = where[i] if i < len(where) else (s.image, f"box {i}")
            box = f"[{x1:.1f}, {y1:.1f}, {x2:.1f}, {y2:.1f}]"
            if not np.all(np.isfinite([x1, y1, x2, y2])):
                issues.append(Issue("error", file, loc, f"box {box} is not finite", "not-finite"))
            elif x2 - x1 <= 0 or y2 - y1 <= 0:
                msg = f"box {box} has zero area"
                issues.append(Issue("error", file, loc, msg, "zero-area"))
            elif (
                x1 < -TOLERANCE_PX
                or y1 < -TOLERANCE_PX
                or x2 > s.width + TOLERANCE_PX
                or y2 > s.height + TOLERANCE_PX
            ):
                msg = f"box {box} is outside the {s.width}x{s.height} image {s.image}"
                issues.append(Issue("error", file, loc, msg, "outside-image"))
    return issues


def check_classes(ds: DetectionSet, n_classes: int, cfg_path: str | Path) -> None:
    """Raise :class:`DatasetError` when the dataset's class count differs from the cfg's
    ``[yolo] classes`` (the trainer calls this before it builds anything)."""
    if len(ds.class_names) == n_classes:
        return
    names = ", ".join(ds.class_names) or "none"
    msg = (
        f"the dataset has {len(ds.class_names)} classes ({names}) but {cfg_path} has "
        f"classes={n_classes} in its [yolo] layers"
    )
    raise DatasetError(str(ds.root), [Issue("error", str(cfg_path), "classes", msg, "class-count")])

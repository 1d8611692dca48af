"""Fixtures shared across the test folders."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

#: one colour per berry index, in every rendered sequence
ELLIPSE_COLOURS = np.array(
    [[220, 30, 30], [30, 200, 40], [40, 60, 220], [230, 200, 30], [200, 40, 200]]
)


def render_ellipse_sequence(
    root: Path,
    name: str,
    seed: int,
    n_frames: int,
    colours: np.ndarray = ELLIPSE_COLOURS,
    frame_rate: float = 22,
) -> tuple[Path, list]:
    """A 5-berry swing sequence written as a MOT sequence with frames: berry i a filled
    ellipse of ``colours[i]`` (the most hidden drawn first, behind) -> (folder, swing frames)."""
    import cv2

    from strawpick.datasets.mot import MotWriter
    from strawpick.sim_eval.swing import SwingConfig, generate_swing_sequence

    cfg = SwingConfig(n_berries=5, n_frames=n_frames, unripe_fraction=0.0, occlusion_rate=0.0)
    frames = generate_swing_sequence(cfg, np.random.default_rng(seed))
    with MotWriter(root, name, frame_rate, cfg.width, cfg.height) as w:
        for f in frames:
            image = np.full((cfg.height, cfg.width, 3), 90, np.uint8)
            for i in np.argsort(f.gt_visibility):
                x1, y1, x2, y2 = f.gt_boxes_xyxy[i]
                centre = (int((x1 + x2) / 2), int((y1 + y2) / 2))
                axes = (int((x2 - x1) / 2), int((y2 - y1) / 2))
                cv2.ellipse(image, centre, axes, 0, 0, 360, colours[i].tolist(), -1)
            w.add_frame(
                image,
                gt_ids=f.gt_ids,
                gt_boxes_xyxy=f.gt_boxes_xyxy,
                gt_classes=f.gt_classes,
                gt_visibility=f.gt_visibility,
                detections=f.detections,
            )
    return root / name, frames


@pytest.fixture(scope="session")
def ellipse_sequence():
    """:func:`render_ellipse_sequence`, for tests in any folder."""
    return render_ellipse_sequence

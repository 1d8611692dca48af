"""Small datasets built in tmp_path: images drawn with cv2, a coloured rectangle per box."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest

from strawpick.datasets import DetectionSet, Sample, write_dataset

CLASS_NAMES = ("ripe", "unripe")


def draw_image(path: Path, width: int, height: int, boxes: np.ndarray, seed: int) -> None:
    """A noisy grey background (unique per seed) with a saturated rectangle per box."""
    rng = np.random.default_rng(seed)
    image = rng.integers(90, 140, size=(height, width, 3), dtype=np.uint8)
    for k, (x1, y1, x2, y2) in enumerate(boxes):
        colour = (0, 0, 255) if k % 2 == 0 else (0, 255, 0)
        cv2.rectangle(image, (int(x1), int(y1)), (int(x2) - 1, int(y2) - 1), colour, -1)
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), image)


def build_set(root: Path, n: int = 4, folder: str = "images", ext: str = ".png") -> DetectionSet:
    """``n`` images (alternating 96x64 and 80x80) with 1..3 boxes each, written under ``root``."""
    samples = []
    for i in range(n):
        width, height = (96, 64) if i % 2 == 0 else (80, 80)
        boxes = np.array([[4 + 3 * i, 6, 40 + 2 * i, 30.5], [50, 20 + i, 70, 50]][: 1 + i % 2])
        if i % 3 == 2:
            boxes = np.vstack([boxes, [[10.25, 40, 22.75, 58]]])
        classes = np.arange(len(boxes)) % 2
        meta = tuple(
            {"occlusion": 0.1 * k, "visible": k == 0, "track_id": i * 10 + k}
            for k in range(len(boxes))
        )
        image = f"{folder}/img_{i:02d}{ext}" if folder else f"img_{i:02d}{ext}"
        draw_image(root / image, width, height, boxes, seed=i)
        samples.append(Sample(image, width, height, boxes, classes, meta))
    return DetectionSet(root, CLASS_NAMES, tuple(samples))


@pytest.fixture
def make_set(tmp_path: Path) -> Callable[..., DetectionSet]:
    """make_set(fmt, n=4, name="src") -> a dataset written in ``fmt`` under tmp_path/name."""

    def make(fmt: str = "yolo", n: int = 4, name: str = "src", **kw: object) -> DetectionSet:
        ds = build_set(tmp_path / name, n, **kw)  # type: ignore[arg-type]
        write_dataset(ds, ds.root, fmt)
        return ds

    return make

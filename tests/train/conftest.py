"""Fixtures for the training tests: a learnable synthetic dataset and the micro network."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from strawpick.datasets import DetectionSet, Sample, write_dataset

torch.set_num_threads(1)

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "darknet" / "micro-yolov4"
MICRO_CFG = FIXTURES / "micro-yolov4.cfg"


def micro_cfg(tmp: Path, **net: object) -> Path:
    """The micro-yolov4 fixture cfg with [net] options replaced (``batch=4`` ...)."""
    lines = MICRO_CFG.read_text().splitlines()
    out, in_net = [], False
    for line in lines:
        stripped = line.replace(" ", "")
        if stripped.startswith("["):
            in_net = stripped == "[net]"
        key = stripped.split("=", 1)[0]
        if in_net and key in net:
            continue
        out.append(line)
        if stripped == "[net]":
            out.extend(f"{k}={v}" for k, v in net.items())
    path = tmp / "micro.cfg"
    path.write_text("\n".join(out) + "\n")
    return path


def write_synthetic(
    root: Path, n: int = 4, seed: int = 0, size: tuple[int, int] = (96, 64)
) -> Path:
    """``n`` images of red (ripe, class 0) and green (unripe, class 1) ellipses on a grey-brown
    background, as a YOLO dataset (obj.names, obj.data, train.txt = valid.txt)."""
    rng = np.random.default_rng(seed)
    root.mkdir(parents=True, exist_ok=True)
    (root / "images").mkdir(exist_ok=True)
    w, h = size
    samples = []
    for k in range(n):
        image = np.full((h, w, 3), (90, 110, 120), np.uint8)  # BGR
        boxes, classes = [], []
        for _ in range(2):
            for _attempt in range(20):
                rx, ry = int(rng.integers(7, 14)), int(rng.integers(9, 16))
                cx, cy = (
                    int(rng.integers(rx + 1, w - rx - 1)),
                    int(rng.integers(ry + 1, h - ry - 1)),
                )
                box = [cx - rx, cy - ry, cx + rx, cy + ry]
                if all(box[0] > b[2] + 2 or box[2] < b[0] - 2 for b in boxes):
                    break
            cls = len(boxes) % 2 if k % 2 == 0 else 1 - len(boxes) % 2
            colour = (30, 30, 220) if cls == 0 else (40, 200, 40)
            cv2.ellipse(image, (cx, cy), (rx, ry), 0, 0, 360, colour, -1)
            boxes.append(box)
            classes.append(cls)
        name = f"images/{k:03d}.png"
        cv2.imwrite(str(root / name), image)
        samples.append(Sample(name, w, h, np.array(boxes, float), np.array(classes)))
    names = tuple(s.image for s in samples)
    ds = DetectionSet(root, ("ripe", "unripe"), tuple(samples), {"train": names, "valid": names})
    write_dataset(ds, root, "yolo")
    return root


@pytest.fixture
def synthetic(tmp_path: Path) -> Path:
    """A 4-image synthetic dataset in ``tmp_path / "data"``."""
    return write_synthetic(tmp_path / "data")


@pytest.fixture
def make_data() -> Callable[..., Path]:
    """``write_synthetic`` for tests that need other sizes or seeds."""
    return write_synthetic


@pytest.fixture
def make_cfg() -> Callable[..., Path]:
    """``micro_cfg``: the micro-yolov4 fixture cfg with [net] options replaced."""
    return micro_cfg
